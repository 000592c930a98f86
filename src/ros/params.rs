//! The node's ROS parameters: every key of [`SessionParams`] (the
//! `session:` section of config/shatter.yaml) as a dotted parameter name
//! (`step`, `world.window`, `limits.max_impulse`, `world.rigid.dt`, ...),
//! plus `scene` (string), `fast` (bool) and ros2-client's `use_sim_time`.
//! Units are the config's (SI: m, kg, s, N*s).
//!
//! Setting one at run time validates the whole parameter set; most take
//! effect at the next step or hit; `step`, `world.rigid.*`, `world.setup.*`
//! and `scene` take effect at the next `~/reset`; [`READ_ONLY`] ones are
//! set at start only.

use ros2_client::ParameterValue;
use serde_yaml_ng::{Number, Value as Yaml};

use super::args::Value;
use crate::session::SessionParams;

/// Parameters fixed at start: `marker_history` is the QoS depth of
/// `markers`, which a running publisher cannot change.
pub const READ_ONLY: [&str; 1] = ["marker_history"];

/// Parameters whose change needs a `~/reset` to take effect (prefixes).
pub const NEED_RESET: [&str; 4] = ["step", "world.rigid.", "world.setup.", "scene"];

// The parameters go through a YAML value tree, not JSON: JSON has no
// infinity, and a configuration's `.inf` (`world.quiet_transits`,
// `world.rigid.sibling_overlap`: "never", "off") would become null there
// and fail every later set. An enum's tagged variant (`!edges 40`) is named
// as JSON's externally tagged form was (`...resolution.edges`).

/// Every parameter of `p` (dotted names, in serialization order) with its
/// ROS value. `null` values (optional keys unset) are left out: ROS cannot
/// type them.
pub fn flatten(p: &SessionParams) -> Vec<(String, ParameterValue)> {
    let mut out = vec![];
    let y = serde_yaml_ng::to_value(p).unwrap_or(Yaml::Null);
    walk("", &y, &mut out);
    out.retain(|(k, _)| k != "epoch");
    out
}

fn join(prefix: &str, k: &str) -> String {
    if prefix.is_empty() {
        k.to_string()
    } else {
        format!("{prefix}.{k}")
    }
}

/// A tagged variant's name, as a key (`!edges` -> `edges`).
fn tag_name(t: &serde_yaml_ng::value::TaggedValue) -> String {
    t.tag.to_string().trim_start_matches('!').to_string()
}

fn walk(prefix: &str, y: &Yaml, out: &mut Vec<(String, ParameterValue)>) {
    match y {
        Yaml::Mapping(m) => {
            for (k, v) in m {
                if let Some(k) = k.as_str() {
                    walk(&join(prefix, k), v, out);
                }
            }
        }
        Yaml::Tagged(t) => walk(&join(prefix, &tag_name(t)), &t.value, out),
        other => {
            if let Some(v) = to_ros(other) {
                out.push((prefix.to_string(), v));
            }
        }
    }
}

fn to_ros(y: &Yaml) -> Option<ParameterValue> {
    Some(match y {
        Yaml::Bool(b) => ParameterValue::Boolean(*b),
        Yaml::Number(n) if n.is_i64() || n.is_u64() => ParameterValue::Integer(n.as_i64()?),
        Yaml::Number(n) => ParameterValue::Double(n.as_f64()?),
        Yaml::String(s) => ParameterValue::String(s.clone()),
        Yaml::Sequence(a) if a.iter().all(|v| v.is_number()) => {
            ParameterValue::DoubleArray(a.iter().filter_map(|v| v.as_f64()).collect())
        }
        Yaml::Sequence(a) if a.iter().all(|v| v.is_string()) => {
            ParameterValue::StringArray(a.iter().filter_map(|v| v.as_str().map(str::to_string)).collect())
        }
        _ => return None,
    })
}

/// The YAML value of `v` for a key whose value was `was`. Set values must
/// be finite (a configuration file may still say `.inf`).
fn to_yaml(v: &ParameterValue, was: &Yaml) -> Result<Yaml, String> {
    let num = |f: f64| {
        if f.is_finite() {
            Ok(Yaml::Number(Number::from(f)))
        } else {
            Err("not a finite number".to_string())
        }
    };
    Ok(match v {
        ParameterValue::Boolean(b) => Yaml::Bool(*b),
        // An integer where the key is a float is fine (rclpy sends 1 for 1.0).
        ParameterValue::Integer(i) if was.is_f64() => num(*i as f64)?,
        ParameterValue::Integer(i) => Yaml::Number(Number::from(*i)),
        ParameterValue::Double(d) => num(*d)?,
        ParameterValue::String(s) => Yaml::String(s.clone()),
        ParameterValue::DoubleArray(a) => {
            Yaml::Sequence(a.iter().map(|&d| num(d)).collect::<Result<_, _>>()?)
        }
        ParameterValue::IntegerArray(a) => {
            Yaml::Sequence(a.iter().map(|&i| num(i as f64)).collect::<Result<_, _>>()?)
        }
        ParameterValue::StringArray(a) => Yaml::Sequence(a.iter().cloned().map(Yaml::String).collect()),
        other => return Err(format!("unsupported parameter type {other:?}")),
    })
}

