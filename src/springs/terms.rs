//! Area- and volume-preserving forces of the two-layer model (Teschner,
//! Heidelberger, Mueller, Gross 2004, "A versatile and robust model for
//! geometrically complex deformable solids", the paper's ref. [14]), on top
//! of the springs.
//!
//! # Model (SI units)
//!
//! Each term has a constraint C (unitless), an energy E = k C^2 / 2 (J, k
//! in J) and the force F_i = -(k C + c dC/dt) dC/dx_i (N) on each of its
//! points, which keeps linear and angular momentum (C is invariant under
//! translation and rotation):
//! - **area**, per triangle of S and of S' (the triangles of every shell
//!   element): C = (A - A0) / A0, A the triangle's area (m^2);
//!   k = `area_stiffness` * E h / (2 (1 - nu)) * A0 / 2, the plane-stress
//!   areal (2D bulk) modulus of a membrane of thickness h (the element's
//!   rest depth, m), half of it for each of the two surfaces;
//! - **volume**, per tetrahedron of the three each shell element (prism
//!   a b c / a' b' c') is cut into ((a, b, c, a'), (b, c, a', b'), (c, a', b', c')):
//!   C = (V - V0) / V0, V the signed volume (m^3); k = `volume_stiffness`
//!   * E / (3 (1 - 2 nu)) * |V0|, the bulk modulus's energy.
//!
//! E (Pa) and nu are the material's. The springs alone behave like a
//! material of Poisson's ratio 0 (see [`super::model`]); a stiffness of 1
//! adds the material's whole areal or bulk stiffness on top, so the terms
//! are multipliers for shape preservation (Teschner's k_A, k_V), 0 (off) by
//! default.
//!
//! Damping: c = 2 zeta sqrt(k / S), S = sum_i |dC/dx_i|^2 / m_i at rest
//! (1/(kg m^2)), zeta the springs' damping ratio: the term's own mode
//! along its gradient is damped like a spring's.
//!
//! Guard (the paper's caveat: in a very thin element the volume terms
//! cannot act): a tetrahedron whose rest volume is below `volume_floor`
//! times that of a regular tetrahedron with its mean edge length gets no
//! volume term (counted in [`Terms::thin`]); a zero-area triangle gets no
//! area term. Gradients of a thin element are huge (1 / its depth), and its
//! stiffness would set the step of the whole object.
//!
//! The terms are rebuilt from the rest positions, the triangles of S and
//! the inner partners (see [`Terms::build`]) whenever fracture changes the
//! topology: a split vertex's copy has the same rest position, so an
//! element keeps its rest area and volume.

use serde::{Deserialize, Serialize};

use crate::geom::{P3, V3};

/// Parameters of the terms (part of [`super::SpringParams`]).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct TermParams {
    /// Area terms' stiffness, a fraction of the material's areal modulus
    /// E h / (2 (1 - nu)), unitless (0: none).
    pub area_stiffness: f64,
    /// Volume terms' stiffness, a fraction of the bulk modulus
    /// E / (3 (1 - 2 nu)), unitless (0: none).
    pub volume_stiffness: f64,
    /// Tetrahedra flatter than this fraction of a regular one's volume get
    /// no volume term, unitless.
    pub volume_floor: f64,
}

impl Default for TermParams {
    fn default() -> Self {
        TermParams { area_stiffness: 0.0, volume_stiffness: 0.0, volume_floor: 0.02 }
    }
}

impl TermParams {
    /// Whether any term is on.
    pub fn any(&self) -> bool {
        self.area_stiffness > 0.0 || self.volume_stiffness > 0.0
    }

    /// Checks the values (finite, not negative; the floor below 1).
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in
            [("area_stiffness", self.area_stiffness), ("volume_stiffness", self.volume_stiffness)]
        {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} = {v}: must be a finite number >= 0"));
            }
        }
        if !(self.volume_floor.is_finite() && (0.0..1.0).contains(&self.volume_floor)) {
            return Err(format!("volume_floor = {}: must be in [0, 1)", self.volume_floor));
        }
        Ok(())
    }
}

/// One term: its points, rest measure (m^2 or signed m^3), stiffness (J) and damping (J*s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Term<const N: usize> {
    /// Points.
    pub p: [u32; N],
    /// Rest area (m^2) or signed rest volume (m^3).
    pub rest: f64,
    /// Stiffness k, J.
    pub k: f64,
    /// Damping c, J*s.
    pub c: f64,
}

