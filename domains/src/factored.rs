//! The factored view of a domain: what the robot knows, and what it must learn.
//!
//! The paper splits the state into the robot's part `s_r` (its position, the time, the room),
//! whose dynamics `T_r` the robot knows, and the humans' part `s_h` (basket, stages, ...), whose
//! dynamics `T_h` are learned. The observation splits the same way into `o_r = O_r(s')`, known,
//! and `o_h`, learned. A [`FactoredPomdp`] exposes exactly this split on top of [`Pomdp`], on the
//! agent's *feature view* of states (no hidden human timers), plus the reward and termination
//! as functions of features, which the Bayes-adaptive model takes as given.

use rand::Rng;

use crate::features::{FeatureSpec, FeatureVec};
use crate::pomdp::{Action, Pomdp};

/// A tool-delivery style POMDP with a known robot part and a learned human part (shared
/// across threads: a chunked belief update reads it from each of its chunks).
pub trait FactoredPomdp: Pomdp<Obs = FeatureVec> + Clone + Sized + Send + Sync {
    /// Domain name used in files and on the command line (`otd`, `std`).
    fn name(&self) -> &'static str;
    /// The hidden truth of this instance as small integers (a tool order, two speeds).
    fn truth(&self) -> Vec<u32>;
    /// One instance per prior hypothesis, in a fixed order; the prior is uniform over them.
    fn prior_hypotheses(&self) -> Vec<Self>;
    /// Draws a hypothesis uniformly.
    fn sample_hypothesis<R: Rng + ?Sized>(&self, rng: &mut R) -> Self {
        let mut all = self.prior_hypotheses();
        let k = rng.random_range(0..all.len());
        all.swap_remove(k)
    }

    /// The agent's state features, in order.
    fn state_schema(&self) -> &[FeatureSpec];
    /// The observation features, in order.
    fn obs_schema(&self) -> &[FeatureSpec];
    /// The agent's view of a simulator state.
    fn features(&self, state: &Self::State) -> FeatureVec;
    /// The (deterministic) initial state features `s0`.
    fn initial_features(&self) -> FeatureVec;

    /// Index of the position feature.
    fn spot_feature(&self) -> usize;
    /// Index of the time feature `t`.
    fn time_feature(&self) -> usize;
    /// Index of the room feature.
    fn room_feature(&self) -> usize;
    /// Indices of the humans' features `s_h`, predicted by a learned transition model.
    fn human_features(&self) -> &[usize];
    /// Largest macro duration, in primitive steps (so `t' - t` is in `0..=max_duration`).
    fn max_duration(&self) -> u16;
    /// State features a network may read (never the position or the time).
    fn net_input_features(&self) -> &[usize];
    /// The factor a network input is multiplied by: 1 (the raw number), except for features
    /// whose range would saturate the first layer (STD's human clocks, 0..=31).
    fn net_input_scale(&self, _feature: usize) -> f32 {
        1.0
    }

    /// The known robot dynamics `T_r`: `s` with its robot part advanced by `action`; the human
    /// part is copied from `s` (a learned model overwrites it).
    fn known_transition(&self, state: &FeatureVec, action: Action) -> FeatureVec;
    /// Indices of the observation features the known `O_r` computes.
    fn known_obs_features(&self) -> &[usize];
    /// Writes the features of `next` that are a known function of `state` and the rest of
    /// `next` (called after the learned parts are sampled). None by default; STD's optional
    /// human clocks are derived here.
    fn derive_features(&self, _state: &FeatureVec, _next: &mut FeatureVec) {}
    /// The known observation function `O_r`: writes the known features of the observation of
    /// `next` into `obs` (other features are left as they are).
    fn known_observation(&self, next: &FeatureVec, obs: &mut FeatureVec);
    /// The reward of `(s, a, s')`; known to every agent.
    fn reward(&self, state: &FeatureVec, action: Action, next: &FeatureVec) -> f64;
    /// Whether `s'` ends the episode.
    fn is_terminal(&self, next: &FeatureVec) -> bool;
    /// The rollout action from the state features `state` ([`Pomdp::rollout_action`] of the
    /// domain and of every model of it, true or learned, so both plan with the same policy).
    /// Uniform by default, with the same single draw as the paper's rollout.
    fn rollout_policy<R: Rng + ?Sized>(&self, _state: &FeatureVec, rng: &mut R) -> Action {
        rng.random_range(0..self.num_actions())
    }
}
