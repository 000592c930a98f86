//! Continuous collision detection: the first time two triangles whose corners
//! move linearly over one step meet (beyond the features they share).
//!
//! Provot / Bridson style. Two moving triangles first touch at a vertex-face or
//! an edge-edge contact, and the four points of such a primitive are coplanar
//! then: at a root of the cubic f(t) = det(p1 - p0, p2 - p0, p3 - p0). For each
//! primitive that does not involve a shared corner (shared corners touch at all
//! times), we find the set where |f| is within a bound of its evaluation error
//! (every true root lies inside it), as at most three intervals, by splitting
//! [0, 1] at the cubic's critical points and locating each crossing with
//! safeguarded Newton steps. Inside each interval, in increasing time,
//! conservative advancement on the primitive's distance finds the first time
//! it is within the distance tolerance: the distance changes no faster than
//! the largest relative speed of the primitive's corners, so a step of
//! (distance - tolerance) / speed never jumps over a contact. A simple root
//! gives a tiny interval and one or two distance evaluations.
//!
//! A cubic that is identically ~0 (the four points stay coplanar, e.g. motion
//! within a common plane, or parallel edges) gives long intervals, where
//! advancement alone can crawl. After a few steps the interval goes to an
//! in-plane analysis: projected on the points' plane, a contact needs the
//! projected primitive to overlap or one of its points to come within the
//! tolerance of a projected edge line, whose times are again bands around the
//! roots of quadratics (signed areas); advancement then runs only inside those
//! bands and the overlapping stretches between them.
//!
//! No time is ever later than a contact of the exact linear motion; it may be
//! earlier when features come within the tolerance without touching.

use super::{triangle_pair_intersects, Shared, P3, V3};

/// Distance tolerance, relative to the diagonal of the box around all corners
/// at both ends of the step.
const REL_TOL: f64 = 1e-9;
/// Resolution in time (fraction of the step) of the root finding.
const T_TOL: f64 = 1e-14;
/// Conservative-advancement steps per interval before giving up (and
/// reporting the current time, which is conservative).
const MAX_STEPS: usize = 256;
/// Advancement steps on a near-coplanar interval before switching to the
/// in-plane analysis.
const QUICK_STEPS: usize = 8;
/// Unit round-off.
const U: f64 = f64::EPSILON * 0.5;

/// Earliest time t in [0, 1] at which two triangles whose corners move linearly
/// (corner k of `a` from `a0[k]` to `a1[k]`, likewise `b`) intersect beyond the
/// features they share; `None` if they never do in [0, 1]. Shared corners are the
/// same mesh vertex in both triangles: they coincide at all times (the caller
/// guarantees `a0[i] == b0[j]` and `a1[i] == b1[j]` for shared corners).
/// Conservative: never later than the true first contact (it may be earlier by a
/// small tolerance); callers verify positions with the exact discrete test.
///
/// Positions are in metres; t is the fraction of the step, the position of a
/// corner at t being p0 + t (p1 - p0). Semantics of "beyond the shared
/// features" are those of [`triangle_pair_intersects`], which decides t = 0
/// exactly. After that, a returned t > 0 is a time at which some vertex-face or
/// edge-edge pair not involving a shared corner is within 1e-9 times the
/// diagonal of the box around all twelve positions (rare exception: a
/// near-coplanar graze that needs more than a few hundred advancement steps
/// reports the time reached, which is still no later than any contact).
/// Non-finite input gives `Some(0.0)`.
pub fn triangles_toi(a0: &[P3; 3], a1: &[P3; 3], b0: &[P3; 3], b1: &[P3; 3], shared: Shared) -> Option<f64> {
    let finite = |t: &[P3; 3]| t.iter().all(|p| p.coords.iter().all(|c| c.is_finite()));
    if ![a0, a1, b0, b1].into_iter().all(finite) {
        return Some(0.0);
    }
    let m = Motion::new(a0, a1, b0, b1, shared);
    if !m.boxes_within(&[0, 1, 2], &m.ib, m.tol) {
        return None; // apart all along, and so at t = 0
    }
    if triangle_pair_intersects(a0, b0, shared) {
        return Some(0.0);
    }
    let prims = primitives(shared);
    let mut best = f64::INFINITY;
    for prim in prims.iter().flatten() {
        if let Some(t) = m.primitive_toi(prim, best) {
            best = best.min(t);
            if best <= 0.0 {
                break;
            }
        }
    }
    (best <= 1.0).then_some(best.max(0.0))
}

/// A contact primitive, as indices into [`Motion`]'s six points.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Prim {
    /// Vertex `.0` against the face `.1`.
    Vf(usize, [usize; 3]),
    /// Edge `.0` against edge `.1`.
    Ee([usize; 2], [usize; 2]),
}

impl Prim {
    /// The four points (the first one is the cubic's base).
    fn points(&self) -> [usize; 4] {
        match *self {
            Prim::Vf(p, [q, r, s]) => [p, q, r, s],
            Prim::Ee([p, q], [r, s]) => [p, q, r, s],
        }
    }

    /// The points of the two sides (vertex and face, or the two edges).
    fn sides(&self) -> (&[usize], &[usize]) {
        match self {
            Prim::Vf(p, f) => (std::slice::from_ref(p), f),
            Prim::Ee(e, g) => (e, g),
        }
    }

    /// The (point, line) triples whose collinearity changes the in-plane
    /// overlap: the vertex against each edge of the face, or each end of an
    /// edge against the other edge.
    fn triples(&self) -> &'static [[usize; 3]] {
        const VF: [[usize; 3]; 3] = [[0, 1, 2], [0, 2, 3], [0, 3, 1]];
        const EE: [[usize; 3]; 4] = [[0, 2, 3], [1, 2, 3], [2, 0, 1], [3, 0, 1]];
        match self {
            Prim::Vf(..) => &VF,
            Prim::Ee(..) => &EE,
        }
    }
}

