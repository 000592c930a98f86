//! `shatter fracture`: one object, one impulse, the fragments it breaks into.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::output;
use crate::{
    config::Config,
    fracture::Mode,
    fragments::Fragment,
    geom::P3,
    mesh::TriMesh,
    pipeline::{Breakable, Resolution, Setup, StageTimes},
    shell::ShellParams,
    springs::{Layers, Loads},
    Error,
};

/// Options of `shatter fracture`.
#[derive(Debug, Clone)]
pub struct FractureOptions {
    /// A URDF (its first breakable link, or `link`) or a mesh file.
    pub scene: PathBuf,
    /// Which breakable link of a URDF.
    pub link: Option<String>,
    /// Material name (default: the link's, or the config's default).
    pub material: Option<String>,
    /// Shell thickness, m (default: the link's, or the material's).
    pub thickness: Option<f64>,
    /// Impulse, N*s.
    pub impulse: [f64; 3],
    /// Where it is applied: the surface point nearest to this, m (world frame).
    pub at: [f64; 3],
    /// Radius it is spread over, m (0: one point).
    pub radius: f64,
    /// Duration it is spread over, s (0: one substep).
    pub duration: f64,
    /// Fracture type.
    pub mode: Mode,
    /// Seed.
    pub seed: u64,
    /// Simulated time, s.
    pub time: f64,
    /// Spring layers (default: from the material).
    pub layers: Option<Layers>,
    /// Resolution preprocessing: longest edge, m (default: automatic).
    pub max_edge: Option<f64>,
    /// Crack frequency limit per substep (default: the fracture default).
    pub max_splits: Option<usize>,
    /// Active region margin, median edge lengths (None: the whole object).
    pub active_region: Option<f64>,
    /// Output directory.
    pub out: PathBuf,
}

/// One fragment in `fracture.json` (read back by `shatter bench convert`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FragmentEntry {
    /// Index, largest mass first.
    pub id: u32,
    /// Mass of its spring points, kg.
    pub mass: f64,
    /// Centre of mass, m.
    pub centroid: [f64; 3],
    /// Volume of its closed surface, m^3 (0 when it encloses none).
    pub volume: f64,
    /// Triangles of its closed surface.
    pub triangles: usize,
    /// Of them, side triangles (crack faces and rim), the last ones in its
    /// OBJ; absent in reports written before it was added.
    #[serde(default)]
    pub side_triangles: Option<usize>,
    /// Linear velocity of the centre of mass, m/s.
    pub linear_velocity: [f64; 3],
    /// Angular velocity, rad/s.
    pub angular_velocity: [f64; 3],
    /// Axis-aligned bounding box (min, max), m.
    pub bbox: [[f64; 3]; 2],
    /// Output file.
    pub file: String,
    /// Rigid transform from its rest shape (the object as in `intact.obj`)
    /// to where it is written, fitted to its spring points; absent in
    /// reports written before it was added.
    #[serde(default)]
    pub pose: Option<RestPose>,
}

/// A rigid transform: rotate by `rotation`, then translate by `translation`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RestPose {
    /// Translation, m.
    pub translation: [f64; 3],
    /// Rotation as a unit quaternion (x, y, z, w).
    pub rotation_xyzw: [f64; 4],
}

impl RestPose {
    /// Of an isometry.
    pub fn of(pose: &nalgebra::Isometry3<f64>) -> RestPose {
        let q = pose.rotation.coords;
        RestPose { translation: pose.translation.vector.into(), rotation_xyzw: [q.x, q.y, q.z, q.w] }
    }

    /// The isometry (the quaternion normalised).
    pub fn isometry(&self) -> nalgebra::Isometry3<f64> {
        let [x, y, z, w] = self.rotation_xyzw;
        nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::from(nalgebra::Vector3::from(self.translation)),
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z)),
        )
    }
}

