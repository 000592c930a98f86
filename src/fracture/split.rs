//! The vertex split (paper 4.2.1) and the fans it works on.
//!
//! A vertex's incident triangles, ordered around it, form a *fan*: closed
//! for an interior vertex, open for a vertex on a boundary or a crack. A
//! split gives a contiguous part of the fan (E+) to a new copy of the
//! vertex, so both copies keep one edge-connected fan; the edges between
//! E+ and E- become crack edges (duplicated, one copy per side), and their
//! far ends become crack tips. A crack arriving at a vertex that already has
//! a gap would leave it with two fans (a bowtie); that vertex is separated
//! at once, so the mesh stays manifold after any sequence of splits.

use super::{Fracture, NONE};
use crate::{
    geom::{P3, V3},
    springs::{Simulator, SpringKind},
};

/// One fan of triangles around a vertex.
#[derive(Debug, Clone, PartialEq)]
pub struct Fan {
    /// Triangles in order around the vertex (counter-clockwise seen from outside).
    pub tris: Vec<u32>,
    /// Per triangle, its vertex after the centre (the edge it shares with the previous triangle).
    pub first: Vec<u32>,
    /// Per triangle, its vertex before the centre (the edge it shares with the next triangle).
    pub second: Vec<u32>,
    /// Whether the fan goes all the way round.
    pub closed: bool,
}

/// The fans of vertex `v` with incident triangles `incident`; `None` when
/// an edge at `v` is in more than two triangles or two triangles wind it
/// the same way (not an orientable manifold neighbourhood).
pub fn fans(tris: &[[u32; 3]], incident: &[u32], v: u32) -> Option<Vec<Fan>> {
    let k = incident.len();
    // (a, b): triangle (v, a, b) rotated to start at v.
    let mut ab: Vec<(u32, u32)> = Vec::with_capacity(k);
    for &t in incident {
        let tri = tris[t as usize];
        let i = tri.iter().position(|&x| x == v)?;
        ab.push((tri[(i + 1) % 3], tri[(i + 2) % 3]));
    }
    // Each a and each b at most once.
    for i in 0..k {
        for j in i + 1..k {
            if ab[i].0 == ab[j].0 || ab[i].1 == ab[j].1 {
                return None;
            }
        }
    }
    let next = |i: usize| (0..k).find(|&j| ab[j].0 == ab[i].1);
    let prev = |i: usize| (0..k).find(|&j| ab[j].1 == ab[i].0);
    let mut used = vec![false; k];
    let mut out = vec![];
    let walk = |start: usize, closed: bool, used: &mut Vec<bool>| {
        let mut fan = Fan { tris: vec![], first: vec![], second: vec![], closed };
        let mut i = start;
        loop {
            used[i] = true;
            fan.tris.push(incident[i]);
            fan.first.push(ab[i].0);
            fan.second.push(ab[i].1);
            match next(i) {
                Some(j) if !used[j] => i = j,
                _ => break,
            }
        }
        fan
    };
    // Open fans first, from their starts, then closed cycles.
    for s in 0..k {
        if !used[s] && prev(s).is_none() {
            out.push(walk(s, false, &mut used));
        }
    }
    for s in 0..k {
        if !used[s] {
            out.push(walk(s, true, &mut used));
        }
    }
    Some(out)
}

/// What a split produced.
#[derive(Debug, Clone, PartialEq)]
pub struct SplitResult {
    /// The new copy of the split vertex (holds E+).
    pub new_vertex: u32,
    /// Crack ends that became crack tips (the crack can go on from there).
    pub crack_ends: [u32; 2],
    /// How many of `crack_ends` are set.
    pub ends: usize,
    /// Outer vertices adjacent to the split vertex before the split.
    pub neighbours: Vec<u32>,
}

/// Area of a triangle, m^2.
pub(crate) fn area(p: [P3; 3]) -> f64 {
    0.5 * (p[1] - p[0]).cross(&(p[2] - p[0])).norm()
}

