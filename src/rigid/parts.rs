//! Convex parts of a concave thick-shell piece from its own structure, in
//! place of V-HACD: a shell piece is a union of shell elements (prisms: an
//! outer triangle and its inner copy), so the convex hulls of groups of
//! its elements cover it exactly (a polyhedron lies inside the hull of its
//! vertices) and need no voxels. The groups come from splitting the piece
//! in two at the median of its elements' centroids along their longest
//! extent, again and again (breadth first, at most
//! [`RigidParams::max_convex_parts`] groups), until no group's hull stands
//! off the group by more than [`RigidParams::concavity_depth`] of the
//! piece's size anywhere it is probed ([`shapes::stands_off`]: the centres
//! of its faces and points halfway to their corners; and beside the
//! boundary edges of the group's outer surface, which find a hole in a wide
//! flat group that the face probes miss). A bent chip of 14 vertices took
//! V-HACD 10-13 ms; its parts take microseconds.

use std::collections::VecDeque;

use rapier3d::{
    math::{Pose, Vector},
    parry::{query::PointQuery, shape::Triangle},
    prelude::SharedShape,
};

use super::{shapes, RigidParams};

/// The triangles of a prism [a, b, c, a', b', c'] (outer, inner, three side
/// quads), as local corner indices 0..6, wound outwards for an outward
/// outer triangle.
const PRISM: [[usize; 3]; 8] =
    [[0, 1, 2], [5, 4, 3], [0, 3, 4], [0, 4, 1], [1, 4, 5], [1, 5, 2], [2, 5, 3], [2, 3, 0]];

/// The convex parts of a piece of shell elements `elements` (indices into
/// `points`, m, in the body frame) whose longest extent is `size` (m):
/// the compound of the parts' hulls and their number; `None` if a group's
/// hull cannot be built or encloses no volume (a flat group: elements of
/// zero depth), for the caller to fall back to V-HACD.
pub(crate) fn shell_parts(
    points: &[Vector],
    elements: &[[u32; 6]],
    size: f64,
    params: &RigidParams,
) -> Option<(SharedShape, usize)> {
    if elements.is_empty() {
        return None;
    }
    let corners = |e: usize| elements[e].map(|i| points[i as usize]);
    let centroid: Vec<Vector> =
        (0..elements.len()).map(|e| corners(e).iter().sum::<Vector>() / 6.0).collect();
    let boxes = element_boxes(points, elements);
    let deep = params.concavity_depth * size;
    let max_parts = params.max_convex_parts.max(1) as usize;
    let mut seen = vec![u32::MAX; points.len()];
    let mut queue: VecDeque<Vec<u32>> = VecDeque::from([(0..elements.len() as u32).collect()]);
    let mut parts: Vec<(Pose, SharedShape)> = vec![];
    let mut stamp = 0u32;
    while let Some(group) = queue.pop_front() {
        stamp += 1;
        let mut pts = Vec::with_capacity(3 * group.len() + 3);
        for &e in &group {
            for i in elements[e as usize] {
                if seen[i as usize] != stamp {
                    seen[i as usize] = stamp;
                    pts.push(points[i as usize]);
                }
            }
        }
        let hull = SharedShape::convex_hull(&pts)?;
        let hull_volume = hull.mass_properties(1.0).mass();
        let aabb = hull.compute_local_aabb();
        let solid = hull_volume > 1e-9 * (aabb.maxs - aabb.mins).length().powi(3);
        if !solid {
            return None;
        }
        let splittable = group.len() > 1 && parts.len() + queue.len() + 2 <= max_parts;
        let far = |p: Vector| far_from(points, elements, &boxes, &group, p, deep);
        if splittable
            && (shapes::stands_off(&hull, deep, far) || bridges(points, elements, &group, &hull, far, deep))
        {
            let (first, second) = best_cut(group, &centroid, &boxes);
            queue.push_back(first);
            queue.push_back(second);
        } else {
            parts.push((Pose::IDENTITY, hull));
        }
    }
    let n = parts.len();
    Some((SharedShape::compound(parts), n))
}

