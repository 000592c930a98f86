//! `shatter node`: the ROS 2 node, through ros2-client (the only module that
//! knows it). The simulation is a [`crate::session::Session`] (no ROS in
//! it): this module only moves its inputs and outputs over DDS.
//!
//! Threads and tasks:
//! - the main thread runs a local `smol` executor: the node's spinner, the
//!   `impacts` and `projectiles` subscriptions (forwarded to the simulation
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
//! `/projectiles` (in, shatter/Projectile), `/fragments`
//! (shatter/FragmentArray), `/fracture_events` (shatter/FractureEvent),
//! `/tf` (tf2_msgs/TFMessage), `/tf_static` (tf2_msgs/TFMessage, transient
//! local), `/markers` (visualization_msgs/MarkerArray, transient local,
//! keep-last [`MARKER_HISTORY`]). Every QoS is set explicitly: ros2-client's
//! defaults (keep-last 1, best-effort readers) match neither RViz nor rclpy.

use std::{
    net::{IpAddr, Ipv4Addr},
    path::PathBuf,
    sync::{
        atomic::{AtomicBool, AtomicU64, Ordering},
        mpsc::{self, Receiver, SyncSender, TrySendError},
        Arc,
    },
    thread,
    time::{Duration, Instant},
};

use ros2_client::{
    dds::rustdds::DomainParticipantBuilder,
    qos::{Durability, History, Reliability, WhenFull},
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, QosProfile,
};
use serde::Serialize;
use smol::stream::StreamExt;

use crate::session::{Input, Outgoing, Session, SessionParams, Stats};
use crate::{config::Config, msgs, Error};

/// Transport counters of the node, readable from any thread.
#[derive(Debug, Default)]
pub struct Counters {
    /// Input samples that could not be decoded or did not fit the input queue.
    pub undecodable: AtomicU64,
    /// Outgoing messages dropped because the publishing queue was full.
    pub dropped: AtomicU64,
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

/// History depth of `/markers` (reliable, transient local), messages: marker
/// messages carry changes (an object's DELETEs and ADDs, in chunks of at
/// most [`crate::session::MAX_MARKER_BYTES`]), so a late subscriber needs all of them
/// since startup; 100 holds the bundled scene's startup markers and a few
/// fractures.
pub const MARKER_HISTORY: usize = 100;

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
}

/// Options of `shatter node`.
#[derive(Debug, Clone)]
pub struct NodeOptionsArgs {
    /// Scene (URDF or mesh); None: the bundled default scene.
    pub scene: Option<PathBuf>,
    /// Use only the loopback interface (127.0.0.1) for DDS.
    pub localhost: bool,
    /// Node name (in the root namespace).
    pub name: String,
    /// Simulation parameters.
    pub session: SessionParams,
    /// Capacity of the publishing queue, messages.
    pub queue: usize,
    /// Stop after this many seconds of wall time (None: until a signal).
    pub run_for: Option<f64>,
}

impl Default for NodeOptionsArgs {
    fn default() -> Self {
        NodeOptionsArgs {
            scene: None,
            localhost: false,
            name: "shatter".into(),
            session: SessionParams::default(),
            queue: 64,
            run_for: None,
        }
    }
}

/// What a node run did (printed as one JSON line at exit).
#[derive(Debug, Clone, Default, Serialize)]
pub struct NodeReport {
    /// DDS domain id used.
    pub domain_id: u16,
    /// Objects in the scene.
    pub objects: Vec<String>,
    /// What the simulation received, rejected and did.
    pub stats: Stats,
    /// Input samples that could not be decoded or found the input queue full.
    pub undecodable: u64,
    /// Outgoing messages dropped (publishing queue full).
    pub dropped: u64,
    /// Messages published.
    pub published: u64,
    /// Failed publications.
    pub publish_errors: u64,
    /// What stopped the node ("signal", "timeout", "error: ...").
    pub stopped_by: String,
    /// Wall time, s.
    pub wall_s: f64,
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
    markers: ros2_client::Publisher<msgs::MarkerArray>,
    clock: ros2_client::Publisher<msgs::Clock>,
}

fn publisher<M: Serialize>(
    node: &mut Node,
    topic: &str,
    pkg: &str,
    ty: &str,
    q: QosProfile,
) -> Result<ros2_client::Publisher<M>, RosError> {
    let name = Name::new("/", topic).map_err(setup(topic))?;
    let t = node.create_topic(&name, MessageTypeName::new(pkg, ty), &q).map_err(setup(topic))?;
    node.create_publisher::<M>(&t, Some(q)).map_err(setup(topic))
}

