//! A scene of breakable objects: the hand-over between the rigid-body
//! stage and the spring/fracture stages (paper 4.3, issue 6).
//!
//! Entry point: [`World::from_scene`], then [`World::step`] (one rigid
//! step) and [`World::impact`] (an impulse from outside: a script, a ROS
//! message). Every intact breakable object is one rigid body, with no
//! springs simulated; the fixed links are static colliders. When an object
//! is hit (by a contact whose solver impulse exceeds
//! [`WorldParams::min_impulse`], or from outside), its thick shell and
//! spring model are built at its current pose and velocity, the impulse is
//! applied to the springs, the spring and fracture stages run for
//! [`WorldParams::window`] seconds of simulated time, and, if it broke, its
//! fragments replace it in the rigid world (momentum of the spring points
//! kept exactly). An object that does not break stays one rigid body.
//! Thick shells (the intact body's at load, the springs' at the first hit)
//! come from the [`ShellStore`] given to [`World::with_store`] when it has
//! them (the on-disk cache, [`crate::cache`]), else they are built and
//! given to it; the results are the same bit for bit. No I/O of its own.

use std::{sync::Arc, time::Instant};

use nalgebra::Isometry3;

use serde::{Deserialize, Serialize};

use crate::{
    config::{Config, Material},
    geom::{P3, V3},
    mesh::TriMesh,
    pipeline::{Breakable, NoStore, Resolution, Setup, ShellStore, StageTimes},
    rigid::{BodyId, Other, RigidParams, RigidWorld, StaticShape},
    scene::{Geometry, Link, Scene},
    shell::ShellParams,
    springs::{Impulse, Loads, Obstacle},
    Error,
};

/// Adds static link `l` to `rigid`: its URDF primitives as rapier
/// primitives (exact and cheap, with a solid inside), its mesh visuals as one
/// fixed triangle mesh, cleaned but never subdivided (the fracture
/// resolution is for breakable objects only).
fn add_static_link(rigid: &mut RigidWorld, l: &Link, config: &Config) -> Result<(), Error> {
    let mut triangles = Vec::new();
    for v in &l.visuals {
        let shape = match v.geometry {
            Geometry::Box { size } => StaticShape::Box { size },
            Geometry::Sphere { radius } => StaticShape::Sphere { radius },
            Geometry::Cylinder { radius, length } => StaticShape::Cylinder { radius, length },
            Geometry::Capsule { radius, length } => StaticShape::Capsule { radius, length },
            Geometry::Mesh { .. } => {
                triangles.extend_from_slice(&l.mesh.triangles[v.triangles.clone()]);
                continue;
            }
        };
        rigid.add_static_primitive(&l.name, &(l.world_pose * v.origin), &shape)?;
    }
    if !triangles.is_empty() {
        let raw = TriMesh { positions: l.mesh.positions.clone(), triangles, colors: vec![] };
        let (mut mesh, _) = crate::mesh::clean(&format!("link '{}'", l.name), &raw, &config.mesh.clean)?;
        mesh.transform(&l.world_pose);
        rigid.add_static_mesh(&l.name, &mesh)?;
    }
    Ok(())
}

