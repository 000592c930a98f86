//! Rigid stage: momenta through the conversion of real fragments, exact mass
//! properties inside rapier, settling and sleep on a table, no energy from
//! nowhere when bouncing, collider choice by size, quarantine of non-finite
//! state, determinism, impacts and the debris budget.

use nalgebra::Isometry3;
use shatter::{
    config::Config,
    fracture::Mode,
    fragments::of_closed_surface,
    geom::{P3, V3},
    mesh::{primitives, TriMesh},
    pipeline::{Breakable, Resolution, Setup},
    rigid::{
        bench::{pebbles, resting_fragment},
        BodyId, ColliderKind, Other, RemovalReason, RigidError, RigidParams, RigidWorld, StaticShape,
    },
    shell::ShellParams,
    springs::Loads,
};

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs())
}

/// An L-shaped prism: the L (2 x 3 units, arms 1 wide) scaled by `s` (m),
/// `depth` (m) thick along z, shifted by `shift`. Concave.
fn l_prism(s: f64, depth: f64, shift: V3) -> TriMesh {
    let poly = [(0.0, 0.0), (2.0, 0.0), (2.0, 1.0), (1.0, 1.0), (1.0, 3.0), (0.0, 3.0)];
    let n = poly.len() as u32;
    let mut positions = Vec::new();
    for z in [0.0, depth] {
        positions.extend(poly.iter().map(|&(x, y)| P3::from(V3::new(x * s, y * s, z) + shift)));
    }
    let mut triangles = Vec::new();
    for k in 1..n - 1 {
        triangles.push([0, k + 1, k]);
        triangles.push([n, n + k, n + k + 1]);
    }
    for i in 0..n {
        let j = (i + 1) % n;
        triangles.push([i, j, n + j]);
        triangles.push([i, n + j, n + i]);
    }
    TriMesh { positions, triangles, colors: vec![] }
}

fn cube(side: f64, centre: V3) -> TriMesh {
    let mut m = primitives::cuboid([side; 3], &Default::default()).unwrap();
    for p in &mut m.positions {
        *p += centre;
    }
    m
}

fn params() -> RigidParams {
    RigidParams { max_fragments: 10_000, max_fragments_per_object: 10_000, ..RigidParams::default() }
}

/// Fragments of a 20 cm ceramic tile hit in its centre, 2 ms after the hit,
/// with the spring points' momentum and angular momentum about `about`
/// (and the scales sum m |v|, sum m |x - about| |v|).
fn broken_tile(about: P3) -> (Vec<shatter::fragments::Fragment>, f64, V3, V3, f64, f64) {
    let mat = Config::builtin().materials.get("ceramic_tile", "test").unwrap().clone();
    let mut setup = Setup {
        resolution: Resolution::Input,
        shell: ShellParams { thickness: 0.008, ..Default::default() },
        ..Default::default()
    };
    setup.fracture.mode = Mode::Fine;
    setup.fracture.seed = 3;
    let mesh = primitives::plate([0.2, 0.2], [12, 12]).unwrap();
    let mut obj = Breakable::new(&mesh, &mat, &setup).unwrap();
    let loads = Loads::impulse([0.02, -0.01, 0.0], [0.3, 0.1, -2.0], 0.0, 0.0);
    while obj.sim.state.time < 0.002 {
        let h = obj.max_substep();
        obj.sim.step(h, &loads).unwrap();
        obj.fracture.apply(&mut obj.sim).unwrap();
    }
    let (s, m) = (&obj.sim.state, &obj.sim.model);
    let (mut p, mut l, mut ps, mut ls) = (V3::zeros(), V3::zeros(), 0.0, 0.0);
    for i in 0..m.points {
        p += s.v[i] * m.mass[i];
        l += (s.x[i] - about).cross(&s.v[i]) * m.mass[i];
        ps += s.v[i].norm() * m.mass[i];
        ls += (s.x[i] - about).norm() * s.v[i].norm() * m.mass[i];
    }
    (obj.fragments(), mat.density, p, l, ps, ls)
}

/// Sum of the rapier bodies' momenta and angular momenta (about a fixed
/// point) equals the spring points' totals to 1e-9, although the solids'
/// masses and centres differ from the points'.
#[test]
fn conversion_keeps_momentum_and_angular_momentum() {
    let about = P3::new(0.3, -0.2, 0.5);
    let (frags, density, p, l, ps, ls) = broken_tile(about);
    assert!(frags.len() > 3, "the tile should break: {} fragments", frags.len());
    // The test means something only if the solids differ from the points:
    // keeping the points' angular velocity with the solids' inertia would
    // change the angular momentum.
    let naive: V3 = frags
        .iter()
        .map(|f| {
            let s = f.solid.unwrap();
            s.inertia * f.motion.angular + (s.com - about).cross(&(f.motion.linear * s.mass))
        })
        .sum();
    assert!((naive - l).norm() > 1e-6 * ls, "solids and points agree: the test could not fail");
    let mut world = RigidWorld::new(&RigidParams { ground_height: None, ..params() }).unwrap();
    let rep = world.add_fragments(0, &frags, density).unwrap();
    assert!(rep.removed.is_empty(), "{:?}", rep.removed);
    assert_eq!(world.len(), frags.len());
    let (pr, lr) = (world.momentum(), world.angular_momentum(about));
    assert!((pr - p).norm() <= 1e-9 * ps, "momentum {pr} vs {p} (scale {ps:e})");
    assert!((lr - l).norm() <= 1e-9 * ls, "angular momentum {lr} vs {l} (scale {ls:e})");
    // And the fragments do move.
    assert!(p.norm() > 1e-3 * 2.0 && world.kinetic_energy() > 0.0);
}

