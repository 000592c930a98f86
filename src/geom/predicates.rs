//! Exact triangle and segment intersection tests.
//!
//! Every decision is taken from the signs of `orient3d`/`orient2d`, evaluated
//! with Shewchuk's adaptive-precision arithmetic (the `robust` crate), so the
//! answers are exact for the `f64` inputs: no epsilon, no false negatives from
//! round-off. All sets are closed: touching counts as intersecting.

use robust::{orient2d, orient3d, Coord, Coord3D};

use super::P3;

#[inline]
fn c3(p: &P3) -> Coord3D<f64> {
    Coord3D { x: p.x, y: p.y, z: p.z }
}

#[inline]
fn o3(a: &P3, b: &P3, c: &P3, d: &P3) -> f64 {
    orient3d(c3(a), c3(b), c3(c), c3(d))
}

/// Projection onto the coordinate plane that drops axis `drop`.
#[inline]
fn c2(p: &P3, drop: usize) -> Coord<f64> {
    match drop {
        0 => Coord { x: p.y, y: p.z },
        1 => Coord { x: p.z, y: p.x },
        _ => Coord { x: p.x, y: p.y },
    }
}

#[inline]
fn o2(a: &P3, b: &P3, c: &P3, drop: usize) -> f64 {
    orient2d(c2(a, drop), c2(b, drop), c2(c, drop))
}

/// The axis along which the triangle's normal is largest: dropping it gives a
/// non-degenerate projection of the triangle's plane.
fn dominant_axis(p: &P3, q: &P3, r: &P3) -> usize {
    let n = (q - p).cross(&(r - p));
    let (x, y, z) = (n.x.abs(), n.y.abs(), n.z.abs());
    if x >= y && x >= z {
        0
    } else if y >= z {
        1
    } else {
        2
    }
}

#[inline]
fn same_sign_closed(a: f64, b: f64, c: f64) -> bool {
    (a >= 0.0 && b >= 0.0 && c >= 0.0) || (a <= 0.0 && b <= 0.0 && c <= 0.0)
}

/// Closed 2D point-in-triangle test in projection `drop`.
fn point_in_tri_2d(a: &P3, p: &P3, q: &P3, r: &P3, drop: usize) -> bool {
    same_sign_closed(o2(p, q, a, drop), o2(q, r, a, drop), o2(r, p, a, drop))
}

/// Closed 2D segment-segment intersection in projection `drop`.
fn seg_seg_2d(a: &P3, b: &P3, c: &P3, d: &P3, drop: usize) -> bool {
    let d1 = o2(c, d, a, drop);
    let d2 = o2(c, d, b, drop);
    let d3 = o2(a, b, c, drop);
    let d4 = o2(a, b, d, drop);
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    let on = |p: &P3, q: &P3, x: &P3| {
        let (p2, q2, x2) = (c2(p, drop), c2(q, drop), c2(x, drop));
        x2.x >= p2.x.min(q2.x) && x2.x <= p2.x.max(q2.x) && x2.y >= p2.y.min(q2.y) && x2.y <= p2.y.max(q2.y)
    };
    (d1 == 0.0 && on(c, d, a))
        || (d2 == 0.0 && on(c, d, b))
        || (d3 == 0.0 && on(a, b, c))
        || (d4 == 0.0 && on(a, b, d))
}

fn coplanar_seg_tri(a: &P3, b: &P3, p: &P3, q: &P3, r: &P3) -> bool {
    let drop = dominant_axis(p, q, r);
    point_in_tri_2d(a, p, q, r, drop)
        || point_in_tri_2d(b, p, q, r, drop)
        || seg_seg_2d(a, b, p, q, drop)
        || seg_seg_2d(a, b, q, r, drop)
        || seg_seg_2d(a, b, r, p, drop)
}

/// Whether the closed segment `a`-`b` meets the closed triangle `t`. Exact.
pub fn segment_triangle_intersect(a: &P3, b: &P3, t: &[P3; 3]) -> bool {
    let [p, q, r] = t;
    let da = o3(p, q, r, a);
    let db = o3(p, q, r, b);
    if (da > 0.0 && db > 0.0) || (da < 0.0 && db < 0.0) {
        return false;
    }
    if da == 0.0 && db == 0.0 {
        return coplanar_seg_tri(a, b, p, q, r);
    }
    // The segment crosses or touches the plane; does its line pass through t?
    same_sign_closed(o3(a, b, p, q), o3(a, b, q, r), o3(a, b, r, p))
}