fn publish_loop(p: Publishers, rx: Receiver<Outgoing>, counters: Arc<Counters>) {
    let mut warned = None::<Instant>;
    for m in rx {
        let r = match m {
            Outgoing::Fragments(m) => p.fragments.publish(m).map_err(|e| e.to_string()),
            Outgoing::Event(m) => p.events.publish(m).map_err(|e| e.to_string()),
            Outgoing::Tf(m) => p.tf.publish(m).map_err(|e| e.to_string()),
            Outgoing::TfStatic(m) => p.tf_static.publish(m).map_err(|e| e.to_string()),
            Outgoing::Markers(m) => p.markers.publish(m).map_err(|e| e.to_string()),
            Outgoing::Clock(m) => p.clock.publish(m).map_err(|e| e.to_string()),
        };
        match r {
            Ok(()) => Counters::inc(&counters.published),
            Err(e) => {
                Counters::inc(&counters.publish_errors);
                if warned.is_none_or(|t: Instant| t.elapsed() > Duration::from_secs(1)) {
                    tracing::warn!("publish failed: {e}");
                    warned = Some(Instant::now());
                }
            }
        }
    }
}

/// Hands `m` to the publishing thread without blocking; counts a drop if the queue is full.
fn send(tx: &SyncSender<Outgoing>, m: Outgoing, counters: &Counters) {
    match tx.try_send(m) {
        Ok(()) => {}
        Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => Counters::inc(&counters.dropped),
    }
}

/// The simulation thread's loop: a [`Session`] stepped in real time.
/// Inputs are taken at step boundaries; a step that takes longer than its
/// period (a fracture window: seconds for the glass) delays the next, and
/// the stamps' epoch moves by the lag so that stamps stay close to wall
/// time (RViz keeps 10 s of /tf).
fn sim_loop(
    mut session: Session,
    inputs: Receiver<Input>,
    out: SyncSender<Outgoing>,
    counters: Arc<Counters>,
    stop: Arc<AtomicBool>,
) -> Result<Stats, Error> {
    // Startup state is what late subscribers need (transient local): wait
    // for queue space rather than drop it (no loop runs yet).
    for m in session.start() {
        if out.send(m).is_err() {
            Counters::inc(&counters.dropped);
        }
    }
    let period = session.step_length();
    let step = Duration::from_secs_f64(period);
    let mut next = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        while let Ok(m) = inputs.try_recv() {
            if let Err(why) = session.submit(m) {
                session.warn_rejected(&why);
            }
        }
        let res = session.step()?;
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
        for m in res.out {
            send(&out, m, &counters);
        }
        next += step;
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
    Ok(session.stats().clone())
}

