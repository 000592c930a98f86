//! Scene stage: a URDF (or a bare mesh file) in, placed raw triangle meshes
//! per link out.
//!
//! Entry point: [`load`]. It reads the URDF and the mesh files it names (this
//! is the pipeline's input stage, so it does I/O; everything after it does
//! not), resolves `package://` URIs without ROS ([`Resolver`]), computes each
//! link's world pose from the joint tree at the zero configuration, merges a
//! link's visuals into one mesh in the link frame, and decides from the config
//! and the URDF's `<shatter .../>` tags which links are breakable.

mod resolve;
mod urdf;

pub use resolve::{Resolver, Unresolved};

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use serde::Serialize;

use crate::{
    config::Config,
    mesh::{MeshError, MeshFormat, Rgba, TriMesh},
};

/// Pose from URDF `xyz` (m) and `rpy` (rad; fixed axes x, y, z, i.e.
/// R = Rz(yaw) * Ry(pitch) * Rx(roll)).
pub fn pose_from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

/// Serializes a path as a string, replacing bytes that are not UTF-8.
fn lossy_path<S: serde::Serializer>(p: &Path, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&p.to_string_lossy())
}

/// What kind of file the scene came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SceneKind {
    /// A URDF robot or scene description.
    Urdf,
    /// A bare mesh file: one breakable object.
    Mesh,
}

/// A visual's geometry, as the URDF gives it (sizes in m).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum Geometry {
    /// A mesh file.
    Mesh {
        /// The URI as written.
        uri: String,
        /// The file it resolved to (shown lossily if not UTF-8).
        #[serde(serialize_with = "lossy_path")]
        path: PathBuf,
        /// Per-axis scale, unitless.
        scale: [f64; 3],
    },
    /// A box with these edge lengths, m.
    Box {
        /// Edge lengths, m.
        size: [f64; 3],
    },
    /// A cylinder along z, m.
    Cylinder {
        /// Radius, m.
        radius: f64,
        /// Length, m.
        length: f64,
    },
    /// A sphere, m.
    Sphere {
        /// Radius, m.
        radius: f64,
    },
    /// A capsule along z: `length` of straight part, hemispherical ends, m.
    Capsule {
        /// Radius, m.
        radius: f64,
        /// Length of the cylindrical part, m.
        length: f64,
    },
}

/// One `<visual>` of a link.
#[derive(Debug, Clone, PartialEq)]
pub struct Visual {
    /// The visual's `name` attribute.
    pub name: Option<String>,
    /// Pose of the geometry in the link frame.
    pub origin: Isometry3<f64>,
    /// The geometry.
    pub geometry: Geometry,
    /// Colour from the URDF material (or the mesh file's own).
    pub color: Option<Rgba>,
    /// Line of the `<visual>` element in the URDF (1-based).
    pub line: Option<u32>,
    /// Its triangles in the link's merged mesh ([`Link::mesh`]).
    pub triangles: std::ops::Range<usize>,
}

/// Where a link's breakable settings came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BreakableSource {
    /// The config's `links` table.
    Config,
    /// A `<shatter .../>` element in the URDF (in `<link>` or `<gazebo reference>`).
    UrdfTag,
    /// A bare mesh file given as the scene.
    BareMesh,
}

/// A breakable link's material and shell thickness.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Breakable {
    /// Material name (a key of the materials table).
    pub material: String,
    /// Shell thickness, m.
    pub thickness: f64,
    /// Where these settings came from.
    pub source: BreakableSource,
}

/// A link of the scene, placed.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    /// The link's name (also the object's name in ROS messages).
    pub name: String,
    /// The joint that attaches it to its parent, and the parent link.
    pub parent: Option<(String, String)>,
    /// Pose of the link frame in the world frame (zero joint configuration).
    pub world_pose: Isometry3<f64>,
    /// Its visuals.
    pub visuals: Vec<Visual>,
    /// All visuals merged into one raw mesh in the link frame, m (not cleaned).
    pub mesh: TriMesh,
    /// Breakable settings; `None`: static scenery.
    pub breakable: Option<Breakable>,
    /// Line of the `<link>` element in the URDF (1-based).
    pub line: Option<u32>,
}

/// A loaded scene.
#[derive(Debug, Clone)]
pub struct Scene {
    /// Robot name (URDF) or file stem (bare mesh).
    pub name: String,
    /// The file it was loaded from.
    pub source: PathBuf,
    /// URDF or bare mesh.
    pub kind: SceneKind,
    /// Links, in URDF document order.
    pub links: Vec<Link>,
    /// Non-fatal problems met while loading (skipped links, extra roots, ...).
    pub warnings: Vec<String>,
}

