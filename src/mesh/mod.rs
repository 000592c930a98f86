//! Mesh stage: raw triangle soups in, clean, consistently oriented triangle
//! meshes out, with a report of what was found and fixed.
//!
//! Entry point: [`prepare`] (clean, then optionally subdivide, then analyse).
//! The pieces are public for the stages that need only one of them:
//! [`parse`] (file bytes to a mesh, no I/O of its own), [`primitives`]
//! (tessellated URDF shapes), [`clean`], [`analyze`], [`subdivide`].
//!
//! Coordinates are metres, `f64`. Triangles are counter-clockwise seen from
//! outside (right-hand rule gives the outward normal).

mod analysis;
mod clean;
mod parse;
pub mod primitives;
pub mod regularize;
mod subdivide;

pub use analysis::{analyze, self_intersections_of, self_intersections_with, MeshReport};
pub use clean::{clean, CleanOptions, CleanReport};
pub use parse::{parse, MeshFormat};
pub use regularize::regularize;
pub use subdivide::subdivide;

use serde::Serialize;

use crate::geom::{Aabb, P3};

/// An RGBA colour, each channel in [0, 1].
pub type Rgba = [f32; 4];

/// An indexed triangle mesh, metres.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions, metres.
    pub positions: Vec<P3>,
    /// Triangles as indices into `positions`, counter-clockwise from outside.
    pub triangles: Vec<[u32; 3]>,
    /// Per-triangle colour; empty when the source had none.
    pub colors: Vec<Rgba>,
}

impl TriMesh {
    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Corner positions of triangle `t`.
    #[inline]
    pub fn corners(&self, t: usize) -> [P3; 3] {
        let [a, b, c] = self.triangles[t];
        [self.positions[a as usize], self.positions[b as usize], self.positions[c as usize]]
    }

    /// Bounding box of the vertices.
    pub fn aabb(&self) -> Aabb {
        Aabb::from_points(&self.positions)
    }

    /// Appends `other`, renumbering its vertices. Colours are kept when either
    /// mesh has them (the other gets `fill`).
    pub fn append(&mut self, other: &TriMesh, fill: Rgba) {
        let base = self.positions.len() as u32;
        if !other.colors.is_empty() || !self.colors.is_empty() {
            self.colors.resize(self.triangles.len(), fill);
            if other.colors.is_empty() {
                self.colors.extend(std::iter::repeat_n(fill, other.triangles.len()));
            } else {
                self.colors.extend_from_slice(&other.colors);
            }
        }
        self.positions.extend_from_slice(&other.positions);
        self.triangles.extend(other.triangles.iter().map(|t| [t[0] + base, t[1] + base, t[2] + base]));
    }

    /// Applies a rigid transform (or any isometry) to every vertex.
    pub fn transform(&mut self, iso: &nalgebra::Isometry3<f64>) {
        for p in &mut self.positions {
            *p = iso * *p;
        }
    }

    /// Scales each axis. A negative determinant would mirror the mesh; callers
    /// reject such scales before they get here.
    pub fn scale(&mut self, s: [f64; 3]) {
        for p in &mut self.positions {
            p.x *= s[0];
            p.y *= s[1];
            p.z *= s[2];
        }
    }

    /// Reverses the winding of every triangle.
    pub fn flip(&mut self) {
        for t in &mut self.triangles {
            t.swap(1, 2);
        }
    }

    /// The first vertex with a non-finite coordinate, if any.
    pub fn first_non_finite(&self) -> Option<usize> {
        self.positions.iter().position(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()))
    }
}

/// Everything the mesh stage can refuse.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// The file's bytes do not parse as the format.
    #[error("{name}: cannot parse {format} mesh: {message}")]
    Parse {
        /// File name or description of the source.
        name: String,
        /// The format tried.
        format: MeshFormat,
        /// What the parser said.
        message: String,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("{name}: vertex {vertex} has a non-finite coordinate")]
    NonFinite {
        /// The mesh.
        name: String,
        /// Index of the offending vertex.
        vertex: usize,
    },
    /// A triangle references a vertex that does not exist.
    #[error("{name}: triangle {triangle} references vertex {vertex}, but there are {count} vertices")]
    BadIndex {
        /// The mesh.
        name: String,
        /// Index of the triangle.
        triangle: usize,
        /// The missing vertex index.
        vertex: u32,
        /// Number of vertices.
        count: usize,
    },
    /// The mesh has no triangles (before or after cleaning).
    #[error("{name}: mesh is empty{why}")]
    Empty {
        /// The mesh.
        name: String,
        /// Why: e.g. " after dropping 12 degenerate triangles".
        why: String,
    },
    /// A primitive or option has an invalid size.
    #[error("{name}: {message}")]
    InvalidShape {
        /// The mesh or primitive.
        name: String,
        /// What is wrong.
        message: String,
    },
}

