//! `plan`: DEM tiles + checkpoints -> the enhanced GA -> `plan.json`, `convergence.csv`, the
//! flyable mission files and the pictures, as one output set published at once.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, Context};

use super::flight::{self, MISSION_FILES, PICTURES};
use super::sortie::{self, Costs, Sortie, SortieInputs, SortieOptions, Sorties};
use super::AppError;
use crate::checkpoints::{self, Checkpoint};
use crate::dem::{LocalDem, TileSet};
use crate::error::{Exit, WithExit};
use crate::geodesy::{planar_dist as dist, LocalFrame};
use crate::mission::build::{self, BuildOptions};
use crate::mission::endurance::{self, FlightTime, Limits, Model, Verdict};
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
    /// Endurance limits and `--sorties` (issue #16): none by default (one tour).
    pub sorties: SortieOptions,
    /// Every `--home` (LAT, LON) given. With one, `build.home` is that home and this list changes
    /// nothing; with two or more, each checkpoint flies from its nearest home ([`super::homes`]).
    pub homes: Vec<(f64, f64)>,
}

/// From this many checkpoints (with limits) the terrain-aware sortie bound is computed beside
/// the planning rather than after it (the 40-point studies plan in 1-50 s with both cores
/// busy; at 1,000 checkpoints the bound's 5-7 s fill the cores the repair rounds leave idle).
pub const SPECULATIVE_BOUND: usize = 200;

/// The files of one sortie, under `sortie-NN/`.
pub const SORTIE_FILES: [&str; 6] = [
    MISSION_FILES[0],
    MISSION_FILES[1],
    MISSION_FILES[2],
    MISSION_FILES[3],
    PICTURES[1],
    "convergence.csv",
];

/// The directory of sortie `k` (1-based) in a `plan --out` set: `sortie-01`, `sortie-02`, ...
pub fn sortie_dir(k: usize) -> String {
    format!("sortie-{k:02}")
}

/// Every name a `plan --out` set into `out` may replace or remove: [`PLAN_FILES`] and the files
/// of `count` sorties, and of every `sortie-NN` directory an earlier set left in `out`.
pub fn managed_names(out: &Path, count: usize) -> Vec<String> {
    let mut most = count;
    if let Ok(rd) = std::fs::read_dir(out) {
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if let Some(k) = name
                .strip_prefix("sortie-")
                .and_then(|n| n.parse::<usize>().ok())
            {
                most = most.max(k);
            }
        }
    }
    let mut v: Vec<String> = PLAN_FILES.iter().map(|s| s.to_string()).collect();
    for k in 1..=most {
        for f in SORTIE_FILES {
            v.push(format!("{}/{f}", sortie_dir(k)));
        }
    }
    v
}

/// Sortie directories beyond `count` that a publish into `out` left behind because they hold
/// files terraplan did not write (an older set's own files were removed): one note each, since
/// `check DIR` and `upload DIR` refuse the directory as a damaged set until it is moved.
fn kept_sortie_dirs(out: &Path, count: usize) -> Vec<String> {
    let mut kept: Vec<(usize, String)> = Vec::new();
    if let Ok(rd) = std::fs::read_dir(out) {
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let k = name
                .strip_prefix("sortie-")
                .and_then(|n| n.parse::<usize>().ok());
            if let Some(k) = k.filter(|&k| k > count && e.path().is_dir()) {
                let mut files: Vec<String> = std::fs::read_dir(e.path())
                    .map(|r| {
                        r.flatten()
                            .map(|f| f.file_name().to_string_lossy().into_owned())
                            .collect()
                    })
                    .unwrap_or_default();
                files.sort();
                kept.push((k, format!(
                    "warning: {} was kept: it holds files this plan did not write ({}); `check` and \
                     `upload` of {} refuse the directory as a damaged set until it is moved away",
                    e.path().display(),
                    files.join(", "),
                    out.display()
                )));
            }
        }
    }
    kept.sort();
    kept.into_iter().map(|(_, s)| s).collect()
}

