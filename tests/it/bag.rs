//! MCAP bags (issue 8): our writer read back by the Python `mcap` +
//! `mcap-ros2-support` readers and by `rosbags`; our CDR against rclpy's
//! `serialize_message`; bags written by `rosbags` (our schema and a foreign
//! one) read by us; the corrupt-input corpus; determinism; live flushing;
//! disk-full errors; `shatter impacts`. Python runs from the provisioned
//! venv (tests/ros/provision.sh); no DDS traffic, so no network namespace.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use shatter::bag::cdr::{self, Value};
use shatter::bag::msgdef::Schema;
use shatter::bag::{self, BagError, BagWriter, ChunkCompression, Layout, ReadOptions, WriterOptions};
use shatter::msgs::*;

use crate::common::{run, shatter};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Provisions the Python peer once per test process.
fn provisioned() {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        Command::new(repo().join("tests/ros/provision.sh")).status().map(|s| s.success()).unwrap_or(false)
    });
    assert!(ok, "tests/ros/provision.sh failed");
}

/// Runs tests/ros/bag_check.py with `args` (and `stdin`), returns its JSON output.
fn py(args: &[&str], stdin: Option<&str>) -> serde_json::Value {
    provisioned();
    let quoted: Vec<String> = args.iter().map(|a| format!("'{a}'")).collect();
    let script = format!(". target/ros/env.sh && exec python3 tests/ros/bag_check.py {}", quoted.join(" "));
    let mut child = Command::new("bash")
        .arg("-c")
        .arg(script)
        .current_dir(repo())
        .env_remove("PYTHONPATH")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run bag_check.py");
    {
        use std::io::Write;
        let mut i = child.stdin.take().expect("stdin");
        if let Some(s) = stdin {
            i.write_all(s.as_bytes()).expect("write stdin");
        }
    }
    let out = child.wait_with_output().expect("bag_check.py");
    assert!(out.status.success(), "bag_check.py {args:?} failed:\n{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("bag_check.py prints JSON")
}

/// A decoded value as JSON (bytes as number arrays), to compare with serde's view of a mirror.
fn to_json(v: &Value) -> serde_json::Value {
    use serde_json::Value as J;
    match v {
        Value::Bool(b) => J::Bool(*b),
        Value::Int(i) => J::from(*i),
        Value::UInt(u) => J::from(*u),
        Value::Float(f) => J::from(*f),
        Value::String(s) => J::String(s.clone()),
        Value::Bytes(b) => J::Array(b.iter().map(|x| J::from(*x)).collect()),
        Value::Array(a) => J::Array(a.iter().map(to_json).collect()),
        Value::Struct(fields) => J::Object(fields.iter().map(|(k, v)| (k.to_string(), to_json(v))).collect()),
    }
}

/// JSON equality, floats equal to the last bit or two: serde_json's default float
/// parser is not correctly rounded (its `float_roundtrip` feature is off), so a
/// float printed exactly by Python may parse back one ulp away.
fn same(a: &serde_json::Value, b: &serde_json::Value) -> bool {
    use serde_json::Value as J;
    match (a, b) {
        (J::Number(x), J::Number(y)) => match (x.as_f64(), y.as_f64()) {
            (Some(x), Some(y)) if x.fract() != 0.0 || y.fract() != 0.0 => {
                (x - y).abs() <= 4.0 * f64::EPSILON * x.abs().max(y.abs())
            }
            _ => x == y || x.as_f64() == y.as_f64(),
        },
        (J::Array(x), J::Array(y)) => x.len() == y.len() && x.iter().zip(y).all(|(a, b)| same(a, b)),
        (J::Object(x), J::Object(y)) => {
            x.len() == y.len() && x.iter().all(|(k, v)| y.get(k).is_some_and(|w| same(v, w)))
        }
        _ => a == b,
    }
}

fn header(t: f64, frame: &str) -> Header {
    Header { stamp: Time::from_secs(t), frame_id: frame.into() }
}

fn p(x: f64, y: f64, z: f64) -> Point {
    Point { x, y, z }
}

fn v(x: f64, y: f64, z: f64) -> Vector3 {
    Vector3 { x, y, z }
}

fn impact(k: u32) -> Impact {
    Impact {
        header: header(0.1 * k as f64, "world"),
        object: format!("tile{k}"),
        point: p(-0.3, -0.15 + 0.01 * k as f64, 0.758),
        impulse: v(0.0, 0.1, -1.5),
        duration: 0.001 * k as f64,
        radius: 0.004,
    }
}

fn projectile() -> Projectile {
    Projectile {
        header: header(0.05, "glass"),
        position: p(0.1, 0.2, 0.8),
        velocity: v(-10.0, 0.0, 0.5),
        mass: 0.025,
        radius: 0.01,
    }
}

fn fragment(id: u32) -> Fragment {
    Fragment {
        object: "glass".into(),
        id,
        frame_id: format!("glass/fragment_{id}"),
        pose: Pose { position: p(0.0, 0.2, 0.8), orientation: Quaternion { x: 0.0, y: 0.0, z: 0.6, w: 0.8 } },
        twist: Twist { linear: v(1.0, 0.0, 0.0), angular: v(0.0, 0.0, 3.0) },
        mass: 0.01 * (id + 1) as f64,
        half_extents: v(0.01, 0.02, 0.03),
        triangle_count: 100 + id,
        created: Time { sec: 1, nanosec: 5 },
    }
}

fn marker() -> Marker {
    Marker {
        header: header(0.2, "glass/fragment_1"),
        ns: "glass".into(),
        id: 3,
        type_: Marker::TRIANGLE_LIST,
        action: Marker::ADD,
        pose: Pose::default(),
        scale: v(1.0, 1.0, 1.0),
        color: ColorRGBA { r: 0.1, g: 0.2, b: 0.3, a: 1.0 },
        lifetime: shatter::msgs::Duration { sec: 0, nanosec: 0 },
        frame_locked: true,
        points: vec![p(0.0, 0.0, 0.0), p(0.01, 0.0, 0.0), p(0.0, 0.01, 0.0)],
        colors: vec![ColorRGBA { r: 1.0, g: 0.5, b: 0.25, a: 0.125 }],
        texture_resource: String::new(),
        texture: CompressedImage { header: header(0.0, ""), format: "png".into(), data: vec![1, 2, 3] },
        uv_coordinates: vec![UVCoordinate { u: 0.5, v: 0.25 }],
        text: "tri".into(),
        mesh_resource: String::new(),
        mesh_file: MeshFile { filename: "m.stl".into(), data: vec![9, 8] },
        mesh_use_embedded_materials: false,
    }
}

/// A Gazebo contact report (ros_gz_interfaces/Contacts), every field set.
fn contacts() -> shatter::msgs::Contacts {
    use shatter::msgs::{Contact, Contacts, Entity, JointWrench, UInt32, Wrench};
    let w = JointWrench {
        header: header(0.24, ""),
        body_1_name: StringMsg { data: "hammer::head".into() },
        body_1_id: UInt32 { data: 11 },
        body_2_name: StringMsg { data: "shatter_demo::tile".into() },
        body_2_id: UInt32 { data: 12 },
        body_1_wrench: Wrench { force: v(0.0, 0.0, 800.0), torque: v(0.1, 0.0, 0.0) },
        body_2_wrench: Wrench { force: v(0.0, 0.0, -800.0), torque: v(-0.1, 0.0, 0.0) },
    };
    Contacts {
        header: header(0.24, "shatter_demo::hammer::head::contact_sensor"),
        contacts: vec![Contact {
            collision1: Entity { id: 21, name: "hammer::head::collision".into(), type_: Entity::COLLISION },
            collision2: Entity {
                id: 22,
                name: "shatter_demo::tile::collision".into(),
                type_: Entity::COLLISION,
            },
            positions: vec![v(-0.3, -0.15, 0.758), v(-0.29, -0.15, 0.758)],
            normals: vec![v(0.0, 0.0, 1.0), v(0.0, 0.0, 1.0)],
            depths: vec![1e-4, 2e-4],
            wrenches: vec![w.clone(), w],
        }],
    }
}

fn transform(child: &str) -> TransformStamped {
    TransformStamped {
        header: header(0.3, "world"),
        child_frame_id: child.into(),
        transform: Transform { translation: v(0.1, 0.2, 0.3), rotation: Quaternion::default() },
    }
}

/// Writes every message type shatter records; returns (topic, type, log time, serde JSON) per message.
fn write_sample(path: &Path, opts: &WriterOptions) -> Vec<(String, &'static str, u64, serde_json::Value)> {
    let mut w = BagWriter::create(path, opts).expect("create");
    let mut expect = Vec::new();
    macro_rules! put {
        ($topic:expr, $t:expr, $m:expr) => {{
            let m = $m;
            w.write($topic, $t, $t + 5, &m).expect("write");
            expect.push(($topic.to_string(), type_of(&m), $t, serde_json::to_value(&m).unwrap()));
        }};
    }
    fn type_of<M: RosMsg>(_: &M) -> &'static str {
        M::TYPE
    }
    // Out of log-time order on purpose.
    put!("/impacts", 300_000_000, impact(3));
    put!("/impacts", 100_000_000, impact(1));
    put!("/projectiles", 50_000_000, projectile());
    put!(
        "/fragments",
        200_000_000,
        FragmentArray { header: header(0.2, "world"), fragments: vec![fragment(0), fragment(1)] }
    );
    put!(
        "/fracture_events",
        200_000_001,
        FractureEvent {
            header: header(0.2, "world"),
            object: "glass".into(),
            splits: 17,
            new_fragment_ids: vec![0, 1],
            location: p(0.0, 0.2, 0.8),
            energy: 0.125
        }
    );
    put!("/markers", 210_000_000, MarkerArray { markers: vec![marker(), Marker::default()] });
    put!(
        "/tf",
        220_000_000,
        TFMessage { transforms: vec![transform("glass/fragment_0"), transform("glass/fragment_1")] }
    );
    put!("/tf_static", 0, TFMessage { transforms: vec![transform("table")] });
    put!("/clock", 230_000_000, Clock { clock: Time { sec: 0, nanosec: 230_000_000 } });
    put!("/robot_description", 0, StringMsg { data: "<robot name=\"x\"/>".into() });
    put!("/contacts", 240_000_000, contacts());
    w.finish().expect("finish");
    expect.sort_by_key(|e| e.2);
    expect
}

