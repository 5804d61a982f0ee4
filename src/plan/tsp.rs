//! Tour construction and improvement for large checkpoint sets (beyond the paper; issue #13.4).
//!
//! The Ant System of [`super::aco`] costs `iterations x ants x n^2` (every ant scans every
//! unvisited checkpoint at every step) and its 2-opt / Or-opt polish `n^2` per pass with a
//! restart after every Or-opt move: fine for the paper's 40 checkpoints, hours at 1,000. Above
//! [`super::aco::FULL_COLONY_UP_TO`] checkpoints the ordering uses, on the same distance matrix:
//!
//! * **candidate lists** ([`candidates`]): the [`CANDIDATES`] nearest checkpoints of each one
//!   by the matrix (the geodesic one: nearest by shortest safe way);
//! * **a candidate-list Ant System** ([`colony`]): eqs. 12-15 unchanged, but an ant chooses
//!   among the unvisited checkpoints of its current checkpoint's candidate list (the nearest
//!   unvisited one when the list is exhausted), with [`ANTS`] ants and a number of iterations
//!   that keeps `iterations x n` near [`COLONY_WORK`] (at least [`MIN_ITERATIONS`]);
//! * **neighbour-list 2-opt and Or-opt** ([`polish`]): a move must make a new edge to a
//!   candidate, tried in increasing distance and cut off once that edge is already longer than
//!   the one it replaces (the usual pruning); each improving move is applied at once;
//! * **iterated local search** ([`iterated_local_search`]): double-bridge kicks whose three cut
//!   points lie within [`KICK_WINDOW`] positions of each other, each polished by [`polish`]
//!   and kept when shorter.
//!
//! Every choice is drawn from the caller's `Pcg64`, so the same seed gives the same tour.

use rand::Rng;
use rand_pcg::Pcg64;

use super::aco::tour_len_d as tour_len;

/// Candidates per checkpoint.
pub const CANDIDATES: usize = 12;
/// Ants of the candidate-list colony.
pub const ANTS: usize = 10;
/// The colony's `iterations x n` budget.
pub const COLONY_WORK: usize = 20_000;
/// Iterations of the candidate-list colony at least.
pub const MIN_ITERATIONS: usize = 5;
/// The span of positions a kick's three cut points lie within.
pub const KICK_WINDOW: usize = 50;

/// The `k` nearest other points of each of the `n` points by the row-major matrix `d`
/// (finite distances only), nearest first (ties by index).
pub fn candidates(d: &[f64], n: usize, k: usize) -> Vec<Vec<usize>> {
    (0..n)
        .map(|a| {
            let row = &d[a * n..(a + 1) * n];
            let mut c: Vec<usize> = (0..n).filter(|&b| b != a && row[b].is_finite()).collect();
            let k = k.min(c.len());
            if k == 0 {
                return Vec::new();
            }
            let cmp = |x: &usize, y: &usize| row[*x].total_cmp(&row[*y]).then(x.cmp(y));
            c.select_nth_unstable_by(k - 1, cmp);
            c.truncate(k);
            c.sort_by(cmp);
            c
        })
        .collect()
}

