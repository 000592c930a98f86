//! The commands behind the `shatter` binary, as library functions so that
//! tests can call them. Each takes a typed options struct and returns a
//! typed result; printing happens in the binary or in the `print_*` helpers.

pub mod accuracy;
pub mod assets;
pub mod bench;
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

/// What `demo` did, printable as the terminal summary.
#[derive(Debug, Clone, serde::Serialize)]
pub struct DemoReport {
    /// The scene report.
    pub scene: inspect::InspectReport,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Wall time, s.
    pub seconds: f64,
}

impl std::fmt::Display for DemoReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{:<14} {:<16} {:>8} {:>10} {:>7} {:>10}",
            "object", "material", "mm", "triangles", "closed", "volume cm3"
        )?;
        for l in &self.scene.links {
            if let (Some(b), Some(m)) = (&l.breakable, &l.mesh) {
                writeln!(
                    f,
                    "{:<14} {:<16} {:>8.2} {:>10} {:>7} {:>10.2}",
                    l.name,
                    b.material,
                    b.thickness * 1e3,
                    m.report.triangles,
                    if m.report.closed { "yes" } else { "no" },
                    m.report.volume * 1e6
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
/// scene and writes its report into `out`.
pub fn demo(out: &std::path::Path, config: &Config, progress: bool) -> Result<DemoReport, Error> {
    let t0 = std::time::Instant::now();
    let bar = if progress { indicatif::ProgressBar::new_spinner() } else { indicatif::ProgressBar::hidden() };
    bar.set_message("loading the bundled scene");
    let scene = crate::scene::load(&default_scene(), config)?;
    bar.set_message("cleaning and analysing breakable objects");
    let rep = inspect::report(&scene, config)?;
    bar.finish_and_clear();
    let path = out.join("scene.json");
    let text = serde_json::to_string_pretty(&rep).map_err(|e| Error::Internal(e.to_string()))?;
    output::write_atomic(&path, text.as_bytes())?;
    Ok(DemoReport { scene: rep, files: vec![path], seconds: t0.elapsed().as_secs_f64() })
}
