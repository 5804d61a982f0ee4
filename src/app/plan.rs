//! `plan`: DEM tiles + checkpoints -> the enhanced GA -> `plan.json`, `convergence.csv`, the
//! flyable mission files and the pictures, as one output set published at once.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, Context};

use super::flight::{self, MISSION_FILES, PICTURES};
use super::AppError;
use crate::checkpoints::{self, Checkpoint};
use crate::dem::{LocalDem, TileSet};
use crate::error::{Exit, WithExit};
use crate::geodesy::LocalFrame;
use crate::mission::build::BuildOptions;
use crate::mission::{Mission, PlannedRoute};
use crate::output::OutputSet;
use crate::plan::{self, GenerationRecord, Method, PlanResult, Problem, Settings};
use crate::terrain::Terrain;

/// Every file a `plan --out` set may hold.
pub const PLAN_FILES: [&str; 8] = [
    "plan.json",
    "convergence.csv",
    MISSION_FILES[0],
    MISSION_FILES[1],
    MISSION_FILES[2],
    MISSION_FILES[3],
    PICTURES[0],
    PICTURES[1],
];

/// What to plan, validated (built by the CLI's `construct_config`, or by any other caller).
#[derive(Debug, Clone)]
pub struct PlanConfig {
    /// DEM tiles: files or directories, stitched into one tile set.
    pub dem: Vec<PathBuf>,
    /// The checkpoints file (CSV or GeoJSON).
    pub checkpoints: PathBuf,
    /// The initial-population method.
    pub method: Method,
    /// The one seed of every random step.
    pub seed: u64,
    /// The output directory.
    pub out: PathBuf,
    /// GA settings (validated).
    pub settings: Settings,
    /// True when the length unit is to be one DEM cell (no explicit length unit was given).
    pub length_unit_from_dem: bool,
    /// How the planned route becomes a mission (validated).
    pub build: BuildOptions,
}

/// A finished `plan`.
#[derive(Debug)]
pub struct PlanOutcome {
    /// The one-paragraph summary for the user.
    pub summary: String,
    /// Notes for the user (e.g. the plane's clear climb-out headings).
    pub notes: Vec<String>,
    /// The flyable mission written, unless the plan was refused.
    pub mission: Option<Mission>,
    /// Set when the best path still collides: the plan files were handled as the error says,
    /// no mission was built, and the command fails with this error after the summary.
    pub refused: Option<AppError>,
}

/// [`plan_mission_with`] without a progress observer.
pub fn plan_mission(cfg: &PlanConfig) -> Result<PlanOutcome, AppError> {
    plan_mission_with(cfg, &mut |_| {})
}

