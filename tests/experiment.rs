//! Integration tests: experiment (terrains of the paper, protocol, TSP fixtures).

use terraplan::experiment::{self, Environment};
use terraplan::terrain::bezier::{bernstein_all, BezierSpec, BezierTerrain};
use terraplan::terrain::urban::{segment_hits_rect, Prism, UrbanSpec, UrbanTerrain};
use terraplan::terrain::{Rect, Terrain};

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

const RURAL: [&str; 3] = ["rural-1", "rural-2", "rural-3"];
const URBAN: [&str; 2] = ["urban-1", "urban-2"];

fn closed_len(pts: &[[f64; 2]], order: &[usize]) -> f64 {
    let n = order.len();
    (0..n)
        .map(|i| {
            let a = pts[order[i]];
            let b = pts[order[(i + 1) % n]];
            (a[0] - b[0]).hypot(a[1] - b[1])
        })
        .sum()
}

/// Independent reference tour (nearest neighbour + 2-opt), standing in for the ACO tour when
/// checking that the presets make an ordered tour collide.
fn reference_tour(pts: &[[f64; 2]]) -> Vec<usize> {
    let n = pts.len();
    let d = |i: usize, j: usize| (pts[i][0] - pts[j][0]).hypot(pts[i][1] - pts[j][1]);
    let mut order = vec![0usize];
    let mut used = vec![false; n];
    used[0] = true;
    for _ in 1..n {
        let last = *order.last().unwrap();
        let next = (0..n)
            .filter(|&j| !used[j])
            .min_by(|&a, &b| d(last, a).total_cmp(&d(last, b)))
            .unwrap();
        used[next] = true;
        order.push(next);
    }
    loop {
        let mut improved = false;
        for i in 0..n - 1 {
            for j in i + 2..n {
                let (a, b) = (order[i], order[i + 1]);
                let (c, e) = (order[j], order[(j + 1) % n]);
                if a == e {
                    continue;
                }
                if d(a, c) + d(b, e) + 1e-12 < d(a, b) + d(c, e) {
                    order[i + 1..=j].reverse();
                    improved = true;
                }
            }
        }
        if !improved {
            break;
        }
    }
    order
}

/// Independent closed cubic spline through `pts` (centripetal knots, periodic end conditions,
/// as MATLAB `cscvn` for a closed curve), sampled `per` points per section: returns the samples
/// of each section.
fn closed_spline_sections(pts: &[[f64; 2]], per: usize) -> Vec<Vec<[f64; 2]>> {
    let n = pts.len();
    let h: Vec<f64> = (0..n)
        .map(|i| {
            let (a, b) = (pts[i], pts[(i + 1) % n]);
            (a[0] - b[0]).hypot(a[1] - b[1]).sqrt().max(1e-9)
        })
        .collect();
    let mut m = nalgebra::DMatrix::<f64>::zeros(n, n);
    for i in 0..n {
        let hp = h[(i + n - 1) % n];
        m[(i, (i + n - 1) % n)] += hp;
        m[(i, i)] += 2.0 * (hp + h[i]);
        m[(i, (i + 1) % n)] += h[i];
    }
    let lu = m.lu();
    let mut second = [vec![0.0; n], vec![0.0; n]];
    for (k, sec) in second.iter_mut().enumerate() {
        let rhs = nalgebra::DVector::from_fn(n, |i, _| {
            let y0 = pts[(i + n - 1) % n][k];
            let y1 = pts[i][k];
            let y2 = pts[(i + 1) % n][k];
            6.0 * ((y2 - y1) / h[i] - (y1 - y0) / h[(i + n - 1) % n])
        });
        let sol = lu.solve(&rhs).expect("periodic spline system");
        sec.copy_from_slice(sol.as_slice());
    }
    (0..n)
        .map(|i| {
            let j = (i + 1) % n;
            let hi = h[i];
            (0..per)
                .map(|s| {
                    let t = hi * s as f64 / per as f64;
                    let u = hi - t;
                    let mut p = [0.0; 2];
                    for k in 0..2 {
                        let (mi, mj) = (second[k][i], second[k][j]);
                        let (yi, yj) = (pts[i][k], pts[j][k]);
                        p[k] = mi * u.powi(3) / (6.0 * hi)
                            + mj * t.powi(3) / (6.0 * hi)
                            + (yi / hi - mi * hi / 6.0) * u
                            + (yj / hi - mj * hi / 6.0) * t;
                    }
                    p
                })
                .collect()
        })
        .collect()
}

/// Sections of the closed spline through the tour-ordered checkpoints with a point closer than
/// Sd to the ground at the ceiling (or off the terrain).
fn collided_sections(
    terrain: &dyn Terrain,
    cps: &[[f64; 2]],
    order: &[usize],
    ceiling: f64,
    clearance: f64,
) -> usize {
    let pts: Vec<[f64; 2]> = order.iter().map(|&i| cps[i]).collect();
    closed_spline_sections(&pts, 40)
        .iter()
        .filter(|sec| {
            sec.iter().any(|p| {
                terrain
                    .height(p[0], p[1])
                    .is_none_or(|h| ceiling - h < clearance)
            })
        })
        .count()
}

/// Number of tour legs whose ground rises within Sd of the ceiling.
fn collided_legs(env: &Environment, order: &[usize]) -> usize {
    let n = order.len();
    let limit = env.settings.ceiling - env.settings.clearance;
    (0..n)
        .filter(|&i| {
            let a = env.checkpoints[order[i]];
            let b = env.checkpoints[order[(i + 1) % n]];
            env.terrain.max_height_on_segment(a, b).unwrap() >= limit
        })
        .count()
}

#[test]
fn bezier_presets_have_expected_shape_and_bounds() {
    for name in RURAL {
        let t = BezierTerrain::preset(name).unwrap();
        let b = t.bounds();
        assert_eq!(t.units(), "units");
        assert!(b.width() > 0.0 && b.height() > 0.0);
        let (lo, hi) = t.height_range();
        assert!(
            lo >= 0.0 && hi <= t.spec().z_max,
            "{name}: range {lo}..{hi}"
        );
        assert!(
            hi > 20.0 && lo < 20.0,
            "{name}: AL=20 must cut the terrain ({lo}..{hi})"
        );
        assert!(t.height(b.x_max + 1e-9, 0.0).is_none());
        assert!(t.height(-1e-9, 0.0).is_none());
        assert!(t.height(0.0, f64::NAN).is_none());
        assert!(t.height(b.x_max, b.y_max).is_some());
        // Corners of a Bezier surface are the corner control heights.
        let z = t.control_heights();
        let nv = t.spec().degree_v + 1;
        approx::assert_abs_diff_eq!(t.height(0.0, 0.0).unwrap(), z[0], epsilon = 1e-9);
        approx::assert_abs_diff_eq!(
            t.height(b.x_max, 0.0).unwrap(),
            z[t.spec().degree_u * nv],
            epsilon = 1e-9
        );
        // Fraction of the ground above AL: enough to matter, not a wall.
        let pts = t.grid_points(10_000);
        let above = pts.iter().filter(|p| p[2] > 20.0).count() as f64 / pts.len() as f64;
        eprintln!(
            "{name}: heights {lo:.2}..{hi:.2}, {:.0}% above AL",
            100.0 * above
        );
        assert!((0.1..0.4).contains(&above), "{name}: {above}");
    }
}

#[test]
fn bezier_interpolation_matches_direct_bernstein_evaluation() {
    let mut rng = Pcg64::seed_from_u64(7);
    for name in RURAL {
        let t = BezierTerrain::preset(name).unwrap();
        let s = t.spec().size;
        let mut worst = 0.0_f64;
        for _ in 0..2000 {
            let (x, y) = (rng.random::<f64>() * s, rng.random::<f64>() * s);
            let fast = t.height(x, y).unwrap();
            let exact = t.height_exact(x, y).unwrap();
            worst = worst.max((fast - exact).abs());
        }
        assert!(worst < 0.01, "{name}: worst interpolation error {worst}");
    }
    // Independent evaluation of eq. 3 for one small hand-made surface: degree (1, 1) is bilinear.
    let spec = BezierSpec {
        size: 2.0,
        degree_u: 1,
        degree_v: 1,
        z_max: 10.0,
        seed: 3,
        grid_posts: 5,
    };
    let t = BezierTerrain::new(spec);
    let z = t.control_heights().to_vec();
    let (u, v) = (0.3, 0.8);
    let want =
        (1.0 - u) * (1.0 - v) * z[0] + (1.0 - u) * v * z[1] + u * (1.0 - v) * z[2] + u * v * z[3];
    approx::assert_abs_diff_eq!(t.height(2.0 * u, 2.0 * v).unwrap(), want, epsilon = 1e-12);
    approx::assert_abs_diff_eq!(
        t.height_exact(2.0 * u, 2.0 * v).unwrap(),
        want,
        epsilon = 1e-12
    );
    // Bernstein basis: partition of unity.
    let b = bernstein_all(9, 0.37);
    approx::assert_abs_diff_eq!(b.iter().sum::<f64>(), 1.0, epsilon = 1e-12);
}

