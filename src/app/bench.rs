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
/// each, median time.
pub fn shell(
    models: &[(String, mesh::TriMesh)],
    eps: &[f64],
    algorithms: &[crate::shell::Algorithm],
    variants: bool,
    runs: usize,
    progress: bool,
) -> Result<Vec<ShellCell>, Error> {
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
            ..Default::default()
        };
        let mut results = vec![];
        for _ in 0..runs.max(1) {
            let t0 = Instant::now();
            let s = crate::shell::build(mesh, &params)?;
            results.push((t0.elapsed().as_secs_f64(), s.stats));
        }
        results.sort_by(|x, y| x.0.total_cmp(&y.0));
        let (secs, st) = results.swap_remove(results.len() / 2);
        cells.push(ShellCell {
            model: name.clone(),
            triangles: mesh.triangles.len(),
            epsilon_rel: e,
            algorithm: a.to_string(),
            variant: variant.to_string(),
            seconds: secs,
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

/// The shell benchmark as a Markdown table.
pub fn shell_table(cells: &[ShellCell]) -> String {
    let mut s = String::from(
        "| model | triangles | epsilon (diag) | algorithm | variant | ms | collisions | rounds | mean depth / eps | at full depth | degenerate |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for c in cells {
        s.push_str(&format!(
            "| {} | {} | {}% | {} | {} | {:.1} | {} | {} | {:.3} | {:.1}% | {} |\n",
            c.model,
            c.triangles,
            c.epsilon_rel * 100.0,
            c.algorithm,
            c.variant,
            c.seconds * 1e3,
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
    /// Steps per second of wall time.
    pub steps_per_s: f64,
    /// Nanoseconds per spring per step.
    pub ns_per_spring: f64,
    /// Mean CG iterations per step (implicit).
    pub cg_iterations: f64,
}

/// Runs `steps` steps of each integrator on the cow's shell (one and two
/// layers, porcelain) after a small impulse, and reports the throughput.
pub fn springs(config: &Config, steps: usize) -> Result<Vec<SpringsBench>, Error> {
    use crate::springs::{self, Impulse, Integrator, Layers, Loads, Simulator, SpringParams};
    let dir = crate::app::source_dir().join("tests/data");
    let s = scene::load(&dir.join("cow.obj"), config)?;
    let m = mesh::prepare("cow", &s.links[0].mesh, &config.mesh)?.mesh;
    let sh = crate::shell::build(
        &m,
        &crate::shell::ShellParams { thickness: 0.01, relative: true, ..Default::default() },
    )?;
    let mat = config.materials.get("porcelain", "")?;
    let mut out = vec![];
    for layers in [Layers::One, Layers::Two] {
        let model = springs::build(&sh, mat, &SpringParams { layers, ..Default::default() })
            .map_err(|e| Error::Internal(e.to_string()))?;
        for integ in
            [Integrator::SymplecticEuler, Integrator::ImplicitEuler { tolerance: 1e-6, max_iterations: 200 }]
        {
            let dt = match integ {
                Integrator::SymplecticEuler => 0.9 * 0.9 * model.critical_dt(),
                _ => 1.0 / 240.0,
            };
            let mut sim = Simulator::new(model.clone(), integ);
            let p = sim.state.x[0];
            let loads = Loads {
                impulses: vec![Impulse {
                    point: [p.x, p.y, p.z],
                    impulse: [0.0, 0.0, -0.1],
                    radius: 0.5,
                    start: 0.0,
                    duration: 0.0,
                }],
                ..Default::default()
            };
            let mut cg = 0u64;
            let t0 = Instant::now();
            for _ in 0..steps {
                cg += sim.step(dt, &loads).map_err(|e| Error::Internal(e.to_string()))?.cg_iterations as u64;
            }
            let secs = t0.elapsed().as_secs_f64();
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
                ns_per_spring: secs / steps as f64 / model.a.len() as f64 * 1e9,
                cg_iterations: cg as f64 / steps as f64,
            });
        }
    }
    Ok(out)
}
