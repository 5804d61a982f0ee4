//! A terrain-aware lower-bound metric for the sortie bound (issue #16): a lower bound on the
//! length of every continuous path that stays where the ground is not above the ceiling less
//! the clearance, from one point (or disk) to another.
//!
//! **Free region.** Let `L = ceiling - clearance`. A point is *unsafe* when its ground height
//! is above `L` or unknown (outside the coverage or over a void: the checks reject flight
//! there, [`Terrain::rises_above_on_segment`]). The region is covered by a grid of closed
//! squares ("blocks") of side `h`. A block is **blocked** when the lowest DEM post of every
//! DEM cell that can meet it is above `L` ([`dem_min_in_rect`]): under bilinear interpolation
//! of the posts (the DEM's `height`), every point of a cell is at least its lowest corner post,
//! so every point of a blocked block is unsafe. All other blocks are *free*, so the free
//! region `F` (the safe points of the grid's rectangle) lies in the union of the free blocks.
//! The grid has a ring of blocks around the rectangle that are all marked free: a path that
//! leaves the rectangle is projected onto it (the projection onto a closed convex set does not
//! lengthen a path; the points it moves land on the ring), so paths leaving the rectangle are
//! covered too.
//!
//! **Graph.** Each free block `b` is joined to every free block `c` at Chebyshev offset
//! `(dx, dy)` with `max(|dx|, |dy|)` equal to `R` or `R + 1` ([`REACH`] = `R`) that is connected
//! to `b` through free blocks (8-connected: closed squares that touch) inside `b`'s window of
//! offsets up to `R + 1`, by an edge of weight
//! `h max(R, sqrt(max(0, |dx| - 1)^2 + max(0, |dy| - 1)^2))`.
//!
//! **Claim.** Any continuous path in `F` from a point of free block `s` to a point of free
//! block `t` is at least as long as `D(s, t)`: the least, over the blocks `u` at offset at most
//! `R + 1` from `t` and connected to it in `u`'s window, of the Dijkstra distance from `s` to
//! `u` plus the least distance between the squares `u` and `t` ([`TerrainMetric::least`]).
//! *Proof.* Put `b_0 = s` and `t_0 = 0`. Given the breakpoint `t_i` in block `b_i`, let
//! `t_{i+1}` be the first time after `t_i` that the path reaches the boundary of the union of
//! the blocks at Chebyshev offset `<= R` from `b_i` (its "R-box"), and `b_{i+1}` a free block
//! holding that point (one exists: the point is in `F`). The blocks that hold a point of the
//! R-box's boundary are at offset `R` or `R + 1` from `b_i`; the piece between the two
//! breakpoints stays in the closed R-box, every point of which lies in a block of `b_i`'s
//! window, and it is a path in `F`, so in the union of the window's free blocks: `b_{i+1}` is
//! connected to `b_i` there, and `b_i b_{i+1}` is an edge. The piece joins a point of `b_i` to
//! a point of the R-box's boundary, which is at Chebyshev distance `R h` (so at Euclidean
//! distance at least `R h`) from every point of `b_i`, and to a point of `b_{i+1}`: it is
//! at least `R h` and at least the squares' least distance, the edge's weight. The last piece,
//! which never reaches the boundary of the R-box of the last breakpoint's block `u`, ends in
//! `t`, a block of `u`'s window connected to `u` in it; it is at least the squares' least
//! distance. Each piece but the last is at least `R h > 0` long, so a path of finite length has
//! finitely many. Summing, the path is at least `D(s, t)`. With several sources and targets
//! (the blocks meeting a disk of radius `Rc` around a checkpoint, or the blocks holding home),
//! the multi-source value is at most the one between the blocks that hold the actual end
//! points, so it bounds every path in `F` between a point of one disk and a point of the other.
//! The discretisation costs at most a factor `R / (R + 1)` on a straight run (a piece of
//! `R + 1` blocks counts `R h`), and obstacles smaller than the window (`(2R + 3) h`) are
//! only seen as far as they disconnect it.
//!
//! So a sortie, which flies in `F` at or below the ceiling, flies at least the terrain distance
//! between home and its closest approach to a checkpoint (`Rc` disk), and between the closest
//! approaches to two checkpoints. The sortie bound takes the larger of it and the straight-line
//! disk metric on every pair where it is computed.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use rayon::prelude::*;

