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
use super::{aco, stream, substream, AcoSettings, Method, Problem, Settings, Utility};
use crate::terrain::Rect;

/// GA_5's start from [`super::safe_tour::use_slack`]: points and what each is.
type Slackened = (Vec<[f64; 2]>, Vec<Option<usize>>);

/// How far (x Rc) [`super::safe_tour::use_slack`] may move a checkpoint's point of GA_5's
/// start from the checkpoint (inside the GA's anchor radius, 0.9 Rc).
pub const SLACK_RC: f64 = 0.8;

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
    /// For each baseline control point, the checkpoint it is (`None` for inserted points).
    pub layout: Vec<Option<usize>>,
    /// The checkpoint anchoring used (default mode, ACO-based methods).
    pub anchors: Option<super::ga::Anchors>,
    /// The obstacle-aware tour the ordering built, when it did ([`super::safe_tour`]; the
    /// safe-tour splice after the GA uses its legs).
    pub safe: Option<super::safe_tour::SafeTour>,
}

/// The collided points of each section of the closed spline through `ctrl`, grouped by the index
/// of the control point that starts the section. Costs one evaluation.
pub fn collided_sections(
    eval: &Evaluator,
    ctrl: &[[f64; 2]],
    ws: &mut Workspace,
) -> Vec<(usize, Vec<[f64; 2]>)> {
    eval.evaluate_points(ctrl, ws);
    eval.mark_collisions(ws);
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
) -> (Vec<[f64; 2]>, Vec<bool>) {
    let sections = collided_sections(eval, baseline, ws);
    let mut out = Vec::with_capacity(baseline.len() + sections.len());
    let mut is_new = Vec::with_capacity(baseline.len() + sections.len());
    for (j, p) in baseline.iter().enumerate() {
        out.push(*p);
        is_new.push(false);
        if let Some((_, pts)) = sections.iter().find(|(s, _)| *s == j) {
            if let Some(q) = pick(pts) {
                out.push(q);
                is_new.push(true);
            }
        }
    }
    (out, is_new)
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

/// Terrain posts of a regular grid over the design box `domain` (eq. 26) above the filter
/// height (eq. 27: `x_s3 > AL`; outside paper mode the filter is
/// `x_s3 > AL - Sd`, matching what eq. 22 counts as collided).
pub fn danger_points(problem: &Problem, s: &Settings, domain: &Rect) -> Vec<[f64; 2]> {
    let limit = if s.is_paper() {
        s.ceiling
    } else {
        s.ceiling - s.clearance
    };
    // eq. 26: a regular sample of the surface over the design box.
    let n = ((s.terrain_points.max(4)) as f64).sqrt().floor() as usize;
    let mut out = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let x = domain.x_min + domain.width() * (i as f64 + 0.5) / n as f64;
            let y = domain.y_min + domain.height() * (j as f64 + 0.5) / n as f64;
            if problem.terrain.height(x, y).is_some_and(|h| h > limit) {
                out.push([x, y]);
            }
        }
    }
    out
}

