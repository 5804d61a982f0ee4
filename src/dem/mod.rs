//! Real elevation tiles with geographic coordinates.
//!
//! Readers: [`srtm`] (`.hgt`), [`geotiff`] (GeoTIFF), [`usgs`] (USGS ASCII DEM). A [`TileSet`]
//! holds one or more tiles and samples them seamlessly by latitude/longitude; [`LocalDem`]
//! adapts a tile set to the planner's [`crate::terrain::Terrain`] trait in local metres.
//! [`GridTerrain`] exposes a projected tile's native grid (UTM metres, heights optionally in the
//! file's own unit) for the paper's rural-4 experiment.
//!
//! # Units
//! Latitude/longitude are WGS84 degrees; elevations are metres above the EGM96 geoid (what
//! autopilots call AMSL) unless a type says otherwise. Tiles on another datum (NAD27 USGS
//! DEMs) are converted on the fly (see [`crate::geodesy::Datum`] for the accuracy).

pub mod geotiff;
pub mod grid;
mod local;
pub mod srtm;
mod tileset;
pub mod usgs;

use std::path::{Path, PathBuf};

pub use local::{GridTerrain, HeightUnit, LocalDem};
pub use tileset::{Crs, Format, Tile, TileSet};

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

impl DemError {
    /// A format error naming `path`.
    pub fn format(path: &Path, reason: impl Into<String>) -> Self {
        DemError::Format {
            path: path.to_path_buf(),
            reason: reason.into(),
        }
    }
    /// An I/O error naming `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        DemError::Io {
            path: path.to_path_buf(),
            source,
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