/// The area and volume terms of a model (empty when off).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Terms {
    /// Parameters they were built with.
    pub params: TermParams,
    /// Young's modulus, Pa, and Poisson's ratio of the material.
    pub material: (f64, f64),
    /// Area terms (triangles of S and S').
    pub areas: Vec<Term<3>>,
    /// Volume terms (three tetrahedra per shell element).
    pub volumes: Vec<Term<4>>,
    /// Tetrahedra left without a volume term by the guard.
    pub thin: usize,
}

fn tri_area(p: [P3; 3]) -> (f64, V3) {
    let n = (p[1] - p[0]).cross(&(p[2] - p[0]));
    (0.5 * n.norm(), n)
}

/// Gradient of a triangle's area with respect to its three corners, 1/m * m^2.
fn area_gradient(p: [P3; 3]) -> Option<(f64, [V3; 3])> {
    let (a, n) = tri_area(p);
    if a.is_nan() || a <= 0.0 {
        return None;
    }
    let u = n / (2.0 * a);
    Some((a, [0.5 * (p[1] - p[2]).cross(&u), 0.5 * (p[2] - p[0]).cross(&u), 0.5 * (p[0] - p[1]).cross(&u)]))
}

/// Signed volume of a tetrahedron and its gradient, m^3 and m^2.
fn volume_gradient(p: [P3; 4]) -> (f64, [V3; 4]) {
    let (e1, e2, e3) = (p[1] - p[0], p[2] - p[0], p[3] - p[0]);
    let g1 = e2.cross(&e3) / 6.0;
    let g2 = e3.cross(&e1) / 6.0;
    let g3 = e1.cross(&e2) / 6.0;
    (e1.dot(&g1), [-(g1 + g2 + g3), g1, g2, g3])
}

impl Terms {
    /// The terms of a two-layer model: `rest` positions (m), `mass` (kg),
    /// `triangles` of S, `partner[v]` the inner partner of outer vertex v
    /// (any value >= `rest.len()` for none: that element gets no terms),
    /// the material's E (Pa) and nu, the damping ratio `zeta`.
    pub fn build(
        params: TermParams,
        material: (f64, f64),
        zeta: f64,
        rest: &[P3],
        mass: &[f64],
        triangles: &[[u32; 3]],
        partner: &[u32],
    ) -> Terms {
        let mut t = Terms { params, material, ..Default::default() };
        if !params.any() {
            return t;
        }
        let (e_mod, nu) = material;
        let areal = e_mod / (2.0 * (1.0 - nu).max(1e-6));
        let bulk = e_mod / (3.0 * (1.0 - 2.0 * nu).max(1e-6));
        let damping = |k: f64, g: &[V3], pts: &[u32]| {
            let s: f64 = g.iter().zip(pts).map(|(g, &p)| g.norm_squared() / mass[p as usize]).sum();
            if s > 0.0 {
                2.0 * zeta * (k / s).sqrt()
            } else {
                0.0
            }
        };
        for tri in triangles {
            let Some(inner) = tri
                .iter()
                .map(|&v| partner.get(v as usize).copied().filter(|&q| (q as usize) < rest.len()))
                .collect::<Option<Vec<u32>>>()
            else {
                continue;
            };
            let (a, b, c) = (tri[0], tri[1], tri[2]);
            let (a2, b2, c2) = (inner[0], inner[1], inner[2]);
            let at = |i: u32| rest[i as usize];
            let h = tri.iter().zip(&inner).map(|(&v, &q)| (at(v) - at(q)).norm()).sum::<f64>() / 3.0;
            if params.area_stiffness > 0.0 {
                for pts in [[a, b, c], [a2, b2, c2]] {
                    if let Some((a0, g)) = area_gradient(pts.map(at)) {
                        // C = (A - A0) / A0: dC/dx = g / A0.
                        let k = params.area_stiffness * areal * h * a0 / 2.0;
                        let gc = g.map(|g| g / a0);
                        t.areas.push(Term { p: pts, rest: a0, k, c: damping(k, &gc, &pts) });
                    }
                }
            }
            if params.volume_stiffness > 0.0 {
                for pts in [[a, b, c, a2], [b, c, a2, b2], [c, a2, b2, c2]] {
                    let q = pts.map(at);
                    let (v0, g) = volume_gradient(q);
                    let mut edges = 0.0;
                    for i in 0..4 {
                        for j in i + 1..4 {
                            edges += (q[i] - q[j]).norm();
                        }
                    }
                    let l = edges / 6.0;
                    let regular = l * l * l / (6.0 * std::f64::consts::SQRT_2);
                    if !(v0.abs() > params.volume_floor * regular && v0.abs() > 0.0) {
                        t.thin += 1;
                        continue;
                    }
                    let k = params.volume_stiffness * bulk * v0.abs();
                    let gc = g.map(|g| g / v0);
                    t.volumes.push(Term { p: pts, rest: v0, k, c: damping(k, &gc, &pts) });
                }
            }
        }
        t
    }

