//! Sorties (issue #16.2): when one closed tour does not fit the endurance, split the checkpoints
//! into sorties, each a closed tour from home planned with the configured method (GA_5 by
//! default) through the same planner, built and checked the same way, each within the
//! endurance with the reserve.
//!
//! The approach is **route-first / split**:
//!
//! 1. **Reference tour.** The obstacle-aware ordering of the planner ([`safe_tour::safe_tour`]: Ant
//!    System + 2-opt/Or-opt on the shortest *safe* distances at the ceiling) orders all the
//!    checkpoints in one closed tour. The distance from home to every checkpoint is a
//!    Dijkstra search on the same safe-cell map ([`SafeMap`], 8-connected, a grid path: at
//!    most 8% longer than the shortest safe way).
//! 2. **Split.** The tour is cut into consecutive runs, each flown as home -> run -> home. A
//!    dynamic programme over every rotation of the cyclic tour picks the cuts with the fewest
//!    sorties and, among those, the least total estimated time ([`estimate_run`]: takeoff and
//!    landing, the legs at the horizontal speed times an inflation [`ALPHA`] = 1.0, hold
//!    times). Runs that are not tour neighbours are then merged while two of them, flown one
//!    after the other, fit ([`merge_runs`]), and the split is improved by local search between
//!    sorties on the safe distance matrix ([`improve_split`]: route elimination with
//!    ejections, relocate, swap, 2-opt*, 2-opt / Or-opt within a sortie; deterministic), then
//!    by ruin and recreate ([`search_exact`], [`super::sortie_search`]: string removals and
//!    greedy reinsertion with blinks, annealed, with fleet minimisation; from the one seed).
//!    The search's routes are then flown only on safe distances: every leg they use that the
//!    matrix did not hold (its straight line times [`UNKNOWN_FACTOR`], or the landmarks' lower
//!    bound where that is longer, [`Landmarks`]: the straight line underestimates a way round a
//!    ridge) is computed on the safe-cell map ([`refine_routes`]) and the search is run again on
//!    the corrected matrix, up to [`EXACT_ROUNDS`] times.
//!    `--sorties N` instead asks for exactly N runs with the smallest longest run.
//! 3. **Plan each.** Every run is planned as its own problem (its checkpoints plus home as a
//!    point the tour must pass) with a sub-seed of the one `--seed` ([`sub_seed`]), built and
//!    checked as flown ([`flight::build_and_check_at`]), and its flight time estimated from the
//!    built mission's items ([`endurance::estimate`]). A sortie over the limit is first
//!    repaired ([`repair`]: its cheapest checkpoints moved into planned sorties that have slack
//!    by their calibrated estimates, the touched sorties planned again, kept when all fit),
//!    else split in two (the same programme on its own checkpoints) and both halves planned
//!    again, until every sortie fits.
//! 4. **Calibrate.** The largest ratio of a built sortie's flown distance to its reference
//!    distance is the inflation the split could have used; when it is below [`ALPHA`] the split
//!    is cut again with it raised by 2 and 1 times [`CALIBRATION_MARGIN`] and with it alone
//!    (each at most [`TIGHT_ALPHA`]; else with [`TIGHT_ALPHA`]); the first of those splits with
//!    fewer sorties than the first split and than the planned sorties is planned (step 3) and
//!    kept when it ends with fewer sorties ([`Calibration`] in `plan.json`); it is not planned
//!    when at least as many of its sorties as it would save fit by its estimate but are over
//!    the limits at the median built ratio (expected to save nothing).
//! 5. **Eliminate after planning.** With each planned sortie's calibrated estimate (its flown
//!    distance over the reference length of the order it flew), the shortest sorties are
//!    dissolved into the others ([`eliminate_planned`]), the touched sorties planned again and
//!    kept when all fit, within fixed bounds on failures and re-planned checkpoints
//!    ([`Learned`] in `plan.json`).
//!
//! The lower bound reported with the split ([`LowerBound`]) holds for every split into closed
//! sorties from home, not only this one: a Held-Karp bound of the straight-line tour through
//! `k` copies of home and all checkpoints, less `2 n Rc`, against `k` usable endurances less
//! each sortie's climb and descent, and the checkpoints that pairwise cannot share a sortie.

use anyhow::anyhow;
use rayon::prelude::*;

use super::flight;
use super::sortie_bound::TerrainDistances;
use super::sortie_partition::{partition_bound, PartitionBound};
use super::AppError;
use crate::error::Exit;
use crate::geodesy::planar_dist as dist;
use crate::geodesy::LocalFrame;
use crate::mission::build::{BuildOptions, Built};
use crate::mission::check::CheckReport;
use crate::mission::endurance::{self, FlightTime, Limits, Model};
use crate::mission::PlannedRoute;
use crate::plan::cache::CellMaxLattice;
use crate::plan::geodesic::SafeMap;
use crate::plan::safe_tour;
use crate::plan::{self, Method, PlanResult, Problem, Settings};
use crate::terrain::Terrain;

/// Inflation of the reference distances in the split's estimate: the planned spline and the
/// waypoint legs are longer than the safe polyline (measured on the benchmark; a sortie over
/// the limit after planning is split again, so this only steers the first cut).
pub const ALPHA: f64 = 1.0;
/// The inflation of the second, tighter split tried when the built sorties flew at or above
/// their estimates (see [`plan_sorties`]).
pub const TIGHT_ALPHA: f64 = 0.97;
/// The margin over the calibration ratio of the first calibrated inflation tried (twice it,
/// then once, then none: see [`plan_sorties`]).
pub const CALIBRATION_MARGIN: f64 = 0.02;
/// Rounds of re-splitting sorties that came out over the limit.
pub const MAX_ROUNDS: usize = 6;
/// Largest `--sorties`.
pub const MAX_SORTIES: usize = 999;

/// What `plan` does about endurance and sorties.
#[derive(Debug, Clone, PartialEq)]
pub struct SortieOptions {
    /// The endurance / distance limits (none: one tour, never split unless `force`).
    pub limits: Limits,
    /// `--sorties N`: exactly this many sorties.
    pub force: Option<usize>,
}

impl Default for SortieOptions {
    fn default() -> Self {
        SortieOptions {
            limits: Limits::none(),
            force: None,
        }
    }
}

impl SortieOptions {
    /// True when no limit and no forced count is given: plan one tour, as without this feature.
    pub fn inactive(&self) -> bool {
        !self.limits.any() && self.force.is_none()
    }
    /// Check the numbers.
    pub fn validate(&self) -> Result<(), AppError> {
        self.limits
            .validate()
            .map_err(|e| AppError::new(Exit::Usage, anyhow!(e)))?;
        if let Some(n) = self.force {
            if !(1..=MAX_SORTIES).contains(&n) {
                return Err(AppError::new(
                    Exit::Usage,
                    anyhow!("--sorties {n}: need a number from 1 to {MAX_SORTIES}"),
                ));
            }
        }
        Ok(())
    }
}

/// The sub-seed of sortie `k` in re-split round `round` (splitmix64 of the one seed, the round
/// and the index): the same `--seed` gives the same sorties.
pub fn sub_seed(seed: u64, round: usize, k: usize) -> u64 {
    let mut z = seed
        ^ (0x5EED_0000_0000_0000u64)
            .wrapping_add((round as u64) << 32)
            .wrapping_add(k as u64)
            .wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The costs the split works on.
#[derive(Debug, Clone)]
pub struct Costs {
    /// The reference tour (checkpoint indices).
    pub order: Vec<usize>,
    /// `leg[k]`: safe distance from `order[k]` to `order[k + 1]` (cyclic), metres.
    pub leg: Vec<f64>,
    /// Safe distance from home to each checkpoint (by checkpoint index), metres.
    pub home: Vec<f64>,
    /// Horizontal speed, m/s.
    pub speed: f64,
    /// Takeoff and landing of one sortie, seconds.
    pub overhead_s: f64,
    /// Hold time at each checkpoint, seconds.
    pub hold_s: f64,
    /// Row-major `n x n` reference distances between checkpoints where known (the pulled safe
    /// paths of each checkpoint's nearest others, or straight lines in the fallback), `+inf`
    /// where not computed; empty when no matrix was computed (the improvement of the split,
    /// [`improve_split`], then uses the tour legs and straight lines).
    pub pair: Vec<f64>,
    /// Wall time of the reference ordering and of the home distances, seconds.
    pub timings: CostTimings,
    /// The safe-cell map and the ordering's safe distances, kept so that a pair the split's
    /// routes use without a computed distance can be computed ([`refine_routes`]); `None` on
    /// straight lines.
    pub refiner: Option<std::sync::Arc<std::sync::Mutex<Refiner>>>,
    /// Grid distances from a few far-apart points to every checkpoint, for a terrain-aware
    /// estimate of a pair the metric does not know ([`Landmarks::bound`]); empty on straight
    /// lines and in hand-built costs.
    pub landmarks: Landmarks,
}

/// Landmarks (the ALT lower bound of A* search, Goldberg and Harrelson 2005): grid distances
/// from [`LANDMARKS`] points spread over the set (home, then the checkpoints farthest from
/// those chosen, by straight lines) to every checkpoint. Where the terrain forces a detour,
/// the triangle inequality `d(a, b) >= |d(L, a) - d(L, b)|` sees it where the straight line
/// does not (issue #16: on Kauai's land a pair across the ridges that the straight-line guess
/// put at 12.5 km flies 49.6 km round them, and the split's search kept choosing such pairs).
#[derive(Debug, Clone, Default)]
pub struct Landmarks {
    /// `rows[l][a]`: grid distance from landmark `l` to checkpoint `a` (with the offsets to the
    /// cell centres, [`grid_distances_from`]), `+inf` where not reached or not used (a
    /// checkpoint joined by a way out on a finer map).
    pub rows: Vec<Vec<f64>>,
    /// Taken off each difference before the grid's worst detour factor is divided out: the
    /// two checkpoints' offsets from their cells and their move within the camera radius on
    /// the ordering's map, `2 (Rc + cell)`.
    pub slack: f64,
}

/// How many landmarks [`safe_costs`] computes (home and the farthest checkpoints): one grid
/// search each, as the distances from home.
pub const LANDMARKS: usize = 6;

impl Landmarks {
    /// The landmarks' lower bound on the safe distance between checkpoints `a` and `b`:
    /// `(max_l |rows[l][a] - rows[l][b]| - slack) / OCTILE_FACTOR`, at least 0 (0 without
    /// landmarks or where none reached both).
    pub fn bound(&self, a: usize, b: usize) -> f64 {
        let mut best = 0.0f64;
        for r in &self.rows {
            let (x, y) = (r[a], r[b]);
            if x.is_finite() && y.is_finite() {
                best = best.max((x - y).abs());
            }
        }
        ((best - self.slack) / crate::plan::geodesic::OCTILE_FACTOR).max(0.0)
    }

    /// Landmarks on `map`: home, then repeatedly the checkpoint of `pts` farthest (straight)
    /// from those chosen, `count` in all (fewer when the points run out); their grid distances
    /// to `targets` (each checkpoint's search point), in parallel, but home's, which the
    /// caller has computed already (`(home, its grid distances to targets)`,
    /// [`grid_distances_each`]). Checkpoints marked in `skip` get `+inf` in every row.
    pub fn new(
        map: &SafeMap,
        (home, home_each): ([f64; 2], Vec<Option<f64>>),
        pts: &[[f64; 2]],
        targets: &[[f64; 2]],
        skip: &[bool],
        count: usize,
        radius: f64,
    ) -> Self {
        use rayon::prelude::*;
        let mut chosen = vec![home];
        let mut near: Vec<f64> = pts.iter().map(|&p| dist(p, home)).collect();
        while chosen.len() < count {
            let Some((k, &d)) = near
                .iter()
                .enumerate()
                .filter(|&(k, _)| !skip[k])
                .max_by(|a, b| a.1.total_cmp(b.1).then(b.0.cmp(&a.0)))
            else {
                break;
            };
            if d <= 0.0 {
                break;
            }
            let p = pts[k];
            chosen.push(p);
            for (q, d) in pts.iter().zip(near.iter_mut()) {
                *d = d.min(dist(*q, p));
            }
        }
        let row = |each: Vec<Option<f64>>| -> Vec<f64> {
            each.into_iter()
                .zip(skip)
                .map(|(d, &s)| match d {
                    Some(d) if !s => d,
                    _ => f64::INFINITY,
                })
                .collect()
        };
        let others: Vec<Vec<f64>> = chosen[1..]
            .par_iter()
            .filter_map(|&l| grid_distances_each(map, l, targets).map(row))
            .collect();
        let rows: Vec<Vec<f64>> = std::iter::once(row(home_each)).chain(others).collect();
        Landmarks {
            rows,
            slack: 2.0 * (radius + map.step()),
        }
    }
}

/// See [`Costs::refiner`].
pub struct Refiner {
    map: SafeMap,
    geo: crate::plan::geodesic::Geodesic,
    sc: crate::plan::geodesic::Scratch,
}

impl std::fmt::Debug for Refiner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Refiner")
            .field("checkpoints", &self.geo.len())
            .finish_non_exhaustive()
    }
}

/// The metric's length of a pair found not connected by [`refine_routes`] (finite, so that
/// sums stay comparable; no route with it fits).
pub const DISCONNECTED_M: f64 = 1e12;

/// Compute the safe distance of every leg between two checkpoints of `routes` that the
/// metric only knew by its straight-line fallback ([`UNKNOWN_FACTOR`]; issue #16: at 1,000
/// checkpoints such legs were the sorties that flew 5-8% over their estimates, around the
/// terrain the straight line crosses), and store it in `c.pair`; returns how many were computed.
pub fn refine_routes(c: &mut Costs, routes: &[Vec<usize>]) -> usize {
    let Some(refiner) = c.refiner.clone() else {
        return 0;
    };
    let Ok(mut guard) = refiner.lock() else {
        return 0;
    };
    let Refiner { map, geo, sc } = &mut *guard;
    let n = c.home.len();
    if c.pair.len() != n * n || geo.len() != n {
        return 0;
    }
    let m = c.order.len();
    let mut pos = vec![usize::MAX; n];
    for (k, &i) in c.order.iter().enumerate() {
        pos[i] = k;
    }
    let tour = |a: usize, b: usize| {
        let (pa, pb) = (pos[a], pos[b]);
        pa < m && pb < m && ((pa + 1) % m == pb || (pb + 1) % m == pa)
    };
    let mut count = 0;
    for r in routes {
        for w in r.windows(2) {
            let (a, b) = (w[0], w[1]);
            if a == b || tour(a, b) || c.pair[a * n + b].is_finite() {
                continue;
            }
            let d = if geo.refine(map, a, b, sc) && geo.dist(a, b).is_finite() {
                geo.dist(a, b)
            } else {
                DISCONNECTED_M
            };
            c.pair[a * n + b] = d;
            c.pair[b * n + a] = d;
            count += 1;
        }
    }
    count
}

/// Wall times of [`safe_costs`] / [`straight_costs`], seconds.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct CostTimings {
    /// The safe-cell map and the reference tour (obstacle-aware ordering, or the
    /// straight-line Ant System).
    pub ordering_s: f64,
    /// The Dijkstra search from home on that map.
    pub home_distances_s: f64,
    /// The pairwise safe matrix for [`improve_split`] (each checkpoint's nearest others).
    pub pair_matrix_s: f64,
    /// True when the straight-line fallback was used.
    pub straight_fallback: bool,
}

impl Costs {
    /// The estimated flight time and distance of a sortie flying `dist` metres of reference
    /// distance through `count` checkpoints, with the inflation `alpha`.
    pub fn estimate(&self, dist: f64, count: usize, alpha: f64) -> (f64, f64) {
        let d = alpha * dist;
        (
            self.overhead_s + d / self.speed + self.hold_s * count as f64,
            d,
        )
    }

    /// The reference tour: one closed tour from home through all checkpoints (the tour plus
    /// its cheapest detour through home), estimated without inflation: `(seconds, metres)`.
    pub fn reference(&self) -> (f64, f64) {
        let n = self.order.len();
        let tour: f64 = self.leg.iter().sum();
        let detour = (0..n)
            .map(|k| self.home[self.order[k]] + self.home[self.order[(k + 1) % n]] - self.leg[k])
            .fold(f64::INFINITY, f64::min);
        self.estimate(tour + detour.max(0.0), n, 1.0)
    }
}

/// A lower bound on the number of sorties that holds for **every** split of the checkpoints
/// into closed sorties from home (not only ours), with its parts for `plan.json`.
///
/// Within the mission model (each sortie takes off from home, climbs to the flight altitude,
/// flies its legs at the horizontal speed `v`, holds `hold` seconds at each of its
/// checkpoints, and lands at home: the unavoidable per-sortie overhead `o` is the climb and the
/// descent), with `U` the usable endurance (endurance less the reserve), `U_m` the usable
/// distance, `n` checkpoints, `Rc` the camera radius:
///
/// * **by length**: the union of the `k` sorties is one closed walk through home that passes
///   within `Rc` of every checkpoint, so the sum of their horizontal lengths is at least
///   `D = HK - 2 n Rc`, where `HK` is a Held-Karp (1-tree, subgradient) lower bound on the
///   shortest closed tour through home and the checkpoints in straight lines (any flown path,
///   detours included, is at least as long; a walk passing within `Rc` of a point is at most
///   `2 Rc` shorter than one through it). The `k` sorties together take at least
///   `k o + n hold + D / v`, which is at most `k U`, so `k >= (n hold + D / v) / (U - o)`; and
///   `k >= D / U_m` for the distance limit. Tighter: with home taken `k` times (copies that
///   no edge joins), `k` sorties are one Hamiltonian cycle of that graph; on the camera-disk
///   metric `d'(a, b) = max(0, |ab| - 2 Rc)`, `d'(h, a) = max(0, |ha| - Rc)` (the path between
///   the closest approaches to `a` and `b` is at least the straight line between them, at
///   least `|ab| - 2 Rc`; see [`held_karp_homes_r`]) their lengths sum to at least
///   `D_k = max(HK'_k, HK - 2 n Rc)` (every sortie's out-and-back counts; `HK'_k >= HK_k - 2 n
///   Rc` on any one cycle, and larger where checkpoints are closer than `2 Rc`); the least `k`
///   with `k (U - o) >= n hold + D_k / v` (and `k U_m >= D_k`) is at most the optimum's count.
/// * **by far points**: two checkpoints `a`, `b` cannot share a sortie when the shortest such
///   sortie, `o + 2 hold + (d'(h, a) + d'(a, b) + d'(b, h)) / v` (straight lines), is over `U` (or
///   its length over `U_m`); the checkpoints of a set that pairwise cannot share (a clique of
///   that conflict graph: greedily from the farthest, then the maximum clique by branch and
///   bound, [`max_clique`]) each need their own sortie.
/// * **on the terrain metric** ([`lower_bound_with`], [`TerrainBound`]): every straight-line
///   distance above (home to a checkpoint's disk, between two disks) is raised to the larger
///   of it and the terrain lower bound of [`sortie_bound`](super::sortie_bound) (a Dijkstra
///   search on a grid of blocks whose free region holds every point where the ground is not
///   above the ceiling less the clearance; the proof is in that module), in the far-point
///   conflict test, the packing's triples and, up to
///   [`ALL_PAIRS_UP_TO`](super::sortie_bound::ALL_PAIRS_UP_TO) checkpoints, the Held-Karp
///   bounds; above that only the [`FAR_SOURCES`](super::sortie_bound::FAR_SOURCES) farthest
///   checkpoints get their own search (the conflict test uses it for their pairs).
/// * **by set partition** ([`sortie_partition`](super::sortie_partition)): a sortie's set `S`
///   has every subset `T` admissible (`o + LB(T) / v + |T| hold <= U`, `LB(T)` the least walk
///   home -> `T` -> home on `d'`), so the least number of such sets that cover every
///   checkpoint is a bound: the exact optimum of the relaxation the three parts above relax
///   further, computed up to 64 checkpoints within caps on the sets and the search (a capped
///   run does not raise the bound past the other parts).
///
/// The bound is the largest of these (and at least 1).
#[derive(Debug, Clone, serde::Serialize)]
pub struct LowerBound {
    /// The bound: the largest of [`LowerBound::count_straight`], the terrain-aware count and
    /// the set-partition bound.
    pub count: usize,
    /// The bound with straight lines only (all the other fields below but `terrain`, and the
    /// set-partition bound when it is on straight lines).
    pub count_straight: usize,
    /// The set-partition bound ([`sortie_partition`](super::sortie_partition)): the least
    /// number of admissible sets covering every checkpoint, or where its caps stopped it
    /// (1 without limits).
    pub by_partition: usize,
    /// How the set-partition bound was reached (`None` without limits).
    pub partition: Option<PartitionBound>,
    /// The far-points clique on the terrain metric (`None` without it).
    pub by_far_points_terrain: Option<usize>,
    /// The length bound on the terrain metric (`None` without it).
    pub by_length_terrain: Option<usize>,
    /// Wall time of the terrain metric (grid and Dijkstra searches), seconds.
    pub terrain_metric_s: Option<f64>,
    /// Wall time of the whole bound (terrain metric included), seconds.
    pub bound_s: f64,
    /// The terrain-aware parts ([`lower_bound_with`]).
    pub terrain: Option<TerrainBound>,
    /// The length bound `ceil((n hold + D / v) / (U - o))` (and `ceil(D / U_m)`).
    pub by_length: usize,
    /// The length bound with one home (`D = HK - 2 n Rc` for every `k`).
    pub by_length_one_home: usize,
    /// `HK'_k` at the bound's `k` (home taken `k` times, camera-disk metric), metres.
    pub tour_lower_k_m: f64,
    /// The far-points bound (size of the clique found).
    pub by_far_points: usize,
    /// The clique bound raised by one when the other checkpoints cannot all join the clique's
    /// sorties ([`clique_packing`]).
    pub by_clique_packing: usize,
    /// True when the clique is proven a maximum clique of the conflict graph (the branch and
    /// bound finished within [`CLIQUE_NODES`] nodes); either way it is a valid bound.
    pub far_points_proven: bool,
    /// `HK`, metres.
    pub tour_lower_m: f64,
    /// `HK(d')`: the Held-Karp bound on the camera-disk metric `d'` with one home, metres
    /// (at least `HK - 2 n Rc` on the same tour, larger where checkpoints are closer than
    /// `2 Rc`).
    pub tour_lower_disk_m: f64,
    /// `2 n Rc`, metres (the slack of the older bound `HK - 2 n Rc`, kept for comparison).
    pub radius_slack_m: f64,
    /// Per-sortie overhead `o` (climb and descent), seconds.
    pub overhead_s: f64,
    /// The horizontal speed `v` of the time model, m/s.
    pub speed_m_s: f64,
    /// The hold `hold` at each checkpoint of the time model (`--hover`), seconds.
    pub hold_s: f64,
    /// The checkpoints of the clique (indices).
    pub far_points: Vec<usize>,
    /// `ceil(T_ref / U)` with `T_ref` the reference tour's estimate: not a bound (the
    /// reference tour is a heuristic), kept for comparison with earlier reports.
    pub reference_ratio: usize,
    /// The formula in words.
    pub formula: &'static str,
}

