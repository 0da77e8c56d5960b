//! Whole episodes as the baselines store them ([`Trace`]) and a set of them as padded tensors
//! ([`SequenceBatch`]) for one training pass.
//!
//! Guarantees: a batch of `B` episodes, the longest of `L` steps, holds `[B, L, width]`
//! inputs; past an episode's end the inputs, actions and rewards are zero and the `valid` mask
//! is 0, so a masked loss sees exactly the episodes' steps; `has_next[b][t]` is 1 iff step
//! `t + 1` of episode `b` exists (an episode's last step, terminal or at the horizon, has no
//! successor to bootstrap from).

use candle_core::{Device, Tensor};
use robrl_domains::Action;

use crate::BaselineError;

/// One finished episode: the input seen at each step, the action taken and the (scaled)
/// reward received.
#[derive(Clone, Debug, PartialEq)]
pub struct Trace {
    /// The network input of each step.
    pub inputs: Vec<Vec<f32>>,
    /// The action of each step.
    pub actions: Vec<Action>,
    /// The reward of each step, times the reward scale.
    pub rewards: Vec<f32>,
}

impl Trace {
    /// Steps of the episode.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// No step recorded.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }
}

/// Episodes padded to one length, as tensors.
#[derive(Debug)]
pub struct SequenceBatch {
    /// Inputs `[B, L, width]`.
    pub inputs: Tensor,
    /// Actions `[B, L]` (u32).
    pub actions: Tensor,
    /// Rewards `[B, L]`.
    pub rewards: Tensor,
    /// 1 at the episodes' steps, 0 in the padding `[B, L]`.
    pub valid: Tensor,
    /// 1 where the step has a successor in its episode `[B, L]`.
    pub has_next: Tensor,
    /// Steps of each episode.
    pub lengths: Vec<usize>,
    /// The padded length `L`.
    pub time: usize,
}

impl SequenceBatch {
    /// The batch of `traces` (at least one, none empty), inputs `width` wide.
    pub fn new(traces: &[&Trace], width: usize, device: &Device) -> Result<Self, BaselineError> {
        let batch = traces.len();
        let time = traces.iter().map(|t| t.len()).max().unwrap_or(0).max(1);
        let mut inputs = vec![0f32; batch * time * width];
        let mut actions = vec![0u32; batch * time];
        let mut rewards = vec![0f32; batch * time];
        let mut valid = vec![0f32; batch * time];
        let mut has_next = vec![0f32; batch * time];
        for (b, trace) in traces.iter().enumerate() {
            for t in 0..trace.len() {
                let at = b * time + t;
                inputs[at * width..(at + 1) * width].copy_from_slice(&trace.inputs[t]);
                actions[at] = trace.actions[t] as u32;
                rewards[at] = trace.rewards[t];
                valid[at] = 1.0;
                has_next[at] = if t + 1 < trace.len() { 1.0 } else { 0.0 };
            }
        }
        Ok(Self {
            inputs: Tensor::from_vec(inputs, (batch, time, width), device)?,
            actions: Tensor::from_vec(actions, (batch, time), device)?,
            rewards: Tensor::from_vec(rewards, (batch, time), device)?,
            valid: Tensor::from_vec(valid, (batch, time), device)?,
            has_next: Tensor::from_vec(has_next, (batch, time), device)?,
            lengths: traces.iter().map(|t| t.len()).collect(),
            time,
        })
    }

    /// `values[b, t, actions[b, t]]` of `values` `[B, L, A]`, as `[B, L]`.
    pub fn taken(&self, values: &Tensor) -> Result<Tensor, BaselineError> {
        Ok(values
            .gather(&self.actions.unsqueeze(2)?.contiguous()?, 2)?
            .squeeze(2)?)
    }

    /// `values` `[B, L, ...]` moved one step earlier: index `t` holds `t + 1`'s, the last
    /// index zeros (to be masked by `has_next`).
    pub fn next_step(&self, values: &Tensor) -> Result<Tensor, BaselineError> {
        let mut pad_shape = values.dims().to_vec();
        pad_shape[1] = 1;
        let zeros = Tensor::zeros(pad_shape, values.dtype(), values.device())?;
        if self.time == 1 {
            return Ok(zeros);
        }
        Ok(Tensor::cat(
            &[&values.narrow(1, 1, self.time - 1)?, &zeros],
            1,
        )?)
    }

    /// The mean of `per_step` `[B, L]` over the episodes' steps.
    pub fn masked_mean(&self, per_step: &Tensor) -> Result<Tensor, BaselineError> {
        let steps: usize = self.lengths.iter().sum();
        Ok((per_step * &self.valid)?
            .sum_all()?
            .affine(1.0 / steps.max(1) as f64, 0.0)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trace(len: usize, first_action: usize) -> Trace {
        Trace {
            inputs: (0..len).map(|t| vec![t as f32, 1.0]).collect(),
            actions: (0..len).map(|t| first_action + t).collect(),
            rewards: (0..len).map(|t| t as f32 * 0.5).collect(),
        }
    }

    #[test]
    fn padding_is_masked_and_only_inner_steps_have_a_successor() {
        let (a, b) = (trace(3, 0), trace(1, 2));
        let batch = SequenceBatch::new(&[&a, &b], 2, &Device::Cpu).unwrap();
        assert_eq!(batch.time, 3);
        let valid: Vec<Vec<f32>> = batch.valid.to_vec2().unwrap();
        assert_eq!(valid, vec![vec![1.0, 1.0, 1.0], vec![1.0, 0.0, 0.0]]);
        let next: Vec<Vec<f32>> = batch.has_next.to_vec2().unwrap();
        assert_eq!(next, vec![vec![1.0, 1.0, 0.0], vec![0.0, 0.0, 0.0]]);
        let values = Tensor::arange(0f32, 18.0, &Device::Cpu)
            .unwrap()
            .reshape((2, 3, 3))
            .unwrap();
        let taken: Vec<Vec<f32>> = batch.taken(&values).unwrap().to_vec2().unwrap();
        assert_eq!(taken, vec![vec![0.0, 4.0, 8.0], vec![11.0, 12.0, 15.0]]);
        let shifted: Vec<Vec<f32>> = batch.next_step(&batch.rewards).unwrap().to_vec2().unwrap();
        assert_eq!(shifted, vec![vec![0.5, 1.0, 0.0], vec![0.0, 0.0, 0.0]]);
        let mean = batch.masked_mean(&batch.rewards).unwrap();
        assert_eq!(
            mean.to_scalar::<f32>().unwrap(),
            (0.0 + 0.5 + 1.0 + 0.0) / 4.0
        );
    }
}
