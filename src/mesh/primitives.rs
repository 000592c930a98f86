//! Closed, well-shaped triangle meshes for the URDF primitive shapes, and a
//! lathe (surface of revolution) for procedural assets.
//!
//! All shapes are centred at the origin of their frame, as URDF defines them:
//! boxes axis-aligned, cylinders and capsules along z. Sizes in metres.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use super::{MeshError, TriMesh};
use crate::geom::P3;

/// How finely primitives are tessellated.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Tessellation {
    /// Segments around the axis of cylinders and capsules (at least 3).
    pub segments: u32,
    /// Icosphere subdivision level for spheres (0 = icosahedron, 20 faces;
    /// each level multiplies the face count by 4). At most 7.
    pub sphere_subdivisions: u32,
    /// Target edge length for boxes and cylinder sides, metres: faces are
    /// split into a grid with edges no longer than this. `None`: as coarse as
    /// the shape allows (2 triangles per box face).
    pub max_edge: Option<f64>,
}

impl Default for Tessellation {
    fn default() -> Self {
        Tessellation { segments: 32, sphere_subdivisions: 3, max_edge: None }
    }
}

fn check_len(what: &str, v: f64) -> Result<(), MeshError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(MeshError::InvalidShape {
            name: what.into(),
            message: format!("size must be a finite positive length in metres, got {v}"),
        })
    }
}

fn divisions(len: f64, max_edge: Option<f64>) -> u32 {
    match max_edge {
        Some(m) if m > 0.0 => ((len / m).ceil() as u32).clamp(1, 4096),
        _ => 1,
    }
}

/// A box with edge lengths `size` (metres), centred at the origin.
pub fn cuboid(size: [f64; 3], t: &Tessellation) -> Result<TriMesh, MeshError> {
    for s in size {
        check_len("box", s)?;
    }
    let n: Vec<u32> = size.iter().map(|&s| divisions(s, t.max_edge)).collect();
    let h = [size[0] / 2.0, size[1] / 2.0, size[2] / 2.0];
    // Vertices on the surface of an (n0+1)x(n1+1)x(n2+1) lattice, indexed once.
    let mut index = std::collections::HashMap::new();
    let mut mesh = TriMesh::default();
    let mut vid = |i: u32, j: u32, k: u32, mesh: &mut TriMesh| -> u32 {
        *index.entry((i, j, k)).or_insert_with(|| {
            mesh.positions.push(P3::new(
                -h[0] + size[0] * i as f64 / n[0] as f64,
                -h[1] + size[1] * j as f64 / n[1] as f64,
                -h[2] + size[2] * k as f64 / n[2] as f64,
            ));
            (mesh.positions.len() - 1) as u32
        })
    };
    // For each axis a and side s, a grid over the other two axes (u, v) such
    // that (u, v, a) is right-handed; the side with s = 0 is flipped.
    for a in 0..3 {
        let (u, v) = ((a + 1) % 3, (a + 2) % 3);
        for side in [0u32, n[a]] {
            for i in 0..n[u] {
                for j in 0..n[v] {
                    let mut q = [[0u32; 3]; 4];
                    for (c, (di, dj)) in [(0, 0), (1, 0), (1, 1), (0, 1)].into_iter().enumerate() {
                        q[c][a] = side;
                        q[c][u] = i + di;
                        q[c][v] = j + dj;
                    }
                    let ids: Vec<u32> = q.iter().map(|c| vid(c[0], c[1], c[2], &mut mesh)).collect();
                    let (t1, t2) = ([ids[0], ids[1], ids[2]], [ids[0], ids[2], ids[3]]);
                    if side == 0 {
                        mesh.triangles.push([t1[0], t1[2], t1[1]]);
                        mesh.triangles.push([t2[0], t2[2], t2[1]]);
                    } else {
                        mesh.triangles.push(t1);
                        mesh.triangles.push(t2);
                    }
                }
            }
        }
    }
    Ok(mesh)
}

/// A sphere of `radius` metres: a subdivided icosahedron, vertices projected
/// onto the sphere.
pub fn sphere(radius: f64, t: &Tessellation) -> Result<TriMesh, MeshError> {
    check_len("sphere", radius)?;
    let mut m = icosphere(t.sphere_subdivisions.min(7));
    for p in &mut m.positions {
        *p = P3::from(p.coords * radius);
    }
    Ok(m)
}

