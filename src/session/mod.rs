//! The node's simulation without its transport: inputs in, messages out, in
//! simulated time.
//!
//! Entry point: [`Session::new`], then [`Session::start`] (the latched
//! state: `/tf_static`, markers, first `/tf`), and per step
//! [`Session::submit`] (an input message, validated and queued) and
//! [`Session::step`] (the queued inputs applied at the step boundary, then
//! the world advanced by [`SessionParams::step`] seconds; returns the inputs
//! it applied and the messages to publish). The ROS node (`ros`), the demo
//! and `shatter replay` all drive a `Session`: what the node publishes live
//! is what a replay of its inputs writes, message for message.
//!
//! Deterministic: the outputs depend only on the scene, the parameters and
//! the inputs with their step indices; every stamp is
//! [`SessionParams::epoch`] plus the simulated time. Pure: no I/O of its
//! own (thick shells may come from the store given to
//! [`Session::with_store`], which changes no output), no ROS.

use std::time::Instant;

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

use crate::{
    config::Config,
    geom::{P3, V3},
    msgs::{self, ColorRGBA, Header, Marker, MarkerArray, Time},
    scene::Scene,
    world::{Hit, World, WorldParams},
    Error,
};

mod markers;

use markers::{header, MarkerLog, Plan};
pub use markers::{is_snapshot, marker_array_bytes, pack_markers, MAX_MARKER_BYTES};

/// The default fixed frame every pose is expressed in ([`SessionParams::frame`]).
pub const WORLD: &str = "world";

/// Marker namespace of projectiles.
pub const PROJECTILES: &str = "projectiles";

/// Bounds on input messages (SI units); inputs outside are rejected.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Limits {
    /// Largest impulse magnitude, N*s.
    pub max_impulse: f64,
    /// Longest time an impulse is spread over, s.
    pub max_duration: f64,
    /// Contact radius used when an impact says 0, m.
    pub default_radius: f64,
    /// Largest contact radius, m.
    pub max_radius: f64,
    /// Largest projectile mass, kg.
    pub max_projectile_mass: f64,
    /// Largest projectile radius, m.
    pub max_projectile_radius: f64,
    /// Largest projectile speed, m/s.
    pub max_projectile_speed: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_impulse: 100.0,
            max_duration: 0.01,
            default_radius: 0.005,
            max_radius: 0.1,
            max_projectile_mass: 100.0,
            max_projectile_radius: 1.0,
            max_projectile_speed: 1000.0,
        }
    }
}

/// How `contacts` (ros_gz_interfaces/Contacts, a simulator's contact
/// sensor) become impacts.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContactParams {
    /// Reports whose total force on an object is below this are ignored,
    /// N (resting contact: the objects' weights are a few N).
    pub min_force: f64,
    /// Time one report stands for, s (the simulator's step: Gazebo's
    /// default is 1 ms); a report's impulse is its force times this.
    pub report_time: f64,
}

impl Default for ContactParams {
    fn default() -> Self {
        ContactParams { min_force: 20.0, report_time: 0.001 }
    }
}

/// Parameters of a [`Session`] (config struct).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SessionParams {
    /// Period of one session step, s (rounded to a whole number of rigid
    /// steps, at least one; default 1/60).
    pub step: f64,
    /// The world: rigid bodies and the fracture hand-over.
    pub world: WorldParams,
    /// Bounds on inputs.
    pub limits: Limits,
    /// Contact reports into impacts.
    pub contacts: ContactParams,
    /// `fragments` goes out at least this often (and in every step with a
    /// hit or a break), s.
    pub fragments_period: f64,
    /// Every /tf frame goes out at least this often, s (moving frames:
    /// every step).
    pub tf_refresh: f64,
    /// `/diagnostics` (counters, rejected inputs, per-stage timers) goes out
    /// this often, s (simulated time).
    pub diagnostics_period: f64,
    /// Put wall times (per step, per hit, per stage, s) into `/diagnostics`.
    /// The node does; offline runs (`demo`, `replay`) do not, so that the
    /// same inputs give the same bytes.
    pub diagnostics_wall_times: bool,
    /// Stamps are this time plus the simulated time, s (the node: the wall
    /// time at start; replays and the demo: 0).
    pub epoch: f64,
    /// Publish `/clock` every step.
    pub clock: bool,
    /// The fixed frame: parent of every /tf frame and the frame of every
    /// pose; inputs must be in it (or say no frame).
    pub frame: String,
    /// History depth of `markers` (reliable, transient local), messages:
    /// the last this many messages always draw the whole scene (see
    /// [`markers`](self#markers)); a late subscriber with at least this
    /// depth gets all of it. Set at start (read-only as a ROS parameter).
    pub marker_history: usize,
}

impl Default for SessionParams {
    fn default() -> Self {
        SessionParams {
            step: 1.0 / 60.0,
            world: WorldParams::default(),
            limits: Limits::default(),
            contacts: ContactParams::default(),
            fragments_period: 0.1,
            tf_refresh: 1.0,
            diagnostics_period: 1.0,
            diagnostics_wall_times: true,
            epoch: 0.0,
            clock: false,
            frame: WORLD.into(),
            marker_history: 100,
        }
    }
}

