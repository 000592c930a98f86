//! Shell stage: a clean triangle mesh in, a thick shell out (paper, section 3).
//!
//! Entry point: [`build`]. The outer surface S is the input; the inner
//! surface S' has the same topology, each vertex v' = v - d n(v) with a depth
//! d per vertex. Depths grow iteratively (single-vertex or front propagation,
//! 3.2.2-3.2.3) from per-vertex step sizes precomputed by ray casting
//! (3.2.4); a move is accepted only if no shell element then intersects
//! another (exact predicates), so on a well-defined surface the result never
//! self-intersects. Pure: no I/O, deterministic.
//!
//! Units: metres. The requested thickness is a maximum; a vertex gets less
//! where the surface is too thin or too curved for it.

mod collide;
mod fans;
mod normals;
mod steps;

pub use collide::BroadPhase;
pub use normals::{vertex_normals, NormalWeighting};

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::{
    geom::{Bvh, Shared, P3, V3},
    mesh::TriMesh,
};
use collide::{Broad, Counters, Elements};

/// Which propagation algorithm grows the depths.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Algorithm {
    /// Front propagation (3.2.3): all vertices move at once; colliding
    /// elements move back and halve their steps.
    #[default]
    Front,
    /// Single-vertex propagation (3.2.2): one vertex at a time, halving its
    /// step on collision and retrying at once.
    Single,
    /// Continuous collision detection (3.2.4, the paper's future work):
    /// whole moves to the target, limited by the earliest contact of swept
    /// triangles, then settled like a front round.
    Ccd,
}

impl std::fmt::Display for Algorithm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Algorithm::Front => "front",
            Algorithm::Single => "single",
            Algorithm::Ccd => "ccd",
        })
    }
}

/// Parameters of [`build`].
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShellParams {
    /// Requested thickness epsilon: metres, or a fraction of the bounding-box
    /// diagonal when `relative` is set.
    pub thickness: f64,
    /// Whether `thickness` is relative to the bounding-box diagonal.
    pub relative: bool,
    /// Propagation algorithm.
    pub algorithm: Algorithm,
    /// k: the number of steps in which a vertex reaches its target depth.
    pub iterations: u32,
    /// epsilon_min as a fraction of epsilon: a vertex whose step falls below
    /// it stops (it is as close to another part of the shell as it gets).
    pub min_step: f64,
    /// Cap on propagation rounds (0: 8 k + 16).
    pub max_rounds: u32,
    /// Vertex-normal weighting.
    pub normals: NormalWeighting,
    /// Precompute per-vertex step sizes by ray casting (3.2.4). Off: every
    /// vertex starts with step epsilon / k and target epsilon.
    pub initial_steps: bool,
    /// With `initial_steps`, also cast along the inverted normals of incident
    /// faces that deviate from the vertex normal (sharp edges): depth stays
    /// within half the thickness seen from every adjacent face.
    pub face_rays: bool,
    /// Spatial structure of the collision broad phase.
    pub broad_phase: BroadPhase,
    /// Test moved elements on all cores (front propagation). The result is
    /// bit-identical either way.
    pub parallel: bool,
    /// Per-vertex depth limits, metres (e.g. from the material); empty: none.
    #[serde(skip)]
    pub max_depth: Vec<f64>,
}

impl Default for ShellParams {
    fn default() -> Self {
        ShellParams {
            thickness: 0.004,
            relative: false,
            algorithm: Algorithm::Front,
            iterations: 5,
            min_step: 1e-2,
            max_rounds: 0,
            normals: NormalWeighting::Angle,
            initial_steps: true,
            face_rays: true,
            broad_phase: BroadPhase::Bvh,
            parallel: true,
            max_depth: Vec::new(),
        }
    }
}

/// Seconds spent per phase.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ShellTimings {
    /// Vertex normals.
    pub normals_s: f64,
    /// Initial step sizes (ray casts).
    pub steps_s: f64,
    /// Swept boxes, candidate pairs, and the input's own intersections.
    pub broad_phase_s: f64,
    /// Propagation (narrow phase included).
    pub propagation_s: f64,
    /// Degenerate-element count.
    pub report_s: f64,
    /// All of the above.
    pub total_s: f64,
}

