//! DRQN (Hausknecht & Stone 2015): a GRU Q-network over the previous observation and action,
//! trained from whole episodes drawn from a replay memory, with a target network and
//! epsilon-greedy exploration.
//!
//! Guarantees:
//! - Acting is greedy on the online network's Q-values (the lowest action on ties) except with
//!   probability epsilon, which falls linearly from `epsilon_start` to `epsilon_end` over the
//!   first `epsilon_episodes` episodes; the draw of step `(episode, step)` is seeded by
//!   `(run seed, episode, step, ModelFreePolicy)`.
//! - Learning happens only at an episode's end: the episode joins the replay memory (the
//!   oldest leaves past `replay_episodes`), then, once `warmup_episodes` are stored,
//!   `updates_per_episode` updates each draw `batch_episodes` whole episodes (with
//!   replacement, seeded by `(run seed, episode, 1 + update, ModelFreeTraining)`) and unroll
//!   the GRU from the zero state over each. The target is double-DQN's
//!   `r + gamma * Q_target(h', argmax_a Q(h', a))`, with no bootstrap after an episode's last
//!   step; the loss is the mean squared error over the episodes' steps.
//! - The network is initialised at the run's first episode from `(run seed, 0, 0,
//!   ModelFreeTraining)`; the target network copies it then and every `target_every` updates.

use candle_core::{D, Device, Tensor};
use candle_nn::rnn::GRUState;
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarMap};
use rand::Rng;
use robrl_actors::agent::{Agent, EpisodeRecord, StepContext};
use robrl_actors::clock::Clock;
use robrl_actors::filter::FilterStats;
use robrl_actors::planner::SearchStats;
use robrl_actors::seed::{Purpose, derive_seed, rng_for};
use robrl_domains::{Action, FactoredPomdp, FeatureVec};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

use crate::BaselineError;
use crate::batch::{SequenceBatch, Trace};
use crate::encoding::InputEncoder;
use crate::net::{
    RecurrentNet, argmax, builder, clip_grad_norm, copy_params, new_params, seed_params,
    sorted_vars,
};

/// DRQN's hyper-parameters (sources: docs/baselines.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DrqnSettings {
    /// GRU units.
    pub hidden: usize,
    /// AdamW step size.
    pub learning_rate: f64,
    /// Episodes per update.
    pub batch_episodes: usize,
    /// Episodes the replay memory holds.
    pub replay_episodes: usize,
    /// Episodes stored before the first update.
    pub warmup_episodes: usize,
    /// Updates after each episode.
    pub updates_per_episode: usize,
    /// Updates between target-network copies.
    pub target_every: u64,
    /// Exploration at the first episode.
    pub epsilon_start: f64,
    /// Exploration from `epsilon_episodes` on.
    pub epsilon_end: f64,
    /// Episodes over which epsilon falls linearly.
    pub epsilon_episodes: u64,
    /// Rewards are multiplied by this before learning (returns of order 1).
    pub reward_scale: f64,
    /// Gradients are scaled down to this joint L2 norm.
    pub max_grad_norm: f64,
}

impl Default for DrqnSettings {
    fn default() -> Self {
        Self {
            hidden: 64,
            learning_rate: 1e-3,
            batch_episodes: 16,
            replay_episodes: 1000,
            warmup_episodes: 16,
            updates_per_episode: 1,
            target_every: 50,
            epsilon_start: 1.0,
            epsilon_end: 0.05,
            epsilon_episodes: 500,
            reward_scale: 0.01,
            max_grad_norm: 10.0,
        }
    }
}

impl DrqnSettings {
    /// Epsilon at `episode`.
    pub fn epsilon(&self, episode: u64) -> f64 {
        if episode >= self.epsilon_episodes {
            return self.epsilon_end;
        }
        let done = episode as f64 / self.epsilon_episodes as f64;
        self.epsilon_start + (self.epsilon_end - self.epsilon_start) * done
    }
}