/// The flight-time model of a build: its speeds and climb rate (descents at the climb rate).
pub fn flight_model(b: &BuildOptions) -> Model {
    Model {
        default_hover_speed: b.hover_speed,
        default_cruise_speed: b.cruise_speed,
        speed_override: None,
        climb_rate: b.climb_rate,
        descent_rate: b.climb_rate,
    }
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
    /// When the plan was split into sorties: each sortie's mission, in order (`mission` is
    /// then `None`).
    pub sortie_missions: Vec<Mission>,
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
/// the same function as `checkpoints check` ([`checkpoints::validate_located`]): finite, inside
/// the DEM, not on a void, no duplicates, at least 3, terrain at most `ceiling - clearance`.
pub fn load_checkpoints(
    path: &Path,
    tiles: &TileSet,
    settings: &Settings,
) -> Result<Vec<Checkpoint>, AppError> {
    let (cps, at) = checkpoints::load_located(path)
        .with_context(|| format!("reading checkpoints {}", path.display()))
        .exit(Exit::BadInput)?;
    checkpoints::validate_located(
        path,
        &cps,
        &at,
        tiles,
        settings.ceiling,
        settings.clearance,
        settings.radius,
    )
    .map_err(|e| {
        let exit = if e.is_infeasible() {
            Exit::Infeasible
        } else {
            Exit::BadInput
        };
        AppError::new(exit, e)
    })?;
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
    super::homes::validate(&cfg.homes, cfg.sorties.force)?;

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
    // One --home is refused before any planning, as several are ([`super::homes::grounds`]):
    // outside the DEM or over a void exit 3, ground above the ceiling less the clearance exit 4
    // (it was found only after the GA, or, with sorties, reported as a checkpoint too far).
    if cfg.homes.len() < 2 {
        if let Some((lat, lon)) = cfg.build.home {
            super::homes::grounds(&dem, &frame, &[frame.to_local(lat, lon)], &settings)?;
        }
    }
    let problem = Problem {
        terrain: &dem,
        checkpoints: local.clone(),
        settings: settings.clone(),
    };
    let sopts = &cfg.sorties;
    sopts.validate()?;
    let limits = sopts.limits;
    let model = flight_model(&cfg.build);
    let ctx = Ctx {
        cfg,
        settings: &settings,
        cps: &cps,
        frame: &frame,
        dem: &dem,
        local: &local,
        model: &model,
        started,
    };
    // Several homes: each checkpoint flies from its nearest home (with or without limits).
    if cfg.homes.len() >= 2 {
        return ctx.homes_sorties();
    }
    // Endurance or --sorties: the reference costs decide whether one tour can fit at all.
    let mut costs: Option<(Costs, [f64; 2])> = None;
    if !sopts.inactive() {
        let (c, home) = ctx.costs()?;
        let split = match sopts.force {
            Some(1) => false,
            Some(_) => true,
            None => {
                let (t, d) = c.reference();
                !(limits.usable_s().is_none_or(|u| t <= u)
                    && limits.usable_m().is_none_or(|u| d <= u))
            }
        };
        if split {
            let mut o = ctx.sorties(c, home, observe)?;
            // More sorties than checkpoints: one checkpoint each, said rather than silent.
            if let Some(k) = sopts.force.filter(|&k| k > cps.len()) {
                o.notes.push(format!(
                    "note: --sorties {k}: there are only {} checkpoints, so {} sorties \
                     of one checkpoint each were planned",
                    cps.len(),
                    o.sortie_missions.len()
                ));
            }
            return Ok(o);
        }
        costs = Some((c, home));
    }
    let result = plan::run(&problem, cfg.method, cfg.seed, observe)
        .map_err(|e| plan_failure(e, &cps, cfg))?;
    // A --home the tour cannot be joined from by a safe straight leg (high ground, a void or
    // the DEM's edge between): the tour is planned again through home, as a sortie's is, so
    // the planner routes that way (home flown through, not photographed).
    let (result, through_home) = match through_home(&ctx, &problem, &result, observe) {
        Some(r) => (r, true),
        None => (result, false),
    };
    let elapsed = started.elapsed().as_secs_f64();

    let mut set = OutputSet::begin(&cfg.out)
        .context("creating the output directory")
        .exit(Exit::Output)?;
    let managed_owned = managed_names(&cfg.out, 0);
    let managed: Vec<&str> = managed_owned.iter().map(String::as_str).collect();
    let mut csv = String::from("generation,evaluations,best_fitness\n");
    for r in &result.history {
        csv.push_str(&format!(
            "{},{},{:e}\n",
            r.generation, r.evaluations, r.best_fitness
        ));
    }
    set.write("convergence.csv", csv.as_bytes())
        .exit(Exit::Output)?;
    let stage_json = |set: &mut OutputSet, flight: Option<(&FlightTime, &Verdict)>| {
        let mut json = plan_json(cfg, &settings, &result, &cps, &frame, &dem, elapsed);
        json["through_home"] = serde_json::json!(through_home);
        if let Some((t, v)) = flight {
            json["flight_time_s"] = serde_json::json!(t.total_s);
            json["flight_time"] = serde_json::json!(t);
            json["endurance"] = endurance_json(&limits, v);
        }
        let text = serde_json::to_string_pretty(&json)
            .context("encoding plan.json")
            .exit(Exit::Internal)?;
        set.write("plan.json", text.as_bytes()).exit(Exit::Output)
    };

    let mut route_points = local.clone();
    let mut build_opts = cfg.build.clone();
    if through_home {
        route_points.extend(cfg.build.home.map(|(lat, lon)| frame.to_local(lat, lon)));
        build_opts.photo_points = Some(local.len());
    }
    let route = PlannedRoute {
        terrain: &dem,
        frame: &frame,
        path: result.path.clone(),
        checkpoints: route_points,
        order: result.order.clone(),
        ceiling: settings.ceiling,
        clearance: settings.clearance,
        radius: settings.radius,
    };
    // No flyable mission from a path that still collides.
    let collided = result.utility.f4 > 0;
    let (mission, notes, refused, wrote, flight) = if collided {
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
        stage_json(&mut set, None)?;
        let wrote = flight::refusal_publishes(&set, &refusal, &managed);
        let error = flight::settle_refusal(set, refusal, &managed);
        (None, Vec::new(), Some(error), wrote, None)
    } else {
        match flight::build_and_check_at(&route, &build_opts) {
            Ok((built, report)) if report.ok() => {
                let t = endurance::estimate(&built.mission, &model);
                let v = limits.verdict(&t);
                if limits.any() && !v.fits {
                    drop(set);
                    if sopts.force.is_none() {
                        // One tour is over the limit: split it.
                        let (c, home) = match costs {
                            Some(c) => c,
                            None => ctx.costs()?,
                        };
                        return ctx.sorties(c, home, &mut |_| {});
                    }
                    return Err(AppError::new(
                        Exit::Infeasible,
                        anyhow!(
                            "--sorties 1: the one tour does not fit: {}; nothing was written",
                            v.reasons.join("; ")
                        ),
                    ));
                }
                stage_json(&mut set, Some((&t, &v)))?;
                match flight::stage_built(&route, &built, &report, &mut set, "", true) {
                    Ok(staged) => {
                        set.publish(&managed).exit(Exit::Output)?;
                        let mut notes = staged.notes;
                        if through_home {
                            notes.push(through_home_note(cfg));
                        }
                        notes.extend(kept_sortie_dirs(&cfg.out, 0));
                        (Some(staged.mission), notes, None, true, Some((t, v)))
                    }
                    Err(r) => {
                        return Err(said_through_home(
                            flight::settle_refusal(set, r, &managed),
                            through_home.then_some(cfg),
                        ))
                    }
                }
            }
            // The refusal (unsafe or impossible build) with its map, as before.
            _ => {
                stage_json(&mut set, None)?;
                match flight::stage_mission(&route, &build_opts, &mut set) {
                    Ok(staged) => {
                        set.publish(&managed).exit(Exit::Output)?;
                        let mut notes = staged.notes;
                        notes.extend(kept_sortie_dirs(&cfg.out, 0));
                        (Some(staged.mission), notes, None, true, None)
                    }
                    Err(r) => {
                        return Err(said_through_home(
                            flight::settle_refusal(set, r, &managed),
                            through_home.then_some(cfg),
                        ))
                    }
                }
            }
        }
    };

    let mut summary = summary(cfg, &settings, &result, &cps, elapsed, wrote);
    if let Some((t, v)) = &flight {
        summary.push(' ');
        summary.push_str(&flight_sentence(t, v, &limits));
    }
    Ok(PlanOutcome {
        summary,
        notes,
        mission,
        refused,
        sortie_missions: Vec::new(),
    })
}

/// The tour planned again through `--home` when the first tour cannot be joined from it by a
/// safe straight leg ([`build::home_join`]); `None` when it can, when there is no `--home`, when
/// the first tour is not clean (its own refusal stands), or when the tour through home is not
/// clean either (the first tour's refusal names the leg from home). The result's `order` and
/// `aco_order` list the checkpoints only (home, the last point, is dropped from them).
fn through_home(
    ctx: &Ctx,
    problem: &Problem,
    first: &PlanResult,
    observe: &mut dyn FnMut(&GenerationRecord),
) -> Option<PlanResult> {
    let (lat, lon) = ctx.cfg.build.home?;
    let home = ctx.frame.to_local(lat, lon);
    let s = ctx.settings;
    if first.utility.f4 > 0 || !first.unvisited.is_empty() {
        return None;
    }
    let need = s.clearance + ctx.cfg.build.margin;
    if build::home_join(ctx.dem, &first.path, home, s.ceiling, need).is_some() {
        return None;
    }
    // Home on a checkpoint (within 1 m, as a sortie's points skip it) is visited already.
    if problem.checkpoints.iter().any(|&c| dist(c, home) < 1.0) {
        return None;
    }
    let n = problem.checkpoints.len();
    let mut points = problem.checkpoints.clone();
    points.push(home);
    let with_home = Problem {
        terrain: problem.terrain,
        checkpoints: points,
        settings: problem.settings.clone(),
    };
    let mut r = plan::run(&with_home, ctx.cfg.method, ctx.cfg.seed, observe).ok()?;
    if r.utility.f4 > 0 || !r.unvisited.is_empty() {
        return None;
    }
    r.order.retain(|&i| i < n);
    r.aco_order.retain(|&i| i < n);
    Some(r)
}

/// A refusal of a tour planned through home ([`through_home`]) says so, so that the user reads
/// why the tour goes there.
fn said_through_home(e: AppError, cfg: Option<&PlanConfig>) -> AppError {
    match cfg {
        Some(cfg) => {
            let (lat, lon) = cfg.build.home.unwrap_or_default();
            let why = format!(
                "the tour was planned through --home ({lat:.6}, {lon:.6}), since no straight leg \
                 from there to the first tour keeps the clearance"
            );
            AppError::new(e.exit, e.error.context(why))
        }
        None => e,
    }
}

fn through_home_note(cfg: &PlanConfig) -> String {
    let (lat, lon) = cfg.build.home.unwrap_or_default();
    format!(
        "note: no straight leg from --home ({lat:.6}, {lon:.6}) to the tour keeps the clearance \
         (high ground, a void or the DEM's edge between): the tour was planned through home, so \
         its way there is planned and checked like the rest (plan.json: through_home)"
    )
}

/// One sentence on a flight's time and its verdict.
fn flight_sentence(t: &FlightTime, v: &Verdict, limits: &Limits) -> String {
    let mut s = format!("The mission's {}", endurance::describe(t));
    if limits.any() {
        if v.fits {
            s.push_str(&format!(
                "; within the usable {} (reserve {}%)",
                usable_text(v),
                limits.reserve_pct
            ));
        } else {
            s.push_str(&format!("; OVER: {}", v.reasons.join("; ")));
        }
    }
    s.push('.');
    s
}

fn usable_text(v: &Verdict) -> String {
    let mut parts = Vec::new();
    if let Some(s) = v.usable_s {
        parts.push(endurance::fmt_duration(s));
    }
    if let Some(m) = v.usable_m {
        parts.push(format!("{:.2} km", m / 1000.0));
    }
    parts.join(" and ")
}

fn endurance_json(limits: &Limits, v: &Verdict) -> serde_json::Value {
    serde_json::json!({
        "endurance_s": limits.endurance_s,
        "max_distance_m": limits.max_distance_m,
        "reserve_pct": limits.reserve_pct,
        "usable_s": v.usable_s,
        "usable_m": v.usable_m,
        "fits": v.fits,
        "reasons": v.reasons,
    })
}

/// The staged files of a list of sorties ([`Ctx::stage_sorties`]).
struct StagedSorties {
    rows: Vec<serde_json::Value>,
    missions: Vec<Mission>,
    notes: Vec<String>,
    total: f64,
}

/// What the sortie steps share.
struct Ctx<'a> {
    cfg: &'a PlanConfig,
    settings: &'a Settings,
    cps: &'a [Checkpoint],
    frame: &'a LocalFrame,
    dem: &'a LocalDem,
    local: &'a [[f64; 2]],
    model: &'a Model,
    started: Instant,
}