/// What [`build`] did and produced.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ShellStats {
    /// The algorithm used.
    pub algorithm: String,
    /// Requested thickness epsilon, m.
    pub thickness: f64,
    /// Propagation rounds run.
    pub iterations: u32,
    /// Collision passes over changed elements (front: a round takes several
    /// when take-backs must be rechecked).
    pub passes: u32,
    /// Triangle pairs (inner-inner, inner-outer) whose boxes overlapped when
    /// one of them moved (in front propagation, without the pairs of
    /// neighbours that a fan certificate settled, `shell::fans`).
    pub broad_pairs: u64,
    /// Triangle pairs that reached the exact test.
    pub exact_tests: u64,
    /// Element collisions detected.
    pub collisions: u64,
    /// Collisions by kind: inner-inner between adjacent elements, inner-inner
    /// between elements apart, outer-inner adjacent, outer-inner apart, and an
    /// element's own t meeting its t'.
    pub collision_kinds: [u64; 5],
    /// Vertex moves taken back.
    pub rejected_moves: u64,
    /// Vertices stopped by epsilon_min before their target.
    pub stopped_vertices: usize,
    /// Mean vertex depth, m.
    pub mean_depth: f64,
    /// Smallest vertex depth, m.
    pub min_depth: f64,
    /// Largest vertex depth, m.
    pub max_depth: f64,
    /// Fraction of vertices at the full requested thickness.
    pub full_depth_fraction: f64,
    /// Vertices of depth 0.
    pub zero_depth_vertices: usize,
    /// Degenerate shell elements: a vertex of depth 0, or t meeting t'.
    pub degenerate_elements: usize,
    /// Edges of the input used by more than two triangles (extruded like the
    /// others; each side's elements are tested against each other).
    pub non_manifold_edges: usize,
    /// Elements whose outer triangle intersects another in the input; they
    /// are not extruded against each other (the input is not well-defined there).
    pub input_intersecting_elements: usize,
    /// Time per phase.
    pub timings: ShellTimings,
    /// Taken from a shell store ([`crate::pipeline::ShellStore`], the
    /// on-disk cache) instead of built: no shell work was done, and
    /// `timings` are those of the build that stored it. [`build`] sets false.
    pub cached: bool,
}

/// A thick shell.
#[derive(Debug, Clone, PartialEq)]
pub struct Shell {
    /// The outer surface S (the input mesh).
    pub outer: TriMesh,
    /// Inner vertex positions: `inner[i] = outer.positions[i] - depth[i] * normals[i]`, m.
    pub inner: Vec<P3>,
    /// Depth per vertex, m.
    pub depth: Vec<f64>,
    /// Unit extrusion direction (outward vertex normal) per vertex.
    pub normals: Vec<V3>,
    /// Statistics.
    pub stats: ShellStats,
}

impl Shell {
    /// S' as a mesh: the same vertex order and triangle order as `outer`,
    /// each triangle wound the other way (its normal faces away from the
    /// shell material, into the hollow).
    pub fn inner_mesh(&self) -> TriMesh {
        TriMesh {
            positions: self.inner.clone(),
            triangles: self.outer.triangles.iter().map(|t| [t[0], t[2], t[1]]).collect(),
            colors: self.outer.colors.clone(),
        }
    }
}

/// Everything the shell stage can refuse.
#[derive(Debug, thiserror::Error)]
pub enum ShellError {
    /// A parameter is out of range.
    #[error("shell: {0}")]
    Params(String),
    /// The mesh cannot be extruded.
    #[error("shell: {0}")]
    Mesh(String),
}

/// Builds the thick shell of `mesh` (clean, consistently oriented; see
/// [`crate::mesh::prepare`]).
pub fn build(mesh: &TriMesh, params: &ShellParams) -> Result<Shell, ShellError> {
    build_with_progress(mesh, params, &mut |_, _| {})
}

