//! Fragments of one hit that are born overlapping do not collide with each
//! other until they have moved apart.
//!
//! Neighbouring fragments of a crack interlock: the crack follows mesh
//! edges, so each piece has teeth that sit in the notches of the next. The
//! convex colliders (a hull, or a few hulls) fill those notches, so
//! neighbours start inside each other by about one edge length, while
//! their real surfaces only touch. On a thin shell (a 4 mm tile) that depth
//! exceeds half the thickness, and the shortest way out is through the
//! face: rapier pushes one piece down into the table it lies on (measured:
//! a 19 g tile chip under a 382 g neighbour sank its whole 4 mm thickness
//! into the table top within 45 steps).
//!
//! So a pair of fragments of the same object, both added since the last
//! step, whose first contact is deeper than [`RigidParams::sibling_overlap`]
//! is released from collision ("graced"): its contacts are dropped, and the
//! pair is filtered out of the narrow phase at later steps, until the two
//! have come apart: their bounding boxes (loosened by that depth) no longer
//! meet, or, where they do, parry's exact distance between the two
//! colliders is more than the smaller one's length. From then on the pair
//! collides like any other. (By boxes alone, a chip that left its large
//! neighbour and came back within its box passed into it: 12 mm in a
//! test.) Found in the
//! narrow phase's own first pass (a contact-modification hook), so it costs
//! no extra geometry; later steps pay one set lookup per candidate pair of
//! a graced body, two bounding boxes per graced pair whose bodies are
//! awake, and a distance query (GJK) for those whose boxes meet.
//!
//! [`RigidParams::sibling_overlap`]: super::RigidParams::sibling_overlap

use std::{
    collections::{BTreeMap, BTreeSet},
    sync::Mutex,
};

use rapier3d::{
    parry::{
        bounding_volume::{Aabb, BoundingVolume},
        query,
    },
    prelude::{
        ActiveHooks, ColliderHandle, ColliderSet, ContactModificationContext, PairFilterContext,
        RigidBodySet, SolverFlags,
    },
};

/// A pair of fragment colliders' `user_data` (body id and fragment tag,
/// distinct from the fixed scene's), smaller first.
type Pair = (u128, u128);

fn pair(a: u128, b: u128) -> Pair {
    (a.min(b), a.max(b))
}

/// The graced pairs, and the bodies added since the last step.
#[derive(Debug, Default)]
pub(crate) struct Siblings {
    /// Bodies added since the last step: id -> object.
    newborn: BTreeMap<u128, u32>,
    /// Pairs released from collision. A mutex because rapier's hooks take
    /// `&self`; the pipeline runs them on one thread, in a fixed order.
    graced: Mutex<BTreeSet<Pair>>,
    /// Penetration depth above which a newborn sibling pair is graced, m.
    depth: f64,
}

impl Siblings {
    /// Grace pairs deeper than `depth` m (infinite: never).
    pub fn new(depth: f64) -> Siblings {
        Siblings { depth, ..Default::default() }
    }

    /// The hooks a newborn fragment's collider needs.
    pub fn newborn_hooks() -> ActiveHooks {
        ActiveHooks::FILTER_CONTACT_PAIRS | ActiveHooks::MODIFY_SOLVER_CONTACTS
    }

    /// Body `id` (its collider's `user_data`) of object `object` was added.
    pub fn born(&mut self, id: u128, object: u32) {
        self.newborn.insert(id, object);
    }

    fn graced(&mut self) -> &mut BTreeSet<Pair> {
        self.graced.get_mut().unwrap_or_else(|e| e.into_inner())
    }

    /// Pairs graced now.
    pub fn len(&self) -> usize {
        self.graced.lock().map_or(0, |g| g.len())
    }

    /// Body `id` (its collider's `user_data`) left the world (or was
    /// frozen): its pairs go.
    pub fn forget(&mut self, id: u128) {
        self.newborn.remove(&id);
        self.graced().retain(|&(a, b)| a != id && b != id);
    }