/// The parts of [`LowerBound`] on the terrain metric ([`lower_bound_with`]).
#[derive(Debug, Clone, serde::Serialize)]
pub struct TerrainBound {
    /// The terrain-aware bound: the largest of the three below.
    pub count: usize,
    /// Least `k` with `k (U - o) >= n hold + D_k / v` on the terrain metric's Held-Karp
    /// bounds (the straight-line one when not every pair was searched).
    pub by_length: usize,
    /// The Held-Karp bound with one home on the terrain-and-disk metric, metres.
    pub tour_lower_m: Option<f64>,
    /// The clique of checkpoints that pairwise cannot share a sortie on the terrain metric.
    pub by_far_points: usize,
    /// That clique raised by one when the others cannot all join its sorties.
    pub by_clique_packing: usize,
    /// True when that clique is a proven maximum clique.
    pub far_points_proven: bool,
    /// Its checkpoints.
    pub far_points: Vec<usize>,
    /// Blocks of the grid (its free ring included), free ones, and the block side, metres.
    pub blocks: usize,
    /// Free blocks.
    pub free_blocks: usize,
    /// Block side, metres.
    pub block_m: f64,
    /// `R`, blocks.
    pub reach_blocks: usize,
    /// Checkpoints with their own Dijkstra search (every one up to
    /// [`ALL_PAIRS_UP_TO`](super::sortie_bound::ALL_PAIRS_UP_TO), else the farthest).
    pub searched_checkpoints: usize,
    /// True when every pair is known (the Held-Karp bound then uses the terrain metric).
    pub all_pairs: bool,
    /// True when the Held-Karp bound used the terrain metric.
    pub held_karp_on_terrain: bool,
    /// Checkpoints whose terrain distance from home is above the straight-line one.
    pub home_raised: usize,
    /// Pairs of checkpoints whose terrain distance is above the straight-line (disk) one.
    pub pairs_raised: usize,
    /// Wall time of the grid, seconds.
    pub grid_s: f64,
    /// Wall time of the Dijkstra searches, seconds.
    pub searches_s: f64,
}

/// The formula of [`LowerBound`] in one line.
pub const BOUND_FORMULA: &str = "max(least k with k*(U - o) >= n*hold + D_k/v and k*U_m >= D_k, \
     maximum clique (branch and bound from the greedy one) of checkpoints that pairwise cannot share a sortie, plus one when the others cannot all join its sorties (a member's sortie takes at most one other when no triple with it fits): o + 2*hold + (d'(h,a)+d'(a,b)+d'(b,h))/v > U); \
     D_k = max(HK'_k, HK - 2*n*Rc), HK'_k = Held-Karp 1-tree bound through k copies of home (never joined to each \
     other) and all checkpoints on the camera-disk metric d'(a,b) = max(0, |ab| - 2*Rc), d'(h,a) = max(0, |ha| - Rc) \
     (straight lines), HK = the same with one home at Rc = 0, o = climb + descent, U = endurance less reserve; \
     then the same parts with every straight distance raised to the terrain lower bound (Dijkstra on free blocks, \
     blocks above ceiling - clearance at every post removed) where computed (`terrain`); \
     and the set-partition bound (`partition`): the least number of sets S of checkpoints covering all, each with \
     every subset T admissible (o + LB(T)/v + |T|*hold <= U, LB(T) <= U_m; LB(T) = least walk home -> T -> home on d', \
     Held-Karp path DP), by exact search over the maximal such sets (on the terrain metric when every pair is known); \
     when a cap is hit it is not raised past the other parts";

/// The lower bound on the sortie count (see [`LowerBound`]), straight lines only.
pub fn lower_bound(
    checkpoints: &[[f64; 2]],
    home: [f64; 2],
    radius: f64,
    costs: &Costs,
    limits: &Limits,
) -> LowerBound {
    lower_bound_with(checkpoints, home, radius, costs, limits, None)
}

/// [`lower_bound`], raised by the terrain distances where given ([`TerrainBound`]): every
/// straight-line distance of the bound is replaced by the larger of it and the terrain lower
/// bound on the flown distance ([`sortie_bound`](super::sortie_bound)), in the far-point
/// conflict test, the clique packing's triples, and (when every pair is known) the Held-Karp
/// bounds with one and with `k` homes. Each part stays a valid lower bound (larger valid lower
/// bounds on each flown piece), so the count is the larger of the straight one and these.
pub fn lower_bound_with(
    checkpoints: &[[f64; 2]],
    home: [f64; 2],
    radius: f64,
    costs: &Costs,
    limits: &Limits,
    terrain: Option<&TerrainDistances>,
) -> LowerBound {
    let started = std::time::Instant::now();
    let n = checkpoints.len();
    let mut pts = Vec::with_capacity(n + 1);
    pts.push(home);
    pts.extend_from_slice(checkpoints);
    let hk = held_karp(&pts);
    let slack = 2.0 * radius * n as f64;
    // The camera-disk metric: a sortie passing within Rc of a and of b flies at least
    // max(0, |ab| - 2 Rc) between its closest approaches (max(0, |ha| - Rc) from home).
    let hk_disk = held_karp_homes_r(&pts, 1, radius);
    let d = (hk - slack).max(hk_disk).max(0.0);
    let (o, hold, v) = (costs.overhead_s, costs.hold_s, costs.speed);
    let holds = n as f64 * hold;
    // k sorties fit only if k (U - o) >= n hold + D_k / v and k U_m >= D_k.
    let fits_k = |k: usize, d: f64| -> bool {
        limits
            .usable_s()
            .is_none_or(|u| k as f64 * (u - o) >= holds + d / v - 1e-9)
            && limits.usable_m().is_none_or(|u| k as f64 * u >= d - 1e-9)
    };
    let mut by_one = 1usize;
    while by_one < n.max(1) && !fits_k(by_one, d) {
        by_one += 1;
    }
    // With k copies of home: D_k (the disk metric's Held-Karp bound through k copies of home)
    // grows with the out-and-backs; the least k for which k sorties could hold D_k is a bound
    // too (the optimum's count satisfies it).
    let mut by_homes = by_one;
    let mut tour_k = hk_disk;
    if limits.any() && n > 1 {
        while by_homes < n {
            tour_k = held_karp_homes_r(&pts, by_homes, radius);
            if fits_k(by_homes, tour_k.max(d)) {
                break;
            }
            by_homes += 1;
        }
    }
    let by_t = by_one.max(by_homes);
    let by_d = 1;
    // Far points: greedy clique of the conflict graph, farthest first.
    let conflict = |a: usize, b: usize| -> bool {
        let len = (dist(home, checkpoints[a]) - radius).max(0.0)
            + (dist(checkpoints[a], checkpoints[b]) - 2.0 * radius).max(0.0)
            + (dist(checkpoints[b], home) - radius).max(0.0);
        limits
            .usable_s()
            .is_some_and(|u| o + 2.0 * hold + len / v > u)
            || limits.usable_m().is_some_and(|u| len > u)
    };
    let mut by_far: Vec<usize> = (0..n).collect();
    by_far.sort_by(|&a, &b| {
        dist(home, checkpoints[b])
            .total_cmp(&dist(home, checkpoints[a]))
            .then(a.cmp(&b))
    });
    let mut clique: Vec<usize> = Vec::new();
    let mut proven = true;
    if limits.any() {
        for &c in &by_far {
            if clique.iter().all(|&q| conflict(q, c)) {
                clique.push(c);
            }
        }
        // The greedy clique is a start; the exact maximum clique (branch and bound, at most
        // CLIQUE_NODES nodes) can only be larger. Any clique found is a valid bound.
        let adj = Bits::graph(n, conflict);
        let (exact, done) = max_clique(&adj, n, clique.clone(), CLIQUE_NODES);
        clique = exact;
        proven = done;
    }
    // The clique's sorties and the other checkpoints (see clique_packing).
    let dh = |a: usize| (dist(home, checkpoints[a]) - radius).max(0.0);
    let dd = |a: usize, b: usize| (dist(checkpoints[a], checkpoints[b]) - 2.0 * radius).max(0.0);
    let triple_fits = |a: usize, b: usize, c: usize| -> bool {
        let walk = |x: usize, y: usize, z: usize| dh(x) + dd(x, y) + dd(y, z) + dh(z);
        let len = walk(a, b, c).min(walk(b, a, c)).min(walk(a, c, b));
        limits
            .usable_s()
            .is_none_or(|u| o + 3.0 * hold + len / v <= u)
            && limits.usable_m().is_none_or(|u| len <= u)
    };
    let packing = if limits.any() {
        clique_packing(n, &clique, &|a, b| !conflict(a, b), &triple_fits)
    } else {
        clique.len()
    };
    let (t_ref, _) = costs.reference();
    let reference_ratio = limits
        .usable_s()
        .map_or(1, |u| (t_ref / u).ceil().max(1.0) as usize);
    let parts_straight = by_t.max(by_d).max(clique.len()).max(packing).max(1);
    let terrain_part = terrain.filter(|t| t.home.len() == n).map(|t| {
        let home_raised = (0..n).filter(|&a| t.home[a] > dh(a)).count();
        let pairs_raised = (0..n)
            .flat_map(|a| (a + 1..n).map(move |b| (a, b)))
            .filter(|&(a, b)| t.pair[a * n + b] > dd(a, b))
            .count();
        let dh_t = |a: usize| dh(a).max(t.home[a]);
        let dd_t = |a: usize, b: usize| dd(a, b).max(t.pair[a * n + b]);
        let pair_len = |a: usize, b: usize| dh_t(a) + dd_t(a, b) + dh_t(b);
        let conflict_t = |a: usize, b: usize| -> bool {
            let len = pair_len(a, b);
            limits
                .usable_s()
                .is_some_and(|u| o + 2.0 * hold + len / v > u)
                || limits.usable_m().is_some_and(|u| len > u)
        };
        let (mut clique_t, mut proven_t) = (Vec::new(), true);
        if limits.any() {
            let mut far: Vec<usize> = (0..n).collect();
            far.sort_by(|&a, &b| dh_t(b).total_cmp(&dh_t(a)).then(a.cmp(&b)));
            for &c in &far {
                if clique_t.iter().all(|&q| conflict_t(q, c)) {
                    clique_t.push(c);
                }
            }
            let adj = Bits::graph(n, conflict_t);
            let (exact, done) = max_clique(&adj, n, clique_t.clone(), CLIQUE_NODES);
            clique_t = exact;
            proven_t = done;
        }
        let triple_t = |a: usize, b: usize, c: usize| -> bool {
            let walk = |x: usize, y: usize, z: usize| dh_t(x) + dd_t(x, y) + dd_t(y, z) + dh_t(z);
            let len = walk(a, b, c).min(walk(b, a, c)).min(walk(a, c, b));
            limits
                .usable_s()
                .is_none_or(|u| o + 3.0 * hold + len / v <= u)
                && limits.usable_m().is_none_or(|u| len <= u)
        };
        let packing_t = if limits.any() {
            clique_packing(n, &clique_t, &|a, b| !conflict_t(a, b), &triple_t)
        } else {
            clique_t.len()
        };
        // Held-Karp on the terrain-and-disk metric (every pair known only).
        let (mut by_len_t, mut hk_t) = (by_t, None);
        if t.all_pairs && limits.any() && n > 1 {
            let w = |i: usize, j: usize| -> f64 {
                match (i, j) {
                    (0, 0) => 0.0,
                    (0, b) | (b, 0) => dh_t(b - 1),
                    (a, b) => dd_t(a - 1, b - 1),
                }
            };
            let one = held_karp_weights(n + 1, 1, &w);
            hk_t = Some(one);
            let d1 = d.max(one);
            let mut k = by_t.max(1);
            while k < n {
                let dk = if k == 1 {
                    d1
                } else {
                    held_karp_weights(n + 1, k, &w)
                        .max(held_karp_homes_r(&pts, k, radius))
                        .max(d1)
                };
                if fits_k(k, dk) {
                    break;
                }
                k += 1;
            }
            by_len_t = k;
        }
        TerrainBound {
            count: by_len_t.max(clique_t.len()).max(packing_t).max(1),
            by_length: by_len_t,
            tour_lower_m: hk_t,
            by_far_points: clique_t.len(),
            by_clique_packing: packing_t,
            far_points_proven: proven_t,
            far_points: clique_t,
            blocks: t.blocks,
            free_blocks: t.free_blocks,
            block_m: t.block_m,
            reach_blocks: t.reach,
            searched_checkpoints: t.sources,
            all_pairs: t.all_pairs,
            held_karp_on_terrain: hk_t.is_some(),
            home_raised,
            pairs_raised,
            grid_s: t.build_s,
            searches_s: t.search_s,
        }
    });
    // The set-partition bound (sortie_partition): the exact optimum of the relaxation the parts
    // above relax further, on the terrain-raised metric when every pair of it is known, else on
    // straight lines; started from the other parts on the same metric.
    let partition = limits.any().then(|| {
        let terrain_all = terrain.filter(|t| t.home.len() == n && t.all_pairs);
        let (pdh, pdd, metric): (Vec<f64>, Vec<f64>, &'static str) = match terrain_all {
            Some(t) => (
                (0..n).map(|a| dh(a).max(t.home[a])).collect(),
                (0..n * n)
                    .map(|k| dd(k / n, k % n).max(t.pair[k]))
                    .collect(),
                "terrain",
            ),
            None => (
                (0..n).map(dh).collect(),
                (0..n * n).map(|k| dd(k / n, k % n)).collect(),
                "straight",
            ),
        };
        let start = match (metric, terrain_part.as_ref()) {
            ("terrain", Some(t)) => parts_straight.max(t.count),
            _ => parts_straight,
        };
        partition_bound(
            n,
            &pdh,
            &pdd,
            &partition_fits(limits, o, v, hold),
            start,
            // With the terrain metric (computed only when the plan is more than one above the
            // straight bound: where a larger bound can change the verdict) the larger cap.
            if terrain.is_some() {
                PARTITION_SETS_TERRAIN
            } else {
                PARTITION_SETS
            },
            PARTITION_NODES,
            metric,
        )
    });
    let by_partition = partition.as_ref().map_or(1, |p| p.count);
    let count_straight = match partition.as_ref() {
        Some(p) if p.metric == "straight" => parts_straight.max(by_partition),
        _ => parts_straight,
    };
    let count = count_straight
        .max(terrain_part.as_ref().map_or(1, |t| t.count))
        .max(by_partition);
    LowerBound {
        count,
        count_straight,
        by_partition,
        partition,
        by_far_points_terrain: terrain_part.as_ref().map(|t| t.by_far_points),
        by_length_terrain: terrain_part.as_ref().map(|t| t.by_length),
        terrain_metric_s: terrain_part.as_ref().map(|t| t.grid_s + t.searches_s),
        bound_s: started.elapsed().as_secs_f64()
            + terrain_part
                .as_ref()
                .map_or(0.0, |t| t.grid_s + t.searches_s),
        terrain: terrain_part,
        by_clique_packing: packing,
        by_length: by_t.max(by_d),
        by_length_one_home: by_one,
        tour_lower_k_m: tour_k,
        by_far_points: clique.len(),
        far_points_proven: proven,
        tour_lower_m: hk,
        tour_lower_disk_m: hk_disk,
        radius_slack_m: slack,
        overhead_s: o,
        speed_m_s: v,
        hold_s: hold,
        far_points: clique,
        reference_ratio,
        formula: BOUND_FORMULA,
    }
}

/// The clique bound, raised by one when the other checkpoints cannot all be placed into the
/// clique's sorties: `clique.len() + 1` or `clique.len()`.
///
/// Valid (every split into exactly `m = clique.len()` sorties is ruled out): in such a split
/// each sortie holds exactly one clique member `c_i` (no two share one). A checkpoint `p` in
/// `c_i`'s sortie makes the pair `{c_i, p}` fit (`pair_fits`: a sortie through a superset of
/// points is at least the least walk through the subset, on the camera-disk metric, and holds
/// at least as long). Two checkpoints `p`, `q` in it make the triple `{c_i, p, q}` fit
/// (`triple_fits`, the same argument). So when no triple with `c_i` fits, `c_i`'s sortie holds
/// at most one other checkpoint; when one does it may hold any number (no limit is assumed).
/// If even that relaxation cannot place every other checkpoint (a bipartite matching into the
/// one-place sorties after those that may hold any number take every checkpoint they can),
/// no split into `m` sorties exists, so at least `m + 1` are needed.
pub fn clique_packing(
    n: usize,
    clique: &[usize],
    pair_fits: &dyn Fn(usize, usize) -> bool,
    triple_fits: &dyn Fn(usize, usize, usize) -> bool,
) -> usize {
    let m = clique.len();
    if m == 0 {
        return 0;
    }
    let mut in_c = vec![false; n];
    for &c in clique {
        in_c[c] = true;
    }
    let rest: Vec<usize> = (0..n).filter(|&p| !in_c[p]).collect();
    // Who may join each member's sortie, and whether it may hold two or more.
    let join: Vec<Vec<usize>> = clique
        .iter()
        .map(|&c| rest.iter().copied().filter(|&p| pair_fits(c, p)).collect())
        .collect();
    let many: Vec<bool> = clique
        .iter()
        .zip(&join)
        .map(|(&c, a)| {
            a.iter()
                .enumerate()
                .any(|(k, &p)| a[k + 1..].iter().any(|&q| triple_fits(c, p, q)))
        })
        .collect();
    // Checkpoints no many-sortie takes must each have their own place in a one-place sortie.
    let mut left: Vec<Vec<usize>> = Vec::new();
    for &p in &rest {
        let taken = (0..m).any(|i| many[i] && join[i].contains(&p));
        if taken {
            continue;
        }
        let opts: Vec<usize> = (0..m).filter(|&i| join[i].contains(&p)).collect();
        if opts.is_empty() {
            return m + 1;
        }
        left.push(opts);
    }
    if left.len() > m {
        return m + 1;
    }
    // Kuhn's augmenting paths: points of `left` into the one-place sorties.
    fn augment(
        p: usize,
        left: &[Vec<usize>],
        owner: &mut [Option<usize>],
        seen: &mut [bool],
    ) -> bool {
        for &i in &left[p] {
            if seen[i] {
                continue;
            }
            seen[i] = true;
            if owner[i].is_none_or(|q| augment(q, left, owner, seen)) {
                owner[i] = Some(p);
                return true;
            }
        }
        false
    }
    let mut owner: Vec<Option<usize>> = vec![None; m];
    for p in 0..left.len() {
        let mut seen = vec![false; m];
        if !augment(p, &left, &mut owner, &mut seen) {
            return m + 1;
        }
    }
    m
}

/// Nodes of the maximum-clique branch and bound at most ([`max_clique`]).
pub const CLIQUE_NODES: usize = 200_000;
/// Caps of the set-partition bound in [`lower_bound_with`]: admissible sets enumerated and
/// nodes of the cover search ([`sortie_partition`](super::sortie_partition)); when one is hit
/// the bound is not raised further (`lower_bound_parts.partition.capped` says why).
pub const PARTITION_SETS: usize = super::sortie_partition::MAX_SETS;
/// The cap on admissible sets when the bound is computed with the terrain metric (after
/// planning, only when the planned count is more than one above the straight-line bound).
pub const PARTITION_SETS_TERRAIN: usize = 3_000_000;
/// See [`PARTITION_SETS`].
pub const PARTITION_NODES: usize = super::sortie_partition::MAX_NODES;

/// Admissibility in the set-partition bound ([`sortie_partition`](super::sortie_partition)):
/// a set of `size` checkpoints whose least walk is `len` metres fits the limits at overhead `o`,
/// speed `v` and hold `hold` (with 1e-9 of slack toward admitting: the safe side of a bound).
/// The one rule of the single-home bound and of the several-homes one.
pub fn partition_fits(
    limits: &Limits,
    o: f64,
    v: f64,
    hold: f64,
) -> impl Fn(f64, usize) -> bool + '_ {
    move |len, size| {
        limits
            .usable_s()
            .is_none_or(|u| o + len / v + size as f64 * hold <= u + 1e-9)
            && limits.usable_m().is_none_or(|u| len <= u + 1e-9)
    }
}

/// Adjacency rows as bitsets.
pub(crate) struct Bits {
    words: usize,
    rows: Vec<u64>,
}

impl Bits {
    pub(crate) fn graph(n: usize, edge: impl Fn(usize, usize) -> bool) -> Bits {
        let words = n.div_ceil(64).max(1);
        let mut rows = vec![0u64; n * words];
        for a in 0..n {
            for b in a + 1..n {
                if edge(a, b) {
                    rows[a * words + b / 64] |= 1 << (b % 64);
                    rows[b * words + a / 64] |= 1 << (a % 64);
                }
            }
        }
        Bits { words, rows }
    }
    fn row(&self, v: usize) -> &[u64] {
        &self.rows[v * self.words..(v + 1) * self.words]
    }
}

/// A maximum clique of the graph `adj` on `n` vertices, by branch and bound with a greedy
/// colouring bound (Tomita and Seki's MCQ), starting from the clique `start`; at most
/// `node_limit` search nodes. Returns the largest clique found (never smaller than `start`)
/// and whether the search finished (then it is a maximum clique).
pub(crate) fn max_clique(
    adj: &Bits,
    n: usize,
    start: Vec<usize>,
    node_limit: usize,
) -> (Vec<usize>, bool) {
    struct Search<'a> {
        adj: &'a Bits,
        best: Vec<usize>,
        nodes: usize,
        limit: usize,
        aborted: bool,
    }
    fn expand(s: &mut Search, r: &mut Vec<usize>, p: Vec<u64>) {
        s.nodes += 1;
        if s.nodes > s.limit {
            s.aborted = true;
            return;
        }
        // Greedy colouring of p: vertices in colour order with their colour numbers.
        let words = p.len();
        let mut uncol = p.clone();
        let mut order: Vec<(usize, usize)> = Vec::new();
        let mut colour = 0;
        while uncol.iter().any(|&w| w != 0) {
            colour += 1;
            let mut q = uncol.clone();
            while let Some(wi) = q.iter().position(|&w| w != 0) {
                let v = wi * 64 + q[wi].trailing_zeros() as usize;
                q[wi] &= !(1u64 << (v % 64));
                uncol[wi] &= !(1u64 << (v % 64));
                let row = s.adj.row(v);
                for k in 0..words {
                    q[k] &= !row[k];
                }
                order.push((v, colour));
            }
        }
        let mut p = p;
        for &(v, c) in order.iter().rev() {
            if r.len() + c <= s.best.len() || s.aborted {
                return;
            }
            r.push(v);
            let row = s.adj.row(v);
            let np: Vec<u64> = p.iter().zip(row).map(|(a, b)| a & b).collect();
            if np.iter().all(|&w| w == 0) {
                if r.len() > s.best.len() {
                    s.best = r.clone();
                }
            } else {
                expand(s, r, np);
            }
            r.pop();
            p[v / 64] &= !(1u64 << (v % 64));
        }
    }
    let mut all = vec![0u64; adj.words];
    for v in 0..n {
        all[v / 64] |= 1 << (v % 64);
    }
    let mut s = Search {
        adj,
        best: start,
        nodes: 0,
        limit: node_limit,
        aborted: false,
    };
    if n > 0 {
        expand(&mut s, &mut Vec::new(), all);
    }
    let mut best = s.best;
    best.sort_unstable();
    (best, !s.aborted)
}

