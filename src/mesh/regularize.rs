//! Regularisation of a tessellation for simulation: long edges split, short
//! edges collapsed, and flat edges flipped towards Delaunay, so that edge
//! lengths end up between about 0.4 and 1.33 times a target length.
//!
//! Why: the explicit spring integrator's stable step is proportional to the
//! shortest edge (a sliver or a tiny triangle sets it for the whole object),
//! and fracture needs edges no longer than its resolution. Splitting alone
//! (longest-edge bisection) leaves slivers where long thin triangles were;
//! collapsing the short edges and flipping removes them.
//!
//! Shape is kept: collapses only happen where the surface is locally flat or
//! along a feature line (sharp edges, dihedral angle above 30 degrees, and
//! boundaries), feature corners never move, no triangle normal may turn by
//! more than 20 degrees, and flips only happen across edges whose two
//! triangles are within 2 degrees of coplanar. Topology is kept: a collapse
//! must satisfy the link condition (the two vertices share exactly the
//! neighbours of the edge's triangles). Deterministic: edges are processed
//! in order of length, ties by index.

use std::collections::HashMap;

use super::{clean::edge_key, subdivide::subdivide, TriMesh};
use crate::geom::{P3, V3};

const FEATURE_COS: f64 = 0.866_025_403_784_438_6; // cos 30 degrees
const TURN_COS: f64 = 0.939_692_620_785_908_4; // cos 20 degrees
const FLAT_COS: f64 = 0.999_390_827_019_095_7; // cos 2 degrees

fn normal(m: &TriMesh, t: [u32; 3]) -> V3 {
    let [a, b, c] = t.map(|i| m.positions[i as usize]);
    (b - a).cross(&(c - a))
}

fn unit(v: V3) -> Option<V3> {
    let n = v.norm();
    (n > 0.0).then(|| v / n)
}

/// Edge -> triangles map of the current mesh.
fn edge_map(m: &TriMesh) -> HashMap<(u32, u32), Vec<u32>> {
    let mut e: HashMap<(u32, u32), Vec<u32>> = HashMap::with_capacity(m.triangles.len() * 2);
    for (ti, t) in m.triangles.iter().enumerate() {
        for k in 0..3 {
            e.entry(edge_key(t[k], t[(k + 1) % 3])).or_default().push(ti as u32);
        }
    }
    e
}

/// Per vertex: number of feature edges (sharp or boundary) at it.
fn feature_degree(m: &TriMesh, edges: &HashMap<(u32, u32), Vec<u32>>) -> (Vec<u32>, Vec<bool>) {
    let mut deg = vec![0u32; m.positions.len()];
    let mut boundary = vec![false; m.positions.len()];
    for (&(a, b), ts) in edges {
        let feature = match ts.as_slice() {
            [t] => {
                boundary[a as usize] = true;
                boundary[b as usize] = true;
                let _ = t;
                true
            }
            [t1, t2] => {
                let n1 = unit(normal(m, m.triangles[*t1 as usize]));
                let n2 = unit(normal(m, m.triangles[*t2 as usize]));
                match (n1, n2) {
                    (Some(n1), Some(n2)) => n1.dot(&n2) < FEATURE_COS,
                    _ => true,
                }
            }
            _ => true,
        };
        if feature {
            deg[a as usize] += 1;
            deg[b as usize] += 1;
        }
    }
    (deg, boundary)
}

/// Returns `mesh` with edges split above 4/3 `target` and collapsed below
/// 0.4 `target` (m) where shape and topology allow, and flat edges flipped
/// towards Delaunay; `passes` rounds. Vertices come out in spatial
/// (Morton) order and triangles by their lowest vertex (see
/// [`spatial_order`]).
pub fn regularize(mesh: &TriMesh, target: f64, passes: u32) -> TriMesh {
    let mut m = subdivide(mesh, 4.0 / 3.0 * target);
    for _ in 0..passes {
        let collapsed = collapse_short(&mut m, 0.4 * target, 4.0 / 3.0 * target);
        let flipped = flip_flat(&mut m);
        if collapsed == 0 && flipped == 0 {
            break;
        }
    }
    compact(&mut m);
    spatial_order(&m)
}

