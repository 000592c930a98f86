//! Fracture stage: vertex-split invariants (property tests with random split
//! sequences), mass and momentum through splits, determinism, the thickness
//! effect, and the `shatter fracture` command.

use proptest::prelude::*;
use shatter::{
    config::{Config, Material},
    fracture::{components::Components, split, Fracture, FractureParams, Mode},
    fragments,
    geom::{P3, V3},
    mesh::{primitives, TriMesh},
    pipeline::{Breakable, Resolution, Setup},
    shell::{self, ShellParams},
    springs::{self, Layers, Loads, Simulator, SpringParams},
};

use crate::common::{run, shatter};

fn material(name: &str) -> Material {
    Config::builtin().materials.get(name, "test").unwrap().clone()
}

/// A small LCG for test randomness (seeded).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn unit(&mut self) -> V3 {
        loop {
            let v = V3::new(2.0 * self.next() - 1.0, 2.0 * self.next() - 1.0, 2.0 * self.next() - 1.0);
            let n = v.norm();
            if n > 0.1 && n <= 1.0 {
                return v / n;
            }
        }
    }
}

fn object(mesh: &TriMesh, thickness: f64, layers: Layers, mode: Mode) -> (Simulator, Fracture) {
    let sh = shell::build(mesh, &ShellParams { thickness, ..Default::default() }).unwrap();
    let mat = material("porcelain");
    let model = springs::build(&sh, &mat, &SpringParams { layers, ..Default::default() }).unwrap();
    let sim = Simulator::new(model, Default::default());
    let params = FractureParams { mode, check_invariants: true, ..Default::default() };
    let fr = Fracture::new(&sim, &sh, &mat, &params).unwrap();
    (sim, fr)
}

/// Same partition of the triangles (labels may differ).
fn same_partition(a: &Components, b: &Components) -> bool {
    if a.count != b.count || a.label.len() != b.label.len() {
        return false;
    }
    let mut map = vec![u32::MAX; a.count as usize];
    for (la, lb) in a.label.iter().zip(&b.label) {
        let m = &mut map[*la as usize];
        if *m == u32::MAX {
            *m = *lb;
        } else if *m != *lb {
            return false;
        }
    }
    true
}

fn momentum(sim: &Simulator) -> (V3, f64) {
    let mut p = V3::zeros();
    let mut scale = 0.0;
    for i in 0..sim.model.points {
        p += sim.state.v[i] * sim.model.mass[i];
        scale += sim.state.v[i].norm() * sim.model.mass[i];
    }
    (p, scale)
}

fn random_split_sequence(mesh: &TriMesh, layers: Layers, seed: u64, splits: usize, remesh: bool) {
    let (mut sim, mut fr) = object(mesh, 0.004, layers, Mode::Fine);
    fr.params.remesh = remesh;
    let tris0 = sim.model.triangles.len();
    let mut rng = Lcg(seed);
    for v in sim.state.v.iter_mut() {
        *v = rng.unit() * 3.0;
    }
    let m0 = sim.model.total_mass();
    let (p0, scale) = momentum(&sim);
    let mut done = 0;
    for _ in 0..4 * splits {
        if done == splits {
            break;
        }
        let outer: Vec<u32> =
            (0..sim.model.points as u32).filter(|&p| sim.model.surface[p as usize]).collect();
        let v = outer[(rng.next() * outer.len() as f64) as usize % outer.len()];
        let n = rng.unit();
        if split::split_vertex(&mut fr, &mut sim, v, n).is_none() {
            continue;
        }
        done += 1;
        sim.topology_changed();
        fr.check(&sim).unwrap_or_else(|e| panic!("after split {done}: {e}"));
        let m = sim.model.total_mass();
        assert!((m - m0).abs() <= 1e-12 * m0, "mass {m} vs {m0}");
        let (p, _) = momentum(&sim);
        assert!((p - p0).norm() <= 1e-12 * scale, "momentum drift {:e}", (p - p0).norm());
        // Components kept incrementally agree with a fresh labelling.
        let fresh = Components::new(&sim.model.triangles, &incidence(&sim));
        assert!(same_partition(&fr.components, &fresh), "components differ after split {done}");
    }
    assert!(done > splits / 2, "only {done} splits were possible");
    if remesh {
        assert!(
            fr.stats.remeshed > 0 && sim.model.triangles.len() > tris0,
            "re-meshing never cut an element"
        );
    } else {
        assert_eq!(sim.model.triangles.len(), tris0);
    }
    // Every fragment is a closed surface whose masses add up.
    let frags = fragments::extract(&fr, &sim, 2400.0, fragments::Placement::Rigid);
    let total: f64 = frags.iter().map(|f| f.mass).sum();
    assert!((total - m0).abs() <= 1e-12 * m0);
    for f in &frags {
        assert!(f.solid.is_some(), "fragment {} is not a closed solid", f.id);
    }
}