#[test]
fn every_message_we_write_is_decoded_by_python_mcap_with_the_embedded_schemas() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("all.mcap");
    let expect = write_sample(&path, &WriterOptions::default());

    // Our own reader: every message back, in log-time order, equal field by field.
    let b = bag::read_bag(&path, &ReadOptions::default()).expect("read our bag");
    assert!(b.report.summary_present);
    assert!(b.report.damage.is_empty());
    assert_eq!(b.messages.len(), expect.len());
    for (m, (topic, ty, t, json)) in b.messages.iter().zip(&expect) {
        assert_eq!((&m.topic, m.type_name.as_str(), m.log_time_ns), (topic, *ty, *t));
        assert_eq!(m.publish_time_ns, t + 5);
        assert_eq!(&to_json(&m.value), json, "{topic}");
    }

    // The Python mcap reader + mcap-ros2-support decoder, from the schemas in the file.
    let out = py(&["decode", path.to_str().unwrap()], None);
    assert_eq!(out["profile"], "ros2");
    assert_eq!(out["has_summary"], true);
    assert_eq!(out["compression"], serde_json::json!(["zstd"]));
    assert_eq!(out["message_count"], expect.len());
    for c in out["channels"].as_object().unwrap().values() {
        assert_eq!(c["message_encoding"], "cdr");
        assert_eq!(c["schema_encoding"], "ros2msg");
        let qos = c["metadata"]["offered_qos_profiles"].as_str().expect("offered_qos_profiles");
        let parsed: serde_yaml_ng::Value = serde_yaml_ng::from_str(qos).unwrap();
        let latched =
            ["/markers", "/tf_static", "/robot_description"].contains(&c["topic"].as_str().unwrap());
        assert_eq!(
            parsed[0]["durability"].as_str(),
            Some(if latched { "transient_local" } else { "volatile" })
        );
        assert!(c["schema"].as_str().unwrap().contains("/msg/"));
    }
    let msgs = out["messages"].as_array().unwrap();
    assert_eq!(msgs.len(), expect.len());
    for (m, (topic, ty, t, json)) in msgs.iter().zip(&expect) {
        assert_eq!(m["topic"], topic.as_str());
        assert_eq!(m["schema"], *ty);
        assert_eq!(m["log_time"], *t);
        assert!(same(&m["value"], json), "{topic}: Python decoded another value:\n{}\n{json}", m["value"]);
    }
}

