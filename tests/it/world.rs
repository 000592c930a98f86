//! The scene-level hand-over between the rigid stage and the fracture
//! stage, on the bundled scene.

use shatter::{
    app::default_scene,
    config::Config,
    geom::{P3, V3},
    rigid::ColliderKind,
    world::{State, World, WorldParams},
};

fn bundled() -> World {
    let cfg = Config::builtin();
    let scene = shatter::scene::load(&default_scene(), &cfg).unwrap();
    World::from_scene(&scene, &cfg, &WorldParams::default()).unwrap()
}

#[test]
fn objects_rest_on_the_table_without_being_simulated() {
    let mut w = bundled();
    assert_eq!(w.objects.len(), 4, "vase, glass, tile, box");
    for o in &w.objects {
        assert!(o.mass > 0.0, "{} has no mass", o.name);
    }
    for _ in 0..240 {
        let s = w.step().unwrap();
        assert!(s.hits.is_empty(), "resting objects were hit at {} s: {:?}", s.time, s.hits);
    }
    for o in &w.objects {
        assert_eq!(o.state, State::Intact, "{}", o.name);
        let p = w.rigid.pose(o.body.unwrap()).unwrap();
        assert!(p.translation.vector.norm() < 0.01, "{} moved by {:?}", o.name, p.translation.vector);
    }
}

#[test]
fn a_vase_thrown_onto_the_table_breaks_and_its_fragments_keep_the_mass() {
    let mut w = bundled();
    let vase = w.find("vase").unwrap();
    let body = w.objects[vase].body.unwrap();
    // Throw it down onto the table at 12 m/s (8 m/s cracks it 1,500 times without
    // separating a piece within the 2 ms window, depending on the tessellation).
    w.rigid.set_velocity(body, V3::new(0.0, 0.0, -12.0), V3::zeros());
    let mut broke = false;
    for _ in 0..60 {
        let s = w.step().unwrap();
        if s.hits.iter().any(|(i, h)| *i == vase && h.broke) {
            broke = true;
            break;
        }
    }
    let o = &w.objects[vase];
    assert!(broke, "the vase did not break: {:?}", o.hits);
    assert_eq!(o.state, State::Broken);
    let hit = o.hits.last().unwrap();
    eprintln!("vase hit: {hit:?}");
    assert!(hit.contact && hit.against.as_deref() == Some("table"), "{hit:?}");
    assert!(hit.fragments > 1 && o.body.is_none());
    // Mass: fragments (as spring points) equal the object's spring mass; the
    // bodies hold it less what the debris budget removed (reported).
    let bodies: f64 = o.fragments.iter().map(|p| w.rigid.mass_properties(p.body).unwrap().0).sum();
    assert!(bodies > 0.0 && bodies <= hit.fragment_mass * 1.05 + 1e-12, "{bodies} vs {}", hit.fragment_mass);
    assert!(
        (hit.fragment_mass - o.mass).abs() < 0.1 * o.mass,
        "springs {} kg vs body {} kg",
        hit.fragment_mass,
        o.mass
    );
}

#[test]
fn a_light_tap_does_not_break_the_box() {
    let mut w = bundled();
    let b = w.find("box").unwrap();
    let body = w.objects[b].body.unwrap();
    let c = w.rigid.center_of_mass(body).unwrap();
    let hit = w.impact(b, c + V3::new(0.08, 0.0, 0.0), V3::new(-0.01, 0.0, 0.0)).unwrap().unwrap();
    assert!(!hit.broke, "{hit:?}");
    assert_eq!(w.objects[b].state, State::Survived);
    let (v, _) = w.rigid.velocity(body).unwrap();
    assert!(v.x < 0.0, "the tap must push the box: {v:?}");
    let _ = P3::origin();
}