/// As [`build`], calling `progress(round, moving_vertices)` at the start of
/// every propagation round.
pub fn build_with_progress(
    mesh: &TriMesh,
    params: &ShellParams,
    progress: &mut dyn FnMut(u32, usize),
) -> Result<Shell, ShellError> {
    let t_start = Instant::now();
    if let Some(v) = mesh.first_non_finite() {
        return Err(ShellError::Mesh(format!("vertex {v} has a non-finite coordinate")));
    }
    if mesh.triangles.is_empty() {
        return Err(ShellError::Mesh("the mesh has no triangles".into()));
    }
    let nv = mesh.positions.len();
    if let Some((t, &bad)) = mesh
        .triangles
        .iter()
        .enumerate()
        .find_map(|(i, t)| t.iter().find(|&&v| v as usize >= nv).map(|v| (i, v)))
    {
        return Err(ShellError::Mesh(format!("triangle {t} references vertex {bad} of {nv}")));
    }
    let diag = mesh.aabb().diagonal();
    let eps = if params.relative { params.thickness * diag } else { params.thickness };
    if !(eps.is_finite() && eps > 0.0) {
        return Err(ShellError::Params(format!("thickness must be positive and finite, got {eps} m")));
    }
    if params.iterations == 0 || params.iterations > 10_000 {
        return Err(ShellError::Params(format!(
            "iterations must be in 1..=10000, got {}",
            params.iterations
        )));
    }
    if !(params.min_step > 0.0 && params.min_step < 1.0) {
        return Err(ShellError::Params(format!("min_step must be in (0, 1), got {}", params.min_step)));
    }
    if !params.max_depth.is_empty() && params.max_depth.len() != nv {
        return Err(ShellError::Params(format!(
            "max_depth has {} entries for {nv} vertices",
            params.max_depth.len()
        )));
    }
    let k = params.iterations as f64;
    let mut timings = ShellTimings::default();

    // 1. Normals (on the input, so that nothing below depends on its order).
    let t0 = Instant::now();
    let normals = vertex_normals(mesh, params.normals);
    timings.normals_s = t0.elapsed().as_secs_f64();

    // Work on a copy renumbered in space-filling-curve order: neighbours in
    // space become neighbours in memory. Every decision below is a set
    // operation or a minimum, so the result does not depend on the numbering
    // (single-vertex propagation visits vertices in input order).
    let input = mesh;
    let (vperm, tperm) = spatial_order(input);
    let mut vinv = vec![0u32; nv];
    for (new, &old) in vperm.iter().enumerate() {
        vinv[old as usize] = new as u32;
    }
    let work = TriMesh {
        positions: vperm.iter().map(|&o| input.positions[o as usize]).collect(),
        triangles: tperm.iter().map(|&t| input.triangles[t as usize].map(|v| vinv[v as usize])).collect(),
        colors: vec![],
    };
    let mesh = &work;
    let input_normals = normals;
    let normals: Vec<V3> = vperm.iter().map(|&o| input_normals[o as usize]).collect();
    let max_depth: Vec<f64> = if params.max_depth.is_empty() {
        vec![]
    } else {
        vperm.iter().map(|&o| params.max_depth[o as usize]).collect()
    };

    // 2. Targets and steps.
    let t0 = Instant::now();
    let surface_bvh = Bvh::build(&steps::triangle_boxes(mesh));
    let incidence = crate::mesh::Incidence::new(mesh);
    let mut cap: Vec<f64> = (0..nv)
        .map(|i| {
            let limit = max_depth.get(i).copied().unwrap_or(f64::INFINITY).max(0.0);
            if normals[i].norm_squared() == 0.0 {
                0.0
            } else {
                eps.min(limit)
            }
        })
        .collect();
    let target: Vec<f64> = if params.initial_steps {
        let hits = steps::first_hits(mesh, &normals, &cap, &surface_bvh, &incidence, params.face_rays);
        // Half the first hit, rounded down so that two sides sharing a gap
        // never claim more than all of it.
        cap.iter().zip(&hits).map(|(c, h)| c.min(0.5 * h * (1.0 - 1e-12))).collect()
    } else {
        std::mem::take(&mut cap)
    };
    let mut step: Vec<f64> = target.iter().map(|t| t / k).collect();
    timings.steps_s = t0.elapsed().as_secs_f64();

    // 3. Broad phase, and the input's own intersections (exempt elements).
    let t0 = Instant::now();
    let depth0 = vec![0.0; nv];
    let elems = Elements::new(mesh, &mesh.positions, &depth0);
    // The outer and the starting inner triangles are the surface's: one tree serves all three.
    let broad = Broad::new(&elems, params.broad_phase, surface_bvh);
    let mut surface_fans = fans::Fans::new(mesh, &normals, &incidence);
    surface_fans.update_all(|e| elems.inner_tri(e));
    let tainted = collide::input_intersections(&elems, &broad, &surface_fans);
    timings.broad_phase_s = t0.elapsed().as_secs_f64();

    // 4. Propagation.
    let t0 = Instant::now();
    let max_rounds = if params.max_rounds == 0 { 8 * params.iterations + 16 } else { params.max_rounds };
    let mut run = Run {
        mesh,
        normals: &normals,
        incidence: &incidence,
        tainted: &tainted,
        elems,
        broad,
        target: &target,
        min_step: params.min_step * eps,
        order: &vinv,
        depth: vec![0.0; nv],
        inner: mesh.positions.clone(),
        stopped: vec![false; nv],
        fans: Some(surface_fans),
        counters: Counters::default(),
        parallel: params.parallel,
        rejected: 0,
        rounds: 0,
        passes: 0,
    };
    match params.algorithm {
        Algorithm::Front => run.front(&mut step, max_rounds, progress),
        Algorithm::Single => run.single(&mut step, max_rounds, progress),
        Algorithm::Ccd => {
            // One move to the target; contacts shorten it.
            step.copy_from_slice(&target);
            run.ccd(&mut step, max_rounds, progress)
        }
    }
    timings.propagation_s = t0.elapsed().as_secs_f64();

    // 5. Report.
    let t0 = Instant::now();
    // The run's elements are at the accepted configuration: every move
    // taken back was refreshed before its round ended.
    let elements = &run.elems;
    debug_assert!({
        let fresh = Elements::new(mesh, &run.inner, &run.depth);
        (0..mesh.triangles.len()).all(|e| fresh.inner_tri(e).0 == elements.inner_tri(e).0)
    });
    let mut scratch = Counters::default();
    let degenerate = (0..mesh.triangles.len())
        .filter(|&e| {
            mesh.triangles[e].iter().any(|&v| run.depth[v as usize] == 0.0) || elements.own(e, &mut scratch)
        })
        .count();
    timings.report_s = t0.elapsed().as_secs_f64();
    timings.total_s = t_start.elapsed().as_secs_f64();

    let depth: Vec<f64> = vinv.iter().map(|&n| run.depth[n as usize]).collect();
    let inner: Vec<P3> = vinv.iter().map(|&n| run.inner[n as usize]).collect();
    let stopped = run.stopped.iter().filter(|&&s| s).count();
    let full = depth.iter().filter(|&&d| d >= eps * (1.0 - 1e-12)).count();
    let stats = ShellStats {
        algorithm: params.algorithm.to_string(),
        thickness: eps,
        iterations: run.rounds,
        passes: run.passes,
        broad_pairs: run.counters.pairs,
        exact_tests: run.counters.exact_tests,
        collisions: run.counters.collisions,
        collision_kinds: run.counters.kinds,
        rejected_moves: run.rejected,
        stopped_vertices: stopped,
        mean_depth: depth.iter().sum::<f64>() / nv as f64,
        min_depth: depth.iter().copied().fold(f64::INFINITY, f64::min),
        max_depth: depth.iter().copied().fold(0.0, f64::max),
        full_depth_fraction: full as f64 / nv as f64,
        zero_depth_vertices: depth.iter().filter(|&&d| d == 0.0).count(),
        degenerate_elements: degenerate,
        input_intersecting_elements: tainted.iter().filter(|&&t| t).count(),
        non_manifold_edges: crate::mesh::count_non_manifold_edges(input),
        timings,
        cached: false,
    };
    Ok(Shell { outer: input.clone(), inner, depth, normals: input_normals, stats })
}

