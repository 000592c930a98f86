//! Spring stage (paper, section 4.1): a thick shell and a material in, a
//! mass-spring model that deforms under loads out, with the strains the
//! fracture stage reads. Pure: no I/O.
//!
//! Entry points: [`build`] makes the immutable [`SpringModel`] (MuJoCo's
//! model/data split: the model never changes during a run), and a
//! [`Simulator`] holds the mutable [`State`] and advances it with
//! [`Simulator::step`]. The mapping from material to masses, stiffness and
//! damping is documented in [`model`]; the integrators in [`sim`]; the
//! optional area- and volume-preserving terms (Teschner 2004) in [`terms`].

pub mod model;
mod pass;
pub mod region;
pub mod sim;
pub mod terms;

pub use model::{
    build, choose_layers, LayerChoice, Layers, MassScaling, SpringError, SpringKind, SpringModel,
    SpringParams,
};
pub use region::{Region, RegionParams, Seed};
pub use sim::{
    Ground, Impulse, Integrator, Loads, Obstacle, PhaseTimes, Simulator, State, StepReport, StrainWatch,
};
pub use terms::{TermParams, Terms};
