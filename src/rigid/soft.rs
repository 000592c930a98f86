//! rapier3d 0.36's own soft bodies with tearing, run on a case that
//! shatter runs too (`shatter bench soft`, issue 10): one body, one impact,
//! a fixed simulated time, no gravity and no ground. The only other place
//! that knows rapier; glam stays in here.
//!
//! Mapping of the case onto rapier (measured and read from its source,
//! rapier3d-f64 0.36.1):
//! - a surface (`SoftBodyBuilder::trimesh`: edges, dihedral bending and
//!   shape matching) or a volume of tetrahedra (`::volumetric`, cells of
//!   `cell` m, the corotational cell model, which tears cells on their
//!   principal strain and reads E (Pa) and nu);
//! - the mass: density times area times thickness (surface) or times the
//!   cells' volume, spread evenly (`mass`: rapier's default is 1 kg per
//!   particle);
//! - edge stiffness: rapier takes a natural frequency (Hz) per constraint,
//!   not a modulus; the edges get c / (2 L), the first axial mode of an
//!   edge of length L (m) of the material (c = sqrt(E / rho));
//! - tearing at `tear_strain`; a tear that disconnects a body turns each
//!   extra piece into a new soft body, so fragments are the connected
//!   pieces of all bodies;
//! - the impact: every particle within `radius` of `point` gets the
//!   velocity `speed` along `dir` (an impulse m v each), as shatter's
//!   [`crate::springs::Impulse`] of the same total gives its points;
//! - `max_extra_substeps` 0, so the substep count is the one asked (rapier
//!   adds up to 4 on contact by default).
//!
//! Pitfalls (measured with a probe of the API, session 9): rapier checks
//! tearing once per step, not per substep, so its reference is more
//! substeps, not a smaller step; a tear that would split off a piece
//! smaller than `min_piece` (6 cells, 10 cloth triangles) waits; particle
//! rest positions (`initial_rest_position`) are relative to the rest centre
//! of mass, and pieces split off keep that offset.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use rapier3d::prelude::*;
use serde::Serialize;

use super::convert::{point, to_p3, vec};
use super::RigidError;
use crate::geom::{P3, V3};

/// How the body is modelled.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum SoftModel {
    /// The triangle surface, `thickness` m thick for its mass.
    Surface {
        /// Thickness for the mass, m.
        thickness: f64,
    },
    /// Tetrahedra filling the closed surface, cells of `cell` m.
    Volume {
        /// Cell size of the tetrahedralisation, m.
        cell: f64,
    },
}

/// One case.
#[derive(Debug, Clone)]
pub struct SoftCase {
    /// Surface vertices, m.
    pub positions: Vec<P3>,
    /// Triangles.
    pub triangles: Vec<[u32; 3]>,
    /// Surface or volume.
    pub model: SoftModel,
    /// Young's modulus (Pa), Poisson's ratio, density (kg/m^3).
    pub material: (f64, f64, f64),
    /// Strain at which an element tears, unitless.
    pub tear_strain: f64,
    /// Time step, s.
    pub dt: f64,
    /// Substeps per step.
    pub substeps: usize,
    /// Simulated time, s.
    pub time: f64,
    /// Impact point, m.
    pub point: P3,
    /// Impact direction (unit).
    pub dir: V3,
    /// Particles within this of the point are hit, m.
    pub radius: f64,
    /// Velocity given to them, m/s.
    pub speed: f64,
}

/// What a run did.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SoftRun {
    /// Particles at the start.
    pub particles: usize,
    /// Elements at the start (cells, else surface triangles).
    pub elements: usize,
    /// Total mass, kg.
    pub mass: f64,
    /// Particles the impact reached.
    pub hit_particles: usize,
    /// Steps simulated.
    pub steps: usize,
    /// Wall time of the steps, s.
    pub wall_s: f64,
    /// Steps per wall second.
    pub steps_per_s: f64,
    /// Tear events (one per torn body per step).
    pub tear_events: usize,
    /// Connected pieces at the end.
    pub fragments: usize,
    /// Largest distance of a particle from its rest position at the end, m.
    pub max_displacement: f64,
    /// Particles with a non-finite position at the end.
    pub non_finite: usize,
}

#[derive(Default)]
struct Tears(AtomicUsize);

impl EventHandler for Tears {
    fn handle_collision_event(
        &self,
        _: &RigidBodySet,
        _: &ColliderSet,
        _: CollisionEvent,
        _: Option<&ContactPair>,
    ) {
    }
    fn handle_contact_force_event(
        &self,
        _: Real,
        _: &RigidBodySet,
        _: &ColliderSet,
        _: &ContactPair,
        _: Real,
    ) {
    }
    fn handle_soft_body_tear_event(&self, _: &SoftBodySet, _: &SoftBodyTearEvent) {
        self.0.fetch_add(1, Ordering::Relaxed);
    }
}

