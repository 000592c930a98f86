//! Simulation of a [`SpringModel`]: state, loads, integrators, one step.
//!
//! One step reads as its phases: `forces` (springs, gravity, loads),
//! `solve` (implicit only), `integrate`, `contacts` (ground), `check`
//! (non-finite state and the strains the fracture stage reads). Each is timed.
//!
//! # Integrators
//! * Symplectic (semi-implicit) Euler: v += dt M^-1 f(x, v); x += dt v.
//!   Stable for dt < 2 / omega_max; steps longer than 0.9 of that are split
//!   into substeps automatically (reported), never run unstable.
//! * Linearly implicit (backward) Euler, Baraff & Witkin 1998: one Newton
//!   step of (M - dt D - dt^2 K) dv = dt (f + dt K v), solved matrix-free by
//!   conjugate gradients (Jacobi preconditioner, warm-started with the last
//!   dv, relative residual tolerance). The compressive part of the spring
//!   Hessian is dropped (K negative semidefinite), so the system is SPD and
//!   the step is unconditionally stable.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::model::{SpringError, SpringKind, SpringModel};
use super::pass::{spring_axis, ForcePass, Springs};
use super::region::{Region, RegionParams};
use crate::geom::{P3, V3};

/// Positions and velocities of every point (structure of arrays), SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    /// Positions, m.
    pub x: Vec<P3>,
    /// Velocities, m/s.
    pub v: Vec<V3>,
    /// Simulated time, s.
    pub time: f64,
}

impl State {
    /// At rest in the model's rest shape.
    pub fn at_rest(model: &SpringModel) -> State {
        State { x: model.rest.clone(), v: vec![V3::zeros(); model.points], time: 0.0 }
    }

    fn first_non_finite(&self) -> Option<usize> {
        self.x
            .iter()
            .zip(&self.v)
            .position(|(x, v)| !(x.coords.iter().all(|c| c.is_finite()) && v.iter().all(|c| c.is_finite())))
    }
}

/// A rigid ground plane z = height.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(tag = "mode", rename_all = "lowercase")]
pub enum Ground {
    /// Penalty force k * penetration - c * v_n (N/m, N*s/m) per point.
    Penalty {
        /// Plane height, m.
        height: f64,
        /// Stiffness, N/m.
        stiffness: f64,
        /// Damping, N*s/m.
        damping: f64,
    },
    /// Points below are projected onto the plane; the normal velocity is
    /// reflected with `restitution` (0 = inelastic), and Coulomb friction
    /// takes up to `friction` times the normal velocity change off the
    /// tangential velocity (sticking when that is enough).
    Projection {
        /// Plane height, m.
        height: f64,
        /// Coefficient of restitution, unitless in [0, 1].
        restitution: f64,
        /// Coulomb friction coefficient, unitless (>= 0).
        friction: f64,
    },
}

/// A rigid obstacle moving at a prescribed, constant velocity (a pusher, a
/// projectile): points that enter it are projected back onto its surface and
/// their velocity relative to it loses its inward normal part (times
/// 1 + restitution) and, by Coulomb friction, up to `friction` times that
/// change of its tangential part. Infinite mass: it is not slowed down.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(tag = "shape", rename_all = "lowercase")]
pub enum Obstacle {
    /// Half-space behind a plane through `point` (at t = 0) with outward `normal`.
    Plane {
        /// A point of the plane at time 0, m.
        point: [f64; 3],
        /// Outward normal (normalised on use).
        normal: [f64; 3],
        /// Velocity, m/s.
        velocity: [f64; 3],
        /// Coefficient of restitution, unitless.
        restitution: f64,
        /// Coulomb friction coefficient, unitless.
        friction: f64,
    },
    /// A ball.
    Sphere {
        /// Centre at time 0, m.
        center: [f64; 3],
        /// Radius, m.
        radius: f64,
        /// Velocity, m/s.
        velocity: [f64; 3],
        /// Coefficient of restitution, unitless.
        restitution: f64,
        /// Coulomb friction coefficient, unitless.
        friction: f64,
    },
}

impl Obstacle {
    /// At time `t`: for point `x`, the penetration depth (> 0 inside), the
    /// outward normal there, the obstacle's velocity, restitution, friction.
    fn probe(&self, x: &P3, t: f64) -> (f64, V3, V3, f64, f64) {
        match *self {
            Obstacle::Plane { point, normal, velocity, restitution, friction } => {
                let v = V3::from(velocity);
                let n = V3::from(normal).try_normalize(0.0).unwrap_or(V3::z());
                let p = P3::from(point) + v * t;
                (-(x - p).dot(&n), n, v, restitution, friction)
            }
            Obstacle::Sphere { center, radius, velocity, restitution, friction } => {
                let v = V3::from(velocity);
                let c = P3::from(center) + v * t;
                let d = x - c;
                let r = d.norm();
                let n = if r > 0.0 { d / r } else { V3::z() };
                (radius - r, n, v, restitution, friction)
            }
        }
    }
}

/// Models with fewer springs run their force pass on one thread (the
/// fork-join would cost more than it saves).
const PARALLEL_SPRINGS: usize = 4096;

/// Fraction of impulse `imp` that falls in the substep [t, t + h).
#[inline]
fn impulse_fraction(imp: &Impulse, t: f64, h: f64) -> f64 {
    if imp.duration > 0.0 {
        let (s, e) = (imp.start.max(t), (imp.start + imp.duration).min(t + h));
        ((e - s) / imp.duration).max(0.0)
    } else if imp.start >= t && imp.start < t + h {
        1.0
    } else {
        0.0
    }
}

