//! A certified floating-point filter for "these points lie strictly on one
//! side of that triangle's plane".
//!
//! The sign of q . ((p1 - p0) x (p2 - p0)), q = p - p0, is the sign of
//! `orient3d(p0, p1, p2, p)` (up to a fixed flip). Evaluated in floating point
//! with the cross product cached per triangle, it is exact whenever its
//! magnitude exceeds Shewchuk's bound (7 + 56 eps) eps times the permanent
//! (the same expression with absolute values), because it is the same
//! computation his orient3d fast path certifies. The filter answers only when
//! every sign is certain, so callers fall back to the exact predicate
//! otherwise and no decision ever depends on round-off.

use super::P3;

/// Shewchuk's `o3derrboundA`.
const ERR: f64 = (7.0 + 56.0 * f64::EPSILON) * f64::EPSILON;

/// A triangle's plane with what the certified side test needs.
#[derive(Debug, Clone, Copy)]
pub struct Plane {
    p0: [f64; 3],
    /// (p1 - p0) x (p2 - p0), as computed.
    n: [f64; 3],
    /// The permanent's factors: |e1_y e2_z| + |e1_z e2_y|, and so on.
    perm: [f64; 3],
}

impl Plane {
    /// The plane of triangle `t`.
    #[inline]
    pub fn of(t: &[P3; 3]) -> Plane {
        let e1 = [t[1].x - t[0].x, t[1].y - t[0].y, t[1].z - t[0].z];
        let e2 = [t[2].x - t[0].x, t[2].y - t[0].y, t[2].z - t[0].z];
        Plane {
            p0: [t[0].x, t[0].y, t[0].z],
            n: [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]],
            perm: [
                (e1[1] * e2[2]).abs() + (e1[2] * e2[1]).abs(),
                (e1[2] * e2[0]).abs() + (e1[0] * e2[2]).abs(),
                (e1[0] * e2[1]).abs() + (e1[1] * e2[0]).abs(),
            ],
        }
    }

    /// +1 or -1 if `p` is certainly on that side, 0 if uncertain (or on the plane).
    #[inline]
    pub fn side(&self, p: &P3) -> i8 {
        let q = [p.x - self.p0[0], p.y - self.p0[1], p.z - self.p0[2]];
        let det = q[0] * self.n[0] + q[1] * self.n[1] + q[2] * self.n[2];
        let bound = ERR * (q[0].abs() * self.perm[0] + q[1].abs() * self.perm[1] + q[2].abs() * self.perm[2]);
        if det > bound {
            1
        } else if det < -bound {
            -1
        } else {
            0
        }
    }

    /// As [`Plane::side`], but the answer must also hold for every point
    /// within a few ulps of `p` (its coordinates' rounding, 1e-12 of the
    /// largest, a wide allowance): for points that stand for the computed
    /// ones near them, such as the ends of a segment whose inner points are
    /// computed separately. The per-point test, kept as the reference that
    /// [`Plane::all_below_robust`] is tested against.
    #[cfg(test)]
    pub fn side_robust(&self, p: &P3) -> i8 {
        let q = [p.x - self.p0[0], p.y - self.p0[1], p.z - self.p0[2]];
        let det = q[0] * self.n[0] + q[1] * self.n[1] + q[2] * self.n[2];
        let big =
            [p.x, p.y, p.z, self.p0[0], self.p0[1], self.p0[2]].iter().fold(0.0f64, |m, c| m.max(c.abs()));
        let slack = 1e-12 * big * (self.n[0].abs() + self.n[1].abs() + self.n[2].abs());
        let bound =
            ERR * (q[0].abs() * self.perm[0] + q[1].abs() * self.perm[1] + q[2].abs() * self.perm[2]) + slack;
        if det > bound {
            1
        } else if det < -bound {
            -1
        } else {
            0
        }
    }

    /// Whether every point `points[k]` with `use_point(k)` is certainly
    /// strictly on the negative side, in the sense of `Plane::side_robust`,
    /// for points inside the box `within`: one rounding bound for all of them,
    /// from the box (so at least as cautious as `side_robust` per point),
    /// then one dot product per point.
    #[inline]
    pub fn all_below_robust(
        &self,
        points: &[P3],
        within: &super::Aabb,
        use_point: impl Fn(usize) -> bool,
    ) -> bool {
        let mut qmax = [0.0f64; 3];
        let mut big = self.p0.iter().fold(0.0f64, |m, c| m.max(c.abs()));
        for k in 0..3 {
            qmax[k] = (within.max[k] - self.p0[k]).abs().max((within.min[k] - self.p0[k]).abs());
            big = big.max(within.max[k].abs()).max(within.min[k].abs());
        }
        let slack = 1e-12 * big * (self.n[0].abs() + self.n[1].abs() + self.n[2].abs());
        let bound = ERR * (qmax[0] * self.perm[0] + qmax[1] * self.perm[1] + qmax[2] * self.perm[2]) + slack;
        points.iter().enumerate().all(|(k, p)| {
            !use_point(k)
                || (p.x - self.p0[0]) * self.n[0]
                    + (p.y - self.p0[1]) * self.n[1]
                    + (p.z - self.p0[2]) * self.n[2]
                    < -bound
        })
    }

    /// Whether all `points` are certainly strictly on one side.
    #[inline]
    pub fn one_side(&self, points: &[P3]) -> bool {
        let mut first = 0i8;
        for p in points {
            let s = self.side(p);
            if s == 0 || (first != 0 && s != first) {
                return false;
            }
            first = s;
        }
        true
    }
}

