//! Online-learning diagnostics (issue 16): why the factored learner does or does not adapt to
//! an OTD human slower than every prior hypothesis. Runs the same agent, seeds and draws as
//! `robrl experiment --agent factored` (run SEED) and prints, per episode:
//!
//! - the return, the belief updates' mean acceptance rate, the updates that fell back
//!   (resampled / unmatched), and the distinct network sets alive at the episode's end;
//! - the particles' mean negative log-likelihood of the episode's *real* transitions (the true
//!   state features `s, s'` and the real observation `o`, which the learner never sees whole):
//!   the transition net's `-ln p(s_h' | s, a)` and the observation net's `-ln p(o_h | s, a, s')`,
//!   for the belief at the episode's start and at its end, 4 dropout masks per network;
//! - dropout noise: over the first 64 distinct sets, the standard deviation across 16 masks of
//!   the transition net's probability of the real `s_h'`, next to its mean.
//!
//! - with `DETAIL=1` in the environment, every real transition of the last episode: `s, a,
//!   s'` and the first network set's probability of the real `s_h'`;
//! - with `LEARN_LAST=1`, the belief also learns from each episode's last step (the learner
//!   of `robrl experiment` does not: a step that ends an episode updates nothing), to measure
//!   what the never-seen final success costs.
//!
//! A prior trained with the human's clock (`robrl prior --human-clocks`) gives the world and
//! the learner the clock too.
//!
//! ```sh
//! learn_probe PRIOR ORDER DURATION EPISODES SEED LR STEPS [SIMS]
//! # e.g. learn_probe out/priors/<file> 0,2,1 25 10 0 0.001 1
//! ```

use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use robrl_actors::agent::{Agent, StepContext};
use robrl_actors::clock::MonotonicClock;
use robrl_actors::episode::{AfterStep, EpisodeBook, StepResult};
use robrl_actors::learner::agent::BaAgent;
use robrl_actors::learner::mlp::Scratch;
use robrl_actors::learner::prior::PriorEnsemble;
use robrl_actors::learner::{BaModel, Belief, BeliefSettings};
use robrl_actors::planner::PomcpConfig;
use robrl_actors::seed::{Purpose, rng_for};
use robrl_domains::{Action, FactoredPomdp, FeatureVec, Otd, Pomdp};

/// One real transition with the true state features.
struct Real {
    s: FeatureVec,
    a: Action,
    next: FeatureVec,
    obs: FeatureVec,
}

fn parse(text: &str) -> Vec<u32> {
    text.split(',')
        .map(|x| x.trim().parse().expect("number"))
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let prior = PriorEnsemble::from_bytes(&std::fs::read(&args[1]).expect("prior file"))
        .expect("valid prior");
    // A prior trained with the human's clock gives the world and the learner the clock too.
    let clocks = prior
        .header
        .domain_params
        .iter()
        .any(|(key, value)| key == "human_clocks" && value == "true");
    let with_clock = |otd: Otd| if clocks { otd.with_human_clocks() } else { otd };
    let world = with_clock(Otd::new(&parse(&args[2])).expect("order"))
        .with_stage_duration(args[3].parse().expect("duration"))
        .expect("duration in range");
    let episodes: u64 = args[4].parse().expect("episodes");
    let seed: u64 = args[5].parse().expect("seed");
    let settings = BeliefSettings {
        learning_rate: args[6].parse().expect("lr"),
        sgd_steps: args[7].parse().expect("steps"),
        ..BeliefSettings::default()
    };
    let sims = args.get(8).map_or(1024, |s| s.parse().expect("sims"));
    // The paper's planner, as `robrl experiment` runs it by default.
    let planner = PomcpConfig::with_simulations(sims, 300.0);
    // The learner is built on the prior's world (the default order, SPEC's duration), as
    // `robrl experiment` builds it: it reads only the structure.
    let mut agent = BaAgent::new(
        with_clock(Otd::with_order([0, 1, 2])),
        &prior,
        planner,
        settings,
    );
    let clock = MonotonicClock::start();
    println!(
        "ep  return  accept  resampled unmatched  sets  | T-nll start end | O-nll start end | p(true s_h') mean sd"
    );
    for episode in 0..episodes {
        agent.begin_episode(seed, episode);
        let start = agent.belief().expect("begun").clone();
        let mut book = EpisodeBook::for_episode(seed, world.horizon(), world.discount(), episode);
        let mut state = world.sample_initial_state(&mut rng_for(seed, episode, 0, Purpose::World));
        let (mut reals, mut rates) = (Vec::new(), Vec::new());
        let (mut resampled, mut unmatched) = (0, 0);
        let ret = loop {
            let ctx: StepContext = book.context();
            let (action, search) = agent.act(&ctx, &clock);
            let mut rng = rng_for(seed, episode, ctx.step + 1, Purpose::World);
            let step = world.step(&state, action, &mut rng);
            reals.push(Real {
                s: world.features(&state),
                a: action,
                next: world.features(&step.state),
                obs: step.obs,
            });
            let result = StepResult {
                reward: step.reward,
                terminal: step.terminal,
                simulations: search.as_ref().map_or(0, |s| s.simulations),
                missed_deadline: false,
            };
            let after = book.record(&result).expect("one episode");
            state = step.state;
            match after {
                AfterStep::Learn(ctx) => {
                    agent.observe(&ctx, action, &step.obs, step.reward);
                    let stats = agent.last_update().expect("updated");
                    rates.push(stats.acceptance_rate());
                    resampled += u32::from(stats.fallback_resampled);
                    unmatched += u32::from(stats.fallback_unmatched);
                }
                AfterStep::Ended(end) => {
                    if std::env::var("LEARN_LAST").is_ok() {
                        agent.observe(&ctx, action, &step.obs, step.reward);
                    }
                    break end.ret;
                }
            }
        };
        let end = agent.belief().expect("begun");
        let model = agent.model();
        if std::env::var("DETAIL").is_ok() && episode + 1 == episodes {
            detail(model, end, &reals);
        }
        let (t0, o0) = nll(model, &start, &reals);
        let (t1, o1) = nll(model, end, &reals);
        let (mean, sd) = dropout_noise(model, end, &reals);
        let accept = rates.iter().sum::<f64>() / rates.len().max(1) as f64;
        println!(
            "{:>2} {:>7.2}  {:>6.3}  {:>9} {:>9} {:>5}  | {:>7.3} {:>7.3} | {:>7.3} {:>7.3} | {:.3} {:.3}",
            episode + 1,
            ret,
            accept,
            resampled,
            unmatched,
            end.distinct_networks(),
            t0,
            t1,
            o0,
            o1,
            mean,
            sd
        );
    }
}

