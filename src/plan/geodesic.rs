//! Obstacle-aware distances between checkpoints (beyond the paper; issue #13).
//!
//! The straight-line distance between two checkpoints says nothing about the ridge between
//! them. This module measures the length of the shortest *safe* way at the flight altitude:
//!
//! 1. **Safe-cell map** ([`SafeMap`]): a [`CellMaxGrid`] over the design box (the highest DEM
//!    post of every terrain cell each grid cell touches, the rule of the planner's conservative
//!    f4, the mission build and `terraplan check`). A cell is free when that height is at most
//!    `AL - Sd` (one comparison, no tolerance: the rule of [`SafeMap::segment_safe`]).
//! 2. **One multi-target search per checkpoint** ([`Geodesic::new`]): Dijkstra on the
//!    8-connected grid of free cells (a diagonal step needs both side cells free, so every step
//!    between cell centres passes the segment test), stopped once the `k` nearest other
//!    checkpoints are reached (all of them for small N).
//! 3. **String pulling** ([`SafeMap::pull`]): each found grid path is shortened into straight
//!    segments from a vertex to the farthest later vertex it sees (the same segment test), so
//!    the distance is that of an any-angle safe polyline, not of the grid's staircase.
//!
//! A pair whose straight segment is safe needs no search: the segment is the shortest way there
//! is (in the full-matrix mode, `k >= n - 1`, and in [`Geodesic::refine`]), so a search only
//! runs for the pairs it cannot see straight, and stops once it has found those. Over open
//! ground or sea, where nearly every pair sees straight, this is what keeps a sortie's
//! ordering from flooding the whole map once per checkpoint (issue #16: at 1,000 points on
//! N22W160 those searches were half the planning time).
//!
//! Pairs beyond a checkpoint's `k` nearest get a lower bound (the straight distance, and the
//! search radius at which they were still not reached, divided by the 8-connected grid's worst
//! detour factor); [`Geodesic::refine`] computes such a pair exactly on demand (the ordering
//! does so for every pair its tour uses).

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};

use super::cache::CellMaxGrid;
use crate::geodesy::planar_dist as dist;
use crate::terrain::{Rect, Terrain};

/// The longest an 8-connected grid path can be relative to the straight line in free space
/// (`(sqrt 2 - 1) / sin 67.5` style octile bound: `1 / cos 22.5 deg`).
pub const OCTILE_FACTOR: f64 = 1.082_392_200_292_394;

/// Free cells of a [`CellMaxGrid`] at a ground limit `AL - Sd`.
pub struct SafeMap {
    grid: CellMaxGrid,
    limit: f64,
    free: Vec<bool>,
    nx: usize,
    ny: usize,
    /// Blocked cells were grown ([`Self::grown`]): segments must also keep to free cells.
    grown: bool,
    /// How far (metres) [`Self::attach`] may move a point out of a pocket onto the largest
    /// region of free cells ([`Self::with_reach`]); 0: never.
    reach: f64,
    /// Cells of the largest connected region of free cells, found on first use.
    main: std::sync::OnceLock<Vec<bool>>,
}

impl SafeMap {
    /// The safe-cell map over `domain` at `step` (coarser while there would be more than
    /// `max_cells` cells) for the ground limit `limit = AL - Sd`.
    pub fn new(
        terrain: &dyn Terrain,
        domain: Rect,
        step: f64,
        limit: f64,
        max_cells: usize,
    ) -> Self {
        Self::from_grid(CellMaxGrid::new(terrain, domain, step, max_cells), limit)
    }

    /// [`Self::new`] with the grid cut from `lattice` where it can be
    /// ([`CellMaxGrid::new_from`]).
    pub fn new_from(
        lattice: Option<&super::cache::CellMaxLattice>,
        terrain: &dyn Terrain,
        domain: Rect,
        step: f64,
        limit: f64,
        max_cells: usize,
    ) -> Self {
        Self::from_grid(
            CellMaxGrid::new_from(lattice, terrain, domain, step, max_cells),
            limit,
        )
    }

    /// The safe-cell map of an existing grid.
    pub fn from_grid(grid: CellMaxGrid, limit: f64) -> Self {
        let (nx, ny) = grid.dims();
        let mut free = vec![false; nx * ny];
        for j in 0..ny {
            for i in 0..nx {
                free[j * nx + i] = grid.value(i, j).is_some_and(|h| h <= limit);
            }
        }
        SafeMap {
            grid,
            limit,
            free,
            nx,
            ny,
            grown: false,
            reach: 0.0,
            main: std::sync::OnceLock::new(),
        }
    }

    /// The same map whose [`Self::attach`] moves a point whose cell lies in a pocket (free
    /// cells that the search cannot leave for the largest connected region of free cells) to
    /// the nearest cell of that region within `reach` metres of the point, when there is one.
    /// A checkpoint only has to be passed within the camera radius: with the radius as
    /// `reach`, one checkpoint in a hollow ringed by high ground no longer cuts the whole
    /// set's obstacle-aware ordering (issue #16: one such checkpoint of 1,000 on N22W160 threw
    /// the safe distances away for straight lines).
    pub fn with_reach(mut self, reach: f64) -> Self {
        self.reach = reach.max(0.0);
        self
    }

    /// Whether `p` lies in a free cell of the largest connected region of free cells.
    pub fn in_main_at(&self, p: [f64; 2]) -> bool {
        self.grid
            .cell_of(p)
            .is_some_and(|(i, j)| self.is_free(i, j) && self.in_main(j * self.nx + i))
    }

    /// The area the map's cells cover.
    pub fn domain(&self) -> Rect {
        let [x0, y0] = self.grid.origin();
        let s = self.grid.step();
        Rect {
            x_min: x0,
            y_min: y0,
            x_max: x0 + self.nx as f64 * s,
            y_max: y0 + self.ny as f64 * s,
        }
    }

    /// The way out of a pocket on this (finer) map: from `p` to the nearest point that lies
    /// in the largest free region of `coarse`, pulled taut over this map's free cells; `None`
    /// when this map has no free cell near `p` or no such point is reachable on it.
    pub fn escape_to(&self, coarse: &SafeMap, p: [f64; 2]) -> Option<Vec<[f64; 2]>> {
        let start = self.attach_own(p)?;
        let mut sc = Scratch::default();
        let mut end = None;
        dijkstra(self, start, &mut sc, &mut |k, _, _| {
            let hit = coarse.in_main_at(self.centre_of(k));
            if hit {
                end = Some(k);
            }
            hit
        });
        let end = end?;
        let grid = sc.cells_to(start, end);
        // Ends at the cell's centre `q` (the step from the last cell's centre to itself is
        // safe), which lies in `coarse`'s largest region.
        Some(leg_polyline(self, p, self.centre_of(end), &grid))
    }

