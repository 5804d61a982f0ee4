//! The planner's views of elevation data: [`LocalDem`] (a tile set in local east/north metres)
//! and [`GridTerrain`] (a projected tile's native grid).

use std::path::Path;

use super::tileset::{Crs, Tile, TileSet};
use super::DemError;
use crate::geodesy::LocalFrame;
use crate::terrain::{Rect, Terrain};

/// Spacing of the precomputed local -> geographic mapping grid (metres).
pub const MAP_SPACING_M: f64 = 500.0;

/// Extra margin (metres) added to segment walks for the error of the precomputed mapping
/// (measured <= 5 mm, see the tests), so the walk stays conservative.
const MAP_ERROR_MARGIN_M: f64 = 0.02;

/// What the precomputed mapping yields.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Space {
    /// Fractional `[col, row]` index of the single tile.
    TileIndex,
    /// `[lat, lon]` degrees (several tiles).
    LatLon,
}

/// A coarse regular grid over the local plane holding the exact mapping at its nodes.
#[derive(Debug, Clone)]
struct CoarseMap {
    x0: f64,
    y0: f64,
    inv_h: f64,
    nx: usize,
    ny: usize,
    uv: Vec<[f64; 2]>,
    space: Space,
}

impl CoarseMap {
    #[inline]
    fn cell(&self, x: f64, y: f64) -> Option<(usize, usize, f64, f64)> {
        let gx = (x - self.x0) * self.inv_h;
        let gy = (y - self.y0) * self.inv_h;
        if !(gx >= 0.0 && gy >= 0.0) {
            return None;
        }
        let (i, j) = (gx as usize, gy as usize);
        if i + 1 >= self.nx || j + 1 >= self.ny {
            return None;
        }
        Some((i, j, gx - i as f64, gy - j as f64))
    }

    #[inline]
    fn corners(&self, i: usize, j: usize) -> [[f64; 2]; 4] {
        let k = j * self.nx + i;
        [
            self.uv[k],
            self.uv[k + 1],
            self.uv[k + self.nx],
            self.uv[k + self.nx + 1],
        ]
    }

    #[inline]
    fn map(&self, x: f64, y: f64) -> Option<[f64; 2]> {
        let (i, j, fx, fy) = self.cell(x, y)?;
        Some(bilerp(self.corners(i, j), fx, fy))
    }
}

#[inline]
fn bilerp(c: [[f64; 2]; 4], fx: f64, fy: f64) -> [f64; 2] {
    let mut out = [0.0; 2];
    for (k, o) in out.iter_mut().enumerate() {
        let a = c[0][k] + fx * (c[1][k] - c[0][k]);
        let b = c[2][k] + fx * (c[3][k] - c[2][k]);
        *o = a + fy * (b - a);
    }
    out
}

/// A tile set seen through a local east/north metric frame, as the planner's [`Terrain`]:
/// `x` east and `y` north in metres of the frame's tangent plane, heights in metres AMSL.
///
/// # Speed and accuracy
/// [`Terrain::height`] does not run the iterative [`LocalFrame::to_geo`]: the exact mapping
/// (to the tile's fractional post index, or to lat/lon for several tiles) is precomputed on a
/// [`MAP_SPACING_M`] grid over [`Terrain::bounds`] and interpolated bilinearly. The position
/// error is about `h^2 / (8 R)` = 5 mm for `h` = 500 m (tested); outside the precomputed grid
/// the exact (slow) path is used.
#[derive(Debug, Clone)]
pub struct LocalDem {
    tiles: TileSet,
    frame: LocalFrame,
    bounds: Rect,
    cell: f64,
    min_step_deg: f64,
    map: CoarseMap,
}

