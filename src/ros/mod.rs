//! `shatter node`: the ROS 2 node, through ros2-client (the only module that
//! knows it). The simulation is a [`crate::session::Session`] (no ROS in
//! it): this module only moves its inputs and outputs over DDS.
//!
//! Threads and tasks:
//! - the main thread runs a local `smol` executor: the node's spinner, the
//!   `impacts`, `projectiles` and `contacts` subscriptions (forwarded to the simulation
//!   through a bounded channel) and the shutdown signal (Ctrl-C, SIGTERM,
//!   SIGHUP), raced;
//! - the simulation thread loads the scene and steps the session in real
//!   time (inputs applied at step boundaries);
//! - the publishing thread owns the publishers: `publish()` can block for
//!   100 ms on a slow reliable reader, so the simulation never calls it; it
//!   hands messages over a bounded channel and counts what it drops.
//!
//! Topics (absolute names, built here: ros2-client turns a relative name in
//! the root namespace into `rt//name`): `/impacts` (in, shatter/Impact),
//! `/projectiles` (in, shatter/Projectile), `/contacts` (in,
//! ros_gz_interfaces/Contacts), `/fragments`
//! (shatter/FragmentArray), `/fracture_events` (shatter/FractureEvent),
//! `/tf` (tf2_msgs/TFMessage), `/tf_static` (tf2_msgs/TFMessage, transient
//! local), `/markers` (visualization_msgs/MarkerArray, transient local,
//! keep-last [`SessionParams::marker_history`]). Every QoS is set explicitly: ros2-client's
//! defaults (keep-last 1, best-effort readers) match neither RViz nor rclpy.

use std::{
    net::{IpAddr, Ipv4Addr},
    path::PathBuf,
    sync::{
        atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering},
        mpsc::{self, Receiver, SyncSender},
        Arc,
    },
    thread,
    time::{Duration, Instant},
};

use ros2_client::{
    dds::rustdds::DomainParticipantBuilder,
    qos::{Durability, History, Reliability, WhenFull},
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, ParameterValue, QosProfile, ServiceMapping,
    ServiceTypeName,
};
use serde::Serialize;
use smol::stream::StreamExt;

pub mod args;
pub mod latency;
pub mod params;
pub mod play;
pub mod rosout;

use crate::session::{Input, Outgoing, Session, SessionParams, Stats};
use crate::{config::Config, msgs, world::WorldParams, Error};

/// Transport counters of the node, readable from any thread.
#[derive(Debug, Default)]
pub struct Counters {
    /// Input samples that could not be decoded or did not fit the input queue.
    pub undecodable: AtomicU64,
    /// Outgoing messages dropped because the publishing queue was full.
    pub dropped: AtomicU64,
    /// Marker messages not sent because a later snapshot redrew the scene.
    pub superseded: AtomicU64,
    /// Messages published.
    pub published: AtomicU64,
    /// Publications that failed (e.g. a slow reliable reader).
    pub publish_errors: AtomicU64,
}

impl Counters {
    /// Adds one to `c`.
    pub fn inc(c: &AtomicU64) {
        c.fetch_add(1, Ordering::Relaxed);
    }
}

/// Most bytes of marker messages waiting for the marker thread (at
/// [`MARKER_BYTES_PER_S`], 2 s of geometry). A step whose markers do not fit
/// sends none, and the session sends a snapshot at its next step instead
/// ([`Session::resync_markers`]); an empty queue takes any batch.
pub const MAX_QUEUED_MARKER_BYTES: usize = 32_000_000;

/// Errors of the ROS transport.
#[derive(Debug, thiserror::Error)]
pub enum RosError {
    /// `ROS_DOMAIN_ID` is not a domain id.
    #[error("ROS_DOMAIN_ID='{0}' is not an integer in 0..=232")]
    DomainId(String),
    /// Creating the DDS participant, node, topic, publisher or subscription failed.
    #[error("ROS 2 setup failed: {0}")]
    Setup(String),
    /// The signal handler could not be installed.
    #[error("cannot install the Ctrl-C/SIGTERM handler: {0}")]
    Signal(String),
    /// A worker thread panicked or could not start.
    #[error("node thread failed: {0}")]
    Thread(String),
    /// A bad `--ros-args` argument or ROS name.
    #[error(transparent)]
    Args(#[from] args::ArgsError),
    /// A bad parameter value (from `-p` or `--params-file`).
    #[error("{0}")]
    Param(String),
}

/// Options of `shatter node`.
#[derive(Debug, Clone)]
pub struct NodeOptionsArgs {
    /// Scene (URDF or mesh); None: the bundled default scene.
    pub scene: Option<PathBuf>,
    /// Use only the loopback interface (127.0.0.1) for DDS.
    pub localhost: bool,
    /// Default node name (`--ros-args -r __node:=` renames it).
    pub name: String,
    /// Simulation parameters (before `--ros-args` parameters).
    pub session: SessionParams,
    /// Free-running simulated time (as fast as possible, `/clock` published).
    pub fast: bool,
    /// Arguments for ROS (`--ros-args ...`), as rcl takes them.
    pub ros_args: Vec<String>,
    /// Capacity of the publishing queue, messages.
    pub queue: usize,
    /// Stop after this many seconds of wall time (None: until a signal).
    pub run_for: Option<f64>,
    /// Record what the node publishes and the inputs it acts on into this
    /// MCAP file (flushed at least once a second; a kill leaves a readable
    /// file up to the last flush).
    pub record: Option<PathBuf>,
}

impl Default for NodeOptionsArgs {
    fn default() -> Self {
        NodeOptionsArgs {
            scene: None,
            localhost: false,
            name: "shatter".into(),
            session: SessionParams::default(),
            fast: false,
            ros_args: vec![],
            queue: 64,
            run_for: None,
            record: None,
        }
    }
}

/// What a node run did (printed as one JSON line at exit).
#[derive(Debug, Clone, Default, Serialize)]
pub struct NodeReport {
    /// DDS domain id used.
    pub domain_id: u16,
    /// Fully qualified node name.
    pub node: String,
    /// Objects in the scene.
    pub objects: Vec<String>,
    /// What the simulation received, rejected and did.
    pub stats: Stats,
    /// Impact to first FragmentArray, per accepted impact (see [`latency`]).
    pub impact_latency: latency::LatencySummary,
    /// Input samples that could not be decoded or found the input queue full.
    pub undecodable: u64,
    /// Outgoing messages dropped (publishing queue full; lost markers are
    /// redrawn by a snapshot).
    pub dropped: u64,
    /// Marker messages skipped because a later snapshot redrew the scene.
    pub superseded: u64,
    /// Messages published.
    pub published: u64,
    /// Failed publications.
    pub publish_errors: u64,
    /// What stopped the node ("signal", "timeout", "error: ...").
    pub stopped_by: String,
    /// The recording (`--record`), if any.
    pub recording: Option<RecordingReport>,
    /// Wall time, s.
    pub wall_s: f64,
}

/// What `--record` wrote.
#[derive(Debug, Clone, Default, Serialize)]
pub struct RecordingReport {
    /// The bag.
    pub file: PathBuf,
    /// Messages written.
    pub written: u64,
    /// Messages dropped (recording queue full, or after an error).
    pub dropped: u64,
    /// The error that stopped the recording (the node kept running).
    pub error: Option<String>,
}

/// The recording of a running node: its bag writer thread and the
/// resolved name of every topic it records.
struct Rec {
    recorder: crate::bag::Recorder,
    file: PathBuf,
    topics: std::collections::BTreeMap<&'static str, String>,
    warned: bool,
}

impl Rec {
    fn put(&mut self, e: Result<crate::bag::Encoded, crate::bag::BagError>) {
        let ok = match e {
            Ok(e) => self.recorder.record_encoded(e),
            Err(e) => {
                tracing::warn!("not recorded: {e}");
                false
            }
        };
        if !ok && self.recorder.failed() && !self.warned {
            tracing::error!(
                "recording to {} stopped by an error; the node keeps running",
                self.file.display()
            );
            self.warned = true;
        }
    }