/// Held-Karp lower bound on the shortest closed tour through `pts` (straight lines): the best
/// 1-tree bound over a subgradient ascent on the node penalties (node 0 is the special node).
/// Every value it returns is a valid lower bound (the best 1-tree found).
pub fn held_karp(pts: &[[f64; 2]]) -> f64 {
    held_karp_homes(pts, 1)
}

/// [`held_karp`] with point 0 (home) taken `homes` times: `homes` copies of it that no edge
/// joins to each other. `k` closed sorties from home, each through at least one checkpoint,
/// are one Hamiltonian cycle of this graph of the same length, so the value is a lower bound on
/// the sum of the lengths of any `k` sorties through all the points.
pub fn held_karp_homes(points: &[[f64; 2]], homes: usize) -> f64 {
    held_karp_homes_r(points, homes, 0.0)
}

/// [`held_karp_homes`] on the camera-disk metric of radius `rc`: `max(0, |ab| - 2 rc)` between
/// two checkpoints, `max(0, |ha| - rc)` between home and a checkpoint. Any `k` closed sorties
/// from home that pass within `rc` of every checkpoint (each checkpoint counted in one sortie,
/// in the order the sortie first comes within `rc` of it) are at least as long as one
/// Hamiltonian cycle of this graph, since the path between two closest approaches is at least
/// the straight line between them, which is at least the centres' distance less both radii.
/// So the value is a lower bound on their total length (the 1-tree bound holds for any
/// weights; this metric need not obey the triangle inequality).
pub fn held_karp_homes_r(points: &[[f64; 2]], homes: usize, rc: f64) -> f64 {
    let w = |i: usize, j: usize| {
        if i == 0 || j == 0 {
            (dist(points[i], points[j]) - rc).max(0.0)
        } else {
            (dist(points[i], points[j]) - 2.0 * rc).max(0.0)
        }
    };
    held_karp_weights(points.len(), homes, &w)
}

/// [`held_karp_homes_r`] on any symmetric non-negative weights `w(i, j)` between `count`
/// points (point 0 is home, taken `homes` times; the copies never join each other). The
/// 1-tree bound holds for any weights: it is a lower bound on the least Hamiltonian cycle of
/// the graph, so on the total length of any `homes` sorties through all the points when
/// `w` is a lower bound on the flown distance between each pair (the terrain metric of
/// [`sortie_bound`](super::sortie_bound) with the camera-disk metric, in [`lower_bound_with`]).
pub fn held_karp_weights(count: usize, homes: usize, w: &dyn Fn(usize, usize) -> f64) -> f64 {
    let homes = homes.max(1);
    // Node `i` of the graph is point `orig(i)`.
    let orig = |i: usize| if i < homes { 0 } else { i + 1 - homes };
    let m = count + homes - 1;
    if count < 2 {
        return 0.0;
    }
    if m == 2 {
        return 2.0 * w(0, 1);
    }
    // Copies of home never join each other.
    const APART: f64 = 1e12;
    let base = |i: usize, j: usize| {
        if i < homes && j < homes {
            APART
        } else {
            w(orig(i), orig(j))
        }
    };
    let iterations = if m <= 200 { 200 } else { 40 };
    let mut pi = vec![0.0f64; m];
    let mut best = 0.0f64;
    // Step size from an upper estimate of the tour (nearest-neighbour-free: the bounding box
    // perimeter scaled by sqrt(m) is unnecessary; the first 1-tree sets the scale).
    let mut t_scale = 0.0;
    let mut key = vec![0.0f64; m];
    let mut parent = vec![0usize; m];
    let mut in_tree = vec![false; m];
    let mut deg = vec![0i64; m];
    for it in 0..iterations {
        // MST over nodes 1..m with costs d + pi_i + pi_j (Prim, O(m^2)).
        let w = |i: usize, j: usize, pi: &[f64]| base(i, j) + pi[i] + pi[j];
        key.iter_mut().for_each(|k| *k = f64::INFINITY);
        in_tree.iter_mut().for_each(|b| *b = false);
        deg.iter_mut().for_each(|d| *d = 0);
        key[1] = 0.0;
        let mut total = 0.0;
        for _ in 1..m {
            let mut u = 0;
            let mut bu = f64::INFINITY;
            for (i, &k) in key.iter().enumerate().skip(1) {
                if !in_tree[i] && k < bu {
                    bu = k;
                    u = i;
                }
            }
            in_tree[u] = true;
            total += bu;
            if u != 1 {
                deg[u] += 1;
                deg[parent[u]] += 1;
            }
            for i in 1..m {
                if !in_tree[i] {
                    let c = w(u, i, &pi);
                    if c < key[i] {
                        key[i] = c;
                        parent[i] = u;
                    }
                }
            }
        }
        // The two cheapest edges of node 0.
        let (mut e1, mut e2) = ((f64::INFINITY, 0usize), (f64::INFINITY, 0usize));
        for i in 1..m {
            let c = w(0, i, &pi);
            if c < e1.0 {
                e2 = e1;
                e1 = (c, i);
            } else if c < e2.0 {
                e2 = (c, i);
            }
        }
        total += e1.0 + e2.0;
        deg[0] = 2;
        deg[e1.1] += 1;
        deg[e2.1] += 1;
        let value = total - 2.0 * pi.iter().sum::<f64>();
        best = best.max(value);
        let g2: i64 = deg.iter().map(|&d| (d - 2) * (d - 2)).sum();
        if g2 == 0 {
            // The 1-tree is a tour: the bound is exact.
            break;
        }
        if it == 0 {
            t_scale = value;
        }
        // Polyak-like step with a target 1.05x above the best bound, decreasing.
        let lambda = 2.0 * (1.0 - it as f64 / iterations as f64).max(0.05);
        let step = lambda * (0.05 * t_scale.max(best)) / g2 as f64;
        for i in 0..m {
            pi[i] += step * (deg[i] - 2) as f64;
        }
    }
    best
}

/// The Ant System settings of the split's reference tour over `n` checkpoints: the plan's,
/// polished, with at most 20 iterations above 200 checkpoints (the split only needs a good
/// order, not the paper's full colony on a large set).
fn split_aco(settings: &Settings, n: usize) -> plan::AcoSettings {
    let mut aco = settings.aco.clone();
    aco.polish = true;
    if n > 200 {
        aco.iterations = aco.iterations.min(20);
    }
    aco
}

/// The reference costs of `checkpoints` (local metres) from `home` at the settings' ceiling
/// and clearance. `None` when the obstacle-aware ordering finds no safe tour (the caller
/// falls back to the straight-line costs, [`straight_costs`]).
#[allow(clippy::too_many_arguments)]
pub fn safe_costs(
    terrain: &dyn Terrain,
    checkpoints: &[[f64; 2]],
    home: [f64; 2],
    settings: &Settings,
    model: &Model,
    hold_s: f64,
    speed: f64,
    home_ground: f64,
    seed: u64,
) -> Option<Costs> {
    let mut all = checkpoints.to_vec();
    all.push(home);
    let domain = plan::ga::domain(terrain, &all, settings);
    let limit = settings.ceiling - settings.clearance;
    let aco = split_aco(settings, checkpoints.len());
    let mut rng = plan::substream(seed, 0x50_52_54);
    let t0 = std::time::Instant::now();
    // One safe-cell map for the ordering and the distances from home.
    let map = safe_tour::ordering_map(terrain, domain, limit).with_reach(settings.radius);
    let (st, geo) =
        safe_tour::safe_tour_with_distances(&map, checkpoints, &aco, &mut rng, Some(terrain))?;
    let ordering_s = t0.elapsed().as_secs_f64();
    let t1 = std::time::Instant::now();
    // Leg lengths from the safe polyline.
    let mut leg = vec![0.0; st.order.len()];
    let mut k = 0usize;
    let m = st.corners.len();
    for i in 0..m {
        if st.layout[i].is_some() && i > 0 {
            k += 1;
        }
        let (a, b) = (st.corners[i], st.corners[(i + 1) % m]);
        let last = leg.len() - 1;
        leg[k.min(last)] += dist(a, b);
    }
    // A checkpoint the ordering found cut off gets the same guess from home; a home cut off
    // from more than those few gives up (the straight-line costs instead).
    // A checkpoint joined by a way out on a finer map is reached from home through it.
    let targets: Vec<[f64; 2]> = (0..checkpoints.len())
        .map(|a| geo.search_point(a))
        .collect();
    let home_each = grid_distances_each(&map, home, &targets)?;
    let (mut home_d, guessed) = with_guesses(&home_each, home, &targets, safe_tour::CUT_OFF_FACTOR);
    for (a, d) in home_d.iter_mut().enumerate() {
        *d += geo.escape_length(a);
    }
    if guessed > safe_tour::cut_off_allowed(checkpoints.len()) {
        return None;
    }
    // Landmarks for the pairs the metric does not know; a checkpoint joined by a way out is
    // left out of them (its rows would be its search point's, not its own).
    let skip: Vec<bool> = (0..checkpoints.len())
        .map(|a| geo.escape_length(a) > 0.0)
        .collect();
    let landmarks = Landmarks::new(
        &map,
        (home, home_each),
        checkpoints,
        &targets,
        &skip,
        LANDMARKS,
        settings.radius,
    );
    let home_distances_s = t1.elapsed().as_secs_f64();
    let t2 = std::time::Instant::now();
    // The pairwise matrix for the improvement of the split: the ordering's own safe
    // distances (each checkpoint's nearest others, all of them up to FULL_MATRIX_UP_TO, and
    // every tour leg), the pulled safe lengths; the rest unknown.
    let n = checkpoints.len();
    let mut pair = vec![f64::INFINITY; n * n];
    for a in 0..n {
        for b in 0..n {
            if geo.is_exact(a, b) {
                pair[a * n + b] = geo.dist(a, b);
            }
        }
    }
    Some(Costs {
        order: st.order,
        leg,
        home: home_d,
        speed,
        overhead_s: overhead(settings.ceiling, home_ground, model),
        hold_s,
        pair,
        timings: CostTimings {
            ordering_s,
            home_distances_s,
            pair_matrix_s: t2.elapsed().as_secs_f64(),
            straight_fallback: false,
        },
        refiner: Some(std::sync::Arc::new(std::sync::Mutex::new(Refiner {
            map,
            geo,
            sc: crate::plan::geodesic::Scratch::default(),
        }))),
        landmarks,
    })
}

/// Straight-line costs (the fallback) along the straight-line Ant System order.
#[allow(clippy::too_many_arguments)]
pub fn straight_costs(
    checkpoints: &[[f64; 2]],
    home: [f64; 2],
    settings: &Settings,
    model: &Model,
    hold_s: f64,
    speed: f64,
    home_ground: f64,
    seed: u64,
) -> Costs {
    let mut rng = plan::substream(seed, 0x50_52_54);
    let aco = split_aco(settings, checkpoints.len());
    let t0 = std::time::Instant::now();
    let order = plan::aco::order(checkpoints, &aco, &mut rng);
    let ordering_s = t0.elapsed().as_secs_f64();
    let n = order.len();
    let leg = (0..n)
        .map(|k| dist(checkpoints[order[k]], checkpoints[order[(k + 1) % n]]))
        .collect();
    let pair = checkpoints
        .iter()
        .flat_map(|&a| checkpoints.iter().map(move |&b| dist(a, b)))
        .collect();
    Costs {
        order,
        leg,
        home: checkpoints.iter().map(|&c| dist(home, c)).collect(),
        speed,
        overhead_s: overhead(settings.ceiling, home_ground, model),
        hold_s,
        pair,
        timings: CostTimings {
            ordering_s,
            home_distances_s: 0.0,
            pair_matrix_s: 0.0,
            straight_fallback: true,
        },
        refiner: None,
        landmarks: Default::default(),
    }
}

fn overhead(ceiling: f64, home_ground: f64, model: &Model) -> f64 {
    let h = (ceiling - home_ground).max(0.0);
    h / model.climb_rate + h / model.descent_rate
}

/// Grid distances (8-connected, a diagonal step needs both side cells free) from `from` to
/// every point of `to` over the free cells of `map`, plus the offsets from each point to its
/// cell centre. `None` when `from` or a point has no free cell nearby or cannot be reached.
pub fn grid_distances_from(map: &SafeMap, from: [f64; 2], to: &[[f64; 2]]) -> Option<Vec<f64>> {
    grid_distances_each(map, from, to)?.into_iter().collect()
}

/// The distances `each` from `from` to `to` ([`grid_distances_each`]) with a guess, `factor` x
/// the straight distance, for each point that cannot be reached
/// ([`safe_tour::CUT_OFF_FACTOR`] for the ordering's cut-off checkpoints), and how many were
/// guessed.
fn with_guesses(
    each: &[Option<f64>],
    from: [f64; 2],
    to: &[[f64; 2]],
    factor: f64,
) -> (Vec<f64>, usize) {
    let guessed = each.iter().filter(|d| d.is_none()).count();
    let d = each
        .iter()
        .zip(to)
        .map(|(d, &p)| d.unwrap_or(factor * dist(from, p)))
        .collect();
    (d, guessed)
}

/// The distances of [`grid_distances_from`], each `None` where that point cannot be reached;
/// `None` when `from` has no free cell nearby.
fn grid_distances_each(map: &SafeMap, from: [f64; 2], to: &[[f64; 2]]) -> Option<Vec<Option<f64>>> {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    let (nx, ny) = map.dims();
    let start = map.attach(from)?;
    let step = map.step();
    let mut g = vec![f64::INFINITY; nx * ny];
    let mut heap = BinaryHeap::new();
    g[start] = 0.0;
    // Non-negative f64 order through their bits.
    heap.push(Reverse((0u64, start)));
    while let Some(Reverse((bits, k))) = heap.pop() {
        let d = f64::from_bits(bits);
        if d > g[k] {
            continue;
        }
        let (i, j) = ((k % nx) as i64, (k / nx) as i64);
        for (di, dj) in [
            (1i64, 0i64),
            (-1, 0),
            (0, 1),
            (0, -1),
            (1, 1),
            (1, -1),
            (-1, 1),
            (-1, -1),
        ] {
            let (a, b) = (i + di, j + dj);
            if a < 0 || b < 0 || a >= nx as i64 || b >= ny as i64 {
                continue;
            }
            let (a, b) = (a as usize, b as usize);
            if !map.is_free(a, b) {
                continue;
            }
            if di != 0 && dj != 0 && !(map.is_free(a, j as usize) && map.is_free(i as usize, b)) {
                continue;
            }
            let w = if di != 0 && dj != 0 {
                step * std::f64::consts::SQRT_2
            } else {
                step
            };
            let q = b * nx + a;
            let nd = d + w;
            if nd < g[q] {
                g[q] = nd;
                heap.push(Reverse((nd.to_bits(), q)));
            }
        }
    }
    let off_home = dist(from, map.centre_of(start));
    Some(
        to.iter()
            .map(|&p| {
                let c = map.attach(p)?;
                let d = g[c];
                d.is_finite()
                    .then(|| d + off_home + dist(p, map.centre_of(c)))
            })
            .collect(),
    )
}

/// A split: runs of checkpoint indices (each in flying order) and their estimates, seconds.
#[derive(Debug, Clone)]
pub struct Split {
    /// The runs.
    pub groups: Vec<Vec<usize>>,
    /// Each run's estimated flight time, seconds.
    pub estimate_s: Vec<f64>,
}

/// The estimate of one run `seq` (checkpoint indices in flying order), with `legs[k]` from
/// `seq[k]` to `seq[k + 1]`: `(seconds, metres)`.
pub fn estimate_run(c: &Costs, seq: &[usize], legs: &[f64], alpha: f64) -> (f64, f64) {
    let inner: f64 = legs[..seq.len().saturating_sub(1)].iter().sum();
    let d = c.home[seq[0]] + inner + c.home[seq[seq.len() - 1]];
    c.estimate(d, seq.len(), alpha)
}

/// `t = (seconds, metres)` within the usable endurance and distance.
pub(crate) fn fits(limits: &Limits, t: (f64, f64)) -> bool {
    fits_scaled(limits, t, 1.0)
}

/// `t = (seconds, metres)` within `f` times the usable endurance and distance ([`fits`] at
/// `f = 1`; [`fits_learned`] and [`near_miss`] below and above it).
fn fits_scaled(limits: &Limits, t: (f64, f64), f: f64) -> bool {
    limits.usable_s().is_none_or(|u| t.0 <= f * u) && limits.usable_m().is_none_or(|u| t.1 <= f * u)
}

/// Split the cyclic sequence `seq` (with `legs[k]` from `seq[k]` to `seq[(k + 1) % n]`; not
/// cyclic when `cyclic` is false) into runs that fit `limits`: the fewest runs, then the least
/// total time, over every rotation. `None` when some checkpoint cannot be flown within the
/// limits even alone.
#[allow(clippy::type_complexity, clippy::needless_range_loop)]
pub fn split_min(
    c: &Costs,
    seq: &[usize],
    legs: &[f64],
    cyclic: bool,
    limits: &Limits,
    alpha: f64,
) -> Option<Split> {
    let n = seq.len();
    let rotations = if cyclic { n } else { 1 };
    let mut best: Option<(usize, f64, Vec<(usize, usize)>, usize)> = None;
    let mut s = vec![0usize; n];
    let mut l = vec![0.0f64; n];
    for r in 0..rotations {
        for p in 0..n {
            s[p] = seq[(r + p) % n];
            l[p] = legs[(r + p) % n];
        }
        // dp[j]: (runs, total time, start of the last run) for the first j checkpoints.
        let mut dp: Vec<(usize, f64, usize)> = vec![(usize::MAX, f64::INFINITY, 0); n + 1];
        dp[0] = (0, 0.0, 0);
        for i in 0..n {
            if dp[i].0 == usize::MAX {
                continue;
            }
            let mut inner = 0.0;
            for j in i..n {
                if j > i {
                    inner += l[j - 1];
                }
                let open = c.estimate(c.home[s[i]] + inner, j - i + 1, alpha);
                if !fits(limits, open) {
                    break;
                }
                let t = c.estimate(c.home[s[i]] + inner + c.home[s[j]], j - i + 1, alpha);
                if !fits(limits, t) {
                    continue;
                }
                let cand = (dp[i].0 + 1, dp[i].1 + t.0);
                if cand.0 < dp[j + 1].0 || (cand.0 == dp[j + 1].0 && cand.1 < dp[j + 1].1) {
                    dp[j + 1] = (cand.0, cand.1, i);
                }
            }
        }
        let (cnt, tot, _) = dp[n];
        if cnt == usize::MAX {
            continue;
        }
        if best
            .as_ref()
            .is_none_or(|b| cnt < b.0 || (cnt == b.0 && tot < b.1 - 1e-9))
        {
            let mut runs = Vec::new();
            let mut j = n;
            while j > 0 {
                let i = dp[j].2;
                runs.push((i, j));
                j = i;
            }
            runs.reverse();
            best = Some((cnt, tot, runs, r));
        }
    }
    let (_, _, runs, r) = best?;
    Some(make_split(c, seq, legs, &runs, r, alpha))
}

/// Split into exactly `k` runs with the smallest longest estimated run (over a few rotations).
#[allow(clippy::type_complexity, clippy::needless_range_loop)]
pub fn split_exact(
    c: &Costs,
    seq: &[usize],
    legs: &[f64],
    cyclic: bool,
    k: usize,
    alpha: f64,
) -> Option<Split> {
    let n = seq.len();
    if k == 0 || k > n {
        return None;
    }
    let tries = if cyclic { n.min(8) } else { 1 };
    let mut best: Option<(f64, Vec<(usize, usize)>, usize)> = None;
    let mut s = vec![0usize; n];
    let mut l = vec![0.0f64; n];
    for t in 0..tries {
        let r = t * n / tries;
        for p in 0..n {
            s[p] = seq[(r + p) % n];
            l[p] = legs[(r + p) % n];
        }
        // prefix sums of legs.
        let mut pre = vec![0.0; n + 1];
        for p in 0..n {
            pre[p + 1] = pre[p] + l[p];
        }
        let run = |i: usize, j: usize| -> f64 {
            // checkpoints i..=j
            c.estimate(
                c.home[s[i]] + (pre[j] - pre[i]) + c.home[s[j]],
                j - i + 1,
                alpha,
            )
            .0
        };
        // f[q][j]: smallest longest run covering the first j checkpoints with q runs.
        let mut f = vec![vec![(f64::INFINITY, 0usize); n + 1]; k + 1];
        f[0][0] = (0.0, 0);
        for q in 1..=k {
            for j in q..=n {
                let mut b = (f64::INFINITY, 0usize);
                for i in (q - 1)..j {
                    let prev = f[q - 1][i].0;
                    if !prev.is_finite() {
                        continue;
                    }
                    let v = prev.max(run(i, j - 1));
                    if v < b.0 {
                        b = (v, i);
                    }
                }
                f[q][j] = b;
            }
        }
        let v = f[k][n].0;
        if v.is_finite() && best.as_ref().is_none_or(|b| v < b.0 - 1e-9) {
            let mut runs = Vec::new();
            let (mut q, mut j) = (k, n);
            while q > 0 {
                let i = f[q][j].1;
                runs.push((i, j));
                j = i;
                q -= 1;
            }
            runs.reverse();
            best = Some((v, runs, r));
        }
    }
    let (_, runs, r) = best?;
    Some(make_split(c, seq, legs, &runs, r, alpha))
}

fn make_split(
    c: &Costs,
    seq: &[usize],
    legs: &[f64],
    runs: &[(usize, usize)],
    r: usize,
    alpha: f64,
) -> Split {
    let n = seq.len();
    let mut groups = Vec::new();
    let mut est = Vec::new();
    for &(i, j) in runs {
        let g: Vec<usize> = (i..j).map(|p| seq[(r + p) % n]).collect();
        let lg: Vec<f64> = (i..j).map(|p| legs[(r + p) % n]).collect();
        est.push(estimate_run(c, &g, &lg, alpha).0);
        groups.push(g);
    }
    Split {
        groups,
        estimate_s: est,
    }
}

/// One planned, built and checked sortie.
#[derive(Clone)]
pub struct Sortie {
    /// Its checkpoints (indices into the whole set), in the order the split gave.
    pub checkpoints: Vec<usize>,
    /// The points of its planning problem (its checkpoints, then home and helper points).
    pub points: Vec<[f64; 2]>,
    /// The planner's result.
    pub result: PlanResult,
    /// The built mission.
    pub built: Built,
    /// The check of the built mission as flown.
    pub report: CheckReport,
    /// Its flight-time estimate (from the built mission's items).
    pub flight: FlightTime,
    /// The seed it was planned with.
    pub seed: u64,
    /// The split's estimate, seconds.
    pub estimated_s: f64,
    /// Wall time of its planning (`plan::run`), seconds.
    pub plan_s: f64,
    /// Wall time of its build and check, seconds.
    pub build_s: f64,
    /// Attempts it took (1 when the first sub-seed planned).
    pub attempts: usize,
}

