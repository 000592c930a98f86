//! URDF scenes: package resolution without ROS, world poses, visuals,
//! breakable settings.

use std::path::{Path, PathBuf};

use serde_json::Value;
use shatter::{config::Config, scene};

use crate::common::{binary_stl, data, run, shatter, tetra};

const HALF_PI: &str = "1.5707963267948966";

/// A fake ament prefix holding package `my_desc` with two meshes.
fn ament_prefix(root: &Path) -> PathBuf {
    let prefix = root.join("install");
    let idx = prefix.join("share/ament_index/resource_index/packages");
    std::fs::create_dir_all(&idx).unwrap();
    std::fs::write(idx.join("my_desc"), "").unwrap();
    let meshes = prefix.join("share/my_desc/meshes");
    std::fs::create_dir_all(&meshes).unwrap();
    std::fs::write(meshes.join("part.stl"), binary_stl(&tetra())).unwrap();
    std::fs::copy(data("tetra.dae"), meshes.join("tetra.dae")).unwrap();
    prefix
}

fn arm_urdf() -> String {
    format!(
        r#"<?xml version="1.0"?>
<robot name="arm">
  <material name="blue"><color rgba="0 0 1 1"/></material>
  <link name="base">
    <visual><geometry><box size="0.2 0.2 0.1"/></geometry><material name="blue"/></visual>
    <visual><origin xyz="0 0 0.3"/><geometry><cylinder radius="0.05" length="0.4"/></geometry></visual>
  </link>
  <link name="arm">
    <visual><geometry><mesh filename="package://my_desc/meshes/part.stl" scale="2 2 2"/></geometry></visual>
  </link>
  <link name="tool">
    <visual><geometry><mesh filename="package://my_desc/meshes/tetra.dae"/></geometry></visual>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="arm"/>
    <origin xyz="1 0 0" rpy="0 0 {HALF_PI}"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <joint name="j2" type="fixed">
    <parent link="arm"/><child link="tool"/>
    <origin xyz="0 2 0" rpy="{HALF_PI} 0 0"/>
  </joint>
  <gazebo reference="tool"><shatter material="soda-lime glass" thickness="0.003"/></gazebo>
</robot>
"#
    )
}

fn link<'a>(j: &'a Value, name: &str) -> &'a Value {
    j["links"].as_array().unwrap().iter().find(|l| l["name"] == name).unwrap()
}

fn vec_of(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

fn close(a: &[f64], b: &[f64], tol: f64) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() <= tol, "{a:?} vs {b:?}");
    }
}

#[test]
fn package_uris_via_ament_prefix_path_and_world_poses() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = ament_prefix(dir.path());
    let urdf = dir.path().join("robot/arm.urdf");
    std::fs::create_dir_all(urdf.parent().unwrap()).unwrap();
    std::fs::write(&urdf, arm_urdf()).unwrap();
    let mut c = shatter();
    c.env("AMENT_PREFIX_PATH", format!("/nonexistent:{}", prefix.display()))
        .args(["inspect", "--json"])
        .arg(&urdf);
    let (code, out, err) = run(c);
    assert_eq!(code, 0, "{err}");
    let j: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(j["scene"], "arm");
    assert_eq!(j["kind"], "urdf");

    let arm = link(&j, "arm");
    assert_eq!(
        arm["visuals"][0]["geometry"]["path"].as_str().unwrap(),
        prefix.join("share/my_desc/meshes/part.stl").to_str().unwrap()
    );
    assert_eq!(arm["parent"], "base");
    assert_eq!(arm["joint"], "j1");
    // Hand-computed: T(1,0,0) Rz(pi/2).
    close(&vec_of(&arm["pose"]["xyz"]), &[1.0, 0.0, 0.0], 1e-12);
    let s = std::f64::consts::FRAC_1_SQRT_2;
    close(&vec_of(&arm["pose"]["quaternion"]), &[0.0, 0.0, s, s], 1e-12);

    // T(1,0,0) Rz(pi/2) T(0,2,0) Rx(pi/2) = translation (-1, 0, 0), q = (1/2)(1, 1, 1, 1).
    let tool = link(&j, "tool");
    close(&vec_of(&tool["pose"]["xyz"]), &[-1.0, 0.0, 0.0], 1e-12);
    close(&vec_of(&tool["pose"]["quaternion"]), &[0.5, 0.5, 0.5, 0.5], 1e-12);
    assert_eq!(
        tool["visuals"][0]["geometry"]["path"].as_str().unwrap(),
        prefix.join("share/my_desc/meshes/tetra.dae").to_str().unwrap()
    );
    // Breakable from the <gazebo reference> tag, material name normalised.
    assert_eq!(tool["breakable"]["material"], "soda_lime_glass");
    assert_eq!(tool["breakable"]["thickness"], 0.003);
    assert_eq!(tool["breakable"]["source"], "urdf_tag");
    assert_eq!(tool["mesh"]["report"]["triangles"], 4);
    assert!(tool["mesh"]["report"]["closed"].as_bool().unwrap());
    // The DAE's own material colour is kept.
    let col = vec_of(&tool["visuals"][0]["color"]);
    close(&col, &[0.8, 0.1, 0.1, 1.0], 1e-6);

    let base = link(&j, "base");
    assert!(base["breakable"].is_null());
    assert_eq!(base["visuals"].as_array().unwrap().len(), 2);
    close(&vec_of(&base["visuals"][0]["color"]), &[0.0, 0.0, 1.0, 1.0], 0.0);
    close(&vec_of(&base["visuals"][1]["origin"]["xyz"]), &[0.0, 0.0, 0.3], 0.0);
}

