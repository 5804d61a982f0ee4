//! `check`: any `.plan`/`.waypoints` mission against a DEM, leg by leg, and its flight-time
//! estimate against an endurance ([`crate::mission::endurance`]).

use std::path::PathBuf;

use anyhow::Context;

use super::AppError;
use crate::error::{Exit, WithExit};
use crate::mission::check::{self, CheckError, CheckOptions, CheckReport};
use crate::mission::endurance::{self, FlightTime, Limits, Model, Verdict};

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

/// The endurance part of a check: the estimate, and the verdict when limits were given.
#[derive(Debug, Clone, serde::Serialize)]
pub struct EnduranceCheck {
    /// The flight-time estimate of the mission.
    pub flight_time: FlightTime,
    /// The verdict against the limits (`None` when no limit was given).
    pub verdict: Option<Verdict>,
}

impl EnduranceCheck {
    /// False when a limit was given and the mission does not fit it.
    pub fn ok(&self) -> bool {
        self.verdict.as_ref().is_none_or(|v| v.fits)
    }
}

/// Read the mission, the DEM and the checkpoints, and check every leg. The report says
/// whether the mission is safe and covers the checkpoints (exit 0 or 1 in the CLI); a bad
/// input is exit 3.
pub fn check_mission(cfg: &CheckConfig) -> Result<CheckReport, AppError> {
    check_mission_with(cfg, &Limits::none(), &Model::default()).map(|r| r.0)
}

/// [`check_mission`], plus the flight-time estimate of the mission with `model` and its
/// verdict against `limits` (exit 1 in the CLI when it does not fit).
pub fn check_mission_with(
    cfg: &CheckConfig,
    limits: &Limits,
    model: &Model,
) -> Result<(CheckReport, EnduranceCheck), AppError> {
    limits
        .validate()
        .map_err(|e| AppError::new(Exit::Usage, anyhow::anyhow!(e)))?;
    model
        .validate()
        .map_err(|e| AppError::new(Exit::Usage, anyhow::anyhow!(e)))?;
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
    let report = check::check(&mission, &dem, &opts).map_err(|e| {
        let exit = match e {
            CheckError::Options(_) => Exit::Usage,
            _ => Exit::BadInput,
        };
        AppError::new(
            exit,
            anyhow::Error::new(e).context(format!("{}", cfg.mission.display())),
        )
    })?;
    let flight_time = endurance::estimate(&mission, model);
    let verdict = limits.any().then(|| limits.verdict(&flight_time));
    Ok((
        report,
        EnduranceCheck {
            flight_time,
            verdict,
        },
    ))
}
