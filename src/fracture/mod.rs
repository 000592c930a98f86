//! Fracture stage (paper, section 4.2): reads the strains of the spring
//! model after every step and cracks the shell where a surface spring
//! over-stretches. Pure: no I/O.
//!
//! Entry point: [`Fracture::new`] takes a [`Simulator`] whose model was
//! built from a shell, and [`Fracture::apply`] is called after each
//! [`Simulator::step`]: it finds the over-stretched outer springs (largest
//! strain first, at most `max_splits_per_step` initiations), splits one
//! endpoint of each ([`split`], the vertex split of 4.2.1: the incident
//! shell elements are partitioned by the plane through the vertex normal to
//! the spring, the vertex and its inner partner are duplicated, masses split
//! by the elements' shares, velocities copied so that momentum is kept),
//! extends cracks in large-fragment mode, and keeps the connected
//! components of the shell up to date ([`components`]).
//!
//! The fracture stage is the one place where the spring model changes
//! during a run: points and springs are only ever appended or re-pointed,
//! never removed, so indices stay valid; [`Simulator::topology_changed`]
//! is called after every change.

pub mod components;
pub mod remesh;
pub mod split;

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use crate::{
    config::Material,
    geom::{P3, V3},
    shell::Shell,
    springs::{Simulator, SpringKind},
};

/// No partner / no value.
pub const NONE: u32 = u32::MAX;

/// How cracks are initiated and propagated (4.2.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize, Default, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Every over-stretched spring may split: many small fragments.
    Fine,
    /// Springs near a split cannot initiate a crack (flags cleared around a
    /// split, except at crack ends, which get crack tips): larger fragments.
    #[default]
    Coarse,
    /// Cracks are extended along the splitting plane for a distance r,
    /// independent of the criterion, the plane perturbed at each new vertex.
    Large,
}

/// Parameters of the fracture stage.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct FractureParams {
    /// Fracture type.
    pub mode: Mode,
    /// Crack frequency limit: at most this many splits per step, largest
    /// strain first (0: no limit). In large-fragment mode the splits that
    /// extend a crack count too, but a crack once started is finished.
    pub max_splits_per_step: usize,
    /// Also split springs compressed beyond the compressive failure strain.
    pub compressive: bool,
    /// Large-fragment mode: distance a crack is extended along its plane
    /// from each crack end, m; 0: a quarter of the object's bounding-box
    /// diagonal.
    pub crack_extension: f64,
    /// Large-fragment mode: the splitting plane's normal is tilted by a
    /// random angle of at most this at each new vertex, rad.
    pub bumpiness: f64,
    /// Local re-meshing before each split (4.2.3): elements the splitting
    /// plane cuts are split so that cracks run straight.
    pub remesh: bool,
    /// Smallest angle a re-meshed triangle may have, rad.
    pub remesh_min_angle: f64,
    /// Seed of the random choices (endpoint when crack tips do not decide,
    /// plane perturbations).
    pub seed: u64,
    /// Check the mesh invariants after every split (slow; on by default in
    /// debug builds).
    pub check_invariants: bool,
}

impl Default for FractureParams {
    fn default() -> Self {
        FractureParams {
            mode: Mode::Coarse,
            max_splits_per_step: 16,
            compressive: false,
            crack_extension: 0.0,
            bumpiness: 0.15,
            remesh: true,
            remesh_min_angle: 20f64.to_radians(),
            seed: 1,
            check_invariants: cfg!(debug_assertions),
        }
    }
}

/// What one split did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SplitEvent {
    /// Simulated time, s.
    pub time: f64,
    /// The outer spring that triggered it (or the spring the extended crack
    /// started from).
    pub spring: u32,
    /// The vertex that was split (keeps the E- side).
    pub vertex: u32,
    /// Its new copy (takes the E+ side).
    pub new_vertex: u32,
    /// Splitting plane normal (unit).
    pub normal: [f64; 3],
    /// Strain of the spring when it triggered (extensions: 0).
    pub strain: f64,
    /// Whether the split extended a crack (large-fragment mode) rather than
    /// being initiated by the criterion.
    pub extension: bool,
}

