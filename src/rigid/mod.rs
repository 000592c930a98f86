//! Rigid-body stage: fragments and unbroken objects as rapier3d bodies that
//! fall, bounce, collide with each other and with the fixed scene.
//!
//! Entry point: [`RigidWorld`] ([`RigidWorld::new`], then `add_*` and
//! [`RigidWorld::step`]). This is the only module that knows rapier3d: its
//! glam types (`rapier3d::math`) are converted to nalgebra in `rigid::convert` and
//! never appear in a public signature. Units are SI: m, kg, s, N, N s.
//!
//! * Mass properties are the exact ones of each closed surface
//!   ([`crate::fragments::of_closed_surface`]): colliders have density 0 and
//!   the body carries the mass, centre of mass and principal inertia as
//!   rapier "additional mass properties"; the body frame is the principal
//!   frame (origin at the centre of mass).
//! * Initial velocities of fragments keep the momentum and the angular
//!   momentum of their spring points ([`crate::fragments::rigid_fit`]) exactly,
//!   for the solid's own mass and inertia: v = p / M, and
//!   I w = L_c + (c_points - c_solid) x p (L_c about the points' centre).
//! * Colliders by size: an oriented box (PCA) below
//!   [`RigidParams::debris_size`], a convex hull otherwise, a V-HACD convex
//!   decomposition above [`RigidParams::decomposition_size`] when the hull
//!   overestimates the volume by more than [`RigidParams::concavity`] and
//!   stands off it somewhere by more than [`RigidParams::concavity_depth`]
//!   of its size (a thin chip with slightly twisted sides keeps its hull);
//!   a concave piece of a thick shell is decomposed instead into the hulls
//!   of groups of its own shell elements ([`RigidParams::shell_parts`],
//!   `rigid/parts.rs`). Triangle meshes are only used for the fixed scene.
//! * Fragments of one hit born inside each other (their convex colliders
//!   fill the notches of the interlocking crack between them) do not collide
//!   with each other until their bounding boxes come apart
//!   ([`RigidParams::sibling_overlap`], `rigid/siblings.rs`): otherwise the
//!   solver pushes the thinner one out through its face, into the table.
//! * Debris: a fragment lighter than 1 / [`RigidParams::debris_mass_ratio`]
//!   of a dynamic body it meets does not collide with it (`rigid/hooks.rs`):
//!   the solver cannot hold a crumb between a far heavier piece and the
//!   table, and presses it into the table.
//! * Debris budget: at most [`RigidParams::max_fragments_per_object`] fragment
//!   bodies per object and [`RigidParams::max_fragments`] in the scene; the
//!   smallest beyond the budget are removed and reported with their mass.
//! * Energy guard: a contact group (bodies touching each other and the
//!   fixed scene, nothing else that moves) never leaves a step with more
//!   energy (kinetic plus gravitational) than it entered it, beyond
//!   rapier's allowed penetration times its weight and its free-flight
//!   drift; its velocities are scaled down if it would, keeping a free
//!   group's momentum ([`RigidParams::energy_guard`]). rapier's per-point
//!   restitution made 18 of 20 tumbling pebbles gain energy on the ground
//!   at restitution 0.9, and pairs of them up to 17% meeting in free space.
//! * Non-finite state (NaN velocities, poses) is caught at each step: the body
//!   is frozen (disabled, rolled back to its last finite pose) and reported;
//!   it never reaches other bodies.
//! * Impacts: a breakable body (every body added here) whose contact
//!   approached faster than [`RigidParams::impact_speed`] produces an
//!   [`Impact`] with the solver's normal impulse (N s) of that step.
//!
//! Single-threaded and deterministic: same calls, same results, bit for bit.

pub mod bench;
mod convert;
mod hooks;
mod parts;
mod shapes;
mod siblings;
pub mod soft;

use std::{
    collections::{BTreeMap, BTreeSet, HashSet},
    time::Instant,
};

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use rapier3d::{
    math::{Pose, Vector},
    parry::mass_properties::MassProperties as RapierMass,
    prelude::{
        ActiveHooks, ColliderBuilder, ColliderHandle, PhysicsWorld, RigidBody, RigidBodyBuilder,
        RigidBodyHandle, SharedShape, TriMeshFlags, NEW_CONTACT_BIT,
    },
};
use serde::{Deserialize, Serialize};

pub use bench::{bench, BenchRow};

use crate::{
    fragments::{mass::MassError, of_closed_surface, Fragment},
    geom::{P3, V3},
    mesh::TriMesh,
};

/// Parameters of the rigid-body world (config struct; every field has a
/// default, see [`RigidParams::default`]).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct RigidParams {
    /// Gravity, m/s^2 (default: 9.81 down the z axis).
    pub gravity: [f64; 3],
    /// Time step, s (default 1/240).
    pub dt: f64,
    /// Height of a ground plane z = h, m (default `Some(0.0)`; `None`: no ground).
    pub ground_height: Option<f64>,
    /// Restitution coefficient of every collider, unitless in [0, 1] (default 0.2).
    pub restitution: f64,
    /// Friction coefficient of every collider, unitless (default 0.6).
    pub friction: f64,
    /// Sleep threshold on the farthest-point speed |v| + |w| r_max, m/s (default 0.02).
    pub sleep_linear: f64,
    /// Sleep threshold on the angular speed of bodies without extent, rad/s (default 0.5).
    pub sleep_angular: f64,
    /// Time a body must stay below the thresholds before it sleeps, s (default 0.5).
    pub sleep_time: f64,
    /// Continuous collision detection on (default true): rapier sweeps fast
    /// bodies against the fixed scene, and bodies smaller than `ccd_size`
    /// also against other moving bodies. Off: no CCD at all.
    pub ccd: bool,
    /// Bodies smaller than this (longest PCA extent, m) get full CCD (default 0.05).
    pub ccd_size: f64,
    /// Fragments smaller than this (longest PCA extent, m) get an oriented
    /// box collider (default 0.005).
    pub debris_size: f64,
    /// Fragments larger than this (longest PCA extent, m) may get a convex
    /// decomposition (default 0.05).
    pub decomposition_size: f64,
    /// Relative excess volume of the convex hull, 1 - V / V_hull, above which
    /// a large fragment counts as concave, unitless (default 0.2), if its
    /// hull also stands off it by more than `concavity_depth`.
    pub concavity: f64,
    /// Deepest dent under the convex hull (the largest distance from the
    /// centre of one of its 32 largest faces to the nearest point of the
    /// fragment's surface), as a fraction of the fragment's longest extent,
    /// above which a large fragment counts as concave, unitless (default
    /// 0.03).
    pub concavity_depth: f64,
    /// Share of a broken body's mass, unitless (default 0.95), from which its
    /// largest fragment keeps the body's convex decomposition (placed by the
    /// fragment's fitted rigid motion) instead of getting a new one: the
    /// remainder of a chipped object. Its collider then also covers where
    /// the chips were (at most 1 - this share of the object's volume).
    /// Above 1: never.
    pub inherit_decomposition: f64,
    /// A concave fragment made of shell elements (any piece of a thick
    /// shell) is decomposed into the convex hulls of groups of its
    /// elements, split at medians until each group passes the concavity
    /// rule (default true): it covers the piece exactly, in microseconds
    /// where V-HACD takes milliseconds. False, or a fragment without shell
    /// elements: V-HACD.
    pub shell_parts: bool,
    /// Voxel resolution of V-HACD, voxels along the longest side (default 32).
    pub vhacd_resolution: u32,
    /// Most convex parts of one decomposition (default 16).
    pub max_convex_parts: u32,
    /// Contact skin as a fraction of a body's smallest PCA extent, unitless (default 0.02).
    pub margin_fraction: f64,
    /// Largest contact skin, m (default 0.0005).
    pub max_margin: f64,
    /// Most fragment bodies per object (default 64).
    pub max_fragments_per_object: usize,
    /// Most fragment bodies in the scene (default 1000).
    pub max_fragments: usize,
    /// Approach speed along the contact normal above which a contact of a
    /// breakable body is an [`Impact`], m/s (default 0.5).
    pub impact_speed: f64,
    /// Length scale of rapier's tolerances, m (default 0.1: allowed
    /// penetration 0.5 mm, contact prediction 2 mm, for cup-sized objects).
    pub length_unit: f64,
    /// Solver iterations (substeps) per step (default 4).
    pub solver_iterations: usize,
    /// Most collision substeps of one step for spinning bodies (default 8;
    /// 1: never). rapier's contacts are speculative: points are found only
    /// where two shapes are within the contact prediction distance (2 mm
    /// at the default length unit) at the start of a step, and its CCD
    /// skips pairs already touching. A fragment touching the table while it
    /// spins swings its far end |w| r dt into the table with no contact
    /// there (measured: a 29 g, 8.6 cm tile piece at 53 rad/s went 13 mm
    /// into the top in one 1/240 s step). So a step in which a body
    /// touching the fixed scene swings its farthest point further than
    /// twice the prediction distance is split into as many equal substeps
    /// as that takes, each with its own collision detection, up to this
    /// many.
    pub max_spin_substeps: usize,
    /// Penetration depth, m, above which two fragments of one hit that
    /// start inside each other (their convex colliders fill each other's
    /// notches along the crack) do not collide with each other until they
    /// have come apart: their bounding boxes loosened by this no longer
    /// meet, or parry's exact distance between them is more than the
    /// smaller one's length (default 0.0005; infinite: never grace a
    /// pair). See `rigid/siblings.rs`.
    pub sibling_overlap: f64,
    /// A fragment lighter than 1 / this of a dynamic body it meets does not
    /// collide with that body (it still collides with the fixed scene and
    /// with bodies of comparable mass): the solver cannot hold a crumb
    /// pressed between a far heavier piece and the table, and pushes it
    /// into the table. Unitless, at least 1 (default `None`: always
    /// collide). Over four tile hits, 100 cut the fragment-steps inside the
    /// table by 8% at rapier's own contact settings, and raised them by
    /// 57% at this module's defaults (`static_contact_frequency`,
    /// `contact_recycle_distance`), which remove most of the sinking for
    /// every body. See `rigid/hooks.rs`.
    pub debris_mass_ratio: Option<f64>,
    /// Energy guard (default true): after each step, a contact group (the
    /// dynamic bodies of the step joined by contacts with each other, or a
    /// body on its own) that touches nothing else that moves, and whose
    /// energy (kinetic plus gravitational) rose by more than M |g| times
    /// rapier's allowed penetration plus 1e-3 of its kinetic energy, has
    /// its velocities scaled back to its energy before the step: all alike
    /// if it touches the fixed scene or is one body, else their part
    /// relative to its centre of mass (its momentum is kept). rapier's
    /// end-of-step restitution, applied per contact point, adds energy to
    /// tumbling bodies at high restitution, on the ground and against each
    /// other (see [`RigidStepReport::energy_clamped`]).
    pub energy_guard: bool,
    /// Natural frequency of contacts with the fixed scene, Hz (default 120;
    /// rapier's is 60). rapier's contacts are soft: a spring of stiffness
    /// m omega^2 on the lighter body's mass m, so a body under a load L
    /// times its weight gives way by about L g / omega^2 (0.07 mm per
    /// weight at 60 Hz, 0.017 mm at 120 Hz), and a crumb under a heavy
    /// piece sinks into the table. Damping stays rapier's (ratio 10).
    pub static_contact_frequency: f64,
    /// Largest drift of a contact pair since its last full update, m,
    /// below which rapier keeps the pair's contact points instead of
    /// recomputing them (default 0.001; 0: always recomputed). With stock
    /// parry, recycling let resting pieces sink on stale contact points
    /// (rapier's own 5 mm: a 10 g tile piece 4-5 mm into the table; at
    /// 0.5-5 mm one piece of four tile blows lay more than 1 mm inside for
    /// 55 steps, against 18 at 0). With parry's contact polygon fixed
    /// (vendor/README.md) and spin substeps, four tile blows leave 85
    /// fragment-steps inside at 1 mm (longest 12) against 99 at 0 (longest
    /// 7), and the 1,000-pebble pile runs 48-55 steps/s against 30-32
    /// (BENCHMARKS.md, "parry's contact polygon and spinning chips").
    pub contact_recycle_distance: f64,
}

