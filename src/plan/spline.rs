//! Closed (periodic) cubic spline through control points, as MATLAB `cscvn` builds it for a
//! closed curve (paper section 2.3, eqs. 5-11).
//!
//! * Consecutive duplicate points are removed (also the last one when it equals the first), as
//!   `cscvn` does, so every knot step is positive.
//! * Knots are centripetal: the parameter step between consecutive points is the square root of
//!   their chord length (`cscvn`: `t = cumsum([0; (sum(diff(p).^2,2)).^(1/4)])`).
//! * End conditions are periodic (value, first and second derivative match at the seam). The
//!   paper's eq. 11 is the uniform-knot form of this cyclic system; with centripetal knots the
//!   system for the second derivatives `M_i` is
//!   `h_{i-1} M_{i-1} + 2 (h_{i-1} + h_i) M_i + h_i M_{i+1} = 6 (Δ_i - Δ_{i-1})`, `Δ_i = (y_{i+1} - y_i) / h_i`,
//!   with indices taken cyclically. It is solved per coordinate with the cyclic Thomas algorithm
//!   (Sherman-Morrison), in O(n) and without allocating once the buffers have grown.
//!
//! [`ClosedSpline::sample_arc_length`] discretises the curve into points equally spaced in arc
//! length (the paper's `dn` discretisation, eq. 19).

/// Gauss-Legendre nodes on [0, 1] (3 points) and their weights.
const GL_NODES: [f64; 3] = [0.112_701_665_379_258_3, 0.5, 0.887_298_334_620_741_7];
const GL_WEIGHTS: [f64; 3] = [5.0 / 18.0, 8.0 / 18.0, 5.0 / 18.0];
/// Arc-length table resolution: sub-intervals per spline piece.
const SUBDIV: usize = 4;

/// A closed cubic spline in the plane with reusable buffers.
///
/// Piece `i` covers the parameter interval `[t_i, t_i + h_i]` and is, in the local parameter
/// `u = t - t_i`, `p(u) = a_i + b_i u + c_i u^2 + d_i u^3` (eq. 5, per coordinate).
#[derive(Debug, Clone, Default)]
pub struct ClosedSpline {
    /// Distinct control points in order (consecutive duplicates removed).
    pts: Vec<[f64; 2]>,
    /// For each kept point, the index of the input point it came from.
    src: Vec<usize>,
    /// Knot steps h_i (piece i goes from point i to point i+1 mod n).
    h: Vec<f64>,
    /// Knot values t_i.
    t: Vec<f64>,
    /// Coefficients per piece: [bx, cx, dx, by, cy, dy].
    coef: Vec<[f64; 6]>,
    // scratch for the cyclic solve
    diag: Vec<f64>,
    cp: Vec<f64>,
    rx: Vec<f64>,
    ry: Vec<f64>,
    z: Vec<f64>,
    /// Total arc length (0 for fewer than two distinct points).
    total: f64,
    /// Per sub-interval (`SUBDIV` per piece), what the arc-length inversion needs:
    /// `[s0, 1 / length, m0, m1]`, the arc length at its start and the Hermite end slopes of
    /// `u(s)` (all but `s0` 0 when the sub-interval has no length).
    sub: Vec<[f64; 4]>,
}

/// One evaluated spline sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SplinePoint {
    /// Position.
    pub p: [f64; 2],
    /// Spline piece the sample lies on (index into [`ClosedSpline::points`]).
    pub piece: usize,
    /// Global curve parameter of the sample.
    pub t: f64,
}

impl ClosedSpline {
    /// Build a spline through `points` (closed: the curve returns to the first point).
    pub fn new(points: &[[f64; 2]]) -> Self {
        let mut s = ClosedSpline::default();
        s.rebuild(points);
        s
    }

