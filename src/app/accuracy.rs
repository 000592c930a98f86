//! `shatter bench accuracy`: run time against error for the spring
//! integrators, the study that chooses the default (issue 4).
//!
//! Each run simulates `duration` seconds after an impulse on the model and
//! is compared, at the end, with a reference run (symplectic Euler at 1e-6 s,
//! automatically substepped below its stability limit): the largest vertex
//! displacement difference (m) and the difference in the largest strain of an
//! outer spring reached during the run (the fracture criterion's input).

use std::{path::Path, time::Instant};

use serde::Serialize;

use crate::{
    config::Config,
    geom::P3,
    mesh, scene,
    shell::{self, ShellParams},
    springs::{self, Integrator, Layers, Loads, Simulator, SpringModel, SpringParams},
    Error,
};

/// One run of the study.
#[derive(Debug, Clone, Serialize)]
pub struct AccuracyRow {
    /// Model name.
    pub model: String,
    /// Integrator ("symplectic_euler" or "implicit_euler").
    pub integrator: String,
    /// Requested step, s.
    pub dt: f64,
    /// CG tolerance (implicit), unitless; 0 for symplectic.
    pub tolerance: f64,
    /// Wall-clock seconds per simulated second.
    pub wall_per_sim_s: f64,
    /// Largest vertex displacement difference from the reference at the end, m.
    pub displacement_error: f64,
    /// Difference of the largest outer-spring strain reached, unitless.
    pub strain_error: f64,
    /// Largest strain reached, unitless.
    pub max_strain: f64,
    /// Mean CG iterations per step (implicit).
    pub cg_iterations: f64,
    /// Substeps per step (symplectic).
    pub substeps: u32,
}

struct Outcome {
    x: Vec<P3>,
    max_strain: f64,
    wall: f64,
    cg: f64,
    substeps: u32,
}

fn simulate(
    model: &SpringModel,
    integ: Integrator,
    dt: f64,
    duration: f64,
    loads: &Loads,
) -> Result<Outcome, Error> {
    let mut sim = Simulator::new(model.clone(), integ);
    let steps = (duration / dt).round().max(1.0) as usize;
    let dt = duration / steps as f64;
    let mut max_strain = f64::NEG_INFINITY;
    let (mut cg, mut sub) = (0u64, 0u32);
    let t0 = Instant::now();
    for _ in 0..steps {
        let r = sim.step(dt, loads).map_err(|e| Error::Internal(e.to_string()))?;
        max_strain = max_strain.max(r.max_strain);
        cg += r.cg_iterations as u64;
        sub = r.substeps;
    }
    Ok(Outcome {
        x: sim.state.x,
        max_strain,
        wall: t0.elapsed().as_secs_f64(),
        cg: cg as f64 / steps as f64,
        substeps: sub,
    })
}

/// The paper's scenes, cleaned: the cow (tests/data/cow.obj, 2,903
/// vertices) and the 600-vertex wall (a 1.0 x 0.1 x 0.7 m box, edges of at
/// most 6 cm), m.
pub fn cow_and_wall(config: &Config) -> Result<(mesh::TriMesh, mesh::TriMesh), Error> {
    let dir = crate::app::source_dir().join("tests/data");
    let s = scene::load(&dir.join("cow.obj"), config)?;
    let cow = mesh::prepare("cow", &s.links[0].mesh, &config.mesh)?.mesh;
    let tess = mesh::primitives::Tessellation { max_edge: Some(0.06), ..Default::default() };
    let wall = mesh::primitives::cuboid([1.0, 0.1, 0.7], &tess)?;
    let wall = mesh::prepare("wall", &wall, &config.mesh)?.mesh;
    Ok((cow, wall))
}

/// The study's models: the cow (one and two layers) and a 600-vertex wall,
/// with the impulse that drives each.
pub fn models(config: &Config) -> Result<Vec<(String, SpringModel, Loads)>, Error> {
    let (cow, wall) = cow_and_wall(config)?;
    let cow_shell =
        shell::build(&cow, &ShellParams { thickness: 0.01, relative: true, ..Default::default() })?;
    let wall_shell = shell::build(&wall, &ShellParams { thickness: 0.05, ..Default::default() })?;
    let porcelain = config.materials.get("porcelain", "")?;
    let tile = config.materials.get("ceramic_tile", "")?;
    let m = |sh: &shell::Shell, mat, layers| {
        springs::build(sh, mat, &SpringParams { layers, ..Default::default() })
            .map_err(|e| Error::Internal(e.to_string()))
    };
    let hit = |sh: &shell::Shell, j: f64| {
        let top =
            sh.outer.positions.iter().copied().max_by(|a, b| a.z.total_cmp(&b.z)).unwrap_or(P3::origin());
        Loads::impulse([top.x, top.y, top.z], [0.0, 0.0, -j], 0.05 * sh.outer.aabb().diagonal(), 2e-3)
    };
    Ok(vec![
        (
            format!("cow one-layer ({} v)", cow.vertex_count()),
            m(&cow_shell, porcelain, Layers::One)?,
            hit(&cow_shell, 5.0),
        ),
        (
            format!("cow two-layer ({} v)", 2 * cow.vertex_count()),
            m(&cow_shell, porcelain, Layers::Two)?,
            hit(&cow_shell, 5.0),
        ),
        (
            format!("wall one-layer ({} v)", wall.vertex_count()),
            m(&wall_shell, tile, Layers::One)?,
            hit(&wall_shell, 0.5),
        ),
    ])
}

