//! Speedy-Tools-Delivery (docs/spec.md section 3): two humans of unknown speeds both need tools
//! 0, 1, 2 in that order; the table holds two copies of each.
//!
//! State features `[spot, t, room, basket_0..2 (counts), gone_0..2, next_0, next_1, b_speed]`
//! (`gone_i` = both copies of tool `i` handed out, `next_j` = human `j`'s next requested tool
//! = its stage, `b_speed` = 1 iff human 0 is faster). Observation features
//! `[room, basket_0..2, gone_0..2 (seen in the tool room), stage_0 (seen in room 1),
//! stage_1 (seen in room 2)]`.
//!
//! **Human clocks (a documented deviation from docs/spec.md section 3, off by default).** The paper's state (docs/spec.md section 3) has
//! no human timer, so a network cannot know whether a human is ready: it can only learn how
//! often a delivery succeeded under the random policy of its training data. With
//! [`Speedy::with_human_clocks`] the state gains `clock_0, clock_1` (primitive steps since human
//! `j`'s current stage began, capped at [`CLOCK_CAP`], 0 once it is done): the world computes
//! them exactly (`duration - time_left`), and a model derives them from `s` and its own `s'`
//! ([`FactoredPomdp::derive_features`]): a clock restarts when its stage advances (the advance
//! happens in the primitive step of the delivery, the macro's last) and otherwise runs by
//! `t' - t`. Nets read them in tens of steps; they never predict them.

use rand::Rng;

use crate::error::DomainError;
use crate::factored::FactoredPomdp;
use crate::features::{FeatureSpec, FeatureVec};
use crate::pomdp::{Action, Transition};
pub use crate::simulated::CLOCK_CAP;
use crate::simulated::{
    DELIVERY_REWARD, SimulatedDomain, TIME_CARDINALITY, derived_clock, known_robot_transition,
    world_clock,
};
use crate::workspace::{HumanSpec, Layout, MacroAction, MacroOutcome, WorkspaceConfig, WorldState};

/// The speed set `S` (stage durations in primitive steps).
pub const SPEEDS: [u32; 3] = [10, 20, 30];
/// Waiting penalty per macro step of the faster human.
pub const FAST_WAIT_PENALTY: f64 = 30.0;
/// Waiting penalty per macro step of the slower human.
pub const SLOW_WAIT_PENALTY: f64 = 10.0;

const N_TOOLS: usize = 3;
const BASKET: usize = 3;
const GONE: usize = 6;
const NEXT: usize = 9;
const B_SPEED: usize = 11;
const CLOCK: usize = 12;

/// An STD instance: the two humans' speeds.
#[derive(Clone, Debug, PartialEq)]
pub struct Speedy {
    workspace: WorkspaceConfig,
    speeds: [u32; 2],
    schema: Vec<FeatureSpec>,
    obs_schema: Vec<FeatureSpec>,
    clocks: bool,
}

const HUMAN_FEATURES: [usize; 9] = [3, 4, 5, 6, 7, 8, 9, 10, 11];
const NET_INPUTS: [usize; 10] = [2, 3, 4, 5, 6, 7, 8, 9, 10, 11];
const NET_INPUTS_WITH_CLOCKS: [usize; 12] = [2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13];
const KNOWN_OBS: [usize; 4] = [0, 1, 2, 3];

/// The speeds a world may have: two values from [`SPEEDS`], equal ones included (the one
/// check of a world's speeds; the prior's hypotheses are [`FactoredPomdp::prior_hypotheses`]).
pub fn check_speeds(speeds: &[u32]) -> Result<[u32; 2], DomainError> {
    match speeds {
        &[a, b] if SPEEDS.contains(&a) && SPEEDS.contains(&b) => Ok([a, b]),
        _ => Err(DomainError::Speeds(speeds.to_vec(), SPEEDS.to_vec())),
    }
}

