//! SRTM `.hgt` reader.
//!
//! # Georeferencing
//! A `.hgt` file is a square grid of big-endian `i16` posts, 1201 x 1201 (SRTM3, 3 arc-seconds)
//! or 3601 x 3601 (SRTM1, 1 arc-second), covering one degree. The file name (`N44W072.hgt`,
//! also `n44w072.hgt` or `N44W072.SRTMGL1.hgt`) gives the south-west corner; posts lie on
//! whole-degree lines, row 0 at the northern edge: post `(r, c)` of `N44W072` is at latitude
//! `45 - r/1200`, longitude `-72 + c/1200`. Adjacent tiles share their edge posts. `-32768` is
//! a void. Heights are metres above the EGM96 geoid. The zipped tiles of the download sites
//! (`N44W072.hgt.zip`, `N44W072.SRTMGL1.hgt.zip`) are read in place ([`read_zip`]).

use std::path::Path;

use super::grid::{Grid, Samples};
use super::{Crs, DemError, Format, Tile};
use crate::geodesy::Datum;

/// Parse the south-west corner `(lat, lon)` from a file name such as `N44W072.hgt`.
pub fn corner_from_name(path: &Path) -> Result<(i32, i32), DemError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_uppercase())
        .unwrap_or_default();
    let bad = || {
        DemError::format(
            path,
            "SRTM file name must start with the south-west corner, like N44W072.hgt",
        )
    };
    let b = name.as_bytes();
    if b.len() < 7 || !b[1..3].iter().chain(&b[4..7]).all(u8::is_ascii_digit) {
        return Err(bad());
    }
    let ns = match b[0] {
        b'N' => 1,
        b'S' => -1,
        _ => return Err(bad()),
    };
    let ew = match b[3] {
        b'E' => 1,
        b'W' => -1,
        _ => return Err(bad()),
    };
    let lat: i32 = name.get(1..3).ok_or_else(bad)?.parse().map_err(|_| bad())?;
    let lon: i32 = name.get(4..7).ok_or_else(bad)?.parse().map_err(|_| bad())?;
    // The tile covers lat..lat+1, lon..lon+1: N00..N89, S01..S90, E000..E179, W001..W180.
    let (lat, lon) = (ns * lat, ew * lon);
    if !(-90..=89).contains(&lat) || !(-180..=179).contains(&lon) {
        return Err(DemError::format(
            path,
            format!(
                "SRTM file name gives an impossible tile: latitude {lat}..{} and longitude {lon}..{} \
                 (a tile's south-west corner is N00..N89 or S01..S90, E000..E179 or W001..W180)",
                lat + 1,
                lon + 1
            ),
        ));
    }
    Ok((lat, lon))
}

/// Read one `.hgt` tile.
pub fn read(path: &Path) -> Result<Tile, DemError> {
    corner_from_name(path)?;
    // The size is checked before reading, so a huge file with an .hgt name is not loaded.
    let len = std::fs::metadata(path)
        .map_err(|e| DemError::io(path, e))?
        .len();
    if len != 2_884_802 && len != 25_934_402 {
        return from_bytes(path, &[], len);
    }
    let bytes = std::fs::read(path).map_err(|e| DemError::io(path, e))?;
    let len = bytes.len() as u64;
    from_bytes(path, &bytes, len)
}

/// Read a `.hgt` tile from its bytes (`path` gives the corner and names it in errors; `len`
/// is the file's size, `bytes.len()` when the bytes are all there).
pub fn from_bytes(path: &Path, bytes: &[u8], len: u64) -> Result<Tile, DemError> {
    let (lat, lon) = corner_from_name(path)?;
    let n = match (len, bytes.len() as u64 == len) {
        (2_884_802, true) => 1201,
        (25_934_402, true) => 3601,
        _ => {
            return Err(DemError::format(
                path,
                format!(
                    "size {len} bytes is neither SRTM3 (1201x1201 posts, 2884802 bytes) nor SRTM1 (3601x3601, 25934402 bytes): truncated or not an SRTM tile"
                ),
            ))
        }
    };
    let data: Vec<i16> = bytes
        .chunks_exact(2)
        .map(|c| i16::from_be_bytes([c[0], c[1]]))
        .collect();
    let step = 1.0 / (n - 1) as f64;
    Ok(Tile::new(
        path,
        if n == 1201 {
            Format::Srtm3
        } else {
            Format::Srtm1
        },
        Grid {
            rows: n,
            cols: n,
            samples: Samples::I16 {
                data,
                void: Some(-32768),
            },
        },
        Crs::Geographic(Datum::Wgs84),
        [f64::from(lon), f64::from(lat) + 1.0],
        [step, step],
        1.0,
        "m",
    ))
}