struct Networks {
    online_params: VarMap,
    online: RecurrentNet,
    target_params: VarMap,
    target: RecurrentNet,
    optimizer: AdamW,
    vars: Vec<candle_core::Var>,
    updates: u64,
}

/// The DRQN agent of one run.
pub struct DrqnAgent {
    settings: DrqnSettings,
    encoder: InputEncoder,
    discount: f64,
    device: Device,
    nets: Option<Networks>,
    replay: VecDeque<Trace>,
    state: Option<GRUState>,
    next_input: Vec<f32>,
    inputs: Vec<Vec<f32>>,
}

impl std::fmt::Debug for DrqnAgent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DrqnAgent")
            .field("settings", &self.settings)
            .field("replay", &self.replay.len())
            .finish()
    }
}

impl DrqnAgent {
    /// A DRQN agent for `domain` (its observations, actions and discount).
    pub fn new<D: FactoredPomdp>(domain: &D, settings: DrqnSettings) -> Self {
        let encoder = InputEncoder::for_domain(domain);
        Self {
            next_input: encoder.start(),
            settings,
            encoder,
            discount: domain.discount(),
            device: Device::Cpu,
            nets: None,
            replay: VecDeque::new(),
            state: None,
            inputs: Vec::new(),
        }
    }

    fn build(&self, run_seed: u64) -> Result<Networks, BaselineError> {
        let width = self.encoder.width();
        let actions = self.encoder.num_actions();
        let hidden = self.settings.hidden;
        let (online_params, device) = new_params();
        let online = RecurrentNet::new(builder(&online_params, &device), width, hidden, actions)?;
        let bound = 1.0 / (hidden as f64).sqrt();
        seed_params(
            &online_params,
            derive_seed(run_seed, 0, 0, Purpose::ModelFreeTraining),
            bound,
        )?;
        let (target_params, _) = new_params();
        let target = RecurrentNet::new(builder(&target_params, &device), width, hidden, actions)?;
        copy_params(&online_params, &target_params)?;
        let vars = sorted_vars(&online_params);
        let optimizer = AdamW::new(
            vars.clone(),
            ParamsAdamW {
                lr: self.settings.learning_rate,
                weight_decay: 0.0,
                ..ParamsAdamW::default()
            },
        )?;
        Ok(Networks {
            online_params,
            online,
            target_params,
            target,
            optimizer,
            vars,
            updates: 0,
        })
    }

    fn nets(&self) -> &Networks {
        self.nets
            .as_ref()
            .expect("begin_episode builds the networks before the first step")
    }

    /// The action of the step `ctx` (fallible core of [`Agent::act`]).
    pub fn try_act(&mut self, ctx: &StepContext) -> Result<Action, BaselineError> {
        let previous = self.state.take();
        let nets = self.nets();
        let x = Tensor::from_slice(&self.next_input, (1, self.encoder.width()), &self.device)?;
        let state = match previous {
            Some(state) => state,
            None => nets.online.zero_state(1)?,
        };
        let (q, state) = nets.online.step(&x, &state)?;
        let q: Vec<f32> = q.squeeze(0)?.to_vec1()?;
        self.state = Some(state);
        self.inputs.push(std::mem::take(&mut self.next_input));
        let mut rng = rng_for(
            ctx.run_seed,
            ctx.episode,
            ctx.step,
            Purpose::ModelFreePolicy,
        );
        let explore = rng.random::<f64>() < self.settings.epsilon(ctx.episode);
        Ok(if explore {
            rng.random_range(0..self.encoder.num_actions())
        } else {
            argmax(&q)
        })
    }

