//! Initial populations GA_1..GA_5 (paper section 3, eqs. 24-27 and 34-36, Algorithms 1-5).
//!
//! Every ACO-based population (GA_2..GA_5) is hybrid, as the paper prefers: individual 0 is the
//! baseline design itself (the solid line of the paper's Fig. 5(b)), the others are the baseline
//! with multiplicative noise `x (1 + amp (0.5 - rand))` on every normalised coordinate.
//!
//! Baselines:
//! * GA_1 (eq. 24): none; `d` uniformly random control points in the terrain box.
//! * GA_2 (eq. 25): the checkpoints in Ant System order.
//! * GA_3 (eq. 34): the GA_2 baseline where, for every collided section of its spline (the piece
//!   between control points j and j+1 holding path points with `AL - terrain < Sd`), the Voronoi
//!   vertex closest to the centroid of that section's collided points is inserted as the new
//!   control point j+1. The Voronoi sites are the FCM centres (eq. 28, m = 2, `nc` clusters) of
//!   the terrain posts above AL (filter, eqs. 26-27).
//! * GA_4 (eq. 35): the same, inserting the closest FCM centre itself (type-1 centre).
//! * GA_5 (eq. 36): the same, inserting the FCM centre of the section's own collided points
//!   (type-2 centre; one cluster per section, so the centre is their mean).
//!
//! The dimension grows by one per collided section; the checkpoints stay in the design vector.

use rand::Rng;

use super::fcm::fcm;
use super::ga::Individual;
use super::utility::{Evaluator, Workspace};
use super::voronoi::voronoi_vertices;
use super::{aco, stream, substream, Method, Problem, Settings, Utility};

/// An initial population and what building it cost.
#[derive(Debug, Clone)]
pub struct Initial {
    /// Evaluated individuals.
    pub population: Vec<Individual>,
    /// Evaluations spent (population plus baseline collision checks).
    pub evaluations: u64,
    /// The Ant System tour (empty for GA_1).
    pub aco_order: Vec<usize>,
    /// Control points inserted into the baseline.
    pub inserted: usize,
    /// The baseline control points (local coordinates; empty for GA_1).
    pub baseline: Vec<[f64; 2]>,
}

/// The collided points of each section of the closed spline through `ctrl`, grouped by the index
/// of the control point that starts the section. Costs one evaluation.
pub fn collided_sections(
    eval: &Evaluator,
    ctrl: &[[f64; 2]],
    ws: &mut Workspace,
) -> Vec<(usize, Vec<[f64; 2]>)> {
    eval.evaluate_points(ctrl, ws);
    let src = ws.spline.source_indices().to_vec();
    let mut out: Vec<(usize, Vec<[f64; 2]>)> = Vec::new();
    for k in 0..ws.path.len() {
        if !ws.hit[k] {
            continue;
        }
        let j = src.get(ws.piece[k] as usize).copied().unwrap_or(0);
        match out.iter_mut().find(|(s, _)| *s == j) {
            Some((_, v)) => v.push(ws.path[k]),
            None => out.push((j, vec![ws.path[k]])),
        }
    }
    out.sort_by_key(|(j, _)| *j);
    out
}

/// Insert one point per collided section of the baseline, chosen by `pick` from that
/// section's collided points. Returns the new control points and the number inserted.
pub fn insert_per_section(
    eval: &Evaluator,
    baseline: &[[f64; 2]],
    ws: &mut Workspace,
    mut pick: impl FnMut(&[[f64; 2]]) -> Option<[f64; 2]>,
) -> (Vec<[f64; 2]>, usize) {
    let sections = collided_sections(eval, baseline, ws);
    let mut out = Vec::with_capacity(baseline.len() + sections.len());
    let mut inserted = 0;
    for (j, p) in baseline.iter().enumerate() {
        out.push(*p);
        if let Some((_, pts)) = sections.iter().find(|(s, _)| *s == j) {
            if let Some(q) = pick(pts) {
                out.push(q);
                inserted += 1;
            }
        }
    }
    (out, inserted)
}