use crate::dem::LocalDem;
use crate::terrain::{Rect, Terrain};

/// `R`: a block is joined to the free blocks at Chebyshev offset at most `R + 1`.
pub const REACH: i64 = 16;
/// Most blocks in the grid (the block side grows until the rectangle fits).
pub const MAX_BLOCKS: usize = 40_000;
/// At most this many checkpoints get their own Dijkstra search (all pairs, and the Held-Karp
/// bound on the terrain metric); above it only the farthest [`FAR_SOURCES`] do.
pub const ALL_PAIRS_UP_TO: usize = 300;
/// The checkpoints farthest from home (by the terrain metric) that get their own search above
/// [`ALL_PAIRS_UP_TO`].
pub const FAR_SOURCES: usize = 64;

/// The block grid and its graph.
#[derive(Debug, Clone)]
pub struct TerrainMetric {
    /// South-west corner of block (0, 0) (the ring's), local metres.
    x0: f64,
    y0: f64,
    /// Block side, metres.
    h: f64,
    nx: usize,
    ny: usize,
    free: Vec<bool>,
    /// Breakpoint edges: offsets at Chebyshev distance `R` or `R + 1`, their weights and
    /// their bits in a window mask.
    nbr: Vec<(i64, i64, f64, usize)>,
    /// The last piece: every offset at Chebyshev distance at most `R + 1`, its weight and bit.
    last: Vec<(i64, i64, f64, usize)>,
    /// Per block, `words` words: the window blocks connected to it within the window.
    reach: Vec<u64>,
    words: usize,
    /// `R`, blocks.
    r: i64,
    /// Wall time of building the grid, seconds.
    pub build_s: f64,
}

/// Index tolerance of [`dem_min_in_rect`], posts: the corners' indices come from the tile's own
/// mapping, the image of a block (at most a few kilometres) is a parallelogram to within
/// `L^2 / (4 R_earth)` (under 0.1 m for 1 km), and [`LocalDem`]'s fast mapping in `height` is
/// within 0.02 m of the exact one: a quarter post (at least 2.5 m on any DEM of 10 m posts or
/// coarser) covers both with a wide margin.
pub const MAP_TOL: f64 = 0.25;

