//! The real-coded genetic algorithm (paper section 2.6, eqs. 16-17; Algorithms 1-5, lines
//! "apply elitism; select; reproduce; mutate; evaluate").
//!
//! * Design vector: the control points in domain-normalised coordinates (`[0, 1]` over the
//!   terrain's bounding box, the paper's positive "units"), `[u0, v0, u1, v1, ...]`. The altitude
//!   is AL for every control point and is not a gene.
//! * Elitism: the best `elites` individuals pass unchanged (and are not re-evaluated); in
//!   paper mode the first elite is the best so far (eq. 17 vibrates the elites too).
//! * Proportional fitness scaling: selection probability `fitness_i / sum fitness`, with
//!   `fitness = 1/f`; roulette-wheel selection of a male and a female.
//! * BLX-alpha crossover (eq. 16): each gene of the two children is drawn uniformly from
//!   `[min - alpha I, max + alpha I]`, `I = |x_M - x_F|`.
//! * Vibrational mutation (eq. 17): every `fr` generations every gene of every individual
//!   (paper mode: i = 1..p, the elites too, which are then evaluated again; default mode:
//!   every non-elite individual) becomes `x (1 + beta (0.5 - rand))`.
//! * Genes are kept in `[0, 1]` (the terrain box) after crossover and mutation.
//!
//! All individuals of one population have the same dimension, as in the paper, where the
//! dimension is a property of the method's initial population (40 for GA_2, 44/46/47/53 after
//! insertions). The operators work on any dimension; if two parents ever differ in length the
//! children take the male's length and copy its genes beyond the female's.

use rand::Rng;
use rand_pcg::Pcg64;
use rayon::prelude::*;

use crate::terrain::{Rect, Terrain};

use super::utility::{CellMaxGrid, Evaluator, GridCache, Heights, Sampling, Workspace};
use super::{GenerationRecord, Settings, Utility};

/// Relative fitness gain below which a feasible run counts as stalled (early stop): 0.1% over
/// the stall window. (1e-4 until the default-mode GA started improving on its start: then
/// runs on long paths went on for 600-1000 generations for the last 0.03% of f; measured on
/// 9 DEM cases, BENCHMARKS.md "GA gain".)
pub const STALL_GAIN: f64 = 1e-3;

/// Checkpoint anchoring (an improvement beyond the paper, off in paper mode): the control
/// point of each checkpoint may move only within the camera radius of it, so the path, which
/// passes through its control points, always visits every checkpoint (f2 = 0 by construction).
/// Coordinates are normalised; the disk of radius `Rc` is an ellipse with semi-axes `rx`, `ry`.
#[derive(Debug, Clone, PartialEq)]
pub struct Anchors {
    /// Per control point: its checkpoint's normalised position, or `None` for a free point.
    pub centres: Vec<Option<[f64; 2]>>,
    /// Allowed normalised offset along x (0.9 Rc / width: a margin for the discretised path).
    pub rx: f64,
    /// Allowed normalised offset along y (0.9 Rc / height).
    pub ry: f64,
}

impl Anchors {
    /// Move every anchored control point of `genome` back into its disk.
    pub fn project(&self, genome: &mut [f64]) {
        for (g, c) in genome.chunks_exact_mut(2).zip(&self.centres) {
            let Some(c) = c else { continue };
            if self.rx <= 0.0 || self.ry <= 0.0 {
                g[0] = c[0];
                g[1] = c[1];
                continue;
            }
            let dx = (g[0] - c[0]) / self.rx;
            let dy = (g[1] - c[1]) / self.ry;
            let r = (dx * dx + dy * dy).sqrt();
            if r > 1.0 {
                g[0] = c[0] + dx / r * self.rx;
                g[1] = c[1] + dy / r * self.ry;
            }
        }
    }
}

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
    make_evaluator_on(None, terrain, checkpoints, s, cache)
}