/// Counters and timers of the fracture stage.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct FractureStats {
    /// Vertex splits in all.
    pub splits: usize,
    /// Of them, initiated by the criterion.
    pub initiated: usize,
    /// Of them, crack extensions (large-fragment mode).
    pub extended: usize,
    /// Vertices inserted by local re-meshing.
    pub remeshed: usize,
    /// Elastic energy of the springs that started splits, at the moment
    /// they broke (0.5 k (l - l0)^2 summed), J: the energy a crack
    /// released.
    pub released_energy: f64,
    /// Over-stretched springs whose two ends could not be split (a single
    /// shell element, or a non-manifold fan); they are not tried again.
    pub unsplittable: usize,
    /// Time reading strains, s.
    pub criterion_s: f64,
    /// Time splitting vertices, s.
    pub split_s: f64,
    /// Time updating connected components, s.
    pub components_s: f64,
}

/// What [`Fracture::apply`] did in one call.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct ApplyReport {
    /// Splits made.
    pub splits: usize,
    /// Springs over the threshold (before the frequency limit).
    pub over: usize,
    /// Largest strain among the candidate springs.
    pub max_strain: f64,
}

/// Everything the fracture stage can refuse.
#[derive(Debug, thiserror::Error)]
pub enum FractureError {
    /// The model and shell do not match, or a parameter is out of range.
    #[error("fracture: {0}")]
    Input(String),
    /// An invariant broke (a bug): the message says which.
    #[error("fracture: invariant violated after split {split}: {what}")]
    Invariant {
        /// Number of the split after which it was found.
        split: usize,
        /// What was wrong.
        what: String,
    },
}

/// The fracture state of one object: the topology of the shell as it
/// cracks, and the bookkeeping of crack tips and initiation flags.
#[derive(Debug, Clone)]
pub struct Fracture {
    /// Parameters.
    pub params: FractureParams,
    /// Tensile failure strain, unitless (tensile strength / E).
    pub tensile_strain: f64,
    /// Compressive failure strain (positive), unitless, when enabled.
    pub compressive_strain: Option<f64>,
    /// Young's modulus, Pa.
    pub youngs_modulus: f64,
    /// Per point: its inner partner (two layers) or [`NONE`].
    pub partner: Vec<u32>,
    /// Per point: the outer vertex it belongs to (itself for outer points).
    pub outer_of: Vec<u32>,
    /// Per point: rest position of the inner surface S' under it, m.
    pub inner_rest: Vec<P3>,
    /// Per point: shell depth, m.
    pub depth: Vec<f64>,
    /// Per outer point: whether a crack ends there.
    pub crack_tip: Vec<bool>,
    /// Per outer point: incident triangles.
    pub(crate) vert_tris: Vec<Vec<u32>>,
    /// Per point: its fan was not a single manifold fan in the input (such
    /// vertices are never split, and the fan invariant is not checked there).
    pub(crate) irregular: Vec<bool>,
    /// Per point: incident springs.
    pub(crate) point_springs: Vec<Vec<u32>>,
    /// Per spring: may it initiate a crack (coarse mode).
    pub(crate) can_initiate: Vec<bool>,
    /// Per spring: it triggered a split (or cannot), and is not tried again.
    pub(crate) spent: Vec<bool>,
    /// Outer springs that may still trigger, in index order.
    pub(crate) live: Vec<u32>,
    /// Connected components of the shell.
    pub components: components::Components,
    /// Split history.
    pub events: Vec<SplitEvent>,
    /// Counters and timers.
    pub stats: FractureStats,
    /// Object size: bounding-box diagonal of the rest shape, m.
    pub diagonal: f64,
    /// Shortest edge local re-meshing may create, m: a quarter of the
    /// input's median outer edge (re-meshing never refines below the
    /// resolution the object was prepared at, so the stability limit holds).
    pub min_edge: f64,
    pub(crate) rng: Pcg64,
    two_layers: bool,
}

