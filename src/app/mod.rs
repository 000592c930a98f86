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
pub mod replay;
pub mod run;
pub mod shell;
pub mod soft_bench;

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
    /// `--no-cache`: build every thick shell (the config's `cache.enabled`
    /// off).
    pub no_cache: bool,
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
        if self.no_cache {
            cfg.cache.enabled = false;
        }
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

/// The bundled experiment script (the demo's).
pub fn default_experiment() -> PathBuf {
    source_dir().join("scene/experiment.yaml")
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
    /// The shell cache directory (None: off).
    pub cache: Option<PathBuf>,
    /// The scripted experiment: what became of each object.
    pub experiment: Vec<DemoObject>,
    /// The run: steps, simulated and wall time, counters, messages per topic.
    pub run: run::RunReport,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Wall time, s.
    pub seconds: f64,
}

/// One object after the demo's experiment (in `summary.json`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct DemoObject {
    /// Link name.
    pub object: String,
    /// Material.
    pub material: String,
    /// Whether it broke.
    pub broke: bool,
    /// What became of it.
    pub state: crate::world::State,
    /// What broke it (or the largest hit it survived), in words.
    pub cause: String,
    /// The hit that broke it (or the largest it survived).
    pub decisive_hit: Option<crate::world::Hit>,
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
    /// Wall time per stage over all its hits, s.
    pub stage_times: crate::pipeline::StageTimes,
    /// The hits that were simulated.
    pub hits: Vec<crate::world::Hit>,
    /// Impacts taken rigidly (too weak to crack).
    pub rigid_impacts: u64,
}

/// What became of `o`.
fn demo_object(o: &crate::world::Object) -> DemoObject {
    let masses: Vec<f64> = o.fragments.iter().map(|p| p.mass).collect();
    let decisive = o
        .hits
        .iter()
        .find(|h| h.broke)
        .or_else(|| {
            o.hits.iter().chain(o.largest_rigid.iter()).max_by(|a, b| {
                let n = |h: &crate::world::Hit| crate::geom::V3::from(h.impulse).norm();
                n(a).total_cmp(&n(b))
            })
        })
        .cloned();
    let cause = match &decisive {
        None => "not hit".to_string(),
        Some(h) => {
            let j = crate::geom::V3::from(h.impulse).norm();
            let what = if h.contact {
                format!("contact with {}", h.against.as_deref().unwrap_or("something"))
            } else {
                "impact".to_string()
            };
            let verb = if h.broke { "broken by" } else { "survived" };
            format!("{verb} {what}, {j:.3} N*s at t = {:.3} s", h.time)
        }
    };
    let mut times = crate::pipeline::StageTimes::default();
    for h in &o.hits {
        times.add(&h.times);
    }
    DemoObject {
        object: o.name.clone(),
        material: o.material.name.clone(),
        broke: o.state == crate::world::State::Broken,
        state: o.state,
        cause,
        decisive_hit: decisive,
        mass: o.mass,
        fragments: o.fragments.len(),
        fragment_mass: masses.iter().sum(),
        largest: masses.iter().cloned().fold(0.0, f64::max),
        removed_mass: o.hits.iter().map(|h| h.removed_mass.max(0.0)).sum(),
        stage_times: times,
        hits: o.hits.clone(),
        rigid_impacts: o.rigid_impacts,
    }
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
                    match sh {
                        Some(s) if s.stats.cached => "cached".to_string(),
                        _ => col(&|s| s.timings.total_s * 1e3),
                    },
                )?;
            }
        }
        match &self.cache {
            None => writeln!(f, "shell cache off: every shell built")?,
            Some(d) => {
                let at_load = self.shells.iter().filter(|s| s.stats.cached).count();
                let at_hits: u32 = self.experiment.iter().map(|o| o.stage_times.cached_shells).sum();
                writeln!(
                    f,
                    "shell cache {}: {at_load} of {} shells at load and {at_hits} at hits taken from it",
                    d.display(),
                    self.shells.len()
                )?;
            }
        }
        writeln!(f)?;
        writeln!(
            f,
            "{:<8} {:<9} {:<52} {:>9} {:>9} {:>10}",
            "object", "result", "what decided it", "fragments", "mass kg", "largest kg"
        )?;
        for o in &self.experiment {
            let result = match o.state {
                crate::world::State::Intact => "intact",
                crate::world::State::Survived => "survived",
                crate::world::State::Broken => "broken",
            };
            writeln!(
                f,
                "{:<8} {:<9} {:<52} {:>9} {:>9.4} {:>10.4}",
                o.object, result, o.cause, o.fragments, o.mass, o.largest
            )?;
        }
        writeln!(
            f,
            "{:.2} s simulated in {:.2} s ({:.3}x real time), {} messages recorded",
            self.run.sim_time,
            self.run.wall_s,
            self.run.speed,
            self.run.written.values().sum::<u64>()
        )?;
        writeln!(f, "done in {:.2} s; wrote:", self.seconds)?;
        for p in &self.files {
            writeln!(f, "  {}", p.display())?;
        }
        Ok(())
    }
}

