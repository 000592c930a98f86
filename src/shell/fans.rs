//! Fan certificates: the inner triangles around a vertex that cannot meet
//! each other, checked with one filtered 2D orientation per triangle instead
//! of a triangle-pair test per pair of neighbours.
//!
//! The fan of vertex v is the triangles using it. When that fan is a closed
//! disk (every edge v-r used by exactly two of its triangles, the ring
//! vertices distinct) and its inner triangles, projected along a coordinate
//! axis, are all certainly positively oriented and wind around v exactly
//! once, the projection is one-to-one on the fan: the fan is the graph of a
//! piecewise-linear function over a star-shaped polygon. Two of its
//! triangles then meet only where their projections do, which is the edge or
//! the vertex v they share, and both lift that to the same points. So no
//! pair of triangles sharing v collides (beyond what they share), and a pair
//! sharing an edge is settled by either end's fan.
//!
//! Exactness: the orientations come from Shewchuk's filter (an uncertain
//! sign fails the certificate), and the winding number is counted along one
//! coordinate direction by comparing coordinates, which is exact. With every
//! sector positive, the sector of triangle (v, a, b) contains the direction
//! +u exactly when a_w <= v_w < b_w in the (u, w) projection, so the count of
//! such sectors is the winding number.

use crate::{geom::P3, mesh::TriMesh};

/// Per-vertex fan certificates over the current inner triangles, and each
/// element's neighbours (the elements sharing a vertex with it).
pub(crate) struct Fans {
    /// Per vertex: the axis its fan is first projected along (the vertex
    /// normal's dominant axis), or `None` when the fan is not a closed disk
    /// (then it is never certified).
    axis: Vec<Option<u8>>,
    /// Whether the vertex's fan is certified apart, at the current triangles.
    ok: Vec<bool>,
    /// Corner of each vertex in each triangle of its fan, in incidence order.
    start: Vec<u32>,
    corner: Vec<(u32, u8)>,
    /// Neighbours of each element: (other element, shared vertices; unused
    /// slots `u32::MAX`). Elements sharing all three vertices (duplicates)
    /// have no shared vertex listed, so they are never certified.
    adj_start: Vec<u32>,
    adj: Vec<(u32, [u32; 2])>,
    /// Scratch for [`Fans::update`].
    seen: Vec<u32>,
    epoch: u32,
}

impl Fans {
    /// The fans of `mesh` (the working copy of the shell); each is tried
    /// first along the dominant axis of its vertex normal.
    pub(crate) fn new(mesh: &TriMesh, normals: &[crate::geom::V3], inc: &crate::mesh::Incidence) -> Fans {
        let nv = mesh.positions.len();
        let ne = mesh.triangles.len();
        let mut start = Vec::with_capacity(nv + 1);
        let mut corner = Vec::with_capacity(3 * ne);
        let mut axis = Vec::with_capacity(nv);
        start.push(0);
        let mut ring: Vec<(u32, u32)> = Vec::new();
        for v in 0..nv {
            ring.clear();
            for &e in inc.of(v) {
                let t = mesh.triangles[e as usize];
                let c = t.iter().position(|&x| x as usize == v).unwrap_or(0);
                corner.push((e, c as u8));
                ring.push((t[(c + 1) % 3], t[(c + 2) % 3]));
            }
            start.push(corner.len() as u32);
            let n = normals[v];
            let k = (0..3).fold(0, |k, j| if n[j].abs() > n[k].abs() { j } else { k });
            let closed = closed_disk(v as u32, &ring) && n[k] != 0.0;
            axis.push(closed.then_some(k as u8));
        }
        let mut adj_start = Vec::with_capacity(ne + 1);
        let mut adj = Vec::with_capacity(13 * ne);
        adj_start.push(0);
        // `mark[b] == a + 1`: b is already a neighbour of a.
        let mut mark = vec![0u32; ne];
        for (a, ta) in mesh.triangles.iter().enumerate() {
            mark[a] = a as u32 + 1;
            for &v in ta {
                for &b in inc.of(v as usize) {
                    if mark[b as usize] == a as u32 + 1 {
                        continue;
                    }
                    mark[b as usize] = a as u32 + 1;
                    let tb = &mesh.triangles[b as usize];
                    let mut sv = [u32::MAX; 2];
                    let mut n = 0;
                    for &w in ta {
                        if tb.contains(&w) {
                            if n < 2 {
                                sv[n] = w;
                            }
                            n += 1;
                        }
                    }
                    if n > 2 {
                        sv = [u32::MAX; 2];
                    }
                    adj.push((b, sv));
                }
            }
            adj_start.push(adj.len() as u32);
        }
        Fans { axis, ok: vec![false; nv], start, corner, adj_start, adj, seen: vec![0; nv], epoch: 0 }
    }

