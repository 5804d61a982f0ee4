//! Checkpoint ordering: the Ant System of Dorigo et al. (paper section 2.5, eqs. 12-15), plus an
//! optional 2-opt / Or-opt polish (an improvement beyond the paper, off in `--paper` mode).

use rand::Rng;
use rand_pcg::Pcg64;

use crate::geodesy::planar_dist as dist;

/// Ant System parameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AcoSettings {
    /// Number of ants `na` (0 = one per checkpoint).
    pub ants: usize,
    /// Pheromone exponent alpha (eq. 14).
    pub alpha: f64,
    /// Heuristic exponent beta (eq. 14).
    pub beta: f64,
    /// Evaporation rate rho in (0, 1] (eq. 12).
    pub rho: f64,
    /// Colony iterations.
    pub iterations: usize,
    /// Polish the best tour with 2-opt and Or-opt, then an iterated local search of
    /// [`KICKS`] double-bridge kicks, each polished and kept when shorter (not in the paper).
    pub polish: bool,
}

impl Default for AcoSettings {
    fn default() -> Self {
        AcoSettings {
            ants: 0,
            alpha: 1.0,
            beta: 2.0,
            rho: 0.5,
            iterations: 200,
            polish: true,
        }
    }
}

/// Double-bridge kicks of the iterated local search after the colony (with `polish`).
pub const KICKS: usize = 400;
/// Above [`FULL_COLONY_UP_TO`] checkpoints the candidate-list search gets this many kicks per
/// checkpoint (each is windowed and cheap), between [`KICKS`] and [`LARGE_KICKS`].
pub const LARGE_KICKS_PER_POINT: usize = 10;
/// The most kicks of the candidate-list search.
pub const LARGE_KICKS: usize = 3000;

/// Length of the closed tour `order` through `pts`.
pub fn tour_length(pts: &[[f64; 2]], order: &[usize]) -> f64 {
    let n = order.len();
    (0..n)
        .map(|i| dist(pts[order[i]], pts[order[(i + 1) % n]]))
        .sum()
}

/// Order `pts` into a short closed tour with the Ant System; returns a permutation of
/// `0..pts.len()` starting at 0 (the tour is a cycle, so the start is arbitrary).
pub fn order(pts: &[[f64; 2]], s: &AcoSettings, rng: &mut Pcg64) -> Vec<usize> {
    let n = pts.len();
    if n <= 3 {
        return (0..n).collect();
    }
    if n > FULL_COLONY_UP_TO {
        // Large sets: the candidate-list colony and search of [`order_matrix`] on the
        // straight distances (the full colony costs `iterations x n^3`: 115 s for the
        // straight-line fallback of a 1,000-point sortie split, issue #16).
        let d: Vec<f64> = (0..n * n).map(|k| dist(pts[k / n], pts[k % n])).collect();
        return order_matrix(&d, n, s, rng);
    }
    let d: Vec<f64> = (0..n * n)
        .map(|k| dist(pts[k / n], pts[k % n]).max(1e-12))
        .collect();
    let mut best = colony(&d, n, s, rng);
    if s.polish {
        polish(pts, &mut best);
        iterated_local_search(pts, &mut best, KICKS, rng);
    }
    rotate_to_zero(&mut best);
    best
}

