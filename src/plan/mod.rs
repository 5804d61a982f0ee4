//! The enhanced genetic algorithm of Pehlivanoglu & Pehlivanoglu (Applied Soft Computing 112,
//! 2021, 107796).
//!
//! Pipeline of [`run`]:
//! 1. refuse infeasible input ([`PlanError`]) before anything runs;
//! 2. order the checkpoints with the Ant System ([`aco`], eqs. 12-15), polished by 2-opt/Or-opt
//!    unless in paper mode ([`Mode`]);
//! 3. build the initial population GA_1..GA_5 ([`init`], eqs. 24-27, 34-36, Algorithms 1-5),
//!    using fuzzy c-means ([`fcm`], eq. 28) and the Voronoi diagram ([`voronoi`], eqs. 29-33);
//! 4. evolve it with the real-coded GA ([`ga`], eqs. 16-17), evaluating the penalty utility
//!    ([`utility`], eqs. 18-23) of a closed centripetal cubic spline ([`spline`], eqs. 5-11) in
//!    parallel.
//!
//! Randomness: every stochastic step draws from its own `Pcg64` sub-stream derived from the one
//! seed ([`substream`]); evaluation draws nothing, so the result does not depend on the number
//! of threads.

pub mod aco;
pub mod cache;
pub mod detour;
pub mod fcm;
pub mod ga;
pub mod geodesic;
pub mod init;
pub mod progress;
pub mod reach;
pub mod safe_tour;
pub mod splice;
pub mod spline;
pub mod tsp;
pub mod utility;
pub mod voronoi;

use rand::SeedableRng;
use rand_pcg::Pcg64;

use crate::terrain::Terrain;

pub use aco::AcoSettings;
pub use utility::Sampling;

/// Initial-population method (paper section 3, Algorithms 1-5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Random control points.
    Ga1,
    /// ACO tour plus noise.
    Ga2,
    /// ACO tour plus Voronoi vertices of FCM centres of terrain above the ceiling.
    Ga3,
    /// ACO tour plus FCM centres of terrain above the ceiling (type-1 centres).
    Ga4,
    /// ACO tour plus FCM centres of the spline's own collision points (type-2 centres).
    Ga5,
}

impl Method {
    /// All methods in order.
    pub const ALL: [Method; 5] = [
        Method::Ga1,
        Method::Ga2,
        Method::Ga3,
        Method::Ga4,
        Method::Ga5,
    ];

    /// The lowercase name (`ga1` .. `ga5`).
    pub fn name(self) -> &'static str {
        match self {
            Method::Ga1 => "ga1",
            Method::Ga2 => "ga2",
            Method::Ga3 => "ga3",
            Method::Ga4 => "ga4",
            Method::Ga5 => "ga5",
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// `ga1`..`ga5`, case-insensitive, `GA_5` accepted, surrounding blanks ignored: the one
/// parser of method names (`plan --method`, `experiment --methods`).
impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim().to_ascii_lowercase().replace('_', "").as_str() {
            "ga1" => Ok(Method::Ga1),
            "ga2" => Ok(Method::Ga2),
            "ga3" => Ok(Method::Ga3),
            "ga4" => Ok(Method::Ga4),
            "ga5" => Ok(Method::Ga5),
            _ => Err(format!(
                "unknown method {s:?} (expected ga1, ga2, ga3, ga4 or ga5)"
            )),
        }
    }
}

/// Utility terms (paper eqs. 18-23) and the reported fitness 1/f.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Utility {
    /// Weighted sum f = sum a_i f_i.
    pub f: f64,
    /// Path length.
    pub f1: f64,
    /// Checkpoints farther than Rc from the path (a count; `usize` like the lengths it is
    /// compared with, and f weighs it as `f2 as f64`, exact far beyond any path's size).
    pub f2: usize,
    /// Summed distance of those checkpoints.
    pub f3: f64,
    /// Path points with clearance below Sd (a count, as `f2`).
    pub f4: usize,
    /// Turns sharper than theta_S.
    pub f5: f64,
    /// 1 / f.
    pub fitness: f64,
}

impl Utility {
    /// True when every checkpoint is visited and no path point is collided (`f2 = f4 = 0`).
    pub fn feasible(&self) -> bool {
        self.f2 == 0 && self.f4 == 0
    }
}

/// The improvements beyond the paper (each one off in paper mode). Defaults: the planner's.
#[derive(Debug, Clone, PartialEq)]
pub struct Improvements {
    /// Evaluate heights from caches built once per problem (an improvement beyond the paper;
    /// the final utility is recomputed on the terrain itself): per-cell maxima at half a cell for
    /// the conservative f4 (and as the screen of the exact wall test on urban terrain), or, for
    /// the paper's point count, a bilinear grid on the terrain's own posts when it is an aligned
    /// grid (the Bezier surfaces) and at a quarter cell otherwise.
    pub terrain_cache: bool,
    /// f4 judges every path piece by the highest ground it crosses
    /// ([`Terrain::max_height_on_segment`], the rule the mission build and `check` apply to
    /// flown legs) instead of the height at the path points (eq. 22). Not in the paper; on by
    /// default so that planned paths can be flown, off in paper mode and in the paper's study.
    pub conservative: bool,
    /// Detour repair ([`detour`]): GA_5's baseline and the final best path get their collided
    /// stretches rerouted around the high ground on a grid of safe cells (not in the paper;
    /// off in paper mode). With it, GA_5's baseline also loses the inserted points it does not
    /// need ([`init::prune_inserted`]); with `polish_every_start` and `local_search` > 0 it is
    /// also polished by the pattern search (half that budget) before the GA starts.
    pub detour: bool,
    /// Stop early once the best path is feasible (all checkpoints visited, nothing collided) and
    /// its fitness has gained less than [`ga::STALL_GAIN`] (relative) over this many generations
    /// (not in the paper).
    pub stall_generations: Option<usize>,
    /// Refuse, before the GA, checkpoints that no collision-free path can join ([`reach`];
    /// not in the paper, off in paper mode).
    pub reach_check: bool,
    /// After the GA, a pattern search on the best path's control points with at most this
    /// many evaluations (0 = none; not in the paper, off in paper mode). While the path still
    /// collides, GA_5's type-2 centres of its collided sections are inserted and the search
    /// repeats (up to 3 rounds). Its evaluations are counted in [`PlanResult::evaluations`] but
    /// not in the per-generation history.
    pub local_search: u64,
    /// GA_5 inserts with a local search around the type-2 centre, in up to 3 rounds
    /// ([`init::smart_insertion`]; not in the paper). Off by default: on the bundled RMNP
    /// tile it left more collided points than the paper's rule.
    pub smart_insertion: bool,
    /// Keep each checkpoint's control point within the camera radius of it (ACO-based methods),
    /// so every checkpoint is visited by construction (not in the paper).
    pub anchor_checkpoints: bool,
    /// Every ACO-based start (GA_2..GA_4 as well as GA_5) loses the inserted points it does not
    /// need, gets the same detour repair as GA_5's and is polished by the pattern search before
    /// the GA (with `detour` and `local_search`; not in the paper; the experiment's default-mode
    /// protocol, issue 15.3). Off (`plan`): GA_5's start is pruned but not polished, the GA
    /// improves it and the pattern search runs after the GA; only GA_5's start gets the detour
    /// repair, which is part of its insertion.
    pub polish_every_start: bool,
}

