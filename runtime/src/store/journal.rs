//! The learner's journal: every real step `(episode, step, action, observation, reward)` of a
//! run, appended and synced before the belief is updated, so a restarted learner rebuilds the
//! exact belief by replaying it (a belief is a pure function of the prior and the journal).
//!
//! File: the 8-byte magic `RBRLJRNL`, a `u32` LE format version, a `u64` LE run fingerprint,
//! then records, each `u32` LE payload length, `u32` LE CRC-32 of the payload, and the
//! msgpack payload.
//!
//! Guarantees (the storage rule: keep what cannot be proven bad):
//! - [`Journal::open`] returns every intact record. Only a torn tail is cut: an incomplete final
//!   record (a crash mid-append) in which no intact record begins and whose length field is
//!   not the damaged one. Anything else that is wrong (a checksum, a payload, a length field, a
//!   cut-short record with intact ones after it) is damage: [`JournalError::Damaged`] names the
//!   record and its byte offset, the file is left untouched and a copy is kept beside it
//!   ([`super::aside`]); no valid record is ever deleted. Every single-byte flip of a journal is
//!   detected (tested exhaustively on a small one).
//! - A file of another format or run fingerprint is refused with a typed error, untouched.
//! - [`Journal::append`] returns only after the record is on disk (`fsync`); after a failed
//!   append the journal takes no more records (a failed `fsync` is never retried as if the data
//!   were safe). A write that fails part way (a full disk: the bytes that fit, then `ENOSPC`)
//!   is cut back to the last whole record at once, so the file holds only whole records; a
//!   header that could not be written whole leaves an empty file (the next open writes it
//!   again), never one refused as another format.
//! - [`scan`] reads any bytes without panicking.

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

impl StepRecord {
    /// The record of the step that `action` and `obs` (the same step's) make up: what the
    /// learner journals, and what a recording's steps rebuild.
    pub fn of(action: &crate::wire::ActionMsg, obs: &crate::wire::Observation) -> Self {
        Self {
            episode: obs.episode,
            step: obs.step,
            action: action.action,
            obs: obs.obs.clone(),
            reward: obs.reward,
            terminal: obs.terminal,
            simulations: action.simulations,
            hit_deadline: action.hit_deadline,
            missed_deadline: action.missed_deadline,
            belief_digest: action.belief_digest,
        }
    }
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
    /// A record in the journal is damaged; the file is left as it is.
    #[error(
        "journal {path}: record {record} at byte {offset} is damaged ({reason}); {intact} intact records before it; the file is left untouched, a copy is at {kept}"
    )]
    Damaged {
        /// The file.
        path: PathBuf,
        /// Index of the damaged record.
        record: usize,
        /// Its offset.
        offset: u64,
        /// What is wrong.
        reason: Damage,
        /// Intact records before it.
        intact: usize,
        /// The copy kept aside.
        kept: PathBuf,
    },
    /// An earlier append failed: the journal takes no more records in this process.
    #[error("journal {path}: an earlier append failed; reopen the journal to go on")]
    Failed {
        /// The file.
        path: PathBuf,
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

/// What reading a journal's records found after the last intact one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tail {
    /// The records end exactly at the end of the file.
    Clean,
    /// An incomplete final record (a crash mid-append) of `len` bytes starting at `offset`: no
    /// intact record begins anywhere in it, so cutting it loses nothing that was ever synced.
    Torn {
        /// Where the incomplete record starts.
        offset: u64,
        /// Its bytes.
        len: u64,
    },
    /// Record number `record` (from 0) at `offset` is damaged: a complete record whose
    /// checksum or contents are wrong, or an incomplete one followed by intact records.
    Damaged {
        /// Index of the damaged record.
        record: usize,
        /// Its offset in the file.
        offset: u64,
        /// What is wrong with it.
        reason: Damage,
    },
}

/// What is wrong with a damaged record.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Damage {
    /// Its length field is beyond any record's.
    #[error("a length of {0} bytes")]
    Length(u32),
    /// Its payload does not match its CRC-32.
    #[error("a checksum mismatch")]
    Checksum,
    /// Its payload has the right checksum but is not a step record.
    #[error("a payload that is not a step record")]
    Payload,
    /// It is cut short, but intact records follow it.
    #[error("a cut-short record followed by intact records")]
    CutShort,
}

/// The records of a journal's body and what follows them.
#[derive(Clone, Debug, PartialEq)]
pub struct Scan {
    /// The intact records, in order.
    pub records: Vec<StepRecord>,
    /// Bytes of the body they span.
    pub intact_len: usize,
    /// What comes after them.
    pub tail: Tail,
}

