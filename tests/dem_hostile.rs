//! Hostile DEM files (issue 14): memory bombs refused from the header, impossible positions,
//! random bytes, all-void tiles, overlapping tiles that disagree; and byte-level fuzzing of the
//! three readers (no panic, memory bounded by the post limit).
//!
//! The fuzz tests run `TERRAPLAN_FUZZ_CASES` cases each (default 32); for a longer run:
//! `TERRAPLAN_FUZZ_CASES=5000 cargo test --release --test integration dem_hostile::fuzz`.

use std::io::Write;
use std::path::{Path, PathBuf};

use proptest::prelude::*;
use terraplan::dem::{geotiff, srtm, usgs, Tile, TileSet};
use tiff::encoder::{colortype, compression, TiffEncoder};
use tiff::tags::Tag;

use crate::support;

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// A value of a hand-written TIFF tag.
enum V {
    S(Vec<u16>),
    L(Vec<u32>),
    D(Vec<f64>),
}

impl V {
    fn bytes(&self) -> (u16, u32, Vec<u8>) {
        match self {
            V::S(v) => (
                3,
                v.len() as u32,
                v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            ),
            V::L(v) => (
                4,
                v.len() as u32,
                v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            ),
            V::D(v) => (
                12,
                v.len() as u32,
                v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            ),
        }
    }
}

/// A little-endian GeoTIFF written by hand: `height` rows in strips of `rows_per_strip`, every
/// strip's offset pointing at the same `strip` bytes (so a huge raster costs one strip on disk,
/// as a deflate bomb does).
#[allow(clippy::too_many_arguments)]
fn hand_tiff(
    width: u32,
    height: u32,
    bits: u16,
    sample_format: u16,
    compression: u16,
    rows_per_strip: u32,
    strip: &[u8],
    tie: [f64; 6],
    scale: [f64; 3],
    keys: &[u16],
) -> Vec<u8> {
    let strips = height.div_ceil(rows_per_strip) as usize;
    let mut out = b"II*\0".to_vec();
    let ifd_at = (8 + strip.len()).next_multiple_of(2) as u32;
    out.extend_from_slice(&ifd_at.to_le_bytes());
    out.extend_from_slice(strip);
    out.resize(ifd_at as usize, 0);
    let tags: Vec<(u16, V)> = vec![
        (256, V::L(vec![width])),
        (257, V::L(vec![height])),
        (258, V::S(vec![bits])),
        (259, V::S(vec![compression])),
        (262, V::S(vec![1])),
        (273, V::L(vec![8; strips])),
        (277, V::S(vec![1])),
        (278, V::L(vec![rows_per_strip])),
        (279, V::L(vec![strip.len() as u32; strips])),
        (284, V::S(vec![1])),
        (339, V::S(vec![sample_format])),
        (33550, V::D(scale.to_vec())),
        (33922, V::D(tie.to_vec())),
        (34735, V::S(keys.to_vec())),
    ];
    let mut ext_at = ifd_at as usize + 2 + 12 * tags.len() + 4;
    let mut ext = Vec::new();
    out.extend_from_slice(&(tags.len() as u16).to_le_bytes());
    for (tag, v) in &tags {
        let (ty, count, b) = v.bytes();
        out.extend_from_slice(&tag.to_le_bytes());
        out.extend_from_slice(&ty.to_le_bytes());
        out.extend_from_slice(&count.to_le_bytes());
        if b.len() <= 4 {
            let mut inline = b.clone();
            inline.resize(4, 0);
            out.extend_from_slice(&inline);
        } else {
            out.extend_from_slice(&(ext_at as u32).to_le_bytes());
            ext.extend_from_slice(&b);
            ext_at += b.len();
            if ext_at % 2 == 1 {
                ext.push(0);
                ext_at += 1;
            }
        }
    }
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&ext);
    out
}

fn deflate(data: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::best());
    e.write_all(data).unwrap();
    e.finish().unwrap()
}

/// GeoKeys: geographic WGS84, PixelIsArea.
const GEO_KEYS: [u16; 16] = [1, 1, 0, 3, 1024, 0, 1, 2, 1025, 0, 1, 1, 2048, 0, 1, 4326];

