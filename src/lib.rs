//! `shatter`: breakable objects for ROS 2.
//!
//! The crate is a pipeline whose stages are modules, in data-flow order:
//!
//! 1. [`scene`]: URDF (or a bare mesh file) to placed, raw triangle meshes per link.
//! 2. [`mesh`]: raw meshes to clean, consistently oriented triangle meshes, with a report.
//! 3. later stages (thick shells, springs, fracture, fragments, rigid bodies, ROS, [`bag`]s)
//!    are siblings of these, each with one entry point; [`ros`] is the ROS 2 node
//!    (`shatter node`), the only module that knows ros2-client.
//!
//! [`geom`] holds the geometric kernel shared by the stages (exact predicates,
//! bounding-volume hierarchy); [`cache`] the on-disk shell cache (the only module
//! that reads or writes shell files); [`config`] the user-facing configuration and the
//! materials table; [`app`] the command implementations behind the `shatter`
//! binary. See `ARCHITECTURE.md` for the invariants.
//!
//! Units are SI throughout: metres, kilograms, seconds, newtons.
#![warn(missing_docs)]
// Index loops read better than iterator chains in geometric and numeric kernels.
#![allow(clippy::needless_range_loop)]

pub mod app;
pub mod bag;
pub mod cache;
pub mod config;
pub mod error;
pub mod fracture;
pub mod fragments;
pub mod geom;
pub mod mesh;
pub mod msgs;
pub mod pipeline;
pub mod render;
pub mod rigid;
pub mod ros;
pub mod scene;
pub mod script;
pub mod session;
pub mod shell;
pub mod springs;
pub mod world;

pub use error::{Error, Result};