/// The least height of the DEM posts of every cell of `dem` that can meet the local rectangle
/// `r`, in metres: `Some(f64::NEG_INFINITY)` when one of them is a void, `None` when no tile
/// covers any part of it. For each tile, the fractional post indices of the rectangle's four
/// corners (through the tile's own mapping) span an index box; every cell that meets the
/// rectangle's image has its corner posts within that box widened by [`MAP_TOL`] posts and
/// rounded out to whole posts.
pub fn dem_min_in_rect(dem: &LocalDem, r: [f64; 4]) -> Option<f64> {
    let frame = dem.frame();
    let corners = [[r[0], r[1]], [r[2], r[1]], [r[0], r[3]], [r[2], r[3]]];
    let geo: Vec<(f64, f64)> = corners.iter().map(|&c| frame.to_geo(c)).collect();
    let mut best: Option<f64> = None;
    for t in dem.tiles().tiles() {
        let (mut c0, mut c1, mut r0, mut r1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for &(lat, lon) in &geo {
            let [c, rr] = t.index_of_geo(lat, lon);
            c0 = c0.min(c);
            c1 = c1.max(c);
            r0 = r0.min(rr);
            r1 = r1.max(rr);
        }
        if !(c0.is_finite() && c1.is_finite() && r0.is_finite() && r1.is_finite()) {
            continue;
        }
        let (rows, cols) = (t.grid.rows as f64, t.grid.cols as f64);
        // The cells meeting the image have their posts at floor(min)..ceil(max) of the
        // corners' indices, widened by MAP_TOL posts for the mapping's error.
        let lo_c = (c0 - MAP_TOL).floor().max(0.0);
        let hi_c = (c1 + MAP_TOL).ceil().min(cols - 1.0);
        let lo_r = (r0 - MAP_TOL).floor().max(0.0);
        let hi_r = (r1 + MAP_TOL).ceil().min(rows - 1.0);
        if lo_c > hi_c || lo_r > hi_r {
            continue;
        }
        let mut m = f64::INFINITY;
        for row in lo_r as usize..=hi_r as usize {
            for col in lo_c as usize..=hi_c as usize {
                match t.grid.post(row, col) {
                    Some(v) => m = m.min(v * t.unit_to_m),
                    None => m = f64::NEG_INFINITY,
                }
            }
        }
        best = Some(best.map_or(m, |b: f64| b.min(m)));
    }
    best
}

impl TerrainMetric {
    /// The grid over `rect` (plus its free ring) with at most about [`MAX_BLOCKS`] blocks of
    /// side at least `min_side`; a block is blocked when `min_in(block)` (a lower bound on the
    /// ground height over the closed block, `None` = no coverage) is above `limit`.
    pub fn build(
        rect: Rect,
        min_side: f64,
        limit: f64,
        min_in: &(dyn Fn([f64; 4]) -> Option<f64> + Sync),
    ) -> TerrainMetric {
        Self::build_with(rect, min_side, limit, min_in, MAX_BLOCKS, REACH)
    }

    /// [`TerrainMetric::build`] with at most about `max_blocks` blocks and `R = reach`
    /// (at least 1).
    pub fn build_with(
        rect: Rect,
        min_side: f64,
        limit: f64,
        min_in: &(dyn Fn([f64; 4]) -> Option<f64> + Sync),
        max_blocks: usize,
        reach: i64,
    ) -> TerrainMetric {
        let t0 = std::time::Instant::now();
        let reach = reach.max(1);
        let r_keep = reach;
        let (w, hgt) = (rect.width().max(1e-6), rect.height().max(1e-6));
        let h = (w * hgt / max_blocks.max(1) as f64)
            .sqrt()
            .max(min_side)
            .max(1e-6);
        let cx = (w / h).ceil() as usize;
        let cy = (hgt / h).ceil() as usize;
        let (nx, ny) = (cx + 2, cy + 2);
        let (x0, y0) = (rect.x_min - h, rect.y_min - h);
        let free: Vec<bool> = (0..nx * ny)
            .into_par_iter()
            .map(|k| {
                let (i, j) = (k % nx, k / nx);
                if i == 0 || j == 0 || i == nx - 1 || j == ny - 1 {
                    return true;
                }
                let r = [
                    x0 + i as f64 * h,
                    y0 + j as f64 * h,
                    x0 + (i + 1) as f64 * h,
                    y0 + (j + 1) as f64 * h,
                ];
                min_in(r).is_some_and(|m| m <= limit)
            })
            .collect();
        // Breakpoint edges: Chebyshev offset R or R + 1 (never shorter, else a chain of
        // touching blocks would cost nothing), weight at least R h (the piece runs from a
        // point of b_i to the boundary of its R-box); `last`: every offset up to R + 1.
        let mut nbr = Vec::new();
        let mut last = Vec::new();
        let q = reach + 1;
        let side = 2 * q + 1;
        for dy in -q..=q {
            for dx in -q..=q {
                let ex = (dx.abs() - 1).max(0) as f64;
                let ey = (dy.abs() - 1).max(0) as f64;
                let gap = (ex * ex + ey * ey).sqrt();
                let bit = ((dy + q) * side + dx + q) as usize;
                last.push((dx, dy, h * gap, bit));
                if dx.abs().max(dy.abs()) >= reach {
                    nbr.push((dx, dy, h * gap.max(reach as f64), bit));
                }
            }
        }
        // Which blocks of each free block's window its piece can reach: the free blocks
        // connected to it (8-connected: closed squares that touch) inside the window of
        // offsets up to R + 1 (every point of its closed R-box lies in one of those).
        let words = (side * side) as usize;
        let words = words.div_ceil(64);
        let reach: Vec<u64> = (0..nx * ny)
            .into_par_iter()
            .map(|k| {
                let mut mask = vec![0u64; words];
                if !free[k] {
                    return mask;
                }
                let (i, j) = ((k % nx) as i64, (k / nx) as i64);
                let ok = |dx: i64, dy: i64| {
                    let (a, b) = (i + dx, j + dy);
                    a >= 0
                        && b >= 0
                        && (a as usize) < nx
                        && (b as usize) < ny
                        && free[b as usize * nx + a as usize]
                };
                let idx = |dx: i64, dy: i64| ((dy + q) * side + dx + q) as usize;
                let mut stack = vec![(0i64, 0i64)];
                mask[idx(0, 0) / 64] |= 1 << (idx(0, 0) % 64);
                while let Some((x, y)) = stack.pop() {
                    for (ox, oy) in [
                        (1i64, 0i64),
                        (-1, 0),
                        (0, 1),
                        (0, -1),
                        (1, 1),
                        (1, -1),
                        (-1, 1),
                        (-1, -1),
                    ] {
                        let (a, b) = (x + ox, y + oy);
                        if a.abs() > q || b.abs() > q || !ok(a, b) {
                            continue;
                        }
                        let t = idx(a, b);
                        if mask[t / 64] & (1 << (t % 64)) == 0 {
                            mask[t / 64] |= 1 << (t % 64);
                            stack.push((a, b));
                        }
                    }
                }
                mask
            })
            .flatten()
            .collect();
        TerrainMetric {
            x0,
            y0,
            h,
            nx,
            ny,
            free,
            nbr,
            last,
            reach,
            words,
            r: r_keep,
            build_s: t0.elapsed().as_secs_f64(),
        }
    }

    /// The grid for `dem` over `rect` at the safety limit `limit` ([`dem_min_in_rect`]).
    pub fn for_dem(dem: &LocalDem, rect: Rect, limit: f64) -> TerrainMetric {
        Self::build(rect, dem.cell_size(), limit, &|r| dem_min_in_rect(dem, r))
    }

    /// `R`, blocks.
    pub fn reach(&self) -> usize {
        self.r as usize
    }
    /// Block side, metres.
    pub fn block_m(&self) -> f64 {
        self.h
    }
    /// Number of blocks (ring included).
    pub fn blocks(&self) -> usize {
        self.nx * self.ny
    }
    /// Number of free blocks.
    pub fn free_blocks(&self) -> usize {
        self.free.iter().filter(|&&f| f).count()
    }

    /// The free blocks that meet the closed disk of radius `r` around `p` (the block holding
    /// `p` and its neighbours when `r` is 0, since `p` may lie on a side). Points beyond the
    /// grid are clamped onto the ring (the projection of the proof).
    pub fn disk_blocks(&self, p: [f64; 2], r: f64) -> Vec<usize> {
        let (nx, ny, h) = (self.nx, self.ny, self.h);
        let xmax = self.x0 + nx as f64 * h;
        let ymax = self.y0 + ny as f64 * h;
        let p = [p[0].clamp(self.x0, xmax), p[1].clamp(self.y0, ymax)];
        let r = r.max(0.0);
        let i0 = (((p[0] - r - self.x0) / h).floor() as i64 - 1).max(0);
        let i1 = (((p[0] + r - self.x0) / h).floor() as i64 + 1).min(nx as i64 - 1);
        let j0 = (((p[1] - r - self.y0) / h).floor() as i64 - 1).max(0);
        let j1 = (((p[1] + r - self.y0) / h).floor() as i64 + 1).min(ny as i64 - 1);
        let mut out = Vec::new();
        for j in j0..=j1 {
            for i in i0..=i1 {
                let k = j as usize * nx + i as usize;
                if !self.free[k] {
                    continue;
                }
                let (bx0, by0) = (self.x0 + i as f64 * h, self.y0 + j as f64 * h);
                let ddx = (bx0 - p[0]).max(p[0] - (bx0 + h)).max(0.0);
                let ddy = (by0 - p[1]).max(p[1] - (by0 + h)).max(0.0);
                // A small tolerance keeps blocks whose side the point lies on.
                if (ddx * ddx + ddy * ddy).sqrt() <= r + 1e-9 * h.max(1.0) {
                    out.push(k);
                }
            }
        }
        out
    }

    /// Multi-source Dijkstra distances from `sources` to every block over the breakpoint edges
    /// (the distance to a target is then [`TerrainMetric::least`], which adds the last piece).
    pub fn distances(&self, sources: &[usize]) -> Vec<f64> {
        let (nx, ny) = (self.nx as i64, self.ny as i64);
        let mut g = vec![f64::INFINITY; self.nx * self.ny];
        let mut heap = BinaryHeap::new();
        for &s in sources {
            g[s] = 0.0;
            heap.push(Reverse((0u64, s)));
        }
        while let Some(Reverse((bits, k))) = heap.pop() {
            let d = f64::from_bits(bits);
            if d > g[k] {
                continue;
            }
            let (i, j) = ((k % self.nx) as i64, (k / self.nx) as i64);
            let mask = &self.reach[k * self.words..(k + 1) * self.words];
            for &(dx, dy, w, bit) in &self.nbr {
                if mask[bit / 64] & (1 << (bit % 64)) == 0 {
                    continue;
                }
                let (a, b) = (i + dx, j + dy);
                if a < 0 || b < 0 || a >= nx || b >= ny {
                    continue;
                }
                let q = b as usize * self.nx + a as usize;
                let nd = d + w;
                if nd < g[q] {
                    g[q] = nd;
                    heap.push(Reverse((nd.to_bits(), q)));
                }
            }
        }
        g
    }

    /// The lower bound from the sources of `g` to any of `targets`: the least `g[u] + w(u, t)`
    /// over the targets `t` and the blocks `u` at Chebyshev offset at most `R + 1` from `t`
    /// (the last piece of the proof). `+inf` when none is reached or there is none: then no
    /// safe path exists (callers fall back to the straight-line value).
    pub fn least(&self, g: &[f64], targets: &[usize]) -> f64 {
        let (nx, ny) = (self.nx as i64, self.ny as i64);
        let mut best = f64::INFINITY;
        for &t in targets {
            let (i, j) = ((t % self.nx) as i64, (t / self.nx) as i64);
            for &(dx, dy, w, bit) in &self.last {
                let (a, b) = (i + dx, j + dy);
                if a < 0 || b < 0 || a >= nx || b >= ny {
                    continue;
                }
                let u = b as usize * self.nx + a as usize;
                // t must be connected to u within u's window: the mirrored offset.
                let back = self.last.len() - 1 - bit;
                let mask = &self.reach[u * self.words..(u + 1) * self.words];
                if mask[back / 64] & (1 << (back % 64)) == 0 {
                    continue;
                }
                let v = g[u] + w;
                if v < best {
                    best = v;
                }
            }
        }
        best
    }
}

/// Terrain lower bounds on the flown distances the sortie bound uses.
#[derive(Debug, Clone)]
pub struct TerrainDistances {
    /// Per checkpoint: from home to the checkpoint's `Rc` disk, metres (0 where unknown).
    pub home: Vec<f64>,
    /// Row-major `n x n`: between the `Rc` disks of two checkpoints, metres; 0 where not
    /// computed.
    pub pair: Vec<f64>,
    /// True when every pair was computed (the Held-Karp bound then uses it).
    pub all_pairs: bool,
    /// Checkpoints that had their own search.
    pub sources: usize,
    /// Blocks in the grid, and its side in metres.
    pub blocks: usize,
    /// Free blocks.
    pub free_blocks: usize,
    /// Block side, metres.
    pub block_m: f64,
    /// `R`, blocks.
    pub reach: usize,
    /// Wall time: grid, searches (seconds).
    pub build_s: f64,
    /// Wall time of the Dijkstra searches, seconds.
    pub search_s: f64,
}

/// Cap on an unreachable distance (no safe path: the plan would have failed; keep the bound
/// finite and still valid by using the straight-line value instead).
fn finite_or_zero(d: f64) -> f64 {
    if d.is_finite() {
        d
    } else {
        0.0
    }
}

/// The terrain distances for `checkpoints` and `home` with camera radius `rc` on `metric`.
pub fn terrain_distances(
    metric: &TerrainMetric,
    checkpoints: &[[f64; 2]],
    home: [f64; 2],
    rc: f64,
) -> TerrainDistances {
    let t0 = std::time::Instant::now();
    let n = checkpoints.len();
    let disks: Vec<Vec<usize>> = checkpoints
        .par_iter()
        .map(|&c| metric.disk_blocks(c, rc))
        .collect();
    let hg = metric.distances(&metric.disk_blocks(home, 0.0));
    let home_d: Vec<f64> = disks
        .iter()
        .map(|t| finite_or_zero(metric.least(&hg, t)))
        .collect();
    let all_pairs = n <= ALL_PAIRS_UP_TO;
    let sources: Vec<usize> = if all_pairs {
        (0..n).collect()
    } else {
        let mut by: Vec<usize> = (0..n).collect();
        by.sort_by(|&a, &b| home_d[b].total_cmp(&home_d[a]).then(a.cmp(&b)));
        by.truncate(FAR_SOURCES);
        by
    };
    let rows: Vec<(usize, Vec<f64>)> = sources
        .par_iter()
        .map(|&a| {
            let g = metric.distances(&disks[a]);
            (
                a,
                disks
                    .iter()
                    .map(|t| finite_or_zero(metric.least(&g, t)))
                    .collect(),
            )
        })
        .collect();
    let mut pair = vec![0.0; n * n];
    for (a, row) in rows {
        for (b, &d) in row.iter().enumerate() {
            let v = d.max(pair[a * n + b]);
            pair[a * n + b] = v;
            pair[b * n + a] = v;
        }
    }
    for a in 0..n {
        pair[a * n + a] = 0.0;
    }
    TerrainDistances {
        home: home_d,
        pair,
        all_pairs,
        sources: sources.len(),
        blocks: metric.blocks(),
        free_blocks: metric.free_blocks(),
        block_m: metric.block_m(),
        reach: metric.reach(),
        build_s: metric.build_s,
        search_s: t0.elapsed().as_secs_f64(),
    }
}

/// The terrain distances of a plan: the grid over the planner's domain
/// ([`plan::ga::domain`](crate::plan::ga::domain), any rectangle is valid) at the safety limit
/// `ceiling - clearance`, the camera radius of `settings`.
pub fn for_plan(
    dem: &LocalDem,
    checkpoints: &[[f64; 2]],
    home: [f64; 2],
    settings: &crate::plan::Settings,
) -> TerrainDistances {
    let mut all = checkpoints.to_vec();
    all.push(home);
    let rect = crate::plan::ga::domain(dem, &all, settings);
    let metric = TerrainMetric::for_dem(dem, rect, settings.ceiling - settings.clearance);
    terrain_distances(&metric, checkpoints, home, settings.radius)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64;

    fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Rect {
        Rect {
            x_min: x0,
            y_min: y0,
            x_max: x1,
            y_max: y1,
        }
    }

    #[test]
    fn wall_with_one_gap_forces_the_detour_and_stays_below_it() {
        // A wall x in [4900, 5100] across the whole rectangle [0, 10000]^2 except the gap
        // y in [9000, 9500]; ground 1000 m on the wall, 0 elsewhere (and outside the
        // rectangle, as the metric assumes), limit 500. From A = (2000, 5000) to
        // B = (8000, 5000) the true shortest safe path runs by the gap's lower corners:
        // A -> (4900, 9000) -> (5100, 9000) -> B (10.08 km; round the wall's ends 11.76 km).
        let wall = |r: [f64; 4]| -> Option<f64> {
            let in_wall_x = r[0] >= 4900.0 && r[2] <= 5100.0;
            let clear_of_gap = r[1] > 9500.0 || r[3] < 9000.0;
            Some(if in_wall_x && clear_of_gap {
                1000.0
            } else {
                0.0
            })
        };
        let m = TerrainMetric::build(rect(0.0, 0.0, 10_000.0, 10_000.0), 1.0, 500.0, &wall);
        assert!(m.blocks() <= 41_000, "{}", m.blocks());
        let (a, b) = ([2000.0, 5000.0], [8000.0, 5000.0]);
        let g = m.distances(&m.disk_blocks(a, 0.0));
        let d = m.least(&g, &m.disk_blocks(b, 0.0));
        let leg = |p: [f64; 2], q: [f64; 2]| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
        let truth = leg(a, [4900.0, 9000.0]) + 200.0 + leg([5100.0, 9000.0], b);
        assert!(
            d <= truth,
            "metric {d} above the true shortest path {truth}"
        );
        // Clearly above the straight line (6 km): the wall is seen.
        assert!(d > 6000.0 * 1.2, "metric {d} not above the straight line");
        assert!(d > 0.75 * truth, "metric {d} vs truth {truth}");
        // With the gap closed the way is round the wall's end (through the free ring).
        let closed = |r: [f64; 4]| -> Option<f64> {
            Some(if r[0] >= 4900.0 && r[2] <= 5100.0 {
                1000.0
            } else {
                0.0
            })
        };
        let m = TerrainMetric::build(rect(0.0, 0.0, 10_000.0, 10_000.0), 1.0, 500.0, &closed);
        let g = m.distances(&m.disk_blocks(a, 0.0));
        let d2 = m.least(&g, &m.disk_blocks(b, 0.0));
        let around = leg(a, [4900.0, 10_000.0]) + 200.0 + leg([5100.0, 10_000.0], b);
        assert!(d2 <= around + 1e-6, "{d2} vs {around}");
        assert!(d2 > 0.75 * around, "{d2} vs {around}");
        // A camera radius only shortens it: the disks' distance is at most the points' less
        // nothing, and at least the points' less both radii.
        let ga = m.distances(&m.disk_blocks(a, 300.0));
        let d3 = m.least(&ga, &m.disk_blocks(b, 300.0));
        assert!(
            d3 <= d2 && d3 >= d2 - 600.0 - 2.0 * 1.5 * m.block_m(),
            "{d3} {d2}"
        );
    }

    /// Shortest path between two free cell centres on a grid of unit cells, through moves
    /// that stay in the union of closed free cells: 8 neighbours, a diagonal only when both
    /// side cells are free (the segment then lies in the 2 x 2 free cells), plus knight moves
    /// (1, 2) when the four cells they cross are free. Every such path is a real path in the
    /// free region, so its length is at least the true shortest one.
    fn grid_truth(free: &[bool], w: usize, hgt: usize, s: usize, t: usize) -> f64 {
        let mut g = vec![f64::INFINITY; w * hgt];
        let mut heap = BinaryHeap::new();
        g[s] = 0.0;
        heap.push(Reverse((0u64, s)));
        let ok = |i: i64, j: i64| {
            i >= 0 && j >= 0 && i < w as i64 && j < hgt as i64 && free[j as usize * w + i as usize]
        };
        while let Some(Reverse((bits, k))) = heap.pop() {
            let d = f64::from_bits(bits);
            if d > g[k] {
                continue;
            }
            let (i, j) = ((k % w) as i64, (k / w) as i64);
            for dj in -2i64..=2 {
                for di in -2i64..=2 {
                    if (di, dj) == (0, 0) || di.abs() == 2 && dj.abs() == 2 {
                        continue;
                    }
                    let (a, b) = (i + di, j + dj);
                    if !ok(a, b) {
                        continue;
                    }
                    // Cells the segment between centres passes through (a superset).
                    let (lo_i, hi_i) = (i.min(a), i.max(a));
                    let (lo_j, hi_j) = (j.min(b), j.max(b));
                    let all = (lo_j..=hi_j).all(|y| (lo_i..=hi_i).all(|x| ok(x, y)));
                    if !all {
                        continue;
                    }
                    let q = b as usize * w + a as usize;
                    let nd = d + ((di * di + dj * dj) as f64).sqrt();
                    if nd < g[q] {
                        g[q] = nd;
                        heap.push(Reverse((nd.to_bits(), q)));
                    }
                }
            }
        }
        g[t]
    }

    #[test]
    fn metric_never_exceeds_a_real_path_on_random_grids() {
        let mut rng = Pcg64::seed_from_u64(16);
        let mut compared = 0;
        let mut above_straight = 0;
        let mut far = 0;
        for case in 0..60 {
            let (w, hgt) = (rng.random_range(6..30usize), rng.random_range(6..30usize));
            let p = rng.random_range(0.1..0.5);
            let free: Vec<bool> = (0..w * hgt).map(|_| !rng.random_bool(p)).collect();
            // Lower bound on the ground over a rectangle: 0 if it meets a free cell (closed
            // cells, so touching counts), else 1000 (blocked cells are fully unsafe).
            let fr = free.clone();
            let min_in = move |r: [f64; 4]| -> Option<f64> {
                let i0 = (r[0].floor() as i64 - 1).max(0);
                let i1 = (r[2].ceil() as i64).min(w as i64 - 1);
                let j0 = (r[1].floor() as i64 - 1).max(0);
                let j1 = (r[3].ceil() as i64).min(hgt as i64 - 1);
                let mut m = None;
                for j in j0..=j1 {
                    for i in i0..=i1 {
                        // Cell (i, j) is [i, i+1] x [j, j+1]: does it meet r?
                        let meets = (i as f64) <= r[2]
                            && (i + 1) as f64 >= r[0]
                            && (j as f64) <= r[3]
                            && (j + 1) as f64 >= r[1];
                        if meets {
                            let v = if fr[j as usize * w + i as usize] {
                                0.0
                            } else {
                                1000.0
                            };
                            m = Some(m.map_or(v, |x: f64| x.min(v)));
                        }
                    }
                }
                m
            };
            // Blocks of one cell, or of a cell and a half (not aligned with the cells).
            let side = if case % 2 == 0 { 1.0 } else { 1.5 };
            let m =
                TerrainMetric::build(rect(0.0, 0.0, w as f64, hgt as f64), side, 500.0, &min_in);
            let cells: Vec<usize> = (0..w * hgt).filter(|&k| free[k]).collect();
            if cells.len() < 2 {
                continue;
            }
            for _ in 0..6 {
                let s = cells[rng.random_range(0..cells.len())];
                let t = cells[rng.random_range(0..cells.len())];
                let truth = grid_truth(&free, w, hgt, s, t);
                let c = |k: usize| [(k % w) as f64 + 0.5, (k / w) as f64 + 0.5];
                let g = m.distances(&m.disk_blocks(c(s), 0.0));
                let d = m.least(&g, &m.disk_blocks(c(t), 0.0));
                if truth.is_finite() {
                    assert!(
                        d <= truth + 1e-9,
                        "case {case}: metric {d} above a real path {truth} ({s} -> {t})"
                    );
                    compared += 1;
                    let straight =
                        ((c(s)[0] - c(t)[0]).powi(2) + (c(s)[1] - c(t)[1]).powi(2)).sqrt();
                    // Beyond one edge's reach the metric is not trivial: at least the
                    // straight line's share R / (R + 1) less the blocks at both ends.
                    if straight > 12.0 && d >= straight * 0.8 - 3.0 * side {
                        above_straight += 1;
                    }
                    if straight > 12.0 {
                        far += 1;
                    }
                }
            }
        }
        assert!(compared > 200, "{compared}");
        // The metric is not trivially small (a zero metric would pass the first check).
        assert!(
            far > 20 && above_straight == far,
            "{above_straight} of {far}"
        );
    }
}
