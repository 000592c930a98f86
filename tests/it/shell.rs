//! Thick shells: the guarantee, checked by an independent all-pairs test
//! (sweep-and-prune over x, then its own exact triangle test; adjacency is
//! handled by shrinking triangles that share a vertex towards their centroids,
//! so touching neighbours part and folded ones still overlap). Nothing here
//! uses the shell module's or geom's intersection code.

use robust::{orient3d, Coord3D};
use shatter::{
    config::Config,
    geom::P3,
    mesh::{self, primitives, TriMesh},
    scene,
    shell::{self, Algorithm, Shell, ShellParams},
};

use crate::common::data;

fn o3(a: &P3, b: &P3, c: &P3, d: &P3) -> f64 {
    let k = |p: &P3| Coord3D { x: p.x, y: p.y, z: p.z };
    orient3d(k(a), k(b), k(c), k(d))
}

/// Closed segment-triangle test, non-coplanar part exact; coplanar pairs are
/// decided by the shrunken-triangle overlap below (rare here).
fn seg_tri(a: &P3, b: &P3, t: &[P3; 3]) -> bool {
    let (da, db) = (o3(&t[0], &t[1], &t[2], a), o3(&t[0], &t[1], &t[2], b));
    if (da > 0.0 && db > 0.0) || (da < 0.0 && db < 0.0) {
        return false;
    }
    if da == 0.0 && db == 0.0 {
        return coplanar_overlap(a, b, t);
    }
    let s = [o3(a, b, &t[0], &t[1]), o3(a, b, &t[1], &t[2]), o3(a, b, &t[2], &t[0])];
    s.iter().all(|&x| x >= 0.0) || s.iter().all(|&x| x <= 0.0)
}

/// Coplanar segment vs triangle, by sampling the segment densely and using
/// barycentric coordinates (an independent, approximate check).
fn coplanar_overlap(a: &P3, b: &P3, t: &[P3; 3]) -> bool {
    let n = (t[1] - t[0]).cross(&(t[2] - t[0]));
    (0..=64).any(|i| {
        let p = a + (b - a) * (i as f64 / 64.0);
        let w0 = (t[1] - p).cross(&(t[2] - p)).dot(&n);
        let w1 = (t[2] - p).cross(&(t[0] - p)).dot(&n);
        let w2 = (t[0] - p).cross(&(t[1] - p)).dot(&n);
        w0 >= 0.0 && w1 >= 0.0 && w2 >= 0.0
    })
}

fn tri_tri(t1: &[P3; 3], t2: &[P3; 3]) -> bool {
    (0..3).any(|k| seg_tri(&t1[k], &t1[(k + 1) % 3], t2) || seg_tri(&t2[k], &t2[(k + 1) % 3], t1))
}

fn shrink(t: &[P3; 3], f: f64) -> [P3; 3] {
    let c = (t[0].coords + t[1].coords + t[2].coords) / 3.0;
    t.map(|p| P3::from(c + (p.coords - c) * (1.0 - f)))
}

struct Tri {
    p: [P3; 3],
    ids: [u32; 3],
    inner: bool,
    element: usize,
}