/// [`make_evaluator`] whose caches are cut from `lattice` where they can be (the sorties of one
/// plan share one; [`super::cache::CellMaxLattice`]).
pub fn make_evaluator_on<'a>(
    lattice: Option<&'a super::cache::CellMaxLattice>,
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
    let bounds = domain(terrain, checkpoints, s);
    let region = cache_region(bounds);
    let improved = s.improvements();
    let conservative = improved.is_some_and(|i| i.conservative);
    let heights = if improved.is_some() && !terrain.continuous() {
        // Vertical walls (urban prisms): judge every path piece exactly against the walls.
        // A point count lets the optimiser graze a wall between its samples, and a resampled
        // cache makes walls lean; either passes paths that other samples of the same curve
        // find inside a building. With the cache, pieces far from tall walls are cleared by
        // a grid of per-cell maxima without the exact test.
        if cache {
            Heights::Screened(
                CellMaxGrid::new_from(lattice, terrain, region, 0.5 * cell, 4_000_000),
                terrain,
            )
        } else {
            Heights::Segments(terrain)
        }
    } else if cache && improved.is_some() {
        if conservative {
            // Half a cell, as fine as the path samples: each piece touches at most four cache
            // cells, each holding the highest post of the DEM cells it meets.
            Heights::CellMax(CellMaxGrid::new_from(
                lattice,
                terrain,
                region,
                0.5 * cell,
                4_000_000,
            ))
        } else {
            // On the terrain's own posts when it is a grid aligned with the local axes (the
            // Bezier surfaces): the cache is the terrain. Otherwise a quarter cell:
            // re-interpolating a bilinear DEM this finely stays within a small fraction of
            // its post differences of the terrain itself.
            let aligned = terrain.post_origin().is_some();
            let step = if aligned { cell } else { 0.25 * cell };
            Heights::Grid(GridCache::new(terrain, region, step, 4_000_000, aligned))
        }
    } else if conservative {
        Heights::Segments(terrain)
    } else {
        Heights::Direct(terrain)
    };
    Evaluator {
        heights,
        bounds,
        checkpoints: checkpoints.to_vec(),
        weights: [
            s.weights[0] / s.length_unit,
            s.weights[1],
            s.weights[2] / s.length_unit,
            s.weights[3],
            s.weights[4],
        ],
        radius: s.radius,
        ceiling: s.ceiling,
        clearance: s.clearance,
        cos_turn: s.max_turn_deg.to_radians().cos(),
        turns_from: usize::from(s.is_paper()),
        sampling,
        knots: improved.is_some(),
        safe: Default::default(),
        lattice,
    }
}

/// The region the evaluator's terrain caches cover: the design box `bounds` ([`domain`]) plus a
/// margin of a tenth of its size on every side, for spline overshoot.
pub fn cache_region(bounds: Rect) -> Rect {
    let (mx, my) = (0.1 * bounds.width(), 0.1 * bounds.height());
    Rect {
        x_min: bounds.x_min - mx,
        y_min: bounds.y_min - my,
        x_max: bounds.x_max + mx,
        y_max: bounds.y_max + my,
    }
}

/// Whether [`make_evaluator`] with its terrain cache on holds a grid of cell maxima
/// ([`Heights::CellMax`], or [`Heights::Screened`] on terrain with walls), the grid a
/// [`super::cache::CellMaxLattice`] can serve.
pub fn caches_cell_maxima(terrain: &dyn Terrain, s: &Settings) -> bool {
    s.improvements()
        .is_some_and(|i| i.terrain_cache && (i.conservative || !terrain.continuous()))
}