impl LocalDem {
    /// Adapt `tiles` to `frame`. The bounds are the largest local rectangle inside the
    /// coverage: a single tile's covered region, or for several tiles the bounding box of their
    /// extents (which is only all covered when the tiles are adjacent; holes give `None`
    /// heights). They are empty (`x_min > x_max`) when the frame's origin is far from the data.
    pub fn new(tiles: TileSet, frame: LocalFrame) -> Self {
        let bounds = inner_rect(&tiles, &frame);
        let cell = tiles.resolution_m();
        let space = if tiles.tiles().len() == 1 {
            Space::TileIndex
        } else {
            Space::LatLon
        };
        let (bx0, by0, bw, bh) = if bounds.x_min < bounds.x_max && bounds.y_min < bounds.y_max {
            (bounds.x_min, bounds.y_min, bounds.width(), bounds.height())
        } else {
            (0.0, 0.0, 0.0, 0.0)
        };
        let h = MAP_SPACING_M;
        let nx = (bw / h).ceil() as usize + 3;
        let ny = (bh / h).ceil() as usize + 3;
        let (x0, y0) = (bx0 - h, by0 - h);
        let mut uv = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                let (lat, lon) = frame.to_geo([x0 + i as f64 * h, y0 + j as f64 * h]);
                uv.push(match space {
                    Space::TileIndex => tiles.tiles()[0].index_of_geo(lat, lon),
                    Space::LatLon => [lat, lon],
                });
            }
        }
        let map = CoarseMap {
            x0,
            y0,

            inv_h: 1.0 / h,
            nx,
            ny,
            uv,
            space,
        };
        let min_step_deg = tiles
            .tiles()
            .iter()
            .map(|t| {
                if t.crs.is_geographic() {
                    t.step[0].min(t.step[1])
                } else {
                    t.step[0].min(t.step[1]) * t.crs.unit_m() / 111_000.0
                }
            })
            .fold(f64::INFINITY, f64::min);
        LocalDem {
            tiles,
            frame,
            bounds,
            cell,
            min_step_deg,
            map,
        }
    }

    /// A frame centred on the tiles' extent, and the DEM in it.
    pub fn centred(tiles: TileSet) -> Self {
        let (lat, lon) = tiles.extent().centre();
        Self::new(tiles, LocalFrame::new(lat, lon))
    }

    /// The underlying tiles.
    pub fn tiles(&self) -> &TileSet {
        &self.tiles
    }
    /// The local frame.
    pub fn frame(&self) -> &LocalFrame {
        &self.frame
    }

    /// Exact (slow) height: the frame's iterative inverse, then the tile set.
    pub fn height_exact(&self, x: f64, y: f64) -> Option<f64> {
        let (lat, lon) = self.frame.to_geo([x, y]);
        self.tiles.elevation(lat, lon)
    }

    /// The mapped position used by [`Terrain::height`] (tile index or lat/lon).
    fn mapped(&self, x: f64, y: f64) -> [f64; 2] {
        match self.map.map(x, y) {
            Some(uv) => uv,
            None => {
                let (lat, lon) = self.frame.to_geo([x, y]);
                match self.map.space {
                    Space::TileIndex => self.tiles.tiles()[0].index_of_geo(lat, lon),
                    Space::LatLon => [lat, lon],
                }
            }
        }
    }

    /// Local position `(lat, lon)` through the fast mapping (for tests of its accuracy).
    pub fn fast_geo(&self, x: f64, y: f64) -> (f64, f64) {
        let uv = self.mapped(x, y);
        match self.map.space {
            Space::TileIndex => self.tiles.tiles()[0].geo_of_index(uv),
            Space::LatLon => (uv[0], uv[1]),
        }
    }

    fn walk_piece(&self, ua: [f64; 2], ub: [f64; 2], margin_idx: f64) -> Option<f64> {
        match self.map.space {
            Space::TileIndex => {
                let t = &self.tiles.tiles()[0];
                t.grid
                    .max_on_chord(ua, ub, margin_idx)
                    .map(|v| v * t.unit_to_m)
            }
            Space::LatLon => {
                self.tiles
                    .max_along_margin((ua[0], ua[1]), (ub[0], ub[1]), margin_idx)
            }
        }
    }
}

