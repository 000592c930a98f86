//! The spring force pass, the spring stage's inner loop: for each spring,
//! Hooke's force with damping along its axis on both ends, and the strain
//! check the fracture stage reads.
//!
//! [`ForcePass`] evaluates every spring once into a per-spring force, then
//! sums each point's springs from a per-point incidence list kept in spring
//! order. That is the same sum, in the same order, as adding each spring to
//! its two ends one spring after the other ([`scatter_pass`], the reference,
//! and the fallback for a spring of zero length), so the bits are the same; but the evaluation has no
//! stores to shared points, which serialised the scatter through memory
//! (neighbouring springs share an end), and it runs four springs at a time on
//! x86-64 CPUs with AVX2 (detected at run time; the same operations in the
//! same order, no fused multiply-add).

use super::model::{SpringKind, SpringModel};
use super::sim::StrainWatch;
use crate::geom::{P3, V3};

/// Adds the forces of springs `range` into `force` (N: +f on the first end,
/// -f on the second; a spring of zero length adds nothing), listing into
/// `over` the outer springs beyond `watch`'s thresholds with their strains;
/// the largest outer strain among them (unitless; -inf without a watch or
/// without outer springs). One square root and one division per spring:
/// the strain's division is only done for springs that can be listed or
/// raise the maximum.
pub(super) fn scatter_pass(
    on: Springs,
    range: std::ops::Range<usize>,
    force: &mut [V3],
    over: &mut Vec<(u32, f64)>,
) -> f64 {
    let Springs { m, x, v, watch } = on;
    over.clear();
    let mut best = f64::NEG_INFINITY;
    for s in range {
        let Some((a, b, fu, stretch, l0)) = spring_force(m, x, v, s) else { continue };
        force[a] += fu;
        force[b] -= fu;
        if let Some(w) = watch {
            watch_one(m, s, stretch, l0, w, &mut best, over);
        }
    }
    best
}

/// What a pass reads: the model, positions (m) and velocities (m/s) of its
/// points, and the strain watch.
#[derive(Clone, Copy)]
pub(super) struct Springs<'a> {
    /// The model (its springs; `points` bounds x and v).
    pub m: &'a SpringModel,
    /// Positions, m.
    pub x: &'a [P3],
    /// Velocities, m/s.
    pub v: &'a [V3],
    /// Strain thresholds of the outer springs to list, if any.
    pub watch: Option<StrainWatch>,
}

/// Spring `s` at positions `x`: its ends, its length (m) and the unit vector
/// from its first end to its second; `None` for a spring of zero length.
#[inline]
pub(super) fn spring_axis(m: &SpringModel, x: &[P3], s: usize) -> Option<(usize, usize, f64, V3)> {
    let (a, b) = (m.a[s] as usize, m.b[s] as usize);
    let d = x[b] - x[a];
    let l = d.norm();
    (l > 0.0).then(|| (a, b, l, d * (1.0 / l)))
}

/// Spring `s`'s ends, its force on its first end (N), its stretch l - l0
/// (m) and its rest length l0 (m); None at zero length.
#[inline(always)]
fn spring_force(m: &SpringModel, x: &[P3], v: &[V3], s: usize) -> Option<(usize, usize, V3, f64, f64)> {
    let (a, b, l, u) = spring_axis(m, x, s)?;
    let l0 = m.rest_length[s];
    let stretch = l - l0;
    let f = m.k[s] * stretch + m.c[s] * (v[b] - v[a]).dot(&u);
    Some((a, b, u * f, stretch, l0))
}

/// The strain check of spring `s` (rest lengths are positive, so
/// e > t  <=>  l - l0 > t l0: the division only where it can matter).
#[inline(always)]
fn watch_one(
    m: &SpringModel,
    s: usize,
    stretch: f64,
    l0: f64,
    w: StrainWatch,
    best: &mut f64,
    over: &mut Vec<(u32, f64)>,
) {
    if m.kind[s] == SpringKind::Outer
        && (stretch > *best * l0 || stretch > w.tension * l0 || stretch < -w.compression * l0)
    {
        let e = stretch / l0;
        *best = best.max(e);
        if e > w.tension || e < -w.compression {
            over.push((s as u32, e));
        }
    }
}