fn assert_refused(out: &std::process::Output, file: &Path, says: &[&str]) {
    let err = support::stderr(out);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(
        err.contains(&s(file)),
        "{err} should name {}",
        file.display()
    );
    for w in says {
        assert!(err.contains(w), "{err} should say {w:?}");
    }
}

/// The hand-written TIFF writer is right: a small uint8 deflate tile reads back exactly.
#[test]
fn hand_written_uint8_deflate_geotiff_reads_back() {
    let dir = support::tempdir();
    let p = dir.path().join("small.tif");
    // 64 x 64 posts in strips of 16 rows, all strips the same bytes: row r of a strip = 100 + r.
    let strip: Vec<u8> = (0..16u8).flat_map(|r| [100 + r; 64]).collect();
    let bytes = hand_tiff(
        64,
        64,
        8,
        1,
        8,
        16,
        &deflate(&strip),
        [0.0, 0.0, 0.0, 10.0, 50.0, 0.0],
        [0.01, 0.01, 0.0],
        &GEO_KEYS,
    );
    std::fs::write(&p, bytes).unwrap();
    let set = TileSet::open_path(&p).unwrap();
    let t = &set.tiles()[0];
    assert_eq!((t.grid.rows, t.grid.cols), (64, 64));
    assert!(t.detail.starts_with("uint8"), "{}", t.detail);
    for r in [0usize, 5, 17, 63] {
        assert_eq!(t.post(r, 3), Some(100.0 + (r % 16) as f64));
    }
}

/// Issue 14.6: a small uint8 deflate GeoTIFF claiming 30000 x 30000 posts (900 MB as uint8,
/// 3.6 GB as float32; under the decoder's own 1 GiB limit) is refused from its header.
#[test]
fn geotiff_deflate_bomb_is_refused_before_decoding() {
    let dir = support::tempdir();
    let p = dir.path().join("bomb.tif");
    let strip = deflate(&vec![100u8; 30_000 * 256]);
    let bytes = hand_tiff(
        30_000,
        30_000,
        8,
        1,
        8,
        256,
        &strip,
        [0.0, 0.0, 0.0, 10.0, 50.0, 0.0],
        [1e-5, 1e-5, 0.0],
        &GEO_KEYS,
    );
    assert!(bytes.len() < 200_000, "{} bytes on disk", bytes.len());
    std::fs::write(&p, bytes).unwrap();
    let out = support::run(&["dem", "info", &s(&p)]);
    assert_refused(
        &out,
        &p,
        &[
            "900000000 posts",
            "limit of 100000000",
            "TERRAPLAN_MAX_DEM_CELLS",
        ],
    );
    // The library says the same.
    let e = TileSet::open_path(&p).unwrap_err().to_string();
    assert!(e.contains("limit"), "{e}");
}

