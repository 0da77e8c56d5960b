//! `robrl replay FILE.mcap`: feeds a recording's observations to a fresh learner and planner in
//! this process (the learner actor's [`LearnerCore`] and the planner's [`plan_on`], built from
//! the config the recording carries) and checks that every action and every episode's final
//! belief digest equal the recording's.
//!
//! Where it starts ([`ReplayStart`]):
//! - at the recording's first step, the belief drawn from the prior (the default);
//! - `--from-step E:S`: the steps before `E:S` only rebuild the belief (the recorded action
//!   and observation fed to the learner, no search; every episode ended on the way must still
//!   end in its recorded digest), and the searches are repeated and checked from `E:S` on;
//! - `--snapshot FILE`: the learner restored from one of the run's belief snapshots
//!   (`belief.snap`, `belief.snap.prev` of its output directory), which must be of the
//!   recording's run: its fingerprint that of the recorded config, and the journal records it
//!   covers (their CRC) the recording's first steps. With `--from-step` too, the steps from
//!   the snapshot to `E:S` rebuild the belief.
//!
//! Guarantees: the replay is a pure function of the recording, the start and the run's cached
//! prior (the planner searches with the run's simulation budget, without a deadline, so
//! nothing depends on this machine's speed); it stops at the first divergence and names it (the
//! step, what was recorded, what the replay gave, and whether it was found while rebuilding);
//! a recording without its config ([`ReadError::NoConfig`]), of a run planned against a deadline
//! rather than a budget, with no step, not from the run's first step (a resumed run), with a
//! step missing between recorded ones, a start the recording does not hold, a snapshot that
//! does not read or is of another run, and a recorded action or observation the domain does
//! not have are each a [`ReplayError`] in one line.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use robrl_actors::clock::MonotonicClock;
use robrl_actors::episode::StepResult;
use robrl_actors::learner::prior::PriorEnsemble;
use robrl_actors::learner::{BeliefSets, LearnerCore, plan_on};
use robrl_actors::planner::{Forest, PomcpConfig, TreeSplit};
use robrl_domains::{FactoredPomdp, FeatureVec};

use crate::actors::learner::{check_observation, observation_limits};
use crate::actors::setup::{RunSetup, SetupError};
use crate::config::Config;
use crate::domain::World;
use crate::inspect::{RecordedRun, StepKey};
use crate::record::{ReadError, Recording};
use crate::store::StepRecord;
use crate::store::snapshot;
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
    /// The recording does not start at the run's first step.
    #[error("{file}: the recording starts at episode {} step {}, not at the run's first step (a resumed run is recorded from where it went on): only a recording from the run's start replays", .first.0, .first.1)]
    StartsLate {
        /// The recording.
        file: String,
        /// Its first step.
        first: StepKey,
    },
    /// A step is missing between recorded ones (the recorder lost it).
    #[error("{file}: episode {} step {} is not recorded, but later steps are: the replay cannot go past it", .at.0, .at.1)]
    Gap {
        /// The recording.
        file: String,
        /// The missing step.
        at: StepKey,
    },
    /// `--from-step` names a step the recording does not hold.
    #[error("{file}: --from-step {}:{}: no such step is recorded (the last is {}:{})", .step.0, .step.1, .last.0, .last.1)]
    NoStep {
        /// The recording.
        file: String,
        /// The step asked for.
        step: StepKey,
        /// The recording's last step.
        last: StepKey,
    },
    /// `--from-step` is before the snapshot's step.
    #[error("--from-step {}:{} is before the snapshot's step {}:{}: a snapshot only goes forward", .step.0, .step.1, .snapshot.0, .snapshot.1)]
    BeforeSnapshot {
        /// The step asked for.
        step: StepKey,
        /// Where the snapshot is.
        snapshot: StepKey,
    },
    /// The snapshot does not read, or is not of the recording's run.
    #[error("snapshot {path}: {why}")]
    Snapshot {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// A recorded step the domain cannot take (a damaged or foreign recording).
    #[error("{file}: episode {} step {}: {why}", .at.0, .at.1)]
    BadStep {
        /// The recording.
        file: String,
        /// The step.
        at: StepKey,
        /// What is wrong.
        why: String,
    },
}

/// Where a replay starts (the module doc).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReplayStart {
    /// The first step whose search is repeated and checked; the steps before it only rebuild
    /// the belief. `None`: the first step the learner is at.
    pub from_step: Option<StepKey>,
    /// A belief snapshot of the recorded run to restore the learner from.
    pub snapshot: Option<PathBuf>,
}

