//! Local re-meshing before a split (paper 4.2.3, after its reference [10]):
//! the shell elements of the split vertex that the splitting plane cuts
//! through (their two far corners on opposite sides) are split in two by a
//! new vertex on the cut edge, in both layers, together with the element
//! across that edge, so that the crack follows the plane in a straight line
//! instead of zig-zagging along existing edges. Only done when the four new
//! triangles are well shaped (smallest angle at least `remesh_min_angle`)
//! and no new edge is shorter than [`Fracture::min_edge`], so neither
//! slivers nor ever smaller elements enter the spring model (either would
//! shrink the stability limit).
//!
//! Conservation: the new vertex takes its mass from the edge's two ends in
//! the ratio (1 - t) : t of its position a + t (b - a), so the centre of
//! mass and the momentum are kept exactly (to rounding), and its velocity
//! is the same interpolation of theirs. Springs follow the model's rules: a
//! spring's stiffness is proportional to the rest area of its triangles
//! over its rest length squared, so the cut edge's two halves get k / t and
//! k / (1 - t) (exactly equivalent in series), edges of the split triangles
//! are scaled by their remaining area, and the new edges get the stiffness
//! per area of their neighbours.

use super::{split::area, Fracture, NONE};
use crate::mesh::regularize::min_angle;
use crate::{
    geom::{P3, V3},
    springs::{Simulator, SpringKind},
};

fn lerp(a: P3, b: P3, t: f64) -> P3 {
    a + (b - a) * t
}

/// `tri` rotated so that `v` comes first.
fn rotate_to(tri: [u32; 3], v: u32) -> Option<[u32; 3]> {
    let i = tri.iter().position(|&x| x == v)?;
    Some([tri[i], tri[(i + 1) % 3], tri[(i + 2) % 3]])
}

/// The spring of `kind` between points p and q, if any.
fn spring_between(fr: &Fracture, sim: &Simulator, p: u32, q: u32, kind: SpringKind) -> Option<u32> {
    fr.point_springs[p as usize].iter().copied().find(|&s| {
        let (a, b) = (sim.model.a[s as usize], sim.model.b[s as usize]);
        sim.model.kind[s as usize] == kind && ((a == p && b == q) || (a == q && b == p))
    })
}

/// Sum of the rest areas of the triangles on edge (p, q) of S (outer) or
/// of their partners on S' (inner).
fn edge_area(fr: &Fracture, sim: &Simulator, p: u32, q: u32, inner: bool) -> f64 {
    fr.vert_tris[p as usize]
        .iter()
        .map(|&t| sim.model.triangles[t as usize])
        .filter(|tri| tri.contains(&q))
        .map(|tri| {
            if inner {
                area(tri.map(|v| fr.inner_rest[v as usize]))
            } else {
                area(tri.map(|v| sim.model.rest[v as usize]))
            }
        })
        .sum()
}

/// Cuts the elements of `v`'s fan that the plane through `v` with normal
/// `n` crosses; returns the number of new vertices.
pub(crate) fn cut_fan(fr: &mut Fracture, sim: &mut Simulator, v: u32, n: V3) -> usize {
    let limit = fr.params.remesh_min_angle;
    let mut cuts = 0;
    let fan: Vec<u32> = fr.vert_tris[v as usize].clone();
    for t in fan {
        let Some([_, a, b]) = rotate_to(sim.model.triangles[t as usize], v) else { continue };
        let x = &sim.state.x;
        let (sa, sb) = ((x[a as usize] - x[v as usize]).dot(&n), (x[b as usize] - x[v as usize]).dot(&n));
        if sa * sb >= 0.0 {
            continue;
        }
        let tt = sa / (sa - sb);
        // Near an end the crack can run through that end: no short edge.
        if !(0.2..=0.8).contains(&tt) {
            continue;
        }
        // The element across (a, b), wound b -> a.
        let across: Vec<u32> = fr.vert_tris[a as usize]
            .iter()
            .copied()
            .filter(|&u| u != t && sim.model.triangles[u as usize].contains(&b))
            .collect();
        if across.len() > 1 {
            continue;
        }
        let nb = across.first().copied();
        let c = match nb {
            Some(u) => match rotate_to(sim.model.triangles[u as usize], b) {
                Some([_, a2, c]) if a2 == a => Some(c),
                _ => continue,
            },
            None => None,
        };
        let r = &sim.model.rest;
        let rm = lerp(r[a as usize], r[b as usize], tt);
        let (rv, ra, rb) = (r[v as usize], r[a as usize], r[b as usize]);
        let short = fr.min_edge;
        let long_enough = |p: P3| (p - rm).norm() >= short;
        let mut ok = min_angle([rv, ra, rm]) >= limit
            && min_angle([rv, rm, rb]) >= limit
            && long_enough(ra)
            && long_enough(rb)
            && long_enough(rv);
        if let Some(c) = c {
            let rc = r[c as usize];
            ok &= min_angle([rb, rm, rc]) >= limit && min_angle([rm, ra, rc]) >= limit && long_enough(rc);
        }
        if !ok {
            continue;
        }
        insert_on_edge(fr, sim, v, t, a, b, nb.zip(c), tt);
        cuts += 1;
    }
    fr.stats.remeshed += cuts;
    cuts
}

