//! DEM benchmarks (plain timing main, `cargo bench --bench dem`): SRTM3 load time, bilinear
//! samples per second on one core, `LocalDem::height` cost, segment walk cost, memory vs the
//! raw grid. Uses `../shared/dem/N44W072.hgt` when present, else the bundled tile only.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Instant;

use terraplan::dem::{LocalDem, TileSet};
use terraplan::terrain::Terrain;

fn rss_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let l = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    l.split_whitespace().nth(1)?.parse().ok()
}

/// CPU time of this thread in seconds (from /proc/thread-self/schedstat, nanoseconds on
/// CPU): unlike wall-clock time it does not count time the thread waits for a core, which
/// matters on a shared machine. Falls back to wall-clock when unavailable.
struct Clock(Instant, Option<u64>);
fn cpu_ns() -> Option<u64> {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}
impl Clock {
    fn start() -> Self {
        Clock(Instant::now(), cpu_ns())
    }
    fn secs(&self) -> f64 {
        match (self.1, cpu_ns()) {
            (Some(a), Some(b)) => (b - a) as f64 * 1e-9,
            _ => self.0.elapsed().as_secs_f64(),
        }
    }
}

/// A tiny deterministic generator for query points (not part of any result).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn bench_tile(name: &str, path: &Path) {
    println!("== {name}: {}", path.display());
    // Load (wall-clock: includes the file read; min and median of 15).
    let rss0 = rss_kib();
    let first = TileSet::open_path(path).expect("open tile");
    let rss1 = rss_kib();
    drop(first);
    let mut times = Vec::new();
    let mut set = None;
    for _ in 0..15 {
        let t = Instant::now();
        let s = TileSet::open_path(path).expect("open tile");
        times.push(t.elapsed().as_secs_f64() * 1e3);
        set = Some(black_box(s));
    }
    let set = set.unwrap();
    let t = &set.tiles()[0];
    let raw = t.grid.rows * t.grid.cols * 2;
    println!(
        "load: median {:.2} ms (min {:.2} ms) over {} runs",
        median(times.clone()),
        times.iter().cloned().fold(f64::INFINITY, f64::min),
        times.len()
    );
    println!(
        "memory: posts {} bytes + headers = {} bytes; raw grid (rows*cols*2) {} bytes; ratio {:.4}; RSS growth over the first load {:?} KiB",
        t.grid.bytes(),
        set.memory_bytes(),
        raw,
        set.memory_bytes() as f64 / raw as f64,
        rss1.zip(rss0).map(|(a, b)| a as i64 - b as i64)
    );
    // Bilinear samples by lat/lon.
    let e = set.extent();
    let n = 4_000_000;
    let mut rng = Lcg(42);
    let pts: Vec<(f64, f64)> = (0..n)
        .map(|_| {
            (
                e.south + (e.north - e.south) * rng.next(),
                e.west + (e.east - e.west) * rng.next(),
            )
        })
        .collect();
    let mut best = 0.0f64;
    for _ in 0..5 {
        let t0 = Clock::start();
        let mut acc = 0.0;
        for &(la, lo) in &pts {
            acc += set.elevation(la, lo).unwrap_or(0.0);
        }
        black_box(acc);
        best = best.max(n as f64 / t0.secs());
    }
    println!(
        "bilinear TileSet::elevation, random points: {:.1} M samples/s (best of 5, one core CPU time)",
        best / 1e6
    );
    // Coherent: 1000 samples along each of 4000 random 2 km lines (as a path evaluation does).
    let lines: Vec<(f64, f64, f64, f64)> = (0..4000)
        .map(|_| {
            let la = e.south + 0.02 + (e.north - e.south - 0.04) * rng.next();
            let lo = e.west + 0.02 + (e.east - e.west - 0.04) * rng.next();
            let ang = std::f64::consts::TAU * rng.next();
            (la, lo, 0.018 * ang.sin(), 0.018 * ang.cos())
        })
        .collect();
    let mut best_c = 0.0f64;
    for _ in 0..5 {
        let t0 = Clock::start();
        let mut acc = 0.0;
        for &(la, lo, dla, dlo) in &lines {
            for k in 0..1000 {
                let f = k as f64 * 1e-3;
                acc += set.elevation(la + f * dla, lo + f * dlo).unwrap_or(0.0);
            }
        }
        black_box(acc);
        best_c = best_c.max(4e6 / t0.secs());
    }
    println!(
        "bilinear TileSet::elevation, along lines: {:.1} M samples/s (best of 5, one core CPU time)",
        best_c / 1e6
    );
    // LocalDem.
    let t0 = Clock::start();
    let dem = LocalDem::centred(set);
    println!("LocalDem::new: {:.2} ms", t0.secs() * 1e3);
    let b = dem.bounds();
    let xy: Vec<(f64, f64)> = (0..n)
        .map(|_| {
            (
                b.x_min + b.width() * rng.next(),
                b.y_min + b.height() * rng.next(),
            )
        })
        .collect();
    let mut best_ns = f64::INFINITY;
    for _ in 0..5 {
        let t0 = Clock::start();
        let mut acc = 0.0;
        for &(x, y) in &xy {
            acc += dem.height(x, y).unwrap_or(0.0);
        }
        black_box(acc);
        best_ns = best_ns.min(t0.secs() * 1e9 / n as f64);
    }
    println!("LocalDem::height, random points in bounds: {best_ns:.1} ns/call (best of 5)");
    // Coherent: 1000 heights along each of 4000 random 2 km lines (a path evaluation).
    let segs: Vec<(f64, f64, f64, f64)> = (0..4000)
        .map(|_| {
            let x = b.x_min + 2000.0 + (b.width() - 4000.0) * rng.next();
            let y = b.y_min + 2000.0 + (b.height() - 4000.0) * rng.next();
            let ang = std::f64::consts::TAU * rng.next();
            (x, y, 2000.0 * ang.cos(), 2000.0 * ang.sin())
        })
        .collect();
    let mut best_c = f64::INFINITY;
    for _ in 0..5 {
        let t0 = Clock::start();
        let mut acc = 0.0;
        for &(x, y, dx, dy) in &segs {
            for k in 0..1000 {
                let f = k as f64 * 1e-3;
                acc += dem.height(x + f * dx, y + f * dy).unwrap_or(0.0);
            }
        }
        black_box(acc);
        best_c = best_c.min(t0.secs() * 1e9 / 4e6);
    }
    println!("LocalDem::height, along lines: {best_c:.1} ns/call (best of 5)");
    let m = 20_000;
    let t0 = Clock::start();
    let mut acc = 0.0;
    for &(x, y) in xy.iter().take(m) {
        let a = [
            x.clamp(b.x_min, b.x_max - 1000.0),
            y.clamp(b.y_min, b.y_max - 1000.0),
        ];
        acc += dem
            .max_height_on_segment(a, [a[0] + 800.0, a[1] + 600.0])
            .unwrap_or(0.0);
    }
    black_box(acc);
    println!(
        "LocalDem::max_height_on_segment (1 km): {:.2} us/call",
        t0.secs() * 1e6 / m as f64
    );
}

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let srtm = root.join("../shared/dem/N44W072.hgt");
    // TERRAPLAN_DEM_BENCH=projected runs only the last section (projected vs geographic).
    let only_projected = std::env::var("TERRAPLAN_DEM_BENCH").as_deref() == Ok("projected");
    if !only_projected {
        if srtm.exists() {
            bench_tile("SRTM3", &srtm);
        } else {
            println!("SKIPPED SRTM3: {} not found", srtm.display());
        }
        bench_tile("bundled GeoTIFF", &root.join("dem/rmnp-dem.tif"));
    }
    if srtm.exists() {
        bench_projected(&srtm);
    }
}