impl SessionParams {
    /// Checks every value (positive periods and bounds, the world's and
    /// the rigid stage's own checks); the error names the key.
    pub fn validate(&self) -> Result<(), String> {
        let pos = |k: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("{k} = {v}: must be finite and positive"))
            }
        };
        let l = &self.limits;
        let w = &self.world;
        for (k, v) in [
            ("step", self.step),
            ("fragments_period", self.fragments_period),
            ("tf_refresh", self.tf_refresh),
            ("diagnostics_period", self.diagnostics_period),
            ("limits.max_impulse", l.max_impulse),
            ("limits.max_duration", l.max_duration),
            ("limits.default_radius", l.default_radius),
            ("limits.max_radius", l.max_radius),
            ("limits.max_projectile_mass", l.max_projectile_mass),
            ("limits.max_projectile_radius", l.max_projectile_radius),
            ("limits.max_projectile_speed", l.max_projectile_speed),
            ("world.window", w.window),
            ("contacts.report_time", self.contacts.report_time),
            ("world.contact_radius", w.contact_radius),
            ("world.contact_time", w.contact_time),
            ("world.projectile_lifetime", w.projectile_lifetime),
        ] {
            pos(k, v)?;
        }
        if !(self.contacts.min_force.is_finite() && self.contacts.min_force >= 0.0) {
            return Err(format!("contacts.min_force = {}: must be finite and >= 0", self.contacts.min_force));
        }
        if !(w.min_impulse.is_finite() && w.min_impulse >= 0.0) {
            return Err(format!("world.min_impulse = {}: must be finite and >= 0", w.min_impulse));
        }
        if w.quiet_transits.is_nan() || w.quiet_transits <= 0.0 {
            return Err(format!(
                "world.quiet_transits = {}: must be positive (infinity: always the whole window)",
                w.quiet_transits
            ));
        }
        if !(0.0..=1.0).contains(&w.rehit_fraction) {
            return Err(format!("world.rehit_fraction = {}: must be in [0, 1]", w.rehit_fraction));
        }
        if self.marker_history < 2 {
            return Err(format!("marker_history = {}: must be at least 2 messages", self.marker_history));
        }
        if !self.epoch.is_finite() {
            return Err(format!("epoch = {}: must be finite", self.epoch));
        }
        let name_ok = !self.frame.is_empty()
            && self.frame.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/');
        if !name_ok {
            return Err(format!("frame = '{}': must be a non-empty frame name", self.frame));
        }
        w.rigid.validate().map_err(|e| format!("world.rigid: {e}"))
    }
}

/// An input message.
#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    /// On `impacts`.
    Impact(msgs::Impact),
    /// On `projectiles`.
    Projectile(msgs::Projectile),
    /// On `contacts` (a simulator's contact sensor).
    Contacts(msgs::Contacts),
}

impl Input {
    /// Its topic, relative to the node's namespace.
    pub fn topic(&self) -> &'static str {
        match self {
            Input::Impact(_) => "impacts",
            Input::Projectile(_) => "projectiles",
            Input::Contacts(_) => "contacts",
        }
    }
}

impl Input {
    /// Serialized (CDR) for a bag on `topic` at `t_ns` (log and publish time).
    pub fn encode(&self, topic: &str, t_ns: u64) -> Result<crate::bag::Encoded, crate::bag::BagError> {
        use crate::bag::Encoded;
        match self {
            Input::Impact(m) => Encoded::new(topic, t_ns, t_ns, m),
            Input::Projectile(m) => Encoded::new(topic, t_ns, t_ns, m),
            Input::Contacts(m) => Encoded::new(topic, t_ns, t_ns, m),
        }
    }
}

/// A message to publish.
#[derive(Debug, Clone, PartialEq)]
pub enum Outgoing {
    /// On `fragments`.
    Fragments(msgs::FragmentArray),
    /// On `/tf`.
    Tf(msgs::TFMessage),
    /// On `/tf_static` (latched).
    TfStatic(msgs::TFMessage),
    /// On `markers` (latched).
    Markers(msgs::MarkerArray),
    /// On `fracture_events`.
    Event(msgs::FractureEvent),
    /// On `/clock`.
    Clock(msgs::Clock),
    /// On `/diagnostics`.
    Diagnostics(msgs::DiagnosticArray),
}

impl Outgoing {
    /// Its topic (relative names are in the node's namespace).
    pub fn topic(&self) -> &'static str {
        match self {
            Outgoing::Fragments(_) => "fragments",
            Outgoing::Tf(_) => "/tf",
            Outgoing::TfStatic(_) => "/tf_static",
            Outgoing::Markers(_) => "markers",
            Outgoing::Event(_) => "fracture_events",
            Outgoing::Clock(_) => "/clock",
            Outgoing::Diagnostics(_) => "/diagnostics",
        }
    }
}

impl Outgoing {
    /// Its log time in a bag, ns: a fracture event's own stamp (the hit's
    /// time), else `now_ns` (the end of the step that produced it).
    pub fn log_time_ns(&self, now_ns: u64) -> u64 {
        match self {
            Outgoing::Event(e) => e.header.stamp.nanos(),
            _ => now_ns,
        }
    }

    /// Serialized (CDR) for a bag on `topic` at `t_ns` (log and publish time).
    pub fn encode(&self, topic: &str, t_ns: u64) -> Result<crate::bag::Encoded, crate::bag::BagError> {
        use crate::bag::Encoded;
        match self {
            Outgoing::Fragments(m) => Encoded::new(topic, t_ns, t_ns, m),
            Outgoing::Tf(m) | Outgoing::TfStatic(m) => Encoded::new(topic, t_ns, t_ns, m),
            Outgoing::Markers(m) => Encoded::new(topic, t_ns, t_ns, m),
            Outgoing::Event(m) => Encoded::new(topic, t_ns, t_ns, m),
            Outgoing::Clock(m) => Encoded::new(topic, t_ns, t_ns, m),
            Outgoing::Diagnostics(m) => Encoded::new(topic, t_ns, t_ns, m),
        }
    }
}

/// Why an input was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Rejected {
    /// A field is NaN or infinite.
    #[error("non-finite field '{0}'")]
    NonFinite(&'static str),
    /// The impulse magnitude is above the bound, N*s.
    #[error("impulse {got:.3e} N*s above the bound {max:.3e} N*s")]
    Impulse {
        /// Magnitude, N*s.
        got: f64,
        /// Bound, N*s.
        max: f64,
    },
    /// Duration negative or above the bound, s.
    #[error("duration {0} s outside [0, bound]")]
    Duration(f64),
    /// Radius negative or above the bound, m.
    #[error("radius {0} m outside [0, bound]")]
    Radius(f64),
    /// A projectile's mass (kg), radius (m) or speed (m/s) is out of bounds.
    #[error("projectile {0}")]
    Projectile(String),
    /// The frame is neither empty nor the fixed frame.
    #[error("frame '{0}' is not the fixed frame (no tf lookup yet)")]
    Frame(String),
    /// No object of that name.
    #[error("no breakable object '{0}'")]
    UnknownObject(String),
    /// The object is already broken (re-breaking fragments is not simulated).
    #[error("object '{0}' is already broken")]
    Broken(String),
}

