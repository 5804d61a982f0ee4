//! Planner speed (issue 3 targets), `cargo bench --bench planner`:
//! * utility evaluations per second on one core at ~1000 path samples;
//! * one plan: 40 checkpoints, GA_5, population 20, 1000 generations, wall time on all cores.
//!
//! The terrain is a DEM-like bilinear grid (RMNP-sized: 35 x 44 km, 233 m posts) filled with
//! Gaussian hills, so a height query costs what a real grid lookup costs.

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use terraplan::plan::{self, ga, utility, Method, Problem, Settings};
use terraplan::terrain::{Rect, Terrain};

struct Grid {
    nx: usize,
    ny: usize,
    cell: f64,
    h: Vec<f64>,
}

impl Terrain for Grid {
    fn bounds(&self) -> Rect {
        Rect {
            x_min: 0.0,
            y_min: 0.0,
            x_max: (self.nx - 1) as f64 * self.cell,
            y_max: (self.ny - 1) as f64 * self.cell,
        }
    }
    fn height(&self, x: f64, y: f64) -> Option<f64> {
        let (fx, fy) = (x / self.cell, y / self.cell);
        if !(fx >= 0.0 && fy >= 0.0) {
            return None;
        }
        let (i, j) = (
            (fx as usize).min(self.nx - 2),
            (fy as usize).min(self.ny - 2),
        );
        if fx > (self.nx - 1) as f64 || fy > (self.ny - 1) as f64 {
            return None;
        }
        let (tx, ty) = (fx - i as f64, fy - j as f64);
        let k = j * self.nx + i;
        let h = &self.h;
        Some(
            (h[k] * (1.0 - tx) + h[k + 1] * tx) * (1.0 - ty)
                + (h[k + self.nx] * (1.0 - tx) + h[k + self.nx + 1] * tx) * ty,
        )
    }
    fn cell_size(&self) -> f64 {
        self.cell
    }
    fn height_range(&self) -> (f64, f64) {
        let lo = self.h.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = self.h.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (lo, hi)
    }
}

fn terrain(rng: &mut Pcg64) -> Grid {
    let (nx, ny, cell) = (152, 187, 233.0);
    let hills: Vec<[f64; 4]> = (0..25)
        .map(|_| {
            [
                rng.random::<f64>() * 151.0 * cell,
                rng.random::<f64>() * 186.0 * cell,
                1500.0 + rng.random::<f64>() * 2500.0,
                400.0 + rng.random::<f64>() * 600.0,
            ]
        })
        .collect();
    let mut h = Vec::with_capacity(nx * ny);
    for j in 0..ny {
        for i in 0..nx {
            let (x, y) = (i as f64 * cell, j as f64 * cell);
            let mut z = 2500.0;
            for k in &hills {
                z +=
                    k[3] * (-((x - k[0]).powi(2) + (y - k[1]).powi(2)) / (2.0 * k[2] * k[2])).exp();
            }
            h.push(z);
        }
    }
    Grid { nx, ny, cell, h }
}

/// Process CPU time (user + system) in seconds, from /proc/self/stat (Linux; 0 elsewhere).
/// Reported next to wall time because the bench machine is shared.
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    let rest = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11).and_then(|v| v.parse().ok()).unwrap_or(0.0)
        + f.get(12).and_then(|v| v.parse().ok()).unwrap_or(0.0);
    ticks / 100.0
}