/// The candidate-list Ant System's best tour on the floored matrix `d` (eqs. 12-15 with the
/// choice restricted to candidates), starting from the nearest-neighbour tour as the best.
pub fn colony(
    d: &[f64],
    n: usize,
    cand: &[Vec<usize>],
    s: &super::aco::AcoSettings,
    rng: &mut Pcg64,
) -> Vec<usize> {
    let na = if s.ants == 0 { ANTS } else { s.ants.min(ANTS) };
    let iterations = (COLONY_WORK / n.max(1))
        .max(MIN_ITERATIONS)
        .min(s.iterations);
    let nn = nearest_neighbour(d, n, cand);
    let l_nn = tour_len(d, n, &nn);
    let mut tau = vec![na as f64 / l_nn; n * n];
    let mut best = nn;
    let mut best_len = l_nn;
    let mut visited = vec![false; n];
    let mut tours: Vec<Vec<usize>> = vec![Vec::with_capacity(n); na];
    let mut lens = vec![0.0; na];
    let mut w: Vec<f64> = Vec::with_capacity(cand.iter().map(Vec::len).max().unwrap_or(0));
    for _ in 0..iterations {
        for (k, tour) in tours.iter_mut().enumerate() {
            tour.clear();
            visited.iter_mut().for_each(|v| *v = false);
            let mut cur = rng.random_range(0..n);
            tour.push(cur);
            visited[cur] = true;
            for _ in 1..n {
                // eq. 14 over the unvisited candidates of `cur`.
                w.clear();
                let mut sum = 0.0;
                for &j in &cand[cur] {
                    let x = if visited[j] {
                        0.0
                    } else {
                        tau[cur * n + j].powf(s.alpha) * (1.0 / d[cur * n + j]).powf(s.beta)
                    };
                    w.push(x);
                    sum += x;
                }
                let next = if sum > 0.0 && sum.is_finite() {
                    let mut r = rng.random::<f64>() * sum;
                    let mut pick = usize::MAX;
                    for (p, &x) in w.iter().enumerate() {
                        if x > 0.0 {
                            pick = p;
                            r -= x;
                            if r <= 0.0 {
                                break;
                            }
                        }
                    }
                    cand[cur][pick]
                } else {
                    // Every candidate visited: the nearest unvisited checkpoint.
                    let row = &d[cur * n..(cur + 1) * n];
                    (0..n)
                        .filter(|&j| !visited[j])
                        .min_by(|&a, &b| row[a].total_cmp(&row[b]))
                        .expect("an unvisited checkpoint remains")
                };
                visited[next] = true;
                tour.push(next);
                cur = next;
            }
            lens[k] = tour_len(d, n, tour);
            if lens[k] < best_len {
                best_len = lens[k];
                best.clone_from(tour);
            }
        }
        super::aco::update_pheromone(&mut tau, n, s.rho, &tours, &lens);
    }
    best
}

/// Nearest-neighbour tour from 0, looking at candidates first.
fn nearest_neighbour(d: &[f64], n: usize, cand: &[Vec<usize>]) -> Vec<usize> {
    let mut t = vec![0];
    let mut vis = vec![false; n];
    vis[0] = true;
    for _ in 1..n {
        let c = *t.last().expect("non-empty");
        let row = &d[c * n..(c + 1) * n];
        let next = cand[c]
            .iter()
            .copied()
            .find(|&j| !vis[j])
            .unwrap_or_else(|| {
                (0..n)
                    .filter(|&j| !vis[j])
                    .min_by(|&a, &b| row[a].total_cmp(&row[b]))
                    .expect("an unvisited checkpoint remains")
            });
        vis[next] = true;
        t.push(next);
    }
    t
}

/// Reverse the cyclic stretch of positions `i..=j` of `t` (keeping `pos` the inverse),
/// reversing the complement instead when that is shorter (the same cycle).
fn reverse(t: &mut [usize], pos: &mut [usize], i: usize, j: usize) {
    let n = t.len();
    let inner = (j + n - i) % n + 1;
    let (mut a, mut b, len) = if 2 * inner <= n {
        (i, j, inner)
    } else {
        ((j + 1) % n, (i + n - 1) % n, n - inner)
    };
    for _ in 0..len / 2 {
        t.swap(a, b);
        pos[t[a]] = a;
        pos[t[b]] = b;
        a = (a + 1) % n;
        b = (b + n - 1) % n;
    }
}

