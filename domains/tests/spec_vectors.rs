//! The test vectors of docs/spec.md, step by step, and property tests of both domains.

use proptest::prelude::*;
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use robrl_domains::{FactoredPomdp, FeatureVec, Otd, Pomdp, Speedy, discounted_return};

struct Expected<'a> {
    actions: &'a [usize],
    times: &'a [u16],
    rewards: &'a [f64],
}

/// Plays `actions` and checks t, reward, terminal (only after the last step) per step; returns
/// the observations and the discounted return.
fn play<P: FactoredPomdp>(domain: &P, expected: &Expected<'_>) -> (Vec<FeatureVec>, f64) {
    let mut rng = Pcg64Mcg::seed_from_u64(7);
    let mut state = domain.sample_initial_state(&mut rng);
    let mut rewards = Vec::new();
    let mut observations = Vec::new();
    for (k, &action) in expected.actions.iter().enumerate() {
        let before = domain.features(&state);
        let step = domain.step(&state, action, &mut rng);
        let after = domain.features(&step.state);
        assert_eq!(
            after.get(domain.time_feature()),
            expected.times[k],
            "t after step {}",
            k + 1
        );
        assert_eq!(step.reward, expected.rewards[k], "reward of step {}", k + 1);
        assert_eq!(
            step.terminal,
            k + 1 == expected.actions.len(),
            "terminal flag of step {}",
            k + 1
        );
        // The factored view agrees with the simulator on every step.
        let known = domain.known_transition(&before, action);
        for i in [
            domain.spot_feature(),
            domain.time_feature(),
            domain.room_feature(),
        ] {
            assert_eq!(
                known.get(i),
                after.get(i),
                "T_r feature {i} at step {}",
                k + 1
            );
        }
        assert_eq!(domain.reward(&before, action, &after), step.reward);
        assert_eq!(domain.is_terminal(&after), step.terminal);
        let mut known_obs = step.obs;
        domain.known_observation(&after, &mut known_obs);
        assert_eq!(known_obs, step.obs, "O_r agrees at step {}", k + 1);
        rewards.push(step.reward);
        observations.push(step.obs);
        state = step.state;
    }
    (observations, discounted_return(&rewards, domain.discount()))
}

#[test]
fn otd_spec_vector_order_012() {
    let otd = Otd::with_order([0, 1, 2]);
    let (get0, get1, get2, deliver) = (0, 1, 2, 3);
    let expected = Expected {
        actions: &[get0, deliver, get1, deliver, get2, deliver],
        times: &[12, 20, 33, 41, 54, 62],
        rewards: &[-12.0, 92.0, -13.0, 92.0, -13.0, 92.0],
    };
    let (observations, ret) = play(&otd, &expected);
    let want: Vec<FeatureVec> = [
        [0, 1, 0, 0, 0],
        [1, 0, 0, 0, 1],
        [0, 0, 1, 0, 0],
        [1, 0, 0, 0, 2],
        [0, 0, 0, 1, 0],
        [1, 0, 0, 0, 3],
    ]
    .iter()
    .map(|o| FeatureVec::from_slice(o))
    .collect();
    assert_eq!(observations, want);
    assert!((ret - 203.145).abs() < 5e-4, "discounted return {ret}");
}

#[test]
fn otd_deliver_right_after_success_is_a_one_step_wait() {
    let otd = Otd::with_order([0, 1, 2]);
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    let mut s = otd.sample_initial_state(&mut rng);
    let mut times = Vec::new();
    let mut rewards = Vec::new();
    for a in [0, 1, 2, 3, 3, 3, 3, 3] {
        let step = otd.step(&s, a, &mut rng);
        times.push(step.state.t);
        rewards.push(step.reward);
        assert!(!step.terminal);
        s = step.state;
    }
    assert_eq!(times, vec![12, 18, 24, 32, 33, 34, 35, 36]);
    assert_eq!(rewards[3], 92.0);
    assert_eq!(&rewards[4..], &[-1.0; 4]);
    assert_eq!(s.humans[0].stage, 1);
}

#[test]
fn otd_other_orders_deliver_only_the_requested_tool() {
    let otd = Otd::with_order([0, 2, 1]);
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    let s = otd.sample_initial_state(&mut rng);
    let s = otd.step(&s, 0, &mut rng).state;
    let s = otd.step(&s, 3, &mut rng).state; // tool 0 delivered: stage 1 wants tool 2
    let wrong = otd.step(&otd.step(&s, 1, &mut rng).state, 3, &mut rng);
    assert_eq!(wrong.reward, -8.0);
    assert_eq!(wrong.obs.get(4), 1, "stage unchanged");
}

