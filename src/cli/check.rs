//! `terraplan check` (flyable-mission work, issue 4).

use clap::Args;

use crate::error::CmdResult;

/// `terraplan check`
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Mission file (.plan or .waypoints).
    pub mission: std::path::PathBuf,
}

/// Run `check`.
pub fn run(_args: CheckArgs) -> CmdResult {
    Err(super::not_built("check"))
}
