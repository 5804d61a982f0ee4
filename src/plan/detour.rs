//! Detour repair (beyond the paper; default mode only).
//!
//! The GA and its local search sometimes end with a path that still crosses high ground: a
//! massif in the way of the tour, which moving a few control points cannot clear. This step
//! takes each collided stretch of the best path in turn, finds the shortest way around it on a
//! grid of safe cells (A*, 8-connected, over [`CellMaxGrid`] cells whose highest ground is at most
//! `AL - Sd`, preferring cells with a safe ring around them so the spline has room to bend),
//! pulls that way taut into a few straight runs that keep up to [`MARGIN`] cells from unsafe
//! cells where the route allows (so the spline through their corners has room to round them),
//! and replaces the control points of the stretch with the run ends. Stretches closer together
//! than the back-off are repaired as one, and an entry or exit on unsafe cells moves to the
//! nearest safe cell (up to eight cells away). Checkpoint-anchored control points inside the stretch become
//! intermediate goals of the search, so every checkpoint keeps its control point. The caller
//! polishes the result with the pattern search and keeps it only when the utility improves.

use std::collections::BinaryHeap;

use super::cache::{CellMaxGrid, MARGIN};
use super::geodesic::Node;
use super::utility::{Evaluator, Workspace};
use crate::terrain::Terrain;

/// At most this many collided stretches are repaired per call.
const MAX_STRETCHES: usize = 24;
/// Path samples kept between the collided stretch and the entry/exit points.
const BACK_OFF: usize = 3;

/// Safe-cell map over the design box: the grid and its [`super::cache::SafeCells`].
struct SafeMap<'g> {
    grid: &'g CellMaxGrid,
    limit: f64,
    ok: &'g [bool],
    room: &'g [u8],
}

impl<'g> SafeMap<'g> {
    /// The evaluator's safe map (grid and cells built on first use).
    fn of(eval: &'g Evaluator, terrain: &dyn Terrain) -> Self {
        let limit = eval.ceiling - eval.clearance;
        let (grid, cells) = eval.safe.get(&eval.heights, terrain, eval.bounds, limit);
        SafeMap {
            grid,
            limit,
            ok: &cells.ok,
            room: &cells.room,
        }
    }

    /// The straight segment `a -> b` stays over safe cells (every cell it passes through).
    fn segment_safe(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        self.grid
            .max_on_segment(a, b)
            .is_some_and(|h| h <= self.limit)
    }

    /// The straight segment `a -> b` keeps at least `need` cells (>= 1) between itself and every
    /// unsafe cell: every cell it passes (walked at a quarter cell) has room >= `need`.
    fn segment_roomy(&self, a: [f64; 2], b: [f64; 2], need: u8) -> bool {
        let (nx, _) = self.grid.dims();
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let n = ((len / (0.25 * self.grid.step())).ceil() as usize).max(1);
        (0..=n).all(|k| {
            let t = k as f64 / n as f64;
            let q = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
            self.grid
                .cell_of(q)
                .is_some_and(|(i, j)| self.room[j * nx + i] >= need)
        })
    }