/// Samples/s (best of 5, one core) of `TileSet::elevation` at `pts`.
fn rate(set: &TileSet, pts: &[(f64, f64)]) -> f64 {
    let mut best = 0.0f64;
    for _ in 0..5 {
        let t0 = Clock::start();
        let mut acc = 0.0;
        for &(la, lo) in pts {
            acc += set.elevation(la, lo).unwrap_or(0.0);
        }
        black_box(acc);
        best = best.max(pts.len() as f64 / t0.secs());
    }
    best
}

/// Sampling a projected tile (proj4rs) against the geographic original: the same SRTM3 posts
/// warped by `gdalwarp` (when installed) to NAD83 / UTM 19N and to Web Mercator, sampled at the
/// same random lat/lon points (target: projected <= 2x the cost of geographic).
fn bench_projected(srtm: &Path) {
    println!("== projected vs geographic (same posts warped by gdalwarp)");
    let dir = std::env::temp_dir().join(format!("terraplan-bench-dem-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let geo = TileSet::open_path(srtm).expect("open tile");
    let e = geo.extent();
    let mut rng = Lcg(7);
    let pts: Vec<(f64, f64)> = (0..400_000)
        .map(|_| {
            (
                e.south + 0.1 + (e.north - e.south - 0.2) * rng.next(),
                e.west + 0.1 + (e.east - e.west - 0.2) * rng.next(),
            )
        })
        .collect();
    let g = rate(&geo, &pts);
    println!("geographic SRTM3: {:.2} M samples/s", g / 1e6);
    for code in [26919, 3857] {
        let out = dir.join(format!("p{code}.tif"));
        let ok = std::process::Command::new("gdalwarp")
            .args([
                "-q",
                "-overwrite",
                "-t_srs",
                &format!("EPSG:{code}"),
                "-r",
                "bilinear",
            ])
            .arg(srtm)
            .arg(&out)
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            println!("SKIPPED projected: gdalwarp is not installed");
            break;
        }
        let set = TileSet::open_path(&out).expect("open warped tile");
        let p = rate(&set, &pts);
        println!(
            "EPSG:{code} (proj4rs): {:.2} M samples/s, {:.2}x the cost of geographic",
            p / 1e6,
            g / p
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