#[test]
fn terrains_are_seed_deterministic_and_presets_differ() {
    for name in RURAL {
        let a = BezierTerrain::preset(name).unwrap();
        let b = BezierTerrain::preset(name).unwrap();
        assert_eq!(a.control_heights(), b.control_heights());
    }
    let r: Vec<_> = RURAL
        .iter()
        .map(|n| BezierTerrain::preset(n).unwrap())
        .collect();
    for i in 0..r.len() {
        for j in i + 1..r.len() {
            let d = (r[i].height(7.0, 11.0).unwrap() - r[j].height(7.0, 11.0).unwrap()).abs()
                + (r[i].height(13.0, 4.0).unwrap() - r[j].height(13.0, 4.0).unwrap()).abs();
            assert!(d > 0.1, "presets {i} and {j} look the same");
        }
    }
    let spec = BezierSpec {
        seed: 99,
        ..terraplan::terrain::bezier::preset("rural-1").unwrap()
    };
    assert_ne!(
        BezierTerrain::new(spec).control_heights(),
        r[0].control_heights()
    );
    let u1 = UrbanTerrain::preset("urban-1").unwrap();
    let u1b = UrbanTerrain::preset("urban-1").unwrap();
    let u2 = UrbanTerrain::preset("urban-2").unwrap();
    assert_eq!(u1.prisms(), u1b.prisms());
    assert_ne!(u1.prisms(), u2.prisms());
    // Checkpoints too.
    for name in ["rural-2", "urban-1"] {
        let a = experiment::environment(name, None).unwrap();
        let b = experiment::environment(name, None).unwrap();
        assert_eq!(a.checkpoints, b.checkpoints);
    }
}

#[test]
fn urban_prisms_follow_eq4() {
    for name in URBAN {
        let t = UrbanTerrain::preset(name).unwrap();
        let spec = *t.spec();
        assert_eq!(t.prisms().len(), 160);
        assert_eq!(t.units(), "units");
        let b = t.bounds();
        for p in t.prisms() {
            assert!(p.height >= 0.0 && p.height <= spec.max_height, "{p:?}");
            let f = p.footprint;
            assert!(
                f.x_min >= b.x_min
                    && f.x_max <= b.x_max
                    && f.y_min >= b.y_min
                    && f.y_max <= b.y_max
            );
            assert!(f.width() <= spec.max_width + 1e-12 && f.height() <= spec.max_width + 1e-12);
            // A roof point has (at least) the prism's height.
            let (cx, cy) = (0.5 * (f.x_min + f.x_max), 0.5 * (f.y_min + f.y_max));
            assert!(t.height(cx, cy).unwrap() >= p.height);
        }
        let (lo, hi) = t.height_range();
        approx::assert_abs_diff_eq!(lo, 0.0);
        assert!(hi <= spec.max_height);
        let tall = t.prisms().iter().filter(|p| p.height > 6.0).count();
        eprintln!("{name}: {tall} of 160 prisms above AL=6");
        assert!(tall > 20, "{name}: only {tall} buildings above AL");
        assert!(t.height(-0.1, 3.0).is_none());
        // Heights agree with a brute-force max over all prisms.
        let mut rng = Pcg64::seed_from_u64(11);
        for _ in 0..5000 {
            let (x, y) = (
                rng.random::<f64>() * spec.size,
                rng.random::<f64>() * spec.size,
            );
            let want = t
                .prisms()
                .iter()
                .filter(|p| p.footprint.contains(x, y))
                .map(|p| p.height)
                .fold(0.0, f64::max);
            approx::assert_abs_diff_eq!(t.height(x, y).unwrap(), want);
        }
    }
}

/// Separating-axis test of a segment against a rectangle (independent of Liang-Barsky).
fn sat_hits(a: [f64; 2], b: [f64; 2], r: &Rect) -> bool {
    if a[0].max(b[0]) < r.x_min
        || a[0].min(b[0]) > r.x_max
        || a[1].max(b[1]) < r.y_min
        || a[1].min(b[1]) > r.y_max
    {
        return false;
    }
    let n = [a[1] - b[1], b[0] - a[0]];
    let corners = [
        [r.x_min, r.y_min],
        [r.x_max, r.y_min],
        [r.x_min, r.y_max],
        [r.x_max, r.y_max],
    ];
    let s: Vec<f64> = corners
        .iter()
        .map(|c| n[0] * (c[0] - a[0]) + n[1] * (c[1] - a[1]))
        .collect();
    let min = s.iter().cloned().fold(f64::INFINITY, f64::min);
    let max = s.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    min <= 0.0 && max >= 0.0
}

#[test]
fn urban_max_height_on_segment_is_exact() {
    let t = UrbanTerrain::preset("urban-1").unwrap();
    let s = t.spec().size;
    let mut rng = Pcg64::seed_from_u64(5);
    let mut equal_to_dense = 0;
    let trials = 400;
    // Every prism, by the separating-axis test.
    let brute = |a: [f64; 2], b: [f64; 2]| {
        t.prisms()
            .iter()
            .filter(|p| sat_hits(a, b, &p.footprint))
            .map(|p| p.height)
            .fold(0.0, f64::max)
    };
    for _ in 0..trials {
        let a = [rng.random::<f64>() * s, rng.random::<f64>() * s];
        let b = [rng.random::<f64>() * s, rng.random::<f64>() * s];
        let exact = t.max_height_on_segment(a, b).unwrap();
        approx::assert_abs_diff_eq!(exact, brute(a, b));
        let n = 20_000;
        let dense = (0..=n)
            .map(|i| {
                let u = i as f64 / n as f64;
                t.height(a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1]))
                    .unwrap()
            })
            .fold(0.0, f64::max);
        assert!(
            dense <= exact + 1e-12,
            "sampling found {dense} above exact {exact}"
        );
        if (dense - exact).abs() < 1e-12 {
            equal_to_dense += 1;
        }
    }
    assert!(
        equal_to_dense >= trials * 97 / 100,
        "{equal_to_dense}/{trials}"
    );
    // Short segments (the planner's path pieces) take the bucketed path; same answer.
    for _ in 0..4000 {
        let a = [rng.random::<f64>() * s, rng.random::<f64>() * s];
        let len = 0.05 + 3.0 * rng.random::<f64>();
        let ang = std::f64::consts::TAU * rng.random::<f64>();
        let b = [
            (a[0] + len * ang.cos()).clamp(0.0, s),
            (a[1] + len * ang.sin()).clamp(0.0, s),
        ];
        let exact = t.max_height_on_segment(a, b).unwrap();
        approx::assert_abs_diff_eq!(exact, brute(a, b));
    }
    // Hand-built: a segment grazing a corner, one passing between two buildings.
    let spec = UrbanSpec {
        size: 10.0,
        prisms: 2,
        max_height: 5.0,
        min_width: 1.0,
        max_width: 2.0,
        seed: 0,
    };
    let r1 = Rect {
        x_min: 2.0,
        y_min: 2.0,
        x_max: 3.0,
        y_max: 3.0,
    };
    let r2 = Rect {
        x_min: 5.0,
        y_min: 5.0,
        x_max: 6.0,
        y_max: 6.0,
    };
    let city = UrbanTerrain::from_prisms(
        spec,
        vec![
            Prism {
                footprint: r1,
                height: 4.0,
            },
            Prism {
                footprint: r2,
                height: 2.5,
            },
        ],
    );
    // x + y = 6.5 passes between the buildings; x + y = 4 grazes r1's corner (2, 2).
    approx::assert_abs_diff_eq!(
        city.max_height_on_segment([1.5, 5.0], [5.0, 1.5]).unwrap(),
        0.0
    );
    approx::assert_abs_diff_eq!(
        city.max_height_on_segment([0.0, 4.0], [4.0, 0.0]).unwrap(),
        4.0
    );
    approx::assert_abs_diff_eq!(
        city.max_height_on_segment([0.0, 6.0], [6.0, 0.0]).unwrap(),
        4.0
    );
    approx::assert_abs_diff_eq!(
        city.max_height_on_segment([3.0, 0.0], [3.0, 9.0]).unwrap(),
        4.0
    ); // on the wall
    approx::assert_abs_diff_eq!(
        city.max_height_on_segment([4.0, 0.0], [4.0, 9.0]).unwrap(),
        0.0
    );
    approx::assert_abs_diff_eq!(
        city.max_height_on_segment([0.0, 0.0], [9.0, 9.0]).unwrap(),
        4.0
    );
    approx::assert_abs_diff_eq!(
        city.max_height_on_segment([5.5, 0.0], [5.5, 9.0]).unwrap(),
        2.5
    );
    assert!(city
        .max_height_on_segment([5.5, 0.0], [5.5, 10.5])
        .is_none());
    assert!(segment_hits_rect([2.5, 2.5], [2.6, 2.6], &r1)); // inside
    assert!(!segment_hits_rect([3.1, 0.0], [3.1, 9.0], &r1));
}