/// A crack stays: a hit that cracks an object without breaking it leaves
/// the cracks for the next hit, which then breaks it more easily.
#[test]
fn cracks_stay_for_the_next_hit() {
    let mut w = bundled();
    let g = w.find("glass").unwrap();
    let c = w.rigid.center_of_mass(w.objects[g].body.unwrap()).unwrap();
    let p = c + V3::new(-0.035, 0.0, 0.02);
    // Find a blow that cracks it without breaking it.
    let mut j = 0.02;
    let first = loop {
        let mut probe = bundled();
        let h = probe.impact(g, p, V3::new(j, 0.0, 0.0)).unwrap().unwrap();
        if h.splits > 0 {
            break h;
        }
        j *= 1.5;
        assert!(j < 1.0, "no crack below 1 N*s");
    };
    if first.broke {
        return; // the first crack already broke it: nothing to compare here
    }
    let h1 = w.impact(g, p, V3::new(j, 0.0, 0.0)).unwrap().unwrap();
    assert_eq!((h1.broke, h1.splits), (first.broke, first.splits), "deterministic");
    assert!(w.objects[g].cracked.is_some(), "the cracked shell must be kept");
    let before = w.objects[g].cracked.as_ref().unwrap().0.fracture.stats.splits;
    let _h2 = w.impact(g, p, V3::new(j, 0.0, 0.0)).unwrap().unwrap();
    let o = &w.objects[g];
    let after = o.cracked.as_ref().map(|c| c.0.fracture.stats.splits).unwrap_or(usize::MAX);
    assert!(o.state == State::Broken || after > before, "the second blow found no crack to extend");
    let _ = P3::origin();
}

/// How deep the deepest vertex of fragment `f` lies inside the table top
/// (a box of `size`, m; `to_top` takes world coordinates to the box's
/// frame), m; 0 if none is inside.
fn depth_in_top(
    w: &World,
    f: &shatter::world::Piece,
    to_top: &nalgebra::Isometry3<f64>,
    size: [f64; 3],
) -> f64 {
    let placed = to_top * w.rigid.pose(f.body).unwrap() * f.frame;
    f.surface
        .positions
        .iter()
        .map(|v| placed * v)
        .filter(|q| q.x.abs() < size[0] / 2.0 && q.y.abs() < size[1] / 2.0)
        .map(|q| size[2] / 2.0 - q.z)
        .filter(|d| *d < size[2])
        .fold(0.0, f64::max)
}

/// Four blows onto the tile on the table (3 and 2 N*s at its centre, 2.5
/// and 3.5 N*s 3 cm to either side) with the rigid parameters `params`:
/// per hit, the fragment-steps over 240 rigid steps (1 s) with a vertex
/// more than 1 mm inside the table top, and the longest such run of one
/// fragment.
fn sinking(params: &WorldParams) -> Vec<(usize, u32)> {
    let cfg = Config::builtin();
    let scene = shatter::scene::load(&default_scene(), &cfg).unwrap();
    let table = scene.link("table").unwrap();
    let top = &table.visuals[0];
    let shatter::scene::Geometry::Box { size } = top.geometry else { panic!("the table top is a box") };
    let to_top = (table.world_pose * top.origin).inverse();
    let mut out = vec![];
    for (j, dx) in [(3.0, 0.0), (2.0, 0.0), (2.5, 0.03), (3.5, -0.03)] {
        let mut w = World::from_scene(&scene, &cfg, params).unwrap();
        for _ in 0..30 {
            w.step().unwrap();
        }
        let t = w.find("tile").unwrap();
        let c = w.rigid.center_of_mass(w.objects[t].body.unwrap()).unwrap();
        w.impact_spread(t, c + V3::new(dx, 0.0, 0.01), V3::new(0.0, 0.0, -j), 0.001, 0.008).unwrap();
        let (mut steps, mut longest) = (0, 0);
        let mut run = std::collections::BTreeMap::<u32, u32>::new();
        for _ in 0..240 {
            w.step().unwrap();
            for f in &w.objects[t].fragments {
                let depth = depth_in_top(&w, f, &to_top, size);
                let n = run.entry(f.id).or_default();
                *n = if depth > 1e-3 { *n + 1 } else { 0 };
                steps += usize::from(*n > 0);
                longest = longest.max(*n);
            }
        }
        out.push((steps, longest));
    }
    out
}