/// The design box the genes are normalised over. Paper mode: the terrain's bounding box (the
/// paper's eq. 24 draws from the terrain's bounds). Otherwise the checkpoints' bounding box
/// grown by a quarter of its size (at least 20 terrain cells) on every side, clipped to the
/// terrain, so a large DEM around a small survey does not dilute the search; `s.domain`
/// instead when given (clipped to the terrain).
pub fn domain(terrain: &dyn Terrain, checkpoints: &[[f64; 2]], s: &Settings) -> Rect {
    let tb = terrain.bounds();
    if s.is_paper() || checkpoints.is_empty() {
        return tb;
    }
    if let Some(d) = s.domain {
        let r = Rect {
            x_min: d.x_min.max(tb.x_min),
            y_min: d.y_min.max(tb.y_min),
            x_max: d.x_max.min(tb.x_max),
            y_max: d.y_max.min(tb.y_max),
        };
        if r.width() > 0.0 && r.height() > 0.0 {
            return r;
        }
    }
    let mut b = Rect {
        x_min: f64::INFINITY,
        y_min: f64::INFINITY,
        x_max: f64::NEG_INFINITY,
        y_max: f64::NEG_INFINITY,
    };
    for c in checkpoints {
        b.x_min = b.x_min.min(c[0]);
        b.y_min = b.y_min.min(c[1]);
        b.x_max = b.x_max.max(c[0]);
        b.y_max = b.y_max.max(c[1]);
    }
    let m = (0.25 * b.width().max(b.height())).max(20.0 * terrain.cell_size());
    let r = Rect {
        x_min: (b.x_min - m).max(tb.x_min),
        y_min: (b.y_min - m).max(tb.y_min),
        x_max: (b.x_max + m).min(tb.x_max),
        y_max: (b.y_max + m).min(tb.y_max),
    };
    if r.width() > 0.0 && r.height() > 0.0 {
        r
    } else {
        tb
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

/// Default-mode mutation (beyond the paper; off in paper mode, which keeps eq. 17).
///
/// The paper's vibration `x (1 + beta (0.5 - rand))` moves every coordinate by up to
/// `beta / 2` of its own value, in units of the design box: on a DEM survey box tens of
/// kilometres wide that is kilometres for every control point at once, far beyond the camera
/// radius, so every such child of a good start collides or doubles its length and the
/// best-so-far never changes. This operator works at the scale of the problem's slack instead:
/// every child moves a few control points (1 to 3, each with probability 1/2 dragging its two
/// neighbours half as far, so a run of the path shifts together) by a Gaussian step `sigma`
/// in local units. `sigma` starts at `beta Rc` (`--mutation-amplitude`, 0.5: half the camera
/// radius, the slack a checkpoint gives) and follows the 1/5 success rule (Rechenberg): when
/// more than a fifth of a generation's children beat their better parent it grows by `ADAPT`,
/// otherwise it shrinks by `ADAPT^(1/4)`, within `[spacing / 4, Rc]` (spacing: the path
/// samples' distance, half a DEM cell). Every step draws from the GA's one stream. Parents
/// are chosen by binary tournaments ([`tournament`]). The initial population around the start
/// is drawn with the same operator ([`super::init`]).
#[derive(Debug, Clone)]
pub struct LocalMutation {
    /// The current step, local units.
    pub sigma: f64,
    min: f64,
    max: f64,
    /// 1 / width, 1 / height of the design box (local units to genes).
    sx: f64,
    sy: f64,
}

/// The 1/5 rule's growth factor per generation.
const ADAPT: f64 = 1.5;

impl LocalMutation {
    /// The operator for `eval`'s design box and camera radius, first step `beta Rc`.
    pub fn new(eval: &Evaluator, beta: f64) -> Self {
        let b = eval.bounds;
        let side = b.width().max(b.height());
        let spacing = match eval.sampling {
            Sampling::Spacing(d) if d.is_finite() && d > 0.0 => d,
            _ => 1e-3 * side,
        };
        let base = if eval.radius > 0.0 {
            eval.radius
        } else {
            0.01 * side
        };
        let min = (0.25 * spacing).min(0.5 * base);
        LocalMutation {
            sigma: (beta * base).clamp(min, base),
            min,
            max: base,
            sx: 1.0 / b.width(),
            sy: 1.0 / b.height(),
        }
    }

    /// Move a few control points of `genome` (genes clamped to `[0, 1]`).
    pub fn mutate(&self, genome: &mut [f64], rng: &mut Pcg64) {
        let n = genome.len() / 2;
        if n == 0 {
            return;
        }
        let moves = rng.random_range(1..=3usize).min(n);
        for _ in 0..moves {
            let j = rng.random_range(0..n);
            let (dx, dy) = (gauss(rng) * self.sigma, gauss(rng) * self.sigma);
            self.shift(genome, j, dx, dy);
            if n >= 3 && rng.random::<f64>() < 0.5 {
                self.shift(genome, (j + n - 1) % n, 0.5 * dx, 0.5 * dy);
                self.shift(genome, (j + 1) % n, 0.5 * dx, 0.5 * dy);
            }
        }
    }

    fn shift(&self, genome: &mut [f64], j: usize, dx: f64, dy: f64) {
        genome[2 * j] = (genome[2 * j] + dx * self.sx).clamp(0.0, 1.0);
        genome[2 * j + 1] = (genome[2 * j + 1] + dy * self.sy).clamp(0.0, 1.0);
    }

    /// The 1/5 success rule after a generation with `wins` of `children` better than their
    /// better parent.
    pub fn adapt(&mut self, wins: usize, children: usize) {
        if children == 0 {
            return;
        }
        if 5 * wins > children {
            self.sigma *= ADAPT;
        } else {
            self.sigma /= ADAPT.powf(0.25);
        }
        self.sigma = self.sigma.clamp(self.min, self.max);
    }
}

/// Binary tournament: the better (smaller f) of two individuals drawn uniformly.
pub fn tournament(pop: &[Individual], rng: &mut Pcg64) -> usize {
    let a = rng.random_range(0..pop.len());
    let b = rng.random_range(0..pop.len());
    if pop[b].utility.f < pop[a].utility.f {
        b
    } else {
        a
    }
}

/// A standard normal draw (Box-Muller, one of the pair).
fn gauss(rng: &mut Pcg64) -> f64 {
    let u1 = 1.0 - rng.random::<f64>();
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The first individual vibrational mutation applies to: 0 in paper mode (eq. 17's
/// i = 1..p, the whole population), `elites` otherwise (the elites pass unmutated).
pub fn vibration_start(s: &Settings, elites: usize) -> usize {
    if s.is_paper() {
        0
    } else {
        elites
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

/// Run the GA from an already evaluated population. Once the best-so-far path passes `gate`
/// (the planner's check on the terrain itself, beyond the paper; `|_| true` keeps the paper's
/// rule), a better path replaces it only if it passes too. `evaluations` counts what was spent
/// before (initial population, baseline checks).
#[allow(clippy::too_many_arguments)]
pub fn evolve(
    eval: &Evaluator,
    s: &Settings,
    mut pop: Vec<Individual>,
    evaluations: u64,
    anchors: Option<&Anchors>,
    rng: &mut Pcg64,
    observer: &mut dyn FnMut(&GenerationRecord),
    gate: &mut dyn FnMut(&[f64]) -> bool,
) -> Evolution {
    let p = pop.len();
    let elites = s.elites.min(p.saturating_sub(1));
    let mut evals = evaluations;
    let mut ws = vec![Workspace::default(); p];
    let mut history = Vec::with_capacity(s.generations + 1);
    let mut bi = best_index(&pop);
    let mut best = pop[bi].clone();
    // Once the best-so-far passes `gate`, only paths that pass it replace it.
    let mut best_gated = gate(&best.genome);
    let mut refused = f64::NAN;
    let rec = GenerationRecord {
        generation: 0,
        evaluations: evals,
        best_fitness: best.utility.fitness,
        best_length: best.utility.f1,
        best_collided: best.utility.f4,
    };
    observer(&rec);
    history.push(rec);
    let mut next: Vec<Individual> = pop.clone();
    let mut fitness = vec![0.0; p];
    let mut order: Vec<usize> = (0..p).collect();
    let mut generations = 0;
    let (mut c1, mut c2) = (Vec::new(), Vec::new());
    let mut local = (!s.is_paper()).then(|| LocalMutation::new(eval, s.mutation_amplitude));
    let mut parent_f = vec![f64::INFINITY; p];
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
        // Paper mode: the elite is the best so far (issue 15.2's reading of "elitism is applied
        // in each generation to make sure that the population is on the right path"): eq. 17
        // vibrates the whole population, elites included, so the population's own best after
        // a vibration is a mutated copy; without this the best path left the population every
        // `fr` generations and the GA restarted from noise (docs/experiment.md).
        if s.is_paper() && elites > 0 {
            next[0].genome.clone_from(&best.genome);
            next[0].utility = best.utility;
        }
        let mut k = elites;
        while k < p {
            // Default mode: binary tournaments (the roulette on 1/f barely prefers a path
            // 1% shorter, and every collided child keeps half a good one's chance).
            let (m, f) = if local.is_some() {
                (tournament(&pop, rng), tournament(&pop, rng))
            } else {
                (
                    roulette(&fitness, total, rng),
                    roulette(&fitness, total, rng),
                )
            };
            blx(
                &pop[m].genome,
                &pop[f].genome,
                s.blx_alpha,
                &mut c1,
                &mut c2,
                rng,
            );
            let pf = pop[m].utility.f.min(pop[f].utility.f);
            next[k].genome.clone_from(&c1);
            parent_f[k] = pf;
            k += 1;
            if k < p {
                next[k].genome.clone_from(&c2);
                parent_f[k] = pf;
                k += 1;
            }
        }
        // eq. 17: vibrational mutation when g = n * fr. Paper mode: on the whole population
        // (i = 1..p, elites included; the best-so-far is kept aside in `best`), so every
        // individual is evaluated again. Default mode: the elites pass unmutated.
        let mut from = elites;
        // Default mode: every child gets the local mutation instead ([`LocalMutation`]).
        if let Some(lm) = local.as_mut() {
            for ind in next[elites..].iter_mut() {
                lm.mutate(&mut ind.genome, rng);
            }
        } else if g % s.mutation_every == 0 {
            let first = vibration_start(s, elites);
            for ind in next[first..].iter_mut() {
                vibrate(&mut ind.genome, s.mutation_amplitude, rng);
            }
            from = first;
        }
        if let Some(a) = anchors {
            for ind in next[elites..].iter_mut() {
                a.project(&mut ind.genome);
            }
        }
        evals += evaluate_all(eval, &mut next, &mut ws, from);
        if let Some(lm) = local.as_mut() {
            let wins = next[elites..]
                .iter()
                .zip(&parent_f[elites..])
                .filter(|(c, &pf)| c.utility.f < pf)
                .count();
            lm.adapt(wins, p - elites);
        }
        std::mem::swap(&mut pop, &mut next);
        bi = best_index(&pop);
        let f = pop[bi].utility.fitness;
        // (An elite the gate refused is carried over unchanged: not asked again.)
        if f > best.utility.fitness && f.to_bits() != refused.to_bits() {
            if !best_gated || gate(&pop[bi].genome) {
                best.genome.clone_from(&pop[bi].genome);
                best.utility = pop[bi].utility;
                best_gated = best_gated || gate(&best.genome);
            } else {
                refused = f;
            }
        }
        let rec = GenerationRecord {
            generation: g,
            evaluations: evals,
            best_fitness: best.utility.fitness,
            best_length: best.utility.f1,
            best_collided: best.utility.f4,
        };
        observer(&rec);
        history.push(rec);
        if let Some(limit) = s.improvements().and_then(|i| i.stall_generations) {
            // Stalled: feasible, and less than STALL_GAIN relative gain over `limit` generations.
            if best.utility.feasible() && g >= limit {
                let then = history[history.len() - 1 - limit].best_fitness;
                if best.utility.fitness <= then * (1.0 + STALL_GAIN) {
                    break;
                }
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

/// The pattern search's first and smallest steps, in local units: 2% of the design box's
/// longer side, and half a terrain cell.
pub fn search_steps(eval: &Evaluator, terrain: &dyn Terrain) -> (f64, f64) {
    let b = eval.bounds;
    (0.02 * b.width().max(b.height()), 0.5 * terrain.cell_size())
}

/// Pattern search on the best genome (an improvement beyond the paper, default mode only):
/// every control point in turn tries moves of `step` along +-x and +-y (in local units,
/// anchored points staying in their disks); an improving move is kept. The step starts at
/// `start` and halves down to `min_step`; an improving move is taken only when
/// `accept(genome)` holds too (`&mut |_| true` for none). Stops after `budget` evaluations.
/// Returns the number of evaluations spent.
#[allow(clippy::too_many_arguments)]
pub fn pattern_search(
    eval: &Evaluator,
    best: &mut Vec<f64>,
    best_u: &mut Utility,
    anchors: Option<&Anchors>,
    start: f64,
    min_step: f64,
    budget: u64,
    accept: &mut dyn FnMut(&[f64]) -> bool,
) -> u64 {
    let mut ws = Workspace::default();
    let mut used = 0u64;
    let (sx, sy) = (1.0 / eval.bounds.width(), 1.0 / eval.bounds.height());
    let mut step = start;
    let mut trial = best.clone();
    while step >= min_step && used < budget {
        let mut improved = false;
        for k in 0..best.len() / 2 {
            for (dx, dy) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
                if used >= budget {
                    break;
                }
                trial.clone_from(best);
                trial[2 * k] = (trial[2 * k] + dx * step * sx).clamp(0.0, 1.0);
                trial[2 * k + 1] = (trial[2 * k + 1] + dy * step * sy).clamp(0.0, 1.0);
                if let Some(a) = anchors {
                    a.project(&mut trial);
                }
                let u = eval.evaluate(&trial, &mut ws);
                used += 1;
                if u.f < best_u.f && accept(&trial) {
                    best.clone_from(&trial);
                    *best_u = u;
                    improved = true;
                }
            }
        }
        if !improved {
            step *= 0.5;
        }
    }
    used
}
