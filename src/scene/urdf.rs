//! URDF reading: a pre-pass over the XML with `roxmltree` (line numbers,
//! validation with clear messages, `<shatter .../>` extension tags), then the
//! model itself through `urdf_rs::read_from_string` (never its `package://`
//! expansion, which shells out to `rospack`), then the joint tree.

use std::{
    collections::{BTreeMap, HashMap},
    path::Path,
};

use nalgebra::Isometry3;

use super::{
    pose_from_xyz_rpy, Breakable, BreakableSource, Geometry, Link, MeshCache, Resolver, Scene, SceneError,
    SceneKind, Visual,
};
use crate::{
    config::Config,
    mesh::{primitives, MeshError, Rgba, TriMesh},
};

const GEOMETRIES: [&str; 5] = ["box", "cylinder", "sphere", "capsule", "mesh"];

/// What the XML pre-pass learns about one link.
#[derive(Debug, Default)]
struct LinkXml {
    line: u32,
    /// Line of each `<visual>`, and of its geometry element.
    visuals: Vec<(u32, u32)>,
    /// `<shatter material=... thickness=.../>` found for it.
    tag: Option<(Option<String>, Option<f64>)>,
}

fn line_of(doc: &roxmltree::Document<'_>, node: roxmltree::Node<'_, '_>) -> u32 {
    doc.text_pos_at(node.range().start).row
}

fn parse_floats(s: &str) -> Option<Vec<f64>> {
    s.split_whitespace().map(|t| t.parse::<f64>().ok()).collect()
}

