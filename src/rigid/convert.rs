//! Conversions between nalgebra (the crate's types) and rapier3d's glam
//! types (`rapier3d::math`: `Vector` = `DVec3`, `Rotation` = `DQuat`,
//! `Pose` = `DPose3`, `Matrix` = `DMat3`, all f64). Used only inside
//! `rigid`: nothing of glam leaves this module.
//!
//! Every conversion copies components, so a round trip is exact (bit for bit).

use nalgebra::{Isometry3, Matrix3, Quaternion, Translation3, UnitQuaternion};
use rapier3d::math::{Matrix, Pose, Rotation, Vector};

use crate::geom::{P3, V3};

/// nalgebra vector (m, m/s, rad/s, ...) to glam.
#[inline]
pub fn vec(v: &V3) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

/// nalgebra point (m) to a glam vector.
#[inline]
pub fn point(p: &P3) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

/// glam vector to nalgebra.
#[inline]
pub fn to_v3(v: Vector) -> V3 {
    V3::new(v.x, v.y, v.z)
}

/// glam vector (a position, m) to a nalgebra point.
#[inline]
pub fn to_p3(v: Vector) -> P3 {
    P3::new(v.x, v.y, v.z)
}

/// nalgebra unit quaternion to glam (`DQuat` stores x, y, z, w).
#[inline]
pub fn rotation(q: &UnitQuaternion<f64>) -> Rotation {
    Rotation::from_xyzw(q.i, q.j, q.k, q.w)
}

/// glam quaternion to a nalgebra unit quaternion (no renormalisation, so the
/// round trip is exact).
#[inline]
pub fn to_unit_quaternion(q: Rotation) -> UnitQuaternion<f64> {
    UnitQuaternion::new_unchecked(Quaternion::new(q.w, q.x, q.y, q.z))
}

/// nalgebra isometry (m) to a glam pose.
#[inline]
pub fn pose(iso: &Isometry3<f64>) -> Pose {
    Pose::from_parts(vec(&iso.translation.vector), rotation(&iso.rotation))
}

/// glam pose to a nalgebra isometry (m).
#[inline]
pub fn to_isometry(p: &Pose) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(to_v3(p.translation)), to_unit_quaternion(p.rotation))
}

/// glam 3x3 matrix to nalgebra.
#[inline]
pub fn to_matrix3(m: &Matrix) -> Matrix3<f64> {
    Matrix3::from_columns(&[to_v3(m.x_axis), to_v3(m.y_axis), to_v3(m.z_axis)])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_are_exact() {
        let v = V3::new(0.1, -2.0e-7, 3.5e9);
        assert_eq!(to_v3(vec(&v)), v);
        let p = P3::new(-1.0 / 3.0, 2.0, f64::MIN_POSITIVE);
        assert_eq!(to_p3(point(&p)), p);
        let q = UnitQuaternion::from_euler_angles(0.3, -1.2, 2.9);
        let iso = Isometry3::from_parts(Translation3::new(1.0, -2.0, 0.125), q);
        let back = to_isometry(&pose(&iso));
        assert_eq!(back.translation, iso.translation);
        assert_eq!(back.rotation.coords, iso.rotation.coords);
        let g = Matrix::from_cols(
            Vector::new(1.0, 4.0, 7.0),
            Vector::new(2.0, 5.0, 8.0),
            Vector::new(3.0, 6.0, 9.0),
        );
        assert_eq!(to_matrix3(&g), Matrix3::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0));
    }

    #[test]
    fn same_meaning_on_both_sides() {
        // A rotation and a transform applied in glam match nalgebra.
        let q = UnitQuaternion::from_euler_angles(0.7, 0.2, -0.4);
        let iso = Isometry3::from_parts(Translation3::new(0.5, 1.5, -2.0), q);
        let x = P3::new(0.3, -0.1, 2.0);
        let ours = iso * x;
        let theirs = to_p3(pose(&iso) * point(&x));
        assert!((ours - theirs).norm() < 1e-15 * 4.0);
        let g = Matrix::from_cols(
            Vector::new(1.0, 0.0, 7.0),
            Vector::new(2.0, 5.0, 0.0),
            Vector::new(3.0, 6.0, 9.0),
        );
        let v = V3::new(1.0, -1.0, 0.5);
        assert_eq!(to_v3(g * vec(&v)), to_matrix3(&g) * v);
    }
}
