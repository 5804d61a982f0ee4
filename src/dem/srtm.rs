//! SRTM `.hgt` reader.
//!
//! # Georeferencing
//! A `.hgt` file is a square grid of big-endian `i16` posts, 1201 x 1201 (SRTM3, 3 arc-seconds)
//! or 3601 x 3601 (SRTM1, 1 arc-second), covering one degree. The file name (`N44W072.hgt`,
//! also `n44w072.hgt` or `N44W072.SRTMGL1.hgt`) gives the south-west corner; posts lie on
//! whole-degree lines, row 0 at the northern edge: post `(r, c)` of `N44W072` is at latitude
//! `45 - r/1200`, longitude `-72 + c/1200`. Adjacent tiles share their edge posts. `-32768` is
//! a void. Heights are metres above the EGM96 geoid.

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