pub(super) fn load_urdf(
    path: &Path,
    bytes: &[u8],
    config: &Config,
    resolver: &Resolver,
) -> Result<Scene, SceneError> {
    let urdf_err =
        |line: Option<u32>, message: String| SceneError::Urdf { path: path.to_path_buf(), line, message };
    let text = std::str::from_utf8(bytes).map_err(|e| {
        let offset = e.valid_up_to();
        SceneError::NotUtf8 {
            path: path.to_path_buf(),
            offset,
            line: 1 + bytes[..offset].iter().filter(|&&b| b == b'\n').count(),
        }
    })?;
    let doc = roxmltree::Document::parse(text).map_err(|e| {
        let mut pos = e.pos();
        if matches!(e, roxmltree::Error::UnexpectedEndOfStream) {
            // Reported at 1:1; the place that is missing is the end.
            pos.row = text.lines().count().max(1) as u32;
            pos.col = text.lines().last().map_or(1, |l| l.chars().count() as u32 + 1);
        }
        SceneError::Xml { path: path.to_path_buf(), line: pos.row, column: pos.col, message: e.to_string() }
    })?;
    let root = doc.root_element();
    if root.tag_name().name() != "robot" {
        return Err(urdf_err(
            Some(line_of(&doc, root)),
            format!("root element is <{}>, expected <robot>", root.tag_name().name()),
        ));
    }
    if root.namespaces().any(|ns| ns.name() == Some("xacro"))
        || root.descendants().any(|n| n.tag_name().namespace().is_some_and(|u| u.contains("xacro")))
    {
        return Err(urdf_err(None, "this is a xacro file; expand it first (xacro FILE > FILE.urdf)".into()));
    }

    // --- Pre-pass.
    let mut links_xml: HashMap<String, LinkXml> = HashMap::new();
    let mut joint_lines: HashMap<String, u32> = HashMap::new();
    let mut gazebo_tags: Vec<(String, Option<String>, Option<f64>)> = Vec::new();
    let shatter_tag = |n: roxmltree::Node<'_, '_>| -> Result<(Option<String>, Option<f64>), SceneError> {
        let material = n.attribute("material").map(str::to_string);
        let thickness = match n.attribute("thickness") {
            None => None,
            Some(t) => match t.trim().parse::<f64>() {
                Ok(v) if v.is_finite() && v > 0.0 => Some(v),
                _ => {
                    return Err(urdf_err(
                        Some(line_of(&doc, n)),
                        format!("<shatter thickness=\"{t}\">: must be a positive length in m"),
                    ))
                }
            },
        };
        Ok((material, thickness))
    };
    for n in root.children().filter(|n| n.is_element()) {
        let line = line_of(&doc, n);
        match n.tag_name().name() {
            "link" => {
                let name = n
                    .attribute("name")
                    .ok_or_else(|| urdf_err(Some(line), "<link> without a name".into()))?
                    .to_string();
                let mut lx = LinkXml { line, ..Default::default() };
                for c in n.children().filter(|c| c.is_element()) {
                    match c.tag_name().name() {
                        "visual" => {
                            let geo = c.children().find(|g| g.has_tag_name("geometry")).ok_or_else(|| {
                                urdf_err(
                                    Some(line_of(&doc, c)),
                                    format!("link '{name}': <visual> without <geometry>"),
                                )
                            })?;
                            let shapes: Vec<_> = geo.children().filter(|g| g.is_element()).collect();
                            let [shape] = shapes[..] else {
                                return Err(urdf_err(
                                    Some(line_of(&doc, geo)),
                                    format!(
                                        "link '{name}': <geometry> must hold exactly one shape, found {}",
                                        shapes.len()
                                    ),
                                ));
                            };
                            let sname = shape.tag_name().name();
                            if !GEOMETRIES.contains(&sname) {
                                return Err(urdf_err(
                                    Some(line_of(&doc, shape)),
                                    format!(
                                        "link '{name}': unknown geometry <{sname}> (expected one of {})",
                                        GEOMETRIES.join(", ")
                                    ),
                                ));
                            }
                            if sname == "mesh" {
                                if let Some(s) = shape.attribute("scale") {
                                    let ok = parse_floats(s).is_some_and(|v| {
                                        v.len() == 3 && v.iter().all(|x| x.is_finite() && *x > 0.0)
                                    });
                                    if !ok {
                                        return Err(urdf_err(
                                            Some(line_of(&doc, shape)),
                                            format!("link '{name}': mesh scale \"{s}\" must be three finite positive numbers"),
                                        ));
                                    }
                                }
                                if shape.attribute("filename").is_none_or(|f| f.trim().is_empty()) {
                                    return Err(urdf_err(
                                        Some(line_of(&doc, shape)),
                                        format!("link '{name}': <mesh> without a filename"),
                                    ));
                                }
                            }
                            lx.visuals.push((line_of(&doc, c), line_of(&doc, shape)));
                        }
                        "shatter" => lx.tag = Some(shatter_tag(c)?),
                        _ => {}
                    }
                }
                if links_xml.insert(name.clone(), lx).is_some() {
                    return Err(urdf_err(Some(line), format!("link '{name}' is defined twice")));
                }
            }
            "joint" => {
                let name = n.attribute("name").unwrap_or("").to_string();
                if joint_lines.insert(name.clone(), line).is_some() {
                    return Err(urdf_err(Some(line), format!("joint '{name}' is defined twice")));
                }
            }
            "gazebo" => {
                if let Some(r) = n.attribute("reference") {
                    for c in n.children().filter(|c| c.has_tag_name("shatter")) {
                        let (m, t) = shatter_tag(c)?;
                        gazebo_tags.push((r.to_string(), m, t));
                    }
                }
            }
            _ => {}
        }
    }
    for (r, m, t) in gazebo_tags {
        match links_xml.get_mut(&r) {
            Some(lx) => {
                let tag = lx.tag.get_or_insert((None, None));
                tag.0 = m.or(tag.0.take());
                tag.1 = t.or(tag.1);
            }
            None => return Err(urdf_err(None, format!("<gazebo reference=\"{r}\">: no such link"))),
        }
    }

    // --- The model, through urdf-rs (guarded: user input must never panic us).
    let robot = std::panic::catch_unwind(|| urdf_rs::read_from_string(text))
        .map_err(|_| urdf_err(None, "the URDF parser failed on this file".into()))?
        .map_err(|e| urdf_err(None, format!("invalid URDF: {e}")))?;
    if robot.links.is_empty() {
        return Err(urdf_err(None, "the robot has no links".into()));
    }

    // --- Joint tree and world poses.
    let mut warnings = Vec::new();
    let world = config.world_pose.isometry();
    let poses = link_poses(path, &robot, &joint_lines, &world, &mut warnings)?;

    // --- Links: visuals, meshes, breakable settings.
    let named_colors: HashMap<&str, Rgba> = robot
        .materials
        .iter()
        .filter_map(|m| m.color.as_ref().map(|c| (m.name.as_str(), rgba(&c.rgba.0))))
        .collect();
    let mut cache = MeshCache::default();
    let mut links = Vec::with_capacity(robot.links.len());
    let parents: HashMap<&str, (&str, &str)> = robot
        .joints
        .iter()
        .map(|j| (j.child.link.as_str(), (j.name.as_str(), j.parent.link.as_str())))
        .collect();
    'links: for l in &robot.links {
        let lx = &links_xml[&l.name];
        let mut visuals = Vec::new();
        let mut mesh = TriMesh::default();
        for (vi, v) in l.visual.iter().enumerate() {
            let (vline, gline) = lx.visuals.get(vi).copied().unwrap_or((lx.line, lx.line));
            let origin = finite_pose(&v.origin).ok_or_else(|| {
                urdf_err(Some(vline), format!("link '{}': visual origin must be finite", l.name))
            })?;
            let color = v.material.as_ref().and_then(|m| {
                m.color
                    .as_ref()
                    .map(|c| rgba(&c.rgba.0))
                    .or_else(|| named_colors.get(m.name.as_str()).copied())
            });
            let tess = &config.tessellation;
            let at = format!("{}:{gline}: ", path.display());
            let prim = |r: Result<TriMesh, MeshError>| {
                r.map_err(|source| SceneError::Mesh { at: at.clone(), link: l.name.clone(), source })
            };
            let (geometry, mut part) = match &v.geometry {
                urdf_rs::Geometry::Box { size } => {
                    (Geometry::Box { size: size.0 }, prim(primitives::cuboid(size.0, tess))?)
                }
                urdf_rs::Geometry::Cylinder { radius, length } => (
                    Geometry::Cylinder { radius: *radius, length: *length },
                    prim(primitives::cylinder(*radius, *length, tess))?,
                ),
                urdf_rs::Geometry::Capsule { radius, length } => (
                    Geometry::Capsule { radius: *radius, length: *length },
                    prim(primitives::capsule(*radius, *length, tess))?,
                ),
                urdf_rs::Geometry::Sphere { radius } => {
                    (Geometry::Sphere { radius: *radius }, prim(primitives::sphere(*radius, tess))?)
                }
                urdf_rs::Geometry::Mesh { filename, scale } => {
                    let scale = scale.map(|s| s.0).unwrap_or([1.0; 3]);
                    let file = match resolver.resolve(filename.trim()) {
                        Ok(f) => {
                            tracing::debug!("link '{}': {filename} -> {}", l.name, f.display());
                            f
                        }
                        Err(reason) => {
                            let e = SceneError::Unresolved {
                                path: path.to_path_buf(),
                                line: gline,
                                link: l.name.clone(),
                                uri: filename.clone(),
                                reason,
                            };
                            if config.skip_missing {
                                warnings.push(format!("skipped link '{}': {e}", l.name));
                                continue 'links;
                            }
                            return Err(e);
                        }
                    };
                    let m = match cache.get(&at, &l.name, &file) {
                        Ok(m) => m.clone(),
                        Err(e @ SceneError::MeshFile { .. }) if config.skip_missing => {
                            warnings.push(format!("skipped link '{}': {e}", l.name));
                            continue 'links;
                        }
                        Err(e) => return Err(e),
                    };
                    let mut m = m;
                    m.scale(scale);
                    (Geometry::Mesh { uri: filename.clone(), path: file, scale }, m)
                }
            };
            part.transform(&origin);
            let fill = color.unwrap_or([0.8, 0.8, 0.8, 1.0]);
            if let Some(c) = color {
                if part.colors.is_empty() {
                    part.colors = vec![c; part.triangles.len()];
                }
            }
            let first = mesh.triangles.len();
            mesh.append(&part, fill);
            visuals.push(Visual {
                name: v.name.clone(),
                origin,
                geometry,
                color: color.or_else(|| part.colors.first().copied()),
                line: Some(vline),
                triangles: first..mesh.triangles.len(),
            });
        }
        let breakable = breakable_for(&l.name, lx.tag.as_ref(), config)?;
        // Breakable primitives are tessellated at the simulation's
        // resolution (a 12-triangle box would be regularized into a poorer
        // mesh), unless the config fixes the tessellation.
        if let Some(b) = &breakable {
            let prims =
                !visuals.is_empty() && visuals.iter().all(|v| !matches!(v.geometry, Geometry::Mesh { .. }));
            if prims && config.tessellation.max_edge.is_none() && !mesh.triangles.is_empty() {
                // The world's resolution rule (an absolute edge length, or
                // edges across the object; Input keeps the automatic one).
                let diag = mesh.aabb().diagonal();
                let target = match config.session.world.setup.resolution.target(diag, b.thickness) {
                    Ok(Some(l)) => l,
                    _ => crate::mesh::auto_resolution(diag, b.thickness, crate::pipeline::AUTO_EDGES),
                };
                let tess = primitives::Tessellation { max_edge: Some(target / 1.5), ..config.tessellation };
                let mut fine = TriMesh::default();
                for v in &mut visuals {
                    let at = format!("{}:{}: ", path.display(), v.line.unwrap_or(lx.line));
                    let mut part = match v.geometry {
                        Geometry::Box { size } => primitives::cuboid(size, &tess),
                        Geometry::Cylinder { radius, length } => primitives::cylinder(radius, length, &tess),
                        Geometry::Capsule { radius, length } => primitives::capsule(radius, length, &tess),
                        Geometry::Sphere { radius } => primitives::sphere(radius, &tess),
                        Geometry::Mesh { .. } => unreachable!("checked above"),
                    }
                    .map_err(|source| SceneError::Mesh {
                        at,
                        link: l.name.clone(),
                        source,
                    })?;
                    part.transform(&v.origin);
                    let fill = v.color.unwrap_or([0.8, 0.8, 0.8, 1.0]);
                    if v.color.is_some() {
                        part.colors = vec![fill; part.triangles.len()];
                    }
                    let first = fine.triangles.len();
                    fine.append(&part, fill);
                    v.triangles = first..fine.triangles.len();
                }
                mesh = fine;
            }
        }
        links.push(Link {
            name: l.name.clone(),
            parent: parents.get(l.name.as_str()).map(|(j, p)| (j.to_string(), p.to_string())),
            world_pose: poses[&l.name],
            visuals,
            mesh,
            breakable,
            line: Some(lx.line),
        });
    }
    for b in links.iter().filter(|l| l.breakable.is_some() && l.mesh.triangles.is_empty()) {
        warnings.push(format!("breakable link '{}' has no visual geometry; it will not break", b.name));
    }
    Ok(Scene { name: robot.name.clone(), source: path.to_path_buf(), kind: SceneKind::Urdf, links, warnings })
}