/// Per element (a prism over `points`), its bounding box, m: to skip an
/// element whose box is farther than the depth from a probe before
/// measuring its eight triangles.
fn element_boxes(points: &[Vector], elements: &[[u32; 6]]) -> Vec<(Vector, Vector)> {
    elements
        .iter()
        .map(|e| {
            let c = e.map(|i| points[i as usize]);
            (c.iter().fold(c[0], |a, &p| a.min(p)), c.iter().fold(c[0], |a, &p| a.max(p)))
        })
        .collect()
}

/// Whether `p` is farther than `deep` (m) from every element of `group`.
fn far_from(
    points: &[Vector],
    elements: &[[u32; 6]],
    boxes: &[(Vector, Vector)],
    group: &[u32],
    p: Vector,
    deep: f64,
) -> bool {
    group.iter().all(|&e| {
        let e = e as usize;
        let (lo, hi) = boxes[e];
        if (p - p.clamp(lo, hi)).length() > deep {
            return true;
        }
        let c = elements[e].map(|i| points[i as usize]);
        PRISM.iter().all(|t| Triangle::new(c[t[0]], c[t[1]], c[t[2]]).distance_to_local_point(p, true) > deep)
    })
}

/// Whether `hull` (of the elements `group`) bridges a hole or a notch of
/// the group deeper than `deep` (m), probed beside the boundary edges of
/// the group's outer triangles: a quarter more than the depth out from each
/// edge's middle, in its triangle's plane, half way to the inner surface;
/// one inside the hull that is `far` (farther than the depth from the
/// group) lies in what the hull bridges. The probes at the hull's faces
/// ([`shapes::stands_off`]) miss a hole in a wide flat piece: a tile with
/// its middle knocked out.
fn bridges(
    points: &[Vector],
    elements: &[[u32; 6]],
    group: &[u32],
    hull: &SharedShape,
    far: impl Fn(Vector) -> bool,
    deep: f64,
) -> bool {
    // Directed outer edge -> (the triangle's third corner, the edge's inner
    // partners).
    let mut edges = std::collections::HashMap::new();
    for &e in group {
        let c = elements[e as usize];
        for k in 0..3 {
            edges.insert((c[k], c[(k + 1) % 3]), (c[(k + 2) % 3], c[k + 3], c[(k + 1) % 3 + 3]));
        }
    }
    // Whether any probe is out there does not depend on the map's order.
    edges.iter().filter(|(&(u, v), _)| !edges.contains_key(&(v, u))).any(|(&(u, v), &(w, iu, iv))| {
        let [u, v, w, iu, iv] = [u, v, w, iu, iv].map(|i| points[i as usize]);
        let d = v - u;
        let across = (w - u) - d * (d.dot(w - u) / d.length_squared());
        let Some(out) = (-across).try_normalize() else { return false };
        let p = (u + v + iu + iv) * 0.25 + out * (1.25 * deep);
        hull.contains_local_point(p) && far(p)
    })
}

