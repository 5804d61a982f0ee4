//! The paper's experiment protocol (issue 3; paper section 4, Tables 1-2, Figs. 9-14).
//!
//! An [`Environment`] is a terrain, 40 seeded checkpoints that respect the altitude limit, and
//! the paper's GA settings for that test case. [`run_experiment`] runs every method `runs` times
//! (run seeds derived deterministically from one seed), keeps the best `best` runs of each
//! method by final fitness, and averages their best-so-far fitness per generation.
//! [`Summary`] holds what the paper's section 4 reports: final fitness per method, the
//! evaluations GA_5 needs to reach each rival's final value and the resulting savings, plus the
//! success rate (runs whose final path visits every checkpoint with no collided segment, by the
//! continuous check of [`check_path_detail`]).
//!
//! The convergence curves, `final_fitness`, the ranking and the savings are the GA's (the
//! paper's comparison). The planner then polishes every method's best path (pattern search,
//! repairs; default mode only): the success rate, the mean terms and `searched_*` (fitness,
//! evaluations including the search, ranking) describe the plans after that step.
//!
//! # Environments and units
//! Every environment is a preset geometry scaled horizontally by [`calibrated_scale`] and,
//! for the synthetic terrains, in height by [`calibrated_relief`] (issue 15's two-target
//! calibration: the ordered tour's collided sections and GA_2 in paper mode, `docs/experiment.md`):
//! * `rural-1..3`: Bezier surfaces ([`crate::terrain::bezier`]) over `[0, 20 k]^2` units
//!   (k = 0.4, 0.4, 0.25), degree [`calibrated_degree`] (16, 28, 14: issue 15's shape sweep),
//!   Table 1 settings (pop 10, a = (10, 500, 1, 500, 100), Rc 1, Sd 1,
//!   theta_S 60 deg, AL 20).
//! * `rural-4`: the San Francisco South USGS DEM (`sanfranciscos.dem`), Table 2 settings
//!   (pop 20, a = (10, 750, 1, 1000, 100), Rc 3, Sd 1, AL 600). Heights stay in **feet**, as
//!   in the file and the paper (AL = 600 ft, Sd = 1 ft); horizontal coordinates are in units
//!   of **100 m / k** from the grid's south-west corner, see [`load_rural4`].
//! * `urban-1`, `urban-2`: 160 prisms ([`crate::terrain::urban`]) over `[0, 40 k]^2` units
//!   (k = 0.6, 0.5), footprint sides times [`calibrated_footprint`] (0.75, 1.25), Table 2 settings with AL 6 units and vibrational mutation amplitude 0.25.

mod plot;
pub mod scaled;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use rayon::prelude::*;

use crate::plan::{self, GenerationRecord, Method, PlanResult, Problem, Sampling, Settings};
use crate::terrain::bezier::{BezierSpec, BezierTerrain};
use crate::terrain::urban::{UrbanSpec, UrbanTerrain};
use crate::terrain::Terrain;

pub use plot::write_plot;

/// Errors of the experiment. Each names the input or output concerned.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ExperimentError {
    /// An unknown environment name.
    #[error("unknown environment {0:?} (expected rural-1, rural-2, rural-3, rural-4, urban-1 or urban-2)")]
    UnknownEnv(String),
    /// An unknown method name.
    #[error("unknown method {0:?} (expected ga1, ga2, ga3, ga4 or ga5)")]
    UnknownMethod(String),
    /// Inconsistent protocol parameters.
    #[error("{0}")]
    BadParameters(String),
    /// The DEM of `rural-4` could not be loaded.
    #[error("{path}: {reason}")]
    Dem {
        /// The DEM file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// No checkpoint set respecting the altitude limit could be drawn.
    #[error("environment {env}: could not place {wanted} checkpoints below the altitude limit (placed {placed})")]
    Checkpoints {
        /// Environment name.
        env: String,
        /// Checkpoints wanted.
        wanted: usize,
        /// Checkpoints placed.
        placed: usize,
    },
    /// The planner refused the environment's problem (before any run).
    #[error("environment {env}: {source}")]
    Problem {
        /// Environment name.
        env: String,
        /// The planner's error (boxed: it is large and rare).
        source: Box<plan::PlanError>,
    },
    /// The planner refused a run.
    #[error("environment {env}, method {method}, run {run} (seed {seed}): {source}")]
    Plan {
        /// Environment name.
        env: String,
        /// Method name.
        method: String,
        /// Run index.
        run: usize,
        /// Seed of the run.
        seed: u64,
        /// The planner's error (boxed: it is large and rare).
        source: Box<plan::PlanError>,
    },
    /// Writing an output failed.
    #[error("{path}: {reason}")]
    Output {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
}

/// All environment names, in paper order.
pub const ENV_NAMES: [&str; 6] = [
    "rural-1", "rural-2", "rural-3", "rural-4", "urban-1", "urban-2",
];

/// Number of checkpoints in every test case (paper section 2.2).
pub const CHECKPOINTS: usize = 40;

/// The paper's Table 1 settings (rural-1..3), from [`Settings::table1`]. In default mode the
/// study plans with the planner's conservative f4 (every path piece judged against the
/// highest ground along it, as `terraplan plan` does), the same rule its success check
/// ([`check_path_detail`]) applies, so a run the planner calls collision-free is judged so
/// (issue 15). Paper mode (`--paper`, [`Settings::with_paper`]) turns every improvement off
/// and counts eq. 22's collided points, as the paper does.
pub fn table1_settings() -> Settings {
    Settings::table1().with_conservative(true)
}

/// The paper's Table 2 settings (rural-4; urban with `ceiling` 6), from [`Settings::table2`],
/// with the conservative f4 in default mode as in [`table1_settings`].
pub fn table2_settings() -> Settings {
    Settings::table2().with_conservative(true)
}

/// One test case: terrain, checkpoints, settings.
pub struct Environment {
    /// Name (`rural-1`, ...).
    pub name: String,
    /// The ground.
    pub terrain: Arc<dyn Terrain>,
    /// The 40 checkpoints (terrain units), seeded per environment, independent of `--seed`.
    pub checkpoints: Vec<[f64; 2]>,
    /// GA and utility settings of the test case.
    pub settings: Settings,
    /// Vibrational mutation amplitude beta of the test case (0.5, urban 0.25; also in
    /// `settings.mutation_amplitude`).
    pub mutation_amplitude: f64,
    /// Control-point dimension the paper reports for GA_5 on this case (for reference).
    pub paper_dimension: usize,
    /// Horizontal scale applied to the preset geometry (terrain extent, footprints,
    /// checkpoint spacing; rural-4: `1 unit = 100 m / scale`), [`calibrated_scale`] unless
    /// overridden (`--scale`, the calibration sweep of issue 15.1).
    pub scale: f64,
    /// Multiplier of the synthetic terrain's heights (Bezier control heights `z_max`, prism
    /// height limit `h`; 1 for rural-4, whose heights are the DEM's), [`calibrated_relief`]
    /// unless overridden (`--relief`).
    pub relief: f64,
    /// Degree `n = m` of the Bezier surface (rural-1..3; [`calibrated_degree`] unless
    /// overridden by `--degree`, the shape sweep of issue 15); `None` on rural-4 and urban.
    pub degree: Option<usize>,
    /// Multiplier of the urban prisms' footprint sides (urban-1, urban-2;
    /// [`calibrated_footprint`] unless overridden by `--footprint`); `None` elsewhere.
    pub footprint: Option<f64>,
}

impl std::fmt::Debug for Environment {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Environment")
            .field("name", &self.name)
            .field("bounds", &self.terrain.bounds())
            .field("checkpoints", &self.checkpoints.len())
            .field("settings", &self.settings)
            .finish()
    }
}

/// Parse a method name (`ga1`..`ga5`, case-insensitive, `GA_5` accepted; [`Method`]'s
/// `FromStr`).
pub fn parse_method(s: &str) -> Result<Method, ExperimentError> {
    s.parse()
        .map_err(|_| ExperimentError::UnknownMethod(s.to_string()))
}

/// The lowercase name of a method (`ga1`..`ga5`; [`Method::name`]).
pub fn method_name(m: Method) -> &'static str {
    m.name()
}

