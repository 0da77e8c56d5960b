//! The controller core: runs a macro-action (Get-Tool, Deliver) as the primitive commands of
//! the known robot dynamics, idempotently by `(episode, step)`.
//!
//! Guarantees:
//! - A macro-action is commanded once: the same `(episode, step)` asked again while it runs
//!   keeps running, and asked again after it finished returns the recorded outcome without one
//!   more command (so a restarted planner or a repeated message never repeats an action).
//! - Commands are issued one at a time; the next comes only after the world confirmed the last,
//!   so the world, in lockstep, advances exactly one primitive step per command.
//! - A request for an older step than the last one finished is refused, never executed; so is
//!   a request for another step while one runs (the robot is mid-motion).

use robrl_domains::workspace::{MacroAction, MacroOutcome, Primitive};
use serde::{Deserialize, Serialize};

/// Identifies one macro step of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct StepKey {
    /// Episode, from 0.
    pub episode: u64,
    /// Step within the episode, from 0.
    pub step: u64,
}

/// What the controller does with a request.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Accepted {
    /// A new macro-action started: issue this first command.
    Started(Primitive),
    /// This step is already running: nothing new to command.
    Running,
    /// This step already finished: its recorded outcome.
    Finished(MacroOutcome),
    /// An older step than the last finished one: refused.
    Stale,
    /// Another step is still running: refused until it finishes.
    Busy,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Running {
    key: StepKey,
    plan: Vec<Primitive>,
    next: usize,
    outcome: MacroOutcome,
}

/// The controller's state: the macro-action in progress and the last one finished
/// (serializable, so a restarted controller process continues where it stopped).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Controller {
    running: Option<Running>,
    finished: Option<(StepKey, MacroOutcome)>,
}

impl Controller {
    /// A controller that has done nothing yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes the request to run `action` for `key`, planned as `plan` (from
    /// `WorkspaceConfig::primitive_plan`).
    pub fn request(&mut self, key: StepKey, action: MacroAction, plan: Vec<Primitive>) -> Accepted {
        if let Some((done, outcome)) = &self.finished {
            if *done == key {
                return Accepted::Finished(*outcome);
            }
            if key < *done {
                return Accepted::Stale;
            }
        }
        if let Some(running) = &self.running {
            return if running.key == key {
                Accepted::Running
            } else {
                Accepted::Busy
            };
        }
        debug_assert!(matches!(plan.last(), Some(Primitive::Arrive(a)) if *a == action));
        let first = plan[0];
        self.running = Some(Running {
            key,
            plan,
            next: 1,
            outcome: MacroOutcome::NONE,
        });
        Accepted::Started(first)
    }

    /// The world confirmed the last command with `done`; returns the next command, or `None`
    /// once the macro-action finished (then [`Controller::last_finished`] has its outcome).
    pub fn confirmed(&mut self, done: MacroOutcome) -> Option<Primitive> {
        let running = self.running.as_mut()?;
        running.outcome.absorb(done);
        if let Some(&next) = running.plan.get(running.next) {
            running.next += 1;
            return Some(next);
        }
        let finished = self.running.take().expect("checked above");
        self.finished = Some((finished.key, finished.outcome));
        None
    }

    /// The last finished step and its outcome.
    pub fn last_finished(&self) -> Option<(StepKey, MacroOutcome)> {
        self.finished
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use robrl_domains::{Otd, SimulatedDomain};

    #[test]
    fn commands_replay_the_macro_and_repeats_are_not_executed() {
        let otd = Otd::with_order([0, 1, 2]);
        let ws = otd.workspace();
        let mut world = ws.initial_state();
        let mut reference = ws.initial_state();
        let mut controller = Controller::new();
        let steps = [
            MacroAction::GetTool(0),
            MacroAction::Deliver(0),
            MacroAction::GetTool(1),
        ];
        for (k, &action) in steps.iter().enumerate() {
            let key = StepKey {
                episode: 0,
                step: k as u64,
            };
            let expected = ws.execute(&mut reference, action);
            let Accepted::Started(mut command) =
                controller.request(key, action, ws.primitive_plan(&world, action))
            else {
                panic!("a new step starts")
            };
            assert_eq!(
                controller.request(key, action, Vec::new()),
                Accepted::Running
            );
            loop {
                let done = ws.primitive_step(&mut world, command);
                match controller.confirmed(done) {
                    Some(next) => command = next,
                    None => break,
                }
            }
            assert_eq!(world, reference, "the world saw exactly the macro-action");
            assert_eq!(controller.last_finished(), Some((key, expected)));
            // The same request again (a restarted planner): the recorded outcome, no command.
            assert_eq!(
                controller.request(key, action, Vec::new()),
                Accepted::Finished(expected)
            );
            assert_eq!(world, reference);
        }
        let old = StepKey {
            episode: 0,
            step: 0,
        };
        assert_eq!(
            controller.request(old, steps[0], Vec::new()),
            Accepted::Stale
        );
        assert_eq!(
            controller.confirmed(MacroOutcome {
                duration: 1,
                handed_over: false,
                served: [false; 2]
            }),
            None
        );
    }
}
