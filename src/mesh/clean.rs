//! Cleaning: weld, drop degenerate and duplicate triangles, drop unreferenced
//! vertices, orient consistently per connected component (outward for closed
//! components, by signed volume).
//!
//! Deterministic: the output depends only on the input order and values.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use super::{MeshError, TriMesh};
use crate::geom::P3;

/// Cleaning options.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct CleanOptions {
    /// Vertices closer than this fraction of the bounding-box diagonal are
    /// welded into one (unitless; 0 welds only exact duplicates).
    pub weld_tolerance: f64,
    /// Triangles with an area below `degenerate_area * diagonal^2` are dropped
    /// (unitless).
    pub degenerate_area: f64,
}

impl Default for CleanOptions {
    fn default() -> Self {
        CleanOptions { weld_tolerance: 1e-7, degenerate_area: 1e-14 }
    }
}

/// What cleaning changed.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct CleanReport {
    /// Vertices in the input.
    pub input_vertices: usize,
    /// Triangles in the input.
    pub input_triangles: usize,
    /// Vertices merged into another one by welding.
    pub welded_vertices: usize,
    /// Triangles dropped for a repeated vertex or (near-)zero area.
    pub degenerate_triangles: usize,
    /// Triangles dropped because another one had the same three vertices.
    pub duplicate_triangles: usize,
    /// Vertices no triangle used (after welding), dropped.
    pub unreferenced_vertices: usize,
    /// Triangles whose winding was reversed to agree with their neighbours or
    /// to face outward.
    pub flipped_triangles: usize,
    /// Closed components that were inside out and were turned.
    pub inverted_components: usize,
    /// Components that cannot be oriented consistently (Moebius-like, or
    /// joined through non-manifold edges in contradictory ways).
    pub non_orientable_components: usize,
}

/// Cleans `raw`. `name` names the mesh in errors. Fails on non-finite
/// coordinates, out-of-range indices and meshes left empty.
pub fn clean(name: &str, raw: &TriMesh, opts: &CleanOptions) -> Result<(TriMesh, CleanReport), MeshError> {
    if let Some(v) = raw.first_non_finite() {
        return Err(MeshError::NonFinite { name: name.into(), vertex: v });
    }
    let nv = raw.positions.len();
    for (ti, t) in raw.triangles.iter().enumerate() {
        for &i in t {
            if i as usize >= nv {
                return Err(MeshError::BadIndex { name: name.into(), triangle: ti, vertex: i, count: nv });
            }
        }
    }
    if raw.triangles.is_empty() {
        return Err(MeshError::Empty { name: name.into(), why: String::new() });
    }
    let mut rep =
        CleanReport { input_vertices: nv, input_triangles: raw.triangles.len(), ..Default::default() };
    let diag = raw.aabb().diagonal();
    let has_colors = raw.colors.len() == raw.triangles.len();

    // 1. Weld.
    let tol = opts.weld_tolerance.max(0.0) * diag;
    let remap = weld(&raw.positions, tol);
    rep.welded_vertices = remap.iter().enumerate().filter(|&(i, &r)| r as usize != i).count();

    // 2. Degenerate and duplicate triangles.
    let min_area2 = (opts.degenerate_area.max(0.0) * diag * diag).powi(2) * 4.0;
    let mut cand: Vec<(usize, [u32; 3])> = Vec::with_capacity(raw.triangles.len());
    for (ti, t) in raw.triangles.iter().enumerate() {
        let t = [remap[t[0] as usize], remap[t[1] as usize], remap[t[2] as usize]];
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            rep.degenerate_triangles += 1;
            continue;
        }
        let [a, b, c] = t.map(|i| raw.positions[i as usize]);
        let cross2 = (b - a).cross(&(c - a)).norm_squared();
        if cross2 <= min_area2 {
            rep.degenerate_triangles += 1;
            continue;
        }
        cand.push((ti, t));
    }
    // Duplicates (same three vertices, either winding): keep the first.
    let mut keys: Vec<([u32; 3], u32)> = cand
        .iter()
        .enumerate()
        .map(|(k, (_, t))| {
            let mut key = *t;
            key.sort_unstable();
            (key, k as u32)
        })
        .collect();
    keys.sort_unstable();
    let mut keep = vec![true; cand.len()];
    for w in keys.windows(2) {
        if w[0].0 == w[1].0 {
            keep[w[1].1 as usize] = false;
            rep.duplicate_triangles += 1;
        }
    }
    let mut tris = Vec::with_capacity(cand.len());
    let mut colors = Vec::new();
    for ((ti, t), k) in cand.iter().zip(&keep) {
        if *k {
            tris.push(*t);
            if has_colors {
                colors.push(raw.colors[*ti]);
            }
        }
    }
    if tris.is_empty() {
        return Err(MeshError::Empty {
            name: name.into(),
            why: format!(
                " after cleaning ({} degenerate, {} duplicate triangles dropped)",
                rep.degenerate_triangles, rep.duplicate_triangles
            ),
        });
    }

    // 3. Compact: keep referenced vertices, in order of first reference by index.
    let mut new_index = vec![u32::MAX; nv];
    let mut used = vec![false; nv];
    for t in &tris {
        for &i in t {
            used[i as usize] = true;
        }
    }
    let mut positions = Vec::with_capacity(nv);
    for i in 0..nv {
        if used[i] {
            new_index[i] = positions.len() as u32;
            positions.push(raw.positions[i]);
        }
    }
    let distinct = remap.iter().enumerate().filter(|&(i, &r)| r as usize == i).count();
    rep.unreferenced_vertices = distinct - positions.len();
    for t in &mut tris {
        *t = t.map(|i| new_index[i as usize]);
    }
    let mut mesh = TriMesh { positions, triangles: tris, colors };

    // 4. Orientation.
    orient(&mut mesh, &mut rep);
    Ok((mesh, rep))
}

