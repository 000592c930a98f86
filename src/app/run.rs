//! Offline runs of the node's simulation: an [`Experiment`] (timed inputs)
//! through a [`Session`] in simulated time, as fast as the machine goes,
//! with everything the node would publish (and every input it acted on)
//! written to an MCAP bag. `shatter demo` runs the bundled experiment this
//! way, `shatter replay` a bag's inputs.
//!
//! Times: an experiment's events are at `at` seconds after its start; the
//! session's epoch (s) is added to every stamp and log time written, so a
//! replayed bag's output lies on the input bag's own time axis.

use std::collections::BTreeMap;
use std::sync::{
    atomic::{AtomicBool, Ordering},
    Arc,
};
use std::time::Instant;

use crate::bag::{self, BagWriter, Encoded};
use crate::script::{EventKind, Script};
use crate::session::{Input, Session};
use crate::world::Hit;
use crate::Error;

/// One input at its time.
#[derive(Debug, Clone, PartialEq)]
pub struct Timed {
    /// Seconds after the experiment's start (simulated time), s.
    pub at: f64,
    /// The same, exactly, ns (a bag's log time minus the epoch).
    pub at_ns: u64,
    /// The message.
    pub input: Input,
}

/// Timed inputs for a session.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Experiment {
    /// Inputs sorted by time (ties keep their order).
    pub events: Vec<Timed>,
    /// How long to simulate, s (at least up to the last event).
    pub duration: f64,
    /// The time of `at = 0` on the input's time axis, ns (0 for scripts;
    /// a recorded bag's first log time).
    pub epoch_ns: u64,
    /// A URDF found on `/robot_description` (the last one before the first input).
    pub robot_description: Option<String>,
    /// Input messages that could not be used, `(topic, log time ns, why)`.
    pub unusable: Vec<(String, u64, String)>,
    /// Messages of other topics, per topic (not inputs; skipped).
    pub other: BTreeMap<String, u64>,
}

/// Log times below this are simulated seconds from 0 (shatter's own
/// scripts and replays), above it wall-clock epochs (a live recording), s.
pub const SIM_TIME_BELOW: f64 = 1.0e8;

impl Experiment {
    /// The events of an experiment script (`header.stamp` is `at`).
    pub fn from_script(script: &Script) -> Experiment {
        let events = script
            .events
            .iter()
            .map(|e| Timed {
                at: e.at,
                at_ns: ns_of(e.at),
                input: match &e.kind {
                    EventKind::Impact(m) => Input::Impact(m.clone()),
                    EventKind::Projectile(m) => Input::Projectile(m.clone()),
                },
            })
            .collect();
        Experiment { events, duration: script.duration, ..Default::default() }
    }

    /// The inputs of a bag (impacts, projectiles, contacts, `/robot_description`),
    /// at their log times. A bag of simulated time (log times under
    /// [`SIM_TIME_BELOW`] s) keeps its times; a wall-clock recording is
    /// shifted to start at its first message, and that instant becomes the
    /// epoch of the replay's stamps. `settle` (s) is simulated after the
    /// last input (or after the bag's last message, if later).
    pub fn from_bag(b: &bag::Bag, settle: f64) -> Experiment {
        let inputs = bag::inputs(b);
        let first = b.messages.first().map_or(0, |m| m.log_time_ns);
        let last = b.messages.last().map_or(0, |m| m.log_time_ns);
        let base_ns = if (first as f64) * 1e-9 < SIM_TIME_BELOW { 0 } else { first };
        let at = |t: u64| t.saturating_sub(base_ns) as f64 * 1e-9;
        let mut events: Vec<(u64, usize, Timed)> = vec![];
        for (k, s) in inputs.impacts.iter().enumerate() {
            let t = s.log_time_ns;
            let input = Input::Impact(s.msg.clone());
            events.push((t, k, Timed { at: at(t), at_ns: t.saturating_sub(base_ns), input }));
        }
        let n = events.len();
        for (k, s) in inputs.projectiles.iter().enumerate() {
            let t = s.log_time_ns;
            let input = Input::Projectile(s.msg.clone());
            events.push((t, n + k, Timed { at: at(t), at_ns: t.saturating_sub(base_ns), input }));
        }
        let n = events.len();
        for (k, s) in inputs.contacts.iter().enumerate() {
            let t = s.log_time_ns;
            let input = Input::Contacts(s.msg.clone());
            events.push((t, n + k, Timed { at: at(t), at_ns: t.saturating_sub(base_ns), input }));
        }
        events.sort_by_key(|e| (e.0, e.1));
        let mut robot_description = None;
        let first_input = events.first().map_or(u64::MAX, |e| e.0);
        for m in &b.messages {
            if m.topic.rsplit('/').next() == Some("robot_description") && m.log_time_ns <= first_input {
                if let Some(s) = m.value.get("data").and_then(|v| v.as_str()) {
                    robot_description = Some(s.to_string());
                }
            }
        }
        let mut other = inputs.other.clone();
        if robot_description.is_some() {
            other.remove("/robot_description");
        }
        let end = events.last().map_or(0.0, |e| e.2.at).max(at(last));
        Experiment {
            events: events.into_iter().map(|e| e.2).collect(),
            duration: end + settle,
            epoch_ns: base_ns,
            robot_description,
            unusable: inputs.rejected.clone(),
            other,
        }
    }
}