/// rapier's body reports our mass, centre of mass and inertia (colliders
/// add nothing; the principal frame carries the inertia).
#[test]
fn rapier_mass_properties_are_ours() {
    let mut world = RigidWorld::new(&params()).unwrap();
    let l = l_prism(0.03, 0.02, V3::new(0.1, -0.2, 0.5));
    let mut ball = primitives::icosphere(2);
    for (k, p) in ball.positions.iter_mut().enumerate() {
        let j = 1.0 + 0.05 * ((k * 7919) % 13) as f64 / 13.0;
        *p = P3::new(0.03 * p.x * j + 0.4, 0.02 * p.y * j, 0.015 * p.z * j + 0.3);
    }
    for (mesh, density) in [(l, 2300.0), (ball, 7800.0), (cube(0.004, V3::new(0.0, 0.3, 0.2)), 1000.0)] {
        let ours = of_closed_surface(&mesh.positions, &mesh.triangles, density).unwrap();
        for id in [
            world.add_object(7, &mesh, density, true).unwrap(),
            world
                .add_fragment(1, &resting_fragment(0, mesh.clone(), density).unwrap(), density)
                .unwrap()
                .bodies[0]
                .unwrap(),
        ] {
            let (m, c, i) = world.mass_properties(id).unwrap();
            assert!(rel(m, ours.mass) < 1e-12, "mass {m} vs {}", ours.mass);
            let size = mesh.aabb().diagonal();
            assert!((c - ours.com).norm() < 1e-12 * size, "com {c} vs {}", ours.com);
            assert!(
                (i - ours.inertia).norm() < 1e-12 * ours.inertia.norm(),
                "inertia {i} vs {}",
                ours.inertia
            );
            // Not the collider's (hull or box) mass properties.
            assert_ne!(world.collider_kind(id), None);
        }
    }
    // The L prism is off-diagonal in world axes: the principal frame must rotate.
    let (_, _, i) = world.mass_properties(BodyId(0)).unwrap();
    assert!(i[(0, 1)].abs() > 0.05 * i.norm());
}

/// Nine fragments dropped onto a table (a fixed triangle mesh) come to rest
/// on it and all sleep within 2 s of simulated time.
#[test]
fn fragments_on_a_table_settle_and_sleep() {
    let mut world = RigidWorld::new(&params()).unwrap();
    let mut table = cube(1.0, V3::zeros());
    for p in &mut table.positions {
        *p = P3::new(p.x * 0.3, p.y * 0.3, p.z * 0.4 + 0.2); // 30 x 30 cm, top at z = 0.4 m
    }
    world.add_static_mesh("table", &table).unwrap();
    let frags = pebbles(9, 0.43, 5);
    let rep = world.add_fragments(0, &frags, 2400.0).unwrap();
    let ids: Vec<BodyId> = rep.bodies.iter().map(|b| b.unwrap()).collect();
    let z0: Vec<f64> = ids.iter().map(|&id| world.center_of_mass(id).unwrap().z).collect();
    let mut asleep_at = None;
    let steps = (2.0 / world.params().dt).round() as usize;
    let mut phases = 0.0;
    for k in 0..steps {
        let r = world.step();
        assert!(r.quarantined.is_empty());
        let t = &r.times;
        assert!(t.total_s >= t.solver_s && t.total_s >= t.collision_s);
        phases += t.solver_s + t.collision_s;
        if asleep_at.is_none() && r.sleeping == ids.len() {
            asleep_at = Some((k + 1) as f64 * world.params().dt);
        }
    }
    let t =
        asleep_at.unwrap_or_else(|| panic!("only {} of {} asleep after 2 s", world.sleeping(), ids.len()));
    for (k, &id) in ids.iter().enumerate() {
        let c = world.center_of_mass(id).unwrap();
        assert!(c.z > 0.4 && c.z < 0.4 + 0.012, "fragment {k} not resting on the table: z = {}", c.z);
        assert!(z0[k] - c.z > 0.01, "fragment {k} did not fall");
        assert!(c.x.abs() < 0.15 && c.y.abs() < 0.15);
        assert!(world.is_sleeping(id));
    }
    assert!(world.kinetic_energy() < 1e-12, "asleep at {t} s but moving");
    assert!(phases > 0.0, "rapier's phase timers read nothing");
}

/// Fragments bouncing on the floor (20 tumbling pebbles, one at a time, at
/// restitution 0, 0.2, 0.5 and 0.9): kinetic plus potential energy never
/// increases from one step to the next, beyond a tolerance of
/// m |g| * 2 * slop per step (slop: rapier's allowed penetration,
/// 0.005 * length_unit). The position solve may push a body out of a
/// penetration it is allowed to keep, by at most the slop from each side of
/// the contact, which lifts the centre of mass without a matching velocity.
///
/// Without the energy guard, rapier's per-point end-of-step restitution
/// makes most tumbling pebbles gain energy at restitution 0.9 (measured:
/// 17 of 20 at the default 120 Hz ground contacts, 18 at rapier's 60 Hz,
/// by 0.07 to 4 mJ in one step).
#[test]
fn bouncing_energy_never_increases() {
    // The largest gain over tolerance of any step, and the guard's count.
    let bounce = |seed: u64, restitution: f64, guard: bool| {
        let p = RigidParams { restitution, energy_guard: guard, ..params() };
        let mut world = RigidWorld::new(&p).unwrap();
        let mut frag = pebbles(1, 0.3, seed).remove(0);
        // Tumbling: some rotational energy too.
        frag.motion.angular_momentum = V3::new(2e-6, -1e-6, 3e-6);
        let id = world.add_fragment(0, &frag, 2400.0).unwrap().bodies[0].unwrap();
        let (m, _, _) = world.mass_properties(id).unwrap();
        let tol = m * 9.81 * 2.0 * 0.005 * p.length_unit;
        let mut e = world.kinetic_energy() + world.potential_energy();
        let (mut worst, mut bounces, mut falling, mut clamped, mut removed) =
            (f64::NEG_INFINITY, 0, true, 0, 0.0);
        for _ in 0..480 {
            let r = world.step();
            clamped += r.energy_clamped;
            removed += r.energy_removed;
            let e1 = world.kinetic_energy() + world.potential_energy();
            worst = worst.max((e1 - e) / tol);
            e = e1;
            let vz = world.velocity(id).unwrap().0.z;
            if falling && vz > 0.05 {
                bounces += 1;
            }
            falling = vz < 0.0;
        }
        assert!(world.center_of_mass(id).unwrap().z > 0.0);
        (worst, bounces, clamped, removed)
    };
    let mut gained_without = 0;
    for seed in 1..=20 {
        for restitution in [0.0, 0.2, 0.5, 0.9] {
            let (worst, bounces, clamped, removed) = bounce(seed, restitution, true);
            assert!(
                worst <= 1.0,
                "seed {seed}, restitution {restitution}: energy rose by {worst} tolerances in a step"
            );
            if restitution >= 0.5 {
                assert!(bounces >= 1, "seed {seed}, restitution {restitution}: no bounce");
            }
            if clamped > 0 {
                eprintln!("seed {seed}, restitution {restitution}: guard scaled {clamped} steps, took {removed:e} J");
            }
        }
        if bounce(seed, 0.9, false).0 > 1.0 {
            gained_without += 1;
        }
    }
    assert!(gained_without >= 10, "without the guard {gained_without} of 20 gain energy at restitution 0.9");
}

