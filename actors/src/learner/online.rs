//! The online learner of one run: the belief ([`BeliefTracker`]) and the episodes'
//! bookkeeping ([`EpisodeBook`]) driven by the real steps, as the runtime's learner actor runs
//! it. The actor adds only the journal, the messages, the timings and the results file.
//!
//! Guarantees (the in-process loop [`crate::agent::run_episode`] with a [`super::BaAgent`]
//! makes the same calls in the same order, so both end in the same belief and returns):
//! - Episode 0's belief is drawn from the prior when the learner is made; a later episode
//!   begins (particle states reset to `s0`) right after the step that ended the one before.
//! - A step that ends its episode updates nothing; every other step is one rejection-sampling
//!   update seeded by that step's `(run, episode, step, Belief)`.
//! - Replaying the same steps into a fresh learner gives the same belief: the learner is a pure
//!   function of the prior, the settings and the steps.
//! - [`LearnerCore::image`] and [`LearnerCore::restore`] round-trip: a learner restored from the
//!   image of another after step `n`, then given steps `n+1..`, ends exactly where the other
//!   does given them (same belief digest, same returns).

use robrl_domains::{Action, FactoredPomdp, FeatureVec};

use super::agent::BeliefTracker;
use super::belief::{Belief, BeliefSettings, UpdateStats};
use super::image::{ImageError, ImageFit, LearnerImage};
use super::model::BaModel;
use super::prior::PriorEnsemble;
use super::store::{SetMemory, StoreError};
use crate::episode::{AfterStep, BookError, Cursor, EpisodeBook, EpisodeSummary, StepResult};

/// What one real step did to the learner.
#[derive(Clone, Debug, PartialEq)]
pub struct StepReport {
    /// The episode the step ended, if it ended one.
    pub ended: Option<EpisodeSummary>,
    /// The belief update's statistics, if the step was learned from.
    pub update: Option<UpdateStats>,
}

/// The online learner of one run.
#[derive(Debug)]
pub struct LearnerCore<D: FactoredPomdp> {
    tracker: BeliefTracker<D>,
    book: EpisodeBook,
    run_seed: u64,
}

impl<D: FactoredPomdp> LearnerCore<D> {
    /// The learner of a run of `episodes` episodes seeded by `run_seed`, on `domain`'s structure
    /// (its truth is never read) with `prior`; episode 0 has begun.
    pub fn new(
        domain: D,
        prior: &PriorEnsemble,
        settings: BeliefSettings,
        run_seed: u64,
        episodes: u64,
    ) -> Self {
        let book = EpisodeBook::new(run_seed, domain.horizon(), domain.discount(), episodes);
        let mut tracker = BeliefTracker::new(domain, prior, settings);
        tracker.begin_episode(run_seed, 0);
        Self {
            tracker,
            book,
            run_seed,
        }
    }

    /// The learner of [`Self::new`]'s run, restored from `image` (taken after some step of the
    /// same run, or of the same run with fewer episodes: the book takes `episodes`), checked
    /// against the run first. At an episode's start the particle states are at their `s0`.
    pub fn restore(
        domain: D,
        prior: &PriorEnsemble,
        settings: BeliefSettings,
        run_seed: u64,
        episodes: u64,
        image: &LearnerImage,
    ) -> Result<Self, ImageError> {
        image
            .book
            .check(run_seed, domain.horizon(), domain.discount())?;
        let at = image.book.cursor();
        if at.episode > episodes || (at.episode == episodes && at.step > 0) {
            return Err(ImageError::BeyondRun {
                episode: at.episode,
                episodes,
            });
        }
        image.check(&ImageFit {
            particles: settings.particles,
            transition: &prior.header.transition_shape,
            observation: &prior.header.observation_shape,
            schema: domain.state_schema(),
        })?;
        let belief = image.belief()?;
        let book = image.book.clone().with_episodes(episodes);
        let mut tracker = BeliefTracker::new(domain, prior, settings);
        tracker.restore(belief);
        if at.step == 0 && !book.complete() {
            tracker.begin_episode(run_seed, at.episode);
        }
        Ok(Self {
            tracker,
            book,
            run_seed,
        })
    }

    /// The image of the learner now (no weights copied; see [`LearnerImage`]).
    pub fn image(&self) -> LearnerImage {
        LearnerImage::of(self.belief(), &self.book)
    }

    /// The model the belief is planned on (the planner's side: [`super::plan_on`]).
    pub fn model(&self) -> &BaModel<D> {
        self.tracker.model()
    }

    /// The step awaited.
    pub fn cursor(&self) -> Cursor {
        self.book.cursor()
    }

    /// The episodes' bookkeeping (the context of the step awaited, the returns).
    pub fn book(&self) -> &EpisodeBook {
        &self.book
    }

    /// The belief the step awaited is planned on.
    pub fn belief(&self) -> &Belief {
        self.tracker
            .belief()
            .expect("the tracker began episode 0 when the learner was made")
    }

    /// Moves the belief's sets into shared memory (see [`Belief::adopt_memory`]): the belief
    /// itself, its digest and every later update are unchanged.
    pub fn adopt_memory(
        &mut self,
        current: Box<dyn SetMemory>,
        spare: Box<dyn SetMemory>,
    ) -> Result<(), StoreError> {
        self.tracker
            .belief_mut()
            .expect("the tracker began episode 0 when the learner was made")
            .adopt_memory(current, spare)
    }

    /// The returns of the episodes ended so far.
    pub fn returns(&self) -> &[f64] {
        self.book.returns()
    }

    /// Every episode of the run is done.
    pub fn complete(&self) -> bool {
        self.book.complete()
    }

    /// Takes in the real step awaited: `action`, then `obs` and `result`.
    pub fn step(
        &mut self,
        action: Action,
        obs: &FeatureVec,
        result: &StepResult,
    ) -> Result<StepReport, BookError> {
        match self.book.record(result)? {
            AfterStep::Learn(ctx) => {
                let stats = self.tracker.observe(&ctx, action, obs, result.reward);
                Ok(StepReport {
                    ended: None,
                    update: Some(stats.clone()),
                })
            }
            AfterStep::Ended(summary) => {
                if !summary.last {
                    self.tracker
                        .begin_episode(self.run_seed, self.book.cursor().episode);
                }
                Ok(StepReport {
                    ended: Some(summary),
                    update: None,
                })
            }
        }
    }
}
