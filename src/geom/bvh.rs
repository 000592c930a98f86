//! A static bounding-volume hierarchy over axis-aligned boxes.
//!
//! Built top-down by median split along the longest axis of the centroid
//! bounds; nodes are stored flat, in depth-first order. Queries use an explicit
//! stack and visit items in a deterministic order.

use super::P3;

/// An axis-aligned bounding box, in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Minimum corner.
    pub min: [f64; 3],
    /// Maximum corner.
    pub max: [f64; 3],
}

impl Aabb {
    /// The empty box (contains nothing; the identity for [`Aabb::union`]).
    pub const EMPTY: Aabb = Aabb { min: [f64::INFINITY; 3], max: [f64::NEG_INFINITY; 3] };

    /// The smallest box containing all `points`.
    pub fn from_points<'a>(points: impl IntoIterator<Item = &'a P3>) -> Aabb {
        let mut b = Aabb::EMPTY;
        for p in points {
            b.grow(p);
        }
        b
    }

    /// Extends the box to contain `p`.
    #[inline]
    pub fn grow(&mut self, p: &P3) {
        for k in 0..3 {
            self.min[k] = self.min[k].min(p[k]);
            self.max[k] = self.max[k].max(p[k]);
        }
    }

    /// The smallest box containing both boxes.
    #[inline]
    pub fn union(&self, o: &Aabb) -> Aabb {
        let mut r = *self;
        for k in 0..3 {
            r.min[k] = r.min[k].min(o.min[k]);
            r.max[k] = r.max[k].max(o.max[k]);
        }
        r
    }

    /// The box grown by `margin` metres on every side.
    #[inline]
    pub fn inflated(&self, margin: f64) -> Aabb {
        let mut r = *self;
        for k in 0..3 {
            r.min[k] -= margin;
            r.max[k] += margin;
        }
        r
    }

    /// Whether the closed boxes share at least one point.
    #[inline]
    pub fn overlaps(&self, o: &Aabb) -> bool {
        (0..3).all(|k| self.min[k] <= o.max[k] && o.min[k] <= self.max[k])
    }

    /// Whether the box contains no point.
    pub fn is_empty(&self) -> bool {
        (0..3).any(|k| self.min[k] > self.max[k])
    }

    /// Length of the diagonal, metres (0 for an empty box).
    pub fn diagonal(&self) -> f64 {
        if self.is_empty() {
            return 0.0;
        }
        let d: f64 = (0..3).map(|k| (self.max[k] - self.min[k]).powi(2)).sum();
        d.sqrt()
    }

    /// Centre of the box.
    #[inline]
    pub fn center(&self) -> [f64; 3] {
        [
            0.5 * (self.min[0] + self.max[0]),
            0.5 * (self.min[1] + self.max[1]),
            0.5 * (self.min[2] + self.max[2]),
        ]
    }
}

#[derive(Debug, Clone, Copy)]
struct Node {
    bounds: Aabb,
    /// Leaf: first index into `items`; inner: index of the right child (the
    /// left child always follows its parent).
    start_or_right: u32,
    /// Number of items for a leaf, 0 for an inner node.
    count: u32,
}

/// A bounding-volume hierarchy over a fixed set of boxes, identified by their
/// index in the slice given to [`Bvh::build`].
#[derive(Debug, Clone)]
pub struct Bvh {
    nodes: Vec<Node>,
    items: Vec<u32>,
    /// Boxes in `items` order, for the per-item test in leaves.
    leaf_boxes: Vec<Aabb>,
    /// Parent of each node (the root's is itself).
    parent: Vec<u32>,
    /// Position in `items` of each item.
    slot: Vec<u32>,
    /// Leaf node holding each slot.
    leaf_of_slot: Vec<u32>,
}

const LEAF_SIZE: usize = 4;

