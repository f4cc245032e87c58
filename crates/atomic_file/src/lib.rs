//! Atomic file writes, the one implementation every sprintsim crate uses.
//!
//! [`write`] puts the contents in a temporary file beside the target (`tempfile`'s
//! `NamedTempFile` in the target's folder, so the final rename never crosses a file system),
//! syncs it and renames it over the target. A reader sees the old file or the new one, never a
//! half-written one, and on every failure path the temporary file is removed (`NamedTempFile`
//! deletes it when dropped, a failed `persist` included) and the old file is left as it was.
//!
//! The error is the bare [`std::io::Error`]: each library wraps it in its own `thiserror`
//! variant naming the file (`osim::table::TableError::Write`, `ocp::OcpError::Io`, …).

use std::io::Write as _;
use std::path::Path;

/// Writes `contents` to `path` atomically: a temporary file in `path`'s folder, flushed and
/// synced, then renamed over `path`. Missing parent folders are created, as OpenSim's tools
/// create their `results_directory`. The new file gets the permissions of a file made with
/// [`std::fs::File::create`] (0o666 less the umask on Unix), not `tempfile`'s private 0o600.
pub fn write(path: &Path, contents: &[u8]) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir)?;
    let file_name = path.file_name().ok_or_else(|| {
        std::io::Error::new(std::io::ErrorKind::InvalidInput, "path has no file name")
    })?;
    let mut prefix = std::ffi::OsString::from(".");
    prefix.push(file_name);
    prefix.push(".");
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(".tmp");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt as _;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let mut tmp = builder.tempfile_in(dir)?;
    tmp.write_all(contents)?;
    tmp.as_file().sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    /// A fresh, empty folder for one test.
    fn folder(test: &str) -> tempfile::TempDir {
        tempfile::Builder::new()
            .prefix(&format!("atomic_file_{test}_"))
            .tempdir()
            .expect("temporary folder")
    }

    fn entries(dir: &Path) -> Vec<PathBuf> {
        let mut names: Vec<PathBuf> = std::fs::read_dir(dir)
            .expect("readable folder")
            .map(|e| e.expect("entry").path())
            .collect();
        names.sort();
        names
    }

    #[test]
    fn a_write_replaces_the_contents_and_leaves_no_temporary_file() {
        let dir = folder("replace");
        let path = dir.path().join("a.sto");
        write(&path, b"first").unwrap();
        write(&path, b"second, longer than the first").unwrap();
        assert_eq!(
            std::fs::read(&path).unwrap(),
            b"second, longer than the first"
        );
        assert_eq!(entries(dir.path()), vec![path]);
    }

    /// The target's permissions are those of `File::create` (subject to the umask), so an
    /// output stays readable by the group and others as before, not `tempfile`'s 0o600.
    #[cfg(unix)]
    #[test]
    fn a_written_file_has_the_permissions_of_file_create() {
        use std::os::unix::fs::PermissionsExt as _;
        let dir = folder("mode");
        let ours = dir.path().join("ours.txt");
        let plain = dir.path().join("plain.txt");
        write(&ours, b"x").unwrap();
        std::fs::File::create(&plain).unwrap();
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&ours), mode(&plain));
    }

    #[test]
    fn missing_folders_are_created() {
        let dir = folder("nested");
        let nested = dir.path().join("a/b/model.osim");
        write(&nested, b"x").unwrap();
        assert_eq!(std::fs::read(&nested).unwrap(), b"x");
    }

    /// The rename fails when the target is a folder: the temporary file, already written in
    /// the same folder, must be removed, and the folder in the way (the "old content") must be
    /// untouched. A copy that renamed without cleaning up would leave `.a.sto.*.tmp` behind.
    #[test]
    fn a_failed_rename_leaves_no_temporary_file_and_the_old_content_intact() {
        let dir = folder("rename");
        let target = dir.path().join("a.sto");
        std::fs::create_dir(&target).unwrap();
        let kept = target.join("kept.txt");
        std::fs::write(&kept, b"old").unwrap();
        let err = write(&target, b"new").unwrap_err();
        assert_ne!(err.kind(), std::io::ErrorKind::NotFound, "{err}");
        assert_eq!(entries(dir.path()), vec![target.clone()]);
        assert_eq!(entries(&target), vec![kept.clone()]);
        assert_eq!(std::fs::read(&kept).unwrap(), b"old");
    }

    /// A regular file where the parent folder must go: nothing can be created, nothing is
    /// left, and the file in the way keeps its content.
    #[test]
    fn a_parent_that_is_a_file_is_an_error_and_changes_nothing() {
        let dir = folder("parent");
        let blocker = dir.path().join("model.osim");
        std::fs::write(&blocker, b"good").unwrap();
        assert!(write(&blocker.join("inner.osim"), b"x").is_err());
        assert_eq!(entries(dir.path()), vec![blocker.clone()]);
        assert_eq!(std::fs::read(&blocker).unwrap(), b"good");
    }

    #[test]
    fn a_path_without_a_file_name_is_an_error() {
        let err = write(Path::new("/"), b"x").unwrap_err();
        assert_eq!(err.kind(), std::io::ErrorKind::InvalidInput);
    }
}