    /// Rebuild in place through new control points, reusing the buffers.
    pub fn rebuild(&mut self, points: &[[f64; 2]]) {
        self.pts.clear();
        self.src.clear();
        for (k, &p) in points.iter().enumerate() {
            if self.pts.last().is_some_and(|q| same(*q, p)) {
                continue;
            }
            self.pts.push(p);
            self.src.push(k);
        }
        while self.pts.len() > 1 && same(self.pts[0], *self.pts.last().expect("len > 1")) {
            self.pts.pop();
            self.src.pop();
        }
        let n = self.pts.len();
        self.h.clear();
        self.t.clear();
        self.coef.clear();
        self.total = 0.0;
        self.sub.clear();
        if n < 2 {
            return;
        }
        let mut t = 0.0;
        for i in 0..n {
            let a = self.pts[i];
            let b = self.pts[next(i, n)];
            let chord = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
            let hi = chord.sqrt();
            self.t.push(t);
            self.h.push(hi);
            t += hi;
        }
        self.solve();
        self.build_arc_table();
    }

    /// Solve the periodic system for the second derivatives and store the coefficients.
    fn solve(&mut self) {
        let n = self.pts.len();
        resize(&mut self.rx, n);
        resize(&mut self.ry, n);
        for i in 0..n {
            let (ip, im) = (next(i, n), prev(i, n));
            let (h0, h1) = (self.h[im], self.h[i]);
            for c in 0..2 {
                let d1 = (self.pts[ip][c] - self.pts[i][c]) / h1;
                let d0 = (self.pts[i][c] - self.pts[im][c]) / h0;
                let r = 6.0 * (d1 - d0);
                if c == 0 {
                    self.rx[i] = r;
                } else {
                    self.ry[i] = r;
                }
            }
        }
        if n == 2 {
            // Both neighbours of each point are the other point: a 2x2 system.
            let s = self.h[0] + self.h[1];
            let (a, b) = (2.0 * s, s);
            let det = a * a - b * b;
            for r in [&mut self.rx, &mut self.ry] {
                let (r0, r1) = (r[0], r[1]);
                r[0] = (a * r0 - b * r1) / det;
                r[1] = (a * r1 - b * r0) / det;
            }
        } else {
            self.cyclic_solve();
        }
        // Coefficients per piece.
        for i in 0..n {
            let ip = next(i, n);
            let hi = self.h[i];
            let mut c6 = [0.0; 6];
            for (c, m) in [&self.rx, &self.ry].into_iter().enumerate() {
                let (m0, m1) = (m[i], m[ip]);
                let dy = self.pts[ip][c] - self.pts[i][c];
                c6[3 * c] = dy / hi - hi * (2.0 * m0 + m1) / 6.0;
                c6[3 * c + 1] = 0.5 * m0;
                c6[3 * c + 2] = (m1 - m0) / (6.0 * hi);
            }
            self.coef.push(c6);
        }
    }

    /// Cyclic tridiagonal solve (Sherman-Morrison) of the second-derivative system for both
    /// right-hand sides `rx`, `ry` in place.
    fn cyclic_solve(&mut self) {
        let n = self.pts.len();
        // Row i: sub = h[i-1], diag = 2(h[i-1]+h[i]), sup = h[i]; corners A[0][n-1] = h[n-1],
        // A[n-1][0] = h[n-1].
        let sub = |i: usize, h: &[f64]| h[prev(i, n)];
        let corner = self.h[n - 1];
        let gamma = -2.0 * (self.h[n - 1] + self.h[0]);
        resize(&mut self.diag, n);
        resize(&mut self.z, n);
        resize(&mut self.cp, n);
        for i in 0..n {
            self.diag[i] = 2.0 * (self.h[prev(i, n)] + self.h[i]);
        }
        self.diag[0] -= gamma;
        self.diag[n - 1] -= corner * corner / gamma;
        // u vector: u[0] = gamma, u[n-1] = corner.
        for v in self.z.iter_mut() {
            *v = 0.0;
        }
        self.z[0] = gamma;
        self.z[n - 1] = corner;
        // Forward elimination shared by the three right-hand sides (tridiagonal part: sub-diagonal
        // of row i is h[i-1] for i>=1, super-diagonal of row i is h[i] for i<n-1).
        let h = &self.h;
        self.cp[0] = h[0] / self.diag[0];
        let inv0 = 1.0 / self.diag[0];
        self.rx[0] *= inv0;
        self.ry[0] *= inv0;
        self.z[0] *= inv0;
        for i in 1..n {
            let a = sub(i, h);
            let m = 1.0 / (self.diag[i] - a * self.cp[i - 1]);
            self.cp[i] = if i < n - 1 { h[i] * m } else { 0.0 };
            self.rx[i] = (self.rx[i] - a * self.rx[i - 1]) * m;
            self.ry[i] = (self.ry[i] - a * self.ry[i - 1]) * m;
            self.z[i] = (self.z[i] - a * self.z[i - 1]) * m;
        }
        for i in (0..n - 1).rev() {
            let c = self.cp[i];
            self.rx[i] -= c * self.rx[i + 1];
            self.ry[i] -= c * self.ry[i + 1];
            self.z[i] -= c * self.z[i + 1];
        }
        // v = [1, 0, ..., 0, corner/gamma]
        let vz = self.z[0] + corner / gamma * self.z[n - 1];
        let fx = (self.rx[0] + corner / gamma * self.rx[n - 1]) / (1.0 + vz);
        let fy = (self.ry[0] + corner / gamma * self.ry[n - 1]) / (1.0 + vz);
        for i in 0..n {
            self.rx[i] -= fx * self.z[i];
            self.ry[i] -= fy * self.z[i];
        }
    }

