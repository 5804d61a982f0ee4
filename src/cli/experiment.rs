//! `terraplan experiment`: the paper's GA_1..GA_5 convergence study (issue 3).

use std::io::IsTerminal;
use std::path::PathBuf;

use clap::Args;

use crate::app::limits;
use crate::cli::say;
use crate::error::{CmdResult, Exit, Failure};
use crate::experiment::{self, ExperimentError, Protocol};

/// `terraplan experiment`
#[derive(Debug, Args)]
pub struct ExperimentArgs {
    /// Test case: rural-1, rural-2, rural-3 (Bezier), rural-4 (San Francisco South DEM),
    /// urban-1, urban-2.
    #[arg(long)]
    pub env: String,
    /// Runs per method.
    #[arg(long, default_value_t = 30)]
    pub runs: usize,
    /// Best runs (by final fitness) averaged per generation.
    #[arg(long, default_value_t = 20)]
    pub best: usize,
    /// Comma-separated methods (ga1..ga5).
    #[arg(long, default_value = "ga1,ga2,ga3,ga4,ga5")]
    pub methods: String,
    /// Base seed; every run's seed is derived from it.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output directory (convergence.csv, summary.json, convergence.png/.svg).
    #[arg(long)]
    pub out: PathBuf,
    /// Generations per run (default: the paper's 1000).
    #[arg(long)]
    pub generations: Option<usize>,
    /// Paper mode: turn every planner improvement beyond the paper off (no tour polish, no
    /// terrain cache, no early stop).
    #[arg(long)]
    pub paper: bool,
    /// Polish every ACO-based start (GA_2..GA_4 too: unneeded inserted points dropped, then
    /// the pattern search) before the GA, as GA_5's is. The default-mode behaviour (kept for
    /// compatibility). Ignored with --paper.
    #[arg(long)]
    pub polish_all_starts: bool,
    /// Ablation: polish GA_5's start only (the behaviour before issue 15; not like for like).
    /// Ignored with --paper.
    #[arg(long)]
    pub polish_ga5_only: bool,
    /// The rural-4 DEM (default ../shared/dem/sanfranciscos.dem).
    #[arg(long)]
    pub dem: Option<PathBuf>,
    /// Calibration: multiply every horizontal length of the environment's preset geometry
    /// (domain, footprints, checkpoint spacing; rural-4: 1 unit = 100 m / SCALE) by SCALE,
    /// 0.05..20 (default: the environment's calibrated scale, docs/experiment.md).
    #[arg(long)]
    pub scale: Option<f64>,
    /// Calibration: multiply the synthetic terrain's heights (Bezier control heights, prism
    /// height limit) by RELIEF, 0.1..10 (default: the environment's calibrated relief;
    /// rural-4 accepts only 1).
    #[arg(long)]
    pub relief: Option<f64>,
    /// Shape sweep (issue 15): the Bezier degree n = m of rural-1..3, 2..40 (default: the
    /// environment's calibrated degree, docs/experiment.md); refused on rural-4 and urban.
    #[arg(long)]
    pub degree: Option<usize>,
    /// Shape sweep (issue 15): multiply the urban prisms' footprint sides by FOOTPRINT,
    /// 0.1..10 (default: the environment's calibrated footprint, docs/experiment.md); refused
    /// on rural-1..4.
    #[arg(long)]
    pub footprint: Option<f64>,
    /// Calibration (issue 15): run no GA; for each of the --runs run seeds count the collided
    /// sections of the ordered (Ant System) tour's spline in paper mode, the points GA_3..GA_5
    /// insert, and write OUT/tour.json. --methods, --best, --generations are not used.
    #[arg(long)]
    pub tour_only: bool,
}

fn exit_of(e: &ExperimentError) -> Exit {
    match e {
        ExperimentError::UnknownEnv(_)
        | ExperimentError::UnknownMethod(_)
        | ExperimentError::BadParameters(_) => Exit::Usage,
        ExperimentError::Dem { .. } => Exit::BadInput,
        ExperimentError::Checkpoints { .. }
        | ExperimentError::Problem { .. }
        | ExperimentError::Plan { .. } => Exit::Infeasible,
        ExperimentError::Output { .. } => Exit::Output,
    }
}

fn fail(e: ExperimentError) -> Failure {
    Failure::new(exit_of(&e), e)
}