/// `mesh` with its vertices renumbered in Morton (Z-curve) order of their
/// positions on a 2^21 grid over the bounding box (ties by old index) and
/// its triangles sorted by their lowest new vertex (ties kept), each
/// triangle's corners rotated, never reflected (orientation kept). Same
/// surface; neighbours get nearby indices, so the spring stage's passes
/// over points and springs stay in cache (the regularized glass ran its
/// force pass about twice as fast).
pub fn spatial_order(mesh: &TriMesh) -> TriMesh {
    let n = mesh.positions.len();
    let bb = mesh.aabb();
    let (lo, hi) = (crate::geom::V3::from(bb.min), crate::geom::V3::from(bb.max));
    let ext = (hi - lo).map(|e| if e > 0.0 { e } else { 1.0 });
    let scale = ((1u64 << 21) - 1) as f64;
    let spread = |mut v: u64| {
        // Bit i of v to bit 3i.
        v &= 0x1f_ffff;
        v = (v | v << 32) & 0x1f00000000ffff;
        v = (v | v << 16) & 0x1f0000ff0000ff;
        v = (v | v << 8) & 0x100f00f00f00f00f;
        v = (v | v << 4) & 0x10c30c30c30c30c3;
        (v | v << 2) & 0x1249249249249249
    };
    let code = |p: &crate::geom::P3| {
        let q = (p.coords - lo).component_div(&ext) * scale;
        let c = |x: f64| if x.is_finite() { x.clamp(0.0, scale) as u64 } else { 0 };
        spread(c(q.x)) | spread(c(q.y)) << 1 | spread(c(q.z)) << 2
    };
    let mut order: Vec<u32> = (0..n as u32).collect();
    let codes: Vec<u64> = mesh.positions.iter().map(code).collect();
    order.sort_by_key(|&i| (codes[i as usize], i));
    let mut new_of = vec![0u32; n];
    for (new, &old) in order.iter().enumerate() {
        new_of[old as usize] = new as u32;
    }
    let mut tris: Vec<(usize, [u32; 3])> = mesh
        .triangles
        .iter()
        .enumerate()
        .map(|(k, t)| {
            let t = t.map(|v| new_of[v as usize]);
            let r = (0..3).min_by_key(|&i| t[i]).unwrap_or(0);
            (k, [t[r], t[(r + 1) % 3], t[(r + 2) % 3]])
        })
        .collect();
    tris.sort_by_key(|&(k, t)| (t[0], k));
    TriMesh {
        positions: order.iter().map(|&i| mesh.positions[i as usize]).collect(),
        triangles: tris.iter().map(|e| e.1).collect(),
        colors: if mesh.colors.len() == mesh.triangles.len() {
            tris.iter().map(|e| mesh.colors[e.0]).collect()
        } else {
            mesh.colors.clone()
        },
    }
}

