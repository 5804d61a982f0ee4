//! `terraplan checkpoints random` (DEM work, issue 2).

use clap::{Args, Subcommand};

use crate::error::CmdResult;

/// `terraplan checkpoints ...`
#[derive(Debug, Args)]
pub struct CheckpointsCmd {
    /// Sub-command.
    #[command(subcommand)]
    pub command: CheckpointsSub,
}

/// Checkpoint sub-commands.
#[derive(Debug, Subcommand)]
pub enum CheckpointsSub {
    /// Random checkpoints where flight at the ceiling keeps the clearance.
    Random(RandomArgs),
}

/// `checkpoints random`
#[derive(Debug, Args)]
pub struct RandomArgs {
    /// DEM tile file or directory.
    #[arg(long)]
    pub dem: std::path::PathBuf,
    /// How many checkpoints.
    #[arg(long, default_value_t = 40)]
    pub count: usize,
    /// Flight altitude / ceiling AL, metres AMSL.
    #[arg(long)]
    pub ceiling: f64,
    /// Clearance SD, metres.
    #[arg(long)]
    pub clearance: f64,
    /// RNG seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output CSV file.
    #[arg(long)]
    pub out: std::path::PathBuf,
}

/// Run `checkpoints`.
pub fn run(_cmd: CheckpointsCmd) -> CmdResult {
    Err(super::not_built("checkpoints"))
}