fn rgba(c: &[f64; 4]) -> Rgba {
    c.map(|x| x.clamp(0.0, 1.0) as f32)
}

fn finite_pose(p: &urdf_rs::Pose) -> Option<Isometry3<f64>> {
    let ok = p.xyz.0.iter().chain(p.rpy.0.iter()).all(|v| v.is_finite());
    ok.then(|| pose_from_xyz_rpy(p.xyz.0, p.rpy.0))
}

fn breakable_for(
    name: &str,
    tag: Option<&(Option<String>, Option<f64>)>,
    config: &Config,
) -> Result<Option<Breakable>, SceneError> {
    let from_config = config.link(name);
    if from_config.is_none() && tag.is_none() {
        return Ok(None);
    }
    let tag_mat = tag.and_then(|t| t.0.clone());
    let tag_th = tag.and_then(|t| t.1);
    let material_name = from_config
        .and_then(|c| c.material.clone())
        .or(tag_mat)
        .unwrap_or_else(|| config.default_material.clone());
    let material = config.materials.get(&material_name, &format!(" for link '{name}'"))?;
    let thickness = from_config.and_then(|c| c.thickness).or(tag_th).unwrap_or(material.default_thickness);
    Ok(Some(Breakable {
        material: material.name.clone(),
        thickness,
        source: if from_config.is_some() { BreakableSource::Config } else { BreakableSource::UrdfTag },
    }))
}