/// One impulse's contact patch: the surface points that can take part in
/// it (found once, when it starts, by one pass over the surface) and its
/// per-point weights at the current substep.
#[derive(Debug, Clone)]
struct ImpulseCache {
    /// The impulse.
    imp: Impulse,
    /// Surface points within `reach` of its point at its start (and points
    /// added there since), ascending.
    candidates: Vec<usize>,
    /// Candidate distance, m: twice the radius, or three times the
    /// second-nearest distance when the nearest point takes it all.
    reach: f64,
    /// Points of the model when the candidates were last extended.
    seen: usize,
    /// (point, unnormalised weight (1 - r/R) m_i) at the current substep.
    weights: Vec<(usize, f64)>,
    /// Sum of the weights.
    total: f64,
}

impl ImpulseCache {
    /// The candidates of `imp` at positions `x`.
    fn new(m: &SpringModel, x: &[P3], imp: &Impulse) -> ImpulseCache {
        let p = P3::from(imp.point);
        let d: Vec<(usize, f64)> =
            (0..m.points).filter(|&i| m.surface[i]).map(|i| (i, (x[i] - p).norm())).collect();
        let reach = if imp.radius > 0.0 && d.iter().any(|&(_, r)| r < imp.radius) {
            2.0 * imp.radius
        } else {
            let near = d.iter().map(|e| e.1).fold(f64::INFINITY, f64::min);
            let second = d.iter().map(|e| e.1).filter(|&r| r > near).fold(f64::INFINITY, f64::min);
            3.0 * second
        };
        ImpulseCache {
            imp: *imp,
            candidates: d.iter().filter(|e| e.1 <= reach).map(|e| e.0).collect(),
            reach,
            seen: m.points,
            weights: vec![],
            total: 0.0,
        }
    }

    /// Adds the surface points created since (fracture) within reach, and
    /// recomputes the weights at `x`: the same arithmetic, in the same
    /// order, as a pass over every surface point, as long as no point from
    /// outside the reach moves into the patch.
    fn update(&mut self, m: &SpringModel, x: &[P3]) {
        let p = P3::from(self.imp.point);
        if m.points > self.seen {
            for i in self.seen..m.points {
                if m.surface[i] && (x[i] - p).norm() <= self.reach {
                    self.candidates.push(i);
                }
            }
            self.seen = m.points;
        }
        self.weights.clear();
        let radius = self.imp.radius;
        if radius > 0.0 {
            for &i in &self.candidates {
                let r = (x[i] - p).norm();
                if r < radius {
                    self.weights.push((i, (1.0 - r / radius) * m.mass[i]));
                }
            }
        }
        if self.weights.is_empty() {
            let near = self
                .candidates
                .iter()
                .copied()
                .min_by(|&i, &k| (x[i] - p).norm().total_cmp(&(x[k] - p).norm()))
                .unwrap_or(0);
            self.weights.push((near, 1.0));
        }
        self.total = self.weights.iter().map(|w| w.1).sum();
    }
}

/// The springs in two fixed halves, each summed from zero, then added (on
/// two threads for large models, if the pool has two): the same bits
/// whatever the thread count. On one thread, one after the other: a join
/// from outside a pool hands the work to the pool's thread and back, at a
/// cost of a few microseconds a step. The first spring of the second half
/// (usize::MAX: one sum), and whether to run them on two threads.
fn halves(m: &SpringModel) -> (usize, bool) {
    let ns = m.a.len();
    let half = if ns >= PARALLEL_SPRINGS { ns / 2 } else { usize::MAX };
    (half, half != usize::MAX && rayon::current_num_threads() > 1)
}

/// `external` (N) at positions `x` (m) and velocities `v` (m/s): gravity,
/// the point forces, the impulses' share of the substep `(t, h)` (s) and the
/// penalty ground, in that order.
fn external_forces(
    m: &SpringModel,
    x: &[P3],
    v: &[V3],
    loads: &Loads,
    weights: &[Option<ImpulseCache>],
    (t, h): (f64, f64),
    external: &mut [V3],
) {
    for i in 0..m.points {
        external[i] = loads.gravity * m.mass[i];
    }
    for &(i, f) in &loads.forces {
        if i < m.points {
            external[i] += f;
        }
    }
    add_impulses(weights, loads, t, h, external);
    if let Some(Ground::Penalty { height, stiffness, damping }) = loads.ground {
        for i in 0..m.points {
            let pen = height - x[i].z;
            if pen > 0.0 {
                external[i].z += stiffness * pen - damping * v[i].z.min(0.0);
            }
        }
    }
}

/// Adds the impulses' forces over the substep [t, t + h) to `external`
/// (an impulse J over h is a force J / h).
fn add_impulses(cache: &[Option<ImpulseCache>], loads: &Loads, t: f64, h: f64, external: &mut [V3]) {
    for (k, imp) in loads.impulses.iter().enumerate() {
        let frac = impulse_fraction(imp, t, h);
        if frac == 0.0 {
            continue;
        }
        let Some(Some(c)) = cache.get(k) else { continue };
        let j = V3::from(imp.impulse) * frac;
        for &(i, w) in &c.weights {
            if i < external.len() {
                external[i] += j * (w / c.total / h);
            }
        }
    }
}

