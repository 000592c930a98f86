//! `shatter render` and the demo's pictures: scenes and worlds to
//! [`crate::render::Drawable`]s, the camera from the command line, the
//! title and legend (plotters' text on the rendered buffer), PNG output,
//! and the demo's `before.png`, `after.png` and `timeline.png`.

use std::{
    borrow::Cow,
    path::{Path, PathBuf},
    time::Instant,
};

use nalgebra::Isometry3;
use serde::Serialize;

use crate::{
    config::Config,
    geom::{Aabb, P3},
    mesh::Rgba,
    render::{self, Camera, Drawable, Image, Paint, RenderError, RenderOptions, View},
    scene::Scene,
    world::{State, World, WorldParams},
    Error,
};

/// Default grey of a link without a colour (sRGB).
const NO_COLOR: Rgba = [0.7, 0.7, 0.7, 1.0];

/// The camera options of the command line.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CameraArgs {
    /// Eye position, m (world); `None`: framed from the view angles.
    pub eye: Option<[f64; 3]>,
    /// Point looked at, m (world); `None`: the centre of the framed box.
    pub target: Option<[f64; 3]>,
    /// Azimuth of the eye, degrees from +x towards +y (default -62).
    pub azimuth: Option<f64>,
    /// Elevation of the eye, degrees (default 28).
    pub elevation: Option<f64>,
    /// Vertical field of view, degrees (default 35).
    pub fov: Option<f64>,
}

impl CameraArgs {
    /// The camera these options give for `drawables` (framing
    /// [`render::framing_box`] unless an eye is given).
    pub fn camera(&self, drawables: &[Drawable], width: u32, height: u32) -> Result<Camera, Error> {
        self.camera_for(&render::framing_box(drawables), width, height)
    }

    /// The camera these options give for a framed box `bbox`, m.
    pub fn camera_for(&self, bbox: &Aabb, width: u32, height: u32) -> Result<Camera, Error> {
        let d = View::default();
        for (what, v) in [("azimuth", self.azimuth), ("elevation", self.elevation), ("fov", self.fov)] {
            if let Some(v) = v {
                if !v.is_finite() {
                    return Err(RenderError::Camera(format!("--{what} {v}: must be finite")).into());
                }
            }
        }
        if let Some(f) = self.fov {
            if !(0.1..=170.0).contains(&f) {
                return Err(RenderError::Camera(format!(
                    "--fov {f} deg: vertical field of view must be 0.1 to 170 deg"
                ))
                .into());
            }
        }
        if let Some(e) = self.elevation {
            if e.abs() > 89.9 {
                return Err(
                    RenderError::Camera(format!("--elevation {e} deg: must be within +-89.9 deg")).into()
                );
            }
        }
        let vfov = self.fov.map_or(d.vfov, f64::to_radians);
        let cam = match self.eye {
            Some(e) => {
                let target = self.target.map(P3::from).unwrap_or_else(|| {
                    if bbox.is_empty() {
                        P3::origin()
                    } else {
                        P3::from(bbox.center())
                    }
                });
                Camera::look_at(P3::from(e), target, vfov, width, height)
            }
            None => {
                let view = View {
                    azimuth: self.azimuth.map_or(d.azimuth, f64::to_radians),
                    elevation: self.elevation.map_or(d.elevation, f64::to_radians),
                    vfov,
                    margin: d.margin,
                };
                let mut cam = Camera::framing(bbox, &view, width, height);
                if let Some(t) = self.target {
                    let shift = P3::from(t) - cam.target;
                    cam.target += shift;
                    cam.eye += shift;
                }
                cam
            }
        };
        cam.validate()?;
        Ok(cam)
    }
}

/// Options of `shatter render`.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderArgs {
    /// A URDF or a mesh file.
    pub scene: PathBuf,
    /// The PNG to write.
    pub out: PathBuf,
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Run the scene through the world for this many simulated seconds
    /// first (no input: objects settle), s.
    pub at: Option<f64>,
    /// Camera.
    pub camera: CameraArgs,
    /// Title drawn in the top left corner.
    pub title: Option<String>,
    /// Samples per pixel along each axis (1..=4).
    pub supersample: u32,
}

/// What `shatter render` did.
#[derive(Debug, Clone, Serialize)]
pub struct RenderReport {
    /// The file written.
    pub file: PathBuf,
    /// Image size, px.
    pub width: u32,
    /// Image size, px.
    pub height: u32,
    /// Drawables rendered.
    pub drawables: usize,
    /// Triangles rendered.
    pub triangles: usize,
    /// Simulated time of the picture, s.
    pub time: f64,
    /// Camera eye, m.
    pub eye: [f64; 3],
    /// Camera target, m.
    pub target: [f64; 3],
    /// Wall time of the render alone, s.
    pub render_s: f64,
    /// Wall time in all, s.
    pub seconds: f64,
}

