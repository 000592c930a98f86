//! The rasteriser behind [`super::render`]: triangle set-up (world
//! placement, normals, near-plane clipping, projection), the shadow map,
//! banded parallel rasterisation with a z-buffer per sample, shading and
//! the resolve of samples to pixels.

use rayon::prelude::*;

use super::{Camera, Drawable, Ground, Image, Paint, RenderOptions, Shading};
use crate::geom::{Aabb, P3, V3};

/// Pixel rows per band (the unit of parallel work).
const BAND: usize = 16;

/// A triangle in the world, before projection.
#[derive(Clone)]
struct WorldTri {
    p: [P3; 3],
    n: [V3; 3],
    albedo: [f32; 3],
    alpha: f32,
    grid: bool,
}

/// A triangle with its sort key (a depth, m).
type Keyed = (f64, Tri);

/// A projected triangle, ready to rasterise.
struct Tri {
    /// Sample-space x, y of the corners.
    s: [[f64; 2]; 3],
    /// 1 / depth of the corners, 1/m.
    iz: [f64; 3],
    /// World positions, m.
    p: [P3; 3],
    /// Shading normals at the corners (turned to the camera's side for back faces).
    n: [V3; 3],
    /// Unit geometric normal, on the camera's side.
    geo: V3,
    back: bool,
    albedo: [f32; 3],
    alpha: f32,
    grid: bool,
    /// Sample rows [y0, y1) it may cover.
    rows: (usize, usize),
    /// Barycentric weights as linear functions of the sample position:
    /// b_k = e[k][0] + e[k][1] x + e[k][2] y.
    e: [[f64; 3]; 3],
    /// 1 / depth as a linear function of the sample position (like `e`).
    izp: [f64; 3],
}

impl Tri {
    #[inline]
    fn bary(&self, x: f64, y: f64) -> [f64; 3] {
        let e = &self.e;
        [
            e[0][0] + e[0][1] * x + e[0][2] * y,
            e[1][0] + e[1][1] * x + e[1][2] * y,
            e[2][0] + e[2][1] * x + e[2][2] * y,
        ]
    }
}

