//! Mission files by extension: `.plan`, `.waypoints`/`.txt`, `.geojson`, `.kml` (issue 4).
//!
//! * `.plan`: QGroundControl plan ([`super::qgc_plan`]), read and written.
//! * `.waypoints` and `.txt`: QGC WPL 110 ([`super::wpl`]), read and written.
//! * `.geojson`: GeoJSON export ([`super::geojson`]), write only.
//! * `.kml`: KML export for Google Earth ([`super::kml`]), write only.
//!
//! Every writer is deterministic (same mission, same bytes) and writes atomically: the text goes
//! to a temporary file next to the target, which is then renamed over it, so an existing file is
//! either replaced whole or left untouched.

use std::path::{Path, PathBuf};

use super::Mission;

/// Errors reading or writing mission files; each names the file (and line where it applies).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MissionFileError {
    /// I/O on the file failed.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error (in the message, deliberately not a `source()`, so a `{:#}` chain
        /// prints it once).
        error: std::io::Error,
    },
    /// The file's contents are invalid.
    #[error("{path}: {reason}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong (with the line number where known).
        reason: String,
    },
    /// The file's contents do not parse as its format (the error names the line and field).
    #[error("{path}: {error}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong, typed by format (in the message, deliberately not a `source()`, so a
        /// `{:#}` chain prints it once; boxed, as it is large).
        error: Box<ParseError>,
    },
    /// The file name's extension is not a mission format terraplan knows.
    #[error(
        "{path}: unknown mission file extension (use .plan, .waypoints, .txt, .geojson or .kml)"
    )]
    UnknownFormat {
        /// The file.
        path: PathBuf,
    },
    /// The format can be written but not read (GeoJSON and KML are export formats).
    #[error("{path}: {format} is an export format; terraplan reads missions from .plan, .waypoints or .txt")]
    WriteOnly {
        /// The file.
        path: PathBuf,
        /// The format's name.
        format: &'static str,
    },
    /// The mission holds something the target format cannot represent.
    #[error("{path}: {reason}")]
    Unrepresentable {
        /// The file that was to be written.
        path: PathBuf,
        /// What cannot be written and what to do instead.
        reason: String,
    },
}

/// Why a mission file's text does not parse, by format.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ParseError {
    /// A QGC WPL 110 `.waypoints` file.
    #[error(transparent)]
    Wpl(#[from] super::wpl::WplError),
    /// A QGroundControl `.plan` file.
    #[error(transparent)]
    Plan(#[from] super::qgc_plan::PlanError),
}

/// A mission file format, chosen by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// QGroundControl `.plan` (JSON).
    QgcPlan,
    /// QGC WPL 110 text (`.waypoints`, `.txt`), as Mission Planner and MAVProxy use.
    Wpl,
    /// GeoJSON export (`.geojson`).
    GeoJson,
    /// KML export for Google Earth (`.kml`).
    Kml,
}

impl Format {
    /// The format for a path's extension (case-insensitive), or `None` when unknown.
    pub fn from_path(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "plan" => Some(Format::QgcPlan),
            "waypoints" | "txt" => Some(Format::Wpl),
            "geojson" => Some(Format::GeoJson),
            "kml" => Some(Format::Kml),
            _ => None,
        }
    }

    /// True when terraplan can read this format back into a [`Mission`].
    pub fn is_readable(self) -> bool {
        matches!(self, Format::QgcPlan | Format::Wpl)
    }

    /// A short human-readable name.
    pub fn name(self) -> &'static str {
        match self {
            Format::QgcPlan => "QGroundControl .plan",
            Format::Wpl => "QGC WPL 110 .waypoints",
            Format::GeoJson => "GeoJSON",
            Format::Kml => "KML",
        }
    }

    /// The format for `path`, or [`MissionFileError::UnknownFormat`].
    pub fn for_path(path: &Path) -> Result<Format, MissionFileError> {
        Format::from_path(path).ok_or_else(|| MissionFileError::UnknownFormat {
            path: path.to_path_buf(),
        })
    }
}

pub use super::export::{ExportCheckpoint, ExportExtras};

/// Read a mission file; the format is chosen by extension (and content where ambiguous).
///
/// `.plan` and `.waypoints`/`.txt` are read (a `.txt` holding JSON is read as a `.plan`; a
/// `.plan` holding QGC WPL text, or a `.waypoints` holding JSON, is refused with a hint to
/// rename it); GeoJSON and KML are export-only and refused with [`MissionFileError::WriteOnly`].
pub fn read_mission(path: &Path) -> Result<Mission, MissionFileError> {
    read_mission_with_notes(path).map(|(m, _)| m)
}