/// True for a flat fixed link that nothing reaches below the top of: a floor.
fn is_floor(b: &Aabb, others: &[Aabb]) -> bool {
    let (dx, dy, dz) = (b.max[0] - b.min[0], b.max[1] - b.min[1], b.max[2] - b.min[2]);
    let flat = dz <= 0.05 * dx.max(dy);
    let below = others.iter().filter(|o| !o.is_empty()).all(|o| o.min[2] >= b.max[2] - 1e-3 * dx.max(dy));
    flat && below && others.iter().any(|o| !o.is_empty())
}

/// The links of `scene` as drawables, placed at their world poses, in
/// their URDF colours (per visual): the fixed links, and the breakable ones
/// too if `breakables`. A floor (flat, lowest) gets the grid and is left
/// out of the framing.
pub fn scene_drawables(scene: &Scene, breakables: bool) -> Vec<Drawable<'_>> {
    let links: Vec<_> = scene
        .links
        .iter()
        .filter(|l| !l.mesh.triangles.is_empty() && (breakables || l.breakable.is_none()))
        .collect();
    let mut out: Vec<Drawable> = links
        .iter()
        .map(|l| {
            let c = l.visuals.iter().find_map(|v| v.color).unwrap_or(NO_COLOR);
            let mut d = Drawable::new(l.name.clone(), Cow::Borrowed(&l.mesh), l.world_pose, c);
            d.paint = Paint::PerTriangle(c);
            d
        })
        .collect();
    mark_floors(&mut out, |i| links[i].breakable.is_none());
    out
}

/// Gives every drawable that is a floor (flat, lowest; `may(i)` says which
/// may be) the grid and leaves it out of the framing. Returns the world
/// boxes of all drawables.
fn mark_floors(drawables: &mut [Drawable], may: impl Fn(usize) -> bool) -> Vec<Aabb> {
    let boxes: Vec<Aabb> = drawables.iter().map(|d| d.world_aabb()).collect();
    for (i, d) in drawables.iter_mut().enumerate() {
        let others: Vec<Aabb> = boxes.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, b)| *b).collect();
        if may(i) && is_floor(&boxes[i], &others) {
            d.grid = true;
            d.frame = false;
        }
    }
    boxes
}

/// The default render options for `drawables`: the ground plane in the
/// colour of the scene's floor (the first drawable with the grid), so that
/// the floor continues to the horizon.
///
/// The ground plane lies at the rigid world's ground height (where
/// objects would come to rest; default z = 0) or just under the lowest
/// drawable if that is lower.
pub fn options_for(drawables: &[Drawable], supersample: u32) -> RenderOptions {
    let mut o = RenderOptions { supersample, ..Default::default() };
    let all = drawables.iter().fold(Aabb::EMPTY, |b, d| b.union(&d.world_aabb()));
    if !all.is_empty() {
        let h = WorldParams::default().rigid.ground_height.unwrap_or(all.min[2]);
        o.ground = render::Ground::At(h.min(all.min[2]) - 1e-4 * all.diagonal().max(1e-6));
    }
    if let Some(d) = drawables.iter().find(|d| d.grid) {
        let c = match d.paint {
            Paint::Uniform(c) | Paint::PerTriangle(c) => c,
        };
        o.ground_color = [c[0], c[1], c[2]];
    }
    o
}

/// Most rings drawn in one picture: a shattered object's chips would cover it.
const MAX_RINGS: usize = 24;

/// Rings around drawables that are too small to see in `cam`'s picture
/// (under 8 px across): (x px, y px, colour); at most [`MAX_RINGS`], the
/// largest (bounding-box diagonal, m) first, in drawable order among equals.
pub fn small_markers(drawables: &[Drawable], cam: &Camera) -> Vec<(f64, f64, Rgba)> {
    let mut out: Vec<(f64, usize, (f64, f64, Rgba))> = vec![];
    for (k, d) in drawables.iter().enumerate() {
        let b = d.world_aabb();
        if b.is_empty() {
            continue;
        }
        let c = P3::from(b.center());
        let Some(p) = cam.project(&c) else { continue };
        let size = cam.focal() * b.diagonal() / p[2];
        let inside = p[0] >= 0.0 && p[1] >= 0.0 && p[0] < cam.width as f64 && p[1] < cam.height as f64;
        if size < 8.0 && inside {
            let color = match d.paint {
                Paint::Uniform(c) | Paint::PerTriangle(c) => c,
            };
            out.push((b.diagonal(), k, (p[0], p[1], color)));
        }
    }
    out.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    out.into_iter().take(MAX_RINGS).map(|e| e.2).collect()
}