    /// The usable cell nearest to `p` within `radius` (itself when usable).
    fn nearest_ok(&self, p: [f64; 2], radius: f64) -> Option<usize> {
        let (nx, ny) = self.grid.dims();
        let (ci, cj) = self.grid.cell_of(p)?;
        let r = (radius / self.grid.step()).ceil() as i64;
        let mut best: Option<(f64, usize)> = None;
        for dj in -r..=r {
            for di in -r..=r {
                let (a, b) = (ci as i64 + di, cj as i64 + dj);
                if a < 0 || b < 0 || a >= nx as i64 || b >= ny as i64 {
                    continue;
                }
                let k = b as usize * nx + a as usize;
                if !self.ok[k] {
                    continue;
                }
                let c = self.grid.centre(a as usize, b as usize);
                let d = ((c[0] - p[0]).powi(2) + (c[1] - p[1]).powi(2)).sqrt();
                if d <= radius && best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, k));
                }
            }
        }
        best.map(|(_, k)| k)
    }

    /// A* from cell `s` to cell `t` over usable cells; steps into cells without a safe ring
    /// cost three times their length. Returns the cell sequence.
    fn route(&self, s: usize, t: usize) -> Option<Vec<usize>> {
        let (nx, ny) = self.grid.dims();
        let (ti, tj) = ((t % nx) as f64, (t / nx) as f64);
        let hfun = |k: usize| {
            let (i, j) = ((k % nx) as f64, (k / nx) as f64);
            ((i - ti).powi(2) + (j - tj).powi(2)).sqrt()
        };
        // Cost so far, valid where the predecessor (plus one; 0: not reached) is set: zeroed
        // buffers are mapped lazily, so a search costs what it touches, not the grid's size.
        let mut gv = vec![0.0f64; nx * ny];
        let mut from1 = vec![0usize; nx * ny];
        let g = |gv: &[f64], from1: &[usize], k: usize| {
            if k == s {
                0.0
            } else if from1[k] != 0 {
                gv[k]
            } else {
                f64::INFINITY
            }
        };
        let mut heap = BinaryHeap::new();
        heap.push(Node(hfun(s), s));
        while let Some(Node(_, k)) = heap.pop() {
            if k == t {
                let mut out = vec![t];
                let mut c = t;
                while c != s {
                    c = from1[c] - 1;
                    out.push(c);
                }
                out.reverse();
                return Some(out);
            }
            let (i, j) = ((k % nx) as i64, (k / nx) as i64);
            for dj in -1i64..=1 {
                for di in -1i64..=1 {
                    if di == 0 && dj == 0 {
                        continue;
                    }
                    let (a, b) = (i + di, j + dj);
                    if a < 0 || b < 0 || a >= nx as i64 || b >= ny as i64 {
                        continue;
                    }
                    let q = b as usize * nx + a as usize;
                    if !self.ok[q] {
                        continue;
                    }
                    // No corner cutting between two unusable cells.
                    if di != 0
                        && dj != 0
                        && !self.ok[j as usize * nx + a as usize]
                        && !self.ok[b as usize * nx + i as usize]
                    {
                        continue;
                    }
                    let step = if di != 0 && dj != 0 {
                        std::f64::consts::SQRT_2
                    } else {
                        1.0
                    };
                    let w = match self.room[q] {
                        _ if q == t => 1.0,
                        0 => 3.0,
                        1 => 1.5,
                        _ => 1.0,
                    };
                    let ng = g(&gv, &from1, k) + step * w;
                    if ng < g(&gv, &from1, q) {
                        gv[q] = ng;
                        from1[q] = k + 1;
                        heap.push(Node(ng + hfun(q), q));
                    }
                }
            }
        }
        None
    }

    /// Pull a cell route taut: from each kept point, jump to the farthest later route point
    /// reachable by a straight segment no longer than `max_len` that keeps the widest margin
    /// from unsafe cells that any jump longer than one step can keep (down to merely safe).
    /// The margin gives the spline through the corners room to round them.
    fn taut(&self, pts: &[[f64; 2]], max_len: f64) -> Vec<[f64; 2]> {
        let mut out = vec![pts[0]];
        let mut i = 0;
        while i + 1 < pts.len() {
            let reach = |k: usize| {
                ((pts[k][0] - pts[i][0]).powi(2) + (pts[k][1] - pts[i][1]).powi(2)).sqrt()
                    <= max_len
            };
            let mut j = i + 1;
            'need: for need in (0..=MARGIN).rev() {
                for k in (i + 2..pts.len()).rev() {
                    // The cheap length test first: the segment walk only for jumps in reach.
                    if reach(k)
                        && if need == 0 {
                            self.segment_safe(pts[i], pts[k])
                        } else {
                            self.segment_roomy(pts[i], pts[k], need)
                        }
                    {
                        j = k;
                        break 'need;
                    }
                }
            }
            out.push(pts[j]);
            i = j;
        }
        out
    }
}

/// Control points with their tags (`Some` for a checkpoint-anchored point).
pub type Rerouted<T> = (Vec<[f64; 2]>, Vec<Option<T>>);