    /// The resolved name of the node's topic `t`.
    fn topic<'a>(&'a self, t: &'a str) -> &'a str {
        self.topics.get(t).map_or(t, String::as_str)
    }

    fn outgoing(&mut self, m: &Outgoing, t_ns: u64) {
        let e = m.encode(self.topic(m.topic()), t_ns);
        self.put(e);
    }

    fn input(&mut self, m: &Input, t_ns: u64) {
        let e = m.encode(self.topic(m.topic()), t_ns);
        self.put(e);
    }

    fn finish(self) -> RecordingReport {
        let r = self.recorder.stop();
        RecordingReport {
            file: r.summary.as_ref().map_or(self.file, |s| s.file.clone()),
            written: r.written,
            dropped: r.dropped,
            error: r.error.map(|e| e.to_string()),
        }
    }
}

/// The domain id from `ROS_DOMAIN_ID` (unset or empty: 0). ros2-client's
/// `Context::new()` ignores the variable.
pub fn domain_id_from_env() -> Result<u16, RosError> {
    match std::env::var("ROS_DOMAIN_ID") {
        Err(_) => Ok(0),
        Ok(s) if s.trim().is_empty() => Ok(0),
        Ok(s) => s.trim().parse::<u16>().ok().filter(|&d| d <= 232).ok_or(RosError::DomainId(s)),
    }
}

/// `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` (Jazzy's way to keep DDS on this machine).
fn localhost_from_env() -> bool {
    std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE").is_ok_and(|v| v.eq_ignore_ascii_case("LOCALHOST"))
}

/// A ROS context on its own DDS participant in `domain_id`; `localhost`:
/// on the loopback interface only (no traffic leaves the machine).
fn context(domain_id: u16, localhost: bool) -> Result<Context, RosError> {
    let mut builder = DomainParticipantBuilder::new(domain_id);
    if localhost {
        builder = builder.with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)]);
    }
    let participant = builder.build().map_err(setup("DDS participant"))?;
    Context::from_domain_participant(participant).map_err(setup("ROS context"))
}

fn setup<E: std::fmt::Display>(what: &str) -> impl FnOnce(E) -> RosError + '_ {
    move |e| RosError::Setup(format!("{what}: {e}"))
}

/// Reliable, volatile, keep-last `depth`; `publish` waits at most 100 ms.
fn qos(durability: Durability, depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability(Reliability::Reliable { when_full: WhenFull::Wait(Duration::from_millis(100)) })
        .durability(durability)
        .history(History::KeepLast { depth })
}

struct Publishers {
    fragments: ros2_client::Publisher<msgs::FragmentArray>,
    events: ros2_client::Publisher<msgs::FractureEvent>,
    tf: ros2_client::Publisher<msgs::TFMessage>,
    tf_static: ros2_client::Publisher<msgs::TFMessage>,
    clock: ros2_client::Publisher<msgs::Clock>,
    diagnostics: ros2_client::Publisher<msgs::DiagnosticArray>,
}

/// Rate at which the marker thread sends geometry, bytes/s. A burst of
/// marker messages (a shattered tile: 256 fragments, a few MB) overflows a
/// Fast DDS reader's socket receive buffer on Linux defaults (208 KiB); the
/// lost DATAFRAGs of the samples sent during the burst took seconds to
/// repair, or did not arrive. Measured with the graph test
/// (tests/it/ros.rs, rclpy peer): when markers and state shared one queue,
/// the FragmentArray published right after the burst missed its 0.5 s in 3
/// of 6 runs, and in none of 5 with `net.core.rmem_default` = 4 MiB. At
/// 16 MB/s a 128 kB message is followed by an 8 ms pause.
pub const MARKER_BYTES_PER_S: f64 = 16e6;

/// The simulation thread's side of the two publishing queues: small state
/// messages (fragments, /tf, events, /clock, diagnostics) and geometry
/// (one step's marker messages as a batch, paced, bounded in bytes), so
/// that a burst of geometry never delays state.
#[derive(Clone)]
struct Outbox {
    state: SyncSender<Outgoing>,
    geometry: SyncSender<Vec<msgs::MarkerArray>>,
    /// Bytes of the batches in `geometry` (the marker thread subtracts
    /// what it took).
    queued: Arc<AtomicUsize>,
    /// `markers` has a subscriber (the executor polls the graph).
    markers_wanted: Arc<AtomicBool>,
}

