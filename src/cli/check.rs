//! `terraplan check`: any `.plan`/`.waypoints` mission against a DEM, leg by leg.

use std::io::Write;
use std::path::PathBuf;

use clap::Args;

use crate::app::check::EnduranceCheck;
use crate::app::{self, check::CheckConfig, limits};
use crate::error::{CmdResult, Exit, Failure, WithExit};
use crate::mission::check::{self, CheckReport};
use crate::mission::endurance::{self, Limits, Model};

/// `terraplan check`
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Mission file (.plan or .waypoints/.txt), or a directory `terraplan plan` wrote: every
    /// sortie's mission.plan (or its one mission.plan) is checked, and the checkpoints' coverage
    /// by the set.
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
    /// Horizontal speed of the flight-time estimate, m/s [default: the mission's hoverSpeed for
    /// a copter, cruiseSpeed otherwise; 5 / 15 when the file has none].
    #[arg(long, value_name = "M/S")]
    pub speed: Option<f64>,
    /// Climb and descent rate of the flight-time estimate, m/s [default: 3].
    #[arg(long, value_name = "M/S")]
    pub climb_rate: Option<f64>,
    /// Endurance and flight-time options (issue #16.1).
    #[command(flatten)]
    pub endurance: EnduranceArgs,
}

/// `--endurance`, `--max-distance`, `--reserve` and the speeds of the flight-time estimate,
/// shared by `check` and `plan`.
#[derive(Debug, Args, Clone, Default)]
pub struct EnduranceArgs {
    /// Endurance of one battery, minutes: the estimated flight time must fit it less --reserve
    /// (`check`: exit 1 otherwise; `plan`: split into sorties that do).
    #[arg(long, value_name = "MIN")]
    pub endurance: Option<f64>,
    /// Largest distance per flight, km (less --reserve), like --endurance.
    #[arg(long, value_name = "KM")]
    pub max_distance: Option<f64>,
    /// Part of --endurance / --max-distance kept in reserve, percent [default: 20].
    #[arg(long, value_name = "PCT")]
    pub reserve: Option<f64>,
}

impl EnduranceArgs {
    /// The limits these flags give (exit 2 naming the flag when a number is bad).
    pub fn limits(&self) -> Result<Limits, Failure> {
        let l = Limits {
            endurance_s: self.endurance.map(|m| m * 60.0),
            max_distance_m: self.max_distance.map(|k| k * 1000.0),
            reserve_pct: self.reserve.unwrap_or(endurance::DEFAULT_RESERVE_PCT),
        };
        l.validate()
            .map_err(|e| Failure::new(Exit::Usage, anyhow::anyhow!(e)))?;
        if let (Some(r), false) = (self.reserve, l.any()) {
            eprintln!(
                "terraplan: note: --reserve {r} has no effect without --endurance or --max-distance"
            );
        }
        Ok(l)
    }
}

/// The JSON report: the inputs plus the check result.
#[derive(serde::Serialize)]
struct JsonReport<'a> {
    mission: String,
    dem: Vec<String>,
    ok: bool,
    #[serde(flatten)]
    report: &'a CheckReport,
    /// The flight-time estimate and the endurance verdict.
    endurance: &'a EnduranceCheck,
}

/// Turn the flags into a validated [`CheckConfig`].
pub fn construct_config(args: &CheckArgs) -> Result<CheckConfig, Failure> {
    limits::CLEARANCE.check(args.clearance)?;
    limits::CHECK_RADIUS.check_opt(args.radius)?;
    Ok(CheckConfig {
        mission: args.mission.clone(),
        dem: args.dem.clone(),
        clearance: args.clearance,
        checkpoints: args.checkpoints.clone(),
        radius: args.radius,
    })
}

