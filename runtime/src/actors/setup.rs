//! What every actor process derives from its config and run prefix: the run's id, its true
//! world and where its prior is. Every adapter takes a [`RunSetup`]; building and running the
//! actors is [`super::launch`]'s (so no adapter imports the launcher).

use std::path::{Path, PathBuf};

use robrl_actors::learner::Variant;
use robrl_actors::learner::prior::{PriorEnsemble, PriorHeader, expected_header};
use robrl_domains::FactoredPomdp;

use crate::config::Config;
use crate::domain::World;
use crate::store::prior::{PriorStoreError, cache_path, read_prior};
use crate::wire::RunPrefix;

/// Why a run's setup cannot be had.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// The run's prior cannot be read.
    #[error("the run's prior")]
    Prior(#[from] PriorStoreError),
}

/// The run an actor belongs to.
#[derive(Clone, Debug)]
pub struct RunSetup {
    /// The checked config.
    pub config: Config,
    /// The service namespace.
    pub prefix: RunPrefix,
    /// The run id every message carries (a checksum of the prefix).
    pub run: u64,
    /// The true world (only the world actor reads its truth; the others use its structure).
    pub world: World,
}

impl RunSetup {
    /// The run of `config` under `prefix`.
    pub fn new(config: Config, prefix: RunPrefix) -> Result<Self, SetupError> {
        let world = config.run.world().clone();
        let run = run_id(&prefix);
        Ok(Self {
            config,
            prefix,
            run,
            world,
        })
    }

    /// The header this run's prior of `domain` must have.
    fn prior_header<D: FactoredPomdp>(&self, domain: &D) -> PriorHeader {
        expected_header(
            domain,
            Variant::Factored,
            &self.config.learner.prior,
            self.world.prior_params(),
        )
    }

    /// Where the prior of `domain` for this run is cached.
    pub fn prior_path<D: FactoredPomdp>(&self, domain: &D) -> PathBuf {
        cache_path(&self.config.learner.prior_cache, &self.prior_header(domain))
    }

    /// Reads this run's prior (the supervisor trained it before starting the actors).
    pub fn load_prior<D: FactoredPomdp>(&self, domain: &D) -> Result<PriorEnsemble, SetupError> {
        Ok(read_prior(
            &self.prior_path(domain),
            &self.prior_header(domain),
        )?)
    }

    /// The output directory.
    pub fn out(&self) -> &Path {
        &self.config.run.out
    }
}

/// The run id of a prefix.
pub fn run_id(prefix: &RunPrefix) -> u64 {
    u64::from(crc32fast::hash(prefix.as_str().as_bytes()))
}