impl Default for Improvements {
    fn default() -> Self {
        Improvements {
            terrain_cache: true,
            conservative: true,
            detour: true,
            stall_generations: None,
            anchor_checkpoints: true,
            smart_insertion: false,
            polish_every_start: false,
            local_search: 2000,
            reach_check: true,
        }
    }
}

impl Improvements {
    /// Every switch off (what `with_paper(false)` leaves after paper mode).
    pub fn none() -> Self {
        Improvements {
            terrain_cache: false,
            conservative: false,
            detour: false,
            stall_generations: None,
            anchor_checkpoints: false,
            smart_insertion: false,
            polish_every_start: false,
            local_search: 0,
            reach_check: false,
        }
    }
}

/// Faithful to the paper, or improved. Paper mode also turns off what has no switch of its
/// own: the Ant System tour polish ([`AcoSettings::polish`]), the design box around the
/// checkpoints ([`ga::domain`]), the exact wall test on discontinuous terrain, the
/// `AL - Sd` danger filter of GA_3/GA_4 and the fine check of point-count paths.
#[derive(Debug, Clone, PartialEq)]
pub enum Mode {
    /// The paper's algorithm, no improvement.
    Paper,
    /// The planner's default: the paper plus these improvements.
    Improved(Improvements),
}

impl Default for Mode {
    fn default() -> Self {
        Mode::Improved(Improvements::default())
    }
}

/// One named step of a run's pipeline ([`Settings::steps`]), in the order they run; a plan
/// lists the ones that ran ([`PlanResult::steps`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Step {
    /// The initial population of the method ([`init::initial_population`]).
    Initialise,
    /// The GA ([`ga::evolve`]).
    Evolve,
    /// Pattern search on the best path (improved mode, `local_search` > 0): up to 3 rounds
    /// (half, a quarter, the rest of the budget); while the path still collides, GA_5's
    /// type-2 centres are inserted into its collided sections between rounds.
    Polish,
    /// Detour repair (improved mode with `detour` and `local_search` > 0): a best path that
    /// still collides gets its collided stretches rerouted around the high ground, is
    /// polished, and is kept when better. Listed as run only when the path still collided.
    Detour,
    /// Safe-tour splice (improved mode with the obstacle-aware ordering): a best path that
    /// still collides, or comes within [`splice::MARGIN_M`] of `Sd`, gets the safe tour's
    /// string-pulled legs, densified until clean, in place of those checkpoint-to-checkpoint
    /// spans ([`splice`]); kept when it has fewer such points. Listed as run only then.
    Splice,
    /// The final utility and clearances on the terrain itself (not the caches).
    Report,
}

impl Step {
    /// The snake_case name plan.json uses.
    pub fn name(self) -> &'static str {
        match self {
            Step::Initialise => "initialise",
            Step::Evolve => "evolve",
            Step::Polish => "polish",
            Step::Detour => "detour",
            Step::Splice => "splice",
            Step::Report => "report",
        }
    }
}

/// Settings of one run (defaults from the paper's Table 2 unless stated). Serialised flat (as
/// `wire::Settings`: the improvement switches as fields, `paper` a bool), as plan.json and
/// summary.json have always written them.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(into = "wire::Settings", from = "wire::Settings")]
pub struct Settings {
    /// Population size p.
    pub population: usize,
    /// Generations G.
    pub generations: usize,
    /// Weights a1..a5 (eq. 18).
    pub weights: [f64; 5],
    /// The length in local units that counts as one "unit" in the length terms: the utility is
    /// `f = a1 f1 / L + a2 f2 + a3 f3 / L + a4 f4 + a5 f5` with `L = length_unit` (the reported
    /// `f1`, `f3` stay in local units). 1 for the paper's synthetic terrains; `plan` on a DEM
    /// uses one DEM cell, as the paper's rural-4 case works on the DEM grid.
    pub length_unit: f64,
    /// Camera radius Rc.
    pub radius: f64,
    /// Safe distance Sd.
    pub clearance: f64,
    /// Turn limit theta_S, degrees.
    pub max_turn_deg: f64,
    /// Flight altitude / altitude limit AL.
    pub ceiling: f64,
    /// BLX-alpha parameter (eq. 16); the paper uses 0.5.
    pub blx_alpha: f64,
    /// Vibrational mutation period fr in generations (eq. 17); the paper uses 10.
    pub mutation_every: usize,
    /// Vibrational mutation amplitude beta (eq. 17); 0.5 in Tables 1-2, 0.25 for urban-1.
    pub mutation_amplitude: f64,
    /// Initial-population noise `amp` (eqs. 25, 34-36), applied in normalised coordinates.
    pub init_amplitude: f64,
    /// Individuals copied unchanged into the next generation (elitism).
    pub elites: usize,
    /// Number of control points of GA_1 (`None` = the number of checkpoints).
    pub ga1_dimension: Option<usize>,
    /// FCM clusters `nc` of the terrain above the ceiling (GA_3, GA_4; eq. 28).
    pub clusters: usize,
    /// At most this many terrain posts are filtered and clustered (GA_3, GA_4; eqs. 26-27).
    pub terrain_points: usize,
    /// Ant System settings (eqs. 12-15) and the polish switch.
    pub aco: AcoSettings,
    /// Path discretisation for the utility (eq. 19's `dn`).
    pub sampling: Sampling,
    /// Paper mode, or which improvements beyond the paper are on ([`Mode`]). Every decision
    /// that differs from the paper reads this one value, in one place.
    pub mode: Mode,
    /// The design area, when it is not the checkpoints' box with its margin
    /// ([`ga::domain`]): a sortie whose own box cuts its home off from its checkpoints is
    /// planned again over the whole set's (which the split's safe distances crossed). Clipped
    /// to the terrain; not serialised (a run's area, not a setting a user gives).
    pub domain: Option<crate::terrain::Rect>,
}

/// The flat serialised form of [`Settings`] (plan.json's and summary.json's `settings`): the
/// improvement switches as fields, as they read in paper mode when `paper` is true.
mod wire {
    use super::{AcoSettings, Improvements, Mode, Sampling};

    /// [`super::Settings`] as written (the fields are documented there and on
    /// [`Improvements`]).
    #[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
    pub(super) struct Settings {
        population: usize,
        generations: usize,
        weights: [f64; 5],
        length_unit: f64,
        radius: f64,
        clearance: f64,
        max_turn_deg: f64,
        ceiling: f64,
        blx_alpha: f64,
        mutation_every: usize,
        mutation_amplitude: f64,
        init_amplitude: f64,
        elites: usize,
        ga1_dimension: Option<usize>,
        clusters: usize,
        terrain_points: usize,
        aco: AcoSettings,
        sampling: Sampling,
        terrain_cache: bool,
        conservative: bool,
        detour: bool,
        stall_generations: Option<usize>,
        reach_check: bool,
        local_search: u64,
        smart_insertion: bool,
        anchor_checkpoints: bool,
        polish_every_start: bool,
        paper: bool,
    }