impl Fracture {
    /// The fracture state of the object simulated by `sim`, whose model was
    /// built from `shell` in `material`.
    pub fn new(
        sim: &Simulator,
        shell: &Shell,
        material: &Material,
        params: &FractureParams,
    ) -> Result<Fracture, FractureError> {
        let m = &sim.model;
        let n = shell.outer.positions.len();
        if m.outer != n || m.triangles.len() != shell.outer.triangles.len() {
            return Err(FractureError::Input("the spring model was not built from this shell".into()));
        }
        if !(params.bumpiness.is_finite() && params.bumpiness >= 0.0) {
            return Err(FractureError::Input(format!(
                "bumpiness must be >= 0 rad, got {}",
                params.bumpiness
            )));
        }
        if !(params.crack_extension.is_finite() && params.crack_extension >= 0.0) {
            return Err(FractureError::Input(format!(
                "crack extension must be >= 0 m, got {}",
                params.crack_extension
            )));
        }
        let tensile = material.tensile_failure_strain();
        if !(tensile.is_finite() && tensile > 0.0) {
            return Err(FractureError::Input(format!(
                "material '{}' has no positive tensile failure strain",
                material.name
            )));
        }
        let two = m.points == 2 * n;
        let points = m.points;
        let mut partner = vec![NONE; points];
        let mut outer_of: Vec<u32> = (0..points as u32).collect();
        let mut inner_rest = vec![P3::origin(); points];
        let mut depth = vec![0.0; points];
        for i in 0..n {
            inner_rest[i] = shell.inner[i];
            depth[i] = shell.depth[i];
            if two {
                partner[i] = (i + n) as u32;
                outer_of[i + n] = i as u32;
                inner_rest[i + n] = shell.inner[i];
                depth[i + n] = shell.depth[i];
            }
        }
        let mut vert_tris = vec![vec![]; points];
        for (t, tri) in m.triangles.iter().enumerate() {
            for &v in tri {
                vert_tris[v as usize].push(t as u32);
            }
        }
        let mut point_springs = vec![vec![]; points];
        for s in 0..m.a.len() {
            point_springs[m.a[s] as usize].push(s as u32);
            point_springs[m.b[s] as usize].push(s as u32);
        }
        let live: Vec<u32> =
            (0..m.a.len() as u32).filter(|&s| m.kind[s as usize] == SpringKind::Outer).collect();
        let mut lengths: Vec<f64> = live.iter().map(|&s| m.rest_length[s as usize]).collect();
        lengths.sort_unstable_by(f64::total_cmp);
        let min_edge = 0.25 * lengths.get(lengths.len() / 2).copied().unwrap_or(0.0);
        let components = components::Components::new(&m.triangles, &vert_tris);
        let irregular = (0..points)
            .map(|v| {
                m.surface[v] && split::fans(&m.triangles, &vert_tris[v], v as u32).map(|f| f.len()) != Some(1)
            })
            .collect();
        Ok(Fracture {
            params: params.clone(),
            tensile_strain: tensile,
            compressive_strain: params.compressive.then(|| material.compressive_failure_strain()),
            youngs_modulus: material.youngs_modulus,
            partner,
            outer_of,
            inner_rest,
            depth,
            crack_tip: vec![false; points],
            vert_tris,
            irregular,
            point_springs,
            can_initiate: vec![true; m.a.len()],
            spent: vec![false; m.a.len()],
            live,
            components,
            events: vec![],
            stats: FractureStats::default(),
            diagonal: shell.outer.aabb().diagonal(),
            min_edge,
            rng: Pcg64::seed_from_u64(params.seed),
            two_layers: two,
        })
    }

    /// The strain watch the spring stage needs so that [`Fracture::apply`]
    /// reads its list instead of scanning the springs again (set it with
    /// `sim.strain_watch = Some(fracture.watch())`).
    pub fn watch(&self) -> crate::springs::StrainWatch {
        crate::springs::StrainWatch {
            tension: self.tensile_strain,
            compression: self.compressive_strain.unwrap_or(f64::INFINITY),
        }
    }

