//! The penalty utility `f = sum a_i f_i` (paper section 2.7, eqs. 18-23) and its allocation-free
//! evaluation.
//!
//! * `f1` (eq. 19): length of the discretised closed path (all points at the altitude AL, so the
//!   vertical terms vanish).
//! * `f2` (eq. 20): number of checkpoints whose closest distance to the path exceeds `Rc`.
//! * `f3` (eq. 21): the sum of those closest distances.
//! * `f4` (eq. 22): number of path points with `AL - terrain < Sd` (a point outside the terrain or
//!   over a void counts as collided: it cannot be shown safe). In the default (conservative)
//!   mode, beyond the paper, a path point counts as collided when the ground anywhere along the
//!   piece of path from it to the next point comes within `Sd` of AL, judged by
//!   [`Terrain::max_height_on_segment`] (for a DEM: the highest post of every cell crossed),
//!   which is the rule the mission build and `terraplan check` apply to the flown legs. Point
//!   samples alone miss ridges between samples on coarse DEMs.
//! * `f5` (eq. 23): number of control points where the control polygon turns sharper than
//!   `theta_S`, i.e. where the angle between the segments to the previous and the next control
//!   point is below `theta_S` (a straight pass is 180 degrees). The polygon is closed, so every
//!   control point has a turn.

use crate::terrain::{Rect, Terrain};

use super::spline::{next, prev, ClosedSpline};
use super::Utility;

/// Samples per bounding box used to prune checkpoint-distance queries.
const CHUNK: usize = 16;
/// Boxes per super-box (the second pruning level).
const SUPER: usize = 8;
const EMPTY_BOX: [f64; 4] = [
    f64::INFINITY,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::NEG_INFINITY,
];

/// Grow the box to hold `p` (a NaN coordinate is ignored, as by `f64::min`; written as
/// comparisons so that each is one instruction).
#[inline]
fn grow(bb: &mut [f64; 4], p: [f64; 2]) {
    bb[0] = if p[0] < bb[0] { p[0] } else { bb[0] };
    bb[1] = if p[1] < bb[1] { p[1] } else { bb[1] };
    bb[2] = if p[0] > bb[2] { p[0] } else { bb[2] };
    bb[3] = if p[1] > bb[3] { p[1] } else { bb[3] };
}

#[inline]
fn merge(bb: &mut [f64; 4], o: &[f64; 4]) {
    bb[0] = bb[0].min(o[0]);
    bb[1] = bb[1].min(o[1]);
    bb[2] = bb[2].max(o[2]);
    bb[3] = bb[3].max(o[3]);
}

#[inline]
fn collided(h: Option<f64>, limit: f64) -> bool {
    match h {
        Some(h) => h > limit || h.is_nan(),
        None => true,
    }
}
/// Upper bound on the number of path samples of one evaluation (a guard against absurd paths).
pub const MAX_SAMPLES: usize = 400_000;

/// How the closed spline is discretised (eq. 19's `dn`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sampling {
    /// A fixed number of points `dn`, equally spaced in arc length.
    Points(usize),
    /// Points equally spaced in arc length, at most this far apart (local units).
    Spacing(f64),
    /// Spacing of half a terrain cell (`Terrain::cell_size() / 2`), the DEM check resolution.
    HalfCell,
}

