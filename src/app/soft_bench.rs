//! `shatter bench soft`: shatter's thick shells against rapier3d 0.36's own
//! soft bodies with tearing (issue 10), on the same work: the paper's cow
//! (tests/data/cow.obj, 10.4 m long) and the 600-vertex wall of `bench
//! accuracy` (a 1.0 x 0.1 x 0.7 m box), one material, one impact (every
//! point within 5% of the diagonal of the highest vertex gets `speed` m/s
//! downwards), a fixed simulated time, no gravity, no ground. Each run's
//! wall time is the median of three.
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

fn shatter_run(o: &Object, opts: &SoftBenchOptions, fraction: f64) -> Result<Figures, Error> {
    let setup = Setup {
        resolution: Resolution::Input,
        shell: ShellParams { thickness: o.thickness, ..Default::default() },
        stability_fraction: fraction,
        ..Default::default()
    };
    let mat = material();
    let mut b = Breakable::new(&o.mesh, &mat, &setup)?;
    let (p, dir, r) = impact(&o.mesh);
    // The same kick as rapier's: every point within r (both layers) gets
    // the speed (a springs::Impulse would spread its momentum with a
    // linear falloff, three times the speed at its centre).
    for i in 0..b.sim.model.points {
        if (b.sim.model.rest[i] - p).norm() <= r {
            b.sim.state.v[i] += dir * opts.speed;
        }
    }
    b.sim.topology_changed();
    let m = &b.sim.model;
    let (points, elements, mass) = (m.points, m.triangles.len(), m.total_mass());
    let t0 = Instant::now();
    b.advance(opts.time, &Loads::default())?;
    let frags = b.fragments().len();
    let wall = t0.elapsed().as_secs_f64();
    let x = &b.sim.state.x;
    let disp = (0..b.sim.model.points).map(|i| (x[i] - b.sim.model.rest[i]).norm()).fold(0.0, f64::max);
    Ok((points, elements, mass, wall, frags, disp))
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
        let (_, _, _, rwall, rfrags, rdisp) = shatter_run(o, opts, REFERENCE_FRACTION)?;
        bar.inc(1);
        for f in FRACTIONS {
            let (wall, (pts, els, mass, _, frags, disp)) =
                median3(|| shatter_run(o, opts, f).map(|x| (x.3, x)))?;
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

/// The Markdown table of `rows`, with shatter's rate over each rapier row's.
pub fn table(rows: &[SoftRow]) -> String {
    let mut s = String::from(
        "| object | system | points | elements | wall s | sim s / wall s | shatter's rate / this | fragments (ref) | max displacement m (ref) | error: fragments, displacement |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let ours =
            rows.iter().find(|q| q.object == r.object && q.system == "shatter").map_or(f64::NAN, |q| q.rate);
        s += &format!(
            "| {} | {} | {} | {} | {:.3} | {:.3} | {} | {} ({}) | {:.4} ({:.4}) | {}, {:.1}% |\n",
            r.object,
            r.system,
            r.points,
            r.elements,
            r.wall_s,
            r.rate,
            if r.system == "shatter" { "1".into() } else { format!("{:.2}x", ours / r.rate) },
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
