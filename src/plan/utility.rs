//! The penalty utility `f = sum a_i f_i` (paper section 2.7, eqs. 18-23) and its allocation-free
//! evaluation.
//!
//! * `f1` (eq. 19): length of the discretised closed path (all points at the altitude AL, so the
//!   vertical terms vanish).
//! * `f2` (eq. 20): number of checkpoints whose closest distance to the path exceeds `Rc`.
//! * `f3` (eq. 21): the sum of those closest distances.
//! * `f4` (eq. 22): number of path points with `AL - terrain < Sd` (a point outside the terrain or
//!   over a void counts as collided: it cannot be shown safe). In the default (conservative)
//!   mode, beyond the paper, a path point counts as collided when the ground anywhere along the
//!   piece of path from it to the next point comes within `Sd` of AL, judged by
//!   [`Terrain::max_height_on_segment`] (for a DEM: the highest post of every cell crossed),
//!   which is the rule the mission build and `terraplan check` apply to the flown legs. Point
//!   samples alone miss ridges between samples on coarse DEMs.
//!   Default mode also merges the control points into the samples ([`Evaluator::knots`]):
//!   the samples are then the finished path's own points ([`Evaluator::finished_path`]), so
//!   `f4` judges exactly the segments the plan reports and flies (issue #13: the finished
//!   path used to merge the control points after the judgement, and its segments through
//!   them could graze a wall `f4` never saw). Paper mode keeps eq. 22's `dn` points.
//! * `f5` (eq. 23): number of control points where the control polygon turns sharper than
//!   `theta_S`, i.e. where the angle between the segments to the previous and the next control
//!   point is below `theta_S` (a straight pass is 180 degrees). The polygon is closed, so every
//!   control point has a turn; default mode counts all `n`, paper mode eq. 23's `n - 1`
//!   (i = 1..nT-1, reading nT as the number of control points, 40 for GA_2; the closing turn
//!   at the start point is left out).

use crate::terrain::{Rect, Terrain};

pub use super::cache::{CellMaxGrid, GridCache, Heights, SafeCache};
use super::spline::{next, prev, ClosedSpline};
use super::Utility;

/// Samples per bounding box used to prune checkpoint-distance queries.
const CHUNK: usize = 16;
/// Boxes per super-box (the second pruning level).
const SUPER: usize = 8;
const EMPTY_BOX: [f64; 4] = [
    f64::INFINITY,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::NEG_INFINITY,
];

/// Grow the box to hold `p` (a NaN coordinate is ignored, as by `f64::min`; written as
/// comparisons so that each is one instruction).
#[inline]
fn grow(bb: &mut [f64; 4], p: [f64; 2]) {
    bb[0] = if p[0] < bb[0] { p[0] } else { bb[0] };
    bb[1] = if p[1] < bb[1] { p[1] } else { bb[1] };
    bb[2] = if p[0] > bb[2] { p[0] } else { bb[2] };
    bb[3] = if p[1] > bb[3] { p[1] } else { bb[3] };
}

#[inline]
fn merge(bb: &mut [f64; 4], o: &[f64; 4]) {
    bb[0] = bb[0].min(o[0]);
    bb[1] = bb[1].min(o[1]);
    bb[2] = bb[2].max(o[2]);
    bb[3] = bb[3].max(o[3]);
}

#[inline]
fn collided(h: Option<f64>, limit: f64) -> bool {
    match h {
        Some(h) => h > limit || h.is_nan(),
        None => true,
    }
}
/// Upper bound on the number of path samples of one evaluation (a guard against absurd paths).
pub const MAX_SAMPLES: usize = 400_000;

/// How the closed spline is discretised (eq. 19's `dn`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sampling {
    /// A fixed number of points `dn`, equally spaced in arc length.
    Points(usize),
    /// Points equally spaced in arc length, at most this far apart (local units).
    Spacing(f64),
    /// Spacing of half a terrain cell (`Terrain::cell_size() / 2`), the DEM check resolution.
    HalfCell,
}