    /// Whether there are no terms.
    pub fn is_empty(&self) -> bool {
        self.areas.is_empty() && self.volumes.is_empty()
    }

    /// Adds the terms' forces at positions `x` (m) and velocities `v` (m/s)
    /// into `force` (N).
    pub fn add_forces(&self, x: &[P3], v: &[V3], force: &mut [V3]) {
        for t in &self.areas {
            let Some((a, g)) = area_gradient(t.p.map(|i| x[i as usize])) else { continue };
            let cdot: f64 = (0..3).map(|i| g[i].dot(&v[t.p[i] as usize])).sum::<f64>() / t.rest;
            let s = (t.k * (a - t.rest) / t.rest + t.c * cdot) / t.rest;
            for i in 0..3 {
                force[t.p[i] as usize] -= g[i] * s;
            }
        }
        for t in &self.volumes {
            let (vol, g) = volume_gradient(t.p.map(|i| x[i as usize]));
            let cdot: f64 = (0..4).map(|i| g[i].dot(&v[t.p[i] as usize])).sum::<f64>() / t.rest;
            let s = (t.k * (vol - t.rest) / t.rest + t.c * cdot) / t.rest;
            for i in 0..4 {
                force[t.p[i] as usize] -= g[i] * s;
            }
        }
    }

    /// The terms' elastic energy at `x`, J.
    pub fn energy(&self, x: &[P3]) -> f64 {
        let a: f64 = self
            .areas
            .iter()
            .map(|t| {
                let (a, _) = tri_area(t.p.map(|i| x[i as usize]));
                0.5 * t.k * ((a - t.rest) / t.rest).powi(2)
            })
            .sum();
        let v: f64 = self
            .volumes
            .iter()
            .map(|t| {
                let (vol, _) = volume_gradient(t.p.map(|i| x[i as usize]));
                0.5 * t.k * ((vol - t.rest) / t.rest).powi(2)
            })
            .sum();
        a + v
    }

    /// Adds each term's share to the per-point block bounds of the stiffness
    /// matrix (`k`, N/m, symmetric 3x3 as xx, yy, zz, xy, xz, yz; see
    /// `SpringModel::row_sums`) and to the damping row sums (`c`, N*s/m) at
    /// the rest positions: the Hessian of k C^2 / 2 at rest is k g g^T
    /// (g = dC/dx), and by Cauchy-Schwarz
    /// (sum_i g_i.x_i)^2 <= sum_i (sum_j |g_j|) |g_i| (g_i.x_i / |g_i|)^2,
    /// so point i gets k |g_i| sum_j |g_j| times g_i g_i^T / |g_i|^2 (half
    /// its trace for the damping, as a spring's row sum counts).
    /// Only the points flagged in `only` get their shares (all: `None`);
    /// terms without a flagged point are skipped.
    pub fn add_bound_blocks(&self, rest: &[P3], k: &mut [[f64; 6]], c: &mut [f64], only: Option<&[bool]>) {
        use super::model::{sym_add, sym_outer};
        let flagged = |q: u32| only.is_none_or(|f| f[q as usize]);
        let mut add = |p: &[u32], g: &[V3], tk: f64, tc: f64| {
            let total: f64 = g.iter().map(|g| g.norm()).sum();
            for (i, &q) in p.iter().enumerate() {
                let n = g[i].norm();
                if n > 0.0 && flagged(q) {
                    let outer = sym_outer(&(g[i] / n));
                    sym_add(&mut k[q as usize], &outer, tk * n * total);
                    c[q as usize] += 0.5 * tc * n * total;
                }
            }
        };
        for t in self.areas.iter().filter(|t| t.p.iter().any(|&q| flagged(q))) {
            if let Some((_, g)) = area_gradient(t.p.map(|i| rest[i as usize])) {
                let g = g.map(|g| g / t.rest);
                add(&t.p, &g, t.k, t.c);
            }
        }
        for t in self.volumes.iter().filter(|t| t.p.iter().any(|&q| flagged(q))) {
            let (_, g) = volume_gradient(t.p.map(|i| rest[i as usize]));
            let g = g.map(|g| g / t.rest);
            add(&t.p, &g, t.k, t.c);
        }
    }

    /// Flags, in `flags`, every point of a term that has a point flagged
    /// already (a term's stiffness and damping follow its points' masses).
    pub fn spread_flags(&self, flags: &mut [bool]) {
        let mut more = vec![];
        for p in self.areas.iter().map(|t| &t.p[..]).chain(self.volumes.iter().map(|t| &t.p[..])) {
            if p.iter().any(|&q| flags[q as usize]) {
                more.extend_from_slice(p);
            }
        }
        for q in more {
            flags[q as usize] = true;
        }
    }

