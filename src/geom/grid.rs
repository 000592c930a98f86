//! A uniform grid with spatial hashing (Teschner et al. 2003, "Optimized
//! spatial hashing for collision detection of deformable objects"): items are
//! boxes, entered in every cell their box covers; cells hash into a table
//! twice the number of entries, bucketed by counting sort (no per-cell
//! allocation). Rebuilding is O(n); a query visits the cells its box covers.

use super::Aabb;

/// A spatial hash of boxes.
#[derive(Debug, Clone)]
pub struct Grid {
    inv_cell: f64,
    mask: usize,
    start: Vec<u32>,
    items: Vec<u32>,
    boxes: Vec<Aabb>,
}

/// De-duplication stamps for [`Grid::query`] (an item spans several cells).
#[derive(Debug, Clone, Default)]
pub struct Stamps {
    seen: Vec<u32>,
    now: u32,
}

impl Stamps {
    fn next(&mut self, n: usize) -> u32 {
        if self.seen.len() < n {
            self.seen.resize(n, 0);
        }
        self.now = self.now.wrapping_add(1);
        if self.now == 0 {
            self.seen.iter_mut().for_each(|s| *s = 0);
            self.now = 1;
        }
        self.now
    }
}

#[inline]
fn hash(i: i64, j: i64, k: i64, mask: usize) -> usize {
    ((i.wrapping_mul(73_856_093)) ^ (j.wrapping_mul(19_349_663)) ^ (k.wrapping_mul(83_492_791))) as usize
        & mask
}

impl Grid {
    /// A grid of cubic cells of edge `cell` metres over `boxes`.
    pub fn build(boxes: &[Aabb], cell: f64) -> Grid {
        let inv_cell = 1.0 / cell;
        let range = |b: &Aabb| -> [i64; 6] {
            [
                (b.min[0] * inv_cell).floor() as i64,
                (b.min[1] * inv_cell).floor() as i64,
                (b.min[2] * inv_cell).floor() as i64,
                (b.max[0] * inv_cell).floor() as i64,
                (b.max[1] * inv_cell).floor() as i64,
                (b.max[2] * inv_cell).floor() as i64,
            ]
        };
        let mut entries = 0usize;
        for b in boxes {
            let r = range(b);
            entries += ((r[3] - r[0] + 1) * (r[4] - r[1] + 1) * (r[5] - r[2] + 1)) as usize;
        }
        let size = (2 * entries.max(1)).next_power_of_two();
        let mask = size - 1;
        let mut start = vec![0u32; size + 1];
        let cells = |r: &[i64; 6], f: &mut dyn FnMut(usize)| {
            for i in r[0]..=r[3] {
                for j in r[1]..=r[4] {
                    for k in r[2]..=r[5] {
                        f(hash(i, j, k, mask));
                    }
                }
            }
        };
        for b in boxes {
            cells(&range(b), &mut |h| start[h + 1] += 1);
        }
        for h in 0..size {
            start[h + 1] += start[h];
        }
        let mut fill = start.clone();
        let mut items = vec![0u32; entries];
        for (it, b) in boxes.iter().enumerate() {
            cells(&range(b), &mut |h| {
                items[fill[h] as usize] = it as u32;
                fill[h] += 1;
            });
        }
        Grid { inv_cell, mask, start, items, boxes: boxes.to_vec() }
    }

    /// Calls `f(i)` once for every item whose box (as built) overlaps `q`.
    pub fn query(&self, q: &Aabb, stamps: &mut Stamps, mut f: impl FnMut(u32)) {
        let s = stamps.next(self.boxes.len());
        let lo = [
            (q.min[0] * self.inv_cell).floor() as i64,
            (q.min[1] * self.inv_cell).floor() as i64,
            (q.min[2] * self.inv_cell).floor() as i64,
        ];
        let hi = [
            (q.max[0] * self.inv_cell).floor() as i64,
            (q.max[1] * self.inv_cell).floor() as i64,
            (q.max[2] * self.inv_cell).floor() as i64,
        ];
        for i in lo[0]..=hi[0] {
            for j in lo[1]..=hi[1] {
                for k in lo[2]..=hi[2] {
                    let h = hash(i, j, k, self.mask);
                    for &it in &self.items[self.start[h] as usize..self.start[h + 1] as usize] {
                        let seen = &mut stamps.seen[it as usize];
                        if *seen != s {
                            *seen = s;
                            if self.boxes[it as usize].overlaps(q) {
                                f(it);
                            }
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn query_matches_brute_force() {
        let boxes: Vec<Aabb> = (0..500)
            .map(|i| {
                let x = ((i * 37) % 101) as f64 * 0.13 - 3.0;
                let y = ((i * 17) % 53) as f64 * 0.07;
                Aabb { min: [x, y, -0.1], max: [x + 0.2 + (i % 7) as f64 * 0.1, y + 0.3, 0.2] }
            })
            .collect();
        let g = Grid::build(&boxes, 0.25);
        let mut st = Stamps::default();
        for q in 0..80 {
            let x = q as f64 * 0.1 - 4.0;
            let qb = Aabb { min: [x, 0.5, 0.0], max: [x + 0.4, 1.5, 0.05] };
            let mut got = vec![];
            g.query(&qb, &mut st, |i| got.push(i));
            got.sort();
            let want: Vec<u32> =
                (0..boxes.len() as u32).filter(|&i| boxes[i as usize].overlaps(&qb)).collect();
            assert_eq!(got, want);
        }
    }
}
