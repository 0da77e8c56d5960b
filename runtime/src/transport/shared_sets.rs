//! The belief's network sets in shared memory: two slot files of a run in `/dev/shm`, which the
//! learner's set store writes in place (the update's output) and the planner maps read-only,
//! so a belief is published by sending its particle table and the slot's name and generation
//! (the arena of [`crate::wire::arena`] with `sets_slot != 0`), not 277 MiB of weights.
//!
//! A slot file is a 64-byte header (magic, float capacity, generation) then the sets, laid out
//! as the learner's [`SetStore`](robrl_actors::learner::SetStore) lays them out. Guarantees:
//! - Names: `/dev/shm/<run file prefix>belief_sets_<slot>`, so the run's cleanup
//!   (`remove_run_files`) removes them with the iceoryx2 files; created `0600` (the run's owner
//!   only) and never unlinked by a learner, so a restarted learner or planner opens the same
//!   file.
//! - The file is reserved whole when it is opened for writing (`posix_fallocate`): a full
//!   `/dev/shm` is a one-line error at start (the learner then publishes its sets inline), never
//!   a `SIGBUS` in the middle of an update.
//! - Generations: a writer makes the slot's generation odd before it writes a set
//!   ([`SetMemory::begin_write`]) and even when the sets are complete; the generation survives
//!   the writer (it is in the file), so it only ever grows and a reader that saw generation `g`
//!   complete can tell by one load whether the slot still holds those sets.
//!
//! Why a reader may borrow floats another process could write: the learner writes a slot only
//! in the update after the one that completed it, and it updates only once the action planned
//! on the newer belief came back (lockstep: see docs/transport.md, "The belief path"). A
//! planner that is late anyway (a restarted one, a slow one) reads floats that may change under
//! it: never out of bounds (the indices and shapes come from the iceoryx2 sample, which nobody
//! writes once sent), and the generation check after planning throws such a plan away.

#![allow(unsafe_code)]

use std::fs::{File, OpenOptions};
use std::os::unix::fs::OpenOptionsExt;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

use memmap2::{Mmap, MmapMut};
use robrl_actors::learner::{SetMemory, SharedSets};

use crate::wire::RunPrefix;

/// Slots per run: the belief being planned on and the one being written.
pub const SLOTS: u32 = 2;

/// `b"RBLSETS1"` little-endian.
const MAGIC: u64 = u64::from_le_bytes(*b"RBLSETS1");
/// Bytes before the floats (one cache line: the floats start 64-byte aligned).
const HEADER_BYTES: usize = 64;
const MAGIC_AT: usize = 0;
const FLOATS_AT: usize = 8;
const GENERATION_AT: usize = 16;

/// A slot file that cannot be made, opened or mapped, or is not a slot of this run's size.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SlotError {
    /// A system call on the file failed.
    #[error("belief slot {path}: {op}: {message}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What was done.
        op: &'static str,
        /// The failure's kind.
        kind: std::io::ErrorKind,
        /// The failure, as the system said it.
        message: String,
    },
    /// The file is not a slot (its magic) or smaller than its header says.
    #[error("belief slot {path} is not a slot file of this run ({reason})")]
    NotASlot {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: &'static str,
    },
    /// A slot smaller than the belief that names it.
    #[error("belief slot {slot} holds {have} floats, the belief needs {need}")]
    TooSmall {
        /// The slot.
        slot: u32,
        /// Floats needed.
        need: usize,
        /// Floats it holds.
        have: usize,
    },
    /// A slot number beyond [`SLOTS`].
    #[error("belief slot {slot} does not exist (a run has {SLOTS})")]
    NoSuchSlot {
        /// The slot.
        slot: u32,
    },
}

/// Where slot `slot` of the run `prefix` lives.
pub fn slot_path(prefix: &RunPrefix, slot: u32) -> PathBuf {
    PathBuf::from("/dev/shm").join(format!("{}belief_sets_{slot}", prefix.file_prefix()))
}

fn checked_slot(slot: u32) -> Result<u32, SlotError> {
    if slot < SLOTS {
        Ok(slot)
    } else {
        Err(SlotError::NoSuchSlot { slot })
    }
}

fn io(path: &std::path::Path, op: &'static str) -> impl FnOnce(std::io::Error) -> SlotError {
    let path = path.to_path_buf();
    move |e| SlotError::Io {
        path,
        op,
        kind: e.kind(),
        message: e.to_string(),
    }
}

/// The generation word of a mapped slot.
///
/// # Safety
/// `base` must be the start of a live mapping of at least [`HEADER_BYTES`] bytes, page-aligned
/// (so `base + GENERATION_AT` is 8-byte aligned), that lives as long as the returned reference.
unsafe fn generation_word<'a>(base: *const u8) -> &'a AtomicU64 {
    // SAFETY: by the caller's contract the 8 bytes at GENERATION_AT are inside the mapping and
    // aligned; every process touches them only through atomic operations.
    unsafe { AtomicU64::from_ptr(base.add(GENERATION_AT).cast::<u64>().cast_mut()) }
}