fn incidence(sim: &Simulator) -> Vec<Vec<u32>> {
    let mut vt = vec![vec![]; sim.model.points];
    for (t, tri) in sim.model.triangles.iter().enumerate() {
        for &v in tri {
            vt[v as usize].push(t as u32);
        }
    }
    vt
}

fn sphere() -> TriMesh {
    let mut m = primitives::icosphere(2);
    for p in &mut m.positions {
        *p = P3::from(p.coords * 0.05);
    }
    m
}

fn plate(n: u32) -> TriMesh {
    primitives::plate([0.2, 0.2], [n, n]).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// Random split sequences keep the mesh manifold, the S/S' pairing, the
    /// total mass and momentum, and the component labels.
    #[test]
    fn random_splits_keep_invariants(seed in any::<u64>(), closed in any::<bool>(), two in any::<bool>()) {
        let mesh = if closed { sphere() } else { plate(6) };
        let layers = if two { Layers::Two } else { Layers::One };
        random_split_sequence(&mesh, layers, seed, 60, true);
        random_split_sequence(&mesh, layers, seed, 60, false);
    }
}

/// Splitting every vertex until no vertex can be split leaves one fragment
/// per triangle, each closed.
#[test]
fn exhaustive_splits_give_single_triangles() {
    let (mut sim, mut fr) = object(&plate(3), 0.004, Layers::Two, Mode::Fine);
    // Without re-meshing: every split then only divides existing elements.
    fr.params.remesh = false;
    let mut rng = Lcg(7);
    loop {
        let mut any = false;
        for v in 0..sim.model.points as u32 {
            if sim.model.surface[v as usize]
                && split::split_vertex(&mut fr, &mut sim, v, rng.unit()).is_some()
            {
                any = true;
            }
        }
        if !any {
            break;
        }
    }
    sim.topology_changed();
    fr.check(&sim).unwrap();
    assert_eq!(fr.components.count as usize, sim.model.triangles.len());
    let frags = fragments::extract(&fr, &sim, 2400.0, fragments::Placement::Rigid);
    assert_eq!(frags.len(), 18);
    for f in &frags {
        // A triangular prism: 2 caps + 3 side quads.
        assert_eq!(f.surface.triangles.len(), 8);
        let s = f.solid.expect("closed prism");
        assert!(s.volume > 0.0);
    }
}

fn tile_setup(thickness: f64, mode: Mode, seed: u64) -> Setup {
    let mut s = Setup {
        resolution: Resolution::Input,
        shell: ShellParams { thickness, ..Default::default() },
        ..Default::default()
    };
    s.fracture.mode = mode;
    s.fracture.seed = seed;
    s.fracture.check_invariants = true;
    s
}

fn hit(j: f64) -> Loads {
    Loads::impulse([0.0, 0.0, 0.0], [0.0, 0.0, -j], 0.0, 0.0)
}

/// Runs a fracture of the 20 cm plate; checks mass, momentum and the
/// incrementally updated stable step through every fracture pass; returns
/// the object.
fn run_plate(mesh: &TriMesh, setup: &Setup, j: f64, time: f64) -> Breakable {
    run_plate_under(mesh, setup, &hit(j), time)
}

