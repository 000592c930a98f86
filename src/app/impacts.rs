//! `shatter impacts SCRIPT.yaml --out impacts.mcap`: an experiment script
//! to a bag of input messages (`/impacts`, `/projectiles`), stamped with
//! simulated time (header stamp, log time and publish time).

use std::path::{Path, PathBuf};

use crate::bag::{BagSummary, BagWriter, Layout, WriterOptions};
use crate::script::{self, EventKind, Script};
use crate::Error;

/// Topic the impacts go on.
pub const IMPACTS_TOPIC: &str = "/impacts";
/// Topic the projectiles go on.
pub const PROJECTILES_TOPIC: &str = "/projectiles";

/// Options of `shatter impacts`.
#[derive(Debug, Clone)]
pub struct ImpactsOptions {
    /// The experiment script (YAML).
    pub script: PathBuf,
    /// The bag to write (a `.mcap` file, or a rosbag2 directory with `rosbag2_dir`).
    pub out: PathBuf,
    /// Write a rosbag2 directory (`OUT/OUT_0.mcap` + `metadata.yaml`).
    pub rosbag2_dir: bool,
}

/// What `shatter impacts` wrote.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ImpactsReport {
    /// The `.mcap` file written.
    pub file: PathBuf,
    /// Impacts written.
    pub impacts: usize,
    /// Projectiles written.
    pub projectiles: usize,
    /// The script's duration, s.
    pub duration: f64,
}

/// Reads and validates a script file (errors name the file and line).
pub fn load_script(path: &Path) -> Result<Script, Error> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::Script {
        path: path.to_path_buf(),
        source: script::ScriptError { line: 0, message: format!("cannot read: {e}") },
    })?;
    script::parse(&text).map_err(|source| Error::Script { path: path.to_path_buf(), source })
}

/// Writes `script`'s events as a bag at `out` (atomically: a failure leaves no file).
pub fn write_script_bag(script: &Script, out: &Path, rosbag2_dir: bool) -> Result<BagSummary, Error> {
    let opts = WriterOptions {
        layout: if rosbag2_dir { Layout::Rosbag2Dir } else { Layout::File },
        atomic: true,
        ..WriterOptions::default()
    };
    let mut w = BagWriter::create(out, &opts)?;
    for ev in &script.events {
        let t = (ev.at * 1e9).round() as u64;
        match &ev.kind {
            EventKind::Impact(m) => w.write(IMPACTS_TOPIC, t, t, m)?,
            EventKind::Projectile(m) => w.write(PROJECTILES_TOPIC, t, t, m)?,
        }
    }
    Ok(w.finish()?)
}

/// The `impacts` command.
pub fn impacts(opts: &ImpactsOptions) -> Result<ImpactsReport, Error> {
    let script = load_script(&opts.script)?;
    let summary = write_script_bag(&script, &opts.out, opts.rosbag2_dir)?;
    let count = |f: fn(&EventKind) -> bool| script.events.iter().filter(|e| f(&e.kind)).count();
    Ok(ImpactsReport {
        file: summary.file,
        impacts: count(|k| matches!(k, EventKind::Impact(_))),
        projectiles: count(|k| matches!(k, EventKind::Projectile(_))),
        duration: script.duration,
    })
}