/// The flight-time model of `check`'s flags.
fn model(args: &CheckArgs) -> Result<Model, Failure> {
    for (flag, v) in [("--speed", args.speed), ("--climb-rate", args.climb_rate)] {
        if let Some(v) = v {
            if !(v.is_finite() && v > 0.0 && v <= 1000.0) {
                return Err(Failure::new(
                    Exit::Usage,
                    anyhow::anyhow!(
                        "{flag} {v}: need a finite number of m/s above 0 and at most 1000"
                    ),
                ));
            }
        }
    }
    let d = Model::default();
    Ok(Model {
        speed_override: args.speed,
        climb_rate: args.climb_rate.unwrap_or(d.climb_rate),
        descent_rate: args.climb_rate.unwrap_or(d.descent_rate),
        ..d
    })
}

/// Run `check`. Exit 0 when safe, covered and within the endurance, 1 otherwise, 2 on bad
/// flags, 3 on bad input.
pub fn run(args: CheckArgs) -> CmdResult {
    let limits = args.endurance.limits()?;
    let model = model(&args)?;
    if args.mission.is_dir() {
        return run_dir(&args, &limits, &model);
    }
    let (report, flight) =
        app::check::check_mission_with(&construct_config(&args)?, &limits, &model)?;
    let name = args.mission.display().to_string();
    let out = if args.json {
        let j = JsonReport {
            mission: name,
            dem: args.dem.iter().map(|p| p.display().to_string()).collect(),
            ok: report.ok() && flight.ok(),
            report: &report,
            endurance: &flight,
        };
        let mut s = serde_json::to_string_pretty(&j).exit(Exit::Internal)?;
        s.push('\n');
        s
    } else {
        let mut s = check::render_text(&report, &name);
        push_endurance(&mut s, &name, &flight);
        s
    };
    let mut stdout = std::io::stdout().lock();
    stdout
        .write_all(out.as_bytes())
        .and_then(|_| stdout.flush())
        .exit(Exit::Output)?;
    Ok(if report.ok() && flight.ok() {
        Exit::Ok
    } else {
        Exit::Findings
    })
}

/// The flight-time estimate and the endurance verdict lines of mission `name`.
fn push_endurance(s: &mut String, name: &str, flight: &EnduranceCheck) {
    if !s.ends_with('\n') {
        s.push('\n');
    }
    s.push_str(&format!(
        "{}: {}\n",
        name,
        endurance::describe(&flight.flight_time)
    ));
    match &flight.verdict {
        Some(v) if v.fits => s.push_str(&format!(
            "{name}: ENDURANCE OK: within the usable {}\n",
            usable(v)
        )),
        Some(v) => {
            for r in &v.reasons {
                s.push_str(&format!("{name}: OVER ENDURANCE: {r}\n"));
            }
        }
        None => {}
    }
}

/// One mission of `check DIR --json` (its per-checkpoint list is the set's `coverage`).
#[derive(serde::Serialize)]
struct JsonMission<'a> {
    mission: String,
    ok: bool,
    #[serde(flatten)]
    report: &'a CheckReport,
    endurance: &'a EnduranceCheck,
}

/// `check DIR --json`.
#[derive(serde::Serialize)]
struct JsonDir<'a> {
    directory: String,
    dem: Vec<String>,
    ok: bool,
    safe: bool,
    within_limits: bool,
    covered: bool,
    missions: Vec<JsonMission<'a>>,
    coverage: &'a [app::check::SetCoverage],
}

