//! Fragments stage: the connected components of a cracking shell as closed
//! surfaces with their mass and motion. Pure: no I/O.
//!
//! Entry point: [`extract`]. Each fragment's surface is closed: its
//! triangles of S, the matching triangles of S' (wound the other way), and
//! a side quad between S and S' on every boundary edge of its part of S:
//! the crack faces, and the rim of an open input mesh. Brittle fragments are
//! placed rigidly (their rest shape moved by the least-squares rigid fit of
//! their mass points, paper 4.2.4); ductile ones show the deformed points.
//! [`mass`] computes exact mass properties and the rigid fit.

pub mod mass;

use nalgebra::Isometry3;
use serde::Serialize;

use crate::{
    fracture::{Fracture, NONE},
    geom::P3,
    mesh::TriMesh,
    springs::Simulator,
};

pub use mass::{best_fit_pose, obb_pca, of_closed_surface, rigid_fit, MassProperties, Obb, RigidMotion};

/// How a fragment's surface is placed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub enum Placement {
    /// The rest shape moved by the rigid fit of the points (brittle).
    #[default]
    Rigid,
    /// The deformed points themselves (ductile; one layer: S' follows S
    /// with the fitted rotation).
    Deformed,
}

/// One fragment.
#[derive(Debug, Clone, PartialEq)]
pub struct Fragment {
    /// Index among the fragments, largest mass first.
    pub id: u32,
    /// Triangles of S it holds (indices into the model's triangles).
    pub triangles: Vec<u32>,
    /// Its mass points (outer and inner).
    pub points: Vec<u32>,
    /// Sum of its points' masses, kg.
    pub mass: f64,
    /// Rigid motion fitted to its points (velocities m/s, rad/s).
    pub motion: RigidMotion,
    /// Rigid transform from the rest shape to the current placement.
    pub pose: Isometry3<f64>,
    /// Closed surface in the current placement, m.
    pub surface: TriMesh,
    /// Number of side faces (crack faces and rim), triangles.
    pub side_triangles: usize,
    /// Mass properties of the closed surface with the material density
    /// (`None` if the surface encloses no positive volume, e.g. zero depth).
    pub solid: Option<MassProperties>,
}

impl Fragment {
    /// The shell elements of its surface, when it is laid out as
    /// [`extract`] and [`closed_shell`] lay it out (outer vertices
    /// 0..n, their inner copies n..2n; each outer triangle followed by its
    /// inner copy wound the other way; side triangles last): per outer
    /// triangle (a, b, c), the prism [a, b, c, a + n, b + n, c + n]
    /// (indices into `surface.positions`). `None` for any other surface.
    pub fn shell_elements(&self) -> Option<Vec<[u32; 6]>> {
        shell_elements(&self.surface, self.side_triangles)
    }
}

/// [`Fragment::shell_elements`] of a closed surface `surface` with
/// `side_triangles` side triangles at its end.
pub fn shell_elements(surface: &TriMesh, side_triangles: usize) -> Option<Vec<[u32; 6]>> {
    let (p, t) = (surface.positions.len(), &surface.triangles);
    if !p.is_multiple_of(2) || t.len() < side_triangles || !(t.len() - side_triangles).is_multiple_of(2) {
        return None;
    }
    let n = (p / 2) as u32;
    let pairs = (t.len() - side_triangles) / 2;
    let mut out = Vec::with_capacity(pairs);
    for k in 0..pairs {
        let ([a, b, c], inner) = (t[2 * k], t[2 * k + 1]);
        if a >= n || b >= n || c >= n || inner != [c + n, b + n, a + n] {
            return None;
        }
        out.push([a, b, c, a + n, b + n, c + n]);
    }
    (!out.is_empty()).then_some(out)
}

/// The closed surface of a whole, unbroken thick shell: S, S' wound the
/// other way, and side quads on the boundary edges of S (the rim of an open
/// mesh), m. Its volume is the shell's.
pub fn closed_shell(shell: &crate::shell::Shell) -> TriMesh {
    let mut positions = shell.outer.positions.clone();
    positions.extend_from_slice(&shell.inner);
    let (triangles, _) = close(&shell.outer.triangles, shell.outer.positions.len() as u32);
    TriMesh { positions, triangles, colors: vec![] }
}