/// Every pair of speeds a world may have, in order: human 0's speed, then human 1's.
pub fn world_speed_pairs() -> Vec<[u32; 2]> {
    SPEEDS
        .iter()
        .flat_map(|&a| SPEEDS.iter().map(move |&b| [a, b]))
        .collect()
}

impl Speedy {
    /// STD with human 0 working at `speeds[0]` and human 1 at `speeds[1]` (see
    /// [`check_speeds`]; equal speeds are held-out truths, see the module doc).
    pub fn new(speeds: &[u32]) -> Result<Self, DomainError> {
        let speeds = check_speeds(speeds)?;
        let human = |speed: u32| HumanSpec {
            order: vec![0, 1, 2],
            duration: speed as i16,
        };
        let workspace = WorkspaceConfig {
            layout: Layout::TwoWorkRooms,
            n_tools: N_TOOLS,
            copies: 2,
            humans: vec![human(speeds[0]), human(speeds[1])],
        };
        let schema = vec![
            FeatureSpec::new("spot", 4),
            FeatureSpec::new("t", TIME_CARDINALITY),
            FeatureSpec::new("room", 3),
            FeatureSpec::new("basket", 3),
            FeatureSpec::new("basket", 3),
            FeatureSpec::new("basket", 3),
            FeatureSpec::new("gone", 2),
            FeatureSpec::new("gone", 2),
            FeatureSpec::new("gone", 2),
            FeatureSpec::new("next", 4),
            FeatureSpec::new("next", 4),
            FeatureSpec::new("b_speed", 2),
        ];
        let obs_schema = vec![
            FeatureSpec::new("room", 3),
            FeatureSpec::new("basket", 3),
            FeatureSpec::new("basket", 3),
            FeatureSpec::new("basket", 3),
            FeatureSpec::new("gone_seen", 2),
            FeatureSpec::new("gone_seen", 2),
            FeatureSpec::new("gone_seen", 2),
            FeatureSpec::new("stage0_seen", 4),
            FeatureSpec::new("stage1_seen", 4),
        ];
        Ok(Self {
            workspace,
            speeds: [speeds[0], speeds[1]],
            schema,
            obs_schema,
            clocks: false,
        })
    }

    /// The same instance with the humans' clocks in the state (see the module doc: a
    /// deviation from docs/spec.md section 3, for the experiments that measure what time-blindness costs).
    pub fn with_human_clocks(mut self) -> Self {
        if !self.clocks {
            self.clocks = true;
            self.schema
                .extend([0, 1].map(|_| FeatureSpec::new("clock", CLOCK_CAP + 1)));
        }
        self
    }

    /// Whether the state carries the humans' clocks.
    pub fn has_human_clocks(&self) -> bool {
        self.clocks
    }

    /// The two speeds.
    pub fn speeds(&self) -> [u32; 2] {
        self.speeds
    }

    fn observation(next: &FeatureVec) -> FeatureVec {
        let mut obs = FeatureVec::zeros(9);
        let room = next.get(2);
        obs.set(0, room);
        for i in 0..N_TOOLS {
            obs.set(1 + i, next.get(BASKET + i));
            if room == 0 {
                obs.set(4 + i, next.get(GONE + i));
            }
        }
        match room {
            1 => obs.set(7, next.get(NEXT)),
            2 => obs.set(8, next.get(NEXT + 1)),
            _ => {}
        }
        obs
    }

    /// The world's waiting penalty of `human`: the fast one only if strictly faster than the
    /// other (equal speeds: both slow).
    fn world_penalty(&self, human: usize) -> f64 {
        if self.speeds[human] < self.speeds[1 - human] {
            FAST_WAIT_PENALTY
        } else {
            SLOW_WAIT_PENALTY
        }
    }

    /// The model's waiting penalty of `human`, from the state's `b_speed` alone.
    fn penalty(b_speed: u16, human: usize) -> f64 {
        let human0_faster = b_speed == 1;
        if (human == 0) == human0_faster {
            FAST_WAIT_PENALTY
        } else {
            SLOW_WAIT_PENALTY
        }
    }
}

