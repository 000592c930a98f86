//! Benchmark of the rigid stage: `n` pebble-like fragments (stretched,
//! radially jittered icospheres of 1 to 2.4 cm, 42 vertices, convex-hull
//! colliders) dropped 5 cm onto a fixed table, stepped at the default dt
//! (1/240 s). Measures the conversion of fragments into bodies and the
//! stepping rate, over all steps and over the busy ones (more than half the
//! bodies awake). Wall-clock figures: run it on an idle machine.

use std::time::Instant;

use nalgebra::{Isometry3, Rotation3};
use serde::Serialize;

use super::{RigidError, RigidParams, RigidWorld, StaticShape};
use crate::{
    fragments::{of_closed_surface, Fragment, RigidMotion},
    geom::{P3, V3},
    mesh::{primitives, TriMesh},
};

/// One benchmark result.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BenchRow {
    /// Fragments.
    pub n: usize,
    /// Steps simulated.
    pub steps: usize,
    /// Time step, s.
    pub dt: f64,
    /// Time to turn the `n` fragments into bodies (one `add_fragments`), ms.
    pub convert_ms: f64,
    /// Wall time of all steps, s.
    pub step_s: f64,
    /// Steps per second of wall time.
    pub steps_per_s: f64,
    /// Steps after which more than half the bodies were awake.
    pub busy_steps: usize,
    /// Busy steps per second of their wall time.
    pub busy_steps_per_s: f64,
    /// Bodies asleep at the end.
    pub sleeping: usize,
}

/// How the fragments start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Layout {
    /// One layer, a square grid 3 cm apart, on a table just large enough.
    Spread,
    /// Layers of at most 10 x 10, 3 cm apart, on a 33 cm table: a pile
    /// (most of a 1000 fall off the table onto the ground).
    Pile,
}

/// A small seeded generator (Knuth's MMIX LCG).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// A fragment at rest with closed surface `surface` (world frame, m) and
/// density `density` (kg/m^3), without spring points; `None` if the surface
/// encloses no volume.
pub fn resting_fragment(id: u32, surface: TriMesh, density: f64) -> Option<Fragment> {
    let solid = of_closed_surface(&surface.positions, &surface.triangles, density).ok()?;
    Some(Fragment {
        id,
        triangles: Vec::new(),
        points: Vec::new(),
        mass: solid.mass,
        motion: RigidMotion {
            mass: solid.mass,
            com: solid.com,
            linear: V3::zeros(),
            angular: V3::zeros(),
            momentum: V3::zeros(),
            angular_momentum: V3::zeros(),
        },
        pose: Isometry3::identity(),
        surface,
        side_triangles: 0,
        solid: Some(solid),
    })
}

/// `n` pebble-like fragments in a grid of at most 10 x 10 per layer, 3 cm
/// apart, the lowest layer `z0` (m) high, centred on x = y = 0.
pub fn pebbles(n: usize, z0: f64, seed: u64) -> Vec<Fragment> {
    pebble_grid(n, 10, z0, seed)
}

/// `n` pebble-like fragments in layers of at most `per_row` x `per_row`,
/// 3 cm apart, the lowest layer `z0` (m) high, centred on x = y = 0.
pub fn pebble_grid(n: usize, per_row: usize, z0: f64, seed: u64) -> Vec<Fragment> {
    let mut rng = Lcg(seed);
    let base = primitives::icosphere(1);
    let k = ((n as f64).sqrt().ceil() as usize).clamp(1, per_row.max(1));
    let spacing = 0.03;
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let (layer, cell) = (i / (k * k), i % (k * k));
        let centre = V3::new(
            (cell % k) as f64 * spacing - (k - 1) as f64 * spacing / 2.0,
            (cell / k) as f64 * spacing - (k - 1) as f64 * spacing / 2.0,
            z0 + layer as f64 * spacing,
        );
        let rot =
            Rotation3::from_euler_angles(rng.range(-3.0, 3.0), rng.range(-3.0, 3.0), rng.range(-3.0, 3.0));
        let stretch = V3::new(rng.range(0.008, 0.012), rng.range(0.006, 0.01), rng.range(0.005, 0.008));
        let mut m = base.clone();
        for p in &mut m.positions {
            let jitter = 1.0 + rng.range(-0.1, 0.1);
            *p = P3::from(centre + rot * p.coords.component_mul(&stretch) * jitter);
        }
        if let Some(f) = resting_fragment(i as u32, m, 2400.0) {
            out.push(f);
        }
    }
    out
}