impl Outbox {
    /// Hands a state message over without blocking (`wait`: waiting for
    /// room, lossless); counts a drop if it could not.
    fn send(&self, m: Outgoing, counters: &Counters, wait: bool) {
        let r =
            if wait { self.state.send(m).map_err(|_| ()) } else { self.state.try_send(m).map_err(|_| ()) };
        if r.is_err() {
            Counters::inc(&counters.dropped);
        }
    }

    /// Hands one step's marker messages over, all or none, within
    /// [`MAX_QUEUED_MARKER_BYTES`] (`wait`: waiting for room). Returns
    /// whether they were queued; counts their messages as dropped if not.
    fn send_markers(&self, batch: Vec<msgs::MarkerArray>, counters: &Counters, wait: bool) -> bool {
        if batch.is_empty() {
            return true;
        }
        let bytes: usize = batch.iter().map(crate::session::marker_array_bytes).sum();
        let n = batch.len() as u64;
        let fits = || {
            let q = self.queued.load(Ordering::Acquire);
            q == 0 || q + bytes <= MAX_QUEUED_MARKER_BYTES
        };
        if wait {
            while !fits() {
                thread::sleep(Duration::from_millis(1));
            }
        }
        let ok = fits() && {
            self.queued.fetch_add(bytes, Ordering::AcqRel);
            let r = if wait {
                self.geometry.send(batch).map_err(|_| ())
            } else {
                self.geometry.try_send(batch).map_err(|_| ())
            };
            if r.is_err() {
                self.queued.fetch_sub(bytes, Ordering::AcqRel);
            }
            r.is_ok()
        };
        if !ok {
            counters.dropped.fetch_add(n, Ordering::Relaxed);
        }
        ok
    }
}

fn publisher<M: Serialize>(
    node: &mut Node,
    topic: &str,
    pkg: &str,
    ty: &str,
    q: QosProfile,
) -> Result<ros2_client::Publisher<M>, RosError> {
    let (ns, base) = args::Names::split(topic);
    let name = Name::new(&ns, &base).map_err(setup(topic))?;
    let t = node.create_topic(&name, MessageTypeName::new(pkg, ty), &q).map_err(setup(topic))?;
    node.create_publisher::<M>(&t, Some(q)).map_err(setup(topic))
}

/// Counts a publish result; warns at most once a second.
fn tally(r: Result<(), String>, counters: &Counters, warned: &mut Option<Instant>) {
    match r {
        Ok(()) => Counters::inc(&counters.published),
        Err(e) => {
            Counters::inc(&counters.publish_errors);
            if warned.is_none_or(|t: Instant| t.elapsed() > Duration::from_secs(1)) {
                tracing::warn!("publish failed: {e}");
                *warned = Some(Instant::now());
            }
        }
    }
}

/// The state publishing thread: everything but markers, in order.
fn publish_loop(p: Publishers, rx: Receiver<Outgoing>, counters: Arc<Counters>) {
    let mut warned = None::<Instant>;
    for m in rx {
        let r = match m {
            Outgoing::Fragments(m) => p.fragments.publish(m).map_err(|e| e.to_string()),
            Outgoing::Event(m) => p.events.publish(m).map_err(|e| e.to_string()),
            Outgoing::Tf(m) => p.tf.publish(m).map_err(|e| e.to_string()),
            Outgoing::TfStatic(m) => p.tf_static.publish(m).map_err(|e| e.to_string()),
            Outgoing::Clock(m) => p.clock.publish(m).map_err(|e| e.to_string()),
            Outgoing::Diagnostics(m) => p.diagnostics.publish(m).map_err(|e| e.to_string()),
            Outgoing::Markers(_) => Err("a marker message on the state queue".into()),
        };
        tally(r, &counters, &mut warned);
    }
}

/// The geometry publishing thread: marker batches, in order, at most
/// [`MARKER_BYTES_PER_S`]. Batches waiting behind a later snapshot are
/// skipped: the snapshot redraws the whole scene.
fn marker_loop(
    p: &ros2_client::Publisher<msgs::MarkerArray>,
    rx: Receiver<Vec<msgs::MarkerArray>>,
    queued: Arc<AtomicUsize>,
    counters: Arc<Counters>,
) {
    let mut warned = None::<Instant>;
    let mut next = Instant::now();
    let mut pending = std::collections::VecDeque::new();
    loop {
        if pending.is_empty() {
            match rx.recv() {
                Ok(b) => pending.push_back(b),
                Err(_) => break,
            }
        }
        pending.extend(rx.try_iter());
        if let Some(last) = pending.iter().rposition(|b| b.first().is_some_and(crate::session::is_snapshot)) {
            for old in pending.drain(..last) {
                let bytes: usize = old.iter().map(crate::session::marker_array_bytes).sum();
                queued.fetch_sub(bytes, Ordering::AcqRel);
                counters.superseded.fetch_add(old.len() as u64, Ordering::Relaxed);
            }
        }
        let Some(batch) = pending.pop_front() else { continue };
        for m in batch {
            let now = Instant::now();
            if next > now {
                thread::sleep(next - now);
            }
            let bytes = crate::session::marker_array_bytes(&m);
            tally(p.publish(m).map_err(|e| e.to_string()), &counters, &mut warned);
            queued.fetch_sub(bytes, Ordering::AcqRel);
            next = Instant::now().max(next) + Duration::from_secs_f64(bytes as f64 / MARKER_BYTES_PER_S);
        }
    }
}

/// How simulated time advances.
#[derive(Debug, Clone)]
enum Pace {
    /// One step per step period of wall time (stamps: wall time).
    RealTime,
    /// Steps follow `/clock` (ns since its epoch; 0: no clock yet).
    SimTime(Arc<AtomicU64>),
    /// Steps back to back; the node publishes `/clock` (stamps: from 0).
    Fast,
}

/// Requests to the simulation thread from the executor.
enum Control {
    /// New parameter values (validated).
    Params(Box<SessionParams>),
    /// Restore the scene (`~/reset`); the reply says how it went.
    Reset(smol::channel::Sender<Result<String, String>>),
    /// A new scene (`/robot_description`).
    Scene(Box<crate::scene::Scene>),
}

/// What the simulation thread needs besides its channels.
struct SimSetup {
    scene: crate::scene::Scene,
    config: Config,
    params: SessionParams,
    pace: Pace,
    /// The shell cache of `config` (one for the node's lifetime: a reset or
    /// a new `/robot_description` takes its shells from it).
    shells: std::sync::Arc<dyn crate::pipeline::ShellStore>,
    /// The node's stop flag: it also abandons a running spring window, so
    /// that a signal stops the node within a substep, not a window.
    stop: Arc<AtomicBool>,
}