#[test]
fn our_cdr_matches_rclpy_serialize_message_byte_for_byte() {
    fn case<M: RosMsg>(m: &M) -> serde_json::Value {
        serde_json::json!({"type": M::TYPE, "value": m, "ours_hex": hex(&cdr::encode(m).unwrap())})
    }
    fn hex(b: &[u8]) -> String {
        b.iter().map(|x| format!("{x:02x}")).collect()
    }
    let cases = vec![
        case(&impact(2)),
        case(&projectile()),
        case(&FragmentArray { header: header(0.2, "world"), fragments: vec![fragment(0), fragment(7)] }),
        case(&FractureEvent {
            header: header(1.5, "w"),
            object: "vase".into(),
            splits: 3,
            new_fragment_ids: vec![4, 5, 6],
            location: p(1.0, 2.0, 3.0),
            energy: 2.5,
        }),
        case(&MarkerArray { markers: vec![marker(), marker()] }),
        case(&TFMessage { transforms: vec![transform("a"), transform("bc")] }),
        case(&Clock { clock: Time { sec: 3, nanosec: 4 } }),
        case(&StringMsg { data: "odd length".into() }),
    ];
    let defs: Vec<&str> = vec![
        Impact::definition(),
        Projectile::definition(),
        FragmentArray::definition(),
        FractureEvent::definition(),
        MarkerArray::definition(),
        TFMessage::definition(),
        Clock::definition(),
        StringMsg::definition(),
    ];
    let out = py(&["serialize"], Some(&serde_json::to_string(&cases).unwrap()));
    let out = out.as_array().unwrap();
    assert_eq!(out.len(), cases.len());
    for ((c, o), def) in cases.iter().zip(out).zip(defs) {
        let ty = c["type"].as_str().unwrap();
        assert_eq!(
            o["ours_decodes_equal"], true,
            "{ty}: rclpy decodes ours to another message: {}",
            o["ours_decoded"]
        );
        let unhex = |s: &str| {
            (0..s.len())
                .step_by(2)
                .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
                .collect::<Vec<u8>>()
        };
        let ours = unhex(c["ours_hex"].as_str().unwrap());
        let theirs = unhex(o["theirs_hex"].as_str().unwrap());
        assert_eq!(ours.len(), theirs.len(), "{ty}: lengths differ");
        // Fast CDR leaves alignment padding uninitialised: compare every other byte.
        let schema = Schema::parse(ty, def).unwrap();
        let (_, padding) =
            cdr::decode_with_padding(&schema, &theirs).expect("our decoder reads rclpy's bytes");
        for i in 0..ours.len() {
            if !padding.contains(&i) {
                assert_eq!(
                    ours[i], theirs[i],
                    "{ty}: byte {i} differs (ours {:02x}, rclpy {:02x})",
                    ours[i], theirs[i]
                );
            }
        }
        assert_eq!(&ours[..4], &cdr::CDR_LE_HEADER);
    }
}

