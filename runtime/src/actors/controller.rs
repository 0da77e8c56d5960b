//! The controller actor: executes each planned macro-action as primitive motion commands
//! against the world ([`Controller`], idempotent by `(episode, step)`), and publishes the
//! robot's side of the completed step.
//!
//! It tracks the robot's own pose (spot and time) from the world's replies: that is the known
//! robot dynamics `T_r`, all it needs to plan the primitive steps. A repeated action (a
//! restarted planner, a history sample) never moves the robot twice: while the step runs the
//! current command is sent again (the world answers repeats from its record), and once it
//! finished the recorded outcome is published again.

use robrl_actors::controller::{Accepted, Controller, StepKey};
use robrl_domains::SimulatedDomain;
use robrl_domains::workspace::{MAX_HUMANS, MacroOutcome, Primitive, Spot, WorldState};

use super::setup::RunSetup;
use super::shell::{ActorCore, ActorError, Flow};
use crate::store::StateFile;
use crate::transport::{Transport, Wake};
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

    fn command<T: Transport>(&self, t: &mut T, f: &InFlight) -> Result<(), ActorError> {
        t.send(&WorldCommand {
            run: self.run,
            episode: f.key.episode as u32,
            step: f.key.step as u32,
            seq: f.seq,
            primitive: WirePrimitive {
                action: f.action,
                arrive: matches!(f.primitive, Primitive::Arrive(_)),
            },
        })?;
        Ok(())
    }

    fn outcome<T: Transport>(
        &self,
        t: &mut T,
        key: StepKey,
        outcome: &MacroOutcome,
    ) -> Result<(), ActorError> {
        let room = self.domain.workspace().layout.room(self.s.robot.1.spot);
        t.send(&StepOutcome {
            run: self.run,
            episode: key.episode as u32,
            step: key.step as u32,
            duration: outcome.duration,
            robot_obs: vec![room],
            position_m: self.s.robot.1.spot.position(),
        })?;
        Ok(())
    }

    fn on_action<T: Transport>(&mut self, t: &mut T, msg: &ActionMsg) -> Result<(), ActorError> {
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
                self.command(t, &f)?;
            }
            Accepted::Running => {
                if let Some(f) = self.s.in_flight {
                    self.command(t, &f)?;
                }
            }
            Accepted::Finished(outcome) => self.outcome(t, key, &outcome)?,
            Accepted::Stale => tracing::debug!(?key, "action for an old step: ignored"),
            Accepted::Busy => tracing::warn!(?key, "action while another step runs: ignored"),
        }
        Ok(())
    }

    fn on_reply<T: Transport>(&mut self, t: &mut T, reply: &WorldReply) -> Result<(), ActorError> {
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
            return Err(ActorError::core(format!(
                "the world refused command {} of step {:?}: {why}",
                f.seq, f.key
            )));
        }
        let spot = Spot::from_index(reply.spot)
            .ok_or_else(|| ActorError::core(format!("world reply with spot {}", reply.spot)))?;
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
                self.command(t, &next)?;
            }
            None => {
                self.s.in_flight = None;
                self.saved.save(&self.s)?;
                if let Some((key, outcome)) = self.s.core.last_finished() {
                    self.outcome(t, key, &outcome)?;
                }
            }
        }
        Ok(())
    }
}

impl<D: SimulatedDomain, T: Transport> ActorCore<T> for ControllerActor<D> {
    fn actor(&self) -> Actor {
        Actor::Controller
    }

    fn subscriptions(&self) -> &'static [Stream] {
        &[Stream::Action, Stream::WorldReply]
    }

    /// A restarted controller sends its command in flight again (the world answers a repeat
    /// from its record).
    fn start(&mut self, t: &mut T) -> Result<Flow, ActorError> {
        if let Some(f) = self.s.in_flight {
            self.command(t, &f)?;
        }
        Ok(Flow::Continue)
    }

    fn on_wake(&mut self, t: &mut T, _: Wake) -> Result<Flow, ActorError> {
        let run = self.run;
        let mut replies = Vec::new();
        t.receive(|r: WorldReply| replies.push(r))?;
        for reply in replies.iter().filter(|r| r.run == run) {
            self.on_reply(t, reply)?;
        }
        let mut actions = Vec::new();
        t.receive(|a: ActionMsg| actions.push(a))?;
        for action in actions.iter().filter(|a| a.run == run) {
            self.on_action(t, action)?;
        }
        Ok(Flow::Continue)
    }
}