    /// Recomputes the certificates of every vertex of the elements `changed`
    /// (all elements whose inner triangle changed since the last call), from
    /// the inner triangles `tri(e)`.
    pub(crate) fn update<'t>(
        &mut self,
        mesh: &TriMesh,
        changed: impl IntoIterator<Item = u32>,
        tri: impl Fn(usize) -> (&'t [P3; 3], [i8; 3]),
    ) {
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            self.seen.iter_mut().for_each(|s| *s = u32::MAX);
            self.epoch = 1;
        }
        for e in changed {
            for &v in &mesh.triangles[e as usize] {
                let v = v as usize;
                if self.seen[v] != self.epoch {
                    self.seen[v] = self.epoch;
                    self.ok[v] = self.certify(v, &tri);
                }
            }
        }
    }

    /// Every vertex, from the inner triangles `tri(e)`.
    pub(crate) fn update_all<'t>(&mut self, tri: impl Fn(usize) -> (&'t [P3; 3], [i8; 3])) {
        for v in 0..self.ok.len() {
            self.ok[v] = self.certify(v, &tri);
        }
    }

    fn certify<'t>(&self, v: usize, tri: &impl Fn(usize) -> (&'t [P3; 3], [i8; 3])) -> bool {
        let Some(first) = self.axis[v] else { return false };
        let fan = &self.corner[self.start[v] as usize..self.start[v + 1] as usize];
        // Any axis along which the fan projects one-to-one will do; the
        // vertex normal's dominant axis first.
        (0..3).map(|j| (first as usize + j) % 3).any(|k| {
            let s = tri(fan[0].0 as usize).1[k];
            if s == 0 || fan.iter().any(|&(e, _)| tri(e as usize).1[k] != s) {
                return false;
            }
            // The (u, w) projection in which the fan is positively oriented.
            let w = if s > 0 { (k + 2) % 3 } else { (k + 1) % 3 };
            let winding: u32 = fan
                .iter()
                .map(|&(e, c)| {
                    let (p, c) = (tri(e as usize).0, c as usize);
                    let (pv, pa, pb) = (p[c][w], p[(c + 1) % 3][w], p[(c + 2) % 3][w]);
                    (pa <= pv && pv < pb) as u32
                })
                .sum();
            winding == 1
        })
    }

    /// Whether every pair of inner triangles around `v` is certified apart.
    #[inline]
    pub(crate) fn ok(&self, v: u32) -> bool {
        v != u32::MAX && self.ok[v as usize]
    }

    /// The neighbours of element `a`, with the vertices each shares with it.
    #[inline]
    pub(crate) fn neighbours(&self, a: usize) -> &[(u32, [u32; 2])] {
        &self.adj[self.adj_start[a] as usize..self.adj_start[a + 1] as usize]
    }
}

/// Whether the directed ring edges `ring` (a -> b for each triangle (v, a, b)
/// around `v`) form one cycle through distinct vertices other than `v`, of
/// length at least 3.
fn closed_disk(v: u32, ring: &[(u32, u32)]) -> bool {
    let m = ring.len();
    if m < 3 || ring.iter().any(|&(a, b)| a == v || b == v || a == b) {
        return false;
    }
    for i in 0..m {
        for j in i + 1..m {
            if ring[i].0 == ring[j].0 || ring[i].1 == ring[j].1 {
                return false;
            }
        }
    }
    // Each vertex starts and ends at most one edge, so following a -> b
    // from the first edge either returns to its start or stops; one cycle of
    // all m edges returns after exactly m.
    let mut at = ring[0].1;
    for _ in 1..m {
        if at == ring[0].0 {
            return false; // a shorter cycle: more than one
        }
        match ring.iter().find(|e| e.0 == at) {
            Some(e) => at = e.1,
            None => return false,
        }
    }
    at == ring[0].0
}

