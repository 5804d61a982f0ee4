//! Integration tests: planner (issue 3). The algorithm is tested on analytic terrains written
//! here (Gaussian hills, a flat plain with a wall), independent of the DEM readers; the `plan`
//! command is tested end to end on the bundled tile.

use terraplan::plan::{
    self, aco, init, spline::ClosedSpline, utility, Method, PlanError, Problem, Sampling, Settings,
};
use terraplan::terrain::{Rect, Terrain};

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// Gaussian hills over a flat base, in metres.
struct Hills {
    bounds: Rect,
    cell: f64,
    base: f64,
    hills: Vec<[f64; 4]>, // x, y, sigma, amplitude
}

impl Terrain for Hills {
    fn bounds(&self) -> Rect {
        self.bounds
    }
    fn height(&self, x: f64, y: f64) -> Option<f64> {
        if !self.bounds.contains(x, y) {
            return None;
        }
        let mut h = self.base;
        for k in &self.hills {
            let d2 = (x - k[0]).powi(2) + (y - k[1]).powi(2);
            h += k[3] * (-d2 / (2.0 * k[2] * k[2])).exp();
        }
        Some(h)
    }
    fn cell_size(&self) -> f64 {
        self.cell
    }
    fn height_range(&self) -> (f64, f64) {
        (
            self.base,
            self.base + self.hills.iter().map(|k| k[3]).sum::<f64>(),
        )
    }
}

/// A plain at height 0 with a wall of height 100 for `x > wall_x` (inside the bounds).
struct Wall {
    wall_x: f64,
}

impl Terrain for Wall {
    fn bounds(&self) -> Rect {
        Rect {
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
        Some(if x > self.wall_x { 100.0 } else { 0.0 })
    }
    fn cell_size(&self) -> f64 {
        5.0
    }
    fn height_range(&self) -> (f64, f64) {
        (0.0, 100.0)
    }
}

fn square(size: f64) -> Rect {
    Rect {
        x_min: 0.0,
        y_min: 0.0,
        x_max: size,
        y_max: size,
    }
}

/// A 10 km square with hills; checkpoints are drawn where the ground stays well below AL.
fn hills_problem(n: usize, seed: u64) -> (Hills, Vec<[f64; 2]>, Settings) {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut hills = Vec::new();
    for _ in 0..12 {
        hills.push([
            rng.random::<f64>() * 10_000.0,
            rng.random::<f64>() * 10_000.0,
            300.0 + rng.random::<f64>() * 500.0,
            300.0 + rng.random::<f64>() * 500.0,
        ]);
    }
    let t = Hills {
        bounds: square(10_000.0),
        cell: 30.0,
        base: 100.0,
        hills,
    };
    let s = Settings::table2()
        .with_ceiling(500.0)
        .with_clearance(20.0)
        .with_radius(100.0)
        .with_length_unit(30.0);
    let mut cps = Vec::new();
    while cps.len() < n {
        let p = [
            500.0 + rng.random::<f64>() * 9000.0,
            500.0 + rng.random::<f64>() * 9000.0,
        ];
        if t.height(p[0], p[1]).unwrap() < 350.0 {
            cps.push(p);
        }
    }
    (t, cps, s)
}

fn ring(n: usize, c: [f64; 2], r: f64) -> Vec<[f64; 2]> {
    (0..n)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            [c[0] + r * a.cos(), c[1] + r * a.sin()]
        })
        .collect()
}

// ---------------------------------------------------------------- spline

#[test]
fn spline_interpolates_and_is_c2_at_the_seam() {
    let mut rng = Pcg64::seed_from_u64(5);
    for n in [3, 4, 7, 40] {
        let pts: Vec<[f64; 2]> = (0..n)
            .map(|_| [rng.random::<f64>() * 100.0, rng.random::<f64>() * 100.0])
            .collect();
        let s = ClosedSpline::new(&pts);
        for (i, p) in pts.iter().enumerate() {
            let q = s.eval(s.knot(i));
            assert!((q[0] - p[0]).abs() < 1e-9 && (q[1] - p[1]).abs() < 1e-9);
        }
        // The seam: the last piece's end against the first piece's start.
        let eps = 1e-7;
        let (p0, d0, dd0) = s.eval_derivs(0.0);
        let (p1, d1, dd1) = s.eval_derivs(s.period() - eps);
        for c in 0..2 {
            assert!((p0[c] - p1[c]).abs() < 1e-4, "value at the seam");
            assert!(
                (d0[c] - d1[c]).abs() < 1e-4 * (1.0 + d0[c].abs()),
                "slope at the seam"
            );
            assert!(
                (dd0[c] - dd1[c]).abs() < 1e-3 * (1.0 + dd0[c].abs()),
                "curvature at the seam: {} vs {}",
                dd0[c],
                dd1[c]
            );
        }
        // And at every interior knot.
        for i in 1..n {
            let t = s.knot(i);
            let (_, a1, a2) = s.eval_derivs(t - eps);
            let (_, b1, b2) = s.eval_derivs(t + eps);
            for c in 0..2 {
                assert!((a1[c] - b1[c]).abs() < 1e-4 * (1.0 + a1[c].abs()));
                assert!((a2[c] - b2[c]).abs() < 1e-3 * (1.0 + a2[c].abs()));
            }
        }
    }
}

/// Independent construction: the 4n unknown polynomial coefficients of the periodic spline
/// (value at both ends of each piece, C1 and C2 at every knot incl. the seam) solved densely.
#[test]
#[allow(clippy::needless_range_loop)]
fn spline_matches_an_independent_dense_solve() {
    use nalgebra::{DMatrix, DVector};
    let pts: Vec<[f64; 2]> = vec![
        [0.0, 0.0],
        [10.0, 1.0],
        [14.0, 9.0],
        [9.0, 15.0],
        [2.0, 13.0],
        [-3.0, 6.0],
        [-1.0, 2.0],
    ];
    let n = pts.len();
    // centripetal knots: sqrt of the chord
    let h: Vec<f64> = (0..n)
        .map(|i| {
            let (a, b) = (pts[i], pts[(i + 1) % n]);
            ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2))
                .sqrt()
                .sqrt()
        })
        .collect();
    let s = ClosedSpline::new(&pts);
    for c in 0..2 {
        let mut a = DMatrix::<f64>::zeros(4 * n, 4 * n);
        let mut r = DVector::<f64>::zeros(4 * n);
        let mut row = 0;
        for i in 0..n {
            let j = (i + 1) % n;
            let hi = h[i];
            // p_i(0) = y_i
            a[(row, 4 * i)] = 1.0;
            r[row] = pts[i][c];
            row += 1;
            // p_i(h) = y_{i+1}
            for k in 0..4 {
                a[(row, 4 * i + k)] = hi.powi(k as i32);
            }
            r[row] = pts[j][c];
            row += 1;
            // p_i'(h) = p_j'(0)
            for k in 1..4 {
                a[(row, 4 * i + k)] = k as f64 * hi.powi(k as i32 - 1);
            }
            a[(row, 4 * j + 1)] -= 1.0;
            row += 1;
            // p_i''(h) = p_j''(0)
            a[(row, 4 * i + 2)] = 2.0;
            a[(row, 4 * i + 3)] = 6.0 * hi;
            a[(row, 4 * j + 2)] -= 2.0;
            row += 1;
        }
        let x = a.lu().solve(&r).expect("the periodic system is regular");
        let mut t0 = 0.0;
        for i in 0..n {
            for f in [0.0, 0.21, 0.5, 0.77, 0.99] {
                let u: f64 = f * h[i];
                let want: f64 = (0..4).map(|k| x[4 * i + k] * u.powi(k as i32)).sum();
                let got = s.eval(t0 + u)[c];
                assert!(
                    (want - got).abs() < 1e-9,
                    "piece {i} u {u}: {want} vs {got}"
                );
            }
            t0 += h[i];
        }
    }
}

// ---------------------------------------------------------------- ACO

#[test]
fn aco_with_default_polish_finds_the_optimum_of_small_instances() {
    let mut rng = Pcg64::seed_from_u64(99);
    for n in 4..=9 {
        let pts: Vec<[f64; 2]> = (0..n)
            .map(|_| [rng.random::<f64>(), rng.random::<f64>()])
            .collect();
        // brute force over permutations fixing 0
        let mut rest: Vec<usize> = (1..n).collect();
        let mut best = f64::INFINITY;
        permute(&mut rest, 0, &mut |p| {
            let mut t = vec![0];
            t.extend_from_slice(p);
            best = best.min(aco::tour_length(&pts, &t));
        });
        let t = aco::order(&pts, &aco::AcoSettings::default(), &mut rng);
        let mut sorted = t.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..n).collect::<Vec<_>>());
        assert!(aco::tour_length(&pts, &t) <= best * (1.0 + 1e-9));
    }
}

