//! Fracture benchmarks: the breaking-impulse convergence study (issue 5,
//! "accuracy that can be checked") and the paper's Table 2 (frame rates per
//! fracture type and model).

use serde::Serialize;

use crate::{
    config::{Config, Material},
    fracture::Mode,
    geom::{P3, V3},
    mesh::{self, TriMesh},
    pipeline::{Breakable, Resolution, Setup},
    scene,
    shell::ShellParams,
    springs::{Impulse, Layers, Loads},
    Error,
};

/// The tile of the convergence study: 20 cm x 20 cm, 8 mm thick, as the thick
/// shell of its top face (S the top, S' 8 mm below), `n` x `n` cells.
pub fn tile(n: u32) -> Result<TriMesh, Error> {
    Ok(mesh::primitives::plate([0.2, 0.2], [n, n])?)
}

/// Whether a hit of `j` N*s (spread over `radius` m at the centre, within one
/// substep) breaks the tile within `time` s: at least two fragments of 1%
/// of its mass or more. Also returns whether any crack started.
fn breaks(
    mesh: &TriMesh,
    mat: &Material,
    layers: Layers,
    fraction: f64,
    j: f64,
    hit: (f64, f64, Criterion),
    time: f64,
) -> Result<(bool, bool), Error> {
    let (radius, duration, criterion) = hit;
    let mut setup = Setup {
        resolution: Resolution::Input,
        shell: ShellParams { thickness: 0.008, ..Default::default() },
        layers: Some(layers),
        stability_fraction: fraction,
        ..Default::default()
    };
    setup.fracture.mode = Mode::Coarse;
    setup.fracture.check_invariants = false;
    let mut obj = Breakable::new(mesh, mat, &setup)?;
    let loads = Loads {
        impulses: vec![Impulse {
            point: [0.0, 0.0, 0.0],
            impulse: [0.0, 0.0, -j],
            radius,
            start: 0.0,
            duration,
        }],
        ..Default::default()
    };
    let total = obj.sim.model.total_mass();
    let chunks = 10;
    let mut cracked = false;
    for _ in 0..chunks {
        let r = obj.advance(time / chunks as f64, &loads)?;
        cracked |= obj.fracture.stats.splits > 0 || r.splits > 0;
        if cracked && criterion == Criterion::Crack {
            return Ok((true, true));
        }
        if cracked && obj.fracture.components.count > 1 {
            let big = obj.fragments().iter().filter(|f| f.mass >= 0.01 * total).count();
            if big >= 2 {
                return Ok((true, true));
            }
        }
    }
    Ok((cracked, false))
}

/// What counts as breaking in the convergence study.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Criterion {
    /// The material fails: the first vertex split (crack initiation).
    Crack,
    /// It falls apart: two fragments of at least 1% of its mass each.
    Pieces,
}

/// One cell of the convergence table.
#[derive(Debug, Clone, Serialize)]
pub struct ConvergenceRow {
    /// Cells per side.
    pub cells: u32,
    /// Shell vertices.
    pub vertices: usize,
    /// Spring layers.
    pub layers: Layers,
    /// What counts as breaking.
    pub criterion: Criterion,
    /// Substep as a fraction of the stability limit.
    pub dt_fraction: f64,
    /// The substep, s.
    pub dt_s: f64,
    /// Smallest impulse that breaks the tile, N*s (bisection to 1%).
    pub breaking_impulse: f64,
    /// Wall time of the bisection, s.
    pub wall_s: f64,
}

