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
    geom::{
        certainly_apart, certainly_opposite_in_plane, triangle_pair_intersects, Aabb, Bvh, Grid, Plane,
        Shared, Stamps, P3, V3,
    },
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
    /// Candidate lists over horizon boxes ([`Broad::set_horizons`]): when
    /// set, they replace the per-test queries of the BVHs.
    lists: Option<Lists>,
    /// Fan certificates ([`Broad::enable_fans`]): when set, neighbouring
    /// elements (sharing a vertex) are left out of the candidate lists and
    /// tested from the fans' neighbour lists instead, only where no fan
    /// certifies them.
    fans: Option<super::fans::Fans>,
}

/// Candidate lists of front propagation (BVH mode).
///
/// Every inner vertex has a horizon, an interval of depths that its accepted
/// and tentative positions stay in until the caller renews it; an element's
/// horizon box bounds its inner triangle over its vertices' horizons (a
/// position is monotone in its depth, in floating point too, so the box of the
/// six end points does). Element b is in a's inner list, and a in b's,
/// whenever their horizon boxes overlap; b is in a's outer list when b's
/// outer box meets a's horizon box. While the horizons hold, every inner
/// triangle lies in its horizon box, so a pair missing from the lists has
/// disjoint boxes and cannot meet: the lists find the same collisions as
/// querying the BVHs, with one query per element per renewal instead of two
/// per test.
struct Lists {
    /// Horizon box per element.
    hbox: Vec<Aabb>,
    /// BVH over `hbox`.
    hbvh: Bvh,
    /// Other elements whose horizon boxes meet this one's (a superset:
    /// entries are added when a partner renews, dropped only when this
    /// element renews).
    inner: Vec<Vec<u32>>,
    /// Elements whose outer box meets this one's horizon box.
    outer: Vec<Vec<u32>>,
    /// Whether the element's own t and t' certainly stay apart over its hull.
    own_apart: Vec<bool>,
    /// Hull per element (its horizon box is the hull's box).
    hulls: Vec<Hull>,
    /// Scratch: elements being renewed.
    renewing: Vec<bool>,
}

