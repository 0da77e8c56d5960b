//! The snapshot section: a belief snapshot at `P` particles on the factored OTD model, written
//! and restored ([`crate::store::snapshot`]).
//!
//! Guarantees: the belief is the learner's after one real step (Get-Tool(0) from the start,
//! observed in the tool room with tool 0), where every accepted particle holds its own networks:
//! the worst case for the file's size. The write is the real one (temp file, fsync, rename,
//! directory fsync) into `dir`, which is removed afterwards; the restore reads, checks, fits the
//! snapshot to the journal and rebuilds a `LearnerCore`, and whether its belief digest is the
//! original's is reported.

use std::time::Instant;

use robrl_actors::episode::StepResult;
use robrl_actors::learner::prior::PriorEnsemble;
use robrl_actors::learner::{BeliefSettings, LearnerCore};
use robrl_domains::{FeatureVec, Otd};

use super::{Figures, fields};
use crate::store::snapshot::{
    self, CURRENT, Generation, JournalChain, SnapshotError, read_generation,
};

/// The snapshot figures at `particles` particles, written into `dir`.
pub fn figures(
    prior: &PriorEnsemble,
    particles: usize,
    dir: &std::path::Path,
) -> Result<Figures, SnapshotError> {
    let io = |source| SnapshotError::Io {
        path: dir.to_path_buf(),
        source,
    };
    std::fs::create_dir_all(dir).map_err(io)?;
    let otd = Otd::with_order([0, 1, 2]);
    let settings = BeliefSettings {
        particles,
        ..BeliefSettings::default()
    };
    let mut core = LearnerCore::new(otd.clone(), prior, settings.clone(), 0, 5);
    let step = StepResult {
        reward: -1.0,
        terminal: false,
        simulations: 0,
        missed_deadline: false,
    };
    let _ = core.step(0, &FeatureVec::from_slice(&[0, 1, 0, 0, 0]), &step);
    let image = core.image();
    let started = Instant::now();
    let path = snapshot::write(dir, 1, &JournalChain::default(), &image)?;
    let write_s = started.elapsed().as_secs_f64();
    let bytes = std::fs::metadata(&path).map_err(io)?.len();
    let started = Instant::now();
    let generation = read_generation(dir, CURRENT);
    let read_s = started.elapsed().as_secs_f64();
    let restored = match generation {
        Generation::Read(snap) if snap.fits(1, &[]).is_ok() => {
            LearnerCore::restore(otd, prior, settings, 0, 5, &snap.image).ok()
        }
        _ => None,
    };
    let restore_s = started.elapsed().as_secs_f64();
    let equal = restored
        .as_ref()
        .is_some_and(|r| r.belief().digest() == core.belief().digest());
    let _ = std::fs::remove_dir_all(dir);
    let mut figures = Figures::default();
    figures.set(fields::SNAPSHOT_SETS, image.sets.len() as u64);
    figures.number(fields::SNAPSHOT_FILE_MIB, bytes as f64 / MIB);
    figures.number(fields::SNAPSHOT_WRITE_MS, write_s * 1e3);
    figures.number(fields::SNAPSHOT_RESTORE_MS, restore_s * 1e3);
    figures.number(fields::SNAPSHOT_READ_MS, read_s * 1e3);
    figures.set(fields::SNAPSHOT_DIGEST_EQUAL, equal);
    Ok(figures)
}

/// Bytes in a MiB.
pub(crate) const MIB: f64 = 1024.0 * 1024.0;
