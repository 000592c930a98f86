//! The node's simulation without transport (`shatter::session`), on the
//! bundled scene: validation, a projectile that breaks the tile, and the
//! determinism a replay relies on.

use shatter::{
    app::default_scene,
    config::Config,
    msgs::{self, Header, Marker},
    session::{Input, Outgoing, Rejected, Session, SessionParams, WORLD},
};

fn session(window: f64) -> Session {
    let cfg = Config::builtin();
    let scene = shatter::scene::load(&default_scene(), &cfg).unwrap();
    let mut p = SessionParams::default();
    p.world.window = window;
    // Wall times in /diagnostics differ run to run; everything else must not.
    p.diagnostics_wall_times = false;
    Session::new(&scene, &cfg, &p).unwrap()
}

fn world_header() -> Header {
    Header { frame_id: WORLD.into(), ..Default::default() }
}

fn impact(object: &str, point: [f64; 3], j: [f64; 3]) -> msgs::Impact {
    msgs::Impact {
        header: world_header(),
        object: object.into(),
        point: msgs::Point { x: point[0], y: point[1], z: point[2] },
        impulse: msgs::Vector3 { x: j[0], y: j[1], z: j[2] },
        ..Default::default()
    }
}

/// A 0.2 kg steel ball dropped at 15 m/s onto the centre of the tile.
fn ball_at_tile(s: &Session) -> msgs::Projectile {
    let tile = s.world.find("tile").unwrap();
    let c = s.world.rigid.center_of_mass(s.world.objects[tile].body.unwrap()).unwrap();
    msgs::Projectile {
        header: world_header(),
        position: msgs::Point { x: c.x, y: c.y, z: c.z + 0.05 },
        velocity: msgs::Vector3 { x: 0.0, y: 0.0, z: -15.0 },
        mass: 0.2,
        radius: 0.015,
    }
}

/// Runs `steps` steps with `inputs` submitted before the step of the given index.
fn run(s: &mut Session, inputs: &[(u64, Input)], steps: u64) -> Vec<Outgoing> {
    let mut out = s.start();
    for k in 0..steps {
        for (_, i) in inputs.iter().filter(|(at, _)| *at == k) {
            s.submit(i.clone()).unwrap();
        }
        out.extend(s.step().unwrap().out);
    }
    out
}

#[test]
fn inputs_out_of_bounds_are_rejected_and_counted() {
    let mut s = session(1e-3);
    let names = s.object_names();
    assert_eq!(names, ["vase", "glass", "tile", "box"]);
    let ok = impact("box", [0.0; 3], [0.0, 0.0, -0.001]);
    assert_eq!(s.submit(Input::Impact(ok.clone())), Ok(()));
    let mut nan = ok.clone();
    nan.impulse.y = f64::NAN;
    assert_eq!(s.submit(Input::Impact(nan)), Err(Rejected::NonFinite("impulse.y")));
    let huge = impact("box", [0.0; 3], [0.0, 0.0, -1e4]);
    assert!(matches!(s.submit(Input::Impact(huge)), Err(Rejected::Impulse { .. })));
    let who = impact("teapot", [0.0; 3], [0.0, 0.0, -1.0]);
    assert_eq!(s.submit(Input::Impact(who)), Err(Rejected::UnknownObject("teapot".into())));
    let mut frame = ok.clone();
    frame.header.frame_id = "base_link".into();
    assert!(matches!(s.submit(Input::Impact(frame)), Err(Rejected::Frame(_))));
    let mut p = ball_at_tile(&s);
    p.mass = -1.0;
    assert!(matches!(s.submit(Input::Projectile(p.clone())), Err(Rejected::Projectile(_))));
    p.mass = 0.1;
    p.velocity.x = 1e5;
    assert!(matches!(s.submit(Input::Projectile(p)), Err(Rejected::Projectile(_))));
    let st = s.stats();
    assert_eq!((st.impacts_received, st.impacts_rejected), (5, 4));
    assert_eq!((st.projectiles_received, st.projectiles_rejected), (2, 2));
    // An empty object name picks the object whose surface is nearest.
    let box_ = s.world.find("box").unwrap();
    let c = s.world.rigid.center_of_mass(s.world.objects[box_].body.unwrap()).unwrap();
    assert_eq!(s.submit(Input::Impact(impact("", [c.x, c.y, c.z], [0.0, 0.0, -0.001]))), Ok(()));
}