/// Parse a comma-separated method list; duplicates are refused.
pub fn parse_methods(s: &str) -> Result<Vec<Method>, ExperimentError> {
    let mut out = Vec::new();
    for part in s.split(',').filter(|p| !p.trim().is_empty()) {
        let m = parse_method(part)?;
        if out.contains(&m) {
            return Err(ExperimentError::BadParameters(format!(
                "method {} listed twice in {s:?}",
                method_name(m)
            )));
        }
        out.push(m);
    }
    if out.is_empty() {
        return Err(ExperimentError::BadParameters(format!(
            "no method in {s:?}"
        )));
    }
    Ok(out)
}

/// Stable 64-bit seed from a name (FNV-1a), for per-environment checkpoint seeds.
pub fn name_seed(name: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Draw `n` checkpoints uniformly over the terrain (a margin of 5% from the edges), each with
/// the whole square of half-side `keep_out` around it at least `settings.clearance` below the
/// ceiling, at least `min_sep` apart, and all in one connected region of free space (so that a
/// collision-free closed path through them exists, as in the paper's cases). Candidates are
/// drawn in a seeded sequence (`seed`); the first `n` that lie in the free region holding most
/// candidates are kept.
pub fn generate_checkpoints(
    env: &str,
    terrain: &dyn Terrain,
    settings: &Settings,
    n: usize,
    keep_out: f64,
    min_sep: f64,
    seed: u64,
) -> Result<Vec<[f64; 2]>, ExperimentError> {
    let b = terrain.bounds();
    let mx = 0.05 * b.width();
    let my = 0.05 * b.height();
    let limit = settings.ceiling - settings.clearance;
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut out: Vec<[f64; 2]> = Vec::with_capacity(n);
    let mut attempts = 0usize;
    // A pool larger than n, so that candidates cut off from the main free region can be left out.
    let pool = 5 * n;
    while out.len() < pool && attempts < 200_000 {
        attempts += 1;
        let x = b.x_min + mx + rng.random::<f64>() * (b.width() - 2.0 * mx);
        let y = b.y_min + my + rng.random::<f64>() * (b.height() - 2.0 * my);
        if out.iter().any(|p| (p[0] - x).hypot(p[1] - y) < min_sep) {
            continue;
        }
        // Highest ground in the keep-out square: the two diagonals and the four sides.
        let c = [
            [x - keep_out, y - keep_out],
            [x + keep_out, y - keep_out],
            [x + keep_out, y + keep_out],
            [x - keep_out, y + keep_out],
        ];
        let mut top = f64::NEG_INFINITY;
        let mut ok = true;
        for (p, q) in [
            (c[0], c[1]),
            (c[1], c[2]),
            (c[2], c[3]),
            (c[3], c[0]),
            (c[0], c[2]),
            (c[1], c[3]),
        ] {
            match terrain.max_height_on_segment(p, q) {
                Some(h) => top = top.max(h),
                None => ok = false,
            }
        }
        if ok && top < limit {
            out.push([x, y]);
        }
    }
    // Keep the candidates of the free region (the planner's reachability grid: half a terrain
    // cell) that holds most of them, in draw order.
    let grid =
        crate::plan::reach::SafetyGrid::new(terrain, b, &out, 0.5 * terrain.cell_size(), 4_000_000);
    let labels = grid.components(limit);
    let mut counts: std::collections::BTreeMap<u32, usize> = Default::default();
    for l in labels.iter().flatten() {
        *counts.entry(*l).or_default() += 1;
    }
    let main = counts
        .iter()
        .max_by_key(|(l, c)| (**c, std::cmp::Reverse(**l)))
        .map(|(l, _)| *l);
    let out: Vec<[f64; 2]> = out
        .iter()
        .zip(&labels)
        .filter(|(_, l)| l.is_some() && **l == main)
        .map(|(p, _)| *p)
        .take(n)
        .collect();
    if out.len() < n {
        return Err(ExperimentError::Checkpoints {
            env: env.to_string(),
            wanted: n,
            placed: out.len(),
        });
    }
    Ok(out)
}

/// Metres of the San Francisco South grid per horizontal `rural-4` unit at scale 1 (the
/// calibrated unit is this divided by [`calibrated_scale`]`("rural-4")`).
pub const RURAL4_METRES_PER_UNIT: f64 = 100.0;

/// The calibrated horizontal scale of each environment (issue 15, `docs/experiment.md`).
///
/// Every environment is its preset geometry (Bezier surface over `[0, 20]^2`, 160 prisms over
/// `[0, 40]^2`, the DEM at 100 m per unit, and the checkpoint draw) with every horizontal
/// length multiplied by this factor; heights, Rc, Sd, AL, the path sampling step and the GA
/// settings stay the paper's. Chosen with [`calibrated_relief`] by the two-target calibration
/// (`bench/experiment/calibrate_dim.py`, `calibration-dim.tsv`): the ordered tour's collided
/// sections ([`tour_sections`]) nearest the paper's GA_3/4/5 dimension minus 40, subject to
/// GA_2 alone (paper mode, 6 runs / best 4) within 2x of the paper's GA_2 value. GA_5 is
/// never run in the sweep. rural-4 keeps the earlier GA_2-only calibration (it already had the
/// grid's largest count).
pub fn calibrated_scale(name: &str) -> f64 {
    match name {
        "rural-1" => 0.4,
        "rural-2" => 0.4,
        "rural-3" => 0.25,
        "rural-4" => RURAL4_SCALE,
        "urban-1" => 0.6,
        "urban-2" => 0.5,
        _ => 1.0,
    }
}

/// The calibrated `rural-4` scale: 1 unit = 100 m / this.
const RURAL4_SCALE: f64 = 0.3;

/// The calibrated height multiplier of each synthetic environment (issue 15.1, chosen with
/// [`calibrated_scale`] by the same sweep; rural-1..3 re-chosen with [`calibrated_degree`]
/// and urban-1 with [`calibrated_footprint`] by the shape sweep): the preset's control heights (rural-1..3) or
/// prism height limit (urban) times this. rural-4 keeps the DEM's heights (1).
pub fn calibrated_relief(name: &str) -> f64 {
    match name {
        "rural-1" => 0.92,
        "rural-2" => 0.98,
        "rural-3" => 0.96,
        "urban-1" => 1.875,
        "urban-2" => 0.64,
        _ => 1.0,
    }
}

/// The Bezier degree `n = m` of each rural environment (rural-1..3; `None` elsewhere): the
/// invented shape parameter of issue 15's shape sweep (`bench/experiment/calibrate_shape.py`,
/// `calibration-shape.tsv`, `docs/experiment.md`; the paper says only "randomly generated"
/// Bezier surfaces, eq. 3). Chosen with [`calibrated_relief`] by the sweep's rule: rural-1
/// 16 (preset 10), rural-3 14 (preset 10) in pass 1, rural-2 28 (preset 8) in pass 2. The
/// presets stay reproducible with `--degree 10 --relief 0.97` (rural-1), `--degree 8
/// --relief 1.03` (rural-2) and `--degree 10 --relief 0.93` (rural-3).
pub fn calibrated_degree(name: &str) -> Option<usize> {
    match name {
        "rural-1" => Some(16),
        "rural-2" => Some(28),
        "rural-3" => Some(14),
        _ => None,
    }
}

/// The multiplier of the urban prisms' footprint sides (urban-1, urban-2; `None` elsewhere):
/// the sides are `rand[w_min f, w_max f]` (the preset's `[1, 3]` / `[1.2, 3.2]`, scaled by
/// `k`). The paper does not give the footprint (eq. 4 gives centres and heights only), so it
/// is an invented shape parameter, chosen with [`calibrated_relief`] by pass 2 of issue 15's
/// shape sweep (`docs/experiment.md`): urban-1 0.75, urban-2 1.25. The presets stay
/// reproducible with `--footprint 1` (and `--relief 1.5` on urban-1).
pub fn calibrated_footprint(name: &str) -> Option<f64> {
    match name {
        "urban-1" => Some(0.75),
        "urban-2" => Some(1.25),
        _ => None,
    }
}

/// The smallest and largest `--footprint` accepted.
pub const FOOTPRINT_RANGE: (f64, f64) = (0.1, 10.0);

/// The smallest and largest `--degree` accepted.
pub const DEGREE_RANGE: (usize, usize) = (2, 40);

/// The smallest and largest `--scale` accepted.
pub const SCALE_RANGE: (f64, f64) = (0.05, 20.0);

/// The smallest and largest `--relief` accepted.
pub const RELIEF_RANGE: (f64, f64) = (0.1, 10.0);

/// Load the `rural-4` terrain: the San Francisco South USGS DEM on its native UTM grid
/// ([`crate::dem::GridTerrain`]), heights kept in **feet** (the file's unit, as in the paper),
/// horizontal coordinates in units of `metres_per_unit` metres from the grid's south-west
/// corner (at [`RURAL4_METRES_PER_UNIT`], Rc = 3 units = 300 m and the ~11 x 14 km quad is
/// ~110 x 140 units).
pub fn load_rural4(path: &Path) -> Result<Arc<dyn Terrain>, ExperimentError> {
    load_rural4_scaled(path, RURAL4_METRES_PER_UNIT)
}

/// [`load_rural4`] at `metres_per_unit` metres per horizontal unit (the experiment's
/// `rural-4` uses `RURAL4_METRES_PER_UNIT / k`, k its [`calibrated_scale`]).
pub fn load_rural4_scaled(
    path: &Path,
    metres_per_unit: f64,
) -> Result<Arc<dyn Terrain>, ExperimentError> {
    let grid =
        crate::dem::GridTerrain::open(path, crate::dem::HeightUnit::Native).map_err(|e| {
            ExperimentError::Dem {
                path: path.to_path_buf(),
                reason: e.to_string(),
            }
        })?;
    if grid.height_unit() != "ft" {
        return Err(ExperimentError::Dem {
            path: path.to_path_buf(),
            reason: format!(
                "rural-4 expects the San Francisco South DEM with heights in feet, got {:?}",
                grid.height_unit()
            ),
        });
    }
    Ok(Arc::new(scaled::ScaledTerrain::new(
        grid,
        metres_per_unit,
        "units",
    )))
}

/// The default location of the rural-4 DEM: `../shared/dem/sanfranciscos.dem`.
pub fn default_rural4_dem() -> PathBuf {
    PathBuf::from("../shared/dem/sanfranciscos.dem")
}

/// GA_1's control-point count on a test case: the best of the paper's 40/42/44/46 sweep,
/// the one drawn in its Figs. 9-11(b) (rural-1 and rural-2: 44, rural-3: 40). The paper runs
/// no GA_1 on rural-4 and the urban cases; there it keeps the checkpoint count (40).
pub fn paper_ga1_dimension(name: &str) -> usize {
    match name {
        "rural-1" | "rural-2" => 44,
        _ => CHECKPOINTS,
    }
}

/// Build the environment `name` (`dem` is used by `rural-4` only) at its
/// [`calibrated_scale`].
pub fn environment(name: &str, dem: Option<&Path>) -> Result<Environment, ExperimentError> {
    environment_scaled(name, dem, None, None)
}

/// Build the environment `name` with every horizontal length of its preset geometry
/// multiplied by `scale` (`None`: [`calibrated_scale`]) and its synthetic heights by
/// `relief` (`None`: [`calibrated_relief`]). Out-of-range values ([`SCALE_RANGE`],
/// [`RELIEF_RANGE`]) and a relief other than 1 on rural-4 are refused.
pub fn environment_scaled(
    name: &str,
    dem: Option<&Path>,
    scale: Option<f64>,
    relief: Option<f64>,
) -> Result<Environment, ExperimentError> {
    environment_shaped(name, dem, scale, relief, None, None)
}

/// [`environment_scaled`] with the Bezier degree `n = m` of rural-1..3 set to `degree`
/// (`None`: [`calibrated_degree`]; the same control-height law `rand[0, z_max]` and seed, so
/// a different degree is a different draw: more, smaller hills as it grows). A degree
/// outside [`DEGREE_RANGE`], or any degree on rural-4 and urban, is refused. `footprint`
/// multiplies the urban prisms' footprint sides (`None`: [`calibrated_footprint`]); outside
/// [`FOOTPRINT_RANGE`] or on a non-urban case it is refused.
pub fn environment_shaped(
    name: &str,
    dem: Option<&Path>,
    scale: Option<f64>,
    relief: Option<f64>,
    degree: Option<usize>,
    footprint: Option<f64>,
) -> Result<Environment, ExperimentError> {
    if let Some(f) = footprint {
        if calibrated_footprint(name).is_none() {
            return Err(ExperimentError::BadParameters(format!(
                "--footprint applies to the urban terrains urban-1, urban-2 only (got {f} on {name})"
            )));
        }
        if !(f.is_finite() && f >= FOOTPRINT_RANGE.0 && f <= FOOTPRINT_RANGE.1) {
            return Err(ExperimentError::BadParameters(format!(
                "--footprint must be between {} and {}, got {f}",
                FOOTPRINT_RANGE.0, FOOTPRINT_RANGE.1
            )));
        }
    }
    let footprint = footprint.or_else(|| calibrated_footprint(name));
    if let Some(n) = degree {
        if calibrated_degree(name).is_none() {
            return Err(ExperimentError::BadParameters(format!(
                "--degree applies to the Bezier terrains rural-1..3 only (got {n} on {name})"
            )));
        }
        if !(DEGREE_RANGE.0..=DEGREE_RANGE.1).contains(&n) {
            return Err(ExperimentError::BadParameters(format!(
                "--degree must be between {} and {}, got {n}",
                DEGREE_RANGE.0, DEGREE_RANGE.1
            )));
        }
    }
    let degree = degree.or_else(|| calibrated_degree(name));
    let k = scale.unwrap_or_else(|| calibrated_scale(name));
    if !(k.is_finite() && k >= SCALE_RANGE.0 && k <= SCALE_RANGE.1) {
        return Err(ExperimentError::BadParameters(format!(
            "--scale must be between {} and {}, got {k}",
            SCALE_RANGE.0, SCALE_RANGE.1
        )));
    }
    let z = relief.unwrap_or_else(|| calibrated_relief(name));
    if !(z.is_finite() && z >= RELIEF_RANGE.0 && z <= RELIEF_RANGE.1) {
        return Err(ExperimentError::BadParameters(format!(
            "--relief must be between {} and {}, got {z}",
            RELIEF_RANGE.0, RELIEF_RANGE.1
        )));
    }
    if name == "rural-4" && (z - 1.0).abs() > 1e-12 {
        return Err(ExperimentError::BadParameters(format!(
            "--relief applies to the synthetic terrains only; rural-4 keeps the DEM's heights (got {z})"
        )));
    }
    let seed = name_seed(name);
    let (terrain, settings, amp, dim, keep_out, min_sep): (
        Arc<dyn Terrain>,
        Settings,
        f64,
        usize,
        f64,
        f64,
    ) = match name {
        "rural-1" | "rural-2" | "rural-3" => {
            let t = crate::terrain::bezier::preset(name)
                .map(|s| {
                    let n = degree.unwrap_or(s.degree_u);
                    BezierTerrain::new(BezierSpec {
                        z_max: s.z_max * z,
                        degree_u: n,
                        degree_v: n,
                        ..s.scaled(k)
                    })
                })
                .ok_or_else(|| ExperimentError::UnknownEnv(name.into()))?;
            let dim = match name {
                "rural-1" => 44,
                "rural-2" => 47,
                _ => 45,
            };
            // ~900 samples on a 90-unit path; the final path is still checked at half a cell.
            let s = table1_settings()
                .with_sampling(Sampling::Spacing(0.1))
                .with_ga1_dimension(Some(paper_ga1_dimension(name)));
            (Arc::new(t), s, 0.5, dim, 0.1 * k, 1.0 * k)
        }
        "rural-4" => {
            let path = dem
                .map(Path::to_path_buf)
                .unwrap_or_else(default_rural4_dem);
            // Half a unit = 50 m (the grid is 30 m): ~1200 samples on a ~600-unit path.
            let s = table2_settings().with_sampling(Sampling::Spacing(0.5));
            let unit = RURAL4_METRES_PER_UNIT / k;
            (
                load_rural4_scaled(&path, unit)?,
                s,
                0.5,
                46,
                0.3 * k,
                3.0 * k,
            )
        }
        "urban-1" | "urban-2" => {
            let t = crate::terrain::urban::preset(name)
                .map(|s| {
                    let f = footprint.unwrap_or(1.0);
                    let s = s.scaled(k);
                    UrbanTerrain::new(UrbanSpec {
                        max_height: s.max_height * z,
                        min_width: s.min_width * f,
                        max_width: s.max_width * f,
                        ..s
                    })
                })
                .ok_or_else(|| ExperimentError::UnknownEnv(name.into()))?;
            let s = table2_settings()
                .with_ceiling(6.0)
                .with_mutation_amplitude(0.25)
                .with_sampling(Sampling::Spacing(0.25));
            let dim = if name == "urban-1" { 53 } else { 47 };
            (Arc::new(t), s, 0.25, dim, 0.75 * k, 3.0 * k)
        }
        _ => return Err(ExperimentError::UnknownEnv(name.to_string())),
    };
    let checkpoints = generate_checkpoints(
        name,
        terrain.as_ref(),
        &settings,
        CHECKPOINTS,
        keep_out,
        min_sep,
        seed,
    )?;
    Ok(Environment {
        name: name.to_string(),
        terrain,
        checkpoints,
        settings,
        mutation_amplitude: amp,
        paper_dimension: dim,
        scale: k,
        relief: z,
        degree,
        footprint,
    })
}

/// The protocol parameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Protocol {
    /// Methods to compare.
    pub methods: Vec<Method>,
    /// Runs per method.
    pub runs: usize,
    /// Best runs averaged.
    pub best: usize,
    /// Base seed; run seeds are derived from it.
    pub seed: u64,
    /// Generations override (`None`: the environment's 1000).
    pub generations: Option<usize>,
    /// Paper mode: every planner improvement beyond the paper off.
    pub paper: bool,
    /// Default mode: polish every ACO-based start before the GA, not only GA_5's
    /// ([`Settings::polish_every_start`]). This is the experiment's default-mode behaviour
    /// now (like for like, issue 15.3); the field is kept so older summaries still parse.
    #[serde(default)]
    pub polish_all_starts: bool,
    /// Ablation (default mode): polish GA_5's start only, as before issue 15 (GA_2..GA_4
    /// start unpolished, so their curves are not like for like with GA_5's).
    #[serde(default)]
    pub polish_ga5_only: bool,
}

