//! `terraplan dem info|sample` (DEM work, issue 2).

use clap::{Args, Subcommand};

use crate::error::CmdResult;

/// `terraplan dem ...`
#[derive(Debug, Args)]
pub struct DemCmd {
    /// Sub-command.
    #[command(subcommand)]
    pub command: DemSub,
}

/// DEM sub-commands.
#[derive(Debug, Subcommand)]
pub enum DemSub {
    /// Describe tiles: format, extent, resolution, datum, min/max, voids.
    Info(InfoArgs),
    /// Sample elevations at points.
    Sample(SampleArgs),
}

/// `dem info`
#[derive(Debug, Args)]
pub struct InfoArgs {
    /// Tile files or directories.
    #[arg(required = true)]
    pub paths: Vec<std::path::PathBuf>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `dem sample`
#[derive(Debug, Args)]
pub struct SampleArgs {
    /// Tile file or directory.
    pub path: std::path::PathBuf,
    /// A point `LAT,LON` (repeatable).
    #[arg(long = "at", required = true, allow_hyphen_values = true)]
    pub at: Vec<String>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// Run `dem`.
pub fn run(_cmd: DemCmd) -> CmdResult {
    Err(super::not_built("dem"))
}