/// All intersecting pairs among S-S' and S'-S' triangles (S-S is the input).
/// Returns (element a, element b) for each.
fn shell_intersections(s: &Shell) -> Vec<(usize, usize)> {
    let n = s.outer.positions.len() as u32;
    let mut tris: Vec<Tri> = Vec::new();
    for (e, t) in s.outer.triangles.iter().enumerate() {
        tris.push(Tri { p: t.map(|v| s.outer.positions[v as usize]), ids: *t, inner: false, element: e });
        tris.push(Tri {
            p: t.map(|v| s.inner[v as usize]),
            ids: t.map(|v| if s.depth[v as usize] == 0.0 { v } else { n + v }),
            inner: true,
            element: e,
        });
    }
    let lo = |t: &Tri| t.p.iter().map(|p| p.x).fold(f64::INFINITY, f64::min);
    let hi = |t: &Tri| t.p.iter().map(|p| p.x).fold(f64::NEG_INFINITY, f64::max);
    let mut order: Vec<usize> = (0..tris.len()).collect();
    order.sort_by(|&a, &b| lo(&tris[a]).total_cmp(&lo(&tris[b])));
    let bbox = |t: &Tri| {
        let mut mn = [f64::INFINITY; 3];
        let mut mx = [f64::NEG_INFINITY; 3];
        for p in &t.p {
            for k in 0..3 {
                mn[k] = mn[k].min(p[k]);
                mx[k] = mx[k].max(p[k]);
            }
        }
        (mn, mx)
    };
    let boxes: Vec<_> = tris.iter().map(bbox).collect();
    let mut out = Vec::new();
    let mut active: Vec<usize> = Vec::new();
    for &i in &order {
        let x0 = lo(&tris[i]);
        active.retain(|&j| hi(&tris[j]) >= x0);
        for &j in &active {
            let (a, b) = (&tris[i], &tris[j]);
            if !a.inner && !b.inner {
                continue;
            }
            let (ba, bb) = (&boxes[i], &boxes[j]);
            if (0..3).any(|k| ba.0[k] > bb.1[k] || bb.0[k] > ba.1[k]) {
                continue;
            }
            let shares = a.ids.iter().any(|x| b.ids.contains(x));
            if a.ids.iter().all(|x| b.ids.contains(x)) {
                continue; // t' is t (depth 0 everywhere)
            }
            let hit =
                if shares { tri_tri(&shrink(&a.p, 1e-6), &shrink(&b.p, 1e-6)) } else { tri_tri(&a.p, &b.p) };
            if hit {
                out.push((a.element.min(b.element), a.element.max(b.element)));
            }
        }
        active.push(i);
    }
    out.sort_unstable();
    out.dedup();
    out
}

fn params(thickness: f64, algorithm: Algorithm) -> ShellParams {
    ShellParams { thickness, algorithm, ..Default::default() }
}

fn clean(m: &TriMesh) -> TriMesh {
    mesh::prepare("test", m, &Config::builtin().mesh).unwrap().mesh
}

fn load(file: &str) -> TriMesh {
    let cfg = Config::builtin();
    let s = scene::load(&data(file), &cfg).unwrap();
    mesh::prepare(file, &s.links[0].mesh, &cfg.mesh).unwrap().mesh
}

#[test]
fn sphere_gets_the_full_thickness_everywhere() {
    let m = primitives::icosphere(4);
    for alg in [Algorithm::Front, Algorithm::Single, Algorithm::Ccd] {
        let s = shell::build(&m, &params(0.3, alg)).unwrap();
        for (i, d) in s.depth.iter().enumerate() {
            assert!((d - 0.3).abs() <= 1e-9, "{alg}: vertex {i} depth {d}");
        }
        assert_eq!(s.stats.degenerate_elements, 0);
        assert_eq!(s.stats.full_depth_fraction, 1.0);
        assert!(shell_intersections(&s).is_empty(), "{alg}");
    }
}

#[test]
fn thin_slab_never_exceeds_half_its_thickness() {
    let t = primitives::Tessellation { max_edge: Some(0.05), ..Default::default() };
    let slab = clean(&primitives::cuboid([1.0, 1.0, 0.002], &t).unwrap());
    for alg in [Algorithm::Front, Algorithm::Single, Algorithm::Ccd] {
        let s = shell::build(&slab, &params(0.005, alg)).unwrap();
        let max = s.depth.iter().copied().fold(0.0, f64::max);
        assert!(max <= 0.001, "{alg}: depth {max} exceeds half the slab");
        assert!(max > 0.0009, "{alg}: the slab should get close to 1 mm, got {max}");
        let hits = shell_intersections(&s);
        assert!(hits.is_empty(), "{alg}: inner surfaces cross: {:?}", &hits[..hits.len().min(5)]);
        assert_eq!(s.stats.zero_depth_vertices, 0);
    }
}

