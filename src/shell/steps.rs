//! Initial step sizes (paper, section 3.2.4): per vertex, a segment of length
//! 2 epsilon along the inverted normal is cast against the surface; half the
//! distance to the first hit is the most that vertex may extrude, so that the
//! surface part it would run into keeps room to extrude as far.

use crate::{
    geom::{Aabb, Bvh, P3, V3},
    mesh::TriMesh,
};

/// Barycentric slack of the ray test: a ray through an edge or a vertex of the
/// opposite surface (common on symmetric meshes) must not slip between the
/// triangles there. Counting a near miss only makes a step smaller.
const SLACK: f64 = 1e-9;

/// Distance along the segment `o + s d`, s in (0, len], to the triangle, if it
/// is hit (Moller-Trumbore, f64, slightly tolerant). Used only to size steps,
/// never to decide consistency, so floating point is enough here.
fn ray_triangle(o: &P3, d: &V3, len: f64, t: &[P3; 3]) -> Option<f64> {
    let e1 = t[1] - t[0];
    let e2 = t[2] - t[0];
    let p = d.cross(&e2);
    let det = e1.dot(&p);
    if det.abs() < 1e-300 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - t[0];
    let u = s.dot(&p) * inv;
    if !(-SLACK..=1.0 + SLACK).contains(&u) {
        return None;
    }
    let q = s.cross(&e1);
    let v = d.dot(&q) * inv;
    if v < -SLACK || u + v > 1.0 + SLACK {
        return None;
    }
    let dist = e2.dot(&q) * inv;
    (dist > 0.0 && dist <= len).then_some(dist)
}

/// Faces whose normal deviates from the vertex normal by more than this
/// (cosine) also cast a ray: about 15 degrees.
const FACE_RAY_COS: f64 = 0.966;

/// Per vertex: the distance to the first surface triangle not incident to
/// the vertex, along `-normal` (the paper) and, with `face_rays`, along the
/// inverted normal of every incident face that deviates from the vertex
/// normal by more than 15 degrees; the smallest, or infinity when nothing is
/// hit within `2 * eps[i]`.
///
/// Why the face rays: at a sharp edge the vertex normal points diagonally
/// into the solid, and the distance to the opposite side along it is longer
/// than the local thickness (on the rim of a 2 mm slab, 2.8 mm instead of
/// 2 mm). Half the first hit along every face normal bounds the depth by half
/// the thickness seen from each adjacent face, so two opposite sides always
/// keep room for each other.
pub(crate) fn first_hits(
    mesh: &TriMesh,
    normals: &[V3],
    eps: &[f64],
    bvh: &Bvh,
    incident: &crate::mesh::Incidence,
    face_rays: bool,
) -> Vec<f64> {
    let mut out = Vec::with_capacity(mesh.positions.len());
    let mut dirs: Vec<V3> = Vec::new();
    let mut segs: Vec<V3> = Vec::new();
    for (i, (v, n)) in mesh.positions.iter().zip(normals).enumerate() {
        let len = 2.0 * eps[i];
        if n.norm_squared() == 0.0 || len <= 0.0 {
            out.push(0.0);
            continue;
        }
        let fan = incident.of(i);
        // The vertex ray, then the face rays: all from v, in one traversal.
        dirs.clear();
        dirs.push(-n);
        if face_rays {
            for &t in fan {
                let c = mesh.corners(t as usize);
                let Some(f) = (c[1] - c[0]).cross(&(c[2] - c[0])).try_normalize(0.0) else { continue };
                if f.dot(n) < FACE_RAY_COS {
                    dirs.push(-f);
                }
            }
        }
        let mut best = f64::INFINITY;
        for chunk in dirs.chunks(32) {
            segs.clear();
            segs.extend(chunk.iter().map(|d| (v + d * len) - v));
            bvh.query_segments(v, &segs, |t, mut mask| {
                if fan.contains(&t) {
                    return;
                }
                let c = mesh.corners(t as usize);
                while mask != 0 {
                    let r = mask.trailing_zeros() as usize;
                    mask &= mask - 1;
                    if let Some(h) = ray_triangle(v, &chunk[r], best.min(len), &c) {
                        best = best.min(h);
                    }
                }
            });
        }
        out.push(best);
    }
    out
}

/// Bounding boxes of the surface triangles.
pub(crate) fn triangle_boxes(mesh: &TriMesh) -> Vec<Aabb> {
    (0..mesh.triangles.len()).map(|t| Aabb::from_points(&mesh.corners(t))).collect()
}