impl SimulatedDomain for Speedy {
    fn workspace(&self) -> &WorkspaceConfig {
        &self.workspace
    }

    /// STD has no observation noise: `rng` is not drawn from.
    fn conclude<R: Rng + ?Sized>(
        &self,
        _before: &WorldState,
        _action: MacroAction,
        after: &WorldState,
        outcome: &MacroOutcome,
        _rng: &mut R,
    ) -> Transition<WorldState, FeatureVec> {
        let mut reward = -f64::from(outcome.duration);
        for (j, &served) in outcome.served.iter().enumerate() {
            reward += if served {
                DELIVERY_REWARD
            } else {
                -self.world_penalty(j)
            };
        }
        let features = self.features(after);
        Transition {
            state: *after,
            obs: Self::observation(&features),
            reward,
            terminal: self.is_terminal(&features),
        }
    }
}

impl FactoredPomdp for Speedy {
    fn name(&self) -> &'static str {
        "std"
    }

    fn truth(&self) -> Vec<u32> {
        self.speeds.to_vec()
    }

    /// The 6 ordered pairs of different speeds (docs/spec.md section 4), whatever the truth.
    fn prior_hypotheses(&self) -> Vec<Self> {
        world_speed_pairs()
            .into_iter()
            .filter(|[a, b]| a != b)
            .map(|pair| {
                let hypothesis = Self::new(&pair).expect("valid speeds");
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
        let mut f = FeatureVec::zeros(self.schema.len());
        f.set(0, state.spot.index());
        f.set(1, state.t);
        f.set(2, self.workspace.layout.room(state.spot));
        for i in 0..N_TOOLS {
            f.set(BASKET + i, u16::from(state.basket[i]));
            f.set(
                GONE + i,
                u16::from(state.handed[i] >= self.workspace.copies),
            );
        }
        f.set(NEXT, u16::from(state.humans[0].stage));
        f.set(NEXT + 1, u16::from(state.humans[1].stage));
        f.set(B_SPEED, u16::from(self.speeds[0] < self.speeds[1]));
        if self.clocks {
            for (j, (human, spec)) in state.humans.iter().zip(&self.workspace.humans).enumerate() {
                f.set(CLOCK + j, world_clock(spec, human));
            }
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
        &HUMAN_FEATURES
    }

    fn max_duration(&self) -> u16 {
        13
    }

    fn net_input_features(&self) -> &[usize] {
        if self.clocks {
            &NET_INPUTS_WITH_CLOCKS
        } else {
            &NET_INPUTS
        }
    }

    /// Clocks in tens of steps (0..=3.1, the range of the other inputs): as raw numbers up to
    /// 31 they saturated the first layer and the prior training failed (loss 5.3 against 0.1).
    fn net_input_scale(&self, feature: usize) -> f32 {
        if feature >= CLOCK { 0.1 } else { 1.0 }
    }

    fn derive_features(&self, state: &FeatureVec, next: &mut FeatureVec) {
        if !self.clocks {
            return;
        }
        let elapsed = next.get(1).saturating_sub(state.get(1));
        for j in 0..2 {
            let clock = derived_clock(
                state.get(CLOCK + j),
                state.get(NEXT + j),
                next.get(NEXT + j),
                N_TOOLS as u16,
                elapsed,
            );
            next.set(CLOCK + j, clock);
        }
    }

    fn known_transition(&self, state: &FeatureVec, action: Action) -> FeatureVec {
        known_robot_transition(&self.workspace, state, action)
    }

    fn known_obs_features(&self) -> &[usize] {
        &KNOWN_OBS
    }

    fn known_observation(&self, next: &FeatureVec, obs: &mut FeatureVec) {
        let exact = Self::observation(next);
        for &i in &KNOWN_OBS {
            obs.set(i, exact.get(i));
        }
    }

    fn reward(&self, state: &FeatureVec, action: Action, next: &FeatureVec) -> f64 {
        let mut reward = -f64::from(next.get(1).saturating_sub(state.get(1)));
        let b_speed = state.get(B_SPEED);
        for j in 0..2 {
            let served = action == N_TOOLS + j && next.get(NEXT + j) > state.get(NEXT + j);
            reward += if served {
                DELIVERY_REWARD
            } else {
                -Self::penalty(b_speed, j)
            };
        }
        reward
    }

    fn is_terminal(&self, next: &FeatureVec) -> bool {
        (0..N_TOOLS).all(|i| next.get(BASKET + i) == 0 && next.get(GONE + i) == 1)
    }

    /// Serve or fetch ([`useful_actions`]), one of them uniformly; uniform over all actions
    /// when none is useful (a learned model's state may be one the task never reaches).
    fn rollout_policy<R: Rng + ?Sized>(&self, state: &FeatureVec, rng: &mut R) -> Action {
        let (useful, n) = useful_actions(state);
        if n == 0 {
            rng.random_range(0..N_TOOLS + 2)
        } else {
            useful[rng.random_range(0..n)]
        }
    }
}

/// The actions of STD's rollout policy from the state features `state` (reads only the basket
/// counts, the `gone` bits and the humans' next requests, which every model of STD holds):
/// `Deliver(j)` when the basket holds human `j`'s next tool, and `Get-Tool(i)` when the table
/// still has tool `i` and the basket holds fewer copies of it than humans now ask for it.
/// Returns the actions (in index order) and how many there are.
pub fn useful_actions(state: &FeatureVec) -> ([Action; N_TOOLS + 2], usize) {
    let mut useful = [0; N_TOOLS + 2];
    let mut n = 0;
    for tool in 0..N_TOOLS {
        let asking = (0..2)
            .filter(|&j| usize::from(state.get(NEXT + j)) == tool)
            .count();
        let held = usize::from(state.get(BASKET + tool));
        if state.get(GONE + tool) == 0 && held < asking {
            useful[n] = tool;
            n += 1;
        }
    }
    for j in 0..2 {
        let next = usize::from(state.get(NEXT + j));
        if next < N_TOOLS && state.get(BASKET + next) > 0 {
            useful[n] = N_TOOLS + j;
            n += 1;
        }
    }
    (useful, n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pomdp::Pomdp;

    fn useful(speedy: &Speedy, actions: &[Action]) -> Vec<Action> {
        let mut rng = rand_pcg::Pcg64Mcg::new(1);
        let mut state = speedy.sample_initial_state(&mut rng);
        for &a in actions {
            state = speedy.step(&state, a, &mut rng).state;
        }
        let (useful, n) = useful_actions(&speedy.features(&state));
        useful[..n].to_vec()
    }

    #[test]
    fn the_rollout_policy_serves_or_fetches_what_is_asked_for() {
        let speedy = Speedy::new(&[10, 30]).expect("valid");
        let (get0, get1, del0, del1) = (0, 1, 3, 4);
        assert_eq!(useful(&speedy, &[]), [get0], "both ask for tool 0");
        assert_eq!(useful(&speedy, &[get0]), [get0, del0, del1]);
        assert_eq!(
            useful(&speedy, &[get0, get0]),
            [del0, del1],
            "tool 0 is gone"
        );
        // Human 0 served: it asks for tool 1; human 1 still for the copy in the basket.
        assert_eq!(useful(&speedy, &[get0, get0, del0]), [get1, del1]);
        // A state no task reaches (human 0 done, an empty basket, all tools gone): uniform.
        let mut odd = speedy.initial_features();
        odd.set(NEXT, 3);
        for i in 0..N_TOOLS {
            odd.set(GONE + i, 1);
        }
        assert_eq!(useful_actions(&odd).1, 0);
    }
}