/// The first place where the replay differs from the recording.
#[derive(Clone, Debug, PartialEq)]
pub struct Divergence {
    /// The step (its episode's final digest: the episode's last step).
    pub at: StepKey,
    /// What differs.
    pub what: String,
    /// Found while rebuilding the belief (before the start step: no search was repeated).
    pub rebuilding: bool,
}

/// What a replay found.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayReport {
    /// The snapshot's step, when the learner was restored from one.
    pub snapshot: Option<StepKey>,
    /// Steps only learned from, to rebuild the belief at the start step.
    pub rebuilt: usize,
    /// Steps replayed (searched and checked; equal to the recording's up to the divergence).
    pub steps: usize,
    /// Episodes whose final digest was checked.
    pub episodes: usize,
    /// The last checked digest.
    pub digest: Option<u64>,
    /// The first divergence.
    pub divergence: Option<Divergence>,
}

/// Replays `recording` from the recording's first step.
pub fn replay(recording: &Recording) -> Result<ReplayReport, ReplayError> {
    replay_from(recording, &ReplayStart::default())
}

/// Replays `recording` from `start`.
pub fn replay_from(
    recording: &Recording,
    start: &ReplayStart,
) -> Result<ReplayReport, ReplayError> {
    let file = recording.path.display().to_string();
    let config = recording.config()?;
    if config.planner.sims.is_none() {
        return Err(ReplayError::Deadline(file));
    }
    let run = RecordedRun::of(recording)?;
    let (Some((&first, _)), Some((&last, _))) =
        (run.actions.first_key_value(), run.actions.last_key_value())
    else {
        return Err(ReplayError::Empty(file));
    };
    if first != (0, 0) {
        return Err(ReplayError::StartsLate { file, first });
    }
    if let Some(step) = start.from_step
        && !(run.actions.contains_key(&step) && run.observations.contains_key(&step))
    {
        return Err(ReplayError::NoStep { file, step, last });
    }
    let setup = RunSetup::new(
        config.clone(),
        RunPrefix::new("replay").expect("a valid prefix"),
    )
    .map_err(ReplayError::Prior)?;
    let replay = Replay {
        file,
        run: &run,
        last,
        start,
    };
    match config.run.world().clone() {
        World::Otd(d) => replay.on(&setup, d),
        World::Std(d) => replay.on(&setup, d),
    }
}

/// One replay's inputs.
struct Replay<'a> {
    file: String,
    run: &'a RecordedRun,
    /// The recording's last step.
    last: StepKey,
    start: &'a ReplayStart,
}