/// Counters of a session (what it received, rejected and did).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Stats {
    /// Impact messages submitted.
    pub impacts_received: u64,
    /// Impacts rejected.
    pub impacts_rejected: u64,
    /// Impacts applied to an object.
    pub impacts_applied: u64,
    /// Projectile messages submitted.
    pub projectiles_received: u64,
    /// Projectiles rejected.
    pub projectiles_rejected: u64,
    /// Projectiles launched.
    pub projectiles_launched: u64,
    /// Contact report messages submitted.
    pub contacts_received: u64,
    /// Contact report messages rejected (non-finite values).
    pub contacts_rejected: u64,
    /// Contacts (pairs of collisions in a report) that pressed on an
    /// intact object with at least `contacts.min_force`.
    pub contacts_applied: u64,
    /// Contacts naming no intact object, or without forces, or below
    /// `contacts.min_force` (ignored, no warning).
    pub contacts_ignored: u64,
    /// Hits simulated by the spring and fracture stages (impacts and contacts).
    pub hits: u64,
    /// Fracture events (hits with at least one vertex split).
    pub fractures: u64,
    /// Session steps.
    pub steps: u64,
    /// Steps whose changes drew no markers because nobody wanted them
    /// ([`Session::set_markers_wanted`]).
    pub marker_changes_skipped: u64,
    /// Single markers over [`MAX_MARKER_BYTES`] (sent anyway, each alone
    /// in its message).
    pub oversized: u64,
    /// Marker snapshots sent (the first, and each one that kept the scene
    /// within [`SessionParams::marker_history`] or was requested).
    pub marker_snapshots: u64,
    /// Snapshots longer than [`SessionParams::marker_history`] messages (a
    /// late subscriber then misses the first part of the scene).
    pub marker_history_overflows: u64,
    /// Spring windows abandoned because a stop was asked for
    /// ([`crate::world::World::set_interrupt`]): steps that failed with
    /// `Error::Interrupted`.
    pub windows_interrupted: u64,
}

impl std::ops::AddAssign<&Stats> for Stats {
    /// Adds `s`'s counts (a node's totals over resets and scenes).
    fn add_assign(&mut self, s: &Stats) {
        let Stats {
            impacts_received,
            impacts_rejected,
            impacts_applied,
            projectiles_received,
            projectiles_rejected,
            projectiles_launched,
            contacts_received,
            contacts_rejected,
            contacts_applied,
            contacts_ignored,
            hits,
            fractures,
            steps,
            oversized,
            marker_snapshots,
            marker_history_overflows,
            marker_changes_skipped,
            windows_interrupted,
        } = s;
        self.windows_interrupted += windows_interrupted;
        self.impacts_received += impacts_received;
        self.impacts_rejected += impacts_rejected;
        self.impacts_applied += impacts_applied;
        self.projectiles_received += projectiles_received;
        self.projectiles_rejected += projectiles_rejected;
        self.projectiles_launched += projectiles_launched;
        self.contacts_received += contacts_received;
        self.contacts_rejected += contacts_rejected;
        self.contacts_applied += contacts_applied;
        self.contacts_ignored += contacts_ignored;
        self.hits += hits;
        self.fractures += fractures;
        self.steps += steps;
        self.oversized += oversized;
        self.marker_snapshots += marker_snapshots;
        self.marker_history_overflows += marker_history_overflows;
        self.marker_changes_skipped += marker_changes_skipped;
    }
}

/// What one [`Session::step`] did.
#[derive(Debug, Clone, Default)]
pub struct StepOutput {
    /// Simulated time at the step's start (when its inputs were applied), s.
    pub start: f64,
    /// Simulated time at its end, s.
    pub time: f64,
    /// The inputs applied at its start, in submission order, with their
    /// stamps (the node records them; a replay submits them again).
    pub inputs: Vec<Input>,
    /// Messages to publish, in order.
    pub out: Vec<Outgoing>,
    /// Hits simulated in this step: object index and what happened.
    pub hits: Vec<(usize, Hit)>,
    /// Wall time of the step, s.
    pub wall_s: f64,
    /// Of which the spring and fracture hand-overs, s.
    pub fracture_s: f64,
    /// Whether the set of frames changed (an object broke, a projectile was
    /// launched): this step's `/tf` and fragments are news, not a refresh.
    pub changed: bool,
}

/// What contact reports did to one object.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Press {
    /// Impulse, N*s.
    impulse: V3,
    /// Contact points weighted by their force magnitudes, m*N.
    weighted: V3,
    /// Sum of those magnitudes, N.
    weight: f64,
    /// Reports summed.
    reports: u32,
}

impl Press {
    const NONE: Press =
        Press { impulse: V3::new(0.0, 0.0, 0.0), weighted: V3::new(0.0, 0.0, 0.0), weight: 0.0, reports: 0 };

    fn add(&mut self, o: &Press) {
        self.impulse += o.impulse;
        self.weighted += o.weighted;
        self.weight += o.weight;
        self.reports += o.reports;
    }
}

/// A validated input in the world frame.
#[derive(Debug, Clone, PartialEq)]
enum Valid {
    /// Per intact object a report pressed on (object index, press).
    Contacts(Vec<(usize, Press)>),
    Impact {
        object: usize,
        point: P3,
        impulse: V3,
        duration: f64,
        radius: f64,
    },
    Projectile {
        position: P3,
        velocity: V3,
        mass: f64,
        radius: f64,
    },
}

/// A fixed link: its frame for `/tf_static` and its markers (stamps set
/// when sent).
#[derive(Debug, Clone)]
struct Fixed {
    name: String,
    pose: Isometry3<f64>,
    markers: Vec<Marker>,
}

/// Marker bookkeeping of one namespace.
#[derive(Debug, Clone, Default)]
struct Published {
    ids: Vec<i32>,
    next: i32,
}

/// The node's simulation: a [`World`] and the messages it produces.
pub struct Session {
    /// Parameters.
    pub params: SessionParams,
    /// The world.
    pub world: World,
    stats: Stats,
    fixed: Vec<Fixed>,
    /// Per object: markers in its namespace; its fragment count last published.
    markers: Vec<Published>,
    /// Per object: the intact object's markers (its visuals, link frame).
    intact: Vec<Vec<Marker>>,
    /// Live projectiles' ids and sphere markers.
    projectile_markers: Vec<(u32, Marker)>,
    next_projectile_marker: i32,
    marker_log: MarkerLog,
    /// Someone wants markers (see [`Session::set_markers_wanted`]).
    markers_wanted: bool,
    queue: Vec<(Input, Valid)>,
    substeps: u64,
    last_fragments: f64,
    last_tf: f64,
    last_warn: Option<Instant>,
    suppressed: u64,
    diag: Diag,
}

