//! The simulated workspace in lockstep: time advances only when the controller commands one
//! primitive step, and a finished macro-action yields the step's observation and reward.
//!
//! Guarantees:
//! - Deterministic: the episode's initial state is drawn with `(run, episode, 0, World)` and the
//!   observation noise of step `k` with `(run, episode, k + 1, World)`, exactly as the in-process
//!   episode loop ([`crate::agent::run_episode`]) draws them, so the world actor and
//!   `robrl experiment` produce the same trajectories.
//! - Idempotent: a command repeated (same episode, step and sequence number, e.g. by a
//!   restarted controller) returns the recorded reply and does not move the world again.
//! - A command for an older episode or step, or out of sequence, is refused with a typed
//!   [`WorldError`]; the world does not move.

use robrl_domains::workspace::{MacroAction, MacroOutcome, Primitive, WorldState};
use robrl_domains::{FeatureVec, SimulatedDomain, Transition};

use serde::{Deserialize, Serialize};

use crate::controller::StepKey;
use crate::seed::{Purpose, rng_for};

/// Why the world refused a command.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum WorldError {
    /// A command of an episode before the current one.
    #[error("command for episode {got} while in episode {current}")]
    OldEpisode {
        /// The current episode.
        current: u64,
        /// The command's.
        got: u64,
    },
    /// A command of a step that already finished.
    #[error("command for step {got} of episode {episode}, which already finished")]
    OldStep {
        /// The episode.
        episode: u64,
        /// The command's step.
        got: u64,
    },
    /// A command out of sequence within its macro-action.
    #[error("command {got} of step {step} out of sequence (expected {expected})")]
    OutOfSequence {
        /// The step.
        step: u64,
        /// The expected sequence number.
        expected: u32,
        /// The command's.
        got: u32,
    },
    /// A primitive of another macro-action than the one running for this step.
    #[error("step {step} runs {running:?}, the command is for {got:?}")]
    OtherAction {
        /// The step.
        step: u64,
        /// The macro-action running.
        running: MacroAction,
        /// The command's.
        got: MacroAction,
    },
}

/// The world's answer to one primitive command.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Reply {
    /// The step the command belonged to.
    pub key: StepKey,
    /// Its sequence number within the macro-action.
    pub seq: u32,
    /// What the primitive step did.
    pub done: MacroOutcome,
    /// The world after it.
    pub state: WorldState,
    /// On the macro-action's last primitive: the step's transition (observation, reward,
    /// terminal).
    pub concluded: Option<Transition<WorldState, FeatureVec>>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Running {
    key: StepKey,
    action: MacroAction,
    before: WorldState,
    next_seq: u32,
    total: MacroOutcome,
}

/// The simulated workspace of a run.
#[derive(Clone, Debug)]
pub struct WorldCore<D: SimulatedDomain> {
    domain: D,
    run_seed: u64,
    episode: Option<u64>,
    state: WorldState,
    running: Option<Running>,
    /// The last finished step of the current episode.
    finished: Option<u64>,
    last: Option<Reply>,
}

/// Everything a [`WorldCore`] holds besides its domain: saved after every command, so a
/// restarted world actor continues where it stopped.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorldSnapshot {
    /// The run's seed.
    pub run_seed: u64,
    episode: Option<u64>,
    state: WorldState,
    running: Option<Running>,
    finished: Option<u64>,
    last: Option<Reply>,
}

fn primitive_action(primitive: Primitive) -> MacroAction {
    match primitive {
        Primitive::Proceed(a) | Primitive::Arrive(a) => a,
    }
}

impl<D: SimulatedDomain> WorldCore<D> {
    /// The world of `domain` (with its truth) for the run `run_seed`, before any episode.
    pub fn new(domain: D, run_seed: u64) -> Self {
        let state = domain.workspace().initial_state();
        Self {
            domain,
            run_seed,
            episode: None,
            state,
            running: None,
            finished: None,
            last: None,
        }
    }

    /// Its state, to save.
    pub fn snapshot(&self) -> WorldSnapshot {
        WorldSnapshot {
            run_seed: self.run_seed,
            episode: self.episode,
            state: self.state,
            running: self.running.clone(),
            finished: self.finished,
            last: self.last.clone(),
        }
    }

    /// The world of `domain` as `snapshot` saved it.
    pub fn restore(domain: D, snapshot: WorldSnapshot) -> Self {
        Self {
            domain,
            run_seed: snapshot.run_seed,
            episode: snapshot.episode,
            state: snapshot.state,
            running: snapshot.running,
            finished: snapshot.finished,
            last: snapshot.last,
        }
    }

    /// The true domain.
    pub fn domain(&self) -> &D {
        &self.domain
    }

    /// The world as it is now.
    pub fn state(&self) -> &WorldState {
        &self.state
    }