/// Projects a point out of a surface with normal `n` moving at `vo` and
/// applies restitution and Coulomb friction to its relative velocity.
#[inline]
fn collide_point(x: &mut P3, v: &mut V3, depth: f64, n: V3, vo: V3, restitution: f64, friction: f64) {
    *x += n * depth;
    let rel = *v - vo;
    let vn = rel.dot(&n);
    if vn < 0.0 {
        let dvn = -vn * (1.0 + restitution);
        let mut rel2 = rel + n * dvn;
        let vt = rel2 - n * rel2.dot(&n);
        let t = vt.norm();
        if t > 0.0 {
            let keep = (1.0 - friction * dvn / t).max(0.0);
            rel2 -= vt * (1.0 - keep);
        }
        *v = vo + rel2;
    }
}

/// An impulse (N*s) applied at a point over a radius and a duration.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
pub struct Impulse {
    /// Where, m.
    pub point: [f64; 3],
    /// Total impulse, N*s.
    pub impulse: [f64; 3],
    /// Radius over which it is spread (weights 1 - r/R), m; points within it
    /// share it by mass. 0: the nearest point takes it all.
    pub radius: f64,
    /// Start time, s.
    pub start: f64,
    /// Duration, s (0: all in the first step at or after `start`).
    pub duration: f64,
}

/// External loads.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Loads {
    /// Gravity, m/s^2.
    pub gravity: V3,
    /// Ground plane.
    pub ground: Option<Ground>,
    /// Impulses.
    pub impulses: Vec<Impulse>,
    /// Constant point forces: (point index, force in N).
    pub forces: Vec<(usize, V3)>,
    /// Rigid obstacles at prescribed velocities.
    pub obstacles: Vec<Obstacle>,
}

impl Loads {
    /// One impulse and nothing else: `impulse` (N*s) at `point` (m), spread
    /// over `radius` (m) and `duration` (s) from time 0.
    pub fn impulse(point: [f64; 3], impulse: [f64; 3], radius: f64, duration: f64) -> Loads {
        Loads {
            impulses: vec![Impulse { point, impulse, radius, start: 0.0, duration }],
            ..Default::default()
        }
    }
}

/// Which integrator.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Integrator {
    /// Symplectic Euler with automatic substeps below the stability limit.
    SymplecticEuler,
    /// Linearly implicit Euler, matrix-free CG.
    ImplicitEuler {
        /// Relative residual tolerance of CG, unitless.
        tolerance: f64,
        /// Iteration cap of CG.
        max_iterations: u32,
    },
}

/// The default is symplectic Euler, chosen by `shatter bench accuracy`
/// (BENCHMARKS.md): the fracture criterion reads spring strains, and only the
/// explicit integrator gets them right at a usable cost. At its stability
/// limit its largest-strain error on the cow was 4e-10 (of 2.4e-6), while
/// implicit Euler underestimated the largest strain by 27-95% on the cow and
/// a ceramic wall for steps from 1e-4 to 1/30 s (a fracture would be
/// missed), with CG at its iteration cap. Implicit Euler stays available for
/// long, quiet phases where only stability matters.
impl Default for Integrator {
    fn default() -> Self {
        Integrator::SymplecticEuler
    }
}

/// Strain thresholds of [`Simulator::strain_watch`], unitless.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StrainWatch {
    /// Tensile strain beyond which a spring is listed.
    pub tension: f64,
    /// Compressive strain (positive) beyond which a spring is listed
    /// (infinity: never).
    pub compression: f64,
}

/// Seconds per phase, accumulated.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PhaseTimes {
    /// Forces (with the symplectic integration where the two run as one
    /// pass: no active region, no area or volume terms).
    pub forces_s: f64,
    /// Linear solve (implicit).
    pub solve_s: f64,
    /// Integration.
    pub integrate_s: f64,
    /// Ground contact.
    pub contacts_s: f64,
    /// Non-finite and strain check.
    pub check_s: f64,
}

/// What one [`Simulator::step`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StepReport {
    /// Substeps taken (symplectic below its stability limit; implicit where
    /// a step had to be halved to keep the energy balance).
    pub substeps: u32,
    /// CG iterations (implicit, summed over substeps).
    pub cg_iterations: u32,
    /// Largest tensile strain of an outer spring, (L - L0) / L0.
    pub max_strain: f64,
    /// The outer spring with that strain.
    pub max_strain_spring: usize,
}

/// Per-point stable steps (s) and a copy of the model data they depend on.
#[derive(Debug, Clone, Default)]
struct Limits {
    limit: Vec<f64>,
    a: Vec<u32>,
    b: Vec<u32>,
    k: Vec<f64>,
    c: Vec<f64>,
    mass: Vec<f64>,
    rest: Vec<P3>,
}

