//! The POMDP vocabulary every planner and learner in robrl speaks.
//!
//! A [`Pomdp`] is a *generative* model: it samples an initial state and, given a state and an
//! action, samples the next state, the observation, the reward and whether the episode ended.
//! Randomness is always injected; an implementation never reaches for a global generator, so a
//! seeded generator gives the same trajectory on every machine and in every process.

use std::fmt::Debug;
use std::hash::Hash;

use rand::Rng;

/// Index of an action, `0..num_actions()`.
pub type Action = usize;

/// What one call of [`Pomdp::step`] produced.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Transition<S, O> {
    /// The next state `s'`.
    pub state: S,
    /// The observation `o` emitted with `s'`.
    pub obs: O,
    /// The (undiscounted) reward of this step.
    pub reward: f64,
    /// `true` when `s'` ends the episode.
    pub terminal: bool,
}

/// A generative partially observable Markov decision process.
///
/// Implement it for a new problem and every robrl planner can plan on it; see the example on
/// `robrl_actors::planner`.
pub trait Pomdp {
    /// A full simulator state (it may hold more than the agent's state features).
    type State: Clone + Debug;
    /// An observation. Planners branch on observations, so they must compare and hash cheaply.
    type Obs: Copy + Eq + Hash + Debug;

    /// Number of actions; actions are `0..num_actions()`.
    fn num_actions(&self) -> usize;
    /// Discount factor `gamma` in `[0, 1]`.
    fn discount(&self) -> f64;
    /// Maximum number of steps of one episode.
    fn horizon(&self) -> usize;
    /// Samples `s0 ~ p(s0)`.
    fn sample_initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> Self::State;
    /// Samples `(s', o, r, terminal)` for `action` taken in `state`.
    fn step<R: Rng + ?Sized>(
        &self,
        state: &Self::State,
        action: Action,
        rng: &mut R,
    ) -> Transition<Self::State, Self::Obs>;
    /// The action a planner's rollout takes from `state` when it asks the domain
    /// (`robrl_actors::planner::Rollout::Domain`). Uniformly random by default: exactly one
    /// `rng.random_range(0..num_actions())`, the draw of the paper's uniform rollout. A domain
    /// may supply a better policy; it may read only what the agent's own model of a state holds
    /// (so a learned model plans with it too).
    fn rollout_action<R: Rng + ?Sized>(&self, _state: &Self::State, rng: &mut R) -> Action {
        rng.random_range(0..self.num_actions())
    }
    /// A short human-readable name of `action`, for logs and tables.
    fn action_name(&self, action: Action) -> String {
        format!("a{action}")
    }
}

/// Discounted return of a reward sequence, the first reward undiscounted.
pub fn discounted_return(rewards: &[f64], gamma: f64) -> f64 {
    rewards
        .iter()
        .rev()
        .fold(0.0, |acc, reward| reward + gamma * acc)
}
