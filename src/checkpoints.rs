//! Checkpoint sets: CSV `lat,lon[,name]` and GeoJSON Points; validation; random generation.
//!
//! # Formats
//! * CSV with a header line naming the columns `lat`, `lon` (or `latitude`, `longitude`) and
//!   optionally `name`, in any order. Degrees WGS84.
//! * GeoJSON `FeatureCollection` of `Point` features (`[lon, lat]`), the name from the
//!   `name` property when present.
//!
//! Missing names become `cp1`, `cp2`, ... (1-based input order).

use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};

use crate::dem::{LocalDem, TileSet};
use crate::geodesy::LocalFrame;
use crate::terrain::Terrain;

/// A checkpoint the UAV must pass within the camera radius.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Checkpoint {
    /// Name (from the file, or `cp<N>` when it has none).
    pub name: String,
    /// Latitude, degrees WGS84.
    pub lat: f64,
    /// Longitude, degrees WGS84.
    pub lon: f64,
}

/// How messages name checkpoint `index` (0-based) named `name`: `#12 (mast-7)`, or `#12`
/// alone when the name says no more than the number (`cp12`, made up for a file that gave
/// none, or `cp012`).
pub fn label(index: usize, name: &str) -> String {
    let n = index + 1;
    let just_the_number = name
        .strip_prefix("cp")
        .filter(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
        .and_then(|d| d.parse::<usize>().ok())
        == Some(n);
    if just_the_number {
        format!("#{n}")
    } else {
        format!("#{n} ({name})")
    }
}

/// [`label`] of every checkpoint of a set.
pub fn labels(cps: &[Checkpoint]) -> Vec<String> {
    cps.iter()
        .enumerate()
        .map(|(i, c)| label(i, &c.name))
        .collect()
}

/// Errors reading or validating checkpoints; each names the file and, where it applies, the checkpoint.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CheckpointError {
    /// Any problem, with its message.
    #[error("{0}")]
    Invalid(String),
    /// Reading or writing the file failed.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error (in the message, deliberately not a `source()`, so a `{:#}`
        /// chain prints it once).
        error: std::io::Error,
    },
    /// The file is malformed.
    #[error("{path}: {reason}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong (with the line or feature number).
        reason: String,
    },
    /// One checkpoint is unusable.
    #[error("{file}: checkpoint {name:?} (#{number}, {lat}, {lon}): {reason}")]
    Checkpoint {
        /// The checkpoint file (or `checkpoints` when not from a file).
        file: String,
        /// The checkpoint's name.
        name: String,
        /// 1-based position in the file.
        number: usize,
        /// Latitude as given.
        lat: f64,
        /// Longitude as given.
        lon: f64,
        /// Why.
        reason: String,
    },
    /// Two checkpoints coincide.
    #[error("{file}: checkpoints {a:?} and {b:?} ({a_at} and {b_at}) are duplicates ({dist:.3} m apart)")]
    Duplicate {
        /// The checkpoint file.
        file: String,
        /// First name.
        a: String,
        /// Second name.
        b: String,
        /// Where the first is in the file.
        a_at: Place,
        /// Where the second is.
        b_at: Place,
        /// Their distance in metres.
        dist: f64,
    },
    /// The terrain under a checkpoint comes within the clearance of the ceiling (a well-formed
    /// but infeasible problem: `plan` exits 4).
    #[error("{file}: checkpoint {name:?} (#{number}, {lat}, {lon}): terrain {ground:.1} m AMSL breaks the ceiling: flying at {ceiling} m leaves {:.1} m, less than the clearance {clearance} m", ceiling - ground)]
    TooHigh {
        /// The checkpoint file.
        file: String,
        /// The checkpoint's name.
        name: String,
        /// 1-based position in the file.
        number: usize,
        /// Latitude.
        lat: f64,
        /// Longitude.
        lon: f64,
        /// Terrain height under it, metres AMSL.
        ground: f64,
        /// The ceiling, metres AMSL.
        ceiling: f64,
        /// The clearance, metres.
        clearance: f64,
    },
    /// The checkpoint's own ground clears, but its DEM cell holds a post above
    /// `ceiling - clearance` (the conservative cell rule of the planner, the mission build and
    /// `terraplan check`: a leg over the point is judged by the highest post of every cell it
    /// crosses), and no point within 0.9 x the camera radius clears by that rule either: no
    /// safe path can pass it (`plan` exits 4).
    #[error("{file}: checkpoint {name:?} (#{number}, {lat}, {lon}): its DEM cell holds a post at {post:.1} m AMSL, above {:.1} m (ceiling {ceiling} - clearance {clearance}), {}", ceiling - clearance, cell_too_high_tail(*within))]
    CellTooHigh {
        /// The checkpoint file.
        file: String,
        /// The checkpoint's name.
        name: String,
        /// 1-based position in the file.
        number: usize,
        /// Latitude.
        lat: f64,
        /// Longitude.
        lon: f64,
        /// The highest post of its cell, metres AMSL.
        post: f64,
        /// The ceiling, metres AMSL.
        ceiling: f64,
        /// The clearance, metres.
        clearance: f64,
        /// How far a clean point was looked for (0.9 Rc), metres.
        within: f64,
    },
    /// Some checkpoints lie in a region of safe ground (at most `ceiling - clearance`, by the
    /// planner's reachability grid, `plan::reach::SafetyGrid`, over the whole DEM) that no safe
    /// way joins to the region holding most checkpoints: a valley enclosed by higher ground
    /// (`plan` exits 4, `checkpoints check` 3; no safe closed path exists at this ceiling).
    #[error("{file}: checkpoint(s) {list} are enclosed by ground above {limit:.1} m AMSL (ceiling {ceiling} - clearance {clearance}; ground sampled every {step:.1} m over the DEM, the reachability check of `plan`): they lie in a valley or region that no safe path joins to the other checkpoints, so no safe closed path exists; raise the ceiling, or move or drop them")]
    Enclosed {
        /// The checkpoint file.
        file: String,
        /// The enclosed checkpoints: `name (#number, lat, lon)`, comma separated.
        list: String,
        /// Their names.
        names: Vec<String>,
        /// `ceiling - clearance`, metres AMSL.
        limit: f64,
        /// The ceiling, metres AMSL.
        ceiling: f64,
        /// The clearance, metres.
        clearance: f64,
        /// The reachability grid's step, metres.
        step: f64,
    },
    /// Fewer than three checkpoints.
    #[error("{file}: {count} checkpoint(s); a closed survey path needs at least 3")]
    TooFew {
        /// The checkpoint file.
        file: String,
        /// How many there are.
        count: usize,
    },
}

