//! ESRI ASCII grid (`.asc`, as written by `gdal_translate -of AAIGrid`) with its optional
//! `.prj`.
//!
//! # Format
//! A header of `key value` lines, keys in any case: `ncols`, `nrows`, `xllcorner` or
//! `xllcenter`, `yllcorner` or `yllcenter`, `cellsize` (or `dx` and `dy`, GDAL's form for
//! non-square cells), optional `NODATA_value`; then `nrows` rows of `ncols` numbers, the first
//! row the northern one. `*llcorner` is the outer corner of the lower-left cell (its value sits
//! at the cell's centre, half a cell in); `*llcenter` is that centre itself.
//!
//! # Coordinate system
//! From the `.prj` beside the file (same stem, `.prj` or `.PRJ`), a WKT: an `AUTHORITY["EPSG",
//! "n"]` / `ID["EPSG", n]` of the outer CRS is read as that EPSG code (as a GeoTIFF's is);
//! without one, a geographic CRS on WGS 84 and the UTM zones on WGS 84, NAD83 and ETRS89 are
//! recognised by their names; anything else is refused naming the `.prj`. Without a `.prj`,
//! coordinates that can only be degrees (within +-180/+-90, cells under 1) are taken as WGS84
//! latitude/longitude, and `dem info` says so; other grids without a `.prj` are refused.
//!
//! # Memory
//! The header's `ncols x nrows` is checked against [`super::max_cells`] before the values are
//! read; values are parsed as they are read (the text is never held whole).

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

use super::grid::{Grid, Samples};
use super::{Crs, DemError, Format, Tile};
use crate::geodesy::Datum;

/// Reads whitespace-separated tokens from a buffered reader, one at a time.
struct Tokens<R> {
    r: R,
    buf: Vec<u8>,
    line: usize,
}

impl<R: BufRead> Tokens<R> {
    /// The next token, `None` at the end of the file.
    fn next(&mut self) -> std::io::Result<Option<&str>> {
        self.buf.clear();
        loop {
            let (used, done) = {
                let chunk = self.r.fill_buf()?;
                if chunk.is_empty() {
                    break;
                }
                let mut used = 0;
                let mut done = false;
                for &b in chunk {
                    used += 1;
                    if b.is_ascii_whitespace() {
                        if b == b'\n' {
                            self.line += 1;
                        }
                        if !self.buf.is_empty() {
                            done = true;
                            break;
                        }
                    } else {
                        if self.buf.len() >= 64 {
                            return Err(std::io::Error::new(
                                std::io::ErrorKind::InvalidData,
                                format!("a token longer than 64 bytes on line {}", self.line),
                            ));
                        }
                        self.buf.push(b);
                    }
                }
                (used, done)
            };
            self.r.consume(used);
            if done {
                break;
            }
        }
        if self.buf.is_empty() {
            return Ok(None);
        }
        std::str::from_utf8(&self.buf).map(Some).map_err(|_| {
            std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!("not text (line {})", self.line),
            )
        })
    }
}

/// The `.prj` beside `path`, if there is one.
pub fn prj_of(path: &Path) -> Option<PathBuf> {
    ["prj", "PRJ", "Prj"]
        .iter()
        .map(|e| path.with_extension(e))
        .find(|p| p.is_file())
}

