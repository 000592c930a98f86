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

/// Whether a fragment of surface `triangles` over `points` (m), volume
/// `volume` (m^3) and longest extent `size` (m) is concave enough, against
/// its convex hull `hull` (over the same points), for a decomposition:
/// - the hull overestimates the volume by more than [`RigidParams::concavity`];
/// - and the excess is at least one V-HACD voxel (`size / vhacd_resolution`)
///   deep: its volume over the area of the hull's lids (the hull's surface
///   less the fragment's triangles that lie on it). A concavity shallower
///   than a voxel the decomposition cannot resolve: a thin chip whose sides
///   are slightly twisted keeps its hull, the better collider and far
///   cheaper (a 30 cm chip of the cow took 10-15 ms of V-HACD for 6-10
///   parts).
pub(crate) fn resolvably_concave(
    points: &[Vector],
    triangles: &[[u32; 3]],
    hull: &SharedShape,
    volume: f64,
    size: f64,
    params: &RigidParams,
) -> bool {
    let hull_volume = hull.mass_properties(1.0).mass();
    if !(hull_volume > 0.0 && 1.0 - volume / hull_volume > params.concavity) {
        return false;
    }
    let Some(poly) = hull.as_convex_polyhedron() else {
        return true;
    };
    // The hull's faces (unit normal, offset), by the input points on them:
    // parry's hull vertices are copies of input points, found by their bits.
    let key = |v: &Vector| [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()];
    let index: std::collections::HashMap<_, usize> =
        points.iter().enumerate().map(|(i, v)| (key(v), i)).collect();
    let mut around: Vec<Vec<(Vector, f64)>> = vec![Vec::new(); points.len()];
    let mut hull_area = 0.0;
    for face in poly.faces() {
        let first = face.first_vertex_or_edge as usize;
        let ids = &poly.vertices_adj_to_face()[first..first + face.num_vertices_or_edges as usize];
        let corners: Vec<Vector> = ids.iter().map(|&k| poly.points()[k as usize]).collect();
        // The polygon's area, as a fan.
        hull_area += (1..corners.len() - 1)
            .map(|k| 0.5 * (corners[k] - corners[0]).cross(corners[k + 1] - corners[0]).length())
            .sum::<f64>();
        let plane = (face.normal, face.normal.dot(corners[0]));
        for c in &corners {
            if let Some(&i) = index.get(&key(c)) {
                around[i].push(plane);
            }
        }
    }
    let tol = 1e-9 * size;
    let on_hull: f64 = triangles
        .iter()
        .filter_map(|t| {
            let [a, b, c] = t.map(|k| points[k as usize]);
            let n = (b - a).cross(c - a);
            let area = 0.5 * n.length();
            let n = n.try_normalize()?;
            let on = around[t[0] as usize].iter().any(|&(m, d)| {
                m.dot(n) > 1.0 - 1e-9 && [a, b, c].iter().all(|p| (m.dot(*p) - d).abs() <= tol)
            });
            on.then_some(area)
        })
        .sum();
    let lids = hull_area - on_hull;
    lids > 0.0 && (hull_volume - volume) / lids >= size / f64::from(params.vhacd_resolution)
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
        if size > params.decomposition_size
            && resolvably_concave(&local, &surface.triangles, &chosen.0, solid.volume, size, params)
        {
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

    /// The cow's chip (tests/data/cow-chip.obj): concave by volume (its hull
    /// 41% larger), but in a layer thinner than a voxel at the default
    /// resolution; at a resolution 16 times finer the layer is resolvable.
    #[test]
    fn thin_excess_is_not_resolvably_concave() {
        let text = include_str!("../../tests/data/cow-chip.obj");
        let chip = crate::mesh::parse(
            std::path::Path::new("cow-chip.obj"),
            text.as_bytes(),
            crate::mesh::MeshFormat::Obj,
            |_| Err(std::io::Error::other("none")),
        )
        .unwrap();
        let solid = crate::fragments::of_closed_surface(&chip.positions, &chip.triangles, 2300.0).unwrap();
        let points: Vec<Vector> = chip.positions.iter().map(convert::point).collect();
        let hull = SharedShape::convex_hull(&points).unwrap();
        let by_volume = 1.0 - solid.volume / hull.mass_properties(1.0).mass();
        assert!(by_volume > 0.4, "{by_volume}");
        let size = 2.0 * obb_pca(&chip.positions).half_extents.max();
        let params = RigidParams::default();
        assert!(!resolvably_concave(&points, &chip.triangles, &hull, solid.volume, size, &params));
        let fine = RigidParams { vhacd_resolution: 16 * params.vhacd_resolution, ..params.clone() };
        assert!(resolvably_concave(&points, &chip.triangles, &hull, solid.volume, size, &fine));
        // Not concave by volume: never.
        let loose = RigidParams { concavity: 0.5, ..fine };
        assert!(!resolvably_concave(&points, &chip.triangles, &hull, solid.volume, size, &loose));
    }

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
