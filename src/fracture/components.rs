//! Connected components of the cracking shell (paper 4.3: "connectivity
//! components ... in linear time"): a label per triangle, triangles being
//! connected when they share a vertex. Built once in linear time, then kept
//! up to date after each vertex split: only the component of the split
//! vertex can fall apart, and a bidirectional search from the two sides of
//! the split stops as soon as the sides meet (still one piece) or one side
//! runs out (that side is a new fragment), so its cost is bounded by twice
//! the smaller side when the piece breaks off.

use serde::Serialize;

/// Component labels of the triangles.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Components {
    /// Per triangle, its component.
    pub label: Vec<u32>,
    /// Number of components (labels are 0..count).
    pub count: u32,
    #[serde(skip)]
    mark: [Vec<u32>; 2],
    #[serde(skip)]
    epoch: u32,
}

impl Components {
    /// Labels of `tris` with per-vertex incidence `vert_tris`, in linear time.
    pub fn new(tris: &[[u32; 3]], vert_tris: &[Vec<u32>]) -> Components {
        let n = tris.len();
        let mut label = vec![u32::MAX; n];
        let mut count = 0;
        let mut stack = vec![];
        for s in 0..n {
            if label[s] != u32::MAX {
                continue;
            }
            label[s] = count;
            stack.push(s as u32);
            while let Some(t) = stack.pop() {
                for &v in &tris[t as usize] {
                    for &u in &vert_tris[v as usize] {
                        if label[u as usize] == u32::MAX {
                            label[u as usize] = count;
                            stack.push(u);
                        }
                    }
                }
            }
            count += 1;
        }
        Components { label, count, mark: [vec![0; n], vec![0; n]], epoch: 0 }
    }

    /// Updates the labels after the triangles of vertex `v` were divided
    /// between `v` and its new copy `nv`.
    pub fn after_split(&mut self, tris: &[[u32; 3]], vert_tris: &[Vec<u32>], v: u32, nv: u32) {
        let (sa, sb) = (&vert_tris[nv as usize], &vert_tris[v as usize]);
        if sa.is_empty() || sb.is_empty() {
            return;
        }
        for m in &mut self.mark {
            m.resize(tris.len(), 0);
        }
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            for m in &mut self.mark {
                m.iter_mut().for_each(|x| *x = 0);
            }
            self.epoch = 1;
        }
        let e = self.epoch;
        let mut visited: [Vec<u32>; 2] = [sa.clone(), sb.clone()];
        let mut head = [0usize; 2];
        for side in 0..2 {
            for &t in &visited[side] {
                self.mark[side][t as usize] = e;
            }
        }
        loop {
            for side in 0..2 {
                if head[side] == visited[side].len() {
                    // This side is cut off: it becomes a new component.
                    let id = self.count;
                    self.count += 1;
                    for &t in &visited[side] {
                        self.label[t as usize] = id;
                    }
                    return;
                }
                let t = visited[side][head[side]];
                head[side] += 1;
                for &p in &tris[t as usize] {
                    for &u in &vert_tris[p as usize] {
                        let uu = u as usize;
                        if self.mark[1 - side][uu] == e {
                            return; // the sides meet: still one piece
                        }
                        if self.mark[side][uu] != e {
                            self.mark[side][uu] = e;
                            visited[side].push(u);
                        }
                    }
                }
            }
        }
    }

    /// Triangles of each component, in triangle order.
    pub fn groups(&self) -> Vec<Vec<u32>> {
        let mut g = vec![vec![]; self.count as usize];
        for (t, &l) in self.label.iter().enumerate() {
            g[l as usize].push(t as u32);
        }
        g
    }
}
