//! Storage failures: a full disk (`ENOSPC`, `EDQUOT`), a read-only file system (`EROFS`) or a
//! store the service may not write (`EACCES`, `EPERM`) while writing the journal, a state file,
//! the run's config or results. No restart mends them (the restarted actor fails on the same
//! write), so an actor that meets one exits with [`STORAGE_EXIT`] (74, `EX_IOERR` of sysexits.h)
//! after its one-line reason ([`StorageFailure`]'s `Display`: the file, the cause and what to do),
//! and the policy stops the run at once ([`super::policy::Reason::Storage`]) instead of
//! crash-looping to the restart-intensity limit. `robrl up` itself ends with the same status
//! when it meets one before the actors start.
//!
//! Guarantees: [`storage_failure`] looks at the error, every source below it and the inner
//! error of every `#[error(transparent)]` wrapper of the stores ([`links`]), and says yes only
//! for an [`std::io::Error`] of the kinds above; the file named is the one of the innermost
//! store error that carries a path. A damaged file, an encoding error or any other I/O error is
//! not a storage failure. Nothing is retried or deleted here: the stores already leave the
//! previous state intact (atomic replacement, a journal that takes no record after a failed
//! append).

use std::error::Error;
use std::fmt;
use std::path::{Path, PathBuf};

use crate::actors::error::ActorError;
use crate::results::ResultsError;
use crate::resume::ResumeError;
use crate::store::{JournalError, LockError, StateFileError, WriteError};
use crate::up::UpError;

/// The exit status of an actor (and of `robrl up`) that cannot write its stored data
/// (`EX_IOERR`).
pub const STORAGE_EXIT: i32 = 74;

/// What is wrong with the store.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StorageCause {
    /// No space left (`ENOSPC`) or the quota is used up (`EDQUOT`).
    Full,
    /// The file system is mounted read-only (`EROFS`).
    ReadOnly,
    /// The service's user may not write there (`EACCES`, `EPERM`).
    Denied,
}

impl StorageCause {
    /// The cause of an I/O error, if it is a storage failure.
    pub fn of(error: &std::io::Error) -> Option<Self> {
        use nix::errno::Errno;
        let errno = Errno::from_raw(error.raw_os_error()?);
        match errno {
            Errno::ENOSPC | Errno::EDQUOT => Some(StorageCause::Full),
            Errno::EROFS => Some(StorageCause::ReadOnly),
            Errno::EACCES | Errno::EPERM => Some(StorageCause::Denied),
            _ => None,
        }
    }
}

/// A storage failure: the file, the cause and the system's words for it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StorageFailure {
    /// The file being written (`None` when no store error named one).
    pub path: Option<PathBuf>,
    /// `path` is the directory itself (the output directory could not be made or written).
    pub path_is_dir: bool,
    /// What is wrong.
    pub cause: StorageCause,
    /// The I/O error's text ("No space left on device (os error 28)").
    pub detail: String,
}

impl fmt::Display for StorageFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let what = match self.cause {
            StorageCause::Full => "disk full writing",
            StorageCause::ReadOnly => "read-only file system writing",
            StorageCause::Denied => "no permission to write",
        };
        match &self.path {
            Some(path) => write!(f, "{what} {}: {}", path.display(), self.detail)?,
            None => write!(f, "{what} the run's files: {}", self.detail)?,
        }
        let dir = self
            .path
            .as_deref()
            .and_then(|p| {
                if self.path_is_dir {
                    Some(p)
                } else {
                    p.parent()
                }
            })
            .filter(|d| !d.as_os_str().is_empty())
            .map_or_else(
                || "the output directory".to_owned(),
                |d| d.display().to_string(),
            );
        match self.cause {
            StorageCause::Full => write!(f, "; free space and run the same command again"),
            StorageCause::ReadOnly | StorageCause::Denied => {
                write!(f, "; make {dir} writable and run the same command again")
            }
        }
    }
}

/// `error`, its sources, and the inner error of each transparent wrapper among them, outermost
/// first. `#[error(transparent)]` hands `source()` straight to the inner error's source, so
/// the inner error itself is never a link of the plain chain; it is added here.
pub fn links<'a>(error: &'a (dyn Error + 'static)) -> Vec<&'a (dyn Error + 'static)> {
    let mut out = Vec::new();
    let mut next = Some(error);
    while let Some(e) = next {
        out.push(e);
        if let Some(inner) = transparent_inner(e) {
            out.push(inner);
            if let Some(deeper) = transparent_inner(inner) {
                out.push(deeper);
            }
        }
        next = e.source();
    }
    out
}

/// The inner error of a transparent variant of the errors that wrap the stores.
fn transparent_inner<'a>(e: &'a (dyn Error + 'static)) -> Option<&'a (dyn Error + 'static)> {
    if let Some(e) = e.downcast_ref::<ActorError>() {
        return match e {
            ActorError::Journal(j) => Some(j),
            ActorError::State(s) => Some(s),
            ActorError::Write(w) => Some(w),
            ActorError::Results(r) => Some(r),
            _ => None,
        };
    }
    if let Some(e) = e.downcast_ref::<UpError>() {
        return match e {
            UpError::Lock(l) => Some(l),
            UpError::Resume(r) => Some(r),
            UpError::WriteConfig(w) => Some(w),
            _ => None,
        };
    }
    if let Some(ResumeError::Journal(j)) = e.downcast_ref::<ResumeError>() {
        return Some(j);
    }
    None
}

/// The file a store error names, if it is one that failed on a file, and whether it is the
/// directory itself.
fn path_of<'a>(e: &'a (dyn Error + 'static)) -> Option<(&'a Path, bool)> {
    if let Some(UpError::Store { path, .. }) = e.downcast_ref::<UpError>() {
        return Some((path, true));
    }
    file_of(e).map(|path| (path, false))
}

/// The file a store error names.
fn file_of<'a>(e: &'a (dyn Error + 'static)) -> Option<&'a Path> {
    if let Some(e) = e.downcast_ref::<WriteError>() {
        return Some(&e.path);
    }
    if let Some(JournalError::Io { path, .. }) = e.downcast_ref::<JournalError>() {
        return Some(path);
    }
    if let Some(StateFileError::Io { path, .. }) = e.downcast_ref::<StateFileError>() {
        return Some(path);
    }
    if let Some(LockError::Io { path, .. }) = e.downcast_ref::<LockError>() {
        return Some(path);
    }
    if let Some(ResumeError::Io { path, .. }) = e.downcast_ref::<ResumeError>() {
        return Some(path);
    }
    if let Some(ResultsError::Io { path, .. }) = e.downcast_ref::<ResultsError>() {
        return Some(path);
    }
    if let Some(ActorError::Io { path, .. }) = e.downcast_ref::<ActorError>() {
        return Some(path);
    }
    None
}

/// The storage failure in `error` or below it, if any (see the module's guarantees).
pub fn storage_failure(error: &(dyn Error + 'static)) -> Option<StorageFailure> {
    let mut path = None;
    for link in links(error) {
        if let Some((p, is_dir)) = path_of(link) {
            path = Some((p.to_path_buf(), is_dir));
        }
        if let Some(io) = link.downcast_ref::<std::io::Error>() {
            return StorageCause::of(io).map(|cause| StorageFailure {
                path: path.as_ref().map(|(p, _)| p.clone()),
                path_is_dir: path.as_ref().is_some_and(|&(_, d)| d),
                cause,
                detail: io.to_string(),
            });
        }
    }
    None
}

#[cfg(test)]
#[path = "storage_tests.rs"]
mod tests;