/// Per point, the springs that touch it in spring order, each entry
/// `s << 1 | end` (end 1: the point is the spring's second end), split
/// where the springs' second half starts. (Tried: points in order of their
/// lists' lengths, or lists padded to one length, so that the sums' loop
/// exits are predicted: both slower, 2,500-2,600 steps/s of the two-layer
/// cow against 3,000-3,100; the sums are bound by the loads of the
/// springs' forces, which the point order keeps near each other.)
#[derive(Debug, Clone, Default)]
struct Incidence {
    /// Springs and points it was built for (usize::MAX: stale).
    springs: usize,
    points: usize,
    /// First spring of the second half (`springs`: one sum).
    half: usize,
    /// Per point, its first entry; one more at the end.
    start: Vec<u32>,
    /// Per point, its first entry of the second half.
    mid: Vec<u32>,
    entry: Vec<u32>,
}

impl Incidence {
    fn build(&mut self, m: &SpringModel, half: usize) {
        let (n, ns) = (m.points, m.a.len());
        let half = half.min(ns);
        self.start.clear();
        self.start.resize(n + 1, 0);
        for s in 0..ns {
            self.start[m.a[s] as usize + 1] += 1;
            self.start[m.b[s] as usize + 1] += 1;
        }
        for p in 0..n {
            self.start[p + 1] += self.start[p];
        }
        let mut next: Vec<u32> = self.start[..n].to_vec();
        self.entry.clear();
        self.entry.resize(2 * ns, 0);
        let put = |s: usize, next: &mut [u32], entry: &mut [u32]| {
            for (end, p) in [m.a[s], m.b[s]].into_iter().enumerate() {
                let p = p as usize;
                entry[next[p] as usize] = (s as u32) << 1 | end as u32;
                next[p] += 1;
            }
        };
        for s in 0..half {
            put(s, &mut next, &mut self.entry);
        }
        self.mid.clear();
        self.mid.extend_from_slice(&next);
        for s in half..ns {
            put(s, &mut next, &mut self.entry);
        }
        (self.springs, self.points, self.half) = (ns, n, half);
    }
}

/// The force pass of a simulation, with its work buffers.
#[derive(Debug, Clone, Default)]
pub(super) struct ForcePass {
    inc: Incidence,
    /// Per spring, its force on its first end (x, y, z, 0), N.
    per: Vec<[f64; 4]>,
    /// The second half's watched springs.
    over_b: Vec<(u32, f64)>,
    /// The second half's forces in the scatter fallback, N.
    force_b: Vec<V3>,
}

impl ForcePass {
    /// After the model's springs or points changed.
    pub(super) fn invalidate(&mut self) {
        self.inc.springs = usize::MAX;
    }

    /// Sets `force` to the springs' forces (N), as if springs `0..half` were
    /// added to it from zero by [`scatter_pass`], springs `half..` to a
    /// second buffer from zero, and the two summed (with `half` >= the
    /// spring count: one sum); lists the watched springs in `over` and
    /// returns the largest strain, as [`scatter_pass`] does. The two halves
    /// run on two threads if `parallel`. With a spring of zero length
    /// (which the wide loop does not skip), by [`ForcePass::scatter`].
    pub(super) fn run(
        &mut self,
        on: Springs,
        force: &mut [V3],
        over: &mut Vec<(u32, f64)>,
        half: usize,
        parallel: bool,
    ) -> f64 {
        if parallel && rayon::current_thread_index().is_none() {
            // From outside the pool, one hand-over to it for both phases:
            // a join from outside wakes the pool's threads each time.
            return rayon::scope(|_| self.run(on, force, over, half, parallel));
        }
        assert!(force.len() >= on.m.points);
        let Some(best) = self.evaluate_all(on, over, half, parallel) else {
            return self.scatter(on, force, over, self.inc.half);
        };
        let (inc, per, n) = (&self.inc, &self.per, on.m.points);
        let (fa, fb) = force[..n].split_at_mut(n / 2);
        let sum = |f: &mut [V3], p0: usize| gather(inc, per, p0, f.len(), |i, s| f[i] = s);
        if parallel {
            rayon::join(|| sum(fa, 0), || sum(fb, n / 2));
        } else {
            sum(fa, 0);
            sum(fb, n / 2);
        }
        best
    }

