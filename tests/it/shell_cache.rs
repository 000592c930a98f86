//! The on-disk shell cache (issue 10) end to end: a second run takes every
//! shell from the cache and gives the same results bit for bit; the
//! command line's `--no-cache`, and a cache that cannot be written.
//! Every test has its own cache directory (never the user's).

use std::{path::Path, sync::Arc};

use shatter::{
    cache::DiskStore,
    config::Config,
    geom::V3,
    pipeline::ShellStore,
    world::{Hit, World, WorldParams},
};

use crate::common::{data, run, shatter};

/// The tile scene's world with `shells`, hit as the demo hits its tile (a
/// short window), then stepped: the world and the hit.
fn hit_tile(shells: Arc<dyn ShellStore>) -> (World, Hit) {
    let cfg = Config::builtin();
    let scene = shatter::scene::load(&data("tile_on_floor.urdf"), &cfg).unwrap();
    let params = WorldParams { window: 5e-4, ..Default::default() };
    let mut w = World::with_store(&scene, &cfg, &params, shells).unwrap();
    for _ in 0..4 {
        w.step().unwrap();
    }
    let tile = w.find("tile").unwrap();
    let com = w.objects[tile].body.and_then(|b| w.rigid.center_of_mass(b)).unwrap();
    let hit = w.impact_spread(tile, com + V3::new(0.0, 0.0, 0.004), V3::new(0.0, 0.0, -5.0), 5e-4, 0.008);
    let hit = hit.unwrap().expect("the tile is intact");
    for _ in 0..8 {
        w.step().unwrap();
    }
    (w, hit)
}

/// Everything a run produced that must not depend on the cache, as bits.
fn outcome(w: &World, h: &Hit) -> Vec<u64> {
    let mut v = vec![h.splits as u64, h.fragments as u64, h.broke as u64];
    v.extend([h.energy, h.fragment_mass, h.largest, h.removed_mass].map(f64::to_bits));
    for o in &w.objects {
        v.push(o.mass.to_bits());
        v.extend([o.shell.mean_depth, o.shell.min_depth, o.shell.max_depth].map(f64::to_bits));
        for p in &o.fragments {
            v.extend([p.id as u64, p.mass.to_bits()]);
            let pose = w.rigid.pose(p.body).unwrap();
            let (t, r) = (pose.translation.vector, pose.rotation.coords);
            v.extend(t.iter().chain(r.iter()).map(|x| x.to_bits()));
            v.extend(p.surface.positions.iter().flat_map(|q| [q.x, q.y, q.z]).map(f64::to_bits));
            v.extend(p.surface.triangles.iter().flatten().map(|&i| i as u64));
        }
    }
    v
}

#[test]
fn shell_cache_second_world_does_no_shell_work_and_breaks_the_same() {
    let dir = tempfile::tempdir().unwrap();
    let store = Arc::new(DiskStore::new(dir.path()));
    let (w1, h1) = hit_tile(store.clone());
    assert!(w1.objects.iter().all(|o| !o.shell.cached));
    assert_eq!(h1.times.cached_shells, 0);
    assert!(h1.times.preprocess_s > 0.0 && h1.times.shell_s > 0.0);
    let s = store.stats();
    // The intact tile's shell at load, the springs' shell at the hit.
    assert_eq!((s.hits, s.misses, s.writes), (0, 2, 2), "{s:?}");

    let (w2, h2) = hit_tile(store.clone());
    assert!(w2.objects.iter().all(|o| o.shell.cached), "every load shell from the cache");
    assert_eq!(h2.times.cached_shells, 1, "the hit's shell from the cache");
    assert_eq!(h2.times.preprocess_s, 0.0);
    assert!(
        h2.times.shell_s < 0.5 * h1.times.shell_s,
        "{} s cached, {} s built",
        h2.times.shell_s,
        h1.times.shell_s
    );
    let s = store.stats();
    assert_eq!((s.hits, s.misses, s.writes, s.invalid), (2, 2, 2, 0), "{s:?}");
    assert!(h1.fragments >= 2, "the tile broke into {} fragments", h1.fragments);
    assert_eq!(outcome(&w1, &h1), outcome(&w2, &h2), "a cached run differs from a built one");
}