/// What `/diagnostics` reports beyond [`Stats`]: since the last report and
/// in all (wall times, s).
#[derive(Debug, Clone, Default)]
struct Diag {
    last: f64,
    rejected_since: u64,
    last_rejection: String,
    step_wall_s: f64,
    step_wall_max_s: f64,
    stages: crate::pipeline::StageTimes,
    hit_wall_s: f64,
}

impl Session {
    /// The session of `scene`: its world built (every breakable object's
    /// thick shell as one rigid body; seconds for the bundled scene).
    /// Every thick shell is built (no store).
    pub fn new(scene: &Scene, config: &Config, params: &SessionParams) -> Result<Session, Error> {
        Self::with_store(scene, config, params, std::sync::Arc::new(crate::pipeline::NoStore))
    }

    /// As [`Session::new`], with thick shells taken from `shells` when it
    /// has them ([`World::with_store`]; the outputs are the same).
    pub fn with_store(
        scene: &Scene,
        config: &Config,
        params: &SessionParams,
        shells: std::sync::Arc<dyn crate::pipeline::ShellStore>,
    ) -> Result<Session, Error> {
        params.validate().map_err(|message| {
            Error::Config(crate::config::ConfigError::Invalid {
                file: "session parameters".into(),
                key: "session".into(),
                message,
            })
        })?;
        let world = World::with_store(scene, config, &params.world, shells)?;
        let stamp = Time::default();
        let fixed = scene
            .links
            .iter()
            .filter(|l| l.breakable.is_none() && !l.mesh.triangles.is_empty())
            .map(|l| Fixed {
                name: l.name.clone(),
                pose: l.world_pose,
                markers: markers::visual_markers(&l.name, l, None, stamp),
            })
            .collect();
        let intact = world
            .objects
            .iter()
            .map(|o| {
                let [r, g, b, a] = o.material.color;
                let c = ColorRGBA { r, g, b, a };
                scene
                    .links
                    .iter()
                    .find(|l| l.name == o.name)
                    .map_or_else(Vec::new, |l| markers::visual_markers(&o.name, l, Some(c), stamp))
            })
            .collect();
        let substeps = (params.step / world.params.rigid.dt).round().max(1.0) as u64;
        Ok(Session {
            markers: vec![Published::default(); world.objects.len()],
            params: params.clone(),
            world,
            stats: Stats::default(),
            fixed,
            intact,
            projectile_markers: vec![],
            next_projectile_marker: 0,
            marker_log: MarkerLog::new(),
            markers_wanted: true,
            queue: vec![],
            substeps,
            last_fragments: f64::NEG_INFINITY,
            last_tf: f64::NEG_INFINITY,
            last_warn: None,
            suppressed: 0,
            diag: Diag { last: f64::NEG_INFINITY, ..Default::default() },
        })
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.world.time()
    }

    /// The stamp of simulated time `t` (s).
    pub fn stamp_at(&self, t: f64) -> Time {
        // Whole seconds of the epoch apart, so that a wall-clock epoch
        // (~1.7e9 s) does not cost the stamp its sub-microsecond digits.
        let whole = self.params.epoch.floor();
        let rel = Time::from_secs(self.params.epoch - whole + t);
        Time { sec: rel.sec.saturating_add(whole.clamp(i32::MIN as f64, i32::MAX as f64) as i32), ..rel }
    }

    /// The stamp of now.
    pub fn stamp(&self) -> Time {
        self.stamp_at(self.time())
    }

    /// The length of one step, s (a whole number of rigid steps).
    pub fn step_length(&self) -> f64 {
        self.substeps as f64 * self.world.params.rigid.dt
    }

    /// Counters.
    pub fn stats(&self) -> &Stats {
        &self.stats
    }

    /// Names of the breakable objects, in scene order.
    pub fn object_names(&self) -> Vec<String> {
        self.world.objects.iter().map(|o| o.name.clone()).collect()
    }

    /// The latched state, to publish once before the first step:
    /// `/tf_static` (fixed links), every marker, `/tf`, `fragments`.
    pub fn start(&mut self) -> Vec<Outgoing> {
        let stamp = self.stamp();
        let mut out = vec![];
        if !self.fixed.is_empty() {
            let transforms = self
                .fixed
                .iter()
                .map(|f| msgs::TransformStamped {
                    header: header(&self.params.frame, stamp),
                    child_frame_id: f.name.clone(),
                    transform: (&f.pose).into(),
                })
                .collect();
            out.push(Outgoing::TfStatic(msgs::TFMessage { transforms }));
        }
        self.marker_log.request();
        out.extend(self.marker_messages(vec![], stamp).into_iter().map(Outgoing::Markers));
        out.push(Outgoing::Tf(self.tf(stamp, true)));
        out.push(Outgoing::Fragments(self.fragments(stamp)));
        self.last_tf = self.time();
        self.last_fragments = self.time();
        out
    }

    /// Validates an input and queues it for the next step boundary.
    pub fn submit(&mut self, input: Input) -> Result<(), Rejected> {
        let v = match &input {
            Input::Impact(m) => {
                self.stats.impacts_received += 1;
                let r = self.validate_impact(m);
                if r.is_err() {
                    self.stats.impacts_rejected += 1;
                }
                r
            }
            Input::Projectile(m) => {
                self.stats.projectiles_received += 1;
                let r = self.validate_projectile(m);
                if r.is_err() {
                    self.stats.projectiles_rejected += 1;
                }
                r
            }
            Input::Contacts(m) => {
                self.stats.contacts_received += 1;
                let r = self.validate_contacts(m);
                if r.is_err() {
                    self.stats.contacts_rejected += 1;
                }
                r
            }
        };
        let v = v.inspect_err(|why| {
            self.diag.rejected_since += 1;
            self.diag.last_rejection = format!("{}: {why}", input.topic());
        })?;
        self.queue.push((input, v));
        Ok(())
    }

    /// Warns about a rejected input, at most once a second (wall time).
    pub fn warn_rejected(&mut self, why: &Rejected) {
        let t = Instant::now();
        match self.last_warn {
            Some(l) if t.duration_since(l).as_secs_f64() < 1.0 => self.suppressed += 1,
            _ => {
                tracing::warn!(
                    "input rejected: {why} ({} more rejected since the last warning)",
                    self.suppressed
                );
                self.last_warn = Some(t);
                self.suppressed = 0;
            }
        }
    }