impl Limits {
    /// Flags the points whose limit `m`'s changes since the copy can move
    /// (new points, changed masses and rest positions, both the old and
    /// the new ends of changed, new or removed springs), and updates the copy.
    fn changed(&mut self, m: &SpringModel, flags: &mut [bool]) {
        self.mass.truncate(m.points);
        self.rest.truncate(m.points);
        for i in 0..m.points {
            if i >= self.mass.len() {
                self.mass.push(m.mass[i]);
                self.rest.push(m.rest[i]);
            } else if m.mass[i] != self.mass[i] || m.rest[i] != self.rest[i] {
                (self.mass[i], self.rest[i]) = (m.mass[i], m.rest[i]);
            } else {
                continue;
            }
            flags[i] = true;
        }
        let old = self.a.len();
        for s in old.min(m.a.len())..old {
            for p in [self.a[s], self.b[s]] {
                if let Some(f) = flags.get_mut(p as usize) {
                    *f = true;
                }
            }
        }
        self.a.truncate(m.a.len());
        self.b.truncate(m.a.len());
        self.k.truncate(m.a.len());
        self.c.truncate(m.a.len());
        // Blocks of springs that are all unchanged are passed over by a
        // comparison of whole slices (a fracture pass touches a few).
        const BLOCK: usize = 64;
        let kept = old.min(m.a.len());
        let mut skip_to = 0;
        for s in 0..m.a.len() {
            if s < skip_to {
                continue;
            }
            if s % BLOCK == 0 && s + BLOCK <= kept {
                let r = s..s + BLOCK;
                if m.a[r.clone()] == self.a[r.clone()]
                    && m.b[r.clone()] == self.b[r.clone()]
                    && bits_equal(&m.k[r.clone()], &self.k[r.clone()])
                    && bits_equal(&m.c[r.clone()], &self.c[r])
                {
                    skip_to = s + BLOCK;
                    continue;
                }
            }
            let (a, b, k, c) = (m.a[s], m.b[s], m.k[s], m.c[s]);
            if s >= old {
                self.a.push(a);
                self.b.push(b);
                self.k.push(k);
                self.c.push(c);
            } else if a != self.a[s] || b != self.b[s] || k != self.k[s] || c != self.c[s] {
                for p in [self.a[s], self.b[s]] {
                    if let Some(f) = flags.get_mut(p as usize) {
                        *f = true;
                    }
                }
                (self.a[s], self.b[s], self.k[s], self.c[s]) = (a, b, k, c);
            } else {
                continue;
            }
            flags[a as usize] = true;
            flags[b as usize] = true;
        }
    }
}

/// Whether two slices hold the same bits (NaN equal to itself).
fn bits_equal(x: &[f64], y: &[f64]) -> bool {
    x.len() == y.len() && x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits())
}

/// A running simulation.
#[derive(Debug, Clone)]
pub struct Simulator {
    /// The model.
    pub model: SpringModel,
    /// The current state.
    pub state: State,
    /// The integrator.
    pub integrator: Integrator,
    /// Accumulated time per phase.
    pub times: PhaseTimes,
    /// Whether [`Simulator::step`] reports the largest outer strain (one
    /// more pass over the springs; the fracture stage scans its own list).
    pub track_strain: bool,
    /// Thresholds of the strain watch: with it set, every force evaluation
    /// also lists the outer springs beyond them in `over` (at the positions
    /// the evaluation used: the start of the last substep).
    pub strain_watch: Option<StrainWatch>,
    /// Outer springs beyond the watch thresholds at the last force
    /// evaluation, with their strains, in spring order.
    pub over: Vec<(u32, f64)>,
    /// Largest outer strain at the last watched force evaluation, unitless.
    pub watched_max_strain: f64,
    /// Spring force evaluations so far (springs evaluated per substep,
    /// summed): the work measure of the active region.
    pub spring_evaluations: u64,
    /// Steps between checkpoints of the state (a non-finite state is reset
    /// to the last checkpoint, at most this many steps old); 1: every step.
    pub checkpoint_every: u32,
    steps_since_checkpoint: u32,
    /// The model's damped stability limit, s (cached; reset by
    /// [`Simulator::topology_changed`]).
    critical: Option<f64>,
    /// Per-point limits and what they were computed from, so that after a
    /// fracture pass only the points it touched are computed again.
    limits: Option<Limits>,
    last_finite: State,
    warm: Vec<V3>,
    force: Vec<V3>,
    /// The external part of `force` (gravity, point forces, impulses, penalty ground), N.
    external: Vec<V3>,
    /// The active region, if the simulation is limited to one.
    region: Option<Region>,
    /// Per impulse of the last loads: its contact patch.
    impulse_weights: Vec<Option<ImpulseCache>>,
    /// The second half of the springs' forces (two-thread force pass), N.
    force_b: Vec<V3>,
    /// The spring force pass and its per-point lists.
    pass: ForcePass,
}

impl Simulator {
    /// At rest.
    pub fn new(model: SpringModel, integrator: Integrator) -> Simulator {
        let state = State::at_rest(&model);
        let n = model.points;
        Simulator {
            last_finite: state.clone(),
            state,
            model,
            integrator,
            times: PhaseTimes::default(),
            track_strain: true,
            strain_watch: None,
            checkpoint_every: 1,
            spring_evaluations: 0,
            steps_since_checkpoint: 0,
            over: vec![],
            watched_max_strain: f64::NEG_INFINITY,
            critical: None,
            limits: None,
            warm: vec![V3::zeros(); n],
            force: vec![V3::zeros(); n],
            external: vec![V3::zeros(); n],
            region: None,
            impulse_weights: vec![],
            force_b: vec![],
            pass: ForcePass::default(),
        }
    }

    /// Limits the simulation to an active region (see [`super::region`]):
    /// from now on only points near an impact are integrated. Only
    /// symplectic Euler uses it (the implicit integrator dissolves it).
    pub fn enable_region(&mut self, params: RegionParams) -> Result<(), SpringError> {
        if !(params.margin.is_finite() && params.margin >= 0.0) {
            return Err(SpringError::Input(format!(
                "active region margin must be >= 0 m, got {}",
                params.margin
            )));
        }
        if !(params.wave_speed.is_finite() && params.wave_speed > 0.0) {
            return Err(SpringError::Input(format!(
                "active region wave speed must be positive, got {} m/s",
                params.wave_speed
            )));
        }
        if !(params.grow_strain.is_finite() && params.grow_strain >= 0.0) {
            return Err(SpringError::Input(format!(
                "active region growth strain must be >= 0, got {}",
                params.grow_strain
            )));
        }
        let mut r = Region::new(&self.model, params);
        r.held_moving = self.state.v.iter().any(|v| *v != V3::zeros());
        self.region = Some(r);
        Ok(())
    }