    fn build_arc_table(&mut self) {
        let n = self.pts.len();
        let sub = &mut self.sub;
        sub.reserve(SUBDIV * n);
        let mut s = 0.0;
        for (&hi, c) in self.h.iter().zip(&self.coef) {
            let du = hi / SUBDIV as f64;
            // The speeds first (independent, so they pipeline): at the sub-interval ends and
            // at the Gauss nodes.
            let mut ends = [0.0; SUBDIV + 1];
            let mut nodes = [[0.0; 3]; SUBDIV];
            ends[0] = speed(c, 0.0);
            for k in 0..SUBDIV {
                let u0 = k as f64 * du;
                for (v, x) in nodes[k].iter_mut().zip(GL_NODES) {
                    *v = speed(c, u0 + x * du);
                }
                ends[k + 1] = speed(c, u0 + du);
            }
            for k in 0..SUBDIV {
                let mut seg = 0.0;
                for (v, w) in nodes[k].iter().zip(GL_WEIGHTS) {
                    seg += w * v;
                }
                let ls = seg * du;
                let s0 = s;
                s += ls;
                let (v0, v1) = (ends[k], ends[k + 1]);
                // Slopes of u(s) in units of the sub-interval are 1/speed scaled by ls/du,
                // limited to [0, 3] (Fritsch-Carlson) so the interpolant stays monotone.
                // Unit slopes make the Hermite interpolant linear (a zero speed at an end).
                sub.push(if ls.is_nan() || ls <= 0.0 {
                    [s0, 0.0, 0.0, 0.0]
                } else if v0 > 0.0 && v1 > 0.0 {
                    [
                        s0,
                        1.0 / ls,
                        (ls / (v0 * du)).min(3.0),
                        (ls / (v1 * du)).min(3.0),
                    ]
                } else {
                    [s0, 1.0 / ls, 1.0, 1.0]
                });
            }
        }
        self.total = s;
    }

    /// Distinct control points in curve order.
    pub fn points(&self) -> &[[f64; 2]] {
        &self.pts
    }

    /// For each distinct control point, the index of the input point it came from.
    pub fn source_indices(&self) -> &[usize] {
        &self.src
    }

    /// Number of pieces (= distinct control points; 0 for a single point).
    pub fn pieces(&self) -> usize {
        self.coef.len()
    }

    /// Total parameter length (sum of knot steps).
    pub fn period(&self) -> f64 {
        self.h.iter().sum()
    }

    /// Knot value of control point `i`.
    pub fn knot(&self, i: usize) -> f64 {
        self.t[i]
    }

    /// Total arc length (Gauss-Legendre, 3 points on each quarter of every piece).
    pub fn length(&self) -> f64 {
        self.total
    }

    /// Position at global parameter `t` (taken modulo the period).
    pub fn eval(&self, t: f64) -> [f64; 2] {
        self.eval_derivs(t).0
    }