/// Two tumbling pebbles thrown at each other in free space (no gravity, no
/// ground; 40 pairs, 1 m apart, closing at 2 m/s, spinning at up to 60
/// rad/s): at restitution 0.9 rapier's per-point restitution made pairs
/// gain up to 17% of their kinetic energy in the step they met (measured;
/// below, at least one pair gains 5% without the guard). With the guard,
/// no pair gains more than rapier's free-flight drift (the guard's
/// allowance, 1e-3 of the kinetic energy per step), and each pair keeps
/// its momentum, since only the motion relative to its centre of mass is
/// scaled.
#[test]
fn colliding_pairs_gain_no_energy_and_keep_their_momentum() {
    let run = |restitution: f64, guard: bool| {
        let n = 40;
        let p = RigidParams {
            restitution,
            energy_guard: guard,
            gravity: [0.0; 3],
            ground_height: None,
            max_fragments: 2 * n,
            max_fragments_per_object: 2 * n,
            ..params()
        };
        let mut world = RigidWorld::new(&p).unwrap();
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut unit = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let base = pebbles(2 * n, 0.0, 11);
        let mut ids = vec![];
        for (k, f) in base.iter().enumerate() {
            let (pair, side) = ((k / 2) as f64, if k % 2 == 0 { -1.0 } else { 1.0 });
            let c = f.surface.positions.iter().fold(V3::zeros(), |a, q| a + q.coords)
                / f.surface.positions.len() as f64;
            let at = V3::new(pair + 0.03 * side, 0.004 * unit(), 0.004 * unit());
            let mut surface = f.surface.clone();
            surface.positions.iter_mut().for_each(|q| *q = P3::from(q.coords - c + at));
            let frag = resting_fragment(k as u32, surface, 2400.0).unwrap();
            let id = world.add_fragment(0, &frag, 2400.0).unwrap().bodies[0].unwrap();
            let spin = V3::new(unit(), unit(), unit()) * 60.0;
            assert!(world.set_velocity(id, V3::new(-side, 0.0, 0.0), spin));
            ids.push(id);
        }
        // A pair's kinetic energy (J), momentum (N*s) and mass (kg).
        let state = |w: &RigidWorld, i: usize| {
            let (mut e, mut p, mut mass) = (0.0, V3::zeros(), 0.0);
            for &id in &ids[2 * i..2 * i + 2] {
                let (m, _, inertia) = w.mass_properties(id).unwrap();
                let (v, om) = w.velocity(id).unwrap();
                e += 0.5 * m * v.norm_squared() + 0.5 * om.dot(&(inertia * om));
                p += v * m;
                mass += m;
            }
            (e, p, mass)
        };
        let start: Vec<_> = (0..n).map(|i| state(&world, i)).collect();
        let mut last = start.clone();
        let (mut worst_gain, mut worst_momentum) = (f64::NEG_INFINITY, 0.0f64);
        // 0.2 s: they meet and part, and do not reach the next pair.
        for _ in 0..48 {
            world.step();
            for i in 0..n {
                let (e, p, mass) = state(&world, i);
                worst_gain = worst_gain.max((e - last[i].0) / last[i].0);
                // Against the pair's mass at its closing speed, 1 m/s.
                worst_momentum = worst_momentum.max((p - start[i].1).norm() / mass);
                last[i] = (e, p, mass);
            }
        }
        let lost = (0..n).filter(|&i| last[i].0 < 0.99 * start[i].0).count();
        assert!(lost >= n / 2, "only {lost} of {n} pairs met");
        (worst_gain, worst_momentum)
    };
    for restitution in [0.2, 0.9, 1.0] {
        let (gain, momentum) = run(restitution, true);
        assert!(
            gain <= 1e-3,
            "restitution {restitution}: a pair gained {:.2}% of its energy in a step",
            gain * 100.0
        );
        assert!(
            momentum < 1e-9,
            "restitution {restitution}: a pair's momentum changed by {momentum:e} of its mass times 1 m/s"
        );
    }
    let (gain, _) = run(0.9, false);
    assert!(
        gain > 0.05,
        "without the guard the largest gain is {:.2}%: a test that cannot fail",
        gain * 100.0
    );
}