#[test]
fn shell_cache_replays_are_byte_identical_cold_warm_and_off() {
    let dir = tempfile::tempdir().unwrap();
    let input = crate::common::script_bag(
        dir.path(),
        "duration: 0.05\nevents:\n  - at: 0.02\n    impact: {object: tile, point: [0.0, 0.0, 0.008], \
         impulse: [0.0, 0.0, -5.0], duration: 0.0005, radius: 0.008}\n",
    );
    let cache = dir.path().join("cache");
    let replay = |out: &Path, extra: &[&str]| {
        let mut c = shatter();
        c.env("SHATTER_CACHE_DIR", &cache).args(extra);
        c.args(["replay", input.to_str().unwrap(), "--scene", data("tile_on_floor.urdf").to_str().unwrap()]);
        c.args(["--out", out.to_str().unwrap(), "--settle", "0.05", "--json"]);
        let (code, _, err) = run(c);
        assert_eq!(code, 0, "{err}");
        std::fs::read(out).unwrap()
    };
    let files = |d: &Path| std::fs::read_dir(d.join("shells")).map(|r| r.count()).unwrap_or(0);
    let cold = replay(&dir.path().join("cold.mcap"), &[]);
    assert_eq!(files(&cache), 2, "the load shell and the hit's shell");
    let warm = replay(&dir.path().join("warm.mcap"), &[]);
    assert_eq!(files(&cache), 2);
    std::fs::remove_dir_all(&cache).unwrap();
    let off = replay(&dir.path().join("off.mcap"), &["--no-cache"]);
    assert!(!cache.exists(), "--no-cache wrote into the cache");
    assert!(cold == warm, "the replay with cached shells differs from the one that built them");
    assert!(cold == off, "the replay with the cache differs from the one without");
}

#[test]
fn shell_cache_fracture_command_reports_cached_shells_and_survives_an_unwritable_cache() {
    let dir = tempfile::tempdir().unwrap();
    let obj = dir.path().join("plate.obj");
    let plate = shatter::mesh::primitives::plate([0.2, 0.2], [10, 10]).unwrap();
    std::fs::write(&obj, shatter::app::output::obj_text(&plate, "test plate")).unwrap();
    let blocked = dir.path().join("a-file");
    std::fs::write(&blocked, "not a directory").unwrap();
    let fracture = |out: &str, cache: &Path| {
        let out = dir.path().join(out);
        let mut c = shatter();
        c.env("SHATTER_CACHE_DIR", cache);
        c.args(["fracture", obj.to_str().unwrap(), "--material", "ceramic_tile", "--thickness", "0.008"]);
        c.args(["--impulse", "0,0,-0.5", "--at", "0,0,0.01", "--time", "0.0005", "--seed", "4"]);
        c.args(["--out", out.to_str().unwrap()]);
        let (code, _, err) = run(c);
        assert_eq!(code, 0, "{err}");
        let r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("fracture.json")).unwrap()).unwrap();
        (r, err)
    };
    let cache = dir.path().join("cache");
    let (a, _) = fracture("a", &cache);
    let (b, _) = fracture("b", &cache);
    assert_eq!(a["times"]["cached_shells"], 0);
    assert_eq!(b["times"]["cached_shells"], 1, "{}", b["times"]);
    assert_eq!(b["times"]["preprocess_s"], 0.0);
    let (c, err) = fracture("c", &blocked);
    assert!(err.contains("WARN") && err.contains("shell not cached"), "{err}");
    assert_eq!(c["times"]["cached_shells"], 0);
    let same = |r: &serde_json::Value| (r["fragments"].clone(), r["splits"].clone(), r["mass"].clone());
    assert_eq!(same(&a), same(&b));
    assert_eq!(same(&a), same(&c));
}