/// Heights the evaluator queries: the terrain itself, or a regular grid resampled from it.
pub enum Heights<'a> {
    /// Query the terrain directly.
    Direct(&'a dyn Terrain),
    /// A bilinear grid sampled from the terrain once (faster for expensive terrains).
    Grid(GridCache),
    /// Conservative: the highest ground along each path piece, from the terrain itself.
    Segments(&'a dyn Terrain),
    /// Conservative, cached: the highest ground of every cache cell a path piece touches.
    CellMax(CellMaxGrid),
    /// Exact pieces, screened (terrain with walls): a piece whose cache cells are all low
    /// enough is safe without asking the terrain; only the rest are judged by the terrain's
    /// own [`Terrain::max_height_on_segment`]. Counts exactly what `Segments` counts, faster.
    Screened(CellMaxGrid, &'a dyn Terrain),
}

impl Heights<'_> {
    /// True when f4 judges path pieces (conservative) rather than points.
    pub fn conservative(&self) -> bool {
        matches!(
            self,
            Heights::Segments(_) | Heights::CellMax(_) | Heights::Screened(..)
        )
    }

    /// Highest ground along the path piece `a -> b` for the conservative variants, the height
    /// at `a` for the point variants; `None` when it cannot be shown (void, outside).
    #[inline]
    fn piece_height(&self, a: [f64; 2], b: [f64; 2]) -> Option<f64> {
        match self {
            Heights::Direct(t) => t.height(a[0], a[1]),
            Heights::Grid(g) => g.height(a[0], a[1]),
            Heights::Segments(t) | Heights::Screened(_, t) => t.max_height_on_segment(a, b),
            Heights::CellMax(g) => g.max_on_segment(a, b),
        }
    }
}

/// Square cells over a region, each holding the highest ground of the terrain anywhere in it
/// (for a DEM: the highest post of every DEM cell the square touches, from
/// [`Terrain::max_height_on_segment`] along its four edges, which cross every DEM cell that
/// meets the square without containing it). A void or uncovered cell holds +infinity (higher
/// than any limit, so it needs no separate test).
#[derive(Clone)]
pub struct CellMaxGrid {
    x0: f64,
    y0: f64,
    /// Far bounds of the covered region (the last row and column of cells may be narrower
    /// than `step`; points beyond these are outside the grid).
    x1: f64,
    y1: f64,
    step: f64,
    inv_step: f64,
    nx: usize,
    ny: usize,
    v: Vec<f64>,
    /// The highest value of each cell and its (up to) eight neighbours: it bounds every cell a
    /// segment from that cell walks through when its other end lies in the same 3 x 3, as a
    /// path piece of at most one cell step does.
    near: Vec<f64>,
    blocks: BlockMax,
}

/// Cells per side of a [`BlockMax`] block.
const BLOCK: usize = 8;

/// The highest value of every block of `BLOCK x BLOCK` cells of a cache: one lookup bounds a
/// whole stretch of path, and clears it when it is far below the limit.
#[derive(Clone)]
struct BlockMax {
    v: Vec<f64>,
    /// Blocks per row.
    bnx: usize,
}

impl BlockMax {
    /// Blocks over `nx x ny` cells, cell `(i, j)` bounded by `cell_max(i, j)` (+infinity
    /// when unknown).
    fn new(nx: usize, ny: usize, cell_max: impl Fn(usize, usize) -> f64) -> Self {
        let (bnx, bny) = (nx.div_ceil(BLOCK), ny.div_ceil(BLOCK));
        let mut v = vec![f64::NEG_INFINITY; bnx * bny];
        for j in 0..ny {
            for i in 0..nx {
                let k = (j / BLOCK) * bnx + i / BLOCK;
                v[k] = v[k].max(cell_max(i, j));
            }
        }
        BlockMax { v, bnx }
    }

    /// The highest block value over the cells `i0..=i1` x `j0..=j1`.
    #[inline]
    fn over(&self, (i0, j0): (usize, usize), (i1, j1): (usize, usize)) -> f64 {
        let mut best = f64::NEG_INFINITY;
        for bj in j0 / BLOCK..=j1 / BLOCK {
            for bi in i0 / BLOCK..=i1 / BLOCK {
                let v = self.v[bj * self.bnx + bi];
                if v > best {
                    best = v;
                }
            }
        }
        best
    }
}

impl CellMaxGrid {
    /// Cells of `step` (grown by 1.5x while there would be more than `max_cells`) over
    /// `region` clipped to the terrain bounds.
    pub fn new(terrain: &dyn Terrain, region: Rect, step: f64, max_cells: usize) -> Self {
        use rayon::prelude::*;
        let b = clip(region, terrain.bounds());
        let mut step = step.max(1e-9);
        let dims = |step: f64| {
            (
                ((b.width() / step).ceil() as usize).max(1),
                ((b.height() / step).ceil() as usize).max(1),
            )
        };
        while {
            let (nx, ny) = dims(step);
            nx.saturating_mul(ny) > max_cells
        } {
            step *= 1.5;
        }
        let (nx, ny) = dims(step);
        // Grid line coordinates, the last ones clamped onto the bounds.
        let xs: Vec<f64> = (0..=nx)
            .map(|i| (b.x_min + i as f64 * step).min(b.x_max))
            .collect();
        let ys: Vec<f64> = (0..=ny)
            .map(|j| (b.y_min + j as f64 * step).min(b.y_max))
            .collect();
        let nan = |h: Option<f64>| h.filter(|h| h.is_finite()).unwrap_or(f64::NAN);
        // Horizontal edges: (ny + 1) rows of nx; vertical edges: ny rows of (nx + 1).
        let horiz: Vec<f64> = (0..=ny)
            .into_par_iter()
            .flat_map_iter(|j| {
                let (xs, y) = (&xs, ys[j]);
                (0..nx).map(move |i| nan(terrain.max_height_on_segment([xs[i], y], [xs[i + 1], y])))
            })
            .collect();
        let vert: Vec<f64> = (0..ny)
            .into_par_iter()
            .flat_map_iter(|j| {
                let (xs, y0, y1) = (&xs, ys[j], ys[j + 1]);
                (0..=nx).map(move |i| nan(terrain.max_height_on_segment([xs[i], y0], [xs[i], y1])))
            })
            .collect();
        // A cell touching a void (NaN edge) is unknown: +infinity.
        let m = |a: f64, b: f64| {
            if a.is_nan() || b.is_nan() {
                f64::INFINITY
            } else {
                a.max(b)
            }
        };
        let mut v = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                let h = m(
                    m(horiz[j * nx + i], horiz[(j + 1) * nx + i]),
                    m(vert[j * (nx + 1) + i], vert[j * (nx + 1) + i + 1]),
                );
                v.push(h);
            }
        }
        let blocks = BlockMax::new(nx, ny, |i, j| v[j * nx + i]);
        let near = neighbourhood_max(&v, nx, ny);
        CellMaxGrid {
            x0: b.x_min,
            y0: b.y_min,
            x1: b.x_max,
            y1: b.y_max,
            step,
            inv_step: 1.0 / step,
            nx,
            ny,
            v,
            near,
            blocks,
        }
    }

    /// An upper bound of [`Self::walk_max`] from cell `a` to cell `b`, from one lookup when
    /// `b` is `a` or one of its neighbours (the walk then stays in `a`'s 3 x 3: it only takes
    /// cells between the two ends on either axis); +infinity otherwise.
    #[inline]
    fn near_max(&self, (ia, ja): (usize, usize), (ib, jb): (usize, usize)) -> f64 {
        if ia.abs_diff(ib) <= 1 && ja.abs_diff(jb) <= 1 {
            self.near[ja * self.nx + ia]
        } else {
            f64::INFINITY
        }
    }

    /// The cell step actually used.
    pub fn step(&self) -> f64 {
        self.step
    }

    /// Number of cells along x and y.
    pub fn dims(&self) -> (usize, usize) {
        (self.nx, self.ny)
    }

    /// Centre of cell `(i, j)`.
    pub fn centre(&self, i: usize, j: usize) -> [f64; 2] {
        [
            self.x0 + (i as f64 + 0.5) * self.step,
            self.y0 + (j as f64 + 0.5) * self.step,
        ]
    }

    /// Highest ground of cell `(i, j)` (`None` over a void or outside the coverage).
    pub fn value(&self, i: usize, j: usize) -> Option<f64> {
        let h = self.v[j * self.nx + i];
        h.is_finite().then_some(h)
    }

    /// The cell holding `p`.
    pub fn cell_of(&self, p: [f64; 2]) -> Option<(usize, usize)> {
        self.cell(p)
    }

    #[inline]
    fn cell(&self, p: [f64; 2]) -> Option<(usize, usize)> {
        // A point exactly on the far bounds belongs to the last cell; beyond them (where the
        // last cell, narrower than a step, does not reach) there is no cell.
        if !(p[0] >= self.x0 && p[1] >= self.y0 && p[0] <= self.x1 && p[1] <= self.y1) {
            return None;
        }
        let fx = (p[0] - self.x0) * self.inv_step;
        let fy = (p[1] - self.y0) * self.inv_step;
        Some((
            (fx as usize).min(self.nx - 1),
            (fy as usize).min(self.ny - 1),
        ))
    }

    /// Highest ground over every cell the segment `a -> b` passes through (both ends
    /// included); `None` outside the grid or over a void.
    #[inline]
    pub fn max_on_segment(&self, a: [f64; 2], b: [f64; 2]) -> Option<f64> {
        let h = self.walk_max(a, b, self.cell(a)?, self.cell(b)?);
        h.is_finite().then_some(h)
    }

    /// An upper bound of the cells in the box `[x_min, y_min, x_max, y_max]` (the maximum of
    /// the blocks it meets); +infinity when the box leaves the grid or meets a void.
    #[inline]
    fn box_max(&self, bb: &[f64; 4]) -> f64 {
        match (self.cell([bb[0], bb[1]]), self.cell([bb[2], bb[3]])) {
            (Some(lo), Some(hi)) => self.blocks.over(lo, hi),
            _ => f64::INFINITY,
        }
    }

    /// Highest value of the cells the segment `a -> b` passes through, given the cells of its
    /// ends (+infinity over a void). A grid walk (Amanatides-Woo): it steps to the next cell
    /// across whichever cell edge the segment meets first, and takes both side cells when it
    /// passes within a hair of a cell corner, so rounding cannot skip a cell it touches. It
    /// never steps past the end cell along either axis, so it ends there after exactly
    /// `|ib - ia| + |jb - ja|` steps even when the end cell was clamped onto the far bounds.
    #[inline]
    fn walk_max(
        &self,
        a: [f64; 2],
        b: [f64; 2],
        (ia, ja): (usize, usize),
        (ib, jb): (usize, usize),
    ) -> f64 {
        let nx = self.nx;
        let mut best = self.v[ja * nx + ia];
        if ia == ib && ja == jb {
            return best;
        }
        // Grid coordinates of the ends, and the parameter t in [0, 1] at which the segment
        // crosses the next vertical (x) and horizontal (y) cell edge.
        let (fx, fy) = (
            (a[0] - self.x0) * self.inv_step,
            (a[1] - self.y0) * self.inv_step,
        );
        let (gx, gy) = (
            (b[0] - self.x0) * self.inv_step,
            (b[1] - self.y0) * self.inv_step,
        );
        let (dx, dy) = (gx - fx, gy - fy);
        let (sx, sy) = (ib >= ia, jb >= ja);
        let crossing = |d: f64, from: f64, cell: usize, up: bool| -> (f64, f64) {
            if d == 0.0 {
                return (f64::INFINITY, f64::INFINITY);
            }
            let step = 1.0 / d.abs();
            let dist = if up {
                cell as f64 + 1.0 - from
            } else {
                from - cell as f64
            };
            (dist.max(0.0) * step, step)
        };
        let (mut tx, dtx) = crossing(dx, fx, ia, sx);
        let (mut ty, dty) = crossing(dy, fy, ja, sy);
        const HAIR: f64 = 1e-9;
        let (mut i, mut j) = (ia, ja);
        let next = |k: usize, up: bool| if up { k + 1 } else { k - 1 };
        while i != ib || j != jb {
            let step_x = j == jb || (i != ib && tx < ty - HAIR);
            let step_y = i == ib || (j != jb && ty < tx - HAIR);
            if step_x {
                i = next(i, sx);
                tx += dtx;
            } else if step_y {
                j = next(j, sy);
                ty += dty;
            } else {
                // Through (or next to) a corner: both side cells, then the diagonal one.
                let (i2, j2) = (next(i, sx), next(j, sy));
                best = best.max(self.v[j * nx + i2]).max(self.v[j2 * nx + i]);
                i = i2;
                j = j2;
                tx += dtx;
                ty += dty;
            }
            best = best.max(self.v[j * nx + i]);
        }
        best
    }
}