impl Protocol {
    /// Whether every ACO-based start gets the pre-GA polish (default mode unless
    /// [`Protocol::polish_ga5_only`]; never in paper mode).
    pub fn polish_every_start(&self) -> bool {
        !self.paper && !self.polish_ga5_only
    }

    /// What the convergence curves contain besides the GA, per method (summary.json's
    /// `curve_extras` and the printed table).
    pub fn curve_extras(&self) -> String {
        if self.paper {
            "none: paper mode, every curve is the GA alone from its initial population".into()
        } else if self.polish_ga5_only {
            "unequal (ablation --polish-ga5-only): only GA_5's start is repaired (detour) and \
             polished before the GA, inside its curve; GA_2..GA_4 start unpolished; every \
             method's post-GA search is outside the curves"
                .into()
        } else {
            "same extras at the same place for every ACO-based method: GA_2..GA_5's starts get \
             the detour repair of their collided sections, are pruned and polished (pattern \
             search) before the GA, inside the curves; GA_1 (no ACO start) none; every \
             method's post-GA search is outside the curves"
                .into()
        }
    }
}

impl Protocol {
    /// Check the parameters.
    pub fn validate(&self) -> Result<(), ExperimentError> {
        if self.runs == 0 {
            return Err(ExperimentError::BadParameters(
                "--runs must be at least 1".into(),
            ));
        }
        if self.best == 0 || self.best > self.runs {
            return Err(ExperimentError::BadParameters(format!(
                "--best must be between 1 and --runs ({}), got {}",
                self.runs, self.best
            )));
        }
        if self.generations == Some(0) {
            return Err(ExperimentError::BadParameters(
                "--generations must be at least 1".into(),
            ));
        }
        if self.methods.is_empty() {
            return Err(ExperimentError::BadParameters("no method given".into()));
        }
        if self.polish_all_starts && self.polish_ga5_only {
            return Err(ExperimentError::BadParameters(
                "--polish-all-starts and --polish-ga5-only contradict each other".into(),
            ));
        }
        Ok(())
    }
}