/// [`order`] on a distance matrix (row-major `n x n`, symmetric, finite or `+inf` for pairs
/// that cannot be joined): the same Ant System (eqs. 12-15) and, with `s.polish`, the same
/// 2-opt / Or-opt polish and iterated local search, all on `d` instead of straight lines.
/// The obstacle-aware ordering runs it on shortest safe path lengths ([`super::geodesic`]).
pub fn order_matrix(d: &[f64], n: usize, s: &AcoSettings, rng: &mut Pcg64) -> Vec<usize> {
    if n <= 3 {
        return (0..n).collect();
    }
    // A pair that cannot be joined gets a finite but prohibitive length, so every sum stays
    // comparable and the colony's 1/L deposits stay finite.
    let top = d
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .fold(0.0, f64::max);
    let big = (top * n as f64).max(1.0);
    let exact: Vec<f64> = d
        .iter()
        .map(|&x| if x.is_finite() { x } else { big })
        .collect();
    let floored: Vec<f64> = exact.iter().map(|&x| x.max(1e-12)).collect();
    let eps = move_eps(&exact);
    if n > FULL_COLONY_UP_TO {
        // Large sets: candidate lists, the candidate-list colony and neighbour-list moves
        // ([`super::tsp`]; issue #13.4).
        let cand = super::tsp::candidates(&exact, n, super::tsp::CANDIDATES);
        let mut best = super::tsp::colony(&floored, n, &cand, s, rng);
        if s.polish {
            super::tsp::polish(&exact, n, &mut best, &cand, eps);
            let kicks = (LARGE_KICKS_PER_POINT * n).clamp(KICKS, LARGE_KICKS);
            super::tsp::iterated_local_search(&exact, n, &mut best, &cand, kicks, rng, eps);
        }
        rotate_to_zero(&mut best);
        return best;
    }
    let mut best = colony(&floored, n, s, rng);
    if s.polish {
        polish_d(&exact, n, &mut best, eps);
        iterated_local_search_d(&exact, n, &mut best, KICKS, rng, eps);
    }
    rotate_to_zero(&mut best);
    best
}

/// Checkpoint sets up to this size get the full Ant System and polish of the paper's scale
/// ([`order_matrix`], [`polish_matrix`]); larger ones the candidate-list versions of
/// [`super::tsp`] (every ant scanning every checkpoint costs `iterations x n^3`).
pub const FULL_COLONY_UP_TO: usize = 100;

/// Length of the closed tour `order` by the matrix `d` of `n` points.
pub fn tour_length_matrix(d: &[f64], n: usize, order: &[usize]) -> f64 {
    tour_len_d(d, n, order)
}

/// [`polish`] on a distance matrix (row-major `n x n`).
pub fn polish_matrix(d: &[f64], n: usize, t: &mut Vec<usize>) {
    let eps = move_eps(d);
    if t.len() > FULL_COLONY_UP_TO {
        let cand = super::tsp::candidates(d, n, super::tsp::CANDIDATES);
        super::tsp::polish(d, n, t, &cand, eps);
        rotate_to_zero(t);
    } else {
        polish_d(d, n, t, eps);
    }
}

/// The least gain a local-search move on matrix `d` must make: above the rounding error of
/// a sum of four of its entries. A fixed `1e-10` let two tours of equal length each look
/// shorter than the other once a matrix held the prohibitive length of pairs that cannot be
/// joined ([`order_matrix`]: `top x n`, 1e8 m and more), and the polish swapped between them
/// for ever (issue #16, a sortie's ordering on Kauai's land).
pub(super) fn move_eps(d: &[f64]) -> f64 {
    let top = d
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .fold(0.0, f64::max);
    (16.0 * f64::EPSILON * top).max(1e-10)
}