    /// Whether the model has two layers of springs.
    pub fn two_layers(&self) -> bool {
        self.two_layers
    }

    /// Strain of spring `s` at the simulator's positions, (L - L0) / L0.
    fn strain(sim: &Simulator, s: usize) -> f64 {
        let m = &sim.model;
        let l = (sim.state.x[m.b[s] as usize] - sim.state.x[m.a[s] as usize]).norm();
        (l - m.rest_length[s]) / m.rest_length[s]
    }

    /// Reads the strains after a step and splits where the criterion says.
    pub fn apply(&mut self, sim: &mut Simulator) -> Result<ApplyReport, FractureError> {
        let t0 = std::time::Instant::now();
        let mut rep = ApplyReport::default();
        let coarse = self.params.mode == Mode::Coarse;
        let (te, ce) = (self.tensile_strain, self.compressive_strain);
        let mut over: Vec<(f64, u32)> = vec![];
        let mut best = f64::NEG_INFINITY;
        // Severity relative to the threshold, so tension and compression compare.
        let severity = |e: f64| {
            if e > te {
                Some(e / te)
            } else {
                ce.filter(|&c| e < -c).map(|c| -e / c)
            }
        };
        let watched = sim.strain_watch == Some(self.watch());
        if watched {
            // The spring stage listed them during its force evaluation.
            best = sim.watched_max_strain;
            for &(s, e) in &sim.over {
                if self.spent[s as usize] || (coarse && !self.can_initiate[s as usize]) {
                    continue;
                }
                if let Some(sev) = severity(e) {
                    over.push((sev, s));
                }
            }
        } else {
            for &s in &self.live {
                if coarse && !self.can_initiate[s as usize] {
                    continue;
                }
                let e = Self::strain(sim, s as usize);
                best = best.max(e);
                if let Some(sev) = severity(e) {
                    over.push((sev, s));
                }
            }
        }
        rep.max_strain = best;
        rep.over = over.len();
        self.stats.criterion_s += t0.elapsed().as_secs_f64();
        if over.is_empty() {
            return Ok(rep);
        }
        over.sort_unstable_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        let limit =
            if self.params.max_splits_per_step == 0 { usize::MAX } else { self.params.max_splits_per_step };
        let mut initiated = 0;
        for &(_, s) in &over {
            if initiated >= limit {
                break;
            }
            let su = s as usize;
            if self.spent[su] || (coarse && !self.can_initiate[su]) {
                continue;
            }
            let e = Self::strain(sim, su);
            let (a, b) = (sim.model.a[su], sim.model.b[su]);
            let (ta, tb) = (self.crack_tip[a as usize], self.crack_tip[b as usize]);
            let first_a = if ta != tb { ta } else { self.rng.random_bool(0.5) };
            let order = if first_a { [(a, b), (b, a)] } else { [(b, a), (a, b)] };
            self.spent[su] = true;
            let mut done = false;
            for (v, other) in order {
                let d = sim.state.x[other as usize] - sim.state.x[v as usize];
                let len = d.norm();
                if len.is_nan() || len <= 0.0 {
                    continue;
                }
                // Compression: the plane still separates the two ends.
                let normal = d / len;
                let t1 = std::time::Instant::now();
                let res = split::split_vertex(self, sim, v, normal);
                self.stats.split_s += t1.elapsed().as_secs_f64();
                if let Some(res) = res {
                    let l0 = sim.model.rest_length[su];
                    self.stats.released_energy += 0.5 * sim.model.k[su] * (e * l0).powi(2);
                    self.after_split(sim, s, v, &res, normal, e, false)?;
                    rep.splits += 1;
                    initiated += 1;
                    if self.params.mode == Mode::Large {
                        // Extensions count against the crack frequency limit
                        // (a crack, once started, is still finished).
                        let ext = self.extend(sim, s, &res, normal)?;
                        rep.splits += ext;
                        initiated += ext;
                    }
                    done = true;
                    break;
                }
            }
            if !done {
                self.stats.unsplittable += 1;
            }
        }
        self.live.retain(|&s| !self.spent[s as usize]);
        if rep.splits > 0 {
            // Elements moved to copied points (and re-meshing made new ones).
            sim.model.rebuild_terms(&self.partner);
            sim.topology_changed();
        }
        Ok(rep)
    }