/// The maximum of each cell's 3 x 3 neighbourhood (clipped at the grid's edges) of the
/// `nx x ny` values `v`: a row pass, then a column pass.
fn neighbourhood_max(v: &[f64], nx: usize, ny: usize) -> Vec<f64> {
    let mut rows = vec![f64::NEG_INFINITY; nx * ny];
    for j in 0..ny {
        let r = &v[j * nx..(j + 1) * nx];
        for i in 0..nx {
            rows[j * nx + i] = r[i.saturating_sub(1)..=(i + 1).min(nx - 1)]
                .iter()
                .fold(f64::NEG_INFINITY, |m, &x| m.max(x));
        }
    }
    let mut out = vec![f64::NEG_INFINITY; nx * ny];
    for j in 0..ny {
        for i in 0..nx {
            out[j * nx + i] = (j.saturating_sub(1)..=(j + 1).min(ny - 1))
                .map(|jj| rows[jj * nx + i])
                .fold(f64::NEG_INFINITY, f64::max);
        }
    }
    out
}

/// `region` clipped to `bounds`.
fn clip(region: Rect, bounds: Rect) -> Rect {
    Rect {
        x_min: region.x_min.max(bounds.x_min),
        y_min: region.y_min.max(bounds.y_min),
        x_max: region.x_max.min(bounds.x_max),
        y_max: region.y_max.min(bounds.y_max),
    }
}

