//! Subdivision of long edges: every edge longer than a target length is split
//! at its midpoint, both triangles beside it in two, until none is longer.
//! Midpoints of straight edges lie on the surface, so the surface is kept
//! exactly; only the tessellation gets finer (the paper's preprocessing for
//! fracture resolution: a flat region can only crack along edges it has).

use std::collections::HashMap;

use super::{clean::edge_key, TriMesh};
use crate::geom::P3;

/// Returns `mesh` with no edge longer than `max_len` metres. Deterministic:
/// edges are split longest first, ties broken by vertex indices.
pub fn subdivide(mesh: &TriMesh, max_len: f64) -> TriMesh {
    let mut m = mesh.clone();
    let has_colors = m.colors.len() == m.triangles.len();
    let max2 = max_len * max_len;
    let mut edges: HashMap<(u32, u32), Vec<u32>> = HashMap::new();
    for (ti, t) in m.triangles.iter().enumerate() {
        for k in 0..3 {
            edges.entry(edge_key(t[k], t[(k + 1) % 3])).or_default().push(ti as u32);
        }
    }
    loop {
        let len2 = |e: &(u32, u32), p: &[P3]| (p[e.0 as usize] - p[e.1 as usize]).norm_squared();
        let mut long: Vec<((u32, u32), f64)> =
            edges.keys().map(|e| (*e, len2(e, &m.positions))).filter(|(_, l)| *l > max2).collect();
        if long.is_empty() {
            break;
        }
        long.sort_unstable_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        for (e, _) in long {
            let Some(users) = edges.remove(&e) else { continue };
            let (a, b) = e;
            let mid = P3::from((m.positions[a as usize].coords + m.positions[b as usize].coords) * 0.5);
            m.positions.push(mid);
            let mv = (m.positions.len() - 1) as u32;
            for &t in &users {
                let tri = m.triangles[t as usize];
                // Rotate so the split edge is tri[0]-tri[1] (either direction).
                let k = (0..3)
                    .find(|&k| edge_key(tri[k], tri[(k + 1) % 3]) == e)
                    .expect("triangle listed for an edge it has");
                let (p, q, r) = (tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]);
                let t_new = m.triangles.len() as u32;
                m.triangles[t as usize] = [p, mv, r];
                m.triangles.push([mv, q, r]);
                if has_colors {
                    m.colors.push(m.colors[t as usize]);
                }
                // Edge bookkeeping: (q, r) moves to the new triangle.
                if let Some(v) = edges.get_mut(&edge_key(q, r)) {
                    for x in v.iter_mut() {
                        if *x == t {
                            *x = t_new;
                        }
                    }
                }
                edges.entry(edge_key(p, mv)).or_default().push(t);
                edges.entry(edge_key(mv, q)).or_default().push(t_new);
                let er = edges.entry(edge_key(mv, r)).or_default();
                er.push(t);
                er.push(t_new);
            }
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{analyze, primitives};

    #[test]
    fn subdivided_box_keeps_volume_and_closure() {
        let b = primitives::cuboid([1.0, 0.5, 0.25], &Default::default()).unwrap();
        let s = subdivide(&b, 0.1);
        let r = analyze(&s, true);
        assert!(r.longest_edge <= 0.1 + 1e-12, "{}", r.longest_edge);
        assert!(r.closed);
        assert_eq!(r.self_intersecting_pairs, 0);
        assert!((r.volume - 0.125).abs() < 1e-12);
        assert!((r.area - analyze(&b, false).area).abs() < 1e-12);
    }
}
