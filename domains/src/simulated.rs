//! Domains simulated on the shared [`workspace`](crate::workspace): what they have in common,
//! and what the world actor of the runtime needs to drive one primitive step at a time and still
//! produce the very transition [`Pomdp::step`] produces in one call.
//!
//! A [`SimulatedDomain`] says only what differs between domains (its workspace, and what a
//! macro-action shows and pays: [`SimulatedDomain::conclude`]); its [`Pomdp`] is the one impl
//! below: the workspace's actions and initial state, the shared [`GAMMA`] and [`HORIZON`], and a
//! step that executes the macro-action on the workspace and concludes it. The constants and the
//! known robot dynamics on the shared feature prefix `[spot, t, room, ...]`
//! ([`known_robot_transition`]) are here too, so no domain borrows them from another.
//!
//! Guarantee (by construction, and tested for OTD and STD): executing a macro-action as its
//! primitive steps and then calling [`SimulatedDomain::conclude`] with the same generator gives
//! exactly the transition of [`Pomdp::step`].

use rand::Rng;

use crate::factored::FactoredPomdp;
use crate::features::FeatureVec;
use crate::pomdp::{Action, Pomdp, Transition};
use crate::workspace::{
    Human, HumanSpec, MacroAction, MacroOutcome, Spot, WorkspaceConfig, WorldState, macro_duration,
};

/// Reward for a delivery that advanced the human's stage.
pub const DELIVERY_REWARD: f64 = 100.0;
/// Discount factor of both domains.
pub const GAMMA: f64 = 0.95;
/// Macro steps per episode at most.
pub const HORIZON: usize = 20;
/// Cardinality given to the time feature (it is never predicted by a network).
pub const TIME_CARDINALITY: u16 = 1024;

/// Largest value of a human clock feature (the optional clocks of both domains, a documented
/// deviation from docs/spec.md sections 2 and 3): past the readiness (`duration - 1`) of every
/// STD speed and of the held-out OTD durations up to 32.
pub const CLOCK_CAP: u16 = 31;

/// A human's clock as the world knows it: primitive steps since its current stage began
/// (`duration - time_left`, so it keeps running while the human waits), capped at
/// [`CLOCK_CAP`]; 0 once the human is done.
pub fn world_clock(spec: &HumanSpec, human: &Human) -> u16 {
    if spec.request(human).is_some() {
        (spec.duration - human.time_left).clamp(0, CLOCK_CAP as i16) as u16
    } else {
        0
    }
}

/// A human's clock as a model derives it from `s` and its own `s'`: it restarts when the stage
/// advanced (the advance happens in the primitive step of the delivery, the macro-action's
/// last) or the human is done, and otherwise runs by the macro-action's `elapsed` steps.
pub fn derived_clock(clock: u16, stage: u16, next_stage: u16, n_stages: u16, elapsed: u16) -> u16 {
    if next_stage != stage || next_stage >= n_stages {
        0
    } else {
        (clock + elapsed).min(CLOCK_CAP)
    }
}

/// A factored domain whose states are [`WorldState`]s of a [`WorkspaceConfig`].
pub trait SimulatedDomain: FactoredPomdp + Pomdp<State = WorldState> {
    /// The physical workspace.
    fn workspace(&self) -> &WorkspaceConfig;

    /// What the macro-action `action` from `before` to `after` (with the summed `outcome` of its
    /// primitive steps) shows and pays: the observation (with its noise drawn from `rng`), the
    /// reward and whether the episode ended.
    fn conclude<R: Rng + ?Sized>(
        &self,
        before: &WorldState,
        action: MacroAction,
        after: &WorldState,
        outcome: &MacroOutcome,
        rng: &mut R,
    ) -> Transition<WorldState, FeatureVec>;
}

/// Every simulated domain plans on its workspace: macro-actions are its actions, and a step is
/// the macro-action executed on the workspace, then concluded.
impl<D: SimulatedDomain> Pomdp for D {
    type State = WorldState;
    type Obs = FeatureVec;

    fn num_actions(&self) -> usize {
        self.workspace().num_actions()
    }

    fn discount(&self) -> f64 {
        GAMMA
    }

    fn horizon(&self) -> usize {
        HORIZON
    }

    fn sample_initial_state<R: Rng + ?Sized>(&self, _rng: &mut R) -> WorldState {
        self.workspace().initial_state()
    }