/// A regular grid of terrain heights over the terrain bounds, interpolated bilinearly.
pub struct GridCache {
    /// The posts are the terrain's own ([`Terrain::post_origin`]): the cache is the terrain.
    exact: bool,
    x0: f64,
    y0: f64,
    step: f64,
    nx: usize,
    ny: usize,
    h: Vec<f64>,
    /// Highest post of each cell's block (+infinity next to a void): a bilinear height never
    /// exceeds the posts of its cell.
    blocks: BlockMax,
}

impl GridCache {
    /// Sample `terrain` at posts `step` apart over `region` (clipped to the terrain bounds; voids
    /// become NaN, which reads back as `None`). The step grows when the grid would exceed
    /// `max_posts`.
    ///
    /// With `aligned`, the posts sit on the terrain's own ([`Terrain::post_origin`]; `step`
    /// should then be its cell size), so the cache reproduces the terrain.
    pub fn new(
        terrain: &dyn Terrain,
        region: Rect,
        step: f64,
        max_posts: usize,
        aligned: bool,
    ) -> Self {
        let tb = terrain.bounds();
        let mut b = clip(region, tb);
        let mut step = step.max(1e-9);
        let origin = if aligned { terrain.post_origin() } else { None };
        let exact = origin.is_some();
        if let Some(o) = origin {
            // Move the first post down onto the terrain's grid (not below the bounds).
            let snap = |v: f64, o: f64, lo: f64| {
                let s = o + ((v - o) / step).floor() * step;
                if s >= lo {
                    s
                } else {
                    s + step
                }
            };
            b.x_min = snap(b.x_min, o[0], tb.x_min).min(b.x_min);
            b.y_min = snap(b.y_min, o[1], tb.y_min).min(b.y_min);
            // And the last post up onto the grid too (within the bounds): `height` takes
            // every cell as a full step.
            b.x_max = (b.x_min + (b.width() / step).ceil() * step).min(tb.x_max);
            b.y_max = (b.y_min + (b.height() / step).ceil() * step).min(tb.y_max);
        }
        loop {
            let nx = (b.width() / step).ceil() as usize + 1;
            let ny = (b.height() / step).ceil() as usize + 1;
            if nx.saturating_mul(ny) <= max_posts {
                break;
            }
            step *= 1.5;
        }
        let nx = (b.width() / step).ceil() as usize + 1;
        let ny = (b.height() / step).ceil() as usize + 1;
        let mut h = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            let y = (b.y_min + j as f64 * step).min(b.y_max);
            for i in 0..nx {
                let x = (b.x_min + i as f64 * step).min(b.x_max);
                h.push(terrain.height(x, y).unwrap_or(f64::NAN));
            }
        }
        // Cell (i, j) spans posts i..=i + 1, j..=j + 1 (one cell for a single post).
        let cells = |n: usize| n.saturating_sub(1).max(1);
        let blocks = BlockMax::new(cells(nx), cells(ny), |i, j| {
            let mut m = f64::NEG_INFINITY;
            for jj in j..=(j + 1).min(ny - 1) {
                for ii in i..=(i + 1).min(nx - 1) {
                    let v = h[jj * nx + ii];
                    m = if v.is_nan() { f64::INFINITY } else { m.max(v) };
                }
            }
            m
        });
        GridCache {
            exact,
            x0: b.x_min,
            y0: b.y_min,
            step,
            nx,
            ny,
            h,
            blocks,
        }
    }

    /// An upper bound of the bilinear heights in the box `[x_min, y_min, x_max, y_max]` (the
    /// highest post of the blocks it meets); +infinity when the box leaves the grid or meets
    /// a void.
    #[inline]
    fn box_max(&self, bb: &[f64; 4]) -> f64 {
        let inv = 1.0 / self.step;
        let (fx0, fy0) = ((bb[0] - self.x0) * inv, (bb[1] - self.y0) * inv);
        let (fx1, fy1) = ((bb[2] - self.x0) * inv, (bb[3] - self.y0) * inv);
        let last = |n: usize| (n - 1) as f64;
        if !(fx0 >= 0.0 && fy0 >= 0.0 && fx1 <= last(self.nx) && fy1 <= last(self.ny)) {
            return f64::INFINITY;
        }
        // Cells as `height` picks them (the last post row and column belong to the last cell).
        let cell = |f: f64, n: usize| (f as usize).min(n.saturating_sub(2));
        let (i0, j0) = (cell(fx0, self.nx), cell(fy0, self.ny));
        let (i1, j1) = (cell(fx1, self.nx), cell(fy1, self.ny));
        self.blocks.over((i0, j0), (i1, j1))
    }

    /// Bilinear height; `None` outside the grid or next to a void post.
    #[inline]
    pub fn height(&self, x: f64, y: f64) -> Option<f64> {
        let fx = (x - self.x0) / self.step;
        let fy = (y - self.y0) / self.step;
        if !(fx >= 0.0 && fy >= 0.0) {
            return None;
        }
        let (i, j) = (fx as usize, fy as usize);
        if i + 1 > self.nx || j + 1 > self.ny {
            return None;
        }
        let i = i.min(self.nx - 2);
        let j = j.min(self.ny - 2);
        let (tx, ty) = ((fx - i as f64).min(1.0), (fy - j as f64).min(1.0));
        let k = j * self.nx + i;
        let (a, b, c, d) = (
            self.h[k],
            self.h[k + 1],
            self.h[k + self.nx],
            self.h[k + self.nx + 1],
        );
        let v = (a * (1.0 - tx) + b * tx) * (1.0 - ty) + (c * (1.0 - tx) + d * tx) * ty;
        v.is_finite().then_some(v)
    }
}