#[test]
fn a_rosbag2_directory_written_by_rosbags_is_read_into_impacts() {
    let dir = tempfile::tempdir().unwrap();
    let bagdir = dir.path().join("rb");
    let repo = repo();
    let written = py(
        &[
            "rosbags-write",
            bagdir.to_str().unwrap(),
            "impacts",
            repo.join("msg/Impact.msg").to_str().unwrap(),
            repo.join("msg/Projectile.msg").to_str().unwrap(),
        ],
        None,
    );
    let b = bag::read_bag(&bagdir, &ReadOptions::default()).expect("read rosbags' bag");
    let ins = bag::inputs(&b);
    check_impacts(&ins, &written, "/impacts");
    assert_eq!(ins.projectiles.len(), 1);
    let pr = &ins.projectiles[0];
    assert_eq!(pr.log_time_ns, 50_000_000);
    assert_eq!(pr.msg.header.frame_id, "glass");
    assert_eq!(
        (pr.msg.position, pr.msg.velocity, pr.msg.mass, pr.msg.radius),
        (p(1.0, 2.0, 3.0), v(-10.0, 0.0, 0.0), 0.025, 0.01)
    );
    assert_eq!(ins.other.get("/chatter"), Some(&5), "a type we do not use is counted");
    // Log-time order across topics.
    assert!(b.messages.windows(2).all(|w| w[0].log_time_ns <= w[1].log_time_ns));

    // Decoding only our input types skips (and counts) the rest; remapping renames.
    let opts = ReadOptions {
        only_types: Some(vec!["shatter/msg/Impact".into(), "shatter/msg/Projectile".into()]),
        remap: vec![("/impacts".into(), "/lab/impacts".into())],
        ..ReadOptions::default()
    };
    let b = bag::read_bag(&bagdir, &opts).unwrap();
    assert_eq!(b.report.skipped.get("/chatter"), Some(&5));
    assert!(b.messages.iter().all(|m| m.topic != "/chatter"));
    let ins = bag::inputs(&b);
    check_impacts(&ins, &written, "/lab/impacts");
    // The .mcap alone reads the same.
    let file = std::fs::read_dir(&bagdir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .unwrap();
    assert_eq!(bag::inputs(&bag::read_bag(&file, &ReadOptions::default()).unwrap()).impacts.len(), 5);
}

fn check_impacts(ins: &bag::Inputs, written: &serde_json::Value, topic: &str) {
    let w = written.as_array().unwrap();
    assert_eq!(ins.impacts.len(), w.len());
    for (i, e) in ins.impacts.iter().zip(w) {
        let f = |j: &serde_json::Value| j.as_f64().unwrap();
        assert_eq!(i.topic, topic);
        assert_eq!(i.log_time_ns, e["log_time"].as_u64().unwrap());
        assert_eq!(i.msg.object, e["object"].as_str().unwrap());
        assert_eq!(i.msg.header.frame_id, "world");
        assert_eq!(
            [i.msg.header.stamp.sec as u64, i.msg.header.stamp.nanosec as u64],
            [e["stamp"][0].as_u64().unwrap(), e["stamp"][1].as_u64().unwrap()]
        );
        assert_eq!(
            [i.msg.point.x, i.msg.point.y, i.msg.point.z],
            [f(&e["point"][0]), f(&e["point"][1]), f(&e["point"][2])]
        );
        assert_eq!(
            [i.msg.impulse.x, i.msg.impulse.y, i.msg.impulse.z],
            [f(&e["impulse"][0]), f(&e["impulse"][1]), f(&e["impulse"][2])]
        );
        assert_eq!(i.msg.duration, f(&e["duration"]));
        assert_eq!(i.msg.radius, f(&e["radius"]));
    }
}

#[test]
fn a_foreign_impact_schema_with_extra_fields_in_another_order_is_read_by_field_name() {
    let dir = tempfile::tempdir().unwrap();
    let bagdir = dir.path().join("foreign");
    let written = py(&["rosbags-write", bagdir.to_str().unwrap(), "foreign", "-", "-"], None);
    let b = bag::read_bag(&bagdir, &ReadOptions::default()).expect("read the foreign bag");
    let t = b.topics.iter().find(|t| t.topic == "/impacts").unwrap();
    assert_eq!(t.type_name, "shatter/msg/Impact");
    // The schema really is the foreign one (radius first, extra fields).
    let first = &b.messages.iter().find(|m| m.topic == "/impacts").unwrap().value;
    match first {
        Value::Struct(f) => {
            assert_eq!(&*f[0].0, "radius");
            assert!(f.iter().any(|(n, _)| &**n == "extra_ids"));
        }
        other => panic!("{other:?}"),
    }
    check_impacts(&bag::inputs(&b), &written, "/impacts");
}

/// A bag with many small chunks, for the corruption tests; returns its bytes and message count.
fn chunky_bag(dir: &Path) -> (PathBuf, Vec<u8>, usize) {
    let path = dir.join("chunky.mcap");
    let opts = WriterOptions { chunk_size: 1024, ..WriterOptions::default() };
    let mut w = BagWriter::create(&path, &opts).unwrap();
    let n = 200;
    for k in 0..n {
        w.write("/impacts", k as u64 * 1_000_000, k as u64 * 1_000_000, &impact(k)).unwrap();
    }
    w.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    (path, bytes, n as usize)
}

/// Offsets of the top-level chunk records (opcode 0x06) of an MCAP file.
fn chunk_offsets(bytes: &[u8]) -> Vec<usize> {
    let mut pos = 8;
    let mut out = vec![];
    while pos + 9 <= bytes.len() {
        let op = bytes[pos];
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
        if op == 0x06 {
            out.push(pos);
        }
        if op == 0x02 {
            break;
        }
        pos += 9 + len;
    }
    out
}

fn read_bytes(dir: &Path, name: &str, bytes: &[u8], lenient: bool) -> Result<bag::Bag, BagError> {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    bag::read_bag(&p, &ReadOptions { lenient, ..ReadOptions::default() })
}

#[test]
fn corrupt_bags_give_clear_errors_or_counted_damage_never_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (_, good, n) = chunky_bag(d);
    let chunks = chunk_offsets(&good);
    assert!(chunks.len() > 5, "{} chunks", chunks.len());
    assert_eq!(bag::read_bag(&d.join("chunky.mcap"), &ReadOptions::default()).unwrap().messages.len(), n);

    // Empty file and garbage: an error naming the file, in both modes.
    for lenient in [false, true] {
        let e = read_bytes(d, "empty.mcap", &[], lenient).unwrap_err();
        assert!(e.to_string().contains("empty.mcap") && e.to_string().contains("empty file"), "{e}");
        assert!(e.is_bad_input());
        let e = read_bytes(d, "text.mcap", b"not a bag at all", lenient).unwrap_err();
        assert!(e.to_string().contains("bad magic"), "{e}");
    }

    // Truncated (a killed recorder): strict names the offset; lenient keeps every whole chunk.
    let cut = chunks[3] + 20;
    let e = read_bytes(d, "trunc.mcap", &good[..cut], false).unwrap_err();
    match &e {
        BagError::Format { offset, message, .. } => {
            assert_eq!(*offset as usize, chunks[3], "{e}");
            assert!(message.contains("truncated"), "{e}");
        }
        other => panic!("{other}"),
    }
    let b = read_bytes(d, "trunc.mcap", &good[..cut], true).unwrap();
    assert!(!b.report.summary_present);
    assert_eq!(b.report.damage.len(), 1);
    assert!(!b.messages.is_empty() && b.messages.len() < n);
    assert!(
        b.messages.iter().enumerate().all(|(k, m)| m.log_time_ns == k as u64 * 1_000_000),
        "the first chunks, complete"
    );
    // Every truncation point: strict errs (or reads everything at the very end), lenient never fails past the magic.
    for len in (0..good.len()).step_by(good.len() / 300 + 1).chain(good.len() - 40..good.len()) {
        let strict = read_bytes(d, "t.mcap", &good[..len], false);
        assert!(strict.is_err(), "truncated at {len} read as complete");
        let lenient = read_bytes(d, "t.mcap", &good[..len], true);
        if len >= 8 {
            let b = lenient.unwrap_or_else(|e| panic!("lenient at {len}: {e}"));
            assert!(b.messages.len() <= n && !b.report.damage.is_empty());
        }
    }

    // A flipped byte inside a chunk's compressed data: strict names the chunk; lenient skips it.
    let mut flipped = good.clone();
    let c = chunks[2];
    flipped[c + 9 + 60] ^= 0x5a;
    let e = read_bytes(d, "flip.mcap", &flipped, false).unwrap_err();
    assert!(matches!(&e, BagError::Format { offset, .. } if *offset as usize == c), "{e}");
    let b = read_bytes(d, "flip.mcap", &flipped, true).unwrap();
    assert_eq!(b.report.damage.len(), 1, "{:?}", b.report.damage);
    assert_eq!(b.report.damage[0].offset as usize, c);
    assert!(b.messages.len() < n && b.messages.len() > n / 2);
    assert!(b.report.summary_present, "the summary is intact");

    // A bad CRC (the chunk's uncompressed_crc field): detected.
    let mut badcrc = good.clone();
    badcrc[chunks[1] + 9 + 24] ^= 0x01;
    let e = read_bytes(d, "crc.mcap", &badcrc, false).unwrap_err();
    assert!(e.to_string().to_lowercase().contains("crc"), "{e}");
    let b = read_bytes(d, "crc.mcap", &badcrc, true).unwrap();
    assert_eq!(b.report.damage.len(), 1);

    // Any single flipped byte anywhere: no panic, in either mode.
    for pos in (0..good.len()).step_by(good.len() / 500 + 1).chain(0..200) {
        let mut x = good.clone();
        x[pos] ^= 0xff;
        let _ = read_bytes(d, "x.mcap", &x, false);
        let _ = read_bytes(d, "x.mcap", &x, true);
    }

    // A schema text that does not parse: strict names the topic; lenient skips its messages.
    let path = d.join("badschema.mcap");
    {
        let f = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
        let mut w = mcap::WriteOptions::new().profile("ros2").create(f).unwrap();
        let good_schema =
            w.add_schema("shatter/msg/Impact", "ros2msg", Impact::definition().as_bytes()).unwrap();
        let bad = w
            .add_schema("acme/msg/Thing", "ros2msg", b"float64 x\nthis is not a field line at all\n")
            .unwrap();
        let meta = Default::default();
        let c1 = w.add_channel(good_schema, "/impacts", "cdr", &meta).unwrap();
        let c2 = w.add_channel(bad, "/things", "cdr", &meta).unwrap();
        for (k, ch) in [(0u32, c1), (1, c2), (2, c1)] {
            let data = cdr::encode(&impact(k)).unwrap();
            let h = mcap::records::MessageHeader {
                channel_id: ch,
                sequence: k,
                log_time: k as u64,
                publish_time: k as u64,
            };
            w.write_to_known_channel(&h, &data).unwrap();
        }
        w.finish().unwrap();
    }
    let e = bag::read_bag(&path, &ReadOptions::default()).unwrap_err();
    assert!(matches!(&e, BagError::Schema { topic, .. } if topic == "/things"), "{e}");
    assert!(e.to_string().contains("line 2"), "{e}");
    let b = bag::read_bag(&path, &ReadOptions { lenient: true, ..ReadOptions::default() }).unwrap();
    assert_eq!(bag::inputs(&b).impacts.len(), 2);
    assert_eq!(b.report.damage.len(), 1);
    assert!(b.report.damage[0].message.contains("/things"));

    // A payload that does not fit its schema: strict names topic and time.
    let path = d.join("badpayload.mcap");
    {
        let f = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
        let mut w = mcap::WriteOptions::new().profile("ros2").create(f).unwrap();
        let s = w.add_schema("shatter/msg/Impact", "ros2msg", Impact::definition().as_bytes()).unwrap();
        let c = w.add_channel(s, "/impacts", "cdr", &Default::default()).unwrap();
        let data = cdr::encode(&impact(1)).unwrap();
        let h = mcap::records::MessageHeader { channel_id: c, sequence: 0, log_time: 42, publish_time: 42 };
        w.write_to_known_channel(&h, &data[..data.len() - 9]).unwrap();
        w.finish().unwrap();
    }
    let e = bag::read_bag(&path, &ReadOptions::default()).unwrap_err();
    assert!(matches!(&e, BagError::Decode { topic, log_time_ns: 42, .. } if topic == "/impacts"), "{e}");
}