    /// Whether cell `k` lies in the largest connected region of free cells (8-connected by the
    /// search's own steps).
    pub fn in_main(&self, k: usize) -> bool {
        self.main.get_or_init(|| {
            let n = self.free.len();
            let mut label = vec![u32::MAX; n];
            let (mut best, mut best_size) = (u32::MAX, 0usize);
            let mut stack = Vec::new();
            let mut nb = [(0usize, 0.0f64); 8];
            let mut next = 0u32;
            for s in 0..n {
                if !self.free[s] || label[s] != u32::MAX {
                    continue;
                }
                label[s] = next;
                stack.push(s);
                let mut size = 0usize;
                while let Some(c) = stack.pop() {
                    size += 1;
                    let m = self.neighbours(c, &mut nb);
                    for &(q, _) in &nb[..m] {
                        if label[q] == u32::MAX {
                            label[q] = next;
                            stack.push(q);
                        }
                    }
                }
                if size > best_size {
                    (best, best_size) = (next, size);
                }
                next += 1;
            }
            label.iter().map(|&l| l == best).collect()
        })[k]
    }

    /// The same map with every cell that touches a blocked cell (3 x 3) blocked too, so that
    /// its safe ways keep at least half a cell from high ground (checkpoints in a grown cell
    /// still attach to the nearest free one, [`Self::attach`]).
    pub fn grown(mut self) -> Self {
        let (nx, ny) = (self.nx, self.ny);
        let old = self.free.clone();
        for j in 0..ny {
            for i in 0..nx {
                if !old[j * nx + i] {
                    continue;
                }
                let ok = (j.saturating_sub(1)..(j + 2).min(ny))
                    .all(|b| (i.saturating_sub(1)..(i + 2).min(nx)).all(|a| old[b * nx + a]));
                self.free[j * nx + i] = ok;
            }
        }
        self.grown = true;
        self.main = std::sync::OnceLock::new();
        self
    }

    /// The ground limit `AL - Sd`.
    pub fn limit(&self) -> f64 {
        self.limit
    }

    /// The grid's cell step.
    pub fn step(&self) -> f64 {
        self.grid.step()
    }

    /// Cells along x and y.
    pub fn dims(&self) -> (usize, usize) {
        (self.nx, self.ny)
    }

    /// Cell `(i, j)` is free.
    pub fn is_free(&self, i: usize, j: usize) -> bool {
        self.free[j * self.nx + i]
    }

    /// Centre of cell index `k` (`j * nx + i`).
    pub fn centre_of(&self, k: usize) -> [f64; 2] {
        self.grid.centre(k % self.nx, k / self.nx)
    }

    /// The straight segment `a -> b` passes only over ground at most `AL - Sd` (every cell of
    /// the grid it touches); false when it leaves the grid or meets a void.
    pub fn segment_safe(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        let low = self
            .grid
            .max_on_segment(a, b)
            .is_some_and(|h| h <= self.limit);
        if !low || !self.grown {
            return low;
        }
        // A grown map: every cell met at a quarter-cell walk must be free as well.
        let len = dist(a, b);
        let steps = ((len / (0.25 * self.grid.step())).ceil() as usize).max(1);
        (0..=steps).all(|k| {
            let t = k as f64 / steps as f64;
            let q = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
            self.grid
                .cell_of(q)
                .is_some_and(|(i, j)| self.free[j * self.nx + i])
        })
    }

    /// The free cell a search from `p` starts at: `p`'s own cell when free, else the free cell
    /// with the nearest centre within 8 cells (a checkpoint whose own ground is safe may sit in
    /// a cell that touches higher ground); on a map [`Self::with_reach`], a cell in a pocket is
    /// traded for the nearest cell of the largest free region within the reach.
    pub fn attach(&self, p: [f64; 2]) -> Option<usize> {
        let own = self.attach_own(p)?;
        if self.reach <= 0.0 || self.in_main(own) {
            return Some(own);
        }
        // In a pocket: the nearest cell of the largest region within reach, if any.
        let (ci, cj) = self.grid.cell_of(p)?;
        let rings = (self.reach / self.step()).ceil() as i64 + 1;
        let mut best: Option<(f64, usize)> = None;
        for dj in -rings..=rings {
            for di in -rings..=rings {
                let (a, b) = (ci as i64 + di, cj as i64 + dj);
                if a < 0 || b < 0 || a >= self.nx as i64 || b >= self.ny as i64 {
                    continue;
                }
                let k = b as usize * self.nx + a as usize;
                if !self.free[k] || !self.in_main(k) {
                    continue;
                }
                let d = dist(self.centre_of(k), p);
                if d <= self.reach && best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, k));
                }
            }
        }
        Some(best.map_or(own, |(_, k)| k))
    }

    /// [`Self::attach`] without the move out of a pocket.
    fn attach_own(&self, p: [f64; 2]) -> Option<usize> {
        let (ci, cj) = self.grid.cell_of(p)?;
        if self.is_free(ci, cj) {
            return Some(cj * self.nx + ci);
        }
        let mut best: Option<(f64, usize)> = None;
        for r in 1..=8i64 {
            for dj in -r..=r {
                for di in -r..=r {
                    if di.abs() != r && dj.abs() != r {
                        continue;
                    }
                    let (a, b) = (ci as i64 + di, cj as i64 + dj);
                    if a < 0 || b < 0 || a >= self.nx as i64 || b >= self.ny as i64 {
                        continue;
                    }
                    let (a, b) = (a as usize, b as usize);
                    if !self.is_free(a, b) {
                        continue;
                    }
                    let c = self.grid.centre(a, b);
                    let d = dist(c, p);
                    let k = b * self.nx + a;
                    if best.is_none_or(|(bd, _)| d < bd) {
                        best = Some((d, k));
                    }
                }
            }
            if best.is_some() {
                break;
            }
        }
        best.map(|(_, k)| k)
    }

    /// The neighbours of cell `k` reachable in one step, with the step's length.
    #[inline]
    fn neighbours(&self, k: usize, out: &mut [(usize, f64); 8]) -> usize {
        let (nx, ny) = (self.nx as i64, self.ny as i64);
        let (i, j) = ((k % self.nx) as i64, (k / self.nx) as i64);
        let s = self.grid.step();
        let d = s * std::f64::consts::SQRT_2;
        let ok = |a: i64, b: i64| {
            a >= 0 && b >= 0 && a < nx && b < ny && self.free[(b * nx + a) as usize]
        };
        let mut m = 0;
        for (di, dj) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
            if ok(i + di, j + dj) {
                out[m] = (((j + dj) * nx + i + di) as usize, s);
                m += 1;
            }
        }
        for (di, dj) in [(1i64, 1i64), (1, -1), (-1, 1), (-1, -1)] {
            if ok(i + di, j + dj) && ok(i + di, j) && ok(i, j + dj) {
                out[m] = (((j + dj) * nx + i + di) as usize, d);
                m += 1;
            }
        }
        m
    }

    /// Shorten the polyline `pts` (consecutive points joined by safe segments) into straight
    /// safe segments: from each kept vertex to the farthest later vertex it sees (galloping,
    /// then bisection). The ends stay.
    pub fn pull(&self, pts: &[[f64; 2]]) -> Vec<[f64; 2]> {
        if pts.len() <= 2 {
            return pts.to_vec();
        }
        let last = pts.len() - 1;
        let mut out = vec![pts[0]];
        let mut i = 0;
        while i < last {
            let mut lo = i + 1;
            let mut step = 1;
            while lo + step <= last && self.segment_safe(pts[i], pts[lo + step]) {
                lo += step;
                step *= 2;
            }
            while step > 1 {
                step /= 2;
                if lo + step <= last && self.segment_safe(pts[i], pts[lo + step]) {
                    lo += step;
                }
            }
            out.push(pts[lo]);
            i = lo;
        }
        out
    }
}