/// Everything an evaluation needs that does not change during a run.
pub struct Evaluator<'a> {
    /// Heights used for `f4`.
    pub heights: Heights<'a>,
    /// Normalisation box (the terrain bounds).
    pub bounds: Rect,
    /// Checkpoints, local coordinates.
    pub checkpoints: Vec<[f64; 2]>,
    /// Weights a1..a5, with a1 and a3 already divided by the length unit.
    pub weights: [f64; 5],
    /// Camera radius Rc.
    pub radius: f64,
    /// Altitude limit AL.
    pub ceiling: f64,
    /// Safe distance Sd.
    pub clearance: f64,
    /// cos(theta_S).
    pub cos_turn: f64,
    /// Discretisation (resolved: `HalfCell` is turned into a spacing).
    pub sampling: Sampling,
    /// The detour repair's grid of safe cells when `heights` has none to lend, built on first
    /// use and then shared by every run on this evaluator (see `detour::safe_grid`).
    pub safe_cells: std::sync::OnceLock<CellMaxGrid>,
    /// Which of those cells the detour may use, built with them.
    pub safe_map: std::sync::OnceLock<super::detour::SafeCells>,
}

/// Per-thread scratch: the spline, its samples and pruning boxes. Reused between evaluations.
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    /// Control points of the last evaluation, local coordinates.
    pub ctrl: Vec<[f64; 2]>,
    /// The spline of the last evaluation.
    pub spline: ClosedSpline,
    /// Path samples of the last evaluation.
    pub path: Vec<[f64; 2]>,
    /// Spline piece of each sample.
    pub piece: Vec<u32>,
    /// Whether each sample is collided (eq. 22); filled by [`Evaluator::mark_collisions`].
    pub hit: Vec<bool>,
    boxes: Vec<[f64; 4]>,
    supers: Vec<[f64; 4]>,
    marks: Vec<u32>,
    /// For each checkpoint, the control point found within Rc of it last time (where the next
    /// search looks first: in a population sharing a layout it is the same one).
    near_hint: Vec<u32>,
}