/// Parameters of a [`World`] (config struct).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldParams {
    /// Rigid-body parameters (time step, gravity, ground, sleeping, debris).
    pub rigid: RigidParams,
    /// Preparation and fracture of an object once hit (the thickness comes
    /// from each object).
    pub setup: Setup,
    /// Contact impulses below this hand nothing to the fracture stage, N*s.
    pub min_impulse: f64,
    /// An object that survived a hit is simulated again only for a contact
    /// impulse at least this fraction of the largest it survived (a
    /// resting or sliding object's small contacts cost nothing), unitless.
    pub rehit_fraction: f64,
    /// An impact from outside whose estimated peak stress is below this
    /// fraction of the material's tensile strength moves the body rigidly
    /// and builds no springs (see [`World::impact_spread`]), unitless.
    pub rigid_stress_fraction: f64,
    /// Longest simulated time of spring dynamics after a hit, s.
    pub window: f64,
    /// The window ends early once this many elastic wave transits of the
    /// object (bounding-box diagonal / sqrt(E / rho)) have passed since
    /// both the end of the load and the last vertex split, unitless
    /// (infinity: always the whole window).
    pub quiet_transits: f64,
    /// The window may end with this many fracture passes that split (a
    /// lone vertex split or one crack's extensions each) in its last
    /// `quiet_transits`, count (0: none, a strict quiet).
    pub quiet_events: usize,
    /// Contact patch an impulse is spread over, m (external impacts with
    /// radius 0 use it too).
    pub contact_radius: f64,
    /// Contact time a contact impulse is spread over, s.
    pub contact_time: f64,
    /// Projectiles are removed this long after launch, s.
    pub projectile_lifetime: f64,
}

/// Static surfaces within this distance of a hit object hold it during
/// the spring window, m.
const SUPPORT_MARGIN: f64 = 1e-3;
/// Coulomb friction of those surfaces on the shell's points, unitless.
const SUPPORT_FRICTION: f64 = 0.5;

impl Default for WorldParams {
    fn default() -> Self {
        WorldParams {
            rigid: RigidParams::default(),
            // Large-fragment fracture (4.2.2): cracks run on along their
            // plane, so a hit object falls apart into pieces within the
            // window. Fine and coarse cracks, which only the criterion
            // drives, grow slowly and rarely close a loop in 2 ms (the
            // bundled demo with coarse cracks: the vase and the glass
            // cracked and stayed whole, 256 s of spring time).
            setup: Setup {
                fracture: crate::fracture::FractureParams {
                    mode: crate::fracture::Mode::Large,
                    ..Default::default()
                },
                ..Setup::default()
            },
            min_impulse: 1e-2,
            rehit_fraction: 0.8,
            rigid_stress_fraction: 0.1,
            window: 2e-3,
            quiet_transits: 5.0,
            quiet_events: 0,
            contact_radius: 0.01,
            contact_time: 1e-4,
            projectile_lifetime: 5.0,
        }
    }
}

/// What became of an object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum State {
    /// One rigid body, never hit hard enough to be simulated.
    Intact,
    /// Hit, simulated, did not break: one rigid body again.
    Survived,
    /// Broken into fragments.
    Broken,
}

/// One hit that was simulated.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Hit {
    /// Simulated time, s.
    pub time: f64,
    /// Impulse, N*s (world frame).
    pub impulse: [f64; 3],
    /// Where, m (world frame).
    pub point: [f64; 3],
    /// From a contact (`true`) or from outside.
    pub contact: bool,
    /// What it hit, for a contact (a link or object name).
    pub against: Option<String>,
    /// Whether it broke the object.
    pub broke: bool,
    /// Taken by the rigid body alone (an impact far too weak to crack:
    /// no springs were built).
    pub rigid: bool,
    /// Estimated peak stress of an impact from outside, Pa (0 for contacts;
    /// see [`impact_stress`]).
    pub stress: f64,
    /// Fragments that became bodies.
    pub fragments: usize,
    /// Vertex splits.
    pub splits: usize,
    /// Elastic energy released by the cracks of this hit, J (see
    /// `FractureStats::released_energy`).
    pub energy: f64,
    /// Mass of all fragments, kg (equals the object's mass).
    pub fragment_mass: f64,
    /// Mass the debris budget removed, kg.
    pub removed_mass: f64,
    /// Largest fragment's mass, kg.
    pub largest: f64,
    /// Wall time per stage, s.
    pub times: StageTimes,
    /// Wall time of the whole hand-over, s.
    pub wall_s: f64,
    /// Simulated time of spring dynamics this hit ran, s (the window, or
    /// less when it ended quiet).
    pub window_s: f64,
    /// Spring layers of the object (see `springs::choose_layers`).
    pub layers: Option<crate::springs::Layers>,
    /// Static surfaces (planes) that held the object during the window.
    pub supports: usize,
    /// Whether the largest fragment kept the object's convex decomposition
    /// (`rigid.inherit_decomposition`) instead of getting one of its own.
    pub inherited: bool,
}

