//! Mass properties of fragments and rigid motions fitted to moving mass points.
//!
//! * [`of_closed_surface`]: volume (m^3), mass (kg), centre of mass (m) and
//!   inertia tensor (kg m^2, about the centre of mass, world axes) of a solid
//!   bounded by a closed, outward-oriented triangle surface, exact to rounding.
//! * [`rigid_fit`]: the rigid motion (linear velocity m/s, angular velocity
//!   rad/s) that carries the momentum (N s) and angular momentum (kg m^2/s) of
//!   a set of moving mass points.
//! * [`best_fit_pose`]: weighted least-squares rigid transform between two
//!   point sets (Horn's quaternion method: always a proper rotation).
//! * [`obb_pca`]: oriented bounding box by principal component analysis.
//!
//! Pure functions of their inputs: no I/O, no global state.

use nalgebra::{
    Isometry3, Matrix3, Matrix4, Quaternion, Rotation3, SymmetricEigen, Translation3, UnitQuaternion,
};

use crate::geom::{P3, V3};

/// Relative vector-area residual |sum of area vectors| / sum of |area vectors|
/// above which a surface is reported as not closed (dimensionless).
pub const CLOSURE_TOLERANCE: f64 = 1e-9;

/// A volume at or below this fraction of the rounding scale
/// sum |a| |b x c| / 6 (m^3, tetrahedra from the reference point) is not
/// distinguishable from zero (dimensionless).
pub const VOLUME_RESOLUTION: f64 = 1e-12;

/// Eigenvalues of a point-mass inertia below this fraction of the largest are
/// treated as zero by the pseudo-inverse in [`rigid_fit`] (dimensionless).
pub const PSEUDO_INVERSE_THRESHOLD: f64 = 1e-12;

/// Mass properties of a solid bounded by a closed, outward-oriented triangle surface.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct MassProperties {
    /// Volume, m^3 (> 0).
    pub volume: f64,
    /// Mass, kg (density times volume).
    pub mass: f64,
    /// Centre of mass, m (world frame).
    pub com: P3,
    /// Inertia tensor about the centre of mass, world axes, kg m^2 (symmetric,
    /// positive semi-definite).
    pub inertia: Matrix3<f64>,
}

/// Why mass properties cannot be computed.
#[derive(Debug, thiserror::Error)]
pub enum MassError {
    /// No triangles (or no vertices).
    #[error("mass: empty surface ({vertices} vertices, {triangles} triangles)")]
    Empty {
        /// Number of vertices given.
        vertices: usize,
        /// Number of triangles given.
        triangles: usize,
    },
    /// A triangle refers to a vertex that does not exist.
    #[error("mass: triangle {triangle} refers to vertex {index}, but there are {vertices} vertices")]
    IndexOutOfRange {
        /// Offending triangle.
        triangle: usize,
        /// Offending vertex index.
        index: u32,
        /// Number of vertices given.
        vertices: usize,
    },
    /// A vertex used by a triangle is not finite.
    #[error("mass: vertex {vertex} is not finite")]
    NonFinite {
        /// Offending vertex.
        vertex: usize,
    },
    /// The density is not finite and positive.
    #[error("mass: density {0} kg/m^3 is not finite and positive")]
    Density(f64),
    /// The area vectors do not sum to zero: the surface has holes.
    #[error("mass: surface is not closed (relative vector-area residual {residual:.3e})")]
    NotClosed {
        /// |sum of area vectors| / sum of |area vectors| (dimensionless).
        residual: f64,
    },
    /// The enclosed volume is not positive above rounding: inward-oriented,
    /// flat or degenerate surface.
    #[error(
        "mass: enclosed volume {volume:.6e} m^3 is not positive (inward-oriented or degenerate surface?)"
    )]
    NonPositiveVolume {
        /// Signed volume found, m^3.
        volume: f64,
    },
}