impl Evaluator<'_> {
    /// Map a genome (normalised `[u0, v0, u1, v1, ...]` in `[0, 1]` over the bounds) to local
    /// control points.
    pub fn denormalise(&self, genome: &[f64], out: &mut Vec<[f64; 2]>) {
        out.clear();
        let b = &self.bounds;
        for g in genome.chunks_exact(2) {
            out.push([b.x_min + g[0] * b.width(), b.y_min + g[1] * b.height()]);
        }
    }

    /// Map local points to a normalised genome.
    pub fn normalise(&self, pts: &[[f64; 2]]) -> Vec<f64> {
        let b = &self.bounds;
        let mut g = Vec::with_capacity(pts.len() * 2);
        for p in pts {
            g.push(((p[0] - b.x_min) / b.width()).clamp(0.0, 1.0));
            g.push(((p[1] - b.y_min) / b.height()).clamp(0.0, 1.0));
        }
        g
    }

    /// Fill `ws.hit` for the samples of the last evaluation (which path points are collided).
    pub fn mark_collisions(&self, ws: &mut Workspace) {
        let limit = self.ceiling - self.clearance;
        ws.hit.clear();
        let n = ws.path.len();
        for k in 0..n {
            let (a, b) = (ws.path[k], ws.path[(k + 1) % n]);
            ws.hit
                .push(collided(self.heights.piece_height(a, b), limit));
        }
    }

    /// Whether every point of `path` clears `AL - Sd` on `terrain` itself (no height above it,
    /// no void: eq. 22's rule, on the terrain rather than a cache). When the height cache is the
    /// terrain, stretches of `CHUNK` points over blocks below the limit pass at once.
    pub fn clear_on_terrain(&self, terrain: &dyn Terrain, path: &[[f64; 2]]) -> bool {
        let limit = self.ceiling - self.clearance;
        let screen = match &self.heights {
            Heights::Grid(g) if g.exact => Some(g),
            _ => None,
        };
        path.chunks(CHUNK).all(|chunk| {
            if let Some(g) = screen {
                let mut bb = EMPTY_BOX;
                for &p in chunk {
                    grow(&mut bb, p);
                }
                if g.box_max(&bb) <= limit {
                    return true;
                }
            }
            chunk
                .iter()
                .all(|p| !collided(terrain.height(p[0], p[1]), limit))
        })
    }

    /// Evaluate a normalised genome. Draws no random numbers.
    pub fn evaluate(&self, genome: &[f64], ws: &mut Workspace) -> Utility {
        let mut ctrl = std::mem::take(&mut ws.ctrl);
        self.denormalise(genome, &mut ctrl);
        let u = self.evaluate_points(&ctrl, ws);
        ws.ctrl = ctrl;
        u
    }

    /// Evaluate control points given in local coordinates (closed curve in this order).
    pub fn evaluate_points(&self, ctrl: &[[f64; 2]], ws: &mut Workspace) -> Utility {
        ws.spline.rebuild(ctrl);
        let len = ws.spline.length();
        let count = match self.sampling {
            Sampling::Points(n) => n,
            Sampling::Spacing(s) if s.is_finite() && s > 0.0 => (len / s).ceil() as usize,
            // Resolved to a spacing when the evaluator is built; a fixed count otherwise.
            _ => 1000,
        }
        .clamp(3, MAX_SAMPLES);
        ws.path.clear();
        ws.path.resize(count, [0.0; 2]);
        ws.piece.clear();
        ws.piece.resize(count, 0);
        ws.hit.clear();
        ws.spline
            .sample_into(count, &mut ws.marks, &mut ws.path, &mut ws.piece);
        let n = ws.path.len();
        // eq. 19 (length of the discretised closed curve) and the pruning boxes, in one pass.
        let mut f1 = 0.0;
        ws.boxes.clear();
        ws.supers.clear();
        let mut sup = EMPTY_BOX;
        for k in (0..n).step_by(CHUNK) {
            let end = (k + CHUNK).min(n);
            let mut bb = EMPTY_BOX;
            let mut a = ws.path[k];
            grow(&mut bb, a);
            for j in k + 1..=end {
                let b = ws.path[if j == n { 0 } else { j }];
                f1 += ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
                grow(&mut bb, b);
                a = b;
            }
            ws.boxes.push(bb);
            merge(&mut sup, &bb);
            if ws.boxes.len() % SUPER == 0 {
                ws.supers.push(sup);
                sup = EMPTY_BOX;
            }
        }
        if ws.boxes.len() % SUPER != 0 {
            ws.supers.push(sup);
        }
        // eq. 22: collided when AL - h < Sd (or no height at all).
        let limit = self.ceiling - self.clearance;
        let mut f4 = 0usize;
        match &self.heights {
            Heights::Grid(g) => {
                for r in unscreened(&ws.boxes, n, |bb| g.box_max(bb) <= limit) {
                    for p in &ws.path[r] {
                        f4 += collided(g.height(p[0], p[1]), limit) as usize;
                    }
                }
            }
            Heights::Direct(t) => {
                for p in &ws.path {
                    f4 += collided(t.height(p[0], p[1]), limit) as usize;
                }
            }
            Heights::CellMax(g) | Heights::Screened(g, _) => {
                // With walls, a piece the cache cells cannot clear is judged exactly.
                let exact = match &self.heights {
                    Heights::Screened(_, t) => Some(*t),
                    _ => None,
                };
                for r in unscreened(&ws.boxes, n, |bb| g.box_max(bb) <= limit) {
                    let mut a = g.cell(ws.path[r.start]);
                    for k in r {
                        let kn = next(k, n);
                        let b = g.cell(ws.path[kn]);
                        // The cache cells bound the piece's ground from above (voids read
                        // +infinity, above any limit): at or below the limit, so is the
                        // exact answer. A piece between neighbouring cells whose 3 x 3 is low
                        // is cleared without the walk.
                        let cached = match (a, b) {
                            (Some(ca), Some(cb)) if g.near_max(ca, cb) <= limit => limit,
                            (Some(ca), Some(cb)) => g.walk_max(ws.path[k], ws.path[kn], ca, cb),
                            _ => f64::INFINITY,
                        };
                        f4 += (cached > limit
                            && exact.is_none_or(|t| {
                                t.rises_above_on_segment(ws.path[k], ws.path[kn], limit)
                            })) as usize;
                        a = b;
                    }
                }
            }
            h => {
                for k in 0..n {
                    let (a, b) = (ws.path[k], ws.path[(k + 1) % n]);
                    f4 += collided(h.piece_height(a, b), limit) as usize;
                }
            }
        }
        // eqs. 20-21.
        let mut f2 = 0usize;
        let mut f3 = 0.0;
        let visited2 = self.radius * self.radius;
        ws.near_hint.resize(self.checkpoints.len(), 0);
        for (i, &c) in self.checkpoints.iter().enumerate() {
            // Only distances beyond Rc count, so the search may stop at any point within Rc.
            let d = closest_distance(
                c,
                &ws.path,
                &ws.boxes,
                &ws.supers,
                ctrl,
                visited2,
                &mut ws.near_hint[i],
            );
            if d > self.radius {
                f2 += 1;
                f3 += d;
            }
        }
        // eq. 23 on the distinct control points.
        let f5 = sharp_turns(ws.spline.points(), self.cos_turn);
        let terms = [f1, f2 as f64, f3, f4 as f64, f5 as f64];
        let f: f64 = terms.iter().zip(&self.weights).map(|(t, a)| t * a).sum();
        Utility {
            f,
            f1,
            f2: terms[1],
            f3,
            f4: terms[3],
            f5: terms[4],
            fitness: if f > 0.0 { 1.0 / f } else { f64::INFINITY },
        }
    }
}

