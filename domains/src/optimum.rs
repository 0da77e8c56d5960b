//! The exact optimal discounted return of a deterministic POMDP from a known state: what no
//! planner or learner can beat on that truth, by dynamic programming over the reachable states.
//!
//! With the truth known and every step deterministic, the best policy is a fixed action
//! sequence, and its value is the Bellman recursion over (state, depth):
//! `V(s, d) = max_a [ r(s, a) + gamma * V(s', d + 1) ]`, with no future after a terminal state
//! or at the horizon — the same return convention as the planner's simulations.
//!
//! Guarantees:
//! - Exact for the given model: every reachable `(state, depth)` is evaluated once (memoised),
//!   every action of it is tried; ties go to the lowest action index, so the reported action
//!   sequence is the same on every run.
//! - Observations do not matter (the truth and the state are known), so only the state, reward
//!   and terminal flag of a step must be deterministic: OTD with `p_correct < 1` (noisy basket
//!   bits) has the optimum of its noiseless twin.
//! - Refuses, rather than approximates: a step whose state, reward or terminal flag differ
//!   under two different generators is [`OptimumError::NotDeterministic`], and more than
//!   `max_states` reachable `(state, depth)` pairs is [`OptimumError::TooManyStates`].
//! - Pure: no clock, no global generator; the two generators of the determinism check are
//!   fixed here.

use std::collections::HashMap;
use std::hash::Hash;

use rand::RngCore;

use crate::pomdp::{Action, Pomdp, Transition};

/// The optimum of one truth.
#[derive(Clone, Debug, PartialEq)]
pub struct Optimum {
    /// The optimal discounted return from the initial state.
    pub value: f64,
    /// An optimal action sequence (lowest action index on ties), up to a terminal state or
    /// the horizon.
    pub actions: Vec<Action>,
    /// Reachable `(state, depth)` pairs evaluated.
    pub states: usize,
}

/// Why the optimum could not be computed exactly.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum OptimumError {
    /// A step is random, so no fixed action sequence is optimal in general.
    #[error(
        "the dynamics are not deterministic (action {action} at depth {depth} gave two different \
         transitions under two generators): the exact optimum needs a deterministic truth"
    )]
    NotDeterministic {
        /// The action whose step differed.
        action: Action,
        /// Its depth from the initial state.
        depth: usize,
    },
    /// The reachable state space is larger than allowed.
    #[error("more than {limit} reachable (state, depth) pairs")]
    TooManyStates {
        /// The limit given.
        limit: usize,
    },
}

/// The exact optimal discounted return of `model` from `initial` with `horizon` steps, over
/// at most `max_states` reachable `(state, depth)` pairs.
pub fn optimum<P>(
    model: &P,
    initial: &P::State,
    horizon: usize,
    max_states: usize,
) -> Result<Optimum, OptimumError>
where
    P: Pomdp,
    P::State: Hash + Eq,
{
    optimum_by(model, initial, horizon, max_states, P::State::clone)
}

/// [`optimum`] with states merged by `key`: two states of the same key must have the same
/// future (the same rewards and terminal flags, successors of the same key, for every action),
/// which the caller guarantees (e.g. [`crate::workspace::WorldState::value_key`]). Fewer
/// distinct keys, fewer states to evaluate; the value is the same.
pub fn optimum_by<P, K, F>(
    model: &P,
    initial: &P::State,
    horizon: usize,
    max_states: usize,
    key: F,
) -> Result<Optimum, OptimumError>
where
    P: Pomdp,
    P::State: PartialEq,
    K: Hash + Eq,
    F: Fn(&P::State) -> K,
{
    let mut search = Search {
        key,
        model,
        horizon,
        max_states,
        memo: HashMap::new(),
        entered: 0,
        first: SplitMix(0x9e37_79b9_7f4a_7c15),
        second: SplitMix(0xd1b5_4a32_d192_ed03),
    };
    let value = search.value(initial, 0)?;
    let mut actions = Vec::new();
    let mut state = initial.clone();
    for depth in 0..horizon {
        let Some(&(_, action)) = search.memo.get(&((search.key)(&state), depth)) else {
            break;
        };
        actions.push(action);
        let step = model.step(&state, action, &mut search.first);
        if step.terminal {
            break;
        }
        state = step.state;
    }
    Ok(Optimum {
        value,
        actions,
        states: search.memo.len(),
    })
}