    /// The active region, if any.
    pub fn region(&self) -> Option<&Region> {
        self.region.as_ref()
    }

    /// Ends the active region: every point is integrated from now on.
    pub fn dissolve_region(&mut self) {
        if let Some(r) = &mut self.region {
            r.dissolve();
        }
    }

    /// To be called after points or springs were added to `model` and
    /// `state` (fracture), or the model changed otherwise (masses, rest
    /// positions): resizes the work buffers, drops what was derived from
    /// the model (stability limit, the force pass's lists) and does what
    /// [`Simulator::state_changed`] does.
    pub fn topology_changed(&mut self) {
        let n = self.model.points;
        debug_assert_eq!(self.state.x.len(), n);
        debug_assert_eq!(self.state.v.len(), n);
        self.warm.resize(n, V3::zeros());
        self.force.resize(n, V3::zeros());
        self.external.resize(n, V3::zeros());
        self.critical = None;
        self.pass.invalidate();
        if let Some(r) = &mut self.region {
            r.sync(&self.model);
        }
        self.state_changed();
    }

    /// To be called after `state` was set from outside with the model
    /// unchanged (a new hit's velocities): takes it as the last finite one,
    /// and an active region's held points keep the velocities they have
    /// now.
    pub fn state_changed(&mut self) {
        self.last_finite.clone_from(&self.state);
        self.steps_since_checkpoint = 0;
        if let Some(r) = &mut self.region {
            r.held_moving = r.held_moving || self.state.v.iter().any(|v| *v != V3::zeros());
        }
    }

    /// The model's damped stability limit of symplectic Euler, s (cached):
    /// [`SpringModel::critical_dt`], kept per point. After a change of the
    /// model only the points whose mass or rest position changed, the ends
    /// of springs that changed, and the points of terms at any of those
    /// are computed again: the same values as a full computation (checked
    /// after every fracture pass in tests/it/fracture.rs). A term that a
    /// split removed could only leave a point's limit below the full one,
    /// never above it.
    pub fn critical_dt(&mut self) -> f64 {
        if let Some(c) = self.critical {
            return c;
        }
        let m = &self.model;
        let l = match &mut self.limits {
            Some(l) if l.limit.len() <= m.points => {
                let mut flags = vec![false; m.points];
                l.changed(m, &mut flags);
                m.terms.spread_flags(&mut flags);
                m.point_limits(Some(&flags), &mut l.limit);
                l
            }
            _ => {
                let mut l = Limits::default();
                l.changed(m, &mut vec![false; m.points]);
                m.point_limits(None, &mut l.limit);
                self.limits.insert(l)
            }
        };
        let c = l.limit.iter().copied().fold(f64::INFINITY, f64::min);
        self.critical = Some(c);
        c
    }

