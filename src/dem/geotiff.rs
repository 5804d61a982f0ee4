//! GeoTIFF reader (decoding by the `tiff` crate).
//!
//! # Georeferencing rules
//! * One band of `int16`, `uint16` or `float32` (also `uint8`, `int32`, `float64`, converted);
//!   any compression/predictor the `tiff` crate decodes (none, LZW, deflate, PackBits;
//!   horizontal and floating-point predictors), in strips or in tiles (the layout of
//!   Cloud-Optimised GeoTIFFs; tested with files written by Python's `tifffile`). Only the
//!   first image is read: overviews are ignored.
//! * Position from `ModelTiepointTag` + `ModelPixelScaleTag` (or a non-rotated
//!   `ModelTransformationTag`). `GTRasterTypeGeoKey` decides where a pixel's value sits:
//!   `PixelIsArea` (1, the default) = at the pixel centre, half a pixel in from the tie point's
//!   corner; `PixelIsPoint` (2) = at the tie point itself.
//! * CRS from the GeoKeys: geographic WGS84 (`GeographicTypeGeoKey` 4326, or user-defined with
//!   datum 6326), projected UTM on WGS84 (EPSG:326zz/327zz) or NAD27 (EPSG:267zz) by the
//!   crate's own transverse Mercator, any other EPSG code through proj4rs, and user-defined
//!   GeoKeys (32767) as described in [`user_defined`]. Anything else is refused with an error
//!   naming the CRS and the key.
//! * `GDAL_NODATA` (tag 42113) marks voids; float NaN is always a void.

use std::path::Path;

use tiff::decoder::{Decoder, DecodingResult, Limits};
use tiff::tags::Tag;

mod user_defined;

use super::grid::{Grid, Samples};
use super::tileset::ProjCrs;
use super::{Crs, DemError, Format, Tile};
use crate::geodesy::Datum;

/// GeoKey ids used here.
mod key {
    pub const MODEL_TYPE: u16 = 1024;
    pub const RASTER_TYPE: u16 = 1025;
    pub const GEOGRAPHIC_TYPE: u16 = 2048;
    pub const GEOG_DATUM: u16 = 2050;
    pub const PROJECTED_CS_TYPE: u16 = 3072;
    pub const PROJ_COORD_TRANS: u16 = 3075;
    pub const VERTICAL_CS_TYPE: u16 = 4096;
    pub const VERTICAL_DATUM: u16 = 4098;
    pub const VERTICAL_UNITS: u16 = 4099;
}

/// A vertical CRS or datum code for people (the ones DEM products use).
fn vertical_name(code: u16) -> String {
    let name = match code {
        5773 => "EGM96 height",
        3855 => "EGM2008 height",
        5703 => "NAVD88 height",
        5701 => "ODN height",
        5714 => "MSL height",
        5171 => "EGM96 geoid",
        1027 => "EGM2008 geoid",
        5103 => "NAVD88",
        4326 | 4979 | 6326 | 7030 => "WGS84 ellipsoidal height",
        _ => "",
    };
    if name.is_empty() {
        format!("EPSG:{code}")
    } else {
        format!("{name} (EPSG:{code})")
    }
}

/// A Copernicus DEM tile's name (`Copernicus_DSM_COG_10_N44_00_W072_00_DEM.tif`, GLO-30;
/// `..._COG_30_...`, GLO-90): `(arc-seconds, south latitude, west longitude)` of the 1-degree
/// cell it names.
pub fn copernicus_name(path: &Path) -> Option<(u32, i32, i32)> {
    let name = path.file_name()?.to_str()?;
    let rest = name.strip_prefix("Copernicus_DSM_")?;
    let rest = rest.strip_prefix("COG_").unwrap_or(rest);
    let parts: Vec<&str> = rest.split('_').collect();
    let [res, lat, "00", lon, "00", tail] = parts.as_slice() else {
        return None;
    };
    if !tail.to_ascii_uppercase().starts_with("DEM") {
        return None;
    }
    let arcsec = match *res {
        "10" => 1,
        "30" => 3,
        _ => return None,
    };
    let signed = |s: &str, pos: char, neg: char, digits: usize| -> Option<i32> {
        let (h, d) = s.split_at_checked(1)?;
        if d.len() != digits || !d.bytes().all(|b| b.is_ascii_digit()) {
            return None;
        }
        let v: i32 = d.parse().ok()?;
        match h.chars().next()? {
            c if c == pos => Some(v),
            c if c == neg => Some(-v),
            _ => None,
        }
    };
    let lat = signed(lat, 'N', 'S', 2)?;
    let lon = signed(lon, 'E', 'W', 3)?;
    ((-90..=89).contains(&lat) && (-180..=179).contains(&lon)).then_some((arcsec, lat, lon))
}