    /// One step: the queued inputs applied (impacts simulated at once,
    /// projectiles launched), then [`SessionParams::step`] seconds of the
    /// world, and the messages that result.
    pub fn step(&mut self) -> Result<StepOutput, Error> {
        let r = self.step_inner();
        if let Err(Error::Interrupted { .. }) = &r {
            self.stats.windows_interrupted += 1;
        }
        r
    }

    fn step_inner(&mut self) -> Result<StepOutput, Error> {
        let t0 = Instant::now();
        let start = self.time();
        let mut res = StepOutput { start, ..Default::default() };
        let mut changed: Vec<usize> = vec![];
        let mut launched = vec![];
        // Contact reports of this step, summed per object (object order).
        let mut pressed: std::collections::BTreeMap<usize, Press> = Default::default();
        for (input, v) in std::mem::take(&mut self.queue) {
            match v {
                Valid::Contacts(per_object) => {
                    for (object, p) in per_object {
                        pressed.entry(object).or_insert(Press::NONE).add(&p);
                    }
                }
                Valid::Impact { object, point, impulse, duration, radius } => {
                    if !self.apply_impact(&mut res, object, point, impulse, duration, radius)? {
                        self.stats.impacts_rejected += 1;
                        let why = Rejected::Broken(self.world.objects[object].name.clone());
                        self.warn_rejected(&why);
                    }
                }
                Valid::Projectile { position, velocity, mass, radius } => {
                    let p = self.world.launch(position, velocity, mass, radius)?;
                    self.stats.projectiles_launched += 1;
                    launched.push(p);
                }
            }
            res.inputs.push(input);
        }
        // Each object pressed on: one impact at the force-weighted contact
        // point, over the reports' time (an object broken by an earlier
        // input of this step takes none).
        for (object, p) in pressed {
            let l = &self.params.limits;
            let n = p.impulse.norm();
            let impulse = if n > l.max_impulse { p.impulse * (l.max_impulse / n) } else { p.impulse };
            let duration = (p.reports as f64 * self.params.contacts.report_time).min(l.max_duration);
            let (point, radius) = (P3::from(p.weighted / p.weight), l.default_radius);
            self.apply_impact(&mut res, object, point, impulse, duration, radius)?;
        }
        for _ in 0..self.substeps {
            let s = self.world.step()?;
            res.fracture_s += s.fracture_s;
            res.hits.extend(s.hits);
        }
        self.stats.steps += 1;
        res.time = self.time();
        let now = self.stamp();
        let mut events = vec![];
        for (i, hit) in &res.hits {
            self.stats.hits += 1;
            if hit.broke && !changed.contains(i) {
                changed.push(*i);
            }
            if hit.splits > 0 {
                self.stats.fractures += 1;
                let o = &self.world.objects[*i];
                events.push(msgs::FractureEvent {
                    header: header(&self.params.frame, self.stamp_at(hit.time)),
                    object: o.name.clone(),
                    splits: hit.splits.min(u32::MAX as usize) as u32,
                    new_fragment_ids: if hit.broke {
                        o.fragments.iter().map(|p| p.id).collect()
                    } else {
                        vec![]
                    },
                    location: P3::from(hit.point).into(),
                    energy: hit.energy,
                });
            }
        }
        // Markers: broken objects' fragments replace the object; projectiles
        // launched get a sphere, retired ones are deleted.
        let mut markers = vec![];
        // (None while nobody wants them; none when a snapshot is due
        // anyway: it draws the changes too.)
        let spheres = self.projectile_markers(&launched, now);
        if !self.markers_wanted {
            if !changed.is_empty() || !spheres.is_empty() {
                self.stats.marker_changes_skipped += 1;
            }
        } else if !self.marker_log.due() {
            for &i in &changed {
                markers.extend(self.object_markers(i, now, true));
            }
            markers.extend(spheres);
        }
        res.changed = !changed.is_empty() || !launched.is_empty();
        let refresh = res.time - self.last_tf >= self.params.tf_refresh - 1e-9;
        let tf = self.tf(now, refresh || !changed.is_empty() || !launched.is_empty());
        if refresh {
            self.last_tf = res.time;
        }
        if !tf.transforms.is_empty() {
            res.out.push(Outgoing::Tf(tf));
        }
        // A hit (even one that broke nothing: it changed the object's motion)
        // is answered in its own step, not at the next period.
        if !res.hits.is_empty() || res.time - self.last_fragments >= self.params.fragments_period - 1e-9 {
            res.out.push(Outgoing::Fragments(self.fragments(now)));
            self.last_fragments = res.time;
        }
        res.out.extend(events.into_iter().map(Outgoing::Event));
        // Geometry last: the frames it is drawn in are out first.
        if self.markers_wanted && (!markers.is_empty() || self.marker_log.due()) {
            res.out.extend(self.marker_messages(markers, now).into_iter().map(Outgoing::Markers));
        }
        if self.params.clock {
            res.out.push(Outgoing::Clock(msgs::Clock { clock: now }));
        }
        res.wall_s = t0.elapsed().as_secs_f64();
        self.diag.step_wall_s += res.wall_s;
        self.diag.step_wall_max_s = self.diag.step_wall_max_s.max(res.wall_s);
        for (_, h) in &res.hits {
            self.diag.stages.add(&h.times);
            self.diag.hit_wall_s += h.wall_s;
        }
        if res.time - self.diag.last >= self.params.diagnostics_period - 1e-9 {
            res.out.push(Outgoing::Diagnostics(self.diagnostics(now)));
            self.diag.last = res.time;
            self.diag.rejected_since = 0;
            self.diag.step_wall_max_s = 0.0;
        }
        Ok(res)
    }