/// World pose of every link: joint origins chained from the root(s), all
/// joints at zero. Errors on unknown links, second parents and cycles.
fn link_poses(
    path: &Path,
    robot: &urdf_rs::Robot,
    joint_lines: &HashMap<String, u32>,
    world: &Isometry3<f64>,
    warnings: &mut Vec<String>,
) -> Result<HashMap<String, Isometry3<f64>>, SceneError> {
    let tree_err = |message: String| SceneError::Tree { path: path.to_path_buf(), message };
    let names: Vec<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
    let known: std::collections::HashSet<&str> = names.iter().copied().collect();
    let mut parent_of: BTreeMap<&str, &urdf_rs::Joint> = BTreeMap::new();
    let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
    for j in &robot.joints {
        let line = joint_lines.get(&j.name).map(|l| format!(", line {l}")).unwrap_or_default();
        for (role, l) in [("parent", &j.parent.link), ("child", &j.child.link)] {
            if !known.contains(l.as_str()) {
                return Err(tree_err(format!("joint '{}'{line}: {role} link '{l}' does not exist", j.name)));
            }
        }
        if j.parent.link == j.child.link {
            return Err(tree_err(format!(
                "joint '{}'{line}: link '{}' is its own parent",
                j.name, j.child.link
            )));
        }
        if let Some(prev) = parent_of.insert(j.child.link.as_str(), j) {
            return Err(tree_err(format!(
                "link '{}' has two parents: '{}' (joint '{}') and '{}' (joint '{}'{line})",
                j.child.link, prev.parent.link, prev.name, j.parent.link, j.name
            )));
        }
        if finite_pose(&j.origin).is_none() {
            return Err(tree_err(format!("joint '{}'{line}: origin must be finite", j.name)));
        }
        children.entry(j.parent.link.as_str()).or_default().push(j);
    }
    let roots: Vec<&str> = names.iter().copied().filter(|n| !parent_of.contains_key(n)).collect();
    let mut poses: HashMap<String, Isometry3<f64>> = HashMap::new();
    let mut stack: Vec<(&str, Isometry3<f64>)> = roots.iter().rev().map(|r| (*r, *world)).collect();
    while let Some((l, pose)) = stack.pop() {
        poses.insert(l.to_string(), pose);
        for j in children.get(l).into_iter().flatten().rev() {
            let o = finite_pose(&j.origin).expect("checked above");
            stack.push((j.child.link.as_str(), pose * o));
        }
    }
    if poses.len() < names.len() {
        // Every unreached link hangs below a cycle: walk parents to find it.
        let start = names.iter().find(|n| !poses.contains_key(**n)).expect("an unreached link");
        let mut seen = vec![*start];
        let mut cur = *start;
        loop {
            cur = parent_of[cur].parent.link.as_str();
            if let Some(i) = seen.iter().position(|s| *s == cur) {
                let mut cyc: Vec<&str> = seen[i..].to_vec();
                cyc.reverse();
                cyc.push(cyc[0]);
                return Err(tree_err(format!("joint cycle {}", cyc.join(" -> "))));
            }
            seen.push(cur);
        }
    }
    if roots.len() > 1 {
        warnings.push(format!(
            "{} root links ({}); each is placed at the world pose",
            roots.len(),
            roots.join(", ")
        ));
    }
    Ok(poses)
}