/// sRGB component in [0, 1] to linear.
fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn linear_to_srgb(c: f32) -> f32 {
    if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// Lookup table from linear light to sRGB bytes.
struct Luts {
    to_srgb: Vec<u8>,
}

const SRGB_STEPS: usize = 4096;

impl Luts {
    fn new() -> Luts {
        let to_srgb = (0..SRGB_STEPS)
            .map(|i| {
                (linear_to_srgb(i as f32 / (SRGB_STEPS - 1) as f32) * 255.0 + 0.5).clamp(0.0, 255.0) as u8
            })
            .collect();
        Luts { to_srgb }
    }

    #[inline]
    fn encode(&self, c: f32) -> u8 {
        self.to_srgb[(c.clamp(0.0, 1.0) * (SRGB_STEPS - 1) as f32 + 0.5) as usize]
    }
}

fn lin3(c: [f32; 3]) -> [f32; 3] {
    [srgb_to_linear(c[0]), srgb_to_linear(c[1]), srgb_to_linear(c[2])]
}

/// An orthographic depth map seen from the key light, stored in 4 x 4
/// texel blocks (one 64-byte cache line each: a filtered lookup touches
/// one or two lines instead of eight).
struct ShadowMap {
    n: usize,
    depth: Vec<f32>,
    /// Light right, up, forward (the direction light travels).
    basis: (V3, V3, V3),
    origin: [f64; 2],
    texel: f64,
    softness: f64,
}

impl ShadowMap {
    #[inline]
    fn index(&self, x: usize, y: usize) -> usize {
        (((y >> 2) * (self.n >> 2) + (x >> 2)) << 4) | ((y & 3) << 2) | (x & 3)
    }

    fn build(tris: &[WorldTri], region: &Aabb, light: V3, n: usize, softness: f64) -> ShadowMap {
        let lf = -light;
        let helper = if lf.cross(&V3::z()).norm() < 1e-6 { V3::x() } else { V3::z() };
        let lr = lf.cross(&helper).normalize();
        let lu = lr.cross(&lf);
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for k in 0..8 {
            let q = V3::new(
                if k & 1 == 0 { region.min[0] } else { region.max[0] },
                if k & 2 == 0 { region.min[1] } else { region.max[1] },
                if k & 4 == 0 { region.min[2] } else { region.max[2] },
            );
            for (j, axis) in [lr, lu].iter().enumerate() {
                lo[j] = lo[j].min(q.dot(axis));
                hi[j] = hi[j].max(q.dot(axis));
            }
        }
        let n = n.div_ceil(4).max(1) * 4;
        let side = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-9);
        let texel = side / n as f64;
        let mut sm = ShadowMap {
            n,
            depth: vec![f32::INFINITY; n * n],
            basis: (lr, lu, lf),
            origin: lo,
            texel,
            softness,
        };
        for t in tris {
            let mut s = [[0f64; 3]; 3];
            for k in 0..3 {
                let c = t.p[k].coords;
                s[k] = [(c.dot(&lr) - lo[0]) / texel, (c.dot(&lu) - lo[1]) / texel, c.dot(&lf)];
            }
            sm.raster(&s);
        }
        sm
    }

    /// Rasterises one triangle (texel x, y, depth) into the map, keeping the nearest depth.
    fn raster(&mut self, s: &[[f64; 3]; 3]) {
        let area = (s[1][0] - s[0][0]) * (s[2][1] - s[0][1]) - (s[1][1] - s[0][1]) * (s[2][0] - s[0][0]);
        if area.abs() < 1e-12 {
            return;
        }
        let n = self.n as f64;
        let xmin = s.iter().map(|v| v[0]).fold(f64::INFINITY, f64::min);
        let xmax = s.iter().map(|v| v[0]).fold(f64::NEG_INFINITY, f64::max);
        let ymin = s.iter().map(|v| v[1]).fold(f64::INFINITY, f64::min);
        let ymax = s.iter().map(|v| v[1]).fold(f64::NEG_INFINITY, f64::max);
        if xmax < 0.0 || ymax < 0.0 || xmin > n || ymin > n {
            return;
        }
        let x0 = (xmin - 0.5).ceil().max(0.0) as usize;
        let x1 = ((xmax - 0.5).floor().min(n - 1.0)) as i64;
        let y0 = (ymin - 0.5).ceil().max(0.0) as usize;
        let y1 = ((ymax - 0.5).floor().min(n - 1.0)) as i64;
        if x1 < x0 as i64 || y1 < y0 as i64 {
            // Smaller than a texel: mark the texel it falls in.
            let (cx, cy) = ((xmin + xmax) * 0.5, (ymin + ymax) * 0.5);
            if cx >= 0.0 && cy >= 0.0 && cx < n && cy < n {
                let i = self.index(cx as usize, cy as usize);
                let d = s.iter().map(|v| v[2]).fold(f64::INFINITY, f64::min) as f32;
                self.depth[i] = self.depth[i].min(d);
            }
            return;
        }
        let inv = 1.0 / area;
        for y in y0..=y1 as usize {
            let py = y as f64 + 0.5;
            for x in x0..=x1 as usize {
                let px = x as f64 + 0.5;
                let w0 = ((s[2][0] - s[1][0]) * (py - s[1][1]) - (s[2][1] - s[1][1]) * (px - s[1][0])) * inv;
                let w1 = ((s[0][0] - s[2][0]) * (py - s[2][1]) - (s[0][1] - s[2][1]) * (px - s[2][0])) * inv;
                let w2 = 1.0 - w0 - w1;
                // A little conservative: casters are slightly fattened so that
                // thin shells do not leak light at their rims.
                if w0 < -1e-3 || w1 < -1e-3 || w2 < -1e-3 {
                    continue;
                }
                let d = (w0 * s[0][2] + w1 * s[1][2] + w2 * s[2][2]) as f32;
                let i = self.index(x, y);
                if d < self.depth[i] {
                    self.depth[i] = d;
                }
            }
        }
    }

    /// Fraction of the key light reaching `p` (m) on a surface of unit
    /// normal `g`: bilinear percentage-closer filtering over four taps.
    fn lit(&self, p: &P3, g: &V3) -> f32 {
        let (lr, lu, lf) = self.basis;
        let towards = if g.dot(&lf) > 0.0 { -g } else { *g };
        // Normal offset and depth bias grow as the surface turns edge-on to
        // the light (slope-scaled), against acne at the shadow terminator.
        let c = towards.dot(&lf).abs().max(0.05);
        let tan = ((1.0 - c * c).sqrt() / c).min(6.0);
        let q = p.coords + towards * (self.texel * (1.5 + 1.5 * (1.0 - c)));
        let (u, v) = (
            (q.dot(&lr) - self.origin[0]) / self.texel - 0.5,
            (q.dot(&lu) - self.origin[1]) / self.texel - 0.5,
        );
        let d = (q.dot(&lf) - self.texel * (1.5 + tan)) as f32;
        let r = 0.5 * self.softness;
        let mut sum = 0.0f32;
        for (ox, oy) in [(-r, -r), (r, -r), (-r, r), (r, r)] {
            sum += self.bilinear(u + ox, v + oy, d);
        }
        0.25 * sum
    }

    fn bilinear(&self, x: f64, y: f64, d: f32) -> f32 {
        let (x0, y0) = (floor(x), floor(y));
        let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
        let at = |xi: f64, yi: f64| -> f32 {
            if xi < 0.0 || yi < 0.0 || xi >= self.n as f64 || yi >= self.n as f64 {
                return 1.0;
            }
            if d <= self.depth[self.index(xi as usize, yi as usize)] {
                1.0
            } else {
                0.0
            }
        };
        let a = at(x0, y0) * (1.0 - fx) + at(x0 + 1.0, y0) * fx;
        let b = at(x0, y0 + 1.0) * (1.0 - fx) + at(x0 + 1.0, y0 + 1.0) * fx;
        a * (1.0 - fy) + b * fy
    }
}

