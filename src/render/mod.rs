//! A small software rasteriser for pictures of scenes: no GPU, no display,
//! no I/O (data in, an RGB8 buffer out).
//!
//! Entry point: [`render`]`(&[Drawable], &Camera, &RenderOptions) -> Image`.
//! A [`Drawable`] is a triangle mesh in its own frame (m), the pose of that
//! frame in the world (z up, as in ROS) and a colour; the [`Camera`] is a
//! pinhole (eye, target, up, vertical field of view, image size), by default
//! framing a bounding box from a fixed 3/4 view ([`Camera::framing`]).
//!
//! What it does: near-plane clipping, a z-buffer per sample, supersampling
//! anti-aliasing (an ordered grid of `supersample`^2 samples per pixel,
//! averaged in linear light), Lambert + hemispheric ambient + a weak fill
//! light + Blinn-Phong specular, flat or crease-aware smooth normals, back
//! faces shaded too (darker: the inside of an open-looking fragment), soft
//! shadows of the key light (an orthographic shadow map with bilinear
//! percentage-closer filtering), a ground plane with a metric grid that fades
//! into the background, and alpha-blended transparent drawables (after the
//! opaque ones, far to near, without depth writes).
//!
//! Deterministic: the same input gives the same bytes. The image is split
//! into bands of sample rows rendered in parallel; every sample depends only
//! on the triangles in their fixed order (sorted with index tie-breaks), so
//! the thread count does not change a bit.
//!
//! Bags: a `visualization_msgs/Marker` of type TRIANGLE_LIST maps onto one
//! [`Drawable`]: its points become [`mesh_from_triangle_list`] (triangle k
//! is points 3k..3k+2, in the marker's frame), its per-vertex colours the
//! mesh's per-triangle colours ([`Paint::PerTriangle`]) or its `color` a
//! [`Paint::Uniform`], and the marker frame's /tf pose times the marker's
//! own pose the [`Drawable::pose`].

mod raster;

use std::borrow::Cow;

use nalgebra::Isometry3;

use crate::{
    geom::{Aabb, P3, V3},
    mesh::{Rgba, TriMesh},
};

/// What the renderer refuses (bad camera or options). Exit code 2.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// Image size out of range.
    #[error("image size {width} x {height} px: each side must be 1 to 16384 px")]
    Size {
        /// Width, px.
        width: u32,
        /// Height, px.
        height: u32,
    },
    /// The camera cannot see (eye at the target, non-finite values, bad field of view).
    #[error("camera: {0}")]
    Camera(String),
    /// Other options out of range.
    #[error("render options: {0}")]
    Options(String),
}

/// How a drawable's triangles are coloured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Paint {
    /// One colour (RGBA in [0, 1], sRGB; alpha below 1 is transparent).
    Uniform(Rgba),
    /// The mesh's per-triangle colours (`TriMesh::colors`); triangles
    /// without one take the given colour.
    PerTriangle(Rgba),
}

/// One thing to draw: a mesh in its own frame, placed in the world.
#[derive(Debug, Clone)]
pub struct Drawable<'a> {
    /// Name (an object, link or fragment; for legends and messages).
    pub name: String,
    /// Triangles in the drawable's own frame, m. Orientation does not
    /// matter (both sides are shaded) except that counter-clockwise seen
    /// from outside makes the outside the brighter side.
    pub mesh: Cow<'a, TriMesh>,
    /// Pose of the mesh frame in the world frame (m, rad).
    pub pose: Isometry3<f64>,
    /// Colour.
    pub paint: Paint,
    /// Draw the metric grid on its up-facing surfaces (a floor).
    pub grid: bool,
    /// Included in [`framing_box`] (false for a floor much larger than the scene).
    pub frame: bool,
}

impl<'a> Drawable<'a> {
    /// A drawable of one colour, framed, without grid.
    pub fn new(name: impl Into<String>, mesh: Cow<'a, TriMesh>, pose: Isometry3<f64>, color: Rgba) -> Self {
        Drawable { name: name.into(), mesh, pose, paint: Paint::Uniform(color), grid: false, frame: true }
    }

    /// Bounding box of the placed mesh, m (world frame).
    pub fn world_aabb(&self) -> Aabb {
        let mut b = Aabb::EMPTY;
        for p in &self.mesh.positions {
            b.grow(&(self.pose * p));
        }
        b
    }
}

