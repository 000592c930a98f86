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
//! Pure: no I/O.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::{
    config::{Config, Material},
    geom::{P3, V3},
    mesh::TriMesh,
    pipeline::{Breakable, Setup, StageTimes},
    rigid::{BodyId, Other, RigidParams, RigidWorld},
    scene::Scene,
    shell::ShellParams,
    springs::{Impulse, Loads},
    Error,
};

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
    /// Simulated time of spring dynamics after a hit, s.
    pub window: f64,
    /// Contact patch an impulse is spread over, m (external impacts with
    /// radius 0 use it too).
    pub contact_radius: f64,
    /// Contact time a contact impulse is spread over, s.
    pub contact_time: f64,
}

impl Default for WorldParams {
    fn default() -> Self {
        WorldParams {
            rigid: RigidParams::default(),
            setup: Setup::default(),
            min_impulse: 1e-2,
            rehit_fraction: 0.8,
            window: 2e-3,
            contact_radius: 0.01,
            contact_time: 1e-4,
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
    /// Fragments that became bodies.
    pub fragments: usize,
    /// Vertex splits.
    pub splits: usize,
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
    /// Its rigid body while intact.
    pub body: Option<BodyId>,
    /// Its fragments' bodies once broken.
    pub fragments: Vec<BodyId>,
    /// What became of it.
    pub state: State,
    /// Hits that were simulated.
    pub hits: Vec<Hit>,
    /// Mass of the intact object, kg.
    pub mass: f64,
    /// After a hit it survived: its cracked shell and the body pose then
    /// (the cracks stay for the next hit).
    pub cracked: Option<(Box<Breakable>, nalgebra::Isometry3<f64>)>,
    /// Once broken: each fragment body with its surface as it was added
    /// (world frame then, m; `RigidWorld::pose` places it now).
    pub surfaces: Vec<(BodyId, TriMesh)>,
}

/// What one [`World::step`] did.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct WorldStep {
    /// Simulated time after the step, s.
    pub time: f64,
    /// Objects hit hard enough to be simulated this step (indices).
    pub hit: Vec<usize>,
    /// Of them, broken.
    pub broken: Vec<usize>,
    /// Wall time of the rigid step, s.
    pub rigid_s: f64,
    /// Wall time of the hand-overs, s.
    pub fracture_s: f64,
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
}

impl World {
    /// The rigid world of `scene`: fixed links as static colliders (their
    /// cleaned visual meshes), breakable links as one dynamic body each.
    pub fn from_scene(scene: &Scene, config: &Config, params: &WorldParams) -> Result<World, Error> {
        let mut rigid = RigidWorld::new(&params.rigid)?;
        let mut objects = vec![];
        for l in &scene.links {
            if l.mesh.triangles.is_empty() {
                continue;
            }
            let mut mesh = crate::mesh::prepare(&format!("link '{}'", l.name), &l.mesh, &config.mesh)?.mesh;
            mesh.transform(&l.world_pose);
            match &l.breakable {
                None => {
                    rigid.add_static_mesh(&l.name, &mesh)?;
                }
                Some(b) => {
                    let material = config.materials.get(&b.material, &format!("link '{}'", l.name))?.clone();
                    let index = objects.len() as u32;
                    // The intact body is the thick shell as a solid (S, S'
                    // and the rim), so its mass is the springs' mass.
                    let sh = crate::shell::build(
                        &mesh,
                        &ShellParams { thickness: b.thickness, ..Default::default() },
                    )?;
                    let solid = crate::fragments::closed_shell(&sh);
                    let body = rigid.add_object(index, &solid, material.density, true)?;
                    let mass = rigid.mass_properties(body).map(|m| m.0).unwrap_or(0.0);
                    objects.push(Object {
                        name: l.name.clone(),
                        material,
                        thickness: b.thickness,
                        mesh,
                        body: Some(body),
                        fragments: vec![],
                        state: State::Intact,
                        hits: vec![],
                        mass,
                        cracked: None,
                        surfaces: vec![],
                    });
                }
            }
        }
        Ok(World { params: params.clone(), rigid, objects })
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
                let against = match imp.other {
                    Other::Static(s) => self.rigid.static_name(s).map(str::to_string),
                    Other::Body(b) => self.objects.iter().find(|o| o.body == Some(b)).map(|o| o.name.clone()),
                };
                best[i] = Some((imp.impulse, imp.point, imp.normal * imp.impulse, against));
            }
        }
        let t1 = Instant::now();
        for (i, b) in best.into_iter().enumerate() {
            let Some((_, point, j, against)) = b else { continue };
            out.hit.push(i);
            if self.hand_over(i, point, j, true, against)?.broke {
                out.broken.push(i);
            }
        }
        out.fracture_s = t1.elapsed().as_secs_f64();
        Ok(out)
    }

    /// An impulse `impulse` (N*s) from outside at `point` (m, world) on
    /// object `object`: simulated at once. `None` if the object is already
    /// broken (its fragments are rigid bodies; re-breaking them is not
    /// simulated yet).
    pub fn impact(&mut self, object: usize, point: P3, impulse: V3) -> Result<Option<Hit>, Error> {
        if object >= self.objects.len() || self.objects[object].body.is_none() {
            return Ok(None);
        }
        self.hand_over(object, point, impulse, false, None).map(Some)
    }

    /// Builds the object's shell and springs at its pose and velocity,
    /// applies `j` at `point`, runs the window, and swaps in the fragments.
    fn hand_over(
        &mut self,
        i: usize,
        point: P3,
        j: V3,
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
        let mut b = match self.objects[i].cracked.take() {
            // Cracked before: the same shell, relaxed, moved to the body's pose.
            Some((mut b, then)) => {
                let delta = pose * then.inverse();
                for k in 0..b.sim.model.points {
                    b.sim.state.x[k] = delta * b.sim.model.rest[k];
                }
                b.sim.model.rest.iter_mut().for_each(|p| *p = delta * *p);
                b.fracture.inner_rest.iter_mut().for_each(|p| *p = delta * *p);
                b.sim.topology_changed();
                *b
            }
            None => {
                let o = &self.objects[i];
                let mut mesh = o.mesh.clone();
                mesh.transform(&pose);
                let mut setup = self.params.setup.clone();
                setup.shell = ShellParams { thickness: o.thickness, relative: false, ..setup.shell };
                Breakable::new(&mesh, &material, &setup)?
            }
        };
        for k in 0..b.sim.model.points {
            let r = b.sim.state.x[k] - com;
            b.sim.state.v[k] = v + w.cross(&r);
        }
        let loads = Loads {
            impulses: vec![Impulse {
                point: point.into(),
                impulse: j.into(),
                radius: self.params.contact_radius,
                start: b.sim.state.time,
                duration: if contact { self.params.contact_time } else { 0.0 },
            }],
            ..Default::default()
        };
        let splits0 = b.fracture.stats.splits;
        b.advance(self.params.window, &loads)?;
        let frags = b.fragments();
        let mut hit = Hit {
            time: self.rigid.time(),
            impulse: j.into(),
            point: point.into(),
            contact,
            against,
            broke: frags.len() > 1,
            fragments: 0,
            splits: b.fracture.stats.splits - splits0,
            fragment_mass: frags.iter().map(|f| f.mass).sum(),
            removed_mass: 0.0,
            largest: frags.first().map(|f| f.mass).unwrap_or(0.0),
            times: b.times,
            wall_s: 0.0,
        };
        let density = material.density;
        if hit.broke {
            self.rigid.remove(body);
            let rep = self.rigid.add_fragments(i as u32, &frags, density)?;
            let o = &mut self.objects[i];
            o.body = None;
            o.fragments = rep.bodies.iter().flatten().copied().collect();
            o.surfaces =
                rep.bodies.iter().zip(&frags).filter_map(|(b, f)| Some(((*b)?, f.surface.clone()))).collect();
            o.state = State::Broken;
            hit.fragments = o.fragments.len();
            hit.removed_mass = rep.removed_mass;
        } else {
            // Unbroken: the body takes the impulse (external) or keeps the
            // velocity the solver gave it (contact), and sleeps springs-free.
            if !contact {
                let (v0, w0) = self.rigid.velocity(body).unwrap_or((V3::zeros(), V3::zeros()));
                let dw = inertia.try_inverse().map(|inv| inv * (point - com).cross(&j)).unwrap_or_default();
                self.rigid.set_velocity(body, v0 + j / mass, w0 + dw);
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
            for (b, mesh) in &o.surfaces {
                let Some(pose) = self.rigid.pose(*b) else { continue };
                let id = self.rigid.origin(*b).and_then(|x| x.1).unwrap_or(0);
                let c = crate::render::fragment_color(&o.name, id);
                out.push(crate::render::Drawable::new(
                    format!("{}/{id}", o.name),
                    Cow::Borrowed(mesh),
                    pose,
                    c,
                ));
            }
        }
        out
    }

    /// Fragment bodies in the rigid world now (the debris budget may have
    /// removed some).
    pub fn fragment_count(&self) -> usize {
        self.objects
            .iter()
            .map(|o| o.fragments.iter().filter(|&&b| self.rigid.pose(b).is_some()).count())
            .sum()
    }

    /// Kinetic energy of all rigid bodies (objects and fragments), J:
    /// translational of the centre of mass plus rotational about it.
    pub fn kinetic_energy(&self) -> f64 {
        let mut e = 0.0;
        for b in self.rigid.bodies() {
            let (Some((m, _, inertia)), Some((v, w))) =
                (self.rigid.mass_properties(b), self.rigid.velocity(b))
            else {
                continue;
            };
            e += 0.5 * m * v.norm_squared() + 0.5 * w.dot(&(inertia * w));
        }
        e
    }
}
