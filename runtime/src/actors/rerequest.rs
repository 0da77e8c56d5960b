//! Liveness: the learner's watch over the step it waits for, and when to ask for it again.
//!
//! **Why the consumer asks.** Every message of a step is published once, and a late
//! subscriber gets only the history sample of a *live* publisher. When a producer and the
//! learner die together (perception publishes step k's observation, saves `last = k` and dies;
//! the learner dies before it journals k), the only copy was the dead publisher's history: the
//! new processes would wait on each other forever while every heartbeat stays fine. Only the
//! consumer knows what it still needs, so the learner, which waits for exactly one step at a
//! time, asks again for that step once it is overdue, and the producers answer from their
//! *saved* state (their state files, [`crate::store::StateFile`]), never from a dead
//! publisher's history:
//! - the [`PlanRequest`] is sent again (the planner answers a repeated request with the action
//!   already chosen; the controller answers a repeated action of a finished step with its
//!   recorded outcome, which in turn makes perception republish the observation);
//! - a [`crate::wire::StepRequest`] goes out: perception republishes the observation of its
//!   last step (kept in its saved state), the controller the outcome of its last finished step.
//!
//! Every consumer is idempotent by `(episode, step)`, so an answer that was not needed (a slow
//! step, not a lost one) changes nothing but the log.
//!
//! Guarantees of [`StepWatch`] (a pure state machine on the injected time, [`super::io::Time`]):
//! - nothing is asked before the bound: [`action_bound`] after the plan request while the
//!   action is missing, [`OBSERVATION_BOUND`] after the action while the observation is;
//! - then it asks again with doubling backoff, capped at [`MAX_BACKOFF`], as long as the step
//!   is awaited; a new step (or the action's arrival) restarts the bound;
//! - every ask is counted ([`StepWatch::asked`]) and says how long the step has waited.

use std::time::Duration;

use crate::wire::PlanRequest;

/// How long after the action the observation may take before it is asked for again.
pub const OBSERVATION_BOUND: Duration = Duration::from_secs(2);

/// The longest wait between two asks for the same step.
pub const MAX_BACKOFF: Duration = Duration::from_secs(30);

/// How long after the plan request the action may take: three planning deadlines, at least a
/// second (a search may overrun its deadline; a repeat is harmless, but noisy).
pub fn action_bound(deadline: Duration) -> Duration {
    (deadline * 3).max(Duration::from_secs(1))
}

/// What the step awaited still lacks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Missing {
    /// The planner's action (and so the observation too).
    Action,
    /// The observation (the action is here).
    Observation,
}

impl Missing {
    /// As the log says it.
    pub fn noun(self) -> &'static str {
        match self {
            Missing::Action => "action",
            Missing::Observation => "observation",
        }
    }
}

/// One ask for the step awaited.
#[derive(Clone, Debug, PartialEq)]
pub struct Ask {
    /// The plan request of the step (to send again).
    pub request: PlanRequest,
    /// What is missing.
    pub missing: Missing,
    /// How long it has been missing.
    pub waited: Duration,
}

#[derive(Clone, Debug)]
struct Awaited {
    request: PlanRequest,
    missing: Missing,
    since: Duration,
    next: Duration,
    backoff: Duration,
}

/// The learner's watch over the step it waits for.
#[derive(Clone, Debug)]
pub struct StepWatch {
    action_bound: Duration,
    awaited: Option<Awaited>,
    asked: u64,
}

impl StepWatch {
    /// A watch that waits [`action_bound`] of `deadline` for an action.
    pub fn new(deadline: Duration) -> Self {
        Self {
            action_bound: action_bound(deadline),
            awaited: None,
            asked: 0,
        }
    }

    /// Asks made so far (over every step).
    pub fn asked(&self) -> u64 {
        self.asked
    }

    /// `request` went out at `now`: its step is awaited from now on.
    pub fn requested(&mut self, request: PlanRequest, now: Duration) {
        self.awaited = Some(Awaited {
            request,
            missing: Missing::Action,
            since: now,
            next: now + self.action_bound,
            backoff: self.action_bound,
        });
    }

    /// The action of the step awaited arrived at `now` (a repeat changes nothing).
    pub fn action_arrived(&mut self, now: Duration) {
        if let Some(a) = &mut self.awaited
            && a.missing == Missing::Action
        {
            a.missing = Missing::Observation;
            a.since = now;
            a.next = now + OBSERVATION_BOUND;
            a.backoff = OBSERVATION_BOUND;
        }
    }

    /// Nothing is awaited any more (the step completed, the run is done).
    pub fn settled(&mut self) {
        self.awaited = None;
    }

    /// At `now`: the ask due, if the step awaited is overdue (then the next one is due after
    /// twice the previous wait, at most [`MAX_BACKOFF`]).
    pub fn due(&mut self, now: Duration) -> Option<Ask> {
        let a = self.awaited.as_mut()?;
        if now < a.next {
            return None;
        }
        a.backoff = (a.backoff * 2).min(MAX_BACKOFF);
        a.next = now + a.backoff;
        self.asked += 1;
        Some(Ask {
            request: a.request.clone(),
            missing: a.missing,
            waited: now.saturating_sub(a.since),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(step: u32) -> PlanRequest {
        PlanRequest {
            run: 1,
            episode: 0,
            step,
            steps_left: 3,
            belief_sent_ns: 0,
        }
    }

    const S: fn(u64) -> Duration = Duration::from_secs;

    #[test]
    fn asks_after_the_bound_then_backs_off() {
        let mut w = StepWatch::new(Duration::from_millis(300));
        assert_eq!(action_bound(Duration::from_millis(300)), S(1));
        assert_eq!(
            action_bound(Duration::from_millis(500)),
            Duration::from_millis(1500)
        );
        assert_eq!(w.due(S(100)), None, "nothing awaited, nothing asked");
        w.requested(request(2), S(10));
        assert_eq!(w.due(S(10) + Duration::from_millis(999)), None);
        let ask = w.due(S(11)).expect("due at the bound");
        assert_eq!(
            (ask.missing, ask.waited, ask.request.step),
            (Missing::Action, S(1), 2)
        );
        assert_eq!(w.due(S(12)), None, "backoff: the next in 2 s");
        assert!(w.due(S(13)).is_some());
        assert_eq!(w.due(S(16)), None, "then 4 s");
        assert!(w.due(S(17)).is_some());
        assert_eq!(w.asked(), 3);
    }

    #[test]
    fn the_action_restarts_the_bound_for_the_observation() {
        let mut w = StepWatch::new(S(4));
        w.requested(request(0), S(0));
        assert_eq!(w.due(S(5)), None, "three deadlines for the action");
        w.action_arrived(S(5));
        w.action_arrived(S(6));
        assert_eq!(w.due(S(6)), None);
        let ask = w.due(S(7)).expect("2 s after the action");
        assert_eq!((ask.missing, ask.waited), (Missing::Observation, S(2)));
        w.settled();
        assert_eq!(w.due(S(1000)), None);
    }

    #[test]
    fn backoff_is_capped() {
        let mut w = StepWatch::new(S(20));
        w.requested(request(0), S(0));
        let mut at = S(60);
        for _ in 0..5 {
            assert!(w.due(at).is_some());
            at += MAX_BACKOFF;
        }
        assert_eq!(w.asked(), 5);
    }
}
