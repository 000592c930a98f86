//! The software renderer: camera geometry against an analytic projection,
//! z-buffer order, determinism, the `render` command and its errors.

use std::borrow::Cow;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use shatter::{
    mesh::{
        primitives::{cuboid, Tessellation},
        TriMesh,
    },
    render::{render, Camera, Drawable, RenderOptions},
};

use crate::common::{data, run, shatter};

const BG: [f32; 3] = [0.0, 0.0, 0.0];

fn unit_box() -> TriMesh {
    cuboid([1.0, 1.0, 1.0], &Tessellation::default()).unwrap()
}

/// Projects `p` with a pinhole written out independently of the renderer:
/// eye, look-at basis (z up), focal length from the vertical field of view.
fn pinhole(eye: Point3<f64>, target: Point3<f64>, vfov: f64, w: f64, h: f64, p: Point3<f64>) -> [f64; 2] {
    let f = (target - eye).normalize();
    let r = f.cross(&Vector3::z()).normalize();
    let u = r.cross(&f);
    let d = p - eye;
    let focal = (h / 2.0) / (vfov / 2.0).tan();
    [w / 2.0 + focal * d.dot(&r) / d.dot(&f), h / 2.0 - focal * d.dot(&u) / d.dot(&f)]
}

/// Convex hull by Andrew's monotone chain: cross(b - a, p - a) > 0 inside for each edge (a, b).
fn hull(mut pts: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    let cross =
        |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut lower: Vec<[f64; 2]> = vec![];
    for &p in &pts {
        while lower.len() >= 2 && cross(lower[lower.len() - 2], lower[lower.len() - 1], p) <= 0.0 {
            lower.pop();
        }
        lower.push(p);
    }
    let mut upper: Vec<[f64; 2]> = vec![];
    for &p in pts.iter().rev() {
        while upper.len() >= 2 && cross(upper[upper.len() - 2], upper[upper.len() - 1], p) <= 0.0 {
            upper.pop();
        }
        upper.push(p);
    }
    lower.pop();
    upper.pop();
    lower.extend(upper);
    lower
}

/// Signed distance from `p` to the convex polygon `h` (negative inside), px.
fn signed_distance(h: &[[f64; 2]], p: [f64; 2]) -> f64 {
    let mut inside = f64::NEG_INFINITY;
    let mut outside: f64 = f64::INFINITY;
    let mut out = false;
    for k in 0..h.len() {
        let (a, b) = (h[k], h[(k + 1) % h.len()]);
        let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
        let len = (ex * ex + ey * ey).sqrt();
        let s = (ex * (p[1] - a[1]) - ey * (p[0] - a[0])) / len;
        inside = inside.max(-s);
        if s < 0.0 {
            out = true;
        }
        let t = (((p[0] - a[0]) * ex + (p[1] - a[1]) * ey) / (len * len)).clamp(0.0, 1.0);
        let (qx, qy) = (a[0] + t * ex - p[0], a[1] + t * ey - p[1]);
        outside = outside.min((qx * qx + qy * qy).sqrt());
    }
    if out {
        outside
    } else {
        inside
    }
}

#[test]
fn a_unit_box_projects_where_the_pinhole_says() {
    let mesh = unit_box();
    let (w, h) = (320u32, 240u32);
    let pose = Isometry3::from_parts(
        Translation3::new(0.1, -0.2, 0.3),
        UnitQuaternion::from_euler_angles(0.2, -0.1, 0.5),
    );
    let eye = Point3::new(2.5, -3.0, 2.0);
    let target = Point3::new(0.0, 0.0, 0.2);
    let vfov = 40f64.to_radians();
    let cam = Camera::look_at(eye, target, vfov, w, h);
    let d = Drawable::new("box", Cow::Borrowed(&mesh), pose, [0.9, 0.5, 0.2, 1.0]);
    let img = render(&[d], &cam, &RenderOptions::plain(BG)).unwrap();
    assert_eq!((img.width, img.height, img.rgb.len()), (w, h, (w * h * 3) as usize));
    let corners: Vec<[f64; 2]> =
        mesh.positions.iter().map(|p| pinhole(eye, target, vfov, w as f64, h as f64, pose * p)).collect();
    let sil = hull(corners);
    let (mut inside, mut outside, mut edge) = (0, 0, 0);
    for y in 0..h {
        for x in 0..w {
            let c = [x as f64 + 0.5, y as f64 + 0.5];
            let sd = signed_distance(&sil, c);
            let px = img.pixel(x, y);
            let bg = px == [0, 0, 0];
            if sd < -1.0 {
                assert!(!bg, "pixel ({x}, {y}) is {sd:.2} px inside the silhouette but background");
                inside += 1;
            } else if sd > 1.0 {
                assert!(bg, "pixel ({x}, {y}) is {sd:.2} px outside the silhouette but {px:?}");
                outside += 1;
            } else {
                edge += 1;
            }
        }
    }
    assert!(inside > 2000 && outside > 20000 && edge > 100, "{inside} {outside} {edge}");
}