/// Drops `n` fragments onto a table ([`Layout::Spread`]) and steps
/// `steps` times at 1/240 s, with the default parameters.
pub fn bench(n: usize, steps: usize) -> BenchRow {
    bench_layout(n, steps, Layout::Spread, &RigidParams::default()).expect("default parameters are valid")
}

/// [`bench()`] with a choice of layout and parameters (`base`, with the
/// debris budget raised to `n`): an error if they are invalid.
pub fn bench_layout(
    n: usize,
    steps: usize,
    layout: Layout,
    base: &RigidParams,
) -> Result<BenchRow, RigidError> {
    let params = RigidParams { max_fragments: n.max(1), max_fragments_per_object: n.max(1), ..base.clone() };
    let mut world = RigidWorld::new(&params)?;
    let per_row = match layout {
        Layout::Spread => (n as f64).sqrt().ceil() as usize,
        Layout::Pile => 10,
    };
    let side = 0.03 * (per_row.min(n.max(1)) + 1) as f64;
    world
        .add_static_primitive(
            "table",
            &Isometry3::translation(0.0, 0.0, 0.35),
            &StaticShape::Box { size: [side, side, 0.7] },
        )
        .expect("valid table");
    let frags = pebble_grid(n, per_row, 0.75, 1);
    let t0 = Instant::now();
    let added = world.add_fragments(0, &frags, 2400.0).expect("valid density");
    let convert_ms = t0.elapsed().as_secs_f64() * 1e3;
    debug_assert!(added.removed.is_empty());
    let (mut busy_steps, mut busy_s) = (0, 0.0);
    let t1 = Instant::now();
    for _ in 0..steps {
        let t = Instant::now();
        let rep = world.step();
        if 2 * rep.sleeping < n {
            busy_steps += 1;
            busy_s += t.elapsed().as_secs_f64();
        }
    }
    let step_s = t1.elapsed().as_secs_f64();
    let rate = |k: usize, s: f64| if s > 0.0 { k as f64 / s } else { f64::INFINITY };
    Ok(BenchRow {
        n,
        steps,
        dt: params.dt,
        convert_ms,
        step_s,
        steps_per_s: rate(steps, step_s),
        busy_steps,
        busy_steps_per_s: rate(busy_steps, busy_s),
        sleeping: world.sleeping(),
    })
}

/// Conversion of given fragments into bodies ([`convert`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConvertRow {
    /// Fragments given.
    pub fragments: usize,
    /// Bodies made.
    pub bodies: usize,
    /// Time of one `add_fragments` of all of them, median over the runs, ms.
    pub convert_ms: f64,
    /// Per collider kind: bodies, and their summed conversion time, ms (one
    /// `add_fragment` each, median over the runs).
    pub by_kind: Vec<KindRow>,
}

/// One collider kind of a [`ConvertRow`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KindRow {
    /// "box", "hull" or "decomposition".
    pub kind: String,
    /// Bodies of this kind.
    pub bodies: usize,
    /// Their summed conversion time, ms.
    pub ms: f64,
    /// Vertices of their surfaces, the most of any.
    pub max_vertices: usize,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Times the conversion of `fragments` (density `density`, kg/m^3) into
/// bodies of a fresh world with the default parameters and no budget
/// limit: the whole batch `runs` times, then each fragment alone, for the
/// split by collider kind. Wall-clock figures: run it on an idle machine.
pub fn convert(
    fragments: &[Fragment],
    density: f64,
    runs: usize,
    params: &RigidParams,
) -> Result<ConvertRow, super::RigidError> {
    let n = fragments.len().max(1);
    let params = RigidParams { max_fragments: n, max_fragments_per_object: n, ..params.clone() };
    let runs = runs.max(1);
    let mut totals = Vec::with_capacity(runs);
    let mut bodies = 0;
    for _ in 0..runs {
        let mut world = RigidWorld::new(&params)?;
        let t = Instant::now();
        let added = world.add_fragments(0, fragments, density)?;
        totals.push(t.elapsed().as_secs_f64() * 1e3);
        bodies = added.bodies.iter().flatten().count();
    }
    let mut each: Vec<Vec<f64>> = vec![Vec::with_capacity(runs); fragments.len()];
    let mut kinds = vec![None; fragments.len()];
    for _ in 0..runs {
        let mut world = RigidWorld::new(&params)?;
        for (k, f) in fragments.iter().enumerate() {
            let t = Instant::now();
            let added = world.add_fragment(0, f, density)?;
            each[k].push(t.elapsed().as_secs_f64() * 1e3);
            kinds[k] = added.bodies[0].and_then(|id| world.collider_kind(id));
        }
    }
    let mut by_kind: Vec<KindRow> = Vec::new();
    for (k, f) in fragments.iter().enumerate() {
        let Some(kind) = kinds[k] else { continue };
        let name = kind_name(kind);
        let ms = median(std::mem::take(&mut each[k]));
        match by_kind.iter_mut().find(|r| r.kind == name) {
            Some(r) => {
                r.bodies += 1;
                r.ms += ms;
                r.max_vertices = r.max_vertices.max(f.surface.positions.len());
            }
            None => by_kind.push(KindRow {
                kind: name.into(),
                bodies: 1,
                ms,
                max_vertices: f.surface.positions.len(),
            }),
        }
    }
    Ok(ConvertRow { fragments: fragments.len(), bodies, convert_ms: median(totals), by_kind })
}