/// Read one GeoTIFF tile. A Copernicus DEM tile ([`copernicus_name`]) is said so in its
/// detail, with its heights' datum (EGM2008) when the file's keys state none; a tile whose
/// georeferencing is not the cell its name gives gets a note.
pub fn read(path: &Path) -> Result<Tile, DemError> {
    let file = std::fs::File::open(path).map_err(|e| DemError::io(path, e))?;
    let mut tile = from_reader(path, std::io::BufReader::new(file))?;
    if let Some((arcsec, lat, lon)) = copernicus_name(path) {
        let cell = format!(
            "{}{:02} {}{:03}",
            if lat < 0 { 'S' } else { 'N' },
            lat.abs(),
            if lon < 0 { 'W' } else { 'E' },
            lon.abs()
        );
        let heights = if tile.detail.contains("heights:") {
            String::new()
        } else {
            ", heights: EGM2008 (the Copernicus DEM's vertical datum)".to_string()
        };
        tile.detail = format!(
            "Copernicus DEM GLO-{} ({arcsec} arc-second) tile {cell}, {}{heights}",
            if arcsec == 1 { 30 } else { 90 },
            tile.detail
        );
        let e = tile.extent();
        let tol = 0.01; // degrees: a few posts of either product.
        let (la, lo) = (f64::from(lat), f64::from(lon));
        if !(e.south >= la - tol
            && e.north <= la + 1.0 + tol
            && e.west >= lo - tol
            && e.east <= lo + 1.0 + tol)
        {
            tile.notes.push(format!(
                "{}: the name says the Copernicus tile {cell} (lat {lat}..{}, lon {lon}..{}) but \
                 its georeferencing covers lat {:.4}..{:.4}, lon {:.4}..{:.4}; the georeferencing \
                 is used",
                path.display(),
                lat + 1,
                lon + 1,
                e.south,
                e.north,
                e.west,
                e.east
            ));
        }
    }
    Ok(tile)
}