/// No tile fragment of four different blows lies with a vertex more than
/// 1 mm inside the table top for a quarter of a second, at the default
/// contact settings; with `SHATTER_SINKING_FIGURES` and `--nocapture`, the
/// figures for other contact recycling distances (rapier keeps a pair's
/// contact points while it drifted less than that: faster, and stale
/// points let pieces sink), without spin substeps, and at added mass 0.
#[test]
fn four_blows_onto_a_table_leave_no_fragment_sinking() {
    let default = sinking(&WorldParams::default());
    eprintln!("default ({} m): {default:?}", WorldParams::default().rigid.contact_recycle_distance);
    for (k, &(_, longest)) in default.iter().enumerate() {
        assert!(
            longest < 60,
            "blow {k}: a fragment lay more than 1 mm inside the table for {longest} steps: {default:?}"
        );
    }
    if std::env::var_os("SHATTER_SINKING_FIGURES").is_some() {
        for recycle in [0.0, 0.0005, 0.001, 0.005] {
            let mut p = WorldParams::default();
            p.rigid.contact_recycle_distance = recycle;
            eprintln!("recycle {recycle} m: {:?}", sinking(&p));
        }
        let mut p = WorldParams::default();
        p.rigid.max_spin_substeps = 1;
        eprintln!("no spin substeps: {:?}", sinking(&p));
        let mut p = WorldParams::default();
        p.setup.springs.added_mass = 0.0;
        eprintln!("added mass 0: {:?}", sinking(&p));
    }
}

