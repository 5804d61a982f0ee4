//! GDAL as the oracle for projected DEMs (issue 17): real tiles warped by `gdalwarp` into
//! eleven coordinate systems read through proj4rs, compared with GDAL's own answers.
//!
//! * Heights: `terraplan dem sample` at 150 random points per file against
//!   `gdallocationinfo -wgs84 -valonly` (the value of the pixel holding the point). Ours is a
//!   bilinear value between the four surrounding posts, GDAL's is one of those posts, so the
//!   two must differ by no more than those posts' range (the interpolation difference).
//! * Coordinates: 60 post positions per file to lat/lon, ours against `gdaltransform`,
//!   within 1e-6 degrees.
//! * Round trip lat/lon -> CRS -> lat/lon within 1 mm for every code tested.
//!
//! Needs Debian's `gdal-bin`; skipped without it unless `TERRAPLAN_REQUIRE_GDAL=1` (set by
//! `.ci/run` after installing it).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use rand::{Rng, SeedableRng};
use terraplan::dem::{ProjCrs, TileSet};

use crate::support;

fn gdal_or_skip(test: &str) -> bool {
    let ok = Command::new("gdalwarp")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        if std::env::var("TERRAPLAN_REQUIRE_GDAL").as_deref() == Ok("1") {
            panic!(
                "{test}: gdal-bin is required (TERRAPLAN_REQUIRE_GDAL=1) but gdalwarp is absent"
            );
        }
        eprintln!("SKIPPED {test}: no gdalwarp (apt-get install gdal-bin)");
    }
    ok
}