/// Runs `shatter node` until a signal (or `run_for`), then shuts down cleanly.
pub fn run(opts: &NodeOptionsArgs, config: &Config) -> Result<NodeReport, Error> {
    let t0 = Instant::now();
    let domain_id = domain_id_from_env()?;
    let scene_path = opts.scene.clone().unwrap_or_else(crate::app::default_scene);
    // Bad input fails before joining the graph; the world is built in the
    // simulation thread (seconds: a thick shell per object).
    let scene = crate::scene::load(&scene_path, config)?;
    if scene.breakables().next().is_none() {
        return Err(Error::Scene(crate::scene::SceneError::Urdf {
            path: scene_path.clone(),
            line: None,
            message: "no breakable link with geometry".into(),
        }));
    }

    let mut builder = DomainParticipantBuilder::new(domain_id);
    if opts.localhost {
        builder = builder.with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)]);
    }
    let participant = builder.build().map_err(setup("DDS participant"))?;
    let context = Context::from_domain_participant(participant).map_err(setup("ROS context"))?;
    let mut node = context
        .new_node(
            NodeName::new("/", &opts.name).map_err(setup("node name"))?,
            NodeOptions::new().enable_rosout(false),
        )
        .map_err(setup("node"))?;

    let volatile = qos(Durability::Volatile, 10);
    let latched = qos(Durability::TransientLocal, 10);
    let pubs = Publishers {
        fragments: publisher(&mut node, "fragments", "shatter", "FragmentArray", volatile.clone())?,
        events: publisher(&mut node, "fracture_events", "shatter", "FractureEvent", volatile.clone())?,
        tf: publisher(&mut node, "tf", "tf2_msgs", "TFMessage", volatile.clone())?,
        tf_static: publisher(&mut node, "tf_static", "tf2_msgs", "TFMessage", latched.clone())?,
        markers: publisher(
            &mut node,
            "markers",
            "visualization_msgs",
            "MarkerArray",
            qos(Durability::TransientLocal, MARKER_HISTORY),
        )?,
        clock: publisher(&mut node, "clock", "rosgraph_msgs", "Clock", volatile.clone())?,
    };
    let topic = |node: &mut Node, name: &str, ty: &str| -> Result<_, RosError> {
        let n = Name::new("/", name).map_err(setup(name))?;
        node.create_topic(&n, MessageTypeName::new("shatter", ty), &volatile).map_err(setup(name))
    };
    let impacts_topic = topic(&mut node, "impacts", "Impact")?;
    let projectiles_topic = topic(&mut node, "projectiles", "Projectile")?;
    let impacts = node
        .create_subscription::<msgs::Impact>(&impacts_topic, Some(volatile.clone()))
        .map_err(setup("impacts"))?;
    let projectiles = node
        .create_subscription::<msgs::Projectile>(&projectiles_topic, Some(volatile.clone()))
        .map_err(setup("projectiles"))?;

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
    let (out_tx, out_rx) = mpsc::sync_channel::<Outgoing>(opts.queue.max(1));
    let (in_tx, in_rx) = mpsc::sync_channel::<Input>(256);
    let pc = counters.clone();
    let publisher_thread = thread::Builder::new()
        .name("shatter-publish".into())
        .spawn(move || publish_loop(pubs, out_rx, pc))
        .map_err(|e| RosError::Thread(e.to_string()))?;
    let (sc, ss) = (counters.clone(), stop.clone());
    let mut params = opts.session.clone();
    params.epoch = wall_now();
    let cfg = config.clone();
    let sim_thread = thread::Builder::new()
        .name("shatter-sim".into())
        .spawn(move || {
            let t = Instant::now();
            let session = Session::new(&scene, &cfg, &params)?;
            let names = session.object_names();
            tracing::info!("scene ready in {:.2} s: objects {}", t.elapsed().as_secs_f64(), names.join(", "));
            sim_loop(session, in_rx, out_tx, sc, ss).map(|stats| (names, stats))
        })
        .map_err(|e| RosError::Thread(e.to_string()))?;

    tracing::info!(
        "node '/{}' up on domain {domain_id}{}",
        opts.name,
        if opts.localhost { " (loopback only)" } else { "" },
    );
    let executor = smol::LocalExecutor::new();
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
        // The simulation thread ending on its own (an error) stops the node too.
        while !sim_thread.is_finished() {
            smol::Timer::after(Duration::from_millis(50)).await;
        }
        "simulation ended".to_string()
    };
    let receive = smol::future::or(receive_impacts, receive_projectiles);
    let stopped_by = smol::block_on(
        executor
            .run(smol::future::or(smol::future::or(signal, timeout), smol::future::or(receive, sim_watch))),
    );
    tracing::info!("shutting down ({stopped_by})");
    stop.store(true, Ordering::Relaxed);
    let sim_result = sim_thread.join().map_err(|_| RosError::Thread("simulation thread panicked".into()))?;
    publisher_thread.join().map_err(|_| RosError::Thread("publishing thread panicked".into()))?;
    // The node first (its drop stops the spinner, still owned by the
    // executor), then the executor, then the DDS participant.
    drop(impacts);
    drop(projectiles);
    drop(node);
    drop(executor);
    drop(context);
    let c = &counters;
    let ld = |a: &AtomicU64| a.load(Ordering::Relaxed);
    let (objects, stats) = sim_result.as_ref().map(|r| r.clone()).unwrap_or_default();
    let report = NodeReport {
        domain_id,
        objects,
        stats,
        undecodable: ld(&c.undecodable),
        dropped: ld(&c.dropped),
        published: ld(&c.published),
        publish_errors: ld(&c.publish_errors),
        stopped_by: match &sim_result {
            Ok(_) => stopped_by,
            Err(e) => format!("error: {e}"),
        },
        wall_s: t0.elapsed().as_secs_f64(),
    };
    sim_result.map(|_| report)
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
    tx: &SyncSender<Input>,
    counters: &Counters,
    wrap: fn(M) -> Input,
) -> String {
    let mut warned = None::<Instant>;
    let mut stream = std::pin::pin!(sub.async_stream());
    while let Some(r) = stream.next().await {
        let why = match r {
            Ok((m, _info)) => match tx.try_send(wrap(m)) {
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
