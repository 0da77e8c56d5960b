//! The controller actor: executes each planned macro-action as primitive motion commands
//! against the world ([`Controller`], idempotent by `(episode, step)`), and publishes the
//! robot's side of the completed step.
//!
//! It tracks the robot's own pose (spot and time) from the world's replies: that is the known
//! robot dynamics `T_r`, all it needs to plan the primitive steps. A repeated action (a
//! restarted planner, a history sample) never moves the robot twice: while the step runs the
//! current command is sent again (the world answers repeats from its record), and once it
//! finished the recorded outcome is published again.
//!
//! Liveness: a [`crate::wire::StepRequest`] of the learner for the step it finished last is
//! answered the same way, with the recorded outcome (kept in its saved state), so an outcome
//! whose only copy was a dead controller's history sample is recovered (see
//! [`super::rerequest`]).

use robrl_actors::controller::{Accepted, Controller, StepKey};
use robrl_domains::SimulatedDomain;
use robrl_domains::workspace::{MAX_HUMANS, MacroOutcome, Primitive, Spot, WorldState};

use super::io::{Input, Loan, Msg, NoJob, Outbox, Time};
use super::setup::RunSetup;
use super::shell::{ActorCore, ActorError, Flow};
use crate::store::StateFile;
use crate::wire::Actor;
use crate::wire::{ActionMsg, StepOutcome, Stream, WirePrimitive, WorldCommand, WorldReply};

/// The command in flight.
#[derive(Clone, Copy, Debug, serde::Serialize, serde::Deserialize)]
struct InFlight {
    key: StepKey,
    seq: u32,
    primitive: Primitive,
    action: u32,
}

/// What the controller keeps across a restart.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
struct ControllerState {
    core: Controller,
    /// The robot's pose: episode, spot, time.
    robot: (u64, WorldState),
    in_flight: Option<InFlight>,
}

/// The controller actor.
#[derive(Debug)]
pub struct ControllerActor<D: SimulatedDomain> {
    domain: D,
    run: u64,
    s: ControllerState,
    saved: StateFile,
}

impl<D: SimulatedDomain> ControllerActor<D> {
    /// The controller of `setup`'s run on `domain` (its workspace only), continuing from the
    /// state a previous process of this run saved.
    pub fn new(setup: &RunSetup, domain: D) -> Result<Self, ActorError> {
        let saved = StateFile::for_run(&setup.prefix, setup.run, "controller");
        let s = match saved.load()? {
            Some(s) => {
                tracing::info!("continuing from the saved controller state");
                s
            }
            None => ControllerState {
                core: Controller::new(),
                robot: (0, domain.workspace().initial_state()),
                in_flight: None,
            },
        };
        Ok(Self {
            domain,
            run: setup.run,
            s,
            saved,
        })
    }

    fn pose_for(&mut self, episode: u64) -> WorldState {
        if self.s.robot.0 != episode {
            self.s.robot = (episode, self.domain.workspace().initial_state());
        }
        self.s.robot.1
    }

    fn command(&self, out: &mut Outbox<NoJob>, f: &InFlight) {
        out.send(WorldCommand {
            run: self.run,
            episode: f.key.episode as u32,
            step: f.key.step as u32,
            seq: f.seq,
            primitive: WirePrimitive {
                action: f.action,
                arrive: matches!(f.primitive, Primitive::Arrive(_)),
            },
        });
    }

    fn outcome(&self, out: &mut Outbox<NoJob>, key: StepKey, outcome: &MacroOutcome) {
        let room = self.domain.workspace().layout.room(self.s.robot.1.spot);
        out.send(StepOutcome {
            run: self.run,
            episode: key.episode as u32,
            step: key.step as u32,
            duration: outcome.duration,
            robot_obs: vec![room],
            position_m: self.s.robot.1.spot.position(),
        });
    }

