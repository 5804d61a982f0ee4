//! `check`: any `.plan`/`.waypoints` mission against a DEM, leg by leg.

use std::path::PathBuf;

use anyhow::Context;

use super::AppError;
use crate::error::{Exit, WithExit};
use crate::mission::check::{self, CheckError, CheckOptions, CheckReport};

/// What to check (validated).
#[derive(Debug, Clone)]
pub struct CheckConfig {
    /// The mission file.
    pub mission: PathBuf,
    /// DEM tile files or directories.
    pub dem: Vec<PathBuf>,
    /// Required clearance above the terrain along every leg, metres.
    pub clearance: f64,
    /// Checkpoints that must be covered within `radius`.
    pub checkpoints: Option<PathBuf>,
    /// Camera radius, metres.
    pub radius: Option<f64>,
}

/// Read the mission, the DEM and the checkpoints, and check every leg. The report says
/// whether the mission is safe and covers the checkpoints (exit 0 or 1 in the CLI); a bad
/// input is exit 3.
pub fn check_mission(cfg: &CheckConfig) -> Result<CheckReport, AppError> {
    let mission = crate::mission::io::read_mission(&cfg.mission).exit(Exit::BadInput)?;
    let dem = crate::dem::TileSet::open(&cfg.dem).exit(Exit::BadInput)?;
    let checkpoints = match &cfg.checkpoints {
        Some(p) => crate::checkpoints::load(p)
            .with_context(|| format!("{}", p.display()))
            .exit(Exit::BadInput)?
            .into_iter()
            .map(|c| (c.name, c.lat, c.lon))
            .collect(),
        None => Vec::new(),
    };
    let opts = CheckOptions {
        clearance: cfg.clearance,
        checkpoints,
        radius: cfg.radius,
    };
    check::check(&mission, &dem, &opts).map_err(|e| {
        let exit = match e {
            CheckError::Options(_) => Exit::Usage,
            _ => Exit::BadInput,
        };
        AppError::new(
            exit,
            anyhow::Error::new(e).context(format!("{}", cfg.mission.display())),
        )
    })
}