/// Inputs of [`plan_sorties`].
pub struct SortieInputs<'a> {
    /// The ground (local metres).
    pub terrain: &'a dyn Terrain,
    /// The local frame.
    pub frame: &'a LocalFrame,
    /// All checkpoints (local metres).
    pub checkpoints: &'a [[f64; 2]],
    /// Home (local metres).
    pub home: [f64; 2],
    /// The GA settings.
    pub settings: &'a Settings,
    /// The method (GA_5 by default).
    pub method: Method,
    /// The one seed.
    pub seed: u64,
    /// Build options (home set to the sorties' home).
    pub build: &'a BuildOptions,
    /// Flight-time model.
    pub model: &'a Model,
    /// Limits and the forced count.
    pub options: &'a SortieOptions,
    /// How messages name each checkpoint, by index into `checkpoints`: the whole set's
    /// number and the file's name (`#12 (mast-7)`, [`crate::checkpoints::label`]).
    pub labels: &'a [String],
    /// The cell maxima over the whole plan's area ([`plan_lattice`]), which every sortie's
    /// evaluator cache and safe-cell map are cut from instead of each building its own from
    /// the terrain; `None`: each builds its own.
    pub lattice: Option<&'a CellMaxLattice>,
}

/// Lattice cells at most for [`plan_lattice`] (8 bytes each: 128 MB); a larger area leaves
/// each sortie to build its own caches.
pub const LATTICE_MAX_CELLS: usize = 16_000_000;

/// The cell maxima the sorties of a plan share ([`SortieInputs::lattice`]): over the region
/// every sortie's evaluator cache covers at most (the design box of all checkpoints and homes,
/// [`plan::ga::domain`], with the evaluator's 10% margin), at half a terrain cell, the
/// evaluator's step. Each sortie's box lies inside the whole set's, so its caches are windows of
/// this one. `None` where the planner uses no such cache (paper mode, no terrain cache, the
/// point-sampled f4) or the area would exceed [`LATTICE_MAX_CELLS`].
pub fn plan_lattice(
    terrain: &dyn Terrain,
    checkpoints: &[[f64; 2]],
    homes: &[[f64; 2]],
    settings: &Settings,
) -> Option<CellMaxLattice> {
    if !plan::ga::caches_cell_maxima(terrain, settings) {
        return None;
    }
    let mut all = checkpoints.to_vec();
    all.extend_from_slice(homes);
    let region = plan::ga::cache_region(plan::ga::domain(terrain, &all, settings));
    CellMaxLattice::new(
        terrain,
        region,
        0.5 * terrain.cell_size(),
        LATTICE_MAX_CELLS,
    )
}

impl SortieInputs<'_> {
    /// How messages name checkpoint `c` ([`SortieInputs::labels`]; `#c+1` without one).
    fn label(&self, c: usize) -> String {
        self.labels
            .get(c)
            .cloned()
            .unwrap_or_else(|| format!("#{}", c + 1))
    }
}

/// `, counting the --hover hold of S s at it` when the sortie holds at its checkpoints.
fn hold_counted(hold_s: f64) -> String {
    if hold_s > 0.0 {
        format!(", counting the --hover hold of {hold_s} s at it")
    } else {
        String::new()
    }
}

/// `, a shorter --hover` when the hold is part of the problem.
fn shorter_hover(hold_s: f64) -> &'static str {
    if hold_s > 0.0 {
        ", a shorter --hover"
    } else {
        ""
    }
}

/// The outcome of [`plan_sorties`].
pub struct Sorties {
    /// The sorties, in order.
    pub sorties: Vec<Sortie>,
    /// The first split's estimates and groups.
    pub first_split: Split,
    /// The reference costs.
    pub costs: Costs,
    /// Sorties split again after planning.
    pub resplits: usize,
    /// Wall time of the first split (the dynamic programme), seconds.
    pub split_s: f64,
    /// Wall time of each planning round (all its sorties in parallel), seconds.
    pub rounds_s: Vec<f64>,
    /// The calibration from the built missions.
    pub calibration: Calibration,
    /// What the ruin-and-recreate searches of the two splits did ([`search_exact`]).
    pub search: SearchLog,
}

/// The searches of [`plan_sorties`], each a list of [`search_exact`]'s rounds.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct SearchLog {
    /// Iterations of the first round (a quarter of that for each later round).
    pub iterations: usize,
    /// On the first split (inflation [`ALPHA`]).
    pub first: Vec<super::sortie_search::SearchReport>,
    /// On the calibrated split.
    pub calibrated: Vec<super::sortie_search::SearchReport>,
}

/// Plan every sortie (see the module documentation).
pub fn plan_sorties(inp: &SortieInputs, mut costs: Costs) -> Result<Sorties, AppError> {
    let limits = &inp.options.limits;
    let n = inp.checkpoints.len();
    let seq = costs.order.clone();
    let t_split = std::time::Instant::now();
    let first = match inp.options.force {
        Some(k) => {
            let s =
                split_exact(&costs, &seq, &costs.leg, true, k.min(n), ALPHA).ok_or_else(|| {
                    AppError::new(
                        Exit::Usage,
                        anyhow!("--sorties {k}: cannot split {n} checkpoints into {k} sorties"),
                    )
                })?;
            if limits.any() {
                if let Some(min) = split_min(&costs, &seq, &costs.leg, true, limits, ALPHA) {
                    if min.groups.len() > k {
                        return Err(AppError::new(
                            Exit::Infeasible,
                            anyhow!(
                                "--sorties {k}: the checkpoints need at least {} sorties within the \
                                 limits (estimated; nothing was written)",
                                min.groups.len()
                            ),
                        ));
                    }
                }
            }
            s
        }
        None => split_min(&costs, &seq, &costs.leg, true, limits, ALPHA).ok_or_else(|| {
            // Name the farthest checkpoint (the longest out-and-back) and what it needs, and
            // the others that do not fit alone either.
            let alone: Vec<(usize, (f64, f64))> = (0..n)
                .map(|c| (c, estimate_run(&costs, &[c], &[], ALPHA)))
                .collect();
            let (worst, (t, d)) = alone
                .iter()
                .copied()
                .max_by(|a, b| a.1 .0.total_cmp(&b.1 .0))
                .unwrap_or((0, (0.0, 0.0)));
            let others: Vec<String> = alone
                .iter()
                .filter(|&&(c, e)| c != worst && !fits(limits, e))
                .map(|&(c, _)| inp.label(c))
                .collect();
            let others = match others.len() {
                0 => String::new(),
                k => format!(
                    "; {k} other{} cannot either: {}",
                    if k == 1 { "" } else { "s" },
                    others.join(", ")
                ),
            };
            AppError::new(
                Exit::Infeasible,
                anyhow!(
                    "checkpoint {} cannot be reached and flown back to home within the limits \
                     even alone: its out-and-back is estimated at {} over {:.2} km{} (usable \
                     {}{}; climb and descent {}){others}; a longer --endurance or \
                     --max-distance, a smaller --reserve{}, or another --home; nothing was \
                     written",
                    inp.label(worst),
                    endurance::fmt_duration(t),
                    d / 1000.0,
                    hold_counted(costs.hold_s),
                    limits
                        .usable_s()
                        .map_or("no time limit".into(), endurance::fmt_duration),
                    limits
                        .usable_m()
                        .map_or(String::new(), |m| format!(", {:.2} km", m / 1000.0)),
                    endurance::fmt_duration(costs.overhead_s),
                    shorter_hover(costs.hold_s),
                ),
            )
        })?,
    };
    let mut search = SearchLog {
        iterations: search_iterations(n, FIRST_SEARCH_FACTOR),
        ..SearchLog::default()
    };
    let first = if inp.options.force.is_none() && limits.any() {
        let merged = merge_runs(inp, &costs, first, ALPHA);
        let improved = improve_split(&costs, inp.checkpoints, merged, limits, ALPHA);
        let (s, rep) = search_exact(
            &mut costs,
            inp.checkpoints,
            improved,
            limits,
            ALPHA,
            inp.seed,
            0,
            FIRST_SEARCH_FACTOR,
        );
        search.first = rep;
        s
    } else {
        first
    };
    let split_s = t_split.elapsed().as_secs_f64();
    let pending: Vec<(Vec<usize>, f64)> = first
        .groups
        .iter()
        .cloned()
        .zip(first.estimate_s.iter().copied())
        .collect();
    let mut learned = Learned::default();
    let (mut sorties, mut resplits, mut rounds_s) =
        plan_groups(inp, &costs, pending, ALPHA, 0, &mut learned)?;
    // Calibration from the built missions: the largest ratio of a built sortie's flown
    // distance to its reference distance. When it is below the split's inflation, the split
    // was too cautious: cut again with that ratio, and plan that split when it has fewer
    // sorties (its sorties over the limit are split again as before); keep it only when it
    // ends with fewer sorties.
    let mut ratios: Vec<f64> = sorties
        .iter()
        .map(|s| {
            let (_, d) = estimate_run(
                &costs,
                &s.checkpoints,
                &group_legs(inp, &costs, &s.checkpoints),
                1.0,
            );
            s.flight.distance_m / d.max(1.0)
        })
        .collect();
    ratios.sort_by(f64::total_cmp);
    let ratio = ratios.last().copied().unwrap_or(0.0);
    let median_ratio = ratios.get(ratios.len() / 2).copied().unwrap_or(0.0);
    let mut calibration = Calibration {
        first_split_s: first.estimate_s.iter().sum(),
        ratio,
        median_ratio,
        alpha: None,
        split: None,
        tried: Vec::new(),
        planned: None,
        over_at_median: None,
        not_planned: false,
        taken: false,
        note: None,
        after_planning: Learned::default(),
    };
    // When the built sorties flew at or above their estimates, the split is still cut once
    // more at TIGHT_ALPHA: the planner's own order and the camera radius often fly a sortie
    // shorter than its reference estimate, so a tighter split may plan into fewer sorties;
    // it is kept only when it does (after its own re-splits).
    // The calibrated inflations tried, largest first: the ratio with a margin for the
    // planner's spread on a changed set, then less; the first whose split cuts fewer sorties
    // than the first split and the planned sorties is planned (the largest such inflation
    // leaves each sortie the most slack).
    let alphas: Vec<f64> = if ratio < ALPHA - 0.01 {
        [2.0, 1.0, 0.0]
            .iter()
            .map(|k| (ratio * (1.0 + k * CALIBRATION_MARGIN)).min(TIGHT_ALPHA))
            .fold(Vec::new(), |mut v, a| {
                if v.last().is_none_or(|&l: &f64| a < l - 1e-9) {
                    v.push(a);
                }
                v
            })
    } else {
        vec![TIGHT_ALPHA]
    };
    let target = sorties.len().min(first.groups.len());
    let mut chosen: Option<(f64, Split)> = None;
    if inp.options.force.is_none() && limits.any() && ratio > 0.0 {
        for &alpha2 in &alphas {
            let Some(again) = split_min(&costs, &seq, &costs.leg, true, limits, alpha2)
                .map(|a| merge_runs(inp, &costs, a, alpha2))
                .map(|a| improve_split(&costs, inp.checkpoints, a, limits, alpha2))
            else {
                continue;
            };
            let (again, rep) = search_exact(
                &mut costs,
                inp.checkpoints,
                again,
                limits,
                alpha2,
                inp.seed,
                1 + calibration.tried.len(),
                1,
            );
            search.calibrated = rep;
            calibration.tried.push((alpha2, again.groups.len()));
            calibration.alpha = Some(alpha2);
            calibration.split = Some(again.groups.len());
            // Planned only when it cuts fewer sorties than the first split did (a split of
            // the same count planned again is a second full planning round for, measured at
            // 1,000 checkpoints, the same count).
            if again.groups.len() < target {
                chosen = Some((alpha2, again));
                break;
            }
        }
    }
    // Not planned when it is expected to save nothing: when at least as many of its sorties
    // as it saves fit by the split's own estimate (its inflation) but not at the median built
    // ratio (the typical planned sortie flies that: each such sortie is more likely than not
    // to come out over and be repaired or re-split). Only a median above the inflation makes
    // any: on N22W160 at 1,000 checkpoints 8-10 of 23-24 (saving 1-3; planned, they came out
    // at 26-30 and were never kept); on N44W072 (median 0.90-0.92) and rmnp-40 at 300 minutes
    // none, and there it is planned and saves a sortie. Nothing after it depends on an unkept
    // round (its repairs' sub-seeds are its own), so not planning it changes no plan unless
    // it would have been kept.
    if let Some((alpha2, again)) = &chosen {
        let over = again
            .groups
            .iter()
            .filter(|g| {
                let legs = group_legs(inp, &costs, g);
                fits(limits, estimate_run(&costs, g, &legs, *alpha2))
                    && !fits(limits, estimate_run(&costs, g, &legs, median_ratio))
            })
            .count();
        calibration.over_at_median = Some(over);
        if over >= target - again.groups.len() {
            calibration.not_planned = true;
            chosen = None;
        }
    }
    if let Some((alpha2, again)) = chosen {
        let pending: Vec<(Vec<usize>, f64)> = again
            .groups
            .iter()
            .cloned()
            .zip(again.estimate_s.iter().copied())
            .collect();
        match plan_groups(inp, &costs, pending, alpha2, CALIBRATED_ROUND, &mut learned) {
            Ok((s2, r2, t2)) => {
                calibration.planned = Some(s2.len());
                rounds_s.extend(t2);
                if s2.len() < sorties.len() {
                    sorties = s2;
                    resplits = r2;
                    calibration.taken = true;
                }
            }
            Err(e) => calibration.note = Some(format!("{:#}", e.error)),
        }
    }
    // What planning taught: dissolve the shortest sorties into the others by the planned
    // sorties' calibrated estimates, each kept only when all the touched sorties fit.
    if inp.options.force.is_none() && limits.any() {
        sorties = eliminate_planned(inp, &costs, sorties, &mut learned, &mut rounds_s);
    }
    // The split's order against the planner's (issue #16: the local search minimises the
    // split's estimate, the planner flies its own order).
    {
        let m = Metric::new(&costs, inp.checkpoints);
        for s in &sorties {
            learned.split_order_m += m.route_len(&s.checkpoints);
            learned.flown_order_m += m.route_len(&flown_route(inp, s));
            learned.flown_m += s.flight.distance_m;
        }
    }
    calibration.after_planning = learned;
    // Every checkpoint in exactly one sortie (an invariant of the split).
    let seen = times_assigned(n, sorties.iter().map(|s| s.checkpoints.as_slice()));
    if let Some(c) = seen.iter().position(|&k| k != 1) {
        return Err(AppError::new(
            Exit::Internal,
            anyhow!(
                "checkpoint {} is in {} sorties (want exactly one)",
                inp.label(c),
                seen[c]
            ),
        ));
    }
    if let Some(k) = inp.options.force {
        if sorties.len() != k.min(n) {
            return Err(AppError::new(
                Exit::Infeasible,
                anyhow!(
                    "--sorties {k}: the planned sorties did not fit the limits; {} were needed \
                     (nothing was written)",
                    sorties.len()
                ),
            ));
        }
    }
    Ok(Sorties {
        sorties,
        first_split: first,
        costs,
        resplits,
        split_s,
        rounds_s,
        calibration,
        search,
    })
}

/// Merge runs of a split that are not neighbours in the tour: while two runs flown one after
/// the other (each forwards or backwards, joined by their tour leg or a straight line) fit the
/// limits at the inflation `alpha`, merge the pair that adds the least time. The re-split of
/// [`plan_sorties`] still splits a merged sortie that comes out over the limits.
pub fn merge_runs(inp: &SortieInputs, costs: &Costs, split: Split, alpha: f64) -> Split {
    let limits = &inp.options.limits;
    let mut groups = split.groups;
    let est = |g: &[usize]| estimate_run(costs, g, &group_legs(inp, costs, g), alpha);
    let mut times: Vec<f64> = groups.iter().map(|g| est(g).0).collect();
    loop {
        let mut best: Option<(f64, usize, usize, Vec<usize>, f64)> = None;
        for i in 0..groups.len() {
            for j in i + 1..groups.len() {
                for (ra, rb) in [(false, false), (false, true), (true, false), (true, true)] {
                    let mut m: Vec<usize> = groups[i].clone();
                    if ra {
                        m.reverse();
                    }
                    let mut b = groups[j].clone();
                    if rb {
                        b.reverse();
                    }
                    m.extend(b);
                    let t = est(&m);
                    if !fits(limits, t) {
                        continue;
                    }
                    let added = t.0 - times[i] - times[j];
                    if best.as_ref().is_none_or(|b| added < b.0 - 1e-9) {
                        best = Some((added, i, j, m, t.0));
                    }
                }
            }
        }
        let Some((_, i, j, m, t)) = best else { break };
        groups[i] = m;
        times[i] = t;
        groups.remove(j);
        times.remove(j);
    }
    Split {
        groups,
        estimate_s: times,
    }
}

/// Factor on the straight line for a pair whose safe distance was not computed (the local
/// search then avoids joining them unless it pays even at this price).
pub const UNKNOWN_FACTOR: f64 = 1.5;
/// Neighbours per checkpoint the inter-sortie moves try.
const LS_NEIGHBOURS: usize = 16;
/// Passes of the inter-sortie local search at most.
const LS_PASSES: usize = 60;

/// The metric of the split's improvement: tour legs and the pairwise matrix where known
/// (safe distances), otherwise straight lines times [`UNKNOWN_FACTOR`] or the landmarks' lower
/// bound ([`Landmarks::bound`]), whichever is longer; node `n` is home.
struct Metric<'a> {
    c: &'a Costs,
    pts: &'a [[f64; 2]],
    pos: Vec<usize>,
    n: usize,
}

impl<'a> Metric<'a> {
    fn new(c: &'a Costs, pts: &'a [[f64; 2]]) -> Self {
        let n = pts.len();
        let mut pos = vec![usize::MAX; n];
        for (k, &i) in c.order.iter().enumerate() {
            pos[i] = k;
        }
        Metric { c, pts, pos, n }
    }
    fn d(&self, a: usize, b: usize) -> f64 {
        let n = self.n;
        if a == b {
            return 0.0;
        }
        if a == n {
            return self.c.home[b];
        }
        if b == n {
            return self.c.home[a];
        }
        let m = self.c.order.len();
        let (pa, pb) = (self.pos[a], self.pos[b]);
        if pa < m && pb < m {
            if (pa + 1) % m == pb {
                return self.c.leg[pa];
            }
            if (pb + 1) % m == pa {
                return self.c.leg[pb];
            }
        }
        if self.c.pair.len() == n * n {
            let v = self.c.pair[a * n + b];
            if v.is_finite() {
                return v;
            }
        }
        (UNKNOWN_FACTOR * dist(self.pts[a], self.pts[b])).max(self.c.landmarks.bound(a, b))
    }
    /// Length of the closed route home -> r -> home.
    fn route_len(&self, r: &[usize]) -> f64 {
        if r.is_empty() {
            return 0.0;
        }
        let mut l = self.d(self.n, r[0]) + self.d(r[r.len() - 1], self.n);
        for w in r.windows(2) {
            l += self.d(w[0], w[1]);
        }
        l
    }
    /// The route with home at both ends, and its prefix lengths.
    fn full(&self, r: &[usize]) -> (Vec<usize>, Vec<f64>) {
        let mut f = Vec::with_capacity(r.len() + 2);
        f.push(self.n);
        f.extend_from_slice(r);
        f.push(self.n);
        let mut pre = vec![0.0; f.len()];
        for k in 1..f.len() {
            pre[k] = pre[k - 1] + self.d(f[k - 1], f[k]);
        }
        (f, pre)
    }
    /// 2-opt and Or-opt (segments of 1-3) within one route until no move shortens it.
    fn intra(&self, r: &mut Vec<usize>) {
        if r.len() < 2 {
            return;
        }
        let mut f: Vec<usize> = std::iter::once(self.n)
            .chain(r.iter().copied())
            .chain(std::iter::once(self.n))
            .collect();
        let d = |a: usize, b: usize| self.d(a, b);
        for _ in 0..100 {
            let mut better = false;
            let m = f.len();
            for i in 0..m - 2 {
                for j in i + 2..m - 1 {
                    let delta = d(f[i], f[j]) + d(f[i + 1], f[j + 1])
                        - d(f[i], f[i + 1])
                        - d(f[j], f[j + 1]);
                    if delta < -1e-6 {
                        f[i + 1..=j].reverse();
                        better = true;
                    }
                }
            }
            for len in 1..=3usize {
                let mut i = 1;
                while i + len < m {
                    // Segment f[i..i+len] moved between f[j] and f[j+1].
                    let (a, s0, s1, b) = (f[i - 1], f[i], f[i + len - 1], f[i + len]);
                    let gain = d(a, s0) + d(s1, b) - d(a, b);
                    let mut best: Option<(f64, usize, bool)> = None;
                    for j in 0..m - 1 {
                        if j + 1 >= i && j < i + len {
                            continue;
                        }
                        let (x, y) = (f[j], f[j + 1]);
                        for rev in [false, true] {
                            let (h, t) = if rev { (s1, s0) } else { (s0, s1) };
                            let add = d(x, h) + d(t, y) - d(x, y);
                            if add - gain < -1e-6 && best.is_none_or(|b| add - gain < b.0) {
                                best = Some((add - gain, j, rev));
                            }
                        }
                    }
                    if let Some((_, j, rev)) = best {
                        let mut seg: Vec<usize> = f.drain(i..i + len).collect();
                        if rev {
                            seg.reverse();
                        }
                        let at = if j < i { j + 1 } else { j + 1 - len };
                        for (o, v) in seg.into_iter().enumerate() {
                            f.insert(at + o, v);
                        }
                        better = true;
                    }
                    i += 1;
                }
            }
            if !better {
                break;
            }
        }
        *r = f[1..f.len() - 1].to_vec();
    }
}

/// Checkpoints up to which the route elimination of [`improve_split`] also tries ejections
/// (a checkpoint of the removed sortie takes the place of one that moves to a third sortie)
/// and re-orders a sortie that the cheapest insertion leaves over the limits.
const EJECT_UP_TO: usize = 300;

/// Cheapest insertion of `p` into `r` (length `len`): `(added length, position)`.
fn cheapest_insertion(m: &Metric, r: &[usize], p: usize) -> (f64, usize) {
    let n = m.n;
    (0..=r.len())
        .map(|j| {
            let x = if j == 0 { n } else { r[j - 1] };
            let y = if j == r.len() { n } else { r[j] };
            (m.d(x, p) + m.d(p, y) - m.d(x, y), j)
        })
        .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
        .unwrap_or((f64::INFINITY, 0))
}

/// An ejection of [`eliminate`]: (added length, sortie X, X with the checkpoint in place of
/// the ejected one, X's length, sortie Y, position in Y, length added to Y).
type Ejection = (f64, usize, Vec<usize>, f64, usize, usize, f64);