/// The Ant System's best tour on the floored matrix `d` (eqs. 12-15).
fn colony(d: &[f64], n: usize, s: &AcoSettings, rng: &mut Pcg64) -> Vec<usize> {
    let na = if s.ants == 0 { n } else { s.ants };
    // eq. 15: eta = 1/d, raised to beta once.
    let eta_b: Vec<f64> = d.iter().map(|&x| (1.0 / x).powf(s.beta)).collect();
    // Initial pheromone: na / L_nn (Dorigo's recommendation for the Ant System).
    let nn = nearest_neighbour(d, n);
    let l_nn = tour_len_d(d, n, &nn);
    let mut tau = vec![na as f64 / l_nn; n * n];
    let mut best = nn;
    let mut best_len = l_nn;
    let mut tours: Vec<Vec<usize>> = vec![Vec::with_capacity(n); na];
    let mut lens = vec![0.0; na];
    // The unvisited checkpoints of the current ant, in ascending order (the order the
    // roulette scans them in).
    let mut open: Vec<usize> = Vec::with_capacity(n);
    let mut attract = vec![0.0; n * n];
    for _ in 0..s.iterations {
        // eq. 14 numerators, once per iteration: tau_ij^alpha * eta_ij^beta.
        for ((a, t), e) in attract.iter_mut().zip(&tau).zip(&eta_b) {
            *a = t.powf(s.alpha) * e;
        }
        for (k, tour) in tours.iter_mut().enumerate() {
            tour.clear();
            let mut cur = rng.random_range(0..n);
            tour.push(cur);
            open.clear();
            open.extend((0..n).filter(|&j| j != cur));
            for _ in 1..n {
                // eq. 14: p_ij proportional to tau_ij^alpha * eta_ij^beta over unvisited j.
                let row = &attract[cur * n..(cur + 1) * n];
                let sum: f64 = open.iter().map(|&j| row[j]).sum();
                let at = if sum > 0.0 && sum.is_finite() {
                    let mut r = rng.random::<f64>() * sum;
                    let mut pick = usize::MAX;
                    for (p, &j) in open.iter().enumerate() {
                        let wj = row[j];
                        if wj > 0.0 {
                            pick = p;
                            r -= wj;
                            if r <= 0.0 {
                                break;
                            }
                        }
                    }
                    pick
                } else {
                    0
                };
                // Every weight zero: the first unvisited checkpoint.
                let at = if at == usize::MAX { 0 } else { at };
                let next = open.remove(at);
                tour.push(next);
                cur = next;
            }
            lens[k] = tour_len_d(d, n, tour);
            if lens[k] < best_len {
                best_len = lens[k];
                best = tour.clone();
            }
        }
        update_pheromone(&mut tau, n, s.rho, &tours, &lens);
    }
    best
}

/// Iterated local search (Lourenco, Martin & Stuetzle): `kicks` times, perturb the best tour
/// with a random double-bridge move (three cut points, segments reconnected A C B D, which
/// 2-opt and Or-opt cannot undo in one step), polish it, and keep it when shorter.
pub fn iterated_local_search(
    pts: &[[f64; 2]],
    best: &mut Vec<usize>,
    kicks: usize,
    rng: &mut Pcg64,
) {
    if best.len() < 8 {
        return;
    }
    let d = distances(pts);
    iterated_local_search_d(&d, pts.len(), best, kicks, rng, move_eps(&d));
}

/// [`iterated_local_search`] on the distance matrix `d` of `m` points.
fn iterated_local_search_d(
    d: &[f64],
    m: usize,
    best: &mut Vec<usize>,
    kicks: usize,
    rng: &mut Pcg64,
    eps: f64,
) {
    let n = best.len();
    if n < 8 {
        return;
    }
    let mut best_len = tour_len_d(d, m, best);
    let mut cand = Vec::with_capacity(n);
    for _ in 0..kicks {
        let mut cut = [
            rng.random_range(1..n),
            rng.random_range(1..n),
            rng.random_range(1..n),
        ];
        cut.sort_unstable();
        if cut[0] == cut[1] || cut[1] == cut[2] {
            continue;
        }
        let [i, j, k] = cut;
        cand.clear();
        cand.extend_from_slice(&best[..i]);
        cand.extend_from_slice(&best[j..k]);
        cand.extend_from_slice(&best[i..j]);
        cand.extend_from_slice(&best[k..]);
        polish_d(d, m, &mut cand, eps);
        let l = tour_len_d(d, m, &cand);
        if l < best_len - 1e-9 * best_len {
            best_len = l;
            best.clone_from(&cand);
        }
    }
}

/// Eq. 12: evaporation by `rho`, then eq. 13: every ant deposits 1/L_k on its tour's edges
/// (symmetric `n x n` pheromone matrix). The full colony and the candidate-list colony of
/// [`super::tsp`] share it.
pub(super) fn update_pheromone(
    tau: &mut [f64],
    n: usize,
    rho: f64,
    tours: &[Vec<usize>],
    lens: &[f64],
) {
    tau.iter_mut().for_each(|t| *t *= 1.0 - rho);
    for (tour, &l) in tours.iter().zip(lens) {
        let dep = 1.0 / l;
        for i in 0..n {
            let (a, b) = (tour[i], tour[(i + 1) % n]);
            tau[a * n + b] += dep;
            tau[b * n + a] += dep;
        }
    }
}

