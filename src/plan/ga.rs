//! The real-coded genetic algorithm (paper section 2.6, eqs. 16-17; Algorithms 1-5, lines
//! "apply elitism; select; reproduce; mutate; evaluate").
//!
//! * Design vector: the control points in domain-normalised coordinates (`[0, 1]` over the
//!   terrain's bounding box, the paper's positive "units"), `[u0, v0, u1, v1, ...]`. The altitude
//!   is AL for every control point and is not a gene.
//! * Elitism: the best `elites` individuals pass unchanged (and are not re-evaluated).
//! * Proportional fitness scaling: selection probability `fitness_i / sum fitness`, with
//!   `fitness = 1/f`; roulette-wheel selection of a male and a female.
//! * BLX-alpha crossover (eq. 16): each gene of the two children is drawn uniformly from
//!   `[min - alpha I, max + alpha I]`, `I = |x_M - x_F|`.
//! * Vibrational mutation (eq. 17): every `fr` generations every gene of every non-elite
//!   individual becomes `x (1 + beta (0.5 - rand))`.
//! * Genes are kept in `[0, 1]` (the terrain box) after crossover and mutation.
//!
//! All individuals of one population have the same dimension, as in the paper, where the
//! dimension is a property of the method's initial population (40 for GA_2, 44/46/47/53 after
//! insertions). The operators work on any dimension; if two parents ever differ in length the
//! children take the male's length and copy its genes beyond the female's.

use rand::Rng;
use rand_pcg::Pcg64;
use rayon::prelude::*;

use crate::terrain::Terrain;

use super::utility::{Evaluator, GridCache, Heights, Sampling, Workspace};
use super::{GenerationRecord, Settings, Utility};

/// One design and its utility.
#[derive(Debug, Clone)]
pub struct Individual {
    /// Normalised genes.
    pub genome: Vec<f64>,
    /// Its utility (valid after evaluation).
    pub utility: Utility,
}

/// The outcome of [`evolve`].
#[derive(Debug, Clone)]
pub struct Evolution {
    /// Best genome found.
    pub best: Vec<f64>,
    /// Its utility.
    pub best_utility: Utility,
    /// Evaluations including those passed in.
    pub evaluations: u64,
    /// Generations run.
    pub generations: usize,
    /// Best-so-far after each generation.
    pub history: Vec<GenerationRecord>,
}

/// Build the evaluator for a problem: resolves [`Sampling::HalfCell`] and, when `cache` is set
/// (and not in paper mode), resamples the terrain into a [`GridCache`] at its cell size.
pub fn make_evaluator<'a>(
    terrain: &'a dyn Terrain,
    checkpoints: &[[f64; 2]],
    s: &Settings,
    cache: bool,
) -> Evaluator<'a> {
    let cell = terrain.cell_size();
    let sampling = match s.sampling {
        Sampling::HalfCell => Sampling::Spacing((cell * 0.5).max(f64::MIN_POSITIVE)),
        other => other,
    };
    let heights = if cache && !s.paper {
        Heights::Grid(GridCache::new(terrain, cell, 16_000_000))
    } else {
        Heights::Direct(terrain)
    };
    Evaluator {
        heights,
        bounds: terrain.bounds(),
        checkpoints: checkpoints.to_vec(),
        weights: s.weights,
        radius: s.radius,
        ceiling: s.ceiling,
        clearance: s.clearance,
        cos_turn: s.max_turn_deg.to_radians().cos(),
        sampling,
    }
}

/// Evaluate every individual in `pop[from..]` in parallel. Returns the number of evaluations.
pub fn evaluate_all(
    eval: &Evaluator,
    pop: &mut [Individual],
    ws: &mut [Workspace],
    from: usize,
) -> u64 {
    let todo = &mut pop[from..];
    let n = todo.len();
    todo.par_iter_mut()
        .zip(ws[..n].par_iter_mut())
        .for_each(|(ind, w)| ind.utility = eval.evaluate(&ind.genome, w));
    n as u64
}

/// Roulette-wheel selection on proportionally scaled fitness.
pub fn roulette(fitness: &[f64], total: f64, rng: &mut Pcg64) -> usize {
    if !(total.is_finite() && total > 0.0) {
        // Some fitness is infinite (f = 0) or all are zero: pick among the best uniformly.
        let best = fitness.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let c: Vec<usize> = (0..fitness.len()).filter(|&i| fitness[i] >= best).collect();
        return c[rng.random_range(0..c.len())];
    }
    let mut r = rng.random::<f64>() * total;
    for (i, &f) in fitness.iter().enumerate() {
        r -= f;
        if r <= 0.0 {
            return i;
        }
    }
    fitness.len() - 1
}