/// Remove sortie `e` by inserting each of its checkpoints (farthest from home first) into the
/// others within the limits (`ok(sortie, length, count)`, the sortie by its index in
/// `routes`); with `deep`, a checkpoint that fits nowhere may go where the cheapest insertion
/// and a re-ordering of that sortie fit, or take the place of one checkpoint of a sortie that
/// then moves to a third sortie. `None` when some checkpoint cannot be placed.
fn eliminate(
    m: &Metric,
    routes: &[Vec<usize>],
    e: usize,
    ok: &dyn Fn(usize, f64, usize) -> bool,
    deep: bool,
) -> Option<Vec<Vec<usize>>> {
    let mut trial: Vec<Vec<usize>> = routes.to_vec();
    let mut lens: Vec<f64> = trial.iter().map(|r| m.route_len(r)).collect();
    let mut pts_e = std::mem::take(&mut trial[e]);
    lens[e] = 0.0;
    pts_e.sort_by(|&a, &b| m.c.home[b].total_cmp(&m.c.home[a]).then(a.cmp(&b)));
    for &p in &pts_e {
        let mut best: Option<(f64, usize, usize)> = None;
        for (k, r) in trial.iter().enumerate() {
            if k == e {
                continue;
            }
            let (add, j) = cheapest_insertion(m, r, p);
            if best.is_none_or(|b| add < b.0) && ok(k, lens[k] + add, r.len() + 1) {
                best = Some((add, k, j));
            }
        }
        if let Some((add, k, j)) = best {
            trial[k].insert(j, p);
            lens[k] += add;
            continue;
        }
        if !deep {
            return None;
        }
        // Insert and re-order.
        let mut placed = false;
        let mut order: Vec<(f64, usize)> = (0..trial.len())
            .filter(|&k| k != e)
            .map(|k| (cheapest_insertion(m, &trial[k], p).0, k))
            .collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        for &(_, k) in order.iter().take(3) {
            let (_, j) = cheapest_insertion(m, &trial[k], p);
            let mut r = trial[k].clone();
            r.insert(j, p);
            m.intra(&mut r);
            let l = m.route_len(&r);
            if ok(k, l, r.len()) {
                trial[k] = r;
                lens[k] = l;
                placed = true;
                break;
            }
        }
        if placed {
            continue;
        }
        // Ejection: p into X in place of one of X's checkpoints r, r into a third sortie Y.
        let mut eject: Option<Ejection> = None;
        for x in 0..trial.len() {
            if x == e {
                continue;
            }
            for t in 0..trial[x].len() {
                let r = trial[x][t];
                let mut xr: Vec<usize> = trial[x].clone();
                xr.remove(t);
                let (add, j) = cheapest_insertion(m, &xr, p);
                let lx = m.route_len(&xr) + add;
                if !ok(x, lx, xr.len() + 1) {
                    continue;
                }
                xr.insert(j, p);
                for y in 0..trial.len() {
                    if y == e || y == x {
                        continue;
                    }
                    let (ay, jy) = cheapest_insertion(m, &trial[y], r);
                    if !ok(y, lens[y] + ay, trial[y].len() + 1) {
                        continue;
                    }
                    let cost = (lx - lens[x]) + ay;
                    if eject.as_ref().is_none_or(|b| cost < b.0) {
                        eject = Some((cost, x, xr.clone(), lx, y, jy, ay));
                    }
                }
            }
        }
        let (_, x, xr, lx, y, jy, ay) = eject?;
        let r = *trial[x].iter().find(|v| !xr.contains(v))?;
        trial[x] = xr;
        lens[x] = lx;
        trial[y].insert(jy, r);
        lens[y] += ay;
    }
    trial.remove(e);
    for r in trial.iter_mut() {
        m.intra(r);
    }
    Some(trial)
}

/// Improve a split by local search between its sorties on the reference metric (the safe tour
/// legs and the safe pairwise matrix; see [`Metric`]): route elimination (every checkpoint of
/// the smallest sortie inserted where it adds the least into the others, when all fit), then
/// relocate, swap and 2-opt* moves between sorties and 2-opt / Or-opt within them, each taken
/// when it lowers the total estimated time and keeps every sortie within `limits` at the
/// inflation `alpha`. Deterministic (no random step). Returns the better of the input and
/// the result by (sorties, total time).
pub fn improve_split(
    c: &Costs,
    pts: &[[f64; 2]],
    split: Split,
    limits: &Limits,
    alpha: f64,
) -> Split {
    let n = pts.len();
    if split.groups.len() < 2 || n < 2 {
        return split;
    }
    let m = Metric::new(c, pts);
    let rc = RouteCosts {
        c,
        m: &m,
        limits,
        alpha,
    };
    let time = |len: f64, cnt: usize| rc.time(len, cnt);
    let ok = |len: f64, cnt: usize| rc.ok(len, cnt);
    let mut routes: Vec<Vec<usize>> = split.groups.clone();
    for r in routes.iter_mut() {
        m.intra(r);
    }
    // Neighbour lists by the metric.
    let neigh: Vec<Vec<usize>> = (0..n)
        .map(|a| {
            let mut v: Vec<(f64, usize)> =
                (0..n).filter(|&b| b != a).map(|b| (m.d(a, b), b)).collect();
            let k = LS_NEIGHBOURS.min(v.len());
            if k < v.len() {
                v.select_nth_unstable_by(k, |x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
                v.truncate(k);
            }
            v.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
            v.into_iter().map(|x| x.1).collect()
        })
        .collect();
    for _ in 0..LS_PASSES {
        let mut changed = false;
        // Route elimination, smallest first.
        let mut by_size: Vec<usize> = (0..routes.len()).collect();
        by_size.sort_by_key(|&k| (routes[k].len(), k));
        for &e in &by_size {
            if let Some(trial) = eliminate(&m, &routes, e, &|_, l, c| ok(l, c), n <= EJECT_UP_TO) {
                routes = trial;
                changed = true;
                break;
            }
        }
        if changed {
            continue;
        }
        // Inter-sortie moves, first improvement per checkpoint.
        let mut fulls: Vec<(Vec<usize>, Vec<f64>)> = routes.iter().map(|r| m.full(r)).collect();
        let mut at = vec![(0usize, 0usize); n];
        let locate = |fulls: &[(Vec<usize>, Vec<f64>)], at: &mut Vec<(usize, usize)>| {
            for (k, (f, _)) in fulls.iter().enumerate() {
                for (i, &v) in f.iter().enumerate() {
                    if v < n {
                        at[v] = (k, i);
                    }
                }
            }
        };
        locate(&fulls, &mut at);
        for p in 0..n {
            for &q in &neigh[p] {
                let ((ka, i), (kb, j)) = (at[p], at[q]);
                if ka == kb {
                    continue;
                }
                let (fa, pa) = (&fulls[ka].0, &fulls[ka].1);
                let (fb, pb) = (&fulls[kb].0, &fulls[kb].1);
                let (la, lb) = (pa[pa.len() - 1], pb[pb.len() - 1]);
                let (ca, cb) = (fa.len() - 2, fb.len() - 2);
                let old = time(la, ca) + time(lb, cb);
                // Candidates: (new A, new B) as full sequences, with lengths.
                let mut cands: Vec<(f64, f64, usize, f64, usize, u8)> = Vec::new();
                // Relocate p next to q (before or after).
                let gain = m.d(fa[i - 1], p) + m.d(p, fa[i + 1]) - m.d(fa[i - 1], fa[i + 1]);
                for (x, y, tag) in [(fb[j - 1], q, 0u8), (q, fb[j + 1], 1u8)] {
                    let add = m.d(x, p) + m.d(p, y) - m.d(x, y);
                    let (na, nb) = (la - gain, lb + add);
                    cands.push((
                        time(na, ca - 1) + time(nb, cb + 1),
                        na,
                        ca - 1,
                        nb,
                        cb + 1,
                        tag,
                    ));
                }
                // Swap p and q.
                {
                    let na = la - m.d(fa[i - 1], p) - m.d(p, fa[i + 1])
                        + m.d(fa[i - 1], q)
                        + m.d(q, fa[i + 1]);
                    let nb = lb - m.d(fb[j - 1], q) - m.d(q, fb[j + 1])
                        + m.d(fb[j - 1], p)
                        + m.d(p, fb[j + 1]);
                    cands.push((time(na, ca) + time(nb, cb), na, ca, nb, cb, 2));
                }
                // 2-opt*: tails exchanged after p and after q.
                {
                    let na = pa[i] + m.d(p, fb[j + 1]) + (lb - pb[j + 1]);
                    let nb = pb[j] + m.d(q, fa[i + 1]) + (la - pa[i + 1]);
                    let (xa, xb) = (i + (cb - j), j + (ca - i));
                    cands.push((time(na, xa) + time(nb, xb), na, xa, nb, xb, 3));
                    // p joined to q (B's head reversed), the two tails joined.
                    let na = pa[i] + m.d(p, q) + pb[j];
                    let nb = (la - pa[i + 1]) + m.d(fa[i + 1], fb[j + 1]) + (lb - pb[j + 1]);
                    let (xa, xb) = (i + j, (ca - i) + (cb - j));
                    cands.push((time(na, xa) + time(nb, xb), na, xa, nb, xb, 4));
                }
                let best = cands
                    .into_iter()
                    .filter(|x| x.0 < old - 1e-6 && ok(x.1, x.2) && ok(x.3, x.4))
                    .min_by(|x, y| x.0.total_cmp(&y.0).then(x.5.cmp(&y.5)));
                let Some((_, _, _, _, _, tag)) = best else {
                    continue;
                };
                let a: Vec<usize> = fa[1..fa.len() - 1].to_vec();
                let b: Vec<usize> = fb[1..fb.len() - 1].to_vec();
                let (i0, j0) = (i - 1, j - 1);
                let (na, nb): (Vec<usize>, Vec<usize>) = match tag {
                    0 | 1 => {
                        let mut a2 = a.clone();
                        a2.remove(i0);
                        let mut b2 = b.clone();
                        b2.insert(if tag == 0 { j0 } else { j0 + 1 }, p);
                        (a2, b2)
                    }
                    2 => {
                        let (mut a2, mut b2) = (a.clone(), b.clone());
                        a2[i0] = q;
                        b2[j0] = p;
                        (a2, b2)
                    }
                    3 => {
                        let a2 = a[..=i0].iter().chain(b[j0 + 1..].iter()).copied().collect();
                        let b2 = b[..=j0].iter().chain(a[i0 + 1..].iter()).copied().collect();
                        (a2, b2)
                    }
                    _ => {
                        let a2 = a[..=i0]
                            .iter()
                            .chain(b[..=j0].iter().rev())
                            .copied()
                            .collect();
                        let b2 = a[i0 + 1..]
                            .iter()
                            .rev()
                            .chain(b[j0 + 1..].iter())
                            .copied()
                            .collect();
                        (a2, b2)
                    }
                };
                routes[ka] = na;
                routes[kb] = nb;
                m.intra(&mut routes[ka]);
                m.intra(&mut routes[kb]);
                fulls[ka] = m.full(&routes[ka]);
                fulls[kb] = m.full(&routes[kb]);
                locate(&fulls, &mut at);
                changed = true;
                break;
            }
        }
        routes.retain(|r| !r.is_empty());
        if !changed {
            break;
        }
    }
    if !(rc.fit(&routes) && rc.better(&routes, &split.groups)) {
        return split;
    }
    rc.split(routes)
}

/// How many of `groups` hold each checkpoint `0..n` (1 for each when every checkpoint is in
/// exactly one).
fn times_assigned<'a>(n: usize, groups: impl IntoIterator<Item = &'a [usize]>) -> Vec<usize> {
    let mut seen = vec![0usize; n];
    for g in groups {
        for &c in g {
            seen[c] += 1;
        }
    }
    seen
}

/// A split's routes as its searches see them: each route's estimated seconds and fit at
/// inflation `alpha` on the metric `m` (an empty route takes no time and always fits).
struct RouteCosts<'a> {
    c: &'a Costs,
    m: &'a Metric<'a>,
    limits: &'a Limits,
    alpha: f64,
}

impl RouteCosts<'_> {
    /// Estimated seconds of a route of length `len` through `cnt` checkpoints.
    fn time(&self, len: f64, cnt: usize) -> f64 {
        if cnt == 0 {
            0.0
        } else {
            self.c.estimate(len, cnt, self.alpha).0
        }
    }

    /// Whether that route fits the limits.
    fn ok(&self, len: f64, cnt: usize) -> bool {
        cnt == 0 || fits(self.limits, self.c.estimate(len, cnt, self.alpha))
    }

    /// Estimated seconds of all routes.
    fn total(&self, gs: &[Vec<usize>]) -> f64 {
        gs.iter()
            .map(|r| self.time(self.m.route_len(r), r.len()))
            .sum()
    }

    /// Whether every route fits.
    fn fit(&self, gs: &[Vec<usize>]) -> bool {
        gs.iter().all(|r| self.ok(self.m.route_len(r), r.len()))
    }

    /// `a` better than `b`: fewer routes, or as many and less estimated time.
    fn better(&self, a: &[Vec<usize>], b: &[Vec<usize>]) -> bool {
        a.len() < b.len() || (a.len() == b.len() && self.total(a) < self.total(b) - 1e-6)
    }

    /// The routes as a split, with their estimates.
    fn split(&self, groups: Vec<Vec<usize>>) -> Split {
        Split {
            estimate_s: groups
                .iter()
                .map(|r| self.time(self.m.route_len(r), r.len()))
                .collect(),
            groups,
        }
    }
}

/// Ruin-and-recreate iterations of [`search_split`] per checkpoint, and their bounds, for the
/// calibrated splits' searches.
pub const SEARCH_PER_POINT: usize = 20;
pub const SEARCH_MIN: usize = 2_000;
pub const SEARCH_MAX: usize = 20_000;
/// The first split's search gets this many times [`SEARCH_PER_POINT`] and [`SEARCH_MAX`] (issue
/// #16, with the landmark estimates: at 1,000 checkpoints on N22W160's random sets, mostly sea,
/// 24, 24, 25 sorties against 26, 25, 26 with the calibrated searches at four times too, where
/// an independent solver, PyVRP at 20,000 iterations and 70-90 s per solve, needs 23 on the
/// first; about 1.5 s more per search; BENCHMARKS.md).
pub const FIRST_SEARCH_FACTOR: usize = 4;
/// The iterations of a search's first round over `n` checkpoints at `factor` times
/// [`SEARCH_PER_POINT`] and [`SEARCH_MAX`].
fn search_iterations(n: usize, factor: usize) -> usize {
    (factor * SEARCH_PER_POINT * n).clamp(SEARCH_MIN, factor * SEARCH_MAX)
}
/// Neighbours per checkpoint the search's ruin walks and its insertions try.
const SEARCH_NEIGHBOURS: usize = 40;
/// The sub-seed round of [`search_split`] (with the split's inflation's round as `k`).
pub const SEARCH_ROUND: usize = 3000;

/// Improve a split by ruin and recreate ([`super::sortie_search`]) on the reference metric
/// ([`Metric`]) at the inflation `alpha`, for `iterations`, with the RNG of `seed`: the better
/// (fewer sorties, then less estimated time) of the input, when it fits on the metric, and the
/// search's result; `None` when neither fits (a route over the limits is trimmed and its
/// checkpoints searched for a place).
pub fn search_split(
    c: &Costs,
    pts: &[[f64; 2]],
    split: &Split,
    limits: &Limits,
    alpha: f64,
    iterations: usize,
    seed: u64,
) -> (Option<Split>, super::sortie_search::SearchReport) {
    use rand::SeedableRng;
    let n = pts.len();
    let m = Metric::new(c, pts);
    let rc = RouteCosts {
        c,
        m: &m,
        limits,
        alpha,
    };
    let time = |len: f64, cnt: usize| rc.time(len, cnt);
    let ok = |len: f64, cnt: usize| rc.ok(len, cnt);
    // The metric as a dense matrix over the checkpoints and home (node n).
    let w = n + 1;
    let dense: Vec<f64> = (0..w * w).map(|k| m.d(k / w, k % w)).collect();
    let d = |a: usize, b: usize| dense[a * w + b];
    let neigh: Vec<Vec<usize>> = (0..n)
        .map(|a| {
            let mut v: Vec<(f64, usize)> = (0..n)
                .filter(|&b| b != a)
                .map(|b| (dense[a * w + b], b))
                .collect();
            let k = SEARCH_NEIGHBOURS.min(v.len());
            if k < v.len() {
                v.select_nth_unstable_by(k, |x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
                v.truncate(k);
            }
            v.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
            v.into_iter().map(|x| x.1).collect()
        })
        .collect();
    let p = super::sortie_search::Problem {
        n,
        d: &d,
        time: &time,
        ok: &ok,
        neigh: &neigh,
    };
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let (found, report) =
        super::sortie_search::search(&p, split.groups.clone(), iterations, &mut rng);
    let once = |gs: &[Vec<usize>]| {
        times_assigned(n, gs.iter().map(Vec::as_slice))
            .iter()
            .all(|&k| k == 1)
    };
    let found = found.map(|mut routes| {
        for r in routes.iter_mut() {
            m.intra(r);
        }
        routes
    });
    let input_ok = rc.fit(&split.groups);
    let pick = match found {
        Some(r) if rc.fit(&r) && once(&r) => {
            let better = !input_ok || rc.better(&r, &split.groups);
            Some(if better { r } else { split.groups.clone() })
        }
        _ => input_ok.then(|| split.groups.clone()),
    };
    (pick.map(|groups| rc.split(groups)), report)
}

/// Rounds of [`search_exact`] after the first search at most.
pub const EXACT_ROUNDS: usize = 3;

/// [`search_split`], then the legs its routes use without a computed safe distance computed
/// ([`refine_routes`]) and the search run again (a quarter of the iterations) from its result on
/// the corrected metric, until its routes use none or [`EXACT_ROUNDS`] rounds have run. The
/// split's estimates are on the corrected metric; the input split (re-estimated) when no round
/// finds routes that fit. `tag` separates the sub-seeds of the calls; `factor` multiplies the
/// iterations ([`SEARCH_PER_POINT`], [`SEARCH_MAX`]).
#[allow(clippy::too_many_arguments)]
pub fn search_exact(
    c: &mut Costs,
    pts: &[[f64; 2]],
    split: Split,
    limits: &Limits,
    alpha: f64,
    seed: u64,
    tag: usize,
    factor: usize,
) -> (Split, Vec<super::sortie_search::SearchReport>) {
    let n = pts.len();
    let full = search_iterations(n, factor);
    let mut reports = Vec::new();
    let mut cur = split;
    for round in 0..=EXACT_ROUNDS {
        let iterations = if round == 0 { full } else { full / 4 };
        let (found, mut rep) = search_split(
            c,
            pts,
            &cur,
            limits,
            alpha,
            iterations,
            sub_seed(seed, SEARCH_ROUND + tag, round),
        );
        let Some(found) = found else {
            reports.push(rep);
            break;
        };
        rep.refined = refine_routes(c, &found.groups);
        let refined = rep.refined;
        reports.push(rep);
        cur = found;
        if refined == 0 {
            break;
        }
    }
    let m = Metric::new(c, pts);
    let rc = RouteCosts {
        c,
        m: &m,
        limits,
        alpha,
    };
    (rc.split(cur.groups), reports)
}

/// The first re-split round of the calibrated split (its sub-seeds differ from the first's).
pub const CALIBRATED_ROUND: usize = 100;

/// The calibration of the split from the built missions (see [`plan_sorties`]).
#[derive(Debug, Clone, serde::Serialize)]
pub struct Calibration {
    /// The first split's total estimated flight time before planning (the sum of its runs'
    /// estimates at [`ALPHA`], merged and improved), seconds.
    pub first_split_s: f64,
    /// The largest flown / reference distance ratio of the first split's built sorties.
    pub ratio: f64,
    /// The median of those ratios: the calibrated split is not planned when it is expected to
    /// save nothing at this ratio ([`Calibration::not_planned`]).
    pub median_ratio: f64,
    /// The inflation of the calibrated split, when one was made (the last tried).
    pub alpha: Option<f64>,
    /// Its sortie count before planning.
    pub split: Option<usize>,
    /// Every calibrated inflation tried, largest first, with its split's sortie count: the
    /// first that cuts fewer sorties than the first split and its planned sorties is planned.
    pub tried: Vec<(f64, usize)>,
    /// Its sortie count after planning (with re-splits), when planned.
    pub planned: Option<usize>,
    /// How many sorties of the calibrated split that would be planned fit the limits by their
    /// estimates at its inflation but not at the median ratio ([`Calibration::median_ratio`]):
    /// none unless the median is above the inflation.
    pub over_at_median: Option<usize>,
    /// True when the calibrated split was cut but not planned: at least as many of its sorties
    /// as it would save are counted in `over_at_median`, so it is expected to
    /// save nothing (on N22W160 at 1,000 checkpoints 8-10 against 1-3; planned, those splits
    /// came out at 26-30 sorties from 22-24 and were never kept, BENCHMARKS.md).
    pub not_planned: bool,
    /// True when its sorties were taken (fewer than the first split's).
    pub taken: bool,
    /// Why the calibrated split was not taken, when it failed.
    pub note: Option<String>,
    /// The repairs and eliminations after planning ([`Learned`]).
    pub after_planning: Learned,
}

/// Reference legs between consecutive checkpoints of a group `g` (tour neighbours, else the
/// pairwise safe matrix, else the metric's estimate, [`Metric::d`]), `legs[k]` from `g[k]`
/// to `g[(k + 1) % len]`.
fn group_legs(inp: &SortieInputs, costs: &Costs, g: &[usize]) -> Vec<f64> {
    let m = Metric::new(costs, inp.checkpoints);
    (0..g.len())
        .map(|k| m.d(g[k], g[(k + 1) % g.len()]))
        .collect()
}

/// Plan the groups `pending` (checkpoints, estimate) in parallel, each with its sub-seed of
/// round `round0 + r`; a sortie over the limits is first repaired ([`repair`]: its cheapest
/// checkpoints moved into sorties with slack by the planned sorties' calibrated estimates, the
/// touched sorties planned again, kept when all fit), else split in two (inflation `alpha`) and
/// both planned again, for up to [`MAX_ROUNDS`] rounds. Returns the sorties, the re-split count
/// and each round's wall time.
#[allow(clippy::type_complexity)]
fn plan_groups(
    inp: &SortieInputs,
    costs: &Costs,
    mut pending: Vec<(Vec<usize>, f64)>,
    alpha: f64,
    round0: usize,
    learned: &mut Learned,
) -> Result<(Vec<Sortie>, usize, Vec<f64>), AppError> {
    let limits = &inp.options.limits;
    let mut rounds_s = Vec::new();
    let mut resplits = 0;
    let mut done: Vec<Sortie> = Vec::new();
    // The repairs' sub-seeds count this call's repairs only, so that an earlier phase (the
    // first round's repairs before the calibrated round's) does not change them.
    let repairs_before = learned.repairs_tried;
    for round in 0..=MAX_ROUNDS {
        let t_round = std::time::Instant::now();
        let planned: Vec<Result<Sortie, AppError>> = pending
            .par_iter()
            .enumerate()
            .map(|(k, (g, est))| plan_retrying(inp, g, sub_seed(inp.seed, round0 + round, k), *est))
            .collect();
        rounds_s.push(t_round.elapsed().as_secs_f64());
        let mut next: Vec<(Vec<usize>, f64)> = Vec::new();
        let mut over: Vec<Sortie> = Vec::new();
        for (p, (g, est)) in planned.into_iter().zip(pending.iter()) {
            let s = p?;
            let verdict = limits.verdict(&s.flight);
            if verdict.fits || inp.options.force.is_some() && !limits.any() {
                done.push(s);
                continue;
            }
            if g.len() == 1 {
                // One checkpoint alone, planned and built, is over the limits (its estimate
                // fitted, else the split refused it): nothing to split or move; an explicit
                // refusal naming it rather than a plan whose `endurance.fits` is false.
                return Err(alone_over_limits(inp, g[0], &s, *est));
            }
            if round == MAX_ROUNDS {
                return Err(AppError::new(
                    Exit::Infeasible,
                    anyhow!(
                        "a sortie of {} checkpoints is still over the limits after {MAX_ROUNDS} \
                         re-splits: {}; nothing was written",
                        g.len(),
                        verdict.reasons.join("; ")
                    ),
                ));
            }
            over.push(s);
        }
        for s in over {
            // Repair first: move its cheapest checkpoints into sorties with slack.
            if limits.any() {
                let t_repair = std::time::Instant::now();
                let tried = learned.repairs_tried;
                let tag = REPAIR_ROUND + round0 + (tried - repairs_before);
                let fixed = repair(inp, costs, &done, &s, tag, learned);
                if learned.repairs_tried > tried {
                    rounds_s.push(t_repair.elapsed().as_secs_f64());
                }
                if let Some((mine, theirs)) = fixed {
                    for (k, t) in theirs {
                        done[k] = t;
                    }
                    done.push(mine);
                    continue;
                }
            }
            // Over: split it in two and plan both again (they come after this round's others).
            resplits += 1;
            let g = &s.checkpoints;
            let legs = group_legs(inp, costs, g);
            let halves = split_exact(costs, g, &legs, false, 2, alpha).ok_or_else(|| {
                AppError::new(Exit::Internal, anyhow!("splitting a sortie in two failed"))
            })?;
            for (h, e) in halves.groups.into_iter().zip(halves.estimate_s) {
                next.push((h, e));
            }
        }
        if next.is_empty() {
            break;
        }
        pending = next;
    }
    Ok((done, resplits, rounds_s))
}

/// The refusal of a sortie of one checkpoint `c` that is over the limits after planning
/// (exit 4, nothing written): the checkpoint, its planned out-and-back against the usable
/// endurance (and distance), and the split's estimate `est_s` that had let it through.
fn alone_over_limits(inp: &SortieInputs, c: usize, s: &Sortie, est_s: f64) -> AppError {
    let limits = &inp.options.limits;
    let (lat, lon) = inp.frame.to_geo(inp.checkpoints[c]);
    AppError::new(
        Exit::Infeasible,
        anyhow!(
            "checkpoint {} ({lat:.6}, {lon:.6}) cannot be flown alone within the limits: its \
             planned out-and-back flies {} over {:.2} km{} against the usable {}{} (the \
             split's estimate was {}); a longer --endurance or --max-distance, a smaller \
             --reserve{}, or another --home; nothing was written",
            inp.label(c),
            endurance::fmt_duration(s.flight.total_s),
            s.flight.distance_m / 1000.0,
            hold_counted(inp.build.hover),
            limits
                .usable_s()
                .map_or("no time limit".into(), endurance::fmt_duration),
            limits
                .usable_m()
                .map_or(String::new(), |m| format!(", {:.2} km", m / 1000.0)),
            endurance::fmt_duration(est_s),
            shorter_hover(inp.build.hover),
        ),
    )
}

/// The first sub-seed round of the repairs of sorties over the limits ([`repair`]).
pub const REPAIR_ROUND: usize = 1000;
/// The first sub-seed round of the eliminations after planning ([`eliminate_planned`]).
pub const ELIMINATE_ROUND: usize = 2000;
/// Margin below the usable endurance (and distance) that a repaired or eliminated sortie's
/// calibrated estimate must keep: the GA of a changed set does not fly exactly the estimate.
pub const LEARNED_MARGIN: f64 = 0.005;
/// Sub-seeds a repaired or eliminated sortie is planned with at most, while it comes out
/// over the limits (see [`plan_all`]); above [`EJECT_UP_TO`] checkpoints only while it is a
/// near miss ([`NEAR_MISS`]). Above that size it was 1 seed until the calibrated round that
/// is expected to save nothing stopped being planned (BENCHMARKS.md).
pub const LEARNED_SEEDS: usize = 3;
/// How far over the limits (a fraction of the usable endurance or distance) a re-planned
/// sortie of a set above [`EJECT_UP_TO`] checkpoints may come out and still be planned with
/// the next sub-seed: N22W160's misses at 1,000 points were 0.1-0.8% over, Kauai's land's
/// 8-19%.
pub const NEAR_MISS: f64 = 0.02;

/// True when `t` is over the limits by at most [`NEAR_MISS`] of each.
fn near_miss(limits: &Limits, t: &FlightTime) -> bool {
    fits_scaled(limits, (t.total_s, t.distance_m), 1.0 + NEAR_MISS)
}

/// Failed eliminations after planning at most (each costs a planning of the touched sorties).
pub const MAX_ELIMINATION_FAILS: usize = 2;
/// Checkpoints planned again by the eliminations after planning at most, as a multiple of the
/// checkpoint count (one more planning round's worth): the bound on their time.
pub const ELIMINATION_WORK: f64 = 1.0;

/// What planning taught the split (see [`repair`] and [`eliminate_planned`]), for `plan.json`.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Learned {
    /// Sorties over the limits for which a repair was planned.
    pub repairs_tried: usize,
    /// Repairs kept (every touched sortie fitted after planning).
    pub repairs_kept: usize,
    /// Checkpoints moved by the kept repairs.
    pub repair_moves: usize,
    /// Eliminations of a planned sortie tried (planned).
    pub eliminations_tried: usize,
    /// Eliminations kept (one sortie fewer each).
    pub eliminations_kept: usize,
    /// Checkpoints planned again by the eliminations.
    pub eliminations_replanned: usize,
    /// Sum over the final sorties of the reference length of the order the split gave them
    /// (the safe matrix, from home and back), metres.
    pub split_order_m: f64,
    /// The same for the order the planner flew (by the path's closest approaches), metres.
    pub flown_order_m: f64,
    /// The flown distance of the final sorties, metres.
    pub flown_m: f64,
    /// Why attempts failed (planning errors), in order.
    pub notes: Vec<String>,
}

