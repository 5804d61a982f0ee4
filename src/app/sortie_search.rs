//! Ruin and recreate of a split into sorties (issue #16), beyond the paper: the slack induction
//! by string removals of Christiaens & Vanden Berghe ("Slack induction by string removals for
//! vehicle routing problems", Transportation Science 54(2), 2020; SISR), on a fixed fleet, with
//! its fleet minimisation.
//!
//! A solution is a set of closed routes from home (node `n`) through checkpoints `0..n`, each
//! within the limits (`ok(length, count)`), and a list of *absent* checkpoints that no route
//! takes. One iteration removes a few strings of consecutive checkpoints from routes near a
//! random checkpoint (the *ruin*: strings cut from spatially close routes leave slack where
//! it can be used), then inserts every removed and absent checkpoint again, in a random order
//! of four (random, farthest from home first, nearest first, by count of absences), each where
//! it adds the least time and keeps its route within the limits, skipping a position now and
//! then (the *blinks*); a checkpoint that fits nowhere stays absent (the fleet is never grown).
//! The result is accepted by simulated annealing on the total time plus a penalty per absent
//! checkpoint (its own out-and-back sortie's time, times [`ABSENT_WEIGHT`]).
//!
//! Fleet minimisation (the first [`FLEET_SHARE`] of the iterations): whenever no checkpoint is
//! absent, the solution is recorded and the route of the least time is dissolved into the absent
//! list, so the search goes on with one route fewer. The rest of the iterations minimise the time
//! of the best complete solution found. Deterministic from the RNG; the returned solution has
//! every checkpoint in exactly one route and every route within the limits, and is never worse
//! than the start (fewer routes, then less total time).
//!
//! The search sees a route only through `d`, `time` and `ok`, so it knows nothing of terrain:
//! the sortie split gives it its reference metric, and the planner's own spread on a changed set
//! is the caller's concern (its calibration and its repairs after planning).

use rand::Rng;
use rand_pcg::Pcg64;

/// Average number of checkpoints a ruin removes (SISR's `c̄`).
pub const MEAN_REMOVED: f64 = 10.0;
/// Longest string removed (SISR's `L_max`).
pub const MAX_STRING: usize = 10;
/// Probability of skipping an insertion position (SISR's blink rate).
pub const BLINK: f64 = 0.01;
/// Share of the iterations spent on fleet minimisation.
pub const FLEET_SHARE: f64 = 0.6;
/// Weight of an absent checkpoint's own out-and-back sortie in the annealed cost.
pub const ABSENT_WEIGHT: f64 = 2.0;
/// Nearest other checkpoints next to which an insertion is tried first (all positions of all
/// routes when none of those fits).
pub const INSERT_NEIGHBOURS: usize = 24;

/// The problem as the search sees it.
pub struct Problem<'a> {
    /// Checkpoints `0..n`; node `n` is home.
    pub n: usize,
    /// Reference distance between two nodes.
    pub d: &'a (dyn Fn(usize, usize) -> f64 + Sync),
    /// A route's estimated time by its length and checkpoint count (0 for an empty route).
    pub time: &'a (dyn Fn(f64, usize) -> f64 + Sync),
    /// Whether a route of that length and count is within the limits.
    pub ok: &'a (dyn Fn(f64, usize) -> bool + Sync),
    /// Each checkpoint's nearest others by `d`, nearest first (the ruin's adjacency and the
    /// insertions' granular neighbourhood).
    pub neigh: &'a [Vec<usize>],
}

/// What the search did, for `plan.json`.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct SearchReport {
    /// Iterations run.
    pub iterations: usize,
    /// Routes and total estimated time (seconds) at the start.
    pub start_routes: usize,
    pub start_s: f64,
    /// Routes and total estimated time of the result.
    pub routes: usize,
    pub total_s: f64,
    /// Routes dissolved by the fleet minimisation and then fully absorbed.
    pub routes_removed: usize,
    /// Wall time, seconds.
    pub seconds: f64,
    /// Legs of the result whose safe distance was computed after the search (the caller's,
    /// see `sortie::search_exact`).
    pub refined: usize,
}

#[derive(Clone)]
struct State {
    routes: Vec<Vec<usize>>,
    lens: Vec<f64>,
    absent: Vec<usize>,
}