#[test]
fn std_spec_vector_speeds_10_20() {
    let speedy = Speedy::new(&[10, 20]).expect("valid speeds");
    let (get0, get1, get2, del0, del1) = (0, 1, 2, 3, 4);
    let expected = Expected {
        actions: &[
            get0, get0, del0, del1, get1, get1, del0, del1, get2, get2, del0, del1,
        ],
        times: &[12, 18, 26, 28, 41, 47, 55, 57, 70, 76, 84, 86],
        rewards: &[
            -52.0, -46.0, 82.0, 68.0, -53.0, -46.0, 82.0, 68.0, -53.0, -46.0, 82.0, 68.0,
        ],
    };
    let (observations, ret) = play(&speedy, &expected);
    assert!((ret - 89.230).abs() < 5e-4, "discounted return {ret}");
    // After the second Get0 in the tool room: two tool-0 copies in the basket, tool 0 gone.
    assert_eq!(observations[1].as_slice(), &[0, 2, 0, 0, 1, 0, 0, 0, 0]);
    // At D0 after serving human 0: its stage is seen, human 1's is not.
    assert_eq!(observations[2].as_slice(), &[1, 1, 0, 0, 0, 0, 0, 1, 0]);
    assert_eq!(observations[3].as_slice(), &[2, 0, 0, 0, 0, 0, 0, 0, 1]);
}

#[test]
fn std_penalties_follow_who_is_faster() {
    let slow_first = Speedy::new(&[20, 10]).expect("valid speeds");
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    let s = slow_first.sample_initial_state(&mut rng);
    let step = slow_first.step(&s, 0, &mut rng);
    assert_eq!(step.reward, -12.0 - 10.0 - 30.0);
    let s = slow_first.step(&step.state, 0, &mut rng).state;
    // Serving the slow human 0 first: human 1 (fast) waits, -30.
    assert_eq!(slow_first.step(&s, 3, &mut rng).reward, -8.0 + 100.0 - 30.0);
}

/// Equal speeds (held-out truths, spec section 3): both humans count as the slower, -10 each,
/// and `b_speed = 0`; the factored model's reward reads only `b_speed` (human 1 the faster).
#[test]
fn std_equal_speeds_charge_both_humans_the_slow_penalty() {
    let (get0, del0, del1) = (0, 3, 4);
    for speed in [10, 20, 30] {
        let speedy = Speedy::new(&[speed, speed]).expect("equal speeds are a world truth");
        assert_eq!(
            speedy
                .features(&speedy.sample_initial_state(&mut Pcg64Mcg::seed_from_u64(1)))
                .get(11),
            0
        );
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        let s0 = speedy.sample_initial_state(&mut rng);
        let first = speedy.step(&s0, get0, &mut rng);
        assert_eq!(first.reward, -12.0 - 10.0 - 10.0, "speed {speed}");
        let model = speedy.reward(&speedy.features(&s0), get0, &speedy.features(&first.state));
        assert_eq!(
            model,
            -12.0 - 10.0 - 30.0,
            "the model's reward, speed {speed}"
        );
        // A failed Deliver(1) at t = 12 + 11 (human 1 not ready at speed 30): both wait.
        let failed = speedy.step(&first.state, del1, &mut rng);
        if speed == 30 {
            assert_eq!(failed.reward, -8.0 - 10.0 - 10.0);
        }
    }
    // The SPEC's (10, 20) sequence on (10, 10): every delivery succeeds, both wait at -10 (the
    // world's reward; `play` would also demand the model's, which differs here by design).
    let speedy = Speedy::new(&[10, 10]).expect("valid");
    let (get1, get2) = (1, 2);
    let actions = [
        get0, get0, del0, del1, get1, get1, del0, del1, get2, get2, del0, del1,
    ];
    let mut rng = Pcg64Mcg::seed_from_u64(7);
    let mut state = speedy.sample_initial_state(&mut rng);
    let mut rewards = Vec::new();
    let mut terminal = false;
    for action in actions {
        let step = speedy.step(&state, action, &mut rng);
        rewards.push(step.reward);
        terminal = step.terminal;
        state = step.state;
    }
    assert_eq!(
        rewards,
        [
            -32.0, -26.0, 82.0, 88.0, -33.0, -26.0, 82.0, 88.0, -33.0, -26.0, 82.0, 88.0
        ]
    );
    assert!(terminal);
    assert_eq!(state.t, 86);
}

#[test]
fn bad_truths_are_rejected() {
    assert!(Otd::new(&[0, 0, 1]).is_err());
    assert!(Otd::new(&[0, 1, 3]).is_err());
    assert!(Otd::new(&[]).is_err());
    assert!(Speedy::new(&[10, 15]).is_err());
    assert!(Speedy::new(&[40, 40]).is_err());
    assert!(Speedy::new(&[10]).is_err());
    assert!(Speedy::new(&[10, 20, 30]).is_err());
    assert_eq!(
        Speedy::new(&[10, 15]).unwrap_err().to_string(),
        "speeds [10, 15] must be two values from [10, 20, 30]"
    );
    assert!(Otd::with_order([0, 1, 2]).with_p_correct(1.5).is_err());
}