impl Scene {
    /// The link called `name`.
    pub fn link(&self, name: &str) -> Option<&Link> {
        self.links.iter().find(|l| l.name == name)
    }

    /// The breakable links.
    pub fn breakables(&self) -> impl Iterator<Item = &Link> {
        self.links.iter().filter(|l| l.breakable.is_some())
    }
}

/// Everything the scene stage can refuse. Messages name the file, the link
/// and, where known, the line.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// A file could not be read.
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is neither a URDF nor a mesh format we read.
    #[error("{}: not a scene: expected a URDF (.urdf, .xml) or a mesh (.stl, .obj, .dae)", path.display())]
    UnknownFileType {
        /// The file.
        path: PathBuf,
    },
    /// The URDF is not valid UTF-8.
    #[error("{}:{line}: not valid UTF-8 (byte offset {offset})", path.display())]
    NotUtf8 {
        /// The file.
        path: PathBuf,
        /// Byte offset of the first invalid byte.
        offset: usize,
        /// Its line (1-based).
        line: usize,
    },
    /// The XML does not parse.
    #[error("{}:{line}:{column}: malformed XML: {message}", path.display())]
    Xml {
        /// The file.
        path: PathBuf,
        /// Line, 1-based.
        line: u32,
        /// Column, 1-based.
        column: u32,
        /// What the parser said.
        message: String,
    },
    /// The XML parses but is not a URDF we accept.
    #[error("{}{}: {message}", path.display(), line.map(|l| format!(":{l}")).unwrap_or_default())]
    Urdf {
        /// The file.
        path: PathBuf,
        /// Line, if known.
        line: Option<u32>,
        /// What is wrong.
        message: String,
    },
    /// A mesh URI does not resolve.
    #[error("{}:{line}: link '{link}': cannot resolve '{uri}': {reason}", path.display())]
    Unresolved {
        /// The URDF.
        path: PathBuf,
        /// Line of the mesh element.
        line: u32,
        /// The link.
        link: String,
        /// The URI.
        uri: String,
        /// Why.
        reason: Unresolved,
    },
    /// A link's mesh file is missing or unreadable.
    #[error("{at}link '{link}': cannot read mesh {}: {source}", path.display())]
    MeshFile {
        /// Where in the URDF ("file:line: "), or empty.
        at: String,
        /// The link.
        link: String,
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A link's mesh file or primitive is invalid.
    #[error("{at}link '{link}': {source}")]
    Mesh {
        /// Where in the URDF ("file:line: "), or empty.
        at: String,
        /// The link.
        link: String,
        /// The mesh error.
        source: MeshError,
    },
    /// A mesh file has an extension we do not read.
    #[error("link '{link}': {}: unsupported mesh format (expected .stl, .obj or .dae)", path.display())]
    UnsupportedMesh {
        /// The link.
        link: String,
        /// The file.
        path: PathBuf,
    },
    /// The joint graph is not a tree.
    #[error("{}: joint graph is not a tree: {message}", path.display())]
    Tree {
        /// The URDF.
        path: PathBuf,
        /// Cycle, second parent, unknown link, ...
        message: String,
    },
    /// A configuration value needed by the scene is invalid.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
}

/// Loads the scene at `path` (URDF or bare mesh) with `config`.
pub fn load(path: &Path, config: &Config) -> Result<Scene, SceneError> {
    let is_urdf = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "urdf" | "xml"));
    if is_urdf {
        let bytes =
            std::fs::read(path).map_err(|source| SceneError::Read { path: path.to_path_buf(), source })?;
        let base = path.parent().unwrap_or(Path::new("."));
        let base = if base.as_os_str().is_empty() { Path::new(".") } else { base };
        let resolver = Resolver::from_env(&resolved_packages(config), base);
        let scene = urdf::load_urdf(path, &bytes, config, &resolver)?;
        log_scene(&scene);
        return Ok(scene);
    }
    if MeshFormat::from_path(path).is_some() {
        let scene = load_bare_mesh(path, config)?;
        log_scene(&scene);
        return Ok(scene);
    }
    Err(SceneError::UnknownFileType { path: path.to_path_buf() })
}