fn kind_name(kind: super::ColliderKind) -> &'static str {
    match kind {
        super::ColliderKind::Box => "box",
        super::ColliderKind::Hull => "hull",
        super::ColliderKind::Decomposition { .. } => "decomposition",
        super::ColliderKind::ShellParts { .. } => "shell parts",
        super::ColliderKind::Ball => "ball",
    }
}

/// Breaking a whole object into given fragments ([`break_object`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BreakRow {
    /// The intact object's collider ("hull", "decomposition", ...).
    pub object_collider: String,
    /// Time to add the intact object (its collider chosen as at load),
    /// median over the runs, ms.
    pub object_ms: f64,
    /// Time of one `break_body` (the object removed, its fragments added),
    /// median over the runs, ms.
    pub break_ms: f64,
    /// Bodies made.
    pub bodies: usize,
    /// Whether the largest fragment kept the object's decomposition.
    pub inherited: bool,
    /// The largest fragment's share of the object's mass, unitless.
    pub largest_share: f64,
    /// The largest fragment's collider against its surface.
    pub largest: ColliderFit,
    /// The same for a collider chosen for the largest fragment's own
    /// surface (a fresh decomposition where it inherited one), for
    /// comparison.
    pub largest_fresh: ColliderFit,
    /// That collider's kind.
    pub largest_fresh_collider: String,
    /// How far the largest fragment's collider reaches beyond the fresh
    /// one: largest and mean distance of its parts' vertices outside it, m.
    pub beyond_fresh_m: [f64; 2],
    /// How far the fresh collider reaches beyond the largest fragment's:
    /// largest and mean distance, m.
    pub fresh_beyond_m: [f64; 2],
}

/// How a collider fits a surface.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct ColliderFit {
    /// Convex parts.
    pub parts: usize,
    /// Largest distance from a vertex of the surface to the collider, for
    /// vertices outside it, m (0: it covers them all).
    pub outside_m: f64,
    /// Largest distance from the surface of the centre of a face of one of
    /// the collider's convex parts, over the centres outside the surface, m:
    /// how far the collider stands off the object where it bridges a dent.
    pub standoff_m: f64,
}

/// The collider of body `id` (shape and world placement) and how it
/// covers `surface` (world frame, m).
fn fit(
    world: &RigidWorld,
    id: super::BodyId,
    surface: &TriMesh,
) -> Option<(rapier3d::prelude::SharedShape, rapier3d::math::Pose, ColliderFit)> {
    let (shape, pose) = world.collider(id)?;
    let outside_m = surface
        .positions
        .iter()
        .map(|p| shape.distance_to_point(&pose, super::convert::point(p), true))
        .fold(0.0, f64::max);
    let parts = shape.as_compound().map_or(1, |c| c.shapes().len());
    let standoff_m = standoff(&shape, &pose, surface);
    Some((shape, pose, ColliderFit { parts, outside_m, standoff_m }))
}

