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
    geom::{certainly_apart, triangle_pair_intersects, Aabb, Bvh, Grid, Plane, Shared, Stamps, P3},
    mesh::TriMesh,
};

/// Which spatial structure the broad phase uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum BroadPhase {
    /// Uniform grid with spatial hashing, rebuilt once per round over the
    /// boxes of each inner triangle's current and next position.
    Grid,
    /// Bounding-volume hierarchy, built once and refitted as triangles move.
    /// The default: measured faster (BENCHMARKS.md).
    #[default]
    Bvh,
}

/// The broad phase: a static structure over the outer triangles and a moving
/// one over the inner triangles.
pub(crate) struct Broad {
    kind: BroadPhase,
    outer_bvh: Bvh,
    inner_bvh: Bvh,
    outer_grid: Option<Grid>,
    inner_grid: Option<Grid>,
    /// Inner boxes of the accepted configuration (grid mode).
    accepted: Vec<Aabb>,
    cell: f64,
}

impl Broad {
    /// Over the elements' current triangles.
    pub(crate) fn new(elems: &Elements, kind: BroadPhase) -> Broad {
        let n = elems.len().max(1) as f64;
        let cell = elems
            .outer_box
            .iter()
            .map(|b| (0..3).map(|k| b.max[k] - b.min[k]).fold(0.0, f64::max))
            .sum::<f64>()
            / n;
        let cell = if cell > 0.0 && cell.is_finite() { cell } else { 1.0 };
        let grid = kind == BroadPhase::Grid;
        Broad {
            kind,
            outer_bvh: Bvh::build(&elems.outer_box),
            inner_bvh: Bvh::build(&elems.inner_box),
            outer_grid: grid.then(|| Grid::build(&elems.outer_box, cell)),
            inner_grid: None,
            accepted: elems.inner_box.clone(),
            cell,
        }
    }

    /// After the inner triangles of `changed` elements moved.
    pub(crate) fn moved(&mut self, changed: &[u32], elems: &Elements) {
        if self.kind != BroadPhase::Bvh {
            return;
        }
        if changed.len() > elems.len() / 8 {
            self.inner_bvh.refit(&elems.inner_box);
        } else {
            for &e in changed {
                self.inner_bvh.update(e, elems.inner_box[e as usize]);
            }
        }
    }

    /// At the start of a round, with every inner triangle at its tentative
    /// position: in grid mode, rebuilds the inner grid over the boxes of the
    /// accepted and the tentative positions together, so that the round's
    /// moves and take-backs all stay covered.
    pub(crate) fn begin_round(&mut self, elems: &Elements) {
        if self.kind == BroadPhase::Grid {
            let boxes: Vec<Aabb> =
                self.accepted.iter().zip(&elems.inner_box).map(|(a, b)| a.union(b)).collect();
            self.inner_grid = Some(Grid::build(&boxes, self.cell));
        }
    }

    /// Calls `f(b)` for every outer triangle whose box meets `q`.
    pub(crate) fn outer_bvh_query(&self, q: &Aabb, f: impl FnMut(u32)) {
        self.outer_bvh.query(q, f);
    }

    /// Whether [`Broad::begin_round`] / [`Broad::end_round`] matter.
    pub(crate) fn needs_rounds(&self) -> bool {
        self.kind == BroadPhase::Grid
    }

    /// At the end of a round, with every inner triangle where it stays.
    pub(crate) fn end_round(&mut self, elems: &Elements) {
        if self.kind == BroadPhase::Grid {
            self.accepted.copy_from_slice(&elems.inner_box);
        }
    }

    /// Calls `f(b)` for every other element whose inner triangle's box may
    /// meet `e`'s inner triangle's box (callers test the boxes again).
    #[inline]
    pub(crate) fn inner_near_inner(
        &self,
        e: usize,
        elems: &Elements,
        stamps: &mut Stamps,
        f: impl FnMut(usize),
    ) {
        let grid = self.inner_grid.as_ref().filter(|_| self.kind == BroadPhase::Grid);
        near(grid, &self.inner_bvh, &elems.inner_box[e], e, stamps, f);
    }