/// Read a GeoTIFF tile from any seekable reader (`path` names it in errors).
///
/// Memory: the raster's size is checked against [`super::max_cells`] from the header, before
/// anything is decoded, and the decoder's own buffer limit is set to that many 8-byte samples,
/// so a small file claiming a huge raster (or a small sample type converted to float32) is an
/// error, not an out-of-memory abort.
pub fn from_reader<R: std::io::Read + std::io::Seek>(
    path: &Path,
    reader: R,
) -> Result<Tile, DemError> {
    let tiff_err = |e: tiff::TiffError| DemError::format(path, format!("not a readable TIFF: {e}"));
    let max = super::max_cells();
    let mut limits = Limits::default();
    limits.decoding_buffer_size = usize::try_from(max.saturating_mul(8)).unwrap_or(usize::MAX);
    let mut dec = Decoder::new(reader).map_err(tiff_err)?.with_limits(limits);
    let (width, height) = dec.dimensions().map_err(tiff_err)?;
    super::check_cells(path, u64::from(height), u64::from(width))?;
    let (cols, rows) = (width as usize, height as usize);
    if cols < 2 || rows < 2 {
        return Err(DemError::format(
            path,
            format!("raster {cols}x{rows} is too small (need at least 2x2 posts)"),
        ));
    }

    let scale = dec.find_tag(Tag::ModelPixelScaleTag).ok().flatten();
    let tie = dec.find_tag(Tag::ModelTiepointTag).ok().flatten();
    let transform = dec.find_tag(Tag::ModelTransformationTag).ok().flatten();
    // (x of raster (0,0), y of raster (0,0), dx, dy) in raster space (corner convention).
    let (x0, y0, dx, dy) = match (scale, tie, transform) {
        (Some(s), Some(t), _) => {
            let s = s.into_f64_vec().map_err(tiff_err)?;
            let t = t.into_f64_vec().map_err(tiff_err)?;
            if s.len() < 2 || t.len() < 6 {
                return Err(DemError::format(path, "malformed ModelPixelScaleTag/ModelTiepointTag"));
            }
            if t.len() > 6 {
                return Err(DemError::format(path, "several tie points (rubber-sheet georeferencing) are not supported"));
            }
            (t[3] - t[0] * s[0], t[4] + t[1] * s[1], s[0], s[1])
        }
        (_, _, Some(m)) => {
            let m = m.into_f64_vec().map_err(tiff_err)?;
            if m.len() < 16 {
                return Err(DemError::format(path, "malformed ModelTransformationTag"));
            }
            if m[1].abs() > 1e-12 || m[4].abs() > 1e-12 {
                return Err(DemError::format(path, "rotated ModelTransformationTag is not supported"));
            }
            (m[3], m[7], m[0], -m[5])
        }
        _ => {
            return Err(DemError::format(
                path,
                "TIFF without georeferencing (no ModelTiepointTag + ModelPixelScaleTag or ModelTransformationTag)",
            ))
        }
    };
    if !(dx.is_finite()
        && dy.is_finite()
        && dx > 0.0
        && dy > 0.0
        && x0.is_finite()
        && y0.is_finite())
    {
        return Err(DemError::format(
            path,
            format!("invalid pixel scale {dx} x {dy}"),
        ));
    }

    let dir = match dec.find_tag(Tag::GeoKeyDirectoryTag).ok().flatten() {
        Some(v) => v.into_u16_vec().map_err(tiff_err)?,
        None => {
            return Err(DemError::format(
                path,
                "no GeoKeyDirectoryTag: the CRS is unknown (refusing to guess)",
            ))
        }
    };
    let doubles = match dec.find_tag(Tag::GeoDoubleParamsTag).ok().flatten() {
        Some(v) => v.into_f64_vec().map_err(tiff_err)?,
        None => Vec::new(),
    };
    let keys = GeoKeys { dir, doubles };
    let geokey = |id: u16| keys.short(id);
    let (crs, crs_name) = crs_from_keys(path, &keys)?;
    let (unit_to_m, unit) = match geokey(key::VERTICAL_UNITS) {
        None | Some(9001) => (1.0, "m"),
        Some(9002) => (0.3048, "ft"),
        Some(9003) => (1200.0 / 3937.0, "US survey ft"),
        Some(9036) => (1000.0, "km"),
        Some(u) => {
            return Err(DemError::format(
                path,
                format!(
                    "VerticalUnitsGeoKey {u} is not supported (9001 metre, 9002 foot, 9003 US survey foot)"
                ),
            ))
        }
    };
    let vertical = geokey(key::VERTICAL_CS_TYPE)
        .filter(|&c| c != 32767 && c != 0)
        .or(geokey(key::VERTICAL_DATUM).filter(|&c| c != 32767 && c != 0))
        .map(vertical_name);
    let pixel_is_point = geokey(key::RASTER_TYPE) == Some(2);
    let off = if pixel_is_point { 0.0 } else { 0.5 };
    let left = x0 + off * dx;
    let top = y0 - off * dy;

    let nodata: Option<f64> = dec
        .find_tag(Tag::GdalNodata)
        .ok()
        .flatten()
        .and_then(|v| v.into_string().ok())
        .and_then(|s| s.trim().trim_end_matches('\0').trim().parse::<f64>().ok());

    let spp = dec
        .find_tag_unsigned::<u16>(Tag::SamplesPerPixel)
        .ok()
        .flatten()
        .unwrap_or(1);
    if spp != 1 {
        return Err(DemError::format(
            path,
            format!("{spp} samples per pixel; an elevation GeoTIFF has one band"),
        ));
    }
    let image = dec
        .read_image()
        .map_err(|e| DemError::format(path, format!("cannot decode raster: {e}")))?;
    let int_void = |lo: f64, hi: f64| nodata.filter(|v| v.fract() == 0.0 && *v >= lo && *v <= hi);
    let floats = |v: Vec<f32>| {
        let nd = nodata.map(|n| n as f32);
        Samples::F32 {
            data: v
                .into_iter()
                .map(|x| if Some(x) == nd { f32::NAN } else { x })
                .collect(),
        }
    };
    let (samples, type_name) = match image {
        DecodingResult::I16(data) => (
            Samples::I16 {
                data,
                void: int_void(-32768.0, 32767.0).map(|v| v as i16),
            },
            "int16",
        ),
        DecodingResult::U16(data) => (
            Samples::U16 {
                data,
                void: int_void(0.0, 65535.0).map(|v| v as u16),
            },
            "uint16",
        ),
        DecodingResult::F32(data) => (floats(data), "float32"),
        DecodingResult::U8(d) => (floats(d.into_iter().map(f32::from).collect()), "uint8"),
        DecodingResult::I32(d) => (floats(d.into_iter().map(|x| x as f32).collect()), "int32"),
        DecodingResult::F64(d) => (floats(d.into_iter().map(|x| x as f32).collect()), "float64"),
        _ => {
            return Err(DemError::format(
                path,
                "unsupported sample type (need int16, uint16 or float32)",
            ))
        }
    };
    let len = match &samples {
        Samples::I16 { data, .. } => data.len(),
        Samples::U16 { data, .. } => data.len(),
        Samples::F32 { data } => data.len(),
    };
    if len != rows * cols {
        return Err(DemError::format(
            path,
            format!("decoded {len} samples for a {cols}x{rows} raster"),
        ));
    }
    let mut tile = Tile::new(
        path,
        Format::GeoTiff,
        Grid {
            rows,
            cols,
            samples,
        },
        crs,
        [left, top],
        [dx, dy],
        unit_to_m,
        unit,
    );
    tile.detail = format!(
        "{type_name}, {}, {crs_name}{}",
        if pixel_is_point {
            "PixelIsPoint"
        } else {
            "PixelIsArea"
        },
        match vertical {
            Some(v) => format!(", heights: {v} in {unit}"),
            None if unit != "m" => format!(", heights in {unit}"),
            None => String::new(),
        }
    );
    Ok(tile)
}