/// Weight of a triangle's shell element in the mass split: its area (one
/// layer: vertex masses are rho * depth * area / 3) or its prism volume
/// (two layers).
fn element_weight(fr: &Fracture, sim: &Simulator, t: u32) -> f64 {
    let tri = sim.model.triangles[t as usize];
    let a = area(tri.map(|v| sim.model.rest[v as usize]));
    if fr.two_layers() {
        let a2 = area(tri.map(|v| fr.inner_rest[v as usize]));
        let h = tri.iter().map(|&v| fr.depth[v as usize]).sum::<f64>() / 3.0;
        0.5 * (a + a2) * h
    } else {
        a
    }
}

/// Splits outer vertex `v` by the plane through it with unit normal
/// `normal`: the contiguous part of its fan lying most on the positive side
/// goes to a new vertex. `None` when `v` cannot be split (one triangle, or
/// not a manifold fan).
pub fn split_vertex(fr: &mut Fracture, sim: &mut Simulator, v: u32, normal: V3) -> Option<SplitResult> {
    if fr.irregular[v as usize] {
        return None;
    }
    if fr.params.remesh {
        super::remesh::cut_fan(fr, sim, v, normal);
    }
    let fs = fans(&sim.model.triangles, &fr.vert_tris[v as usize], v)?;
    let xv = sim.state.x[v as usize];
    let score = |t: u32| {
        let tri = sim.model.triangles[t as usize];
        let c = tri.iter().map(|&p| sim.state.x[p as usize].coords).sum::<V3>() / 3.0;
        (c - xv.coords).dot(&normal)
    };
    let mut neighbours: Vec<u32> = fs.iter().flat_map(|f| f.first.iter().chain(&f.second).copied()).collect();
    neighbours.sort_unstable();
    neighbours.dedup();
    let (plus, crack_edges): (Vec<u32>, Vec<u32>) = if fs.len() > 1 {
        // A bowtie: the fan lying most on the positive side leaves.
        let best = (0..fs.len())
            .max_by(|&i, &j| {
                let si: f64 = fs[i].tris.iter().map(|&t| score(t)).sum();
                let sj: f64 = fs[j].tris.iter().map(|&t| score(t)).sum();
                si.total_cmp(&sj).then(j.cmp(&i))
            })
            .unwrap_or(0);
        (fs[best].tris.clone(), vec![])
    } else {
        let f = &fs[0];
        let m = f.tris.len();
        if m < 2 {
            return None;
        }
        let s: Vec<f64> = f.tris.iter().map(|&t| score(t)).collect();
        // (sum, start, len): best contiguous arc, first found on ties.
        let mut best = (f64::NEG_INFINITY, 0usize, 0usize);
        if f.closed {
            for start in 0..m {
                let mut sum = 0.0;
                for len in 1..m {
                    sum += s[(start + len - 1) % m];
                    if sum > best.0 {
                        best = (sum, start, len);
                    }
                }
            }
        } else {
            let mut sum = 0.0;
            for len in 1..m {
                sum += s[len - 1];
                if sum > best.0 {
                    best = (sum, 0, len);
                }
            }
            let mut sum = 0.0;
            for start in (1..m).rev() {
                sum += s[start];
                if sum > best.0 {
                    best = (sum, start, m - start);
                }
            }
        }
        let (_, start, len) = best;
        let plus: Vec<u32> = (0..len).map(|i| f.tris[(start + i) % m]).collect();
        let mut edges = vec![];
        if f.closed || start > 0 {
            edges.push(f.first[start]);
        }
        if f.closed || start + len < m {
            edges.push(f.second[(start + len - 1) % m]);
        }
        (plus, edges)
    };
    // Which far ends of the new crack edges were interior (they become tips).
    let interior: Vec<bool> = crack_edges.iter().map(|&w| is_interior(fr, sim, w)).collect();
    let nv = duplicate(fr, sim, v, &plus);
    fr.crack_tip[v as usize] = false;
    fr.crack_tip[nv as usize] = false;
    let mut res = SplitResult { new_vertex: nv, crack_ends: [NONE; 2], ends: 0, neighbours };
    for (&w, &was_interior) in crack_edges.iter().zip(&interior) {
        if was_interior {
            fr.crack_tip[w as usize] = true;
            res.crack_ends[res.ends] = w;
            res.ends += 1;
        } else {
            // The crack reached a boundary or another crack: no tip; a
            // vertex left with two fans is separated.
            fr.crack_tip[w as usize] = false;
            separate_fans(fr, sim, w);
        }
    }
    Some(res)
}