impl CheckpointError {
    /// True for a well-formed checkpoint set that cannot be flown at this ceiling and clearance
    /// (exit 4 in `plan`); false for bad input (exit 3).
    pub fn is_infeasible(&self) -> bool {
        matches!(
            self,
            CheckpointError::TooHigh { .. }
                | CheckpointError::CellTooHigh { .. }
                | CheckpointError::Enclosed { .. }
        )
    }
}

/// Checkpoints closer than this (metres) are duplicates.
pub const DUPLICATE_M: f64 = 1.0;

/// Where a checkpoint is in its file, for messages ([`load_located`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Place {
    /// The 1-based line a CSV row starts on, as an editor numbers lines: `line 5`.
    Line(usize),
    /// The 1-based index in a GeoJSON `features` array: `feature 2`.
    Feature(usize),
    /// Only the 1-based position in the set is known: `#5`.
    Number(usize),
}

impl std::fmt::Display for Place {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Place::Line(n) => write!(f, "line {n}"),
            Place::Feature(n) => write!(f, "feature {n}"),
            Place::Number(n) => write!(f, "#{n}"),
        }
    }
}

/// Largest checkpoint file terraplan reads (far more than any survey's checkpoints).
pub const MAX_FILE_BYTES: u64 = 16 * 1024 * 1024;

/// Read a checkpoint file (`.csv` or `.geojson`/`.json`). Every coordinate must be a finite
/// WGS84 latitude (-90..=90) and longitude (-180..=180); a file larger than
/// [`MAX_FILE_BYTES`] is refused before it is read.
pub fn load(path: &Path) -> Result<Vec<Checkpoint>, CheckpointError> {
    load_located(path).map(|(cps, _)| cps)
}

/// [`load`], with where each checkpoint is in the file, for messages: `line 5` (CSV, the
/// line its record starts on) or `feature 2` (GeoJSON, 1-based in `features`).
pub fn load_located(path: &Path) -> Result<(Vec<Checkpoint>, Vec<Place>), CheckpointError> {
    let io = |error| CheckpointError::Io {
        path: path.to_path_buf(),
        error,
    };
    let len = std::fs::metadata(path).map_err(io)?.len();
    if len > MAX_FILE_BYTES {
        return Err(perr(
            path,
            format!(
                "{len} bytes is larger than any checkpoint file ({MAX_FILE_BYTES} bytes at most)"
            ),
        ));
    }
    let text = std::fs::read_to_string(path).map_err(io)?;
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "geojson" | "json" => parse_geojson_located(path, &text),
        _ => parse_csv_located(path, &text),
    }
}

