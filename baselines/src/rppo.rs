//! Recurrent PPO (Schulman et al. 2017, with recurrent policies as in Stable-Baselines3's
//! `RecurrentPPO`): a GRU policy and a separate GRU value function over the previous
//! observation and action, advantages by GAE, the clipped surrogate objective.
//!
//! Guarantees:
//! - Acting samples the policy's softmax; the draw of step `(episode, step)` is seeded by
//!   `(run seed, episode, step, ModelFreePolicy)`.
//! - The policy is fixed while `episodes_per_update` episodes are collected; then the old
//!   log-probabilities and values are computed once with those parameters, advantages by GAE
//!   (no bootstrap after an episode's last step) normalised over the batch's steps, and
//!   `epochs` passes over the whole batch minimise
//!   `-min(rho A, clip(rho, 1 - eps, 1 + eps) A) + c_v (V - R)^2 - c_e H`, each pass unrolling
//!   both GRUs from the zero state over every episode.
//! - The networks are initialised at the run's first episode from `(run seed, 0, 0,
//!   ModelFreeTraining)`; no other draw is made in learning.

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

use crate::BaselineError;
use crate::batch::{SequenceBatch, Trace};
use crate::encoding::InputEncoder;
use crate::net::{RecurrentNet, builder, clip_grad_norm, new_params, seed_params, sorted_vars};

/// Recurrent PPO's hyper-parameters (sources: docs/baselines.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RppoSettings {
    /// GRU units of the policy and of the value function.
    pub hidden: usize,
    /// AdamW step size.
    pub learning_rate: f64,
    /// Episodes collected per update.
    pub episodes_per_update: usize,
    /// Passes over each collected batch.
    pub epochs: usize,
    /// The surrogate's clip range `eps`.
    pub clip: f64,
    /// GAE's `lambda`.
    pub gae_lambda: f64,
    /// Weight of the value loss `c_v`.
    pub value_coef: f64,
    /// Weight of the entropy bonus `c_e`.
    pub entropy_coef: f64,
    /// Rewards are multiplied by this before learning (returns of order 1).
    pub reward_scale: f64,
    /// Gradients are scaled down to this joint L2 norm.
    pub max_grad_norm: f64,
}

impl Default for RppoSettings {
    fn default() -> Self {
        Self {
            hidden: 64,
            learning_rate: 1e-3,
            episodes_per_update: 8,
            epochs: 4,
            clip: 0.2,
            gae_lambda: 0.95,
            value_coef: 0.5,
            entropy_coef: 0.01,
            reward_scale: 0.01,
            max_grad_norm: 0.5,
        }
    }
}

struct Networks {
    policy: RecurrentNet,
    value: RecurrentNet,
    optimizer: AdamW,
    vars: Vec<candle_core::Var>,
    _params: VarMap,
}

/// The recurrent PPO agent of one run.
pub struct RppoAgent {
    settings: RppoSettings,
    encoder: InputEncoder,
    discount: f64,
    device: Device,
    nets: Option<Networks>,
    collected: Vec<Trace>,
    state: Option<GRUState>,
    next_input: Vec<f32>,
    inputs: Vec<Vec<f32>>,
}

impl std::fmt::Debug for RppoAgent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RppoAgent")
            .field("settings", &self.settings)
            .field("collected", &self.collected.len())
            .finish()
    }
}

/// GAE advantages and returns of one episode's `rewards` and `values` (no bootstrap after
/// its last step).
pub fn gae(rewards: &[f32], values: &[f32], discount: f64, lambda: f64) -> (Vec<f32>, Vec<f32>) {
    let n = rewards.len();
    let mut advantages = vec![0f32; n];
    let mut running = 0f64;
    for t in (0..n).rev() {
        let next = if t + 1 < n {
            f64::from(values[t + 1])
        } else {
            0.0
        };
        let delta = f64::from(rewards[t]) + discount * next - f64::from(values[t]);
        running = delta + discount * lambda * running;
        advantages[t] = running as f32;
    }
    let returns = advantages.iter().zip(values).map(|(a, v)| a + v).collect();
    (advantages, returns)
}

