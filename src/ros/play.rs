//! `shatter replay --publish`: a replay's messages onto DDS, paced by their
//! log times (real time, or `rate` times faster), the way `ros2 bag play`
//! plays a bag. The simulation has run before (as fast as it goes, into
//! memory), so the pace is the bag's, not the simulation's: a hit that
//! took seconds to compute plays in the milliseconds it lasted.
//!
//! - Payloads go out byte for byte as the bag holds them (CDR, little
//!   endian): [`RawCdr`] hands the bytes after the 4-byte encapsulation
//!   header to ros2-client's CDR serializer, which writes them unchanged.
//!   So any type plays, ours or not.
//! - Topics keep their bag names (root namespace); QoS as the node's
//!   ([`Qos::for_topic`]: latched `/tf_static` and markers; markers keep
//!   `marker_history` samples, as the node's).
//! - Markers go out from their own thread at most
//!   [`super::MARKER_BYTES_PER_S`] (a burst of geometry would overflow a
//!   Fast DDS reader's socket buffer, see there), so state messages keep
//!   their times.
//! - Before the first message the player waits `delay` (s), for discovery
//!   to match the new writers with the subscribers already there; after the
//!   last one `linger` (s), for reliable repairs and late joiners of the
//!   latched topics.
//! - Ctrl-C (or SIGTERM) stops it between two messages.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread;
use std::time::{Duration, Instant};

use ros2_client::qos::Durability;
use ros2_client::{NodeName, NodeOptions, QosProfile};
use serde::ser::SerializeTuple;

use super::{setup, RosError};
use crate::bag::{self, Encoded, Qos};
use crate::Error;

/// A CDR payload (without its 4-byte encapsulation header) that serializes
/// as itself: a CDR tuple of `u8` has no length prefix and no padding, so
/// the serializer writes exactly these bytes, and since they start at the
/// payload's offset 0, the alignment of everything inside is the original's.
pub struct RawCdr(pub Vec<u8>);

impl serde::Serialize for RawCdr {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(self.0.len())?;
        for b in &self.0 {
            t.serialize_element(b)?;
        }
        t.end()
    }
}

/// How to play.
#[derive(Debug, Clone)]
pub struct PlayOptions {
    /// Wall seconds per simulated second is `1 / rate` (1: real time).
    pub rate: f64,
    /// Use only the loopback interface (also if `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`).
    pub localhost: bool,
    /// Wait before the first message, s (discovery).
    pub delay: f64,
    /// Wait after the last message, s (repairs, late joiners of latched topics).
    pub linger: f64,
    /// Keep-last depth of the markers topic (the node's `marker_history`).
    pub marker_history: usize,
    /// Topics not played (the inputs: a live node would act on them).
    pub skip: Vec<String>,
}

impl Default for PlayOptions {
    fn default() -> Self {
        PlayOptions {
            rate: 1.0,
            localhost: false,
            delay: 1.0,
            linger: 1.0,
            marker_history: 100,
            skip: vec!["/impacts".into(), "/projectiles".into(), "/contacts".into()],
        }
    }
}

/// What the player did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct PlayReport {
    /// The DDS domain (`ROS_DOMAIN_ID`).
    pub domain_id: u16,
    /// The rate played at (simulated s per wall s).
    pub rate: f64,
    /// Messages published, per topic.
    pub published: BTreeMap<String, u64>,
    /// Messages not played (skipped topics), per topic.
    pub skipped: BTreeMap<String, u64>,
    /// Publish calls that failed.
    pub publish_errors: u64,
    /// Bag time played: last minus first log time, s.
    pub bag_s: f64,
    /// Wall time from the first message to the last, s.
    pub wall_s: f64,
    /// How late messages went out against their schedule: median, 99th
    /// percentile, worst, ms (state messages; markers are paced).
    pub late_p50_ms: f64,
    /// See `late_p50_ms`.
    pub late_p99_ms: f64,
    /// See `late_p50_ms`.
    pub late_max_ms: f64,
    /// The topic and log time (ns) of the latest state message.
    pub late_max_at: Option<(String, u64)>,
    /// The longest `publish` call of a state message, ms (it blocks while
    /// the DDS participant sends a large marker sample).
    pub publish_max_ms: f64,
    /// Marker messages: the worst lateness, ms (their pacing included).
    pub markers_late_max_ms: f64,
    /// The longest `publish` call of a marker message, ms.
    pub markers_publish_max_ms: f64,
    /// `end` (all played) or `signal`.
    pub stopped_by: String,
}