/// Run a GDAL tool with `input` on stdin; its stdout lines.
fn gdal(tool: &str, args: &[&str], input: &str) -> Vec<String> {
    let mut child = Command::new(tool)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{tool}: {e}"));
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{tool} {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(str::to_string)
        .collect()
}

fn warp(src: &Path, code: u16, out: &Path) {
    let st = Command::new("gdalwarp")
        .args([
            "-q",
            "-overwrite",
            "-t_srs",
            &format!("EPSG:{code}"),
            "-r",
            "bilinear",
            "-ot",
            "Float32",
        ])
        .arg(src)
        .arg(out)
        .status()
        .unwrap();
    assert!(st.success(), "gdalwarp {} to EPSG:{code}", src.display());
}

/// The sources: the bundled tile, and real SRTM posts (White Mountains) under other names
/// so that they lie in Europe and the Arctic (the posts are real terrain; only the
/// georeferencing is moved, as the CRS tests need tiles in those areas).
fn sources(dir: &Path) -> Vec<(PathBuf, Vec<u16>)> {
    let mut v = vec![(support::bundled_tile(), vec![3857, 26913, 5070, 2232])];
    if let Some(hgt) = support::shared_or_skip("gdal_oracle", "dem/N44W072.hgt") {
        v.push((hgt.clone(), vec![26919, 3857]));
        for (name, codes) in [
            ("N46E007.hgt", vec![2056, 25832, 3035]),
            ("N70E020.hgt", vec![3413, 25834]),
        ] {
            let p = dir.join(name);
            std::fs::copy(&hgt, &p).unwrap();
            v.push((p, codes));
        }
    }
    v
}

#[test]
fn projected_tiles_agree_with_gdal_in_eleven_crs() {
    if !gdal_or_skip("projected_tiles_agree_with_gdal") {
        return;
    }
    let dir = support::tempdir();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(17);
    let mut codes_done = Vec::new();
    for (src, codes) in sources(dir.path()) {
        let src_ext = TileSet::open_path(&src).unwrap().extent();
        for code in codes {
            let out = dir.path().join(format!(
                "{}-{code}.tif",
                src.file_stem().unwrap().to_string_lossy()
            ));
            warp(&src, code, &out);
            let set = TileSet::open_path(&out).unwrap_or_else(|e| panic!("EPSG:{code}: {e}"));
            let t = &set.tiles()[0];
            assert!(
                matches!(t.crs, terraplan::dem::Crs::Proj(ref p) if p.code == code),
                "EPSG:{code}: {:?}",
                t.crs
            );
            agrees_with_gdal(&out, &src_ext, &format!("EPSG:{code}"), &mut rng);
            codes_done.push(code);
        }
    }
    if support::shared_dir().is_some() {
        assert_eq!(codes_done.len(), 11, "{codes_done:?}");
    }
}

/// `dem sample` on `out` against `gdallocationinfo -wgs84` at 150 random points inside
/// `src_ext` (10% in from its edges), and the inverse projection of 60 post positions against
/// `gdaltransform -s_srs code` (`code` is the CRS as GDAL takes it: `EPSG:n` or a proj string).
fn agrees_with_gdal(
    out: &Path,
    src_ext: &terraplan::dem::GeoExtent,
    code: &str,
    rng: &mut rand_pcg::Pcg64,
) {
    let set = TileSet::open_path(out).unwrap_or_else(|e| panic!("{code}: {e}"));
    let t = &set.tiles()[0];

    // Heights at random points inside the source tile (10% in from its edges).
    let (h, w) = (src_ext.north - src_ext.south, src_ext.east - src_ext.west);
    let pts: Vec<(f64, f64)> = (0..150)
        .map(|_| {
            (
                src_ext.south + h * rng.random_range(0.1..0.9),
                src_ext.west + w * rng.random_range(0.1..0.9),
            )
        })
        .collect();
    let mut args = vec![
        "dem".to_string(),
        "sample".into(),
        out.display().to_string(),
        "--json".into(),
    ];
    for (la, lo) in &pts {
        args.push("--at".into());
        args.push(format!("{la},{lo}"));
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = support::run(&args);
    assert_eq!(o.status.code(), Some(0), "{}", support::stderr(&o));
    let ours: Vec<serde_json::Value> = serde_json::from_str(&support::stdout(&o)).unwrap();
    let input: String = pts.iter().map(|(la, lo)| format!("{lo} {la}\n")).collect();
    let theirs = gdal(
        "gdallocationinfo",
        &["-wgs84", "-valonly", &out.display().to_string()],
        &input,
    );
    assert_eq!(theirs.len(), pts.len(), "{code}");
    let mut compared = 0;
    let mut worst = 0.0f64;
    for (i, &(la, lo)) in pts.iter().enumerate() {
        let g: f64 = theirs[i].trim().parse().unwrap_or(f64::NAN);
        let Some(v) = ours[i]["elevation"].as_f64() else {
            continue;
        };
        if !g.is_finite() || g == -32768.0 {
            continue;
        }
        let ix = t.index_of_geo(la, lo);
        let exact = t.exact_index_of_geo(la, lo);
        assert!(
            (ix[0] - exact[0]).abs().max((ix[1] - exact[1]).abs()) < 1e-4,
            "{code}: fast mapping {ix:?} vs exact {exact:?}"
        );
        let (lo_p, hi_p) = t.grid.cell_range(ix[0], ix[1]).unwrap();
        assert!(
            g >= lo_p - 1e-3 && g <= hi_p + 1e-3 && v >= lo_p - 1e-6 && v <= hi_p + 1e-6,
            "{code} at {la},{lo}: ours {v}, GDAL {g}, cell posts {lo_p}..{hi_p}"
        );
        worst = worst.max((v - g).abs() / (hi_p - lo_p).max(1e-9));
        compared += 1;
    }
    assert!(compared >= 140, "{code}: only {compared} of 150 compared");

    // Coordinates: post positions through gdaltransform.
    let ixs: Vec<[f64; 2]> = (0..60)
        .map(|_| {
            [
                rng.random_range(0.0..(t.grid.cols - 1) as f64),
                rng.random_range(0.0..(t.grid.rows - 1) as f64),
            ]
        })
        .collect();
    let input: String = ixs
        .iter()
        .map(|&ix| {
            let [x, y] = t.native_of_index(ix);
            format!("{x:.6} {y:.6}\n")
        })
        .collect();
    let geo = gdal(
        "gdaltransform",
        &["-s_srs", code, "-t_srs", "EPSG:4326", "-output_xy"],
        &input,
    );
    let mut worst_deg = 0.0f64;
    for (ix, line) in ixs.iter().zip(&geo) {
        let f: Vec<f64> = line
            .split_whitespace()
            .map(|v| v.parse().unwrap())
            .collect();
        let [x, y] = t.native_of_index(*ix);
        let (x, y) = (
            format!("{x:.6}").parse().unwrap(),
            format!("{y:.6}").parse().unwrap(),
        );
        let ProjCrsOf(p) = ProjCrsOf::of(t);
        let (la, lo) = p.inverse(x, y);
        let d = (la - f[1]).abs().max((lo - f[0]).abs());
        worst_deg = worst_deg.max(d);
    }
    assert!(
        worst_deg < 1e-6,
        "{code}: coordinates differ from gdaltransform by {worst_deg:e} deg"
    );
    // Round trip lat/lon -> CRS -> lat/lon within 1 mm.
    let ProjCrsOf(p) = ProjCrsOf::of(t);
    let mut worst_mm = 0.0f64;
    for _ in 0..200 {
        let lat = src_ext.south + h * rng.random_range(0.1..0.9);
        let lon = src_ext.west + w * rng.random_range(0.1..0.9);
        let (x, y) = p.forward(lat, lon);
        let (la, lo) = p.inverse(x, y);
        let d = ((la - lat) * 111_320.0).hypot((lo - lon) * 111_320.0 * lat.to_radians().cos());
        worst_mm = worst_mm.max(d * 1e3);
    }
    // 1 mm for every CRS, +towgs84 shifts included (done exactly by ProjCrs).
    let limit_mm = 1.0;
    assert!(
        worst_mm < limit_mm,
        "{code}: round trip off by {worst_mm} mm (limit {limit_mm} mm)"
    );
    eprintln!(
        "{code} (fast mapping: {}): {compared} heights within the cell range (worst {:.0}% of it), coordinates within {worst_deg:.1e} deg of gdaltransform, round trip {worst_mm:.3} mm",
        t.has_fast_mapping(),
        100.0 * worst
    );
}

/// GeoKeys of a GeoTIFF, read with the `tiff` crate directly: `(id, value)` of the SHORT keys.
fn short_geokeys(path: &Path) -> Vec<(u16, u16)> {
    let f = std::fs::File::open(path).unwrap();
    let mut dec = tiff::decoder::Decoder::new(std::io::BufReader::new(f)).unwrap();
    let dir = dec
        .get_tag_u16_vec(tiff::tags::Tag::GeoKeyDirectoryTag)
        .unwrap();
    dir[4..]
        .chunks_exact(4)
        .filter(|e| e[1] == 0)
        .map(|e| (e[0], e[3]))
        .collect()
}

/// Issue 17.2: a CRS given by its parameters. `gdalwarp -t_srs '+proj=...'` with parameters
/// that match no EPSG entry writes user-defined GeoKeys (ProjectedCSTypeGeoKey 32767 and the
/// method in ProjCoordTransGeoKey, checked here on the file); terraplan builds the proj string
/// from the keys, and its heights and coordinates are compared with GDAL's as for the EPSG
/// codes. An unsupported method is refused naming the key and the method.
#[test]
fn user_defined_geokeys_agree_with_gdal() {
    if !gdal_or_skip("user_defined_geokeys_agree_with_gdal") {
        return;
    }
    let Some(hgt) = support::shared_or_skip("user_defined_geokeys", "dem/N44W072.hgt") else {
        return;
    };
    let dir = support::tempdir();
    // Real SRTM posts moved to 70N for the polar projections (as in `sources`).
    let arctic = dir.path().join("N70E020.hgt");
    std::fs::copy(&hgt, &arctic).unwrap();
    let cases: [(&Path, &str, u16, &str); 10] = [
        (&hgt, "lcc2", 8, "+proj=lcc +lat_1=44.2 +lat_2=45.1 +lat_0=44 +lon_0=-71.6 +x_0=500000 +y_0=200000 +ellps=GRS80 +towgs84=0,0,0 +units=m"),
        (&hgt, "lcc1", 9, "+proj=lcc +lat_1=44.5 +lat_0=44.5 +lon_0=-71.6 +k_0=0.9999 +x_0=300000 +y_0=100000 +datum=WGS84 +units=m"),
        (&hgt, "aea-usft", 11, "+proj=aea +lat_1=43 +lat_2=46 +lat_0=40 +lon_0=-72 +x_0=1000 +y_0=2000 +datum=NAD83 +units=us-ft"),
        (&hgt, "tmerc-towgs84", 1, "+proj=tmerc +lat_0=44 +lon_0=-71.3 +k=0.99995 +x_0=150000 +y_0=-4000000 +ellps=intl +towgs84=-87,-98,-121 +units=m"),
        (&hgt, "tmerc-bessel", 1, "+proj=tmerc +lat_0=0 +lon_0=-71.5 +k=0.9996 +x_0=500000 +y_0=0 +ellps=bessel +units=m"),
        (&hgt, "merc", 7, "+proj=merc +lon_0=-70 +k=1 +x_0=100 +y_0=0 +datum=WGS84 +units=m"),
        (&hgt, "laea", 10, "+proj=laea +lat_0=44.5 +lon_0=-71.5 +x_0=10000 +y_0=20000 +datum=WGS84 +units=m"),
        (&arctic, "stere-ts", 15, "+proj=stere +lat_0=90 +lat_ts=71 +lon_0=15 +x_0=0 +y_0=0 +datum=WGS84 +units=m"),
        (&arctic, "stere-k", 15, "+proj=stere +lat_0=90 +lon_0=20 +k=0.994 +x_0=2000000 +y_0=2000000 +datum=WGS84 +units=m"),
        (&hgt, "sterea", 16, "+proj=sterea +lat_0=44.5 +lon_0=-71.5 +k=0.9999 +x_0=0 +y_0=0 +datum=WGS84 +units=m"),
    ];
    let mut rng = rand_pcg::Pcg64::seed_from_u64(172);
    for (src, label, ct, srs) in cases {
        let src_ext = TileSet::open_path(src).unwrap().extent();
        let out = dir.path().join(format!("{label}.tif"));
        let st = Command::new("gdalwarp")
            .args([
                "-q",
                "-overwrite",
                "-t_srs",
                srs,
                "-r",
                "bilinear",
                "-ot",
                "Float32",
            ])
            .arg(src)
            .arg(&out)
            .status()
            .unwrap();
        assert!(st.success(), "gdalwarp {srs}");
        let keys = short_geokeys(&out);
        assert!(
            keys.contains(&(3072, 32767)) && keys.contains(&(3075, ct)),
            "{label}: GDAL did not write user-defined keys with ProjCoordTransGeoKey {ct}: {keys:?}"
        );
        let set = TileSet::open_path(&out).unwrap_or_else(|e| panic!("{label}: {e}"));
        let t = &set.tiles()[0];
        assert!(
            matches!(t.crs, terraplan::dem::Crs::Proj(ref p) if p.code == ProjCrs::USER_DEFINED),
            "{label}: {:?}",
            t.crs
        );
        assert!(t.detail.contains("user-defined"), "{label}: {}", t.detail);
        eprintln!("{label}: {} -> {:?}", srs, t.crs);
        agrees_with_gdal(&out, &src_ext, srs, &mut rng);
    }

    // An unsupported method (Cassini-Soldner, ProjCoordTransGeoKey 18) is refused by name.
    let out = dir.path().join("cass.tif");
    let st = Command::new("gdalwarp")
        .args([
            "-q",
            "-overwrite",
            "-t_srs",
            "+proj=cass +lat_0=44.5 +lon_0=-71.5 +x_0=0 +y_0=0 +datum=WGS84 +units=m",
            "-ot",
            "Float32",
        ])
        .arg(&hgt)
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    assert!(short_geokeys(&out).contains(&(3075, 18)));
    let o = support::run(&["dem", "info", &out.display().to_string()]);
    assert_eq!(o.status.code(), Some(3), "{}", support::stdout(&o));
    let err = support::stderr(&o);
    assert!(
        err.contains(&out.display().to_string())
            && err.contains("ProjCoordTransGeoKey 18 (Cassini-Soldner)")
            && err.contains("supported user-defined methods"),
        "{err}"
    );
}

/// The ProjCrs of a tile read through proj4rs.
struct ProjCrsOf(std::sync::Arc<ProjCrs>);

impl ProjCrsOf {
    fn of(t: &terraplan::dem::Tile) -> Self {
        match &t.crs {
            terraplan::dem::Crs::Proj(p) => ProjCrsOf(p.clone()),
            c => panic!("not a proj4rs CRS: {c:?}"),
        }
    }
}

/// lat/lon -> CRS -> lat/lon within 1 mm, for every code of the GDAL test and more, at
/// points of each code's area.
#[test]
fn proj_round_trip_within_a_millimetre() {
    let cases: [(u16, f64, f64); 16] = [
        (3857, 40.3, -105.7),
        (26913, 40.3, -105.7),
        (5070, 40.3, -105.7),
        (2232, 39.5, -105.0),
        (26919, 44.5, -71.5),
        (2056, 46.5, 7.5),
        (25832, 46.5, 7.5),
        (25833, 52.5, 13.4),
        (3035, 46.5, 7.5),
        (3413, 70.5, 20.5),
        (3031, -75.0, 100.0),
        (25834, 70.5, 20.5),
        (27700, 52.5, -1.5),
        (2154, 46.5, 2.5),
        (7855, -37.8, 145.0),
        (4269, 40.3, -105.7),
    ];
    let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
    let mut report = Vec::new();
    for (code, lat0, lon0) in cases {
        let p = ProjCrs::from_epsg(code).unwrap_or_else(|e| panic!("{e}"));
        let mut worst = 0.0f64;
        for _ in 0..200 {
            let lat = lat0 + rng.random_range(-0.5..0.5);
            let lon = lon0 + rng.random_range(-0.5..0.5);
            let (x, y) = p.forward(lat, lon);
            let (la, lo) = p.inverse(x, y);
            let d = ((la - lat) * 111_320.0).hypot((lo - lon) * 111_320.0 * lat.to_radians().cos());
            worst = worst.max(d);
        }
        // 1 mm for every code, those with a +towgs84 shift included.
        let limit = 1e-3;
        report.push(format!(
            "EPSG:{code} {:.3} mm (limit {} mm)",
            worst * 1e3,
            limit * 1e3
        ));
        assert!(
            worst < limit,
            "EPSG:{code}: round trip off by {worst} m: {report:?}"
        );
    }
    eprintln!("round trips: {}", report.join(", "));
}