    impl From<super::Settings> for Settings {
        fn from(s: super::Settings) -> Self {
            let paper = s.is_paper();
            let i = s.improvements().cloned().unwrap_or_else(Improvements::none);
            let mut aco = s.aco;
            aco.polish &= !paper;
            Settings {
                population: s.population,
                generations: s.generations,
                weights: s.weights,
                length_unit: s.length_unit,
                radius: s.radius,
                clearance: s.clearance,
                max_turn_deg: s.max_turn_deg,
                ceiling: s.ceiling,
                blx_alpha: s.blx_alpha,
                mutation_every: s.mutation_every,
                mutation_amplitude: s.mutation_amplitude,
                init_amplitude: s.init_amplitude,
                elites: s.elites,
                ga1_dimension: s.ga1_dimension,
                clusters: s.clusters,
                terrain_points: s.terrain_points,
                sampling: s.sampling,
                aco,
                terrain_cache: i.terrain_cache,
                conservative: i.conservative,
                detour: i.detour,
                stall_generations: i.stall_generations,
                reach_check: i.reach_check,
                local_search: i.local_search,
                smart_insertion: i.smart_insertion,
                anchor_checkpoints: i.anchor_checkpoints,
                polish_every_start: i.polish_every_start,
                paper,
            }
        }
    }

    impl From<Settings> for super::Settings {
        fn from(w: Settings) -> Self {
            let mode = if w.paper {
                Mode::Paper
            } else {
                Mode::Improved(Improvements {
                    terrain_cache: w.terrain_cache,
                    conservative: w.conservative,
                    detour: w.detour,
                    stall_generations: w.stall_generations,
                    reach_check: w.reach_check,
                    local_search: w.local_search,
                    smart_insertion: w.smart_insertion,
                    anchor_checkpoints: w.anchor_checkpoints,
                    polish_every_start: w.polish_every_start,
                })
            };
            super::Settings {
                population: w.population,
                generations: w.generations,
                weights: w.weights,
                length_unit: w.length_unit,
                radius: w.radius,
                clearance: w.clearance,
                max_turn_deg: w.max_turn_deg,
                ceiling: w.ceiling,
                blx_alpha: w.blx_alpha,
                mutation_every: w.mutation_every,
                mutation_amplitude: w.mutation_amplitude,
                init_amplitude: w.init_amplitude,
                elites: w.elites,
                ga1_dimension: w.ga1_dimension,
                clusters: w.clusters,
                terrain_points: w.terrain_points,
                aco: w.aco,
                sampling: w.sampling,
                mode,
                domain: None,
            }
        }
    }
}

impl Default for Settings {
    /// The paper's Table 2 with the improvements on.
    fn default() -> Self {
        Settings::table2()
    }
}

impl Settings {
    /// The paper's Table 1 (rural-1..3): p = 10, a = (10, 500, 1, 500, 100), Rc = 1, Sd = 1,
    /// theta_S = 60 deg, AL = 20, fr = 10, beta = 0.5, 1000 generations.
    pub fn table1() -> Self {
        Settings {
            population: 10,
            weights: [10.0, 500.0, 1.0, 500.0, 100.0],
            radius: 1.0,
            ceiling: 20.0,
            ..Settings::table2()
        }
    }

    /// The paper's Table 2 (rural-4, urban-1/2): p = 20, a = (10, 750, 1, 1000, 100), Rc = 3,
    /// Sd = 1, theta_S = 60 deg, AL = 600, fr = 10, beta = 0.5, 1000 generations.
    pub fn table2() -> Self {
        Settings {
            population: 20,
            generations: 1000,
            weights: [10.0, 750.0, 1.0, 1000.0, 100.0],
            length_unit: 1.0,
            radius: 3.0,
            clearance: 1.0,
            max_turn_deg: 60.0,
            ceiling: 600.0,
            blx_alpha: 0.5,
            mutation_every: 10,
            mutation_amplitude: 0.5,
            init_amplitude: 0.1,
            elites: 1,
            ga1_dimension: None,
            clusters: 8,
            terrain_points: 4096,
            aco: AcoSettings::default(),
            sampling: Sampling::HalfCell,
            mode: Mode::default(),
            domain: None,
        }
    }

    /// Turn paper mode on (every improvement off) or off (a settings value in paper mode
    /// leaves it with every improvement switch off; an improved one is kept as it is).
    pub fn with_paper(mut self, paper: bool) -> Self {
        if paper {
            self.mode = Mode::Paper;
        } else if self.mode == Mode::Paper {
            self.mode = Mode::Improved(Improvements::none());
        }
        self
    }
    /// True in paper mode.
    pub fn is_paper(&self) -> bool {
        self.mode == Mode::Paper
    }
    /// The improvements that are on; `None` in paper mode.
    pub fn improvements(&self) -> Option<&Improvements> {
        match &self.mode {
            Mode::Paper => None,
            Mode::Improved(i) => Some(i),
        }
    }
    /// Change the improvements (ignored in paper mode).
    fn improve(mut self, f: impl FnOnce(&mut Improvements)) -> Self {
        if let Mode::Improved(i) = &mut self.mode {
            f(i);
        }
        self
    }
    /// The steps of a run in this mode, in order (a plan lists the ones that ran).
    pub fn steps(&self) -> Vec<Step> {
        let mut steps = vec![Step::Initialise, Step::Evolve];
        if let Some(i) = self.improvements().filter(|i| i.local_search > 0) {
            steps.push(Step::Polish);
            if i.detour {
                steps.push(Step::Detour);
            }
        }
        if init::geodesic_ordering(self) {
            steps.push(Step::Splice);
        }
        steps.push(Step::Report);
        steps
    }
    /// Set the reachability check (ignored in paper mode).
    pub fn with_reach_check(self, on: bool) -> Self {
        self.improve(|i| i.reach_check = on)
    }
    /// Set the post-GA pattern-search budget (ignored in paper mode).
    pub fn with_local_search(self, evaluations: u64) -> Self {
        self.improve(|i| i.local_search = evaluations)
    }
    /// Set GA_5's smart insertion (ignored in paper mode).
    pub fn with_smart_insertion(self, on: bool) -> Self {
        self.improve(|i| i.smart_insertion = on)
    }
    /// Set checkpoint anchoring (ignored in paper mode).
    pub fn with_anchor_checkpoints(self, on: bool) -> Self {
        self.improve(|i| i.anchor_checkpoints = on)
    }
    /// Polish every ACO-based start, not only GA_5's (ignored in paper mode).
    pub fn with_polish_every_start(self, on: bool) -> Self {
        self.improve(|i| i.polish_every_start = on)
    }
    /// Set the population size.
    pub fn with_population(mut self, p: usize) -> Self {
        self.population = p;
        self
    }
    /// Set the number of generations.
    pub fn with_generations(mut self, g: usize) -> Self {
        self.generations = g;
        self
    }
    /// Set the weights a1..a5.
    pub fn with_weights(mut self, w: [f64; 5]) -> Self {
        self.weights = w;
        self
    }
    /// Set the length unit of the length terms.
    pub fn with_length_unit(mut self, l: f64) -> Self {
        self.length_unit = l;
        self
    }
    /// Set the camera radius Rc.
    pub fn with_radius(mut self, r: f64) -> Self {
        self.radius = r;
        self
    }
    /// Set the safe distance Sd.
    pub fn with_clearance(mut self, sd: f64) -> Self {
        self.clearance = sd;
        self
    }
    /// Set the altitude limit AL.
    pub fn with_ceiling(mut self, al: f64) -> Self {
        self.ceiling = al;
        self
    }
    /// Set theta_S in degrees.
    pub fn with_max_turn_deg(mut self, deg: f64) -> Self {
        self.max_turn_deg = deg;
        self
    }
    /// Set the vibrational mutation amplitude beta.
    pub fn with_mutation_amplitude(mut self, beta: f64) -> Self {
        self.mutation_amplitude = beta;
        self
    }
    /// Set the initial-population noise amp.
    pub fn with_init_amplitude(mut self, amp: f64) -> Self {
        self.init_amplitude = amp;
        self
    }
    /// Set the number of control points of GA_1.
    pub fn with_ga1_dimension(mut self, d: Option<usize>) -> Self {
        self.ga1_dimension = d;
        self
    }
    /// Set the path discretisation.
    pub fn with_sampling(mut self, s: Sampling) -> Self {
        self.sampling = s;
        self
    }
    /// Set the early stop (ignored in paper mode).
    pub fn with_stall_generations(self, g: Option<usize>) -> Self {
        self.improve(|i| i.stall_generations = g)
    }
    /// Set the detour repair (ignored in paper mode).
    pub fn with_detour(self, on: bool) -> Self {
        self.improve(|i| i.detour = on)
    }