impl Bvh {
    /// Builds the hierarchy over `boxes`. O(n log n).
    pub fn build(boxes: &[Aabb]) -> Bvh {
        let mut items: Vec<u32> = (0..boxes.len() as u32).collect();
        let centers: Vec<[f64; 3]> = boxes.iter().map(Aabb::center).collect();
        let mut nodes = Vec::with_capacity(2 * boxes.len() / LEAF_SIZE + 1);
        if !boxes.is_empty() {
            build_rec(boxes, &centers, &mut items, 0, &mut nodes);
        }
        let leaf_boxes = items.iter().map(|&i| boxes[i as usize]).collect();
        let mut parent = vec![0u32; nodes.len()];
        let mut leaf_of_slot = vec![0u32; items.len()];
        for (n, node) in nodes.iter().enumerate() {
            if node.count > 0 {
                let s = node.start_or_right as usize;
                for k in s..s + node.count as usize {
                    leaf_of_slot[k] = n as u32;
                }
            } else {
                parent[n + 1] = n as u32;
                parent[node.start_or_right as usize] = n as u32;
            }
        }
        let mut slot = vec![0u32; items.len()];
        for (k, &it) in items.iter().enumerate() {
            slot[it as usize] = k as u32;
        }
        Bvh { nodes, items, leaf_boxes, parent, slot, leaf_of_slot }
    }

    /// Number of boxes in the hierarchy.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether the hierarchy holds no box.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Replaces the box of item `i` and refits its ancestors: O(depth). The
    /// tree's shape stays as built, so queries stay correct (if slower when
    /// boxes have moved far).
    pub fn update(&mut self, i: u32, b: Aabb) {
        let k = self.slot[i as usize] as usize;
        self.leaf_boxes[k] = b;
        let mut n = self.leaf_of_slot[k] as usize;
        loop {
            let bounds = self.node_bounds(n);
            if bounds == self.nodes[n].bounds {
                break; // nothing above changes either
            }
            self.nodes[n].bounds = bounds;
            if n == 0 {
                break;
            }
            n = self.parent[n] as usize;
        }
    }

    /// Replaces every item's box and refits the whole tree: O(n).
    pub fn refit(&mut self, boxes: &[Aabb]) {
        for (k, &it) in self.items.iter().enumerate() {
            self.leaf_boxes[k] = boxes[it as usize];
        }
        for n in (0..self.nodes.len()).rev() {
            self.nodes[n].bounds = self.node_bounds(n);
        }
    }

    /// Bounds of node `n` from its leaf boxes or its children's bounds.
    #[inline]
    fn node_bounds(&self, n: usize) -> Aabb {
        let node = self.nodes[n];
        if node.count > 0 {
            let s = node.start_or_right as usize;
            self.leaf_boxes[s..s + node.count as usize].iter().fold(Aabb::EMPTY, |a, b| a.union(b))
        } else {
            self.nodes[n + 1].bounds.union(&self.nodes[node.start_or_right as usize].bounds)
        }
    }