#[test]
fn bezier_max_height_on_segment_never_underestimates() {
    let mut rng = Pcg64::seed_from_u64(9);
    for name in RURAL {
        let t = BezierTerrain::preset(name).unwrap();
        let s = t.spec().size;
        for _ in 0..200 {
            let a = [rng.random::<f64>() * s, rng.random::<f64>() * s];
            let b = [rng.random::<f64>() * s, rng.random::<f64>() * s];
            let m = t.max_height_on_segment(a, b).unwrap();
            let n = 4000;
            let dense = (0..=n)
                .map(|i| {
                    let u = i as f64 / n as f64;
                    t.height(a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1]))
                        .unwrap()
                })
                .fold(f64::NEG_INFINITY, f64::max);
            assert!(dense <= m + 1e-9, "{name}: sampled {dense} > walked {m}");
            assert!(
                m - dense < 1.0,
                "{name}: walk {m} far above samples {dense}"
            );
        }
        assert!(t
            .max_height_on_segment([0.0, 0.0], [s + 1.0, 0.0])
            .is_none());
    }
}

#[test]
fn environments_respect_the_altitude_limit_and_their_tours_collide() {
    for name in RURAL.iter().chain(URBAN.iter()) {
        let env = experiment::environment(name, None).unwrap();
        assert_eq!(env.checkpoints.len(), 40);
        let b = env.terrain.bounds();
        let limit = env.settings.ceiling - env.settings.clearance;
        for c in &env.checkpoints {
            assert!(b.contains(c[0], c[1]));
            assert!(
                env.terrain.height(c[0], c[1]).unwrap() < limit,
                "{name}: checkpoint {c:?} too high"
            );
        }
        let order = reference_tour(&env.checkpoints);
        let legs = collided_legs(&env, &order);
        let secs = collided_sections(
            env.terrain.as_ref(),
            &env.checkpoints,
            &order,
            env.settings.ceiling,
            env.settings.clearance,
        );
        eprintln!(
            "{name}: tour length {:.1}, {legs} of 40 legs and {secs} spline sections collide",
            closed_len(&env.checkpoints, &order)
        );
        // At least one (the 2-opt tour here; rural-1..3 have 2-4 at the two-target
        // calibration): the paper's tours collide too (Figs. 4(f), 7(a)); how often the Ant
        // System tours collide is a calibration target (experiment::tour_sections).
        assert!(
            secs >= 1,
            "{name}: the ordered spline must really collide (got {secs} sections)"
        );
        assert!(
            legs <= 25,
            "{name}: too many collided legs ({legs}), terrain is a wall"
        );
    }
    if let Some(dem) =
        crate::support::shared_or_skip("rural-4 environment", "dem/sanfranciscos.dem")
    {
        let env = experiment::environment("rural-4", Some(&dem)).unwrap();
        assert_eq!(env.terrain.units(), "units");
        let (lo, hi) = env.terrain.height_range();
        assert!(
            lo >= -1.0 && (1300.0..1320.0).contains(&hi),
            "heights in feet: {lo}..{hi}"
        );
        // The ~11 x 14 km quad at 1 unit = 100 m / scale.
        let k = experiment::calibrated_scale("rural-4");
        approx::assert_relative_eq!(env.scale, k);
        let b = env.terrain.bounds();
        assert!(
            (100.0 * k..130.0 * k).contains(&b.width())
                && (120.0 * k..160.0 * k).contains(&b.height()),
            "{b:?}"
        );
        let order = reference_tour(&env.checkpoints);
        let secs = collided_sections(env.terrain.as_ref(), &env.checkpoints, &order, 600.0, 1.0);
        eprintln!(
            "rural-4: tour length {:.1}, {secs} spline sections collide",
            closed_len(&env.checkpoints, &order)
        );
        assert!(
            secs >= 1,
            "rural-4: the ordered spline must really collide (got {secs})"
        );
        for c in &env.checkpoints {
            assert!(env.terrain.height(c[0], c[1]).unwrap() < 599.0);
        }
    }
    assert!(matches!(
        experiment::environment("rural-9", None),
        Err(experiment::ExperimentError::UnknownEnv(_))
    ));
}

/// Checkpoints of `env` (1-based, as the planner numbers them) outside the largest 4-connected component of ground below AL - Sd
/// (independent flood fill on a grid of about 800 x 800 nodes, at least half a terrain cell).
fn cut_off_checkpoints(env: &Environment) -> Vec<usize> {
    let t = env.terrain.as_ref();
    let b = t.bounds();
    let limit = env.settings.ceiling - env.settings.clearance;
    let step = (b.width().max(b.height()) / 800.0).max(0.5 * t.cell_size());
    let nx = (b.width() / step) as usize + 1;
    let ny = (b.height() / step) as usize + 1;
    let free: Vec<bool> = (0..nx * ny)
        .map(|k| {
            let x = (b.x_min + (k % nx) as f64 * step).min(b.x_max);
            let y = (b.y_min + (k / nx) as f64 * step).min(b.y_max);
            t.height(x, y).is_some_and(|h| h < limit)
        })
        .collect();
    let mut comp = vec![usize::MAX; nx * ny];
    let mut sizes = Vec::new();
    for s0 in 0..nx * ny {
        if !free[s0] || comp[s0] != usize::MAX {
            continue;
        }
        let c = sizes.len();
        let (mut stack, mut n) = (vec![s0], 0usize);
        comp[s0] = c;
        while let Some(k) = stack.pop() {
            n += 1;
            let (i, j) = (k % nx, k / nx);
            let nb = [
                (i > 0).then(|| k - 1),
                (i + 1 < nx).then(|| k + 1),
                (j > 0).then(|| k - nx),
                (j + 1 < ny).then(|| k + nx),
            ];
            for q in nb.into_iter().flatten() {
                if free[q] && comp[q] == usize::MAX {
                    comp[q] = c;
                    stack.push(q);
                }
            }
        }
        sizes.push(n);
    }
    let main = (0..sizes.len()).max_by_key(|&c| sizes[c]).unwrap();
    env.checkpoints
        .iter()
        .enumerate()
        .filter(|(_, c)| {
            let i = (((c[0] - b.x_min) / step).round() as usize).min(nx - 1);
            let j = (((c[1] - b.y_min) / step).round() as usize).min(ny - 1);
            comp[j * nx + i] != main
        })
        .map(|(k, _)| k + 1)
        .collect()
}

/// The paper's cases are solvable: every sample path it shows is collision-free. So all 40
/// checkpoints must lie in one connected region of ground below AL - Sd.
#[test]
fn environment_checkpoints_are_connected_below_the_altitude_limit() {
    let mut bad = Vec::new();
    for name in RURAL.iter().chain(URBAN.iter()) {
        let env = experiment::environment(name, None).unwrap();
        let cut = cut_off_checkpoints(&env);
        eprintln!("{name}: {} checkpoints cut off {cut:?}", cut.len());
        if !cut.is_empty() {
            bad.push(format!("{name}: {cut:?}"));
        }
    }
    assert!(
        bad.is_empty(),
        "checkpoints cut off by ground above AL - Sd: {bad:?}"
    );
}

/// Write the checkpoint sets of the environments as TSP instance stubs (points only), for the
/// offline exact solver (`tests/data/tsp/README.md`). Run once with `--ignored`.
#[test]
#[ignore = "generator of tests/data/tsp/env-*.json; run once offline"]
fn dump_environment_checkpoint_sets() {
    for name in RURAL.iter().chain(URBAN.iter()) {
        let env = experiment::environment(name, None).unwrap();
        let path = crate::support::root().join(format!("tests/data/tsp/env-{name}.points.json"));
        let v = serde_json::json!({ "name": format!("env-{name}"), "points": env.checkpoints });
        std::fs::write(path, serde_json::to_string(&v).unwrap()).unwrap();
    }
}

/// One committed TSP fixture (`tests/data/tsp/*.json`).
#[derive(Clone, serde::Deserialize)]
struct TspFixture {
    name: String,
    points: Vec<[f64; 2]>,
    optimal_length: f64,
    optimal_tour: Vec<usize>,
}