/// Length of the closed tour `t` on the row-major `n x n` matrix `d`.
pub(super) fn tour_len_d(d: &[f64], n: usize, t: &[usize]) -> f64 {
    (0..t.len())
        .map(|i| d[t[i] * n + t[(i + 1) % t.len()]])
        .sum()
}

fn nearest_neighbour(d: &[f64], n: usize) -> Vec<usize> {
    let mut t = vec![0];
    let mut vis = vec![false; n];
    vis[0] = true;
    for _ in 1..n {
        let c = *t.last().expect("non-empty");
        let next = (0..n)
            .filter(|&j| !vis[j])
            .min_by(|&a, &b| d[c * n + a].total_cmp(&d[c * n + b]))
            .expect("an unvisited checkpoint remains");
        vis[next] = true;
        t.push(next);
    }
    t
}

fn rotate_to_zero(t: &mut [usize]) {
    if let Some(p) = t.iter().position(|&x| x == 0) {
        t.rotate_left(p);
    }
}

/// Improve a closed tour in place with 2-opt and Or-opt (segments of 1-3 moved, either
/// direction) until no improving move remains. Never makes the tour longer.
pub fn polish(pts: &[[f64; 2]], t: &mut [usize]) {
    let d = distances(pts);
    polish_d(&d, pts.len(), t, move_eps(&d));
}

/// The exact distance matrix of `pts` (row-major, `n x n`; no floor, unlike the colony's), so
/// that the polish's and the iterated search's sums are bit-identical to [`tour_length`]'s.
pub(super) fn distances(pts: &[[f64; 2]]) -> Vec<f64> {
    let n = pts.len();
    (0..n * n).map(|k| dist(pts[k / n], pts[k % n])).collect()
}

/// [`polish`] on the distance matrix `d` of `n` points; a move must gain more than `eps`
/// ([`move_eps`]).
fn polish_d(d: &[f64], n_pts: usize, t: &mut [usize], eps: f64) {
    let n = t.len();
    if n < 4 {
        return;
    }
    let dd = |a: usize, b: usize| d[a * n_pts + b];
    loop {
        let mut improved = false;
        // 2-opt: reverse t[i+1..=j].
        for i in 0..n - 1 {
            for j in i + 2..n {
                let (a, b) = (t[i], t[i + 1]);
                let (c, e) = (t[j], t[(j + 1) % n]);
                if a == e {
                    continue;
                }
                let delta = dd(a, c) + dd(b, e) - dd(a, b) - dd(c, e);
                if delta < -eps {
                    t[i + 1..=j].reverse();
                    improved = true;
                }
            }
        }
        // Or-opt: move a segment of length 1..=3 elsewhere (optionally reversed).
        'outer: for len in 1..=3usize.min(n - 3) {
            for i in 0..n {
                // segment positions i..i+len (cyclic)
                let prev = t[(i + n - 1) % n];
                let first = t[i];
                let last = t[(i + len - 1) % n];
                let next = t[(i + len) % n];
                let remove_gain = dd(prev, first) + dd(last, next) - dd(prev, next);
                for k in 0..n {
                    // insert between positions k and k+1, both outside the segment and not prev
                    let in_seg = |p: usize| (p + n - i) % n < len;
                    let k1 = (k + 1) % n;
                    if in_seg(k) || in_seg(k1) || k == (i + n - 1) % n {
                        continue;
                    }
                    let (x, y) = (t[k], t[k1]);
                    let fwd = dd(x, first) + dd(last, y) - dd(x, y);
                    let rev = dd(x, last) + dd(first, y) - dd(x, y);
                    let add = fwd.min(rev);
                    if add - remove_gain < -eps {
                        move_segment(t, i, len, k, rev < fwd);
                        improved = true;
                        break 'outer;
                    }
                }
            }
        }
        if !improved {
            break;
        }
    }
}