impl Ctx<'_> {
    /// The sorties' home (local metres): `--home`, else the checkpoint nearest the centre of
    /// the set among those whose ground is at least two clearances below the limit (room for
    /// the climb and the legs around it), else the nearest of all.
    fn home(&self) -> [f64; 2] {
        if let Some((lat, lon)) = self.cfg.build.home {
            return self.frame.to_local(lat, lon);
        }
        let n = self.local.len() as f64;
        let c = self
            .local
            .iter()
            .fold([0.0, 0.0], |a, p| [a[0] + p[0] / n, a[1] + p[1] / n]);
        let d = |p: &[f64; 2]| (p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2);
        let low = self.settings.ceiling - 3.0 * self.settings.clearance;
        let nearest = |low_only: bool| {
            self.local
                .iter()
                .filter(|p| !low_only || self.dem.height(p[0], p[1]).is_some_and(|h| h <= low))
                .min_by(|a, b| d(a).total_cmp(&d(b)))
                .copied()
        };
        nearest(true).or_else(|| nearest(false)).unwrap_or(c)
    }

    fn costs(&self) -> Result<(Costs, [f64; 2]), AppError> {
        let home = self.home();
        let ground = self.dem.height(home[0], home[1]).ok_or_else(|| {
            let (lat, lon) = self.frame.to_geo(home);
            AppError::new(
                Exit::BadInput,
                anyhow!("home ({lat:.6}, {lon:.6}) is outside the DEM or over a void; give --home"),
            )
        })?;
        let speed = match self.cfg.build.vehicle {
            crate::mission::Vehicle::Copter => self.cfg.build.hover_speed,
            _ => self.cfg.build.cruise_speed,
        };
        // `--hover S` holds S seconds at every checkpoint's photo waypoint (NAV_WAYPOINT param1),
        // so the split counts it per checkpoint, as the final check of each sortie does.
        let hold = self.cfg.build.hover;
        let c = sortie::safe_costs(
            self.dem,
            self.local,
            home,
            self.settings,
            self.model,
            hold,
            speed,
            ground,
            self.cfg.seed,
        )
        .unwrap_or_else(|| {
            sortie::straight_costs(
                self.local,
                home,
                self.settings,
                self.model,
                hold,
                speed,
                ground,
                self.cfg.seed,
            )
        });
        Ok((c, home))
    }

    /// Plan, stage and publish the sorties.
    fn sorties(
        &self,
        costs: Costs,
        home: [f64; 2],
        _observe: &mut dyn FnMut(&GenerationRecord),
    ) -> Result<PlanOutcome, AppError> {
        let cfg = self.cfg;
        let (hlat, hlon) = self.frame.to_geo(home);
        let build = BuildOptions {
            home: Some((hlat, hlon)),
            ..cfg.build.clone()
        };
        let labels = checkpoints::labels(self.cps);
        let lattice = sortie::plan_lattice(self.dem, self.local, &[home], self.settings);
        let inputs = SortieInputs {
            terrain: self.dem,
            frame: self.frame,
            checkpoints: self.local,
            home,
            settings: self.settings,
            method: cfg.method,
            seed: cfg.seed,
            build: &build,
            model: self.model,
            options: &cfg.sorties,
            labels: &labels,
            lattice: lattice.as_ref(),
        };
        // The straight-line bound first (cheap). The terrain-aware one costs 1.5-7 s (grid and
        // one Dijkstra per checkpoint) and can only change the verdict "within 1 of the bound"
        // when the planned count is more than one above the straight-line bound: it is kept
        // only then (plan.json's `lower_bound_parts.terrain` is null otherwise). From
        // [`SPECULATIVE_BOUND`] checkpoints it is computed beside the planning (`rayon::join`:
        // the planning's rounds of one or two sorties leave a core idle, and at that size the
        // planned count is far above the straight-line bound), else after it, when needed.
        let limits = &cfg.sorties.limits;
        let straight = sortie::lower_bound(self.local, home, self.settings.radius, &costs, limits);
        let bound_costs = costs.clone();
        let terrain_bound = || {
            let terrain = super::sortie_bound::for_plan(self.dem, self.local, home, self.settings);
            sortie::lower_bound_with(
                self.local,
                home,
                self.settings.radius,
                &bound_costs,
                limits,
                Some(&terrain),
            )
        };
        let (planned, beside) = if limits.any() && self.local.len() >= SPECULATIVE_BOUND {
            let (p, b) = rayon::join(|| sortie::plan_sorties(&inputs, costs), terrain_bound);
            (p?, Some(b))
        } else {
            (sortie::plan_sorties(&inputs, costs)?, None)
        };
        let lower = if limits.any() && planned.sorties.len() > straight.count + 1 {
            beside.unwrap_or_else(terrain_bound)
        } else {
            straight
        };
        let elapsed = self.started.elapsed().as_secs_f64();
        self.publish_sorties(&planned, home, lower, elapsed)
    }

    /// Stage every sortie's files under `sortie-NN/` (numbered in the order of `list`) and
    /// return their `plan.json` rows, missions, notes and total flight time. A sortie with a
    /// home index (several homes) names it in its notes and gets a `home` entry in its row
    /// (from `homes`: lat, lon, ground).
    fn stage_sorties(
        &self,
        set: &mut OutputSet,
        list: &[(&Sortie, Option<usize>)],
        homes: &[[f64; 3]],
    ) -> Result<StagedSorties, AppError> {
        let limits = self.cfg.sorties.limits;
        let mut notes = Vec::new();
        let mut missions = Vec::new();
        let mut rows = Vec::new();
        let mut total = 0.0;
        for (k, &(s, home)) in list.iter().enumerate() {
            let dir = sortie_dir(k + 1);
            let label = match home {
                Some(h) => format!("sortie {} (home {})", k + 1, h + 1),
                None => format!("sortie {}", k + 1),
            };
            let route = PlannedRoute {
                terrain: self.dem,
                frame: self.frame,
                path: s.result.path.clone(),
                checkpoints: s.points.clone(),
                order: s.result.order.clone(),
                ceiling: self.settings.ceiling,
                clearance: self.settings.clearance,
                radius: self.settings.radius,
            };
            let staged =
                flight::stage_built(&route, &s.built, &s.report, set, &format!("{dir}/"), false)
                    .map_err(|r| r.error)?;
            let mut csv = String::from("generation,evaluations,best_fitness\n");
            for r in &s.result.history {
                csv.push_str(&format!(
                    "{},{},{:e}\n",
                    r.generation, r.evaluations, r.best_fitness
                ));
            }
            set.write(&format!("{dir}/convergence.csv"), csv.as_bytes())
                .exit(Exit::Output)?;
            let v = limits.verdict(&s.flight);
            total += s.flight.total_s;
            notes.push(format!(
                "{label}: {} checkpoint{}, {}{}",
                s.checkpoints.len(),
                if s.checkpoints.len() == 1 { "" } else { "s" },
                endurance::describe(&s.flight),
                if limits.any() {
                    if v.fits {
                        " - fits".to_string()
                    } else {
                        format!(" - OVER: {}", v.reasons.join("; "))
                    }
                } else {
                    String::new()
                }
            ));
            notes.extend(staged.notes.iter().map(|n| format!("{label}: {n}")));
            let mut row = serde_json::json!({
                "sortie": k + 1,
                "dir": dir,
                "checkpoints": s.checkpoints,
                "names": s.checkpoints.iter().map(|&c| self.cps[c].name.clone()).collect::<Vec<_>>(),
                "seed": s.seed,
                "path_length_m": plan::geodesic::closed_length(&s.result.path),
                "mission_distance_m": s.flight.distance_m,
                "flight_time_s": s.flight.total_s,
                "flight_time": s.flight,
                "estimated_s": s.estimated_s,
                "endurance": endurance_json(&limits, &v),
                "utility": s.result.utility,
                "unvisited": s.result.unvisited.iter().filter(|&&i| i < s.checkpoints.len()).map(|&i| self.cps[s.checkpoints[i]].name.clone()).collect::<Vec<_>>(),
                "min_clearance_m": s.report.min_clearance.as_ref().map(|w| w.clearance_m),
                "evaluations": s.result.evaluations,
                "generations": s.result.generations,
                "items": s.built.mission.items.len(),
                "attempts": s.attempts,
                "timings": {"plan_s": s.plan_s, "build_check_s": s.build_s},
            });
            if let (Some(h), Some(g)) = (home, home.and_then(|h| homes.get(h))) {
                row["home"] = serde_json::json!({
                    "index": h + 1,
                    "lat": g[0],
                    "lon": g[1],
                    "ground_m": g[2],
                });
            }
            rows.push(row);
            missions.push(staged.mission);
        }
        Ok(StagedSorties {
            rows,
            missions,
            notes,
            total,
        })
    }

    /// Several homes (issue #16, `--home` repeated; see [`super::homes`]): each checkpoint to
    /// its nearest home by safe distance, each home's checkpoints planned by the single-home
    /// sortie machinery (without limits: one closed tour per home), numbered globally, home 1's
    /// sorties first; one `plan.json`, one map, published at once.
    fn homes_sorties(&self) -> Result<PlanOutcome, AppError> {
        use super::homes;
        let cfg = self.cfg;
        let limits = cfg.sorties.limits;
        let homes_xy: Vec<[f64; 2]> = cfg
            .homes
            .iter()
            .map(|&(lat, lon)| self.frame.to_local(lat, lon))
            .collect();
        let grounds = homes::grounds(self.dem, self.frame, &homes_xy, self.settings)?;
        let homes_geo: Vec<[f64; 3]> = cfg
            .homes
            .iter()
            .zip(&grounds)
            .map(|(&(lat, lon), &g)| [lat, lon, g])
            .collect();
        let t_assign = Instant::now();
        let hd = homes::home_distances(self.dem, self.local, &homes_xy, self.settings);
        let nearest = homes::assign(&hd);
        let assign_s = t_assign.elapsed().as_secs_f64();
        let speed = match cfg.build.vehicle {
            crate::mission::Vehicle::Copter => cfg.build.hover_speed,
            _ => cfg.build.cruise_speed,
        };
        let hold = cfg.build.hover;
        let labels = checkpoints::labels(self.cps);
        let overheads: Vec<f64> = grounds
            .iter()
            .map(|&g| homes::overhead_s(self.settings.ceiling, g, self.model))
            .collect();
        // Boundary checkpoints moved between homes while the split's estimate improves.
        let mut moved = nearest.clone();
        let mut refinement = if limits.any() && self.local.len() <= homes::REFINE_UP_TO {
            let n = self.local.len();
            let m = homes::pair_matrix(self.dem, self.local, self.settings);
            homes::refine(
                &mut moved,
                &hd,
                &|a, b| m[a * n + b],
                &overheads,
                hold,
                speed,
                &limits,
            )
        } else {
            homes::refine(
                &mut moved,
                &hd,
                &|_, _| 0.0,
                &overheads,
                hold,
                speed,
                &limits,
            )
        };
        // Without limits: one closed tour per home (each home's checkpoints forced into one).
        let opts = if cfg.sorties.inactive() {
            SortieOptions {
                limits,
                force: Some(1),
            }
        } else {
            cfg.sorties.clone()
        };
        type Planned = Vec<(usize, Sorties, sortie::LowerBound, u64)>;
        // One lattice over every home's area, which each home's sorties cut their caches from.
        let lattice = sortie::plan_lattice(self.dem, self.local, &homes_xy, self.settings);
        let plan_all = |groups: &[Vec<usize>]| -> Result<Planned, AppError> {
            let mut planned: Planned = Vec::new();
            for (h, g) in groups.iter().enumerate() {
                if g.is_empty() {
                    continue;
                }
                let home = homes_xy[h];
                let pts: Vec<[f64; 2]> = g.iter().map(|&c| self.local[c]).collect();
                let seed = homes::home_seed(cfg.seed, h);
                let costs = sortie::safe_costs(
                    self.dem,
                    &pts,
                    home,
                    self.settings,
                    self.model,
                    hold,
                    speed,
                    grounds[h],
                    seed,
                )
                .unwrap_or_else(|| {
                    sortie::straight_costs(
                        &pts,
                        home,
                        self.settings,
                        self.model,
                        hold,
                        speed,
                        grounds[h],
                        seed,
                    )
                });
                let lower = sortie::lower_bound(&pts, home, self.settings.radius, &costs, &limits);
                let build = BuildOptions {
                    home: Some((homes_geo[h][0], homes_geo[h][1])),
                    ..cfg.build.clone()
                };
                // The group's checkpoints named by the whole set's numbers and names.
                let group_labels: Vec<String> = g.iter().map(|&c| labels[c].clone()).collect();
                let inputs = SortieInputs {
                    terrain: self.dem,
                    frame: self.frame,
                    checkpoints: &pts,
                    home,
                    settings: self.settings,
                    method: cfg.method,
                    seed,
                    build: &build,
                    model: self.model,
                    options: &opts,
                    labels: &group_labels,
                    lattice: lattice.as_ref(),
                };
                let mut p = sortie::plan_sorties(&inputs, costs).map_err(|e| {
                    // The checkpoints of the whole set that fit from no home are named.
                    let every = (e.exit == Exit::Infeasible)
                        .then(|| {
                            homes::unreachable_from_every_home(
                                &hd, &overheads, hold, speed, &limits, &labels,
                            )
                        })
                        .flatten()
                        .map_or(String::new(), |s| format!("; {s}"));
                    AppError::new(
                        e.exit,
                        anyhow!("{:#}{every}", e.error).context(format!(
                            "the sorties of home {} ({:.6}, {:.6}), {} checkpoint(s)",
                            h + 1,
                            homes_geo[h][0],
                            homes_geo[h][1],
                            g.len()
                        )),
                    )
                })?;
                // The group's indices back to the whole set's.
                for s in &mut p.sorties {
                    for c in &mut s.checkpoints {
                        *c = g[*c];
                    }
                }
                planned.push((h, p, lower, seed));
            }
            Ok(planned)
        };
        let score = |p: &Planned| -> (usize, f64) {
            p.iter()
                .flat_map(|(_, s, ..)| &s.sorties)
                .fold((0, 0.0), |a, s| (a.0 + 1, a.1 + s.flight.total_s))
        };
        // The nearest-home assignment is planned; the moved one too when it differs, and kept
        // only when it plans into fewer sorties, or as many in less flight time.
        let first = plan_all(&homes::groups(&nearest, homes_xy.len()));
        let (home_of, planned) = if refinement.moved.is_empty() {
            (nearest, first?)
        } else {
            let second = plan_all(&homes::groups(&moved, homes_xy.len()));
            refinement.planned_nearest = first.as_ref().ok().map(score);
            refinement.planned_moved = second.as_ref().ok().map(score);
            match (first, second) {
                (Ok(a), Ok(b)) => {
                    let (sa, sb) = (score(&a), score(&b));
                    if sb.0 < sa.0 || (sb.0 == sa.0 && sb.1 < sa.1) {
                        refinement.kept = "moved";
                        (moved, b)
                    } else {
                        refinement.kept = "nearest";
                        (nearest, a)
                    }
                }
                (Ok(a), Err(_)) => {
                    refinement.kept = "nearest";
                    (nearest, a)
                }
                (Err(_), Ok(b)) => {
                    refinement.kept = "moved";
                    (moved, b)
                }
                (Err(e), Err(_)) => return Err(e),
            }
        };
        let groups = homes::groups(&home_of, homes_xy.len());
        let mut notes = Vec::new();
        for (h, g) in groups.iter().enumerate() {
            if g.is_empty() {
                notes.push(format!(
                    "home {} ({:.6}, {:.6}) is the nearest home of no checkpoint: no sortie flies from it",
                    h + 1,
                    homes_geo[h][0],
                    homes_geo[h][1]
                ));
            }
        }
        // The bound for any split from any of the homes (not only this assignment).
        let bound = homes::lower_bound(
            self.local,
            &homes_xy,
            &overheads,
            hold,
            speed,
            self.settings.radius,
            &limits,
        );

        let mut set = OutputSet::begin(&cfg.out)
            .context("creating the output directory")
            .exit(Exit::Output)?;
        let list: Vec<(&Sortie, Option<usize>)> = planned
            .iter()
            .flat_map(|(h, p, _, _)| p.sorties.iter().map(move |s| (s, Some(*h))))
            .collect();
        let managed_owned = managed_names(&cfg.out, list.len());
        let managed: Vec<&str> = managed_owned.iter().map(String::as_str).collect();
        let staged = self.stage_sorties(&mut set, &list, &homes_geo)?;
        notes.extend(staged.notes);
        let total = staged.total;
        // The total as the summary and the map state it: the sortie times each `sortie K` line
        // prints (whole seconds) summed, so the homes' times in the summary add up to it.
        let secs = |t: f64| if t.is_finite() { t.round() } else { t };
        let shown_total: f64 = list.iter().map(|(s, _)| secs(s.flight.total_s)).sum();
        let legs: Vec<Vec<[f64; 2]>> = list
            .iter()
            .map(|(s, _)| s.built.flown.iter().map(|f| f.xy).collect())
            .collect();
        let sortie_home: Vec<usize> = list.iter().map(|(_, h)| h.unwrap_or(0)).collect();
        let map_path = set.path("map.png");
        crate::render::map::sorties_homes_map_png(
            &map_path,
            &crate::render::map::MapInput {
                terrain: self.dem,
                ceiling: self.settings.ceiling,
                clearance: self.settings.clearance,
                radius: self.settings.radius,
                checkpoints: self.local,
                spline: &[],
                legs: &[],
                home: None,
                violations: &[],
                title: format!(
                    "{} sorties from {} homes, {} checkpoints, total flight time {}",
                    list.len(),
                    homes_xy.len(),
                    self.cps.len(),
                    endurance::fmt_duration(shown_total)
                ),
            },
            &legs,
            crate::render::map::Homes {
                homes: &homes_xy,
                sortie_home: &sortie_home,
            },
        )
        .map_err(|e| AppError::new(Exit::Output, e))?;
        // Per home: its checkpoints, sorties, seed, reference tour and the single-home bound of
        // its own checkpoints (a bound for this assignment only).
        let mut first = 1;
        let per_home: Vec<serde_json::Value> = (0..homes_xy.len())
            .map(|h| {
                let g = &groups[h];
                let entry = planned.iter().find(|(i, ..)| *i == h);
                let count = entry.map_or(0, |(_, p, ..)| p.sorties.len());
                let sorties: Vec<usize> = (first..first + count).collect();
                first += count;
                let mut v = serde_json::json!({
                    "index": h + 1,
                    "lat": homes_geo[h][0],
                    "lon": homes_geo[h][1],
                    "ground_m": homes_geo[h][2],
                    "overhead_s": overheads[h],
                    "checkpoints": g,
                    "sorties": sorties,
                    // Its sorties' estimated flight time (the homes' add up to `flight_time_s`).
                    "flight_time_s": list
                        .iter()
                        .filter(|(_, hh)| *hh == Some(h))
                        .map(|(s, _)| s.flight.total_s)
                        .sum::<f64>(),
                });
                if let Some((_, p, lower, seed)) = entry {
                    let (ref_s, ref_m) = p.costs.reference();
                    v["seed"] = serde_json::json!(seed);
                    v["reference_tour_order"] =
                        serde_json::json!(p.costs.order.iter().map(|&c| g[c]).collect::<Vec<_>>());
                    v["reference_tour_m"] = serde_json::json!(ref_m);
                    v["reference_tour_s"] = serde_json::json!(ref_s);
                    v["lower_bound_own_checkpoints"] = serde_json::json!(lower.count);
                    v["first_split"] = serde_json::json!(p.first_split.groups.len());
                    v["resplits"] = serde_json::json!(p.resplits);
                    v["calibration"] = serde_json::json!(p.calibration);
                    v["search"] = serde_json::json!(p.search);
                    v["timings"] = serde_json::json!({
                        "ordering_s": p.costs.timings.ordering_s,
                        "home_distances_s": p.costs.timings.home_distances_s,
                        "pair_matrix_s": p.costs.timings.pair_matrix_s,
                        "straight_fallback": p.costs.timings.straight_fallback,
                        "split_s": p.split_s,
                        "planning_rounds_s": p.rounds_s,
                    });
                }
                v
            })
            .collect();
        let elapsed = self.started.elapsed().as_secs_f64();
        let json = serde_json::json!({
            "method": cfg.method,
            "seed": cfg.seed,
            "settings": self.settings,
            "dem": cfg.dem.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
            "dem_cell_m": self.dem.cell_size(),
            "checkpoints_file": cfg.checkpoints.display().to_string(),
            "frame": {"lat0": self.frame.lat0, "lon0": self.frame.lon0},
            "checkpoints": self.cps.iter().map(|c| serde_json::json!({"name": c.name, "lat": c.lat, "lon": c.lon})).collect::<Vec<_>>(),
            "homes": per_home,
            "home_of": home_of.iter().map(|h| h + 1).collect::<Vec<_>>(),
            "endurance": {
                "endurance_s": limits.endurance_s,
                "max_distance_m": limits.max_distance_m,
                "reserve_pct": limits.reserve_pct,
                "usable_s": limits.usable_s(),
                "usable_m": limits.usable_m(),
                "fits": list.iter().all(|(s, _)| limits.verdict(&s.flight).fits),
            },
            "model": self.model,
            "split": {
                "approach": "several homes: every checkpoint to the home with the least safe distance (grid Dijkstra over the safe cells from each home; ties to the lower index), then each home's checkpoints split and planned as the single-home sorties are (route-first/split from that home; without limits one closed tour per home); sorties numbered home 1's first",
                "assignment_metric": hd.metric,
                "assignment": refinement,
                "lower_bound": bound.count,
                "lower_bound_parts": bound,
                "sum_of_own_bounds": planned.iter().map(|(_, _, l, _)| l.count).sum::<usize>(),
            },
            "sortie_count": list.len(),
            "sorties": staged.rows,
            "flight_time_s": total,
            "elapsed_s": elapsed,
            "timings": {
                "assignment_s": assign_s,
                "total_s": elapsed,
            },
        });
        let text = serde_json::to_string_pretty(&json)
            .context("encoding plan.json")
            .exit(Exit::Internal)?;
        set.write("plan.json", text.as_bytes()).exit(Exit::Output)?;
        set.publish(&managed).exit(Exit::Output)?;
        notes.extend(kept_sortie_dirs(&cfg.out, list.len()));
        // Each home's share, in the words of the single-home summary; its time is its sorties'
        // as `sortie K (home H)` prints them (whole seconds) summed, so the homes' checkpoints,
        // sorties and times add up to the totals shown.
        let per: Vec<String> = per_home
            .iter()
            .enumerate()
            .map(|(h, v)| {
                let s: Vec<u64> = v["sorties"]
                    .as_array()
                    .map(|a| a.iter().filter_map(|x| x.as_u64()).collect())
                    .unwrap_or_default();
                let n = v["checkpoints"].as_array().map_or(0, Vec::len);
                let which = match s.as_slice() {
                    [] => "0 sorties".to_string(),
                    [one] => format!("1 sortie ({one})"),
                    [a, .., b] => format!("{} sorties ({a}-{b})", s.len()),
                };
                let time: f64 = list
                    .iter()
                    .filter(|(_, hh)| *hh == Some(h))
                    .map(|(s, _)| secs(s.flight.total_s))
                    .sum();
                format!(
                    "home {} ({:.6}, {:.6}): {} checkpoint{} in {}, estimated flight time {}",
                    v["index"],
                    v["lat"].as_f64().unwrap_or(f64::NAN),
                    v["lon"].as_f64().unwrap_or(f64::NAN),
                    n,
                    if n == 1 { "" } else { "s" },
                    which,
                    endurance::fmt_duration(time)
                )
            })
            .collect();
        let summary = format!(
            "Planned {} checkpoints in {} sorties from {} homes with {} (seed {}): total estimated flight time {}; {}; {:.2} s. {}. Wrote {}.",
            self.cps.len(),
            list.len(),
            homes_xy.len(),
            cfg.method,
            cfg.seed,
            endurance::fmt_duration(shown_total),
            if limits.any() {
                format!("lower bound {} sorties from any of the homes", bound.count)
            } else {
                "no endurance or distance limit: one closed tour per home".to_string()
            },
            elapsed,
            {
                // "Home 1 (...): ...; home 2 (...): ..."
                let mut p = per.join("; ");
                p.replace_range(..1, "H");
                p
            },
            cfg.out.join("plan.json").display()
        );
        Ok(PlanOutcome {
            summary,
            notes,
            mission: None,
            refused: None,
            sortie_missions: staged.missions,
        })
    }

    fn publish_sorties(
        &self,
        p: &Sorties,
        home: [f64; 2],
        lower: sortie::LowerBound,
        elapsed: f64,
    ) -> Result<PlanOutcome, AppError> {
        let cfg = self.cfg;
        let limits = cfg.sorties.limits;
        let mut set = OutputSet::begin(&cfg.out)
            .context("creating the output directory")
            .exit(Exit::Output)?;
        let managed_owned = managed_names(&cfg.out, p.sorties.len());
        let managed: Vec<&str> = managed_owned.iter().map(String::as_str).collect();
        let list: Vec<(&Sortie, Option<usize>)> = p.sorties.iter().map(|s| (s, None)).collect();
        let StagedSorties {
            rows,
            missions,
            notes,
            total,
        } = self.stage_sorties(&mut set, &list, &[])?;
        // One map, each sortie in its colour.
        let legs: Vec<Vec<[f64; 2]>> = p
            .sorties
            .iter()
            .map(|s| s.built.flown.iter().map(|f| f.xy).collect())
            .collect();
        let map_path = set.path("map.png");
        crate::render::map::sorties_map_png(
            &map_path,
            &crate::render::map::MapInput {
                terrain: self.dem,
                ceiling: self.settings.ceiling,
                clearance: self.settings.clearance,
                radius: self.settings.radius,
                checkpoints: self.local,
                spline: &[],
                legs: &[],
                home: Some(home),
                violations: &[],
                title: format!(
                    "{} sorties from home, {} checkpoints, total flight time {}",
                    p.sorties.len(),
                    self.cps.len(),
                    endurance::fmt_duration(total)
                ),
            },
            &legs,
        )
        .map_err(|e| AppError::new(Exit::Output, e))?;
        let (ref_s, ref_m) = p.costs.reference();
        let geo_home = {
            let (lat, lon) = self.frame.to_geo(home);
            [
                lat,
                lon,
                self.dem.height(home[0], home[1]).unwrap_or(f64::NAN),
            ]
        };
        let json = serde_json::json!({
            "method": cfg.method,
            "seed": cfg.seed,
            "settings": self.settings,
            "dem": cfg.dem.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
            "dem_cell_m": self.dem.cell_size(),
            "checkpoints_file": cfg.checkpoints.display().to_string(),
            "frame": {"lat0": self.frame.lat0, "lon0": self.frame.lon0},
            "checkpoints": self.cps.iter().map(|c| serde_json::json!({"name": c.name, "lat": c.lat, "lon": c.lon})).collect::<Vec<_>>(),
            "home": geo_home,
            "endurance": {
                "endurance_s": limits.endurance_s,
                "max_distance_m": limits.max_distance_m,
                "reserve_pct": limits.reserve_pct,
                "usable_s": limits.usable_s(),
                "usable_m": limits.usable_m(),
                "fits": p.sorties.iter().all(|s| limits.verdict(&s.flight).fits),
            },
            "model": self.model,
            "split": {
                "approach": "route-first/split: the safe tour order cut by dynamic programming (fewest sorties, then least estimated time), non-neighbour runs merged, then local search between sorties on the safe distance matrix (route elimination, relocate, swap, 2-opt*), then ruin and recreate (SISR string removals with fleet minimisation) with the legs it uses computed exactly on the safe-cell map; each sortie planned as its own closed tour from home",
                "forced": cfg.sorties.force,
                "reference_tour_order": p.costs.order,
                "reference_tour_m": ref_m,
                "reference_tour_s": ref_s,
                "lower_bound": lower.count,
                "lower_bound_parts": lower,
                "inflation": sortie::ALPHA,
                "first_split": p.first_split.groups.len(),
                "calibration": p.calibration,
                "search": p.search,
                "resplits": p.resplits,
            },
            "sortie_count": p.sorties.len(),
            "sorties": rows,
            "flight_time_s": total,
            "elapsed_s": elapsed,
            "timings": {
                "ordering_s": p.costs.timings.ordering_s,
                "home_distances_s": p.costs.timings.home_distances_s,
                "pair_matrix_s": p.costs.timings.pair_matrix_s,
                "straight_fallback": p.costs.timings.straight_fallback,
                "split_s": p.split_s,
                "planning_rounds_s": p.rounds_s,
                "total_s": elapsed,
            },
        });
        let text = serde_json::to_string_pretty(&json)
            .context("encoding plan.json")
            .exit(Exit::Internal)?;
        set.write("plan.json", text.as_bytes()).exit(Exit::Output)?;
        set.publish(&managed).exit(Exit::Output)?;
        let mut notes = notes;
        notes.extend(kept_sortie_dirs(&cfg.out, p.sorties.len()));
        let summary = format!(
            "Planned {} checkpoints in {} sorties from home ({:.6}, {:.6}) with {} (seed {}): total estimated flight time {}; {}; {:.2} s. Wrote {}.",
            self.cps.len(),
            p.sorties.len(),
            geo_home[0],
            geo_home[1],
            cfg.method,
            cfg.seed,
            endurance::fmt_duration(total),
            {
                // The reference tour in the limits' own units (time, distance or both).
                let (mut reference, mut usable) = (Vec::new(), Vec::new());
                if let Some(u) = limits.usable_s() {
                    reference.push(endurance::fmt_duration(ref_s));
                    usable.push(endurance::fmt_duration(u));
                }
                if let Some(u) = limits.usable_m() {
                    reference.push(format!("{:.2} km", ref_m / 1000.0));
                    usable.push(format!("{:.2} km", u / 1000.0));
                }
                if usable.is_empty() {
                    // No limit: the bound (1) says nothing; the count was forced.
                    format!(
                        "no endurance or distance limit (reference tour {})",
                        endurance::fmt_duration(ref_s)
                    )
                } else {
                    format!(
                        "lower bound {} sorties (reference tour {} over the usable {})",
                        lower.count,
                        reference.join(", "),
                        usable.join(" and ")
                    )
                }
            },
            elapsed,
            cfg.out.join("plan.json").display()
        );
        Ok(PlanOutcome {
            summary,
            notes,
            mission: None,
            refused: None,
            sortie_missions: missions,
        })
    }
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
    let length_km = plan::geodesic::closed_length(&result.path) / 1000.0;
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
        "path_length_m": plan::geodesic::closed_length(&r.path),
        "utility": r.utility,
        "unvisited": r.unvisited.iter().map(|&i| cps[i].name.clone()).collect::<Vec<_>>(),
        "min_clearance_m": r.min_clearance,
        "min_clearance_conservative_m": r.min_clearance_conservative,
        "evaluations": r.evaluations,
        "local_search_evaluations": r.local_search_evaluations,
        "steps": r.steps,
        "step_seconds": r.step_seconds,
        "start": stage_json(&r.start),
        "evolved": stage_json(&r.evolved),
        "final": stage_json(&r.utility),
        "generations": r.generations,
        "elapsed_s": elapsed,
    })
}