/// Whether two closed triangles share at least one point. Exact.
///
/// The plane-side signs of each triangle's corners against the other's plane
/// are computed once and reject most pairs (Moller's early-out, with exact
/// signs). When no corner lies on the other plane, Devillers and Guigue's
/// test decides with two more orientations (their "Faster
/// triangle-triangle intersection tests", 2002): each triangle crosses the
/// other's plane in a segment on the planes' common line, and the two
/// segments overlap exactly when two orientations of corner pairs allow it.
/// Any zero sign (touching, coplanar or degenerate triangles) goes to the
/// edge-by-edge test instead.
pub fn triangles_intersect(t1: &[P3; 3], t2: &[P3; 3]) -> bool {
    let s2 = [
        o3(&t1[0], &t1[1], &t1[2], &t2[0]),
        o3(&t1[0], &t1[1], &t1[2], &t2[1]),
        o3(&t1[0], &t1[1], &t1[2], &t2[2]),
    ];
    if one_side(&s2) {
        return false;
    }
    let s1 = [
        o3(&t2[0], &t2[1], &t2[2], &t1[0]),
        o3(&t2[0], &t2[1], &t2[2], &t1[1]),
        o3(&t2[0], &t2[1], &t2[2], &t1[2]),
    ];
    if one_side(&s1) {
        return false;
    }
    if s1.iter().chain(&s2).any(|&s| s == 0.0) {
        return triangles_intersect_by_edges(t1, t2, s1, s2);
    }
    devillers_guigue(t1, t2, s1, s2)
}

/// Devillers and Guigue's test for two triangles whose corners all lie
/// strictly off the other's plane, each triangle with corners on both sides
/// (`s1`, `s2` as in [`triangles_intersect_by_edges`], all nonzero).
fn devillers_guigue(t1: &[P3; 3], t2: &[P3; 3], s1: [f64; 3], s2: [f64; 3]) -> bool {
    // `side(a, b, c, d)`: the sign of (d - a) . ((b - a) x (c - a)), their
    // orientation; `orient3d` has the opposite sign.
    let side = |a: &P3, b: &P3, c: &P3, d: &P3| -o3(a, b, c, d);
    // Their CHECK_MIN_MAX, on triangles in canonical order: p1 alone on the
    // positive side of t2's plane, p2 alone on the positive side of t1's.
    let overlap = |p1: &P3, q1: &P3, r1: &P3, p2: &P3, q2: &P3, r2: &P3| {
        side(q1, p2, p1, q2) <= 0.0 && side(p1, p2, r1, r2) <= 0.0
    };
    // Signs in their convention (side of the other plane): minus orient3d.
    let d1 = s1.map(|s| -s);
    let d2 = s2.map(|s| -s);
    // Rotate t1 so that its lone corner comes first; if that corner is on
    // the negative side, t2 is taken in the other orientation (q2 <-> r2).
    let lone = |d: [f64; 3]| -> usize {
        if (d[0] > 0.0) == (d[1] > 0.0) {
            2
        } else if (d[0] > 0.0) == (d[2] > 0.0) {
            1
        } else {
            0
        }
    };
    let i = lone(d1);
    let (p1, q1, r1) = (&t1[i], &t1[(i + 1) % 3], &t1[(i + 2) % 3]);
    let (q2i, r2i) = if d1[i] > 0.0 { (1, 2) } else { (2, 1) };
    let (p2, q2, r2) = (&t2[0], &t2[q2i], &t2[r2i]);
    let (dp2, dq2, dr2) = (d2[0], d2[q2i], d2[r2i]);
    // Their TRI_TRI_3D: rotate t2 so that its lone corner comes first, and
    // take t1 in the other orientation (q1 <-> r1) when that corner is on
    // the negative side.
    if dp2 > 0.0 {
        if dq2 > 0.0 {
            overlap(p1, r1, q1, r2, p2, q2)
        } else if dr2 > 0.0 {
            overlap(p1, r1, q1, q2, r2, p2)
        } else {
            overlap(p1, q1, r1, p2, q2, r2)
        }
    } else if dq2 < 0.0 {
        overlap(p1, q1, r1, r2, p2, q2)
    } else if dr2 < 0.0 {
        overlap(p1, q1, r1, q2, r2, p2)
    } else {
        overlap(p1, r1, q1, p2, q2, r2)
    }
}

