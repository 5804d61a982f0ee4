//! The DEM products people download (issue 17.4) and tile sets mixing their grids: SRTM
//! `.hgt.zip` read in place, ESRI ASCII grids (`.asc` + `.prj`) and Copernicus DEM COG tiles,
//! all made from the real SRTM3 tile in ../shared/dem (by GDAL where GDAL makes the product),
//! and a finer GeoTIFF crop stitched with its SRTM3 tile.
//!
//! Skipped (saying so) without ../shared/dem, and the GDAL-made ones without `gdal-bin`, unless
//! `TERRAPLAN_REQUIRE_SHARED=1` / `TERRAPLAN_REQUIRE_GDAL=1`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

use rand::{Rng, SeedableRng};
use terraplan::dem::TileSet;

use crate::support;

fn s(p: &Path) -> String {
    p.display().to_string()
}

fn gdal_or_skip(test: &str) -> bool {
    let ok = Command::new("gdal_translate")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        if std::env::var("TERRAPLAN_REQUIRE_GDAL").as_deref() == Ok("1") {
            panic!("{test}: gdal-bin is required (TERRAPLAN_REQUIRE_GDAL=1) but is absent");
        }
        eprintln!("SKIPPED {test}: no gdal_translate (apt-get install gdal-bin)");
    }
    ok
}

fn run_gdal(tool: &str, args: &[&str]) {
    let o = Command::new(tool).args(args).output().unwrap();
    assert!(
        o.status.success(),
        "{tool} {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Random points 5% in from the edges of `e`.
fn points(e: &terraplan::dem::GeoExtent, n: usize, seed: u64) -> Vec<(f64, f64)> {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            (
                e.south + (e.north - e.south) * rng.random_range(0.05..0.95),
                e.west + (e.east - e.west) * rng.random_range(0.05..0.95),
            )
        })
        .collect()
}

/// `terraplan dem sample PATH --json` at `pts`.
fn sample(path: &Path, pts: &[(f64, f64)]) -> Vec<Option<f64>> {
    let mut args = vec!["dem".to_string(), "sample".into(), s(path), "--json".into()];
    for (la, lo) in pts {
        args.push("--at".into());
        args.push(format!("{la},{lo}"));
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = support::run(&args);
    assert_eq!(o.status.code(), Some(0), "{}", support::stderr(&o));
    let v: Vec<serde_json::Value> = serde_json::from_str(&support::stdout(&o)).unwrap();
    v.iter().map(|p| p["elevation"].as_f64()).collect()
}

/// Zip `members` (name, bytes) into `path` with deflate.
fn write_zip(path: &Path, members: &[(&str, &[u8])]) {
    let f = std::fs::File::create(path).unwrap();
    let mut z = zip::ZipWriter::new(f);
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    for (name, bytes) in members {
        z.start_file(*name, opts).unwrap();
        z.write_all(bytes).unwrap();
    }
    z.finish().unwrap();
}

/// SRTM `.hgt.zip` as the download sites ship it, read without unzipping: the same posts as
/// the `.hgt`, also from a directory; broken archives are refused naming the file.
#[test]
fn srtm_hgt_zip_reads_in_place() {
    let Some(hgt) = support::shared_or_skip("srtm_hgt_zip", "dem/N44W072.hgt") else {
        return;
    };
    let dir = support::tempdir();
    let bytes = std::fs::read(&hgt).unwrap();
    let zipped = dir.path().join("N44W072.SRTMGL3.hgt.zip");
    write_zip(&zipped, &[("N44W072.hgt", &bytes)]);
    assert!(std::fs::metadata(&zipped).unwrap().len() < bytes.len() as u64 * 9 / 10);

    let o = support::run(&["dem", "info", &s(&zipped)]);
    assert_eq!(o.status.code(), Some(0), "{}", support::stderr(&o));
    let out = support::stdout(&o);
    assert!(
        out.contains("SRTM3 .hgt") && out.contains("read from the zip archive"),
        "{out}"
    );
    let plain = TileSet::open_path(&hgt).unwrap();
    let pts = points(&plain.extent(), 200, 1);
    let ours = sample(&zipped, &pts);
    for (i, &(la, lo)) in pts.iter().enumerate() {
        assert_eq!(ours[i], plain.elevation(la, lo), "at {la},{lo}");
        assert!(ours[i].is_some());
    }
    // In a directory with other products.
    let set = TileSet::open_path(dir.path()).unwrap();
    assert_eq!(set.tiles().len(), 1);

    // Refusals, each naming the archive.
    let bad = dir.path().join("bad");
    std::fs::create_dir(&bad).unwrap();
    let cases: Vec<(PathBuf, &str)> = {
        let short = bad.join("N44W072.hgt.zip");
        write_zip(&short, &[("N44W072.hgt", &bytes[..1000])]);
        let two = bad.join("two.zip");
        write_zip(&two, &[("N44W072.hgt", &bytes), ("N45W072.hgt", &bytes)]);
        let none = bad.join("none.zip");
        write_zip(&none, &[("readme.txt", b"hello")]);
        let text = bad.join("text.hgt.zip");
        std::fs::write(&text, "not a zip").unwrap();
        let noname = bad.join("noname.zip");
        write_zip(&noname, &[("tile.hgt", &bytes)]);
        vec![
            (short, "neither SRTM3"),
            (two, "holds 2 tiles"),
            (none, "holds no .hgt"),
            (text, "not a readable zip archive"),
            (noname, "south-west corner"),
        ]
    };
    for (p, why) in &cases {
        let o = support::run(&["dem", "info", &s(p)]);
        assert_eq!(o.status.code(), Some(3), "{}", support::stdout(&o));
        let err = support::stderr(&o);
        assert!(err.contains(&s(p)) && err.contains(why), "{why}: {err}");
    }
    // An archive that lies about its member's size: the directory says an SRTM3 size but the
    // member holds one byte more (sizes patched in the local and central headers).
    let liar = bad.join("N44W072.liar.hgt.zip");
    {
        let mut big = bytes.clone();
        big.push(0);
        let f = std::fs::File::create(&liar).unwrap();
        let mut z = zip::ZipWriter::new(f);
        let opts = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Stored);
        z.start_file("N44W072.hgt", opts).unwrap();
        z.write_all(&big).unwrap();
        z.finish().unwrap();
        let mut raw = std::fs::read(&liar).unwrap();
        let real = (big.len() as u32).to_le_bytes();
        let fake = (bytes.len() as u32).to_le_bytes();
        let mut patched = 0;
        for (sig, off) in [(0x0403_4b50u32, 22usize), (0x0201_4b50, 24)] {
            let sig = sig.to_le_bytes();
            let at = raw.windows(4).position(|w| w == sig).unwrap();
            if raw[at + off..at + off + 4] == real {
                raw[at + off..at + off + 4].copy_from_slice(&fake);
                patched += 1;
            }
        }
        assert_eq!(patched, 2);
        std::fs::write(&liar, raw).unwrap();
    }
    let o = support::run(&["dem", "info", &s(&liar)]);
    assert_eq!(o.status.code(), Some(3), "{}", support::stdout(&o));
    assert!(
        support::stderr(&o).contains(&s(&liar)),
        "{}",
        support::stderr(&o)
    );
}