/// Collapses edges shorter than `short`; returns how many.
fn collapse_short(m: &mut TriMesh, short: f64, long: f64) -> usize {
    let edges = edge_map(m);
    let (deg, boundary) = feature_degree(m, &edges);
    let mut cand: Vec<((u32, u32), f64)> = edges
        .keys()
        .map(|&e| (e, (m.positions[e.0 as usize] - m.positions[e.1 as usize]).norm()))
        .filter(|&(_, l)| l < short)
        .collect();
    cand.sort_unstable_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
    // Per vertex incident triangles, kept current.
    let mut vt: Vec<Vec<u32>> = vec![vec![]; m.positions.len()];
    for (ti, t) in m.triangles.iter().enumerate() {
        for &v in t {
            vt[v as usize].push(ti as u32);
        }
    }
    let mut dead = vec![false; m.triangles.len()];
    let mut gone = vec![false; m.positions.len()];
    let mut count = 0;
    for ((a, b), _) in cand {
        if gone[a as usize] || gone[b as usize] {
            continue;
        }
        // The edge's triangles now.
        let shared: Vec<u32> = vt[a as usize]
            .iter()
            .copied()
            .filter(|t| !dead[*t as usize] && m.triangles[*t as usize].contains(&b))
            .collect();
        if shared.is_empty() || shared.len() > 2 {
            continue;
        }
        let edge_is_boundary = shared.len() == 1;
        // Feature rules: where may the merged vertex go?
        let (da, db) = (deg[a as usize], deg[b as usize]);
        let edge_feature = edge_is_boundary || {
            let n1 = unit(normal(m, m.triangles[shared[0] as usize]));
            let n2 = unit(normal(m, m.triangles[shared[1] as usize]));
            !matches!((n1, n2), (Some(x), Some(y)) if x.dot(&y) >= FEATURE_COS)
        };
        let mid = P3::from((m.positions[a as usize].coords + m.positions[b as usize].coords) * 0.5);
        // Both free, or both on the feature line the edge follows: the midpoint.
        // One on a feature (or a corner) and the other free or on a line
        // through it: the feature end stays.
        let (keep, drop, target_pos) = if (da == 0 && db == 0) || (edge_feature && da <= 2 && db <= 2) {
            (a, b, mid)
        } else if (da > 0 && db == 0) || (edge_feature && db <= 2 && da > 2) {
            (a, b, m.positions[a as usize])
        } else if (db > 0 && da == 0) || (edge_feature && da <= 2 && db > 2) {
            (b, a, m.positions[b as usize])
        } else {
            continue;
        };
        // A boundary vertex may only merge along the boundary.
        if boundary[a as usize] && boundary[b as usize] && !edge_is_boundary {
            continue;
        }
        // Link condition: common neighbours = the apexes of the shared triangles.
        let nbrs = |v: u32, vt: &Vec<Vec<u32>>, dead: &Vec<bool>| {
            let mut n: Vec<u32> = vt[v as usize]
                .iter()
                .filter(|t| !dead[**t as usize])
                .flat_map(|&t| m.triangles[t as usize])
                .filter(|&x| x != v)
                .collect();
            n.sort_unstable();
            n.dedup();
            n
        };
        let (na, nb) = (nbrs(a, &vt, &dead), nbrs(b, &vt, &dead));
        let common = na.iter().filter(|x| nb.binary_search(x).is_ok() && **x != a && **x != b).count();
        if common != shared.len() {
            continue;
        }
        // Geometry: surviving triangles of both ends must not turn or get long edges.
        let mut ok = true;
        for &v in &[a, b] {
            for &t in &vt[v as usize] {
                if dead[t as usize] || shared.contains(&t) {
                    continue;
                }
                let old = m.triangles[t as usize];
                let new = old.map(|x| if x == drop { keep } else { x });
                let pos = |x: u32| if x == keep { target_pos } else { m.positions[x as usize] };
                let [p, q, r] = new.map(pos);
                let n_new = (q - p).cross(&(r - p));
                let n_old = normal(m, old);
                match (unit(n_new), unit(n_old)) {
                    (Some(x), Some(y)) if x.dot(&y) >= TURN_COS => {}
                    _ => {
                        ok = false;
                        break;
                    }
                }
                if (q - p).norm() > long || (r - q).norm() > long || (p - r).norm() > long {
                    ok = false;
                    break;
                }
            }
            if !ok {
                break;
            }
        }
        if !ok {
            continue;
        }
        // Collapse: drop -> keep.
        for &t in &shared {
            dead[t as usize] = true;
        }
        let moved: Vec<u32> = vt[drop as usize].iter().copied().filter(|t| !dead[*t as usize]).collect();
        for &t in &moved {
            for x in m.triangles[t as usize].iter_mut() {
                if *x == drop {
                    *x = keep;
                }
            }
        }
        vt[keep as usize].extend(moved);
        vt[keep as usize].retain(|t| !dead[*t as usize]);
        vt[drop as usize].clear();
        m.positions[keep as usize] = target_pos;
        gone[drop as usize] = true;
        count += 1;
    }
    if count > 0 {
        let keep_colors = m.colors.len() == m.triangles.len();
        let mut tris = Vec::with_capacity(m.triangles.len());
        let mut cols = vec![];
        for (t, tri) in m.triangles.iter().enumerate() {
            if !dead[t] {
                tris.push(*tri);
                if keep_colors {
                    cols.push(m.colors[t]);
                }
            }
        }
        m.triangles = tris;
        if keep_colors {
            m.colors = cols;
        }
    }
    count
}

