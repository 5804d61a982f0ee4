//! `check`: any `.plan`/`.waypoints` mission against a DEM, leg by leg, and its flight-time
//! estimate against an endurance ([`crate::mission::endurance`]).

use std::path::{Path, PathBuf};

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
    validate(limits, model)?;
    let mission = crate::mission::io::read_mission(&cfg.mission).exit(Exit::BadInput)?;
    let dem = crate::dem::TileSet::open(&cfg.dem).exit(Exit::BadInput)?;
    let checkpoints = load_checkpoints(cfg)?;
    check_one(
        &cfg.mission,
        &mission,
        &dem,
        cfg,
        checkpoints,
        limits,
        model,
    )
}

/// The limits and the flight-time model, checked (exit 2 naming the bad number).
fn validate(limits: &Limits, model: &Model) -> Result<(), AppError> {
    limits
        .validate()
        .map_err(|e| AppError::new(Exit::Usage, anyhow::anyhow!(e)))?;
    model
        .validate()
        .map_err(|e| AppError::new(Exit::Usage, anyhow::anyhow!(e)))
}

/// The checkpoints of `cfg` as `(name, lat, lon)` (none without `--checkpoints`).
fn load_checkpoints(cfg: &CheckConfig) -> Result<Vec<(String, f64, f64)>, AppError> {
    Ok(match &cfg.checkpoints {
        Some(p) => crate::checkpoints::load(p)
            .with_context(|| format!("{}", p.display()))
            .exit(Exit::BadInput)?
            .into_iter()
            .map(|c| (c.name, c.lat, c.lon))
            .collect(),
        None => Vec::new(),
    })
}

/// Check the mission file `path` on the open `dem`.
fn check_one(
    path: &Path,
    mission: &crate::mission::Mission,
    dem: &crate::dem::TileSet,
    cfg: &CheckConfig,
    checkpoints: Vec<(String, f64, f64)>,
    limits: &Limits,
    model: &Model,
) -> Result<(CheckReport, EnduranceCheck), AppError> {
    let opts = CheckOptions {
        clearance: cfg.clearance,
        checkpoints,
        radius: cfg.radius,
    };
    let report = check::check(mission, dem, &opts).map_err(|e| {
        let exit = match e {
            CheckError::Options(_) => Exit::Usage,
            _ => Exit::BadInput,
        };
        AppError::new(
            exit,
            anyhow::Error::new(e).context(format!("{}", path.display())),
        )
    })?;
    let flight_time = endurance::estimate(mission, model);
    let verdict = limits.any().then(|| limits.verdict(&flight_time));
    Ok((
        report,
        EnduranceCheck {
            flight_time,
            verdict,
        },
    ))
}

/// The missions of a directory `terraplan plan` wrote, in order: its sorties'
/// `sortie-01/mission.plan`, `sortie-02/mission.plan`, ... when it has sorties, else its one
/// `mission.plan`. A damaged output is exit 3 naming what is wrong, never a silently shorter
/// list: a sortie directory without its `mission.plan`, a gap in the numbering, both a
/// `mission.plan` and sorties, or neither. (`check DIR` and `upload DIR` both use this.)
pub fn missions_in(dir: &Path) -> Result<Vec<PathBuf>, AppError> {
    let bad = |msg: String| AppError::new(Exit::BadInput, anyhow::anyhow!(msg));
    let entries = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot list the directory", dir.display()))
        .exit(Exit::BadInput)?;
    let mut numbers: Vec<usize> = Vec::new();
    for e in entries {
        let e = e
            .with_context(|| format!("{}: cannot list the directory", dir.display()))
            .exit(Exit::BadInput)?;
        let name = e.file_name().to_string_lossy().to_string();
        if let Some(k) = name.strip_prefix("sortie-") {
            if e.path().is_dir() {
                match k.parse::<usize>() {
                    Ok(k) if k >= 1 && name == super::plan::sortie_dir(k) => numbers.push(k),
                    _ => {
                        return Err(bad(format!(
                            "{}: {name} is not a sortie directory name (sortie-01, sortie-02, ...)",
                            dir.display()
                        )))
                    }
                }
            }
        }
    }
    numbers.sort_unstable();
    let single = dir.join("mission.plan");
    let listed = listed_sorties(dir);
    if numbers.is_empty() {
        if let Some(n) = listed.filter(|&n| n > 0) {
            return Err(bad(format!(
                "{}: its plan.json lists {n} sorties but the directory holds no sortie directory; \
                 a damaged or partial output; plan again",
                dir.display()
            )));
        }
        if single.is_file() {
            return Ok(vec![single]);
        }
        return Err(bad(format!(
            "{}: a directory with no mission.plan and no sortie-01/mission.plan (give a mission \
             file, or a directory `terraplan plan` wrote)",
            dir.display()
        )));
    }
    if single.exists() {
        return Err(bad(format!(
            "{}: holds both a mission.plan and sortie directories (a damaged output; plan again)",
            dir.display()
        )));
    }
    let mut out = Vec::with_capacity(numbers.len());
    for (i, &k) in numbers.iter().enumerate() {
        let d = dir.join(super::plan::sortie_dir(i + 1));
        if k != i + 1 {
            return Err(bad(format!(
                "{}: missing (the sorties go up to {}; a damaged or partial output; plan again)",
                d.display(),
                numbers.last().copied().unwrap_or(k)
            )));
        }
        let m = d.join("mission.plan");
        if !m.is_file() {
            return Err(bad(format!(
                "{}: a sortie directory without its mission.plan (a damaged or partial output; \
                 plan again)",
                d.display()
            )));
        }
        out.push(m);
    }
    // The set's own plan.json says how many sorties it wrote: a directory that holds fewer
    // (the last ones deleted or never copied) or more is damaged, not a shorter fleet.
    if let Some(listed) = listed {
        if listed != numbers.len() {
            return Err(bad(format!(
                "{}: its plan.json lists {listed} sorties but the directory holds {} sortie \
                 director{}; a damaged or partial output; plan again",
                dir.display(),
                numbers.len(),
                if numbers.len() == 1 { "y" } else { "ies" }
            )));
        }
    }
    Ok(out)
}