    /// Bookkeeping after a split: event, stats, coarse flags, components,
    /// invariant check.
    #[allow(clippy::too_many_arguments)]
    fn after_split(
        &mut self,
        sim: &Simulator,
        spring: u32,
        v: u32,
        res: &split::SplitResult,
        normal: V3,
        strain: f64,
        extension: bool,
    ) -> Result<(), FractureError> {
        self.events.push(SplitEvent {
            time: sim.state.time,
            spring,
            vertex: v,
            new_vertex: res.new_vertex,
            normal: normal.into(),
            strain,
            extension,
        });
        self.stats.splits += 1;
        if extension {
            self.stats.extended += 1;
        } else {
            self.stats.initiated += 1;
        }
        if self.params.mode == Mode::Coarse {
            let ends = &res.crack_ends[..res.ends];
            for &p in &[v, res.new_vertex] {
                for &s in &self.point_springs[p as usize] {
                    self.can_initiate[s as usize] = false;
                }
            }
            for &w in &res.neighbours {
                if w == NONE || ends.contains(&w) {
                    continue;
                }
                for &s in &self.point_springs[w as usize] {
                    if sim.model.kind[s as usize] == SpringKind::Outer {
                        let (a, b) = (sim.model.a[s as usize], sim.model.b[s as usize]);
                        // Springs that lead to a crack end stay able to initiate.
                        if !(ends.contains(&a) || ends.contains(&b)) {
                            self.can_initiate[s as usize] = false;
                        }
                    }
                }
            }
        }
        if self.params.check_invariants {
            self.check(sim).map_err(|what| FractureError::Invariant { split: self.stats.splits, what })?;
        }
        Ok(())
    }

    /// Large-fragment mode: extends the crack from each of its ends along
    /// the (perturbed) splitting plane for `crack_extension` metres.
    fn extend(
        &mut self,
        sim: &mut Simulator,
        spring: u32,
        first: &split::SplitResult,
        normal: V3,
    ) -> Result<usize, FractureError> {
        let reach = if self.params.crack_extension > 0.0 {
            self.params.crack_extension
        } else {
            0.25 * self.diagonal
        };
        let mut splits = 0;
        for e in 0..first.ends {
            let mut w = first.crack_ends[e];
            let mut left = reach;
            // A crack cannot run longer than the mesh has vertices.
            let mut guard = sim.model.points;
            while left > 0.0 && guard > 0 && self.crack_tip[w as usize] {
                guard -= 1;
                let n = self.perturb(normal);
                let t1 = std::time::Instant::now();
                let res = split::split_vertex(self, sim, w, n);
                self.stats.split_s += t1.elapsed().as_secs_f64();
                let Some(res) = res else { break };
                self.after_split(sim, spring, w, &res, n, 0.0, true)?;
                splits += 1;
                // The crack advanced to the far end of the new crack edge.
                let Some(&next) = res.crack_ends[..res.ends].first() else { break };
                left -= (sim.state.x[next as usize] - sim.state.x[w as usize]).norm();
                w = next;
            }
        }
        Ok(splits)
    }

    /// `n` tilted by a random angle of at most `bumpiness` about a random
    /// axis perpendicular to it.
    fn perturb(&mut self, n: V3) -> V3 {
        let b = self.params.bumpiness;
        if b == 0.0 {
            return n;
        }
        let helper = if n.x.abs() < 0.9 { V3::x() } else { V3::y() };
        let u = n.cross(&helper).normalize();
        let w = n.cross(&u);
        let phi = self.rng.random::<f64>() * std::f64::consts::TAU;
        let ang = self.rng.random::<f64>() * b;
        let axis_dir = u * phi.cos() + w * phi.sin();
        (n * ang.cos() + axis_dir * ang.sin()).normalize()
    }

