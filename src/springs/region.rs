//! Active regions (paper, section 4: "only the springs in an impact
//! neighbourhood are simulated"): only the points near an impact, and the
//! springs touching them, are integrated; the rest of the object is held
//! rigid.
//!
//! # The model
//! * Seeds: an impulse, when it starts, seeds the region at its point
//!   `p` and time `t_s`. Every point then gets the earliest time at which it
//!   may become active, `reach_i = t_s + max(0, |x_i - p| - margin) / c`
//!   (the minimum over seeds), with `c` a wave-speed estimate (for the
//!   object's material `sqrt(E / rho)`, m/s) and `margin` (m) a cushion for
//!   the discrete model's precursor ahead of the physical front. The points
//!   within `margin` of the seed, and every point the impulse pushes, are
//!   active at once.
//! * Growth follows the strain: a spring between an active and a held point
//!   whose strain exceeds `grow_strain` (unitless) activates its held end at
//!   the end of the step, but never before that point's `reach` time. So the
//!   region grows while strain propagates and no faster than `c t + margin`
//!   from a seed; it never shrinks.
//! * Forces at the border are exact for the active side: a spring between an
//!   active and a held point acts on the active one (the held point's
//!   position is what it is); held points get no spring forces. The
//!   reactions on the held points ([`Region::absorbed`], summed) either
//!   push the held part as one rigid body in translation (`recoil`, the
//!   default: linear momentum kept exactly, held points move together
//!   without deforming) or are lost to an anchored held part (then the
//!   simulated momentum plus `absorbed` is what the loads gave). The
//!   torque of the reactions is not applied (angular momentum is not kept
//!   while points are held).
//! * Held points move with the object's rigid motion: each keeps its
//!   velocity and feels gravity (free flight, no spring force; a point at
//!   rest stays at rest), plus the common recoil above. This is exact for an
//!   object at rest or translating, which is what the fracture window sees
//!   (the `fracture` and bench commands start at rest; `world` hands over a
//!   rigid velocity field `v + w x r` with no gravity). For a spinning
//!   object the held points move on tangents instead of circles: over a
//!   window `tau` that is a strain of about `(w tau)^2 / 2` in the held part
//!   (5e-5 for w = 5 rad/s over 2 ms), against failure strains of about
//!   7e-4 for ceramics: acceptable in the 2 ms fracture window, not for long
//!   runs of fast spinners. (Rotating the held part rigidly would remove
//!   this; it is not done.)
//! * Splits only happen in the region: the strain watch lists only springs
//!   whose two ends are active, and a border spring strained beyond
//!   `grow_strain` (far below the failure strain) activates its held end
//!   first. Points created by splits and re-meshing are active.
//! * Loads the region does not model (a ground, obstacles, point forces)
//!   and the implicit integrator make every point active (the region is
//!   dissolved: exactly the full simulation from then on).
//!
//! Determinism: the active springs are kept in ascending index order, so an
//! active point sums its spring forces in the same order as the full
//! simulation; while the disturbance has not reached the border, a
//! region-limited run is bit-identical to the full one.

use serde::{Deserialize, Serialize};

use super::model::SpringModel;
use crate::geom::{P3, V3};

/// Resolved parameters of an active region (SI units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RegionParams {
    /// Distance from a seed within which points are active at once, and by
    /// which the wave-speed bound is widened, m.
    pub margin: f64,
    /// Wave-speed estimate c, m/s (sqrt(E / rho) for the material).
    pub wave_speed: f64,
    /// Strain (unitless, absolute value) of a border spring beyond which its
    /// held end becomes active.
    pub grow_strain: f64,
    /// Whether the held part recoils: the border springs' reactions on the
    /// held points accelerate the held part as one rigid body in
    /// translation (linear momentum kept exactly); otherwise held points are
    /// anchored and the reactions are lost (reported as `absorbed`).
    pub recoil: bool,
}

/// Where and when a region was seeded.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Seed {
    /// Seed point, m.
    pub point: [f64; 3],
    /// Seed time, s.
    pub time: f64,
}