/// Smallest interior angle of a triangle, rad (0 for a degenerate one).
pub(crate) fn min_angle(p: [P3; 3]) -> f64 {
    let mut best = f64::INFINITY;
    for i in 0..3 {
        let (u, w) = (p[(i + 1) % 3] - p[i], p[(i + 2) % 3] - p[i]);
        let d = u.norm() * w.norm();
        if d <= 0.0 {
            return 0.0;
        }
        best = best.min((u.dot(&w) / d).clamp(-1.0, 1.0).acos());
    }
    best
}

/// Flips interior edges between nearly coplanar triangles when that raises
/// the smaller of their smallest angles; returns how many.
fn flip_flat(m: &mut TriMesh) -> usize {
    let edges = edge_map(m);
    let mut keys: Vec<(u32, u32)> = edges.keys().copied().collect();
    keys.sort_unstable();
    let mut touched = vec![false; m.triangles.len()];
    let mut exists: std::collections::HashSet<(u32, u32)> = edges.keys().copied().collect();
    let mut count = 0;
    for e in keys {
        let ts = &edges[&e];
        if ts.len() != 2 || touched[ts[0] as usize] || touched[ts[1] as usize] {
            continue;
        }
        let (t1, t2) = (ts[0] as usize, ts[1] as usize);
        let (n1, n2) = (unit(normal(m, m.triangles[t1])), unit(normal(m, m.triangles[t2])));
        if !matches!((n1, n2), (Some(x), Some(y)) if x.dot(&y) >= FLAT_COS) {
            continue;
        }
        // t1 = (a, b, c) with the edge a -> b; t2 = (b, a, d).
        let rot = |t: [u32; 3], first: u32| {
            let i = t.iter().position(|&x| x == first)?;
            Some([t[i], t[(i + 1) % 3], t[(i + 2) % 3]])
        };
        let (a, b) = e;
        let (tri1, tri2) = (m.triangles[t1], m.triangles[t2]);
        let (p, q) = match (rot(tri1, a), rot(tri2, b)) {
            (Some([_, b1, c]), Some([_, a2, d])) if b1 == b && a2 == a => ((a, b, c), d),
            _ => match (rot(tri1, b), rot(tri2, a)) {
                (Some([_, a1, c]), Some([_, b2, d])) if a1 == a && b2 == b => ((b, a, c), d),
                _ => continue,
            },
        };
        let ((x, y, c), d) = (p, q);
        if c == d || exists.contains(&edge_key(c, d)) {
            continue;
        }
        let pos = |v: u32| m.positions[v as usize];
        let before = min_angle([pos(x), pos(y), pos(c)]).min(min_angle([pos(y), pos(x), pos(d)]));
        let (n1, n2) = ([x, d, c], [y, c, d]);
        let after = min_angle(n1.map(pos)).min(min_angle(n2.map(pos)));
        if after <= before + 1e-9 {
            continue;
        }
        // The flipped triangles must face the same way as before.
        let nref = normal(m, tri1) + normal(m, tri2);
        if normal(m, n1).dot(&nref) <= 0.0 || normal(m, n2).dot(&nref) <= 0.0 {
            continue;
        }
        m.triangles[t1] = n1;
        m.triangles[t2] = n2;
        touched[t1] = true;
        touched[t2] = true;
        exists.remove(&e);
        exists.insert(edge_key(c, d));
        count += 1;
    }
    count
}

