//! What a model-free baseline reads at a step: the previous observation and the previous
//! action, each feature one-hot, plus a flag for the episode's first step (no previous step).
//!
//! Guarantees: the width is fixed by the domain's observation schema and action count; every
//! vector has exactly one 1 per observation feature and one for the action (or only the start
//! flag at an episode's first step); an out-of-range feature value (a domain bug) is clamped to
//! the feature's last value rather than written out of its block.

use robrl_domains::{Action, FactoredPomdp, FeatureVec};

/// Encodes `(previous action, observation)` pairs of one domain.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct InputEncoder {
    cardinalities: Vec<usize>,
    obs_width: usize,
    num_actions: usize,
}

impl InputEncoder {
    /// The encoder of `domain`'s observations and actions.
    pub fn for_domain<D: FactoredPomdp>(domain: &D) -> Self {
        let cardinalities: Vec<usize> = domain
            .obs_schema()
            .iter()
            .map(|f| usize::from(f.cardinality).max(1))
            .collect();
        Self {
            obs_width: cardinalities.iter().sum(),
            cardinalities,
            num_actions: domain.num_actions(),
        }
    }

    /// Values per input vector: the observation's one-hots, the action's, the start flag.
    pub fn width(&self) -> usize {
        self.obs_width + self.num_actions + 1
    }

    /// Actions of the domain.
    pub fn num_actions(&self) -> usize {
        self.num_actions
    }

    /// The input of an episode's first step: only the start flag set.
    pub fn start(&self) -> Vec<f32> {
        let mut x = vec![0.0; self.width()];
        x[self.width() - 1] = 1.0;
        x
    }

    /// The input after `action` was taken and `obs` received.
    pub fn after(&self, action: Action, obs: &FeatureVec) -> Vec<f32> {
        let mut x = vec![0.0; self.width()];
        let mut offset = 0;
        for (i, &card) in self.cardinalities.iter().enumerate() {
            let value = if i < obs.len() {
                usize::from(obs.get(i))
            } else {
                0
            };
            x[offset + value.min(card - 1)] = 1.0;
            offset += card;
        }
        x[self.obs_width + action.min(self.num_actions - 1)] = 1.0;
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use robrl_domains::otd::Otd;

    #[test]
    fn otd_inputs_hold_one_hot_per_feature_and_the_action() {
        let otd = Otd::new(&[0, 1, 2]).unwrap();
        let enc = InputEncoder::for_domain(&otd);
        // room 2 + three basket bits 2 each + stage_seen 4, four actions, the start flag.
        assert_eq!(enc.width(), 2 + 6 + 4 + 4 + 1);
        let start = enc.start();
        assert_eq!(start.iter().sum::<f32>(), 1.0);
        assert_eq!(start[enc.width() - 1], 1.0);
        let x = enc.after(3, &FeatureVec::from_slice(&[1, 0, 0, 0, 1]));
        let hot: Vec<usize> = (0..x.len()).filter(|&i| x[i] == 1.0).collect();
        assert_eq!(hot, vec![1, 2, 4, 6, 9, 12 + 3]);
    }
}