fn torus(big: f64, small: f64, nu: u32, nv: u32) -> TriMesh {
    use std::f64::consts::TAU;
    let mut m = TriMesh::default();
    for i in 0..nu {
        for j in 0..nv {
            let (u, v) = (TAU * i as f64 / nu as f64, TAU * j as f64 / nv as f64);
            let r = big + small * v.cos();
            m.positions.push(P3::new(r * u.cos(), r * u.sin(), small * v.sin()));
        }
    }
    let id = |i: u32, j: u32| (i % nu) * nv + (j % nv);
    for i in 0..nu {
        for j in 0..nv {
            m.triangles.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            m.triangles.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    m
}

#[test]
fn torus_and_open_hemisphere_are_consistent() {
    let t = clean(&torus(1.0, 0.3, 48, 24));
    let s = shell::build(&t, &params(0.1, Algorithm::Front)).unwrap();
    assert!(shell_intersections(&s).is_empty());
    assert!(s.stats.full_depth_fraction > 0.99, "{:?}", s.stats);
    // A torus thicker than its tube: limited, never crossing.
    let s = shell::build(&t, &params(0.5, Algorithm::Front)).unwrap();
    assert!(shell_intersections(&s).is_empty());
    assert!(s.stats.max_depth <= 0.3 + 1e-9, "{}", s.stats.max_depth);

    let mut h = primitives::icosphere(3);
    h.triangles.retain(|t| t.iter().all(|&i| h.positions[i as usize].z >= -1e-9));
    let h = clean(&h);
    assert!(mesh::analyze(&h, false).boundary_edges > 0);
    let s = shell::build(&h, &params(0.2, Algorithm::Front)).unwrap();
    assert!(shell_intersections(&s).is_empty());
    // Boundary vertices extrude like the others.
    assert_eq!(s.stats.full_depth_fraction, 1.0, "{:?}", s.stats);
}

#[test]
fn real_meshes_are_consistent() {
    for (file, eps, algorithm) in [
        ("spot.obj", 0.02, Algorithm::Front),
        ("spot.obj", 0.05, Algorithm::Ccd),
        ("stanford-bunny.obj", 0.01, Algorithm::Front),
    ] {
        let m = load(file);
        let p = ShellParams { thickness: eps, relative: true, algorithm, ..Default::default() };
        let s = shell::build(&m, &p).unwrap();
        let hits = shell_intersections(&s);
        assert!(
            hits.is_empty(),
            "{file}: {} intersecting pairs, e.g. {:?}",
            hits.len(),
            &hits[..hits.len().min(5)]
        );
        assert!(s.stats.mean_depth > 0.8 * s.stats.thickness, "{file}: {:?}", s.stats);
    }
}

#[test]
fn cow_adds_intersections_only_near_its_own() {
    let m = load("cow.obj");
    let p = ShellParams { thickness: 0.02, relative: true, ..Default::default() };
    let s = shell::build(&m, &p).unwrap();
    assert!(s.stats.input_intersecting_elements > 0);
    // The input's own intersecting triangles, found here independently.
    let input = {
        let flat = Shell { inner: m.positions.clone(), depth: vec![0.0; m.positions.len()], ..s.clone() };
        let mut bad: Vec<usize> = Vec::new();
        // Outer-outer pairs: reuse the checker on a shell of zero depth, where
        // S' = S and every S-S' pair is an S-S pair.
        for (a, b) in shell_intersections(&flat) {
            bad.push(a);
            bad.push(b);
        }
        bad.sort_unstable();
        bad.dedup();
        bad
    };
    assert!(!input.is_empty());
    let reach = 2.0 * s.stats.max_depth;
    let dist = |a: usize, b: usize| {
        let (ta, tb) = (m.corners(a), m.corners(b));
        ta.iter().flat_map(|p| tb.iter().map(move |q| (p - q).norm())).fold(f64::INFINITY, f64::min)
    };
    let hits = shell_intersections(&s);
    for (a, b) in &hits {
        let near = input.iter().any(|&t| dist(*a, t) <= reach || dist(*b, t) <= reach);
        assert!(near, "pair ({a}, {b}) is far from every input intersection");
    }
}

#[test]
fn inverted_input_is_reoriented_by_cleaning() {
    let mut m = primitives::icosphere(3);
    m.flip();
    let m = clean(&m);
    let s = shell::build(&m, &params(0.2, Algorithm::Front)).unwrap();
    assert!(s.depth.iter().all(|d| (d - 0.2).abs() < 1e-9));
    // Inner vertices are inside the unit sphere, about 0.2 below it (the
    // angle-weighted normals of an icosphere are radial to within a degree).
    assert!(s.inner.iter().all(|p| (p.coords.norm() - 0.8).abs() < 2e-3));
}

#[test]
fn deterministic_and_robust_to_odd_input() {
    let m = load("spot.obj");
    let p = ShellParams { thickness: 0.02, relative: true, ..Default::default() };
    let (a, b) = (shell::build(&m, &p).unwrap(), shell::build(&m, &p).unwrap());
    assert_eq!(a.inner, b.inner);
    assert_eq!(
        a.depth.iter().map(|d| d.to_bits()).collect::<Vec<_>>(),
        b.depth.iter().map(|d| d.to_bits()).collect::<Vec<_>>()
    );

    // NaN: an error before any work.
    let mut bad = m.clone();
    bad.positions[7].y = f64::NAN;
    let e = shell::build(&bad, &p).unwrap_err().to_string();
    assert!(e.contains("vertex 7") && e.contains("non-finite"), "{e}");

    // One triangle.
    let one = TriMesh {
        positions: vec![P3::new(0., 0., 0.), P3::new(1., 0., 0.), P3::new(0., 1., 0.)],
        triangles: vec![[0, 1, 2]],
        colors: vec![],
    };
    let s = shell::build(&one, &params(0.1, Algorithm::Front)).unwrap();
    assert!(s.depth.iter().all(|&d| d == 0.1));

    // Two disjoint components.
    let mut two = primitives::icosphere(2);
    let mut other = primitives::icosphere(2);
    other.transform(&nalgebra::Isometry3::translation(3.0, 0.0, 0.0));
    two.append(&other, [1.0; 4]);
    let s = shell::build(&two, &params(0.1, Algorithm::Single)).unwrap();
    assert!(shell_intersections(&s).is_empty());
    assert_eq!(s.stats.full_depth_fraction, 1.0);

    // A non-manifold edge: three triangles on one edge. Handled, reported.
    let fin = TriMesh {
        positions: vec![
            P3::new(0., 0., 0.),
            P3::new(0., 0., 1.),
            P3::new(1., 0., 0.5),
            P3::new(-1., 0.2, 0.5),
            P3::new(-0.5, -1., 0.5),
        ],
        triangles: vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]],
        colors: vec![],
    };
    let s = shell::build(&fin, &params(0.05, Algorithm::Front)).unwrap();
    assert_eq!(s.stats.non_manifold_edges, 1);
    assert!(shell_intersections(&s).is_empty());
}