impl RppoAgent {
    /// A recurrent PPO agent for `domain` (its observations, actions and discount).
    pub fn new<D: FactoredPomdp>(domain: &D, settings: RppoSettings) -> Self {
        let encoder = InputEncoder::for_domain(domain);
        Self {
            next_input: encoder.start(),
            settings,
            encoder,
            discount: domain.discount(),
            device: Device::Cpu,
            nets: None,
            collected: Vec::new(),
            state: None,
            inputs: Vec::new(),
        }
    }

    fn build(&self, run_seed: u64) -> Result<Networks, BaselineError> {
        let width = self.encoder.width();
        let hidden = self.settings.hidden;
        let (params, device) = new_params();
        let (policy, value) = {
            let vb = builder(&params, &device);
            (
                RecurrentNet::new(vb.pp("policy"), width, hidden, self.encoder.num_actions())?,
                RecurrentNet::new(vb.pp("value"), width, hidden, 1)?,
            )
        };
        seed_params(
            &params,
            derive_seed(run_seed, 0, 0, Purpose::ModelFreeTraining),
            1.0 / (hidden as f64).sqrt(),
        )?;
        let vars = sorted_vars(&params);
        let optimizer = AdamW::new(
            vars.clone(),
            ParamsAdamW {
                lr: self.settings.learning_rate,
                weight_decay: 0.0,
                ..ParamsAdamW::default()
            },
        )?;
        Ok(Networks {
            policy,
            value,
            optimizer,
            vars,
            _params: params,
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
            None => nets.policy.zero_state(1)?,
        };
        let (logits, state) = nets.policy.step(&x, &state)?;
        let probs: Vec<f32> = candle_nn::ops::softmax(&logits, D::Minus1)?
            .squeeze(0)?
            .to_vec1()?;
        self.state = Some(state);
        self.inputs.push(std::mem::take(&mut self.next_input));
        let mut rng = rng_for(
            ctx.run_seed,
            ctx.episode,
            ctx.step,
            Purpose::ModelFreePolicy,
        );
        let u: f32 = rng.random();
        let mut cumulative = 0.0;
        let last = probs.len() - 1;
        Ok(probs
            .iter()
            .position(|&p| {
                cumulative += p;
                u < cumulative
            })
            .unwrap_or(last))
    }

    /// Collects the finished episode and, with a full batch, runs the update (fallible core of
    /// [`Agent::end_episode`]); returns the losses of the update's passes.
    pub fn try_end_episode(&mut self, record: &EpisodeRecord) -> Result<Vec<f32>, BaselineError> {
        let scale = self.settings.reward_scale;
        self.collected.push(Trace {
            inputs: std::mem::take(&mut self.inputs),
            actions: record.steps.iter().map(|s| s.action).collect(),
            rewards: record
                .steps
                .iter()
                .map(|s| (s.reward * scale) as f32)
                .collect(),
        });
        if self.collected.len() < self.settings.episodes_per_update.max(1) {
            return Ok(Vec::new());
        }
        let collected = std::mem::take(&mut self.collected);
        let refs: Vec<&Trace> = collected.iter().collect();
        let batch = SequenceBatch::new(&refs, self.encoder.width(), &self.device)?;
        self.update(&batch)
    }

    fn update(&mut self, batch: &SequenceBatch) -> Result<Vec<f32>, BaselineError> {
        let s = self.settings.clone();
        let discount = self.discount;
        let nets = self
            .nets
            .as_mut()
            .expect("begin_episode builds the networks before the first step");
        let old_log_probs = batch
            .taken(&candle_nn::ops::log_softmax(
                &nets.policy.forward_seq(&batch.inputs)?,
                D::Minus1,
            )?)?
            .detach();
        let old_values: Vec<Vec<f32>> = nets
            .value
            .forward_seq(&batch.inputs)?
            .squeeze(2)?
            .to_vec2()?;
        let rewards: Vec<Vec<f32>> = batch.rewards.to_vec2()?;
        let (mut advantages, mut returns) = (Vec::new(), Vec::new());
        for (b, &len) in batch.lengths.iter().enumerate() {
            let (adv, ret) = gae(
                &rewards[b][..len],
                &old_values[b][..len],
                discount,
                s.gae_lambda,
            );
            advantages.push(adv);
            returns.push(ret);
        }
        let steps: Vec<f32> = advantages.iter().flatten().copied().collect();
        let mean = steps.iter().map(|&a| f64::from(a)).sum::<f64>() / steps.len().max(1) as f64;
        let var = steps
            .iter()
            .map(|&a| (f64::from(a) - mean).powi(2))
            .sum::<f64>()
            / steps.len().max(1) as f64;
        let std = var.sqrt() + 1e-8;
        let pad = |rows: &[Vec<f32>], normalise: bool| -> Vec<f32> {
            let mut out = vec![0f32; batch.lengths.len() * batch.time];
            for (b, row) in rows.iter().enumerate() {
                for (t, &v) in row.iter().enumerate() {
                    out[b * batch.time + t] = if normalise {
                        ((f64::from(v) - mean) / std) as f32
                    } else {
                        v
                    };
                }
            }
            out
        };
        let shape = (batch.lengths.len(), batch.time);
        let advantages = Tensor::from_vec(pad(&advantages, true), shape, &self.device)?;
        let returns = Tensor::from_vec(pad(&returns, false), shape, &self.device)?;
        let mut losses = Vec::with_capacity(s.epochs);
        for _ in 0..s.epochs {
            let log_probs_all =
                candle_nn::ops::log_softmax(&nets.policy.forward_seq(&batch.inputs)?, D::Minus1)?;
            let log_probs = batch.taken(&log_probs_all)?;
            let ratio = (log_probs - &old_log_probs)?.exp()?;
            let unclipped = (&ratio * &advantages)?;
            let clipped = (ratio.clamp(1.0 - s.clip, 1.0 + s.clip)? * &advantages)?;
            let surrogate = batch.masked_mean(&unclipped.minimum(&clipped)?)?;
            let values = nets.value.forward_seq(&batch.inputs)?.squeeze(2)?;
            let value_loss = batch.masked_mean(&(values - &returns)?.sqr()?)?;
            let entropy = batch.masked_mean(
                &(log_probs_all.exp()? * &log_probs_all)?
                    .sum(D::Minus1)?
                    .neg()?,
            )?;
            let loss = ((surrogate.neg()? + value_loss.affine(s.value_coef, 0.0)?)?
                - entropy.affine(s.entropy_coef, 0.0)?)?;
            let mut grads = loss.backward()?;
            clip_grad_norm(&mut grads, &nets.vars, s.max_grad_norm)?;
            nets.optimizer.step(&grads)?;
            losses.push(loss.to_scalar::<f32>()?);
        }
        Ok(losses)
    }
}

impl Agent for RppoAgent {
    fn name(&self) -> &str {
        "rppo"
    }