/// Colliders by size: tiny debris gets a box, a pebble its hull, a large
/// concave fragment a convex decomposition, a large convex one its hull.
#[test]
fn colliders_follow_size_and_shape() {
    let mut world = RigidWorld::new(&params()).unwrap();
    let mut add = |mesh: TriMesh| {
        let f = resting_fragment(0, mesh, 2000.0).unwrap();
        let id = world.add_fragment(0, &f, 2000.0).unwrap().bodies[0].unwrap();
        (world.collider_kind(id).unwrap(), world.size(id).unwrap())
    };
    let (k, s) = add(cube(0.003, V3::new(0.0, 0.0, 0.1)));
    assert_eq!(k, ColliderKind::Box, "debris of {s} m");
    assert!(s < RigidParams::default().debris_size);
    let (k, _) = add(pebbles(1, 0.2, 2).remove(0).surface);
    assert_eq!(k, ColliderKind::Hull);
    let (k, s) = add(l_prism(0.05, 0.02, V3::new(1.0, 0.0, 0.1)));
    assert!(matches!(k, ColliderKind::Decomposition { parts } if parts >= 2), "{k:?} for a concave {s} m L");
    let (k, _) = add(cube(0.12, V3::new(-1.0, 0.0, 0.1)));
    assert_eq!(k, ColliderKind::Hull, "a large convex fragment keeps its hull");
    // A 44 cm sliver of the cow, 1.3 cm thick with twisted sides: its hull
    // is 41% too large, but in a layer thinner than a V-HACD voxel.
    let (k, s) = add(data_obj("cow-chip.obj"));
    assert_eq!(k, ColliderKind::Hull, "a thin {s} m chip keeps its hull");
}

fn data_obj(name: &str) -> TriMesh {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name);
    let bytes = std::fs::read(&path).unwrap();
    shatter::mesh::parse(&path, &bytes, shatter::mesh::MeshFormat::Obj, |_| {
        Err(std::io::Error::other("no material libraries"))
    })
    .unwrap()
}

/// A NaN velocity injected into one body is caught by the next step: that
/// body is frozen (finite, disabled, reported with an error) and the others
/// move exactly as in a run without the injection.
#[test]
fn nan_velocity_is_quarantined_and_contained() {
    let run = |poison: bool| {
        let mut world = RigidWorld::new(&params()).unwrap();
        let frags = pebbles(4, 0.05, 9);
        let ids: Vec<BodyId> =
            world.add_fragments(0, &frags, 2400.0).unwrap().bodies.into_iter().map(Option::unwrap).collect();
        let mut poses = Vec::new();
        for k in 0..200 {
            if poison && k == 20 {
                world.set_velocity(ids[0], V3::new(f64::NAN, 0.0, 0.0), V3::zeros());
            }
            let r = world.step();
            if poison && k == 20 {
                assert_eq!(r.quarantined, vec![ids[0]]);
                assert!(
                    matches!(r.errors.as_slice(), [RigidError::NonFinite { body, .. }] if *body == ids[0])
                );
            } else {
                assert!(r.quarantined.is_empty(), "step {k}: {:?}", r.quarantined);
            }
            poses.push(
                ids.iter()
                    .map(|&id| (world.pose(id).unwrap(), world.center_of_mass(id).unwrap()))
                    .collect::<Vec<_>>(),
            );
            assert!(world.kinetic_energy().is_finite() && world.momentum().iter().all(|v| v.is_finite()));
        }
        (world, ids, poses)
    };
    let (_, _, reference) = run(false);
    let (world, ids, poisoned) = run(true);
    assert!(world.is_quarantined(ids[0]));
    let frozen = poisoned[20][0];
    for (k, step) in poisoned.iter().enumerate().skip(20) {
        assert_eq!(step[0], frozen, "quarantined body moved at step {k}");
        assert!(step[0].1.coords.iter().all(|v| v.is_finite()));
        for b in 1..ids.len() {
            assert_eq!(step[b], reference[k][b], "body {b} differs from the clean run at step {k}");
        }
    }
    // The others did fall meanwhile (the comparison is not vacuous).
    assert!(reference[199][1].1.z < reference[0][1].1.z - 0.01);
}

/// Two identical runs give bit-identical poses.
#[test]
fn identical_runs_are_bit_identical() {
    let run = || {
        let mut world = RigidWorld::new(&params()).unwrap();
        world
            .add_static_primitive(
                "table",
                &Isometry3::translation(0.0, 0.0, 0.1),
                &StaticShape::Box { size: [0.2, 0.2, 0.2] },
            )
            .unwrap();
        let mut frags = pebbles(30, 0.25, 21);
        for (k, f) in frags.iter_mut().enumerate() {
            f.motion.momentum = V3::new(((k % 3) as f64 - 1.0) * 1e-3, 0.0, -2e-3);
        }
        world.add_fragments(0, &frags, 2400.0).unwrap();
        let mut bits = Vec::new();
        for _ in 0..300 {
            world.step();
        }
        for id in world.bodies().collect::<Vec<_>>() {
            let p = world.pose(id).unwrap();
            bits.extend(p.translation.vector.iter().chain(p.rotation.coords.iter()).map(|v| v.to_bits()));
        }
        (bits, world.kinetic_energy())
    };
    let (a, ea) = run();
    let (b, eb) = run();
    assert_eq!(a.len(), 30 * 7);
    assert!(a == b, "runs differ");
    assert_eq!(ea.to_bits(), eb.to_bits());
}

