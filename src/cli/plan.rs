//! `terraplan plan`: DEM tiles + checkpoints -> the enhanced GA -> `plan.json`,
//! `convergence.csv`, then the flyable mission files (and an optional upload).
//!
//! Defaults (the README's bare `terraplan plan`): the bundled tile `dem/rmnp-dem.tif`, the
//! checkpoints `missions/rmnp-40.csv`, ceiling 3700 m AMSL, clearance 50 m, camera radius 250 m,
//! GA_5, seed 1, output `./out`.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, Context};
use clap::Args;

use crate::checkpoints::{self, Checkpoint};
use crate::dem::{LocalDem, TileSet};
use crate::error::{CmdResult, Exit, Failure, WithExit};
use crate::geodesy::LocalFrame;
use crate::mission::PlannedRoute;
use crate::plan::{self, Method, PlanResult, Problem, Sampling, Settings};
use crate::terrain::Terrain;

/// `terraplan plan`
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
    /// Options for uploading the mission after planning.
    #[command(flatten)]
    pub upload: super::link::UploadOpts,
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
        s.local_search = self.local_search;
        s.detour = !self.no_detour;
        s.aco.iterations = self.aco_iterations;
        s.with_paper(self.paper)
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

/// Run `plan`.
pub fn run(mut args: PlanArgs) -> CmdResult {
    let started = Instant::now();
    if let [d] = args.dem.as_mut_slice() {
        *d = bundled_default(d, "dem/rmnp-dem.tif");
    }
    args.checkpoints = bundled_default(&args.checkpoints, "missions/rmnp-40.csv");
    // Numbers first: a NaN or out-of-range setting is refused before any file is read.
    let mut settings = args.settings();
    settings.validate().exit(Exit::BadInput)?;
    args.flight
        .build_options()?
        .validate()
        .exit(Exit::BadInput)?;
    args.upload.validate()?;

    let tiles = TileSet::open(&args.dem)
        .with_context(|| format!("opening DEM {}", show_paths(&args.dem)))
        .exit(Exit::BadInput)?;
    let cps = checkpoints::load(&args.checkpoints)
        .with_context(|| format!("reading checkpoints {}", args.checkpoints.display()))
        .exit(Exit::BadInput)?;
    if cps.len() < 3 {
        return Err(Failure::new(
            Exit::BadInput,
            anyhow!(
                "{}: need at least 3 checkpoints, got {}",
                args.checkpoints.display(),
                cps.len()
            ),
        ));
    }
    let extent = tiles.extent();
    for (i, c) in cps.iter().enumerate() {
        if !(c.lat.is_finite() && c.lon.is_finite()) {
            return Err(Failure::new(
                Exit::BadInput,
                anyhow!(
                    "{}: checkpoint #{} {} has coordinates that are not numbers ({}, {})",
                    args.checkpoints.display(),
                    i + 1,
                    c.name,
                    c.lat,
                    c.lon
                ),
            ));
        }
        if !extent.contains(c.lat, c.lon) {
            return Err(Failure::new(
                Exit::BadInput,
                anyhow!(
                    "{}: checkpoint {} ({}, {}) is outside the DEM {} (lat {:.5}..{:.5}, lon {:.5}..{:.5})",
                    args.checkpoints.display(),
                    c.name,
                    c.lat,
                    c.lon,
                    show_paths(&args.dem),
                    extent.south,
                    extent.north,
                    extent.west,
                    extent.east
                ),
            ));
        }
    }
    // Local frame at the centre of the checkpoint area.
    let (lat0, lon0) = centre(&cps);
    let frame = LocalFrame::new(lat0, lon0);
    let dem = LocalDem::new(tiles, frame);
    let local: Vec<[f64; 2]> = cps.iter().map(|c| frame.to_local(c.lat, c.lon)).collect();
    if args.length_unit.is_none() {
        settings = settings.with_length_unit(dem.cell_size());
    }
    let problem = Problem {
        terrain: &dem,
        checkpoints: local.clone(),
        settings: settings.clone(),
    };

    let bar = std::io::stderr().is_terminal().then(|| {
        let b = indicatif::ProgressBar::new(settings.generations as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix} [{bar:30}] {pos}/{len} generations  {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        b.set_prefix(format!("planning {}", args.method));
        b
    });
    let mut observe = |r: &plan::GenerationRecord| {
        if let Some(b) = &bar {
            b.set_position(r.generation as u64);
            b.set_message(format!("best fitness {:.4e}", r.best_fitness));
        }
    };
    let result = plan::run(&problem, args.method, args.seed, &mut observe);
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let result = result.map_err(|e| {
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
        Failure::new(
            exit,
            err.context(format!(
                "planning {} with {}",
                args.checkpoints.display(),
                show_paths(&args.dem)
            )),
        )
    })?;
    let elapsed = started.elapsed().as_secs_f64();

    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating output directory {}", args.out.display()))
        .exit(Exit::Output)?;
    let json = plan_json(&args, &settings, &result, &cps, &frame, &dem, elapsed);
    let text = serde_json::to_string_pretty(&json)
        .context("encoding plan.json")
        .exit(Exit::Internal)?;
    write_atomic(&args.out.join("plan.json"), text.as_bytes()).exit(Exit::Output)?;
    let mut csv = String::from("generation,evaluations,best_fitness\n");
    for r in &result.history {
        csv.push_str(&format!(
            "{},{},{:e}\n",
            r.generation, r.evaluations, r.best_fitness
        ));
    }
    write_atomic(&args.out.join("convergence.csv"), csv.as_bytes()).exit(Exit::Output)?;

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
    // No flyable mission from a path that still collides: the plan files stay for inspection.
    let collided = result.utility.f4 > 0.5;
    let mission = if collided {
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
        let _ = super::flight::draw_map(
            &route,
            None,
            &marks,
            &args.out,
            "REFUSED: the planned path still collides".into(),
        );
        None
    } else {
        super::flight::after_plan(&route, &args.flight, &args.out)?
    };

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
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "Planned {} checkpoints with {} (seed {}): a closed path of {:.2} km at {:.0} m AMSL through {} control points ({} inserted); {} unvisited{}; {} collided path points; minimum clearance {}; utility f = {:.1} (fitness {:.4e}) after {} evaluations in {} generations, {:.2} s. Wrote {}.",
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
        args.out.join("plan.json").display()
    )
    .context("writing the summary")
    .exit(Exit::Output)?;
    drop(out);

    if collided {
        return Err(Failure::new(
            Exit::Infeasible,
            anyhow!(
                "the best path found still comes closer than {} m to the terrain at {} of its points; \
                 no mission files were written ({} marks where; try more --generations, a higher --ceiling, or another --seed)",
                settings.clearance,
                result.utility.f4,
                args.out.join("map.png").display()
            ),
        ));
    }
    if args.upload.upload.is_some() {
        let Some(mission) = mission else {
            return Err(Failure::new(
                Exit::Internal,
                anyhow!("--upload: no flyable mission was built from the plan"),
            ));
        };
        return super::link::upload_after_plan(&mission, &args.upload);
    }
    Ok(Exit::Ok)
}

fn show_paths(p: &[PathBuf]) -> String {
    p.iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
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

fn plan_json(
    args: &PlanArgs,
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
        "dem": args.dem.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        "dem_cell_m": dem.cell_size(),
        "checkpoints_file": args.checkpoints.display().to_string(),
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
        "generations": r.generations,
        "elapsed_s": elapsed,
    })
}

/// Write `bytes` to `path` through a temporary file in the same directory and a rename, so an
/// existing file is never left half-written.
fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let res = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if res.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    res.with_context(|| format!("writing {}", path.display()))
}