/// [`run_plate`] under `loads`.
fn run_plate_under(mesh: &TriMesh, setup: &Setup, loads: &Loads, time: f64) -> Breakable {
    let mat = material("ceramic_tile");
    let mut obj = Breakable::new(mesh, &mat, setup).unwrap();
    let m0 = obj.sim.model.total_mass();
    while obj.sim.state.time < time {
        let h = obj.max_substep();
        obj.sim.step(h, loads).unwrap();
        let (p0, scale) = momentum(&obj.sim);
        obj.fracture.apply(&mut obj.sim).unwrap();
        let (p1, _) = momentum(&obj.sim);
        assert!((p1 - p0).norm() <= 1e-12 * scale.max(1e-300), "momentum changed by a split");
        let m = obj.sim.model.total_mass();
        assert!((m - m0).abs() <= 1e-12 * m0);
        assert!(obj.sim.state.x.iter().all(|x| x.coords.iter().all(|c| c.is_finite())));
        // The limit the simulator updates point by point after splits is
        // the one a full computation gives, bit for bit.
        assert_eq!(obj.sim.critical_dt(), obj.sim.model.critical_dt(), "at {} s", obj.sim.state.time);
    }
    obj
}

#[test]
fn plate_breaks_with_invariants_in_every_mode() {
    let mesh = plate(12);
    for mode in [Mode::Fine, Mode::Coarse, Mode::Large] {
        // A blow spread over 2 cm and 0.2 ms: a point impulse in one
        // substep puts its energy into the highest modes, and whether it
        // breaks the plate then depends on the step itself.
        let blow = Loads::impulse([0.0, 0.0, 0.0], [0.0, 0.0, -3.0], 0.02, 2e-4);
        let mut obj = run_plate_under(&mesh, &tile_setup(0.008, mode, 3), &blow, 0.002);
        let frags = obj.fragments();
        assert!(obj.fracture.stats.splits > 0, "{mode:?}: no split");
        assert!(frags.len() > 1, "{mode:?}: did not break");
        if mode == Mode::Large {
            assert!(obj.fracture.stats.extended > 0, "large mode extended no crack");
        }
        let total: f64 = frags.iter().map(|f| f.mass).sum();
        assert!((total - obj.sim.model.total_mass()).abs() < 1e-12 * total);
    }
}

#[test]
fn same_seed_same_fragments_other_seed_other_cracks() {
    let mesh = plate(12);
    let go = |seed| {
        let mut o = run_plate(&mesh, &tile_setup(0.008, Mode::Coarse, seed), 0.5, 0.002);
        let f = o.fragments();
        let masses: Vec<u64> = f.iter().map(|f| f.mass.to_bits()).collect();
        let events: Vec<(u32, u32, u64)> =
            o.fracture.events.iter().map(|e| (e.vertex, e.spring, e.normal[0].to_bits())).collect();
        let xs: Vec<u64> = o.sim.state.x.iter().flat_map(|x| x.coords.iter().map(|c| c.to_bits())).collect();
        (masses, events, xs)
    };
    let a = go(11);
    let b = go(11);
    assert_eq!(a, b, "same seed must give bit-identical results");
    let c = go(12);
    assert_ne!(a.1, c.1, "another seed must give other cracks");
}