fn perr(path: &Path, reason: impl Into<String>) -> CheckpointError {
    CheckpointError::Parse {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

/// Parse CSV text (`path` only names the source in errors).
pub fn parse_csv(path: &Path, text: &str) -> Result<Vec<Checkpoint>, CheckpointError> {
    parse_csv_located(path, text).map(|(cps, _)| cps)
}

/// [`parse_csv`] with each checkpoint's line (`line 5`).
fn parse_csv_located(
    path: &Path,
    text: &str,
) -> Result<(Vec<Checkpoint>, Vec<Place>), CheckpointError> {
    let mut rdr = csv_reader(text, true);
    let headers = rdr
        .headers()
        .map_err(|e| perr(path, format!("cannot read the header: {e}")))?
        .clone();
    let find = |names: &[&str]| {
        headers
            .iter()
            .position(|h| names.contains(&h.to_ascii_lowercase().as_str()))
    };
    let (Some(ilat), Some(ilon)) = (
        find(&["lat", "latitude"]),
        find(&["lon", "lng", "longitude"]),
    ) else {
        return Err(perr(
            path,
            format!(
                "header line must name the columns lat,lon[,name]; found {:?}",
                headers.iter().collect::<Vec<_>>()
            ),
        ));
    };
    let iname = find(&["name"]);
    let starts = record_lines(text);
    let mut out = Vec::new();
    let mut at = Vec::new();
    for (k, rec) in rdr.records().enumerate() {
        // The line the record starts on ([`record_lines`] reads the same records, the header
        // first; the fallback only if the two readers disagreed).
        let line = starts.get(k + 1).copied().unwrap_or(k + 2);
        let rec = rec.map_err(|e| perr(path, format!("line {line}: {e}")))?;
        if rec.iter().all(|f| f.is_empty()) {
            continue;
        }
        let num = |i: usize, what: &str, lim: f64| -> Result<f64, CheckpointError> {
            let f = rec.get(i).unwrap_or("");
            let v = f
                .parse::<f64>()
                .map_err(|_| perr(path, format!("line {line}: {what} {f:?} is not a number")))?;
            coordinate(v, lim).map_err(|why| perr(path, format!("line {line}: {what} {f:?} {why}")))
        };
        let lat = num(ilat, "lat", 90.0)?;
        let lon = num(ilon, "lon", 180.0)?;
        let name = iname
            .and_then(|i| rec.get(i))
            .filter(|s| !s.is_empty())
            .map(str::to_string)
            .unwrap_or_else(|| format!("cp{}", out.len() + 1));
        out.push(Checkpoint { name, lat, lon });
        at.push(Place::Line(line));
    }
    Ok((out, at))
}

/// The CSV reader every checkpoint file is read with (fields trimmed, `#` comment lines, rows
/// may be short); `headers`: the first record is the header line.
fn csv_reader(text: &str, headers: bool) -> csv::Reader<&[u8]> {
    csv::ReaderBuilder::new()
        .has_headers(headers)
        .trim(csv::Trim::All)
        .flexible(true)
        .comment(Some(b'#'))
        .from_reader(text.as_bytes())
}

/// The 1-based line each CSV record (the header first) starts on, as an editor numbers lines
/// (a line ends at `\n`, `\r\n` or a lone `\r`). The records are split by the same reader
/// [`parse_csv`] uses, so a quoted field over several lines or a quote inside an unquoted
/// field (`O"Brien`) is read as it reads them; the reader's own line count cannot be used, as
/// a record's position is where the previous one ended, before the empty and `#` comment
/// lines it skips.
fn record_lines(text: &str) -> Vec<usize> {
    let bytes = text.as_bytes();
    let mut rdr = csv_reader(text, false);
    let mut rec = csv::ByteRecord::new();
    let mut starts = Vec::new();
    // Line breaks counted before byte `seen`.
    let (mut seen, mut line) = (0usize, 1usize);
    loop {
        let from = rdr.position().byte() as usize;
        match rdr.read_byte_record(&mut rec) {
            Ok(true) => {}
            Ok(false) | Err(_) => break,
        }
        // Skip what the reader skipped before the record: a BOM at the start, empty lines, and
        // comment lines (a `#` where a record would start, up to the next `\n`).
        let mut p = from;
        if p == 0 && bytes.starts_with(b"\xef\xbb\xbf") {
            p = 3;
        }
        while p < bytes.len() {
            match bytes[p] {
                b'\r' | b'\n' => p += 1,
                b'#' => {
                    p = bytes[p..]
                        .iter()
                        .position(|&b| b == b'\n')
                        .map_or(bytes.len(), |n| p + n + 1)
                }
                _ => break,
            }
        }
        // `p` never splits a `\r\n` (no `\r` or `\n` is at `p`), nor goes back.
        line += (seen..p)
            .filter(|&i| {
                bytes[i] == b'\n' || (bytes[i] == b'\r' && bytes.get(i + 1) != Some(&b'\n'))
            })
            .count();
        seen = seen.max(p);
        starts.push(line);
    }
    starts
}

/// A coordinate in degrees: finite and within `-lim..=lim`.
fn coordinate(v: f64, lim: f64) -> Result<f64, String> {
    if !v.is_finite() {
        return Err("is not a finite number".into());
    }
    if v.abs() > lim {
        return Err(format!("is outside -{lim}..={lim} degrees"));
    }
    Ok(v)
}

/// Parse GeoJSON text (`path` only names the source in errors).
pub fn parse_geojson(path: &Path, text: &str) -> Result<Vec<Checkpoint>, CheckpointError> {
    parse_geojson_located(path, text).map(|(cps, _)| cps)
}

/// [`parse_geojson`] with each checkpoint's feature number (`feature 2`).
fn parse_geojson_located(
    path: &Path,
    text: &str,
) -> Result<(Vec<Checkpoint>, Vec<Place>), CheckpointError> {
    let v: serde_json::Value =
        serde_json::from_str(text).map_err(|e| perr(path, format!("not JSON: {e}")))?;
    if v.get("type").and_then(|t| t.as_str()) != Some("FeatureCollection") {
        return Err(perr(path, "not a GeoJSON FeatureCollection"));
    }
    let feats = v
        .get("features")
        .and_then(|f| f.as_array())
        .ok_or_else(|| perr(path, "FeatureCollection without a features array"))?;
    let mut out = Vec::new();
    let mut at = Vec::new();
    for (i, f) in feats.iter().enumerate() {
        let g = f.get("geometry");
        if g.and_then(|g| g.get("type")).and_then(|t| t.as_str()) != Some("Point") {
            return Err(perr(
                path,
                format!("feature {}: geometry is not a Point", i + 1),
            ));
        }
        let c = g
            .and_then(|g| g.get("coordinates"))
            .and_then(|c| c.as_array())
            .filter(|c| c.len() >= 2)
            .ok_or_else(|| perr(path, format!("feature {}: Point without [lon, lat]", i + 1)))?;
        let num = |x: &serde_json::Value, what: &str, lim: f64| {
            let v = x.as_f64().ok_or_else(|| {
                perr(
                    path,
                    format!("feature {}: {what} {x} is not a number", i + 1),
                )
            })?;
            coordinate(v, lim)
                .map_err(|why| perr(path, format!("feature {}: {what} {v} {why}", i + 1)))
        };
        let lon = num(&c[0], "longitude", 180.0)?;
        let lat = num(&c[1], "latitude", 90.0)?;
        let name = f
            .get("properties")
            .and_then(|p| p.get("name"))
            .and_then(|n| n.as_str())
            .map(str::to_string)
            .unwrap_or_else(|| format!("cp{}", i + 1));
        out.push(Checkpoint { name, lat, lon });
        at.push(Place::Feature(i + 1));
    }
    Ok((out, at))
}

/// Write text via a temporary file in the same directory and a rename ([`crate::output`]).
fn write_atomic(path: &Path, text: &str) -> Result<(), CheckpointError> {
    crate::output::write_atomic(path, text.as_bytes()).map_err(|e| CheckpointError::Io {
        path: path.to_path_buf(),
        error: e.source,
    })
}

/// CSV text `lat,lon,name` (7 decimals, about 1 cm).
pub fn to_csv(cps: &[Checkpoint]) -> String {
    let mut s = String::from("lat,lon,name\n");
    for c in cps {
        s.push_str(&format!("{:.7},{:.7},{}\n", c.lat, c.lon, c.name));
    }
    s
}

/// GeoJSON FeatureCollection text (`type` first in every object, 7 decimals).
pub fn to_geojson(cps: &[Checkpoint]) -> String {
    #[derive(serde::Serialize)]
    struct Props<'a> {
        name: &'a str,
    }
    #[derive(serde::Serialize)]
    struct Geometry {
        r#type: &'static str,
        coordinates: [f64; 2],
    }
    #[derive(serde::Serialize)]
    struct Feature<'a> {
        r#type: &'static str,
        properties: Props<'a>,
        geometry: Geometry,
    }
    #[derive(serde::Serialize)]
    struct Collection<'a> {
        r#type: &'static str,
        features: Vec<Feature<'a>>,
    }
    let fc = Collection {
        r#type: "FeatureCollection",
        features: cps
            .iter()
            .map(|c| Feature {
                r#type: "Feature",
                properties: Props { name: &c.name },
                geometry: Geometry {
                    r#type: "Point",
                    coordinates: [round7(c.lon), round7(c.lat)],
                },
            })
            .collect(),
    };
    serde_json::to_string_pretty(&fc).unwrap_or_default() + "\n"
}

