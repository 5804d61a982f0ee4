//! The set-partition lower bound on the sortie count (issue #16): the exact optimum of the
//! relaxation that the length, clique and clique-packing parts of
//! [`LowerBound`](super::sortie::LowerBound) each relax further.
//!
//! **Relaxation.** On a metric `d'` that is a lower bound on every flown piece (the camera-disk
//! metric `d'(h, a) = max(0, |ha| - Rc)`, `d'(a, b) = max(0, |ab| - 2 Rc)`, raised to the
//! terrain lower bounds where those are known), let `LB(T)` for a set `T` of checkpoints be the
//! least walk home -> every member of `T` in some order -> home. A real sortie that covers `S`
//! passes within `Rc` of each member of every subset `T` of `S` in some order, so it flies at
//! least `LB(T)` and takes at least `o + LB(T) / v + |T| hold`. Call `T` *admissible* when that
//! is at most `U` (and `LB(T) <= U_m` under a distance limit): the set of every real sortie lies
//! in `F = {S : every subset of S is admissible}`. `F` is closed under subsets, so it is
//! enumerated level by level (apriori: a set of size `s + 1` is a candidate only when each of
//! its `s + 1` subsets of size `s` is in `F`), and since every subset of a member is a member,
//! the Held-Karp path recursion `g(S, j) = min_{i in S \ {j}} g(S \ {j}, i) + d'(i, j)`,
//! `g({j}, j) = d'(h, j)`, `LB(S) = min_j g(S, j) + d'(j, h)` only needs members of `F`.
//!
//! **Bound.** Any split into `k` sorties gives `k` members of `F` (the sorties' sets) that
//! cover every checkpoint, so the least number of members of `F` that cover every checkpoint
//! is a lower bound on every split's count. A cover can use maximal members only (each member
//! lies in a maximal one). [`partition_bound`] finds that least number by iterative deepening
//! on `k` from a valid start, branching on the uncovered checkpoint with the fewest maximal
//! sets holding it, pruned by `ceil(|uncovered| / max set size)` and by a clique of uncovered
//! checkpoints that pairwise cannot share a member of `F` (each needs its own set), with a memo
//! of refuted (uncovered, k) states. Every `k` it refutes completely is ruled out, so the bound
//! is the least `k` not refuted; when a cap is hit (checkpoints above [`MAX_CHECKPOINTS`], more
//! admissible sets than [`MAX_SETS`], more search nodes than [`MAX_NODES`]) the bound is the
//! start or the last `k` not yet refuted, never more.
//!
//! It is at least the length part (summing `o + LB(S_i) / v + |S_i| hold <= U` over a cover's
//! sets, the walks form one closed walk through `k` copies of home), the clique part (two
//! checkpoints in one member form an admissible pair, the clique's conflict test) and the clique
//! packing (a sortie with a clique member and two others holds an admissible triple) on the same
//! metric, when the search is not capped.

use std::collections::{HashMap, HashSet};
use std::hash::{BuildHasherDefault, Hasher};

/// Above this many checkpoints the bound is not computed (sets are 64-bit masks; the number of
/// admissible sets grows too fast for an exact enumeration well before).
pub const MAX_CHECKPOINTS: usize = 64;
/// Cap on the number of admissible sets enumerated; above it the bound is not raised.
pub const MAX_SETS: usize = 1_000_000;
/// Cap on the nodes of the cover search (all `k` together); above it the bound stays at the
/// last `k` not refuted.
pub const MAX_NODES: usize = 2_000_000;
/// Cap on the memo of refuted states (beyond it refuted states are no longer stored).
const MAX_MEMO: usize = 2_000_000;

/// The set-partition bound and how it was reached, for `plan.json`
/// (`lower_bound_parts.partition`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct PartitionBound {
    /// The bound: the least number of admissible sets covering every checkpoint when
    /// `proven`, else the last `k` not refuted (at least the start given).
    pub count: usize,
    /// The `k` the search started from (a valid bound given by the caller, raised by the
    /// search's own pruning bound of the whole set).
    pub start: usize,
    /// True when a cover with `count` maximal sets was found: `count` is the exact optimum of
    /// the relaxation.
    pub proven: bool,
    /// Why the bound was not raised further, when a cap was hit (`None` otherwise).
    pub capped: Option<String>,
    /// Admissible sets enumerated (members of `F`).
    pub admissible_sets: usize,
    /// Maximal members of `F`.
    pub maximal_sets: usize,
    /// The size of the largest member of `F`.
    pub max_set_size: usize,
    /// Nodes of the cover search.
    pub nodes: usize,
    /// The metric: "straight" (camera-disk metric on straight lines) or "terrain" (raised to
    /// the terrain lower bounds).
    pub metric: &'static str,
    /// Wall time of the enumeration and the search, seconds.
    pub seconds: f64,
}

