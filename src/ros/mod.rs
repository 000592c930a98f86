//! `shatter node`: the ROS 2 node, through ros2-client (the only module that
//! knows it).
//!
//! Threads and tasks:
//! - the main thread runs a local `smol` executor: the node's spinner, the
//!   `impacts` subscription (forwarded to the simulation through a bounded
//!   channel) and the shutdown signal (Ctrl-C, SIGTERM, SIGHUP), raced;
//! - a builder thread prepares every object's [`crate::pipeline::Breakable`]
//!   at startup (requested objects first);
//! - the simulation thread ([`sim::Sim`]) runs a fixed-step real-time loop:
//!   impacts are taken at step boundaries and handed, with the object's
//!   `Breakable`, to a fracture worker thread ([`sim::advance`]: the spring
//!   and fracture stages for the window; seconds of wall time for the
//!   glass), so /tf and `fragments` keep going out every `publish_period`;
//! - the publishing thread owns the publishers: `publish()` can block for
//!   100 ms on a slow reliable reader, so the simulation never calls it; it
//!   hands messages over a bounded channel and counts what it drops.
//!
//! Topics (absolute names, built here: ros2-client turns a relative name in
//! the root namespace into `rt//name`): `/impacts` (in, shatter/Impact),
//! `/fragments` (shatter/FragmentArray), `/fracture_events`
//! (shatter/FractureEvent), `/tf` (tf2_msgs/TFMessage), `/markers`
//! (visualization_msgs/MarkerArray, transient local, keep-last
//! [`MARKER_HISTORY`]). Every QoS is set explicitly: ros2-client's defaults
//! (keep-last 1, best-effort readers) match neither RViz nor rclpy.

pub mod sim;

