//! Integration tests: DEM readers against GDAL's samples, seams, voids, LocalDem, bad input
//! through the binary, checkpoints.

use std::path::{Path, PathBuf};

use terraplan::checkpoints::{self, Checkpoint, CheckpointError, RandomOptions};
use terraplan::dem::{GridTerrain, HeightUnit, LocalDem, TileSet};
use terraplan::geodesy::LocalFrame;
use terraplan::terrain::Terrain;
use tiff::encoder::{colortype, compression, TiffEncoder};
use tiff::tags::Tag;

use crate::support;

struct Sample {
    file: String,
    kind: String,
    x: f64,
    y: f64,
    row: usize,
    col: usize,
    value: f64,
}

fn samples(dir: &Path) -> Vec<Sample> {
    let text = std::fs::read_to_string(dir.join("SAMPLES.csv")).unwrap();
    text.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            Sample {
                file: f[0].to_string(),
                kind: f[1].to_string(),
                x: f[2].parse().unwrap(),
                y: f[3].parse().unwrap(),
                row: f[4].parse().unwrap(),
                col: f[5].parse().unwrap(),
                value: f[6].parse().unwrap(),
            }
        })
        .collect()
}

/// Same value as GDAL printed: integers exactly, float32 to the bit.
fn same(got: f64, want: f64) -> bool {
    (got as f32).to_bits() == (want as f32).to_bits()
}

#[test]
fn every_gdal_sample_is_read_exactly_by_every_reader() {
    let Some(dir) = support::shared_or_skip("every_gdal_sample", "dem/SAMPLES.csv") else {
        return;
    };
    let dir = dir.parent().unwrap().to_path_buf();
    let all = samples(&dir);
    assert_eq!(all.len(), 200);
    let mut checked = std::collections::BTreeMap::<String, usize>::new();
    for s in &all {
        let path = dir.join(&s.file);
        let set = TileSet::open_path(&path).unwrap();
        let tile = &set.tiles()[0];
        let void = (s.value + 32768.0).abs() < 1e-9;
        if s.kind == "native" {
            // USGS DEM: easting/northing in UTM metres, value in feet; GDAL's -32767 = void.
            let g = GridTerrain::open(&path, HeightUnit::Native).unwrap();
            let got = g.post_at(s.x, s.y);
            let h = g.height(s.x, s.y);
            assert_eq!(got, h, "{} at {},{}", s.file, s.x, s.y);
            if (s.value + 32767.0).abs() < 1e-9 {
                assert_eq!(got, None, "{} native void at {},{}", s.file, s.x, s.y);
                *checked.entry(s.file.clone()).or_default() += 1;
                continue;
            }
            assert!(
                got.is_some_and(|v| same(v, s.value)),
                "{} native {},{}: {got:?} vs {}",
                s.file,
                s.x,
                s.y,
                s.value
            );
            let m = GridTerrain::open(&path, HeightUnit::Metres).unwrap();
            let hm = m.height(s.x, s.y).unwrap();
            assert!((hm - s.value * 0.3048).abs() < 1e-9);
        } else {
            let got = set.elevation(s.y, s.x);
            if void {
                assert_eq!(got, None, "{} void at {},{}", s.file, s.y, s.x);
                assert_eq!(tile.post(s.row, s.col), None);
            } else {
                assert!(
                    got.is_some_and(|v| same(v, s.value)),
                    "{} at lat {} lon {}: {got:?} vs {}",
                    s.file,
                    s.y,
                    s.x,
                    s.value
                );
                assert!(tile.post(s.row, s.col).is_some_and(|v| same(v, s.value)));
            }
            // The post's index from lat/lon is GDAL's row/col.
            let [c, r] = tile.index_of_geo(s.y, s.x);
            assert!((c - s.col as f64).abs() < 1e-4 && (r - s.row as f64).abs() < 1e-4);
        }
        *checked.entry(s.file.clone()).or_default() += 1;
    }
    assert_eq!(checked.len(), 5, "{checked:?}");
}

#[test]
fn dem_sample_json_follows_at_order_with_null_for_voids() {
    let Some(dir) = support::shared_or_skip("dem_sample_json", "dem/SAMPLES.csv") else {
        return;
    };
    let dir = dir.parent().unwrap().to_path_buf();
    let rows: Vec<Sample> = samples(&dir)
        .into_iter()
        .filter(|s| s.file == "N22W160.hgt")
        .collect();
    let mut args = vec![
        "dem".to_string(),
        "sample".into(),
        dir.join("N22W160.hgt").display().to_string(),
        "--json".into(),
    ];
    for s in &rows {
        args.push("--at".into());
        args.push(format!("{},{}", s.y, s.x));
    }
    args.push("--at".into());
    args.push("10,10".into()); // outside
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = support::run(&a);
    assert!(out.status.success(), "{}", support::stderr(&out));
    let v: serde_json::Value = serde_json::from_str(&support::stdout(&out)).unwrap();
    let arr = v.as_array().unwrap();
    assert_eq!(arr.len(), rows.len() + 1);
    for (s, o) in rows.iter().zip(arr) {
        assert!((o["lat"].as_f64().unwrap() - s.y).abs() < 1e-12);
        assert!((o["lon"].as_f64().unwrap() - s.x).abs() < 1e-12);
        if (s.value + 32768.0).abs() < 1e-9 {
            assert!(o["elevation"].is_null());
        } else {
            assert!((o["elevation"].as_f64().unwrap() - s.value).abs() < 1e-9);
        }
    }
    assert!(arr.last().unwrap()["elevation"].is_null());
}