    /// Calls `f(b)` for every other element whose outer triangle's box meets
    /// `e`'s inner triangle's box.
    #[inline]
    pub(crate) fn outer_near_inner(
        &self,
        e: usize,
        elems: &Elements,
        stamps: &mut Stamps,
        f: impl FnMut(usize),
    ) {
        near(self.outer_grid.as_ref(), &self.outer_bvh, &elems.inner_box[e], e, stamps, f);
    }
}

/// Items of `grid` (or else `bvh`) whose boxes meet `q`, except `skip`.
#[inline]
fn near(
    grid: Option<&Grid>,
    bvh: &Bvh,
    q: &Aabb,
    skip: usize,
    stamps: &mut Stamps,
    mut f: impl FnMut(usize),
) {
    let mut g = |b: u32| {
        if b as usize != skip {
            f(b as usize)
        }
    };
    match grid {
        Some(grid) => grid.query(q, stamps, &mut g),
        None => bvh.query(q, &mut g),
    }
}

/// Elements whose outer triangle intersects another one in the input
/// (exactly, beyond shared features).
pub(crate) fn input_intersections(elems: &Elements, broad: &Broad) -> Vec<bool> {
    let mut tainted = vec![false; elems.len()];
    for a in 0..elems.len() {
        broad.outer_bvh.query(&elems.outer_box[a], |b| {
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
    /// Triangle pairs whose boxes the broad phase returned.
    pub pairs: u64,
    /// Triangle pairs given to the exact test.
    pub exact_tests: u64,
    /// Element pairs (or single elements) found colliding.
    pub collisions: u64,
    /// Collisions by kind: [inner-inner sharing a vertex, inner-inner apart,
    /// outer-inner sharing, outer-inner apart, own t-t'].
    pub kinds: [u64; 5],
}

impl Counters {
    /// Adds `o` into `self`.
    pub(crate) fn add(&mut self, o: &Counters) {
        self.pairs += o.pairs;
        self.exact_tests += o.exact_tests;
        self.collisions += o.collisions;
        for k in 0..5 {
            self.kinds[k] += o.kinds[k];
        }
    }
}

/// What testing one moved element found.
pub(crate) struct ElementHits {
    /// The element itself collides with something.
    pub any: bool,
    /// The other elements it collides with.
    pub others: Vec<u32>,
    /// Counters of the tests run.
    pub counters: Counters,
}

/// Tests the moved inner triangle of element `a` against its own outer
/// triangle, the inner triangles near it (skipping changed ones of smaller id
/// when `changed` is given: that pair is tested from the other end) and the
/// outer triangles near it. Exempt (`tainted`) elements are skipped.
pub(crate) fn test_element(
    a: usize,
    elems: &Elements,
    broad: &Broad,
    tainted: &[bool],
    changed: Option<&[bool]>,
    stamps: &mut Stamps,
    stop_at_first: bool,
) -> ElementHits {
    let mut c = Counters::default();
    let mut others = Vec::new();
    let mut any = elems.own(a, &mut c);
    if !(any && stop_at_first) {
        broad.inner_near_inner(a, elems, stamps, |b| {
            if (stop_at_first && any) || tainted[b] || changed.is_some_and(|ch| ch[b] && b < a) {
                return;
            }
            c.pairs += 1;
            if elems.inner_inner(a, b, &mut c) {
                any = true;
                others.push(b as u32);
            }
        });
    }
    if !(any && stop_at_first) {
        broad.outer_near_inner(a, elems, stamps, |b| {
            if (stop_at_first && any) || tainted[b] {
                return;
            }
            c.pairs += 1;
            if elems.inner_outer(a, b, &mut c) {
                any = true;
                others.push(b as u32);
            }
        });
    }
    ElementHits { any, others, counters: c }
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
