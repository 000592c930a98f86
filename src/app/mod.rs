//! The commands behind the `shatter` binary, as library functions so that
//! tests can call them. Each takes a typed options struct and returns a
//! typed result; printing happens in the binary or in the `print_*` helpers.

pub mod accuracy;
pub mod assets;
pub mod bench;
pub mod fracture;
pub mod fracture_bench;
pub mod inspect;
pub mod output;
pub mod plot;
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
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Wall time, s.
    pub seconds: f64,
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
        writeln!(f, "done in {:.2} s; wrote:", self.seconds)?;
        for p in &self.files {
            writeln!(f, "  {}", p.display())?;
        }
        Ok(())
    }
}

/// `shatter demo`: runs the pipeline, as far as it is built, on the bundled
/// scene: loads it, cleans and analyses each breakable object, builds its
/// thick shell, and writes `scene.json` and `OBJECT_outer.obj` /
/// `OBJECT_inner.obj` into `out`.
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
    bar.finish_and_clear();
    let path = out.join("scene.json");
    let text = serde_json::to_string_pretty(&rep).map_err(|e| Error::Internal(e.to_string()))?;
    output::write_atomic(&path, text.as_bytes())?;
    files.insert(0, path);
    Ok(DemoReport { scene: rep, shells, files, seconds: t0.elapsed().as_secs_f64() })
}