/// `check DIR`: every mission of a directory `terraplan plan` wrote (each sortie's
/// `mission.plan`, or its one `mission.plan`), each leg by leg and against the limits, and the
/// checkpoints covered by the set. Exit 0 when all are safe, within the limits and every
/// checkpoint is covered by some mission; 1 otherwise; 3 on a damaged directory.
fn run_dir(args: &CheckArgs, limits: &Limits, model: &Model) -> CmdResult {
    let cfg = construct_config(args)?;
    let d = app::check::check_directory(&cfg, limits, model)?;
    let dir = args.mission.display().to_string();
    let names: Vec<String> = d.missions.iter().map(|m| m.display().to_string()).collect();
    // A sortie alone does not cover the whole set: its own report is shown for safety and
    // endurance, the coverage for the set.
    let own: Vec<CheckReport> = d
        .reports
        .iter()
        .map(|(r, _)| CheckReport {
            checkpoints: Vec::new(),
            covered: true,
            ..r.clone()
        })
        .collect();
    let out = if args.json {
        let j = JsonDir {
            directory: dir,
            dem: args.dem.iter().map(|p| p.display().to_string()).collect(),
            ok: d.ok(),
            safe: d.safe(),
            within_limits: d.within_limits(),
            covered: d.covered(),
            missions: own
                .iter()
                .zip(&d.reports)
                .zip(&names)
                .map(|((r, (_, e)), n)| JsonMission {
                    mission: n.clone(),
                    ok: r.safe && e.ok(),
                    report: r,
                    endurance: e,
                })
                .collect(),
            coverage: &d.coverage,
        };
        let mut s = serde_json::to_string_pretty(&j).exit(Exit::Internal)?;
        s.push('\n');
        s
    } else {
        let mut s = String::new();
        for ((r, (_, e)), n) in own.iter().zip(&d.reports).zip(&names) {
            s.push_str(&check::render_text_with(r, n, false));
            push_endurance(&mut s, n, e);
            s.push('\n');
        }
        let short = |k: usize| {
            d.missions[k]
                .strip_prefix(&args.mission)
                .map(|p| p.display().to_string())
                .unwrap_or_else(|_| names[k].clone())
        };
        let unsafe_: Vec<String> = (0..own.len())
            .filter(|&k| !own[k].safe)
            .map(short)
            .collect();
        let over: Vec<String> = (0..own.len())
            .filter(|&k| !d.reports[k].1.ok())
            .map(short)
            .collect();
        s.push_str(&format!(
            "{dir}: {} mission(s): {} safe{}\n",
            own.len(),
            own.len() - unsafe_.len(),
            if limits.any() {
                format!(", {} within the limits", own.len() - over.len())
            } else {
                String::new()
            }
        ));
        if !d.coverage.is_empty() {
            let missed: Vec<&app::check::SetCoverage> = d
                .coverage
                .iter()
                .filter(|c| c.covered_by.is_empty())
                .collect();
            let several = d.coverage.iter().filter(|c| c.covered_by.len() > 1).count();
            s.push_str(&format!(
                "{dir}: checkpoints: {} of {} within {} m of some mission ({} by exactly one, {several} by two or more)\n",
                d.coverage.len() - missed.len(),
                d.coverage.len(),
                args.radius.unwrap_or(0.0),
                d.coverage.len() - missed.len() - several,
            ));
            for c in missed {
                s.push_str(&format!(
                    "  NOT COVERED {} ({:.6}, {:.6}): closest approach {:.1} m ({})\n",
                    c.name,
                    c.lat,
                    c.lon,
                    c.closest_m,
                    short(c.closest_mission)
                ));
            }
        }
        let mut problems = Vec::new();
        if !unsafe_.is_empty() {
            problems.push(format!("unsafe: {}", unsafe_.join(", ")));
        }
        if !over.is_empty() {
            problems.push(format!("over the limits: {}", over.join(", ")));
        }
        if !d.covered() {
            problems.push(format!(
                "{} checkpoint(s) not covered",
                d.coverage
                    .iter()
                    .filter(|c| c.covered_by.is_empty())
                    .count()
            ));
        }
        if problems.is_empty() {
            s.push_str(&format!("{dir}: ALL OK\n"));
        } else {
            s.push_str(&format!("{dir}: NOT OK: {}\n", problems.join("; ")));
        }
        s
    };
    let mut stdout = std::io::stdout().lock();
    stdout
        .write_all(out.as_bytes())
        .and_then(|_| stdout.flush())
        .exit(Exit::Output)?;
    Ok(if d.ok() { Exit::Ok } else { Exit::Findings })
}

fn usable(v: &endurance::Verdict) -> String {
    let mut parts = Vec::new();
    if let Some(s) = v.usable_s {
        parts.push(endurance::fmt_duration(s));
    }
    if let Some(m) = v.usable_m {
        parts.push(format!("{:.2} km", m / 1000.0));
    }
    parts.join(" and ")
}
