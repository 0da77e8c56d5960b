//! The baselines learn on OTD (0,2,1) in a few hundred episodes with small networks, and a run
//! is a pure function of its seed (the CI's reduced version of the README's runs).

use robrl_actors::agent::{Agent, run_episode};
use robrl_actors::clock::MonotonicClock;
use robrl_baselines::{DrqnAgent, DrqnSettings, RppoAgent, RppoSettings};
use robrl_domains::Otd;

const EPISODES: u64 = 300;
/// Episodes of the rerun: a run is sequential, so a rerun's first episodes are the first run's
/// (many network updates happen within them: every 4 (rppo) or 8 (drqn) episodes).
const RERUN: usize = 60;

fn returns(agent: &mut dyn Agent, seed: u64, episodes: u64) -> Vec<f64> {
    let world = Otd::new(&[0, 2, 1]).unwrap();
    let clock = MonotonicClock::start();
    (0..episodes)
        .map(|episode| run_episode(&world, agent, seed, episode, &clock).discounted_return)
        .collect()
}

fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len() as f64
}

fn small_drqn() -> DrqnAgent {
    let world = Otd::new(&[0, 2, 1]).unwrap();
    DrqnAgent::new(
        &world,
        DrqnSettings {
            hidden: 24,
            batch_episodes: 8,
            epsilon_episodes: 150,
            ..DrqnSettings::default()
        },
    )
}

fn small_rppo() -> RppoAgent {
    let world = Otd::new(&[0, 2, 1]).unwrap();
    RppoAgent::new(
        &world,
        RppoSettings {
            hidden: 24,
            episodes_per_update: 4,
            ..RppoSettings::default()
        },
    )
}

fn assert_learns_and_repeats(name: &str, make: fn() -> Box<dyn Agent>) {
    let first = returns(make().as_mut(), 3, EPISODES);
    let (early, late) = (mean(&first[..50]), mean(&first[first.len() - 50..]));
    eprintln!("{name}: first 50 episodes {early:.2}, last 50 {late:.2}");
    assert!(
        late > early + 25.0,
        "{name} did not improve: first 50 episodes {early:.2}, last 50 {late:.2}"
    );
    let again = returns(make().as_mut(), 3, RERUN as u64);
    assert_eq!(
        first[..RERUN]
            .iter()
            .map(|r| r.to_bits())
            .collect::<Vec<_>>(),
        again.iter().map(|r| r.to_bits()).collect::<Vec<_>>(),
        "{name}: a rerun with the same seed differs"
    );
    let other = returns(make().as_mut(), 4, 30);
    assert_ne!(
        first[..30],
        other[..],
        "{name}: another seed gives the same run"
    );
}

#[test]
fn drqn_improves_on_otd_and_a_rerun_is_identical() {
    assert_learns_and_repeats("drqn", || Box::new(small_drqn()));
}

#[test]
fn rppo_improves_on_otd_and_a_rerun_is_identical() {
    assert_learns_and_repeats("rppo", || Box::new(small_rppo()));
}
