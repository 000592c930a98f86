//! The bad-input corpus: each file gives exit code 2 and a one-line error
//! naming the culprit; never a panic, never a file written.

use crate::common::{data, run, shatter};

fn check(file: &str, culprit: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let mut c = shatter();
    c.current_dir(dir.path()).arg("inspect").arg(data(&format!("bad/{file}")));
    let (code, out, err) = run(c);
    assert_eq!(code, 2, "{file}: exit {code}\nstdout: {out}\nstderr: {err}");
    assert!(!err.contains("panicked"), "{file}: {err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "{file}: not one line: {err}");
    assert!(lines[0].starts_with("error: "), "{file}: {err}");
    for c in culprit {
        assert!(lines[0].contains(c), "{file}: '{c}' not named in: {err}");
    }
    assert!(out.is_empty(), "{file}: printed a report: {out}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "{file}: wrote a file");
}

#[test]
fn missing_mesh_file() {
    check("missing_mesh.urdf", &["missing_mesh.urdf:4", "link 'cup'", "no_such_cup.stl"]);
}

#[test]
fn unresolvable_package() {
    check("unresolvable_package.urdf", &["link 'base'", "no_such_package_xyz", "--package"]);
}

#[test]
fn truncated_xml() {
    check("truncated.urdf", &["truncated.urdf:8:", "malformed XML"]);
}

#[test]
fn unknown_geometry() {
    check("unknown_geometry.urdf", &["unknown_geometry.urdf:4", "cone_link", "<cone>"]);
}

#[test]
fn bad_scales() {
    for (f, v) in [("nan", "nan 1 1"), ("inf", "1 inf 1"), ("negative", "1 -1 1"), ("zero", "1 1 0")] {
        check(&format!("{f}_scale.urdf"), &["scaled_link", v, ":4"]);
    }
}

#[test]
fn empty_mesh() {
    check("empty_mesh.urdf", &["link 'ghost'", "empty.obj", "empty"]);
    check("empty.obj", &["empty.obj", "empty"]);
}

#[test]
fn only_degenerate_triangles() {
    check("degenerate_only.urdf", &["link 'sliver'", "3 degenerate"]);
    check("degenerate.obj", &["degenerate", "3 degenerate"]);
}

#[test]
fn non_utf8_bytes_in_a_path() {
    check("non_utf8_path.urdf", &["non_utf8_path.urdf:4", "UTF-8"]);
}

#[test]
fn joint_cycle() {
    check("joint_cycle.urdf", &["joint cycle", "a -> b", "c"]);
}

#[test]
fn two_parents() {
    check("two_parents.urdf", &["'tool' has two parents", "base_tool", "arm_tool"]);
}

#[test]
fn huge_stl_header_with_short_body() {
    check("huge_header.urdf", &["link 'liar'", "huge_header.stl", "42949672 triangles"]);
    check("huge_header.stl", &["huge_header.stl", "truncated binary STL"]);
}

#[test]
fn bad_config_names_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("bad.yaml");
    std::fs::write(&cfg, "default_material: porcelain\nmesh:\n  weld_tolerence: 1e-6\n").unwrap();
    let mut c = shatter();
    c.arg("--config").arg(&cfg).arg("inspect").arg(data("cow.obj"));
    let (code, _, err) = run(c);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("bad.yaml") && err.contains("weld_tolerence") && err.contains("line 3"), "{err}");

    std::fs::write(&cfg, "links: {vase: {material: cheese}}\n").unwrap();
    let mut c = shatter();
    c.arg("--config").arg(&cfg).arg("inspect").arg(data("cow.obj"));
    let (code, _, err) = run(c);
    assert_eq!(code, 2);
    assert!(err.contains("cheese") && err.contains("porcelain"), "{err}");
}

#[test]
fn unknown_scene_type_and_missing_file() {
    let mut c = shatter();
    c.arg("inspect").arg(data("bad/README.md"));
    let (code, _, err) = run(c);
    assert_eq!(code, 2);
    assert!(err.contains("README.md") && err.contains("not a scene"), "{err}");
    let mut c = shatter();
    c.arg("inspect").arg("/nonexistent/robot.urdf");
    let (code, _, err) = run(c);
    assert_eq!(code, 2);
    assert!(err.contains("/nonexistent/robot.urdf"), "{err}");
}