    fn step<R: Rng + ?Sized>(
        &self,
        state: &WorldState,
        action: Action,
        rng: &mut R,
    ) -> Transition<WorldState, FeatureVec> {
        let workspace = self.workspace();
        let macro_action = workspace
            .macro_action(action)
            .expect("action index in range");
        let mut next = *state;
        let outcome = workspace.execute(&mut next, macro_action);
        self.conclude(state, macro_action, &next, &outcome, rng)
    }

    /// The domain's [`FactoredPomdp::rollout_policy`] on the agent's features of `state`.
    fn rollout_action<R: Rng + ?Sized>(&self, state: &WorldState, rng: &mut R) -> Action {
        self.rollout_policy(&self.features(state), rng)
    }

    /// `Get<i>`, and `Deliver` with one human, `Del<j>` with several.
    fn action_name(&self, action: Action) -> String {
        match self.workspace().macro_action(action) {
            Some(MacroAction::GetTool(i)) => format!("Get{i}"),
            Some(MacroAction::Deliver(_)) if self.workspace().humans.len() == 1 => {
                "Deliver".to_string()
            }
            Some(MacroAction::Deliver(j)) => format!("Del{j}"),
            None => format!("a{action}"),
        }
    }
}

/// `T_r` on features `[spot, t, room, ...]`: drive to the macro-action's goal.
pub(crate) fn known_robot_transition(
    workspace: &WorkspaceConfig,
    state: &FeatureVec,
    action: Action,
) -> FeatureVec {
    let macro_action = workspace.macro_action(action).expect("action in range");
    let spot = Spot::from_index(state.get(0)).expect("a valid spot feature");
    let duration = macro_duration(workspace.layout, spot, state.get(1), macro_action);
    let goal = macro_action.goal();
    let mut next = *state;
    next.set(0, goal.index());
    next.set(1, state.get(1) + duration);
    next.set(2, workspace.layout.room(goal));
    next
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_pcg::Pcg64Mcg;

    use super::*;
    use crate::{Otd, Speedy};

    fn primitive_path_equals_step<D: SimulatedDomain>(domain: &D, actions: &[usize]) {
        let mut state = domain.sample_initial_state(&mut Pcg64Mcg::seed_from_u64(0));
        for (k, &a) in actions.iter().enumerate() {
            let one_call = domain.step(&state, a, &mut Pcg64Mcg::seed_from_u64(k as u64));
            let action = domain.workspace().macro_action(a).expect("in range");
            let mut after = state;
            let mut total = MacroOutcome::NONE;
            for primitive in domain.workspace().primitive_plan(&state, action) {
                total.absorb(domain.workspace().primitive_step(&mut after, primitive));
            }
            let concluded = domain.conclude(
                &state,
                action,
                &after,
                &total,
                &mut Pcg64Mcg::seed_from_u64(k as u64),
            );
            assert_eq!(concluded.state, one_call.state);
            assert_eq!(concluded.obs, one_call.obs);
            assert_eq!(concluded.reward, one_call.reward);
            assert_eq!(concluded.terminal, one_call.terminal);
            state = one_call.state;
        }
    }

    #[test]
    fn otd_primitive_path_equals_step() {
        let noisy = Otd::with_order([0, 2, 1])
            .with_p_correct(0.6)
            .expect("valid");
        primitive_path_equals_step(&noisy, &[0, 2, 1, 3, 3, 3, 3, 0]);
    }

    #[test]
    fn action_names_say_deliver_with_one_human_and_name_the_human_with_two() {
        let otd = Otd::with_order([0, 1, 2]);
        let names: Vec<_> = (0..otd.num_actions()).map(|a| otd.action_name(a)).collect();
        assert_eq!(names, ["Get0", "Get1", "Get2", "Deliver"]);
        let std = Speedy::new(&[10, 20]).expect("valid");
        let names: Vec<_> = (0..std.num_actions()).map(|a| std.action_name(a)).collect();
        assert_eq!(names, ["Get0", "Get1", "Get2", "Del0", "Del1"]);
        assert_eq!(std.action_name(99), "a99");
    }

    #[test]
    fn std_primitive_path_equals_step() {
        let std = Speedy::new(&[10, 20]).expect("valid");
        primitive_path_equals_step(&std, &[0, 0, 3, 4, 1, 1, 3, 4, 2, 4, 3, 3]);
    }
}