/// Largest local rectangle inside the coverage, shrunk by 1 m.
fn inner_rect(tiles: &TileSet, frame: &LocalFrame) -> Rect {
    // Boundary polylines (W, E, S, N) of the covered region, as lat/lon.
    let n = 64;
    let mut edges: [Vec<(f64, f64)>; 4] = Default::default();
    if let [t] = tiles.tiles() {
        let [r0, r1, c0, c1] = t.inner;
        let (r0, r1, c0, c1) = (r0 as f64, r1 as f64, c0 as f64, c1 as f64);
        for i in 0..=n {
            let s = i as f64 / n as f64;
            edges[0].push(t.geo_of_index([c0, r0 + s * (r1 - r0)]));
            edges[1].push(t.geo_of_index([c1, r0 + s * (r1 - r0)]));
            edges[2].push(t.geo_of_index([c0 + s * (c1 - c0), r1]));
            edges[3].push(t.geo_of_index([c0 + s * (c1 - c0), r0]));
        }
    } else {
        let e = tiles.extent();
        for i in 0..=n {
            let s = i as f64 / n as f64;
            let lat = e.south + s * (e.north - e.south);
            let lon = e.west + s * (e.east - e.west);
            edges[0].push((lat, e.west));
            edges[1].push((lat, e.east));
            edges[2].push((e.south, lon));
            edges[3].push((e.north, lon));
        }
    }
    let local = |v: &Vec<(f64, f64)>| -> Vec<[f64; 2]> {
        v.iter().map(|&(la, lo)| frame.to_local(la, lo)).collect()
    };
    let w = local(&edges[0]);
    let e = local(&edges[1]);
    let s = local(&edges[2]);
    let nn = local(&edges[3]);
    let fold = |v: &[[f64; 2]], k: usize, max: bool| {
        v.iter().map(|p| p[k]).fold(
            if max {
                f64::NEG_INFINITY
            } else {
                f64::INFINITY
            },
            |a, b| if max { a.max(b) } else { a.min(b) },
        )
    };
    Rect {
        x_min: fold(&w, 0, true) + 1.0,
        x_max: fold(&e, 0, false) - 1.0,
        y_min: fold(&s, 1, true) + 1.0,
        y_max: fold(&nn, 1, false) - 1.0,
    }
}

impl Terrain for LocalDem {
    fn bounds(&self) -> Rect {
        self.bounds
    }

    #[inline]
    fn height(&self, x: f64, y: f64) -> Option<f64> {
        match self.map.space {
            Space::TileIndex => {
                let t = &self.tiles.tiles()[0];
                let [u, v] = self.mapped(x, y);
                t.grid.bilinear(u, v).map(|h| h * t.unit_to_m)
            }
            Space::LatLon => {
                let [lat, lon] = self.mapped(x, y);
                self.tiles.elevation(lat, lon)
            }
        }
    }