fn round7(v: f64) -> f64 {
    (v * 1e7).round() / 1e7
}

/// Write checkpoints as CSV, or GeoJSON when the extension is `.geojson`/`.json`
/// (temporary file + rename, so an existing file is never left half-written).
pub fn save(path: &Path, cps: &[Checkpoint]) -> Result<(), CheckpointError> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let text = match ext.as_str() {
        "geojson" | "json" => to_geojson(cps),
        _ => to_csv(cps),
    };
    write_atomic(path, &text)
}

/// Validate checkpoints for planning over `tiles` at `ceiling` (metres AMSL) with
/// `clearance` (metres): finite coordinates, inside the DEM, not on a void, terrain at most
/// `ceiling - clearance` at the point and by the conservative cell rule (the highest post of
/// its DEM cell), no duplicates (closer than [`DUPLICATE_M`]), at least 3. This is
/// [`validate_file_within`] with a camera radius of 0: the checkpoint itself must be flyable over.
pub fn validate(
    cps: &[Checkpoint],
    tiles: &TileSet,
    ceiling: f64,
    clearance: f64,
) -> Result<(), CheckpointError> {
    validate_named("checkpoints", cps, None, tiles, ceiling, clearance, 0.0)
}

/// [`validate`] with the checkpoint file's name for the messages.
pub fn validate_file(
    file: &Path,
    cps: &[Checkpoint],
    tiles: &TileSet,
    ceiling: f64,
    clearance: f64,
) -> Result<(), CheckpointError> {
    validate_file_within(file, cps, tiles, ceiling, clearance, 0.0)
}