    /// Checks the invariants: triangles and incidence agree, every outer
    /// vertex's triangles form one edge-connected fan with each edge in at
    /// most two triangles, springs and incidence agree, the S/S' pairing is
    /// intact, masses positive. Returns what is wrong.
    pub fn check(&self, sim: &Simulator) -> Result<(), String> {
        let m = &sim.model;
        let np = m.points;
        if [self.partner.len(), self.outer_of.len(), self.vert_tris.len(), self.point_springs.len()]
            .iter()
            .any(|&l| l != np)
            || sim.state.x.len() != np
            || m.mass.len() != np
        {
            return Err("per-point arrays differ in length".into());
        }
        let mut count = vec![0usize; np];
        for (t, tri) in m.triangles.iter().enumerate() {
            if tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2] {
                return Err(format!("triangle {t} is degenerate: {tri:?}"));
            }
            for &v in tri {
                let v = v as usize;
                if v >= np || !m.surface[v] {
                    return Err(format!("triangle {t} uses point {v}, not an outer vertex"));
                }
                if !self.vert_tris[v].contains(&(t as u32)) {
                    return Err(format!("triangle {t} missing from the incidence of {v}"));
                }
                count[v] += 1;
            }
        }
        for v in 0..np {
            if m.surface[v] {
                if count[v] != self.vert_tris[v].len() {
                    return Err(format!(
                        "vertex {v}: incidence lists {} triangles, has {}",
                        self.vert_tris[v].len(),
                        count[v]
                    ));
                }
                if self.vert_tris[v].is_empty() {
                    return Err(format!("outer vertex {v} has no triangle"));
                }
                if !self.irregular[v]
                    && split::fans(&m.triangles, &self.vert_tris[v], v as u32).map(|f| f.len()) != Some(1)
                {
                    return Err(format!("vertex {v}: its triangles are not one manifold fan"));
                }
                if self.two_layers {
                    let p = self.partner[v];
                    if p == NONE || self.outer_of[p as usize] != v as u32 || m.surface[p as usize] {
                        return Err(format!("vertex {v}: broken S/S' pairing"));
                    }
                }
            } else if !self.two_layers || self.partner[self.outer_of[v] as usize] != v as u32 {
                return Err(format!("inner point {v} is not its outer vertex's partner"));
            }
            if !(m.mass[v] > 0.0 && m.mass[v].is_finite()) {
                return Err(format!("point {v} has mass {}", m.mass[v]));
            }
        }
        for s in 0..m.a.len() {
            let (a, b) = (m.a[s] as usize, m.b[s] as usize);
            if !self.point_springs[a].contains(&(s as u32)) || !self.point_springs[b].contains(&(s as u32)) {
                return Err(format!("spring {s} missing from its ends' incidence"));
            }
            if m.kind[s] == SpringKind::Outer && self.two_layers == (self.partner[a] == NONE) {
                return Err(format!("outer spring {s} at an inner point"));
            }
            if m.kind[s] == SpringKind::Outer {
                // An outer spring lies on an edge of a triangle it shares.
                let shared = self.vert_tris[a].iter().any(|&t| m.triangles[t as usize].contains(&(b as u32)));
                if !shared {
                    return Err(format!("outer spring {s} ({a}, {b}) is on no triangle edge"));
                }
            }
        }
        // Every edge of S has its outer spring.
        for (t, tri) in m.triangles.iter().enumerate() {
            for k in 0..3 {
                let (p, q) = (tri[k], tri[(k + 1) % 3]);
                let has = self.point_springs[p as usize].iter().any(|&s| {
                    let (a, b) = (m.a[s as usize], m.b[s as usize]);
                    m.kind[s as usize] == SpringKind::Outer && ((a == p && b == q) || (a == q && b == p))
                });
                if !has {
                    return Err(format!("edge ({p}, {q}) of triangle {t} has no outer spring"));
                }
            }
        }
        Ok(())
    }
}