/// The seed of run `run` under base seed `seed` (same for every method: common random numbers).
pub fn run_seed(seed: u64, run: usize) -> u64 {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut s = 0;
    for _ in 0..=run {
        s = rng.random::<u64>();
    }
    s
}

/// Outcome of one run, reduced to what the protocol needs.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct RunOutcome {
    /// Run index.
    pub run: usize,
    /// Seed.
    pub seed: u64,
    /// Final fitness (1/f) of the returned plan, after the local search and repairs.
    pub final_fitness: f64,
    /// Evaluations used, local search and repairs included.
    pub evaluations: u64,
    /// Independent check: every checkpoint within Rc of the path polyline.
    pub visits_all: bool,
    /// Independent check: every segment of the path polyline at least Sd below AL along its
    /// whole length (the continuous check of [`check_path_detail`], in paper mode too).
    pub no_collided_point: bool,
    /// Checkpoints the path misses ([`PathCheck::missed_checkpoints`]).
    #[serde(default)]
    pub missed_checkpoints: usize,
    /// Path segments that collide ([`PathCheck::collided_segments`]).
    #[serde(default)]
    pub collided_segments: usize,
    /// Control points of the final path.
    pub dimension: usize,
    /// Final utility terms (the planner's own report).
    pub utility: plan::Utility,
    /// Convergence history.
    pub history: Vec<GenerationRecord>,
    /// The returned path (closed, terrain units; for `path.png`, not serialised).
    #[serde(skip)]
    pub path: Vec<[f64; 2]>,
}

/// Averaged results of one method.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct MethodCurve {
    /// The method.
    pub method: Method,
    /// Per generation: (generation, mean evaluations, mean best fitness) over the best runs.
    pub points: Vec<(usize, f64, f64)>,
    /// All runs (in run order).
    pub runs: Vec<RunOutcome>,
    /// Indices (into `runs`) of the best runs that were averaged.
    pub best_runs: Vec<usize>,
}

impl MethodCurve {
    /// Mean of `f` over the best runs.
    fn best_runs_mean(&self, f: impl Fn(&RunOutcome) -> f64) -> f64 {
        let k = self.best_runs.len().max(1) as f64;
        self.best_runs
            .iter()
            .map(|&i| f(&self.runs[i]))
            .sum::<f64>()
            / k
    }
    /// Mean fitness of the best runs after the local search and repairs.
    pub fn searched_fitness(&self) -> f64 {
        self.best_runs_mean(|r| r.final_fitness)
    }
    /// Mean evaluations of the best runs, local search and repairs included.
    pub fn searched_evaluations(&self) -> f64 {
        self.best_runs_mean(|r| r.evaluations as f64)
    }
    /// Mean best fitness of the best runs at the GA's last generation.
    pub fn final_fitness(&self) -> f64 {
        self.points.last().map(|p| p.2).unwrap_or(f64::NAN)
    }
    /// Mean evaluations at the last generation.
    pub fn final_evaluations(&self) -> f64 {
        self.points.last().map(|p| p.1).unwrap_or(f64::NAN)
    }
    /// Fraction of all runs whose final path visits every checkpoint with no collided segment.
    pub fn success_rate(&self) -> f64 {
        let ok = self
            .runs
            .iter()
            .filter(|r| r.visits_all && r.no_collided_point)
            .count();
        ok as f64 / self.runs.len().max(1) as f64
    }
    /// Why runs fail: see [`Failures`].
    pub fn failures(&self) -> Failures {
        let count = |f: &dyn Fn(&RunOutcome) -> bool| self.runs.iter().filter(|r| f(r)).count();
        Failures {
            runs: self.runs.len(),
            succeeded: count(&|r| r.visits_all && r.no_collided_point),
            missed_only: count(&|r| !r.visits_all && r.no_collided_point),
            collided_only: count(&|r| r.visits_all && !r.no_collided_point),
            both: count(&|r| !r.visits_all && !r.no_collided_point),
            best_runs_succeeded: self
                .best_runs
                .iter()
                .filter(|&&i| self.runs[i].visits_all && self.runs[i].no_collided_point)
                .count(),
            best_runs: self.best_runs.len(),
        }
    }
    /// First point of the averaged curve whose fitness reaches `target` (>=).
    pub fn first_reaching(&self, target: f64) -> Option<(usize, f64, f64)> {
        self.points.iter().copied().find(|p| p.2 >= target)
    }
}