/// The GeoKey directory (`GeoKeyDirectoryTag`) and its double parameters
/// (`GeoDoubleParamsTag`).
pub(crate) struct GeoKeys {
    dir: Vec<u16>,
    doubles: Vec<f64>,
}

impl GeoKeys {
    fn entry(&self, id: u16) -> Option<&[u16]> {
        self.dir.get(4..)?.chunks_exact(4).find(|e| e[0] == id)
    }
    /// A SHORT key stored in the directory itself.
    pub(crate) fn short(&self, id: u16) -> Option<u16> {
        self.entry(id).filter(|e| e[1] == 0).map(|e| e[3])
    }
    /// A DOUBLE key's values (from `GeoDoubleParamsTag`); `None` when absent or malformed.
    pub(crate) fn doubles(&self, id: u16) -> Option<&[f64]> {
        let e = self.entry(id).filter(|e| e[1] == 34736)?;
        let (n, at) = (usize::from(e[2]), usize::from(e[3]));
        self.doubles.get(at..at.checked_add(n)?)
    }
    /// A DOUBLE key's first value.
    pub(crate) fn double(&self, id: u16) -> Option<f64> {
        self.doubles(id)?.first().copied()
    }
    /// True when the key is present (any type).
    pub(crate) fn has(&self, id: u16) -> bool {
        self.entry(id).is_some()
    }
}

