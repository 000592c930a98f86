//! `shatter bench`: benchmarks of the heavy stages, on this machine.
//! Figures go to BENCHMARKS.md; nothing here asserts a time.

use std::{path::Path, time::Instant};

use serde::Serialize;

use crate::{config::Config, mesh, scene, Error};

/// Result of `bench load`: seconds per phase over `runs` runs.
#[derive(Debug, Clone, Serialize)]
pub struct LoadBench {
    /// The mesh file.
    pub file: String,
    /// Triangles in the file.
    pub input_triangles: usize,
    /// Vertices in the file.
    pub input_vertices: usize,
    /// Runs measured (after one warm-up).
    pub runs: usize,
    /// Median seconds to read and parse the file.
    pub parse_median_s: f64,
    /// Median seconds to clean the mesh.
    pub clean_median_s: f64,
    /// Median seconds for load + clean together (the goal's figure).
    pub load_clean_median_s: f64,
    /// Fastest load + clean, s.
    pub load_clean_min_s: f64,
    /// Median seconds for the full analysis (with exact self-intersections).
    pub analyze_median_s: f64,
    /// The cleaned mesh's report.
    pub report: mesh::MeshReport,
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Loads and cleans the mesh at `path` `runs` times (plus one warm-up).
pub fn load(path: &Path, runs: usize, config: &Config, progress: bool) -> Result<LoadBench, Error> {
    let runs = runs.max(1);
    let bar = if progress {
        indicatif::ProgressBar::new(runs as u64 + 1)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("bench load {bar:30} {pos}/{len} runs {elapsed}")
            .expect("valid template"),
    );
    let (mut parse, mut clean, mut total, mut analyze) = (vec![], vec![], vec![], vec![]);
    let mut last = None;
    for i in 0..=runs {
        let t0 = Instant::now();
        let s = scene::load(path, config)?;
        let t1 = Instant::now();
        let link = &s.links[0];
        let (m, _) = mesh::clean(&link.name, &link.mesh, &config.mesh.clean)?;
        let t2 = Instant::now();
        let rep = mesh::analyze(&m, true);
        let t3 = Instant::now();
        if i > 0 {
            parse.push((t1 - t0).as_secs_f64());
            clean.push((t2 - t1).as_secs_f64());
            total.push((t2 - t0).as_secs_f64());
            analyze.push((t3 - t2).as_secs_f64());
        }
        last = Some((link.mesh.triangles.len(), link.mesh.positions.len(), rep));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let (tris, verts, report) = last.expect("at least one run");
    let min = total.iter().copied().fold(f64::INFINITY, f64::min);
    Ok(LoadBench {
        file: path.display().to_string(),
        input_triangles: tris,
        input_vertices: verts,
        runs,
        parse_median_s: median(&mut parse),
        clean_median_s: median(&mut clean),
        load_clean_median_s: median(&mut total),
        load_clean_min_s: min,
        analyze_median_s: median(&mut analyze),
        report,
    })
}

/// One cell of the shell benchmark (the paper's Table 1 form).
#[derive(Debug, Clone, Serialize)]
pub struct ShellCell {
    /// Model name.
    pub model: String,
    /// Triangles.
    pub triangles: usize,
    /// Requested thickness as a fraction of the bounding-box diagonal.
    pub epsilon_rel: f64,
    /// Algorithm.
    pub algorithm: String,
    /// Variant: "default", "area normals", "fixed steps".
    pub variant: String,
    /// Median wall time of `shell::build`, s.
    pub seconds: f64,
    /// CPU time of the calling thread in the median run, s (from
    /// /proc/thread-self/schedstat; NaN where unavailable). With one thread
    /// this is the build's own time, whatever else the machine runs.
    pub cpu_seconds: f64,
    /// Collisions detected.
    pub collisions: u64,
    /// Propagation rounds.
    pub rounds: u32,
    /// Mean depth over epsilon.
    pub mean_depth_rel: f64,
    /// Fraction of vertices at full depth.
    pub full_depth_fraction: f64,
    /// Degenerate elements.
    pub degenerate: usize,
    /// Time per phase of the median run.
    pub timings: crate::shell::ShellTimings,
}

/// The models of the shell benchmark: cow, spot, the bunny, and spot refined
/// to 12,174 triangles ("spot-12k", the paper's castle size), from tests/data.
pub fn shell_models(config: &Config) -> Result<Vec<(String, mesh::TriMesh)>, Error> {
    let dir = crate::app::source_dir().join("tests/data");
    let mut out = vec![];
    for (name, file) in [("cow", "cow.obj"), ("spot", "spot.obj"), ("bunny", "stanford-bunny.obj")] {
        let s = scene::load(&dir.join(file), config)?;
        out.push((name.to_string(), mesh::prepare(name, &s.links[0].mesh, &config.mesh)?.mesh));
    }
    let spot = out[1].1.clone();
    // Longest-edge bisection of spot to 12,174 triangles (the paper's castle has 12k).
    let fine = mesh::subdivide(&spot, 0.056);
    out.insert(2, ("spot-12k".to_string(), fine));
    Ok(out)
}

/// Runs the shell benchmark: every model x epsilon x algorithm (and, for
/// front propagation, the area-normal and fixed-step variants), `runs` runs
/// each, median time. `threads`: 1 builds with `parallel: false` (one core),
/// n > 1 in a pool of n threads, 0 on the global pool (all cores).
#[allow(clippy::too_many_arguments)]
pub fn shell(
    models: &[(String, mesh::TriMesh)],
    eps: &[f64],
    algorithms: &[crate::shell::Algorithm],
    variants: bool,
    runs: usize,
    threads: usize,
    progress: bool,
) -> Result<Vec<ShellCell>, Error> {
    if threads > 1 {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| Error::Internal(format!("bench shell: thread pool: {e}")))?;
        return pool.install(|| shell(models, eps, algorithms, variants, runs, 0, progress));
    }
    use crate::shell::{Algorithm, NormalWeighting, ShellParams};
    let mut plan: Vec<(usize, f64, Algorithm, &str)> = vec![];
    for m in 0..models.len() {
        for &e in eps {
            for &a in algorithms {
                plan.push((m, e, a, "default"));
                if variants && a == Algorithm::Front {
                    plan.push((m, e, a, "area normals"));
                    plan.push((m, e, a, "fixed steps"));
                }
            }
        }
    }
    let bar = if progress {
        indicatif::ProgressBar::new(plan.len() as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("bench shell {bar:30} {pos}/{len} {msg}")
            .expect("valid template"),
    );
    let mut cells = vec![];
    for (m, e, a, variant) in plan {
        let (name, mesh) = &models[m];
        bar.set_message(format!("{name} eps {e} {a} {variant}"));
        let params = ShellParams {
            thickness: e,
            relative: true,
            algorithm: a,
            normals: if variant == "area normals" { NormalWeighting::Area } else { NormalWeighting::Angle },
            initial_steps: variant != "fixed steps",
            parallel: threads != 1,
            ..Default::default()
        };
        let mut results = vec![];
        for _ in 0..runs.max(1) {
            let (t0, c0) = (Instant::now(), thread_cpu_s());
            let s = crate::shell::build(mesh, &params)?;
            results.push((t0.elapsed().as_secs_f64(), thread_cpu_s() - c0, s.stats));
        }
        results.sort_by(|x, y| x.0.total_cmp(&y.0));
        let (secs, cpu, st) = results.swap_remove(results.len() / 2);
        cells.push(ShellCell {
            model: name.clone(),
            triangles: mesh.triangles.len(),
            epsilon_rel: e,
            algorithm: a.to_string(),
            variant: variant.to_string(),
            seconds: secs,
            cpu_seconds: cpu,
            collisions: st.collisions,
            rounds: st.iterations,
            mean_depth_rel: st.mean_depth / st.thickness,
            full_depth_fraction: st.full_depth_fraction,
            degenerate: st.degenerate_elements,
            timings: st.timings,
        });
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(cells)
}

/// CPU time of the calling thread, s (NaN where /proc does not say).
fn thread_cpu_s() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .map_or(f64::NAN, |ns| ns as f64 * 1e-9)
}

/// The shell benchmark as a Markdown table.
pub fn shell_table(cells: &[ShellCell]) -> String {
    let mut s = String::from(
        "| model | triangles | epsilon (diag) | algorithm | variant | ms | cpu ms | collisions | rounds | mean depth / eps | at full depth | degenerate |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for c in cells {
        s.push_str(&format!(
            "| {} | {} | {}% | {} | {} | {:.1} | {:.1} | {} | {} | {:.3} | {:.1}% | {} |\n",
            c.model,
            c.triangles,
            c.epsilon_rel * 100.0,
            c.algorithm,
            c.variant,
            c.seconds * 1e3,
            c.cpu_seconds * 1e3,
            c.collisions,
            c.rounds,
            c.mean_depth_rel,
            c.full_depth_fraction * 100.0,
            c.degenerate
        ));
    }
    s
}

/// Throughput of the spring integrators on one model.
#[derive(Debug, Clone, Serialize)]
pub struct SpringsBench {
    /// Model name.
    pub model: String,
    /// "one" or "two" layers.
    pub layers: String,
    /// Mass points.
    pub points: usize,
    /// Springs.
    pub springs: usize,
    /// Integrator.
    pub integrator: String,
    /// Time step, s (symplectic: at 0.9 of its stability limit, one substep).
    pub dt: f64,
    /// Steps per second of wall time (the median run).
    pub steps_per_s: f64,
    /// Steps per second of wall time in the fastest run: on a machine
    /// whose speed drifts (a shared VM), the steadier figure for comparing
    /// two builds.
    pub best_steps_per_s: f64,
    /// Nanoseconds per spring per step (the median run).
    pub ns_per_spring: f64,
    /// Mean CG iterations per step (implicit).
    pub cg_iterations: f64,
}

/// What `bench springs` runs.
#[derive(Debug, Clone)]
pub struct SpringsBenchOptions {
    /// Symplectic steps per run.
    pub steps: usize,
    /// Implicit steps per run (each costs hundreds of explicit ones).
    pub implicit_steps: usize,
    /// Runs per row; the median is reported.
    pub runs: usize,
    /// Threads of the pool the steps run in (the goals are for one).
    pub threads: usize,
}

/// Runs each integrator on the cow's shell (one and two layers, porcelain)
/// after a small impulse, as the fracture pipeline runs it (the strain watch
/// of the fracture stage on, no extra strain pass, a checkpoint every 32
/// steps), in a pool of `opts.threads`, and reports the median throughput
/// of `opts.runs` runs, each from the same start, and the fastest run's.
pub fn springs(config: &Config, opts: &SpringsBenchOptions) -> Result<Vec<SpringsBench>, Error> {
    use crate::pipeline::{Breakable, Resolution, Setup};
    use crate::springs::{Integrator, Layers, Loads};
    let dir = crate::app::source_dir().join("tests/data");
    let s = scene::load(&dir.join("cow.obj"), config)?;
    let mat = config.materials.get("porcelain", "")?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads.max(1))
        .build()
        .map_err(|e| Error::Internal(format!("bench springs: thread pool: {e}")))?;
    let mut out = vec![];
    for layers in [Layers::One, Layers::Two] {
        // The simulator as the fracture pipeline sets it up.
        let setup = Setup {
            resolution: Resolution::Input,
            shell: crate::shell::ShellParams { thickness: 0.01, relative: true, ..Default::default() },
            layers: Some(layers),
            ..Default::default()
        };
        let prepared = Breakable::new(&s.links[0].mesh, mat, &setup)?.sim;
        let model = &prepared.model;
        for integ in
            [Integrator::SymplecticEuler, Integrator::ImplicitEuler { tolerance: 1e-6, max_iterations: 200 }]
        {
            let (dt, steps) = match integ {
                Integrator::SymplecticEuler => (0.9 * 0.9 * model.critical_dt(), opts.steps),
                _ => (1.0 / 240.0, opts.implicit_steps),
            };
            if steps == 0 {
                continue;
            }
            let mut start = prepared.clone();
            start.integrator = integ;
            let p = start.state.x[0];
            let loads = Loads::impulse([p.x, p.y, p.z], [0.0, 0.0, -0.1], 0.5, 0.0);
            let (mut walls, mut cg) = (vec![], 0u64);
            for _ in 0..opts.runs.max(1) {
                let mut sim = start.clone();
                cg = 0;
                let secs = pool.install(|| -> Result<f64, Error> {
                    let t0 = Instant::now();
                    for _ in 0..steps {
                        cg += sim.step(dt, &loads).map_err(|e| Error::Internal(e.to_string()))?.cg_iterations
                            as u64;
                    }
                    Ok(t0.elapsed().as_secs_f64())
                })?;
                walls.push(secs);
            }
            let fastest = walls.iter().copied().fold(f64::INFINITY, f64::min);
            let secs = median(&mut walls);
            out.push(SpringsBench {
                model: "cow".into(),
                layers: format!("{layers:?}").to_lowercase(),
                points: model.points,
                springs: model.a.len(),
                integrator: match integ {
                    Integrator::SymplecticEuler => "symplectic_euler".into(),
                    _ => "implicit_euler".into(),
                },
                dt,
                steps_per_s: steps as f64 / secs,
                best_steps_per_s: steps as f64 / fastest,
                ns_per_spring: secs / steps as f64 / model.a.len() as f64 * 1e9,
                cg_iterations: cg as f64 / steps as f64,
            });
        }
    }
    Ok(out)
}

/// Result of `bench bag`: a synthetic recording of what the node publishes.
#[derive(Debug, Clone, Serialize)]
pub struct BagBench {
    /// Simulated seconds recorded.
    pub seconds: f64,
    /// Messages written.
    pub messages: u64,
    /// File size, bytes.
    pub file_bytes: u64,
    /// CDR payload bytes before compression.
    pub payload_bytes: u64,
    /// Mean wall time per `write` (serialize + buffer; chunks compressed inline), µs.
    pub write_mean_us: f64,
    /// Slowest single `write` or `maybe_flush`, µs.
    pub write_max_us: f64,
    /// Messages written per second of wall time.
    pub write_msgs_per_s: f64,
    /// Wall time to read the whole file back (decompress, CRC, decode every message), s.
    pub read_s: f64,
    /// Messages read and decoded per second.
    pub read_msgs_per_s: f64,
}

/// Writes `seconds` of a synthetic node recording to a temporary bag and
/// reads it back: /tf and /fragments (20 fragments) at 100 Hz, a
/// 10,000-triangle MarkerArray and a fracture event once per second, an
/// impact every 0.5 s; a flush check after every message.
pub fn bag(seconds: f64) -> Result<BagBench, Error> {
    use crate::bag::{read_bag, BagWriter, ReadOptions, WriterOptions};
    use crate::msgs::*;
    let dir = tempfile::tempdir().map_err(|e| Error::Internal(format!("tempdir: {e}")))?;
    let path = dir.path().join("bench.mcap");
    let mut w = BagWriter::create(&path, &WriterOptions::default())?;
    let frag = |i: u32, t: f64| Fragment {
        object: "glass".into(),
        id: i,
        frame_id: format!("glass/fragment_{i}"),
        pose: Pose {
            position: Point { x: 0.01 * i as f64, y: t, z: 0.8 },
            orientation: Quaternion::default(),
        },
        twist: Twist::default(),
        mass: 0.01,
        half_extents: Vector3 { x: 0.01, y: 0.01, z: 0.01 },
        triangle_count: 500,
        created: Time::from_secs(0.1),
    };
    let tri =
        |k: usize| Point { x: (k % 97) as f64 * 1e-3, y: (k % 89) as f64 * 1e-3, z: (k % 83) as f64 * 1e-3 };
    let (mut n, mut payload, mut max_us, mut total_s) = (0u64, 0u64, 0f64, 0f64);
    let steps = (seconds * 100.0).round() as u64;
    let mut timed =
        |w: &mut BagWriter, f: &mut dyn FnMut(&mut BagWriter) -> Result<usize, crate::bag::BagError>| {
            let t0 = Instant::now();
            let bytes = f(w)?;
            w.maybe_flush(Instant::now())?;
            let dt = t0.elapsed().as_secs_f64();
            total_s += dt;
            max_us = max_us.max(dt * 1e6);
            n += 1;
            payload += bytes as u64;
            Ok::<(), crate::bag::BagError>(())
        };
    for s in 0..steps {
        let t = s as f64 * 0.01;
        let ns = s * 10_000_000;
        let header = Header { stamp: Time::from_secs(t), frame_id: "world".into() };
        let fa = FragmentArray { header: header.clone(), fragments: (0..20).map(|i| frag(i, t)).collect() };
        timed(&mut w, &mut |w| {
            w.write("/fragments", ns, ns, &fa)?;
            Ok(crate::bag::cdr::encode(&fa).map(|b| b.len()).unwrap_or(0))
        })?;
        let tf = TFMessage {
            transforms: (0..20)
                .map(|i| TransformStamped {
                    header: header.clone(),
                    child_frame_id: format!("glass/fragment_{i}"),
                    transform: Transform::default(),
                })
                .collect(),
        };
        timed(&mut w, &mut |w| {
            w.write("/tf", ns, ns, &tf)?;
            Ok(crate::bag::cdr::encode(&tf).map(|b| b.len()).unwrap_or(0))
        })?;
        if s % 50 == 0 {
            let im = Impact {
                header: header.clone(),
                object: "glass".into(),
                impulse: Vector3 { x: 0.2, y: 0.0, z: 0.0 },
                ..Impact::default()
            };
            timed(&mut w, &mut |w| {
                w.write("/impacts", ns, ns, &im)?;
                Ok(100)
            })?;
        }
        if s % 100 == 0 {
            let mk = MarkerArray {
                markers: vec![Marker {
                    header: header.clone(),
                    ns: "glass".into(),
                    type_: Marker::TRIANGLE_LIST,
                    points: (0..30_000).map(tri).collect(),
                    ..Marker::default()
                }],
            };
            timed(&mut w, &mut |w| {
                w.write("/markers", ns, ns, &mk)?;
                Ok(crate::bag::cdr::encode(&mk).map(|b| b.len()).unwrap_or(0))
            })?;
            let ev = FractureEvent {
                header: header.clone(),
                object: "glass".into(),
                splits: 40,
                new_fragment_ids: (0..20).collect(),
                ..FractureEvent::default()
            };
            timed(&mut w, &mut |w| {
                w.write("/fracture_events", ns, ns, &ev)?;
                Ok(100)
            })?;
        }
    }
    let summary = w.finish()?;
    let file_bytes = std::fs::metadata(&summary.file).map(|m| m.len()).unwrap_or(0);
    let t0 = Instant::now();
    let b = read_bag(&summary.file, &ReadOptions::default())?;
    let read_s = t0.elapsed().as_secs_f64();
    Ok(BagBench {
        seconds,
        messages: n,
        file_bytes,
        payload_bytes: payload,
        write_mean_us: total_s / n.max(1) as f64 * 1e6,
        write_max_us: max_us,
        write_msgs_per_s: n as f64 / total_s.max(1e-12),
        read_s,
        read_msgs_per_s: b.messages.len() as f64 / read_s.max(1e-12),
    })
}

/// One row of `shatter bench idle`: a scene of `cows` intact cows, one hit.
#[derive(Debug, Clone, serde::Serialize)]
pub struct IdleRow {
    /// Breakable cows in the scene.
    pub cows: usize,
    /// Building the world (a thick shell per cow), s.
    pub build_s: f64,
    /// Wall time per simulated second with nothing happening (median), s/s.
    pub idle_wall_per_sim_s: f64,
    /// Wall time per simulated second of one second that starts with an
    /// impact on cow 0 (the hit's spring/fracture window included; median), s/s.
    pub hit_wall_per_sim_s: f64,
    /// Whether the hit broke cow 0 (the same in every row).
    pub broke: bool,
}

/// The URDF of `n` cows (tests/data/cow.obj scaled to 0.3 m, porcelain, 4 mm
/// shells) on a 0.6 m grid on a floor.
fn cow_scene(n: usize) -> String {
    let cow = super::source_dir().join("tests/data/cow.obj");
    let mut s = String::from(
        "<robot name=\"cows\"><link name=\"world\"/><link name=\"floor\"><visual><origin xyz=\"0 0 -0.01\"/>\
         <geometry><box size=\"20 20 0.02\"/></geometry></visual></link>\
         <joint name=\"floor_joint\" type=\"fixed\"><parent link=\"world\"/><child link=\"floor\"/></joint>",
    );
    let side = (n as f64).sqrt().ceil() as usize;
    for i in 0..n {
        let (x, y) = ((i % side) as f64 * 0.6, (i / side) as f64 * 0.6);
        s += &format!(
            "<link name=\"cow{i}\"><visual><geometry><mesh filename=\"file://{}\" scale=\"0.03 0.03 0.03\"/>\
             </geometry></visual><shatter material=\"porcelain\" thickness=\"0.004\"/></link>\
             <joint name=\"cow{i}_joint\" type=\"floating\"><parent link=\"floor\"/><child link=\"cow{i}\"/>\
             <origin xyz=\"{x} {y} 0.112\" rpy=\"1.5707963 0 0\"/></joint>",
            cow.display()
        );
    }
    s + "</robot>"
}

/// `shatter bench idle`: what idle objects cost. For each count, a scene of
/// that many intact cows: one simulated second with nothing happening, then
/// one that starts with an impact (2 N*s, 5 mm, instantaneous) on cow 0;
/// wall time per simulated second of each (median of `runs`).
pub fn idle(config: &Config, counts: &[usize], runs: usize, progress: bool) -> Result<Vec<IdleRow>, Error> {
    use crate::world::{World, WorldParams};
    let mut rows = vec![];
    let bar = super::output::spinner(progress, "idle scaling");
    for &n in counts {
        let dir = std::env::temp_dir();
        let scene = crate::scene::load_urdf_str("cows", &cow_scene(n), &dir, config)?;
        let (mut idle, mut hit, mut build, mut broke) = (vec![], vec![], 0.0, false);
        for r in 0..runs.max(1) {
            bar.set_message(format!("{n} cows, run {}", r + 1));
            let t = Instant::now();
            let mut w = World::from_scene(&scene, config, &WorldParams::default())?;
            build = t.elapsed().as_secs_f64();
            let steps = (1.0 / w.params.rigid.dt).round() as usize;
            // Let them settle first (not measured), then a quiet second.
            for _ in 0..steps / 4 {
                w.step()?;
            }
            let t = Instant::now();
            for _ in 0..steps {
                w.step()?;
            }
            idle.push(t.elapsed().as_secs_f64());
            let target = w.objects[0].body.and_then(|b| w.rigid.center_of_mass(b)).unwrap_or_default();
            let t = Instant::now();
            let top = target + crate::geom::V3::new(0.0, 0.0, 0.1);
            let h = w.impact_spread(0, top, crate::geom::V3::new(0.0, 0.0, -2.0), 0.0, 0.005)?;
            for _ in 0..steps {
                w.step()?;
            }
            hit.push(t.elapsed().as_secs_f64());
            broke = h.is_some_and(|h| h.broke);
        }
        let med = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        rows.push(IdleRow {
            cows: n,
            build_s: build,
            idle_wall_per_sim_s: med(&mut idle),
            hit_wall_per_sim_s: med(&mut hit),
            broke,
        });
    }
    bar.finish_and_clear();
    Ok(rows)
}

/// The fragments written by `shatter fracture` into `dir` (its
/// fracture.json and fragment_*.obj, world frame, m), at rest, their
/// density (kg/m^3, total mass over total volume of the report) and the
/// object before the hit (intact.obj). Fragments whose surface encloses no
/// volume are left out.
pub fn fracture_fragments(dir: &Path) -> Result<FractureSet, Error> {
    /// The part of [`super::fracture::FractureReport`] read back.
    #[derive(serde::Deserialize)]
    struct Listed {
        fragments: Vec<super::fracture::FragmentEntry>,
        #[serde(default)]
        intact: Option<String>,
    }
    let read =
        |p: &Path| std::fs::read(p).map_err(|e| Error::Usage(format!("cannot read {}: {e}", p.display())));
    let obj = |p: &Path| -> Result<crate::mesh::TriMesh, Error> {
        Ok(mesh::parse(p, &read(p)?, mesh::MeshFormat::Obj, |p| std::fs::read(p))?)
    };
    let report_path = dir.join("fracture.json");
    let listed: Listed = serde_json::from_slice(&read(&report_path)?)
        .map_err(|e| Error::Usage(format!("{}: not a fracture report: {e}", report_path.display())))?;
    let (mut mass, mut volume) = (0.0, 0.0);
    let mut out = Vec::with_capacity(listed.fragments.len());
    for (k, e) in listed.fragments.iter().enumerate() {
        mass += e.mass;
        volume += e.volume;
        out.push((k, obj(&dir.join(&e.file))?, e.pose, e.side_triangles));
    }
    if !(volume > 0.0 && mass > 0.0) {
        return Err(Error::Usage(format!("{}: no fragment has a volume", report_path.display())));
    }
    let density = mass / volume;
    // The rest shape is only of use with every fragment's pose.
    let posed = out.iter().all(|e| e.2.is_some());
    let intact = match listed.intact {
        Some(file) if posed => Some(obj(&dir.join(file))?),
        _ => None,
    };
    let fragments = out
        .into_iter()
        .filter_map(|(k, m, pose, side)| {
            let mut f = crate::rigid::bench::resting_fragment(k as u32, m, density)?;
            if let Some(p) = pose {
                f.pose = p.isometry();
            }
            // With its side count, a fragment has its shell elements back
            // (if the OBJ kept its vertex and triangle order).
            f.side_triangles = side.unwrap_or(0);
            Some(f)
        })
        .collect();
    Ok(FractureSet { fragments, density, intact })
}

/// What [`fracture_fragments`] read.
pub struct FractureSet {
    /// The fragments, at rest where they were written (their poses from the
    /// report, when it has them).
    pub fragments: Vec<crate::fragments::Fragment>,
    /// Their density, kg/m^3 (their mass over their volume).
    pub density: f64,
    /// The whole object before the hit (`intact.obj`; `None` for reports
    /// without it or without the fragments' poses).
    pub intact: Option<crate::mesh::TriMesh>,
}
