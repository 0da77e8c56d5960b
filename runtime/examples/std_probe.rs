//! STD diagnostics (issue 3): what a prior's networks predict, and a traced learning run.
//!
//! ```sh
//! std_probe nets  PRIOR 10,20 [ACTIONS]   # per member: P(s_h' = true s_h') along ACTIONS
//!                                         # (OBS=1: P(o~ = o), the rejection-sampling odds)
//! std_probe state PRIOR 10,20 F0,..,F11 A # per member: the top s_h' outcomes of (s, a)
//! std_probe data  PRIOR 10,20 SAMPLES     # random-policy data coverage by stages
//! std_probe loss  PRIOR 10,20             # members' final training losses
//! std_probe trace PRIOR 10,20 EPISODES P SIMS C SEED [reward]
//!     # the factored agent step by step (same draws as `robrl experiment` run SEED): action,
//!     # reward, share of particles with b_speed = 1, root values, and per episode the
//!     # particles' nearest prior member; ONLY=k,.. keeps only those prior members
//! std_probe agent PRIOR 10,20 EPISODES SEED SIMS paper|guided [FROM]
//!     # the factored agent exactly as `robrl experiment --agent factored --runs 1 --seed SEED
//!     # --planner K` runs it (one tree): per episode its return, and for episodes >= FROM
//!     # every step's action, reward, tree depth and belief update (accepted / attempts,
//!     # fallback)
//! ```

use std::sync::Arc;

use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use robrl_actors::agent::run_episode;
use robrl_actors::clock::MonotonicClock;
use robrl_actors::learner::agent::BaAgent;
use robrl_actors::learner::prior::{PriorEnsemble, PriorMember};
use robrl_actors::learner::{
    BaModel, BaState, Belief, BeliefSets, BeliefSettings, NetSpec, SetModel,
};
use robrl_actors::planner::PlannerKind;
use robrl_actors::planner::{Pomcp, PomcpConfig};
use robrl_actors::seed::{Purpose, rng_for};
use robrl_domains::{FactoredPomdp, FeatureVec, Pomdp, Speedy, discounted_return};
use robrl_runtime::domain::HUMAN_CLOCKS_PARAM;

const OPTIMAL: &str = "0,0,3,4,1,1,3,4,2,2,3,4";

fn parse(text: &str) -> Vec<u32> {
    text.split(',')
        .map(|x| x.trim().parse().expect("number"))
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let prior = PriorEnsemble::from_bytes(&std::fs::read(&args[2]).expect("prior file"))
        .expect("valid prior");
    let truth = parse(&args[3]);
    let world = Speedy::new(&truth).expect("speeds");
    // A prior trained with `--human-clocks` needs the state with the clocks.
    let world = if prior
        .header
        .domain_params
        .iter()
        .any(|(k, _)| k == HUMAN_CLOCKS_PARAM)
    {
        world.with_human_clocks()
    } else {
        world
    };
    match args[1].as_str() {
        "nets" => nets(&prior, &world, args.get(4).map_or(OPTIMAL, String::as_str)),
        "trace" => trace(&prior, &world, &args[4..]),
        "agent" => agent(&prior, &world, &args[4..]),
        "loss" => {
            for m in &prior.members {
                println!("{:?} final loss {:?}", m.truth, m.final_loss);
            }
            println!("{:?}", prior.header.training);
        }
        "data" => data(&prior, &world, args[4].parse().expect("samples")),
        "state" => state(
            &prior,
            &world,
            &parse(&args[4]),
            args[5].parse().expect("action"),
        ),
        other => panic!("unknown mode {other}"),
    }
}

fn agent(prior: &PriorEnsemble, world: &Speedy, args: &[String]) {
    let episodes: u64 = args[0].parse().expect("episodes");
    let seed: u64 = args[1].parse().expect("seed");
    let sims: u64 = args[2].parse().expect("sims");
    let kind = match args[3].as_str() {
        "paper" => PlannerKind::Paper,
        "guided" => PlannerKind::Guided,
        other => panic!("unknown planner {other}"),
    };
    let from: u64 = args.get(4).map_or(u64::MAX, |x| x.parse().expect("from"));
    // The experiment's exploration: 300 guided, 500 with the paper's planner on STD.
    let exploration = if kind == PlannerKind::Guided {
        300.0
    } else {
        500.0
    };
    let planner = kind.config(exploration, Some(sims), None);
    // Built on the prior's world, as `robrl experiment` builds it (it reads only the structure).
    let prior_world = if world.has_human_clocks() {
        Speedy::new(&[10, 20]).expect("speeds").with_human_clocks()
    } else {
        Speedy::new(&[10, 20]).expect("speeds")
    };
    let mut agent = BaAgent::new(prior_world, prior, planner, BeliefSettings::default());
    let clock = MonotonicClock::start();
    for episode in 0..episodes {
        // b_speed is carried by each particle across episodes (reset keeps it): the share
        // before the episode is the belief it starts from.
        let fast0 = agent.belief().map_or(f64::NAN, |belief| {
            belief
                .particles()
                .iter()
                .filter(|p| p.features.get(11) == 1)
                .count() as f64
                / belief.len() as f64
        });
        let record = run_episode(world, &mut agent, seed, episode, &clock);
        println!(
            "episode {:>2}: return {:>8.2}, {} steps, b_speed = 1 in {:.2} of the particles before it",
            episode + 1,
            record.discounted_return,
            record.steps.len(),
            fast0
        );
        if episode + 1 < from {
            continue;
        }
        for (k, step) in record.steps.iter().enumerate() {
            let depth = step.search.as_ref().map_or(0, |s| s.max_depth);
            let filter = step.filter.as_ref().map_or(String::from("-"), |f| {
                format!(
                    "{}/{}{}",
                    f.accepted,
                    f.attempts,
                    if f.fallback { " FALLBACK" } else { "" }
                )
            });
            println!(
                "  {k:>2} {:<8} r={:>6.1} depth={depth:>2} obs={:?} update={filter}",
                world.action_name(step.action),
                step.reward,
                step.obs
            );
        }
    }
}