/// The smallest breaking impulse by bisection on a log scale to 1%.
fn bisect(
    mesh: &TriMesh,
    mat: &Material,
    layers: Layers,
    fraction: f64,
    radius: (f64, f64, Criterion),
    time: f64,
) -> Result<f64, Error> {
    let (mut lo, mut hi) = (0.0, 0.01);
    while !breaks(mesh, mat, layers, fraction, hi, radius, time)?.1 {
        lo = hi;
        hi *= 2.0;
        if hi > 1e4 {
            return Ok(f64::INFINITY);
        }
    }
    if lo == 0.0 {
        lo = hi / 2.0;
        while breaks(mesh, mat, layers, fraction, lo, radius, time)?.1 {
            hi = lo;
            lo /= 2.0;
        }
    }
    while hi / lo > 1.01 {
        let mid = (lo * hi).sqrt();
        if breaks(mesh, mat, layers, fraction, mid, radius, time)?.1 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Ok(hi)
}

/// The breaking-impulse convergence study: the ceramic tile hit at its
/// centre (impulse spread over `hit.0` m and `hit.1` s: a contact patch and
/// a contact time), meshes of `cells` per side at
/// the default substep, and the two finest meshes at halved and quartered
/// substeps.
pub fn convergence(
    config: &Config,
    layers: Layers,
    cells: &[u32],
    hit: (f64, f64, Criterion),
    time: f64,
    progress: bool,
) -> Result<Vec<ConvergenceRow>, Error> {
    let mat = config.materials.get("ceramic_tile", "the convergence study")?.clone();
    let default = Setup::default().stability_fraction;
    let mut jobs: Vec<(u32, f64)> = cells.iter().map(|&c| (c, default)).collect();
    for &c in cells.iter().rev().take(2) {
        jobs.push((c, default / 2.0));
        jobs.push((c, default / 4.0));
    }
    let bar = if progress {
        indicatif::ProgressBar::new(jobs.len() as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut rows = vec![];
    for (c, f) in jobs {
        bar.set_message(format!("{c} x {c} cells, dt {f} of the limit"));
        let t0 = std::time::Instant::now();
        let mesh = tile(c)?;
        let j = bisect(&mesh, &mat, layers, f, hit, time)?;
        let mut probe = Setup {
            resolution: Resolution::Input,
            shell: ShellParams { thickness: 0.008, ..Default::default() },
            layers: Some(layers),
            stability_fraction: f,
            ..Default::default()
        };
        probe.fracture.check_invariants = false;
        let mut obj = Breakable::new(&mesh, &mat, &probe)?;
        rows.push(ConvergenceRow {
            cells: c,
            vertices: obj.sim.model.outer,
            layers,
            criterion: hit.2,
            dt_fraction: f,
            dt_s: obj.max_substep(),
            breaking_impulse: j,
            wall_s: t0.elapsed().as_secs_f64(),
        });
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(rows)
}

/// Markdown table of the convergence study.
pub fn convergence_table(rows: &[ConvergenceRow]) -> String {
    let mut s = String::from(
        "| cells | vertices | layers | criterion | dt / limit | dt s | breaking impulse N*s | change vs previous row of the series | wall s |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut prev: Option<&ConvergenceRow> = None;
    for r in rows {
        let change = match prev {
            Some(p)
                if (p.dt_fraction == r.dt_fraction && p.cells < r.cells)
                    || (p.cells == r.cells && p.dt_fraction > r.dt_fraction) =>
            {
                format!("{:+.1}%", (r.breaking_impulse / p.breaking_impulse - 1.0) * 100.0)
            }
            _ => String::new(),
        };
        s += &format!(
            "| {} | {} | {:?} | {:?} | {} | {:.2e} | {:.4} | {} | {:.1} |\n",
            r.cells,
            r.vertices,
            r.layers,
            r.criterion,
            r.dt_fraction,
            r.dt_s,
            r.breaking_impulse,
            change,
            r.wall_s
        );
        prev = Some(r);
    }
    s
}

/// One cell of the Table 2 benchmark.
#[derive(Debug, Clone, Serialize)]
pub struct FrameRow {
    /// Model.
    pub model: String,
    /// Vertices of the shell.
    pub vertices: usize,
    /// Triangles of the shell.
    pub triangles: usize,
    /// Fracture type.
    pub mode: Mode,
    /// Frames simulated (1/60 s each).
    pub frames: usize,
    /// Frames per second of wall time.
    pub fps: f64,
    /// Splits per frame.
    pub splits_per_frame: f64,
    /// Substeps per frame.
    pub substeps_per_frame: f64,
    /// Fragments at the end.
    pub fragments: usize,
    /// Wall seconds per frame in the spring stage.
    pub springs_s: f64,
    /// Wall seconds per frame in the fracture stage.
    pub fracture_s: f64,
    /// Wall seconds per frame in fragment extraction (once per frame).
    pub fragments_s: f64,
}

/// The Table 2 models: a 600-vertex wall (ceramic), the cow (porcelain), an
/// 11,000-vertex model (the cow with every edge split once: 11,609 vertices).
pub fn table2_models(config: &Config) -> Result<Vec<(String, TriMesh, String, f64)>, Error> {
    let dir = crate::app::source_dir().join("tests/data");
    let s = scene::load(&dir.join("cow.obj"), config)?;
    let cow = mesh::prepare("cow", &s.links[0].mesh, &config.mesh)?.mesh;
    let diag = cow.aabb().diagonal();
    let cow11 = split_all_edges(&cow);
    let tess = mesh::primitives::Tessellation { max_edge: Some(0.06), ..Default::default() };
    let wall = mesh::prepare("wall", &mesh::primitives::cuboid([1.0, 0.1, 0.7], &tess)?, &config.mesh)?.mesh;
    Ok(vec![
        ("wall".into(), wall, "ceramic_tile".into(), 0.03),
        ("cow".into(), cow, "porcelain".into(), 0.01 * diag),
        ("cow-11k".into(), cow11, "porcelain".into(), 0.01 * diag),
    ])
}

/// Every edge split at its midpoint, every triangle in four.
pub fn split_all_edges(m: &TriMesh) -> TriMesh {
    let mut out = TriMesh { positions: m.positions.clone(), triangles: vec![], colors: vec![] };
    let mut mid = std::collections::HashMap::new();
    let mut midpoint = |a: u32, b: u32, out: &mut TriMesh| -> u32 {
        let key = (a.min(b), a.max(b));
        *mid.entry(key).or_insert_with(|| {
            let p = P3::from((out.positions[a as usize].coords + out.positions[b as usize].coords) * 0.5);
            out.positions.push(p);
            (out.positions.len() - 1) as u32
        })
    };
    for t in &m.triangles {
        let [a, b, c] = *t;
        let (ab, bc, ca) = (midpoint(a, b, &mut out), midpoint(b, c, &mut out), midpoint(c, a, &mut out));
        out.triangles.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
    }
    out
}

/// Runs Table 2: each model in each mode, one spring layer, an impulse at
/// its highest point pointing down (strong enough to break it), `frames`
/// frames of 1/60 s.
pub fn table2(config: &Config, frames: usize, progress: bool) -> Result<Vec<FrameRow>, Error> {
    let models = table2_models(config)?;
    let bar = if progress {
        indicatif::ProgressBar::new((models.len() * 3) as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut rows = vec![];
    for (name, mesh, mat, thickness) in &models {
        let mat = config.materials.get(mat, "table 2")?.clone();
        for mode in [Mode::Fine, Mode::Coarse, Mode::Large] {
            bar.set_message(format!("{name}, {mode:?}"));
            let mut setup = Setup {
                resolution: Resolution::Input,
                shell: ShellParams { thickness: *thickness, ..Default::default() },
                layers: Some(Layers::One),
                ..Default::default()
            };
            setup.fracture.mode = mode;
            setup.fracture.check_invariants = false;
            let mut obj = Breakable::new(mesh, &mat, &setup)?;
            let top = (0..obj.sim.model.points)
                .max_by(|&a, &b| obj.sim.state.x[a].z.total_cmp(&obj.sim.state.x[b].z))
                .unwrap_or(0);
            let mass = obj.sim.model.total_mass();
            // 5 m/s worth of the whole mass, in 1 ms over 3 cm: a hard knock.
            let j = V3::new(0.3, 0.0, -1.0).normalize() * (5.0 * mass);
            let diag = mesh.aabb().diagonal();
            let loads = Loads {
                impulses: vec![Impulse {
                    point: obj.sim.state.x[top].into(),
                    impulse: j.into(),
                    radius: 0.05 * diag,
                    start: 0.0,
                    duration: 1e-3,
                }],
                ..Default::default()
            };
            let t0 = std::time::Instant::now();
            let mut frag_s = 0.0;
            let mut count = 0;
            for f in 0..frames {
                let r = obj.advance(1.0 / 60.0, &loads)?;
                tracing::info!(
                    "{name} {mode:?} frame {f}: {} substeps, {} splits, dt now {:.3e} s, {:.2} s so far",
                    r.substeps,
                    r.splits,
                    obj.max_substep(),
                    t0.elapsed().as_secs_f64()
                );
                let f0 = std::time::Instant::now();
                count = obj.fragments().len();
                frag_s += f0.elapsed().as_secs_f64();
            }
            let wall = t0.elapsed().as_secs_f64();
            let fr = frames as f64;
            rows.push(FrameRow {
                model: name.clone(),
                vertices: obj.shell.outer.positions.len(),
                triangles: obj.shell.outer.triangles.len(),
                mode,
                frames,
                fps: fr / wall,
                splits_per_frame: obj.fracture.stats.splits as f64 / fr,
                substeps_per_frame: obj.substeps as f64 / fr,
                fragments: count,
                springs_s: obj.times.springs_s / fr,
                fracture_s: obj.times.fracture_s / fr,
                fragments_s: frag_s / fr,
            });
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    Ok(rows)
}

/// Markdown table of Table 2.
pub fn table2_table(rows: &[FrameRow]) -> String {
    let mut s = String::from(
        "| model | vertices/triangles | mode | frames/s | paper frames/s | substeps/frame | splits/frame | fragments | springs s/frame | fracture s/frame | fragments s/frame |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let paper = match (r.model.as_str(), r.mode) {
            ("wall", Mode::Fine) => "100",
            ("wall", Mode::Coarse) => "160",
            ("wall", Mode::Large) => "70",
            ("cow", Mode::Fine) => "32",
            ("cow", Mode::Coarse) => "40",
            ("cow", Mode::Large) => "30",
            (_, Mode::Fine) => "10",
            (_, Mode::Coarse) => "11",
            (_, Mode::Large) => "9",
        };
        s += &format!(
            "| {} | {}/{} | {:?} | {:.2} | {} | {:.0} | {:.1} | {} | {:.3} | {:.4} | {:.4} |\n",
            r.model,
            r.vertices,
            r.triangles,
            r.mode,
            r.fps,
            paper,
            r.substeps_per_frame,
            r.splits_per_frame,
            r.fragments,
            r.springs_s,
            r.fracture_s,
            r.fragments_s
        );
    }
    s
}