/// Draws a title (top left), a legend (bottom left: swatches of one or
/// more colours and a label per row) and rings at `markers` (x px, y px,
/// colour) onto `img` with the embedded font.
pub fn annotate(
    img: &mut Image,
    title: Option<&str>,
    legend: &[(Vec<Rgba>, String)],
    markers: &[(f64, f64, Rgba)],
) -> Result<(), Error> {
    use plotters::prelude::*;
    crate::app::plot::fonts();
    let err = |e: &dyn std::fmt::Display| Error::Internal(format!("text: {e}"));
    let (w, h) = (img.width, img.height);
    let px = (h as f64 / 720.0).clamp(0.4, 4.0);
    let sz = |v: f64| (v * px).round().max(1.0) as i32;
    let root = BitMapBackend::with_buffer(&mut img.rgb, (w, h)).into_drawing_area();
    let ink = RGBColor(30, 34, 40);
    for &(x, y, c) in markers {
        let rgb = RGBColor((c[0] * 255.0) as u8, (c[1] * 255.0) as u8, (c[2] * 255.0) as u8);
        let at = (x.round() as i32, y.round() as i32);
        root.draw(&Circle::new(at, sz(11.0), ink.mix(0.6).stroke_width(sz(3.0) as u32)))
            .map_err(|e| err(&e))?;
        root.draw(&Circle::new(at, sz(11.0), rgb.stroke_width(sz(2.0) as u32))).map_err(|e| err(&e))?;
    }
    if let Some(t) = title {
        let style = ("sans-serif", sz(26.0) as f64).into_font().color(&ink);
        root.draw(&Text::new(t.to_string(), (sz(18.0), sz(14.0)), style)).map_err(|e| err(&e))?;
    }
    if !legend.is_empty() {
        let row = sz(26.0);
        let font = ("sans-serif", sz(17.0) as f64).into_font();
        let sw = sz(14.0);
        let swatches = legend.iter().map(|l| l.0.len().clamp(1, 5)).max().unwrap_or(1) as i32;
        let text_w = legend
            .iter()
            .map(|l| font.box_size(&l.1).map(|b| b.0 as i32).unwrap_or(8 * l.1.len() as i32))
            .max()
            .unwrap_or(0);
        let pw = sz(12.0) * 3 + swatches * (sw + sz(3.0)) + text_w;
        let ph = row * legend.len() as i32 + sz(12.0);
        let (x0, y0) = (sz(16.0), h as i32 - ph - sz(16.0));
        root.draw(&Rectangle::new([(x0, y0), (x0 + pw, y0 + ph)], WHITE.mix(0.78).filled()))
            .map_err(|e| err(&e))?;
        root.draw(&Rectangle::new([(x0, y0), (x0 + pw, y0 + ph)], RGBColor(170, 170, 170).stroke_width(1)))
            .map_err(|e| err(&e))?;
        for (k, (colors, label)) in legend.iter().enumerate() {
            let y = y0 + sz(6.0) + row * k as i32 + (row - sw) / 2;
            let mut x = x0 + sz(12.0);
            for c in colors.iter().take(5) {
                let rgb = RGBColor((c[0] * 255.0) as u8, (c[1] * 255.0) as u8, (c[2] * 255.0) as u8);
                root.draw(&Rectangle::new([(x, y), (x + sw, y + sw)], rgb.filled())).map_err(|e| err(&e))?;
                root.draw(&Rectangle::new([(x, y), (x + sw, y + sw)], ink.mix(0.5).stroke_width(1)))
                    .map_err(|e| err(&e))?;
                x += sw + sz(3.0);
            }
            let tx = x0 + sz(12.0) * 2 + swatches * (sw + sz(3.0));
            let style = font.clone().color(&ink).pos(plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Left,
                plotters::style::text_anchor::VPos::Center,
            ));
            root.draw(&Text::new(label.clone(), (tx, y + sw / 2), style)).map_err(|e| err(&e))?;
        }
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// Writes `img` as a PNG (best compression, adaptive filters), atomically.
pub fn write_image(path: &Path, img: &Image) -> Result<(), Error> {
    let mut bytes = Vec::new();
    {
        let mut e = png::Encoder::new(&mut bytes, img.width, img.height);
        e.set_color(png::ColorType::Rgb);
        e.set_depth(png::BitDepth::Eight);
        e.set_compression(png::Compression::Best);
        e.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
        let mut enc = e.write_header().map_err(|e| Error::Internal(format!("png: {e}")))?;
        enc.write_image_data(&img.rgb).map_err(|e| Error::Internal(format!("png: {e}")))?;
    }
    crate::app::output::write_atomic(path, &bytes)
}

/// `shatter render`: loads `args.scene` (URDF or mesh) through
/// [`crate::scene::load`], optionally runs it through the world for
/// `args.at` seconds (no input), renders it and writes the PNG.
pub fn run(args: &RenderArgs, config: &Config) -> Result<RenderReport, Error> {
    let t0 = Instant::now();
    // Check the cheap things before loading anything.
    if !(1..=16384).contains(&args.width) || !(1..=16384).contains(&args.height) {
        return Err(RenderError::Size { width: args.width, height: args.height }.into());
    }
    if let Some(t) = args.at {
        if !(t.is_finite() && (0.0..=3600.0).contains(&t)) {
            return Err(RenderError::Options(format!("--at {t} s: must be within 0 to 3600 s")).into());
        }
    }
    RenderOptions { supersample: args.supersample, ..Default::default() }.validate()?;
    if is_bag(&args.scene) {
        return render_bag(args, t0);
    }
    let scene = crate::scene::load(&args.scene, config)?;
    let world = match args.at {
        Some(t) => {
            let shells = crate::cache::open(config);
            let mut w = World::with_store(&scene, config, &WorldParams::default(), shells)?;
            while w.time() < t - 1e-12 {
                w.step()?;
            }
            Some(w)
        }
        None => None,
    };
    let mut drawables = scene_drawables(&scene, world.is_none());
    if let Some(w) = &world {
        drawables.extend(w.drawables());
    }
    let time = world.as_ref().map_or(0.0, |w| w.time());
    draw_and_write(args, &drawables, args.title.clone(), time, t0)
}

/// Frames `drawables` with `args`' camera, renders, titles, writes the PNG
/// and reports (`time`: the simulated time shown, s).
fn draw_and_write(
    args: &RenderArgs,
    drawables: &[Drawable],
    title: Option<String>,
    time: f64,
    t0: Instant,
) -> Result<RenderReport, Error> {
    let cam = args.camera.camera(drawables, args.width, args.height)?;
    let options = options_for(drawables, args.supersample);
    let t1 = Instant::now();
    let mut img = render::render(drawables, &cam, &options)?;
    let render_s = t1.elapsed().as_secs_f64();
    annotate(&mut img, title.as_deref(), &[], &small_markers(drawables, &cam))?;
    write_image(&args.out, &img)?;
    Ok(RenderReport {
        file: args.out.clone(),
        width: img.width,
        height: img.height,
        drawables: drawables.len(),
        triangles: drawables.iter().map(|d| d.mesh.triangles.len()).sum(),
        time,
        eye: cam.eye.into(),
        target: cam.target.into(),
        render_s,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// True for an `.mcap` file or a rosbag2 directory.
fn is_bag(p: &Path) -> bool {
    p.extension().is_some_and(|e| e.eq_ignore_ascii_case("mcap")) || p.join("metadata.yaml").is_file()
}

/// The world as a bag shows it at `at` (s after its first message; None:
/// its end): every `visualization_msgs/MarkerArray` applied in log-time
/// order up to then (ADD, DELETE, DELETEALL; TRIANGLE_LIST meshes and
/// SPHEREs), each placed by the latest `/tf` and `/tf_static` transforms of
/// its frame (chained up to the root). Returns the drawables and the time
/// shown (s after the bag's start).
pub fn bag_drawables(path: &Path, at: Option<f64>) -> Result<(Vec<Drawable<'static>>, f64), Error> {
    use crate::bag::cdr::Value;
    use std::collections::BTreeMap;
    let opts = crate::bag::ReadOptions {
        only_types: Some(vec!["visualization_msgs/msg/MarkerArray".into(), "tf2_msgs/msg/TFMessage".into()]),
        ..Default::default()
    };
    let b = crate::bag::read_bag(path, &opts)?;
    let start = b.messages.first().map_or(0, |m| m.log_time_ns);
    let end = b.messages.last().map_or(0, |m| m.log_time_ns);
    let until = at.map_or(end, |t| start.saturating_add((t * 1e9).round() as u64));
    let f = |v: &Value, path: &[&str]| -> f64 {
        let mut c = v;
        for k in path {
            match c.get(k) {
                Some(x) => c = x,
                None => return 0.0,
            }
        }
        c.as_f64().unwrap_or(0.0)
    };
    let pose_of = |v: &Value, t: &str, r: &str| -> Isometry3<f64> {
        let q = nalgebra::Quaternion::new(f(v, &[r, "w"]), f(v, &[r, "x"]), f(v, &[r, "y"]), f(v, &[r, "z"]));
        let q =
            if q.norm() > 1e-12 { nalgebra::UnitQuaternion::from_quaternion(q) } else { Default::default() };
        Isometry3::from_parts(
            nalgebra::Translation3::new(f(v, &[t, "x"]), f(v, &[t, "y"]), f(v, &[t, "z"])),
            q,
        )
    };
    let items = |v: &Value, k: &str| -> Vec<Value> {
        match v.get(k) {
            Some(Value::Array(a)) => a.clone(),
            _ => vec![],
        }
    };
    let text = |v: &Value, k: &str| v.get(k).and_then(|x| x.as_str()).unwrap_or("").to_string();
    // (ns, id) -> marker value; child frame -> (parent, transform).
    let mut markers: BTreeMap<(String, i64), Value> = BTreeMap::new();
    let mut tf: BTreeMap<String, (String, Isometry3<f64>)> = BTreeMap::new();
    for m in b.messages.iter().filter(|m| m.log_time_ns <= until) {
        if m.type_name.ends_with("TFMessage") {
            for t in items(&m.value, "transforms") {
                let parent = text(t.get("header").unwrap_or(&t), "frame_id");
                let child = text(&t, "child_frame_id");
                let tr = t.get("transform").cloned().unwrap_or(Value::Struct(vec![]));
                tf.insert(child, (parent, pose_of(&tr, "translation", "rotation")));
            }
            continue;
        }
        for mk in items(&m.value, "markers") {
            let ns = text(&mk, "ns");
            let id = mk.get("id").and_then(|x| x.as_i64()).unwrap_or(0);
            match mk.get("action").and_then(|x| x.as_i64()).unwrap_or(0) {
                // DELETEALL: every marker (of its namespace, if it names one).
                3 => markers.retain(|k, _| !ns.is_empty() && k.0 != ns),
                2 => {
                    markers.remove(&(ns, id));
                }
                _ => {
                    markers.insert((ns, id), mk);
                }
            }
        }
    }
    let world_of = |frame: &str| -> Isometry3<f64> {
        let mut pose = Isometry3::identity();
        let mut f = frame.to_string();
        for _ in 0..64 {
            match tf.get(&f) {
                Some((parent, t)) => {
                    pose = t * pose;
                    f = parent.clone();
                }
                None => break,
            }
        }
        pose
    };
    let mut out = vec![];
    for ((ns, id), mk) in &markers {
        let frame = text(mk.get("header").unwrap_or(mk), "frame_id");
        let pose = world_of(&frame) * pose_of(mk.get("pose").unwrap_or(mk), "position", "orientation");
        let color =
            |c: &Value| [f(c, &["r"]) as f32, f(c, &["g"]) as f32, f(c, &["b"]) as f32, f(c, &["a"]) as f32];
        let base = mk.get("color").map(color).unwrap_or([0.7, 0.7, 0.7, 1.0]);
        let mesh = match mk.get("type").and_then(|x| x.as_i64()).unwrap_or(-1) {
            11 => {
                let pts: Vec<[f64; 3]> =
                    items(mk, "points").iter().map(|p| [f(p, &["x"]), f(p, &["y"]), f(p, &["z"])]).collect();
                let cols: Vec<crate::mesh::Rgba> = items(mk, "colors").iter().map(color).collect();
                crate::render::mesh_from_triangle_list(&pts, &cols)
            }
            2 => {
                let r = 0.5 * f(mk, &["scale", "x"]);
                let mut m = crate::mesh::primitives::icosphere(2);
                m.positions.iter_mut().for_each(|p| *p = P3::from(p.coords * r.max(1e-4)));
                m
            }
            _ => continue,
        };
        if mesh.triangles.is_empty() {
            continue;
        }
        out.push(Drawable::new(format!("{ns}/{id}"), Cow::Owned(mesh), pose, base));
    }
    Ok((out, until.saturating_sub(start) as f64 * 1e-9))
}

/// `shatter render BAG`: the moment `args.at` of a bag (default: its end).
fn render_bag(args: &RenderArgs, t0: Instant) -> Result<RenderReport, Error> {
    let (mut drawables, time) = bag_drawables(&args.scene, args.at)?;
    if drawables.is_empty() {
        return Err(RenderError::Options(format!(
            "{}: no markers to draw up to t = {time:.3} s (the bag has no visualization_msgs/MarkerArray)",
            args.scene.display()
        ))
        .into());
    }
    let boxes = mark_floors(&mut drawables, |_| true);
    // Chips thrown far away stay out of the framing (they get rings).
    let diag = |b: &Aabb| (0..3).map(|k| (b.max[k] - b.min[k]).powi(2)).sum::<f64>().sqrt();
    let largest =
        drawables.iter().zip(&boxes).filter(|(d, _)| d.frame).map(|(_, b)| diag(b)).fold(0.0, f64::max);
    for (d, b) in drawables.iter_mut().zip(&boxes) {
        if diag(b) < 0.05 * largest {
            d.frame = false;
        }
    }
    let title = args.title.clone().unwrap_or_else(|| format!("t = {time:.2} s"));
    draw_and_write(args, &drawables, Some(title), time, t0)
}

/// One sample of the demo's timeline.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TimelineSample {
    /// Simulated time, s.
    pub time: f64,
    /// Fragment bodies.
    pub fragments: usize,
    /// Kinetic energy of all bodies, J.
    pub kinetic_energy: f64,
}

/// What the demo records while it runs: the objects at the first
/// observation (owned copies) and the timeline.
#[derive(Debug, Clone, Default)]
pub struct Recorder {
    /// The objects' drawables when first observed (t = 0).
    pub before: Vec<Drawable<'static>>,
    /// One sample per observation.
    pub timeline: Vec<TimelineSample>,
}

impl Recorder {
    /// Records the world now (the first call also keeps its drawables).
    pub fn observe(&mut self, w: &World) {
        if self.timeline.is_empty() {
            self.before = w
                .drawables()
                .into_iter()
                .map(|d| Drawable { mesh: Cow::Owned(d.mesh.into_owned()), ..d })
                .collect();
        }
        self.timeline.push(TimelineSample {
            time: w.time(),
            fragments: w.fragment_count(),
            kinetic_energy: w.kinetic_energy(),
        });
    }
}

/// Picture size of the demo, px.
pub const DEMO_SIZE: (u32, u32) = (1280, 720);

/// The legend rows of `world`'s objects: intact ones in their colour,
/// broken ones with their first fragments' colours and the count.
fn legend(world: &World) -> Vec<(Vec<Rgba>, String)> {
    world
        .objects
        .iter()
        .map(|o| {
            let mat = o.material.name.replace('_', " ");
            match o.state {
                State::Broken => {
                    let ids: Vec<u32> = o.fragments.iter().map(|f| f.id).collect();
                    let colors = ids.iter().take(5).map(|&i| render::fragment_color(&o.name, i)).collect();
                    (colors, format!("{} ({mat}): broken into {} fragments", o.name, o.fragments.len()))
                }
                s => {
                    let c = o.mesh.colors.first().copied().unwrap_or(o.material.color);
                    let what = if s == State::Survived { "hit, did not break" } else { "intact" };
                    (vec![c], format!("{} ({mat}): {what}", o.name))
                }
            }
        })
        .collect()
}

/// The demo's pictures into `out`: `before.png` (the objects as first
/// recorded), `after.png` (`world` now, fragments coloured, with a legend)
/// and `timeline.png` (fragment count and kinetic energy over time), all
/// from one camera framing the table and both states.
pub fn demo_pictures(
    out: &Path,
    scene: &Scene,
    rec: &Recorder,
    world: &World,
) -> Result<Vec<PathBuf>, Error> {
    let (w, h) = DEMO_SIZE;
    let fixed = scene_drawables(scene, false);
    let mut before = fixed.clone();
    before.extend(rec.before.iter().cloned());
    let mut after = fixed;
    after.extend(world.drawables());
    // Frame the scene as it started and whatever lies near it at the end:
    // a chip thrown metres away would shrink the table to a few pixels.
    let start = render::framing_box(&before);
    let near = start.inflated(0.5);
    let inside = |c: [f64; 3]| (0..3).all(|k| c[k] >= near.min[k] && c[k] <= near.max[k]);
    let bbox = after
        .iter()
        .filter(|d| d.frame)
        .map(|d| d.world_aabb())
        .filter(|b| inside(b.center()))
        .fold(start, |acc, b| acc.union(&b));
    let cam = CameraArgs::default().camera_for(&bbox, w, h)?;
    let options = options_for(&before, RenderOptions::default().supersample);
    let mut files = vec![];
    let names: Vec<&str> = world.objects.iter().map(|o| o.name.as_str()).collect();
    let t0 = rec.timeline.first().map_or(0.0, |s| s.time);
    let mut img = render::render(&before, &cam, &options)?;
    annotate(&mut img, Some(&format!("t = {t0:.2} s: {} on the table", names.join(", "))), &[], &[])?;
    let p = out.join("before.png");
    write_image(&p, &img)?;
    files.push(p);
    let mut img = render::render(&after, &cam, &options)?;
    let broken: Vec<&str> =
        world.objects.iter().filter(|o| o.state == State::Broken).map(|o| o.name.as_str()).collect();
    let title = if broken.is_empty() {
        format!("t = {:.2} s: nothing broke", world.time())
    } else {
        format!(
            "t = {:.2} s: {} broken, {} fragments",
            world.time(),
            broken.join(", "),
            world.fragment_count()
        )
    };
    let dynamic = world.drawables();
    annotate(&mut img, Some(&title), &legend(world), &small_markers(&dynamic, &cam))?;
    let p = out.join("after.png");
    write_image(&p, &img)?;
    files.push(p);
    let p = out.join("timeline.png");
    timeline_plot(&rec.timeline, &breaks(world), &p)?;
    files.push(p);
    Ok(files)
}

/// The hits that broke an object: (time s, object name).
fn breaks(world: &World) -> Vec<(f64, String)> {
    let mut v: Vec<(f64, String)> = world
        .objects
        .iter()
        .flat_map(|o| o.hits.iter().filter(|h| h.broke).map(|h| (h.time, o.name.clone())))
        .collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    v
}

/// Plots fragment count (top panel) and kinetic energy (J, bottom panel)
/// over simulated time (s), with a marker line per breaking hit, to `path`.
pub fn timeline_plot(samples: &[TimelineSample], events: &[(f64, String)], path: &Path) -> Result<(), Error> {
    use plotters::prelude::*;
    crate::app::plot::fonts();
    let err = |e: &dyn std::fmt::Display| Error::Internal(format!("plot: {e}"));
    let (w, h) = (1100u32, 700u32);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let root = root.titled("The demo over simulated time", ("sans-serif", 24)).map_err(|e| err(&e))?;
        let (top, bottom) = root.split_vertically(h as i32 / 2 - 20);
        let t1 = samples.last().map_or(1.0, |s| s.time).max(1e-3);
        let nmax = samples.iter().map(|s| s.fragments).max().unwrap_or(0).max(1) as f64 * 1.1;
        let emax = samples.iter().map(|s| s.kinetic_energy).fold(0.0, f64::max).max(1e-6) * 1.1;
        let event_color = RGBColor(200, 60, 40);
        for (area, label, ymax, color, is_count) in [
            (&top, "fragment bodies", nmax, RGBColor(40, 90, 180), true),
            (&bottom, "kinetic energy, J", emax, RGBColor(30, 140, 80), false),
        ] {
            let mut chart = ChartBuilder::on(area)
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(70)
                .build_cartesian_2d(0.0..t1, 0.0..ymax)
                .map_err(|e| err(&e))?;
            chart
                .configure_mesh()
                .light_line_style(WHITE)
                .x_desc("simulated time, s")
                .y_desc(label)
                .label_style(("sans-serif", 15))
                .draw()
                .map_err(|e| err(&e))?;
            let pts: Vec<(f64, f64)> = if is_count {
                // A step line: counts change between samples.
                let mut v = vec![];
                for (k, s) in samples.iter().enumerate() {
                    if k > 0 {
                        v.push((s.time, samples[k - 1].fragments as f64));
                    }
                    v.push((s.time, s.fragments as f64));
                }
                v
            } else {
                samples.iter().map(|s| (s.time, s.kinetic_energy)).collect()
            };
            chart.draw_series(LineSeries::new(pts, color.stroke_width(2))).map_err(|e| err(&e))?;
            for (t, name) in events {
                chart
                    .draw_series(LineSeries::new(
                        vec![(*t, 0.0), (*t, ymax)],
                        event_color.mix(0.6).stroke_width(1),
                    ))
                    .map_err(|e| err(&e))?;
                if is_count {
                    chart
                        .draw_series(std::iter::once(Text::new(
                            format!("{name} breaks"),
                            (*t + 0.005 * t1, ymax * 0.97),
                            ("sans-serif", 14).into_font().color(&event_color),
                        )))
                        .map_err(|e| err(&e))?;
                }
            }
        }
        root.present().map_err(|e| err(&e))?;
    }
    write_image(path, &Image { width: w, height: h, rgb: buf })
}

/// One row of `shatter bench render`.
#[derive(Debug, Clone, Serialize)]
pub struct RenderBenchRow {
    /// Scene name.
    pub scene: String,
    /// Triangles drawn (without the ground plane).
    pub triangles: usize,
    /// Image size, px.
    pub width: u32,
    /// Image size, px.
    pub height: u32,
    /// Samples per pixel along each axis.
    pub supersample: u32,
    /// Worker threads.
    pub threads: usize,
    /// Shadow map side, texels (0: none).
    pub shadow_map: u32,
    /// Median wall time of a render, s.
    pub median_s: f64,
    /// Fastest render, s.
    pub min_s: f64,
}

/// `shatter bench render`: the bundled scene (about 22k triangles) and a
/// 100k-triangle scene (the Stanford bunny, cow, spot and an icosphere) at
/// `width` x `height`, supersampling 1 to 3, all threads and one thread;
/// `runs` renders per row (median and fastest).
pub fn bench(config: &Config, width: u32, height: u32, runs: usize) -> Result<Vec<RenderBenchRow>, Error> {
    let runs = runs.max(1);
    let scene = crate::scene::load(&crate::app::default_scene(), config)?;
    let mut heavy_meshes = vec![];
    for (name, file) in [("bunny", "stanford-bunny.obj"), ("cow", "cow.obj"), ("spot", "spot.obj")] {
        let path = crate::app::source_dir().join("tests/data").join(file);
        let s = crate::scene::load(&path, config)?;
        let l = s.links.into_iter().next().ok_or_else(|| Error::Internal(format!("{file}: no link")))?;
        heavy_meshes.push((name, l.mesh));
    }
    heavy_meshes.push(("sphere", crate::mesh::primitives::icosphere(5)));
    // Side by side, each scaled to about 0.5 m and standing on z = 0.
    let mut heavy = vec![];
    for (k, (name, m)) in heavy_meshes.iter().enumerate() {
        let b = m.aabb();
        let s = 0.5 / (0..3).map(|j| b.max[j] - b.min[j]).fold(1e-9, f64::max);
        let mut mesh = m.clone();
        for p in &mut mesh.positions {
            *p = P3::new((p.x - b.center()[0]) * s, (p.y - b.center()[1]) * s, (p.z - b.min[2]) * s);
        }
        let c = render::fragment_color(name, k as u32);
        heavy.push(Drawable::new(
            *name,
            Cow::Owned(mesh),
            nalgebra::Isometry3::translation(0.6 * k as f64, 0.0, 0.0),
            c,
        ));
    }
    let bundled = scene_drawables(&scene, true);
    let mut rows = vec![];
    let pools: Vec<(usize, rayon::ThreadPool)> = [0usize, 1]
        .iter()
        .map(|&n| {
            let p = rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| Error::Internal(e.to_string()))?;
            Ok((p.current_num_threads(), p))
        })
        .collect::<Result<_, Error>>()?;
    for (name, ds) in [("bundled scene", &bundled), ("bunny+cow+spot+sphere", &heavy)] {
        let cam = CameraArgs::default().camera(ds, width, height)?;
        for ss in [1u32, 2, 3] {
            for (threads, pool) in &pools {
                if *threads == 1 && ss != 3 {
                    continue;
                }
                let options = options_for(ds, ss);
                let mut times = vec![];
                for _ in 0..runs {
                    let t = Instant::now();
                    pool.install(|| render::render(ds, &cam, &options))?;
                    times.push(t.elapsed().as_secs_f64());
                }
                times.sort_by(f64::total_cmp);
                rows.push(RenderBenchRow {
                    scene: name.to_string(),
                    triangles: ds.iter().map(|d| d.mesh.triangles.len()).sum(),
                    width,
                    height,
                    supersample: ss,
                    threads: *threads,
                    shadow_map: options.shadow_map,
                    median_s: times[times.len() / 2],
                    min_s: times[0],
                });
            }
        }
    }
    Ok(rows)
}

/// The Markdown table of [`bench`] rows.
pub fn bench_table(rows: &[RenderBenchRow]) -> String {
    let mut s = String::from("| scene | triangles | image | supersample | threads | median ms | min ms |\n|---|---|---|---|---|---|---|\n");
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} x {} | {} | {} | {:.0} | {:.0} |\n",
            r.scene,
            r.triangles,
            r.width,
            r.height,
            r.supersample,
            r.threads,
            r.median_s * 1e3,
            r.min_s * 1e3
        ));
    }
    s
}