/// Whether two triangles certainly do not intersect beyond the vertices they
/// share: the corners of one that are not shared lie certainly strictly on
/// one side of the other's plane. `mask_a[k]` / `mask_b[k]`: corner k is
/// shared. False means "not certain", not "intersecting".
#[inline]
pub fn certainly_apart(
    ta: &[P3; 3],
    pa: &Plane,
    mask_a: [bool; 3],
    tb: &[P3; 3],
    pb: &Plane,
    mask_b: [bool; 3],
) -> bool {
    let pick = |t: &[P3; 3], m: [bool; 3]| {
        let mut out = [P3::origin(); 3];
        let mut n = 0;
        for k in 0..3 {
            if !m[k] {
                out[n] = t[k];
                n += 1;
            }
        }
        (out, n)
    };
    let (fb, nb) = pick(tb, mask_b);
    if nb > 0 && pa.one_side(&fb[..nb]) {
        return true;
    }
    let (fa, na) = pick(ta, mask_a);
    na > 0 && pb.one_side(&fa[..na])
}

/// Whether two triangles sharing the edge u-w, with third corners `x` and
/// `y`, certainly meet only in that edge: `x` and `y` are certainly strictly
/// on opposite sides of the line u-w in a projection onto a coordinate
/// plane. Triangles sharing an edge meet beyond it only when coplanar, and
/// then a projection that is not degenerate keeps sides; a degenerate one
/// makes the signs zero, which are never certain. False means "not certain".
#[inline]
pub fn certainly_opposite_in_plane(u: &P3, w: &P3, x: &P3, y: &P3) -> bool {
    let e = [w.x - u.x, w.y - u.y, w.z - u.z];
    let f = [x.x - u.x, x.y - u.y, x.z - u.z];
    let n = [e[1] * f[2] - e[2] * f[1], e[2] * f[0] - e[0] * f[2], e[0] * f[1] - e[1] * f[0]];
    let drop = if n[0].abs() >= n[1].abs() && n[0].abs() >= n[2].abs() {
        0
    } else if n[1].abs() >= n[2].abs() {
        1
    } else {
        2
    };
    let (i, j) = ((drop + 1) % 3, (drop + 2) % 3);
    let s = |p: &P3| orient2d_sign([u[i], u[j]], [w[i], w[j]], [p[i], p[j]]);
    let (sx, sy) = (s(x), s(y));
    sx != 0 && sy != 0 && sx != sy
}

