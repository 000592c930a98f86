//! Mesh analysis: topology (components, holes, non-manifold features),
//! exact self-intersections (BVH broad phase, exact predicates), and measures.

use serde::Serialize;

use super::{clean::Edges, TriMesh};
use crate::geom::{triangle_pair_intersects, Aabb, Bvh, Shared};

/// What analysis found in a mesh. Lengths in metres, areas in m^2, volumes in m^3.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct MeshReport {
    /// Number of vertices.
    pub vertices: usize,
    /// Number of triangles.
    pub triangles: usize,
    /// Edge-connected components.
    pub components: usize,
    /// Edges used by exactly one triangle.
    pub boundary_edges: usize,
    /// Closed loops of boundary edges (holes); boundary edges meeting at a
    /// vertex belong to one loop.
    pub boundary_loops: usize,
    /// Edges used by more than two triangles.
    pub non_manifold_edges: usize,
    /// Vertices whose triangles do not form one edge-connected fan.
    pub non_manifold_vertices: usize,
    /// Pairs of triangles that intersect beyond a shared vertex or edge;
    /// `None` when the search was not run.
    pub self_intersecting_pairs: usize,
    /// Whether the self-intersection search ran.
    pub self_intersections_checked: bool,
    /// Whether every edge has exactly two triangles.
    pub closed: bool,
    /// Signed enclosed volume, m^3 (meaningful for closed meshes; positive
    /// when oriented outward).
    pub volume: f64,
    /// Surface area, m^2.
    pub area: f64,
    /// Bounding-box minimum corner, m.
    pub bbox_min: [f64; 3],
    /// Bounding-box maximum corner, m.
    pub bbox_max: [f64; 3],
    /// Bounding-box diagonal, m.
    pub diagonal: f64,
    /// Shortest edge, m.
    pub shortest_edge: f64,
    /// Longest edge, m.
    pub longest_edge: f64,
}

/// Analyses `mesh`. The exact self-intersection search runs when
/// `self_intersections` is true.
pub fn analyze(mesh: &TriMesh, self_intersections: bool) -> MeshReport {
    let nv = mesh.positions.len();
    let edges = Edges::new(&mesh.triangles);
    let mut boundary = 0;
    let mut nonmanifold = 0;
    let mut shortest = f64::INFINITY;
    let mut longest: f64 = 0.0;
    let mut uf = UnionFind::new(nv);
    let mut tri_uf = UnionFind::new(mesh.triangles.len());
    let mut loop_roots: Vec<u32> = Vec::new();
    for e in 0..edges.len() {
        let (a, b) = edges.keys[e];
        let users = edges.users(e);
        match users.len() {
            1 => {
                boundary += 1;
                uf.union(a as usize, b as usize);
                loop_roots.push(a);
            }
            2 => {}
            _ => nonmanifold += 1,
        }
        for w in users.windows(2) {
            tri_uf.union(w[0] as usize, w[1] as usize);
        }
        let l = (mesh.positions[a as usize] - mesh.positions[b as usize]).norm();
        shortest = shortest.min(l);
        longest = longest.max(l);
    }
    let mut loop_roots: Vec<usize> = loop_roots.iter().map(|&a| uf.find(a as usize)).collect();
    loop_roots.sort_unstable();
    loop_roots.dedup();
    let mut comp_roots: Vec<usize> = (0..mesh.triangles.len()).map(|t| tri_uf.find(t)).collect();
    comp_roots.sort_unstable();
    comp_roots.dedup();

    let (mut volume, mut area) = (0.0, 0.0);
    let bb = mesh.aabb();
    let o = nalgebra::Vector3::from(bb.center());
    for t in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(t).map(|p| p.coords - o);
        let cr = (b - a).cross(&(c - a));
        area += 0.5 * cr.norm();
        volume += a.dot(&b.cross(&c)) / 6.0;
    }

    MeshReport {
        vertices: nv,
        triangles: mesh.triangles.len(),
        components: comp_roots.len(),
        boundary_edges: boundary,
        boundary_loops: loop_roots.len(),
        non_manifold_edges: nonmanifold,
        non_manifold_vertices: non_manifold_vertices(mesh),
        self_intersecting_pairs: if self_intersections { self_intersections_of(mesh).len() } else { 0 },
        self_intersections_checked: self_intersections,
        closed: boundary == 0 && nonmanifold == 0,
        volume,
        area,
        bbox_min: bb.min,
        bbox_max: bb.max,
        diagonal: bb.diagonal(),
        shortest_edge: if shortest.is_finite() { shortest } else { 0.0 },
        longest_edge: longest,
    }
}

