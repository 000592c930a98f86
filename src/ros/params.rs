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
use serde_json::Value as Json;

use super::args::Value;
use crate::session::SessionParams;

/// Parameters fixed at start: `marker_history` is the QoS depth of
/// `markers`, which a running publisher cannot change.
pub const READ_ONLY: [&str; 1] = ["marker_history"];

/// Parameters whose change needs a `~/reset` to take effect (prefixes).
pub const NEED_RESET: [&str; 4] = ["step", "world.rigid.", "world.setup.", "scene"];

/// Every parameter of `p` (dotted names, in serialization order) with its
/// ROS value. `null` values (optional keys unset) are left out: ROS cannot
/// type them.
pub fn flatten(p: &SessionParams) -> Vec<(String, ParameterValue)> {
    let mut out = vec![];
    let j = serde_json::to_value(p).unwrap_or(Json::Null);
    walk("", &j, &mut out);
    out.retain(|(k, _)| k != "epoch");
    out
}

fn walk(prefix: &str, j: &Json, out: &mut Vec<(String, ParameterValue)>) {
    match j {
        Json::Object(m) => {
            for (k, v) in m {
                let name = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                walk(&name, v, out);
            }
        }
        other => {
            if let Some(v) = to_ros(other) {
                out.push((prefix.to_string(), v));
            }
        }
    }
}

fn to_ros(j: &Json) -> Option<ParameterValue> {
    Some(match j {
        Json::Bool(b) => ParameterValue::Boolean(*b),
        Json::Number(n) if n.is_i64() || n.is_u64() => ParameterValue::Integer(n.as_i64()?),
        Json::Number(n) => ParameterValue::Double(n.as_f64()?),
        Json::String(s) => ParameterValue::String(s.clone()),
        Json::Array(a) if a.iter().all(|v| v.is_number()) => {
            ParameterValue::DoubleArray(a.iter().filter_map(|v| v.as_f64()).collect())
        }
        Json::Array(a) if a.iter().all(|v| v.is_string()) => {
            ParameterValue::StringArray(a.iter().filter_map(|v| v.as_str().map(str::to_string)).collect())
        }
        _ => return None,
    })
}

fn to_json(v: &ParameterValue, was: &Json) -> Result<Json, String> {
    let num =
        |f: f64| serde_json::Number::from_f64(f).map(Json::Number).ok_or("not a finite number".to_string());
    Ok(match v {
        ParameterValue::Boolean(b) => Json::Bool(*b),
        // An integer where the key is a float is fine (rclpy sends 1 for 1.0).
        ParameterValue::Integer(i) if was.is_f64() => num(*i as f64)?,
        ParameterValue::Integer(i) => Json::from(*i),
        ParameterValue::Double(d) => num(*d)?,
        ParameterValue::String(s) => Json::String(s.clone()),
        ParameterValue::DoubleArray(a) => Json::Array(a.iter().map(|&d| num(d)).collect::<Result<_, _>>()?),
        ParameterValue::IntegerArray(a) => {
            Json::Array(a.iter().map(|&i| num(i as f64)).collect::<Result<_, _>>()?)
        }
        ParameterValue::StringArray(a) => Json::Array(a.iter().cloned().map(Json::String).collect()),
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
    let mut j = serde_json::to_value(p).map_err(|e| e.to_string())?;
    let mut slot = &mut j;
    for part in name.split('.') {
        slot = slot
            .as_object_mut()
            .and_then(|m| m.get_mut(part))
            .ok_or_else(|| format!("no parameter '{name}'"))?;
    }
    if slot.is_object() {
        return Err(format!("'{name}' is a group, not a parameter"));
    }
    *slot = to_json(v, slot)?;
    let out: SessionParams = serde_json::from_value(j).map_err(|e| format!("{name}: {e}"))?;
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
}
