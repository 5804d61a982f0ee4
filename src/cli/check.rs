//! `terraplan check`: any `.plan`/`.waypoints` mission against a DEM, leg by leg.

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use crate::error::{CmdResult, Exit, Failure, WithExit};
use crate::mission::check::{self, CheckError, CheckOptions, CheckReport};

/// `terraplan check`
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Mission file (.plan or .waypoints/.txt).
    pub mission: PathBuf,
    /// DEM tile file(s) or directories (SRTM .hgt, GeoTIFF, USGS DEM).
    #[arg(long, required = true, num_args = 1..)]
    pub dem: Vec<PathBuf>,
    /// Required clearance above terrain along every leg, metres.
    #[arg(long)]
    pub clearance: f64,
    /// Checkpoints the path must pass within --radius (CSV `lat,lon[,name]` with a header, or GeoJSON).
    #[arg(long, requires = "radius")]
    pub checkpoints: Option<PathBuf>,
    /// Camera radius for the checkpoints, metres.
    #[arg(long)]
    pub radius: Option<f64>,
    /// Print a machine-readable JSON report instead of text.
    #[arg(long)]
    pub json: bool,
}

/// The JSON report: the inputs plus the check result.
#[derive(serde::Serialize)]
struct JsonReport<'a> {
    mission: String,
    dem: Vec<String>,
    ok: bool,
    #[serde(flatten)]
    report: &'a CheckReport,
}

/// Run `check`. Exit 0 when safe and covered, 1 otherwise, 3 on bad input.
pub fn run(args: CheckArgs) -> CmdResult {
    if !(args.clearance.is_finite() && args.clearance >= 0.0) {
        return Err(Failure::new(
            Exit::Usage,
            anyhow::anyhow!("--clearance must be a number >= 0, got {}", args.clearance),
        ));
    }
    if let Some(r) = args.radius {
        if !(r.is_finite() && r > 0.0) {
            return Err(Failure::new(
                Exit::Usage,
                anyhow::anyhow!("--radius must be a number > 0, got {r}"),
            ));
        }
    }
    let mission = crate::mission::io::read_mission(&args.mission).exit(Exit::BadInput)?;
    let dem = crate::dem::TileSet::open(&args.dem).exit(Exit::BadInput)?;
    let checkpoints = match &args.checkpoints {
        Some(p) => crate::checkpoints::load(p)
            .with_context(|| format!("{}", p.display()))
            .exit(Exit::BadInput)?
            .into_iter()
            .map(|c| (c.name, c.lat, c.lon))
            .collect(),
        None => Vec::new(),
    };
    let opts = CheckOptions {
        clearance: args.clearance,
        checkpoints,
        radius: args.radius,
    };
    let report = check::check(&mission, &dem, &opts).map_err(|e| {
        let exit = match e {
            CheckError::Options(_) => Exit::Usage,
            _ => Exit::BadInput,
        };
        Failure::new(
            exit,
            anyhow::Error::new(e).context(format!("{}", args.mission.display())),
        )
    })?;
    let name = args.mission.display().to_string();
    let out = if args.json {
        let j = JsonReport {
            mission: name,
            dem: args.dem.iter().map(|p| p.display().to_string()).collect(),
            ok: report.ok(),
            report: &report,
        };
        let mut s = serde_json::to_string_pretty(&j).exit(Exit::Internal)?;
        s.push('\n');
        s
    } else {
        check::render_text(&report, &name)
    };
    let mut stdout = std::io::stdout().lock();
    stdout
        .write_all(out.as_bytes())
        .and_then(|_| stdout.flush())
        .exit(Exit::Output)?;
    Ok(if report.ok() {
        Exit::Ok
    } else {
        Exit::Findings
    })
}