/// Every pair `(i, j)`, `i < j`, of triangles that intersect beyond the
/// feature they share (see [`triangle_pair_intersects`]), sorted.
pub fn self_intersections_of(mesh: &TriMesh) -> Vec<(u32, u32)> {
    let boxes: Vec<Aabb> = (0..mesh.triangles.len()).map(|t| Aabb::from_points(&mesh.corners(t))).collect();
    let bvh = Bvh::build(&boxes);
    self_intersections_with(mesh, &bvh, &boxes)
}

/// As [`self_intersections_of`], with a prebuilt BVH over the triangle boxes.
pub fn self_intersections_with(mesh: &TriMesh, bvh: &Bvh, boxes: &[Aabb]) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    for (i, bi) in boxes.iter().enumerate() {
        let ti = mesh.corners(i);
        let ii = mesh.triangles[i];
        bvh.query(bi, |j| {
            if (j as usize) <= i {
                return;
            }
            let ij = mesh.triangles[j as usize];
            if triangle_pair_intersects(&ti, &mesh.corners(j as usize), Shared::of(&ii, &ij)) {
                out.push((i as u32, j));
            }
        });
    }
    out.sort_unstable();
    out
}

fn non_manifold_vertices(mesh: &TriMesh) -> usize {
    let nv = mesh.positions.len();
    let incidence = super::Incidence::new(mesh);
    let mut count = 0;
    let mut parent: Vec<usize> = Vec::new();
    let mut other: Vec<(u32, usize)> = Vec::new();
    for v in 0..nv {
        let tris = incidence.of(v);
        if tris.len() <= 1 {
            continue;
        }
        parent.clear();
        parent.extend(0..tris.len());
        other.clear();
        for (k, &t) in tris.iter().enumerate() {
            for &x in &mesh.triangles[t as usize] {
                if x as usize == v {
                    continue;
                }
                if let Some(&(_, first)) = other.iter().find(|(y, _)| *y == x) {
                    let (ra, rb) = (root(&mut parent, first), root(&mut parent, k));
                    parent[ra] = rb;
                } else {
                    other.push((x, k));
                }
            }
        }
        let groups = (0..tris.len()).filter(|&k| root(&mut parent, k) == k).count();
        if groups > 1 {
            count += 1;
        }
    }
    count
}

fn root(p: &mut [usize], mut x: usize) -> usize {
    while p[x] != x {
        p[x] = p[p[x]];
        x = p[x];
    }
    x
}

struct UnionFind {
    p: Vec<usize>,
}

impl UnionFind {
    fn new(n: usize) -> Self {
        UnionFind { p: (0..n).collect() }
    }
    fn find(&mut self, x: usize) -> usize {
        root(&mut self.p, x)
    }
    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.p[ra.max(rb)] = ra.min(rb);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::P3;
    use crate::mesh::primitives;

    #[test]
    fn open_hemisphere_has_one_hole() {
        let mut s = primitives::icosphere(3);
        let keep: Vec<[u32; 3]> = s
            .triangles
            .iter()
            .copied()
            .filter(|t| t.iter().all(|&i| s.positions[i as usize].z >= -1e-9))
            .collect();
        s.triangles = keep;
        let r = analyze(&s, true);
        assert_eq!(r.boundary_loops, 1);
        assert!(r.boundary_edges > 0);
        assert!(!r.closed);
        assert_eq!(r.self_intersecting_pairs, 0);
    }

    #[test]
    fn bowtie_vertex_is_non_manifold() {
        let m = TriMesh {
            positions: vec![
                P3::new(0., 0., 0.),
                P3::new(1., 0., 0.),
                P3::new(1., 1., 0.),
                P3::new(-1., 0., 0.),
                P3::new(-1., -1., 0.),
            ],
            triangles: vec![[0, 1, 2], [0, 3, 4]],
            colors: vec![],
        };
        let r = analyze(&m, true);
        assert_eq!(r.non_manifold_vertices, 1);
        assert_eq!(r.components, 2);
        assert_eq!(r.boundary_loops, 1);
    }

    #[test]
    fn two_crossing_boxes_intersect() {
        let t = primitives::Tessellation::default();
        let mut a = primitives::cuboid([1.0, 1.0, 1.0], &t).unwrap();
        let mut b = a.clone();
        b.transform(&nalgebra::Isometry3::translation(0.5, 0.5, 0.5));
        a.append(&b, [1.0; 4]);
        let r = analyze(&a, true);
        assert!(r.self_intersecting_pairs > 0);
        assert_eq!(r.components, 2);
    }
}
