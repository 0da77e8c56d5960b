//! What every actor process derives from its config and run prefix, and the entry point that
//! picks the actor and the domain.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result};
use robrl_actors::learner::Variant;
use robrl_actors::learner::prior::{PriorEnsemble, PriorHeader, expected_header};
use robrl_domains::{FactoredPomdp, SimulatedDomain};

use super::shell::{self, ActorCore, Ended, ShellSettings};
use crate::config::Config;
use crate::experiment::World;
use crate::store::prior::{cache_path, read_prior};
use crate::transport::iceoryx2::{Iceoryx2Options, Iceoryx2Transport};
use crate::wire::Actor;
use crate::wire::RunPrefix;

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
    pub fn new(config: Config, prefix: RunPrefix) -> Result<Self> {
        let world = config.run.world().map_err(|e| anyhow::anyhow!("{e}"))?;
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
    pub fn load_prior<D: FactoredPomdp>(&self, domain: &D) -> Result<PriorEnsemble> {
        read_prior(&self.prior_path(domain), &self.prior_header(domain))
            .map_err(|e| anyhow::anyhow!("{e}"))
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

/// Floats of the largest belief arena of a run: every particle with its own networks.
pub fn max_arena_floats(
    prior: &PriorEnsemble,
    particles: usize,
    state_len: usize,
) -> Result<usize> {
    let params = [
        prior.header.transition_shape.num_params(),
        prior.header.observation_shape.num_params(),
    ];
    let shape = crate::wire::ArenaShape::new(&params, particles, particles, state_len)
        .map_err(|e| anyhow::anyhow!("belief arena: {e}"))?;
    shape
        .floats()
        .map_err(|e| anyhow::anyhow!("belief arena: {e}"))
}

/// Runs `actor` of `setup` over iceoryx2 until it is done or stopped.
pub fn run_actor(actor: Actor, setup: RunSetup) -> Result<Ended> {
    let stop = shell::stop_flag().context("installing the signal handlers")?;
    match setup.world.clone() {
        World::Otd(domain) => run_on(actor, setup, domain, &stop),
        World::Std(domain) => run_on(actor, setup, domain, &stop),
    }
}

fn run_on<D: SimulatedDomain + Sync + 'static>(
    actor: Actor,
    setup: RunSetup,
    domain: D,
    stop: &Arc<AtomicBool>,
) -> Result<Ended> {
    let settings = ShellSettings::default();
    let open = |options| {
        Iceoryx2Transport::open_with(&setup.prefix, actor.name(), options)
            .with_context(|| format!("opening the {actor} endpoint"))
    };
    match actor {
        Actor::World => drive(
            &mut open(Iceoryx2Options::default())?,
            super::world::WorldActor::new(&setup, domain)?,
            stop,
            settings,
        ),
        Actor::Controller => drive(
            &mut open(Iceoryx2Options::default())?,
            super::controller::ControllerActor::new(&setup, domain)?,
            stop,
            settings,
        ),
        Actor::Planner => {
            let prior = setup.load_prior(&domain)?;
            drive(
                &mut open(Iceoryx2Options::default())?,
                super::planner::PlannerActor::new(&setup, domain, &prior),
                stop,
                settings,
            )
        }
        Actor::Learner => {
            let prior = setup.load_prior(&domain)?;
            let options = Iceoryx2Options {
                belief_initial_floats: max_arena_floats(
                    &prior,
                    setup.config.learner.particles,
                    domain.state_schema().len(),
                )?,
            };
            let learner = super::learner::LearnerActor::new(&setup, domain, &prior)?;
            drive(&mut open(options)?, learner, stop, settings)
        }
        Actor::Perception => drive(
            &mut open(Iceoryx2Options::default())?,
            super::perception::PerceptionActor::new(&setup, &domain)?,
            stop,
            settings,
        ),
    }
}

fn drive<T: crate::transport::Transport, C: ActorCore<T>>(
    transport: &mut T,
    mut core: C,
    stop: &AtomicBool,
    settings: ShellSettings,
) -> Result<Ended> {
    Ok(shell::run(transport, &mut core, stop, settings)?)
}
