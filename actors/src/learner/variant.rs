//! Which parts of a domain a Bayes-adaptive model knows, and what its networks see and predict.
//!
//! | variant | `T_r` known | `O_r` known | transition net predicts | observation net predicts |
//! |---|---|---|---|---|
//! | `factored` | yes | yes | `s_h` | the learned `o_h` |
//! | `trans` | yes | no | `s_h` | the whole observation |
//! | `obs` | no | yes | spot, macro duration, room, `s_h` | the learned `o_h` |
//! | `baddr` | no | no | spot, macro duration, room, `s_h` | the whole observation |
//!
//! Networks read the state features [`FactoredPomdp::net_input_features`] as raw numbers (never
//! the position or the time; STD's experimental human clocks in tens of steps) plus a one-hot
//! action; the observation net also reads `s'`.

use robrl_domains::{Action, FactoredPomdp, FeatureVec};
use serde::{Deserialize, Serialize};

use super::mlp::MlpShape;

/// A Bayes-adaptive model variant (docs/spec.md section 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Variant {
    /// The paper's method: known `T_r` and `O_r`.
    Factored,
    /// BADDr: nothing known but the reward and `s0`.
    Baddr,
    /// Known `T_r`, fully learned observation.
    Trans,
    /// Known `O_r`, fully learned transition.
    Obs,
}

impl Variant {
    /// All variants, in the order of the ablation.
    pub const ALL: [Variant; 4] = [
        Variant::Factored,
        Variant::Baddr,
        Variant::Trans,
        Variant::Obs,
    ];

    /// Name as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Variant::Factored => "factored",
            Variant::Baddr => "baddr",
            Variant::Trans => "trans",
            Variant::Obs => "obs",
        }
    }

    /// Parses a name.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|v| v.name() == name)
    }

    /// Whether the robot dynamics `T_r` are given.
    pub fn knows_transition(self) -> bool {
        matches!(self, Variant::Factored | Variant::Trans)
    }

    /// Whether the robot observation `O_r` is given.
    pub fn knows_observation(self) -> bool {
        matches!(self, Variant::Factored | Variant::Obs)
    }
}

/// One predicted quantity of the transition net.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum TransitionTarget {
    /// State feature `index` of `s'`.
    Feature(usize),
    /// The macro duration `t' - t`.
    Duration,
}

/// The networks' inputs and outputs for one domain and variant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NetSpec {
    /// The variant.
    pub variant: Variant,
    /// State features fed to the networks.
    pub inputs: Vec<usize>,
    /// The factor each input is multiplied by ([`FactoredPomdp::net_input_scale`]; 1 for
    /// every feature of docs/spec.md).
    pub input_scales: Vec<f32>,
    /// Number of actions (one-hot).
    pub actions: usize,
    /// Index of the time feature (for the duration target).
    pub time_feature: usize,
    /// What the transition net predicts, with each head's number of classes.
    pub transition: Vec<(TransitionTarget, usize)>,
    /// Observation features the observation net predicts, with each head's number of classes.
    pub observation: Vec<(usize, usize)>,
}

impl NetSpec {
    /// The spec of `variant` on `domain`.
    pub fn new<D: FactoredPomdp>(domain: &D, variant: Variant) -> Self {
        let schema = domain.state_schema();
        let card = |i: usize| usize::from(schema[i].cardinality);
        let mut transition = Vec::new();
        if !variant.knows_transition() {
            transition.push((
                TransitionTarget::Feature(domain.spot_feature()),
                card(domain.spot_feature()),
            ));
            transition.push((
                TransitionTarget::Duration,
                usize::from(domain.max_duration()) + 1,
            ));
            transition.push((
                TransitionTarget::Feature(domain.room_feature()),
                card(domain.room_feature()),
            ));
        }
        for &i in domain.human_features() {
            transition.push((TransitionTarget::Feature(i), card(i)));
        }
        let obs_schema = domain.obs_schema();
        let known = domain.known_obs_features();
        let observation = (0..obs_schema.len())
            .filter(|i| !(variant.knows_observation() && known.contains(i)))
            .map(|i| (i, usize::from(obs_schema[i].cardinality)))
            .collect();
        Self {
            variant,
            inputs: domain.net_input_features().to_vec(),
            input_scales: domain
                .net_input_features()
                .iter()
                .map(|&i| domain.net_input_scale(i))
                .collect(),
            time_feature: domain.time_feature(),
            actions: domain.num_actions(),
            transition,
            observation,
        }
    }

    /// Writes the transition net input for `(s, a)` into `input`.
    pub fn encode_transition_input(
        &self,
        state: &FeatureVec,
        action: Action,
        input: &mut Vec<f32>,
    ) {
        input.clear();
        self.extend_raw(state, input);
        input.extend((0..self.actions).map(|k| if k == action { 1.0 } else { 0.0 }));
    }