/// A blow down onto the tile lying on the table: the table holds the shell
/// during the spring window (the static surfaces it rests on become
/// planes), so no fragment starts inside the table.
/// Without the planes the tile moved 8 mm into the table top in 2 ms and its
/// largest fragment rested with its centre of mass at z = 0.714 m.
#[test]
fn a_blow_onto_a_table_leaves_no_fragment_inside_it() {
    let mut w = bundled();
    for _ in 0..30 {
        w.step().unwrap();
    }
    let t = w.find("tile").unwrap();
    let body = w.objects[t].body.unwrap();
    let c = w.rigid.center_of_mass(body).unwrap();
    let (_, bottom) = {
        let o = &w.objects[t];
        let pose = w.rigid.pose(body).unwrap();
        let zs: Vec<f64> = o.mesh.positions.iter().map(|p| (pose * p).z).collect();
        (
            zs.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
            zs.iter().cloned().fold(f64::INFINITY, f64::min),
        )
    };
    let hit = w
        .impact_spread(t, c + V3::new(0.0, 0.0, 0.01), V3::new(0.0, 0.0, -3.0), 0.001, 0.008)
        .unwrap()
        .unwrap();
    eprintln!(
        "tile hit: {} fragments, {} splits, {} supports, window {} s",
        hit.fragments, hit.splits, hit.supports, hit.window_s
    );
    assert!(hit.supports >= 1, "the table must hold the tile: {hit:?}");
    assert!(hit.broke, "{hit:?}");
    let lowest = |w: &World| {
        w.objects[t]
            .fragments
            .iter()
            .filter_map(|f| w.rigid.center_of_mass(f.body))
            .map(|p| p.z)
            .fold(f64::INFINITY, f64::min)
    };
    // Every fragment's centre of mass is above the tile's bottom face, less
    // a millimetre (the table top is at most there).
    let z0 = lowest(&w);
    assert!(z0 > bottom - 1e-3, "a fragment starts at z = {z0} m, the tile's bottom was at {bottom} m");
    // And none gets into the table top afterwards (fragments flying off its
    // edge may fall past it). Its box, from the bundled URDF. A chip landing
    // fast may overlap it for a few steps before rapier pushes it out
    // (measured: a 3 cm chip landing at 2.1 m/s, spinning at 100 rad/s, had
    // its centre 2 mm inside for one step and was out 3 steps later); one
    // inside for 10 steps (42 ms), or past the middle of the top, is sinking.
    let scene = shatter::scene::load(&default_scene(), &Config::builtin()).unwrap();
    let table = scene.link("table").unwrap();
    let top = &table.visuals[0];
    let shatter::scene::Geometry::Box { size } = top.geometry else {
        panic!("the table top is a box: {top:?}")
    };
    let to_top = (table.world_pose * top.origin).inverse();
    // Nor does any lie with a corner more than 1 mm inside the top for a
    // quarter of a second (60 steps): rapier's soft contacts let a body
    // under load give way, and stale contact points let one sink (measured
    // at rapier's contact settings, 60 Hz and 5 mm recycling, with 0.2%
    // added mass: a 0.08 g crumb 1.8 mm deep for 215 steps; now 17 steps).
    let mut inside_for = std::collections::BTreeMap::<u32, u32>::new();
    let mut corner_for = std::collections::BTreeMap::<u32, u32>::new();
    for step in 1..=240 {
        w.step().unwrap();
        for f in &w.objects[t].fragments {
            let Some(c) = w.rigid.center_of_mass(f.body) else { continue };
            let q = to_top * c;
            let inside = (0..3).all(|k| q[k].abs() < size[k] / 2.0 - if k == 2 { 1e-3 } else { 0.0 });
            let n = inside_for.entry(f.id).or_default();
            *n = if inside { *n + 1 } else { 0 };
            assert!(
                *n < 10 && !(inside && q.z < 0.0),
                "step {step}: fragment {} has had its centre of mass inside the table top for {n} steps, at {c}",
                f.id
            );
            let depth = depth_in_top(&w, f, &to_top, size);
            let n = corner_for.entry(f.id).or_default();
            *n = if depth > 1e-3 { *n + 1 } else { 0 };
            assert!(
                *n < 60,
                "step {step}: fragment {} ({} kg, {:?}) has had a vertex more than 1 mm inside the table top for {n} steps ({depth} m deep)",
                f.id,
                f.mass,
                w.rigid.collider_kind(f.body)
            );
        }
    }
}

/// The window ends once nothing has split for `quiet_transits` wave
/// transits after the load, and runs to its end with that set to infinity.
#[test]
fn the_spring_window_ends_when_the_cracks_stop() {
    let mut w = bundled();
    let t = w.find("tile").unwrap();
    let c = w.rigid.center_of_mass(w.objects[t].body.unwrap()).unwrap();
    let p = c + V3::new(0.0, 0.0, 0.01);
    // Far too weak to crack: the window ends quiet_transits after the load.
    let h = w.impact_spread(t, p, V3::new(0.0, 0.0, -0.05), 2e-4, 0.008).unwrap().unwrap();
    assert!(!h.rigid && h.splits == 0, "{h:?}");
    let mat = &w.objects[t].material;
    let transit = w.objects[t].mesh.aabb().diagonal() / (mat.youngs_modulus / mat.density).sqrt();
    let expect = 2e-4 + WorldParams::default().quiet_transits * transit;
    assert!(
        (h.window_s - expect).abs() < 2e-6 && h.window_s < WorldParams::default().window,
        "window {} s, expected {expect} s",
        h.window_s
    );
    let mut w = World::from_scene(
        &shatter::scene::load(&default_scene(), &Config::builtin()).unwrap(),
        &Config::builtin(),
        &WorldParams { quiet_transits: f64::INFINITY, window: 1e-3, ..WorldParams::default() },
    )
    .unwrap();
    let h = w.impact_spread(t, p, V3::new(0.0, 0.0, -0.05), 2e-4, 0.008).unwrap().unwrap();
    assert!((h.window_s - 1e-3).abs() < 1e-9, "window {} s", h.window_s);
}

