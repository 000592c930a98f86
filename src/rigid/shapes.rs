//! From a closed surface to what a rapier body needs: the principal frame of
//! its exact mass properties, and a collider chosen by size (oriented box for
//! debris, convex hull for most, a convex decomposition for large concave
//! pieces: of their shell elements (`parts.rs`), else V-HACD). Triangle meshes are never built here: they are only for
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

/// The convex decomposition of a body that broke, kept for the fragment
/// that carries nearly all of its mass (its remainder): V-HACD of a large
/// remainder costs about as much as of the whole object (the cow's body:
/// 105 ms), while the object's own decomposition differs from it only
/// where the chips left (their volume, a few per cent at most).
#[derive(Clone)]
pub(crate) struct Inherited {
    /// The decomposition, in the frame below.
    pub shape: SharedShape,
    /// Placement of the shape in the world frame at the hit, which is the
    /// frame of the fragments' rest shape, m.
    pub placement: Isometry3<f64>,
    /// Its kind (a decomposition and its parts).
    pub kind: ColliderKind,
    /// The broken body's mass, kg.
    pub mass: f64,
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
/// - and the hull stands off the fragment by more than
///   [`RigidParams::concavity_depth`] x `size` somewhere: the largest
///   distance from the centre of one of the hull's 32 largest faces to the
///   nearest point of the fragment's surface. A chip whose sides are
///   slightly twisted (its hull at most 5 mm off a 44 cm sliver) keeps its
///   hull, the better collider and far cheaper than V-HACD (9-15 ms for
///   4-10 parts); a notched piece or an L does not.
pub(crate) fn resolvably_concave(
    points: &[Vector],
    triangles: &[[u32; 3]],
    hull: &SharedShape,
    volume: f64,
    size: f64,
    params: &RigidParams,
) -> bool {
    let deep = params.concavity_depth * size;
    let hull_volume = hull.mass_properties(1.0).mass();
    if !(hull_volume > 0.0 && 1.0 - volume / hull_volume > params.concavity) {
        return false;
    }
    let Some(poly) = hull.as_convex_polyhedron() else {
        return true;
    };
    // A dent under a hull face is at most about the face's size from the
    // face's own corners (which are points of the fragment), so the deepest
    // ones are under the largest faces: the 32 largest are measured.
    let mut faces: Vec<(f64, Vector)> = hull_faces(poly).into_iter().map(|(area, c, _)| (area, c)).collect();
    faces.sort_by(|a, b| b.0.total_cmp(&a.0));
    faces.iter().take(32).any(|&(_, centre)| farther_than(points, triangles, centre, deep))
}

/// The faces of `poly`: area (m^2), centre (the mean of its corners, m)
/// and corners.
fn hull_faces(poly: &rapier3d::parry::shape::ConvexPolyhedron) -> Vec<(f64, Vector, Vec<Vector>)> {
    poly.faces()
        .iter()
        .map(|face| {
            let first = face.first_vertex_or_edge as usize;
            let ids = &poly.vertices_adj_to_face()[first..first + face.num_vertices_or_edges as usize];
            let c: Vec<Vector> = ids.iter().map(|&k| poly.points()[k as usize]).collect();
            let area: f64 =
                (1..c.len() - 1).map(|k| 0.5 * (c[k] - c[0]).cross(c[k + 1] - c[0]).length()).sum();
            (area, c.iter().sum::<Vector>() / c.len() as f64, c)
        })
        .collect()
}

/// A stricter, purely geometric form of [`resolvably_concave`]'s depth
/// rule, for the groups of [`super::parts::shell_parts`]: whether `far`
/// (farther than `deep`, m, from the group) holds somewhere on the faces of
/// `hull` (m), probing the centre of every face that reaches farther than
/// `deep` from its centre, largest first, and points halfway from the
/// centre to each corner of the faces that reach more than twice as far.
/// No volume test: a notch in a large plate adds little volume to its hull,
/// and a group of a thin plate bridges it with narrow side faces, never
/// among the largest.
pub(crate) fn stands_off(hull: &SharedShape, deep: f64, far: impl Fn(Vector) -> bool) -> bool {
    let Some(poly) = hull.as_convex_polyhedron() else {
        return false;
    };
    let mut faces = hull_faces(poly);
    faces.sort_by(|a, b| b.0.total_cmp(&a.0));
    faces.iter().any(|(_, centre, corners)| {
        let reach = corners.iter().map(|c| (c - centre).length()).fold(0.0, f64::max);
        reach > deep
            && (far(*centre) || (reach > 2.0 * deep && corners.iter().any(|c| far((*centre + *c) * 0.5))))
    })
}

/// Whether `p` is farther than `d` (m) from every triangle of `triangles`
/// over `points` (stops at the first one within `d`).
fn farther_than(points: &[Vector], triangles: &[[u32; 3]], p: Vector, d: f64) -> bool {
    use rapier3d::parry::{query::PointQuery, shape::Triangle};
    triangles.iter().all(|t| {
        Triangle::new(points[t[0] as usize], points[t[1] as usize], points[t[2] as usize])
            .distance_to_local_point(p, true)
            > d
    })
}

/// Prepares a body of closed surface `surface` (world frame, m) with exact
/// mass properties `solid`; a concave one made of shell elements
/// `elements` (prisms, indices into `surface.positions`) gets
/// [`super::parts::shell_parts`] instead of V-HACD. With `inherited` (a broken body's
/// decomposition, and the fragment's rigid transform from its rest shape to
/// `surface`), the collider is that decomposition, so moved, instead of one
/// chosen for `surface`.
pub(crate) fn prepare(
    surface: &TriMesh,
    elements: Option<&[[u32; 6]]>,
    solid: &MassProperties,
    params: &RigidParams,
    inherited: Option<(&Inherited, &Isometry3<f64>)>,
) -> Prepared {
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
    let (shape, shape_pose, kind) = if let Some((parent, rest_to_now)) = inherited {
        let pose = frame.inverse() * rest_to_now * parent.placement;
        (parent.shape.clone(), convert::pose(&pose), parent.kind)
    } else if size < params.debris_size {
        boxed()
    } else if let Some(hull) = SharedShape::convex_hull(&local) {
        let mut chosen = (hull, Pose::IDENTITY, ColliderKind::Hull);
        if size > params.decomposition_size
            && resolvably_concave(&local, &surface.triangles, &chosen.0, solid.volume, size, params)
        {
            let parts = elements.and_then(|e| super::parts::shell_parts(&local, e, size, params));
            if let Some((shape, parts)) = parts.filter(|p| p.1 > 1) {
                return Prepared {
                    frame,
                    principal,
                    mass: solid.mass,
                    shape,
                    shape_pose: Pose::IDENTITY,
                    kind: ColliderKind::ShellParts { parts },
                    size,
                    skin,
                    reach,
                };
            }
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

/// An L prism for tests: arms 5 cm wide, one 15 cm and one `long` x 5 cm
/// long along x, 2 cm thick, from z = `z` up (m).
#[cfg(test)]
pub(crate) fn l_prism(long: f64, z: f64) -> TriMesh {
    let poly = [(0.0, 0.0), (long, 0.0), (long, 1.0), (1.0, 1.0), (1.0, 3.0), (0.0, 3.0)];
    let mut l = TriMesh::default();
    for dz in [0.0, 0.02] {
        l.positions.extend(poly.iter().map(|&(x, y)| crate::geom::P3::new(0.05 * x, 0.05 * y, z + dz)));
    }
    for k in 1..5 {
        l.triangles.push([0, k + 1, k]);
        l.triangles.push([6, 6 + k, 7 + k]);
    }
    for i in 0..6 {
        let j = (i + 1) % 6;
        l.triangles.push([i, j, 6 + j]);
        l.triangles.push([i, 6 + j, 6 + i]);
    }
    l
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The cow's chip (tests/data/cow-chip.obj): concave by volume (its hull
    /// 41% larger), but the hull stands at most 5.3 mm (1.2% of its 44 cm)
    /// off its twisted sides; an L stands 2.5 cm off its notch.
    #[test]
    fn shallow_dents_are_not_concave() {
        let text = include_str!("../../tests/data/cow-chip.obj");
        let chip = crate::mesh::parse(
            std::path::Path::new("cow-chip.obj"),
            text.as_bytes(),
            crate::mesh::MeshFormat::Obj,
            |_| Err(std::io::Error::other("none")),
        )
        .unwrap();
        let check = |mesh: &TriMesh, params: &RigidParams| {
            let solid =
                crate::fragments::of_closed_surface(&mesh.positions, &mesh.triangles, 2300.0).unwrap();
            let points: Vec<Vector> = mesh.positions.iter().map(convert::point).collect();
            let hull = SharedShape::convex_hull(&points).unwrap();
            let by_volume = 1.0 - solid.volume / hull.mass_properties(1.0).mass();
            let size = 2.0 * obb_pca(&mesh.positions).half_extents.max();
            (by_volume, resolvably_concave(&points, &mesh.triangles, &hull, solid.volume, size, params))
        };
        let params = RigidParams::default();
        let (by_volume, concave) = check(&chip, &params);
        assert!(by_volume > 0.4 && !concave, "{by_volume}");
        let strict = RigidParams { concavity_depth: 0.01, ..params.clone() };
        assert!(check(&chip, &strict).1, "deeper than 1% of its size somewhere");
        let loose = RigidParams { concavity: 0.5, ..strict };
        assert!(!check(&chip, &loose).1, "not concave by volume: never");
        // An L prism, 10 x 15 cm, 2 cm thick (one arm 5 cm wide).
        assert!(check(&l_prism(2.0, 0.0), &params).1);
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