impl Default for RigidParams {
    fn default() -> Self {
        RigidParams {
            gravity: [0.0, 0.0, -9.81],
            dt: 1.0 / 240.0,
            ground_height: Some(0.0),
            restitution: 0.2,
            friction: 0.6,
            sleep_linear: 0.02,
            sleep_angular: 0.5,
            sleep_time: 0.5,
            ccd: true,
            ccd_size: 0.05,
            debris_size: 0.005,
            decomposition_size: 0.05,
            concavity: 0.2,
            concavity_depth: 0.03,
            inherit_decomposition: 0.95,
            shell_parts: true,
            vhacd_resolution: 32,
            max_convex_parts: 16,
            margin_fraction: 0.02,
            max_margin: 0.0005,
            max_fragments_per_object: 256,
            max_fragments: 2000,
            impact_speed: 0.5,
            length_unit: 0.1,
            solver_iterations: 4,
            max_spin_substeps: 8,
            sibling_overlap: 0.0005,
            debris_mass_ratio: None,
            energy_guard: true,
            static_contact_frequency: 120.0,
            contact_recycle_distance: 0.001,
        }
    }
}

impl RigidParams {
    /// Checks every field; the message names the first bad one.
    pub fn validate(&self) -> Result<(), RigidError> {
        let bad =
            |name: &str, value: f64, what: &str| Err(RigidError::Params(format!("{name} = {value}: {what}")));
        if !self.gravity.iter().all(|g| g.is_finite()) {
            return Err(RigidError::Params(format!("gravity = {:?} m/s^2: must be finite", self.gravity)));
        }
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return bad("dt", self.dt, "must be finite and positive (s)");
        }
        if let Some(h) = self.ground_height {
            if !h.is_finite() {
                return bad("ground_height", h, "must be finite (m)");
            }
        }
        if !(0.0..=1.0).contains(&self.restitution) {
            return bad("restitution", self.restitution, "must be in [0, 1]");
        }
        if !(self.friction.is_finite() && self.friction >= 0.0) {
            return bad("friction", self.friction, "must be finite and >= 0");
        }
        for (name, v) in [
            ("sleep_linear", self.sleep_linear),
            ("sleep_angular", self.sleep_angular),
            ("sleep_time", self.sleep_time),
            ("ccd_size", self.ccd_size),
            ("debris_size", self.debris_size),
            ("decomposition_size", self.decomposition_size),
            ("concavity_depth", self.concavity_depth),
            ("margin_fraction", self.margin_fraction),
            ("max_margin", self.max_margin),
            ("impact_speed", self.impact_speed),
            ("contact_recycle_distance", self.contact_recycle_distance),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(name, v, "must be finite and >= 0");
            }
        }
        if self.inherit_decomposition.is_nan() || self.inherit_decomposition <= 0.5 {
            return bad(
                "inherit_decomposition",
                self.inherit_decomposition,
                "must be above 0.5 (a share of the mass only one fragment can hold; above 1: never)",
            );
        }
        if self.sibling_overlap.is_nan() || self.sibling_overlap < 0.0 {
            return bad("sibling_overlap", self.sibling_overlap, "must be >= 0 (m; infinite: off)");
        }
        if let Some(r) = self.debris_mass_ratio {
            if !(r.is_finite() && r >= 1.0) {
                return bad("debris_mass_ratio", r, "must be finite and >= 1 (null: off)");
            }
        }
        if !(self.static_contact_frequency.is_finite() && self.static_contact_frequency > 0.0) {
            return bad(
                "static_contact_frequency",
                self.static_contact_frequency,
                "must be finite and positive (Hz)",
            );
        }
        if !(0.0..=1.0).contains(&self.concavity) {
            return bad("concavity", self.concavity, "must be in [0, 1]");
        }
        if !(self.length_unit.is_finite() && self.length_unit > 0.0) {
            return bad("length_unit", self.length_unit, "must be finite and positive (m)");
        }
        if self.max_spin_substeps == 0 {
            return Err(RigidError::Params(
                "max_spin_substeps = 0: must be at least 1 (1: never split)".into(),
            ));
        }
        if self.solver_iterations == 0 {
            return Err(RigidError::Params("solver_iterations = 0: must be at least 1".into()));
        }
        if self.vhacd_resolution < 2 || self.max_convex_parts == 0 {
            return Err(RigidError::Params(format!(
                "vhacd_resolution = {}, max_convex_parts = {}: need >= 2 and >= 1",
                self.vhacd_resolution, self.max_convex_parts
            )));
        }
        Ok(())
    }
}

/// Why the rigid stage refused something, or what went wrong in a step.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RigidError {
    /// A parameter is out of range.
    #[error("rigid: bad parameter {0}")]
    Params(String),
    /// A surface has no valid mass properties.
    #[error("rigid: {what}: {reason}")]
    Mass {
        /// Which object or fragment.
        what: String,
        /// The mass-properties error, as text.
        reason: String,
    },
    /// A part of the fixed scene (mesh, primitive, ground) cannot become a collider.
    #[error("rigid: static '{name}': {reason}")]
    Static {
        /// The part's name.
        name: String,
        /// Why.
        reason: String,
    },
    /// A body's state became non-finite; it was frozen.
    #[error("rigid: body {body} became non-finite ({what}); frozen at its last finite pose")]
    NonFinite {
        /// The body.
        body: BodyId,
        /// What was caught (and by whom).
        what: String,
    },
}

impl RigidError {
    fn mass(what: String, e: MassError) -> RigidError {
        RigidError::Mass { what, reason: e.to_string() }
    }
}

/// A body in a [`RigidWorld`]: a fragment or a whole object. Ids are never reused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub struct BodyId(pub u64);

impl std::fmt::Display for BodyId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "#{}", self.0)
    }
}

/// A fixed part of the scene (a static mesh, primitive or the ground), in order of addition.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub struct StaticId(pub u32);

/// What a body touched.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Other {
    /// Another body.
    Body(BodyId),
    /// The fixed scene (name: [`RigidWorld::static_name`]).
    Static(StaticId),
}

/// A contact of a breakable body that approached faster than
/// [`RigidParams::impact_speed`] during one step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Impact {
    /// The breakable body hit.
    pub body: BodyId,
    /// What it hit.
    pub other: Other,
    /// Contact point (impulse-weighted mean of the solver contacts), m, world frame.
    pub point: P3,
    /// Unit direction of the impulse on `body` (out of `other`), world frame.
    pub normal: V3,
    /// Normal impulse the solver applied to `body` during the step, N s.
    pub impulse: f64,
    /// Approach speed along `normal` at `point` before the step, m/s (> 0).
    pub speed: f64,
}

/// The collider chosen for a body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum ColliderKind {
    /// Oriented bounding box (PCA): debris.
    Box,
    /// Convex hull of the surface's vertices.
    Hull,
    /// V-HACD convex decomposition with this many parts.
    Decomposition {
        /// Number of convex parts.
        parts: usize,
    },
    /// Convex hulls of this many groups of the fragment's shell elements
    /// (a concave shell piece, [`RigidParams::shell_parts`]).
    ShellParts {
        /// Number of convex parts.
        parts: usize,
    },
    /// A ball (projectiles).
    Ball,
}

/// A fixed primitive of the scene; cylinders and capsules along their local
/// z axis (URDF convention), centred on their pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum StaticShape {
    /// Box of full side lengths, m.
    Box {
        /// Full side lengths along x, y, z, m.
        size: [f64; 3],
    },
    /// Sphere.
    Sphere {
        /// Radius, m.
        radius: f64,
    },
    /// Cylinder along z.
    Cylinder {
        /// Radius, m.
        radius: f64,
        /// Length along z, m.
        length: f64,
    },
    /// Capsule along z (length of the cylindrical part, without the caps).
    Capsule {
        /// Radius, m.
        radius: f64,
        /// Length of the cylindrical part along z, m.
        length: f64,
    },
}

/// Why a fragment was not turned into a body, or a body was removed to make room.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum RemovalReason {
    /// Beyond [`RigidParams::max_fragments_per_object`].
    ObjectBudget,
    /// Beyond [`RigidParams::max_fragments`].
    SceneBudget,
    /// The surface encloses no valid volume (no mass properties).
    NoVolume,
}

/// A fragment mass that left the simulation (never silently).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Removed {
    /// The object it belonged to.
    pub object: u32,
    /// Its fragment index ([`Fragment::id`]).
    pub fragment: Option<u32>,
    /// Its body, if it had already been one.
    pub body: Option<BodyId>,
    /// Its mass, kg (solid mass; the points' mass for [`RemovalReason::NoVolume`]).
    pub mass: f64,
    /// Why.
    pub reason: RemovalReason,
}

/// What [`RigidWorld::add_fragments`] did.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct AddReport {
    /// Body of each fragment given, in the order given (`None`: removed, see `removed`).
    pub bodies: Vec<Option<BodyId>>,
    /// Fragments not added and bodies removed to keep the budget.
    pub removed: Vec<Removed>,
    /// Total mass in `removed`, kg.
    pub removed_mass: f64,
    /// The fragment body that kept the broken body's convex decomposition
    /// ([`RigidWorld::break_body`], [`RigidParams::inherit_decomposition`]).
    pub inherited: Option<BodyId>,
}