#[test]
fn cli_writes_paired_files_identically_twice() {
    use crate::common::{run, shatter};
    let dir = tempfile::tempdir().unwrap();
    let mut outs = vec![];
    for k in 0..2 {
        let prefix = dir.path().join(format!("run{k}"));
        let mut c = shatter();
        c.args(["shell"])
            .arg(data("spot.obj"))
            .args(["--thickness", "0.02", "--relative", "--json", "--out"])
            .arg(&prefix);
        let (code, out, err) = run(c);
        assert_eq!(code, 0, "{err}");
        let j: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert!(j["stats"]["mean_depth"].as_f64().unwrap() > 0.0);
        let o = std::fs::read(format!("{}_outer.obj", prefix.display())).unwrap();
        let i = std::fs::read(format!("{}_inner.obj", prefix.display())).unwrap();
        let count =
            |b: &[u8], p: &str| String::from_utf8_lossy(b).lines().filter(|l| l.starts_with(p)).count();
        assert_eq!(count(&o, "v "), count(&i, "v "));
        assert_eq!(count(&o, "f "), count(&i, "f "));
        outs.push((o, i));
    }
    assert!(outs[0] == outs[1], "output files differ between runs");
}

#[test]
fn threads_and_broad_phase_do_not_change_the_result() {
    use shatter::shell::BroadPhase;
    let m = load("cow.obj");
    let base = ShellParams { thickness: 0.02, relative: true, ..Default::default() };
    let reference = shell::build(&m, &base).unwrap();
    for (parallel, broad_phase) in
        [(false, BroadPhase::Bvh), (true, BroadPhase::Grid), (false, BroadPhase::Grid)]
    {
        let s = shell::build(&m, &ShellParams { parallel, broad_phase, ..base.clone() }).unwrap();
        let bits = |s: &Shell| {
            s.inner.iter().flat_map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()]).collect::<Vec<_>>()
        };
        assert!(bits(&s) == bits(&reference), "parallel {parallel}, {broad_phase:?} differs");
        assert_eq!(s.stats.collisions, reference.stats.collisions);
    }
}