    /// Multiplies the damping by `r` (the masses were scaled by r^2).
    pub fn scale_damping(&mut self, r: f64) {
        self.areas.iter_mut().for_each(|t| t.c *= r);
        self.volumes.iter_mut().for_each(|t| t.c *= r);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prism() -> (Vec<P3>, Vec<f64>, Vec<[u32; 3]>, Vec<u32>) {
        let rest = vec![
            P3::new(0.0, 0.0, 0.0),
            P3::new(0.01, 0.0, 0.0),
            P3::new(0.0, 0.01, 0.0),
            P3::new(0.0, 0.0, -0.004),
            P3::new(0.01, 0.0, -0.004),
            P3::new(0.0, 0.01, -0.004),
        ];
        (rest, vec![1e-3; 6], vec![[0, 1, 2]], vec![3, 4, 5, u32::MAX, u32::MAX, u32::MAX])
    }

    fn terms() -> (Terms, Vec<P3>) {
        let (rest, mass, tris, partner) = prism();
        let p = TermParams { area_stiffness: 1.0, volume_stiffness: 1.0, volume_floor: 0.02 };
        (Terms::build(p, (70e9, 0.22), 0.0, &rest, &mass, &tris, &partner), rest)
    }

    #[test]
    fn a_prism_has_two_area_and_three_volume_terms() {
        let (t, _) = terms();
        assert_eq!((t.areas.len(), t.volumes.len(), t.thin), (2, 3, 0));
        let total: f64 = t.volumes.iter().map(|v| v.rest.abs()).sum();
        // The prism's volume: 0.5 * 0.01^2 * 0.004.
        assert!((total - 2e-7).abs() < 1e-18, "{total}");
    }

    #[test]
    fn forces_are_minus_the_energy_gradient_and_keep_momentum() {
        let (t, rest) = terms();
        let mut x = rest.clone();
        for (i, p) in x.iter_mut().enumerate() {
            *p += V3::new(1e-4 * (i as f64).sin(), 2e-4 * (i as f64 * 1.3).cos(), -1e-4 * i as f64);
        }
        let v = vec![V3::zeros(); 6];
        let mut f = vec![V3::zeros(); 6];
        t.add_forces(&x, &v, &mut f);
        let h = 1e-9;
        for i in 0..6 {
            for d in 0..3 {
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[i][d] += h;
                xm[i][d] -= h;
                let g = (t.energy(&xp) - t.energy(&xm)) / (2.0 * h);
                let scale = f.iter().map(|f| f.norm()).fold(0.0, f64::max);
                assert!((f[i][d] + g).abs() < 1e-5 * scale, "point {i} axis {d}: {} vs {}", f[i][d], -g);
            }
        }
        let sum: V3 = f.iter().sum();
        let torque: V3 = x.iter().zip(&f).map(|(p, f)| p.coords.cross(f)).sum();
        let scale = f.iter().map(|f| f.norm()).sum::<f64>();
        assert!(sum.norm() < 1e-12 * scale && torque.norm() < 1e-12 * scale, "{sum} {torque}");
    }

    #[test]
    fn a_flat_element_gets_no_volume_terms() {
        let (mut rest, mass, tris, partner) = prism();
        for p in &mut rest[3..] {
            p.z = -1e-6;
        }
        let p = TermParams { area_stiffness: 0.0, volume_stiffness: 1.0, volume_floor: 0.02 };
        let t = Terms::build(p, (70e9, 0.22), 0.05, &rest, &mass, &tris, &partner);
        assert_eq!((t.volumes.len(), t.thin), (0, 3));
        assert!(TermParams { volume_floor: 1.0, ..p }.validate().is_err());
        assert!(TermParams { area_stiffness: f64::NAN, ..p }.validate().is_err());
    }

    #[test]
    fn damping_takes_energy_and_never_gives_it() {
        let (rest, mass, tris, partner) = prism();
        let p = TermParams { area_stiffness: 1.0, volume_stiffness: 1.0, volume_floor: 0.02 };
        let t = Terms::build(p, (70e9, 0.22), 0.1, &rest, &mass, &tris, &partner);
        let v: Vec<V3> = (0..6).map(|i| V3::new(0.1 * i as f64, -0.05, 0.02 * (i % 2) as f64)).collect();
        let mut f = vec![V3::zeros(); 6];
        t.add_forces(&rest, &v, &mut f);
        // At rest (C = 0) only damping acts: its power is <= 0.
        let power: f64 = f.iter().zip(&v).map(|(f, v)| f.dot(v)).sum();
        assert!(power < -1e-9, "damping power {power} W: must be negative");
    }
}
