//! From a closed surface to what a rapier body needs: the principal frame of
//! its exact mass properties, and a collider chosen by size (oriented box for
//! debris, convex hull for most, V-HACD convex decomposition for large
//! concave pieces). Triangle meshes are never built here: they are only for
//! the fixed scene.

use nalgebra::{Isometry3, Matrix3, Rotation3, SymmetricEigen, Translation3, UnitQuaternion};
use rapier3d::{
    math::{Pose, Vector},
    parry::transformation::vhacd::VHACDParameters,
    prelude::SharedShape,
};

use super::{convert, ColliderKind, RigidParams};
use crate::{fragments::obb_pca, fragments::MassProperties, geom::V3, mesh::TriMesh};

/// A body ready to be inserted.
pub(crate) struct Prepared {
    /// Body frame: origin at the centre of mass, axes the principal axes of
    /// inertia (a proper rotation), world frame at preparation time.
    pub frame: Isometry3<f64>,
    /// Principal moments of inertia along the frame's axes, kg m^2.
    pub principal: V3,
    /// Mass, kg.
    pub mass: f64,
    /// Collider shape in the body frame, and its pose in that frame.
    pub shape: SharedShape,
    /// Pose of the shape in the body frame.
    pub shape_pose: Pose,
    /// Which shape.
    pub kind: ColliderKind,
    /// Longest extent of the PCA box, m.
    pub size: f64,
    /// Contact skin, m.
    pub skin: f64,
    /// Largest distance from the centre of mass to a vertex, m.
    pub reach: f64,
}

/// Principal frame of `solid`: (rotation with the principal axes as
/// columns, principal moments).
pub(crate) fn principal_axes(inertia: &Matrix3<f64>) -> (UnitQuaternion<f64>, V3) {
    let eigen = SymmetricEigen::new(*inertia);
    let mut axes = eigen.eigenvectors;
    let mut moments = eigen.eigenvalues;
    if axes.determinant() < 0.0 {
        axes.swap_columns(1, 2);
        moments.swap_rows(1, 2);
    }
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(axes));
    (q, moments.map(|m| m.max(0.0)))
}

/// Prepares a body of closed surface `surface` (world frame, m) with exact
/// mass properties `solid`.
pub(crate) fn prepare(surface: &TriMesh, solid: &MassProperties, params: &RigidParams) -> Prepared {
    let (q, principal) = principal_axes(&solid.inertia);
    let frame = Isometry3::from_parts(Translation3::from(solid.com.coords), q);
    let local: Vec<Vector> = surface
        .positions
        .iter()
        .map(|p| convert::vec(&q.inverse_transform_vector(&(p - solid.com))))
        .collect();
    let reach = local.iter().map(|v| v.length()).fold(0.0, f64::max);
    let obb = obb_pca(&surface.positions);
    let size = 2.0 * obb.half_extents.max();
    let thickness = 2.0 * obb.half_extents.min();
    let skin = (params.margin_fraction * thickness).min(params.max_margin).max(0.0);

    let boxed = || {
        // Flat boxes get a minimum half thickness so the shape has a volume.
        let floor = (1e-3 * size).max(1e-9);
        let h = obb.half_extents.map(|e| e.max(floor));
        let box_pose = frame.inverse()
            * Isometry3::from_parts(
                Translation3::from(obb.center.coords),
                UnitQuaternion::from_rotation_matrix(&obb.rotation),
            );
        (SharedShape::cuboid(h.x, h.y, h.z), convert::pose(&box_pose), ColliderKind::Box)
    };
    let (shape, shape_pose, kind) = if size < params.debris_size {
        boxed()
    } else if let Some(hull) = SharedShape::convex_hull(&local) {
        let mut chosen = (hull, Pose::IDENTITY, ColliderKind::Hull);
        if size > params.decomposition_size {
            let hull_volume = chosen.0.mass_properties(1.0).mass();
            let concavity = if hull_volume > 0.0 { 1.0 - solid.volume / hull_volume } else { 0.0 };
            if concavity > params.concavity {
                let vhacd = VHACDParameters {
                    resolution: params.vhacd_resolution,
                    max_convex_hulls: params.max_convex_parts,
                    ..VHACDParameters::default()
                };
                let decomposed =
                    SharedShape::convex_decomposition_with_params(&local, &surface.triangles, &vhacd);
                let parts = decomposed.as_compound().map_or(0, |c| c.shapes().len());
                if parts > 1 {
                    chosen = (decomposed, Pose::IDENTITY, ColliderKind::Decomposition { parts });
                }
            }
        }
        chosen
    } else {
        // Degenerate point set (flat or collinear): the box is the only solid shape.
        boxed()
    };
    Prepared { frame, principal, mass: solid.mass, shape, shape_pose, kind, size, skin, reach }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn principal_axes_diagonalise() {
        let r = Rotation3::from_euler_angles(0.4, -0.9, 2.0);
        let d = Matrix3::from_diagonal(&V3::new(3.0, 1.0, 2.0));
        let inertia = r.matrix() * d * r.matrix().transpose();
        let (q, m) = principal_axes(&inertia);
        let back = q.to_rotation_matrix().matrix()
            * Matrix3::from_diagonal(&m)
            * q.to_rotation_matrix().matrix().transpose();
        assert!((back - inertia).norm() < 1e-14 * inertia.norm());
        assert!((q.to_rotation_matrix().matrix().determinant() - 1.0).abs() < 1e-14);
    }
}