/// The ROS value of a command-line/file parameter.
pub fn from_arg(v: &Value) -> ParameterValue {
    match v {
        Value::Bool(b) => ParameterValue::Boolean(*b),
        Value::Integer(i) => ParameterValue::Integer(*i),
        Value::Double(d) => ParameterValue::Double(*d),
        Value::String(s) => ParameterValue::String(s.clone()),
        Value::Array(text) => match serde_yaml_ng::from_str::<Vec<f64>>(text) {
            Ok(a) => ParameterValue::DoubleArray(a),
            Err(_) => ParameterValue::String(text.clone()),
        },
    }
}

/// `p` with parameter `name` set to `v`, validated; an error names the
/// parameter and says why.
pub fn apply(p: &SessionParams, name: &str, v: &ParameterValue) -> Result<SessionParams, String> {
    let mut y = serde_yaml_ng::to_value(p).map_err(|e| e.to_string())?;
    let mut slot = &mut y;
    for part in name.split('.') {
        slot = match slot {
            Yaml::Mapping(m) => m.get_mut(part),
            Yaml::Tagged(t) if tag_name(t) == part => Some(&mut t.value),
            _ => None,
        }
        .ok_or_else(|| format!("no parameter '{name}'"))?;
    }
    if matches!(slot, Yaml::Mapping(_)) {
        return Err(format!("'{name}' is a group, not a parameter"));
    }
    *slot = to_yaml(v, slot)?;
    let out: SessionParams = serde_yaml_ng::from_value(y).map_err(|e| format!("{name}: {e}"))?;
    out.validate().map_err(|e| format!("{name}: {e}"))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_session_key_is_a_parameter_and_setting_one_is_validated() {
        let p = SessionParams::default();
        let all = flatten(&p);
        let names: Vec<&str> = all.iter().map(|(k, _)| k.as_str()).collect();
        for k in ["step", "world.window", "limits.max_impulse", "world.rigid.dt", "world.rigid.gravity"] {
            assert!(names.contains(&k), "{k} missing from {names:?}");
        }
        assert!(!names.contains(&"epoch"));
        let q = apply(&p, "world.window", &ParameterValue::Double(0.001)).unwrap();
        assert_eq!(q.world.window, 0.001);
        let q = apply(&p, "limits.max_impulse", &ParameterValue::Integer(5)).unwrap();
        assert_eq!(q.limits.max_impulse, 5.0);
        let g =
            apply(&p, "world.rigid.gravity", &ParameterValue::DoubleArray(vec![0.0, 0.0, -1.62])).unwrap();
        assert_eq!(g.world.rigid.gravity, [0.0, 0.0, -1.62]);
        assert!(apply(&p, "world.window", &ParameterValue::Double(-1.0)).is_err());
        // The quiet end of the window: positive (infinity, "never", only
        // from a configuration file: parameters are finite).
        let q = apply(&p, "world.quiet_transits", &ParameterValue::Double(1e9)).unwrap();
        assert_eq!(q.world.quiet_transits, 1e9);
        assert!(apply(&p, "world.quiet_transits", &ParameterValue::Double(f64::INFINITY)).is_err());
        assert!(apply(&p, "world.quiet_transits", &ParameterValue::Double(0.0)).is_err());
        assert!(apply(&p, "world.quiet_transits", &ParameterValue::Double(f64::NAN)).is_err());
        assert!(apply(&p, "step", &ParameterValue::String("fast".into())).is_err());
        assert!(apply(&p, "world.nope", &ParameterValue::Double(1.0)).unwrap_err().contains("no parameter"));
        assert!(apply(&p, "world", &ParameterValue::Double(1.0)).is_err());
    }

    /// Infinite values from a configuration file (`.inf`: "never", "off")
    /// are parameters too, and survive setting the others (JSON had made
    /// them null, and every later set failed).
    #[test]
    fn infinite_config_values_survive_sets() {
        let mut p = SessionParams::default();
        p.world.quiet_transits = f64::INFINITY;
        p.world.rigid.sibling_overlap = f64::INFINITY;
        let all = flatten(&p);
        for k in ["world.quiet_transits", "world.rigid.sibling_overlap"] {
            let v = all.iter().find(|(n, _)| n == k).map(|(_, v)| v.clone());
            assert_eq!(v, Some(ParameterValue::Double(f64::INFINITY)), "{k}");
        }
        let q = apply(&p, "world.window", &ParameterValue::Double(0.001)).unwrap();
        assert_eq!(q.world.window, 0.001);
        assert_eq!((q.world.quiet_transits, q.world.rigid.sibling_overlap), (f64::INFINITY, f64::INFINITY));
        // Back to finite, and the same names and values as before for the rest.
        let q = apply(&q, "world.rigid.sibling_overlap", &ParameterValue::Double(0.001)).unwrap();
        assert_eq!(q.world.rigid.sibling_overlap, 0.001);
        let d = SessionParams::default();
        let names = |p: &SessionParams| flatten(p).into_iter().map(|(k, _)| k).collect::<Vec<_>>();
        assert_eq!(names(&p), names(&d));
    }
}