/// The active region of a [`super::Simulator`]: which points are integrated.
#[derive(Debug, Clone)]
pub struct Region {
    /// Parameters.
    pub params: RegionParams,
    /// Per point: whether it is integrated.
    pub active: Vec<bool>,
    /// Per point: earliest time it may become active, s (infinity: no seed
    /// reaches it).
    pub reach: Vec<f64>,
    /// Seeds so far.
    pub seeds: Vec<Seed>,
    /// Whether the region was dissolved (every point active, by loads it
    /// does not model or because it grew over the whole object).
    pub dissolved: bool,
    /// Impulse the border springs passed to the held points, N*s, summed
    /// over time. With `recoil` it is in the held part's momentum; without,
    /// it is lost: the simulated momentum plus this is the momentum the
    /// loads gave.
    pub absorbed: V3,
    /// The border springs' reaction on the held points at the last force
    /// evaluation, N.
    pub(crate) reaction: V3,
    held_mass: Option<f64>,
    /// Active points, in activation order.
    pub(crate) points: Vec<u32>,
    /// Springs with at least one active end, ascending.
    pub(crate) springs: Vec<u32>,
    in_list: Vec<bool>,
    fresh: Vec<u32>,
    merged: Vec<u32>,
    /// Held points to activate at the end of the step (border springs over
    /// `grow_strain`).
    pub(crate) pending: Vec<u32>,
    adj_start: Vec<u32>,
    adj: Vec<u32>,
    /// Whether held points can move (some held point had a velocity, or
    /// gravity acted): otherwise their update is skipped.
    pub(crate) held_moving: bool,
}

impl Region {
    /// A region of `model` with no point active yet.
    pub fn new(model: &SpringModel, params: RegionParams) -> Region {
        let mut r = Region {
            params,
            active: vec![false; model.points],
            reach: vec![f64::INFINITY; model.points],
            seeds: vec![],
            dissolved: false,
            absorbed: V3::zeros(),
            reaction: V3::zeros(),
            held_mass: None,
            points: vec![],
            springs: vec![],
            in_list: vec![false; model.a.len()],
            fresh: vec![],
            merged: vec![],
            pending: vec![],
            adj_start: vec![],
            adj: vec![],
            held_moving: true,
        };
        r.build_adjacency(model);
        r
    }

    /// Number of active points.
    pub fn active_points(&self) -> usize {
        self.points.len()
    }

    /// Number of springs integrated (at least one end active).
    pub fn active_springs(&self) -> usize {
        self.springs.len()
    }

    /// The springs integrated, ascending.
    pub fn springs(&self) -> &[u32] {
        &self.springs
    }