/// Whether outer vertex `w` has one closed fan.
fn is_interior(fr: &Fracture, sim: &Simulator, w: u32) -> bool {
    fans(&sim.model.triangles, &fr.vert_tris[w as usize], w).is_some_and(|f| f.len() == 1 && f[0].closed)
}

/// Gives every fan of `w` but the first its own copy of `w`.
pub(crate) fn separate_fans(fr: &mut Fracture, sim: &mut Simulator, w: u32) {
    let Some(fs) = fans(&sim.model.triangles, &fr.vert_tris[w as usize], w) else { return };
    for f in fs.iter().skip(1) {
        let nw = duplicate(fr, sim, w, &f.tris);
        fr.crack_tip[nw as usize] = false;
    }
}

/// Moves the triangles `plus` (incident to outer vertex `v`) to a new copy
/// of `v` (and of its inner partner), splitting masses by the elements'
/// shares, copying positions and velocities, and splitting or re-pointing
/// the springs at `v`. Returns the new vertex.
pub(crate) fn duplicate(fr: &mut Fracture, sim: &mut Simulator, v: u32, plus: &[u32]) -> u32 {
    let vu = v as usize;
    let w_all: f64 = fr.vert_tris[vu].iter().map(|&t| element_weight(fr, sim, t)).sum();
    let w_plus: f64 = plus.iter().map(|&t| element_weight(fr, sim, t)).sum();
    let frac = if w_all > 0.0 { w_plus / w_all } else { plus.len() as f64 / fr.vert_tris[vu].len() as f64 };
    let vi = fr.partner[vu];
    let nv = push_copy(fr, sim, v, frac);
    let nvi = if vi != NONE { push_copy(fr, sim, vi, frac) } else { NONE };
    fr.partner[nv as usize] = nvi;
    if nvi != NONE {
        fr.outer_of[nvi as usize] = nv;
        fr.partner[nvi as usize] = NONE;
    }
    // Springs at v (and v'), classified before the triangles move.
    let mut springs: Vec<u32> = fr.point_springs[vu].clone();
    if vi != NONE {
        springs.extend_from_slice(&fr.point_springs[vi as usize]);
        springs.sort_unstable();
        springs.dedup();
    }
    let rest_area =
        |t: u32, sim: &Simulator| area(sim.model.triangles[t as usize].map(|p| sim.model.rest[p as usize]));
    for s in springs {
        let su = s as usize;
        let (a, b) = (sim.model.a[su], sim.model.b[su]);
        let (oa, ob) = (fr.outer_of[a as usize], fr.outer_of[b as usize]);
        if oa == ob {
            // Internal spring (v, v'): one per copy, stiffness by share.
            let k = sim.model.k[su];
            sim.model.k[su] = k * (1.0 - frac);
            add_spring(fr, sim, su, nv, nvi, k * frac);
            continue;
        }
        let other = if oa == v { ob } else { oa };
        let (mut ap, mut am) = (0.0, 0.0);
        let (mut np, mut nm) = (0, 0);
        for &t in &fr.vert_tris[vu] {
            if sim.model.triangles[t as usize].contains(&other) {
                if plus.contains(&t) {
                    ap += rest_area(t, sim);
                    np += 1;
                } else {
                    am += rest_area(t, sim);
                    nm += 1;
                }
            }
        }
        match (np > 0, nm > 0) {
            (true, false) => repoint(fr, sim, s, v, vi, nv, nvi),
            (true, true) => {
                let share = if ap + am > 0.0 { ap / (ap + am) } else { 0.5 };
                let k = sim.model.k[su];
                sim.model.k[su] = k * (1.0 - share);
                let copy = add_spring(fr, sim, su, NONE, NONE, k * share);
                repoint(fr, sim, copy, v, vi, nv, nvi);
            }
            _ => {}
        }
    }
    // Triangles move to the copy.
    for &t in plus {
        for p in sim.model.triangles[t as usize].iter_mut() {
            if *p == v {
                *p = nv;
            }
        }
    }
    fr.vert_tris[vu].retain(|t| !plus.contains(t));
    fr.vert_tris[nv as usize] = plus.to_vec();
    // Masses changed: damping of every spring at the four points.
    for p in [v, vi, nv, nvi] {
        if p == NONE {
            continue;
        }
        for i in 0..fr.point_springs[p as usize].len() {
            let s = fr.point_springs[p as usize][i] as usize;
            let (a, b) = (sim.model.a[s] as usize, sim.model.b[s] as usize);
            sim.model.c[s] = sim.model.damping_for(sim.model.k[s], a, b);
        }
    }
    let t0 = std::time::Instant::now();
    fr.components.after_split(&sim.model.triangles, &fr.vert_tris, v, nv);
    fr.stats.components_s += t0.elapsed().as_secs_f64();
    nv
}