/// Everything an evaluation needs that does not change during a run.
pub struct Evaluator<'a> {
    /// Heights used for `f4`.
    pub heights: Heights<'a>,
    /// Normalisation box (the terrain bounds).
    pub bounds: Rect,
    /// Checkpoints, local coordinates.
    pub checkpoints: Vec<[f64; 2]>,
    /// Weights a1..a5, with a1 and a3 already divided by the length unit.
    pub weights: [f64; 5],
    /// Camera radius Rc.
    pub radius: f64,
    /// Altitude limit AL.
    pub ceiling: f64,
    /// Safe distance Sd.
    pub clearance: f64,
    /// cos(theta_S).
    pub cos_turn: f64,
    /// First control point whose turn `f5` counts: 0 (every turn of the closed polygon,
    /// default mode) or 1 (paper mode: eq. 23 sums `n - 1` turns, i = 1..n-1, the turns at
    /// control points 2..n, leaving out the closing turn at the start point).
    pub turns_from: usize,
    /// Discretisation (resolved: `HalfCell` is turned into a spacing).
    pub sampling: Sampling,
    /// Whether the control points are merged into the samples (default mode): the samples are
    /// then the finished path's own points ([`Evaluator::finished_path`]), so `f4` judges
    /// exactly the segments the plan reports and flies. Off in paper mode (eq. 22 judges the
    /// `dn` points of eq. 19's discretisation).
    pub knots: bool,
    /// The detour repair's safe cells, built on first use and then shared by every run on
    /// this evaluator.
    pub safe: SafeCache,
    /// Cell maxima computed once over a larger region (a sortie plan's whole area), which this
    /// evaluator's caches and the ordering's safe-cell map are cut from where they can be
    /// ([`super::cache::CellMaxLattice`]).
    pub lattice: Option<&'a super::cache::CellMaxLattice>,
}

/// Per-thread scratch: the spline, its samples and pruning boxes. Reused between evaluations.
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    /// Control points of the last evaluation, local coordinates.
    pub ctrl: Vec<[f64; 2]>,
    /// The spline of the last evaluation.
    pub spline: ClosedSpline,
    /// Path samples of the last evaluation.
    pub path: Vec<[f64; 2]>,
    /// Spline piece of each sample.
    pub piece: Vec<u32>,
    /// Whether each sample is collided (eq. 22); filled by [`Evaluator::mark_collisions`].
    pub hit: Vec<bool>,
    /// Scratch for merging the control points into the samples.
    merged: Vec<[f64; 2]>,
    merged_piece: Vec<u32>,
    boxes: Vec<[f64; 4]>,
    supers: Vec<[f64; 4]>,
    marks: Vec<u32>,
    /// For each checkpoint, the control point found within Rc of it last time (where the next
    /// search looks first: in a population sharing a layout it is the same one).
    near_hint: Vec<u32>,
}