/// Seconds per phase of one step (rapier's own counters plus ours).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StepTimes {
    /// Whole step, s.
    pub total_s: f64,
    /// rapier: user changes, s.
    pub user_changes_s: f64,
    /// rapier: broad and narrow phase, s.
    pub collision_s: f64,
    /// rapier: islands, s.
    pub islands_s: f64,
    /// rapier: constraint solver, s.
    pub solver_s: f64,
    /// rapier: continuous collision detection, s.
    pub ccd_s: f64,
    /// Ours: snapshot, non-finite scan, impacts, s.
    pub bookkeeping_s: f64,
}

/// What one [`RigidWorld::step`] did.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RigidStepReport {
    /// Simulated time after the step, s.
    pub time: f64,
    /// Impacts of breakable bodies.
    pub impacts: Vec<Impact>,
    /// Bodies frozen this step because their state became non-finite.
    pub quarantined: Vec<BodyId>,
    /// One error per quarantined body.
    #[serde(skip)]
    pub errors: Vec<RigidError>,
    /// Fragment mass removed by the debris budget since the previous step
    /// report (the same removals [`AddReport`] listed), kg.
    pub removed_mass: f64,
    /// Bodies asleep after the step.
    pub sleeping: usize,
    /// Pairs of fragments of one hit found inside each other this step
    /// (their first), and released from colliding until apart
    /// ([`RigidParams::sibling_overlap`]).
    pub sibling_overlaps: usize,
    /// Collision substeps the step ran as (1 unless a body touching the
    /// fixed scene spun fast: [`RigidParams::max_spin_substeps`]).
    pub substeps: usize,
    /// Bodies whose velocity the energy guard scaled down this step
    /// ([`RigidParams::energy_guard`]).
    pub energy_clamped: usize,
    /// Energy the guard took out this step, J.
    pub energy_removed: f64,
    /// Time per phase.
    pub times: StepTimes,
}

/// What a body is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Fragment(u32),
    Object,
    Projectile,
}

/// A body's state before a step.
#[derive(Debug, Clone, Copy)]
struct Snapshot {
    pose: Pose,
    linvel: Vector,
    angvel: Vector,
    com: Vector,
}

impl Snapshot {
    fn of(rb: &RigidBody) -> Snapshot {
        Snapshot { pose: *rb.position(), linvel: rb.linvel(), angvel: rb.angvel(), com: rb.center_of_mass() }
    }
}

/// What a step needs about a body, indexed by its rapier handle's arena index.
#[derive(Debug, Clone, Copy)]
struct Slot {
    id: u64,
    dynamic: bool,
    quarantined: bool,
    /// Bound on the distance from the centre of mass to any contact point, m.
    reach: f64,
    /// Step index the snapshot belongs to (`prev` is stale otherwise: the body slept).
    stamp: u64,
    prev: Snapshot,
}

impl Slot {
    /// Pre-step velocity at world point `p`, m/s (zero if fixed or asleep).
    fn velocity_at(&self, p: Vector, stamp: u64) -> Vector {
        if self.dynamic && self.stamp == stamp {
            self.prev.linvel + self.prev.angvel.cross(p - self.prev.com)
        } else {
            Vector::ZERO
        }
    }

    /// Bound on the pre-step speed of any point within reach, m/s.
    fn speed_bound(&self, stamp: u64) -> f64 {
        if self.dynamic && self.stamp == stamp {
            self.prev.linvel.length() + self.prev.angvel.length() * self.reach
        } else {
            0.0
        }
    }
}

fn slot_index(h: RigidBodyHandle) -> usize {
    h.into_raw_parts().0 as usize
}

#[derive(Debug, Clone)]
struct Record {
    handle: RigidBodyHandle,
    object: u32,
    kind: Kind,
    mass: f64,
    dynamic: bool,
    quarantined: bool,
    /// Inverse of the body frame at insertion (maps the surface as given to the body frame).
    initial_inv: Isometry3<f64>,
    collider_kind: ColliderKind,
    size: f64,
}

/// One impact per (body, other) pair from those of a step's substeps: the
/// impulses summed (N*s), point and normal their impulse-weighted means,
/// the largest approach speed; in the order the pairs first appear.
fn merge_impacts(all: Vec<Impact>) -> Vec<Impact> {
    let mut out: Vec<Impact> = Vec::with_capacity(all.len());
    for i in all {
        match out.iter_mut().find(|o| o.body == i.body && o.other == i.other) {
            Some(o) => {
                let total = o.impulse + i.impulse;
                o.point = P3::from((o.point.coords * o.impulse + i.point.coords * i.impulse) / total);
                let n = o.normal * o.impulse + i.normal * i.impulse;
                if n.norm() > 0.0 {
                    o.normal = n.normalize();
                }
                o.impulse = total;
                o.speed = o.speed.max(i.speed);
            }
            None => out.push(i),
        }
    }
    out
}

/// Farthest swing of a spinning body in contact with the fixed scene in one
/// collision substep, in contact prediction distances: a feature outside
/// the speculative band at the start of the substep gets at most one
/// prediction distance (2 mm at the default length unit) into what it
/// rests on, which rapier's soft contacts then push out. Measured on four
/// tile blows onto the table (contacts never recycled): 99 fragment-steps
/// more than 1 mm inside the top at this band, against 335 without
/// substeps; a band of one prediction distance counted at any contact
/// did little better but cost the 1,000-pebble pile 2.4x its rate
/// (BENCHMARKS.md, "parry's contact polygon and spinning chips").
const SPIN_SWING: f64 = 2.0;

/// Budget key: (mass bits, id); positive f64 bits order like the values.
type Key = (u64, u64);

const STATIC_TAG: u128 = 1 << 100;

/// The rigid-body world: rapier3d's pipeline, broad and narrow phase,
/// islands and CCD, plus the bookkeeping of bodies, budgets and reports.
pub struct RigidWorld {
    params: RigidParams,
    world: PhysicsWorld,
    records: BTreeMap<u64, Record>,
    next_id: u64,
    statics: Vec<String>,
    per_object: BTreeMap<u32, BTreeSet<Key>>,
    scene: BTreeSet<Key>,
    removed_since_step: f64,
    removed_total: f64,
    time: f64,
    slots: Vec<Option<Slot>>,
    /// Steps taken.
    steps: u64,
    /// Bodies inserted or given a velocity since the last step.
    touched: Vec<RigidBodyHandle>,
    /// Fragments of one hit born inside each other, released from colliding.
    siblings: siblings::Siblings,
}

impl RigidWorld {
    /// An empty world with `params` (and the ground plane if
    /// `params.ground_height` is set).
    pub fn new(params: &RigidParams) -> Result<RigidWorld, RigidError> {
        params.validate()?;
        let mut world = PhysicsWorld::new();
        world.gravity = convert::vec(&V3::from(params.gravity));
        let ip = &mut world.integration_parameters;
        ip.dt = params.dt;
        ip.length_unit = params.length_unit;
        ip.num_solver_iterations = params.solver_iterations;
        ip.static_contact_softness.natural_frequency = params.static_contact_frequency;
        ip.contact_recycling = params.contact_recycle_distance > 0.0;
        ip.normalized_contact_recycle_distance = params.contact_recycle_distance / params.length_unit;
        // Keep the absolute speed cap at rapier's 400 m/s whatever the length unit.
        ip.normalized_max_linear_velocity = 400.0 / params.length_unit;
        if !params.ccd {
            ip.max_ccd_substeps = 0;
        }
        let mut w = RigidWorld {
            params: params.clone(),
            world,
            records: BTreeMap::new(),
            next_id: 0,
            statics: Vec::new(),
            per_object: BTreeMap::new(),
            scene: BTreeSet::new(),
            removed_since_step: 0.0,
            removed_total: 0.0,
            time: 0.0,
            slots: Vec::new(),
            steps: 0,
            touched: Vec::new(),
            siblings: siblings::Siblings::new(params.sibling_overlap),
        };
        if let Some(h) = params.ground_height {
            w.add_ground(h)?;
        }
        Ok(w)
    }

    /// The parameters.
    pub fn params(&self) -> &RigidParams {
        &self.params
    }

    fn add_static(&mut self, name: &str, builder: ColliderBuilder) -> StaticId {
        let id = StaticId(self.statics.len() as u32);
        self.statics.push(name.to_string());
        let c = builder
            .friction(self.params.friction)
            .restitution(self.params.restitution)
            .user_data(STATIC_TAG | id.0 as u128);
        self.world.insert_collider(c, None);
        id
    }

    /// Adds a fixed ground plane z = `height` (m), named "ground".
    pub fn add_ground(&mut self, height: f64) -> Result<StaticId, RigidError> {
        if !height.is_finite() {
            return Err(RigidError::Static { name: "ground".into(), reason: format!("height {height} m") });
        }
        let c = ColliderBuilder::new(SharedShape::halfspace(Vector::Z))
            .position(Pose::from_translation(Vector::new(0.0, 0.0, height)));
        Ok(self.add_static("ground", c))
    }

    /// Adds a world-frame triangle mesh (m) of the fixed scene as a fixed
    /// triangle-mesh collider (`ORIENTED` when closed, for inside tests).
    ///
    /// Without parry's internal-edge fix (`TriMeshFlags::FIX_INTERNAL_EDGES`,
    /// one- or two-sided): it drops contacts that hold thin, spinning bodies,
    /// and a 5.8 g tile chip spinning at 57 rad/s fell through a 12-triangle
    /// table top (test `rigid::a_spinning_chip_stays_on_a_mesh_table`; rapier
    /// issue #524). The price is the occasional bump of a body rolling over an
    /// edge between two coplanar triangles. URDF primitives should be added
    /// with [`RigidWorld::add_static_primitive`] instead.
    pub fn add_static_mesh(&mut self, name: &str, mesh: &TriMesh) -> Result<StaticId, RigidError> {
        let err = |reason: String| RigidError::Static { name: name.to_string(), reason };
        if let Some(v) = mesh.first_non_finite() {
            return Err(err(format!("vertex {v} is not finite")));
        }
        if mesh.triangles.is_empty() {
            return Err(err("no triangles".into()));
        }
        if let Some(t) = mesh.triangles.iter().flatten().find(|&&i| i as usize >= mesh.positions.len()) {
            return Err(err(format!("index {t} out of range ({} vertices)", mesh.positions.len())));
        }
        let vertices: Vec<Vector> = mesh.positions.iter().map(convert::point).collect();
        let closed = crate::mesh::analyze(mesh, false).closed;
        let flags = if closed { TriMeshFlags::ORIENTED } else { TriMeshFlags::empty() };
        let c = ColliderBuilder::trimesh_with_flags(vertices, mesh.triangles.clone(), flags)
            .map_err(|e| err(e.to_string()))?;
        Ok(self.add_static(name, c))
    }