/// Appends a copy of point `p` taking `frac` of its mass (same position,
/// velocity, rest position); returns its index.
fn push_copy(fr: &mut Fracture, sim: &mut Simulator, p: u32, frac: f64) -> u32 {
    let pu = p as usize;
    let m = &mut sim.model;
    let total = m.mass[pu];
    let moved = total * frac;
    m.mass[pu] = total - moved;
    m.inv_mass[pu] = 1.0 / m.mass[pu];
    m.mass.push(moved);
    m.inv_mass.push(1.0 / moved);
    m.rest.push(m.rest[pu]);
    m.surface.push(m.surface[pu]);
    m.points += 1;
    sim.state.x.push(sim.state.x[pu]);
    sim.state.v.push(sim.state.v[pu]);
    fr.partner.push(NONE);
    fr.outer_of.push(fr.outer_of[pu]);
    let n = fr.partner.len() - 1;
    fr.outer_of[n] = n as u32;
    fr.inner_rest.push(fr.inner_rest[pu]);
    fr.depth.push(fr.depth[pu]);
    fr.crack_tip.push(false);
    fr.irregular.push(false);
    fr.vert_tris.push(vec![]);
    fr.point_springs.push(vec![]);
    n as u32
}

/// Appends a copy of spring `s` with stiffness `k`; with `nv` set, its ends
/// become (nv, nvi) (the internal spring of a new vertex). Returns its index.
fn add_spring(fr: &mut Fracture, sim: &mut Simulator, s: usize, nv: u32, nvi: u32, k: f64) -> u32 {
    let m = &mut sim.model;
    let (a, b) = if nv != NONE {
        if m.surface[m.a[s] as usize] {
            (nv, nvi)
        } else {
            (nvi, nv)
        }
    } else {
        (m.a[s], m.b[s])
    };
    let i = m.a.len() as u32;
    m.a.push(a);
    m.b.push(b);
    m.rest_length.push(m.rest_length[s]);
    m.k.push(k);
    m.c.push(m.c[s]);
    m.kind.push(m.kind[s]);
    fr.point_springs[a as usize].push(i);
    fr.point_springs[b as usize].push(i);
    fr.can_initiate.push(fr.can_initiate[s]);
    fr.spent.push(fr.spent[s]);
    if m.kind[s] == SpringKind::Outer && !fr.spent[s] {
        fr.live.push(i);
    }
    i
}

/// Re-points spring `s` from v to nv and from vi to nvi.
fn repoint(fr: &mut Fracture, sim: &mut Simulator, s: u32, v: u32, vi: u32, nv: u32, nvi: u32) {
    let su = s as usize;
    let m = &mut sim.model;
    for end in [&mut m.a[su], &mut m.b[su]] {
        let to = if *end == v {
            nv
        } else if vi != NONE && *end == vi {
            nvi
        } else {
            continue;
        };
        let from = *end;
        *end = to;
        fr.point_springs[from as usize].retain(|&x| x != s);
        fr.point_springs[to as usize].push(s);
    }
}