/// Read one ESRI ASCII grid.
pub fn read(path: &Path) -> Result<Tile, DemError> {
    let file = std::fs::File::open(path).map_err(|e| DemError::io(path, e))?;
    let mut tok = Tokens {
        r: BufReader::new(file),
        buf: Vec::new(),
        line: 1,
    };
    let io = |e: std::io::Error| DemError::format(path, format!("not an ESRI ASCII grid: {e}"));
    // Header: key/value pairs until the first token that is a number.
    let mut hdr: Vec<(String, f64)> = Vec::new();
    let first_value: Option<f64> = loop {
        let Some(k) = tok.next().map_err(io)? else {
            break None;
        };
        if let Ok(v) = k.parse::<f64>() {
            break Some(v);
        }
        let k = k.to_ascii_lowercase();
        let known = [
            "ncols",
            "nrows",
            "xllcorner",
            "xllcenter",
            "yllcorner",
            "yllcenter",
            "cellsize",
            "dx",
            "dy",
            "nodata_value",
        ];
        if !known.contains(&k.as_str()) {
            return Err(DemError::format(
                path,
                format!(
                    "not an ESRI ASCII grid: unknown header key {k:?} on line {} (expected ncols, \
                     nrows, xllcorner|xllcenter, yllcorner|yllcenter, cellsize, NODATA_value)",
                    tok.line
                ),
            ));
        }
        let line = tok.line;
        let v = tok.next().map_err(io)?.map(str::to_string);
        let v: f64 = v.as_deref().and_then(|s| s.parse().ok()).ok_or_else(|| {
            DemError::format(
                path,
                format!("ESRI ASCII grid header: {k} on line {line} has no number ({v:?})"),
            )
        })?;
        hdr.push((k, v));
    };
    let get = |k: &str| hdr.iter().find(|(n, _)| n == k).map(|&(_, v)| v);
    let need = |k: &str| {
        get(k).ok_or_else(|| DemError::format(path, format!("ESRI ASCII grid header has no {k}")))
    };
    let count = |k: &str| -> Result<usize, DemError> {
        let v = need(k)?;
        if v.fract() != 0.0 || !(2.0..=1e9).contains(&v) {
            return Err(DemError::format(
                path,
                format!("ESRI ASCII grid header: {k} {v} is not a count of at least 2"),
            ));
        }
        Ok(v as usize)
    };
    let (cols, rows) = (count("ncols")?, count("nrows")?);
    super::check_cells(path, rows as u64, cols as u64)?;
    let (dx, dy) = match (get("cellsize"), get("dx"), get("dy")) {
        (Some(c), _, _) => (c, c),
        (None, Some(x), Some(y)) => (x, y),
        _ => {
            return Err(DemError::format(
                path,
                "ESRI ASCII grid header has no cellsize (nor dx and dy)",
            ))
        }
    };
    if !(dx.is_finite() && dy.is_finite() && dx > 0.0 && dy > 0.0) {
        return Err(DemError::format(
            path,
            format!("ESRI ASCII grid header: invalid cell size {dx} x {dy}"),
        ));
    }
    let (x_centre, y_centre) = (get("xllcenter"), get("yllcenter"));
    let left = match (x_centre, get("xllcorner")) {
        (Some(x), _) => x,
        (None, Some(x)) => x + 0.5 * dx,
        _ => {
            return Err(DemError::format(
                path,
                "ESRI ASCII grid header has no xllcorner or xllcenter",
            ))
        }
    };
    let bottom = match (y_centre, get("yllcorner")) {
        (Some(y), _) => y,
        (None, Some(y)) => y + 0.5 * dy,
        _ => {
            return Err(DemError::format(
                path,
                "ESRI ASCII grid header has no yllcorner or yllcenter",
            ))
        }
    };
    let top = bottom + (rows - 1) as f64 * dy;
    if !(left.is_finite() && top.is_finite()) {
        return Err(DemError::format(
            path,
            "ESRI ASCII grid header: corner is not finite",
        ));
    }
    let nodata = get("nodata_value");

    let n = rows * cols;
    let mut data: Vec<f32> = Vec::with_capacity(n);
    let void = |v: f64| -> f32 {
        if Some(v) == nodata || !v.is_finite() {
            f32::NAN
        } else {
            v as f32
        }
    };
    if let Some(v) = first_value {
        data.push(void(v));
    }
    while data.len() < n {
        let line = tok.line;
        let Some(t) = tok.next().map_err(io)? else {
            return Err(DemError::format(
                path,
                format!(
                    "ESRI ASCII grid is truncated: {} of {n} values ({cols} x {rows})",
                    data.len()
                ),
            ));
        };
        let v: f64 = t.parse().map_err(|_| {
            DemError::format(
                path,
                format!("ESRI ASCII grid: {t:?} on line {line} is not a number"),
            )
        })?;
        data.push(void(v));
    }
    if let Some(t) = tok.next().map_err(io)?.map(str::to_string) {
        return Err(DemError::format(
            path,
            format!(
                "ESRI ASCII grid has more than ncols x nrows = {n} values ({t:?} on line {})",
                tok.line
            ),
        ));
    }

    let (crs, crs_name) = match prj_of(path) {
        Some(prj) => crs_of_prj(&prj)?,
        None => {
            let geographic_looking = left.abs() <= 180.0
                && (left + (cols - 1) as f64 * dx).abs() <= 180.0
                && top.abs() <= 90.0
                && bottom.abs() <= 90.0
                && dx < 1.0
                && dy < 1.0;
            if !geographic_looking {
                return Err(DemError::format(
                    path,
                    format!(
                        "no {} beside the grid: the coordinate system is unknown (the \
                         coordinates are not degrees, refusing to guess)",
                        path.with_extension("prj").display()
                    ),
                ));
            }
            (
                Crs::Geographic(Datum::Wgs84),
                "no .prj: coordinates taken as WGS84 latitude/longitude degrees".to_string(),
            )
        }
    };
    let mut tile = Tile::new(
        path,
        Format::AsciiGrid,
        Grid {
            rows,
            cols,
            samples: Samples::F32 { data },
        },
        crs,
        [left, top],
        [dx, dy],
        1.0,
        "m",
    );
    tile.detail = format!(
        "{}, {crs_name}",
        if x_centre.is_some() {
            "xllcenter"
        } else {
            "xllcorner"
        }
    );
    Ok(tile)
}