/// The smallest impulse (N*s) that makes any split within `time`, by bisection.
fn breaking_impulse(mesh: &TriMesh, thickness: f64, time: f64) -> f64 {
    let mat = material("ceramic_tile");
    let breaks = |j: f64| {
        let mut setup = tile_setup(thickness, Mode::Coarse, 1);
        setup.fracture.check_invariants = false;
        let mut obj = Breakable::new(mesh, &mat, &setup).unwrap();
        let loads = hit(j);
        while obj.sim.state.time < time {
            let r = obj.advance(time / 20.0, &loads).unwrap();
            if r.splits > 0 {
                return true;
            }
        }
        false
    };
    let (mut lo, mut hi) = (1e-4, 1e-4);
    while !breaks(hi) {
        lo = hi;
        hi *= 2.0;
        assert!(hi < 1e3, "never breaks");
    }
    for _ in 0..10 {
        let mid = (lo * hi).sqrt();
        if breaks(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

/// Paper 4.1, Figure 3: a thicker shell of the same material needs a larger
/// impulse to break.
#[test]
fn thicker_shells_need_larger_impulses() {
    let mesh = plate(8);
    let thin = breaking_impulse(&mesh, 0.004, 0.001);
    let thick = breaking_impulse(&mesh, 0.008, 0.001);
    assert!(thick > 1.3 * thin, "thin {thin} N*s, thick {thick} N*s");
}

/// A temporary directory holding `plate(n)` as plate.obj, and that file.
fn plate_file(n: u32) -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let obj = dir.path().join("plate.obj");
    std::fs::write(&obj, shatter::app::output::obj_text(&plate(n), "test plate")).unwrap();
    (dir, obj)
}

#[test]
fn fracture_command_writes_fragments() {
    let (dir, obj) = plate_file(10);
    let out = dir.path().join("out");
    let mut c = shatter();
    c.args(["fracture", obj.to_str().unwrap(), "--material", "ceramic_tile", "--thickness", "0.008"]);
    c.args(["--impulse", "0,0,-0.5", "--at", "0,0,0.01", "--time", "0.002", "--mode", "fine", "--seed", "4"]);
    c.args(["--out", out.to_str().unwrap()]);
    let (code, stdout, stderr) = run(c);
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(stdout.lines().count(), 1, "one line of summary: {stdout}");
    assert!(stdout.contains("fragments"), "{stdout}");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("fracture.json")).unwrap()).unwrap();
    let frags = r["fragments"].as_array().unwrap();
    assert!(frags.len() > 1, "{stdout}");
    let total: f64 = frags.iter().map(|f| f["mass"].as_f64().unwrap()).sum();
    let mass = r["mass"].as_f64().unwrap();
    assert!((total - mass).abs() < 1e-12 * mass);
    for f in frags {
        assert!(out.join(f["file"].as_str().unwrap()).is_file());
        for k in ["centroid", "linear_velocity", "angular_velocity", "bbox", "volume", "triangles"] {
            assert!(!f[k].is_null(), "missing {k}");
        }
    }
    assert!(r["splits"].as_u64().unwrap() > 0);
    assert!(r["times"]["springs_s"].as_f64().unwrap() > 0.0);
}

/// `shatter --config F fracture` prepares the object with F's
/// `session.world.setup`, as the world does (here: no selective mass
/// scaling), and the command's options still override it (`--mode`).
#[test]
fn fracture_command_takes_the_configured_setup() {
    let (dir, obj) = plate_file(6);
    let cfg = dir.path().join("c.yaml");
    std::fs::write(&cfg, "session:\n  world:\n    setup:\n      springs:\n        added_mass: 0.0\n      fracture:\n        mode: coarse\n")
        .unwrap();
    let report = |config: Option<&std::path::Path>, out: &str| {
        let out = dir.path().join(out);
        let mut c = shatter();
        if let Some(f) = config {
            c.args(["--config", f.to_str().unwrap()]);
        }
        c.args(["fracture", obj.to_str().unwrap(), "--material", "ceramic_tile", "--thickness", "0.008"]);
        c.args([
            "--impulse",
            "0,0,-0.5",
            "--at",
            "0,0,0.01",
            "--time",
            "0.0002",
            "--mode",
            "fine",
            "--no-cache",
        ]);
        c.args(["--out", out.to_str().unwrap()]);
        let (code, _, stderr) = run(c);
        assert_eq!(code, 0, "{stderr}");
        let r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("fracture.json")).unwrap()).unwrap();
        r
    };
    let default = report(None, "default");
    let configured = report(Some(&cfg), "configured");
    assert!(default["mass_scaling"]["added"].as_f64().unwrap() > 0.0, "{}", default["mass_scaling"]);
    assert_eq!(configured["mass_scaling"]["added"].as_f64(), Some(0.0), "{}", configured["mass_scaling"]);
    assert_eq!(configured["mode"], "fine", "the option overrides the configured mode");
}