#[test]
fn near_surfaces_hide_far_ones_whatever_the_order() {
    let mesh = unit_box();
    let eye = Point3::new(0.0, -6.0, 0.0);
    let cam = Camera::look_at(eye, Point3::origin(), 30f64.to_radians(), 160, 120);
    let near = Drawable::new(
        "near",
        Cow::Borrowed(&mesh),
        Isometry3::translation(0.0, -1.5, 0.0),
        [1.0, 0.0, 0.0, 1.0],
    );
    let far = Drawable::new(
        "far",
        Cow::Borrowed(&mesh),
        Isometry3::translation(0.8, 1.5, 0.5),
        [0.0, 0.0, 1.0, 1.0],
    );
    let opts = RenderOptions::plain(BG);
    let a = render(&[near.clone(), far.clone()], &cam, &opts).unwrap();
    let b = render(&[far, near], &cam, &opts).unwrap();
    assert_eq!(a, b, "drawing order changed the picture");
    let c = a.pixel(80, 60);
    assert!(c[0] > 40 && c[2] < 10, "centre pixel {c:?} is not the near (red) box");
    // The far box shows beside the near one (it is offset and sticks out upwards and to the right).
    let blue = (0..120).flat_map(|y| (0..160).map(move |x| (x, y))).filter(|&(x, y)| {
        let p = a.pixel(x, y);
        p[2] > 40 && p[0] < 10
    });
    assert!(blue.count() > 100, "the far (blue) box is nowhere");
}

#[test]
fn rendering_is_deterministic_and_thread_count_free() {
    let cfg = shatter::config::Config::builtin();
    let scene = shatter::scene::load(&shatter::app::default_scene(), &cfg).unwrap();
    let ds = shatter::app::render::scene_drawables(&scene, true);
    assert!(ds.iter().any(|d| d.name == "floor" && d.grid && !d.frame), "the floor is not recognised");
    let cam = shatter::app::render::CameraArgs::default().camera(&ds, 320, 180).unwrap();
    let opts = shatter::app::render::options_for(&ds, 2);
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let two = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let a = one.install(|| render(&ds, &cam, &opts).unwrap());
    let b = two.install(|| render(&ds, &cam, &opts).unwrap());
    let c = render(&ds, &cam, &opts).unwrap();
    assert!(a == b && b == c, "renders differ");
    // Not a blank picture: many distinct colours.
    let mut colours: Vec<[u8; 3]> = a.rgb.chunks(3).map(|p| [p[0], p[1], p[2]]).collect();
    colours.sort();
    colours.dedup();
    assert!(colours.len() > 500, "{} colours", colours.len());
}

#[test]
fn transparent_surfaces_blend_over_what_is_behind() {
    let mesh = unit_box();
    let cam = Camera::look_at(Point3::new(0.0, -6.0, 0.0), Point3::origin(), 30f64.to_radians(), 160, 120);
    let back = Drawable::new(
        "back",
        Cow::Borrowed(&mesh),
        Isometry3::translation(0.0, 1.5, 0.0),
        [1.0, 0.0, 0.0, 1.0],
    );
    let glass = Drawable::new(
        "glass",
        Cow::Borrowed(&mesh),
        Isometry3::translation(0.0, -1.5, 0.0),
        [0.0, 0.0, 1.0, 0.4],
    );
    let img = render(&[glass, back], &cam, &RenderOptions::plain(BG)).unwrap();
    let c = img.pixel(80, 60);
    assert!(c[0] > 20 && c[2] > 20, "centre {c:?}: the red box should show through the blue glass");
}