/// A 5 cm cube dropped onto the ground reports one impact with the ground at
/// the landing speed, upward normal and an impulse of about m (1 + e) v;
/// resting contact afterwards reports none.
#[test]
fn impacts_report_fast_contacts_only() {
    let mut world = RigidWorld::new(&params()).unwrap();
    let drop = 0.2; // m of free fall
    let side = 0.05;
    let body = world.add_object(3, &cube(side, V3::new(0.0, 0.0, side / 2.0 + drop)), 2300.0, true).unwrap();
    let other =
        world.add_object(4, &cube(side, V3::new(0.3, 0.0, side / 2.0 + 0.002)), 2300.0, true).unwrap();
    let (m, _, _) = world.mass_properties(body).unwrap();
    let mut impacts = Vec::new();
    for _ in 0..480 {
        let r = world.step();
        impacts.extend(r.impacts);
    }
    assert!(!impacts.is_empty(), "no impact");
    let first = impacts[0];
    assert_eq!(first.body, body);
    assert!(matches!(first.other, Other::Static(s) if world.static_name(s) == Some("ground")));
    let v = (2.0 * 9.81 * drop).sqrt();
    assert!(rel(first.speed, v) < 0.05, "speed {} vs {v}", first.speed);
    assert!(first.normal.z > 0.99, "normal {}", first.normal);
    assert!(first.point.z.abs() < 0.003, "point {}", first.point);
    let e = world.params().restitution;
    assert!(
        rel(first.impulse, m * (1.0 + e) * v) < 0.35,
        "impulse {} vs {}",
        first.impulse,
        m * (1.0 + e) * v
    );
    // The cube set down 2 mm above the ground never hit faster than the threshold.
    assert!(impacts.iter().all(|i| i.body != other), "{impacts:?}");
    // All impacts are above the threshold, and happen in the first bounces only.
    assert!(impacts.iter().all(|i| i.speed > world.params().impact_speed));
    assert!(impacts.len() < 10, "{} impacts", impacts.len());
}

/// Beyond the budget the smallest fragments go, and their mass is reported.
#[test]
fn debris_budget_removes_the_smallest_and_reports_mass() {
    let p = RigidParams { max_fragments_per_object: 4, max_fragments: 6, ..RigidParams::default() };
    let mut world = RigidWorld::new(&p).unwrap();
    let mut all = pebbles(15, 0.1, 4);
    let second = all.split_off(10);
    let mass = |f: &shatter::fragments::Fragment| f.solid.unwrap().mass;
    let total: f64 = all.iter().map(mass).sum();
    let r = world.add_fragments(0, &all, 2400.0).unwrap();
    assert_eq!(r.bodies.iter().flatten().count(), 4);
    assert_eq!(r.removed.len(), 6);
    let mut sorted: Vec<f64> = all.iter().map(mass).collect();
    sorted.sort_by(|a, b| b.total_cmp(a));
    let kept: f64 = sorted[..4].iter().sum();
    assert!(rel(r.removed_mass, total - kept) < 1e-12);
    for (k, b) in r.bodies.iter().enumerate() {
        assert_eq!(b.is_some(), mass(&all[k]) >= sorted[3], "fragment {k}");
    }
    assert!(r.removed.iter().all(|x| x.reason == RemovalReason::ObjectBudget && x.body.is_none()));
    // A second object: the scene budget (6) makes the 2 largest of it join
    // only by evicting the smallest bodies of the scene when they are heavier.
    let r2 = world.add_fragments(1, &second, 2400.0).unwrap();
    assert!(world.len() <= 6);
    let given: f64 = second.iter().map(mass).sum();
    let in_world = |w: &RigidWorld| w.bodies().map(|id| w.mass_properties(id).unwrap().0).sum::<f64>();
    let accounted = in_world(&world) + r.removed_mass + r2.removed_mass;
    assert!(rel(accounted, total + given) < 1e-12, "mass lost: {accounted} vs {}", total + given);
    assert!(r2.removed.iter().any(|x| x.reason == RemovalReason::SceneBudget));
    // The smallest body left is heavier than everything removed for the scene budget.
    let smallest =
        world.bodies().map(|id| world.mass_properties(id).unwrap().0).fold(f64::INFINITY, f64::min);
    assert!(r2
        .removed
        .iter()
        .filter(|x| x.reason == RemovalReason::SceneBudget)
        .all(|x| x.mass <= smallest * (1.0 + 1e-12)));
    // The next step report carries the removed mass once.
    assert!(rel(world.step().removed_mass, r.removed_mass + r2.removed_mass) < 1e-12);
    assert_eq!(world.step().removed_mass, 0.0);
    assert!(rel(world.removed_mass(), r.removed_mass + r2.removed_mass) < 1e-12);
}

