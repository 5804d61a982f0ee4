//! Pictures: the mission map ([`map`]) and the altitude profile ([`profile`]) (issue 4).
//!
//! Both are drawn with `plotters` into PNG files, written to a temporary file next to the target
//! and renamed into place, so an existing picture is never left half-written.

pub mod map;
pub mod profile;

use std::path::{Path, PathBuf};

/// Errors drawing or writing a picture; each names the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RenderError {
    /// Drawing or encoding failed.
    #[error("{path}: drawing failed: {reason}")]
    Draw {
        /// The picture file.
        path: PathBuf,
        /// The plotting library's message.
        reason: String,
    },
    /// Renaming the finished picture into place failed.
    #[error("{path}: {source}")]
    Io {
        /// The picture file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// The temporary sibling a picture is drawn into before the rename.
pub(crate) fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "picture.png".into());
    // Keep the extension last: plotters picks the encoder from it.
    path.with_file_name(format!(".tmp-{}-{name}", std::process::id()))
}

/// Rename the finished temporary picture into place (or remove it on error).
pub(crate) fn finish(
    tmp: &Path,
    path: &Path,
    drawn: Result<(), String>,
) -> Result<(), RenderError> {
    if let Err(reason) = drawn {
        let _ = std::fs::remove_file(tmp);
        return Err(RenderError::Draw {
            path: path.to_path_buf(),
            reason,
        });
    }
    std::fs::rename(tmp, path).map_err(|source| {
        let _ = std::fs::remove_file(tmp);
        RenderError::Io {
            path: path.to_path_buf(),
            source,
        }
    })
}