/// Length of an open polyline.
pub fn polyline_length(p: &[[f64; 2]]) -> f64 {
    p.windows(2).map(|w| dist(w[0], w[1])).sum()
}

/// Length of a closed polyline (the last point joined back to the first).
pub fn closed_length(p: &[[f64; 2]]) -> f64 {
    let n = p.len();
    (0..n).map(|i| dist(p[i], p[(i + 1) % n])).sum()
}

/// A min-heap entry for `BinaryHeap` (smallest cost first, ties by index): the cost and the
/// cell. Shared by this Dijkstra and the detour's A*.
#[derive(PartialEq)]
pub(crate) struct Node(pub(crate) f64, pub(crate) usize);
impl Eq for Node {}
impl PartialOrd for Node {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Node {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}

/// Reusable search buffers (stamped, so a search costs what it touches, not the grid's size).
#[derive(Default)]
pub struct Scratch {
    g: Vec<f64>,
    pred: Vec<u32>,
    stamp: Vec<u32>,
    done: Vec<u32>,
    now: u32,
}

impl Scratch {
    fn reset(&mut self, cells: usize) {
        if self.stamp.len() != cells {
            self.g = vec![0.0; cells];
            self.pred = vec![0; cells];
            self.stamp = vec![0; cells];
            self.done = vec![0; cells];
            self.now = 0;
        }
        self.now = self.now.wrapping_add(1);
        if self.now == 0 {
            self.stamp.iter_mut().for_each(|s| *s = 0);
            self.done.iter_mut().for_each(|s| *s = 0);
            self.now = 1;
        }
    }
    fn cells_to(&self, start: usize, end: usize) -> Vec<usize> {
        let mut cells = vec![end];
        let mut k = end;
        while k != start {
            k = self.pred[k] as usize;
            cells.push(k);
        }
        cells.reverse();
        cells
    }
}

/// Grid distances (8-connected, cell-centre to cell-centre) from `start` to every cell, or
/// until `stop` says the search may end (given the cell just settled and its distance).
/// Returns the distance at which it ended (`+inf` when it ran out of cells).
fn dijkstra(
    map: &SafeMap,
    start: usize,
    sc: &mut Scratch,
    stop: &mut dyn FnMut(usize, f64, &Scratch) -> bool,
) -> f64 {
    sc.reset(map.free.len());
    let now = sc.now;
    let mut heap = BinaryHeap::new();
    sc.g[start] = 0.0;
    sc.stamp[start] = now;
    sc.pred[start] = start as u32;
    heap.push(Node(0.0, start));
    let mut nb = [(0usize, 0.0f64); 8];
    while let Some(Node(d, k)) = heap.pop() {
        if sc.done[k] == now {
            continue;
        }
        sc.done[k] = now;
        if stop(k, d, sc) {
            return d;
        }
        let m = map.neighbours(k, &mut nb);
        for &(q, w) in &nb[..m] {
            if sc.done[q] == now {
                continue;
            }
            let nd = d + w;
            if sc.stamp[q] != now || nd < sc.g[q] {
                sc.stamp[q] = now;
                sc.g[q] = nd;
                sc.pred[q] = k as u32;
                heap.push(Node(nd, q));
            }
        }
    }
    f64::INFINITY
}

/// Grid distance between two cells (for tests and checks); `None` when not connected.
pub fn grid_distance(map: &SafeMap, a: usize, b: usize) -> Option<f64> {
    let mut sc = Scratch::default();
    let mut found = None;
    dijkstra(map, a, &mut sc, &mut |k, d, _| {
        if k == b {
            found = Some(d);
            true
        } else {
            false
        }
    });
    found
}

/// Shortest safe distances between checkpoints and the polyline of every computed leg.
pub struct Geodesic {
    n: usize,
    pts: Vec<[f64; 2]>,
    /// Start cell of each checkpoint.
    cells: Vec<usize>,
    /// Row-major `n x n`: the pulled length for exact pairs, a lower bound otherwise
    /// (`+inf` when not connected at all).
    d: Vec<f64>,
    exact: Vec<bool>,
    /// The grid distance at which each checkpoint's search stopped (`+inf`: it saw all the
    /// cells it can reach, so an unreached pair is disconnected).
    radius: Vec<f64>,
    legs: HashMap<(u32, u32), Vec<[f64; 2]>>,
    step: f64,
    /// For a checkpoint cut off on the map but joined by a way out on a finer map
    /// ([`Self::join_by_escape`]): that way, from the checkpoint to the point its searches
    /// start from, which every leg of the checkpoint begins with.
    escape: Vec<Option<Vec<[f64; 2]>>>,
}

impl Geodesic {
    /// Distances between `pts` on `map`: one search per checkpoint to its `k` nearest others
    /// (by the search itself; `k >= n - 1` gives the full matrix). Fails with the index of the
    /// first checkpoint that has no free cell within 8 cells.
    pub fn new(map: &SafeMap, pts: &[[f64; 2]], k: usize) -> Result<Self, usize> {
        use rayon::prelude::*;
        let n = pts.len();
        let mut cells = Vec::with_capacity(n);
        for (i, p) in pts.iter().enumerate() {
            cells.push(map.attach(*p).ok_or(i)?);
        }
        let mut at: HashMap<usize, Vec<usize>> = HashMap::new();
        for (i, &c) in cells.iter().enumerate() {
            at.entry(c).or_default().push(i);
        }
        let k = k.min(n.saturating_sub(1));
        // The full matrix: the pairs that see each other straight are exact without a search
        // (row-major, both halves).
        let full = k + 1 >= n;
        let straight: Vec<bool> = if full {
            let upper: Vec<Vec<bool>> = (0..n)
                .into_par_iter()
                .map(|a| {
                    (a + 1..n)
                        .map(|b| map.segment_safe(pts[a], pts[b]))
                        .collect()
                })
                .collect();
            let mut s = vec![false; n * n];
            for (a, row) in upper.iter().enumerate() {
                for (j, &ok) in row.iter().enumerate() {
                    let b = a + 1 + j;
                    s[a * n + b] = ok;
                    s[b * n + a] = ok;
                }
            }
            s
        } else {
            Vec::new()
        };
        let sees = |a: usize, b: usize| full && straight[a * n + b];
        type Found = (f64, Vec<(usize, Vec<[f64; 2]>)>);
        let rows: Vec<Found> = (0..n)
            .into_par_iter()
            .map_init(Scratch::default, |sc, a| {
                let mut legs: Vec<(usize, Vec<[f64; 2]>)> = (0..n)
                    .filter(|&b| b != a && sees(a, b))
                    .map(|b| (b, vec![pts[a], pts[b]]))
                    .collect();
                // What the search must still find: k others, or (full) those not seen straight.
                let want = if full { n - 1 - legs.len() } else { k };
                if want == 0 {
                    // Every pair of this row is exact: no radius is needed for a bound.
                    return (0.0, legs);
                }
                let mut hits: Vec<(usize, usize)> = Vec::new();
                let mut seen = 0usize;
                let r = dijkstra(map, cells[a], sc, &mut |c, _, _| {
                    if let Some(list) = at.get(&c) {
                        for &b in list {
                            if b != a && !sees(a, b) {
                                hits.push((b, c));
                                seen += 1;
                            }
                        }
                    }
                    seen >= want
                });
                legs.extend(hits.into_iter().map(|(b, c)| {
                    let grid = sc.cells_to(cells[a], c);
                    (b, leg_polyline(map, pts[a], pts[b], &grid))
                }));
                (r, legs)
            })
            .collect();
        let mut g = Geodesic {
            n,
            pts: pts.to_vec(),
            cells,
            d: vec![f64::NAN; n * n],
            exact: vec![false; n * n],
            radius: rows.iter().map(|r| r.0).collect(),
            legs: HashMap::new(),
            step: map.step(),
            escape: vec![None; n],
        };
        for a in 0..n {
            g.d[a * n + a] = 0.0;
            g.exact[a * n + a] = true;
        }
        for (a, (_, legs)) in rows.into_iter().enumerate() {
            for (b, poly) in legs {
                g.offer(a, b, poly);
            }
        }
        for a in 0..n {
            for b in 0..n {
                if !g.exact[a * n + b] {
                    g.d[a * n + b] = g.lower_bound(a, b);
                }
            }
        }
        Ok(g)
    }