/// Stiffness per area times length squared of the spring of `kind` on edge
/// (p, q): k L0^2 / A (N/m * m^2 / m^2), the material factor E h / 2.
fn stiffness_factor(fr: &Fracture, sim: &Simulator, p: u32, q: u32, inner: bool) -> Option<f64> {
    let (pp, qq, kind) = if inner {
        (fr.partner[p as usize], fr.partner[q as usize], SpringKind::Inner)
    } else {
        (p, q, SpringKind::Outer)
    };
    if pp == NONE || qq == NONE {
        return None;
    }
    let s = spring_between(fr, sim, pp, qq, kind)? as usize;
    let a = edge_area(fr, sim, p, q, inner);
    (a > 0.0).then(|| sim.model.k[s] * sim.model.rest_length[s].powi(2) / a)
}

/// Splits edge (a, b) at a + t (b - a): triangle `t` = (v, a, b) and the
/// triangle across, (b, a, c), each in two; both layers.
#[allow(clippy::too_many_arguments)]
fn insert_on_edge(
    fr: &mut Fracture,
    sim: &mut Simulator,
    v: u32,
    t: u32,
    a: u32,
    b: u32,
    across: Option<(u32, u32)>,
    tt: f64,
) {
    let two = fr.two_layers();
    let c = across.map(|x| x.1);
    // Stiffness factors of the neighbours, before anything changes.
    let f_vm = [false, true].map(|inner| {
        mean_of([stiffness_factor(fr, sim, v, a, inner), stiffness_factor(fr, sim, v, b, inner)])
    });
    let f_cm = c.map(|c| {
        [false, true].map(|inner| {
            mean_of([stiffness_factor(fr, sim, c, a, inner), stiffness_factor(fr, sim, c, b, inner)])
        })
    });
    // Areas of the edges whose triangles shrink, before.
    let mut scaled: Vec<(u32, u32)> = vec![(v, a), (v, b)];
    if let Some(c) = c {
        scaled.extend([(c, a), (c, b)]);
    }
    let before: Vec<[f64; 2]> = scaled
        .iter()
        .map(|&(p, q)| [edge_area(fr, sim, p, q, false), edge_area(fr, sim, p, q, true)])
        .collect();
    // Mass of the new vertex: the area share (one layer: rho d A / 3) its
    // triangles take from a and b, taken (1 - t) : t to keep the centre of mass.
    let tri_area = |tri: [u32; 3], sim: &Simulator| area(tri.map(|p| sim.model.rest[p as usize]));
    let a1 = tri_area(sim.model.triangles[t as usize], sim);
    let a2 = across.map(|(u, _)| tri_area(sim.model.triangles[u as usize], sim)).unwrap_or(0.0);
    let share = |p: u32, sim: &Simulator| {
        fr.vert_tris[p as usize].iter().map(|&u| tri_area(sim.model.triangles[u as usize], sim)).sum::<f64>()
    };
    let (sa, sb) = (share(a, sim), share(b, sim));
    // An end's mass is spread over a third of its triangles' area; the new
    // vertex takes (1 - t) (A1 + A2) / 3 of a's area and t (A1 + A2) / 3 of b's.
    let mut mm = sim.model.mass[a as usize] * (1.0 - tt) * (a1 + a2) / sa
        + sim.model.mass[b as usize] * tt * (a1 + a2) / sb;
    // Never take more than half of an end's mass.
    mm = mm.min(0.5 * sim.model.mass[a as usize] / (1.0 - tt)).min(0.5 * sim.model.mass[b as usize] / tt);
    let m = new_point(fr, sim, a, b, tt, mm);
    let (ai, bi) = (fr.partner[a as usize], fr.partner[b as usize]);
    let mi = if two {
        let ratio = mm / (sim.model.mass[a as usize] + sim.model.mass[b as usize] + mm);
        let mmi = ratio * (sim.model.mass[ai as usize] + sim.model.mass[bi as usize]);
        let mmi = mmi
            .min(0.5 * sim.model.mass[ai as usize] / (1.0 - tt))
            .min(0.5 * sim.model.mass[bi as usize] / tt);
        let mi = new_point(fr, sim, ai, bi, tt, mmi);
        sim.model.surface[mi as usize] = false;
        fr.partner[m as usize] = mi;
        fr.outer_of[mi as usize] = m;
        mi
    } else {
        NONE
    };
    // Triangles: (v, a, b) -> (v, a, m) + (v, m, b); (b, a, c) -> (b, m, c) + (m, a, c).
    let label = fr.components.label[t as usize];
    sim.model.triangles[t as usize] = [v, a, m];
    let t2 = sim.model.triangles.len() as u32;
    sim.model.triangles.push([v, m, b]);
    fr.components.label.push(label);
    fr.vert_tris[b as usize].retain(|&u| u != t);
    fr.vert_tris[b as usize].push(t2);
    fr.vert_tris[v as usize].push(t2);
    fr.vert_tris[m as usize] = vec![t, t2];
    if let Some((nb, c)) = across {
        sim.model.triangles[nb as usize] = [b, m, c];
        let t3 = sim.model.triangles.len() as u32;
        sim.model.triangles.push([m, a, c]);
        fr.components.label.push(label);
        fr.vert_tris[a as usize].retain(|&u| u != nb);
        fr.vert_tris[a as usize].push(t3);
        fr.vert_tris[c as usize].push(t3);
        fr.vert_tris[m as usize].extend([nb, t3]);
    }
    // The cut edge: (a, b) becomes (a, m) and (m, b), in each layer.
    let mut pairs = vec![(a, b, m, SpringKind::Outer)];
    if two {
        pairs.push((ai, bi, mi, SpringKind::Inner));
    }
    for (p, q, r, kind) in pairs {
        if let Some(s) = spring_between(fr, sim, p, q, kind) {
            let su = s as usize;
            let (k, l0) = (sim.model.k[su], sim.model.rest_length[su]);
            let can = fr.can_initiate[su];
            repoint_end(fr, sim, s, q, r);
            sim.model.rest_length[su] = (sim.model.rest[p as usize] - sim.model.rest[r as usize]).norm();
            sim.model.k[su] = k / tt;
            let l = (sim.model.rest[r as usize] - sim.model.rest[q as usize]).norm();
            debug_assert!((l - l0 * (1.0 - tt)).abs() <= 1e-9 * l0);
            push_spring(fr, sim, r, q, l, k / (1.0 - tt), kind, can);
        }
    }
    if two {
        // Cross springs of the cut edge: (a, b') -> (a, m') + (m, b'); (b, a') -> (b, m') + (m, a').
        for (p, qi, ri) in [(a, bi, mi), (b, ai, mi)] {
            if let Some(s) = spring_between(fr, sim, p, qi, SpringKind::Cross) {
                let k = sim.model.k[s as usize];
                repoint_end(fr, sim, s, qi, ri);
                let su = s as usize;
                sim.model.rest_length[su] = (sim.model.rest[p as usize] - sim.model.rest[ri as usize]).norm();
                let l = (sim.model.rest[m as usize] - sim.model.rest[qi as usize]).norm();
                push_spring(fr, sim, m, qi, l, k, SpringKind::Cross, true);
            }
        }
    }
    // Edges whose triangles shrank: stiffness scales with their area.
    for (i, &(p, q)) in scaled.iter().enumerate() {
        for (layer, inner) in [false, true].into_iter().enumerate() {
            let (pp, qq, kind) = if inner {
                if !two {
                    continue;
                }
                (fr.partner[p as usize], fr.partner[q as usize], SpringKind::Inner)
            } else {
                (p, q, SpringKind::Outer)
            };
            let Some(s) = spring_between(fr, sim, pp, qq, kind) else { continue };
            let after = edge_area(fr, sim, p, q, inner);
            if before[i][layer] > 0.0 {
                sim.model.k[s as usize] *= after / before[i][layer];
            }
        }
    }
    // New edges (v, m) and (c, m), with their neighbours' stiffness factor.
    let mut new_edges = vec![(v, f_vm)];
    if let (Some(c), Some(f)) = (c, f_cm) {
        new_edges.push((c, f));
    }
    for (p, f) in new_edges {
        for (layer, inner) in [false, true].into_iter().enumerate() {
            let Some(factor) = f[layer] else { continue };
            let (pp, mm2, kind) = if inner {
                if !two {
                    continue;
                }
                (fr.partner[p as usize], mi, SpringKind::Inner)
            } else {
                (p, m, SpringKind::Outer)
            };
            let l = (sim.model.rest[pp as usize] - sim.model.rest[mm2 as usize]).norm();
            let k = factor * edge_area(fr, sim, p, m, inner) / (l * l);
            push_spring(fr, sim, pp, mm2, l, k, kind, true);
        }
        if two {
            // Cross springs of the new edge, like the mean cross spring at p.
            let ks: Vec<f64> = fr.point_springs[p as usize]
                .iter()
                .filter(|&&s| sim.model.kind[s as usize] == SpringKind::Cross)
                .map(|&s| sim.model.k[s as usize])
                .collect();
            if !ks.is_empty() {
                let k = ks.iter().sum::<f64>() / ks.len() as f64;
                let pi = fr.partner[p as usize];
                for (x, y) in [(p, mi), (m, pi)] {
                    let l = (sim.model.rest[x as usize] - sim.model.rest[y as usize]).norm();
                    push_spring(fr, sim, x, y, l, k, SpringKind::Cross, true);
                }
            }
        }
    }
    if two {
        // Internal spring of m: stiffness per mass of its ends' internal springs.
        let per_mass = |p: u32, sim: &Simulator| {
            spring_between(fr, sim, p, fr.partner[p as usize], SpringKind::Internal)
                .map(|s| sim.model.k[s as usize] / sim.model.mass[p as usize])
        };
        if let Some(k) = mean_of([per_mass(a, sim), per_mass(b, sim)]) {
            let l = (sim.model.rest[m as usize] - sim.model.rest[mi as usize]).norm();
            push_spring(fr, sim, m, mi, l, k * sim.model.mass[m as usize], SpringKind::Internal, true);
        }
    }
    // Masses changed: damping of every spring at the touched points.
    let mut touched = vec![v, a, b, m];
    touched.extend(c);
    for p in touched.clone() {
        let q = fr.partner[p as usize];
        if q != NONE {
            touched.push(q);
        }
    }
    for p in touched {
        for i in 0..fr.point_springs[p as usize].len() {
            let s = fr.point_springs[p as usize][i] as usize;
            let (x, y) = (sim.model.a[s] as usize, sim.model.b[s] as usize);
            sim.model.c[s] = sim.model.damping_for(sim.model.k[s], x, y);
        }
    }
}