/// Static links: every URDF primitive is a collider of its own (the bundled
/// table: a top and four legs; the floor; the ground plane), and the mesh
/// visuals of a link are one triangle-mesh collider (the third-party arm:
/// a DAE base, STL fingers; `<collision>` elements are not read).
#[test]
fn static_links_become_primitives_and_meshes() {
    let w = bundled();
    let names: Vec<&str> = w.rigid.statics().collect();
    assert_eq!(names.iter().filter(|n| **n == "table").count(), 5, "{names:?}");
    assert_eq!(names.iter().filter(|n| **n == "floor").count(), 1, "{names:?}");
    assert_eq!(names.iter().filter(|n| **n == "ground").count(), 1, "{names:?}");

    let mut cfg = Config::builtin();
    cfg.links.insert("upper_arm_link".into(), Default::default());
    let urdf = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/acme_arm_description/urdf/acme_arm.urdf");
    let scene = shatter::scene::load(&urdf, &cfg).unwrap();
    let w = World::from_scene(&scene, &cfg, &WorldParams::default()).unwrap();
    let names: Vec<&str> = w.rigid.statics().collect();
    for finger in ["base_link", "finger_link", "finger2_link"] {
        assert_eq!(names.iter().filter(|n| **n == finger).count(), 1, "{names:?}");
    }
    assert!(!names.contains(&"upper_arm_link"), "the breakable arm is a body: {names:?}");
    assert_eq!(w.objects.len(), 1);
}

#[test]
fn a_turned_object_is_meshed_as_the_unturned_one() {
    // The tile on its floor, turned about z and tipped about x: the same
    // resolution (from its own link frame) and the same spring model size.
    let cfg = Config::builtin();
    let text =
        std::fs::read_to_string(shatter::app::source_dir().join("tests/data/tile_on_floor.urdf")).unwrap();
    let dir = shatter::app::source_dir().join("tests/data");
    let build = |rpy: &str| {
        let urdf = text.replace(
            "<parent link=\"floor\"/><child link=\"tile\"/>\n    <origin xyz=\"0 0 0\"/>",
            &format!(
                "<parent link=\"floor\"/><child link=\"tile\"/>\n    <origin xyz=\"0 0 0\" rpy=\"{rpy}\"/>"
            ),
        );
        assert!(urdf.contains(rpy), "the test's URDF edit did not apply");
        let scene = shatter::scene::load_urdf_str("tile_on_floor", &urdf, &dir, &cfg).unwrap();
        let w = World::from_scene(&scene, &cfg, &WorldParams::default()).unwrap();
        let i = w.find("tile").unwrap();
        let r = w.resolution(i).unwrap();
        let b = w.breakable(i, &nalgebra::Isometry3::identity()).unwrap();
        (r, b.sim.model.outer, b.sim.model.a.len())
    };
    let straight = build("0 0 0");
    // 20 x 20 x 0.8 cm with a 4 mm shell: max(0.283 m / 40, 2 x 4 mm) = 8 mm.
    assert_eq!(straight.0, shatter::pipeline::Resolution::MaxEdge(0.008), "{straight:?}");
    for rpy in ["0 0 0.3", "0 0 0.785", "0.4 0 1.1"] {
        let turned = build(rpy);
        assert_eq!(turned.0, straight.0, "rpy {rpy}");
        assert_eq!((turned.1, turned.2), (straight.1, straight.2), "rpy {rpy}: vertices, springs");
    }
}

