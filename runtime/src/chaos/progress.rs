//! A run's progress as seen from outside: the records of its journal (`<out>/journal.bin`).
//!
//! Each real step the learner journals appends one record (the format is documented in the
//! runtime's journal module: a 20-byte header that starts with `RBRLJRNL`, then records of a
//! `u32` LE length, a `u32` CRC and the payload). [`count_records`] counts the complete records
//! of a file's bytes; a file that is not such a journal counts its growths instead, so the
//! campaign still times its faults to the run's progress.
//!
//! Guarantees: [`Watcher::poll`] never fails (a missing or unreadable file is no progress); the
//! record count it reports never goes down (a torn tail the learner cuts is no progress); the
//! instant each record count was first seen is kept.

use std::path::PathBuf;
use std::time::Instant;

/// `b"RBRLJRNL"`, the journal's magic.
pub const JOURNAL_MAGIC: &[u8; 8] = b"RBRLJRNL";
/// Bytes before the first record.
pub const HEADER_LEN: usize = 20;
/// Records longer than this end the count (a damaged length).
const MAX_RECORD: usize = 1 << 20;

/// The complete records of a journal's `bytes`, or `None` when they are not a journal.
pub fn count_records(bytes: &[u8]) -> Option<u64> {
    if bytes.len() < HEADER_LEN {
        return JOURNAL_MAGIC
            .starts_with(&bytes[..bytes.len().min(JOURNAL_MAGIC.len())])
            .then_some(0);
    }
    if &bytes[..JOURNAL_MAGIC.len()] != JOURNAL_MAGIC {
        return None;
    }
    let mut at = HEADER_LEN;
    let mut records = 0;
    while let Some(len) = bytes.get(at..at + 4) {
        let len = u32::from_le_bytes([len[0], len[1], len[2], len[3]]) as usize;
        if len > MAX_RECORD || bytes.len() < at + 8 + len {
            break;
        }
        at += 8 + len;
        records += 1;
    }
    Some(records)
}

/// Watches one journal file.
#[derive(Debug)]
pub struct Watcher {
    path: PathBuf,
    size: u64,
    records: u64,
    /// `reached[k]`: when the count was first seen at `k + 1` or more.
    reached: Vec<Instant>,
}

impl Watcher {
    /// Watches `path` (which need not exist yet).
    pub fn new(path: PathBuf) -> Self {
        Self {
            path,
            size: 0,
            records: 0,
            reached: Vec::new(),
        }
    }

    /// Looks at the file; whether new records appeared since the last poll.
    pub fn poll(&mut self, now: Instant) -> bool {
        let Ok(meta) = std::fs::metadata(&self.path) else {
            return false;
        };
        if meta.len() == self.size {
            return false;
        }
        let grew_bytes = meta.len() > self.size;
        self.size = meta.len();
        let count = match std::fs::read(&self.path) {
            Ok(bytes) => {
                self.size = bytes.len() as u64;
                count_records(&bytes).unwrap_or(self.records + u64::from(grew_bytes))
            }
            Err(_) => return false,
        };
        if count <= self.records {
            return false;
        }
        for _ in self.records..count {
            self.reached.push(now);
        }
        self.records = count;
        true
    }

    /// Records seen so far.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// When the journal first held `records` records (records >= 1).
    pub fn reached(&self, records: u64) -> Option<Instant> {
        let index = usize::try_from(records.checked_sub(1)?).ok()?;
        self.reached.get(index).copied()
    }

    /// When the last new record was seen.
    pub fn last_growth(&self) -> Option<Instant> {
        self.reached.last().copied()
    }

    /// Milliseconds between consecutive new records (one per record after the first that
    /// arrived alone).
    pub fn intervals_ms(&self) -> Vec<u64> {
        self.reached
            .windows(2)
            .filter(|w| w[1] > w[0])
            .map(|w| w[1].duration_since(w[0]).as_millis() as u64)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn journal(records: &[&[u8]]) -> Vec<u8> {
        let mut bytes = JOURNAL_MAGIC.to_vec();
        bytes.extend_from_slice(&1u32.to_le_bytes());
        bytes.extend_from_slice(&7u64.to_le_bytes());
        for payload in records {
            bytes.extend_from_slice(&(payload.len() as u32).to_le_bytes());
            bytes.extend_from_slice(&0u32.to_le_bytes());
            bytes.extend_from_slice(payload);
        }
        bytes
    }

    #[test]
    fn complete_records_are_counted_and_a_torn_tail_is_not() {
        let bytes = journal(&[b"abc", b"", b"defgh"]);
        assert_eq!(count_records(&bytes), Some(3));
        assert_eq!(count_records(&bytes[..bytes.len() - 1]), Some(2));
        assert_eq!(count_records(&bytes[..HEADER_LEN]), Some(0));
        assert_eq!(count_records(&bytes[..5]), Some(0));
        assert_eq!(count_records(b""), Some(0));
        assert_eq!(count_records(b"not a journal at all, no"), None);
        assert_eq!(count_records(b"RBRX"), None);
    }

    #[test]
    fn the_watcher_counts_growth_and_remembers_when() {
        let dir = tempfile::tempdir().expect("a temp dir");
        let path = dir.path().join("journal.bin");
        let mut watcher = Watcher::new(path.clone());
        let t0 = Instant::now();
        assert!(!watcher.poll(t0));
        std::fs::write(&path, journal(&[b"a"])).expect("written");
        assert!(watcher.poll(t0));
        assert!(!watcher.poll(t0), "no change, no progress");
        let t1 = t0 + std::time::Duration::from_millis(40);
        std::fs::write(&path, journal(&[b"a", b"b", b"c"])).expect("written");
        assert!(watcher.poll(t1));
        assert_eq!(watcher.records(), 3);
        assert_eq!(watcher.reached(1), Some(t0));
        assert_eq!(watcher.reached(3), Some(t1));
        assert_eq!(watcher.reached(0), None);
        assert_eq!(watcher.intervals_ms(), vec![40]);
        // A cut tail never lowers the count.
        std::fs::write(&path, journal(&[b"a"])).expect("written");
        assert!(!watcher.poll(t1));
        assert_eq!(watcher.records(), 3);
        assert_eq!(watcher.last_growth(), Some(t1));
    }
}
