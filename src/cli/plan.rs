//! `terraplan plan`: DEM tiles + checkpoints -> the enhanced GA -> `plan.json`,
//! `convergence.csv`, then the flyable mission files (and an optional upload).
//!
//! Defaults (the README's bare `terraplan plan`): the bundled tile `dem/rmnp-dem.tif`, the
//! checkpoints `missions/rmnp-40.csv`, ceiling 3700 m AMSL, clearance 50 m, camera radius 250 m,
//! GA_5, seed 1, output `./out`.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;

use super::link::UploadOpts;
use crate::app::{self, limits, plan::PlanConfig};
use crate::error::{CmdResult, Exit, Failure, WithExit};
use crate::mission::Mission;
use crate::plan::{self, Method, Sampling, Settings};

/// `--camera`
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CameraArg {
    /// One photo at each checkpoint's waypoint.
    Photo,
    /// No camera items.
    None,
}

/// `terraplan plan` (clap flags; [`construct_config`] turns them into an [`app::plan::PlanConfig`])
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// DEM tiles: files or directories (SRTM .hgt, GeoTIFF, USGS DEM). Repeatable.
    #[arg(long, value_name = "PATH", default_value = "dem/rmnp-dem.tif")]
    pub dem: Vec<PathBuf>,
    /// Checkpoints file (CSV `lat,lon[,name]` or GeoJSON points).
    #[arg(long, value_name = "FILE", default_value = "missions/rmnp-40.csv")]
    pub checkpoints: PathBuf,
    /// Flight altitude / altitude limit AL, metres AMSL.
    #[arg(long, default_value_t = 3700.0)]
    pub ceiling: f64,
    /// Safe distance Sd above terrain, metres.
    #[arg(long, default_value_t = 50.0)]
    pub clearance: f64,
    /// Camera radius Rc, metres.
    #[arg(long, default_value_t = 250.0)]
    pub radius: f64,
    /// Initial-population method: ga1, ga2, ga3, ga4 or ga5.
    #[arg(long, default_value = "ga5", value_parser = parse_method)]
    pub method: Method,
    /// Seed of every random step (same seed, same plan).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output directory.
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
    /// Population size p (paper Table 2: 20).
    #[arg(long, default_value_t = 20)]
    pub population: usize,
    /// Generations G (paper: 1000).
    #[arg(long, default_value_t = 1000)]
    pub generations: usize,
    /// Weights a1..a5 of the utility, comma separated (paper Table 2: 10,750,1,1000,100).
    #[arg(long, value_name = "A1,A2,A3,A4,A5", value_parser = parse_weights)]
    pub weights: Option<[f64; 5]>,
    /// Length unit of the length terms f1, f3 in metres (default: one DEM cell).
    #[arg(long, value_name = "M")]
    pub length_unit: Option<f64>,
    /// Sharpest allowed turn theta_S at a control point, degrees (paper: 60).
    #[arg(long, default_value_t = 60.0)]
    pub max_turn: f64,
    /// Vibrational mutation amplitude beta (paper: 0.5).
    #[arg(long, default_value_t = 0.5)]
    pub mutation_amplitude: f64,
    /// Vibrational mutation period fr in generations (paper: 10).
    #[arg(long, default_value_t = 10)]
    pub mutation_every: usize,
    /// Initial-population noise amp.
    #[arg(long, default_value_t = 0.1)]
    pub init_amplitude: f64,
    /// FCM clusters of the terrain above the ceiling (GA_3, GA_4).
    #[arg(long, default_value_t = 8)]
    pub clusters: usize,
    /// Ant System iterations.
    #[arg(long, default_value_t = 200)]
    pub aco_iterations: usize,
    /// Path points per utility evaluation (default: spaced at half a DEM cell).
    #[arg(long, value_name = "N")]
    pub samples: Option<usize>,
    /// Stop once feasible and stalled for this many generations (0 = never; off with --paper).
    #[arg(long, default_value_t = 200)]
    pub stall: usize,
    /// Pattern-search evaluations on the best path after the GA (0 = none; off with --paper).
    #[arg(long, default_value_t = 2000)]
    pub local_search: u64,
    /// No detour repair (rerouting collided stretches around high ground on a grid of safe
    /// cells, for GA_5's initial path and the final path; off with --paper).
    #[arg(long)]
    pub no_detour: bool,
    /// Faithful to the paper: no tour polish, terrain cache, conservative piece check (f4 counts
    /// path points), early stop, checkpoint anchoring, local search, detour repair or
    /// reachability check.
    #[arg(long)]
    pub paper: bool,
    /// Options for turning the planned path into a flyable mission.
    #[command(flatten)]
    pub flight: super::flight::FlightOpts,
    // --- camera actions (issue 16.4) ---
    /// Camera action at each checkpoint's waypoint: `photo` (MAV_CMD_IMAGE_START_CAPTURE, one
    /// image; ArduPilot, PX4 and MAVSDK all run it) or `none`.
    #[arg(long, value_enum, default_value = "photo")]
    pub camera: CameraArg,
    /// Hold time at each checkpoint's waypoint, seconds (copters: NAV_WAYPOINT param1, the
    /// photo is taken when the hold ends; 0 = fly through).
    #[arg(long, value_name = "S", default_value_t = 0.0)]
    pub hover: f64,
    /// Point the gimbal at this pitch once after the takeoff, degrees (-90 = straight down):
    /// MAV_CMD_DO_MOUNT_CONTROL for `--firmware ardupilot`, MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW
    /// otherwise. No gimbal item without it.
    #[arg(long, value_name = "DEG", allow_hyphen_values = true)]
    pub gimbal_pitch: Option<f64>,
    /// Options for uploading the mission after planning.
    #[command(flatten)]
    pub upload: super::link::UploadOpts,
    // --- Endurance and sorties (issue #16; wt-sortie's block of flags) ---
    /// Endurance, distance and reserve limits: a tour that does not fit is split into sorties.
    #[command(flatten)]
    pub endurance: super::check::EnduranceArgs,
    /// Split into exactly this many sorties (each a closed tour from home).
    #[arg(long, value_name = "N")]
    pub sorties: Option<usize>,
}