/// [`ColliderFit::standoff_m`] of collider `shape` at `pose` against the
/// closed, outward surface `surface` (m); 0 for a surface parry cannot
/// orient (then nothing is known to be outside).
fn standoff(shape: &rapier3d::prelude::SharedShape, pose: &rapier3d::math::Pose, surface: &TriMesh) -> f64 {
    use rapier3d::parry::{
        query::PointQuery,
        shape::{TriMesh as ParryMesh, TriMeshFlags},
    };
    let points = surface.positions.iter().map(super::convert::point).collect();
    let Ok(mesh) = ParryMesh::with_flags(points, surface.triangles.clone(), TriMeshFlags::ORIENTED) else {
        return 0.0;
    };
    let parts: Vec<(rapier3d::math::Pose, rapier3d::prelude::SharedShape)> = match shape.as_compound() {
        Some(c) => c.shapes().to_vec(),
        None => vec![(rapier3d::math::Pose::IDENTITY, shape.clone())],
    };
    let mut worst = 0.0f64;
    for (part_pose, part) in &parts {
        let Some(poly) = part.as_convex_polyhedron() else { continue };
        for face in poly.faces() {
            let first = face.first_vertex_or_edge as usize;
            let ids = &poly.vertices_adj_to_face()[first..first + face.num_vertices_or_edges as usize];
            let centre = ids.iter().map(|&k| poly.points()[k as usize]).sum::<rapier3d::math::Vector>()
                / ids.len() as f64;
            let projected = mesh.project_local_point(*pose * (*part_pose * centre), true);
            if !projected.is_inside {
                worst = worst.max((projected.point - *pose * (*part_pose * centre)).length());
            }
        }
    }
    worst
}

/// How far collider `a` (at `pa`) reaches beyond collider `b` (at `pb`):
/// over the vertices of `a`'s convex parts outside `b`, the largest and the
/// mean distance to `b`, m (zeros if none is outside).
fn beyond(
    a: &rapier3d::prelude::SharedShape,
    pa: &rapier3d::math::Pose,
    b: &rapier3d::prelude::SharedShape,
    pb: &rapier3d::math::Pose,
) -> [f64; 2] {
    use rapier3d::math::Pose;
    let parts: Vec<(Pose, rapier3d::prelude::SharedShape)> = match a.as_compound() {
        Some(c) => c.shapes().to_vec(),
        None => vec![(Pose::IDENTITY, a.clone())],
    };
    let (mut max, mut sum, mut n) = (0.0f64, 0.0, 0usize);
    for (part_pose, part) in &parts {
        let Some(poly) = part.as_convex_polyhedron() else { continue };
        for &q in poly.points() {
            let d = b.distance_to_point(pb, *pa * (*part_pose * q), true);
            if d > 0.0 {
                max = max.max(d);
                sum += d;
                n += 1;
            }
        }
    }
    [max, if n > 0 { sum / n as f64 } else { 0.0 }]
}