impl Broad {
    /// Over the elements' current triangles, all at depth 0; `surface` is the
    /// BVH over their (outer, and so also inner) boxes.
    pub(crate) fn new(elems: &Elements, kind: BroadPhase, surface: Bvh) -> Broad {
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
            inner_bvh: surface.clone(),
            outer_bvh: surface,
            outer_grid: grid.then(|| Grid::build(&elems.outer_box, cell)),
            inner_grid: None,
            accepted: elems.inner_box.clone(),
            cell,
            lists: None,
            fans: None,
        }
    }

    /// Turns on fan certificates (before the first [`Broad::set_horizons`]:
    /// the lists then leave neighbours out), at the elements' current inner
    /// triangles.
    pub(crate) fn enable_fans(&mut self, mut fans: super::fans::Fans, elems: &Elements) {
        debug_assert!(self.lists.is_none());
        fans.update_all(|e| elems.inner_tri(e));
        self.fans = Some(fans);
    }

    /// After the inner triangles of `changed` elements moved: their vertices'
    /// fan certificates.
    pub(crate) fn update_fans(&mut self, mesh: &TriMesh, changed: &[u32], elems: &Elements) {
        if let Some(f) = &mut self.fans {
            f.update(mesh, changed.iter().copied(), |e| elems.inner_tri(e));
        }
    }

    /// Whether [`Broad::set_horizons`] applies (BVH mode).
    pub(crate) fn wants_horizons(&self) -> bool {
        self.kind == BroadPhase::Bvh
    }

    /// Gives the elements of `renewed` (ascending; every element on the first
    /// call) new horizon boxes, `hbox(e)`, and rebuilds their candidate lists.
    /// From the first call on, tests use the lists, which the caller keeps
    /// valid: every inner triangle tested must lie in its element's last
    /// horizon box. Exempt (`tainted`) elements get no list and are in none.
    pub(crate) fn set_horizons(
        &mut self,
        renewed: &[u32],
        hull: impl Fn(usize) -> Hull,
        elems: &Elements,
        tainted: &[bool],
    ) {
        let ne = tainted.len();
        let l = match &mut self.lists {
            Some(l) => {
                for &e in renewed {
                    l.hulls[e as usize] = hull(e as usize);
                    l.hbox[e as usize] = Aabb::from_points(&l.hulls[e as usize].p);
                }
                if renewed.len() > ne / 8 {
                    l.hbvh.refit(&l.hbox);
                } else {
                    for &e in renewed {
                        l.hbvh.update(e, l.hbox[e as usize]);
                    }
                }
                l
            }
            None => {
                debug_assert_eq!(renewed.len(), ne);
                let hulls: Vec<Hull> = (0..ne).map(&hull).collect();
                let boxes: Vec<Aabb> = hulls.iter().map(|h| Aabb::from_points(&h.p)).collect();
                // The horizon boxes grow from the outer ones: the outer tree's
                // shape, refitted, serves them.
                let mut hbvh = self.outer_bvh.clone();
                hbvh.refit(&boxes);
                self.lists.insert(Lists {
                    hulls,
                    hbvh,
                    hbox: boxes,
                    inner: vec![Vec::new(); ne],
                    outer: vec![Vec::new(); ne],
                    own_apart: vec![false; ne],
                    renewing: vec![false; ne],
                })
            }
        };
        if renewed.len() > ne / 4 {
            // Most lists change: rebuild them all, with one descent of the
            // horizon tree against itself and one against the outer tree.
            for e in 0..ne {
                l.inner[e].clear();
                l.outer[e].clear();
                l.own_apart[e] = !tainted[e] && elems.outer_apart(e, &l.hulls[e], e);
            }
            let (hulls, inner) = (&l.hulls, &mut l.inner);
            let fans = self.fans.is_some();
            l.hbvh.self_pairs(|a, b| {
                let (a, b) = (a.min(b) as usize, a.max(b) as usize);
                let listed = !(tainted[a] || tainted[b] || (fans && elems.adjacent(a, b) == 1));
                if listed && !elems.inner_apart(a, &hulls[a], b, &hulls[b]) {
                    inner[a].push(b as u32);
                    inner[b].push(a as u32);
                }
            });
            let outer = &mut l.outer;
            l.hbvh.pairs_with(&self.outer_bvh, |a, b| {
                let (a, b) = (a as usize, b as usize);
                if a != b && !tainted[a] && !tainted[b] && !elems.outer_apart(a, &hulls[a], b) {
                    outer[a].push(b as u32);
                }
            });
            return;
        }
        for &e in renewed {
            l.renewing[e as usize] = true;
        }
        let fans = self.fans.is_some();
        for &e in renewed {
            let e = e as usize;
            let mut inner = std::mem::take(&mut l.inner[e]);
            let mut outer = std::mem::take(&mut l.outer[e]);
            inner.clear();
            outer.clear();
            if !tainted[e] {
                let q = l.hbox[e];
                let h = &l.hulls[e];
                let hulls = &l.hulls;
                l.hbvh.query(&q, |b| {
                    let b = b as usize;
                    if !(b == e || tainted[b] || (fans && elems.adjacent(e, b) == 1)) {
                        let hb = &hulls[b];
                        let apart = if e < b {
                            elems.inner_apart(e, h, b, hb)
                        } else {
                            elems.inner_apart(b, hb, e, h)
                        };
                        if !apart {
                            inner.push(b as u32);
                        }
                    }
                });
                for &b in &inner {
                    let other = &mut l.inner[b as usize];
                    if !l.renewing[b as usize] && !other.contains(&(e as u32)) {
                        other.push(e as u32);
                    }
                }
                l.own_apart[e] = elems.outer_apart(e, h, e);
                self.outer_bvh.query(&q, |b| {
                    let b = b as usize;
                    if b != e && !tainted[b] {
                        let apart = elems.outer_apart(e, h, b);
                        if !apart {
                            outer.push(b as u32);
                        }
                    }
                });
            }
            l.inner[e] = inner;
            l.outer[e] = outer;
        }
        for &e in renewed {
            l.renewing[e as usize] = false;
        }
    }

    /// After the inner triangles of `changed` elements moved.
    pub(crate) fn moved(&mut self, changed: &[u32], elems: &Elements) {
        if self.kind != BroadPhase::Bvh || self.lists.is_some() {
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

    /// Whether element `e`'s own t and t' are certainly apart until its
    /// horizon is renewed (then [`Elements::own`] need not run).
    #[inline]
    pub(crate) fn own_apart(&self, e: usize) -> bool {
        self.lists.as_ref().is_some_and(|l| l.own_apart[e])
    }

    /// Calls `f(b)` for every other element whose inner triangle's box may
    /// meet `e`'s inner triangle's box (callers test the boxes again).
    #[inline]
    pub(crate) fn inner_near_inner(
        &self,
        e: usize,
        elems: &Elements,
        stamps: &mut Stamps,
        mut f: impl FnMut(usize),
    ) {
        if let Some(l) = &self.lists {
            return l.inner[e].iter().for_each(|&b| f(b as usize));
        }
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
        mut f: impl FnMut(usize),
    ) {
        if let Some(l) = &self.lists {
            return l.outer[e].iter().for_each(|&b| f(b as usize));
        }
        near(self.outer_grid.as_ref(), &self.outer_bvh, &elems.inner_box[e], e, stamps, f);
    }
}

/// Where an element's inner triangle can be until its horizon is renewed:
/// each vertex anywhere on the segment between two of the points `p` (vertex
/// k: `p[2k]` and `p[2k + 1]`), so the triangle lies in their convex hull.
/// `ids[j]` is the outer vertex that point j is exactly (at depth 0), or
/// `u32::MAX`.
#[derive(Debug, Clone)]
pub(crate) struct Hull {
    /// End points, m.
    p: [P3; 6],
    /// Outer vertex id of a point at depth 0, else `u32::MAX`.
    ids: [u32; 6],
    /// Sum of the points, m.
    sum: V3,
    /// Largest absolute coordinate, m.
    scale: f64,
    /// Box of the points.
    bx: Aabb,
}

impl Hull {
    /// The hull of the points `p` (with their `ids`, as in [`Hull`]).
    pub(crate) fn new(p: [P3; 6], ids: [u32; 6]) -> Hull {
        let sum = p.iter().fold(V3::zeros(), |s, q| s + q.coords);
        let scale = p.iter().fold(0.0f64, |m, q| m.max(q.x.abs()).max(q.y.abs()).max(q.z.abs()));
        Hull { p, ids, sum, scale, bx: Aabb::from_points(&p) }
    }
}

/// The separating-plane test of [`Elements::inner_apart`], on two sets of
/// points in groups of `per` per triangle corner (the hull's segment ends, or
/// the corners themselves), with their sums. `shared`: the corners of a and
/// b that are the same vertex (the same points in both). The plane's normal
/// is the difference of the centroids of the points not shared, without its
/// component along `along` (if not zero). Every point of a must be at least
/// the margin on one side, every point of b on the other, except the shared
/// points, which must lie within a quarter of the margin of the plane
/// through the first of them. Rigorous for the exact triangles spanned by
/// one point of each group: the margin (1e-9 of `scale`, the largest
/// absolute coordinate) is far above the rounding of these dot products.
#[allow(clippy::too_many_arguments)]
#[inline]
fn lateral_apart(
    pa: &[P3],
    sum_a: V3,
    pb: &[P3],
    sum_b: V3,
    per: usize,
    shared: Option<(usize, usize)>,
    along: V3,
    scale: f64,
) -> bool {
    let margin = 1e-9 * scale;
    let n = pa.len() as f64;
    let centroid = |p: &[P3], sum: V3, skip: Option<usize>| match skip {
        Some(i) => {
            (sum - p[per * i..per * (i + 1)].iter().fold(V3::zeros(), |s, q| s + q.coords)) / (n - per as f64)
        }
        None => sum / n,
    };
    let mut d = centroid(pb, sum_b, shared.map(|s| s.1)) - centroid(pa, sum_a, shared.map(|s| s.0));
    if let Some(u) = along.try_normalize(1e-300) {
        d -= u * d.dot(&u);
    }
    let Some(m) = d.try_normalize(1e-300) else { return false };
    match shared {
        Some((i, j)) => {
            let o = pa[per * i];
            let side = |p: &P3| m.dot(&(p - o));
            pa[per * i..per * (i + 1)].iter().all(|p| side(p).abs() <= 0.25 * margin)
                && pa.iter().enumerate().all(|(k, p)| k / per == i || side(p) < -margin)
                && pb.iter().enumerate().all(|(k, p)| k / per == j || side(p) > margin)
        }
        None => {
            let amax = pa.iter().fold(f64::NEG_INFINITY, |x, p| x.max(m.dot(&p.coords)));
            let bmin = pb.iter().fold(f64::INFINITY, |x, p| x.min(m.dot(&p.coords)));
            amax + margin < bmin
        }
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
/// (exactly, beyond shared features). `fans` holds the certificates of the
/// surface itself (every element at depth 0): neighbours around a certified
/// vertex are not tested.
pub(crate) fn input_intersections(elems: &Elements, broad: &Broad, fans: &super::fans::Fans) -> Vec<bool> {
    let mut tainted = vec![false; elems.len()];
    broad.outer_bvh.self_pairs(|a, b| {
        let (a, b) = (a as usize, b as usize);
        let (x, y) = (&elems.outer[a].ids, &elems.outer[b].ids);
        if x.iter().any(|v| y.contains(v) && fans.ok(*v)) {
            return;
        }
        if elems.outer_pair(a.min(b), a.max(b)) {
            tainted[a] = true;
            tainted[b] = true;
        }
    });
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
    let mut any = !broad.own_apart(a) && elems.own(a, &mut c);
    // With fans, the lists hold no neighbours: those pairs share no vertex.
    let listed_apart = broad.fans.is_some() && broad.lists.is_some();
    if !(any && stop_at_first) {
        broad.inner_near_inner(a, elems, stamps, |b| {
            if (stop_at_first && any) || tainted[b] || changed.is_some_and(|ch| ch[b] && b < a) {
                return;
            }
            c.pairs += 1;
            if !elems.inner_b32[a].overlaps(&elems.inner_b32[b]) {
                return;
            }
            if elems.inner_inner(a, b, listed_apart, &mut c) {
                any = true;
                others.push(b as u32);
            }
        });
    }
    // Every neighbour shares a vertex with a: when all three fans are
    // certified, so are all of them.
    if let Some(fans) = broad
        .fans
        .as_ref()
        .filter(|f| !((any && stop_at_first) || elems.outer[a].ids.iter().all(|&v| f.ok(v))))
    {
        for &(b, sv) in fans.neighbours(a) {
            let b = b as usize;
            if tainted[b] || changed.is_some_and(|ch| ch[b] && b < a) {
                continue;
            }
            if fans.ok(sv[0]) || fans.ok(sv[1]) {
                continue; // certified apart by a fan they share
            }
            c.pairs += 1;
            if sv[1] != u32::MAX && elems.edge_neighbours_apart(a, b, sv) {
                continue;
            }
            if elems.inner_inner(a, b, false, &mut c) {
                any = true;
                others.push(b as u32);
                if stop_at_first {
                    break;
                }
            }
        }
    }
    if !(any && stop_at_first) {
        broad.outer_near_inner(a, elems, stamps, |b| {
            if (stop_at_first && any) || tainted[b] {
                return;
            }
            c.pairs += 1;
            if !elems.inner_b32[a].overlaps(&elems.outer_b32[b]) {
                return;
            }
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
    outer: Vec<Tri>,
    inner: Vec<Tri>,
    /// The boxes again, for the broad phase's structures.
    outer_box: Vec<Aabb>,
    inner_box: Vec<Aabb>,
    /// The f32 boxes again, densely: the first test of a listed pair reads
    /// 24 bytes per triangle instead of a whole record.
    inner_b32: Vec<Box32>,
    outer_b32: Vec<Box32>,
    /// Unit normal of each outer triangle (zero if degenerate).
    outer_normal: Vec<V3>,
}

/// A box in f32, [min x, min y, min z, max x, max y, max z], containing the
/// f64 box it was made from: a compact first rejection of candidate pairs (a
/// pair whose f32 boxes are apart has its f64 boxes apart).
#[derive(Debug, Clone, Copy)]
struct Box32([f32; 6]);

impl Box32 {
    fn of(b: &Aabb) -> Box32 {
        let down = |x: f64| {
            let f = x as f32;
            if f as f64 > x {
                f.next_down()
            } else {
                f
            }
        };
        let up = |x: f64| {
            let f = x as f32;
            if (f as f64) < x {
                f.next_up()
            } else {
                f
            }
        };
        Box32([down(b.min[0]), down(b.min[1]), down(b.min[2]), up(b.max[0]), up(b.max[1]), up(b.max[2])])
    }

    #[inline]
    fn overlaps(&self, o: &Box32) -> bool {
        let (a, b) = (&self.0, &o.0);
        (a[0] <= b[3]) & (b[0] <= a[3]) & (a[1] <= b[4]) & (b[1] <= a[4]) & (a[2] <= b[5]) & (b[2] <= a[5])
    }
}

/// One triangle of an element, as the narrow phase sees it: one record, in
/// the order the tests read it, so that a candidate pair touches few cache
/// lines.
#[derive(Debug, Clone, Copy)]
struct Tri {
    b32: Box32,
    ids: [u32; 3],
    bx: Aabb,
    p: [P3; 3],
    plane: Plane,
    /// Certified orientation of the triangle projected along each axis
    /// (`fans::projected_orientations`).
    o2: [i8; 3],
    /// An inner triangle with no vertex at depth 0: it shares no vertex with
    /// any outer triangle.
    deep: bool,
}

impl Tri {
    fn new(p: [P3; 3], ids: [u32; 3]) -> Tri {
        let bx = Aabb::from_points(&p);
        Tri {
            b32: Box32::of(&bx),
            ids,
            bx,
            p,
            plane: Plane::of(&p),
            o2: super::fans::projected_orientations(&p),
            deep: false,
        }
    }
}

impl Elements {
    /// All elements at the configuration (`inner`, `depth`).
    pub(crate) fn new(mesh: &TriMesh, inner: &[P3], depth: &[f64]) -> Elements {
        let ne = mesh.triangles.len();
        let outer: Vec<Tri> = (0..ne).map(|e| Tri::new(mesh.corners(e), mesh.triangles[e])).collect();
        let outer_box = outer.iter().map(|t| t.bx).collect();
        let outer_b32 = outer.iter().map(|t| t.b32).collect();
        let outer_normal = outer
            .iter()
            .map(|t| {
                (t.p[1] - t.p[0]).cross(&(t.p[2] - t.p[0])).try_normalize(1e-300).unwrap_or_else(V3::zeros)
            })
            .collect();
        let mut me = Elements {
            inner: outer.clone(),
            outer,
            outer_box,
            inner_box: vec![Aabb::EMPTY; ne],
            inner_b32: vec![Box32([0.0; 6]); ne],
            outer_b32,
            outer_normal,
        };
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
        self.inner[e] = Tri::new(
            t.map(|v| inner[v as usize]),
            t.map(|v| if depth[v as usize] == 0.0 { v } else { n + v }),
        );
        self.inner[e].deep = t.iter().all(|&v| depth[v as usize] != 0.0);
        self.inner_box[e] = self.inner[e].bx;
        self.inner_b32[e] = self.inner[e].b32;
    }

    /// For inner triangles `a` and `b` sharing the edge `sv` (outer vertex
    /// ids): whether b's third corner is certainly off a's plane. Triangles
    /// sharing an edge meet beyond it only when coplanar, so then they do
    /// not collide (the first test `pair` would make for them, on its own).
    #[inline]
    pub(crate) fn edge_neighbours_apart(&self, a: usize, b: usize, sv: [u32; 2]) -> bool {
        let ids = &self.outer[b].ids;
        let k = (0..3).find(|&k| ids[k] != sv[0] && ids[k] != sv[1]).unwrap_or(0);
        self.inner[a].plane.side(&self.inner[b].p[k]) != 0
    }

    /// Element `e`'s inner triangle and its projected orientations.
    #[inline]
    pub(crate) fn inner_tri(&self, e: usize) -> (&[P3; 3], [i8; 3]) {
        (&self.inner[e].p, self.inner[e].o2)
    }

    /// Number of elements.
    pub(crate) fn len(&self) -> usize {
        self.outer.len()
    }

    /// Whether the outer triangles of `a` and `b` intersect (the input's own).
    pub(crate) fn outer_pair(&self, a: usize, b: usize) -> bool {
        Self::pair(&self.outer[a], &self.outer[b], &mut Counters::default())
    }

    #[inline]
    fn pair(x: &Tri, y: &Tri, c: &mut Counters) -> bool {
        Self::pair_known(x, y, false, c)
    }

    /// As `pair`; `disjoint`: the caller knows that the triangles share no
    /// vertex id.
    #[inline]
    fn pair_known(x: &Tri, y: &Tri, disjoint: bool, c: &mut Counters) -> bool {
        if !x.b32.overlaps(&y.b32) || !x.bx.overlaps(&y.bx) {
            return false;
        }
        let (shared, mx, my) = if disjoint {
            (Shared::None, [false; 3], [false; 3])
        } else {
            (Shared::of(&x.ids, &y.ids), x.ids.map(|i| y.ids.contains(&i)), y.ids.map(|i| x.ids.contains(&i)))
        };
        if shared == Shared::All {
            return false; // an element at depth 0 everywhere: t' is t
        }
        let planes_apart = if disjoint {
            x.plane.one_side(&y.p) || y.plane.one_side(&x.p)
        } else {
            certainly_apart(&x.p, &x.plane, mx, &y.p, &y.plane, my)
        };
        if planes_apart {
            return false;
        }
        // Filters for what the plane sides leave (saddles, flat regions):
        // certain answers only, the exact test decides the rest.
        let sum = |t: &[P3; 3]| t[0].coords + t[1].coords + t[2].coords;
        let scale =
            |t: &[P3; 3]| t.iter().fold(0.0f64, |m, q| m.max(q.x.abs()).max(q.y.abs()).max(q.z.abs()));
        let lateral = |sh| {
            lateral_apart(&x.p, sum(&x.p), &y.p, sum(&y.p), 1, sh, V3::zeros(), scale(&x.p).max(scale(&y.p)))
        };
        match shared {
            Shared::None if lateral(None) => return false,
            Shared::Vertex(i, j) if lateral(Some((i, j))) => return false,
            Shared::Edge(e, f)
                if certainly_opposite_in_plane(
                    &x.p[e[0]],
                    &x.p[e[1]],
                    &x.p[3 - e[0] - e[1]],
                    &y.p[3 - f[0] - f[1]],
                ) =>
            {
                return false
            }
            _ => {}
        }
        c.exact_tests += 1;
        triangle_pair_intersects(&x.p, &y.p, shared)
    }

    /// Whether element `a`'s inner triangle, anywhere in `hull`, certainly
    /// meets outer triangle `b` at most in the features they share (so the
    /// pair never collides while the hull holds). Sufficient conditions,
    /// from certified plane sides: every hull point is strictly on the inner
    /// side of b's plane, or is a vertex of b at depth 0; or every hull point
    /// is strictly on the inner side of a's outer plane, or is a's own vertex
    /// at depth 0 (on it), and every vertex of b is strictly on the outer
    /// side, or is a vertex of a (on it). Either way the triangles meet only
    /// in points on the plane, which are vertices (or the edge) that the two
    /// triangles share as ids whenever they are there.
    pub(crate) fn outer_apart(&self, a: usize, hull: &Hull, b: usize) -> bool {
        let (pb, ib) = (&self.outer[b].plane, &self.outer[b].ids);
        if pb.all_below_robust(&hull.p, &hull.bx, |k| !(hull.ids[k] != u32::MAX && ib.contains(&hull.ids[k])))
        {
            return true;
        }
        let (pa, ia) = (&self.outer[a].plane, &self.outer[a].ids);
        pa.all_below_robust(&hull.p, &hull.bx, |k| hull.ids[k] == u32::MAX)
            && (0..3).all(|j| ia.contains(&ib[j]) || pa.side(&self.outer[b].p[j]) == 1)
    }

    /// Whether the inner triangles of elements `a` and `b` (a != b), anywhere
    /// in their hulls, certainly meet at most in a vertex they share: a plane
    /// has every point of one hull at least a margin on one side and every
    /// point of the other on the other side, except the points of a shared
    /// outer vertex, which lie within a quarter of the margin of it (so
    /// each configuration has a parallel plane through that vertex's inner
    /// position that separates the rest strictly). Pairs sharing an edge or
    /// more are never certified. The margin, 1e-9 of the largest coordinate,
    /// is far above the rounding of these dot products, which decide nothing
    /// else: a pair left uncertified is tested exactly.
    pub(crate) fn inner_apart(&self, a: usize, ha: &Hull, b: usize, hb: &Hull) -> bool {
        let (ia, ib) = (&self.outer[a].ids, &self.outer[b].ids);
        let sh = Shared::of(ia, ib);
        let shared = match sh {
            Shared::None => None,
            Shared::Vertex(i, j) => Some((i, j)),
            Shared::Edge(..) => None,
            Shared::All => return false,
        };
        if !matches!(sh, Shared::Edge(..)) {
            // Lateral: without the component along the shared vertex's path,
            // or along the mean of the two face normals.
            let along = match shared {
                Some((i, _)) => ha.p[2 * i] - ha.p[2 * i + 1],
                None => self.outer_normal[a] + self.outer_normal[b],
            };
            return lateral_apart(&ha.p, ha.sum, &hb.p, hb.sum, 2, shared, along, ha.scale.max(hb.scale));
        }
        false
    }

    /// Whether the outer triangles share a vertex (for the statistics).
    #[inline]
    fn adjacent(&self, a: usize, b: usize) -> usize {
        let (x, y) = (&self.outer[a].ids, &self.outer[b].ids);
        x.iter().any(|i| (*i == y[0]) | (*i == y[1]) | (*i == y[2])) as usize
    }

    /// Whether the inner triangles of `a` and `b` meet; `apart`: the
    /// caller knows that the elements share no vertex.
    #[inline]
    pub(crate) fn inner_inner(&self, a: usize, b: usize, apart: bool, c: &mut Counters) -> bool {
        let hit = Self::pair_known(&self.inner[a], &self.inner[b], apart, c);
        if hit {
            c.collisions += 1;
            c.kinds[1 - self.adjacent(a, b)] += 1;
        }
        hit
    }

    /// Whether the inner triangle of `a` meets the outer triangle of `b` (a != b).
    #[inline]
    pub(crate) fn inner_outer(&self, a: usize, b: usize, c: &mut Counters) -> bool {
        let hit = Self::pair_known(&self.inner[a], &self.outer[b], self.inner[a].deep, c);
        if hit {
            c.collisions += 1;
            c.kinds[3 - self.adjacent(a, b)] += 1;
        }
        hit
    }

    /// Whether element `a`'s own t and t' meet (a degenerate element).
    #[inline]
    pub(crate) fn own(&self, a: usize, c: &mut Counters) -> bool {
        let hit = Self::pair_known(&self.outer[a], &self.inner[a], self.inner[a].deep, c);
        if hit {
            c.collisions += 1;
            c.kinds[4] += 1;
        }
        hit
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::triangle_pair_intersects;

    struct Rng(crate::geom::testing::XorShift);

    impl Rng {
        fn new(seed: u64) -> Rng {
            Rng(crate::geom::testing::XorShift(seed))
        }

        /// Uniform in [-1, 1), on a coarse grid now and then (exact ties).
        fn next(&mut self) -> f64 {
            let u = self.0.unit();
            if self.0 .0.is_multiple_of(4) {
                (u * 8.0).floor() / 4.0 - 1.0
            } else {
                2.0 * u - 1.0
            }
        }

        fn point(&mut self) -> P3 {
            P3::new(self.next(), self.next(), self.next())
        }
    }

    /// The hull of three vertices at `p`, moving along `n` from depth `lo`
    /// to `hi`, as `Run` computes inner positions.
    fn hull(p: &[P3; 3], n: &[V3; 3], lo: [f64; 3], hi: [f64; 3]) -> Hull {
        let mut q = [P3::origin(); 6];
        for k in 0..3 {
            q[2 * k] = p[k] - n[k] * lo[k];
            q[2 * k + 1] = p[k] - n[k] * hi[k];
        }
        Hull::new(q, [u32::MAX; 6])
    }

    /// Whenever the hull certificates say "apart", no configuration in the
    /// hulls (sampled, with the corners of the depth box) collides exactly.
    #[test]
    fn certified_pairs_never_collide_inside_their_hulls() {
        let mut r = Rng::new(0x9e3779b97f4a7c15);
        let (mut inner_cert, mut outer_cert) = (0, 0);
        for case in 0..4000 {
            // Two triangles, sharing vertex 0 in half of the cases.
            let a = [r.point(), r.point(), r.point()];
            let mut b = [r.point() * 0.5 + V3::new(0.8, 0.0, 0.0), r.point(), r.point()];
            let share = case % 2 == 0;
            if share {
                b[0] = a[0];
            }
            let na = [0, 1, 2].map(|_| r.point().coords.normalize());
            let mut nb = [0, 1, 2].map(|_| r.point().coords.normalize());
            if share {
                nb[0] = na[0];
            }
            let d = |r: &mut Rng| 0.3 * r.next().abs();
            let (lo_a, lo_b) = ([d(&mut r), d(&mut r), d(&mut r)], [d(&mut r), d(&mut r), d(&mut r)]);
            let (mut hi_a, mut hi_b) = (lo_a.map(|x| x + 0.1), lo_b.map(|x| x + 0.1));
            let mut lo_b = lo_b;
            if share {
                lo_b[0] = lo_a[0];
                hi_b[0] = hi_a[0];
            }
            hi_a[1] += 0.05;
            let tri = |p: &[P3; 3], ids| Tri::new(*p, ids);
            let mesh = TriMesh {
                positions: vec![a[0], a[1], a[2], b[0], b[1], b[2]],
                triangles: vec![[0, 1, 2], if share { [0, 4, 5] } else { [3, 4, 5] }],
                colors: vec![],
            };
            let elems = Elements::new(&mesh, &mesh.positions, &[0.0; 6]);
            let (ha, hb) = (hull(&a, &na, lo_a, hi_a), hull(&b, &nb, lo_b, hi_b));
            let ids_b = mesh.triangles[1];
            let inner = elems.inner_apart(0, &ha, 1, &hb);
            let outer = elems.outer_apart(0, &ha, 1);
            inner_cert += inner as usize;
            outer_cert += outer as usize;
            if !(inner || outer) {
                continue;
            }
            for s in 0..40 {
                let t = |k: usize, lo: f64, hi: f64| {
                    let f =
                        if s < 8 { ((s >> k) & 1) as f64 } else { (((s * 7 + k * 13) % 11) as f64) / 10.0 };
                    lo + f * (hi - lo)
                };
                let at = |p: &[P3; 3], n: &[V3; 3], lo: &[f64; 3], hi: &[f64; 3], off: usize| {
                    [0, 1, 2].map(|k| p[k] - n[k] * t(k + off, lo[k], hi[k]))
                };
                let ia = at(&a, &na, &lo_a, &hi_a, 0);
                let mut ib = at(&b, &nb, &lo_b, &hi_b, 3);
                if share {
                    ib[0] = ia[0];
                }
                let (ta, tb) = (tri(&ia, [10, 11, 12]), tri(&ib, ids_b.map(|v| v + 10)));
                if inner {
                    assert!(
                        !triangle_pair_intersects(&ta.p, &tb.p, Shared::of(&ta.ids, &tb.ids)),
                        "case {case}: inner pair certified apart collides"
                    );
                }
                if outer {
                    assert!(
                        !triangle_pair_intersects(&ia, &b, Shared::None),
                        "case {case}: inner-outer pair certified apart collides"
                    );
                }
            }
        }
        // The certificates must also say "apart" often, or they test nothing.
        assert!(inner_cert > 200 && outer_cert > 200, "{inner_cert} {outer_cert}");
    }

    /// The filters in `pair` only ever answer where the exact test agrees.
    #[test]
    fn pair_filters_agree_with_the_exact_test() {
        let mut r = Rng::new(12345);
        let mut hits = 0;
        for case in 0..20000 {
            let a = [r.point(), r.point(), r.point()];
            let mut b = [r.point(), r.point(), r.point()];
            let mut ids_b = [3, 4, 5];
            match case % 3 {
                0 => {}
                1 => {
                    b[0] = a[0];
                    ids_b[0] = 0;
                }
                _ => {
                    // Shared edge, often coplanar (flat regions).
                    b[0] = a[1];
                    b[1] = a[0];
                    ids_b = [1, 0, 5];
                    if case % 2 == 0 {
                        let w = r.next();
                        b[2] = P3::from(a[0].coords * w + a[1].coords * (1.0 - w) - (a[2] - a[0]) * r.next());
                    }
                }
            }
            if (0..3).any(|k| ids_b[k] >= 3 && a.contains(&b[k])) {
                continue; // not the sharing the ids say
            }
            let (x, y) = (Tri::new(a, [0, 1, 2]), Tri::new(b, ids_b));
            let exact = triangle_pair_intersects(&a, &b, Shared::of(&x.ids, &y.ids));
            hits += exact as usize;
            assert_eq!(Elements::pair(&x, &y, &mut Counters::default()), exact, "case {case}");
        }
        assert!(hits > 1000, "{hits}");
    }
}
