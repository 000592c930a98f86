use shatter::{config::Config, mesh, scene, shell};
use std::time::Instant;
fn main() {
    let path = std::env::args().nth(1).unwrap();
    let eps: f64 = std::env::args().nth(2).unwrap().parse().unwrap();
    let cfg = Config::builtin();
    let s = scene::load(path.as_ref(), &cfg).unwrap();
    let m = mesh::prepare("x", &s.links[0].mesh, &cfg.mesh).unwrap().mesh;
    let p = shell::ShellParams { thickness: eps, relative: true, ..Default::default() };
    let t0 = Instant::now();
    let mut last = 0.0;
    let sh = shell::build_with_progress(&m, &p, &mut |r, a| {
        let t = t0.elapsed().as_secs_f64() * 1e3;
        if r <= 8 || r % 10 == 0 {
            println!("round {r}: {a} moving, t={t:.1} ms (+{:.1})", t - last);
        }
        last = t;
    })
    .unwrap();
    println!("{:?}", sh.stats.timings);
    let eps = sh.stats.thickness;
    let thin: Vec<usize> = (0..sh.depth.len()).filter(|&i| sh.depth[i] < 0.5 * eps).collect();
    println!("{} vertices below half depth", thin.len());
    let mut hist = std::collections::BTreeMap::new();
    for &i in &thin {
        let p = sh.outer.positions[i];
        *hist.entry(((p.x / 1.0).floor() as i64, (p.z / 1.0).floor() as i64)).or_insert(0) += 1;
    }
    println!("by (x, z) cell: {hist:?}");
}
#[allow(dead_code)]
fn _x() {}