/// An unbroken object is one body, fixed or dynamic; removing it (to put its
/// fragments in) leaves the rest alone; bad inputs are typed errors.
#[test]
fn objects_static_scene_and_errors() {
    let mut world = RigidWorld::new(&params()).unwrap();
    let fixed = world.add_object(0, &cube(0.1, V3::new(0.0, 0.0, 0.3)), 1000.0, false).unwrap();
    let falling = world.add_object(1, &cube(0.02, V3::new(0.0, 0.0, 0.5)), 1000.0, true).unwrap();
    for _ in 0..240 {
        world.step();
    }
    // The dynamic cube landed on the fixed one (top at 0.35 m); the fixed one did not move.
    let z = world.center_of_mass(falling).unwrap().z;
    assert!((z - 0.36).abs() < 0.003, "z = {z}");
    let still = world.pose(fixed).unwrap();
    assert!(still.translation.vector.norm() < 1e-15 && still.rotation.angle() < 1e-15, "{still}");
    assert!(world.remove(fixed));
    assert!(!world.remove(fixed));
    for _ in 0..240 {
        world.step();
    }
    assert!(
        world.center_of_mass(falling).unwrap().z < 0.02,
        "fell to the ground once the object was removed"
    );
    // Errors.
    let open =
        TriMesh { triangles: cube(0.1, V3::zeros()).triangles[1..].to_vec(), ..cube(0.1, V3::zeros()) };
    assert!(matches!(world.add_object(2, &open, 1000.0, true), Err(RigidError::Mass { .. })));
    assert!(matches!(world.add_static_mesh("empty", &TriMesh::default()), Err(RigidError::Static { .. })));
    let bad = StaticShape::Sphere { radius: -1.0 };
    assert!(world.add_static_primitive("s", &Isometry3::identity(), &bad).is_err());
    assert!(matches!(RigidWorld::new(&RigidParams { dt: 0.0, ..params() }), Err(RigidError::Params(_))));
    let f = resting_fragment(0, cube(0.01, V3::zeros()), 1000.0).unwrap();
    assert!(matches!(world.add_fragment(0, &f, f64::NAN), Err(RigidError::Params(_))));
    assert!(matches!(world.add_ground(f64::INFINITY), Err(RigidError::Static { .. })));
    // A fragment without volume is reported, with its mass, not added.
    let mut flat = f.clone();
    flat.solid = None;
    for p in &mut flat.surface.positions {
        p.z = 0.0;
    }
    let r = world.add_fragment(0, &flat, 1000.0).unwrap();
    assert_eq!(r.bodies, vec![None]);
    assert_eq!((r.removed[0].reason, r.removed[0].mass), (RemovalReason::NoVolume, flat.mass));
    let msg = RigidWorld::new(&RigidParams { restitution: 2.0, ..params() }).err().unwrap().to_string();
    assert!(msg.starts_with("rigid: ") && msg.contains("restitution") && !msg.contains('\n'), "{msg}");
    // Static primitives along z (URDF): a 20 cm post standing on the ground.
    let id = world
        .add_static_primitive(
            "post",
            &Isometry3::translation(0.5, 0.0, 0.1),
            &StaticShape::Cylinder { radius: 0.02, length: 0.2 },
        )
        .unwrap();
    assert_eq!(world.static_name(id), Some("post"));
    let drop = world.add_object(5, &cube(0.01, V3::new(0.5, 0.0, 0.3)), 1000.0, true).unwrap();
    for _ in 0..240 {
        world.step();
    }
    let z = world.center_of_mass(drop).unwrap().z;
    assert!((z - 0.205).abs() < 0.003, "the cube rests on top of the post (z = 0.2 m): {z}");
}

/// A cube dropped onto another resting one: the pair gives one impact
/// record per body, with opposite normals and the same impulse and speed.
#[test]
fn body_body_impacts_come_in_pairs() {
    let mut world = RigidWorld::new(&params()).unwrap();
    let lower = world.add_object(0, &cube(0.05, V3::new(0.0, 0.0, 0.025)), 2300.0, true).unwrap();
    let upper =
        world.add_object(1, &cube(0.03, V3::new(0.005, 0.0, 0.05 + 0.015 + 0.1)), 2300.0, true).unwrap();
    let mut impacts = Vec::new();
    for _ in 0..240 {
        impacts.extend(world.step().impacts);
    }
    let down: Vec<_> = impacts.iter().filter(|i| i.body == upper && i.other == Other::Body(lower)).collect();
    let up: Vec<_> = impacts.iter().filter(|i| i.body == lower && i.other == Other::Body(upper)).collect();
    assert_eq!(down.len(), 1, "{impacts:?}");
    assert_eq!(up.len(), 1, "{impacts:?}");
    let (a, b) = (down[0], up[0]);
    assert_eq!((a.impulse, a.speed, a.point), (b.impulse, b.speed, b.point));
    assert_eq!(a.normal, -b.normal);
    assert!(a.normal.z > 0.99, "the upper cube is pushed up: {}", a.normal);
    let v = (2.0 * 9.81 * 0.1_f64).sqrt();
    assert!(rel(a.speed, v) < 0.05, "speed {} vs {v}", a.speed);
    assert!((a.point.z - 0.05).abs() < 0.003, "contact on the lower cube's top: {}", a.point);
    // The lower cube did not hit the ground (it was resting on it).
    assert!(impacts.iter().all(|i| !(i.body == lower && matches!(i.other, Other::Static(_)))));
}

/// A flat chip of the tile, landing spinning on a table mesh (a box of 12
/// triangles, the chip near the diagonal edge of the top face), stays on it.
/// Found in the bundled scene: with parry's internal-edge fix
/// (`TriMeshFlags::FIX_INTERNAL_EDGES`, two-sided or not) the chip's contacts
/// were dropped and it fell 2.9 cm into the 4 cm top in 13 steps; on a box
/// primitive, or on a finely gridded top, it rested.
#[test]
fn a_spinning_chip_stays_on_a_mesh_table() {
    let chip = data_obj("tile-chip.obj");
    let mut table = primitives::cuboid([1.2, 0.8, 0.04], &Default::default()).unwrap();
    table.transform(&Isometry3::translation(0.0, 0.0, 0.73));
    assert_eq!(table.triangles.len(), 12);
    let lowest = chip.positions.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
    assert!((lowest - 0.75).abs() < 5e-4, "the chip starts on the table top: {lowest} m");
    let mut world = RigidWorld::new(&params()).unwrap();
    world.add_static_mesh("table", &table).unwrap();
    let f = resting_fragment(0, chip, 2300.0).unwrap();
    let id = world.add_fragments(0, &[f], 2300.0).unwrap().bodies[0].unwrap();
    // Its velocity when the spring window handed it over.
    world.set_velocity(id, V3::new(-0.175, 0.232, -0.693), V3::new(-53.2, -21.3, -1.57));
    for step in 0..120 {
        world.step();
        let z = world.center_of_mass(id).unwrap().z;
        assert!(
            z > 0.75 - 1e-3,
            "step {step}: the chip's centre of mass is at z = {z} m, inside the table top"
        );
    }
}

