//! Planning on a belief whose networks live somewhere else: as `P` particles that each point
//! at one of the belief's distinct network sets.
//!
//! The learner's belief shares networks between particles until an update gives one its own
//! copy; [`BeliefSets`] is that structure made explicit (distinct sets, a set index per
//! particle, the particle states), which is exactly what the runtime lays out in its
//! shared-memory weight arena. A [`BeliefView`] is anything that can hand out a particle's state
//! and borrow its set's networks in place: [`BeliefSets`] in one process, the arena in the
//! runtime's planner. [`plan_on`] is the one planning step both use, so an in-process run and a
//! multi-process run make the same draws and choose the same actions.
//!
//! Guarantees: planning never copies a network; a simulation keeps its root particle's set for
//! its whole trajectory (the networks are frozen per simulation); root particles are drawn
//! uniformly by index with the planner's generator, the same draw as [`Belief::sample`]. With
//! several trees ([`TreeSplit`]) each tree has its own [`SetModel`] (its own buffers) and its
//! own generator, tree 0 the step's planning generator: one tree is exactly the one-tree search.

use std::cell::RefCell;

use rand::Rng;
use robrl_domains::{Action, FactoredPomdp, FeatureVec, Pomdp, Transition};

use super::belief::Belief;
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

use super::model::{BaModel, ModelScratch, NetsRef};
use crate::agent::StepContext;
use crate::clock::Clock;
use crate::planner::{Forest, Plan, PomcpConfig, SearchStats};
use crate::seed::{Purpose, derive_seed, derive_subseed};

/// A belief as particles over network sets, readable in place.
pub trait BeliefView {
    /// Particles.
    fn particles(&self) -> usize;
    /// The state features of `particle` (`< particles()`).
    fn state(&self, particle: usize) -> FeatureVec;
    /// The set index of `particle` (`< particles()`).
    fn set_of(&self, particle: usize) -> u32;
    /// The networks of `set`, borrowed in place (`set` as returned by [`Self::set_of`]).
    fn nets(&self, set: u32) -> NetsRef<'_>;
}

/// A planning state: the particle's features and the set of networks it simulates with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SetState {
    /// State features.
    pub features: FeatureVec,
    /// Index of its network set in the [`BeliefView`].
    pub set: u32,
}

/// The Bayes-adaptive model over a [`BeliefView`]'s sets, as a POMDP for the planner: one per
/// search tree, with that tree's buffers.
#[derive(Debug)]
pub struct SetModel<'a, D: FactoredPomdp, V: BeliefView> {
    model: &'a BaModel<D>,
    view: &'a V,
    scratch: RefCell<ModelScratch>,
}

impl<'a, D: FactoredPomdp, V: BeliefView> SetModel<'a, D, V> {
    /// `model` simulating with the networks of `view`.
    pub fn new(model: &'a BaModel<D>, view: &'a V) -> Self {
        Self {
            model,
            view,
            scratch: RefCell::new(ModelScratch::default()),
        }
    }

    /// A uniformly drawn particle of the view.
    pub fn sample_root<R: Rng + ?Sized>(&self, rng: &mut R) -> SetState {
        let particle = rng.random_range(0..self.view.particles());
        SetState {
            features: self.view.state(particle),
            set: self.view.set_of(particle),
        }
    }
}

impl<D: FactoredPomdp, V: BeliefView> Pomdp for SetModel<'_, D, V> {
    type State = SetState;
    type Obs = FeatureVec;

    fn num_actions(&self) -> usize {
        self.model.num_actions()
    }

    fn discount(&self) -> f64 {
        self.model.discount()
    }

    fn horizon(&self) -> usize {
        self.model.horizon()
    }

    /// A prior draw is never needed by the planner (roots come from the view); this draws a
    /// particle of the view so the model is still a complete POMDP.
    fn sample_initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> SetState {
        self.sample_root(rng)
    }

    fn step<R: Rng + ?Sized>(
        &self,
        state: &SetState,
        action: Action,
        rng: &mut R,
    ) -> Transition<SetState, FeatureVec> {
        let nets = self.view.nets(state.set);
        let step = self.model.step_features(
            &state.features,
            action,
            nets,
            &mut self.scratch.borrow_mut(),
            rng,
        );
        Transition {
            state: SetState {
                features: step.state,
                set: state.set,
            },
            obs: step.obs,
            reward: step.reward,
            terminal: step.terminal,
        }
    }

    /// The domain's rollout policy on the particle's features.
    fn rollout_action<R: Rng + ?Sized>(&self, state: &SetState, rng: &mut R) -> Action {
        self.model.domain().rollout_policy(&state.features, rng)
    }

    fn action_name(&self, action: Action) -> String {
        self.model.action_name(action)
    }
}

/// The generator of tree `tree` of the search of `ctx`'s step: tree 0's is the step's planning
/// generator `(run, episode, step, Plan)`.
pub fn tree_rng(ctx: &StepContext, tree: usize) -> Pcg64Mcg {
    let seed = derive_seed(ctx.run_seed, ctx.episode, ctx.step, Purpose::Plan);
    Pcg64Mcg::seed_from_u64(derive_subseed(seed, tree as u64))
}

/// One planning step on `view`: a search of `forest`'s trees, tree `t` seeded by
/// [`tree_rng`]`(ctx, t)`, with the steps left of `ctx` as the horizon.
pub fn plan_on<D: FactoredPomdp + Sync, V: BeliefView + Sync>(
    forest: &mut Forest<FeatureVec>,
    model: &BaModel<D>,
    view: &V,
    ctx: &StepContext,
    config: &PomcpConfig,
    clock: &dyn Clock,
) -> (Action, SearchStats) {
    let plan = plan_with_root(forest, model, view, ctx, config, clock);
    (plan.action, plan.stats)
}

/// [`plan_on`] with the whole [`Plan`]: the root statistics (visits and mean value per action,
/// merged over the trees) beside the action and the search statistics.
pub fn plan_with_root<D: FactoredPomdp + Sync, V: BeliefView + Sync>(
    forest: &mut Forest<FeatureVec>,
    model: &BaModel<D>,
    view: &V,
    ctx: &StepContext,
    config: &PomcpConfig,
    clock: &dyn Clock,
) -> Plan {
    forest.search(
        &|_| SetModel::new(model, view),
        &|model: &SetModel<'_, D, V>, rng: &mut Pcg64Mcg| model.sample_root(rng),
        &|tree| tree_rng(ctx, tree),
        ctx.steps_left,
        config,
        clock,
    )
}

/// A belief as distinct network sets (each once, in first-use order) and, per particle, its set
/// and state: what the runtime's arena holds. Borrows the belief (no copy, no allocation).
#[derive(Clone, Copy, Debug)]
pub struct BeliefSets<'a> {
    belief: &'a Belief,
}

impl<'a> BeliefSets<'a> {
    /// The sets of `belief` (particles sharing networks share a set).
    pub fn of(belief: &'a Belief) -> Self {
        Self { belief }
    }
}

impl BeliefView for BeliefSets<'_> {
    fn particles(&self) -> usize {
        self.belief.len()
    }

    fn state(&self, particle: usize) -> FeatureVec {
        self.belief.particles()[particle].features
    }

    fn set_of(&self, particle: usize) -> u32 {
        self.belief.particles()[particle].set
    }

    fn nets(&self, set: u32) -> NetsRef<'_> {
        self.belief.sets().nets(set)
    }
}
