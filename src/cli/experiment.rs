//! `terraplan experiment` (planner work, issue 3).

use clap::Args;

use crate::error::CmdResult;

/// `terraplan experiment`
#[derive(Debug, Args)]
pub struct ExperimentArgs {}

/// Run `experiment`.
pub fn run(_args: ExperimentArgs) -> CmdResult {
    Err(super::not_built("experiment"))
}