impl Replay<'_> {
    fn on<D: FactoredPomdp + Sync>(
        &self,
        setup: &RunSetup,
        domain: D,
    ) -> Result<ReplayReport, ReplayError> {
        let config = &setup.config;
        let prior = setup.load_prior(&domain)?;
        let mut core = match &self.start.snapshot {
            None => LearnerCore::new(
                domain.clone(),
                &prior,
                config.learner.belief_settings(),
                config.run.seed,
                config.run.episodes.limit(),
            ),
            Some(path) => self.restore(path, config, domain.clone(), &prior)?,
        };
        let learner_from = key_of(&core);
        let from = self.start.from_step.unwrap_or(learner_from);
        if from < learner_from {
            return Err(ReplayError::BeforeSnapshot {
                step: from,
                snapshot: learner_from,
            });
        }
        if let (Some(path), None) = (&self.start.snapshot, self.start.from_step)
            && !self.run.actions.contains_key(&from)
        {
            return Err(ReplayError::Snapshot {
                path: path.clone(),
                why: format!(
                    "it is at episode {} step {}, past the recording's last step {}:{}: nothing to replay",
                    from.0, from.1, self.last.0, self.last.1
                ),
            });
        }
        // As the planner actor searches (one new tree per step), without its deadline.
        let planner = PomcpConfig {
            keep_subtree: false,
            ..config
                .planner
                .kind
                .config(config.planner.exploration, config.planner.sims, None)
        };
        let mut forest = Forest::new(TreeSplit::trees(config.planner.trees));
        let digests: BTreeMap<u32, u64> = self
            .run
            .episodes
            .iter()
            .map(|e| (e.episode, e.belief_digest))
            .collect();
        let limits = observation_limits(&domain);
        let clock = MonotonicClock::start();
        let mut report = ReplayReport {
            snapshot: self.start.snapshot.as_ref().map(|_| learner_from),
            rebuilt: 0,
            steps: 0,
            episodes: 0,
            digest: None,
            divergence: None,
        };
        while !core.complete() {
            let ctx = core.book().context();
            let key = key_of(&core);
            let (Some(recorded), Some(observation)) =
                (self.run.actions.get(&key), self.run.observations.get(&key))
            else {
                if key < self.last {
                    return Err(ReplayError::Gap {
                        file: self.file.clone(),
                        at: key,
                    });
                }
                // The recording ends here (a run stopped mid-episode).
                break;
            };
            let rebuilding = key < from;
            let diverged = |what: String| Divergence {
                at: key,
                what,
                rebuilding,
            };
            let obs = self.checked(
                &domain,
                &limits,
                key,
                recorded.action,
                &observation.obs,
                observation.reward,
            )?;
            let action = if rebuilding {
                report.rebuilt += 1;
                recorded.action as usize
            } else {
                if recorded.hit_deadline {
                    report.divergence = Some(diverged(
                        "the recorded search stopped at its deadline: not repeatable".into(),
                    ));
                    break;
                }
                let sets = BeliefSets::of(core.belief());
                let (action, _) = plan_on(&mut forest, core.model(), &sets, &ctx, &planner, &clock);
                if action as u32 != recorded.action {
                    report.divergence = Some(diverged(format!(
                        "action {} recorded, {action} replayed",
                        recorded.action
                    )));
                    break;
                }
                report.steps += 1;
                action
            };
            let result = StepResult {
                reward: observation.reward,
                terminal: observation.terminal,
                simulations: recorded.simulations,
                missed_deadline: recorded.missed_deadline,
            };
            let stepped = core
                .step(action, &obs, &result)
                .map_err(|e| ReplayError::BadStep {
                    file: self.file.clone(),
                    at: key,
                    why: e.to_string(),
                })?;
            if stepped.ended.is_none() {
                continue;
            }
            // The learner reports its digest once the next episode began, as here.
            let Some(&want) = digests.get(&key.0) else {
                break;
            };
            let got = core.belief().digest();
            if want != got {
                report.divergence = Some(diverged(format!(
                    "belief digest after episode {}: {want:016x} recorded, {got:016x} replayed",
                    key.0
                )));
                break;
            }
            report.episodes += 1;
            report.digest = Some(got);
        }
        Ok(report)
    }

    /// The learner of `path`'s snapshot, checked to be of the recording's run.
    fn restore<D: FactoredPomdp>(
        &self,
        path: &Path,
        config: &Config,
        domain: D,
        prior: &PriorEnsemble,
    ) -> Result<LearnerCore<D>, ReplayError> {
        let refused = |why: String| ReplayError::Snapshot {
            path: path.to_path_buf(),
            why,
        };
        let bytes = std::fs::read(path).map_err(|e| refused(e.to_string()))?;
        let snap = snapshot::decode(&bytes)
            .map_err(|damage| refused(format!("{damage} at byte {}", damage.offset())))?;
        let fingerprint = crate::config::fingerprint::belief_fingerprint(config)
            .map_err(|e| refused(format!("the recorded config: {e}")))?;
        snap.fits(fingerprint, &self.journal())
            .map_err(|misfit| refused(format!("not of this recording's run: {misfit}")))?;
        LearnerCore::restore(
            domain,
            prior,
            config.learner.belief_settings(),
            config.run.seed,
            config.run.episodes.limit(),
            &snap.image,
        )
        .map_err(|e| refused(e.to_string()))
    }

    /// The journal the run's learner wrote, from the recorded actions and observations (what a
    /// snapshot's journal CRC covers).
    fn journal(&self) -> Vec<StepRecord> {
        self.run
            .actions
            .iter()
            .map_while(|(key, action)| {
                let obs = self.run.observations.get(key)?;
                Some(StepRecord::of(action, obs))
            })
            .collect()
    }

    /// The recorded step as the domain's: its action one of the domain's, its observation as
    /// the learner actor checks one ([`check_observation`] against the domain's `limits`).
    fn checked<D: FactoredPomdp>(
        &self,
        domain: &D,
        limits: &[u16],
        at: StepKey,
        action: u32,
        obs: &[u16],
        reward: f64,
    ) -> Result<FeatureVec, ReplayError> {
        let bad = |why: String| ReplayError::BadStep {
            file: self.file.clone(),
            at,
            why,
        };
        if action as usize >= domain.num_actions() {
            return Err(bad(format!(
                "action {action} recorded, the domain has {}",
                domain.num_actions()
            )));
        }
        check_observation(obs, reward, limits)
            .map_err(|e| bad(format!("the recorded observation: {e}")))?;
        Ok(FeatureVec::from_slice(obs))
    }
}

/// The step `core` awaits, as the wire numbers it.
fn key_of<D: FactoredPomdp>(core: &LearnerCore<D>) -> StepKey {
    let at = core.cursor();
    (at.episode as u32, at.step as u32)
}
