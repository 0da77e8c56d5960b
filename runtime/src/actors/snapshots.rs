//! When the learner takes belief snapshots ([`crate::store::snapshot`]) and how it starts
//! from one.
//!
//! Guarantees:
//! - A snapshot is taken after every episode end and after every `learner.snapshot_every`
//!   journal records since the last one (none at all with `learner.snapshot_every = 0`), of the learner's state right after the record it
//!   covers. Taking one copies no weights (the image shares the belief's `Arc`s) and the file
//!   is written by one background thread, so neither a step nor a heartbeat waits for the
//!   disk; at most one write is in flight (the next waits for it). A failed write is logged and
//!   changes nothing else: the journal stays the truth, and the older generation stays.
//! - A snapshot's temporary left by a killed learner is removed when the next one starts.
//! - At start, [`SnapshotKeeper::restore`] tries the generations newest first and takes the
//!   first that is whole, fits the journal (the fit rule of [`crate::store::snapshot`]) and
//!   restores into the run's learner; each one passed over is logged with its reason (a
//!   damaged one with its file and byte offset, and kept aside). None: the whole journal is
//!   replayed. So a snapshot can only shorten the replay, never change the belief.

use std::path::{Path, PathBuf};
use std::thread::JoinHandle;

use robrl_actors::learner::{ImageError, LearnerImage};

use crate::store::StepRecord;
use crate::store::snapshot::{
    self, GENERATIONS, Generation, JournalChain, SnapshotError, read_generation,
};

/// The learner's snapshots: where, how often, the journal they cover, the write in flight.
#[derive(Debug)]
pub struct SnapshotKeeper {
    dir: PathBuf,
    fingerprint: u64,
    every: u64,
    chain: JournalChain,
    since: u64,
    writing: Option<JoinHandle<Result<PathBuf, SnapshotError>>>,
    written: u64,
}

impl SnapshotKeeper {
    /// The snapshots in `dir` of the run `fingerprint`, one every `every` records; `journal`:
    /// the records the journal holds at start.
    /// Temporaries of a killed writer (an earlier learner's, whose pid is gone) are removed.
    pub fn new(dir: &Path, fingerprint: u64, every: u64, journal: &[StepRecord]) -> Self {
        match crate::store::remove_stale_temporaries(dir) {
            Ok(removed) if !removed.is_empty() => {
                tracing::info!(?removed, "removed the temporaries of killed writers");
            }
            Ok(_) => {}
            Err(e) => tracing::warn!("looking for stale temporaries in {}: {e}", dir.display()),
        }
        Self {
            dir: dir.to_path_buf(),
            fingerprint,
            every,
            chain: JournalChain::of(journal),
            since: 0,
            writing: None,
            written: 0,
        }
    }

    /// The first snapshot generation that is whole, fits `journal` and that `restore` accepts,
    /// with the number of records it covers; `None` when none does (replay everything).
    pub fn restore<T>(
        &self,
        journal: &[StepRecord],
        mut restore: impl FnMut(&LearnerImage) -> Result<T, ImageError>,
    ) -> Option<(T, usize)> {
        for name in GENERATIONS {
            let snap = match read_generation(&self.dir, name) {
                Generation::Absent => continue,
                Generation::Read(snap) => snap,
                Generation::Damaged { path, damage, kept } => {
                    tracing::warn!(
                        file = %path.display(),
                        offset = damage.offset(),
                        kept = ?kept,
                        "belief snapshot {}: {damage} at byte {}; kept aside, not used",
                        path.display(),
                        damage.offset()
                    );
                    continue;
                }
                Generation::Unreadable { path, source } => {
                    tracing::warn!(file = %path.display(), "belief snapshot unreadable: {source}");
                    continue;
                }
            };
            if let Err(misfit) = snap.fits(self.fingerprint, journal) {
                tracing::warn!("belief snapshot {name} passed over: {misfit}");
                continue;
            }
            match restore(&snap.image) {
                Ok(restored) => {
                    tracing::info!(
                        records = snap.records,
                        journal = journal.len(),
                        "belief restored from snapshot {name}"
                    );
                    return Some((restored, snap.records as usize));
                }
                Err(why) => tracing::warn!("belief snapshot {name} passed over: {why}"),
            }
        }
        None
    }

    /// `records` journal records after the snapshot restored (or all, without one) are still
    /// to replay: they count toward the next snapshot.
    pub fn pending(&mut self, records: u64) {
        self.since = records;
    }

    /// A record was journaled: the chain goes on.
    pub fn journaled(&mut self, record: &StepRecord) {
        self.chain.push(record);
        self.since += 1;
    }

    /// Whether a snapshot is due now: after an episode end, or `every` records since the last
    /// (never with `every == 0`: snapshots off).
    pub fn due(&self, episode_ended: bool) -> bool {
        self.every > 0 && self.since > 0 && (episode_ended || self.since >= self.every)
    }

    /// Takes a snapshot of `image` (the learner's state after the records journaled so far),
    /// written in the background once the write before it is done.
    pub fn take(&mut self, image: LearnerImage) {
        self.settle();
        let (dir, fingerprint, chain) = (self.dir.clone(), self.fingerprint, self.chain.clone());
        self.since = 0;
        let spawned = std::thread::Builder::new()
            .name("snapshot".into())
            .spawn(move || snapshot::write(&dir, fingerprint, &chain, &image));
        match spawned {
            Ok(handle) => self.writing = Some(handle),
            Err(e) => tracing::warn!("no thread for the belief snapshot: {e}"),
        }
    }

    /// Waits for the write in flight, logging how it ended.
    pub fn settle(&mut self) {
        let Some(handle) = self.writing.take() else {
            return;
        };
        match handle.join() {
            Ok(Ok(path)) => {
                self.written += 1;
                tracing::debug!(file = %path.display(), "belief snapshot written");
            }
            Ok(Err(e)) => tracing::warn!("belief snapshot not written: {e}"),
            Err(_) => tracing::warn!("belief snapshot writer panicked"),
        }
    }

    /// Snapshots written (and waited for) so far.
    pub fn written(&self) -> u64 {
        self.written
    }
}

impl Drop for SnapshotKeeper {
    fn drop(&mut self) {
        self.settle();
    }
}