/// Vertex and triangle orders along a Morton (Z-order) curve: `vperm[new] =
/// old`. Ties keep input order.
fn spatial_order(mesh: &TriMesh) -> (Vec<u32>, Vec<u32>) {
    let bb = mesh.aabb();
    let ext: [f64; 3] = [0, 1, 2].map(|k| (bb.max[k] - bb.min[k]).max(1e-300));
    let key = |p: [f64; 3]| -> u64 {
        let q: [u64; 3] =
            [0, 1, 2].map(|k| (((p[k] - bb.min[k]) / ext[k]).clamp(0.0, 1.0) * 2097151.0) as u64);
        let mut code = 0u64;
        for bit in (0..21).rev() {
            for qk in q {
                code = (code << 1) | ((qk >> bit) & 1);
            }
        }
        code
    };
    let mut v: Vec<(u64, u32)> =
        mesh.positions.iter().enumerate().map(|(i, p)| (key([p.x, p.y, p.z]), i as u32)).collect();
    v.sort_unstable();
    let mut t: Vec<(u64, u32)> = (0..mesh.triangles.len())
        .map(|i| {
            let c = mesh.corners(i);
            let m = (c[0].coords + c[1].coords + c[2].coords) / 3.0;
            (key([m.x, m.y, m.z]), i as u32)
        })
        .collect();
    t.sort_unstable();
    (v.into_iter().map(|x| x.1).collect(), t.into_iter().map(|x| x.1).collect())
}

/// Tentative configuration and bookkeeping of a round.
struct Scratch {
    tdepth: Vec<f64>,
    tinner: Vec<P3>,
    changed: Vec<bool>,
    changed_list: Vec<u32>,
    hit: Vec<bool>,
    hit_list: Vec<u32>,
    reverted: Vec<bool>,
}

