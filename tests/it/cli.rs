//! The command line: subcommands run, exit codes, JSON field names.

use serde_json::Value;

use crate::common::{data, run, shatter};

#[test]
fn demo_runs_on_the_bundled_scene() {
    let dir = tempfile::tempdir().unwrap();
    let mut c = shatter();
    c.arg("demo").arg("--out").arg(dir.path().join("out"));
    let (code, out, err) = run(c);
    assert_eq!(code, 0, "{err}");
    for name in ["vase", "glass", "tile", "box"] {
        assert!(out.contains(name), "{out}");
    }
    let j: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("out/scene.json")).unwrap()).unwrap();
    assert_eq!(j["scene"], "shatter_demo");
    // The scripted experiment: the push must not break the box; every
    // broken object's fragment bodies carry its mass exactly (the springs'
    // masses are the intact body's, less the debris budget's reported removals).
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("out/summary.json")).unwrap()).unwrap();
    let objs = s["objects"].as_array().unwrap();
    assert_eq!(objs.len(), 4);
    let by = |n: &str| objs.iter().find(|o| o["object"] == n).unwrap().clone();
    assert_ne!(by("box")["state"], "broken", "a gentle push broke the box");
    assert_eq!(by("box")["decisive_hit"]["rigid"], true, "the push built springs: {}", by("box"));
    assert_eq!(by("box")["rigid_impacts"], 1, "{}", by("box"));
    let mut broken = 0;
    for o in objs {
        assert!(o["cause"].is_string() && o["stage_times"].is_object(), "{o}");
        if o["state"] == "broken" {
            broken += 1;
            assert_eq!(o["broke"], true);
            let (m, fm, rm) = (
                o["mass"].as_f64().unwrap(),
                o["fragment_mass"].as_f64().unwrap(),
                o["removed_mass"].as_f64().unwrap(),
            );
            assert!(o["fragments"].as_u64().unwrap() > 1);
            assert!((fm + rm - m).abs() < 1e-9 * m, "{}: {fm} + {rm} kg vs {m} kg", o["object"]);
            assert!(o["decisive_hit"]["broke"] == true, "{o}");
        }
    }
    assert!(broken >= 1, "nothing broke: {s}");
    assert!(s["run"]["sim_time"].as_f64().unwrap() >= 1.0, "{}", s["run"]);
    // The bag: what the node would have published, and the inputs.
    let b = shatter::bag::read_bag(&dir.path().join("out/demo.mcap"), &Default::default()).unwrap();
    let topics: Vec<&str> = b.topics.iter().map(|t| t.topic.as_str()).collect();
    for t in [
        "/fragments",
        "/fracture_events",
        "/tf",
        "/tf_static",
        "/markers",
        "/clock",
        "/projectiles",
        "/impacts",
    ] {
        assert!(topics.contains(&t), "no {t} in demo.mcap: {topics:?}");
    }
    assert!(out.contains("demo.mcap"), "{out}");
    // The pictures: before, after (1280 x 720) and the timeline plot.
    for name in ["before.png", "after.png", "timeline.png"] {
        let p = dir.path().join("out").join(name);
        let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&p).unwrap()));
        let info = dec.read_info().unwrap().info().clone();
        assert!(info.width >= 640 && info.height >= 360, "{name}: {} x {}", info.width, info.height);
        assert!(out.contains(name), "{out}");
    }
    let (before, after) = (
        std::fs::read(dir.path().join("out/before.png")).unwrap(),
        std::fs::read(dir.path().join("out/after.png")).unwrap(),
    );
    assert_ne!(before, after, "the after picture shows no change");
}

#[test]
fn inspect_json_field_names_are_stable() {
    let mut c = shatter();
    c.args(["inspect", "--json"]).arg(data("spot.obj"));
    let (code, out, err) = run(c);
    assert_eq!(code, 0, "{err}");
    let j: Value = serde_json::from_str(&out).unwrap();
    for k in ["scene", "kind", "source", "warnings", "links"] {
        assert!(j.get(k).is_some(), "missing {k}");
    }
    let l = &j["links"][0];
    for k in ["name", "parent", "joint", "pose", "visuals", "raw_triangles", "breakable", "mesh"] {
        assert!(l.get(k).is_some(), "missing links[].{k}");
    }
    let r = &l["mesh"]["report"];
    for k in [
        "vertices",
        "triangles",
        "components",
        "boundary_edges",
        "boundary_loops",
        "non_manifold_edges",
        "non_manifold_vertices",
        "self_intersecting_pairs",
        "closed",
        "volume",
        "area",
        "bbox_min",
        "bbox_max",
        "diagonal",
        "shortest_edge",
        "longest_edge",
    ] {
        assert!(r.get(k).is_some(), "missing report.{k}");
    }
    assert_eq!(l["breakable"]["material"], "porcelain");
    assert_eq!(l["breakable"]["thickness"], 0.004);
}

