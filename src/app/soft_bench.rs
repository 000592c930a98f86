//! `shatter bench soft`: shatter's thick shells against rapier3d 0.36's own
//! soft bodies with tearing (issue 10), on the same work: the paper's cow
//! (tests/data/cow.obj, 10.4 m long) and the 600-vertex wall of `bench
//! accuracy` (a 1.0 x 0.1 x 0.7 m box), one material, one impact (every
//! point within 5% of the diagonal of the highest vertex gets `speed` m/s
//! downwards), a fixed simulated time, no gravity, no ground, one thread
//! for each. Wall times are medians: of three runs for rapier, of 5 to 201
//! (at least 0.5 s in all) for shatter's millisecond runs.
//!
//! The material is soft (E 10 kPa, nu 0.3, 1,100 kg/m^3, failure strain
//! 0.3 in both): rapier's constraints take natural frequencies capped by its
//! substep rate, so a stiff material (porcelain's 70 GPa) is not something
//! it can represent at its time steps; on this one both model the same
//! physics.
//!
//! Each system's error is against its own converged reference: rapier with
//! 4x the substeps, shatter with 1/16 of its default substep (0.9 of the
//! stability limit; also run at 0.45 and 0.225 of it). Errors: the
//! fragment count's difference and the relative difference of the largest
//! displacement of a point from its rest position at the end.

use std::time::Instant;

use serde::Serialize;

use crate::config::{Behaviour, Config, Material};
use crate::geom::{P3, V3};
use crate::pipeline::{Breakable, Resolution, Setup};
use crate::rigid::soft::{self, SoftCase, SoftModel};
use crate::shell::ShellParams;
use crate::springs::Loads;
use crate::{mesh, Error};

/// The benchmark's settings.
#[derive(Debug, Clone)]
pub struct SoftBenchOptions {
    /// Simulated time, s.
    pub time: f64,
    /// Impact speed of the hit points, m/s.
    pub speed: f64,
    /// rapier's step, s, and substeps.
    pub dt: f64,
    /// rapier's substeps per step.
    pub substeps: usize,
}

impl Default for SoftBenchOptions {
    fn default() -> Self {
        SoftBenchOptions { time: 0.1, speed: 8.0, dt: 1.0 / 60.0, substeps: 4 }
    }
}

/// One system on one object.
#[derive(Debug, Clone, Serialize)]
pub struct SoftRow {
    /// The object.
    pub object: String,
    /// `shatter` (thick shell, springs, fracture) or `rapier surface` / `rapier volume`.
    pub system: String,
    /// Points (particles) and elements (triangles or tetrahedra).
    pub points: usize,
    /// See `points`.
    pub elements: usize,
    /// Mass of the body, kg.
    pub mass: f64,
    /// Wall time of the simulation, s.
    pub wall_s: f64,
    /// Simulated seconds per wall second.
    pub rate: f64,
    /// Fragments at the end.
    pub fragments: usize,
    /// Largest displacement of a point from rest at the end, m.
    pub max_displacement: f64,
    /// The same two of the converged reference.
    pub ref_fragments: usize,
    /// See `ref_fragments`, m.
    pub ref_max_displacement: f64,
    /// Wall time of the reference, s.
    pub ref_wall_s: f64,
    /// |fragments - reference's|.
    pub fragment_error: usize,
    /// |max displacement - reference's| / reference's.
    pub displacement_error: f64,
}

/// The soft material of the comparison.
pub fn material() -> Material {
    let e = 1.0e4;
    Material {
        name: "soft (E 10 kPa)".into(),
        density: 1100.0,
        youngs_modulus: e,
        poisson_ratio: 0.3,
        tensile_strength: 0.3 * e,
        compressive_strength: 0.3 * e,
        fracture_toughness: 1.0,
        behaviour: Behaviour::Brittle,
        default_thickness: 0.01,
        color: [0.8, 0.8, 0.8, 1.0],
    }
}

struct Object {
    name: String,
    mesh: mesh::TriMesh,
    thickness: f64,
}

fn objects(config: &Config) -> Result<Vec<Object>, Error> {
    let (cow, wall) = super::accuracy::cow_and_wall(config)?;
    let d = cow.aabb().diagonal();
    Ok(vec![
        Object { name: format!("cow ({} v)", cow.vertex_count()), thickness: 0.01 * d, mesh: cow },
        Object { name: format!("wall ({} v)", wall.vertex_count()), thickness: 0.05, mesh: wall },
    ])
}

/// The impact: the highest vertex, 5% of the diagonal, straight down.
fn impact(m: &mesh::TriMesh) -> (P3, V3, f64) {
    let top = m.positions.iter().copied().max_by(|a, b| a.z.total_cmp(&b.z)).unwrap_or(P3::origin());
    (top, -V3::z(), 0.05 * m.aabb().diagonal())
}

type Figures = (usize, usize, f64, f64, usize, f64);

/// shatter's substeps, as fractions of its stability limit (0.9: the default).
const FRACTIONS: [f64; 3] = [0.9, 0.45, 0.225];
/// shatter's reference: 1/16 of the default substep.
const REFERENCE_FRACTION: f64 = 0.9 / 16.0;

