//! The immutable spring model built from a thick shell and a material.
//!
//! # From material to springs (SI units)
//!
//! * Masses are lumped from the shell elements: every element's prism
//!   volume (m^3, the mean of its outer and inner triangles' areas times
//!   the mean depth) times rho goes in equal thirds to its three vertices of
//!   S (one layer) or in equal sixths to its six vertices (two layers). The
//!   total is the shell's volume times rho, the mass of the rigid body the
//!   intact object is (rho * d_v * A_v would overestimate it by ~d/r on a
//!   shell of curvature radius r).
//! * A spring along edge e of length L stands for the material strip the
//!   edge's triangles span. Its stiffness is k = E * h * sum_t(A_t) / L^2
//!   (N/m), the membrane stiffness of a triangle of area A_t and thickness h
//!   distributed to its three edges (Van Gelder 1998, "Approximate simulation
//!   of elastic membranes by triangulated spring meshes", for nu = 0), with h
//!   the mean depth of the edge's ends: thicker shells are stiffer, as the
//!   paper asks (4.1). Internal springs (v, v') get k = E * A_v / d_v; cross
//!   springs across a side quad get k = E * h * L_edge / (2 L_diag) * 0.5.
//! * Damping is per spring: c = 2 zeta sqrt(k m_ij) (N*s/m), m_ij the reduced
//!   mass of its two ends, zeta the damping ratio; the force along the spring
//!   is -(k (L - L0) + c (dv . u)) u, which damps only relative motion along
//!   the spring (momentum and angular momentum are kept exactly).
//! * Selective mass scaling (`SpringParams::added_mass`, a fraction of the
//!   object's mass): the few points of the smallest elements, which set
//!   the explicit integrator's stable step for the whole object, get more
//!   mass (kg) up to a common per-point limit, and all masses are scaled
//!   back so the total stays the shell's
//!   ([`SpringModel::scale_limiting_masses`]).

use serde::{Deserialize, Serialize};

use super::terms::{TermParams, Terms};
use crate::{
    config::Material,
    geom::{P3, V3},
    shell::Shell,
};

/// How many layers of springs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Layers {
    /// Vertices of S, springs on the edges of S: fast, enough for brittle fracture.
    #[default]
    One,
    /// S and S', springs on both, internal (v, v') and cross springs.
    Two,
}

/// What a spring connects.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum SpringKind {
    /// An edge of the outer surface S (the fracture criterion reads these).
    Outer,
    /// An edge of the inner surface S'.
    Inner,
    /// A vertex and its inner partner (v, v').
    Internal,
    /// A diagonal of a side quad of a shell element.
    Cross,
}

/// Parameters of the spring model.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpringParams {
    /// One or two layers.
    pub layers: Layers,
    /// Extrusion length factor f: the dynamics use depths f times the shell's
    /// (two layers; nothing rendered changes).
    pub extrusion_factor: f64,
    /// Damping ratio zeta of every spring, unitless.
    pub damping_ratio: f64,
    /// Smallest depth used for masses and stiffness, as a fraction of the
    /// mean depth (vertices of zero depth still get mass), unitless.
    pub min_depth_fraction: f64,
    /// Area-preserving terms (two layers), a fraction of the material's
    /// areal modulus E h / (2 (1 - nu)), unitless; 0: none (see [`super::terms`]).
    pub area_stiffness: f64,
    /// Volume-preserving terms (two layers), a fraction of the bulk modulus
    /// E / (3 (1 - 2 nu)), unitless; 0: none.
    pub volume_stiffness: f64,
    /// Tetrahedra flatter than this fraction of a regular tetrahedron's
    /// volume (same mean edge) get no volume term, unitless.
    pub volume_floor: f64,
    /// Selective mass scaling: the most mass that may be added to the points
    /// that limit the stable step (the smallest elements), as a fraction of
    /// the object's mass, unitless; 0: none. All masses are then scaled back
    /// so the total is the shell's (see [`SpringModel::scale_limiting_masses`]).
    pub added_mass: f64,
}

impl SpringParams {
    /// The area and volume terms' parameters.
    pub fn terms(&self) -> TermParams {
        TermParams {
            area_stiffness: self.area_stiffness,
            volume_stiffness: self.volume_stiffness,
            volume_floor: self.volume_floor,
        }
    }
}

/// The default [`SpringParams::added_mass`]: 0.2% of the object's mass. On
/// the bundled scene it lengthens the stable step by 6-15% and moves the
/// crack impulse by at most 1.6% (the glass); 1% would give 16-24% and 7%
/// (the glass); BENCHMARKS.md, "Selective mass scaling".
pub const DEFAULT_ADDED_MASS: f64 = 0.002;

