//! The paper's rural terrains: random Bezier surfaces (paper eq. 3).
//!
//! A Bezier surface of degree `(n, m)` over `u, v in [0, 1]` with control points on a regular
//! grid: `x(i, j) = size * i / n`, `y(i, j) = size * j / m` (so, by the linear precision of the
//! Bernstein basis, `x_s(u, v) = size * u` and `y_s(u, v) = size * v`) and random control heights
//! `z(i, j) = rand[0, z_max]` drawn from one seeded [`rand_pcg::Pcg64`]. Heights are
//!
//! `z_s(u, v) = sum_i sum_j B_{n,i}(u) B_{m,j}(v) z(i, j)`,  `B_{n,i}(u) = C(n, i) u^i (1-u)^(n-i)`.
//!
//! # Units
//! Everything is in the paper's dimensionless "units" (horizontal and vertical alike).
//!
//! # Speed
//! [`BezierTerrain::height`] does not evaluate the double Bernstein sum (O(n m) per query); it
//! bilinearly interpolates a fine precomputed height grid (default 513 x 513 posts), which is
//! within a few thousandths of a unit of the exact surface ([`BezierTerrain::height_exact`]).

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use super::{Rect, Terrain};

/// Parameters of a random Bezier terrain.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BezierSpec {
    /// Side of the square domain `[0, size] x [0, size]`, units.
    pub size: f64,
    /// Degree in `u` (there are `degree_u + 1` control rows).
    pub degree_u: usize,
    /// Degree in `v`.
    pub degree_v: usize,
    /// Control heights are drawn uniformly from `[0, z_max]`, units.
    pub z_max: f64,
    /// Seed of the control heights.
    pub seed: u64,
    /// Posts per side of the precomputed interpolation grid (>= 2).
    pub grid_posts: usize,
}

/// The three rural presets of the paper (`rural-1`, `rural-2`, `rural-3`; paper Fig. 1).
///
/// Scales are chosen so that, at the paper's altitude limit AL = 20 units, about 20-35% of the
/// ground is above AL and the closed spline through an ordered tour of 40 checkpoints
/// crosses it on a few sections (a few percent of its length) (checked
/// in `tests/experiment.rs`), as in the paper's Fig. 4 and 7.
pub fn preset(name: &str) -> Option<BezierSpec> {
    let base = BezierSpec {
        size: 20.0,
        degree_u: 10,
        degree_v: 10,
        z_max: 37.1,
        seed: 0,
        grid_posts: 513,
    };
    match name {
        "rural-1" => Some(BezierSpec {
            seed: 0x7275_7261_6c31,
            ..base
        }),
        "rural-2" => Some(BezierSpec {
            degree_u: 8,
            degree_v: 8,
            z_max: 36.7,
            // Seed 4: the earlier draw (0x7275_7261_6c32) split the free space in two, and
            // with all checkpoints in one region the ordered tour no longer collided.
            seed: 4,
            ..base
        }),
        "rural-3" => Some(BezierSpec {
            z_max: 37.0,
            // Seed 7, z_max 37 (33% above AL): with checkpoints from one free region, the
            // earlier draw (0x7275_7261_6c33, z_max 39.2) gave a tour that no longer collided.
            seed: 7,
            ..base
        }),
        _ => None,
    }
}

impl BezierSpec {
    /// The same surface with its horizontal extent multiplied by `k` (`size * k`; control
    /// heights, degrees and seed unchanged): the preset's hills, `k` times as wide. Used by the
    /// experiment's calibration (issue 15.1, `docs/experiment.md`).
    pub fn scaled(self, k: f64) -> Self {
        BezierSpec {
            size: self.size * k,
            ..self
        }
    }
}

/// A random Bezier-surface terrain (paper eq. 3).
#[derive(Debug, Clone)]
pub struct BezierTerrain {
    spec: BezierSpec,
    /// Control heights, `(degree_u + 1) x (degree_v + 1)`, index `i * (degree_v + 1) + j`.
    control: Vec<f64>,
    /// Fine grid of exact heights, `grid_posts x grid_posts`, index `row (y) * posts + col (x)`.
    grid: Vec<f64>,
    /// Grid spacing, units.
    step: f64,
    range: (f64, f64),
}

/// Binomial coefficient as f64 (small arguments).
fn binomial(n: usize, k: usize) -> f64 {
    let mut c = 1.0;
    for i in 0..k {
        c = c * (n - i) as f64 / (i + 1) as f64;
    }
    c
}

