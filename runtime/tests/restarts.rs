//! Restarts of the whole service (issue 12), tried from outside as an operator or an init
//! system would: `robrl up` SIGKILLed, SIGTERMed (or SIGTERMed then SIGKILLed) at seeded
//! random moments, also while it trains the prior, then the same command again; the supervisor
//! and every actor SIGKILLed at once and the run's files under `/dev/shm` and the iceoryx2 root
//! deleted, the journal's last record sometimes cut short (what a reboot does), then the same
//! command again; a run continued over several starts with a larger `--episodes`.
//!
//! Every campaign must end with the per-episode returns, the journaled steps and (whenever the
//! undisturbed run writes one) the top-level `belief_digest` of `results.json` of the same run
//! undisturbed; after every interrupted start no process naming the output directory is left
//! (no orphan); the shared memory of live processes is never removed: a sentinel file in the
//! name of this live test process, and a second undisturbed run going on beside the campaign,
//! which must end with the same returns. The moments are a pure function of each campaign's
//! seed (printed per start, `--nocapture`; `ROBRL_RESTARTS_LOGS=1` also prints the output of
//! every interrupted start; `ROBRL_RESTARTS_SEED=S` draws other moments, for a soak).
//!
//! The small config of `tests/support` (OTD, hidden 16, a 400-sample prior, 48 particles, 64
//! simulations; a run of 3 episodes takes about a second). CI runs the blows on 3 episodes (OTD; STD mixed)
//! and a continuation to 8 episodes over 4 starts; the acceptance campaign of 50 episodes over
//! 5 continuing starts and 5 SIGKILLs is
//! `cargo test --release -p robrl-runtime --test restarts -- --ignored --nocapture`.

use std::sync::Mutex;
use std::time::{Duration, Instant};

mod support;

#[path = "restarts/campaign.rs"]
mod campaign;
use campaign::{Blow, Draws, Moment, Setup, Start, blows, campaign, seed};

/// One campaign at a time: they share two cores, and the moments of one should not depend on
/// the load of another.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// Episodes of the CI campaigns of blows.
const EPISODES: u64 = 3;

#[test]
fn sigkill_of_up_at_seeded_moments_then_the_same_command_ends_as_undisturbed() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let setup = Setup::new("ground-truth");
    let expected = setup.undisturbed(EPISODES);
    // Four times as long as the campaign's run: live through its first starts.
    let mut bystander = setup.bystander("bystander", 4 * EPISODES);
    bystander.wait_for(3);
    let steps = expected.steps;
    let kills = blows(
        12,
        6,
        EPISODES,
        |d| d.moment(steps),
        |d| Blow::Kill {
            rerun_at_once: d.below(2) == 0,
        },
    );
    let (done, got) = campaign(&setup, "killed", &kills, Some(&mut bystander));
    got.assert_is(&expected, "killed", &done);
    assert!(
        done.iter().filter(|d| d.struck_at.is_some()).count() >= 4,
        "the blows landed: {done:#?}"
    );
    assert!(
        done[..2].iter().all(|d| d.bystander_running == Some(true)),
        "the bystander was live through the first starts: {done:#?}"
    );
    // Its first episodes are the undisturbed run's (a longer run begins the same way).
    let beside = bystander.finish();
    assert_eq!(beside.returns[..expected.returns.len()], expected.returns);

    // While the first start trains the prior (a cache of its own). How long the small test
    // prior trains depends on the machine's load (tens to hundreds of ms), so a blow that came
    // after the training is tried again, sooner, on a new cache, until one lands in it.
    let mut draws = Draws(seed(14));
    let mut delay_ms = 30 + draws.below(270);
    let mut tries = Vec::new();
    loop {
        let fresh = Setup::new("ground-truth");
        let in_training = [
            Start {
                episodes: EPISODES,
                blow: Some((
                    Blow::Kill {
                        rerun_at_once: false,
                    },
                    Moment {
                        steps: 0,
                        more: false,
                        delay: Duration::from_millis(delay_ms),
                    },
                )),
            },
            Start {
                episodes: EPISODES,
                blow: None,
            },
        ];
        let (done, got) = campaign(&fresh, "in-training", &in_training, None);
        got.assert_is(&expected, "in-training", &done);
        tries.push((delay_ms, done[0].in_training));
        if done[0].in_training {
            break;
        }
        assert!(
            delay_ms > 0,
            "no kill landed while the prior trained: {tries:?} (delay ms, in training)"
        );
        delay_ms /= 4;
    }
}

#[test]
fn sigterm_of_up_at_seeded_moments_then_the_same_command_ends_as_undisturbed() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let setup = Setup::new("ground-truth");
    let expected = setup.undisturbed(EPISODES);
    let steps = expected.steps;
    let terms = blows(
        13,
        5,
        EPISODES,
        |d| d.moment(steps),
        |d| match d.below(2) {
            0 => Blow::Term,
            _ => Blow::TermThenKill {
                after: Duration::from_millis(d.below(50)),
            },
        },
    );
    let (done, got) = campaign(&setup, "terminated", &terms, None);
    got.assert_is(&expected, "terminated", &done);
    assert!(
        done.iter().filter(|d| d.struck_at.is_some()).count() >= 3,
        "the blows landed: {done:#?}"
    );
}