/// Like [`read_mission`], also returning notes on what was read differently from the file
/// (e.g. a survey expanded into simple items, a line 0 taken as home), for the user to see.
pub fn read_mission_with_notes(path: &Path) -> Result<(Mission, Vec<String>), MissionFileError> {
    let io = |error| MissionFileError::Io {
        path: path.to_path_buf(),
        error,
    };
    // A path without any extension that does not exist says so (the `--out` directory of a
    // plan that failed was reported as an "unknown mission file extension").
    let format = Format::for_path(path).map_err(|e| match std::fs::metadata(path) {
        Err(error)
            if error.kind() == std::io::ErrorKind::NotFound && path.extension().is_none() =>
        {
            io(error)
        }
        Ok(m) if m.is_dir() => MissionFileError::Invalid {
            path: path.to_path_buf(),
            reason: "a directory, not a mission file (a plan's missions are its mission.plan or \
                     sortie-NN/mission.plan)"
                .into(),
        },
        _ => e,
    })?;
    if !format.is_readable() {
        return Err(MissionFileError::WriteOnly {
            path: path.to_path_buf(),
            format: format.name(),
        });
    }
    let len = std::fs::metadata(path).map_err(io)?.len();
    if len > MAX_FILE_BYTES {
        return Err(MissionFileError::Invalid {
            path: path.to_path_buf(),
            reason: format!(
                "{len} bytes is larger than any mission file ({MAX_FILE_BYTES} bytes at most)"
            ),
        });
    }
    let bytes = std::fs::read(path).map_err(io)?;
    let text = String::from_utf8(bytes).map_err(|e| MissionFileError::Invalid {
        path: path.to_path_buf(),
        reason: format!(
            "not UTF-8 text (invalid byte at offset {})",
            e.utf8_error().valid_up_to()
        ),
    })?;
    let invalid = |reason: String| MissionFileError::Invalid {
        path: path.to_path_buf(),
        reason,
    };
    let parse = |error: ParseError| MissionFileError::Parse {
        path: path.to_path_buf(),
        error: Box::new(error),
    };
    let plan = |text: &str| super::qgc_plan::parse_with_notes(text).map_err(|e| parse(e.into()));
    let body = text.trim_start_matches(['\u{feff}', ' ', '\t', '\r', '\n']);
    let looks_json = body.starts_with('{');
    let looks_wpl = body.starts_with("QGC WPL");
    let is_txt = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("txt"));
    match format {
        Format::QgcPlan if looks_wpl => Err(invalid(
            "line 1: this is a QGC WPL text mission, not a .plan (JSON); rename it to .waypoints"
                .into(),
        )),
        Format::QgcPlan => plan(&text),
        // `.txt` is ambiguous: QGC also saves plans as text; read by content.
        Format::Wpl if looks_json && is_txt => plan(&text),
        Format::Wpl if looks_json => Err(invalid(
            "line 1: this is a JSON (QGroundControl .plan) file, not QGC WPL 110; rename it to .plan"
                .into(),
        )),
        Format::Wpl => super::wpl::parse_with_notes(&text).map_err(|e| parse(e.into())),
        Format::GeoJson | Format::Kml => unreachable!("checked by is_readable above"),
    }
}

/// Write a mission file atomically (temporary file + rename); the format is chosen by extension.
pub fn write_mission(path: &Path, mission: &Mission) -> Result<(), MissionFileError> {
    write_mission_with(path, mission, &ExportExtras::default())
}

/// Like [`write_mission`], with the planner's extras (spline, checkpoints, radius) for the
/// GeoJSON and KML exports. `.plan` and `.waypoints` ignore `extras`.
pub fn write_mission_with(
    path: &Path,
    mission: &Mission,
    extras: &ExportExtras,
) -> Result<(), MissionFileError> {
    let text = render_mission(path, mission, extras)?;
    write_atomic(path, text.as_bytes())
}

/// Write `<dir>/<stem>.plan`, `.waypoints`, `.geojson` and `.kml` (what `terraplan plan` puts in
/// `--out`), each atomically; returns the paths written. Every text is rendered before the first
/// file is written, so a mission one format cannot hold leaves no partial set behind.
pub fn write_mission_set(
    dir: &Path,
    stem: &str,
    mission: &Mission,
    extras: &ExportExtras,
) -> Result<Vec<PathBuf>, MissionFileError> {
    let mut rendered = Vec::new();
    for ext in ["plan", "waypoints", "geojson", "kml"] {
        let path = dir.join(format!("{stem}.{ext}"));
        let text = render_mission(&path, mission, extras)?;
        rendered.push((path, text));
    }
    let mut written = Vec::new();
    for (path, text) in rendered {
        write_atomic(&path, text.as_bytes())?;
        written.push(path);
    }
    Ok(written)
}