/// Maps each vertex to the first earlier vertex within `tol` (itself if none).
///
/// Grid of cells of size `2 tol`: a ball of radius `tol` meets at most two
/// cells per axis, and almost always just one, so a vertex usually costs one
/// hash probe.
fn weld(p: &[P3], tol: f64) -> Vec<u32> {
    let mut remap: Vec<u32> = (0..p.len() as u32).collect();
    if tol <= 0.0 {
        let mut exact: HashMap<[u64; 3], u32> = HashMap::with_capacity(p.len());
        for (i, v) in p.iter().enumerate() {
            // +0.0 and -0.0 are one position.
            let key = [v.x + 0.0, v.y + 0.0, v.z + 0.0].map(f64::to_bits);
            remap[i] = *exact.entry(key).or_insert(i as u32);
        }
        return remap;
    }
    let c = 2.0 * tol;
    let cell = |x: f64| (x / c).floor() as i64;
    // Cell -> most recent representative; `next` chains the others.
    let mut grid: HashMap<[i64; 3], u32> = HashMap::with_capacity(p.len());
    let mut next: Vec<u32> = vec![u32::MAX; p.len()];
    let tol2 = tol * tol;
    for (i, v) in p.iter().enumerate() {
        let lo = [cell(v.x - tol), cell(v.y - tol), cell(v.z - tol)];
        let hi = [cell(v.x + tol), cell(v.y + tol), cell(v.z + tol)];
        let mut found: Option<u32> = None;
        for x in lo[0]..=hi[0] {
            for y in lo[1]..=hi[1] {
                for z in lo[2]..=hi[2] {
                    let mut j = grid.get(&[x, y, z]).copied().unwrap_or(u32::MAX);
                    while j != u32::MAX {
                        if (p[j as usize] - v).norm_squared() <= tol2 && found.is_none_or(|f| j < f) {
                            found = Some(j);
                        }
                        j = next[j as usize];
                    }
                }
            }
        }
        match found {
            Some(j) => remap[i] = j,
            None => {
                let slot = grid.entry([cell(v.x), cell(v.y), cell(v.z)]).or_insert(u32::MAX);
                next[i] = *slot;
                *slot = i as u32;
            }
        }
    }
    remap
}

