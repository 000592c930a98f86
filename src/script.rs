//! Experiment scripts: a short YAML list of timed impacts and projectiles
//! (text in, messages out; no I/O). `shatter impacts` turns one into a bag.
//!
//! ```yaml
//! duration: 1.0            # s of simulated time
//! frame: world             # optional: default frame of points and vectors
//! events:
//!   - at: 0.2              # s, simulated time
//!     impact: {object: tile, point: [-0.3, -0.15, 0.758], impulse: [0, 0, -1.5], duration: 0.0, radius: 0.004}
//!   - at: 0.1
//!     projectile: {position: [0.3, 0.2, 0.8], velocity: [-10, 0, 0], mass: 0.025, radius: 0.01}
//! ```
//!
//! Units are SI: s, m, N*s, m/s, kg. `frame` (per event or for the whole
//! script) names the frame points and vectors are given in; the node takes
//! only its fixed frame (`world`, or empty) for now: others are rejected.
//! Unknown keys are errors; every error names the line.

use serde::Deserialize;

use crate::msgs::{Header, Impact, Point, Projectile, Time, Vector3};

/// A script that does not parse or validate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}{message}", if *line > 0 { format!("line {line}: ") } else { String::new() })]
pub struct ScriptError {
    /// 1-based line (0 when unknown).
    pub line: usize,
    /// What is wrong.
    pub message: String,
}

/// What happens at an event.
#[derive(Debug, Clone, PartialEq)]
pub enum EventKind {
    /// An impulse on an object (the `/impacts` message).
    Impact(Impact),
    /// A ball thrown into the scene (the `/projectiles` message).
    Projectile(Projectile),
}

/// One timed event.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// Simulated time, s.
    pub at: f64,
    /// What happens; the message's `header.stamp` is `at`.
    pub kind: EventKind,
    /// The line of the event in the script (for messages).
    pub line: usize,
}

