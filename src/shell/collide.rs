//! Collision tests between shell elements, and the broad phase that feeds them.
//!
//! A shell element is the "thick triangle" between an outer triangle t (on
//! S) and its inner copy t' (on S'). Two elements collide when t1 or t1' meets
//! t2' or t1' meets t2 (S-S pairs are the input, unchanged), or when an
//! element's own t and t' meet, all beyond the features they share: an inner
//! vertex of depth 0 *is* its outer vertex, so adjacency through it counts as
//! sharing, like adjacency on one surface (see `geom::triangle_pair_intersects`).
//!
//! Broad phase: two BVHs, one over the outer triangles (static) and one over
//! the inner triangles, built over the surface and updated incrementally as
//! inner vertices move (`Bvh::update`, or a full refit when most moved).
//! Each iteration queries them only with the inner triangles that moved, so
//! the work follows the actual neighbourhood of each triangle, not the
//! requested thickness. Candidate pairs then go through a certified
//! floating-point plane-side filter, and only then the exact predicates.

use crate::{
    geom::{certainly_apart, triangle_pair_intersects, Aabb, Bvh, Plane, Shared, P3},
    mesh::TriMesh,
};

/// The broad phase: BVHs over the outer and the current inner triangles.
pub(crate) struct Broad {
    outer: Bvh,
    inner: Bvh,
}

impl Broad {
    /// Over the elements' current triangles.
    pub(crate) fn new(elems: &Elements) -> Broad {
        Broad { outer: Bvh::build(&elems.outer_box), inner: Bvh::build(&elems.inner_box) }
    }

    /// After element `e`'s inner triangle changed.
    #[inline]
    pub(crate) fn update(&mut self, e: usize, elems: &Elements) {
        self.inner.update(e as u32, elems.inner_box[e]);
    }

    /// After most inner triangles changed.
    pub(crate) fn refit(&mut self, elems: &Elements) {
        self.inner.refit(&elems.inner_box);
    }

    /// Calls `f(b)` for every other element whose inner triangle's box meets
    /// `e`'s inner triangle's box.
    #[inline]
    pub(crate) fn inner_near_inner(&self, e: usize, elems: &Elements, mut f: impl FnMut(usize)) {
        self.inner.query(&elems.inner_box[e], |b| {
            if b as usize != e {
                f(b as usize)
            }
        });
    }

    /// Calls `f(b)` for every other element whose outer triangle's box meets
    /// `e`'s inner triangle's box.
    #[inline]
    pub(crate) fn outer_near_inner(&self, e: usize, elems: &Elements, mut f: impl FnMut(usize)) {
        self.outer.query(&elems.inner_box[e], |b| {
            if b as usize != e {
                f(b as usize)
            }
        });
    }
}

/// Elements whose outer triangle intersects another one in the input
/// (exactly, beyond shared features).
pub(crate) fn input_intersections(elems: &Elements, broad: &Broad) -> Vec<bool> {
    let mut tainted = vec![false; elems.len()];
    for a in 0..elems.len() {
        broad.outer.query(&elems.outer_box[a], |b| {
            let b = b as usize;
            if b > a && elems.outer_pair(a, b) {
                tainted[a] = true;
                tainted[b] = true;
            }
        });
    }
    tainted
}

/// Counters of the narrow phase.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Counters {
    /// Triangle pairs given to the exact test.
    pub exact_tests: u64,
    /// Element pairs (or single elements) found colliding.
    pub collisions: u64,
    /// Collisions by kind: [inner-inner sharing a vertex, inner-inner apart,
    /// outer-inner sharing, outer-inner apart, own t-t'].
    pub kinds: [u64; 5],
}

/// Per-element triangles and boxes of one configuration of inner vertices,
/// refreshed only for the elements whose vertices moved.
#[derive(Debug, Clone)]
pub(crate) struct Elements {
    outer: Vec<[P3; 3]>,
    outer_ids: Vec<[u32; 3]>,
    outer_box: Vec<Aabb>,
    outer_plane: Vec<Plane>,
    inner: Vec<[P3; 3]>,
    inner_ids: Vec<[u32; 3]>,
    inner_box: Vec<Aabb>,
    inner_plane: Vec<Plane>,
}

/// One triangle of an element, as the narrow phase sees it.
struct Tri<'a> {
    p: &'a [P3; 3],
    ids: &'a [u32; 3],
    bx: &'a Aabb,
    plane: &'a Plane,
}

