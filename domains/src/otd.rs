//! Ordered-Tools-Delivery (docs/spec.md section 2): one human needs `T` tools in an unknown order.
//!
//! State features `[spot, t, room, basket_0 .. basket_{T-1}, stage]`; observation features
//! `[room, basket_0 .. basket_{T-1}, stage seen]`, the stage seen only in the work room. With
//! `p_correct < 1` the basket bits of an observation all read 0 with probability
//! `1 - p_correct`, and the basket observation leaves the known `O_r`.
//!
//! The human's stage duration is docs/spec.md's 15 unless a world sets another
//! ([`Otd::with_stage_duration`], a held-out truth); the prior's hypotheses always keep 15, so a
//! prior never depends on the world's duration.
//!
//! **The human's clock (a documented deviation from docs/spec.md section 2, off by default).**
//! The paper's state has no timer, so a network can learn only a hazard per macro-step, never
//! a duration: a human slower than every hypothesis is beyond what it can represent. With
//! [`Otd::with_human_clocks`] the state gains `clock` after the stage (primitive steps since the
//! stage began, capped at [`CLOCK_CAP`], 0 once done), exactly as STD's clocks: the world
//! computes it (`duration - time_left`), a model derives it from `s` and its own `s'`
//! ([`FactoredPomdp::derive_features`]), the networks read it in tens of steps and never
//! predict it.

use rand::Rng;

use crate::error::DomainError;
use crate::factored::FactoredPomdp;
use crate::features::{FeatureSpec, FeatureVec};
use crate::pomdp::{Action, Transition};
pub use crate::simulated::CLOCK_CAP;
use crate::simulated::{SimulatedDomain, derived_clock, known_robot_transition, world_clock};
use crate::workspace::{
    HumanSpec, Layout, MAX_TOOLS, MacroAction, MacroOutcome, OTD_STAGE_DURATION, WorkspaceConfig,
    WorldState,
};

pub use crate::simulated::{DELIVERY_REWARD, GAMMA, HORIZON, TIME_CARDINALITY};

/// The longest stage duration a world may set, in primitive steps (beyond it no episode of
/// [`HORIZON`] macro-actions reaches the last stage).
pub const MAX_STAGE_DURATION: u32 = 100;

/// An OTD instance: the number of tools, the true order, and the observation accuracy.
#[derive(Clone, Debug, PartialEq)]
pub struct Otd {
    workspace: WorkspaceConfig,
    p_correct: f64,
    schema: Vec<FeatureSpec>,
    obs_schema: Vec<FeatureSpec>,
    human_features: Vec<usize>,
    net_inputs: Vec<usize>,
    known_obs: Vec<usize>,
    clocks: bool,
}

impl Otd {
    /// OTD with `order` as the human's tool order, a perfect basket observation.
    pub fn new(order: &[u32]) -> Result<Self, DomainError> {
        let n = order.len();
        if n == 0 || n > MAX_TOOLS {
            return Err(DomainError::ToolCount(n));
        }
        let mut seen = vec![false; n];
        for &tool in order {
            match seen.get_mut(tool as usize) {
                Some(slot) if !*slot => *slot = true,
                _ => return Err(DomainError::NotAPermutation(order.to_vec(), n)),
            }
        }
        let workspace = WorkspaceConfig {
            layout: Layout::OneWorkRoom,
            n_tools: n,
            copies: 1,
            humans: vec![HumanSpec {
                order: order.iter().map(|&t| t as u8).collect(),
                duration: OTD_STAGE_DURATION,
            }],
        };
        let mut schema = vec![
            FeatureSpec::new("spot", 3),
            FeatureSpec::new("t", TIME_CARDINALITY),
            FeatureSpec::new("room", 2),
        ];
        let mut obs_schema = vec![FeatureSpec::new("room", 2)];
        for _ in 0..n {
            schema.push(FeatureSpec::new("basket", 2));
            obs_schema.push(FeatureSpec::new("basket", 2));
        }
        schema.push(FeatureSpec::new("stage", n as u16 + 1));
        obs_schema.push(FeatureSpec::new("stage_seen", n as u16 + 1));
        let mut otd = Self {
            workspace,
            p_correct: 1.0,
            schema,
            obs_schema,
            human_features: (3..=3 + n).collect(),
            net_inputs: (2..=3 + n).collect(),
            known_obs: Vec::new(),
            clocks: false,
        };
        otd.known_obs = otd.known_obs_for(1.0);
        Ok(otd)
    }

    /// The default OTD with three tools in the given order.
    pub fn with_order(order: [u32; 3]) -> Self {
        Self::new(&order).expect("a permutation of 0..3")
    }

    /// Sets the probability that the basket is observed correctly.
    pub fn with_p_correct(mut self, p_correct: f64) -> Result<Self, DomainError> {
        if !(0.0..=1.0).contains(&p_correct) {
            return Err(DomainError::Probability(p_correct));
        }
        self.p_correct = p_correct;
        self.known_obs = self.known_obs_for(p_correct);
        Ok(self)
    }