fn read_u64(bytes: &[u8], at: usize) -> u64 {
    let mut word = [0u8; 8];
    word.copy_from_slice(&bytes[at..at + 8]);
    u64::from_le_bytes(word)
}

/// A slot mapped for writing: the learner's [`SetMemory`].
#[derive(Debug)]
pub struct SlotWriter {
    map: MmapMut,
    slot: u32,
    floats: usize,
}

impl SlotWriter {
    /// Opens (creating it if need be) slot `slot` of `prefix` with room for `floats` floats,
    /// reserving the whole file now. A file left by an earlier learner of the run keeps its
    /// generation.
    pub fn open(prefix: &RunPrefix, slot: u32, floats: usize) -> Result<Self, SlotError> {
        let slot = checked_slot(slot)?;
        let path = slot_path(prefix, slot);
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .mode(0o600)
            .open(&path)
            .map_err(io(&path, "open"))?;
        let bytes = floats
            .checked_mul(4)
            .and_then(|b| b.checked_add(HEADER_BYTES))
            .ok_or(SlotError::NotASlot {
                path: path.clone(),
                reason: "too large",
            })?;
        let len = file.metadata().map_err(io(&path, "stat"))?.len();
        if len < bytes as u64 {
            file.set_len(bytes as u64).map_err(io(&path, "resize"))?;
        }
        nix::fcntl::posix_fallocate(&file, 0, bytes as i64)
            .map_err(|e| io(&path, "reserve")(std::io::Error::from(e)))?;
        // SAFETY: the file is this run's own (0600, named by the run's prefix); the mapping is
        // shared with the run's planner, which only reads it (see the module doc for why its
        // reads of floats being written stay in bounds and are detected).
        let mut map = unsafe { MmapMut::map_mut(&file) }.map_err(io(&path, "map"))?;
        let magic = read_u64(&map, MAGIC_AT);
        if magic != MAGIC {
            map[..HEADER_BYTES].fill(0);
            map[MAGIC_AT..MAGIC_AT + 8].copy_from_slice(&MAGIC.to_le_bytes());
        }
        map[FLOATS_AT..FLOATS_AT + 8].copy_from_slice(&(floats as u64).to_le_bytes());
        Ok(Self { map, slot, floats })
    }

    fn generation(&self) -> &AtomicU64 {
        // SAFETY: `map` is a live, page-aligned mapping of at least HEADER_BYTES bytes that
        // lives as long as `self`.
        unsafe { generation_word(self.map.as_ptr()) }
    }
}

impl SetMemory for SlotWriter {
    fn floats(&self) -> &[f32] {
        bytemuck::cast_slice(&self.map[HEADER_BYTES..HEADER_BYTES + self.floats * 4])
    }

    fn floats_mut(&mut self) -> &mut [f32] {
        let floats = self.floats;
        bytemuck::cast_slice_mut(&mut self.map[HEADER_BYTES..HEADER_BYTES + floats * 4])
    }

    fn begin_write(&mut self) {
        let word = self.generation();
        let now = word.load(Ordering::Acquire);
        // Odd while writing; a writer that died mid-write left it odd already.
        word.store(now + 1 + (now & 1), Ordering::Release);
    }

    fn end_write(&mut self) {
        let word = self.generation();
        let now = word.load(Ordering::Acquire);
        word.store((now | 1) + 1, Ordering::Release);
    }

    fn shared(&self) -> SharedSets {
        SharedSets {
            slot: self.slot,
            generation: self.generation().load(Ordering::Acquire),
        }
    }
}

/// A slot mapped read-only: what the planner reads a belief's sets from.
#[derive(Debug)]
pub struct SlotReader {
    map: Mmap,
    floats: usize,
}

impl SlotReader {
    /// Maps slot `slot` of `prefix` as it is now.
    pub fn open(prefix: &RunPrefix, slot: u32) -> Result<Self, SlotError> {
        let slot = checked_slot(slot)?;
        let path = slot_path(prefix, slot);
        let file = File::open(&path).map_err(io(&path, "open"))?;
        // SAFETY: see `SlotWriter::open`: read-only here, and the module doc for the reads of a
        // slot being written.
        let map = unsafe { Mmap::map(&file) }.map_err(io(&path, "map"))?;
        let not_a_slot = |reason| SlotError::NotASlot {
            path: path.clone(),
            reason,
        };
        if map.len() < HEADER_BYTES {
            return Err(not_a_slot("shorter than its header"));
        }
        if read_u64(&map, MAGIC_AT) != MAGIC {
            return Err(not_a_slot("magic"));
        }
        let floats = usize::try_from(read_u64(&map, FLOATS_AT)).unwrap_or(usize::MAX);
        if (map.len() - HEADER_BYTES) / 4 < floats {
            return Err(not_a_slot("shorter than its floats"));
        }
        Ok(Self { map, floats })
    }