fn parse_method(s: &str) -> Result<Method, String> {
    s.parse()
}

fn parse_weights(s: &str) -> Result<[f64; 5], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|e| format!("{x:?}: {e}")))
        .collect::<Result<_, _>>()?;
    v.try_into()
        .map_err(|v: Vec<f64>| format!("need 5 weights a1..a5, got {}", v.len()))
}

impl PlanArgs {
    /// The GA settings these arguments ask for (the length unit is filled in from the DEM).
    pub fn settings(&self) -> Settings {
        let mut s = Settings::table2()
            .with_ceiling(self.ceiling)
            .with_clearance(self.clearance)
            .with_radius(self.radius)
            .with_population(self.population)
            .with_generations(self.generations)
            .with_max_turn_deg(self.max_turn)
            .with_mutation_amplitude(self.mutation_amplitude)
            .with_init_amplitude(self.init_amplitude)
            .with_clusters(self.clusters)
            .with_stall_generations((self.stall > 0).then_some(self.stall));
        if let Some(w) = self.weights {
            s = s.with_weights(w);
        }
        if let Some(n) = self.samples {
            s = s.with_sampling(Sampling::Points(n));
        }
        if let Some(l) = self.length_unit {
            s = s.with_length_unit(l);
        }
        s.mutation_every = self.mutation_every;
        s.aco.iterations = self.aco_iterations;
        s.with_local_search(self.local_search)
            .with_detour(!self.no_detour)
            .with_paper(self.paper)
    }
}

/// The bundled default inputs, found relative to the working directory or, failing that, to
/// the source tree the binary was built from (so a bare `plan` also works outside the root).
fn bundled_default(p: &Path, default: &str) -> PathBuf {
    if p != Path::new(default) || p.exists() {
        return p.to_path_buf();
    }
    let alt = Path::new(env!("CARGO_MANIFEST_DIR")).join(default);
    if alt.exists() {
        alt
    } else {
        p.to_path_buf()
    }
}