/// The control points and their tags after rerouting collided stretches of the path through
/// `ctrl`, or `None` when nothing could be rerouted. A control point tagged `Some(t)` is
/// anchored to the checkpoint at `anchor_pos(t)` (local units) and may sit up to
/// `anchor_radius` from it; detours keep it. `evaluations` counts the utility evaluations.
#[allow(clippy::too_many_arguments)]
pub fn reroute<T: Copy>(
    eval: &Evaluator,
    terrain: &dyn Terrain,
    ctrl: &[[f64; 2]],
    centres: &[Option<T>],
    anchor_pos: impl Fn(T) -> [f64; 2],
    anchor_radius: f64,
    ws: &mut Workspace,
    evaluations: &mut u64,
) -> Option<Rerouted<T>> {
    let map = SafeMap::of(eval, terrain);
    let grid = map.grid;
    let b = eval.bounds;
    let max_len = (10.0 * grid.step()).max(0.01 * (b.width().hypot(b.height())));
    let mut ctrl = ctrl.to_vec();
    let mut centres = centres.to_vec();
    centres.resize(ctrl.len(), None);
    let mut changed = false;
    let mut skip = 0usize;
    for _ in 0..MAX_STRETCHES {
        eval.evaluate_points(&ctrl, ws);
        *evaluations += 1;
        eval.mark_collisions(ws);
        let n = ws.path.len();
        let src = ws.spline.source_indices().to_vec();
        if n < 8 || src.len() < 3 {
            break;
        }
        // Collided stretches as (first, last) sample indices, cyclic.
        let Some(start) = (0..n).find(|&k| !ws.hit[k]) else {
            break;
        };
        let mut runs = Vec::new();
        let mut k = 0;
        while k < n {
            let idx = (start + k) % n;
            if ws.hit[idx] {
                let first = idx;
                let mut len = 0;
                while k < n && ws.hit[(start + k) % n] {
                    k += 1;
                    len += 1;
                }
                runs.push((first, len));
            } else {
                k += 1;
            }
        }
        // Stretches closer than the back-off on both sides are one stretch: the entry of the
        // second would lie inside the first.
        let mut merged: Vec<(usize, usize)> = Vec::with_capacity(runs.len());
        for (f, l) in runs {
            if let Some(last) = merged.last_mut() {
                let gap = (f + n - (last.0 + last.1)) % n;
                if gap <= 2 * BACK_OFF + 1 {
                    last.1 += gap + l;
                    continue;
                }
            }
            merged.push((f, l));
        }
        if merged.len() > 1 {
            let (lf, ll) = merged[merged.len() - 1];
            let gap = (merged[0].0 + n - (lf + ll)) % n;
            if gap <= 2 * BACK_OFF + 1 {
                merged[0] = (lf, ll + gap + merged[0].1);
                merged.pop();
            }
        }
        let runs = merged;
        if runs.iter().map(|r| r.1).sum::<usize>() + 2 * BACK_OFF + 2 > n {
            break;
        }
        let Some(&(first, len)) = runs.get(skip) else {
            break;
        };
        let entry = (first + n - BACK_OFF) % n;
        let exit = (first + len - 1 + BACK_OFF + 1) % n;
        let (pe, px) = (src[ws.piece[entry] as usize], src[ws.piece[exit] as usize]);
        let m = ctrl.len();
        // Control points between entry and exit along the path: pe+1 ..= px (cyclic).
        let between = (px + m - pe) % m;
        if between + 2 >= m {
            skip += 1;
            continue;
        }
        let (ep, xp) = (ws.path[entry], ws.path[exit]);
        let mut goals = vec![(ep, None)];
        for d in 1..=between {
            let j = (pe + d) % m;
            if let Some(c) = centres[j] {
                goals.push((ctrl[j], Some(c)));
            }
        }
        goals.push((xp, None));
        // Route between consecutive goals.
        let mut pts: Vec<[f64; 2]> = Vec::new();
        let mut new_centres: Vec<Option<T>> = Vec::new();
        let mut failed = false;
        let mut cells = Vec::with_capacity(goals.len());
        for (g, c) in &goals {
            // An anchored point may move within its disk around the checkpoint; the entry and
            // exit (on the old path) move as little as the safe cells allow.
            let around = c.map(&anchor_pos);
            let found = match c {
                Some(_) => map.nearest_ok(around.unwrap_or(*g), anchor_radius),
                None => [2.0, 4.0, 8.0]
                    .iter()
                    .find_map(|r| map.nearest_ok(*g, r * grid.step())),
            };
            match found {
                Some(k) => cells.push(k),
                None => {
                    failed = true;
                    break;
                }
            }
        }
        if !failed {
            for w in 0..goals.len() - 1 {
                let Some(route) = map.route(cells[w], cells[w + 1]) else {
                    failed = true;
                    break;
                };
                let (nx, _) = grid.dims();
                let mut line: Vec<[f64; 2]> =
                    route.iter().map(|&k| grid.centre(k % nx, k / nx)).collect();
                // Keep the goals themselves (entry/exit lie on the old, safe path).
                if goals[w].1.is_none() {
                    line[0] = goals[w].0;
                }
                if w + 2 == goals.len() {
                    *line.last_mut().unwrap() = goals[w + 1].0;
                }
                let tight = map.taut(&line, max_len);
                for (q, p) in tight.iter().enumerate() {
                    if q == 0 && w > 0 {
                        continue; // the previous leg's end
                    }
                    pts.push(*p);
                    let is_goal_end = q == tight.len() - 1;
                    let anchor = if q == 0 {
                        goals[w].1
                    } else if is_goal_end {
                        goals[w + 1].1
                    } else {
                        None
                    };
                    new_centres.push(anchor);
                }
            }
        }
        if failed || pts.len() < 2 {
            skip += 1;
            continue;
        }
        // Rebuild: ctrl[..=pe], detour points, ctrl[px+1..] (cyclic, by rotation to pe = 0).
        let rot: Vec<usize> = (0..m).map(|d| (pe + d) % m).collect();
        let mut nc = vec![ctrl[rot[0]]];
        let mut ncent = vec![centres[rot[0]]];
        nc.extend_from_slice(&pts);
        ncent.extend_from_slice(&new_centres);
        for &j in &rot[between + 1..] {
            nc.push(ctrl[j]);
            ncent.push(centres[j]);
        }
        ctrl = nc;
        centres = ncent;
        changed = true;
    }
    changed.then_some((ctrl, centres))
}