#[test]
fn library_load_merges_visuals_in_the_link_frame() {
    let dir = tempfile::tempdir().unwrap();
    let pkg = dir.path().join("my_desc");
    std::fs::create_dir_all(pkg.join("meshes")).unwrap();
    std::fs::write(pkg.join("meshes/part.stl"), binary_stl(&tetra())).unwrap();
    std::fs::copy(data("tetra.dae"), pkg.join("meshes/tetra.dae")).unwrap();
    let urdf = dir.path().join("arm.urdf");
    std::fs::write(&urdf, arm_urdf()).unwrap();
    // Explicit package map (config), no environment.
    let mut cfg = Config::builtin();
    cfg.packages.insert("my_desc".into(), pkg.clone());
    cfg.world_pose.xyz = [0.0, 0.0, 0.5];
    let s = scene::load(&urdf, &cfg).unwrap();
    let base = s.link("base").unwrap();
    let bb = base.mesh.aabb();
    // Box 0.2 x 0.2 x 0.1 at the origin plus a cylinder r 0.05, length 0.4 at z = 0.3.
    close(&bb.min, &[-0.1, -0.1, -0.05], 1e-12);
    close(&bb.max, &[0.1, 0.1, 0.5], 1e-12);
    assert!((base.world_pose.translation.vector.z - 0.5).abs() < 1e-15);
    let arm = s.link("arm").unwrap();
    close(&arm.mesh.aabb().max, &[2.0, 2.0, 2.0], 0.0); // scale 2
    let tool = s.link("tool").unwrap();
    let t = tool.world_pose.translation.vector;
    close(&[t.x, t.y, t.z], &[-1.0, 0.0, 0.5], 1e-12);
}

#[test]
fn ros_package_path_one_level_down_and_file_uris() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("ws/src");
    let pkg = src.join("group/my_desc");
    std::fs::create_dir_all(pkg.join("meshes")).unwrap();
    std::fs::write(pkg.join("package.xml"), "<package format=\"3\"><name>my_desc</name></package>").unwrap();
    std::fs::write(pkg.join("meshes/part.stl"), binary_stl(&tetra())).unwrap();
    let abs = pkg.join("meshes/part.stl");
    let urdf = dir.path().join("r.urdf");
    std::fs::write(
        &urdf,
        format!(
            r#"<robot name="r">
  <link name="a"><visual><geometry><mesh filename="package://my_desc/meshes/part.stl"/></geometry></visual></link>
  <link name="b"><visual><geometry><mesh filename="file://{}"/></geometry></visual></link>
  <link name="c"><visual><geometry><mesh filename="ws/src/group/my_desc/meshes/part.stl"/></geometry></visual></link>
  <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
  <joint name="ac" type="fixed"><parent link="a"/><child link="c"/></joint>
</robot>"#,
            abs.display()
        ),
    )
    .unwrap();
    let mut c = shatter();
    c.env("ROS_PACKAGE_PATH", &src).args(["inspect", "--json"]).arg(&urdf);
    let (code, out, err) = run(c);
    assert_eq!(code, 0, "{err}");
    let j: Value = serde_json::from_str(&out).unwrap();
    for l in ["a", "b", "c"] {
        let p = PathBuf::from(link(&j, l)["visuals"][0]["geometry"]["path"].as_str().unwrap());
        assert_eq!(p.canonicalize().unwrap(), abs.canonicalize().unwrap(), "link {l}");
    }
    // The same URDF with --package instead of ROS_PACKAGE_PATH.
    let mut c = shatter();
    c.arg("--package").arg(format!("my_desc={}", pkg.display())).args(["inspect", "--json"]).arg(&urdf);
    let (code, _, err) = run(c);
    assert_eq!(code, 0, "{err}");
}