    fn begin_episode(&mut self, run_seed: u64, _episode: u64) {
        if self.nets.is_none() {
            self.nets = Some(
                self.build(run_seed)
                    .unwrap_or_else(|e| panic!("rppo: building the networks: {e}")),
            );
        }
        self.state = None;
        self.inputs.clear();
        self.next_input = self.encoder.start();
    }

    fn act(&mut self, ctx: &StepContext, _clock: &dyn Clock) -> (Action, Option<SearchStats>) {
        let action = self
            .try_act(ctx)
            .unwrap_or_else(|e| panic!("rppo: acting: {e}"));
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

    fn end_episode(&mut self, _ctx: &StepContext, record: &EpisodeRecord) {
        self.try_end_episode(record)
            .unwrap_or_else(|e| panic!("rppo: learning: {e}"));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gae_with_lambda_one_gives_discounted_returns() {
        let (adv, ret) = gae(&[1.0, 0.0, 2.0], &[0.5, 0.5, 0.5], 0.5, 1.0);
        assert_eq!(ret, vec![1.5, 1.0, 2.0]);
        assert_eq!(adv, vec![1.0, 0.5, 1.5]);
        let (adv0, _) = gae(&[1.0, 0.0, 2.0], &[0.5, 0.5, 0.5], 0.5, 0.0);
        // lambda 0: one-step TD errors.
        assert_eq!(adv0, vec![1.0 + 0.25 - 0.5, 0.0 + 0.25 - 0.5, 1.5]);
    }
}
