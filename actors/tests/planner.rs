//! POMCP behaviour: determinism, budgets, deadlines, and near-optimal play on the true model.

use std::time::Duration;

use robrl_actors::agent::{BeliefConfig, PomcpTrueAgent, RandomAgent, run_episode};
use robrl_actors::clock::{MonotonicClock, SteppingClock};
use robrl_actors::planner::{Pomcp, PomcpConfig};
use robrl_actors::seed::{Purpose, rng_for};
use robrl_domains::{FeatureVec, Otd, Pomdp, Speedy};

fn small_belief() -> BeliefConfig {
    BeliefConfig {
        particles: 64,
        attempts_per_particle: 16,
    }
}

#[test]
fn search_is_deterministic_for_a_seed_and_budget() {
    let otd = Otd::with_order([0, 2, 1]);
    let s0 = otd.sample_initial_state(&mut rng_for(0, 0, 0, Purpose::World));
    let config = PomcpConfig::with_simulations(500, 100.0);
    let run = |seed| {
        let mut rng = rng_for(seed, 0, 0, Purpose::Plan);
        Pomcp::<FeatureVec>::new().search(
            &otd,
            |_| s0,
            20,
            &config,
            &MonotonicClock::start(),
            &mut rng,
        )
    };
    let (a, b) = (run(1), run(1));
    assert_eq!(a.action, b.action);
    assert_eq!(a.root, b.root);
    assert_eq!(a.stats.tree_nodes, b.stats.tree_nodes);
    assert_eq!(a.stats.simulations, 500);
    assert!(a.stats.max_depth >= 3, "depth {}", a.stats.max_depth);
    assert!(!a.stats.hit_deadline);
}

#[test]
fn deadline_stops_the_search_within_one_simulation() {
    let otd = Otd::with_order([0, 1, 2]);
    let s0 = otd.sample_initial_state(&mut rng_for(0, 0, 0, Purpose::World));
    // Each clock read advances 1 ms; a 10 ms deadline allows about ten simulations.
    let clock = SteppingClock::new(Duration::from_millis(1));
    let config = PomcpConfig {
        exploration: 100.0,
        max_simulations: None,
        deadline: Some(Duration::from_millis(10)),
    };
    let mut rng = rng_for(0, 0, 0, Purpose::Plan);
    let plan = Pomcp::<FeatureVec>::new().search(&otd, |_| s0, 20, &config, &clock, &mut rng);
    assert!(plan.stats.hit_deadline);
    assert_eq!(plan.stats.simulations, 10);
    // A deadline already passed still yields one simulation and a valid action.
    let config = PomcpConfig {
        deadline: Some(Duration::ZERO),
        ..config
    };
    let plan = Pomcp::<FeatureVec>::new().search(&otd, |_| s0, 20, &config, &clock, &mut rng);
    assert_eq!(plan.stats.simulations, 1);
    assert!(plan.action < otd.num_actions());
}

#[test]
fn pomcp_true_plays_otd_optimally() {
    for order in [[0, 1, 2], [0, 2, 1], [2, 1, 0]] {
        let otd = Otd::with_order(order);
        let mut agent = PomcpTrueAgent::new(
            otd.clone(),
            PomcpConfig::with_simulations(1024, 100.0),
            small_belief(),
        );
        let episode = run_episode(&otd, &mut agent, 3, 0, &MonotonicClock::start());
        assert!(episode.terminal);
        assert!(
            (episode.discounted_return - 203.145).abs() < 0.01,
            "order {order:?}: {}",
            episode.discounted_return
        );
    }
}

#[test]
fn pomcp_true_mostly_serves_the_faster_human_first_in_std() {
    let speedy = Speedy::new(&[20, 10]).expect("valid");
    let mut faster_first = 0;
    for seed in 0..6 {
        let config = PomcpConfig::with_simulations(4096, 500.0);
        let mut agent = PomcpTrueAgent::new(speedy.clone(), config, small_belief());
        let episode = run_episode(&speedy, &mut agent, seed, 0, &MonotonicClock::start());
        assert!(episode.terminal, "seed {seed} finishes the task");
        assert!(
            episode.discounted_return > 70.0,
            "seed {seed}: {}",
            episode.discounted_return
        );
        let first_delivery = episode
            .steps
            .iter()
            .find(|s| s.action >= 3)
            .map(|s| s.action);
        faster_first += usize::from(first_delivery == Some(4));
    }
    assert!(
        faster_first >= 4,
        "human 1 is faster: served first in {faster_first} of 6"
    );
}

#[test]
fn random_agent_is_reproducible() {
    let otd = Otd::with_order([0, 1, 2]);
    let play = || {
        let mut agent = RandomAgent::new(otd.num_actions());
        run_episode(&otd, &mut agent, 9, 4, &MonotonicClock::start()).discounted_return
    };
    assert_eq!(play(), play());
}