/// ESRI ASCII grids written by `gdal_translate -of AAIGrid` (geographic and UTM, with GDAL's
/// ESRI `.prj`): the same heights as the source; a `.prj` with an EPSG AUTHORITY; `xllcenter`;
/// refusals naming the `.prj` (or its absence).
#[test]
fn esri_ascii_grids_from_gdal() {
    if !gdal_or_skip("esri_ascii_grids_from_gdal") {
        return;
    }
    let Some(hgt) = support::shared_or_skip("esri_ascii_grids", "dem/N44W072.hgt") else {
        return;
    };
    let dir = support::tempdir();
    let d = dir.path();
    // Geographic: the posts of the .hgt, so every sample is the .hgt's.
    let geo = d.join("geo.asc");
    run_gdal(
        "gdal_translate",
        &["-q", "-of", "AAIGrid", &s(&hgt), &s(&geo)],
    );
    assert!(std::fs::read_to_string(d.join("geo.prj"))
        .unwrap()
        .starts_with("GEOGCS[\"GCS_WGS_1984\""));
    let src = TileSet::open_path(&hgt).unwrap();
    let pts = points(&src.extent(), 200, 2);
    let ours = sample(&geo, &pts);
    for (i, &(la, lo)) in pts.iter().enumerate() {
        // AAIGrid writes the corner and cell size with 12 decimals: posts move by < 1e-9 deg.
        let want = src.elevation(la, lo).unwrap();
        assert!(
            (ours[i].unwrap() - want).abs() < 1e-3,
            "at {la},{lo}: {ours:?} vs {want}",
            ours = ours[i]
        );
    }
    let o = support::run(&["dem", "info", &s(&geo)]);
    assert!(
        support::stdout(&o).contains("ESRI ASCII grid"),
        "{}",
        support::stdout(&o)
    );

    // UTM zone 19N on a 90 m grid (ESRI .prj without AUTHORITY), against the GeoTIFF GDAL
    // wrote the grid from.
    let utm_tif = d.join("utm.tif");
    run_gdal(
        "gdalwarp",
        &[
            "-q",
            "-t_srs",
            "EPSG:32619",
            "-tr",
            "90",
            "90",
            "-r",
            "bilinear",
            "-ot",
            "Float32",
            &s(&hgt),
            &s(&utm_tif),
        ],
    );
    let utm = d.join("utm.asc");
    run_gdal(
        "gdal_translate",
        &["-q", "-of", "AAIGrid", &s(&utm_tif), &s(&utm)],
    );
    let tif = TileSet::open_path(&utm_tif).unwrap();
    let asc = TileSet::open_path(&utm).unwrap();
    assert!(
        matches!(
            asc.tiles()[0].crs,
            terraplan::dem::Crs::Utm {
                zone: 19,
                north: true,
                ..
            }
        ),
        "{:?}",
        asc.tiles()[0].crs
    );
    let pts = points(&tif.extent(), 200, 3);
    let mut compared = 0;
    for &(la, lo) in &pts {
        if let (Some(a), Some(b)) = (asc.elevation(la, lo), tif.elevation(la, lo)) {
            // AAIGrid writes float32 values with enough digits to read back the same float.
            assert!((a - b).abs() < 1e-3, "at {la},{lo}: {a} vs {b}");
            compared += 1;
        }
    }
    assert!(compared > 100, "{compared}");

    // The same grid, its .prj with an EPSG AUTHORITY (WKT1 as GDAL writes for EPSG:32619).
    let wkt = Command::new("gdalsrsinfo")
        .args(["-o", "wkt1", "EPSG:32619"])
        .output()
        .unwrap();
    std::fs::write(d.join("utm.prj"), &wkt.stdout).unwrap();
    let asc = TileSet::open_path(&utm).unwrap();
    assert!(matches!(
        asc.tiles()[0].crs,
        terraplan::dem::Crs::Utm { zone: 19, .. }
    ));
    // A .prj in EPSG:2056 (a proj4rs code) by AUTHORITY works too (the grid is then nonsense
    // there, so only the CRS is checked: refused as off the Earth or read in 2056).
    let lcc_prj = Command::new("gdalsrsinfo")
        .args([
            "-o",
            "wkt_esri",
            "+proj=lcc +lat_1=44 +lat_2=45 +lat_0=44 +lon_0=-71.5 +datum=WGS84",
        ])
        .output()
        .unwrap();
    std::fs::write(d.join("utm.prj"), &lcc_prj.stdout).unwrap();
    let o = support::run(&["dem", "info", &s(&utm)]);
    assert_eq!(o.status.code(), Some(3));
    let err = support::stderr(&o);
    assert!(
        err.contains(&s(&d.join("utm.prj"))) && err.contains("unsupported CRS in the .prj"),
        "{err}"
    );
    // No .prj: projected coordinates are refused naming the missing .prj ...
    std::fs::remove_file(d.join("utm.prj")).unwrap();
    let o = support::run(&["dem", "info", &s(&utm)]);
    assert_eq!(o.status.code(), Some(3));
    let err = support::stderr(&o);
    assert!(
        err.contains("utm.prj") && err.contains("refusing to guess"),
        "{err}"
    );
    // ... degrees are read as WGS84, saying so.
    std::fs::remove_file(d.join("geo.prj")).unwrap();
    let o = support::run(&["dem", "info", &s(&geo)]);
    assert_eq!(o.status.code(), Some(0));
    assert!(
        support::stdout(&o).contains("no .prj"),
        "{}",
        support::stdout(&o)
    );

    // xllcenter/yllcenter and a NODATA value, written by hand: a 3 x 2 grid.
    let hand = d.join("hand.asc");
    std::fs::write(
        &hand,
        "ncols 3\nnrows 2\nxllcenter 10.0\nyllcenter 40.0\ncellsize 0.5\nNODATA_value -9999\n1 2 3\n4 -9999 6\n",
    )
    .unwrap();
    let t = TileSet::open_path(&hand).unwrap();
    assert_eq!(t.elevation(40.5, 10.0), Some(1.0));
    assert_eq!(t.elevation(40.5, 10.25), Some(1.5));
    assert_eq!(t.elevation(40.0, 10.0), Some(4.0));
    assert_eq!(t.elevation(40.0, 10.5), None);
    for (text, why) in [
        (
            "ncols 3\nnrows 2\nxllcenter 10\nyllcenter 40\ncellsize 0.5\n1 2 3\n4 5\n",
            "truncated",
        ),
        (
            "ncols 3\nnrows 2\nxllcenter 10\nyllcenter 40\ncellsize 0.5\n1 2 3\n4 5 6 7\n",
            "more than",
        ),
        (
            "ncols 3\nnrows 2\nxllcenter 10\nyllcenter 40\n1 2 3\n4 5 6\n",
            "no cellsize",
        ),
        (
            "ncols 3\nnrows 2\nxllcenter 10\nyllcenter 40\ncellsize 0.5\n1 2 x\n4 5 6\n",
            "not a number",
        ),
        (
            "ncols 100000\nnrows 100000\nxllcenter 10\nyllcenter 40\ncellsize 0.5\n1\n",
            "limit",
        ),
    ] {
        std::fs::write(&hand, text).unwrap();
        let o = support::run(&["dem", "info", &s(&hand)]);
        assert_eq!(o.status.code(), Some(3), "{why}");
        let err = support::stderr(&o);
        assert!(err.contains(&s(&hand)) && err.contains(why), "{why}: {err}");
    }
}