/// Multiplicative hash for 64-bit set masks.
#[derive(Default)]
struct MaskHasher(u64);

impl Hasher for MaskHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(8) ^ u64::from(b)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        }
    }
    fn write_u64(&mut self, x: u64) {
        let h = (x ^ self.0).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        self.0 = h ^ (h >> 29);
    }
}

type MaskMap<V> = HashMap<u64, V, BuildHasherDefault<MaskHasher>>;
type MaskSet = HashSet<u64, BuildHasherDefault<MaskHasher>>;

/// The bits of `m`, lowest first.
fn bits(mut m: u64) -> impl Iterator<Item = usize> {
    std::iter::from_fn(move || {
        if m == 0 {
            None
        } else {
            let b = m.trailing_zeros() as usize;
            m &= m - 1;
            Some(b)
        }
    })
}

/// The admissible sets of one size: their masks, an index, and `g(S, j)` for each member `j`
/// (in bit order, `size` values per set).
struct Level {
    size: usize,
    masks: Vec<u64>,
    index: MaskMap<u32>,
    g: Vec<f64>,
}

/// The family `F` as far as it was enumerated: its maximal members, the co-admissible pairs,
/// the count and the largest size; `None` in `capped` when it finished.
struct Family {
    maximal: Vec<u64>,
    pairs: Vec<u64>,
    count: usize,
    max_size: usize,
    capped: Option<String>,
}

/// Enumerate `F` ([module doc](self)): `dh[a]` the metric from home to checkpoint `a`, `dd[a *
/// n + b]` between checkpoints, `fits(len, size)` the admissibility of a set of `size`
/// checkpoints whose least walk is `len`.
fn family(
    n: usize,
    dh: &[f64],
    dd: &[f64],
    fits: &dyn Fn(f64, usize) -> bool,
    max_sets: usize,
) -> Family {
    let mut maximal = Vec::new();
    let mut pairs = vec![0u64; n];
    let mut level = Level {
        size: 1,
        masks: Vec::new(),
        index: MaskMap::default(),
        g: Vec::new(),
    };
    for (a, &h) in dh.iter().enumerate().take(n) {
        if fits(2.0 * h, 1) {
            level.index.insert(1 << a, level.masks.len() as u32);
            level.masks.push(1 << a);
            level.g.push(h);
        }
    }
    let mut count = level.masks.len();
    let mut max_size = usize::from(count > 0);
    let mut sub = Vec::with_capacity(MAX_CHECKPOINTS);
    while !level.masks.is_empty() {
        let s = level.size;
        let mut next = Level {
            size: s + 1,
            masks: Vec::new(),
            index: MaskMap::default(),
            g: Vec::new(),
        };
        let mut extended = vec![false; level.masks.len()];
        for &m in &level.masks {
            let top = 63 - m.leading_zeros() as usize;
            for j in top + 1..n {
                // Every pair with j admissible first (cheap), then every one-smaller subset.
                if s >= 2 && pairs[j] & m != m {
                    continue;
                }
                let cand = m | (1 << j);
                sub.clear();
                let mut ok = true;
                for b in bits(cand) {
                    match level.index.get(&(cand ^ (1 << b))) {
                        Some(&i) => sub.push(i as usize),
                        None => {
                            ok = false;
                            break;
                        }
                    }
                }
                if !ok {
                    continue;
                }
                // g(cand, jj) for each member jj (bit order), from g(cand \ {jj}, i).
                let start = next.g.len();
                let mut best = f64::INFINITY;
                for (p, jj) in bits(cand).enumerate() {
                    let prev = sub[p];
                    let gp = &level.g[prev * s..(prev + 1) * s];
                    let prev_mask = cand ^ (1 << jj);
                    let mut v = f64::INFINITY;
                    for (q, i) in bits(prev_mask).enumerate() {
                        v = v.min(gp[q] + dd[i * n + jj]);
                    }
                    next.g.push(v);
                    best = best.min(v + dh[jj]);
                }
                if fits(best, s + 1) {
                    next.index.insert(cand, next.masks.len() as u32);
                    next.masks.push(cand);
                    for &i in &sub {
                        extended[i] = true;
                    }
                    if s == 1 {
                        let a = m.trailing_zeros() as usize;
                        pairs[a] |= 1 << j;
                        pairs[j] |= 1 << a;
                    }
                    count += 1;
                    if count > max_sets {
                        return Family {
                            maximal,
                            pairs,
                            count,
                            max_size: s + 1,
                            capped: Some(format!("more than {max_sets} admissible sets")),
                        };
                    }
                } else {
                    next.g.truncate(start);
                }
            }
        }
        maximal.extend(
            level
                .masks
                .iter()
                .zip(&extended)
                .filter(|(_, &e)| !e)
                .map(|(&m, _)| m),
        );
        if !next.masks.is_empty() {
            max_size = s + 1;
        }
        level = next;
    }
    Family {
        maximal,
        pairs,
        count,
        max_size,
        capped: None,
    }
}