    /// The slot's floats.
    pub fn floats(&self) -> &[f32] {
        bytemuck::cast_slice(&self.map[HEADER_BYTES..HEADER_BYTES + self.floats * 4])
    }

    /// Its generation now (odd while the learner writes it).
    pub fn generation(&self) -> u64 {
        // SAFETY: `map` is a live, page-aligned mapping of at least HEADER_BYTES bytes (checked
        // in `open`) that lives as long as `self`.
        unsafe { generation_word(self.map.as_ptr()) }.load(Ordering::Acquire)
    }
}

/// The planner's maps of a run's slots, opened when a belief first names them and opened
/// again when one is too small for the belief that names it (a learner of more particles).
#[derive(Debug)]
pub struct SlotMaps {
    prefix: RunPrefix,
    slots: [Option<SlotReader>; SLOTS as usize],
}

impl SlotMaps {
    /// No slot mapped yet.
    pub fn new(prefix: RunPrefix) -> Self {
        Self {
            prefix,
            slots: [None, None],
        }
    }

    /// Slot `slot`, holding at least `floats` floats.
    pub fn slot(&mut self, slot: u32, floats: usize) -> Result<&SlotReader, SlotError> {
        let index = checked_slot(slot)? as usize;
        let fits = self.slots[index]
            .as_ref()
            .is_some_and(|s| s.floats().len() >= floats);
        if !fits {
            let reader = SlotReader::open(&self.prefix, slot)?;
            if reader.floats().len() < floats {
                return Err(SlotError::TooSmall {
                    slot,
                    need: floats,
                    have: reader.floats().len(),
                });
            }
            self.slots[index] = Some(reader);
        }
        Ok(self.slots[index].as_ref().expect("opened above"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Cleanup(RunPrefix);

    impl Drop for Cleanup {
        fn drop(&mut self) {
            for slot in 0..SLOTS {
                let _ = std::fs::remove_file(slot_path(&self.0, slot));
            }
        }
    }

    #[test]
    fn a_reader_sees_what_the_writer_wrote_and_each_generation_it_completed() {
        let prefix = RunPrefix::unique("slots").expect("valid");
        let _cleanup = Cleanup(prefix.clone());
        let mut writer = SlotWriter::open(&prefix, 1, 40).expect("opens");
        assert_eq!(writer.shared().generation, 0);
        writer.begin_write();
        writer.floats_mut()[..3].copy_from_slice(&[1.0, -2.5, 3.0]);
        let mut maps = SlotMaps::new(prefix.clone());
        let reader = maps.slot(1, 40).expect("maps");
        assert_eq!(reader.generation(), 1, "odd while written");
        writer.end_write();
        assert_eq!(reader.generation(), 2);
        assert_eq!(&reader.floats()[..3], &[1.0, -2.5, 3.0]);
        assert_eq!(reader.floats().as_ptr() as usize % 64, 0, "a cache line");
        let meta = std::fs::metadata(slot_path(&prefix, 1)).expect("exists");
        use std::os::unix::fs::PermissionsExt;
        assert_eq!(meta.permissions().mode() & 0o777, 0o600);

        // A writer that died mid-write: the next one starts from the odd generation.
        writer.begin_write();
        drop(writer);
        let mut again = SlotWriter::open(&prefix, 1, 40).expect("opens the same file");
        assert_eq!(again.shared().generation, 3);
        assert_eq!(&again.floats()[..3], &[1.0, -2.5, 3.0], "contents kept");
        again.begin_write();
        again.end_write();
        assert_eq!(
            again.shared().generation,
            6,
            "past the torn 3: only ever grows"
        );
        assert_eq!(maps.slot(1, 40).expect("mapped").generation(), 6);
    }

    #[test]
    fn a_missing_foreign_or_short_slot_is_a_one_line_error() {
        let prefix = RunPrefix::unique("slots").expect("valid");
        let _cleanup = Cleanup(prefix.clone());
        let mut maps = SlotMaps::new(prefix.clone());
        let missing = maps.slot(0, 1).expect_err("nothing there");
        assert!(missing.to_string().contains("belief_sets_0"), "{missing}");
        assert!(matches!(
            missing,
            SlotError::Io {
                kind: std::io::ErrorKind::NotFound,
                ..
            }
        ));
        assert!(matches!(
            maps.slot(2, 1),
            Err(SlotError::NoSuchSlot { slot: 2 })
        ));
        std::fs::write(slot_path(&prefix, 0), vec![7u8; 100]).expect("writes");
        let foreign = SlotReader::open(&prefix, 0).expect_err("not a slot");
        assert!(foreign.to_string().contains("magic"), "{foreign}");
        std::fs::remove_file(slot_path(&prefix, 0)).expect("removes");
        drop(SlotWriter::open(&prefix, 0, 8).expect("opens"));
        assert!(matches!(
            maps.slot(0, 9),
            Err(SlotError::TooSmall {
                slot: 0,
                need: 9,
                have: 8
            })
        ));
        assert_eq!(maps.slot(0, 8).expect("fits").floats().len(), 8);
    }
}