#[test]
fn the_same_messages_give_byte_identical_bags() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.mcap");
    let b = dir.path().join("b.mcap");
    write_sample(&a, &WriterOptions::default());
    write_sample(&b, &WriterOptions { atomic: true, ..WriterOptions::default() });
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let (da, db) = (dir.path().join("da"), dir.path().join("db"));
    let opts = WriterOptions {
        layout: Layout::Rosbag2Dir,
        compression: ChunkCompression::Lz4,
        ..WriterOptions::default()
    };
    write_sample(&da, &opts);
    write_sample(&db, &opts);
    assert_eq!(std::fs::read(da.join("da_0.mcap")).unwrap(), std::fs::read(db.join("db_0.mcap")).unwrap());
    assert_eq!(
        std::fs::read_to_string(da.join("metadata.yaml")).unwrap().replace("da_0", "NAME_0"),
        std::fs::read_to_string(db.join("metadata.yaml")).unwrap().replace("db_0", "NAME_0")
    );
}

#[test]
fn a_rosbag2_directory_we_write_is_accepted_by_rosbags() {
    let dir = tempfile::tempdir().unwrap();
    let bagdir = dir.path().join("run1");
    let opts = WriterOptions { layout: Layout::Rosbag2Dir, ..WriterOptions::default() };
    let expect = write_sample(&bagdir, &opts);
    assert!(bagdir.join("run1_0.mcap").is_file());
    let out = py(&["rosbags-read", bagdir.to_str().unwrap()], None);
    assert_eq!(out["message_count"], expect.len());
    assert_eq!(out["topics"]["/impacts"]["type"], "shatter/msg/Impact");
    assert_eq!(out["topics"]["/impacts"]["count"], 2);
    assert!(out["topics"]["/markers"]["qos"][0].as_str().unwrap().contains("TRANSIENT_LOCAL"));
    let msgs = out["messages"].as_array().unwrap();
    assert_eq!(msgs.len(), expect.len());
    let impacts: Vec<&serde_json::Value> = msgs.iter().filter(|m| m["topic"] == "/impacts").collect();
    assert_eq!(impacts[0]["value"]["object"], "tile1");
    assert_eq!(impacts[1]["value"]["point"]["y"], -0.15 + 0.01 * 3.0);
    // And our reader reads the directory through its metadata.yaml.
    assert_eq!(bag::read_bag(&bagdir, &ReadOptions::default()).unwrap().messages.len(), expect.len());
}

#[test]
fn a_live_recording_is_readable_after_each_flush_without_finishing() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("live.mcap");
    let opts = WriterOptions { flush_interval: Duration::from_millis(200), ..WriterOptions::default() };
    let mut w = BagWriter::create(&path, &opts).unwrap();
    let t0 = Instant::now();
    for k in 0..50u32 {
        w.write("/impacts", k as u64, k as u64, &impact(k)).unwrap();
    }
    assert!(!w.maybe_flush(t0).unwrap(), "not yet due");
    assert!(w.maybe_flush(t0 + Duration::from_secs(1)).unwrap(), "due after the interval");
    assert!(!w.maybe_flush(Instant::now() + Duration::from_secs(5)).unwrap(), "nothing waiting");
    w.write("/impacts", 99, 99, &impact(99)).unwrap(); // not flushed: a crash would lose it
                                                       // What a killed process leaves: the flushed chunks, no summary.
    let snapshot = dir.path().join("killed.mcap");
    std::fs::copy(&path, &snapshot).unwrap();
    let e = bag::read_bag(&snapshot, &ReadOptions::default()).unwrap_err();
    assert!(e.to_string().contains("truncated"), "{e}");
    let b = bag::read_bag(&snapshot, &ReadOptions { lenient: true, ..ReadOptions::default() }).unwrap();
    assert!(!b.report.summary_present);
    assert_eq!(bag::inputs(&b).impacts.len(), 50);
    w.finish().unwrap();
    assert_eq!(bag::read_bag(&path, &ReadOptions::default()).unwrap().messages.len(), 51);
}