/// Corner normals of a mesh placed with `pose`: flat, or smooth within the
/// crease angle over vertices welded by exact position.
fn corner_normals(d: &Drawable, shading: Shading) -> Vec<[V3; 3]> {
    let m = &*d.mesh;
    let rot = d.pose.rotation;
    let face: Vec<V3> = m
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] =
                [m.positions[t[0] as usize], m.positions[t[1] as usize], m.positions[t[2] as usize]];
            (b - a).cross(&(c - a))
        })
        .collect();
    let unit: Vec<V3> = face.iter().map(|n| n.try_normalize(0.0).unwrap_or_else(V3::z)).collect();
    let crease = match shading {
        Shading::Flat => {
            return unit.iter().map(|n| [rot * n; 3]).collect();
        }
        Shading::Smooth { crease } => crease.cos(),
    };
    // Weld by exact position (meshes from primitives and triangle soups
    // repeat vertices along seams): canonical id per distinct position.
    let nv = m.positions.len();
    let mut order: Vec<u32> = (0..nv as u32).collect();
    let key = |i: u32| {
        let p = m.positions[i as usize];
        (p.x.to_bits(), p.y.to_bits(), p.z.to_bits())
    };
    order.sort_by_key(|&i| (key(i), i));
    let mut canon = vec![0u32; nv];
    let mut next = 0u32;
    for (k, &i) in order.iter().enumerate() {
        if k > 0 && key(order[k - 1]) != key(i) {
            next += 1;
        }
        canon[i as usize] = next;
    }
    let groups = if nv == 0 { 0 } else { next as usize + 1 };
    // Faces around each welded vertex (CSR, in triangle order).
    let mut start = vec![0usize; groups + 1];
    for t in &m.triangles {
        for &v in t {
            start[canon[v as usize] as usize + 1] += 1;
        }
    }
    for g in 0..groups {
        start[g + 1] += start[g];
    }
    let mut fill = start.clone();
    let mut around = vec![0u32; start[groups]];
    for (f, t) in m.triangles.iter().enumerate() {
        for &v in t {
            let g = canon[v as usize] as usize;
            around[fill[g]] = f as u32;
            fill[g] += 1;
        }
    }
    m.triangles
        .iter()
        .enumerate()
        .map(|(f, t)| {
            let mut out = [V3::zeros(); 3];
            for k in 0..3 {
                let g = canon[t[k] as usize] as usize;
                let mut s = V3::zeros();
                for &h in &around[start[g]..start[g + 1]] {
                    if unit[h as usize].dot(&unit[f]) >= crease {
                        s += face[h as usize];
                    }
                }
                out[k] = rot * s.try_normalize(0.0).unwrap_or(unit[f]);
            }
            out
        })
        .collect()
}

/// Everything a render needs, set up.
pub(super) struct Renderer<'o> {
    camera: Camera,
    options: &'o RenderOptions,
    ss: usize,
    sw: usize,
    sh: usize,
    focal_s: f64,
    basis: (V3, V3, V3),
    near: f64,
    opaque: Vec<Tri>,
    clear: Vec<Tri>,
    shadow: Option<ShadowMap>,
    luts: Luts,
    light: V3,
    fill: V3,
    grid: f64,
    fog_center: [f64; 2],
    fog: (f64, f64),
    background: [[f32; 3]; 2],
}

