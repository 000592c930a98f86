//! Active regions of the spring stage: held points stay put, the region is
//! exact until the disturbance reaches its border, it grows no faster than
//! c t + margin, and it keeps mass, momentum, the fracture invariants and
//! determinism.

use shatter::{
    app::fracture_bench::tile,
    config::{Config, Material},
    geom::{P3, V3},
    pipeline::{ActiveRegion, Breakable, Resolution, Setup},
    shell::ShellParams,
    springs::{Layers, Loads},
};

fn ceramic() -> Material {
    Config::builtin().materials.get("ceramic_tile", "test").unwrap().clone()
}

/// The 20 cm ceramic tile of the convergence study, `cells` per side.
fn tile_object(cells: u32, region: Option<ActiveRegion>, layers: Layers) -> Breakable {
    let mut setup = Setup {
        resolution: Resolution::Input,
        shell: ShellParams { thickness: 0.008, ..Default::default() },
        layers: Some(layers),
        active_region: region,
        ..Default::default()
    };
    setup.fracture.check_invariants = true;
    Breakable::new(&tile(cells).unwrap(), &ceramic(), &setup).unwrap()
}

fn hit(j: f64, duration: f64) -> Loads {
    Loads::impulse([0.0, 0.0, 0.0], [0.0, 0.0, -j], 0.01, duration)
}

/// Runs `n` substeps.
fn substeps(b: &mut Breakable, loads: &Loads, n: usize) {
    for _ in 0..n {
        let h = b.max_substep();
        b.advance(h, loads).unwrap();
    }
}

#[test]
fn held_points_do_not_move_and_get_no_force() {
    // Anchored (no recoil): held points stay exactly where they are.
    let region = ActiveRegion { recoil: false, ..Default::default() };
    let mut b = tile_object(24, Some(region), Layers::One);
    let loads = hit(0.05, 1e-4);
    substeps(&mut b, &loads, 40);
    let r = b.sim.region().expect("a region");
    let n = b.sim.model.points;
    assert!(r.active_points() > 0 && r.active_points() < n, "{} of {n} active", r.active_points());
    let mut held = 0;
    for i in 0..n {
        if !r.active[i] {
            held += 1;
            assert_eq!(b.sim.state.x[i], b.sim.model.rest[i], "held point {i} moved");
            assert_eq!(b.sim.state.v[i], V3::zeros(), "held point {i} got a velocity");
        }
    }
    assert!(held > 0);
    // The active ones did move.
    let moved = (0..n).filter(|&i| r.active[i] && b.sim.state.x[i] != b.sim.model.rest[i]).count();
    assert!(moved > 0);
}

#[test]
fn with_recoil_the_held_part_moves_as_one_rigid_body() {
    let mut b = tile_object(24, Some(ActiveRegion::default()), Layers::One);
    let loads = hit(0.05, 1e-4);
    substeps(&mut b, &loads, 40);
    let r = b.sim.region().unwrap();
    let held: Vec<usize> = (0..b.sim.model.points).filter(|&i| !r.active[i]).collect();
    assert!(!held.is_empty());
    let v0 = b.sim.state.v[held[0]];
    let d0 = b.sim.state.x[held[0]] - b.sim.model.rest[held[0]];
    assert!(v0 != V3::zeros(), "the held part should recoil");
    for &i in &held {
        assert_eq!(b.sim.state.v[i], v0, "held point {i} has its own velocity");
        let d = b.sim.state.x[i] - b.sim.model.rest[i];
        assert!((d - d0).norm() <= 1e-9 * d0.norm(), "held point {i} moved differently: {d:?} vs {d0:?}");
    }
    // Linear momentum is the part of the impulse given so far (no gravity;
    // it is spread evenly over 1e-4 s), exactly up to rounding.
    let given = 0.05 * (b.sim.state.time / 1e-4).min(1.0);
    let p = b.sim.momentum();
    assert!((p - V3::new(0.0, 0.0, -given)).norm() <= 1e-12 * 0.05, "momentum {p:?}, given {given}");
}

#[test]
fn a_region_run_equals_the_full_run_bit_for_bit_until_the_wave_reaches_its_border() {
    // Margin 8 edges: the explicit scheme moves a disturbance at most one
    // spring per substep, so for the first few substeps nothing outside the
    // initial region moves in the full run either.
    let region = ActiveRegion { margin_edges: 8.0, ..Default::default() };
    for layers in [Layers::One, Layers::Two] {
        let mut full = tile_object(32, None, layers);
        let mut part = tile_object(32, Some(region), layers);
        let loads = hit(0.05, 0.0);
        for step in 0..4 {
            substeps(&mut full, &loads, 1);
            substeps(&mut part, &loads, 1);
            assert_eq!(
                full.sim.state.x, part.sim.state.x,
                "{layers:?}: positions differ after substep {step}"
            );
            assert_eq!(
                full.sim.state.v, part.sim.state.v,
                "{layers:?}: velocities differ after substep {step}"
            );
        }
        let r = part.sim.region().unwrap();
        assert!(r.active_springs() < part.sim.model.a.len(), "{layers:?}: the region covers everything");
    }
}

