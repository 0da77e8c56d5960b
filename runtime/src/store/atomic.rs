//! Atomic file replacement: a reader sees the old file or the new one, never a mix.
//!
//! Guarantees of [`write_atomic`]: the new content is written to a temporary sibling (same
//! directory, so the rename cannot cross file systems), which is renamed over the target; on
//! any failure the temporary is removed and the target is left as it was. The rename is made
//! durable with a best-effort directory fsync; the content is as durable as the `write`
//! closure makes it (it flushes/fsyncs the file itself). Missing parent directories are
//! created. A failure names the file the caller asked for (or its directory), never the
//! temporary, with the I/O error kept as the source, so a full disk or a read-only store is
//! reported as "writing out/results.json: No space left on device"
//! ([`crate::supervisor::storage`] classifies it).

use std::fs::{self, File};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// An atomic write that failed: the file it failed on and why.
#[derive(Debug, thiserror::Error)]
#[error("{}: {source}", path.display())]
pub struct WriteError {
    /// The file involved (the target, or its directory when that could not be made).
    pub path: PathBuf,
    /// The cause.
    #[source]
    pub source: std::io::Error,
}

impl WriteError {
    fn at(path: &Path) -> impl FnOnce(std::io::Error) -> WriteError + '_ {
        move |source| WriteError {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// Writes `path` atomically: `write` fills a temporary sibling file (whose name ends in
/// `.{ext}`, so extension-sniffing writers work), which is then renamed over `path`; the
/// temporary is removed on failure. `write` must flush/fsync the file itself.
pub fn write_atomic(
    path: &Path,
    ext: &str,
    write: impl FnOnce(&Path) -> std::io::Result<()>,
) -> Result<(), WriteError> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| WriteError {
            path: path.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::InvalidInput, "path has no file name"),
        })?
        .to_string_lossy()
        .into_owned();
    fs::create_dir_all(&dir).map_err(WriteError::at(&dir))?;
    let tmp = dir.join(format!(
        ".{name}.tmp-{}-{}.{ext}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let result = write(&tmp)
        .map_err(WriteError::at(path))
        .and_then(|()| fs::rename(&tmp, path).map_err(WriteError::at(path)));
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
        return result;
    }
    // Make the rename durable; best effort (not supported everywhere).
    if let Ok(d) = File::open(&dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_leaves_the_old_file_and_no_temporary() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("a.json");
        write_atomic(&path, "json", |tmp| fs::write(tmp, b"old")).expect("writes");
        let err = write_atomic(&path, "json", |tmp| {
            fs::write(tmp, b"half")?;
            Err(std::io::Error::other("boom"))
        })
        .expect_err("fails");
        assert_eq!(err.source.to_string(), "boom");
        assert_eq!(
            err.path, path,
            "the error names the target, not the temporary"
        );
        assert_eq!(fs::read(&path).expect("reads"), b"old");
        let names: Vec<_> = fs::read_dir(dir.path())
            .expect("lists")
            .map(|e| e.expect("entry").file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("a.json")]);
    }

    #[test]
    fn missing_directories_are_created() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("x/y/b.toml");
        write_atomic(&path, "toml", |tmp| fs::write(tmp, b"k = 1")).expect("writes");
        assert_eq!(fs::read(&path).expect("reads"), b"k = 1");
    }
}