/// Reads the records of a journal `body` (the bytes after the header, which starts at
/// `base` in the file). Pure: never panics, whatever the bytes.
pub fn scan(body: &[u8], base: u64) -> Scan {
    let mut records = Vec::new();
    let mut at = 0;
    let tail = loop {
        if at == body.len() {
            break Tail::Clean;
        }
        let offset = base + at as u64;
        let damaged = |reason| Tail::Damaged {
            record: records.len(),
            offset,
            reason,
        };
        let frame = match read_frame(&body[at..]) {
            Frame::Whole { len, crc } => (len, crc),
            Frame::TooLong(len) => break damaged(Damage::Length(len)),
            Frame::Short => {
                let rest = &body[at..];
                break if intact_frame_within(&rest[1..]) {
                    damaged(Damage::CutShort)
                } else if length_field_lies(rest) {
                    damaged(Damage::Length(frame_len(rest)))
                } else {
                    Tail::Torn {
                        offset,
                        len: (body.len() - at) as u64,
                    }
                };
            }
        };
        let payload = &body[at + 8..at + 8 + frame.0 as usize];
        if crc32fast::hash(payload) != frame.1 {
            let last = at + 8 + payload.len() == body.len();
            break if last && !payload.is_empty() && payload.iter().all(|&b| b == 0) {
                // The file grew but the record's bytes never came: an unwritten tail.
                Tail::Torn {
                    offset,
                    len: (body.len() - at) as u64,
                }
            } else {
                damaged(Damage::Checksum)
            };
        }
        let Ok(record) = rmp_serde::from_slice::<StepRecord>(payload) else {
            break damaged(Damage::Payload);
        };
        records.push(record);
        at += 8 + frame.0 as usize;
    };
    Scan {
        records,
        intact_len: at,
        tail,
    }
}

/// How the bytes at a record's start read.
enum Frame {
    /// A complete record of a `len`-byte payload with checksum `crc`.
    Whole { len: u32, crc: u32 },
    /// A length no record has.
    TooLong(u32),
    /// Fewer bytes than the record needs.
    Short,
}

fn read_frame(bytes: &[u8]) -> Frame {
    let (Some(len), Some(crc)) = (bytes.get(..4), bytes.get(4..8)) else {
        return Frame::Short;
    };
    let len = u32::from_le_bytes([len[0], len[1], len[2], len[3]]);
    let crc = u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]);
    if len > MAX_RECORD {
        return Frame::TooLong(len);
    }
    if bytes.len() < 8 + len as usize {
        return Frame::Short;
    }
    Frame::Whole { len, crc }
}

fn frame_len(bytes: &[u8]) -> u32 {
    match bytes.get(..4) {
        Some(len) => u32::from_le_bytes([len[0], len[1], len[2], len[3]]),
        None => 0,
    }
}

/// Whether the cut-short record at the start of `bytes` is whole after all, under a damaged
/// length field: some prefix of what follows its header has the record's checksum and is a
/// step record. A record cut short by a crash has no such prefix.
fn length_field_lies(bytes: &[u8]) -> bool {
    let Some(crc) = bytes.get(4..8) else {
        return false;
    };
    let crc = u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]);
    let payload = &bytes[8..];
    let mut hasher = crc32fast::Hasher::new();
    (0..=payload.len()).any(|k| {
        if k > 0 {
            hasher.update(&payload[k - 1..k]);
        }
        hasher.clone().finalize() == crc
            && rmp_serde::from_slice::<StepRecord>(&payload[..k]).is_ok()
    })
}

/// Whether an intact record (checksum and contents) begins at any offset of `bytes`: then a
/// cut-short record before it is damage, not a torn tail.
fn intact_frame_within(bytes: &[u8]) -> bool {
    (0..bytes.len()).any(|at| match read_frame(&bytes[at..]) {
        Frame::Whole { len, crc } => {
            let payload = &bytes[at + 8..at + 8 + len as usize];
            crc32fast::hash(payload) == crc && rmp_serde::from_slice::<StepRecord>(payload).is_ok()
        }
        _ => false,
    })
}

/// An open journal, positioned for appending.
#[derive(Debug)]
pub struct Journal {
    path: PathBuf,
    file: File,
    /// Where the last whole record ends.
    end: u64,
    /// An append failed: the file's end is unknown, so nothing more is appended.
    failed: bool,
}