/// Turn the flags into a validated [`PlanConfig`] (fd's `construct_config`: the only place
/// that does). Every number is checked against its documented limit ([`limits`]) before any
/// file is read: a bad flag is exit 2, naming the flag.
pub fn construct_config(mut args: PlanArgs) -> Result<(PlanConfig, UploadOpts), Failure> {
    if let [d] = args.dem.as_mut_slice() {
        *d = bundled_default(d, "dem/rmnp-dem.tif");
    }
    args.checkpoints = bundled_default(&args.checkpoints, "missions/rmnp-40.csv");
    limits::CEILING.check(args.ceiling)?;
    limits::CLEARANCE.check(args.clearance)?;
    limits::RADIUS.check(args.radius)?;
    limits::POPULATION.check(args.population as u64)?;
    limits::GENERATIONS.check(args.generations as u64)?;
    if let Some(w) = args.weights {
        for v in w {
            limits::WEIGHT.check(v)?;
        }
    }
    limits::LENGTH_UNIT.check_opt(args.length_unit)?;
    limits::MAX_TURN.check(args.max_turn)?;
    limits::MUTATION_AMPLITUDE.check(args.mutation_amplitude)?;
    limits::MUTATION_EVERY.check(args.mutation_every as u64)?;
    limits::INIT_AMPLITUDE.check(args.init_amplitude)?;
    limits::CLUSTERS.check(args.clusters as u64)?;
    limits::ACO_ITERATIONS.check(args.aco_iterations as u64)?;
    if let Some(n) = args.samples {
        limits::SAMPLES.check(n as u64)?;
    }
    limits::STALL.check(args.stall as u64)?;
    limits::LOCAL_SEARCH.check(args.local_search)?;
    let settings = args.settings();
    settings.validate().exit(Exit::Usage)?;
    let mut build = args.flight.build_options()?;
    build.camera = match args.camera {
        CameraArg::Photo => crate::mission::build::CameraAction::Photo,
        CameraArg::None => crate::mission::build::CameraAction::None,
    };
    build.hover = args.hover;
    build.gimbal_pitch = args.gimbal_pitch;
    build.validate().exit(Exit::Usage)?;
    let sorties = app::sortie::SortieOptions {
        limits: args.endurance.limits()?,
        force: args.sorties,
    };
    sorties.validate()?;
    // An upload that cannot start is refused before planning, not after the files.
    args.upload.validate()?;
    let homes = args.flight.homes()?;
    app::homes::validate(&homes, args.sorties)?;
    // More vehicles than the plan can have sorties, when that is known before planning (a
    // forced count; one tour; one tour per home without limits): refused now, not after it.
    if let Some(urls) = &args.upload.upload {
        let n = urls.split(',').count();
        let most = match (args.sorties, sorties.limits.any()) {
            (Some(k), _) => Some((k, format!("--sorties {k}"))),
            (None, false) if homes.len() >= 2 => Some((
                homes.len(),
                format!(
                    "{} homes without --endurance or --max-distance",
                    homes.len()
                ),
            )),
            (None, false) => Some((
                1,
                "one tour (no --endurance, --max-distance or --sorties)".into(),
            )),
            (None, true) => None,
        };
        if let Some((k, why)) = most.filter(|(k, _)| n > *k) {
            return Err(Failure::new(
                Exit::Usage,
                anyhow::anyhow!(
                    "--upload: {n} vehicle URLs for at most {k} mission(s) ({why}): give one URL \
                     per sortie (refused before planning)"
                ),
            ));
        }
        // Fewer vehicles than a forced count of sorties: the one rule (nothing is sent), said
        // before planning rather than after it.
        if let Some(k) = args.sorties.filter(|k| n < *k) {
            let urls: Vec<String> = urls.split(',').map(|u| u.trim().to_string()).collect();
            return Err(fewer_urls_than_sorties(
                &args.out,
                k,
                &urls,
                Stage::BeforePlan,
            ));
        }
    }
    let cfg = PlanConfig {
        length_unit_from_dem: args.length_unit.is_none(),
        homes,
        dem: args.dem,
        checkpoints: args.checkpoints,
        method: args.method,
        seed: args.seed,
        out: args.out,
        settings,
        build,
        sorties,
    };
    Ok((cfg, args.upload))
}

