//! Terrain caches of the planner, built once per problem and shared by every run on it: the
//! heights the evaluator's `f4` queries ([`Heights`]: the terrain itself, a bilinear
//! [`GridCache`] or a per-cell-maximum [`CellMaxGrid`]) and the detour repair's safe cells
//! ([`SafeCache`]). The evaluator ([`super::utility`]) and the detour ([`super::detour`]) both
//! depend on this module; it depends on the terrain only.

use std::sync::OnceLock;

use crate::terrain::{Rect, Terrain};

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
    pub(crate) fn piece_height(&self, a: [f64; 2], b: [f64; 2]) -> Option<f64> {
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
        let b = clip(region, terrain.bounds());
        let (step, nx, ny) = grown_step(b, step, max_cells);
        let v = cell_maxima(terrain, b, step, nx, ny);
        Self::from_values(b, step, nx, ny, v)
    }

    /// [`Self::new`] cut from `lattice` when it can be (see [`CellMaxLattice::window`]), else
    /// built from the terrain.
    pub fn new_from(
        lattice: Option<&CellMaxLattice>,
        terrain: &dyn Terrain,
        region: Rect,
        step: f64,
        max_cells: usize,
    ) -> Self {
        lattice
            .and_then(|l| l.window(terrain.bounds(), region, step, max_cells))
            .unwrap_or_else(|| Self::new(terrain, region, step, max_cells))
    }

    /// The grid of the cell maxima `v` (row-major `nx x ny`, +infinity where unknown) over
    /// `b` at `step`.
    fn from_values(b: Rect, step: f64, nx: usize, ny: usize, v: Vec<f64>) -> Self {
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
    pub(crate) fn near_max(&self, (ia, ja): (usize, usize), (ib, jb): (usize, usize)) -> f64 {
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

    /// The corner the cells are counted from (their lowest x and y).
    pub fn origin(&self) -> [f64; 2] {
        [self.x0, self.y0]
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
    pub(crate) fn cell(&self, p: [f64; 2]) -> Option<(usize, usize)> {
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
    pub(crate) fn box_max(&self, bb: &[f64; 4]) -> f64 {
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
    pub(crate) fn walk_max(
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
/// The step [`CellMaxGrid::new`] uses over `b` (`step`, grown by 1.5x while there would be
/// more than `max_cells` cells) and its cell counts.
fn grown_step(b: Rect, step: f64, max_cells: usize) -> (f64, usize, usize) {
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
    (step, nx, ny)
}

/// The cell maxima of [`CellMaxGrid`] over a large region, computed once and cut into the
/// grids of its sub-regions (issue #16: the sorties of a 1,000-point plan each built their
/// own evaluator cache and safe-cell map from the terrain, about half of each sortie's planning
/// time on N22W160, and a re-planning round builds them again).
///
/// A window ([`Self::window`]) is a grid of the lattice's own cells (or of `f x f` blocks of
/// them, each holding the highest of its cells): the highest post of every DEM cell that meets
/// its square, as [`CellMaxGrid::new`] holds, on the lattice's lines instead of lines through
/// the sub-region's corner. It covers the sub-region (with up to a cell more on each side).
pub struct CellMaxLattice {
    bounds: Rect,
    step: f64,
    nx: usize,
    ny: usize,
    v: Vec<f64>,
}

impl CellMaxLattice {
    /// The lattice of `step` over `region` clipped to the terrain; `None` when it would have
    /// more than `max_cells` cells.
    pub fn new(terrain: &dyn Terrain, region: Rect, step: f64, max_cells: usize) -> Option<Self> {
        let b = clip(region, terrain.bounds());
        let (grown, nx, ny) = grown_step(b, step, max_cells);
        if grown > step.max(1e-9) {
            // The cap grew the step.
            return None;
        }
        Some(CellMaxLattice {
            bounds: b,
            step: grown,
            nx,
            ny,
            v: cell_maxima(terrain, b, grown, nx, ny),
        })
    }

    /// The lattice's cell step.
    pub fn step(&self) -> f64 {
        self.step
    }

    /// The corner the lattice's lines are counted from.
    pub fn origin(&self) -> [f64; 2] {
        [self.bounds.x_min, self.bounds.y_min]
    }

    /// The grid [`CellMaxGrid::new`]`(terrain, region, step, max_cells)` asks for, cut from
    /// the lattice (`terrain_bounds` is that terrain's [`Terrain::bounds`]): when the step it
    /// would use is this lattice's step or twice it, and the region clipped to the terrain lies
    /// inside the lattice; `None` otherwise (the caller builds it from the terrain).
    pub fn window(
        &self,
        terrain_bounds: Rect,
        region: Rect,
        step: f64,
        max_cells: usize,
    ) -> Option<CellMaxGrid> {
        let b = clip(region, terrain_bounds);
        if !(b.width() > 0.0 && b.height() > 0.0) {
            return None;
        }
        let (want, _, _) = grown_step(b, step, max_cells);
        let f = (want / self.step).round();
        if !(0.5..2.5).contains(&f) || (want - f * self.step).abs() > 1e-9 * want {
            return None;
        }
        // 1 or 2.
        let f = f as usize;
        let l = &self.bounds;
        let tol = 1e-9 * self.step;
        if b.x_min < l.x_min - tol
            || b.y_min < l.y_min - tol
            || b.x_max > l.x_max + tol
            || b.y_max > l.y_max + tol
        {
            return None;
        }
        let s = self.step;
        let lo = |v: f64, o: f64, n: usize| (((v - o) / s).floor().max(0.0) as usize).min(n - 1);
        let hi = |v: f64, o: f64, n: usize, lo: usize| {
            (((v - o) / s).ceil().max(0.0) as usize).clamp(lo + 1, n)
        };
        let (i0, j0) = (lo(b.x_min, l.x_min, self.nx), lo(b.y_min, l.y_min, self.ny));
        let (i1, j1) = (
            hi(b.x_max, l.x_min, self.nx, i0),
            hi(b.y_max, l.y_min, self.ny, j0),
        );
        let (nx, ny) = ((i1 - i0).div_ceil(f), (j1 - j0).div_ceil(f));
        if nx.saturating_mul(ny) > max_cells {
            return None;
        }
        let mut v = Vec::with_capacity(nx * ny);
        for cj in 0..ny {
            let rows = j0 + cj * f..(j0 + cj * f + f).min(j1);
            for ci in 0..nx {
                let cols = i0 + ci * f..(i0 + ci * f + f).min(i1);
                let mut h = f64::NEG_INFINITY;
                for j in rows.clone() {
                    for i in cols.clone() {
                        h = h.max(self.v[j * self.nx + i]);
                    }
                }
                v.push(h);
            }
        }
        // The window's far edges: the lattice line after its last cell (the lattice's own
        // far bound for its last, narrower, cell).
        let w = Rect {
            x_min: l.x_min + i0 as f64 * s,
            y_min: l.y_min + j0 as f64 * s,
            x_max: (l.x_min + i1 as f64 * s).min(l.x_max),
            y_max: (l.y_min + j1 as f64 * s).min(l.y_max),
        };
        Some(CellMaxGrid::from_values(w, f as f64 * s, nx, ny, v))
    }
}

/// The highest ground of each of the `nx x ny` cells of `step` over `b` (the last row and
/// column clamped onto `b`'s far edges), from [`Terrain::max_height_on_segment`] along every
/// cell edge once (shared edges are walked once); +infinity for a cell touching a void.
fn cell_maxima(terrain: &dyn Terrain, b: Rect, step: f64, nx: usize, ny: usize) -> Vec<f64> {
    use rayon::prelude::*;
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
    v
}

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
    pub(crate) exact: bool,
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
    pub(crate) fn box_max(&self, bb: &[f64; 4]) -> f64 {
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

/// The detour repair's safe cells of one evaluator, built on first use (its design box and
/// limit never change) and shared by every run on it: a grid of cell maxima (the
/// evaluator's own conservative cache when it has one, else one over the design box at half a
/// terrain cell) and which of its cells are usable ([`SafeCells`]).
#[derive(Default)]
pub struct SafeCache {
    cells: OnceLock<CellMaxGrid>,
    map: OnceLock<SafeCells>,
}

impl SafeCache {
    /// The safe grid and its cells for `heights` over `bounds` with the limit `AL - Sd`.
    pub fn get<'e>(
        &'e self,
        heights: &'e Heights,
        terrain: &dyn Terrain,
        bounds: Rect,
        limit: f64,
    ) -> (&'e CellMaxGrid, &'e SafeCells) {
        let grid = match heights {
            Heights::CellMax(g) => g,
            _ => self.cells.get_or_init(|| {
                CellMaxGrid::new(terrain, bounds, 0.5 * terrain.cell_size(), 4_000_000)
            }),
        };
        let cells = self.map.get_or_init(|| SafeCells::new(grid, bounds, limit));
        (grid, cells)
    }
}

/// Which cells of an evaluator's safe grid ([`SafeCache`]) are usable, and their room; built
/// once per evaluator (its design box and limit never change) and shared by every reroute.
pub struct SafeCells {
    /// Cell usable (inside the design box and highest ground <= limit).
    pub ok: Vec<bool>,
    /// Chebyshev distance, in cells, from each usable cell to the nearest unusable one minus
    /// one (0: touches an unusable cell), capped at [`MARGIN`]; 0 for unusable cells too.
    pub room: Vec<u8>,
}

/// Widest safety margin, in cells, that the taut pulling tries to keep from unsafe cells.
pub const MARGIN: u8 = 3;

impl SafeCells {
    fn new(grid: &CellMaxGrid, bounds: Rect, limit: f64) -> Self {
        let (nx, ny) = grid.dims();
        let mut ok = vec![false; nx * ny];
        for j in 0..ny {
            for i in 0..nx {
                let c = grid.centre(i, j);
                ok[j * nx + i] =
                    bounds.contains(c[0], c[1]) && grid.value(i, j).is_some_and(|h| h <= limit);
            }
        }
        // room by repeated erosion: a cell keeps room r + 1 when all 8 neighbours have room r.
        let mut room: Vec<u8> = ok.iter().map(|&o| u8::from(o)).collect();
        for r in 1..=MARGIN {
            let prev = room.clone();
            for j in 0..ny {
                for i in 0..nx {
                    if prev[j * nx + i] < r {
                        continue;
                    }
                    let mut all = true;
                    'n: for dj in -1i64..=1 {
                        for di in -1i64..=1 {
                            let (a, b) = (i as i64 + di, j as i64 + dj);
                            if a < 0 || b < 0 || a >= nx as i64 || b >= ny as i64 {
                                continue;
                            }
                            if prev[b as usize * nx + a as usize] < r {
                                all = false;
                                break 'n;
                            }
                        }
                    }
                    if all {
                        room[j * nx + i] = r + 1;
                    }
                }
            }
        }
        // Shift so that 0 means "unusable or touching an unusable cell".
        for v in &mut room {
            *v = v.saturating_sub(1);
        }
        SafeCells { ok, room }
    }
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

    /// A lattice window is the grid built from the terrain on the same lines: cell for cell at
    /// the lattice's step (its box starts on a lattice line), at twice the step the highest of
    /// each 2 x 2 block, never below the grid built over the window's box at that step (whose
    /// edges are lattice edges); it covers the region asked for, within a cell; and it is
    /// refused when the region leaves the lattice or the grid would use another step.
    #[test]
    fn a_lattice_window_is_the_grid_on_the_lattice_lines() {
        let t = BezierTerrain::preset("rural-1").unwrap();
        let tb = t.bounds();
        let step = 0.37;
        let lat = CellMaxLattice::new(&t, tb, step, 4_000_000).expect("within the cap");
        let at = |fx: f64, fy: f64| [tb.x_min + fx * tb.width(), tb.y_min + fy * tb.height()];
        let (lo, hi) = (at(0.31, 0.27), at(0.72, 0.64));
        let region = Rect {
            x_min: lo[0],
            y_min: lo[1],
            x_max: hi[0],
            y_max: hi[1],
        };
        let w = lat
            .window(tb, region, step, 4_000_000)
            .expect("inside the lattice");
        assert!(w.x0 <= region.x_min && w.x0 > region.x_min - step);
        assert!(w.y0 <= region.y_min && w.y0 > region.y_min - step);
        assert!(w.x1 >= region.x_max && w.x1 < region.x_max + step);
        assert!(w.y1 >= region.y_max && w.y1 < region.y_max + step);
        let frac = |v: f64| ((v / step).round() - v / step).abs();
        assert!(frac(w.x0 - lat.bounds.x_min) < 1e-6 && frac(w.y0 - lat.bounds.y_min) < 1e-6);
        // (A hair inside the far lines, so that rounding cannot add a column.)
        let boxed = Rect {
            x_min: w.x0,
            y_min: w.y0,
            x_max: w.x1 - 1e-9 * step,
            y_max: w.y1 - 1e-9 * step,
        };
        let direct = CellMaxGrid::new(&t, boxed, step, 4_000_000);
        assert_eq!(direct.dims(), w.dims());
        for (k, (a, b)) in direct.v.iter().zip(&w.v).enumerate() {
            assert!(
                (a - b).abs() <= 1e-9 * a.abs().max(1.0),
                "cell {k}: {a} vs {b}"
            );
        }
        assert_eq!(w.near, neighbourhood_max(&w.v, w.nx, w.ny));
        // Twice the step: the highest of each 2 x 2 block of lattice cells.
        let w2 = lat
            .window(tb, region, 2.0 * step, 4_000_000)
            .expect("twice the step");
        assert!((w2.step() - 2.0 * step).abs() < 1e-12);
        assert!(w2.x0 <= region.x_min && w2.x1 >= region.x_max);
        assert!(w2.y0 <= region.y_min && w2.y1 >= region.y_max);
        let coarse = CellMaxGrid::new(&t, boxed, 2.0 * step, 4_000_000);
        assert_eq!(coarse.dims(), w2.dims());
        let (nx2, ny2) = w2.dims();
        let (mut above, mut cells) = (0, 0);
        for j in 0..ny2 {
            for i in 0..nx2 {
                let mut want = f64::NEG_INFINITY;
                for jj in 2 * j..(2 * j + 2).min(w.ny) {
                    for ii in 2 * i..(2 * i + 2).min(w.nx) {
                        want = want.max(w.v[jj * w.nx + ii]);
                    }
                }
                let got = w2.v[j * nx2 + i];
                assert_eq!(got.to_bits(), want.to_bits(), "coarse cell ({i}, {j})");
                let built = coarse.v[j * nx2 + i];
                assert!(
                    got >= built - 1e-9,
                    "({i}, {j}): {got} below the built {built}"
                );
                above += usize::from(got > built + 1e-9);
                cells += 1;
            }
        }
        // The built grid only walks a coarse square's edges; the window also holds the ground
        // inside it (a summit between the edges), so it is sometimes higher, never lower.
        assert!(above < cells, "{above} of {cells}");
        // Refused: another step, a step the cap would grow, a region beyond the lattice.
        assert!(lat.window(tb, region, 3.0 * step, 4_000_000).is_none());
        assert!(lat.window(tb, region, 1.5 * step, 4_000_000).is_none());
        assert!(lat.window(tb, region, step, 100).is_none());
        let small = CellMaxLattice::new(&t, region, step, 4_000_000).expect("within the cap");
        assert!(small.window(tb, tb, step, 4_000_000).is_none());
        assert!(CellMaxLattice::new(&t, tb, step, 100).is_none());
        // new_from falls back to the terrain when refused.
        let fallback = CellMaxGrid::new_from(Some(&small), &t, tb, step, 4_000_000);
        let own = CellMaxGrid::new(&t, tb, step, 4_000_000);
        assert_eq!(fallback.dims(), own.dims());
        assert!(fallback.v == own.v);
    }
}