    /// Exact conservative cell walk: the segment is cut where it crosses the precomputed
    /// mapping grid; inside each coarse cell the mapping is bilinear, so the piece's image is
    /// within `|cross| * du * dv / 4` of the chord between its mapped ends; the chord is walked
    /// on the DEM grid widened by that bound plus the mapping error margin.
    fn max_height_on_segment(&self, a: [f64; 2], b: [f64; 2]) -> Option<f64> {
        let m = &self.map;
        // Parameters where the segment crosses coarse grid lines.
        let mut ts = vec![0.0, 1.0];
        for k in 0..2 {
            let (p, q) = (
                (a[k] - [m.x0, m.y0][k]) * m.inv_h,
                (b[k] - [m.x0, m.y0][k]) * m.inv_h,
            );
            if (q - p).abs() > 1e-12 {
                let (lo, hi) = (p.min(q).ceil() as i64, p.max(q).floor() as i64);
                for g in lo..=hi.min(lo + 1_000_000) {
                    let t = (g as f64 - p) / (q - p);
                    if t > 0.0 && t < 1.0 {
                        ts.push(t);
                    }
                }
            }
        }
        ts.sort_by(f64::total_cmp);
        // Mapping error margin in the walked space's units.
        let idx_per_m = match m.space {
            Space::TileIndex => {
                let (dx, dy) = self.tiles.tiles()[0].spacing_m();
                1.0 / dx.min(dy)
            }
            Space::LatLon => 1.0 / self.cell,
        };
        let seg_len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let mut best = f64::NEG_INFINITY;
        for w in ts.windows(2) {
            let (t0, t1) = (w[0], w[1]);
            if t1 - t0 < 1e-15 {
                continue;
            }
            let pa = [a[0] + t0 * (b[0] - a[0]), a[1] + t0 * (b[1] - a[1])];
            let pb = [a[0] + t1 * (b[0] - a[0]), a[1] + t1 * (b[1] - a[1])];
            let mid = [0.5 * (pa[0] + pb[0]), 0.5 * (pa[1] + pb[1])];
            let (ua, ub, dev_idx) = match m.cell(mid[0], mid[1]) {
                Some((i, j, _, _)) => {
                    let c = m.corners(i, j);
                    let f = |p: [f64; 2]| {
                        (
                            ((p[0] - m.x0) * m.inv_h - i as f64).clamp(0.0, 1.0),
                            ((p[1] - m.y0) * m.inv_h - j as f64).clamp(0.0, 1.0),
                        )
                    };
                    let (fa, fb) = (f(pa), f(pb));
                    let cross = [
                        c[0][0] - c[1][0] - c[2][0] + c[3][0],
                        c[0][1] - c[1][1] - c[2][1] + c[3][1],
                    ];
                    let d = ((fb.0 - fa.0) * (fb.1 - fa.1)).abs() / 4.0;
                    let dev = cross[0].abs().max(cross[1].abs()) * d;
                    let dev_idx = match m.space {
                        Space::TileIndex => dev,
                        // degrees -> cells of the finest tile (either axis)
                        Space::LatLon => dev / self.min_step_deg,
                    };
                    (
                        bilerp(c, fa.0, fa.1),
                        bilerp(c, fb.0, fb.1),
                        dev_idx + MAP_ERROR_MARGIN_M * idx_per_m,
                    )
                }
                None => {
                    // Outside the precomputed grid: exact ends, margin for the curvature of
                    // the image of a straight local line (< L^2 / (4 R)).
                    let piece = seg_len * (t1 - t0);
                    let curv = piece * piece / (4.0 * 6.3e6);
                    (
                        self.mapped(pa[0], pa[1]),
                        self.mapped(pb[0], pb[1]),
                        (curv + MAP_ERROR_MARGIN_M) * idx_per_m,
                    )
                }
            };
            best = best.max(self.walk_piece(ua, ub, dev_idx)?);
        }
        best.is_finite().then_some(best)
    }

    fn cell_size(&self) -> f64 {
        self.cell
    }

    fn height_range(&self) -> (f64, f64) {
        self.tiles.height_range()
    }

    /// The real posts inside the bounds (decimated by a whole stride), in local metres.
    fn grid_points(&self, max_points: usize) -> Vec<[f64; 3]> {
        let b = self.bounds;
        if !(b.x_min < b.x_max && b.y_min < b.y_max) {
            return Vec::new();
        }
        let cell = self.cell.max(1e-3);
        let est = (b.width() / cell) * (b.height() / cell);
        let stride = ((est / max_points.max(1) as f64).sqrt().ceil() as usize).max(1);
        let mut out = Vec::new();
        for t in self.tiles.tiles() {
            let [r0, r1, c0, c1] = t.inner;
            for r in (r0..=r1).step_by(stride) {
                for c in (c0..=c1).step_by(stride) {
                    let Some(h) = t.grid.post(r, c) else { continue };
                    let (lat, lon) = t.geo_of_index([c as f64, r as f64]);
                    let [x, y] = self.frame.to_local(lat, lon);
                    if b.contains(x, y) {
                        out.push([x, y, h * t.unit_to_m]);
                    }
                }
            }
        }
        out
    }
}

/// Which height unit a [`GridTerrain`] reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeightUnit {
    /// The file's own unit (feet for `sanfranciscos.dem`), as the paper's rural-4 case uses.
    Native,
    /// Metres.
    Metres,
}

/// A projected tile's native grid as a [`Terrain`]: `x` = easting, `y` = northing in the
/// file's metres (absolute UTM coordinates), heights in the chosen [`HeightUnit`].
#[derive(Debug, Clone)]
pub struct GridTerrain {
    tile: Tile,
    scale: f64,
    unit: HeightUnit,
    bounds: Rect,
}

impl GridTerrain {
    /// Read a projected tile (e.g. a USGS DEM or a UTM GeoTIFF).
    pub fn open(path: &Path, unit: HeightUnit) -> Result<Self, DemError> {
        let ts = TileSet::open_path(path)?;
        let tile = ts
            .tiles()
            .first()
            .cloned()
            .ok_or_else(|| DemError::format(path, "no tile"))?;
        Self::from_tile(tile, unit)
    }