#[test]
fn a_reboot_like_loss_of_dev_shm_then_the_same_command_ends_as_undisturbed() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    // Perception's detectors and the world's and controller's saved states live in /dev/shm.
    let setup = Setup::new("cameras");
    let expected = setup.undisturbed(EPISODES);
    // Each a few steps past where the last one left the journal: mid-run every time.
    let a_few_more = |d: &mut Draws| Moment {
        steps: 1 + d.below(10) as usize,
        more: true,
        delay: Duration::from_millis(d.below(10)),
    };
    let reboots = blows(21, 4, EPISODES, a_few_more, |d| Blow::Reboot {
        tear: (d.below(2) == 0).then(|| d.below(u64::MAX)),
    });
    let (done, got) = campaign(&setup, "rebooted", &reboots, None);
    got.assert_is(&expected, "rebooted", &done);
    for (planned, did) in reboots
        .iter()
        .zip(&done)
        .filter(|(_, d)| d.struck_at.is_some())
    {
        assert!(did.shm_deleted > 0, "a run with shared memory: {did:?}");
        let torn = matches!(planned.blow, Some((Blow::Reboot { tear: Some(_) }, _)));
        assert_eq!(did.torn > 0, torn, "torn as planned: {did:?}");
    }
    assert!(
        done.iter().filter(|d| d.struck_at.is_some()).count() >= 3,
        "the blows landed: {done:#?}"
    );
}

#[test]
fn a_run_continued_over_four_starts_and_a_kill_equals_the_uninterrupted_run() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let setup = Setup::new("ground-truth");
    let expected = setup.undisturbed(8);
    let start = |episodes, blow| Start { episodes, blow };
    let kill = Blow::Kill {
        rerun_at_once: true,
    };
    let mid_start = Moment {
        steps: 15,
        more: true,
        delay: Duration::from_millis(3),
    };
    let starts = [
        start(2, None),
        start(4, None),
        start(6, Some((kill, mid_start))),
        start(6, None),
        start(8, None),
    ];
    let (done, got) = campaign(&setup, "continued", &starts, None);
    got.assert_is(&expected, "continued", &done);
    assert!(done[2].struck_at.is_some(), "the kill landed: {done:#?}");
}

/// The acceptance campaign: 50 episodes, started with `--episodes 10` and continued to 20, 30,
/// 40 and 50, each start SIGKILLed once at a seeded moment of its own ten episodes
/// (`ROBRL_RESTARTS_SEED`, default 50) and run again.
#[test]
#[ignore = "the acceptance campaign (about a minute): run with --ignored"]
fn fifty_episodes_over_five_continuing_starts_and_five_kills_equal_the_uninterrupted_run() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let seed = seed(50);
    let setup = Setup::new("cameras");
    let began = Instant::now();
    let expected = setup.undisturbed(50);
    let reference = began.elapsed();
    let mut draws = Draws(seed);
    let per_episode = expected.steps / 50;
    let mut starts = Vec::new();
    for k in 1..=5 {
        let blow = Blow::Kill {
            rerun_at_once: draws.below(2) == 0,
        };
        let moment = Moment {
            steps: 1 + draws.below(per_episode as u64 * 9) as usize,
            more: true,
            delay: Duration::from_millis(draws.below(10)),
        };
        starts.push(Start {
            episodes: 10 * k,
            blow: Some((blow, moment)),
        });
        starts.push(Start {
            episodes: 10 * k,
            blow: None,
        });
    }
    let began = Instant::now();
    let (done, got) = campaign(&setup, "fifty", &starts, None);
    let took = began.elapsed();
    got.assert_is(&expected, "fifty", &done);
    let struck = done.iter().filter(|d| d.struck_at.is_some()).count();
    eprintln!(
        "fifty episodes, seed {seed}: {} steps, returns sum {:.2}, belief digest {:?}; \
         undisturbed {:.1} s, {} starts ({struck} killed) {:.1} s",
        expected.steps,
        expected.returns.iter().sum::<f64>(),
        expected.digest,
        reference.as_secs_f64(),
        done.len(),
        took.as_secs_f64()
    );
    assert_eq!(struck, 5, "every kill landed mid-run: {done:#?}");
}

/// STD (the human's speeds are the hidden truth; perception through the cameras): SIGKILLs,
/// SIGTERMs then SIGKILLs and reboot-like losses, mixed.
#[test]
fn std_mixed_blows_then_the_same_command_ends_as_undisturbed() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let setup = Setup::of(("std", "10, 20"), "cameras");
    let expected = setup.undisturbed(EPISODES);
    let steps = expected.steps;
    let mixed = blows(
        31,
        6,
        EPISODES,
        |d| d.moment(steps),
        |d| match d.below(3) {
            0 => Blow::Kill {
                rerun_at_once: d.below(2) == 0,
            },
            1 => Blow::TermThenKill {
                after: Duration::from_millis(d.below(50)),
            },
            _ => Blow::Reboot {
                tear: (d.below(2) == 0).then(|| d.below(u64::MAX)),
            },
        },
    );
    let (done, got) = campaign(&setup, "std", &mixed, None);
    got.assert_is(&expected, "std", &done);
    assert!(
        done.iter().filter(|d| d.struck_at.is_some()).count() >= 4,
        "the blows landed: {done:#?}"
    );
}
