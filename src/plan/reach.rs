//! Can a collision-free closed path exist at all? (A check beyond the paper, default mode.)
//!
//! The terrain over the design box is sampled on a regular grid; a grid node is *safe* when its
//! ground is at most `AL - Sd`. A closed path at altitude AL that never comes within Sd of the
//! ground can only join checkpoints lying in one 8-connected component of safe nodes. When they
//! do not, no amount of optimisation helps, and the smallest ceiling that would connect them
//! (the bottleneck height of the grid, found by bisection) is reported.

use crate::terrain::{Rect, Terrain};

/// Heights of a regular grid over a box.
pub struct SafetyGrid {
    nx: usize,
    ny: usize,
    /// Ground per node (`+inf` outside the coverage or over voids).
    h: Vec<f64>,
    /// Node index of each checkpoint.
    cp: Vec<usize>,
    /// Grid spacing.
    pub step: f64,
}

impl SafetyGrid {
    /// Sample `terrain` over `domain` at about `step` spacing (coarser if the grid would exceed
    /// `max_nodes`). Each checkpoint's node takes the checkpoint's own ground when lower.
    pub fn new(
        terrain: &dyn Terrain,
        domain: Rect,
        checkpoints: &[[f64; 2]],
        step: f64,
        max_nodes: usize,
    ) -> Self {
        let mut step = step.max(1e-9);
        while ((domain.width() / step).ceil() + 1.0) * ((domain.height() / step).ceil() + 1.0)
            > max_nodes as f64
        {
            step *= 1.5;
        }
        let nx = (domain.width() / step).ceil() as usize + 1;
        let ny = (domain.height() / step).ceil() as usize + 1;
        let mut h = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            let y = (domain.y_min + j as f64 * step).min(domain.y_max);
            for i in 0..nx {
                let x = (domain.x_min + i as f64 * step).min(domain.x_max);
                h.push(terrain.height(x, y).unwrap_or(f64::INFINITY));
            }
        }
        let mut cp = Vec::with_capacity(checkpoints.len());
        for c in checkpoints {
            let i = (((c[0] - domain.x_min) / step).round().max(0.0) as usize).min(nx - 1);
            let j = (((c[1] - domain.y_min) / step).round().max(0.0) as usize).min(ny - 1);
            let k = j * nx + i;
            if let Some(g) = terrain.height(c[0], c[1]) {
                h[k] = h[k].min(g);
            }
            cp.push(k);
        }
        SafetyGrid {
            nx,
            ny,
            h,
            cp,
            step,
        }
    }

    /// The grid node nearest the point `p` (as a checkpoint's node is found).
    pub fn node(&self, p: [f64; 2], domain: &Rect) -> usize {
        let i = (((p[0] - domain.x_min) / self.step).round().max(0.0) as usize).min(self.nx - 1);
        let j = (((p[1] - domain.y_min) / self.step).round().max(0.0) as usize).min(self.ny - 1);
        j * self.nx + i
    }

    /// The safe component of every node at ground limit `limit` (`u32::MAX` for an unsafe
    /// node; 8-connected, as [`Self::components`]) and the node count of each component.
    pub fn labels(&self, limit: f64) -> (Vec<u32>, Vec<usize>) {
        let n = self.nx * self.ny;
        let mut label = vec![u32::MAX; n];
        let mut sizes = Vec::new();
        let mut stack = Vec::new();
        for start in 0..n {
            if self.h[start] > limit || label[start] != u32::MAX {
                continue;
            }
            let id = sizes.len() as u32;
            let mut count = 0;
            label[start] = id;
            stack.push(start);
            while let Some(k) = stack.pop() {
                count += 1;
                for q in self.around(k) {
                    if label[q] == u32::MAX && self.h[q] <= limit {
                        label[q] = id;
                        stack.push(q);
                    }
                }
            }
            sizes.push(count);
        }
        (label, sizes)
    }

    /// The (up to 8) nodes next to node `k`.
    pub fn around(&self, k: usize) -> impl Iterator<Item = usize> + '_ {
        let (i, j) = ((k % self.nx) as i64, (k / self.nx) as i64);
        (-1..=1i64)
            .flat_map(move |dj| (-1..=1i64).map(move |di| (i + di, j + dj)))
            .filter(move |&(a, b)| {
                (a, b) != (i, j) && a >= 0 && b >= 0 && a < self.nx as i64 && b < self.ny as i64
            })
            .map(move |(a, b)| b as usize * self.nx + a as usize)
    }

    /// Label of the safe component of every checkpoint at ground limit `limit` (`None` for a
    /// checkpoint whose own node is unsafe).
    pub fn components(&self, limit: f64) -> Vec<Option<u32>> {
        let n = self.nx * self.ny;
        let mut label = vec![u32::MAX; n];
        let mut stack = Vec::new();
        let mut next = 0u32;
        let mut out = Vec::with_capacity(self.cp.len());
        for &start in &self.cp {
            if self.h[start] > limit {
                out.push(None);
                continue;
            }
            if label[start] == u32::MAX {
                label[start] = next;
                stack.push(start);
                while let Some(k) = stack.pop() {
                    let (i, j) = ((k % self.nx) as i64, (k / self.nx) as i64);
                    for dj in -1..=1i64 {
                        for di in -1..=1i64 {
                            let (a, b) = (i + di, j + dj);
                            if a < 0 || b < 0 || a >= self.nx as i64 || b >= self.ny as i64 {
                                continue;
                            }
                            let q = b as usize * self.nx + a as usize;
                            if label[q] == u32::MAX && self.h[q] <= limit {
                                label[q] = next;
                                stack.push(q);
                            }
                        }
                    }
                }
                next += 1;
            }
            out.push(Some(label[start]));
        }
        out
    }

    /// True when every checkpoint lies in one safe component at ground limit `limit`.
    pub fn connected(&self, limit: f64) -> bool {
        let c = self.components(limit);
        c.first()
            .copied()
            .flatten()
            .is_some_and(|first| c.iter().all(|l| *l == Some(first)))
    }

    /// Checkpoints outside the largest safe component holding a checkpoint, at `limit`.
    pub fn cut_off(&self, limit: f64) -> Vec<usize> {
        let c = self.components(limit);
        let mut counts: Vec<(u32, usize)> = Vec::new();
        for l in c.iter().flatten() {
            match counts.iter_mut().find(|(k, _)| k == l) {
                Some((_, n)) => *n += 1,
                None => counts.push((*l, 1)),
            }
        }
        let main = counts.iter().max_by_key(|(_, n)| *n).map(|(k, _)| *k);
        (0..c.len())
            .filter(|&i| c[i] != main || main.is_none())
            .collect()
    }

    /// The lowest ground limit (to `tol`) at which every checkpoint is connected, if any.
    pub fn bottleneck(&self, from: f64, tol: f64) -> Option<f64> {
        let top = self
            .h
            .iter()
            .copied()
            .filter(|h| h.is_finite())
            .fold(from, f64::max);
        if !self.connected(top) {
            return None;
        }
        let (mut lo, mut hi) = (from, top);
        while hi - lo > tol {
            let mid = 0.5 * (lo + hi);
            if self.connected(mid) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        Some(hi)
    }
}