#[test]
fn priors_enumerate_every_hypothesis_once() {
    let otd = Otd::with_order([0, 1, 2]);
    let truths: Vec<Vec<u32>> = otd.prior_hypotheses().iter().map(|h| h.truth()).collect();
    assert_eq!(truths.len(), 6);
    assert_eq!(truths[0], vec![0, 1, 2]);
    assert_eq!(truths[1], vec![0, 2, 1]);
    let four = Otd::new(&[3, 2, 1, 0]).expect("permutation");
    assert_eq!(four.prior_hypotheses().len(), 24);
    let speedy = Speedy::new(&[10, 20]).expect("valid");
    let pairs: Vec<Vec<u32>> = speedy
        .prior_hypotheses()
        .iter()
        .map(|h| h.truth())
        .collect();
    assert_eq!(pairs.len(), 6);
    assert!(pairs.iter().all(|p| p[0] != p[1]));
    let equal = Speedy::new(&[20, 20]).expect("valid");
    let held_out: Vec<Vec<u32>> = equal.prior_hypotheses().iter().map(|h| h.truth()).collect();
    assert_eq!(held_out, pairs, "an equal truth keeps the prior's 6 pairs");
}

#[test]
fn imperfect_observation_hides_the_basket_sometimes() {
    let otd = Otd::with_order([0, 1, 2])
        .with_p_correct(0.5)
        .expect("valid p");
    assert_eq!(otd.known_obs_features(), &[0]);
    let mut rng = Pcg64Mcg::seed_from_u64(11);
    let s = otd.sample_initial_state(&mut rng);
    let blanks = (0..2000)
        .filter(|_| otd.step(&s, 0, &mut rng).obs.get(1) == 0)
        .count();
    assert!(
        (800..1200).contains(&blanks),
        "{blanks} blank baskets of 2000"
    );
}

fn rollout<P: Pomdp>(domain: &P, actions: &[usize], seed: u64) -> Vec<(P::Obs, f64, bool)> {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let mut s = domain.sample_initial_state(&mut rng);
    let mut out = Vec::new();
    for &a in actions.iter().take(domain.horizon()) {
        let step = domain.step(&s, a % domain.num_actions(), &mut rng);
        out.push((step.obs, step.reward, step.terminal));
        if step.terminal {
            break;
        }
        s = step.state;
    }
    out
}

proptest! {
    #[test]
    fn same_seed_same_trajectory(actions in prop::collection::vec(0usize..5, 1..20), seed: u64) {
        let otd = Otd::with_order([0, 2, 1]).with_p_correct(0.85).expect("valid p");
        prop_assert_eq!(rollout(&otd, &actions, seed), rollout(&otd, &actions, seed));
        let speedy = Speedy::new(&[20, 10]).expect("valid");
        prop_assert_eq!(rollout(&speedy, &actions, seed), rollout(&speedy, &actions, seed));
    }

    #[test]
    fn rewards_finite_and_terminal_only_when_done(actions in prop::collection::vec(0usize..5, 1..20)) {
        let otd = Otd::with_order([1, 0, 2]);
        let mut rng = Pcg64Mcg::seed_from_u64(0);
        let mut s = otd.sample_initial_state(&mut rng);
        for &a in &actions {
            let step = otd.step(&s, a % 4, &mut rng);
            prop_assert!(step.reward.is_finite() && step.reward >= -13.0 && step.reward <= 99.0);
            prop_assert_eq!(step.terminal, step.state.humans[0].stage == 3);
            if step.terminal { break; }
            s = step.state;
        }
        let speedy = Speedy::new(&[10, 30]).expect("valid");
        let mut s = speedy.sample_initial_state(&mut rng);
        for &a in &actions {
            let step = speedy.step(&s, a, &mut rng);
            prop_assert!(step.reward.is_finite() && step.reward >= -53.0 && step.reward <= 100.0);
            let done = (0..3).all(|i| step.state.basket[i] == 0 && step.state.handed[i] == 2);
            prop_assert_eq!(step.terminal, done);
            if step.terminal { break; }
            s = step.state;
        }
    }
}

proptest! {
    /// The optional human clocks a model derives from `(s, s')` are the world's own clocks,
    /// step by step, for every speed pair and action sequence.
    #[test]
    fn derived_human_clocks_follow_the_world(
        actions in prop::collection::vec(0usize..5, 1..20),
        pair in 0usize..6,
    ) {
        let speedy = Speedy::new(&[10, 20]).expect("valid").with_human_clocks();
        let world = speedy.prior_hypotheses().swap_remove(pair);
        prop_assert!(world.has_human_clocks());
        derived_clocks_follow(&world, &actions, &[12, 13])?;
    }
}

