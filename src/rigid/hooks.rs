//! The contact rules rapier consults through its physics hooks: sibling
//! grace (`rigid/siblings.rs`) and the debris mass ratio.
//!
//! Debris mass ratio ([`RigidParams::debris_mass_ratio`]): a fragment
//! lighter than 1 / ratio of a dynamic body it meets does not collide with
//! that body; it still collides with the fixed scene and with bodies of
//! comparable mass. rapier's contacts are soft, springs of stiffness
//! proportional to the lighter body's mass, so a crumb under a body
//! thousands of times heavier is pressed into the table (measured on the
//! bundled scene at rapier's contact settings: a 0.08 g tile crumb under
//! a 382 g piece, 2-4 mm into the top for 215 steps). Treated as debris,
//! dust lies where it fell while heavy pieces settle through it, as
//! engines treat debris. Only fragments are debris: an intact object or a
//! projectile always collides. Off by default: the stiffer ground
//! contacts and fresh contact points
//! ([`RigidParams::static_contact_frequency`],
//! [`RigidParams::contact_recycle_distance`]) remove most of the sinking
//! for every body, and with them the rule made it worse over four tile
//! hits (716 fragment-steps inside the table against 1,127;
//! BENCHMARKS.md, "Fragments inside the table"). Most of what remained
//! was not softness but geometry: parry's contact polygon of a hull
//! (fixed in vendor/parry3d-f64) and spinning bodies' far ends
//! ([`RigidParams::max_spin_substeps`]).
//!
//! [`RigidParams::debris_mass_ratio`]: super::RigidParams::debris_mass_ratio
//! [`RigidParams::static_contact_frequency`]: super::RigidParams::static_contact_frequency
//! [`RigidParams::contact_recycle_distance`]: super::RigidParams::contact_recycle_distance

use rapier3d::prelude::{
    ActiveHooks, ContactModificationContext, PairFilterContext, PhysicsHooks, SolverFlags,
};

use super::siblings::Siblings;

/// Collider `user_data` bit of a fragment (the rest is the body id).
pub(crate) const FRAGMENT_TAG: u128 = 1 << 101;

/// The hooks of one step.
pub(crate) struct Hooks<'a> {
    /// Sibling grace.
    pub siblings: &'a Siblings,
    /// Mass ratio beyond which the lighter fragment is debris to the
    /// heavier body, unitless (`None`: off).
    pub debris_mass_ratio: Option<f64>,
}

impl Hooks<'_> {
    /// The hooks every fragment collider keeps for the debris rule
    /// (`None`: off).
    pub fn debris_hooks(ratio: Option<f64>) -> ActiveHooks {
        if ratio.is_some() {
            ActiveHooks::FILTER_CONTACT_PAIRS
        } else {
            ActiveHooks::empty()
        }
    }

    /// True if one of the pair is a fragment lighter than 1 / ratio of the
    /// other, both dynamic.
    fn is_debris_pair(&self, cx: &PairFilterContext) -> bool {
        let Some(limit) = self.debris_mass_ratio else { return false };
        let (Some(h1), Some(h2)) = (cx.rigid_body1, cx.rigid_body2) else { return false };
        let (Some(b1), Some(b2)) = (cx.bodies.get(h1), cx.bodies.get(h2)) else { return false };
        if !(b1.is_dynamic() && b2.is_dynamic()) {
            return false;
        }
        let (m1, m2) = (b1.mass(), b2.mass());
        let (light, ratio) = if m1 <= m2 { (cx.collider1, m2 / m1) } else { (cx.collider2, m1 / m2) };
        cx.colliders[light].user_data & FRAGMENT_TAG != 0 && ratio > limit
    }
}

impl PhysicsHooks for Hooks<'_> {
    fn filter_contact_pair(&self, cx: &PairFilterContext) -> Option<SolverFlags> {
        if self.is_debris_pair(cx) {
            return None;
        }
        self.siblings.filter_contact_pair(cx)
    }

    fn modify_solver_contacts(&self, cx: &mut ContactModificationContext) {
        self.siblings.modify_solver_contacts(cx)
    }
}