/// The checkpoints of a planned sortie in the order its path passes them, starting from home
/// (the planner's `order` over the sortie's points, rotated to home and with home and the
/// helper points left out); the split's order when that is not a permutation.
fn flown_route(inp: &SortieInputs, s: &Sortie) -> Vec<usize> {
    let g = &s.checkpoints;
    let order = &s.result.order;
    if order.is_empty() {
        return g.clone();
    }
    let home_at = s
        .points
        .iter()
        .enumerate()
        .skip(g.len())
        .find(|(_, &p)| dist(p, inp.home) < 1.0)
        .map(|(i, _)| i)
        .or_else(|| (0..g.len()).find(|&i| dist(s.points[i], inp.home) < 1.0));
    let start = home_at
        .and_then(|h| order.iter().position(|&i| i == h))
        .unwrap_or(0);
    let mut seen = vec![false; g.len()];
    let mut r = Vec::with_capacity(g.len());
    for k in 0..order.len() {
        let i = order[(start + k) % order.len()];
        if i < g.len() && !seen[i] {
            seen[i] = true;
            r.push(g[i]);
        }
    }
    if r.len() != g.len() {
        return g.clone();
    }
    r
}

/// A planned sortie as the calibrated estimate sees it: its flown order's reference length
/// `len`, the flown / reference distance ratio `q`, the built mission's flight time `t` and
/// distance `d`. A changed checkpoint set `(len', cnt')` is estimated as
/// `t + q (len' - len) / v + hold (cnt' - cnt)` and `d + q (len' - len)`.
#[derive(Debug, Clone)]
struct Known {
    route: Vec<usize>,
    len: f64,
    q: f64,
    t: f64,
    d: f64,
}

impl Known {
    fn new(inp: &SortieInputs, m: &Metric, s: &Sortie) -> Known {
        let route = flown_route(inp, s);
        let len = m.route_len(&route);
        let q = if len > 1.0 && s.flight.distance_m.is_finite() {
            s.flight.distance_m / len
        } else {
            1.0
        };
        Known {
            route,
            len,
            q,
            t: s.flight.total_s,
            d: s.flight.distance_m,
        }
    }
    fn predict(&self, c: &Costs, len: f64, cnt: usize) -> (f64, f64) {
        let dd = self.q * (len - self.len);
        (
            self.t + dd / c.speed + c.hold_s * (cnt as f64 - self.route.len() as f64),
            self.d + dd,
        )
    }
}

/// `t` within the limits less [`LEARNED_MARGIN`].
fn fits_learned(limits: &Limits, t: (f64, f64)) -> bool {
    fits_scaled(limits, t, 1.0 - LEARNED_MARGIN)
}

/// Plan `groups` in parallel with the sub-seeds of round `tag` (a group that comes out over
/// the limits with up to [`LEARNED_SEEDS`] sub-seeds, the shortest kept); `None` (with the
/// reason in `learned.notes`) when one does not plan.
fn plan_all(
    inp: &SortieInputs,
    costs: &Costs,
    groups: &[Vec<usize>],
    tag: usize,
    learned: &mut Learned,
) -> Option<Vec<Sortie>> {
    let limits = &inp.options.limits;
    let planned: Vec<Result<Sortie, AppError>> = groups
        .par_iter()
        .enumerate()
        .map(|(k, g)| {
            let est = estimate_run(costs, g, &group_legs(inp, costs, g), ALPHA).0;
            // A sortie that comes out over is planned again with the next sub-seeds (the
            // GA's spread is about the margin), the shortest kept.
            let mut best = plan_retrying(inp, g, sub_seed(inp.seed, tag, k), est)?;
            // Above EJECT_UP_TO checkpoints only a near miss is planned again (within
            // NEAR_MISS of the limits: another seed's spread cannot win back more, and on
            // Kauai's land, 8-19% over, the seeds cost 16 s for nothing).
            let large = inp.checkpoints.len() > EJECT_UP_TO;
            for a in 1..LEARNED_SEEDS {
                if limits.verdict(&best.flight).fits || large && !near_miss(limits, &best.flight) {
                    break;
                }
                let s = plan_retrying(inp, g, sub_seed(sub_seed(inp.seed, tag, k), a, 1), est)?;
                if s.flight.total_s < best.flight.total_s {
                    best = s;
                }
            }
            Ok(best)
        })
        .collect();
    let mut out = Vec::with_capacity(groups.len());
    for p in planned {
        match p {
            Ok(s) => out.push(s),
            Err(e) => {
                learned.notes.push(format!("round {tag}: {:#}", e.error));
                return None;
            }
        }
    }
    Some(out)
}

/// [`plan_all`], kept only when every planned sortie fits the limits.
fn plan_all_fitting(
    inp: &SortieInputs,
    costs: &Costs,
    groups: &[Vec<usize>],
    tag: usize,
    learned: &mut Learned,
) -> Option<Vec<Sortie>> {
    let limits = &inp.options.limits;
    let out = plan_all(inp, costs, groups, tag, learned)?;
    if let Some(s) = out.iter().find(|s| !limits.verdict(&s.flight).fits) {
        learned.notes.push(format!(
            "round {tag}: a sortie of {} checkpoints came out at {} over the limits",
            s.checkpoints.len(),
            endurance::fmt_duration(s.flight.total_s)
        ));
        return None;
    }
    Some(out)
}

/// Repair a planned sortie `over` that came out over the limits before it is split in two:
/// move its cheapest checkpoints (the least added reference length in a receiver less the
/// length saved in `over`, each scaled by that sortie's flown / reference ratio) into the
/// planned sorties `done` that have slack by their calibrated estimates ([`Known`]), until
/// `over`'s own calibrated estimate fits; then plan `over` and the touched sorties again
/// (sub-seeds of round `tag`) and return them (`over`'s new sortie, and each replaced sortie
/// of `done` by its index) when every one fits. `None` when no such move set exists or the
/// planned sorties do not all fit.
fn repair(
    inp: &SortieInputs,
    costs: &Costs,
    done: &[Sortie],
    over: &Sortie,
    tag: usize,
    learned: &mut Learned,
) -> Option<(Sortie, Vec<(usize, Sortie)>)> {
    let limits = &inp.options.limits;
    if done.is_empty() || over.checkpoints.len() < 2 {
        return None;
    }
    let m = Metric::new(costs, inp.checkpoints);
    let me = Known::new(inp, &m, over);
    let others: Vec<Known> = done.iter().map(|s| Known::new(inp, &m, s)).collect();
    let mut mine = me.route.clone();
    let mut theirs: Vec<Vec<usize>> = others.iter().map(|k| k.route.clone()).collect();
    let mut touched = vec![false; done.len()];
    let mut moves = 0;
    let max_moves = (over.checkpoints.len() / 2).max(1);
    loop {
        if fits_learned(limits, me.predict(costs, m.route_len(&mine), mine.len())) {
            break;
        }
        if moves >= max_moves || mine.len() < 2 {
            return None;
        }
        // Every move of one of mine into a receiver that keeps its calibrated estimate within
        // the limits: (net cost, saved in mine, position in mine, receiver, position in it).
        let len_mine = m.route_len(&mine);
        let mut cands: Vec<(f64, f64, usize, usize, usize)> = Vec::new();
        for (i, &p) in mine.iter().enumerate() {
            let x = if i == 0 { m.n } else { mine[i - 1] };
            let y = if i + 1 == mine.len() {
                m.n
            } else {
                mine[i + 1]
            };
            let save = m.d(x, p) + m.d(p, y) - m.d(x, y);
            if save <= 0.0 {
                continue;
            }
            for (k, r) in theirs.iter().enumerate() {
                let (add, j) = cheapest_insertion(&m, r, p);
                let len_r = m.route_len(r) + add;
                if !fits_learned(limits, others[k].predict(costs, len_r, r.len() + 1)) {
                    continue;
                }
                cands.push((others[k].q * add - me.q * save, save, i, k, j));
            }
        }
        // A move that makes mine fit, the cheapest; else the least cost per metre saved.
        let completes = |c: &(f64, f64, usize, usize, usize)| {
            fits_learned(limits, me.predict(costs, len_mine - c.1, mine.len() - 1))
        };
        let order = |a: &(f64, f64, usize, usize, usize), b: &(f64, f64, usize, usize, usize)| {
            a.0.total_cmp(&b.0).then((a.2, a.3).cmp(&(b.2, b.3)))
        };
        let best = cands
            .iter()
            .filter(|c| completes(c))
            .min_by(|a, b| order(a, b))
            .or_else(|| {
                cands.iter().min_by(|a, b| {
                    (a.0.max(0.0) / a.1)
                        .total_cmp(&(b.0.max(0.0) / b.1))
                        .then(order(a, b))
                })
            })
            .copied();
        let (_, _, i, k, j) = best?;
        let p = mine.remove(i);
        theirs[k].insert(j, p);
        touched[k] = true;
        moves += 1;
    }
    if moves == 0 {
        return None;
    }
    m.intra(&mut mine);
    let idx: Vec<usize> = (0..done.len()).filter(|&k| touched[k]).collect();
    let mut groups = vec![mine];
    for &k in &idx {
        let mut r = theirs[k].clone();
        m.intra(&mut r);
        groups.push(r);
    }
    learned.repairs_tried += 1;
    let mut planned = plan_all_fitting(inp, costs, &groups, tag, learned)?.into_iter();
    let mine = planned.next()?;
    learned.repairs_kept += 1;
    learned.repair_moves += moves;
    Some((mine, idx.into_iter().zip(planned).collect()))
}

/// Elimination after planning: with each planned sortie's calibrated estimate ([`Known`]),
/// dissolve the sortie of the shortest flight time into the others ([`eliminate`], the split's
/// route elimination, its insertions judged by the receivers' calibrated estimates), plan the
/// touched sorties again (sub-seeds of round [`ELIMINATE_ROUND`] + attempt) and keep the result
/// when every one fits; repeat while that succeeds, trying the sorties shortest first each time,
/// for at most [`MAX_ELIMINATION_FAILS`] failed plannings and [`ELIMINATION_WORK`] x n
/// checkpoints planned again. Deterministic from the seed.
fn eliminate_planned(
    inp: &SortieInputs,
    costs: &Costs,
    mut sorties: Vec<Sortie>,
    learned: &mut Learned,
    rounds_s: &mut Vec<f64>,
) -> Vec<Sortie> {
    let limits = &inp.options.limits;
    let n = inp.checkpoints.len();
    let budget = (ELIMINATION_WORK * n as f64).ceil() as usize;
    let mut fails = 0;
    let m = Metric::new(costs, inp.checkpoints);
    // The repairs' sub-seeds count this phase's repairs only: the planning rounds before it
    // (a calibrated round that is not kept, say) must not change the eliminations' plans.
    let repairs_before = learned.repairs_tried;
    'outer: while sorties.len() >= 2 {
        let known: Vec<Known> = sorties.iter().map(|s| Known::new(inp, &m, s)).collect();
        let routes: Vec<Vec<usize>> = known.iter().map(|k| k.route.clone()).collect();
        let ok = |k: usize, len: f64, cnt: usize| {
            cnt == 0 || fits_learned(limits, known[k].predict(costs, len, cnt))
        };
        let mut by_time: Vec<usize> = (0..sorties.len()).collect();
        by_time.sort_by(|&a, &b| {
            sorties[a]
                .flight
                .total_s
                .total_cmp(&sorties[b].flight.total_s)
                .then(a.cmp(&b))
        });
        for &e in &by_time {
            if fails >= MAX_ELIMINATION_FAILS {
                break 'outer;
            }
            let Some(trial) = eliminate(&m, &routes, e, &ok, n <= EJECT_UP_TO) else {
                continue;
            };
            // trial[j] is routes[j] (j < e) or routes[j + 1] with checkpoints added.
            let orig = |j: usize| if j < e { j } else { j + 1 };
            let same = |a: &[usize], b: &[usize]| {
                let (mut x, mut y) = (a.to_vec(), b.to_vec());
                x.sort_unstable();
                y.sort_unstable();
                x == y
            };
            let touched: Vec<usize> = (0..trial.len())
                .filter(|&j| !same(&trial[j], &routes[orig(j)]))
                .collect();
            let work: usize = touched.iter().map(|&j| trial[j].len()).sum();
            if learned.eliminations_replanned + work > budget {
                break 'outer;
            }
            let groups: Vec<Vec<usize>> = touched.iter().map(|&j| trial[j].clone()).collect();
            let tag = ELIMINATE_ROUND + learned.eliminations_tried;
            learned.eliminations_tried += 1;
            learned.eliminations_replanned += work;
            let t0 = std::time::Instant::now();
            let planned = plan_all(inp, costs, &groups, tag, learned);
            rounds_s.push(t0.elapsed().as_secs_f64());
            let Some(planned) = planned else {
                fails += 1;
                continue;
            };
            // Sortie e goes; the touched ones are replaced by their new plans; a touched
            // sortie that came out over is repaired by the others ([`repair`]) or the
            // elimination fails.
            let mut fitting: Vec<Sortie> = Vec::with_capacity(trial.len());
            let mut over: Vec<Sortie> = Vec::new();
            let mut planned = planned.into_iter();
            for j in 0..trial.len() {
                let s = if touched.contains(&j) {
                    planned.next()
                } else {
                    Some(sorties[orig(j)].clone())
                };
                match s {
                    Some(s) if limits.verdict(&s.flight).fits => fitting.push(s),
                    Some(s) => over.push(s),
                    None => {}
                }
            }
            let mut repaired = true;
            for s in over {
                learned.notes.push(format!(
                    "round {tag}: a sortie of {} checkpoints came out at {} over the limits",
                    s.checkpoints.len(),
                    endurance::fmt_duration(s.flight.total_s)
                ));
                let tag = REPAIR_ROUND + ELIMINATE_ROUND + (learned.repairs_tried - repairs_before);
                let t1 = std::time::Instant::now();
                let fixed = repair(inp, costs, &fitting, &s, tag, learned);
                rounds_s.push(t1.elapsed().as_secs_f64());
                match fixed {
                    Some((mine, theirs)) => {
                        learned.eliminations_replanned += mine.checkpoints.len()
                            + theirs.iter().map(|t| t.1.checkpoints.len()).sum::<usize>();
                        for (k, t) in theirs {
                            fitting[k] = t;
                        }
                        fitting.push(mine);
                    }
                    None => {
                        repaired = false;
                        break;
                    }
                }
            }
            if !repaired {
                fails += 1;
                continue;
            }
            sorties = fitting;
            learned.eliminations_kept += 1;
            continue 'outer;
        }
        break;
    }
    sorties
}

/// The points of a sortie's problem: its checkpoints, home (unless within 1 m of one), and
/// helper points half a camera radius beside the first checkpoint while fewer than 3.
fn sortie_points(inp: &SortieInputs, g: &[usize]) -> Vec<[f64; 2]> {
    let mut pts: Vec<[f64; 2]> = g.iter().map(|&c| inp.checkpoints[c]).collect();
    if !pts.iter().any(|&p| dist(p, inp.home) < 1.0) {
        pts.push(inp.home);
    }
    let limit = inp.settings.ceiling - inp.settings.clearance;
    let r = 0.5 * inp.settings.radius;
    let base = pts[0];
    for dir in [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]] {
        if pts.len() >= 3 {
            break;
        }
        let p = [base[0] + r * dir[0], base[1] + r * dir[1]];
        if inp
            .terrain
            .max_height_on_segment(base, p)
            .is_some_and(|h| h <= limit)
        {
            pts.push(p);
        }
    }
    pts
}

/// Attempts per sortie: a sortie whose path or mission is refused (exit 4) is planned again
/// with the next sub-seed.
pub const ATTEMPTS: usize = 3;

fn plan_retrying(inp: &SortieInputs, g: &[usize], seed: u64, est: f64) -> Result<Sortie, AppError> {
    let mut last = None;
    for a in 0..ATTEMPTS {
        let s = if a == 0 { seed } else { sub_seed(seed, a, 0) };
        match plan_one(inp, g, s, est) {
            Ok(mut v) => {
                v.attempts = a + 1;
                return Ok(v);
            }
            Err(e) if e.exit == Exit::Infeasible => last = Some(e),
            Err(e) => return Err(e),
        }
    }
    Err(last
        .map(|e| {
            AppError::new(
                e.exit,
                e.error.context(format!(
                    "after {ATTEMPTS} attempts with different sub-seeds"
                )),
            )
        })
        .unwrap_or_else(|| AppError::new(Exit::Internal, anyhow!("no attempt was made"))))
}

/// Whether some of `points` (a sortie's checkpoints and home) lie outside the largest free
/// region of the ordering's safe-cell map over the sortie's own box (after the move within
/// the camera radius the ordering allows, [`SafeMap::with_reach`]): their legs there would be
/// guesses. False where the ordering is not obstacle-aware.
fn cut_off_in_own_box(inp: &SortieInputs, points: &[[f64; 2]]) -> bool {
    if !plan::init::geodesic_ordering(inp.settings) {
        return false;
    }
    let domain = plan::ga::domain(inp.terrain, points, inp.settings);
    let map = SafeMap::new_from(
        inp.lattice,
        inp.terrain,
        domain,
        inp.terrain.cell_size(),
        inp.settings.ceiling - inp.settings.clearance,
        safe_tour::MAX_CELLS,
    )
    .with_reach(inp.settings.radius);
    points
        .iter()
        .any(|&p| map.attach(p).is_none_or(|k| !map.in_main(k)))
}

