//! Prior ensembles on disk: train once, cache by configuration, reject anything corrupt or
//! made for something else.
//!
//! A cached prior lives at `CACHE/<domain>-<variant>-<key>.prior`, where the key is a checksum
//! of the header it must have (domain, variant, domain parameters, shapes, training settings),
//! so a changed setting never silently reuses an old prior. The file itself is the ensemble's
//! own encoding ([`PriorEnsemble::to_bytes`]), header included.
//!
//! Guarantees: files are written atomically ([`super::write_atomic`]: temp file, fsync, rename,
//! directory fsync); a read checks the file's header against the one wanted, so a corrupt file
//! or one trained for something else is a typed [`PriorStoreError::Invalid`], never used and
//! never silently replaced.

use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};

use robrl_actors::learner::Variant;
use robrl_actors::learner::mlp::MlpError;
use robrl_actors::learner::prior::{
    PriorEnsemble, PriorError, PriorHeader, PriorTraining, expected_header, train_ensemble,
};
use robrl_domains::FactoredPomdp;

use super::atomic::{WriteError, write_atomic};

/// Errors of the prior store; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum PriorStoreError {
    /// Could not read or write the file.
    #[error("prior {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not a valid prior, or not the one wanted.
    #[error("prior {path}: {source}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: PriorError,
    },
    /// Training failed.
    #[error("training the prior failed: {0}")]
    Training(#[source] MlpError),
}

/// The cache file of the prior with `header`.
pub fn cache_path(cache: &Path, header: &PriorHeader) -> PathBuf {
    // A header is strings, numbers and lists of them: msgpack encodes it or the process is
    // out of memory, so there is no error to report (and no fallback to hide one).
    let encoded = rmp_serde::to_vec_named(header).expect("a prior header always encodes");
    let key = crc32fast::hash(&encoded);
    cache.join(format!(
        "{}-{}-{key:08x}.prior",
        header.domain,
        header.variant.name()
    ))
}

/// Reads a prior and checks it against `expected`.
pub fn read_prior(path: &Path, expected: &PriorHeader) -> Result<PriorEnsemble, PriorStoreError> {
    let bytes = fs::read(path).map_err(|source| PriorStoreError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let invalid = |source| PriorStoreError::Invalid {
        path: path.to_path_buf(),
        source,
    };
    let prior = PriorEnsemble::from_bytes(&bytes).map_err(invalid)?;
    prior.header.check_matches(expected).map_err(invalid)?;
    Ok(prior)
}

/// Writes a prior atomically.
pub fn write_prior(path: &Path, prior: &PriorEnsemble) -> Result<(), PriorStoreError> {
    let bytes = prior
        .to_bytes()
        .map_err(|source| PriorStoreError::Invalid {
            path: path.to_path_buf(),
            source,
        })?;
    write_atomic(path, "tmp", |tmp| {
        let mut file = File::create(tmp)?;
        file.write_all(&bytes)?;
        file.sync_all()
    })
    .map_err(|WriteError { path, source }| PriorStoreError::Io { path, source })
}

/// Whether a prior came from the cache or was trained now.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Provenance {
    /// Loaded from the cache.
    Cached,
    /// Trained and written to the cache.
    Trained,
}

/// The prior for `domain` and `variant`: from the cache when present, else trained (on `jobs`
/// threads, `on_epoch` after every epoch) and cached. A cached file that is corrupt or does not
/// match is an error, never silently replaced.
pub fn load_or_train<D: FactoredPomdp + Sync>(
    domain: &D,
    variant: Variant,
    training: &PriorTraining,
    params: Vec<(String, String)>,
    cache: &Path,
    jobs: usize,
    on_epoch: &(dyn Fn() + Sync),
) -> Result<(PriorEnsemble, PathBuf, Provenance), PriorStoreError> {
    let header = expected_header(domain, variant, training, params.clone());
    let path = cache_path(cache, &header);
    if path.exists() {
        return Ok((read_prior(&path, &header)?, path, Provenance::Cached));
    }
    let prior = train_ensemble(domain, variant, training, params, jobs, on_epoch)
        .map_err(PriorStoreError::Training)?;
    write_prior(&path, &prior)?;
    Ok((prior, path, Provenance::Trained))
}