/// The exact cover search over the maximal sets ([module doc](self)).
struct Cover<'a> {
    maximal: &'a [u64],
    containing: Vec<Vec<u32>>,
    pairs: &'a [u64],
    max_size: u32,
    nodes: usize,
    max_nodes: usize,
    refuted: MaskMap<u8>,
}

/// The search ran out of nodes.
struct OutOfNodes;

impl Cover<'_> {
    /// A lower bound on the sets needed to cover `unc`: `ceil(|unc| / max size)` and a greedy
    /// clique of uncovered checkpoints that pairwise share no admissible set (fewest sets first).
    fn lower(&self, unc: u64) -> usize {
        let left = unc.count_ones();
        let by_size = left.div_ceil(self.max_size) as usize;
        let mut order: Vec<usize> = bits(unc).collect();
        order.sort_by_key(|&e| (self.containing[e].len(), e));
        let mut clique = 0u64;
        for e in order {
            if self.pairs[e] & clique == 0 {
                clique |= 1 << e;
            }
        }
        by_size.max(clique.count_ones() as usize)
    }

    /// Can `k` maximal sets cover `unc`?
    fn search(&mut self, unc: u64, k: usize) -> Result<bool, OutOfNodes> {
        self.nodes += 1;
        if self.nodes > self.max_nodes {
            return Err(OutOfNodes);
        }
        if unc == 0 {
            return Ok(true);
        }
        if k == 0 || self.lower(unc) > k {
            return Ok(false);
        }
        if self.refuted.get(&unc).is_some_and(|&r| r as usize >= k) {
            return Ok(false);
        }
        let e = bits(unc)
            .min_by_key(|&e| (self.containing[e].len(), e))
            .unwrap_or(0);
        // The distinct parts of the uncovered set that e's maximal sets cover, largest first,
        // without those inside another (covering more is never worse).
        let mut parts: Vec<u64> = self.containing[e]
            .iter()
            .map(|&s| self.maximal[s as usize] & unc)
            .collect::<MaskSet>()
            .into_iter()
            .collect();
        parts.sort_by(|a, b| b.count_ones().cmp(&a.count_ones()).then(a.cmp(b)));
        let mut kept: Vec<u64> = Vec::with_capacity(parts.len());
        for p in parts {
            if !kept.iter().any(|&q| p & q == p) {
                kept.push(p);
            }
        }
        for p in kept {
            if self.search(unc & !p, k - 1)? {
                return Ok(true);
            }
        }
        if self.refuted.len() < MAX_MEMO || self.refuted.contains_key(&unc) {
            let r = self.refuted.entry(unc).or_insert(0);
            *r = (*r).max(k as u8);
        }
        Ok(false)
    }
}