    /// Writes the observation net input for `(s, a, s')` into `input`.
    pub fn encode_observation_input(
        &self,
        state: &FeatureVec,
        action: Action,
        next: &FeatureVec,
        input: &mut Vec<f32>,
    ) {
        self.encode_transition_input(state, action, input);
        self.extend_raw(next, input);
    }

    /// Appends the input features of `features`, as numbers times their scales.
    fn extend_raw(&self, features: &FeatureVec, input: &mut Vec<f32>) {
        let scaled = self.inputs.iter().zip(&self.input_scales);
        input.extend(scaled.map(|(&i, &scale)| f32::from(features.get(i)) * scale));
    }

    /// The transition net's targets for `(s, s')`.
    pub fn encode_transition_targets(
        &self,
        state: &FeatureVec,
        next: &FeatureVec,
        out: &mut Vec<u8>,
    ) {
        out.clear();
        let t = self.time_feature;
        out.extend(self.transition.iter().map(|&(target, _)| match target {
            TransitionTarget::Feature(i) => next.get(i) as u8,
            TransitionTarget::Duration => next.get(t).saturating_sub(state.get(t)) as u8,
        }));
    }

    /// The observation net's targets for `o`.
    pub fn encode_observation_targets(&self, obs: &FeatureVec, out: &mut Vec<u8>) {
        out.clear();
        out.extend(self.observation.iter().map(|&(i, _)| obs.get(i) as u8));
    }

    /// Input width of the transition net: state features and the one-hot action.
    pub fn transition_input(&self) -> usize {
        self.inputs.len() + self.actions
    }

    /// Input width of the observation net: `s`, the one-hot action and `s'`.
    pub fn observation_input(&self) -> usize {
        2 * self.inputs.len() + self.actions
    }

    /// Shape of the transition net.
    pub fn transition_shape(&self, hidden: usize, dropout: f32) -> MlpShape {
        MlpShape {
            input: self.transition_input(),
            hidden,
            heads: self.transition.iter().map(|&(_, n)| n).collect(),
            dropout,
        }
    }

    /// Shape of the observation net.
    pub fn observation_shape(&self, hidden: usize, dropout: f32) -> MlpShape {
        MlpShape {
            input: self.observation_input(),
            hidden,
            heads: self.observation.iter().map(|&(_, n)| n).collect(),
            dropout,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use robrl_domains::{Otd, Speedy};

    #[test]
    fn factored_otd_learns_only_the_human_part() {
        let otd = Otd::with_order([0, 1, 2]);
        let spec = NetSpec::new(&otd, Variant::Factored);
        assert_eq!(spec.inputs, vec![2, 3, 4, 5, 6]);
        assert_eq!(spec.transition.len(), 4, "three basket bits and the stage");
        assert_eq!(spec.observation, vec![(4, 4)], "only the stage seen");
        let baddr = NetSpec::new(&otd, Variant::Baddr);
        assert_eq!(baddr.transition.len(), 7);
        assert_eq!(baddr.transition[1], (TransitionTarget::Duration, 14));
        assert_eq!(baddr.observation.len(), 5);
    }

    #[test]
    fn imperfect_observation_moves_the_basket_to_the_learned_part() {
        let otd = Otd::with_order([0, 1, 2])
            .with_p_correct(0.5)
            .expect("valid");
        let spec = NetSpec::new(&otd, Variant::Factored);
        assert_eq!(spec.observation.len(), 4, "basket bits and stage");
    }

    #[test]
    fn std_shapes() {
        let speedy = Speedy::new(&[10, 20]).expect("valid");
        let spec = NetSpec::new(&speedy, Variant::Factored);
        assert_eq!(spec.transition_input(), 10 + 5);
        assert_eq!(spec.observation_input(), 25);
        assert_eq!(spec.observation.len(), 5, "gone bits and two stages");
    }

    #[test]
    fn std_human_clocks_are_read_never_predicted() {
        let speedy = Speedy::new(&[10, 20]).expect("valid").with_human_clocks();
        let spec = NetSpec::new(&speedy, Variant::Factored);
        assert_eq!(spec.inputs, vec![2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13]);
        assert!(
            spec.transition
                .iter()
                .all(|&(t, _)| !matches!(t, TransitionTarget::Feature(12 | 13))),
            "clocks are derived, not predicted"
        );
        assert_eq!(spec.transition.len(), 9, "as without clocks");
        assert_eq!(
            &spec.input_scales[..10],
            &[1.0; 10],
            "the paper's inputs stay raw"
        );
        assert_eq!(
            &spec.input_scales[10..],
            &[0.1, 0.1],
            "clocks in tens of steps"
        );
        let mut input = Vec::new();
        let mut s = FeatureVec::zeros(14);
        s.set(12, 25);
        spec.encode_transition_input(&s, 0, &mut input);
        assert!((input[10] - 2.5).abs() < 1e-6, "{input:?}");
    }
}