fn nearest(points: &[[f64; 2]], to: [f64; 2]) -> Option<[f64; 2]> {
    points
        .iter()
        .copied()
        .min_by(|a, b| d2(*a, to).total_cmp(&d2(*b, to)))
}

fn d2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

/// Terrain posts above the filter height (eq. 27: `x_s3 > AL`; outside paper mode the filter is
/// `x_s3 > AL - Sd`, matching what eq. 22 counts as collided).
pub fn danger_points(problem: &Problem, s: &Settings) -> Vec<[f64; 2]> {
    let limit = if s.paper {
        s.ceiling
    } else {
        s.ceiling - s.clearance
    };
    problem
        .terrain
        .grid_points(s.terrain_points)
        .into_iter()
        .filter(|p| p[2] > limit)
        .map(|p| [p[0], p[1]])
        .collect()
}

/// Build and evaluate the initial population of `method`.
pub fn initial_population(
    problem: &Problem,
    s: &Settings,
    eval: &Evaluator,
    method: Method,
    seed: u64,
) -> Initial {
    let mut rng = substream(seed, stream::INIT);
    let mut ws = Workspace::default();
    let mut evaluations = 0u64;
    let p = s.population;
    if method == Method::Ga1 {
        // eq. 24: uniformly random control points in the terrain box.
        let d = s.ga1_dimension.unwrap_or(problem.checkpoints.len());
        let population = (0..p)
            .map(|_| Individual {
                genome: (0..2 * d).map(|_| rng.random::<f64>()).collect(),
                utility: Utility::default(),
            })
            .collect();
        return finish(eval, population, evaluations, Vec::new(), 0, Vec::new());
    }
    let mut aco_rng = substream(seed, stream::ACO);
    let order = aco::order(&problem.checkpoints, &s.aco, &mut aco_rng);
    let tour: Vec<[f64; 2]> = order.iter().map(|&i| problem.checkpoints[i]).collect();
    let (baseline, inserted) = match method {
        Method::Ga1 | Method::Ga2 => (tour, 0),
        Method::Ga3 | Method::Ga4 => {
            let mut fcm_rng = substream(seed, stream::FCM);
            let danger = danger_points(problem, s);
            let centres = fcm(&danger, s.clusters, 2.0, 200, &mut fcm_rng);
            let candidates = if method == Method::Ga3 {
                let b = problem.terrain.bounds();
                voronoi_vertices(&centres)
                    .into_iter()
                    .filter(|v| b.contains(v[0], v[1]))
                    .collect()
            } else {
                centres
            };
            evaluations += 1;
            insert_per_section(eval, &tour, &mut ws, |pts| {
                nearest(&candidates, super::fcm::mean(pts))
            })
        }
        Method::Ga5 => {
            let mut fcm_rng = substream(seed, stream::FCM);
            evaluations += 1;
            insert_per_section(eval, &tour, &mut ws, |pts| {
                fcm(pts, 1, 2.0, 100, &mut fcm_rng).first().copied()
            })
        }
    };
    let base_genome = eval.normalise(&baseline);
    let mut population = Vec::with_capacity(p);
    population.push(Individual {
        genome: base_genome.clone(),
        utility: Utility::default(),
    });
    while population.len() < p {
        // eqs. 25, 34-36: x (1 + amp (0.5 - rand)), in normalised coordinates.
        let genome = base_genome
            .iter()
            .map(|&x| (x * (1.0 + s.init_amplitude * (0.5 - rng.random::<f64>()))).clamp(0.0, 1.0))
            .collect();
        population.push(Individual {
            genome,
            utility: Utility::default(),
        });
    }
    finish(eval, population, evaluations, order, inserted, baseline)
}

fn finish(
    eval: &Evaluator,
    mut population: Vec<Individual>,
    evaluations: u64,
    aco_order: Vec<usize>,
    inserted: usize,
    baseline: Vec<[f64; 2]>,
) -> Initial {
    let mut ws = vec![Workspace::default(); population.len()];
    let n = super::ga::evaluate_all(eval, &mut population, &mut ws, 0);
    Initial {
        population,
        evaluations: evaluations + n,
        aco_order,
        inserted,
        baseline,
    }
}
