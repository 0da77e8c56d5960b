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
//! never silently replaced; a prior trained with other settings or domain parameters is a
//! [`PriorStoreError::Mismatch`] naming every differing value, file's and run's side by side.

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
    /// The file is a valid prior trained with other settings or domain parameters.
    #[error("prior {path} was trained with {}", differences.join("; "))]
    Mismatch {
        /// The file.
        path: PathBuf,
        /// Each differing value: `epochs = 200, this run has epochs = 300`.
        differences: Vec<String>,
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
    let same_kind =
        prior.header.domain == expected.domain && prior.header.variant == expected.variant;
    let differences = if same_kind {
        header_differences(&prior.header, expected)
    } else {
        Vec::new()
    };
    if !differences.is_empty() {
        return Err(PriorStoreError::Mismatch {
            path: path.to_path_buf(),
            differences,
        });
    }
    prior.header.check_matches(expected).map_err(invalid)?;
    Ok(prior)
}

/// Every training setting and domain parameter in which `found` (a file's header) differs from
/// `expected`, as `name = found, this run has name = expected`.
pub fn header_differences(found: &PriorHeader, expected: &PriorHeader) -> Vec<String> {
    let mut differences = Vec::new();
    let mut compare = |name: &str, found: String, expected: String| {
        if found != expected {
            differences.push(format!(
                "{name} = {found}, this run has {name} = {expected}"
            ));
        }
    };
    let (f, e) = (&found.training, &expected.training);
    compare("epochs", f.epochs.to_string(), e.epochs.to_string());
    compare("samples", f.samples.to_string(), e.samples.to_string());
    compare(
        "lr",
        f.learning_rate.to_string(),
        e.learning_rate.to_string(),
    );
    compare("hidden", f.hidden.to_string(), e.hidden.to_string());
    compare("dropout", f.dropout.to_string(), e.dropout.to_string());
    compare("seed", f.seed.to_string(), e.seed.to_string());
    let value = |params: &[(String, String)], key: &str| {
        params
            .iter()
            .find(|(k, _)| k == key)
            .map_or_else(|| "unset".to_owned(), |(_, v)| v.clone())
    };
    let mut keys: Vec<&str> = found
        .domain_params
        .iter()
        .chain(&expected.domain_params)
        .map(|(k, _)| k.as_str())
        .collect();
    keys.sort_unstable();
    keys.dedup();
    for key in keys {
        compare(
            key,
            value(&found.domain_params, key),
            value(&expected.domain_params, key),
        );
    }
    differences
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

#[cfg(test)]
mod tests {
    use super::*;
    use robrl_domains::Otd;

    fn header(training: &PriorTraining, n_tools: &str) -> PriorHeader {
        let params = vec![("n_tools".to_owned(), n_tools.to_owned())];
        expected_header(
            &Otd::with_order([0, 1, 2]),
            Variant::Factored,
            training,
            params,
        )
    }

    #[test]
    fn differences_are_named_one_by_one_with_both_values() {
        let run = PriorTraining::default();
        let file = PriorTraining {
            epochs: 200,
            learning_rate: 0.05,
            ..run.clone()
        };
        assert_eq!(
            header_differences(&header(&file, "4"), &header(&run, "3")),
            [
                "epochs = 200, this run has epochs = 2000",
                "lr = 0.05, this run has lr = 0.1",
                "n_tools = 4, this run has n_tools = 3",
            ]
        );
        assert!(header_differences(&header(&run, "3"), &header(&run, "3")).is_empty());
    }

    #[test]
    fn a_mismatched_file_is_refused_with_its_differences_in_one_line() {
        let dir = tempfile::tempdir().expect("a temp dir");
        let run = PriorTraining {
            hidden: 4,
            epochs: 1,
            samples: 10,
            ..PriorTraining::default()
        };
        let file = PriorTraining {
            epochs: 2,
            ..run.clone()
        };
        let otd = Otd::with_order([0, 1, 2]);
        let params = vec![("n_tools".to_owned(), "3".to_owned())];
        let trained = train_ensemble(&otd, Variant::Factored, &file, params.clone(), 1, &|| {})
            .expect("trains");
        let path = dir.path().join("other.prior");
        write_prior(&path, &trained).expect("written");
        let wanted = expected_header(&otd, Variant::Factored, &run, params);
        let error = read_prior(&path, &wanted).expect_err("refused");
        assert!(
            matches!(error, PriorStoreError::Mismatch { .. }),
            "{error:?}"
        );
        let line = error.to_string();
        assert!(
            line.ends_with("was trained with epochs = 2, this run has epochs = 1"),
            "{line}"
        );
        assert!(!line.contains("PriorTraining"), "{line}");
    }
}