/// The outer CRS of a WKT: `(keyword, name, EPSG code)`.
fn wkt_outer(wkt: &str) -> Option<(String, String, Option<u16>)> {
    let s = wkt.trim_start_matches('\u{feff}').trim();
    let open = s.find(['[', '('])?;
    let keyword = s[..open].trim().to_ascii_uppercase();
    let rest = &s[open + 1..];
    let name = rest
        .trim_start()
        .strip_prefix('"')
        .and_then(|r| r.split('"').next())
        .unwrap_or("")
        .to_string();
    // The AUTHORITY/ID at depth 1 (a direct child of the outer CRS).
    let (mut depth, mut in_str) = (1usize, false);
    let bytes = rest.as_bytes();
    let mut code = None;
    let mut i = 0;
    while i < bytes.len() {
        let b = bytes[i];
        if b == b'"' {
            in_str = !in_str;
        } else if !in_str {
            match b {
                b'[' | b'(' => {
                    if depth == 1 {
                        let head = rest[..i]
                            .rsplit([',', '[', '('])
                            .next()
                            .unwrap_or("")
                            .trim()
                            .to_ascii_uppercase();
                        if head == "AUTHORITY" || head == "ID" {
                            let body: String = rest[i + 1..]
                                .chars()
                                .take_while(|&c| c != ']' && c != ')')
                                .collect();
                            let parts: Vec<&str> = body
                                .split(',')
                                .map(|p| p.trim().trim_matches('"'))
                                .collect();
                            if parts.len() >= 2 && parts[0].eq_ignore_ascii_case("EPSG") {
                                code = parts[1].parse::<u16>().ok();
                            }
                        }
                    }
                    depth += 1;
                }
                b']' | b')' => {
                    depth -= 1;
                    if depth == 0 {
                        break;
                    }
                }
                _ => {}
            }
        }
        i += 1;
    }
    Some((keyword, name, code))
}