fn permute(v: &mut Vec<usize>, k: usize, f: &mut impl FnMut(&[usize])) {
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
fn polish_never_worsens_an_ant_system_tour() {
    let mut rng = Pcg64::seed_from_u64(4);
    for _ in 0..5 {
        let pts: Vec<[f64; 2]> = (0..40)
            .map(|_| [rng.random::<f64>(), rng.random::<f64>()])
            .collect();
        let s = aco::AcoSettings {
            polish: false,
            iterations: 20,
            ..Default::default()
        };
        let mut t = aco::order(&pts, &s, &mut rng);
        let before = aco::tour_length(&pts, &t);
        aco::polish(&pts, &mut t);
        assert!(aco::tour_length(&pts, &t) <= before + 1e-12);
    }
}

// ---------------------------------------------------------------- utility

/// The `Wall` tests' settings: AL 50, Sd 10 (the wall's 100 collides, the plain's 0 does not),
/// Rc 5, 2000 path points, and the paper's point count for f4.
fn wall_settings() -> Settings {
    Settings::table2()
        .with_ceiling(50.0)
        .with_clearance(10.0)
        .with_radius(5.0)
        .with_sampling(Sampling::Points(2000))
        .with_conservative(false)
}

fn evaluator<'a>(t: &'a dyn Terrain, cps: &[[f64; 2]], s: &Settings) -> utility::Evaluator<'a> {
    plan::ga::make_evaluator(t, cps, s, false)
}

/// Control points beyond `x` that are not already one of the samples (default mode merges
/// them into the path).
fn knots_beyond(ctrl: &[[f64; 2]], samples: &[plan::spline::SplinePoint], x: f64) -> usize {
    ctrl.iter()
        .filter(|c| c[0] > x && !samples.iter().any(|s| s.p == **c))
        .count()
}

#[test]
fn a_path_through_a_wall_counts_its_collided_points() {
    let t = Wall { wall_x: 800.0 };
    let s = wall_settings();
    // A ring of radius 350 around (500, 500) reaches x = 850: the part beyond x = 800 collides.
    let ctrl = ring(24, [500.0, 500.0], 350.0);
    let ev = evaluator(&t, &ctrl, &s);
    let mut ws = utility::Workspace::default();
    let u = ev.evaluate_points(&ctrl, &mut ws);
    let spline = ClosedSpline::new(&ctrl);
    let samples = spline.sample_vec(2000);
    // Default mode merges the control points into the samples (the finished path's own
    // points, issue #13): those beyond the wall count too.
    let expected =
        samples.iter().filter(|p| p.p[0] > 800.0).count() + knots_beyond(&ctrl, &samples, 800.0);
    assert!(expected > 100, "the test geometry must collide");
    assert_eq!(u.f4, expected);
    // Independently: the arc of a circle beyond x = 800 is 2*acos(300/350)/(2 pi) of it.
    let frac = 2.0 * (300.0f64 / 350.0).acos() / std::f64::consts::TAU;
    assert!(
        (u.f4 as f64 / 2000.0 - frac).abs() < 0.01,
        "{} vs {frac}",
        u.f4 as f64 / 2000.0
    );
    // Length close to the circle's; every control point is on the path.
    assert!((u.f1 - std::f64::consts::TAU * 350.0).abs() < 0.5);
    assert!(u.f2 == 0 && u.f3.abs() < 1e-12);
    let want = 10.0 * u.f1 + 1000.0 * u.f4 as f64;
    assert!((u.f - want).abs() < 1e-6 * want);
    assert!((u.fitness - 1.0 / u.f).abs() < 1e-15);
}

/// The default (conservative) f4 judges every path piece by the highest ground along it: the
/// same points as eq. 22, plus the piece that enters the wall from outside. The cached variant
/// (cells of half a terrain cell) may add the pieces within one cache cell of the wall, never
/// fewer.
#[test]
fn the_conservative_f4_counts_every_piece_that_touches_the_wall() {
    let t = Wall { wall_x: 800.0 };
    let base = Settings::table2()
        .with_ceiling(50.0)
        .with_clearance(10.0)
        .with_radius(5.0)
        .with_sampling(Sampling::Points(2000));
    let ctrl = ring(24, [500.0, 500.0], 350.0);
    let samples = ClosedSpline::new(&ctrl).sample_vec(2000);
    // The samples and the control points merged into them (default mode).
    let points =
        samples.iter().filter(|p| p.p[0] > 800.0).count() + knots_beyond(&ctrl, &samples, 800.0);
    let mut ws = utility::Workspace::default();
    let exact = plan::ga::make_evaluator(&t, &ctrl, &base, false).evaluate_points(&ctrl, &mut ws);
    assert_eq!(
        exact.f4,
        points + 1,
        "one entering piece more than the points"
    );
    let cached = plan::ga::make_evaluator(&t, &ctrl, &base, true).evaluate_points(&ctrl, &mut ws);
    // Pieces are ~1.1 long, cache cells 2.5: at most a few more on each side of the arc.
    assert!(
        cached.f4 > points && cached.f4 <= points + 12,
        "cached {} vs points {points}",
        cached.f4
    );
    // And no piece clear of the wall by more than two cache cells is counted.
    let far = ring(24, [500.0, 500.0], 290.0);
    let none = plan::ga::make_evaluator(&t, &far, &base, true).evaluate_points(&far, &mut ws);
    assert_eq!(none.f4, 0);
}

/// Cells of `grid` whose square, grown by `grow` cells on every side (shrunk when negative),
/// the segment `a -> b` meets, found by clipping the segment to each square near the
/// rectangle spanned by its ends (Liang-Barsky); the highest of their values (+infinity over a
/// void).
fn clipped_cells_max(grid: &utility::CellMaxGrid, a: [f64; 2], b: [f64; 2], grow: f64) -> f64 {
    let step = grid.step();
    let (nx, ny) = grid.dims();
    let origin = {
        let c = grid.centre(0, 0);
        [c[0] - 0.5 * step, c[1] - 0.5 * step]
    };
    let (ia, ja) = grid.cell_of(a).expect("a in the grid");
    let (ib, jb) = grid.cell_of(b).expect("b in the grid");
    let mut best = f64::NEG_INFINITY;
    for j in ja.min(jb).saturating_sub(1)..=(ja.max(jb) + 1).min(ny - 1) {
        for i in ia.min(ib).saturating_sub(1)..=(ia.max(ib) + 1).min(nx - 1) {
            let lo = [
                origin[0] + (i as f64 - grow) * step,
                origin[1] + (j as f64 - grow) * step,
            ];
            let hi = [
                origin[0] + (i as f64 + 1.0 + grow) * step,
                origin[1] + (j as f64 + 1.0 + grow) * step,
            ];
            let (mut t0, mut t1) = (0.0f64, 1.0f64);
            let mut meets = true;
            for c in 0..2 {
                let d = b[c] - a[c];
                if d == 0.0 {
                    meets &= a[c] >= lo[c] && a[c] <= hi[c];
                } else {
                    let (mut u, mut v) = ((lo[c] - a[c]) / d, (hi[c] - a[c]) / d);
                    if u > v {
                        std::mem::swap(&mut u, &mut v);
                    }
                    t0 = t0.max(u);
                    t1 = t1.min(v);
                }
            }
            if meets && t0 <= t1 {
                best = best.max(grid.value(i, j).unwrap_or(f64::INFINITY));
            }
        }
    }
    best
}

