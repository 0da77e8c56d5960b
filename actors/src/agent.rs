//! Agents and the episode loop shared by experiments and the runtime.
//!
//! An [`Agent`] acts, then observes. All its randomness comes from generators seeded by
//! `(run seed, episode, step, purpose)` ([`crate::seed`]), so an episode is a pure function of
//! the run seed, the agent's state at the episode start and the simulation budget.

use rand::Rng;
use robrl_domains::{Action, FactoredPomdp, FeatureVec};
use serde::{Deserialize, Serialize};

use crate::clock::Clock;
pub use crate::episode::StepContext;
use crate::episode::{AfterStep, EpisodeBook, StepResult};
use crate::filter::{FilterStats, rejection_update};
use crate::planner::{Pomcp, PomcpConfig, SearchStats};
use crate::seed::{Purpose, rng_for};

/// Something that picks actions and learns from observations.
pub trait Agent {
    /// A short name, as on the command line.
    fn name(&self) -> &str;
    /// Called before the first step of every episode.
    fn begin_episode(&mut self, run_seed: u64, episode: u64);
    /// Picks the action of this step.
    fn act(&mut self, ctx: &StepContext, clock: &dyn Clock) -> (Action, Option<SearchStats>);
    /// Takes in the observation (and the reward) that followed `action`.
    fn observe(
        &mut self,
        ctx: &StepContext,
        action: Action,
        obs: &FeatureVec,
        reward: f64,
    ) -> Option<FilterStats>;
    /// The digest of the learned belief ([`crate::learner::Belief::digest`]), for an agent that
    /// learns one; `None` otherwise.
    fn belief_digest(&self) -> Option<u64> {
        None
    }
    /// Called once an episode has ended, with the whole episode (its last reward too, which
    /// no [`Agent::observe`] call sees). Nothing by default; a model-free agent learns here.
    fn end_episode(&mut self, _ctx: &StepContext, _record: &EpisodeRecord) {}
}

/// One step of an episode, as recorded.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// The action taken.
    pub action: Action,
    /// The reward received.
    pub reward: f64,
    /// The observation received.
    pub obs: Vec<u16>,
    /// The planner's statistics, if the agent planned.
    pub search: Option<SearchStats>,
    /// The belief update's statistics, if the agent tracks a belief.
    pub filter: Option<FilterStats>,
}

/// A finished episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Its steps.
    pub steps: Vec<StepRecord>,
    /// Discounted return, the first reward undiscounted.
    pub discounted_return: f64,
    /// Whether it ended in a terminal state (rather than at the step cap).
    pub terminal: bool,
}

/// Runs one episode of `agent` in the true `world`; the episode ends by the rule of
/// [`EpisodeBook`] (a terminal step or the horizon's last, with no update after it).
pub fn run_episode<D: FactoredPomdp>(
    world: &D,
    agent: &mut dyn Agent,
    run_seed: u64,
    episode: u64,
    clock: &dyn Clock,
) -> EpisodeRecord {
    agent.begin_episode(run_seed, episode);
    let mut book = EpisodeBook::for_episode(run_seed, world.horizon(), world.discount(), episode);
    let mut state = world.sample_initial_state(&mut rng_for(run_seed, episode, 0, Purpose::World));
    let mut steps = Vec::new();
    loop {
        let ctx = book.context();
        let (action, search) = agent.act(&ctx, clock);
        let mut rng = rng_for(run_seed, episode, ctx.step + 1, Purpose::World);
        let step = world.step(&state, action, &mut rng);
        let result = StepResult {
            reward: step.reward,
            terminal: step.terminal,
            simulations: search.as_ref().map_or(0, |s| s.simulations),
            missed_deadline: false,
        };
        let after = book
            .record(&result)
            .expect("a book of one episode takes its steps until that episode ends");
        let filter = match after {
            AfterStep::Learn(ctx) => agent.observe(&ctx, action, &step.obs, step.reward),
            AfterStep::Ended(_) => None,
        };
        steps.push(StepRecord {
            action,
            reward: step.reward,
            obs: step.obs.as_slice().to_vec(),
            search,
            filter,
        });
        state = step.state;
        if let AfterStep::Ended(end) = after {
            let record = EpisodeRecord {
                discounted_return: end.ret,
                steps,
                terminal: end.terminal,
            };
            agent.end_episode(&ctx, &record);
            return record;
        }
    }
}