/// Exact (to rounding) volume, centre of mass and inertia from signed tetrahedra.
///
/// `positions` in m, `triangles` outward-oriented (counter-clockwise seen
/// from outside) indices into `positions`, `density` in kg/m^3. Each triangle
/// spans a signed tetrahedron with a reference point (the centre of the
/// bounding box of the used vertices, to keep rounding small far from the
/// origin); their closed-form volumes, first moments and second moments
/// (covariance of a tetrahedron, Tonon 2004) are summed relative to that
/// point, and the inertia is then shifted to the centre of mass with the
/// parallel-axis theorem. Inertia is in kg m^2 about the centre of mass, world
/// axes. Unused vertices are ignored.
///
/// Closedness is checked through the vector area (the area vectors of a
/// closed surface sum to zero; see [`CLOSURE_TOLERANCE`]), a necessary
/// condition only: an open tube whose holes' area vectors cancel passes.
pub fn of_closed_surface(
    positions: &[P3],
    triangles: &[[u32; 3]],
    density: f64,
) -> Result<MassProperties, MassError> {
    if !(density.is_finite() && density > 0.0) {
        return Err(MassError::Density(density));
    }
    if positions.is_empty() || triangles.is_empty() {
        return Err(MassError::Empty { vertices: positions.len(), triangles: triangles.len() });
    }
    // Validate indices and vertices; bounding box of the used vertices.
    let mut lo = V3::repeat(f64::INFINITY);
    let mut hi = V3::repeat(f64::NEG_INFINITY);
    for (t, tri) in triangles.iter().enumerate() {
        for &i in tri {
            let p = positions.get(i as usize).ok_or(MassError::IndexOutOfRange {
                triangle: t,
                index: i,
                vertices: positions.len(),
            })?;
            if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
                return Err(MassError::NonFinite { vertex: i as usize });
            }
            lo = lo.inf(&p.coords);
            hi = hi.sup(&p.coords);
        }
    }
    let origin = P3::from((lo + hi) * 0.5);

    let mut six_volume = 0.0; // sum of det
    let mut rounding_scale = 0.0; // sum of |a| |b x c|
    let mut first = V3::zeros(); // sum of det * (a + b + c)
                                 // sum of det * (sum v v^T + s s^T), its upper triangle (xx, xy, xz,
                                 // yy, yz, zz): each entry is summed exactly as the full matrix would be.
    let mut upper = [0.0f64; 6];
    let mut area_sum = V3::zeros(); // sum of (b - a) x (c - a)
    let mut area_abs = 0.0;
    for tri in triangles {
        let a = positions[tri[0] as usize] - origin;
        let b = positions[tri[1] as usize] - origin;
        let c = positions[tri[2] as usize] - origin;
        let bc = b.cross(&c);
        let det = a.dot(&bc);
        let s = a + b + c;
        six_volume += det;
        rounding_scale += (a.norm_squared() * bc.norm_squared()).sqrt();
        first += s * det;
        for (k, (i, j)) in [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)].into_iter().enumerate() {
            upper[k] += (a[i] * a[j] + b[i] * b[j] + c[i] * c[j] + s[i] * s[j]) * det;
        }
        let n = (b - a).cross(&(c - a));
        area_sum += n;
        area_abs += n.norm();
    }
    let [xx, xy, xz, yy, yz, zz] = upper;
    let second = Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz);
    let residual = if area_abs > 0.0 { area_sum.norm() / area_abs } else { 0.0 };
    if residual > CLOSURE_TOLERANCE {
        return Err(MassError::NotClosed { residual });
    }
    let volume = six_volume / 6.0;
    if !(volume.is_finite() && volume > VOLUME_RESOLUTION * rounding_scale / 6.0) {
        return Err(MassError::NonPositiveVolume { volume });
    }
    // Moments about the reference point: int x dV = sum det (a+b+c) / 24,
    // int x x^T dV = sum det (a a^T + b b^T + c c^T + s s^T) / 120.
    let com_rel = first / (24.0 * volume);
    let cov_ref = second / 120.0;
    // Parallel-axis shift of the covariance to the centre of mass.
    let cov = cov_ref - com_rel * com_rel.transpose() * volume;
    let inertia = (Matrix3::identity() * cov.trace() - cov) * density;
    Ok(MassProperties { volume, mass: volume * density, com: origin + com_rel, inertia })
}

/// Rigid motion fitted to moving mass points.
///
/// Total mass kg, centre of mass m, linear velocity m/s (momentum / mass),
/// angular velocity rad/s = I_points^+ L (I_points the point-mass inertia
/// about the centre of mass, L the angular momentum about the centre of mass),
/// so that `mass * linear` equals the total momentum and `I_points * angular`
/// equals L (to rounding) whenever L lies in the range of I_points, which it
/// always does for exact point data (one point: L = 0; collinear points: L is
/// perpendicular to the line).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RigidMotion {
    /// Total mass, kg.
    pub mass: f64,
    /// Centre of mass, m.
    pub com: P3,
    /// Velocity of the centre of mass, m/s.
    pub linear: V3,
    /// Angular velocity, rad/s (world axes).
    pub angular: V3,
    /// Total linear momentum, N s.
    pub momentum: V3,
    /// Angular momentum about the centre of mass, kg m^2/s.
    pub angular_momentum: V3,
}

/// Fits a rigid motion to point masses `mass` (kg, each >= 0) at positions
/// `x` (m) with velocities `v` (m/s); see [`RigidMotion`].
///
/// Degenerate point sets (one point, collinear points) use the pseudo-inverse
/// of the point inertia on its non-degenerate subspace (eigenvalues below
/// [`PSEUDO_INVERSE_THRESHOLD`] times the largest are dropped), so the
/// angular velocity is the minimum-norm one and never NaN. With no points or
/// zero total mass everything is zero (com: the first point, or the origin).
///
/// # Panics
///
/// If the three slices differ in length.
pub fn rigid_fit(mass: &[f64], x: &[P3], v: &[V3]) -> RigidMotion {
    assert!(
        mass.len() == x.len() && x.len() == v.len(),
        "rigid_fit: {} masses, {} positions, {} velocities",
        mass.len(),
        x.len(),
        v.len()
    );
    let reference = x.first().copied().unwrap_or_else(P3::origin);
    let total: f64 = mass.iter().sum();
    if !(total.is_finite() && total > 0.0) {
        return RigidMotion {
            mass: 0.0,
            com: reference,
            linear: V3::zeros(),
            angular: V3::zeros(),
            momentum: V3::zeros(),
            angular_momentum: V3::zeros(),
        };
    }
    let mut moment = V3::zeros();
    let mut momentum = V3::zeros();
    for i in 0..x.len() {
        moment += (x[i] - reference) * mass[i];
        momentum += v[i] * mass[i];
    }
    let com = reference + moment / total;
    let linear = momentum / total;
    let mut angular_momentum = V3::zeros();
    let mut inertia = Matrix3::zeros();
    for i in 0..x.len() {
        let r = x[i] - com;
        // sum m r = 0, so subtracting the mean velocity leaves L unchanged
        // and reduces rounding.
        angular_momentum += r.cross(&(v[i] - linear)) * mass[i];
        inertia += (Matrix3::identity() * r.norm_squared() - r * r.transpose()) * mass[i];
    }
    let angular = symmetric_pseudo_inverse(&inertia, PSEUDO_INVERSE_THRESHOLD) * angular_momentum;
    RigidMotion { mass: total, com, linear, angular, momentum, angular_momentum }
}