/// Drops vertices no triangle uses, renumbering.
fn compact(m: &mut TriMesh) {
    let mut used = vec![u32::MAX; m.positions.len()];
    let mut pos = vec![];
    for t in m.triangles.iter_mut() {
        for v in t.iter_mut() {
            if used[*v as usize] == u32::MAX {
                used[*v as usize] = pos.len() as u32;
                pos.push(m.positions[*v as usize]);
            }
            *v = used[*v as usize];
        }
    }
    m.positions = pos;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{analyze, primitives};

    fn edge_range(m: &TriMesh) -> (f64, f64) {
        let mut lo = f64::INFINITY;
        let mut hi: f64 = 0.0;
        for t in &m.triangles {
            for k in 0..3 {
                let l = (m.positions[t[k] as usize] - m.positions[t[(k + 1) % 3] as usize]).norm();
                lo = lo.min(l);
                hi = hi.max(l);
            }
        }
        (lo, hi)
    }

    #[test]
    fn spatial_order_keeps_the_surface_and_its_orientation() {
        let mut m = primitives::icosphere(3);
        // Scramble the vertex order, then sort it back spatially.
        let n = m.positions.len() as u32;
        let perm: Vec<u32> = (0..n).map(|i| (i * 7919) % n).collect();
        let mut scrambled = m.clone();
        for (i, &p) in perm.iter().enumerate() {
            scrambled.positions[p as usize] = m.positions[i];
        }
        scrambled.triangles = m.triangles.iter().map(|t| t.map(|v| perm[v as usize])).collect();
        m.colors = (0..m.triangles.len()).map(|k| [k as f32, 0.0, 0.0, 1.0]).collect();
        scrambled.colors = m.colors.clone();
        let o = spatial_order(&scrambled);
        assert_eq!(o.positions.len(), m.positions.len());
        // The same triangles (as position triples, up to rotation), each
        // with its colour, and every normal still outward.
        let key = |mesh: &TriMesh, k: usize| {
            let c = mesh.corners(k).map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()]);
            let r = (0..3).min_by_key(|&i| c[i]).unwrap();
            ([c[r], c[(r + 1) % 3], c[(r + 2) % 3]], mesh.colors[k][0].to_bits())
        };
        let mut a: Vec<_> = (0..m.triangles.len()).map(|k| key(&scrambled, k)).collect();
        let mut b: Vec<_> = (0..o.triangles.len()).map(|k| key(&o, k)).collect();
        a.sort();
        b.sort();
        assert_eq!(a, b);
        // Neighbours get near indices: the mean index gap along edges is far
        // below that of the scrambled order.
        let gap = |mesh: &TriMesh| {
            let s: u64 = mesh.triangles.iter().map(|t| (t[0] as i64 - t[1] as i64).unsigned_abs()).sum();
            s as f64 / mesh.triangles.len() as f64
        };
        assert!(gap(&o) < 0.25 * gap(&scrambled), "{} vs {}", gap(&o), gap(&scrambled));
        // Triangles sorted by their lowest vertex, which comes first.
        assert!(o.triangles.windows(2).all(|w| w[0][0] <= w[1][0]));
        assert!(o.triangles.iter().all(|t| t[0] < t[1] && t[0] < t[2]));
    }

    #[test]
    fn thin_box_gets_no_slivers_and_keeps_its_volume_and_closure() {
        // 20 x 20 x 0.8 cm: bisection alone leaves 0.25 mm edges on the sides.
        let b = primitives::cuboid([0.2, 0.2, 0.008], &Default::default()).unwrap();
        let target = 0.016;
        let split_only = subdivide(&b, 4.0 / 3.0 * target);
        let r = regularize(&b, target, 5);
        let (lo_split, _) = edge_range(&split_only);
        let (lo, hi) = edge_range(&r);
        assert!(lo > 4.0 * lo_split, "shortest edge {lo} (split only: {lo_split})");
        assert!(hi <= 4.0 / 3.0 * target * (1.0 + 1e-9), "longest edge {hi}");
        let rep = analyze(&r, true);
        assert_eq!(rep.boundary_edges, 0);
        assert_eq!(rep.non_manifold_edges, 0);
        let vol = |m: &TriMesh| {
            m.triangles
                .iter()
                .map(|t| {
                    let [a, b, c] = t.map(|i| m.positions[i as usize].coords);
                    a.dot(&b.cross(&c)) / 6.0
                })
                .sum::<f64>()
        };
        assert!((vol(&r) - vol(&b)).abs() < 1e-12, "volume {} vs {}", vol(&r), vol(&b));
    }

    #[test]
    fn sphere_shape_is_kept() {
        let s = primitives::sphere(0.1, &Default::default()).unwrap();
        let r = regularize(&s, 0.06, 5);
        assert!(r.triangles.len() < s.triangles.len(), "coarser target must collapse edges");
        for p in &r.positions {
            let d = p.coords.norm();
            assert!((d - 0.1).abs() < 0.1 * 0.05, "vertex strayed to radius {d}");
        }
        let rep = analyze(&r, true);
        assert_eq!(rep.boundary_edges, 0);
        assert_eq!(rep.non_manifold_edges, 0);
    }
}