impl Evaluator<'_> {
    /// Map a genome (normalised `[u0, v0, u1, v1, ...]` in `[0, 1]` over the bounds) to local
    /// control points.
    pub fn denormalise(&self, genome: &[f64], out: &mut Vec<[f64; 2]>) {
        out.clear();
        let b = &self.bounds;
        for g in genome.chunks_exact(2) {
            out.push([b.x_min + g[0] * b.width(), b.y_min + g[1] * b.height()]);
        }
    }

    /// Map local points to a normalised genome.
    pub fn normalise(&self, pts: &[[f64; 2]]) -> Vec<f64> {
        let b = &self.bounds;
        let mut g = Vec::with_capacity(pts.len() * 2);
        for p in pts {
            g.push(((p[0] - b.x_min) / b.width()).clamp(0.0, 1.0));
            g.push(((p[1] - b.y_min) / b.height()).clamp(0.0, 1.0));
        }
        g
    }

    /// Fill `ws.hit` for the samples of the last evaluation (which path points are collided).
    pub fn mark_collisions(&self, ws: &mut Workspace) {
        let limit = self.ceiling - self.clearance;
        ws.hit.clear();
        let n = ws.path.len();
        for k in 0..n {
            let (a, b) = (ws.path[k], ws.path[(k + 1) % n]);
            ws.hit
                .push(collided(self.heights.piece_height(a, b), limit));
        }
    }

    /// Whether every point of `path` clears `AL - Sd` on `terrain` itself (no height above it,
    /// no void: eq. 22's rule, on the terrain rather than a cache). When the height cache is the
    /// terrain, stretches of `CHUNK` points over blocks below the limit pass at once.
    pub fn clear_on_terrain(&self, terrain: &dyn Terrain, path: &[[f64; 2]]) -> bool {
        let limit = self.ceiling - self.clearance;
        let screen = match &self.heights {
            Heights::Grid(g) if g.exact => Some(g),
            _ => None,
        };
        path.chunks(CHUNK).all(|chunk| {
            if let Some(g) = screen {
                let mut bb = EMPTY_BOX;
                for &p in chunk {
                    grow(&mut bb, p);
                }
                if g.box_max(&bb) <= limit {
                    return true;
                }
            }
            chunk
                .iter()
                .all(|p| !collided(terrain.height(p[0], p[1]), limit))
        })
    }

    /// Evaluate a normalised genome. Draws no random numbers.
    pub fn evaluate(&self, genome: &[f64], ws: &mut Workspace) -> Utility {
        let mut ctrl = std::mem::take(&mut ws.ctrl);
        self.denormalise(genome, &mut ctrl);
        let u = self.evaluate_points(&ctrl, ws);
        ws.ctrl = ctrl;
        u
    }

    /// Discretise `ws.spline` into `ws.path` / `ws.piece` as the utility judges it: eq. 19's
    /// samples, with the control points merged in when [`Evaluator::knots`] is set.
    pub fn discretise(&self, ws: &mut Workspace) {
        let len = ws.spline.length();
        let count = match self.sampling {
            Sampling::Points(n) => n,
            Sampling::Spacing(s) if s.is_finite() && s > 0.0 => (len / s).ceil() as usize,
            // Resolved to a spacing when the evaluator is built; a fixed count otherwise.
            _ => 1000,
        }
        .clamp(3, MAX_SAMPLES);
        ws.path.clear();
        ws.path.resize(count, [0.0; 2]);
        ws.piece.clear();
        ws.piece.resize(count, 0);
        ws.hit.clear();
        ws.spline
            .sample_into(count, &mut ws.marks, &mut ws.path, &mut ws.piece);
        if self.knots {
            merge_knots(ws);
        }
    }

    /// The path a plan reports, flies and checks, in default mode: the samples `f4` judged
    /// ([`Evaluator::discretise`] of `ws.spline`, control points merged), with any segment
    /// longer than `max_step` split into equal parts along itself. The split points lie on the
    /// judged segments, so the polyline is the same one and every one of its pieces lies
    /// within a segment `f4` cleared. Leaves `ws.path` as the judged samples.
    pub fn finished_path(&self, ws: &mut Workspace, max_step: f64) -> Vec<[f64; 2]> {
        self.discretise(ws);
        split_long(&ws.path, max_step)
    }

    /// Evaluate control points given in local coordinates (closed curve in this order).
    pub fn evaluate_points(&self, ctrl: &[[f64; 2]], ws: &mut Workspace) -> Utility {
        ws.spline.rebuild(ctrl);
        self.discretise(ws);
        let n = ws.path.len();
        // eq. 19 (length of the discretised closed curve) and the pruning boxes, in one pass.
        let mut f1 = 0.0;
        ws.boxes.clear();
        ws.supers.clear();
        let mut sup = EMPTY_BOX;
        for k in (0..n).step_by(CHUNK) {
            let end = (k + CHUNK).min(n);
            let mut bb = EMPTY_BOX;
            let mut a = ws.path[k];
            grow(&mut bb, a);
            for j in k + 1..=end {
                let b = ws.path[if j == n { 0 } else { j }];
                f1 += ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
                grow(&mut bb, b);
                a = b;
            }
            ws.boxes.push(bb);
            merge(&mut sup, &bb);
            if ws.boxes.len() % SUPER == 0 {
                ws.supers.push(sup);
                sup = EMPTY_BOX;
            }
        }
        if ws.boxes.len() % SUPER != 0 {
            ws.supers.push(sup);
        }
        // eq. 22: collided when AL - h < Sd (or no height at all).
        let limit = self.ceiling - self.clearance;
        let mut f4 = 0usize;
        match &self.heights {
            Heights::Grid(g) => {
                for r in unscreened(&ws.boxes, n, |bb| g.box_max(bb) <= limit) {
                    for p in &ws.path[r] {
                        f4 += collided(g.height(p[0], p[1]), limit) as usize;
                    }
                }
            }
            Heights::Direct(t) => {
                for p in &ws.path {
                    f4 += collided(t.height(p[0], p[1]), limit) as usize;
                }
            }
            Heights::CellMax(g) | Heights::Screened(g, _) => {
                // With walls, a piece the cache cells cannot clear is judged exactly.
                let exact = match &self.heights {
                    Heights::Screened(_, t) => Some(*t),
                    _ => None,
                };
                for r in unscreened(&ws.boxes, n, |bb| g.box_max(bb) <= limit) {
                    let mut a = g.cell(ws.path[r.start]);
                    for k in r {
                        let kn = next(k, n);
                        let b = g.cell(ws.path[kn]);
                        // The cache cells bound the piece's ground from above (voids read
                        // +infinity, above any limit): at or below the limit, so is the
                        // exact answer. A piece between neighbouring cells whose 3 x 3 is low
                        // is cleared without the walk.
                        let cached = match (a, b) {
                            (Some(ca), Some(cb)) if g.near_max(ca, cb) <= limit => limit,
                            (Some(ca), Some(cb)) => g.walk_max(ws.path[k], ws.path[kn], ca, cb),
                            _ => f64::INFINITY,
                        };
                        f4 += (cached > limit
                            && exact.is_none_or(|t| {
                                t.rises_above_on_segment(ws.path[k], ws.path[kn], limit)
                            })) as usize;
                        a = b;
                    }
                }
            }
            h => {
                for k in 0..n {
                    let (a, b) = (ws.path[k], ws.path[(k + 1) % n]);
                    f4 += collided(h.piece_height(a, b), limit) as usize;
                }
            }
        }
        // eqs. 20-21.
        let mut f2 = 0usize;
        let mut f3 = 0.0;
        let visited2 = self.radius * self.radius;
        ws.near_hint.resize(self.checkpoints.len(), 0);
        for (i, &c) in self.checkpoints.iter().enumerate() {
            // Only distances beyond Rc count, so the search may stop at any point within Rc.
            let d = closest_distance(
                c,
                &ws.path,
                &ws.boxes,
                &ws.supers,
                ctrl,
                visited2,
                &mut ws.near_hint[i],
            );
            if d > self.radius {
                f2 += 1;
                f3 += d;
            }
        }
        // eq. 23 on the distinct control points (paper mode: i = 1..n-1, see `turns_from`).
        let f5 = sharp_turns_from(ws.spline.points(), self.cos_turn, self.turns_from);
        let terms = [f1, f2 as f64, f3, f4 as f64, f5 as f64];
        let f: f64 = terms.iter().zip(&self.weights).map(|(t, a)| t * a).sum();
        Utility {
            f,
            f1,
            f2,
            f3,
            f4,
            f5: terms[4],
            fitness: if f > 0.0 { 1.0 / f } else { f64::INFINITY },
        }
    }
}