/// A Copernicus GLO-30-style COG tile (`gdal_translate -of COG -ot Float32` under the
/// product's file name): read, tiled float32, the name recognised (with EGM2008 heights) and
/// the posts those of the source; a name that contradicts the georeferencing gets a note.
#[test]
fn copernicus_cog_tiles() {
    if !gdal_or_skip("copernicus_cog_tiles") {
        return;
    }
    let Some(hgt) = support::shared_or_skip("copernicus_cog", "dem/N44W072.hgt") else {
        return;
    };
    let dir = support::tempdir();
    let cop = dir
        .path()
        .join("Copernicus_DSM_COG_10_N44_00_W072_00_DEM.tif");
    run_gdal(
        "gdal_translate",
        &["-q", "-of", "COG", "-ot", "Float32", &s(&hgt), &s(&cop)],
    );
    // It is a tiled float32 GeoTIFF (read independently of the reader under test).
    {
        let f = std::fs::File::open(&cop).unwrap();
        let mut dec = tiff::decoder::Decoder::new(std::io::BufReader::new(f)).unwrap();
        assert!(
            dec.get_tag_u32(tiff::tags::Tag::TileWidth).is_ok(),
            "not tiled"
        );
        assert_eq!(dec.get_tag_u32(tiff::tags::Tag::BitsPerSample).unwrap(), 32);
    }
    assert_eq!(
        terraplan::dem::geotiff::copernicus_name(&cop),
        Some((1, 44, -72))
    );
    let o = support::run(&["dem", "info", "--json", &s(&cop)]);
    assert_eq!(o.status.code(), Some(0), "{}", support::stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&support::stdout(&o)).unwrap();
    let detail = v["tiles"][0]["detail"].as_str().unwrap();
    assert!(
        detail.contains("Copernicus DEM GLO-30")
            && detail.contains("N44 W072")
            && detail.contains("EGM2008")
            && detail.contains("float32"),
        "{detail}"
    );
    assert!(v["notes"].as_array().unwrap().is_empty(), "{v}");
    let src = TileSet::open_path(&hgt).unwrap();
    let pts = points(&src.extent(), 200, 4);
    let ours = sample(&cop, &pts);
    for (i, &(la, lo)) in pts.iter().enumerate() {
        let want = src.elevation(la, lo).unwrap();
        assert!((ours[i].unwrap() - want).abs() < 1e-6, "at {la},{lo}");
    }
    // Wrong name for the place.
    let wrong = dir
        .path()
        .join("Copernicus_DSM_COG_30_N46_00_W072_00_DEM.tif");
    std::fs::copy(&cop, &wrong).unwrap();
    let o = support::run(&["dem", "info", &s(&wrong)]);
    assert_eq!(o.status.code(), Some(0));
    assert!(
        support::stderr(&o).contains("the name says the Copernicus tile N46 W072"),
        "{}",
        support::stderr(&o)
    );
    assert_eq!(
        terraplan::dem::geotiff::copernicus_name(Path::new(
            "Copernicus_DSM_COG_10_N44_00_W072_00.tif"
        )),
        None
    );
    assert_eq!(
        terraplan::dem::geotiff::copernicus_name(Path::new(
            "Copernicus_DSM_COG_10_S09_00_E119_00_DEM.tif"
        )),
        Some((1, -9, 119))
    );
}