/// What `shatter fracture` did (also `fracture.json`).
#[derive(Debug, Clone, Serialize)]
pub struct FractureReport {
    /// Object (link or file stem).
    pub object: String,
    /// Material.
    pub material: String,
    /// Fracture type.
    pub mode: Mode,
    /// Seed.
    pub seed: u64,
    /// Spring layers.
    pub layers: Layers,
    /// Why that many (the surface's curvature; see `springs::choose_layers`).
    pub layer_choice: crate::springs::LayerChoice,
    /// Shell vertices and triangles after preprocessing.
    pub vertices: usize,
    /// Triangles of S.
    pub shell_triangles: usize,
    /// Total mass, kg.
    pub mass: f64,
    /// Impulse, N*s, and where it was applied (the surface point nearest to `at`), m.
    pub impulse: [f64; 3],
    /// The surface point the impulse was applied at, m.
    pub applied_at: [f64; 3],
    /// Simulated time, s.
    pub simulated_s: f64,
    /// Substeps.
    pub steps: u64,
    /// Vertex splits (all / initiated / crack extensions).
    pub splits: usize,
    /// Splits initiated by the criterion.
    pub initiated: usize,
    /// Crack-extension splits (large-fragment mode).
    pub extended: usize,
    /// Largest outer-spring strain seen, unitless, and the failure strain.
    pub max_strain: f64,
    /// Tensile failure strain of the material, unitless.
    pub failure_strain: f64,
    /// Stability limit of the spring model before and after, s (splits
    /// leave smaller masses, so it can only shrink).
    pub critical_dt: [f64; 2],
    /// What selective mass scaling (`springs.added_mass`) did to the model.
    pub mass_scaling: crate::springs::MassScaling,
    /// Fragments, largest first.
    pub fragments: Vec<FragmentEntry>,
    /// The whole object before the hit, as a closed surface (S, S' and the
    /// rim, world frame, m): the fragments' rest shape.
    pub intact: String,
    /// Wall time per stage, s.
    pub times: StageTimes,
    /// Wall time in all, s.
    pub wall_s: f64,
}

/// Loads the object named by `link` (default: the first breakable link with
/// geometry) as a world-frame mesh, with its material name, its thickness
/// (m) and the diagonal of its bounding box in its own link frame (m: the
/// automatic resolution's size, whatever the link's pose).
/// Primitives are tessellated at the fracture resolution (unless the config
/// sets `tessellation.max_edge`), so that flat faces get well-shaped
/// triangles instead of the slivers that subdividing two big triangles
/// would leave (slivers set a tiny stability limit).
pub fn load_object(
    scene: &Path,
    link: Option<&str>,
    config: &Config,
) -> Result<(String, TriMesh, String, f64, f64), Error> {
    // (The scene loader tessellates breakable primitives at the simulation's
    // resolution.)
    load_object_with(scene, link, config)
}

fn load_object_with(
    scene: &Path,
    link: Option<&str>,
    config: &Config,
) -> Result<(String, TriMesh, String, f64, f64), Error> {
    let sc = crate::scene::load(scene, config)?;
    let chosen = match link {
        Some(name) => sc.links.iter().find(|l| l.name == name).ok_or_else(|| {
            Error::Scene(crate::scene::SceneError::Urdf {
                path: scene.to_path_buf(),
                line: None,
                message: format!(
                    "no link '{name}'; links: {}",
                    sc.links.iter().map(|l| l.name.as_str()).collect::<Vec<_>>().join(", ")
                ),
            })
        })?,
        None => sc.breakables().find(|l| !l.mesh.triangles.is_empty()).ok_or_else(|| {
            Error::Scene(crate::scene::SceneError::Urdf {
                path: scene.to_path_buf(),
                line: None,
                message: "no breakable link with geometry (tag one with <shatter/> or name it in the config)"
                    .into(),
            })
        })?,
    };
    let mut mesh = crate::mesh::prepare(&format!("link '{}'", chosen.name), &chosen.mesh, &config.mesh)?.mesh;
    let own_diagonal = mesh.aabb().diagonal();
    mesh.transform(&chosen.world_pose);
    let (material, thickness) = match &chosen.breakable {
        Some(b) => (b.material.clone(), b.thickness),
        None => {
            let m = config.materials.get(&config.default_material, "the config's default_material")?;
            (m.name.clone(), m.default_thickness)
        }
    };
    Ok((chosen.name.clone(), mesh, material, thickness, own_diagonal))
}