fn mean_edge(p: &[P3], tris: &[[u32; 3]]) -> f64 {
    let s: f64 = tris
        .iter()
        .flat_map(|t| (0..3).map(move |k| (p[t[k] as usize] - p[t[(k + 1) % 3] as usize]).norm()))
        .sum();
    s / (3 * tris.len()).max(1) as f64
}

/// Runs `case` with rapier's soft bodies.
pub fn run(case: &SoftCase) -> Result<SoftRun, RigidError> {
    let bad = |m: String| RigidError::Params(m);
    let (e, nu, rho) = case.material;
    if !(e > 0.0 && rho > 0.0 && case.dt > 0.0 && case.time >= 0.0 && case.substeps > 0) {
        return Err(bad(format!(
            "soft case: E {e} Pa, rho {rho} kg/m^3, dt {} s, substeps {}",
            case.dt, case.substeps
        )));
    }
    let material = SoftBodyMaterial {
        young_modulus: e,
        poisson_ratio: nu,
        tear_strain: Some(case.tear_strain),
        edge_softness: SpringCoefficients::new(
            (e / rho).sqrt() / (2.0 * mean_edge(&case.positions, &case.triangles)),
            1.0,
        ),
        ..Default::default()
    };
    let verts: Vec<Vector> = case.positions.iter().map(point).collect();
    let (builder, mass) = match case.model {
        SoftModel::Surface { thickness } => {
            let area: f64 = case
                .triangles
                .iter()
                .map(|t| {
                    let [a, b, c] = t.map(|i| case.positions[i as usize]);
                    0.5 * (b - a).cross(&(c - a)).norm()
                })
                .sum();
            let b = SoftBodyBuilder::trimesh(verts, case.triangles.clone())
                .ok_or_else(|| bad("rapier refused the surface (trimesh)".into()))?;
            (b, rho * area * thickness)
        }
        SoftModel::Volume { cell } => {
            let b = SoftBodyBuilder::volumetric(&verts, &case.triangles, cell).ok_or_else(|| {
                bad("rapier could not fill the surface with tetrahedra (open mesh?)".into())
            })?;
            let vol: f64 = b
                .cells
                .iter()
                .map(|c| {
                    let [a, p, q, r] = c.map(|i| b.positions[i as usize]);
                    ((p - a).cross(q - a).dot(r - a) / 6.0).abs()
                })
                .sum();
            (b.cell_model(SoftBodyCellModel::Corotational), rho * vol)
        }
    };
    let builder = builder.material(material).mass(mass);
    let mut bodies = RigidBodySet::new();
    let mut colliders = ColliderSet::new();
    let mut soft = SoftBodySet::new();
    let mut islands = IslandManager::new();
    let mut broad_phase = BroadPhaseBvh::new();
    let mut narrow_phase = NarrowPhase::new();
    let mut impulse_joints = ImpulseJointSet::new();
    let mut multibody_joints = MultibodyJointSet::new();
    let mut ccd = CCDSolver::new();
    let mut pipeline = PhysicsPipeline::new();
    let mut params =
        IntegrationParameters { dt: case.dt, num_solver_iterations: case.substeps, ..Default::default() };
    params.soft_bodies.max_extra_substeps = 0;
    let tears = Tears::default();
    let handle = soft.insert(builder, &mut bodies, &mut colliders);
    let mut run = SoftRun { mass, ..Default::default() };
    let rest_offset = {
        let sb = &soft[handle];
        run.particles = sb.num_particles();
        run.elements = if sb.cells().is_empty() { sb.boundary().len() } else { sb.cells().len() };
        sb.particles()[0].position() - sb.particles()[0].initial_rest_position()
    };
    {
        let sb = &mut soft[handle];
        let (p0, dir) = (point(&case.point), vec(&case.dir));
        for i in 0..sb.num_particles() {
            let p = sb.particles()[i];
            if (p.position() - p0).length() <= case.radius {
                sb.apply_particle_impulse(i, dir * (case.speed * p.mass()), true);
                run.hit_particles += 1;
            }
        }
    }
    let steps = (case.time / case.dt).round() as usize;
    let t0 = Instant::now();
    for _ in 0..steps {
        pipeline.step(
            Vector::ZERO,
            &params,
            &mut islands,
            &mut broad_phase,
            &mut narrow_phase,
            &mut bodies,
            &mut colliders,
            &mut impulse_joints,
            &mut multibody_joints,
            &mut soft,
            &mut ccd,
            &(),
            &tears,
        );
    }
    run.wall_s = t0.elapsed().as_secs_f64();
    run.steps = steps;
    run.steps_per_s = if run.wall_s > 0.0 { steps as f64 / run.wall_s } else { 0.0 };
    run.tear_events = tears.0.load(Ordering::Relaxed);
    for (_, sb) in soft.iter() {
        run.fragments += sb.connected_pieces().len();
        for p in sb.particles() {
            let d = (to_p3(p.position()) - to_p3(p.initial_rest_position() + rest_offset)).norm();
            if d.is_finite() {
                run.max_displacement = run.max_displacement.max(d);
            } else {
                run.non_finite += 1;
            }
        }
    }
    Ok(run)
}