/// A conservative estimate of the peak stress an impulse `j` (N*s) spread
/// over `duration` (s) and a patch of radius `radius` (m) makes in a shell
/// `thickness` (m) thick of `material`, Pa: the peak force F = j / tau,
/// tau = max(duration, radius / c) (c = sqrt(E / rho), the time a wave needs
/// to cross the patch), as contact pressure F / (pi r^2) or as the bending
/// stress of a plate under a point load, ~F / t^2, whichever is larger.
/// It overestimates (a plate's bending stress is 3 (1 + nu) F / (2 pi t^2)
/// times a logarithm of order one): what it calls harmless is.
pub fn impact_stress(j: f64, duration: f64, radius: f64, thickness: f64, material: &Material) -> f64 {
    let c = (material.youngs_modulus / material.density).sqrt();
    let r = radius.max(1e-4);
    let tau = duration.max(r / c);
    let f = j / tau;
    (f / (std::f64::consts::PI * r * r)).max(f / (thickness * thickness).max(1e-12))
}

/// A breakable object of the scene.
#[derive(Debug, Clone)]
pub struct Object {
    /// Link name.
    pub name: String,
    /// Material.
    pub material: Material,
    /// Shell thickness, m.
    pub thickness: f64,
    /// Closed surface in the world frame at the start, m.
    pub mesh: TriMesh,
    /// Pose of its link frame in the world frame at the start (m, unit
    /// quaternion); the body's displacement ([`RigidWorld::pose`]) moves it.
    pub link_pose: Isometry3<f64>,
    /// Its rigid body while intact.
    pub body: Option<BodyId>,
    /// Its fragments once broken (the ones that became bodies).
    pub fragments: Vec<Piece>,
    /// What became of it.
    pub state: State,
    /// Hits that were simulated (springs built).
    pub hits: Vec<Hit>,
    /// Impacts taken rigidly (too weak to crack): how many, and the largest
    /// (a flood of gentle pushes costs no memory).
    pub rigid_impacts: u64,
    /// The largest impact taken rigidly (by impulse).
    pub largest_rigid: Option<Hit>,
    /// Mass of the intact object, kg.
    pub mass: f64,
    /// Statistics of its thick shell (built for the intact body, or taken
    /// from the shell store: `cached`).
    pub shell: crate::shell::ShellStats,
    /// After a hit it survived: its cracked shell and the body pose then
    /// (the cracks stay for the next hit).
    pub cracked: Option<(Box<Breakable>, nalgebra::Isometry3<f64>)>,
}

/// A fragment that became a rigid body.
#[derive(Debug, Clone)]
pub struct Piece {
    /// Fragment id within its object (stable for the object's lifetime).
    pub id: u32,
    /// Its body.
    pub body: BodyId,
    /// Its body frame when it was created: origin at the centre of mass,
    /// axes the fragment's best-fit rotation (m, unit quaternion, world).
    pub frame: Isometry3<f64>,
    /// Closed surface in that body frame, m.
    pub surface: TriMesh,
    /// Mass, kg.
    pub mass: f64,
    /// Simulated time it was created, s.
    pub created: f64,
}

/// A projectile in flight (a rigid ball, [`World::launch`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projectile {
    /// Number of the projectile (launch order, from 0).
    pub id: u32,
    /// Its body.
    pub body: BodyId,
    /// Mass, kg.
    pub mass: f64,
    /// Radius, m.
    pub radius: f64,
    /// Simulated launch time, s.
    pub launched: f64,
}

/// What one [`World::step`] did.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct WorldStep {
    /// Simulated time after the step, s.
    pub time: f64,
    /// Objects hit hard enough to be simulated this step (indices), and
    /// what the hand-over did, in object order.
    pub hits: Vec<(usize, Hit)>,
    /// Wall time of the rigid step, s.
    pub rigid_s: f64,
    /// Wall time of the hand-overs, s.
    pub fracture_s: f64,
}