fn route_len(p: &Problem, r: &[usize]) -> f64 {
    if r.is_empty() {
        return 0.0;
    }
    let mut l = (p.d)(p.n, r[0]) + (p.d)(r[r.len() - 1], p.n);
    for w in r.windows(2) {
        l += (p.d)(w[0], w[1]);
    }
    l
}

impl State {
    fn new(p: &Problem, routes: Vec<Vec<usize>>) -> State {
        let lens = routes.iter().map(|r| route_len(p, r)).collect();
        State {
            routes,
            lens,
            absent: Vec::new(),
        }
    }
    fn time(&self, p: &Problem) -> f64 {
        self.routes
            .iter()
            .zip(&self.lens)
            .map(|(r, &l)| (p.time)(l, r.len()))
            .sum()
    }
    fn cost(&self, p: &Problem) -> f64 {
        self.time(p)
            + ABSENT_WEIGHT
                * self
                    .absent
                    .iter()
                    .map(|&c| (p.time)(2.0 * (p.d)(p.n, c), 1))
                    .sum::<f64>()
    }
    fn used(&self) -> usize {
        self.routes.iter().filter(|r| !r.is_empty()).count()
    }
    fn compact(mut self, p: &Problem) -> State {
        self.routes.retain(|r| !r.is_empty());
        self.lens = self.routes.iter().map(|r| route_len(p, r)).collect();
        self
    }
}

/// Ruin: remove strings near a random checkpoint (SISR's adjacent string removal); the
/// removed checkpoints are returned.
fn ruin(p: &Problem, s: &mut State, rng: &mut Pcg64) -> Vec<usize> {
    let used: Vec<usize> = (0..s.routes.len())
        .filter(|&k| !s.routes[k].is_empty())
        .collect();
    if used.is_empty() {
        return Vec::new();
    }
    let mean_len =
        used.iter().map(|&k| s.routes[k].len()).sum::<usize>() as f64 / used.len() as f64;
    let ls_max = (MAX_STRING as f64).min(mean_len);
    let ks_max = (4.0 * MEAN_REMOVED / (1.0 + ls_max) - 1.0).max(1.0);
    let ks = (rng.random::<f64>() * ks_max + 1.0).floor() as usize;
    let mut route_of = vec![usize::MAX; p.n];
    for &k in &used {
        for &c in &s.routes[k] {
            route_of[c] = k;
        }
    }
    let assigned: Vec<usize> = (0..p.n).filter(|&c| route_of[c] != usize::MAX).collect();
    if assigned.is_empty() {
        return Vec::new();
    }
    let seed = assigned[rng.random_range(0..assigned.len())];
    let mut ruined = vec![false; s.routes.len()];
    let mut removed = Vec::new();
    let mut count = 0;
    for &c in std::iter::once(&seed).chain(p.neigh[seed].iter()) {
        if count >= ks {
            break;
        }
        let k = route_of[c];
        if k == usize::MAX || ruined[k] {
            continue;
        }
        let r = &mut s.routes[k];
        let Some(at) = r.iter().position(|&v| v == c) else {
            continue;
        };
        let lmax = (r.len() as f64).min(ls_max).max(1.0);
        let l = ((rng.random::<f64>() * lmax + 1.0).floor() as usize).clamp(1, r.len());
        // A string of length l holding position `at`, placed at random.
        let lo = at.saturating_sub(l - 1);
        let hi = at.min(r.len() - l);
        let start = if hi > lo {
            rng.random_range(lo..=hi)
        } else {
            lo
        };
        for v in r.drain(start..start + l) {
            route_of[v] = usize::MAX;
            removed.push(v);
        }
        s.lens[k] = route_len(p, &s.routes[k]);
        ruined[k] = true;
        count += 1;
    }
    removed
}

/// Added length of `c` between positions `j - 1` and `j` of `r`.
fn delta(p: &Problem, r: &[usize], j: usize, c: usize) -> f64 {
    let x = if j == 0 { p.n } else { r[j - 1] };
    let y = if j == r.len() { p.n } else { r[j] };
    (p.d)(x, c) + (p.d)(c, y) - (p.d)(x, y)
}

