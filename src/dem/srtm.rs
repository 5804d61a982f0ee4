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
    if b.len() < 7 {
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
    let lat: i32 = name[1..3].parse().map_err(|_| bad())?;
    let lon: i32 = name[4..7].parse().map_err(|_| bad())?;
    if lat > 89 || lon > 180 {
        return Err(bad());
    }
    Ok((ns * lat, ew * lon))
}

/// Read one `.hgt` tile.
pub fn read(path: &Path) -> Result<Tile, DemError> {
    let (lat, lon) = corner_from_name(path)?;
    let bytes = std::fs::read(path).map_err(|e| DemError::io(path, e))?;
    let n = match bytes.len() {
        2_884_802 => 1201,
        25_934_402 => 3601,
        len => {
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
    }
}
