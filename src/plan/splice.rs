//! Safe-tour splice (beyond the paper; default mode; issue #13): the repair of last resort.
//!
//! The string-pulled safe tour ([`super::safe_tour`]) is a closed polyline of straight pieces
//! over safe cells only. When the GA and the repairs before this step still leave collided
//! points, every checkpoint-to-checkpoint span of the design that holds one has its control
//! points replaced by that span's leg of the safe tour: its corners, with points added along
//! each straight piece at distances `delta, 2 delta, 4 delta, ...` from both ends (so the
//! spline through them bends only near the corners and stays close to the polyline there). A
//! span that still collides is densified again with `delta` halved, and a span next to one
//! that cannot be cleared is spliced too, for [`ROUNDS`] rounds at most. Spans that did not
//! collide keep the GA's control points. Here "collides" is judged with [`MARGIN_M`] to
//! spare, the margin the mission build adds to `Sd`, so that the spliced path is one the build
//! accepts; the step also runs on a path that is clean by the utility but within that margin.
//! The result is kept only when it has fewer such points (and no more unvisited checkpoints)
//! than the path it repairs; an unnecessary added point is then dropped when the path stays
//! clean without it.

use super::geodesic::{Geodesic, SafeMap};
use super::safe_tour::{SafeTour, MAX_CELLS};
use super::utility::{Evaluator, Workspace};
use super::Utility;
use crate::terrain::Terrain;

/// Densification rounds at most.
pub const ROUNDS: usize = 8;
/// The splice judges a path piece collided when its highest ground is above
/// `AL - Sd - MARGIN_M`: the mission build demands `Sd` plus its own margin (0.5 m by default)
/// on every flown leg, so a path the splice calls clean is one the build accepts.
pub const MARGIN_M: f64 = 1.0;

/// Evaluate `ctrl` and count the path pieces whose highest ground is above
/// `AL - Sd - MARGIN_M` by the terrain's own rule ([`Terrain::max_height_on_segment`], the
/// rule of the final report, the mission build and `terraplan check`; the evaluator's height
/// cache, which the GA uses, can differ from it by several metres on a geographic DEM); also
/// the control-point indices that start those pieces.
fn strict(
    eval: &Evaluator,
    terrain: &dyn Terrain,
    ctrl: &[[f64; 2]],
    ws: &mut Workspace,
) -> (Utility, usize, Vec<usize>) {
    let u = eval.evaluate_points(ctrl, ws);
    let limit = eval.ceiling - eval.clearance - MARGIN_M;
    let n = ws.path.len();
    let src = ws.spline.source_indices();
    let mut count = 0;
    let mut at = Vec::new();
    for k in 0..n {
        let h = terrain.max_height_on_segment(ws.path[k], ws.path[(k + 1) % n]);
        if h.is_none_or(|h| h > limit || h.is_nan()) {
            count += 1;
            let j = src.get(ws.piece[k] as usize).copied().unwrap_or(0);
            if at.last() != Some(&j) {
                at.push(j);
            }
        }
    }
    (u, count, at)
}

/// The path pieces of `ctrl`'s spline above `AL - Sd - MARGIN_M` by the terrain's own rule
/// (what [`splice`] minimises), with the evaluator's utility.
pub fn strict_count(
    eval: &Evaluator,
    terrain: &dyn Terrain,
    ctrl: &[[f64; 2]],
    ws: &mut Workspace,
) -> (Utility, usize) {
    let (u, c, _) = strict(eval, terrain, ctrl, ws);
    (u, c)
}

/// The keep rule of the splice (and of [`super::Step::Splice`]): fewer collided pieces first,
/// then fewer unvisited checkpoints, then the smaller utility `f`.
pub fn better(a: (usize, &Utility), b: (usize, &Utility)) -> bool {
    (a.0, a.1.f2) < (b.0, b.1.f2) || ((a.0, a.1.f2) == (b.0, b.1.f2) && a.1.f < b.1.f)
}

