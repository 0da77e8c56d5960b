//! The world actor: the simulated workspace in lockstep ([`WorldCore`]) behind the wire.
//!
//! It answers every `world_command` with a `world_reply` (a refused command is answered with
//! the reason and moves nothing; a repeated command is answered from the core's record, moving
//! nothing either). When a macro-action's last primitive lands it films the step with its
//! simulated cameras ([`super::sim_camera`]) and publishes a [`SimScore`] (the reward and
//! terminal flag only a simulation knows, the capture times of the step's frames, and the tool
//! each human took, a simulated basket sensor); the perception actor assembles the
//! observation. With `world.observations = "ground-truth"` (a test path) it publishes the
//! step's observation itself instead, read off its state and marked
//! [`ObservationSource::WorldStandIn`].
//!
//! Guarantees: a step is saved before anyone hears of it, so a restart never redoes or loses it.
//! Its frames are rendered in place into the loaned samples ([`WorldJob::Film`]) between the
//! reply and the score. In realtime mode every primitive step takes `1 / time_scale` wall
//! seconds before its reply ([`WorldJob::Pace`]); lockstep mode (the default) replies at once,
//! so the run does not depend on machine speed.

use std::time::Duration;

use robrl_actors::controller::StepKey;
use robrl_actors::world::WorldCore;
use robrl_domains::SimulatedDomain;
use robrl_domains::workspace::{Primitive, WorldState};

use super::io::{Input, Loan, Msg, Outbox, Time};
use super::setup::RunSetup;
use super::shell::{ActorCore, ActorError, Flow};
use super::sim_camera::{SimCameras, taken_tools};
use crate::config::{ObservationMode, WorldMode};
use crate::store::StateFile;
use crate::wire::Actor;
use crate::wire::{Observation, ObservationSource, SimScore, Stream, WorldCommand, WorldReply};

/// What the world does in its outbox's order.
#[derive(Clone, Debug, PartialEq)]
pub enum WorldJob {
    /// Realtime mode: the primitive step's wall time passes (before its reply).
    Pace(Duration),
    /// Films the concluded step `(episode, step)` ending in `state` into loaned frames;
    /// `served`: per human, whether it took a tool during the step.
    Film {
        /// Episode.
        episode: u64,
        /// Step.
        step: u64,
        /// The world at the step's end.
        state: WorldState,
        /// Per human, whether it was served during the step.
        served: Vec<bool>,
    },
}

/// The world actor.
#[derive(Debug)]
pub struct WorldActor<D: SimulatedDomain> {
    core: WorldCore<D>,
    run: u64,
    step_time: Option<Duration>,
    saved: StateFile,
    cameras: Option<SimCameras>,
}

impl<D: SimulatedDomain> WorldActor<D> {
    /// The world of `setup`'s run, simulating `domain` (with its truth), continuing from the
    /// state a previous process of this run saved.
    pub fn new(setup: &RunSetup, domain: D) -> Result<Self, ActorError> {
        let step_time = match setup.config.world.mode {
            WorldMode::Lockstep => None,
            WorldMode::Realtime => {
                Some(Duration::from_secs_f64(1.0 / setup.config.world.time_scale))
            }
        };
        let saved = StateFile::for_run(&setup.prefix, setup.run, "world");
        let core = match saved.load()? {
            Some(snapshot) => {
                tracing::info!("continuing from the saved world state");
                WorldCore::restore(domain, snapshot)
            }
            None => WorldCore::new(domain, setup.config.run.seed),
        };
        let cameras = match setup.config.world.observations {
            ObservationMode::GroundTruth => None,
            ObservationMode::Perception => {
                let ws = core.domain().workspace();
                Some(SimCameras::new(
                    setup.config.run.seed,
                    ws.n_tools,
                    ws.copies,
                    setup.config.world.cameras,
                    setup.config.world.camera_fps,
                )?)
            }
        };
        Ok(Self {
            cameras,
            core,
            run: setup.run,
            step_time,
            saved,
        })
    }

    /// The world's state.
    pub fn state(&self) -> &WorldState {
        self.core.state()
    }