/// Median wall time of three runs of `f` (the other figures are the same
/// in each: deterministic).
fn median3<T, F: FnMut() -> Result<(f64, T), Error>>(mut f: F) -> Result<(f64, T), Error> {
    let (a, out) = f()?;
    let (b, _) = f()?;
    let (c, _) = f()?;
    let mut w = [a, b, c];
    w.sort_by(f64::total_cmp);
    Ok((w[1], out))
}

/// shatter's runs of one case: at least this many...
const SHATTER_MIN_RUNS: usize = 5;
/// ...and more until they add up to this much wall time, s...
const SHATTER_MIN_WALL_S: f64 = 0.5;
/// ...but never more than this many.
const SHATTER_MAX_RUNS: usize = 201;

/// shatter on `o` at `fraction` of its stability limit, on one thread (as
/// rapier runs): the object is prepared once (shell and spring model, not
/// timed, as rapier's soft body is built outside its timing), then its
/// copies are hit and advanced by the simulated time and their fragments
/// extracted, the median wall time of those runs ([`SHATTER_MIN_RUNS`] to
/// [`SHATTER_MAX_RUNS`], at least [`SHATTER_MIN_WALL_S`] in all; a single
/// run for the reference).
fn shatter_run(o: &Object, opts: &SoftBenchOptions, fraction: f64, timed: bool) -> Result<Figures, Error> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .map_err(|e| Error::Internal(format!("bench soft: one-thread pool: {e}")))?;
    pool.install(|| {
        let setup = Setup {
            resolution: Resolution::Input,
            shell: ShellParams { thickness: o.thickness, ..Default::default() },
            stability_fraction: fraction,
            ..Default::default()
        };
        let mat = material();
        let prepared = Breakable::new(&o.mesh, &mat, &setup)?;
        let (p, dir, r) = impact(&o.mesh);
        let (mut walls, mut total) = (vec![], 0.0);
        loop {
            let mut b = prepared.clone();
            // The same kick as rapier's: every point within r (both layers)
            // gets the speed (a springs::Impulse would spread its momentum
            // with a linear falloff, three times the speed at its centre).
            for i in 0..b.sim.model.points {
                if (b.sim.model.rest[i] - p).norm() <= r {
                    b.sim.state.v[i] += dir * opts.speed;
                }
            }
            b.sim.state_changed();
            let t0 = Instant::now();
            b.advance(opts.time, &Loads::default())?;
            let frags = b.fragments().len();
            let wall = t0.elapsed().as_secs_f64();
            walls.push(wall);
            total += wall;
            let enough = walls.len() >= SHATTER_MAX_RUNS
                || (walls.len() >= SHATTER_MIN_RUNS && total >= SHATTER_MIN_WALL_S);
            if !timed || enough {
                walls.sort_by(f64::total_cmp);
                let m = &prepared.sim.model;
                let x = &b.sim.state.x;
                let disp =
                    (0..b.sim.model.points).map(|i| (x[i] - b.sim.model.rest[i]).norm()).fold(0.0, f64::max);
                return Ok((
                    m.points,
                    m.triangles.len(),
                    m.total_mass(),
                    walls[walls.len() / 2],
                    frags,
                    disp,
                ));
            }
        }
    })
}

fn row(
    object: &str,
    system: &str,
    (points, elements, mass): (usize, usize, f64),
    run: (f64, usize, f64),
    reference: (f64, usize, f64),
    time: f64,
) -> SoftRow {
    let (wall_s, fragments, max_displacement) = run;
    let (ref_wall_s, ref_fragments, ref_max_displacement) = reference;
    SoftRow {
        object: object.into(),
        system: system.into(),
        points,
        elements,
        mass,
        wall_s,
        rate: if wall_s > 0.0 { time / wall_s } else { f64::INFINITY },
        fragments,
        max_displacement,
        ref_fragments,
        ref_max_displacement,
        ref_wall_s,
        fragment_error: fragments.abs_diff(ref_fragments),
        displacement_error: (max_displacement - ref_max_displacement).abs()
            / ref_max_displacement.max(1e-300),
    }
}