    /// The `/diagnostics` report now: `shatter: inputs` (WARN while inputs
    /// are being rejected, with the last reason) and `shatter: simulation`
    /// (steps, hits, fragments, wall time per stage in s).
    pub fn diagnostics(&self, stamp: Time) -> msgs::DiagnosticArray {
        let kv = |k: &str, v: String| msgs::KeyValue { key: k.into(), value: v };
        let st = &self.stats;
        let d = &self.diag;
        let inputs = msgs::DiagnosticStatus {
            level: if d.rejected_since > 0 {
                msgs::DiagnosticStatus::WARN
            } else {
                msgs::DiagnosticStatus::OK
            },
            name: "shatter: inputs".into(),
            message: if d.rejected_since > 0 {
                format!(
                    "{} inputs rejected since the last report (last: {})",
                    d.rejected_since, d.last_rejection
                )
            } else {
                "inputs accepted".into()
            },
            hardware_id: String::new(),
            values: vec![
                kv("impacts_received", st.impacts_received.to_string()),
                kv("impacts_rejected", st.impacts_rejected.to_string()),
                kv("impacts_applied", st.impacts_applied.to_string()),
                kv("projectiles_received", st.projectiles_received.to_string()),
                kv("projectiles_rejected", st.projectiles_rejected.to_string()),
                kv("projectiles_launched", st.projectiles_launched.to_string()),
                kv("contacts_received", st.contacts_received.to_string()),
                kv("contacts_rejected", st.contacts_rejected.to_string()),
                kv("contacts_applied", st.contacts_applied.to_string()),
                kv("contacts_ignored", st.contacts_ignored.to_string()),
                kv("rejected_since_last_report", d.rejected_since.to_string()),
                kv("last_rejection", d.last_rejection.clone()),
            ],
        };
        let t = &d.stages;
        let sim = msgs::DiagnosticStatus {
            level: msgs::DiagnosticStatus::OK,
            name: "shatter: simulation".into(),
            message: format!(
                "{} steps, {} hits, {} fragments, {:.3} s simulated",
                st.steps,
                st.hits,
                self.world.fragment_count(),
                self.time()
            ),
            hardware_id: String::new(),
            values: [
                kv("sim_time_s", format!("{:.6}", self.time())),
                kv("steps", st.steps.to_string()),
                kv("hits", st.hits.to_string()),
                kv("fractures", st.fractures.to_string()),
                kv("fragments", self.world.fragment_count().to_string()),
                // Fragment mass the debris budget removed so far, kg (what
                // the fragments on `fragments` lack of their objects' mass).
                kv("removed_mass_kg", format!("{:e}", self.world.rigid.removed_mass())),
                kv("oversized_markers", st.oversized.to_string()),
            ]
            .into_iter()
            .chain(
                self.params
                    .diagnostics_wall_times
                    .then(|| {
                        [
                            kv("step_wall_s_total", format!("{:.6}", d.step_wall_s)),
                            kv("step_wall_s_max_since_last_report", format!("{:.6}", d.step_wall_max_s)),
                            kv("hit_wall_s_total", format!("{:.6}", d.hit_wall_s)),
                            kv("stage_preprocess_s", format!("{:.6}", t.preprocess_s)),
                            kv("stage_shell_s", format!("{:.6}", t.shell_s)),
                            kv("stage_springs_build_s", format!("{:.6}", t.springs_build_s)),
                            kv("stage_springs_s", format!("{:.6}", t.springs_s)),
                            kv("stage_fracture_s", format!("{:.6}", t.fracture_s)),
                            kv("stage_fragments_s", format!("{:.6}", t.fragments_s)),
                            kv("stage_cached_shells", t.cached_shells.to_string()),
                        ]
                    })
                    .into_iter()
                    .flatten(),
            )
            .collect(),
        };
        msgs::DiagnosticArray { header: header(&self.params.frame, stamp), status: vec![inputs, sim] }
    }

    fn validate_impact(&self, m: &msgs::Impact) -> Result<Valid, Rejected> {
        let l = &self.params.limits;
        let fields = [
            ("point.x", m.point.x),
            ("point.y", m.point.y),
            ("point.z", m.point.z),
            ("impulse.x", m.impulse.x),
            ("impulse.y", m.impulse.y),
            ("impulse.z", m.impulse.z),
            ("duration", m.duration),
            ("radius", m.radius),
        ];
        if let Some((name, _)) = fields.iter().find(|(_, v)| !v.is_finite()) {
            return Err(Rejected::NonFinite(name));
        }
        let impulse = V3::new(m.impulse.x, m.impulse.y, m.impulse.z);
        if impulse.norm() > l.max_impulse {
            return Err(Rejected::Impulse { got: impulse.norm(), max: l.max_impulse });
        }
        if !(0.0..=l.max_duration).contains(&m.duration) {
            return Err(Rejected::Duration(m.duration));
        }
        if !(0.0..=l.max_radius).contains(&m.radius) {
            return Err(Rejected::Radius(m.radius));
        }
        check_frame(&m.header, &self.params.frame)?;
        let point = P3::new(m.point.x, m.point.y, m.point.z);
        let object = if m.object.is_empty() {
            self.nearest_object(&point).ok_or_else(|| Rejected::UnknownObject(String::new()))?
        } else {
            self.world.find(&m.object).ok_or_else(|| Rejected::UnknownObject(m.object.clone()))?
        };
        if self.world.objects[object].body.is_none() {
            return Err(Rejected::Broken(self.world.objects[object].name.clone()));
        }
        let radius = if m.radius > 0.0 { m.radius } else { l.default_radius };
        Ok(Valid::Impact { object, point, impulse, duration: m.duration, radius })
    }

    /// Simulates an impact on object `object` into `res` (its hit and
    /// wall time); false if the object is already broken.
    fn apply_impact(
        &mut self,
        res: &mut StepOutput,
        object: usize,
        point: P3,
        impulse: V3,
        duration: f64,
        radius: f64,
    ) -> Result<bool, Error> {
        let t = Instant::now();
        let hit = self.world.impact_spread(object, point, impulse, duration, radius)?;
        res.fracture_s += t.elapsed().as_secs_f64();
        let Some(hit) = hit else { return Ok(false) };
        self.stats.impacts_applied += 1;
        res.hits.push((object, hit));
        Ok(true)
    }