impl Default for SpringParams {
    fn default() -> Self {
        SpringParams {
            layers: Layers::One,
            extrusion_factor: 1.0,
            damping_ratio: 0.05,
            min_depth_fraction: 0.05,
            area_stiffness: 0.0,
            volume_stiffness: 0.0,
            volume_floor: TermParams::default().volume_floor,
            added_mass: DEFAULT_ADDED_MASS,
        }
    }
}

/// The spring model: masses and springs, immutable during a simulation.
#[derive(Debug, Clone)]
pub struct SpringModel {
    /// Number of mass points. Points 0..outer are the vertices of S; with two
    /// layers, point outer + i is the inner partner of point i.
    pub points: usize,
    /// Vertices of S.
    pub outer: usize,
    /// Mass per point, kg.
    pub mass: Vec<f64>,
    /// 1 / mass, 1/kg.
    pub inv_mass: Vec<f64>,
    /// Rest positions, m.
    pub rest: Vec<P3>,
    /// First end of each spring.
    pub a: Vec<u32>,
    /// Second end of each spring.
    pub b: Vec<u32>,
    /// Rest length, m.
    pub rest_length: Vec<f64>,
    /// Stiffness, N/m.
    pub k: Vec<f64>,
    /// Damping coefficient, N*s/m.
    pub c: Vec<f64>,
    /// Kind of each spring.
    pub kind: Vec<SpringKind>,
    /// Triangles of S (for loads and fracture), indices of points.
    pub triangles: Vec<[u32; 3]>,
    /// Springs on S as built: `a[s]`, `b[s]` for s < outer_springs are outer
    /// springs (fracture may append more later; `kind` is authoritative).
    pub outer_springs: usize,
    /// Per point: whether it is a vertex of S (the surface impulses reach).
    pub surface: Vec<bool>,
    /// Damping ratio zeta every spring's damping was made with, unitless.
    pub damping_ratio: f64,
    /// Area- and volume-preserving terms (two layers; empty when off).
    pub terms: Terms,
    /// What selective mass scaling did (all zero when off).
    pub mass_scaling: MassScaling,
}

/// The outcome of [`SpringModel::scale_limiting_masses`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct MassScaling {
    /// Points whose mass was raised.
    pub points: usize,
    /// Mass added before the total was scaled back, as a fraction of the
    /// total, unitless.
    pub added: f64,
    /// The smallest undamped per-point limit sqrt(2 m_i / K_i) before, s.
    pub limit_before: f64,
    /// The same after (the target every raised point was brought to, times
    /// the scale-back's sqrt), s.
    pub limit_after: f64,
}

/// Everything the spring stage can refuse.
#[derive(Debug, thiserror::Error)]
pub enum SpringError {
    /// The shell or the parameters cannot make a model.
    #[error("springs: {0}")]
    Model(String),
    /// The state became non-finite; the state was reset to the last finite one.
    #[error("springs: non-finite state at t = {time} s (point {point}); reset to the last finite state")]
    NonFinite {
        /// Simulated time, s.
        time: f64,
        /// First offending point.
        point: usize,
    },
    /// A time step or load is out of range.
    #[error("springs: {0}")]
    Input(String),
}