impl Journal {
    /// Opens (or creates) the journal at `path` for the run `fingerprint`; returns it with its
    /// intact records and whether a torn tail was cut off.
    ///
    /// A damaged record ([`Tail::Damaged`]) is refused with [`JournalError::Damaged`]: the file
    /// stays as it is, a copy is kept beside it, and no record is lost.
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
        let journal = |file, end| Journal {
            path: path.to_owned(),
            file,
            end,
            failed: false,
        };
        if bytes.is_empty() {
            let mut header = Vec::with_capacity(HEADER_LEN as usize);
            header.extend_from_slice(&JOURNAL_MAGIC);
            header.extend_from_slice(&JOURNAL_VERSION.to_le_bytes());
            header.extend_from_slice(&fingerprint.to_le_bytes());
            let written = file.write_all(&header).and_then(|()| file.sync_all());
            if let Err(e) = written {
                // Best effort: an empty file is a journal not begun, a part of a header is not.
                let _ = file.set_len(0);
                return Err(io(e));
            }
            sync_dir(path).map_err(io)?;
            return Ok((journal(file, HEADER_LEN), Vec::new(), false));
        }
        let header = &bytes[..bytes.len().min(HEADER_LEN as usize)];
        if header.len() < HEADER_LEN as usize
            || header[..8] != JOURNAL_MAGIC
            || header[8..12] != JOURNAL_VERSION.to_le_bytes()
        {
            return Err(JournalError::Format {
                path: path.to_owned(),
            });
        }
        let mut found = [0u8; 8];
        found.copy_from_slice(&header[12..20]);
        let found = u64::from_le_bytes(found);
        if found != fingerprint {
            return Err(JournalError::OtherRun {
                path: path.to_owned(),
                found,
                expected: fingerprint,
            });
        }
        let scan = scan(&bytes[HEADER_LEN as usize..], HEADER_LEN);
        let end = HEADER_LEN + scan.intact_len as u64;
        let torn = match scan.tail {
            Tail::Clean => false,
            Tail::Torn { .. } => {
                file.set_len(end).map_err(io)?;
                file.sync_all().map_err(io)?;
                true
            }
            Tail::Damaged {
                record,
                offset,
                reason,
            } => {
                let kept = super::aside::copy_aside(path, "damaged").map_err(io)?;
                return Err(JournalError::Damaged {
                    path: path.to_owned(),
                    record,
                    offset,
                    reason,
                    intact: scan.records.len(),
                    kept,
                });
            }
        };
        file.seek(SeekFrom::Start(end)).map_err(io)?;
        Ok((journal(file, end), scan.records, torn))
    }

    /// Appends `record` and syncs it to disk. After a failed append (a failed write or
    /// `fsync`, e.g. a full disk) the journal refuses every later append: a failed `fsync` is
    /// never retried as if nothing happened; reopening the file finds what is really there.
    pub fn append(&mut self, record: &StepRecord) -> Result<(), JournalError> {
        self.append_all(std::slice::from_ref(record))
    }

    /// Appends `records` with one write and one `fsync` (a journal rewritten whole); the same
    /// failure rule as [`Self::append`].
    pub fn append_all(&mut self, records: &[StepRecord]) -> Result<(), JournalError> {
        if self.failed {
            return Err(JournalError::Failed {
                path: self.path.clone(),
            });
        }
        let mut frames = Vec::new();
        for record in records {
            let payload = rmp_serde::to_vec(record).map_err(|source| JournalError::Encode {
                path: self.path.clone(),
                source,
            })?;
            frames.extend_from_slice(&(payload.len() as u32).to_le_bytes());
            frames.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
            frames.extend_from_slice(&payload);
        }
        let io = |journal: &mut Self, source| {
            journal.failed = true;
            JournalError::Io {
                path: journal.path.clone(),
                source,
            }
        };
        if let Err(source) = self.file.write_all(&frames) {
            // Best effort: cut the part of the records that was written (the next open would
            // cut it as a torn tail anyway).
            let _ = self.file.set_len(self.end);
            return Err(io(self, source));
        }
        if let Err(source) = self.file.sync_data() {
            return Err(io(self, source));
        }
        self.end += frames.len() as u64;
        Ok(())
    }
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
    fn appending_many_at_once_writes_the_bytes_of_appending_them_one_by_one() {
        let dir = tempfile::tempdir().expect("tempdir");
        let (one, all) = (dir.path().join("one.bin"), dir.path().join("all.bin"));
        let (mut j, _, _) = Journal::open(&one, 7).expect("opens");
        for s in 0..5 {
            j.append(&record(s)).expect("appends");
        }
        let (mut j, _, _) = Journal::open(&all, 7).expect("opens");
        let records: Vec<StepRecord> = (0..5).map(record).collect();
        j.append_all(&records).expect("appends");
        assert_eq!(
            std::fs::read(&one).expect("reads"),
            std::fs::read(&all).expect("reads")
        );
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

    fn journal_of(dir: &Path, steps: u32) -> (PathBuf, Vec<u8>) {
        let path = dir.join("journal.bin");
        let (mut j, _, _) = Journal::open(&path, 7).expect("opens");
        for s in 0..steps {
            j.append(&record(s)).expect("appends");
        }
        drop(j);
        let bytes = std::fs::read(&path).expect("reads");
        (path, bytes)
    }

    fn kept_copies(dir: &Path) -> Vec<PathBuf> {
        std::fs::read_dir(dir)
            .expect("lists")
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.to_string_lossy().contains(".damaged-"))
            .collect()
    }

    #[test]
    fn a_damaged_record_in_the_middle_is_reported_and_nothing_is_cut() {
        let dir = tempfile::tempdir().expect("tempdir");
        let (path, mut bytes) = journal_of(dir.path(), 11);
        let record_len = 8 + rmp_serde::to_vec(&record(0)).unwrap().len();
        let fourth = HEADER_LEN as usize + 3 * record_len;
        bytes[fourth + 10] ^= 0x01;
        std::fs::write(&path, &bytes).expect("writes");
        let err = Journal::open(&path, 7).expect_err("damaged");
        let JournalError::Damaged {
            record,
            offset,
            intact,
            ref kept,
            ..
        } = err
        else {
            panic!("{err}");
        };
        assert_eq!((record, offset, intact), (3, fourth as u64, 3));
        assert_eq!(
            std::fs::read(&path).expect("reads"),
            bytes,
            "left untouched"
        );
        assert_eq!(std::fs::read(kept).expect("copy"), bytes);
        assert!(err.to_string().contains(&format!("byte {fourth}")), "{err}");
    }

    #[test]
    fn a_length_pointing_past_the_end_in_the_middle_is_damage_not_a_torn_tail() {
        let dir = tempfile::tempdir().expect("tempdir");
        let (path, mut bytes) = journal_of(dir.path(), 11);
        let record_len = 8 + rmp_serde::to_vec(&record(0)).unwrap().len();
        let fourth = HEADER_LEN as usize + 3 * record_len;
        bytes[fourth + 1] ^= 0x02; // the length grows by 512: past the end of the file
        std::fs::write(&path, &bytes).expect("writes");
        assert!(matches!(
            Journal::open(&path, 7),
            Err(JournalError::Damaged {
                record: 3,
                reason: Damage::CutShort,
                ..
            })
        ));
        assert_eq!(std::fs::read(&path).expect("reads"), bytes);
    }

    #[test]
    fn every_single_byte_flip_is_detected_and_no_byte_is_cut() {
        let dir = tempfile::tempdir().expect("tempdir");
        let (path, bytes) = journal_of(dir.path(), 3);
        for at in 0..bytes.len() {
            for flip in [0x01u8, 0x02, 0x04, 0x08, 0x10, 0x20, 0x40, 0x80, 0xff] {
                let mut flipped = bytes.clone();
                flipped[at] ^= flip;
                std::fs::write(&path, &flipped).expect("writes");
                let opened = Journal::open(&path, 7);
                assert!(opened.is_err(), "byte {at} ^ {flip:#04x} went unnoticed");
                assert_eq!(
                    std::fs::read(&path).expect("reads"),
                    flipped,
                    "byte {at} ^ {flip:#04x}: the file was changed"
                );
                for copy in kept_copies(dir.path()) {
                    std::fs::remove_file(copy).expect("removes");
                }
            }
        }
    }

    #[test]
    fn every_cut_of_the_last_record_is_a_torn_tail() {
        let dir = tempfile::tempdir().expect("tempdir");
        let (path, bytes) = journal_of(dir.path(), 3);
        let record_len = 8 + rmp_serde::to_vec(&record(0)).unwrap().len();
        for cut in 1..record_len {
            std::fs::write(&path, &bytes[..bytes.len() - cut]).expect("writes");
            let (_, records, torn) = Journal::open(&path, 7).expect("a torn tail opens");
            assert_eq!(records, vec![record(0), record(1)], "cut {cut}");
            assert!(torn);
            assert_eq!(
                std::fs::metadata(&path).expect("exists").len() as usize,
                bytes.len() - record_len
            );
        }
    }

    #[test]
    fn an_append_after_a_failed_one_is_refused() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("journal.bin");
        let (mut j, _, _) = Journal::open(&path, 7).expect("opens");
        j.failed = true;
        assert!(matches!(
            j.append(&record(0)),
            Err(JournalError::Failed { .. })
        ));
    }

    proptest::proptest! {
        #[test]
        fn scanning_any_bytes_never_panics(body in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..400)) {
            let scan = scan(&body, HEADER_LEN);
            proptest::prop_assert!(scan.intact_len <= body.len());
        }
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