    /// Adds a fixed primitive at `pose` (world frame, m).
    pub fn add_static_primitive(
        &mut self,
        name: &str,
        pose: &Isometry3<f64>,
        shape: &StaticShape,
    ) -> Result<StaticId, RigidError> {
        let err = |reason: String| RigidError::Static { name: name.to_string(), reason };
        let positive = |v: f64| v.is_finite() && v > 0.0;
        // rapier's cylinders and capsules run along y; URDF's along z.
        let y_to_z = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
        let (s, local) = match *shape {
            StaticShape::Box { size } if size.iter().all(|&v| positive(v)) => {
                (SharedShape::cuboid(size[0] / 2.0, size[1] / 2.0, size[2] / 2.0), UnitQuaternion::identity())
            }
            StaticShape::Sphere { radius } if positive(radius) => {
                (SharedShape::ball(radius), UnitQuaternion::identity())
            }
            StaticShape::Cylinder { radius, length } if positive(radius) && positive(length) => {
                (SharedShape::cylinder(length / 2.0, radius), y_to_z)
            }
            StaticShape::Capsule { radius, length }
                if positive(radius) && length.is_finite() && length >= 0.0 =>
            {
                (SharedShape::capsule_y(length / 2.0, radius), y_to_z)
            }
            other => return Err(err(format!("{other:?}: dimensions must be finite and positive"))),
        };
        if !(pose.translation.vector.iter().all(|v| v.is_finite())
            && pose.rotation.coords.iter().all(|v| v.is_finite()))
        {
            return Err(err("pose is not finite".into()));
        }
        let p = pose * Isometry3::from_parts(Translation3::identity(), local);
        Ok(self.add_static(name, ColliderBuilder::new(s).position(convert::pose(&p))))
    }

    /// Name of a fixed part of the scene.
    pub fn static_name(&self, id: StaticId) -> Option<&str> {
        self.statics.get(id.0 as usize).map(String::as_str)
    }

