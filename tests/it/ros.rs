//! `shatter node` against a real rclpy peer (tests/ros/impact_peer.py), in a
//! fresh loopback-only network namespace (tests/ros/netns.sh; needs root).
//!
//! The peer hits the bundled scene's ceramic tile (20 x 20 x 0.8 cm at
//! (-0.3, -0.15, 0.75) m, top face at z = 0.758 m) at its centre with
//! 6 N*s downwards through the node's default 5 mm patch (4 N*s only cracks
//! it since the springs weigh what the rigid body does: measured with `shatter
//! replay`, 6 N*s gives 4 fragments); with a 1 ms window the tile breaks in about 3 s of wall
//! time (the glass needs seconds per simulated ms, so it is not used here).

use std::{
    path::{Path, PathBuf},
    process::{Child, Command, Stdio},
    time::{Duration, Instant},
};

use serde_json::Value;

const OBJECT: &str = "tile";
const POINT: &str = "-0.3,-0.15,0.758";
const IMPULSE: &str = "0,0,-6";
const WINDOW: &str = "0.001";
const DOMAIN: u16 = 7;
/// The whole test (provisioning excluded when cached) must end within this.
const TIMEOUT: Duration = Duration::from_secs(150);

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false)
}

/// Kills the namespace runner and deletes the namespace whatever happens.
struct Guard {
    child: Option<Child>,
    netns: String,
}

impl Drop for Guard {
    fn drop(&mut self) {
        if let Some(c) = self.child.as_mut() {
            if c.try_wait().ok().flatten().is_none() {
                // netns.sh's trap kills what runs inside and deletes the namespace.
                let _ = Command::new("kill").arg("-TERM").arg(c.id().to_string()).status();
                let t = Instant::now();
                while c.try_wait().ok().flatten().is_none() && t.elapsed() < Duration::from_secs(5) {
                    std::thread::sleep(Duration::from_millis(50));
                }
                let _ = c.kill();
                let _ = c.wait();
            }
        }
        let listed = Command::new("ip").args(["netns", "list"]).output();
        if listed
            .map(|o| String::from_utf8_lossy(&o.stdout).split_whitespace().any(|w| w == self.netns))
            .unwrap_or(false)
        {
            if let Ok(o) = Command::new("ip").args(["netns", "pids", &self.netns]).output() {
                for pid in String::from_utf8_lossy(&o.stdout).split_whitespace() {
                    let _ = Command::new("kill").args(["-KILL", pid]).status();
                }
            }
            let _ = Command::new("ip").args(["netns", "del", &self.netns]).status();
        }
    }
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_default()
}

