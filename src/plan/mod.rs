//! The enhanced genetic algorithm of Pehlivanoglu & Pehlivanoglu (2021).
//!
//! STATUS: interface skeleton; the planner work fills it in (issue 3). The names here
//! (`Problem`, `Settings`, `Method`, `PlanResult`, `Utility`, `GenerationRecord`, `run`) are used
//! by the experiment and the mission builder; extend them, do not rename them.

use crate::terrain::Terrain;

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

/// Utility terms (paper eqs. 18-23) and the reported fitness 1/f.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Utility {
    /// Weighted sum f = sum a_i f_i.
    pub f: f64,
    /// Path length.
    pub f1: f64,
    /// Checkpoints farther than Rc from the path.
    pub f2: f64,
    /// Summed distance of those checkpoints.
    pub f3: f64,
    /// Path points with clearance below Sd.
    pub f4: f64,
    /// Turns sharper than theta_S.
    pub f5: f64,
    /// 1 / f.
    pub fitness: f64,
}

/// Settings of one run (defaults from the paper's Table 2 unless stated).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Settings {
    /// Population size.
    pub population: usize,
    /// Generations.
    pub generations: usize,
    /// Weights a1..a5.
    pub weights: [f64; 5],
    /// Camera radius Rc.
    pub radius: f64,
    /// Safe distance Sd.
    pub clearance: f64,
    /// Turn limit theta_S, degrees.
    pub max_turn_deg: f64,
    /// Flight altitude / altitude limit AL.
    pub ceiling: f64,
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
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GenerationRecord {
    /// Generation number (0 = initial population).
    pub generation: usize,
    /// Utility evaluations so far.
    pub evaluations: u64,
    /// Best fitness (1/f) so far.
    pub best_fitness: f64,
}

/// The outcome of a run.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct PlanResult {
    /// Method used.
    pub method: Method,
    /// Seed used.
    pub seed: u64,
    /// Checkpoint tour (indices into `Problem::checkpoints`).
    pub order: Vec<usize>,
    /// Final control points (local coordinates; altitude is the ceiling).
    pub control_points: Vec<[f64; 2]>,
    /// Final closed spline sampled densely (local coordinates; last point does not repeat the first).
    pub path: Vec<[f64; 2]>,
    /// Utility of the best individual.
    pub utility: Utility,
    /// Utility evaluations.
    pub evaluations: u64,
    /// Generations run.
    pub generations: usize,
    /// Convergence history.
    pub history: Vec<GenerationRecord>,
}

/// Planning errors (infeasible input and the like).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlanError {
    /// The problem cannot be planned as given.
    #[error("{0}")]
    Infeasible(String),
}

/// Run the planner.
pub fn run(
    _problem: &Problem,
    _method: Method,
    _seed: u64,
    _observer: &mut dyn FnMut(&GenerationRecord),
) -> Result<PlanResult, PlanError> {
    todo!("planner work")
}