/// An open rectangular plate in the plane z = 0, `size` metres, centred at
/// the origin, `divisions` cells along x and y, each cell two triangles
/// with alternating diagonals; normal +z. A thin plate (a tile, a pane, a
/// wall) is a thick shell of this mid- or top surface.
pub fn plate(size: [f64; 2], divisions: [u32; 2]) -> Result<TriMesh, MeshError> {
    check_len("plate", size[0])?;
    check_len("plate", size[1])?;
    let [nx, ny] = divisions.map(|d| d.max(1));
    let mut m = TriMesh::default();
    for j in 0..=ny {
        for i in 0..=nx {
            let x = -0.5 * size[0] + size[0] * i as f64 / nx as f64;
            let y = -0.5 * size[1] + size[1] * j as f64 / ny as f64;
            m.positions.push(P3::new(x, y, 0.0));
        }
    }
    for j in 0..ny {
        for i in 0..nx {
            let a = j * (nx + 1) + i;
            let (b, c, d) = (a + 1, a + nx + 2, a + nx + 1);
            if (i + j) % 2 == 0 {
                m.triangles.extend([[a, b, c], [a, c, d]]);
            } else {
                m.triangles.extend([[a, b, d], [b, c, d]]);
            }
        }
    }
    Ok(m)
}