/// Corner indices of `a` (0..3) and of `b` (3..6, a shared corner of `b`
/// taking the index of its partner in `a`).
fn corner_ids(shared: Shared) -> [usize; 3] {
    let mut ib = [3, 4, 5];
    match shared {
        Shared::None => {}
        Shared::Vertex(i, j) => ib[j] = i,
        Shared::Edge(e1, e2) => {
            ib[e2[0]] = e1[0];
            ib[e2[1]] = e1[1];
        }
        Shared::All => ib = [0, 1, 2],
    }
    ib
}

/// The vertex-face and edge-edge primitives that do not involve a shared
/// corner: at most 6 + 9, in a fixed order.
fn primitives(shared: Shared) -> [Option<Prim>; 15] {
    let ia = [0, 1, 2];
    let ib = corner_ids(shared);
    let mut out = [None; 15];
    let mut n = 0;
    for k in 0..3 {
        if !ib.contains(&ia[k]) {
            out[n] = Some(Prim::Vf(ia[k], ib));
            n += 1;
        }
        if !ia.contains(&ib[k]) {
            out[n] = Some(Prim::Vf(ib[k], ia));
            n += 1;
        }
    }
    for k in 0..3 {
        let e = [ia[k], ia[(k + 1) % 3]];
        for l in 0..3 {
            let g = [ib[l], ib[(l + 1) % 3]];
            if !g.contains(&e[0]) && !g.contains(&e[1]) {
                out[n] = Some(Prim::Ee(e, g));
                n += 1;
            }
        }
    }
    out
}

/// The six moving points and the step's tolerances.
struct Motion {
    /// Positions at t = 0: the corners of `a`, then those of `b`.
    p0: [P3; 6],
    /// Displacements over the step.
    v: [V3; 6],
    /// L1 lengths of the displacements (m), for error bounds.
    vn: [f64; 6],
    /// The boxes swept by the points: lower and upper corners.
    lo: [V3; 6],
    hi: [V3; 6],
    /// The point indices of `b`'s corners.
    ib: [usize; 3],
    /// Distance tolerance (m).
    tol: f64,
    /// Bound on the rounding error of an interpolated position (m).
    pos_err: f64,
}

impl Motion {
    fn new(a0: &[P3; 3], a1: &[P3; 3], b0: &[P3; 3], b1: &[P3; 3], shared: Shared) -> Motion {
        let p0 = [a0[0], a0[1], a0[2], b0[0], b0[1], b0[2]];
        let q = [a1[0], a1[1], a1[2], b1[0], b1[1], b1[2]];
        let v = std::array::from_fn(|k| q[k] - p0[k]);
        let lo: [V3; 6] = std::array::from_fn(|k| p0[k].coords.inf(&q[k].coords));
        let hi: [V3; 6] = std::array::from_fn(|k| p0[k].coords.sup(&q[k].coords));
        let (all_lo, all_hi) = (1..6).fold((lo[0], hi[0]), |(l, h), k| (l.inf(&lo[k]), h.sup(&hi[k])));
        let mag = all_lo.abs().sup(&all_hi.abs()).max();
        let pos_err = 8.0 * U * mag;
        Motion {
            p0,
            v,
            vn: v.map(|d| d.lp_norm(1)),
            lo,
            hi,
            ib: corner_ids(shared),
            tol: REL_TOL * (all_hi - all_lo).norm() + 4.0 * pos_err,
            pos_err,
        }
    }

    #[inline]
    fn at(&self, k: usize, t: f64) -> P3 {
        self.p0[k] + self.v[k] * t
    }

    /// Whether the boxes swept by points `x` and by points `y` come within `gap`.
    #[inline]
    fn boxes_within(&self, x: &[usize], y: &[usize], gap: f64) -> bool {
        let swept = |ids: &[usize]| {
            ids.iter().skip(1).fold((self.lo[ids[0]], self.hi[ids[0]]), |(l, h), &k| {
                (l.inf(&self.lo[k]), h.sup(&self.hi[k]))
            })
        };
        let ((xl, xh), (yl, yh)) = (swept(x), swept(y));
        (0..3).all(|i| xl[i] <= yh[i] + gap && yl[i] <= xh[i] + gap)
    }

    /// Earliest time before `limit` at which the primitive is within the
    /// tolerance, if any.
    fn primitive_toi(&self, prim: &Prim, limit: f64) -> Option<f64> {
        let (x, y) = prim.sides();
        if !self.boxes_within(x, y, self.tol) {
            return None;
        }
        let (cubic, eps) = self.coplanarity(prim);
        let bands = cubic.near_zero(eps, limit.min(1.0));
        bands[0]?; // never near coplanar: never in contact
        let speed = x
            .iter()
            .flat_map(|&i| y.iter().map(move |&j| (i, j)))
            .map(|(i, j)| (self.v[i] - self.v[j]).norm_squared())
            .fold(0.0, f64::max)
            .sqrt();
        for (lo, hi) in bands.into_iter().flatten() {
            if lo >= limit {
                return None;
            }
            let hi = hi.min(limit);
            let hit = match self.advance(prim, lo, hi, speed, QUICK_STEPS) {
                Advance::Hit(t) => Some(t),
                Advance::Clear => None,
                // A long near-coplanar stretch: narrow it down in the plane.
                Advance::Stalled(t) => self.in_plane(prim, t, hi, speed),
            };
            if let Some(t) = hit {
                return (t < limit).then_some(t);
            }
        }
        None
    }