/// Two fragments of one hit whose convex colliders start inside each other
/// (a square chip lying in the notch of an L-shaped piece, both 4 mm thick,
/// on the ground: the L's hull covers the notch) do not collide until they
/// have come apart: both stay on the ground instead of one being pushed
/// through the other's face. Then they collide again; and bodies added in
/// different steps, or with `sibling_overlap` infinite, are never graced.
#[test]
fn fragments_born_inside_each_other_are_graced_until_apart() {
    let t = 0.004;
    let s = 0.015;
    let run = |overlap: f64, separate_steps: bool| {
        let mut world = RigidWorld::new(&RigidParams { sibling_overlap: overlap, ..params() }).unwrap();
        let l = resting_fragment(0, l_prism(s, t, V3::zeros()), 2300.0).unwrap();
        let mut chip = primitives::cuboid([0.01, 0.01, t], &Default::default()).unwrap();
        chip.transform(&Isometry3::translation(1.5 * s, 1.75 * s, t / 2.0));
        let chip = resting_fragment(1, chip, 2300.0).unwrap();
        let (a, b, first);
        if separate_steps {
            a = world.add_fragments(0, &[l], 2300.0).unwrap().bodies[0].unwrap();
            world.step();
            b = world.add_fragments(0, &[chip], 2300.0).unwrap().bodies[0].unwrap();
            first = world.step();
        } else {
            let ids = world.add_fragments(0, &[l, chip], 2300.0).unwrap().bodies;
            (a, b) = (ids[0].unwrap(), ids[1].unwrap());
            first = world.step();
        }
        for _ in 0..240 {
            world.step();
        }
        let za = world.center_of_mass(a).unwrap().z;
        let zb = world.center_of_mass(b).unwrap().z;
        (world, a, b, first.sibling_overlaps, za, zb)
    };
    let (mut world, a, b, found, za, zb) = run(RigidParams::default().sibling_overlap, false);
    let hull = Some(ColliderKind::Hull);
    assert_eq!((world.collider_kind(a), world.collider_kind(b)), (hull, hull));
    assert_eq!(found, 1, "the chip starts inside the L's hull");
    assert_eq!(world.graced_pairs(), 1);
    for (what, z) in [("L", za), ("chip", zb)] {
        assert!((z - t / 2.0).abs() < 5e-4, "the {what} rests on the ground: centre at z = {z} m");
    }
    // Thrown up, out of the L's box: released; it lands on the L's hull.
    world.set_velocity(b, V3::new(0.0, 0.0, 1.5), V3::zeros());
    for _ in 0..10 {
        world.step();
    }
    assert_eq!(world.graced_pairs(), 0, "apart: released");
    for _ in 0..480 {
        world.step();
    }
    let z = world.center_of_mass(b).unwrap().z;
    // It lands on the L's hull over the notch (tilted, one edge on the
    // ground: measured 4.9 mm), not through it (2 mm).
    assert!(z > t / 2.0 + 1e-3, "released, the chip collides with the L again: centre at z = {z} m");

    for bad in [-1e-3, f64::NAN] {
        let msg =
            RigidWorld::new(&RigidParams { sibling_overlap: bad, ..params() }).err().unwrap().to_string();
        assert!(msg.contains("sibling_overlap"), "{msg}");
    }
    for (overlap, separate) in [(f64::INFINITY, false), (RigidParams::default().sibling_overlap, true)] {
        let (world, _, _, found, za, zb) = run(overlap, separate);
        assert_eq!((found, world.graced_pairs()), (0, 0), "overlap {overlap}, separate steps {separate}");
        // Not graced, the solver pushes the two apart through a face: the
        // L up onto the chip (measured: 1.1 mm), or the chip up onto the L
        // (5.5 mm); at rapier's softer ground contacts (60 Hz), the chip
        // down into the ground (1.4 mm).
        assert!(
            (za - t / 2.0).abs() > 4e-4 || (zb - t / 2.0).abs() > 4e-4,
            "overlap {overlap}, separate steps {separate}: L at z = {za} m, chip at z = {zb} m"
        );
    }
}

/// A graced pair is released when the two shapes are apart, not only their
/// boxes: a 6 mm chip born 2 mm inside the edge of a 6 cm plate turned by
/// 45 degrees (so its box is far larger than it), in free space, moves
/// 10 mm away from the edge (more than its own length), still inside the
/// plate's box, and is released; sent back, it collides with the plate
/// instead of passing into it. By boxes alone the pair stayed graced and
/// the chip went 12 mm into the plate.
#[test]
fn a_graced_chip_that_left_its_neighbour_collides_with_it_again() {
    let p = RigidParams { gravity: [0.0; 3], ground_height: None, ..params() };
    let mut world = RigidWorld::new(&p).unwrap();
    let turn = Isometry3::rotation(V3::z() * std::f64::consts::FRAC_PI_4);
    let diag = V3::new(1.0, 1.0, 0.0).normalize();
    let mut plate = primitives::cuboid([0.06, 0.06, 0.004], &Default::default()).unwrap();
    plate.transform(&turn);
    let mut chip = primitives::cuboid([0.006, 0.006, 0.004], &Default::default()).unwrap();
    chip.transform(&(Isometry3::translation(0.031 * diag.x, 0.031 * diag.y, 0.0) * turn));
    let frags = [resting_fragment(0, plate, 2300.0).unwrap(), resting_fragment(1, chip, 2300.0).unwrap()];
    let ids = world.add_fragments(0, &frags, 2300.0).unwrap().bodies;
    let (a, b) = (ids[0].unwrap(), ids[1].unwrap());
    assert_eq!(world.step().sibling_overlaps, 1, "the chip starts 2 mm inside the plate");
    // Touching at 33 mm (half the plate and half the chip).
    let gap =
        |w: &RigidWorld| (w.center_of_mass(b).unwrap() - w.center_of_mass(a).unwrap()).dot(&diag) - 0.033;
    world.set_velocity(b, diag * 0.1, V3::zeros());
    for _ in 0..4 {
        world.step();
    }
    assert_eq!(world.graced_pairs(), 1, "2 mm apart, less than its length: still graced");
    for _ in 0..26 {
        world.step();
    }
    assert!(gap(&world) > 0.0095, "the chip moved {} m clear of the edge", gap(&world));
    // Still inside the plate's box (+-42 mm along x and y).
    let c = world.center_of_mass(b).unwrap();
    assert!(c.x.abs().max(c.y.abs()) + 0.0043 < 0.042, "the chip left the plate's box: {c}");
    assert_eq!(world.graced_pairs(), 0, "apart: released");
    world.set_velocity(b, -diag * 0.1, V3::zeros());
    let mut closest = f64::INFINITY;
    for _ in 0..48 {
        world.step();
        closest = closest.min(gap(&world));
    }
    assert!(closest > -1e-3, "the chip went {} mm into the plate", -closest * 1e3);
    let (v, _) = world.velocity(a).unwrap();
    assert!(v.dot(&diag) < -1e-3, "the plate was not pushed: {v}");
}