/// The cell-max grid's walk visits exactly the cells a segment passes through: never fewer
/// (every cell the segment meets, found by clipping it to each cell), and none it passes
/// farther than a hair from; on random segments, segments along grid lines and through cell
/// corners, and segments ending on the far bounds (where the last cells are narrower).
#[test]
fn the_cell_walk_takes_exactly_the_cells_a_segment_crosses() {
    let (t, _, _) = hills_problem(3, 4);
    let region = Rect {
        x_min: 0.0,
        y_min: 0.0,
        x_max: 9_990.0,
        y_max: 9_990.0,
    };
    let grid = utility::CellMaxGrid::new(&t, region, 15.0, 1_000_000);
    let step = grid.step();
    let mut rng = Pcg64::seed_from_u64(5);
    let mut segments = Vec::new();
    for _ in 0..4000 {
        let a = [rng.random::<f64>() * 9_990.0, rng.random::<f64>() * 9_990.0];
        // Mostly short pieces (as the evaluator makes), some long ones.
        let len = step * if rng.random::<f64>() < 0.8 { 4.0 } else { 60.0 } * rng.random::<f64>();
        let ang = rng.random::<f64>() * std::f64::consts::TAU;
        let b = [
            (a[0] + len * ang.cos()).clamp(0.0, 9_990.0),
            (a[1] + len * ang.sin()).clamp(0.0, 9_990.0),
        ];
        segments.push((a, b));
    }
    // Along a grid line, exactly through cell corners, and onto the far bounds.
    segments.push(([15.0 * 10.0, 7.0], [15.0 * 10.0, 15.0 * 30.0]));
    segments.push(([15.0 * 3.0, 15.0 * 4.0], [15.0 * 9.0, 15.0 * 10.0]));
    segments.push(([15.0 * 9.0, 15.0 * 4.0], [15.0 * 3.0, 15.0 * 10.0]));
    segments.push(([9_950.0, 9_900.0], [9_990.0, 9_990.0]));
    segments.push(([9_990.0, 9_000.0], [9_990.0, 9_990.0]));
    let mut multi = 0;
    for (k, &(a, b)) in segments.iter().enumerate() {
        let walk = grid.max_on_segment(a, b).expect("inside, no voids");
        // Cells the segment enters (squares shrunk by a hair: touching an edge or corner
        // is not entering, the neighbour's value holds that edge too) up to cells it comes
        // within a hair of.
        let inner = clipped_cells_max(&grid, a, b, -1e-6);
        let outer = clipped_cells_max(&grid, a, b, 1e-6);
        assert!(
            walk >= inner && walk <= outer,
            "segment {k} {a:?} -> {b:?}: walk {walk}, touched cells {inner}..{outer}"
        );
        // What it is for: no point of the segment is higher than the walk says.
        for q in 0..=64 {
            let f = q as f64 / 64.0;
            let h = t
                .height(a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]))
                .expect("inside");
            assert!(h <= walk, "segment {k}: ground {h} above the walk's {walk}");
        }
        multi += (grid.cell_of(a) != grid.cell_of(b)) as usize;
    }
    assert!(multi > 3000, "most segments cross cells: {multi}");
}

/// On terrain that is itself a bilinear grid aligned with the local axes (the Bezier
/// surfaces), the height cache puts its posts on the terrain's own and reproduces it: the
/// paper's point count with the cache is the count on the terrain.
#[test]
fn the_height_cache_on_a_bezier_surface_is_the_surface() {
    use terraplan::terrain::bezier::BezierTerrain;
    let t = BezierTerrain::preset("rural-2").unwrap();
    assert!(t.post_origin().is_some());
    let b = t.bounds();
    let region = Rect {
        x_min: b.x_min + 0.137 * b.width(),
        y_min: b.y_min + 0.071 * b.height(),
        x_max: b.x_max - 0.05 * b.width(),
        y_max: b.y_max,
    };
    let cache = utility::GridCache::new(&t, region, t.cell_size(), 4_000_000, true);
    let mut rng = Pcg64::seed_from_u64(12);
    let (lo, hi) = t.height_range();
    for _ in 0..20_000 {
        let x = region.x_min + rng.random::<f64>() * region.width();
        let y = region.y_min + rng.random::<f64>() * region.height();
        let (a, c) = (t.height(x, y).unwrap(), cache.height(x, y).unwrap());
        assert!(
            (a - c).abs() <= 1e-9 * (hi - lo),
            "({x}, {y}): terrain {a}, cache {c}"
        );
    }
    // Unaligned, a coarse cache would not be the surface.
    let off = utility::GridCache::new(&t, region, t.cell_size(), 4_000_000, false);
    let worst = (0..20_000)
        .map(|_| {
            let x = region.x_min + rng.random::<f64>() * region.width();
            let y = region.y_min + rng.random::<f64>() * region.height();
            (t.height(x, y).unwrap() - off.height(x, y).unwrap()).abs()
        })
        .fold(0.0, f64::max);
    assert!(worst > 1e-6 * (hi - lo), "worst unaligned error {worst}");
}

/// rural-4's terrain (the San Francisco South DEM on its native UTM grid, in units of 100 m)
/// has its posts on the local axes, so its height cache is the DEM itself, posts and voids
/// (it was a quarter-cell re-interpolation, 16x the posts, before `GridTerrain` said so).
#[test]
fn the_height_cache_on_the_rural4_grid_is_the_dem() {
    let Some(dem) = crate::support::shared_or_skip("rural4_cache", "dem/sanfranciscos.dem") else {
        return;
    };
    let t = terraplan::experiment::load_rural4(&dem).unwrap();
    assert!(t.post_origin().is_some());
    let b = t.bounds();
    let cache = utility::GridCache::new(&*t, b, t.cell_size(), 4_000_000, true);
    let mut rng = Pcg64::seed_from_u64(13);
    let (lo, hi) = t.height_range();
    let (mut both, mut voids) = (0, 0);
    for _ in 0..50_000 {
        let x = b.x_min + rng.random::<f64>() * b.width();
        let y = b.y_min + rng.random::<f64>() * b.height();
        match (t.height(x, y), cache.height(x, y)) {
            (Some(a), Some(c)) => {
                both += 1;
                assert!(
                    (a - c).abs() <= 1e-9 * (hi - lo),
                    "({x}, {y}): DEM {a}, cache {c}"
                );
            }
            (None, None) => voids += 1,
            (a, c) => panic!("({x}, {y}): DEM {a:?}, cache {c:?}"),
        }
    }
    // The terrain's bounds are the rectangle of the grid's data posts.
    assert!(both > 49_000, "{both} heights, {voids} voids");
}

/// The cached f4 (blocks of cells clear whole stretches of path at once) counts exactly what
/// judging every piece (conservative: by the cells it crosses) or every point (the paper's
/// count, bilinear cache) one by one counts (`mark_collisions`), on paths that collide a
/// little, a lot, or not at all.
#[test]
fn block_screened_f4_counts_what_the_piece_walk_counts() {
    let (t, cps, s) = hills_problem(20, 8);
    let mut rng = Pcg64::seed_from_u64(10);
    let mut collided = 0;
    for (ceiling, conservative) in [420.0, 520.0, 700.0, 2_000.0]
        .into_iter()
        .flat_map(|c| [(c, true), (c, false)])
    {
        let s = s
            .clone()
            .with_ceiling(ceiling)
            .with_conservative(conservative);
        let ev = plan::ga::make_evaluator(&t, &cps, &s, true);
        assert_eq!(ev.heights.conservative(), conservative);
        let mut ws = utility::Workspace::default();
        for trial in 0..60 {
            let n = 4 + trial % 30;
            let ctrl: Vec<[f64; 2]> = (0..n)
                .map(|_| {
                    [
                        300.0 + rng.random::<f64>() * 9_400.0,
                        300.0 + rng.random::<f64>() * 9_400.0,
                    ]
                })
                .collect();
            let u = ev.evaluate_points(&ctrl, &mut ws);
            ev.mark_collisions(&mut ws);
            let pieces = ws.hit.iter().filter(|h| **h).count();
            assert_eq!(
                u.f4, pieces,
                "ceiling {ceiling} conservative {conservative} trial {trial}"
            );
            collided += u.f4;
        }
    }
    assert!(collided > 1000, "the random paths must collide: {collided}");
}

/// Terrain with walls (urban prisms) is judged piece by piece, exactly, in default mode; the
/// cached evaluator screens pieces with a grid of cell maxima first and must count exactly what
/// the uncached one counts, on any path.
#[test]
fn screened_wall_pieces_count_exactly_what_the_exact_test_counts() {
    use terraplan::terrain::urban::UrbanTerrain;
    for name in ["urban-1", "urban-2"] {
        let t = UrbanTerrain::preset(name).unwrap();
        let s = Settings::table2()
            .with_ceiling(6.0)
            .with_clearance(1.0)
            .with_radius(3.0)
            .with_sampling(Sampling::Spacing(0.25));
        let mut rng = Pcg64::seed_from_u64(9);
        let cps: Vec<[f64; 2]> = (0..40)
            .map(|_| {
                [
                    2.0 + 36.0 * rng.random::<f64>(),
                    2.0 + 36.0 * rng.random::<f64>(),
                ]
            })
            .collect();
        let exact = plan::ga::make_evaluator(&t, &cps, &s, false);
        let screened = plan::ga::make_evaluator(&t, &cps, &s, true);
        let (mut wa, mut wb) = (utility::Workspace::default(), utility::Workspace::default());
        let mut total = 0;
        for trial in 0..300 {
            let n = 5 + trial % 40;
            let ctrl: Vec<[f64; 2]> = (0..n)
                .map(|_| {
                    [
                        1.0 + 38.0 * rng.random::<f64>(),
                        1.0 + 38.0 * rng.random::<f64>(),
                    ]
                })
                .collect();
            let a = exact.evaluate_points(&ctrl, &mut wa);
            let b = screened.evaluate_points(&ctrl, &mut wb);
            assert_eq!(a.f4, b.f4, "{name} trial {trial}");
            assert_eq!(a.f, b.f, "{name} trial {trial}");
            total += a.f4;
            // And both count every piece that touches a prism taller than AL - Sd.
            let m = wa.path.len();
            let want = (0..m)
                .filter(|&k| {
                    t.max_height_on_segment(wa.path[k], wa.path[(k + 1) % m])
                        .is_none_or(|h| h > 5.0)
                })
                .count();
            assert_eq!(a.f4, want, "{name} trial {trial}");
        }
        assert!(total > 1000, "{name}: the random paths must collide");
    }
}