fn tsp_fixtures() -> Vec<TspFixture> {
    let dir = crate::support::root().join("tests/data/tsp");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    files.sort();
    files
        .iter()
        .map(|p| serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap())
        .collect()
}

#[test]
fn tsp_fixtures_are_consistent() {
    let fx = tsp_fixtures();
    assert!(
        fx.len() >= 15,
        "expected 10 random + 5 environment instances, got {}",
        fx.len()
    );
    for f in &fx {
        let mut t = f.optimal_tour.clone();
        t.sort_unstable();
        assert_eq!(t, (0..f.points.len()).collect::<Vec<_>>(), "{}", f.name);
        approx::assert_relative_eq!(
            closed_len(&f.points, &f.optimal_tour),
            f.optimal_length,
            max_relative = 1e-12
        );
        // No simple heuristic beats the recorded optimum.
        let heur = closed_len(&f.points, &reference_tour(&f.points));
        assert!(
            heur >= f.optimal_length * (1.0 - 1e-9),
            "{}: 2-opt {heur} < optimum {}",
            f.name,
            f.optimal_length
        );
        if let Some(env) = f.name.strip_prefix("env-") {
            let e = experiment::environment(env, None).unwrap();
            assert_eq!(
                e.checkpoints, f.points,
                "{}: environment checkpoints changed; regenerate the fixture",
                f.name
            );
        }
    }
}

/// Adapter to the planner's ACO ordering with polish (issue 3, default `AcoSettings`, polish
/// on): the tour as indices into `points`.
fn planner_aco_tour(points: &[[f64; 2]], seed: u64) -> Option<Vec<usize>> {
    use rand::SeedableRng;
    let s = terraplan::plan::AcoSettings::default();
    assert!(s.polish, "default ACO settings must polish");
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    Some(terraplan::plan::aco::order(points, &s, &mut rng))
}

/// Three seeds: the target must not hang on one lucky run.
#[test]
fn aco_with_polish_is_within_one_percent_of_optimal() {
    let mut misses = Vec::new();
    for (f, seed) in tsp_fixtures()
        .into_iter()
        .flat_map(|f| [1u64, 2, 3].map(|s| (f.clone(), s)))
    {
        let tour = planner_aco_tour(&f.points, seed).expect("planner ACO API not wired");
        let mut t = tour.clone();
        t.sort_unstable();
        assert_eq!(
            t,
            (0..f.points.len()).collect::<Vec<_>>(),
            "{}: not a permutation",
            f.name
        );
        let len = closed_len(&f.points, &tour);
        let gap = len / f.optimal_length - 1.0;
        eprintln!(
            "{} seed {seed}: ACO {len:.4} vs optimum {:.4} (gap {:.3}%)",
            f.name,
            f.optimal_length,
            100.0 * gap
        );
        assert!(
            gap >= -1e-9,
            "{}: shorter than the recorded optimum",
            f.name
        );
        if gap > 0.01 {
            misses.push(format!("{} seed {seed} {:.3}%", f.name, 100.0 * gap));
        }
    }
    assert!(misses.is_empty(), "ACO + polish gap above 1%: {misses:?}");
}