    /// Position, first and second derivative at global parameter `t` (modulo the period).
    pub fn eval_derivs(&self, t: f64) -> ([f64; 2], [f64; 2], [f64; 2]) {
        if self.coef.is_empty() {
            return (
                self.pts.first().copied().unwrap_or([0.0; 2]),
                [0.0; 2],
                [0.0; 2],
            );
        }
        let period = self.period();
        let t = t.rem_euclid(period);
        let i = match self.t.binary_search_by(|k| k.total_cmp(&t)) {
            Ok(i) => i,
            Err(i) => i.saturating_sub(1),
        }
        .min(self.coef.len() - 1);
        let u = t - self.t[i];
        let c = &self.coef[i];
        let a = self.pts[i];
        let p = [
            a[0] + u * (c[0] + u * (c[1] + u * c[2])),
            a[1] + u * (c[3] + u * (c[4] + u * c[5])),
        ];
        let d1 = [
            c[0] + u * (2.0 * c[1] + 3.0 * u * c[2]),
            c[3] + u * (2.0 * c[4] + 3.0 * u * c[5]),
        ];
        let d2 = [2.0 * c[1] + 6.0 * u * c[2], 2.0 * c[4] + 6.0 * u * c[5]];
        (p, d1, d2)
    }

    /// Position on piece `i` at local parameter `u` in `[0, h_i]`.
    #[inline]
    fn eval_piece(&self, i: usize, u: f64) -> [f64; 2] {
        let c = &self.coef[i];
        let a = self.pts[i];
        [
            a[0] + u * (c[0] + u * (c[1] + u * c[2])),
            a[1] + u * (c[3] + u * (c[4] + u * c[5])),
        ]
    }

    /// Discretise the closed curve into `count` points equally spaced in arc length, starting at
    /// the first control point; the last point does not repeat the first. Calls `out(k, point)`
    /// for each sample in order.
    pub fn sample_arc_length(&self, count: usize, mut out: impl FnMut(usize, SplinePoint)) {
        let mut marks = Vec::new();
        self.sample_with(count, &mut marks, |k, piece, u, p| {
            out(
                k,
                SplinePoint {
                    p,
                    piece,
                    t: self.t.get(piece).map_or(0.0, |t0| t0 + u),
                },
            )
        });
    }

    /// [`Self::sample_arc_length`] into slices of `count` positions and spline pieces, with a
    /// scratch buffer `marks` kept by the caller (no allocation once it has grown): the
    /// utility's hot path. Panics if a slice is shorter than `count`.
    pub fn sample_into(
        &self,
        count: usize,
        marks: &mut Vec<u32>,
        path: &mut [[f64; 2]],
        piece: &mut [u32],
    ) {
        let (path, piece) = (&mut path[..count], &mut piece[..count]);
        self.sample_with(count, marks, |k, i, _, p| {
            path[k] = p;
            piece[k] = i as u32;
        });
    }

    /// The arc-length discretisation: `out(k, piece, u, position)` for sample `k` at local
    /// parameter `u` of `piece`.
    ///
    /// Two passes, so the second has no data-dependent branch (a sub-interval holds only a
    /// few samples, and a loop over each mispredicts its exit): first each arc-length
    /// sub-interval end is placed among the samples (one multiplication), then the samples
    /// are computed, their sub-interval the running count of the ends passed.
    #[inline(always)]
    fn sample_with(
        &self,
        count: usize,
        marks: &mut Vec<u32>,
        mut out: impl FnMut(usize, usize, f64, [f64; 2]),
    ) {
        let total = self.length();
        if self.coef.is_empty() || !(total > 0.0 && total.is_finite()) {
            let p = self.pts.first().copied().unwrap_or([0.0; 2]);
            for k in 0..count {
                out(k, 0, 0.0, p);
            }
            return;
        }
        let ds = total / count as f64;
        self.sub_marks(count, ds, marks);
        let mut j = 0usize;
        // Four samples at a time, in three steps each over the four: the sub-interval
        // constants, the inversion, the points. One long dependency chain per sample keeps
        // the processor from overlapping more than a sample or two; side by side, the lanes'
        // chains overlap (the values are the same bits as one at a time).
        const L: usize = 4;
        let mut k0 = 0;
        while k0 < count {
            let lanes = L.min(count - k0);
            let mut piece = [0usize; L];
            let mut tau = [0.0f64; L];
            let mut abc = [[0.0f64; 4]; L];
            for l in 0..lanes {
                j += marks[k0 + l] as usize;
                piece[l] = j / SUBDIV;
                let [s0, inv_ls, m0, m1] = self.sub[j];
                let s = (k0 + l) as f64 * ds;
                tau[l] = ((s - s0) * inv_ls).clamp(0.0, 1.0);
                abc[l] = [
                    m0,
                    m1,
                    (j % SUBDIV) as f64,
                    self.h[piece[l]] * (1.0 / SUBDIV as f64),
                ];
            }
            let mut u = [0.0f64; L];
            for l in 0..lanes {
                // Invert s(u) on the sub-interval by cubic Hermite interpolation of u(s),
                // whose end slopes are 1/speed: fourth-order accurate, so samples are equally
                // spaced. A sub-interval without length has all constants 0: fraction 0.
                let ([m0, m1, u0, du], tau) = (abc[l], tau[l]);
                let (t2, t3) = (tau * tau, tau * tau * tau);
                let f = (t3 - 2.0 * t2 + tau) * m0 + (-2.0 * t3 + 3.0 * t2) + (t3 - t2) * m1;
                u[l] = (u0 + f.clamp(0.0, 1.0)) * du;
            }
            for l in 0..lanes {
                out(k0 + l, piece[l], u[l], self.eval_piece(piece[l], u[l]));
            }
            k0 += lanes;
        }
    }