/// The general case of [`triangles_intersect`], for any signs: two
/// triangles meet exactly when an edge of one meets the other triangle (the
/// ends of their intersection lie on the boundary of one of them). `s1`:
/// `orient3d` of t2's plane with each corner of t1, `s2` the converse.
fn triangles_intersect_by_edges(t1: &[P3; 3], t2: &[P3; 3], s1: [f64; 3], s2: [f64; 3]) -> bool {
    if s2 == [0.0; 3] {
        // Coplanar: an edge of one crosses the other, or one contains the other.
        return (0..3).any(|k| {
            coplanar_seg_tri(&t1[k], &t1[(k + 1) % 3], &t2[0], &t2[1], &t2[2])
                || coplanar_seg_tri(&t2[k], &t2[(k + 1) % 3], &t1[0], &t1[1], &t1[2])
        });
    }
    for k in 0..3 {
        let (a, b) = (k, (k + 1) % 3);
        if straddles(s1[a], s1[b]) && edge_through(&t1[a], &t1[b], t2, s1[a], s1[b]) {
            return true;
        }
        if straddles(s2[a], s2[b]) && edge_through(&t2[a], &t2[b], t1, s2[a], s2[b]) {
            return true;
        }
    }
    false
}

/// All three signs strictly positive or strictly negative.
#[inline]
fn one_side(s: &[f64; 3]) -> bool {
    (s[0] > 0.0 && s[1] > 0.0 && s[2] > 0.0) || (s[0] < 0.0 && s[1] < 0.0 && s[2] < 0.0)
}

/// The segment's ends are not strictly on one side of the plane.
#[inline]
fn straddles(da: f64, db: f64) -> bool {
    !((da > 0.0 && db > 0.0) || (da < 0.0 && db < 0.0))
}

/// Segment a-b, whose ends have plane signs `da`, `db` (not strictly on one
/// side of `t`'s plane), meets `t`.
#[inline]
fn edge_through(a: &P3, b: &P3, t: &[P3; 3], da: f64, db: f64) -> bool {
    if da == 0.0 && db == 0.0 {
        return coplanar_seg_tri(a, b, &t[0], &t[1], &t[2]);
    }
    same_sign_closed(o3(a, b, &t[0], &t[1]), o3(a, b, &t[1], &t[2]), o3(a, b, &t[2], &t[0]))
}

/// The mesh feature two triangles share, in their local corner indices.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shared {
    /// No common vertex.
    None,
    /// One common vertex: corner `.0` of the first is corner `.1` of the second.
    Vertex(usize, usize),
    /// A common edge: corners `.0` of the first and `.1` of the second are the
    /// same two vertices, in that order.
    Edge([usize; 2], [usize; 2]),
    /// All three vertices shared (a duplicated triangle).
    All,
}

impl Shared {
    /// The shared feature of two index triangles.
    pub fn of(a: &[u32; 3], b: &[u32; 3]) -> Shared {
        let mut pairs = [(0usize, 0usize); 3];
        let mut n = 0;
        for i in 0..3 {
            for j in 0..3 {
                if a[i] == b[j] {
                    pairs[n] = (i, j);
                    n += 1;
                }
            }
        }
        match n {
            0 => Shared::None,
            1 => Shared::Vertex(pairs[0].0, pairs[0].1),
            2 => Shared::Edge([pairs[0].0, pairs[1].0], [pairs[0].1, pairs[1].1]),
            _ => Shared::All,
        }
    }
}

/// Whether the closed direction `u - v` lies in the closed wedge of triangle
/// `(v, c, d)` at `v`, all four points being coplanar.
fn ray_in_wedge(v: &P3, u: &P3, c: &P3, d: &P3) -> bool {
    let drop = dominant_axis(v, c, d);
    let s = o2(v, c, d, drop);
    let s1 = o2(v, c, u, drop);
    let s2 = o2(v, u, d, drop);
    if s > 0.0 {
        if s1 < 0.0 || s2 < 0.0 {
            return false;
        }
    } else if s1 > 0.0 || s2 > 0.0 {
        return false;
    }
    // On a boundary ray: make sure it is that ray and not its opposite.
    if s1 == 0.0 && (u - v).dot(&(c - v)) <= 0.0 {
        return false;
    }
    if s2 == 0.0 && (u - v).dot(&(d - v)) <= 0.0 {
        return false;
    }
    true
}