fn mean_of(xs: [Option<f64>; 2]) -> Option<f64> {
    let v: Vec<f64> = xs.into_iter().flatten().collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// A new point at a + t (b - a) (rest, position, depth, inner rest
/// interpolated) with mass `mm`, taken (1 - t) from a and t from b; its
/// velocity keeps the momentum.
fn new_point(fr: &mut Fracture, sim: &mut Simulator, a: u32, b: u32, tt: f64, mm: f64) -> u32 {
    let (au, bu) = (a as usize, b as usize);
    let md = &mut sim.model;
    let (ta, tb) = ((1.0 - tt) * mm, tt * mm);
    md.mass[au] -= ta;
    md.mass[bu] -= tb;
    md.inv_mass[au] = 1.0 / md.mass[au];
    md.inv_mass[bu] = 1.0 / md.mass[bu];
    md.mass.push(ta + tb);
    md.inv_mass.push(1.0 / (ta + tb));
    md.rest.push(lerp(md.rest[au], md.rest[bu], tt));
    md.surface.push(true);
    md.points += 1;
    let st = &mut sim.state;
    st.x.push(lerp(st.x[au], st.x[bu], tt));
    st.v.push(st.v[au] * (1.0 - tt) + st.v[bu] * tt);
    let n = fr.partner.len() as u32;
    fr.partner.push(NONE);
    fr.outer_of.push(n);
    fr.inner_rest.push(lerp(fr.inner_rest[au], fr.inner_rest[bu], tt));
    fr.depth.push(fr.depth[au] * (1.0 - tt) + fr.depth[bu] * tt);
    fr.crack_tip.push(false);
    fr.irregular.push(false);
    fr.vert_tris.push(vec![]);
    fr.point_springs.push(vec![]);
    n
}

#[allow(clippy::too_many_arguments)]
fn push_spring(
    fr: &mut Fracture,
    sim: &mut Simulator,
    a: u32,
    b: u32,
    rest: f64,
    k: f64,
    kind: SpringKind,
    can: bool,
) {
    if !(rest > 0.0 && k > 0.0 && k.is_finite()) {
        return;
    }
    let m = &mut sim.model;
    let i = m.a.len() as u32;
    m.a.push(a);
    m.b.push(b);
    m.rest_length.push(rest);
    m.k.push(k);
    m.c.push(0.0);
    m.kind.push(kind);
    fr.point_springs[a as usize].push(i);
    fr.point_springs[b as usize].push(i);
    fr.can_initiate.push(can);
    fr.spent.push(false);
    if kind == SpringKind::Outer {
        fr.live.push(i);
    }
}

/// Moves the end of spring `s` at `from` to `to`.
fn repoint_end(fr: &mut Fracture, sim: &mut Simulator, s: u32, from: u32, to: u32) {
    let su = s as usize;
    if sim.model.a[su] == from {
        sim.model.a[su] = to;
    } else if sim.model.b[su] == from {
        sim.model.b[su] = to;
    } else {
        return;
    }
    fr.point_springs[from as usize].retain(|&x| x != s);
    fr.point_springs[to as usize].push(s);
}