    /// Keep `poly` (from `a` to `b`) for the pair when it is the first or the shortest.
    fn offer(&mut self, a: usize, b: usize, poly: Vec<[f64; 2]>) {
        let n = self.n;
        let len = polyline_length(&poly);
        if self.exact[a * n + b] && self.d[a * n + b] <= len {
            return;
        }
        self.set_leg(a, b, len, poly);
    }

    /// Hold `len` as the pair's exact distance (both ways) and `poly` (from `a` to `b`) as its leg.
    fn set_leg(&mut self, a: usize, b: usize, len: f64, poly: Vec<[f64; 2]>) {
        let n = self.n;
        self.d[a * n + b] = len;
        self.d[b * n + a] = len;
        self.exact[a * n + b] = true;
        self.exact[b * n + a] = true;
        let (key, poly) = if a < b {
            ((a as u32, b as u32), poly)
        } else {
            let mut p = poly;
            p.reverse();
            ((b as u32, a as u32), p)
        };
        self.legs.insert(key, poly);
    }

    fn lower_bound(&self, a: usize, b: usize) -> f64 {
        let (ra, rb) = (self.radius[a], self.radius[b]);
        if ra.is_infinite() || rb.is_infinite() {
            // One of the two searches saw everything it can reach and not the other.
            return f64::INFINITY;
        }
        // The grid path is at most OCTILE_FACTOR times the pulled one (up to a cell at each end).
        let slack = 2.0 * std::f64::consts::SQRT_2 * 0.5 * self.step;
        let grid_lb = (ra.max(rb) / OCTILE_FACTOR - slack).max(0.0);
        dist(self.pts[a], self.pts[b]).max(grid_lb)
    }

    /// Number of checkpoints.
    pub fn len(&self) -> usize {
        self.n
    }

    /// True when there are no checkpoints.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The distance between `a` and `b` (exact or a lower bound; see [`Self::is_exact`]).
    pub fn dist(&self, a: usize, b: usize) -> f64 {
        self.d[a * self.n + b]
    }

    /// The row-major matrix of [`Self::dist`].
    pub fn matrix(&self) -> &[f64] {
        &self.d
    }

    /// True when the pair's distance is the pulled length of a found path.
    pub fn is_exact(&self, a: usize, b: usize) -> bool {
        self.exact[a * self.n + b]
    }

    /// The safe polyline from checkpoint `a` to `b` (its ends are the checkpoints, or the
    /// nearest free cell centre for a checkpoint whose own cell is not free), when computed.
    pub fn leg(&self, a: usize, b: usize) -> Option<Vec<[f64; 2]>> {
        if a == b {
            return Some(vec![self.pts[a]]);
        }
        let key = (a.min(b) as u32, a.max(b) as u32);
        let p = self.legs.get(&key)?;
        let mut p = p.clone();
        if a > b {
            p.reverse();
        }
        Some(p)
    }

    /// Compute the pair `a`, `b` exactly (a search from `a` to `b` alone); false when they are
    /// not connected.
    pub fn refine(&mut self, map: &SafeMap, a: usize, b: usize, sc: &mut Scratch) -> bool {
        if self.is_exact(a, b) {
            return self.dist(a, b).is_finite();
        }
        if map.segment_safe(self.pts[a], self.pts[b]) {
            // The straight segment is the shortest way there is.
            self.offer(a, b, vec![self.pts[a], self.pts[b]]);
            return true;
        }
        let (ca, cb) = (self.cells[a], self.cells[b]);
        let mut found = false;
        dijkstra(map, ca, sc, &mut |c, _, _| {
            found = c == cb;
            found
        });
        if !found {
            let n = self.n;
            self.d[a * n + b] = f64::INFINITY;
            self.d[b * n + a] = f64::INFINITY;
            self.exact[a * n + b] = true;
            self.exact[b * n + a] = true;
            return false;
        }
        let grid = sc.cells_to(ca, cb);
        let poly = self.compose(map, a, b, &grid);
        self.offer(a, b, poly);
        true
    }

