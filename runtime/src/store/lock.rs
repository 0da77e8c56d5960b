//! One run per output directory: `robrl up` holds `DIR/robrl.lock` while it runs.
//!
//! Guarantees:
//! - The lock is an advisory `flock(2)` on the file, so the kernel releases it when its holder
//!   dies, however it dies: a stale lock never blocks a new run. The file keeps the holder's
//!   process id for the error message of a second run and for the log line of a takeover.
//! - A second run on the same directory is refused at once with [`LockError::Held`], naming the
//!   holder's pid; nothing of the first run is touched.
//! - The file descriptor is close-on-exec: the actors a supervisor spawns never inherit the
//!   lock, so it is the supervisor's alone.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use nix::errno::Errno;
use nix::fcntl::{Flock, FlockArg};

/// The lock file's name inside an output directory.
pub const LOCK_FILE: &str = "robrl.lock";

/// Why the lock could not be taken.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another live process holds it.
    #[error(
        "{path} is held by another robrl run (pid {holder}); stop it first or use another --out"
    )]
    Held {
        /// The lock file.
        path: PathBuf,
        /// The holder's pid as it wrote it (`?` if unreadable).
        holder: String,
    },
    /// The file could not be opened, read or written.
    #[error("lock file {path}: {source}")]
    Io {
        /// The lock file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
}

/// The held lock of an output directory; released when dropped (or when the process dies).
#[derive(Debug)]
pub struct RunLock {
    path: PathBuf,
    _lock: Flock<File>,
    /// The pid found in the file when the lock was taken over from a dead holder.
    took_over: Option<String>,
}

impl RunLock {
    /// Takes the lock of the output directory `dir` (which must exist).
    pub fn acquire(dir: &Path) -> Result<RunLock, LockError> {
        let path = dir.join(LOCK_FILE);
        let io = |source| LockError::Io {
            path: path.clone(),
            source,
        };
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io)?;
        let mut lock = match Flock::lock(file, FlockArg::LockExclusiveNonblock) {
            Ok(lock) => lock,
            Err((mut file, Errno::EWOULDBLOCK)) => {
                return Err(LockError::Held {
                    holder: read_pid(&mut file).unwrap_or_else(|| "?".into()),
                    path,
                });
            }
            Err((_, errno)) => return Err(io(std::io::Error::from(errno))),
        };
        let took_over = read_pid(&mut lock);
        lock.set_len(0).map_err(io)?;
        lock.seek(SeekFrom::Start(0)).map_err(io)?;
        writeln!(lock, "{}", std::process::id()).map_err(io)?;
        lock.sync_data().map_err(io)?;
        Ok(RunLock {
            path,
            _lock: lock,
            took_over,
        })
    }

    /// The pid of the earlier holder whose lock was taken over (it had died), if any.
    pub fn took_over(&self) -> Option<&str> {
        self.took_over.as_deref()
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

fn read_pid(file: &mut File) -> Option<String> {
    let mut text = String::new();
    file.seek(SeekFrom::Start(0)).ok()?;
    file.read_to_string(&mut text).ok()?;
    let pid = text.trim();
    (!pid.is_empty() && pid.len() <= 20).then(|| pid.to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_holder_is_refused_with_the_first_pid_and_the_lock_frees_on_drop() {
        let dir = tempfile::tempdir().expect("tempdir");
        let first = RunLock::acquire(dir.path()).expect("free");
        assert_eq!(first.took_over(), None);
        let err = RunLock::acquire(dir.path()).expect_err("held");
        let me = std::process::id().to_string();
        assert!(
            matches!(&err, LockError::Held { holder, .. } if *holder == me),
            "{err}"
        );
        assert!(err.to_string().contains(&me), "{err}");
        drop(first);
        let again = RunLock::acquire(dir.path()).expect("free again");
        assert_eq!(again.took_over(), Some(me.as_str()));
    }

    #[test]
    fn a_stale_file_of_a_dead_holder_is_taken_over() {
        let dir = tempfile::tempdir().expect("tempdir");
        std::fs::write(dir.path().join(LOCK_FILE), "4000000\n").expect("writes");
        let lock = RunLock::acquire(dir.path()).expect("nobody holds it");
        assert_eq!(lock.took_over(), Some("4000000"));
        let text = std::fs::read_to_string(lock.path()).expect("reads");
        assert_eq!(text.trim(), std::process::id().to_string());
    }
}
