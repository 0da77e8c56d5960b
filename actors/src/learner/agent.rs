//! The Bayes-adaptive agent: POMCP over the belief's particles, each simulation on one
//! particle with its networks frozen, then the rejection-sampling update with online SGD.

use robrl_domains::{Action, FactoredPomdp, FeatureVec};

use super::belief::{Belief, BeliefSettings, Evidence, UpdateStats};
use super::model::BaModel;
use super::prior::PriorEnsemble;
use super::variant::{NetSpec, Variant};
use crate::agent::{Agent, StepContext, plan_step};
use crate::clock::Clock;
use crate::filter::FilterStats;
use crate::planner::{Pomcp, PomcpConfig, SearchStats};
use crate::seed::{Purpose, rng_for};

/// A learning agent of one variant.
#[derive(Debug)]
pub struct BaAgent<D: FactoredPomdp> {
    model: BaModel<D>,
    belief: Option<Belief>,
    settings: BeliefSettings,
    planner: PomcpConfig,
    tree: Pomcp<FeatureVec>,
    last_update: Option<UpdateStats>,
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
        let spec = NetSpec::new(&domain, prior.header.variant);
        Self {
            model: BaModel::new(domain, spec, prior.particles()),
            belief: None,
            settings,
            planner,
            tree: Pomcp::new(),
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

    /// Statistics of the last belief update.
    pub fn last_update(&self) -> Option<&UpdateStats> {
        self.last_update.as_ref()
    }

    /// The model planned on.
    pub fn model(&self) -> &BaModel<D> {
        &self.model
    }
}

impl<D: FactoredPomdp> Agent for BaAgent<D> {
    fn name(&self) -> &str {
        self.variant().name()
    }

    fn begin_episode(&mut self, run_seed: u64, episode: u64) {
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
    }

    fn act(&mut self, ctx: &StepContext, clock: &dyn Clock) -> (Action, Option<SearchStats>) {
        let belief = self.belief.as_ref().expect("begin_episode ran first");
        let sample = |rng: &mut rand_pcg::Pcg64Mcg| belief.sample(rng);
        plan_step(
            &mut self.tree,
            &self.model,
            sample,
            ctx,
            &self.planner,
            clock,
        )
    }

    fn observe(
        &mut self,
        ctx: &StepContext,
        action: Action,
        obs: &FeatureVec,
        reward: f64,
    ) -> Option<FilterStats> {
        let belief = self.belief.as_mut().expect("begin_episode ran first");
        let mut rng = rng_for(ctx.run_seed, ctx.episode, ctx.step, Purpose::Belief);
        let evidence = Evidence {
            obs,
            reward: self.settings.reward_evidence.then_some(reward),
        };
        let stats = belief.update(&self.model, action, evidence, &self.settings, &mut rng);
        let report = FilterStats {
            attempts: stats.attempts,
            accepted: stats.accepted,
            fallback: stats.fallback_resampled || stats.fallback_unmatched,
        };
        self.last_update = Some(stats);
        Some(report)
    }
}
