//! shatter's inputs from a decoded bag, by field name (so a schema with
//! extra fields or another field order still works).

use std::collections::BTreeMap;

use super::cdr::Value;
use super::msgdef::normalize_type_name;
use super::read::Bag;
use crate::msgs::{Contact, Contacts, Entity, Header, Impact, JointWrench, Point, Projectile, Time, Vector3};

/// A message with the bag's log time and its topic.
#[derive(Debug, Clone, PartialEq)]
pub struct Stamped<T> {
    /// Log time, ns.
    pub log_time_ns: u64,
    /// Topic it came on.
    pub topic: String,
    /// The message.
    pub msg: T,
}

/// The inputs a bag holds for the simulation, in log-time order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Inputs {
    /// `shatter/msg/Impact` messages.
    pub impacts: Vec<Stamped<Impact>>,
    /// `shatter/msg/Projectile` messages.
    pub projectiles: Vec<Stamped<Projectile>>,
    /// `ros_gz_interfaces/msg/Contacts` messages (a simulator's contact sensor).
    pub contacts: Vec<Stamped<Contacts>>,
    /// Messages of other types, per topic (not inputs shatter uses).
    pub other: BTreeMap<String, u64>,
    /// Messages of our types missing a required field: (topic, log time ns, why).
    pub rejected: Vec<(String, u64, String)>,
}

fn num(v: &Value, path: &[&str]) -> Option<f64> {
    let mut cur = v;
    for p in path {
        cur = cur.get(p)?;
    }
    cur.as_f64()
}

fn text(v: &Value, name: &str) -> Option<String> {
    v.get(name).and_then(|s| s.as_str()).map(str::to_string)
}

fn header(v: &Value) -> Header {
    let Some(h) = v.get("header") else { return Header::default() };
    let sec = num(h, &["stamp", "sec"]).unwrap_or(0.0);
    let nanosec = num(h, &["stamp", "nanosec"]).unwrap_or(0.0);
    Header {
        stamp: Time {
            sec: sec.clamp(i32::MIN as f64, i32::MAX as f64) as i32,
            nanosec: nanosec.clamp(0.0, u32::MAX as f64) as u32,
        },
        frame_id: text(h, "frame_id").unwrap_or_default(),
    }
}

fn xyz(v: &Value, name: &str) -> Result<[f64; 3], String> {
    let s = v.get(name).ok_or_else(|| format!("no field '{name}'"))?;
    let c = |k: &str| num(s, &[k]).ok_or_else(|| format!("field '{name}' has no number '{k}'"));
    Ok([c("x")?, c("y")?, c("z")?])
}

/// An Impact from a decoded message of any `shatter/msg/Impact` schema:
/// `point` and `impulse` are required; `header`, `object`, `duration` and
/// `radius` default to empty / 0.
pub fn impact_from_value(v: &Value) -> Result<Impact, String> {
    let [px, py, pz] = xyz(v, "point")?;
    let [ix, iy, iz] = xyz(v, "impulse")?;
    Ok(Impact {
        header: header(v),
        object: text(v, "object").unwrap_or_default(),
        point: Point { x: px, y: py, z: pz },
        impulse: Vector3 { x: ix, y: iy, z: iz },
        duration: num(v, &["duration"]).unwrap_or(0.0),
        radius: num(v, &["radius"]).unwrap_or(0.0),
    })
}

/// A Projectile from a decoded message of any `shatter/msg/Projectile`
/// schema: `position`, `velocity` and `mass` are required; `header` and
/// `radius` default to empty / 0.
pub fn projectile_from_value(v: &Value) -> Result<Projectile, String> {
    let [px, py, pz] = xyz(v, "position")?;
    let [vx, vy, vz] = xyz(v, "velocity")?;
    Ok(Projectile {
        header: header(v),
        position: Point { x: px, y: py, z: pz },
        velocity: Vector3 { x: vx, y: vy, z: vz },
        mass: num(v, &["mass"]).ok_or("no number 'mass'")?,
        radius: num(v, &["radius"]).unwrap_or(0.0),
    })
}

