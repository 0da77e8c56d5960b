//! Domains simulated on the shared [`workspace`](crate::workspace): what the world actor of the
//! runtime needs to drive one primitive step at a time and still produce the very transition
//! [`Pomdp::step`] produces in one call.
//!
//! Guarantee (tested for OTD and STD): executing a macro-action as its primitive steps and then
//! calling [`SimulatedDomain::conclude`] with the same generator gives exactly the transition
//! of [`Pomdp::step`].

use rand::Rng;

use crate::factored::FactoredPomdp;
use crate::features::FeatureVec;
use crate::pomdp::{Pomdp, Transition};
use crate::workspace::{MacroAction, MacroOutcome, WorkspaceConfig, WorldState};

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
    fn std_primitive_path_equals_step() {
        let std = Speedy::new(&[10, 20]).expect("valid");
        primitive_path_equals_step(&std, &[0, 0, 3, 4, 1, 1, 3, 4, 2, 4, 3, 3]);
    }
}