/// The mesh of a triangle list (e.g. a Marker's TRIANGLE_LIST points, m):
/// triangle k is points 3k, 3k+1, 3k+2; a trailing incomplete triangle is
/// dropped. `colors` (one per point, RGBA in [0, 1]) become per-triangle
/// colours (the first corner's) when there is one per point.
pub fn mesh_from_triangle_list(points: &[[f64; 3]], colors: &[Rgba]) -> TriMesh {
    let n = points.len() / 3;
    TriMesh {
        positions: points[..3 * n].iter().map(|p| P3::new(p[0], p[1], p[2])).collect(),
        triangles: (0..n as u32).map(|k| [3 * k, 3 * k + 1, 3 * k + 2]).collect(),
        colors: if colors.len() == points.len() { (0..n).map(|k| colors[3 * k]).collect() } else { vec![] },
    }
}

/// A pinhole camera. Image x to the right, y down; pixel (i, j) covers
/// [i, i+1) x [j, j+1) px.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Eye position, m (world frame).
    pub eye: P3,
    /// Point looked at, m (world frame).
    pub target: P3,
    /// Up direction (world frame; need not be orthogonal to the view).
    pub up: V3,
    /// Vertical field of view, rad.
    pub vfov: f64,
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
}

/// A viewing direction for [`Camera::framing`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// Azimuth of the eye around the target, from +x towards +y, rad.
    pub azimuth: f64,
    /// Elevation of the eye above the target's horizontal plane, rad.
    pub elevation: f64,
    /// Vertical field of view, rad.
    pub vfov: f64,
    /// Free border around the framed box, as a fraction of the half image (0..0.9).
    pub margin: f64,
}

impl Default for View {
    /// A 3/4 view from the front right (-y side, a little +x), 28 degrees
    /// above, 35 degree vertical field of view, 6% border.
    fn default() -> Self {
        View {
            azimuth: (-62f64).to_radians(),
            elevation: 28f64.to_radians(),
            vfov: 35f64.to_radians(),
            margin: 0.06,
        }
    }
}

impl Camera {
    /// A camera at `eye` looking at `target`, z up.
    pub fn look_at(eye: P3, target: P3, vfov: f64, width: u32, height: u32) -> Camera {
        Camera { eye, target, up: V3::z(), vfov, width, height }
    }

    /// Checks size, finiteness, field of view and that up is not the view direction.
    pub fn validate(&self) -> Result<(), RenderError> {
        if !(1..=16384).contains(&self.width) || !(1..=16384).contains(&self.height) {
            return Err(RenderError::Size { width: self.width, height: self.height });
        }
        let fin = |v: &[f64]| v.iter().all(|c| c.is_finite());
        if !fin(self.eye.coords.as_slice()) || !fin(self.target.coords.as_slice()) || !fin(self.up.as_slice())
        {
            return Err(RenderError::Camera("non-finite eye, target or up".into()));
        }
        if !(self.vfov > 1e-3 && self.vfov < std::f64::consts::PI * 0.99) {
            return Err(RenderError::Camera(format!(
                "vertical field of view {:.3} deg: must be in (0.06, 178) deg",
                self.vfov.to_degrees()
            )));
        }
        let f = self.target - self.eye;
        if f.norm() < 1e-9 {
            return Err(RenderError::Camera("eye and target coincide".into()));
        }
        if f.normalize().cross(&self.up).norm() < 1e-6 {
            return Err(RenderError::Camera("up is parallel to the viewing direction".into()));
        }
        Ok(())
    }

    /// Right, up and forward unit vectors of the camera (world frame).
    pub fn basis(&self) -> (V3, V3, V3) {
        let f = (self.target - self.eye).normalize();
        let r = f.cross(&self.up).normalize();
        let u = r.cross(&f);
        (r, u, f)
    }

    /// Focal length, px (half the image height over tan(vfov / 2)).
    pub fn focal(&self) -> f64 {
        0.5 * self.height as f64 / (0.5 * self.vfov).tan()
    }

    /// Image position (x, y, px) and depth along the view axis (m) of a
    /// world point; `None` behind the eye.
    pub fn project(&self, p: &P3) -> Option<[f64; 3]> {
        let (r, u, f) = self.basis();
        let d = p - self.eye;
        let z = d.dot(&f);
        if z <= 0.0 {
            return None;
        }
        let k = self.focal() / z;
        Some([0.5 * self.width as f64 + k * d.dot(&r), 0.5 * self.height as f64 - k * d.dot(&u), z])
    }