    /// A contact report: per intact object it names (a `::`-separated part
    /// of a collision's scoped name, `model::link::collision`), the force
    /// on it summed over the contact points; objects pressed with at least
    /// `contacts.min_force` get the impulse force x `report_time`.
    /// Positions and forces are in the world frame (Gazebo's contact
    /// sensor: its header names the sensor, not a frame), taken as the
    /// fixed frame.
    fn validate_contacts(&mut self, m: &msgs::Contacts) -> Result<Valid, Rejected> {
        let finite = |v: &msgs::Vector3| v.x.is_finite() && v.y.is_finite() && v.z.is_finite();
        for c in &m.contacts {
            if !c.positions.iter().all(finite) {
                return Err(Rejected::NonFinite("contacts.positions"));
            }
            let forces = c.wrenches.iter().flat_map(|w| [&w.body_1_wrench.force, &w.body_2_wrench.force]);
            if !forces.into_iter().all(finite) {
                return Err(Rejected::NonFinite("contacts.wrenches"));
            }
        }
        let dt = self.params.contacts.report_time;
        let mut per_object: Vec<(usize, Press)> = vec![];
        for c in &m.contacts {
            let mut used = false;
            for (side, entity) in [(0, &c.collision1), (1, &c.collision2)] {
                let Some(object) = self.contact_object(&entity.name) else { continue };
                let (mut force, mut weighted, mut weight) = (V3::zeros(), V3::zeros(), 0.0);
                for (k, w) in c.wrenches.iter().enumerate() {
                    let f = if side == 0 { &w.body_1_wrench.force } else { &w.body_2_wrench.force };
                    let f = V3::new(f.x, f.y, f.z);
                    let Some(p) = c.positions.get(k).or(c.positions.first()) else { continue };
                    force += f;
                    weighted += V3::new(p.x, p.y, p.z) * f.norm();
                    weight += f.norm();
                }
                if force.norm() < self.params.contacts.min_force || weight <= 0.0 {
                    continue;
                }
                used = true;
                let p = Press { impulse: force * dt, weighted, weight, reports: 0 };
                match per_object.iter_mut().find(|e| e.0 == object) {
                    Some(e) => e.1.add(&p),
                    None => per_object.push((object, Press { reports: 1, ..p })),
                }
            }
            if used {
                self.stats.contacts_applied += 1;
            } else {
                self.stats.contacts_ignored += 1;
            }
        }
        Ok(Valid::Contacts(per_object))
    }

    /// The intact object a collision's scoped name (`model::link::collision`)
    /// names: its last part that is an object's name.
    fn contact_object(&self, name: &str) -> Option<usize> {
        let i = name.rsplit("::").find_map(|part| self.world.find(part))?;
        self.world.objects[i].body.is_some().then_some(i)
    }

    fn validate_projectile(&self, m: &msgs::Projectile) -> Result<Valid, Rejected> {
        let l = &self.params.limits;
        let fields = [
            ("position.x", m.position.x),
            ("position.y", m.position.y),
            ("position.z", m.position.z),
            ("velocity.x", m.velocity.x),
            ("velocity.y", m.velocity.y),
            ("velocity.z", m.velocity.z),
            ("mass", m.mass),
            ("radius", m.radius),
        ];
        if let Some((name, _)) = fields.iter().find(|(_, v)| !v.is_finite()) {
            return Err(Rejected::NonFinite(name));
        }
        let velocity = V3::new(m.velocity.x, m.velocity.y, m.velocity.z);
        if !(m.mass > 0.0 && m.mass <= l.max_projectile_mass) {
            return Err(Rejected::Projectile(format!(
                "mass {} kg outside (0, {}]",
                m.mass, l.max_projectile_mass
            )));
        }
        if !(m.radius > 0.0 && m.radius <= l.max_projectile_radius) {
            return Err(Rejected::Projectile(format!(
                "radius {} m outside (0, {}]",
                m.radius, l.max_projectile_radius
            )));
        }
        if velocity.norm() > l.max_projectile_speed {
            return Err(Rejected::Projectile(format!(
                "speed {} m/s above {}",
                velocity.norm(),
                l.max_projectile_speed
            )));
        }
        check_frame(&m.header, &self.params.frame)?;
        let position = P3::new(m.position.x, m.position.y, m.position.z);
        Ok(Valid::Projectile { position, velocity, mass: m.mass, radius: m.radius })
    }

    /// The intact object with a surface vertex nearest to `p` (where it is now).
    fn nearest_object(&self, p: &P3) -> Option<usize> {
        let w = &self.world;
        let d = |i: usize| {
            let o = &w.objects[i];
            let Some(b) = o.body else { return f64::INFINITY };
            let pose = w.rigid.pose(b).unwrap_or_else(Isometry3::identity);
            let q = pose.inverse_transform_point(p);
            o.mesh.positions.iter().map(|v| (v - q).norm()).fold(f64::INFINITY, f64::min)
        };
        (0..w.objects.len()).filter(|&i| d(i).is_finite()).min_by(|&a, &b| d(a).total_cmp(&d(b)))
    }

    /// Current pose of object `i`'s link frame (while intact), world frame.
    fn link_pose(&self, i: usize) -> Option<Isometry3<f64>> {
        let o = &self.world.objects[i];
        let b = o.body?;
        Some(self.world.rigid.pose(b)? * o.link_pose)
    }

    /// /tf: the frame of every intact object, fragment and projectile that
    /// moves (`all`: every frame).
    pub fn tf(&self, stamp: Time, all: bool) -> msgs::TFMessage {
        let w = &self.world;
        let mut transforms = vec![];
        let mut push = |frame: String, pose: Isometry3<f64>| {
            transforms.push(msgs::TransformStamped {
                header: header(&self.params.frame, stamp),
                child_frame_id: frame,
                transform: (&pose).into(),
            })
        };
        for (i, o) in w.objects.iter().enumerate() {
            if let (Some(b), Some(pose)) = (o.body, self.link_pose(i)) {
                if all || !w.rigid.is_sleeping(b) {
                    push(o.name.clone(), pose);
                }
            }
            for p in &o.fragments {
                if let Some(d) = w.rigid.pose(p.body) {
                    if all || !w.rigid.is_sleeping(p.body) {
                        push(fragment_frame(&o.name, p.id), d * p.frame);
                    }
                }
            }
        }
        for p in &w.projectiles {
            if let Some(c) = w.rigid.center_of_mass(p.body) {
                push(projectile_frame(p.id), Isometry3::translation(c.x, c.y, c.z));
            }
        }
        msgs::TFMessage { transforms }
    }

    /// All fragments that are rigid bodies, in the world frame.
    pub fn fragments(&self, stamp: Time) -> msgs::FragmentArray {
        let w = &self.world;
        let mut fragments = vec![];
        for o in &w.objects {
            for p in &o.fragments {
                let (Some(d), Some((v, av))) = (w.rigid.pose(p.body), w.rigid.velocity(p.body)) else {
                    continue;
                };
                let bb = p.surface.aabb();
                let half = |k: usize| 0.5 * (bb.max[k] - bb.min[k]).max(0.0);
                fragments.push(msgs::Fragment {
                    object: o.name.clone(),
                    id: p.id,
                    frame_id: fragment_frame(&o.name, p.id),
                    pose: (&(d * p.frame)).into(),
                    twist: msgs::Twist { linear: v.into(), angular: av.into() },
                    mass: p.mass,
                    half_extents: msgs::Vector3 { x: half(0), y: half(1), z: half(2) },
                    triangle_count: p.surface.triangles.len() as u32,
                    created: self.stamp_at(p.created),
                });
            }
        }
        msgs::FragmentArray { header: header(&self.params.frame, stamp), fragments }
    }

