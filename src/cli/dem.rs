//! `terraplan dem info|sample` (DEM work, issue 2).

use clap::{Args, Subcommand};

use crate::dem::TileSet;
use crate::error::{CmdResult, Exit, Failure, WithExit};

/// `terraplan dem ...`
#[derive(Debug, Args)]
pub struct DemCmd {
    /// Sub-command.
    #[command(subcommand)]
    pub command: DemSub,
}

/// DEM sub-commands.
#[derive(Debug, Subcommand)]
pub enum DemSub {
    /// Describe tiles: format, extent, resolution, datum, min/max, voids.
    Info(InfoArgs),
    /// Sample elevations at points.
    Sample(SampleArgs),
}

/// `dem info`
#[derive(Debug, Args)]
pub struct InfoArgs {
    /// Tile files or directories.
    #[arg(required = true)]
    pub paths: Vec<std::path::PathBuf>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Largest number of posts one tile may hold (default 100000000, or the environment
    /// variable TERRAPLAN_MAX_DEM_CELLS); a larger tile is refused before it is read.
    #[arg(long, value_name = "N")]
    pub max_dem_cells: Option<u64>,
}

/// `dem sample`
#[derive(Debug, Args)]
pub struct SampleArgs {
    /// Tile file or directory.
    pub path: std::path::PathBuf,
    /// A point `LAT,LON` (repeatable).
    #[arg(long = "at", required = true, allow_hyphen_values = true)]
    pub at: Vec<String>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Largest number of posts one tile may hold (default 100000000, or the environment
    /// variable TERRAPLAN_MAX_DEM_CELLS); a larger tile is refused before it is read.
    #[arg(long, value_name = "N")]
    pub max_dem_cells: Option<u64>,
}

/// Apply `--max-dem-cells` (0 is refused: it would refuse every tile).
fn max_cells(n: Option<u64>) -> Result<(), Failure> {
    match n {
        Some(0) => Err(Failure::new(
            Exit::Usage,
            anyhow::anyhow!("--max-dem-cells 0: the limit must be at least 1 post"),
        )),
        Some(n) => {
            crate::dem::set_max_cells(n);
            Ok(())
        }
        None => Ok(()),
    }
}

/// Run `dem`.
pub fn run(cmd: DemCmd) -> CmdResult {
    match &cmd.command {
        DemSub::Info(a) => max_cells(a.max_dem_cells)?,
        DemSub::Sample(a) => max_cells(a.max_dem_cells)?,
    }
    match cmd.command {
        DemSub::Info(a) => info(a),
        DemSub::Sample(a) => sample(a),
    }
}

fn print(text: &str) -> CmdResult {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|_| out.flush())
        .exit(Exit::Output)?;
    Ok(Exit::Ok)
}

fn info(a: InfoArgs) -> CmdResult {
    let set = TileSet::open(&a.paths).exit(Exit::BadInput)?;
    let mut tiles = Vec::new();
    let mut text = String::new();
    for t in set.tiles() {
        let e = t.extent();
        let (sx, sy) = t.spacing_m();
        let datum = t.crs.datum_name();
        let (step_x, step_y) = (t.step[0], t.step[1]);
        let units = if t.crs.is_geographic() {
            "deg".to_string()
        } else if (t.crs.unit_m() - 1.0).abs() < 1e-12 {
            "m".to_string()
        } else {
            format!("x {} m", t.crs.unit_m())
        };
        tiles.push(serde_json::json!({
            "path": t.path.display().to_string(),
            "format": t.format.name(),
            "detail": t.detail,
            "crs": t.crs.name(),
            "datum": datum,
            "rows": t.grid.rows,
            "cols": t.grid.cols,
            "extent": e,
            "step": [step_x, step_y],
            "step_units": units,
            "resolution_m": [sx, sy],
            "height_unit": t.unit,
            "min_native": finite(t.stats.min),
            "max_native": finite(t.stats.max),
            "min_m": finite(t.stats.min * t.unit_to_m),
            "max_m": finite(t.stats.max * t.unit_to_m),
            "voids": t.voids(),
            "notes": t.notes,
            "memory_bytes": t.grid.bytes(),
        }));
        text.push_str(&format!(
            "{}\n  format:     {}{}\n  crs:        {}\n  datum:      {}\n  grid:       {} rows x {} cols, step {} x {} {units} (~{sx:.1} x {sy:.1} m)\n  extent:     lat {:.6} .. {:.6}, lon {:.6} .. {:.6} (post centres, WGS84)\n  elevation:  {}{}\n  voids:      {}\n",
            t.path.display(),
            t.format.name(),
            if t.detail.is_empty() { String::new() } else { format!(" ({})", t.detail) },
            t.crs.name(),
            datum,
            t.grid.rows,
            t.grid.cols,
            short(step_x),
            short(step_y),
            e.south,
            e.north,
            e.west,
            e.east,
            range_m(t.stats.min * t.unit_to_m, t.stats.max * t.unit_to_m),
            if t.unit == "m" { String::new() } else { format!(" ({} .. {} {} in the file)", t.stats.min, t.stats.max, t.unit) },
            t.voids(),
        ));
    }
    let e = set.extent();
    let (lo, hi) = set.height_range();
    if a.json {
        let v = serde_json::json!({
            "tiles": tiles,
            "extent": e,
            "resolution_deg": set.resolution_deg(),
            "resolution_m": set.resolution_m(),
            "min_m": finite(lo),
            "max_m": finite(hi),
            "voids": set.void_count(),
            "notes": set.notes(),
            "sampling": set.sampling_note(),
            "priority": set.priority().map(|t| t.path.display().to_string()).collect::<Vec<_>>(),
            "memory_bytes": set.memory_bytes(),
        });
        let s = serde_json::to_string_pretty(&v).map_err(|e| Failure::new(Exit::Internal, e))?;
        return print(&(s + "\n"));
    }
    text.push_str(&format!(
        "tile set: {} tile(s), lat {:.6} .. {:.6}, lon {:.6} .. {:.6}, finest step {:.3e} deg (~{:.1} m), {}, {} voids, {} bytes of posts\n",
        set.tiles().len(), e.south, e.north, e.west, e.east, set.resolution_deg(), set.resolution_m(), range_m(lo, hi), set.void_count(), set.memory_bytes()
    ));
    if let Some(n) = set.sampling_note() {
        text.push_str(&format!("sampling: {n}\n"));
    }
    for n in set.notes() {
        text.push_str(&format!("note: {n}\n"));
    }
    print(&text)
}

/// Parse `LAT,LON`.
pub fn parse_latlon(s: &str) -> Result<(f64, f64), String> {
    let mut it = s.split(',').map(str::trim);
    let (Some(a), Some(b), None) = (it.next(), it.next(), it.next()) else {
        return Err(format!("--at {s:?}: expected LAT,LON"));
    };
    let lat: f64 = a
        .parse()
        .map_err(|_| format!("--at {s:?}: latitude {a:?} is not a number"))?;
    let lon: f64 = b
        .parse()
        .map_err(|_| format!("--at {s:?}: longitude {b:?} is not a number"))?;
    if !(lat.is_finite() && lon.is_finite() && lat.abs() <= 90.0 && lon.abs() <= 180.0) {
        return Err(format!("--at {s:?}: not a latitude/longitude in degrees"));
    }
    Ok((lat, lon))
}

fn sample(a: SampleArgs) -> CmdResult {
    let pts =
        a.at.iter()
            .map(|s| parse_latlon(s))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| Failure::new(Exit::BadInput, anyhow::anyhow!(e)))?;
    let set = TileSet::open_path(&a.path).exit(Exit::BadInput)?;
    let vals: Vec<Option<f64>> = pts.iter().map(|&(la, lo)| set.elevation(la, lo)).collect();
    if a.json {
        /// One sampled point, fields in the documented order.
        #[derive(serde::Serialize)]
        struct Point {
            lat: f64,
            lon: f64,
            elevation: Option<f64>,
        }
        let v: Vec<Point> = pts
            .iter()
            .zip(&vals)
            .map(|(&(lat, lon), &elevation)| Point {
                lat,
                lon,
                elevation,
            })
            .collect();
        let s = serde_json::to_string(&v).map_err(|e| Failure::new(Exit::Internal, e))?;
        return print(&(s + "\n"));
    }
    let mut text = String::new();
    for (&(lat, lon), e) in pts.iter().zip(&vals) {
        match e {
            Some(h) => text.push_str(&format!("{lat} {lon} {h:.3}\n")),
            None => text.push_str(&format!("{lat} {lon} none (void or outside the DEM)\n")),
        }
    }
    print(&text)
}

/// `Some(v)` for a finite value (JSON `null` otherwise).
fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// `lo .. hi m` of valid posts, or "no valid posts".
fn range_m(lo: f64, hi: f64) -> String {
    if lo.is_finite() && hi.is_finite() {
        format!("{lo:.1} .. {hi:.1} m")
    } else {
        "no valid posts".to_string()
    }
}

/// A grid step for people: at most 10 significant digits, so 0.002750000000000042 reads 0.00275.
fn short(v: f64) -> String {
    let s = format!("{v:.10e}");
    s.parse::<f64>().map(|x| format!("{x}")).unwrap_or(s)
}