impl Scratch {
    fn new(run: &Run<'_>) -> Scratch {
        let (nv, ne) = (run.mesh.positions.len(), run.mesh.triangles.len());
        Scratch {
            tdepth: run.depth.clone(),
            tinner: run.inner.clone(),
            changed: vec![false; ne],
            changed_list: vec![],
            hit: vec![false; ne],
            hit_list: vec![],
            reverted: vec![false; nv],
        }
    }

    /// Marks the elements around vertex `v` as changed.
    fn mark(&mut self, v: usize, inc: &crate::mesh::Incidence) {
        for &e in inc.of(v) {
            if !self.changed[e as usize] {
                self.changed[e as usize] = true;
                self.changed_list.push(e);
            }
        }
    }
}

/// Steps ahead that a renewed horizon covers: larger means fewer renewals
/// but longer candidate lists.
const HORIZON_STEPS: f64 = 3.0;

/// Depth horizons of front propagation (see `collide::Broad::set_horizons`):
/// vertex v's accepted and tentative depths stay in `[lo[v], hi[v]]` until
/// renewed.
struct Horizon {
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// Scratch: elements to renew.
    mark: Vec<bool>,
    list: Vec<u32>,
    started: bool,
}

impl Horizon {
    fn new(nv: usize) -> Horizon {
        Horizon { lo: vec![0.0; nv], hi: vec![0.0; nv], mark: vec![], list: vec![], started: false }
    }

    /// At the start of a round (the vertices `moving` at their tentative
    /// depths `tdepth`): renews the horizon of every vertex whose tentative
    /// depth leaves it (every vertex in the first round) to
    /// [depth, depth + HORIZON_STEPS step] (at most the target), and the
    /// candidate lists of the elements around them.
    fn renew(&mut self, run: &mut Run<'_>, moving: &[usize], step: &[f64], tdepth: &[f64]) {
        let ne = run.mesh.triangles.len();
        let nv = run.mesh.positions.len();
        let set = |v: usize, me: &mut Horizon| {
            me.lo[v] = run.depth[v];
            me.hi[v] = if run.active(v) {
                (run.depth[v] + HORIZON_STEPS * step[v]).min(run.target[v])
            } else {
                run.depth[v]
            };
        };
        if !self.started {
            self.started = true;
            self.mark = vec![false; ne];
            for v in 0..nv {
                set(v, self);
            }
            self.list = (0..ne as u32).collect();
        } else {
            for &v in moving {
                if tdepth[v] > self.hi[v] {
                    set(v, self);
                    for &e in run.incidence.of(v) {
                        if !self.mark[e as usize] {
                            self.mark[e as usize] = true;
                            self.list.push(e);
                        }
                    }
                }
            }
            if self.list.is_empty() {
                return;
            }
            self.list.sort_unstable();
            for &e in &self.list {
                self.mark[e as usize] = false;
            }
        }
        let (lo, hi, mesh, normals) = (&self.lo, &self.hi, run.mesh, run.normals);
        // The same expression as `Run::position`.
        let hull = |e: usize| {
            let (mut p, mut ids) = ([P3::origin(); 6], [u32::MAX; 6]);
            for (k, &v) in mesh.triangles[e].iter().enumerate() {
                for (j, d) in [lo[v as usize], hi[v as usize]].into_iter().enumerate() {
                    p[2 * k + j] = mesh.positions[v as usize] - normals[v as usize] * d;
                    if d == 0.0 {
                        ids[2 * k + j] = v;
                    }
                }
            }
            collide::Hull::new(p, ids)
        };
        run.broad.set_horizons(&self.list, hull, &run.elems, run.tainted);
        self.list.clear();
    }
}

/// The mutable state of one propagation run.
struct Run<'a> {
    mesh: &'a TriMesh,
    normals: &'a [V3],
    incidence: &'a crate::mesh::Incidence,
    /// Elements exempt from collisions (input self-intersections).
    tainted: &'a [bool],
    /// Triangles and boxes of the tentative configuration.
    elems: Elements,
    broad: Broad,
    target: &'a [f64],
    min_step: f64,
    /// Working index of each input vertex, in input order.
    order: &'a [u32],
    /// Accepted (consistent) depths and inner positions.
    depth: Vec<f64>,
    inner: Vec<P3>,
    stopped: Vec<bool>,
    /// Fan certificates, until front propagation hands them to the broad phase.
    fans: Option<fans::Fans>,
    counters: Counters,
    /// Test changed elements on several threads.
    parallel: bool,
    rejected: u64,
    rounds: u32,
    passes: u32,
}

