//! POMCP behaviour: determinism, budgets, deadlines, near-optimal play on the true model, and
//! root-parallel trees (one tree is the plain search; the merge does not depend on threads).

use std::time::Duration;

use robrl_actors::agent::{BeliefConfig, PomcpTrueAgent, RandomAgent, run_episode};
use robrl_actors::clock::{MonotonicClock, SteppingClock};
use robrl_actors::planner::{
    Forest, Plan, PlannerKind, Pomcp, PomcpConfig, Rollout, TreeSplit, domain_rollout, rollout,
};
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
        max_simulations: None,
        deadline: Some(Duration::from_millis(10)),
        ..PomcpConfig::with_simulations(1, 100.0)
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
fn the_default_rollout_policy_draws_as_the_papers_rollout() {
    // OTD keeps the uniform default: the domain rollout is the paper's, draw for draw.
    let otd = Otd::with_order([2, 0, 1]);
    let s0 = otd.sample_initial_state(&mut rng_for(0, 0, 0, Purpose::World));
    for seed in 0..20 {
        let (mut a, mut b) = (
            rng_for(seed, 0, 0, Purpose::Plan),
            rng_for(seed, 0, 0, Purpose::Plan),
        );
        let uniform = rollout(&otd, s0, 0, 20, &mut a);
        let domain = domain_rollout(&otd, s0, 0, 20, &mut b);
        assert_eq!(uniform.to_bits(), domain.to_bits(), "seed {seed}");
        assert_eq!(
            rand::Rng::random::<u64>(&mut a),
            rand::Rng::random::<u64>(&mut b)
        );
    }
}

#[test]
fn the_std_rollout_policy_beats_uniform_rollouts_by_far() {
    let speedy = Speedy::new(&[10, 30]).expect("valid");
    let s0 = speedy.sample_initial_state(&mut rng_for(0, 0, 0, Purpose::World));
    let mean = |kind: Rollout| {
        let mut rng = rng_for(3, 0, 0, Purpose::Plan);
        (0..500)
            .map(|_| match kind {
                Rollout::Uniform => rollout(&speedy, s0, 0, 20, &mut rng),
                Rollout::Domain => domain_rollout(&speedy, s0, 0, 20, &mut rng),
            })
            .sum::<f64>()
            / 500.0
    };
    let (uniform, domain) = (mean(Rollout::Uniform), mean(Rollout::Domain));
    // The optimum is 75.895; measured: uniform about -375, the domain's policy about -148.
    assert!(
        domain > uniform + 150.0,
        "domain {domain} vs uniform {uniform}"
    );
}

#[test]
fn a_kept_subtree_carries_its_visits_into_the_next_search() {
    let speedy = Speedy::new(&[20, 30]).expect("valid");
    let s0 = speedy.sample_initial_state(&mut rng_for(0, 0, 0, Purpose::World));
    let config = PlannerKind::Guided.config(300.0, Some(2000), None);
    let clock = MonotonicClock::start();
    let mut tree = Pomcp::<FeatureVec>::new();
    let mut rng = rng_for(1, 0, 0, Purpose::Plan);
    let first = tree.search(&speedy, |_| s0, 20, &config, &clock, &mut rng);
    let step = speedy.step(&s0, first.action, &mut rng);
    assert!(tree.advance(first.action, step.obs));
    let kept = tree.kept_visits();
    assert!(
        kept > 100,
        "the executed action's subtree was searched: {kept}"
    );
    let second = tree.search(&speedy, |_| step.state, 19, &config, &clock, &mut rng);
    let root_visits: u32 = second.root.iter().map(|(n, _)| n).sum();
    assert_eq!(u64::from(root_visits), u64::from(kept) + 2000 - 1);
    // An observation the tree never saw: the next search starts a new tree.
    let mut unseen = step.obs;
    unseen.set(0, 2);
    unseen.set(8, 3);
    assert!(!tree.advance(second.action, unseen));
    assert_eq!(tree.kept_visits(), 0);
    let fresh = tree.search(&speedy, |_| step.state, 19, &config, &clock, &mut rng);
    let visits: u32 = fresh.root.iter().map(|(n, _)| n).sum();
    assert_eq!(visits, 2000);
    assert!(
        fresh.stats.tree_nodes <= 2001,
        "a new arena: {}",
        fresh.stats.tree_nodes
    );
    tree.forget();
    assert_eq!(tree.kept_visits(), 0);
}