    /// [`ForcePass::run`] and a step of symplectic Euler in one pass over
    /// the points: each point's force, its springs' sum plus `external`
    /// (N), is integrated over `h` s at once, v += f h / m, x += v h, with
    /// the same operations in the same order as [`ForcePass::run`] into a
    /// force buffer and the integration after it, so the same bits, without
    /// writing the forces and reading them back. `None` (nothing done) where
    /// a spring has zero length: the caller takes the other path.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn run_and_integrate(
        &mut self,
        m: &SpringModel,
        state: (&mut [P3], &mut [V3]),
        watch: Option<StrainWatch>,
        over: &mut Vec<(u32, f64)>,
        half: usize,
        parallel: bool,
        external: &[V3],
        h: f64,
    ) -> Option<f64> {
        if parallel && rayon::current_thread_index().is_none() {
            return rayon::scope(|_| {
                self.run_and_integrate(m, state, watch, over, half, parallel, external, h)
            });
        }
        let (x, v) = state;
        let n = m.points;
        assert!(external.len() >= n && m.inv_mass.len() >= n);
        let best = self.evaluate_all(Springs { m, x, v, watch }, over, half, parallel)?;
        let (inc, per) = (&self.inc, &self.per);
        let (xa, xb) = x[..n].split_at_mut(n / 2);
        let (va, vb) = v[..n].split_at_mut(n / 2);
        let step = |x: &mut [P3], v: &mut [V3], p0: usize| {
            gather(inc, per, p0, x.len(), |i, s| {
                let f = s + external[p0 + i];
                v[i] += f * (h * m.inv_mass[p0 + i]);
                x[i] += v[i] * h;
            })
        };
        if parallel {
            rayon::join(|| step(xa, va, 0), || step(xb, vb, n / 2));
        } else {
            step(xa, va, 0);
            step(xb, vb, n / 2);
        }
        Some(best)
    }

    /// The evaluation of every spring into `per` (two halves, on two
    /// threads if `parallel`), with the strain watch into `over`; the
    /// largest strain, or `None` if a spring has zero length.
    fn evaluate_all(
        &mut self,
        on: Springs,
        over: &mut Vec<(u32, f64)>,
        half: usize,
        parallel: bool,
    ) -> Option<f64> {
        let Springs { m, x, v, .. } = on;
        let ns = m.a.len();
        if self.inc.springs != ns || self.inc.points != m.points || self.inc.half != half.min(ns) {
            self.inc.build(m, half);
        }
        assert!(x.len() >= m.points && v.len() >= m.points);
        self.per.resize(ns, [0.0; 4]);
        let h = self.inc.half;
        let (pa, pb) = self.per.split_at_mut(h);
        let over_b = &mut self.over_b;
        over.clear();
        over_b.clear();
        let mut first = || evaluate(on, 0, pa, over);
        let mut second = || evaluate(on, h, pb, over_b);
        let ((ea, ia), (eb, ib)) = if parallel { rayon::join(first, second) } else { (first(), second()) };
        if ia || ib {
            return None;
        }
        over.extend_from_slice(over_b);
        Some(ea.max(eb))
    }

    /// What [`ForcePass::run`] computes, by [`scatter_pass`]: springs
    /// `0..half` into `force` from zero, the rest into a second buffer
    /// from zero, then added.
    fn scatter(&mut self, on: Springs, force: &mut [V3], over: &mut Vec<(u32, f64)>, half: usize) -> f64 {
        let (n, ns) = (on.m.points, on.m.a.len());
        let half = half.min(ns);
        force[..n].iter_mut().for_each(|f| *f = V3::zeros());
        let ea = scatter_pass(on, 0..half, force, over);
        if half == ns {
            return ea;
        }
        self.force_b.clear();
        self.force_b.resize(n, V3::zeros());
        let eb = scatter_pass(on, half..ns, &mut self.force_b, &mut self.over_b);
        for (f, g) in force.iter_mut().zip(&self.force_b) {
            *f += g;
        }
        over.extend_from_slice(&self.over_b);
        ea.max(eb)
    }
}