#[test]
fn disk_full_and_unwritable_paths_are_typed_errors() {
    // /dev/full: every write fails with ENOSPC.
    if Path::new("/dev/full").exists() {
        let mut w =
            BagWriter::create(Path::new("/dev/full"), &WriterOptions::default()).expect("open /dev/full");
        let mut err = None;
        for k in 0..2000u32 {
            if let Err(e) = w.write("/impacts", k as u64, k as u64, &impact(k)).and_then(|_| w.flush()) {
                err = Some(e);
                break;
            }
        }
        let e = err.expect("writing to /dev/full fails");
        assert!(e.is_disk_full(), "{e}");
        assert!(e.to_string().contains("/dev/full"), "{e}");
        // The writer is closed, not panicking.
        let again = w.write("/impacts", 0, 0, &impact(0)).unwrap_err();
        assert!(matches!(again, BagError::Closed { .. }), "{again}");
        assert!(w.finish().is_err());
    }
    let dir = tempfile::tempdir().unwrap();
    let e =
        BagWriter::create(&dir.path().join("no/such/dir/x.mcap"), &WriterOptions::default()).err().unwrap();
    assert!(matches!(e, BagError::Write { .. }), "{e}");
    let e = BagWriter::create(dir.path(), &WriterOptions::default()).err().unwrap();
    assert!(e.to_string().contains(dir.path().to_str().unwrap()), "{e}");
}

#[test]
fn impacts_command_writes_the_demo_experiment() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("exp.mcap");
    let mut c = shatter();
    c.args([
        "impacts",
        repo().join("scene/experiment.yaml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let (code, stdout, stderr) = run(c);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("2 impacts, 2 projectiles"), "{stdout}");
    let b = bag::read_bag(&out, &ReadOptions::default()).unwrap();
    let ins = bag::inputs(&b);
    let objects: Vec<&str> = ins.impacts.iter().map(|i| i.msg.object.as_str()).collect();
    assert_eq!(objects, ["tile", "box"]);
    assert_eq!(ins.impacts[0].log_time_ns, 200_000_000);
    assert_eq!(ins.impacts[0].msg.header.stamp, Time { sec: 0, nanosec: 200_000_000 });
    assert_eq!(ins.impacts[0].msg.impulse, v(0.0, 0.0, -3.0));
    assert_eq!(ins.projectiles.len(), 2);
    assert_eq!(ins.projectiles[0].msg.mass, 0.514, "the steel ball");
    assert_eq!(ins.projectiles[1].msg.mass, 0.02);
    assert!(b.topics.iter().any(|t| t.topic == "/projectiles"));

    // A bad script: exit 2, the file and line named, no bag left behind.
    let bad = dir.path().join("bad.yaml");
    std::fs::write(&bad, "duration: 1.0\nevents:\n  - at: 0.1\n    impact: {object: tile, point: [0, 0, 0], impulse: [0, 0, .nan]}\n").unwrap();
    let out2 = dir.path().join("bad.mcap");
    let mut c = shatter();
    c.args(["impacts", bad.to_str().unwrap(), "--out", out2.to_str().unwrap()]);
    let (code, _, stderr) = run(c);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("bad.yaml") && stderr.contains("line 3") && stderr.contains("finite"),
        "{stderr}"
    );
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(!out2.exists());
}

#[test]
fn every_standard_msg_file_parses_and_its_rosbag2_schema_round_trips() {
    use shatter::bag::msgdef::{full_definition, parse_msg, Schema};
    use std::collections::BTreeMap;
    provisioned();
    // Every .msg the ROS 2 Kilted wheels ship (std_msgs, geometry_msgs, sensor_msgs,
    // rcl_interfaces, ...: constants, defaults, bounded strings and arrays).
    let share = repo().join("target/ros/venv/share");
    let mut texts: BTreeMap<String, &'static str> = BTreeMap::new();
    for pkg in std::fs::read_dir(&share).unwrap().map(|e| e.unwrap().path()) {
        let Ok(files) = std::fs::read_dir(pkg.join("msg")) else { continue };
        let pkg_name = pkg.file_name().unwrap().to_str().unwrap().to_string();
        for f in files.map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|x| x == "msg")) {
            let name = format!("{pkg_name}/{}", f.file_stem().unwrap().to_str().unwrap());
            let text: &'static str = Box::leak(std::fs::read_to_string(&f).unwrap().into_boxed_str());
            parse_msg(text, &pkg_name, &name).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            texts.insert(name, text);
        }
    }
    assert!(texts.len() > 100, "{} .msg files", texts.len());
    let lookup = |n: &str| texts.get(n).copied();
    let mut with_deps = 0;
    for name in texts.keys() {
        let def = full_definition(name, &lookup).unwrap_or_else(|e| panic!("{name}: {e}"));
        let schema = Schema::parse(name, &def).unwrap_or_else(|e| panic!("{name}: {e}\n{def}"));
        with_deps += (schema.types.len() > 1) as usize;
    }
    assert!(with_deps > 50);
}

#[test]
fn a_recorder_thread_records_and_survives_a_full_disk() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rec.mcap");
    let rec = bag::Recorder::start(&path, &WriterOptions::default(), 1000).unwrap();
    let t = std::thread::scope(|s| {
        s.spawn(|| {
            for k in 0..300u32 {
                assert!(rec.record("/impacts", k as u64 * 1000, k as u64 * 1000, &impact(k)));
            }
        })
        .join()
    });
    assert!(t.is_ok());
    let r = rec.stop();
    assert!(r.error.is_none(), "{:?}", r.error);
    assert_eq!((r.written, r.dropped), (300, 0));
    assert_eq!(r.summary.unwrap().message_count, 300);
    assert_eq!(bag::inputs(&bag::read_bag(&path, &ReadOptions::default()).unwrap()).impacts.len(), 300);

    // Disk full: the recording stops with a typed error, the caller keeps going.
    if Path::new("/dev/full").exists() {
        let opts = WriterOptions { flush_interval: Duration::from_millis(10), ..WriterOptions::default() };
        let rec = bag::Recorder::start(Path::new("/dev/full"), &opts, 100).unwrap();
        let t0 = Instant::now();
        let mut k = 0u32;
        while !rec.failed() && t0.elapsed() < Duration::from_secs(10) {
            rec.record("/impacts", k as u64, k as u64, &impact(k));
            k += 1;
            std::thread::sleep(Duration::from_millis(1));
        }
        assert!(rec.failed(), "writing to /dev/full never failed");
        assert!(!rec.record("/impacts", 0, 0, &impact(0)), "dropped once stopped");
        let r = rec.stop();
        assert!(r.error.as_ref().is_some_and(|e| e.is_disk_full()), "{:?}", r.error);
        assert!(r.dropped >= 1 && r.summary.is_none());
    }
}

