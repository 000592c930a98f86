//! The node's simulation without transport (`shatter::session`), on the
//! bundled scene: validation, a projectile that breaks the tile, and the
//! determinism a replay relies on.

use std::collections::{BTreeMap, BTreeSet};

use shatter::{
    app::default_scene,
    config::Config,
    msgs::{self, Header, Marker, MarkerArray},
    session::{Input, Outgoing, Rejected, Session, SessionParams, WORLD},
};

fn session(window: f64) -> Session {
    session_with(window, SessionParams::default().marker_history)
}

fn session_with(window: f64, marker_history: usize) -> Session {
    let cfg = Config::builtin();
    let scene = shatter::scene::load(&default_scene(), &cfg).unwrap();
    let mut p = SessionParams::default();
    p.world.window = window;
    p.marker_history = marker_history;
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

/// What a subscriber draws after `msgs`, in order (RViz's rules: DELETEALL
/// clears every namespace, DELETE removes one marker, ADD sets one).
fn drawn<'a>(msgs: impl IntoIterator<Item = &'a MarkerArray>) -> BTreeMap<(String, i32), Marker> {
    let mut out = BTreeMap::new();
    for k in msgs.into_iter().flat_map(|m| &m.markers) {
        match k.action {
            Marker::DELETEALL => out.clear(),
            Marker::DELETE => {
                out.remove(&(k.ns.clone(), k.id));
            }
            _ => {
                out.insert((k.ns.clone(), k.id), k.clone());
            }
        }
    }
    out
}

fn marker_messages(out: &[Outgoing]) -> Vec<&MarkerArray> {
    out.iter().filter_map(|m| if let Outgoing::Markers(a) = m { Some(a) } else { None }).collect()
}

/// The bundled scene's latched markers: static links and intact objects
/// drawn from their URDF visuals (primitives as primitive markers, meshes
/// as the file's triangles), in a few messages of at most 128 kB, so that
/// subscribers of any history depth of 5 or more get the whole scene.
#[test]
fn the_startup_markers_are_the_visuals_in_a_few_small_messages() {
    let mut s = session(1e-3);
    let out = s.start();
    let m = marker_messages(&out);
    let bytes: Vec<usize> = m.iter().map(|a| shatter::session::marker_array_bytes(a)).collect();
    let markers: Vec<&Marker> = m.iter().flat_map(|a| &a.markers).collect();
    eprintln!("startup markers: {} messages, {:?} bytes, {} markers", m.len(), bytes, markers.len());
    assert_eq!(markers[0].action, Marker::DELETEALL, "a snapshot starts by clearing old drawings");
    assert!(bytes.iter().all(|&b| b <= shatter::session::MAX_MARKER_BYTES), "{bytes:?}");
    // vase.obj (3,792 triangles) and glass.obj (1,776) at 72 bytes a
    // triangle, the rest primitives: about 400 kB, 4 or 5 messages.
    assert!(m.len() <= 5 && bytes.iter().sum::<usize>() < 450_000, "{bytes:?}");
    let of = |ns: &str| {
        markers
            .iter()
            .filter(|k| k.ns == ns)
            .map(|k| (k.type_, k.header.frame_id.as_str()))
            .collect::<Vec<_>>()
    };
    assert_eq!(of("floor"), [(Marker::CUBE, "floor")]);
    let table = of("table");
    assert_eq!(table.len(), 5, "{table:?}");
    assert_eq!(table.iter().filter(|t| t.0 == Marker::CYLINDER).count(), 4, "the legs: {table:?}");
    assert_eq!(of("tile"), [(Marker::CUBE, "tile")]);
    assert_eq!(of("box"), [(Marker::CUBE, "box")]);
    let vase = of("vase");
    assert!(vase.iter().all(|t| *t == (Marker::TRIANGLE_LIST, "vase")), "{vase:?}");
    let vase_points: usize = markers.iter().filter(|k| k.ns == "vase").map(|k| k.points.len()).sum();
    assert_eq!(vase_points, 3 * 3792, "the vase is drawn from vase.obj's triangles");
    // The tile's box: its size and its visual's offset, in the tile's frame.
    let tile = markers.iter().find(|k| k.ns == "tile").unwrap();
    assert_eq!((tile.scale.x, tile.scale.y, tile.scale.z), (0.2, 0.2, 0.008));
    assert!((tile.pose.position.z - 0.004).abs() < 1e-12 && tile.frame_locked);
}