/// BLX-alpha crossover (eq. 16) of `male` and `female` into `c1`, `c2` (genes clamped to
/// `[0, 1]`).
pub fn blx(
    male: &[f64],
    female: &[f64],
    alpha: f64,
    c1: &mut Vec<f64>,
    c2: &mut Vec<f64>,
    rng: &mut Pcg64,
) {
    c1.clear();
    c2.clear();
    for (j, &m) in male.iter().enumerate() {
        match female.get(j) {
            Some(&f) => {
                let (lo, hi) = if m < f { (m, f) } else { (f, m) };
                let i = hi - lo;
                let (a, b) = (lo - alpha * i, hi + alpha * i);
                c1.push((a + rng.random::<f64>() * (b - a)).clamp(0.0, 1.0));
                c2.push((a + rng.random::<f64>() * (b - a)).clamp(0.0, 1.0));
            }
            None => {
                c1.push(m);
                c2.push(m);
            }
        }
    }
}

/// Vibrational mutation (eq. 17): `x <- x (1 + beta (0.5 - rand))`, clamped to `[0, 1]`.
pub fn vibrate(genome: &mut [f64], beta: f64, rng: &mut Pcg64) {
    for x in genome.iter_mut() {
        *x = (*x * (1.0 + beta * (0.5 - rng.random::<f64>()))).clamp(0.0, 1.0);
    }
}

fn best_index(pop: &[Individual]) -> usize {
    let mut b = 0;
    for (i, ind) in pop.iter().enumerate() {
        if ind.utility.fitness > pop[b].utility.fitness {
            b = i;
        }
    }
    b
}

/// Run the GA from an already evaluated population. `evaluations` counts what was spent
/// before (initial population, baseline checks).
pub fn evolve(
    eval: &Evaluator,
    s: &Settings,
    mut pop: Vec<Individual>,
    evaluations: u64,
    rng: &mut Pcg64,
    observer: &mut dyn FnMut(&GenerationRecord),
) -> Evolution {
    let p = pop.len();
    let elites = s.elites.min(p.saturating_sub(1));
    let mut evals = evaluations;
    let mut ws = vec![Workspace::default(); p];
    let mut history = Vec::with_capacity(s.generations + 1);
    let mut bi = best_index(&pop);
    let mut best = pop[bi].clone();
    let rec = GenerationRecord {
        generation: 0,
        evaluations: evals,
        best_fitness: best.utility.fitness,
    };
    observer(&rec);
    history.push(rec);
    let mut next: Vec<Individual> = pop.clone();
    let mut fitness = vec![0.0; p];
    let mut order: Vec<usize> = (0..p).collect();
    let mut stall = 0usize;
    let mut generations = 0;
    let (mut c1, mut c2) = (Vec::new(), Vec::new());
    for g in 1..=s.generations {
        generations = g;
        // Elitism: the best `elites` individuals first.
        order.sort_by(|&a, &b| pop[b].utility.fitness.total_cmp(&pop[a].utility.fitness));
        for k in 0..elites {
            next[k].genome.clone_from(&pop[order[k]].genome);
            next[k].utility = pop[order[k]].utility;
        }
        // Proportional scaling + roulette; BLX-alpha children fill the rest.
        for (f, ind) in fitness.iter_mut().zip(&pop) {
            *f = ind.utility.fitness;
        }
        let total: f64 = fitness.iter().sum();
        let mut k = elites;
        while k < p {
            let m = roulette(&fitness, total, rng);
            let f = roulette(&fitness, total, rng);
            blx(
                &pop[m].genome,
                &pop[f].genome,
                s.blx_alpha,
                &mut c1,
                &mut c2,
                rng,
            );
            next[k].genome.clone_from(&c1);
            k += 1;
            if k < p {
                next[k].genome.clone_from(&c2);
                k += 1;
            }
        }
        // eq. 17: vibrational mutation when g = n * fr.
        if g % s.mutation_every == 0 {
            for ind in next[elites..].iter_mut() {
                vibrate(&mut ind.genome, s.mutation_amplitude, rng);
            }
        }
        evals += evaluate_all(eval, &mut next, &mut ws, elites);
        std::mem::swap(&mut pop, &mut next);
        bi = best_index(&pop);
        if pop[bi].utility.fitness > best.utility.fitness {
            best.genome.clone_from(&pop[bi].genome);
            best.utility = pop[bi].utility;
            stall = 0;
        } else {
            stall += 1;
        }
        let rec = GenerationRecord {
            generation: g,
            evaluations: evals,
            best_fitness: best.utility.fitness,
        };
        observer(&rec);
        history.push(rec);
        if let Some(limit) = s.stall_generations.filter(|_| !s.paper) {
            if best.utility.feasible() && stall >= limit {
                break;
            }
        }
    }
    Evolution {
        best: best.genome,
        best_utility: best.utility,
        evaluations: evals,
        generations,
        history,
    }
}
