//! Planner diagnostics (issue 15): POMCP on a true STD world, step by step, against the exact
//! action values of the dynamic programme (`robrl_domains::optimum_by`).
//!
//! ```sh
//! planning_probe A,B SIMS C uniform|domain keep|fresh SEED [EPISODES]
//! ```
//!
//! Per step: the exact value `Q*(s, a) = r + gamma * V*(s')` of every action (horizon left),
//! POMCP's root visits and mean value per action, the action taken and the optimal one, the
//! deepest tree level, and the mean of 200 rollouts of the chosen kind from the state against
//! `V*(s)`. The true world is deterministic and known, so the belief is the one state.

use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use robrl_actors::clock::MonotonicClock;
use robrl_actors::planner::{Pomcp, PomcpConfig, Rollout, domain_rollout, rollout};
use robrl_domains::workspace::WorldState;
use robrl_domains::{FeatureVec, Pomdp, Speedy, optimum_by};

fn parse(text: &str) -> Vec<u32> {
    text.split(',')
        .map(|x| x.trim().parse().expect("number"))
        .collect()
}

/// `V*(s)` with `left` steps left.
fn value(world: &Speedy, state: &WorldState, left: usize) -> f64 {
    if left == 0 {
        return 0.0;
    }
    optimum_by(world, state, left, 20_000_000, WorldState::value_key)
        .expect("deterministic")
        .value
}

fn q_values(world: &Speedy, state: &WorldState, left: usize) -> Vec<f64> {
    (0..world.num_actions())
        .map(|a| {
            let step = world.step(state, a, &mut Pcg64Mcg::seed_from_u64(0));
            let future = if step.terminal {
                0.0
            } else {
                value(world, &step.state, left - 1)
            };
            step.reward + world.discount() * future
        })
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let world = Speedy::new(&parse(&args[1])).expect("speeds");
    let sims: u64 = args[2].parse().expect("sims");
    let exploration: f64 = args[3].parse().expect("c");
    let kind = match args[4].as_str() {
        "uniform" => Rollout::Uniform,
        _ => Rollout::Domain,
    };
    let keep = args[5] == "keep";
    let seed: u64 = args[6].parse().expect("seed");
    let episodes: u64 = args.get(7).map_or(1, |e| e.parse().expect("episodes"));
    let config = PomcpConfig {
        rollout: kind,
        keep_subtree: keep,
        ..PomcpConfig::with_simulations(sims, exploration)
    };
    let clock = MonotonicClock::start();
    let horizon = world.horizon();
    let s0 = world.sample_initial_state(&mut Pcg64Mcg::seed_from_u64(0));
    let best = value(&world, &s0, horizon);
    let mut returns = Vec::new();
    for episode in 0..episodes {
        let verbose = episodes == 1;
        let mut tree = Pomcp::<FeatureVec>::new();
        let mut state = s0;
        let (mut ret, mut discount) = (0.0, 1.0);
        let mut names = Vec::new();
        for step in 0..horizon {
            let left = horizon - step;
            let mut rng = Pcg64Mcg::seed_from_u64(seed * 1000 + episode * 100 + step as u64);
            let kept = tree.kept_visits();
            let plan = tree.search(&world, |_| state, left, &config, &clock, &mut rng);
            let transition = world.step(&state, plan.action, &mut rng);
            if verbose {
                let q = q_values(&world, &state, left);
                let optimal = (0..q.len())
                    .max_by(|&a, &b| q[a].total_cmp(&q[b]))
                    .expect("actions");
                let mut rollouts = Pcg64Mcg::seed_from_u64(99);
                let mean: f64 = (0..200)
                    .map(|_| match kind {
                        Rollout::Uniform => rollout(&world, state, 0, left, &mut rollouts),
                        Rollout::Domain => domain_rollout(&world, state, 0, left, &mut rollouts),
                    })
                    .sum::<f64>()
                    / 200.0;
                println!(
                    "step {step:2} t={:3} took {} (optimal {}) V*={:7.2} rollout mean {:8.2} depth {} nodes {} kept {kept}",
                    state.t,
                    world.action_name(plan.action),
                    world.action_name(optimal),
                    q[optimal],
                    mean,
                    plan.stats.max_depth,
                    plan.stats.tree_nodes,
                );
                for (a, ((visits, mean), q)) in plan.root.iter().zip(&q).enumerate() {
                    println!(
                        "    {:5} Q*={:8.2} visits {:5} mean {:8.2}",
                        world.action_name(a),
                        q,
                        visits,
                        mean
                    );
                }
            }
            names.push(world.action_name(plan.action));
            ret += discount * transition.reward;
            discount *= world.discount();
            if transition.terminal {
                break;
            }
            if keep {
                tree.advance(plan.action, transition.obs);
            }
            state = transition.state;
        }
        println!(
            "episode {episode}: return {ret:.3} (optimum {best:.3}) {}",
            names.join(" ")
        );
        returns.push(ret);
    }
    let mean = returns.iter().sum::<f64>() / returns.len() as f64;
    println!("mean {mean:.3} over {} episodes", returns.len());
}