/// The node's profile of a bag QoS (reliable, keep-last, `publish` waits
/// at most 100 ms; [`Qos::for_topic`] gives no other reliability).
fn profile(q: Qos) -> QosProfile {
    let durability = match q.durability {
        bag::qos::Durability::Volatile => Durability::Volatile,
        bag::qos::Durability::TransientLocal => Durability::TransientLocal,
    };
    super::qos(durability, q.depth.max(1) as usize)
}

/// `pkg/msg/Type` (or `pkg/Type`) as its package and type.
fn type_name(t: &str) -> Result<(&str, &str), RosError> {
    match t.split('/').collect::<Vec<_>>().as_slice() {
        [pkg, "msg", ty] | [pkg, ty] if !pkg.is_empty() && !ty.is_empty() => Ok((pkg, ty)),
        _ => Err(RosError::Setup(format!("type '{t}': not pkg/msg/Type"))),
    }
}

/// Sleeps until `t` or until `stop`; returns false if stopped.
fn sleep_until(t: Instant, stop: &AtomicBool) -> bool {
    loop {
        if stop.load(Ordering::Relaxed) {
            return false;
        }
        let now = Instant::now();
        if now >= t {
            return true;
        }
        thread::sleep((t - now).min(Duration::from_millis(20)));
    }
}

type Pub = ros2_client::Publisher<RawCdr>;