/// Mean over particles and real transitions of the transition and observation nets' negative
/// log-likelihood (4 dropout masks each).
fn nll<D: FactoredPomdp>(model: &BaModel<D>, belief: &Belief, reals: &[Real]) -> (f64, f64) {
    let spec = model.spec();
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    let mut scratch = Scratch::default();
    let (mut x, mut y) = (Vec::new(), Vec::new());
    let mut counts = vec![0usize; belief.distinct_networks()];
    for p in belief.particles() {
        counts[p.set as usize] += 1;
    }
    let (mut t, mut o) = (0.0, 0.0);
    for (set, &count) in counts.iter().enumerate() {
        let nets = belief.sets().nets(set as u32);
        for real in reals {
            for _ in 0..4 {
                spec.encode_transition_input(&real.s, real.a, &mut x);
                spec.encode_transition_targets(&real.s, &real.next, &mut y);
                t -= count as f64
                    * f64::from(nets.transition.log_prob(&x, &y, &mut rng, &mut scratch));
                spec.encode_observation_input(&real.s, real.a, &real.next, &mut x);
                spec.encode_observation_targets(&real.obs, &mut y);
                o -= count as f64
                    * f64::from(nets.observation.log_prob(&x, &y, &mut rng, &mut scratch));
            }
        }
    }
    let n = (belief.len() * reals.len() * 4) as f64;
    (t / n, o / n)
}

/// Over the first 64 distinct sets and the real transitions: the mean probability of the real
/// `s_h'` and its standard deviation across 16 dropout masks (averaged).
fn dropout_noise<D: FactoredPomdp>(
    model: &BaModel<D>,
    belief: &Belief,
    reals: &[Real],
) -> (f64, f64) {
    let spec = model.spec();
    let mut rng = Pcg64Mcg::seed_from_u64(2);
    let mut scratch = Scratch::default();
    let (mut x, mut y) = (Vec::new(), Vec::new());
    let (mut means, mut sds, mut n) = (0.0, 0.0, 0.0);
    for set in 0..belief.distinct_networks().min(64) {
        let nets = belief.sets().nets(set as u32);
        for real in reals {
            spec.encode_transition_input(&real.s, real.a, &mut x);
            spec.encode_transition_targets(&real.s, &real.next, &mut y);
            let ps: Vec<f64> = (0..16)
                .map(|_| f64::from(nets.transition.log_prob(&x, &y, &mut rng, &mut scratch)).exp())
                .collect();
            let mean = ps.iter().sum::<f64>() / 16.0;
            let var = ps.iter().map(|p| (p - mean).powi(2)).sum::<f64>() / 16.0;
            means += mean;
            sds += var.sqrt();
            n += 1.0;
        }
    }
    (means / n, sds / n)
}

/// Per real transition of the episode: `s, a, s'` and the first set's probability of the
/// real `s_h'` (mean over 16 dropout masks).
fn detail<D: FactoredPomdp>(model: &BaModel<D>, belief: &Belief, reals: &[Real]) {
    let spec = model.spec();
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    let mut scratch = Scratch::default();
    let (mut x, mut y) = (Vec::new(), Vec::new());
    let nets = belief.sets().nets(0);
    for real in reals {
        spec.encode_transition_input(&real.s, real.a, &mut x);
        spec.encode_transition_targets(&real.s, &real.next, &mut y);
        let p: f64 = (0..16)
            .map(|_| f64::from(nets.transition.log_prob(&x, &y, &mut rng, &mut scratch)).exp())
            .sum::<f64>()
            / 16.0;
        println!(
            "  s {:?} a {} s' {:?} p(s_h') {:.3}",
            real.s.as_slice(),
            real.a,
            real.next.as_slice(),
            p
        );
    }
}