/// The triangles closing a shell piece whose outer triangles are `outer`
/// (local indices; vertex i's inner partner is n + i): S, S' wound the
/// other way, and two triangles per boundary edge of S between them.
/// Returns the triangles and the number of side triangles.
fn close(outer: &[[u32; 3]], n: u32) -> (Vec<[u32; 3]>, usize) {
    let mut triangles = Vec::with_capacity(2 * outer.len() + 16);
    // The directed edges of S by their first vertex (counting sort: each
    // vertex's targets in start[a]..start[a + 1] of `to`).
    let mut start = vec![0u32; n as usize + 1];
    for &[a, b, c] in outer {
        triangles.push([a, b, c]);
        triangles.push([c + n, b + n, a + n]);
        for v in [a, b, c] {
            start[v as usize + 1] += 1;
        }
    }
    for i in 0..n as usize {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut to = vec![0u32; 3 * outer.len()];
    for &[a, b, c] in outer {
        for (p, q) in [(a, b), (b, c), (c, a)] {
            to[fill[p as usize] as usize] = q;
            fill[p as usize] += 1;
        }
    }
    let targets = |a: u32| start[a as usize] as usize..start[a as usize + 1] as usize;
    // A directed edge (a, b) without its reverse (b, a) is on the boundary;
    // visited in (a, b) order, so the side triangles come out sorted.
    let mut side = 0;
    for a in 0..n {
        to[targets(a)].sort_unstable();
    }
    for a in 0..n {
        for &b in &to[targets(a)] {
            if !to[targets(b)].contains(&a) {
                triangles.push([a, a + n, b + n]);
                triangles.push([a, b + n, b]);
                side += 2;
            }
        }
    }
    (triangles, side)
}

/// The fragments of the shell simulated by `sim` and cracked by `fr`, with
/// material density `density` (kg/m^3), largest mass first.
pub fn extract(fr: &Fracture, sim: &Simulator, density: f64, placement: Placement) -> Vec<Fragment> {
    let m = &sim.model;
    let groups = fr.components.groups();
    let mut out: Vec<Fragment> = Vec::with_capacity(groups.len());
    // Point -> local index in the piece at hand, NONE outside it (reset
    // after each piece).
    let mut local_of = vec![NONE; m.points];
    for tris in groups {
        if tris.is_empty() {
            continue;
        }
        // Outer vertices of the piece, ascending (each once: `local_of`
        // holds NONE for a vertex not yet seen in this piece).
        let mut outer: Vec<u32> = Vec::with_capacity(tris.len() / 2 + 3);
        for &t in &tris {
            for p in m.triangles[t as usize] {
                if local_of[p as usize] == NONE {
                    local_of[p as usize] = 0;
                    outer.push(p);
                }
            }
        }
        outer.sort_unstable();
        let mut points = outer.clone();
        points.extend(outer.iter().map(|&p| fr.partner[p as usize]).filter(|&q| q != NONE));
        let pm: Vec<f64> = points.iter().map(|&p| m.mass[p as usize]).collect();
        let px: Vec<P3> = points.iter().map(|&p| sim.state.x[p as usize]).collect();
        let pv: Vec<_> = points.iter().map(|&p| sim.state.v[p as usize]).collect();
        let prest: Vec<P3> = points
            .iter()
            .map(|&p| if m.surface[p as usize] { m.rest[p as usize] } else { fr.inner_rest[p as usize] })
            .collect();
        let motion = rigid_fit(&pm, &px, &pv);
        let pose = best_fit_pose(&prest, &px, &pm);
        // Local indices: outer vertex i -> i, its inner position -> n + i.
        let n = outer.len();
        for (i, &p) in outer.iter().enumerate() {
            local_of[p as usize] = i as u32;
        }
        let mut positions = Vec::with_capacity(2 * n);
        for &p in &outer {
            positions.push(match placement {
                Placement::Rigid => pose * m.rest[p as usize],
                Placement::Deformed => sim.state.x[p as usize],
            });
        }
        for &p in &outer {
            let q = fr.partner[p as usize];
            positions.push(match placement {
                Placement::Rigid => pose * fr.inner_rest[p as usize],
                Placement::Deformed if q != NONE => sim.state.x[q as usize],
                Placement::Deformed => {
                    sim.state.x[p as usize] + pose.rotation * (fr.inner_rest[p as usize] - m.rest[p as usize])
                }
            });
        }
        let local_tris: Vec<[u32; 3]> =
            tris.iter().map(|&t| m.triangles[t as usize].map(|p| local_of[p as usize])).collect();
        for &p in &outer {
            local_of[p as usize] = NONE;
        }
        let (triangles, side) = close(&local_tris, n as u32);
        let surface = TriMesh { positions, triangles, colors: vec![] };
        let solid = of_closed_surface(&surface.positions, &surface.triangles, density).ok();
        out.push(Fragment {
            id: 0,
            triangles: tris,
            points,
            mass: pm.iter().sum(),
            motion,
            pose,
            surface,
            side_triangles: side,
            solid,
        });
    }
    out.sort_by(|a, b| b.mass.total_cmp(&a.mass).then(a.triangles[0].cmp(&b.triangles[0])));
    for (i, f) in out.iter_mut().enumerate() {
        f.id = i as u32;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::P3;

    #[test]
    fn shell_elements_are_read_off_the_closed_layout_only() {
        // One element: an outer triangle, its inner copy 0.1 below, closed
        // by the side quads of its three (boundary) edges.
        let outer = [P3::new(0.0, 0.0, 0.0), P3::new(1.0, 0.0, 0.0), P3::new(0.0, 1.0, 0.0)];
        let mut positions = outer.to_vec();
        positions.extend(outer.iter().map(|p| p - crate::geom::V3::z() * 0.1));
        let (triangles, side) = close(&[[0, 1, 2]], 3);
        let surface = TriMesh { positions, triangles, colors: vec![] };
        assert_eq!(side, 6);
        assert!(of_closed_surface(&surface.positions, &surface.triangles, 1.0).is_ok());
        assert_eq!(shell_elements(&surface, side), Some(vec![[0, 1, 2, 3, 4, 5]]));
        // Another side count, another order, an odd vertex count: none.
        assert_eq!(shell_elements(&surface, 0), None);
        let mut swapped = surface.clone();
        swapped.triangles.swap(0, 1);
        assert_eq!(shell_elements(&swapped, side), None);
        let mut odd = surface.clone();
        odd.positions.push(P3::origin());
        assert_eq!(shell_elements(&odd, side), None);
    }
}