    /// The first time in [lo, hi] at which the primitive is within the
    /// tolerance, when conservative advancement alone is slow (the points stay
    /// nearly coplanar while their distance stays small).
    ///
    /// Projected along a fixed unit vector n, distances shrink, so a contact
    /// needs the projected primitive within the tolerance: either overlapping
    /// (the vertex inside the projected face, or the projected segments
    /// crossing) or one point within the tolerance of the line through two
    /// others. The latter is a band where the quadratic g = n . ((y - x) x (z - x))
    /// is within tol |z - y| (plus its rounding bound) of zero; between bands the
    /// signs of the g's are fixed, and so is the overlap. Advancement then only
    /// runs inside bands and overlapping stretches.
    fn in_plane(&self, prim: &Prim, lo: f64, hi: f64, speed: f64) -> Option<f64> {
        let pts = prim.points();
        let n = self.plane_normal(pts, 0.5 * (lo + hi));
        let triples = prim.triples();
        let mut g = [Cubic([0.0; 4]); 4];
        let mut bands = [(0.0, 0.0); 12];
        let mut nb = 0;
        for (j, tr) in triples.iter().enumerate() {
            let [x, y, z] = tr.map(|k| pts[k]);
            let (q, thr) = self.collinearity(x, y, z, &n);
            g[j] = q;
            for (a, b) in q.near_zero(thr, hi).into_iter().flatten() {
                if b >= lo && a <= hi {
                    bands[nb] = (a.max(lo), b.min(hi));
                    nb += 1;
                }
            }
        }
        let bands = &mut bands[..nb];
        bands.sort_by(|u, v| u.0.total_cmp(&v.0));
        let overlap = |t: f64| {
            let s: [f64; 4] = std::array::from_fn(|j| if j < triples.len() { g[j].eval(t) } else { 0.0 });
            match prim {
                Prim::Vf(..) => {
                    (s[0] > 0.0 && s[1] > 0.0 && s[2] > 0.0) || (s[0] < 0.0 && s[1] < 0.0 && s[2] < 0.0)
                }
                Prim::Ee(..) => s[0] * s[1] < 0.0 && s[2] * s[3] < 0.0,
            }
        };
        let run = |a: f64, b: f64| match self.advance(prim, a, b, speed, MAX_STEPS) {
            Advance::Hit(t) | Advance::Stalled(t) => Some(t),
            Advance::Clear => None,
        };
        let mut cursor = lo;
        for &(a, b) in bands.iter() {
            if a > cursor {
                if overlap(0.5 * (cursor + a)) {
                    if let Some(t) = run(cursor, a) {
                        return Some(t);
                    }
                }
                cursor = a;
            }
            if b >= cursor {
                if let Some(t) = run(cursor, b) {
                    return Some(t);
                }
                cursor = b;
            }
        }
        if hi > cursor && overlap(0.5 * (cursor + hi)) {
            return run(cursor, hi);
        }
        None
    }

    /// A unit normal of the plane of four points at time t: that of the
    /// largest of their four triangles (any unit vector if all are degenerate).
    fn plane_normal(&self, ids: [usize; 4], t: f64) -> V3 {
        let q = ids.map(|k| self.at(k, t));
        let mut best = V3::z();
        let mut area = 0.0;
        for skip in 0..4 {
            let [a, b, c] = [(skip + 1) % 4, (skip + 2) % 4, (skip + 3) % 4].map(|k| q[k]);
            let n = (b - a).cross(&(c - a));
            let l = n.norm();
            if l > area {
                area = l;
                best = n / l;
            }
        }
        best
    }

    /// The quadratic n . ((y - x) x (z - x)) (twice the signed area of the
    /// projected triangle x, y, z) and the band half-width around zero that
    /// holds every time at which x is within the tolerance of the line y-z in
    /// projection (or collinear), rounding included.
    fn collinearity(&self, x: usize, y: usize, z: usize, n: &V3) -> (Cubic, f64) {
        let (a1, a2) = (self.p0[y] - self.p0[x], self.p0[z] - self.p0[x]);
        let (b1, b2) = (self.v[y] - self.v[x], self.v[z] - self.v[x]);
        let c = [n.dot(&a1.cross(&a2)), n.dot(&(a1.cross(&b2) + b1.cross(&a2))), n.dot(&b1.cross(&b2)), 0.0];
        let vx = self.vn[x];
        let m1 = a1.lp_norm(1) + self.vn[y] + vx;
        let m2 = a2.lp_norm(1) + self.vn[z] + vx;
        let edge = (self.p0[z] - self.p0[y]).norm() + (self.v[z] - self.v[y]).norm();
        let eps = 32.0 * U * m1 * m2 + 8.0 * self.pos_err * (m1 + m2);
        (Cubic(c), eps + self.tol * edge * (1.0 + 1e-9))
    }

    /// The coplanarity cubic of the primitive's four points, and a bound on
    /// the error of its evaluation on [0, 1] (including the rounding of the
    /// interpolated positions).
    fn coplanarity(&self, prim: &Prim) -> (Cubic, f64) {
        let [o, i, j, k] = prim.points();
        let a = [self.p0[i] - self.p0[o], self.p0[j] - self.p0[o], self.p0[k] - self.p0[o]];
        let b = [self.v[i] - self.v[o], self.v[j] - self.v[o], self.v[k] - self.v[o]];
        let aa = a[1].cross(&a[2]);
        let bb = b[1].cross(&b[2]);
        let ab = a[1].cross(&b[2]) + b[1].cross(&a[2]);
        let c = [a[0].dot(&aa), b[0].dot(&aa) + a[0].dot(&ab), a[0].dot(&bb) + b[0].dot(&ab), b[0].dot(&bb)];
        let vo = self.vn[o];
        let m = [
            a[0].lp_norm(1) + self.vn[i] + vo,
            a[1].lp_norm(1) + self.vn[j] + vo,
            a[2].lp_norm(1) + self.vn[k] + vo,
        ];
        let eps =
            64.0 * U * m[0] * m[1] * m[2] + 8.0 * self.pos_err * (m[0] * m[1] + m[1] * m[2] + m[0] * m[2]);
        (Cubic(c), eps)
    }

    /// The primitive's distance at time t (m): vertex to face, or segment to segment.
    fn distance(&self, prim: &Prim, t: f64) -> f64 {
        match *prim {
            Prim::Vf(p, [q, r, s]) => {
                point_triangle_distance(&self.at(p, t), &self.at(q, t), &self.at(r, t), &self.at(s, t))
            }
            Prim::Ee([p, q], [r, s]) => {
                segment_segment_distance(&self.at(p, t), &self.at(q, t), &self.at(r, t), &self.at(s, t))
            }
        }
    }

