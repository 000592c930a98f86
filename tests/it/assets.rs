//! The committed procedural meshes are exactly what the generator makes.

use shatter::app::assets;

#[test]
fn committed_assets_match_the_generator() {
    for (name, mesh, what) in assets::all() {
        let path = shatter::app::source_dir().join("scene/meshes").join(name);
        let on_disk = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(
            on_disk == assets::text(name, &mesh, what),
            "{name} differs from `shatter assets` output: regenerate it"
        );
    }
}

#[test]
fn bundled_scene_loads_with_four_breakables() {
    let cfg = shatter::config::Config::builtin();
    let scene = shatter::scene::load(&shatter::app::default_scene(), &cfg).unwrap();
    let names: Vec<&str> = scene.breakables().map(|l| l.name.as_str()).collect();
    assert_eq!(names, ["vase", "glass", "tile", "box"]);
    let mats: Vec<&str> =
        scene.breakables().map(|l| l.breakable.as_ref().unwrap().material.as_str()).collect();
    assert_eq!(mats, ["porcelain", "soda_lime_glass", "ceramic_tile", "abs_plastic"]);
    for l in scene.breakables() {
        let p = shatter::mesh::prepare(&l.name, &l.mesh, &cfg.mesh).unwrap();
        assert_eq!(p.report.self_intersecting_pairs, 0, "{}", l.name);
        assert_eq!(p.report.non_manifold_edges, 0, "{}", l.name);
        assert_eq!(p.report.components, 1, "{}", l.name);
        // Everything stands on the table top at z = 0.75 m.
        let z = l.world_pose.translation.vector.z;
        assert!((z - 0.75).abs() < 1e-12, "{}: {z}", l.name);
        assert!(p.report.bbox_min[2] >= -1e-12, "{} dips below its base", l.name);
    }
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
}