/// How an impulse is spread: over a time (s) and a patch radius (m).
#[derive(Debug, Clone, Copy)]
struct Spread {
    duration: f64,
    radius: f64,
}

/// The strongest contact of an object in a step: impulse (N*s), point (m),
/// impulse vector (N*s), what it hit.
type Strongest = (f64, P3, V3, Option<String>);

/// The scene: a rigid world and the breakable objects in it.
pub struct World {
    /// Parameters.
    pub params: WorldParams,
    /// The rigid world.
    pub rigid: RigidWorld,
    /// Breakable objects, in URDF order.
    pub objects: Vec<Object>,
    /// Projectiles in flight, in launch order.
    pub projectiles: Vec<Projectile>,
    launched: u32,
    shells: Arc<dyn ShellStore>,
    /// Raised to abandon a running spring window ([`World::set_interrupt`]).
    interrupt: Option<Arc<std::sync::atomic::AtomicBool>>,
}

impl World {
    /// The rigid world of `scene`: fixed links as static colliders (their
    /// cleaned visual meshes), breakable links as one dynamic body each.
    /// Every thick shell is built (no store).
    pub fn from_scene(scene: &Scene, config: &Config, params: &WorldParams) -> Result<World, Error> {
        Self::with_store(scene, config, params, Arc::new(NoStore))
    }

    /// As [`World::from_scene`], with thick shells taken from `shells`
    /// when it has them and given to it when built (at load and at hits).
    pub fn with_store(
        scene: &Scene,
        config: &Config,
        params: &WorldParams,
        shells: Arc<dyn ShellStore>,
    ) -> Result<World, Error> {
        let mut rigid = RigidWorld::new(&params.rigid)?;
        let mut objects = vec![];
        for l in &scene.links {
            if l.mesh.triangles.is_empty() {
                continue;
            }
            let Some(b) = &l.breakable else {
                add_static_link(&mut rigid, l, config)?;
                continue;
            };
            let mut mesh = crate::mesh::prepare(&format!("link '{}'", l.name), &l.mesh, &config.mesh)?.mesh;
            mesh.transform(&l.world_pose);
            let material = config.materials.get(&b.material, &format!("link '{}'", l.name))?.clone();
            let index = objects.len() as u32;
            // The intact body is the thick shell as a solid (S, S'
            // and the rim), so its mass is the springs' mass.
            let sh = crate::pipeline::thick_shell(
                &mesh,
                Resolution::Input,
                &ShellParams { thickness: b.thickness, ..Default::default() },
                &*shells,
            )?
            .shell;
            let solid = crate::fragments::closed_shell(&sh);
            let body = rigid.add_object(index, &solid, material.density, true)?;
            let mass = rigid.mass_properties(body).map(|m| m.0).unwrap_or(0.0);
            objects.push(Object {
                name: l.name.clone(),
                material,
                thickness: b.thickness,
                mesh,
                link_pose: l.world_pose,
                body: Some(body),
                fragments: vec![],
                state: State::Intact,
                hits: vec![],
                rigid_impacts: 0,
                largest_rigid: None,
                mass,
                shell: sh.stats.clone(),
                cracked: None,
            });
        }
        Ok(World {
            params: params.clone(),
            rigid,
            objects,
            projectiles: vec![],
            launched: 0,
            shells,
            interrupt: None,
        })
    }

    /// A flag that, once raised (by another thread: a signal handler),
    /// makes a running hit's spring window stop at its next substep. The
    /// hit then fails with [`Error::Interrupted`] and leaves its object
    /// intact, without the hit's impulse (a contact keeps what the rigid
    /// solver gave it; a surviving object's earlier cracks are dropped).
    /// `None`: windows always run to their end.
    pub fn set_interrupt(&mut self, flag: Option<Arc<std::sync::atomic::AtomicBool>>) {
        self.interrupt = flag;
    }