    /// Calls `f(i)` for every box `i` that overlaps `query`.
    pub fn query(&self, query: &Aabb, mut f: impl FnMut(u32)) {
        if self.nodes.is_empty() {
            return;
        }
        let mut stack = Stack::new();
        stack.push(0);
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n as usize];
            if !node.bounds.overlaps(query) {
                continue;
            }
            if node.count > 0 {
                let s = node.start_or_right as usize;
                for k in s..s + node.count as usize {
                    if self.leaf_boxes[k].overlaps(query) {
                        f(self.items[k]);
                    }
                }
            } else {
                stack.push(node.start_or_right);
                stack.push(n + 1);
            }
        }
    }

    /// Calls `f(i, j)` once for every pair of items i != j whose boxes
    /// overlap (in either order; each unordered pair once): a simultaneous
    /// descent of the tree against itself, cheaper than one query per item.
    pub fn self_pairs(&self, mut f: impl FnMut(u32, u32)) {
        if self.nodes.is_empty() {
            return;
        }
        let mut stack: Vec<(u32, u32)> = vec![(0, 0)];
        while let Some((a, b)) = stack.pop() {
            let (na, nb) = (&self.nodes[a as usize], &self.nodes[b as usize]);
            if a == b {
                if na.count > 0 {
                    let s = na.start_or_right as usize;
                    let e = s + na.count as usize;
                    for k in s..e {
                        for l in k + 1..e {
                            if self.leaf_boxes[k].overlaps(&self.leaf_boxes[l]) {
                                f(self.items[k], self.items[l]);
                            }
                        }
                    }
                } else {
                    let (l, r) = (a + 1, na.start_or_right);
                    stack.push((l, l));
                    stack.push((r, r));
                    stack.push((l, r));
                }
                continue;
            }
            if !na.bounds.overlaps(&nb.bounds) {
                continue;
            }
            self.descend(a, b, self, &mut stack, &mut f);
        }
    }

    /// Calls `f(i, j)` for every item i of `self` and j of `other` whose
    /// boxes overlap.
    pub fn pairs_with(&self, other: &Bvh, mut f: impl FnMut(u32, u32)) {
        if self.nodes.is_empty() || other.nodes.is_empty() {
            return;
        }
        let mut stack: Vec<(u32, u32)> = vec![(0, 0)];
        while let Some((a, b)) = stack.pop() {
            if self.nodes[a as usize].bounds.overlaps(&other.nodes[b as usize].bounds) {
                self.descend(a, b, other, &mut stack, &mut f);
            }
        }
    }

    /// One step of a simultaneous descent of node `a` of `self` and node `b`
    /// of `other`, whose bounds overlap: item pairs for two leaves, else the
    /// children of the larger (or the only inner) node against the other.
    #[inline]
    fn descend(
        &self,
        a: u32,
        b: u32,
        other: &Bvh,
        stack: &mut Vec<(u32, u32)>,
        f: &mut impl FnMut(u32, u32),
    ) {
        let (na, nb) = (&self.nodes[a as usize], &other.nodes[b as usize]);
        match (na.count > 0, nb.count > 0) {
            (true, true) => {
                let (sa, sb) = (na.start_or_right as usize, nb.start_or_right as usize);
                for k in sa..sa + na.count as usize {
                    let bk = &self.leaf_boxes[k];
                    if !bk.overlaps(&nb.bounds) {
                        continue;
                    }
                    for l in sb..sb + nb.count as usize {
                        if bk.overlaps(&other.leaf_boxes[l]) {
                            f(self.items[k], other.items[l]);
                        }
                    }
                }
            }
            (false, true) => {
                stack.push((a + 1, b));
                stack.push((na.start_or_right, b));
            }
            (true, false) => {
                stack.push((a, b + 1));
                stack.push((a, nb.start_or_right));
            }
            (false, false) => {
                let size = |x: &Aabb| (0..3).map(|k| x.max[k] - x.min[k]).sum::<f64>();
                if size(&na.bounds) >= size(&nb.bounds) {
                    stack.push((a + 1, b));
                    stack.push((na.start_or_right, b));
                } else {
                    stack.push((a, b + 1));
                    stack.push((a, nb.start_or_right));
                }
            }
        }
    }

    /// Visits every box whose bounds a ray-segment may hit: calls `f(i)` for
    /// each box overlapping the segment's bounding box, pruned by a slab test.
    /// The one-segment traversal, kept as the reference that the batched
    /// [`Bvh::query_segments`] is tested against.
    #[cfg(test)]
    pub fn query_segment(&self, a: &P3, b: &P3, mut f: impl FnMut(u32)) {
        if self.nodes.is_empty() {
            return;
        }
        let d = b - a;
        let inv = [1.0 / d.x, 1.0 / d.y, 1.0 / d.z];
        let mut stack = Stack::new();
        stack.push(0);
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n as usize];
            if !slab_hit(&node.bounds, a, &inv) {
                continue;
            }
            if node.count > 0 {
                let s = node.start_or_right as usize;
                for k in s..s + node.count as usize {
                    if slab_hit(&self.leaf_boxes[k], a, &inv) {
                        f(self.items[k]);
                    }
                }
            } else {
                stack.push(node.start_or_right);
                stack.push(n + 1);
            }
        }
    }
}