/// The memoised recursion and its determinism check.
struct Search<'a, P: Pomdp, K, F> {
    key: F,
    model: &'a P,
    horizon: usize,
    max_states: usize,
    /// `(state, depth) -> (value, best action)`.
    memo: HashMap<(K, usize), (f64, Action)>,
    /// `(state, depth)` pairs entered (evaluated or being evaluated).
    entered: usize,
    first: SplitMix,
    second: SplitMix,
}

impl<P, K, F> Search<'_, P, K, F>
where
    P: Pomdp,
    P::State: PartialEq,
    K: Hash + Eq,
    F: Fn(&P::State) -> K,
{
    fn value(&mut self, state: &P::State, depth: usize) -> Result<f64, OptimumError> {
        if depth >= self.horizon {
            return Ok(0.0);
        }
        let key = (self.key)(state);
        if let Some(&(value, _)) = self.memo.get(&(key, depth)) {
            return Ok(value);
        }
        self.entered += 1;
        if self.entered > self.max_states {
            return Err(OptimumError::TooManyStates {
                limit: self.max_states,
            });
        }
        let mut best = (f64::NEG_INFINITY, 0);
        for action in 0..self.model.num_actions() {
            let step = self.deterministic_step(state, action, depth)?;
            let future = if step.terminal || depth + 1 >= self.horizon {
                0.0
            } else {
                self.value(&step.state, depth + 1)?
            };
            let value = step.reward + self.model.discount() * future;
            if value > best.0 {
                best = (value, action);
            }
        }
        self.memo.insert(((self.key)(state), depth), best);
        Ok(best.0)
    }

    /// The step of `action` from `state`, checked to be the same under both generators.
    fn deterministic_step(
        &mut self,
        state: &P::State,
        action: Action,
        depth: usize,
    ) -> Result<Transition<P::State, P::Obs>, OptimumError> {
        let a = self.model.step(state, action, &mut self.first);
        let b = self.model.step(state, action, &mut self.second);
        let same = a.state == b.state
            && a.reward.to_bits() == b.reward.to_bits()
            && a.terminal == b.terminal;
        if same {
            Ok(a)
        } else {
            Err(OptimumError::NotDeterministic { action, depth })
        }
    }
}

/// SplitMix64: the two fixed generators of the determinism check (any two distinct streams do).
#[derive(Clone, Debug)]
struct SplitMix(u64);

impl RngCore for SplitMix {
    fn next_u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }

    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn fill_bytes(&mut self, dest: &mut [u8]) {
        for chunk in dest.chunks_mut(8) {
            let bytes = self.next_u64().to_le_bytes();
            chunk.copy_from_slice(&bytes[..chunk.len()]);
        }
    }
}

#[cfg(test)]
mod tests {
    use rand::Rng;

    use super::*;
    use crate::workspace::WorldState;
    use crate::{Otd, Speedy};