/// `shatter demo`: the bundled experiment ([`default_experiment`], or
/// `script`) on the
/// bundled scene, headless, in simulated time, through the node's own
/// simulation ([`crate::session::Session`], [`run::run`]). Writes into
/// `out`: `demo.mcap` (everything the node would publish and every input,
/// rosbag2 MCAP), `before.png`, `after.png`, `timeline.png`
/// ([`render::demo_pictures`]), `summary.json` (per object: broke or not,
/// what broke it, fragments and their masses, time per stage; and the run)
/// and `scene.json` (the scene report).
pub fn demo(
    out: &std::path::Path,
    script: Option<&std::path::Path>,
    config: &Config,
    progress: bool,
) -> Result<DemoReport, Error> {
    let t0 = std::time::Instant::now();
    let bar = if progress {
        indicatif::ProgressBar::new_spinner()
            .with_style(
                indicatif::ProgressStyle::with_template("{spinner} {msg} [{bar:30}] {pos}/{len} steps")
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner())
                    .progress_chars("=> "),
            )
            .with_message("loading the bundled scene")
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.enable_steady_tick(std::time::Duration::from_millis(120));
    output::ensure_dir(out)?;
    let scene = crate::scene::load(&default_scene(), config)?;
    let script_path = script.map_or_else(default_experiment, |p| p.to_path_buf());
    let script = impacts::load_script(&script_path)?;
    bar.set_message("cleaning and analysing breakable objects");
    let rep = inspect::report(&scene, config)?;
    bar.set_message("thick shells of the breakable objects");
    let params = crate::session::SessionParams {
        clock: true,
        epoch: 0.0,
        diagnostics_wall_times: false,
        ..config.session.clone()
    };
    let cache = config.cache.enabled.then(|| crate::cache::dir(&config.cache, &config.base_dir)).flatten();
    let mut session =
        crate::session::Session::with_store(&scene, config, &params, crate::cache::open(config))?;
    let shells = session
        .world
        .objects
        .iter()
        .map(|o| DemoShell { object: o.name.clone(), stats: o.shell.clone() })
        .collect();
    let exp = run::Experiment::from_script(&script);
    let bag_path = out.join("demo.mcap");
    let mut bag = crate::bag::BagWriter::create(
        &bag_path,
        &crate::bag::WriterOptions { atomic: true, ..Default::default() },
    )?;
    bar.set_message("the experiment");
    let mut rec = render::Recorder::default();
    let run = run::run(&mut session, &exp, &mut bag, &bar, &mut |s| rec.observe(&s.world), None)?;
    bag.finish()?;
    let mut files = vec![bag_path];
    bar.set_message("pictures: before.png, after.png, timeline.png");
    files.extend(render::demo_pictures(out, &scene, &rec, &session.world)?);
    let world = &session.world;
    let experiment: Vec<DemoObject> = world.objects.iter().map(demo_object).collect();
    bar.finish_and_clear();
    let summary = out.join("summary.json");
    let text = serde_json::to_string_pretty(&serde_json::json!({
        "scene": rep.scene,
        "experiment": script_path,
        "objects": experiment,
        "run": run,
    }))
    .map_err(|e| Error::Internal(e.to_string()))?;
    output::write_atomic(&summary, text.as_bytes())?;
    files.push(summary);
    let path = out.join("scene.json");
    let text = serde_json::to_string_pretty(&rep).map_err(|e| Error::Internal(e.to_string()))?;
    output::write_atomic(&path, text.as_bytes())?;
    files.insert(0, path);
    Ok(DemoReport { scene: rep, shells, cache, experiment, run, files, seconds: t0.elapsed().as_secs_f64() })
}