/// What [`run`] did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct RunReport {
    /// Steps simulated.
    pub steps: u64,
    /// Simulated time, s.
    pub sim_time: f64,
    /// Wall time of the simulation (not the bag), s.
    pub wall_s: f64,
    /// Wall time in the spring/fracture stages, s.
    pub fracture_s: f64,
    /// Simulated seconds per wall second.
    pub speed: f64,
    /// Counters of the session.
    pub stats: crate::session::Stats,
    /// Every hit: object name and what happened.
    pub hits: Vec<(String, Hit)>,
    /// Inputs the session refused: time (s), topic, why.
    pub rejected: Vec<(f64, String, String)>,
    /// Messages written to the bag per topic.
    pub written: BTreeMap<String, u64>,
    /// Stopped by a signal (Ctrl-C, SIGTERM) before the experiment's end,
    /// at a step boundary or inside a hit's spring window (that hit left
    /// out); what was simulated until then was written.
    pub interrupted: bool,
}

/// Where a run's messages go.
pub trait Sink {
    /// One message at `t_ns` (log and publish time).
    fn put(&mut self, e: Encoded) -> Result<(), Error>;
}

impl Sink for BagWriter {
    fn put(&mut self, e: Encoded) -> Result<(), Error> {
        Ok(self.write_encoded(&e)?)
    }
}

/// A sink that keeps nothing (a run without a bag).
pub struct Discard;

impl Sink for Discard {
    fn put(&mut self, _: Encoded) -> Result<(), Error> {
        Ok(())
    }
}

/// The topic of a message of a node in the root namespace: absolute names
/// stay, relative ones get a leading `/`.
pub fn root_topic(topic: &str) -> String {
    if topic.starts_with('/') {
        topic.to_string()
    } else {
        format!("/{topic}")
    }
}

fn ns_of(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

/// Runs `exp` through `session` (its epoch should be `exp.epoch_ns`): the
/// latched start state, then one step after another; before each step the
/// events due by then (`at` up to the step's start: an input acts at the
/// first step boundary at or after its time, as in the node) are submitted
/// with their stamps set to their time. Every message the
/// session publishes and every input it accepted go to `sink` at the
/// simulated time they belong to, topics resolved in the root namespace.
/// `observe` sees the session before the first step and after each one.
/// `stop` raised ends the run at the next step boundary, or within a
/// substep if a hit's spring window is running (that hit is then left out,
/// its object intact): what was simulated until then has gone to `sink`.
pub fn run(
    session: &mut Session,
    exp: &Experiment,
    sink: &mut dyn Sink,
    bar: &indicatif::ProgressBar,
    observe: &mut dyn FnMut(&Session),
    stop: Option<&Arc<AtomicBool>>,
) -> Result<RunReport, Error> {
    session.world.set_interrupt(stop.cloned());
    let t0 = Instant::now();
    let mut rep = RunReport::default();
    let epoch = exp.epoch_ns;
    let mut put = |rep: &mut RunReport, e: Encoded| -> Result<(), Error> {
        *rep.written.entry(e.topic.clone()).or_default() += 1;
        sink.put(e)
    };
    for o in session.start() {
        let topic = root_topic(o.topic());
        put(&mut rep, o.encode(&topic, epoch + ns_of(session.time()))?)?;
    }
    let dt = session.step_length();
    let steps = ((exp.duration - session.time()) / dt - 1e-9).ceil().max(0.0) as u64;
    bar.set_length(steps);
    observe(session);
    let mut next = 0;
    for _ in 0..steps {
        if stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
            rep.interrupted = true;
            break;
        }
        let now = session.time();
        while next < exp.events.len() && exp.events[next].at <= now + 1e-9 {
            let ev = &exp.events[next];
            next += 1;
            let mut input = ev.input.clone();
            let stamp = session.stamp_at(ev.at);
            match &mut input {
                Input::Impact(m) => m.header.stamp = stamp,
                Input::Projectile(m) => m.header.stamp = stamp,
                Input::Contacts(m) => m.header.stamp = stamp,
            }
            let topic = root_topic(input.topic());
            match session.submit(input.clone()) {
                Ok(()) => put(&mut rep, input.encode(&topic, epoch + ev.at_ns)?)?,
                Err(why) => rep.rejected.push((ev.at, topic, why.to_string())),
            }
        }
        let s = match session.step() {
            Ok(s) => s,
            Err(Error::Interrupted { .. }) => {
                rep.interrupted = true;
                break;
            }
            Err(e) => return Err(e),
        };
        rep.fracture_s += s.fracture_s;
        let t_ns = epoch + ns_of(s.time);
        for o in &s.out {
            let topic = root_topic(o.topic());
            put(&mut rep, o.encode(&topic, o.log_time_ns(t_ns))?)?;
        }
        for (i, h) in s.hits {
            rep.hits.push((session.world.objects[i].name.clone(), h));
        }
        observe(session);
        bar.inc(1);
        rep.steps += 1;
    }
    rep.sim_time = session.time();
    rep.wall_s = t0.elapsed().as_secs_f64();
    rep.speed = if rep.wall_s > 0.0 { rep.sim_time / rep.wall_s } else { 0.0 };
    rep.stats = session.stats().clone();
    Ok(rep)
}