    /// Within the printed precision of the SPEC's known values.
    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 5e-4
    }

    fn of<D: Pomdp<State = WorldState>>(domain: &D) -> Optimum {
        let s0 = domain.sample_initial_state(&mut SplitMix(1));
        optimum_by(
            domain,
            &s0,
            domain.horizon(),
            10_000_000,
            WorldState::value_key,
        )
        .expect("deterministic truth")
    }

    #[test]
    fn the_known_optima_of_the_spec() {
        let otd3 = of(&Otd::with_order([0, 1, 2]));
        assert!(close(otd3.value, 203.145), "{}", otd3.value);
        let otd4 = of(&Otd::new(&[0, 1, 2, 3]).expect("valid"));
        assert!(close(otd4.value, 257.836), "{}", otd4.value);
        for (speeds, expected) in [([10, 20], 89.230), ([20, 10], 89.230), ([10, 30], 75.895)] {
            let std = of(&Speedy::new(&speeds).expect("valid"));
            assert!(close(std.value, expected), "{speeds:?}: {}", std.value);
        }
    }

    /// The best discounted return over every action sequence of `depth` steps, by plain
    /// enumeration (no memo, no merging): the independent check of the recursion.
    fn brute_force<D: Pomdp<State = WorldState>>(
        domain: &D,
        state: &WorldState,
        depth: usize,
    ) -> f64 {
        if depth == 0 {
            return 0.0;
        }
        (0..domain.num_actions())
            .map(|action| {
                let step = domain.step(state, action, &mut SplitMix(5));
                let future = if step.terminal {
                    0.0
                } else {
                    brute_force(domain, &step.state, depth - 1)
                };
                step.reward + domain.discount() * future
            })
            .fold(f64::NEG_INFINITY, f64::max)
    }

    #[test]
    fn equal_speeds_are_solved_and_match_a_brute_force_search() {
        for speed in [10, 20, 30] {
            let domain = Speedy::new(&[speed, speed]).expect("equal speeds are a world truth");
            let s0 = domain.sample_initial_state(&mut SplitMix(1));
            let short = optimum_by(&domain, &s0, 6, 1_000_000, WorldState::value_key)
                .expect("deterministic");
            let exact = brute_force(&domain, &s0, 6);
            assert!(
                (short.value - exact).abs() < 1e-9,
                "{speed}: {} vs {exact}",
                short.value
            );
        }
        // Hand-reasoned bound at the full horizon: the SPEC's (10, 20) sequence plays the same
        // on (10, 10) (every delivery succeeded; human 1 is no slower), and human 0 now waits
        // at -10 instead of -30, so the optimum of (10, 10) is at least its return there.
        let rewards = [
            -32.0, -26.0, 82.0, 88.0, -33.0, -26.0, 82.0, 88.0, -33.0, -26.0, 82.0, 88.0,
        ];
        let spec_sequence: f64 = rewards
            .iter()
            .enumerate()
            .map(|(k, r)| r * 0.95f64.powi(k as i32))
            .sum();
        let fast = of(&Speedy::new(&[10, 10]).expect("valid"));
        assert!(
            fast.value >= spec_sequence - 1e-9,
            "{} vs {spec_sequence}",
            fast.value
        );
        assert!(spec_sequence > 89.230);
    }

    #[test]
    fn merging_by_value_key_keeps_the_exact_value() {
        // Small enough to solve unmerged too: OTD 3 tools (202,205 states unmerged).
        let domain = Otd::with_order([1, 2, 0]);
        let s0 = domain.sample_initial_state(&mut SplitMix(1));
        let plain = optimum(&domain, &s0, domain.horizon(), 1_000_000).expect("deterministic");
        let merged = of(&domain);
        assert_eq!(plain.value, merged.value);
        assert_eq!(plain.actions, merged.actions);
        assert!(
            merged.states * 10 < plain.states,
            "{} vs {}",
            merged.states,
            plain.states
        );
    }

    /// Every state reached by random action sequences, and its key, step alike: same reward,
    /// same terminal flag, successors of the same key (what `optimum_by` relies on).
    fn check_value_key<D: Pomdp<State = WorldState>>(domain: &D) {
        let mut walk = SplitMix(17);
        for _ in 0..200 {
            let mut state = domain.sample_initial_state(&mut walk);
            for _ in 0..domain.horizon() {
                for action in 0..domain.num_actions() {
                    let a = domain.step(&state, action, &mut SplitMix(3));
                    let b = domain.step(&state.value_key(), action, &mut SplitMix(3));
                    assert_eq!(
                        a.reward.to_bits(),
                        b.reward.to_bits(),
                        "{state:?} a{action}"
                    );
                    assert_eq!(a.terminal, b.terminal, "{state:?} a{action}");
                    assert_eq!(
                        a.state.value_key(),
                        b.state.value_key(),
                        "{state:?} a{action}"
                    );
                }
                let action = walk.random_range(0..domain.num_actions());
                let step = domain.step(&state, action, &mut walk);
                if step.terminal {
                    break;
                }
                state = step.state;
            }
        }
    }

    #[test]
    fn value_key_merges_only_states_with_the_same_future() {
        check_value_key(&Otd::new(&[2, 0, 3, 1]).expect("valid"));
        for speeds in [[10, 20], [30, 10], [20, 30]] {
            check_value_key(&Speedy::new(&speeds).expect("valid"));
            check_value_key(&Speedy::new(&speeds).expect("valid").with_human_clocks());
        }
    }

    #[test]
    fn otd_with_five_tools_is_solved() {
        let best = of(&Otd::new(&[4, 2, 0, 3, 1]).expect("valid"));
        assert_eq!(
            best.actions.len(),
            10,
            "five Get-Tool and five Deliver: {:?}",
            best.actions
        );
        assert!(best.value > 257.836, "{}", best.value);
    }

    #[test]
    fn the_optimal_sequence_earns_the_optimal_value() {
        let domain = Otd::with_order([2, 0, 1]);
        let best = of(&domain);
        let mut state = domain.sample_initial_state(&mut SplitMix(1));
        let (mut ret, mut discount) = (0.0, 1.0);
        for &action in &best.actions {
            let step = domain.step(&state, action, &mut SplitMix(7));
            ret += discount * step.reward;
            discount *= domain.discount();
            state = step.state;
        }
        assert!((ret - best.value).abs() < 1e-9, "{ret} vs {}", best.value);
        assert!(best.states > best.actions.len());
    }

    /// A two-armed toy: arm 1 pays 1 per step forever, arm 0 pays 3 once and ends (or a
    /// random amount when `noisy`).
    struct Toy {
        noisy: bool,
    }

    impl Pomdp for Toy {
        type State = u8;
        type Obs = u8;
        fn num_actions(&self) -> usize {
            2
        }
        fn discount(&self) -> f64 {
            0.5
        }
        fn horizon(&self) -> usize {
            10
        }
        fn sample_initial_state<R: Rng + ?Sized>(&self, _rng: &mut R) -> u8 {
            0
        }
        fn step<R: Rng + ?Sized>(&self, _s: &u8, a: Action, rng: &mut R) -> Transition<u8, u8> {
            let jackpot = if self.noisy {
                rng.random_range(0.0..6.0)
            } else {
                3.0
            };
            Transition {
                state: 0,
                obs: rng.random(),
                reward: if a == 0 { jackpot } else { 1.0 },
                terminal: a == 0,
            }
        }
    }

    #[test]
    fn a_toy_is_solved_and_randomness_is_refused() {
        // Arm 1 for k steps then arm 0: 1 + .5 + ... + .5^(k-1) + 3 * .5^k; best is k = 0 (3.0).
        let best = optimum(&Toy { noisy: false }, &0, 10, 100).expect("deterministic");
        assert_eq!((best.value, best.actions.clone()), (3.0, vec![0]));
        assert_eq!(
            optimum(&Toy { noisy: true }, &0, 10, 100),
            Err(OptimumError::NotDeterministic {
                action: 0,
                depth: 0
            })
        );
        assert_eq!(
            optimum(&Toy { noisy: false }, &0, 10, 3),
            Err(OptimumError::TooManyStates { limit: 3 })
        );
    }

    #[test]
    fn noisy_observations_leave_the_optimum_alone() {
        let noisy = Otd::with_order([0, 1, 2])
            .with_p_correct(0.8)
            .expect("valid");
        assert_eq!(of(&noisy).value, of(&Otd::with_order([0, 1, 2])).value);
    }
}
