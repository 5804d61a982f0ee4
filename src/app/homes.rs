//! Several launch points (issue #16: `--home` repeated).
//!
//! With two or more `--home LAT,LON`, `plan` (with `--endurance` / `--max-distance`, or
//! without: one closed tour per home) works in two steps:
//!
//! 1. **Assign.** Every checkpoint goes to the home with the least *safe* distance to it: a
//!    Dijkstra search from each home over the same safe-cell map the sorties' split uses
//!    ([`sortie::grid_distances_from`]: 8-connected cells whose ground is at most `ceiling -
//!    clearance`), ties to the lower home index; when a home or a checkpoint has no safe cell
//!    nearby the straight-line distance is used for all (`metric: "straight"`).
//! 2. **Plan per home.** Each home's checkpoints are planned by the single-home sortie machinery
//!    ([`sortie::plan_sorties`], its own reference tour from that home, split, planning and
//!    checks), with the sub-seed [`home_seed`] of the one `--seed`; the sorties are numbered
//!    globally, home 1's first. A home nearest to no checkpoint flies no sortie (a note says so).
//!
//! The lower bound ([`lower_bound`]) holds for every split into sorties that each take off
//! from and land at one of the homes, not only for this assignment: the single-home bound of
//! [`sortie::LowerBound`] with all homes contracted into one node (its distance to a checkpoint
//! is the least over the homes, the homes are at zero distance from each other, so every
//! multi-home split is a split of the contracted problem of no greater length), the least
//! per-sortie climb and descent over the homes, and a far-points clique whose pairs cannot
//! share a sortie from *any* home.

use anyhow::anyhow;

use super::sortie;
use super::AppError;
use crate::error::Exit;
use crate::geodesy::planar_dist as dist;
use crate::geodesy::LocalFrame;
use crate::mission::endurance::{Limits, Model};
use crate::plan::{self, safe_tour, Settings};
use crate::terrain::Terrain;

/// Two homes closer than this (metres) are the same home given twice (refused, exit 2).
pub const SAME_HOME_M: f64 = 1.0;

/// The round of [`sortie::sub_seed`] the homes' seeds are drawn from.
pub const HOME_SEED_ROUND: usize = 7_000;

/// The seed home `h` (0-based) plans its sorties with: one `--seed`, the same plan.
pub fn home_seed(seed: u64, h: usize) -> u64 {
    sortie::sub_seed(seed, HOME_SEED_ROUND, h)
}