/// All Bernstein polynomials `B_{n,i}(t)`, `i = 0..=n`.
pub fn bernstein_all(n: usize, t: f64) -> Vec<f64> {
    (0..=n)
        .map(|i| binomial(n, i) * t.powi(i as i32) * (1.0 - t).powi((n - i) as i32))
        .collect()
}

impl BezierTerrain {
    /// Build the terrain of `spec` (control heights from `Pcg64::seed_from_u64(spec.seed)`).
    ///
    /// # Panics
    /// Never on the presets; a hand-built spec with `grid_posts < 2`, a zero degree or a
    /// non-positive size is clamped to the smallest valid value.
    pub fn new(spec: BezierSpec) -> Self {
        let mut spec = spec;
        spec.grid_posts = spec.grid_posts.max(2);
        spec.degree_u = spec.degree_u.max(1);
        spec.degree_v = spec.degree_v.max(1);
        if spec.size.is_nan() || spec.size <= 0.0 {
            spec.size = 1.0;
        }
        let mut rng = Pcg64::seed_from_u64(spec.seed);
        let nc = (spec.degree_u + 1) * (spec.degree_v + 1);
        let control: Vec<f64> = (0..nc).map(|_| rng.random::<f64>() * spec.z_max).collect();
        let posts = spec.grid_posts;
        // Precomputed Bernstein tables at the grid abscissae (separable evaluation).
        let tu: Vec<Vec<f64>> = (0..posts)
            .map(|k| bernstein_all(spec.degree_u, k as f64 / (posts - 1) as f64))
            .collect();
        let tv: Vec<Vec<f64>> = (0..posts)
            .map(|k| bernstein_all(spec.degree_v, k as f64 / (posts - 1) as f64))
            .collect();
        let nv = spec.degree_v + 1;
        let mut grid = vec![0.0; posts * posts];
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        // partial[j] = sum_i B_i(u) z(i, j) for the current column u.
        let mut partial = vec![0.0; nv];
        for (col, bu) in tu.iter().enumerate() {
            for (j, p) in partial.iter_mut().enumerate() {
                *p = bu
                    .iter()
                    .enumerate()
                    .map(|(i, b)| b * control[i * nv + j])
                    .sum();
            }
            for (row, bv) in tv.iter().enumerate() {
                let h: f64 = bv.iter().zip(&partial).map(|(b, p)| b * p).sum();
                grid[row * posts + col] = h;
                lo = lo.min(h);
                hi = hi.max(h);
            }
        }
        BezierTerrain {
            step: spec.size / (posts - 1) as f64,
            spec,
            control,
            grid,
            range: (lo, hi),
        }
    }

    /// Build a named preset (`rural-1`, `rural-2`, `rural-3`).
    pub fn preset(name: &str) -> Option<Self> {
        preset(name).map(Self::new)
    }

    /// The parameters this terrain was built from.
    pub fn spec(&self) -> &BezierSpec {
        &self.spec
    }

    /// Control heights `z(i, j)`, row-major in `i` (`(degree_u + 1) x (degree_v + 1)`).
    pub fn control_heights(&self) -> &[f64] {
        &self.control
    }

    /// The exact surface height by direct Bernstein evaluation of eq. 3 (slow: O(n m)).
    /// `None` outside the domain.
    pub fn height_exact(&self, x: f64, y: f64) -> Option<f64> {
        if !self.bounds().contains(x, y) {
            return None;
        }
        let bu = bernstein_all(self.spec.degree_u, x / self.spec.size);
        let bv = bernstein_all(self.spec.degree_v, y / self.spec.size);
        let nv = self.spec.degree_v + 1;
        let mut h = 0.0;
        for (i, a) in bu.iter().enumerate() {
            for (j, b) in bv.iter().enumerate() {
                h += a * b * self.control[i * nv + j];
            }
        }
        Some(h)
    }

    #[inline]
    fn post(&self, col: usize, row: usize) -> f64 {
        self.grid[row * self.spec.grid_posts + col]
    }

    /// Highest of the four posts of grid cell `(col, row)`.
    #[inline]
    fn cell_max(&self, col: usize, row: usize) -> f64 {
        self.post(col, row)
            .max(self.post(col + 1, row))
            .max(self.post(col, row + 1))
            .max(self.post(col + 1, row + 1))
    }
}

impl Terrain for BezierTerrain {
    fn bounds(&self) -> Rect {
        Rect {
            x_min: 0.0,
            y_min: 0.0,
            x_max: self.spec.size,
            y_max: self.spec.size,
        }
    }