/// Recreate: insert `todo` in the order chosen, each at its cheapest feasible position (with
/// blinks); the ones that fit nowhere become absent.
fn recreate(p: &Problem, s: &mut State, mut todo: Vec<usize>, rng: &mut Pcg64, absences: &[u32]) {
    match rng.random_range(0..11u32) {
        0..=3 => {
            for i in (1..todo.len()).rev() {
                let j = rng.random_range(0..=i);
                todo.swap(i, j);
            }
        }
        4..=7 => todo.sort_by(|&a, &b| absences[b].cmp(&absences[a]).then(a.cmp(&b))),
        8..=9 => todo.sort_by(|&a, &b| (p.d)(p.n, b).total_cmp(&(p.d)(p.n, a)).then(a.cmp(&b))),
        _ => todo.sort_by(|&a, &b| (p.d)(p.n, a).total_cmp(&(p.d)(p.n, b)).then(a.cmp(&b))),
    }
    // Route and position of every routed checkpoint.
    let mut route_of = vec![usize::MAX; p.n];
    let mut pos_of = vec![0usize; p.n];
    for (k, r) in s.routes.iter().enumerate() {
        for (i, &c) in r.iter().enumerate() {
            route_of[c] = k;
            pos_of[c] = i;
        }
    }
    for c in todo {
        let mut best: Option<(f64, usize, usize)> = None;
        let consider = |k: usize, j: usize, best: &mut Option<(f64, usize, usize)>| {
            let r = &s.routes[k];
            let add = delta(p, r, j, c);
            let t = (p.time)(s.lens[k] + add, r.len() + 1) - (p.time)(s.lens[k], r.len());
            if best.is_none_or(|b| t < b.0) && (p.ok)(s.lens[k] + add, r.len() + 1) {
                *best = Some((t, k, j));
            }
        };
        // Next to a near checkpoint (granular insertion).
        let mut near = false;
        for &q in p.neigh[c].iter().take(INSERT_NEIGHBOURS) {
            let k = route_of[q];
            if k == usize::MAX {
                continue;
            }
            near = true;
            let i = pos_of[q];
            for j in [i, i + 1] {
                if rng.random::<f64>() >= BLINK {
                    consider(k, j, &mut best);
                }
            }
        }
        // Empty routes; and everywhere when no near checkpoint is routed.
        for k in 0..s.routes.len() {
            if s.routes[k].is_empty() {
                consider(k, 0, &mut best);
            }
        }
        if best.is_none() && !near {
            for k in 0..s.routes.len() {
                for j in 0..=s.routes[k].len() {
                    if rng.random::<f64>() >= BLINK {
                        consider(k, j, &mut best);
                    }
                }
            }
        }
        match best {
            Some((_, k, j)) => {
                let add = delta(p, &s.routes[k], j, c);
                s.routes[k].insert(j, c);
                s.lens[k] += add;
                route_of[c] = k;
                for (i, &v) in s.routes[k].iter().enumerate().skip(j) {
                    pos_of[v] = i;
                }
            }
            None => s.absent.push(c),
        }
    }
}

/// Dissolve the route of the least time into the absent list; false when fewer than two
/// routes are left.
fn dissolve(p: &Problem, s: &mut State) -> bool {
    let used: Vec<usize> = (0..s.routes.len())
        .filter(|&k| !s.routes[k].is_empty())
        .collect();
    if used.len() < 2 {
        return false;
    }
    let time = |k: usize| (p.time)(s.lens[k], s.routes[k].len());
    let k = used
        .iter()
        .copied()
        .min_by(|&a, &b| time(a).total_cmp(&time(b)).then(a.cmp(&b)))
        .unwrap_or(used[0]);
    let gone = std::mem::take(&mut s.routes[k]);
    s.absent.extend(gone);
    s.routes.retain(|r| !r.is_empty());
    s.lens = s.routes.iter().map(|r| route_len(p, r)).collect();
    true
}