/// Which condition the runs of one method fail (the success analysis, issue 15): a run
/// succeeds when its path visits every checkpoint and no segment collides.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Failures {
    /// Runs.
    pub runs: usize,
    /// Runs that succeed.
    pub succeeded: usize,
    /// Runs that miss a checkpoint but collide nowhere.
    pub missed_only: usize,
    /// Runs that visit every checkpoint but collide.
    pub collided_only: usize,
    /// Runs that miss a checkpoint and collide.
    pub both: usize,
    /// The best runs (the averaged ones).
    pub best_runs: usize,
    /// Of those, the ones that succeed.
    pub best_runs_succeeded: usize,
}

/// How fast GA_5 reaches a rival's final value (paper section 4).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Reach {
    /// The rival method.
    pub rival: Method,
    /// The rival's final mean fitness.
    pub rival_final_fitness: f64,
    /// The rival's evaluations at its final generation.
    pub rival_evaluations: f64,
    /// First generation where GA_5's mean curve reaches it (`None`: never).
    pub ga5_generation: Option<usize>,
    /// GA_5's mean evaluations at that generation.
    pub ga5_evaluations: Option<f64>,
    /// `1 - ga5_evaluations / rival_evaluations` (evaluation-based: every evaluation counted,
    /// pre-GA repairs included); `None` when GA_5 never reaches the rival's value.
    pub savings: Option<f64>,
    /// The paper's measure: `1 - g / G`, `g` = [`Reach::ga5_generation`], `G` the rival's last
    /// generation (the paper's "GA_2 reaches 1.1e-3 at the 1000th iteration, GA_5 gets the same
    /// value at the 140th: 86% decrease"); `None` when GA_5 never reaches it.
    #[serde(default)]
    pub generation_savings: Option<f64>,
    /// Relative increase of GA_5's final fitness over the rival's.
    pub fitness_increase: f64,
}

/// The experiment's result.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Summary {
    /// Environment.
    pub env: String,
    /// Protocol.
    pub protocol: Protocol,
    /// Generations run.
    pub generations: usize,
    /// Settings used.
    pub settings: Settings,
    /// Vibrational mutation amplitude of the environment.
    pub mutation_amplitude: f64,
    /// Terrain units.
    pub units: String,
    /// Horizontal scale of the environment's preset geometry ([`Environment::scale`]).
    #[serde(default = "one")]
    pub scale: f64,
    /// Height multiplier of the environment's synthetic terrain ([`Environment::relief`]).
    #[serde(default = "one")]
    pub relief: f64,
    /// Bezier degree `n = m` of rural-1..3 ([`Environment::degree`]); absent elsewhere.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub degree: Option<usize>,
    /// Urban footprint multiplier ([`Environment::footprint`]); absent elsewhere.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub footprint: Option<f64>,
    /// Width and height of the environment's domain, terrain units.
    #[serde(default)]
    pub domain: [f64; 2],
    /// The environment's 40 checkpoints (terrain units, exact: serde writes f64 round-trip).
    #[serde(default)]
    pub checkpoints: Vec<[f64; 2]>,
    /// Mean fitness of the best runs at the GA's last generation (the end of the convergence
    /// curve, the paper's measure), per method name.
    pub final_fitness: std::collections::BTreeMap<String, f64>,
    /// Mean evaluations at the GA's last generation, per method name.
    pub final_evaluations: std::collections::BTreeMap<String, f64>,
    /// Mean fitness of the best runs after the planner's post-GA local search and repairs
    /// (the plan a user gets; equal to `final_fitness` in paper mode), per method name.
    pub searched_fitness: std::collections::BTreeMap<String, f64>,
    /// Mean evaluations of the best runs including the local search and repairs.
    pub searched_evaluations: std::collections::BTreeMap<String, f64>,
    /// Methods by `searched_fitness`, best first.
    pub searched_ranking: Vec<String>,
    /// Success rate over all runs, per method name.
    pub success_rate: std::collections::BTreeMap<String, f64>,
    /// Why runs fail, per method name ([`Failures`]).
    #[serde(default)]
    pub failures: std::collections::BTreeMap<String, Failures>,
    /// Mean control-point dimension of the final paths, per method name.
    pub mean_dimension: std::collections::BTreeMap<String, f64>,
    /// Mean final utility terms `[f, f1, f2, f3, f4, f5]` of the best runs, per method name.
    pub mean_terms: std::collections::BTreeMap<String, [f64; 6]>,
    /// GA_5 against each other method (empty when GA_5 is not run).
    pub ga5_reach: Vec<Reach>,
    /// Methods by final fitness, best first.
    pub ranking: Vec<String>,
    /// What the curves hold besides the GA ([`Protocol::curve_extras`]).
    #[serde(default)]
    pub curve_extras: String,
    /// True when the ranking is GA_5 > GA_4 > GA_3 > GA_2 > GA_1 restricted to the methods run.
    pub ranking_matches_paper: bool,
    /// Wall time of all runs, seconds.
    pub wall_seconds: f64,
    /// Rayon threads used.
    pub threads: usize,
    /// The processor the wall time was measured on (`/proc/cpuinfo`'s model name and
    /// bogomips; empty where that is not available), so that wall times can be compared.
    #[serde(default)]
    pub cpu: String,
}

fn one() -> f64 {
    1.0
}

/// The processor's model name and bogomips from `/proc/cpuinfo` (Linux), e.g.
/// `Intel(R) Xeon(R) Processor, 5199.99 bogomips`; empty elsewhere.
pub fn cpu_description() -> String {
    let Ok(info) = std::fs::read_to_string("/proc/cpuinfo") else {
        return String::new();
    };
    let field = |name: &str| {
        info.lines()
            .find(|l| {
                l.split(':')
                    .next()
                    .is_some_and(|k| k.trim().eq_ignore_ascii_case(name))
            })
            .and_then(|l| l.split_once(':'))
            .map(|(_, v)| v.trim().to_string())
    };
    match (field("model name"), field("bogomips")) {
        (Some(m), Some(b)) => format!("{m}, {b} bogomips"),
        (Some(m), None) => m,
        (None, Some(b)) => format!("{b} bogomips"),
        (None, None) => String::new(),
    }
}

/// Independent feasibility check of a final path (closed polyline of `path`):
/// `(every checkpoint within Rc, every segment at least Sd below AL along its whole length)`;
/// see [`check_path_detail`].
pub fn check_path(
    terrain: &dyn Terrain,
    checkpoints: &[[f64; 2]],
    settings: &Settings,
    path: &[[f64; 2]],
) -> (bool, bool) {
    if path.is_empty() {
        return (false, false);
    }
    let c = check_path_detail(terrain, checkpoints, settings, path);
    (c.missed_checkpoints == 0, c.collided_segments == 0)
}

/// What [`check_path_detail`] finds wrong with a final path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct PathCheck {
    /// Checkpoints farther than Rc from every segment of the closed polyline.
    pub missed_checkpoints: usize,
    /// Segments of the closed polyline along which the ground comes within Sd of AL anywhere
    /// (the continuous check, [`Terrain::max_height_on_segment`]: for the urban prisms exact,
    /// for a DEM or a Bezier grid the highest post of every cell crossed), or which leave the
    /// terrain or cross a void.
    pub collided_segments: usize,
}

/// Independent feasibility check of a final path, counted: the checkpoints it misses and the
/// segments that collide. It judges the *segments* of the polyline (continuously), in paper
/// mode too, where the planner's own `f4` counts eq. 22's points: a run succeeds only when
/// the path it returns is safe between its points as well.
pub fn check_path_detail(
    terrain: &dyn Terrain,
    checkpoints: &[[f64; 2]],
    settings: &Settings,
    path: &[[f64; 2]],
) -> PathCheck {
    if path.is_empty() {
        return PathCheck {
            missed_checkpoints: checkpoints.len(),
            collided_segments: 1,
        };
    }
    let n = path.len();
    let missed_checkpoints = checkpoints
        .iter()
        .filter(|&&c| {
            !(0..n).any(|i| {
                crate::mission::build::point_segment_distance(c, path[i], path[(i + 1) % n])
                    <= settings.radius
            })
        })
        .count();
    let limit = settings.ceiling - settings.clearance;
    let collided_segments = (0..n)
        .filter(|&i| terrain.rises_above_on_segment(path[i], path[(i + 1) % n], limit))
        .count();
    PathCheck {
        missed_checkpoints,
        collided_segments,
    }
}