/// [`validate_file`] for a camera radius `radius` (metres, `plan --radius`): a checkpoint
/// whose DEM cell holds a post above `ceiling - clearance` is accepted when some point within
/// `0.9 x radius` of it (the planner's anchor radius) clears the cell rule, since the path only
/// has to pass within the radius (the planner then passes it from such a point).
pub fn validate_file_within(
    file: &Path,
    cps: &[Checkpoint],
    tiles: &TileSet,
    ceiling: f64,
    clearance: f64,
    radius: f64,
) -> Result<(), CheckpointError> {
    validate_named(
        &file.display().to_string(),
        cps,
        None,
        tiles,
        ceiling,
        clearance,
        radius,
    )
}

/// [`validate_file_within`] for checkpoints read by [`load_located`]: the messages say where
/// in the file (`at[i]`, e.g. `line 5`) each named checkpoint is.
pub fn validate_located(
    file: &Path,
    cps: &[Checkpoint],
    at: &[Place],
    tiles: &TileSet,
    ceiling: f64,
    clearance: f64,
    radius: f64,
) -> Result<(), CheckpointError> {
    validate_named(
        &file.display().to_string(),
        cps,
        Some(at),
        tiles,
        ceiling,
        clearance,
        radius,
    )
}

/// The highest post of the DEM cell holding `(lat, lon)` (the cell rule of the mission check,
/// [`TileSet::max_along`] over a point); `None` over a void or outside.
fn cell_post(tiles: &TileSet, lat: f64, lon: f64) -> Option<f64> {
    tiles
        .max_along((lat, lon), (lat, lon))
        .filter(|h| h.is_finite())
}

/// Whether some point within `within` metres of `(lat, lon)` (on a grid of a quarter DEM cell,
/// nearest first) has a cell whose highest post is at most `limit`.
fn clean_point_within(tiles: &TileSet, lat: f64, lon: f64, within: f64, limit: f64) -> bool {
    if within <= 0.0 {
        return false;
    }
    let cell = tiles
        .tiles()
        .first()
        .map(|t| {
            let (dx, dy) = t.spacing_m();
            dx.min(dy)
        })
        .filter(|c| c.is_finite() && *c > 0.0)
        .unwrap_or(within);
    let step = (0.25 * cell).max(within / 40.0);
    let m = (within / step).floor() as i64;
    let frame = LocalFrame::new(lat, lon);
    let mut cands: Vec<(f64, [f64; 2])> = Vec::new();
    for dj in -m..=m {
        for di in -m..=m {
            let q = [di as f64 * step, dj as f64 * step];
            let d = q[0].hypot(q[1]);
            if d <= within && d > 0.0 {
                cands.push((d, q));
            }
        }
    }
    cands.sort_by(|a, b| a.0.total_cmp(&b.0));
    cands.iter().any(|(_, q)| {
        let (la, lo) = frame.to_geo(*q);
        cell_post(tiles, la, lo).is_some_and(|h| h <= limit)
    })
}

