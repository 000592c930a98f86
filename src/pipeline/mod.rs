//! One breakable object through the core stages, step by step.
//!
//! [`Breakable::new`] runs the preparation stages once (resolution
//! preprocessing, thick shell, spring model, fracture state) and
//! [`Breakable::advance`] is the simulation step: a short list of named,
//! timed stage calls per substep (springs, then fracture), with non-finite
//! state caught by the spring stage (reset to the last finite state and
//! reported as an error, never propagated). [`thick_shell`] is the
//! preparation's first half on its own (resolution preprocessing, then the
//! shell), asked of a [`ShellStore`] first ([`Breakable::with_store`]):
//! the on-disk cache (`cache::DiskStore`, which `app` and `ros` pass in) or
//! [`NoStore`]. Pure: no I/O of its own; the store is the caller's.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::{
    config::{Behaviour, Material},
    fracture::{Fracture, FractureParams},
    fragments::{self, Fragment, Placement},
    geom::P3,
    mesh::{regularize, TriMesh},
    shell::{self, Shell, ShellParams},
    springs::{self, Layers, Loads, Simulator, SpringParams},
    Error,
};

/// Edge-length target of the preprocessing that lets flat regions crack
/// (paper 4.2.1, its reference [8]): edges longer than it are split, and
/// edges shorter than 0.3 times it collapsed where the shape allows
/// ([`crate::mesh::regularize`]).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Resolution {
    /// As `Edges(AUTO_EDGES)`: about 40 edges across the object's diagonal,
    /// never much finer than the shell is thick.
    #[default]
    Auto,
    /// max(diagonal / n, 2 * thickness), m: about n edges across the
    /// object's bounding-box diagonal (`shatter bench resolution` measures
    /// what n costs and what it changes).
    Edges(f64),
    /// No edge longer than this, m.
    MaxEdge(f64),
    /// Keep the input tessellation.
    Input,
}

/// Edges across the diagonal of [`Resolution::Auto`], unitless.
pub const AUTO_EDGES: f64 = 40.0;

impl Resolution {
    /// The edge-length target of an object of bounding-box diagonal
    /// `diagonal` and shell thickness `thickness` (m), m; None: keep the
    /// input. A non-positive or non-finite length or count is an error.
    pub fn target(self, diagonal: f64, thickness: f64) -> Result<Option<f64>, Error> {
        let bad = |what: String| Err(Error::Shell(shell::ShellError::Params(what)));
        match self {
            Resolution::Auto => Ok(Some(auto_resolution(diagonal, thickness, AUTO_EDGES))),
            Resolution::Edges(n) if n > 0.0 && n.is_finite() => {
                Ok(Some(auto_resolution(diagonal, thickness, n)))
            }
            Resolution::Edges(n) => {
                bad(format!("resolution edges across the object must be positive, got {n}"))
            }
            Resolution::MaxEdge(l) if l > 0.0 && l.is_finite() => Ok(Some(l)),
            Resolution::MaxEdge(l) => bad(format!("resolution edge length must be positive, got {l} m")),
            Resolution::Input => Ok(None),
        }
    }
}

pub use crate::mesh::auto_resolution;

/// Active region of the spring stage (see [`crate::springs::region`]): only
/// the points near an impact are integrated, the rest is held rigid.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActiveRegion {
    /// Margin in metres, added to `margin_edges` median edge lengths, m.
    pub margin: f64,
    /// Margin in median outer rest-edge lengths of the object, unitless.
    pub margin_edges: f64,
    /// Wave-speed estimate, m/s; None: sqrt(E / rho) of the material.
    pub wave_speed: Option<f64>,
    /// Strain of a border spring, as a fraction of the material's tensile
    /// failure strain, beyond which its held end becomes active, unitless.
    pub grow_fraction: f64,
    /// The held part recoils rigidly (translation) from the border springs'
    /// reactions, keeping linear momentum; false: held points are anchored.
    pub recoil: bool,
}

impl Default for ActiveRegion {
    fn default() -> Self {
        ActiveRegion { margin: 0.0, margin_edges: 6.0, wave_speed: None, grow_fraction: 1e-3, recoil: true }
    }
}

/// Everything that sets up one object's simulation (config struct, not a
/// list of flags).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Setup {
    /// Resolution preprocessing.
    pub resolution: Resolution,
    /// Thick-shell parameters (thickness in m unless relative).
    pub shell: ShellParams,
    /// Spring-model parameters (their `layers` is ignored: see `layers`).
    pub springs: SpringParams,
    /// Override of the layer choice; None: [`springs::choose_layers`]
    /// (two for ductile materials; for brittle ones, one only on surfaces
    /// curved in two directions).
    pub layers: Option<Layers>,
    /// Fracture parameters.
    pub fracture: FractureParams,
    /// Safety factor on the symplectic stability limit, unitless (< 1).
    pub stability_fraction: f64,
    /// Active region of the spring stage; None: the whole object is
    /// simulated.
    pub active_region: Option<ActiveRegion>,
}

