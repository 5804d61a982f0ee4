//! USGS ASCII DEM reader (A and B records; the 7.5-minute UTM quads such as the paper's
//! `sanfranciscos.dem`).
//!
//! # Georeferencing rules
//! * Records are 1024-byte blocks (CR/LF characters are ignored, for files with one record per
//!   line). The A record gives the planimetric system (only 1 = UTM is read), the zone, ground
//!   units (metres, or feet converted to metres), elevation units (1 = feet, 2 = metres), the
//!   post spacing and the horizontal datum (field 890..892: 1 NAD27, 3 WGS84, 4 NAD83; blank
//!   means NAD27, as the standard says for older files).
//! * Each B record is one south-to-north profile: its first post's easting/northing, the
//!   number of posts, a local datum elevation and integers scaled by the A record's z
//!   resolution. `-32767` (anything <= -32000) is a void.
//! * Profiles start at different northings (the quad is not a UTM rectangle), so the posts are
//!   placed on one north-up grid over all profiles; posts outside every profile are voids.
//! * Heights are kept in the file's unit (feet for `sanfranciscos.dem`); [`crate::dem::TileSet`]
//!   converts them to metres (1 ft = 0.3048 m), [`crate::dem::GridTerrain`] can keep them.

use std::path::Path;

use super::grid::{Grid, Samples};
use super::{Crs, DemError, Format, Tile};
use crate::geodesy::Datum;

struct Fields<'a> {
    b: &'a [u8],
    path: &'a Path,
}

impl Fields<'_> {
    fn text(&self, from: usize, to: usize) -> &str {
        let to = to.min(self.b.len());
        let from = from.min(to);
        std::str::from_utf8(&self.b[from..to]).unwrap_or("").trim()
    }
    fn int(&self, from: usize, to: usize, what: &str) -> Result<i64, DemError> {
        let t = self.text(from, to);
        t.parse::<i64>().map_err(|_| {
            DemError::format(self.path, format!("bad {what} field {t:?} at byte {from}"))
        })
    }
    fn real(&self, from: usize, to: usize, what: &str) -> Result<f64, DemError> {
        let t = self.text(from, to).replace(['D', 'd'], "E");
        t.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| {
                DemError::format(self.path, format!("bad {what} field {t:?} at byte {from}"))
            })
    }
}

/// Read one USGS ASCII DEM.
pub fn read(path: &Path) -> Result<Tile, DemError> {
    let raw = std::fs::read(path).map_err(|e| DemError::io(path, e))?;
    from_bytes(path, &raw)
}