/// The set-partition bound ([module doc](self)) on `n` checkpoints: `dh[a]` the metric from
/// home to checkpoint `a`, `dd[a * n + b]` between two checkpoints (symmetric), `fits(len,
/// size)` true when a set of `size` checkpoints with least walk `len` is admissible
/// (`o + len / v + size hold <= U`, `len <= U_m`), `start` a valid lower bound to start the
/// search from (1 at least), `max_sets`/`max_nodes` the caps ([`MAX_SETS`], [`MAX_NODES`]).
/// Deterministic: no randomness, the same input gives the same bound.
#[allow(clippy::too_many_arguments)]
pub fn partition_bound(
    n: usize,
    dh: &[f64],
    dd: &[f64],
    fits: &dyn Fn(f64, usize) -> bool,
    start: usize,
    max_sets: usize,
    max_nodes: usize,
    metric: &'static str,
) -> PartitionBound {
    let started = std::time::Instant::now();
    let start = start.max(1);
    let mut out = PartitionBound {
        count: start,
        start,
        proven: false,
        capped: None,
        admissible_sets: 0,
        maximal_sets: 0,
        max_set_size: 0,
        nodes: 0,
        metric,
        seconds: 0.0,
    };
    if n == 0 {
        out.count = 0;
        out.start = 0;
        out.proven = true;
        return out;
    }
    if n > MAX_CHECKPOINTS {
        out.capped = Some(format!(
            "not computed above {MAX_CHECKPOINTS} checkpoints ({n})"
        ));
        out.seconds = started.elapsed().as_secs_f64();
        return out;
    }
    let fam = family(n, dh, dd, fits, max_sets);
    out.admissible_sets = fam.count;
    out.maximal_sets = fam.maximal.len();
    out.max_set_size = fam.max_size;
    if let Some(c) = fam.capped {
        out.capped = Some(c);
        out.seconds = started.elapsed().as_secs_f64();
        return out;
    }
    let mut containing = vec![Vec::new(); n];
    for (i, &s) in fam.maximal.iter().enumerate() {
        for e in bits(s) {
            containing[e].push(i as u32);
        }
    }
    if let Some(e) = (0..n).find(|&e| containing[e].is_empty()) {
        // No sortie can hold this checkpoint at all: no split exists, nothing to bound.
        out.capped = Some(format!("checkpoint {e} fits no sortie alone"));
        out.seconds = started.elapsed().as_secs_f64();
        return out;
    }
    let mut cover = Cover {
        maximal: &fam.maximal,
        containing,
        pairs: &fam.pairs,
        max_size: fam.max_size as u32,
        nodes: 0,
        max_nodes,
        refuted: MaskMap::default(),
    };
    let full = if n == 64 { u64::MAX } else { (1u64 << n) - 1 };
    let mut k = start.max(cover.lower(full));
    out.start = k;
    loop {
        match cover.search(full, k) {
            Ok(true) => {
                out.proven = true;
                break;
            }
            Ok(false) => k += 1,
            Err(OutOfNodes) => {
                out.capped = Some(format!(
                    "search stopped at {max_nodes} nodes before {k} was refuted or reached"
                ));
                break;
            }
        }
    }
    out.count = k;
    out.nodes = cover.nodes;
    out.seconds = started.elapsed().as_secs_f64();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points on a line at x = 1..=n from home at 0, unit speed, no overhead: a set fits when
    /// its walk (out to its farthest and back) is at most `u`.
    fn line(n: usize, u: f64) -> PartitionBound {
        let dh: Vec<f64> = (1..=n).map(|x| x as f64).collect();
        let dd: Vec<f64> = (0..n * n)
            .map(|k| ((k / n) as f64 - (k % n) as f64).abs())
            .collect();
        partition_bound(
            n,
            &dh,
            &dd,
            &|len, _| len <= u,
            1,
            MAX_SETS,
            MAX_NODES,
            "test",
        )
    }

    #[test]
    fn a_line_needs_one_sortie_per_point_beyond_half_the_range() {
        // u = 10: every set fits when its farthest point is <= 5; points 6.. need their own.
        let b = line(8, 10.0);
        assert!(!b.proven);
        assert_eq!(b.admissible_sets, 31); // the 31 non-empty subsets of 1..=5
        assert_eq!(b.maximal_sets, 1);
        assert_eq!(b.max_set_size, 5);
        // 6, 7, 8 fit nowhere alone (12 > 10): no split exists, nothing bounded.
        assert!(b.capped.is_some());
        let b = line(5, 10.0);
        assert_eq!((b.count, b.proven), (1, true));
    }

    #[test]
    fn caps_give_the_start_never_more() {
        let b = line(5, 10.0);
        let capped = {
            let dh: Vec<f64> = (1..=5).map(|x| x as f64).collect();
            let dd: Vec<f64> = (0..25)
                .map(|k| ((k / 5) as f64 - (k % 5) as f64).abs())
                .collect();
            partition_bound(5, &dh, &dd, &|len, _| len <= 10.0, 1, 3, MAX_NODES, "test")
        };
        assert!(capped.capped.is_some() && !capped.proven);
        assert_eq!(capped.count, 1);
        assert!(capped.count <= b.count);
    }
}
