//! Pictures: the mission map ([`map`]) and the altitude profile ([`profile`]) (issue 4).
//!
//! Both are drawn with `plotters` into PNG files, written to a temporary file next to the target
//! and renamed into place ([`crate::output`]), so an existing picture is never left half-written.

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

/// Draw a picture into `path` through a unique temporary sibling ([`crate::output::TempFile`]):
/// `draw` writes the temporary file, which is then renamed into place (or removed on error).
pub(crate) fn draw_atomic(
    path: &Path,
    draw: impl FnOnce(&Path) -> Result<(), String>,
) -> Result<(), RenderError> {
    let io = |e: crate::output::OutputError| RenderError::Io {
        path: path.to_path_buf(),
        source: e.source,
    };
    let tmp = crate::output::TempFile::new(path).map_err(io)?;
    draw(tmp.path()).map_err(|reason| RenderError::Draw {
        path: path.to_path_buf(),
        reason,
    })?;
    tmp.commit().map_err(io)
}