#[test]
fn an_unvisited_checkpoint_counts_once_with_its_distance() {
    let t = Wall { wall_x: 2000.0 };
    let s = Settings::table2()
        .with_ceiling(50.0)
        .with_clearance(10.0)
        .with_radius(5.0)
        .with_sampling(Sampling::Points(4000));
    let ctrl = ring(16, [500.0, 500.0], 200.0);
    // The centre is 200 from the path; one checkpoint on the path.
    let cps = vec![[500.0, 500.0], ctrl[3]];
    let ev = evaluator(&t, &cps, &s);
    let mut ws = utility::Workspace::default();
    let u = ev.evaluate_points(&ctrl, &mut ws);
    assert_eq!(u.f2, 1, "f2 = {}", u.f2);
    // Brute-force distance to the sampled path.
    let samples = ClosedSpline::new(&ctrl).sample_vec(4000);
    let d = samples
        .iter()
        .map(|p| ((p.p[0] - 500.0).powi(2) + (p.p[1] - 500.0).powi(2)).sqrt())
        .fold(f64::INFINITY, f64::min);
    assert!((u.f3 - d).abs() < 0.05, "f3 {} vs {d}", u.f3);
    assert_eq!(u.f4, 0);
}

#[test]
fn sharp_turns_are_counted_at_control_points() {
    // Thin isosceles triangle: angles 20, 80, 80 degrees -> one turn below 60 degrees.
    let a = 20f64.to_radians();
    let tri = [
        [0.0, 0.0],
        [100.0, -100.0 * (a / 2.0).tan()],
        [100.0, 100.0 * (a / 2.0).tan()],
    ];
    assert_eq!(utility::sharp_turns(&tri, 60f64.to_radians().cos()), 1);
    assert_eq!(utility::sharp_turns(&tri, 85f64.to_radians().cos()), 3);
    // A regular hexagon (120 degrees everywhere) has none.
    assert_eq!(
        utility::sharp_turns(&ring(6, [0.0, 0.0], 1.0), 60f64.to_radians().cos()),
        0
    );
}

// ---------------------------------------------------------------- initial populations

#[test]
fn ga5_inserts_one_control_point_per_collided_section() {
    let (t, cps, s) = hills_problem(40, 21);
    // The paper's rule, with eq. 22's point count (the default mode's smart insertion and
    // detour repair are tested below).
    let s = s
        .with_population(6)
        .with_smart_insertion(false)
        .with_conservative(false)
        .with_detour(false);
    let problem = Problem {
        terrain: &t,
        checkpoints: cps.clone(),
        settings: s.clone(),
    };
    let ev = plan::ga::make_evaluator(&t, &cps, &s, false);
    let initial = init::initial_population(&problem, &s, &ev, Method::Ga5, 1);
    // The ACO baseline's collided sections, counted independently from the sample flags.
    let tour: Vec<[f64; 2]> = initial.aco_order.iter().map(|&i| cps[i]).collect();
    let mut ws = utility::Workspace::default();
    ev.evaluate_points(&tour, &mut ws);
    ev.mark_collisions(&mut ws);
    let mut sections: Vec<u32> = ws
        .piece
        .iter()
        .zip(&ws.hit)
        .filter(|(_, &h)| h)
        .map(|(&p, _)| p)
        .collect();
    sections.dedup();
    sections.sort_unstable();
    sections.dedup();
    assert!(
        !sections.is_empty(),
        "the test terrain must make the ACO spline collide"
    );
    assert_eq!(initial.inserted, sections.len());
    assert_eq!(initial.baseline.len(), 40 + sections.len());
    // Checkpoints stay in the design vector, in tour order; each insertion follows its section's
    // first control point.
    let mut k = 0;
    for (j, p) in tour.iter().enumerate() {
        assert_eq!(initial.baseline[k], *p);
        k += 1;
        if sections.contains(&(j as u32)) {
            k += 1;
        }
    }
    // Every individual has the grown dimension; individual 0 is the baseline itself.
    for ind in &initial.population {
        assert_eq!(ind.genome.len(), 2 * (40 + sections.len()));
    }
    assert_eq!(
        initial.population[0].genome,
        ev.normalise(&initial.baseline)
    );
    assert_eq!(initial.evaluations, 1 + 6);
}

/// GA_5's baseline loses the inserted points it does not need and keeps the ones it does:
/// a ring of checkpoints whose spline would bulge into a wall on the right, with one inserted
/// point there pulling it clear (needed) and one on the far left pushing it out (not needed).
#[test]
fn pruning_drops_the_inserted_points_the_path_does_not_need() {
    // Without the inner point the spline bulges to x = 742.9 between the checkpoints at
    // x = 731; with it, to 731.6.
    let t = Wall { wall_x: 738.0 };
    let s = wall_settings();
    let ring16 = ring(16, [500.0, 500.0], 250.0);
    // Checkpoints: the ring without its point at x = 750 (inside the wall).
    let cps: Vec<[f64; 2]> = ring16[1..].to_vec();
    let ev = evaluator(&t, &cps, &s);
    let mut ws = utility::Workspace::default();
    assert!(
        ev.evaluate_points(&cps, &mut ws).f4 > 0,
        "without the inner point the path must reach the wall"
    );
    let (inner, outer) = ([718.0, 500.0], [180.0, 560.0]);
    let mut ctrl = vec![inner];
    let mut layout = vec![None];
    for (i, c) in cps.iter().enumerate() {
        ctrl.push(*c);
        layout.push(Some(i));
        if i == 6 {
            ctrl.push(outer);
            layout.push(None);
        }
    }
    let before = ev.evaluate_points(&ctrl, &mut ws);
    assert_eq!(before.f4, 0, "the inner point must clear the wall");
    let mut evaluations = 0;
    let (pruned, tags) = init::prune_inserted(&ev, ctrl.clone(), layout, &mut ws, &mut evaluations);
    assert!(pruned.contains(&inner), "the needed point was dropped");
    assert!(!pruned.contains(&outer), "the detour point was kept");
    assert_eq!(pruned.len(), cps.len() + 1);
    // Every checkpoint keeps its control point, in order.
    let kept: Vec<usize> = tags.iter().flatten().copied().collect();
    assert_eq!(kept, (0..cps.len()).collect::<Vec<_>>());
    let after = ev.evaluate_points(&pruned, &mut ws);
    assert!(after.f < before.f && after.f4 == 0);
    // One evaluation of the start, then one per trial: two trials in the first pass (both
    // inserted points), one in the second (the inner point again).
    assert_eq!(evaluations, 4);
}

/// GA_5's baseline is polished by the pattern search before the GA only with
/// `polish_every_start` (the experiment's like-for-like protocol): never worse than without,
/// and its evaluations are counted (at most half the post-GA budget, plus the start). By
/// default (`plan`, issue #13.3) the GA starts from the repaired baseline unpolished and the
/// search runs after the GA: the budget costs nothing before it.
#[test]
fn ga5s_baseline_is_polished_before_the_ga_only_when_asked() {
    let (t, cps, s) = hills_problem(40, 21);
    let s = s.with_population(6).with_local_search(600);
    let go = |s: &Settings| {
        let problem = Problem {
            terrain: &t,
            checkpoints: cps.clone(),
            settings: s.clone(),
        };
        let ev = plan::ga::make_evaluator(&t, &cps, s, false);
        let i = init::initial_population(&problem, s, &ev, Method::Ga5, 1);
        let mut ws = utility::Workspace::default();
        (ev.evaluate_points(&i.baseline, &mut ws).f, i.evaluations)
    };
    let all = s.clone().with_polish_every_start(true);
    let (polished, n1) = go(&all);
    let (plain, n0) = go(&all.clone().with_local_search(0));
    assert!(polished < plain, "polish {polished} vs {plain}");
    assert!(n1 > n0 && n1 <= n0 + 300 + 1, "{n1} vs {n0}");
    let (default, n) = go(&s);
    assert_eq!(
        (default, n),
        (plain, n0),
        "no search before the GA by default"
    );
}