    /// Sets the human's stage duration in primitive steps (docs/spec.md: 15), in
    /// `1..=MAX_STAGE_DURATION`. The prior's hypotheses ([`FactoredPomdp::prior_hypotheses`])
    /// keep docs/spec.md's duration whatever this is.
    pub fn with_stage_duration(mut self, duration: u32) -> Result<Self, DomainError> {
        if !(1..=MAX_STAGE_DURATION).contains(&duration) {
            return Err(DomainError::StageDuration(duration));
        }
        self.workspace.humans[0].duration = duration as i16;
        Ok(self)
    }

    /// The same instance with the human's clock in the state (see the module doc: a deviation
    /// from docs/spec.md section 2, for the experiments on humans no prior member describes).
    pub fn with_human_clocks(mut self) -> Self {
        if !self.clocks {
            self.clocks = true;
            self.schema.push(FeatureSpec::new("clock", CLOCK_CAP + 1));
            self.net_inputs.push(self.clock_index());
        }
        self
    }

    /// Whether the state carries the human's clock.
    pub fn has_human_clocks(&self) -> bool {
        self.clocks
    }

    /// Index of the clock feature (present only with [`Otd::with_human_clocks`]).
    fn clock_index(&self) -> usize {
        4 + self.n_tools()
    }

    /// The human's stage duration in primitive steps.
    pub fn stage_duration(&self) -> u32 {
        self.workspace.humans[0].duration as u32
    }

    fn known_obs_for(&self, p_correct: f64) -> Vec<usize> {
        if p_correct < 1.0 {
            vec![0]
        } else {
            (0..=self.n_tools()).collect()
        }
    }

    /// Number of tools `T`.
    pub fn n_tools(&self) -> usize {
        self.workspace.n_tools
    }

    /// Probability that the basket observation is correct.
    pub fn p_correct(&self) -> f64 {
        self.p_correct
    }

    /// The true tool order.
    pub fn order(&self) -> &[u8] {
        &self.workspace.humans[0].order
    }

    fn stage_index(&self) -> usize {
        3 + self.n_tools()
    }

    /// The observation of `next` with the basket read correctly.
    fn exact_observation(&self, next: &FeatureVec) -> FeatureVec {
        let n = self.n_tools();
        let mut obs = FeatureVec::zeros(n + 2);
        obs.set(0, next.get(2));
        for i in 0..n {
            obs.set(1 + i, next.get(3 + i));
        }
        if next.get(2) == 1 {
            obs.set(n + 1, next.get(self.stage_index()));
        }
        obs
    }
}

/// All permutations of `0..n` in lexicographic order.
pub fn permutations(n: usize) -> Vec<Vec<u32>> {
    fn extend(prefix: &mut Vec<u32>, used: &mut [bool], out: &mut Vec<Vec<u32>>) {
        if prefix.len() == used.len() {
            out.push(prefix.clone());
            return;
        }
        for i in 0..used.len() {
            if !used[i] {
                used[i] = true;
                prefix.push(i as u32);
                extend(prefix, used, out);
                prefix.pop();
                used[i] = false;
            }
        }
    }
    let mut out = Vec::new();
    extend(&mut Vec::with_capacity(n), &mut vec![false; n], &mut out);
    out
}

impl SimulatedDomain for Otd {
    fn workspace(&self) -> &WorkspaceConfig {
        &self.workspace
    }

    fn conclude<R: Rng + ?Sized>(
        &self,
        before: &WorldState,
        action: MacroAction,
        after: &WorldState,
        outcome: &MacroOutcome,
        rng: &mut R,
    ) -> Transition<WorldState, FeatureVec> {
        let stage_advanced = after.humans[0].stage > before.humans[0].stage;
        let mut reward = -f64::from(outcome.duration);
        if matches!(action, MacroAction::Deliver(_)) && stage_advanced {
            reward += DELIVERY_REWARD;
        }
        let next_features = self.features(after);
        let mut obs = self.exact_observation(&next_features);
        if self.p_correct < 1.0 && !rng.random_bool(self.p_correct) {
            for i in 0..self.n_tools() {
                obs.set(1 + i, 0);
            }
        }
        Transition {
            state: *after,
            obs,
            reward,
            terminal: usize::from(after.humans[0].stage) >= self.n_tools(),
        }
    }
}