fn human_part(f: &FeatureVec) -> Vec<u16> {
    (3..12).map(|i| f.get(i)).collect()
}

fn nets(prior: &PriorEnsemble, world: &Speedy, actions: &str) {
    let actions: Vec<usize> = parse(actions).into_iter().map(|a| a as usize).collect();
    let spec = NetSpec::new(world, prior.header.variant);
    let mut rng = Pcg64Mcg::seed_from_u64(7);
    let mut state = world.sample_initial_state(&mut rng);
    let names: Vec<String> = prior
        .members
        .iter()
        .map(|m| format!("{:?}", m.truth))
        .collect();
    println!("step action  true s_h'             | P(s_h' = true) per member {names:?}");
    for &a in &actions {
        let s = world.features(&state);
        let step = world.step(&state, a, &mut rng);
        let next = world.features(&step.state);
        let mut row = Vec::new();
        for member in &prior.members {
            // Use the member's own b_speed in s (its particles carry their hypothesis's bit).
            let mut s_m = s;
            s_m.set(11, member.initial[11]);
            let mut want = next;
            want.set(11, member.initial[11]);
            let model = single_particle(world, &spec, s_m, member);
            let mut scratch = Default::default();
            let n = 1000;
            let hits = (0..n)
                .filter(|_| {
                    let p = model.sample_next(&s_m, a, member.nets.view(), &mut scratch, &mut rng);
                    if std::env::var("OBS").is_ok() {
                        let mut o = model.known_observation(&p);
                        model.sample_observation(
                            &s_m,
                            a,
                            &p,
                            member.nets.view(),
                            &mut o,
                            &mut scratch,
                            &mut rng,
                        );
                        o == step.obs
                    } else {
                        human_part(&p) == human_part(&want)
                    }
                })
                .count();
            row.push(format!("{:.2}", hits as f64 / f64::from(n)));
        }
        println!(
            "t={:>3} {:<5} {:?} r={:>4} | {}",
            s.get(1),
            world.action_name(a),
            human_part(&next),
            step.reward,
            row.join(" ")
        );
        state = step.state;
    }
}

/// Coverage of random-policy data: transitions per (stage 0, stage 1), and Deliver actions
/// from an empty basket.
fn data(prior: &PriorEnsemble, world: &Speedy, samples: usize) {
    let spec = NetSpec::new(world, prior.header.variant);
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    let d = robrl_actors::learner::prior::random_policy_dataset(world, &spec, samples, &mut rng);
    let width = spec.transition_input();
    let mut stages = [[0usize; 4]; 4];
    let mut empty_deliver = [[0usize; 4]; 4];
    for row in d.transition_x.chunks(width) {
        let (n0, n1) = (row[7] as usize, row[8] as usize);
        stages[n0][n1] += 1;
        let empty = row[1] + row[2] + row[3] == 0.0;
        let deliver = row[10 + 3] == 1.0 || row[10 + 4] == 1.0;
        if empty && deliver {
            empty_deliver[n0][n1] += 1;
        }
    }
    println!("transitions by (stage0 row, stage1 col): {stages:?}");
    println!("deliver from empty basket:              {empty_deliver:?}");
}

/// The distribution of `s_h'` per member at one state (features as 12 numbers).
fn state(prior: &PriorEnsemble, world: &Speedy, features: &[u32], action: usize) {
    let spec = NetSpec::new(world, prior.header.variant);
    let mut rng = Pcg64Mcg::seed_from_u64(11);
    let mut s = FeatureVec::zeros(12);
    for (i, &x) in features.iter().enumerate() {
        s.set(i, x as u16);
    }
    for member in &prior.members {
        let mut s_m = s;
        s_m.set(11, member.initial[11]);
        let model = single_particle(world, &spec, s_m, member);
        let mut scratch = Default::default();
        let mut counts: std::collections::BTreeMap<Vec<u16>, u32> = Default::default();
        for _ in 0..1000 {
            let p = model.sample_next(&s_m, action, member.nets.view(), &mut scratch, &mut rng);
            *counts.entry(human_part(&p)).or_default() += 1;
        }
        let mut top: Vec<_> = counts.into_iter().collect();
        top.sort_by_key(|entry| std::cmp::Reverse(entry.1));
        let shown: Vec<String> = top
            .iter()
            .take(4)
            .map(|(k, n)| format!("{k:?}:{:.2}", f64::from(*n) / 1000.0))
            .collect();
        println!("{:?} {}", member.truth, shown.join("  "));
    }
}