/// Where the splice puts checkpoint `p`'s control point: `p` itself when its ground and the
/// step into the strict map's free cell it attaches to are clean by the terrain's own rule;
/// else the nearest point within `0.9 Rc` (on a grid of a quarter map cell) that is, so
/// that a checkpoint whose own terrain cell holds a post above the limit is passed from a
/// clean point beside it instead of flown over; `p` when there is none.
fn seat(map: &SafeMap, terrain: &dyn Terrain, p: [f64; 2], within: f64, limit: f64) -> [f64; 2] {
    let clean = |a: [f64; 2], b: [f64; 2]| {
        terrain
            .max_height_on_segment(a, b)
            .is_some_and(|h| h <= limit)
    };
    let fits = |q: [f64; 2]| {
        clean(q, q)
            && map
                .attach(q)
                .map(|k| map.centre_of(k))
                .is_some_and(|c| clean(q, c))
    };
    if fits(p) {
        return p;
    }
    let step = 0.25 * map.step();
    let m = ((within / step).floor() as i64).clamp(0, 40);
    let mut cands: Vec<(f64, [f64; 2])> = Vec::new();
    for dj in -m..=m {
        for di in -m..=m {
            let q = [p[0] + di as f64 * step, p[1] + dj as f64 * step];
            let d = (q[0] - p[0]).hypot(q[1] - p[1]);
            if d <= within && d > 0.0 {
                cands.push((d, q));
            }
        }
    }
    cands.sort_by(|a, b| {
        a.0.total_cmp(&b.0)
            .then(a.1[1].total_cmp(&b.1[1]))
            .then(a.1[0].total_cmp(&b.1[0]))
    });
    cands
        .into_iter()
        .map(|(_, q)| q)
        .find(|&q| fits(q))
        .unwrap_or(p)
}

/// `delta` of the first round, in terrain cells.
const FIRST_DELTA_CELLS: f64 = 4.0;

/// The outcome of a splice.
pub struct Spliced {
    /// The new control points (local coordinates).
    pub ctrl: Vec<[f64; 2]>,
    /// Which checkpoint each one is (`None`: a free point).
    pub layout: Vec<Option<usize>>,
    /// Its utility (the evaluator's).
    pub utility: Utility,
    /// Spans replaced by the safe tour's leg.
    pub spans: usize,
    /// Path pieces above `AL - Sd - MARGIN_M`.
    pub strict: usize,
    /// For each control point, whether the splice added it.
    added: Vec<bool>,
}

/// The corner points of the safe tour's leg after checkpoint `a` (to the next checkpoint),
/// for every checkpoint.
fn legs(tour: &SafeTour, n: usize) -> Vec<Vec<[f64; 2]>> {
    let mut out = vec![Vec::new(); n];
    let mut cur: Option<usize> = None;
    for (p, l) in tour.corners.iter().zip(&tour.layout) {
        match l {
            Some(i) => cur = Some(*i),
            None => {
                if let Some(c) = cur {
                    out[c].push(*p);
                }
            }
        }
    }
    out
}

/// Points along `a -> b` (exclusive of both) at `delta, 2 delta, 4 delta, ...` from each end.
fn graded(a: [f64; 2], b: [f64; 2], delta: f64, out: &mut Vec<[f64; 2]>) {
    let l = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    let at = |s: f64| [a[0] + s / l * (b[0] - a[0]), a[1] + s / l * (b[1] - a[1])];
    if l.is_nan() || l <= 2.0 * delta {
        if l > delta {
            out.push(at(0.5 * l));
        }
        return;
    }
    let mut ds = Vec::new();
    let mut s = delta;
    while s < 0.5 * l - 0.25 * delta {
        ds.push(s);
        s *= 2.0;
    }
    out.extend(ds.iter().map(|&s| at(s)));
    out.extend(ds.iter().rev().map(|&s| at(l - s)));
}

