//! `shatter replay IN [--scene SCENE] --out OUT.mcap`: the inputs of a bag
//! (impacts, projectiles, contact reports, `/robot_description`), written by shatter, by
//! `ros2 bag record` or by any rosbag2 MCAP writer, re-run through the
//! node's simulation in simulated time as fast as possible; what the node
//! would have published goes to OUT (with the inputs it acted on).
//! Deterministic: the same bag gives the same bytes.
//!
//! `--publish` (or `--rate X`) then plays that output onto DDS at its own
//! log times, real time (or X times faster), like `ros2 bag play` of OUT
//! ([`crate::ros::play`]); the inputs are not played (a node listening
//! would act on them again). OUT is optional then.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use super::run::{self, Experiment};
use crate::bag::{self, BagWriter, Layout, ReadOptions, WriterOptions};
use crate::config::Config;
use crate::Error;

/// Options of `shatter replay`.
#[derive(Debug, Clone, Default)]
pub struct ReplayOptions {
    /// The bag to read: an `.mcap` file or a rosbag2 directory.
    pub input: PathBuf,
    /// The scene (URDF or mesh); None: the bag's `/robot_description`, else the bundled scene.
    pub scene: Option<PathBuf>,
    /// The bag to write (`.mcap`, or a rosbag2 directory with `rosbag2_dir`);
    /// None: none (only with `publish`).
    pub out: Option<PathBuf>,
    /// Write a rosbag2 directory (`OUT/OUT_0.mcap` + `metadata.yaml`).
    pub rosbag2_dir: bool,
    /// Use everything readable of a damaged bag (damage counted), instead of failing.
    pub lenient: bool,
    /// Topic remappings `(from, to)` applied as the bag is read.
    pub remap: Vec<(String, String)>,
    /// Simulated time after the last input (or the bag's last message), s.
    pub settle: f64,
    /// Play the output onto DDS afterwards, paced by its log times.
    pub publish: Option<crate::ros::play::PlayOptions>,
}

/// What `shatter replay` did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ReplayReport {
    /// The bag written (None: no `--out`).
    pub file: Option<PathBuf>,
    /// Where the scene came from (a path, `/robot_description`, or the bundled scene).
    pub scene: String,
    /// Impacts found in the input.
    pub impacts: usize,
    /// Projectiles found in the input.
    pub projectiles: usize,
    /// Contact reports replayed.
    pub contacts: usize,
    /// Other topics of the input, messages each (skipped).
    pub skipped: std::collections::BTreeMap<String, u64>,
    /// Input messages that could not be used: topic, log time ns, why.
    pub unusable: Vec<(String, u64, String)>,
    /// Damage found (lenient mode): file, offset, what.
    pub damage: Vec<String>,
    /// Whether the input had its summary section (false: read by recovery).
    pub summary_present: bool,
    /// The run.
    pub run: run::RunReport,
    /// The output played onto DDS (`--publish`).
    pub published: Option<crate::ros::play::PlayReport>,
}

/// A run's sink for replay: the bag (if any), and the messages kept in
/// memory for playing them afterwards (if publishing).
struct ReplaySink {
    bag: Option<BagWriter>,
    kept: Option<Vec<bag::Encoded>>,
}

impl run::Sink for ReplaySink {
    fn put(&mut self, e: bag::Encoded) -> Result<(), Error> {
        if let Some(w) = self.bag.as_mut() {
            w.write_encoded(&e)?;
        }
        if let Some(k) = self.kept.as_mut() {
            k.push(e);
        }
        Ok(())
    }
}