    /// Set the conservative f4 (ignored in paper mode).
    pub fn with_conservative(self, on: bool) -> Self {
        self.improve(|i| i.conservative = on)
    }

    /// Use the terrain cache (ignored in paper mode).
    pub fn with_terrain_cache(self, on: bool) -> Self {
        self.improve(|i| i.terrain_cache = on)
    }
    /// Set the FCM cluster count for GA_3/GA_4.
    pub fn with_clusters(mut self, nc: usize) -> Self {
        self.clusters = nc;
        self
    }

    /// Check every numeric parameter (finite, in range).
    pub fn validate(&self) -> Result<(), PlanError> {
        let bad = |name: &'static str, value: f64, need: &'static str| {
            Err(PlanError::InvalidParameter { name, value, need })
        };
        let finite = [
            ("radius", self.radius),
            ("clearance", self.clearance),
            ("max_turn_deg", self.max_turn_deg),
            ("ceiling", self.ceiling),
            ("blx_alpha", self.blx_alpha),
            ("mutation_amplitude", self.mutation_amplitude),
            ("init_amplitude", self.init_amplitude),
            ("aco.alpha", self.aco.alpha),
            ("aco.beta", self.aco.beta),
            ("aco.rho", self.aco.rho),
        ];
        for (name, v) in finite {
            if !v.is_finite() {
                return bad(name, v, "a finite number");
            }
        }
        for (i, &w) in self.weights.iter().enumerate() {
            if !(w.is_finite() && w >= 0.0) {
                const NAMES: [&str; 5] = [
                    "weight a1",
                    "weight a2",
                    "weight a3",
                    "weight a4",
                    "weight a5",
                ];
                return bad(NAMES[i], w, "a finite number >= 0");
            }
        }
        if self.weights[0] <= 0.0 {
            return bad(
                "weight a1",
                self.weights[0],
                "> 0 (the path length must count)",
            );
        }
        if !(self.length_unit.is_finite() && self.length_unit > 0.0) {
            return bad("length_unit", self.length_unit, "a finite number > 0");
        }
        if self.radius < 0.0 {
            return bad("radius", self.radius, ">= 0");
        }
        if self.clearance < 0.0 {
            return bad("clearance", self.clearance, ">= 0");
        }
        if !(0.0..=180.0).contains(&self.max_turn_deg) {
            return bad("max_turn_deg", self.max_turn_deg, "between 0 and 180");
        }
        if self.blx_alpha < 0.0 {
            return bad("blx_alpha", self.blx_alpha, ">= 0");
        }
        if self.mutation_amplitude < 0.0 {
            return bad("mutation_amplitude", self.mutation_amplitude, ">= 0");
        }
        if self.init_amplitude < 0.0 {
            return bad("init_amplitude", self.init_amplitude, ">= 0");
        }
        if !(self.aco.rho > 0.0 && self.aco.rho <= 1.0) {
            return bad("aco.rho", self.aco.rho, "in (0, 1]");
        }
        if self.population < 2 {
            return bad("population", self.population as f64, ">= 2");
        }
        if self.elites >= self.population {
            return bad("elites", self.elites as f64, "< population");
        }
        if self.mutation_every == 0 {
            return bad("mutation_every", 0.0, ">= 1");
        }
        if self.clusters == 0 {
            return bad("clusters", 0.0, ">= 1");
        }
        if self.ga1_dimension.is_some_and(|d| d < 3) {
            return bad(
                "ga1_dimension",
                self.ga1_dimension.unwrap_or(0) as f64,
                ">= 3",
            );
        }
        match self.sampling {
            Sampling::Points(n) if n < 3 => return bad("sampling points", n as f64, ">= 3"),
            Sampling::Spacing(s) if !(s.is_finite() && s > 0.0) => {
                return bad("sampling spacing", s, "a finite number > 0")
            }
            _ => {}
        }
        Ok(())
    }
}

/// One planning problem: terrain, checkpoints (local coordinates), settings.
pub struct Problem<'a> {
    /// The ground.
    pub terrain: &'a dyn Terrain,
    /// Checkpoints in local coordinates, input order.
    pub checkpoints: Vec<[f64; 2]>,
    /// Settings.
    pub settings: Settings,
}

/// Best-so-far record after a generation.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GenerationRecord {
    /// Generation number (0 = initial population).
    pub generation: usize,
    /// Utility evaluations so far.
    pub evaluations: u64,
    /// Best fitness (1/f) so far.
    pub best_fitness: f64,
    /// The best-so-far path's length `f1` (local units; for the progress line, not
    /// serialised: convergence files keep their columns).
    #[serde(skip)]
    pub best_length: f64,
    /// The best-so-far path's collided points `f4` (for the progress line, not serialised).
    #[serde(skip)]
    pub best_collided: usize,
}