/// Mixed grids (issue 17.4): the SRTM3 tile and a finer GeoTIFF crop of part of it in UTM
/// (30 m posts, warped by GDAL, bilinear), given as a list and as a directory. Points in the
/// crop are sampled on the crop's grid (finer first), others on the SRTM grid; along a line
/// across both seams every height lies within the SRTM posts' envelope around it, so the
/// surface is continuous within the interpolation difference; `dem info` names both grids.
#[test]
fn mixed_grids_stitch_across_the_seam() {
    if !gdal_or_skip("mixed_grids_stitch_across_the_seam") {
        return;
    }
    let Some(hgt) = support::shared_or_skip("mixed_grids", "dem/N44W072.hgt") else {
        return;
    };
    let dir = support::tempdir();
    let crop = dir.path().join("crop-utm19.tif");
    run_gdal(
        "gdalwarp",
        &[
            "-q",
            "-t_srs",
            "EPSG:32619",
            "-te_srs",
            "EPSG:4326",
            "-te",
            "-71.6",
            "44.2",
            "-71.2",
            "44.5",
            "-tr",
            "30",
            "30",
            "-r",
            "bilinear",
            "-ot",
            "Float32",
            &s(&hgt),
            &s(&crop),
        ],
    );
    // Listed coarse first: the finer grid still has priority.
    let set = TileSet::open(&[hgt.clone(), crop.clone()]).unwrap();
    assert!(set.mixed_grids());
    let first: Vec<PathBuf> = set.priority().map(|t| t.path.clone()).collect();
    assert_eq!(first, vec![crop.clone(), hgt.clone()]);
    let o = support::run(&["dem", "info", &s(&hgt), &s(&crop)]);
    assert_eq!(o.status.code(), Some(0), "{}", support::stderr(&o));
    let out = support::stdout(&o);
    let line = out
        .lines()
        .find(|l| l.starts_with("sampling: "))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(
        line.contains("grids differ")
            && line.contains(&format!("1. {}", s(&crop)))
            && line.contains(&format!("2. {}", s(&hgt)))
            && line.contains("UTM zone 19N")
            && line.contains("geographic"),
        "{line}"
    );
    let coarse = TileSet::open_path(&hgt).unwrap();
    let fine = TileSet::open_path(&crop).unwrap();
    let ct = &coarse.tiles()[0];
    // A west-east line across the crop at 44.35 N, 1.5 m steps.
    let n = 40_000;
    let (lat, w, e) = (44.35, -71.75, -71.05);
    let mut prev: Option<f64> = None;
    let (mut in_fine, mut seam_jump) = (0, 0.0f64);
    for i in 0..=n {
        let lon = w + (e - w) * i as f64 / n as f64;
        let v = set.elevation(lat, lon).unwrap();
        let f = fine.elevation(lat, lon);
        match f {
            Some(fv) => {
                assert_eq!(v, fv, "at {lon}: not the finer grid's value");
                in_fine += 1;
            }
            None => assert_eq!(Some(v), coarse.elevation(lat, lon), "at {lon}"),
        }
        // The envelope: the SRTM posts of the cells within one SRTM step around the point.
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let st = 1.0 / 1200.0;
        for dl in [-st, 0.0, st] {
            for dn in [-st, 0.0, st] {
                let ix = ct.index_of_geo(lat + dl, lon + dn);
                if let Some((a, b)) = ct.grid.cell_range(ix[0], ix[1]) {
                    lo = lo.min(a);
                    hi = hi.max(b);
                }
            }
        }
        assert!(
            v >= lo - 0.01 && v <= hi + 0.01,
            "at {lon}: {v} outside {lo}..{hi}"
        );
        if let Some(p) = prev {
            let was_fine = fine
                .elevation(lat, w + (e - w) * (i - 1) as f64 / n as f64)
                .is_some();
            if was_fine != f.is_some() {
                seam_jump = seam_jump.max((v - p).abs());
                assert!(
                    (v - p).abs() <= hi - lo + 0.01,
                    "seam at {lon}: {p} -> {v}, envelope {lo}..{hi}"
                );
            }
        }
        prev = Some(v);
    }
    assert!(in_fine > n / 3 && in_fine < n * 2 / 3, "{in_fine}");
    eprintln!("mixed grids: {in_fine} of {n} points on the 30 m crop, largest step across a seam {seam_jump:.2} m");
    // As a directory: the same priority and heights.
    let d2 = dir.path().join("both");
    std::fs::create_dir(&d2).unwrap();
    std::fs::copy(&hgt, d2.join("N44W072.hgt")).unwrap();
    std::fs::copy(&crop, d2.join("crop.tif")).unwrap();
    let set2 = TileSet::open_path(&d2).unwrap();
    assert_eq!(set2.priority().next().unwrap().path, d2.join("crop.tif"));
    assert_eq!(set2.elevation(44.35, -71.4), set.elevation(44.35, -71.4));
}