    /// The camera that looks at `bbox` (m) from `view`, centred and as
    /// close as possible with every corner of the box inside the image
    /// (less the margin).
    pub fn framing(bbox: &Aabb, view: &View, width: u32, height: u32) -> Camera {
        let b = if bbox.is_empty() { Aabb { min: [-0.5; 3], max: [0.5; 3] } } else { *bbox };
        let (ca, sa, ce, se) =
            (view.azimuth.cos(), view.azimuth.sin(), view.elevation.cos(), view.elevation.sin());
        let back = V3::new(ce * ca, ce * sa, se);
        let up = if back.cross(&V3::z()).norm() < 1e-6 { V3::x() } else { V3::z() };
        let mut target = P3::from(b.center());
        let corners: Vec<P3> = (0..8)
            .map(|k| {
                P3::new(
                    if k & 1 == 0 { b.min[0] } else { b.max[0] },
                    if k & 2 == 0 { b.min[1] } else { b.max[1] },
                    if k & 4 == 0 { b.min[2] } else { b.max[2] },
                )
            })
            .collect();
        let (w, h) = (width.max(1) as f64, height.max(1) as f64);
        let focal = 0.5 * h / (0.5 * view.vfov).tan();
        let m = 1.0 - view.margin.clamp(0.0, 0.9);
        let extent = b.diagonal().max(1e-6);
        let mut cam = Camera { eye: target + back * extent, target, up, vfov: view.vfov, width, height };
        for _ in 0..4 {
            let (r, u, f) = (Camera { eye: target + back, ..cam }).basis();
            // Distance from the target such that every corner is inside.
            let mut dist: f64 = 1e-6;
            for q in &corners {
                let rel = q - target;
                let (x, y, z) = (rel.dot(&r), rel.dot(&u), rel.dot(&f));
                dist = dist.max(focal * x.abs() / (0.5 * w * m) - z).max(focal * y.abs() / (0.5 * h * m) - z);
            }
            cam = Camera { eye: target + back * dist, target, ..cam };
            // Centre the projected box.
            let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
            for q in &corners {
                if let Some(p) = cam.project(q) {
                    for k in 0..2 {
                        lo[k] = lo[k].min(p[k]);
                        hi[k] = hi[k].max(p[k]);
                    }
                }
            }
            let dx = 0.5 * (lo[0] + hi[0]) - 0.5 * w;
            let dy = 0.5 * (lo[1] + hi[1]) - 0.5 * h;
            target += (r * dx - u * dy) * (dist / focal);
            cam = Camera { eye: target + back * dist, target, ..cam };
        }
        cam
    }
}

/// The box the default camera frames: the union of the drawables with
/// [`Drawable::frame`] set (all of them if none is), m.
pub fn framing_box(drawables: &[Drawable]) -> Aabb {
    let framed: Vec<&Drawable> = drawables.iter().filter(|d| d.frame).collect();
    let pick: Vec<&Drawable> = if framed.is_empty() { drawables.iter().collect() } else { framed };
    pick.iter().fold(Aabb::EMPTY, |b, d| b.union(&d.world_aabb()))
}

/// The key light (casts the shadows), a fill light and ambient light.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Light {
    /// Direction towards the key light (world frame; normalised when used).
    pub direction: V3,
    /// Key light intensity (1: white surface facing it is white).
    pub intensity: f32,
    /// Fill light intensity (from the opposite side, no shadows).
    pub fill: f32,
    /// Ambient intensity (sky from above, a little less from below).
    pub ambient: f32,
    /// Specular strength (0: none).
    pub specular: f32,
    /// Blinn-Phong exponent.
    pub shininess: f32,
}

impl Default for Light {
    /// A key light from above, behind the default camera's left shoulder.
    fn default() -> Self {
        Light {
            direction: V3::new(-0.25, -0.55, 1.0),
            intensity: 0.78,
            fill: 0.16,
            ambient: 0.30,
            specular: 0.22,
            shininess: 48.0,
        }
    }
}

/// Shading normals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shading {
    /// One normal per triangle.
    Flat,
    /// Corner normals averaged over the faces around a vertex whose normals
    /// are within `crease` (rad) of the corner's face: smooth surfaces look
    /// smooth, edges (a fragment's crack faces) stay sharp.
    Smooth {
        /// Crease angle, rad.
        crease: f64,
    },
}

/// The floor under everything.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Ground {
    /// None: the background shows below the scene.
    None,
    /// A plane at the lowest point of the drawables, with the grid.
    Auto,
    /// A plane at this height, m, with the grid.
    At(f64),
}