/// Runs the comparison (progress on stderr when `progress`).
pub fn run(config: &Config, opts: &SoftBenchOptions, progress: bool) -> Result<Vec<SoftRow>, Error> {
    let objs = objects(config)?;
    let bar = super::output::bar(progress, (objs.len() * 6) as u64, "soft bodies");
    let mut rows = vec![];
    let mat = material();
    for o in &objs {
        bar.set_message(format!("{}: shatter", o.name));
        let (_, _, _, rwall, rfrags, rdisp) = shatter_run(o, opts, REFERENCE_FRACTION, false)?;
        bar.inc(1);
        for f in FRACTIONS {
            let (pts, els, mass, wall, frags, disp) = shatter_run(o, opts, f, true)?;
            let system =
                if f == 0.9 { "shatter".to_string() } else { format!("shatter, dt {f} of the limit") };
            rows.push(row(
                &o.name,
                &system,
                (pts, els, mass),
                (wall, frags, disp),
                (rwall, rfrags, rdisp),
                opts.time,
            ));
        }
        bar.inc(1);
        let (p, dir, radius) = impact(&o.mesh);
        for (system, model) in [
            ("rapier surface", SoftModel::Surface { thickness: o.thickness }),
            ("rapier volume", SoftModel::Volume { cell: 0.04 * o.mesh.aabb().diagonal() }),
        ] {
            bar.set_message(format!("{}: {system}", o.name));
            let case = SoftCase {
                positions: o.mesh.positions.clone(),
                triangles: o.mesh.triangles.clone(),
                model,
                material: (mat.youngs_modulus, mat.poisson_ratio, mat.density),
                tear_strain: mat.tensile_failure_strain(),
                dt: opts.dt,
                substeps: opts.substeps,
                time: opts.time,
                point: p,
                dir,
                radius,
                speed: opts.speed,
            };
            let (wall, a) = median3(|| soft::run(&case).map(|a| (a.wall_s, a)).map_err(Error::from))?;
            let a = soft::SoftRun { wall_s: wall, ..a };
            bar.inc(1);
            let r = soft::run(&SoftCase { substeps: 4 * opts.substeps, ..case })?;
            bar.inc(1);
            rows.push(row(
                &o.name,
                system,
                (a.particles, a.elements, a.mass),
                (a.wall_s, a.fragments, a.max_displacement),
                (r.wall_s, r.fragments, r.max_displacement),
                opts.time,
            ));
        }
    }
    bar.finish_and_clear();
    Ok(rows)
}

/// The Markdown table of `rows`: for each rapier row, the rate of the
/// fastest shatter row at least as accurate ([`as_accurate`]) over its own.
pub fn table(rows: &[SoftRow]) -> String {
    let mut s = String::from(
        "| object | system | points | elements | wall ms | sim s / wall s | as accurate shatter's rate / this | fragments (ref) | max displacement m (ref) | error: fragments, displacement |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let ratio = if r.system.starts_with("shatter") {
            "-".to_string()
        } else {
            match as_accurate(rows, r) {
                Some(q) => format!("{:.0}x ({})", q.rate / r.rate, q.system),
                None => "none as accurate".into(),
            }
        };
        s += &format!(
            "| {} | {} | {} | {} | {:.3} | {:.3} | {} | {} ({}) | {:.4} ({:.4}) | {}, {:.1}% |\n",
            r.object,
            r.system,
            r.points,
            r.elements,
            r.wall_s * 1e3,
            r.rate,
            ratio,
            r.fragments,
            r.ref_fragments,
            r.max_displacement,
            r.ref_max_displacement,
            r.fragment_error,
            100.0 * r.displacement_error
        );
    }
    s
}

/// The fastest shatter row on `other`'s object whose errors (fragments and
/// displacement, each against its own reference) are both at most
/// `other`'s; None if no shatter row is as accurate.
pub fn as_accurate<'a>(rows: &'a [SoftRow], other: &SoftRow) -> Option<&'a SoftRow> {
    rows.iter()
        .filter(|q| q.object == other.object && q.system.starts_with("shatter"))
        .filter(|q| {
            q.fragment_error <= other.fragment_error && q.displacement_error <= other.displacement_error
        })
        .max_by(|a, b| a.rate.total_cmp(&b.rate))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(system: &str, rate: f64, fragment_error: usize, displacement_error: f64) -> SoftRow {
        SoftRow {
            object: "wall".into(),
            system: system.into(),
            points: 0,
            elements: 0,
            mass: 1.0,
            wall_s: 0.1 / rate,
            rate,
            fragments: 1,
            max_displacement: 0.0,
            ref_fragments: 1,
            ref_max_displacement: 0.0,
            ref_wall_s: 0.0,
            fragment_error,
            displacement_error,
        }
    }

    #[test]
    fn the_comparison_takes_the_fastest_shatter_run_at_least_as_accurate() {
        let rows = vec![
            row("shatter", 30.0, 2, 0.77),
            row("shatter, dt 0.45 of the limit", 19.0, 0, 0.026),
            row("shatter, dt 0.225 of the limit", 9.5, 0, 0.019),
            row("rapier surface", 6.0, 0, 0.006),
            row("rapier volume", 0.14, 1, 0.047),
            row("rapier other", 0.2, 0, 0.02),
        ];
        // Both errors must be at most the other's: the default step is
        // faster but less accurate than rapier's volume.
        assert_eq!(as_accurate(&rows, &rows[4]).unwrap().system, "shatter, dt 0.45 of the limit");
        assert_eq!(as_accurate(&rows, &rows[5]).unwrap().system, "shatter, dt 0.225 of the limit");
        assert!(as_accurate(&rows, &rows[3]).is_none());
        let t = table(&rows);
        assert!(t.contains("| 136x (shatter, dt 0.45 of the limit) |"), "{t}");
        assert!(t.contains("| none as accurate |"), "{t}");
        // Another object's rows do not count.
        let other = SoftRow { object: "cow".into(), ..rows[4].clone() };
        assert!(as_accurate(&rows, &other).is_none());
    }
}
