//! The commands behind the `shatter` binary, as library functions so that
//! tests can call them. Each takes a typed options struct and returns a
//! typed result; printing happens in the binary or in the `print_*` helpers.

pub mod accuracy;
pub mod assets;
pub mod bench;
pub mod fracture;
pub mod fracture_bench;
pub mod impacts;
pub mod inspect;
pub mod output;
pub mod plot;
pub mod render;
pub mod shell;

use std::path::PathBuf;

use crate::{config::Config, Error};

/// Options every command shares (from the global command-line flags).
#[derive(Debug, Clone, Default)]
pub struct GlobalOptions {
    /// `--config FILE`.
    pub config: Option<PathBuf>,
    /// `--package PKG=DIR`, in order.
    pub packages: Vec<(String, PathBuf)>,
    /// `--skip-missing`.
    pub skip_missing: bool,
}

impl GlobalOptions {
    /// The configuration these options select: the file given (or the
    /// built-in one), with the command-line package map and flags applied.
    pub fn config(&self) -> Result<Config, Error> {
        let mut cfg = match &self.config {
            Some(p) => Config::load(p)?,
            None => Config::builtin(),
        };
        for (k, v) in &self.packages {
            let abs = if v.is_absolute() {
                v.clone()
            } else {
                std::env::current_dir().map(|d| d.join(v)).unwrap_or_else(|_| v.clone())
            };
            cfg.packages.insert(k.clone(), abs);
        }
        cfg.skip_missing |= self.skip_missing;
        Ok(cfg)
    }
}

/// The directory this crate was built from (holds the bundled scene and
/// test data when run from a checkout).
pub fn source_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The bundled default scene's URDF.
pub fn default_scene() -> PathBuf {
    source_dir().join("scene/urdf/shatter_demo.urdf")
}

/// One breakable object's thick shell in the demo.
#[derive(Debug, Clone, serde::Serialize)]
pub struct DemoShell {
    /// Link name.
    pub object: String,
    /// Shell statistics.
    pub stats: crate::shell::ShellStats,
}

/// What `demo` did, printable as the terminal summary.
#[derive(Debug, Clone, serde::Serialize)]
pub struct DemoReport {
    /// The scene report.
    pub scene: inspect::InspectReport,
    /// The thick shell of every breakable object.
    pub shells: Vec<DemoShell>,
    /// The scripted experiment: what became of each object.
    pub experiment: Vec<DemoObject>,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Wall time, s.
    pub seconds: f64,
}

/// One object after the demo's experiment (also in `summary.json`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct DemoObject {
    /// Link name.
    pub object: String,
    /// Material.
    pub material: String,
    /// What was done to it.
    pub action: String,
    /// What became of it.
    pub state: crate::world::State,
    /// Its mass, kg.
    pub mass: f64,
    /// Fragments that are rigid bodies now.
    pub fragments: usize,
    /// Mass of its fragment bodies, kg (the debris budget's removals are in `removed_mass`).
    pub fragment_mass: f64,
    /// Largest fragment, kg.
    pub largest: f64,
    /// Mass removed by the debris budget, kg.
    pub removed_mass: f64,
    /// The hits that were simulated.
    pub hits: Vec<crate::world::Hit>,
}

/// A scripted hit: time s, object, impulse N*s, offset of the point from
/// the object's centre of mass m, what it stands for.
type ScriptedHit = (f64, &'static str, [f64; 3], [f64; 3], &'static str);

/// The demo's scripted experiment on the bundled scene, in simulated time:
/// the vase pushed off the table (it breaks, or not, when it lands), a
/// projectile's impulse through the glass, a hammer's on the tile, and a
/// push of the box that must not break it. Returns the world after
/// `duration` s.
pub fn demo_experiment(
    config: &Config,
    duration: f64,
    bar: &indicatif::ProgressBar,
) -> Result<(crate::world::World, Vec<(String, String)>), Error> {
    demo_experiment_observed(config, duration, bar, &mut |_| {})
}