#[allow(clippy::too_many_arguments)]
fn validate_named(
    file: &str,
    cps: &[Checkpoint],
    at: Option<&[Place]>,
    tiles: &TileSet,
    ceiling: f64,
    clearance: f64,
    radius: f64,
) -> Result<(), CheckpointError> {
    let ext = tiles.extent();
    let bad = |i: usize, c: &Checkpoint, reason: String| CheckpointError::Checkpoint {
        file: file.to_string(),
        name: c.name.clone(),
        number: i + 1,
        lat: c.lat,
        lon: c.lon,
        reason,
    };
    let dem = tiles
        .tiles()
        .iter()
        .map(|t| t.path.display().to_string())
        .collect::<Vec<_>>()
        .join(", ");
    for (i, c) in cps.iter().enumerate() {
        if !c.lat.is_finite() || !c.lon.is_finite() || c.lat.abs() > 90.0 || c.lon.abs() > 180.0 {
            return Err(bad(
                i,
                c,
                "coordinates are not finite WGS84 degrees (NaN or out of range)".into(),
            ));
        }
        if !ext.contains(c.lat, c.lon) {
            return Err(bad(
                i,
                c,
                format!(
                    "outside the DEM {dem} (extent lat {:.5}..{:.5}, lon {:.5}..{:.5})",
                    ext.south, ext.north, ext.west, ext.east
                ),
            ));
        }
        let Some(h) = tiles.elevation(c.lat, c.lon) else {
            return Err(bad(
                i,
                c,
                format!("on a void (no elevation) in the DEM {dem}"),
            ));
        };
        if h > ceiling - clearance {
            return Err(CheckpointError::TooHigh {
                file: file.to_string(),
                name: c.name.clone(),
                number: i + 1,
                lat: c.lat,
                lon: c.lon,
                ground: h,
                ceiling,
                clearance,
            });
        }
    }
    if let Some(first) = cps.first() {
        let frame = LocalFrame::new(first.lat, first.lon);
        let xy: Vec<[f64; 2]> = cps.iter().map(|c| frame.to_local(c.lat, c.lon)).collect();
        for i in 0..cps.len() {
            for j in i + 1..cps.len() {
                let d = ((xy[i][0] - xy[j][0]).powi(2) + (xy[i][1] - xy[j][1]).powi(2)).sqrt();
                if d < DUPLICATE_M {
                    let place = |k: usize| {
                        at.and_then(|a| a.get(k))
                            .copied()
                            .unwrap_or(Place::Number(k + 1))
                    };
                    return Err(CheckpointError::Duplicate {
                        file: file.to_string(),
                        a: cps[i].name.clone(),
                        b: cps[j].name.clone(),
                        a_at: place(i),
                        b_at: place(j),
                        dist: d,
                    });
                }
            }
        }
    }
    if cps.len() < 3 {
        return Err(CheckpointError::TooFew {
            file: file.to_string(),
            count: cps.len(),
        });
    }
    // The conservative cell rule (issue #13), after the checks of bad input (exit 3 comes
    // before the infeasible exit 4): the highest post of the checkpoint's cell, or, when that
    // breaks the limit, a clean point within 0.9 Rc (the planner's anchor).
    let limit = ceiling - clearance;
    for (i, c) in cps.iter().enumerate() {
        let post = cell_post(tiles, c.lat, c.lon).unwrap_or(f64::INFINITY);
        if post > limit && !clean_point_within(tiles, c.lat, c.lon, 0.9 * radius, limit) {
            return Err(CheckpointError::CellTooHigh {
                file: file.to_string(),
                name: c.name.clone(),
                number: i + 1,
                lat: c.lat,
                lon: c.lon,
                post,
                ceiling,
                clearance,
                within: 0.9 * radius,
            });
        }
    }
    // Reachability (issue #13): the planner's own test (`plan::reach::SafetyGrid`, the
    // check `plan` refuses by), over the whole DEM.
    let dem = LocalDem::centred(tiles.clone());
    let xy: Vec<[f64; 2]> = cps
        .iter()
        .map(|c| dem.frame().to_local(c.lat, c.lon))
        .collect();
    let grid = reach_grid(&dem, &xy);
    let enclosed = if grid.connected(limit) {
        Vec::new()
    } else {
        grid.cut_off(limit)
    };
    if !enclosed.is_empty() {
        let list = enclosed
            .iter()
            .map(|&i| {
                let c = &cps[i];
                format!("{} (#{}, {}, {})", c.name, i + 1, c.lat, c.lon)
            })
            .collect::<Vec<_>>()
            .join(", ");
        return Err(CheckpointError::Enclosed {
            file: file.to_string(),
            list,
            names: enclosed.iter().map(|&i| cps[i].name.clone()).collect(),
            limit,
            ceiling,
            clearance,
            step: grid.step,
        });
    }
    Ok(())
}

/// The planner's reachability grid ([`crate::plan::reach::SafetyGrid`]: ground sampled at
/// half a DEM cell, at most 4,000,000 nodes, as `plan` builds it) over the whole DEM, with
/// the points `xy` (local metres) as its checkpoints.
fn reach_grid(dem: &LocalDem, xy: &[[f64; 2]]) -> crate::plan::reach::SafetyGrid {
    crate::plan::reach::SafetyGrid::new(dem, dem.bounds(), xy, 0.5 * dem.cell_size(), 4_000_000)
}

/// Options for [`random`].
#[derive(Debug, Clone, Copy)]
pub struct RandomOptions {
    /// How many checkpoints.
    pub count: usize,
    /// Flight altitude / ceiling (metres AMSL).
    pub ceiling: f64,
    /// Clearance (metres).
    pub clearance: f64,
    /// RNG seed (`rand_pcg::Pcg64::seed_from_u64`).
    pub seed: u64,
    /// Minimum distance between checkpoints (metres); `None` = `0.3 * sqrt(area / count)`.
    pub min_separation: Option<f64>,
    /// Distance kept from the DEM's edge (metres).
    pub margin: f64,
}