/// Read a zipped tile (`N44W072.hgt.zip`, `N44W072.SRTMGL1.hgt.zip`) without unpacking it on
/// disk: the archive's one `.hgt` member (or one `.tif`/`.tiff`) is inflated into memory.
///
/// Memory: the member's size from the archive's directory is checked before anything is
/// allocated (an `.hgt` must be 2884802 or 25934402 bytes; a GeoTIFF at most 8 bytes per post
/// of [`super::max_cells`] plus 1 MiB), and inflating stops one byte past that size, so an
/// archive that lies about its sizes (a zip bomb) is an error, not an out-of-memory abort.
/// The tile is named `archive.zip/member` in messages and `dem info`.
pub fn read_zip(path: &Path) -> Result<Tile, DemError> {
    use std::io::Read;
    let file = std::fs::File::open(path).map_err(|e| DemError::io(path, e))?;
    let mut zip = zip::ZipArchive::new(std::io::BufReader::new(file))
        .map_err(|e| DemError::format(path, format!("not a readable zip archive: {e}")))?;
    let members: Vec<(usize, String)> = (0..zip.len())
        .filter_map(|i| {
            let name = zip.name_for_index(i)?.to_string();
            let lower = name.to_ascii_lowercase();
            (!name.ends_with('/') && [".hgt", ".tif", ".tiff"].iter().any(|e| lower.ends_with(e)))
                .then_some((i, name))
        })
        .collect();
    let (index, name) = match members.as_slice() {
        [one] => one.clone(),
        [] => {
            return Err(DemError::format(
                path,
                format!(
                    "zip archive holds no .hgt or .tif tile ({} member(s))",
                    zip.len()
                ),
            ))
        }
        many => {
            return Err(DemError::format(
                path,
                format!(
                    "zip archive holds {} tiles ({}): one tile per archive is read",
                    many.len(),
                    many.iter()
                        .map(|(_, n)| n.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ))
        }
    };
    let base = name.rsplit('/').next().unwrap_or(&name).to_string();
    let inner = path.join(&base);
    let hgt = base.to_ascii_lowercase().ends_with(".hgt");
    if hgt {
        corner_from_name(&inner)?;
    }
    let mut member = zip
        .by_index(index)
        .map_err(|e| DemError::format(&inner, format!("cannot read from the zip archive: {e}")))?;
    let size = member.size();
    let limit = if hgt {
        if size != 2_884_802 && size != 25_934_402 {
            return from_bytes(&inner, &[], size);
        }
        size
    } else {
        super::max_cells().saturating_mul(8).saturating_add(1 << 20)
    };
    if size > limit {
        return Err(DemError::format(
            &inner,
            format!(
                "{size} bytes unpacked is more than {limit} bytes (the limit of {} posts per tile: \
                 raise it with {}=N or --max-dem-cells N)",
                super::max_cells(),
                super::MAX_CELLS_ENV
            ),
        ));
    }
    let mut bytes = Vec::with_capacity(usize::try_from(size).unwrap_or(0));
    (&mut member)
        .take(size.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(|e| {
            DemError::format(&inner, format!("cannot inflate from the zip archive: {e}"))
        })?;
    if bytes.len() as u64 != size {
        return Err(DemError::format(
            &inner,
            format!(
                "the zip archive says {size} bytes but the member inflates to {}{} bytes \
                 (a corrupt or hostile archive)",
                if bytes.len() as u64 > size {
                    "more than "
                } else {
                    ""
                },
                bytes.len().min(usize::try_from(size).unwrap_or(usize::MAX))
            ),
        ));
    }
    drop(member);
    let mut tile = if hgt {
        from_bytes(&inner, &bytes, size)?
    } else {
        super::geotiff::from_reader(&inner, std::io::Cursor::new(bytes))?
    };
    tile.detail = if tile.detail.is_empty() {
        "read from the zip archive".to_string()
    } else {
        format!("{}, read from the zip archive", tile.detail)
    };
    Ok(tile)
}

/// Write a `.hgt` tile (used by tests to build adjacent tiles from real posts).
pub fn write(path: &Path, posts: &[i16]) -> std::io::Result<()> {
    let mut out = Vec::with_capacity(posts.len() * 2);
    for p in posts {
        out.extend_from_slice(&p.to_be_bytes());
    }
    std::fs::write(path, out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corners_from_names() {
        assert_eq!(
            corner_from_name(Path::new("a/N44W072.hgt")).unwrap(),
            (44, -72)
        );
        assert_eq!(
            corner_from_name(Path::new("s16e166.hgt")).unwrap(),
            (-16, 166)
        );
        assert_eq!(
            corner_from_name(Path::new("N22W160.SRTMGL1.hgt")).unwrap(),
            (22, -160)
        );
        assert!(corner_from_name(Path::new("tile.hgt")).is_err());
        assert!(corner_from_name(Path::new("X44W072.hgt")).is_err());
        assert!(corner_from_name(Path::new("Né4W072.hgt")).is_err());
        assert!(corner_from_name(Path::new("N4éW072.hgt")).is_err());
        assert!(corner_from_name(Path::new("N+4W072.hgt")).is_err());
        // Impossible tiles: past the antimeridian or the pole.
        for bad in [
            "N44E180.hgt",
            "N90E000.hgt",
            "S91W001.hgt",
            "N00W181.hgt",
            "N99E000.hgt",
        ] {
            let e = corner_from_name(Path::new(bad)).unwrap_err().to_string();
            assert!(e.contains(bad), "{e}");
        }
        assert_eq!(
            corner_from_name(Path::new("S90W180.hgt")).unwrap(),
            (-90, -180)
        );
        assert_eq!(
            corner_from_name(Path::new("N89E179.hgt")).unwrap(),
            (89, 179)
        );
    }
}