/// Times breaking object `intact` (closed surface, world frame, m; density
/// `density`, kg/m^3) into `fragments` (their poses from that rest shape)
/// as the world does it: the object is added (untimed apart), then
/// [`RigidWorld::break_body`] replaces it, `runs` times in fresh worlds
/// with parameters `params` without their budget limits. Wall-clock
/// figures.
pub fn break_object(
    intact: &TriMesh,
    fragments: &[Fragment],
    density: f64,
    runs: usize,
    params: &RigidParams,
) -> Result<BreakRow, super::RigidError> {
    let n = fragments.len().max(1);
    let params = RigidParams { max_fragments: n, max_fragments_per_object: n, ..params.clone() };
    let (mut object_ms, mut break_ms) = (Vec::new(), Vec::new());
    let mut row = BreakRow {
        object_collider: String::new(),
        object_ms: 0.0,
        break_ms: 0.0,
        bodies: 0,
        inherited: false,
        largest_share: 0.0,
        largest: ColliderFit::default(),
        largest_fresh: ColliderFit::default(),
        largest_fresh_collider: String::new(),
        beyond_fresh_m: [0.0; 2],
        fresh_beyond_m: [0.0; 2],
    };
    let mut kept = None;
    let Some(big) = fragments.iter().max_by(|a, b| a.mass.total_cmp(&b.mass)) else {
        return Err(super::RigidError::Params("break_object: no fragments".into()));
    };
    for _ in 0..runs.max(1) {
        let mut world = RigidWorld::new(&params)?;
        let t = Instant::now();
        let body = world.add_object(0, intact, density, true)?;
        object_ms.push(t.elapsed().as_secs_f64() * 1e3);
        let kind = world.collider_kind(body).map_or("none", kind_name);
        let mass = world.mass_properties(body).map_or(0.0, |m| m.0);
        let t = Instant::now();
        let added = world.break_body(body, fragments, density)?;
        break_ms.push(t.elapsed().as_secs_f64() * 1e3);
        row.object_collider = kind.into();
        row.bodies = added.bodies.iter().flatten().count();
        row.inherited = added.inherited.is_some();
        row.largest_share = big.mass / mass;
        let k = fragments.iter().position(|f| std::ptr::eq(f, big)).unwrap_or(0);
        kept = added.bodies[k].and_then(|id| fit(&world, id, &big.surface));
    }
    let mut fresh = RigidWorld::new(&params)?;
    let made_id = fresh.add_fragment(0, big, density)?.bodies[0];
    row.largest_fresh_collider =
        made_id.and_then(|id| fresh.collider_kind(id)).map_or("none", kind_name).into();
    let made = made_id.and_then(|id| fit(&fresh, id, &big.surface));
    if let (Some((sa, pa, fa)), Some((sb, pb, fb))) = (kept, made) {
        (row.largest, row.largest_fresh) = (fa, fb);
        row.beyond_fresh_m = beyond(&sa, &pa, &sb, &pb);
        row.fresh_beyond_m = beyond(&sb, &pb, &sa, &pa);
    }

    row.object_ms = median(object_ms);
    row.break_ms = median(break_ms);
    Ok(row)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bench_runs_and_pebbles_are_solid() {
        let f = pebbles(12, 0.5, 3);
        assert_eq!(f.len(), 12);
        assert!(f.iter().all(|f| f.solid.is_some_and(|s| s.volume > 1e-7)));
        let row = bench(12, 5);
        assert_eq!((row.n, row.steps), (12, 5));
        assert!(row.steps_per_s > 0.0 && row.convert_ms >= 0.0);
    }

    #[test]
    fn convert_counts_bodies_by_kind() {
        let mut frags = pebbles(5, 0.5, 4);
        frags.push(resting_fragment(9, primitives::icosphere(1), 2400.0).unwrap());
        let row = convert(&frags, 2400.0, 2, &RigidParams::default()).unwrap();
        assert_eq!((row.fragments, row.bodies), (6, 6));
        let kinds: Vec<_> = row.by_kind.iter().map(|r| (r.kind.as_str(), r.bodies, r.max_vertices)).collect();
        // The unit icosphere (2 m across) is above the decomposition size but convex.
        assert_eq!(kinds, [("hull", 6, 42)]);
        assert!(row.convert_ms > 0.0 && row.by_kind[0].ms > 0.0);
    }

    /// The figures of the issue: 10, 100, 1000 fragments, 2 s at 1/240 s.
    #[test]
    #[ignore = "timing: run alone on an idle machine with --ignored --nocapture"]
    fn figures() {
        for layout in [Layout::Spread, Layout::Pile] {
            for n in [10, 100, 1000] {
                let row = bench_layout(n, 480, layout, &RigidParams::default()).unwrap();
                eprintln!("{layout:?} {}", serde_json::to_string(&row).unwrap());
            }
        }
    }

    /// Where the conversion time goes (timing: run alone on an idle machine).
    #[test]
    #[ignore = "timing: run alone on an idle machine with --ignored --nocapture"]
    fn conversion_parts() {
        use rapier3d::{math::Vector, parry::shape::ConvexPolyhedron, parry::transformation::convex_hull};
        let frags = pebbles(100, 0.75, 1);
        let pts: Vec<Vec<Vector>> = frags
            .iter()
            .map(|f| f.surface.positions.iter().map(|p| Vector::new(p.x, p.y, p.z)).collect())
            .collect();
        let reps = 50;
        let t = Instant::now();
        let mut hulls = Vec::new();
        for _ in 0..reps {
            hulls = pts.iter().map(|p| convex_hull(p)).collect::<Vec<_>>();
        }
        let hull_ms = t.elapsed().as_secs_f64() * 1e3 / reps as f64;
        let t = Instant::now();
        for _ in 0..reps {
            for (v, i) in &hulls {
                std::hint::black_box(ConvexPolyhedron::from_convex_mesh(v.clone(), i));
            }
        }
        let poly_ms = t.elapsed().as_secs_f64() * 1e3 / reps as f64;
        let params = RigidParams::default();
        let t = Instant::now();
        for _ in 0..reps {
            for f in &frags {
                std::hint::black_box(super::super::shapes::prepare(
                    &f.surface,
                    None,
                    &f.solid.unwrap(),
                    &params,
                    None,
                ));
            }
        }
        let prep_ms = t.elapsed().as_secs_f64() * 1e3 / reps as f64;
        let t = Instant::now();
        for _ in 0..reps {
            let mut world = RigidWorld::new(&params).unwrap();
            world.add_fragments(0, &frags, 2400.0).unwrap();
        }
        let all_ms = t.elapsed().as_secs_f64() * 1e3 / reps as f64;
        eprintln!("per 100: hull {hull_ms:.3} ms, polyhedron {poly_ms:.3} ms, prepare {prep_ms:.3} ms, add {all_ms:.3} ms");
    }
}
