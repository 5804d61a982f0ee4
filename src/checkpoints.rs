//! Checkpoint sets: CSV `lat,lon[,name]` and GeoJSON Points; validation; random generation.
//!
//! STATUS: interface skeleton; the DEM work fills it in (issue 2).

use std::path::Path;

/// A checkpoint the UAV must pass within the camera radius.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Checkpoint {
    /// Name (from the file, or `cp<N>` when it has none).
    pub name: String,
    /// Latitude, degrees WGS84.
    pub lat: f64,
    /// Longitude, degrees WGS84.
    pub lon: f64,
}

/// Errors reading or validating checkpoints; each names the file and, where it applies, the checkpoint.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CheckpointError {
    /// Any problem, with its message.
    #[error("{0}")]
    Invalid(String),
}

/// Read a checkpoint file (`.csv` or `.geojson`/`.json`).
pub fn load(_path: &Path) -> Result<Vec<Checkpoint>, CheckpointError> {
    todo!("dem work")
}