/// Neighbour-list 2-opt and Or-opt (segments of 1-3, either direction) on the closed tour `t`
/// by the matrix `d` of `n` points, until no move gains more than `eps`
/// ([`super::aco::move_eps`]). Never makes the tour longer.
pub fn polish(d: &[f64], n_pts: usize, t: &mut Vec<usize>, cand: &[Vec<usize>], eps: f64) {
    let n = t.len();
    if n < 8 {
        return;
    }
    let dd = |a: usize, b: usize| d[a * n_pts + b];
    let mut pos = vec![0usize; n_pts];
    for (p, &c) in t.iter().enumerate() {
        pos[c] = p;
    }
    loop {
        let mut improved = false;
        // 2-opt, both orientations of the new edge (a, c).
        for i in 0..n {
            let a = t[i];
            let succ = t[(i + 1) % n];
            let pred = t[(i + n - 1) % n];
            for &c in &cand[a] {
                let g1 = dd(a, succ) - dd(a, c);
                let g2 = dd(pred, a) - dd(a, c);
                if g1 <= eps && g2 <= eps {
                    break;
                }
                let j = pos[c];
                if g1 > eps {
                    // Edges (a, succ), (c, e) -> (a, c), (succ, e).
                    let e = t[(j + 1) % n];
                    if c != succ && e != a && g1 + dd(c, e) - dd(succ, e) > eps {
                        reverse(t, &mut pos, (i + 1) % n, j);
                        improved = true;
                        break;
                    }
                }
                if g2 > eps {
                    // Edges (pred, a), (f, c) -> (c, a), (f, pred).
                    let f = t[(j + n - 1) % n];
                    if c != pred && f != a && g2 + dd(f, c) - dd(f, pred) > eps {
                        reverse(t, &mut pos, j, (i + n - 1) % n);
                        improved = true;
                        break;
                    }
                }
            }
        }
        // Or-opt: move t[i..i+len] next to a candidate of its first or last point.
        'seg: for len in 1..=3usize {
            let mut i = 0;
            while i < n {
                let first = t[i];
                let last = t[(i + len - 1) % n];
                let prev = t[(i + n - 1) % n];
                let next = t[(i + len) % n];
                let gain = dd(prev, first) + dd(last, next) - dd(prev, next);
                if gain <= eps {
                    i += 1;
                    continue;
                }
                let in_seg = |p: usize| (p + n - i) % n < len;
                let mut done = false;
                for (end, other) in [(first, last), (last, first)] {
                    for &c in &cand[end] {
                        if dd(end, c) >= gain {
                            break;
                        }
                        let pc = pos[c];
                        if in_seg(pc) {
                            continue;
                        }
                        // Insert between (c, its successor) or (its predecessor, c), with
                        // `end` next to c.
                        for side in [1usize, n - 1] {
                            let q = (pc + side) % n;
                            if in_seg(q) {
                                continue;
                            }
                            let y = t[q];
                            let add = dd(c, end) + dd(other, y) - dd(c, y);
                            if add < gain - eps {
                                move_segment(t, &mut pos, i, len, c, y, end == first, side == 1);
                                done = true;
                                break;
                            }
                        }
                        if done {
                            break;
                        }
                    }
                    if done {
                        break;
                    }
                }
                if done {
                    improved = true;
                    if n < 3 * len + 3 {
                        break 'seg;
                    }
                }
                i += 1;
            }
        }
        if !improved {
            break;
        }
    }
}

/// Move the segment at positions `i..i+len` between the adjacent points `c` and `y` (`y`
/// after `c` when `after`, before it otherwise), its point `end` (its first when
/// `end_is_first`) next to `c`.
#[allow(clippy::too_many_arguments)]
fn move_segment(
    t: &mut Vec<usize>,
    pos: &mut [usize],
    i: usize,
    len: usize,
    c: usize,
    y: usize,
    end_is_first: bool,
    after: bool,
) {
    let n = t.len();
    let seg: Vec<usize> = (0..len).map(|o| t[(i + o) % n]).collect();
    let rest: Vec<usize> = (0..n - len).map(|o| t[(i + len + o) % n]).collect();
    // In `rest` order: (left, right) adjacent; the segment goes between them.
    let (left, right) = if after { (c, y) } else { (y, c) };
    let at = rest
        .iter()
        .position(|&x| x == left)
        .expect("c outside the segment");
    debug_assert_eq!(rest[(at + 1) % rest.len()], right);
    // `end` must touch `c`: forward order puts seg[0] next to `left`.
    let forward = (left == c) == end_is_first;
    t.clear();
    t.extend_from_slice(&rest[..=at]);
    if forward {
        t.extend_from_slice(&seg);
    } else {
        t.extend(seg.iter().rev());
    }
    t.extend_from_slice(&rest[at + 1..]);
    for (p, &x) in t.iter().enumerate() {
        pos[x] = p;
    }
}