/// A Bayes-adaptive model of one particle: state `features` with `member`'s networks.
fn single_particle(
    world: &Speedy,
    spec: &NetSpec,
    features: FeatureVec,
    member: &PriorMember,
) -> BaModel<Speedy> {
    BaModel::new(
        world.clone(),
        spec.clone(),
        vec![BaState {
            features,
            nets: Arc::new(member.nets.clone()),
        }],
    )
}

fn trace(prior: &PriorEnsemble, world: &Speedy, args: &[String]) {
    let episodes: u64 = args[0].parse().expect("episodes");
    let particles: usize = args[1].parse().expect("particles");
    let sims: u64 = args[2].parse().expect("sims");
    let exploration: f64 = args[3].parse().expect("c");
    let seed: u64 = args[4].parse().expect("seed");
    let reward_evidence = args.get(5).is_some_and(|x| x == "reward");
    let spec = NetSpec::new(world, prior.header.variant);
    let mut members = prior.particles();
    if let Ok(only) = std::env::var("ONLY") {
        let keep: Vec<usize> = parse(&only).into_iter().map(|k| k as usize).collect();
        members = keep.iter().map(|&k| members[k].clone()).collect();
    }
    let model = BaModel::new(world.clone(), spec, members);
    let settings = BeliefSettings {
        particles,
        reward_evidence,
        ..BeliefSettings::default()
    };
    let config = PomcpConfig::with_simulations(sims, exploration);
    let clock = MonotonicClock::start();
    let mut tree = Pomcp::new();
    let mut belief = Belief::from_prior(
        &model,
        particles,
        &mut rng_for(seed, 0, 0, Purpose::EpisodeStart),
    );
    let mut returns = Vec::new();
    for episode in 0..episodes {
        belief.reset_states();
        let mut state = world.sample_initial_state(&mut rng_for(seed, episode, 0, Purpose::World));
        let mut rewards = Vec::new();
        let mut line = Vec::new();
        for k in 0..world.horizon() {
            let mut rng = rng_for(seed, episode, k as u64, Purpose::Plan);
            let sets = BeliefSets::of(&belief);
            let on_sets = SetModel::new(&model, &sets);
            let plan = tree.search(
                &on_sets,
                |r: &mut Pcg64Mcg| on_sets.sample_root(r),
                world.horizon() - k,
                &config,
                &clock,
                &mut rng,
            );
            let a = plan.action;
            let step = world.step(&state, a, &mut rng);
            rewards.push(step.reward);
            let fast0 = belief
                .particles()
                .iter()
                .filter(|p| p.features.get(11) == 1)
                .count() as f64
                / belief.len() as f64;
            let q: Vec<String> = plan.root.iter().map(|(_, v)| format!("{v:.0}")).collect();
            line.push(format!(
                "{}({}) b1={:.2} q=[{}]",
                world.action_name(a),
                step.reward,
                fast0,
                q.join(",")
            ));
            if step.terminal || k + 1 == world.horizon() {
                break;
            }
            let mut brng = rng_for(seed, episode, k as u64, Purpose::Belief);
            let evidence = robrl_actors::learner::Evidence {
                obs: &step.obs,
                reward: reward_evidence.then_some(step.reward),
            };
            let stats = belief.update(&model, a, evidence, &settings, &mut brng);
            if stats.fallback_resampled || stats.fallback_unmatched {
                line.push(format!("  [fallback acc={}]", stats.accepted));
            }
            state = step.state;
        }
        let ret = discounted_return(&rewards, world.discount());
        let mut hist = vec![0usize; prior.members.len()];
        for particle in 0..belief.len() {
            let own = belief.nets_of(particle).transition.params();
            let nearest = (0..prior.members.len())
                .min_by(|&a, &b| {
                    let d = |k: usize| -> f32 {
                        own.iter()
                            .zip(prior.members[k].nets.transition.params())
                            .map(|(x, y)| (x - y) * (x - y))
                            .sum()
                    };
                    d(a).total_cmp(&d(b))
                })
                .expect("members");
            hist[nearest] += 1;
        }
        line.push(format!("members {hist:?}"));
        returns.push(ret);
        println!("ep {episode:>2} return {ret:>7.2}");
        for l in line {
            println!("    {l}");
        }
    }
    let tail: Vec<f64> = returns.iter().skip(9).copied().collect();
    if !tail.is_empty() {
        println!(
            "mean episodes 10-{}: {:.2}",
            returns.len(),
            tail.iter().sum::<f64>() / tail.len() as f64
        );
    }
}
