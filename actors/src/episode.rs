//! The bookkeeping of a run's episodes: where the run is, when an episode ends, its return and
//! what its end reports. One rule for the in-process episode loop ([`crate::agent::run_episode`])
//! and the runtime's learner actor, so both end the same episodes at the same steps.
//!
//! Guarantees:
//! - **The end-of-episode rule**: an episode ends after a step that is terminal or the last the
//!   horizon allows (`step + 1 == horizon`); no belief update follows that step ([`AfterStep`]
//!   says `Ended` instead of `Learn`).
//! - **The return** is [`robrl_domains::discounted_return`] of the episode's rewards in order (the
//!   first reward undiscounted).
//! - The cursor advances exactly once per recorded step; after an episode that is not the run's
//!   last it points at step 0 of the next one; after the last, [`EpisodeBook::complete`] holds and
//!   recording more is refused ([`BookError::Complete`]), never silently counted.
//! - No clock, no randomness, no I/O: a pure function of the recorded steps.

use robrl_domains::discounted_return;
use serde::{Deserialize, Serialize};

/// Where in a run a decision is made.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct StepContext {
    /// The run's seed.
    pub run_seed: u64,
    /// Episode index, from 0.
    pub episode: u64,
    /// Step index within the episode, from 0.
    pub step: u64,
    /// Steps left before the episode cap.
    pub steps_left: usize,
}

/// What the bookkeeping needs of one real step.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepResult {
    /// The reward received.
    pub reward: f64,
    /// The step ended in a terminal state.
    pub terminal: bool,
    /// Planner simulations spent on the step's decision.
    pub simulations: u64,
    /// The decision came after its deadline.
    pub missed_deadline: bool,
}

/// What an episode's end reports.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSummary {
    /// Episode index, from 0.
    pub episode: u64,
    /// Steps taken.
    pub steps: u32,
    /// Discounted return.
    pub ret: f64,
    /// Whether the last step was terminal (rather than the horizon's last).
    pub terminal: bool,
    /// Planner simulations over the episode.
    pub simulations: u64,
    /// Decisions that came after their deadline.
    pub deadline_misses: u32,
    /// It was the run's last episode.
    pub last: bool,
}

/// Where a run is: the step whose action and observation are awaited.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct Cursor {
    /// Episode index, from 0.
    pub episode: u64,
    /// Step index within the episode, from 0.
    pub step: u64,
}

/// What follows a recorded step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AfterStep {
    /// The episode goes on: update the belief with the step, seeded by this context (the
    /// recorded step's).
    Learn(StepContext),
    /// The episode ended with this step (no belief update).
    Ended(EpisodeSummary),
}

/// A step the book cannot take.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum BookError {
    /// Every episode of the run is recorded.
    #[error("the run's {0} episodes are complete: no further step is recorded")]
    Complete(u64),
}

/// A book read back from elsewhere (a snapshot) that does not fit the run.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum BookMismatch {
    /// Another run seed.
    #[error("a book of run seed {found}, expected {expected}")]
    RunSeed {
        /// The book's.
        found: u64,
        /// The run's.
        expected: u64,
    },
    /// Another horizon or discount.
    #[error("a book of horizon {horizon} and discount {discount}, not the domain's")]
    Domain {
        /// The book's horizon.
        horizon: usize,
        /// The book's discount.
        discount: f64,
    },
    /// A cursor that disagrees with the rewards and returns held.
    #[error("a book at episode {episode} step {step} whose rewards or returns disagree")]
    Inconsistent {
        /// Its episode.
        episode: u64,
        /// Its step.
        step: u64,
    },
}

/// The episode bookkeeping of one run of `episodes` episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeBook {
    run_seed: u64,
    horizon: usize,
    discount: f64,
    episodes: u64,
    at: Cursor,
    rewards: Vec<f64>,
    simulations: u64,
    deadline_misses: u32,
    returns: Vec<f64>,
}

impl EpisodeBook {
    /// A run of `episodes` episodes of at most `horizon` steps, discounted by `discount`, at
    /// step 0 of episode 0.
    pub fn new(run_seed: u64, horizon: usize, discount: f64, episodes: u64) -> Self {
        Self {
            run_seed,
            horizon,
            discount,
            episodes,
            at: Cursor {
                episode: 0,
                step: 0,
            },
            rewards: Vec::new(),
            simulations: 0,
            deadline_misses: 0,
            returns: Vec::new(),
        }
    }

    /// The bookkeeping of episode `episode` alone (the in-process loop runs one at a time).
    pub fn for_episode(run_seed: u64, horizon: usize, discount: f64, episode: u64) -> Self {
        let mut book = Self::new(run_seed, horizon, discount, episode + 1);
        book.at.episode = episode;
        book
    }

    /// The step awaited.
    pub fn cursor(&self) -> Cursor {
        self.at
    }

    /// The context of the step awaited (what its decision is seeded by).
    pub fn context(&self) -> StepContext {
        StepContext {
            run_seed: self.run_seed,
            episode: self.at.episode,
            step: self.at.step,
            steps_left: self.horizon.saturating_sub(self.at.step as usize),
        }
    }

    /// The returns of the episodes ended so far, in order.
    pub fn returns(&self) -> &[f64] {
        &self.returns
    }

    /// Every episode of the run is recorded.
    pub fn complete(&self) -> bool {
        self.at.episode >= self.episodes
    }

    /// The episodes of the run.
    pub fn episodes(&self) -> u64 {
        self.episodes
    }

