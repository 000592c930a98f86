//! The real meshes of tests/data, through loading, cleaning and analysis.

use shatter::{config::Config, mesh, scene};

use crate::common::data;

fn prepared(file: &str) -> (scene::Scene, mesh::Prepared) {
    let cfg = Config::builtin();
    let s = scene::load(&data(file), &cfg).unwrap();
    let l = &s.links[0];
    let p = mesh::prepare(&l.name, &l.mesh, &cfg.mesh).unwrap();
    (s, p)
}

#[test]
fn cow_is_closed_with_81_self_intersecting_pairs() {
    let (s, p) = prepared("cow.obj");
    assert_eq!(s.links.len(), 1);
    assert_eq!(s.links[0].name, "cow");
    let r = &p.report;
    assert_eq!((r.vertices, r.triangles), (2903, 5804));
    assert!(r.closed);
    assert_eq!(r.components, 1);
    assert_eq!(r.self_intersecting_pairs, 81);
    assert!(r.volume > 0.0, "outward");
}

#[test]
fn spot_is_clean() {
    let (_, p) = prepared("spot.obj");
    let r = &p.report;
    assert!(r.closed);
    assert_eq!((r.components, r.boundary_loops), (1, 0));
    assert_eq!((r.non_manifold_edges, r.non_manifold_vertices), (0, 0));
    assert_eq!(r.self_intersecting_pairs, 0);
    assert_eq!(p.cleaning.flipped_triangles, 0);
}

#[test]
fn bunny_has_holes_and_unreferenced_vertices() {
    let (_, p) = prepared("stanford-bunny.obj");
    assert_eq!(p.cleaning.input_vertices, 35947);
    assert_eq!(p.cleaning.unreferenced_vertices, 1113);
    assert_eq!(p.report.vertices, 35947 - 1113);
    assert_eq!(p.report.boundary_edges, 223);
    assert!(p.report.boundary_loops >= 1);
    assert!(!p.report.closed);
}

#[test]
fn inverted_cow_is_turned_outward() {
    let cfg = Config::builtin();
    let s = scene::load(&data("spot.obj"), &cfg).unwrap();
    let mut m = s.links[0].mesh.clone();
    m.flip();
    let p = mesh::prepare("flipped", &m, &cfg.mesh).unwrap();
    assert_eq!(p.cleaning.inverted_components, 1);
    assert_eq!(p.cleaning.flipped_triangles, m.triangles.len());
    assert!(p.report.volume > 0.0);
}

#[test]
fn subdivision_bounds_edges_and_keeps_the_surface() {
    let cfg = Config::builtin();
    let s = scene::load(&data("spot.obj"), &cfg).unwrap();
    let mut opts = cfg.mesh.clone();
    let before = mesh::prepare("spot", &s.links[0].mesh, &opts).unwrap();
    opts.max_edge_length = Some(0.03);
    let after = mesh::prepare("spot", &s.links[0].mesh, &opts).unwrap();
    assert!(after.report.longest_edge <= 0.03);
    assert!(after.report.triangles > before.report.triangles);
    assert!(after.report.closed);
    assert_eq!(after.report.self_intersecting_pairs, 0);
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs();
    assert!(rel(after.report.volume, before.report.volume) < 1e-12);
    assert!(rel(after.report.area, before.report.area) < 1e-12);
}

#[test]
fn cleaning_is_deterministic() {
    let cfg = Config::builtin();
    let s = scene::load(&data("cow.obj"), &cfg).unwrap();
    let a = mesh::prepare("cow", &s.links[0].mesh, &cfg.mesh).unwrap();
    let b = mesh::prepare("cow", &s.links[0].mesh, &cfg.mesh).unwrap();
    assert_eq!(a.mesh, b.mesh);
}