impl Bvh {
    /// Visits the boxes that up to 32 segments from one origin `a` to
    /// `a + d[r]` may hit, all at once: calls `f(i, mask)` for every box `i`
    /// that the (conservative) slab test passes for at least one segment, with bit r of `mask` set
    /// for each segment r that passes it. A node is entered once for all the
    /// segments that may reach it, so segments sharing an origin share the
    /// traversal of the boxes around it.
    pub fn query_segments(&self, a: &P3, d: &[super::V3], mut f: impl FnMut(u32, u32)) {
        assert!(d.len() <= 32, "at most 32 segments per query");
        if self.nodes.is_empty() || d.is_empty() {
            return;
        }
        let rays: Vec<Ray> = d.iter().map(Ray::new).collect();
        // The box of all segments, grown far beyond the slab test's
        // tolerance: a box apart from it fails the slab test for every
        // segment, which one overlap test settles.
        let mut reach = Aabb::from_points(std::iter::once(a));
        for d in d {
            reach.grow(&(a + d));
        }
        let size = (0..3).fold(0.0f64, |m, k| {
            m.max(reach.max[k] - reach.min[k]).max(reach.max[k].abs()).max(reach.min[k].abs())
        });
        let reach = reach.inflated(1e-9 * size + 1e-300);
        let all = if d.len() == 32 { u32::MAX } else { (1u32 << d.len()) - 1 };
        // The segments of `live` whose slab test passes box `b`.
        let passing = |b: &Aabb, live: u32| {
            let (mut pass, mut m) = (0u32, live);
            while m != 0 {
                let r = m.trailing_zeros() as usize;
                m &= m - 1;
                if rays[r].hits(b, a) {
                    pass |= 1 << r;
                }
            }
            pass
        };
        // Each stack entry carries the segments that passed its parent.
        let mut stack: Vec<(u32, u32)> = Vec::with_capacity(64);
        stack.push((0, all));
        while let Some((n, live)) = stack.pop() {
            let node = &self.nodes[n as usize];
            if !node.bounds.overlaps(&reach) {
                continue;
            }
            let pass = passing(&node.bounds, live);
            if pass == 0 {
                continue;
            }
            if node.count > 0 {
                let s = node.start_or_right as usize;
                for k in s..s + node.count as usize {
                    if !self.leaf_boxes[k].overlaps(&reach) {
                        continue;
                    }
                    let hit = passing(&self.leaf_boxes[k], pass);
                    if hit != 0 {
                        f(self.items[k], hit);
                    }
                }
            } else {
                stack.push((node.start_or_right, pass));
                stack.push((n + 1, pass));
            }
        }
    }
}

/// A traversal stack on the call stack; spills to the heap only for trees
/// deeper than any median-split tree of fewer than 2^60 boxes.
struct Stack {
    fixed: [u32; 64],
    len: usize,
    spill: Vec<u32>,
}

impl Stack {
    #[inline]
    fn new() -> Stack {
        Stack { fixed: [0; 64], len: 0, spill: Vec::new() }
    }

    #[inline]
    fn push(&mut self, n: u32) {
        if self.len < 64 {
            self.fixed[self.len] = n;
            self.len += 1;
        } else {
            self.spill.push(n);
        }
    }

    #[inline]
    fn pop(&mut self) -> Option<u32> {
        if let Some(n) = self.spill.pop() {
            return Some(n);
        }
        if self.len == 0 {
            return None;
        }
        self.len -= 1;
        Some(self.fixed[self.len])
    }
}

/// One segment of [`Bvh::query_segments`]: [`slab_hit`] with the near and
/// far slab planes chosen once per segment. For a segment that moves along
/// every axis (no 0 * inf can arise) it computes the same numbers as
/// `slab_hit` and so gives the same answers; otherwise it calls `slab_hit`.
struct Ray {
    inv: [f64; 3],
    /// Per axis: 1 when the segment runs towards -axis (the box's max is
    /// its near plane), else 0.
    neg: [usize; 3],
    general: bool,
}

impl Ray {
    fn new(d: &super::V3) -> Ray {
        let inv = [1.0 / d.x, 1.0 / d.y, 1.0 / d.z];
        Ray {
            inv,
            neg: inv.map(|i| (i < 0.0) as usize),
            general: d.iter().all(|&c| c != 0.0 && c.is_finite()),
        }
    }