/// Splice the safe tour's legs into the collided spans of `ctrl` (see the module docs).
/// `layout[j]` names the checkpoint of control point `j`; the checkpoints must come in the
/// safe tour's cyclic order (else every span is taken from the tour). `None` when nothing
/// improves on `ctrl`.
#[allow(clippy::too_many_arguments)]
pub fn splice(
    eval: &Evaluator,
    terrain: &dyn Terrain,
    tour: &SafeTour,
    checkpoints: &[[f64; 2]],
    ctrl: &[[f64; 2]],
    layout: &[Option<usize>],
    cell: f64,
    ws: &mut Workspace,
    evaluations: &mut u64,
) -> Option<Spliced> {
    let n = checkpoints.len();
    let (before, before_strict, _) = strict(eval, terrain, ctrl, ws);
    *evaluations += 1;
    if before_strict == 0 {
        return None;
    }
    let legs = legs(tour, n);
    let limit = eval.ceiling - eval.clearance;
    // The strict map: ground at most AL - Sd - MARGIN_M, obstacles grown by one cell.
    let map = SafeMap::new_from(
        eval.lattice,
        terrain,
        eval.bounds,
        cell,
        limit - MARGIN_M,
        MAX_CELLS,
    )
    .grown();
    // Where the splice puts each checkpoint's control point ([`seat`]).
    let seat: Vec<[f64; 2]> = (0..n)
        .map(|c| {
            seat(
                &map,
                terrain,
                checkpoints[c],
                0.9 * eval.radius,
                limit - MARGIN_M,
            )
        })
        .collect();
    // The design's checkpoints in order, with the free points after each.
    let mut seq: Vec<usize> = Vec::new();
    let mut free: Vec<Vec<[f64; 2]>> = Vec::new();
    let mut at: Vec<[f64; 2]> = Vec::new();
    let mut lead: Vec<[f64; 2]> = Vec::new();
    for (p, l) in ctrl.iter().zip(layout) {
        match l {
            Some(i) => {
                seq.push(*i);
                at.push(*p);
                free.push(Vec::new());
            }
            None => match free.last_mut() {
                Some(f) => f.push(*p),
                None => lead.push(*p),
            },
        }
    }
    if let Some(f) = free.last_mut() {
        f.extend(lead);
    }
    let k = seq.len();
    let start = seq
        .first()
        .and_then(|&s| tour.order.iter().position(|&o| o == s));
    let in_order =
        k == n && start.is_some_and(|st| (0..k).all(|s| tour.order[(st + s) % n] == seq[s]));
    let mut level = vec![0usize; n];
    if !in_order {
        // Take the whole tour.
        seq.clone_from(&tour.order);
        at = seq.iter().map(|&i| checkpoints[i]).collect();
        free = vec![Vec::new(); n];
        level.iter_mut().for_each(|l| *l = 1);
    }
    let k = seq.len();
    let mut strict_legs: Vec<Option<Vec<[f64; 2]>>> = vec![None; k];
    let mut best: Option<Spliced> = None;
    let mut new_ctrl = Vec::new();
    let mut new_layout = Vec::new();
    let mut span_of = Vec::new();
    let mut added_flag = Vec::new();
    for _ in 0..ROUNDS {
        new_ctrl.clear();
        new_layout.clear();
        span_of.clear();
        added_flag.clear();
        for s in 0..k {
            let c = seq[s];
            let spliced = level[s] > 0 || level[(s + k - 1) % k] > 0;
            new_ctrl.push(if spliced { seat[c] } else { at[s] });
            new_layout.push(Some(c));
            span_of.push(s);
            added_flag.push(false);
            if level[s] == 0 {
                for p in &free[s] {
                    new_ctrl.push(*p);
                    new_layout.push(None);
                    span_of.push(s);
                    added_flag.push(false);
                }
                continue;
            }
            let delta = cell * FIRST_DELTA_CELLS / (1u64 << (level[s] - 1).min(30)) as f64;
            let d = seat[seq[(s + 1) % k]];
            if strict_legs[s].is_none() {
                // The span's way on the strict map (ground at most AL - Sd - MARGIN_M, obstacles
                // grown by one cell), else the safe tour's own leg.
                let leg = Geodesic::new(&map, &[seat[c], d], 1)
                    .ok()
                    .filter(|g| g.dist(0, 1).is_finite())
                    .and_then(|g| g.leg(0, 1));
                strict_legs[s] = Some(match leg {
                    Some(l) => l,
                    None => {
                        let mut l = vec![seat[c]];
                        l.extend_from_slice(&legs[c]);
                        l.push(d);
                        l
                    }
                });
            }
            let mut pts = vec![seat[c]];
            pts.extend(
                strict_legs[s]
                    .iter()
                    .flatten()
                    .copied()
                    .filter(|&q| (q[0] - seat[c][0]).abs() + (q[1] - seat[c][1]).abs() > 1e-9),
            );
            if pts
                .last()
                .is_none_or(|q| (q[0] - d[0]).abs() + (q[1] - d[1]).abs() > 1e-9)
            {
                pts.push(d);
            }
            pts.dedup();
            let mut added = Vec::new();
            for w in pts.windows(2) {
                graded(w[0], w[1], delta, &mut added);
                added.push(w[1]);
            }
            added.pop();
            for p in added {
                new_ctrl.push(p);
                new_layout.push(None);
                span_of.push(s);
                added_flag.push(true);
            }
        }
        let (u, strict_count, strict_at) = strict(eval, terrain, &new_ctrl, ws);
        *evaluations += 1;
        let spans = level.iter().filter(|&&l| l > 0).count();
        if best
            .as_ref()
            .is_none_or(|b| better((strict_count, &u), (b.strict, &b.utility)))
        {
            best = Some(Spliced {
                ctrl: new_ctrl.clone(),
                layout: new_layout.clone(),
                utility: u,
                spans,
                strict: strict_count,
                added: added_flag.clone(),
            });
        }
        if strict_count == 0 {
            break;
        }
        let mut hit = vec![false; k];
        for j in &strict_at {
            if let Some(&s) = span_of.get(*j) {
                hit[s] = true;
            }
        }
        for s in 0..k {
            if !hit[s] {
                continue;
            }
            if level[s] == 0 {
                level[s] = 1;
            } else {
                level[s] += 1;
                // A spliced span that still collides: its neighbours' control points
                // bend the spline into it; splice them too.
                for t in [(s + k - 1) % k, (s + 1) % k] {
                    if level[t] == 0 {
                        level[t] = 1;
                    }
                }
            }
        }
    }
    let mut best = best?;
    if !better((best.strict, &best.utility), (before_strict, &before)) {
        return None;
    }
    if best.strict == 0 && best.utility.f2 == 0 {
        prune(eval, terrain, &mut best, n, ws, evaluations);
    }
    Some(best)
}