/// Options of [`render`] (config struct).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Samples per pixel along each axis (1: no anti-aliasing; 1..=4).
    pub supersample: u32,
    /// Normals.
    pub shading: Shading,
    /// Lights.
    pub light: Light,
    /// Shadow map side, texels (0: no shadows; up to 8192).
    pub shadow_map: u32,
    /// Shadow softness: filter radius in shadow-map texels.
    pub shadow_softness: f32,
    /// Ground plane.
    pub ground: Ground,
    /// Ground plane colour (sRGB, [0, 1]).
    pub ground_color: [f32; 3],
    /// Background at the top and at the bottom of the image (sRGB, [0, 1]).
    pub background: [[f32; 3]; 2],
    /// Grid spacing, m (0: automatic from the scene size); lines every
    /// spacing, stronger every ten.
    pub grid: f64,
    /// Fade distant surfaces into the background (distance fog).
    pub fog: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            supersample: 3,
            shading: Shading::Smooth { crease: 35f64.to_radians() },
            light: Light::default(),
            shadow_map: 2048,
            shadow_softness: 1.5,
            ground: Ground::Auto,
            ground_color: [0.80, 0.80, 0.78],
            background: [[0.80, 0.85, 0.90], [0.96, 0.96, 0.95]],
            grid: 0.0,
            fog: true,
        }
    }
}

impl RenderOptions {
    /// Flat-coloured, unlit-background options for tests and masks: no
    /// ground, no shadows, no fog, one background colour.
    pub fn plain(background: [f32; 3]) -> Self {
        RenderOptions {
            ground: Ground::None,
            shadow_map: 0,
            fog: false,
            background: [background, background],
            ..Default::default()
        }
    }

    /// Checks the ranges.
    pub fn validate(&self) -> Result<(), RenderError> {
        if !(1..=4).contains(&self.supersample) {
            return Err(RenderError::Options(format!("supersample {}: must be 1 to 4", self.supersample)));
        }
        if self.shadow_map > 8192 {
            return Err(RenderError::Options(format!("shadow map {} texels: at most 8192", self.shadow_map)));
        }
        if !(self.grid.is_finite() && self.grid >= 0.0) {
            return Err(RenderError::Options(format!(
                "grid spacing {} m: must be finite and >= 0",
                self.grid
            )));
        }
        if let Ground::At(z) = self.ground {
            if !z.is_finite() {
                return Err(RenderError::Options(format!("ground height {z} m: must be finite")));
            }
        }
        let l = &self.light;
        if !l.direction.iter().all(|c| c.is_finite()) || l.direction.norm() < 1e-12 {
            return Err(RenderError::Options("light direction must be finite and non-zero".into()));
        }
        Ok(())
    }
}

/// An RGB8 image, rows top to bottom.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// Pixels, 3 bytes each (sRGB), row-major.
    pub rgb: Vec<u8>,
}

impl Image {
    /// The pixel at (x, y).
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = 3 * (y as usize * self.width as usize + x as usize);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }
}

/// Renders `drawables` seen by `camera`.
pub fn render(
    drawables: &[Drawable],
    camera: &Camera,
    options: &RenderOptions,
) -> Result<Image, RenderError> {
    camera.validate()?;
    options.validate()?;
    for d in drawables {
        if let Some(k) = d.mesh.positions.iter().position(|p| !p.coords.iter().all(|c| c.is_finite())) {
            return Err(RenderError::Options(format!("drawable '{}': vertex {k} is not finite", d.name)));
        }
        if let Some(t) =
            d.mesh.triangles.iter().position(|t| t.iter().any(|&i| i as usize >= d.mesh.positions.len()))
        {
            return Err(RenderError::Options(format!(
                "drawable '{}': triangle {t} has an index out of range",
                d.name
            )));
        }
    }
    Ok(raster::Renderer::new(drawables, camera, options).run())
}

/// A distinct, deterministic colour for fragment `id` of object `object`:
/// hues along the golden-ratio sequence from a hash of the name, so that
/// neighbouring ids differ strongly and the same fragment always gets the
/// same colour. Saturated, mid-bright (sRGB, alpha 1).
pub fn fragment_color(object: &str, id: u32) -> Rgba {
    // FNV-1a: stable across platforms and Rust versions.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in object.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    let base = (h >> 11) as f64 / (1u64 << 53) as f64;
    let hue = (base + id as f64 * 0.618_033_988_749_895).fract();
    // Alternate saturation and value a little so that near hues still differ.
    let s = [0.62, 0.78, 0.70][(id % 3) as usize];
    let v = [0.92, 0.80, 0.86][((id / 3) % 3) as usize];
    let [r, g, b] = hsv(hue, s, v);
    [r, g, b, 1.0]
}

