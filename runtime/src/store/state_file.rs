//! An actor's small working state on disk (the world's simulation, the controller's step in
//! progress), saved after every change so a restarted process continues where the old one
//! stopped.
//!
//! File `DIR/<name>.state`: one line `RBRLSTATE <version> <CRC-32 of the rest, 8 hex digits>`,
//! then JSON `{"run": <run id>, "state": <the actor's state>}`.
//!
//! Guarantees: a save replaces the file atomically (temp file, rename), so a kill mid-save
//! leaves the previous state (not synced: a power loss falls back on the learner's journal); a
//! file of another run (another run id) is ignored; a file whose checksum does not match (every
//! single-byte flip, tested exhaustively), of another format, or that does not decode is
//! reported as a typed [`StateFileError`] naming the file, never loaded, and left as it is.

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
    /// Not a state file of this format (its first line).
    #[error("{path}: not a robrl state file of format {STATE_VERSION}")]
    Format {
        /// The file.
        path: PathBuf,
    },
    /// The contents do not match the checksum of the first line.
    #[error("{path}: damaged (checksum {found:08x}, the first line says {expected:08x})")]
    Damaged {
        /// The file.
        path: PathBuf,
        /// The checksum of the contents.
        found: u32,
        /// The checksum written.
        expected: u32,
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

/// The first word of a state file.
pub const STATE_MAGIC: &str = "RBRLSTATE";
/// Format version.
pub const STATE_VERSION: u32 = 1;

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
        let body = self.checked_body(&bytes)?;
        let saved: Saved<serde_json::Value> = serde_json::from_slice(body).map_err(self.json())?;
        if saved.run != self.run {
            return Ok(None);
        }
        serde_json::from_value(saved.state)
            .map(Some)
            .map_err(self.json())
    }

    /// The JSON after a valid first line whose checksum matches it.
    fn checked_body<'b>(&self, bytes: &'b [u8]) -> Result<&'b [u8], StateFileError> {
        let format = || StateFileError::Format {
            path: self.path.clone(),
        };
        let newline = bytes.iter().position(|&b| b == b'\n').ok_or_else(format)?;
        let (line, body) = (&bytes[..newline], &bytes[newline + 1..]);
        let line = std::str::from_utf8(line).map_err(|_| format())?;
        let mut words = line.split(' ');
        let (Some(STATE_MAGIC), Some(version), Some(crc), None) =
            (words.next(), words.next(), words.next(), words.next())
        else {
            return Err(format());
        };
        let lower_hex = |b: u8| b.is_ascii_digit() || (b'a'..=b'f').contains(&b);
        if version != STATE_VERSION.to_string() || crc.len() != 8 || !crc.bytes().all(lower_hex) {
            return Err(format());
        }
        let expected = u32::from_str_radix(crc, 16).map_err(|_| format())?;
        let found = crc32fast::hash(body);
        if found != expected {
            return Err(StateFileError::Damaged {
                path: self.path.clone(),
                found,
                expected,
            });
        }
        Ok(body)
    }

    /// Saves `state`, replacing the previous one atomically.
    pub fn save<T: Serialize>(&self, state: &T) -> Result<(), StateFileError> {
        let body = serde_json::to_vec(&Saved {
            run: self.run,
            state,
        })
        .map_err(self.json())?;
        let mut bytes = format!(
            "{STATE_MAGIC} {STATE_VERSION} {:08x}\n",
            crc32fast::hash(&body)
        )
        .into_bytes();
        bytes.extend_from_slice(&body);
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
            Err(StateFileError::Format { .. })
        ));
    }

    #[test]
    fn the_file_format_is_run_and_state() {
        let dir = tempfile::tempdir().expect("tempdir");
        let file = StateFile::new(dir.path(), "controller", 3);
        file.save(&[5u8, 6]).expect("saves");
        let bytes = std::fs::read(dir.path().join("controller.state")).expect("reads");
        let body = br#"{"run":3,"state":[5,6]}"#;
        let line = format!("RBRLSTATE 1 {:08x}\n", crc32fast::hash(body));
        assert_eq!(bytes, [line.as_bytes(), body].concat());
    }

    #[test]
    fn every_single_byte_flip_is_detected_and_the_file_left_as_it_is() {
        let dir = tempfile::tempdir().expect("tempdir");
        let file = StateFile::new(dir.path(), "perception", 9);
        file.save(&(vec![3u32, 1, 4, 1, 5], "basket", Some(2.5f64)))
            .expect("saves");
        let path = dir.path().join("perception.state");
        let bytes = std::fs::read(&path).expect("reads");
        for at in 0..bytes.len() {
            for flip in [0x01u8, 0x02, 0x04, 0x08, 0x10, 0x20, 0x40, 0x80, 0xff] {
                let mut flipped = bytes.clone();
                flipped[at] ^= flip;
                std::fs::write(&path, &flipped).expect("writes");
                let loaded = file.load::<(Vec<u32>, String, Option<f64>)>();
                assert!(loaded.is_err(), "byte {at} ^ {flip:#04x}: {loaded:?}");
                assert_eq!(std::fs::read(&path).expect("reads"), flipped);
            }
        }
    }
}