    /// Conservative advancement on [lo, hi], at most `steps` distance
    /// evaluations: the first time at which the distance is within the
    /// tolerance. `speed` bounds the rate of change of the distance (m per
    /// step): it is the largest relative displacement of a point of one side
    /// against a point of the other.
    fn advance(&self, prim: &Prim, lo: f64, hi: f64, speed: f64, steps: usize) -> Advance {
        let mut t = lo;
        for _ in 0..steps {
            let d = self.distance(prim, t);
            if d.is_nan() || speed.is_nan() || d <= self.tol {
                return Advance::Hit(t); // unsure counts as contact
            }
            if speed <= 0.0 {
                return Advance::Clear;
            }
            t += (d - self.tol) / speed;
            if t > hi {
                return Advance::Clear;
            }
        }
        Advance::Stalled(t)
    }
}

/// The outcome of conservative advancement.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Advance {
    /// Within the tolerance at this time.
    Hit(f64),
    /// Apart until the end of the interval.
    Clear,
    /// Apart until this time, out of steps.
    Stalled(f64),
}

/// c0 + c1 t + c2 t^2 + c3 t^3.
#[derive(Debug, Clone, Copy)]
struct Cubic([f64; 4]);

impl Cubic {
    #[inline]
    fn eval(&self, t: f64) -> f64 {
        let c = &self.0;
        ((c[3] * t + c[2]) * t + c[1]) * t + c[0]
    }

    #[inline]
    fn deriv(&self, t: f64) -> f64 {
        let c = &self.0;
        (3.0 * c[3] * t + 2.0 * c[2]) * t + c[1]
    }

    /// The critical points in (0, end), ascending.
    fn critical_points(&self, end: f64) -> ([f64; 2], usize) {
        let (a, b, c) = (3.0 * self.0[3], 2.0 * self.0[2], self.0[1]);
        let mut r = [f64::NAN; 2];
        if a == 0.0 {
            if b != 0.0 {
                r[0] = -c / b;
            }
        } else {
            let disc = b * b - 4.0 * a * c;
            if disc >= 0.0 {
                let q = -0.5 * (b + disc.sqrt().copysign(b));
                r[0] = q / a;
                if q != 0.0 {
                    r[1] = c / q;
                }
            }
        }
        let mut out = [0.0; 2];
        let mut n = 0;
        for x in r {
            if x > 0.0 && x < end {
                out[n] = x;
                n += 1;
            }
        }
        if n == 2 && out[0] > out[1] {
            out.swap(0, 1);
        }
        (out, n)
    }

    /// Disjoint intervals of [0, end] (end <= 1), ascending, that cover every
    /// t with |f(t)| <= eps (slightly widened: the ends are bracketed
    /// conservatively).
    fn near_zero(&self, eps: f64, end: f64) -> [Option<(f64, f64)>; 3] {
        let (crit, n) = self.critical_points(end);
        let mut knots = [0.0, end, end, end];
        knots[1..=n].copy_from_slice(&crit[..n]);
        knots[n + 1] = end;
        let mut out: [Option<(f64, f64)>; 3] = [None; 3];
        let mut m = 0usize;
        for piece in 0..=n {
            let (x0, x1) = (knots[piece], knots[piece + 1]);
            let Some((lo, hi)) = self.monotone_near_zero(x0, x1, eps) else { continue };
            match m.checked_sub(1).and_then(|i| out[i].as_mut()) {
                Some(last) if lo <= last.1 => last.1 = last.1.max(hi),
                _ => {
                    out[m] = Some((lo, hi));
                    m += 1;
                }
            }
        }
        out
    }

    /// On [x0, x1], where f is monotone, an interval that holds every t with
    /// |f(t)| <= eps: from a root of f (or of f -+ eps) found by Newton
    /// steps, stepping out until f is certainly beyond -+eps on each side.
    fn monotone_near_zero(&self, x0: f64, x1: f64, eps: f64) -> Option<(f64, f64)> {
        let (f0, f1) = (self.eval(x0), self.eval(x1));
        if f0.min(f1) > eps || f0.max(f1) < -eps {
            return None;
        }
        // Orient so that f rises: g = s f.
        let s = if f1 >= f0 { 1.0 } else { -1.0 };
        let (g0, g1) = (s * f0, s * f1);
        let (low, high) = (g0 < -eps, g1 > eps);
        if !low && !high {
            return Some((x0, x1));
        }
        let level = match (low, high) {
            (true, true) => 0.0,
            (true, false) => -eps,
            _ => eps,
        };
        let r = self.root(s, level, 0.5 * eps, (x0, g0 - level), (x1, g1 - level));
        let slope = (self.deriv(r)).abs();
        let w0 = if slope > 0.0 { (4.0 * eps / slope).max(T_TOL) } else { f64::INFINITY };
        let step_out = |dir: f64, end: f64| {
            let mut w = w0;
            loop {
                let x = r + dir * w;
                let inside = dir * (end - x) > 0.0;
                if !inside {
                    return end;
                }
                if dir * s * self.eval(x) > eps {
                    return x;
                }
                w *= 4.0;
            }
        };
        let lo = if low { step_out(-1.0, x0) } else { x0 };
        let hi = if high { step_out(1.0, x1) } else { x1 };
        Some((lo, hi))
    }

    /// A root of h(t) = s f(t) - level in [l, r] (to |h| <= `close`, or to the
    /// width `T_TOL`), given (l, h(l)) and (r, h(r)) with h(l) < 0 <= h(r) and
    /// h rising: Newton steps from the secant guess, safeguarded by bisection.
    fn root(&self, s: f64, level: f64, close: f64, (mut l, hl): (f64, f64), (mut r, hr): (f64, f64)) -> f64 {
        let mut x = l + (r - l) * (-hl / (hr - hl));
        if !(x >= l && x <= r) {
            x = 0.5 * (l + r);
        }
        for _ in 0..100 {
            let h = s * self.eval(x) - level;
            if h.abs() <= close {
                return x;
            }
            if h < 0.0 {
                l = x;
            } else {
                r = x;
            }
            let step = h / (s * self.deriv(x));
            let mut next = x - step;
            if !(next > l && next < r) {
                next = 0.5 * (l + r);
            } else if step.abs() <= 0.5 * T_TOL {
                return next;
            }
            if r - l <= T_TOL {
                return next;
            }
            x = next;
        }
        x
    }
}