/// A chipped concave object's remainder keeps the object's convex
/// decomposition (`rigid.inherit_decomposition`), placed where the
/// remainder is: the cow, turned on the floor, loses a horn's tip; the
/// remainder's collider covers its surface, and the pieces stay on the
/// floor.
#[test]
fn a_chipped_cow_keeps_its_decomposition_where_it_is() {
    let cfg = Config::builtin();
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cow_on_floor.urdf");
    let scene = shatter::scene::load(&path, &cfg).unwrap();
    let mut w = World::from_scene(&scene, &cfg, &WorldParams::default()).unwrap();
    let cow = w.find("cow").unwrap();
    let body = w.objects[cow].body.unwrap();
    let kind = w.rigid.collider_kind(body).unwrap();
    assert!(matches!(kind, ColliderKind::Decomposition { .. }), "{kind:?}");
    // Turn it about the vertical, so that its pose is not the one it was
    // inserted at.
    w.rigid.set_velocity(body, V3::zeros(), V3::new(0.0, 0.0, 4.0));
    for _ in 0..30 {
        w.step().unwrap();
    }
    let pose = w.rigid.pose(body).unwrap();
    assert!(pose.rotation.angle() > 0.1, "turned by {} rad", pose.rotation.angle());
    let horn = pose * P3::new(0.2548, -0.0387, 0.32);
    let h = w.impact_spread(cow, horn, pose.rotation * V3::new(0.0, 1.0, 0.0), 2e-4, 0.005).unwrap().unwrap();
    eprintln!("cow hit: {h:?}");
    assert!(h.broke && h.inherited && h.largest >= 0.95 * h.fragment_mass, "{h:?}");
    let o = &w.objects[cow];
    let rest = o.fragments.iter().max_by(|a, b| a.mass.total_cmp(&b.mass)).unwrap().clone();
    assert_eq!(w.rigid.collider_kind(rest.body), Some(kind));
    let now = w.rigid.pose(rest.body).unwrap() * rest.frame;
    for p in &rest.surface.positions {
        let d = w.rigid.distance_to_collider(rest.body, now * p).unwrap();
        assert!(d < 1e-3, "a vertex of the remainder is {d} m outside its collider");
    }
    let bodies: Vec<_> = o.fragments.iter().map(|f| f.body).collect();
    for _ in 0..120 {
        w.step().unwrap();
    }
    for b in bodies {
        let z = w.rigid.center_of_mass(b).unwrap().z;
        assert!(z > 0.0, "a piece's centre of mass is at z = {z} m, under the floor");
    }
    let (v, _) = w.rigid.velocity(rest.body).unwrap();
    assert!(v.norm() < 0.5, "the remainder moves at {} m/s", v.norm());
}

/// A raised interrupt flag abandons a hit's spring window at its next
/// substep: the hit fails with `Error::Interrupted`, the object stays
/// intact and unpushed, and once the flag is lowered hits run again.
#[test]
fn an_interrupted_window_leaves_the_object_intact() {
    use std::sync::{atomic::AtomicBool, Arc};
    let mut w = bundled();
    let t = w.find("tile").unwrap();
    let body = w.objects[t].body.unwrap();
    let c = w.rigid.center_of_mass(body).unwrap();
    let flag = Arc::new(AtomicBool::new(true));
    w.set_interrupt(Some(flag.clone()));
    let e =
        w.impact_spread(t, c + V3::new(0.0, 0.0, 0.01), V3::new(0.0, 0.0, -5.0), 1e-3, 0.008).unwrap_err();
    assert!(
        matches!(&e, shatter::Error::Interrupted { object, simulated_s } if object == "tile" && *simulated_s == 0.0),
        "{e}"
    );
    assert_eq!(e.exit_code(), 130);
    let o = &w.objects[t];
    assert!(o.state == State::Intact && o.body == Some(body) && o.hits.is_empty() && o.fragments.is_empty());
    let (v, _) = w.rigid.velocity(body).unwrap();
    assert_eq!(v, V3::zeros(), "the hit's impulse was not applied");
    flag.store(false, std::sync::atomic::Ordering::Relaxed);
    let h = w
        .impact_spread(t, c + V3::new(0.0, 0.0, 0.01), V3::new(0.0, 0.0, -0.05), 2e-4, 0.008)
        .unwrap()
        .unwrap();
    assert!(!h.broke && h.window_s > 0.0, "{h:?}");
}