    /// Executes primitive `seq` of step `key` (a new episode resets the world first).
    pub fn command(
        &mut self,
        key: StepKey,
        seq: u32,
        primitive: Primitive,
    ) -> Result<Reply, WorldError> {
        if let Some(last) = &self.last
            && last.key == key
            && last.seq == seq
        {
            return Ok(last.clone());
        }
        match self.episode {
            Some(current) if key.episode < current => {
                return Err(WorldError::OldEpisode {
                    current,
                    got: key.episode,
                });
            }
            Some(current) if key.episode == current => {}
            _ => self.reset(key.episode),
        }
        if self.finished.is_some_and(|done| key.step <= done) {
            return Err(WorldError::OldStep {
                episode: key.episode,
                got: key.step,
            });
        }
        let action = primitive_action(primitive);
        let running = match self.running.take() {
            Some(r) if r.key == key => r,
            // A step that never finished is abandoned (its controller restarted); the world
            // stays where that step left it.
            _ => Running {
                key,
                action,
                before: self.state,
                next_seq: 0,
                total: MacroOutcome::NONE,
            },
        };
        if seq != running.next_seq {
            let expected = running.next_seq;
            self.running = Some(running);
            return Err(WorldError::OutOfSequence {
                step: key.step,
                expected,
                got: seq,
            });
        }
        if action != running.action {
            let running_action = running.action;
            self.running = Some(running);
            return Err(WorldError::OtherAction {
                step: key.step,
                running: running_action,
                got: action,
            });
        }
        let mut running = running;
        let done = self
            .domain
            .workspace()
            .primitive_step(&mut self.state, primitive);
        running.total.absorb(done);
        running.next_seq += 1;
        let concluded = if matches!(primitive, Primitive::Arrive(_)) {
            let mut rng = rng_for(self.run_seed, key.episode, key.step + 1, Purpose::World);
            let transition = self.domain.conclude(
                &running.before,
                running.action,
                &self.state,
                &running.total,
                &mut rng,
            );
            self.finished = Some(key.step);
            Some(transition)
        } else {
            self.running = Some(running);
            None
        };
        let reply = Reply {
            key,
            seq,
            done,
            state: self.state,
            concluded,
        };
        self.last = Some(reply.clone());
        Ok(reply)
    }

    fn reset(&mut self, episode: u64) {
        let mut rng = rng_for(self.run_seed, episode, 0, Purpose::World);
        self.state = self.domain.sample_initial_state(&mut rng);
        self.episode = Some(episode);
        self.running = None;
        self.finished = None;
        self.last = None;
    }
}

#[cfg(test)]
mod tests {
    use robrl_domains::{Otd, Pomdp};

    use super::*;

    fn key(episode: u64, step: u64) -> StepKey {
        StepKey { episode, step }
    }

    #[test]
    fn primitive_commands_reproduce_the_domain_step() {
        let otd = Otd::with_order([0, 2, 1]);
        let mut world = WorldCore::new(otd.clone(), 7);
        let mut reference = otd.sample_initial_state(&mut rng_for(7, 0, 0, Purpose::World));
        for (k, a) in [0usize, 3, 2, 3].into_iter().enumerate() {
            let action = otd.workspace().macro_action(a).expect("in range");
            let plan = otd.workspace().primitive_plan(world.state(), action);
            let mut last = None;
            for (seq, p) in plan.into_iter().enumerate() {
                last = Some(
                    world
                        .command(key(0, k as u64), seq as u32, p)
                        .expect("accepted"),
                );
            }
            let concluded = last.and_then(|r| r.concluded).expect("the last concludes");
            let mut rng = rng_for(7, 0, k as u64 + 1, Purpose::World);
            let step = otd.step(&reference, a, &mut rng);
            assert_eq!(concluded.obs, step.obs);
            assert_eq!(concluded.reward, step.reward);
            assert_eq!(concluded.state, step.state);
            reference = step.state;
        }
    }

    #[test]
    fn repeated_commands_do_not_move_the_world() {
        let otd = Otd::with_order([0, 1, 2]);
        let mut world = WorldCore::new(otd.clone(), 0);
        let action = MacroAction::GetTool(0);
        let plan = otd.workspace().primitive_plan(world.state(), action);
        let first = world.command(key(0, 0), 0, plan[0]).expect("accepted");
        let again = world.command(key(0, 0), 0, plan[0]).expect("accepted");
        assert_eq!(first, again);
        assert_eq!(world.state().t, 1);
        assert_eq!(
            world.command(key(0, 0), 5, plan[1]),
            Err(WorldError::OutOfSequence {
                step: 0,
                expected: 1,
                got: 5
            })
        );
        assert_eq!(world.state().t, 1);
    }

    #[test]
    fn old_steps_and_episodes_are_refused() {
        let otd = Otd::with_order([0, 1, 2]);
        let mut world = WorldCore::new(otd.clone(), 0);
        let action = MacroAction::GetTool(0);
        for (seq, p) in otd
            .workspace()
            .primitive_plan(world.state(), action)
            .into_iter()
            .enumerate()
        {
            world.command(key(1, 0), seq as u32, p).expect("accepted");
        }
        let p = Primitive::Arrive(action);
        assert!(matches!(
            world.command(key(1, 0), 99, p),
            Err(WorldError::OldStep { .. })
        ));
        assert!(matches!(
            world.command(key(0, 3), 0, p),
            Err(WorldError::OldEpisode { .. })
        ));
        // A new episode resets the world.
        world
            .command(key(2, 0), 0, Primitive::Proceed(action))
            .expect("accepted");
        assert_eq!(world.state().t, 1);
    }
}