/// Random checkpoints inside the DEM (its local bounds shrunk by `margin`), on valid terrain
/// at most `ceiling - clearance`, at least `min_separation` apart; deterministic in `seed`.
pub fn random(tiles: &TileSet, opts: &RandomOptions) -> Result<Vec<Checkpoint>, CheckpointError> {
    let dem = LocalDem::centred(tiles.clone());
    let b = dem.bounds();
    let (x0, x1) = (b.x_min + opts.margin, b.x_max - opts.margin);
    let (y0, y1) = (b.y_min + opts.margin, b.y_max - opts.margin);
    if !(x0 < x1 && y0 < y1) {
        return Err(CheckpointError::Invalid(format!(
            "the DEM is too small for a {} m margin",
            opts.margin
        )));
    }
    let sep = opts
        .min_separation
        .unwrap_or(0.3 * ((x1 - x0) * (y1 - y0) / opts.count.max(1) as f64).sqrt());
    // Reachability (issue #13): only points in the largest region of safe cells, so that
    // `plan` never refuses a set for a point in an enclosed valley. A point outside it is
    // rejected like any other, inside the same loop: sets with no such point are unchanged.
    let limit = opts.ceiling - opts.clearance;
    let grid = reach_grid(&dem, &[]);
    let (labels, sizes) = grid.labels(limit);
    let main = (0..sizes.len()).max_by(|&a, &b| sizes[a].cmp(&sizes[b]).then(b.cmp(&a)));
    let main = main.map(|m| m as u32);
    let domain = dem.bounds();
    // A point's node joins the safe nodes around it (`plan` lowers a checkpoint's node to
    // its own ground), so it is in the main region when its node or a neighbour is.
    let in_main = |p: [f64; 2]| {
        let k = grid.node(p, &domain);
        main.is_some_and(|m| labels[k] == m || grid.around(k).any(|q| labels[q] == m))
    };
    let mut rng = rand_pcg::Pcg64::seed_from_u64(opts.seed);
    let mut xy: Vec<[f64; 2]> = Vec::new();
    let mut out = Vec::new();
    let max_tries = 20_000 * opts.count.max(1);
    let mut tries = 0;
    while out.len() < opts.count {
        tries += 1;
        if tries > max_tries {
            return Err(CheckpointError::Invalid(format!(
                "could place only {} of {} checkpoints where terrain <= {} m (ceiling {} - clearance {}), {sep:.0} m apart",
                out.len(),
                opts.count,
                opts.ceiling - opts.clearance,
                opts.ceiling,
                opts.clearance
            )));
        }
        let p = [rng.random_range(x0..x1), rng.random_range(y0..y1)];
        if xy
            .iter()
            .any(|q: &[f64; 2]| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt() < sep)
        {
            continue;
        }
        let (lat, lon) = dem.frame().to_geo(p);
        let (lat, lon) = (round7(lat), round7(lon));
        match tiles.elevation(lat, lon) {
            // One tolerance with the mission check (issue #13.5): a checkpoint is kept only
            // when it clears the ceiling by the clearance plus that tolerance, so the planner's
            // own test (`AL - ground >= Sd`, in its local frame) can never refuse it.
            Some(h) if opts.ceiling - h >= opts.clearance + crate::mission::check::TOLERANCE_M => {}
            _ => continue,
        }
        // And by the conservative cell rule (the highest post of its DEM cell), with the
        // splice's margin to spare, so that a leg can fly over the checkpoint itself.
        let cell_margin = crate::plan::splice::MARGIN_M.max(crate::mission::check::TOLERANCE_M);
        match cell_post(tiles, lat, lon) {
            Some(h) if opts.ceiling - h >= opts.clearance + cell_margin => {}
            _ => continue,
        }
        if !in_main(p) {
            continue;
        }
        xy.push(p);
        out.push(Checkpoint {
            name: format!("cp{:02}", out.len() + 1),
            lat,
            lon,
        });
    }
    Ok(out)
}