#[test]
fn a_region_covering_the_object_is_the_full_simulation_through_fracture() {
    // Margin larger than the tile: every point active at the hit; the
    // springs are evaluated in the same order, so the whole run, splits
    // included, is bit-identical.
    let region = ActiveRegion { margin: 1.0, ..Default::default() };
    let mut full = tile_object(16, None, Layers::One);
    let mut part = tile_object(16, Some(region), Layers::One);
    let loads = hit(2.0, 1e-4);
    for _ in 0..10 {
        full.advance(2e-5, &loads).unwrap();
        part.advance(2e-5, &loads).unwrap();
    }
    assert!(full.fracture.stats.splits > 0, "the hit should crack the tile");
    assert_eq!(full.fracture.events, part.fracture.events);
    assert_eq!(full.sim.state.x, part.sim.state.x);
    assert_eq!(full.sim.state.v, part.sim.state.v);
}

#[test]
fn the_region_grows_no_faster_than_the_wave_speed_bound() {
    // A slow wave-speed estimate (200 m/s instead of 4.7 km/s) so that the
    // bound, not the strain, limits the growth.
    let region = ActiveRegion { wave_speed: Some(200.0), margin_edges: 2.0, ..Default::default() };
    let mut b = tile_object(32, Some(region), Layers::One);
    let loads = hit(0.5, 1e-4);
    let params = b.sim.region().unwrap().params;
    let mut last = 0;
    let mut grew = 0;
    for _ in 0..30 {
        b.advance(5e-6, &loads).unwrap();
        let r = b.sim.region().unwrap();
        let t = b.sim.state.time;
        let seed = r.seeds[0];
        for i in 0..b.sim.model.outer {
            if r.active[i] {
                let d = (b.sim.model.rest[i] - P3::from(seed.point)).norm();
                let bound = params.wave_speed * (t - seed.time) + params.margin;
                assert!(
                    d <= bound * (1.0 + 1e-12),
                    "point {i} at {d} m is active, bound {bound} m at t = {t} s"
                );
            }
        }
        if r.active_points() > last {
            grew += 1;
        }
        last = r.active_points();
    }
    assert!(grew >= 5, "the region should keep growing ({grew} growth steps)");
    assert!(last < b.sim.model.points, "the bound should still hold some points");
}

#[test]
fn a_region_run_keeps_mass_momentum_and_the_fracture_invariants() {
    // Anchored, so that the momentum balance has to account for what the
    // held part absorbed (with recoil it is plain momentum: the test above).
    let region = ActiveRegion { recoil: false, ..Default::default() };
    let mut b = tile_object(24, Some(region), Layers::One);
    let m0 = b.sim.model.total_mass();
    let j = 2.0;
    let loads = hit(j, 1e-4);
    for _ in 0..20 {
        b.advance(2e-5, &loads).unwrap();
        b.fracture.check(&b.sim).unwrap();
    }
    assert!(b.fracture.stats.splits > 0, "the hit should crack the tile");
    let m1 = b.sim.model.total_mass();
    assert!((m1 - m0).abs() <= 1e-12 * m0, "mass {m0} -> {m1}");
    // After the impulse (1e-4 s) the momentum (no gravity) is the impulse,
    // less what the held part absorbed through the border springs.
    let r = b.sim.region().unwrap();
    let p = b.sim.momentum() + r.absorbed;
    assert!((p - V3::new(0.0, 0.0, -j)).norm() <= 1e-12 * j, "momentum {p:?}");
    assert!(r.absorbed.norm() < 1e-4 * j, "absorbed {:?}", r.absorbed);
    // Splits only inside the region, and new points are active.
    let r = b.sim.region().unwrap();
    for e in &b.fracture.events {
        assert!(r.active[e.vertex as usize] && r.active[e.new_vertex as usize]);
    }
}

#[test]
fn region_runs_are_deterministic() {
    let run = || {
        let mut b = tile_object(24, Some(ActiveRegion::default()), Layers::One);
        let loads = hit(2.0, 1e-4);
        for _ in 0..15 {
            b.advance(2e-5, &loads).unwrap();
        }
        let r = b.sim.region().unwrap();
        (b.sim.state.x.clone(), b.sim.state.v.clone(), b.fracture.events.clone(), r.springs().to_vec())
    };
    let (a, b) = (run(), run());
    assert_eq!(a.0, b.0);
    assert_eq!(a.1, b.1);
    assert_eq!(a.2, b.2);
    assert_eq!(a.3, b.3);
}

#[test]
fn loads_the_region_does_not_model_dissolve_it() {
    let mut b = tile_object(16, Some(ActiveRegion::default()), Layers::One);
    let mut loads = hit(0.05, 1e-4);
    loads.forces.push((0, V3::new(0.0, 0.0, 1.0)));
    b.advance(1e-5, &loads).unwrap();
    let r = b.sim.region().unwrap();
    assert!(r.dissolved);
    assert_eq!(r.active_points(), b.sim.model.points);
    assert_eq!(r.active_springs(), b.sim.model.a.len());
}