impl FactoredPomdp for Otd {
    fn name(&self) -> &'static str {
        "otd"
    }

    fn truth(&self) -> Vec<u32> {
        self.order().iter().map(|&t| u32::from(t)).collect()
    }

    fn prior_hypotheses(&self) -> Vec<Self> {
        permutations(self.n_tools())
            .iter()
            .map(|order| {
                let hypothesis = Self::new(order)
                    .and_then(|hypothesis| hypothesis.with_p_correct(self.p_correct))
                    .expect("a permutation and this instance's valid p_correct");
                if self.clocks {
                    hypothesis.with_human_clocks()
                } else {
                    hypothesis
                }
            })
            .collect()
    }

    fn state_schema(&self) -> &[FeatureSpec] {
        &self.schema
    }

    fn obs_schema(&self) -> &[FeatureSpec] {
        &self.obs_schema
    }

    fn features(&self, state: &WorldState) -> FeatureVec {
        let n = self.n_tools();
        let mut f = FeatureVec::zeros(self.schema.len());
        f.set(0, state.spot.index());
        f.set(1, state.t);
        f.set(2, self.workspace.layout.room(state.spot));
        for i in 0..n {
            f.set(3 + i, u16::from(state.basket[i]));
        }
        f.set(3 + n, u16::from(state.humans[0].stage));
        if self.clocks {
            f.set(
                self.clock_index(),
                world_clock(&self.workspace.humans[0], &state.humans[0]),
            );
        }
        f
    }

    fn initial_features(&self) -> FeatureVec {
        self.features(&self.workspace.initial_state())
    }

    fn spot_feature(&self) -> usize {
        0
    }

    fn time_feature(&self) -> usize {
        1
    }

    fn room_feature(&self) -> usize {
        2
    }

    fn human_features(&self) -> &[usize] {
        &self.human_features
    }

    fn max_duration(&self) -> u16 {
        13
    }

    fn net_input_features(&self) -> &[usize] {
        &self.net_inputs
    }

    /// The clock in tens of steps, as STD's (raw numbers up to 31 saturate the first layer).
    fn net_input_scale(&self, feature: usize) -> f32 {
        if self.clocks && feature == self.clock_index() {
            0.1
        } else {
            1.0
        }
    }

    fn derive_features(&self, state: &FeatureVec, next: &mut FeatureVec) {
        if !self.clocks {
            return;
        }
        let (clock, stage) = (self.clock_index(), self.stage_index());
        let derived = derived_clock(
            state.get(clock),
            state.get(stage),
            next.get(stage),
            self.n_tools() as u16,
            next.get(1).saturating_sub(state.get(1)),
        );
        next.set(clock, derived);
    }

    fn known_transition(&self, state: &FeatureVec, action: Action) -> FeatureVec {
        known_robot_transition(&self.workspace, state, action)
    }

    fn known_obs_features(&self) -> &[usize] {
        &self.known_obs
    }

    fn known_observation(&self, next: &FeatureVec, obs: &mut FeatureVec) {
        let exact = self.exact_observation(next);
        for &i in &self.known_obs {
            obs.set(i, exact.get(i));
        }
    }

    fn reward(&self, state: &FeatureVec, action: Action, next: &FeatureVec) -> f64 {
        let stage = self.stage_index();
        let mut reward = -f64::from(next.get(1).saturating_sub(state.get(1)));
        if action == self.n_tools() && next.get(stage) > state.get(stage) {
            reward += DELIVERY_REWARD;
        }
        reward
    }

    fn is_terminal(&self, next: &FeatureVec) -> bool {
        usize::from(next.get(self.stage_index())) >= self.n_tools()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pomdp::Pomdp;
    use rand::SeedableRng;
    use rand_pcg::Pcg64Mcg;

    /// Primitive steps until the human leaves stage 0 when the robot delivers its tool at
    /// once and then keeps offering it (Get-Tool of the first tool, then Deliver repeatedly).
    fn first_stage_end(otd: &Otd) -> u16 {
        let mut rng = Pcg64Mcg::seed_from_u64(0);
        let mut state = otd.sample_initial_state(&mut rng);
        let first = usize::from(otd.order()[0]);
        state = otd.step(&state, first, &mut rng).state;
        while state.humans[0].stage == 0 {
            state = otd.step(&state, otd.n_tools(), &mut rng).state;
        }
        state.t
    }

    #[test]
    fn a_stage_duration_sets_the_world_human_only() {
        let spec = Otd::with_order([0, 2, 1]);
        assert_eq!(spec.stage_duration(), 15);
        let slow = spec.clone().with_stage_duration(25).expect("in range");
        assert_eq!(slow.stage_duration(), 25);
        // At 15 the human waits for its tool; a slower one is still working when it arrives.
        assert!(first_stage_end(&spec) < 25);
        assert_eq!(first_stage_end(&slow), 25);
        let slower = slow.clone().with_stage_duration(30).expect("in range");
        assert_eq!(first_stage_end(&slower), 30);
        for hypothesis in slow.prior_hypotheses() {
            assert_eq!(
                hypothesis.stage_duration(),
                15,
                "the prior keeps the spec's"
            );
        }
    }

    #[test]
    fn stage_durations_out_of_range_are_refused() {
        for bad in [0, MAX_STAGE_DURATION + 1] {
            let e = Otd::with_order([0, 1, 2])
                .with_stage_duration(bad)
                .unwrap_err();
            assert_eq!(e, DomainError::StageDuration(bad));
            assert_eq!(
                e.to_string(),
                format!("stage duration must be in 1..={MAX_STAGE_DURATION}, got {bad}")
            );
        }
    }
}