#[test]
fn a_projectile_breaks_the_tile_and_the_same_inputs_give_the_same_messages() {
    let steps = 24; // 0.4 s
    let mut a = session(1e-3);
    let inputs = vec![(2, Input::Projectile(ball_at_tile(&a)))];
    let out_a = run(&mut a, &inputs, steps);
    let tile = a.world.find("tile").unwrap();
    let o = &a.world.objects[tile];
    let hit = o.hits.first().unwrap_or_else(|| panic!("the ball did not hit the tile: {:?}", a.stats()));
    assert!(hit.contact && hit.against.as_deref() == Some("projectile 0"), "{hit:?}");
    assert!(o.body.is_none() && o.fragments.len() >= 2, "the tile did not break: {hit:?}");
    assert_eq!(a.stats().projectiles_launched, 1);

    // Latched state first: static links on /tf_static, then markers.
    assert!(
        matches!(&out_a[0], Outgoing::TfStatic(t) if t.transforms.iter().any(|t| t.child_frame_id == "table"))
    );
    // The fracture event names the fragments, which are on `fragments` and /tf.
    let event = out_a
        .iter()
        .find_map(|m| if let Outgoing::Event(e) = m { Some(e) } else { None })
        .expect("a fracture event");
    assert_eq!(event.object, "tile");
    assert!(event.splits > 0 && event.energy > 0.0, "{event:?}");
    let ids: Vec<u32> = o.fragments.iter().map(|p| p.id).collect();
    assert_eq!(event.new_fragment_ids, ids);
    let frags =
        out_a.iter().rev().find_map(|m| if let Outgoing::Fragments(f) = m { Some(f) } else { None }).unwrap();
    assert_eq!(frags.fragments.len(), o.fragments.len());
    let mass: f64 = frags.fragments.iter().map(|f| f.mass).sum();
    assert!((mass - hit.fragment_mass + hit.removed_mass).abs() < 1e-9 * mass, "{mass} vs {hit:?}");
    for f in &frags.fragments {
        assert!(out_a.iter().any(|m| matches!(m, Outgoing::Tf(t)
            if t.transforms.iter().any(|t| t.child_frame_id == f.frame_id && t.header.frame_id == WORLD))));
        assert!(out_a.iter().any(|m| matches!(m, Outgoing::Markers(ma)
            if ma.markers.iter().any(|k| k.header.frame_id == f.frame_id && k.action == Marker::ADD
                && k.ns == "tile" && k.frame_locked))));
    }
    // The intact tile's marker was deleted when it broke; the ball has a sphere.
    assert!(out_a.iter().any(|m| matches!(m, Outgoing::Markers(ma)
        if ma.markers.iter().any(|k| k.ns == "tile" && k.action == Marker::DELETE))));
    assert!(out_a.iter().any(|m| matches!(m, Outgoing::Markers(ma)
        if ma.markers.iter().any(|k| k.ns == "projectiles" && k.type_ == Marker::SPHERE))));
    // Fragments fall and move: their poses change between two FragmentArrays.
    let arrays: Vec<&msgs::FragmentArray> = out_a
        .iter()
        .filter_map(|m| if let Outgoing::Fragments(f) = m { Some(f) } else { None })
        .filter(|f| !f.fragments.is_empty())
        .collect();
    assert!(arrays.len() >= 2, "{} fragment arrays", arrays.len());
    assert_ne!(arrays[0].fragments[0].pose, arrays[arrays.len() - 1].fragments[0].pose);

    // Determinism: the same inputs at the same steps, message for message.
    let mut b = session(1e-3);
    let out_b = run(&mut b, &inputs, steps);
    assert_eq!(out_a.len(), out_b.len());
    for (k, (x, y)) in out_a.iter().zip(&out_b).enumerate() {
        assert!(x == y, "message {k} differs: {x:?} vs {y:?}");
    }
}