/// The outcome of a run.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct PlanResult {
    /// Method used.
    pub method: Method,
    /// Seed used.
    pub seed: u64,
    /// Checkpoint tour (indices into `Problem::checkpoints`): the order in which the final path
    /// passes the checkpoints (by the arc position of each checkpoint's closest path point).
    pub order: Vec<usize>,
    /// The Ant System tour the ACO-based methods started from (empty for GA_1).
    pub aco_order: Vec<usize>,
    /// Final control points (local coordinates; altitude is the ceiling).
    pub control_points: Vec<[f64; 2]>,
    /// Control points added to the checkpoints: by the initial population (GA_3..GA_5) and by
    /// the default mode's repair rounds after the GA.
    pub inserted: usize,
    /// Final closed spline sampled densely (local coordinates; last point does not repeat the
    /// first), at most half a terrain cell apart.
    pub path: Vec<[f64; 2]>,
    /// Utility of the best individual, evaluated on the terrain itself.
    pub utility: Utility,
    /// Indices of checkpoints farther than Rc from the final path.
    pub unvisited: Vec<usize>,
    /// Smallest `AL - terrain` at the final path's points (the heights `f4` uses); `None` when
    /// a point is outside the terrain.
    pub min_clearance: Option<f64>,
    /// Smallest `AL - max ground` over the final path's segments, by
    /// [`Terrain::max_height_on_segment`] (conservative: for a DEM, the highest post of every
    /// cell a segment crosses); `None` when a segment leaves the terrain.
    pub min_clearance_conservative: Option<f64>,
    /// Utility evaluations (GA, initialisation and the final local search).
    pub evaluations: u64,
    /// Of those, the final local search's.
    pub local_search_evaluations: u64,
    /// Generations run.
    pub generations: usize,
    /// Convergence history.
    pub history: Vec<GenerationRecord>,
    /// The pipeline steps that ran, in order ([`Settings::steps`]).
    #[serde(default)]
    pub steps: Vec<Step>,
    /// Wall seconds of each step of [`PlanResult::steps`] (same order; plan.json's
    /// `step_seconds`). Not serialised with the result (it differs between runs of one seed).
    #[serde(skip)]
    pub step_seconds: Vec<f64>,
    /// The GA's start: the best individual of the initial population (generation 0), evaluated
    /// on the terrain itself as [`PlanResult::utility`] is.
    #[serde(default)]
    pub start: Utility,
    /// The GA's best when it stopped ([`Step::Evolve`]), before the repair steps after it,
    /// evaluated on the terrain itself.
    #[serde(default)]
    pub evolved: Utility,
}

/// Planning errors: bad input and infeasible problems, each naming what is wrong.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlanError {
    /// The problem cannot be planned as given.
    #[error("{0}")]
    Infeasible(String),
    /// Fewer than three checkpoints.
    #[error("need at least 3 checkpoints, got {0}")]
    TooFewCheckpoints(usize),
    /// More checkpoints than one plan takes ([`MAX_CHECKPOINTS`]).
    #[error(
        "{count} checkpoints are more than one plan takes ({max} at most: the ordering's distance \
         matrices grow with the square of the count); split them into sorties (--sorties N / \
         --endurance) or into several checkpoint files"
    )]
    TooManyCheckpoints {
        /// Checkpoints given.
        count: usize,
        /// The limit.
        max: usize,
    },
    /// A checkpoint coordinate is not a finite number.
    #[error("checkpoint #{} has a non-finite coordinate ({x}, {y})", index + 1)]
    BadCheckpoint {
        /// Index into the checkpoints.
        index: usize,
        /// Local x.
        x: f64,
        /// Local y.
        y: f64,
    },
    /// A checkpoint lies outside the terrain (or over a void).
    #[error("checkpoint #{} at local ({x:.1}, {y:.1}) is outside the terrain or over a void", index + 1)]
    OutsideTerrain {
        /// Index into the checkpoints.
        index: usize,
        /// Local x.
        x: f64,
        /// Local y.
        y: f64,
    },
    /// The terrain under a checkpoint comes within Sd of the altitude limit.
    #[error(
        "checkpoint #{} is infeasible: ground {ground:.1} leaves {:.1} below the ceiling {ceiling:.1}, less than the clearance {clearance:.1}",
        index + 1, ceiling - ground
    )]
    CheckpointTooHigh {
        /// Index into the checkpoints.
        index: usize,
        /// Ground height under it.
        ground: f64,
        /// Altitude limit AL.
        ceiling: f64,
        /// Safe distance Sd.
        clearance: f64,
    },
    /// The checkpoints lie in different regions of safe ground: every closed path at the
    /// ceiling comes within Sd of the terrain somewhere ([`reach`]).
    #[error(
        "no collision-free path can join all checkpoints at ceiling {ceiling:.1} with clearance {clearance:.1}: checkpoint(s) {} are enclosed (cut off from the others) by ground above {:.1} (checked on a {step:.3} grid over the survey area){}",
        cut_off.iter().map(|i| format!("#{}", i + 1)).collect::<Vec<_>>().join(", "),
        ceiling - clearance,
        match needed { Some(c) => format!("; a ceiling of at least {:.0} would connect them", c.ceil()), None => String::new() }
    )]
    Disconnected {
        /// Checkpoints outside the largest connected group.
        cut_off: Vec<usize>,
        /// Altitude limit AL.
        ceiling: f64,
        /// Safe distance Sd.
        clearance: f64,
        /// The smallest ceiling that would connect them (bottleneck + Sd), when one exists.
        needed: Option<f64>,
        /// Grid spacing of the check.
        step: f64,
    },
    /// A setting is NaN or out of range.
    #[error("setting {name} = {value} is invalid: need {need}")]
    InvalidParameter {
        /// Which setting.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        need: &'static str,
    },
}

impl PlanError {
    /// True for problems that are well-formed but cannot be flown safely (exit code 4); false
    /// for bad input (exit code 3).
    pub fn is_infeasible(&self) -> bool {
        matches!(
            self,
            PlanError::Infeasible(_)
                | PlanError::CheckpointTooHigh { .. }
                | PlanError::Disconnected { .. }
        )
    }
}

/// Sub-stream tags of the one seed.
pub(crate) mod stream {
    /// Ant System.
    pub const ACO: u64 = 1;
    /// Fuzzy c-means initialisation.
    pub const FCM: u64 = 2;
    /// Initial-population noise.
    pub const INIT: u64 = 3;
    /// GA selection, crossover, mutation.
    pub const GA: u64 = 4;
}

/// A deterministic `Pcg64` sub-stream of `seed` for purpose `tag` (splitmix64 of both).
pub fn substream(seed: u64, tag: u64) -> Pcg64 {
    let mut z = seed ^ tag.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    Pcg64::seed_from_u64(z)
}

/// The most checkpoints one plan takes (README "Limits"): the obstacle-aware ordering keeps
/// `n x n` distance and pheromone matrices (about 33 bytes per pair, 130 MB at this limit).
pub const MAX_CHECKPOINTS: usize = 2000;