fn png_size(path: &std::path::Path) -> (u32, u32, Vec<u8>) {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size()];
    let info = r.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

#[test]
fn cli_writes_a_png_of_the_requested_size() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sub/spot.png");
    let mut c = shatter();
    c.arg("render").arg(data("spot.obj")).arg("--out").arg(&out);
    c.args(["--width", "200", "--height", "120", "--supersample", "2", "--title", "spot", "--json"]);
    let (code, stdout, err) = run(c);
    assert_eq!(code, 0, "{err}");
    let j: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(j["width"], 200);
    let (w, h, px) = png_size(&out);
    assert_eq!((w, h), (200, 120));
    let first = &px[..3];
    assert!(px.chunks(3).any(|p| p != first), "a uniform picture");
    // An explicit eye and the scene run through the world for a moment.
    let out2 = dir.path().join("at.png");
    let mut c = shatter();
    c.arg("render").arg(data("tetra.dae")).arg("--out").arg(&out2);
    c.args(["--width", "64", "--height", "48", "--at", "0.05", "--eye", "3,-3,2", "--supersample", "1"]);
    let (code, stdout, err) = run(c);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("t = 0.05"), "{stdout}");
    assert_eq!(png_size(&out2).0, 64);
}

#[test]
fn cli_bad_input_is_exit_2_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.png");
    let cases: [(&[&str], &str); 6] = [
        (&["--width", "0"], "image size"),
        (&["--height", "20000"], "image size"),
        (&["--at", "-1"], "--at"),
        (&["--fov", "0"], "field of view"),
        (&["--supersample", "9"], "supersample"),
        (&["--eye", "0,0,0", "--target", "0,0,0"], "coincide"),
    ];
    for (args, what) in cases {
        let mut c = shatter();
        c.arg("render").arg(data("tetra.dae")).arg("--out").arg(&out).args(args);
        let (code, _, err) = run(c);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(err.starts_with("error: ") && err.contains(what), "{args:?}: {err}");
    }
    let bag = dir.path().join("run.mcap");
    std::fs::write(&bag, b"\x89MCAP0\r\n").unwrap();
    let mut c = shatter();
    c.arg("render").arg(&bag).arg("--out").arg(&out);
    let (code, _, err) = run(c);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("run.mcap") && err.contains("bag"), "{err}");
    let mut c = shatter();
    c.arg("render").arg(dir.path().join("missing.urdf")).arg("--out").arg(&out);
    let (code, _, err) = run(c);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("missing.urdf"), "{err}");
    assert!(!out.exists());
}

#[test]
fn world_drawables_follow_the_bodies() {
    let cfg = shatter::config::Config::builtin();
    let scene = shatter::scene::load(&data("tetra.dae"), &cfg).unwrap();
    let mut w = shatter::world::World::from_scene(&scene, &cfg, &Default::default()).unwrap();
    assert_eq!(w.drawables().len(), 1);
    assert_eq!(w.fragment_count(), 0);
    assert_eq!(w.kinetic_energy(), 0.0);
    let b = w.objects[0].body.unwrap();
    w.rigid.set_velocity(b, Vector3::new(2.0, 0.0, 0.0), Vector3::zeros());
    let m = w.rigid.mass_properties(b).unwrap().0;
    assert!((w.kinetic_energy() - 0.5 * m * 4.0).abs() < 1e-9 * m);
    for _ in 0..24 {
        w.step().unwrap();
    }
    let d = &w.drawables()[0];
    let moved = d.pose * d.mesh.positions[0] - d.mesh.positions[0];
    assert!(moved.x > 0.05, "the drawable did not move with its body: {moved:?}");
}