/// The end of [`CheckpointError::CellTooHigh`]'s message: with a camera radius, no point within
/// 0.9 Rc clears either; without one (`checkpoints check` without `--radius`), say how to give it.
fn cell_too_high_tail(within: f64) -> String {
    if within > 0.0 {
        format!(
            "and no point within {within:.0} m of it (0.9 x the camera radius) clears that rule: \
             no safe path can pass it"
        )
    } else {
        "so no leg can pass over the point itself; `plan` also accepts a clean point within 0.9 x \
         the camera radius (give `--radius RC` to `checkpoints check` to apply that rule)"
            .to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_label_is_the_number_and_the_name_unless_the_name_is_the_number() {
        assert_eq!(label(11, "mast-7"), "#12 (mast-7)");
        assert_eq!(label(11, "cp12"), "#12");
        assert_eq!(label(11, "cp012"), "#12");
        assert_eq!(label(11, "cp11"), "#12 (cp11)");
        assert_eq!(label(0, "cp"), "#1 (cp)");
        assert_eq!(label(0, "cp1x"), "#1 (cp1x)");
    }

    #[test]
    fn csv_records_are_found_on_their_lines() {
        // BOM, CRLF, a comment and an empty line between records, a quoted newline, a trailing
        // empty line.
        let text = "\u{feff}lat,lon,name\r\n1,2,a\r\n# note\r\n\r\n3,4,\"two\nlines\"\n5,6,c\n\n";
        assert_eq!(record_lines(text), vec![1, 2, 5, 7]);
        let (cps, at) = parse_csv_located(Path::new("t.csv"), text).unwrap();
        assert_eq!(cps.len(), 3);
        assert_eq!(cps[1].name, "two\nlines");
        assert_eq!(at, [Place::Line(2), Place::Line(5), Place::Line(7)]);
        assert_eq!(at[1].to_string(), "line 5");
        let e = parse_csv(Path::new("t.csv"), "lat,lon\n# c\n\n1,x\n").unwrap_err();
        assert_eq!(e.to_string(), "t.csv: line 4: lon \"x\" is not a number");
    }

    #[test]
    fn record_lines_skip_comments_and_empty_lines_before_and_between_records() {
        // Comments before the header and several in a row; a comment line ending in CRLF.
        let text = "# survey 12\n#\nlat,lon\n\n\n# a\r\n# b\n1,2\n3,4\n";
        assert_eq!(record_lines(text), vec![3, 8, 9]);
        // Only `#` at a record's start begins a comment: in a field it is data.
        assert_eq!(record_lines("lat,lon,name\n1,2,#3\n # x\n"), vec![1, 2, 3]);
    }

    #[test]
    fn record_lines_count_every_line_ending() {
        assert_eq!(record_lines("lat,lon\r\n1,2\r\n\r\n3,4\r\n"), vec![1, 2, 4]);
        // Lone CR (classic Mac) ends a line too, as in an editor.
        assert_eq!(record_lines("lat,lon\r1,2\r\r3,4"), vec![1, 2, 4]);
        // Mixed, no final line break.
        assert_eq!(record_lines("lat,lon\n\r\n1,2\r\r\n3,4"), vec![1, 3, 5]);
        // A BOM is not a line, and a comment right after it is still a comment.
        assert_eq!(record_lines("\u{feff}# c\nlat,lon\n1,2\n"), vec![2, 3]);
    }

    #[test]
    fn record_lines_follow_the_readers_quoting() {
        // Newlines (CRLF and LF) and a doubled quote inside quoted fields; the record after
        // starts on the line after the closing quote.
        let text = "lat,lon,name\r\n1,2,\"a\r\n\r\nb\"\r\n3,4,\"say \"\"hi\"\"\nthere\"\n5,6,c\n";
        assert_eq!(record_lines(text), vec![1, 2, 5, 7]);
        // A quote inside an unquoted field is data (O"Brien) and opens nothing; nor does a
        // comment-looking line inside a quoted field start a comment.
        let text = "lat,lon,name\n1,2,O\"Brien\n# x\n3,4,\"q\n# not a comment\"\n5,6,c\n";
        assert_eq!(record_lines(text), vec![1, 2, 4, 6]);
        let (cps, at) = parse_csv_located(Path::new("t.csv"), text).unwrap();
        assert_eq!(cps[0].name, "O\"Brien");
        assert_eq!(cps[1].name, "q\n# not a comment");
        assert_eq!(at, [Place::Line(2), Place::Line(4), Place::Line(6)]);
    }

    #[test]
    fn skipped_empty_rows_keep_the_others_lines() {
        // A row of empty fields is no checkpoint; the ones after keep their own lines.
        let (cps, at) = parse_csv_located(Path::new("t.csv"), "lat,lon\n1,2\n,\n3,4\n").unwrap();
        assert_eq!(cps.len(), 2);
        assert_eq!(at, [Place::Line(2), Place::Line(4)]);
        let g = r#"{"type":"FeatureCollection","features":[
            {"type":"Feature","geometry":{"type":"Point","coordinates":[2,1]},"properties":{}},
            {"type":"Feature","geometry":{"type":"Point","coordinates":[4,3]},"properties":{}}]}"#;
        let (_, at) = parse_geojson_located(Path::new("t.geojson"), g).unwrap();
        assert_eq!(at, [Place::Feature(1), Place::Feature(2)]);
        assert_eq!(at[1].to_string(), "feature 2");
        assert_eq!(Place::Number(3).to_string(), "#3");
    }
}