/// Run `experiment`.
pub fn run(args: ExperimentArgs) -> CmdResult {
    limits::RUNS.check(args.runs as u64)?;
    if let Some(g) = args.generations {
        limits::EXPERIMENT_GENERATIONS.check(g as u64)?;
    }
    let methods = experiment::parse_methods(&args.methods).map_err(fail)?;
    let protocol = Protocol {
        methods,
        runs: args.runs,
        best: args.best,
        seed: args.seed,
        generations: args.generations,
        paper: args.paper,
        polish_all_starts: args.polish_all_starts,
        polish_ga5_only: args.polish_ga5_only,
    };
    if !args.tour_only {
        // --best and --methods are not used by --tour-only.
        protocol.validate().map_err(fail)?;
    }
    let env = experiment::environment_shaped(
        &args.env,
        args.dem.as_deref(),
        args.scale,
        args.relief,
        args.degree,
        args.footprint,
    )
    .map_err(fail)?;
    let degree = env
        .degree
        .map(|n| format!(", degree {n}"))
        .or_else(|| env.footprint.map(|f| format!(", footprint {f}")))
        .unwrap_or_default();
    if args.tour_only {
        let t = experiment::tour_sections(&env, args.seed, args.runs).map_err(fail)?;
        let json = serde_json::to_string_pretty(&t).map_err(|e| {
            fail(ExperimentError::Output {
                path: args.out.join("tour.json"),
                reason: e.to_string(),
            })
        })?;
        std::fs::create_dir_all(&args.out).map_err(|e| {
            fail(ExperimentError::Output {
                path: args.out.clone(),
                reason: e.to_string(),
            })
        })?;
        experiment::write_atomic(&args.out.join("tour.json"), json.as_bytes()).map_err(fail)?;
        say!(
            "{} (scale {}, relief {}{degree}, domain {:.1} x {:.1}): ordered tour's collided sections, mean {:.2} over {} runs (paper {}); wrote {}",
            t.env,
            t.scale,
            t.relief,
            t.domain[0],
            t.domain[1],
            t.mean_sections,
            args.runs,
            t.paper_sections,
            args.out.join("tour.json").display()
        )?;
        return Ok(Exit::Ok);
    }
    let tty = std::io::stderr().is_terminal();
    let progress = move |k: usize, n: usize| {
        if tty {
            eprint!("\r{k}/{n} runs");
            if k == n {
                eprintln!();
            }
        }
    };
    let (curves, summary) = experiment::run_experiment(&env, &protocol, &progress).map_err(fail)?;
    experiment::write_outputs(&args.out, &curves, &summary).map_err(fail)?;
    experiment::write_path_plot(&args.out.join("path.png"), &env, &curves).map_err(fail)?;
    say!(
        "{} (scale {}, relief {}{degree}, domain {:.1} x {:.1} {}): {} methods x {} runs (best {} averaged), {} generations, {:.1} s wall on {} threads",
        summary.env,
        summary.scale,
        summary.relief,
        summary.domain[0],
        summary.domain[1],
        summary.units,
        protocol.methods.len(),
        protocol.runs,
        protocol.best,
        summary.generations,
        summary.wall_seconds,
        summary.threads
    )?;
    for c in &curves {
        let name = experiment::method_name(c.method);
        say!(
            "  {name}: final fitness {:.4e}, {:.0} evaluations (GA); {:.4e}, {:.0} after local search; success {:.0}%",
            c.final_fitness(),
            c.final_evaluations(),
            c.searched_fitness(),
            c.searched_evaluations(),
            100.0 * c.success_rate()
        )?;
    }
    say!(
        "  ranking (GA): {}; after local search: {}",
        summary.ranking.join(" > "),
        summary.searched_ranking.join(" > ")
    )?;
    say!("  curves' extras: {}", summary.curve_extras)?;
    for r in &summary.ga5_reach {
        match (r.ga5_generation, r.savings, r.generation_savings) {
            (Some(g), Some(s), Some(gs)) => say!(
                "  ga5 reaches {}'s final {:.4e} at generation {g}: {:.0}% fewer generations (paper's 1 - g/G), {:.0}% fewer evaluations",
                experiment::method_name(r.rival),
                r.rival_final_fitness,
                100.0 * gs,
                100.0 * s
            )?,
            _ => say!(
                "  ga5 never reaches {}'s final {:.4e}",
                experiment::method_name(r.rival),
                r.rival_final_fitness
            )?,
        }
    }
    say!("  wrote {}", args.out.display())?;
    Ok(Exit::Ok)
}