    #[inline]
    fn hits(&self, b: &Aabb, a: &P3) -> bool {
        if !self.general {
            return slab_hit(b, a, &self.inv);
        }
        let planes = [&b.min, &b.max];
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for k in 0..3 {
            let near = (planes[self.neg[k]][k] - a[k]) * self.inv[k];
            let far = (planes[1 - self.neg[k]][k] - a[k]) * self.inv[k];
            if near > t0 {
                t0 = near;
            }
            if far < t1 {
                t1 = far;
            }
            if t0 > t1 * (1.0 + 1e-12) + 1e-300 {
                return false;
            }
        }
        true
    }
}

/// Whether the segment `a + t d`, t in [0, 1], meets the box (conservative).
fn slab_hit(b: &Aabb, a: &P3, inv: &[f64; 3]) -> bool {
    let mut t0 = 0.0f64;
    let mut t1 = 1.0f64;
    for k in 0..3 {
        let (mut lo, mut hi) = ((b.min[k] - a[k]) * inv[k], (b.max[k] - a[k]) * inv[k]);
        if lo > hi {
            std::mem::swap(&mut lo, &mut hi);
        }
        // NaN (0 * inf) means the segment is parallel and on the slab plane: keep.
        if lo.is_nan() || hi.is_nan() {
            if a[k] < b.min[k] || a[k] > b.max[k] {
                return false;
            }
            continue;
        }
        t0 = t0.max(lo);
        t1 = t1.min(hi);
        if t0 > t1 * (1.0 + 1e-12) + 1e-300 {
            return false;
        }
    }
    true
}