/// Check a list of homes before anything is read: `--sorties` is refused with several
/// homes (exit 2: how N sorties would be shared between the homes is not defined), and two homes
/// within [`SAME_HOME_M`] of each other are a duplicate (exit 2).
pub fn validate(homes: &[(f64, f64)], force: Option<usize>) -> Result<(), AppError> {
    if homes.len() < 2 {
        return Ok(());
    }
    if let Some(n) = force {
        return Err(AppError::new(
            Exit::Usage,
            anyhow!(
                "--sorties {n} with {} --home: a forced sortie count is for one home only \
                 (give --endurance or --max-distance to split each home's checkpoints, or one --home)",
                homes.len()
            ),
        ));
    }
    for (i, &(lat, lon)) in homes.iter().enumerate() {
        if !(lat.is_finite() && lon.is_finite() && lat.abs() <= 90.0 && lon.abs() <= 180.0) {
            return Err(AppError::new(
                Exit::Usage,
                anyhow!(
                    "--home #{} ({lat},{lon}) is not a valid latitude,longitude",
                    i + 1
                ),
            ));
        }
        let f = LocalFrame::new(lat, lon);
        for (j, &(la, lo)) in homes.iter().enumerate().take(i) {
            let p = f.to_local(la, lo);
            if p[0].hypot(p[1]) < SAME_HOME_M {
                return Err(AppError::new(
                    Exit::Usage,
                    anyhow!(
                        "--home #{} ({lat},{lon}) is the same place as --home #{} ({la},{lo}): \
                         give each launch point once",
                        i + 1,
                        j + 1
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// The ground at each home (local metres), checked: a home outside the DEM or over a void is
/// exit 3, a home whose ground is above `ceiling - clearance` is exit 4 (the vehicle could not
/// climb to the flight altitude and keep the clearance there), each naming the home.
pub fn grounds(
    terrain: &dyn Terrain,
    frame: &LocalFrame,
    homes: &[[f64; 2]],
    settings: &Settings,
) -> Result<Vec<f64>, AppError> {
    let limit = settings.ceiling - settings.clearance;
    homes
        .iter()
        .enumerate()
        .map(|(i, &h)| {
            let (lat, lon) = frame.to_geo(h);
            let g = terrain.height(h[0], h[1]).ok_or_else(|| {
                AppError::new(
                    Exit::BadInput,
                    anyhow!(
                        "--home #{} ({lat:.6},{lon:.6}) is outside the DEM or over a void",
                        i + 1
                    ),
                )
            })?;
            if g > limit {
                return Err(AppError::new(
                    Exit::Infeasible,
                    anyhow!(
                        "--home #{} ({lat:.6},{lon:.6}): the ground there, {g:.0} m AMSL, is above \
                         the ceiling less the clearance ({limit:.0} m): no safe climb to the flight \
                         altitude; move the home or raise --ceiling",
                        i + 1
                    ),
                ));
            }
            Ok(g)
        })
        .collect()
}

/// The distances from every home to every checkpoint, `d[home][checkpoint]`, metres.
#[derive(Debug, Clone)]
pub struct HomeDistances {
    /// `d[h][c]`.
    pub d: Vec<Vec<f64>>,
    /// `"safe"` (grid distances over the safe cells) or `"straight"` (the fallback).
    pub metric: &'static str,
}

/// Safe distances from each home to each checkpoint over one safe-cell map of the whole area
/// (checkpoints and homes), or straight lines when some home or checkpoint cannot be joined.
pub fn home_distances(
    terrain: &dyn Terrain,
    checkpoints: &[[f64; 2]],
    homes: &[[f64; 2]],
    settings: &Settings,
) -> HomeDistances {
    let mut all = checkpoints.to_vec();
    all.extend_from_slice(homes);
    let domain = plan::ga::domain(terrain, &all, settings);
    let map = safe_tour::ordering_map(terrain, domain, settings.ceiling - settings.clearance)
        .with_reach(settings.radius);
    let safe: Option<Vec<Vec<f64>>> = homes
        .iter()
        .map(|&h| sortie::grid_distances_from(&map, h, checkpoints))
        .collect();
    match safe {
        Some(d) => HomeDistances { d, metric: "safe" },
        None => HomeDistances {
            d: homes
                .iter()
                .map(|&h| checkpoints.iter().map(|&c| dist(h, c)).collect())
                .collect(),
            metric: "straight",
        },
    }
}

/// For the error of a home's sorties that a checkpoint fits in no sortie of (exit 4): the
/// checkpoints whose out-and-back fits the limits from no home on the estimate
/// `overhead + 2 d / v + hold` (`d` the home distance), each with its least estimate and that
/// home, as one sentence; `None` when every checkpoint fits from some home. A checkpoint named
/// here is not helped by assigning it to another home, only by longer limits or a nearer home.
/// `labels` name the checkpoints ([`crate::checkpoints::label`]; `#c+1` where missing).
pub fn unreachable_from_every_home(
    home_d: &HomeDistances,
    overheads_s: &[f64],
    hold_s: f64,
    speed: f64,
    limits: &Limits,
    labels: &[String],
) -> Option<String> {
    let est = |h: usize, c: usize| {
        let d = 2.0 * home_d.d[h][c];
        (overheads_s[h] + d / speed + hold_s, d)
    };
    let nh = home_d.d.len();
    let n = home_d.d.first().map_or(0, Vec::len);
    let lines: Vec<String> = (0..n)
        .filter(|&c| (0..nh).all(|h| !sortie::fits(limits, est(h, c))))
        .map(|c| {
            let h = (0..nh)
                .min_by(|&a, &b| est(a, c).0.total_cmp(&est(b, c).0).then(a.cmp(&b)))
                .unwrap_or(0);
            let (t, d) = est(h, c);
            format!(
                "{} {} over {:.2} km (home {})",
                labels
                    .get(c)
                    .cloned()
                    .unwrap_or_else(|| format!("#{}", c + 1)),
                crate::mission::endurance::fmt_duration(t),
                d / 1000.0,
                h + 1
            )
        })
        .collect();
    (!lines.is_empty()).then(|| {
        format!(
            "{} from no home (the least out-and-back estimate on {} distances{}, and its home): {}",
            if lines.len() == 1 {
                "one checkpoint fits".to_string()
            } else {
                format!("{} checkpoints fit", lines.len())
            },
            home_d.metric,
            if hold_s > 0.0 {
                format!(", counting the --hover hold of {hold_s} s")
            } else {
                String::new()
            },
            lines.join(", ")
        )
    })
}

/// The home of every checkpoint: the least distance, ties to the lower home index.
pub fn assign(d: &HomeDistances) -> Vec<usize> {
    let n = d.d.first().map_or(0, Vec::len);
    (0..n)
        .map(|c| {
            (0..d.d.len())
                .min_by(|&a, &b| d.d[a][c].total_cmp(&d.d[b][c]).then(a.cmp(&b)))
                .unwrap_or(0)
        })
        .collect()
}

/// Checkpoints at most this many times as far from another home as from their own are the
/// boundary the refinement ([`refine`]) tries to move.
pub const BOUNDARY: f64 = 1.5;
/// [`refine`] runs up to this many checkpoints (its estimate orders each group by nearest
/// neighbour and 2-opt per trial move).
pub const REFINE_UP_TO: usize = 200;
/// Passes of [`refine`] over the checkpoints.
pub const REFINE_PASSES: usize = 4;

/// What [`refine`] did, for `plan.json`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Refinement {
    /// `"nearest home"` (no move lowered the estimate, or refinement skipped) or `"nearest home,
    /// then boundary moves"`.
    pub rule: &'static str,
    /// Moves kept: `[checkpoint, from home, to home]` (0-based checkpoint, 1-based homes).
    pub moved: Vec<[usize; 3]>,
    /// The split's estimate at the nearest-home assignment: sorties, seconds.
    pub before: (usize, f64),
    /// ... and after the moves.
    pub after: (usize, f64),
    /// Why it did not run, when it did not.
    pub skipped: Option<String>,
    /// When a move was kept: the nearest-home assignment as planned (sorties, flight seconds;
    /// `None` when it failed).
    pub planned_nearest: Option<(usize, f64)>,
    /// ... and the moved assignment as planned.
    pub planned_moved: Option<(usize, f64)>,
    /// The assignment published: `"nearest"` or `"moved"` (fewer planned sorties, then less
    /// flight time; the nearest one on a tie).
    pub kept: &'static str,
    /// Wall time, seconds.
    pub seconds: f64,
}

/// Improve the nearest-home assignment `home_of` (in place) by moving boundary checkpoints
/// (at most [`BOUNDARY`] times as far from the other home) between homes while the split's
/// estimate of the sortie count, then of the total time, goes down. Each home group is
/// estimated as the single-home split does ([`sortie::split_min`] at [`sortie::ALPHA`] on a
/// closed order of the group: nearest neighbour from home, then 2-opt) on the safe distances
/// (`home_d`, and the safe pair matrix `pair(a, b)`). Deterministic (checkpoints in index
/// order, homes in index order, first improving move kept).
#[allow(clippy::too_many_arguments)]
#[allow(clippy::needless_range_loop)]
pub fn refine(
    home_of: &mut [usize],
    home_d: &HomeDistances,
    pair: &dyn Fn(usize, usize) -> f64,
    overheads_s: &[f64],
    hold_s: f64,
    speed: f64,
    limits: &Limits,
) -> Refinement {
    let t0 = std::time::Instant::now();
    let n = home_of.len();
    let nh = home_d.d.len();
    let eval = |h: usize, g: &[usize]| -> (usize, f64) {
        if g.is_empty() {
            return (0, 0.0);
        }
        let order = group_order(g, &home_d.d[h], pair);
        let m = order.len();
        let leg: Vec<f64> = (0..m).map(|k| pair(order[k], order[(k + 1) % m])).collect();
        let costs = sortie::Costs {
            order: order.clone(),
            leg: leg.clone(),
            home: home_d.d[h].clone(),
            speed,
            overhead_s: overheads_s[h],
            hold_s,
            pair: Vec::new(),
            timings: Default::default(),
            refiner: None,
            landmarks: Default::default(),
        };
        match sortie::split_min(&costs, &order, &leg, true, limits, sortie::ALPHA) {
            Some(s) => (s.groups.len(), s.estimate_s.iter().sum()),
            None => (usize::MAX / 4, f64::INFINITY),
        }
    };
    let mut gs = groups(home_of, nh);
    let mut score: Vec<(usize, f64)> = (0..nh).map(|h| eval(h, &gs[h])).collect();
    let total = |sc: &[(usize, f64)]| {
        sc.iter()
            .fold((0usize, 0.0f64), |a, s| (a.0 + s.0, a.1 + s.1))
    };
    let before = total(&score);
    let mut out = Refinement {
        rule: "nearest home",
        moved: Vec::new(),
        before,
        after: before,
        skipped: None,
        seconds: 0.0,
        planned_nearest: None,
        planned_moved: None,
        kept: "nearest",
    };
    if !limits.any() {
        out.skipped = Some("no endurance or distance limit: one tour per home".into());
        out.seconds = t0.elapsed().as_secs_f64();
        return out;
    }
    if n > REFINE_UP_TO {
        out.skipped = Some(format!("more than {REFINE_UP_TO} checkpoints"));
        out.seconds = t0.elapsed().as_secs_f64();
        return out;
    }
    for _ in 0..REFINE_PASSES {
        let mut improved = false;
        for c in 0..n {
            let a = home_of[c];
            for b in 0..nh {
                if b == a || home_d.d[b][c] > BOUNDARY * home_d.d[a][c] {
                    continue;
                }
                let ga: Vec<usize> = gs[a].iter().copied().filter(|&x| x != c).collect();
                let mut gb = gs[b].clone();
                gb.push(c);
                gb.sort_unstable();
                let (sa, sb) = (eval(a, &ga), eval(b, &gb));
                let old = (score[a].0 + score[b].0, score[a].1 + score[b].1);
                let new = (sa.0 + sb.0, sa.1 + sb.1);
                if new.0 < old.0 || (new.0 == old.0 && new.1 < old.1 - 1.0) {
                    home_of[c] = b;
                    gs[a] = ga;
                    gs[b] = gb;
                    score[a] = sa;
                    score[b] = sb;
                    out.moved.push([c, a + 1, b + 1]);
                    improved = true;
                    break;
                }
            }
        }
        if !improved {
            break;
        }
    }
    out.after = total(&score);
    if !out.moved.is_empty() {
        out.rule = "nearest home, then boundary moves";
    }
    out.seconds = t0.elapsed().as_secs_f64();
    out
}

/// A closed order of the group `g` from a home at distances `home_d`: nearest neighbour from
/// the checkpoint nearest home, then 2-opt on `pair`.
fn group_order(g: &[usize], home_d: &[f64], pair: &dyn Fn(usize, usize) -> f64) -> Vec<usize> {
    let m = g.len();
    let mut left: Vec<usize> = g.to_vec();
    let first = (0..m)
        .min_by(|&i, &j| home_d[left[i]].total_cmp(&home_d[left[j]]).then(i.cmp(&j)))
        .unwrap_or(0);
    let mut order = vec![left.swap_remove(first)];
    while !left.is_empty() {
        let at = order[order.len() - 1];
        let k = (0..left.len())
            .min_by(|&i, &j| {
                pair(at, left[i])
                    .total_cmp(&pair(at, left[j]))
                    .then(i.cmp(&j))
            })
            .unwrap_or(0);
        order.push(left.swap_remove(k));
    }
    if m < 4 {
        return order;
    }
    for _ in 0..50 {
        let mut better = false;
        for i in 0..m - 1 {
            for j in i + 2..m {
                if i == 0 && j == m - 1 {
                    continue;
                }
                let (a, b, c, d) = (order[i], order[i + 1], order[j], order[(j + 1) % m]);
                if pair(a, c) + pair(b, d) < pair(a, b) + pair(c, d) - 1e-6 {
                    order[i + 1..=j].reverse();
                    better = true;
                }
            }
        }
        if !better {
            break;
        }
    }
    order
}

/// The safe pairwise distances of the checkpoints (the pulled safe lengths, exact up to
/// [`safe_tour::FULL_MATRIX_UP_TO`] checkpoints, else each one's nearest
/// [`safe_tour::candidates_for`], as the ordering's own matrix), `m[a * n + b]`; unknown pairs are straight lines times
/// [`sortie::UNKNOWN_FACTOR`], as the split's local search does. Straight lines when no safe
/// matrix can be built.
pub fn pair_matrix(
    terrain: &dyn Terrain,
    checkpoints: &[[f64; 2]],
    settings: &Settings,
) -> Vec<f64> {
    let n = checkpoints.len();
    let domain = plan::ga::domain(terrain, checkpoints, settings);
    let map = safe_tour::ordering_map(terrain, domain, settings.ceiling - settings.clearance)
        .with_reach(settings.radius);
    let k = safe_tour::candidates_for(n);
    let geo = plan::geodesic::Geodesic::new(&map, checkpoints, k).ok();
    let mut m = vec![0.0; n * n];
    for a in 0..n {
        for b in 0..n {
            let straight = dist(checkpoints[a], checkpoints[b]);
            m[a * n + b] = match &geo {
                Some(g) if g.is_exact(a, b) => g.dist(a, b),
                Some(_) => straight * sortie::UNKNOWN_FACTOR,
                None => straight,
            };
        }
    }
    m
}

/// The checkpoints of each home (indices, ascending), from [`assign`]'s output.
pub fn groups(home_of: &[usize], homes: usize) -> Vec<Vec<usize>> {
    let mut g = vec![Vec::new(); homes];
    for (c, &h) in home_of.iter().enumerate() {
        g[h].push(c);
    }
    g
}

/// The per-sortie overhead (climb to the ceiling and descent) from a home whose ground is
/// `ground`, seconds (the same as the single-home split's).
pub fn overhead_s(ceiling: f64, ground: f64, model: &Model) -> f64 {
    let h = (ceiling - ground).max(0.0);
    h / model.climb_rate + h / model.descent_rate
}

/// The lower bound on the sortie count from several homes, with its parts for `plan.json`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct HomesBound {
    /// The bound.
    pub count: usize,
    /// The length bound (contracted homes, `k` copies).
    pub by_length: usize,
    /// The far-points bound (size of the clique found).
    pub by_far_points: usize,
    /// The clique bound raised by one when the other checkpoints cannot all join the clique's
    /// sorties from any home ([`sortie::clique_packing`]); 0 without limits.
    pub by_clique_packing: usize,
    /// True when the clique is proven a maximum clique of the conflict graph.
    pub far_points_proven: bool,
    /// The checkpoints of the clique.
    pub far_points: Vec<usize>,
    /// `D_k` at the bound's `k`, metres.
    pub tour_lower_k_m: f64,
    /// `HK` with one contracted home at `Rc = 0`, metres.
    pub tour_lower_m: f64,
    /// The least per-sortie climb and descent over the homes, seconds.
    pub overhead_s: f64,
    /// The set-partition bound on the contracted homes ([`super::sortie_partition`]).
    pub by_partition: usize,
    /// How it was reached (`None` without limits).
    pub partition: Option<super::sortie_partition::PartitionBound>,
    /// The formula in words.
    pub formula: &'static str,
}

/// The formula of [`HomesBound`].
pub const HOMES_BOUND_FORMULA: &str = "the single-home bound (Held-Karp 1-tree through k copies of home on the camera-disk \
     metric, least k with k*(U - o) >= n*hold + D_k/v and k*U_m >= D_k; clique of checkpoints that pairwise cannot \
     share a sortie, made a maximum clique by branch and bound, plus one when the others cannot all join its sorties from \
     any home) with every home contracted into one node: d'(H,a) = max(0, min over homes |ha| - Rc), the homes at \
     zero distance from each other, o = the least climb + descent over the homes; a and b conflict only when \
     o_h + 2*hold + (d'(h,a)+d'(a,b)+d'(b,h))/v > U (or the length > U_m) from every home h; and the set-partition \
     bound on the contracted homes (the least number of sets covering all, each with every subset's least walk H -> T -> H \
     within o + LB/v + |T|*hold <= U)";

/// A lower bound on the number of sorties of **any** split of `checkpoints` into closed sorties
/// each from one of `homes` (with the per-home overheads `overheads_s`), in the mission model
/// of [`sortie::LowerBound`]: hold `hold_s` at each checkpoint, horizontal speed `speed`,
/// camera radius `radius`.
///
/// Valid because contracting the homes into one node `H` (distance to `a` the least over the
/// homes, zero between homes) maps every multi-home split to a split of the contracted problem
/// that is no longer and has no more overhead per sortie than the least one, and the
/// single-home argument holds there; a pair that cannot share a sortie from any home cannot
/// share one at all.
#[allow(clippy::too_many_arguments)]
pub fn lower_bound(
    checkpoints: &[[f64; 2]],
    homes: &[[f64; 2]],
    overheads_s: &[f64],
    hold_s: f64,
    speed: f64,
    radius: f64,
    limits: &Limits,
) -> HomesBound {
    let n = checkpoints.len();
    let near = |a: usize| -> f64 {
        homes
            .iter()
            .map(|&h| dist(h, checkpoints[a]))
            .fold(f64::INFINITY, f64::min)
    };
    let near_d: Vec<f64> = (0..n).map(near).collect();
    let o = overheads_s.iter().copied().fold(f64::INFINITY, f64::min);
    let o = if o.is_finite() { o } else { 0.0 };
    // Node layout of `held_karp_matrix`: the copies of H first, then the checkpoints.
    let hk_at = |copies: usize, rc: f64| -> f64 {
        held_karp_matrix(
            n,
            copies,
            &|i: Option<usize>, j: Option<usize>| match (i, j) {
                (None, Some(b)) | (Some(b), None) => (near_d[b] - rc).max(0.0),
                (Some(a), Some(b)) => (dist(checkpoints[a], checkpoints[b]) - 2.0 * rc).max(0.0),
                (None, None) => f64::INFINITY,
            },
        )
    };
    let hk = hk_at(1, 0.0);
    let slack = 2.0 * radius * n as f64;
    let d = (hk - slack).max(hk_at(1, radius)).max(0.0);
    let holds = n as f64 * hold_s;
    let fits_k = |k: usize, d: f64| -> bool {
        limits
            .usable_s()
            .is_none_or(|u| k as f64 * (u - o) >= holds + d / speed - 1e-9)
            && limits.usable_m().is_none_or(|u| k as f64 * u >= d - 1e-9)
    };
    let mut k = 1usize;
    let mut tour_k = d;
    if limits.any() {
        while k < n && !fits_k(k, d) {
            k += 1;
        }
        while k < n {
            tour_k = hk_at(k, radius).max(d);
            if fits_k(k, tour_k) {
                break;
            }
            k += 1;
        }
    }
    // Far points: a and b conflict when no home can fly both in one sortie.
    let conflict = |a: usize, b: usize| -> bool {
        homes.iter().zip(overheads_s).all(|(&h, &oh)| {
            let len = (dist(h, checkpoints[a]) - radius).max(0.0)
                + (dist(checkpoints[a], checkpoints[b]) - 2.0 * radius).max(0.0)
                + (dist(checkpoints[b], h) - radius).max(0.0);
            limits
                .usable_s()
                .is_some_and(|u| oh + 2.0 * hold_s + len / speed > u)
                || limits.usable_m().is_some_and(|u| len > u)
        })
    };
    let mut by_far: Vec<usize> = (0..n).collect();
    by_far.sort_by(|&a, &b| near_d[b].total_cmp(&near_d[a]).then(a.cmp(&b)));
    let mut clique: Vec<usize> = Vec::new();
    let mut proven = true;
    let mut packing = 0;
    if limits.any() {
        for &c in &by_far {
            if clique.iter().all(|&q| conflict(q, c)) {
                clique.push(c);
            }
        }
        // The greedy clique is the start of the exact maximum clique (as in the single-home
        // bound); any clique found is a valid bound.
        let adj = sortie::Bits::graph(n, conflict);
        let (exact, done) = sortie::max_clique(&adj, n, clique.clone(), sortie::CLIQUE_NODES);
        clique = exact;
        proven = done;
        // The clique packing of the single-home bound, with "fits" meaning "fits from some
        // home": in a split into exactly `clique.len()` sorties, each member's sortie flies
        // from one home, and from that home the member with any one or two of its other
        // checkpoints fits, so the argument of `sortie::clique_packing` holds unchanged.
        let triple_fits = |a: usize, b: usize, c: usize| -> bool {
            homes.iter().zip(overheads_s).any(|(&h, &oh)| {
                let dh = |x: usize| (dist(h, checkpoints[x]) - radius).max(0.0);
                let dd = |x: usize, y: usize| {
                    (dist(checkpoints[x], checkpoints[y]) - 2.0 * radius).max(0.0)
                };
                let walk = |x: usize, y: usize, z: usize| dh(x) + dd(x, y) + dd(y, z) + dh(z);
                let len = walk(a, b, c).min(walk(b, a, c)).min(walk(a, c, b));
                limits
                    .usable_s()
                    .is_none_or(|u| oh + 3.0 * hold_s + len / speed <= u)
                    && limits.usable_m().is_none_or(|u| len <= u)
            })
        };
        packing = sortie::clique_packing(n, &clique, &|a, b| !conflict(a, b), &triple_fits);
    }
    // The set-partition bound on the contracted homes: a sortie from home h flies every
    // subset's walk at least on the contracted metric, with at least the least overhead.
    let partition = limits.any().then(|| {
        let dh: Vec<f64> = near_d.iter().map(|&x| (x - radius).max(0.0)).collect();
        let dd: Vec<f64> = (0..n * n)
            .map(|q| (dist(checkpoints[q / n], checkpoints[q % n]) - 2.0 * radius).max(0.0))
            .collect();
        super::sortie_partition::partition_bound(
            n,
            &dh,
            &dd,
            &sortie::partition_fits(limits, o, speed, hold_s),
            k.max(clique.len()).max(packing).max(1),
            sortie::PARTITION_SETS,
            sortie::PARTITION_NODES,
            "straight",
        )
    });
    let by_partition = partition.as_ref().map_or(1, |p| p.count);
    HomesBound {
        count: k.max(clique.len()).max(packing).max(by_partition).max(1),
        by_partition,
        partition,
        by_length: k,
        by_far_points: clique.len(),
        by_clique_packing: packing,
        far_points_proven: proven,
        far_points: clique,
        tour_lower_k_m: tour_k,
        tour_lower_m: hk,
        overhead_s: o,
        formula: HOMES_BOUND_FORMULA,
    }
}

/// Held-Karp 1-tree lower bound (subgradient ascent, best 1-tree kept) on the shortest
/// Hamiltonian cycle of a graph of `copies` home nodes (`None`; never joined to each other)
/// and `n` checkpoints (`Some(i)`), with edge weights `w`. `copies` closed sorties through all
/// the checkpoints, each from the (contracted) home, are one such cycle, so the value bounds
/// their total length from below. The 1-tree bound holds for any weights.
pub fn held_karp_matrix(
    n: usize,
    copies: usize,
    w: &dyn Fn(Option<usize>, Option<usize>) -> f64,
) -> f64 {
    if n == 0 {
        return 0.0;
    }
    if n == 1 {
        return 2.0 * w(None, Some(0));
    }
    // sortie's 1-tree ascent with point 0 the contracted home (taken `copies` times) and
    // point i + 1 checkpoint i; weights capped where the copies' own separation is.
    const APART: f64 = 1e12;
    let node = |i: usize| (i > 0).then(|| i - 1);
    sortie::held_karp_weights(n + 1, copies, &|i, j| w(node(i), node(j)).min(APART))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small LCG for the brute-force instances (deterministic).
    fn lcg(s: &mut u64) -> f64 {
        *s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*s >> 11) as f64 / (1u64 << 53) as f64
    }

    /// The shortest closed tour from `h` through `pts` (all permutations).
    fn best_tour(h: [f64; 2], pts: &[[f64; 2]]) -> f64 {
        fn perm(h: [f64; 2], rest: &mut Vec<[f64; 2]>, at: [f64; 2], acc: f64, best: &mut f64) {
            if acc >= *best {
                return;
            }
            if rest.is_empty() {
                *best = best.min(acc + dist(at, h));
                return;
            }
            for i in 0..rest.len() {
                let p = rest.remove(i);
                perm(h, rest, p, acc + dist(at, p), best);
                rest.insert(i, p);
            }
        }
        let mut best = f64::INFINITY;
        perm(h, &mut pts.to_vec(), h, 0.0, &mut best);
        best
    }

    /// The true fewest sorties (each a closed tour from one home, straight lines, Rc = 0) by
    /// exhaustive search over the subsets: `None` when some checkpoint fits no sortie.
    #[allow(clippy::too_many_arguments)]
    fn brute_force(
        pts: &[[f64; 2]],
        homes: &[[f64; 2]],
        o: &[f64],
        hold: f64,
        v: f64,
        limits: &Limits,
    ) -> Option<usize> {
        let n = pts.len();
        let full = (1usize << n) - 1;
        let feasible: Vec<bool> = (0..=full)
            .map(|mask| {
                if mask == 0 {
                    return true;
                }
                let sub: Vec<[f64; 2]> = (0..n)
                    .filter(|&i| mask >> i & 1 == 1)
                    .map(|i| pts[i])
                    .collect();
                homes.iter().zip(o).any(|(&h, &oh)| {
                    let len = best_tour(h, &sub);
                    let t = oh + hold * sub.len() as f64 + len / v;
                    limits.usable_s().is_none_or(|u| t <= u)
                        && limits.usable_m().is_none_or(|u| len <= u)
                })
            })
            .collect();
        let mut best = vec![usize::MAX; full + 1];
        best[0] = 0;
        for mask in 1..=full {
            let low = mask & mask.wrapping_neg();
            let mut sub = mask;
            while sub > 0 {
                if sub & low != 0 && feasible[sub] && best[mask ^ sub] != usize::MAX {
                    best[mask] = best[mask].min(best[mask ^ sub] + 1);
                }
                sub = (sub - 1) & mask;
            }
        }
        (best[full] != usize::MAX).then_some(best[full])
    }

    #[test]
    fn the_bound_never_exceeds_the_true_fewest_sorties_from_several_homes() {
        let mut s = 0x4f4du64;
        let mut above_one = 0;
        let mut tight = 0;
        let mut raised_by_packing = 0;
        let mut raised_by_partition = 0;
        let mut cases = 0;
        for case in 0..60 {
            let n = 3 + case % 4; // 3..6 checkpoints
            let nh = 2 + case % 2; // 2 or 3 homes
            let pts: Vec<[f64; 2]> = (0..n)
                .map(|_| [lcg(&mut s) * 10_000.0, lcg(&mut s) * 10_000.0])
                .collect();
            let homes: Vec<[f64; 2]> = (0..nh)
                .map(|_| [lcg(&mut s) * 10_000.0, lcg(&mut s) * 10_000.0])
                .collect();
            let o: Vec<f64> = (0..nh).map(|_| 60.0 + 120.0 * lcg(&mut s)).collect();
            let hold = if case % 3 == 0 { 20.0 } else { 0.0 };
            let v = 10.0;
            let minutes = 15.0 + 40.0 * lcg(&mut s);
            let limits = if case % 5 == 4 {
                Limits {
                    max_distance_m: Some(12_000.0 + 25_000.0 * lcg(&mut s)),
                    ..Limits::none()
                }
            } else {
                Limits {
                    endurance_s: Some(minutes * 60.0),
                    ..Limits::none()
                }
            };
            let Some(opt) = brute_force(&pts, &homes, &o, hold, v, &limits) else {
                continue;
            };
            cases += 1;
            let b = lower_bound(&pts, &homes, &o, hold, v, 0.0, &limits);
            assert!(
                b.count <= opt,
                "case {case}: bound {} > optimum {opt}: {b:?}",
                b.count
            );
            // With a camera radius the bound only gets smaller (the flown sorties may be).
            let br = lower_bound(&pts, &homes, &o, hold, v, 200.0, &limits);
            assert!(br.count <= b.count, "case {case}");
            above_one += usize::from(b.count > 1);
            tight += usize::from(b.count == opt);
            raised_by_packing +=
                usize::from(b.by_clique_packing > b.by_far_points.max(b.by_length));
            raised_by_partition += usize::from(
                b.by_partition > b.by_clique_packing.max(b.by_far_points).max(b.by_length),
            );
        }
        eprintln!(
            "{cases} feasible cases, bound > 1 in {above_one}, exact in {tight}, \
             raised by the clique packing in {raised_by_packing}, by the partition in \
             {raised_by_partition}"
        );
        // Not vacuous: most instances are feasible, the bound is often above 1 and often exact.
        assert!(cases >= 30, "{cases}");
        assert!(above_one >= 10, "{above_one} of {cases}");
        assert!(tight >= cases / 3, "{tight} of {cases}");
        // The packing part is exercised (and so checked against the optimum) at least once.
        assert!(raised_by_packing >= 1, "{raised_by_packing}");
    }

    #[test]
    fn a_home_far_from_everything_does_not_lower_the_bound_below_the_one_home_bound() {
        // Contracting adds a home: the bound may only fall (or stay), never rise; and a home
        // so far away that it helps nobody leaves the bound of the near home alone.
        let pts: Vec<[f64; 2]> = (0..6)
            .map(|i| [1000.0 * i as f64, 500.0 * (i % 2) as f64])
            .collect();
        let near = [[0.0, 0.0]];
        let far = [[0.0, 0.0], [1e7, 1e7]];
        let limits = Limits {
            endurance_s: Some(600.0),
            ..Limits::none()
        };
        let a = lower_bound(&pts, &near, &[60.0], 0.0, 10.0, 0.0, &limits);
        let b = lower_bound(&pts, &far, &[60.0, 60.0], 0.0, 10.0, 0.0, &limits);
        assert!(a.count >= 2, "{a:?}");
        assert_eq!(a.count, b.count, "{a:?} {b:?}");
    }

    #[test]
    fn every_checkpoint_goes_to_its_nearest_home_ties_to_the_first() {
        let d = HomeDistances {
            d: vec![vec![1.0, 5.0, 3.0], vec![2.0, 4.0, 3.0]],
            metric: "safe",
        };
        assert_eq!(assign(&d), [0, 1, 0]);
        assert_eq!(groups(&assign(&d), 3), [vec![0, 2], vec![1], vec![]]);
    }

    #[test]
    fn duplicated_or_bad_homes_and_forced_counts_are_usage_errors() {
        let two = [(40.2, -105.6), (40.5, -105.8)];
        assert!(validate(&two, None).is_ok());
        assert!(validate(&two[..1], Some(3)).is_ok(), "one home: as before");
        let e = validate(&two, Some(3)).unwrap_err();
        assert_eq!(e.exit, Exit::Usage);
        assert!(format!("{:#}", e.error).contains("--sorties 3"));
        let dup = [(40.2, -105.6), (40.5, -105.8), (40.2, -105.600_000_1)];
        let e = validate(&dup, None).unwrap_err();
        assert_eq!(e.exit, Exit::Usage);
        let msg = format!("{:#}", e.error);
        assert!(
            msg.contains("--home #3") && msg.contains("--home #1"),
            "{msg}"
        );
        let e = validate(&[(40.2, -105.6), (f64::NAN, 1.0)], None).unwrap_err();
        assert_eq!(e.exit, Exit::Usage);
    }
}