/// GA_5's insertion with a local search (an improvement beyond the paper, default mode only):
/// for each collided section the type-2 centre (mean of the section's collided points) and
/// points pushed from it perpendicular to the section's chord, on both sides, by 0.5 to 6 times
/// the collided extent are tried as the inserted control point, and the one giving the lowest
/// utility is kept. Repeats for sections still collided, up to `rounds` times. Every trial is
/// one counted evaluation.
pub fn smart_insertion(
    eval: &Evaluator,
    tour: &[[f64; 2]],
    ws: &mut Workspace,
    rounds: usize,
    cell: f64,
    evaluations: &mut u64,
) -> (Vec<[f64; 2]>, Vec<bool>) {
    let mut ctrl = tour.to_vec();
    let mut is_new = vec![false; tour.len()];
    let mut trial = Vec::with_capacity(tour.len() + 16);
    for _ in 0..rounds {
        let sections = collided_sections(eval, &ctrl, ws);
        *evaluations += 1;
        if sections.is_empty() {
            break;
        }
        // Last section first, so earlier indices stay valid while inserting.
        for (j, pts) in sections.iter().rev() {
            let j = *j;
            let n = ctrl.len();
            let (a, b) = (ctrl[j], ctrl[(j + 1) % n]);
            let c = super::fcm::mean(pts);
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let l = (dx * dx + dy * dy).sqrt();
            let perp = if l > 0.0 {
                [-dy / l, dx / l]
            } else {
                [1.0, 0.0]
            };
            let ext = pts
                .iter()
                .map(|p| d2(*p, c).sqrt())
                .fold(2.0 * cell, f64::max);
            let mut best: Option<(f64, [f64; 2])> = None;
            for k in [0.0, 0.5, 1.0, 2.0, 3.0, 4.5, 6.0] {
                for side in [1.0, -1.0] {
                    if k == 0.0 && side < 0.0 {
                        continue;
                    }
                    let q = [
                        c[0] + side * k * ext * perp[0],
                        c[1] + side * k * ext * perp[1],
                    ];
                    if !eval.bounds.contains(q[0], q[1]) {
                        continue;
                    }
                    trial.clear();
                    trial.extend_from_slice(&ctrl[..=j]);
                    trial.push(q);
                    trial.extend_from_slice(&ctrl[j + 1..]);
                    let u = eval.evaluate_points(&trial, ws);
                    *evaluations += 1;
                    if best.is_none_or(|(f, _)| u.f < f) {
                        best = Some((u.f, q));
                    }
                }
            }
            if let Some((_, q)) = best {
                ctrl.insert(j + 1, q);
                is_new.insert(j + 1, true);
            }
        }
    }
    (ctrl, is_new)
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
        return finish(
            eval,
            population,
            evaluations,
            Vec::new(),
            Vec::new(),
            Vec::new(),
            None,
        );
    }
    let mut aco_rng = substream(seed, stream::ACO);
    // The tour polish is an improvement: off in paper mode.
    let aco_settings = AcoSettings {
        polish: s.aco.polish && !s.is_paper(),
        ..s.aco.clone()
    };
    // Beyond the paper (default mode, with the conservative f4 and the detour repair): the
    // Ant System and its polish run on shortest safe distances, not straight lines
    // ([`super::safe_tour`]); the straight-line order when that cannot be built.
    // GA_5 starts from that tour's polyline with the camera radius's slack used
    // ([`super::safe_tour::use_slack`]: each checkpoint's point moved toward the chord of its
    // neighbours within SLACK_RC x Rc, corners its neighbours see past dropped).
    let mut slack: Option<Slackened> = None;
    let safe = (geodesic_ordering(s))
        .then(|| {
            let map = super::geodesic::SafeMap::new_from(
                eval.lattice,
                problem.terrain,
                eval.bounds,
                problem.terrain.cell_size(),
                s.ceiling - s.clearance,
                super::safe_tour::MAX_CELLS,
            )
            .with_reach(s.radius);
            let t = super::safe_tour::safe_tour_on(
                &map,
                &problem.checkpoints,
                &aco_settings,
                &mut aco_rng,
                Some(problem.terrain),
            )?;
            if method == Method::Ga5 {
                slack = Some(super::safe_tour::use_slack(
                    &map,
                    &t.corners,
                    &t.layout,
                    &problem.checkpoints,
                    SLACK_RC * s.radius,
                ));
            }
            Some(t)
        })
        .flatten();
    let order = match &safe {
        Some(t) => t.order.clone(),
        None => aco::order(&problem.checkpoints, &aco_settings, &mut aco_rng),
    };
    let tour: Vec<[f64; 2]> = order.iter().map(|&i| problem.checkpoints[i]).collect();
    // What each point of the baseline's input is (GA_5 from a safe tour: its corners too).
    let mut input_layout: Vec<Option<usize>> = order.iter().map(|&i| Some(i)).collect();
    let (baseline, is_new) = match method {
        Method::Ga1 | Method::Ga2 => {
            let n = tour.len();
            (tour, vec![false; n])
        }
        Method::Ga3 | Method::Ga4 => {
            let mut fcm_rng = substream(seed, stream::FCM);
            let danger = danger_points(problem, s, &eval.bounds);
            let centres = fcm(&danger, s.clusters, 2.0, 200, &mut fcm_rng);
            let candidates = if method == Method::Ga3 {
                let b = eval.bounds;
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
        Method::Ga5 if s.improvements().is_some_and(|i| i.smart_insertion) => smart_insertion(
            eval,
            &tour,
            &mut ws,
            3,
            problem.terrain.cell_size(),
            &mut evaluations,
        ),
        Method::Ga5 => {
            // Beyond the paper: from the safe tour's corners (string-pulled legs), so the
            // paper's insertion below only has what still collides to fix.
            let start = match slack {
                Some((pts, lay)) => {
                    input_layout = lay;
                    pts
                }
                None => tour,
            };
            let mut fcm_rng = substream(seed, stream::FCM);
            evaluations += 1;
            insert_per_section(eval, &start, &mut ws, |pts| {
                fcm(pts, 1, 2.0, 100, &mut fcm_rng).first().copied()
            })
        }
    };
    let mut layout = Vec::with_capacity(baseline.len());
    let mut next_in = input_layout.iter();
    for &new in &is_new {
        layout.push(if new {
            None
        } else {
            next_in.next().copied().flatten()
        });
    }
    // GA_5 beyond the paper (default mode): sections the inserted type-2 centres leave
    // collided are rerouted around the high ground before the GA starts, so the population
    // starts near a feasible path (detour repair, `super::detour`); then the inserted points
    // the path does not need are dropped.
    let polished = s.improvements().is_some_and(|i| {
        i.detour && (method == Method::Ga5 || (i.polish_every_start && method != Method::Ga1))
    });
    // With `polish_every_start` (the experiment's like-for-like default, issue 15.3) every
    // ACO-based start gets the same detour repair as GA_5's, at the same place.
    let (baseline, layout) = if polished {
        let (b, l) = reroute_baseline(
            problem,
            s,
            eval,
            baseline,
            layout,
            &mut ws,
            &mut evaluations,
        );
        prune_inserted(eval, b, l, &mut ws, &mut evaluations)
    } else {
        (baseline, layout)
    };
    let anchors = s
        .improvements()
        .is_some_and(|i| i.anchor_checkpoints)
        .then(|| {
            let b = &eval.bounds;
            let r = 0.9 * s.radius;
            super::ga::Anchors {
                centres: layout
                    .iter()
                    .map(|c| {
                        c.map(|i| {
                            let g = eval.normalise(&[problem.checkpoints[i]]);
                            [g[0], g[1]]
                        })
                    })
                    .collect(),
                rx: r / b.width(),
                ry: r / b.height(),
            }
        });
    let mut base_genome = eval.normalise(&baseline);
    let mut baseline = baseline;
    let local_search = s.improvements().map_or(0, |i| i.local_search);
    // The pattern search before the GA: only with `polish_every_start` (the experiment's
    // like-for-like protocol, every ACO-based start polished at the same place). The planner's
    // GA_5 leaves its start to the GA (issue #13.3): polished first, the start was a local
    // optimum of the search that the GA's moves could not beat, and the best fitness was flat
    // from generation 0; the pattern search runs after the GA instead (`Step::Polish`).
    let pre_polish = s.improvements().is_some_and(|i| i.polish_every_start);
    if polished && local_search > 0 && pre_polish {
        // The repaired baseline is polished with the planner's pattern search (half its
        // post-GA budget) before the GA starts; its evaluations count. The
        // paper's operators rarely improve a feasible start that threads between hills (its
        // children collide), so without this GA_5 kept the ordered tour's length and sharp
        // turns wherever the repair left them (rural-2: f 1270 against GA_2's final 911).
        // A clean start stays clean on the terrain itself at half a cell (the check the
        // finished path gets): the search would otherwise learn to graze the ground between
        // the utility's path samples.
        let mut u = eval.evaluate(&base_genome, &mut ws);
        evaluations += 1;
        let (start, min_step) = super::ga::search_steps(eval, problem.terrain);
        let mut fine = FineCheck::new(problem, s, eval);
        let mut accept = fine.keeping(eval, &base_genome);
        evaluations += super::ga::pattern_search(
            eval,
            &mut base_genome,
            &mut u,
            anchors.as_ref(),
            start,
            min_step,
            local_search / 2,
            &mut accept,
        );
        eval.denormalise(&base_genome, &mut baseline);
    }
    let mut population = Vec::with_capacity(p);
    // Paper mode: eqs. 25 and 34-36 perturb every individual, i = 1..p (the baseline itself
    // is not one of them; issue 15.2). Default mode keeps the start unperturbed.
    if !s.is_paper() {
        population.push(Individual {
            genome: base_genome.clone(),
            utility: Utility::default(),
        });
    }
    // Default mode: the start with a few control points moved at the scale of the camera
    // radius ([`super::ga::LocalMutation`]); eq. 25's `x (1 + amp (0.5 - rand))` moves every
    // coordinate by up to 5% of the design box (kilometres on a DEM survey), and nearly every
    // such individual collided or doubled back.
    let local = (!s.is_paper()).then(|| super::ga::LocalMutation::new(eval, s.mutation_amplitude));
    while population.len() < p {
        if let Some(lm) = &local {
            let mut genome = base_genome.clone();
            lm.mutate(&mut genome, &mut rng);
            if let Some(a) = &anchors {
                a.project(&mut genome);
            }
            population.push(Individual {
                genome,
                utility: Utility::default(),
            });
            continue;
        }
        // eqs. 25, 34-36: x (1 + amp (0.5 - rand)), in normalised coordinates.
        let mut genome: Vec<f64> = base_genome
            .iter()
            .map(|&x| (x * (1.0 + s.init_amplitude * (0.5 - rng.random::<f64>()))).clamp(0.0, 1.0))
            .collect();
        if let Some(a) = &anchors {
            a.project(&mut genome);
        }
        population.push(Individual {
            genome,
            utility: Utility::default(),
        });
    }
    let mut out = finish(
        eval,
        population,
        evaluations,
        order,
        baseline,
        layout,
        anchors,
    );
    out.safe = safe;
    out
}

/// Whether the checkpoints are ordered by shortest safe distance ([`super::safe_tour`]):
/// default mode with the conservative f4 and the detour repair (so neither `--paper` nor the
/// paper's study, which keep the paper's straight-line Ant System).
pub fn geodesic_ordering(s: &Settings) -> bool {
    s.improvements().is_some_and(|i| i.conservative && i.detour)
}

/// Detour repair of the GA_5 baseline; unchanged when nothing collides or nothing could be
/// rerouted.
fn reroute_baseline(
    problem: &Problem,
    s: &Settings,
    eval: &Evaluator,
    baseline: Vec<[f64; 2]>,
    layout: Vec<Option<usize>>,
    ws: &mut Workspace,
    evaluations: &mut u64,
) -> (Vec<[f64; 2]>, Vec<Option<usize>>) {
    let u = eval.evaluate_points(&baseline, ws);
    *evaluations += 1;
    if u.f4 == 0 {
        return (baseline, layout);
    }
    // Within the camera radius, as the anchors allow (the checkpoint stays visited).
    let radius = 0.9 * s.radius;
    match super::detour::reroute(
        eval,
        problem.terrain,
        &baseline,
        &layout,
        |i| problem.checkpoints[i],
        radius,
        ws,
        evaluations,
    ) {
        Some((ctrl, tags)) => {
            let after = eval.evaluate_points(&ctrl, ws);
            *evaluations += 1;
            if after.f < u.f {
                (ctrl, tags)
            } else {
                (baseline, layout)
            }
        }
        None => (baseline, layout),
    }
}

/// Drop the inserted control points (`layout[i] == None`) that the path does not need: each in
/// turn is removed when the utility without it is no worse, until a pass removes none (at most
/// [`PRUNE_PASSES`]). The detour's runs and the type-2 centres bring many points; the ones on
/// a straight stretch, or making a turn sharper than theta_S, only lengthen the design vector
/// and the path. Deterministic; every trial is a counted evaluation.
pub fn prune_inserted(
    eval: &Evaluator,
    mut ctrl: Vec<[f64; 2]>,
    mut layout: Vec<Option<usize>>,
    ws: &mut Workspace,
    evaluations: &mut u64,
) -> (Vec<[f64; 2]>, Vec<Option<usize>>) {
    if !layout.iter().any(Option::is_none) {
        return (ctrl, layout);
    }
    let mut best = eval.evaluate_points(&ctrl, ws).f;
    *evaluations += 1;
    let mut trial = Vec::with_capacity(ctrl.len());
    for _ in 0..PRUNE_PASSES {
        let mut removed = false;
        let mut i = 0;
        while i < ctrl.len() {
            if layout[i].is_some() || ctrl.len() <= 3 {
                i += 1;
                continue;
            }
            trial.clear();
            trial.extend_from_slice(&ctrl[..i]);
            trial.extend_from_slice(&ctrl[i + 1..]);
            let f = eval.evaluate_points(&trial, ws).f;
            *evaluations += 1;
            if f <= best {
                best = f;
                ctrl.remove(i);
                layout.remove(i);
                removed = true;
            } else {
                i += 1;
            }
        }
        if !removed {
            break;
        }
    }
    (ctrl, layout)
}

/// Whether a genome's finished path ([`Evaluator::finished_path`]) clears the ground on the
/// terrain itself ([`Evaluator::clear_on_terrain`]), as the finished path is checked. Beyond
/// the paper; off (every path passes) in paper mode and where f4 judges path pieces, which
/// already bounds the ground along every piece.
pub(crate) struct FineCheck<'a> {
    terrain: &'a dyn crate::terrain::Terrain,
    on: bool,
    ws: Workspace,
}