/// Distance from `p` to the closed segment `a`-`b` (m).
fn point_segment_distance(p: &P3, a: &P3, b: &P3) -> f64 {
    let (ab, ap) = (b - a, p - a);
    let l2 = ab.norm_squared();
    let s = if l2 > 0.0 { (ap.dot(&ab) / l2).clamp(0.0, 1.0) } else { 0.0 };
    (ap - ab * s).norm()
}

/// Distance from `p` to the closed triangle `a`, `b`, `c` (m). Degenerate
/// triangles are their edges.
fn point_triangle_distance(p: &P3, a: &P3, b: &P3, c: &P3) -> f64 {
    let n = (b - a).cross(&(c - a));
    let n2 = n.norm_squared();
    if n2 > 0.0 {
        let inside = |x: &P3, y: &P3| (y - x).cross(&(p - x)).dot(&n) >= 0.0;
        if inside(a, b) && inside(b, c) && inside(c, a) {
            return (p - a).dot(&n).abs() / n2.sqrt();
        }
    }
    point_segment_distance(p, a, b).min(point_segment_distance(p, b, c)).min(point_segment_distance(p, c, a))
}

/// Distance between the closed segments `p1`-`q1` and `p2`-`q2` (m).
///
/// If the closest points of the two lines lie on both segments, the distance
/// of the lines (from the common normal, which stays accurate for nearly
/// parallel segments); otherwise the minimum is at an end of one segment.
fn segment_segment_distance(p1: &P3, q1: &P3, p2: &P3, q2: &P3) -> f64 {
    let (d1, d2, r) = (q1 - p1, q2 - p2, p2 - p1);
    let n = d1.cross(&d2);
    let n2 = n.norm_squared();
    if n2 > 0.0 {
        let s = r.cross(&d2).dot(&n) / n2;
        let t = r.cross(&d1).dot(&n) / n2;
        if (0.0..=1.0).contains(&s) && (0.0..=1.0).contains(&t) {
            return r.dot(&n).abs() / n2.sqrt();
        }
    }
    point_segment_distance(p1, p2, q2)
        .min(point_segment_distance(q1, p2, q2))
        .min(point_segment_distance(p2, p1, q1))
        .min(point_segment_distance(q2, p1, q1))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64, y: f64, z: f64) -> P3 {
        P3::new(x, y, z)
    }

    fn shift(t: &[P3; 3], d: V3) -> [P3; 3] {
        t.map(|q| q + d)
    }

    fn lerp(t0: &[P3; 3], t1: &[P3; 3], t: f64) -> [P3; 3] {
        std::array::from_fn(|k| t0[k] + (t1[k] - t0[k]) * t)
    }

    /// The smallest distance of a primitive not involving a shared corner.
    fn gap(a: &[P3; 3], b: &[P3; 3], shared: Shared) -> f64 {
        let m = Motion::new(a, a, b, b, shared);
        primitives(shared).iter().flatten().map(|q| m.distance(q, 0.0)).fold(f64::INFINITY, f64::min)
    }

    struct Rng(crate::geom::testing::XorShift);

    impl Rng {
        fn new(seed: u64) -> Rng {
            Rng(crate::geom::testing::XorShift(seed))
        }

        fn next(&mut self) -> f64 {
            self.0.unit()
        }
        fn point(&mut self, s: f64) -> P3 {
            p(s * self.next(), s * self.next(), s * self.next())
        }
        fn vec(&mut self, s: f64) -> V3 {
            V3::new(s * (self.next() - 0.5), s * (self.next() - 0.5), s * (self.next() - 0.5))
        }
    }

    #[test]
    fn vertex_through_face() {
        let a = [p(0., 0., 0.), p(1., 0., 0.), p(0., 1., 0.)];
        let x = p(0.25, 0.25, 1.0);
        let b0 = [x, x + V3::new(0.1, 0., 0.5), x + V3::new(0., 0.1, 0.5)];
        let b1 = shift(&b0, V3::new(0., 0., -2.));
        let t = triangles_toi(&a, &a, &b0, &b1, Shared::None);
        assert!(t.is_some_and(|t| (t - 0.5).abs() < 1e-9), "{t:?}");
        // Either order of the triangles.
        let t = triangles_toi(&b0, &b1, &a, &a, Shared::None);
        assert!(t.is_some_and(|t| (t - 0.5).abs() < 1e-9), "{t:?}");
        // Both moving: a up at speed 1, b down at speed 3, meeting at t = 0.25.
        let a1 = shift(&a, V3::new(0., 0., 1.));
        let b1 = shift(&b0, V3::new(0., 0., -3.));
        let t = triangles_toi(&a, &a1, &b0, &b1, Shared::None);
        assert!(t.is_some_and(|t| (t - 0.25).abs() < 1e-9), "{t:?}");
    }

    #[test]
    fn edges_crossing() {
        // a: vertical in the xz plane, top edge along x at z = 0. b: vertical in
        // the yz plane, bottom edge along y at z = h, h going 0.3 -> -0.7.
        let a = [p(-1., 0., 0.), p(1., 0., 0.), p(0., 0., -1.)];
        let b0 = [p(0., -1., 0.3), p(0., 1., 0.3), p(0., 0., 1.3)];
        let b1 = shift(&b0, V3::new(0., 0., -1.));
        let t = triangles_toi(&a, &a, &b0, &b1, Shared::None);
        assert!(t.is_some_and(|t| (t - 0.3).abs() < 1e-9), "{t:?}");
        // Shifted along y, b's bottom edge passes over a's top edge 0.01 away.
        let b0 = shift(&b0, V3::new(0., 1.01, 0.));
        let b1 = shift(&b1, V3::new(0., 1.01, 0.));
        assert_eq!(triangles_toi(&a, &a, &b0, &b1, Shared::None), None);
    }

    #[test]
    fn parallel_sliding_with_a_gap() {
        let a = [p(0., 0., 0.), p(1., 0., 0.), p(0., 1., 0.)];
        // Over it, in a parallel plane.
        let b0 = shift(&a, V3::new(-2., 0., 0.01));
        let b1 = shift(&a, V3::new(2., 0., 0.01));
        assert_eq!(triangles_toi(&a, &a, &b0, &b1, Shared::None), None);
        // In the same plane (the coplanarity cubics vanish identically), 0.01 apart.
        let b = [p(0., 1.01, 0.), p(1., 1.01, 0.), p(0., 2., 0.)];
        let b0 = shift(&b, V3::new(-2., 0., 0.));
        let b1 = shift(&b, V3::new(2., 0., 0.));
        assert_eq!(triangles_toi(&a, &a, &b0, &b1, Shared::None), None);
        // In the same plane, into contact: b's bottom edge reaches a's top corner at t = 0.5.
        let b0 = shift(&b, V3::new(-0.5, 0.49, 0.));
        let b1 = shift(&b, V3::new(-0.5, -0.51, 0.));
        let t = triangles_toi(&a, &a, &b0, &b1, Shared::None);
        assert!(t.is_some_and(|t| t <= 0.5 && t > 0.5 - 1e-8), "{t:?}");
        assert!(!triangles_intersect_at(&a, &a, &b0, &b1, 0.5 - 1e-6));
        assert!(triangles_intersect_at(&a, &a, &b0, &b1, 0.5 + 1e-6));
    }

    fn triangles_intersect_at(a0: &[P3; 3], a1: &[P3; 3], b0: &[P3; 3], b1: &[P3; 3], t: f64) -> bool {
        triangle_pair_intersects(&lerp(a0, a1, t), &lerp(b0, b1, t), Shared::None)
    }

    #[test]
    fn shared_vertex_rotation_is_not_a_contact() {
        let v = p(0., 0., 0.);
        let dir = |th: f64, z: f64| p(th.cos(), th.sin(), z);
        let (th0, th1) = (0.0, 1.2);
        // a in the plane z = 0; b on the other side of the axis, rising out of it.
        let a = |th: f64| [v, dir(th, 0.), dir(th + 0.5, 0.)];
        let b = |th: f64| [dir(th + 3.0, 0.3), v, dir(th + 3.6, 0.3)];
        let sh = Shared::Vertex(0, 1);
        assert_eq!(triangles_toi(&a(th0), &a(th1), &b(th0), &b(th1), sh), None);
        // Both in the plane z = 0 (a coplanar fan, turning together).
        let b = |th: f64| [dir(th + 3.0, 0.), v, dir(th + 3.6, 0.)];
        assert_eq!(triangles_toi(&a(th0), &a(th1), &b(th0), &b(th1), sh), None);
        // b turning the other way until it overlaps a, within the plane: its
        // edge v-b[0] reaches a's edge v-a[1] (at angle 0.5) at some time.
        let b0 = [dir(1.5, 0.), v, dir(2.0, 0.)];
        let b1 = [dir(0.0, 0.), v, dir(0.5, 0.)];
        let t = triangles_toi(&a(0.), &a(0.), &b0, &b1, sh).unwrap_or(2.0);
        // Chord from angle 1.5 to 0: crosses the ray at angle 0.5 where the
        // interpolated point has that direction.
        let (c0, c1) = (dir(1.5, 0.), dir(0.0, 0.));
        let s = {
            // Solve atan2 of c0 + s (c1 - c0) = 0.5 for s (linear in tan).
            let (tx, ty) = (0.5f64.cos(), 0.5f64.sin());
            let d = c1 - c0;
            // (c0 + s d) x (tx, ty) = 0
            -(c0.x * ty - c0.y * tx) / (d.x * ty - d.y * tx)
        };
        assert!(t <= s && t > s - 1e-6, "{t} {s}");
        // A triangle sharing v that swings through a: its far edge pierces a.
        let c0 = [v, p(0.5, 0.1, 0.5), p(0.6, 0.15, 0.5)];
        let c1 = [v, p(0.5, 0.1, -0.5), p(0.6, 0.15, -0.5)];
        let t = triangles_toi(&a(0.), &a(0.), &c0, &c1, Shared::Vertex(0, 0));
        assert!(t.is_some_and(|t| (t - 0.5).abs() < 1e-9), "{t:?}");
    }

    #[test]
    fn shared_edge_fold() {
        let a = [p(0., 0., 0.), p(1., 0., 0.), p(0.5, 1., 0.)];
        let sh = Shared::Edge([0, 1], [1, 0]);
        // b's third corner comes down through a at t = 0.5: folded onto it.
        let b0 = [p(1., 0., 0.), p(0., 0., 0.), p(0.5, 0.5, 1.)];
        let b1 = [p(1., 0., 0.), p(0., 0., 0.), p(0.5, 0.5, -1.)];
        let t = triangles_toi(&a, &a, &b0, &b1, sh);
        assert!(t.is_some_and(|t| (t - 0.5).abs() < 1e-9), "{t:?}");
        // Folded with b's corner far out to the side (an edge-edge contact): also a fold.
        let b0 = [p(1., 0., 0.), p(0., 0., 0.), p(3., 0.5, 0.6)];
        let b1 = [p(1., 0., 0.), p(0., 0., 0.), p(3., 0.5, -1.4)];
        let t = triangles_toi(&a, &a, &b0, &b1, sh);
        assert!(t.is_some_and(|t| (t - 0.3).abs() < 1e-9), "{t:?}");
        // Passing through the flat position (the other side of the edge): no contact.
        let b0 = [p(1., 0., 0.), p(0., 0., 0.), p(0.5, -0.5, 1.)];
        let b1 = [p(1., 0., 0.), p(0., 0., 0.), p(0.5, -0.5, -1.)];
        assert_eq!(triangles_toi(&a, &a, &b0, &b1, sh), None);
        // Flat and moving within the plane, unfolded: no contact.
        let b0 = [p(1., 0., 0.), p(0., 0., 0.), p(0.5, -0.5, 0.)];
        let b1 = [p(1., 0., 0.), p(0., 0., 0.), p(2.5, -0.7, 0.)];
        assert_eq!(triangles_toi(&a, &a, &b0, &b1, sh), None);
        // Both moving, the shared edge too: the same fold, rigidly translated.
        let d = V3::new(0.3, -0.2, 0.7);
        let b0 = [p(1., 0., 0.), p(0., 0., 0.), p(0.5, 0.5, 1.)];
        let b1 = shift(&[p(1., 0., 0.), p(0., 0., 0.), p(0.5, 0.5, -1.)], d);
        let t = triangles_toi(&a, &shift(&a, d), &b0, &b1, sh);
        assert!(t.is_some_and(|t| (t - 0.5).abs() < 1e-9), "{t:?}");
    }

    #[test]
    fn intersecting_at_the_start() {
        let a = [p(0., 0., 0.), p(1., 0., 0.), p(0., 1., 0.)];
        let b = [p(0.2, 0.2, -1.), p(0.2, 0.2, 1.), p(5., 5., 0.5)];
        let far = shift(&b, V3::new(10., 0., 0.));
        assert_eq!(triangles_toi(&a, &a, &b, &far, Shared::None), Some(0.0));
        assert_eq!(triangles_toi(&a, &a, &a, &a, Shared::All), Some(0.0));
        // Non-finite input: unsure, hence the earliest time.
        let bad = [p(f64::NAN, 0., 0.), p(1., 0., 0.), p(0., 1., 0.)];
        assert_eq!(triangles_toi(&a, &a, &far, &bad, Shared::None), Some(0.0));
    }

    #[test]
    fn distances_agree_with_sampling() {
        let mut rng = Rng::new(7);
        for i in 0..300 {
            let q: [P3; 4] = std::array::from_fn(|_| rng.point(1.0));
            // Every third case nearly parallel segments, or a thin triangle.
            let q3 = if i % 3 == 0 { q[2] + (q[1] - q[0]) * 0.7 + rng.vec(1e-6) } else { q[3] };
            let n = 300;
            let mut best = f64::INFINITY;
            for a in 0..=n {
                for b in 0..=n {
                    let (s, t) = (a as f64 / n as f64, b as f64 / n as f64);
                    let x = q[0] + (q[1] - q[0]) * s;
                    let y = q[2] + (q3 - q[2]) * t;
                    best = best.min((x - y).norm());
                }
            }
            let d = segment_segment_distance(&q[0], &q[1], &q[2], &q3);
            assert!(d <= best + 1e-12 && d >= best - 2.0 / n as f64, "{d} {best} {q:?}");
            let mut best = f64::INFINITY;
            for a in 0..=n {
                for b in 0..=(n - a) {
                    let (s, t) = (a as f64 / n as f64, b as f64 / n as f64);
                    let z = q[1] + (q[2] - q[1]) * s + (q3 - q[1]) * t;
                    best = best.min((q[0] - z).norm());
                }
            }
            let d = point_triangle_distance(&q[0], &q[1], &q[2], &q3);
            assert!(d <= best + 1e-12 && d >= best - 2.0 / n as f64, "{d} {best} {q:?}");
        }
    }

    /// First sample time (of `n` + 1) at which the triangles intersect
    /// (skipping degenerate triangles, outside the exact test's domain).
    fn first_sampled_hit(
        a0: &[P3; 3],
        a1: &[P3; 3],
        b0: &[P3; 3],
        b1: &[P3; 3],
        shared: Shared,
        n: usize,
    ) -> Option<f64> {
        (0..=n).map(|i| i as f64 / n as f64).find(|&t| {
            let (a, b) = (lerp(a0, a1, t), lerp(b0, b1, t));
            let flat = |t: &[P3; 3]| (t[1] - t[0]).cross(&(t[2] - t[0])).norm() <= 1e-12;
            !flat(&a) && !flat(&b) && triangle_pair_intersects(&a, &b, shared)
        })
    }

    #[test]
    fn agrees_with_dense_sampling() {
        let mut rng = Rng::new(0x9e37_79b9_7f4a_7c15);
        let n = 2000;
        let (mut at_start, mut later, mut never, mut narrow) = (0, 0, 0, 0);
        for case in 0..2000 {
            let mut a0: [P3; 3] = std::array::from_fn(|_| rng.point(1.0));
            let mut b0: [P3; 3] = std::array::from_fn(|_| rng.point(1.0));
            // Half rigid translations (plus a little deformation), half free corners.
            let (ta, tb) = (rng.vec(1.0), rng.vec(1.0));
            let free = case % 2 == 1;
            let mut da: [V3; 3] =
                std::array::from_fn(|_| if free { rng.vec(1.0) } else { ta + rng.vec(0.1) });
            let mut db: [V3; 3] =
                std::array::from_fn(|_| if free { rng.vec(1.0) } else { tb + rng.vec(0.1) });
            // Every third pair shares a vertex (corner i of a is corner j of b).
            let shared = if case % 3 == 2 {
                let (i, j) = (case % 7 % 3, case % 5 % 3);
                b0[j] = a0[i];
                db[j] = da[i];
                Shared::Vertex(i, j)
            } else {
                Shared::None
            };
            if case % 11 == 0 {
                // Some pairs start coplanar and move within their plane.
                for q in a0.iter_mut().chain(b0.iter_mut()) {
                    q.z = 0.5;
                }
                for d in da.iter_mut().chain(db.iter_mut()) {
                    d.z = 0.0;
                }
            }
            let a1: [P3; 3] = std::array::from_fn(|k| a0[k] + da[k]);
            let b1: [P3; 3] = std::array::from_fn(|k| b0[k] + db[k]);
            let toi = triangles_toi(&a0, &a1, &b0, &b1, shared);
            let hit = first_sampled_hit(&a0, &a1, &b0, &b1, shared, n);
            let msg =
                format!("case {case}: toi {toi:?}, sampled {hit:?}, {a0:?} {a1:?} {b0:?} {b1:?} {shared:?}");
            match (hit, toi) {
                (Some(0.0), _) => {
                    assert_eq!(toi, Some(0.0), "{msg}");
                    at_start += 1;
                }
                (Some(ts), Some(t)) => {
                    assert!(t <= ts, "{msg}");
                    // Not absurdly early: within the sampling step, or very close.
                    if t < ts - 1.0 / n as f64 {
                        narrow += 1;
                    }
                    later += 1;
                }
                (Some(_), None) => panic!("missed contact: {msg}"),
                (None, Some(_)) => narrow += 1,
                (None, None) => never += 1,
            }
            if let Some(t) = toi.filter(|_| hit != Some(0.0)) {
                let g = gap(&lerp(&a0, &a1, t), &lerp(&b0, &b1, t), shared);
                assert!(g < 1e-6, "not close at toi ({g}): {msg}");
            }
        }
        eprintln!("at start {at_start}, later {later}, never {never}, narrow or early {narrow}");
        assert!(at_start > 100 && later > 200 && never > 200, "{at_start} {later} {never}");
        assert!(narrow <= 20, "{narrow}");
    }

    #[test]
    fn shared_edge_folds_agree_with_sampling() {
        // Folds over a shared edge exist only at an instant (the triangles
        // coplanar, on the same side), so the sampled reference is: the four
        // points change orientation between two samples, with the third
        // corners on the same side of the edge in the common plane.
        let mut rng = Rng::new(4242);
        let n = 2000;
        let (mut folds, mut narrow) = (0, 0);
        for _ in 0..2000 {
            let q0: [P3; 4] = std::array::from_fn(|_| rng.point(1.0));
            let dq: [V3; 4] = std::array::from_fn(|_| rng.vec(1.0));
            let q1: [P3; 4] = std::array::from_fn(|k| q0[k] + dq[k]);
            let at = |t: f64| -> [P3; 4] { std::array::from_fn(|k| q0[k] + dq[k] * t) };
            let [u, w, x, y] = at(0.0);
            let (a0, b0) = ([u, w, x], [w, u, y]);
            let [u, w, x, y] = q1;
            let (a1, b1) = ([u, w, x], [w, u, y]);
            let sh = Shared::Edge([0, 1], [1, 0]);
            let toi = triangles_toi(&a0, &a1, &b0, &b1, sh);
            let side = |t: f64| {
                let [u, w, x, y] = at(t);
                let (n1, n2) = ((w - u).cross(&(x - u)), (w - u).cross(&(y - u)));
                (n1.cross(&n2).dot(&(w - u)), n1.dot(&n2) / (n1.norm() * n2.norm()))
            };
            let mut fold = None;
            let mut prev = side(0.0);
            for i in 1..=n {
                let t = i as f64 / n as f64;
                let cur = side(t);
                if prev.0 * cur.0 < 0.0 && prev.1 > 0.1 && cur.1 > 0.1 {
                    fold = Some(t);
                    break;
                }
                prev = cur;
            }
            let msg = format!("toi {toi:?}, fold {fold:?}, {q0:?} {q1:?}");
            match (fold, toi) {
                (Some(tf), Some(t)) => {
                    assert!(t <= tf, "{msg}");
                    narrow += (t < tf - 1.0 / n as f64) as usize;
                    folds += 1;
                }
                (Some(_), None) => panic!("missed fold: {msg}"),
                (None, Some(_)) => narrow += 1,
                (None, None) => {}
            }
            if let Some(t) = toi {
                let g = gap(&lerp(&a0, &a1, t), &lerp(&b0, &b1, t), sh);
                assert!(g < 1e-6, "not close at toi ({g}): {msg}");
            }
        }
        eprintln!("folds {folds}, narrow or early {narrow}");
        assert!(folds > 100, "{folds}");
        assert!(narrow <= 20, "{narrow}");
    }

    #[test]
    fn agrees_with_sampling_on_a_coarse_grid() {
        // Corners and displacements on a grid of 1/4: exact coplanarity, parallel
        // edges, collinear points and touching contacts are common. Every other
        // pair lies and moves in one plane.
        let mut rng = Rng::new(77);
        let n = 400;
        let grid = |x: f64| (x * 4.0).round() / 4.0;
        let (mut later, mut far) = (0, 0);
        for case in 0..3000 {
            let mut q: [P3; 6] = std::array::from_fn(|_| rng.point(1.0).map(grid));
            let mut d: [V3; 6] = std::array::from_fn(|_| rng.vec(1.0).map(grid));
            if case % 2 == 0 {
                for k in 0..6 {
                    q[k].z = 0.5;
                    d[k].z = 0.0;
                }
            }
            let shared = if case % 3 == 0 {
                let (i, j) = (case % 7 % 3, case % 5 % 3);
                q[3 + j] = q[i];
                d[3 + j] = d[i];
                Shared::Vertex(i, j)
            } else {
                Shared::None
            };
            let a0 = [q[0], q[1], q[2]];
            let b0 = [q[3], q[4], q[5]];
            let a1: [P3; 3] = std::array::from_fn(|k| a0[k] + d[k]);
            let b1: [P3; 3] = std::array::from_fn(|k| b0[k] + d[3 + k]);
            let area = |t: &[P3; 3]| (t[1] - t[0]).cross(&(t[2] - t[0])).norm();
            if [&a0, &a1, &b0, &b1].iter().any(|t| area(t) == 0.0) {
                continue;
            }
            let toi = triangles_toi(&a0, &a1, &b0, &b1, shared);
            let hit = first_sampled_hit(&a0, &a1, &b0, &b1, shared, n);
            let msg =
                format!("case {case}: toi {toi:?}, sampled {hit:?}, {a0:?} {a1:?} {b0:?} {b1:?} {shared:?}");
            match (hit, toi) {
                (Some(0.0), _) => assert_eq!(toi, Some(0.0), "{msg}"),
                (Some(ts), Some(t)) => {
                    assert!(t <= ts, "{msg}");
                    later += 1;
                }
                (Some(_), None) => panic!("missed contact: {msg}"),
                _ => {}
            }
            if let Some(t) = toi.filter(|_| hit != Some(0.0)) {
                // Close at toi, except when advancement ran out of steps (still
                // conservative: no later than the contact).
                far += (gap(&lerp(&a0, &a1, t), &lerp(&b0, &b1, t), shared) >= 1e-6) as usize;
            }
        }
        eprintln!("later {later}, far at toi (advancement out of steps) {far}");
        assert!(later > 200, "{later}");
        assert!(far <= 3, "{far}");
    }
}