fn log_scene(scene: &Scene) {
    tracing::info!(
        "scene '{}' from {}: {} links, {} breakable",
        scene.name,
        scene.source.display(),
        scene.links.len(),
        scene.breakables().count()
    );
    for l in &scene.links {
        let t = l.world_pose.translation.vector;
        tracing::debug!(
            "link '{}': {} visuals, {} raw triangles, at ({:.4}, {:.4}, {:.4}) m{}",
            l.name,
            l.visuals.len(),
            l.mesh.triangles.len(),
            t.x,
            t.y,
            t.z,
            l.breakable
                .as_ref()
                .map(|b| format!(", breakable {} {} m", b.material, b.thickness))
                .unwrap_or_default()
        );
    }
    for w in &scene.warnings {
        tracing::debug!("scene warning: {w}");
    }
}

/// Loads URDF text that did not come from a file (e.g. `/robot_description`);
/// relative mesh paths resolve against `base_dir`.
pub fn load_urdf_str(name: &str, text: &str, base_dir: &Path, config: &Config) -> Result<Scene, SceneError> {
    let resolver = Resolver::from_env(&resolved_packages(config), base_dir);
    urdf::load_urdf(Path::new(name), text.as_bytes(), config, &resolver)
}

fn resolved_packages(config: &Config) -> std::collections::BTreeMap<String, PathBuf> {
    config.packages.iter().map(|(k, v)| (k.clone(), config.resolve(v))).collect()
}

fn load_bare_mesh(path: &Path, config: &Config) -> Result<Scene, SceneError> {
    let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "object".into());
    let mut cache = MeshCache::default();
    let mesh = cache.get("", &name, path)?.clone();
    let material = config.materials.get(&config.default_material, " (default_material)")?;
    let color = mesh.colors.first().copied().or(Some(material.color));
    Ok(Scene {
        name: name.clone(),
        source: path.to_path_buf(),
        kind: SceneKind::Mesh,
        links: vec![Link {
            name: name.clone(),
            parent: None,
            world_pose: config.world_pose.isometry(),
            visuals: vec![Visual {
                name: None,
                origin: Isometry3::identity(),
                geometry: Geometry::Mesh {
                    uri: path.display().to_string(),
                    path: path.to_path_buf(),
                    scale: [1.0; 3],
                },
                color,
                line: None,
                triangles: 0..mesh.triangles.len(),
            }],
            mesh,
            breakable: Some(Breakable {
                material: material.name.clone(),
                thickness: material.default_thickness,
                source: BreakableSource::BareMesh,
            }),
            line: None,
        }],
        warnings: vec![],
    })
}

/// Parsed mesh files by path, so a file used by several visuals is read once.
#[derive(Default)]
pub(crate) struct MeshCache {
    by_path: std::collections::HashMap<PathBuf, TriMesh>,
}

impl MeshCache {
    pub(crate) fn get(&mut self, at: &str, link: &str, path: &Path) -> Result<&TriMesh, SceneError> {
        if !self.by_path.contains_key(path) {
            let m = read_mesh_file(at, link, path)?;
            self.by_path.insert(path.to_path_buf(), m);
        }
        Ok(&self.by_path[path])
    }
}

fn read_mesh_file(at: &str, link: &str, path: &Path) -> Result<TriMesh, SceneError> {
    let format = MeshFormat::from_path(path)
        .ok_or_else(|| SceneError::UnsupportedMesh { link: link.into(), path: path.to_path_buf() })?;
    let bytes = std::fs::read(path).map_err(|source| SceneError::MeshFile {
        at: at.into(),
        link: link.into(),
        path: path.to_path_buf(),
        source,
    })?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let read_aux = |p: &Path| std::fs::read(if p.is_absolute() { p.to_path_buf() } else { dir.join(p) });
    let mesh = crate::mesh::parse(path, &bytes, format, read_aux).map_err(|source| SceneError::Mesh {
        at: at.into(),
        link: link.into(),
        source,
    })?;
    if let Some(v) = mesh.first_non_finite() {
        return Err(SceneError::Mesh {
            at: at.into(),
            link: link.into(),
            source: MeshError::NonFinite { name: path.display().to_string(), vertex: v },
        });
    }
    if mesh.triangles.is_empty() {
        return Err(SceneError::Mesh {
            at: at.into(),
            link: link.into(),
            source: MeshError::Empty {
                name: path.display().to_string(),
                why: " (no triangles in the file)".into(),
            },
        });
    }
    Ok(mesh)
}