/// Move the cyclic segment starting at position `i` of length `len` to between positions `k`
/// and `k+1` (which lie outside it), reversing it when asked.
fn move_segment(t: &mut [usize], i: usize, len: usize, k: usize, reverse: bool) {
    let n = t.len();
    let mut seg: Vec<usize> = (0..len).map(|o| t[(i + o) % n]).collect();
    if reverse {
        seg.reverse();
    }
    let anchor = t[k];
    let rest: Vec<usize> = (0..n - len).map(|o| t[(i + len + o) % n]).collect();
    let pos = rest
        .iter()
        .position(|&x| x == anchor)
        .expect("anchor outside the segment");
    let mut out = Vec::with_capacity(n);
    out.extend_from_slice(&rest[..=pos]);
    out.extend_from_slice(&seg);
    out.extend_from_slice(&rest[pos + 1..]);
    t.copy_from_slice(&out);
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use rand::SeedableRng;

    fn brute(pts: &[[f64; 2]]) -> f64 {
        fn rec(pts: &[[f64; 2]], t: &mut Vec<usize>, used: &mut [bool], best: &mut f64) {
            if t.len() == pts.len() {
                *best = best.min(tour_length(pts, t));
                return;
            }
            for j in 1..pts.len() {
                if !used[j] {
                    used[j] = true;
                    t.push(j);
                    rec(pts, t, used, best);
                    t.pop();
                    used[j] = false;
                }
            }
        }
        let mut best = f64::INFINITY;
        let mut used = vec![false; pts.len()];
        used[0] = true;
        rec(pts, &mut vec![0], &mut used, &mut best);
        best
    }

    pub(in crate::plan) fn random_pts(rng: &mut Pcg64, n: usize) -> Vec<[f64; 2]> {
        (0..n)
            .map(|_| [rng.random::<f64>() * 100.0, rng.random::<f64>() * 100.0])
            .collect()
    }

    pub(in crate::plan) fn is_perm(t: &[usize], n: usize) -> bool {
        let mut s = t.to_vec();
        s.sort_unstable();
        s == (0..n).collect::<Vec<_>>()
    }

    #[test]
    fn ant_system_finds_brute_force_optimum_small() {
        let mut rng = Pcg64::seed_from_u64(7);
        for n in 5..=9 {
            for _ in 0..3 {
                let pts = random_pts(&mut rng, n);
                let opt = brute(&pts);
                let s = AcoSettings {
                    polish: false,
                    ..AcoSettings::default()
                };
                let t = order(&pts, &s, &mut rng);
                assert!(is_perm(&t, n));
                let l = tour_length(&pts, &t);
                assert!(l <= opt * 1.000_001, "n={n}: {l} vs optimum {opt}");
            }
        }
    }

    #[test]
    fn polish_never_worsens() {
        let mut rng = Pcg64::seed_from_u64(11);
        for n in [4, 5, 8, 20, 40] {
            for _ in 0..10 {
                let pts = random_pts(&mut rng, n);
                let mut t: Vec<usize> = (0..n).collect();
                // random permutation
                for i in (1..n).rev() {
                    let j = rng.random_range(0..=i);
                    t.swap(i, j);
                }
                let before = tour_length(&pts, &t);
                polish(&pts, &mut t);
                assert!(is_perm(&t, n));
                assert!(tour_length(&pts, &t) <= before + 1e-9);
            }
        }
    }

    /// Above [`FULL_COLONY_UP_TO`] points the straight-line order is the candidate-list search
    /// of [`order_matrix`] on the straight distances (the same tour for the same seed), a
    /// permutation from 0, and no longer than the greedy nearest-neighbour tour.
    #[test]
    fn large_straight_orders_take_the_candidate_list_search() {
        use rand::Rng;
        let mut r = rand_pcg::Pcg64::seed_from_u64(11);
        let pts: Vec<[f64; 2]> = (0..300)
            .map(|_| [r.random::<f64>() * 1000.0, r.random::<f64>() * 1000.0])
            .collect();
        let s = AcoSettings {
            iterations: 20,
            ..AcoSettings::default()
        };
        let n = pts.len();
        let t = order(&pts, &s, &mut rand_pcg::Pcg64::seed_from_u64(3));
        let d: Vec<f64> = (0..n * n).map(|k| dist(pts[k / n], pts[k % n])).collect();
        let m = order_matrix(&d, n, &s, &mut rand_pcg::Pcg64::seed_from_u64(3));
        assert_eq!(t, m);
        assert_eq!(t[0], 0);
        let mut seen = t.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..n).collect::<Vec<_>>());
        let mut greedy = vec![0usize];
        let mut used = vec![false; n];
        used[0] = true;
        while greedy.len() < n {
            let last = *greedy.last().unwrap();
            let next = (0..n)
                .filter(|&j| !used[j])
                .min_by(|&a, &b| dist(pts[last], pts[a]).total_cmp(&dist(pts[last], pts[b])))
                .unwrap();
            used[next] = true;
            greedy.push(next);
        }
        assert!(tour_length(&pts, &t) <= tour_length(&pts, &greedy));
    }

    /// The polish ends on a matrix that holds the prohibitive length of a pair that cannot be
    /// joined ([`order_matrix`]'s `top x n`) beside tied lengths: eight of the 95 points of a
    /// sortie's ordering on Kauai's land (issue #16; point 1 cut off from all, points 0 and 2
    /// with the same row), where the fixed least gain of `1e-10` let rounding make two tours
    /// of one length each look shorter than the other, and the polish swapped between them
    /// for ever. With [`move_eps`] it ends (deadline 20 s).
    #[test]
    fn the_polish_ends_on_a_matrix_with_a_prohibitive_pair_and_ties() {
        #[rustfmt::skip]
        let d: Vec<f64> = vec![
            0.0, 4564473.890104924, 2982.298787215693, 34598.5251869132, 34262.307200225085, 33641.92517852625, 33966.8792951929, 34923.47930357984,
            4564473.890104924, 0.0, 4564473.890104924, 4564473.890104924, 4564473.890104924, 4564473.890104924, 4564473.890104924, 4564473.890104924,
            2982.298787215693, 4564473.890104924, 0.0, 34598.5251869132, 34262.307200225085, 33641.92517852625, 33966.8792951929, 34923.47930357984,
            34598.5251869132, 4564473.890104924, 34598.5251869132, 0.0, 372.74415642752723, 995.0975855011867, 1660.7550026574752, 2254.706438066863,
            34262.307200225085, 4564473.890104924, 34262.307200225085, 372.74415642752723, 0.0, 660.8416794483732, 1297.4714222899509, 1962.715199840041,
            33641.92517852625, 4564473.890104924, 33641.92517852625, 995.0975855011867, 660.8416794483732, 0.0, 1215.3288627769443, 2122.976711787457,
            33966.8792951929, 4564473.890104924, 33966.8792951929, 1660.7550026574752, 1297.4714222899509, 1215.3288627769443, 0.0, 999.4754968651334,
            34923.47930357984, 4564473.890104924, 34923.47930357984, 2254.706438066863, 1962.715199840041, 2122.976711787457, 999.4754968651334, 0.0,
        ];
        let n = 8;
        let start = vec![7, 2, 0, 3, 4, 5, 6, 1];
        let (tx, rx) = std::sync::mpsc::channel();
        let (dm, sm) = (d.clone(), start.clone());
        std::thread::spawn(move || {
            let mut t = sm;
            polish_d(&dm, n, &mut t, move_eps(&dm));
            tx.send(t).ok();
        });
        let t = rx
            .recv_timeout(std::time::Duration::from_secs(20))
            .expect("the polish ends within 20 s");
        assert!(tour_len_d(&d, n, &t) <= tour_len_d(&d, n, &start));
        let mut seen = t.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..n).collect::<Vec<_>>());
        assert!(move_eps(&d) > 1e-10 && move_eps(&d) < 1e-6);
    }
}