fn plan_one(inp: &SortieInputs, g: &[usize], seed: u64, est: f64) -> Result<Sortie, AppError> {
    let points = sortie_points(inp, g);
    let problem = Problem {
        terrain: inp.terrain,
        checkpoints: points.clone(),
        settings: inp.settings.clone(),
    };
    let names = || {
        g.iter()
            .map(|&c| inp.label(c))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let t_plan = std::time::Instant::now();
    let run = |p: &Problem| {
        plan::Prepared::new_on(inp.lattice, p).and_then(|p| p.run(inp.method, seed, &mut |_| {}))
    };
    // The sortie's own box (its points and a margin) can cut home or a checkpoint off from
    // the others where the whole set's tour goes round outside it: planned over the whole
    // set's area, which the split's safe distances crossed.
    let wide = || {
        let mut all = inp.checkpoints.to_vec();
        all.push(inp.home);
        let mut settings = inp.settings.clone();
        settings.domain = Some(plan::ga::domain(inp.terrain, &all, inp.settings));
        Problem {
            terrain: inp.terrain,
            checkpoints: points.clone(),
            settings,
        }
    };
    let own_box = inp.settings.domain.is_none();
    let result = if own_box && cut_off_in_own_box(inp, &points) {
        // Cut off on the ordering's safe-cell map only (the reach check's finer grid joins
        // them): the ordering would guess those legs, and the GA start from a path through
        // the high ground (issue #16: on Kauai's land a sortie's checkpoint on the coast
        // below cliffs its box cuts off came out 600 points unsafe, three times).
        run(&wide())
    } else {
        match run(&problem) {
            Err(plan::PlanError::Disconnected { .. }) if own_box => run(&wide()),
            r => r,
        }
    }
    .map_err(|e| {
        let exit = if e.is_infeasible() {
            Exit::Infeasible
        } else {
            Exit::BadInput
        };
        // The planner numbers the sortie's own points (its checkpoints, then home and helper
        // points): say which of the whole set's they are.
        let which = match &e {
            plan::PlanError::Disconnected { cut_off, .. } => {
                let w: Vec<String> = cut_off
                    .iter()
                    .map(|&i| match g.get(i) {
                        Some(&c) => format!("#{} is checkpoint {}", i + 1, inp.label(c)),
                        None if points.get(i) == Some(&inp.home) => format!("#{} is home", i + 1),
                        None => format!("#{} is a helper point", i + 1),
                    })
                    .collect();
                format!(
                    " (of this sortie's points, {}; cut off over the whole set's area too)",
                    w.join(", ")
                )
            }
            _ => String::new(),
        };
        AppError::new(
            exit,
            anyhow::Error::new(e).context(format!(
                "planning the sortie of checkpoints {}{which}",
                names()
            )),
        )
    })?;
    if !result.unvisited.is_empty() {
        let what: Vec<String> = result
            .unvisited
            .iter()
            .map(|&i| match g.get(i) {
                Some(&c) => format!("checkpoint {}", inp.label(c)),
                None if points.get(i) == Some(&inp.home) => "home".to_string(),
                None => "a helper point".to_string(),
            })
            .collect();
        return Err(AppError::new(
            Exit::Infeasible,
            anyhow!(
                "the sortie of checkpoints {} leaves {} farther than the camera radius from its \
                 path (try more --generations or another --seed); nothing was written",
                names(),
                what.join(", ")
            ),
        ));
    }
    if result.utility.f4 > 0 {
        return Err(AppError::new(
            Exit::Infeasible,
            anyhow!(
                "the sortie of checkpoints {} still comes closer than {} m to the terrain at {} \
                 of its points (try more --generations, a higher --ceiling, or another --seed); \
                 nothing was written",
                names(),
                inp.settings.clearance,
                result.utility.f4
            ),
        ));
    }
    let route = PlannedRoute {
        terrain: inp.terrain,
        frame: inp.frame,
        path: result.path.clone(),
        checkpoints: points.clone(),
        order: result.order.clone(),
        ceiling: inp.settings.ceiling,
        clearance: inp.settings.clearance,
        radius: inp.settings.radius,
    };
    let plan_s = t_plan.elapsed().as_secs_f64();
    let t_build = std::time::Instant::now();
    // Home and helper points are flown through, not photographed.
    let build = BuildOptions {
        photo_points: Some(g.len()),
        ..inp.build.clone()
    };
    let (built, report) = flight::build_and_check_at(&route, &build).map_err(|(e, _)| {
        AppError::new(
            e.exit,
            e.error
                .context(format!("building the sortie of checkpoints {}", names())),
        )
    })?;
    if !report.ok() {
        return Err(AppError::new(
            Exit::Infeasible,
            anyhow!(
                "the sortie of checkpoints {} failed its final check; nothing was written:\n{}",
                names(),
                crate::mission::check::render_text(&report, "mission")
            ),
        ));
    }
    let flight = endurance::estimate(&built.mission, inp.model);
    Ok(Sortie {
        checkpoints: g.to_vec(),
        points,
        result,
        built,
        report,
        flight,
        seed,
        estimated_s: est,
        plan_s,
        build_s: t_build.elapsed().as_secs_f64(),
        attempts: 1,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Checkpoints on a line east of home, 1 km apart: run times by hand.
    fn line(n: usize) -> Costs {
        Costs {
            order: (0..n).collect(),
            leg: (0..n)
                .map(|k| {
                    if k + 1 < n {
                        1000.0
                    } else {
                        1000.0 * (n - 1) as f64
                    }
                })
                .collect(),
            home: (0..n).map(|k| 1000.0 * (k + 1) as f64).collect(),
            speed: 10.0,
            overhead_s: 20.0,
            hold_s: 0.0,
            pair: Vec::new(),
            timings: CostTimings::default(),
            refiner: None,
            landmarks: Default::default(),
        }
    }

    #[test]
    fn estimate_run_by_hand() {
        let c = line(4);
        // home -> 1 km -> 2 km -> 3 km -> home: 1 + 1 + 1 + 3 = 6 km at 10 m/s + 20 s.
        let (t, d) = estimate_run(&c, &[0, 1, 2], &c.leg[..2], 1.0);
        approx::assert_abs_diff_eq!(d, 6000.0, epsilon = 1e-9);
        approx::assert_abs_diff_eq!(t, 620.0, epsilon = 1e-9);
        // Reference: the tour 1+1+1+3 = 6 km, detour through home: cheapest at the 3 km leg
        // from the last back to the first (4 + 1 - 3 = 2 km): 8 km, 820 s.
        let (t, d) = c.reference();
        approx::assert_abs_diff_eq!(d, 8000.0, epsilon = 1e-9);
        approx::assert_abs_diff_eq!(t, 820.0, epsilon = 1e-9);
    }

    #[test]
    fn split_is_minimal_and_exact_balances() {
        let c = line(4);
        // Usable 620 s: a run to 3 km (620 s) fits, a run to 4 km (820 s) does not; the 4 km
        // checkpoint alone is 8 km = 820 s: infeasible.
        let lim = |s: f64| Limits {
            endurance_s: Some(s / 0.8),
            max_distance_m: None,
            reserve_pct: 20.0,
        };
        assert!(split_min(&c, &c.order, &c.leg, true, &lim(620.0), 1.0).is_none());
        // 820 s: everything in one run (home, 1, 2, 3, 4 km, home = 8 km).
        let s = split_min(&c, &c.order, &c.leg, true, &lim(820.0), 1.0).unwrap();
        assert_eq!(s.groups.len(), 1);
        // 819 s: the 4 km point alone (8 km, 820 s) does not fit.
        let s = split_min(&c, &c.order, &c.leg, true, &lim(820.0 - 1.0), 1.0);
        assert!(s.is_none(), "{s:?}");
        // Four checkpoints 1 km from home and 2 km apart: a run of k is 2 + 2(k - 1) km, so
        // three fit in 6 km (620 s) and four do not: two sorties.
        let c5 = Costs {
            home: vec![1000.0; 4],
            leg: vec![2000.0; 4],
            ..line(4)
        };
        let s = split_min(&c5, &c5.order, &c5.leg, true, &lim(620.0), 1.0).unwrap();
        assert_eq!(s.groups.len(), 2, "{s:?}");
        let mut all: Vec<usize> = s.groups.concat();
        all.sort();
        assert_eq!(all, [0, 1, 2, 3]);
        for t in &s.estimate_s {
            assert!(*t <= 620.0 + 1e-9, "{s:?}");
        }
        let e = split_exact(&c5, &c5.order, &c5.leg, true, 3, 1.0).unwrap();
        assert_eq!(e.groups.len(), 3);
        assert_eq!(e.groups.concat().len(), 4);
    }

    /// Brute force: the shortest closed tour through all points (point 0 first).
    fn optimal_tour(p: &[[f64; 2]]) -> f64 {
        fn go(
            p: &[[f64; 2]],
            used: &mut [bool],
            last: usize,
            left: usize,
            acc: f64,
            best: &mut f64,
        ) {
            if acc >= *best {
                return;
            }
            if left == 0 {
                *best = best.min(acc + dist(p[last], p[0]));
                return;
            }
            for i in 1..p.len() {
                if !used[i] {
                    used[i] = true;
                    go(p, used, i, left - 1, acc + dist(p[last], p[i]), best);
                    used[i] = false;
                }
            }
        }
        let mut used = vec![false; p.len()];
        let mut best = f64::INFINITY;
        go(p, &mut used, 0, p.len() - 1, 0.0, &mut best);
        best
    }

    #[test]
    fn held_karp_is_a_lower_bound_and_tight_on_a_square() {
        // A square: the 1-tree with no penalties is already the tour (4 km).
        let sq = [[0.0, 0.0], [1000.0, 0.0], [1000.0, 1000.0], [0.0, 1000.0]];
        approx::assert_abs_diff_eq!(held_karp(&sq), 4000.0, epsilon = 1e-6);
        // Random sets of 8 points: never above the optimum, and close to it.
        let mut x = 12345u64;
        let mut r = || crate::plan::geodesic::tests::lcg(&mut x) * 10_000.0;
        for _ in 0..20 {
            let p: Vec<[f64; 2]> = (0..8).map(|_| [r(), r()]).collect();
            let (hk, opt) = (held_karp(&p), optimal_tour(&p));
            assert!(hk <= opt + 1e-6, "HK {hk} above the optimum {opt}");
            assert!(hk >= 0.85 * opt, "HK {hk} far below the optimum {opt}");
        }
    }

    #[test]
    fn held_karp_with_home_copies_counts_the_out_and_backs() {
        // Home and four checkpoints 10 km N, E, S, W: one tour is 62.4 km; the best two
        // sorties (N-E and S-W) are 2 x 34.1 = 68.3 km; four sorties are 80 km.
        let p = [
            [0.0, 0.0],
            [0.0, 10_000.0],
            [10_000.0, 0.0],
            [0.0, -10_000.0],
            [-10_000.0, 0.0],
        ];
        let (one, two, four) = (
            held_karp(&p),
            held_karp_homes(&p, 2),
            held_karp_homes(&p, 4),
        );
        assert!((0.95 * 62_427.0..=62_427.0).contains(&one), "{one}");
        assert!(two <= 68_285.0 && two > one, "{two} vs {one}");
        assert!(
            (0.99 * 80_000.0..=80_000.0 + 1e-6).contains(&four),
            "{four}"
        );
    }

    /// Four checkpoints 10 km north, east, south and west of home (at the origin), their
    /// costs at 10 m/s with 100 s of climb and descent and no hold.
    fn compass() -> ([[f64; 2]; 4], Costs) {
        let cps = [
            [0.0, 10_000.0],
            [10_000.0, 0.0],
            [0.0, -10_000.0],
            [-10_000.0, 0.0],
        ];
        let c = Costs {
            order: vec![0, 1, 2, 3],
            leg: vec![14_142.0; 4],
            home: vec![10_000.0; 4],
            speed: 10.0,
            overhead_s: 100.0,
            hold_s: 0.0,
            pair: Vec::new(),
            timings: CostTimings::default(),
            refiner: None,
            landmarks: Default::default(),
        };
        (cps, c)
    }

    #[test]
    fn terrain_distances_raise_the_bound_and_never_lower_it() {
        let lim = Limits {
            endurance_s: Some(4000.0 / 0.8),
            max_distance_m: None,
            reserve_pct: 20.0,
        };
        // As in the test below: N, E, S, W at 10 km, 4000 s usable: straight, neighbours
        // share (3514 s), so the bound is 2.
        let (cps, c) = compass();
        let straight = lower_bound(&cps, [0.0, 0.0], 0.0, &c, &lim);
        assert_eq!(straight.count, 2);
        assert!(straight.terrain.is_none());
        // A ridge between neighbours: the terrain forces 20 km between any two of them, so no
        // two share (10 + 20 + 10 km = 4100 s > 4000): 4 sorties.
        let n = cps.len();
        let mut pair = vec![20_000.0; n * n];
        for a in 0..n {
            pair[a * n + a] = 0.0;
        }
        let t = TerrainDistances {
            home: vec![10_000.0; n],
            pair,
            all_pairs: true,
            sources: n,
            blocks: 1,
            free_blocks: 1,
            block_m: 1.0,
            reach: 16,
            build_s: 0.0,
            search_s: 0.0,
        };
        let b = lower_bound_with(&cps, [0.0, 0.0], 0.0, &c, &lim, Some(&t));
        assert_eq!(b.count_straight, 2, "{b:?}");
        assert_eq!(b.by_far_points_terrain, Some(4), "{b:?}");
        assert_eq!(b.count, 4, "{b:?}");
        let tb = b.terrain.as_ref().unwrap();
        assert!(tb.tour_lower_m.unwrap() > straight.tour_lower_disk_m);
        // Terrain values below the straight lines change nothing (the larger one is used).
        let low = TerrainDistances {
            home: vec![1.0; n],
            pair: vec![1.0; n * n],
            ..t
        };
        let b = lower_bound_with(&cps, [0.0, 0.0], 0.0, &c, &lim, Some(&low));
        assert_eq!(b.count, 2, "{b:?}");
        approx::assert_abs_diff_eq!(
            b.terrain.unwrap().tour_lower_m.unwrap(),
            straight.tour_lower_disk_m,
            epsilon = 1e-6
        );
    }

    #[test]
    fn lower_bound_by_length_and_by_far_points() {
        let lim = |u: f64| Limits {
            endurance_s: Some(u / 0.8),
            max_distance_m: None,
            reserve_pct: 20.0,
        };
        // Four checkpoints 10 km north, east, south and west of home, Rc 0, 10 m/s, 100 s of
        // climb and descent: any sortie through two of them is at least 10 + 14.1 + 10 km =
        // 3514 s; one alone is 2100 s. With 3000 s usable no two can share: 4 sorties.
        let (cps, c) = compass();
        let b = lower_bound(&cps, [0.0, 0.0], 0.0, &c, &lim(3000.0));
        assert_eq!(b.by_far_points, 4, "{b:?}");
        assert_eq!(b.count, 4);
        // The optimal tour through home and the four is 10 + 3 x 14.14 + 10 km = 62.4 km; HK
        // is at most that. With 4000 s usable two neighbours share (home-N-E-home is 34.1 km,
        // 3514 s) but two opposite ones do not (40 km, 4100 s): the greedy clique is {N, S};
        // by length (62.4 km / 10 m/s) / (4000 - 100) = 1.6 -> 2.
        let b = lower_bound(&cps, [0.0, 0.0], 0.0, &c, &lim(4000.0));
        assert!(b.tour_lower_m <= 62_427.0, "{b:?}");
        assert!(b.tour_lower_m >= 0.9 * 62_427.0, "{b:?}");
        assert_eq!(b.far_points, [0, 2], "{b:?}");
        assert_eq!(b.by_length, 2, "{b:?}");
        assert_eq!(b.count, 2);
        // The camera radius loosens both: Rc 5 km takes 2 n Rc = 40 km off the tour.
        let b = lower_bound(&cps, [0.0, 0.0], 5000.0, &c, &lim(3000.0));
        approx::assert_abs_diff_eq!(b.radius_slack_m, 40_000.0, epsilon = 1e-9);
        assert!(b.by_far_points < 4, "{b:?}");
    }

    #[test]
    fn disk_metric_bound_is_below_the_disk_optimum_and_above_the_old_slack() {
        // The optimum on d' (brute force) bounds every walk passing within Rc of each point;
        // HK' must stay below it and at or above HK - 2 n Rc.
        let mut x = 777u64;
        let mut r = || crate::plan::geodesic::tests::lcg(&mut x) * 3000.0;
        for rc in [0.0, 150.0, 400.0] {
            for _ in 0..10 {
                let p: Vec<[f64; 2]> = (0..8).map(|_| [r(), r()]).collect();
                let dd = |a: usize, b: usize| {
                    let s = if a == 0 || b == 0 { rc } else { 2.0 * rc };
                    (dist(p[a], p[b]) - s).max(0.0)
                };
                // Brute force over permutations of 1..8 on d'.
                let mut idx: Vec<usize> = (1..p.len()).collect();
                let mut best = f64::INFINITY;
                permute(&mut idx, 0, &mut |o| {
                    let mut l = dd(0, o[0]) + dd(o[o.len() - 1], 0);
                    for w in o.windows(2) {
                        l += dd(w[0], w[1]);
                    }
                    best = best.min(l);
                });
                let hk = held_karp_homes_r(&p, 1, rc);
                assert!(
                    hk <= best + 1e-6,
                    "rc {rc}: HK' {hk} above the d' optimum {best}"
                );
                let old = held_karp(&p) - 2.0 * rc * (p.len() - 1) as f64;
                assert!(hk >= 0.97 * old - 1e-6, "rc {rc}: HK' {hk} far below {old}");
            }
        }
        // Every checkpoint within Rc of home: nothing need be flown.
        let near = [[0.0, 0.0], [50.0, 0.0], [0.0, 60.0], [-40.0, -40.0]];
        approx::assert_abs_diff_eq!(held_karp_homes_r(&near, 1, 100.0), 0.0, epsilon = 1e-9);
    }

    /// The least count of sorties of the mission model (straight lines; at `rc` 0 exact)
    /// by brute force over every partition of the checkpoints into sorties, each flown in its
    /// best order: `None` when one checkpoint alone does not fit.
    fn optimum_count(cps: &[[f64; 2]], rc: f64, c: &Costs, lim: &Limits) -> Option<usize> {
        optimum_count_of(cps, rc, c, lim, false)
    }

    /// [`optimum_count`] with sets admitted only when every subset is (`closed`): the exact
    /// optimum of the set-partition bound's relaxation (the same as [`optimum_count`] at `rc`
    /// 0, where the least walk grows with the set).
    fn optimum_count_of(
        cps: &[[f64; 2]],
        rc: f64,
        c: &Costs,
        lim: &Limits,
        closed: bool,
    ) -> Option<usize> {
        let n = cps.len();
        let d_h = |a: usize| (dist([0.0, 0.0], cps[a]) - rc).max(0.0);
        let d_d = |a: usize, b: usize| (dist(cps[a], cps[b]) - 2.0 * rc).max(0.0);
        let fits_set = |set: &[usize]| -> bool {
            let mut v = set.to_vec();
            let mut best = f64::INFINITY;
            permute(&mut v, 0, &mut |o| {
                let mut l = d_h(o[0]) + d_h(o[o.len() - 1]);
                for w in o.windows(2) {
                    l += d_d(w[0], w[1]);
                }
                best = best.min(l);
            });
            fits(lim, c.estimate(best, set.len(), 1.0))
        };
        // Every subset's feasibility, then the least cover by a DP over subsets.
        let full = (1usize << n) - 1;
        let mut ok: Vec<bool> = (0..=full)
            .map(|m| {
                let set: Vec<usize> = (0..n).filter(|&i| m >> i & 1 == 1).collect();
                !set.is_empty() && fits_set(&set)
            })
            .collect();
        if closed {
            // In increasing order of masks every subset comes first.
            for m in 1..=full {
                if ok[m] && m.count_ones() > 1 {
                    ok[m] = (0..n)
                        .filter(|&i| m >> i & 1 == 1)
                        .all(|i| ok[m ^ (1 << i)]);
                }
            }
        }
        let mut f = vec![usize::MAX; full + 1];
        f[0] = 0;
        for m in 1..=full {
            let low = m & m.wrapping_neg();
            let mut sub = m;
            while sub > 0 {
                if sub & low != 0 && ok[sub] && f[m ^ sub] != usize::MAX {
                    f[m] = f[m].min(f[m ^ sub] + 1);
                }
                sub = (sub - 1) & m;
            }
        }
        (f[full] != usize::MAX).then_some(f[full])
    }

    #[test]
    fn lower_bound_never_exceeds_the_brute_force_optimum() {
        // Tiny instances of the bound's own model: home at the origin, 7 checkpoints, random
        // overhead, hold and limits. The bound (length, exact clique, clique packing) must never
        // exceed the exhaustive optimum; count how often the packing raises the clique.
        let mut x = 99u64;
        let mut r = || crate::plan::geodesic::tests::lcg(&mut x);
        let (mut cases, mut raised, mut tight) = (0, 0, 0);
        for _ in 0..400 {
            let (cps, c, lim) = random_instance(&mut r, 7);
            // Rc = 0: the model is then the plane with straight legs, where the least walk
            // through a set is exact and grows with the set, so the brute force below is the
            // optimum. (With Rc > 0 the disk metric's walk is only a lower bound on a real
            // walk, and a brute force over it is no optimum: the radius case is tested on
            // Held-Karp above, and the clique arguments are the same at any Rc.)
            let rc = 0.0;
            let Some(opt) = optimum_count(&cps, rc, &c, &lim) else {
                continue;
            };
            let b = lower_bound(&cps, [0.0, 0.0], rc, &c, &lim);
            assert!(
                b.count <= opt,
                "bound {} above the optimum {opt}: {b:?}",
                b.count
            );
            assert!(b.by_clique_packing <= opt && b.by_clique_packing >= b.by_far_points);
            cases += 1;
            raised += usize::from(b.by_clique_packing > b.by_far_points);
            tight += usize::from(b.count == opt);
        }
        assert!(cases >= 50, "{cases} feasible instances");
        // The packing must matter on some instances (else this test could not fail for it).
        assert!(
            raised >= 3,
            "packing raised the clique on {raised} of {cases}"
        );
        assert!(tight >= cases / 3, "tight on {tight} of {cases}");
    }

    /// A random instance of the bound's model for the bound tests: `n` checkpoints in a 20 km
    /// square around home, a random overhead, hold and usable endurance (drawn in that order).
    fn random_instance(r: &mut dyn FnMut() -> f64, n: usize) -> (Vec<[f64; 2]>, Costs, Limits) {
        let cps: Vec<[f64; 2]> = (0..n)
            .map(|_| [(r() - 0.5) * 20_000.0, (r() - 0.5) * 20_000.0])
            .collect();
        let c = Costs {
            order: (0..n).collect(),
            leg: (0..n).map(|k| dist(cps[k], cps[(k + 1) % n])).collect(),
            home: cps.iter().map(|&p| dist([0.0, 0.0], p)).collect(),
            speed: 10.0,
            overhead_s: 100.0 * r(),
            hold_s: 60.0 * r(),
            pair: Vec::new(),
            timings: CostTimings::default(),
            refiner: None,
            landmarks: Default::default(),
        };
        let u = 1_500.0 + 4_000.0 * r();
        let lim = Limits {
            endurance_s: Some(u / 0.8),
            max_distance_m: None,
            reserve_pct: 20.0,
        };
        (cps, c, lim)
    }

    /// The partition bound straight from [`partition_bound`](super::super::sortie_partition)
    /// on the camera-disk metric of an instance, from `start`, with the given caps.
    fn partition_of(
        cps: &[[f64; 2]],
        rc: f64,
        c: &Costs,
        lim: &Limits,
        start: usize,
        caps: (usize, usize),
    ) -> PartitionBound {
        let n = cps.len();
        let dh: Vec<f64> = cps
            .iter()
            .map(|&p| (dist([0.0, 0.0], p) - rc).max(0.0))
            .collect();
        let dd: Vec<f64> = (0..n * n)
            .map(|k| (dist(cps[k / n], cps[k % n]) - 2.0 * rc).max(0.0))
            .collect();
        let fits = |len: f64, size: usize| fits(lim, c.estimate(len, size, 1.0));
        partition_bound(n, &dh, &dd, &fits, start, caps.0, caps.1, "straight")
    }

    #[test]
    fn partition_bound_is_the_exact_optimum_of_its_relaxation() {
        // Tiny instances (7 checkpoints, Rc 0 or up to 1.5 km): the set-partition bound equals
        // the brute-force optimum of its relaxation (every subset admissible), is never above
        // the brute-force optimum of the real split (Rc 0, where the model is exact), is at
        // least the length, clique and packing parts on the same metric, strictly above them
        // on some instances; the same from start 1 as from the other parts; deterministic;
        // capped runs never give more.
        let mut x = 4242u64;
        let mut r = || crate::plan::geodesic::tests::lcg(&mut x);
        let (mut cases, mut above, mut capped_runs) = (0, 0, 0);
        for i in 0..300 {
            let n = 7;
            let rc = if i % 2 == 0 { 0.0 } else { 1_500.0 * r() };
            let (cps, c, lim) = random_instance(&mut r, n);
            let Some(relaxed) = optimum_count_of(&cps, rc, &c, &lim, true) else {
                continue;
            };
            let b = lower_bound(&cps, [0.0, 0.0], rc, &c, &lim);
            let p = b
                .partition
                .clone()
                .expect("limits given: partition computed");
            assert!(p.proven && p.capped.is_none(), "{p:?}");
            assert_eq!(p.count, relaxed, "rc {rc}: {p:?} vs brute force {relaxed}");
            assert_eq!(b.by_partition, relaxed);
            // Every other part relaxes the same relaxation further: the bound is its optimum.
            assert_eq!(b.count, relaxed, "{b:?}");
            if rc == 0.0 {
                let real = optimum_count(&cps, rc, &c, &lim).expect("feasible");
                assert_eq!(relaxed, real, "rc 0: the relaxation is the model");
                assert!(
                    b.count <= real,
                    "bound {} above the optimum {real}",
                    b.count
                );
            }
            // From start 1 (its own pruning only): the same optimum, at least every other part.
            let own = partition_of(&cps, rc, &c, &lim, 1, (PARTITION_SETS, PARTITION_NODES));
            assert!(own.proven);
            assert_eq!(own.count, relaxed);
            let others = b.by_length.max(b.by_far_points).max(b.by_clique_packing);
            assert!(own.count >= others, "{own:?} below the parts {b:?}");
            above += usize::from(own.count > others);
            // Deterministic.
            let again = partition_of(&cps, rc, &c, &lim, 1, (PARTITION_SETS, PARTITION_NODES));
            assert_eq!(
                (
                    again.count,
                    again.admissible_sets,
                    again.maximal_sets,
                    again.nodes
                ),
                (own.count, own.admissible_sets, own.maximal_sets, own.nodes)
            );
            // Caps: too few sets, or too few nodes, never a larger bound.
            for caps in [
                (own.admissible_sets / 2, PARTITION_NODES),
                (PARTITION_SETS, 1),
            ] {
                let cut = partition_of(&cps, rc, &c, &lim, 1, caps);
                assert!(cut.count <= relaxed, "capped {cut:?} above {relaxed}");
                if cut.capped.is_some() {
                    assert!(!cut.proven);
                    capped_runs += 1;
                }
            }
            cases += 1;
        }
        assert!(cases >= 100, "{cases} feasible instances");
        assert!(
            above >= 5,
            "partition above the other parts on {above} of {cases}"
        );
        assert!(capped_runs >= cases, "caps hit on {capped_runs} runs");
    }

    #[test]
    fn calibrated_estimate_by_hand() {
        // A planned sortie flew 12 km (its order's reference length 10 km: q = 1.2) in 1,400 s
        // at 10 m/s with 2 checkpoints held 30 s each. One more checkpoint adding 1 km of
        // reference length: 1,400 + 1.2 x 1000 / 10 + 30 = 1,550 s over 13.2 km.
        let c = Costs {
            hold_s: 30.0,
            ..line(3)
        };
        let k = Known {
            route: vec![0, 1],
            len: 10_000.0,
            q: 1.2,
            t: 1_400.0,
            d: 12_000.0,
        };
        let (t, d) = k.predict(&c, 11_000.0, 3);
        approx::assert_abs_diff_eq!(t, 1_550.0, epsilon = 1e-9);
        approx::assert_abs_diff_eq!(d, 13_200.0, epsilon = 1e-9);
        // The margin: 1,550 s fits 1,558 s usable (0.5% margin: 1,550.2) and not 1,555 s.
        let lim = |u: f64| Limits {
            endurance_s: Some(u / 0.8),
            max_distance_m: None,
            reserve_pct: 20.0,
        };
        assert!(fits_learned(&lim(1_558.0), (t, d)));
        assert!(!fits_learned(&lim(1_555.0), (t, d)));
    }

    #[test]
    fn max_clique_matches_brute_force_and_extends_the_greedy_start() {
        let mut x = 4242u64;
        let mut r = || crate::plan::geodesic::tests::lcg(&mut x);
        for case in 0..60 {
            let n = 4 + case % 11;
            let density = 0.2 + 0.7 * r();
            let mut e = vec![vec![false; n]; n];
            for (a, b) in (0..n).flat_map(|a| (a + 1..n).map(move |b| (a, b))) {
                let on = r() < density;
                e[a][b] = on;
                e[b][a] = on;
            }
            let adj = Bits::graph(n, |a, b| e[a][b]);
            // Brute force over every subset.
            let mut best = 0;
            for mask in 0u32..(1 << n) {
                let v: Vec<usize> = (0..n).filter(|&i| mask >> i & 1 == 1).collect();
                if v.len() > best && v.iter().all(|&a| v.iter().all(|&b| a == b || e[a][b])) {
                    best = v.len();
                }
            }
            let (c, proven) = max_clique(&adj, n, vec![0], CLIQUE_NODES);
            assert!(proven);
            assert_eq!(c.len(), best, "case {case}");
            assert!(c.iter().all(|&a| c.iter().all(|&b| a == b || e[a][b])));
            // With a node limit of 1 the start (or better) comes back, unproven.
            let (c1, p1) = max_clique(&adj, n, vec![0], 1);
            assert!(!c1.is_empty() && (!p1 || c1.len() == best));
        }
    }

    fn permute(v: &mut Vec<usize>, k: usize, f: &mut dyn FnMut(&[usize])) {
        if k == v.len() {
            f(v);
            return;
        }
        for i in k..v.len() {
            v.swap(k, i);
            permute(v, k + 1, f);
            v.swap(k, i);
        }
    }

    #[test]
    fn improve_split_regroups_a_tour_that_alternates_between_two_clusters() {
        // Home at the origin, three checkpoints 10 km east and three 10 km west (100 m apart),
        // and a reference tour that alternates east, west, east, ...: every consecutive run
        // with both sides is over 40 km, so the tour's split flies each alone (6 sorties);
        // two sorties (one per side, ~20.4 km each) fit 25 km.
        let pts: Vec<[f64; 2]> = (0..6)
            .map(|k| {
                let side = if k % 2 == 0 { 10_000.0 } else { -10_000.0 };
                [side, 100.0 * (k / 2) as f64]
            })
            .collect();
        let n = pts.len();
        let order: Vec<usize> = (0..n).collect();
        let leg = (0..n).map(|k| dist(pts[k], pts[(k + 1) % n])).collect();
        let c = Costs {
            order: order.clone(),
            leg,
            home: pts.iter().map(|&p| dist([0.0, 0.0], p)).collect(),
            speed: 10.0,
            overhead_s: 0.0,
            hold_s: 0.0,
            pair: pts
                .iter()
                .flat_map(|&a| pts.iter().map(move |&b| dist(a, b)))
                .collect(),
            timings: CostTimings::default(),
            refiner: None,
            landmarks: Default::default(),
        };
        let lim = Limits {
            endurance_s: None,
            max_distance_m: Some(25_000.0 / 0.8),
            reserve_pct: 20.0,
        };
        let first = split_min(&c, &order, &c.leg, true, &lim, 1.0).unwrap();
        assert_eq!(first.groups.len(), 6, "{first:?}");
        let better = improve_split(&c, &pts, first.clone(), &lim, 1.0);
        assert_eq!(better.groups.len(), 2, "{better:?}");
        let mut all: Vec<usize> = better.groups.concat();
        all.sort();
        assert_eq!(all, (0..n).collect::<Vec<_>>());
        for g in &better.groups {
            let east = pts[g[0]][0] > 0.0;
            assert!(g.iter().all(|&i| (pts[i][0] > 0.0) == east), "{better:?}");
        }
        for t in &better.estimate_s {
            assert!(*t <= 2_500.0 + 1e-6, "{better:?}");
        }
        // Deterministic, and never worse than its input.
        let again = improve_split(&c, &pts, first.clone(), &lim, 1.0);
        assert_eq!(again.groups, better.groups);
        let total = |s: &Split| s.estimate_s.iter().sum::<f64>();
        assert!(total(&better) < total(&first));
    }

    /// 300 random checkpoints on a plane, the tour order by nearest neighbour (a weak
    /// reference tour, like the straight-line fallback's): the ruin and recreate never ends
    /// with more sorties or more time than the local search it starts from, keeps every
    /// checkpoint once and every sortie within the limits, repeats with its seed, and over
    /// six instances removes sorties the local search cannot.
    #[test]
    fn search_split_packs_tighter_than_the_local_search_and_keeps_every_checkpoint_once() {
        let mut fewer = 0;
        for inst in 0..6u64 {
            let mut state =
                0x9E37_79B9_7F4A_7C15u64 ^ (inst + 1).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            let mut r = move || {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 11) as f64 / (1u64 << 53) as f64
            };
            let n = 300;
            let (cps, mut c, lim) = random_instance(&mut r, n);
            // Nearest-neighbour tour from checkpoint 0.
            let mut order = vec![0usize];
            let mut left: Vec<usize> = (1..n).collect();
            while !left.is_empty() {
                let last = cps[*order.last().unwrap()];
                let (k, _) = left
                    .iter()
                    .enumerate()
                    .min_by(|a, b| dist(last, cps[*a.1]).total_cmp(&dist(last, cps[*b.1])))
                    .unwrap();
                order.push(left.swap_remove(k));
            }
            c.leg = (0..n)
                .map(|k| dist(cps[order[k]], cps[order[(k + 1) % n]]))
                .collect();
            c.order = order.clone();
            c.pair = cps
                .iter()
                .flat_map(|&a| cps.iter().map(move |&b| dist(a, b)))
                .collect();
            let Some(first) = split_min(&c, &order, &c.leg, true, &lim, 1.0) else {
                continue;
            };
            let local = improve_split(&c, &cps, first, &lim, 1.0);
            let (found, rep) = search_split(&c, &cps, &local, &lim, 1.0, 4_000, 7 + inst);
            let found = found.expect("the local search's split fits, so the result does");
            assert!(found.groups.len() <= local.groups.len(), "{rep:?}");
            let total = |s: &Split| s.estimate_s.iter().sum::<f64>();
            if found.groups.len() == local.groups.len() {
                assert!(total(&found) <= total(&local) + 1e-6, "{rep:?}");
            } else {
                fewer += local.groups.len() - found.groups.len();
            }
            let mut all: Vec<usize> = found.groups.concat();
            all.sort();
            assert_eq!(all, (0..n).collect::<Vec<_>>());
            let m = Metric::new(&c, &cps);
            for (g, t) in found.groups.iter().zip(&found.estimate_s) {
                let e = c.estimate(m.route_len(g), g.len(), 1.0);
                assert!(fits(&lim, e), "{g:?}");
                assert!((e.0 - t).abs() < 1e-6);
            }
            let (again, _) = search_split(&c, &cps, &local, &lim, 1.0, 4_000, 7 + inst);
            assert_eq!(again.expect("same").groups, found.groups);
        }
        // Measured: one sortie fewer on instances 0 and 1 (7 -> 6, 10 -> 9), the same count and
        // 2.2-7.3% less time on the others (14, 27 and 30 sorties; instance 3 has a checkpoint
        // out of reach).
        assert!(
            fewer >= 2,
            "the search removed only {fewer} sorties over six instances"
        );
    }

    /// A 1000 m square plain with a wall 100 m high along x in [480, 520] from y = 0 to 300.
    struct Wall;

    impl Terrain for Wall {
        fn bounds(&self) -> crate::terrain::Rect {
            crate::terrain::Rect {
                x_min: 0.0,
                y_min: 0.0,
                x_max: 1000.0,
                y_max: 1000.0,
            }
        }
        fn height(&self, x: f64, y: f64) -> Option<f64> {
            if !self.bounds().contains(x, y) {
                return None;
            }
            Some(if (480.0..=520.0).contains(&x) && y <= 300.0 {
                100.0
            } else {
                0.0
            })
        }
        fn cell_size(&self) -> f64 {
            5.0
        }
        fn height_range(&self) -> (f64, f64) {
            (0.0, 100.0)
        }
    }

    /// 60 checkpoints each side of [`Wall`], in its southern part (west even, east odd), and
    /// their safe costs from home at (300, 20) on the west side.
    fn wall_costs() -> (Vec<[f64; 2]>, Costs) {
        let mut cps = Vec::new();
        for k in 0..120 {
            let x = if k % 2 == 0 {
                400.0 - (k % 6) as f64 * 20.0
            } else {
                600.0 + (k % 6) as f64 * 20.0
            };
            cps.push([x, 50.0 + 5.0 * (k / 2) as f64]);
        }
        let settings = Settings::table2()
            .with_ceiling(50.0)
            .with_clearance(10.0)
            .with_radius(5.0);
        let c = safe_costs(
            &Wall,
            &cps,
            [300.0, 20.0],
            &settings,
            &Model::default(),
            0.0,
            10.0,
            0.0,
            1,
        )
        .expect("safe costs");
        (cps, c)
    }

    /// Above 100 checkpoints the safe matrix holds only each checkpoint's nearest others, so a
    /// pair across the wall is unknown and the metric takes 1.5 x its straight line; the
    /// refinement computes it round the wall's north end (and leaves known legs alone).
    #[test]
    fn refine_routes_computes_a_leg_round_a_wall() {
        let (cps, mut c) = wall_costs();
        assert!(c.refiner.is_some());
        let n = cps.len();
        // A west and an east checkpoint whose pair the matrix does not hold and that are not
        // tour neighbours: the metric has 1.5 x their straight line.
        let adjacent = |a: usize, b: usize| {
            let k = c.order.iter().position(|&v| v == a).unwrap();
            c.order[(k + 1) % n] == b || c.order[(k + n - 1) % n] == b
        };
        let (a, b) = (0..n)
            .step_by(2)
            .flat_map(|a| (1..n).step_by(2).map(move |b| (a, b)))
            .find(|&(a, b)| !c.pair[a * n + b].is_finite() && !adjacent(a, b))
            .expect("an unknown pair across the wall");
        let straight = dist(cps[a], cps[b]);
        assert!(straight < 400.0);
        let m = Metric::new(&c, &cps);
        let guess = (UNKNOWN_FACTOR * straight).max(c.landmarks.bound(a, b));
        assert!((m.d(a, b) - guess).abs() < 1e-9);
        drop(m);
        let known: Vec<usize> = (0..n)
            .filter(|&j| j != a && c.pair[a * n + j].is_finite())
            .collect();
        assert!(!known.is_empty());
        let kept = c.pair[a * n + known[0]];
        let count = refine_routes(&mut c, &[vec![known[0], a, b]]);
        assert_eq!(count, 1, "only the unknown leg is computed");
        let d = c.pair[a * n + b];
        assert_eq!(d.to_bits(), c.pair[b * n + a].to_bits());
        // Round the north end: up to y = 300 and back down, at least.
        let (ya, yb) = (cps[a][1], cps[b][1]);
        assert!(d > (300.0 - ya) + (300.0 - yb), "{d} m");
        assert!(d > UNKNOWN_FACTOR * straight);
        assert_eq!(c.pair[a * n + known[0]].to_bits(), kept.to_bits());
        // Computed once.
        assert_eq!(refine_routes(&mut c, &[vec![a, b]]), 0);
    }

    /// The landmarks' bound on the wall's two sides: never above a pair's safe distance (the
    /// way round the wall's north end, computed by [`refine_routes`]), and above the
    /// straight-line guess for pairs in the wall's south, where the way round is long.
    #[test]
    fn landmarks_bound_a_pair_round_a_wall_from_below_and_above_the_guess() {
        let (cps, mut c) = wall_costs();
        assert_eq!(c.landmarks.rows.len(), LANDMARKS);
        let n = cps.len();
        // West checkpoints (even) and east ones (odd) in the wall's south, pairs not known.
        let pairs: Vec<(usize, usize)> = (0..n)
            .step_by(2)
            .flat_map(|a| (1..n).step_by(2).map(move |b| (a, b)))
            .filter(|&(a, b)| {
                cps[a][1] < 150.0 && cps[b][1] < 150.0 && !c.pair[a * n + b].is_finite()
            })
            .take(12)
            .collect();
        assert!(pairs.len() >= 6, "{} unknown pairs", pairs.len());
        let bounds: Vec<f64> = pairs
            .iter()
            .map(|&(a, b)| c.landmarks.bound(a, b))
            .collect();
        let routes: Vec<Vec<usize>> = pairs.iter().map(|&(a, b)| vec![a, b]).collect();
        assert!(refine_routes(&mut c, &routes) >= pairs.len());
        let mut above_guess = 0;
        for (&(a, b), &lb) in pairs.iter().zip(&bounds) {
            let d = c.pair[a * n + b];
            assert!(d.is_finite());
            assert!(lb <= d + 1e-6, "bound {lb} above the safe distance {d}");
            if lb > UNKNOWN_FACTOR * dist(cps[a], cps[b]) {
                above_guess += 1;
            }
        }
        assert!(
            above_guess * 2 >= pairs.len(),
            "{above_guess} of {}",
            pairs.len()
        );
        // Without landmarks (hand-built costs), no bound.
        assert!(Landmarks::default().bound(0, 1).abs() < 1e-12);
    }

    /// The sorties' caches are windows of the plan's lattice, not built again: a sortie's
    /// evaluator cache (a group of the checkpoints with home, as [`plan_one`] plans it, and
    /// the whole set's area of the wide re-plan) and its ordering's safe-cell map have the
    /// lattice's step (twice it for the map) and start on a lattice line, and hold the
    /// lattice's values.
    #[test]
    fn sortie_caches_are_windows_of_the_plan_lattice() {
        use crate::plan::cache::{CellMaxGrid, Heights};
        let settings = Settings::table2()
            .with_ceiling(50.0)
            .with_clearance(10.0)
            .with_radius(5.0);
        let cps: Vec<[f64; 2]> = (0..40)
            .map(|k| {
                [
                    150.0 + 17.0 * (k % 8) as f64 * 5.0,
                    200.0 + 90.0 * (k / 8) as f64,
                ]
            })
            .collect();
        let home = [300.0, 120.0];
        let lat = plan_lattice(&Wall, &cps, &[home], &settings).expect("a lattice");
        assert!((lat.step() - 2.5).abs() < 1e-12);
        let on_lines = |g: &CellMaxGrid, step: f64| {
            let (o, l) = (g.origin(), lat.origin());
            let f = |v: f64| ((v / lat.step()).round() - v / lat.step()).abs() < 1e-6;
            (g.step() - step).abs() < 1e-9 && f(o[0] - l[0]) && f(o[1] - l[1])
        };
        let mut wide = settings.clone();
        let mut all = cps.clone();
        all.push(home);
        wide.domain = Some(plan::ga::domain(&Wall, &all, &settings));
        let groups: [Vec<usize>; 3] = [
            (0..10).collect(),
            (0..40).step_by(3).collect(),
            (0..40).collect(),
        ];
        for (k, g) in groups.iter().enumerate() {
            let mut pts: Vec<[f64; 2]> = g.iter().map(|&c| cps[c]).collect();
            pts.push(home);
            for s in [&settings, &wide] {
                let eval = plan::ga::make_evaluator_on(Some(&lat), &Wall, &pts, s, true);
                let grid = match &eval.heights {
                    Heights::CellMax(g) | Heights::Screened(g, _) => g,
                    _ => panic!("group {k}: no cell-maximum cache"),
                };
                assert!(on_lines(grid, lat.step()), "group {k}: built, not cut");
                let own = plan::ga::make_evaluator(&Wall, &pts, s, true);
                let own = match &own.heights {
                    Heights::CellMax(g) | Heights::Screened(g, _) => g,
                    _ => panic!("group {k}"),
                };
                // The wall's cells are in both, at the same height.
                let top = |g: &CellMaxGrid| {
                    let (nx, ny) = g.dims();
                    (0..ny)
                        .flat_map(|j| (0..nx).map(move |i| (i, j)))
                        .filter_map(|(i, j)| g.value(i, j))
                        .fold(f64::NEG_INFINITY, f64::max)
                };
                assert_eq!(top(grid).to_bits(), top(own).to_bits(), "group {k}");
                let map = SafeMap::new_from(
                    eval.lattice,
                    &Wall,
                    eval.bounds,
                    Wall.cell_size(),
                    40.0,
                    safe_tour::MAX_CELLS,
                );
                assert!(map.step() > 0.0);
                let cut = CellMaxGrid::new_from(
                    Some(&lat),
                    &Wall,
                    eval.bounds,
                    Wall.cell_size(),
                    safe_tour::MAX_CELLS,
                );
                assert!(
                    on_lines(&cut, 2.0 * lat.step()),
                    "group {k}: the map was built"
                );
            }
        }
    }

    #[test]
    fn sub_seeds_differ_and_repeat() {
        assert_eq!(sub_seed(1, 0, 0), sub_seed(1, 0, 0));
        assert_ne!(sub_seed(1, 0, 0), sub_seed(1, 0, 1));
        assert_ne!(sub_seed(1, 0, 0), sub_seed(1, 1, 0));
        assert_ne!(sub_seed(1, 0, 0), sub_seed(2, 0, 0));
    }
}