    /// Length of checkpoint `a`'s way out ([`Self::join_by_escape`]; 0 without one).
    pub fn escape_length(&self, a: usize) -> f64 {
        self.escape[a].as_deref().map_or(0.0, polyline_length)
    }

    /// The point the searches of checkpoint `a` start from: the end of its way out
    /// ([`Self::join_by_escape`]) or the checkpoint.
    pub fn search_point(&self, a: usize) -> [f64; 2] {
        self.escape[a]
            .as_ref()
            .and_then(|e| e.last().copied())
            .unwrap_or(self.pts[a])
    }

    /// The leg from `a` to `b` along grid cells `grid` (from `a`'s start cell to `b`'s), with
    /// the ways out of either end.
    fn compose(&self, map: &SafeMap, a: usize, b: usize, grid: &[usize]) -> Vec<[f64; 2]> {
        let mid = leg_polyline(map, self.search_point(a), self.search_point(b), grid);
        if self.escape[a].is_none() && self.escape[b].is_none() {
            return mid;
        }
        let mut out: Vec<[f64; 2]> = Vec::with_capacity(mid.len() + 8);
        if let Some(e) = &self.escape[a] {
            out.extend_from_slice(e);
        }
        out.extend(mid);
        if let Some(e) = &self.escape[b] {
            out.extend(e.iter().rev());
        }
        out.dedup();
        out
    }

    /// Join checkpoint `a`, cut off on `map`, by `escape` (a safe way from it, found on a finer
    /// map, to a point in the map's largest free region): its searches start from the way's
    /// end, and its legs are the way followed by the map's leg from there; its `k` nearest
    /// others are computed exactly, the rest get lower bounds. False (nothing changed) when
    /// the way's end has no free cell on `map`.
    pub fn join_by_escape(
        &mut self,
        map: &SafeMap,
        a: usize,
        escape: Vec<[f64; 2]>,
        k: usize,
    ) -> bool {
        let n = self.n;
        let Some(cell) = escape.last().and_then(|&x| map.attach(x)) else {
            return false;
        };
        self.cells[a] = cell;
        self.escape[a] = Some(escape);
        for b in 0..n {
            if b != a {
                self.d[a * n + b] = f64::NAN;
                self.d[b * n + a] = f64::NAN;
                self.exact[a * n + b] = false;
                self.exact[b * n + a] = false;
                self.legs.remove(&(a.min(b) as u32, a.max(b) as u32));
            }
        }
        let mut at: HashMap<usize, Vec<usize>> = HashMap::new();
        for (i, &c) in self.cells.iter().enumerate() {
            if i != a {
                at.entry(c).or_default().push(i);
            }
        }
        let want = k.min(n.saturating_sub(1));
        let mut sc = Scratch::default();
        let mut hits: Vec<(usize, usize)> = Vec::new();
        let r = dijkstra(map, cell, &mut sc, &mut |c, _, _| {
            if let Some(list) = at.get(&c) {
                hits.extend(list.iter().map(|&b| (b, c)));
            }
            hits.len() >= want
        });
        // The search ran from the way's end: a bound on the rest is the way's length on top.
        self.radius[a] = r + self.escape_length(a);
        for (b, c) in hits {
            let grid = sc.cells_to(cell, c);
            let poly = self.compose(map, a, b, &grid);
            self.offer(a, b, poly);
        }
        for b in 0..n {
            if b != a && !self.exact[a * n + b] {
                let lb = self.lower_bound(a, b);
                self.d[a * n + b] = lb;
                self.d[b * n + a] = lb;
            }
        }
        true
    }

    /// The checkpoints cut off from most of the others on the map (more than half of their
    /// pairs not joined at all), in index order.
    pub fn cut_off(&self) -> Vec<usize> {
        let n = self.n;
        (0..n)
            .filter(|&a| {
                let off = (0..n).filter(|&b| !self.d[a * n + b].is_finite()).count();
                2 * off > n
            })
            .collect()
    }

    /// The checkpoints cut off from most of the others (more than half of their pairs not
    /// joined at all) get a guess for every pair they cannot be joined by: `factor` x the
    /// straight distance, held as exact (no search can do better on this map) with the
    /// straight segment as its leg. Returns them, in index order. A hollow ringed by ground
    /// above the limit at the map's resolution cuts its checkpoint off here, while the
    /// planner's finer caches and detours may still pass it within the camera radius.
    pub fn join_cut_off(&mut self, factor: f64) -> Vec<usize> {
        let n = self.n;
        let cut = self.cut_off();
        for &a in &cut {
            for b in 0..n {
                if b != a && !self.d[a * n + b].is_finite() {
                    let (pa, pb) = (self.pts[a], self.pts[b]);
                    self.set_leg(a, b, factor * dist(pa, pb), vec![pa, pb]);
                }
            }
        }
        cut
    }

    /// Make every leg of the closed tour `order` exact; returns how many were refined.
    pub fn refine_tour(&mut self, map: &SafeMap, order: &[usize]) -> usize {
        let mut sc = Scratch::default();
        let n = order.len();
        let mut count = 0;
        for i in 0..n {
            let (a, b) = (order[i], order[(i + 1) % n]);
            if !self.is_exact(a, b) {
                self.refine(map, a, b, &mut sc);
                count += 1;
            }
        }
        count
    }

    /// The closed safe polyline of the tour `order` (each leg's vertices, the shared ends once);
    /// `None` when a leg has not been computed.
    pub fn tour_polyline(&self, order: &[usize]) -> Option<Vec<[f64; 2]>> {
        let n = order.len();
        let mut out = Vec::new();
        for i in 0..n {
            let leg = self.leg(order[i], order[(i + 1) % n])?;
            out.extend_from_slice(&leg[..leg.len().saturating_sub(1).max(1)]);
        }
        Some(out)
    }