/// Average the best runs of one method.
fn average(method: Method, runs: Vec<RunOutcome>, best: usize) -> MethodCurve {
    let mut order: Vec<usize> = (0..runs.len()).collect();
    order.sort_by(|&a, &b| {
        runs[b]
            .final_fitness
            .total_cmp(&runs[a].final_fitness)
            .then(a.cmp(&b))
    });
    order.truncate(best);
    let len = order
        .iter()
        .map(|&i| runs[i].history.len())
        .max()
        .unwrap_or(0);
    let mut points = Vec::with_capacity(len);
    for g in 0..len {
        let mut ev = 0.0;
        let mut fit = 0.0;
        for &i in &order {
            let h = &runs[i].history;
            // A run that stopped early keeps its last best-so-far value.
            let r = h.get(g).or(h.last()).copied();
            if let Some(r) = r {
                ev += r.evaluations as f64;
                fit += r.best_fitness;
            }
        }
        let k = order.len() as f64;
        points.push((g, ev / k, fit / k));
    }
    MethodCurve {
        method,
        points,
        runs,
        best_runs: order,
    }
}

/// Run the protocol on `env`. `progress` is called after every finished run with
/// `(finished, total)` (from worker threads).
pub fn run_experiment(
    env: &Environment,
    protocol: &Protocol,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<(Vec<MethodCurve>, Summary), ExperimentError> {
    protocol.validate()?;
    let mut settings = env.settings.clone();
    if let Some(g) = protocol.generations {
        settings.generations = g;
    }
    settings = settings.with_paper(protocol.paper);
    settings = settings.with_polish_every_start(protocol.polish_every_start());
    let problem = Problem {
        terrain: env.terrain.as_ref(),
        checkpoints: env.checkpoints.clone(),
        settings: settings.clone(),
    };
    let jobs: Vec<(usize, usize)> = (0..protocol.methods.len())
        .flat_map(|m| (0..protocol.runs).map(move |r| (m, r)))
        .collect();
    let total = jobs.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let start = std::time::Instant::now();
    // Validated once, caches built once: every run gives what `plan::run` would.
    let prepared = plan::Prepared::new(&problem).map_err(|e| ExperimentError::Problem {
        env: env.name.clone(),
        source: Box::new(e),
    })?;
    let results: Vec<Result<RunOutcome, ExperimentError>> = jobs
        .par_iter()
        .map(|&(m, r)| {
            let method = protocol.methods[m];
            let seed = run_seed(protocol.seed, r);
            let res: PlanResult =
                prepared
                    .run(method, seed, &mut |_| {})
                    .map_err(|e| ExperimentError::Plan {
                        env: env.name.clone(),
                        method: method_name(method).to_string(),
                        run: r,
                        seed,
                        source: Box::new(e),
                    })?;
            let check =
                check_path_detail(env.terrain.as_ref(), &env.checkpoints, &settings, &res.path);
            let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress(k, total);
            Ok(RunOutcome {
                run: r,
                seed,
                final_fitness: res.utility.fitness,
                evaluations: res.evaluations,
                visits_all: check.missed_checkpoints == 0,
                no_collided_point: check.collided_segments == 0,
                missed_checkpoints: check.missed_checkpoints,
                collided_segments: check.collided_segments,
                dimension: res.control_points.len(),
                utility: res.utility,
                history: res.history,
                path: res.path,
            })
        })
        .collect();
    let wall_seconds = start.elapsed().as_secs_f64();
    let mut per_method: Vec<Vec<RunOutcome>> = vec![Vec::new(); protocol.methods.len()];
    for (&(m, _), res) in jobs.iter().zip(results) {
        per_method[m].push(res?);
    }
    let curves: Vec<MethodCurve> = protocol
        .methods
        .iter()
        .zip(per_method)
        .map(|(&m, runs)| average(m, runs, protocol.best))
        .collect();
    let summary = summarise(env, protocol, &settings, &curves, wall_seconds);
    Ok((curves, summary))
}

/// The ordered tour's collided sections per run, paper mode, without the GA (issue 15's
/// second calibration target): for each of `runs` run seeds ([`run_seed`]`(seed, r)`, the
/// experiment's), the Ant System tour GA_2..GA_5 start from, the closed spline through it, and
/// the number of its sections (control point to control point) with a path point whose ground
/// is above AL - Sd (eq. 22). That is the number of points GA_3, GA_4 and GA_5 insert, so the
/// paper's GA_3/4/5 dimension minus 40 (4 / 7 / 5 / 6 / 13 / 7) is its value there.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TourSections {
    /// Environment name.
    pub env: String,
    /// Horizontal scale ([`Environment::scale`]).
    pub scale: f64,
    /// Height multiplier ([`Environment::relief`]).
    pub relief: f64,
    /// Bezier degree ([`Environment::degree`]; absent on rural-4 and urban).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub degree: Option<usize>,
    /// Urban footprint multiplier ([`Environment::footprint`]; absent elsewhere).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub footprint: Option<f64>,
    /// Terrain extent `[width, height]` in units.
    pub domain: [f64; 2],
    /// Base seed.
    pub seed: u64,
    /// Collided sections of each run's ordered tour (run order).
    pub sections: Vec<usize>,
    /// Collided path points (eq. 22's f4) of each run's ordered tour.
    pub collided_points: Vec<usize>,
    /// Mean of `sections`.
    pub mean_sections: f64,
    /// The paper's GA_5 dimension minus the checkpoints: the inserted count it reports.
    pub paper_sections: usize,
}

/// Count the ordered tour's collided sections for `runs` run seeds of `seed` (paper mode; see
/// [`TourSections`]). Runs no GA: one Ant System tour and one evaluation per run.
pub fn tour_sections(
    env: &Environment,
    seed: u64,
    runs: usize,
) -> Result<TourSections, ExperimentError> {
    if runs == 0 {
        return Err(ExperimentError::BadParameters(
            "--runs must be at least 1".into(),
        ));
    }
    let settings = env.settings.clone().with_paper(true);
    let problem = Problem {
        terrain: env.terrain.as_ref(),
        checkpoints: env.checkpoints.clone(),
        settings: settings.clone(),
    };
    // The same validation as a study's.
    plan::Prepared::new(&problem).map_err(|e| ExperimentError::Problem {
        env: env.name.clone(),
        source: Box::new(e),
    })?;
    let eval = plan::ga::make_evaluator(env.terrain.as_ref(), &env.checkpoints, &settings, false);
    let per_run: Vec<(usize, usize)> = (0..runs)
        .into_par_iter()
        .map(|r| {
            let mut ws = plan::utility::Workspace::default();
            let init = plan::init::initial_population(
                &problem,
                &settings,
                &eval,
                Method::Ga2,
                run_seed(seed, r),
            );
            let f4 = eval.evaluate_points(&init.baseline, &mut ws).f4;
            let secs = plan::init::collided_sections(&eval, &init.baseline, &mut ws);
            (secs.len(), f4)
        })
        .collect();
    let sections: Vec<usize> = per_run.iter().map(|p| p.0).collect();
    let b = env.terrain.bounds();
    Ok(TourSections {
        env: env.name.clone(),
        scale: env.scale,
        relief: env.relief,
        degree: env.degree,
        footprint: env.footprint,
        domain: [b.x_max - b.x_min, b.y_max - b.y_min],
        seed,
        mean_sections: sections.iter().sum::<usize>() as f64 / runs.max(1) as f64,
        collided_points: per_run.iter().map(|p| p.1).collect(),
        sections,
        paper_sections: env.paper_dimension.saturating_sub(env.checkpoints.len()),
    })
}

/// The paper's generation-based savings `1 - g / G` (section 4): GA_5 reaches the rival's
/// final value at generation `g` of `G`. `G = 0` gives 0.
pub fn generation_savings(g: usize, total: usize) -> f64 {
    if total == 0 {
        0.0
    } else {
        1.0 - g as f64 / total as f64
    }
}

/// The last generation of a method's averaged curve (the `G` of [`generation_savings`]).
fn rival_generations(c: &MethodCurve) -> usize {
    c.points.last().map_or(0, |p| p.0)
}