#[test]
fn node_fractures_the_tile_for_an_rclpy_peer() {
    if !is_root() {
        eprintln!("SKIPPED node_fractures_the_tile_for_an_rclpy_peer: needs root (ip netns for a loopback-only namespace)");
        return;
    }
    let t0 = Instant::now();
    let repo = repo();
    let prov =
        Command::new(repo.join("tests/ros/provision.sh")).status().expect("run tests/ros/provision.sh");
    assert!(prov.success(), "tests/ros/provision.sh failed");
    let t_prov = t0.elapsed();

    // The object's mass, from the same preparation the node uses.
    let cfg = shatter::config::Config::builtin();
    let scene = shatter::scene::load(&shatter::app::default_scene(), &cfg).expect("load scene");
    let world = shatter::world::World::from_scene(&scene, &cfg, &Default::default()).expect("world");
    let tile = world.find(OBJECT).expect("the bundled scene has a tile");
    let pose = nalgebra::Isometry3::identity();
    let mass = world.breakable(tile, &pose).expect("build the tile").sim.model.total_mass();

    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let script = format!(
        r#"set -u
cd '{repo}'
env -u RUST_LOG SHATTER_CACHE_DIR='{cache}' ROS_DOMAIN_ID={DOMAIN} '{bin}' node --localhost --window {WINDOW} >'{d}/node.out' 2>'{d}/node.err' &
NP=$!
( . target/ros/env.sh; export FASTDDS_BUILTIN_TRANSPORTS=UDPv4 ROS_DOMAIN_ID={DOMAIN} NODE_PID=$NP
  exec timeout 130 python3 tests/ros/impact_peer.py --object {OBJECT} --point={POINT} --impulse={IMPULSE} --timeout 60 --markers-wait 50 --also-frames vase,glass,box
) >'{d}/peer.out' 2>'{d}/peer.err'
echo "peer_rc=$?" >'{d}/rc'
kill -TERM $NP
for _ in $(seq 100); do kill -0 $NP 2>/dev/null || break; sleep 0.1; done
wait $NP
echo "node_rc=$?" >>'{d}/rc'
"#,
        repo = repo.display(),
        bin = env!("CARGO_BIN_EXE_shatter"),
        cache = crate::common::test_cache_dir().display(),
        d = d.display(),
    );
    let netns = format!("shatter-it-{}", std::process::id());
    let child = Command::new(repo.join("tests/ros/netns.sh"))
        .args([&netns, "--", "bash", "-c", &script])
        .stdin(Stdio::null())
        .spawn()
        .expect("run tests/ros/netns.sh");
    let mut guard = Guard { child: Some(child), netns };
    let start = Instant::now();
    let status = loop {
        if let Some(s) = guard.child.as_mut().and_then(|c| c.try_wait().ok().flatten()) {
            break Some(s);
        }
        if start.elapsed() > TIMEOUT {
            break None;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let logs = || {
        format!(
            "--- rc\n{}--- peer.out\n{}--- peer.err (tail)\n{}--- node.out\n{}--- node.err (tail)\n{}",
            read(&d.join("rc")),
            read(&d.join("peer.out")),
            tail(&read(&d.join("peer.err"))),
            read(&d.join("node.out")),
            tail(&read(&d.join("node.err")))
        )
    };
    let status = status.unwrap_or_else(|| panic!("timed out after {TIMEOUT:?}\n{}", logs()));
    drop(guard);
    assert!(status.success(), "netns run failed: {status}\n{}", logs());
    let rc = read(&d.join("rc"));
    assert!(rc.contains("peer_rc=0") && rc.contains("node_rc=0"), "exit codes: {rc}\n{}", logs());

    let peer = read(&d.join("peer.out"));
    let line = peer
        .lines()
        .find_map(|l| l.strip_prefix("RESULT "))
        .unwrap_or_else(|| panic!("no RESULT\n{}", logs()));
    let r: Value = serde_json::from_str(line).expect("peer JSON");
    assert_eq!(r["matched"], true, "{}", logs());

    // A fracture event for the tile.
    let events = r["events"].as_array().expect("events");
    assert!(
        events.iter().any(|e| e["object"] == OBJECT && e["splits"].as_u64().unwrap_or(0) > 0),
        "no fracture event: {events:?}"
    );
    // Fragments: positive masses summing to the object's mass.
    let frags = r["fragments"].as_array().expect("fragments");
    assert!(frags.len() >= 2, "the tile did not break: {frags:?}");
    let masses: Vec<f64> = frags.iter().map(|f| f["mass"].as_f64().unwrap()).collect();
    assert!(masses.iter().all(|&m| m > 0.0), "{masses:?}");
    // At most the object's mass: the debris budget may have removed small
    // fragments (bodies plus removals add up exactly: the session and
    // replay tests).
    let sum: f64 = masses.iter().sum();
    assert!(
        sum <= mass * (1.0 + 1e-9) && sum > 0.5 * mass,
        "fragment masses sum to {sum} kg, object {mass} kg"
    );
    // /tf: a frame per fragment, child of world.
    let tf: Vec<(String, String)> = r["tf"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p[0].as_str().unwrap().to_string(), p[1].as_str().unwrap().to_string()))
        .collect();
    for f in frags {
        let frame = f["frame"].as_str().unwrap();
        assert!(tf.iter().any(|(p, c)| p == "world" && c == frame), "no /tf for {frame}: {tf:?}");
    }
    eprintln!(
        "late markers subscriber: {} markers, first after {} s, last after {} s; {} fragments",
        r["markers"].as_array().map_or(0, |m| m.len()),
        r["markers_s"],
        r["markers_last_s"],
        frags.len()
    );
    // Markers, to a late transient-local subscriber: the fragments (in their own
    // frames, frame-locked triangle lists) and the other, intact, objects.
    let markers = r["markers"].as_array().expect("markers");
    for f in frags {
        let frame = f["frame"].as_str().unwrap();
        assert!(
            markers.iter().any(|m| m["frame"] == frame
                && m["ns"] == OBJECT
                && m["type"] == 11
                && m["action"] == 0
                && m["frame_locked"] == true
                && m["points"].as_u64().unwrap_or(0) >= 3),
            "no marker for {frame}"
        );
    }
    // Every other object is drawn: intact in its own frame, or in pieces
    // (the tile's fragments can break the vase or the glass next to it).
    for other in ["vase", "glass", "box"] {
        let pieces = format!("{other}/fragment_");
        assert!(
            markers.iter().any(|m| m["ns"] == other
                && (m["frame"] == other || m["frame"].as_str().is_some_and(|f| f.starts_with(&pieces)))),
            "no marker for {other}; the late subscriber got {} markers in {} s (namespaces {:?})",
            markers.len(),
            r["markers_last_s"],
            markers.iter().filter_map(|m| m["ns"].as_str()).collect::<std::collections::BTreeSet<_>>()
        );
    }

    // The node's report: stopped by the signal, the NaN impact rejected, the good one applied.
    let node = read(&d.join("node.out"));
    let report: Value =
        serde_json::from_str(node.lines().last().unwrap_or("")).unwrap_or_else(|_| panic!("{}", logs()));
    assert_eq!(report["stopped_by"], "signal", "{report}");
    assert_eq!(report["domain_id"], DOMAIN, "{report}");
    assert!(report["stats"]["impacts_rejected"].as_u64() >= Some(1), "{report}");
    assert!(report["stats"]["impacts_applied"].as_u64() >= Some(1), "{report}");
    assert_eq!(report["dropped"], 0, "{report}");
    // Nobody subscribed to markers when the tile broke: no geometry was
    // built then, and the late subscriber's arrival brought a snapshot.
    assert!(report["stats"]["marker_changes_skipped"].as_u64() >= Some(1), "{report}");
    assert!(report["stats"]["marker_snapshots"].as_u64() >= Some(2), "{report}");
    // The node timed the impact to its first FragmentArray (the hit's window
    // included), and so did the peer, over DDS.
    let lat = &report["impact_latency"];
    assert!(lat["count"].as_u64() >= Some(1), "{report}");
    let p50 = lat["p50_ms"].as_f64().unwrap_or(0.0);
    assert!(p50 > 0.0 && p50 <= lat["max_ms"].as_f64().unwrap_or(0.0), "{report}");
    let peer_s =
        r["fragments_s"].as_f64().unwrap_or_else(|| panic!("the peer saw no fragments of {OBJECT}: {r}"));
    eprintln!(
        "impact to first FragmentArray: node {p50:.1} ms (median of {}), rclpy peer {:.1} ms",
        lat["count"],
        peer_s * 1e3
    );
    // /rosout: the node's own log lines, as an rclcpp node's (logger name
    // "shatter"): the warning about the NaN impact, the hit's INFO line.
    let rosout = r["rosout"].as_array().expect("rosout");
    assert!(
        rosout
            .iter()
            .any(|l| l["level"] == 30 && l["msg"].as_str().is_some_and(|m| m.contains("input rejected"))),
        "no rejection warning on /rosout: {rosout:?}"
    );
    assert!(
        rosout
            .iter()
            .any(|l| l["level"] == 20 && l["msg"].as_str().is_some_and(|m| m.contains("'tile' hit"))),
        "no hit line on /rosout: {rosout:?}"
    );
    // /diagnostics counted the NaN impact and warned about it with the reason.
    let d = &r["diagnostics"];
    assert!(
        d["shatter: inputs"]["values"]["impacts_rejected"].as_str().and_then(|v| v.parse::<u64>().ok())
            >= Some(1),
        "{d}"
    );
    assert!(d["shatter: simulation"]["values"]["stage_springs_s"].is_string(), "{d}");
    assert!(d["shatter: transport"]["values"]["published"].is_string(), "{d}");
    let warned = r["diagnostic_warnings"].as_array().unwrap();
    assert!(
        warned
            .iter()
            .any(|w| w["name"] == "shatter: inputs" && w["message"].as_str().unwrap().contains("non-finite")),
        "{warned:?}"
    );
    eprintln!(
        "ros: provision {:.1} s, matched {:.2} s after peer start, event {:.2} s after impact, first marker {:.3} s and all {:.3} s after the late subscription, {} fragments; whole run {:.1} s",
        t_prov.as_secs_f64(),
        r["matched_s"].as_f64().unwrap_or(f64::NAN),
        r["event_s"].as_f64().unwrap_or(f64::NAN),
        r["markers_s"].as_f64().unwrap_or(f64::NAN),
        r["markers_last_s"].as_f64().unwrap_or(f64::NAN),
        frags.len(),
        start.elapsed().as_secs_f64()
    );
}

#[test]
fn node_refuses_a_bad_domain_id_and_a_missing_scene() {
    let mut c = crate::common::shatter();
    c.args(["node", "--localhost"]).env("ROS_DOMAIN_ID", "abc");
    let (code, _, err) = crate::common::run(c);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("ROS_DOMAIN_ID='abc'"), "{err}");
    let mut c = crate::common::shatter();
    c.args(["node", "--localhost", "--scene", "/nonexistent/scene.urdf"]).env_remove("ROS_DOMAIN_ID");
    let (code, _, err) = crate::common::run(c);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("/nonexistent/scene.urdf"), "{err}");
}