/// Refuse infeasible input (checked before any GA runs).
pub fn validate(problem: &Problem) -> Result<(), PlanError> {
    problem.settings.validate()?;
    let cps = &problem.checkpoints;
    if cps.len() < 3 {
        return Err(PlanError::TooFewCheckpoints(cps.len()));
    }
    if cps.len() > MAX_CHECKPOINTS {
        return Err(PlanError::TooManyCheckpoints {
            count: cps.len(),
            max: MAX_CHECKPOINTS,
        });
    }
    let b = problem.terrain.bounds();
    if !(b.width() > 0.0 && b.height() > 0.0) {
        return Err(PlanError::Infeasible(
            "the terrain has an empty extent".to_string(),
        ));
    }
    let (al, sd) = (problem.settings.ceiling, problem.settings.clearance);
    for (index, c) in cps.iter().enumerate() {
        let (x, y) = (c[0], c[1]);
        if !(x.is_finite() && y.is_finite()) {
            return Err(PlanError::BadCheckpoint { index, x, y });
        }
        if !b.contains(x, y) {
            return Err(PlanError::OutsideTerrain { index, x, y });
        }
        let Some(ground) = problem.terrain.height(x, y) else {
            return Err(PlanError::OutsideTerrain { index, x, y });
        };
        // The clearance rule of f4, the mission build and the guard (issue #13.5): ground at
        // most AL - Sd, the same expression as the utility's collision test.
        if ground > al - sd || ground.is_nan() {
            return Err(PlanError::CheckpointTooHigh {
                index,
                ground,
                ceiling: al,
                clearance: sd,
            });
        }
    }
    if problem
        .settings
        .improvements()
        .is_some_and(|i| i.reach_check)
    {
        let domain = ga::domain(problem.terrain, cps, &problem.settings);
        let step = 0.5 * problem.terrain.cell_size();
        let grid = reach::SafetyGrid::new(problem.terrain, domain, cps, step, 4_000_000);
        if !grid.connected(al - sd) {
            let needed = grid
                .bottleneck(al - sd, (1e-3 * al.abs()).max(1e-6))
                .map(|h| h + sd);
            return Err(PlanError::Disconnected {
                cut_off: grid.cut_off(al - sd),
                ceiling: al,
                clearance: sd,
                needed,
                step: grid.step,
            });
        }
    }
    Ok(())
}

/// Run the planner: validate, order, initialise, evolve. `observer` sees the best-so-far record
/// after every generation (generation 0 is the initial population).
pub fn run(
    problem: &Problem,
    method: Method,
    seed: u64,
    observer: &mut dyn FnMut(&GenerationRecord),
) -> Result<PlanResult, PlanError> {
    Prepared::new(problem)?.run(method, seed, observer)
}

/// A validated problem with what every run on it shares, built once: the evaluator and its
/// terrain caches (and, lazily, the detour's safe-cell grid). Runs of any method and seed on
/// one `Prepared` give exactly what [`run`] gives (the caches are deterministic and evaluation
/// draws no random numbers); the experiment runs its 150 plans on one.
pub struct Prepared<'p> {
    problem: &'p Problem<'p>,
    settings: Settings,
    eval: utility::Evaluator<'p>,
}

impl<'p> Prepared<'p> {
    /// Validate `problem` (refusing infeasible input) and build its caches.
    pub fn new(problem: &'p Problem<'p>) -> Result<Self, PlanError> {
        Self::new_on(None, problem)
    }

    /// [`Self::new`] with the caches cut from `lattice` where they can be (the sorties of one
    /// plan share one; [`cache::CellMaxLattice`]).
    pub fn new_on(
        lattice: Option<&'p cache::CellMaxLattice>,
        problem: &'p Problem<'p>,
    ) -> Result<Self, PlanError> {
        validate(problem)?;
        let settings = problem.settings.clone();
        let cache = settings.improvements().is_some_and(|i| i.terrain_cache);
        let eval = ga::make_evaluator_on(
            lattice,
            problem.terrain,
            &problem.checkpoints,
            &settings,
            cache,
        );
        Ok(Prepared {
            problem,
            settings,
            eval,
        })
    }

    /// One run of `method` with `seed`; see [`run`].
    pub fn run(
        &self,
        method: Method,
        seed: u64,
        observer: &mut dyn FnMut(&GenerationRecord),
    ) -> Result<PlanResult, PlanError> {
        let (problem, settings, eval) = (self.problem, &self.settings, &self.eval);
        run_prepared(problem, settings, eval, method, seed, observer)
    }
}

/// The finished path: the spline at most half a terrain cell between points, as a plan reports
/// it and the checks follow it.
/// (Paper mode; in default mode the finished path is [`utility::Evaluator::finished_path`].)
pub(crate) fn finished_path(spline: &spline::ClosedSpline, terrain: &dyn Terrain) -> Vec<[f64; 2]> {
    spline.sample_max_step(half_cell(terrain), utility::MAX_SAMPLES * 4)
}

/// Half a terrain cell, the finished path's largest step.
pub(crate) fn half_cell(terrain: &dyn Terrain) -> f64 {
    (terrain.cell_size() * 0.5).max(f64::MIN_POSITIVE)
}

/// Checkpoint sets up to this size run the GA and the pattern searches with the settings as
/// given; larger ones with [`scaled_for`]'s budgets.
pub const FULL_BUDGET_UP_TO: usize = 100;

/// The settings a run on `n` checkpoints uses (improved mode; paper mode unchanged): beyond
/// [`FULL_BUDGET_UP_TO`] checkpoints the generations and the pattern-search evaluations shrink
/// in proportion, `G x 60 / n` (at least 50; 200 at 300 checkpoints, 60 at 1,000) and
/// `local_search x 100 / n`, since one evaluation costs in proportion to the path's length and
/// the start is already the safe tour, repaired and polished. plan.json's `generations` and
/// `evaluations` say what ran.
pub fn scaled_for(settings: &Settings, n: usize) -> Settings {
    let mut s = settings.clone();
    if n <= FULL_BUDGET_UP_TO || s.is_paper() {
        return s;
    }
    s.generations = s.generations.min((s.generations * 60 / n).max(50));
    if let Mode::Improved(i) = &mut s.mode {
        i.local_search = i.local_search * FULL_BUDGET_UP_TO as u64 / n as u64;
    }
    s
}