/// A parsed experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct Script {
    /// Simulated time the experiment runs, s.
    pub duration: f64,
    /// Events sorted by time (ties keep script order).
    pub events: Vec<Event>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScript {
    duration: f64,
    #[serde(default)]
    frame: Option<String>,
    #[serde(default)]
    events: Vec<serde_yaml_ng::Value>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEvent {
    at: f64,
    #[serde(default)]
    impact: Option<RawImpact>,
    #[serde(default)]
    projectile: Option<RawProjectile>,
    /// Free text (what the event stands for).
    #[serde(default)]
    #[allow(dead_code)]
    note: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawImpact {
    #[serde(default)]
    object: String,
    point: [f64; 3],
    impulse: [f64; 3],
    #[serde(default)]
    duration: f64,
    #[serde(default)]
    radius: f64,
    #[serde(default)]
    frame: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawProjectile {
    position: [f64; 3],
    velocity: [f64; 3],
    mass: f64,
    #[serde(default)]
    radius: f64,
    #[serde(default)]
    frame: Option<String>,
}

fn yaml_err(e: &serde_yaml_ng::Error, line_offset: usize) -> ScriptError {
    let line = e.location().map(|l| l.line() + line_offset).unwrap_or(0);
    // serde_yaml_ng appends " at line L column C"; the line is reported separately.
    let msg = e.to_string();
    let message = match msg.find(" at line ") {
        Some(i) => msg[..i].to_string(),
        None => msg,
    };
    ScriptError { line, message }
}

/// The 1-based lines where each item of the top-level `events:` list starts.
fn event_lines(text: &str) -> Vec<usize> {
    let mut lines = Vec::new();
    let mut in_events = false;
    let mut indent: Option<usize> = None;
    for (i, l) in text.lines().enumerate() {
        let body = l.trim_start();
        if body.is_empty() || body.starts_with('#') {
            continue;
        }
        let ind = l.len() - body.len();
        if ind == 0 {
            in_events = body.starts_with("events:");
            continue;
        }
        if in_events && (body.starts_with("- ") || body == "-") {
            if indent.is_none() {
                indent = Some(ind);
            }
            if Some(ind) == indent {
                lines.push(i + 1);
            }
        }
    }
    lines
}

fn finite3(v: [f64; 3], what: &str, line: usize) -> Result<[f64; 3], ScriptError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(v)
    } else {
        Err(ScriptError { line, message: format!("{what} must be finite, got {v:?}") })
    }
}

/// Parses and validates an experiment script.
pub fn parse(text: &str) -> Result<Script, ScriptError> {
    let raw: RawScript = serde_yaml_ng::from_str(text).map_err(|e| yaml_err(&e, 0))?;
    if !(raw.duration.is_finite() && raw.duration > 0.0) {
        return Err(ScriptError {
            line: 1,
            message: format!("duration must be positive (s), got {}", raw.duration),
        });
    }
    let lines = event_lines(text);
    let default_frame = raw.frame.unwrap_or_else(|| "world".to_string());
    let mut events = Vec::with_capacity(raw.events.len());
    for (k, v) in raw.events.into_iter().enumerate() {
        let line = lines.get(k).copied().unwrap_or(0);
        let ev: RawEvent = serde_yaml_ng::from_value(v).map_err(|e| ScriptError {
            line,
            message: format!("event {}: {}", k + 1, yaml_err(&e, 0).message),
        })?;
        let bad = |message: String| ScriptError { line, message: format!("event {}: {message}", k + 1) };
        if !(ev.at.is_finite() && ev.at >= 0.0 && ev.at <= raw.duration) {
            return Err(bad(format!("at = {} s is outside [0, duration = {} s]", ev.at, raw.duration)));
        }
        let stamp = Time::from_secs(ev.at);
        let kind = match (ev.impact, ev.projectile) {
            (Some(i), None) => {
                let point = finite3(i.point, "point", line)?;
                let impulse = finite3(i.impulse, "impulse", line)?;
                if !(i.duration.is_finite() && i.duration >= 0.0) {
                    return Err(bad(format!("impact duration must be >= 0 s, got {}", i.duration)));
                }
                if !(i.radius.is_finite() && i.radius >= 0.0) {
                    return Err(bad(format!("impact radius must be >= 0 m, got {}", i.radius)));
                }
                EventKind::Impact(Impact {
                    header: Header { stamp, frame_id: i.frame.unwrap_or_else(|| default_frame.clone()) },
                    object: i.object,
                    point: Point { x: point[0], y: point[1], z: point[2] },
                    impulse: Vector3 { x: impulse[0], y: impulse[1], z: impulse[2] },
                    duration: i.duration,
                    radius: i.radius,
                })
            }
            (None, Some(p)) => {
                let position = finite3(p.position, "position", line)?;
                let velocity = finite3(p.velocity, "velocity", line)?;
                if !(p.mass.is_finite() && p.mass > 0.0) {
                    return Err(bad(format!("projectile mass must be positive (kg), got {}", p.mass)));
                }
                if !(p.radius.is_finite() && p.radius >= 0.0) {
                    return Err(bad(format!("projectile radius must be >= 0 m, got {}", p.radius)));
                }
                EventKind::Projectile(Projectile {
                    header: Header { stamp, frame_id: p.frame.unwrap_or_else(|| default_frame.clone()) },
                    position: Point { x: position[0], y: position[1], z: position[2] },
                    velocity: Vector3 { x: velocity[0], y: velocity[1], z: velocity[2] },
                    mass: p.mass,
                    radius: p.radius,
                })
            }
            (Some(_), Some(_)) => {
                return Err(bad("has both 'impact' and 'projectile' (one per event)".into()))
            }
            (None, None) => return Err(bad("needs 'impact' or 'projectile'".into())),
        };
        events.push(Event { at: ev.at, kind, line });
    }
    events.sort_by(|a, b| a.at.total_cmp(&b.at));
    Ok(Script { duration: raw.duration, events })
}

#[cfg(test)]
mod tests {
    use super::*;

    const OK: &str = "duration: 1.0   # s\nevents:\n  - at: 0.2\n    impact: {object: tile, point: [0.0, 0.3, 0.78], impulse: [0, 0, -1.5]}\n  - at: 0.1\n    projectile:\n      position: [0.3, 0.2, 0.8]\n      velocity: [-10, 0, 0]\n      mass: 0.025\n      radius: 0.01\n      frame: glass\n";

    #[test]
    fn parses_sorts_and_stamps() {
        let s = parse(OK).unwrap();
        assert_eq!(s.duration, 1.0);
        assert_eq!(s.events.len(), 2);
        assert_eq!(s.events[0].at, 0.1);
        assert_eq!(s.events[0].line, 5);
        assert_eq!(s.events[1].line, 3);
        match &s.events[0].kind {
            EventKind::Projectile(p) => {
                assert_eq!(p.header.frame_id, "glass");
                assert_eq!(p.header.stamp, Time { sec: 0, nanosec: 100_000_000 });
                assert_eq!(p.mass, 0.025);
            }
            k => panic!("{k:?}"),
        }
        match &s.events[1].kind {
            EventKind::Impact(i) => {
                assert_eq!(i.header.frame_id, "world");
                assert_eq!(i.impulse.z, -1.5);
            }
            k => panic!("{k:?}"),
        }
    }

    #[test]
    fn errors_name_the_line() {
        let e = parse(&OK.replace("radius: 0.01", "radius: 0.01\n      colour: red")).unwrap_err();
        assert_eq!(e.line, 5, "{e}");
        assert!(e.message.contains("colour"), "{e}");
        let e = parse(&OK.replace("mass: 0.025", "mass: -1")).unwrap_err();
        assert_eq!(e.line, 5, "{e}");
        let e = parse(&OK.replace("at: 0.2", "at: 2.0")).unwrap_err();
        assert_eq!(e.line, 3, "{e}");
        let e = parse("duration: 1\nfoo: 2\n").unwrap_err();
        assert_eq!(e.line, 2, "{e}");
        let e = parse("duration: 1\nevents:\n  - at: 0.5\n").unwrap_err();
        assert_eq!(e.line, 3, "{e}");
        assert!(parse("").is_err());
        assert!(parse("duration: [1").is_err());
    }
}
