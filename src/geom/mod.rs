//! Geometric kernel shared by the stages: axis-aligned boxes, a bounding-volume
//! hierarchy and a spatial-hash grid over boxes, a certified floating-point
//! plane filter, and exact (adaptive-precision) triangle predicates.
//!
//! Pure functions of their inputs: no I/O, no global state.

mod bvh;
mod ccd;
mod grid;
mod plane;
mod predicates;
#[cfg(test)]
pub(crate) mod testing;

pub use bvh::{Aabb, Bvh};
pub use ccd::triangles_toi;
pub use grid::{Grid, Stamps};
pub use plane::{certainly_apart, certainly_opposite_in_plane, orient2d_sign, Plane};
pub use predicates::{segment_triangle_intersect, triangle_pair_intersects, triangles_intersect, Shared};

/// A point or vector in metres, double precision.
pub type P3 = nalgebra::Point3<f64>;
/// A vector in metres (or unitless, for directions), double precision.
pub type V3 = nalgebra::Vector3<f64>;