    /// After a step: the newborn are grown up, pairs that have come apart
    /// are released, and each collider keeps only the hooks
    /// it still needs, on top of `base` (what other rules need of every
    /// fragment). `collider_of` maps a `user_data` to its collider. Returns how
    /// many pairs were graced during the step.
    pub fn after_step(
        &mut self,
        bodies: &RigidBodySet,
        colliders: &mut ColliderSet,
        collider_of: impl Fn(u128) -> Option<ColliderHandle>,
        before: usize,
        base: ActiveHooks,
    ) -> usize {
        let newborn = std::mem::take(&mut self.newborn);
        let depth = if self.depth.is_finite() { self.depth } else { 0.0 };
        let mut graced = std::mem::take(self.graced());
        let new = graced.len().saturating_sub(before);
        let mut involved: BTreeSet<u128> = newborn.keys().copied().collect();
        involved.extend(graced.iter().flat_map(|&(a, b)| [a, b]));
        let awake = |h: ColliderHandle| {
            colliders
                .get(h)
                .and_then(|c| c.parent())
                .and_then(|b| bodies.get(b))
                .is_some_and(|b| !b.is_sleeping())
        };
        // Each body's box once per step (a hull's box visits all its points).
        let mut boxes: BTreeMap<u128, Option<Aabb>> = BTreeMap::new();
        let mut aabb = |id: u128| {
            *boxes
                .entry(id)
                .or_insert_with(|| collider_of(id).and_then(|h| colliders.get(h)).map(|c| c.compute_aabb()))
        };
        graced.retain(|&(a, b)| {
            let (Some(ca), Some(cb)) = (collider_of(a), collider_of(b)) else { return false };
            if !(awake(ca) || awake(cb)) {
                return true;
            }
            let near = match (aabb(a), aabb(b)) {
                (Some(x), Some(y)) => x.loosened(depth).intersects(&y),
                _ => false,
            };
            if !near {
                return false;
            }
            // Boxes that meet: the shapes themselves are apart when further
            // from each other than the smaller one is long (a chip that left
            // its neighbour and came down on it again would otherwise pass
            // into it). Nearer than that, a chip may lie where the other's
            // convex parts bridge a notch or a hole of it, and colliding
            // would push it through its face into what it rests on: released
            // at the depth, the four blows of the table test and eight more
            // had 593 fragment-steps more than 1 mm inside the table (the
            // longest run 34 steps) against 466 at this rule and 430 by
            // boxes alone (19 and 19).
            let (Some(x), Some(y)) = (colliders.get(ca), colliders.get(cb)) else { return false };
            let size = |c: Option<Aabb>| c.map_or(0.0, |c| c.extents().max_element());
            let clear = depth.max(size(aabb(a)).min(size(aabb(b))));
            match query::distance(x.position(), x.shape(), y.position(), y.shape()) {
                Ok(d) => d.distance <= clear,
                // A pair of shapes parry cannot measure: by the boxes.
                Err(_) => true,
            }
        });
        // Hooks: the newborn lose the modification hook; a body without a
        // graced pair loses the filter too.
        let still: BTreeSet<u128> = graced.iter().flat_map(|&(a, b)| [a, b]).collect();
        for id in involved {
            let hooks = base
                | if still.contains(&id) { ActiveHooks::FILTER_CONTACT_PAIRS } else { ActiveHooks::empty() };
            let Some(h) = collider_of(id) else { continue };
            // `get_mut` marks a collider modified: only when the hooks change.
            if colliders.get(h).is_some_and(|c| c.active_hooks() != hooks) {
                if let Some(c) = colliders.get_mut(h) {
                    c.set_active_hooks(hooks);
                }
            }
        }
        *self.graced() = graced;
        new
    }
}

/// The rapier hooks of the rule (called by `rigid/hooks.rs`).
impl Siblings {
    /// `None` (no contact) for a graced pair.
    pub fn filter_contact_pair(&self, cx: &PairFilterContext) -> Option<SolverFlags> {
        let (a, b) = (cx.colliders[cx.collider1].user_data, cx.colliders[cx.collider2].user_data);
        let graced = self.graced.lock().is_ok_and(|g| g.contains(&pair(a, b)));
        (!graced).then(SolverFlags::default)
    }

    /// Graces a newborn sibling pair found deeper than the depth, and drops
    /// a graced pair's contacts.
    pub fn modify_solver_contacts(&self, cx: &mut ContactModificationContext) {
        let (a, b) = (cx.colliders[cx.collider1].user_data, cx.colliders[cx.collider2].user_data);
        let siblings = matches!((self.newborn.get(&a), self.newborn.get(&b)), (Some(x), Some(y)) if x == y);
        if !siblings {
            return;
        }
        let Some(m) = cx.rigid_mut() else { return };
        let Ok(mut graced) = self.graced.lock() else { return };
        let key = pair(a, b);
        let deepest = m.solver_contacts.iter().map(|c| c.dist).fold(f64::INFINITY, f64::min);
        if deepest < -self.depth {
            graced.insert(key);
        }
        if graced.contains(&key) {
            m.solver_contacts.clear();
        }
    }
}
