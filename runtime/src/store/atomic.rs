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
//!
//! A process killed mid-write leaves its temporary (`.{name}.tmp-{pid}-{n}.{ext}`, or the
//! snapshot writer's `.{name}.tmp-{pid}`) behind; [`remove_stale_temporaries`] removes those
//! of processes that are gone (`robrl up` does at start), never one of a live process.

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

/// The pid in the name of a temporary of [`write_atomic`] (`.{name}.tmp-{pid}-{n}.{ext}`) or
/// of the snapshot writer (`.{name}.tmp-{pid}`).
fn temporary_pid(name: &str) -> Option<i32> {
    let rest = name.strip_prefix('.')?;
    let (_, after) = rest.rsplit_once(".tmp-")?;
    let all_digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    let pid = match after.split_once('-') {
        Some((pid, counter)) => {
            let counter_digits = counter.split('.').next()?;
            all_digits(counter_digits).then_some(pid)?
        }
        None => after,
    };
    if !all_digits(pid) {
        return None;
    }
    pid.parse().ok()
}

/// Removes the temporaries [`write_atomic`] left in `dir` when their writer was killed (its
/// pid is gone); returns the files removed. A missing `dir` has none.
pub fn remove_stale_temporaries(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let entries = match fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e),
    };
    let mut removed = Vec::new();
    for entry in entries {
        let entry = entry?;
        let Some(pid) = temporary_pid(&entry.file_name().to_string_lossy()) else {
            continue;
        };
        let alive = Path::new(&format!("/proc/{pid}")).exists();
        if !alive && entry.file_type()?.is_file() {
            fs::remove_file(entry.path())?;
            removed.push(entry.path());
        }
    }
    Ok(removed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temporaries_of_dead_writers_are_removed_and_nothing_else() {
        let dir = tempfile::tempdir().expect("tempdir");
        let mine = format!(".results.json.tmp-{}-0.json", std::process::id());
        // Above the kernel's largest pid (4194304): never a live process.
        let dead = ".results.json.tmp-4194305-3.json";
        let names = [mine.as_str(), dead, "results.json", ".tmp-x", "a.tmp-1-2"];
        for name in names {
            fs::write(dir.path().join(name), b"x").expect("writes");
        }
        let removed = remove_stale_temporaries(dir.path()).expect("removes");
        assert_eq!(removed, vec![dir.path().join(dead)]);
        for name in names.iter().filter(|n| **n != dead) {
            assert!(dir.path().join(name).exists(), "{name} kept");
        }
        assert_eq!(temporary_pid(".journal.bin.tmp-12-7.bin"), Some(12));
        assert_eq!(temporary_pid(".belief.snap.tmp-12"), Some(12));
        assert_eq!(temporary_pid(".x.tmp-12-a.bin"), None);
        assert_eq!(temporary_pid(".x.tmp-12a"), None);
    }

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