    /// The same book for a run of `episodes` episodes (a finished run continued for more).
    pub fn with_episodes(mut self, episodes: u64) -> Self {
        self.episodes = episodes;
        self
    }

    /// Checks that this book (read back from a snapshot) belongs to a run seeded by `run_seed`
    /// with this `horizon` and `discount`, and is consistent with itself: the step awaited is
    /// within the horizon, one reward is held per step taken in the episode, one return per
    /// episode ended.
    pub fn check(&self, run_seed: u64, horizon: usize, discount: f64) -> Result<(), BookMismatch> {
        if self.run_seed != run_seed {
            return Err(BookMismatch::RunSeed {
                found: self.run_seed,
                expected: run_seed,
            });
        }
        if self.horizon != horizon || self.discount.to_bits() != discount.to_bits() {
            return Err(BookMismatch::Domain {
                horizon: self.horizon,
                discount: self.discount,
            });
        }
        let steps_ok = (self.at.step as usize) < horizon.max(1)
            && self.rewards.len() as u64 == self.at.step
            && self.returns.len() as u64 == self.at.episode;
        if !steps_ok
            || self
                .rewards
                .iter()
                .chain(&self.returns)
                .any(|v| !v.is_finite())
        {
            return Err(BookMismatch::Inconsistent {
                episode: self.at.episode,
                step: self.at.step,
            });
        }
        Ok(())
    }

    /// Records the awaited step and says what follows it.
    pub fn record(&mut self, step: &StepResult) -> Result<AfterStep, BookError> {
        if self.complete() {
            return Err(BookError::Complete(self.episodes));
        }
        let ctx = self.context();
        self.rewards.push(step.reward);
        self.simulations += step.simulations;
        self.deadline_misses += u32::from(step.missed_deadline);
        if !(step.terminal || ctx.step as usize + 1 >= self.horizon) {
            self.at.step += 1;
            return Ok(AfterStep::Learn(ctx));
        }
        let ret = discounted_return(&self.rewards, self.discount);
        self.returns.push(ret);
        let summary = EpisodeSummary {
            episode: ctx.episode,
            steps: self.rewards.len() as u32,
            ret,
            terminal: step.terminal,
            simulations: self.simulations,
            deadline_misses: self.deadline_misses,
            last: ctx.episode + 1 >= self.episodes,
        };
        self.rewards.clear();
        self.simulations = 0;
        self.deadline_misses = 0;
        self.at = Cursor {
            episode: ctx.episode + 1,
            step: 0,
        };
        Ok(AfterStep::Ended(summary))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(reward: f64, terminal: bool) -> StepResult {
        StepResult {
            reward,
            terminal,
            simulations: 10,
            missed_deadline: reward < 0.0,
        }
    }

    #[test]
    fn an_episode_ends_at_a_terminal_step_with_its_discounted_return() {
        let mut book = EpisodeBook::new(7, 20, 0.5, 2);
        let first = book.record(&step(-1.0, false)).unwrap();
        assert_eq!(
            first,
            AfterStep::Learn(StepContext {
                run_seed: 7,
                episode: 0,
                step: 0,
                steps_left: 20
            })
        );
        assert_eq!(
            book.cursor(),
            Cursor {
                episode: 0,
                step: 1
            }
        );
        let AfterStep::Ended(end) = book.record(&step(4.0, true)).unwrap() else {
            panic!("a terminal step ends the episode");
        };
        assert_eq!(end.ret, -1.0 + 0.5 * 4.0);
        assert_eq!((end.episode, end.steps, end.terminal), (0, 2, true));
        assert_eq!(
            (end.simulations, end.deadline_misses, end.last),
            (20, 1, false)
        );
        assert_eq!(
            book.cursor(),
            Cursor {
                episode: 1,
                step: 0
            }
        );
        assert_eq!(book.returns(), &[1.0]);
        assert!(!book.complete());
    }

    #[test]
    fn the_horizon_ends_an_episode_and_the_last_episode_completes_the_run() {
        let mut book = EpisodeBook::new(0, 3, 1.0, 1);
        assert!(matches!(
            book.record(&step(1.0, false)),
            Ok(AfterStep::Learn(_))
        ));
        assert!(matches!(
            book.record(&step(1.0, false)),
            Ok(AfterStep::Learn(_))
        ));
        let Ok(AfterStep::Ended(end)) = book.record(&step(1.0, false)) else {
            panic!("the horizon's last step ends the episode");
        };
        assert_eq!(
            (end.steps, end.terminal, end.last, end.ret),
            (3, false, true, 3.0)
        );
        assert!(book.complete());
        assert_eq!(book.record(&step(1.0, false)), Err(BookError::Complete(1)));
        assert_eq!(book.returns(), &[3.0]);
    }

    #[test]
    fn a_book_of_one_episode_starts_there() {
        let mut book = EpisodeBook::for_episode(3, 2, 1.0, 5);
        assert_eq!(
            book.cursor(),
            Cursor {
                episode: 5,
                step: 0
            }
        );
        assert_eq!(book.context().steps_left, 2);
        let Ok(AfterStep::Learn(ctx)) = book.record(&step(0.0, false)) else {
            panic!("one step of two");
        };
        assert_eq!((ctx.episode, ctx.step), (5, 0));
        assert!(matches!(
            book.record(&step(0.0, false)),
            Ok(AfterStep::Ended(EpisodeSummary {
                episode: 5,
                last: true,
                ..
            }))
        ));
    }
}