    /// Markers drawing object `i` now: the intact object in its link frame,
    /// or its fragments in theirs; with `replace`, DELETEs of what was
    /// drawn before come first.
    fn object_markers(&mut self, i: usize, stamp: Time, replace: bool) -> Vec<Marker> {
        let o = &self.world.objects[i];
        let pubd = &mut self.markers[i];
        let mut out: Vec<Marker> = vec![];
        if replace {
            out.extend(pubd.ids.iter().map(|&id| Marker {
                header: header(&self.params.frame, stamp),
                ns: o.name.clone(),
                id,
                action: Marker::DELETE,
                ..Default::default()
            }));
        }
        pubd.ids.clear();
        let first = out.len();
        let mut next = pubd.next;
        if o.body.is_some() {
            out.extend(self.intact[i].iter().map(|m| {
                let id = next;
                next += 1;
                Marker { id, header: header(&m.header.frame_id, stamp), ..m.clone() }
            }));
        } else {
            let [r, g, b, a] = o.material.color;
            let c = ColorRGBA { r, g, b, a };
            for p in &o.fragments {
                let frame = fragment_frame(&o.name, p.id);
                out.extend(markers::triangle_markers(&o.name, &frame, &p.surface, c, stamp, &mut next));
            }
        }
        pubd.next = next;
        pubd.ids.extend(out[first..].iter().map(|m| m.id));
        out
    }

    /// Spheres for projectiles just launched, DELETEs for retired ones.
    fn projectile_markers(&mut self, launched: &[crate::world::Projectile], stamp: Time) -> Vec<Marker> {
        let alive: Vec<u32> = self.world.projectiles.iter().map(|p| p.id).collect();
        let mut out = vec![];
        self.projectile_markers.retain(|(pid, m)| {
            let keep = alive.contains(pid);
            if !keep {
                out.push(Marker {
                    header: header(&self.params.frame, stamp),
                    ns: PROJECTILES.into(),
                    id: m.id,
                    action: Marker::DELETE,
                    ..Default::default()
                });
            }
            keep
        });
        for p in launched.iter().filter(|p| alive.contains(&p.id)) {
            let id = self.next_projectile_marker;
            self.next_projectile_marker += 1;
            let d = 2.0 * p.radius;
            let m = Marker {
                header: header(&projectile_frame(p.id), stamp),
                ns: PROJECTILES.into(),
                id,
                type_: Marker::SPHERE,
                action: Marker::ADD,
                pose: markers::identity(),
                scale: msgs::Vector3 { x: d, y: d, z: d },
                color: ColorRGBA { r: 0.75, g: 0.75, b: 0.8, a: 1.0 },
                frame_locked: true,
                ..Default::default()
            };
            self.projectile_markers.push((p.id, m.clone()));
            out.push(m);
        }
        out
    }

    /// The whole scene as markers: a DELETEALL, every static link, every
    /// object (intact or in fragments) and every live projectile.
    fn snapshot(&mut self, stamp: Time) -> Vec<Marker> {
        let mut out = vec![markers::delete_all(&self.params.frame, stamp)];
        for f in &self.fixed {
            out.extend(f.markers.iter().map(|m| Marker { header: header(&f.name, stamp), ..m.clone() }));
        }
        // Ids start over: the DELETEALL cleared the old ones.
        self.markers.iter_mut().for_each(|p| *p = Published::default());
        for i in 0..self.world.objects.len() {
            out.extend(self.object_markers(i, stamp, false));
        }
        out.extend(
            self.projectile_markers
                .iter()
                .map(|(_, m)| Marker { header: header(&m.header.frame_id, stamp), ..m.clone() }),
        );
        out
    }

    /// Whether anyone wants markers (the node: a `markers` subscriber or a
    /// recording). While not, steps build no geometry (a break costs no
    /// marker work); when wanted again, the next step sends a snapshot.
    /// On by default.
    pub fn set_markers_wanted(&mut self, wanted: bool) {
        if wanted && !self.markers_wanted {
            self.marker_log.request();
        }
        self.markers_wanted = wanted;
    }

    /// Asks for a marker snapshot at the next step (the transport lost a
    /// marker message, so subscribers and the history may be incomplete).
    pub fn resync_markers(&mut self) {
        self.marker_log.request();
    }

    /// The marker messages of `changes`, or a snapshot when the changes
    /// would push the last snapshot out of the history (or one is due).
    fn marker_messages(&mut self, changes: Vec<Marker>, stamp: Time) -> Vec<MarkerArray> {
        let changes = if self.marker_log.due() { vec![] } else { pack_markers(changes) };
        let msgs = match self.marker_log.plan(changes, self.params.marker_history) {
            Plan::Changes(c) => c,
            Plan::Snapshot => {
                let snap = pack_markers(self.snapshot(stamp));
                self.marker_log.snapshot_sent(snap.len());
                self.stats.marker_snapshots += 1;
                if snap.len() > self.params.marker_history {
                    self.stats.marker_history_overflows += 1;
                    tracing::warn!(
                        "the scene takes {} marker messages, more than marker_history = {}: \
                         late subscribers miss part of it",
                        snap.len(),
                        self.params.marker_history
                    );
                }
                snap
            }
        };
        self.stats.oversized += msgs
            .iter()
            .flat_map(|m| &m.markers)
            .filter(|m| markers::marker_bytes(m) > MAX_MARKER_BYTES)
            .count() as u64;
        msgs
    }
}

/// TF frame of fragment `id` of object `object`.
pub fn fragment_frame(object: &str, id: u32) -> String {
    format!("{object}/fragment_{id}")
}

/// TF frame of projectile `id`.
pub fn projectile_frame(id: u32) -> String {
    format!("projectile_{id}")
}

fn check_frame(h: &Header, fixed: &str) -> Result<(), Rejected> {
    let frame = h.frame_id.trim_start_matches('/');
    if frame.is_empty() || frame == fixed {
        Ok(())
    } else {
        Err(Rejected::Frame(h.frame_id.clone()))
    }
}
