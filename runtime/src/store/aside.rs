//! Keeping a file aside under a new name: the evidence of a damaged file, or the journal of an
//! earlier run.
//!
//! Guarantees: a name is never reused and nothing is ever overwritten: the new name carries the
//! wall-clock time in nanoseconds, the process id and a counter, and it is claimed with an
//! operation that fails if the name exists (`O_EXCL` for a copy, `link(2)` for a move), trying
//! the next counter then. The directory is synced afterwards, so the new name survives a crash.
//! A copy is made once per content: when a copy with the same tag and the same bytes is already
//! there (a damaged journal met again by every restart), that one is returned and nothing new is
//! written, so retries never fill the disk with copies.

use std::fs::{File, OpenOptions};
use std::io::{self, ErrorKind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Names tried before giving up (each collision moves the counter on).
const ATTEMPTS: u64 = 1000;

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// Copies `path` to a new name beside it tagged `tag` (or returns the copy tagged `tag` that
/// already holds the same bytes); the original is left untouched.
pub fn copy_aside(path: &Path, tag: &str) -> io::Result<PathBuf> {
    if let Some(copy) = identical_copy(path, tag)? {
        return Ok(copy);
    }
    claim(path, tag, |to| {
        let mut target = OpenOptions::new().write(true).create_new(true).open(to)?;
        let mut source = File::open(path)?;
        io::copy(&mut source, &mut target)?;
        target.sync_all()
    })
}

/// Moves `path` to a new name beside it tagged `tag`.
pub fn move_aside(path: &Path, tag: &str) -> io::Result<PathBuf> {
    let to = claim(path, tag, |to| std::fs::hard_link(path, to))?;
    std::fs::remove_file(path)?;
    sync_parent(path)?;
    Ok(to)
}

/// A copy of `path` tagged `tag` beside it with the same bytes, if there is one.
fn identical_copy(path: &Path, tag: &str) -> io::Result<Option<PathBuf>> {
    let (Some(dir), Some(stem)) = (path.parent(), path.file_stem()) else {
        return Ok(None);
    };
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    let prefix = format!("{}.{tag}-", stem.to_string_lossy());
    let content = std::fs::read(path)?;
    for entry in std::fs::read_dir(dir)?.flatten() {
        let candidate = entry.path();
        let named = candidate
            .file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with(&prefix))
            && candidate.extension() == path.extension();
        let same_size = entry
            .metadata()
            .is_ok_and(|m| m.is_file() && m.len() == content.len() as u64);
        if named && same_size && std::fs::read(&candidate).is_ok_and(|b| b == content) {
            return Ok(Some(candidate));
        }
    }
    Ok(None)
}

/// Runs `create` on fresh names until one does not exist yet.
fn claim(
    path: &Path,
    tag: &str,
    mut create: impl FnMut(&Path) -> io::Result<()>,
) -> io::Result<PathBuf> {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    for _ in 0..ATTEMPTS {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let to = aside_name(path, tag, nanos, std::process::id(), n);
        match create(&to) {
            Ok(()) => {
                sync_parent(&to)?;
                return Ok(to);
            }
            Err(e) if e.kind() == ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
    Err(io::Error::new(
        ErrorKind::AlreadyExists,
        format!(
            "no free name beside {} after {ATTEMPTS} tries",
            path.display()
        ),
    ))
}

/// `dir/stem.tag-NANOS-PID-N.ext` for `dir/stem.ext`.
fn aside_name(path: &Path, tag: &str, nanos: u128, pid: u32, n: u64) -> PathBuf {
    let stem = path
        .file_stem()
        .map_or_else(|| "file".into(), |s| s.to_string_lossy());
    let name = match path.extension() {
        Some(ext) => format!("{stem}.{tag}-{nanos}-{pid}-{n}.{}", ext.to_string_lossy()),
        None => format!("{stem}.{tag}-{nanos}-{pid}-{n}"),
    };
    path.with_file_name(name)
}

fn sync_parent(path: &Path) -> io::Result<()> {
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => File::open(dir)?.sync_all(),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_keep_the_extension_and_never_collide() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("journal.bin");
        let mut kept = Vec::new();
        for round in 0..5u8 {
            std::fs::write(&path, [round]).expect("writes");
            let copy = copy_aside(&path, "damaged").expect("copies");
            assert_eq!(std::fs::read(&path).expect("original stays"), [round]);
            let moved = move_aside(&path, "earlier").expect("moves");
            assert!(!path.exists());
            kept.push((copy, moved, round));
        }
        for (copy, moved, round) in &kept {
            assert_eq!(std::fs::read(copy).expect("kept"), [*round]);
            assert_eq!(std::fs::read(moved).expect("kept"), [*round]);
            assert_eq!(moved.extension().and_then(|e| e.to_str()), Some("bin"));
        }
        let names: std::collections::BTreeSet<_> = kept
            .iter()
            .flat_map(|(c, m, _)| [c.clone(), m.clone()])
            .collect();
        assert_eq!(names.len(), 10);
    }

    #[test]
    fn the_same_damage_met_again_is_copied_once_and_new_damage_gets_its_own_copy() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("journal.bin");
        std::fs::write(&path, b"damaged once").expect("writes");
        let first = copy_aside(&path, "damaged").expect("copies");
        let again = copy_aside(&path, "damaged").expect("copies");
        assert_eq!(first, again, "the retry finds the copy already there");
        let other_tag = copy_aside(&path, "interrupted").expect("copies");
        assert_ne!(other_tag, first);
        std::fs::write(&path, b"damaged twice").expect("writes");
        let second = copy_aside(&path, "damaged").expect("copies");
        assert_ne!(second, first);
        assert_eq!(std::fs::read(&first).expect("kept"), b"damaged once");
        assert_eq!(std::fs::read(&second).expect("kept"), b"damaged twice");
        let files = std::fs::read_dir(dir.path()).expect("lists").count();
        assert_eq!(files, 4, "the journal and three copies");
    }

    #[test]
    fn an_existing_name_is_skipped_never_overwritten() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("state");
        std::fs::write(&path, b"new").expect("writes");
        let mut tries = 0;
        let to = claim(&path, "x", |to| {
            tries += 1;
            if tries == 1 {
                std::fs::write(to, b"someone else's").expect("writes");
                return Err(io::Error::from(ErrorKind::AlreadyExists));
            }
            std::fs::write(to, b"ours")
        })
        .expect("claims");
        assert_eq!(tries, 2);
        assert_eq!(std::fs::read(&to).expect("ours"), b"ours");
        let others = std::fs::read_dir(dir.path())
            .expect("lists")
            .flatten()
            .filter(|e| std::fs::read(e.path()).is_ok_and(|b| b == b"someone else's"))
            .count();
        assert_eq!(others, 1, "the existing file is untouched");
    }
}