#[test]
fn the_guided_planner_plays_the_optimum_where_the_papers_falls_short() {
    // (10, 30): optimum 75.895; the paper's planner at 4096 simulations scored 53.5 on average.
    let speedy = Speedy::new(&[10, 30]).expect("valid");
    for seed in 0..3 {
        let config = PlannerKind::Guided.config(300.0, Some(4096), None);
        let mut agent = PomcpTrueAgent::new(speedy.clone(), config, small_belief());
        let episode = run_episode(&speedy, &mut agent, seed, 0, &MonotonicClock::start());
        assert!(
            (episode.discounted_return - 75.895).abs() < 1e-3,
            "seed {seed}: {}",
            episode.discounted_return
        );
    }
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

fn same_search(a: &Plan, b: &Plan) {
    assert_eq!(a.action, b.action);
    assert_eq!(a.root, b.root);
    assert_eq!(a.stats.simulations, b.stats.simulations);
    assert_eq!(a.stats.tree_nodes, b.stats.tree_nodes);
    assert_eq!(a.stats.max_depth, b.stats.max_depth);
    assert_eq!(a.stats.hit_deadline, b.stats.hit_deadline);
}

/// A forest search on the true OTD model from its initial state, tree `t` seeded `(seed, t)`.
fn otd_forest(
    split: TreeSplit,
    config: &PomcpConfig,
    clock: &dyn robrl_actors::clock::Clock,
) -> Plan {
    let otd = Otd::with_order([0, 2, 1]);
    let s0 = otd.sample_initial_state(&mut rng_for(0, 0, 0, Purpose::World));
    Forest::new(split).search(
        &|_| otd.clone(),
        &|_: &Otd, _: &mut rand_pcg::Pcg64Mcg| s0,
        &|tree| rng_for(5, tree as u64, 0, Purpose::Plan),
        20,
        config,
        clock,
    )
}

#[test]
fn one_tree_is_the_plain_search() {
    let otd = Otd::with_order([0, 2, 1]);
    let s0 = otd.sample_initial_state(&mut rng_for(0, 0, 0, Purpose::World));
    let config = PomcpConfig::with_simulations(300, 100.0);
    let clock = MonotonicClock::start();
    let plain = Pomcp::<FeatureVec>::new().search(
        &otd,
        |_| s0,
        20,
        &config,
        &clock,
        &mut rng_for(5, 0, 0, Purpose::Plan),
    );
    let forest = otd_forest(TreeSplit::trees(1).on_threads(2), &config, &clock);
    same_search(&plain, &forest);
}

#[test]
fn two_trees_give_the_same_plan_on_one_thread_and_two() {
    let config = PomcpConfig::with_simulations(301, 100.0);
    let clock = MonotonicClock::start();
    let one = otd_forest(TreeSplit::trees(2).on_threads(1), &config, &clock);
    let two = otd_forest(TreeSplit::trees(2).on_threads(2), &config, &clock);
    same_search(&one, &two);
    assert_eq!(
        one.stats.simulations, 301,
        "the budget is split, not repeated"
    );
    let visits: u32 = one.root.iter().map(|&(n, _)| n).sum();
    assert_eq!(u64::from(visits), one.stats.simulations);
    let plain = otd_forest(TreeSplit::trees(1), &config, &clock);
    assert_ne!(one.root, plain.root, "two trees are not one tree");
}

#[test]
fn every_tree_stops_at_the_same_deadline() {
    // Each clock read advances 1 ms; the caller's tree reads it once per simulation.
    let clock = SteppingClock::new(Duration::from_millis(1));
    let config = PomcpConfig {
        max_simulations: None,
        deadline: Some(Duration::from_millis(10)),
        ..PomcpConfig::with_simulations(1, 100.0)
    };
    // On one thread the second tree starts after the deadline: its one simulation only.
    let plan = otd_forest(TreeSplit::trees(2).on_threads(1), &config, &clock);
    assert!(plan.stats.hit_deadline);
    assert_eq!(plan.stats.simulations, 11);
    // On two threads the other tree runs until the caller's clock says stop.
    let plan = otd_forest(TreeSplit::trees(2).on_threads(2), &config, &clock);
    assert!(plan.stats.hit_deadline);
    assert!(plan.stats.simulations >= 11, "{}", plan.stats.simulations);
}

#[test]
fn two_trees_on_the_bayes_adaptive_model_do_not_depend_on_threads() {
    use robrl_actors::agent::StepContext;
    use robrl_actors::learner::prior::{PriorTraining, train_ensemble};
    use robrl_actors::learner::{BaModel, Belief, BeliefSets, NetSpec, Variant, plan_on};

    let otd = Otd::with_order([0, 1, 2]);
    let training = PriorTraining {
        samples: 300,
        epochs: 60,
        hidden: 16,
        ..PriorTraining::default()
    };
    let prior =
        train_ensemble(&otd, Variant::Factored, &training, vec![], 2, &|| {}).expect("trains");
    let model = BaModel::new(
        otd.clone(),
        NetSpec::new(&otd, Variant::Factored),
        prior.particles(),
    );
    let belief = Belief::from_prior(&model, 64, &mut rng_for(3, 0, 0, Purpose::EpisodeStart));
    let sets = BeliefSets::of(&belief);
    let ctx = StepContext {
        run_seed: 3,
        episode: 0,
        step: 0,
        steps_left: 20,
    };
    let config = PomcpConfig::with_simulations(128, 300.0);
    let clock = MonotonicClock::start();
    let plan = |split: TreeSplit| {
        plan_on(
            &mut Forest::new(split),
            &model,
            &sets,
            &ctx,
            &config,
            &clock,
        )
    };
    let (a1, s1) = plan(TreeSplit::trees(2).on_threads(1));
    let (a2, s2) = plan(TreeSplit::trees(2).on_threads(2));
    assert_eq!(a1, a2);
    assert_eq!(
        (s1.simulations, s1.tree_nodes, s1.max_depth),
        (s2.simulations, s2.tree_nodes, s2.max_depth)
    );
    assert_eq!(s1.simulations, 128);
    let (_, one) = plan(TreeSplit::trees(1));
    assert_ne!(one.tree_nodes, s1.tree_nodes, "two trees grow other nodes");
}