    /// The fixed colliders of the scene, in insertion order: their names
    /// (a link of several visuals may have several).
    pub fn statics(&self) -> impl Iterator<Item = &str> + '_ {
        self.statics.iter().map(String::as_str)
    }

    fn insert(
        &mut self,
        object: u32,
        kind: Kind,
        prep: shapes::Prepared,
        dynamic: bool,
        linvel: V3,
        angvel: V3,
    ) -> BodyId {
        let id = BodyId(self.next_id);
        self.next_id += 1;
        let p = &self.params;
        let builder = if dynamic { RigidBodyBuilder::dynamic() } else { RigidBodyBuilder::fixed() };
        let mut rb = builder
            .pose(convert::pose(&prep.frame))
            .linvel(convert::vec(&linvel))
            .angvel(convert::vec(&angvel))
            .additional_mass_properties(RapierMass::new(
                Vector::ZERO,
                prep.mass,
                convert::vec(&prep.principal),
            ))
            .ccd_enabled(p.ccd && prep.size < p.ccd_size)
            .user_data(id.0 as u128)
            .build();
        let act = rb.activation_mut();
        act.normalized_linear_threshold = p.sleep_linear / p.length_unit;
        act.angular_threshold = p.sleep_angular;
        act.time_until_sleep = p.sleep_time;
        let fragment = matches!(kind, Kind::Fragment(_));
        let grace = fragment && p.sibling_overlap.is_finite();
        let mut hooks = if grace { siblings::Siblings::newborn_hooks() } else { ActiveHooks::empty() };
        let mut tag = id.0 as u128;
        if fragment {
            hooks |= hooks::Hooks::debris_hooks(p.debris_mass_ratio);
            tag |= hooks::FRAGMENT_TAG;
        }
        let collider = ColliderBuilder::new(prep.shape)
            .position(prep.shape_pose)
            .density(0.0)
            .friction(p.friction)
            .restitution(p.restitution)
            .contact_skin(prep.skin)
            .active_hooks(hooks)
            .user_data(tag);
        if grace {
            self.siblings.born(tag, object);
        }
        let (handle, _) = self.world.insert(rb, collider);
        // rapier folds the additional mass properties in at the next step;
        // do it now so that the body reports them (and its momentum) at once.
        let w = &mut self.world;
        w.bodies[handle].recompute_mass_properties_from_colliders(&w.colliders);
        let prev = Snapshot::of(&self.world.bodies[handle]);
        let k = slot_index(handle);
        if self.slots.len() <= k {
            self.slots.resize(k + 1, None);
        }
        let reach = prep.reach + prep.skin + self.world.integration_parameters.prediction_distance();
        self.slots[k] = Some(Slot { id: id.0, dynamic, quarantined: false, reach, stamp: self.steps, prev });
        self.touched.push(handle);
        self.records.insert(
            id.0,
            Record {
                handle,
                object,
                kind,
                mass: prep.mass,
                dynamic,
                quarantined: false,
                initial_inv: prep.frame.inverse(),
                collider_kind: prep.kind,
                size: prep.size,
            },
        );
        id
    }

    /// Adds a whole (unbroken) object of closed, outward-oriented surface
    /// `surface` (world frame, m) and density `density` (kg/m^3), at rest,
    /// as one body: dynamic, or fixed if `dynamic` is false. It is breakable
    /// (its contacts produce [`Impact`]s) and outside the debris budget.
    pub fn add_object(
        &mut self,
        object: u32,
        surface: &TriMesh,
        density: f64,
        dynamic: bool,
    ) -> Result<BodyId, RigidError> {
        let solid = of_closed_surface(&surface.positions, &surface.triangles, density)
            .map_err(|e| RigidError::mass(format!("object {object}"), e))?;
        let prep = shapes::prepare(surface, None, &solid, &self.params, None);
        Ok(self.insert(object, Kind::Object, prep, dynamic, V3::zeros(), V3::zeros()))
    }

    /// Adds a projectile: a solid ball of radius `radius` (m) and mass
    /// `mass` (kg) centred at `center` (m, world frame), moving at
    /// `velocity` (m/s), with continuous collision detection. Not breakable;
    /// its contacts with breakable bodies are reported as their impacts
    /// (`Other::Body` the projectile). `object` is a caller's tag (e.g. a
    /// projectile counter), reported by [`RigidWorld::origin`] as `None`.
    pub fn add_projectile(
        &mut self,
        center: P3,
        velocity: V3,
        mass: f64,
        radius: f64,
    ) -> Result<BodyId, RigidError> {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        if !(ok(mass) && ok(radius) && center.coords.iter().chain(velocity.iter()).all(|v| v.is_finite())) {
            return Err(RigidError::Params(format!(
                "projectile of mass {mass} kg, radius {radius} m at {center:?} moving {velocity:?}: mass and radius must be finite and positive, position and velocity finite"
            )));
        }
        let i = 0.4 * mass * radius * radius;
        let prep = shapes::Prepared {
            frame: Isometry3::translation(center.x, center.y, center.z),
            principal: V3::new(i, i, i),
            mass,
            shape: SharedShape::ball(radius),
            shape_pose: convert::pose(&Isometry3::identity()),
            kind: ColliderKind::Ball,
            size: 2.0 * radius,
            skin: (self.params.margin_fraction * 2.0 * radius).min(self.params.max_margin),
            reach: radius,
        };
        let id = self.insert(u32::MAX, Kind::Projectile, prep, true, velocity, V3::zeros());
        if let Some(rec) = self.records.get(&id.0) {
            // Projectiles are fast by nature: always swept.
            if let Some(rb) = self.world.bodies.get_mut(rec.handle) {
                rb.enable_ccd(self.params.ccd);
            }
        }
        Ok(id)
    }

    /// True if `id` is a projectile ([`RigidWorld::add_projectile`]).
    pub fn is_projectile(&self, id: BodyId) -> bool {
        self.records.get(&id.0).is_some_and(|r| matches!(r.kind, Kind::Projectile))
    }

    /// Adds one fragment of object `object`; see [`RigidWorld::add_fragments`].
    pub fn add_fragment(
        &mut self,
        object: u32,
        fragment: &Fragment,
        density: f64,
    ) -> Result<AddReport, RigidError> {
        self.add_fragments(object, std::slice::from_ref(fragment), density)
    }

    /// Adds fragments of object `object` as dynamic bodies: surface
    /// `fragment.surface` (world frame, m), exact mass properties of that
    /// surface with density `density` (kg/m^3; `fragment.solid` is used when
    /// it has that density), velocities carrying the momentum and angular
    /// momentum of `fragment.motion` exactly.
    ///
    /// Largest first, within the debris budget: a fragment beyond it replaces
    /// the smallest fragment body of the object (or of the scene) if it is
    /// heavier, otherwise it is not added; either way the mass that leaves is
    /// reported. A fragment without a valid volume is reported with its
    /// points' mass. Errors (nothing added) only for a bad density.
    pub fn add_fragments(
        &mut self,
        object: u32,
        fragments: &[Fragment],
        density: f64,
    ) -> Result<AddReport, RigidError> {
        check_density(density)?;
        self.add_fragments_of(object, fragments, density, None)
    }

    /// Replaces body `body` (an object, or a fragment that broke again) by
    /// its fragments, as [`RigidWorld::add_fragments`] with the body's
    /// object. The fragments' rest shape must be the body's surface where
    /// the body is now (as [`RigidWorld::pose`] places it), which is how
    /// the spring stage starts from it. If the body's collider is a convex
    /// decomposition, the fragment carrying at least
    /// [`RigidParams::inherit_decomposition`] of its mass keeps it, moved by
    /// the fragment's fitted pose (`Fragment::pose`), instead of getting a
    /// new one (reported in `AddReport::inherited`). Errors (the body kept,
    /// nothing added) for an unknown body or a bad density.
    pub fn break_body(
        &mut self,
        body: BodyId,
        fragments: &[Fragment],
        density: f64,
    ) -> Result<AddReport, RigidError> {
        check_density(density)?;
        let Some(rec) = self.records.get(&body.0) else {
            return Err(RigidError::Params(format!("break_body: no body {body}")));
        };
        let (object, kind, mass) = (rec.object, rec.collider_kind, rec.mass);
        let parent = match (kind, self.collider(body)) {
            (ColliderKind::Decomposition { .. } | ColliderKind::ShellParts { .. }, Some((shape, pose))) => {
                Some(shapes::Inherited { shape, placement: convert::to_isometry(&pose), kind, mass })
            }
            _ => None,
        };
        self.remove(body);
        self.add_fragments_of(object, fragments, density, parent)
    }

    /// [`RigidWorld::add_fragments`], with the decomposition of the body
    /// they broke from, if any (for [`RigidWorld::break_body`]).
    fn add_fragments_of(
        &mut self,
        object: u32,
        fragments: &[Fragment],
        density: f64,
        mut parent: Option<shapes::Inherited>,
    ) -> Result<AddReport, RigidError> {
        let mut report = AddReport { bodies: vec![None; fragments.len()], ..Default::default() };
        let mut solids = Vec::with_capacity(fragments.len());
        for (k, f) in fragments.iter().enumerate() {
            let solid = match f.solid {
                Some(s) if s.mass == s.volume * density => Ok(s),
                _ => of_closed_surface(&f.surface.positions, &f.surface.triangles, density),
            };
            match solid {
                Ok(s) if s.mass.is_finite() && s.mass > 0.0 => solids.push((k, s)),
                _ => report.removed.push(Removed {
                    object,
                    fragment: Some(f.id),
                    body: None,
                    mass: f.mass,
                    reason: RemovalReason::NoVolume,
                }),
            }
        }
        solids.sort_by(|a, b| fragments[b.0].mass.total_cmp(&fragments[a.0].mass).then(a.0.cmp(&b.0)));
        for (k, solid) in solids {
            let f = &fragments[k];
            // Budgets rank and report fragments by the mass they carry
            // (`Fragment::mass`, what their object's mass is shared as),
            // so that bodies plus removals add up to the object exactly.
            let mass = f.mass;
            // Make room, or give up on this fragment.
            let mut admitted = true;
            for scope in [RemovalReason::ObjectBudget, RemovalReason::SceneBudget] {
                let Some(smallest) = self.budget_full(scope, object) else {
                    continue;
                };
                match smallest {
                    Some(key) if f64::from_bits(key.0) < mass => {
                        let id = BodyId(key.1);
                        let gone = self.records.get(&id.0).map(|r| (r.object, r.kind));
                        self.remove(id);
                        if let Some((obj, Kind::Fragment(fid))) = gone {
                            report.removed.push(Removed {
                                object: obj,
                                fragment: Some(fid),
                                body: Some(id),
                                mass: f64::from_bits(key.0),
                                reason: scope,
                            });
                        }
                    }
                    _ => {
                        report.removed.push(Removed {
                            object,
                            fragment: Some(f.id),
                            body: None,
                            mass,
                            reason: scope,
                        });
                        admitted = false;
                        break;
                    }
                }
            }
            if !admitted {
                continue;
            }
            let (linvel, angvel) = conserving_velocities(f, &solid);
            // The largest fragment comes first: only it can hold the share.
            let inherited = parent.take().filter(|p| f.mass >= self.params.inherit_decomposition * p.mass);
            let elements = if self.params.shell_parts { f.shell_elements() } else { None };
            let prep = shapes::prepare(
                &f.surface,
                elements.as_deref(),
                &solid,
                &self.params,
                inherited.as_ref().map(|p| (p, &f.pose)),
            );
            let id = self.insert(object, Kind::Fragment(f.id), prep, true, linvel, angvel);
            if inherited.is_some() {
                report.inherited = Some(id);
            }
            let key = (mass.to_bits(), id.0);
            self.per_object.entry(object).or_default().insert(key);
            self.scene.insert(key);
            report.bodies[k] = Some(id);
        }
        report.removed_mass = report.removed.iter().map(|r| r.mass).sum();
        self.removed_since_step += report.removed_mass;
        self.removed_total += report.removed_mass;
        Ok(report)
    }

    /// `None` if the budget of `scope` has room; otherwise its smallest
    /// fragment body (`None` inside if the budget is zero).
    fn budget_full(&self, scope: RemovalReason, object: u32) -> Option<Option<Key>> {
        let (set, limit) = match scope {
            RemovalReason::ObjectBudget => {
                (self.per_object.get(&object), self.params.max_fragments_per_object)
            }
            _ => (Some(&self.scene), self.params.max_fragments),
        };
        let len = set.map_or(0, |s| s.len());
        if len < limit {
            None
        } else {
            Some(set.and_then(|s| s.first().copied()))
        }
    }

    /// Removes a body (e.g. an object replaced by its fragments). Returns
    /// whether it existed. Removing is not counted as debris.
    pub fn remove(&mut self, id: BodyId) -> bool {
        let Some(rec) = self.records.remove(&id.0) else {
            return false;
        };
        if let Kind::Fragment(_) = rec.kind {
            let key = (rec.mass.to_bits(), id.0);
            if let Some(set) = self.per_object.get_mut(&rec.object) {
                set.remove(&key);
            }
            self.scene.remove(&key);
        }
        if let Some(slot) = self.slots.get_mut(slot_index(rec.handle)) {
            *slot = None;
        }
        self.world.remove_body(rec.handle);
        self.siblings.forget(id.0 as u128 | hooks::FRAGMENT_TAG);
        true
    }

    /// Sets a body's velocity: `linear` of its centre of mass (m/s),
    /// `angular` (rad/s, world axes). Non-finite values are caught by the
    /// next step, which freezes the body and reports it.
    pub fn set_velocity(&mut self, id: BodyId, linear: V3, angular: V3) -> bool {
        let Some(rec) = self.records.get(&id.0) else {
            return false;
        };
        let Some(rb) = self.world.bodies.get_mut(rec.handle) else {
            return false;
        };
        rb.set_linvel(convert::vec(&linear), true);
        rb.set_angvel(convert::vec(&angular), true);
        self.touched.push(rec.handle);
        true
    }

    /// Applies an impulse `j` (N*s, world) at `point` (m, world) to a body:
    /// its velocity changes by j / m and its angular velocity by
    /// I^-1 (point - com) x j (its exact mass properties). False if there
    /// is no such body.
    pub fn apply_impulse(&mut self, id: BodyId, point: P3, j: V3) -> bool {
        let (Some((mass, com, inertia)), Some((v0, w0))) = (self.mass_properties(id), self.velocity(id))
        else {
            return false;
        };
        let dw = inertia.try_inverse().map(|inv| inv * (point - com).cross(&j)).unwrap_or_default();
        self.set_velocity(id, v0 + j / mass, w0 + dw)
    }

    /// Advances the world by `params.dt`: rapier's step, then the
    /// non-finite scan (quarantine) and the impacts.
    pub fn step(&mut self) -> RigidStepReport {
        let t0 = Instant::now();
        let stamp = self.steps;
        // Snapshot of the bodies that can move this step (awake, or touched
        // since the last step), and the ones fast enough for an impact.
        let mut moving: Vec<RigidBodyHandle> = self.world.islands.active_bodies().collect();
        moving.append(&mut self.touched);
        let half = 0.5 * self.params.impact_speed;
        let mut fast: Vec<(u64, RigidBodyHandle)> = Vec::new();
        for &h in &moving {
            let (Some(rb), Some(Some(slot))) = (self.world.bodies.get(h), self.slots.get_mut(slot_index(h)))
            else {
                continue;
            };
            slot.prev = Snapshot::of(rb);
            slot.stamp = stamp;
            if !slot.quarantined && slot.speed_bound(stamp) > half {
                fast.push((slot.id, h));
            }
        }
        fast.sort_unstable_by_key(|f| f.0);
        fast.dedup_by_key(|f| f.0);
        let substeps = self.spin_substeps(&moving);
        let t1 = Instant::now();
        let before = self.siblings.len();
        let hooks =
            hooks::Hooks { siblings: &self.siblings, debris_mass_ratio: self.params.debris_mass_ratio };
        let dt = self.params.dt;
        self.world.integration_parameters.dt = dt / substeps as f64;
        // Contact impulses are the last substep's: impacts are read after
        // each substep and summed per pair.
        let mut impacts = Vec::new();
        for _ in 0..substeps {
            self.world.step_with_events(&hooks, &());
            self.impacts(&fast, stamp, &mut impacts);
        }
        self.world.integration_parameters.dt = dt;
        let (records, bodies) = (&self.records, &self.world.bodies);
        let collider_of = |id: u128| {
            let rec = records.get(&(id as u64))?;
            bodies.get(rec.handle)?.colliders().first().copied()
        };
        let base = hooks::Hooks::debris_hooks(self.params.debris_mass_ratio);
        let graced = self.siblings.after_step(bodies, &mut self.world.colliders, collider_of, before, base);
        let t2 = Instant::now();
        self.steps += 1;
        self.time += self.params.dt;
        let mut rep =
            RigidStepReport { time: self.time, sibling_overlaps: graced, substeps, ..Default::default() };

        // Quarantine: rapier's own detection (it disabled and rolled back the
        // body), then our scan of the bodies that moved.
        let mut bad: Vec<(BodyId, &str)> = Vec::new();
        for &h in self.world.quarantine().bodies() {
            if let Some(rb) = self.world.bodies.get(h) {
                bad.push((BodyId(rb.user_data as u64), "non-finite pose or velocity caught by rapier"));
            }
        }
        for &h in &moving {
            if let Some(rb) = self.world.bodies.get(h) {
                if rb.is_enabled()
                    && !(rb.position().is_finite() && rb.linvel().is_finite() && rb.angvel().is_finite())
                {
                    bad.push((BodyId(rb.user_data as u64), "non-finite pose or velocity after the step"));
                }
            }
        }
        for (id, what) in bad {
            self.freeze(id, what, &mut rep);
        }
        if self.params.energy_guard {
            self.guard_energy(&moving, stamp, &mut rep);
        }
        rep.impacts = merge_impacts(impacts);
        // Not from a body frozen by this step's checks.
        let frozen = |b: BodyId| self.records.get(&b.0).is_some_and(|r| r.quarantined);
        rep.impacts.retain(|i| !frozen(i.body) && !matches!(i.other, Other::Body(b) if frozen(b)));
        rep.sleeping = self
            .slots
            .iter()
            .flatten()
            .filter(|s| s.dynamic && !s.quarantined)
            .filter(|s| {
                self.records
                    .get(&s.id)
                    .and_then(|r| self.world.bodies.get(r.handle))
                    .is_some_and(|rb| rb.is_sleeping())
            })
            .count();
        rep.removed_mass = std::mem::take(&mut self.removed_since_step);
        let c = &self.world.physics_pipeline.counters;
        rep.times = StepTimes {
            total_s: t0.elapsed().as_secs_f64(),
            user_changes_s: c.stages.user_changes.time().as_secs_f64(),
            collision_s: c.stages.collision_detection_time.time().as_secs_f64(),
            islands_s: c.stages.island_construction_time.time().as_secs_f64(),
            solver_s: c.stages.solver_time.time().as_secs_f64(),
            ccd_s: c.stages.ccd_time.time().as_secs_f64(),
            bookkeeping_s: ((t1 - t0) + t2.elapsed()).as_secs_f64(),
        };
        rep
    }

    /// Collision substeps for this step ([`RigidParams::max_spin_substeps`]):
    /// enough that no dynamic body in contact with the fixed scene swings
    /// its farthest point (within its reach, at its pre-step angular speed)
    /// further than [`SPIN_SWING`] prediction distances in one substep.
    /// Contacts between moving bodies are left to rapier: a penetration there
    /// is pushed out of both, where the fixed scene cannot give way.
    fn spin_substeps(&self, moving: &[RigidBodyHandle]) -> usize {
        let most = self.params.max_spin_substeps;
        if most <= 1 {
            return 1;
        }
        let w = &self.world;
        let band = SPIN_SWING * w.integration_parameters.prediction_distance();
        let mut k = 1usize;
        for &h in moving {
            let (Some(Some(slot)), Some(rb)) = (self.slots.get(slot_index(h)), w.bodies.get(h)) else {
                continue;
            };
            if !slot.dynamic || slot.quarantined {
                continue;
            }
            let swing = slot.prev.angvel.length() * slot.reach * self.params.dt;
            if swing <= band * k as f64 {
                continue;
            }
            if self.active_contacts_fixed(rb).any(|fixed| fixed) {
                k = (swing / band).ceil() as usize;
                if k >= most {
                    return most;
                }
            }
        }
        k
    }

    /// Freezes a body: disabled (no collisions, no motion), zero velocity,
    /// back at its last finite pose.
    fn freeze(&mut self, id: BodyId, what: &str, rep: &mut RigidStepReport) {
        let Some(rec) = self.records.get_mut(&id.0) else {
            return;
        };
        if rec.quarantined {
            return;
        }
        rec.quarantined = true;
        self.siblings.forget(id.0 as u128 | hooks::FRAGMENT_TAG);
        let slot = self.slots.get_mut(slot_index(rec.handle)).and_then(Option::as_mut);
        let last = slot.as_ref().map(|s| s.prev.pose).filter(|p| p.is_finite());
        if let Some(slot) = slot {
            slot.quarantined = true;
        }
        if let Some(rb) = self.world.bodies.get_mut(rec.handle) {
            if !rb.position().is_finite() {
                let initial = convert::pose(&rec.initial_inv.inverse());
                rb.set_position(last.unwrap_or(initial), false);
            }
            rb.set_linvel(Vector::ZERO, false);
            rb.set_angvel(Vector::ZERO, false);
            rb.set_enabled(false);
        }
        rep.quarantined.push(id);
        rep.errors.push(RigidError::NonFinite { body: id, what: what.to_string() });
    }

    /// The energy guard ([`RigidParams::energy_guard`]) over the bodies
    /// that could move this step, by contact group: the dynamic bodies of
    /// this step joined by active contacts with each other. A group in
    /// contact with nothing that moves but its own bodies (the fixed scene
    /// does no work) must not leave the step with more energy, kinetic plus
    /// gravitational, than it entered it with, beyond M |g| times rapier's
    /// allowed penetration. If it does, its velocities are scaled back: all
    /// of them alike if it touches the fixed scene (or is one body), else
    /// only their part relative to the group's centre of mass, so that its
    /// momentum is kept. A group touching a body that is not part of this
    /// step (asleep before it, kinematic, frozen) is left alone. Besides
    /// the penetration allowance, a rise of [`DRIFT`] of the kinetic energy
    /// is allowed: rapier's integration of free tumbling bodies (its
    /// gyroscopic term) changes their energy by up to 3e-4 of it per step
    /// with no contact at all (100 pebbles spinning at up to 60 rad/s),
    /// and scaling a body's velocity for that would change its momentum.
    fn guard_energy(&mut self, moving: &[RigidBodyHandle], stamp: u64, rep: &mut RigidStepReport) {
        let g = self.params.gravity;
        let slop = self.world.integration_parameters.allowed_linear_error();
        let weight = |m: f64| m * V3::from(g).norm() * slop;
        let eligible = |h: RigidBodyHandle| {
            matches!(
                (self.slots.get(slot_index(h)), self.world.bodies.get(h)),
                (Some(Some(slot)), Some(rb)) if slot.dynamic
                    && !slot.quarantined
                    && slot.stamp == stamp
                    && rb.is_dynamic()
                    && rb.is_enabled()
            )
        };
        let state = |h: RigidBodyHandle| {
            let rb = &self.world.bodies[h];
            let Some(Some(slot)) = self.slots.get(slot_index(h)) else { unreachable!("an eligible body") };
            (rb, energy(rb, BodyState::of(&slot.prev), g), energy(rb, BodyState::now(rb), g))
        };
        // Seeds: a group's gain beyond its allowance means one of its bodies
        // gained beyond its own share of it.
        let mut seen: HashSet<RigidBodyHandle> = HashSet::new();
        let mut scaled: Vec<(RigidBodyHandle, Vector, Vector)> = Vec::new();
        let (mut group, mut queue) = (Vec::new(), Vec::new());
        for &h in moving {
            if seen.contains(&h) || !eligible(h) {
                continue;
            }
            let (rb, before, after) = state(h);
            if after.0 + after.1 - before.0 - before.1 <= weight(rb.mass()) + DRIFT * before.0 {
                continue;
            }
            // The seed's contact group, breadth first.
            group.clear();
            queue.clear();
            queue.push(h);
            seen.insert(h);
            let (mut open, mut on_fixed) = (false, false);
            while let Some(b) = queue.pop() {
                group.push(b);
                for other in self.active_contacts(&self.world.bodies[b]) {
                    match other {
                        None => on_fixed = true,
                        Some(o) if self.world.bodies.get(o).is_none_or(|o| o.is_fixed()) => on_fixed = true,
                        Some(o) if eligible(o) => {
                            if seen.insert(o) {
                                queue.push(o);
                            }
                        }
                        Some(_) => open = true,
                    }
                }
            }
            if open {
                continue;
            }
            let (mut m, mut p, mut e0, mut k0, mut k1, mut u1) = (0.0, Vector::ZERO, 0.0, 0.0, 0.0, 0.0);
            for &b in &group {
                let (rb, before, after) = state(b);
                m += rb.mass();
                p += rb.linvel() * rb.mass();
                e0 += before.0 + before.1;
                k0 += before.0;
                (k1, u1) = (k1 + after.0, u1 + after.1);
            }
            if k1 + u1 - e0 <= weight(m) + DRIFT * k0 {
                continue;
            }
            // Kinetic energy that keeps the total at its value before the step.
            let kinetic = (e0 - u1).max(0.0);
            if on_fixed || group.len() == 1 {
                let scale = if k1 > 0.0 { (kinetic / k1).sqrt() } else { 0.0 };
                for &b in &group {
                    let rb = &self.world.bodies[b];
                    scaled.push((b, rb.linvel() * scale, rb.angvel() * scale));
                }
            } else {
                // The centre of mass's motion is kept; the rest is scaled.
                let vc = p / m;
                let kc = 0.5 * m * vc.length_squared();
                let (rest, target) = (k1 - kc, (kinetic - kc).max(0.0));
                let scale = if rest > 0.0 { (target / rest).sqrt().min(1.0) } else { 0.0 };
                for &b in &group {
                    let rb = &self.world.bodies[b];
                    scaled.push((b, vc + (rb.linvel() - vc) * scale, rb.angvel() * scale));
                }
            }
            rep.energy_clamped += group.len();
            rep.energy_removed += k1 - kinetic;
        }
        for (b, v, w) in scaled {
            if let Some(rb) = self.world.bodies.get_mut(b) {
                rb.set_linvel(v, false);
                rb.set_angvel(w, false);
            }
        }
    }

    /// For each active contact pair of the body's colliders: whether the
    /// other side is fixed (a static collider or a fixed body).
    fn active_contacts_fixed<'a>(&'a self, rb: &'a RigidBody) -> impl Iterator<Item = bool> + 'a {
        let bodies = &self.world.bodies;
        self.active_contacts(rb).map(move |o| o.and_then(|b| bodies.get(b)).is_none_or(|b| b.is_fixed()))
    }

    /// For each active contact pair of the body's colliders: the body on
    /// the other side (None: a collider of the static scene).
    fn active_contacts<'a>(
        &'a self,
        rb: &'a RigidBody,
    ) -> impl Iterator<Item = Option<RigidBodyHandle>> + 'a {
        let w = &self.world;
        rb.colliders().iter().flat_map(move |&c| {
            w.narrow_phase.contact_pairs_with(c).filter(|p| p.has_any_active_contact()).map(move |p| {
                let other = if p.collider1 == c { p.collider2 } else { p.collider1 };
                w.colliders.get(other).and_then(|o| o.parent())
            })
        })
    }

    fn other_of(&self, collider: ColliderHandle) -> Option<Other> {
        let c = self.world.colliders.get(collider)?;
        if c.user_data & STATIC_TAG != 0 {
            Some(Other::Static(StaticId((c.user_data & 0xffff_ffff) as u32)))
        } else {
            Some(Other::Body(BodyId(c.user_data as u64)))
        }
    }

    fn slot_of(&self, id: BodyId) -> Option<&Slot> {
        let rec = self.records.get(&id.0)?;
        self.slots.get(slot_index(rec.handle))?.as_ref()
    }

    /// Impacts of the step just taken. Only pairs with a body in `fast`
    /// (pre-step speed bound above half the impact speed, sorted by id) can
    /// approach faster than the impact speed; each such pair is visited once
    /// and gives one record per body in it.
    fn impacts(&self, fast: &[(u64, RigidBodyHandle)], stamp: u64, out: &mut Vec<Impact>) {
        let bodies = &self.world.bodies;
        for &(xid, xh) in fast {
            let (Some(Some(x)), Some(rb)) = (self.slots.get(slot_index(xh)), bodies.get(xh)) else {
                continue;
            };
            if x.quarantined || !rb.is_enabled() {
                continue;
            }
            let Some(&xc) = rb.colliders().first() else { continue };
            for pair in self.world.narrow_phase.contact_pairs_with(xc) {
                let (ours_first, oc) =
                    if pair.collider1 == xc { (true, pair.collider2) } else { (false, pair.collider1) };
                let Some(other) = self.other_of(oc) else { continue };
                let y = match other {
                    Other::Body(yid) => {
                        // Pairs of two fast bodies are visited from the smaller id.
                        if yid.0 < xid && fast.binary_search_by_key(&yid.0, |f| f.0).is_ok() {
                            continue;
                        }
                        self.slot_of(yid)
                    }
                    Other::Static(_) => None,
                };
                let bound = x.speed_bound(stamp) + y.map_or(0.0, |y| y.speed_bound(stamp));
                if bound <= self.params.impact_speed {
                    continue;
                }
                let sign = if ours_first { -1.0 } else { 1.0 };
                let mut impulse = 0.0;
                let mut weighted_point = Vector::ZERO;
                let mut weighted_normal = Vector::ZERO;
                for m in pair.solver_manifolds() {
                    for sc in &m.data.solver_contacts {
                        let idx = (sc.contact_id[0] & !NEW_CONTACT_BIT) as usize;
                        let Some(pt) = m.points.get(idx) else { continue };
                        let j = pt.data.impulse;
                        if j.is_nan() || j <= 0.0 {
                            continue;
                        }
                        let (a, b) = m.data.solver_contact_world_points(sc, bodies);
                        impulse += j;
                        weighted_point += (a + b) * (0.5 * j);
                        weighted_normal += m.data.normal * (sign * j);
                    }
                }
                if impulse.is_nan() || impulse <= 0.0 || weighted_normal.length() == 0.0 {
                    continue;
                }
                let point = weighted_point / impulse;
                let normal = weighted_normal.normalize();
                let vy = y.map_or(Vector::ZERO, |y| y.velocity_at(point, stamp));
                let speed = -(x.velocity_at(point, stamp) - vy).dot(normal);
                if speed > self.params.impact_speed {
                    let (point, normal) = (convert::to_p3(point), convert::to_v3(normal));
                    out.push(Impact { body: BodyId(xid), other, point, normal, impulse, speed });
                    if let Other::Body(yid) = other {
                        out.push(Impact {
                            body: yid,
                            other: Other::Body(BodyId(xid)),
                            point,
                            normal: -normal,
                            impulse,
                            speed,
                        });
                    }
                }
            }
        }
    }

    /// The fixed scene's surfaces body `id` touches now (its contact
    /// manifolds with static colliders whose points are within `margin` m):
    /// one plane per manifold as (a point on the static surface, m; its
    /// outward unit normal, towards the body), planes within 1e-6 of each
    /// other merged, in contact order. What the spring stage needs to keep
    /// an object hit on a table from passing through it.
    pub fn static_supports(&self, id: BodyId, margin: f64) -> Vec<(P3, V3)> {
        let mut out: Vec<(P3, V3)> = vec![];
        let Some(rec) = self.records.get(&id.0) else { return out };
        let Some(rb) = self.world.bodies.get(rec.handle) else { return out };
        for &xc in rb.colliders() {
            for pair in self.world.narrow_phase.contact_pairs_with(xc) {
                let static_first = pair.collider1 != xc;
                let sc = if static_first { pair.collider1 } else { pair.collider2 };
                if !matches!(self.other_of(sc), Some(Other::Static(_))) {
                    continue;
                }
                let Some(col) = self.world.colliders.get(sc) else { continue };
                let iso = convert::to_isometry(col.position());
                for m in pair.manifolds() {
                    let local_n = if static_first { m.local_n1 } else { m.local_n2 };
                    let n = iso.rotation * convert::to_v3(local_n);
                    let near: Vec<P3> = m
                        .points
                        .iter()
                        .filter(|pt| pt.dist <= margin)
                        .map(|pt| iso * convert::to_p3(if static_first { pt.local_p1 } else { pt.local_p2 }))
                        .collect();
                    let Some(n) = n.try_normalize(1e-12) else { continue };
                    if near.is_empty() {
                        continue;
                    }
                    let p = P3::from(near.iter().map(|q| q.coords).sum::<V3>() / near.len() as f64);
                    let same = |(q, k): &(P3, V3)| (k - n).norm() < 1e-6 && (p - q).dot(&n).abs() < 1e-6;
                    if !out.iter().any(same) {
                        out.push((p, n));
                    }
                }
            }
        }
        out
    }

    /// Ids of all bodies (quarantined ones included), in order of addition.
    pub fn bodies(&self) -> impl Iterator<Item = BodyId> + '_ {
        self.records.keys().map(|&k| BodyId(k))
    }

    /// Number of bodies.
    pub fn len(&self) -> usize {
        self.records.len()
    }

    /// True without bodies.
    pub fn is_empty(&self) -> bool {
        self.records.is_empty()
    }

    /// Rigid transform from the body's surface as it was given (world
    /// frame, m) to its current placement; identity at insertion.
    pub fn pose(&self, id: BodyId) -> Option<Isometry3<f64>> {
        let rec = self.records.get(&id.0)?;
        let rb = self.world.bodies.get(rec.handle)?;
        Some(convert::to_isometry(rb.position()) * rec.initial_inv)
    }

    /// Centre of mass, m, world frame.
    pub fn center_of_mass(&self, id: BodyId) -> Option<P3> {
        let rec = self.records.get(&id.0)?;
        Some(convert::to_p3(self.world.bodies.get(rec.handle)?.center_of_mass()))
    }

    /// Velocity: linear of the centre of mass (m/s), angular (rad/s, world axes).
    pub fn velocity(&self, id: BodyId) -> Option<(V3, V3)> {
        let rec = self.records.get(&id.0)?;
        let rb = self.world.bodies.get(rec.handle)?;
        Some((convert::to_v3(rb.linvel()), convert::to_v3(rb.angvel())))
    }

    /// Mass (kg), centre of mass (m) and inertia about it (kg m^2, world
    /// axes) as rapier holds them for this body (read back from rapier).
    pub fn mass_properties(&self, id: BodyId) -> Option<(f64, P3, Matrix3<f64>)> {
        let rec = self.records.get(&id.0)?;
        let rb = self.world.bodies.get(rec.handle)?;
        Some((rb.mass(), convert::to_p3(rb.center_of_mass()), world_inertia(rb)))
    }

    /// The collider chosen for the body.
    pub fn collider_kind(&self, id: BodyId) -> Option<ColliderKind> {
        self.records.get(&id.0).map(|r| r.collider_kind)
    }

    /// The body's collider shape and its placement in the world frame.
    pub(crate) fn collider(&self, id: BodyId) -> Option<(SharedShape, Pose)> {
        let rec = self.records.get(&id.0)?;
        let h = *self.world.bodies.get(rec.handle)?.colliders().first()?;
        let c = self.world.colliders.get(h)?;
        Some((c.shared_shape().clone(), *c.position()))
    }

    /// Distance from `point` (world frame, m) to the body's collider (its
    /// shape where it is now; 0 inside it), m.
    pub fn distance_to_collider(&self, id: BodyId, point: P3) -> Option<f64> {
        let (shape, pose) = self.collider(id)?;
        Some(shape.distance_to_point(&pose, convert::point(&point), true))
    }

    /// Longest PCA extent of the body's surface, m.
    pub fn size(&self, id: BodyId) -> Option<f64> {
        self.records.get(&id.0).map(|r| r.size)
    }

    /// The object a body belongs to, and its fragment index (`None`: the whole
    /// object); `None` for a projectile.
    pub fn origin(&self, id: BodyId) -> Option<(u32, Option<u32>)> {
        self.records.get(&id.0).and_then(|r| match r.kind {
            Kind::Fragment(f) => Some((r.object, Some(f))),
            Kind::Object => Some((r.object, None)),
            Kind::Projectile => None,
        })
    }

    /// True if the body was frozen for non-finite state.
    pub fn is_quarantined(&self, id: BodyId) -> bool {
        self.records.get(&id.0).is_some_and(|r| r.quarantined)
    }

    /// True if the body sleeps.
    pub fn is_sleeping(&self, id: BodyId) -> bool {
        self.records
            .get(&id.0)
            .and_then(|r| self.world.bodies.get(r.handle))
            .is_some_and(|rb| rb.is_sleeping())
    }

    /// Number of dynamic bodies asleep.
    pub fn sleeping(&self) -> usize {
        self.live().filter(|(_, rb)| rb.is_sleeping()).count()
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Fragment mass removed by the debris budget so far, kg.
    pub fn removed_mass(&self) -> f64 {
        self.removed_total
    }

    /// Pairs of fragments released from colliding with each other because
    /// they were born inside each other and have not come apart yet
    /// ([`RigidParams::sibling_overlap`]).
    pub fn graced_pairs(&self) -> usize {
        self.siblings.len()
    }

    /// Dynamic, enabled bodies.
    fn live(&self) -> impl Iterator<Item = (&Record, &RigidBody)> + '_ {
        self.records.values().filter(|r| r.dynamic && !r.quarantined).filter_map(|r| {
            let rb = self.world.bodies.get(r.handle)?;
            Some((r, rb))
        })
    }

    /// Kinetic energy of the dynamic bodies, J.
    pub fn kinetic_energy(&self) -> f64 {
        self.live().map(|(_, rb)| energy(rb, BodyState::now(rb), self.params.gravity).0).sum()
    }

    /// Gravitational potential energy of the dynamic bodies, -sum m g . c, J.
    pub fn potential_energy(&self) -> f64 {
        self.live().map(|(_, rb)| energy(rb, BodyState::now(rb), self.params.gravity).1).sum()
    }

    /// Total linear momentum of the dynamic bodies, N s.
    pub fn momentum(&self) -> V3 {
        self.live().map(|(_, rb)| convert::to_v3(rb.linvel()) * rb.mass()).sum()
    }

    /// Total angular momentum of the dynamic bodies about `about` (m), kg m^2/s.
    pub fn angular_momentum(&self, about: P3) -> V3 {
        self.live()
            .map(|(_, rb)| {
                let c = convert::to_p3(rb.center_of_mass());
                let v = convert::to_v3(rb.linvel());
                let w = convert::to_v3(rb.angvel());
                world_inertia(rb) * w + (c - about).cross(&(v * rb.mass()))
            })
            .sum()
    }
}