/// [`demo_experiment`], calling `observe` with the world before every
/// step and once at the end (the demo's pictures and timeline).
pub fn demo_experiment_observed(
    config: &Config,
    duration: f64,
    bar: &indicatif::ProgressBar,
    observe: &mut dyn FnMut(&crate::world::World),
) -> Result<(crate::world::World, Vec<(String, String)>), Error> {
    use crate::geom::V3;
    let scene = crate::scene::load(&default_scene(), config)?;
    let mut w = crate::world::World::from_scene(&scene, config, &crate::world::WorldParams::default())?;
    let mut actions = vec![];
    let find = |w: &crate::world::World, n: &str| {
        w.find(n).ok_or_else(|| Error::Internal(format!("the bundled scene has no '{n}'")))
    };
    let vase = find(&w, "vase")?;
    if let Some(b) = w.objects[vase].body {
        w.rigid.set_velocity(b, V3::new(1.5, 0.0, 0.0), V3::zeros());
        actions.push(("vase".into(), "pushed off the table at 1.5 m/s".into()));
    }
    let script: [ScriptedHit; 3] = [
        (0.1, "glass", [0.25, 0.0, 0.0], [-0.035, 0.0, 0.02], "a 25 g projectile at 10 m/s"),
        (0.2, "tile", [0.0, 0.0, -1.5], [0.0, 0.0, 0.004], "a hammer blow at its centre"),
        (0.3, "box", [-0.02, 0.0, 0.0], [0.075, 0.0, 0.0], "a gentle push"),
    ];
    let mut next = 0;
    let steps = (duration / w.params.rigid.dt).ceil() as u64;
    bar.set_length(steps);
    for _ in 0..steps {
        while next < script.len() && w.time() >= script[next].0 {
            let (_, name, j, off, what) = script[next];
            let i = find(&w, name)?;
            if let Some(b) = w.objects[i].body {
                let c = w.rigid.center_of_mass(b).unwrap_or(crate::geom::P3::origin());
                bar.set_message(format!("{name}: {what}"));
                w.impact(i, c + V3::from(off), V3::from(j))?;
                actions.push((name.to_string(), what.to_string()));
            }
            next += 1;
        }
        observe(&w);
        w.step()?;
        bar.inc(1);
    }
    observe(&w);
    Ok((w, actions))
}

impl std::fmt::Display for DemoReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{:<8} {:<16} {:>6} {:>9} {:>6} {:>8} {:>7} {:>9}",
            "object", "material", "mm", "triangles", "closed", "mean mm", "full %", "shell ms"
        )?;
        for l in &self.scene.links {
            if let (Some(b), Some(m)) = (&l.breakable, &l.mesh) {
                let sh = self.shells.iter().find(|s| s.object == l.name);
                let col = |g: &dyn Fn(&crate::shell::ShellStats) -> f64| {
                    sh.map_or("-".to_string(), |s| format!("{:.2}", g(&s.stats)))
                };
                writeln!(
                    f,
                    "{:<8} {:<16} {:>6.2} {:>9} {:>6} {:>8} {:>7} {:>9}",
                    l.name,
                    b.material,
                    b.thickness * 1e3,
                    m.report.triangles,
                    if m.report.closed { "yes" } else { "no" },
                    col(&|s| s.mean_depth * 1e3),
                    col(&|s| s.full_depth_fraction * 100.0),
                    col(&|s| s.timings.total_s * 1e3),
                )?;
            }
        }
        writeln!(f)?;
        writeln!(
            f,
            "{:<8} {:<44} {:>9} {:>9} {:>9} {:>11}",
            "object", "what happened", "result", "fragments", "mass kg", "largest kg"
        )?;
        for o in &self.experiment {
            let result = match o.state {
                crate::world::State::Intact => "intact",
                crate::world::State::Survived => "survived",
                crate::world::State::Broken => "broken",
            };
            writeln!(
                f,
                "{:<8} {:<44} {:>9} {:>9} {:>9.4} {:>11.4}",
                o.object,
                if o.action.is_empty() { "-" } else { &o.action },
                result,
                o.fragments,
                o.mass,
                o.largest
            )?;
        }
        writeln!(f, "done in {:.2} s; wrote:", self.seconds)?;
        for p in &self.files {
            writeln!(f, "  {}", p.display())?;
        }
        Ok(())
    }
}