/// Undirected edge key.
#[inline]
pub(crate) fn edge_key(a: u32, b: u32) -> (u32, u32) {
    if a < b {
        (a, b)
    } else {
        (b, a)
    }
}

/// The undirected edges of a triangle list and the triangles using each,
/// built by sorting (no hashing): edges in increasing key order, users of an
/// edge in increasing triangle order.
#[derive(Debug, Clone)]
pub(crate) struct Edges {
    /// Edge endpoints, `a < b`, sorted.
    pub keys: Vec<(u32, u32)>,
    /// `users[start[e]..start[e + 1]]` are the triangles of edge `e`.
    start: Vec<u32>,
    users: Vec<u32>,
    /// Edge id of corner edge k (t[k] -> t[k+1]) of every triangle.
    pub tri_edges: Vec<[u32; 3]>,
}

impl Edges {
    pub(crate) fn new(tris: &[[u32; 3]]) -> Edges {
        let mut half: Vec<(u64, u32)> = Vec::with_capacity(tris.len() * 3);
        for (ti, t) in tris.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = edge_key(t[k], t[(k + 1) % 3]);
                half.push((((a as u64) << 32) | b as u64, (ti as u32) * 3 + k as u32));
            }
        }
        half.sort_unstable();
        let mut keys = Vec::with_capacity(half.len() / 2 + 1);
        let mut start = Vec::with_capacity(half.len() / 2 + 2);
        let mut users = Vec::with_capacity(half.len());
        let mut tri_edges = vec![[0u32; 3]; tris.len()];
        let mut last = u64::MAX;
        for &(key, corner) in &half {
            if key != last {
                keys.push(((key >> 32) as u32, key as u32));
                start.push(users.len() as u32);
                last = key;
            }
            let (t, k) = (corner / 3, corner % 3);
            users.push(t);
            tri_edges[t as usize][k as usize] = (keys.len() - 1) as u32;
        }
        start.push(users.len() as u32);
        Edges { keys, start, users, tri_edges }
    }

    /// Number of distinct edges.
    pub(crate) fn len(&self) -> usize {
        self.keys.len()
    }

    /// Triangles using edge `e`.
    #[inline]
    pub(crate) fn users(&self, e: usize) -> &[u32] {
        &self.users[self.start[e] as usize..self.start[e + 1] as usize]
    }
}

/// Whether triangle `t` traverses edge a->b in that direction.
#[inline]
fn has_directed(t: &[u32; 3], a: u32, b: u32) -> bool {
    (0..3).any(|k| t[k] == a && t[(k + 1) % 3] == b)
}

fn orient(mesh: &mut TriMesh, rep: &mut CleanReport) {
    let n = mesh.triangles.len();
    let edges = Edges::new(&mesh.triangles);
    let mut comp = vec![u32::MAX; n];
    let mut flip = vec![false; n];
    let mut ncomp = 0u32;
    let mut queue = std::collections::VecDeque::new();
    let mut members: Vec<u32> = Vec::new();
    for seed in 0..n {
        if comp[seed] != u32::MAX {
            continue;
        }
        members.clear();
        comp[seed] = ncomp;
        queue.push_back(seed as u32);
        let mut conflict = false;
        let mut closed = true;
        while let Some(t) = queue.pop_front() {
            members.push(t);
            let orig = mesh.triangles[t as usize];
            for k in 0..3 {
                let (a, b) = if flip[t as usize] {
                    (orig[(k + 1) % 3], orig[k])
                } else {
                    (orig[k], orig[(k + 1) % 3])
                };
                let users = edges.users(edges.tri_edges[t as usize][k] as usize);
                if users.len() == 1 {
                    closed = false;
                }
                if users.len() != 2 {
                    closed = false;
                    // Non-manifold: do not propagate orientation across it, but
                    // keep the triangles in one component for reporting.
                    for &u in users {
                        if comp[u as usize] == u32::MAX {
                            comp[u as usize] = ncomp;
                            queue.push_back(u);
                        }
                    }
                    continue;
                }
                let o = if users[0] == t { users[1] } else { users[0] };
                // A consistent neighbour traverses the edge as b->a.
                let want_flip = has_directed(&mesh.triangles[o as usize], a, b);
                if comp[o as usize] == u32::MAX {
                    comp[o as usize] = ncomp;
                    flip[o as usize] = want_flip;
                    queue.push_back(o);
                } else if flip[o as usize] != want_flip {
                    conflict = true;
                }
            }
        }
        if conflict {
            rep.non_orientable_components += 1;
        }
        // Outward for closed components; otherwise keep the majority's winding.
        let turn = if closed && !conflict {
            let vol: f64 = members
                .iter()
                .map(|&t| {
                    let [a, b, c] = oriented(&mesh.triangles[t as usize], flip[t as usize])
                        .map(|i| mesh.positions[i as usize].coords);
                    a.dot(&b.cross(&c))
                })
                .sum();
            vol < 0.0
        } else {
            let flipped = members.iter().filter(|&&t| flip[t as usize]).count();
            2 * flipped > members.len()
        };
        if turn {
            if closed && !conflict {
                rep.inverted_components += 1;
            }
            for &t in &members {
                flip[t as usize] = !flip[t as usize];
            }
        }
        ncomp += 1;
    }
    for (t, f) in mesh.triangles.iter_mut().zip(&flip) {
        if *f {
            t.swap(1, 2);
            rep.flipped_triangles += 1;
        }
    }
}