/// Steps `world` through `actions`; after each step, the features at `clocks` as the model
/// derives them from `(s, s')` (overwritten first) must be the world's own.
fn derived_clocks_follow<D>(
    world: &D,
    actions: &[usize],
    clocks: &[usize],
) -> Result<(), TestCaseError>
where
    D: FactoredPomdp<State = robrl_domains::workspace::WorldState>,
{
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    let mut s = world.sample_initial_state(&mut rng);
    for &a in actions {
        let step = world.step(&s, a, &mut rng);
        let (before, exact) = (world.features(&s), world.features(&step.state));
        let mut derived = exact;
        for &clock in clocks {
            derived.set(clock, 99);
        }
        world.derive_features(&before, &mut derived);
        prop_assert_eq!(derived, exact);
        if step.terminal {
            break;
        }
        s = step.state;
    }
    Ok(())
}

#[test]
fn human_clocks_are_opt_in_and_tell_readiness() {
    let spec = Speedy::new(&[10, 20]).expect("valid");
    assert_eq!(
        spec.state_schema().len(),
        12,
        "spec section 3's state has no clocks"
    );
    assert_eq!(spec.net_input_features().len(), 10);
    let timed = spec.with_human_clocks();
    assert_eq!(timed.state_schema().len(), 14);
    assert_eq!(timed.net_input_features().len(), 12);
    // Get0, Get0 (t = 18), Del0 (t = 26): human 0 (speed 10) is served, its clock restarts;
    // human 1 (speed 20) has waited 26 steps.
    let mut rng = Pcg64Mcg::seed_from_u64(0);
    let mut s = timed.sample_initial_state(&mut rng);
    for a in [0, 0, 3] {
        s = timed.step(&s, a, &mut rng).state;
    }
    let f = timed.features(&s);
    assert_eq!((f.get(9), f.get(10)), (1, 0), "stages");
    assert_eq!((f.get(12), f.get(13)), (0, 26), "clocks");
}

proptest! {
    /// OTD's optional clock, as a model derives it from `(s, s')`, is the world's own clock,
    /// step by step, for every order, stage durations in and out of the prior's, and every
    /// action sequence.
    #[test]
    fn derived_otd_clock_follows_the_world(
        actions in prop::collection::vec(0usize..4, 1..20),
        order in 0usize..6,
        duration in prop::sample::select(vec![8u32, 15, 25, 30, 40]),
    ) {
        let timed = Otd::with_order([0, 1, 2]).with_human_clocks();
        let world = timed
            .prior_hypotheses()
            .swap_remove(order)
            .with_stage_duration(duration)
            .expect("in range");
        prop_assert!(world.has_human_clocks());
        derived_clocks_follow(&world, &actions, &[7])?;
    }
}

#[test]
fn the_otd_clock_is_opt_in_and_tells_a_slower_human_apart() {
    let spec = Otd::with_order([0, 1, 2]);
    assert_eq!(
        spec.state_schema().len(),
        7,
        "spec section 2's state has no clock"
    );
    assert_eq!(spec.net_input_features(), [2, 3, 4, 5, 6]);
    let timed = spec.with_human_clocks();
    assert_eq!(timed.state_schema().len(), 8);
    assert_eq!(timed.net_input_features(), [2, 3, 4, 5, 6, 7]);
    assert_eq!(
        (timed.net_input_scale(6), timed.net_input_scale(7)),
        (1.0, 0.1)
    );
    // Get0 (t = 12), Deliver (t = 20): at 15 the human is served and its clock restarts; a
    // human of duration 25 is still working, its clock at 20, and takes the tool at t = 25.
    let (get0, deliver) = (0, 3);
    let clock_after = |world: &Otd, actions: &[usize]| {
        let mut rng = Pcg64Mcg::seed_from_u64(0);
        let mut s = world.sample_initial_state(&mut rng);
        for &a in actions {
            s = world.step(&s, a, &mut rng).state;
        }
        let f = world.features(&s);
        (f.get(1), f.get(6), f.get(7))
    };
    assert_eq!(clock_after(&timed, &[get0, deliver]), (20, 1, 0));
    let slow = timed.clone().with_stage_duration(25).expect("in range");
    assert_eq!(clock_after(&slow, &[get0]), (12, 0, 12));
    assert_eq!(clock_after(&slow, &[get0, deliver]), (20, 0, 20));
    let waits = [get0, deliver, deliver, deliver, deliver, deliver];
    assert_eq!(clock_after(&slow, &waits), (24, 0, 24));
    assert_eq!(
        clock_after(&slow, &[&waits[..], &[deliver]].concat()),
        (25, 1, 0)
    );
    // The clock is known dynamics, never a network's output.
    assert!(!timed.human_features().contains(&7));
}