/// Pseudo-inverse of a symmetric matrix through its eigen decomposition;
/// eigenvalues at or below `relative` times the largest magnitude are dropped.
fn symmetric_pseudo_inverse(m: &Matrix3<f64>, relative: f64) -> Matrix3<f64> {
    if !m.iter().all(|e| e.is_finite()) {
        return Matrix3::zeros();
    }
    let eigen = SymmetricEigen::new(*m);
    let largest = eigen.eigenvalues.amax();
    let mut out = Matrix3::zeros();
    if largest <= 0.0 {
        return out;
    }
    for k in 0..3 {
        let lambda = eigen.eigenvalues[k];
        if lambda > relative * largest {
            let e = eigen.eigenvectors.column(k);
            out += e * e.transpose() / lambda;
        }
    }
    out
}

/// Weighted least-squares rigid transform taking `rest` points to `current`
/// points (both m): current ~ R * rest + t, minimising
/// sum w_i |R rest_i + t - current_i|^2 over proper rotations R (det +1) and
/// translations t (m); `weights` dimensionless (e.g. masses), each >= 0.
///
/// Horn's closed-form quaternion method (1987): the rotation is the
/// eigenvector of the largest eigenvalue of a 4x4 symmetric matrix built
/// from the weighted cross-covariance, so it is a proper rotation by
/// construction, also for a reflected configuration (it is then the best
/// proper rotation). Fewer than two distinct weighted points, or zero total
/// weight, give the identity rotation (and the translation of the weighted
/// centroids); for collinear points the rotation about the line is arbitrary.
///
/// # Panics
///
/// If the three slices differ in length.
pub fn best_fit_pose(rest: &[P3], current: &[P3], weights: &[f64]) -> Isometry3<f64> {
    assert!(
        rest.len() == current.len() && rest.len() == weights.len(),
        "best_fit_pose: {} rest points, {} current points, {} weights",
        rest.len(),
        current.len(),
        weights.len()
    );
    let total: f64 = weights.iter().sum();
    if rest.is_empty() || !(total.is_finite() && total > 0.0) {
        return Isometry3::identity();
    }
    let (r0, c0) = (rest[0], current[0]);
    let mut pr = V3::zeros();
    let mut pc = V3::zeros();
    for i in 0..rest.len() {
        pr += (rest[i] - r0) * weights[i];
        pc += (current[i] - c0) * weights[i];
    }
    let rest_mean = r0 + pr / total;
    let current_mean = c0 + pc / total;
    // Cross-covariance S = sum w p q^T, p and q centred.
    let mut s = Matrix3::zeros();
    let mut scale = 0.0;
    for i in 0..rest.len() {
        let p = rest[i] - rest_mean;
        let q = current[i] - current_mean;
        s += p * q.transpose() * weights[i];
        scale += weights[i] * p.norm() * q.norm();
    }
    let rotation = if scale > 0.0 && s.iter().all(|e| e.is_finite()) {
        let (sxx, sxy, sxz) = (s[(0, 0)], s[(0, 1)], s[(0, 2)]);
        let (syx, syy, syz) = (s[(1, 0)], s[(1, 1)], s[(1, 2)]);
        let (szx, szy, szz) = (s[(2, 0)], s[(2, 1)], s[(2, 2)]);
        #[rustfmt::skip]
        let n = Matrix4::new(
            sxx + syy + szz, syz - szy,        szx - sxz,        sxy - syx,
            syz - szy,       sxx - syy - szz,  sxy + syx,        szx + sxz,
            szx - sxz,       sxy + syx,        -sxx + syy - szz, syz + szy,
            sxy - syx,       szx + sxz,        syz + szy,        -sxx - syy + szz,
        );
        let eigen = SymmetricEigen::new(n);
        let k = eigen.eigenvalues.imax();
        let e = eigen.eigenvectors.column(k);
        let q = Quaternion::new(e[0], e[1], e[2], e[3]);
        if q.norm() > 0.0 && q.coords.iter().all(|c| c.is_finite()) {
            UnitQuaternion::from_quaternion(q)
        } else {
            UnitQuaternion::identity()
        }
    } else {
        UnitQuaternion::identity()
    };
    let t = current_mean.coords - rotation * rest_mean.coords;
    Isometry3::from_parts(Translation3::from(t), rotation)
}

/// Oriented bounding box.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Obb {
    /// Centre of the box, m.
    pub center: P3,
    /// Rotation whose columns are the box axes (world frame), a proper rotation.
    pub rotation: Rotation3<f64>,
    /// Half extents along the box axes (columns of `rotation`), m, each >= 0.
    pub half_extents: V3,
}