/// Plays `msgs` onto DDS in log-time order (ties in their order: a
/// replay writes a fracture event stamped at its split, before the step's
/// end, after messages of the step's end). `progress` sees the bag time
/// played (s from the first message). Setting `stop` (the caller's
/// Ctrl-C/SIGTERM handler) ends it between two messages.
pub fn play(
    mut msgs: Vec<Encoded>,
    opts: &PlayOptions,
    stop: &Arc<AtomicBool>,
    progress: &dyn Fn(f64),
) -> Result<PlayReport, Error> {
    msgs.sort_by_key(|m| m.log_time_ns);
    if !(opts.rate.is_finite() && opts.rate > 0.0) {
        return Err(Error::Usage(format!("--rate {}: must be a positive number", opts.rate)));
    }
    let domain_id = super::domain_id_from_env()?;
    let context = super::context(domain_id, opts.localhost || super::localhost_from_env())?;
    let mut node = context
        .new_node(NodeName::new("/", "shatter_replay").map_err(setup("node name"))?, NodeOptions::new())
        .map_err(setup("node"))?;
    let mut rep = PlayReport { domain_id, rate: opts.rate, stopped_by: "end".into(), ..Default::default() };
    let mut pubs: BTreeMap<String, Arc<Pub>> = BTreeMap::new();
    for m in &msgs {
        if opts.skip.contains(&m.topic) {
            *rep.skipped.entry(m.topic.clone()).or_default() += 1;
            continue;
        }
        if m.payload.get(..2) != Some(&[0, 1]) {
            return Err(RosError::Setup(format!(
                "{} at {} ns: not a little-endian CDR payload",
                m.topic, m.log_time_ns
            ))
            .into());
        }
        if !pubs.contains_key(&m.topic) {
            let mut q = Qos::for_topic(&m.topic);
            if m.topic.rsplit('/').next() == Some("markers") {
                q.depth = opts.marker_history as u32;
            }
            let (pkg, ty) = type_name(m.type_name)?;
            let p = super::publisher::<RawCdr>(&mut node, &m.topic, pkg, ty, profile(q))?;
            pubs.insert(m.topic.clone(), Arc::new(p));
        }
    }
    let Some(t0_ns) = msgs.iter().find(|m| pubs.contains_key(&m.topic)).map(|m| m.log_time_ns) else {
        return Ok(rep);
    };
    tracing::info!("publishing {} topics on domain {domain_id} at {}x real time", pubs.len(), opts.rate);
    let start = Instant::now() + Duration::from_secs_f64(opts.delay.max(0.0));
    let due =
        |t_ns: u64| start + Duration::from_secs_f64(t_ns.saturating_sub(t0_ns) as f64 * 1e-9 / opts.rate);

    // Markers: their own thread, paced in bytes.
    let (mtx, mrx) = mpsc::channel::<(Instant, Arc<Pub>, Vec<u8>)>();
    let mstop = stop.clone();
    let markers = thread::Builder::new()
        .name("shatter-play-markers".into())
        .spawn(move || {
            let (mut late_max, mut sent, mut errors, mut longest) = (0.0f64, 0u64, 0u64, 0.0f64);
            let mut next = Instant::now();
            for (at, p, bytes) in mrx {
                if !sleep_until(at.max(next), &mstop) {
                    break;
                }
                let n = bytes.len();
                let t = Instant::now();
                let r = p.publish(RawCdr(bytes));
                longest = longest.max(t.elapsed().as_secs_f64() * 1e3);
                late_max = late_max.max((Instant::now() - at).as_secs_f64() * 1e3);
                match r {
                    Ok(()) => sent += 1,
                    Err(e) => {
                        errors += 1;
                        tracing::warn!("publish failed (markers): {e}");
                    }
                }
                next = Instant::now() + Duration::from_secs_f64(n as f64 / super::MARKER_BYTES_PER_S);
            }
            (late_max, sent, errors, longest)
        })
        .map_err(|e| RosError::Thread(e.to_string()))?;

    let mut late = vec![];
    let mut last_progress = Instant::now();
    let mut last_ns = t0_ns;
    let mut marker_topic = None;
    for m in msgs {
        let Some(p) = pubs.get(&m.topic) else { continue };
        let at = due(m.log_time_ns);
        last_ns = m.log_time_ns;
        let mut payload = m.payload;
        payload.drain(..4);
        if m.topic.rsplit('/').next() == Some("markers") {
            marker_topic.get_or_insert_with(|| m.topic.clone());
            let _ = mtx.send((at, p.clone(), payload));
            continue;
        }
        if !sleep_until(at, stop) {
            rep.stopped_by = "signal".into();
            break;
        }
        let t = Instant::now();
        let r = p.publish(RawCdr(payload));
        rep.publish_max_ms = rep.publish_max_ms.max(t.elapsed().as_secs_f64() * 1e3);
        match r {
            Ok(()) => *rep.published.entry(m.topic.clone()).or_default() += 1,
            Err(e) => {
                rep.publish_errors += 1;
                tracing::warn!("publish failed ({}): {e}", m.topic);
            }
        }
        let l = (Instant::now() - at).as_secs_f64() * 1e3;
        if late.iter().all(|&x| x < l) {
            rep.late_max_at = Some((m.topic.clone(), m.log_time_ns));
        }
        late.push(l);
        if last_progress.elapsed() > Duration::from_millis(100) {
            progress(m.log_time_ns.saturating_sub(t0_ns) as f64 * 1e-9);
            last_progress = Instant::now();
        }
    }
    drop(mtx);
    let (mlate, msent, merr, mlongest) =
        markers.join().map_err(|_| RosError::Thread("marker thread panicked".into()))?;
    if stop.load(Ordering::Relaxed) {
        rep.stopped_by = "signal".into();
    }
    if let Some(t) = marker_topic {
        rep.published.insert(t, msent);
    }
    rep.publish_errors += merr;
    rep.markers_late_max_ms = mlate;
    rep.markers_publish_max_ms = mlongest;
    rep.bag_s = last_ns.saturating_sub(t0_ns) as f64 * 1e-9;
    rep.wall_s = start.elapsed().as_secs_f64();
    progress(rep.bag_s);
    late.sort_by(f64::total_cmp);
    rep.late_p50_ms = super::latency::quantile(&late, 0.5);
    rep.late_p99_ms = super::latency::quantile(&late, 0.99);
    rep.late_max_ms = late.last().copied().unwrap_or(0.0);
    if rep.stopped_by == "end" {
        sleep_until(Instant::now() + Duration::from_secs_f64(opts.linger.max(0.0)), stop);
    }
    drop(pubs);
    drop(node);
    drop(context);
    Ok(rep)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_cdr_serializes_to_its_own_bytes() {
        // A message with mixed alignment: the raw bytes must come out unchanged.
        let m = crate::msgs::Clock { clock: crate::msgs::Time { sec: 7, nanosec: 9 } };
        let full = crate::bag::cdr::encode(&m).unwrap();
        let raw = crate::bag::cdr::encode(&RawCdr(full[4..].to_vec())).unwrap();
        assert_eq!(raw, full);
        let f = crate::msgs::FractureEvent::default();
        let full = crate::bag::cdr::encode(&f).unwrap();
        assert_eq!(crate::bag::cdr::encode(&RawCdr(full[4..].to_vec())).unwrap(), full);
    }

    #[test]
    fn type_names_need_a_package_and_a_type() {
        assert!(type_name("shatter/msg/FragmentArray").is_ok());
        assert!(type_name("tf2_msgs/TFMessage").is_ok());
        assert!(type_name("FragmentArray").is_err());
        assert!(type_name("a/msg/").is_err());
    }
}
