//! Fracture benchmarks: the breaking-impulse convergence study (issue 5,
//! "accuracy that can be checked") and the paper's Table 2 (frame rates per
//! fracture type and model).

use serde::Serialize;

use crate::{
    config::{Config, Material},
    fracture::Mode,
    geom::{P3, V3},
    mesh::{self, TriMesh},
    pipeline::{ActiveRegion, Breakable, Resolution, Setup},
    scene,
    shell::ShellParams,
    springs::{Layers, Loads},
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
    let loads = Loads::impulse([0.0, 0.0, 0.0], [0.0, 0.0, -j], radius, duration);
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

/// The smallest impulse (N*s) for which `breaks` holds, by bisection on a
/// log scale until hi / lo <= `ratio` (1.01: 1%). It starts at 0.01 N*s,
/// doubles until something breaks (infinity past 1e4 N*s) and halves while
/// it still breaks (down to 1e-9 N*s).
fn smallest_breaking(mut breaks: impl FnMut(f64) -> Result<bool, Error>, ratio: f64) -> Result<f64, Error> {
    let (mut lo, mut hi) = (0.0, 0.01);
    while !breaks(hi)? {
        lo = hi;
        hi *= 2.0;
        if hi > 1e4 {
            return Ok(f64::INFINITY);
        }
    }
    if lo == 0.0 {
        lo = hi / 2.0;
        while breaks(lo)? {
            hi = lo;
            lo /= 2.0;
            if lo < 1e-9 {
                return Ok(hi);
            }
        }
    }
    while hi / lo > ratio {
        let mid = (lo * hi).sqrt();
        if breaks(mid)? {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Ok(hi)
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
    smallest_breaking(|j| Ok(breaks(mesh, mat, layers, fraction, j, radius, time)?.1), 1.01)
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
    /// Spring evaluations per frame (springs evaluated per substep, summed).
    pub spring_evaluations_per_frame: f64,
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
/// frames of 1/60 s; with `region`, the spring stage limited to an active
/// region.
pub fn table2(
    config: &Config,
    frames: usize,
    region: Option<ActiveRegion>,
    progress: bool,
) -> Result<Vec<FrameRow>, Error> {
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
                active_region: region,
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
            let loads = Loads::impulse(obj.sim.state.x[top].into(), j.into(), 0.05 * diag, 1e-3);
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
                spring_evaluations_per_frame: obj.sim.spring_evaluations as f64 / fr,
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
        "| model | vertices/triangles | mode | frames/s | paper frames/s | substeps/frame | splits/frame | fragments | springs s/frame | fracture s/frame | fragments s/frame | spring evaluations/frame |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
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
            "| {} | {}/{} | {:?} | {:.2} | {} | {:.0} | {:.1} | {} | {:.3} | {:.4} | {:.4} | {:.3e} |\n",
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
            r.fragments_s,
            r.spring_evaluations_per_frame
        );
    }
    s
}

/// One object of the active-region study: mesh, material, shell thickness
/// (m), hit point (m), unit direction, spread radius (m).
type RegionCase = (String, TriMesh, Material, f64, P3, V3, f64);

/// The objects of the active-region study: the convergence tile (32 x 32
/// cells, 8 mm, hit at its centre from above), the cow (porcelain, 1% of its
/// diagonal thick, hit at its highest point, down and slightly sideways, as
/// in Table 2) and the vase (porcelain at its default thickness, hit on the
/// belly towards its axis).
pub fn region_cases(config: &Config) -> Result<Vec<RegionCase>, Error> {
    let ceramic = config.materials.get("ceramic_tile", "the region study")?.clone();
    let porcelain = config.materials.get("porcelain", "the region study")?.clone();
    let dir = crate::app::source_dir().join("tests/data");
    let s = scene::load(&dir.join("cow.obj"), config)?;
    let cow = mesh::prepare("cow", &s.links[0].mesh, &config.mesh)?.mesh;
    let cd = cow.aabb().diagonal();
    let top = cow.positions.iter().copied().max_by(|a, b| a.z.total_cmp(&b.z)).unwrap_or(P3::origin());
    let vase = mesh::prepare("vase", &crate::app::assets::vase(), &config.mesh)?.mesh;
    let vt = porcelain.default_thickness;
    Ok(vec![
        ("tile".into(), tile(32)?, ceramic, 0.008, P3::origin(), -V3::z(), 0.01),
        (
            "cow".into(),
            cow,
            porcelain.clone(),
            0.01 * cd,
            top,
            V3::new(0.3, 0.0, -1.0).normalize(),
            0.05 * cd,
        ),
        ("vase".into(), vase, porcelain, vt, P3::new(0.072, 0.0, 0.09), -V3::x(), 0.01),
    ])
}

/// One row of the active-region study.
#[derive(Debug, Clone, Serialize)]
pub struct RegionRow {
    /// Object.
    pub model: String,
    /// Shell vertices.
    pub vertices: usize,
    /// Margin, median edge lengths (None: the full simulation).
    pub margin_edges: Option<f64>,
    /// Growth threshold, fraction of the tensile failure strain.
    pub grow_fraction: f64,
    /// Smallest impulse that starts a crack within the window, N*s
    /// (bisection to 0.5%).
    pub breaking_impulse: f64,
    /// Change against the full simulation, %.
    pub change_pct: f64,
    /// Largest displacement of the full run at half its breaking impulse, m.
    pub max_displacement: f64,
    /// Largest position difference to the full run at that impulse (over the
    /// points and 20 sample times), m.
    pub max_displacement_error: f64,
    /// Impulse the held part absorbed at that impulse, as a fraction of it.
    pub absorbed_fraction: f64,
    /// Spring evaluations of the run at that impulse, as a fraction of the
    /// full run's (deterministic work ratio).
    pub work_ratio: f64,
    /// Wall time of that run over the full run's, measured back to back.
    pub wall_ratio: f64,
    /// Active points at the end of the window, as a fraction of all.
    pub active_fraction: f64,
}

fn region_setup(thickness: f64, region: Option<ActiveRegion>) -> Setup {
    let mut setup = Setup {
        resolution: Resolution::Input,
        shell: ShellParams { thickness, ..Default::default() },
        layers: Some(Layers::One),
        active_region: region,
        ..Default::default()
    };
    setup.fracture.mode = Mode::Coarse;
    setup.fracture.check_invariants = false;
    setup
}

fn region_loads(obj: &Breakable, c: &RegionCase, j: f64, contact: f64) -> Loads {
    Loads::impulse(obj.nearest_surface_point(c.4).into(), (c.5 * j).into(), c.6, contact)
}

/// Whether an impulse of `j` N*s cracks `c` within `time` s.
fn cracks(
    c: &RegionCase,
    region: Option<ActiveRegion>,
    j: f64,
    contact: f64,
    time: f64,
) -> Result<bool, Error> {
    let mut obj = Breakable::new(&c.1, &c.2, &region_setup(c.3, region))?;
    let loads = region_loads(&obj, c, j, contact);
    splits_within(&mut obj, &loads, time)
}

/// Whether `obj` splits a vertex within `time` s under `loads`, checked
/// after each twentieth of it (the run stops at the first split).
fn splits_within(obj: &mut Breakable, loads: &Loads, time: f64) -> Result<bool, Error> {
    for _ in 0..20 {
        obj.advance(time / 20.0, loads)?;
        if obj.fracture.stats.splits > 0 {
            return Ok(true);
        }
    }
    Ok(false)
}

fn bisect_crack(c: &RegionCase, region: Option<ActiveRegion>, contact: f64, time: f64) -> Result<f64, Error> {
    smallest_breaking(|j| cracks(c, region, j, contact, time), 1.005)
}

/// Runs `c` at impulse `j` for `time` s in 20 chunks; the position samples,
/// spring evaluations, wall time, absorbed impulse and the active fraction.
#[allow(clippy::type_complexity)]
fn region_probe(
    c: &RegionCase,
    region: Option<ActiveRegion>,
    j: f64,
    contact: f64,
    time: f64,
) -> Result<(Vec<Vec<P3>>, Vec<P3>, u64, f64, f64, f64), Error> {
    let mut obj = Breakable::new(&c.1, &c.2, &region_setup(c.3, region))?;
    let loads = region_loads(&obj, c, j, contact);
    let mut samples = vec![];
    let t0 = std::time::Instant::now();
    let mut wall = 0.0;
    for _ in 0..20 {
        obj.advance(time / 20.0, &loads)?;
        wall = t0.elapsed().as_secs_f64();
        samples.push(obj.sim.state.x.clone());
    }
    let (absorbed, active) = match obj.sim.region() {
        Some(r) => (r.absorbed.norm() / j, r.active_points() as f64 / obj.sim.model.points as f64),
        None => (0.0, 1.0),
    };
    Ok((samples, obj.sim.model.rest.clone(), obj.sim.spring_evaluations, wall, absorbed, active))
}

/// The active-region study: for each object, the full simulation and the
/// region with each margin (median edge lengths) and growth threshold
/// `grow` (fraction of the failure strain): the crack-starting impulse
/// (impulse spread over `contact` s, a window of `time` s), and at half the
/// full run's impulse the displacement error, the work and wall-time ratios.
pub fn region_study(
    config: &Config,
    margins: &[f64],
    grow: f64,
    contact: f64,
    time: f64,
    progress: bool,
) -> Result<Vec<RegionRow>, Error> {
    let cases = region_cases(config)?;
    let bar = if progress {
        indicatif::ProgressBar::new((cases.len() * (margins.len() + 1)) as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut rows = vec![];
    for c in &cases {
        bar.set_message(format!("{}: full", c.0));
        let j_full = bisect_crack(c, None, contact, time)?;
        let probe = 0.5 * j_full;
        let (xs, rest, evals, _, _, _) = region_probe(c, None, probe, contact, time)?;
        let disp =
            xs.iter().flat_map(|x| x.iter().zip(&rest).map(|(p, q)| (p - q).norm())).fold(0.0, f64::max);
        let vertices = Breakable::new(&c.1, &c.2, &region_setup(c.3, None))?.sim.model.outer;
        rows.push(RegionRow {
            model: c.0.clone(),
            vertices,
            margin_edges: None,
            grow_fraction: 0.0,
            breaking_impulse: j_full,
            change_pct: 0.0,
            max_displacement: disp,
            max_displacement_error: 0.0,
            absorbed_fraction: 0.0,
            work_ratio: 1.0,
            wall_ratio: 1.0,
            active_fraction: 1.0,
        });
        bar.inc(1);
        for &m in margins {
            bar.set_message(format!("{}: margin {m} edges", c.0));
            let region = Some(ActiveRegion { margin_edges: m, grow_fraction: grow, ..Default::default() });
            let j = bisect_crack(c, region, contact, time)?;
            // Back to back with a fresh full run for the wall-time ratio.
            let (_, _, _, wall_full, _, _) = region_probe(c, None, probe, contact, time)?;
            let (ys, _, ev, w, absorbed, active) = region_probe(c, region, probe, contact, time)?;
            let err = xs
                .iter()
                .zip(&ys)
                .flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| (p - q).norm()))
                .fold(0.0, f64::max);
            rows.push(RegionRow {
                model: c.0.clone(),
                vertices,
                margin_edges: Some(m),
                grow_fraction: grow,
                breaking_impulse: j,
                change_pct: (j / j_full - 1.0) * 100.0,
                max_displacement: disp,
                max_displacement_error: err,
                absorbed_fraction: absorbed,
                work_ratio: ev as f64 / evals as f64,
                wall_ratio: w / wall_full.max(1e-12),
                active_fraction: active,
            });
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    Ok(rows)
}

/// Markdown table of the active-region study.
pub fn region_table(rows: &[RegionRow]) -> String {
    let mut s = String::from(
        "| model | vertices | margin (edges) | grow (of failure strain) | crack impulse N*s | change | max displacement m | max position error m | absorbed / impulse | spring work | wall time | active at end |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let m = r.margin_edges.map(|m| format!("{m}")).unwrap_or_else(|| "full".into());
        s += &format!(
            "| {} | {} | {} | {} | {:.4} | {:+.2}% | {:.3e} | {:.2e} | {:.1e} | {:.3} | {:.2} | {:.2} |\n",
            r.model,
            r.vertices,
            m,
            r.grow_fraction,
            r.breaking_impulse,
            r.change_pct,
            r.max_displacement,
            r.max_displacement_error,
            r.absorbed_fraction,
            r.work_ratio,
            r.wall_ratio,
            r.active_fraction
        );
    }
    s
}

/// One row of the resolution study (`shatter bench resolution`).
#[derive(Debug, Clone, Serialize)]
pub struct ResolutionRow {
    /// Object of the bundled scene.
    pub object: String,
    /// Edges across the bounding-box diagonal asked for, unitless.
    pub edges: f64,
    /// Whether this is the default ([`Resolution::Auto`]).
    pub default: bool,
    /// Edge-length target, m (max(diagonal / edges, 2 * thickness)).
    pub target: f64,
    /// Vertices of S.
    pub vertices: usize,
    /// Mass points and springs of the spring model.
    pub points: usize,
    /// Springs.
    pub springs: usize,
    /// Stable step at the start (the substep is 0.9 of it), s.
    pub critical_dt: f64,
    /// Points whose mass selective mass scaling raised, and the mass it
    /// added as a fraction of the object's (before scaling back), unitless.
    pub mass_scaled: (usize, f64),
    /// Smallest impulse that starts a crack (the first vertex split) within
    /// the window, N*s (bisection to 1%).
    pub crack_impulse: f64,
    /// Change of the crack impulse against the finest row of the object, %.
    pub change_pct: f64,
    /// Wall time per simulated millisecond of spring window, over every
    /// trial of the bisection, s.
    pub wall_per_ms: f64,
}

/// The hits of the resolution study: each breakable object of the bundled
/// scene, hit where and from where the demo's experiment hits it (a point
/// near its surface, m, and a unit direction).
fn demo_hits() -> [(&'static str, P3, V3); 4] {
    [
        ("vase", P3::new(0.25, 0.15, 0.775), V3::x()),
        ("glass", P3::new(0.08, 0.2, 0.8236), -V3::x()),
        ("tile", P3::new(-0.3, -0.15, 0.758), -V3::z()),
        ("box", P3::new(0.325, -0.2, 0.79), -V3::x()),
    ]
}

/// The resolution study: each breakable object of the bundled scene, as the
/// world prepares it (its material, thickness, layer choice and
/// large-fragment cracks), free in space, at each of `edges` edges across its
/// diagonal ([`Resolution::Edges`]). For each: the model's size, its stable
/// step, the impulse that first cracks it (spread over the world's contact
/// radius and time, in the demo's direction; a window of `time` s) and the
/// wall time a millisecond of window costs.
pub fn resolution_study(
    config: &Config,
    objects: &[String],
    edges: &[f64],
    time: f64,
    progress: bool,
) -> Result<Vec<ResolutionRow>, Error> {
    use crate::world::World;
    if let Some(o) = objects.iter().find(|o| !demo_hits().iter().any(|h| h.0 == o.as_str())) {
        return Err(crate::config::ConfigError::Invalid {
            file: "command line".into(),
            key: "--objects".into(),
            message: format!("'{o}' is not a breakable object of the bundled scene (vase, glass, tile, box)"),
        }
        .into());
    }
    let hits: Vec<_> = demo_hits().into_iter().filter(|h| objects.iter().any(|o| o == h.0)).collect();
    let bar = if progress {
        indicatif::ProgressBar::new((hits.len() * edges.len()) as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut rows: Vec<ResolutionRow> = vec![];
    let store = crate::cache::open(config);
    // One world per edge count, shared by the objects.
    let mut worlds = vec![];
    for &n in edges {
        let mut cfg = config.clone();
        cfg.session.world.setup.resolution = Resolution::Edges(n);
        let scene = scene::load(&crate::app::default_scene(), &cfg)?;
        worlds.push((n, World::with_store(&scene, &cfg, &cfg.session.world, store.clone())?));
    }
    for &(name, at, dir) in &hits {
        let first = rows.len();
        for (n, world) in &worlds {
            let n = *n;
            bar.set_message(format!("{name}: {n} edges"));
            let params = &world.params;
            let Some(i) = world.find(name) else { continue };
            let pose = nalgebra::Isometry3::identity();
            let b = world.breakable(i, &pose)?;
            let target = match world.resolution(i)? {
                Resolution::MaxEdge(l) => l,
                _ => 0.0,
            };
            let (vertices, points, springs, critical_dt) =
                (b.sim.model.outer, b.sim.model.points, b.sim.model.a.len(), b.sim.model.critical_dt());
            let mass_scaled = (b.sim.model.mass_scaling.points, b.sim.model.mass_scaling.added);
            let point = b.nearest_surface_point(at);
            let (mut wall, mut simulated) = (0.0, 0.0);
            let cracks = |j: f64| -> Result<bool, Error> {
                let mut obj = world.breakable(i, &pose)?;
                let loads = Loads::impulse(
                    point.into(),
                    (dir * j).into(),
                    params.contact_radius,
                    params.contact_time,
                );
                let t0 = std::time::Instant::now();
                let cracked = splits_within(&mut obj, &loads, time)?;
                wall += t0.elapsed().as_secs_f64();
                simulated += obj.sim.state.time;
                Ok(cracked)
            };
            let crack_impulse = smallest_breaking(cracks, 1.01)?;
            rows.push(ResolutionRow {
                object: name.into(),
                edges: n,
                default: n == crate::pipeline::AUTO_EDGES,
                target,
                vertices,
                points,
                springs,
                critical_dt,
                mass_scaled,
                crack_impulse,
                change_pct: 0.0,
                wall_per_ms: wall / (simulated * 1e3).max(1e-12),
            });
            bar.inc(1);
        }
        // Against the finest (most edges) row of this object.
        let finest = rows[first..]
            .iter()
            .max_by(|a, b| a.edges.total_cmp(&b.edges))
            .map(|r| r.crack_impulse)
            .unwrap_or(f64::NAN);
        for r in &mut rows[first..] {
            r.change_pct = (r.crack_impulse / finest - 1.0) * 100.0;
        }
    }
    bar.finish_and_clear();
    Ok(rows)
}

/// Markdown table of the resolution study.
pub fn resolution_table(rows: &[ResolutionRow]) -> String {
    let mut s = String::from(
        "| object | edges across | target edge mm | vertices | points / springs | stable step s | mass-scaled points (added) | crack impulse N*s | change vs finest | wall s per ms of window |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s += &format!(
            "| {} | {}{} | {:.1} | {} | {} / {} | {:.2e} | {} ({:.2}%) | {:.4} | {:+.1}% | {:.2} |\n",
            r.object,
            r.edges,
            if r.default { " (default)" } else { "" },
            r.target * 1e3,
            r.vertices,
            r.points,
            r.springs,
            r.critical_dt,
            r.mass_scaled.0,
            r.mass_scaled.1 * 100.0,
            r.crack_impulse,
            r.change_pct,
            r.wall_per_ms
        );
    }
    s
}