    fn on_action(&mut self, out: &mut Outbox<NoJob>, msg: &ActionMsg) -> Result<(), ActorError> {
        let key = StepKey {
            episode: u64::from(msg.episode),
            step: u64::from(msg.step),
        };
        let Some(action) = self.domain.workspace().macro_action(msg.action as usize) else {
            tracing::warn!(action = msg.action, "action out of range: ignored");
            return Ok(());
        };
        let pose = self.pose_for(key.episode);
        let plan = self.domain.workspace().primitive_plan(&pose, action);
        match self.s.core.request(key, action, plan) {
            Accepted::Started(primitive) => {
                let f = InFlight {
                    key,
                    seq: 0,
                    primitive,
                    action: msg.action,
                };
                self.s.in_flight = Some(f);
                self.saved.save(&self.s)?;
                self.command(out, &f);
            }
            Accepted::Running => {
                if let Some(f) = self.s.in_flight {
                    self.command(out, &f);
                }
            }
            Accepted::Finished(outcome) => self.outcome(out, key, &outcome),
            Accepted::Stale => tracing::debug!(?key, "action for an old step: ignored"),
            Accepted::Busy => tracing::warn!(?key, "action while another step runs: ignored"),
        }
        Ok(())
    }

    fn on_reply(&mut self, out: &mut Outbox<NoJob>, reply: &WorldReply) -> Result<(), ActorError> {
        let Some(f) = self.s.in_flight else {
            return Ok(());
        };
        let ours = u64::from(reply.episode) == f.key.episode
            && u64::from(reply.step) == f.key.step
            && reply.seq == f.seq;
        if !ours {
            return Ok(());
        }
        if let Some(why) = &reply.refused {
            return Err(ActorError::WorldRefused {
                seq: f.seq,
                key: f.key,
                why: why.clone(),
            });
        }
        let spot = Spot::from_index(reply.spot).ok_or(ActorError::NoSuchSpot(reply.spot))?;
        self.s.robot.1.spot = spot;
        self.s.robot.1.t = reply.t;
        let mut served = [false; MAX_HUMANS];
        for (dst, &s) in served.iter_mut().zip(&reply.served) {
            *dst = s;
        }
        let done = MacroOutcome {
            duration: reply.duration,
            handed_over: reply.handed_over,
            served,
        };
        match self.s.core.confirmed(done) {
            Some(primitive) => {
                let next = InFlight {
                    seq: f.seq + 1,
                    primitive,
                    ..f
                };
                self.s.in_flight = Some(next);
                self.saved.save(&self.s)?;
                self.command(out, &next);
            }
            None => {
                self.s.in_flight = None;
                self.saved.save(&self.s)?;
                if let Some((key, outcome)) = self.s.core.last_finished() {
                    self.outcome(out, key, &outcome);
                }
            }
        }
        Ok(())
    }
}

impl<D: SimulatedDomain, B> ActorCore<B> for ControllerActor<D> {
    type Job = NoJob;

    fn actor(&self) -> Actor {
        Actor::Controller
    }

    fn run(&self) -> u64 {
        self.run
    }

    /// Replies first: a reply that finishes the step in flight frees the controller for an
    /// action of the same wake.
    fn subscriptions(&self) -> &'static [Stream] {
        &[Stream::WorldReply, Stream::Action, Stream::StepRequest]
    }

    /// A restarted controller sends its command in flight again (the world answers a repeat
    /// from its record).
    fn start(&mut self, _: &dyn Time, out: &mut Outbox<NoJob>) -> Result<Flow, ActorError> {
        if let Some(f) = self.s.in_flight {
            self.command(out, &f);
        }
        Ok(Flow::Continue)
    }

    fn on_input(
        &mut self,
        input: Input<'_, B>,
        _: &dyn Time,
        out: &mut Outbox<NoJob>,
    ) -> Result<(), ActorError> {
        match input {
            Input::Message(Msg::WorldReply(reply)) => self.on_reply(out, &reply),
            Input::Message(Msg::ActionMsg(action)) => self.on_action(out, &action),
            Input::Message(Msg::StepRequest(r)) => {
                if self.s.in_flight.is_none()
                    && let Some((key, outcome)) = self.s.core.last_finished()
                    && (key.episode, key.step) == (u64::from(r.episode), u64::from(r.step))
                {
                    tracing::info!(
                        episode = r.episode,
                        step = r.step,
                        "step asked for again: its outcome published again"
                    );
                    self.outcome(out, key, &outcome);
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }

    fn perform(
        &mut self,
        job: NoJob,
        _: &mut dyn Loan,
        _: &dyn Time,
        _: &mut Outbox<NoJob>,
    ) -> Result<(), ActorError> {
        match job {}
    }
}

#[cfg(test)]
#[path = "controller_tests.rs"]
mod tests;
