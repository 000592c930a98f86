//! `shatter inspect`: what a scene holds, link by link, and for each
//! breakable object the cleaned mesh's report.

use std::{fmt::Write as _, path::Path, time::Instant};

use serde::Serialize;

use crate::{
    config::Config,
    mesh::{self, CleanReport, MeshReport},
    scene::{self, Breakable, Geometry, Scene, SceneKind},
    Error,
};

/// A pose for reports: translation (m), roll-pitch-yaw (rad) and the
/// quaternion (x, y, z, w).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PoseReport {
    /// Translation, m.
    pub xyz: [f64; 3],
    /// Roll, pitch, yaw, rad (URDF convention).
    pub rpy: [f64; 3],
    /// Rotation as a unit quaternion, (x, y, z, w).
    pub quaternion: [f64; 4],
}

impl From<&nalgebra::Isometry3<f64>> for PoseReport {
    fn from(p: &nalgebra::Isometry3<f64>) -> Self {
        let t = p.translation.vector;
        let (r, pi, y) = p.rotation.euler_angles();
        let q = p.rotation.quaternion();
        PoseReport { xyz: [t.x, t.y, t.z], rpy: [r, pi, y], quaternion: [q.i, q.j, q.k, q.w] }
    }
}

/// One visual in the report.
#[derive(Debug, Clone, Serialize)]
pub struct VisualReport {
    /// The visual's name attribute.
    pub name: Option<String>,
    /// Geometry, with the resolved path for meshes.
    pub geometry: Geometry,
    /// Pose in the link frame.
    pub origin: PoseReport,
    /// RGBA colour, if any.
    pub color: Option<[f32; 4]>,
}

/// The cleaned mesh of a breakable object.
#[derive(Debug, Clone, Serialize)]
pub struct ObjectMeshReport {
    /// What cleaning changed.
    pub cleaning: CleanReport,
    /// Analysis of the cleaned mesh.
    pub report: MeshReport,
    /// Time to clean and analyse, s.
    pub seconds: f64,
}

/// One link in the report.
#[derive(Debug, Clone, Serialize)]
pub struct LinkReport {
    /// Link name.
    pub name: String,
    /// Parent link, if any.
    pub parent: Option<String>,
    /// Joint to the parent, if any.
    pub joint: Option<String>,
    /// World pose.
    pub pose: PoseReport,
    /// Visuals.
    pub visuals: Vec<VisualReport>,
    /// Raw (uncleaned) triangle count of the merged visuals.
    pub raw_triangles: usize,
    /// Breakable settings; null for static scenery.
    pub breakable: Option<Breakable>,
    /// Cleaned mesh report, for breakable links with geometry.
    pub mesh: Option<ObjectMeshReport>,
}

/// The whole `inspect` report (`--json` prints it as is; field names are stable).
#[derive(Debug, Clone, Serialize)]
pub struct InspectReport {
    /// Scene (robot) name.
    pub scene: String,
    /// `urdf` or `mesh`.
    pub kind: SceneKind,
    /// The file it came from.
    pub source: String,
    /// Non-fatal problems met while loading.
    pub warnings: Vec<String>,
    /// Every link.
    pub links: Vec<LinkReport>,
}

/// Loads `path` and builds the report.
pub fn inspect(path: &Path, config: &Config) -> Result<InspectReport, Error> {
    let scene = scene::load(path, config)?;
    report(&scene, config)
}

/// The report of an already loaded scene.
pub fn report(scene: &Scene, config: &Config) -> Result<InspectReport, Error> {
    let mut links = Vec::with_capacity(scene.links.len());
    for l in &scene.links {
        let mesh = match &l.breakable {
            Some(_) if !l.mesh.triangles.is_empty() => {
                let t0 = Instant::now();
                let p = mesh::prepare(&format!("link '{}'", l.name), &l.mesh, &config.mesh)?;
                Some(ObjectMeshReport {
                    cleaning: p.cleaning,
                    report: p.report,
                    seconds: t0.elapsed().as_secs_f64(),
                })
            }
            _ => None,
        };
        links.push(LinkReport {
            name: l.name.clone(),
            parent: l.parent.as_ref().map(|p| p.1.clone()),
            joint: l.parent.as_ref().map(|p| p.0.clone()),
            pose: (&l.world_pose).into(),
            visuals: l
                .visuals
                .iter()
                .map(|v| VisualReport {
                    name: v.name.clone(),
                    geometry: v.geometry.clone(),
                    origin: (&v.origin).into(),
                    color: v.color,
                })
                .collect(),
            raw_triangles: l.mesh.triangles.len(),
            breakable: l.breakable.clone(),
            mesh,
        });
    }
    Ok(InspectReport {
        scene: scene.name.clone(),
        kind: scene.kind,
        source: scene.source.display().to_string(),
        warnings: scene.warnings.clone(),
        links,
    })
}