/// One planning step: a search seeded by `(run, episode, step, Plan)` from the belief that
/// `sample` draws from, with the steps left of `ctx` as the horizon.
pub fn plan_step<P, F>(
    tree: &mut Pomcp<P::Obs>,
    model: &P,
    sample: F,
    ctx: &StepContext,
    config: &PomcpConfig,
    clock: &dyn Clock,
) -> (Action, Option<SearchStats>)
where
    P: robrl_domains::Pomdp,
    F: FnMut(&mut rand_pcg::Pcg64Mcg) -> P::State,
{
    let mut rng = rng_for(ctx.run_seed, ctx.episode, ctx.step, Purpose::Plan);
    let plan = tree.search(model, sample, ctx.steps_left, config, clock, &mut rng);
    (plan.action, Some(plan.stats))
}

/// Uniformly random actions.
#[derive(Debug)]
pub struct RandomAgent {
    num_actions: usize,
}

impl RandomAgent {
    /// A random agent over `num_actions` actions.
    pub fn new(num_actions: usize) -> Self {
        Self { num_actions }
    }
}

impl Agent for RandomAgent {
    fn name(&self) -> &str {
        "random"
    }

    fn begin_episode(&mut self, _run_seed: u64, _episode: u64) {}

    fn act(&mut self, ctx: &StepContext, _clock: &dyn Clock) -> (Action, Option<SearchStats>) {
        let mut rng = rng_for(ctx.run_seed, ctx.episode, ctx.step, Purpose::RandomPolicy);
        (rng.random_range(0..self.num_actions), None)
    }

    fn observe(
        &mut self,
        _: &StepContext,
        _: Action,
        _: &FeatureVec,
        _: f64,
    ) -> Option<FilterStats> {
        None
    }
}

/// Settings of a belief tracked by rejection sampling.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BeliefConfig {
    /// Particles `P`.
    pub particles: usize,
    /// Proposal attempts per update before the fallback, as a multiple of `P`.
    pub attempts_per_particle: u64,
}

impl Default for BeliefConfig {
    fn default() -> Self {
        Self {
            particles: 1024,
            attempts_per_particle: 64,
        }
    }
}

/// POMCP on the true model with a rejection-sampling belief: the paper's upper bound.
#[derive(Debug)]
pub struct PomcpTrueAgent<D: FactoredPomdp> {
    model: D,
    planner: PomcpConfig,
    belief: BeliefConfig,
    particles: Vec<D::State>,
    tree: Pomcp<FeatureVec>,
}

impl<D: FactoredPomdp> PomcpTrueAgent<D> {
    /// Plans on `model` (the true domain) with the given search and belief settings.
    pub fn new(model: D, planner: PomcpConfig, belief: BeliefConfig) -> Self {
        Self {
            model,
            planner,
            belief,
            particles: Vec::new(),
            tree: Pomcp::new(),
        }
    }
}

impl<D: FactoredPomdp> Agent for PomcpTrueAgent<D> {
    fn name(&self) -> &str {
        "pomcp-true"
    }

    fn begin_episode(&mut self, run_seed: u64, episode: u64) {
        let mut rng = rng_for(run_seed, episode, 0, Purpose::EpisodeStart);
        self.particles = (0..self.belief.particles)
            .map(|_| self.model.sample_initial_state(&mut rng))
            .collect();
        self.tree.forget();
    }

    fn act(&mut self, ctx: &StepContext, clock: &dyn Clock) -> (Action, Option<SearchStats>) {
        let particles = &self.particles;
        let sample =
            |rng: &mut rand_pcg::Pcg64Mcg| particles[rng.random_range(0..particles.len())].clone();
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
        _reward: f64,
    ) -> Option<FilterStats> {
        let mut rng = rng_for(ctx.run_seed, ctx.episode, ctx.step, Purpose::Belief);
        let target = self.belief.particles;
        let cap = self.belief.attempts_per_particle * target as u64;
        let (particles, stats) = rejection_update(
            &self.model,
            &self.particles,
            action,
            obs,
            target,
            cap,
            &mut rng,
        );
        self.particles = particles;
        if self.planner.keep_subtree {
            self.tree.advance(action, *obs);
        }
        Some(stats)
    }
}