fn vec3(v: &Value) -> Result<Vector3, String> {
    let c = |k: &str| num(v, &[k]).ok_or_else(|| format!("a vector has no number '{k}'"));
    Ok(Vector3 { x: c("x")?, y: c("y")?, z: c("z")? })
}

fn list<'a>(v: &'a Value, name: &str) -> &'a [Value] {
    match v.get(name) {
        Some(Value::Array(a)) => a,
        _ => &[],
    }
}

/// Contacts from a decoded `ros_gz_interfaces/msg/Contacts`: per contact
/// the collisions' names, the positions and the forces of the wrenches
/// (what the node uses; ids, normals, depths and torques as far as present).
pub fn contacts_from_value(v: &Value) -> Result<Contacts, String> {
    let entity = |c: &Value, name: &str| Entity {
        id: c.get(name).and_then(|e| e.get("id")).and_then(Value::as_i64).unwrap_or(0) as u64,
        name: c.get(name).and_then(|e| text(e, "name")).unwrap_or_default(),
        type_: c.get(name).and_then(|e| e.get("type")).and_then(Value::as_i64).unwrap_or(0) as u8,
    };
    let force = |w: &Value, body: &str| -> Result<Vector3, String> {
        let f = w
            .get(body)
            .and_then(|b| b.get("force"))
            .ok_or_else(|| format!("a wrench has no '{body}.force'"))?;
        vec3(f)
    };
    let mut contacts = vec![];
    for c in list(v, "contacts") {
        let mut wrenches = vec![];
        for w in list(c, "wrenches") {
            let mut jw = JointWrench::default();
            jw.body_1_wrench.force = force(w, "body_1_wrench")?;
            jw.body_2_wrench.force = force(w, "body_2_wrench")?;
            wrenches.push(jw);
        }
        contacts.push(Contact {
            collision1: entity(c, "collision1"),
            collision2: entity(c, "collision2"),
            positions: list(c, "positions").iter().map(vec3).collect::<Result<_, _>>()?,
            normals: list(c, "normals").iter().map(vec3).collect::<Result<_, _>>()?,
            depths: list(c, "depths").iter().filter_map(Value::as_f64).collect(),
            wrenches,
        });
    }
    Ok(Contacts { header: header(v), contacts })
}

/// Sorts a bag's messages into shatter's inputs (by type, whatever the topic).
pub fn inputs(bag: &Bag) -> Inputs {
    let mut out = Inputs::default();
    for m in &bag.messages {
        match normalize_type_name(&m.type_name).as_str() {
            "shatter/Impact" => match impact_from_value(&m.value) {
                Ok(msg) => {
                    out.impacts.push(Stamped { log_time_ns: m.log_time_ns, topic: m.topic.clone(), msg })
                }
                Err(e) => out.rejected.push((m.topic.clone(), m.log_time_ns, e)),
            },
            "shatter/Projectile" => match projectile_from_value(&m.value) {
                Ok(msg) => {
                    out.projectiles.push(Stamped { log_time_ns: m.log_time_ns, topic: m.topic.clone(), msg })
                }
                Err(e) => out.rejected.push((m.topic.clone(), m.log_time_ns, e)),
            },
            "ros_gz_interfaces/Contacts" => match contacts_from_value(&m.value) {
                Ok(msg) => {
                    out.contacts.push(Stamped { log_time_ns: m.log_time_ns, topic: m.topic.clone(), msg })
                }
                Err(e) => out.rejected.push((m.topic.clone(), m.log_time_ns, e)),
            },
            _ => *out.other.entry(m.topic.clone()).or_insert(0) += 1,
        }
    }
    for (topic, n) in &bag.report.skipped {
        *out.other.entry(topic.clone()).or_insert(0) += n;
    }
    out
}