    /// Stores the finished episode and runs this episode's updates (fallible core of
    /// [`Agent::end_episode`]); returns the losses of the updates.
    pub fn try_end_episode(
        &mut self,
        ctx: &StepContext,
        record: &EpisodeRecord,
    ) -> Result<Vec<f32>, BaselineError> {
        let scale = self.settings.reward_scale;
        let trace = Trace {
            inputs: std::mem::take(&mut self.inputs),
            actions: record.steps.iter().map(|s| s.action).collect(),
            rewards: record
                .steps
                .iter()
                .map(|s| (s.reward * scale) as f32)
                .collect(),
        };
        debug_assert_eq!(trace.inputs.len(), trace.actions.len());
        self.replay.push_back(trace);
        while self.replay.len() > self.settings.replay_episodes {
            self.replay.pop_front();
        }
        if self.replay.len() < self.settings.warmup_episodes.max(1) {
            return Ok(Vec::new());
        }
        (0..self.settings.updates_per_episode)
            .map(|u| {
                let mut rng = rng_for(
                    ctx.run_seed,
                    ctx.episode,
                    1 + u as u64,
                    Purpose::ModelFreeTraining,
                );
                let picks: Vec<&Trace> = (0..self.settings.batch_episodes.max(1))
                    .map(|_| &self.replay[rng.random_range(0..self.replay.len())])
                    .collect();
                let batch = SequenceBatch::new(&picks, self.encoder.width(), &self.device)?;
                self.update(&batch)
            })
            .collect()
    }

    fn update(&mut self, batch: &SequenceBatch) -> Result<f32, BaselineError> {
        let discount = self.discount;
        let max_norm = self.settings.max_grad_norm;
        let target_every = self.settings.target_every.max(1);
        let nets = self
            .nets
            .as_mut()
            .expect("begin_episode builds the networks before the first step");
        let q = nets.online.forward_seq(&batch.inputs)?;
        let q_taken = batch.taken(&q)?;
        let next_online = batch.next_step(&q.detach())?;
        let next_target = batch.next_step(&nets.target.forward_seq(&batch.inputs)?.detach())?;
        let best_next = next_online.argmax_keepdim(D::Minus1)?;
        let next_value = next_target.gather(&best_next, 2)?.squeeze(2)?;
        let target = (&batch.rewards + (next_value * &batch.has_next)?.affine(discount, 0.0)?)?;
        let loss = batch.masked_mean(&(q_taken - target.detach())?.sqr()?)?;
        let mut grads = loss.backward()?;
        clip_grad_norm(&mut grads, &nets.vars, max_norm)?;
        nets.optimizer.step(&grads)?;
        nets.updates += 1;
        if nets.updates % target_every == 0 {
            copy_params(&nets.online_params, &nets.target_params)?;
        }
        Ok(loss.to_scalar::<f32>()?)
    }
}

impl Agent for DrqnAgent {
    fn name(&self) -> &str {
        "drqn"
    }

    fn begin_episode(&mut self, run_seed: u64, _episode: u64) {
        if self.nets.is_none() {
            self.nets = Some(
                self.build(run_seed)
                    .unwrap_or_else(|e| panic!("drqn: building the networks: {e}")),
            );
        }
        self.state = None;
        self.inputs.clear();
        self.next_input = self.encoder.start();
    }

    fn act(&mut self, ctx: &StepContext, _clock: &dyn Clock) -> (Action, Option<SearchStats>) {
        let action = self
            .try_act(ctx)
            .unwrap_or_else(|e| panic!("drqn: acting: {e}"));
        (action, None)
    }

    fn observe(
        &mut self,
        _ctx: &StepContext,
        action: Action,
        obs: &FeatureVec,
        _reward: f64,
    ) -> Option<FilterStats> {
        self.next_input = self.encoder.after(action, obs);
        None
    }

    fn end_episode(&mut self, ctx: &StepContext, record: &EpisodeRecord) {
        self.try_end_episode(ctx, record)
            .unwrap_or_else(|e| panic!("drqn: learning: {e}"));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn epsilon_falls_linearly_then_stays() {
        let s = DrqnSettings {
            epsilon_start: 1.0,
            epsilon_end: 0.1,
            epsilon_episodes: 10,
            ..DrqnSettings::default()
        };
        assert_eq!(s.epsilon(0), 1.0);
        assert!((s.epsilon(5) - 0.55).abs() < 1e-12);
        assert_eq!(s.epsilon(10), 0.1);
        assert_eq!(s.epsilon(1000), 0.1);
    }
}
