//! The Bayes-adaptive agent: POMCP over the belief's particles, each simulation on one
//! particle with its networks frozen, then the rejection-sampling update with online SGD.

use robrl_domains::{Action, FactoredPomdp, FeatureVec};

use super::belief::{Belief, BeliefSettings, Evidence, UpdateStats};
use super::model::BaModel;
use super::prior::PriorEnsemble;
use super::sets::{BeliefSets, plan_on};
use super::variant::{NetSpec, Variant};
use crate::agent::{Agent, StepContext};
use crate::clock::Clock;
use crate::filter::FilterStats;
use crate::planner::{Forest, PomcpConfig, SearchStats, TreeSplit};
use crate::seed::{Purpose, rng_for};

/// The belief side of a learning agent: the model, the belief and its updates (what the
/// runtime's learner actor runs; the planner side is [`plan_on`] over the belief's sets).
#[derive(Debug)]
pub struct BeliefTracker<D: FactoredPomdp> {
    model: BaModel<D>,
    belief: Option<Belief>,
    settings: BeliefSettings,
    last_update: Option<UpdateStats>,
}

impl<D: FactoredPomdp> BeliefTracker<D> {
    /// A tracker of `prior`'s variant on `domain` (its structure only: the truth is never read).
    pub fn new(domain: D, prior: &PriorEnsemble, settings: BeliefSettings) -> Self {
        let spec = NetSpec::new(&domain, prior.header.variant);
        Self {
            model: BaModel::new(domain, spec, prior.particles()),
            belief: None,
            settings,
            last_update: None,
        }
    }

    /// The variant.
    pub fn variant(&self) -> Variant {
        self.model.spec().variant
    }

    /// The current belief, once the first episode started.
    pub fn belief(&self) -> Option<&Belief> {
        self.belief.as_ref()
    }

    /// The current belief, to move its sets (see [`Belief::adopt_memory`]).
    pub fn belief_mut(&mut self) -> Option<&mut Belief> {
        self.belief.as_mut()
    }

    /// Statistics of the last belief update.
    pub fn last_update(&self) -> Option<&UpdateStats> {
        self.last_update.as_ref()
    }

    /// The model.
    pub fn model(&self) -> &BaModel<D> {
        &self.model
    }

    /// Takes `belief` as the current one (a learner restored from a snapshot); a later
    /// [`Self::begin_episode`] resets its states instead of drawing from the prior.
    pub fn restore(&mut self, belief: Belief) {
        self.belief = Some(belief);
    }

    /// An episode starts: the first draws the initial belief from the prior (seeded by
    /// `(run, episode, 0, EpisodeStart)`), later ones reset the particle states to `s0`.
    pub fn begin_episode(&mut self, run_seed: u64, episode: u64) -> &Belief {
        match &mut self.belief {
            Some(belief) => belief.reset_states(),
            None => {
                let mut rng = rng_for(run_seed, episode, 0, Purpose::EpisodeStart);
                self.belief = Some(Belief::from_prior(
                    &self.model,
                    self.settings.particles,
                    &mut rng,
                ));
            }
        }
        self.belief.as_ref().expect("set above")
    }

    /// The rejection-sampling update after the real step `(action, obs, reward)` of `ctx`,
    /// seeded by `(run, episode, step, Belief)`.
    ///
    /// # Panics
    /// Before the first [`Self::begin_episode`].
    pub fn observe(
        &mut self,
        ctx: &StepContext,
        action: Action,
        obs: &FeatureVec,
        reward: f64,
    ) -> &UpdateStats {
        let belief = self.belief.as_mut().expect("begin_episode ran first");
        let mut rng = rng_for(ctx.run_seed, ctx.episode, ctx.step, Purpose::Belief);
        let evidence = Evidence {
            obs,
            reward: self.settings.reward_evidence.then_some(reward),
        };
        let stats = belief.update(&self.model, action, evidence, &self.settings, &mut rng);
        self.last_update.insert(stats)
    }
}

/// A learning agent of one variant: a [`BeliefTracker`] and POMCP over its belief (one tree, or
/// several merged: [`Self::with_trees`]).
#[derive(Debug)]
pub struct BaAgent<D: FactoredPomdp> {
    tracker: BeliefTracker<D>,
    planner: PomcpConfig,
    forest: Forest<FeatureVec>,
}

impl<D: FactoredPomdp> BaAgent<D> {
    /// An agent of `prior`'s variant on `domain` (its structure only: the agent never reads
    /// the domain's truth).
    pub fn new(
        domain: D,
        prior: &PriorEnsemble,
        planner: PomcpConfig,
        settings: BeliefSettings,
    ) -> Self {
        Self {
            tracker: BeliefTracker::new(domain, prior, settings),
            planner,
            forest: Forest::new(TreeSplit::default()),
        }
    }

    /// The same agent planning with the trees and threads of `split` (one tree by default).
    pub fn with_trees(mut self, split: TreeSplit) -> Self {
        self.forest = Forest::new(split);
        self
    }

    /// The variant.
    pub fn variant(&self) -> Variant {
        self.tracker.variant()
    }

    /// The current belief, once the first episode started.
    pub fn belief(&self) -> Option<&Belief> {
        self.tracker.belief()
    }

    /// Statistics of the last belief update.
    pub fn last_update(&self) -> Option<&UpdateStats> {
        self.tracker.last_update()
    }

    /// The model planned on.
    pub fn model(&self) -> &BaModel<D> {
        self.tracker.model()
    }
}

impl<D: FactoredPomdp + Sync> Agent for BaAgent<D> {
    fn name(&self) -> &str {
        self.variant().name()
    }

    fn begin_episode(&mut self, run_seed: u64, episode: u64) {
        self.tracker.begin_episode(run_seed, episode);
        self.forest.forget();
    }

    fn act(&mut self, ctx: &StepContext, clock: &dyn Clock) -> (Action, Option<SearchStats>) {
        let belief = self.tracker.belief().expect("begin_episode ran first");
        let sets = BeliefSets::of(belief);
        let (action, stats) = plan_on(
            &mut self.forest,
            self.tracker.model(),
            &sets,
            ctx,
            &self.planner,
            clock,
        );
        (action, Some(stats))
    }

    fn observe(
        &mut self,
        ctx: &StepContext,
        action: Action,
        obs: &FeatureVec,
        reward: f64,
    ) -> Option<FilterStats> {
        let stats = self.tracker.observe(ctx, action, obs, reward);
        if self.planner.keep_subtree {
            self.forest.advance(action, *obs);
        }
        Some(FilterStats {
            attempts: stats.attempts,
            accepted: stats.accepted,
            fallback: stats.fallback_resampled || stats.fallback_unmatched,
        })
    }

    fn belief_digest(&self) -> Option<u64> {
        self.tracker.belief().map(Belief::digest)
    }
}