fn crs_from_keys(path: &Path, keys: &GeoKeys) -> Result<(Crs, String), DemError> {
    let geokey = |id: u16| keys.short(id);
    let model = geokey(key::MODEL_TYPE);
    let geog = geokey(key::GEOGRAPHIC_TYPE);
    let proj = geokey(key::PROJECTED_CS_TYPE);
    if model.is_none() && geog.is_none() && proj.is_none() {
        return Err(DemError::format(
            path,
            "GeoKeys name no CRS (no GTModelTypeGeoKey, GeographicTypeGeoKey or ProjectedCSTypeGeoKey)",
        ));
    }
    if model == Some(1) || (model.is_none() && proj.is_some()) {
        let code = match proj {
            Some(c) => c,
            None if keys.has(key::PROJ_COORD_TRANS) => return user_defined::projected(path, keys),
            None => {
                return Err(DemError::format(
                    path,
                    "projected GeoTIFF whose GeoKeys name no ProjectedCSTypeGeoKey (no CRS)",
                ))
            }
        };
        return match code {
            32767 => user_defined::projected(path, keys),
            c => crs_of_epsg(path, c, "ProjectedCSTypeGeoKey"),
        };
    }
    if model == Some(2) || (model.is_none() && geog.is_some()) {
        return match geog {
            Some(32767) if geokey(key::GEOG_DATUM) == Some(6326) => Ok((
                Crs::Geographic(Datum::Wgs84),
                "user-defined geographic on WGS84 datum".to_string(),
            )),
            Some(32767) => user_defined::geographic(path, keys),
            Some(c) => crs_of_epsg(path, c, "GeographicTypeGeoKey"),
            None => Err(DemError::format(
                path,
                "geographic GeoTIFF whose GeoKeys name no GeographicTypeGeoKey (no CRS)",
            )),
        };
    }
    Err(DemError::format(
        path,
        format!(
            "unsupported CRS: GTModelTypeGeoKey = {} ({SUPPORTED})",
            model.unwrap_or(0)
        ),
    ))
}

const SUPPORTED: &str = "supported: EPSG:4326, WGS84 UTM EPSG:326zz/327zz and NAD27 UTM \
    EPSG:267zz (own transverse Mercator), every other EPSG code proj4rs can build, and \
    user-defined GeoKeys for transverse Mercator, Mercator, Lambert conformal conic, Albers and \
    polar stereographic";

/// The CRS of an EPSG code (named by `key` of `path` in a refusal): WGS84 geographic and the
/// WGS84/NAD27 UTM zones by the crate's own code, every other code through proj4rs.
pub(crate) fn crs_of_epsg(path: &Path, code: u16, key: &str) -> Result<(Crs, String), DemError> {
    match code {
        4326 => Ok((Crs::Geographic(Datum::Wgs84), "EPSG:4326 WGS84".to_string())),
        32601..=32660 => Ok((
            Crs::utm((code - 32600) as u8, true, Datum::Wgs84),
            format!("EPSG:{code} WGS84 / UTM zone {}N", code - 32600),
        )),
        32701..=32760 => Ok((
            Crs::utm((code - 32700) as u8, false, Datum::Wgs84),
            format!("EPSG:{code} WGS84 / UTM zone {}S", code - 32700),
        )),
        26703..=26722 => Ok((
            Crs::utm((code - 26700) as u8, true, Datum::Nad27),
            format!("EPSG:{code} NAD27 / UTM zone {}N", code - 26700),
        )),
        c => epsg(path, c, key, SUPPORTED),
    }
}

/// Any EPSG code through proj4rs, or a refusal naming the code and the key.
fn epsg(path: &Path, code: u16, key: &str, supported: &str) -> Result<(Crs, String), DemError> {
    match ProjCrs::from_epsg(code) {
        Ok(p) => {
            let name = format!("EPSG:{code} via proj4rs");
            Ok((Crs::Proj(std::sync::Arc::new(p)), name))
        }
        Err(why) => Err(DemError::format(
            path,
            format!("unsupported CRS EPSG:{code} ({key}): {why} ({supported})"),
        )),
    }
}