impl Default for Setup {
    fn default() -> Self {
        Setup {
            resolution: Resolution::Auto,
            shell: ShellParams::default(),
            springs: SpringParams::default(),
            layers: None,
            fracture: FractureParams::default(),
            stability_fraction: 0.9,
            active_region: None,
        }
    }
}

/// Seconds spent per stage, accumulated.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StageTimes {
    /// Resolution preprocessing (subdivision), s.
    pub preprocess_s: f64,
    /// Thick shell, s.
    pub shell_s: f64,
    /// Spring model construction, s.
    pub springs_build_s: f64,
    /// Spring dynamics (all substeps), s.
    pub springs_s: f64,
    /// Fracture (criterion, splits, components), s.
    pub fracture_s: f64,
    /// Fragment extraction, s.
    pub fragments_s: f64,
    /// Thick shells taken from a [`ShellStore`] instead of built (their
    /// `preprocess_s` is 0 and `shell_s` the lookup's), count.
    pub cached_shells: u32,
}

impl StageTimes {
    /// These times minus `earlier` (the same clock read before), s.
    pub fn since(&self, earlier: &StageTimes) -> StageTimes {
        StageTimes {
            preprocess_s: self.preprocess_s - earlier.preprocess_s,
            shell_s: self.shell_s - earlier.shell_s,
            springs_build_s: self.springs_build_s - earlier.springs_build_s,
            springs_s: self.springs_s - earlier.springs_s,
            fracture_s: self.fracture_s - earlier.fracture_s,
            fragments_s: self.fragments_s - earlier.fragments_s,
            cached_shells: self.cached_shells.saturating_sub(earlier.cached_shells),
        }
    }

    /// Adds `o`'s times (s) and counts to these, stage by stage.
    pub fn add(&mut self, o: &StageTimes) {
        self.preprocess_s += o.preprocess_s;
        self.shell_s += o.shell_s;
        self.springs_build_s += o.springs_build_s;
        self.springs_s += o.springs_s;
        self.fracture_s += o.fracture_s;
        self.fragments_s += o.fragments_s;
        self.cached_shells += o.cached_shells;
    }
}

/// What a [`ShellStore`] is asked for: the thick shell of `mesh` (clean,
/// oriented, m) after the resolution preprocessing `resolution`, built with
/// `params` (thickness in m, or relative to the bounding-box diagonal).
/// These three decide the result bit for bit.
#[derive(Debug, Clone, Copy)]
pub struct ShellQuery<'a> {
    /// The input mesh, before preprocessing, m.
    pub mesh: &'a TriMesh,
    /// The resolution preprocessing.
    pub resolution: Resolution,
    /// The shell parameters.
    pub params: &'a ShellParams,
}