/// Runs `shatter fracture`.
pub fn run(opts: &FractureOptions, config: &Config, progress: bool) -> Result<FractureReport, Error> {
    let t0 = std::time::Instant::now();
    if !(opts.time.is_finite() && opts.time > 0.0) {
        return Err(Error::Springs(crate::springs::SpringError::Input(format!(
            "--time must be positive, got {} s",
            opts.time
        ))));
    }
    let (object, mesh, link_material, link_thickness, own_diagonal) =
        load_object(&opts.scene, opts.link.as_deref(), config)?;
    let name = opts.material.clone().unwrap_or(link_material);
    let material = config.materials.get(&name, "--material")?.clone();
    let thickness = opts.thickness.unwrap_or(if opts.material.is_some() {
        material.default_thickness
    } else {
        link_thickness
    });
    // The automatic resolution from the object's own size, as the world
    // does (not from its world-frame box, which grows when it is turned).
    let resolution = match opts.max_edge {
        Some(l) => Resolution::MaxEdge(l),
        None => {
            Resolution::Auto.target(own_diagonal, thickness)?.map_or(Resolution::Auto, Resolution::MaxEdge)
        }
    };
    // The configuration's world setup (`session.world.setup`, as the world
    // and the node use it), so that `--config` reaches this run too; the
    // options override it where given.
    let mut setup: Setup = config.session.world.setup.clone();
    setup.resolution = resolution;
    setup.shell = ShellParams { thickness, relative: false, ..setup.shell };
    if opts.layers.is_some() {
        setup.layers = opts.layers;
    }
    setup.fracture.mode = opts.mode;
    setup.fracture.seed = opts.seed;
    if let Some(n) = opts.max_splits {
        setup.fracture.max_splits_per_step = n;
    }
    if let Some(m) = opts.active_region {
        setup.active_region = Some(crate::pipeline::ActiveRegion { margin_edges: m, ..Default::default() });
    }
    let bar = if progress { indicatif::ProgressBar::new_spinner() } else { indicatif::ProgressBar::hidden() };
    bar.set_message(format!("thick shell and springs of '{object}'"));
    let mut obj = Breakable::with_store(&mesh, &material, &setup, &*crate::cache::open(config))?;
    let dt0 = obj.sim.critical_dt();
    let intact = "intact.obj".to_string();
    let header = format!("'{object}' before the hit: S, S' and the rim ({}, world frame, m)", material.name);
    let whole = crate::fragments::closed_shell(&obj.shell);
    output::write_atomic(&opts.out.join(&intact), output::obj_text(&whole, &header).as_bytes())?;
    let at = P3::from(opts.at);
    let applied = obj.nearest_surface_point(at);
    let loads = Loads::impulse(applied.into(), opts.impulse, opts.radius, opts.duration);
    let frames = (opts.time * 600.0).ceil().max(1.0) as usize;
    let dt = opts.time / frames as f64;
    bar.set_length(frames as u64);
    let mut max_strain = f64::NEG_INFINITY;
    if progress {
        bar.set_style(
            indicatif::ProgressStyle::with_template("{msg} {bar:30} {pos}/{len} frames")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
    }
    bar.set_message(format!("simulating '{object}'"));
    for _ in 0..frames {
        let r = obj.advance(dt, &loads)?;
        max_strain = max_strain.max(r.max_strain);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let frags = obj.fragments();
    let mut entries = vec![];
    for f in &frags {
        let file = format!("fragment_{:03}.obj", f.id);
        let header = format!(
            "fragment {} of '{}' ({}, {:.6e} kg, world frame, m)",
            f.id, object, material.name, f.mass
        );
        output::write_atomic(&opts.out.join(&file), output::obj_text(&f.surface, &header).as_bytes())?;
        entries.push(entry(f, file));
    }
    let report = FractureReport {
        object,
        material: material.name.clone(),
        mode: opts.mode,
        seed: opts.seed,
        layers: obj.layers,
        layer_choice: obj.layer_choice.clone(),
        vertices: obj.shell.outer.positions.len(),
        shell_triangles: obj.shell.outer.triangles.len(),
        mass: obj.sim.model.total_mass(),
        impulse: opts.impulse,
        applied_at: applied.into(),
        simulated_s: obj.sim.state.time,
        steps: obj.substeps,
        splits: obj.fracture.stats.splits,
        initiated: obj.fracture.stats.initiated,
        extended: obj.fracture.stats.extended,
        max_strain,
        failure_strain: obj.fracture.tensile_strain,
        critical_dt: [dt0, obj.sim.critical_dt()],
        mass_scaling: obj.sim.model.mass_scaling,
        fragments: entries,
        intact,
        times: obj.times,
        wall_s: t0.elapsed().as_secs_f64(),
    };
    let text = serde_json::to_string_pretty(&report).map_err(|e| Error::Internal(e.to_string()))?;
    output::write_atomic(&opts.out.join("fracture.json"), text.as_bytes())?;
    Ok(report)
}

fn entry(f: &Fragment, file: String) -> FragmentEntry {
    let bb = f.surface.aabb();
    FragmentEntry {
        id: f.id,
        mass: f.mass,
        centroid: f.motion.com.into(),
        volume: f.solid.map(|s| s.volume).unwrap_or(0.0),
        triangles: f.surface.triangles.len(),
        side_triangles: Some(f.side_triangles),
        linear_velocity: f.motion.linear.into(),
        angular_velocity: f.motion.angular.into(),
        bbox: [bb.min, bb.max],
        file,
        pose: Some(RestPose::of(&f.pose)),
    }
}

/// The one-line summary printed on stdout.
pub fn summary(r: &FractureReport) -> String {
    let largest = r.fragments.first().map(|f| f.mass / r.mass * 100.0).unwrap_or(0.0);
    format!(
        "{}: {} fragments ({} splits, largest {:.1}% of {:.4} kg) after {} s simulated in {} steps, {:.2} s wall",
        r.object,
        r.fragments.len(),
        r.splits,
        largest,
        r.mass,
        r.simulated_s,
        r.steps,
        r.wall_s
    )
}