fn build_session(setup: &SimSetup) -> Result<Session, Error> {
    let t = Instant::now();
    let mut p = setup.params.clone();
    match setup.pace {
        Pace::RealTime => p.epoch = wall_now(),
        Pace::SimTime(_) | Pace::Fast => p.epoch = 0.0,
    }
    if let Pace::Fast = setup.pace {
        p.clock = true;
    }
    let mut s = Session::with_store(&setup.scene, &setup.config, &p, setup.shells.clone())?;
    s.world.set_interrupt(Some(setup.stop.clone()));
    tracing::info!(
        "scene '{}' ready in {:.2} s: objects {}",
        setup.scene.name,
        t.elapsed().as_secs_f64(),
        s.object_names().join(", ")
    );
    Ok(s)
}

/// Hands one step's messages to the publishing threads: state messages
/// one by one, markers as one batch (all or none). `wait`: lossless,
/// waiting for room. If the markers were dropped, the session sends a
/// snapshot at its next step.
fn dispatch(session: &mut Session, msgs: Vec<Outgoing>, out: &Outbox, counters: &Counters, wait: bool) {
    let mut batch = vec![];
    for m in msgs {
        match m {
            Outgoing::Markers(m) => batch.push(m),
            m => out.send(m, counters, wait),
        }
    }
    if !out.send_markers(batch, counters, wait) {
        session.resync_markers();
    }
}

/// Publishes a new session's latched state (its first marker message
/// clears what an earlier scene drew), waiting for queue space: it is what
/// late subscribers need.
fn announce(session: &mut Session, out: &Outbox, counters: &Counters, rec: &mut Option<Rec>) {
    let msgs = session.start();
    let t_ns = session.stamp().nanos();
    if let Some(r) = rec.as_mut() {
        for m in &msgs {
            r.outgoing(m, t_ns);
        }
    }
    dispatch(session, msgs, out, counters, true);
}

/// The `shatter: transport` diagnostic status: what the node's DDS side
/// and its recording dropped or failed (WARN once anything was lost).
fn transport_status(
    c: &Counters,
    rec: Option<&Rec>,
    latency: &latency::LatencySummary,
) -> msgs::DiagnosticStatus {
    let ld = |a: &AtomicU64| a.load(Ordering::Relaxed);
    let kv = |k: &str, v: String| msgs::KeyValue { key: k.into(), value: v };
    let lost = ld(&c.undecodable) + ld(&c.dropped) + ld(&c.publish_errors);
    let mut values = vec![
        kv("undecodable_or_queue_full_inputs", ld(&c.undecodable).to_string()),
        kv("dropped_outgoing", ld(&c.dropped).to_string()),
        kv("superseded_markers", ld(&c.superseded).to_string()),
        kv("published", ld(&c.published).to_string()),
        kv("publish_errors", ld(&c.publish_errors).to_string()),
        kv("impacts_timed", latency.count.to_string()),
        kv("impact_to_fragments_p50_ms", format!("{:.3}", latency.p50_ms)),
        kv("impact_to_fragments_p99_ms", format!("{:.3}", latency.p99_ms)),
        kv("impact_to_fragments_max_ms", format!("{:.3}", latency.max_ms)),
    ];
    let failed = rec.is_some_and(|r| r.recorder.failed());
    if let Some(r) = rec {
        values.push(kv("recording", r.file.display().to_string()));
        values.push(kv("recording_failed", failed.to_string()));
    }
    msgs::DiagnosticStatus {
        level: if failed {
            msgs::DiagnosticStatus::ERROR
        } else if lost > 0 {
            msgs::DiagnosticStatus::WARN
        } else {
            msgs::DiagnosticStatus::OK
        },
        name: "shatter: transport".into(),
        message: if failed {
            "recording stopped by an error".into()
        } else if lost > 0 {
            format!("{lost} messages lost (see values)")
        } else {
            "nothing lost".into()
        },
        hardware_id: String::new(),
        values,
    }
}

/// What the simulation thread ends with: the object names, the counters and
/// the impact latencies.
type SimResult = Result<(Vec<String>, Stats, latency::LatencySummary), Error>;

/// The simulation thread's loop: a [`Session`] stepped at `setup.pace`.
/// Inputs are taken at step boundaries. In real time, a step that takes
/// longer than its period (a fracture window: seconds for the glass) delays
/// the next, and the stamps' epoch moves by the lag so that stamps stay
/// close to wall time (RViz keeps 10 s of /tf).
fn sim_loop(
    mut setup: SimSetup,
    inputs: Receiver<(Input, Instant)>,
    control: Receiver<Control>,
    out: Outbox,
    counters: Arc<Counters>,
    stop: Arc<AtomicBool>,
    mut rec: Option<Rec>,
) -> (SimResult, Option<RecordingReport>) {
    let r = sim_loop_inner(&mut setup, inputs, control, out, counters, stop, &mut rec);
    (r, rec.map(Rec::finish))
}