/// Run `plan`: build the configuration, plan with a progress bar on a terminal, print the
/// summary, then upload when asked.
pub fn run(args: PlanArgs) -> CmdResult {
    let (cfg, upload) = construct_config(args)?;
    let bar = std::io::stderr().is_terminal().then(|| {
        let b = indicatif::ProgressBar::new(cfg.settings.generations as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix} [{bar:30}] {pos}/{len} generations  {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        b.set_prefix(format!("planning {}", cfg.method));
        b
    });
    // Not a terminal: a progress line every few seconds instead (issue #13.6).
    let mut lines = bar.is_none().then(|| {
        plan::progress::Progress::new(
            std::io::stderr(),
            plan::progress::every(),
            cfg.settings.generations,
            format!("planning {}", cfg.method),
        )
    });
    let mut observe = |r: &plan::GenerationRecord| {
        if let Some(b) = &bar {
            b.set_position(r.generation as u64);
            b.set_message(format!("best fitness {:.4e}", r.best_fitness));
        } else if let Some(p) = lines.as_mut() {
            p.observe(r);
        }
    };
    let outcome = app::plan::plan_mission_with(&cfg, &mut observe);
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let outcome = outcome?;
    for n in &outcome.notes {
        eprintln!("{n}");
    }
    let mut out = std::io::stdout().lock();
    writeln!(out, "{}", outcome.summary)
        .context("writing the summary")
        .exit(Exit::Output)?;
    drop(out);
    if let Some(refused) = outcome.refused {
        return Err(refused);
    }
    if let Some(urls) = &upload.upload {
        let urls: Vec<String> = urls.split(',').map(|u| u.trim().to_string()).collect();
        if !outcome.sortie_missions.is_empty() || urls.len() > 1 {
            let missions: Vec<(String, Mission)> = if outcome.sortie_missions.is_empty() {
                outcome
                    .mission
                    .into_iter()
                    .map(|m| ("the mission".to_string(), m))
                    .collect()
            } else {
                outcome
                    .sortie_missions
                    .into_iter()
                    .enumerate()
                    .map(|(k, m)| (format!("sortie {}", k + 1), m))
                    .collect()
            };
            return upload_fleet(&missions, &urls, &upload.link, &cfg.out, Stage::Planned);
        }
        let Some(mission) = outcome.mission else {
            return Err(Failure::new(
                Exit::Internal,
                anyhow::anyhow!("--upload: no flyable mission was built from the plan"),
            ));
        };
        return super::link::upload_after_plan(&mission, &upload);
    }
    Ok(Exit::Ok)
}

/// The missions `upload PATH` sends: the file itself; a `plan --out` directory's
/// `mission.plan`; or its sorties (`--sortie K`: that one; otherwise all, in order).
pub fn missions_of(path: &Path, sortie: Option<usize>) -> Result<Vec<(String, Mission)>, Failure> {
    let chosen: Vec<usize> = sortie.into_iter().collect();
    missions_chosen(path, &chosen)
}

/// [`missions_of`] for any number of `--sortie K` (none: every sortie, or the one mission),
/// in the order given; the same sortie twice is exit 2.
pub fn missions_chosen(path: &Path, sorties: &[usize]) -> Result<Vec<(String, Mission)>, Failure> {
    if let Some((i, k)) = sorties
        .iter()
        .enumerate()
        .find(|(i, k)| sorties[..*i].contains(k))
    {
        return Err(Failure::new(
            Exit::Usage,
            anyhow::anyhow!(
                "--sortie {k} is given twice (#{} and #{}): one vehicle per sortie",
                sorties.iter().position(|s| s == k).unwrap_or(0) + 1,
                i + 1
            ),
        ));
    }
    if sorties.is_empty() {
        return missions_of_one(path, None);
    }
    let mut all = Vec::with_capacity(sorties.len());
    for &k in sorties {
        all.extend(missions_of_one(path, Some(k))?);
    }
    Ok(all)
}

fn missions_of_one(path: &Path, sortie: Option<usize>) -> Result<Vec<(String, Mission)>, Failure> {
    let read = |p: &Path| crate::mission::io::read_mission(p).exit(Exit::BadInput);
    if !path.is_dir() {
        if sortie.is_some() {
            return Err(Failure::new(
                Exit::Usage,
                anyhow::anyhow!(
                    "--sortie needs a `plan --out` directory, not the file {}",
                    path.display()
                ),
            ));
        }
        return Ok(vec![(path.display().to_string(), read(path)?)]);
    }
    let sortie_plan = |k: usize| path.join(app::plan::sortie_dir(k)).join("mission.plan");
    if let Some(k) = sortie {
        let p = sortie_plan(k);
        if !p.exists() {
            // A sortie directory without its mission is a damaged output (exit 3); a number
            // the directory does not hold is a bad flag (exit 2) saying what it holds.
            if k >= 1 && p.parent().is_some_and(Path::is_dir) {
                return Err(Failure::new(
                    Exit::BadInput,
                    anyhow::anyhow!(
                        "--sortie {k}: {} does not exist (a damaged or partial output; plan again)",
                        p.display()
                    ),
                ));
            }
            let holds = match app::check::missions_in(path) {
                Ok(f) if f.len() == 1 && f[0] == path.join("mission.plan") => {
                    "one mission (mission.plan), no sorties: upload it without --sortie".to_string()
                }
                Ok(f) => format!("sorties 1 to {}", f.len()),
                Err(e) => format!("no complete set of sorties ({:#})", e.error),
            };
            return Err(Failure::new(
                Exit::Usage,
                anyhow::anyhow!("--sortie {k}: {} holds {holds}", path.display()),
            ));
        }
        return Ok(vec![(format!("sortie {k}"), read(&p)?)]);
    }
    // Every sortie, or the one mission; a damaged directory (a sortie without its mission.plan,
    // a gap) is an error rather than a shorter fleet.
    let files = app::check::missions_in(path)?;
    let single = files.len() == 1 && files[0] == path.join("mission.plan");
    files
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let label = if single {
                p.display().to_string()
            } else {
                format!("sortie {}", i + 1)
            };
            Ok((label, read(p)?))
        })
        .collect()
}