    /// `marks[k]` = how many arc-length sub-interval ends sample `k` (at `s = k ds`) is the
    /// first to reach, so that the running sum of `marks[..=k]` is the sub-interval `j` of
    /// sample `k`: the first whose end `c_j` (the next one's start) has `s < c_j`, or the last
    /// one. Sample `k` is past end `c` exactly when `k >= e`, the first index with
    /// `k ds >= c`; so `j` counts the ends with `e <= k`. A NaN end (from a degenerate piece)
    /// is never passed, as a comparison with it is false.
    fn sub_marks(&self, count: usize, ds: f64, marks: &mut Vec<u32>) {
        marks.clear();
        marks.resize(count + 1, 0);
        let nsub = self.sub.len();
        let inv_ds = 1.0 / ds;
        for c in self.sub[1..nsub].iter().map(|v| v[0]) {
            let e = if c.is_nan() {
                count
            } else {
                // With q = c / ds computed as c * (1 / ds) (relative error below 3 ulp) and
                // truncated to t, the answer is t, t + 1 or t + 2: (t - 1) ds < c even after
                // rounding, (t + 2) ds >= c (for q below ~1e15). Two branch-free steps settle
                // it with the product the samples use (a `while` here becomes a slow vector
                // search).
                let mut e = ((c * inv_ds) as usize).min(count);
                for _ in 0..2 {
                    e += (e < count && (e as f64) * ds < c) as usize;
                }
                debug_assert!(e == count || e as f64 * ds >= c);
                debug_assert!(e == 0 || ((e - 1) as f64) * ds < c);
                e
            };
            marks[e] += 1;
        }
    }

    /// The closed curve as points at most `max_step` apart (chord), starting at the first
    /// control point; the last point does not repeat the first. Starts from the arc-length
    /// discretisation and bisects, in the curve parameter, any step that is still too long.
    pub fn sample_max_step(&self, max_step: f64, limit: usize) -> Vec<[f64; 2]> {
        let count = ((self.length() / max_step).ceil() as usize).clamp(3, limit.max(3));
        let base = self.sample_vec(count);
        let period = self.period();
        // Merge the control points (knots) into the samples, so the polyline passes through
        // every control point exactly, as the curve does.
        // (parameter, point, the piece the step that starts there lies on).
        let mut params: Vec<(f64, [f64; 2], usize)> = Vec::with_capacity(count + self.t.len());
        let mut knot = 0;
        for b in &base {
            while knot < self.t.len() && self.t[knot] < b.t {
                params.push((self.t[knot], self.pts[knot], knot));
                knot += 1;
            }
            if knot < self.t.len() && (self.t[knot] - b.t).abs() <= 0.0 {
                knot += 1;
            }
            params.push((b.t, b.p, b.piece));
        }
        while knot < self.t.len() {
            params.push((self.t[knot], self.pts[knot], knot));
            knot += 1;
        }
        let mut out = Vec::with_capacity(params.len() + params.len() / 8);
        for (k, &(at, ap, piece)) in params.iter().enumerate() {
            out.push(ap);
            let (bt, bp) = match params.get(k + 1) {
                Some(&(t, p, _)) => (t, p),
                None => (period, self.eval(0.0)),
            };
            let step = Step {
                piece,
                period,
                max: max_step,
            };
            self.refine(&step, at, ap, bt, bp, 40, &mut out);
            if out.len() > limit {
                break;
            }
        }
        out
    }