/// Where thick shells are kept between runs: [`thick_shell`] asks `get`
/// before it builds, and gives every shell it built to `put`. A store
/// handles its own failures: a lookup that fails is a miss, a write that
/// fails is dropped (with a warning), never an error of the run.
pub trait ShellStore: Send + Sync {
    /// The shell of `query` as built before, exactly (its `outer` is the
    /// preprocessed mesh, m), or None.
    fn get(&self, query: &ShellQuery<'_>) -> Option<Shell>;
    /// Keeps `shell`, just built for `query`.
    fn put(&self, query: &ShellQuery<'_>, shell: &Shell);
}

/// A [`ShellStore`] that keeps nothing: every shell is built.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoStore;

impl ShellStore for NoStore {
    fn get(&self, _: &ShellQuery<'_>) -> Option<Shell> {
        None
    }

    fn put(&self, _: &ShellQuery<'_>, _: &Shell) {}
}

/// A thick shell from [`thick_shell`] and what it cost.
#[derive(Debug, Clone)]
pub struct ThickShell {
    /// The shell of the preprocessed mesh (`shell.outer`, m).
    pub shell: Shell,
    /// Resolution preprocessing, s (0 when cached).
    pub preprocess_s: f64,
    /// Building the shell, or looking it up when cached, s.
    pub shell_s: f64,
    /// Taken from the store (no preprocessing, no shell work).
    pub cached: bool,
}

/// The mesh `mesh` (m) after the resolution preprocessing `resolution`
/// for a shell with `params`: no edge longer than the target, and none
/// much shorter (the stable step follows the shortest edge; see
/// [`crate::mesh::regularize()`]).
pub fn preprocess(mesh: &TriMesh, resolution: Resolution, params: &ShellParams) -> Result<TriMesh, Error> {
    let diag = mesh.aabb().diagonal();
    let thickness = if params.relative { params.thickness * diag } else { params.thickness };
    let target = resolution.target(diag, thickness)?;
    Ok(match target {
        Some(l) => regularize(mesh, 0.75 * l, 5),
        None => mesh.clone(),
    })
}

/// The thick shell of `mesh` (clean, oriented, m) after the resolution
/// preprocessing `resolution`, with `params`: from `store` if it has it,
/// else preprocessed and built (and given to `store`). Either way the
/// shell is the same, bit for bit; `stats.cached` tells which.
pub fn thick_shell(
    mesh: &TriMesh,
    resolution: Resolution,
    params: &ShellParams,
    store: &dyn ShellStore,
) -> Result<ThickShell, Error> {
    // Only shells that were built are stored: bad parameters never hit.
    let query = ShellQuery { mesh, resolution, params };
    let t0 = Instant::now();
    if let Some(mut shell) = store.get(&query) {
        shell.stats.cached = true;
        return Ok(ThickShell {
            shell,
            preprocess_s: 0.0,
            shell_s: t0.elapsed().as_secs_f64(),
            cached: true,
        });
    }
    let t0 = Instant::now();
    let fine = preprocess(mesh, resolution, params)?;
    let preprocess_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let shell = shell::build(&fine, params)?;
    let shell_s = t1.elapsed().as_secs_f64();
    store.put(&query, &shell);
    Ok(ThickShell { shell, preprocess_s, shell_s, cached: false })
}

/// What one [`Breakable::advance`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct AdvanceReport {
    /// Substeps taken (each a spring step and a fracture pass).
    pub substeps: u32,
    /// Vertex splits.
    pub splits: usize,
    /// Largest outer-spring strain seen, unitless.
    pub max_strain: f64,
    /// [`Breakable::advance_until_quiet`]: when it stopped early (s after
    /// its start); None: it ran its whole time.
    pub quiet_at: Option<f64>,
    /// [`Breakable::advance_until_quiet`]: it stopped because its interrupt
    /// flag was raised (the state is then partway through the window).
    pub interrupted: bool,
}

/// One breakable object: its shell, spring simulation and fracture state.
#[derive(Debug, Clone)]
pub struct Breakable {
    /// The material.
    pub material: Material,
    /// The thick shell (of the preprocessed mesh).
    pub shell: Shell,
    /// Spring dynamics.
    pub sim: Simulator,
    /// Fracture state.
    pub fracture: Fracture,
    /// The layer count used.
    pub layers: Layers,
    /// Why (curvature measure and reason).
    pub layer_choice: springs::LayerChoice,
    /// Safety factor on the stability limit.
    pub stability_fraction: f64,
    /// Time per stage.
    pub times: StageTimes,
    /// Substeps taken so far.
    pub substeps: u64,
}

/// The spring stage's region parameters for `region` on `model` (m, m/s)
/// in `material` with tensile failure strain `failure_strain`.
pub fn region_params(
    region: &ActiveRegion,
    model: &springs::SpringModel,
    material: &Material,
    failure_strain: f64,
) -> Result<springs::RegionParams, Error> {
    let mut lengths: Vec<f64> = (0..model.outer_springs).map(|s| model.rest_length[s]).collect();
    lengths.sort_unstable_by(f64::total_cmp);
    let median = lengths.get(lengths.len() / 2).copied().unwrap_or(0.0);
    let bad = |what: String| Error::Springs(springs::SpringError::Input(what));
    if !(region.margin_edges.is_finite() && region.margin_edges >= 0.0) {
        return Err(bad(format!("active region margin must be >= 0 edges, got {}", region.margin_edges)));
    }
    if !(region.grow_fraction.is_finite() && region.grow_fraction >= 0.0) {
        return Err(bad(format!("active region growth fraction must be >= 0, got {}", region.grow_fraction)));
    }
    Ok(springs::RegionParams {
        margin: region.margin + region.margin_edges * median,
        wave_speed: region.wave_speed.unwrap_or((material.youngs_modulus / material.density).sqrt()),
        grow_strain: region.grow_fraction * failure_strain,
        recoil: region.recoil,
    })
}

impl Breakable {
    /// Prepares `mesh` (clean, oriented, m) in `material`, building its
    /// thick shell (no store).
    pub fn new(mesh: &TriMesh, material: &Material, setup: &Setup) -> Result<Breakable, Error> {
        Self::with_store(mesh, material, setup, &NoStore)
    }

    /// As [`Breakable::new`], with the thick shell from `store` when it has
    /// it ([`thick_shell`]); the result is the same bit for bit.
    pub fn with_store(
        mesh: &TriMesh,
        material: &Material,
        setup: &Setup,
        store: &dyn ShellStore,
    ) -> Result<Breakable, Error> {
        let thick = thick_shell(mesh, setup.resolution, &setup.shell, store)?;
        let mut times = StageTimes {
            preprocess_s: thick.preprocess_s,
            shell_s: thick.shell_s,
            cached_shells: thick.cached as u32,
            ..Default::default()
        };
        let shell = thick.shell;
        let t2 = Instant::now();
        let layer_choice = match setup.layers {
            Some(layers) => springs::LayerChoice {
                layers,
                curved_fraction: f64::NAN,
                reason: "set by the configuration".into(),
            },
            None => springs::choose_layers(&shell, material.behaviour == Behaviour::Brittle),
        };
        let layers = layer_choice.layers;
        let params = SpringParams { layers, ..setup.springs.clone() };
        let model = springs::build(&shell, material, &params)?;
        let mut sim = Simulator::new(model, springs::Integrator::SymplecticEuler);
        sim.track_strain = false;
        let fracture = Fracture::new(&sim, &shell, material, &setup.fracture)?;
        sim.strain_watch = Some(fracture.watch());
        // One substep per call: a checkpoint every 32 substeps (a state copy
        // per substep would cost about a tenth of the step).
        sim.checkpoint_every = 32;
        if let Some(ar) = &setup.active_region {
            sim.enable_region(region_params(ar, &sim.model, material, fracture.tensile_strain)?)?;
        }
        times.springs_build_s = t2.elapsed().as_secs_f64();
        if !(setup.stability_fraction > 0.0 && setup.stability_fraction <= 1.0) {
            return Err(Error::Springs(springs::SpringError::Input(format!(
                "stability fraction must be in (0, 1], got {}",
                setup.stability_fraction
            ))));
        }
        Ok(Breakable {
            material: material.clone(),
            shell,
            sim,
            fracture,
            layers,
            layer_choice,
            stability_fraction: setup.stability_fraction,
            times,
            substeps: 0,
        })
    }

    /// The vertex of S nearest to `p` (m) in the current state, m.
    pub fn nearest_surface_point(&self, p: P3) -> P3 {
        let x = &self.sim.state.x;
        (0..self.sim.model.points)
            .filter(|&i| self.sim.model.surface[i])
            .map(|i| x[i])
            .min_by(|a, b| (a - p).norm().total_cmp(&(b - p).norm()))
            .unwrap_or(p)
    }

    /// The largest substep the stability limit allows now, s.
    pub fn max_substep(&mut self) -> f64 {
        self.stability_fraction * self.sim.critical_dt()
    }

    /// Advances by `dt` seconds under `loads`: substeps below the stability
    /// limit (which splits can lower), each the spring stage then the
    /// fracture stage.
    pub fn advance(&mut self, dt: f64, loads: &Loads) -> Result<AdvanceReport, Error> {
        let mut rep = AdvanceReport { max_strain: f64::NEG_INFINITY, ..Default::default() };
        let end = self.sim.state.time + dt;
        while self.sim.state.time < end {
            let left = end - self.sim.state.time;
            // Avoid a sliver substep at the end.
            let hmax = self.max_substep();
            let h = if left <= hmax * 1.000001 { left } else { hmax.min(left / (left / hmax).ceil()) };
            if h.is_nan() || h <= 0.0 || h < 1e-15 * end.abs().max(1.0) {
                break;
            }
            let t0 = Instant::now();
            self.sim.step(h, loads)?;
            let t1 = Instant::now();
            let f = self.fracture.apply(&mut self.sim)?;
            let t2 = Instant::now();
            self.times.springs_s += (t1 - t0).as_secs_f64();
            self.times.fracture_s += (t2 - t1).as_secs_f64();
            rep.substeps += 1;
            rep.splits += f.splits;
            rep.max_strain = rep.max_strain.max(f.max_strain);
            self.substeps += 1;
        }
        Ok(rep)
    }

    /// Like [`Breakable::advance`] for at most `max` seconds, but stops
    /// early once nothing breaks any more: at the first substep boundary at
    /// least `quiet.0` seconds after `load_end` (simulated time, s: when
    /// the last load stops) with at most `quiet.1` fracture passes that
    /// split in the last `quiet.0` seconds (0: none since the last split).
    /// Cracks that have stopped for several elastic wave transits of the
    /// object do not start again by themselves; the rest of the window
    /// would only ring down. Also stops, before any substep, once
    /// `interrupt` is raised (reported as `interrupted`).
    pub fn advance_until_quiet(
        &mut self,
        max: f64,
        load_end: f64,
        quiet: (f64, usize),
        loads: &Loads,
        interrupt: Option<&std::sync::atomic::AtomicBool>,
    ) -> Result<AdvanceReport, Error> {
        let (quiet, allowed) = quiet;
        let mut rep = AdvanceReport { max_strain: f64::NEG_INFINITY, ..Default::default() };
        let start = self.sim.state.time;
        let end = start + max;
        // Times of the passes that split, within the last `quiet` s.
        let mut recent: std::collections::VecDeque<f64> = Default::default();
        // Splits per elastic transit (quiet / 5), for the debug log: at
        // most TIMELINE_BINS bins over the window.
        const TIMELINE_BINS: usize = 200;
        let transit = if quiet.is_finite() && quiet > 0.0 { quiet / 5.0 } else { max / 20.0 };
        let bin = transit.max(max / TIMELINE_BINS as f64);
        let mut timeline: Vec<usize> = vec![];
        while self.sim.state.time < end {
            let t = self.sim.state.time;
            while recent.front().is_some_and(|&s| s + quiet <= t) {
                recent.pop_front();
            }
            if quiet.is_finite() && t >= load_end.max(start) + quiet && recent.len() <= allowed {
                rep.quiet_at = Some(t - start);
                break;
            }
            if interrupt.is_some_and(|f| f.load(std::sync::atomic::Ordering::Relaxed)) {
                rep.interrupted = true;
                break;
            }
            // Up to the next possible stop, so a quiet window ends on time.
            let h = self.max_substep().min(end - t);
            let r = self.advance(h, loads)?;
            if r.splits > 0 {
                let last_split = self.sim.state.time;
                recent.push_back(last_split);
                let k = (((last_split - start) / bin) as usize).min(TIMELINE_BINS);
                if timeline.len() <= k {
                    timeline.resize(k + 1, 0);
                }
                timeline[k] += r.splits;
            }
            rep.substeps += r.substeps;
            rep.splits += r.splits;
            rep.max_strain = rep.max_strain.max(r.max_strain);
        }
        tracing::debug!(
            "spring window {:.3} ms, {} substeps, {} splits; splits per {:.1} us: {:?}",
            (self.sim.state.time - start) * 1e3,
            rep.substeps,
            rep.splits,
            bin * 1e6,
            timeline
        );
        Ok(rep)
    }

    /// The fragments now (brittle: rigidly placed rest shapes; ductile: the
    /// deformed shell).
    pub fn fragments(&mut self) -> Vec<Fragment> {
        let t0 = Instant::now();
        let placement = match self.material.behaviour {
            Behaviour::Brittle => Placement::Rigid,
            Behaviour::Ductile => Placement::Deformed,
        };
        let f = fragments::extract(&self.fracture, &self.sim, self.material.density, placement);
        self.times.fragments_s += t0.elapsed().as_secs_f64();
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resolution_targets_follow_the_edge_count_and_the_thickness_floor() {
        // 1 m diagonal, 5 mm shell: the floor is 10 mm.
        assert_eq!(Resolution::Auto.target(1.0, 0.005).unwrap(), Some(1.0 / AUTO_EDGES));
        assert_eq!(
            Resolution::Edges(40.0).target(1.0, 0.005).unwrap(),
            Resolution::Auto.target(1.0, 0.005).unwrap()
        );
        assert_eq!(Resolution::Edges(20.0).target(1.0, 0.005).unwrap(), Some(0.05));
        assert_eq!(Resolution::Edges(200.0).target(1.0, 0.005).unwrap(), Some(0.01));
        assert_eq!(Resolution::MaxEdge(0.02).target(1.0, 0.005).unwrap(), Some(0.02));
        assert_eq!(Resolution::Input.target(1.0, 0.005).unwrap(), None);
        for bad in [Resolution::Edges(0.0), Resolution::Edges(f64::NAN), Resolution::MaxEdge(-1.0)] {
            let e = bad.target(1.0, 0.005).unwrap_err().to_string();
            assert!(e.contains("must be positive") && !e.contains('\n'), "{e}");
        }
        // The config spelling.
        let r: Resolution = serde_yaml_ng::from_str("!edges 25").unwrap();
        assert_eq!(r, Resolution::Edges(25.0));
    }
}
