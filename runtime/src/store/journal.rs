//! The learner's journal: every real step `(episode, step, action, observation, reward)` of a
//! run, appended and synced before the belief is updated, so a restarted learner rebuilds the
//! exact belief by replaying it (a belief is a pure function of the prior and the journal).
//!
//! File: the 8-byte magic `RBRLJRNL`, a `u32` LE format version, a `u64` LE run fingerprint,
//! then records, each `u32` LE payload length, `u32` LE CRC-32 of the payload, and the
//! msgpack payload.
//!
//! Guarantees: [`Journal::open`] returns every intact record; a torn or corrupt tail (a crash
//! mid-append) is detected by length and checksum, reported, and cut off, never loaded; a file
//! of another format or run fingerprint is refused with a typed error and left untouched.
//! [`Journal::append`] returns only after the record is on disk (`fsync`).

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// `b"RBRLJRNL"`.
pub const JOURNAL_MAGIC: [u8; 8] = *b"RBRLJRNL";
/// Format version.
pub const JOURNAL_VERSION: u32 = 1;
const HEADER_LEN: u64 = 8 + 4 + 8;
/// Largest record accepted (far above any real one).
const MAX_RECORD: u32 = 1 << 20;

/// One real step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Episode.
    pub episode: u32,
    /// Step.
    pub step: u32,
    /// Action taken.
    pub action: u32,
    /// Observation received.
    pub obs: Vec<u16>,
    /// Reward received.
    pub reward: f64,
    /// The episode ended.
    pub terminal: bool,
    /// Planner simulations of the step.
    pub simulations: u64,
    /// The planner stopped at its deadline.
    pub hit_deadline: bool,
    /// The action came after the deadline.
    pub missed_deadline: bool,
    /// Digest of the belief the action was planned on.
    pub belief_digest: u32,
}

/// Why a journal could not be used.
#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    /// Reading or writing failed.
    #[error("journal {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Not a journal of this format.
    #[error("journal {path}: not a robrl journal of format {JOURNAL_VERSION}")]
    Format {
        /// The file.
        path: PathBuf,
    },
    /// A journal of another run.
    #[error(
        "journal {path}: written by another run (fingerprint {found:016x}, expected {expected:016x})"
    )]
    OtherRun {
        /// The file.
        path: PathBuf,
        /// Its fingerprint.
        found: u64,
        /// This run's.
        expected: u64,
    },
    /// A record that could not be encoded.
    #[error("journal {path}: encoding a record: {source}")]
    Encode {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: rmp_serde::encode::Error,
    },
}

/// An open journal, positioned for appending.
#[derive(Debug)]
pub struct Journal {
    path: PathBuf,
    file: File,
}

impl Journal {
    /// Opens (or creates) the journal at `path` for the run `fingerprint`; returns it with its
    /// intact records and whether a torn tail was cut off.
    pub fn open(
        path: &Path,
        fingerprint: u64,
    ) -> Result<(Journal, Vec<StepRecord>, bool), JournalError> {
        let io = |source| JournalError::Io {
            path: path.to_owned(),
            source,
        };
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(io)?;
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes).map_err(io)?;
        if bytes.is_empty() {
            let mut header = Vec::with_capacity(HEADER_LEN as usize);
            header.extend_from_slice(&JOURNAL_MAGIC);
            header.extend_from_slice(&JOURNAL_VERSION.to_le_bytes());
            header.extend_from_slice(&fingerprint.to_le_bytes());
            file.write_all(&header).map_err(io)?;
            file.sync_all().map_err(io)?;
            sync_dir(path).map_err(io)?;
            return Ok((
                Journal {
                    path: path.to_owned(),
                    file,
                },
                Vec::new(),
                false,
            ));
        }
        if bytes.len() < HEADER_LEN as usize
            || bytes[..8] != JOURNAL_MAGIC
            || bytes[8..12] != JOURNAL_VERSION.to_le_bytes()
        {
            return Err(JournalError::Format {
                path: path.to_owned(),
            });
        }
        let found = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes"));
        if found != fingerprint {
            return Err(JournalError::OtherRun {
                path: path.to_owned(),
                found,
                expected: fingerprint,
            });
        }
        let (records, good_len) = parse_records(&bytes[HEADER_LEN as usize..]);
        let end = HEADER_LEN + good_len as u64;
        let torn = end < bytes.len() as u64;
        if torn {
            file.set_len(end).map_err(io)?;
            file.sync_all().map_err(io)?;
        }
        file.seek(SeekFrom::Start(end)).map_err(io)?;
        Ok((
            Journal {
                path: path.to_owned(),
                file,
            },
            records,
            torn,
        ))
    }

    /// Appends `record` and syncs it to disk.
    pub fn append(&mut self, record: &StepRecord) -> Result<(), JournalError> {
        let payload = rmp_serde::to_vec(record).map_err(|source| JournalError::Encode {
            path: self.path.clone(),
            source,
        })?;
        let mut frame = Vec::with_capacity(8 + payload.len());
        frame.extend_from_slice(&(payload.len() as u32).to_le_bytes());
        frame.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
        frame.extend_from_slice(&payload);
        let io = |source| JournalError::Io {
            path: self.path.clone(),
            source,
        };
        self.file.write_all(&frame).map_err(io)?;
        self.file.sync_data().map_err(io)
    }
}