    /// Bisect the step from `(ta, pa)` to `(tb, pb)` until no chord is longer than
    /// `step.max`, pushing the points in between.
    #[allow(clippy::too_many_arguments)]
    fn refine(
        &self,
        step: &Step,
        ta: f64,
        pa: [f64; 2],
        tb: f64,
        pb: [f64; 2],
        depth: u32,
        out: &mut Vec<[f64; 2]>,
    ) {
        let d = ((pb[0] - pa[0]).powi(2) + (pb[1] - pa[1]).powi(2)).sqrt();
        if d <= step.max || depth == 0 || tb <= ta {
            return;
        }
        let tm = 0.5 * (ta + tb);
        let pm = self.eval_on(step, tm);
        self.refine(step, ta, pa, tm, pm, depth - 1, out);
        out.push(pm);
        self.refine(step, tm, pm, tb, pb, depth - 1, out);
    }

    /// [`Self::eval`] at `t`, on the step's piece when `t` lies in it (where `eval`'s search
    /// would find it: the same bits without the search), else by `eval`.
    #[inline]
    fn eval_on(&self, step: &Step, t: f64) -> [f64; 2] {
        let i = step.piece;
        let end = match self.t.get(i + 1) {
            Some(&e) => e,
            None => step.period,
        };
        if i < self.coef.len() && self.t[i] <= t && t < end {
            self.eval_piece(i, t - self.t[i])
        } else {
            self.eval(t)
        }
    }

    /// Convenience: the arc-length discretisation as a vector.
    pub fn sample_vec(&self, count: usize) -> Vec<SplinePoint> {
        let mut v = Vec::with_capacity(count);
        self.sample_arc_length(count, |_, p| v.push(p));
        v
    }
}

/// What [`ClosedSpline::refine`] needs of its step besides the ends.
struct Step {
    /// The spline piece the step lies on.
    piece: usize,
    /// The curve's period.
    period: f64,
    /// The longest chord allowed.
    max: f64,
}

fn same(a: [f64; 2], b: [f64; 2]) -> bool {
    (a[0] - b[0]).abs() <= 0.0 && (a[1] - b[1]).abs() <= 0.0
}

/// Speed `|p'(u)|` of the piece with coefficients `c` at local parameter `u`.
#[inline(always)]
fn speed(c: &[f64; 6], u: f64) -> f64 {
    let dx = c[0] + u * (2.0 * c[1] + 3.0 * u * c[2]);
    let dy = c[3] + u * (2.0 * c[4] + 3.0 * u * c[5]);
    (dx * dx + dy * dy).sqrt()
}

/// `(i + 1) % n` for `i < n`, without the division.
#[inline]
pub(crate) fn next(i: usize, n: usize) -> usize {
    if i + 1 == n {
        0
    } else {
        i + 1
    }
}

/// `(i + n - 1) % n` for `i < n`, without the division.
#[inline]
pub(crate) fn prev(i: usize, n: usize) -> usize {
    if i == 0 {
        n - 1
    } else {
        i - 1
    }
}