#[inline]
fn oriented(t: &[u32; 3], flip: bool) -> [u32; 3] {
    if flip {
        [t[0], t[2], t[1]]
    } else {
        *t
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{analyze, primitives};

    #[test]
    fn welds_soup_and_orients_outward() {
        // A tetrahedron as a soup with every face flipped and one face reversed again.
        let v = [P3::new(0., 0., 0.), P3::new(1., 0., 0.), P3::new(0., 1., 0.), P3::new(0., 0., 1.)];
        let faces = [[0, 1, 2], [0, 3, 1], [1, 3, 2], [2, 3, 0]]; // inward
        let mut raw = TriMesh::default();
        for (k, f) in faces.iter().enumerate() {
            let base = raw.positions.len() as u32;
            raw.positions.extend(f.iter().map(|&i| v[i] + nalgebra::Vector3::repeat(1e-12)));
            raw.triangles.push(if k == 2 { [base, base + 2, base + 1] } else { [base, base + 1, base + 2] });
        }
        let (m, rep) = clean("tet", &raw, &CleanOptions::default()).unwrap();
        assert_eq!(m.vertex_count(), 4);
        assert_eq!(rep.welded_vertices, 8);
        let r = analyze(&m, true);
        assert_eq!(r.boundary_edges, 0);
        assert!((r.volume - 1.0 / 6.0).abs() < 1e-9, "{}", r.volume);
        assert_eq!(rep.inverted_components, 1);
    }

    #[test]
    fn inverted_sphere_is_turned_outward() {
        let mut s = primitives::icosphere(2);
        s.flip();
        let (m, rep) = clean("s", &s, &CleanOptions::default()).unwrap();
        assert_eq!(rep.inverted_components, 1);
        assert!(analyze(&m, false).volume > 4.0);
    }

    #[test]
    fn only_degenerate_triangles_is_an_error() {
        let m = TriMesh {
            positions: vec![P3::new(0., 0., 0.), P3::new(1., 0., 0.), P3::new(2., 0., 0.)],
            triangles: vec![[0, 1, 2], [0, 0, 1]],
            colors: vec![],
        };
        let e = clean("line", &m, &CleanOptions::default()).unwrap_err();
        assert!(e.to_string().contains("2 degenerate"), "{e}");
    }

    #[test]
    fn drops_duplicates_and_unreferenced() {
        let mut m = primitives::icosphere(1);
        m.triangles.push(m.triangles[0]);
        m.positions.push(P3::new(9., 9., 9.));
        let (c, rep) = clean("s", &m, &CleanOptions::default()).unwrap();
        assert_eq!(rep.duplicate_triangles, 1);
        assert_eq!(rep.unreferenced_vertices, 1);
        assert_eq!(c.triangle_count(), 80);
    }
}