/// Checks that the last `history` of the marker messages in `out` (what
/// a late transient-local subscriber of that depth gets) draw exactly what
/// all of them draw, and that this is the scene as it is now.
fn check_marker_history(s: &Session, out: &[Outgoing], history: usize) {
    let m = marker_messages(out);
    let all = drawn(m.iter().copied());
    let last = drawn(m[m.len().saturating_sub(history)..].iter().copied());
    assert!(all == last, "the last {history} of {} marker messages draw something else", m.len());
    // The static links, every intact object in its frame, every fragment
    // in its own, every live projectile.
    let frames: BTreeSet<&str> = all.values().map(|k| k.header.frame_id.as_str()).collect();
    let mut want: BTreeSet<String> = ["floor", "table"].map(String::from).into();
    for o in &s.world.objects {
        if o.body.is_some() {
            want.insert(o.name.clone());
        } else {
            want.extend(o.fragments.iter().map(|p| shatter::session::fragment_frame(&o.name, p.id)));
        }
    }
    want.extend(s.world.projectiles.iter().map(|p| shatter::session::projectile_frame(p.id)));
    assert_eq!(frames, want.iter().map(String::as_str).collect(), "history {history}");
    assert_eq!(s.stats().marker_history_overflows, 0, "{:?}", s.stats());
}

/// A break: its DELETEs and fragments fit the history after the startup
/// snapshot, which stays the only one.
#[test]
fn after_a_break_the_marker_history_draws_the_whole_scene() {
    let mut s = session(1e-3);
    let inputs = vec![(2, Input::Projectile(ball_at_tile(&s)))];
    let out = run(&mut s, &inputs, 24);
    let tile = s.world.find("tile").unwrap();
    assert!(s.world.objects[tile].body.is_none(), "the tile did not break");
    check_marker_history(&s, &out, s.params.marker_history);
    assert_eq!(s.stats().marker_snapshots, 1, "{:?}", s.stats());
}

/// Many small changes (projectiles launched one step after another)
/// against a short history: the session sends a new snapshot whenever a
/// change would push the last one out, so the last `marker_history`
/// messages still draw everything.
#[test]
fn a_short_marker_history_is_kept_whole_by_snapshots() {
    let history = 8;
    let mut s = session_with(1e-3, history);
    let launch = |k: u64| {
        let x = -1.5 + 0.3 * k as f64;
        msgs::Projectile {
            header: world_header(),
            position: msgs::Point { x, y: 1.5, z: 2.0 },
            velocity: msgs::Vector3 { x: 0.0, y: 0.0, z: 1.0 },
            mass: 0.1,
            radius: 0.02,
        }
    };
    let inputs: Vec<(u64, Input)> = (0..10).map(|k| (k, Input::Projectile(launch(k)))).collect();
    let out = run(&mut s, &inputs, 12);
    assert_eq!(s.world.projectiles.len(), 10);
    check_marker_history(&s, &out, history);
    assert!(s.stats().marker_snapshots >= 2, "{:?}", s.stats());
    // Every message of a snapshot but the first is then at most `history`
    // messages back.
    let m = marker_messages(&out);
    let last_snapshot = m.iter().rposition(|a| shatter::session::is_snapshot(a)).unwrap();
    assert!(m.len() - last_snapshot <= history, "{} of {}", last_snapshot, m.len());
}