fn run_prepared(
    problem: &Problem,
    settings: &Settings,
    eval: &utility::Evaluator,
    method: Method,
    seed: u64,
    observer: &mut dyn FnMut(&GenerationRecord),
) -> Result<PlanResult, PlanError> {
    let scaled = scaled_for(settings, problem.checkpoints.len());
    let settings = &scaled;
    let clock = std::time::Instant::now();
    let init = init::initial_population(problem, settings, eval, method, seed);
    let initialise_s = clock.elapsed().as_secs_f64();
    let mut rng = substream(seed, stream::GA);
    // Beyond the paper, when f4 counts points (not pieces): a path that is clean on the
    // terrain itself at half a cell (the check the finished path gets) is replaced, in the GA
    // and the searches below, only by one that is clean too; otherwise they learn to graze
    // the ground between the utility's path samples.
    let mut fine = init::FineCheck::new(problem, settings, eval);
    let start_genome = init
        .population
        .iter()
        .fold(None::<&ga::Individual>, |b, i| match b {
            Some(b) if b.utility.fitness >= i.utility.fitness => Some(b),
            _ => Some(i),
        })
        .map(|i| i.genome.clone())
        .unwrap_or_default();
    let out = ga::evolve(
        eval,
        settings,
        init.population,
        init.evaluations,
        init.anchors.as_ref(),
        &mut rng,
        observer,
        &mut |g| fine.clean(eval, g),
    );
    let evolve_s = clock.elapsed().as_secs_f64() - initialise_s;
    let evolved_genome = out.best.clone();
    let local_search = settings.improvements().map_or(0, |i| i.local_search);
    let mut run = Repair {
        problem,
        eval,
        fine,
        anchors: init.anchors.clone(),
        layout: init.layout.clone(),
        safe: init.safe.clone(),
        search: ga::search_steps(eval, problem.terrain),
        local_search,
        ws: utility::Workspace::default(),
        out,
        evaluations: 0,
        repaired: 0,
    };
    let mut steps = Vec::new();
    let mut step_seconds = Vec::new();
    for step in settings.steps() {
        let began = clock.elapsed().as_secs_f64();
        let ran = match step {
            // Run above: the GA needs the initial population's anchors, and `fine` borrows.
            Step::Initialise | Step::Evolve | Step::Report => true,
            Step::Polish => {
                run.polish();
                true
            }
            Step::Detour => run.detour(settings.radius),
            Step::Splice => run.splice(),
        };
        if ran {
            steps.push(step);
            step_seconds.push(match step {
                Step::Initialise => initialise_s,
                Step::Evolve => evolve_s,
                // Measured below.
                Step::Report => 0.0,
                _ => clock.elapsed().as_secs_f64() - began,
            });
        }
    }
    let report_began = clock.elapsed().as_secs_f64();
    let Repair {
        mut out,
        evaluations: local_search_evaluations,
        repaired,
        ..
    } = run;
    out.evaluations += local_search_evaluations;
    // Final report on the terrain itself (not the cache), with a path at <= half a cell.
    let exact = ga::make_evaluator(problem.terrain, &problem.checkpoints, settings, false);
    let mut ws = utility::Workspace::default();
    let start = exact.evaluate(&start_genome, &mut ws);
    let evolved = exact.evaluate(&evolved_genome, &mut ws);
    let utility = exact.evaluate(&out.best, &mut ws);
    let control_points = ws.ctrl.clone();
    // Default mode: the samples the final utility's f4 judged, knots merged (split to half a
    // cell along the same segments); paper mode: the spline resampled at half a cell.
    let path = if exact.knots {
        exact.finished_path(&mut ws, half_cell(problem.terrain))
    } else {
        finished_path(&ws.spline, problem.terrain)
    };
    let (order, unvisited) = visit_order(&problem.checkpoints, &path, settings.radius);
    let min_clearance_conservative = min_clearance(problem.terrain, &path, settings.ceiling);
    let min_clearance = path
        .iter()
        .map(|p| {
            problem
                .terrain
                .height(p[0], p[1])
                .map(|h| settings.ceiling - h)
        })
        .try_fold(f64::INFINITY, |m, c| c.map(|c| m.min(c)));
    if let Some(i) = steps.iter().position(|&s| s == Step::Report) {
        step_seconds[i] = clock.elapsed().as_secs_f64() - report_began;
    }
    Ok(PlanResult {
        method,
        seed,
        order,
        aco_order: init.aco_order,
        control_points,
        inserted: init.inserted + repaired,
        path,
        utility,
        unvisited,
        min_clearance,
        min_clearance_conservative,
        evaluations: out.evaluations,
        local_search_evaluations,
        generations: out.generations,
        history: out.history,
        steps,
        step_seconds,
        start,
        evolved,
    })
}

/// The state the repair steps after the GA ([`Step::Polish`], [`Step::Detour`]) share.
struct Repair<'r, 'p> {
    problem: &'r Problem<'p>,
    eval: &'r utility::Evaluator<'r>,
    fine: init::FineCheck<'r>,
    /// Checkpoint anchors, grown with the inserted points.
    anchors: Option<ga::Anchors>,
    /// Which checkpoint each control point of the best path is (`None`: a free point).
    layout: Vec<Option<usize>>,
    /// The obstacle-aware tour the start was built from, when there is one.
    safe: Option<safe_tour::SafeTour>,
    /// Pattern-search start and smallest step.
    search: (f64, f64),
    /// The pattern-search budget.
    local_search: u64,
    ws: utility::Workspace,
    out: ga::Evolution,
    /// Evaluations spent by the repair steps.
    evaluations: u64,
    /// Control points they inserted.
    repaired: usize,
}

impl Repair<'_, '_> {
    /// [`Step::Polish`]: pattern-search rounds, inserting type-2 centres while collided.
    fn polish(&mut self) {
        let (start, min_step) = self.search;
        let eval = self.eval;
        let budgets = [
            self.local_search / 2,
            self.local_search / 4,
            self.local_search - self.local_search / 2 - self.local_search / 4,
        ];
        for (round, &budget) in budgets.iter().enumerate() {
            let mut accept = self.fine.keeping(eval, &self.out.best);
            self.evaluations += ga::pattern_search(
                eval,
                &mut self.out.best,
                &mut self.out.best_utility,
                self.anchors.as_ref(),
                start,
                min_step,
                budget,
                &mut accept,
            );
            if self.out.best_utility.f4 == 0 || round + 1 == budgets.len() {
                break;
            }
            // Still collided: insert GA_5's type-2 centre into each collided section of the
            // best path itself, then search again (repair rounds).
            let mut ctrl = Vec::new();
            eval.denormalise(&self.out.best, &mut ctrl);
            let sections = init::collided_sections(eval, &ctrl, &mut self.ws);
            self.evaluations += 1;
            let mut new_ctrl = Vec::with_capacity(ctrl.len() + sections.len());
            let mut new_centres = Vec::with_capacity(ctrl.len() + sections.len());
            let mut new_layout = Vec::with_capacity(ctrl.len() + sections.len());
            for (j, p) in ctrl.iter().enumerate() {
                new_ctrl.push(*p);
                new_centres.push(
                    self.anchors
                        .as_ref()
                        .and_then(|a| a.centres.get(j).copied().flatten()),
                );
                new_layout.push(self.layout.get(j).copied().flatten());
                if let Some((_, pts)) = sections.iter().find(|(s, _)| *s == j) {
                    new_ctrl.push(fcm::mean(pts));
                    new_centres.push(None);
                    new_layout.push(None);
                }
            }
            self.layout = new_layout;
            let genome = eval.normalise(&new_ctrl);
            let u = eval.evaluate(&genome, &mut self.ws);
            self.evaluations += 1;
            if let Some(a) = self.anchors.as_mut() {
                a.centres = new_centres;
            }
            self.repaired += new_ctrl.len() - ctrl.len();
            self.out.best = genome;
            self.out.best_utility = u;
        }
    }