fn sim_loop_inner(
    setup: &mut SimSetup,
    inputs: Receiver<(Input, Instant)>,
    control: Receiver<Control>,
    out: Outbox,
    counters: Arc<Counters>,
    stop: Arc<AtomicBool>,
    rec: &mut Option<Rec>,
) -> SimResult {
    let mut session = build_session(setup)?;
    let names = session.object_names();
    // Sim time: the latched state goes out once the clock has started (its
    // stamps are clock times).
    let mut announced = false;
    if !matches!(setup.pace, Pace::SimTime(_)) {
        announce(&mut session, &out, &counters, rec);
        announced = true;
    }
    let mut totals = Stats::default();
    let mut latency = latency::Latency::default();
    let mut next = Instant::now();
    let mut clock0: Option<u64> = None;
    while !stop.load(Ordering::Relaxed) {
        while let Ok(c) = control.try_recv() {
            match c {
                Control::Params(p) => {
                    let epoch = session.params.epoch;
                    let clock = session.params.clock;
                    session.params = SessionParams { epoch, clock, ..*p.clone() };
                    setup.params = *p;
                    session.world.params = WorldParams {
                        rigid: session.world.params.rigid.clone(),
                        ..setup.params.world.clone()
                    };
                }
                Control::Reset(reply) => {
                    let r = build_session(setup).map(|mut s| {
                        totals += session.stats();
                        announce(&mut s, &out, &counters, rec);
                        session = s;
                        clock0 = None;
                        format!("scene '{}' restored", setup.scene.name)
                    });
                    let _ = reply.try_send(r.map_err(|e| e.to_string()));
                }
                Control::Scene(scene) => {
                    let old = std::mem::replace(&mut setup.scene, *scene);
                    match build_session(setup) {
                        Ok(mut s) => {
                            totals += session.stats();
                            announce(&mut s, &out, &counters, rec);
                            session = s;
                            clock0 = None;
                        }
                        Err(e) => {
                            tracing::error!("/robot_description rejected: {e}; keeping scene '{}'", old.name);
                            setup.scene = old;
                        }
                    }
                }
            }
        }
        // Sim time: step only while the clock is ahead of the session.
        if let Pace::SimTime(clock) = &setup.pace {
            let now = clock.load(Ordering::Relaxed);
            if now == 0 {
                thread::sleep(Duration::from_millis(5));
                continue;
            }
            let c0 = *clock0.get_or_insert_with(|| {
                session.params.epoch = now as f64 * 1e-9;
                now
            });
            if !announced {
                announce(&mut session, &out, &counters, rec);
                announced = true;
            }
            if ((now - c0.min(now)) as f64) * 1e-9 < session.time() + session.step_length() - 1e-9 {
                thread::sleep(Duration::from_millis(1));
                continue;
            }
        }
        while let Ok((m, at)) = inputs.try_recv() {
            let impact = matches!(m, Input::Impact(_));
            match session.submit(m) {
                Ok(()) if impact => latency.accepted(at),
                Ok(()) => {}
                Err(why) => session.warn_rejected(&why),
            }
        }
        // Markers cost nothing while nobody subscribes and nothing records.
        session.set_markers_wanted(rec.is_some() || out.markers_wanted.load(Ordering::Relaxed));
        let res = match session.step() {
            Ok(res) => res,
            Err(e @ Error::Interrupted { .. }) => {
                // The stop came during a hit: shut down as after any step.
                tracing::info!("{e}");
                break;
            }
            Err(e) => return Err(e),
        };
        if let Some(r) = rec.as_mut() {
            let t_in = session.stamp_at(res.start).nanos();
            for m in &res.inputs {
                r.input(m, t_in);
            }
        }
        let t_out = session.stamp().nanos();
        for (i, h) in &res.hits {
            tracing::info!(
                "'{}' hit ({}): {} splits, broke: {}, {} fragments, {:.2} s",
                session.world.objects[*i].name,
                h.against.as_deref().unwrap_or("impact"),
                h.splits,
                h.broke,
                h.fragments,
                h.wall_s
            );
        }
        // Catching up with /clock after a long step: periodic messages of
        // the intermediate steps are superseded by the next ones, so only
        // state changes (markers, events, and the /tf and fragments of a
        // step whose frames changed) go out until the session is level.
        // The graph test's peer missed the fragments of a hit for this: the
        // hit's own FragmentArray was skipped while the node caught up with
        // the seconds the hit took.
        let behind = match &setup.pace {
            Pace::SimTime(clock) => {
                let c = clock.load(Ordering::Relaxed) as f64 * 1e-9;
                c - session.params.epoch - session.time() > 2.0 * session.step_length()
            }
            _ => false,
        };
        let mut msgs = Vec::with_capacity(res.out.len());
        for mut m in res.out {
            if let Outgoing::Diagnostics(d) = &mut m {
                d.status.push(transport_status(&counters, rec.as_ref(), &latency.summary()));
            }
            let periodic = match m {
                Outgoing::Tf(_) | Outgoing::Fragments(_) => !res.changed,
                Outgoing::Clock(_) => true,
                _ => false,
            };
            if behind && periodic {
                continue;
            }
            if let Some(r) = rec.as_mut() {
                r.outgoing(&m, m.log_time_ns(t_out));
            }
            msgs.push(m);
        }
        let fragments = msgs.iter().any(|m| matches!(m, Outgoing::Fragments(_)));
        // Free-running, the publishers pace the simulation (lossless).
        dispatch(&mut session, msgs, &out, &counters, matches!(setup.pace, Pace::Fast));
        if fragments {
            latency.fragments_sent(Instant::now());
        }
        if let Pace::RealTime = setup.pace {
            let period = session.step_length();
            next += Duration::from_secs_f64(period);
            let now = Instant::now();
            if next > now {
                thread::sleep(next - now);
            } else {
                let lag = (now - next).as_secs_f64();
                if lag > 2.0 * period {
                    session.params.epoch += lag;
                    next = now;
                }
            }
        }
    }
    // Shutdown: the last state of every frame and fragment goes out (and
    // into the recording) before the publisher is closed.
    if announced {
        let stamp = session.stamp();
        let t_ns = stamp.nanos();
        for m in [Outgoing::Tf(session.tf(stamp, true)), Outgoing::Fragments(session.fragments(stamp))] {
            if let Some(r) = rec.as_mut() {
                r.outgoing(&m, t_ns);
            }
            out.send(m, &counters, true);
        }
    }
    totals += session.stats();
    let latency = latency.summary();
    if latency.count > 0 {
        tracing::info!(
            "impact to first FragmentArray: {} impacts, median {:.1} ms, p99 {:.1} ms, max {:.1} ms",
            latency.count,
            latency.p50_ms,
            latency.p99_ms,
            latency.max_ms
        );
    }
    Ok((names, totals, latency))
}

/// std_srvs/Trigger request (an empty ROS message carries one placeholder byte).
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize)]
pub struct TriggerRequest {
    /// rosidl's placeholder member of an empty message.
    pub structure_needs_at_least_one_member: u8,
}
impl ros2_client::Message for TriggerRequest {}

/// std_srvs/Trigger response.
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize)]
pub struct TriggerResponse {
    /// Whether the reset worked.
    pub success: bool,
    /// What happened.
    pub message: String,
}
impl ros2_client::Message for TriggerResponse {}