/// A transport that lost marker messages asks for a snapshot: the next
/// step's first marker message clears and redraws everything.
#[test]
fn a_resync_sends_a_snapshot_at_the_next_step() {
    let mut s = session(1e-3);
    let start = s.start();
    let quiet = s.step().unwrap();
    assert!(marker_messages(&quiet.out).is_empty(), "nothing changed, nothing drawn");
    s.resync_markers();
    let again = s.step().unwrap();
    let m = marker_messages(&again.out);
    assert!(!m.is_empty() && shatter::session::is_snapshot(m[0]));
    let strip = |d: BTreeMap<(String, i32), Marker>| {
        d.into_iter()
            .map(|(k, mut v)| {
                v.header.stamp = Default::default();
                (k, v)
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(strip(drawn(m.iter().copied())), strip(drawn(marker_messages(&start))));
    assert_eq!(s.stats().marker_snapshots, 2);
}

/// A Gazebo contact sensor's report (ros_gz_interfaces/Contacts): one
/// contact between `a` and `b` at `at` with force `f` on `a` (and -f on `b`).
fn contact_report(a: &str, b: &str, at: [f64; 3], f: [f64; 3]) -> msgs::Contacts {
    let v = |x: [f64; 3]| msgs::Vector3 { x: x[0], y: x[1], z: x[2] };
    let mut w = msgs::JointWrench::default();
    w.body_1_wrench.force = v(f);
    w.body_2_wrench.force = v([-f[0], -f[1], -f[2]]);
    msgs::Contacts {
        header: Header {
            frame_id: "shatter_demo::hammer::head::contact_sensor".into(),
            ..Default::default()
        },
        contacts: vec![msgs::Contact {
            collision1: msgs::Entity { id: 7, name: a.into(), type_: msgs::Entity::COLLISION },
            collision2: msgs::Entity { id: 9, name: b.into(), type_: msgs::Entity::COLLISION },
            positions: vec![v(at)],
            normals: vec![v([0.0, 0.0, 1.0])],
            depths: vec![1e-4],
            wrenches: vec![w],
        }],
    }
}

/// Contacts become impacts: reports of one step pressing on an object with
/// at least `contacts.min_force` are summed into one impact (force x
/// report time each, at the force-weighted point), whichever side of the
/// contact the object is; resting contacts, other models' contacts and
/// reports without forces are ignored, non-finite ones rejected.
#[test]
fn contact_reports_above_the_force_threshold_become_one_impact_per_object_and_step() {
    let mut s = session(1e-3);
    s.start();
    let top = [-0.3, -0.15, 0.758];
    // Ignored: the tile resting on the table (its weight, 1.3 N), two
    // models that are not ours, a report without forces.
    let resting =
        contact_report("shatter_demo::table::top", "shatter_demo::tile::collision", top, [0.0, 0.0, 1.3]);
    let others =
        contact_report("robot::gripper::finger", "ground_plane::link::collision", top, [0.0, 0.0, -500.0]);
    let mut no_force =
        contact_report("hammer::head::collision", "shatter_demo::tile::collision", top, [0.0; 3]);
    no_force.contacts[0].wrenches.clear();
    for r in [resting, others, no_force] {
        s.submit(Input::Contacts(r)).unwrap();
    }
    let quiet = s.step().unwrap();
    assert!(quiet.hits.is_empty(), "{:?}", quiet.hits);
    assert_eq!(
        (s.stats().contacts_received, s.stats().contacts_ignored, s.stats().contacts_applied),
        (3, 3, 0)
    );
    let mut nan =
        contact_report("hammer::head::collision", "shatter_demo::tile::collision", top, [0.0, 0.0, 1.0]);
    nan.contacts[0].wrenches[0].body_2_wrench.force.z = f64::NAN;
    assert_eq!(s.submit(Input::Contacts(nan)), Err(Rejected::NonFinite("contacts.wrenches")));

    // A push reported over three 1 ms steps of the simulator, with the
    // box as collision2 (the force on it is body 2's): 3 x 25 N x 1 ms =
    // 0.075 N*s along -x, one impact at the reported point.
    let bx = s.world.find("box").unwrap();
    let face = [0.325, -0.2, 0.79];
    for _ in 0..3 {
        let r =
            contact_report("finger::tip::collision", "shatter_demo::box::collision", face, [25.0, 0.0, 0.0]);
        s.submit(Input::Contacts(r)).unwrap();
    }
    let push = s.step().unwrap();
    let hits: Vec<_> = push.hits.iter().filter(|(o, _)| *o == bx).collect();
    assert_eq!(hits.len(), 1, "{:?}", push.hits);
    let h = &hits[0].1;
    assert!(
        (h.impulse[0] + 0.075).abs() < 1e-12 && h.impulse[1] == 0.0 && h.impulse[2] == 0.0,
        "{:?}",
        h.impulse
    );
    assert!((h.window_s - 0.003).abs() < 1e-9, "the impulse spread over the 3 reports: {h:?}");
    assert_eq!(s.stats().contacts_applied, 3);
    assert!(push.inputs.iter().all(|i| matches!(i, Input::Contacts(_))) && push.inputs.len() == 3);
}

/// Markers nobody wants cost nothing: while off, changes build no
/// geometry; once wanted, the next step sends a snapshot of the scene as
/// it is.
#[test]
fn markers_nobody_wants_are_not_built_and_a_snapshot_follows_when_wanted() {
    let mut s = session(1e-3);
    let mut out = s.start();
    s.set_markers_wanted(false);
    for k in 0..3 {
        let mut p = ball_at_tile(&s);
        p.position.z += 1.0 + k as f64;
        p.velocity.z = 1.0;
        s.submit(Input::Projectile(p)).unwrap();
        let r = s.step().unwrap();
        assert!(marker_messages(&r.out).is_empty(), "step {k} drew markers nobody wants");
        out.extend(r.out);
    }
    assert_eq!(s.stats().marker_changes_skipped, 3);
    s.set_markers_wanted(true);
    let r = s.step().unwrap();
    let m = marker_messages(&r.out);
    assert!(!m.is_empty() && shatter::session::is_snapshot(m[0]), "no snapshot once wanted");
    out.extend(r.out);
    assert_eq!(s.world.projectiles.len(), 3);
    check_marker_history(&s, &out, s.params.marker_history);
}