/// Build the summary from the averaged curves.
pub fn summarise(
    env: &Environment,
    protocol: &Protocol,
    settings: &Settings,
    curves: &[MethodCurve],
    wall_seconds: f64,
) -> Summary {
    let name = |m: Method| method_name(m).to_string();
    let per_method = |f: fn(&MethodCurve) -> f64| -> std::collections::BTreeMap<String, f64> {
        curves.iter().map(|c| (name(c.method), f(c))).collect()
    };
    let final_fitness = per_method(MethodCurve::final_fitness);
    let final_evaluations = per_method(MethodCurve::final_evaluations);
    let searched_fitness = per_method(MethodCurve::searched_fitness);
    let searched_evaluations = per_method(MethodCurve::searched_evaluations);
    let mut by_search: Vec<&MethodCurve> = curves.iter().collect();
    by_search.sort_by(|a, b| b.searched_fitness().total_cmp(&a.searched_fitness()));
    let searched_ranking = by_search.iter().map(|c| name(c.method)).collect();
    let success_rate = per_method(MethodCurve::success_rate);
    let failures = curves
        .iter()
        .map(|c| (name(c.method), c.failures()))
        .collect();
    let mean_dimension = curves
        .iter()
        .map(|c| {
            let d =
                c.runs.iter().map(|r| r.dimension as f64).sum::<f64>() / c.runs.len().max(1) as f64;
            (name(c.method), d)
        })
        .collect();
    let mean_terms = curves
        .iter()
        .map(|c| {
            let mut t = [0.0; 6];
            for &i in &c.best_runs {
                let u = &c.runs[i].utility;
                for (acc, v) in t
                    .iter_mut()
                    .zip([u.f, u.f1, u.f2 as f64, u.f3, u.f4 as f64, u.f5])
                {
                    *acc += v;
                }
            }
            let k = c.best_runs.len().max(1) as f64;
            (name(c.method), t.map(|v| v / k))
        })
        .collect();
    let mut ga5_reach = Vec::new();
    if let Some(g5) = curves.iter().find(|c| c.method == Method::Ga5) {
        for rival in curves.iter().filter(|c| c.method != Method::Ga5) {
            let target = rival.final_fitness();
            let hit = g5.first_reaching(target);
            let rival_evaluations = rival.final_evaluations();
            ga5_reach.push(Reach {
                rival: rival.method,
                rival_final_fitness: target,
                rival_evaluations,
                ga5_generation: hit.map(|h| h.0),
                ga5_evaluations: hit.map(|h| h.1),
                savings: hit.map(|h| 1.0 - h.1 / rival_evaluations),
                generation_savings: hit.map(|h| generation_savings(h.0, rival_generations(rival))),
                fitness_increase: g5.final_fitness() / target - 1.0,
            });
        }
    }
    let mut ranked: Vec<&MethodCurve> = curves.iter().collect();
    ranked.sort_by(|a, b| b.final_fitness().total_cmp(&a.final_fitness()));
    let ranking: Vec<String> = ranked.iter().map(|c| name(c.method)).collect();
    // Paper order restricted to the methods run: ga5, ga4, ga3, ga2, ga1.
    let paper: Vec<String> = ["ga5", "ga4", "ga3", "ga2", "ga1"]
        .iter()
        .filter(|n| ranking.iter().any(|r| r == *n))
        .map(|s| s.to_string())
        .collect();
    Summary {
        env: env.name.clone(),
        protocol: protocol.clone(),
        generations: settings.generations,
        settings: settings.clone(),
        mutation_amplitude: env.mutation_amplitude,
        units: env.terrain.units().to_string(),
        scale: env.scale,
        relief: env.relief,
        degree: env.degree,
        footprint: env.footprint,
        domain: [env.terrain.bounds().width(), env.terrain.bounds().height()],
        checkpoints: env.checkpoints.clone(),
        final_fitness,
        final_evaluations,
        searched_fitness,
        searched_evaluations,
        searched_ranking,
        success_rate,
        failures,
        mean_dimension,
        mean_terms,
        ga5_reach,
        ranking_matches_paper: ranking == paper,
        ranking,
        curve_extras: protocol.curve_extras(),
        wall_seconds,
        threads: rayon::current_num_threads(),
        cpu: cpu_description(),
    }
}

/// Write `bytes` to `path` via a unique temporary file in the same directory and a rename
/// ([`crate::output::write_atomic`]; two concurrent runs never share a temporary file).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ExperimentError> {
    crate::output::write_atomic(path, bytes).map_err(|e| ExperimentError::Output {
        path: path.to_path_buf(),
        reason: e.source.to_string(),
    })
}

/// The convergence table as CSV: `method,generation,evaluations,best_fitness`.
pub fn convergence_csv(curves: &[MethodCurve]) -> String {
    let mut s = String::from("method,generation,evaluations,best_fitness\n");
    for c in curves {
        for &(g, ev, fit) in &c.points {
            s.push_str(&format!(
                "{},{g},{ev:.1},{fit:.9e}\n",
                method_name(c.method)
            ));
        }
    }
    s
}

/// The run whose path `path.png` draws: GA_5's best run by final fitness (the paper's Figs.
/// 9-14(b) show a GA_5 path), or the best run of the best-ranked method when GA_5 was not
/// run. `None` when no run kept a path.
pub fn best_path_run<'a>(curves: &'a [MethodCurve]) -> Option<(Method, &'a RunOutcome)> {
    let pick = |c: &'a MethodCurve| -> Option<(Method, &'a RunOutcome)> {
        c.best_runs
            .first()
            .map(|&i| &c.runs[i])
            .filter(|r| !r.path.is_empty())
            .map(|r| (c.method, r))
    };
    curves
        .iter()
        .find(|c| c.method == Method::Ga5)
        .and_then(pick)
        .or_else(|| {
            curves
                .iter()
                .filter_map(pick)
                .max_by(|a, b| a.1.final_fitness.total_cmp(&b.1.final_fitness))
        })
}