/// A bag with one triangle-list marker in frame `piece`, moved by /tf from
/// x = 0 (t = 0) to x = 1 m (t = 1 s), deleted at t = 2 s, plus a static
/// floor marker in `world`.
fn marker_bag(path: &std::path::Path) {
    use shatter::bag::{BagWriter, WriterOptions};
    use shatter::msgs::{self, Header, Marker, MarkerArray, TFMessage, Time, TransformStamped};
    let mut w = BagWriter::create(path, &WriterOptions::default()).unwrap();
    let tri_box = |ns: &str, frame: &str, half: [f64; 3], color: [f32; 3]| {
        let m = unit_box();
        let mut points = vec![];
        for t in &m.triangles {
            for &v in t {
                let p = m.positions[v as usize];
                points.push(msgs::Point {
                    x: p.x * 2.0 * half[0],
                    y: p.y * 2.0 * half[1],
                    z: p.z * 2.0 * half[2],
                });
            }
        }
        Marker {
            header: Header { stamp: Time::default(), frame_id: frame.into() },
            ns: ns.into(),
            id: 0,
            type_: Marker::TRIANGLE_LIST,
            action: 0,
            pose: msgs::Pose {
                orientation: msgs::Quaternion { w: 1.0, ..Default::default() },
                ..Default::default()
            },
            scale: msgs::Vector3 { x: 1.0, y: 1.0, z: 1.0 },
            color: msgs::ColorRGBA { r: color[0], g: color[1], b: color[2], a: 1.0 },
            frame_locked: true,
            points,
            ..Default::default()
        }
    };
    let floor = tri_box("floor", "world", [2.0, 2.0, 0.01], [0.5, 0.5, 0.5]);
    let piece = tri_box("piece", "piece", [0.1, 0.1, 0.1], [0.9, 0.1, 0.1]);
    w.write("/markers", 0, 0, &MarkerArray { markers: vec![floor, piece.clone()] }).unwrap();
    for k in 0..=20u64 {
        let t = k * 100_000_000;
        let tf = TFMessage {
            transforms: vec![TransformStamped {
                header: Header { stamp: Time::from_secs(t as f64 * 1e-9), frame_id: "world".into() },
                child_frame_id: "piece".into(),
                transform: msgs::Transform {
                    translation: msgs::Vector3 { x: (k as f64 * 0.1).min(1.0), y: 0.0, z: 0.11 },
                    rotation: msgs::Quaternion { w: 1.0, ..Default::default() },
                },
            }],
        };
        w.write("/tf", t, t, &tf).unwrap();
    }
    let delete = Marker { action: 2, points: vec![], ..piece };
    w.write("/markers", 2_000_000_001, 2_000_000_001, &MarkerArray { markers: vec![delete] }).unwrap();
    w.finish().unwrap();
}

#[test]
fn render_draws_a_moment_of_a_bag_from_its_markers_and_tf() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("m.mcap");
    marker_bag(&bag);
    let shot = |at: &str, name: &str| {
        let out = dir.path().join(name);
        let mut c = shatter();
        c.args(["render", bag.to_str().unwrap(), "--at", at, "--out", out.to_str().unwrap()]);
        c.args(["--width", "320", "--height", "240", "--eye", "0,-4,2", "--target", "0.5,0,0"]);
        let (code, stdout, err) = run(c);
        (code, stdout, err, out)
    };
    let (code, stdout, err, a) = shot("0.0", "a.png");
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("2 drawables"), "{stdout}");
    let (code, _, err, b) = shot("1.5", "b.png");
    assert_eq!(code, 0, "{err}");
    // The red piece moved 1 m along +x: its pixels' mean column moved right.
    let red_x = |p: &std::path::Path| {
        let img = image_rgb(p);
        let (mut sum, mut n) = (0.0, 0.0);
        for (i, px) in img.2.chunks(3).enumerate() {
            if px[0] > 120 && px[1] < 60 && px[2] < 60 {
                sum += (i % img.0) as f64;
                n += 1.0;
            }
        }
        assert!(n > 20.0, "no red piece in {}", p.display());
        sum / n
    };
    assert!(red_x(&b) > red_x(&a) + 20.0, "the piece did not move: {} -> {}", red_x(&a), red_x(&b));
    // After the DELETE only the floor is left.
    let (code, stdout, err, _) = shot("3.0", "c.png");
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("1 drawables"), "{stdout}");
}

/// Width, height and RGB8 pixels of a PNG.
fn image_rgb(p: &std::path::Path) -> (usize, usize, Vec<u8>) {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(p).unwrap()));
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size()];
    let info = r.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    let rgb = match info.color_type {
        png::ColorType::Rgba => buf.chunks(4).flat_map(|c| [c[0], c[1], c[2]]).collect(),
        _ => buf,
    };
    (info.width as usize, info.height as usize, rgb)
}