/// Where a body is and how it moves: rotation, velocities (m/s, rad/s)
/// and centre of mass (m), now or as a step's snapshot had them.
#[derive(Clone, Copy)]
struct BodyState {
    rotation: rapier3d::math::Rotation,
    linvel: Vector,
    angvel: Vector,
    com: Vector,
}

impl BodyState {
    fn now(rb: &RigidBody) -> BodyState {
        BodyState {
            rotation: rb.position().rotation,
            linvel: rb.linvel(),
            angvel: rb.angvel(),
            com: rb.center_of_mass(),
        }
    }

    fn of(s: &Snapshot) -> BodyState {
        BodyState { rotation: s.pose.rotation, linvel: s.linvel, angvel: s.angvel, com: s.com }
    }
}

/// The energy guard's allowance for rises of kinetic energy that no
/// contact made, as a fraction of the kinetic energy before the step
/// ([`RigidWorld::guard_energy`]).
const DRIFT: f64 = 1e-3;

/// Kinetic and gravitational energy of body `rb` (its mass properties) in
/// state `at`, under gravity `g` (m/s^2), J.
fn energy(rb: &RigidBody, at: BodyState, g: [f64; 3]) -> (f64, f64) {
    let m = rb.mass();
    let (v, w) = (convert::to_v3(at.linvel), convert::to_v3(at.angvel));
    let kinetic = 0.5 * m * v.norm_squared() + 0.5 * w.dot(&(inertia_at(rb, at.rotation) * w));
    (kinetic, -m * V3::from(g).dot(&convert::to_v3(at.com)))
}