/// The `replay` command.
pub fn replay(opts: &ReplayOptions, config: &Config, progress: bool) -> Result<ReplayReport, Error> {
    if !(opts.settle.is_finite() && opts.settle >= 0.0) {
        return Err(Error::Usage(format!("--settle {} s: must be a non-negative number", opts.settle)));
    }
    if opts.out.is_none() && opts.publish.is_none() {
        return Err(Error::Usage("replay: give --out OUT.mcap, --publish, or both".into()));
    }
    if let Some(p) = &opts.publish {
        if !(p.rate.is_finite() && p.rate > 0.0) {
            return Err(Error::Usage(format!("--rate {}: must be a positive number", p.rate)));
        }
    }
    // Ctrl-C or SIGTERM stops the simulation at the next step boundary
    // (what was simulated is written) or the player between messages; a
    // second one ends the process at once.
    let stop = stop_flag()?;
    let read = ReadOptions { lenient: opts.lenient, remap: opts.remap.clone(), only_types: None };
    let b = bag::read_bag(&opts.input, &read)?;
    let exp = Experiment::from_bag(&b, opts.settle);
    let (scene, from) = match (&opts.scene, &exp.robot_description) {
        (Some(p), _) => (crate::scene::load(p, config)?, p.display().to_string()),
        (None, Some(urdf)) => {
            let dir = std::env::current_dir().unwrap_or_else(|_| PathBuf::from("."));
            (
                crate::scene::load_urdf_str("robot_description", urdf, &dir, config)?,
                "/robot_description".into(),
            )
        }
        (None, None) => (crate::scene::load(&super::default_scene(), config)?, "the bundled scene".into()),
    };
    let epoch = exp.epoch_ns as f64 * 1e-9;
    // No wall times in /diagnostics: the same bag gives the same bytes.
    let params = crate::session::SessionParams {
        clock: true,
        epoch,
        diagnostics_wall_times: false,
        ..config.session.clone()
    };
    let bar = super::output::spinner(progress, "building the scene");
    let mut session =
        crate::session::Session::with_store(&scene, config, &params, crate::cache::open(config))?;
    let wopts = WriterOptions {
        layout: if opts.rosbag2_dir { Layout::Rosbag2Dir } else { Layout::File },
        atomic: true,
        ..WriterOptions::default()
    };
    let mut sink = ReplaySink {
        bag: opts.out.as_ref().map(|o| BagWriter::create(o, &wopts)).transpose()?,
        kept: opts.publish.as_ref().map(|_| vec![]),
    };
    bar.set_message("replaying");
    let run = run::run(&mut session, &exp, &mut sink, &bar, &mut |_| {}, Some(&stop))?;
    let file = sink.bag.map(|w| w.finish()).transpose()?.map(|s| s.file);
    bar.finish_and_clear();
    let published = match (&opts.publish, sink.kept) {
        (Some(p), Some(kept)) if !run.interrupted => {
            let mut p = p.clone();
            p.marker_history = params.marker_history;
            let bag_ns = kept
                .last()
                .map_or(0, |m| m.log_time_ns)
                .saturating_sub(kept.first().map_or(0, |m| m.log_time_ns));
            let bar = super::output::bar(progress, (bag_ns as f64 * 1e-6) as u64, "publishing (bag ms)");
            let r = crate::ros::play::play(kept, &p, &stop, &|t| bar.set_position((t * 1e3) as u64))?;
            bar.finish_and_clear();
            Some(r)
        }
        _ => None,
    };
    let count = |f: fn(&crate::session::Input) -> bool| exp.events.iter().filter(|e| f(&e.input)).count();
    Ok(ReplayReport {
        file,
        scene: from,
        impacts: count(|i| matches!(i, crate::session::Input::Impact(_))),
        projectiles: count(|i| matches!(i, crate::session::Input::Projectile(_))),
        contacts: count(|i| matches!(i, crate::session::Input::Contacts(_))),
        skipped: exp.other.clone(),
        unusable: exp.unusable.clone(),
        damage: b
            .report
            .damage
            .iter()
            .map(|d| format!("{} @{}: {}", d.file.display(), d.offset, d.message))
            .collect(),
        summary_present: b.report.summary_present,
        run,
        published,
    })
}

/// The process's Ctrl-C/SIGTERM flag for replays: the handler is installed
/// on the first call (a process can have only one) and the flag cleared on
/// every call. A signal while the flag is set ends the process (exit 130).
fn stop_flag() -> Result<Arc<AtomicBool>, Error> {
    static FLAG: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();
    if let Some(f) = FLAG.get() {
        f.store(false, Ordering::Relaxed);
        return Ok(f.clone());
    }
    let f = Arc::new(AtomicBool::new(false));
    let h = f.clone();
    ctrlc::set_handler(move || {
        if h.swap(true, Ordering::Relaxed) {
            std::process::exit(130);
        }
    })
    .map_err(|e| Error::Internal(format!("cannot install the Ctrl-C/SIGTERM handler: {e}")))?;
    Ok(FLAG.get_or_init(|| f).clone())
}

/// One line per fact of a replay, for the terminal.
pub fn text(r: &ReplayReport) -> String {
    let mut s = format!(
        "replayed {} impacts, {} projectiles and {} contact reports on {}: {:.2} s simulated in {:.2} s ({:.2}x real time)\n",
        r.impacts, r.projectiles, r.contacts, r.scene, r.run.sim_time, r.run.wall_s, r.run.speed
    );
    if r.run.interrupted {
        s += &format!(
            "  interrupted by a signal after {} steps: the output holds what was simulated until then\n",
            r.run.steps
        );
    }
    for (o, h) in &r.run.hits {
        if h.broke {
            s += &format!("  t = {:.3} s: {o} broke into {} fragments\n", h.time, h.fragments);
        }
    }
    if !r.run.rejected.is_empty() {
        s += &format!("  {} inputs rejected (first: {})\n", r.run.rejected.len(), r.run.rejected[0].2);
    }
    if !r.skipped.is_empty() {
        let n: u64 = r.skipped.values().sum();
        s += &format!("  {n} messages of {} other topics skipped\n", r.skipped.len());
    }
    if !r.damage.is_empty() {
        s += &format!("  {} damaged records skipped (lenient)\n", r.damage.len());
    }
    let n = r.run.written.values().sum::<u64>();
    match &r.file {
        Some(f) => s += &format!("wrote {} ({n} messages)\n", f.display()),
        None => s += &format!("{n} messages (no --out)\n"),
    }
    if let Some(p) = &r.published {
        s += &format!(
            "published {} messages on domain {} at {}x in {:.2} s ({}; late: median {:.1} ms, worst {:.1} ms{})\n",
            p.published.values().sum::<u64>(),
            p.domain_id,
            p.rate,
            p.wall_s,
            p.stopped_by,
            p.late_p50_ms,
            p.late_max_ms,
            if p.publish_errors > 0 { format!(", {} publish errors", p.publish_errors) } else { String::new() }
        );
    }
    s
}

/// `from:=to` as a pair (the ROS remap syntax).
pub fn parse_remap(s: &str) -> Result<(String, String), Error> {
    match s.split_once(":=") {
        Some((a, b)) if !a.is_empty() && !b.is_empty() => Ok((a.to_string(), b.to_string())),
        _ => Err(Error::Usage(format!("--remap '{s}': expected FROM:=TO"))),
    }
}