    fn build_adjacency(&mut self, m: &SpringModel) {
        let n = m.points;
        let mut count = vec![0u32; n + 1];
        for s in 0..m.a.len() {
            count[m.a[s] as usize + 1] += 1;
            count[m.b[s] as usize + 1] += 1;
        }
        for i in 0..n {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut adj = vec![0u32; 2 * m.a.len()];
        for s in 0..m.a.len() {
            for p in [m.a[s] as usize, m.b[s] as usize] {
                adj[fill[p] as usize] = s as u32;
                fill[p] += 1;
            }
        }
        self.adj_start = count;
        self.adj = adj;
    }

    /// Makes point `i` active (its springs join the list at the next
    /// [`Region::commit`]).
    pub(crate) fn activate(&mut self, i: usize) {
        if self.active[i] {
            return;
        }
        self.active[i] = true;
        self.held_mass = None;
        self.points.push(i as u32);
        let (s0, s1) = (self.adj_start[i] as usize, self.adj_start[i + 1] as usize);
        for &s in &self.adj[s0..s1] {
            if !self.in_list[s as usize] {
                self.in_list[s as usize] = true;
                self.fresh.push(s);
            }
        }
    }

    /// Mass of the held points, kg (cached until a point is activated or the
    /// model changes).
    pub(crate) fn held_mass(&mut self, m: &SpringModel) -> f64 {
        let active = &self.active;
        *self.held_mass.get_or_insert_with(|| (0..m.points).filter(|&i| !active[i]).map(|i| m.mass[i]).sum())
    }

    /// Merges the springs of newly active points into the ascending list.
    pub(crate) fn commit(&mut self) {
        if self.fresh.is_empty() {
            return;
        }
        self.fresh.sort_unstable();
        self.merged.clear();
        self.merged.reserve(self.springs.len() + self.fresh.len());
        let (mut i, mut j) = (0, 0);
        while i < self.springs.len() && j < self.fresh.len() {
            if self.springs[i] < self.fresh[j] {
                self.merged.push(self.springs[i]);
                i += 1;
            } else {
                self.merged.push(self.fresh[j]);
                j += 1;
            }
        }
        self.merged.extend_from_slice(&self.springs[i..]);
        self.merged.extend_from_slice(&self.fresh[j..]);
        std::mem::swap(&mut self.springs, &mut self.merged);
        self.fresh.clear();
        if self.points.len() == self.active.len() {
            // Everything is active: the full step from now on (the same
            // arithmetic without the region's bookkeeping).
            self.dissolved = true;
        }
    }

    /// Seeds the region at `p` (m) at time `t` (s), with the positions `x`;
    /// `pushed` are the points the seeding impulse acts on (active at once).
    pub(crate) fn seed(&mut self, p: P3, t: f64, x: &[P3], pushed: impl Iterator<Item = usize>) {
        self.seeds.push(Seed { point: p.into(), time: t });
        let RegionParams { margin, wave_speed: c, .. } = self.params;
        for (i, xi) in x.iter().enumerate() {
            let d = (xi - p).norm();
            let r = t + (d - margin).max(0.0) / c;
            if r < self.reach[i] {
                self.reach[i] = r;
            }
            if r <= t {
                self.activate(i);
            }
        }
        for i in pushed {
            self.reach[i] = self.reach[i].min(t);
            self.activate(i);
        }
        self.commit();
    }

    /// Activates the pending held points whose reach time has come (`t`, s).
    pub(crate) fn grow(&mut self, t: f64) {
        if self.pending.is_empty() {
            return;
        }
        let pending = std::mem::take(&mut self.pending);
        for &i in &pending {
            if self.reach[i as usize] <= t {
                self.activate(i as usize);
            }
        }
        self.pending = pending;
        self.pending.clear();
        self.commit();
    }

    /// Every point active from now on.
    pub(crate) fn dissolve(&mut self) {
        if self.dissolved {
            return;
        }
        for i in 0..self.active.len() {
            self.activate(i);
        }
        self.commit();
        self.dissolved = true;
    }

    /// After the model grew (fracture): new points are active, springs with
    /// an active end are listed, and the adjacency is rebuilt (re-meshing can
    /// re-point or add springs between held points).
    pub(crate) fn sync(&mut self, m: &SpringModel) {
        if m.points == self.active.len() && m.a.len() == self.in_list.len() {
            return;
        }
        let old = self.active.len();
        self.held_mass = None;
        if self.dissolved {
            // Every point is active; only the per-point flags are kept up.
            self.active.resize(m.points, true);
            self.reach.resize(m.points, f64::NEG_INFINITY);
            let old_springs = self.in_list.len();
            self.in_list.resize(m.a.len(), true);
            self.points.extend(old as u32..m.points as u32);
            self.springs.extend(old_springs as u32..m.a.len() as u32);
            return;
        }
        self.active.resize(m.points, false);
        self.reach.resize(m.points, f64::NEG_INFINITY);
        self.in_list.resize(m.a.len(), false);
        self.build_adjacency(m);
        for i in old..m.points {
            self.activate(i);
        }
        for s in 0..m.a.len() {
            if self.in_list[s] {
                continue;
            }
            let (a, b) = (m.a[s] as usize, m.b[s] as usize);
            if self.active[a] || self.active[b] {
                self.in_list[s] = true;
                self.fresh.push(s as u32);
            }
        }
        self.commit();
    }
}