/// A unit icosphere with `level` subdivisions.
pub fn icosphere(level: u32) -> TriMesh {
    let g = (1.0 + 5f64.sqrt()) / 2.0;
    let raw = [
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
    ];
    let mut pos: Vec<P3> =
        raw.iter().map(|v| P3::from(nalgebra::Vector3::new(v[0], v[1], v[2]).normalize())).collect();
    let mut tris: Vec<[u32; 3]> = vec![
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
    for _ in 0..level {
        let mut mid = std::collections::HashMap::new();
        let mut next = Vec::with_capacity(tris.len() * 4);
        let mut midpoint = |a: u32, b: u32, pos: &mut Vec<P3>| -> u32 {
            let key = (a.min(b), a.max(b));
            *mid.entry(key).or_insert_with(|| {
                let m = (pos[a as usize].coords + pos[b as usize].coords).normalize();
                pos.push(P3::from(m));
                (pos.len() - 1) as u32
            })
        };
        for [a, b, c] in tris {
            let ab = midpoint(a, b, &mut pos);
            let bc = midpoint(b, c, &mut pos);
            let ca = midpoint(c, a, &mut pos);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        tris = next;
    }
    TriMesh { positions: pos, triangles: tris, colors: vec![] }
}

/// A surface of revolution about z of the polyline `profile` = [(r, z), ...]
/// (metres), with `segments` around. Profile points with r = 0 become single
/// pole vertices; the first and last points with r > 0 are left open unless
/// `cap_start` / `cap_end` close them with a flat disc (fan). The profile runs
/// so that the outward side is on its right when walking from start to end in
/// the (r, z) half-plane with z up and r to the right (i.e. bottom to top
/// along the outside).
pub fn lathe(
    profile: &[(f64, f64)],
    segments: u32,
    cap_start: bool,
    cap_end: bool,
) -> Result<TriMesh, MeshError> {
    let bad = |m: &str| MeshError::InvalidShape { name: "lathe".into(), message: m.into() };
    if profile.len() < 2 || segments < 3 {
        return Err(bad("needs at least 2 profile points and 3 segments"));
    }
    if profile.iter().any(|&(r, z)| !(r.is_finite() && z.is_finite() && r >= 0.0)) {
        return Err(bad("profile radii must be finite and non-negative"));
    }
    let n = segments;
    let mut m = TriMesh::default();
    // ring[k] = Ok(first index of an n-vertex ring) or Err(pole index).
    let mut rings: Vec<Result<u32, u32>> = Vec::with_capacity(profile.len());
    for &(r, z) in profile {
        if r == 0.0 {
            m.positions.push(P3::new(0.0, 0.0, z));
            rings.push(Err((m.positions.len() - 1) as u32));
        } else {
            let first = m.positions.len() as u32;
            for s in 0..n {
                let a = 2.0 * PI * s as f64 / n as f64;
                m.positions.push(P3::new(r * a.cos(), r * a.sin(), z));
            }
            rings.push(Ok(first));
        }
    }
    let at = |ring: Result<u32, u32>, s: u32| match ring {
        Ok(f) => f + s % n,
        Err(p) => p,
    };
    for w in rings.windows(2) {
        let (lo, hi) = (w[0], w[1]);
        for s in 0..n {
            let (a, b) = (at(lo, s), at(lo, s + 1));
            let (c, d) = (at(hi, s + 1), at(hi, s));
            // Quad a-b-c-d, counter-clockwise seen from outside.
            if a != b {
                m.triangles.push([a, b, c]);
            }
            if c != d {
                m.triangles.push([a, c, d]);
            }
        }
    }
    let cap = |ring: Result<u32, u32>, z: f64, up: bool, m: &mut TriMesh| {
        if let Ok(f) = ring {
            m.positions.push(P3::new(0.0, 0.0, z));
            let c = (m.positions.len() - 1) as u32;
            for s in 0..n {
                let (a, b) = (f + s, f + (s + 1) % n);
                m.triangles.push(if up { [c, a, b] } else { [c, b, a] });
            }
        }
    };
    if cap_start {
        cap(rings[0], profile[0].1, false, &mut m);
    }
    if cap_end {
        let last = profile.len() - 1;
        cap(rings[last], profile[last].1, true, &mut m);
    }
    Ok(m)
}

/// A cylinder of `radius` and `length` (metres) along z, centred, closed by
/// flat caps.
pub fn cylinder(radius: f64, length: f64, t: &Tessellation) -> Result<TriMesh, MeshError> {
    check_len("cylinder radius", radius)?;
    check_len("cylinder length", length)?;
    let n = t.segments.max(3);
    let around = 2.0 * PI * radius / n as f64;
    let rows = divisions(length, t.max_edge.or(Some(around.max(length / 64.0))));
    let profile: Vec<(f64, f64)> =
        (0..=rows).map(|i| (radius, -length / 2.0 + length * i as f64 / rows as f64)).collect();
    lathe(&profile, n, true, true)
}

/// A capsule: a cylinder of `radius` and `length` (metres, the straight part)
/// along z with hemispherical ends.
pub fn capsule(radius: f64, length: f64, t: &Tessellation) -> Result<TriMesh, MeshError> {
    check_len("capsule radius", radius)?;
    check_len("capsule length", length)?;
    let n = t.segments.max(4);
    let quarter = (n / 4).max(2);
    let mut profile = vec![(0.0, -length / 2.0 - radius)];
    for i in 1..quarter {
        let a = -PI / 2.0 + PI / 2.0 * i as f64 / quarter as f64;
        profile.push((radius * a.cos(), -length / 2.0 + radius * a.sin()));
    }
    let around = 2.0 * PI * radius / n as f64;
    let rows = divisions(length, t.max_edge.or(Some(around.max(length / 64.0))));
    for i in 0..=rows {
        profile.push((radius, -length / 2.0 + length * i as f64 / rows as f64));
    }
    for i in 1..quarter {
        let a = PI / 2.0 * i as f64 / quarter as f64;
        profile.push((radius * a.cos(), length / 2.0 + radius * a.sin()));
    }
    profile.push((0.0, length / 2.0 + radius));
    lathe(&profile, n, false, false)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::analyze;

    fn closed_and_outward(m: &TriMesh, volume: f64, tol: f64) {
        let r = analyze(m, true);
        assert_eq!(r.boundary_edges, 0, "{r:?}");
        assert_eq!(r.non_manifold_edges, 0);
        assert_eq!(r.components, 1);
        assert_eq!(r.self_intersecting_pairs, 0);
        assert!((r.volume - volume).abs() <= tol * volume, "{} vs {}", r.volume, volume);
    }

    #[test]
    fn box_is_closed_with_exact_volume() {
        let t = Tessellation { max_edge: Some(0.3), ..Default::default() };
        closed_and_outward(&cuboid([1.0, 2.0, 0.5], &t).unwrap(), 1.0, 1e-12);
        closed_and_outward(&cuboid([1.0, 2.0, 0.5], &Tessellation::default()).unwrap(), 1.0, 1e-12);
    }

    #[test]
    fn round_shapes_are_closed() {
        let t = Tessellation::default();
        let s = sphere(0.5, &t).unwrap();
        closed_and_outward(&s, 4.0 / 3.0 * PI * 0.125, 0.01);
        let c = cylinder(0.1, 0.4, &t).unwrap();
        closed_and_outward(&c, PI * 0.01 * 0.4, 0.01);
        let k = capsule(0.1, 0.4, &t).unwrap();
        closed_and_outward(&k, PI * 0.01 * 0.4 + 4.0 / 3.0 * PI * 0.001, 0.02);
    }

    #[test]
    fn bad_sizes_are_errors() {
        let t = Tessellation::default();
        assert!(cuboid([1.0, 0.0, 1.0], &t).is_err());
        assert!(sphere(f64::NAN, &t).is_err());
        assert!(cylinder(-1.0, 1.0, &t).is_err());
    }
}