/// Shewchuk's `ccwerrboundA`, with the unit roundoff taken as `f64::EPSILON`
/// (twice his), so more cautious.
const ERR2: f64 = (3.0 + 16.0 * f64::EPSILON) * f64::EPSILON;

/// Certified sign of orient2d(a, b, c), or 0 when the floating-point value
/// does not settle it (Shewchuk's filter).
#[inline]
pub fn orient2d_sign(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> i8 {
    let l = (a[0] - c[0]) * (b[1] - c[1]);
    let r = (a[1] - c[1]) * (b[0] - c[0]);
    let det = l - r;
    let bound = ERR2 * (l.abs() + r.abs());
    if det > bound {
        1
    } else if det < -bound {
        -1
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use robust::{orient3d, Coord3D};

    /// The one-bound test is never bolder than the per-point test: when it
    /// says "all below", `side_robust` says -1 for each point; and it does
    /// say so often.
    #[test]
    fn all_below_is_at_least_as_cautious_as_side_robust() {
        let mut r = crate::geom::testing::XorShift(99);
        let mut said = 0;
        for _ in 0..20_000 {
            let mut p = || P3::new(r.unit() - 0.5, r.unit() - 0.5, 0.01 * (r.unit() - 0.5));
            let plane = Plane::of(&[p(), p(), p()]);
            let pts = [p(), p(), p(), p(), p(), p()];
            let within = super::super::Aabb::from_points(&pts);
            if plane.all_below_robust(&pts, &within, |_| true) {
                said += 1;
                assert!(pts.iter().all(|q| plane.side_robust(q) == -1));
            }
        }
        assert!(said > 500, "{said}");
    }

    #[test]
    fn agrees_with_orient3d_whenever_it_answers() {
        let c = |p: &P3| Coord3D { x: p.x, y: p.y, z: p.z };
        let mut x = 7u64;
        let mut rnd = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            // Nearly coplanar configurations stress the bound.
            (x % 1000) as f64 * 1e-3 + ((x >> 20) % 3) as f64 * 1e-17
        };
        let mut answered = 0;
        for _ in 0..100_000 {
            let t = [
                P3::new(rnd(), rnd(), 0.0),
                P3::new(rnd(), rnd(), 0.0),
                P3::new(rnd(), rnd(), 1e-16 * rnd()),
            ];
            let p = P3::new(rnd(), rnd(), 1e-16 * (rnd() - 0.5));
            let s = Plane::of(&t).side(&p);
            let exact = orient3d(c(&t[0]), c(&t[1]), c(&t[2]), c(&p));
            if s != 0 {
                answered += 1;
                // orient3d's sign is the opposite of q . n.
                assert_eq!(s as f64, -exact.signum(), "{t:?} {p:?}");
            }
        }
        assert!(answered > 1000);
    }

    #[test]
    fn opposite_in_plane_only_when_the_shared_edge_separates() {
        let mut x = 3u64;
        let mut rnd = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % 9) as f64 - 4.0
        };
        let (mut yes, mut no) = (0, 0);
        for _ in 0..20000 {
            let (u, w, a) =
                (P3::new(rnd(), rnd(), rnd()), P3::new(rnd(), rnd(), rnd()), P3::new(rnd(), rnd(), rnd()));
            // b in the plane of u, w, a (grid points: exact), or not.
            let b = if rnd() > 0.0 {
                u + (w - u) * rnd() + (a - u) * rnd()
            } else {
                P3::new(rnd(), rnd(), rnd())
            };
            if certainly_opposite_in_plane(&u, &w, &a, &b) {
                yes += 1;
                let t1 = [u, w, a];
                let t2 = [w, u, b];
                let shared = crate::geom::Shared::Edge([0, 1], [1, 0]);
                assert!(!crate::geom::triangle_pair_intersects(&t1, &t2, shared), "{u:?} {w:?} {a:?} {b:?}");
            } else {
                no += 1;
            }
        }
        assert!(yes > 1000 && no > 1000, "{yes} {no}");
    }
}