fn build_rec(
    boxes: &[Aabb],
    centers: &[[f64; 3]],
    items: &mut [u32],
    offset: usize,
    nodes: &mut Vec<Node>,
) -> u32 {
    let me = nodes.len() as u32;
    let mut bounds = Aabb::EMPTY;
    for &i in items.iter() {
        bounds = bounds.union(&boxes[i as usize]);
    }
    if items.len() <= LEAF_SIZE {
        nodes.push(Node { bounds, start_or_right: offset as u32, count: items.len() as u32 });
        return me;
    }
    let mut cb = Aabb::EMPTY;
    for &i in items.iter() {
        cb.grow(&P3::from(centers[i as usize]));
    }
    let ext: Vec<f64> = (0..3).map(|k| cb.max[k] - cb.min[k]).collect();
    let axis = if ext[0] >= ext[1] && ext[0] >= ext[2] {
        0
    } else if ext[1] >= ext[2] {
        1
    } else {
        2
    };
    let mid = items.len() / 2;
    items.select_nth_unstable_by(mid, |&x, &y| {
        centers[x as usize][axis].total_cmp(&centers[y as usize][axis]).then(x.cmp(&y))
    });
    nodes.push(Node { bounds, start_or_right: 0, count: 0 });
    let (left, right) = items.split_at_mut(mid);
    build_rec(boxes, centers, left, offset, nodes);
    let r = build_rec(boxes, centers, right, offset + mid, nodes);
    nodes[me as usize].start_or_right = r;
    me
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_box(x: f64) -> Aabb {
        Aabb { min: [x, 0.0, 0.0], max: [x + 1.0, 1.0, 1.0] }
    }

    #[test]
    fn query_matches_brute_force() {
        let boxes: Vec<Aabb> = (0..200).map(|i| unit_box(((i * 37) % 101) as f64 * 0.5)).collect();
        let bvh = Bvh::build(&boxes);
        assert_exact(&bvh, &boxes, (0..50).map(|q| unit_box(q as f64 * 1.1).inflated(0.05)));
    }

    /// Every query returns exactly the boxes that overlap it.
    fn assert_exact(bvh: &Bvh, boxes: &[Aabb], queries: impl Iterator<Item = Aabb>) {
        for qb in queries {
            let mut got = vec![];
            bvh.query(&qb, |i| got.push(i));
            got.sort();
            let want: Vec<u32> =
                (0..boxes.len() as u32).filter(|&i| boxes[i as usize].overlaps(&qb)).collect();
            assert_eq!(got, want);
        }
    }

    #[test]
    fn updates_and_refits_keep_queries_exact() {
        let mut boxes: Vec<Aabb> = (0..300).map(|i| unit_box(((i * 37) % 101) as f64 * 0.5)).collect();
        let mut bvh = Bvh::build(&boxes);
        for i in (0..300).step_by(7) {
            boxes[i] = boxes[i].inflated(0.7 + (i % 5) as f64);
            bvh.update(i as u32, boxes[i]);
        }
        let check = |bvh: &Bvh, boxes: &[Aabb]| {
            assert_exact(bvh, boxes, (0..60).map(|q| unit_box(q as f64 * 0.9 - 3.0).inflated(0.01)));
        };
        check(&bvh, &boxes);
        for (i, b) in boxes.iter_mut().enumerate() {
            *b = b.inflated(-0.1 * (i % 3) as f64);
        }
        bvh.refit(&boxes);
        check(&bvh, &boxes);
    }

    #[test]
    fn pair_traversals_match_brute_force() {
        let boxes: Vec<Aabb> =
            (0..300).map(|i| unit_box(((i * 37) % 101) as f64 * 0.37).inflated(0.1)).collect();
        let others: Vec<Aabb> = (0..120).map(|i| unit_box(((i * 13) % 57) as f64 * 0.61)).collect();
        let (bvh, obvh) = (Bvh::build(&boxes), Bvh::build(&others));
        let mut got = vec![];
        bvh.self_pairs(|i, j| got.push((i.min(j), i.max(j))));
        got.sort();
        let n = boxes.len() as u32;
        let want: Vec<(u32, u32)> = (0..n)
            .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
            .filter(|&(i, j)| boxes[i as usize].overlaps(&boxes[j as usize]))
            .collect();
        assert_eq!(got, want);
        let mut got = vec![];
        bvh.pairs_with(&obvh, |i, j| got.push((i, j)));
        got.sort();
        let want: Vec<(u32, u32)> = (0..n)
            .flat_map(|i| (0..others.len() as u32).map(move |j| (i, j)))
            .filter(|&(i, j)| boxes[i as usize].overlaps(&others[j as usize]))
            .collect();
        assert_eq!(got, want);
    }

    /// The batched segment query reports, per box, exactly the segments the
    /// single query reports it for.
    #[test]
    fn batched_segment_query_matches_single_queries() {
        let boxes: Vec<Aabb> =
            (0..400).map(|i| unit_box(((i * 37) % 101) as f64 * 0.3 - 12.0).inflated(0.2)).collect();
        let bvh = Bvh::build(&boxes);
        let a = P3::new(0.3, 0.5, 0.4);
        let d: Vec<super::super::V3> = (0..7)
            .map(|r| {
                let t = r as f64 * 0.9;
                super::super::V3::new(6.0 * t.cos(), 0.7 * (r as f64 - 3.0), 4.0 * t.sin())
            })
            .collect();
        let mut got: Vec<(u32, u32)> = vec![];
        bvh.query_segments(&a, &d, |i, m| got.push((i, m)));
        got.sort();
        let mut want: Vec<(u32, u32)> = vec![];
        for (r, dr) in d.iter().enumerate() {
            bvh.query_segment(&a, &(a + dr), |i| match want.iter_mut().find(|w| w.0 == i) {
                Some(w) => w.1 |= 1 << r,
                None => want.push((i, 1 << r)),
            });
        }
        want.sort();
        assert_eq!(got, want);
        assert!(got.iter().any(|g| g.1.count_ones() > 1) && got.len() > 10, "{got:?}");
    }

    #[test]
    fn segment_query_is_conservative() {
        let boxes: Vec<Aabb> = (0..50).map(|i| unit_box(i as f64 * 2.0)).collect();
        let bvh = Bvh::build(&boxes);
        let mut got = vec![];
        bvh.query_segment(&P3::new(-1.0, 0.5, 0.5), &P3::new(4.5, 0.5, 0.5), |i| got.push(i));
        got.sort();
        assert_eq!(got, vec![0, 1, 2]);
    }
}