fn show_paths(p: &[PathBuf]) -> String {
    p.iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Read the checkpoints and validate them against the DEM, the ceiling and the clearance with
/// the same function as `checkpoints check` ([`checkpoints::validate_file`]): finite, inside
/// the DEM, not on a void, no duplicates, at least 3, terrain at most `ceiling - clearance`.
pub fn load_checkpoints(
    path: &Path,
    tiles: &TileSet,
    settings: &Settings,
) -> Result<Vec<Checkpoint>, AppError> {
    let cps = checkpoints::load(path)
        .with_context(|| format!("reading checkpoints {}", path.display()))
        .exit(Exit::BadInput)?;
    checkpoints::validate_file(path, &cps, tiles, settings.ceiling, settings.clearance).map_err(
        |e| {
            let exit = if e.is_infeasible() {
                Exit::Infeasible
            } else {
                Exit::BadInput
            };
            AppError::new(exit, e)
        },
    )?;
    Ok(cps)
}

/// Plan, build and write the whole `plan --out` set. `observe` sees the best-so-far record of
/// every generation (for a progress bar).
///
/// Nothing in `cfg.out` changes unless the whole set is published. A path that still collides,
/// or a route with no safe mission, is refused (exit 4); its `plan.json`, `convergence.csv` and
/// a `map.png` marking the problem are published only into a directory that holds no earlier
/// plan, so an earlier set is never replaced by a refusal.
pub fn plan_mission_with(
    cfg: &PlanConfig,
    observe: &mut dyn FnMut(&GenerationRecord),
) -> Result<PlanOutcome, AppError> {
    let started = Instant::now();
    let mut settings = cfg.settings.clone();
    settings.validate().exit(Exit::Usage)?;
    cfg.build.validate().exit(Exit::Usage)?;

    let tiles = TileSet::open(&cfg.dem)
        .with_context(|| format!("opening DEM {}", show_paths(&cfg.dem)))
        .exit(Exit::BadInput)?;
    let cps = load_checkpoints(&cfg.checkpoints, &tiles, &settings)?;
    // Local frame at the centre of the checkpoint area.
    let (lat0, lon0) = centre(&cps);
    let frame = LocalFrame::new(lat0, lon0);
    let dem = LocalDem::new(tiles, frame);
    let local: Vec<[f64; 2]> = cps.iter().map(|c| frame.to_local(c.lat, c.lon)).collect();
    if cfg.length_unit_from_dem {
        settings = settings.with_length_unit(dem.cell_size());
    }
    let problem = Problem {
        terrain: &dem,
        checkpoints: local.clone(),
        settings: settings.clone(),
    };
    let result = plan::run(&problem, cfg.method, cfg.seed, observe)
        .map_err(|e| plan_failure(e, &cps, cfg))?;
    let elapsed = started.elapsed().as_secs_f64();

    let mut set = OutputSet::begin(&cfg.out)
        .context("creating the output directory")
        .exit(Exit::Output)?;
    let json = plan_json(cfg, &settings, &result, &cps, &frame, &dem, elapsed);
    let text = serde_json::to_string_pretty(&json)
        .context("encoding plan.json")
        .exit(Exit::Internal)?;
    set.write("plan.json", text.as_bytes()).exit(Exit::Output)?;
    let mut csv = String::from("generation,evaluations,best_fitness\n");
    for r in &result.history {
        csv.push_str(&format!(
            "{},{},{:e}\n",
            r.generation, r.evaluations, r.best_fitness
        ));
    }
    set.write("convergence.csv", csv.as_bytes())
        .exit(Exit::Output)?;

    let route = PlannedRoute {
        terrain: &dem,
        frame: &frame,
        path: result.path.clone(),
        checkpoints: local,
        order: result.order.clone(),
        ceiling: settings.ceiling,
        clearance: settings.clearance,
        radius: settings.radius,
    };
    // No flyable mission from a path that still collides.
    let collided = result.utility.f4 > 0;
    let (mission, notes, refused, wrote) = if collided {
        // Best effort: show the path and mark its pieces that come too close to the terrain.
        let limit = settings.ceiling - settings.clearance;
        let n = route.path.len();
        let marks: Vec<[f64; 2]> = (0..n)
            .filter(|&k| {
                dem.max_height_on_segment(route.path[k], route.path[(k + 1) % n])
                    .is_none_or(|h| h > limit)
            })
            .map(|k| route.path[k])
            .collect();
        let map_path = set.path("map.png");
        let map_staged = flight::draw_map(
            &route,
            None,
            &marks,
            &map_path,
            "REFUSED: the planned path still collides".into(),
        )
        .is_ok();
        let error = AppError::new(
            Exit::Infeasible,
            anyhow!(
                "the best path found still comes closer than {} m to the terrain at {} of its points \
                 (try more --generations, a higher --ceiling, or another --seed)",
                settings.clearance,
                result.utility.f4,
            ),
        );
        let refusal = flight::Refused { error, map_staged };
        let wrote = flight::refusal_publishes(&set, &refusal, &PLAN_FILES);
        let error = flight::settle_refusal(set, refusal, &PLAN_FILES);
        (None, Vec::new(), Some(error), wrote)
    } else {
        match flight::stage_mission(&route, &cfg.build, &mut set) {
            Ok(staged) => {
                set.publish(&PLAN_FILES).exit(Exit::Output)?;
                (Some(staged.mission), staged.notes, None, true)
            }
            Err(r) => return Err(flight::settle_refusal(set, r, &PLAN_FILES)),
        }
    };

    let summary = summary(cfg, &settings, &result, &cps, elapsed, wrote);
    Ok(PlanOutcome {
        summary,
        notes,
        mission,
        refused,
    })
}

fn plan_failure(e: plan::PlanError, cps: &[Checkpoint], cfg: &PlanConfig) -> AppError {
    let exit = if e.is_infeasible() {
        Exit::Infeasible
    } else {
        Exit::BadInput
    };
    let names = |idx: &[usize]| {
        idx.iter()
            .map(|&i| cps.get(i).map_or(format!("#{}", i + 1), |c| c.name.clone()))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let detail = match &e {
        plan::PlanError::Disconnected { cut_off, .. } => {
            format!("checkpoint(s) cut off: {}", names(cut_off))
        }
        plan::PlanError::CheckpointTooHigh { index, .. }
        | plan::PlanError::OutsideTerrain { index, .. }
        | plan::PlanError::BadCheckpoint { index, .. } => {
            format!("checkpoint #{} is {}", index + 1, names(&[*index]))
        }
        _ => String::new(),
    };
    let err = if detail.is_empty() {
        anyhow::Error::new(e)
    } else {
        anyhow::Error::new(e).context(detail)
    };
    AppError::new(
        exit,
        err.context(format!(
            "planning {} with {}",
            cfg.checkpoints.display(),
            show_paths(&cfg.dem)
        )),
    )
}

fn summary(
    cfg: &PlanConfig,
    settings: &Settings,
    result: &PlanResult,
    cps: &[Checkpoint],
    elapsed: f64,
    wrote: bool,
) -> String {
    let length_km = path_length(&result.path) / 1000.0;
    let unvisited: Vec<&str> = result
        .unvisited
        .iter()
        .map(|&i| cps[i].name.as_str())
        .collect();
    let clearance = match (result.min_clearance, result.min_clearance_conservative) {
        (Some(c), Some(k)) => format!(
            "{c:.0} m at the path points ({k:.0} m against the highest DEM post of every cell crossed)"
        ),
        (Some(c), None) => format!("{c:.0} m at the path points"),
        _ => "unknown (part of the path leaves the DEM)".to_string(),
    };
    format!(
        "Planned {} checkpoints with {} (seed {}): a closed path of {:.2} km at {:.0} m AMSL through {} control points ({} inserted); {} unvisited{}; {} collided path points; minimum clearance {}; utility f = {:.1} (fitness {:.4e}) after {} evaluations in {} generations, {:.2} s. {} {}.",
        cps.len(),
        result.method,
        result.seed,
        length_km,
        settings.ceiling,
        result.control_points.len(),
        result.inserted,
        unvisited.len(),
        if unvisited.is_empty() { String::new() } else { format!(" ({})", unvisited.join(", ")) },
        result.utility.f4,
        clearance,
        result.utility.f,
        result.utility.fitness,
        result.evaluations,
        result.generations,
        elapsed,
        ga_gain(result),
        if wrote {
            format!("Wrote {}", cfg.out.join("plan.json").display())
        } else {
            format!("Left {} as it was", cfg.out.display())
        }
    )
}

/// What the GA gained on its start, and where the steps after it left the path: "GA: fitness
/// 3.7135e-5 -> 3.7245e-5 (+0.30%), f 26929.1 -> 26850.0, length 176.34 -> 175.82 km; after
/// polish, detour: f 26837.7, 175.76 km."
fn ga_gain(r: &PlanResult) -> String {
    let (a, b, c) = (&r.start, &r.evolved, &r.utility);
    let gain = if a.fitness > 0.0 && a.fitness.is_finite() {
        format!("{:+.2}%", 100.0 * (b.fitness / a.fitness - 1.0))
    } else {
        "n/a".to_string()
    };
    let after: Vec<&str> = r
        .steps
        .iter()
        .filter(|s| matches!(s, plan::Step::Polish | plan::Step::Detour))
        .map(|s| s.name())
        .collect();
    let tail = if after.is_empty() {
        String::new()
    } else {
        format!(
            "; after {}: f {:.1}, {:.2} km",
            after.join(", "),
            c.f,
            c.f1 / 1000.0
        )
    };
    format!(
        "GA: fitness {:.4e} -> {:.4e} ({gain}), f {:.1} -> {:.1}, length {:.2} -> {:.2} km{tail}.",
        a.fitness,
        b.fitness,
        a.f,
        b.f,
        a.f1 / 1000.0,
        b.f1 / 1000.0
    )
}

fn centre(cps: &[Checkpoint]) -> (f64, f64) {
    let (mut s, mut n, mut w, mut e) = (90.0f64, -90.0f64, 180.0f64, -180.0f64);
    for c in cps {
        s = s.min(c.lat);
        n = n.max(c.lat);
        w = w.min(c.lon);
        e = e.max(c.lon);
    }
    (0.5 * (s + n), 0.5 * (w + e))
}

fn path_length(p: &[[f64; 2]]) -> f64 {
    let n = p.len();
    (0..n)
        .map(|i| {
            let (a, b) = (p[i], p[(i + 1) % n]);
            ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt()
        })
        .sum()
}

fn geo(frame: &LocalFrame, xy: [f64; 2], alt: f64) -> [f64; 3] {
    let (lat, lon) = frame.to_geo(xy);
    [lat, lon, alt]
}

/// One stage of the run (the GA's start, its end, the final path) in plan.json: the utility's
/// terms and the discretised path's length `f1` as `length_m`.
fn stage_json(u: &plan::Utility) -> serde_json::Value {
    let mut v = serde_json::json!(u);
    if let Some(o) = v.as_object_mut() {
        o.insert("length_m".into(), serde_json::json!(u.f1));
    }
    v
}

fn plan_json(
    cfg: &PlanConfig,
    settings: &Settings,
    r: &PlanResult,
    cps: &[Checkpoint],
    frame: &LocalFrame,
    dem: &LocalDem,
    elapsed: f64,
) -> serde_json::Value {
    let al = settings.ceiling;
    serde_json::json!({
        "method": r.method,
        "seed": r.seed,
        "settings": settings,
        "dem": cfg.dem.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        "dem_cell_m": dem.cell_size(),
        "checkpoints_file": cfg.checkpoints.display().to_string(),
        "frame": {"lat0": frame.lat0, "lon0": frame.lon0},
        "checkpoints": cps.iter().map(|c| serde_json::json!({"name": c.name, "lat": c.lat, "lon": c.lon})).collect::<Vec<_>>(),
        "order": r.order,
        "aco_order": r.aco_order,
        "control_points": r.control_points.iter().map(|&p| geo(frame, p, al)).collect::<Vec<_>>(),
        "inserted": r.inserted,
        "path": r.path.iter().map(|&p| geo(frame, p, al)).collect::<Vec<_>>(),
        "path_length_m": path_length(&r.path),
        "utility": r.utility,
        "unvisited": r.unvisited.iter().map(|&i| cps[i].name.clone()).collect::<Vec<_>>(),
        "min_clearance_m": r.min_clearance,
        "min_clearance_conservative_m": r.min_clearance_conservative,
        "evaluations": r.evaluations,
        "local_search_evaluations": r.local_search_evaluations,
        "steps": r.steps,
        "start": stage_json(&r.start),
        "evolved": stage_json(&r.evolved),
        "final": stage_json(&r.utility),
        "generations": r.generations,
        "elapsed_s": elapsed,
    })
}
