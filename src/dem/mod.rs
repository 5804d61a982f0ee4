//! Real elevation tiles with geographic coordinates.
//!
//! Readers: [`srtm`] (`.hgt`, `.hgt.zip`), [`geotiff`] (GeoTIFF, Copernicus DEM COG tiles),
//! [`usgs`] (USGS ASCII DEM), [`ascii`] (ESRI ASCII grid with `.prj`). A [`TileSet`]
//! holds one or more tiles and samples them seamlessly by latitude/longitude; [`LocalDem`]
//! adapts a tile set to the planner's [`crate::terrain::Terrain`] trait in local metres.
//! [`GridTerrain`] exposes a projected tile's native grid (UTM metres, heights optionally in the
//! file's own unit) for the paper's rural-4 experiment.
//!
//! # Units
//! Latitude/longitude are WGS84 degrees; elevations are metres above the EGM96 geoid (what
//! autopilots call AMSL) unless a type says otherwise. Tiles on another datum (NAD27 USGS
//! DEMs) are converted on the fly (see [`crate::geodesy::Datum`] for the accuracy).

pub mod ascii;
pub mod geotiff;
pub mod grid;
mod local;
pub mod srtm;
mod tileset;
pub mod usgs;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

pub use local::{GridTerrain, HeightUnit, LocalDem};
pub use tileset::{Crs, Format, ProjCrs, Tile, TileSet};

/// Default largest number of posts one tile may hold: 100 million (400 MB as float32; an SRTM1
/// tile has 13 million, a 10k x 10k GeoTIFF 100 million). Raised with the environment variable
/// `TERRAPLAN_MAX_DEM_CELLS` or `terraplan dem ... --max-dem-cells N` ([`set_max_cells`]).
pub const DEFAULT_MAX_CELLS: u64 = 100_000_000;

/// Environment variable that raises (or lowers) [`DEFAULT_MAX_CELLS`].
pub const MAX_CELLS_ENV: &str = "TERRAPLAN_MAX_DEM_CELLS";

/// Plausible elevations in metres: posts outside `-500 ..= 9000` (voids aside) are implausible
/// for ground heights; a tile with more than [`MAX_IMPLAUSIBLE_FRACTION`] of them is refused as
/// not an elevation model (random bytes, a wrong byte order, a bathymetry or radar product),
/// a tile with fewer is read and `dem info` notes them.
pub const PLAUSIBLE_M: (f64, f64) = (-500.0, 9000.0);

/// See [`PLAUSIBLE_M`]: 1% of the valid posts.
pub const MAX_IMPLAUSIBLE_FRACTION: f64 = 0.01;

static MAX_CELLS_OVERRIDE: AtomicU64 = AtomicU64::new(0);

/// Override the per-tile post limit for this process (0 = back to the environment/default).
pub fn set_max_cells(n: u64) {
    MAX_CELLS_OVERRIDE.store(n, Ordering::Relaxed);
}

thread_local! {
    static MAX_CELLS_THREAD: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

/// Run `f` with the per-tile post limit set to `n` on this thread only (fuzz tests bound their
/// memory this way without changing the limit for other threads).
pub fn with_max_cells<T>(n: u64, f: impl FnOnce() -> T) -> T {
    let old = MAX_CELLS_THREAD.with(|c| c.replace(n));
    let out = f();
    MAX_CELLS_THREAD.with(|c| c.set(old));
    out
}

/// The per-tile post limit in force: [`with_max_cells`] on this thread, else [`set_max_cells`], else `TERRAPLAN_MAX_DEM_CELLS`, else
/// [`DEFAULT_MAX_CELLS`]. A malformed environment value is ignored (the default applies).
pub fn max_cells() -> u64 {
    let t = MAX_CELLS_THREAD.with(std::cell::Cell::get);
    if t > 0 {
        return t;
    }
    match MAX_CELLS_OVERRIDE.load(Ordering::Relaxed) {
        0 => std::env::var(MAX_CELLS_ENV)
            .ok()
            .and_then(|v| v.trim().replace('_', "").parse::<u64>().ok())
            .filter(|&n| n > 0)
            .unwrap_or(DEFAULT_MAX_CELLS),
        n => n,
    }
}

/// Refuse a raster of `rows x cols` posts above [`max_cells`], before anything is allocated.
pub fn check_cells(path: &Path, rows: u64, cols: u64) -> Result<(), DemError> {
    let n = rows.saturating_mul(cols);
    let max = max_cells();
    if n > max {
        return Err(DemError::format(
            path,
            format!(
                "{cols} x {rows} = {n} posts is more than the limit of {max} posts per tile \
                 (a corrupt or hostile header, or a huge tile: raise the limit with \
                 {MAX_CELLS_ENV}=N or --max-dem-cells N)"
            ),
        ));
    }
    Ok(())
}

/// Errors from reading or querying elevation tiles. Each names the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DemError {
    /// Reading the file failed.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error (in the message, deliberately not a `source()`, so a `{:#}`
        /// chain prints it once).
        error: std::io::Error,
    },
    /// The file is not a valid tile of its format.
    #[error("{path}: {reason}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

impl DemError {
    /// A format error naming `path`.
    pub fn format(path: &Path, reason: impl Into<String>) -> Self {
        DemError::Format {
            path: path.to_path_buf(),
            reason: reason.into(),
        }
    }
    /// An I/O error naming `path`.
    pub fn io(path: &Path, error: std::io::Error) -> Self {
        DemError::Io {
            path: path.to_path_buf(),
            error,
        }
    }
}

/// A geographic extent in degrees (WGS84).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GeoExtent {
    /// Southern edge latitude.
    pub south: f64,
    /// Northern edge latitude.
    pub north: f64,
    /// Western edge longitude.
    pub west: f64,
    /// Eastern edge longitude.
    pub east: f64,
}

impl GeoExtent {
    /// True when `(lat, lon)` lies inside or on the border.
    pub fn contains(&self, lat: f64, lon: f64) -> bool {
        lat >= self.south && lat <= self.north && lon >= self.west && lon <= self.east
    }
    /// The centre `(lat, lon)`.
    pub fn centre(&self) -> (f64, f64) {
        (
            0.5 * (self.south + self.north),
            0.5 * (self.west + self.east),
        )
    }
}