#[test]
fn unchunked_and_lz4_bags_read_too() {
    let dir = tempfile::tempdir().unwrap();
    // Unchunked (schemas, channels and messages at the top level), as some writers do.
    let path = dir.path().join("flat.mcap");
    {
        let f = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
        let mut w = mcap::WriteOptions::new().profile("ros2").use_chunks(false).create(f).unwrap();
        let s = w.add_schema(Impact::TYPE, "ros2msg", Impact::definition().as_bytes()).unwrap();
        let c = w.add_channel(s, "/impacts", "cdr", &Default::default()).unwrap();
        for k in 0..10u32 {
            let h = mcap::records::MessageHeader {
                channel_id: c,
                sequence: k,
                log_time: 10 - k as u64,
                publish_time: 0,
            };
            w.write_to_known_channel(&h, &cdr::encode(&impact(k)).unwrap()).unwrap();
        }
        w.finish().unwrap();
    }
    let b = bag::read_bag(&path, &ReadOptions::default()).unwrap();
    let ins = bag::inputs(&b);
    assert_eq!(ins.impacts.len(), 10);
    assert_eq!(ins.impacts[0].msg, impact(9), "sorted by log time");
    // lz4 chunks.
    let p2 = dir.path().join("lz4.mcap");
    let expect =
        write_sample(&p2, &WriterOptions { compression: ChunkCompression::Lz4, ..WriterOptions::default() });
    assert_eq!(bag::read_bag(&p2, &ReadOptions::default()).unwrap().messages.len(), expect.len());
    let out = py(&["decode", p2.to_str().unwrap()], None);
    assert_eq!(out["compression"], serde_json::json!(["lz4"]));
    assert_eq!(out["messages"].as_array().unwrap().len(), expect.len());
}

/// The replay tests' scene: the tile on a floor (tests/data).
fn tile_scene() -> PathBuf {
    repo().join("tests/data/tile_on_floor.urdf")
}

/// Every message of a bag as (topic, log time, decoded value as JSON).
fn messages(path: &Path) -> Vec<(String, u64, serde_json::Value)> {
    let b = bag::read_bag(path, &ReadOptions::default()).expect("read the replay's bag");
    b.messages.iter().map(|m| (m.topic.clone(), m.log_time_ns, to_json(&m.value))).collect()
}

#[test]
fn ctrl_c_during_a_replay_keeps_what_was_simulated() {
    // A push that breaks nothing and an hour of settling after it (about
    // 20 s of wall time here): far more than the two seconds before the signal.
    let dir = tempfile::tempdir().unwrap();
    let input = crate::common::script_bag(
        dir.path(),
        "duration: 1\nevents:\n  - at: 0.02\n    impact: {object: tile, point: [0.0, 0.0, 0.008], \
         impulse: [0.0, 0.0, -0.001], duration: 0.01, radius: 0.02}\n",
    );
    let out = dir.path().join("out.mcap");
    let mut c = shatter();
    c.args(["replay", input.to_str().unwrap(), "--scene", tile_scene().to_str().unwrap()]);
    c.args(["--out", out.to_str().unwrap(), "--settle", "3600", "--json"]);
    c.stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped());
    let child = c.spawn().expect("start shatter replay");
    std::thread::sleep(std::time::Duration::from_secs(2));
    let kill = std::process::Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert_eq!(o.status.code(), Some(0), "{stderr}");
    let rep: serde_json::Value = serde_json::from_str(&stdout).expect("replay --json");
    assert_eq!(rep["run"]["interrupted"], true, "{rep}");
    let steps = rep["run"]["steps"].as_u64().unwrap();
    assert!(steps > 0 && steps < 3600 * 60, "{steps} steps");
    // The bag is complete (summary and index) and holds those steps.
    let msgs = messages(&out);
    let clocks = msgs.iter().filter(|m| m.0 == "/clock").count() as u64;
    assert!(clocks >= steps && clocks <= steps + 2, "{clocks} /clock messages for {steps} steps");
    let last = msgs.iter().map(|m| m.1).max().unwrap();
    assert!(last < 3_600_000_000_000, "the bag reaches {last} ns");
    assert!(msgs.iter().any(|m| m.0 == "/impacts"), "the input was recorded");
}

/// A signal during a hit's spring window stops the replay within the
/// window, not after it: the window here is made 50 ms of simulated time
/// with no quiet end (minutes of wall time on this machine), the signal
/// comes after 3 s. The hit is left out (the tile stays intact), the bag
/// holds what came before, and the report counts the abandoned window.
#[test]
fn ctrl_c_during_a_spring_window_ends_the_replay_within_it() {
    let dir = tempfile::tempdir().unwrap();
    let input = crate::common::script_bag(
        dir.path(),
        "duration: 1\nevents:\n  - at: 0.02\n    impact: {object: tile, point: [0.0, 0.0, 0.008], \
         impulse: [0.0, 0.0, -5.0], duration: 0.001, radius: 0.008}\n",
    );
    let config = dir.path().join("long-window.yaml");
    std::fs::write(&config, "session:\n  world:\n    window: 0.05\n    quiet_transits: .inf\n").unwrap();
    let out = dir.path().join("out.mcap");
    let mut c = shatter();
    c.args(["--config", config.to_str().unwrap(), "replay", input.to_str().unwrap()]);
    c.args(["--scene", tile_scene().to_str().unwrap(), "--out", out.to_str().unwrap(), "--json"]);
    c.stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped());
    let child = c.spawn().expect("start shatter replay");
    std::thread::sleep(std::time::Duration::from_secs(3));
    let kill = std::process::Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert_eq!(o.status.code(), Some(0), "{stderr}");
    let rep: serde_json::Value = serde_json::from_str(&stdout).expect("replay --json");
    assert_eq!(rep["run"]["interrupted"], true, "{rep}");
    assert_eq!(rep["run"]["stats"]["windows_interrupted"], 1, "{rep}");
    assert_eq!(rep["run"]["hits"].as_array().map(|h| h.len()), Some(0), "{rep}");
    let msgs = messages(&out);
    assert!(msgs.iter().any(|m| m.0 == "/impacts"), "the input was recorded");
    assert!(!msgs.iter().any(|m| m.0 == "/fracture_events"), "nothing broke");
}