/// Merge the spline's control points (knots) into `ws.path` / `ws.piece`: knot `i` starts
/// piece `i`, so it goes before the first sample of piece `i` or later (and is left out when
/// that sample is the knot itself).
fn merge_knots(ws: &mut Workspace) {
    let pts = ws.spline.points();
    let m = pts.len();
    let mut out = std::mem::take(&mut ws.merged);
    let mut out_piece = std::mem::take(&mut ws.merged_piece);
    out.clear();
    out_piece.clear();
    let mut knot = 0;
    for (&p, &pc) in ws.path.iter().zip(&ws.piece) {
        while knot < m && knot <= pc as usize {
            // The same bits: the sample is the knot itself.
            let same = p[0].to_bits() == pts[knot][0].to_bits()
                && p[1].to_bits() == pts[knot][1].to_bits();
            if knot != pc as usize || !same {
                out.push(pts[knot]);
                out_piece.push(knot as u32);
            }
            knot += 1;
        }
        out.push(p);
        out_piece.push(pc);
    }
    for (k, &p) in pts.iter().enumerate().skip(knot) {
        out.push(p);
        out_piece.push(k as u32);
    }
    ws.merged = std::mem::replace(&mut ws.path, out);
    ws.merged_piece = std::mem::replace(&mut ws.piece, out_piece);
}

/// The closed polyline `path` with every segment (the closing one included) longer than
/// `max_step` split into equal parts along itself; the last point does not repeat the first.
pub fn split_long(path: &[[f64; 2]], max_step: f64) -> Vec<[f64; 2]> {
    let n = path.len();
    let mut out = Vec::with_capacity(n + n / 8);
    for (k, &a) in path.iter().enumerate() {
        let b = path[next(k, n)];
        out.push(a);
        let d = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        if max_step > 0.0 && d > max_step {
            let parts = ((d / max_step).ceil() as usize).min(MAX_SAMPLES);
            for j in 1..parts {
                let t = j as f64 / parts as f64;
                out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
            }
        }
    }
    out
}

/// The sample ranges of the `CHUNK`-sample stretches (of `n` samples, boxed by `boxes`) whose
/// box `clear` cannot clear: only their samples need judging one by one.
fn unscreened<'b>(
    boxes: &'b [[f64; 4]],
    n: usize,
    clear: impl Fn(&[f64; 4]) -> bool + 'b,
) -> impl Iterator<Item = std::ops::Range<usize>> + 'b {
    boxes
        .iter()
        .enumerate()
        .filter(move |(_, bb)| !clear(bb))
        .map(move |(c, _)| c * CHUNK..((c + 1) * CHUNK).min(n))
}

