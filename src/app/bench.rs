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