#[test]
fn replay_of_a_script_bag_is_deterministic_and_holds_what_the_node_publishes() {
    let dir = tempfile::tempdir().unwrap();
    let input = crate::common::script_bag(
        dir.path(),
        "duration: 0.1\nevents:\n  - at: 0.02\n    impact: {object: tile, point: [0.0, 0.0, 0.008], \
         impulse: [0.0, 0.0, -5.0], duration: 0.001, radius: 0.008}\n",
    );
    // /diagnostics every 50 ms, so one goes out after the hit.
    let config = dir.path().join("diag.yaml");
    std::fs::write(&config, "session:\n  diagnostics_period: 0.05\n").unwrap();
    let replay = |out: &Path| {
        let mut c = shatter();
        c.args(["--config", config.to_str().unwrap()]);
        c.args(["replay", input.to_str().unwrap(), "--scene", tile_scene().to_str().unwrap()]);
        c.args(["--out", out.to_str().unwrap(), "--settle", "0.2", "--json"]);
        let (code, stdout, err) = run(c);
        assert_eq!(code, 0, "{err}");
        serde_json::from_str::<serde_json::Value>(&stdout).expect("replay --json")
    };
    let (a, b) = (dir.path().join("a.mcap"), dir.path().join("b.mcap"));
    let ra = replay(&a);
    replay(&b);
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap(), "two replays differ");
    assert_eq!(ra["impacts"], 1);

    let msgs = messages(&a);
    let topics: std::collections::BTreeSet<&str> = msgs.iter().map(|m| m.0.as_str()).collect();
    for t in ["/impacts", "/fragments", "/fracture_events", "/tf", "/tf_static", "/markers", "/clock"] {
        assert!(topics.contains(t), "no {t} in the replay: {topics:?}");
    }
    // The impact at its own time; it acts at the next step boundary.
    let imp = msgs.iter().find(|m| m.0 == "/impacts").unwrap();
    assert_eq!(imp.1, 20_000_000);
    let ev = msgs.iter().find(|m| m.0 == "/fracture_events").expect("a fracture event");
    assert_eq!(ev.2["object"], "tile");
    assert!(ev.1 >= 20_000_000, "the tile cracked before it was hit: {} ns", ev.1);
    // The last fragment array: the tile's fragments carry its mass.
    let last = msgs.iter().rev().find(|m| m.0 == "/fragments").unwrap();
    let frags = last.2["fragments"].as_array().unwrap();
    assert!(frags.len() >= 2, "the tile did not break: {last:?}");
    let mass: f64 = frags.iter().map(|f| f["mass"].as_f64().unwrap()).sum();
    assert!(frags.iter().all(|f| f["mass"].as_f64().unwrap() > 0.0));
    let world = shatter::world::World::from_scene(
        &shatter::scene::load(&tile_scene(), &shatter::config::Config::builtin()).unwrap(),
        &shatter::config::Config::builtin(),
        &Default::default(),
    )
    .unwrap();
    let m0 = world.objects[0].mass;
    // What the debris budget removed is reported on /diagnostics.
    let removed = msgs
        .iter()
        .rev()
        .filter(|m| m.0 == "/diagnostics")
        .find_map(|m| {
            m.2["status"].as_array()?.iter().find_map(|st| {
                st["values"].as_array()?.iter().find_map(|kv| {
                    (kv["key"] == "removed_mass_kg")
                        .then(|| kv["value"].as_str()?.parse::<f64>().ok())
                        .flatten()
                })
            })
        })
        .expect("removed_mass_kg on /diagnostics");
    assert!(
        (mass + removed - m0).abs() < 1e-9 * m0,
        "fragments {mass} kg + removed {removed} kg, tile {m0} kg"
    );
    // Log times never go backwards per topic, and /clock ticks every step.
    for t in &topics {
        let times: Vec<u64> = msgs.iter().filter(|m| m.0 == *t).map(|m| m.1).collect();
        assert!(times.windows(2).all(|w| w[0] <= w[1]), "{t} goes back in time");
    }
    // Python's mcap + mcap-ros2-support decode every message with our schemas.
    provisioned();
    let j = py(&["decode", a.to_str().unwrap()], None);
    assert_eq!(
        j["messages"].as_array().map(|a| a.len()),
        Some(msgs.len()),
        "python decoded a different count"
    );
}

#[test]
fn a_recording_by_rosbags_with_wall_clock_times_and_a_robot_description_is_replayed() {
    provisioned();
    let dir = tempfile::tempdir().unwrap();
    let bagdir = dir.path().join("rec");
    let j = py(
        &[
            "rosbags-write",
            bagdir.to_str().unwrap(),
            &format!("tile:{}", tile_scene().display()),
            repo().join("msg/Impact.msg").to_str().unwrap(),
            "-",
        ],
        None,
    );
    let t0 = j["t0"].as_u64().unwrap();
    let out = dir.path().join("out.mcap");
    let mut c = shatter();
    // No --scene: the scene comes from the bag's /robot_description; the
    // impacts were recorded in a namespace and are remapped.
    c.args(["replay", bagdir.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    c.args(["--remap", "/lab/impacts:=/impacts", "--settle", "0.1", "--json"]);
    let (code, stdout, err) = run(c);
    assert_eq!(code, 0, "{err}");
    let r: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(r["scene"], "/robot_description");
    assert_eq!(r["impacts"], 2);
    assert_eq!(r["skipped"]["/chatter"], 3, "{r}");
    assert_eq!(r["run"]["rejected"].as_array().unwrap().len(), 1, "the second blow hits a broken tile: {r}");
    let msgs = messages(&out);
    // The replay lies on the recording's time axis.
    assert!(msgs.iter().all(|m| m.1 >= t0), "a message before the recording started");
    let imp: Vec<u64> = msgs.iter().filter(|m| m.0 == "/impacts").map(|m| m.1).collect();
    assert_eq!(imp, [t0 + 50_000_000]);
    let ev = msgs.iter().find(|m| m.0 == "/fracture_events").expect("the tile broke");
    let stamp = &ev.2["header"]["stamp"];
    let ns = stamp["sec"].as_u64().unwrap() * 1_000_000_000 + stamp["nanosec"].as_u64().unwrap();
    assert!(ns >= t0 + 50_000_000 && ns < t0 + 150_000_000, "event stamp {ns}");

    // A bag that is not a bag: a clear exit-2 error naming it.
    let bad = dir.path().join("bad.mcap");
    std::fs::write(&bad, b"not an mcap file at all").unwrap();
    let mut c = shatter();
    c.args(["replay", bad.to_str().unwrap(), "--out", dir.path().join("x.mcap").to_str().unwrap()]);
    let (code, _, err) = run(c);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("bad.mcap"), "{err}");
    assert!(!dir.path().join("x.mcap").exists(), "a failed replay left a file");
}