/// The ablation `polish_every_start`: GA_2..GA_4's starts are polished like GA_5's (their
/// evaluations counted), GA_1 has no start to polish, and by default only GA_5's is.
#[test]
fn every_aco_start_is_polished_only_when_asked() {
    let (t, cps, s) = hills_problem(40, 21);
    let s = s.with_population(6).with_local_search(600);
    let go = |s: &Settings, m: Method| {
        let problem = Problem {
            terrain: &t,
            checkpoints: cps.clone(),
            settings: s.clone(),
        };
        let ev = plan::ga::make_evaluator(&t, &cps, s, false);
        let i = init::initial_population(&problem, s, &ev, m, 1);
        let mut ws = utility::Workspace::default();
        let f = (!i.baseline.is_empty()).then(|| ev.evaluate_points(&i.baseline, &mut ws).f);
        (f, i.evaluations, i.population[0].genome.clone())
    };
    let mut all = s.clone();
    all = all.with_polish_every_start(true);
    for m in [Method::Ga2, Method::Ga3, Method::Ga4] {
        let (plain, n0, _) = go(&s, m);
        let (polished, n1, _) = go(&all, m);
        let (plain, polished) = (plain.unwrap(), polished.unwrap());
        assert!(polished < plain, "{m}: polish {polished} vs {plain}");
        // Pruning (GA_3/GA_4's inserted points) and the search: at most 300 + a few.
        assert!(
            n1 > n0 + 1 && n1 <= n0 + 300 + 2 + 3 * 41,
            "{m}: {n1} vs {n0}"
        );
        // Off in paper mode.
        let paper = all.clone().with_paper(true);
        let base = s.clone().with_paper(true);
        assert_eq!(go(&paper, m), go(&base, m), "{m}: paper mode");
    }
    assert_eq!(go(&s, Method::Ga1), go(&all, Method::Ga1));
    // GA_5's start too, only when asked (issue #13.3: by default the GA improves it).
    let (plain, n0, _) = go(&s, Method::Ga5);
    let (polished, n1, _) = go(&all, Method::Ga5);
    assert!(polished.unwrap() < plain.unwrap() && n1 > n0);
}

#[test]
fn ga3_and_ga4_insert_points_from_the_terrain_above_the_ceiling() {
    let (t, cps, s) = hills_problem(40, 21);
    let s = s.with_population(4);
    let problem = Problem {
        terrain: &t,
        checkpoints: cps.clone(),
        settings: s.clone(),
    };
    let ev = plan::ga::make_evaluator(&t, &cps, &s, false);
    let danger = init::danger_points(&problem, &s, &ev.bounds);
    assert!(danger
        .iter()
        .all(|p| t.height(p[0], p[1]).unwrap() > s.ceiling - s.clearance));
    for m in [Method::Ga3, Method::Ga4] {
        let i = init::initial_population(&problem, &s, &ev, m, 3);
        assert!(i.inserted > 0, "{m}");
        assert_eq!(i.baseline.len(), 40 + i.inserted);
    }
    let g1 = init::initial_population(&problem, &s, &ev, Method::Ga1, 3);
    assert_eq!(g1.population[0].genome.len(), 80);
    assert!(g1.aco_order.is_empty());
}

// ---------------------------------------------------------------- runs

#[test]
fn a_run_is_deterministic_for_a_seed_and_across_thread_counts() {
    let (t, cps, s) = hills_problem(20, 8);
    let problem = Problem {
        terrain: &t,
        checkpoints: cps,
        settings: s.with_generations(60).with_population(10),
    };
    let go = |threads: usize, seed: u64| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| plan::run(&problem, Method::Ga5, seed, &mut |_| {}).unwrap())
    };
    let a = serde_json::to_string(&go(1, 42)).unwrap();
    let b = serde_json::to_string(&go(2, 42)).unwrap();
    let c = serde_json::to_string(&go(2, 42)).unwrap();
    let d = serde_json::to_string(&go(2, 43)).unwrap();
    assert_eq!(a, b);
    assert_eq!(b, c);
    assert_ne!(a, d, "a different seed should give a different run");
}

/// Runs sharing one prepared problem (the experiment's way: caches and the detour's safe
/// grid built once) give exactly what separate `plan::run` calls give, in any order.
#[test]
fn runs_on_one_prepared_problem_match_separate_runs() {
    let (t, cps, s) = hills_problem(20, 8);
    for conservative in [false, true] {
        let problem = Problem {
            terrain: &t,
            checkpoints: cps.clone(),
            settings: s
                .clone()
                .with_ceiling(450.0)
                .with_conservative(conservative)
                .with_generations(30)
                .with_population(10),
        };
        let prepared = plan::Prepared::new(&problem).unwrap();
        for (method, seed) in [
            (Method::Ga5, 3),
            (Method::Ga2, 4),
            (Method::Ga5, 5),
            (Method::Ga5, 3),
        ] {
            let shared = prepared.run(method, seed, &mut |_| {}).unwrap();
            let alone = plan::run(&problem, method, seed, &mut |_| {}).unwrap();
            assert_eq!(
                serde_json::to_string(&shared).unwrap(),
                serde_json::to_string(&alone).unwrap(),
                "conservative {conservative}, {method:?} seed {seed}"
            );
        }
    }
}