/// The text [`write_mission_with`] would write to `path` (format by extension), without writing.
pub fn render_mission(
    path: &Path,
    mission: &Mission,
    extras: &ExportExtras,
) -> Result<String, MissionFileError> {
    let format = Format::for_path(path)?;
    let unrepresentable = |reason: String| MissionFileError::Unrepresentable {
        path: path.to_path_buf(),
        reason,
    };
    let title = extras.title.clone().unwrap_or_else(|| {
        path.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "terraplan mission".to_string())
    });
    // The writers refuse what their readers would refuse (unset positions, values out of
    // range: `super::validate`), naming the item and the value.
    match format {
        Format::QgcPlan => {
            super::qgc_plan::to_string(mission).map_err(|e| unrepresentable(e.to_string()))
        }
        Format::Wpl => super::wpl::to_string(mission).map_err(|e| unrepresentable(e.to_string())),
        Format::GeoJson => Ok(super::geojson::to_string(mission, extras, &title)),
        Format::Kml => Ok(super::kml::to_string(mission, extras, &title)),
    }
}

/// Largest mission file terraplan reads (a mission of 65535 items is about 13 MB as `.plan`).
pub const MAX_FILE_BYTES: u64 = 64 * 1024 * 1024;

/// Write `bytes` to `path` via a temporary file in the same directory and a rename, so that
/// readers never see a half-written file and an existing file survives a failed write.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), MissionFileError> {
    // The one writer (unique temporary name per process and call, fsync, rename, cleanup).
    crate::output::write_atomic(path, bytes).map_err(|e| MissionFileError::Io {
        path: path.to_path_buf(),
        error: e.source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn format_by_extension_is_case_insensitive() {
        assert_eq!(
            Format::from_path(Path::new("a/B.PLAN")),
            Some(Format::QgcPlan)
        );
        assert_eq!(Format::from_path(Path::new("x.txt")), Some(Format::Wpl));
        assert_eq!(
            Format::from_path(Path::new("x.waypoints")),
            Some(Format::Wpl)
        );
        assert_eq!(Format::from_path(Path::new("x.kml")), Some(Format::Kml));
        assert_eq!(
            Format::from_path(Path::new("x.geojson")),
            Some(Format::GeoJson)
        );
        assert_eq!(Format::from_path(Path::new("x.json")), None);
        assert_eq!(Format::from_path(Path::new("plan")), None);
    }

    #[test]
    fn a_missing_path_says_it_does_not_exist_whatever_its_name() {
        let d = tempfile::tempdir().unwrap();
        for name in ["out", "m.plan"] {
            let e = read_mission(&d.path().join(name)).unwrap_err();
            let msg = e.to_string();
            assert!(
                matches!(e, MissionFileError::Io { .. }) && msg.contains("No such file"),
                "{name}: {msg}"
            );
        }
        let e = read_mission(d.path()).unwrap_err().to_string();
        assert!(e.contains("a directory, not a mission file"), "{e}");
        let p = d.path().join("plan");
        std::fs::write(&p, "x").unwrap();
        assert!(read_mission(&p)
            .unwrap_err()
            .to_string()
            .contains("unknown mission file extension"));
    }

    #[test]
    fn atomic_write_replaces_whole_file_and_leaves_no_temporary() {
        let dir = std::env::temp_dir().join(format!("terraplan-io-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("m.txt");
        std::fs::write(&p, "old contents that are longer").unwrap();
        write_atomic(&p, b"new").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "new");
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(left.len(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn mission_set_writes_four_files_that_read_back() {
        let dir = std::env::temp_dir().join(format!("terraplan-set-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let m = Mission {
            home: Some(super::super::GeoPoint {
                lat: 40.0,
                lon: -105.0,
                alt: 2500.0,
            }),
            items: vec![super::super::MissionItem::nav(
                16, 0, 40.001, -105.0, 2600.0,
            )],
            ..Mission::default()
        };
        let written = write_mission_set(&dir, "mission", &m, &ExportExtras::default()).unwrap();
        assert_eq!(written.len(), 4);
        for p in &written[..2] {
            assert_eq!(read_mission(p).unwrap().items, m.items);
        }
        assert!(written[3].ends_with("mission.kml") && written[3].exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn infinite_params_are_refused_for_plan_and_waypoints() {
        let m = Mission {
            items: vec![super::super::MissionItem::nav(
                16,
                0,
                1.0,
                2.0,
                f64::INFINITY,
            )],
            ..Mission::default()
        };
        for name in ["a.plan", "a.waypoints"] {
            let e = render_mission(Path::new(name), &m, &ExportExtras::default()).unwrap_err();
            assert!(
                e.to_string()
                    .contains("mission item 1 (NAV_WAYPOINT): altitude (param7) is inf"),
                "{e}"
            );
        }
    }

    #[test]
    fn reading_an_export_format_is_refused_by_name() {
        let e = read_mission(Path::new("does-not-matter.kml")).unwrap_err();
        assert!(matches!(e, MissionFileError::WriteOnly { .. }), "{e}");
        let e = read_mission(Path::new("x.json")).unwrap_err();
        assert!(matches!(e, MissionFileError::UnknownFormat { .. }), "{e}");
    }
}
