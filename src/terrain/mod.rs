//! The ground as the planner sees it: heights over a horizontal plane in local units.
//!
//! Real DEMs are adapted to this trait by [`crate::dem::LocalDem`] (local east/north metres,
//! heights in metres AMSL). The paper's synthetic terrains ([`bezier`], [`urban`]) implement it
//! in the paper's dimensionless "units".

pub mod bezier;
pub mod hills;
pub mod urban;

/// An axis-aligned rectangle in local horizontal coordinates (`x` east, `y` north).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Rect {
    /// Smallest x (west edge).
    pub x_min: f64,
    /// Smallest y (south edge).
    pub y_min: f64,
    /// Largest x (east edge).
    pub x_max: f64,
    /// Largest y (north edge).
    pub y_max: f64,
}

impl Rect {
    /// Width (x extent).
    pub fn width(&self) -> f64 {
        self.x_max - self.x_min
    }
    /// Height (y extent).
    pub fn height(&self) -> f64 {
        self.y_max - self.y_min
    }
    /// True when `(x, y)` lies inside or on the border.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.x_min && x <= self.x_max && y >= self.y_min && y <= self.y_max
    }
}

/// Ground heights over a local horizontal plane.
///
/// # Units
/// Horizontal coordinates and heights share one unit: metres for real DEMs (heights AMSL),
/// the paper's "units" for synthetic terrains. `x` is east, `y` is north.
///
/// Implementations must be cheap to query and thread-safe: the planner evaluates a whole
/// population in parallel.
pub trait Terrain: Send + Sync {
    /// Horizontal extent where heights are defined.
    fn bounds(&self) -> Rect;

    /// Ground height at `(x, y)`; `None` outside the coverage or over a void (never a fake 0).
    fn height(&self, x: f64, y: f64) -> Option<f64>;

    /// Conservative maximum ground height along the straight segment `a -> b`: no grid cell the
    /// segment crosses is missed. `None` when any part of the segment is outside the coverage
    /// or over a void.
    ///
    /// The default samples at a quarter of [`Terrain::cell_size`]; grid-backed implementations
    /// override it with an exact cell walk.
    fn max_height_on_segment(&self, a: [f64; 2], b: [f64; 2]) -> Option<f64> {
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let step = (self.cell_size() * 0.25).max(f64::MIN_POSITIVE);
        let n = ((len / step).ceil() as usize).max(1);
        let mut best = f64::NEG_INFINITY;
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let h = self.height(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))?;
            best = best.max(h);
        }
        Some(best)
    }

    /// Whether the ground along `a -> b` rises above `limit` by
    /// [`Terrain::max_height_on_segment`]'s measure, or is unknown there (outside the coverage,
    /// a void, NaN). Implementations may stop at the first part found above the limit.
    fn rises_above_on_segment(&self, a: [f64; 2], b: [f64; 2], limit: f64) -> bool {
        self.max_height_on_segment(a, b)
            .is_none_or(|h| h > limit || h.is_nan())
    }

    /// Typical horizontal spacing of the height posts (for choosing sampling steps).
    fn cell_size(&self) -> f64;

    /// Lowest and highest ground height over the whole terrain.
    fn height_range(&self) -> (f64, f64);

    /// Height posts `(x, y, h)` on a regular grid covering the terrain, decimated so that at
    /// most about `max_points` are returned (used to cluster terrain above the ceiling, GA_3/4).
    fn grid_points(&self, max_points: usize) -> Vec<[f64; 3]> {
        let b = self.bounds();
        let n = ((max_points.max(4)) as f64).sqrt().floor() as usize;
        let mut out = Vec::with_capacity(n * n);
        for j in 0..n {
            for i in 0..n {
                let x = b.x_min + b.width() * (i as f64 + 0.5) / n as f64;
                let y = b.y_min + b.height() * (j as f64 + 0.5) / n as f64;
                if let Some(h) = self.height(x, y) {
                    out.push([x, y, h]);
                }
            }
        }
        out
    }

    /// True when the ground is continuous, so that re-interpolating it bilinearly from a
    /// finer grid of its own heights stays close to it (DEMs, Bezier surfaces). Terrain with
    /// vertical walls (the urban prisms) returns false: a resampled wall leans, and a path
    /// that grazes the leaning wall would pass an optimiser's cache and fail the terrain itself.
    fn continuous(&self) -> bool {
        true
    }

    /// Where the terrain's own posts lie, when its `height` is the bilinear interpolation of
    /// posts on a regular grid aligned with the local axes, `cell_size()` apart: the position
    /// of one post. A height cache with its posts on exactly these points reproduces the
    /// terrain, so it needs no finer step. `None` (the default) for any other terrain.
    fn post_origin(&self) -> Option<[f64; 2]> {
        None
    }

    /// Unit name for reports: `"m"` or `"units"`.
    fn units(&self) -> &'static str {
        "m"
    }
}