#[test]
fn a_run_reports_consistent_history_and_counts() {
    let (t, cps, s) = hills_problem(40, 21);
    let g = 150;
    let problem = Problem {
        terrain: &t,
        checkpoints: cps.clone(),
        settings: s.with_generations(g),
    };
    let mut seen = 0;
    let r = plan::run(&problem, Method::Ga5, 7, &mut |_| seen += 1).unwrap();
    assert_eq!(seen, g + 1);
    assert_eq!(r.history.len(), g + 1);
    assert_eq!(r.generations, g);
    // p initial + the baseline checks/insertion trials, then (p - 1) per generation (the elite
    // is not re-evaluated).
    assert!(r.history[0].evaluations > 20);
    assert_eq!(
        r.evaluations,
        r.history[0].evaluations + 19 * g as u64 + r.local_search_evaluations
    );
    assert_eq!(
        r.history.last().unwrap().evaluations + r.local_search_evaluations,
        r.evaluations
    );
    for w in r.history.windows(2) {
        assert!(
            w[1].best_fitness >= w[0].best_fitness,
            "elitism keeps the best"
        );
    }
    // The path is at most half a cell apart and the reported terms are consistent.
    for k in 0..r.path.len() {
        let (a, b) = (r.path[k], r.path[(k + 1) % r.path.len()]);
        assert!(((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt() <= 15.0 + 1e-6);
    }
    let mut order = r.order.clone();
    order.sort_unstable();
    assert_eq!(order, (0..40).collect::<Vec<_>>());
    assert_eq!(r.unvisited.len(), r.utility.f2);
    assert_eq!(r.control_points.len(), 40 + r.inserted);
    // Never worse than its own initial population (elitism). Strict improvement is not
    // guaranteed in the default mode: the detour-repaired GA_5 baseline can already be a local
    // optimum the GA's moves do not beat (the pattern search after it usually does).
    assert!(r.history.last().unwrap().best_fitness >= r.history[0].best_fitness);
}

#[test]
fn detour_repair_gives_ga5_a_collision_free_start_and_result() {
    let (t, cps, s) = hills_problem(40, 21);
    let problem = Problem {
        terrain: &t,
        checkpoints: cps.clone(),
        settings: s.clone().with_generations(100),
    };
    let ev = plan::ga::make_evaluator(&t, &cps, &s, false);
    // The paper's insertion alone leaves the baseline collided on this terrain ...
    let paper_like = s.clone().with_conservative(false).with_detour(false);
    let ev_points = plan::ga::make_evaluator(&t, &cps, &paper_like, false);
    let plain = init::initial_population(
        &Problem {
            terrain: &t,
            checkpoints: cps.clone(),
            settings: paper_like.clone(),
        },
        &paper_like,
        &ev_points,
        Method::Ga5,
        1,
    );
    let mut ws = utility::Workspace::default();
    let before = ev.evaluate_points(&plain.baseline, &mut ws);
    assert!(
        before.f4 > 0,
        "the test terrain must make the baseline collide"
    );
    // ... the default mode reroutes it around the hills before the GA starts.
    let initial = init::initial_population(&problem, &s, &ev, Method::Ga5, 1);
    let after = ev.evaluate_points(&initial.baseline, &mut ws);
    assert!(after.f4 < before.f4, "{} -> {}", before.f4, after.f4);
    // Every checkpoint keeps its control point (anchored ones are tagged in the layout).
    let tagged: Vec<usize> = initial.layout.iter().flatten().copied().collect();
    let mut sorted = tagged.clone();
    sorted.sort_unstable();
    assert_eq!(sorted, (0..40).collect::<Vec<_>>());
    // And the final path is collision-free against the terrain itself (piece by piece).
    let r = plan::run(&problem, Method::Ga5, 1, &mut |_| {}).unwrap();
    assert_eq!(r.utility.f4, 0, "{:?}", r.utility);
    let limit = s.ceiling - s.clearance;
    let n = r.path.len();
    for k in 0..n {
        let h = t
            .max_height_on_segment(r.path[k], r.path[(k + 1) % n])
            .unwrap();
        assert!(
            h <= limit,
            "piece {k} at {:?}: ground {h} > {limit}",
            r.path[k]
        );
    }
}

#[test]
fn early_stop_only_outside_paper_mode() {
    let (t, cps, s) = hills_problem(12, 30);
    let s = s
        .with_ceiling(2000.0) // nothing collides: feasible quickly
        .with_generations(2000)
        .with_population(8)
        .with_stall_generations(Some(30));
    let p = Problem {
        terrain: &t,
        checkpoints: cps.clone(),
        settings: s.clone(),
    };
    let r = plan::run(&p, Method::Ga2, 1, &mut |_| {}).unwrap();
    assert!(r.generations < 2000, "stopped at {}", r.generations);
    assert!(r.utility.feasible());
    let p = Problem {
        terrain: &t,
        checkpoints: cps,
        settings: s.with_generations(200).with_paper(true),
    };
    let r = plan::run(&p, Method::Ga2, 1, &mut |_| {}).unwrap();
    assert_eq!(r.generations, 200);
}

// ---------------------------------------------------------------- refusals

fn refuse(t: &dyn Terrain, cps: Vec<[f64; 2]>, s: Settings) -> PlanError {
    let p = Problem {
        terrain: t,
        checkpoints: cps,
        settings: s,
    };
    let mut called = false;
    let e = plan::run(&p, Method::Ga5, 1, &mut |_| called = true).unwrap_err();
    assert!(!called, "refused before any GA ran");
    e
}

#[test]
fn infeasible_input_is_refused_before_any_ga_runs() {
    let t = Wall { wall_x: 800.0 };
    let ok = Settings::table2()
        .with_ceiling(50.0)
        .with_clearance(10.0)
        .with_generations(5);
    let good = vec![[100.0, 100.0], [500.0, 200.0], [300.0, 600.0]];
    assert!(matches!(
        refuse(&t, good[..2].to_vec(), ok.clone()),
        PlanError::TooFewCheckpoints(2)
    ));
    let mut nan = good.clone();
    nan[1][0] = f64::NAN;
    assert!(matches!(
        refuse(&t, nan, ok.clone()),
        PlanError::BadCheckpoint { index: 1, .. }
    ));
    let mut out = good.clone();
    out[2] = [1500.0, 10.0];
    let e = refuse(&t, out, ok.clone());
    assert!(matches!(e, PlanError::OutsideTerrain { index: 2, .. }));
    assert!(!e.is_infeasible());
    let mut high = good.clone();
    high[0] = [900.0, 500.0]; // on the wall: 100 m ground above a 50 m ceiling
    let e = refuse(&t, high, ok.clone());
    assert!(
        matches!(e, PlanError::CheckpointTooHigh { index: 0, .. }),
        "{e}"
    );
    assert!(e.is_infeasible());
    assert!(e.to_string().contains("checkpoint #1"));
    // Ground 0, ceiling 50, clearance 60: within Sd of AL.
    let e = refuse(&t, good.clone(), ok.clone().with_clearance(60.0));
    assert!(matches!(e, PlanError::CheckpointTooHigh { .. }));
    for s in [
        ok.clone().with_ceiling(f64::NAN),
        ok.clone().with_radius(f64::NAN),
        ok.clone().with_clearance(f64::INFINITY),
        ok.clone().with_weights([10.0, f64::NAN, 1.0, 1.0, 1.0]),
        ok.clone().with_mutation_amplitude(f64::NAN),
        ok.clone().with_max_turn_deg(f64::NAN),
        ok.clone().with_population(1),
        ok.clone().with_sampling(Sampling::Spacing(f64::NAN)),
    ] {
        assert!(
            matches!(
                refuse(&t, good.clone(), s),
                PlanError::InvalidParameter { .. }
            ),
            "NaN/invalid parameter refused"
        );
    }
}

/// The 1000 m square plain at height 0 with ground 100 m high where the predicate holds.
struct HighGround(fn(f64, f64) -> bool);

impl Terrain for HighGround {
    fn bounds(&self) -> Rect {
        square(1000.0)
    }
    fn height(&self, x: f64, y: f64) -> Option<f64> {
        if !self.bounds().contains(x, y) {
            return None;
        }
        Some(if (self.0)(x, y) { 100.0 } else { 0.0 })
    }
    fn cell_size(&self) -> f64 {
        5.0
    }
    fn height_range(&self) -> (f64, f64) {
        (0.0, 100.0)
    }
}

/// A barrier across `y` in [400, 450] from `x` = 0 to 900: the way from south to north is
/// round its east end.
const BARRIER: HighGround = HighGround(|x, y| (400.0..=450.0).contains(&y) && x <= 900.0);

/// `Settings::domain` is the design area when given: points whose own box (with its margin)
/// the barrier cuts in two are refused as disconnected, and plan over the whole terrain, which
/// holds the way round (what a sortie whose box cuts its home off is planned again over).
#[test]
fn a_given_domain_joins_points_their_own_box_cuts_off() {
    let t = BARRIER;
    let s = Settings::table2()
        .with_ceiling(50.0)
        .with_clearance(10.0)
        .with_radius(5.0)
        .with_generations(5);
    let cps = vec![
        [300.0, 200.0],
        [250.0, 600.0],
        [350.0, 650.0],
        [300.0, 700.0],
    ];
    let e = refuse(&t, cps.clone(), s.clone());
    assert!(matches!(e, PlanError::Disconnected { .. }), "{e}");
    let mut wide = s.clone();
    wide.domain = Some(square(1000.0));
    assert_eq!(plan::ga::domain(&t, &cps, &wide), square(1000.0));
    let p = Problem {
        terrain: &t,
        checkpoints: cps,
        settings: wide,
    };
    let r = plan::run(&p, Method::Ga5, 1, &mut |_| {}).expect("planned over the given domain");
    assert!(r.unvisited.is_empty(), "{:?}", r.unvisited);
    assert_eq!(r.utility.f4, 0, "the path goes round the barrier's end");
}

// ---------------------------------------------------------------- the `plan` command

use crate::support;

/// True (after printing a skip line) when the DEM/checkpoint readers this command needs are not
/// built in this tree yet (they are another work item; after the merge this never skips).
fn readers_missing(test: &str, out: &std::process::Output) -> bool {
    let err = support::stderr(out);
    if err.contains("not yet implemented") {
        eprintln!("SKIPPED {test}: the DEM/checkpoint readers are not built in this tree");
        return true;
    }
    false
}

/// A plane's bare plan on the bundled tile says which take-off headings clear the terrain, and
/// a pitch outside (0, 90) degrees is refused before planning, so nothing is written.
#[test]
fn plane_plan_reports_its_climb_out_headings() {
    let dir = support::tempdir();
    let out_dir = dir.path().join("out");
    let out = out_dir.to_str().unwrap();
    let o = support::run(&["plan", "--vehicle", "plane", "--seed", "3", "--out", out]);
    assert!(o.status.success(), "{}", support::stderr(&o));
    let err = support::stderr(&o);
    let line = err
        .lines()
        .find(|l| l.contains("take-off climb at 15 deg pitch reaches the flight altitude"))
        .unwrap_or_else(|| panic!("{err}"))
        .to_string();
    // `check` finds the same headings in the written file, on the DEM in latitude/longitude.
    let mission = out_dir.join("mission.plan");
    let tile = support::bundled_tile();
    let c = support::run(&[
        "check",
        mission.to_str().unwrap(),
        "--dem",
        tile.to_str().unwrap(),
        "--clearance",
        "50",
        "--json",
    ]);
    assert_eq!(c.status.code(), Some(0), "{}", support::stdout(&c));
    let v: serde_json::Value = serde_json::from_str(&support::stdout(&c)).unwrap();
    let notes: Vec<&str> = v["notes"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|n| n.as_str())
        .collect();
    let headings = |s: &str| s.split_once("; ").map(|(_, rest)| rest.to_string());
    assert!(
        notes
            .iter()
            .any(|n| n.starts_with("take-off climb") && headings(n) == headings(&line)),
        "plan said {line:?}; check said {notes:?}"
    );
    let bad = dir.path().join("bad");
    let o = support::run(&[
        "plan",
        "--vehicle",
        "plane",
        "--takeoff-pitch",
        "95",
        "--out",
        bad.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(
        support::stderr(&o).contains("--takeoff-pitch"),
        "{}",
        support::stderr(&o)
    );
    // Refused before planning as a bad flag (exit 2, issue 14.5): nothing at all is written.
    assert_eq!(o.status.code(), Some(2));
    assert!(!bad.exists(), "a bad flight flag wrote {}", bad.display());
}

#[test]
fn plan_refuses_bad_numbers_before_reading_files() {
    let dir = support::tempdir();
    let out_dir = dir.path().join("out");
    let o = support::run(&[
        "plan",
        "--ceiling",
        "NaN",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    // A NaN flag is a usage error (exit 2, as the README says; issue 14.5).
    assert_eq!(o.status.code(), Some(2), "{}", support::stderr(&o));
    assert!(support::stderr(&o).contains("ceiling"));
    let o = support::run(&["plan", "--population", "1"]);
    assert_eq!(o.status.code(), Some(2));
    let o = support::run(&["plan", "--weights", "1,2,3"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "malformed --weights is a usage error"
    );
    let o = support::run(&["plan", "--method", "ga9"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(!out_dir.exists(), "nothing written on refusal");
}

#[test]
fn plan_refuses_a_missing_checkpoint_file_and_outside_checkpoints() {
    let dir = support::tempdir();
    let missing = dir.path().join("nope.csv");
    let tile = support::bundled_tile();
    let o = support::run(&[
        "plan",
        "--dem",
        tile.to_str().unwrap(),
        "--checkpoints",
        missing.to_str().unwrap(),
        "--out",
        dir.path().join("o").to_str().unwrap(),
    ]);
    if readers_missing("plan_refuses_a_missing_checkpoint_file", &o) {
        return;
    }
    assert_eq!(o.status.code(), Some(3), "{}", support::stderr(&o));
    assert!(support::stderr(&o).contains("nope.csv"));
    // Three checkpoints, one in the Atlantic: outside the bundled Colorado tile.
    let csv = dir.path().join("far.csv");
    std::fs::write(
        &csv,
        "lat,lon,name\n40.30,-105.70,a\n40.35,-105.65,b\n30.0,-40.0,atlantic\n",
    )
    .unwrap();
    let o = support::run(&[
        "plan",
        "--dem",
        tile.to_str().unwrap(),
        "--checkpoints",
        csv.to_str().unwrap(),
        "--out",
        dir.path().join("o").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(3), "{}", support::stderr(&o));
    assert!(
        support::stderr(&o).contains("atlantic"),
        "{}",
        support::stderr(&o)
    );
}

fn haversine_m(a: &[f64], b: &[f64]) -> f64 {
    let r = 6_371_000.0;
    let (la1, la2) = (a[0].to_radians(), b[0].to_radians());
    let dla = la2 - la1;
    let dlo = (b[1] - a[1]).to_radians();
    let h = (dla / 2.0).sin().powi(2) + la1.cos() * la2.cos() * (dlo / 2.0).sin().powi(2);
    2.0 * r * h.sqrt().asin()
}

#[test]
fn bare_plan_on_the_bundled_tile_writes_a_consistent_plan() {
    let root = support::root();
    if !root.join("missions/rmnp-40.csv").exists() {
        eprintln!("SKIPPED bare_plan: missions/rmnp-40.csv is not in this tree yet");
        return;
    }
    let dir = support::tempdir();
    let run = |name: &str| {
        let out = dir.path().join(name);
        let o = support::run(&["plan", "--seed", "5", "--out", out.to_str().unwrap()]);
        (o, out)
    };
    let (o, out) = run("a");
    if readers_missing("bare_plan_on_the_bundled_tile", &o) {
        return;
    }
    // Exit 0 with a collision-free path, or 4 (infeasible) when the best path still collides;
    // plan.json and convergence.csv are written either way.
    let code = o.status.code();
    assert!(
        code == Some(0) || code == Some(4),
        "{}",
        support::stderr(&o)
    );
    let summary = support::stdout(&o);
    for word in ["km", "unvisited", "clearance", "evaluations"] {
        assert!(summary.contains(word), "summary lacks {word}: {summary}");
    }
    let text = std::fs::read_to_string(out.join("plan.json")).unwrap();
    let j: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(j["method"], "ga5");
    assert_eq!(j["seed"], 5);
    let n = j["checkpoints"].as_array().unwrap().len();
    assert_eq!(n, 40);
    assert_eq!(support::sorted_order(&j), (0..n as u64).collect::<Vec<_>>());
    // The bundled tile has 0.00211 deg (about 234.6 m) by 0.00275 deg (about 233.3 m) posts.
    let cell = j["dem_cell_m"].as_f64().unwrap();
    assert!(cell > 200.0 && cell < 240.0, "cell {cell}");
    let path = j["path"].as_array().unwrap();
    assert!(path.len() > 100);
    let pts: Vec<Vec<f64>> = path
        .iter()
        .map(|p| {
            p.as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect()
        })
        .collect();
    for (k, p) in pts.iter().enumerate() {
        assert_eq!(p.len(), 3);
        assert!((p[2] - 3700.0).abs() < 1e-9, "altitude is the ceiling");
        let q = &pts[(k + 1) % pts.len()];
        let d = haversine_m(p, q);
        assert!(d <= 0.5 * cell * 1.01, "step {k}: {d} m > half a cell");
        assert!(p[0] > 40.15 && p[0] < 40.56 && p[1] > -105.92 && p[1] < -105.49);
    }
    let cps = j["control_points"].as_array().unwrap();
    assert_eq!(cps.len() as u64, n as u64 + j["inserted"].as_u64().unwrap());
    let u = &j["utility"];
    let f = u["f"].as_f64().unwrap();
    assert!((u["fitness"].as_f64().unwrap() - 1.0 / f).abs() < 1e-12 / f);
    for k in ["f1", "f3", "f5"] {
        assert!(u[k].as_f64().is_some(), "utility.{k}");
    }
    // The counts are JSON integers.
    for k in ["f2", "f4"] {
        assert!(u[k].as_u64().is_some(), "utility.{k} = {}", u[k]);
    }
    let f4 = u["f4"].as_u64().unwrap();
    if code == Some(4) {
        assert!(f4 > 0);
        assert!(support::stderr(&o).contains("closer than"));
    } else {
        assert_eq!(f4, 0);
        assert!(j["min_clearance_m"].as_f64().is_some());
    }
    assert!(
        j["unvisited"].as_array().unwrap().is_empty(),
        "GA_5 anchors every checkpoint within Rc"
    );
    let gens = j["generations"].as_u64().unwrap();
    let evals = j["evaluations"].as_u64().unwrap();
    // convergence.csv, read with an independent CSV parser.
    let mut rd = csv::Reader::from_path(out.join("convergence.csv")).unwrap();
    assert_eq!(
        rd.headers().unwrap().iter().collect::<Vec<_>>(),
        ["generation", "evaluations", "best_fitness"]
    );
    let rows: Vec<(u64, u64, f64)> = rd
        .records()
        .map(|r| {
            let r = r.unwrap();
            (
                r[0].parse().unwrap(),
                r[1].parse().unwrap(),
                r[2].parse().unwrap(),
            )
        })
        .collect();
    assert_eq!(rows.len() as u64, gens + 1);
    // The history counts the GA; the final local search's evaluations come on top.
    let local = j["local_search_evaluations"].as_u64().unwrap();
    assert_eq!(rows.last().unwrap().1 + local, evals);
    for w in rows.windows(2) {
        assert_eq!(w[1].0, w[0].0 + 1);
        assert!(w[1].2 >= w[0].2);
    }
    // Same seed, same plan.
    let (o2, out2) = run("b");
    assert_eq!(o2.status.code(), code);
    let mut j2: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out2.join("plan.json")).unwrap()).unwrap();
    let mut j1 = j.clone();
    j1["elapsed_s"] = serde_json::Value::Null;
    j2["elapsed_s"] = serde_json::Value::Null;
    j1["step_seconds"] = serde_json::Value::Null;
    j2["step_seconds"] = serde_json::Value::Null;
    assert_eq!(j1, j2);
}

#[test]
fn anchored_checkpoints_are_always_visited_outside_paper_mode() {
    let (t, cps, s) = hills_problem(30, 12);
    let p = Problem {
        terrain: &t,
        checkpoints: cps.clone(),
        settings: s.clone().with_generations(100).with_population(10),
    };
    for m in [Method::Ga2, Method::Ga5] {
        let r = plan::run(&p, m, 3, &mut |_| {}).unwrap();
        assert!(r.unvisited.is_empty(), "{m}: {:?}", r.unvisited);
        assert_eq!(r.utility.f2, 0);
    }
    // The projection keeps a control point within the (elliptic, normalised) disk.
    let a = plan::ga::Anchors {
        centres: vec![Some([0.5, 0.5]), None],
        rx: 0.01,
        ry: 0.02,
    };
    let mut g = vec![0.9, 0.1, 0.9, 0.1];
    a.project(&mut g);
    let (dx, dy) = ((g[0] - 0.5) / 0.01, (g[1] - 0.5) / 0.02);
    assert!((dx * dx + dy * dy).sqrt() <= 1.0 + 1e-12);
    assert_eq!(&g[2..], &[0.9, 0.1], "free points are untouched");
    // Paper mode has no anchoring.
    let ev = plan::ga::make_evaluator(&t, &cps, &s, false);
    let pp = Problem {
        terrain: &t,
        checkpoints: cps.clone(),
        settings: s.clone().with_paper(true).with_population(4),
    };
    let i = init::initial_population(&pp, &pp.settings, &ev, Method::Ga2, 1);
    assert!(i.anchors.is_none());
}

#[test]
fn degenerate_checkpoint_sets_do_not_panic() {
    let t = Wall { wall_x: 900.0 };
    let s = Settings::table2()
        .with_ceiling(50.0)
        .with_clearance(10.0)
        .with_radius(5.0)
        .with_generations(20)
        .with_population(6);
    for cps in [
        vec![[100.0, 100.0]; 3],
        vec![
            [100.0, 100.0],
            [200.0, 100.0],
            [300.0, 100.0],
            [400.0, 100.0],
        ],
        vec![[100.0, 100.0], [100.0, 100.0], [300.0, 300.0]],
    ] {
        for m in Method::ALL {
            let p = Problem {
                terrain: &t,
                checkpoints: cps.clone(),
                settings: s.clone(),
            };
            let r = plan::run(&p, m, 1, &mut |_| {}).unwrap();
            assert!(r.utility.f.is_finite());
            assert!(r.path.iter().all(|q| q[0].is_finite() && q[1].is_finite()));
        }
    }
}

#[test]
fn smart_insertion_reduces_the_baseline_collisions() {
    let (t, cps, s) = hills_problem(40, 21);
    // The insertion rule alone: no detour repair, pruning or polish after it (the polish
    // moves the checkpoints' control points within their anchors).
    let s = s
        .with_population(4)
        .with_smart_insertion(true)
        .with_detour(false);
    let problem = Problem {
        terrain: &t,
        checkpoints: cps.clone(),
        settings: s.clone(),
    };
    let ev = plan::ga::make_evaluator(&t, &cps, &s, false);
    let smart = init::initial_population(&problem, &s, &ev, Method::Ga5, 1);
    let plain_s = s.clone().with_smart_insertion(false);
    let plain = init::initial_population(&problem, &plain_s, &ev, Method::Ga5, 1);
    let mut ws = utility::Workspace::default();
    let tour: Vec<[f64; 2]> = smart.aco_order.iter().map(|&i| cps[i]).collect();
    let before = ev.evaluate_points(&tour, &mut ws);
    let u_plain = ev.evaluate_points(&plain.baseline, &mut ws);
    let u_smart = ev.evaluate_points(&smart.baseline, &mut ws);
    assert!(before.f4 > 0);
    assert!(
        u_smart.f4 <= u_plain.f4 && u_smart.f <= before.f,
        "{u_smart:?} vs {u_plain:?}"
    );
    // Checkpoints stay in the vector in tour order.
    let kept: Vec<[f64; 2]> = smart
        .baseline
        .iter()
        .zip(&smart.layout)
        .filter(|(_, l)| l.is_some())
        .map(|(p, _)| *p)
        .collect();
    assert_eq!(kept, tour);
    assert!(smart.evaluations > plain.evaluations, "trials are counted");
}

/// A ring-shaped ridge between radii 300 and 350 around (500, 500).
const RING: HighGround = HighGround(|x, y| {
    let r = ((x - 500.0).powi(2) + (y - 500.0).powi(2)).sqrt();
    (300.0..=350.0).contains(&r)
});

#[test]
fn checkpoints_cut_off_by_high_ground_are_refused_with_the_needed_ceiling() {
    let cps = vec![[500.0, 500.0], [50.0, 50.0], [950.0, 80.0], [900.0, 950.0]];
    let s = Settings::table2()
        .with_ceiling(60.0)
        .with_clearance(10.0)
        .with_radius(5.0)
        .with_generations(5)
        .with_population(4);
    let e = refuse(&RING, cps.clone(), s.clone());
    match &e {
        PlanError::Disconnected {
            cut_off, needed, ..
        } => {
            assert_eq!(cut_off, &vec![0]);
            let n = needed.unwrap();
            assert!((n - 110.0).abs() <= 1.5, "needed ceiling {n}");
        }
        other => panic!("expected Disconnected, got {other}"),
    }
    assert!(e.is_infeasible());
    assert!(e.to_string().contains("#1"), "{e}");
    // High enough, or in paper mode, it plans.
    let p = Problem {
        terrain: &RING,
        checkpoints: cps.clone(),
        settings: s.clone().with_ceiling(115.0),
    };
    assert!(plan::run(&p, Method::Ga2, 1, &mut |_| {}).is_ok());
    let p = Problem {
        terrain: &RING,
        checkpoints: cps,
        settings: s.with_paper(true),
    };
    assert!(plan::run(&p, Method::Ga2, 1, &mut |_| {}).is_ok());
}

/// Issue #13.6: with stderr not a terminal (piped here), `plan` prints progress lines with the
/// generation, evaluations, best f, the best path's length and its collided points;
/// `TERRAPLAN_PROGRESS_EVERY=0` asks for one every generation (no timing is asserted). plan.json
/// reports the GA's start, its end and the final path (issue #13.3), and the summary says what
/// the GA gained.
#[test]
fn piped_plan_prints_progress_lines_and_reports_the_ga_gain() {
    let dir = support::tempdir();
    let out = dir.path().join("out");
    let o = std::process::Command::new(support::bin())
        .current_dir(support::root())
        .env("TERRAPLAN_PROGRESS_EVERY", "0")
        .args(["plan", "--generations", "30", "--seed", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let err = support::stderr(&o);
    assert!(o.status.success(), "{err}");
    let lines: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("planning ga5: generation "))
        .collect();
    assert!(lines.len() >= 30, "one line per generation: {err}");
    let mut last_gen = None;
    for l in &lines {
        // planning ga5: generation G/30, E evaluations, best f F (fitness X), length L km,
        // C collided points, T s
        let rest = l.strip_prefix("planning ga5: generation ").unwrap();
        let (gen, rest) = rest.split_once("/30, ").expect(l);
        let gen: usize = gen.parse().expect(l);
        let (evals, rest) = rest.split_once(" evaluations, best f ").expect(l);
        let _: u64 = evals.parse().expect(l);
        let (f, rest) = rest.split_once(" (fitness ").expect(l);
        let f: f64 = f.parse().expect(l);
        let (fit, rest) = rest.split_once("), length ").expect(l);
        let fit: f64 = fit.parse().expect(l);
        assert!((f * fit - 1.0).abs() < 1e-3, "{l}");
        let (km, rest) = rest.split_once(" km, ").expect(l);
        let km: f64 = km.parse().expect(l);
        assert!(
            km > 100.0 && km < 400.0,
            "the bundled survey is about 200 km: {l}"
        );
        let (collided, rest) = rest.split_once(" collided points, ").expect(l);
        let _: usize = collided.parse().expect(l);
        let secs = rest.strip_suffix(" s").expect(l);
        let _: f64 = secs.parse().expect(l);
        assert!(
            last_gen.is_none_or(|g| gen > g),
            "generations increase: {l}"
        );
        last_gen = Some(gen);
    }
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("plan.json")).unwrap()).unwrap();
    for k in ["start", "evolved", "final"] {
        for t in ["f", "f1", "f2", "f3", "f4", "f5", "fitness", "length_m"] {
            assert!(j[k][t].is_number(), "plan.json {k}.{t}");
        }
        assert_eq!(j[k]["f1"], j[k]["length_m"]);
    }
    assert_eq!(j["final"]["f"], j["utility"]["f"]);
    let summary = support::stdout(&o);
    assert!(summary.contains("GA: fitness "), "{summary}");
    assert!(summary.contains(" km; after polish"), "{summary}");
}