#[test]
fn inspect_text_and_bench_run() {
    let mut c = shatter();
    c.arg("inspect").arg(data("cow.obj"));
    let (code, out, _) = run(c);
    assert_eq!(code, 0);
    assert!(out.contains("self-intersecting triangle pairs: 81"), "{out}");
    let mut c = shatter();
    c.args(["bench", "load", "--runs", "1", "--json"]).arg(data("cow.obj"));
    let (code, out, err) = run(c);
    assert_eq!(code, 0, "{err}");
    let j: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(j["input_triangles"], 5804);
}

#[test]
fn bench_resolution_measures_each_edge_count_and_names_bad_objects() {
    let mut c = shatter();
    c.args(["bench", "resolution", "--objects", "box", "--edges", "10,14", "--time", "2e-4", "--json"]);
    let (code, out, err) = run(c);
    assert_eq!(code, 0, "{err}");
    let rows: Vec<Value> = serde_json::from_str(&out).unwrap();
    assert_eq!(rows.len(), 2, "{out}");
    for (r, n) in rows.iter().zip([10.0, 14.0]) {
        assert_eq!(
            (r["object"].as_str(), r["edges"].as_f64(), r["default"].as_bool()),
            (Some("box"), Some(n), Some(false))
        );
        let j = r["crack_impulse"].as_f64().unwrap();
        assert!(j > 0.0 && j.is_finite(), "{r}");
        assert!(r["vertices"].as_u64().unwrap() > 8 && r["critical_dt"].as_f64().unwrap() > 0.0, "{r}");
    }
    // More edges, a finer mesh; the finest row is the reference.
    assert!(rows[1]["vertices"].as_u64() > rows[0]["vertices"].as_u64(), "{out}");
    assert!(rows[1]["change_pct"].as_f64().unwrap().abs() < 1e-12, "{out}");
    let mut c = shatter();
    c.args(["bench", "resolution", "--objects", "box,teapot"]);
    let (code, _, err) = run(c);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("'teapot' is not a breakable object of the bundled scene"), "{err}");
}

#[test]
fn bench_soft_runs_shatter_and_rapier_on_the_same_objects() {
    // A short window (20 ms): every row has its reference, both systems
    // ran on both objects, the kick moved something and nothing broke the
    // numbers.
    let mut c = shatter();
    c.args(["bench", "soft", "--time", "0.02", "--json"]);
    let (code, out, err) = run(c);
    assert_eq!(code, 0, "{err}");
    let rows: Vec<Value> = serde_json::from_str(&out).unwrap();
    assert_eq!(rows.len(), 10, "{out}");
    for object in ["cow", "wall"] {
        let of: Vec<&Value> =
            rows.iter().filter(|r| r["object"].as_str().is_some_and(|o| o.starts_with(object))).collect();
        let systems: Vec<&str> = of.iter().filter_map(|r| r["system"].as_str()).collect();
        for s in ["shatter", "rapier surface", "rapier volume"] {
            assert!(systems.contains(&s), "{object}: no {s} in {systems:?}");
        }
        for r in of {
            assert!(r["fragments"].as_u64() >= Some(1) && r["ref_fragments"].as_u64() >= Some(1), "{r}");
            let d = r["max_displacement"].as_f64().unwrap();
            assert!(d > 0.0 && d.is_finite() && r["rate"].as_f64().unwrap() > 0.0, "{r}");
            assert!(r["mass"].as_f64().unwrap() > 0.0, "{r}");
        }
    }
    let mut c = shatter();
    c.args(["bench", "soft", "--substeps", "0"]);
    let (code, _, err) = run(c);
    assert_eq!(code, 2, "{err}");
}

#[test]
fn usage_errors_exit_2() {
    let (code, _, _) = run({
        let mut c = shatter();
        c.arg("no-such-command");
        c
    });
    assert_eq!(code, 2);
}

#[test]
fn launch_scripts_start_the_node_and_compile() {
    let repo = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    // run_node.sh passes its arguments through to `shatter node`.
    let out = std::process::Command::new(repo.join("launch_scripts/run_node.sh"))
        .arg("--help")
        .output()
        .expect("run launch_scripts/run_node.sh");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("--ros-args") && text.contains("--record"), "{text}");
    // The launch file is valid Python (no ROS 2 `launch` wheel to run it with).
    let st = std::process::Command::new("python3")
        .args(["-m", "py_compile"])
        .arg(repo.join("launch_scripts/shatter.launch.py"))
        .status()
        .expect("python3");
    assert!(st.success());
}