    #[inline]
    fn height(&self, x: f64, y: f64) -> Option<f64> {
        let size = self.spec.size;
        if !(x >= 0.0 && x <= size && y >= 0.0 && y <= size) {
            return None;
        }
        let last = self.spec.grid_posts - 1;
        let fx = x / self.step;
        let fy = y / self.step;
        let col = (fx as usize).min(last - 1);
        let row = (fy as usize).min(last - 1);
        let tx = fx - col as f64;
        let ty = fy - row as f64;
        let h00 = self.post(col, row);
        let h10 = self.post(col + 1, row);
        let h01 = self.post(col, row + 1);
        let h11 = self.post(col + 1, row + 1);
        let a = h00 + (h10 - h00) * tx;
        let b = h01 + (h11 - h01) * tx;
        Some(a + (b - a) * ty)
    }

    /// Walks every interpolation-grid cell the segment crosses and takes the highest post of
    /// each: the bilinear interpolant never exceeds its cell's highest post, so this never
    /// underestimates [`Terrain::height`] (and exceeds it by at most one cell's relief).
    fn max_height_on_segment(&self, a: [f64; 2], b: [f64; 2]) -> Option<f64> {
        let r = self.bounds();
        if !r.contains(a[0], a[1]) || !r.contains(b[0], b[1]) {
            return None;
        }
        let last = self.spec.grid_posts - 1;
        let cell_of = |p: [f64; 2]| -> (usize, usize) {
            (
                ((p[0] / self.step) as usize).min(last - 1),
                ((p[1] / self.step) as usize).min(last - 1),
            )
        };
        let (mut cx, mut cy) = cell_of(a);
        let (ex, ey) = cell_of(b);
        let mut best = self.cell_max(cx, cy);
        let dx = b[0] - a[0];
        let dy = b[1] - a[1];
        let sx: isize = if dx > 0.0 { 1 } else { -1 };
        let sy: isize = if dy > 0.0 { 1 } else { -1 };
        // Amanatides-Woo traversal.
        let next_boundary = |c: usize, s: isize| -> f64 {
            if s > 0 {
                (c + 1) as f64 * self.step
            } else {
                c as f64 * self.step
            }
        };
        let mut t_max_x = if dx.abs() > 0.0 {
            (next_boundary(cx, sx) - a[0]) / dx
        } else {
            f64::INFINITY
        };
        let mut t_max_y = if dy.abs() > 0.0 {
            (next_boundary(cy, sy) - a[1]) / dy
        } else {
            f64::INFINITY
        };
        let t_dx = if dx.abs() > 0.0 {
            self.step / dx.abs()
        } else {
            f64::INFINITY
        };
        let t_dy = if dy.abs() > 0.0 {
            self.step / dy.abs()
        } else {
            f64::INFINITY
        };
        let max_steps = 4 * self.spec.grid_posts + 8;
        for _ in 0..max_steps {
            if cx == ex && cy == ey {
                break;
            }
            if t_max_x < t_max_y {
                if t_max_x > 1.0 {
                    break;
                }
                let n = cx as isize + sx;
                if n < 0 || n as usize > last - 1 {
                    break;
                }
                cx = n as usize;
                t_max_x += t_dx;
            } else {
                if t_max_y > 1.0 {
                    break;
                }
                let n = cy as isize + sy;
                if n < 0 || n as usize > last - 1 {
                    break;
                }
                cy = n as usize;
                t_max_y += t_dy;
            }
            best = best.max(self.cell_max(cx, cy));
        }
        best = best.max(self.cell_max(ex, ey));
        Some(best)
    }

    fn cell_size(&self) -> f64 {
        self.step
    }

    fn post_origin(&self) -> Option<[f64; 2]> {
        // Posts at (col * step, row * step); `height` interpolates them bilinearly.
        Some([0.0, 0.0])
    }

    fn height_range(&self) -> (f64, f64) {
        self.range
    }

    fn grid_points(&self, max_points: usize) -> Vec<[f64; 3]> {
        let posts = self.spec.grid_posts;
        let per_side = ((max_points.max(4)) as f64).sqrt().floor() as usize;
        let stride = posts.div_ceil(per_side.max(1)).max(1);
        let mut out = Vec::new();
        for row in (0..posts).step_by(stride) {
            for col in (0..posts).step_by(stride) {
                out.push([
                    col as f64 * self.step,
                    row as f64 * self.step,
                    self.post(col, row),
                ]);
            }
        }
        out
    }

    fn units(&self) -> &'static str {
        "units"
    }
}