/// The sample ranges of the `CHUNK`-sample stretches (of `n` samples, boxed by `boxes`) whose
/// box `clear` cannot clear: only their samples need judging one by one.
fn unscreened<'b>(
    boxes: &'b [[f64; 4]],
    n: usize,
    clear: impl Fn(&[f64; 4]) -> bool + 'b,
) -> impl Iterator<Item = std::ops::Range<usize>> + 'b {
    boxes
        .iter()
        .enumerate()
        .filter(move |(_, bb)| !clear(bb))
        .map(move |(c, _)| c * CHUNK..((c + 1) * CHUNK).min(n))
}

/// Number of control points where the closed control polygon's angle is below theta_S
/// (`cos(angle) > cos(theta_S)`); eq. 23.
pub fn sharp_turns(pts: &[[f64; 2]], cos_turn: f64) -> usize {
    let n = pts.len();
    if n < 3 {
        return 0;
    }
    let mut count = 0;
    for i in 0..n {
        let p = pts[prev(i, n)];
        let c = pts[i];
        let q = pts[next(i, n)];
        let a = [p[0] - c[0], p[1] - c[1]];
        let b = [q[0] - c[0], q[1] - c[1]];
        let na = (a[0] * a[0] + a[1] * a[1]).sqrt();
        let nb = (b[0] * b[0] + b[1] * b[1]).sqrt();
        if na > 0.0 && nb > 0.0 {
            let cos = (a[0] * b[0] + a[1] * b[1]) / (na * nb);
            if cos > cos_turn {
                count += 1;
            }
        }
    }
    count
}