impl<'o> Renderer<'o> {
    pub(super) fn new(drawables: &[Drawable], camera: &Camera, options: &'o RenderOptions) -> Renderer<'o> {
        let ss = options.supersample as usize;
        let (sw, sh) = (camera.width as usize * ss, camera.height as usize * ss);
        let focal_s = camera.focal() * ss as f64;
        let basis = camera.basis();
        let light = options.light.direction.normalize();
        let fill = V3::new(-light.x, -light.y, 0.5 * light.z.abs() + 0.2).normalize();
        // World triangles.
        let mut world: Vec<WorldTri> = vec![];
        let mut all = Aabb::EMPTY;
        for d in drawables {
            let normals = corner_normals(d, options.shading);
            let placed: Vec<P3> = d.mesh.positions.iter().map(|p| d.pose * p).collect();
            for (f, t) in d.mesh.triangles.iter().enumerate() {
                let c = match d.paint {
                    Paint::Uniform(c) => c,
                    Paint::PerTriangle(c) => {
                        if d.mesh.colors.len() == d.mesh.triangles.len() {
                            d.mesh.colors[f]
                        } else {
                            c
                        }
                    }
                };
                let p = [placed[t[0] as usize], placed[t[1] as usize], placed[t[2] as usize]];
                if (p[1] - p[0]).cross(&(p[2] - p[0])).norm_squared() == 0.0 {
                    continue;
                }
                for q in &p {
                    all.grow(q);
                }
                world.push(WorldTri {
                    p,
                    n: normals[f],
                    albedo: lin3([c[0], c[1], c[2]]),
                    alpha: c[3].clamp(0.0, 1.0),
                    grid: d.grid,
                });
            }
        }
        let framed = super::framing_box(drawables);
        let framed = if framed.is_empty() { all } else { framed };
        let extent = if framed.is_empty() { 1.0 } else { framed.diagonal().max(1e-6) };
        let center = if framed.is_empty() { [0.0; 3] } else { framed.center() };
        // Automatic grid: a power of ten from the viewing distance (the same
        // camera gives the same grid whatever is in view).
        let d_view = (camera.eye - camera.target).norm().max(1e-9);
        let grid = if options.grid > 0.0 { options.grid } else { 10f64.powf(floor((d_view / 12.0).log10())) };
        // Shadow casters: the opaque triangles.
        let shadow = (options.shadow_map > 0 && !world.is_empty()).then(|| {
            let casters: Vec<WorldTri> = world.iter().filter(|t| t.alpha >= 0.999).cloned().collect();
            let mut region = framed.inflated(0.25 * extent);
            region.min[2] = region.min[2].min(all.min[2]);
            ShadowMap::build(
                &casters,
                &region,
                light,
                options.shadow_map as usize,
                options.shadow_softness as f64,
            )
        });
        // The ground plane, drawn last.
        let ground_z = match options.ground {
            Ground::None => None,
            Ground::At(z) => Some(z),
            Ground::Auto => Some(if all.is_empty() { 0.0 } else { all.min[2] - 1e-4 * extent }),
        };
        let d_eye = (camera.eye - camera.target).norm();
        let near = (1e-3 * d_eye).max(1e-5);
        let mut r = Renderer {
            camera: *camera,
            options,
            ss,
            sw,
            sh,
            focal_s,
            basis,
            near,
            opaque: vec![],
            clear: vec![],
            shadow,
            luts: Luts::new(),
            light,
            fill,
            grid,
            fog_center: [center[0], center[1]],
            fog: (0.75 * extent, 3.0 * extent + 2.0 * d_eye),
            background: [lin3(options.background[0]), lin3(options.background[1])],
        };
        let (mut opaque, mut clear): (Vec<Keyed>, Vec<Keyed>) = (vec![], vec![]);
        for t in &world {
            r.project(t, &mut |zmin, zc, tri| {
                if tri.alpha >= 0.999 {
                    opaque.push((zmin, tri));
                } else {
                    clear.push((zc, tri));
                }
            });
        }
        // Opaque near to far (fewer shaded samples), transparent far to near;
        // stable sorts keep the input order for ties.
        opaque.sort_by(|a, b| a.0.total_cmp(&b.0));
        clear.sort_by(|a, b| b.0.total_cmp(&a.0));
        r.opaque = opaque.into_iter().map(|x| x.1).collect();
        r.clear = clear.into_iter().map(|x| x.1).collect();
        if let Some(z) = ground_z {
            let h = 40.0 * extent + 4.0 * d_eye;
            let (cx, cy) = (center[0], center[1]);
            let q = [
                P3::new(cx - h, cy - h, z),
                P3::new(cx + h, cy - h, z),
                P3::new(cx + h, cy + h, z),
                P3::new(cx - h, cy + h, z),
            ];
            let albedo = lin3(options.ground_color);
            for t in [[0, 1, 2], [0, 2, 3]] {
                let wt = WorldTri {
                    p: [q[t[0]], q[t[1]], q[t[2]]],
                    n: [V3::z(); 3],
                    albedo,
                    alpha: 1.0,
                    grid: true,
                };
                let mut out = vec![];
                r.project(&wt, &mut |_, _, tri| out.push(tri));
                r.opaque.extend(out);
            }
        }
        r
    }

    /// Clips a world triangle at the near plane, projects it and hands the
    /// pieces (with their nearest and centroid depths) to `out`.
    fn project(&self, t: &WorldTri, out: &mut dyn FnMut(f64, f64, Tri)) {
        let (r, u, f) = self.basis;
        let eye = self.camera.eye;
        let mut g = (t.p[1] - t.p[0]).cross(&(t.p[2] - t.p[0])).normalize();
        let back = g.dot(&(eye - t.p[0])) < 0.0;
        let sign = if back { -1.0 } else { 1.0 };
        if back {
            g = -g;
        }
        // Camera-space depth of the corners; clip the polygon at z >= near.
        let z = |p: &P3| (p - eye).dot(&f);
        let verts: [(P3, V3); 3] =
            [(t.p[0], t.n[0] * sign), (t.p[1], t.n[1] * sign), (t.p[2], t.n[2] * sign)];
        let mut poly: Vec<(P3, V3)> = Vec::with_capacity(4);
        for k in 0..3 {
            let (a, b) = (verts[k], verts[(k + 1) % 3]);
            let (za, zb) = (z(&a.0) - self.near, z(&b.0) - self.near);
            if za >= 0.0 {
                poly.push(a);
            }
            if (za >= 0.0) != (zb >= 0.0) {
                let s = za / (za - zb);
                poly.push((a.0 + (b.0 - a.0) * s, a.1 + (b.1 - a.1) * s));
            }
        }
        if poly.len() < 3 {
            return;
        }
        let proj = |p: &P3| {
            let d = p - eye;
            let zz = d.dot(&f);
            let k = self.focal_s / zz;
            ([0.5 * self.sw as f64 + k * d.dot(&r), 0.5 * self.sh as f64 - k * d.dot(&u)], 1.0 / zz, zz)
        };
        let pr: Vec<_> = poly.iter().map(|v| proj(&v.0)).collect();
        for k in 1..poly.len() - 1 {
            let idx = [0, k, k + 1];
            let s = [pr[idx[0]].0, pr[idx[1]].0, pr[idx[2]].0];
            let ymin = s.iter().map(|v| v[1]).fold(f64::INFINITY, f64::min);
            let ymax = s.iter().map(|v| v[1]).fold(f64::NEG_INFINITY, f64::max);
            let xmin = s.iter().map(|v| v[0]).fold(f64::INFINITY, f64::min);
            let xmax = s.iter().map(|v| v[0]).fold(f64::NEG_INFINITY, f64::max);
            if ymax < 0.0 || xmax < 0.0 || ymin > self.sh as f64 || xmin > self.sw as f64 {
                continue;
            }
            let y0 = ceil(ymin - 0.5).max(0.0) as usize;
            let y1 = (floor(ymax - 0.5) + 1.0).clamp(0.0, self.sh as f64) as usize;
            if y1 <= y0 {
                continue;
            }
            let area = (s[1][0] - s[0][0]) * (s[2][1] - s[0][1]) - (s[1][1] - s[0][1]) * (s[2][0] - s[0][0]);
            if area.is_nan() || area.abs() <= 1e-12 {
                continue;
            }
            let inv = 1.0 / area;
            // b_i = ((s_k - s_j) x (p - s_j)) / area for the edge (j, k) opposite i.
            let edge = |j: usize, k: usize| {
                let (a, b) = (s[j], s[k]);
                let cx = -(b[1] - a[1]) * inv;
                let cy = (b[0] - a[0]) * inv;
                [-(cx * a[0] + cy * a[1]), cx, cy]
            };
            let e = [edge(1, 2), edge(2, 0), edge(0, 1)];
            let zs = [pr[idx[0]].2, pr[idx[1]].2, pr[idx[2]].2];
            let iz = [pr[idx[0]].1, pr[idx[1]].1, pr[idx[2]].1];
            let tri = Tri {
                s,
                iz,
                p: [poly[idx[0]].0, poly[idx[1]].0, poly[idx[2]].0],
                n: [poly[idx[0]].1, poly[idx[1]].1, poly[idx[2]].1],
                geo: g,
                back,
                albedo: t.albedo,
                alpha: t.alpha,
                grid: t.grid,
                rows: (y0, y1),
                e,
                izp: [0, 1, 2].map(|j| e[0][j] * iz[0] + e[1][j] * iz[1] + e[2][j] * iz[2]),
            };
            out(zs[0].min(zs[1]).min(zs[2]), (zs[0] + zs[1] + zs[2]) / 3.0, tri);
        }
    }

    /// Background colour (linear) of sample row `y`.
    fn background_row(&self, y: usize) -> [f32; 3] {
        let t = (y as f32 + 0.5) / self.sh as f32;
        let [a, b] = self.background;
        [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t]
    }

    /// Linear colour of a surface sample of `t` at world point `p`, shading
    /// normal `n`, depth `z` (m), in sample row `y`.
    fn shade(&self, t: &Tri, p: &P3, n: V3, z: f64, y: usize) -> [f32; 3] {
        let l = &self.options.light;
        let n = n.try_normalize(1e-12).unwrap_or(t.geo);
        let view = (self.camera.eye - p).normalize();
        let mut albedo = t.albedo;
        if t.back {
            albedo = [albedo[0] * 0.7, albedo[1] * 0.7, albedo[2] * 0.7];
        }
        if t.grid && t.geo.z.abs() > 0.7 {
            let k = self.grid_darkening(p, z);
            albedo = [albedo[0] * k, albedo[1] * k, albedo[2] * k];
        }
        let ndl = n.dot(&self.light) as f32;
        let lit = if ndl > 0.0 { self.shadow.as_ref().map_or(1.0, |s| s.lit(p, &t.geo)) } else { 0.0 };
        // The shadow terminator: a smooth normal can face the light on a
        // face that does not; fade the key light out with the face itself
        // so that coarse meshes show no lit/shadowed facets there.
        let gl = t.geo.dot(&self.light) as f32;
        let ramp = (gl / 0.35).clamp(0.0, 1.0);
        let lit = lit * ramp * ramp * (3.0 - 2.0 * ramp);
        let diffuse = l.intensity * ndl.max(0.0) * lit;
        let fill = l.fill * (n.dot(&self.fill) as f32).max(0.0);
        let ambient = l.ambient * (0.75 + 0.25 * n.z as f32);
        let spec = if lit > 0.0 && l.specular > 0.0 {
            let ndh = n.dot(&(self.light + view).normalize()) as f32;
            // ndh^shininess is negligible below 0.8 for the usual exponents.
            if ndh > 0.8 || l.shininess < 20.0 {
                l.specular * ndh.max(0.0).powf(l.shininess) * lit
            } else {
                0.0
            }
        } else {
            0.0
        };
        let k = diffuse + fill + ambient;
        let mut c = [albedo[0] * k + spec, albedo[1] * k + spec, albedo[2] * k + spec];
        if self.options.fog {
            let dx = p.x - self.fog_center[0];
            let dy = p.y - self.fog_center[1];
            let d = (dx * dx + dy * dy).sqrt();
            let (a, b) = self.fog;
            let s = ((d - a) / (b - a)).clamp(0.0, 1.0);
            let f = (s * s * (3.0 - 2.0 * s)) as f32;
            let bg = self.background_row(y);
            for j in 0..3 {
                c[j] += (bg[j] - c[j]) * f;
            }
        }
        c
    }

    /// Albedo factor of the grid lines at `p` seen at depth `z` (m): the
    /// lines' coverage of a pixel footprint (analytic anti-aliasing), faded
    /// out where they get denser than a few pixels.
    fn grid_darkening(&self, p: &P3, z: f64) -> f32 {
        let footprint = z * self.ss as f64 / self.focal_s;
        let mut k = 1.0f32;
        for (spacing, strength, width) in [(self.grid, 0.14f32, 0.012), (10.0 * self.grid, 0.20, 0.0025)] {
            // Full strength down to 20 px between lines, gone at 10 px.
            let fade = (2.0 - 20.0 * footprint / spacing).clamp(0.0, 1.0) as f32;
            if fade <= 0.0 {
                continue;
            }
            let hw = width * spacing;
            let mut cover = 0.0f64;
            for c in [p.x, p.y] {
                let d = (c / spacing - round(c / spacing)).abs() * spacing;
                // Fraction of a footprint-wide box around d inside the line [-hw, hw].
                let a = (hw.min(d + 0.5 * footprint) - (-hw).max(d - 0.5 * footprint)).max(0.0) / footprint;
                cover = cover.max(a.min(1.0));
            }
            k = k.min(1.0 - strength * fade * cover as f32);
        }
        k
    }

    /// Perspective-correct surface point at sample-space (px, py) of `t`:
    /// world position, interpolated normal, depth (m).
    #[inline]
    fn surface(&self, t: &Tri, px: f64, py: f64) -> (P3, V3, f64) {
        let b = t.bary(px, py);
        let iz = b[0] * t.iz[0] + b[1] * t.iz[1] + b[2] * t.iz[2];
        let z = 1.0 / iz;
        let q = [b[0] * t.iz[0] * z, b[1] * t.iz[1] * z, b[2] * t.iz[2] * z];
        let p = P3::from(t.p[0].coords * q[0] + t.p[1].coords * q[1] + t.p[2].coords * q[2]);
        let n = t.n[0] * q[0] + t.n[1] * q[1] + t.n[2] * q[2];
        (p, n, z)
    }

    /// Calls `f(x, y, 1/depth)` for every sample of rows [ya, yb) inside `t`.
    #[inline]
    fn scan(&self, t: &Tri, ya: usize, yb: usize, mut f: impl FnMut(usize, usize, f64)) {
        let s = &t.s;
        let xmin = s.iter().map(|v| v[0]).fold(f64::INFINITY, f64::min).max(0.0);
        let xmax = s.iter().map(|v| v[0]).fold(f64::NEG_INFINITY, f64::max).min(self.sw as f64);
        for y in ya..yb {
            let py = y as f64 + 0.5;
            // The span of this row inside all three edges.
            let (mut lo, mut hi) = (xmin, xmax);
            for e in &t.e {
                let base = e[0] + e[2] * py;
                if e[1] > 0.0 {
                    lo = lo.max(-base / e[1]);
                } else if e[1] < 0.0 {
                    hi = hi.min(-base / e[1]);
                } else if base < 0.0 {
                    hi = f64::NEG_INFINITY;
                }
            }
            if hi.is_nan() || lo.is_nan() || hi < lo {
                continue;
            }
            let xa = ceil(lo - 0.5).max(0.0) as usize;
            let xb = ((floor(hi - 0.5) + 1.0).min(self.sw as f64)).max(0.0) as usize;
            // 1/depth is linear in the image plane.
            let (a, b) = (t.izp[0] + t.izp[2] * py, t.izp[1]);
            for x in xa..xb {
                f(x, y, a + b * (x as f64 + 0.5));
            }
        }
    }

    /// Renders pixel rows [py0, py0 + rows) into `out` (RGB8).
    fn band(&self, py0: usize, out: &mut [u8], bo: &[u32], bc: &[u32]) {
        let (ss, sw) = (self.ss, self.sw);
        let w = self.camera.width as usize;
        let rows_px = out.len() / (3 * w);
        let y0 = py0 * ss;
        let rows = rows_px * ss;
        let n = rows * sw;
        // Opaque coverage: nearest triangle per sample.
        let mut depth = vec![0f32; n];
        let mut ids = vec![u32::MAX; n];
        for &ti in bo {
            let t = &self.opaque[ti as usize];
            let (ya, yb) = (t.rows.0.max(y0), t.rows.1.min(y0 + rows));
            self.scan(t, ya, yb, |x, y, iz| {
                let i = (y - y0) * sw + x;
                let izf = iz as f32;
                if izf > depth[i] {
                    depth[i] = izf;
                    ids[i] = ti;
                }
            });
        }
        // Shade once per pixel and triangle, at the centre of its samples.
        let mut color = vec![[0f32; 3]; n];
        let mut groups: Vec<(u32, u32, f64, f64)> = Vec::with_capacity(ss * ss);
        for py in 0..rows_px {
            let bg = self.background_row(y0 + py * ss + ss / 2);
            for px in 0..w {
                // Most pixels see one triangle (or none): shade once at the centre.
                let first = ids[py * ss * sw + px * ss];
                let uniform = (0..ss).all(|sy| {
                    let row = (py * ss + sy) * sw + px * ss;
                    ids[row..row + ss].iter().all(|&i| i == first)
                });
                if uniform {
                    let c = if first == u32::MAX {
                        bg
                    } else {
                        let t = &self.opaque[first as usize];
                        let (cx, cy) =
                            ((px * ss) as f64 + 0.5 * ss as f64, (y0 + py * ss) as f64 + 0.5 * ss as f64);
                        let (p, nrm, z) = self.surface(t, cx, cy);
                        self.shade(t, &p, nrm, z, (cy as usize).min(self.sh - 1))
                    };
                    for sy in 0..ss {
                        let row = (py * ss + sy) * sw + px * ss;
                        color[row..row + ss].fill(c);
                    }
                    continue;
                }
                groups.clear();
                for sy in 0..ss {
                    for sx in 0..ss {
                        let (x, y) = (px * ss + sx, py * ss + sy);
                        let id = ids[y * sw + x];
                        let (fx, fy) = (x as f64 + 0.5, (y + y0) as f64 + 0.5);
                        match groups.iter_mut().find(|g| g.0 == id) {
                            Some(g) => {
                                g.1 += 1;
                                g.2 += fx;
                                g.3 += fy;
                            }
                            None => groups.push((id, 1, fx, fy)),
                        }
                    }
                }
                for g in &groups {
                    let c = if g.0 == u32::MAX {
                        bg
                    } else {
                        let t = &self.opaque[g.0 as usize];
                        let (cx, cy) = (g.2 / g.1 as f64, g.3 / g.1 as f64);
                        let (p, nrm, z) = self.surface(t, cx, cy);
                        self.shade(t, &p, nrm, z, (cy as usize).min(self.sh - 1))
                    };
                    for sy in 0..ss {
                        for sx in 0..ss {
                            let i = (py * ss + sy) * sw + px * ss + sx;
                            if ids[i] == g.0 {
                                color[i] = c;
                            }
                        }
                    }
                }
            }
        }
        // Transparent triangles, far to near, blended per sample (no depth writes).
        for &ti in bc {
            let t = &self.clear[ti as usize];
            let (ya, yb) = (t.rows.0.max(y0), t.rows.1.min(y0 + rows));
            let a = t.alpha;
            self.scan(t, ya, yb, |x, y, iz| {
                let i = (y - y0) * sw + x;
                if (iz as f32) <= depth[i] {
                    return;
                }
                let (p, nrm, z) = self.surface(t, x as f64 + 0.5, y as f64 + 0.5);
                let c = self.shade(t, &p, nrm, z, y);
                let u = &mut color[i];
                for j in 0..3 {
                    u[j] = c[j] * a + u[j] * (1.0 - a);
                }
            });
        }
        // Resolve: the mean of each pixel's samples, in linear light.
        let norm = 1.0 / (ss * ss) as f32;
        for py in 0..rows_px {
            for px in 0..w {
                let mut acc = [0f32; 3];
                for sy in 0..ss {
                    let row = (py * ss + sy) * sw + px * ss;
                    for c in &color[row..row + ss] {
                        acc[0] += c[0];
                        acc[1] += c[1];
                        acc[2] += c[2];
                    }
                }
                let o = 3 * (py * w + px);
                for j in 0..3 {
                    out[o + j] = self.luts.encode(acc[j] * norm);
                }
            }
        }
    }

    pub(super) fn run(&self) -> Image {
        let (w, h, ss) = (self.camera.width as usize, self.camera.height as usize, self.ss);
        let band_s = BAND * ss;
        let bands = h.div_ceil(BAND);
        let bin = |list: &[Tri]| {
            let mut bins: Vec<Vec<u32>> = vec![vec![]; bands];
            for (i, t) in list.iter().enumerate() {
                for b in t.rows.0 / band_s..t.rows.1.div_ceil(band_s).min(bands) {
                    bins[b].push(i as u32);
                }
            }
            bins
        };
        let (bo, bc) = (bin(&self.opaque), bin(&self.clear));
        let mut rgb = vec![0u8; w * h * 3];
        rgb.par_chunks_mut(BAND * w * 3)
            .enumerate()
            .for_each(|(b, out)| self.band(b * BAND, out, &bo[b], &bc[b]));
        Image { width: self.camera.width, height: self.camera.height, rgb }
    }
}

/// floor() without a libm call (x86-64 baseline has no rounding instruction).
#[inline]
fn floor(x: f64) -> f64 {
    if x.is_nan() || x.abs() >= 4.0e15 {
        return x;
    }
    let i = x as i64 as f64;
    if i > x {
        i - 1.0
    } else {
        i
    }
}

/// ceil() without a libm call.
#[inline]
fn ceil(x: f64) -> f64 {
    -floor(-x)
}

/// round() to nearest (halves away from zero are not needed here).
#[inline]
fn round(x: f64) -> f64 {
    floor(x + 0.5)
}