/// HSV (each in [0, 1]) to sRGB.
pub fn hsv(h: f64, s: f64, v: f64) -> [f32; 3] {
    let h6 = (h.rem_euclid(1.0)) * 6.0;
    let i = h6.floor() as i32 % 6;
    let f = h6 - h6.floor();
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    let (r, g, b) = match i {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    [r as f32, g as f32, b as f32]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fragment_colors_are_stable_and_distinct() {
        assert_eq!(fragment_color("vase", 3), fragment_color("vase", 3));
        let c: Vec<Rgba> = (0..8).map(|i| fragment_color("vase", i)).collect();
        for i in 0..c.len() {
            for j in 0..i {
                let d: f32 = (0..3).map(|k| (c[i][k] - c[j][k]).abs()).sum();
                assert!(d > 0.08, "fragments {i} and {j}: {:?} vs {:?}", c[i], c[j]);
            }
        }
        assert_ne!(fragment_color("vase", 0), fragment_color("glass", 0));
    }

    #[test]
    fn framing_puts_every_corner_inside_the_image() {
        let b = Aabb { min: [-0.6, -0.4, 0.0], max: [0.6, 0.4, 0.75] };
        let cam = Camera::framing(&b, &View::default(), 640, 360);
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for k in 0..8 {
            let q = P3::new(
                if k & 1 == 0 { b.min[0] } else { b.max[0] },
                if k & 2 == 0 { b.min[1] } else { b.max[1] },
                if k & 4 == 0 { b.min[2] } else { b.max[2] },
            );
            let p = cam.project(&q).unwrap();
            for j in 0..2 {
                lo[j] = lo[j].min(p[j]);
                hi[j] = hi[j].max(p[j]);
            }
        }
        assert!(lo[0] >= 0.0 && lo[1] >= 0.0 && hi[0] <= 640.0 && hi[1] <= 360.0, "{lo:?} {hi:?}");
        // Tight in one direction at least (the margin is 6%), and centred.
        let fill = ((hi[0] - lo[0]) / 640.0).max((hi[1] - lo[1]) / 360.0);
        assert!(fill > 0.9, "fills {fill}");
        assert!(((lo[0] + hi[0]) / 2.0 - 320.0).abs() < 1.0 && ((lo[1] + hi[1]) / 2.0 - 180.0).abs() < 1.0);
    }

    #[test]
    fn triangle_lists_become_meshes() {
        let pts = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [1.0, 0.0, 1.0],
            [0.0, 1.0, 1.0],
            [9.0; 3],
        ];
        let cols: Vec<Rgba> = (0..7).map(|k| [k as f32 / 7.0, 0.0, 0.0, 1.0]).collect();
        let m = mesh_from_triangle_list(&pts, &cols);
        assert_eq!(m.triangles, vec![[0, 1, 2], [3, 4, 5]]);
        assert_eq!(m.positions.len(), 6);
        assert_eq!(m.colors, vec![cols[0], cols[3]]);
        assert!(mesh_from_triangle_list(&pts[..6], &[]).colors.is_empty());
    }

    #[test]
    fn bad_camera_and_options_are_refused() {
        let c = Camera::look_at(P3::new(1.0, 0.0, 0.0), P3::origin(), 0.7, 10, 10);
        assert!(c.validate().is_ok());
        assert!(Camera { width: 0, ..c }.validate().is_err());
        assert!(Camera { eye: P3::origin(), ..c }.validate().is_err());
        assert!(Camera { vfov: 0.0, ..c }.validate().is_err());
        assert!(Camera { up: V3::x(), ..c }.validate().is_err());
        assert!(RenderOptions { supersample: 0, ..Default::default() }.validate().is_err());
        let m = TriMesh {
            positions: vec![P3::new(f64::NAN, 0.0, 0.0)],
            triangles: vec![[0, 0, 0]],
            colors: vec![],
        };
        let d = Drawable::new("nan", Cow::Owned(m), Isometry3::identity(), [1.0; 4]);
        let e = render(&[d], &c, &RenderOptions::default()).unwrap_err();
        assert!(e.to_string().contains("'nan'"), "{e}");
    }
}