/// Oriented bounding box by principal component analysis of `points` (m)
/// (paper section 4.3).
///
/// The axes are the eigenvectors of the points' covariance, in order of
/// decreasing variance (so the first axis is the longest spread), made
/// right-handed; the box is the tightest one with these axes. Points with
/// equal variances along several directions (a cube's corners, a sphere)
/// leave the axes in that eigenspace arbitrary. No points: a zero box at the
/// origin.
pub fn obb_pca(points: &[P3]) -> Obb {
    let Some(&p0) = points.first() else {
        return Obb { center: P3::origin(), rotation: Rotation3::identity(), half_extents: V3::zeros() };
    };
    let n = points.len() as f64;
    let mean = p0 + points.iter().fold(V3::zeros(), |acc, p| acc + (p - p0)) / n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p - mean;
        cov += d * d.transpose();
    }
    cov /= n;
    let mut axes = Matrix3::identity();
    if cov.iter().all(|e| e.is_finite()) && cov.amax() > 0.0 {
        let eigen = SymmetricEigen::new(cov);
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| eigen.eigenvalues[b].total_cmp(&eigen.eigenvalues[a]));
        for (j, &k) in order.iter().enumerate() {
            axes.set_column(j, &eigen.eigenvectors.column(k).normalize());
        }
        // Re-orthogonalise the third axis and make the frame right-handed.
        let x = axes.column(0).into_owned();
        let y = (axes.column(1) - x * x.dot(&axes.column(1))).normalize();
        let z = x.cross(&y);
        axes = Matrix3::from_columns(&[x, y, z]);
        if !axes.iter().all(|e| e.is_finite()) {
            axes = Matrix3::identity();
        }
    }
    let mut lo = V3::repeat(f64::INFINITY);
    let mut hi = V3::repeat(f64::NEG_INFINITY);
    for p in points {
        let local = axes.tr_mul(&(p - mean));
        lo = lo.inf(&local);
        hi = hi.sup(&local);
    }
    let center = mean + axes * ((lo + hi) * 0.5);
    let half_extents = ((hi - lo) * 0.5).map(|h| h.max(0.0));
    Obb { center, rotation: Rotation3::from_matrix_unchecked(axes), half_extents }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// Seeded linear congruential generator (Knuth's MMIX constants).
    struct Lcg(u64);

    impl Lcg {
        /// Uniform in [0, 1).
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        /// Uniform in [lo, hi).
        fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.next()
        }
        fn vec(&mut self, half: f64) -> V3 {
            V3::new(self.range(-half, half), self.range(-half, half), self.range(-half, half))
        }
        fn rotation(&mut self) -> Rotation3<f64> {
            let axis = loop {
                let a = self.vec(1.0);
                if a.norm() > 0.1 {
                    break a.normalize();
                }
            };
            Rotation3::from_axis_angle(&nalgebra::Unit::new_unchecked(axis), self.range(-PI, PI))
        }
    }

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs().max(f64::MIN_POSITIVE)
    }

    fn mat_rel(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
        (a - b).norm() / b.norm()
    }

    /// Closed, outward-oriented surface of the box [lo, hi].
    fn box_surface(lo: V3, hi: V3) -> (Vec<P3>, Vec<[u32; 3]>) {
        let mut p = Vec::new();
        for k in 0..8 {
            let pick = |bit: usize, d: usize| if k & bit != 0 { hi[d] } else { lo[d] };
            p.push(P3::new(pick(1, 0), pick(2, 1), pick(4, 2)));
        }
        // Vertex k has x = bit 0, y = bit 1, z = bit 2.
        let quads = [
            [0, 2, 3, 1], // z = lo (normal -z)
            [4, 5, 7, 6], // z = hi
            [0, 1, 5, 4], // y = lo
            [2, 6, 7, 3], // y = hi
            [0, 4, 6, 2], // x = lo
            [1, 3, 7, 5], // x = hi
        ];
        let mut t = Vec::new();
        for q in quads {
            t.push([q[0], q[1], q[2]]);
            t.push([q[0], q[2], q[3]]);
        }
        (p, t)
    }

    fn box_inertia(mass: f64, size: V3) -> Matrix3<f64> {
        let (a2, b2, c2) = (size.x * size.x, size.y * size.y, size.z * size.z);
        Matrix3::from_diagonal(&V3::new(b2 + c2, a2 + c2, a2 + b2)) * (mass / 12.0)
    }

    #[test]
    fn unit_cube() {
        let (p, t) = box_surface(V3::zeros(), V3::repeat(1.0));
        let rho = 2700.0;
        let m = of_closed_surface(&p, &t, rho).unwrap();
        assert!(rel(m.volume, 1.0) < 1e-12, "{m:?}");
        assert!(rel(m.mass, rho) < 1e-12);
        assert!((m.com - P3::new(0.5, 0.5, 0.5)).norm() < 1e-12);
        let expected = Matrix3::identity() * (rho / 6.0);
        assert!(mat_rel(&m.inertia, &expected) < 1e-12, "{}", m.inertia);
    }

    #[test]
    fn moved_cube_and_box() {
        let mut rng = Lcg(7);
        let rot = rng.rotation();
        let shift = V3::new(1000.0, -2000.0, 500.0);
        let rho = 1000.0;
        for size in [V3::repeat(1.0), V3::new(0.3, 0.7, 1.9)] {
            let (p, t) = box_surface(V3::zeros(), size);
            let moved: Vec<P3> = p.iter().map(|q| rot * q + shift).collect();
            let m = of_closed_surface(&moved, &t, rho).unwrap();
            let volume = size.x * size.y * size.z;
            assert!(rel(m.volume, volume) < 1e-9, "{} vs {volume}", m.volume);
            assert!(rel(m.mass, rho * volume) < 1e-9);
            let com = rot * P3::from(size * 0.5) + shift;
            assert!((m.com - com).norm() < 1e-9 * com.coords.norm(), "{} vs {com}", m.com);
            let rm = rot.matrix();
            let expected = rm * box_inertia(rho * volume, size) * rm.transpose();
            assert!(mat_rel(&m.inertia, &expected) < 1e-9, "{} vs {expected}", m.inertia);
        }
    }

    /// Icosphere of radius `radius` about `center`: the icosahedron with each
    /// face split `levels` times into four, vertices projected on the sphere.
    /// Outward if `outward`, else inward.
    fn icosphere(radius: f64, center: V3, levels: usize, outward: bool) -> (Vec<P3>, Vec<[u32; 3]>) {
        let g = (1.0 + 5f64.sqrt()) / 2.0;
        let mut v: Vec<V3> = [
            [-1.0, g, 0.0],
            [1.0, g, 0.0],
            [-1.0, -g, 0.0],
            [1.0, -g, 0.0],
            [0.0, -1.0, g],
            [0.0, 1.0, g],
            [0.0, -1.0, -g],
            [0.0, 1.0, -g],
            [g, 0.0, -1.0],
            [g, 0.0, 1.0],
            [-g, 0.0, -1.0],
            [-g, 0.0, 1.0],
        ]
        .iter()
        .map(|c| V3::new(c[0], c[1], c[2]).normalize())
        .collect();
        let mut f: Vec<[u32; 3]> = vec![
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ];
        for _ in 0..levels {
            let mut mid = std::collections::HashMap::new();
            let mut midpoint = |a: u32, b: u32, v: &mut Vec<V3>| -> u32 {
                *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                    v.push(((v[a as usize] + v[b as usize]) * 0.5).normalize());
                    (v.len() - 1) as u32
                })
            };
            let mut next = Vec::with_capacity(f.len() * 4);
            for [a, b, c] in f {
                let ab = midpoint(a, b, &mut v);
                let bc = midpoint(b, c, &mut v);
                let ca = midpoint(c, a, &mut v);
                next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
            }
            f = next;
        }
        if !outward {
            for t in &mut f {
                t.swap(1, 2);
            }
        }
        (v.iter().map(|d| P3::from(d * radius + center)).collect(), f)
    }

    /// Concatenates surfaces.
    fn merge(parts: &[(Vec<P3>, Vec<[u32; 3]>)]) -> (Vec<P3>, Vec<[u32; 3]>) {
        let mut p = Vec::new();
        let mut t = Vec::new();
        for (pp, tt) in parts {
            let base = p.len() as u32;
            p.extend_from_slice(pp);
            t.extend(tt.iter().map(|f| [f[0] + base, f[1] + base, f[2] + base]));
        }
        (p, t)
    }

    /// Independent mass properties: tetrahedra from the world origin, each
    /// integrated with the 4-point Gauss rule (exact for quadratics).
    fn quadrature(p: &[P3], t: &[[u32; 3]], rho: f64) -> (f64, P3, Matrix3<f64>) {
        let a = 0.585_410_196_624_968_5;
        let b = 0.138_196_601_125_010_5;
        let (mut vol, mut m1, mut m2) = (0.0, V3::zeros(), Matrix3::zeros());
        for f in t {
            let v = [V3::zeros(), p[f[0] as usize].coords, p[f[1] as usize].coords, p[f[2] as usize].coords];
            let signed = (v[1] - v[0]).dot(&(v[2] - v[0]).cross(&(v[3] - v[0]))) / 6.0;
            vol += signed;
            for q in 0..4 {
                let x = (0..4).fold(V3::zeros(), |acc, k| acc + v[k] * if k == q { a } else { b });
                m1 += x * (signed / 4.0);
                m2 += x * x.transpose() * (signed / 4.0);
            }
        }
        let com = m1 / vol;
        let cov = m2 - com * com.transpose() * vol;
        (vol, P3::from(com), (Matrix3::identity() * cov.trace() - cov) * rho)
    }

    /// Smallest distance from `center` to the planes of the faces.
    fn min_face_distance(p: &[P3], t: &[[u32; 3]], center: V3) -> f64 {
        t.iter()
            .map(|f| {
                let (a, b, c) = (p[f[0] as usize], p[f[1] as usize], p[f[2] as usize]);
                let n = (b - a).cross(&(c - a)).normalize();
                n.dot(&(a.coords - center)).abs()
            })
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn thick_spherical_shell() {
        let (big_r, small_r, rho) = (0.1, 0.08, 7800.0);
        let center = V3::new(0.3, -0.2, 0.1);
        let outer = icosphere(big_r, center, 5, true);
        let inner = icosphere(small_r, center, 5, false);
        let h_outer = min_face_distance(&outer.0, &outer.1, center);
        let h_inner = min_face_distance(&inner.0, &inner.1, center);
        let (p, t) = merge(&[outer, inner]);
        let m = of_closed_surface(&p, &t, rho).unwrap();

        // Tolerance from the tessellation: an inscribed convex polyhedron with
        // vertices on the sphere of radius R contains the ball of radius
        // h = min face-plane distance and lies in the ball of radius R. Volume
        // and the moment about any axis through the centre are monotone in
        // the set, so the polyhedral shell lies between ball(h_R) - ball(r)
        // and ball(R) - ball(h_r). By icosahedral symmetry its com is the
        // centre and its inertia is isotropic.
        let ball_v = |x: f64| 4.0 / 3.0 * PI * x.powi(3);
        let ball_j = |x: f64| 8.0 / 15.0 * PI * rho * x.powi(5);
        let (v_lo, v_hi) = (ball_v(h_outer) - ball_v(small_r), ball_v(big_r) - ball_v(h_inner));
        let (j_lo, j_hi) = (ball_j(h_outer) - ball_j(small_r), ball_j(big_r) - ball_j(h_inner));
        let slack = 1e-12;
        assert!(m.volume >= v_lo * (1.0 - slack) && m.volume <= v_hi * (1.0 + slack), "{}", m.volume);
        let analytic_v = ball_v(big_r) - ball_v(small_r);
        let analytic_m = rho * analytic_v;
        let analytic_j =
            0.4 * analytic_m * (big_r.powi(5) - small_r.powi(5)) / (big_r.powi(3) - small_r.powi(3));
        assert!((m.volume - analytic_v).abs() <= v_hi - v_lo);
        // The band is narrow: under 0.5% at this resolution (20480 faces per sphere).
        assert!((v_hi - v_lo) / analytic_v < 5e-3, "band {}", (v_hi - v_lo) / analytic_v);
        for k in 0..3 {
            let j = m.inertia[(k, k)];
            assert!(j >= j_lo * (1.0 - slack) && j <= j_hi * (1.0 + slack), "{j} not in [{j_lo}, {j_hi}]");
            assert!((j - analytic_j).abs() <= j_hi - j_lo);
        }
        let off = m.inertia - Matrix3::from_diagonal(&m.inertia.diagonal());
        assert!(off.norm() < 1e-12 * m.inertia.norm());
        assert!((m.com.coords - center).norm() < 1e-12);

        // Same polyhedron by an independent method.
        let (vol, com, inertia) = quadrature(&p, &t, rho);
        assert!(rel(m.volume, vol) < 1e-9, "{} vs {vol}", m.volume);
        assert!((m.com - com).norm() < 1e-9 * big_r);
        assert!(mat_rel(&m.inertia, &inertia) < 1e-9);
    }

    #[test]
    fn jittered_shell_matches_quadrature() {
        // No symmetry: off-diagonal products of inertia and an off-centre com.
        let mut rng = Lcg(11);
        let center = V3::new(-1.0, 2.0, 0.5);
        let (mut po, to) = icosphere(0.1, center, 2, true);
        let (mut pi, ti) = icosphere(0.08, center, 2, false);
        for q in po.iter_mut() {
            *q = P3::from(center + (q.coords - center) * rng.range(0.9, 1.1) + V3::new(0.02, 0.0, 0.0));
        }
        for q in pi.iter_mut() {
            *q = P3::from(center + (q.coords - center) * rng.range(0.95, 1.05));
        }
        let (p, t) = merge(&[(po, to), (pi, ti)]);
        let m = of_closed_surface(&p, &t, 1234.0).unwrap();
        let (vol, com, inertia) = quadrature(&p, &t, 1234.0);
        assert!(rel(m.volume, vol) < 1e-9);
        assert!((m.com - com).norm() < 1e-9 * 0.1);
        assert!((m.com.coords - center).norm() > 1e-3, "com should be off centre");
        assert!(inertia[(0, 1)].abs() > 1e-3 * inertia.norm(), "should be anisotropic");
        assert!(mat_rel(&m.inertia, &inertia) < 1e-9, "{} vs {inertia}", m.inertia);
    }

    #[test]
    fn l_shaped_prism() {
        // L polygon (counter-clockwise in xy), extruded along z by `depth`.
        let poly = [(0.0, 0.0), (2.0, 0.0), (2.0, 1.0), (1.0, 1.0), (1.0, 3.0), (0.0, 3.0)];
        let depth = 0.5;
        let shift = V3::new(10.0, 20.0, -5.0);
        let n = poly.len() as u32;
        let mut p = Vec::new();
        for z in [0.0, depth] {
            p.extend(poly.iter().map(|&(x, y)| P3::from(V3::new(x, y, z) + shift)));
        }
        let mut t = Vec::new();
        for k in 1..n - 1 {
            // Fan from vertex 0, which sees the whole L.
            t.push([0, k + 1, k]); // bottom, normal -z
            t.push([n, n + k, n + k + 1]); // top, normal +z
        }
        for i in 0..n {
            let j = (i + 1) % n;
            t.push([i, j, n + j]);
            t.push([i, n + j, n + i]);
        }
        let rho = 500.0;
        let m = of_closed_surface(&p, &t, rho).unwrap();

        let boxes = [
            (V3::new(2.0, 1.0, depth), V3::new(1.0, 0.5, depth / 2.0)),
            (V3::new(1.0, 2.0, depth), V3::new(0.5, 2.0, depth / 2.0)),
        ];
        let volume: f64 = boxes.iter().map(|(s, _)| s.x * s.y * s.z).sum();
        let com = boxes.iter().fold(V3::zeros(), |acc, (s, c)| acc + c * (s.x * s.y * s.z)) / volume;
        let mut inertia = Matrix3::zeros();
        for (s, c) in boxes {
            let mb = rho * s.x * s.y * s.z;
            let d = c - com;
            inertia += box_inertia(mb, s) + (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * mb;
        }
        assert!(rel(m.volume, volume) < 1e-9);
        assert!(rel(m.mass, rho * volume) < 1e-9);
        assert!((m.com.coords - (com + shift)).norm() < 1e-9 * com.norm(), "{} vs {}", m.com, com + shift);
        assert!(inertia[(0, 1)].abs() > 0.1 * inertia.norm(), "test needs a product of inertia");
        assert!(mat_rel(&m.inertia, &inertia) < 1e-9, "{} vs {inertia}", m.inertia);
    }

    #[test]
    fn errors() {
        let (p, t) = box_surface(V3::zeros(), V3::repeat(1.0));
        let inward: Vec<[u32; 3]> = t.iter().map(|f| [f[0], f[2], f[1]]).collect();
        assert!(
            matches!(of_closed_surface(&p, &inward, 1.0), Err(MassError::NonPositiveVolume { volume }) if volume < 0.0)
        );
        assert!(matches!(of_closed_surface(&[], &[], 1.0), Err(MassError::Empty { .. })));
        assert!(matches!(of_closed_surface(&p, &[], 1.0), Err(MassError::Empty { .. })));
        for rho in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(of_closed_surface(&p, &t, rho), Err(MassError::Density(_))), "{rho}");
        }
        let mut bad = t.clone();
        bad[3][1] = 8;
        assert!(matches!(
            of_closed_surface(&p, &bad, 1.0),
            Err(MassError::IndexOutOfRange { triangle: 3, index: 8, vertices: 8 })
        ));
        assert!(matches!(of_closed_surface(&p, &t[1..], 1.0), Err(MassError::NotClosed { .. })));
        let mut nan = p.clone();
        nan[5].y = f64::NAN;
        assert!(matches!(of_closed_surface(&nan, &t, 1.0), Err(MassError::NonFinite { vertex: 5 })));
        // A flat, two-sided sheet encloses nothing.
        let flat = [P3::new(0.0, 0.0, 0.0), P3::new(1.0, 0.0, 0.0), P3::new(0.0, 1.0, 0.0)];
        assert!(matches!(
            of_closed_surface(&flat, &[[0, 1, 2], [0, 2, 1]], 1.0),
            Err(MassError::NonPositiveVolume { .. })
        ));
        // Messages are one line.
        let e = of_closed_surface(&p, &inward, 1.0).unwrap_err().to_string();
        assert!(!e.contains('\n') && e.starts_with("mass: "), "{e}");
    }

    fn point_inertia(mass: &[f64], x: &[P3], com: P3) -> Matrix3<f64> {
        let mut i = Matrix3::zeros();
        for k in 0..x.len() {
            let r = x[k] - com;
            i += (Matrix3::identity() * r.norm_squared() - r * r.transpose()) * mass[k];
        }
        i
    }

    fn cloud(rng: &mut Lcg, n: usize) -> (Vec<f64>, Vec<P3>) {
        let offset = V3::new(5.0, -3.0, 2.0);
        let m = (0..n).map(|_| rng.range(0.1, 2.0)).collect();
        let x = (0..n).map(|_| P3::from(offset + rng.vec(1.0))).collect();
        (m, x)
    }

    #[test]
    fn rigid_fit_recovers_rigid_motion() {
        let mut rng = Lcg(42);
        let (m, x) = cloud(&mut rng, 50);
        let (v0, w, c) = (V3::new(0.3, -1.2, 0.7), V3::new(2.0, -0.5, 1.3), P3::new(1.0, 2.0, 3.0));
        let v: Vec<V3> = x.iter().map(|p| v0 + w.cross(&(p - c))).collect();
        let fit = rigid_fit(&m, &x, &v);
        let total: f64 = m.iter().sum();
        let com = P3::from(x.iter().zip(&m).fold(V3::zeros(), |acc, (p, mi)| acc + p.coords * *mi) / total);
        assert!(rel(fit.mass, total) < 1e-12);
        assert!((fit.com - com).norm() < 1e-12 * com.coords.norm());
        let linear = v0 + w.cross(&(com - c));
        assert!((fit.linear - linear).norm() < 1e-9 * linear.norm(), "{} vs {linear}", fit.linear);
        assert!((fit.angular - w).norm() < 1e-9 * w.norm(), "{} vs {w}", fit.angular);
    }

    #[test]
    fn rigid_fit_keeps_momenta_of_arbitrary_velocities() {
        let mut rng = Lcg(3);
        let (m, x) = cloud(&mut rng, 40);
        let v: Vec<V3> = (0..x.len()).map(|_| rng.vec(3.0)).collect();
        let fit = rigid_fit(&m, &x, &v);
        let p = (0..x.len()).fold(V3::zeros(), |acc, k| acc + v[k] * m[k]);
        let l = (0..x.len()).fold(V3::zeros(), |acc, k| acc + (x[k] - fit.com).cross(&v[k]) * m[k]);
        assert!((fit.momentum - p).norm() < 1e-12 * p.norm());
        assert!((fit.linear * fit.mass - p).norm() < 1e-9 * p.norm());
        assert!((fit.angular_momentum - l).norm() < 1e-9 * l.norm());
        let i = point_inertia(&m, &x, fit.com);
        assert!((i * fit.angular - l).norm() < 1e-9 * l.norm(), "{} vs {l}", i * fit.angular);
    }

    #[test]
    fn rigid_fit_degenerate_sets() {
        let mut rng = Lcg(5);
        // Collinear points.
        let (a, d) = (V3::new(1.0, 2.0, -1.0), V3::new(1.0, -2.0, 0.5).normalize());
        let x: Vec<P3> = (0..10).map(|_| P3::from(a + d * rng.range(-1.0, 1.0))).collect();
        let m: Vec<f64> = (0..10).map(|_| rng.range(0.5, 1.5)).collect();
        let v: Vec<V3> = (0..10).map(|_| rng.vec(1.0)).collect();
        let fit = rigid_fit(&m, &x, &v);
        let p = (0..x.len()).fold(V3::zeros(), |acc, k| acc + v[k] * m[k]);
        let l = (0..x.len()).fold(V3::zeros(), |acc, k| acc + (x[k] - fit.com).cross(&v[k]) * m[k]);
        assert!(fit.angular.iter().chain(fit.linear.iter()).all(|e| e.is_finite()));
        assert!((fit.momentum - p).norm() < 1e-12 * p.norm());
        assert!((fit.linear * fit.mass - p).norm() < 1e-9 * p.norm());
        let i = point_inertia(&m, &x, fit.com);
        assert!((i * fit.angular - l).norm() < 1e-9 * l.norm(), "{} vs {l}", i * fit.angular);
        assert!(
            fit.angular.dot(&d).abs() < 1e-9 * fit.angular.norm(),
            "minimum-norm: no spin about the line"
        );
        // A single point.
        let fit = rigid_fit(&[2.0], &[P3::new(1.0, 2.0, 3.0)], &[V3::new(0.5, -1.0, 2.0)]);
        assert_eq!(fit.com, P3::new(1.0, 2.0, 3.0));
        assert_eq!(fit.linear, V3::new(0.5, -1.0, 2.0));
        assert_eq!(fit.momentum, V3::new(1.0, -2.0, 4.0));
        assert_eq!(fit.angular, V3::zeros());
        // No points, zero mass.
        let fit = rigid_fit(&[], &[], &[]);
        assert_eq!((fit.mass, fit.linear, fit.angular), (0.0, V3::zeros(), V3::zeros()));
        let fit = rigid_fit(&[0.0, 0.0], &[P3::origin(), P3::new(1.0, 0.0, 0.0)], &[V3::x(), V3::y()]);
        assert!(fit.linear.iter().chain(fit.angular.iter()).all(|e| *e == 0.0));
    }

    #[test]
    fn best_fit_pose_recovers_transform() {
        let mut rng = Lcg(9);
        for _ in 0..20 {
            let rot = rng.rotation();
            let shift = rng.vec(100.0);
            let rest: Vec<P3> = (0..20).map(|_| P3::from(rng.vec(1.0) + V3::new(3.0, 0.0, -1.0))).collect();
            let w: Vec<f64> = (0..20).map(|_| rng.range(0.1, 1.0)).collect();
            let current: Vec<P3> = rest.iter().map(|p| rot * p + shift).collect();
            let pose = best_fit_pose(&rest, &current, &w);
            let r = pose.rotation.to_rotation_matrix();
            assert!((r.matrix() - rot.matrix()).norm() < 1e-9, "{r} vs {rot}");
            assert!((pose.translation.vector - shift).norm() < 1e-9 * shift.norm());
        }
        // One point: pure translation.
        let pose = best_fit_pose(&[P3::new(1.0, 2.0, 3.0)], &[P3::new(2.0, 2.0, 3.0)], &[1.0]);
        assert_eq!(pose.rotation, UnitQuaternion::identity());
        assert!((pose.translation.vector - V3::x()).norm() < 1e-15);
    }

    #[test]
    fn best_fit_pose_reflection_gives_proper_rotation() {
        // Box corners with spreads 3 > 2 > 1, mirrored in x, then moved. The
        // best proper rotation of the mirror diag(-1, 1, 1) flips the axis of
        // least spread too: diag(-1, 1, -1), a half turn about y.
        let mut rng = Lcg(13);
        let rot = rng.rotation();
        let shift = V3::new(0.5, -7.0, 2.0);
        let base = V3::new(1.0, 1.0, 1.0);
        let mut rest = Vec::new();
        for k in 0..8 {
            let s = |bit: usize| if k & bit != 0 { 1.0 } else { -1.0 };
            rest.push(P3::from(base + V3::new(3.0 * s(1), 2.0 * s(2), s(4))));
        }
        let mirror = Matrix3::from_diagonal(&V3::new(-1.0, 1.0, 1.0));
        let current: Vec<P3> = rest.iter().map(|p| rot * P3::from(mirror * p.coords) + shift).collect();
        let pose = best_fit_pose(&rest, &current, &[1.0; 8]);
        let r = *pose.rotation.to_rotation_matrix().matrix();
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-12);
        let expected = rot.matrix() * Matrix3::from_diagonal(&V3::new(-1.0, 1.0, -1.0));
        assert!((r - expected).norm() < 1e-9, "{r} vs {expected}");
        // Centroids map onto each other.
        let mapped = pose * P3::from(base);
        let target = rot * P3::from(mirror * base) + shift;
        assert!((mapped - target).norm() < 1e-9);
    }

    #[test]
    fn obb_of_rotated_box() {
        let mut rng = Lcg(17);
        let half = V3::new(0.3, 0.05, 0.2);
        let rot = rng.rotation();
        let center = P3::new(1.0, -2.0, 3.0);
        let mut points = Vec::new();
        for i in -1..=1 {
            for j in -1..=1 {
                for k in -1..=1 {
                    let local = V3::new(i as f64 * half.x, j as f64 * half.y, k as f64 * half.z);
                    points.push(center + rot * local);
                }
            }
        }
        let obb = obb_pca(&points);
        let mut got = [obb.half_extents.x, obb.half_extents.y, obb.half_extents.z];
        got.sort_by(f64::total_cmp);
        for (g, e) in got.iter().zip([0.05, 0.2, 0.3]) {
            assert!(rel(*g, e) < 1e-9, "{got:?}");
        }
        // Longest axis first, and it is the box's x axis.
        assert!(rel(obb.half_extents.x, 0.3) < 1e-9);
        assert!(rel(obb.rotation.matrix().column(0).dot(&rot.matrix().column(0)).abs(), 1.0) < 1e-9);
        assert!((obb.center - center).norm() < 1e-9);
        let r = obb.rotation.matrix();
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-12);
    }

    #[test]
    fn obb_contains_and_touches_cloud() {
        let mut rng = Lcg(19);
        let points: Vec<P3> = (0..200)
            .map(|_| P3::new(rng.range(-1.0, 3.0), rng.range(0.0, 0.5), rng.range(-0.2, 0.2)))
            .collect();
        let obb = obb_pca(&points);
        let r = obb.rotation.matrix();
        let mut touched = [[false; 2]; 3];
        for p in &points {
            let local = r.tr_mul(&(p - obb.center));
            for k in 0..3 {
                assert!(local[k].abs() <= obb.half_extents[k] * (1.0 + 1e-12) + 1e-15);
                touched[k][0] |= rel(local[k], -obb.half_extents[k]) < 1e-12;
                touched[k][1] |= rel(local[k], obb.half_extents[k]) < 1e-12;
            }
        }
        assert_eq!(touched, [[true; 2]; 3]);
        assert!(obb.half_extents.x >= obb.half_extents.y && obb.half_extents.y >= obb.half_extents.z);
        // Degenerate inputs stay finite.
        let one = obb_pca(&[P3::new(1.0, 2.0, 3.0)]);
        assert_eq!((one.center, one.half_extents), (P3::new(1.0, 2.0, 3.0), V3::zeros()));
        let none = obb_pca(&[]);
        assert_eq!(none.half_extents, V3::zeros());
    }
}