/// The intact records at the start of `bytes` and how many bytes they span.
fn parse_records(bytes: &[u8]) -> (Vec<StepRecord>, usize) {
    let mut records = Vec::new();
    let mut at = 0;
    while let Some(frame) = bytes.get(at..at + 8) {
        let len = u32::from_le_bytes(frame[..4].try_into().expect("4 bytes"));
        let crc = u32::from_le_bytes(frame[4..].try_into().expect("4 bytes"));
        if len > MAX_RECORD {
            break;
        }
        let Some(payload) = bytes.get(at + 8..at + 8 + len as usize) else {
            break;
        };
        if crc32fast::hash(payload) != crc {
            break;
        }
        let Ok(record) = rmp_serde::from_slice::<StepRecord>(payload) else {
            break;
        };
        records.push(record);
        at += 8 + len as usize;
    }
    (records, at)
}

fn sync_dir(path: &Path) -> std::io::Result<()> {
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => File::open(dir)?.sync_all(),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(step: u32) -> StepRecord {
        StepRecord {
            episode: 1,
            step,
            action: 2,
            obs: vec![1, 0, 1, 0],
            reward: -12.5,
            terminal: false,
            simulations: 1024,
            hit_deadline: false,
            missed_deadline: false,
            belief_digest: 0xabcd,
        }
    }

    #[test]
    fn records_survive_reopening() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("journal.bin");
        let (mut j, records, torn) = Journal::open(&path, 7).expect("opens");
        assert!(records.is_empty() && !torn);
        j.append(&record(0)).expect("appends");
        j.append(&record(1)).expect("appends");
        drop(j);
        let (_, records, torn) = Journal::open(&path, 7).expect("opens");
        assert_eq!(records, vec![record(0), record(1)]);
        assert!(!torn);
    }

    #[test]
    fn a_torn_tail_is_cut_and_never_loaded() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("journal.bin");
        let (mut j, _, _) = Journal::open(&path, 7).expect("opens");
        j.append(&record(0)).expect("appends");
        j.append(&record(1)).expect("appends");
        drop(j);
        let len = std::fs::metadata(&path).expect("exists").len();
        let f = OpenOptions::new().write(true).open(&path).expect("opens");
        f.set_len(len - 3).expect("truncates");
        drop(f);
        let (mut j, records, torn) = Journal::open(&path, 7).expect("opens");
        assert_eq!(records, vec![record(0)]);
        assert!(torn);
        j.append(&record(1)).expect("appends after the cut");
        drop(j);
        let (_, records, _) = Journal::open(&path, 7).expect("opens");
        assert_eq!(records, vec![record(0), record(1)]);
    }

    #[test]
    fn a_flipped_byte_stops_the_replay_there() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("journal.bin");
        let (mut j, _, _) = Journal::open(&path, 7).expect("opens");
        for s in 0..3 {
            j.append(&record(s)).expect("appends");
        }
        drop(j);
        let mut bytes = std::fs::read(&path).expect("reads");
        let second = HEADER_LEN as usize + 8 + rmp_serde::to_vec(&record(0)).unwrap().len() + 10;
        bytes[second] ^= 0xff;
        std::fs::write(&path, &bytes).expect("writes");
        let (_, records, torn) = Journal::open(&path, 7).expect("opens");
        assert_eq!(records, vec![record(0)]);
        assert!(torn);
    }

    #[test]
    fn other_runs_and_formats_are_refused_untouched() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("journal.bin");
        let (mut j, _, _) = Journal::open(&path, 7).expect("opens");
        j.append(&record(0)).expect("appends");
        drop(j);
        let before = std::fs::read(&path).expect("reads");
        assert!(matches!(
            Journal::open(&path, 8),
            Err(JournalError::OtherRun { .. })
        ));
        assert_eq!(std::fs::read(&path).expect("reads"), before);
        let other = dir.path().join("other.bin");
        std::fs::write(&other, b"not a journal at all").expect("writes");
        assert!(matches!(
            Journal::open(&other, 7),
            Err(JournalError::Format { .. })
        ));
    }
}