/// Iterated local search with windowed double-bridge kicks ([`KICK_WINDOW`]), each polished
/// by [`polish`] and kept when shorter.
pub fn iterated_local_search(
    d: &[f64],
    n_pts: usize,
    best: &mut Vec<usize>,
    cand: &[Vec<usize>],
    kicks: usize,
    rng: &mut Pcg64,
    eps: f64,
) {
    let n = best.len();
    if n < 8 {
        return;
    }
    let mut best_len = tour_len(d, n_pts, best);
    let w = KICK_WINDOW.min(n - 1);
    let mut cand_tour = Vec::with_capacity(n);
    for _ in 0..kicks {
        let start = rng.random_range(0..n);
        let mut cut = [
            rng.random_range(1..w),
            rng.random_range(1..w),
            rng.random_range(1..w),
        ];
        cut.sort_unstable();
        if cut[0] == cut[1] || cut[1] == cut[2] {
            continue;
        }
        // Rotate so the window starts at position 0, then the usual double bridge.
        let mut rot = best.clone();
        rot.rotate_left(start);
        let [i, j, k] = cut;
        cand_tour.clear();
        cand_tour.extend_from_slice(&rot[..i]);
        cand_tour.extend_from_slice(&rot[j..k]);
        cand_tour.extend_from_slice(&rot[i..j]);
        cand_tour.extend_from_slice(&rot[k..]);
        polish(d, n_pts, &mut cand_tour, cand, eps);
        let l = tour_len(d, n_pts, &cand_tour);
        if l < best_len - 1e-9 * best_len {
            best_len = l;
            best.clone_from(&cand_tour);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::aco::distances as matrix;
    use crate::plan::aco::tests::{is_perm, random_pts as pts};
    use rand::SeedableRng;

    #[test]
    fn polish_keeps_a_permutation_and_never_lengthens() {
        let mut rng = Pcg64::seed_from_u64(5);
        for n in [8, 9, 20, 150] {
            let p = pts(&mut rng, n);
            let d = matrix(&p);
            let cand = candidates(&d, n, CANDIDATES);
            let mut t: Vec<usize> = (0..n).collect();
            for i in (1..n).rev() {
                let j = rng.random_range(0..=i);
                t.swap(i, j);
            }
            let before = tour_len(&d, n, &t);
            polish(&d, n, &mut t, &cand, super::super::aco::move_eps(&d));
            assert!(is_perm(&t, n));
            let after = tour_len(&d, n, &t);
            assert!(after <= before + 1e-9);
            // A random tour of 150 points is far from 2-optimal: the polish must shorten it
            // a lot (a uniform random tour is ~n * 52 long, a good one ~0.7 sqrt(n A)).
            if n == 150 {
                assert!(after < 0.35 * before, "{after} vs {before}");
            }
        }
    }

    #[test]
    fn candidate_colony_and_search_give_a_good_tour() {
        let mut rng = Pcg64::seed_from_u64(9);
        let n = 300;
        let p = pts(&mut rng, n);
        let d = matrix(&p);
        let cand = candidates(&d, n, CANDIDATES);
        let mut t = colony(
            &d,
            n,
            &cand,
            &super::super::aco::AcoSettings::default(),
            &mut rng,
        );
        assert!(is_perm(&t, n));
        polish(&d, n, &mut t, &cand, super::super::aco::move_eps(&d));
        let l0 = tour_len(&d, n, &t);
        iterated_local_search(
            &d,
            n,
            &mut t,
            &cand,
            200,
            &mut rng,
            super::super::aco::move_eps(&d),
        );
        let l1 = tour_len(&d, n, &t);
        assert!(is_perm(&t, n));
        assert!(l1 <= l0);
        // Beardwood-Halton-Hammersley: the optimum of n uniform points in a square of area A
        // is about 0.7124 sqrt(n A) (plus boundary effects at this n, ~ +5%); within 10%.
        let bhh = 0.7124 * (n as f64 * 100.0 * 100.0).sqrt();
        assert!(l1 < 1.15 * bhh, "{l1} vs BHH estimate {bhh}");
    }
}