    fn answer(&mut self, cmd: &WorldCommand, out: &mut Outbox<WorldJob>) -> Result<(), ActorError> {
        let key = StepKey {
            episode: u64::from(cmd.episode),
            step: u64::from(cmd.step),
        };
        let ws = self.core.domain().workspace();
        let primitive = ws.macro_action(cmd.primitive.action as usize).map(|a| {
            if cmd.primitive.arrive {
                Primitive::Arrive(a)
            } else {
                Primitive::Proceed(a)
            }
        });
        let humans = ws.humans.len();
        let before = *self.core.state();
        let result = match primitive {
            Some(p) => self
                .core
                .command(key, cmd.seq, p)
                .map_err(|e| e.to_string()),
            None => Err(format!("action {} out of range", cmd.primitive.action)),
        };
        let state = *self.core.state();
        let mut reply = WorldReply {
            run: self.run,
            episode: cmd.episode,
            step: cmd.step,
            seq: cmd.seq,
            duration: 0,
            handed_over: false,
            served: Vec::new(),
            spot: state.spot.index(),
            t: state.t,
            refused: None,
        };
        let done = match result {
            Ok(done) => done,
            Err(why) => {
                tracing::warn!(episode = cmd.episode, step = cmd.step, seq = cmd.seq, %why, "refused a command");
                reply.refused = Some(why);
                out.send(reply);
                return Ok(());
            }
        };
        // Saved before anyone hears of the step, so a restart never redoes or loses it.
        self.saved.save(&self.core.snapshot())?;
        if let Some(step_time) = self.step_time {
            out.then(WorldJob::Pace(step_time));
        }
        reply.duration = done.done.duration;
        reply.handed_over = done.done.handed_over;
        reply.served = done.done.served.to_vec();
        out.send(reply);
        let Some(transition) = done.concluded else {
            return Ok(());
        };
        match &self.cameras {
            Some(cameras) => {
                let served = &done.done.served[..humans];
                let burst = cameras.burst(key.episode, key.step);
                out.then(WorldJob::Film {
                    episode: key.episode,
                    step: key.step,
                    state,
                    served: served.to_vec(),
                });
                out.send(SimScore {
                    run: self.run,
                    episode: cmd.episode,
                    step: cmd.step,
                    reward: transition.reward,
                    terminal: transition.terminal,
                    frames_from_ns: burst.from_ns,
                    frames_through_ns: burst.through_ns,
                    taken_tools: taken_tools(&before, &state, served),
                });
            }
            None => out.send(Observation {
                run: self.run,
                episode: cmd.episode,
                step: cmd.step,
                obs: transition.obs.as_slice().to_vec(),
                reward: transition.reward,
                terminal: transition.terminal,
                source: ObservationSource::WorldStandIn,
            }),
        }
        Ok(())
    }
}

impl<D: SimulatedDomain, B> ActorCore<B> for WorldActor<D> {
    type Job = WorldJob;

    fn actor(&self) -> Actor {
        Actor::World
    }

    fn run(&self) -> u64 {
        self.run
    }

    fn subscriptions(&self) -> &'static [Stream] {
        &[Stream::WorldCommand]
    }

    fn start(&mut self, _: &dyn Time, _: &mut Outbox<WorldJob>) -> Result<Flow, ActorError> {
        if self.cameras.is_some() {
            tracing::info!(
                "the world films every step; the perception actor assembles observations"
            );
        } else {
            tracing::info!(
                "observations read off the world state (ground-truth test path, no cameras)"
            );
        }
        Ok(Flow::Continue)
    }

    fn on_input(
        &mut self,
        input: Input<'_, B>,
        _: &dyn Time,
        out: &mut Outbox<WorldJob>,
    ) -> Result<(), ActorError> {
        match input {
            Input::Message(Msg::WorldCommand(cmd)) => self.answer(&cmd, out),
            _ => Ok(()),
        }
    }

    fn perform(
        &mut self,
        job: WorldJob,
        loan: &mut dyn Loan,
        _: &dyn Time,
        _: &mut Outbox<WorldJob>,
    ) -> Result<(), ActorError> {
        match job {
            WorldJob::Pace(step_time) => std::thread::sleep(step_time),
            WorldJob::Film {
                episode,
                step,
                state,
                served,
            } => {
                if let Some(cameras) = &mut self.cameras {
                    cameras.film(loan, episode, step, &state, &served)?;
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
#[path = "world_tests.rs"]
mod tests;