#[test]
fn usgs_dem_lat_lon_agrees_with_gdal_wgs84_warp() {
    let (Some(dem), Some(tif)) = (
        support::shared_or_skip("usgs_vs_warp", "dem/sanfranciscos.dem"),
        support::shared_or_skip("usgs_vs_warp", "dem/sanfranciscos_south_wgs84_m.tif"),
    ) else {
        return;
    };
    let a = TileSet::open_path(&dem).unwrap();
    let b = TileSet::open_path(&tif).unwrap();
    let mut diffs = Vec::new();
    for i in 0..60 {
        for j in 0..60 {
            let lat = 37.635 + 0.1 * i as f64 / 60.0;
            let lon = -122.49 + 0.1 * j as f64 / 60.0;
            if let (Some(x), Some(y)) = (a.elevation(lat, lon), b.elevation(lat, lon)) {
                diffs.push((x - y).abs());
            }
        }
    }
    diffs.sort_by(f64::total_cmp);
    let median = diffs[diffs.len() / 2];
    let p90 = diffs[diffs.len() * 9 / 10];
    eprintln!(
        "usgs vs warp: n={} median {median:.3} m p90 {p90:.3} m",
        diffs.len()
    );
    assert!(diffs.len() > 3000);
    // A datum or projection error of tens of metres would show as several metres here.
    assert!(median < 0.6 && p90 < 2.5, "median {median} p90 {p90}");
    // Ignoring the NAD27 -> WGS84 shift (~100 m here) is clearly worse: the shift is applied
    // and in the right direction.
    let mut t = a.tiles()[0].clone();
    t.crs = terraplan::dem::Crs::utm(10, true, terraplan::geodesy::Datum::Wgs84);
    let wrong = TileSet::from_tiles(vec![t]);
    let mut d2 = Vec::new();
    for i in 0..60 {
        for j in 0..60 {
            let lat = 37.635 + 0.1 * i as f64 / 60.0;
            let lon = -122.49 + 0.1 * j as f64 / 60.0;
            if let (Some(x), Some(y)) = (wrong.elevation(lat, lon), b.elevation(lat, lon)) {
                d2.push((x - y).abs());
            }
        }
    }
    d2.sort_by(f64::total_cmp);
    let median2 = d2[d2.len() / 2];
    eprintln!("usgs without datum shift: median {median2:.3} m");
    assert!(median2 > 3.0 * median, "{median2} vs {median}");
    // Horizontal position: the best-fitting offset of the USGS surface against GDAL's warp is
    // within a few metres of zero (the 3-parameter NAD27 shift is good to about 5 m).
    let f = LocalFrame::new(37.69, -122.44);
    let mut best = (f64::INFINITY, 0.0, 0.0);
    for de in (-4..=4).map(|k| k as f64 * 2.5) {
        for dn in (-4..=4).map(|k| k as f64 * 2.5) {
            let (mut s, mut n) = (0.0, 0);
            for i in 0..25 {
                for j in 0..25 {
                    let (x, y) = (-4000.0 + 320.0 * i as f64, -4500.0 + 360.0 * j as f64);
                    let (la, lo) = f.to_geo([x, y]);
                    let (la2, lo2) = f.to_geo([x + de, y + dn]);
                    if let (Some(p), Some(q)) = (a.elevation(la2, lo2), b.elevation(la, lo)) {
                        s += (p - q).powi(2);
                        n += 1;
                    }
                }
            }
            let rms = (s / n as f64).sqrt();
            if rms < best.0 {
                best = (rms, de, dn);
            }
        }
    }
    eprintln!(
        "usgs vs warp best offset: dE {} dN {} m (rms {:.3} m)",
        best.1, best.2, best.0
    );
    assert!(best.1.abs() <= 5.0 && best.2.abs() <= 5.0, "{best:?}");
}

/// Posts of a real tile as i16.
fn hgt_posts(path: &Path) -> Vec<i16> {
    std::fs::read(path)
        .unwrap()
        .chunks_exact(2)
        .map(|c| i16::from_be_bytes([c[0], c[1]]))
        .collect()
}

