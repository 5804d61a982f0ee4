//! Real elevation tiles with geographic coordinates.
//!
//! Readers: [`srtm`] (`.hgt`), [`geotiff`] (GeoTIFF), [`usgs`] (USGS ASCII DEM). A [`TileSet`]
//! holds one or more tiles and samples them seamlessly by latitude/longitude; [`LocalDem`]
//! adapts a tile set to the planner's [`Terrain`] trait in local metres.
//!
//! STATUS: interface skeleton; the DEM work fills it in (issue 2).

pub mod geotiff;
pub mod srtm;
pub mod usgs;

use std::path::{Path, PathBuf};

use crate::geodesy::LocalFrame;
use crate::terrain::{Rect, Terrain};

/// Errors from reading or querying elevation tiles. Each names the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DemError {
    /// Reading the file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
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

/// One or more tiles sampled seamlessly by latitude/longitude.
#[derive(Debug)]
pub struct TileSet {
    _private: (),
}

impl TileSet {
    /// Open files and/or directories of tiles (format by extension and content).
    pub fn open(_paths: &[PathBuf]) -> Result<TileSet, DemError> {
        todo!("dem work")
    }

    /// Open a single path (file or directory).
    pub fn open_path(path: &Path) -> Result<TileSet, DemError> {
        Self::open(&[path.to_path_buf()])
    }

    /// Bilinear ground elevation in metres AMSL; `None` over voids and outside coverage.
    pub fn elevation(&self, _lat: f64, _lon: f64) -> Option<f64> {
        todo!("dem work")
    }

    /// Conservative maximum elevation along the great-circle-ish straight segment `a -> b`
    /// (`(lat, lon)` pairs); `None` when any part is void or outside coverage.
    pub fn max_along(&self, _a: (f64, f64), _b: (f64, f64)) -> Option<f64> {
        todo!("dem work")
    }

    /// The union extent of the tiles.
    pub fn extent(&self) -> GeoExtent {
        todo!("dem work")
    }

    /// Finest post spacing in degrees (latitude direction).
    pub fn resolution_deg(&self) -> f64 {
        todo!("dem work")
    }

    /// Lowest and highest valid elevation (metres).
    pub fn height_range(&self) -> (f64, f64) {
        todo!("dem work")
    }
}

/// A tile set seen through a local east/north metric frame, as the planner's [`Terrain`].
#[derive(Debug)]
pub struct LocalDem {
    tiles: TileSet,
    frame: LocalFrame,
}

impl LocalDem {
    /// Adapt `tiles` to `frame`.
    pub fn new(tiles: TileSet, frame: LocalFrame) -> Self {
        LocalDem { tiles, frame }
    }
    /// The underlying tiles.
    pub fn tiles(&self) -> &TileSet {
        &self.tiles
    }
    /// The local frame.
    pub fn frame(&self) -> &LocalFrame {
        &self.frame
    }
}

impl Terrain for LocalDem {
    fn bounds(&self) -> Rect {
        todo!("dem work")
    }
    fn height(&self, x: f64, y: f64) -> Option<f64> {
        let (lat, lon) = self.frame.to_geo([x, y]);
        self.tiles.elevation(lat, lon)
    }
    fn cell_size(&self) -> f64 {
        todo!("dem work")
    }
    fn height_range(&self) -> (f64, f64) {
        self.tiles.height_range()
    }
}
