//! `robrl replay FILE.mcap`: feeds a recording's observations to a fresh learner and planner in
//! this process (the agent of `robrl experiment`, built from the config the recording carries)
//! and checks that every action and every episode's final belief digest equal the recording's.
//!
//! Guarantees: the replay is a pure function of the recording and the run's cached prior (the
//! planner searches with the run's simulation budget, without a deadline, so nothing depends on
//! this machine's speed); it stops at the first divergence and names it (the step, what was
//! recorded, what the replay gave); a recording without its config ([`ReadError::NoConfig`]), of a run planned against a
//! deadline rather than a budget, or with no step is a [`ReplayError`] in one line.

use std::collections::BTreeMap;

use robrl_actors::agent::Agent;
use robrl_actors::clock::MonotonicClock;
use robrl_actors::episode::{AfterStep, EpisodeBook, StepResult};
use robrl_actors::learner::agent::BaAgent;
use robrl_actors::planner::{PomcpConfig, TreeSplit};
use robrl_domains::{FactoredPomdp, FeatureVec};

use crate::actors::setup::{RunSetup, SetupError};
use crate::domain::World;
use crate::inspect::{RecordedRun, StepKey};
use crate::record::{ReadError, Recording};
use crate::wire::RunPrefix;

/// Why a recording cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The recording, or its config, cannot be read.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// The run planned against a deadline: the searches cannot be repeated.
    #[error(
        "{0}: the run planned against a deadline (no planner.sims): only a run with a simulation budget replays exactly"
    )]
    Deadline(String),
    /// The run's prior cannot be read.
    #[error("the run's prior: {0}")]
    Prior(#[from] SetupError),
    /// Nothing to replay.
    #[error("{0}: no step is recorded")]
    Empty(String),
}

/// The first place where the replay differs from the recording.
#[derive(Clone, Debug, PartialEq)]
pub struct Divergence {
    /// The step (its episode's final digest: the episode's last step).
    pub at: StepKey,
    /// What differs.
    pub what: String,
}

/// What a replay found.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayReport {
    /// Steps replayed (equal to the recording's up to the divergence, if any).
    pub steps: usize,
    /// Episodes whose final digest was checked.
    pub episodes: usize,
    /// The last checked digest.
    pub digest: Option<u64>,
    /// The first divergence.
    pub divergence: Option<Divergence>,
}

/// Replays `recording`.
pub fn replay(recording: &Recording) -> Result<ReplayReport, ReplayError> {
    let file = recording.path.display().to_string();
    let config = recording.config()?;
    if config.planner.sims.is_none() {
        return Err(ReplayError::Deadline(file));
    }
    let run = RecordedRun::of(recording)?;
    if run.actions.is_empty() {
        return Err(ReplayError::Empty(file));
    }
    let setup = RunSetup::new(
        config.clone(),
        RunPrefix::new("replay").expect("a valid prefix"),
    )
    .map_err(ReplayError::Prior)?;
    match config.run.world().clone() {
        World::Otd(d) => replay_on(&setup, d, &run),
        World::Std(d) => replay_on(&setup, d, &run),
    }
}

fn replay_on<D: FactoredPomdp + Sync>(
    setup: &RunSetup,
    domain: D,
    run: &RecordedRun,
) -> Result<ReplayReport, ReplayError> {
    let config = &setup.config;
    let prior = setup.load_prior(&domain)?;
    // As the learner actor updates (online steps, rate and chunks included).
    let settings = config.learner.belief_settings();
    // As the planner actor searches, without its deadline.
    let planner = PomcpConfig {
        keep_subtree: false,
        ..config
            .planner
            .kind
            .config(config.planner.exploration, config.planner.sims, None)
    };
    let (horizon, discount) = (domain.horizon(), domain.discount());
    let mut agent = BaAgent::new(domain, &prior, planner, settings)
        .with_trees(TreeSplit::trees(config.planner.trees));
    let digests: BTreeMap<u32, (u64, bool)> = run
        .episodes
        .iter()
        .map(|e| (e.episode, (e.belief_digest, e.last)))
        .collect();
    let seed = config.run.seed;
    let clock = MonotonicClock::start();
    let mut report = ReplayReport {
        steps: 0,
        episodes: 0,
        digest: None,
        divergence: None,
    };
    let last_episode = run.actions.keys().map(|k| k.0).max().unwrap_or(0);
    // As the learner does: the next episode begins (the states reset) as soon as one ends, and
    // the digest the learner reports is taken after that.
    agent.begin_episode(seed, 0);
    for episode in 0..=last_episode {
        let mut book = EpisodeBook::for_episode(seed, horizon, discount, u64::from(episode));
        loop {
            let ctx = book.context();
            let key = (episode, ctx.step as u32);
            let (Some(recorded), Some(observation)) =
                (run.actions.get(&key), run.observations.get(&key))
            else {
                // The recording ends here (a run stopped mid-episode).
                return Ok(report);
            };
            if recorded.hit_deadline {
                report.divergence = Some(Divergence {
                    at: key,
                    what: "the recorded search stopped at its deadline: not repeatable".into(),
                });
                return Ok(report);
            }
            let (action, _) = agent.act(&ctx, &clock);
            if action as u32 != recorded.action {
                report.divergence = Some(Divergence {
                    at: key,
                    what: format!("action {} recorded, {} replayed", recorded.action, action),
                });
                return Ok(report);
            }
            report.steps += 1;
            let result = StepResult {
                reward: observation.reward,
                terminal: observation.terminal,
                simulations: recorded.simulations,
                missed_deadline: recorded.missed_deadline,
            };
            let Ok(after) = book.record(&result) else {
                return Ok(report);
            };
            match after {
                AfterStep::Learn(ctx) => {
                    let obs = FeatureVec::from_slice(&observation.obs);
                    agent.observe(&ctx, action, &obs, observation.reward);
                }
                AfterStep::Ended(_) => {
                    // The book here is of one episode: whether the run went on is the
                    // recording's word.
                    let Some(&(want, last)) = digests.get(&episode) else {
                        return Ok(report);
                    };
                    if !last {
                        agent.begin_episode(seed, u64::from(episode) + 1);
                    }
                    if let Some(got) = agent.belief_digest() {
                        if want != got {
                            report.divergence = Some(Divergence {
                                at: key,
                                what: format!(
                                    "belief digest after episode {episode}: {want:016x} recorded, {got:016x} replayed"
                                ),
                            });
                            return Ok(report);
                        }
                        report.episodes += 1;
                        report.digest = Some(got);
                    }
                    break;
                }
            }
        }
    }
    Ok(report)
}