fn tail(s: &str) -> String {
    let lines: Vec<&str> =
        s.lines().filter(|l| !l.contains("No locators") && !l.contains("Message size")).collect();
    lines[lines.len().saturating_sub(30)..].join("\n") + "\n"
}

/// Runs `bash -c SCRIPT` in a fresh loopback-only namespace (named after
/// `tag`), killed after `limit`; its exit status (None: killed).
fn in_netns(tag: &str, script: &str, limit: Duration) -> Option<std::process::ExitStatus> {
    let netns = format!("shatter-{tag}-{}", std::process::id());
    let child = Command::new(repo().join("tests/ros/netns.sh"))
        .args([&netns, "--", "bash", "-c", script])
        .stdin(Stdio::null())
        .spawn()
        .expect("run tests/ros/netns.sh");
    let mut guard = Guard { child: Some(child), netns };
    let start = Instant::now();
    loop {
        if let Some(s) = guard.child.as_mut().and_then(|c| c.try_wait().ok().flatten()) {
            return Some(s);
        }
        if start.elapsed() > limit {
            return None;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Runs `shatter node NODE_ARGS` and `PEER` (a shell command run with the
/// peer environment) in a fresh loopback-only namespace; SIGTERM to the node
/// when the peer ends. Returns the peer's RESULT JSON, the node's report
/// JSON and the logs (for messages).
fn node_with_peer(tag: &str, node_args: &str, peer: &str) -> (Value, Value, String) {
    let repo = repo();
    let prov =
        Command::new(repo.join("tests/ros/provision.sh")).status().expect("run tests/ros/provision.sh");
    assert!(prov.success(), "tests/ros/provision.sh failed");
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let script = format!(
        r#"set -u
cd '{repo}'
env -u RUST_LOG SHATTER_CACHE_DIR='{cache}' ROS_DOMAIN_ID={DOMAIN} '{bin}' node {node_args} >'{d}/node.out' 2>'{d}/node.err' &
NP=$!
( . target/ros/env.sh; export FASTDDS_BUILTIN_TRANSPORTS=UDPv4 ROS_DOMAIN_ID={DOMAIN} NODE_PID=$NP
  exec timeout 90 {peer}
) >'{d}/peer.out' 2>'{d}/peer.err'
echo "peer_rc=$?" >'{d}/rc'
kill -TERM $NP
for _ in $(seq 100); do kill -0 $NP 2>/dev/null || break; sleep 0.1; done
wait $NP
echo "node_rc=$?" >>'{d}/rc'
"#,
        repo = repo.display(),
        bin = env!("CARGO_BIN_EXE_shatter"),
        cache = crate::common::test_cache_dir().display(),
        d = d.display(),
    );
    let status = in_netns(tag, &script, Duration::from_secs(120));
    let logs = format!(
        "--- rc\n{}--- peer.out\n{}--- peer.err (tail)\n{}--- node.out\n{}--- node.err (tail)\n{}",
        read(&d.join("rc")),
        read(&d.join("peer.out")),
        tail(&read(&d.join("peer.err"))),
        read(&d.join("node.out")),
        tail(&read(&d.join("node.err")))
    );
    let status = status.unwrap_or_else(|| panic!("timed out\n{logs}"));
    assert!(status.success(), "netns run failed: {status}\n{logs}");
    let rc = read(&d.join("rc"));
    assert!(rc.contains("peer_rc=0") && rc.contains("node_rc=0"), "exit codes: {rc}\n{logs}");
    let peer = read(&d.join("peer.out"));
    let line =
        peer.lines().find_map(|l| l.strip_prefix("RESULT ")).unwrap_or_else(|| panic!("no RESULT\n{logs}"));
    let r: Value = serde_json::from_str(line).expect("peer JSON");
    let node = read(&d.join("node.out"));
    let report: Value =
        serde_json::from_str(node.lines().last().unwrap_or("")).unwrap_or_else(|_| panic!("{logs}"));
    (r, report, logs)
}

/// SIGTERM during a hit's spring window stops the node within the window,
/// not after it: the window is made 50 ms of simulated time with no quiet
/// end (minutes of wall time here), and the signal comes 3 s after the
/// impact. The node exits cleanly (code 0, stopped by the signal), the hit
/// left out, the abandoned window counted. Without the interrupt the node
/// would outlive the netns run's limit.
#[test]
fn a_signal_during_a_spring_window_stops_the_node_within_it() {
    if !is_root() {
        eprintln!("SKIPPED: needs root (ip netns for a loopback-only namespace)");
        return;
    }
    let (r, report, logs) = node_with_peer(
        "interrupt",
        "--localhost --ros-args -p world.window:=0.05 -p world.quiet_transits:=1.0e9",
        "python3 tests/ros/hit_peer.py --object tile --wait 3",
    );
    assert_eq!(r["matched"], true, "{r}\n{logs}");
    assert_eq!(report["stopped_by"], "signal", "{report}\n{logs}");
    assert_eq!(report["stats"]["impacts_received"], 1, "{report}\n{logs}");
    assert_eq!(report["stats"]["windows_interrupted"], 1, "{report}\n{logs}");
    assert_eq!(report["stats"]["hits"], 0, "{report}\n{logs}");
    assert!(!logs.contains("not known to node"), "ros2-client's matched count before a match: {logs}");
}

#[test]
fn node_in_a_namespace_with_remaps_parameters_sim_time_projectiles_and_reset() {
    if !is_root() {
        eprintln!("SKIPPED: needs root (ip netns for a loopback-only namespace)");
        return;
    }
    let (r, report, logs) = node_with_peer(
        "graph",
        "--localhost --ros-args -r __ns:=/lab -r __node:=breaker -r impacts:=hits \
         -p use_sim_time:=true -p world.window:=0.001",
        "python3 tests/ros/graph_peer.py 60",
    );
    assert_eq!(r["matched"], true, "{logs}");
    // Names: the node and its remapped, namespaced topics.
    let nodes = r["nodes"].as_array().unwrap();
    assert!(nodes.iter().any(|n| n[0] == "breaker" && n[1] == "/lab"), "{nodes:?}");
    let topics: Vec<&str> = r["topics"].as_array().unwrap().iter().filter_map(|t| t.as_str()).collect();
    for t in
        ["/lab/hits", "/lab/projectiles", "/lab/fragments", "/lab/markers", "/lab/fracture_events", "/tf"]
    {
        assert!(topics.contains(&t), "no {t} in {topics:?}");
    }
    assert!(!topics.contains(&"/impacts") && !topics.contains(&"/lab/impacts"), "{topics:?}");
    // Sim time: stamps follow the peer's /clock (from 100 s), not the wall clock.
    let stamp = r["tile_stamp"].as_f64().unwrap();
    assert!((100.0..1000.0).contains(&stamp), "tile /tf stamped {stamp}: not sim time\n{logs}");
    // Parameters: -p reached the node; a good set is taken, a bad one refused.
    assert_eq!(r["param_services"], true, "{logs}");
    assert_eq!(r["window"].as_f64(), Some(0.001), "{r}");
    assert_eq!(r["set_ok"], serde_json::json!([true]), "{r}");
    assert_eq!(r["set_bad"][0][0], false, "{r}");
    assert!(r["set_bad"][0][1].as_str().unwrap_or("").contains("max_impulse"), "{r}");
    // The projectile broke the tile; the event is stamped in sim time.
    let ev = r["events"].as_array().unwrap();
    let e = ev.iter().find(|e| e["object"] == "tile").unwrap_or_else(|| panic!("no fracture event\n{logs}"));
    assert!(e["splits"].as_u64() > Some(0) && e["energy"].as_f64() > Some(0.0), "{e}");
    let at = e["stamp"].as_f64().unwrap();
    assert!((100.0..r["sim_at_shot"].as_f64().unwrap() + 30.0).contains(&at), "event at {at}\n{logs}");
    // Within 0.5 s of the event, a FragmentArray with at least the tile's
    // fragments (the one of the hit's own step, even while the node catches
    // up with /clock after the seconds the hit took).
    let ids = e["ids"].as_array().map_or(0, |a| a.len()) as u64;
    assert!(ids >= 2, "{e}");
    assert!(
        r["fragments_after_shot"].as_u64() >= Some(ids),
        "{ids} fragments in the event\n{r}\n{report}\n{logs}"
    );
    // Reset: success, DELETEALL, the intact tile again, no fragments.
    assert_eq!(r["reset"][0], true, "{r}\n{logs}");
    assert_eq!(r["deleteall_after_reset"], true, "{r}");
    assert_eq!(r["tile_marker_after_reset"], true, "{r}");
    assert_eq!(r["fragments_after_reset"], 0, "{r}");
    // The node counted the two bad impacts (NaN; 50 N*s over the new 5 N*s bound).
    assert_eq!(report["node"], "/lab/breaker", "{report}");
    assert_eq!(report["stats"]["impacts_rejected"].as_u64(), Some(2), "{report}");
    assert_eq!(report["stats"]["projectiles_launched"].as_u64(), Some(1), "{report}");
    assert_eq!(report["dropped"], 0, "{report}");
}

#[test]
fn node_fractures_the_tile_for_a_cyclone_dds_peer() {
    if !is_root() {
        eprintln!("SKIPPED: needs root (ip netns for a loopback-only namespace)");
        return;
    }
    // The peer is a Gazebo contact sensor seen through ros_gz_bridge: it
    // hits the tile with a ros_gz_interfaces/Contacts report (the impulse
    // as a force over one 1 ms step). The node also records (`--record`):
    // the bag must hold what it published and the report it acted on, and
    // be readable once it stopped.
    let rec_dir = tempfile::tempdir().unwrap();
    let bag_path = rec_dir.path().join("rec.mcap");
    let (r, report, logs) = node_with_peer(
        "cyclone",
        &format!("--localhost --window {WINDOW} --record {}", bag_path.display()),
        &format!("python3 tests/ros/cyclone_peer.py {OBJECT} {POINT} {IMPULSE} 60 --contacts"),
    );
    assert_eq!(r["matched"], true, "{logs}");
    let e = &r["events"][0];
    assert_eq!(e["object"], OBJECT, "{logs}");
    assert!(e["splits"].as_u64() > Some(0) && e["ids"].as_array().map_or(0, |a| a.len()) >= 2, "{e}\n{logs}");
    assert_eq!(e["frame"], "world");
    assert!(report["stats"]["impacts_applied"].as_u64() >= Some(1), "{report}");
    assert_eq!(report["stats"]["contacts_applied"].as_u64(), Some(1), "{report}");
    assert_eq!(report["stats"]["contacts_applied"].as_u64(), Some(1), "{report}");

    let rec = &report["recording"];
    assert!(rec["error"].is_null() && rec["written"].as_u64() > Some(10), "{report}");
    let b = shatter::bag::read_bag(&bag_path, &Default::default()).expect("the recording reads back");
    assert!(b.report.summary_present, "a cleanly stopped recording has its summary");
    let count = |t: &str| b.messages.iter().filter(|m| m.topic == t).count();
    for t in ["/contacts", "/fracture_events", "/fragments", "/tf", "/tf_static", "/markers"] {
        assert!(count(t) >= 1, "nothing on {t} in the recording: {:?}", b.topics);
    }
    // The report decodes from the recording as the peer sent it (a replay
    // of this bag acts on it again).
    let ins = shatter::bag::inputs(&b);
    assert_eq!(ins.contacts.len(), 1, "{:?}", ins.contacts);
    let c = &ins.contacts[0].msg.contacts[0];
    assert_eq!(c.collision2.name, format!("shatter_demo::{OBJECT}::collision"));
    let jz: f64 = IMPULSE.rsplit(',').next().unwrap().parse().unwrap();
    assert!((c.wrenches[0].body_2_wrench.force.z - jz / 1e-3).abs() < 1e-6, "{c:?}");
    let ev = b.messages.iter().find(|m| m.topic == "/fracture_events").unwrap();
    assert!(ev.log_time_ns >= ins.contacts[0].log_time_ns, "the event was recorded before its contact");
}

#[test]
fn node_survives_a_flood_of_impacts_and_stays_responsive() {
    if !is_root() {
        eprintln!("SKIPPED: needs root (ip netns for a loopback-only namespace)");
        return;
    }
    // 10,000 impacts/s for 5 s (every tenth malformed), gentle pushes on the
    // box that the node takes rigidly; the peer asks for a parameter twice
    // a second and samples the node's memory.
    let (r, report, logs) = node_with_peer(
        "flood",
        "--localhost",
        "python3 tests/ros/flood_peer.py --rate 10000 --seconds 5 --object box --timeout 60",
    );
    assert_eq!(r["matched"], true, "{logs}");
    let sent = r["sent"].as_u64().unwrap();
    assert_eq!(sent, 50_000, "{r}");
    // Responsive: every parameter question during the flood answered, and one after it.
    let rep = &r["replies"];
    assert!(rep["asked"].as_u64() >= Some(5) && rep["asked"] == rep["answered"], "{rep}");
    assert_eq!(r["after_flood_answered"], true, "{r}");
    // Memory bounded: resident size after the flood within 64 MB of before it.
    let rss: Vec<u64> = r["rss_kb"].as_array().unwrap().iter().filter_map(|v| v.as_u64()).collect();
    assert!(rss.len() >= 3, "{r}");
    let (first, peak) = (rss[0], *rss.iter().max().unwrap());
    assert!(peak < first + 64 * 1024, "memory grew from {first} kB to {peak} kB: {rss:?}");
    // Everything that arrived is accounted for: applied, rejected (the NaN
    // ones), or refused by the full input queue; nothing crashed.
    assert_eq!(report["stopped_by"], "signal", "{report}\n{logs}");
    let st = &report["stats"];
    let received = st["impacts_received"].as_u64().unwrap();
    let queue_full = report["undecodable"].as_u64().unwrap();
    assert!(received + queue_full <= sent && received > 0, "{report}");
    assert_eq!(
        st["impacts_applied"].as_u64().unwrap() + st["impacts_rejected"].as_u64().unwrap(),
        received,
        "{report}"
    );
    assert!(
        st["impacts_rejected"].as_u64() >= Some(received / 10 / 2),
        "the NaN impacts were not rejected: {report}"
    );
    let d = &r["diagnostics"]["shatter: inputs"];
    assert!(d["impacts_rejected"].as_str().and_then(|v| v.parse::<u64>().ok()) >= Some(1), "{d}");
    eprintln!(
        "flood: {sent} impacts in {:.2} s ({:.0}/s); node received {received}, refused {queue_full} (queue full); \
         slowest parameter reply {:.3} s; RSS {rss:?} kB",
        r["seconds"].as_f64().unwrap_or(f64::NAN),
        r["rate"].as_f64().unwrap_or(f64::NAN),
        rep["slowest_s"].as_f64().unwrap_or(f64::NAN),
    );
    // Every applied push was timed to the next FragmentArray (none breaks
    // the box: that is a step plus the fragments period at most).
    let lat = &report["impact_latency"];
    assert_eq!(lat["count"].as_u64(), st["impacts_applied"].as_u64(), "{report}");
    eprintln!(
        "flood: impact to next FragmentArray: median {} ms, p99 {} ms, max {} ms",
        lat["p50_ms"], lat["p99_ms"], lat["max_ms"]
    );
}

#[test]
fn replay_publishes_its_output_byte_for_byte_at_the_asked_rate() {
    if !is_root() {
        eprintln!("SKIPPED: needs root (ip netns for a loopback-only namespace)");
        return;
    }
    let repo = repo();
    let prov =
        Command::new(repo.join("tests/ros/provision.sh")).status().expect("run tests/ros/provision.sh");
    assert!(prov.success(), "tests/ros/provision.sh failed");
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    // The tile of tests/data/tile_on_floor.urdf, hit hard enough to break
    // (as in the bag tests); 1.1 s of bag played at half speed.
    let input = crate::common::script_bag(
        d,
        "duration: 0.1\nevents:\n  - at: 0.02\n    impact: {object: tile, point: [0.0, 0.0, 0.008], \
         impulse: [0.0, 0.0, -5.0], duration: 0.001, radius: 0.008}\n",
    );
    const RATE: f64 = 0.5;
    let script = format!(
        r#"set -u
cd '{repo}'
( . target/ros/env.sh; export FASTDDS_BUILTIN_TRANSPORTS=UDPv4 ROS_DOMAIN_ID={DOMAIN}
  exec timeout 90 python3 tests/ros/play_peer.py --bag '{d}/out.mcap' --ready '{d}/ready' --idle 3
) >'{d}/peer.out' 2>'{d}/peer.err' &
PP=$!
for _ in $(seq 300); do [ -e '{d}/ready' ] && break; sleep 0.1; done
env -u RUST_LOG SHATTER_CACHE_DIR='{cache}' ROS_DOMAIN_ID={DOMAIN} '{bin}' replay '{input}' \
  --scene tests/data/tile_on_floor.urdf --out '{d}/out.mcap' --rate {RATE} --localhost --delay 2 --json \
  >'{d}/replay.out' 2>'{d}/replay.err'
echo "replay_rc=$?" >'{d}/rc'
wait $PP
echo "peer_rc=$?" >>'{d}/rc'
"#,
        repo = repo.display(),
        bin = env!("CARGO_BIN_EXE_shatter"),
        cache = crate::common::test_cache_dir().display(),
        d = d.display(),
        input = input.display(),
    );
    let status = in_netns("play", &script, Duration::from_secs(150));
    let logs = format!(
        "--- rc\n{}--- peer.out\n{}--- peer.err (tail)\n{}--- replay.out\n{}--- replay.err (tail)\n{}",
        read(&d.join("rc")),
        read(&d.join("peer.out")),
        tail(&read(&d.join("peer.err"))),
        read(&d.join("replay.out")),
        tail(&read(&d.join("replay.err")))
    );
    let status = status.unwrap_or_else(|| panic!("timed out\n{logs}"));
    assert!(status.success(), "netns run failed: {status}\n{logs}");
    let rc = read(&d.join("rc"));
    assert!(rc.contains("replay_rc=0") && rc.contains("peer_rc=0"), "exit codes: {rc}\n{logs}");
    let peer = read(&d.join("peer.out"));
    let line =
        peer.lines().find_map(|l| l.strip_prefix("RESULT ")).unwrap_or_else(|| panic!("no RESULT\n{logs}"));
    let r: Value = serde_json::from_str(line).expect("peer JSON");
    let rep: Value = serde_json::from_str(read(&d.join("replay.out")).trim()).expect("replay --json");
    let p = &rep["published"];
    assert_eq!(p["stopped_by"], "end", "{p}");
    assert_eq!(p["publish_errors"], 0, "{p}");
    // Nothing of the inputs went out (a node listening would act on them).
    assert!(p["published"].get("/impacts").is_none() && p["skipped"]["/impacts"] == 1, "{p}");
    // Every message of every topic arrived, in order, byte for byte as in the bag.
    for t in ["/clock", "/fragments", "/fracture_events", "/tf", "/markers"] {
        let n = r["bag_counts"][t].as_u64().unwrap();
        assert!(n > 0, "no {t} in the bag\n{r}");
        assert_eq!(p["published"][t].as_u64(), Some(n), "{t}: published\n{p}");
        assert_eq!(r["counts"][t].as_u64(), Some(n), "{t}: received\n{r}\n{logs}");
        assert_eq!(r["identical"][t].as_u64(), Some(n), "{t}: payloads differ\n{r}");
    }
    assert!(r["fragments_last_n"].as_u64() >= Some(2), "the tile did not break\n{r}");
    // Paced at the rate: the wall time between the first and the last
    // /clock is the bag's span over RATE (within 15 %, a loaded machine).
    let clock = r["clock"].as_array().unwrap();
    let (a0, s0) = (clock[0][0].as_f64().unwrap(), clock[0][1].as_f64().unwrap());
    let last = clock.last().unwrap();
    let (a1, s1) = (last[0].as_f64().unwrap(), last[1].as_f64().unwrap());
    assert!(s1 - s0 > 1.0, "bag span {} s\n{r}", s1 - s0);
    let ratio = (a1 - a0) * RATE / (s1 - s0);
    assert!((0.85..1.15).contains(&ratio), "wall/bag x rate = {ratio}\n{r}");
    // ... and every sample near its own time: arrival minus schedule
    // spreads over less than 0.5 s of the 2 s played (a burst at the end or
    // a stall would show as a second or more).
    let offs: Vec<f64> =
        clock.iter().map(|c| c[0].as_f64().unwrap() - a0 - (c[1].as_f64().unwrap() - s0) / RATE).collect();
    let (lo, hi) = offs.iter().fold((f64::MAX, f64::MIN), |(l, h), &o| (l.min(o), h.max(o)));
    assert!(hi - lo < 0.5, "arrivals off their schedule by {lo}..{hi} s\n{p}");
}

#[test]
fn node_answers_every_push_with_a_fragment_array_over_dds() {
    if !is_root() {
        eprintln!("SKIPPED: needs root (ip netns for a loopback-only namespace)");
        return;
    }
    // 100 gentle pushes on the box (taken rigidly, nothing breaks), one
    // every 0.1 s: each is answered by a FragmentArray from the step that
    // applied it (the periodic ones are 10 s apart here, so the first one
    // after a push is its answer).
    // The latencies are printed (BENCHMARKS.md, "impact latency"); speed is
    // not asserted here.
    let (r, report, logs) = node_with_peer(
        "latency",
        "--localhost --ros-args -p fragments_period:=10.0",
        "python3 tests/ros/latency_peer.py --object box --count 100 --interval 0.1 --timeout 60",
    );
    assert_eq!(r["matched"], true, "{logs}");
    assert_eq!(r["answered"], r["sent"], "pushes without an answer\n{r}\n{logs}");
    let st = &report["stats"];
    assert_eq!(st["impacts_applied"].as_u64(), Some(100), "{report}");
    assert_eq!(st["fractures"].as_u64(), Some(0), "a push broke something: {report}");
    let lat = &report["impact_latency"];
    assert_eq!(lat["count"].as_u64(), Some(100), "{report}");
    eprintln!(
        "pushes: rclpy publish to FragmentArray: median {:.2} ms, p99 {:.2} ms, max {:.2} ms; \
         node (received to dispatched): median {} ms, p99 {} ms, max {} ms",
        r["p50_ms"].as_f64().unwrap_or(f64::NAN),
        r["p99_ms"].as_f64().unwrap_or(f64::NAN),
        r["max_ms"].as_f64().unwrap_or(f64::NAN),
        lat["p50_ms"],
        lat["p99_ms"],
        lat["max_ms"]
    );
}
