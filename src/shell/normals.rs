//! Vertex normals for extrusion.
//!
//! Angle-weighted normals (Thuermer & Wuethrich 1998; the "pseudo-normal" of
//! Baerentzen & Aanaes 2005) depend only on the surface, not on how it is
//! tessellated: a vertex whose fan is split into more triangles on one side
//! keeps its normal. Area weighting leans towards large triangles. Both are
//! offered; `shatter bench shell` measures which gives the thicker shell.

use serde::{Deserialize, Serialize};

use crate::{geom::V3, mesh::TriMesh};

/// How face normals are weighted into vertex normals.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum NormalWeighting {
    /// By the triangle's interior angle at the vertex.
    #[default]
    Angle,
    /// By the triangle's area.
    Area,
}

/// Unit outward vertex normals of `mesh`. A vertex whose weighted sum
/// vanishes (a needle or a perfectly folded fan) gets a zero vector; the
/// shell stage gives such vertices depth 0.
pub fn vertex_normals(mesh: &TriMesh, w: NormalWeighting) -> Vec<V3> {
    let mut n = vec![V3::zeros(); mesh.positions.len()];
    for t in &mesh.triangles {
        let p = [0, 1, 2].map(|k| mesh.positions[t[k] as usize]);
        let face = (p[1] - p[0]).cross(&(p[2] - p[0]));
        match w {
            NormalWeighting::Area => {
                for &v in t {
                    n[v as usize] += face;
                }
            }
            NormalWeighting::Angle => {
                let Some(unit) = face.try_normalize(0.0) else { continue };
                for k in 0..3 {
                    let e1 = p[(k + 1) % 3] - p[k];
                    let e2 = p[(k + 2) % 3] - p[k];
                    let angle = e1.cross(&e2).norm().atan2(e1.dot(&e2));
                    n[t[k] as usize] += unit * angle;
                }
            }
        }
    }
    for v in &mut n {
        *v = v.try_normalize(1e-300).unwrap_or_else(V3::zeros);
    }
    n
}