/// The limit can be lowered (and so raised) by flag and by environment; 0 is a usage error.
#[test]
fn max_dem_cells_flag_and_environment() {
    let tile = support::bundled_tile();
    let t = s(&tile);
    let out = support::run(&["dem", "info", &t, "--max-dem-cells", "1000"]);
    assert_refused(&out, &tile, &["28424 posts", "limit of 1000"]);
    let out = support::run(&[
        "dem",
        "sample",
        &t,
        "--at",
        "40.3,-105.7",
        "--max-dem-cells",
        "28424",
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", support::stderr(&out));
    let out = std::process::Command::new(support::bin())
        .args(["dem", "info", &t])
        .env("TERRAPLAN_MAX_DEM_CELLS", "1000")
        .output()
        .unwrap();
    assert_refused(&out, &tile, &["limit of 1000"]);
    let out = support::run(&["dem", "info", &t, "--max-dem-cells", "0"]);
    assert_eq!(out.status.code(), Some(2), "{}", support::stderr(&out));
}

/// One 1024-byte USGS DEM record with fields written right-justified at their byte ranges.
fn record(fields: &[(usize, usize, String)]) -> Vec<u8> {
    let mut b = vec![b' '; 1024];
    for (from, to, v) in fields {
        let w = to - from;
        assert!(v.len() <= w);
        b[to - v.len()..*to].copy_from_slice(v.as_bytes());
    }
    b
}

/// A USGS DEM, UTM zone 10, metres, 30 m posts; profile `c` starts at northing `y(c)`.
fn usgs_dem(nprof: usize, posts: usize, y: impl Fn(usize) -> f64) -> Vec<u8> {
    let mut out = record(&[
        (0, 40, "SYNTHETIC".to_string()),
        (156, 162, "1".into()),
        (162, 168, "10".into()),
        (528, 534, "2".into()),
        (534, 540, "2".into()),
        (816, 828, "30.0".into()),
        (828, 840, "30.0".into()),
        (840, 852, "1.0".into()),
        (858, 864, nprof.to_string()),
    ]);
    assert!(posts <= 146);
    for c in 0..nprof {
        let mut f = vec![
            (12, 18, posts.to_string()),
            (24, 48, format!("{:.1}", 500_000.0 + 30.0 * c as f64)),
            (48, 72, format!("{:.1}", y(c))),
            (72, 96, "0.0".into()),
        ];
        for i in 0..posts {
            f.push((144 + 6 * i, 150 + 6 * i, (100 + i + c).to_string()));
        }
        out.extend(record(&f));
    }
    out
}

/// Issue 14.6: a 410 KB USGS DEM whose profiles' northings span a million rows is refused
/// before the grid is allocated; the same writer's sane file reads.
#[test]
fn usgs_dem_with_far_apart_profiles_is_refused() {
    let dir = support::tempdir();
    let ok = dir.path().join("ok.dem");
    std::fs::write(&ok, usgs_dem(3, 4, |_| 4_000_000.0)).unwrap();
    let set = TileSet::open_path(&ok).unwrap();
    let t = &set.tiles()[0];
    assert_eq!((t.grid.rows, t.grid.cols), (4, 3));
    assert_eq!(t.post(3, 0), Some(100.0));
    assert_eq!(t.post(0, 2), Some(105.0));

    let bomb = dir.path().join("bomb.dem");
    let bytes = usgs_dem(400, 2, |c| {
        4_000_000.0 + if c % 2 == 1 { 999_998.0 * 30.0 } else { 0.0 }
    });
    assert!(bytes.len() < 420_000);
    std::fs::write(&bomb, bytes).unwrap();
    let out = support::run(&["dem", "info", &s(&bomb)]);
    assert_refused(&out, &bomb, &["400000000 posts", "limit of 100000000"]);
}

#[allow(clippy::too_many_arguments)]
fn write_i16_tif(
    path: &Path,
    w: u32,
    h: u32,
    data: &[i16],
    tie: [f64; 6],
    scale: [f64; 3],
    keys: &[u16],
    nodata: Option<&str>,
) {
    let f = std::fs::File::create(path).unwrap();
    let mut enc = TiffEncoder::new(f).unwrap();
    let mut img = enc
        .new_image_with_compression::<colortype::GrayI16, _>(w, h, compression::Deflate::default())
        .unwrap();
    {
        let d = img.encoder();
        d.write_tag(Tag::ModelPixelScaleTag, &scale[..]).unwrap();
        d.write_tag(Tag::ModelTiepointTag, &tie[..]).unwrap();
        d.write_tag(Tag::GeoKeyDirectoryTag, keys).unwrap();
        if let Some(n) = nodata {
            d.write_tag(Tag::GdalNodata, n).unwrap();
        }
    }
    img.write_data(data).unwrap();
}

/// Issue 14.11: impossible positions are refused naming the file; so are random bytes with an
/// SRTM name and size, and a tile that is all voids.
#[test]
fn impossible_positions_random_bytes_and_all_voids_are_refused() {
    let dir = support::tempdir();
    let d = dir.path();
    let posts = [100i16; 16];
    // Latitude 99.6 .. 100.
    let p = d.join("lat100.tif");
    write_i16_tif(
        &p,
        4,
        4,
        &posts,
        [0.0, 0.0, 0.0, 10.0, 100.0, 0.0],
        [0.1, 0.1, 0.0],
        &GEO_KEYS,
        None,
    );
    assert_refused(
        &support::run(&["dem", "info", &s(&p)]),
        &p,
        &["impossible position", "latitude 99.95"],
    );
    // Longitude 500.
    let p = d.join("lon500.tif");
    write_i16_tif(
        &p,
        4,
        4,
        &posts,
        [0.0, 0.0, 0.0, 500.0, 40.0, 0.0],
        [0.1, 0.1, 0.0],
        &GEO_KEYS,
        None,
    );
    assert_refused(
        &support::run(&["dem", "info", &s(&p)]),
        &p,
        &["impossible position", "longitude 500.05"],
    );
    // UTM 33N with an easting of 50,000 km.
    let p = d.join("utm.tif");
    let utm_keys = [1, 1, 0, 2, 1024, 0, 1, 1, 3072, 0, 1, 32633];
    write_i16_tif(
        &p,
        4,
        4,
        &posts,
        [0.0, 0.0, 0.0, 5e7, 5e6, 0.0],
        [30.0, 30.0, 0.0],
        &utm_keys,
        None,
    );
    assert_refused(
        &support::run(&["dem", "info", &s(&p)]),
        &p,
        &["impossible position"],
    );
    // N44E180.hgt: east of the antimeridian.
    let p = d.join("N44E180.hgt");
    srtm::write(&p, &vec![100i16; 1201 * 1201]).unwrap();
    assert_refused(
        &support::run(&["dem", "info", &s(&p)]),
        &p,
        &["impossible tile", "longitude 180..181"],
    );
    // Random bytes of an SRTM3 size.
    use rand::{Rng, SeedableRng};
    let mut rng = rand_pcg::Pcg64::seed_from_u64(14);
    let mut junk = vec![0u8; 2_884_802];
    rng.fill(&mut junk[..]);
    let p = d.join("N10E010.hgt");
    std::fs::write(&p, &junk).unwrap();
    assert_refused(
        &support::run(&["dem", "info", &s(&p)]),
        &p,
        &[
            "outside the plausible ground heights -500..9000 m",
            "not an elevation model",
        ],
    );
    // All voids.
    let p = d.join("void.tif");
    write_i16_tif(
        &p,
        4,
        4,
        &[-9999; 16],
        [0.0, 0.0, 0.0, 10.0, 40.0, 0.0],
        [0.1, 0.1, 0.0],
        &GEO_KEYS,
        Some("-9999"),
    );
    assert_refused(
        &support::run(&["dem", "info", &s(&p)]),
        &p,
        &["all 16 posts are voids"],
    );
}

/// Issue 14.11: `dem info` prints the real range of valid posts and the void count (never
/// -inf .. inf); a few implausible posts are read, and said, on stderr and in `dem info`.
#[test]
fn dem_info_prints_valid_range_voids_and_notes() {
    let dir = support::tempdir();
    let p = dir.path().join("voids.tif");
    let mut posts: Vec<i16> = (0..256).map(|i| 100 + (i % 16) as i16).collect();
    posts[5] = -9999;
    posts[77] = -9999;
    write_i16_tif(
        &p,
        16,
        16,
        &posts,
        [0.0, 0.0, 0.0, 10.0, 40.0, 0.0],
        [0.01, 0.01, 0.0],
        &GEO_KEYS,
        Some("-9999"),
    );
    let out = support::run(&["dem", "info", &s(&p)]);
    let text = support::stdout(&out);
    assert_eq!(out.status.code(), Some(0), "{}", support::stderr(&out));
    assert!(text.contains("elevation:  100.0 .. 115.0 m"), "{text}");
    assert!(text.contains("voids:      2"), "{text}");
    assert!(!text.contains("inf"), "{text}");
    assert!(
        support::stderr(&out).is_empty(),
        "{}",
        support::stderr(&out)
    );

    let p = dir.path().join("spike.tif");
    posts[200] = 20_000;
    write_i16_tif(
        &p,
        16,
        16,
        &posts,
        [0.0, 0.0, 0.0, 10.0, 40.0, 0.0],
        [0.01, 0.01, 0.0],
        &GEO_KEYS,
        Some("-9999"),
    );
    let out = support::run(&["dem", "info", &s(&p)]);
    assert_eq!(out.status.code(), Some(0), "{}", support::stderr(&out));
    let err = support::stderr(&out);
    assert!(
        err.starts_with("warning: ")
            && err.contains("1 of 254 valid posts")
            && err.contains(&s(&p)),
        "{err}"
    );
    assert!(
        support::stdout(&out).contains("note: "),
        "{}",
        support::stdout(&out)
    );
    let out = support::run(&["dem", "info", "--json", &s(&p)]);
    let v: serde_json::Value = serde_json::from_str(&support::stdout(&out)).unwrap();
    assert_eq!(v["notes"].as_array().unwrap().len(), 1, "{v}");
    assert_eq!(v["tiles"][0]["max_m"], 20000.0);
}

/// Issue 14.11: overlapping tiles that agree are silent; tiles that disagree are used (the
/// first listed gives the heights) and said on stderr, in `dem info` and its JSON.
#[test]
fn overlapping_tiles_that_disagree_are_reported() {
    let dir = support::tempdir();
    let d = dir.path();
    let lattice = |r: usize, c: usize| (1000 + 10 * r + c) as i16;
    let tile = |name: &str, c0: usize, add: i16| -> PathBuf {
        let p = d.join(name);
        let posts: Vec<i16> = (0..64).map(|i| lattice(i / 8, c0 + i % 8) + add).collect();
        let tie = [0.0, 0.0, 0.0, 10.0 + c0 as f64 * 0.01, 40.08, 0.0];
        write_i16_tif(&p, 8, 8, &posts, tie, [0.01, 0.01, 0.0], &GEO_KEYS, None);
        p
    };
    let a = tile("a.tif", 0, 0);
    let same = tile("b_same.tif", 4, 0);
    let other = tile("c_other.tif", 4, 100);
    let out = support::run(&["dem", "info", &s(&a), &s(&same)]);
    assert_eq!(out.status.code(), Some(0));
    assert!(
        support::stderr(&out).is_empty(),
        "{}",
        support::stderr(&out)
    );
    assert!(!support::stdout(&out).contains("note:"));

    let out = support::run(&["dem", "info", &s(&a), &s(&other)]);
    assert_eq!(out.status.code(), Some(0));
    let err = support::stderr(&out);
    assert!(
        err.starts_with("warning: ")
            && err.contains(&s(&a))
            && err.contains(&s(&other))
            && err.contains("disagree")
            && err.contains("by up to 100.0 m"),
        "{err}"
    );
    assert!(support::stdout(&out).contains("note: "));
    // The first listed gives the heights in the overlap.
    let set = TileSet::open(&[a.clone(), other.clone()]).unwrap();
    assert_eq!(set.notes().len(), 1);
    let v = set.elevation(40.08 - 0.005 - 0.02, 10.005 + 0.05).unwrap();
    assert!((v - f64::from(lattice(2, 5))).abs() < 1e-9, "{v}");
}

fn fuzz_cases() -> u32 {
    std::env::var("TERRAPLAN_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(32)
}

/// Read `bytes` as `name` with one reader and the tile checks, under a 4-million-post limit
/// on this thread: an error must name the file; a tile must answer queries.
fn read_fuzzed(name: &str, bytes: &[u8]) -> Result<(), TestCaseError> {
    let path = Path::new(name);
    let tile = terraplan::dem::with_max_cells(4_000_000, || {
        match path.extension().and_then(|e| e.to_str()) {
            Some("hgt") => srtm::from_bytes(path, bytes, bytes.len() as u64),
            Some("dem") => usgs::from_bytes(path, bytes),
            _ => geotiff::from_reader(path, std::io::Cursor::new(bytes)),
        }
        .and_then(Tile::validate)
    });
    match tile {
        Ok(t) => {
            let e = t.extent();
            let (lat, lon) = e.centre();
            let _ = t.elevation(lat, lon);
            let set = TileSet::from_tiles(vec![t]);
            let _ = set.max_along((e.south, e.west), (e.north, e.east));
        }
        Err(e) => prop_assert!(e.to_string().starts_with(name), "{e}"),
    }
    Ok(())
}

/// Mutate `src`: set bytes (mostly in the first `head` bytes, where the headers are), then
/// maybe truncate.
fn mutate(src: &[u8], head: usize, edits: &[(usize, u8, bool)], cut: Option<usize>) -> Vec<u8> {
    let mut b = src.to_vec();
    for &(i, v, in_head) in edits {
        let n = if in_head { head.min(b.len()) } else { b.len() };
        b[i % n] = v;
    }
    if let Some(c) = cut {
        b.truncate(c % (src.len() + 1));
    }
    b
}

fn real_or(rel: &str, fallback: impl FnOnce() -> Vec<u8>) -> Vec<u8> {
    support::shared_dir()
        .map(|d| d.join(rel))
        .filter(|p| p.exists())
        .map(|p| std::fs::read(p).unwrap())
        .unwrap_or_else(fallback)
}

fn edits() -> impl Strategy<Value = Vec<(usize, u8, bool)>> {
    proptest::collection::vec(
        (any::<usize>(), any::<u8>(), proptest::bool::weighted(0.8)),
        0..24,
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(fuzz_cases()))]

    #[test]
    fn fuzz_geotiff_reader(e in edits(), cut in proptest::option::weighted(0.3, any::<usize>())) {
        static SRC: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
        let src = SRC.get_or_init(|| std::fs::read(support::bundled_tile()).unwrap());
        read_fuzzed("fuzz.tif", &mutate(src, 512, &e, cut))?;
    }

    #[test]
    fn fuzz_usgs_dem_reader(e in edits(), cut in proptest::option::weighted(0.3, any::<usize>())) {
        static SRC: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
        let src = SRC.get_or_init(|| real_or("dem/sanfranciscos.dem", || usgs_dem(20, 30, |c| 4_000_000.0 + 30.0 * (c % 3) as f64)));
        read_fuzzed("fuzz.dem", &mutate(src, 2048, &e, cut))?;
    }

    #[test]
    fn fuzz_hgt_reader(e in edits(), cut in proptest::option::weighted(0.2, any::<usize>())) {
        static SRC: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
        let src = SRC.get_or_init(|| real_or("dem/N44W072.hgt", || {
            (0..1201 * 1201).flat_map(|i: usize| ((i % 1201) as i16).to_be_bytes()).collect()
        }));
        read_fuzzed("N44W072.hgt", &mutate(src, 4096, &e, cut))?;
    }
}

/// Issue 17.3: `VerticalUnitsGeoKey` in US survey feet is converted to metres, and `dem info`
/// names the vertical datum the file states; an unknown unit is refused naming the key.
#[test]
fn vertical_units_and_datum_from_geokeys() {
    let dir = support::tempdir();
    let p = dir.path().join("usft.tif");
    let keys = [
        1, 1, 0, 5, 1024, 0, 1, 2, 1025, 0, 1, 1, 2048, 0, 1, 4326, 4096, 0, 1, 5703, 4099, 0, 1,
        9003,
    ];
    let posts: Vec<i16> = (0..16).map(|i| 3937 + i).collect();
    let tie = [0.0, 0.0, 0.0, 10.0, 40.0, 0.0];
    write_i16_tif(&p, 4, 4, &posts, tie, [0.1, 0.1, 0.0], &keys, None);
    let out = support::run(&["dem", "info", &s(&p)]);
    let text = support::stdout(&out);
    assert_eq!(out.status.code(), Some(0), "{}", support::stderr(&out));
    assert!(
        text.contains("heights: NAVD88 height (EPSG:5703) in US survey ft"),
        "{text}"
    );
    // The north-west post centre: 3937 US survey feet = 1200 m.
    let set = TileSet::open_path(&p).unwrap();
    let v = set.elevation(39.95, 10.05).unwrap();
    assert!((v - 1200.0).abs() < 1e-9, "{v}");
    let mut bad = keys;
    bad[23] = 9999;
    let p2 = dir.path().join("badunit.tif");
    write_i16_tif(&p2, 4, 4, &posts, tie, [0.1, 0.1, 0.0], &bad, None);
    assert_refused(
        &support::run(&["dem", "info", &s(&p2)]),
        &p2,
        &["VerticalUnitsGeoKey 9999"],
    );
}