#[test]
fn experiment_cli_refuses_bad_input() {
    let dir = crate::support::tempdir();
    let out = dir.path().join("out");
    let out_s = out.to_str().unwrap();
    let cases: [(&[&str], i32, &str); 11] = [
        (
            &[
                "experiment",
                "--env",
                "rural-3",
                "--footprint",
                "2",
                "--out",
                out_s,
            ],
            2,
            "--footprint applies to the urban terrains",
        ),
        (
            &[
                "experiment",
                "--env",
                "urban-2",
                "--footprint",
                "0",
                "--out",
                out_s,
            ],
            2,
            "--footprint must be between",
        ),
        (
            &[
                "experiment",
                "--env",
                "urban-1",
                "--degree",
                "12",
                "--out",
                out_s,
            ],
            2,
            "--degree applies to the Bezier terrains",
        ),
        (
            &[
                "experiment",
                "--env",
                "rural-1",
                "--degree",
                "1",
                "--out",
                out_s,
            ],
            2,
            "--degree must be between",
        ),
        (
            &[
                "experiment",
                "--env",
                "rural-1",
                "--scale",
                "0",
                "--out",
                out_s,
            ],
            2,
            "--scale must be between",
        ),
        (
            &[
                "experiment",
                "--env",
                "urban-1",
                "--scale",
                "NaN",
                "--out",
                out_s,
            ],
            2,
            "--scale must be between",
        ),
        (
            &["experiment", "--env", "rural-9", "--out", out_s],
            2,
            "unknown environment",
        ),
        (
            &[
                "experiment",
                "--env",
                "rural-1",
                "--methods",
                "ga1,ga7",
                "--out",
                out_s,
            ],
            2,
            "unknown method",
        ),
        (
            &[
                "experiment",
                "--env",
                "rural-1",
                "--runs",
                "3",
                "--best",
                "4",
                "--out",
                out_s,
            ],
            2,
            "--best",
        ),
        (
            &[
                "experiment",
                "--env",
                "rural-1",
                "--methods",
                "ga2,ga2",
                "--out",
                out_s,
            ],
            2,
            "twice",
        ),
        (
            &[
                "experiment",
                "--env",
                "rural-4",
                "--dem",
                "/nonexistent/sf.dem",
                "--out",
                out_s,
            ],
            3,
            "/nonexistent/sf.dem",
        ),
    ];
    for (args, code, msg) in cases {
        let o = crate::support::run(args);
        let err = crate::support::stderr(&o);
        assert_eq!(o.status.code(), Some(code), "{args:?}: {err}");
        assert!(err.contains(msg), "{args:?}: stderr {err:?} lacks {msg:?}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    assert!(!out.exists(), "nothing may be written on refused input");
}

/// GA_5 on the urban presets: the planned path stays out of every building however it is
/// sampled. Each piece of the returned path, and of the same spline resampled four times as
/// densely, is judged exactly against the prisms (`max_height_on_segment`), not at points: the
/// planner must not graze walls between its own samples.
#[test]
fn urban_ga5_paths_clear_every_wall_between_samples() {
    use terraplan::plan::{self, Method, Problem};
    for name in URBAN {
        let env = experiment::environment(name, None).unwrap();
        let mut settings = env.settings.clone();
        settings.generations = 60;
        let problem = Problem {
            terrain: env.terrain.as_ref(),
            checkpoints: env.checkpoints.clone(),
            settings: settings.clone(),
        };
        let limit = settings.ceiling - settings.clearance;
        for seed in [1, 2] {
            let r = plan::run(&problem, Method::Ga5, seed, &mut |_| {}).unwrap();
            let (visits, safe) =
                experiment::check_path(env.terrain.as_ref(), &env.checkpoints, &settings, &r.path);
            assert!(
                visits && safe,
                "{name} seed {seed}: visits {visits} safe {safe}"
            );
            let n = r.path.len();
            let mut worst: f64 = 0.0;
            for k in 0..n {
                let (a, b) = (r.path[k], r.path[(k + 1) % n]);
                for q in 0..4 {
                    let (u, v) = (q as f64 / 4.0, (q + 1) as f64 / 4.0);
                    let p = |t: f64| [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
                    worst = worst.max(env.terrain.max_height_on_segment(p(u), p(v)).unwrap());
                }
            }
            assert!(
                worst <= limit,
                "{name} seed {seed}: the path touches a {worst:.2}-unit building (limit {limit})"
            );
            assert_eq!(r.utility.f4, 0, "{name} seed {seed}: {:?}", r.utility);
        }
    }
}

#[test]
fn experiment_smoke_run_writes_csv_summary_and_plot() {
    let dir = crate::support::tempdir();
    let out = dir.path().join("exp");
    let o = crate::support::run(&[
        "experiment",
        "--env",
        "rural-1",
        "--runs",
        "3",
        "--best",
        "2",
        "--methods",
        "ga2,ga5",
        "--generations",
        "15",
        "--seed",
        "4",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", crate::support::stderr(&o));
    // convergence.csv: header, one row per method and generation, best-so-far never decreases.
    let mut rdr = csv::Reader::from_path(out.join("convergence.csv")).unwrap();
    assert_eq!(
        rdr.headers().unwrap().iter().collect::<Vec<_>>(),
        ["method", "generation", "evaluations", "best_fitness"]
    );
    let mut rows: Vec<(String, usize, f64, f64)> = Vec::new();
    for r in rdr.records() {
        let r = r.unwrap();
        rows.push((
            r[0].to_string(),
            r[1].parse().unwrap(),
            r[2].parse().unwrap(),
            r[3].parse().unwrap(),
        ));
    }
    for m in ["ga2", "ga5"] {
        let mine: Vec<_> = rows.iter().filter(|r| r.0 == m).collect();
        assert_eq!(mine.len(), 16, "{m}: generations 0..=15");
        for (g, w) in mine.iter().enumerate() {
            assert_eq!(w.1, g);
            assert!(w.3 > 0.0 && w.3.is_finite());
        }
        for w in mine.windows(2) {
            assert!(w[1].3 >= w[0].3 * (1.0 - 1e-12), "{m}: best-so-far fell");
            assert!(w[1].2 >= w[0].2, "{m}: evaluations fell");
        }
    }
    // summary.json parsed independently.
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["env"], "rural-1");
    let g2 = s["final_fitness"]["ga2"].as_f64().unwrap();
    let last_g2 = rows.iter().rfind(|r| r.0 == "ga2").unwrap().3;
    approx::assert_relative_eq!(g2, last_g2, max_relative = 1e-6);
    let reach = &s["ga5_reach"][0];
    assert_eq!(reach["rival"], "ga2");
    if let Some(sv) = reach["savings"].as_f64() {
        assert!(sv < 1.0);
    }
    // After the local search: a fitness, the evaluations including the search, a ranking.
    for m in ["ga2", "ga5"] {
        let f = s["searched_fitness"][m].as_f64().unwrap();
        assert!(f > 0.0 && f.is_finite());
        let e = s["searched_evaluations"][m].as_f64().unwrap();
        assert!(e >= s["final_evaluations"][m].as_f64().unwrap());
    }
    assert_eq!(s["searched_ranking"].as_array().unwrap().len(), 2);
    let sr = s["success_rate"]["ga5"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&sr));
    // The plots: a real PNG and an SVG.
    let png = std::fs::read(out.join("convergence.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let svg = std::fs::read_to_string(out.join("convergence.svg")).unwrap();
    assert!(svg.contains("<svg") && svg.contains("GA_5"));
    // The best GA_5 path over the terrain (paper Figs. 9-14(b)): a real PNG, decoded.
    let map = std::fs::read(out.join("path.png")).unwrap();
    assert_eq!(&map[..8], b"\x89PNG\r\n\x1a\n");
    let w = u32::from_be_bytes(map[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(map[20..24].try_into().unwrap());
    assert!(w > 400 && h > 300, "{w} x {h}");
    // A shaded terrain raster, not an empty canvas.
    assert!(map.len() > 50_000, "path.png is only {} bytes", map.len());
    // The environment's scale and domain are recorded.
    let k = s["scale"].as_f64().unwrap();
    approx::assert_relative_eq!(k, experiment::calibrated_scale("rural-1"));
    approx::assert_relative_eq!(
        s["domain"][0].as_f64().unwrap(),
        20.0 * k,
        max_relative = 1e-12
    );
    // Same seed, same numbers.
    let out2 = dir.path().join("exp2");
    let o2 = crate::support::run(&[
        "experiment",
        "--env",
        "rural-1",
        "--runs",
        "3",
        "--best",
        "2",
        "--methods",
        "ga2,ga5",
        "--generations",
        "15",
        "--seed",
        "4",
        "--out",
        out2.to_str().unwrap(),
    ]);
    assert!(o2.status.success());
    assert_eq!(
        std::fs::read_to_string(out.join("convergence.csv")).unwrap(),
        std::fs::read_to_string(out2.join("convergence.csv")).unwrap()
    );
}

/// A problem the planner refuses (here a checkpoint moved onto ground above the altitude
/// limit) stops the experiment before any run, with an error naming the environment and the
/// planner's reason, and no run attached.
#[test]
fn a_refused_environment_stops_before_any_run_and_says_why() {
    let mut env = experiment::environment("rural-2", None).unwrap();
    let t = env.terrain.clone();
    let b = t.bounds();
    // The highest post of a coarse scan: far above AL = 20 on every rural preset.
    let (mut top, mut at) = (f64::NEG_INFINITY, [0.0; 2]);
    for j in 0..=100 {
        for i in 0..=100 {
            let p = [
                b.x_min + b.width() * i as f64 / 100.0,
                b.y_min + b.height() * j as f64 / 100.0,
            ];
            if let Some(h) = t.height(p[0], p[1]) {
                if h > top {
                    (top, at) = (h, p);
                }
            }
        }
    }
    assert!(top > env.settings.ceiling, "rural-2 must rise above AL");
    env.checkpoints[7] = at;
    let protocol = experiment::Protocol {
        methods: vec![terraplan::plan::Method::Ga2, terraplan::plan::Method::Ga5],
        runs: 2,
        best: 1,
        seed: 1,
        generations: Some(2),
        paper: false,
        polish_all_starts: false,
        polish_ga5_only: false,
    };
    let runs = std::sync::atomic::AtomicUsize::new(0);
    let err = experiment::run_experiment(&env, &protocol, &|_, _| {
        runs.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    })
    .unwrap_err();
    assert!(
        matches!(err, experiment::ExperimentError::Problem { .. }),
        "{err:?}"
    );
    let msg = err.to_string();
    assert!(msg.starts_with("environment rural-2: "), "{msg}");
    assert!(msg.contains("checkpoint"), "{msg}");
    assert_eq!(
        runs.into_inner(),
        0,
        "no run may start on a refused problem"
    );
}

// ---- Issue 15.2/15.3: the paper's small deviations fixed, savings reported like the paper's ----

/// Random genomes of `d` control points on rural-1, evaluated.
fn rural1_population(
    eval: &terraplan::plan::utility::Evaluator,
    p: usize,
    d: usize,
    seed: u64,
) -> Vec<terraplan::plan::ga::Individual> {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut pop: Vec<terraplan::plan::ga::Individual> = (0..p)
        .map(|_| terraplan::plan::ga::Individual {
            genome: (0..2 * d).map(|_| rng.random::<f64>()).collect(),
            utility: terraplan::plan::Utility::default(),
        })
        .collect();
    let mut ws = vec![terraplan::plan::utility::Workspace::default(); p];
    terraplan::plan::ga::evaluate_all(eval, &mut pop, &mut ws, 0);
    pop
}

#[test]
fn paper_vibrational_mutation_touches_every_individual_elites_included() {
    use terraplan::plan::ga;
    let env = experiment::environment("rural-1", None).unwrap();
    let p = 10;
    for paper in [true, false] {
        let s = env
            .settings
            .clone()
            .with_paper(paper)
            .with_population(p)
            .with_generations(20);
        assert_eq!(s.mutation_every, 10, "Table 1's fr");
        let elites = s.elites.min(p - 1);
        assert!(elites >= 1, "the test needs an elite");
        let eval = ga::make_evaluator(env.terrain.as_ref(), &env.checkpoints, &s, false);
        let pop = rural1_population(&eval, p, 40, 7);
        let mut rng = Pcg64::seed_from_u64(3);
        let evo = ga::evolve(
            &eval,
            &s,
            pop,
            p as u64,
            None,
            &mut rng,
            &mut |_| {},
            &mut |_| true,
        );
        // 20 generations, mutation at g = 10 and 20. Every generation evaluates the p - e
        // children; a mutation generation of paper mode (i = 1..p) re-evaluates the mutated
        // elites too.
        let per_gen = (p - elites) as u64;
        let expected = if paper {
            p as u64 + 18 * per_gen + 2 * p as u64
        } else {
            p as u64 + 20 * per_gen
        };
        assert_eq!(evo.evaluations, expected, "paper = {paper}");
        assert_eq!(
            ga::vibration_start(&s, elites),
            if paper { 0 } else { elites }
        );
        // The best-so-far never gets worse although the elites are mutated.
        for w in evo.history.windows(2) {
            assert!(w[1].best_fitness >= w[0].best_fitness);
        }
    }
}

#[test]
fn paper_f5_sums_n_minus_one_turns_and_default_counts_all() {
    use terraplan::plan::{ga, utility};
    // A kite: only the start point (index 0) turns sharper than 60 degrees (about 33).
    let kite = [[0.0, 0.0], [10.0, 3.0], [12.0, 0.0], [10.0, -3.0]];
    let c60 = 60f64.to_radians().cos();
    assert_eq!(utility::sharp_turns(&kite, c60), 1);
    assert_eq!(utility::sharp_turns_from(&kite, c60, 0), 1);
    assert_eq!(utility::sharp_turns_from(&kite, c60, 1), 0);
    // Turned so that the sharp point is index 2: both readings count it.
    let turned = [kite[2], kite[3], kite[0], kite[1]];
    assert_eq!(utility::sharp_turns_from(&turned, c60, 1), 1);
    // The evaluators: paper mode starts eq. 23's sum at i = 1, default mode at 0.
    let env = experiment::environment("rural-1", None).unwrap();
    let paper = env.settings.clone().with_paper(true);
    let default = env.settings.clone().with_paper(false);
    let t = env.terrain.as_ref();
    assert_eq!(
        ga::make_evaluator(t, &env.checkpoints, &paper, false).turns_from,
        1
    );
    assert_eq!(
        ga::make_evaluator(t, &env.checkpoints, &default, false).turns_from,
        0
    );
    // And f5 follows: on the same genomes paper mode's f5 is all turns but the start's.
    let ep = ga::make_evaluator(t, &env.checkpoints, &paper, false);
    let mut ws = utility::Workspace::default();
    for ind in rural1_population(&ep, 6, 40, 11) {
        let u = ep.evaluate(&ind.genome, &mut ws);
        let pts = ws.spline.points().to_vec();
        assert_eq!(
            u.f5 as usize,
            utility::sharp_turns_from(&pts, ep.cos_turn, 1)
        );
        assert!((u.f5 as usize) < pts.len());
    }
}

#[test]
fn ga1_has_the_papers_dimension_per_environment() {
    let want = [
        ("rural-1", 44),
        ("rural-2", 44),
        ("rural-3", 40),
        ("urban-1", 40),
    ];
    for (name, d) in want {
        assert_eq!(experiment::paper_ga1_dimension(name), d, "{name}");
        let env = experiment::environment(name, None).unwrap();
        assert_eq!(env.settings.ga1_dimension.unwrap_or(40), d, "{name}");
    }
    // A real GA_1 run on rural-1 (paper mode, nothing added or dropped) flies 44 points.
    let env = experiment::environment("rural-1", None).unwrap();
    let protocol = experiment::Protocol {
        methods: vec![terraplan::plan::Method::Ga1],
        runs: 1,
        best: 1,
        seed: 5,
        generations: Some(1),
        paper: true,
        polish_all_starts: false,
        polish_ga5_only: false,
    };
    let (curves, _) = experiment::run_experiment(&env, &protocol, &|_, _| {}).unwrap();
    assert_eq!(curves[0].runs[0].dimension, 44);
}

#[test]
fn generation_savings_on_a_hand_made_curve() {
    use terraplan::plan::{GenerationRecord, Method};
    approx::assert_abs_diff_eq!(experiment::generation_savings(140, 1000), 0.86);
    approx::assert_abs_diff_eq!(experiment::generation_savings(0, 0), 0.0);
    let run = |f: &[f64]| experiment::RunOutcome {
        run: 0,
        seed: 0,
        final_fitness: *f.last().unwrap(),
        evaluations: 10 * f.len() as u64,
        visits_all: true,
        no_collided_point: true,
        missed_checkpoints: 0,
        collided_segments: 0,
        dimension: 40,
        utility: terraplan::plan::Utility::default(),
        history: f
            .iter()
            .enumerate()
            .map(|(g, &b)| GenerationRecord {
                generation: g,
                evaluations: 10 * (g as u64 + 1),
                best_fitness: b,
                ..Default::default()
            })
            .collect(),
        path: Vec::new(),
    };
    // 10 generations; GA_2 ends at 2.0; GA_5's curve first reaches 2.0 at generation 3, but
    // its evaluations are higher (a pre-GA repair: 200 evaluations at generation 0).
    let ga2 = [1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 1.7, 1.8, 1.9, 2.0];
    let ga5 = [1.5, 1.8, 1.9, 2.0, 2.1, 2.2, 2.3, 2.4, 2.5, 2.6, 2.7];
    let curve = |m: Method, f: &[f64], extra: f64| experiment::MethodCurve {
        method: m,
        points: f
            .iter()
            .enumerate()
            .map(|(g, &b)| (g, 10.0 * (g as f64 + 1.0) + extra, b))
            .collect(),
        runs: vec![run(f)],
        best_runs: vec![0],
    };
    let curves = vec![
        curve(Method::Ga2, &ga2, 0.0),
        curve(Method::Ga5, &ga5, 30.0),
    ];
    let env = experiment::environment("rural-1", None).unwrap();
    let protocol = experiment::Protocol {
        methods: vec![Method::Ga2, Method::Ga5],
        runs: 1,
        best: 1,
        seed: 1,
        generations: Some(10),
        paper: true,
        polish_all_starts: false,
        polish_ga5_only: false,
    };
    let s = experiment::summarise(&env, &protocol, &env.settings, &curves, 0.0);
    let r = &s.ga5_reach[0];
    assert_eq!(r.ga5_generation, Some(3));
    approx::assert_abs_diff_eq!(r.generation_savings.unwrap(), 0.7);
    // Evaluation-based: GA_5 used 70 of GA_2's 110 evaluations.
    approx::assert_abs_diff_eq!(r.savings.unwrap(), 1.0 - 70.0 / 110.0, epsilon = 1e-12);
    assert!(s.curve_extras.starts_with("none"), "{}", s.curve_extras);
    // Default mode: the summary says where the extras are.
    let d = experiment::Protocol {
        paper: false,
        ..protocol.clone()
    };
    assert!(d.polish_every_start());
    assert!(d
        .curve_extras()
        .starts_with("same extras at the same place"));
    assert!(d
        .curve_extras()
        .contains("GA_2..GA_5's starts get the detour repair"));
    let ab = experiment::Protocol {
        polish_ga5_only: true,
        ..d.clone()
    };
    assert!(!ab.polish_every_start());
    assert!(ab.curve_extras().starts_with("unequal"));
    let bad = experiment::Protocol {
        polish_all_starts: true,
        ..ab
    };
    assert!(bad.validate().is_err());
}

/// Paper mode (eqs. 25, 36): every individual of GA_2's and GA_5's initial population is the
/// baseline perturbed, `x (1 + amp (0.5 - rand))`, i = 1..p; none is the baseline itself.
/// Default mode keeps the start as individual 0.
#[test]
fn paper_initial_population_perturbs_every_individual() {
    use terraplan::plan::{ga, init, Method, Problem};
    let env = experiment::environment("rural-1", None).unwrap();
    for paper in [true, false] {
        let s = env.settings.clone().with_paper(paper).with_population(10);
        let problem = Problem {
            terrain: env.terrain.as_ref(),
            checkpoints: env.checkpoints.clone(),
            settings: s.clone(),
        };
        let eval = ga::make_evaluator(env.terrain.as_ref(), &env.checkpoints, &s, false);
        for m in [Method::Ga2, Method::Ga5] {
            let i = init::initial_population(&problem, &s, &eval, m, 3);
            assert_eq!(i.population.len(), 10);
            let base = eval.normalise(&i.baseline);
            let copies = i
                .population
                .iter()
                .filter(|ind| {
                    ind.genome.len() == base.len()
                        && ind
                            .genome
                            .iter()
                            .zip(&base)
                            .all(|(x, b)| (x - b).abs() < 1e-12)
                })
                .count();
            if !paper {
                assert!(copies >= 1, "{m}: default mode keeps the start");
                continue;
            }
            assert_eq!(copies, 0, "{m}: paper mode perturbs every individual");
            let half = 0.5 * s.init_amplitude;
            for ind in &i.population {
                assert_eq!(ind.genome.len(), base.len());
                for (&x, &b) in ind.genome.iter().zip(&base) {
                    let lo = (b * (1.0 - half)).clamp(0.0, 1.0);
                    let hi = (b * (1.0 + half)).clamp(0.0, 1.0);
                    assert!(
                        x >= lo - 1e-12 && x <= hi + 1e-12,
                        "{m}: {x} outside [{lo}, {hi}]"
                    );
                }
            }
        }
    }
}

// ---- Issue 15 (default mode): plan with the rule the success check uses ----

/// Default mode plans the rural cases with the conservative f4 (each path piece against the
/// highest ground along it), the rule of the experiment's success check
/// ([`experiment::check_path_detail`], `max_height_on_segment`); paper mode keeps eq. 22's
/// point count. So in default mode a GA_5 run the planner calls collision-free (f4 = 0) also
/// passes the success check's segment test. Short runs (few generations) through
/// `run_experiment` itself, so the check is the one the study reports.
#[test]
fn default_mode_rural_ga5_f4_free_runs_pass_the_success_check() {
    use terraplan::plan::ga;
    for name in ["rural-1", "rural-3"] {
        let env = experiment::environment(name, None).unwrap();
        // The planning rule, per mode, as the evaluator the runs use.
        let t = env.terrain.as_ref();
        let default = env.settings.clone().with_paper(false);
        let paper = env.settings.clone().with_paper(true);
        assert!(
            default.improvements().is_some_and(|i| i.conservative),
            "{name}: default mode must plan with the conservative f4"
        );
        assert!(
            ga::make_evaluator(t, &env.checkpoints, &default, false)
                .heights
                .conservative(),
            "{name}: the default-mode evaluator must judge pieces"
        );
        assert!(
            !ga::make_evaluator(t, &env.checkpoints, &paper, false)
                .heights
                .conservative(),
            "{name}: paper mode keeps eq. 22's point count"
        );
        let protocol = experiment::Protocol {
            methods: vec![terraplan::plan::Method::Ga5],
            runs: 4,
            best: 2,
            seed: 1,
            generations: Some(8),
            paper: false,
            polish_all_starts: false,
            polish_ga5_only: false,
        };
        let (curves, _) = experiment::run_experiment(&env, &protocol, &|_, _| {}).unwrap();
        let runs = &curves[0].runs;
        let free: Vec<_> = runs.iter().filter(|r| r.utility.f4 == 0).collect();
        assert!(
            !free.is_empty(),
            "{name}: no GA_5 run came out collision-free by f4: {:?}",
            runs.iter().map(|r| r.utility.f4).collect::<Vec<_>>()
        );
        for r in &free {
            assert_eq!(
                r.collided_segments, 0,
                "{name} run {}: f4 = 0 but the success check finds {} collided segments",
                r.run, r.collided_segments
            );
            assert!(r.no_collided_point, "{name} run {}", r.run);
            // And the independent check, called directly on the returned path.
            let c = experiment::check_path_detail(t, &env.checkpoints, &env.settings, &r.path);
            assert_eq!(c.collided_segments, 0, "{name} run {}", r.run);
        }
    }
}

/// Issue 15 (the lead's lead on GA_5's dimension): in paper mode GA_5's baseline is the ordered
/// tour with one type-2 centre per collided section of its spline (so GA_3, GA_4 and GA_5 share
/// the dimension, as in the paper's Tables 1-2), each the mean of that section's collided
/// points (FCM with one cluster), inserted right after the section's first control point.
/// Checked against an independent rebuild from GA_2's baseline (the same Ant System tour for
/// the same seed), for the experiment's first 10 run seeds on every case. Prints, per case, the
/// mean number of inserted centres (the paper: 4 / 7 / 5 / 6 / 13 / 7), how many centres stand
/// on ground above AL - Sd, and the baselines' f4 (collided points) before and after insertion.
#[test]
fn paper_ga5_inserts_one_type2_centre_per_collided_section_at_its_hit_mean() {
    use terraplan::plan::utility::Workspace;
    use terraplan::plan::{ga, init, Method, Problem};
    for name in [
        "rural-1", "rural-2", "rural-3", "rural-4", "urban-1", "urban-2",
    ] {
        let env = experiment::environment(name, None).unwrap();
        let s = env.settings.clone().with_paper(true);
        let problem = Problem {
            terrain: env.terrain.as_ref(),
            checkpoints: env.checkpoints.clone(),
            settings: s.clone(),
        };
        let eval = ga::make_evaluator(env.terrain.as_ref(), &env.checkpoints, &s, false);
        let limit = s.ceiling - s.clearance;
        let mut ws = Workspace::default();
        let runs = 10;
        let (mut inserted, mut on_high, mut f4_ga2, mut f4_ga5) = (0, 0, 0, 0);
        for r in 0..runs {
            let seed = experiment::run_seed(1, r);
            let ga2 = init::initial_population(&problem, &s, &eval, Method::Ga2, seed);
            let ga5 = init::initial_population(&problem, &s, &eval, Method::Ga5, seed);
            assert_eq!(ga2.aco_order, ga5.aco_order, "{name} run {r}: same tour");
            let secs = init::collided_sections(&eval, &ga2.baseline, &mut ws);
            let mut expected = Vec::new();
            for (j, p) in ga2.baseline.iter().enumerate() {
                expected.push(*p);
                if let Some((_, pts)) = secs.iter().find(|(k, _)| *k == j) {
                    let n = pts.len() as f64;
                    let m = [
                        pts.iter().map(|q| q[0]).sum::<f64>() / n,
                        pts.iter().map(|q| q[1]).sum::<f64>() / n,
                    ];
                    if env.terrain.height(m[0], m[1]).is_some_and(|h| h > limit) {
                        on_high += 1;
                    }
                    expected.push(m);
                }
            }
            assert_eq!(ga5.inserted, secs.len(), "{name} run {r}: one per section");
            assert_eq!(ga5.baseline.len(), expected.len(), "{name} run {r}");
            for (k, (a, b)) in ga5.baseline.iter().zip(&expected).enumerate() {
                assert!(
                    (a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9,
                    "{name} run {r}: control point {k} is {a:?}, expected {b:?}"
                );
            }
            inserted += secs.len();
            f4_ga2 += eval.evaluate_points(&ga2.baseline, &mut ws).f4;
            f4_ga5 += eval.evaluate_points(&ga5.baseline, &mut ws).f4;
        }
        let per = |v: usize| v as f64 / runs as f64;
        eprintln!(
            "{name}: {:.1} type-2 centres per run (dimension {:.1}, paper {}); {on_high} of \
             {inserted} centres on ground above AL - Sd; baseline f4 (collided points) GA_2 {:.1}, \
             GA_5 {:.1}",
            per(inserted),
            env.checkpoints.len() as f64 + per(inserted),
            env.paper_dimension,
            per(f4_ga2),
            per(f4_ga5)
        );
    }
}

/// `experiment --tour-only`'s count (issue 15's second calibration target) is the number of
/// points GA_5 inserts in paper mode, run seed by run seed, and agrees with an independent
/// periodic spline through the same Ant System tour.
#[test]
fn tour_sections_count_what_ga5_inserts_per_run_seed() {
    use terraplan::plan::{ga, init, Method, Problem};
    for name in ["rural-1", "urban-2"] {
        let env = experiment::environment(name, None).unwrap();
        let runs = 6;
        let t = experiment::tour_sections(&env, 1, runs).unwrap();
        assert_eq!(t.sections.len(), runs);
        assert_eq!(t.paper_sections, env.paper_dimension - 40);
        let s = env.settings.clone().with_paper(true);
        let problem = Problem {
            terrain: env.terrain.as_ref(),
            checkpoints: env.checkpoints.clone(),
            settings: s.clone(),
        };
        let eval = ga::make_evaluator(env.terrain.as_ref(), &env.checkpoints, &s, false);
        let mut independent = 0usize;
        for r in 0..runs {
            let seed = experiment::run_seed(1, r);
            let ga5 = init::initial_population(&problem, &s, &eval, Method::Ga5, seed);
            assert_eq!(t.sections[r], ga5.inserted, "{name} run {r}");
            independent += collided_sections(
                env.terrain.as_ref(),
                &env.checkpoints,
                &ga5.aco_order,
                s.ceiling,
                s.clearance,
            );
        }
        let ours: usize = t.sections.iter().sum();
        eprintln!(
            "{name}: {ours} collided sections in {runs} runs, independent spline {independent}"
        );
        assert!(ours > 0, "{name}: the ordered tours must collide");
        assert!(
            ours.abs_diff(independent) <= runs,
            "{name}: {ours} against the independent spline's {independent}"
        );
        let again = experiment::tour_sections(&env, 1, runs).unwrap();
        assert_eq!(again, t, "{name}: deterministic");
    }
}

/// `terraplan experiment --tour-only` runs no GA and writes tour.json with the library's count.
#[test]
fn experiment_cli_tour_only_writes_the_sections_per_run() {
    let dir = crate::support::tempdir();
    let out = dir.path().join("tour");
    let o = crate::support::run(&[
        "experiment",
        "--env",
        "urban-2",
        "--tour-only",
        "--runs",
        "4",
        "--seed",
        "3",
        "--relief",
        "0.65",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", crate::support::stderr(&o));
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("tour.json")).unwrap()).unwrap();
    let env = experiment::environment_scaled("urban-2", None, None, Some(0.65)).unwrap();
    let t = experiment::tour_sections(&env, 3, 4).unwrap();
    let secs: Vec<usize> = j["sections"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap() as usize)
        .collect();
    assert_eq!(secs, t.sections);
    approx::assert_relative_eq!(j["relief"].as_f64().unwrap(), 0.65);
    approx::assert_relative_eq!(j["mean_sections"].as_f64().unwrap(), t.mean_sections);
    assert!(!out.join("summary.json").exists(), "no study was run");
}

/// `--degree N` (issue 15's shape sweep) sets the Bezier degree n = m of rural-1..3: the
/// default is the calibrated degree (the presets stay reproducible), another degree is
/// another surface drawn from the same seed with more, smaller hills, the same degree gives
/// the same terrain and checkpoints, and the CLI records it in tour.json.
#[test]
fn experiment_degree_sets_the_bezier_degree_reproducibly() {
    for name in RURAL {
        let n0 = experiment::calibrated_degree(name).unwrap();
        let def = experiment::environment(name, None).unwrap();
        assert_eq!(def.degree, Some(n0), "{name}");
        let same = experiment::environment_shaped(name, None, None, None, Some(n0), None).unwrap();
        assert_eq!(
            same.checkpoints, def.checkpoints,
            "{name}: explicit default degree"
        );
        let hi = experiment::environment_shaped(name, None, None, None, Some(20), None).unwrap();
        let again = experiment::environment_shaped(name, None, None, None, Some(20), None).unwrap();
        assert_eq!(hi.degree, Some(20));
        assert_eq!(hi.checkpoints, again.checkpoints, "{name}: deterministic");
        assert_ne!(hi.checkpoints, def.checkpoints, "{name}: another surface");
        // The degree reaches the surface: compare against eq. 3 evaluated directly with the
        // preset's control-height draw at degree 20.
        let b = hi.terrain.bounds();
        let spec = BezierSpec {
            degree_u: 20,
            degree_v: 20,
            z_max: terraplan::terrain::bezier::preset(name).unwrap().z_max * hi.relief,
            ..terraplan::terrain::bezier::preset(name)
                .unwrap()
                .scaled(hi.scale)
        };
        let mut rng = Pcg64::seed_from_u64(spec.seed);
        let ctrl: Vec<f64> = (0..21 * 21)
            .map(|_| rng.random::<f64>() * spec.z_max)
            .collect();
        for &(fx, fy) in &[(0.3, 0.7), (0.55, 0.25), (0.81, 0.5)] {
            let (x, y) = (b.x_min + fx * b.width(), b.y_min + fy * b.height());
            let bu = bernstein_all(20, fx);
            let bv = bernstein_all(20, fy);
            let mut z = 0.0;
            for i in 0..=20 {
                for j in 0..=20 {
                    z += bu[i] * bv[j] * ctrl[i * 21 + j];
                }
            }
            let h = hi.terrain.height(x, y).unwrap();
            assert!(
                (h - z).abs() < 0.02,
                "{name} ({x}, {y}): {h} against eq. 3's {z}"
            );
        }
        // More, smaller hills: more local maxima on a 64 x 64 sample of the surface.
        let peaks = |e: &Environment| {
            let b = e.terrain.bounds();
            let m = 64;
            let h = |i: usize, j: usize| {
                e.terrain
                    .height(
                        b.x_min + b.width() * i as f64 / m as f64,
                        b.y_min + b.height() * j as f64 / m as f64,
                    )
                    .unwrap()
            };
            let mut c = 0;
            for i in 1..m {
                for j in 1..m {
                    let z = h(i, j);
                    if z > h(i - 1, j) && z > h(i + 1, j) && z > h(i, j - 1) && z > h(i, j + 1) {
                        c += 1;
                    }
                }
            }
            c
        };
        let lo = experiment::environment_shaped(name, None, None, None, Some(8), None).unwrap();
        assert!(
            peaks(&hi) > peaks(&lo),
            "{name}: degree 20 has {} peaks, degree 8 {}",
            peaks(&hi),
            peaks(&lo)
        );
    }
    let dir = crate::support::tempdir();
    let out = dir.path().join("tour");
    let o = crate::support::run(&[
        "experiment",
        "--env",
        "rural-2",
        "--degree",
        "14",
        "--tour-only",
        "--runs",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", crate::support::stderr(&o));
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("tour.json")).unwrap()).unwrap();
    assert_eq!(j["degree"].as_u64(), Some(14));
    let env = experiment::environment_shaped("rural-2", None, None, None, Some(14), None).unwrap();
    let t = experiment::tour_sections(&env, 1, 3).unwrap();
    let secs: Vec<usize> = j["sections"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap() as usize)
        .collect();
    assert_eq!(secs, t.sections);
}

/// `--footprint F` (issue 15's shape sweep) multiplies the urban prisms' footprint sides: the
/// default is the calibrated multiplier, the same F gives the same prisms and checkpoints,
/// and every prism's sides are F times the preset draw's (same centres and heights).
#[test]
fn experiment_footprint_scales_the_prism_sides_reproducibly() {
    for name in URBAN {
        let spec = terraplan::terrain::urban::preset(name)
            .unwrap()
            .scaled(experiment::calibrated_scale(name));
        let h = spec.max_height * experiment::calibrated_relief(name);
        let def = UrbanTerrain::new(UrbanSpec {
            max_height: h,
            ..spec
        });
        let wide = UrbanTerrain::new(UrbanSpec {
            max_height: h,
            min_width: spec.min_width * 1.5,
            max_width: spec.max_width * 1.5,
            ..spec
        });
        let env = experiment::environment(name, None).unwrap();
        assert_eq!(env.footprint, experiment::calibrated_footprint(name));
        assert!(env.footprint.is_some());
        let e15 = experiment::environment_shaped(name, None, None, None, None, Some(1.5)).unwrap();
        let again =
            experiment::environment_shaped(name, None, None, None, None, Some(1.5)).unwrap();
        assert_eq!(e15.footprint, Some(1.5));
        assert_eq!(e15.checkpoints, again.checkpoints, "{name}: deterministic");
        assert_ne!(
            e15.checkpoints, env.checkpoints,
            "{name}: wider prisms move checkpoints"
        );
        // Same centres and heights, sides 1.5 times the default draw's (where not clipped by
        // the domain's edge).
        let mut unclipped = 0;
        for (a, b) in def.prisms().iter().zip(wide.prisms()) {
            approx::assert_relative_eq!(b.height, a.height);
            let edge = |r: &Rect| {
                r.x_min <= 0.0 || r.y_min <= 0.0 || r.x_max >= spec.size || r.y_max >= spec.size
            };
            if !edge(&b.footprint) {
                unclipped += 1;
                approx::assert_relative_eq!(
                    b.footprint.width(),
                    1.5 * a.footprint.width(),
                    max_relative = 1e-9
                );
                approx::assert_relative_eq!(
                    b.footprint.x_min + b.footprint.x_max,
                    a.footprint.x_min + a.footprint.x_max,
                    max_relative = 1e-9
                );
            }
        }
        assert!(unclipped > 100, "{name}: {unclipped}");
        // The environment's ground is the wide terrain's, not the default's.
        let mut rng = Pcg64::seed_from_u64(5);
        let mut differs = 0;
        for _ in 0..2000 {
            let x = rng.random::<f64>() * spec.size;
            let y = rng.random::<f64>() * spec.size;
            let g = e15.terrain.height(x, y).unwrap();
            assert_eq!(g, wide.height(x, y).unwrap(), "{name} ({x}, {y})");
            if g != def.height(x, y).unwrap() {
                differs += 1;
            }
        }
        assert!(differs > 50, "{name}: only {differs} of 2000 points differ");
    }
}

/// The shape sweep's claims (docs/experiment.md, `bench/experiment/calibration-shape.tsv`):
/// the calibrated environments' ordered tours collide in the counted number of sections
/// (the paper's GA_5 dimension minus 40 is 4 / 7 / 5 / 13 / 7), and the environments before
/// the sweep stay reproducible from the flags the docs give (their recorded counts).
#[test]
fn shape_sweep_environments_give_their_recorded_tour_sections() {
    // (env, --relief, --degree, --footprint, recorded mean sections)
    type Case = (&'static str, Option<f64>, Option<usize>, Option<f64>, f64);
    let cases: [Case; 10] = [
        ("rural-1", None, None, None, 4.00),
        ("rural-2", None, None, None, 6.80),
        ("rural-3", None, None, None, 3.87),
        ("urban-1", None, None, None, 12.93),
        ("urban-2", None, None, None, 6.97),
        ("rural-1", Some(0.97), Some(10), None, 2.90),
        ("rural-2", Some(1.03), Some(8), None, 3.87),
        ("rural-3", Some(0.93), Some(10), None, 2.63),
        ("urban-1", Some(1.5), None, Some(1.0), 11.77),
        ("urban-2", None, None, Some(1.0), 7.27),
    ];
    for (name, relief, degree, footprint, want) in cases {
        let env =
            experiment::environment_shaped(name, None, None, relief, degree, footprint).unwrap();
        let t = experiment::tour_sections(&env, 1, 30).unwrap();
        assert!(
            (t.mean_sections - want).abs() < 0.005,
            "{name} relief {relief:?} degree {degree:?} footprint {footprint:?}: {} sections, recorded {want}",
            t.mean_sections
        );
    }
}