#[test]
fn fracture_command_rejects_unknown_material() {
    let (dir, obj) = plate_file(2);
    let mut c = shatter();
    c.args(["fracture", obj.to_str().unwrap(), "--material", "unobtainium", "--impulse", "0,0,-1"]);
    c.args(["--at", "0,0,0", "--out", dir.path().join("o").to_str().unwrap()]);
    let (code, _, stderr) = run(c);
    assert_eq!(code, 2, "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("unobtainium") && stderr.contains("porcelain"), "{stderr}");
    assert!(!dir.path().join("o").exists(), "nothing written");
}

/// Mean distance (m) from the splitting plane of the vertices a crack runs
/// through, walking it from the plate's centre along a plane not aligned
/// with the tessellation.
fn crack_deviation(remesh: bool) -> (f64, usize) {
    let (mut sim, mut fr) = object(&plate(12), 0.004, Layers::One, Mode::Large);
    fr.params.remesh = remesh;
    let n = V3::new(1.0, 0.37, 0.0).normalize();
    let x0 = P3::origin();
    let v0 = (0..sim.model.points as u32)
        .min_by(|&a, &b| {
            (sim.state.x[a as usize] - x0).norm().total_cmp(&(sim.state.x[b as usize] - x0).norm())
        })
        .unwrap();
    let first = split::split_vertex(&mut fr, &mut sim, v0, n).unwrap();
    let mut crack = vec![v0];
    for &tip in &first.crack_ends[..first.ends] {
        let mut w = tip;
        for _ in 0..40 {
            crack.push(w);
            let Some(r) = split::split_vertex(&mut fr, &mut sim, w, n) else { break };
            let Some(&next) = r.crack_ends[..r.ends].first() else { break };
            w = next;
        }
    }
    sim.topology_changed();
    fr.check(&sim).unwrap();
    let dev =
        crack.iter().map(|&c| (sim.state.x[c as usize] - x0).dot(&n).abs()).sum::<f64>() / crack.len() as f64;
    (dev, crack.len())
}

/// Local re-meshing (paper 4.2.3): cracks follow the splitting plane in a
/// straight line instead of zig-zagging along the tessellation.
#[test]
fn remeshing_makes_cracks_straight() {
    let (plain, n_plain) = crack_deviation(false);
    let (straight, n_straight) = crack_deviation(true);
    let cell = 0.2 / 12.0;
    assert!(n_plain > 8 && n_straight > 8, "cracks too short: {n_plain}, {n_straight}");
    eprintln!("plain {plain} m ({n_plain} vertices), re-meshed {straight} m ({n_straight})");
    assert!(straight < 0.25 * cell, "re-meshed crack strays {straight} m from its plane");
    assert!(plain > 3.0 * straight, "plain {plain} m vs re-meshed {straight} m");
}

#[test]
fn a_plate_with_area_and_volume_terms_breaks_and_no_term_spans_a_crack() {
    // Two layers with Teschner's terms at the material's moduli: the plate
    // still breaks (at a larger impulse than the springs alone need: the
    // terms stiffen it), masses and momentum hold through every pass (run_plate),
    // and after the splits every term lies within one piece, so no term
    // holds two fragments together.
    let mesh = plate(12);
    let mut setup = tile_setup(0.008, Mode::Coarse, 3);
    setup.layers = Some(Layers::Two);
    setup.springs.area_stiffness = 1.0;
    setup.springs.volume_stiffness = 1.0;
    let mut obj = run_plate(&mesh, &setup, 6.0, 0.002);
    let frags = obj.fragments();
    assert!(frags.len() > 1, "did not break");
    let (sim, fr) = (&obj.sim, &obj.fracture);
    let t = &sim.model.terms;
    assert_eq!(t.areas.len(), 2 * sim.model.triangles.len());
    assert_eq!(t.volumes.len() + t.thin, 3 * sim.model.triangles.len());
    let mut piece = vec![u32::MAX; sim.model.points];
    for (k, tri) in sim.model.triangles.iter().enumerate() {
        for &p in tri {
            piece[p as usize] = fr.components.label[k];
        }
    }
    for p in 0..sim.model.points {
        if piece[p] == u32::MAX {
            piece[p] = piece[fr.outer_of[p] as usize];
        }
    }
    let spans = |pts: &[u32]| pts.iter().any(|&p| piece[p as usize] != piece[pts[0] as usize]);
    assert!(!t.areas.iter().any(|a| spans(&a.p)), "an area term spans a crack");
    assert!(!t.volumes.iter().any(|v| spans(&v.p)), "a volume term spans a crack");
}

#[test]
fn a_window_that_allows_split_passes_ends_at_the_quiet_time_after_the_load() {
    // The plate under a breaking blow (an instantaneous load): allowing any
    // number of fracture passes that split in the trailing quiet interval
    // ends the window at the first substep at or after `quiet`; the strict
    // rule (0) runs on while cracks still grow, and never ends earlier.
    let mesh = plate(12);
    let setup = tile_setup(0.008, Mode::Coarse, 3);
    let mat = material("ceramic_tile");
    let quiet = 2e-4;
    let run = |allowed: usize| {
        let mut b = Breakable::new(&mesh, &mat, &setup).unwrap();
        let h = b.max_substep();
        let r = b.advance_until_quiet(2e-3, 0.0, (quiet, allowed), &hit(2.0), None).unwrap();
        (r, h)
    };
    let (loose, h) = run(usize::MAX);
    let at = loose.quiet_at.expect("ended early");
    assert!(at >= quiet && at < quiet + 1.01 * h, "ended at {at} s, quiet {quiet} s, substep {h} s");
    assert!(loose.splits > 0, "the blow cracked nothing");
    let (strict, _) = run(0);
    let strict_at = strict.quiet_at.unwrap_or(2e-3);
    assert!(strict_at >= at, "strict {strict_at} s, loose {at} s");
    assert!(strict.splits >= loose.splits);
    assert!(strict_at > at, "cracks stopped within {quiet} s: the case does not tell the rules apart");
}

/// The study behind BENCHMARKS' "Is the larger step as accurate?": the
/// plate's fragments against the substep (fractions of the stable step),
/// under a spread blow and under a point impulse. Prints; asserts only
/// that every run stays finite with its mass (`run_plate_under`).
#[test]
#[ignore = "study: cargo test --release --test it -- fracture::step_study --ignored --nocapture"]
fn step_study() {
    let mesh = plate(12);
    let blow = |j: f64, radius: f64, duration: f64| {
        Loads::impulse([0.0, 0.0, 0.0], [0.0, 0.0, -j], radius, duration)
    };
    for (name, loads) in [("spread 3 N*s", blow(3.0, 0.02, 2e-4)), ("point 2 N*s", blow(2.0, 0.0, 0.0))] {
        for mode in [Mode::Coarse, Mode::Fine, Mode::Large] {
            for frac in [0.9, 0.45, 0.1, 0.05, 0.025] {
                let mut setup = tile_setup(0.008, mode, 3);
                setup.stability_fraction = frac;
                let mut obj = run_plate_under(&mesh, &setup, &loads, 0.002);
                let h = obj.max_substep();
                let frags = obj.fragments();
                eprintln!(
                    "{name}, {mode:?}, {frac} of the limit: step {h:.3e} s, splits {}, fragments {}, largest {:.3}",
                    obj.fracture.stats.splits,
                    frags.len(),
                    frags[0].mass / obj.sim.model.total_mass()
                );
            }
        }
    }
}