impl Elements {
    /// All elements at the configuration (`inner`, `depth`).
    pub(crate) fn new(mesh: &TriMesh, inner: &[P3], depth: &[f64]) -> Elements {
        let ne = mesh.triangles.len();
        let outer: Vec<[P3; 3]> = (0..ne).map(|e| mesh.corners(e)).collect();
        let outer_box = outer.iter().map(Aabb::from_points).collect();
        let outer_plane = outer.iter().map(Plane::of).collect();
        let mut me = Elements {
            outer,
            outer_ids: mesh.triangles.clone(),
            outer_box,
            outer_plane,
            inner: vec![[P3::origin(); 3]; ne],
            inner_ids: vec![[0; 3]; ne],
            inner_box: vec![Aabb::EMPTY; ne],
            inner_plane: Vec::with_capacity(ne),
        };
        me.inner_plane.resize(ne, Plane::of(&[P3::origin(); 3]));
        for e in 0..ne {
            me.refresh(mesh, e, inner, depth);
        }
        me
    }

    /// Recomputes element `e`'s inner triangle from (`inner`, `depth`). An
    /// inner vertex of depth 0 is its outer vertex (same id).
    #[inline]
    pub(crate) fn refresh(&mut self, mesh: &TriMesh, e: usize, inner: &[P3], depth: &[f64]) {
        let n = mesh.positions.len() as u32;
        let t = mesh.triangles[e];
        self.inner[e] = t.map(|v| inner[v as usize]);
        self.inner_ids[e] = t.map(|v| if depth[v as usize] == 0.0 { v } else { n + v });
        self.inner_box[e] = Aabb::from_points(&self.inner[e]);
        self.inner_plane[e] = Plane::of(&self.inner[e]);
    }

    /// Number of elements.
    pub(crate) fn len(&self) -> usize {
        self.outer.len()
    }

    /// Whether the outer triangles of `a` and `b` intersect (the input's own).
    pub(crate) fn outer_pair(&self, a: usize, b: usize) -> bool {
        Self::pair(&self.outer_tri(a), &self.outer_tri(b), &mut Counters::default())
    }

    #[inline]
    fn outer_tri(&self, e: usize) -> Tri<'_> {
        Tri {
            p: &self.outer[e],
            ids: &self.outer_ids[e],
            bx: &self.outer_box[e],
            plane: &self.outer_plane[e],
        }
    }

    #[inline]
    fn inner_tri(&self, e: usize) -> Tri<'_> {
        Tri {
            p: &self.inner[e],
            ids: &self.inner_ids[e],
            bx: &self.inner_box[e],
            plane: &self.inner_plane[e],
        }
    }

    #[inline]
    fn pair(x: &Tri<'_>, y: &Tri<'_>, c: &mut Counters) -> bool {
        if !x.bx.overlaps(y.bx) {
            return false;
        }
        let shared = Shared::of(x.ids, y.ids);
        if shared == Shared::All {
            return false; // an element at depth 0 everywhere: t' is t
        }
        let mx = x.ids.map(|i| y.ids.contains(&i));
        let my = y.ids.map(|i| x.ids.contains(&i));
        if certainly_apart(x.p, x.plane, mx, y.p, y.plane, my) {
            return false;
        }
        c.exact_tests += 1;
        triangle_pair_intersects(x.p, y.p, shared)
    }

    /// Whether the outer triangles share a vertex (for the statistics).
    #[inline]
    fn adjacent(&self, a: usize, b: usize) -> usize {
        (Shared::of(&self.outer_ids[a], &self.outer_ids[b]) != Shared::None) as usize
    }

    /// Whether the inner triangles of `a` and `b` meet.
    #[inline]
    pub(crate) fn inner_inner(&self, a: usize, b: usize, c: &mut Counters) -> bool {
        let hit = Self::pair(&self.inner_tri(a), &self.inner_tri(b), c);
        if hit {
            c.collisions += 1;
            c.kinds[1 - self.adjacent(a, b)] += 1;
        }
        hit
    }

    /// Whether the inner triangle of `a` meets the outer triangle of `b` (a != b).
    #[inline]
    pub(crate) fn inner_outer(&self, a: usize, b: usize, c: &mut Counters) -> bool {
        let hit = Self::pair(&self.inner_tri(a), &self.outer_tri(b), c);
        if hit {
            c.collisions += 1;
            c.kinds[3 - self.adjacent(a, b)] += 1;
        }
        hit
    }

    /// Whether element `a`'s own t and t' meet (a degenerate element).
    #[inline]
    pub(crate) fn own(&self, a: usize, c: &mut Counters) -> bool {
        let hit = Self::pair(&self.outer_tri(a), &self.inner_tri(a), c);
        if hit {
            c.collisions += 1;
            c.kinds[4] += 1;
        }
        hit
    }
}