#[test]
fn adjacent_srtm_tiles_are_seamless() {
    let Some(src) = support::shared_or_skip("srtm_seam", "dem/N44W072.hgt") else {
        return;
    };
    let posts = hgt_posts(&src);
    let n = 1201;
    // East neighbour N44W071 made of the real posts mirrored east-west, so its western edge
    // column equals N44W072's eastern edge column (SRTM tiles share edge posts).
    let mirrored: Vec<i16> = (0..n * n)
        .map(|i| posts[(i / n) * n + (n - 1 - i % n)])
        .collect();
    let dir = support::tempdir();
    std::fs::copy(&src, dir.path().join("N44W072.hgt")).unwrap();
    terraplan::dem::srtm::write(&dir.path().join("N44W071.hgt"), &mirrored).unwrap();
    let set = TileSet::open_path(dir.path()).unwrap();
    assert_eq!(set.tiles().len(), 2);
    // The same two tiles given as files.
    let files = [
        dir.path().join("N44W071.hgt"),
        dir.path().join("N44W072.hgt"),
    ];
    let set2 = TileSet::open(&files).unwrap();
    assert_eq!(set2.tiles().len(), 2);
    assert_eq!(set2.void_count(), 0);
    let f: Vec<String> = files.iter().map(|p| p.display().to_string()).collect();
    let out = support::run(&["dem", "info", &f[0], &f[1], "--json"]);
    assert!(out.status.success(), "{}", support::stderr(&out));
    let v: serde_json::Value = serde_json::from_str(&support::stdout(&out)).unwrap();
    assert_eq!(v["tiles"].as_array().unwrap().len(), 2);
    assert!((v["extent"]["west"].as_f64().unwrap() + 72.0).abs() < 1e-12);
    assert!((v["extent"]["east"].as_f64().unwrap() + 70.0).abs() < 1e-12);
    let out = support::run(&[
        "dem",
        "sample",
        &dir.path().display().to_string(),
        "--at",
        "44.5,-71.0",
        "--at",
        "44.5,-70.5",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&support::stdout(&out)).unwrap();
    assert!(v[0]["elevation"].is_number() && v[1]["elevation"].is_number());
    let e = set.extent();
    assert!((e.west + 72.0).abs() < 1e-12 && (e.east + 70.0).abs() < 1e-12);
    let west = TileSet::open_path(&src).unwrap();
    // Across the seam, the surface is continuous and equals each tile's own.
    for k in 0..200 {
        let lat = 44.0 + k as f64 / 200.0;
        for d in [-1e-3, -1e-6, 0.0, 1e-6, 1e-3] {
            let lon = -71.0 + d;
            let v = set.elevation(lat, lon).unwrap();
            // Mirror symmetry: east of the seam mirrors west of it.
            let m = set.elevation(lat, -71.0 - d).unwrap();
            assert!((v - m).abs() < 1e-6, "{lat} {d}: {v} vs {m}");
            if d <= 0.0 {
                assert!((v - west.elevation(lat, lon).unwrap()).abs() < 1e-9);
            }
        }
    }
    // max_along across the seam covers both sides.
    let a = (44.5, -71.01);
    let b = (44.5, -70.99);
    let m = set.max_along(a, b).unwrap();
    let mw = west.max_along(a, (44.5, -71.0)).unwrap();
    assert!((m - mw).abs() < 1e-9, "{m} vs {mw}");
    // The planner's view across the seam: a LocalDem on both tiles (lat/lon mapping space).
    let dem = LocalDem::new(set.clone(), LocalFrame::new(44.5, -71.0));
    let bd = dem.bounds();
    assert!(bd.x_min < -70_000.0 && bd.x_max > 70_000.0, "{bd:?}");
    for k in 0..100 {
        let y = -40_000.0 + 800.0 * k as f64;
        let a = [-3000.0, y];
        let c = [2500.0, y + 700.0];
        let m = dem.max_height_on_segment(a, c).unwrap();
        for i in 0..=2000 {
            let t = i as f64 / 2000.0;
            let (x, yy) = (a[0] + t * (c[0] - a[0]), a[1] + t * (c[1] - a[1]));
            let h = dem.height(x, yy).unwrap();
            assert!(h <= m + 1e-9);
            if i % 100 == 0 {
                assert!((h - dem.height_exact(x, yy).unwrap()).abs() < 0.05);
            }
        }
    }
    // Outside both tiles.
    assert_eq!(set.elevation(44.5, -69.9), None);
    assert_eq!(set.max_along((44.5, -70.5), (44.5, -69.9)), None);
}

/// Write a one-band GeoTIFF with geo tags.
#[allow(clippy::too_many_arguments)]
fn write_geotiff_i16(
    path: &Path,
    w: u32,
    h: u32,
    data: &[i16],
    tie: [f64; 6],
    scale: [f64; 3],
    keys: Option<&[u16]>,
    nodata: Option<&str>,
) {
    let f = std::fs::File::create(path).unwrap();
    let mut enc = TiffEncoder::new(f).unwrap();
    let mut img = enc
        .new_image_with_compression::<colortype::GrayI16, _>(w, h, compression::Lzw)
        .unwrap();
    {
        let d = img.encoder();
        d.write_tag(Tag::ModelPixelScaleTag, &scale[..]).unwrap();
        d.write_tag(Tag::ModelTiepointTag, &tie[..]).unwrap();
        if let Some(k) = keys {
            d.write_tag(Tag::GeoKeyDirectoryTag, k).unwrap();
        }
        if let Some(n) = nodata {
            d.write_tag(Tag::GdalNodata, n).unwrap();
        }
    }
    img.write_data(data).unwrap();
}

fn keys(raster_type: u16, geog: u16) -> Vec<u16> {
    vec![
        1,
        1,
        0,
        3,
        1024,
        0,
        1,
        2,
        1025,
        0,
        1,
        raster_type,
        2048,
        0,
        1,
        geog,
    ]
}

fn sub_grid(posts: &[i16], n: usize, c0: usize, c1: usize) -> Vec<i16> {
    let mut out = Vec::new();
    for r in 0..n {
        out.extend_from_slice(&posts[r * n + c0..r * n + c1]);
    }
    out
}

/// Tiled GeoTIFFs (the layout of Cloud-Optimised GeoTIFFs such as Copernicus GLO-30) written by
/// an independent writer, Python's `tifffile`: deflate, with and without the horizontal
/// predictor, tile sizes that leave partial tiles at the right and bottom edges, and a void.
/// Every post and 1,600 bilinear samples must equal the strip-organised original's.
#[test]
fn tiled_geotiffs_from_tifffile_read_like_the_strip_originals() {
    let test = "tiled_geotiffs_from_tifffile_read_like_the_strip_originals";
    let Some(py) = support::python_or_skip(test) else {
        return;
    };
    let mut sources = vec![(support::bundled_tile(), "int16", [128usize, 128], true)];
    if let Some(sf) = support::shared_or_skip(test, "dem/sanfranciscos_south_wgs84_m.tif") {
        sources.push((sf, "float32", [64, 80], false));
    }
    let dir = support::tempdir();
    for (k, (src, dtype, tile, predictor)) in sources.into_iter().enumerate() {
        let orig = TileSet::open_path(&src).unwrap();
        let t = &orig.tiles()[0];
        let (rows, cols) = (t.grid.rows, t.grid.cols);
        assert!(
            rows % tile[0] != 0 && cols % tile[1] != 0,
            "partial edge tiles"
        );
        // The posts, one of them made a void.
        let void = (rows / 2, cols / 3);
        let mut raw = Vec::new();
        for r in 0..rows {
            for c in 0..cols {
                // The SF tile has voids of its own (the corners its warp left empty).
                let v = t.post(r, c).filter(|_| (r, c) != void);
                if dtype == "int16" {
                    let v = v.map_or(-32768, |v| v as i16);
                    raw.extend_from_slice(&v.to_le_bytes());
                } else {
                    let v = v.map_or(f32::NAN, |v| v as f32);
                    raw.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
        let raw_path = dir.path().join(format!("posts-{k}.bin"));
        std::fs::write(&raw_path, &raw).unwrap();
        let out = dir.path().join(format!("tiled-{k}.tif"));
        let (dx, dy) = (t.step[0], t.step[1]);
        let spec = serde_json::json!({
            "raw": raw_path, "dtype": format!("<{}", if dtype == "int16" { "i2" } else { "f4" }),
            "rows": rows, "cols": cols, "tile": tile, "predictor": predictor,
            "scale": [dx, dy, 0.0],
            "tie": [0.0, 0.0, 0.0, t.origin[0] - 0.5 * dx, t.origin[1] + 0.5 * dy, 0.0],
            "keys": keys(1, 4326),
            "nodata": if dtype == "int16" { Some("-32768") } else { None },
            "out": out,
        });
        let spec_path = dir.path().join(format!("spec-{k}.json"));
        std::fs::write(&spec_path, spec.to_string()).unwrap();
        let o = std::process::Command::new(&py)
            .arg(support::root().join("tests/peers/tifffile_tiled.py"))
            .arg(&spec_path)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "tifffile: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        eprintln!("{}: {}", out.display(), support::stdout(&o).trim());
        let tiled = TileSet::open_path(&out).unwrap_or_else(|e| panic!("{}: {e}", out.display()));
        let u = &tiled.tiles()[0];
        assert_eq!((u.grid.rows, u.grid.cols), (rows, cols));
        assert!(t.post(void.0, void.1).is_some());
        assert_eq!(tiled.void_count(), orig.void_count() + 1);
        for r in 0..rows {
            for c in 0..cols {
                let want = if (r, c) == void { None } else { t.post(r, c) };
                assert_eq!(u.post(r, c), want, "{}: post ({r}, {c})", out.display());
            }
        }
        let e = orig.extent();
        let mut voided = 0;
        for i in 0..40 {
            for j in 0..40 {
                let lat = e.south + (e.north - e.south) * (i as f64 + 0.37) / 40.0;
                let lon = e.west + (e.east - e.west) * (j as f64 + 0.61) / 40.0;
                match (orig.elevation(lat, lon), tiled.elevation(lat, lon)) {
                    (Some(a), Some(b)) => assert!((a - b).abs() < 1e-9, "{lat},{lon}: {a} vs {b}"),
                    // Samples in the four cells around the void become voids, nothing else.
                    (Some(_), None) => voided += 1,
                    (None, None) => {}
                    (a, b) => panic!("{lat},{lon}: {a:?} vs {b:?}"),
                }
            }
        }
        assert!(voided <= 4, "{voided} samples lost to one void post");
    }
}

#[test]
fn split_geotiff_tiles_are_seamless_with_and_without_shared_posts() {
    let Some(src) = support::shared_or_skip("geotiff_seam", "dem/N44W072.hgt") else {
        return;
    };
    let posts = hgt_posts(&src);
    let n = 1201usize;
    let d = 1.0 / 1200.0;
    let whole = TileSet::open_path(&src).unwrap();
    // (a) PixelIsPoint halves sharing column 600; (b) PixelIsArea halves 0..600 and 600..1201
    // with no shared posts: the cell between columns 599 and 600 spans the two files.
    for shared in [true, false] {
        let dir = support::tempdir();
        let (w_end, e_start) = if shared { (601, 600) } else { (600, 600) };
        let (rt, off) = if shared { (2, 0.0) } else { (1, 0.5) };
        for (name, c0, c1) in [("w.tif", 0, w_end), ("e.tif", e_start, n)] {
            let data = sub_grid(&posts, n, c0, c1);
            let tie = [
                0.0,
                0.0,
                0.0,
                -72.0 + (c0 as f64 - off) * d,
                45.0 + off * d,
                0.0,
            ];
            write_geotiff_i16(
                &dir.path().join(name),
                (c1 - c0) as u32,
                n as u32,
                &data,
                tie,
                [d, d, 0.0],
                Some(&keys(rt, 4326)),
                None,
            );
        }
        let set = TileSet::open_path(dir.path()).unwrap();
        assert_eq!(set.tiles().len(), 2);
        for k in 0..400 {
            let lat = 44.0005 + 0.999 * k as f64 / 400.0;
            let lon = -72.0 + 599.0 * d + (k % 23) as f64 * d / 11.0;
            let a = set.elevation(lat, lon).unwrap();
            let b = whole.elevation(lat, lon).unwrap();
            assert!(
                (a - b).abs() < 1e-6,
                "shared={shared} {lat},{lon}: {a} vs {b}"
            );
        }
        for k in 0..50 {
            let lat = 44.1 + k as f64 * 0.015;
            let a = (lat, -72.0 + 595.3 * d);
            let b = (lat + 0.003, -72.0 + 604.1 * d);
            let m1 = set.max_along(a, b).unwrap();
            let m2 = whole.max_along(a, b).unwrap();
            assert!((m1 - m2).abs() < 1e-9, "shared={shared}: {m1} vs {m2}");
        }
    }
}

/// Re-encode the bundled uint16 tile and the float32 SF tile in other layouts.
#[test]
fn geotiff_encodings_and_pixel_types_decode_identically() {
    let src = support::bundled_tile();
    let orig = TileSet::open_path(&src).unwrap();
    let t = &orig.tiles()[0];
    let (w, h) = (t.grid.cols as u32, t.grid.rows as u32);
    let mut u16s = Vec::new();
    for r in 0..t.grid.rows {
        for c in 0..t.grid.cols {
            u16s.push(t.post(r, c).unwrap() as u16);
        }
    }
    let dx = t.step[0];
    let dy = t.step[1];
    let tie = [
        0.0,
        0.0,
        0.0,
        t.origin[0] - 0.5 * dx,
        t.origin[1] + 0.5 * dy,
        0.0,
    ];
    let k = keys(1, 4326);
    let dir = support::tempdir();
    let tag_all = |d: &mut tiff::encoder::DirectoryEncoder<'_, std::fs::File, _>| {
        d.write_tag(Tag::ModelPixelScaleTag, &[dx, dy, 0.0][..])
            .unwrap();
        d.write_tag(Tag::ModelTiepointTag, &tie[..]).unwrap();
        d.write_tag(Tag::GeoKeyDirectoryTag, &k[..]).unwrap();
    };
    // uint16 deflate
    let p1 = dir.path().join("u16-deflate.tif");
    {
        let mut enc = TiffEncoder::new(std::fs::File::create(&p1).unwrap()).unwrap();
        let mut img = enc
            .new_image_with_compression::<colortype::Gray16, _>(
                w,
                h,
                compression::Deflate::default(),
            )
            .unwrap();
        tag_all(img.encoder());
        img.write_data(&u16s).unwrap();
    }
    // uint16 LZW with horizontal predictor (data differenced by hand)
    let p2 = dir.path().join("u16-lzw-pred2.tif");
    {
        let mut diff = u16s.clone();
        for r in 0..h as usize {
            for c in (1..w as usize).rev() {
                let i = r * w as usize + c;
                diff[i] = u16s[i].wrapping_sub(u16s[i - 1]);
            }
        }
        let mut enc = TiffEncoder::new(std::fs::File::create(&p2).unwrap()).unwrap();
        let mut img = enc
            .new_image_with_compression::<colortype::Gray16, _>(w, h, compression::Lzw)
            .unwrap();
        tag_all(img.encoder());
        img.encoder().write_tag(Tag::Predictor, 2u16).unwrap();
        img.write_data(&diff).unwrap();
    }
    // float32 uncompressed, PixelIsPoint (tie point at the first post), nodata in one corner
    let p3 = dir.path().join("f32-point.tif");
    {
        let mut f: Vec<f32> = u16s.iter().map(|&v| f32::from(v)).collect();
        f[0] = -9999.0;
        let kp = keys(2, 4326);
        let tie_p = [0.0, 0.0, 0.0, t.origin[0], t.origin[1], 0.0];
        let mut enc = TiffEncoder::new(std::fs::File::create(&p3).unwrap()).unwrap();
        let mut img = enc.new_image::<colortype::Gray32Float>(w, h).unwrap();
        let d = img.encoder();
        d.write_tag(Tag::ModelPixelScaleTag, &[dx, dy, 0.0][..])
            .unwrap();
        d.write_tag(Tag::ModelTiepointTag, &tie_p[..]).unwrap();
        d.write_tag(Tag::GeoKeyDirectoryTag, &kp[..]).unwrap();
        d.write_tag(Tag::GdalNodata, "-9999").unwrap();
        img.write_data(&f).unwrap();
    }
    // int16 LZW
    let p4 = dir.path().join("i16-lzw.tif");
    let i16s: Vec<i16> = u16s.iter().map(|&v| v as i16).collect();
    write_geotiff_i16(
        &p4,
        w,
        h,
        &i16s,
        tie,
        [dx, dy, 0.0],
        Some(&k),
        Some("-32768"),
    );
    // uint16 uncompressed with a ModelTransformationTag instead of tie point + scale.
    let p5 = dir.path().join("u16-transform.tif");
    {
        let m = [
            dx, 0.0, 0.0, tie[3], 0.0, -dy, 0.0, tie[4], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ];
        let mut enc = TiffEncoder::new(std::fs::File::create(&p5).unwrap()).unwrap();
        let mut img = enc.new_image::<colortype::Gray16>(w, h).unwrap();
        let d = img.encoder();
        d.write_tag(Tag::ModelTransformationTag, &m[..]).unwrap();
        d.write_tag(Tag::GeoKeyDirectoryTag, &k[..]).unwrap();
        img.write_data(&u16s).unwrap();
    }
    let e = orig.extent();
    for p in [&p1, &p2, &p3, &p4, &p5] {
        let s = TileSet::open_path(p).unwrap();
        assert_eq!(s.tiles()[0].grid.rows, t.grid.rows);
        for i in 0..40 {
            for j in 0..40 {
                let lat = e.south + (e.north - e.south) * (i as f64 + 0.37) / 40.0;
                let lon = e.west + (e.east - e.west) * (j as f64 + 0.61) / 40.0;
                let a = orig.elevation(lat, lon).unwrap();
                let b = s.elevation(lat, lon).unwrap();
                assert!((a - b).abs() < 1e-9, "{}: {a} vs {b}", p.display());
            }
        }
    }
    let s3 = TileSet::open_path(&p3).unwrap();
    assert_eq!(
        s3.elevation(e.north, e.west),
        None,
        "nodata corner is a void"
    );
    assert_eq!(s3.void_count(), 1);
    // The float copy of the SF tile (deflate + floating-point predictor) is the real one.
}

#[test]
fn bundled_tile_matches_its_published_range() {
    let set = TileSet::open_path(&support::bundled_tile()).unwrap();
    let (lo, hi) = set.height_range();
    assert!((lo - 2281.0).abs() < 1e-9 && (hi - 4261.0).abs() < 1e-9);
    assert_eq!(set.void_count(), 0);
    // Memory: the posts in their own type (uint16).
    let t = &set.tiles()[0];
    assert_eq!(t.grid.bytes(), t.grid.rows * t.grid.cols * 2);
    assert!(set.memory_bytes() as f64 <= 1.1 * (t.grid.rows * t.grid.cols * 2) as f64 + 4096.0);
}

#[test]
fn voids_give_none_never_a_fake_height() {
    let Some(p) = support::shared_or_skip("voids", "dem/S16E166.hgt") else {
        return;
    };
    let set = TileSet::open_path(&p).unwrap();
    assert_eq!(set.void_count(), 6229);
    let t = &set.tiles()[0];
    let mut seen = 0;
    for r in 1..1200 {
        for c in 1..1200 {
            if t.post(r, c).is_none() {
                let (lat, lon) = t.geo_of_index([c as f64, r as f64]);
                assert_eq!(set.elevation(lat, lon), None);
                // Half a cell away the void still has weight.
                let (lat2, lon2) = t.geo_of_index([c as f64 + 0.5, r as f64 - 0.5]);
                assert_eq!(set.elevation(lat2, lon2), None);
                assert_eq!(set.max_along((lat, lon - 0.01), (lat, lon + 0.01)), None);
                seen += 1;
            }
        }
    }
    assert!(seen > 5000);
    let (lo, hi) = set.height_range();
    assert!(
        lo > -100.0 && hi < 2000.0,
        "void sentinel leaked into the range: {lo} {hi}"
    );
}

#[test]
fn local_dem_fast_mapping_is_within_a_centimetre_and_walk_is_conservative() {
    let mut cases = vec![support::bundled_tile()];
    if let Some(p) = support::shared_or_skip("local_dem", "dem/N44W072.hgt") {
        cases.push(p);
    }
    if let Some(p) = support::shared_or_skip("local_dem", "dem/sanfranciscos.dem") {
        cases.push(p);
    }
    for path in cases {
        let set = TileSet::open_path(&path).unwrap();
        let dem = LocalDem::centred(set);
        let b = dem.bounds();
        assert!(b.width() > 1000.0 && b.height() > 1000.0, "{b:?}");
        let frame = *dem.frame();
        use rand::{Rng, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        let mut worst_m = 0.0f64;
        let mut worst_h = 0.0f64;
        for _ in 0..2000 {
            let x = rng.random_range(b.x_min..b.x_max);
            let y = rng.random_range(b.y_min..b.y_max);
            let (la, lo) = dem.fast_geo(x, y);
            let back = frame.to_local(la, lo);
            worst_m = worst_m.max(((back[0] - x).powi(2) + (back[1] - y).powi(2)).sqrt());
            let (Some(h1), Some(h2)) = (dem.height(x, y), dem.height_exact(x, y)) else {
                panic!("{}: no height inside bounds at {x},{y}", path.display());
            };
            worst_h = worst_h.max((h1 - h2).abs());
        }
        eprintln!(
            "{}: mapping error {:.4} m, height error {:.4} m",
            path.display(),
            worst_m,
            worst_h
        );
        assert!(worst_m < 0.01, "{}: {worst_m} m", path.display());
        assert!(worst_h < 0.05, "{}: {worst_h} m", path.display());
        // Bounds are fully inside the coverage: heights along the border exist.
        for i in 0..=100 {
            let s = i as f64 / 100.0;
            for (x, y) in [
                (b.x_min + s * b.width(), b.y_min),
                (b.x_min + s * b.width(), b.y_max),
                (b.x_min, b.y_min + s * b.height()),
                (b.x_max, b.y_min + s * b.height()),
            ] {
                assert!(
                    dem.height(x, y).is_some(),
                    "{}: border {x},{y}",
                    path.display()
                );
            }
        }
        // The segment walk is never below densely sampled heights.
        for _ in 0..200 {
            let a = [
                rng.random_range(b.x_min..b.x_max),
                rng.random_range(b.y_min..b.y_max),
            ];
            let c = [
                rng.random_range(b.x_min..b.x_max),
                rng.random_range(b.y_min..b.y_max),
            ];
            let m = dem.max_height_on_segment(a, c).unwrap();
            let len = ((c[0] - a[0]).powi(2) + (c[1] - a[1]).powi(2)).sqrt();
            let n = (len / (dem.cell_size() / 16.0)).ceil() as usize;
            for k in 0..=n {
                let t = k as f64 / n as f64;
                let h = dem
                    .height(a[0] + t * (c[0] - a[0]), a[1] + t * (c[1] - a[1]))
                    .unwrap();
                assert!(h <= m + 1e-9, "{}: {h} above walk {m}", path.display());
            }
        }
        let pts = dem.grid_points(2000);
        assert!(pts.len() > 200 && pts.len() <= 2600, "{}", pts.len());
        for p in &pts {
            assert!(b.contains(p[0], p[1]));
            assert!((dem.height(p[0], p[1]).unwrap() - p[2]).abs() < 0.05);
        }
    }
}

#[test]
fn grid_terrain_uses_native_metres_and_the_chosen_height_unit() {
    let Some(p) = support::shared_or_skip("grid_terrain", "dem/sanfranciscos.dem") else {
        return;
    };
    let ft = GridTerrain::open(&p, HeightUnit::Native).unwrap();
    let m = GridTerrain::open(&p, HeightUnit::Metres).unwrap();
    assert_eq!(ft.height_unit(), "ft");
    assert_eq!(m.height_unit(), "m");
    assert!((ft.cell_size() - 30.0).abs() < 1e-12);
    let (lo, hi) = ft.height_range();
    assert!(lo.abs() < 1e-9 && (hi - 1314.0).abs() < 1e-9);
    let b = ft.bounds();
    assert!(b.x_min > 544_000.0 && b.x_max < 555_200.0 && b.y_min > 4_164_000.0);
    for i in 0..=50 {
        let x = b.x_min + b.width() * i as f64 / 50.0;
        for j in 0..=50 {
            let y = b.y_min + b.height() * j as f64 / 50.0;
            let a = ft.height(x, y).unwrap();
            assert!((m.height(x, y).unwrap() - a * 0.3048).abs() < 1e-9);
        }
    }
    let a = [b.x_min + 10.0, b.y_min + 10.0];
    let c = [b.x_max - 10.0, b.y_max - 10.0];
    let mx = ft.max_height_on_segment(a, c).unwrap();
    for k in 0..=2000 {
        let t = k as f64 / 2000.0;
        assert!(
            ft.height(a[0] + t * (c[0] - a[0]), a[1] + t * (c[1] - a[1]))
                .unwrap()
                <= mx
        );
    }
    // A geographic tile has no metric native grid.
    assert!(GridTerrain::open(&support::bundled_tile(), HeightUnit::Metres).is_err());
}

fn assert_bad_input(args: &[&str], must_name: &str, reason: &str) {
    let out = support::run(args);
    let err = support::stderr(&out);
    assert_eq!(out.status.code(), Some(3), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.contains(must_name), "{err} should name {must_name}");
    assert!(
        err.to_lowercase().contains(&reason.to_lowercase()),
        "{err} should say {reason}"
    );
}

#[test]
fn bad_tiles_fail_with_one_line_naming_the_file() {
    let dir = support::tempdir();
    let d = dir.path();
    let s = |p: &PathBuf| p.display().to_string();
    // Truncated and mis-sized .hgt.
    let trunc = d.join("N44W072.hgt");
    std::fs::write(&trunc, vec![0u8; 2_884_802 - 2]).unwrap();
    assert_bad_input(&["dem", "info", &s(&trunc)], &s(&trunc), "truncated");
    let big = d.join("N10E010.hgt");
    std::fs::write(&big, vec![0u8; 1000]).unwrap();
    assert_bad_input(&["dem", "info", &s(&big)], &s(&big), "neither SRTM3");
    let noname = d.join("tile.hgt");
    std::fs::write(&noname, vec![0u8; 2_884_802]).unwrap();
    assert_bad_input(
        &["dem", "info", &s(&noname)],
        &s(&noname),
        "south-west corner",
    );
    // A plain TIFF without georeferencing.
    let plain = d.join("plain.tif");
    {
        let mut enc = TiffEncoder::new(std::fs::File::create(&plain).unwrap()).unwrap();
        enc.write_image::<colortype::Gray16>(4, 4, &[1u16; 16])
            .unwrap();
    }
    assert_bad_input(
        &["dem", "info", &s(&plain)],
        &s(&plain),
        "without georeferencing",
    );
    // GeoKeys that name no CRS (only the raster type).
    let nocrs = d.join("nocrs.tif");
    write_geotiff_i16(
        &nocrs,
        4,
        4,
        &[1; 16],
        [0.0, 0.0, 0.0, 10.0, 50.0, 0.0],
        [0.1, 0.1, 0.0],
        Some(&[1, 1, 0, 1, 1025, 0, 1, 1]),
        None,
    );
    assert_bad_input(&["dem", "info", &s(&nocrs)], &s(&nocrs), "no CRS");
    // No GeoKeyDirectory at all.
    let nokeys = d.join("nokeys.tif");
    write_geotiff_i16(
        &nokeys,
        4,
        4,
        &[1; 16],
        [0.0, 0.0, 0.0, 10.0, 50.0, 0.0],
        [0.1, 0.1, 0.0],
        None,
        None,
    );
    assert_bad_input(&["dem", "info", &s(&nokeys)], &s(&nokeys), "CRS is unknown");
    // Unknown CRS: a code that is not in the EPSG table; the refusal names code and key.
    let merc = d.join("merc.tif");
    write_geotiff_i16(
        &merc,
        4,
        4,
        &[1; 16],
        [0.0, 0.0, 0.0, 1e6, 5e6, 0.0],
        [30.0, 30.0, 0.0],
        Some(&[1, 1, 0, 2, 1024, 0, 1, 1, 3072, 0, 1, 1]),
        None,
    );
    assert_bad_input(
        &["dem", "info", &s(&merc)],
        &s(&merc),
        "EPSG:1 (ProjectedCSTypeGeoKey)",
    );
    let nad83geo = d.join("geo4269.tif");
    write_geotiff_i16(
        &nad83geo,
        4,
        4,
        &[1; 16],
        [0.0, 0.0, 0.0, 10.0, 50.0, 0.0],
        [0.1, 0.1, 0.0],
        Some(&keys(1, 1)),
        None,
    );
    assert_bad_input(
        &["dem", "info", &s(&nad83geo)],
        &s(&nad83geo),
        "EPSG:1 (GeographicTypeGeoKey)",
    );
    // Not a TIFF at all, with a .tif name.
    let junk = d.join("junk.tif");
    std::fs::write(&junk, b"hello").unwrap();
    assert_bad_input(&["dem", "info", &s(&junk)], &s(&junk), "TIFF");
    // Truncated USGS DEM.
    if let Some(usgs) = support::shared_or_skip("bad_tiles", "dem/sanfranciscos.dem") {
        let bytes = std::fs::read(usgs).unwrap();
        let cut = d.join("cut.dem");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        assert_bad_input(&["dem", "info", &s(&cut)], &s(&cut), "truncated");
    }
    // Missing file, empty directory.
    let missing = d.join("missing.hgt");
    assert_bad_input(&["dem", "info", &s(&missing)], &s(&missing), "no such file");
    let err = support::stderr(&support::run(&["dem", "info", &s(&missing)]));
    assert_eq!(err.matches("No such file").count(), 1, "said once: {err}");
    let empty = d.join("empty");
    std::fs::create_dir(&empty).unwrap();
    assert_bad_input(&["dem", "info", &s(&empty)], &s(&empty), "no DEM tiles");
    assert_bad_input(
        &["dem", "sample", &s(&empty), "--at", "1,2"],
        &s(&empty),
        "no DEM tiles",
    );
    // A bad --at.
    let tile = support::bundled_tile();
    assert_bad_input(
        &["dem", "sample", &s(&tile), "--at", "40.3;-105.7"],
        "40.3;-105.7",
        "LAT,LON",
    );
    assert_bad_input(
        &["dem", "sample", &s(&tile), "--at", "NaN,-105.7"],
        "NaN",
        "not",
    );
}

#[test]
fn dem_info_json_describes_the_bundled_tile() {
    let out = support::run(&["dem", "info", "dem/", "--json"]);
    assert!(out.status.success(), "{}", support::stderr(&out));
    let v: serde_json::Value = serde_json::from_str(&support::stdout(&out)).unwrap();
    assert_eq!(v["tiles"].as_array().unwrap().len(), 1);
    assert_eq!(v["tiles"][0]["format"], "GeoTIFF");
    assert!((v["min_m"].as_f64().unwrap() - 2281.0).abs() < 1e-9);
    assert!((v["max_m"].as_f64().unwrap() - 4261.0).abs() < 1e-9);
    assert_eq!(v["voids"], 0);
    if let Some(p) = support::shared_or_skip("dem_info_usgs", "dem/sanfranciscos.dem") {
        let out = support::run(&["dem", "info", &p.display().to_string()]);
        assert!(out.status.success());
        let text = support::stdout(&out);
        assert!(text.contains("NAD27") && text.contains("ft"), "{text}");
    }
}

fn cp(name: &str, lat: f64, lon: f64) -> Checkpoint {
    Checkpoint {
        name: name.into(),
        lat,
        lon,
    }
}

#[test]
fn checkpoint_validation_names_the_checkpoint_and_reason() {
    let tiles = TileSet::open_path(&support::bundled_tile()).unwrap();
    let ok = vec![
        cp("a", 40.30, -105.80),
        cp("b", 40.35, -105.75),
        cp("c", 40.25, -105.70),
    ];
    let (lo, _) = tiles.height_range();
    let ceiling = 5000.0;
    checkpoints::validate(&ok, &tiles, ceiling, 50.0).unwrap();
    let msg = |r: Result<(), CheckpointError>| r.unwrap_err().to_string();
    let mut v = ok.clone();
    v[1] = cp("far", 41.0, -105.75);
    let m = msg(checkpoints::validate(&v, &tiles, ceiling, 50.0));
    assert!(
        m.contains("\"far\"") && m.contains("outside the DEM"),
        "{m}"
    );
    let mut v = ok.clone();
    v[2].lat = f64::NAN;
    let m = msg(checkpoints::validate(&v, &tiles, ceiling, 50.0));
    assert!(m.contains("\"c\"") && m.contains("NaN"), "{m}");
    let m = msg(checkpoints::validate(&ok, &tiles, lo + 10.0, 50.0));
    assert!(
        m.contains("\"a\"") && m.contains("breaks the ceiling"),
        "{m}"
    );
    let mut v = ok.clone();
    v.push(cp("d", 40.30, -105.80));
    let m = msg(checkpoints::validate(&v, &tiles, ceiling, 50.0));
    assert!(
        m.contains("\"a\"") && m.contains("\"d\"") && m.contains("duplicates"),
        "{m}"
    );
    let m = msg(checkpoints::validate(&ok[..2], &tiles, ceiling, 50.0));
    assert!(m.contains("at least 3"), "{m}");
    let m = msg(checkpoints::validate_file(
        Path::new("x.csv"),
        &ok[..2],
        &tiles,
        ceiling,
        50.0,
    ));
    assert!(m.starts_with("x.csv"), "{m}");
    if let Some(p) = support::shared_or_skip("cp_void", "dem/S16E166.hgt") {
        let s = TileSet::open_path(&p).unwrap();
        // The void sample post of SAMPLES.csv.
        let v = vec![
            cp("v", -15.3925, 166.74),
            cp("b", -15.5, 166.6),
            cp("c", -15.6, 166.7),
        ];
        let m = msg(checkpoints::validate(&v, &s, 3000.0, 50.0));
        assert!(m.contains("\"v\"") && m.contains("void"), "{m}");
    }
}

#[test]
fn checkpoint_files_csv_and_geojson_round_trip() {
    let dir = support::tempdir();
    let list = vec![
        cp("a", 40.3, -105.8),
        cp("b", 40.35, -105.75),
        cp("c", 40.25, -105.7),
    ];
    for name in ["x.csv", "x.geojson"] {
        let p = dir.path().join(name);
        checkpoints::save(&p, &list).unwrap();
        assert_eq!(checkpoints::load(&p).unwrap(), list);
    }
    let p = dir.path().join("noheader.csv");
    std::fs::write(&p, "40.3,-105.8\n40.2,-105.7\n").unwrap();
    let e = checkpoints::load(&p).unwrap_err().to_string();
    assert!(e.contains("noheader.csv") && e.contains("header"), "{e}");
    let p = dir.path().join("swapped.csv");
    std::fs::write(&p, "name,lon,lat\nq,-105.8,40.3\n,-105.7,40.2\n").unwrap();
    let l = checkpoints::load(&p).unwrap();
    assert_eq!(l, vec![cp("q", 40.3, -105.8), cp("cp2", 40.2, -105.7)]);
    let p = dir.path().join("bad.csv");
    std::fs::write(&p, "lat,lon\n40.3,abc\n").unwrap();
    let e = checkpoints::load(&p).unwrap_err().to_string();
    assert!(e.contains("bad.csv") && e.contains("line 2"), "{e}");
    let p = dir.path().join("bad.geojson");
    std::fs::write(&p, r#"{"type":"FeatureCollection","features":[{"type":"Feature","geometry":{"type":"LineString","coordinates":[]}}]}"#).unwrap();
    let e = checkpoints::load(&p).unwrap_err().to_string();
    assert!(e.contains("bad.geojson") && e.contains("feature 1"), "{e}");
}

#[test]
fn random_checkpoints_are_deterministic_and_valid() {
    let tiles = TileSet::open_path(&support::bundled_tile()).unwrap();
    let o = RandomOptions {
        count: 40,
        ceiling: 3700.0,
        clearance: 50.0,
        seed: 1,
        min_separation: None,
        margin: 500.0,
    };
    let a = checkpoints::random(&tiles, &o).unwrap();
    let b = checkpoints::random(&tiles, &o).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.len(), 40);
    let c = checkpoints::random(&tiles, &RandomOptions { seed: 2, ..o }).unwrap();
    assert_ne!(a, c);
    checkpoints::validate(&a, &tiles, 3700.0, 50.0).unwrap();
    for p in &a {
        assert!(tiles.elevation(p.lat, p.lon).unwrap() <= 3650.0);
    }
    // Impossible: a ceiling below all terrain.
    let e = checkpoints::random(
        &tiles,
        &RandomOptions {
            ceiling: 2000.0,
            count: 3,
            ..o
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("could place only 0 of 3"), "{e}");
    // Through the binary, twice: byte-identical files.
    let dir = support::tempdir();
    let mut outs = Vec::new();
    for k in 0..2 {
        let p = dir.path().join(format!("r{k}.csv"));
        let out = support::run(&[
            "checkpoints",
            "random",
            "--dem",
            "dem/rmnp-dem.tif",
            "--count",
            "40",
            "--ceiling",
            "3700",
            "--clearance",
            "50",
            "--seed",
            "1",
            "--out",
            &p.display().to_string(),
        ]);
        assert!(out.status.success(), "{}", support::stderr(&out));
        outs.push(std::fs::read_to_string(&p).unwrap());
    }
    assert_eq!(outs[0], outs[1]);
    // The shipped mission file is exactly what the command makes.
    let shipped = std::fs::read_to_string(support::root().join("missions/rmnp-40.csv")).unwrap();
    assert_eq!(shipped, outs[0]);
    let l = checkpoints::load(&support::root().join("missions/rmnp-8.geojson")).unwrap();
    assert_eq!(l.len(), 8);
    checkpoints::validate(&l, &tiles, 3700.0, 50.0).unwrap();
    // `checkpoints check` on the shipped files, and on a file with a bad checkpoint.
    for f in ["missions/rmnp-40.csv", "missions/rmnp-8.geojson"] {
        let out = support::run(&["checkpoints", "check", f, "--dem", "dem/rmnp-dem.tif"]);
        assert!(out.status.success(), "{f}: {}", support::stderr(&out));
    }
    let badf = dir.path().join("bad.csv");
    std::fs::write(
        &badf,
        "lat,lon,name\n40.3,-105.8,a\n40.35,-105.75,b\n45.0,-105.7,far\n",
    )
    .unwrap();
    assert_bad_input(
        &[
            "checkpoints",
            "check",
            &badf.display().to_string(),
            "--dem",
            "dem/rmnp-dem.tif",
        ],
        "\"far\"",
        "outside the DEM",
    );
    // Bad DEM path for random: exit 3 naming it.
    let out = support::run(&[
        "checkpoints",
        "random",
        "--dem",
        "nope.tif",
        "--ceiling",
        "3700",
        "--clearance",
        "50",
        "--out",
        &dir.path().join("z.csv").display().to_string(),
    ]);
    assert_eq!(out.status.code(), Some(3));
    assert!(support::stderr(&out).contains("nope.tif"));
}

#[test]
fn local_frame_round_trip_over_50_km() {
    let f = LocalFrame::new(40.35, -105.7);
    for i in -10..=10 {
        for j in -10..=10 {
            let (x, y) = (i as f64 * 5000.0, j as f64 * 5000.0);
            let (la, lo) = f.to_geo([x, y]);
            let b = f.to_local(la, lo);
            assert!(((b[0] - x).powi(2) + (b[1] - y).powi(2)).sqrt() < 1e-3);
        }
    }
}

#[test]
fn projected_utm_geotiff_matches_the_usgs_dem_it_was_made_from() {
    let Some(p) = support::shared_or_skip("utm_geotiff", "dem/sanfranciscos.dem") else {
        return;
    };
    let usgs = TileSet::open_path(&p).unwrap();
    let t = &usgs.tiles()[0];
    let (w, h) = (t.grid.cols, t.grid.rows);
    let mut data = Vec::with_capacity(w * h);
    for r in 0..h {
        for c in 0..w {
            data.push(t.post(r, c).map_or(-32767.0, |v| (v * 0.3048) as f32));
        }
    }
    let dir = support::tempdir();
    let out = dir.path().join("sf-nad27-utm10.tif");
    {
        let mut enc = TiffEncoder::new(std::fs::File::create(&out).unwrap()).unwrap();
        let mut img = enc
            .new_image_with_compression::<colortype::Gray32Float, _>(
                w as u32,
                h as u32,
                compression::Deflate::default(),
            )
            .unwrap();
        let d = img.encoder();
        d.write_tag(Tag::ModelPixelScaleTag, &[30.0, 30.0, 0.0][..])
            .unwrap();
        let tie = [0.0, 0.0, 0.0, t.origin[0], t.origin[1], 0.0];
        d.write_tag(Tag::ModelTiepointTag, &tie[..]).unwrap();
        // Projected, PixelIsPoint, EPSG:26710 (NAD27 / UTM zone 10N).
        let k: [u16; 16] = [1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 2, 3072, 0, 1, 26710];
        d.write_tag(Tag::GeoKeyDirectoryTag, &k[..]).unwrap();
        d.write_tag(Tag::GdalNodata, "-32767").unwrap();
        img.write_data(&data).unwrap();
    }
    let g = TileSet::open_path(&out).unwrap();
    assert!(
        g.tiles()[0].detail.contains("EPSG:26710"),
        "{}",
        g.tiles()[0].detail
    );
    let e = usgs.extent();
    let mut n = 0;
    for i in 0..30 {
        for j in 0..30 {
            let lat = e.south + (e.north - e.south) * (i as f64 + 0.5) / 30.0;
            let lon = e.west + (e.east - e.west) * (j as f64 + 0.5) / 30.0;
            let (a, b) = (usgs.elevation(lat, lon), g.elevation(lat, lon));
            assert_eq!(a.is_some(), b.is_some(), "{lat},{lon}");
            if let (Some(a), Some(b)) = (a, b) {
                assert!((a - b).abs() < 1e-3, "{lat},{lon}: {a} vs {b}");
                n += 1;
            }
        }
    }
    assert!(n > 800);
    let gt = GridTerrain::open(&out, HeightUnit::Metres).unwrap();
    assert!((gt.cell_size() - 30.0).abs() < 1e-12);
}

#[test]
fn srtm1_tiles_are_read_with_one_arc_second_posts() {
    let dir = support::tempdir();
    let p = dir.path().join("S01E010.hgt");
    let n = 3601usize;
    let posts: Vec<i16> = (0..n * n)
        .map(|i| ((i / n) as i16) - (i % n) as i16 / 8)
        .collect();
    terraplan::dem::srtm::write(&p, &posts).unwrap();
    let s = TileSet::open_path(&p).unwrap();
    assert_eq!(s.tiles()[0].format, terraplan::dem::Format::Srtm1);
    let e = s.extent();
    assert!(
        (e.south + 1.0).abs() < 1e-12 && (e.north).abs() < 1e-12 && (e.west - 10.0).abs() < 1e-12
    );
    assert!((s.resolution_deg() - 1.0 / 3600.0).abs() < 1e-15);
    // Post (r, c) at lat 0 - r/3600, lon 10 + c/3600.
    for &(r, c) in &[(0usize, 0usize), (1800, 7), (3600, 3600), (123, 2999)] {
        let v = s
            .elevation(-(r as f64) / 3600.0, 10.0 + c as f64 / 3600.0)
            .unwrap();
        assert!(
            (v - f64::from(posts[r * n + c])).abs() < 1e-9,
            "({r},{c}) {v}"
        );
    }
}

#[test]
fn corrupted_real_files_give_errors_not_panics() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
    let dir = support::tempdir();
    let mut sources = vec![support::bundled_tile()];
    if let Some(p) = support::shared_or_skip("corrupted", "dem/sanfranciscos.dem") {
        sources.push(p);
    }
    if let Some(p) = support::shared_or_skip("corrupted", "dem/sanfranciscos_south_wgs84_m.tif") {
        sources.push(p);
    }
    let mut errors = 0;
    for src in &sources {
        let bytes = std::fs::read(src).unwrap();
        let ext = src.extension().unwrap().to_string_lossy().into_owned();
        for k in 0..40 {
            let mut b = bytes.clone();
            if k % 2 == 0 {
                b.truncate(rng.random_range(0..bytes.len()));
            } else {
                for _ in 0..rng.random_range(1..20) {
                    let i = rng.random_range(0..b.len().min(4096));
                    b[i] = rng.random();
                }
            }
            let p = dir.path().join(format!("c{k}.{ext}"));
            std::fs::write(&p, &b).unwrap();
            match TileSet::open_path(&p) {
                Ok(s) => {
                    let e = s.extent();
                    let _ = s.elevation(e.centre().0, e.centre().1);
                }
                Err(e) => {
                    assert!(e.to_string().contains(&p.display().to_string()), "{e}");
                    errors += 1;
                }
            }
        }
    }
    assert!(errors > 20, "{errors}");
}