impl Run<'_> {
    #[inline]
    fn active(&self, v: usize) -> bool {
        !self.stopped[v] && self.depth[v] < self.target[v]
    }

    #[inline]
    fn position(&self, v: usize, d: f64) -> P3 {
        self.mesh.positions[v] - self.normals[v] * d
    }

    /// Halves `v`'s step after a rejected move; stops it below epsilon_min.
    fn reject(&mut self, v: usize, step: &mut [f64]) {
        self.rejected += 1;
        step[v] *= 0.5;
        if step[v] < self.min_step {
            self.stopped[v] = true;
        }
    }

    /// Refreshes the cached triangles and boxes of `elements` after their
    /// vertices changed in (`tinner`, `tdepth`).
    fn refresh(&mut self, elements: &[u32], tinner: &[P3], tdepth: &[f64]) {
        for &e in elements {
            self.elems.refresh(self.mesh, e as usize, tinner, tdepth);
        }
        self.broad.moved(elements, &self.elems);
    }

    /// Tests every changed element (in parallel when allowed and worth it);
    /// results in the order of `list`, so the outcome is the same with or
    /// without threads.
    fn test_changed(&self, list: &[u32], changed: &[bool]) -> Vec<Option<(u32, collide::ElementHits)>> {
        use rayon::prelude::*;
        let one = |a: u32, stamps: &mut crate::geom::Stamps| {
            (!self.tainted[a as usize]).then(|| {
                (
                    a,
                    collide::test_element(
                        a as usize,
                        &self.elems,
                        &self.broad,
                        self.tainted,
                        Some(changed),
                        stamps,
                        false,
                    ),
                )
            })
        };
        if self.parallel && list.len() >= 256 {
            list.par_iter().map_init(crate::geom::Stamps::default, |st, &a| one(a, st)).collect()
        } else {
            let mut st = crate::geom::Stamps::default();
            list.iter().map(|&a| one(a, &mut st)).collect()
        }
    }

    /// Starts a round: the vertices still moving, or `None` when there are
    /// none or the round cap is reached.
    fn next_round(&mut self, max_rounds: u32, progress: &mut dyn FnMut(u32, usize)) -> Option<Vec<usize>> {
        if self.rounds >= max_rounds {
            return None;
        }
        let moving: Vec<usize> = (0..self.mesh.positions.len()).filter(|&v| self.active(v)).collect();
        if moving.is_empty() {
            return None;
        }
        self.rounds += 1;
        progress(self.rounds, moving.len());
        Some(moving)
    }

    /// Front propagation: move every active vertex by its step, then settle.
    fn front(&mut self, step: &mut [f64], max_rounds: u32, progress: &mut dyn FnMut(u32, usize)) {
        let mut sc = Scratch::new(self);
        let mut horizon = Horizon::new(self.mesh.positions.len());
        if self.broad.wants_horizons() {
            if let Some(f) = self.fans.take() {
                self.broad.enable_fans(f, &self.elems);
            }
        }
        while let Some(moving) = self.next_round(max_rounds, progress) {
            for &v in &moving {
                sc.tdepth[v] = (self.depth[v] + step[v]).min(self.target[v]);
                sc.tinner[v] = self.position(v, sc.tdepth[v]);
            }
            if self.broad.wants_horizons() {
                horizon.renew(self, &moving, step, &sc.tdepth);
            }
            let reverted = self.settle(&moving, &mut sc);
            for (&v, &r) in moving.iter().zip(&reverted) {
                if r {
                    self.reject(v, step);
                }
            }
        }
    }

    /// Continuous variant (the paper's future work, 3.2.4): every active
    /// vertex aims at its target in one move; each inner triangle is swept
    /// from its accepted to its proposed position against the triangles near
    /// it (`geom::triangles_toi`), and every vertex of a pair that would touch
    /// at fraction t of the move goes only t / 2 of its way (fronts meet
    /// half-way and cannot jump over each other). The result is then settled
    /// exactly like a front round, so consistency never rests on the
    /// continuous test. A vertex stops when its move falls below epsilon_min.
    fn ccd(&mut self, step: &mut [f64], max_rounds: u32, progress: &mut dyn FnMut(u32, usize)) {
        let nv = self.mesh.positions.len();
        let ne = self.mesh.triangles.len();
        let mut sc = Scratch::new(self);
        let mut frac = vec![1.0f64; nv];
        while let Some(moving) = self.next_round(max_rounds, progress) {
            let mut touched = vec![false; ne];
            let mut touched_list: Vec<u32> = Vec::new();
            for &v in &moving {
                sc.tdepth[v] = (self.depth[v] + step[v]).min(self.target[v]);
                sc.tinner[v] = self.position(v, sc.tdepth[v]);
                frac[v] = 1.0;
                for &e in self.incidence.of(v) {
                    if !touched[e as usize] {
                        touched[e as usize] = true;
                        touched_list.push(e);
                    }
                }
            }
            touched_list.sort_unstable();
            // Sweep boxes: the inner BVH over the union of start and end boxes.
            let start_tri = |e: usize, inner: &[P3]| self.mesh.triangles[e].map(|v| inner[v as usize]);
            let mut sweep: Vec<crate::geom::Aabb> =
                (0..ne).map(|e| crate::geom::Aabb::from_points(&start_tri(e, &self.inner))).collect();
            for &e in &touched_list {
                let end = start_tri(e as usize, &sc.tinner);
                sweep[e as usize] = sweep[e as usize].union(&crate::geom::Aabb::from_points(&end));
            }
            let sweep_bvh = Bvh::build(&sweep);
            let outer_box = |e: usize| crate::geom::Aabb::from_points(&self.mesh.corners(e));
            let ids = |e: usize| self.mesh.triangles[e];
            let limit = |a: usize, b: usize, t: f64, frac: &mut [f64]| {
                let f = 0.5 * t;
                for &v in ids(a).iter().chain(ids(b).iter()) {
                    let v = v as usize;
                    if sc.tdepth[v] != self.depth[v] {
                        frac[v] = frac[v].min(f);
                    }
                }
            };
            for &a in &touched_list {
                let a = a as usize;
                if self.tainted[a] {
                    continue;
                }
                let (a0, a1) = (start_tri(a, &self.inner), start_tri(a, &sc.tinner));
                let oa = self.mesh.corners(a);
                // Own outer triangle: a vertex at depth 0 at the start is shared with it.
                // An inner vertex at depth 0 is its outer vertex: shared with t.
                // All three at depth 0 means t' starts as t, which is no contact
                // (settle still tests the element against itself exactly).
                let own = Shared::of(
                    &ids(a),
                    &ids(a).map(|v| if self.depth[v as usize] == 0.0 { v } else { u32::MAX }),
                );
                if own != Shared::All {
                    if let Some(t) = crate::geom::triangles_toi(&oa, &oa, &a0, &a1, own) {
                        limit(a, a, t, &mut frac);
                    }
                }
                let mut hits: Vec<(usize, f64)> = vec![];
                sweep_bvh.query(&sweep[a], |b| {
                    let b = b as usize;
                    if b == a || self.tainted[b] || (touched[b] && b < a) {
                        return;
                    }
                    let (b0, b1) = (start_tri(b, &self.inner), start_tri(b, &sc.tinner));
                    if let Some(t) =
                        crate::geom::triangles_toi(&a0, &a1, &b0, &b1, Shared::of(&ids(a), &ids(b)))
                    {
                        hits.push((b, t));
                    }
                });
                self.broad.outer_bvh_query(&sweep[a], |b| {
                    let b = b as usize;
                    if b == a || self.tainted[b] {
                        return;
                    }
                    let ob = self.mesh.corners(b);
                    if !outer_box(b).overlaps(&sweep[a]) {
                        return;
                    }
                    let sh = ids(b).map(|v| if self.depth[v as usize] == 0.0 { v } else { u32::MAX });
                    if let Some(t) = crate::geom::triangles_toi(&a0, &a1, &ob, &ob, Shared::of(&ids(a), &sh))
                    {
                        hits.push((b, t));
                    }
                });
                for (b, t) in hits {
                    limit(a, b, t, &mut frac);
                }
            }
            for &v in &moving {
                if frac[v] < 1.0 {
                    sc.tdepth[v] = self.depth[v] + frac[v] * (sc.tdepth[v] - self.depth[v]);
                    sc.tinner[v] = self.position(v, sc.tdepth[v]);
                }
            }
            let before: Vec<f64> = moving.iter().map(|&v| self.depth[v]).collect();
            let reverted = self.settle(&moving, &mut sc);
            for ((&v, &r), d0) in moving.iter().zip(&reverted).zip(before) {
                if r {
                    self.reject(v, step);
                } else if self.depth[v] < self.target[v] && self.depth[v] - d0 < self.min_step {
                    self.stopped[v] = true; // no room left worth a round
                }
            }
        }
    }

    /// Settles a round: the vertices `moving` are at their proposed depths in
    /// `sc`. Tests the elements that moved, takes back the vertices of
    /// colliding elements (and retests what that changes, until the
    /// configuration is consistent), commits the rest. Returns, per moving
    /// vertex, whether its move was taken back.
    fn settle(&mut self, moving: &[usize], sc: &mut Scratch) -> Vec<bool> {
        for &v in moving {
            sc.reverted[v] = false;
            sc.mark(v, self.incidence);
        }
        let mut first_pass = true;
        loop {
            sc.changed_list.sort_unstable();
            self.refresh(&sc.changed_list, &sc.tinner, &sc.tdepth);
            self.broad.update_fans(self.mesh, &sc.changed_list, &self.elems);
            if first_pass {
                self.broad.begin_round(&self.elems);
                first_pass = false;
            }
            self.passes += 1;
            let results = self.test_changed(&sc.changed_list, &sc.changed);
            for r in results.into_iter().flatten() {
                self.counters.add(&r.1.counters);
                for &b in r.1.others.iter().chain(r.1.any.then_some(&r.0)) {
                    if !sc.hit[b as usize] {
                        sc.hit[b as usize] = true;
                        sc.hit_list.push(b);
                    }
                }
            }
            for &e in &sc.changed_list {
                sc.changed[e as usize] = false;
            }
            sc.changed_list.clear();
            if sc.hit_list.is_empty() {
                break;
            }
            sc.hit_list.sort_unstable();
            let mut undone = false;
            let hits = std::mem::take(&mut sc.hit_list);
            for &e in &hits {
                sc.hit[e as usize] = false;
                for &v in &self.mesh.triangles[e as usize] {
                    let v = v as usize;
                    if sc.tdepth[v] != self.depth[v] && !sc.reverted[v] {
                        sc.reverted[v] = true;
                        sc.tdepth[v] = self.depth[v];
                        sc.tinner[v] = self.inner[v];
                        undone = true;
                        sc.mark(v, self.incidence);
                    }
                }
            }
            sc.hit_list = hits;
            sc.hit_list.clear();
            if !undone {
                // Only contacts that no move caused remain.
                break;
            }
        }
        let mut out = Vec::with_capacity(moving.len());
        for &v in moving {
            out.push(sc.reverted[v]);
            if !sc.reverted[v] {
                self.depth[v] = sc.tdepth[v];
                self.inner[v] = sc.tinner[v];
            }
        }
        self.broad.end_round(&self.elems);
        out
    }

    /// Single-vertex propagation: each vertex in turn takes its step; on a
    /// collision of any element around it, it moves back, halves the step and
    /// tries again, until the move is accepted or the step is below
    /// epsilon_min.
    fn single(&mut self, step: &mut [f64], max_rounds: u32, progress: &mut dyn FnMut(u32, usize)) {
        let nv = self.mesh.positions.len();
        let mut stamps = crate::geom::Stamps::default();
        let mut tdepth = self.depth.clone();
        let mut tinner = self.inner.clone();
        while self.rounds < max_rounds {
            let moving = (0..nv).filter(|&v| self.active(v)).count();
            if moving == 0 {
                break;
            }
            self.rounds += 1;
            progress(self.rounds, moving);
            if self.broad.needs_rounds() {
                // Cover this round's largest moves: every active vertex one step on.
                let all: Vec<u32> = (0..self.mesh.triangles.len() as u32).collect();
                let mut far = tdepth.clone();
                let mut far_inner = tinner.clone();
                for v in 0..nv {
                    if self.active(v) {
                        far[v] = (self.depth[v] + step[v]).min(self.target[v]);
                        far_inner[v] = self.position(v, far[v]);
                    }
                }
                self.refresh(&all, &far_inner, &far);
                self.broad.begin_round(&self.elems);
                self.refresh(&all, &tinner, &tdepth);
            }
            for &v in self.order {
                let v = v as usize;
                while self.active(v) {
                    tdepth[v] = (self.depth[v] + step[v]).min(self.target[v]);
                    tinner[v] = self.position(v, tdepth[v]);
                    let fan = self.incidence.of(v);
                    self.refresh(fan, &tinner, &tdepth);
                    let mut collides = false;
                    for &e in fan {
                        let e = e as usize;
                        if self.tainted[e] {
                            continue;
                        }
                        let r = collide::test_element(
                            e,
                            &self.elems,
                            &self.broad,
                            self.tainted,
                            None,
                            &mut stamps,
                            true,
                        );
                        self.counters.add(&r.counters);
                        if r.any {
                            collides = true;
                            break;
                        }
                    }
                    if collides {
                        tdepth[v] = self.depth[v];
                        tinner[v] = self.inner[v];
                        self.refresh(fan, &tinner, &tdepth);
                        self.reject(v, step);
                    } else {
                        self.depth[v] = tdepth[v];
                        self.inner[v] = tinner[v];
                        break;
                    }
                }
            }
            self.broad.end_round(&self.elems);
        }
    }
}