    /// Total length of the closed tour `order` by [`Self::dist`].
    pub fn tour_length(&self, order: &[usize]) -> f64 {
        let n = order.len();
        (0..n)
            .map(|i| self.dist(order[i], order[(i + 1) % n]))
            .sum()
    }
}

/// The pulled polyline of a leg from checkpoint point `pa` to `pb` along grid cells `grid`:
/// each end is the checkpoint itself when the step from it to its cell's centre is safe,
/// else that centre.
fn leg_polyline(map: &SafeMap, pa: [f64; 2], pb: [f64; 2], grid: &[usize]) -> Vec<[f64; 2]> {
    let mut pts = Vec::with_capacity(grid.len() + 2);
    let first = map.centre_of(grid[0]);
    let last = map.centre_of(*grid.last().expect("a path has cells"));
    if map.segment_safe(pa, first) {
        pts.push(pa);
    }
    pts.extend(grid.iter().map(|&k| map.centre_of(k)));
    if map.segment_safe(last, pb) {
        pts.push(pb);
    }
    map.pull(&pts)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Blocks of constant height on unit cells: `h[j][i]` over `[i, i+1) x [j, j+1)`.
    pub(crate) struct Blocks {
        h: Vec<Vec<f64>>,
    }
    impl Terrain for Blocks {
        fn bounds(&self) -> Rect {
            Rect {
                x_min: 0.0,
                y_min: 0.0,
                x_max: self.h[0].len() as f64,
                y_max: self.h.len() as f64,
            }
        }
        fn height(&self, x: f64, y: f64) -> Option<f64> {
            let (nx, ny) = (self.h[0].len(), self.h.len());
            if !(x >= 0.0 && y >= 0.0 && x <= nx as f64 && y <= ny as f64) {
                return None;
            }
            let i = (x.floor() as usize).min(nx - 1);
            let j = (y.floor() as usize).min(ny - 1);
            Some(self.h[j][i])
        }
        fn cell_size(&self) -> f64 {
            1.0
        }
        fn height_range(&self) -> (f64, f64) {
            (0.0, 100.0)
        }
    }

    /// A 64-bit LCG in [0, 1): reproducible test data without an RNG crate (also the sortie
    /// split's bound tests).
    pub(crate) fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    fn map_of(t: &Blocks) -> SafeMap {
        // A grid step of 1 would put grid edges on the block edges, where the edge's
        // max_height_on_segment takes both sides; a step of 0.5 keeps the cells distinct.
        SafeMap::new(t, t.bounds(), 0.5, 50.0, 1 << 20)
    }

    /// `w x hgt` unit blocks, each 100 high with probability `p` (else 0), drawn from `seed`.
    fn random_blocks(seed: &mut u64, w: usize, hgt: usize, p: f64) -> Blocks {
        let mut h = vec![vec![0.0; w]; hgt];
        for row in h.iter_mut() {
            for v in row.iter_mut() {
                if lcg(seed) < p {
                    *v = 100.0;
                }
            }
        }
        Blocks { h }
    }

    /// `count` distinct free cell centres of `map`, drawn from `seed`.
    fn free_centres(map: &SafeMap, seed: &mut u64, count: usize) -> Vec<[f64; 2]> {
        let (nx, ny) = map.dims();
        let mut pts = Vec::new();
        while pts.len() < count {
            let k = (lcg(seed) * (nx * ny) as f64) as usize;
            if map.free[k] && !pts.contains(&map.centre_of(k)) {
                pts.push(map.centre_of(k));
            }
        }
        pts
    }

    /// Floyd-Warshall on the same 8-connected graph of free cells.
    fn floyd(map: &SafeMap) -> Vec<f64> {
        let (nx, ny) = map.dims();
        let n = nx * ny;
        let mut d = vec![f64::INFINITY; n * n];
        let mut nb = [(0usize, 0.0); 8];
        for k in 0..n {
            if !map.free[k] {
                continue;
            }
            d[k * n + k] = 0.0;
            let m = map.neighbours(k, &mut nb);
            for &(q, w) in &nb[..m] {
                d[k * n + q] = d[k * n + q].min(w);
            }
        }
        for m in 0..n {
            for i in 0..n {
                let dim = d[i * n + m];
                if !dim.is_finite() {
                    continue;
                }
                for j in 0..n {
                    let v = dim + d[m * n + j];
                    if v < d[i * n + j] {
                        d[i * n + j] = v;
                    }
                }
            }
        }
        d
    }

    #[test]
    fn grid_distances_match_brute_force() {
        let mut seed = 5u64;
        for case in 0..4 {
            let (w, hgt) = (6 + case, 5 + case);
            let h: Vec<Vec<f64>> = (0..hgt)
                .map(|_| {
                    (0..w)
                        .map(|_| if lcg(&mut seed) < 0.25 { 100.0 } else { 0.0 })
                        .collect()
                })
                .collect();
            let t = Blocks { h };
            let map = map_of(&t);
            let d = floyd(&map);
            let (nx, ny) = map.dims();
            let n = nx * ny;
            for a in (0..n).step_by(3) {
                for b in (0..n).step_by(5) {
                    let want = d[a * n + b];
                    let got = if map.free[a] && map.free[b] {
                        grid_distance(&map, a, b)
                    } else {
                        None
                    };
                    match got {
                        Some(g) => assert!((g - want).abs() < 1e-9, "{a}->{b}: {g} vs {want}"),
                        None => assert!(!want.is_finite() || !map.free[a] || !map.free[b]),
                    }
                }
            }
        }
    }

    /// The shortest any-angle safe path between cell centres, by Dijkstra on the visibility
    /// graph of every free cell centre (brute force).
    fn visibility_shortest(map: &SafeMap, a: [f64; 2], b: [f64; 2]) -> f64 {
        let mut nodes = vec![a, b];
        let (nx, ny) = map.dims();
        for k in 0..nx * ny {
            if map.free[k] {
                nodes.push(map.centre_of(k));
            }
        }
        let m = nodes.len();
        let mut best = vec![f64::INFINITY; m];
        let mut done = vec![false; m];
        best[0] = 0.0;
        for _ in 0..m {
            let Some(u) = (0..m)
                .filter(|&i| !done[i] && best[i].is_finite())
                .min_by(|&i, &j| best[i].total_cmp(&best[j]))
            else {
                break;
            };
            done[u] = true;
            for v in 0..m {
                if !done[v] && map.segment_safe(nodes[u], nodes[v]) {
                    let nd = best[u] + dist(nodes[u], nodes[v]);
                    if nd < best[v] {
                        best[v] = nd;
                    }
                }
            }
        }
        best[1]
    }

    #[test]
    fn pulled_distances_are_safe_and_near_the_any_angle_optimum() {
        let mut seed = 17u64;
        let t = random_blocks(&mut seed, 14, 10, 0.18);
        let map = map_of(&t);
        // Checkpoints on free cell centres.
        let pts = free_centres(&map, &mut seed, 8);
        let g = Geodesic::new(&map, &pts, 7).expect("all attach");
        for a in 0..pts.len() {
            for b in 0..pts.len() {
                if a == b {
                    continue;
                }
                let opt = visibility_shortest(&map, pts[a], pts[b]);
                let got = g.dist(a, b);
                if !opt.is_finite() {
                    assert!(!got.is_finite(), "{a}->{b}: {got} but disconnected");
                    continue;
                }
                assert!(g.is_exact(a, b));
                let leg = g.leg(a, b).expect("computed");
                assert!(dist(leg[0], pts[a]) < 1e-12);
                assert!(dist(*leg.last().unwrap(), pts[b]) < 1e-12);
                for s in leg.windows(2) {
                    assert!(map.segment_safe(s[0], s[1]), "{a}->{b}: unsafe piece");
                }
                assert!((polyline_length(&leg) - got).abs() < 1e-9);
                assert!(got >= opt - 1e-9, "{a}->{b}: {got} below the optimum {opt}");
                assert!(got <= opt * 1.08 + 1e-9, "{a}->{b}: {got} vs optimum {opt}");
            }
        }
    }

    /// The full matrix takes a pair that sees straight as exactly its straight distance without
    /// a search, and that is never longer than what the search and pull find for it: the same
    /// set with a candidate list (every pair found by search, then refined) gives the same
    /// distances or longer ones, and the same for the pairs that do not see straight.
    #[test]
    fn straight_pairs_skip_the_search_and_match_it() {
        let mut seed = 23u64;
        let t = random_blocks(&mut seed, 16, 12, 0.15);
        let map = map_of(&t);
        let pts = free_centres(&map, &mut seed, 12);
        let n = pts.len();
        let full = Geodesic::new(&map, &pts, n - 1).expect("all attach");
        let mut searched = Geodesic::new(&map, &pts, 2).expect("all attach");
        let mut sc = Scratch::default();
        let (mut straight, mut round) = (0, 0);
        for a in 0..n {
            for b in a + 1..n {
                if map.segment_safe(pts[a], pts[b]) {
                    straight += 1;
                    assert_eq!(full.leg(a, b).expect("exact"), vec![pts[a], pts[b]]);
                    assert!((full.dist(a, b) - dist(pts[a], pts[b])).abs() < 1e-12);
                } else {
                    round += 1;
                }
                searched.refine(&map, a, b, &mut sc);
                let (f, s) = (full.dist(a, b), searched.dist(a, b));
                if s.is_finite() {
                    if map.segment_safe(pts[a], pts[b]) {
                        assert!(
                            f <= s + 1e-9,
                            "{a}-{b}: straight {f} longer than searched {s}"
                        );
                    } else {
                        // Both searched (ties may pull different grid paths): within the pull's
                        // spread of each other, neither below the straight distance.
                        assert!((f - s).abs() <= 0.08 * s, "{a}-{b}: full {f}, searched {s}");
                        assert!(f > dist(pts[a], pts[b]), "{a}-{b}");
                    }
                } else {
                    assert!(!f.is_finite(), "{a}-{b}: {f} but disconnected");
                }
            }
        }
        assert!(
            straight > 5 && round > 5,
            "{straight} straight, {round} round"
        );
    }

    /// A wall across the whole terrain except for a gap; checkpoints on both sides.
    fn wall() -> Blocks {
        let (w, hgt) = (40, 30);
        let mut h = vec![vec![0.0; w]; hgt];
        for (j, row) in h.iter_mut().enumerate() {
            if !(4..=6).contains(&j) {
                row[20] = 100.0;
            }
        }
        Blocks { h }
    }

    #[test]
    fn wall_with_a_gap_is_crossed_through_the_gap() {
        let t = wall();
        let map = map_of(&t);
        let pts = [[5.2, 25.1], [10.3, 20.7], [34.6, 26.2], [30.1, 18.9]];
        let g = Geodesic::new(&map, &pts, 3).expect("attach");
        for (a, b) in [(0, 2), (1, 3), (0, 3)] {
            let leg = g.leg(a, b).expect("computed");
            let straight = dist(pts[a], pts[b]);
            assert!(g.dist(a, b) > straight + 10.0, "must go round by the gap");
            // Where it crosses x = 20.5 (the wall's middle), it is in the gap.
            let mut crossings = 0;
            for s in leg.windows(2) {
                let (p, q) = (s[0], s[1]);
                if (p[0] - 20.5) * (q[0] - 20.5) < 0.0 {
                    let t = (20.5 - p[0]) / (q[0] - p[0]);
                    let y = p[1] + t * (q[1] - p[1]);
                    assert!((4.0..7.0).contains(&y), "crosses the wall at y = {y}");
                    crossings += 1;
                }
            }
            assert_eq!(crossings, 1);
        }
        // Same side: straight.
        assert!((g.dist(0, 1) - dist(pts[0], pts[1])).abs() < 1e-9);
    }

    #[test]
    fn lower_bounds_beyond_the_candidates_then_refined() {
        let t = wall();
        let map = map_of(&t);
        let pts = [
            [5.2, 25.1],
            [6.3, 22.7],
            [8.1, 26.2],
            [34.6, 26.2],
            [30.1, 18.9],
        ];
        let full = Geodesic::new(&map, &pts, 4).expect("attach");
        let mut near = Geodesic::new(&map, &pts, 1).expect("attach");
        for a in 0..pts.len() {
            for b in 0..pts.len() {
                assert!(
                    near.dist(a, b) <= full.dist(a, b) + 1e-9,
                    "{a}->{b} not a bound"
                );
            }
        }
        assert!(!near.is_exact(0, 3));
        let mut sc = Scratch::default();
        assert!(near.refine(&map, 0, 3, &mut sc));
        assert!((near.dist(0, 3) - full.dist(0, 3)).abs() < 1e-6);
    }

    /// 24 x 24 unit blocks with two hollows ringed by walls one block thick: free ground inside
    /// x, y in [5, 8) and in [16, 19), the rings one block round them.
    pub(crate) fn hollows() -> Blocks {
        let mut h = vec![vec![0.0; 24]; 24];
        for (lo, hi) in [(4usize, 8usize), (15, 19)] {
            for (j, row) in h.iter_mut().enumerate() {
                for (i, v) in row.iter_mut().enumerate() {
                    let ring = (lo..=hi).contains(&i)
                        && (lo..=hi).contains(&j)
                        && (i == lo || i == hi || j == lo || j == hi);
                    if ring {
                        *v = 100.0;
                    }
                }
            }
        }
        Blocks { h }
    }

    /// A point in a hollow attaches to the largest free region when it lies within the reach
    /// of it, and stays in the hollow otherwise (or without a reach).
    #[test]
    fn a_point_in_a_hollow_attaches_outside_within_the_reach() {
        let t = hollows();
        let p = [5.4, 6.0];
        let plain = map_of(&t);
        let inner = plain.attach(p).expect("free");
        assert!(!plain.in_main(inner), "the hollow is not the main region");
        // The nearest free cell outside the ring: [3, 3.5) (the cell on the block edge at 4 is
        // blocked, map_of), its centre 2.15 from the point along x.
        let near = map_of(&t).with_reach(2.5);
        let out = near.attach(p).expect("free");
        assert!(near.in_main(out));
        let c = near.centre_of(out);
        assert!(dist(c, p) <= 2.5 && c[0] < 4.0, "{c:?}");
        assert_eq!(map_of(&t).with_reach(1.0).attach(p), Some(inner));
        // A point outside is not moved.
        let q = [12.3, 12.2];
        assert_eq!(near.attach(q), plain.attach(q));
    }

    /// A checkpoint cut off from the others (in a hollow, beyond any reach) gets the guess
    /// `factor x straight` for its pairs and a straight leg, the others keep their searched
    /// distances; two cut off of six are both found.
    #[test]
    fn cut_off_checkpoints_get_a_guess_and_the_others_keep_theirs() {
        let t = hollows();
        let map = map_of(&t);
        let pts = [
            [6.0, 6.0],
            [1.2, 1.3],
            [12.2, 2.1],
            [22.1, 3.3],
            [2.4, 21.7],
            [11.6, 12.4],
        ];
        let mut g = Geodesic::new(&map, &pts, pts.len() - 1).expect("all attach");
        let before: Vec<f64> = g.matrix().to_vec();
        assert!((1..6).all(|b| !g.dist(0, b).is_finite()));
        assert_eq!(g.join_cut_off(1.5), vec![0]);
        let n = pts.len();
        for a in 0..n {
            for b in 0..n {
                if a == b {
                    continue;
                }
                if a == 0 || b == 0 {
                    assert!((g.dist(a, b) - 1.5 * dist(pts[a], pts[b])).abs() < 1e-9);
                    assert!(g.is_exact(a, b));
                    assert_eq!(g.leg(a, b).expect("a leg").len(), 2);
                } else {
                    assert_eq!(g.dist(a, b).to_bits(), before[a * n + b].to_bits());
                }
            }
        }
        // Nothing more to join.
        assert!(g.join_cut_off(1.5).is_empty());
        // Both hollows: both cut off.
        let two = [
            [6.0, 6.0],
            [17.0, 17.0],
            [1.2, 1.3],
            [12.2, 2.1],
            [22.1, 3.3],
            [2.4, 21.7],
        ];
        let mut g = Geodesic::new(&map, &two, 5).expect("all attach");
        assert_eq!(g.join_cut_off(1.5), vec![0, 1]);
    }

    /// A pocket whose ring has a gap one block wide: closed on a map of unit cells (the cell
    /// over the gap block also holds the ring block on its edge), open at half the step.
    pub(crate) fn pocket_with_a_gap() -> Blocks {
        let mut h = vec![vec![0.0; 16]; 16];
        for (j, row) in h.iter_mut().enumerate() {
            for (i, v) in row.iter_mut().enumerate() {
                let ring = (4..=10).contains(&i)
                    && (4..=10).contains(&j)
                    && (i == 4 || i == 10 || j == 4 || j == 10);
                let gap = j == 4 && i == 6;
                if ring && !gap {
                    *v = 100.0;
                }
            }
        }
        Blocks { h }
    }

    /// A checkpoint cut off at the map's resolution is joined by its way out on the finer
    /// map: every one of its legs starts at it, runs over the finer map's free cells and is at
    /// least the straight distance; the others' pairs stay as they were.
    #[test]
    fn a_cut_off_checkpoint_is_joined_by_its_way_out() {
        let t = pocket_with_a_gap();
        let coarse = SafeMap::new(&t, t.bounds(), 1.0, 50.0, 1 << 20);
        let fine = SafeMap::new(&t, t.bounds(), 0.5, 50.0, 1 << 20);
        let pts = [
            [7.0, 7.5],
            [1.3, 1.2],
            [14.6, 2.2],
            [2.1, 14.4],
            [14.2, 14.7],
        ];
        let mut g = Geodesic::new(&coarse, &pts, pts.len() - 1).expect("all attach");
        let before = g.matrix().to_vec();
        assert_eq!(g.cut_off(), vec![0], "closed at unit cells");
        let way = fine.escape_to(&coarse, pts[0]).expect("open at half cells");
        assert!(dist(way[0], pts[0]) < 1e-12);
        assert!(coarse.in_main_at(*way.last().expect("an end")));
        // Out through the gap (x in [6, 7) at y = 4), not over the ring.
        assert!(way.iter().any(|p| p[1] < 4.5), "{way:?}");
        assert!(g.join_by_escape(&coarse, 0, way.clone(), pts.len() - 1));
        assert!(g.cut_off().is_empty());
        let n = pts.len();
        for b in 1..n {
            assert!(g.is_exact(0, b), "pair (0, {b})");
            let leg = g.leg(0, b).expect("a leg");
            assert!(dist(leg[0], pts[0]) < 1e-12);
            assert!(
                leg.windows(2).all(|w| fine.segment_safe(w[0], w[1])),
                "{leg:?}"
            );
            assert!((polyline_length(&leg) - g.dist(0, b)).abs() < 1e-9);
            assert!(g.dist(0, b) >= dist(pts[0], pts[b]) - 1e-9);
            assert!(g.dist(0, b) >= g.escape_length(0));
            // Both ways the same leg.
            let back = g.leg(b, 0).expect("a leg");
            assert!(dist(back[0], *leg.last().expect("an end")) < 1e-12);
            for c in 1..n {
                assert_eq!(g.dist(b, c).to_bits(), before[b * n + c].to_bits());
            }
        }
        // A refined pair with an escaped end is composed the same way.
        let mut h = Geodesic::new(&coarse, &pts, 1).expect("all attach");
        assert!(h.join_by_escape(&coarse, 0, way, 1));
        let mut sc = Scratch::default();
        for b in 1..n {
            assert!(h.refine(&coarse, b, 0, &mut sc));
            let leg = h.leg(0, b).expect("a leg");
            assert!(dist(leg[0], pts[0]) < 1e-12);
            assert!(
                leg.windows(2).all(|w| fine.segment_safe(w[0], w[1])),
                "{leg:?}"
            );
            assert!((h.dist(0, b) - g.dist(0, b)).abs() < 1e-6 * g.dist(0, b));
        }
    }
}