/// Take checkpoints out of each route over the limits (the one whose removal shortens it most
/// first) until it fits; they become absent.
fn trim(p: &Problem, s: &mut State) {
    for k in 0..s.routes.len() {
        while !s.routes[k].is_empty() && !(p.ok)(s.lens[k], s.routes[k].len()) {
            let r = &s.routes[k];
            let i = (0..r.len())
                .max_by(|&x, &y| gain(p, r, x).total_cmp(&gain(p, r, y)).then(y.cmp(&x)))
                .unwrap_or(0);
            let c = s.routes[k].remove(i);
            s.absent.push(c);
            s.lens[k] = route_len(p, &s.routes[k]);
        }
    }
}

/// Length saved by removing position `i` of `r`.
fn gain(p: &Problem, r: &[usize], i: usize) -> f64 {
    let x = if i == 0 { p.n } else { r[i - 1] };
    let y = if i + 1 == r.len() { p.n } else { r[i + 1] };
    (p.d)(x, r[i]) + (p.d)(r[i], y) - (p.d)(x, y)
}

/// Search from `routes` (every checkpoint in exactly one; a route over the limits is trimmed
/// first, its excess absent) for `iterations`; see the module. Returns the best complete
/// solution (non-empty routes, each within the limits), `None` when the start was not complete
/// and no complete solution was found; and what was done.
pub fn search(
    p: &Problem,
    routes: Vec<Vec<usize>>,
    iterations: usize,
    rng: &mut Pcg64,
) -> (Option<Vec<Vec<usize>>>, SearchReport) {
    let t0 = std::time::Instant::now();
    let mut start = State::new(p, routes).compact(p);
    let mut report = SearchReport {
        start_routes: start.used(),
        start_s: start.time(p),
        ..SearchReport::default()
    };
    trim(p, &mut start);
    let complete = |s: &State| s.absent.is_empty();
    let mut best: Option<(State, f64)> = complete(&start).then(|| {
        let t = start.time(p);
        (start.clone(), t)
    });
    if start.routes.len() < 2 || p.n < 2 {
        report.routes = report.start_routes;
        report.total_s = report.start_s;
        report.seconds = t0.elapsed().as_secs_f64();
        return (best.map(|b| b.0.compact(p).routes), report);
    }
    let mut cur = start;
    let mut cur_cost = cur.cost(p);
    let mut absences = vec![0u32; p.n];
    // The temperature in seconds: from the mean time per checkpoint of the start down to a
    // hundredth of it (SISR's 100 -> 1 on coordinates of that scale).
    let temp0 = (cur.time(p) / p.n as f64).max(1e-6);
    let temp_f = temp0 / 100.0;
    let fleet_iters = (FLEET_SHARE * iterations as f64) as usize;
    let mut fleet = fleet_iters > 0;
    if fleet && complete(&cur) {
        fleet = dissolve(p, &mut cur);
        cur_cost = cur.cost(p);
    }
    for it in 0..iterations {
        if it == fleet_iters && fleet {
            // Minimise the time of the best complete solution.
            fleet = false;
            if let Some((b, _)) = &best {
                cur = b.clone();
                cur_cost = cur.cost(p);
            }
        }
        let frac = it as f64 / iterations.max(1) as f64;
        let temp = temp0 * (temp_f / temp0).powf(frac);
        let mut next = cur.clone();
        let mut todo = ruin(p, &mut next, rng);
        todo.append(&mut next.absent);
        recreate(p, &mut next, todo, rng, &absences);
        for &c in &next.absent {
            absences[c] += 1;
        }
        let cost = next.cost(p);
        let u: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
        if cost < cur_cost - temp * u.ln() {
            cur = next;
            cur_cost = cost;
        }
        report.iterations = it + 1;
        if complete(&cur) {
            let (used, t) = (cur.used(), cur.time(p));
            let better = match &best {
                None => true,
                Some((b, bt)) => {
                    let b_used = b.used();
                    if used < b_used {
                        report.routes_removed += b_used - used;
                    }
                    used < b_used || (used == b_used && t < bt - 1e-9)
                }
            };
            if better {
                best = Some((cur.clone(), t));
            }
            if fleet && it + 1 < fleet_iters {
                fleet = dissolve(p, &mut cur);
                cur_cost = cur.cost(p);
                if !fleet {
                    if let Some((b, _)) = &best {
                        cur = b.clone();
                        cur_cost = cur.cost(p);
                    }
                }
            }
        }
    }
    report.seconds = t0.elapsed().as_secs_f64();
    match best {
        Some((b, _)) => {
            let b = b.compact(p);
            report.routes = b.used();
            report.total_s = b.time(p);
            (Some(b.routes), report)
        }
        None => (None, report),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// Points on a plane, home at the origin; time = length / 10 + 60 per route.
    fn problem_on(pts: &[[f64; 2]]) -> (Vec<Vec<usize>>, impl Fn(usize, usize) -> f64 + Sync) {
        let n = pts.len();
        let all: Vec<[f64; 2]> = pts.iter().copied().chain([[0.0, 0.0]]).collect();
        let d = move |a: usize, b: usize| {
            let (p, q) = (all[a], all[b]);
            ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt()
        };
        let neigh: Vec<Vec<usize>> = (0..n)
            .map(|a| {
                let mut v: Vec<usize> = (0..n).filter(|&b| b != a).collect();
                v.sort_by(|&x, &y| d(a, x).total_cmp(&d(a, y)).then(x.cmp(&y)));
                v
            })
            .collect();
        (neigh, d)
    }

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Two clusters east and west, each route allowed a little more than one cluster: a start
    /// that alternates between the clusters (every route crosses home twice over) is regrouped
    /// into one route per cluster, and a start of one checkpoint per route is merged down.
    #[test]
    fn search_regroups_and_removes_routes_and_keeps_every_checkpoint_once() {
        let mut seed = 7u64;
        let mut pts = Vec::new();
        for k in 0..40 {
            let cx = if k % 2 == 0 { 5000.0 } else { -5000.0 };
            pts.push([cx + 400.0 * lcg(&mut seed), 400.0 * lcg(&mut seed)]);
        }
        let n = pts.len();
        let (neigh, d) = problem_on(&pts);
        let time = |l: f64, c: usize| if c == 0 { 0.0 } else { 60.0 + l / 10.0 };
        // A cluster tour is about 10 km out and back plus ~3 km inside: 1,360 s; allow 1,700 s.
        let ok = |l: f64, c: usize| c == 0 || time(l, c) <= 1700.0;
        let p = Problem {
            n,
            d: &d,
            time: &time,
            ok: &ok,
            neigh: &neigh,
        };
        // One checkpoint per route: 40 routes, all within the limits.
        let start: Vec<Vec<usize>> = (0..n).map(|c| vec![c]).collect();
        let mut rng = Pcg64::seed_from_u64(1);
        let (routes, rep) = search(&p, start.clone(), 3000, &mut rng);
        let routes = routes.expect("complete");
        assert_eq!(routes.len(), 2, "{rep:?}");
        let mut seen = vec![0; n];
        for r in &routes {
            assert!(ok(route_len(&p, r), r.len()));
            for &c in r {
                seen[c] += 1;
            }
            // One cluster per route.
            let east = pts[r[0]][0] > 0.0;
            assert!(r.iter().all(|&c| (pts[c][0] > 0.0) == east));
        }
        assert!(seen.iter().all(|&k| k == 1));
        assert_eq!(rep.routes_removed, 38);
        // The same seed, the same routes.
        let mut rng = Pcg64::seed_from_u64(1);
        assert_eq!(search(&p, start, 3000, &mut rng).0, Some(routes));
    }

    /// With limits so tight that no two checkpoints share a route, nothing changes.
    #[test]
    fn search_never_returns_a_worse_or_infeasible_solution() {
        let pts = [[1000.0, 0.0], [-1000.0, 0.0], [0.0, 1000.0]];
        let (neigh, d) = problem_on(&pts);
        let time = |l: f64, c: usize| if c == 0 { 0.0 } else { 60.0 + l / 10.0 };
        let ok = |l: f64, c: usize| c == 0 || time(l, c) <= 261.0;
        let p = Problem {
            n: 3,
            d: &d,
            time: &time,
            ok: &ok,
            neigh: &neigh,
        };
        let start = vec![vec![0], vec![1], vec![2]];
        let mut rng = Pcg64::seed_from_u64(3);
        let (routes, rep) = search(&p, start.clone(), 500, &mut rng);
        let mut sorted = routes.expect("complete");
        sorted.sort();
        assert_eq!(sorted, start);
        assert_eq!(rep.routes, 3);
    }
}
