//! The launcher: builds the actor a process was started as, for the run's domain, and runs it
//! on iceoryx2 under the [`super::shell`] until it is done or stopped.
//!
//! It is the only module that knows every adapter; the adapters know only
//! [`super::setup::RunSetup`] and the shell's contract.

use std::sync::atomic::AtomicBool;

use robrl_domains::SimulatedDomain;

use super::belief_arena::{BeliefArenaError, max_arena_floats};
use super::controller::ControllerActor;
use super::learner::LearnerActor;
use super::perception::PerceptionActor;
use super::planner::PlannerActor;
use super::setup::{RunSetup, SetupError};
use super::shell::{self, ActorCore, ActorError, Ended, ShellSettings};
use super::world::WorldActor;
use crate::domain::World;
use crate::transport::iceoryx2::{Iceoryx2Options, Iceoryx2Transport};
use crate::transport::{Transport, TransportError};
use crate::wire::Actor;

/// Why an actor could not be started or ended with an error.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// The signal handlers could not be installed.
    #[error("installing the signal handlers")]
    Signals(#[source] std::io::Error),
    /// The actor's transport endpoint could not be opened.
    #[error("opening the {actor} endpoint")]
    Open {
        /// The actor.
        actor: Actor,
        /// The cause.
        #[source]
        source: TransportError,
    },
    /// The run's setup (its prior) is not usable.
    #[error(transparent)]
    Setup(#[from] SetupError),
    /// The belief arena of the run cannot be sized.
    #[error(transparent)]
    Arena(#[from] BeliefArenaError),
    /// The actor failed.
    #[error("the {actor} actor")]
    Actor {
        /// The actor.
        actor: Actor,
        /// The cause.
        #[source]
        source: ActorError,
    },
}

/// Runs `actor` of `setup` over iceoryx2 until it is done or stopped; what it creates is
/// private to its user (umask 077, also when started by hand rather than by `robrl up`).
pub fn run_actor(actor: Actor, setup: RunSetup) -> Result<Ended, LaunchError> {
    crate::store::private::restrict_umask();
    let stop = shell::stop_flag().map_err(LaunchError::Signals)?;
    match setup.world.clone() {
        World::Otd(domain) => run_on(actor, setup, domain, &stop),
        World::Std(domain) => run_on(actor, setup, domain, &stop),
    }
}

fn run_on<D: SimulatedDomain + Sync + 'static>(
    actor: Actor,
    setup: RunSetup,
    domain: D,
    stop: &AtomicBool,
) -> Result<Ended, LaunchError> {
    let open = |options| {
        Iceoryx2Transport::open_with(&setup.prefix, actor.name(), options)
            .map_err(|source| LaunchError::Open { actor, source })
    };
    let failed = |source| LaunchError::Actor { actor, source };
    match actor {
        Actor::World => drive(
            &mut open(Iceoryx2Options::default())?,
            WorldActor::new(&setup, domain).map_err(failed)?,
            stop,
        ),
        Actor::Controller => drive(
            &mut open(Iceoryx2Options::default())?,
            ControllerActor::new(&setup, domain).map_err(failed)?,
            stop,
        ),
        Actor::Planner => {
            let prior = setup.load_prior(&domain)?;
            drive(
                &mut open(Iceoryx2Options::default())?,
                PlannerActor::new(&setup, domain, &prior),
                stop,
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
            let learner = LearnerActor::new(&setup, domain, &prior).map_err(failed)?;
            drive(&mut open(options)?, learner, stop)
        }
        Actor::Perception => drive(
            &mut open(Iceoryx2Options::default())?,
            PerceptionActor::new(&setup, &domain).map_err(failed)?,
            stop,
        ),
    }
    .map_err(failed)
}

fn drive<T: Transport, C: ActorCore<T::Belief>>(
    transport: &mut T,
    mut core: C,
    stop: &AtomicBool,
) -> Result<Ended, ActorError> {
    shell::run(transport, &mut core, stop, ShellSettings::supervised())
}
