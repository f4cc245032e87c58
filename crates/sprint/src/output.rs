//! The studies' file output: atomic writes ([`atomic_file::write`]: a temporary file in the
//! destination folder, then a rename, so a reader never sees a half-written file and an
//! interrupted run leaves the old file intact) with this crate's error naming the file, and
//! figures.

use std::path::{Path, PathBuf};
use thiserror::Error;

/// A failed write, naming the file.
#[derive(Debug, Error)]
#[error("cannot write `{path}`: {source}")]
pub struct WriteError {
    pub path: PathBuf,
    pub source: std::io::Error,
}

/// Writes `contents` to `path` atomically ([`atomic_file::write`]: temporary file beside it,
/// `sync_all`, rename; missing folders created).
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), WriteError> {
    atomic_file::write(path, contents).map_err(|source| WriteError {
        path: path.to_path_buf(),
        source,
    })
}

/// A figure that could not be drawn or written.
#[derive(Debug, Error)]
pub enum FigureError {
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// Writes `figure` as `<stem>.svg` and `<stem>.png` (each atomically) and returns the two paths.
pub fn write_figure(
    figure: &crate::plot::Figure,
    stem: &Path,
) -> Result<Vec<PathBuf>, FigureError> {
    let svg = stem.with_extension("svg");
    write_atomic(&svg, figure.to_svg()?.as_bytes())?;
    let png = stem.with_extension("png");
    write_atomic(&png, &figure.to_png()?)?;
    Ok(vec![svg, png])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The atomic behaviour is tested in `atomic_file`; here, that the error names the file.
    #[test]
    fn missing_folders_are_created_and_a_file_in_the_way_is_an_error_naming_the_path() {
        let dir = std::env::temp_dir().join(format!("sprint_output_dirs_{}", std::process::id()));
        let nested = dir.join("a/b/model.osim");
        write_atomic(&nested, b"x").unwrap();
        assert_eq!(std::fs::read(&nested).unwrap(), b"x");
        // A regular file where a folder must go: no folder can be made there.
        let blocked = dir.join("a/b/model.osim/inner.osim");
        let err = write_atomic(&blocked, b"x").unwrap_err();
        assert!(err.to_string().contains("model.osim/inner.osim"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