/// `sortie_count` of the directory's `plan.json`, when it has one that says (a plan written
/// with sorties); `None` for a single tour, or a plan.json that is missing or not terraplan's.
fn listed_sorties(dir: &Path) -> Option<usize> {
    let text = std::fs::read_to_string(dir.join("plan.json")).ok()?;
    let j: serde_json::Value = serde_json::from_str(&text).ok()?;
    j.get("sortie_count")?.as_u64().map(|n| n as usize)
}

/// One checkpoint's coverage over the missions of a directory.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SetCoverage {
    /// Name.
    pub name: String,
    /// Latitude, degrees.
    pub lat: f64,
    /// Longitude, degrees.
    pub lon: f64,
    /// The missions (0-based, in [`DirReport::missions`] order) that pass within the radius.
    pub covered_by: Vec<usize>,
    /// The closest approach over all the missions, metres, and the mission of it.
    pub closest_m: f64,
    /// The mission of the closest approach.
    pub closest_mission: usize,
}

/// `check DIR`: every mission of the directory, and the checkpoints' coverage by the set.
#[derive(Debug, Clone)]
pub struct DirReport {
    /// The mission files, in order.
    pub missions: Vec<PathBuf>,
    /// Each mission's check (its own `covered` judged against every checkpoint, which a
    /// sortie alone does not cover: see `coverage`) and endurance.
    pub reports: Vec<(CheckReport, EnduranceCheck)>,
    /// Per checkpoint, which missions cover it (empty without checkpoints).
    pub coverage: Vec<SetCoverage>,
}

impl DirReport {
    /// Every mission safe.
    pub fn safe(&self) -> bool {
        self.reports.iter().all(|(r, _)| r.safe)
    }
    /// Every mission within the limits.
    pub fn within_limits(&self) -> bool {
        self.reports.iter().all(|(_, e)| e.ok())
    }
    /// Every checkpoint covered by at least one mission.
    pub fn covered(&self) -> bool {
        self.coverage.iter().all(|c| !c.covered_by.is_empty())
    }
    /// Safe, within the limits and covered.
    pub fn ok(&self) -> bool {
        self.safe() && self.within_limits() && self.covered()
    }
}

/// Check every mission of the directory `cfg.mission` ([`missions_in`]) on one open DEM, each
/// leg by leg and against `limits`, and the checkpoints' coverage by the set of missions.
pub fn check_directory(
    cfg: &CheckConfig,
    limits: &Limits,
    model: &Model,
) -> Result<DirReport, AppError> {
    validate(limits, model)?;
    let missions = missions_in(&cfg.mission)?;
    let read: Vec<crate::mission::Mission> = missions
        .iter()
        .map(|m| crate::mission::io::read_mission(m).exit(Exit::BadInput))
        .collect::<Result<_, _>>()?;
    let dem = crate::dem::TileSet::open(&cfg.dem).exit(Exit::BadInput)?;
    let checkpoints = load_checkpoints(cfg)?;
    let mut reports = Vec::with_capacity(missions.len());
    for (m, mission) in missions.iter().zip(&read) {
        reports.push(check_one(
            m,
            mission,
            &dem,
            cfg,
            checkpoints.clone(),
            limits,
            model,
        )?);
    }
    let coverage = checkpoints
        .iter()
        .enumerate()
        .map(|(i, (name, lat, lon))| {
            let mut covered_by = Vec::new();
            let (mut closest_m, mut closest_mission) = (f64::INFINITY, 0);
            for (k, (r, _)) in reports.iter().enumerate() {
                let Some(c) = r.checkpoints.get(i) else {
                    continue;
                };
                if c.covered {
                    covered_by.push(k);
                }
                if c.closest_m < closest_m {
                    (closest_m, closest_mission) = (c.closest_m, k);
                }
            }
            SetCoverage {
                name: name.clone(),
                lat: *lat,
                lon: *lon,
                covered_by,
                closest_m,
                closest_mission,
            }
        })
        .collect();
    Ok(DirReport {
        missions,
        reports,
        coverage,
    })
}