/// Trials of [`prune`] at most, up to 100 checkpoints (`PRUNE_TRIALS x 100 / n` beyond, as
/// the other budgets of large sets shrink: each trial is one evaluation of the whole path).
const PRUNE_TRIALS: usize = 600;

/// Drop points the splice added while the path stays clean, every checkpoint visited, and
/// the utility no worse; one pass, last point first, at most [`PRUNE_TRIALS`] trials.
fn prune(
    eval: &Evaluator,
    terrain: &dyn Terrain,
    s: &mut Spliced,
    n: usize,
    ws: &mut Workspace,
    evaluations: &mut u64,
) {
    let mut trial = Vec::with_capacity(s.ctrl.len());
    let mut i = s.ctrl.len();
    let mut trials = 0;
    let max_trials = PRUNE_TRIALS * 100 / n.max(100);
    while i > 0 && trials < max_trials {
        i -= 1;
        if !s.added[i] || s.ctrl.len() <= 3 {
            continue;
        }
        trials += 1;
        trial.clear();
        trial.extend_from_slice(&s.ctrl[..i]);
        trial.extend_from_slice(&s.ctrl[i + 1..]);
        let (u, strict_count, _) = strict(eval, terrain, &trial, ws);
        *evaluations += 1;
        if strict_count == 0 && u.f2 == 0 && u.f <= s.utility.f {
            s.ctrl.remove(i);
            s.layout.remove(i);
            s.added.remove(i);
            s.utility = u;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::safe_tour::tests::Wall;
    use crate::plan::{ga, safe_tour, AcoSettings, Settings};
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64;

    #[test]
    fn the_splice_never_keeps_more_collided_pieces_than_it_started_with() {
        let mut rng = Pcg64::seed_from_u64(7);
        let mut pts = Vec::new();
        for _ in 0..8 {
            pts.push([rng.random_range(2.0..17.0), rng.random_range(12.0..28.0)]);
            pts.push([rng.random_range(24.0..38.0), rng.random_range(12.0..28.0)]);
        }
        let settings = Settings::default()
            .with_ceiling(60.0)
            .with_clearance(5.0)
            .with_radius(1.0);
        let eval = ga::make_evaluator(&Wall, &pts, &settings, true);
        let tour = safe_tour::safe_tour(
            &Wall,
            &pts,
            Wall.bounds(),
            55.0,
            &AcoSettings::default(),
            &mut rng,
        )
        .expect("a safe tour");
        let mut ws = Workspace::default();
        let mut cleared = 0;
        for trial in 0..6 {
            // The checkpoints in the tour's order, straight across the wall, with noise
            // growing with the trial (and, from trial 3, a free point in the wall).
            let amp = 0.2 * trial as f64;
            let mut ctrl = Vec::new();
            let mut layout = Vec::new();
            for &i in &tour.order {
                let c = pts[i];
                ctrl.push([
                    c[0] + amp * rng.random_range(-1.0..1.0),
                    c[1] + amp * rng.random_range(-1.0..1.0),
                ]);
                layout.push(Some(i));
                if trial >= 3 && layout.len() == 4 {
                    ctrl.push([20.5, 20.0]);
                    layout.push(None);
                }
            }
            let (before_u, before) = strict_count(&eval, &Wall, &ctrl, &mut ws);
            assert!(before > 0, "the straight path crosses the wall");
            let mut evaluations = 0;
            let out = splice(
                &eval,
                &Wall,
                &tour,
                &pts,
                &ctrl,
                &layout,
                0.5,
                &mut ws,
                &mut evaluations,
            );
            if let Some(s) = out {
                let (u, after) = strict_count(&eval, &Wall, &s.ctrl, &mut ws);
                assert_eq!(
                    after, s.strict,
                    "trial {trial}: the reported count is the count"
                );
                assert!(
                    better((after, &u), (before, &before_u)),
                    "trial {trial}: kept {after} collided / {} unvisited against {before} / {}",
                    u.f2,
                    before_u.f2
                );
                assert!(after <= before, "trial {trial}: {after} > {before}");
                cleared += usize::from(after == 0 && u.f2 == 0);
            }
        }
        assert!(
            cleared > 0,
            "the splice clears the wall crossings at least once"
        );
    }

    #[test]
    fn the_keep_rule_orders_by_collided_then_unvisited_then_f() {
        let u = |f2: usize, f: f64| Utility {
            f,
            f2,
            ..Utility::default()
        };
        assert!(better((1, &u(5, 9.0)), (2, &u(0, 1.0))));
        assert!(!better((2, &u(0, 1.0)), (1, &u(5, 9.0))));
        assert!(better((1, &u(0, 9.0)), (1, &u(1, 1.0))));
        assert!(better((1, &u(1, 1.0)), (1, &u(1, 2.0))));
        assert!(!better((1, &u(1, 2.0)), (1, &u(1, 2.0))));
    }
}