/// Builds the spring model of `shell` in `material` (E, density).
pub fn build(shell: &Shell, material: &Material, params: &SpringParams) -> Result<SpringModel, SpringError> {
    let e_mod = material.youngs_modulus;
    let rho = material.density;
    if !(params.extrusion_factor.is_finite() && params.extrusion_factor > 0.0) {
        return Err(SpringError::Model(format!(
            "extrusion factor must be positive, got {}",
            params.extrusion_factor
        )));
    }
    if !(params.damping_ratio.is_finite() && params.damping_ratio >= 0.0) {
        return Err(SpringError::Model(format!("damping ratio must be >= 0, got {}", params.damping_ratio)));
    }
    params.terms().validate().map_err(SpringError::Model)?;
    if !(params.added_mass.is_finite() && (0.0..1.0).contains(&params.added_mass)) {
        return Err(SpringError::Model(format!(
            "added_mass = {}: must be a fraction of the object's mass in [0, 1)",
            params.added_mass
        )));
    }
    let m = &shell.outer;
    let n = m.positions.len();
    if n == 0 || m.triangles.is_empty() {
        return Err(SpringError::Model("the shell has no triangles".into()));
    }
    let mean_depth = shell.depth.iter().sum::<f64>() / n as f64;
    if mean_depth.is_nan() || mean_depth <= 0.0 {
        return Err(SpringError::Model("the shell has zero thickness everywhere".into()));
    }
    let floor = params.min_depth_fraction.max(0.0) * mean_depth;
    let two = params.layers == Layers::Two;
    let f = params.extrusion_factor;
    // Depths the dynamics see.
    let depth: Vec<f64> = shell.depth.iter().map(|&d| d.max(floor) * if two { f } else { 1.0 }).collect();
    let area = |t: &[u32; 3], p: &[P3]| {
        let [a, b, c] = t.map(|i| p[i as usize]);
        0.5 * (b - a).cross(&(c - a)).norm()
    };
    let points = if two { 2 * n } else { n };
    let mut rest: Vec<P3> = m.positions.clone();
    // The inner surface S' at the depths used (the dynamics' for two
    // layers, the rendered ones for one): each shell element's volume,
    // 0.5 (A + A') h, so that the total is the shell's own volume (the outer
    // area times the depth overestimates it by ~d/r on curved shells).
    let inner_at: Vec<P3> = (0..n).map(|i| m.positions[i] - shell.normals[i] * depth[i]).collect();
    if two {
        rest.extend(inner_at.iter().copied());
    }
    let mut mass = vec![0.0; points];
    let mut vertex_area = vec![0.0; n];
    for t in &m.triangles {
        let a = area(t, &m.positions);
        for &v in t {
            vertex_area[v as usize] += a / 3.0;
        }
        let a2 = area(t, &inner_at);
        let h = (depth[t[0] as usize] + depth[t[1] as usize] + depth[t[2] as usize]) / 3.0;
        let volume = 0.5 * (a + a2) * h;
        if two {
            let inner = t.map(|v| v + n as u32);
            for &v in t.iter().chain(inner.iter()) {
                mass[v as usize] += rho * volume / 6.0;
            }
        } else {
            for &v in t {
                mass[v as usize] += rho * volume / 3.0;
            }
        }
    }
    if let Some(i) = mass.iter().position(|&x| !(x > 0.0 && x.is_finite())) {
        return Err(SpringError::Model(format!("point {i} has no mass (isolated vertex?)")));
    }

    // Edges of S with the area of their triangles.
    let mut edges: Vec<((u32, u32), f64, f64)> = Vec::with_capacity(3 * m.triangles.len());
    for t in &m.triangles {
        let a = area(t, &m.positions);
        for k in 0..3 {
            let (p, q) = (t[k], t[(k + 1) % 3]);
            let key = if p < q { (p, q) } else { (q, p) };
            let a2 = if two { area(&t.map(|v| v + n as u32), &rest) } else { a };
            edges.push((key, a, a2));
        }
    }
    edges.sort_unstable_by_key(|e| e.0);
    let mut merged: Vec<((u32, u32), f64, f64)> = Vec::with_capacity(edges.len() / 2 + 1);
    for e in edges {
        match merged.last_mut() {
            Some(last) if last.0 == e.0 => {
                last.1 += e.1;
                last.2 += e.2;
            }
            _ => merged.push(e),
        }
    }
    let mut model = SpringModel::unconnected(mass, rest, n);
    model.triangles = m.triangles.clone();
    model.damping_ratio = params.damping_ratio;
    model.terms =
        Terms { params: params.terms(), material: (e_mod, material.poisson_ratio), ..Default::default() };
    let zeta = params.damping_ratio;
    let push = |model: &mut SpringModel, a: u32, b: u32, k: f64, kind: SpringKind| {
        let l = (model.rest[a as usize] - model.rest[b as usize]).norm();
        if !(l > 0.0 && k > 0.0 && k.is_finite()) {
            return;
        }
        let (ma, mb) = (model.mass[a as usize], model.mass[b as usize]);
        let reduced = ma * mb / (ma + mb);
        model.a.push(a);
        model.b.push(b);
        model.rest_length.push(l);
        model.k.push(k);
        model.c.push(2.0 * zeta * (k * reduced).sqrt());
        model.kind.push(kind);
    };
    // Thickness of the strip an edge stands for: the harmonic mean of its
    // ends' depths, so a thin end (an edge or corner of a solid, where the
    // shell pinches) does not get the stiffness of its thick neighbour
    // while keeping its own small mass (that would shrink the stability
    // limit for nothing).
    let strip = |p: u32, q: u32| {
        let (dp, dq) = (depth[p as usize], depth[q as usize]);
        2.0 * dp * dq / (dp + dq)
    };
    for &((p, q), a, _) in &merged {
        let l = (m.positions[p as usize] - m.positions[q as usize]).norm();
        let h = strip(p, q);
        push(&mut model, p, q, e_mod * h * a / (l * l) / 2.0, SpringKind::Outer);
    }
    model.outer_springs = model.a.len();
    if two {
        let nn = n as u32;
        for &((p, q), _, a2) in &merged {
            let l = (model.rest[(p + nn) as usize] - model.rest[(q + nn) as usize]).norm();
            let h = strip(p, q);
            push(&mut model, p + nn, q + nn, e_mod * h * a2 / (l * l) / 2.0, SpringKind::Inner);
        }
        for i in 0..n {
            push(
                &mut model,
                i as u32,
                i as u32 + nn,
                e_mod * vertex_area[i] / depth[i],
                SpringKind::Internal,
            );
        }
        for &((p, q), _, _) in &merged {
            let le = (m.positions[p as usize] - m.positions[q as usize]).norm();
            let h = 0.5 * (depth[p as usize] + depth[q as usize]);
            let ld = (le * le + h * h).sqrt();
            let k = 0.25 * e_mod * h * le / ld;
            push(&mut model, p, q + nn, k, SpringKind::Cross);
            push(&mut model, q, p + nn, k, SpringKind::Cross);
        }
        let partner: Vec<u32> = (0..n as u32).map(|i| i + nn).collect();
        model.rebuild_terms(&partner);
        if params.added_mass > 0.0 {
            // The terms' stiffness enters the limits; their damping is
            // rebuilt from the new masses.
            model.scale_limiting_masses(params.added_mass);
            model.rebuild_terms(&partner);
        }
    } else if params.added_mass > 0.0 {
        model.scale_limiting_masses(params.added_mass);
    }
    Ok(model)
}