fn main() {
    let mut rng = Pcg64::seed_from_u64(2021);
    let t = terrain(&mut rng);
    let settings = Settings::table2()
        .with_ceiling(3700.0)
        .with_clearance(50.0)
        .with_radius(250.0)
        .with_length_unit(t.cell_size());
    let mut cps = Vec::new();
    let b = t.bounds();
    while cps.len() < 40 {
        let p = [
            b.x_min + rng.random::<f64>() * b.width(),
            b.y_min + rng.random::<f64>() * b.height(),
        ];
        if t.height(p[0], p[1]).unwrap() < 3500.0 {
            cps.push(p);
        }
    }
    let problem = Problem {
        terrain: &t,
        checkpoints: cps.clone(),
        settings: settings.clone(),
    };
    println!("planner bench: {} threads", rayon::current_num_threads());

    // 1. Single-core evaluation rate on ACO-based individuals.
    for (cache, points) in [
        (false, None),
        (true, None),
        (false, Some(1000)),
        (true, Some(1000)),
    ] {
        let s = match points {
            Some(n) => settings.clone().with_sampling(plan::Sampling::Points(n)),
            None => settings.clone(),
        };
        let ev = ga::make_evaluator(&t, &cps, &s, cache);
        let init = plan::init::initial_population(&problem, &settings, &ev, Method::Ga5, 1);
        let mut ws = utility::Workspace::default();
        let mut samples = 0usize;
        let n = 20_000;
        let start = Instant::now();
        let cpu0 = cpu_seconds();
        let mut acc = 0.0;
        for k in 0..n {
            let ind = &init.population[k % init.population.len()];
            acc += ev.evaluate(&ind.genome, &mut ws).f;
            samples += ws.path.len();
        }
        let dt = start.elapsed().as_secs_f64();
        let cpu = cpu_seconds() - cpu0;
        println!(
            "evaluate ({}, {}): {:.0} evaluations/s on one core by wall clock, {:.0} per CPU-second; {:.0} path samples per evaluation, {:.1} us each (checksum {:.3e})",
            if cache { "grid cache" } else { "direct terrain" },
            if points.is_some() { "1000 points" } else { "half-cell spacing" },
            n as f64 / dt,
            n as f64 / cpu,
            samples as f64 / n as f64,
            dt / n as f64 * 1e6,
            acc
        );
    }

    // 2. One plan: 40 checkpoints, GA_5, p = 20, G = 1000, all cores.
    for paper in [false, true] {
        let mut s = settings.clone().with_paper(paper);
        s = s.with_stall_generations(None);
        let p = Problem {
            terrain: &t,
            checkpoints: cps.clone(),
            settings: s,
        };
        let mut times = Vec::new();
        let mut last = None;
        let cpu0 = cpu_seconds();
        for seed in 0..5 {
            let start = Instant::now();
            let r = plan::run(&p, Method::Ga5, seed, &mut |_| {}).expect("feasible bench problem");
            times.push(start.elapsed().as_secs_f64());
            last = Some(r);
        }
        let cpu = (cpu_seconds() - cpu0) / 5.0;
        times.sort_by(f64::total_cmp);
        let r = last.expect("ran");
        println!(
            "plan GA_5 40 cps p=20 G=1000 ({}): median {:.3} s wall, min {:.3} s, max {:.3} s over 5 seeds, {:.3} CPU-s per plan; {} evaluations, {:.0} evaluations/s; last: fitness {:.3e}, unvisited {}, collided points {}, inserted {}",
            if paper { "paper mode" } else { "default" },
            times[2],
            times[0],
            times[4],
            cpu,
            r.evaluations,
            r.evaluations as f64 / times[2],
            r.utility.fitness,
            r.utility.f2,
            r.utility.f4,
            r.inserted
        );
    }

    // 3. The real thing: the bundled tile and missions/rmnp-40.csv, as `terraplan plan` runs it.
    rmnp();
}

fn rmnp() {
    use terraplan::dem::{LocalDem, TileSet};
    use terraplan::geodesy::LocalFrame;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let (dem, cps) = (
        root.join("dem/rmnp-dem.tif"),
        root.join("missions/rmnp-40.csv"),
    );
    let tiles = TileSet::open(std::slice::from_ref(&dem)).expect("the bundled tile");
    let cps = terraplan::checkpoints::load(&cps).expect("missions/rmnp-40.csv");
    let (mut s, mut n, mut w, mut e) = (90.0f64, -90.0f64, 180.0f64, -180.0f64);
    for c in &cps {
        s = s.min(c.lat);
        n = n.max(c.lat);
        w = w.min(c.lon);
        e = e.max(c.lon);
    }
    let frame = LocalFrame::new(0.5 * (s + n), 0.5 * (w + e));
    let dem = LocalDem::new(tiles, frame);
    let local: Vec<[f64; 2]> = cps.iter().map(|c| frame.to_local(c.lat, c.lon)).collect();
    let settings = Settings::table2()
        .with_ceiling(3700.0)
        .with_clearance(50.0)
        .with_radius(250.0)
        .with_length_unit(dem.cell_size());
    for (label, stall) in [("no early stop", None), ("early stop 200", Some(200))] {
        let p = Problem {
            terrain: &dem,
            checkpoints: local.clone(),
            settings: settings.clone().with_stall_generations(stall),
        };
        let mut times = Vec::new();
        let mut feasible = 0;
        let mut gens = Vec::new();
        let cpu0 = cpu_seconds();
        for seed in 1..=5 {
            let start = Instant::now();
            let r = plan::run(&p, Method::Ga5, seed, &mut |_| {}).expect("rmnp plan");
            times.push(start.elapsed().as_secs_f64());
            feasible += r.utility.feasible() as usize;
            gens.push(r.generations);
        }
        let cpu = (cpu_seconds() - cpu0) / 5.0;
        times.sort_by(f64::total_cmp);
        println!(
            "rmnp plan GA_5 40 cps p=20 G=1000 ({label}): median {:.3} s wall (min {:.3}, max {:.3}), {:.3} CPU-s per plan; feasible {feasible}/5; generations {gens:?}",
            times[2], times[0], times[4], cpu
        );
    }
}