/// The cut of `group` (two or more elements) into two: across one of the
/// three axes, between two elements whose centroids differ along it, where
/// the halves' bounding boxes (`boxes`, m) have the least volume in all (a
/// bent strip is cut at its fold, an L at its inner corner); among equal
/// volumes (to 1e-9), the most even. A group whose centroids all coincide
/// is halved by index.
fn best_cut(mut group: Vec<u32>, centroid: &[Vector], boxes: &[(Vector, Vector)]) -> (Vec<u32>, Vec<u32>) {
    let volume = |(lo, hi): (Vector, Vector)| (hi - lo).max(Vector::ZERO).element_product();
    let join = |a: (Vector, Vector), b: (Vector, Vector)| (a.0.min(b.0), a.1.max(b.1));
    let empty = (Vector::splat(f64::INFINITY), Vector::splat(f64::NEG_INFINITY));
    let n = group.len();
    // (volume, unevenness, axis, cut index)
    let mut best: Option<(f64, usize, usize, usize)> = None;
    for axis in 0..3 {
        let key = |e: u32| centroid[e as usize][axis];
        group.sort_by(|&a, &b| key(a).total_cmp(&key(b)).then(a.cmp(&b)));
        let mut suffix = vec![empty; n + 1];
        for i in (0..n).rev() {
            suffix[i] = join(suffix[i + 1], boxes[group[i] as usize]);
        }
        let mut prefix = empty;
        for i in 1..n {
            prefix = join(prefix, boxes[group[i - 1] as usize]);
            if key(group[i - 1]) >= key(group[i]) {
                continue;
            }
            let v = volume(prefix) + volume(suffix[i]);
            let uneven = i.abs_diff(n - i);
            let better = match best {
                None => true,
                Some((bv, bu, _, _)) => {
                    if (v - bv).abs() <= 1e-9 * v.max(bv) {
                        uneven < bu
                    } else {
                        v < bv
                    }
                }
            };
            if better {
                best = Some((v, uneven, axis, i));
            }
        }
    }
    let (axis, at) = best.map_or((0, n / 2), |b| (b.2, b.3));
    let key = |e: u32| centroid[e as usize][axis];
    group.sort_by(|&a, &b| key(a).total_cmp(&key(b)).then(a.cmp(&b)));
    let second = group.split_off(at);
    (group, second)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A strip of `k` shell element pairs (two triangles per unit square)
    /// along x, 0.1 thick (the inner copy along each vertex's normal), its
    /// second half turned up by `angle` (rad) about the line x = k / 2.
    fn bent_strip(k: usize, angle: f64) -> (Vec<Vector>, Vec<[u32; 6]>) {
        let half = k as f64 / 2.0;
        let turned = Vector::new(-angle.sin(), 0.0, angle.cos());
        let (mut outer, mut normals) = (vec![], vec![]);
        for i in 0..=k {
            for y in [0.0, 1.0] {
                let d = i as f64 - half;
                outer.push(if d <= 0.0 {
                    Vector::new(i as f64, y, 0.0)
                } else {
                    Vector::new(half + d * angle.cos(), y, d * angle.sin())
                });
                normals.push(match d.total_cmp(&0.0) {
                    std::cmp::Ordering::Less => Vector::Z,
                    std::cmp::Ordering::Equal => (Vector::Z + turned).normalize(),
                    std::cmp::Ordering::Greater => turned,
                });
            }
        }
        let n = outer.len() as u32;
        let mut points = outer.clone();
        points.extend(outer.iter().zip(&normals).map(|(p, m)| *p - *m * 0.1));
        let mut elements = vec![];
        for i in 0..k as u32 {
            let (a, b, c, d) = (2 * i, 2 * i + 2, 2 * i + 3, 2 * i + 1);
            for [p, q, r] in [[a, b, c], [a, c, d]] {
                elements.push([p, q, r, p + n, q + n, r + n]);
            }
        }
        (points, elements)
    }

    #[test]
    fn a_flat_strip_is_one_part_and_a_folded_one_splits_at_its_fold() {
        let params = RigidParams::default();
        let (points, elements) = bent_strip(8, 0.0);
        assert_eq!(shell_parts(&points, &elements, 8.0, &params).unwrap().1, 1);
        // Turned up by 90 degrees: an L in section, split at the fold.
        let (points, elements) = bent_strip(8, std::f64::consts::FRAC_PI_2);
        let (shape, n) = shell_parts(&points, &elements, 8.0, &params).unwrap();
        assert_eq!(n, 2, "two flat arms");
        let parts = shape.as_compound().unwrap().shapes();
        // The L's hull holds its inside corner; no part does.
        let corner = Vector::new(3.0, 0.5, 1.0);
        assert!(SharedShape::convex_hull(&points).unwrap().contains_local_point(corner));
        assert!(parts.iter().all(|(_, s)| !s.contains_local_point(corner)));
        // Every point of the piece is in a part.
        for p in &points {
            assert!(parts.iter().any(|(_, s)| s.distance_to_local_point(*p, true) < 1e-9), "{p:?}");
        }
        // Shallower folds: a 20-degree one still splits (its hull stands
        // 0.35 off over 8 m, beyond 3%; boxes of a tilted arm are not tight,
        // so the cut may miss the fold by an element and take a third
        // part), a 2-degree one does not.
        let (points, elements) = bent_strip(8, 20f64.to_radians());
        let n = shell_parts(&points, &elements, 8.0, &params).unwrap().1;
        assert!((2..=3).contains(&n), "{n}");
        let (points, elements) = bent_strip(8, 2f64.to_radians());
        assert_eq!(shell_parts(&points, &elements, 8.0, &params).unwrap().1, 1);
    }

    /// A flat square frame: the cells of a `k` x `k` grid of unit squares
    /// without the middle `hole` x `hole`, 0.1 thick.
    fn frame(k: usize, hole: usize) -> (Vec<Vector>, Vec<[u32; 6]>) {
        let lo = (k - hole) / 2;
        plate_with_hole(k, hole, (lo, lo))
    }

    /// The same with the hole's first cell at `at`.
    fn plate_with_hole(k: usize, hole: usize, at: (usize, usize)) -> (Vec<Vector>, Vec<[u32; 6]>) {
        let id = |i: usize, j: usize| (j * (k + 1) + i) as u32;
        let mut outer = vec![];
        for j in 0..=k {
            for i in 0..=k {
                outer.push(Vector::new(i as f64, j as f64, 0.0));
            }
        }
        let n = outer.len() as u32;
        let mut points = outer.clone();
        points.extend(outer.iter().map(|p| *p - Vector::new(0.0, 0.0, 0.1)));
        let mut elements = vec![];
        for j in 0..k {
            for i in 0..k {
                if (at.0..at.0 + hole).contains(&i) && (at.1..at.1 + hole).contains(&j) {
                    continue;
                }
                let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
                for [p, q, r] in [[a, b, c], [a, c, d]] {
                    elements.push([p, q, r, p + n, q + n, r + n]);
                }
            }
        }
        (points, elements)
    }

    #[test]
    fn no_part_covers_the_hole_of_a_frame() {
        let (points, elements) = frame(10, 6);
        let (shape, n) = shell_parts(&points, &elements, 10.0, &RigidParams::default()).unwrap();
        let parts = shape.as_compound().unwrap().shapes();
        for (x, y) in [(5.0, 5.0), (3.5, 3.5), (6.5, 3.5), (3.5, 6.5), (6.5, 6.5), (5.0, 2.5)] {
            let p = Vector::new(x, y, -0.05);
            assert!(parts.iter().all(|(_, s)| !s.contains_local_point(p)), "{p:?} in one of {n} parts");
        }
        assert!(n <= 8, "four sides, each perhaps cut once: {n}");
    }

    /// A small hole in a wide plate (3 x 3 of 30 x 30 cells, off its
    /// centre: its middle is 1.5 from the rim, beyond 3% of 30) is not
    /// bridged: the probes at the hull's faces (its top and bottom, at their
    /// centre and halfway to their corners, and the thin sides) missed it;
    /// the centre of its boundary loop does not.
    #[test]
    fn no_part_covers_a_small_hole_in_a_wide_plate() {
        let (points, elements) = plate_with_hole(30, 3, (5, 20));
        let (shape, n) = shell_parts(&points, &elements, 30.0, &RigidParams::default()).unwrap();
        let parts = shape.as_compound().unwrap().shapes();
        let p = Vector::new(6.5, 21.5, -0.05);
        assert!(
            parts.iter().all(|(_, s)| !s.contains_local_point(p)),
            "the hole's centre is in one of {n} parts"
        );
        // A hole within the depth (1 cell, 0.5 from the rim) may be bridged.
        let (points, elements) = frame(31, 1);
        assert_eq!(shell_parts(&points, &elements, 31.0, &RigidParams::default()).unwrap().1, 1);
    }

    #[test]
    fn the_part_budget_holds_and_a_flat_group_falls_back() {
        let (points, elements) = bent_strip(8, std::f64::consts::FRAC_PI_2);
        let one = RigidParams { max_convex_parts: 1, ..RigidParams::default() };
        assert_eq!(shell_parts(&points, &elements, 8.0, &one).unwrap().1, 1);
        // Zero depth: the inner copy is the outer surface, no hull.
        let (mut flat, elements) = bent_strip(8, 0.0);
        let h = flat.len() / 2;
        for i in 0..h {
            flat[h + i] = flat[i];
        }
        assert!(shell_parts(&flat, &elements, 8.0, &RigidParams::default()).is_none());
        assert!(shell_parts(&flat, &[], 8.0, &RigidParams::default()).is_none());
    }
}