fn resize(v: &mut Vec<f64>, n: usize) {
    v.clear();
    v.resize(n, 0.0);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pts() -> Vec<[f64; 2]> {
        vec![
            [0.0, 0.0],
            [4.0, 0.5],
            [6.0, 3.0],
            [5.0, 6.0],
            [1.0, 5.0],
            [-1.0, 2.0],
        ]
    }

    #[test]
    fn interpolates_control_points() {
        let s = ClosedSpline::new(&pts());
        for (i, p) in pts().iter().enumerate() {
            let q = s.eval(s.knot(i));
            assert!((q[0] - p[0]).abs() < 1e-9 && (q[1] - p[1]).abs() < 1e-9);
        }
    }

    #[test]
    fn duplicates_removed() {
        let mut p = pts();
        p.insert(2, p[1]);
        p.push(p[0]);
        let s = ClosedSpline::new(&p);
        assert_eq!(s.points().len(), 6);
        assert_eq!(s.source_indices(), &[0, 1, 3, 4, 5, 6]);
    }

    #[test]
    fn arc_samples_equally_spaced() {
        let s = ClosedSpline::new(&pts());
        let v = s.sample_vec(400);
        let ds = s.length() / 400.0;
        for w in v.windows(2) {
            let d = ((w[1].p[0] - w[0].p[0]).powi(2) + (w[1].p[1] - w[0].p[1]).powi(2)).sqrt();
            assert!((d - ds).abs() < 0.01 * ds, "{d} vs {ds}");
        }
    }

    /// The sampler as a plain scan: sub-interval after sub-interval, the samples before its
    /// end (the first implementation; the branch-free one must give the same bits).
    fn scan_samples(s: &ClosedSpline, count: usize) -> Vec<([f64; 2], usize)> {
        let ds = s.length() / count as f64;
        let nsub = s.sub.len();
        let mut v = Vec::new();
        let mut k = 0;
        for j in 0..nsub {
            let s_end = if j + 1 == nsub {
                f64::INFINITY
            } else {
                s.sub[j + 1][0]
            };
            let piece = j / SUBDIV;
            let [s0, inv_ls, m0, m1] = s.sub[j];
            let du = s.h[piece] * (1.0 / SUBDIV as f64);
            while k < count && (k as f64 * ds) < s_end {
                let frac = if inv_ls > 0.0 {
                    let tau = ((k as f64 * ds - s0) * inv_ls).clamp(0.0, 1.0);
                    let (t2, t3) = (tau * tau, tau * tau * tau);
                    let f = (t3 - 2.0 * t2 + tau) * m0 + (-2.0 * t3 + 3.0 * t2) + (t3 - t2) * m1;
                    f.clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let u = ((j % SUBDIV) as f64 + frac) * du;
                v.push((s.eval_piece(piece, u), piece));
                k += 1;
            }
        }
        v
    }

    /// A random closed polygon: a count in `n`, coordinates up to `10^k` for `k` in `scale`,
    /// and with `coincide` (and at least 4 points) the second point a hair from the first.
    pub(super) fn awkward_points(
        rng: &mut rand_pcg::Pcg64,
        n: std::ops::Range<usize>,
        scale: std::ops::Range<i32>,
        coincide: bool,
    ) -> Vec<[f64; 2]> {
        use rand::Rng;
        let n = rng.random_range(n);
        let scale = 10f64.powi(rng.random_range(scale));
        let mut p: Vec<[f64; 2]> = (0..n)
            .map(|_| [rng.random::<f64>() * scale, rng.random::<f64>() * scale])
            .collect();
        if coincide && n > 3 {
            p[1] = [p[0][0] + 1e-9 * scale, p[0][1]];
        }
        p
    }

    #[test]
    fn the_sampler_gives_the_bits_of_a_plain_scan() {
        use rand::SeedableRng;
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let (mut marks, mut path, mut piece) = (Vec::new(), Vec::new(), Vec::new());
        for case in 0..400 {
            // Points of very different spacing (some nearly coincident), so sub-intervals
            // range from empty of samples to holding many.
            let p = awkward_points(&mut rng, 2..90, -3..5, case % 5 == 0);
            let n = p.len();
            let s = ClosedSpline::new(&p);
            for count in [3, 7, n, 4 * n, 1000, 1001] {
                path.resize(count, [0.0; 2]);
                piece.resize(count, 0);
                s.sample_into(count, &mut marks, &mut path, &mut piece);
                let want = scan_samples(&s, count);
                assert_eq!(want.len(), count, "case {case}");
                for (k, (q, i)) in want.iter().enumerate() {
                    assert_eq!(
                        (
                            path[k][0].to_bits(),
                            path[k][1].to_bits(),
                            piece[k] as usize
                        ),
                        (q[0].to_bits(), q[1].to_bits(), *i),
                        "case {case}, {count} samples, sample {k}"
                    );
                }
                let via = s.sample_vec(count);
                assert!(via
                    .iter()
                    .zip(&path)
                    .all(|(a, b)| a.p.map(f64::to_bits) == b.map(f64::to_bits)));
            }
        }
    }

    #[test]
    fn two_points_is_finite() {
        let s = ClosedSpline::new(&[[0.0, 0.0], [1.0, 1.0]]);
        let v = s.sample_vec(10);
        assert!(v.iter().all(|p| p.p[0].is_finite() && p.p[1].is_finite()));
    }
}

#[cfg(test)]
mod max_step_tests {
    use super::*;

    #[test]
    fn max_step_path_contains_every_control_point_and_respects_the_step() {
        let p = vec![
            [0.0, 0.0],
            [40.0, 3.0],
            [41.0, 3.5],
            [60.0, 30.0],
            [10.0, 50.0],
        ];
        let s = ClosedSpline::new(&p);
        let path = s.sample_max_step(1.7, 1_000_000);
        for q in &p {
            assert!(path
                .iter()
                .any(|r| (r[0] - q[0]).abs() < 1e-9 && (r[1] - q[1]).abs() < 1e-9));
        }
        for k in 0..path.len() {
            let (a, b) = (path[k], path[(k + 1) % path.len()]);
            assert!(((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt() <= 1.7 + 1e-9);
        }
    }

    /// The bisection evaluates on the step's own piece without the knot search; its points
    /// are the bits of the curve evaluated by `eval` (a plain bisection with `eval` is the
    /// reference), for splines with nearly coincident points and steps that do and do not
    /// need bisecting.
    #[test]
    fn max_step_bisection_gives_the_bits_of_eval() {
        use rand::SeedableRng;
        fn reference(s: &ClosedSpline, max: f64) -> Vec<[f64; 2]> {
            let count = ((s.length() / max).ceil() as usize).max(3);
            let base = s.sample_vec(count);
            let mut params: Vec<(f64, [f64; 2])> = Vec::new();
            let mut knot = 0;
            for b in &base {
                while knot < s.t.len() && s.t[knot] < b.t {
                    params.push((s.t[knot], s.pts[knot]));
                    knot += 1;
                }
                if knot < s.t.len() && (s.t[knot] - b.t).abs() <= 0.0 {
                    knot += 1;
                }
                params.push((b.t, b.p));
            }
            while knot < s.t.len() {
                params.push((s.t[knot], s.pts[knot]));
                knot += 1;
            }
            fn bisect(
                s: &ClosedSpline,
                (ta, pa): (f64, [f64; 2]),
                (tb, pb): (f64, [f64; 2]),
                max: f64,
                depth: u32,
                out: &mut Vec<[f64; 2]>,
            ) {
                let d = ((pb[0] - pa[0]).powi(2) + (pb[1] - pa[1]).powi(2)).sqrt();
                if d <= max || depth == 0 || tb <= ta {
                    return;
                }
                let tm = 0.5 * (ta + tb);
                let pm = s.eval(tm);
                bisect(s, (ta, pa), (tm, pm), max, depth - 1, out);
                out.push(pm);
                bisect(s, (tm, pm), (tb, pb), max, depth - 1, out);
            }
            let mut out = Vec::new();
            for (k, &a) in params.iter().enumerate() {
                out.push(a.1);
                let b = params
                    .get(k + 1)
                    .copied()
                    .unwrap_or((s.period(), s.eval(0.0)));
                bisect(s, a, b, max, 40, &mut out);
            }
            out
        }
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        let mut bisected = 0;
        for case in 0..300 {
            let p = super::tests::awkward_points(&mut rng, 3..60, -2..4, case % 4 == 0);
            let n = p.len();
            let s = ClosedSpline::new(&p);
            for max in [s.length() / 997.0, s.length() / 50.3, s.length() / 7.0] {
                let got = s.sample_max_step(max, usize::MAX / 2);
                let want = reference(&s, max);
                bisected += got.len() - got.len().min(((s.length() / max).ceil() as usize) + n);
                assert_eq!(got.len(), want.len(), "case {case}, max {max}");
                for (k, (a, b)) in got.iter().zip(&want).enumerate() {
                    assert_eq!(
                        a.map(f64::to_bits),
                        b.map(f64::to_bits),
                        "case {case}, point {k}"
                    );
                }
            }
        }
        assert!(
            bisected > 1000,
            "the bisection ran: {bisected} extra points"
        );
    }
}