#[test]
fn primitives_only_urdf_with_config_breakables() {
    let dir = tempfile::tempdir().unwrap();
    let urdf = dir.path().join("p.urdf");
    std::fs::write(
        &urdf,
        r#"<robot name="p">
  <link name="plate_1"><visual><geometry><box size="0.2 0.2 0.01"/></geometry></visual></link>
  <link name="plate_2"><visual><geometry><sphere radius="0.1"/></geometry></visual></link>
  <link name="pill"><visual><geometry><capsule radius="0.02" length="0.1"/></geometry></visual>
    <shatter material="acrylic"/></link>
  <joint name="j1" type="fixed"><parent link="plate_1"/><child link="plate_2"/><origin xyz="0 0 1"/></joint>
  <joint name="j2" type="fixed"><parent link="plate_1"/><child link="pill"/></joint>
</robot>"#,
    )
    .unwrap();
    let cfg_file = dir.path().join("c.yaml");
    std::fs::write(
        &cfg_file,
        "links:\n  'plate_*': {material: ceramic_tile, thickness: 0.002}\n  pill: {thickness: 0.001}\n",
    )
    .unwrap();
    let cfg = Config::load(&cfg_file).unwrap();
    let s = scene::load(&urdf, &cfg).unwrap();
    for n in ["plate_1", "plate_2"] {
        let b = s.link(n).unwrap().breakable.as_ref().unwrap();
        assert_eq!((b.material.as_str(), b.thickness), ("ceramic_tile", 0.002));
    }
    // Config thickness, URDF tag material.
    let b = s.link("pill").unwrap().breakable.as_ref().unwrap();
    assert_eq!((b.material.as_str(), b.thickness), ("acrylic", 0.001));
    for l in &s.links {
        let p = shatter::mesh::prepare(&l.name, &l.mesh, &cfg.mesh).unwrap();
        assert!(p.report.closed && p.report.self_intersecting_pairs == 0, "{}", l.name);
    }
}

#[test]
fn skip_missing_warns_and_keeps_going() {
    let mut c = shatter();
    c.args(["--skip-missing", "inspect", "--json"]).arg(data("bad/missing_mesh.urdf"));
    let (code, out, err) = run(c);
    assert_eq!(code, 0, "{err}");
    let j: Value = serde_json::from_str(&out).unwrap();
    assert!(j["warnings"][0].as_str().unwrap().contains("skipped link 'cup'"));
    assert!(err.contains("skipped link 'cup'"));
}

#[cfg(unix)]
#[test]
fn non_utf8_os_path_is_fine() {
    use std::os::unix::ffi::OsStrExt;
    let dir = tempfile::tempdir().unwrap();
    let name = std::ffi::OsStr::from_bytes(b"caf\xe9.stl");
    let p = dir.path().join(name);
    std::fs::write(&p, binary_stl(&tetra())).unwrap();
    let mut c = shatter();
    c.args(["inspect", "--json"]).arg(&p);
    let (code, out, err) = run(c);
    assert_eq!(code, 0, "{err}");
    let j: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(j["links"][0]["mesh"]["report"]["triangles"], 4);
}

#[test]
fn third_party_style_description_package() {
    // ros2_control, transmissions, gazebo plugins, mimic joints, DAE + binary
    // and ASCII STL; resolved through the package.xml above the URDF.
    let urdf = data("acme_arm_description/urdf/acme_arm.urdf");
    let mut cfg = Config::builtin();
    cfg.links.insert("upper_arm_link".into(), Default::default());
    let s = scene::load(&urdf, &cfg).unwrap();
    assert_eq!(s.links.len(), 6);
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    let pkg = data("acme_arm_description");
    let arm = s.link("upper_arm_link").unwrap();
    match &arm.visuals[0].geometry {
        scene::Geometry::Mesh { path, .. } => assert_eq!(path, &pkg.join("meshes/visual/upper_arm.stl")),
        g => panic!("{g:?}"),
    }
    assert_eq!(arm.breakable.as_ref().unwrap().material, "porcelain");
    let t = arm.world_pose.translation.vector;
    close(&[t.x, t.y, t.z], &[0.0, 0.0, 0.2519], 1e-12);
    let finger = s.link("finger_link").unwrap();
    assert_eq!(finger.mesh.triangles.len(), 4, "ASCII STL");
    // Finger: T(0,0,0.2519) T(0,0,0.4) Ry(pi/2): its x axis points down.
    let x = finger.world_pose.rotation * nalgebra::Vector3::x();
    close(&[x.x, x.y, x.z], &[0.0, 0.0, -1.0], 1e-12);
    assert_eq!(arm.visuals[0].color, Some([1.0, 0.42, 0.04, 1.0]));
    let p = shatter::mesh::prepare("upper_arm_link", &arm.mesh, &cfg.mesh).unwrap();
    assert!(p.report.closed);
    assert!((p.report.volume - 0.1 * 0.1 * 0.4 / 6.0).abs() < 1e-9);
}