/// Whether two triangles of one mesh intersect beyond the feature they share.
///
/// Adjacent triangles touch by construction; that contact is not a collision.
/// What still counts: for a shared vertex, any other common point (the
/// non-shared edges are tested against the other triangle, and in the coplanar
/// case the edges at the shared vertex against the other's wedge); for a shared
/// edge, a fold (coplanar, with both third vertices on the same side).
pub fn triangle_pair_intersects(t1: &[P3; 3], t2: &[P3; 3], shared: Shared) -> bool {
    match shared {
        Shared::None => triangles_intersect(t1, t2),
        Shared::All => true,
        Shared::Vertex(i, j) => {
            let (a, b) = (&t1[(i + 1) % 3], &t1[(i + 2) % 3]);
            let (c, d) = (&t2[(j + 1) % 3], &t2[(j + 2) % 3]);
            let v = &t1[i];
            // If a and b lie strictly on one side of t2's plane, t1 meets that
            // plane only at v (t1 is the hull of v, a, b): nothing beyond v.
            // Likewise c, d against t1's plane. This settles most pairs with
            // two orientation tests.
            let (da, db) = (o3(&t2[0], &t2[1], &t2[2], a), o3(&t2[0], &t2[1], &t2[2], b));
            if (da > 0.0 && db > 0.0) || (da < 0.0 && db < 0.0) {
                return false;
            }
            let (dc, dd) = (o3(&t1[0], &t1[1], &t1[2], c), o3(&t1[0], &t1[1], &t1[2], d));
            if (dc > 0.0 && dd > 0.0) || (dc < 0.0 && dd < 0.0) {
                return false;
            }
            if segment_triangle_intersect(a, b, t2) || segment_triangle_intersect(c, d, t1) {
                return true;
            }
            // An edge at v can enter the other triangle only if it lies in its plane.
            (da == 0.0 && ray_in_wedge(v, a, c, d))
                || (db == 0.0 && ray_in_wedge(v, b, c, d))
                || (dc == 0.0 && ray_in_wedge(v, c, a, b))
                || (dd == 0.0 && ray_in_wedge(v, d, a, b))
        }
        Shared::Edge(e1, _) => {
            let (u, w) = (&t1[e1[0]], &t1[e1[1]]);
            let a = &t1[3 - e1[0] - e1[1]];
            let b = t2
                .iter()
                .find(|p| *p != u && *p != w)
                .expect("a triangle sharing an edge has a third vertex");
            if o3(u, w, a, b) != 0.0 {
                return false;
            }
            let drop = dominant_axis(u, w, a);
            let sa = o2(u, w, a, drop);
            let sb = o2(u, w, b, drop);
            (sa > 0.0 && sb > 0.0) || (sa < 0.0 && sb < 0.0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64, y: f64, z: f64) -> P3 {
        P3::new(x, y, z)
    }

    /// Devillers-Guigue decides exactly as the edge-by-edge test, on random
    /// pairs (many crossing, many near misses) and on pairs with corners on
    /// a coarse grid (exact ties: touching, coplanar, degenerate), in both
    /// argument orders.
    #[test]
    fn devillers_guigue_agrees_with_the_edge_test() {
        let mut x = crate::geom::testing::XorShift(0x853c49e6748fea9b);
        let mut next = || x.unit();
        let (mut hits, mut fast) = (0, 0);
        for case in 0..200_000 {
            let grid = case % 4 == 0;
            let mut pt = |scale: f64| {
                let mut c = [next(), next(), next()].map(|v| scale * (2.0 * v - 1.0));
                if grid {
                    c = c.map(|v| (v * 3.0).round() / 3.0);
                }
                P3::new(c[0], c[1], c[2])
            };
            let t1 = [pt(1.0), pt(1.0), pt(1.0)];
            let t2 = [pt(1.0), pt(1.0), pt(1.0)];
            let s2 = [0, 1, 2].map(|k| o3(&t1[0], &t1[1], &t1[2], &t2[k]));
            let s1 = [0, 1, 2].map(|k| o3(&t2[0], &t2[1], &t2[2], &t1[k]));
            let want = !one_side(&s1) && !one_side(&s2) && triangles_intersect_by_edges(&t1, &t2, s1, s2);
            let got = triangles_intersect(&t1, &t2);
            assert_eq!(got, want, "case {case}: {t1:?} {t2:?}");
            let ref_swapped = {
                let r2 = [0, 1, 2].map(|k| o3(&t2[0], &t2[1], &t2[2], &t1[k]));
                let r1 = [0, 1, 2].map(|k| o3(&t1[0], &t1[1], &t1[2], &t2[k]));
                !one_side(&r1) && !one_side(&r2) && triangles_intersect_by_edges(&t2, &t1, r1, r2)
            };
            // (The edge test is not symmetric for a degenerate triangle.)
            assert_eq!(triangles_intersect(&t2, &t1), ref_swapped, "case {case}, swapped");
            hits += want as usize;
            fast += s1.iter().chain(&s2).all(|&s| s != 0.0) as usize;
        }
        assert!(hits > 20_000 && fast > 100_000, "{hits} intersecting, {fast} on the fast path");
    }

    #[test]
    fn crossing_triangles() {
        let t1 = [p(0., 0., 0.), p(1., 0., 0.), p(0., 1., 0.)];
        let t2 = [p(0.2, 0.2, -1.), p(0.2, 0.2, 1.), p(5., 5., 0.5)];
        assert!(triangles_intersect(&t1, &t2));
        let t3 = [p(0.2, 0.2, 0.1), p(0.3, 0.2, 1.), p(5., 5., 0.5)];
        assert!(!triangles_intersect(&t1, &t3));
    }

    #[test]
    fn coplanar_containment_and_touching() {
        let big = [p(0., 0., 0.), p(10., 0., 0.), p(0., 10., 0.)];
        let small = [p(1., 1., 0.), p(2., 1., 0.), p(1., 2., 0.)];
        assert!(triangles_intersect(&big, &small));
        let apart = [p(11., 11., 0.), p(12., 11., 0.), p(11., 12., 0.)];
        assert!(!triangles_intersect(&big, &apart));
        // Touching at a single point counts (closed sets).
        let touch = [p(10., 0., 0.), p(11., 0., 0.), p(10., 1., 0.)];
        assert!(triangles_intersect(&big, &touch));
    }

    #[test]
    fn adjacent_flat_fan_is_not_a_collision() {
        // Four coplanar triangles around the origin.
        let o = p(0., 0., 0.);
        let r = [p(1., 0., 0.), p(0., 1., 0.), p(-1., 0., 0.), p(0., -1., 0.)];
        let t = |i: usize| [o, r[i], r[(i + 1) % 4]];
        // Opposite triangles share only the centre vertex.
        assert!(!triangle_pair_intersects(&t(0), &t(2), Shared::Vertex(0, 0)));
        // Neighbours share an edge (o, r1): corners (0,2) of t0 and (0,1) of t1.
        assert!(!triangle_pair_intersects(&t(0), &t(1), Shared::Edge([0, 2], [0, 1])));
    }

    #[test]
    fn fold_over_a_shared_edge_is_a_collision() {
        let t1 = [p(0., 0., 0.), p(1., 0., 0.), p(0.5, 1., 0.)];
        let t2 = [p(1., 0., 0.), p(0., 0., 0.), p(0.5, 0.5, 0.)];
        assert!(triangle_pair_intersects(&t1, &t2, Shared::Edge([0, 1], [1, 0])));
        // Bent, not folded.
        let t3 = [p(1., 0., 0.), p(0., 0., 0.), p(0.5, -1., 0.3)];
        assert!(!triangle_pair_intersects(&t1, &t3, Shared::Edge([0, 1], [1, 0])));
    }

    #[test]
    fn shared_vertex_penetration_is_a_collision() {
        let t1 = [p(0., 0., 0.), p(1., 0., 0.), p(0., 1., 0.)];
        // Shares the origin and pierces t1 with its far edge.
        let t2 = [p(0., 0., 0.), p(0.3, 0.3, -1.), p(0.3, 0.3, 1.)];
        assert!(triangle_pair_intersects(&t1, &t2, Shared::Vertex(0, 0)));
        // Shares the origin, leaves upward.
        let t3 = [p(0., 0., 0.), p(-1., 0., 1.), p(0., -1., 1.)];
        assert!(!triangle_pair_intersects(&t1, &t3, Shared::Vertex(0, 0)));
        // Coplanar, overlapping wedge at the shared vertex.
        let t4 = [p(0., 0., 0.), p(1., 1., 0.), p(-1., 1., 0.)];
        assert!(triangle_pair_intersects(&t1, &t4, Shared::Vertex(0, 0)));
    }

    #[test]
    fn fast_test_agrees_with_edge_tests() {
        // Pseudo-random triangles in a small box: the early-out version must
        // agree with the plain six-edge definition.
        let mut x = 12345u64;
        let mut rnd = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            // Coarse values make coplanar and touching cases common.
            ((x % 5) as f64) * 0.5
        };
        let mut hits = 0;
        for _ in 0..20000 {
            let t1 = [p(rnd(), rnd(), rnd()), p(rnd(), rnd(), rnd()), p(rnd(), rnd(), rnd())];
            let t2 = [p(rnd(), rnd(), rnd()), p(rnd(), rnd(), rnd()), p(rnd(), rnd(), rnd())];
            let slow = (0..3).any(|k| {
                segment_triangle_intersect(&t1[k], &t1[(k + 1) % 3], &t2)
                    || segment_triangle_intersect(&t2[k], &t2[(k + 1) % 3], &t1)
            });
            let n1 = (t1[1] - t1[0]).cross(&(t1[2] - t1[0])).norm();
            let n2 = (t2[1] - t2[0]).cross(&(t2[2] - t2[0])).norm();
            if n1 == 0.0 || n2 == 0.0 {
                continue; // degenerate triangles are cleaned away before any test
            }
            assert_eq!(triangles_intersect(&t1, &t2), slow, "{t1:?} {t2:?}");
            hits += slow as u32;
        }
        assert!(hits > 1000, "the sample exercises intersections ({hits})");
    }

    #[test]
    fn shared_vertex_rule_agrees_with_the_definition() {
        // For triangles sharing exactly one vertex, "intersect beyond v" means
        // some point other than v is common. Check the fast rule against a
        // dense sampling of that definition on random coarse-grid triangles.
        let mut x = 99u64;
        let mut rnd = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            ((x % 5) as f64) - 2.0
        };
        let mut positives = 0;
        for _ in 0..5000 {
            let v = p(0., 0., 0.);
            let t1 = [v, p(rnd(), rnd(), rnd()), p(rnd(), rnd(), rnd())];
            let t2 = [v, p(rnd(), rnd(), rnd()), p(rnd(), rnd(), rnd())];
            let area = |t: &[P3; 3]| (t[1] - t[0]).cross(&(t[2] - t[0])).norm();
            if area(&t1) == 0.0 || area(&t2) == 0.0 || t1[1..].iter().any(|q| t2.contains(q)) {
                continue;
            }
            // Reference: shrink t1 and t2 away from v (drop a tiny corner at v) and
            // test the remaining parts with the plain closed test.
            let cut = |t: &[P3; 3], s: f64| {
                let (a, b) = (t[1], t[2]);
                let a0 = P3::from(v.coords + (a - v) * s);
                let b0 = P3::from(v.coords + (b - v) * s);
                [[a0, a, b], [a0, b, b0]]
            };
            let s = 1.0 / 1024.0;
            let reference = cut(&t1, s).iter().any(|x| triangles_intersect(x, &t2))
                || cut(&t2, s).iter().any(|y| triangles_intersect(&t1, y));
            let got = triangle_pair_intersects(&t1, &t2, Shared::Vertex(0, 0));
            assert_eq!(got, reference, "{t1:?} {t2:?}");
            positives += got as u32;
        }
        assert!(positives > 100, "{positives}");
    }

    #[test]
    fn shared_detection() {
        assert_eq!(Shared::of(&[0, 1, 2], &[3, 4, 5]), Shared::None);
        assert_eq!(Shared::of(&[0, 1, 2], &[2, 4, 5]), Shared::Vertex(2, 0));
        assert_eq!(Shared::of(&[0, 1, 2], &[1, 0, 5]), Shared::Edge([0, 1], [1, 0]));
    }
}