    /// Advances by `dt` seconds under `loads`.
    pub fn step(&mut self, dt: f64, loads: &Loads) -> Result<StepReport, SpringError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(SpringError::Input(format!("time step must be positive, got {dt} s")));
        }
        if matches!(self.integrator, Integrator::ImplicitEuler { .. }) && !self.model.terms.is_empty() {
            return Err(SpringError::Input(
                "area and volume terms need the symplectic Euler integrator (the implicit one has no Jacobian for them)"
                    .into(),
            ));
        }
        let mut rep = StepReport::default();
        let sub = match self.integrator {
            // A step a rounding above 0.9 of the limit (a caller's t + h - t)
            // is still one substep: without the tolerance, about half of the
            // pipeline's substeps ran as two (measured on the demo's hits:
            // 1.07-1.84 force passes per substep).
            Integrator::SymplecticEuler => {
                (dt / (0.9 * self.critical_dt()) * (1.0 - 1e-6)).ceil().max(1.0) as u32
            }
            Integrator::ImplicitEuler { .. } => 1,
        };
        let h = dt / sub as f64;
        if let Some(r) = &mut self.region {
            // Loads the region does not model: everything is simulated.
            let implicit = matches!(self.integrator, Integrator::ImplicitEuler { .. });
            if implicit
                || loads.ground.is_some()
                || !loads.obstacles.is_empty()
                || !loads.forces.is_empty()
                || !self.model.terms.is_empty()
            {
                r.dissolve();
            }
            if loads.gravity != V3::zeros() {
                r.held_moving = true;
            }
        }
        for _ in 0..sub {
            match self.integrator {
                Integrator::SymplecticEuler => {
                    let t0 = Instant::now();
                    let fused = self.forces_and_integrate(loads, h);
                    if !fused {
                        self.forces(loads, h);
                    }
                    let t1 = Instant::now();
                    self.times.forces_s += (t1 - t0).as_secs_f64();
                    match &mut self.region {
                        _ if fused => {}
                        Some(r) if !r.dissolved => {
                            let m = &self.model;
                            let st = &mut self.state;
                            for &i in &r.points {
                                let i = i as usize;
                                st.v[i] += self.force[i] * (h * m.inv_mass[i]);
                                st.x[i] += st.v[i] * h;
                            }
                            // The held part's common recoil from the border.
                            let dv = if r.params.recoil && r.reaction != V3::zeros() {
                                r.held_moving = true;
                                r.reaction * (h / r.held_mass(m))
                            } else {
                                V3::zeros()
                            };
                            if r.held_moving {
                                // Held points: free flight (no spring force),
                                // the same arithmetic as the full step.
                                for i in 0..m.points {
                                    if !r.active[i] {
                                        let f = V3::zeros() + loads.gravity * m.mass[i];
                                        st.v[i] += f * (h * m.inv_mass[i]);
                                        if dv != V3::zeros() {
                                            st.v[i] += dv;
                                        }
                                        st.x[i] += st.v[i] * h;
                                    }
                                }
                            }
                        }
                        _ => {
                            for i in 0..self.model.points {
                                self.state.v[i] += self.force[i] * (h * self.model.inv_mass[i]);
                                self.state.x[i] += self.state.v[i] * h;
                            }
                        }
                    }
                    self.times.integrate_s += t1.elapsed().as_secs_f64();
                    let t3 = Instant::now();
                    self.contacts(loads);
                    self.times.contacts_s += t3.elapsed().as_secs_f64();
                    self.state.time += h;
                    if let Some(r) = &mut self.region {
                        r.grow(self.state.time);
                    }
                    rep.substeps += 1;
                }
                Integrator::ImplicitEuler { tolerance, max_iterations } => {
                    self.implicit_interval(h, tolerance, max_iterations, loads, 0, &mut rep);
                }
            }
        }
        let t4 = Instant::now();
        let bad = match &self.region {
            // Held points are in free flight from a finite state.
            Some(r) if !r.dissolved => r.points.iter().map(|&i| i as usize).find(|&i| {
                !(self.state.x[i].coords.iter().all(|c| c.is_finite())
                    && self.state.v[i].iter().all(|c| c.is_finite()))
            }),
            _ => self.state.first_non_finite(),
        };
        if let Some(point) = bad {
            let time = self.state.time;
            self.state = self.last_finite.clone();
            self.warm.iter_mut().for_each(|w| *w = V3::zeros());
            self.times.check_s += t4.elapsed().as_secs_f64();
            return Err(SpringError::NonFinite { time, point });
        }
        self.steps_since_checkpoint += 1;
        if self.steps_since_checkpoint >= self.checkpoint_every.max(1) {
            self.last_finite.clone_from(&self.state);
            self.steps_since_checkpoint = 0;
        }
        if self.track_strain {
            let (s, e) = self.max_outer_strain();
            rep.max_strain = e;
            rep.max_strain_spring = s;
        }
        self.times.check_s += t4.elapsed().as_secs_f64();
        Ok(rep)
    }

    /// One implicit step of `h` seconds, guarded against energy from nowhere:
    /// if kinetic plus elastic energy rises by more than the work of the
    /// external forces (and 1e-9 of the energy), the step is taken back and
    /// done as two half steps (recursively, at most 2^12 pieces). The
    /// linearised step can overshoot when springs turn far within one step;
    /// halving restores the energy balance.
    fn implicit_interval(
        &mut self,
        h: f64,
        tol: f64,
        max_it: u32,
        loads: &Loads,
        depth: u32,
        rep: &mut StepReport,
    ) {
        let (x0, v0, w0, t) =
            (self.state.x.clone(), self.state.v.clone(), self.warm.clone(), self.state.time);
        let e0 = self.kinetic_energy() + self.elastic_energy();
        let t0 = Instant::now();
        self.forces(loads, h);
        let ext = self.external.clone();
        let t1 = Instant::now();
        self.times.forces_s += (t1 - t0).as_secs_f64();
        let its = self.implicit(h, tol, max_it);
        let t2 = Instant::now();
        self.times.solve_s += (t2 - t1).as_secs_f64();
        for i in 0..self.model.points {
            self.state.v[i] += self.warm[i];
            self.state.x[i] += self.state.v[i] * h;
        }
        self.times.integrate_s += t2.elapsed().as_secs_f64();
        let e1 = self.kinetic_energy() + self.elastic_energy();
        let work: f64 = (0..self.model.points).map(|i| ext[i].dot(&(self.state.x[i] - x0[i]))).sum();
        if depth < 12 && e1.is_finite() && e1 > e0 + work + 1e-9 * e0.abs().max(1e-300) {
            self.state.x = x0;
            self.state.v = v0;
            self.warm = w0;
            self.state.time = t;
            for _ in 0..2 {
                self.implicit_interval(0.5 * h, tol, max_it, loads, depth + 1, rep);
            }
            return;
        }
        rep.cg_iterations += its;
        rep.substeps += 1;
        let t3 = Instant::now();
        self.contacts(loads);
        self.times.contacts_s += t3.elapsed().as_secs_f64();
        self.state.time = t + h;
    }

    /// Spring, damping, gravity and load forces at the current state, N.
    /// With an active region, only for the active points (and only the
    /// springs touching them are evaluated).
    fn forces(&mut self, loads: &Loads, h: f64) {
        self.impulse_patches(loads, h);
        let t = self.state.time;
        let Simulator {
            model: m,
            state,
            force,
            external,
            over,
            region,
            strain_watch,
            watched_max_strain,
            spring_evaluations,
            force_b,
            pass,
            ..
        } = self;
        let (x, v) = (&state.x, &state.v);
        let region = region.as_mut().filter(|r| !r.dissolved);
        if let Some(r) = region {
            for &i in &r.points {
                external[i as usize] = loads.gravity * m.mass[i as usize];
                force[i as usize] = V3::zeros();
            }
            over.clear();
            let mut best = f64::NEG_INFINITY;
            let grow = r.params.grow_strain;
            *spring_evaluations += r.springs.len() as u64;
            let mut absorbed = V3::zeros();
            // The same two halves as the full pass (the same bits while
            // the region covers the whole object).
            let half = if m.a.len() >= PARALLEL_SPRINGS { m.a.len() / 2 } else { usize::MAX };
            if half != usize::MAX {
                force_b.resize(m.points, V3::zeros());
                for &i in &r.points {
                    force_b[i as usize] = V3::zeros();
                }
            }
            for &s in &r.springs {
                let s = s as usize;
                let Some((a, b, l, u)) = spring_axis(m, x, s) else { continue };
                let l0 = m.rest_length[s];
                let f = m.k[s] * (l - l0) + m.c[s] * (v[b] - v[a]).dot(&u);
                // A held end's force is never read.
                let acc = if s < half { &mut *force } else { &mut *force_b };
                acc[a] += u * f;
                acc[b] -= u * f;
                let both = r.active[a] && r.active[b];
                let e = (l - l0) / l0;
                if !both {
                    // The reaction on the held end is absorbed.
                    absorbed += if r.active[a] { -u * f } else { u * f };
                    if e.abs() > grow {
                        r.pending.push(if r.active[a] { b as u32 } else { a as u32 });
                    }
                }
                if let Some(w) = strain_watch {
                    if m.kind[s] == SpringKind::Outer {
                        best = best.max(e);
                        // Splits only inside the region.
                        if both && (e > w.tension || e < -w.compression) {
                            over.push((s as u32, e));
                        }
                    }
                }
            }
            if half != usize::MAX {
                for &i in &r.points {
                    force[i as usize] += force_b[i as usize];
                }
            }
            r.absorbed += absorbed * h;
            r.reaction = absorbed;
            if strain_watch.is_some() {
                if r.springs.len() < m.a.len() {
                    // The held springs are at their rest length.
                    best = best.max(0.0);
                }
                *watched_max_strain = best;
            }
            add_impulses(&self.impulse_weights, loads, t, h, external);
            for &i in &r.points {
                force[i as usize] += external[i as usize];
            }
            return;
        }
        // Nothing the loads add depends on the springs: all of it first.
        external_forces(m, x, v, loads, &self.impulse_weights, (t, h), external);
        *spring_evaluations += m.a.len() as u64;
        let watch = *strain_watch;
        let (half, parallel) = halves(m);
        let on = Springs { m, x, v, watch };
        let best = pass.run(on, force, over, half, parallel);
        if watch.is_some() {
            *watched_max_strain = best;
        }
        if !m.terms.is_empty() {
            m.terms.add_forces(x, v, force);
        }
        for i in 0..m.points {
            force[i] += external[i];
        }
    }

    /// One substep of `h` s of symplectic Euler with the forces of
    /// [`Simulator::forces`] summed and integrated point by point, in one
    /// pass ([`ForcePass::run_and_integrate`]: the same bits as
    /// [`Simulator::forces`] and the integration after it), where nothing
    /// needs the forces whole: no active region, no area or volume terms.
    /// False (nothing done) otherwise, or with a spring of zero length.
    fn forces_and_integrate(&mut self, loads: &Loads, h: f64) -> bool {
        if self.region.as_ref().is_some_and(|r| !r.dissolved) || !self.model.terms.is_empty() {
            return false;
        }
        self.impulse_patches(loads, h);
        let t = self.state.time;
        let Simulator { model: m, state, external, over, strain_watch, watched_max_strain, pass, .. } = self;
        external_forces(m, &state.x, &state.v, loads, &self.impulse_weights, (t, h), external);
        let watch = *strain_watch;
        let (half, parallel) = halves(m);
        let fused = (&mut state.x[..], &mut state.v[..]);
        let Some(best) = pass.run_and_integrate(m, fused, watch, over, half, parallel, external, h) else {
            return false;
        };
        self.spring_evaluations += m.a.len() as u64;
        if watch.is_some() {
            *watched_max_strain = best;
        }
        true
    }

    /// Impulses: the surface points near each are found once, when it
    /// starts (seeding the region there); the weights are recomputed over
    /// those only.
    fn impulse_patches(&mut self, loads: &Loads, h: f64) {
        let t = self.state.time;
        self.impulse_weights.resize(loads.impulses.len(), None);
        for (k, imp) in loads.impulses.iter().enumerate() {
            if impulse_fraction(imp, t, h) == 0.0 {
                continue;
            }
            let start = !matches!(&self.impulse_weights[k], Some(c) if c.imp == *imp);
            if start {
                self.impulse_weights[k] = Some(ImpulseCache::new(&self.model, &self.state.x, imp));
            }
            let Some(c) = self.impulse_weights[k].as_mut() else { continue };
            c.update(&self.model, &self.state.x);
            if let Some(r) = self.region.as_mut().filter(|r| !r.dissolved) {
                if start {
                    r.seed(P3::from(imp.point), t, &self.state.x, c.weights.iter().map(|p| p.0));
                } else {
                    // Points the patch reaches now are active.
                    for &(i, _) in &c.weights {
                        r.activate(i);
                    }
                    r.commit();
                }
            }
        }
    }

    /// Adds, for every spring, `kc` times its stiffness product and `cc`
    /// times its damping product on `p` into `out` (point a gets +, point b
    /// -): out += kc (-K p) + cc (-D p), i.e. the spring Jacobians applied to
    /// `p` with their sign flipped. The compressive part of the stiffness
    /// (1 - L0/L < 0) is dropped, so -K is positive semidefinite.
    fn add_jacobian_product(&self, p: &[V3], kc: f64, cc: f64, out: &mut [V3]) {
        let m = &self.model;
        let x = &self.state.x;
        for s in 0..m.a.len() {
            let Some((a, b, l, u)) = spring_axis(m, x, s) else { continue };
            let dp = p[b] - p[a];
            let along = u.dot(&dp);
            let geo = (1.0 - m.rest_length[s] / l).max(0.0);
            let kd = (dp - u * along) * (m.k[s] * geo) + u * (m.k[s] * along);
            let t = kd * kc + u * (m.c[s] * along * cc);
            out[a] -= t;
            out[b] += t;
        }
    }

    /// y = A p with A = M - h D - h^2 K (matrix-free).
    fn apply(&self, h: f64, p: &[V3], y: &mut [V3]) {
        for i in 0..self.model.points {
            y[i] = p[i] * self.model.mass[i];
        }
        self.add_jacobian_product(p, h * h, h, y);
    }

    /// Solves for the velocity change of one implicit step into `self.warm`.
    fn implicit(&mut self, h: f64, tol: f64, max_it: u32) -> u32 {
        let n = self.model.points;
        // rhs = h (f + h K v); K v = -(the stiffness product of v).
        let mut minus_kv = vec![V3::zeros(); n];
        self.add_jacobian_product(&self.state.v.clone(), 1.0, 0.0, &mut minus_kv);
        let rhs: Vec<V3> = (0..n).map(|i| (self.force[i] - minus_kv[i] * h) * h).collect();
        // Jacobi preconditioner: diagonal of A (mass plus spring terms, per point, isotropic bound).
        let mut diag: Vec<f64> = self.model.mass.clone();
        for s in 0..self.model.a.len() {
            let add = self.model.k[s] * h * h + self.model.c[s] * h;
            diag[self.model.a[s] as usize] += add;
            diag[self.model.b[s] as usize] += add;
        }
        let mut xk = std::mem::take(&mut self.warm);
        let mut ap = vec![V3::zeros(); n];
        self.apply(h, &xk, &mut ap);
        let mut r: Vec<V3> = (0..n).map(|i| rhs[i] - ap[i]).collect();
        let dot = |a: &[V3], b: &[V3]| a.iter().zip(b).map(|(x, y)| x.dot(y)).sum::<f64>();
        let bnorm = dot(&rhs, &rhs).sqrt().max(1e-300);
        let mut z: Vec<V3> = (0..n).map(|i| r[i] / diag[i]).collect();
        let mut p = z.clone();
        let mut rz = dot(&r, &z);
        let mut it = 0;
        while it < max_it && dot(&r, &r).sqrt() > tol * bnorm {
            self.apply(h, &p, &mut ap);
            let pap = dot(&p, &ap);
            if pap.is_nan() || pap <= 0.0 {
                break;
            }
            let alpha = rz / pap;
            for i in 0..n {
                xk[i] += p[i] * alpha;
                r[i] -= ap[i] * alpha;
                z[i] = r[i] / diag[i];
            }
            let rz2 = dot(&r, &z);
            let beta = rz2 / rz;
            rz = rz2;
            for i in 0..n {
                p[i] = z[i] + p[i] * beta;
            }
            it += 1;
        }
        self.warm = xk;
        it
    }

    fn contacts(&mut self, loads: &Loads) {
        if let Some(Ground::Projection { height, restitution, friction }) = loads.ground {
            for i in 0..self.model.points {
                let depth = height - self.state.x[i].z;
                if depth > 0.0 {
                    let (x, v) = (&mut self.state.x[i], &mut self.state.v[i]);
                    collide_point(x, v, depth, V3::z(), V3::zeros(), restitution, friction);
                }
            }
        }
        let t = self.state.time;
        for o in &loads.obstacles {
            for i in 0..self.model.points {
                let (depth, n, vo, e, mu) = o.probe(&self.state.x[i], t);
                if depth > 0.0 {
                    collide_point(&mut self.state.x[i], &mut self.state.v[i], depth, n, vo, e, mu);
                }
            }
        }
    }

    /// The outer spring with the largest tensile strain, and that strain.
    pub fn max_outer_strain(&self) -> (usize, f64) {
        let m = &self.model;
        let x = &self.state.x;
        let mut best = (0, f64::NEG_INFINITY);
        for s in 0..m.a.len() {
            if m.kind[s] != SpringKind::Outer {
                continue;
            }
            let l = (x[m.b[s] as usize] - x[m.a[s] as usize]).norm();
            let e = (l - m.rest_length[s]) / m.rest_length[s];
            if e > best.1 {
                best = (s, e);
            }
        }
        best
    }

    /// Kinetic energy, J.
    pub fn kinetic_energy(&self) -> f64 {
        self.state.v.iter().zip(&self.model.mass).map(|(v, m)| 0.5 * m * v.norm_squared()).sum()
    }

    /// Elastic energy of the springs, J.
    pub fn elastic_energy(&self) -> f64 {
        let m = &self.model;
        let x = &self.state.x;
        (0..m.a.len())
            .map(|s| {
                let l = (x[m.b[s] as usize] - x[m.a[s] as usize]).norm();
                0.5 * m.k[s] * (l - m.rest_length[s]).powi(2)
            })
            .sum::<f64>()
            + m.terms.energy(x)
    }

    /// Linear momentum, N*s.
    pub fn momentum(&self) -> V3 {
        self.state.v.iter().zip(&self.model.mass).map(|(v, m)| v * *m).sum()
    }

    /// Angular momentum about the origin, N*m*s.
    pub fn angular_momentum(&self) -> V3 {
        self.state
            .x
            .iter()
            .zip(&self.state.v)
            .zip(&self.model.mass)
            .map(|((x, v), m)| x.coords.cross(&(v * *m)))
            .sum()
    }

    /// Springs of one kind.
    pub fn count(&self, kind: SpringKind) -> usize {
        self.model.kind.iter().filter(|k| **k == kind).count()
    }
}