impl<'a> FineCheck<'a> {
    pub(crate) fn new(problem: &'a Problem, s: &Settings, eval: &Evaluator) -> Self {
        FineCheck {
            terrain: problem.terrain,
            on: !s.is_paper() && !eval.heights.conservative(),
            ws: Workspace::default(),
        }
    }

    pub(crate) fn clean(&mut self, eval: &Evaluator, genome: &[f64]) -> bool {
        if !self.on {
            return true;
        }
        let mut ctrl = std::mem::take(&mut self.ws.ctrl);
        eval.denormalise(genome, &mut ctrl);
        self.ws.spline.rebuild(&ctrl);
        self.ws.ctrl = ctrl;
        let path = eval.finished_path(&mut self.ws, super::half_cell(self.terrain));
        eval.clear_on_terrain(self.terrain, &path)
    }

    /// The acceptance test of a search from `start`: a clean start stays clean (only clean
    /// paths are taken); from a start that is not, every path is.
    pub(crate) fn keeping<'s>(
        &'s mut self,
        eval: &'s Evaluator,
        start: &[f64],
    ) -> impl FnMut(&[f64]) -> bool + use<'a, 's> {
        let keep = self.clean(eval, start);
        move |g| !keep || self.clean(eval, g)
    }
}

/// Passes of [`prune_inserted`] over the inserted points.
const PRUNE_PASSES: usize = 3;

fn finish(
    eval: &Evaluator,
    mut population: Vec<Individual>,
    evaluations: u64,
    aco_order: Vec<usize>,
    baseline: Vec<[f64; 2]>,
    layout: Vec<Option<usize>>,
    anchors: Option<super::ga::Anchors>,
) -> Initial {
    let inserted = layout.iter().filter(|c| c.is_none()).count();
    let mut ws = vec![Workspace::default(); population.len()];
    let n = super::ga::evaluate_all(eval, &mut population, &mut ws, 0);
    Initial {
        population,
        evaluations: evaluations + n,
        aco_order,
        inserted,
        baseline,
        layout,
        anchors,
        safe: None,
    }
}