    /// [`Step::Detour`]: when the best path still collides, reroute the collided stretches
    /// around the high ground on a grid of safe cells, polish, and keep the result when it is
    /// better. False when the path was clean (the step did not run).
    fn detour(&mut self, radius: f64) -> bool {
        if self.out.best_utility.f4 == 0 {
            return false;
        }
        let (start, min_step) = self.search;
        let eval = self.eval;
        let mut ctrl = Vec::new();
        eval.denormalise(&self.out.best, &mut ctrl);
        // Each anchored point's tag: its normalised centre and its checkpoint.
        let centres: Vec<Option<([f64; 2], usize)>> = match self.anchors.as_ref() {
            Some(a) => (0..ctrl.len())
                .map(|j| {
                    let c = a.centres.get(j).copied().flatten();
                    c.zip(self.layout.get(j).copied().flatten())
                })
                .collect(),
            None => vec![None; ctrl.len()],
        };
        let anchor_radius = self
            .anchors
            .as_ref()
            .map(|a| (a.rx * eval.bounds.width()).min(a.ry * eval.bounds.height()))
            .unwrap_or(0.9 * radius);
        let b = eval.bounds;
        let to_local =
            |(c, _): ([f64; 2], usize)| [b.x_min + c[0] * b.width(), b.y_min + c[1] * b.height()];
        if let Some((new_ctrl, new_centres)) = detour::reroute(
            eval,
            self.problem.terrain,
            &ctrl,
            &centres,
            to_local,
            anchor_radius,
            &mut self.ws,
            &mut self.evaluations,
        ) {
            let mut genome = eval.normalise(&new_ctrl);
            let mut new_anchors = self.anchors.clone();
            let new_layout: Vec<Option<usize>> =
                new_centres.iter().map(|t| t.map(|(_, i)| i)).collect();
            if let Some(a) = new_anchors.as_mut() {
                a.centres = new_centres.iter().map(|t| t.map(|(c, _)| c)).collect();
                a.project(&mut genome);
            }
            let mut u = eval.evaluate(&genome, &mut self.ws);
            self.evaluations += 1;
            let mut accept = self.fine.keeping(eval, &genome);
            self.evaluations += ga::pattern_search(
                eval,
                &mut genome,
                &mut u,
                new_anchors.as_ref(),
                0.25 * start,
                min_step,
                self.local_search,
                &mut accept,
            );
            if u.f < self.out.best_utility.f {
                self.repaired += new_ctrl.len().saturating_sub(ctrl.len());
                self.out.best = genome;
                self.out.best_utility = u;
                self.anchors = new_anchors;
                self.layout = new_layout;
            }
        }
        true
    }

    /// [`Step::Splice`]: when the best path still collides, splice the safe tour's legs into
    /// its collided spans ([`splice::splice`]) and keep the result when it has fewer collided
    /// points. False when the path was clean or there is no safe tour (the step did not run).
    fn splice(&mut self) -> bool {
        let Some(tour) = self.safe.as_ref() else {
            return false;
        };
        let eval = self.eval;
        let mut ctrl = Vec::new();
        eval.denormalise(&self.out.best, &mut ctrl);
        let mut layout = self.layout.clone();
        layout.resize(ctrl.len(), None);
        let before = self.evaluations;
        let Some(s) = splice::splice(
            eval,
            self.problem.terrain,
            tour,
            &self.problem.checkpoints,
            &ctrl,
            &layout,
            self.problem.terrain.cell_size(),
            &mut self.ws,
            &mut self.evaluations,
        ) else {
            // Ran when it evaluated more than the clean check.
            return self.evaluations > before + 1;
        };
        let mut genome = eval.normalise(&s.ctrl);
        let r = self.anchors.as_ref().map(|a| (a.rx, a.ry));
        let anchors = r.map(|(rx, ry)| ga::Anchors {
            centres: s
                .layout
                .iter()
                .map(|l| {
                    l.map(|i| {
                        let g = eval.normalise(&[self.problem.checkpoints[i]]);
                        [g[0], g[1]]
                    })
                })
                .collect(),
            rx,
            ry,
        });
        if let Some(a) = anchors.as_ref() {
            a.project(&mut genome);
        }
        // The keep rule of the splice itself ([`splice::better`]: collided pieces by the
        // terrain's own rule, then unvisited checkpoints, then f), on the anchored result
        // against the path before it.
        let terrain = self.problem.terrain;
        let (_, before_strict) = splice::strict_count(eval, terrain, &ctrl, &mut self.ws);
        let mut projected = Vec::new();
        eval.denormalise(&genome, &mut projected);
        let (_, after_strict) = splice::strict_count(eval, terrain, &projected, &mut self.ws);
        let u = eval.evaluate(&genome, &mut self.ws);
        self.evaluations += 3;
        if splice::better((after_strict, &u), (before_strict, &self.out.best_utility)) {
            self.repaired += s.ctrl.len().saturating_sub(ctrl.len());
            self.out.best = genome;
            self.out.best_utility = u;
            self.anchors = anchors;
            self.layout = s.layout;
        }
        true
    }
}

/// The order in which `path` passes the checkpoints (by the index of each checkpoint's closest
/// path point), and the checkpoints farther than `radius` from the path.
pub fn visit_order(
    checkpoints: &[[f64; 2]],
    path: &[[f64; 2]],
    radius: f64,
) -> (Vec<usize>, Vec<usize>) {
    let n = path.len();
    let mut pos = Vec::with_capacity(checkpoints.len());
    let mut unvisited = Vec::new();
    for (i, c) in checkpoints.iter().enumerate() {
        let mut best = (f64::INFINITY, 0usize);
        for j in 0..n {
            let d2 = utility::seg_dist2(*c, path[j], path[(j + 1) % n]);
            if d2 < best.0 {
                best = (d2, j);
            }
        }
        if best.0.sqrt() > radius {
            unvisited.push(i);
        }
        pos.push((best.1, i));
    }
    pos.sort_by_key(|&(j, i)| (j, i));
    (pos.into_iter().map(|(_, i)| i).collect(), unvisited)
}

/// Smallest `ceiling - max ground` over the segments of the closed `path`
/// ([`Terrain::max_height_on_segment`]); `None` when any segment leaves the terrain.
pub fn min_clearance(terrain: &dyn Terrain, path: &[[f64; 2]], ceiling: f64) -> Option<f64> {
    let n = path.len();
    let mut best = f64::INFINITY;
    for j in 0..n {
        let h = terrain.max_height_on_segment(path[j], path[(j + 1) % n])?;
        best = best.min(ceiling - h);
    }
    Some(best)
}