/// Squared distance from `c` to the segment `a -> b`.
#[inline]
pub fn seg_dist2(c: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (vx, vy) = (b[0] - a[0], b[1] - a[1]);
    let (wx, wy) = (c[0] - a[0], c[1] - a[1]);
    let l2 = vx * vx + vy * vy;
    let t = if l2 > 0.0 {
        ((wx * vx + wy * vy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (dx, dy) = (wx - t * vx, wy - t * vy);
    dx * dx + dy * dy
}

#[inline]
fn box_dist2(c: [f64; 2], bb: &[f64; 4]) -> f64 {
    let dx = (bb[0] - c[0]).max(0.0).max(c[0] - bb[2]);
    let dy = (bb[1] - c[1]).max(0.0).max(c[1] - bb[3]);
    dx * dx + dy * dy
}

fn chunk_dist2(c: [f64; 2], path: &[[f64; 2]], chunk: usize) -> f64 {
    let n = path.len();
    let start = chunk * CHUNK;
    let end = (start + CHUNK).min(n);
    let mut best = f64::INFINITY;
    // The pieces start..end-1 have both ends in the slice; the chunk's last piece may be the
    // closing one (back to sample 0).
    for w in path[start..end].windows(2) {
        best = best.min(seg_dist2(c, w[0], w[1]));
    }
    let last = end - 1;
    best.min(seg_dist2(c, path[last], path[next(last, n)]))
}

/// Closest distance from `c` to the closed polyline `path` and the points `on_path` (the
/// control points, which lie on the curve; they give the first upper bound), pruned with two
/// levels of boxes.
///
/// The search stops as soon as it has found a point within `sqrt(enough2)`: the result is
/// exact when it is larger than that, and some distance at most that otherwise (pass 0 for
/// the exact distance everywhere). `hint` is the index of the point of `on_path` to try first,
/// updated to the one that ended the search.
pub fn closest_distance(
    c: [f64; 2],
    path: &[[f64; 2]],
    boxes: &[[f64; 4]],
    supers: &[[f64; 4]],
    on_path: &[[f64; 2]],
    enough2: f64,
    hint: &mut u32,
) -> f64 {
    if path.len() == 1 {
        return ((c[0] - path[0][0]).powi(2) + (c[1] - path[0][1]).powi(2)).sqrt();
    }
    let d2 = |q: &[f64; 2]| (c[0] - q[0]).powi(2) + (c[1] - q[1]).powi(2);
    // The point found last time first. Any point within `enough` ends the search, and the
    // minimum over all of them does not depend on the order: the answer is the same.
    let mut best = on_path.get(*hint as usize).map_or(f64::INFINITY, d2);
    if best <= enough2 {
        return best.sqrt();
    }
    for (k, q) in on_path.iter().enumerate() {
        best = best.min(d2(q));
        if best <= enough2 {
            *hint = k as u32;
            return best.sqrt();
        }
    }
    for (s, sb) in supers.iter().enumerate() {
        if box_dist2(c, sb) >= best {
            continue;
        }
        let end = ((s + 1) * SUPER).min(boxes.len());
        for (k, bb) in boxes.iter().enumerate().take(end).skip(s * SUPER) {
            if box_dist2(c, bb) < best {
                best = best.min(chunk_dist2(c, path, k));
                if best <= enough2 {
                    return best.sqrt();
                }
            }
        }
    }
    best.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::terrain::bezier::BezierTerrain;
    use rand::{Rng, SeedableRng};

    /// The 3 x 3 maxima are the brute-force ones, and they bound the walk of every piece whose
    /// ends lie in neighbouring cells (the pieces the evaluator clears with one lookup).
    #[test]
    #[allow(clippy::float_cmp)] // maxima of the same stored values: exact
    fn the_neighbourhood_maximum_bounds_the_walk_of_neighbouring_pieces() {
        let t = BezierTerrain::preset("rural-1").unwrap();
        let b = t.bounds();
        let g = CellMaxGrid::new(&t, b, 0.37, 1_000_000);
        let (nx, ny) = g.dims();
        for j in 0..ny {
            for i in 0..nx {
                let mut want = f64::NEG_INFINITY;
                for jj in j.saturating_sub(1)..=(j + 1).min(ny - 1) {
                    for ii in i.saturating_sub(1)..=(i + 1).min(nx - 1) {
                        want = want.max(g.v[jj * nx + ii]);
                    }
                }
                assert_eq!(g.near[j * nx + i], want, "cell ({i}, {j})");
            }
        }
        let mut rng = rand_pcg::Pcg64::seed_from_u64(9);
        let (mut neighbours, mut tight) = (0, 0);
        for _ in 0..20_000 {
            let a = [
                b.x_min + rng.random::<f64>() * b.width(),
                b.y_min + rng.random::<f64>() * b.height(),
            ];
            let len = g.step() * 2.5 * rng.random::<f64>();
            let ang = rng.random::<f64>() * std::f64::consts::TAU;
            let e = [
                (a[0] + len * ang.cos()).clamp(b.x_min, b.x_max),
                (a[1] + len * ang.sin()).clamp(b.y_min, b.y_max),
            ];
            let (ca, ce) = (g.cell(a).unwrap(), g.cell(e).unwrap());
            let walk = g.walk_max(a, e, ca, ce);
            let near = g.near_max(ca, ce);
            if ca.0.abs_diff(ce.0) <= 1 && ca.1.abs_diff(ce.1) <= 1 {
                neighbours += 1;
                assert!(near >= walk, "{a:?} -> {e:?}: near {near} < walk {walk}");
                tight += (near == walk) as usize;
            } else {
                assert_eq!(near, f64::INFINITY);
            }
        }
        assert!(neighbours > 10_000 && tight > 1_000, "{neighbours} {tight}");
    }
}