fn v3(v: &[f64; 3]) -> String {
    // Adding 0.0 turns -0.0 into 0.0 for display.
    format!("({:.6}, {:.6}, {:.6})", v[0] + 0.0, v[1] + 0.0, v[2] + 0.0)
}

/// Human-readable text of a report.
pub fn text(r: &InspectReport) -> String {
    let mut s = String::new();
    let kind = match r.kind {
        SceneKind::Urdf => "URDF",
        SceneKind::Mesh => "mesh",
    };
    let _ = writeln!(s, "scene '{}' ({kind}) from {}: {} links", r.scene, r.source, r.links.len());
    for w in &r.warnings {
        let _ = writeln!(s, "warning: {w}");
    }
    for l in &r.links {
        let role = match &l.breakable {
            Some(b) => {
                format!("breakable: {}, {:.2} mm thick ({:?})", b.material, b.thickness * 1e3, b.source)
                    .replace("(Config)", "(config)")
                    .replace("(UrdfTag)", "(URDF tag)")
                    .replace("(BareMesh)", "(bare mesh)")
            }
            None => "static".into(),
        };
        let _ = writeln!(s, "\nlink '{}' [{role}]", l.name);
        if let (Some(p), Some(j)) = (&l.parent, &l.joint) {
            let _ = writeln!(s, "  parent '{p}' via joint '{j}'");
        }
        let _ = writeln!(s, "  world pose: xyz {} m, rpy {} rad", v3(&l.pose.xyz), v3(&l.pose.rpy));
        for (i, v) in l.visuals.iter().enumerate() {
            let g = match &v.geometry {
                Geometry::Mesh { uri, path, scale } => {
                    format!("mesh {uri} -> {} (scale {} {} {})", path.display(), scale[0], scale[1], scale[2])
                }
                Geometry::Box { size } => format!("box {} x {} x {} m", size[0], size[1], size[2]),
                Geometry::Cylinder { radius, length } => format!("cylinder r {radius} m, length {length} m"),
                Geometry::Sphere { radius } => format!("sphere r {radius} m"),
                Geometry::Capsule { radius, length } => format!("capsule r {radius} m, length {length} m"),
            };
            let _ =
                writeln!(s, "  visual {i}: {g}, origin xyz {} rpy {}", v3(&v.origin.xyz), v3(&v.origin.rpy));
        }
        if let Some(m) = &l.mesh {
            let (c, a) = (&m.cleaning, &m.report);
            let _ = writeln!(
                s,
                "  mesh: {} vertices, {} triangles, {} component(s), {}",
                a.vertices,
                a.triangles,
                a.components,
                if a.closed {
                    "closed".to_string()
                } else {
                    format!("open: {} boundary edges in {} loop(s)", a.boundary_edges, a.boundary_loops)
                }
            );
            let _ = writeln!(
                s,
                "    non-manifold: {} edges, {} vertices; self-intersecting triangle pairs: {}",
                a.non_manifold_edges,
                a.non_manifold_vertices,
                if a.self_intersections_checked {
                    a.self_intersecting_pairs.to_string()
                } else {
                    "not checked".into()
                }
            );
            let _ = writeln!(
                s,
                "    volume {:.6e} m^3, area {:.6e} m^2, bbox {} .. {} m, edges {:.3e} .. {:.3e} m",
                a.volume,
                a.area,
                v3(&a.bbox_min),
                v3(&a.bbox_max),
                a.shortest_edge,
                a.longest_edge
            );
            let _ = writeln!(
                s,
                "    cleaning: {} welded, {} degenerate, {} duplicate, {} unreferenced, {} flipped, {} inverted component(s); {:.1} ms",
                c.welded_vertices,
                c.degenerate_triangles,
                c.duplicate_triangles,
                c.unreferenced_vertices,
                c.flipped_triangles,
                c.inverted_components,
                m.seconds * 1e3
            );
        }
    }
    s
}