/// With `debris_mass_ratio` 100, a heavy piece landing on a crumb of its
/// object (mass ratio over 1,000) settles through it onto the ground, and
/// the crumb stays where it lay. Always colliding, the crumb is pressed
/// into the ground: rapier's soft contacts are springs of stiffness
/// proportional to the lighter body's mass, so a light body under a heavy
/// one gives way in proportion to the mass ratio; by 1.1 mm at rapier's
/// 60 Hz ground contacts, less at the default 120 Hz. A block of
/// comparable mass still holds the slab up, and so does an intact object
/// whatever its mass.
#[test]
fn crumbs_far_lighter_than_a_piece_do_not_collide_with_it() {
    let density = 2300.0;
    // Drops an 8 x 8 x 2.5 cm slab (368 g) from 1 cm onto a box of `under`
    // (m) resting on the ground; returns, after 2 s, the centre heights of
    // the slab and of the box, and the lowest the box's bottom went.
    let run_at = |hz: f64, ratio: f64, under: [f64; 3], as_object: bool| {
        let debris_mass_ratio = ratio.is_finite().then_some(ratio);
        let p = RigidParams { debris_mass_ratio, static_contact_frequency: hz, ..params() };
        let mut world = RigidWorld::new(&p).unwrap();
        let mut low = primitives::cuboid(under, &Default::default()).unwrap();
        low.transform(&Isometry3::translation(0.0, 0.0, under[2] / 2.0));
        let b = if as_object {
            world.add_object(0, &low, density, true).unwrap()
        } else {
            let f = resting_fragment(1, low, density).unwrap();
            world.add_fragments(0, &[f], density).unwrap().bodies[0].unwrap()
        };
        for _ in 0..10 {
            world.step();
        }
        let mut slab = primitives::cuboid([0.08, 0.08, 0.025], &Default::default()).unwrap();
        slab.transform(&Isometry3::translation(0.0, 0.0, under[2] + 0.01 + 0.0125));
        let slab = resting_fragment(0, slab, density).unwrap();
        let a = world.add_fragments(0, &[slab], density).unwrap().bodies[0].unwrap();
        let mut bottom = f64::INFINITY;
        for _ in 0..480 {
            world.step();
            bottom = bottom.min(world.center_of_mass(b).unwrap().z - under[2] / 2.0);
        }
        (world.center_of_mass(a).unwrap().z, world.center_of_mass(b).unwrap().z, bottom)
    };
    let run = |ratio, under, as_object| {
        run_at(RigidParams::default().static_contact_frequency, ratio, under, as_object)
    };
    let crumb = [0.006, 0.006, 0.004];
    assert_eq!(RigidParams::default().debris_mass_ratio, None, "off by default");
    let ratio = 100.0;
    assert!(0.08 * 0.08 * 0.025 / crumb.iter().product::<f64>() > 10.0 * ratio, "a crumb by the ratio");
    let (za, zb, bottom) = run(ratio, crumb, false);
    assert!((za - 0.0125).abs() < 5e-4, "the slab rests on the ground through the crumb: centre at {za} m");
    assert!(
        (zb - 0.002).abs() < 2e-4 && bottom > -2e-4,
        "the crumb stays on the ground: centre at {zb} m, its bottom down to {bottom} m"
    );
    // Always colliding, the crumb is pressed into the ground: at rapier's
    // 60 Hz (measured: its bottom down to -1.1 mm, ending 0.8 mm deep), and
    // about half of that at the default 120 Hz (down to -0.6 mm, ending
    // 0.2 mm deep).
    let (_, zb, bottom) = run_at(60.0, f64::INFINITY, crumb, false);
    assert!(
        bottom < -5e-4 && zb < 0.002 - 5e-4,
        "always colliding: crumb at {zb} m, bottom down to {bottom} m"
    );
    let (_, zb, bottom) = run(f64::INFINITY, crumb, false);
    assert!(
        bottom > -8e-4 && zb > 0.002 - 3e-4,
        "default contacts: crumb at {zb} m, bottom down to {bottom} m"
    );
    // A block of a tenth of the slab's mass holds it up (sunk into it by a
    // few millimetres: the same softness); so does an intact object, even
    // where a fragment of its mass would be debris (ratio 5).
    let block = [0.04, 0.04, 0.01];
    for (ratio, as_object) in [(ratio, false), (5.0, true)] {
        let (za, _, _) = run(ratio, block, as_object);
        assert!(
            za > 0.0125 + 0.004,
            "ratio {ratio}, object {as_object}: the slab lies on the block: at {za} m"
        );
    }
    let (za, zb, _) = run(5.0, block, false);
    assert!(
        (za - 0.0125).abs() < 5e-4 && (zb - 0.005).abs() < 2e-4,
        "ratio 5: the block is debris to the slab: slab at {za} m, block at {zb} m"
    );
    for bad in [0.5, f64::NAN, f64::INFINITY] {
        let p = RigidParams { debris_mass_ratio: Some(bad), ..params() };
        let msg = RigidWorld::new(&p).err().unwrap().to_string();
        assert!(msg.contains("debris_mass_ratio"), "{msg}");
    }
}