impl SpringModel {
    /// Points of masses `mass` (kg) at `rest` (m) and no springs, the first
    /// `outer` of them on S: no triangles, zero damping ratio, no terms.
    pub(crate) fn unconnected(mass: Vec<f64>, rest: Vec<P3>, outer: usize) -> SpringModel {
        let points = mass.len();
        SpringModel {
            points,
            outer,
            inv_mass: mass.iter().map(|x| 1.0 / x).collect(),
            mass,
            rest,
            a: vec![],
            b: vec![],
            rest_length: vec![],
            k: vec![],
            c: vec![],
            kind: vec![],
            triangles: vec![],
            outer_springs: 0,
            mass_scaling: MassScaling::default(),
            surface: (0..points).map(|i| i < outer).collect(),
            damping_ratio: 0.0,
            terms: Terms::default(),
        }
    }

    /// Damping coefficient (N*s/m) of a spring of stiffness `k` (N/m) between
    /// points `a` and `b`: 2 zeta sqrt(k m_ab), m_ab their reduced mass.
    pub fn damping_for(&self, k: f64, a: usize, b: usize) -> f64 {
        let (ma, mb) = (self.mass[a], self.mass[b]);
        2.0 * self.damping_ratio * (k * ma * mb / (ma + mb)).sqrt()
    }

    /// Multiplies every mass by `f` (> 0, unitless) and the damping
    /// coefficients by sqrt(f) (the damping ratio stays). For a model that
    /// must weigh what another model of the same object does (the rigid
    /// body's exact solid). Call before simulating (or tell the simulator,
    /// `Simulator::topology_changed`, so its stability limit is recomputed).
    pub fn scale_mass(&mut self, f: f64) {
        debug_assert!(f > 0.0 && f.is_finite());
        self.mass.iter_mut().for_each(|m| *m *= f);
        self.inv_mass.iter_mut().for_each(|m| *m /= f);
        let r = f.sqrt();
        self.c.iter_mut().for_each(|c| *c *= r);
        self.terms.scale_damping(r);
    }

