//! The hand-written serde mirrors (`shatter::msgs`) against the official
//! `.msg` definitions, parsed with ROS 2's own grammar (rosidl_adapter and
//! rosidl_parser, through tests/ros/check_msgs.py in the provisioned venv):
//! field names, order and kinds must agree, so the CDR wire format cannot
//! drift. shatter's msg/*.msg and every standard type the node uses.

use std::{fmt, path::PathBuf, process::Command};

use serde::de::{Deserializer, MapAccess, SeqAccess, Visitor};
use shatter::msgs;

/// A JSON value's kind, as a .msg type maps to it.
#[derive(Debug, Clone, PartialEq)]
enum Kind {
    Float,
    Int,
    Bool,
    Str,
    Array,
    Msg,
}

/// The top-level keys of a JSON object in document order, with their kinds.
struct Fields(Vec<(String, Kind)>);

struct AnyKind;
impl<'de> Visitor<'de> for AnyKind {
    type Value = Kind;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a value")
    }
    fn visit_bool<E>(self, _: bool) -> Result<Kind, E> {
        Ok(Kind::Bool)
    }
    fn visit_i64<E>(self, _: i64) -> Result<Kind, E> {
        Ok(Kind::Int)
    }
    fn visit_u64<E>(self, _: u64) -> Result<Kind, E> {
        Ok(Kind::Int)
    }
    fn visit_f64<E>(self, _: f64) -> Result<Kind, E> {
        Ok(Kind::Float)
    }
    fn visit_str<E>(self, _: &str) -> Result<Kind, E> {
        Ok(Kind::Str)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut a: A) -> Result<Kind, A::Error> {
        while a.next_element::<serde::de::IgnoredAny>()?.is_some() {}
        Ok(Kind::Array)
    }
    fn visit_map<A: MapAccess<'de>>(self, mut a: A) -> Result<Kind, A::Error> {
        while a.next_entry::<serde::de::IgnoredAny, serde::de::IgnoredAny>()?.is_some() {}
        Ok(Kind::Msg)
    }
}
struct KindOf(Kind);
impl<'de> serde::Deserialize<'de> for KindOf {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(AnyKind).map(KindOf)
    }
}
impl<'de> serde::Deserialize<'de> for Fields {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Fields;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("an object")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut a: A) -> Result<Fields, A::Error> {
                let mut out = vec![];
                while let Some((k, KindOf(v))) = a.next_entry::<String, KindOf>()? {
                    out.push((k, v));
                }
                Ok(Fields(out))
            }
        }
        d.deserialize_map(V)
    }
}

fn fields<T: serde::Serialize + Default>() -> Vec<(String, Kind)> {
    let text = serde_json::to_string(&T::default()).unwrap();
    serde_json::from_str::<Fields>(&text).unwrap().0
}

fn kind_of_msg(base: &str, array: &serde_json::Value) -> Kind {
    if !array.is_null() {
        return Kind::Array;
    }
    let b = base.split("<=").next().unwrap();
    match b {
        "float32" | "float64" => Kind::Float,
        "bool" => Kind::Bool,
        "string" | "wstring" => Kind::Str,
        "byte" | "char" | "octet" | "int8" | "uint8" | "int16" | "uint16" | "int32" | "uint32" | "int64"
        | "uint64" => Kind::Int,
        _ => Kind::Msg,
    }
}