    /// The index of the object named `name`.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.objects.iter().position(|o| o.name == name)
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.rigid.time()
    }

    /// One rigid step; hard contacts of intact objects are handed to the
    /// fracture stage.
    pub fn step(&mut self) -> Result<WorldStep, Error> {
        let t0 = Instant::now();
        let rep = self.rigid.step();
        let mut out = WorldStep { time: rep.time, rigid_s: t0.elapsed().as_secs_f64(), ..Default::default() };
        // The strongest contact impulse per intact object this step.
        let mut best: Vec<Option<Strongest>> = vec![None; self.objects.len()];
        for imp in &rep.impacts {
            let Some(i) = self.objects.iter().position(|o| o.body == Some(imp.body)) else { continue };
            let against = match imp.other {
                Other::Static(s) => self.rigid.static_name(s).map(str::to_string),
                Other::Body(b) => self
                    .objects
                    .iter()
                    .find(|o| o.body == Some(b) || o.fragments.iter().any(|p| p.body == b))
                    .map(|o| o.name.clone())
                    .or_else(|| {
                        self.projectiles.iter().find(|p| p.body == b).map(|p| format!("projectile {}", p.id))
                    }),
            };
            let survived = self.objects[i]
                .hits
                .iter()
                .filter(|h| !h.broke)
                .map(|h| (h.impulse[0].powi(2) + h.impulse[1].powi(2) + h.impulse[2].powi(2)).sqrt())
                .fold(0.0, f64::max);
            if imp.impulse < self.params.min_impulse.max(self.params.rehit_fraction * survived) {
                continue;
            }
            if best[i].as_ref().is_none_or(|b| imp.impulse > b.0) {
                best[i] = Some((imp.impulse, imp.point, imp.normal * imp.impulse, against));
            }
        }
        let t1 = Instant::now();
        for (i, b) in best.into_iter().enumerate() {
            let Some((_, point, j, against)) = b else { continue };
            let spread = Spread { duration: self.params.contact_time, radius: self.params.contact_radius };
            let hit = self.hand_over(i, point, j, spread, true, against)?;
            out.hits.push((i, hit));
        }
        out.fracture_s = t1.elapsed().as_secs_f64();
        self.retire_projectiles();
        Ok(out)
    }

    /// Launches a projectile: a rigid ball of mass `mass` (kg) and radius
    /// `radius` (m) centred at `center` (m, world) with velocity `velocity`
    /// (m/s). Its contacts with intact objects are hits like any other; it
    /// is removed [`WorldParams::projectile_lifetime`] seconds after launch.
    pub fn launch(&mut self, center: P3, velocity: V3, mass: f64, radius: f64) -> Result<Projectile, Error> {
        let body = self.rigid.add_projectile(center, velocity, mass, radius)?;
        let p = Projectile { id: self.launched, body, mass, radius, launched: self.time() };
        self.launched += 1;
        self.projectiles.push(p);
        Ok(p)
    }

    /// Removes projectiles older than their lifetime.
    fn retire_projectiles(&mut self) {
        let (t, life) = (self.time(), self.params.projectile_lifetime);
        let rigid = &mut self.rigid;
        self.projectiles.retain(|p| {
            let keep = t - p.launched < life;
            if !keep {
                rigid.remove(p.body);
            }
            keep
        });
    }

    /// Total kinetic energy of every body (objects, fragments, projectiles), J.
    pub fn kinetic_energy(&self) -> f64 {
        self.rigid.kinetic_energy()
    }

    /// Fragments that are rigid bodies, over all objects (count).
    pub fn fragment_count(&self) -> usize {
        self.objects.iter().map(|o| o.fragments.len()).sum()
    }

    /// An impulse `impulse` (N*s) from outside at `point` (m, world) on
    /// object `object`: simulated at once. `None` if the object is already
    /// broken (its fragments are rigid bodies; re-breaking them is not
    /// simulated yet).
    pub fn impact(&mut self, object: usize, point: P3, impulse: V3) -> Result<Option<Hit>, Error> {
        self.impact_spread(object, point, impulse, 0.0, self.params.contact_radius)
    }

    /// [`World::impact`] spread over `duration` (s) and a patch of radius
    /// `radius` (m). The fracture window lasts at least `duration`.
    pub fn impact_spread(
        &mut self,
        object: usize,
        point: P3,
        impulse: V3,
        duration: f64,
        radius: f64,
    ) -> Result<Option<Hit>, Error> {
        if object >= self.objects.len() || self.objects[object].body.is_none() {
            return Ok(None);
        }
        let spread = Spread { duration, radius };
        let o = &self.objects[object];
        let stress = impact_stress(impulse.norm(), duration, radius, o.thickness, &o.material);
        if stress < self.params.rigid_stress_fraction * o.material.tensile_strength {
            return Ok(Some(self.rigid_impact(object, point, impulse, stress)));
        }
        self.hand_over(object, point, impulse, spread, false, None).map(Some)
    }

    /// An impact too weak to crack anything: the body takes it rigidly.
    fn rigid_impact(&mut self, i: usize, point: P3, j: V3, stress: f64) -> Hit {
        let t0 = Instant::now();
        let body = self.objects[i].body.expect("intact object has a body");
        self.rigid.apply_impulse(body, point, j);
        let o = &mut self.objects[i];
        if o.state == State::Intact {
            o.state = State::Survived;
        }
        let hit = Hit {
            time: self.rigid.time(),
            impulse: j.into(),
            point: point.into(),
            contact: false,
            against: None,
            broke: false,
            rigid: true,
            stress,
            fragments: 0,
            splits: 0,
            energy: 0.0,
            fragment_mass: 0.0,
            removed_mass: 0.0,
            largest: 0.0,
            times: StageTimes::default(),
            wall_s: t0.elapsed().as_secs_f64(),
            window_s: 0.0,
            layers: None,
            supports: 0,
            inherited: false,
        };
        o.rigid_impacts += 1;
        let n = |h: &Hit| V3::from(h.impulse).norm();
        if o.largest_rigid.as_ref().is_none_or(|l| n(&hit) > n(l)) {
            o.largest_rigid = Some(hit.clone());
        }
        hit
    }

    /// The resolution object `i` is meshed at: an automatic rule
    /// ([`Resolution::Auto`], [`Resolution::Edges`]) becomes the edge length
    /// it gives for the object's size in its own link frame, so that it does
    /// not depend on how the object is turned in the world (the world-frame
    /// box of the bundled tile, yawed by 0.3 rad, is 25% larger).
    pub fn resolution(&self, i: usize) -> Result<Resolution, Error> {
        let o = &self.objects[i];
        let r = self.params.setup.resolution;
        if !matches!(r, Resolution::Auto | Resolution::Edges(_)) {
            return Ok(r);
        }
        let mut own = o.mesh.clone();
        own.transform(&o.link_pose.inverse());
        Ok(r.target(own.aabb().diagonal(), o.thickness)?.map_or(r, Resolution::MaxEdge))
    }

    /// Object `i`'s shell, springs and fracture state as a hit builds them,
    /// with the object's start surface moved by `pose` (its body's
    /// displacement; identity: where it started). Its total mass is the
    /// mass its fragments share.
    pub fn breakable(&self, i: usize, pose: &Isometry3<f64>) -> Result<Breakable, Error> {
        let o = &self.objects[i];
        let mut mesh = o.mesh.clone();
        mesh.transform(pose);
        let mut setup = self.params.setup.clone();
        setup.shell = ShellParams { thickness: o.thickness, relative: false, ..setup.shell };
        setup.resolution = self.resolution(i)?;
        let mut b = Breakable::with_store(&mesh, &o.material, &setup, &*self.shells)?;
        // The springs' lumped masses (of the preprocessed mesh's shell) are
        // scaled to the intact body's exact mass, so fragments share exactly
        // what the object weighed (they differed by up to a few per cent on
        // thin closed boxes whose inner surfaces meet).
        let total = b.sim.model.total_mass();
        if o.mass > 0.0 && total > 0.0 {
            b.sim.model.scale_mass(o.mass / total);
            b.sim.topology_changed();
        }
        Ok(b)
    }

    /// Builds the object's shell and springs at its pose and velocity,
    /// applies `j` at `point`, runs the window, and swaps in the fragments.
    fn hand_over(
        &mut self,
        i: usize,
        point: P3,
        j: V3,
        spread: Spread,
        contact: bool,
        against: Option<String>,
    ) -> Result<Hit, Error> {
        let t0 = Instant::now();
        let body = self.objects[i].body.expect("intact object has a body");
        let pose = self.rigid.pose(body).unwrap_or_else(nalgebra::Isometry3::identity);
        let (mut v, mut w) = self.rigid.velocity(body).unwrap_or((V3::zeros(), V3::zeros()));
        let (mass, com, inertia) = self.rigid.mass_properties(body).unwrap_or((
            self.objects[i].mass,
            P3::origin(),
            nalgebra::Matrix3::zeros(),
        ));
        if contact {
            // The solver already applied the contact impulse to the body:
            // start the springs from the velocity before it, and let the
            // springs take the impulse (no double counting).
            v -= j / mass;
            if let Some(inv) = inertia.try_inverse() {
                w -= inv * (point - com).cross(&j);
            }
        }
        let material = self.objects[i].material.clone();
        // The shell is always built where the object started (so its mass and
        // tessellation do not depend on where it was hit), or kept cracked
        // from a hit it survived; then moved, relaxed, to the body's pose.
        let (mut b, then, fresh) = match self.objects[i].cracked.take() {
            Some((b, then)) => (*b, then, false),
            None => (self.breakable(i, &Isometry3::identity())?, Isometry3::identity(), true),
        };
        let delta = pose * then.inverse();
        for k in 0..b.sim.model.points {
            b.sim.state.x[k] = delta * b.sim.model.rest[k];
        }
        b.sim.model.rest.iter_mut().for_each(|p| *p = delta * *p);
        b.fracture.inner_rest.iter_mut().for_each(|p| *p = delta * *p);
        b.sim.topology_changed();
        for k in 0..b.sim.model.points {
            let r = b.sim.state.x[k] - com;
            b.sim.state.v[k] = v + w.cross(&r);
        }
        // The fixed scene it rests on or leans against holds it during the
        // window (a blow pushes it into the table, not through it). Each
        // surface becomes a plane moved back to the object's deepest point
        // if the rigid contact left some behind it: the springs start
        // unstrained.
        let obstacles = self
            .rigid
            .static_supports(body, SUPPORT_MARGIN)
            .into_iter()
            .map(|(p, n)| {
                let x = &b.sim.state.x;
                let deepest = x.iter().map(|q| (q - p).dot(&n)).fold(f64::INFINITY, f64::min);
                let p = if deepest < 0.0 { p + n * deepest } else { p };
                Obstacle::Plane {
                    point: p.into(),
                    normal: n.into(),
                    velocity: [0.0; 3],
                    restitution: 0.0,
                    friction: SUPPORT_FRICTION,
                }
            })
            .collect::<Vec<_>>();
        let supports = obstacles.len();
        let loads = Loads {
            obstacles,
            impulses: vec![Impulse {
                point: point.into(),
                impulse: j.into(),
                radius: spread.radius,
                start: b.sim.state.time,
                duration: spread.duration,
            }],
            ..Default::default()
        };
        // A fresh shell's preparation belongs to this hit.
        let times0 = if fresh { StageTimes::default() } else { b.times };
        let (splits0, energy0) = (b.fracture.stats.splits, b.fracture.stats.released_energy);
        let material_c = (material.youngs_modulus / material.density).sqrt();
        let quiet = self.params.quiet_transits * b.shell.outer.aabb().diagonal() / material_c;
        let start = b.sim.state.time;
        let window = b.advance_until_quiet(
            self.params.window.max(spread.duration),
            start + spread.duration,
            (if quiet.is_nan() { f64::INFINITY } else { quiet }, self.params.quiet_events),
            &loads,
            self.interrupt.as_deref(),
        )?;
        if window.interrupted {
            return Err(Error::Interrupted {
                object: self.objects[i].name.clone(),
                simulated_s: b.sim.state.time - start,
            });
        }
        let frags = b.fragments();
        let mut hit = Hit {
            time: self.rigid.time(),
            impulse: j.into(),
            point: point.into(),
            contact,
            against,
            broke: frags.len() > 1,
            rigid: false,
            stress: 0.0,
            fragments: 0,
            splits: b.fracture.stats.splits - splits0,
            energy: b.fracture.stats.released_energy - energy0,
            fragment_mass: frags.iter().map(|f| f.mass).sum(),
            removed_mass: 0.0,
            largest: frags.first().map(|f| f.mass).unwrap_or(0.0),
            times: b.times.since(&times0),
            wall_s: 0.0,
            window_s: window.quiet_at.unwrap_or(b.sim.state.time - start),
            layers: Some(b.layers),
            supports,
            inherited: false,
        };
        let density = material.density;
        if hit.broke {
            let rep = self.rigid.break_body(body, &frags, density)?;
            let now = self.rigid.time();
            let o = &mut self.objects[i];
            o.body = None;
            o.fragments = frags
                .iter()
                .zip(&rep.bodies)
                .filter_map(|(f, b)| {
                    let body = (*b)?;
                    let frame = Isometry3::from_parts(
                        nalgebra::Translation3::from(f.motion.com.coords),
                        f.pose.rotation,
                    );
                    let mut surface = f.surface.clone();
                    surface.positions.iter_mut().for_each(|p| *p = frame.inverse_transform_point(p));
                    Some(Piece { id: f.id, body, frame, surface, mass: f.mass, created: now })
                })
                .collect();
            o.state = State::Broken;
            hit.fragments = o.fragments.len();
            hit.removed_mass = rep.removed_mass;
            hit.inherited = rep.inherited.is_some();
        } else {
            // Unbroken: the body takes the impulse (external) or keeps the
            // velocity the solver gave it (contact), and sleeps springs-free.
            if !contact {
                self.rigid.apply_impulse(body, point, j);
            }
            self.objects[i].state = State::Survived;
            if b.fracture.stats.splits > 0 {
                self.objects[i].cracked = Some((Box::new(b), pose));
            }
        }
        hit.wall_s = t0.elapsed().as_secs_f64();
        self.objects[i].hits.push(hit.clone());
        Ok(hit)
    }

    /// What to draw of the objects now: each intact (or surviving) object
    /// in its URDF colour (its mesh's first triangle colour, else its
    /// material's), each fragment body in [`crate::render::fragment_color`]
    /// of the object's name and its fragment id; meshes in the world frame
    /// of their insertion, poses from the rigid world (m). Static scenery is
    /// not included (it is in the scene).
    pub fn drawables(&self) -> Vec<crate::render::Drawable<'_>> {
        use std::borrow::Cow;
        let mut out = vec![];
        for o in &self.objects {
            if let Some(pose) = o.body.and_then(|b| self.rigid.pose(b)) {
                let c = o.mesh.colors.first().copied().unwrap_or(o.material.color);
                out.push(crate::render::Drawable::new(o.name.clone(), Cow::Borrowed(&o.mesh), pose, c));
            }
            for f in &o.fragments {
                let Some(pose) = self.rigid.pose(f.body) else { continue };
                let c = crate::render::fragment_color(&o.name, f.id);
                out.push(crate::render::Drawable::new(
                    format!("{}/{}", o.name, f.id),
                    Cow::Borrowed(&f.surface),
                    pose * f.frame,
                    c,
                ));
            }
        }
        out
    }
}