/// Draw `path.png`: the terrain (shaded, ground above AL - Sd marked), the checkpoints with
/// their Rc circles and the path of [`best_path_run`], like the paper's Figs. 9-14(b)
/// (drawn with [`crate::render::map::map_png`]). Collided path samples are marked.
pub fn write_path_plot(
    path: &Path,
    env: &Environment,
    curves: &[MethodCurve],
) -> Result<bool, ExperimentError> {
    let Some((method, run)) = best_path_run(curves) else {
        return Ok(false);
    };
    let s = &env.settings;
    let violations: Vec<[f64; 2]> = run
        .path
        .iter()
        .copied()
        .filter(|p| {
            env.terrain
                .height(p[0], p[1])
                .is_none_or(|h| s.ceiling - h < s.clearance)
        })
        .collect();
    let title = format!(
        "{}: best {} run (seed {}), fitness {:.3e}, {}, {} collided samples, {} collided segments",
        env.name,
        method_name(method).to_uppercase().replace("GA", "GA_"),
        run.seed,
        run.final_fitness,
        if run.visits_all {
            "visits all checkpoints"
        } else {
            "misses checkpoints"
        },
        violations.len(),
        run.collided_segments
    );
    let input = crate::render::map::MapInput {
        terrain: env.terrain.as_ref(),
        ceiling: s.ceiling,
        clearance: s.clearance,
        radius: s.radius,
        checkpoints: &env.checkpoints,
        spline: &run.path,
        legs: &[],
        home: None,
        violations: &violations,
        title,
    };
    crate::render::map::map_png(path, &input).map_err(|e| ExperimentError::Output {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    Ok(true)
}

/// Write `convergence.csv`, `summary.json`, `convergence.png` and `convergence.svg` into `dir`
/// (and `path.png` with [`write_path_plot`], which needs the environment).
pub fn write_outputs(
    dir: &Path,
    curves: &[MethodCurve],
    summary: &Summary,
) -> Result<(), ExperimentError> {
    std::fs::create_dir_all(dir).map_err(|e| ExperimentError::Output {
        path: dir.to_path_buf(),
        reason: e.to_string(),
    })?;
    write_atomic(
        &dir.join("convergence.csv"),
        convergence_csv(curves).as_bytes(),
    )?;
    let json = serde_json::to_string_pretty(summary).map_err(|e| ExperimentError::Output {
        path: dir.join("summary.json"),
        reason: e.to_string(),
    })?;
    write_atomic(&dir.join("summary.json"), json.as_bytes())?;
    let title = format!(
        "{}: best {} of {} runs",
        summary.env, summary.protocol.best, summary.protocol.runs
    );
    write_plot(&dir.join("convergence.png"), curves, &title)?;
    write_plot(&dir.join("convergence.svg"), curves, &title)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(run: usize, curve: &[(u64, f64)]) -> RunOutcome {
        RunOutcome {
            run,
            seed: run as u64,
            final_fitness: curve.last().unwrap().1,
            evaluations: curve.last().unwrap().0,
            visits_all: run % 2 == 0,
            no_collided_point: true,
            missed_checkpoints: usize::from(run % 2 != 0),
            collided_segments: 0,
            dimension: 40 + run,
            utility: plan::Utility::default(),
            history: curve
                .iter()
                .enumerate()
                .map(|(g, &(e, f))| GenerationRecord {
                    generation: g,
                    evaluations: e,
                    best_fitness: f,
                    ..Default::default()
                })
                .collect(),
            path: Vec::new(),
        }
    }

    fn env() -> Environment {
        environment("rural-1", None).unwrap()
    }

    #[test]
    fn best_runs_are_averaged_and_short_histories_carry_forward() {
        let runs = vec![
            outcome(0, &[(10, 1.0), (20, 2.0), (30, 3.0)]),
            outcome(1, &[(10, 1.0), (20, 5.0)]), // stopped early at 5.0
            outcome(2, &[(10, 0.5), (20, 0.6), (30, 0.7)]),
        ];
        let c = average(Method::Ga2, runs, 2);
        assert_eq!(c.best_runs, vec![1, 0]);
        assert_eq!(c.points.len(), 3);
        approx::assert_abs_diff_eq!(c.points[2].2, 4.0);
        approx::assert_abs_diff_eq!(c.points[2].1, 25.0);
        approx::assert_abs_diff_eq!(c.success_rate(), 2.0 / 3.0);
        let f = c.failures();
        assert_eq!(
            (f.runs, f.succeeded, f.missed_only, f.collided_only, f.both),
            (3, 2, 1, 0, 0)
        );
        // Best runs 1 (misses a checkpoint) and 0 (succeeds).
        assert_eq!((f.best_runs, f.best_runs_succeeded), (2, 1));
        // After the local search: the runs' own final values (here the curves' last points,
        // but a run's plan can beat its GA curve), averaged over the same best runs.
        let mut runs = c.runs.clone();
        runs[1].final_fitness = 9.0;
        runs[1].evaluations = 44;
        let c = average(Method::Ga2, runs, 2);
        approx::assert_abs_diff_eq!(c.final_fitness(), 4.0);
        approx::assert_abs_diff_eq!(c.searched_fitness(), 6.0);
        approx::assert_abs_diff_eq!(c.searched_evaluations(), 37.0);
    }

    #[test]
    fn savings_follow_the_papers_definition() {
        // GA_2 ends at 2.0 after 1000 evaluations; GA_5 reaches 2.0 at generation 2 (300 evals).
        let ga2 = average(
            Method::Ga2,
            vec![outcome(0, &[(100, 1.0), (500, 1.5), (1000, 2.0)])],
            1,
        );
        let ga5 = average(
            Method::Ga5,
            vec![outcome(0, &[(110, 1.2), (200, 1.9), (300, 2.5)])],
            1,
        );
        let ga1 = average(
            Method::Ga1,
            vec![outcome(0, &[(100, 0.1), (500, 0.2), (1000, 9.0)])],
            1,
        );
        let protocol = Protocol {
            methods: vec![Method::Ga1, Method::Ga2, Method::Ga5],
            runs: 1,
            best: 1,
            seed: 0,
            generations: Some(2),
            paper: false,
            polish_all_starts: false,
            polish_ga5_only: false,
        };
        let e = env();
        let curves = vec![ga1, ga2, ga5];
        let s = summarise(&e, &protocol, &e.settings, &curves, 1.0);
        let r2 = s.ga5_reach.iter().find(|r| r.rival == Method::Ga2).unwrap();
        assert_eq!(r2.ga5_generation, Some(2));
        approx::assert_abs_diff_eq!(r2.savings.unwrap(), 0.7);
        approx::assert_abs_diff_eq!(r2.fitness_increase, 0.25);
        let r1 = s.ga5_reach.iter().find(|r| r.rival == Method::Ga1).unwrap();
        assert!(r1.savings.is_none() && r1.ga5_generation.is_none());
        assert_eq!(s.ranking, vec!["ga1", "ga5", "ga2"]);
        assert!(!s.ranking_matches_paper);
        // Outputs: csv rows, json, png and svg.
        let dir = tempfile::tempdir().unwrap();
        write_outputs(dir.path(), &curves, &s).unwrap();
        let csv = std::fs::read_to_string(dir.path().join("convergence.csv")).unwrap();
        assert_eq!(csv.lines().count(), 1 + 3 * 3);
        assert!(csv.starts_with("method,generation,evaluations,best_fitness\nga1,0,100.0,"));
        let png = std::fs::read(dir.path().join("convergence.png")).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        if let Ok(keep) = std::env::var("TERRAPLAN_KEEP_PLOT") {
            std::fs::copy(dir.path().join("convergence.png"), keep).unwrap();
        }
        let leftovers: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().starts_with('.'))
            .collect();
        assert!(leftovers.is_empty(), "temporary files left behind");
    }

    /// Where the kernel describes the processor, the summary names it.
    #[test]
    fn the_cpu_is_described_where_linux_says_what_it_is() {
        let d = cpu_description();
        if std::fs::read_to_string("/proc/cpuinfo")
            .is_ok_and(|i| i.to_ascii_lowercase().contains("bogomips"))
        {
            assert!(d.contains("bogomips"), "{d:?}");
        }
    }

    #[test]
    fn run_seeds_are_deterministic_and_distinct() {
        assert_eq!(run_seed(5, 3), run_seed(5, 3));
        assert_ne!(run_seed(5, 3), run_seed(5, 4));
        assert_ne!(run_seed(5, 0), run_seed(6, 0));
    }

    #[test]
    fn check_path_is_independent_of_the_planner() {
        let e = env();
        let s = &e.settings;
        // A tiny loop around each checkpoint visits only that one.
        let c = e.checkpoints[0];
        let ring: Vec<[f64; 2]> = (0..16)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 16.0;
                [c[0] + 0.5 * a.cos(), c[1] + 0.5 * a.sin()]
            })
            .collect();
        let (visits, _) = check_path(e.terrain.as_ref(), &e.checkpoints, s, &ring);
        assert!(!visits);
        let (visits, _) = check_path(e.terrain.as_ref(), &e.checkpoints[..1], s, &ring);
        assert!(visits);
        // A point over the highest ground is a collided point.
        let top = e
            .terrain
            .grid_points(10_000)
            .into_iter()
            .max_by(|a, b| a[2].total_cmp(&b[2]))
            .unwrap();
        let (_, safe) = check_path(e.terrain.as_ref(), &[], s, &[[top[0], top[1]], c]);
        assert!(!safe);
        assert_eq!(check_path(e.terrain.as_ref(), &[], s, &[]), (false, false));
    }

    /// A thin wall of ground above AL between two clear points: both points are safe, the
    /// segment between them is not. The success check judges segments.
    #[test]
    fn check_path_judges_segments_not_points() {
        struct Wall;
        impl Terrain for Wall {
            fn bounds(&self) -> crate::terrain::Rect {
                crate::terrain::Rect {
                    x_min: 0.0,
                    y_min: 0.0,
                    x_max: 10.0,
                    y_max: 10.0,
                }
            }
            fn height(&self, x: f64, y: f64) -> Option<f64> {
                self.bounds()
                    .contains(x, y)
                    .then_some(if (4.9..=5.1).contains(&x) { 100.0 } else { 0.0 })
            }
            fn cell_size(&self) -> f64 {
                0.1
            }
            fn height_range(&self) -> (f64, f64) {
                (0.0, 100.0)
            }
        }
        let s = env().settings;
        let (a, b, c) = ([4.0, 5.0], [6.0, 5.0], [6.0, 6.0]);
        let across = check_path_detail(&Wall, &[a, b], &s, &[a, b]);
        // The closed polyline a -> b -> a crosses the wall twice; both ends are clear.
        assert!(s.ceiling - Wall.height(a[0], a[1]).unwrap() >= s.clearance);
        assert_eq!(across.collided_segments, 2);
        assert_eq!(across.missed_checkpoints, 0);
        assert_eq!(check_path(&Wall, &[a], &s, &[a, b]), (true, false));
        let beside = check_path_detail(&Wall, &[a, [9.0, 9.0]], &s, &[b, c]);
        assert_eq!(beside.collided_segments, 0);
        assert_eq!(beside.missed_checkpoints, 2);
        let path: Vec<[f64; 2]> = vec![];
        assert_eq!(
            check_path_detail(&Wall, &[a], &s, &path),
            PathCheck {
                missed_checkpoints: 1,
                collided_segments: 1
            }
        );
    }
}