#[test]
fn rust_mirrors_match_the_official_msg_definitions() {
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let prov = Command::new(repo.join("tests/ros/provision.sh")).status().expect("provision.sh");
    assert!(prov.success());
    let share = repo.join("target/ros/venv/share");
    let dirs = [
        repo.join("msg"),
        share.join("std_msgs/msg"),
        share.join("builtin_interfaces/msg"),
        share.join("geometry_msgs/msg"),
        share.join("visualization_msgs/msg"),
        share.join("rosgraph_msgs/msg"),
        share.join("sensor_msgs/msg"),
        share.join("diagnostic_msgs/msg"),
        repo.join("target/ros/src/tf2_msgs/msg"),
        repo.join("msg/ros/ros_gz_interfaces"),
    ];
    let mut defs = std::collections::BTreeMap::new();
    for d in &dirs {
        let out = Command::new("bash")
            .arg("-c")
            .arg(format!(". target/ros/env.sh && python3 tests/ros/check_msgs.py '{}'", d.display()))
            .current_dir(&repo)
            .output()
            .expect("check_msgs.py");
        assert!(out.status.success(), "{}: {}", d.display(), String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let pkg = v["package"].as_str().unwrap().to_string();
        for m in v["messages"].as_array().unwrap() {
            defs.insert(format!("{pkg}/{}", m["name"].as_str().unwrap()), m["fields"].clone());
        }
    }
    let ours: Vec<(&str, Vec<(String, Kind)>)> = vec![
        ("shatter/Impact", fields::<msgs::Impact>()),
        ("shatter/Projectile", fields::<msgs::Projectile>()),
        ("shatter/Fragment", fields::<msgs::Fragment>()),
        ("shatter/FragmentArray", fields::<msgs::FragmentArray>()),
        ("shatter/FractureEvent", fields::<msgs::FractureEvent>()),
        ("builtin_interfaces/Time", fields::<msgs::Time>()),
        ("builtin_interfaces/Duration", fields::<msgs::Duration>()),
        ("std_msgs/Header", fields::<msgs::Header>()),
        ("std_msgs/String", fields::<msgs::StringMsg>()),
        ("std_msgs/ColorRGBA", fields::<msgs::ColorRGBA>()),
        ("geometry_msgs/Point", fields::<msgs::Point>()),
        ("geometry_msgs/Vector3", fields::<msgs::Vector3>()),
        ("geometry_msgs/Quaternion", fields::<msgs::Quaternion>()),
        ("geometry_msgs/Pose", fields::<msgs::Pose>()),
        ("geometry_msgs/Twist", fields::<msgs::Twist>()),
        ("geometry_msgs/Transform", fields::<msgs::Transform>()),
        ("geometry_msgs/TransformStamped", fields::<msgs::TransformStamped>()),
        ("tf2_msgs/TFMessage", fields::<msgs::TFMessage>()),
        ("rosgraph_msgs/Clock", fields::<msgs::Clock>()),
        ("sensor_msgs/CompressedImage", fields::<msgs::CompressedImage>()),
        ("visualization_msgs/UVCoordinate", fields::<msgs::UVCoordinate>()),
        ("visualization_msgs/MeshFile", fields::<msgs::MeshFile>()),
        ("visualization_msgs/Marker", fields::<msgs::Marker>()),
        ("visualization_msgs/MarkerArray", fields::<msgs::MarkerArray>()),
        ("diagnostic_msgs/KeyValue", fields::<msgs::KeyValue>()),
        ("diagnostic_msgs/DiagnosticStatus", fields::<msgs::DiagnosticStatus>()),
        ("diagnostic_msgs/DiagnosticArray", fields::<msgs::DiagnosticArray>()),
        ("std_msgs/UInt32", fields::<msgs::UInt32>()),
        ("geometry_msgs/Wrench", fields::<msgs::Wrench>()),
        ("ros_gz_interfaces/Entity", fields::<msgs::Entity>()),
        ("ros_gz_interfaces/JointWrench", fields::<msgs::JointWrench>()),
        ("ros_gz_interfaces/Contact", fields::<msgs::Contact>()),
        ("ros_gz_interfaces/Contacts", fields::<msgs::Contacts>()),
    ];
    for (name, rust) in &ours {
        let def = defs.get(*name).unwrap_or_else(|| panic!("no official definition of {name}"));
        let official: Vec<(String, Kind)> = def
            .as_array()
            .unwrap()
            .iter()
            .map(|f| {
                (
                    f["name"].as_str().unwrap().to_string(),
                    kind_of_msg(f["base"].as_str().unwrap(), &f["array"]),
                )
            })
            .collect();
        assert_eq!(rust, &official, "{name}: Rust mirror (left) differs from the .msg (right)");
    }
    // Every shatter message has a mirror.
    for k in defs.keys().filter(|k| k.starts_with("shatter/")) {
        assert!(ours.iter().any(|(n, _)| n == k), "{k} has no Rust mirror");
    }
}