/// The CRS a `.prj` describes, or a refusal naming the `.prj`.
pub fn crs_of_prj(prj: &Path) -> Result<(Crs, String), DemError> {
    let meta = std::fs::metadata(prj).map_err(|e| DemError::io(prj, e))?;
    if meta.len() > 64 * 1024 {
        return Err(DemError::format(
            prj,
            format!("{} bytes is too long for a .prj (a WKT)", meta.len()),
        ));
    }
    let mut text = String::new();
    std::fs::File::open(prj)
        .and_then(|mut f| f.read_to_string(&mut text))
        .map_err(|e| DemError::io(prj, e))?;
    let refuse = |why: String| {
        DemError::format(
            prj,
            format!(
                "unsupported CRS in the .prj: {why} (recognised: an EPSG AUTHORITY/ID, a WGS 84 \
                 geographic CRS, UTM on WGS 84, NAD83 or ETRS89)"
            ),
        )
    };
    let Some((keyword, name, code)) = wkt_outer(&text) else {
        return Err(refuse("not a WKT coordinate system".to_string()));
    };
    if let Some(code) = code {
        return super::geotiff::crs_of_epsg(prj, code, "the .prj's AUTHORITY");
    }
    let norm: String = name
        .to_ascii_uppercase()
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { ' ' })
        .collect();
    let words: Vec<&str> = norm.split_whitespace().collect();
    let joined = words.join(" ");
    let wgs84 =
        joined.contains("WGS 84") || joined.contains("WGS 1984") || joined.contains("WGS84");
    match keyword.as_str() {
        "GEOGCS" | "GEOGCRS" | "GEODCRS" if wgs84 => {
            super::geotiff::crs_of_epsg(prj, 4326, "the .prj")
        }
        "PROJCS" | "PROJCRS" => {
            // "WGS 84 / UTM zone 44N", "WGS_1984_UTM_Zone_44N", "NAD83 / UTM zone 13N", ...
            let utm = words.iter().position(|w| *w == "UTM");
            let zone = utm.and_then(|i| {
                words[i + 1..].iter().find_map(|w| {
                    let w = w.strip_prefix("ZONE").unwrap_or(w);
                    let (digits, hemi) =
                        w.split_at(w.find(|c: char| !c.is_ascii_digit()).unwrap_or(w.len()));
                    let z: u16 = digits.parse().ok()?;
                    let north = match hemi {
                        "N" | "" => !joined.contains("SOUTH"),
                        "S" => false,
                        _ => return None,
                    };
                    (1..=60).contains(&z).then_some((z, north))
                })
            });
            let Some((z, north)) = zone else {
                return Err(refuse(format!(
                    "{keyword} {name:?} has no EPSG AUTHORITY and is not a UTM zone"
                )));
            };
            let code = if wgs84 {
                if north {
                    32600 + z
                } else {
                    32700 + z
                }
            } else if joined.contains("NAD83")
                || joined.contains("NAD 1983")
                || joined.contains("NORTH AMERICAN 1983")
            {
                if !north {
                    return Err(refuse(format!("{name:?}: NAD83 UTM zones are northern")));
                }
                26900 + z
            } else if joined.contains("ETRS89") || joined.contains("ETRS 1989") {
                25800 + z
            } else {
                return Err(refuse(format!(
                    "{name:?}: a UTM zone on a datum other than WGS 84, NAD83 or ETRS89"
                )));
            };
            super::geotiff::crs_of_epsg(prj, code, "the .prj's UTM name")
        }
        _ => Err(refuse(format!(
            "{keyword} {name:?} without an EPSG AUTHORITY"
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wkt_outer_authority_is_the_outer_one() {
        let w = r#"PROJCS["WGS 84 / UTM zone 13N",GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563,AUTHORITY["EPSG","7030"]],AUTHORITY["EPSG","6326"]],AUTHORITY["EPSG","4326"]],PROJECTION["Transverse_Mercator"],UNIT["metre",1,AUTHORITY["EPSG","9001"]],AUTHORITY["EPSG","32613"]]"#;
        let (k, n, c) = wkt_outer(w).unwrap();
        assert_eq!(
            (k.as_str(), n.as_str(), c),
            ("PROJCS", "WGS 84 / UTM zone 13N", Some(32613))
        );
        let esri = r#"PROJCS["WGS_1984_UTM_Zone_13N",GEOGCS["GCS_WGS_1984",DATUM["D_WGS_1984",SPHEROID["WGS_1984",6378137.0,298.257223563]],PRIMEM["Greenwich",0.0],UNIT["Degree",0.0174532925199433]],PROJECTION["Transverse_Mercator"],UNIT["Meter",1.0]]"#;
        let (k, n, c) = wkt_outer(esri).unwrap();
        assert_eq!(
            (k.as_str(), n.as_str(), c),
            ("PROJCS", "WGS_1984_UTM_Zone_13N", None)
        );
    }
}