    /// Selective mass scaling of the points that limit the stable step.
    ///
    /// Symplectic Euler is stable below 2 / omega_max, and Gershgorin bounds
    /// omega_max^2 by max_i 2 K_i / m_i (K_i: the stiffness sum at point i,
    /// N/m; m_i: its mass, kg). A shape-regular membrane element's springs
    /// have a stiffness independent of its size while its mass goes with its
    /// area, so the smallest elements of a mesh set the step of the whole
    /// object: on the bundled scene the smallest per-point limit is 1.4-1.9x
    /// below that of the 1% of points next to it. This raises the masses of
    /// the points whose undamped limit sqrt(2 m_i / K_i) is below a common
    /// target T to K_i T^2 / 2, with T the largest target whose added mass
    /// is at most `budget` times the total (bisected; T is never above the
    /// median point's limit), and then scales every mass by
    /// total / (total + added), so the object weighs what the shell does.
    /// Damping coefficients are rebuilt from the new masses (the damping
    /// ratio stays). Momentum is still exact (a diagonal mass matrix); what
    /// changes is that the few smallest elements carry waves more slowly,
    /// as in explicit finite-element codes' mass scaling. Returns what it
    /// did (also kept in `mass_scaling`). Call before simulating; terms
    /// built from the old masses must be rebuilt (`rebuild_terms`).
    pub fn scale_limiting_masses(&mut self, budget: f64) -> MassScaling {
        let (k, _) = self.row_sums();
        // Undamped per-point limits, s (infinite for a point no spring holds).
        let lim: Vec<f64> = (0..self.points)
            .map(|i| if k[i] > 0.0 { (2.0 * self.mass[i] / k[i]).sqrt() } else { f64::INFINITY })
            .collect();
        let mut sorted: Vec<f64> = lim.iter().copied().filter(|l| l.is_finite()).collect();
        sorted.sort_unstable_by(f64::total_cmp);
        let Some(&before) = sorted.first() else {
            self.mass_scaling = MassScaling::default();
            return self.mass_scaling;
        };
        let total = self.total_mass();
        let mass = &self.mass;
        let added = |t: f64| -> f64 {
            (0..lim.len()).filter(|&i| lim[i] < t).map(|i| k[i] * t * t / 2.0 - mass[i]).sum()
        };
        let (mut lo, mut hi) = (before, sorted[sorted.len() / 2]);
        if !(budget > 0.0 && budget.is_finite() && total > 0.0) || hi <= lo {
            self.mass_scaling =
                MassScaling { limit_before: before, limit_after: before, ..Default::default() };
            return self.mass_scaling;
        }
        if added(hi) <= budget * total {
            lo = hi;
        } else {
            // 40 halvings: far below a part in 1e9 of the target.
            for _ in 0..40 {
                let mid = 0.5 * (lo + hi);
                if added(mid) <= budget * total {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
        }
        let target = lo;
        let (mut points, mut extra) = (0, 0.0);
        for i in 0..self.points {
            if lim[i] < target {
                let m = k[i] * target * target / 2.0;
                extra += m - self.mass[i];
                self.mass[i] = m;
                points += 1;
            }
        }
        let back = total / (total + extra);
        for i in 0..self.points {
            self.mass[i] *= back;
            self.inv_mass[i] = 1.0 / self.mass[i];
        }
        for s in 0..self.a.len() {
            self.c[s] = self.damping_for(self.k[s], self.a[s] as usize, self.b[s] as usize);
        }
        let after = (0..self.points)
            .filter(|&i| k[i] > 0.0)
            .map(|i| (2.0 * self.mass[i] / k[i]).sqrt())
            .fold(f64::INFINITY, f64::min);
        self.mass_scaling =
            MassScaling { points, added: extra / total, limit_before: before, limit_after: after };
        self.mass_scaling
    }

    /// Rebuilds the area and volume terms (if their parameters are on) from
    /// the rest positions, masses and triangles of S, with `partner[v]` the
    /// inner partner of outer vertex v (>= `points`: none). For the
    /// builder and for fracture after it changed the topology.
    pub fn rebuild_terms(&mut self, partner: &[u32]) {
        if !self.terms.params.any() {
            return;
        }
        self.terms = Terms::build(
            self.terms.params,
            self.terms.material,
            self.damping_ratio,
            &self.rest,
            &self.mass,
            &self.triangles,
            partner,
        );
    }

    /// Total mass, kg.
    pub fn total_mass(&self) -> f64 {
        self.mass.iter().sum()
    }

    /// Per point i: half the largest eigenvalue of a 3x3 block B_i (N/m)
    /// such that x^T K x <= sum_i x_i^T B_i x_i for every displacement x;
    /// and the damping (N*s/m) of every spring and term at it, summed. A spring s adds
    /// 2 k_s u u^T at each end (u its rest direction: (u.(x_a - x_b))^2 <=
    /// 2 (u.x_a)^2 + 2 (u.x_b)^2), a term k C^2 / 2 adds k |g_i| sum_j |g_j|
    /// g_i g_i^T / |g_i|^2 at its point i (g = dC/dx at rest; Cauchy-Schwarz).
    /// So omega_max^2 <= max_i 2 (this) / m_i. The trace of B_i is twice
    /// Gershgorin's row sum; its largest eigenvalue is smaller by the
    /// spread of the springs' directions at the point (a point's springs
    /// do not all pull one way). The damping is bounded by its plain row
    /// sums (half the trace of its block: larger, so conservative, and one
    /// eigenvalue per point fewer).
    fn row_sums(&self) -> (Vec<f64>, Vec<f64>) {
        self.row_sums_at(None)
    }

    /// [`Self::row_sums`] at the points flagged in `only` (all: `None`);
    /// the others are left 0. It visits only the springs and terms at a
    /// flagged point, so an update after a few splits is cheap.
    fn row_sums_at(&self, only: Option<&[bool]>) -> (Vec<f64>, Vec<f64>) {
        let flagged = |p: usize| only.is_none_or(|f| f[p]);
        let mut kb = vec![[0.0; 6]; self.points];
        let mut c = vec![0.0; self.points];
        for s in 0..self.a.len() {
            let (a, b) = (self.a[s] as usize, self.b[s] as usize);
            if !(flagged(a) || flagged(b)) {
                continue;
            }
            let d = self.rest[b] - self.rest[a];
            let l = d.norm();
            let outer = if l > 0.0 { sym_outer(&(d / l)) } else { [1.0, 1.0, 1.0, 0.0, 0.0, 0.0] };
            for p in [a, b] {
                if flagged(p) {
                    sym_add(&mut kb[p], &outer, 2.0 * self.k[s]);
                    c[p] += self.c[s];
                }
            }
        }
        self.terms.add_bound_blocks(&self.rest, &mut kb, &mut c, only);
        let k = (0..self.points)
            .map(|p| if flagged(p) { 0.5 * sym_max_eigenvalue(&kb[p]) } else { 0.0 })
            .collect();
        (k, c)
    }

    /// The stable step of each point flagged in `only` (all: `None`), s,
    /// written into `limits` (resized to the points; infinite for a point
    /// no spring or term holds). See [`Self::critical_dt`].
    pub fn point_limits(&self, only: Option<&[bool]>, limits: &mut Vec<f64>) {
        let (k, c) = self.row_sums_at(only);
        limits.resize(self.points, f64::INFINITY);
        for i in 0..self.points {
            if only.is_some_and(|f| !f[i]) {
                continue;
            }
            limits[i] = if k[i] > 0.0 {
                let w = (2.0 * k[i] * self.inv_mass[i]).sqrt();
                let zeta = c[i] * self.inv_mass[i] / w;
                2.0 / w * ((1.0 + zeta * zeta).sqrt() - zeta)
            } else {
                f64::INFINITY
            };
        }
    }

    /// Upper bound on the highest angular frequency of the undamped system,
    /// rad/s: omega^2 <= max_i 2 k_i / m_i with k_i from the point's block
    /// bound (see `row_sums`).
    pub fn omega_max(&self) -> f64 {
        let (sum, _) = self.row_sums();
        sum.iter().zip(&self.inv_mass).map(|(k, im)| 2.0 * k * im).fold(0.0, f64::max).sqrt()
    }

    /// Largest stable time step of symplectic Euler, s. For a damped
    /// oscillator x'' + 2 zeta omega x' + omega^2 x = 0 the method is stable
    /// for h omega <= 2 (sqrt(1 + zeta^2) - zeta) (2 / omega undamped; 74% of
    /// that at zeta = 0.3). Per point, omega_i^2 = 2 k_i / m_i and
    /// 2 zeta_i omega_i = 2 c_i / m_i (the block bounds of M^-1 K and
    /// M^-1 D, `row_sums`); the smallest step over the points.
    pub fn critical_dt(&self) -> f64 {
        let mut limits = vec![];
        self.point_limits(None, &mut limits);
        limits.into_iter().fold(f64::INFINITY, f64::min)
    }
}

/// Why a layer count was chosen for an object (see [`choose_layers`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LayerChoice {
    /// The layers used.
    pub layers: Layers,
    /// Fraction of the outer surface's area that is curved in two
    /// directions (|Gaussian curvature| >= 1 / diagonal^2), unitless.
    pub curved_fraction: f64,
    /// One line on why.
    pub reason: String,
}

/// Area fraction of a curved surface needed for one layer, unitless.
pub const ONE_LAYER_CURVED_FRACTION: f64 = 0.9;

/// The layer count for a shell of a material that breaks brittle
/// (`brittle`) or deforms (ductile: always two, deformation is shown).
///
/// One layer of springs on S has no bending stiffness: it only resists
/// deformations that stretch S. A surface curved in two directions (a
/// sphere, an egg) cannot bend without stretching, so one layer holds it; a
/// flat or singly curved part (a tile's faces, a glass's wall, a cone) can
/// (inextensional bending), and one layer lets it crumple freely, with
/// strains far above the real ones and cracks scattered over the whole
/// object (measured on the bundled tile: strains of 0.1 against a failure
/// strain of 7e-4, 1,200 splits everywhere and no fragment; two layers: one
/// straight crack through the impact). So brittle objects get one layer
/// only where at least [`ONE_LAYER_CURVED_FRACTION`] of the area has a
/// discrete Gaussian curvature (angle defect over a third of the incident
/// area, 1/m^2) of at least 1 / d^2, d the bounding-box diagonal (m); the
/// boundary vertices of an open surface count as flat.
pub fn choose_layers(shell: &Shell, brittle: bool) -> LayerChoice {
    let m = &shell.outer;
    let n = m.positions.len();
    let mut defect = vec![std::f64::consts::TAU; n];
    let mut area = vec![0.0; n];
    let mut edge_use: std::collections::HashMap<(u32, u32), u32> = std::collections::HashMap::new();
    for t in &m.triangles {
        let p = t.map(|i| m.positions[i as usize]);
        let a = 0.5 * (p[1] - p[0]).cross(&(p[2] - p[0])).norm();
        for k in 0..3 {
            let (u, v) = (p[(k + 1) % 3] - p[k], p[(k + 2) % 3] - p[k]);
            let nu = u.norm() * v.norm();
            if nu > 0.0 {
                defect[t[k] as usize] -= (u.dot(&v) / nu).clamp(-1.0, 1.0).acos();
            }
            area[t[k] as usize] += a / 3.0;
            let (x, y) = (t[k].min(t[(k + 1) % 3]), t[k].max(t[(k + 1) % 3]));
            *edge_use.entry((x, y)).or_default() += 1;
        }
    }
    let mut boundary = vec![false; n];
    for (&(x, y), &c) in &edge_use {
        if c == 1 {
            boundary[x as usize] = true;
            boundary[y as usize] = true;
        }
    }
    let d = m.aabb().diagonal();
    let k_min = if d > 0.0 { 1.0 / (d * d) } else { f64::INFINITY };
    let total: f64 = area.iter().sum();
    let curved: f64 = (0..n)
        .filter(|&i| !boundary[i] && area[i] > 0.0 && (defect[i] / area[i]).abs() >= k_min)
        .map(|i| area[i])
        .sum();
    let curved_fraction = if total > 0.0 { curved / total } else { 0.0 };
    let pct = 100.0 * curved_fraction;
    let (layers, reason) = if !brittle {
        (Layers::Two, "ductile: the deformation is shown".to_string())
    } else if curved_fraction >= ONE_LAYER_CURVED_FRACTION {
        (Layers::One, format!("brittle and {pct:.0}% curved in two directions: one layer cannot bend"))
    } else {
        (Layers::Two, format!("brittle but only {pct:.0}% curved in two directions: one layer would crumple"))
    };
    LayerChoice { layers, curved_fraction, reason }
}

/// The symmetric matrix u u^T as (xx, yy, zz, xy, xz, yz).
pub(crate) fn sym_outer(u: &V3) -> [f64; 6] {
    [u.x * u.x, u.y * u.y, u.z * u.z, u.x * u.y, u.x * u.z, u.y * u.z]
}

/// m += w s, symmetric 3x3 matrices as (xx, yy, zz, xy, xz, yz).
pub(crate) fn sym_add(m: &mut [f64; 6], s: &[f64; 6], w: f64) {
    for (a, b) in m.iter_mut().zip(s) {
        *a += w * b;
    }
}

/// An upper bound on the largest eigenvalue of a symmetric positive
/// semi-definite 3x3 matrix given as (xx, yy, zz, xy, xz, yz), within
/// about 1e-6 of it for a simple largest eigenvalue (up to 0.4% above it
/// for a double one), and never above its trace or its largest absolute
/// row sum (times 1 + 1e-6). Newton's method on the characteristic polynomial from that start:
/// right of the largest root the cubic is increasing and convex, so every
/// iterate stays an upper bound (no trigonometry: this runs for every
/// point whenever fracture changes the model).
pub(crate) fn sym_max_eigenvalue(m: &[f64; 6]) -> f64 {
    let [a, b, c, d, e, f] = *m;
    let trace = a + b + c;
    let rows =
        (a.abs() + d.abs() + e.abs()).max(b.abs() + d.abs() + f.abs()).max(c.abs() + e.abs() + f.abs());
    let mut x = trace.min(rows);
    if x.is_nan() || x <= 0.0 {
        return 0.0;
    }
    // det(x I - M) = x^3 - trace x^2 + c2 x - det.
    let c2 = a * b + a * c + b * c - d * d - e * e - f * f;
    let det = a * (b * c - f * f) - d * (d * c - f * e) + e * (d * f - b * e);
    for _ in 0..8 {
        let p = ((x - trace) * x + c2) * x - det;
        let dp = (3.0 * x - 2.0 * trace) * x + c2;
        if p.is_nan() || dp.is_nan() || p <= 0.0 || dp <= 0.0 {
            break;
        }
        let next = x - p / dp;
        if next >= x * (1.0 - 1e-7) {
            x = next;
            break;
        }
        x = next;
    }
    // Near a double root (a point whose springs spread evenly in a plane)
    // the rounding of the cubic can let a step end up to about 1e-8 below
    // the root: pad it.
    x * (1.0 + 1e-6)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::testing::XorShift;
    use nalgebra::{DMatrix, Matrix3, SymmetricEigen};

    fn full(m: &[f64; 6]) -> Matrix3<f64> {
        Matrix3::new(m[0], m[3], m[4], m[3], m[1], m[5], m[4], m[5], m[2])
    }

    /// The closed-form bound is an upper bound of the largest eigenvalue,
    /// tight for simple ones, at most 0.4% above for double ones, on sums
    /// of random rank-one blocks and on the degenerate cases of a shell
    /// point (springs evenly in a plane; all along one line).
    #[test]
    fn block_eigenvalue_bound_is_tight_and_above() {
        let mut rng = XorShift(7);
        let mut cases: Vec<[f64; 6]> = vec![
            [3.0, 3.0, 0.0, 0.0, 0.0, 0.0],
            [2.0, 2.0, 2.0, 0.0, 0.0, 0.0],
            sym_outer(&V3::new(1.0, 2.0, 2.0).normalize()),
            [0.0; 6],
        ];
        for _ in 0..2000 {
            let mut m = [0.0; 6];
            for _ in 0..1 + (rng.unit() * 12.0) as usize {
                let u = V3::new(rng.unit() - 0.5, rng.unit() - 0.5, rng.unit() - 0.5);
                if u.norm() > 1e-3 {
                    sym_add(&mut m, &sym_outer(&u.normalize()), 1e3 * rng.unit());
                }
            }
            cases.push(m);
        }
        for m in &cases {
            let exact = SymmetricEigen::new(full(m)).eigenvalues.max();
            let bound = sym_max_eigenvalue(m);
            let scale = exact.abs().max(1e-300);
            assert!(bound >= exact - 1e-12 * scale, "{m:?}: {bound} below {exact}");
            assert!(bound <= exact * 1.004 + 1e-12, "{m:?}: {bound} far above {exact}");
            assert!(bound <= (m[0] + m[1] + m[2]) * (1.0 + 1e-6) + 1e-300);
        }
    }

    /// omega_max from the block bound is at least the highest angular
    /// frequency of M^-1 K (dense eigenvalues of a random spring net), and
    /// at most Gershgorin's row-sum bound.
    #[test]
    fn block_bound_holds_on_a_spring_net() {
        let mut rng = XorShift(11);
        for _ in 0..20 {
            let n = 8;
            let rest: Vec<P3> = (0..n).map(|_| P3::new(rng.unit(), rng.unit(), rng.unit())).collect();
            let (mut a, mut b, mut k) = (vec![], vec![], vec![]);
            for i in 0..n as u32 {
                for j in i + 1..n as u32 {
                    if rng.unit() < 0.6 {
                        a.push(i);
                        b.push(j);
                        k.push(1.0 + 100.0 * rng.unit());
                    }
                }
            }
            let mass: Vec<f64> = (0..n).map(|_| 0.5 + rng.unit()).collect();
            let ns = a.len();
            let model = SpringModel {
                points: n,
                outer: n,
                inv_mass: mass.iter().map(|m| 1.0 / m).collect(),
                mass: mass.clone(),
                rest_length: (0..ns).map(|s| (rest[b[s] as usize] - rest[a[s] as usize]).norm()).collect(),
                rest: rest.clone(),
                c: vec![0.0; ns],
                kind: vec![SpringKind::Outer; ns],
                a: a.clone(),
                b: b.clone(),
                k: k.clone(),
                triangles: vec![],
                outer_springs: ns,
                surface: vec![true; n],
                damping_ratio: 0.0,
                terms: Default::default(),
                mass_scaling: Default::default(),
            };
            let mut kk = DMatrix::<f64>::zeros(3 * n, 3 * n);
            let mut gersh = vec![0.0; n];
            for s in 0..ns {
                let (i, j) = (a[s] as usize, b[s] as usize);
                let u = (rest[j] - rest[i]).normalize();
                let block = u * u.transpose() * k[s];
                for (p, q, sign) in [(i, i, 1.0), (j, j, 1.0), (i, j, -1.0), (j, i, -1.0)] {
                    for r in 0..3 {
                        for c in 0..3 {
                            kk[(3 * p + r, 3 * q + c)] += sign * block[(r, c)];
                        }
                    }
                }
                gersh[i] += k[s];
                gersh[j] += k[s];
            }
            // M^-1/2 K M^-1/2: symmetric, the same eigenvalues as M^-1 K.
            let mut sym = kk.clone();
            for p in 0..3 * n {
                for q in 0..3 * n {
                    sym[(p, q)] /= (mass[p / 3] * mass[q / 3]).sqrt();
                }
            }
            let lambda = SymmetricEigen::new(sym).eigenvalues.max();
            let omega = model.omega_max();
            let g = (0..n).map(|i| 2.0 * gersh[i] / mass[i]).fold(0.0, f64::max).sqrt();
            assert!(omega * omega >= lambda * (1.0 - 1e-12), "{omega}^2 below {lambda}");
            assert!(omega <= g * (1.0 + 1e-6), "{omega} above Gershgorin's {g}");
        }
    }
}
