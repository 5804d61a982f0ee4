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
//!   datum 6326), or projected UTM on WGS84 (EPSG:326zz/327zz) or NAD27 (EPSG:267zz). Anything
//!   else is refused with an error naming the CRS.
//! * `GDAL_NODATA` (tag 42113) marks voids; float NaN is always a void.

use std::path::Path;

use tiff::decoder::{Decoder, DecodingResult, Limits};
use tiff::tags::Tag;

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

/// Read one GeoTIFF tile.
pub fn read(path: &Path) -> Result<Tile, DemError> {
    let file = std::fs::File::open(path).map_err(|e| DemError::io(path, e))?;
    from_reader(path, std::io::BufReader::new(file))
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

    let keys = match dec.find_tag(Tag::GeoKeyDirectoryTag).ok().flatten() {
        Some(v) => v.into_u16_vec().map_err(tiff_err)?,
        None => {
            return Err(DemError::format(
                path,
                "no GeoKeyDirectoryTag: the CRS is unknown (refusing to guess)",
            ))
        }
    };
    let geokey = |id: u16| -> Option<u16> {
        keys.get(4..)?
            .chunks_exact(4)
            .find(|e| e[0] == id && e[1] == 0)
            .map(|e| e[3])
    };
    let (crs, crs_name) = crs_from_keys(path, &geokey)?;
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

fn crs_from_keys(
    path: &Path,
    geokey: &dyn Fn(u16) -> Option<u16>,
) -> Result<(Crs, String), DemError> {
    let model = geokey(key::MODEL_TYPE);
    let geog = geokey(key::GEOGRAPHIC_TYPE);
    let proj = geokey(key::PROJECTED_CS_TYPE);
    if model.is_none() && geog.is_none() && proj.is_none() {
        return Err(DemError::format(
            path,
            "GeoKeys name no CRS (no GTModelTypeGeoKey, GeographicTypeGeoKey or ProjectedCSTypeGeoKey)",
        ));
    }
    let supported = "supported: EPSG:4326, WGS84 UTM EPSG:326zz/327zz and NAD27 UTM EPSG:267zz \
         (own transverse Mercator), every other EPSG code proj4rs can build";
    if model == Some(1) || (model.is_none() && proj.is_some()) {
        let code = match proj {
            Some(c) => c,
            None => {
                return Err(DemError::format(
                    path,
                    "projected GeoTIFF whose GeoKeys name no ProjectedCSTypeGeoKey (no CRS)",
                ))
            }
        };
        return match code {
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
            32767 => Err(DemError::format(
                path,
                format!(
                    "unsupported CRS: user-defined projection (ProjectedCSTypeGeoKey 32767, \
                     ProjCoordTransGeoKey {}): user-defined GeoKeys are not read; warp the file \
                     to an EPSG coordinate system (gdalwarp -t_srs EPSG:...)",
                    geokey(key::PROJ_COORD_TRANS).map_or("missing".to_string(), |v| v.to_string())
                ),
            )),
            c => epsg(path, c, "ProjectedCSTypeGeoKey", supported),
        };
    }
    if model == Some(2) || (model.is_none() && geog.is_some()) {
        return match geog {
            Some(4326) => Ok((Crs::Geographic(Datum::Wgs84), "EPSG:4326 WGS84".to_string())),
            Some(32767) if geokey(key::GEOG_DATUM) == Some(6326) => Ok((
                Crs::Geographic(Datum::Wgs84),
                "user-defined geographic on WGS84 datum".to_string(),
            )),
            Some(32767) => Err(DemError::format(
                path,
                format!(
                    "unsupported CRS: user-defined geographic CRS with datum {:?} ({supported})",
                    geokey(key::GEOG_DATUM)
                ),
            )),
            Some(c) => epsg(path, c, "GeographicTypeGeoKey", supported),
            None => Err(DemError::format(
                path,
                "geographic GeoTIFF whose GeoKeys name no GeographicTypeGeoKey (no CRS)",
            )),
        };
    }
    Err(DemError::format(
        path,
        format!(
            "unsupported CRS: GTModelTypeGeoKey = {} ({supported})",
            model.unwrap_or(0)
        ),
    ))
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
