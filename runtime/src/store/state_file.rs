//! An actor's small working state on disk (the world's simulation, the controller's step in
//! progress), saved after every change so a restarted process continues where the old one
//! stopped.
//!
//! File: JSON `{"run": <run id>, "state": <the actor's state>}` at `DIR/<name>.state`.
//!
//! Guarantees: a save replaces the file atomically (temp file, rename), so a kill mid-save
//! leaves the previous state (not synced: a power loss falls back on the learner's journal); a
//! file of another run (another run id) is ignored; a file that does not decode is reported as
//! a typed [`StateFileError`] and never loaded.

use std::path::{Path, PathBuf};

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::wire::RunPrefix;

/// Why a state file could not be read or written; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum StateFileError {
    /// Reading, writing or renaming failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not a saved state of this shape, or the state does not encode.
    #[error("{path}: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: serde_json::Error,
    },
}

/// The saved state of one actor in one run.
#[derive(Clone, Debug)]
pub struct StateFile {
    path: PathBuf,
    run: u64,
}

#[derive(Serialize, serde::Deserialize)]
struct Saved<T> {
    run: u64,
    state: T,
}

impl StateFile {
    /// `DIR/<name>.state` for the run `run`.
    pub fn new(dir: &Path, name: &str, run: u64) -> Self {
        Self {
            path: dir.join(format!("{name}.state")),
            run,
        }
    }

    /// The state of `actor` in the run `run` of `prefix`: in `/dev/shm` (a save costs tens of
    /// microseconds there, against hundreds on a disk, and it runs once per primitive step),
    /// under the run's file prefix, so it goes with the run's other files at its end and with a
    /// killed run's stale files.
    pub fn for_run(prefix: &RunPrefix, run: u64, actor: &str) -> Self {
        let name = format!("{}{actor}", prefix.file_prefix());
        Self::new(Path::new("/dev/shm"), &name, run)
    }

    fn json(&self) -> impl FnOnce(serde_json::Error) -> StateFileError + '_ {
        |source| StateFileError::Json {
            path: self.path.clone(),
            source,
        }
    }

    /// The state saved by this run, if any.
    pub fn load<T: DeserializeOwned>(&self) -> Result<Option<T>, StateFileError> {
        let bytes = match std::fs::read(&self.path) {
            Ok(bytes) => bytes,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(source) => {
                return Err(StateFileError::Io {
                    path: self.path.clone(),
                    source,
                });
            }
        };
        let saved: Saved<serde_json::Value> =
            serde_json::from_slice(&bytes).map_err(self.json())?;
        if saved.run != self.run {
            return Ok(None);
        }
        serde_json::from_value(saved.state)
            .map(Some)
            .map_err(self.json())
    }

    /// Saves `state`, replacing the previous one atomically.
    pub fn save<T: Serialize>(&self, state: &T) -> Result<(), StateFileError> {
        let bytes = serde_json::to_vec(&Saved {
            run: self.run,
            state,
        })
        .map_err(self.json())?;
        // Temp file and rename: atomic against a killed process, which is what a restart
        // recovers from. No fsync (this runs once per primitive step): after a power loss the
        // run restarts from the learner's journal, which is synced.
        let tmp = self.path.with_extension("state.tmp");
        std::fs::write(&tmp, &bytes)
            .and_then(|()| std::fs::rename(&tmp, &self.path))
            .map_err(|source| StateFileError::Io {
                path: self.path.clone(),
                source,
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn states_of_this_run_come_back_and_others_are_ignored() {
        let dir = tempfile::tempdir().expect("tempdir");
        let file = StateFile::new(dir.path(), "world", 7);
        assert_eq!(file.load::<Vec<u32>>().expect("reads"), None);
        file.save(&vec![1u32, 2, 3]).expect("saves");
        assert_eq!(file.load::<Vec<u32>>().expect("reads"), Some(vec![1, 2, 3]));
        let other = StateFile::new(dir.path(), "world", 8);
        assert_eq!(other.load::<Vec<u32>>().expect("reads"), None);
        std::fs::write(dir.path().join("world.state"), b"{not json").expect("writes");
        assert!(matches!(
            file.load::<Vec<u32>>(),
            Err(StateFileError::Json { .. })
        ));
    }

    #[test]
    fn the_file_format_is_run_and_state() {
        let dir = tempfile::tempdir().expect("tempdir");
        let file = StateFile::new(dir.path(), "controller", 3);
        file.save(&[5u8, 6]).expect("saves");
        let bytes = std::fs::read(dir.path().join("controller.state")).expect("reads");
        assert_eq!(bytes, br#"{"run":3,"state":[5,6]}"#);
    }
}