    /// Wrap a projected tile; geographic tiles are refused (their native units are degrees).
    pub fn from_tile(tile: Tile, unit: HeightUnit) -> Result<Self, DemError> {
        if !matches!(tile.crs, Crs::Utm { .. }) {
            return Err(DemError::format(
                &tile.path,
                "GridTerrain needs a projected (metric) tile; this one is geographic lat/lon",
            ));
        }
        let [r0, r1, c0, c1] = tile.inner;
        let sw = tile.native_of_index([c0 as f64, r1 as f64]);
        let ne = tile.native_of_index([c1 as f64, r0 as f64]);
        let scale = match unit {
            HeightUnit::Native => 1.0,
            HeightUnit::Metres => tile.unit_to_m,
        };
        Ok(GridTerrain {
            bounds: Rect {
                x_min: sw[0],
                y_min: sw[1],
                x_max: ne[0],
                y_max: ne[1],
            },
            tile,
            scale,
            unit,
        })
    }

    /// The tile.
    pub fn tile(&self) -> &Tile {
        &self.tile
    }

    /// The height unit name: `"m"` or the file's unit.
    pub fn height_unit(&self) -> &'static str {
        match self.unit {
            HeightUnit::Native => self.tile.unit,
            HeightUnit::Metres => "m",
        }
    }

    /// The post at native `(easting, northing)` exactly, if there is one there.
    pub fn post_at(&self, x: f64, y: f64) -> Option<f64> {
        let [c, r] = self.tile.index_of_native(x, y);
        if (c - c.round()).abs() > 1e-6 || (r - r.round()).abs() > 1e-6 || c < -0.5 || r < -0.5 {
            return None;
        }
        self.tile
            .grid
            .post(r.round() as usize, c.round() as usize)
            .map(|v| v * self.scale)
    }
}

impl Terrain for GridTerrain {
    fn bounds(&self) -> Rect {
        self.bounds
    }
    #[inline]
    fn height(&self, x: f64, y: f64) -> Option<f64> {
        let [c, r] = self.tile.index_of_native(x, y);
        self.tile.grid.bilinear(c, r).map(|v| v * self.scale)
    }
    fn max_height_on_segment(&self, a: [f64; 2], b: [f64; 2]) -> Option<f64> {
        let ia = self.tile.index_of_native(a[0], a[1]);
        let ib = self.tile.index_of_native(b[0], b[1]);
        self.tile
            .grid
            .max_on_chord(ia, ib, 1e-9)
            .map(|v| v * self.scale)
    }
    fn cell_size(&self) -> f64 {
        self.tile.step[0].min(self.tile.step[1])
    }
    /// The south-west post of the data, when the posts are square (`height` interpolates the
    /// native grid bilinearly, and its axes are the local axes).
    fn post_origin(&self) -> Option<[f64; 2]> {
        let [sx, sy] = self.tile.step;
        ((sx - sy).abs() <= 1e-9 * sx).then_some([self.bounds.x_min, self.bounds.y_min])
    }
    fn height_range(&self) -> (f64, f64) {
        (
            self.tile.stats.min * self.scale,
            self.tile.stats.max * self.scale,
        )
    }
    fn grid_points(&self, max_points: usize) -> Vec<[f64; 3]> {
        let [r0, r1, c0, c1] = self.tile.inner;
        let n = ((r1 - r0 + 1) * (c1 - c0 + 1)) as f64;
        let stride = ((n / max_points.max(1) as f64).sqrt().ceil() as usize).max(1);
        let mut out = Vec::new();
        for r in (r0..=r1).step_by(stride) {
            for c in (c0..=c1).step_by(stride) {
                if let Some(h) = self.tile.grid.post(r, c) {
                    let [x, y] = self.tile.native_of_index([c as f64, r as f64]);
                    out.push([x, y, h * self.scale]);
                }
            }
        }
        out
    }
    fn units(&self) -> &'static str {
        match (self.unit, self.tile.unit) {
            (HeightUnit::Native, "ft") => "m (heights ft)",
            _ => "m",
        }
    }
}