/// Evaluates springs `first..first + per.len()` into `per`, with the strain
/// watch; the largest strain, and whether a spring had zero length.
fn evaluate(on: Springs, first: usize, per: &mut [[f64; 4]], over: &mut Vec<(u32, f64)>) -> (f64, bool) {
    #[cfg(target_arch = "x86_64")]
    if per.len() >= 8 && std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2.
        return unsafe { avx2::evaluate(on, first, per, over) };
    }
    evaluate_scalar(on, first, per, over, f64::NEG_INFINITY)
}

/// [`evaluate`] one spring at a time, continuing from the largest strain
/// `best`.
#[inline(always)]
fn evaluate_scalar(
    on: Springs,
    first: usize,
    per: &mut [[f64; 4]],
    over: &mut Vec<(u32, f64)>,
    mut best: f64,
) -> (f64, bool) {
    let Springs { m, x, v, watch } = on;
    for (j, out) in per.iter_mut().enumerate() {
        let s = first + j;
        let Some((_, _, fu, stretch, l0)) = spring_force(m, x, v, s) else { return (best, true) };
        *out = [fu.x, fu.y, fu.z, 0.0];
        if let Some(w) = watch {
            watch_one(m, s, stretch, l0, w, &mut best, over);
        }
    }
    (best, false)
}

/// For points `p0 + i`, `i < count`: `finish(i, sum)` with the sum of their
/// springs' forces (N), first half and second half apart, then added.
#[inline(always)]
fn gather(inc: &Incidence, per: &[[f64; 4]], p0: usize, count: usize, finish: impl FnMut(usize, V3)) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2.
        return unsafe { avx2::gather(inc, per, p0, count, finish) };
    }
    gather_scalar(inc, per, p0, count, finish)
}