/// Runs `shatter node` until a signal (or `run_for`), then shuts down cleanly.
pub fn run(opts: &NodeOptionsArgs, config: &Config) -> Result<NodeReport, Error> {
    let t0 = Instant::now();
    let domain_id = domain_id_from_env()?;
    let ra = args::parse(&opts.ros_args).map_err(RosError::Args)?;
    let names = ra.names(&opts.name, "/").map_err(RosError::Args)?;
    // Parameters: the config's session section, the command line's flags,
    // then --params-file and -p (rclcpp's order).
    let mut session_params = opts.session.clone();
    let mut scene_path = opts.scene.clone();
    let mut fast = opts.fast;
    let mut use_sim_time = false;
    for (k, v) in ra.params_for(&names.node) {
        let bad = |what: &str| RosError::Param(format!("parameter '{k}': {what}"));
        match (k.as_str(), &v) {
            ("scene", args::Value::String(s)) => scene_path = Some(PathBuf::from(s)),
            ("fast", args::Value::Bool(b)) => fast = *b,
            ("use_sim_time", args::Value::Bool(b)) => use_sim_time = *b,
            ("scene" | "fast" | "use_sim_time", _) => return Err(bad("wrong type").into()),
            _ => {
                session_params =
                    params::apply(&session_params, &k, &params::from_arg(&v)).map_err(|e| bad(&e))?
            }
        }
    }
    if fast && use_sim_time {
        return Err(RosError::Param("fast and use_sim_time exclude each other".into()).into());
    }
    let localhost = opts.localhost || localhost_from_env();
    let scene_path = scene_path.unwrap_or_else(crate::app::default_scene);
    // Bad input fails before joining the graph; the world is built in the
    // simulation thread (seconds: a thick shell per object).
    let scene = crate::scene::load(&scene_path, config)?;
    if scene.breakables().next().is_none() {
        return Err(no_breakables(&scene_path).into());
    }

    let context = context(domain_id, localhost)?;

    // Parameters served to `ros2 param`: validated against the whole set;
    // accepted values go to the simulation thread.
    let shared = Arc::new(std::sync::Mutex::new(session_params.clone()));
    let (ctl_tx, ctl_rx) = mpsc::channel::<Control>();
    let mut options = NodeOptions::new()
        .enable_rosout(true)
        .declare_parameter("use_sim_time", ParameterValue::Boolean(use_sim_time))
        .declare_parameter("scene", ParameterValue::String(scene_path.display().to_string()))
        .declare_parameter("fast", ParameterValue::Boolean(fast));
    for (k, v) in params::flatten(&session_params) {
        options = options.declare_parameter(&k, v);
    }
    let fixed = [
        ("use_sim_time", ParameterValue::Boolean(use_sim_time)),
        ("scene", ParameterValue::String(scene_path.display().to_string())),
        ("fast", ParameterValue::Boolean(fast)),
    ];
    let vshared = shared.clone();
    let ashared = shared.clone();
    let actl = std::sync::Mutex::new(ctl_tx.clone());
    options = options
        .parameter_validator(Box::new(move |name, value| match name {
            "use_sim_time" | "scene" | "fast" => {
                if fixed.iter().any(|(k, v)| *k == name && v == value) {
                    Ok(())
                } else {
                    Err(format!("'{name}' is read-only (a startup setting)"))
                }
            }
            _ => {
                let cur = vshared.lock().map_err(|e| e.to_string())?.clone();
                params::apply(&cur, name, value).map(|_| ())
            }
        }))
        .parameter_set_action(Box::new(move |name, value| {
            if matches!(name, "use_sim_time" | "scene" | "fast") {
                return Ok(());
            }
            let mut cur = ashared.lock().map_err(|e| e.to_string())?;
            if params::READ_ONLY.contains(&name) {
                // Declaring it (at node creation) sets the value it has.
                let same = params::flatten(&cur).iter().any(|(k, v)| k == name && v == value);
                return if same {
                    Ok(())
                } else {
                    Err(format!("'{name}' is read-only: set it at start (--params-file, -p)"))
                };
            }
            let next = params::apply(&cur, name, value)?;
            *cur = next.clone();
            if params::NEED_RESET.iter().any(|p| name.starts_with(p)) {
                tracing::info!("parameter '{name}' takes effect at the next ~/reset");
            }
            actl.lock()
                .map_err(|e| e.to_string())?
                .send(Control::Params(Box::new(next)))
                .map_err(|e| e.to_string())
        }));
    let mut node = context
        .new_node(NodeName::new(&names.namespace, &names.node).map_err(setup("node name"))?, options)
        .map_err(setup("node"))?;

    let resolve = |n: &str| names.resolve(n).map_err(RosError::Args);
    let volatile = qos(Durability::Volatile, 10);
    let latched = qos(Durability::TransientLocal, 10);
    let markers_topic = resolve("markers")?;
    let markers = Arc::new(publisher::<msgs::MarkerArray>(
        &mut node,
        &markers_topic,
        "visualization_msgs",
        "MarkerArray",
        qos(Durability::TransientLocal, session_params.marker_history),
    )?);
    let pubs = Publishers {
        fragments: publisher(
            &mut node,
            &resolve("fragments")?,
            "shatter",
            "FragmentArray",
            volatile.clone(),
        )?,
        events: publisher(
            &mut node,
            &resolve("fracture_events")?,
            "shatter",
            "FractureEvent",
            volatile.clone(),
        )?,
        tf: publisher(&mut node, &resolve("/tf")?, "tf2_msgs", "TFMessage", volatile.clone())?,
        tf_static: publisher(&mut node, &resolve("/tf_static")?, "tf2_msgs", "TFMessage", latched.clone())?,
        clock: publisher(&mut node, &resolve("/clock")?, "rosgraph_msgs", "Clock", volatile.clone())?,
        diagnostics: publisher(
            &mut node,
            &resolve("/diagnostics")?,
            "diagnostic_msgs",
            "DiagnosticArray",
            volatile.clone(),
        )?,
    };
    let impacts =
        subscription::<msgs::Impact>(&mut node, &resolve("impacts")?, "shatter", "Impact", &volatile)?;
    let projectiles = subscription::<msgs::Projectile>(
        &mut node,
        &resolve("projectiles")?,
        "shatter",
        "Projectile",
        &volatile,
    )?;
    let contacts = subscription::<msgs::Contacts>(
        &mut node,
        &resolve("contacts")?,
        "ros_gz_interfaces",
        "Contacts",
        &volatile,
    )?;
    let description = subscription::<msgs::StringMsg>(
        &mut node,
        &resolve("/robot_description")?,
        "std_msgs",
        "String",
        &qos(Durability::TransientLocal, 1),
    )?;
    let best_effort = QosProfile::publisher_default()
        .reliability(Reliability::BestEffort)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 1 });
    let clock_sub = if use_sim_time {
        Some(subscription::<msgs::Clock>(
            &mut node,
            &resolve("/clock")?,
            "rosgraph_msgs",
            "Clock",
            &best_effort,
        )?)
    } else {
        None
    };
    let service_qos = qos(Durability::Volatile, 10);
    let reset_name = resolve("~/reset")?;
    let (rns, rbase) = args::Names::split(&reset_name);
    let reset = node
        .create_server::<TriggerRequest, TriggerResponse>(
            ServiceMapping::Enhanced,
            &Name::new(&rns, &rbase).map_err(setup("~/reset"))?,
            &ServiceTypeName::new("std_srvs", "Trigger"),
            service_qos.clone(),
            service_qos,
        )
        .map_err(setup("~/reset"))?;

    let stop = Arc::new(AtomicBool::new(false));
    let (sig_tx, sig_rx) = smol::channel::bounded::<()>(1);
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || {
            stop.store(true, Ordering::Relaxed);
            let _ = sig_tx.try_send(());
        })
        .map_err(|e| RosError::Signal(e.to_string()))?;
    }

    let counters = Arc::new(Counters::default());
    let (state_tx, state_rx) = mpsc::sync_channel::<Outgoing>(opts.queue.max(1));
    let (geometry_tx, geometry_rx) = mpsc::sync_channel::<Vec<msgs::MarkerArray>>(opts.queue.max(1));
    let queued = Arc::new(AtomicUsize::new(0));
    let markers_wanted = Arc::new(AtomicBool::new(false));
    let out_tx = Outbox {
        state: state_tx,
        geometry: geometry_tx,
        queued: queued.clone(),
        markers_wanted: markers_wanted.clone(),
    };
    let (in_tx, in_rx) = mpsc::sync_channel::<(Input, Instant)>(256);
    let pc = counters.clone();
    let publisher_thread = thread::Builder::new()
        .name("shatter-publish".into())
        .spawn(move || publish_loop(pubs, state_rx, pc))
        .map_err(|e| RosError::Thread(e.to_string()))?;
    let mc = counters.clone();
    let marker_thread = thread::Builder::new()
        .name("shatter-markers".into())
        .spawn({
            let markers = markers.clone();
            move || marker_loop(&markers, geometry_rx, queued, mc)
        })
        .map_err(|e| RosError::Thread(e.to_string()))?;
    let clock_ns = Arc::new(AtomicU64::new(0));
    let pace = if fast {
        Pace::Fast
    } else if use_sim_time {
        Pace::SimTime(clock_ns.clone())
    } else {
        Pace::RealTime
    };
    // The recording starts before the simulation (a bad path is an error
    // now, not a lost experiment later).
    let rec = match &opts.record {
        None => None,
        Some(path) => {
            let wopts = crate::bag::WriterOptions { atomic: false, ..Default::default() };
            let recorder = crate::bag::Recorder::start(path, &wopts, 4096)?;
            let mut topics = std::collections::BTreeMap::new();
            for t in [
                "fragments",
                "fracture_events",
                "/tf",
                "/tf_static",
                "markers",
                "/clock",
                "impacts",
                "projectiles",
                "contacts",
            ] {
                topics.insert(t, resolve(t)?);
            }
            tracing::info!("recording to {}", path.display());
            Some(Rec { recorder, file: path.clone(), topics, warned: false })
        }
    };
    let shells = crate::cache::open(config);
    let sim_setup =
        SimSetup { scene, config: config.clone(), params: session_params, pace, shells, stop: stop.clone() };
    let (sc, ss) = (counters.clone(), stop.clone());
    let sim_thread = thread::Builder::new()
        .name("shatter-sim".into())
        .spawn(move || sim_loop(sim_setup, in_rx, ctl_rx, out_tx, sc, ss, rec))
        .map_err(|e| RosError::Thread(e.to_string()))?;

    tracing::info!(
        "node '{}{}{}' up on domain {domain_id}{}",
        if names.namespace == "/" { "" } else { &names.namespace },
        "/",
        names.node,
        if localhost { " (loopback only)" } else { "" },
    );
    let executor = smol::LocalExecutor::new();
    let logger = format!("{}.{}", names.namespace.trim_matches('/').replace('/', "."), names.node);
    let rosout = rosout::Forwarder::start(&node, logger.trim_start_matches('.').to_string());
    let spinner = node.spinner().map_err(setup("spinner"))?;
    executor
        .spawn(async move {
            if let Err(e) = spinner.spin().await {
                tracing::warn!("spinner stopped: {e}");
            }
        })
        .detach();
    let receive_impacts = forward(&impacts, &in_tx, &counters, Input::Impact);
    let receive_projectiles = forward(&projectiles, &in_tx, &counters, Input::Projectile);
    let receive_contacts = forward(&contacts, &in_tx, &counters, Input::Contacts);
    let dctl = ctl_tx.clone();
    let base_dir = std::env::current_dir().unwrap_or_default();
    let receive_description = async {
        let mut stream = std::pin::pin!(description.async_stream());
        while let Some(r) = stream.next().await {
            match r {
                Ok((m, _)) => {
                    match crate::scene::load_urdf_str("robot_description", &m.data, &base_dir, config) {
                        Ok(sc) if sc.breakables().next().is_some() => {
                            tracing::info!("/robot_description: loading '{}'", sc.name);
                            let _ = dctl.send(Control::Scene(Box::new(sc)));
                        }
                        Ok(sc) => {
                            tracing::warn!("/robot_description '{}' has no breakable link; ignored", sc.name)
                        }
                        Err(e) => tracing::error!("/robot_description rejected: {e}"),
                    }
                }
                Err(e) => tracing::warn!("undecodable /robot_description: {e}"),
            }
        }
        "robot_description ended".to_string()
    };
    let cns = clock_ns.clone();
    let receive_clock = async {
        if let Some(sub) = &clock_sub {
            let mut stream = std::pin::pin!(sub.async_stream());
            while let Some(r) = stream.next().await {
                if let Ok((m, _)) = r {
                    let t = m.clock.nanos();
                    cns.fetch_max(t.max(1), Ordering::Relaxed);
                }
            }
        }
        std::future::pending::<String>().await
    };
    let rctl = ctl_tx.clone();
    let serve_reset = async {
        let mut stream = std::pin::pin!(reset.receive_request_stream());
        while let Some(r) = stream.next().await {
            let Ok((id, _req)) = r else { continue };
            let (tx, rx) = smol::channel::bounded(1);
            let resp = match rctl.send(Control::Reset(tx)) {
                Err(_) => TriggerResponse { success: false, message: "simulation not running".into() },
                Ok(()) => match rx.recv().await {
                    Ok(Ok(message)) => TriggerResponse { success: true, message },
                    Ok(Err(message)) => TriggerResponse { success: false, message },
                    Err(_) => TriggerResponse { success: false, message: "simulation stopped".into() },
                },
            };
            if let Err(e) = reset.async_send_response(id, resp).await {
                tracing::warn!("~/reset: cannot answer: {e:?}");
            }
        }
        "reset service ended".to_string()
    };
    let signal = async {
        let _ = sig_rx.recv().await;
        "signal".to_string()
    };
    let timeout = async {
        match opts.run_for {
            Some(s) => {
                smol::Timer::after(Duration::from_secs_f64(s.max(0.0))).await;
                "timeout".to_string()
            }
            None => std::future::pending().await,
        }
    };
    let sim_watch = async {
        // The simulation thread ending on its own (an error) stops the node
        // too. Meanwhile: whether `markers` has subscribers (without any,
        // the simulation builds no geometry).
        // ros2-client logs an ERROR for a publisher's matched count until
        // its first reader has matched: ask the discovered readers of the
        // topic first (by name, any QoS), and the matched count only then.
        while !sim_thread.is_finished() {
            let wanted =
                node.subscription_count(&markers_topic) > 0 && markers.get_subscription_count(&node) > 0;
            markers_wanted.store(wanted, Ordering::Relaxed);
            smol::Timer::after(Duration::from_millis(50)).await;
        }
        "simulation ended".to_string()
    };
    use smol::future::or;
    let inputs = or(
        or(or(receive_impacts, receive_projectiles), receive_contacts),
        or(receive_description, receive_clock),
    );
    let stopped_by =
        smol::block_on(executor.run(or(or(signal, timeout), or(or(inputs, serve_reset), sim_watch))));
    tracing::info!("shutting down ({stopped_by})");
    stop.store(true, Ordering::Relaxed);
    let (sim_result, recording) =
        sim_thread.join().map_err(|_| RosError::Thread("simulation thread panicked".into()))?;
    if let Some(r) = &recording {
        match &r.error {
            None => tracing::info!("recorded {} messages to {}", r.written, r.file.display()),
            Some(e) => tracing::error!("the recording stopped: {e}"),
        }
    }
    publisher_thread.join().map_err(|_| RosError::Thread("publishing thread panicked".into()))?;
    marker_thread.join().map_err(|_| RosError::Thread("marker thread panicked".into()))?;
    // The node first (its drop stops the spinner, still owned by the
    // executor), then the executor, then the DDS participant.
    drop(rosout);
    drop((impacts, projectiles, contacts, description, clock_sub, reset, markers));
    drop(node);
    drop(executor);
    drop(context);
    let c = &counters;
    let ld = |a: &AtomicU64| a.load(Ordering::Relaxed);
    let (objects, stats, impact_latency) = sim_result.as_ref().map(|r| r.clone()).unwrap_or_default();
    let report = NodeReport {
        domain_id,
        node: format!("{}/{}", if names.namespace == "/" { "" } else { &names.namespace }, names.node),
        objects,
        stats,
        impact_latency,
        undecodable: ld(&c.undecodable),
        dropped: ld(&c.dropped),
        superseded: ld(&c.superseded),
        published: ld(&c.published),
        publish_errors: ld(&c.publish_errors),
        stopped_by: match &sim_result {
            Ok(_) => stopped_by,
            Err(e) => format!("error: {e}"),
        },
        recording,
        wall_s: t0.elapsed().as_secs_f64(),
    };
    sim_result.map(|_| report)
}

