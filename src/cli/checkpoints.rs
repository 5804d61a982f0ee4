//! `terraplan checkpoints random` (DEM work, issue 2).

use clap::{Args, Subcommand};

use crate::app::limits;
use crate::checkpoints::{self as cps, RandomOptions};
use crate::cli::say;
use crate::dem::TileSet;
use crate::error::{CmdResult, Exit, Failure, WithExit};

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
    /// Validate a checkpoint file (CSV or GeoJSON) against a DEM, ceiling and clearance.
    Check(CheckArgs),
}

/// `checkpoints check`
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Checkpoint file (.csv or .geojson).
    pub file: std::path::PathBuf,
    /// DEM tile file or directory.
    #[arg(long)]
    pub dem: std::path::PathBuf,
    /// Flight altitude / ceiling AL, metres AMSL.
    #[arg(long, default_value_t = 3700.0)]
    pub ceiling: f64,
    /// Clearance SD, metres.
    #[arg(long, default_value_t = 50.0)]
    pub clearance: f64,
    /// Camera radius Rc, metres (as `plan --radius`): a checkpoint whose DEM cell holds a post
    /// above AL - SD is accepted when a point within 0.9 Rc clears that cell rule. Without it
    /// the checkpoint's own cell must clear.
    #[arg(long)]
    pub radius: Option<f64>,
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
    /// Output file: CSV, or GeoJSON when it ends in .geojson/.json.
    #[arg(long)]
    pub out: std::path::PathBuf,
    /// Minimum distance between checkpoints, metres (default 0.3 * sqrt(area / count)).
    #[arg(long)]
    pub min_separation: Option<f64>,
    /// Distance kept from the DEM's edge, metres.
    #[arg(long, default_value_t = 500.0)]
    pub margin: f64,
}

/// Run `checkpoints`.
pub fn run(cmd: CheckpointsCmd) -> CmdResult {
    match cmd.command {
        CheckpointsSub::Random(a) => random(a),
        CheckpointsSub::Check(a) => check(a),
    }
}

fn check(a: CheckArgs) -> CmdResult {
    limits::CEILING.check(a.ceiling)?;
    limits::CLEARANCE.check(a.clearance)?;
    let (list, at) = cps::load_located(&a.file).exit(Exit::BadInput)?;
    let tiles = TileSet::open_path(&a.dem).exit(Exit::BadInput)?;
    limits::CHECK_RADIUS.check_opt(a.radius)?;
    let radius = a.radius.unwrap_or(0.0);
    cps::validate_located(&a.file, &list, &at, &tiles, a.ceiling, a.clearance, radius)
        .exit(Exit::BadInput)?;
    say!(
        "{}: {} checkpoints valid over {} (terrain <= {} m AMSL)",
        a.file.display(),
        list.len(),
        a.dem.display(),
        a.ceiling - a.clearance
    )?;
    Ok(Exit::Ok)
}

fn random(a: RandomArgs) -> CmdResult {
    let bad = |m: String| Failure::new(Exit::BadInput, anyhow::anyhow!(m));
    limits::CEILING.check(a.ceiling)?;
    limits::CLEARANCE.check(a.clearance)?;
    limits::COUNT.check(a.count as u64)?;
    limits::MARGIN.check(a.margin)?;
    limits::MIN_SEPARATION.check_opt(a.min_separation)?;
    let tiles = TileSet::open_path(&a.dem).exit(Exit::BadInput)?;
    let opts = RandomOptions {
        count: a.count,
        ceiling: a.ceiling,
        clearance: a.clearance,
        seed: a.seed,
        min_separation: a.min_separation,
        margin: a.margin,
    };
    let list = cps::random(&tiles, &opts).map_err(|e| bad(format!("{}: {e}", a.dem.display())))?;
    if list.len() >= 3 {
        cps::validate_file(&a.out, &list, &tiles, a.ceiling, a.clearance).exit(Exit::Internal)?;
    }
    cps::save(&a.out, &list).exit(Exit::Output)?;
    eprintln!(
        "wrote {} checkpoints to {} (seed {}, terrain <= {} m AMSL)",
        list.len(),
        a.out.display(),
        a.seed,
        a.ceiling - a.clearance
    );
    Ok(Exit::Ok)
}