/// [`gather`] one coordinate at a time.
#[inline(always)]
fn gather_scalar(
    inc: &Incidence,
    per: &[[f64; 4]],
    p0: usize,
    count: usize,
    mut finish: impl FnMut(usize, V3),
) {
    let sum = |r: std::ops::Range<u32>| {
        let mut acc = V3::zeros();
        for &e in &inc.entry[r.start as usize..r.end as usize] {
            let f = &per[(e >> 1) as usize];
            let f = V3::new(f[0], f[1], f[2]);
            // a - f and a + (-f) are the same bits.
            if e & 1 == 0 {
                acc += f;
            } else {
                acc -= f;
            }
        }
        acc
    };
    let two = inc.half < inc.springs;
    for i in 0..count {
        let p = p0 + i;
        let a = sum(inc.start[p]..inc.mid[p]);
        finish(i, if two { a + sum(inc.mid[p]..inc.start[p + 1]) } else { a });
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    use super::{evaluate_scalar, watch_one, Incidence, Springs};
    use crate::geom::V3;

    /// x, y and z of four points, one register each.
    #[inline(always)]
    unsafe fn load4(p: [*const f64; 4]) -> [__m256d; 3] {
        // (x0, y0, x2, y2) and (x1, y1, x3, y3), then interleaved.
        let lo = _mm256_set_m128d(_mm_loadu_pd(p[2]), _mm_loadu_pd(p[0]));
        let hi = _mm256_set_m128d(_mm_loadu_pd(p[3]), _mm_loadu_pd(p[1]));
        let z = _mm256_set_pd(*p[3].add(2), *p[2].add(2), *p[1].add(2), *p[0].add(2));
        [_mm256_unpacklo_pd(lo, hi), _mm256_unpackhi_pd(lo, hi), z]
    }

    /// [`super::evaluate`], four springs at a time; the rest (fewer than
    /// four) by the scalar loop.
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn evaluate(
        on: Springs,
        first: usize,
        per: &mut [[f64; 4]],
        over: &mut Vec<(u32, f64)>,
    ) -> (f64, bool) {
        let Springs { m, x, v, watch } = on;
        let mut best = f64::NEG_INFINITY;
        let len4 = per.len() / 4 * 4;
        let r = first..first + len4;
        let (a, b) = (&m.a[r.clone()], &m.b[r.clone()]);
        let (rest, k, c) = (&m.rest_length[r.clone()], &m.k[r.clone()], &m.c[r]);
        let n = x.len().min(v.len());
        let one = _mm256_set1_pd(1.0);
        let zero = _mm256_setzero_pd();
        let (tension, compression) = watch.map_or((0.0, 0.0), |w| (w.tension, -w.compression));
        for g in 0..len4 / 4 {
            let j = 4 * g;
            let ia = [a[j] as usize, a[j + 1] as usize, a[j + 2] as usize, a[j + 3] as usize];
            let ib = [b[j] as usize, b[j + 1] as usize, b[j + 2] as usize, b[j + 3] as usize];
            // Every end must be a point of x and v (the loads below are
            // then in bounds).
            assert!(ia.iter().chain(&ib).all(|&i| i < n), "spring {} names a point beyond {n}", first + j);
            let [xax, xay, xaz] = load4(ia.map(|i| x.as_ptr().add(i) as *const f64));
            let [xbx, xby, xbz] = load4(ib.map(|i| x.as_ptr().add(i) as *const f64));
            let [vax, vay, vaz] = load4(ia.map(|i| v.as_ptr().add(i) as *const f64));
            let [vbx, vby, vbz] = load4(ib.map(|i| v.as_ptr().add(i) as *const f64));
            let (dx, dy, dz) = (_mm256_sub_pd(xbx, xax), _mm256_sub_pd(xby, xay), _mm256_sub_pd(xbz, xaz));
            let l2 = _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
                _mm256_mul_pd(dz, dz),
            );
            let l = _mm256_sqrt_pd(l2);
            if _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(l, zero)) != 0b1111 {
                return (best, true);
            }
            let inv = _mm256_div_pd(one, l);
            let (ux, uy, uz) = (_mm256_mul_pd(dx, inv), _mm256_mul_pd(dy, inv), _mm256_mul_pd(dz, inv));
            let (dvx, dvy, dvz) = (_mm256_sub_pd(vbx, vax), _mm256_sub_pd(vby, vay), _mm256_sub_pd(vbz, vaz));
            let vu = _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(dvx, ux), _mm256_mul_pd(dvy, uy)),
                _mm256_mul_pd(dvz, uz),
            );
            let l0 = _mm256_loadu_pd(rest.as_ptr().add(j));
            let stretch = _mm256_sub_pd(l, l0);
            let f = _mm256_add_pd(
                _mm256_mul_pd(_mm256_loadu_pd(k.as_ptr().add(j)), stretch),
                _mm256_mul_pd(_mm256_loadu_pd(c.as_ptr().add(j)), vu),
            );
            let (fx, fy, fz) = (_mm256_mul_pd(ux, f), _mm256_mul_pd(uy, f), _mm256_mul_pd(uz, f));
            // Transposed to (fx, fy, fz, 0) per spring.
            let (t0, t1) = (_mm256_unpacklo_pd(fx, fy), _mm256_unpackhi_pd(fx, fy));
            let (t2, t3) = (_mm256_unpacklo_pd(fz, zero), _mm256_unpackhi_pd(fz, zero));
            let out = per.as_mut_ptr().add(j) as *mut f64;
            _mm256_storeu_pd(out, _mm256_permute2f128_pd::<0x20>(t0, t2));
            _mm256_storeu_pd(out.add(4), _mm256_permute2f128_pd::<0x20>(t1, t3));
            _mm256_storeu_pd(out.add(8), _mm256_permute2f128_pd::<0x31>(t0, t2));
            _mm256_storeu_pd(out.add(12), _mm256_permute2f128_pd::<0x31>(t1, t3));
            if let Some(w) = watch {
                // A superset of the springs the scalar check looks at (the
                // maximum only grows within the group); it decides.
                let near = _mm256_or_pd(
                    _mm256_or_pd(
                        _mm256_cmp_pd::<_CMP_GT_OQ>(stretch, _mm256_mul_pd(_mm256_set1_pd(best), l0)),
                        _mm256_cmp_pd::<_CMP_GT_OQ>(stretch, _mm256_mul_pd(_mm256_set1_pd(tension), l0)),
                    ),
                    _mm256_cmp_pd::<_CMP_LT_OQ>(stretch, _mm256_mul_pd(_mm256_set1_pd(compression), l0)),
                );
                let look = _mm256_movemask_pd(near);
                if look != 0 {
                    let (mut st, mut rl) = ([0.0; 4], [0.0; 4]);
                    _mm256_storeu_pd(st.as_mut_ptr(), stretch);
                    _mm256_storeu_pd(rl.as_mut_ptr(), l0);
                    for q in 0..4 {
                        if look & (1 << q) != 0 {
                            watch_one(m, first + j + q, st[q], rl[q], w, &mut best, over);
                        }
                    }
                }
            }
        }
        evaluate_scalar(on, first + len4, &mut per[len4..], over, best)
    }

    /// [`super::gather`] with one register per sum.
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn gather(
        inc: &Incidence,
        per: &[[f64; 4]],
        p0: usize,
        count: usize,
        mut finish: impl FnMut(usize, V3),
    ) {
        // The sign bit to flip for a second end: a - f == a + (-f).
        let flip = [_mm256_setzero_pd(), _mm256_set1_pd(-0.0)];
        let add = |acc: __m256d, e: u32| {
            let f = _mm256_loadu_pd(per[(e >> 1) as usize].as_ptr());
            _mm256_add_pd(acc, _mm256_xor_pd(f, flip[(e & 1) as usize]))
        };
        let sum = |r: std::ops::Range<u32>| {
            let mut acc = _mm256_setzero_pd();
            for &e in &inc.entry[r.start as usize..r.end as usize] {
                acc = add(acc, e);
            }
            acc
        };
        let two = inc.half < inc.springs;
        for i in 0..count {
            let p = p0 + i;
            let mut acc = sum(inc.start[p]..inc.mid[p]);
            if two {
                acc = _mm256_add_pd(acc, sum(inc.mid[p]..inc.start[p + 1]));
            }
            let mut o = [0.0; 4];
            _mm256_storeu_pd(o.as_mut_ptr(), acc);
            finish(i, V3::new(o[0], o[1], o[2]));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// A random net: points in a unit box, springs between random pairs
    /// (many sharing ends with their neighbours in the list, so that the
    /// order of each point's sum matters), rest lengths around the current
    /// ones, every kind; with `degenerate`, a few springs of zero length.
    fn net(seed: u64, points: usize, springs: usize, degenerate: bool) -> (SpringModel, Vec<P3>, Vec<V3>) {
        let mut r = Rng(seed);
        let x: Vec<P3> = (0..points).map(|_| P3::new(r.next(), r.next(), r.next())).collect();
        let v: Vec<V3> =
            (0..points).map(|_| V3::new(r.next() - 0.5, r.next() - 0.5, r.next() - 0.5)).collect();
        let mut m = SpringModel::unconnected(vec![1.0; points], x.clone(), points);
        m.damping_ratio = 0.05;
        for s in 0..springs {
            let a = (r.next() * points as f64) as u32 % points as u32;
            let b = match s % 7 {
                0 if degenerate => a,
                1 | 2 => (a + 1) % points as u32,
                _ => (a + 1 + (r.next() * (points - 1) as f64) as u32) % points as u32,
            };
            let l = (x[b as usize] - x[a as usize]).norm();
            m.a.push(a);
            m.b.push(b);
            m.rest_length.push((l * (0.9 + 0.2 * r.next())).max(1e-3));
            m.k.push(1e3 * (0.5 + r.next()));
            m.c.push(r.next());
            m.kind
                .push([SpringKind::Outer, SpringKind::Inner, SpringKind::Internal, SpringKind::Cross][s % 4]);
        }
        (m, x, v)
    }

    fn bits(f: &[V3]) -> Vec<u64> {
        f.iter().flat_map(|p| p.iter().map(|c| c.to_bits())).collect()
    }

    /// The scatter reference: halves into two buffers from zero, then added.
    fn reference(
        m: &SpringModel,
        x: &[P3],
        v: &[V3],
        half: usize,
        watch: Option<StrainWatch>,
    ) -> (Vec<V3>, Vec<(u32, f64)>, f64) {
        let (n, ns) = (m.points, m.a.len());
        let half = half.min(ns);
        let (mut f, mut g, mut o, mut ob) = (vec![V3::zeros(); n], vec![V3::zeros(); n], vec![], vec![]);
        let ea = scatter_pass(Springs { m, x, v, watch }, 0..half, &mut f, &mut o);
        if half < ns {
            let eb = scatter_pass(Springs { m, x, v, watch }, half..ns, &mut g, &mut ob);
            for (a, b) in f.iter_mut().zip(&g) {
                *a += b;
            }
            o.extend(ob);
            return (f, o, ea.max(eb));
        }
        (f, o, ea)
    }

    #[test]
    fn the_pass_gives_the_scatter_bits() {
        let watches = [None, Some(StrainWatch { tension: 0.05, compression: 0.08 })];
        for (seed, points, springs) in [(1, 50, 403), (2, 7, 64), (3, 1000, 5001), (4, 3, 9), (5, 2, 2)] {
            let (m, x, v) = net(seed, points, springs, false);
            let mut pass = ForcePass::default();
            for watch in watches {
                for half in [usize::MAX, springs / 2, springs / 3 + 1] {
                    for parallel in [false, true] {
                        let (f1, o1, b1) = reference(&m, &x, &v, half, watch);
                        let (mut f2, mut o2) = (vec![V3::zeros(); points], vec![]);
                        let on = Springs { m: &m, x: &x, v: &v, watch };
                        let b2 = pass.run(on, &mut f2, &mut o2, half, parallel);
                        assert_eq!(bits(&f1), bits(&f2), "forces, seed {seed}, half {half}");
                        assert_eq!(o1, o2, "listed springs, seed {seed}, half {half}");
                        assert_eq!(b1.to_bits(), b2.to_bits(), "largest strain, seed {seed}");
                        if watch.is_some() && springs > 100 {
                            assert!(
                                !o1.is_empty() && b1.is_finite(),
                                "the watch saw nothing: a test that cannot fail"
                            );
                        }
                    }
                }
            }
        }
    }

    /// The fused pass gives the bits of the pass into a force buffer and
    /// the integration after it, on one thread and two; and does nothing
    /// with a spring of zero length.
    #[test]
    fn summing_and_integrating_at_once_gives_the_same_bits() {
        let watch = Some(StrainWatch { tension: 0.05, compression: 0.08 });
        let (m, x0, v0) = net(11, 300, 2001, false);
        let external: Vec<V3> = (0..300).map(|i| V3::new(0.1, -0.2, 0.3) * (i as f64)).collect();
        let h = 1e-4;
        for half in [usize::MAX, 1000] {
            for parallel in [false, true] {
                let (mut x1, mut v1, mut f, mut o1) =
                    (x0.clone(), v0.clone(), vec![V3::zeros(); 300], vec![]);
                let b1 = ForcePass::default().run(
                    Springs { m: &m, x: &x0, v: &v0, watch },
                    &mut f,
                    &mut o1,
                    half,
                    parallel,
                );
                for i in 0..300 {
                    let fi = f[i] + external[i];
                    v1[i] += fi * (h * m.inv_mass[i]);
                    x1[i] += v1[i] * h;
                }
                let (mut x2, mut v2, mut o2) = (x0.clone(), v0.clone(), vec![]);
                let b2 = ForcePass::default()
                    .run_and_integrate(&m, (&mut x2, &mut v2), watch, &mut o2, half, parallel, &external, h)
                    .unwrap();
                let pos = |x: &[P3]| {
                    x.iter().flat_map(|p| p.coords.iter().map(|c| c.to_bits())).collect::<Vec<_>>()
                };
                assert_eq!(pos(&x1), pos(&x2), "positions, half {half}, parallel {parallel}");
                assert_eq!(bits(&v1), bits(&v2), "velocities, half {half}, parallel {parallel}");
                assert_eq!((o1, b1.to_bits()), (o2, b2.to_bits()));
            }
        }
        let (m, x, mut v) = net(12, 100, 900, true);
        let mut y = x.clone();
        let none = ForcePass::default().run_and_integrate(
            &m,
            (&mut y, &mut v),
            None,
            &mut vec![],
            450,
            false,
            &vec![V3::zeros(); 100],
            h,
        );
        assert!(none.is_none() && y == x, "a zero-length spring: nothing done");
    }

    #[test]
    fn a_changed_model_gets_new_lists_and_zero_length_falls_back() {
        let (mut m, x, v) = net(7, 100, 900, false);
        let mut pass = ForcePass::default();
        let mut f = vec![V3::zeros(); 100];
        let mut o = vec![];
        pass.run(Springs { m: &m, x: &x, v: &v, watch: None }, &mut f, &mut o, 450, false);
        // Re-pointed springs, then invalidated: the new ends are summed.
        for s in 0..900 {
            m.b[s] = (m.a[s] + 1 + (s as u32 % 97)) % 100;
        }
        pass.invalidate();
        pass.run(Springs { m: &m, x: &x, v: &v, watch: None }, &mut f, &mut o, 450, false);
        assert_eq!(bits(&f), bits(&reference(&m, &x, &v, 450, None).0));
        // Springs of zero length (NaN in the wide loop): the scatter's bits,
        // which skip them.
        let (m, x, v) = net(8, 100, 900, true);
        assert!((0..900).any(|s| m.a[s] == m.b[s]), "a test net without a zero-length spring");
        let watch = Some(StrainWatch { tension: 0.05, compression: 0.08 });
        let b = pass.run(Springs { m: &m, x: &x, v: &v, watch }, &mut f, &mut o, 450, false);
        let (f1, o1, b1) = reference(&m, &x, &v, 450, watch);
        assert_eq!(bits(&f), bits(&f1));
        assert_eq!((o, b.to_bits()), (o1, b1.to_bits()));
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_wide_loops_give_the_scalar_bits() {
        // The test above goes through the dispatch; here the two loops side
        // by side where the CPU can run the wide ones.
        if !std::is_x86_feature_detected!("avx2") {
            return;
        }
        let (m, x, v) = net(9, 200, 2003, false);
        let w = Some(StrainWatch { tension: 0.02, compression: f64::INFINITY });
        let (mut p1, mut p2) = (vec![[0.0; 4]; 2000], vec![[0.0; 4]; 2000]);
        let (mut o1, mut o2) = (vec![], vec![]);
        let r1 = evaluate_scalar(
            Springs { m: &m, x: &x, v: &v, watch: w },
            3,
            &mut p1,
            &mut o1,
            f64::NEG_INFINITY,
        );
        // SAFETY: checked above.
        let r2 = unsafe { avx2::evaluate(Springs { m: &m, x: &x, v: &v, watch: w }, 3, &mut p2, &mut o2) };
        assert_eq!(
            p1.iter().flatten().map(|c| c.to_bits()).collect::<Vec<_>>(),
            p2.iter().flatten().map(|c| c.to_bits()).collect::<Vec<_>>()
        );
        assert_eq!(o1, o2);
        assert_eq!((r1.0.to_bits(), r1.1), (r2.0.to_bits(), r2.1));
    }
}