use std::{
    net::{IpAddr, Ipv4Addr},
    path::PathBuf,
    sync::{
        atomic::{AtomicBool, Ordering},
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

use crate::{config::Config, msgs, Error};
pub use sim::{Counters, Outgoing, Rejected, SceneObject, Sim, SimParams};

/// History depth of `/markers` (reliable, transient local), messages: marker
/// messages carry changes (an object's DELETEs and ADDs, in chunks of at
/// most [`sim::MAX_MARKER_BYTES`]), so a late subscriber needs all of them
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
    /// Simulation tunables.
    pub sim: SimParams,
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
            sim: SimParams::default(),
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
    /// Impact messages received.
    pub impacts_received: u64,
    /// Impacts rejected (non-finite, out of bounds, unknown object or frame).
    pub impacts_rejected: u64,
    /// Impacts applied.
    pub impacts_applied: u64,
    /// Fracture events published.
    pub fractures: u64,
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
    markers: ros2_client::Publisher<msgs::MarkerArray>,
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
            Outgoing::Markers(m) => p.markers.publish(m).map_err(|e| e.to_string()),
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

/// The builder thread: builds every object, `wanted` ones first.
fn build_loop(
    objects: Vec<SceneObject>,
    wanted: Receiver<usize>,
    done: mpsc::Sender<(usize, Result<crate::pipeline::Breakable, Error>)>,
    stop: Arc<AtomicBool>,
) {
    let mut order: Vec<usize> = (0..objects.len()).collect();
    while !order.is_empty() && !stop.load(Ordering::Relaxed) {
        while let Ok(w) = wanted.try_recv() {
            if let Some(k) = order.iter().position(|&i| i == w) {
                let i = order.remove(k);
                order.insert(0, i);
            }
        }
        let i = order.remove(0);
        let t0 = Instant::now();
        let r = objects[i].build();
        tracing::info!("built '{}' in {:.2} s", objects[i].name, t0.elapsed().as_secs_f64());
        if done.send((i, r)).is_err() {
            return;
        }
    }
}

/// The simulation thread's loop.
fn sim_loop(
    mut sim: Sim,
    impacts: Receiver<msgs::Impact>,
    out: SyncSender<Outgoing>,
    counters: Arc<Counters>,
    stop: Arc<AtomicBool>,
) -> Result<(), Error> {
    let objects: Vec<SceneObject> = sim.objects.iter().map(|o| o.object.clone()).collect();
    let (want_tx, want_rx) = mpsc::channel();
    let (done_tx, done_rx) = mpsc::channel();
    let bstop = stop.clone();
    // Pure computations, never joined: a shutdown does not wait for a
    // build or a fracture window (seconds for the glass) to end.
    thread::Builder::new()
        .name("shatter-build".into())
        .spawn(move || build_loop(objects, want_rx, done_tx, bstop))
        .map_err(|e| RosError::Thread(e.to_string()))?;
    let (job_tx, job_rx) = mpsc::channel::<(usize, crate::pipeline::Breakable, sim::ValidImpact, f64)>();
    let (res_tx, res_rx) = mpsc::channel();
    thread::Builder::new()
        .name("shatter-fracture".into())
        .spawn(move || {
            for (i, mut b, v, window) in job_rx {
                let r = sim::advance(&mut b, &v, window);
                if res_tx.send((i, b, r)).is_err() {
                    return;
                }
            }
        })
        .map_err(|e| RosError::Thread(e.to_string()))?;
    let mut busy = false;
    // Startup markers are state that late subscribers need (transient
    // local): wait for queue space rather than drop them (no loop runs yet).
    for m in sim.all_markers(sim::now()) {
        if out.send(Outgoing::Markers(m)).is_err() {
            Counters::inc(&counters.dropped);
        }
    }
    let step = Duration::from_secs_f64(sim.params.step.max(1e-4));
    let period = Duration::from_secs_f64(sim.params.publish_period.max(1e-3));
    let mut next = Instant::now();
    let mut last_pub = Instant::now() - period;
    while !stop.load(Ordering::Relaxed) {
        // A finished fracture window: the object back, its messages out.
        while let Ok((i, b, r)) = res_rx.try_recv() {
            sim.objects[i].breakable = Some(b);
            busy = false;
            match r {
                Ok(done) => sim.finish(i, done, &counters).into_iter().for_each(|m| send(&out, m, &counters)),
                Err(e) => tracing::error!("simulation of '{}' failed: {e}", sim.objects[i].object.name),
            }
        }
        while let Ok((i, r)) = done_rx.try_recv() {
            match r {
                Ok(b) => sim.objects[i].breakable = Some(b),
                Err(e) => {
                    tracing::error!(
                        "cannot build '{}': {e}; its impacts are rejected",
                        sim.objects[i].object.name
                    );
                    sim.objects[i].failed = true;
                }
            }
        }
        while let Ok(m) = impacts.try_recv() {
            Counters::inc(&counters.impacts_received);
            let objs: Vec<&SceneObject> = sim.objects.iter().map(|o| &o.object).collect();
            match sim::validate(&m, &sim.params, &objs) {
                Ok(v) if sim.objects[v.object].failed => {
                    Counters::inc(&counters.impacts_rejected);
                    sim.warn_rejected(&Rejected::UnknownObject(sim.objects[v.object].object.name.clone()));
                }
                Ok(v) => {
                    if sim.objects[v.object].breakable.is_none() {
                        let _ = want_tx.send(v.object);
                    }
                    sim.pending.push_back(v);
                }
                Err(why) => {
                    Counters::inc(&counters.impacts_rejected);
                    sim.warn_rejected(&why);
                }
            }
        }
        // Step boundary: hand the first impact whose object is built (and
        // not in a window already) to the fracture worker; the loop goes on
        // publishing /tf meanwhile. Impacts on one object keep their order.
        sim.pending.retain(|v| {
            let failed = sim.objects[v.object].failed;
            if failed {
                Counters::inc(&counters.impacts_rejected);
            }
            !failed
        });
        if !busy {
            let mut seen = vec![];
            let ready = sim.pending.iter().position(|v| {
                let ok = sim.objects[v.object].breakable.is_some() && !seen.contains(&v.object);
                seen.push(v.object);
                ok
            });
            if let Some(k) = ready {
                let v = sim.pending.remove(k).expect("index from position");
                let b = sim.objects[v.object].breakable.take().expect("checked built");
                let window = sim.params.window.max(v.duration);
                if job_tx.send((v.object, b, v, window)).is_err() {
                    return Err(RosError::Thread("fracture worker ended".into()).into());
                }
                busy = true;
            }
        }
        if last_pub.elapsed() >= period {
            let stamp = sim::now();
            send(&out, Outgoing::Tf(sim.tf(stamp)), &counters);
            send(&out, Outgoing::Fragments(sim.fragments(stamp)), &counters);
            last_pub = Instant::now();
        }
        next += step;
        let now = Instant::now();
        if next > now {
            thread::sleep(next - now);
        } else {
            next = now;
        }
    }
    Ok(())
}

/// Runs `shatter node` until a signal (or `run_for`), then shuts down cleanly.
pub fn run(opts: &NodeOptionsArgs, config: &Config) -> Result<NodeReport, Error> {
    let t0 = Instant::now();
    let domain_id = domain_id_from_env()?;
    let scene = opts.scene.clone().unwrap_or_else(crate::app::default_scene);
    if !scene.is_file() {
        // Fail before joining the graph; the full load happens in the simulation thread.
        return Err(crate::scene::load(&scene, config)
            .err()
            .map(Error::from)
            .unwrap_or_else(|| Error::Internal(format!("{} is not a file", scene.display()))));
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
    let pubs = Publishers {
        fragments: publisher(&mut node, "fragments", "shatter", "FragmentArray", volatile.clone())?,
        events: publisher(&mut node, "fracture_events", "shatter", "FractureEvent", volatile.clone())?,
        tf: publisher(&mut node, "tf", "tf2_msgs", "TFMessage", volatile.clone())?,
        markers: publisher(
            &mut node,
            "markers",
            "visualization_msgs",
            "MarkerArray",
            qos(Durability::TransientLocal, MARKER_HISTORY),
        )?,
    };
    let impacts_name = Name::new("/", "impacts").map_err(setup("impacts"))?;
    let impacts_topic = node
        .create_topic(&impacts_name, MessageTypeName::new("shatter", "Impact"), &volatile)
        .map_err(setup("impacts"))?;
    let subscription = node
        .create_subscription::<msgs::Impact>(&impacts_topic, Some(volatile.clone()))
        .map_err(setup("impacts"))?;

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
    let (imp_tx, imp_rx) = mpsc::sync_channel::<msgs::Impact>(256);
    let pc = counters.clone();
    let publisher_thread = thread::Builder::new()
        .name("shatter-publish".into())
        .spawn(move || publish_loop(pubs, out_rx, pc))
        .map_err(|e| RosError::Thread(e.to_string()))?;
    let (sc, ss) = (counters.clone(), stop.clone());
    let (params, cfg) = (opts.sim.clone(), config.clone());
    // The scene loads in the simulation thread (seconds for the bundled one:
    // fine tessellation), so the node joins the graph at once; impacts wait
    // in the bounded channel meanwhile.
    let sim_thread = thread::Builder::new()
        .name("shatter-sim".into())
        .spawn(move || {
            let t = Instant::now();
            let objects = sim::load_objects(&scene, &cfg)?;
            let names: Vec<String> = objects.iter().map(|o| o.name.clone()).collect();
            tracing::info!(
                "scene loaded in {:.2} s: objects {}",
                t.elapsed().as_secs_f64(),
                names.join(", ")
            );
            sim_loop(Sim::new(objects, params), imp_rx, out_tx, sc, ss).map(|()| names)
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
    let rc = counters.clone();
    let receive = async {
        let mut warned = None::<Instant>;
        let mut stream = std::pin::pin!(subscription.async_stream());
        while let Some(r) = stream.next().await {
            match r {
                Ok((m, _info)) => {
                    if imp_tx.try_send(m).is_err() {
                        Counters::inc(&rc.impacts_received);
                        Counters::inc(&rc.impacts_rejected);
                    }
                }
                Err(e) => {
                    // Undecodable sample: counted as received and rejected.
                    Counters::inc(&rc.impacts_received);
                    Counters::inc(&rc.impacts_rejected);
                    if warned.is_none_or(|t: Instant| t.elapsed() > Duration::from_secs(1)) {
                        tracing::warn!("undecodable impact message: {e}");
                        warned = Some(Instant::now());
                    }
                }
            }
        }
        "subscription ended".to_string()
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
        // The simulation thread ending on its own (an error) stops the node too.
        while !sim_thread.is_finished() {
            smol::Timer::after(Duration::from_millis(50)).await;
        }
        "simulation ended".to_string()
    };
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
    drop(subscription);
    drop(node);
    drop(executor);
    drop(context);
    let c = &counters;
    let ld = |a: &std::sync::atomic::AtomicU64| a.load(Ordering::Relaxed);
    let report = NodeReport {
        domain_id,
        objects: sim_result.as_ref().map(|n| n.clone()).unwrap_or_default(),
        impacts_received: ld(&c.impacts_received),
        impacts_rejected: ld(&c.impacts_rejected),
        impacts_applied: ld(&c.impacts_applied),
        fractures: ld(&c.fractures),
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