/// Per axis k, the certified sign of the k-th component of the normal
/// (p1 - p0) x (p2 - p0), i.e. of the orientation of the triangle projected
/// along axis k in coordinates (k + 1, k + 2); 0 when uncertain.
#[inline]
pub(crate) fn projected_orientations(p: &[P3; 3]) -> [i8; 3] {
    let o = |i: usize, j: usize| {
        crate::geom::orient2d_sign([p[0][i], p[0][j]], [p[1][i], p[1][j]], [p[2][i], p[2][j]])
    };
    [o(1, 2), o(2, 0), o(0, 1)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{triangle_pair_intersects, Shared, V3};

    use crate::geom::testing::XorShift as Rng;

    /// A fan of `m` triangles around vertex 0, ring vertices 1..=m.
    fn fan_mesh(ring: &[P3], centre: P3) -> TriMesh {
        let m = ring.len() as u32;
        let mut positions = vec![centre];
        positions.extend_from_slice(ring);
        let triangles = (0..m).map(|i| [0, 1 + i, 1 + (i + 1) % m]).collect();
        TriMesh { positions, triangles, colors: vec![] }
    }

    /// Whenever a fan is certified, no two of its triangles intersect beyond
    /// what they share (exact test); and the certificate is neither always
    /// on nor always off, and the uncertified fans include colliding ones.
    #[test]
    fn certified_fans_never_have_colliding_pairs() {
        let mut r = Rng(0x2545f4914f6cdd1d);
        let (mut certified, mut colliding_uncertified) = (0, 0);
        let cases = 3000;
        for case in 0..cases {
            let m = 3 + case % 8;
            // A wavy disk; now and then a ring vertex pulled across the
            // centre or far up, which folds the fan.
            let ring: Vec<P3> = (0..m)
                .map(|i| {
                    let a = std::f64::consts::TAU * (i as f64 + 0.6 * (r.unit() - 0.5)) / m as f64;
                    let rad = 0.3 + r.unit();
                    let mut p = P3::new(rad * a.cos(), rad * a.sin(), 0.8 * (r.unit() - 0.5));
                    if r.unit() < 0.15 {
                        p.x = -p.x * r.unit();
                        p.y = -p.y * r.unit();
                        p.z += 2.0 * (r.unit() - 0.5);
                    }
                    p
                })
                .collect();
            let centre = P3::new(0.2 * (r.unit() - 0.5), 0.2 * (r.unit() - 0.5), 0.3 * (r.unit() - 0.5));
            let mut mesh = fan_mesh(&ring, centre);
            // Tilt the whole fan so that each axis gets to be the projection.
            let t = r.unit() * 3.0;
            let rot = nalgebra::Rotation3::from_axis_angle(
                &nalgebra::Unit::new_normalize(V3::new(1.0, 0.4, -0.3)),
                t,
            );
            for p in &mut mesh.positions {
                *p = rot * *p;
            }
            let normals: Vec<V3> = (0..=m).map(|_| rot * V3::z()).collect();
            let inc = crate::mesh::Incidence::new(&mesh);
            let mut fans = Fans::new(&mesh, &normals, &inc);
            let tris: Vec<([P3; 3], [i8; 3])> = (0..m)
                .map(|e| {
                    let c = mesh.corners(e);
                    (c, projected_orientations(&c))
                })
                .collect();
            fans.update_all(|e| (&tris[e].0, tris[e].1));
            let ok = fans.ok(0);
            let mut collide = false;
            for a in 0..m {
                for b in a + 1..m {
                    let sh = Shared::of(&mesh.triangles[a], &mesh.triangles[b]);
                    collide |= triangle_pair_intersects(&tris[a].0, &tris[b].0, sh);
                }
            }
            assert!(!(ok && collide), "case {case}: certified fan has a colliding pair");
            certified += ok as usize;
            colliding_uncertified += (!ok && collide) as usize;
            assert!((1..=m).all(|v| !fans.ok(v as u32)), "open fans are never certified");
        }
        assert!(certified > cases / 4 && certified < cases * 9 / 10, "{certified} of {cases}");
        assert!(colliding_uncertified > 50, "{colliding_uncertified}");
    }

    #[test]
    fn closed_disks_are_recognised() {
        assert!(closed_disk(0, &[(1, 2), (2, 3), (3, 1)]));
        assert!(closed_disk(0, &[(3, 1), (1, 2), (2, 3)]));
        assert!(!closed_disk(0, &[(1, 2), (2, 3)]), "open");
        assert!(!closed_disk(0, &[(1, 2), (2, 1), (3, 4), (4, 3)]), "two cycles");
        assert!(!closed_disk(0, &[(1, 2), (2, 3), (3, 1), (1, 4)]), "a vertex twice");
        assert!(!closed_disk(0, &[(1, 2), (2, 0), (0, 1)]), "the centre on the ring");
    }
}