/// Triangles incident to each vertex (CSR).
#[derive(Debug, Clone)]
pub struct Incidence {
    start: Vec<u32>,
    tris: Vec<u32>,
}

impl Incidence {
    /// The incidence of `mesh`.
    pub fn new(mesh: &TriMesh) -> Incidence {
        let nv = mesh.positions.len();
        let mut start = vec![0u32; nv + 1];
        for t in &mesh.triangles {
            for &v in t {
                start[v as usize + 1] += 1;
            }
        }
        for i in 0..nv {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut tris = vec![0u32; start[nv] as usize];
        for (ti, t) in mesh.triangles.iter().enumerate() {
            for &v in t {
                tris[fill[v as usize] as usize] = ti as u32;
                fill[v as usize] += 1;
            }
        }
        Incidence { start, tris }
    }

    /// Triangles using vertex `v`, ascending.
    #[inline]
    pub fn of(&self, v: usize) -> &[u32] {
        &self.tris[self.start[v] as usize..self.start[v + 1] as usize]
    }
}

/// Number of edges used by more than two triangles.
pub fn count_non_manifold_edges(mesh: &TriMesh) -> usize {
    let e = clean::Edges::new(&mesh.triangles);
    (0..e.len()).filter(|&k| e.users(k).len() > 2).count()
}

/// Options of the whole mesh stage.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct MeshOptions {
    /// Cleaning options.
    #[serde(flatten)]
    pub clean: CleanOptions,
    /// Split edges longer than this, metres (the paper's fracture-resolution
    /// preprocessing). `None`: no subdivision.
    pub max_edge_length: Option<f64>,
    /// Run the (BVH-accelerated, exact) self-intersection search in the report.
    pub find_self_intersections: bool,
}

impl Default for MeshOptions {
    fn default() -> Self {
        MeshOptions { clean: CleanOptions::default(), max_edge_length: None, find_self_intersections: true }
    }
}

/// A cleaned mesh with what cleaning did and what analysis found.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// The clean mesh.
    pub mesh: TriMesh,
    /// What cleaning changed.
    pub cleaning: CleanReport,
    /// Analysis of the clean mesh.
    pub report: MeshReport,
}

/// The mesh stage's entry point: clean `raw`, subdivide long edges if asked,
/// analyse the result. `name` is used in error messages.
pub fn prepare(name: &str, raw: &TriMesh, opts: &MeshOptions) -> Result<Prepared, MeshError> {
    let (mut mesh, cleaning) = clean(name, raw, &opts.clean)?;
    if let Some(l) = opts.max_edge_length {
        if !(l.is_finite() && l > 0.0) {
            return Err(MeshError::InvalidShape {
                name: name.into(),
                message: format!("max_edge_length must be a positive length in metres, got {l}"),
            });
        }
        mesh = subdivide(&mesh, l);
    }
    let report = analyze(&mesh, opts.find_self_intersections);
    tracing::debug!(
        "{name}: cleaned {} -> {} triangles ({} welded, {} degenerate, {} duplicate, {} flipped); {} components, {} holes, {} self-intersecting pairs",
        cleaning.input_triangles,
        report.triangles,
        cleaning.welded_vertices,
        cleaning.degenerate_triangles,
        cleaning.duplicate_triangles,
        cleaning.flipped_triangles,
        report.components,
        report.boundary_loops,
        report.self_intersecting_pairs
    );
    Ok(Prepared { mesh, cleaning, report })
}

/// The automatic edge-length target, m, of a breakable object of
/// bounding-box diagonal `diagonal` and shell thickness `thickness` (m),
/// with about `edges` edges across the diagonal (unitless):
/// max(diagonal / edges, 2 * thickness). Primitives of breakable links are
/// tessellated finer than this (target / 1.5) by the scene loader, and
/// `pipeline::Breakable` regularizes every mesh to it.
pub fn auto_resolution(diagonal: f64, thickness: f64, edges: f64) -> f64 {
    (diagonal / edges).max(2.0 * thickness)
}