/// Runs the study over `models`; `progress` shows a bar.
pub fn run(
    models: &[(String, SpringModel, Loads)],
    duration: f64,
    progress: bool,
) -> Result<Vec<AccuracyRow>, Error> {
    let implicit_dts = [1e-4, 1e-3, 1.0 / 240.0, 1.0 / 60.0, 1.0 / 30.0];
    let tolerances = [1e-3, 1e-6];
    let per_model = 1 + 3 + implicit_dts.len() * tolerances.len();
    let bar = if progress {
        indicatif::ProgressBar::new((models.len() * per_model) as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("bench accuracy {bar:30} {pos}/{len} {msg}")
            .expect("template"),
    );
    let mut rows = vec![];
    for (name, model, loads) in models {
        bar.set_message(format!("{name}: reference"));
        let reference = simulate(model, Integrator::SymplecticEuler, 1e-6, duration, loads)?;
        bar.inc(1);
        let crit = model.critical_dt();
        let mut push = |o: Outcome, integ: &str, dt: f64, tol: f64| {
            let err = o.x.iter().zip(&reference.x).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
            rows.push(AccuracyRow {
                model: name.clone(),
                integrator: integ.into(),
                dt,
                tolerance: tol,
                wall_per_sim_s: o.wall / duration,
                displacement_error: err,
                strain_error: (o.max_strain - reference.max_strain).abs(),
                max_strain: o.max_strain,
                cg_iterations: o.cg,
                substeps: o.substeps,
            });
        };
        for f in [0.9, 0.5, 0.25] {
            bar.set_message(format!("{name}: symplectic {f} of the limit"));
            push(
                simulate(model, Integrator::SymplecticEuler, f * crit, duration, loads)?,
                "symplectic_euler",
                f * crit,
                0.0,
            );
            bar.inc(1);
        }
        for &dt in &implicit_dts {
            for &tol in &tolerances {
                bar.set_message(format!("{name}: implicit dt {dt:.1e} tol {tol:.0e}"));
                let integ = Integrator::ImplicitEuler { tolerance: tol, max_iterations: 500 };
                push(simulate(model, integ, dt, duration, loads)?, "implicit_euler", dt, tol);
                bar.inc(1);
            }
        }
    }
    bar.finish_and_clear();
    Ok(rows)
}

/// The rows as CSV text.
pub fn csv(rows: &[AccuracyRow]) -> String {
    let mut s = String::from(
        "model,integrator,dt_s,cg_tolerance,wall_s_per_sim_s,displacement_error_m,strain_error,max_strain,cg_iterations,substeps\n",
    );
    for r in rows {
        s.push_str(&format!(
            "{},{},{:e},{:e},{:e},{:e},{:e},{:e},{:.2},{}\n",
            r.model,
            r.integrator,
            r.dt,
            r.tolerance,
            r.wall_per_sim_s,
            r.displacement_error,
            r.strain_error,
            r.max_strain,
            r.cg_iterations,
            r.substeps
        ));
    }
    s
}

/// Draws the Pareto plot (run time against displacement error, log-log) to `path`.
pub fn plot(rows: &[AccuracyRow], path: &Path) -> Result<(), Error> {
    use plotters::prelude::*;
    crate::app::plot::fonts();
    let err = |e: &dyn std::fmt::Display| Error::Internal(format!("plot: {e}"));
    let (w, h) = (1100u32, 700u32);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let pos = |v: f64| v.max(1e-16);
        let xs: Vec<f64> = rows.iter().map(|r| pos(r.wall_per_sim_s)).collect();
        let ys: Vec<f64> = rows.iter().map(|r| pos(r.displacement_error)).collect();
        let (x0, x1) = (
            xs.iter().copied().fold(f64::INFINITY, f64::min) / 2.0,
            xs.iter().copied().fold(0.0, f64::max) * 2.0,
        );
        let (y0, y1) = (
            ys.iter().copied().fold(f64::INFINITY, f64::min) / 2.0,
            ys.iter().copied().fold(0.0, f64::max) * 2.0,
        );
        let mut chart = ChartBuilder::on(&root)
            .caption("Spring integrators: run time against error (lower left is better)", ("sans-serif", 24))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(90)
            .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc("wall-clock seconds per simulated second")
            .y_desc("max vertex displacement error, m")
            .x_label_formatter(&|v| format!("{v:.0e}"))
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .label_style(("sans-serif", 15))
            .draw()
            .map_err(|e| err(&e))?;
        let mut series: Vec<(String, Vec<(f64, f64)>)> = vec![];
        for r in rows {
            let key = if r.integrator == "implicit_euler" {
                format!("{}, implicit tol {:.0e}", r.model, r.tolerance)
            } else {
                format!("{}, symplectic", r.model)
            };
            let p = (pos(r.wall_per_sim_s), pos(r.displacement_error));
            match series.iter_mut().find(|s| s.0 == key) {
                Some(s) => s.1.push(p),
                None => series.push((key, vec![p])),
            }
        }
        for (i, (key, pts)) in series.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            chart
                .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
                .map_err(|e| err(&e))?
                .label(key.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(3)));
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 4, color.filled()))).map_err(|e| err(&e))?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| err(&e))?;
        root.present().map_err(|e| err(&e))?;
    }
    crate::app::plot::write_png(path, &buf, w, h)
}