fn no_breakables(path: &std::path::Path) -> crate::scene::SceneError {
    crate::scene::SceneError::Urdf {
        path: path.to_path_buf(),
        line: None,
        message: "no breakable link with geometry".into(),
    }
}

fn subscription<M: 'static + serde::de::DeserializeOwned>(
    node: &mut Node,
    full: &str,
    pkg: &str,
    ty: &str,
    q: &QosProfile,
) -> Result<ros2_client::Subscription<M>, RosError> {
    let (ns, base) = args::Names::split(full);
    let name = Name::new(&ns, &base).map_err(setup(full))?;
    let t = node.create_topic(&name, MessageTypeName::new(pkg, ty), q).map_err(setup(full))?;
    node.create_subscription::<M>(&t, Some(q.clone())).map_err(setup(full))
}

/// Wall time now since the Unix epoch, s.
fn wall_now() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

/// Forwards the samples of `sub` to the simulation as inputs (`wrap`);
/// undecodable samples and a full input queue are counted and warned about
/// (at most once a second).
async fn forward<M: 'static + serde::de::DeserializeOwned>(
    sub: &ros2_client::Subscription<M>,
    tx: &SyncSender<(Input, Instant)>,
    counters: &Counters,
    wrap: fn(M) -> Input,
) -> String {
    let mut warned = None::<Instant>;
    let mut stream = std::pin::pin!(sub.async_stream());
    while let Some(r) = stream.next().await {
        let why = match r {
            Ok((m, _info)) => match tx.try_send((wrap(m), Instant::now())) {
                Ok(()) => continue,
                Err(_) => "input queue full".to_string(),
            },
            Err(e) => format!("undecodable message: {e}"),
        };
        Counters::inc(&counters.undecodable);
        if warned.is_none_or(|t: Instant| t.elapsed() > Duration::from_secs(1)) {
            tracing::warn!("input dropped: {why}");
            warned = Some(Instant::now());
        }
    }
    "subscription ended".to_string()
}