/// World-frame inertia about the centre of mass of a rapier body, kg m^2.
fn world_inertia(rb: &RigidBody) -> Matrix3<f64> {
    inertia_at(rb, rb.position().rotation)
}

/// The same with the body turned to `rotation`, kg m^2.
fn inertia_at(rb: &RigidBody, rotation: rapier3d::math::Rotation) -> Matrix3<f64> {
    let local = convert::to_matrix3(&rb.mass_properties().local_mprops.reconstruct_inertia_matrix());
    let r = convert::to_unit_quaternion(rotation).to_rotation_matrix().into_inner();
    r * local * r.transpose()
}

/// A fragment density must be finite and positive (kg/m^3).
fn check_density(density: f64) -> Result<(), RigidError> {
    if density.is_finite() && density > 0.0 {
        Ok(())
    } else {
        Err(RigidError::Params(format!("density = {density} kg/m^3: must be finite and positive")))
    }
}

/// Velocities of a rigid body of mass properties `solid` that carry the
/// momentum and angular momentum of the fragment's points: v = p / M and
/// I w = L_c + (c_points - c_solid) x p.
fn conserving_velocities(f: &Fragment, solid: &crate::fragments::MassProperties) -> (V3, V3) {
    let m = &f.motion;
    let v = m.momentum / solid.mass;
    let l = m.angular_momentum + (m.com - solid.com).cross(&m.momentum);
    let (q, principal) = shapes::principal_axes(&solid.inertia);
    let local = q.inverse_transform_vector(&l);
    let inv = principal.map(|i| if i > 0.0 { 1.0 / i } else { 0.0 });
    let w = q.transform_vector(&local.component_mul(&inv));
    (v, w)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::TriMesh;

    /// A broken object's decomposition goes, moved by the fragment's fitted
    /// pose, to a fragment holding at least `inherit_decomposition` of its
    /// mass: the same shape, placed where the fragment is, covering it; a
    /// lighter remainder, or a body whose collider is a hull, gets its own.
    /// A bad density leaves the body in place.
    #[test]
    fn a_remainder_keeps_its_objects_decomposition() {
        let density = 2300.0;
        let moved = Isometry3::new(Vector3::new(0.1, -0.2, 0.05), Vector3::new(0.1, 0.2, 0.3));
        let run = |share: f64, shape: TriMesh| {
            let mut world = RigidWorld::new(&RigidParams::default()).unwrap();
            let body = world.add_object(7, &shape, density, true).unwrap();
            let parent_kind = world.collider_kind(body).unwrap();
            let (parent_shape, parent_pose) = world.collider(body).unwrap();
            let mass = world.mass_properties(body).unwrap().0;
            assert!(world.break_body(body, &[], f64::NAN).is_err());
            assert!(world.collider_kind(body).is_some(), "a bad density leaves the body");
            let mut surface = shape.clone();
            surface.transform(&moved);
            let mut f = bench::resting_fragment(0, surface.clone(), density).unwrap();
            f.pose = moved;
            f.mass = share * mass;
            let rep = world.break_body(body, &[f], density).unwrap();
            assert_eq!(world.origin(rep.bodies[0].unwrap()), Some((7, Some(0))));
            assert!(world.collider_kind(body).is_none(), "the broken body is gone");
            let id = rep.bodies[0].unwrap();
            let (shape_now, pose_now) = world.collider(id).unwrap();
            for p in &surface.positions {
                let d = shape_now.distance_to_point(&pose_now, convert::point(p), true);
                assert!(d < 1e-9, "vertex {p} is {d} m outside the collider");
            }
            let same = std::sync::Arc::ptr_eq(&shape_now.0, &parent_shape.0);
            let placed =
                convert::to_isometry(&pose_now) * (moved * convert::to_isometry(&parent_pose)).inverse();
            (parent_kind, world.collider_kind(id).unwrap(), rep.inherited == Some(id), same, placed)
        };
        // 15 x 15 cm: its hull 40% larger.
        let l_prism = || shapes::l_prism(3.0, 0.3);
        let (parent, kind, inherited, same, placed) = run(1.0, l_prism());
        assert!(matches!(parent, ColliderKind::Decomposition { .. }), "{parent:?}");
        assert!(inherited && same && kind == parent);
        assert!(placed.translation.vector.norm() < 1e-12 && placed.rotation.angle() < 1e-12, "{placed}");
        let (_, _, inherited, same, _) = run(0.9, l_prism());
        assert!(!inherited && !same, "90% of the mass: a decomposition of its own");
        let mut cube = crate::mesh::primitives::cuboid([0.1; 3], &Default::default()).unwrap();
        cube.transform(&Isometry3::translation(0.0, 0.0, 0.3));
        let (parent, kind, inherited, _, _) = run(1.0, cube);
        assert_eq!((parent, kind, inherited), (ColliderKind::Hull, ColliderKind::Hull, false));
    }

    /// A plate whose underside is many facets within half a degree of each
    /// other (as a chip of a tile is: the shell's surface at the moment it
    /// broke off), set down on a table top at rest: it settles without
    /// sinking into the top. Stock parry 0.31.1 built its contact polygon
    /// from the best-aligned facet anywhere and that facet's first four
    /// corners, so the plate rocked on one corner and sank
    /// (vendor/README.md).
    #[test]
    fn a_plate_of_nearly_coplanar_facets_rests_on_a_table_without_sinking() {
        use rapier3d::{math::Vector, parry::transformation::convex_hull};
        let mut rng = crate::geom::testing::XorShift(0x9e37_79b9_7f4a_7c15);
        // 9 x 6 cm, 4 mm thick; underside a 7 x 5 grid, up to 0.3 mm high.
        let (lx, ly, t) = (0.09, 0.06, 0.004);
        let mut pts = vec![];
        for i in 0..7 {
            for j in 0..5 {
                let (x, y) = (lx * (i as f64 / 6.0 - 0.5), ly * (j as f64 / 4.0 - 0.5));
                pts.push(Vector::new(x, y, 3e-4 * rng.unit()));
                pts.push(Vector::new(x, y, t));
            }
        }
        let (v, tris) = convex_hull(&pts);
        let lowest = v.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        // The table's top at z = 0.75 m; the plate 0.1 mm above it.
        let lift = 0.75 + 1e-4 - lowest;
        let surface = TriMesh {
            positions: v.iter().map(|p| P3::new(p.x + 0.02, p.y - 0.01, p.z + lift)).collect(),
            triangles: tris,
            colors: vec![],
        };
        let params = RigidParams { ground_height: None, ..Default::default() };
        let mut world = RigidWorld::new(&params).unwrap();
        let top = Isometry3::translation(0.0, 0.0, 0.73);
        world.add_static_primitive("table", &top, &StaticShape::Box { size: [0.6, 0.6, 0.04] }).unwrap();
        let f = bench::resting_fragment(0, surface.clone(), 2300.0).unwrap();
        let id = world.add_fragments(0, &[f], 2300.0).unwrap().bodies[0].unwrap();
        let mut deepest: f64 = 0.0;
        for _ in 0..480 {
            world.step();
            let placed = world.pose(id).unwrap();
            let z = surface.positions.iter().map(|p| (placed * p).z).fold(f64::INFINITY, f64::min);
            deepest = deepest.max(0.75 - z);
        }
        // rapier's allowed penetration is 0.5 mm at the default length unit.
        assert!(deepest < 6e-4, "the plate went {:.2} mm into the table top", deepest * 1e3);
        assert!(world.is_sleeping(id), "the plate must come to rest");
    }

    /// The vendored support polygon on a face of more corners than its
    /// stack buffers hold (96, so they spill to the heap): four corners of
    /// that face, spanning it, and the one nearest the hint among them when
    /// the hint lies at the rim.
    #[test]
    fn a_support_polygon_of_many_corners_spans_the_face() {
        use rapier3d::math::Vector;
        use rapier3d::parry::shape::{ConvexPolyhedron, PolygonalFeature, PolygonalFeatureMap};
        let n = 96;
        let mut pts = vec![];
        for i in 0..n {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            let (x, y) = (0.05 * a.cos(), 0.05 * a.sin());
            pts.push(Vector::new(x, y, 0.0));
            pts.push(Vector::new(x, y, 0.01));
        }
        let hull = ConvexPolyhedron::from_convex_hull(&pts).unwrap();
        for hint in [None, Some(Vector::new(0.0, -0.05, 0.0))] {
            let mut f = PolygonalFeature::default();
            match hint {
                None => hull.local_support_feature(Vector::new(0.0, 0.0, -1.0), &mut f),
                Some(h) => hull.local_support_feature_toward(Vector::new(0.0, 0.0, -1.0), h, &mut f),
            }
            assert_eq!(f.num_vertices, 4, "{hint:?}");
            let corners = &f.vertices[..4];
            assert!(corners.iter().all(|p| p.z == 0.0 && (p.x.hypot(p.y) - 0.05).abs() < 1e-12));
            // Spanning: the quadrilateral's area is most of the disc's
            // inscribed square's (2 r^2); with the hint at the rim, a short
            // rim edge there and the two corners farthest from it, more
            // than half of it.
            let area: f64 = (0..4)
                .map(|i| {
                    let (p, q) = (corners[i], corners[(i + 1) % 4]);
                    0.5 * (p.x * q.y - q.x * p.y)
                })
                .sum::<f64>()
                .abs();
            let least = if hint.is_some() { 0.5 } else { 0.9 };
            assert!(area > least * 2.0 * 0.05 * 0.05, "{hint:?}: area {area}");
            if let Some(h) = hint {
                // The side facing the hint is a rim edge at it.
                let nearest = corners.iter().map(|p| (*p - h).length()).fold(f64::INFINITY, f64::min);
                assert!(
                    nearest < 0.05 * std::f64::consts::TAU / n as f64,
                    "nearest corner {nearest} m from the hint"
                );
            }
        }
    }

    /// A ball rolling along the ground into a resting object: its spin
    /// splits the steps into collision substeps, and the impact is still
    /// reported with the whole impulse of the step, not only the last
    /// substep's (which is next to nothing once the two have come apart).
    #[test]
    fn a_rolling_ball_reports_its_impact_across_substeps() {
        let mut world = RigidWorld::new(&RigidParams::default()).unwrap();
        let mut cube = crate::mesh::primitives::cuboid([0.08; 3], &Default::default()).unwrap();
        cube.transform(&Isometry3::translation(0.2, 0.0, 0.04));
        let target = world.add_object(3, &cube, 500.0, true).unwrap();
        let r = 0.025;
        let ball = world.add_projectile(P3::new(0.0, 0.0, r), V3::new(2.5, 0.0, 0.0), 0.514, r).unwrap();
        // Rolling: w = v / r about +y.
        world.set_velocity(ball, V3::new(2.5, 0.0, 0.0), V3::new(0.0, 2.5 / r, 0.0));
        let (m, _, _) = world.mass_properties(target).unwrap();
        let (mut split, mut impulse, mut momentum) = (0, 0.0, 0.0f64);
        for _ in 0..120 {
            let rep = world.step();
            split = split.max(rep.substeps);
            impulse += rep.impacts.iter().filter(|i| i.body == target).map(|i| i.impulse).sum::<f64>();
            momentum = momentum.max(m * world.velocity(target).unwrap().0.norm());
        }
        assert!(split > 1, "a rolling ball's steps are split: {split}");
        // All the cube's momentum came from the ball (friction with the
        // ground only takes it away): the impacts carry at least nearly all.
        assert!(momentum > 0.1, "the ball must push the cube: {momentum} N*s");
        assert!(impulse >= 0.9 * momentum, "impacts {impulse} N*s, the cube's momentum {momentum} N*s");
    }
}