/// Read a USGS ASCII DEM from its bytes (`path` names it in errors).
///
/// Memory: posts are only allocated for profiles present in the bytes, and the grid over all
/// profiles is checked against [`super::max_cells`] before it is allocated (profiles whose
/// northings are far apart would otherwise make a small file claim a huge grid).
pub fn from_bytes(path: &Path, raw: &[u8]) -> Result<Tile, DemError> {
    let bytes: Vec<u8> = raw
        .iter()
        .copied()
        .filter(|&c| c != b'\n' && c != b'\r')
        .collect();
    if bytes.len() < 2048 {
        return Err(DemError::format(
            path,
            format!(
                "{} bytes: too short for a USGS DEM (an A record and B records of 1024 bytes)",
                bytes.len()
            ),
        ));
    }
    let a = Fields {
        b: &bytes[..1024],
        path,
    };
    let name = a.text(0, 40).to_string();
    let system = a.int(156, 162, "planimetric reference system")?;
    let zone = a.int(162, 168, "zone")?;
    let ground_unit = a.int(528, 534, "ground unit")?;
    let elev_unit = a.int(534, 540, "elevation unit")?;
    let dx = a.real(816, 828, "x resolution")?;
    let dy = a.real(828, 840, "y resolution")?;
    let dz = a.real(840, 852, "z resolution")?;
    let nprof = a.int(858, 864, "number of profiles")?;
    if system != 1 {
        return Err(DemError::format(
            path,
            format!("planimetric reference system {system} is not supported (only 1 = UTM)"),
        ));
    }
    if !(1..=60).contains(&zone.abs()) {
        return Err(DemError::format(
            path,
            format!("UTM zone {zone} out of range"),
        ));
    }
    let gscale = match ground_unit {
        2 => 1.0,
        1 => 0.3048,
        u => {
            return Err(DemError::format(
                path,
                format!("ground unit code {u} is not supported for UTM (need 1 feet or 2 metres)"),
            ))
        }
    };
    let (unit_to_m, unit) = match elev_unit {
        1 => (0.3048, "ft"),
        2 => (1.0, "m"),
        u => {
            return Err(DemError::format(
                path,
                format!("elevation unit code {u} unknown (1 feet, 2 metres)"),
            ))
        }
    };
    let datum = match a.text(890, 892) {
        "" | "0" | "1" => Datum::Nad27,
        "3" | "4" => Datum::Wgs84,
        d => {
            return Err(DemError::format(
                path,
                format!("horizontal datum code {d} is not supported (1 NAD27, 3 WGS84, 4 NAD83)"),
            ))
        }
    };
    let (dx, dy) = (dx * gscale, dy * gscale);
    if !(dx > 0.0 && dy > 0.0 && dz > 0.0 && (2..=100_000).contains(&nprof)) {
        return Err(DemError::format(
            path,
            format!("bad spacing {dx} x {dy} x {dz} or {nprof} profiles"),
        ));
    }

    // B records.
    struct Profile {
        x: f64,
        y: f64,
        z: Vec<f32>,
    }
    // Each profile takes at least one 1024-byte block.
    let mut profiles = Vec::with_capacity((nprof as usize).min(bytes.len() / 1024));
    let mut off = 1024;
    for p in 0..nprof {
        if off + 144 > bytes.len() {
            return Err(DemError::format(
                path,
                format!("truncated: profile {} of {nprof} missing", p + 1),
            ));
        }
        let b = Fields {
            b: &bytes[off..],
            path,
        };
        let m = b.int(12, 18, "profile rows")?;
        let x = b.real(24, 48, "profile easting")? * gscale;
        let y = b.real(48, 72, "profile northing")? * gscale;
        let datum_z = b.real(72, 96, "local datum elevation")?;
        if !(1..=100_000).contains(&m) {
            return Err(DemError::format(
                path,
                format!("profile {}: {m} posts", p + 1),
            ));
        }
        let m = m as usize;
        // At most as many posts as the bytes left can hold (6 bytes each).
        let mut z = Vec::with_capacity(m.min((bytes.len() - off) / 6));
        // 146 posts in the first block, 170 in each following one.
        let mut block = off;
        let mut pos = 144;
        let mut in_block = 146;
        for _ in 0..m {
            if in_block == 0 {
                block += 1024;
                pos = 0;
                in_block = 170;
            }
            let start = block + pos;
            if start + 6 > bytes.len() {
                return Err(DemError::format(
                    path,
                    format!("truncated in profile {}", p + 1),
                ));
            }
            let f = Fields {
                b: &bytes[start..start + 6],
                path,
            };
            let v = f.int(0, 6, "elevation")?;
            z.push(if v <= -32000 {
                f32::NAN
            } else {
                (datum_z + dz * v as f64) as f32
            });
            pos += 6;
            in_block -= 1;
        }
        off = block + 1024;
        profiles.push(Profile { x, y, z });
    }

    let x0 = profiles[0].x;
    for (i, p) in profiles.iter().enumerate() {
        let want = x0 + i as f64 * dx;
        if (p.x - want).abs() > 1e-3 * dx {
            return Err(DemError::format(
                path,
                format!(
                    "profile {} easting {} is not on the {dx} m grid from {x0}",
                    i + 1,
                    p.x
                ),
            ));
        }
    }
    let y_min = profiles.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
    let y_max = profiles
        .iter()
        .map(|p| p.y + (p.z.len() - 1) as f64 * dy)
        .fold(f64::NEG_INFINITY, f64::max);
    let rows_f = ((y_max - y_min) / dy).round() + 1.0;
    let cols = profiles.len();
    if !(2.0..=1e9).contains(&rows_f) {
        return Err(DemError::format(
            path,
            format!("profiles span {rows_f} rows x {cols} columns: not a plausible DEM grid"),
        ));
    }
    super::check_cells(path, rows_f as u64, cols as u64)?;
    let rows = rows_f as usize;
    let mut data = vec![f32::NAN; rows * cols];
    for (c, p) in profiles.iter().enumerate() {
        let k = (p.y - y_min) / dy;
        if (k - k.round()).abs() > 1e-3 {
            return Err(DemError::format(
                path,
                format!(
                    "profile {} northing {} is not on the {dy} m grid",
                    c + 1,
                    p.y
                ),
            ));
        }
        let r_south = rows - 1 - k.round() as usize;
        for (i, &v) in p.z.iter().enumerate() {
            data[(r_south - i) * cols + c] = v;
        }
    }
    let padding = rows * cols - profiles.iter().map(|p| p.z.len()).sum::<usize>();
    let mut tile = Tile::new(
        path,
        Format::UsgsDem,
        Grid {
            rows,
            cols,
            samples: Samples::F32 { data },
        },
        Crs::utm(zone.unsigned_abs() as u8, zone > 0, datum),
        [x0, y_max],
        [dx, dy],
        unit_to_m,
        unit,
    );
    if let Some(inner) = largest_covered_rect(&tile.grid) {
        tile.inner = inner;
    }
    tile.padding = padding;
    tile.detail = format!(
        "{name:?}, UTM zone {}{}, heights in {unit}",
        zone.abs(),
        if zone > 0 { "N" } else { "S" }
    );
    Ok(tile)
}

/// The largest index rectangle `[r0, r1, c0, c1]` in which every column's valid posts span
/// the rows `r0..=r1` (per column: first to last valid post).
fn largest_covered_rect(g: &Grid) -> Option<[usize; 4]> {
    let spans: Vec<Option<(usize, usize)>> = (0..g.cols)
        .map(|c| {
            let first = (0..g.rows).find(|&r| g.post(r, c).is_some())?;
            let last = (0..g.rows).rev().find(|&r| g.post(r, c).is_some())?;
            Some((first, last))
        })
        .collect();
    let mut best: Option<([usize; 4], usize)> = None;
    for c0 in 0..g.cols {
        let (mut top, mut bot) = (0usize, usize::MAX);
        for (c1, span) in spans.iter().enumerate().skip(c0) {
            let Some((f, l)) = *span else { break };
            top = top.max(f);
            bot = bot.min(l);
            if bot <= top {
                break;
            }
            let area = (c1 - c0 + 1) * (bot - top + 1);
            if c1 > c0 && best.is_none_or(|(_, a)| area > a) {
                best = Some(([top, bot, c0, c1], area));
            }
        }
    }
    best.map(|(r, _)| r)
}