/// `shatter demo`: runs the pipeline, as far as it is built, on the bundled
/// scene: loads it, cleans and analyses each breakable object, builds its
/// thick shell, runs the scripted experiment ([`demo_experiment`], one
/// second simulated), and writes `scene.json`, `summary.json`,
/// `OBJECT_outer.obj` / `OBJECT_inner.obj` and the pictures `before.png`,
/// `after.png` and `timeline.png` ([`render::demo_pictures`]) into `out`.
pub fn demo(out: &std::path::Path, config: &Config, progress: bool) -> Result<DemoReport, Error> {
    let t0 = std::time::Instant::now();
    let bar = if progress { indicatif::ProgressBar::new_spinner() } else { indicatif::ProgressBar::hidden() };
    bar.set_message("loading the bundled scene");
    let scene = crate::scene::load(&default_scene(), config)?;
    bar.set_message("cleaning and analysing breakable objects");
    let rep = inspect::report(&scene, config)?;
    let mut shells = vec![];
    let mut files = vec![];
    for l in scene.breakables() {
        let Some(b) = &l.breakable else { continue };
        if l.mesh.triangles.is_empty() {
            continue;
        }
        bar.set_message(format!("thick shell of '{}'", l.name));
        let mesh = crate::mesh::prepare(&format!("link '{}'", l.name), &l.mesh, &config.mesh)?.mesh;
        let params = crate::shell::ShellParams { thickness: b.thickness, ..Default::default() };
        let sh = crate::shell::build(&mesh, &params)?;
        for (which, m) in [("outer", sh.outer.clone()), ("inner", sh.inner_mesh())] {
            let p = out.join(format!("{}_{which}.obj", l.name));
            let header = format!(
                "{which} surface of the thick shell of link '{}' ({} m, link frame)",
                l.name, b.thickness
            );
            output::write_atomic(&p, output::obj_text(&m, &header).as_bytes())?;
            files.push(p);
        }
        shells.push(DemoShell { object: l.name.clone(), stats: sh.stats });
    }
    bar.set_message("the experiment: push, projectile, hammer, push");
    let mut rec = render::Recorder::default();
    let (world, actions) = demo_experiment_observed(config, 1.0, &bar, &mut |w| rec.observe(w))?;
    bar.set_message("pictures: before.png, after.png, timeline.png");
    files.extend(render::demo_pictures(out, &scene, &rec, &world)?);
    let mut experiment = vec![];
    for o in &world.objects {
        let masses: Vec<f64> =
            o.fragments.iter().filter_map(|p| world.rigid.mass_properties(p.body).map(|m| m.0)).collect();
        experiment.push(DemoObject {
            object: o.name.clone(),
            material: o.material.name.clone(),
            action: actions
                .iter()
                .filter(|a| a.0 == o.name)
                .map(|a| a.1.clone())
                .collect::<Vec<_>>()
                .join("; "),
            state: o.state,
            mass: o.mass,
            fragments: o.fragments.len(),
            fragment_mass: masses.iter().sum(),
            largest: masses.iter().cloned().fold(0.0, f64::max),
            removed_mass: o.hits.iter().map(|h| h.removed_mass.max(0.0)).sum(),
            hits: o.hits.clone(),
        });
    }
    bar.finish_and_clear();
    let summary = out.join("summary.json");
    let text = serde_json::to_string_pretty(&experiment).map_err(|e| Error::Internal(e.to_string()))?;
    output::write_atomic(&summary, text.as_bytes())?;
    files.push(summary);
    let path = out.join("scene.json");
    let text = serde_json::to_string_pretty(&rep).map_err(|e| Error::Internal(e.to_string()))?;
    output::write_atomic(&path, text.as_bytes())?;
    files.insert(0, path);
    Ok(DemoReport { scene: rep, shells, experiment, files, seconds: t0.elapsed().as_secs_f64() })
}