/// Number of control points where the closed control polygon's angle is below theta_S
/// (`cos(angle) > cos(theta_S)`); eq. 23.
pub fn sharp_turns(pts: &[[f64; 2]], cos_turn: f64) -> usize {
    sharp_turns_from(pts, cos_turn, 0)
}

/// [`sharp_turns`] counting only the turns at control points `first..n` (0-based): with
/// `first = 1`, eq. 23's `n - 1` terms (the closing turn at the start point left out).
pub fn sharp_turns_from(pts: &[[f64; 2]], cos_turn: f64, first: usize) -> usize {
    let n = pts.len();
    if n < 3 {
        return 0;
    }
    let mut count = 0;
    for i in first.min(n)..n {
        let p = pts[prev(i, n)];
        let c = pts[i];
        let q = pts[next(i, n)];
        let a = [p[0] - c[0], p[1] - c[1]];
        let b = [q[0] - c[0], q[1] - c[1]];
        let na = (a[0] * a[0] + a[1] * a[1]).sqrt();
        let nb = (b[0] * b[0] + b[1] * b[1]).sqrt();
        if na > 0.0 && nb > 0.0 {
            let cos = (a[0] * b[0] + a[1] * b[1]) / (na * nb);
            if cos > cos_turn {
                count += 1;
            }
        }
    }
    count
}

/// Squared distance from `c` to the segment `a -> b`.
#[inline]
pub fn seg_dist2(c: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (vx, vy) = (b[0] - a[0], b[1] - a[1]);
    let (wx, wy) = (c[0] - a[0], c[1] - a[1]);
    let l2 = vx * vx + vy * vy;
    let t = if l2 > 0.0 {
        ((wx * vx + wy * vy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (dx, dy) = (wx - t * vx, wy - t * vy);
    dx * dx + dy * dy
}

#[inline]
fn box_dist2(c: [f64; 2], bb: &[f64; 4]) -> f64 {
    let dx = (bb[0] - c[0]).max(0.0).max(c[0] - bb[2]);
    let dy = (bb[1] - c[1]).max(0.0).max(c[1] - bb[3]);
    dx * dx + dy * dy
}

fn chunk_dist2(c: [f64; 2], path: &[[f64; 2]], chunk: usize) -> f64 {
    let n = path.len();
    let start = chunk * CHUNK;
    let end = (start + CHUNK).min(n);
    let mut best = f64::INFINITY;
    // The pieces start..end-1 have both ends in the slice; the chunk's last piece may be the
    // closing one (back to sample 0).
    for w in path[start..end].windows(2) {
        best = best.min(seg_dist2(c, w[0], w[1]));
    }
    let last = end - 1;
    best.min(seg_dist2(c, path[last], path[next(last, n)]))
}

/// Closest distance from `c` to the closed polyline `path` and the points `on_path` (the
/// control points, which lie on the curve; they give the first upper bound), pruned with two
/// levels of boxes.
///
/// The search stops as soon as it has found a point within `sqrt(enough2)`: the result is
/// exact when it is larger than that, and some distance at most that otherwise (pass 0 for
/// the exact distance everywhere). `hint` is the index of the point of `on_path` to try first,
/// updated to the one that ended the search.
pub fn closest_distance(
    c: [f64; 2],
    path: &[[f64; 2]],
    boxes: &[[f64; 4]],
    supers: &[[f64; 4]],
    on_path: &[[f64; 2]],
    enough2: f64,
    hint: &mut u32,
) -> f64 {
    if path.len() == 1 {
        return ((c[0] - path[0][0]).powi(2) + (c[1] - path[0][1]).powi(2)).sqrt();
    }
    let d2 = |q: &[f64; 2]| (c[0] - q[0]).powi(2) + (c[1] - q[1]).powi(2);
    // The point found last time first. Any point within `enough` ends the search, and the
    // minimum over all of them does not depend on the order: the answer is the same.
    let mut best = on_path.get(*hint as usize).map_or(f64::INFINITY, d2);
    if best <= enough2 {
        return best.sqrt();
    }
    for (k, q) in on_path.iter().enumerate() {
        best = best.min(d2(q));
        if best <= enough2 {
            *hint = k as u32;
            return best.sqrt();
        }
    }
    for (s, sb) in supers.iter().enumerate() {
        if box_dist2(c, sb) >= best {
            continue;
        }
        let end = ((s + 1) * SUPER).min(boxes.len());
        for (k, bb) in boxes.iter().enumerate().take(end).skip(s * SUPER) {
            if box_dist2(c, bb) < best {
                best = best.min(chunk_dist2(c, path, k));
                if best <= enough2 {
                    return best.sqrt();
                }
            }
        }
    }
    best.sqrt()
}