/// Where the one rule for fewer vehicle URLs than sorties is met, for its message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// `upload DIR`: the directory holds the sorties.
    Upload,
    /// `plan --upload`, after the plan was written into `--out`.
    Planned,
    /// `plan --sorties N --upload`, before planning.
    BeforePlan,
}

/// A path or URL as one shell word (quoted when it holds anything but `[A-Za-z0-9_./:,@+=-]`).
fn shell_word(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "_./:,@+=-".contains(c));
    if plain {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// The one rule for a set of `sorties` sorties given fewer vehicle URLs than that, and no
/// `--sortie` choice, for `plan --upload` and `upload DIR` alike: nothing is sent (a vehicle
/// holding sortie 1 of N holds part of the survey, and a pilot could take it for all of it);
/// exit 2 (a usage error: these flags cannot send this set), with the commands that send it.
pub fn fewer_urls_than_sorties(
    dir: &Path,
    sorties: usize,
    urls: &[String],
    stage: Stage,
) -> Failure {
    let n = sorties;
    let m = urls.len();
    let d = shell_word(&dir.display().to_string());
    let given = if m == 1 {
        "1 vehicle URL".to_string()
    } else {
        format!("{m} vehicle URLs")
    };
    let head = match stage {
        Stage::Upload => {
            format!("{d} holds {n} sorties and --url gives {given}: nothing was uploaded")
        }
        Stage::Planned => format!(
            "the plan came out as {n} sorties and --upload gives {given}: nothing was \
             uploaded; the plan is written in {d}"
        ),
        Stage::BeforePlan => format!(
            "--sorties {n} plans {n} sorties and --upload gives {given}: refused before \
             planning, nothing was written or sent"
        ),
    };
    let all: Vec<String> = (0..n)
        .map(|i| {
            let u = urls
                .get(i)
                .map(|u| shell_word(u))
                .unwrap_or_else(|| format!("URL{}", i + 1));
            format!("--url {u}")
        })
        .collect();
    let now: Vec<String> = urls
        .iter()
        .enumerate()
        .map(|(i, u)| format!("--sortie {} --url {}", i + 1, shell_word(u)))
        .collect();
    let first = if stage == Stage::BeforePlan {
        format!("plan without --upload (or with {n} URLs), then send every sortie at once, one vehicle each")
    } else {
        "send every sortie at once, one vehicle each".to_string()
    };
    let later = match n - m {
        1 => format!("sortie {n}"),
        2 => format!("sorties {} and {n}", m + 1),
        _ => format!("sorties {} to {n}", m + 1),
    };
    let which = if m == 1 {
        "sortie 1".to_string()
    } else {
        let to = if m == 2 { "and" } else { "to" };
        format!("sorties 1 {to} {m} (the K-th --sortie to the K-th --url)")
    };
    Failure::new(
        Exit::Usage,
        anyhow::anyhow!(
            "{head} (sortie 1 of {n} alone is not the survey).\n  {first}:\n    terraplan upload {d} {}\n  or send {which} now and \
             {later} the same way (--sortie K, K = 1 to {n}) as vehicles come back:\n    \
             terraplan upload {d} {}\n  (add the link flags you gave, if any)",
            all.join(" "),
            now.join(" ")
        ),
    )
}

/// Upload mission `k` to vehicle `k` (URL `k`), all at once, each verified by read-back; one
/// line per vehicle. A failure on one link is reported for that vehicle and the others still
/// finish; the exit code is then the first failed vehicle's (6, 7, 8, ...). Fewer URLs than
/// missions (sorties of `dir`) is [`fewer_urls_than_sorties`]: nothing is sent, exit 2; URLs
/// beyond the missions are exit 2 too.
pub fn upload_fleet(
    missions: &[(String, Mission)],
    urls: &[String],
    link: &super::link::LinkArgs,
    dir: &Path,
    stage: Stage,
) -> CmdResult {
    if missions.len() > urls.len() {
        return Err(fewer_urls_than_sorties(dir, missions.len(), urls, stage));
    }
    if urls.len() > missions.len() {
        return Err(Failure::new(
            Exit::Usage,
            anyhow::anyhow!(
                "{} vehicle URLs for {} mission(s): give one URL per sortie",
                urls.len(),
                missions.len()
            ),
        ));
    }
    let opts = link.link_options()?;
    let mut jobs = Vec::new();
    for (u, (label, m)) in urls.iter().zip(missions) {
        let url = crate::link::url::LinkUrl::parse(u).map_err(|e| Failure::new(Exit::Usage, e))?;
        jobs.push(app::upload::FleetJob {
            label: format!("{label} -> {u}"),
            mission: m,
            cfg: app::upload::UploadConfig {
                url,
                link: opts.clone(),
                transfer: link.transfer_options(),
            },
        });
    }
    let results = app::upload::upload_fleet(&jobs);
    let mut out = std::io::stdout().lock();
    let mut first_fail: Option<Exit> = None;
    for (j, r) in jobs.iter().zip(&results) {
        let line = match r {
            Ok(rep) => {
                for w in &rep.warnings {
                    eprintln!("terraplan: warning: {}: {w}", j.label);
                }
                format!("{}: OK: {}", j.label, rep.summary())
            }
            Err(e) => {
                first_fail.get_or_insert(e.exit);
                format!("{}: FAILED (exit {}): {:#}", j.label, e.exit as u8, e.error)
            }
        };
        writeln!(out, "{line}").exit(Exit::Output)?;
    }
    match first_fail {
        None => Ok(Exit::Ok),
        Some(exit) => Err(Failure::new(
            exit,
            anyhow::anyhow!(
                "{} of {} uploads failed (see the lines above)",
                results.iter().filter(|r| r.is_err()).count(),
                results.len()
            ),
        )),
    }
}
