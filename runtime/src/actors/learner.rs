//! The learner actor: journals every real step, feeds it to the run's [`LearnerCore`] (the
//! belief and the episodes' bookkeeping), publishes the belief as a weight arena for the
//! planner, asks for the next step, and writes the results of the finished episodes at every
//! episode end (`complete: true` after the last), with the belief's digest.
//!
//! Guarantees:
//! - The episode loop is the one of `robrl experiment`: the [`LearnerCore`] that
//!   [`robrl_actors::agent::run_episode`] drives too (same seeds, same update rule, same end
//!   of episode, no update after an episode's last step), so both give the same returns for
//!   the same seed and budget. This adapter adds only the journal, the messages, the timings
//!   and the results files.
//! - A step is journaled ([`crate::store::journal`], synced) before the belief changes. A restarted
//!   learner replays the journal into the same belief, in slices of at most [`REPLAY_SLICE`]
//!   so that its heartbeats go on however long the journal ([`Flow::Busy`]; what arrives
//!   meanwhile is handed over after the replay), and asks again for the step it was at;
//!   the planner answers a repeated request with the action already chosen and the controller
//!   never executes a step twice, so no action is repeated and no step is lost (the world's
//!   last observation reaches the new learner as a history sample).
//! - An observation of the wrong shape or out of range is rejected (logged and counted),
//!   never learned from.
//! - The belief's sets live in the run's two shared slots
//!   ([`crate::transport::shared_sets`]): each update writes the other slot in place, and
//!   publishing a belief sends its particle table and the slot's name and generation in the
//!   loaned belief sample ([`LearnerJob::Request`]), no weights copied. Without the slots (a
//!   full `/dev/shm`) the sets are laid out straight into the sample instead. The plan request
//!   follows, stamped once the belief is out.
//! - Liveness: a step whose action or observation is overdue is asked for again
//!   ([`super::rerequest`]: the plan request repeated and a [`StepRequest`] that perception and
//!   the controller answer from their saved state), with backoff, each ask logged ("step k:
//!   no observation for N s, asking again"), reported on `status` and counted
//!   ([`LearnerActor::re_requests`]), so a lost message never freezes the run and a stall shows.

use std::path::PathBuf;
use std::time::Duration;

use robrl_actors::episode::StepResult;
use robrl_actors::learner::online::{LearnerCore, StepReport};
use robrl_actors::learner::prior::PriorEnsemble;
use robrl_domains::{FactoredPomdp, FeatureVec};

use super::belief_arena::BeliefLayout;
use super::io::{Input, Loan, Msg, Outbox, Time};
use super::rerequest::StepWatch;
use super::setup::RunSetup;
use super::shell::{ActorCore, ActorError, Flow};
use super::snapshots::SnapshotKeeper;
use super::timing::{StepTiming, TimingSummary};
use crate::logging::progress::{Throttle, line as progress_line};
use crate::results::{ExperimentResults, RunResult};
use crate::store::{Journal, StepRecord};
use crate::transport::shared_sets::SlotWriter;
use crate::wire::{ActionMsg, EpisodeDone, Observation, PlanRequest, Status, StepRequest, Stream};
use crate::wire::{Actor, RunPrefix};

/// What the learner does in its outbox's order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LearnerJob {
    /// Lays the belief of the step awaited out into the loaned belief sample, then asks the
    /// planner for the step's action.
    Request,
    /// Writes the results of the episodes finished so far (after an episode's summary is
    /// out, after a replay, and at the end of the run).
    WriteResults,
}

/// Why an observation is not learned from.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ObservationError {
    /// Another number of features than the domain's.
    #[error("{found} features, expected {expected}")]
    Features {
        /// Found.
        found: usize,
        /// The domain's.
        expected: usize,
    },
    /// A feature out of its range.
    #[error("feature {index} is {value}, must be below {limit}")]
    Range {
        /// The feature.
        index: usize,
        /// Its value.
        value: u16,
        /// Its cardinality.
        limit: u16,
    },
    /// A reward that is not a number.
    #[error("reward {0} is not finite")]
    Reward(f64),
}

/// The cardinalities of `domain`'s observation features: the `limits` of [`check_observation`].
pub fn observation_limits<D: FactoredPomdp>(domain: &D) -> Vec<u16> {
    domain.obs_schema().iter().map(|f| f.cardinality).collect()
}

/// Whether `obs` and `reward` are an observation of a domain whose features have the
/// cardinalities `limits`: as many features, each below its limit, a finite reward. The one
/// check of the learner actor's inputs and of `robrl replay`'s recorded steps.
pub fn check_observation(obs: &[u16], reward: f64, limits: &[u16]) -> Result<(), ObservationError> {
    if obs.len() != limits.len() {
        return Err(ObservationError::Features {
            found: obs.len(),
            expected: limits.len(),
        });
    }
    if let Some((index, (&value, &limit))) = obs
        .iter()
        .zip(limits)
        .enumerate()
        .find(|(_, (v, limit))| **v >= **limit)
    {
        return Err(ObservationError::Range {
            index,
            value,
            limit,
        });
    }
    if !reward.is_finite() {
        return Err(ObservationError::Reward(reward));
    }
    Ok(())
}

/// What the results file says of the run besides its returns.
#[derive(Clone, Debug)]
struct ResultsMeta {
    domain: String,
    truth: Vec<u32>,
    config: serde_json::Value,
}

/// The longest stretch of journal replay between two heartbeats of the shell.
pub const REPLAY_SLICE: Duration = Duration::from_millis(100);

/// The learner actor.
#[derive(Debug)]
pub struct LearnerActor<D: FactoredPomdp> {
    core: LearnerCore<D>,
    horizon: usize,
    obs_limits: Vec<u16>,
    run: u64,
    seed: u64,
    journal: Journal,
    /// Journal records still to replay (at start, in slices of [`REPLAY_SLICE`]): those after
    /// the snapshot restored, if one was.
    replay: std::collections::VecDeque<StepRecord>,
    /// The belief snapshots.
    snapshots: SnapshotKeeper,
    /// Records replayed so far.
    replayed: usize,
    /// The journal replay began and is not done: inputs are deferred, nothing is asked for.
    replaying: bool,
    /// When the replay's progress is logged (from its first slice on).
    replay_progress: Option<Throttle>,
    /// Messages that came during the replay, handed over once it is done.
    deferred: Vec<Msg>,
    action: Option<ActionMsg>,
    pending_obs: Option<Observation>,
    request_sent: Option<Duration>,
    /// The timing of the step just learned, until its belief is published.
    unpublished: Option<StepTiming>,
    timings: std::collections::VecDeque<StepTiming>,
    rejected: u64,
    last_digest: u32,
    /// The step awaited, and when to ask for it again.
    watch: StepWatch,
    out: PathBuf,
    meta: ResultsMeta,
}

impl<D: FactoredPomdp> LearnerActor<D> {
    /// The learner of `setup`'s run on `domain`'s structure (its truth is never read); opens
    /// the run's journal, whose records are replayed at start.
    pub fn new(setup: &RunSetup, domain: D, prior: &PriorEnsemble) -> Result<Self, ActorError> {
        let cfg = &setup.config;
        let settings = cfg.learner.belief_settings();
        std::fs::create_dir_all(setup.out()).map_err(|source| ActorError::Io {
            path: setup.out().to_path_buf(),
            source,
        })?;
        let fingerprint = journal_fingerprint(setup)?;
        let (journal, records, torn) =
            Journal::open(&setup.out().join("journal.bin"), fingerprint)?;
        if torn {
            tracing::warn!("the journal had a torn last record: cut off");
        }
        let earlier = earlier_timings(setup.out(), &records);
        let mut snapshots = SnapshotKeeper::new(
            setup.out(),
            fingerprint,
            cfg.learner.snapshot_every,
            &records,
        );
        let (seed, episodes) = (cfg.run.seed, cfg.run.episodes.limit());
        let restored = snapshots.restore(&records, |image| {
            LearnerCore::restore(
                domain.clone(),
                prior,
                settings.clone(),
                seed,
                episodes,
                image,
            )
        });
        let (mut core, covered) = match restored {
            Some(restored) => restored,
            None => (
                LearnerCore::new(domain.clone(), prior, settings.clone(), seed, episodes),
                0,
            ),
        };
        share_sets(&mut core, &setup.prefix);
        let replay: std::collections::VecDeque<StepRecord> =
            records.into_iter().skip(covered).collect();
        snapshots.pending(replay.len() as u64);
        let config = serde_json::json!({
            "runtime": "robrl up",
            "prior": setup.prior_path(&domain).display().to_string(),
            "prior_training": crate::results::prior_training_json(&cfg.learner.prior),
            "attempts_per_particle": cfg.learner.attempts_per_particle,
            "learning_rate": crate::results::f32_setting(settings.learning_rate),
            "sgd_steps": settings.sgd_steps,
            "update_chunks": settings.update_chunks,
            "runs": 1,
            "episodes": cfg.run.episodes,
            "sims": cfg.planner.sims,
            "exploration": cfg.planner.exploration,
            "trees": cfg.planner.trees,
            "particles": cfg.learner.particles,
            "seed": cfg.run.seed,
            "deadline_ms": cfg.planner.deadline.as_millis() as u64,
            "horizon": domain.horizon(),
            "discount": domain.discount(),
        });
        let meta = ResultsMeta {
            domain: domain.name().to_owned(),
            truth: cfg.run.truth.clone(),
            config,
        };
        Ok(Self {
            horizon: domain.horizon(),
            obs_limits: observation_limits(&domain),
            core,
            run: setup.run,
            seed: cfg.run.seed,
            journal,
            replay,
            snapshots,
            replayed: 0,
            replaying: false,
            replay_progress: None,
            deferred: Vec::new(),
            action: None,
            pending_obs: None,
            request_sent: None,
            unpublished: None,
            timings: earlier.into(),
            rejected: 0,
            last_digest: 0,
            watch: StepWatch::new(cfg.planner.deadline),
            out: setup.out().to_path_buf(),
            meta,
        })
    }

    /// The run's learner core (belief, cursor, returns).
    pub fn core(&self) -> &LearnerCore<D> {
        &self.core
    }

    /// Waits for the belief snapshot being written, if any; returns the snapshots written.
    pub fn settle_snapshots(&mut self) -> u64 {
        self.snapshots.settle();
        self.snapshots.written()
    }

    /// Journal records replayed at start (those after the snapshot restored, if one was).
    pub fn replayed(&self) -> usize {
        self.replayed
    }

    /// Observations rejected so far.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// Times a step's action or observation was asked for again (see [`super::rerequest`]).
    pub fn re_requests(&self) -> u64 {
        self.watch.asked()
    }

    /// The step awaited, as the wire numbers it.
    fn at(&self) -> (u32, u32) {
        let at = self.core.cursor();
        (at.episode as u32, at.step as u32)
    }

    /// Feeds one journaled step to the core (its log lines carry the step's episode and step).
    fn learn(&mut self, record: &StepRecord) -> Result<StepReport, ActorError> {
        if self.core.belief().sets().shared().is_some() {
            // The update writes the slot a snapshot image may still be reading: let it finish
            // (long done in a normal step), so the update never has to leave the slots.
            self.snapshots.settle();
        }
        let _step =
            tracing::info_span!("step", episode = record.episode, step = record.step).entered();
        let report = self.core.step(
            record.action as usize,
            &FeatureVec::from_slice(&record.obs),
            &StepResult {
                reward: record.reward,
                terminal: record.terminal,
                simulations: record.simulations,
                missed_deadline: record.missed_deadline,
            },
        )?;
        if let Some(stats) = &report.update
            && (stats.fallback_resampled || stats.fallback_unmatched)
        {
            tracing::warn!(
                episode = record.episode,
                step = record.step,
                accepted = stats.accepted,
                attempts = stats.attempts,
                "belief update hit its attempt cap: fallback used"
            );
        }
        Ok(report)
    }

    fn valid(&self, obs: &Observation) -> Result<(), ObservationError> {
        check_observation(&obs.obs, obs.reward, &self.obs_limits)
    }

    /// The step completes with `action` and `obs`: journal, learn, go on.
    fn complete(
        &mut self,
        action: ActionMsg,
        obs: Observation,
        time: &dyn Time,
        out: &mut Outbox<LearnerJob>,
    ) -> Result<Flow, ActorError> {
        let record = StepRecord::of(&action, &obs);
        let received = time.now();
        let loop_us = self
            .request_sent
            .map_or(0, |s| received.saturating_sub(s).as_micros() as u64);
        self.watch.settled();
        self.journal.append(&record)?;
        self.snapshots.journaled(&record);
        let journaled = time.now();
        let report = self.learn(&record)?;
        if self.snapshots.due(report.ended.is_some()) {
            self.snapshots.take(self.core.image());
        }
        let update_us = match report.update {
            Some(_) => time.now().saturating_sub(journaled).as_micros() as u64,
            None => 0,
        };
        let timing = StepTiming {
            episode: record.episode,
            step: record.step,
            simulations: action.simulations,
            hit_deadline: action.hit_deadline,
            missed_deadline: action.missed_deadline,
            planning_us: action.planning_us,
            handoff_ns: action.handoff_ns,
            loop_us,
            overhead_us: loop_us.saturating_sub(action.planning_us),
            journal_us: journaled.saturating_sub(received).as_micros() as u64,
            update_us,
            publish_us: 0,
        };
        // The results of the finished episodes are on disk before the episode is reported, so
        // a kill in between never leaves results.json an episode behind the status line.
        if report.ended.is_some() {
            out.then(LearnerJob::WriteResults);
        }
        if let Some(summary) = report.ended {
            out.send(EpisodeDone {
                run: self.run,
                episode: summary.episode as u32,
                steps: summary.steps,
                ret: summary.ret,
                simulations: summary.simulations,
                deadline_misses: summary.deadline_misses,
                last: summary.last,
                belief_digest: self.core.belief().digest(),
            });
        }
        if self.core.complete() {
            self.keep_timing(timing);
            return Ok(Flow::Done);
        }
        self.unpublished = Some(timing);
        out.then(LearnerJob::Request);
        Ok(Flow::Continue)
    }

    /// Publishes the belief of the step awaited into `loan` and queues its plan request.
    fn request(
        &mut self,
        loan: &mut dyn Loan,
        time: &dyn Time,
        out: &mut Outbox<LearnerJob>,
    ) -> Result<(), ActorError> {
        let (episode, step) = self.at();
        let started = time.now();
        let header = {
            let layout = BeliefLayout::of(self.core.belief());
            loan.belief(&layout.input(self.run, episode, step))?
        };
        let published = time.now();
        self.last_digest = header.digest;
        if let Some(mut timing) = self.unpublished.take() {
            timing.publish_us = published.saturating_sub(started).as_micros() as u64;
            self.keep_timing(timing);
        }
        // Stamped before the send: once it is out, the planner may take this core at once.
        self.request_sent = Some(published);
        let request = PlanRequest {
            run: self.run,
            episode,
            step,
            steps_left: self.horizon.saturating_sub(step as usize) as u32,
            belief_sent_ns: time.wall_ns(),
        };
        self.watch.requested(request.clone(), published);
        if self.action.is_some() {
            self.watch.action_arrived(published);
        }
        out.send(request);
        Ok(())
    }

    /// Asks again for the step awaited once it is overdue (see [`super::rerequest`]).
    fn ask_again(
        &mut self,
        time: &dyn Time,
        out: &mut Outbox<LearnerJob>,
    ) -> Result<Flow, ActorError> {
        let Some(ask) = self.watch.due(time.now()) else {
            return Ok(Flow::Continue);
        };
        let (episode, step) = (ask.request.episode, ask.request.step);
        let text = format!(
            "episode {episode} step {step}: no {} for {:.1} s, asking again",
            ask.missing.noun(),
            ask.waited.as_secs_f64()
        );
        tracing::warn!(asked = self.watch.asked(), "{text}");
        out.send(Status {
            actor: Actor::Learner,
            text,
        });
        out.send(ask.request);
        out.send(StepRequest {
            run: self.run,
            episode,
            step,
        });
        Ok(Flow::Continue)
    }

    /// Keeps `timing`, and only the last [`TIMINGS_KEPT`] steps' (a lifelong run's timings
    /// stay a bounded file written at every episode end).
    fn keep_timing(&mut self, timing: StepTiming) {
        if self.timings.len() == TIMINGS_KEPT {
            self.timings.pop_front();
        }
        self.timings.push_back(timing);
    }

    /// Writes the results of the episodes finished so far: `results.json` (the schema of
    /// `robrl experiment`, plus `"belief_digest"` of the belief now and `"complete"`, true once
    /// every episode is in) and `timings.json`, each atomically (temp file, fsync, rename,
    /// directory fsync). The one place the learner writes results: at every episode end, when
    /// a replay ends, and when the run is complete, so a stop or a crash always leaves the
    /// results of the finished episodes.
    fn write_results(&mut self) -> Result<(), ActorError> {
        if self.core.complete() {
            self.snapshots.settle();
        }
        if self.core.returns().is_empty() {
            return Ok(());
        }
        let meta = self.meta.clone();
        let digest = self.core.belief().digest_hex();
        let mut results = ExperimentResults::from_runs(
            meta.domain,
            "factored",
            meta.truth,
            meta.config,
            vec![RunResult {
                seed: self.seed,
                returns: self.core.returns().to_vec(),
                belief_digest: Some(digest.clone()),
            }],
        )?;
        results.belief_digest = Some(digest);
        results.complete = Some(self.core.complete());
        results.write_json(self.out.join("results.json"))?;
        // The step just learned is timed but its belief not yet published: in, as it stands.
        let steps: Vec<StepTiming> = self
            .timings
            .iter()
            .chain(&self.unpublished)
            .cloned()
            .collect();
        let timings = serde_json::to_vec(&serde_json::json!({
            "summary": TimingSummary::of(&steps),
            "kept": TIMINGS_KEPT,
            "steps": &steps,
        }))
        .map_err(ActorError::Timings)?;
        crate::store::write_atomic(&self.out.join("timings.json"), "json", |tmp| {
            let mut file = std::fs::File::create(tmp)?;
            std::io::Write::write_all(&mut file, &timings)?;
            file.sync_all()
        })?;
        // The episode count and the last return: a line of bounded length in a lifelong run
        // (the returns are in results.json; debug lists them all).
        let returns = self.core.returns();
        tracing::info!(
            episodes = returns.len(),
            last_return = returns.last().copied().unwrap_or(f64::NAN),
            complete = self.core.complete(),
            "results written"
        );
        tracing::debug!(?returns, "returns so far");
        Ok(())
    }
}

/// Steps whose timings `timings.json` holds: the last 5,000 (250 episodes of 20 steps, about
/// 1 MB), so the file written at every episode end stays bounded however long the run.
pub const TIMINGS_KEPT: usize = 5_000;

/// The step timings an earlier start of this run wrote to `timings.json` for steps the journal
/// still holds (a rewound episode's are dropped: it runs again and is timed again), so the file
/// covers every journaled step however many starts the run took. A missing or unreadable file
/// gives none: timings are figures, never a reason to refuse a start.
/// Moves the belief's sets into the run's two shared slots, where the planner reads them and
/// every update writes the other one; if the slots cannot be had (a full `/dev/shm`, say) the
/// sets stay on the learner's heap and each belief is published with its sets inline.
fn share_sets<D: FactoredPomdp>(core: &mut LearnerCore<D>, prefix: &RunPrefix) {
    let belief = core.belief();
    let floats = belief.particles().len() * belief.sets().layout().stride();
    let slots = (
        SlotWriter::open(prefix, 0, floats),
        SlotWriter::open(prefix, 1, floats),
    );
    let adopted = match slots {
        (Ok(current), Ok(spare)) => core
            .adopt_memory(Box::new(current), Box::new(spare))
            .map_err(|e| e.to_string()),
        (Err(e), _) | (_, Err(e)) => Err(e.to_string()),
    };
    if let Err(error) = adopted {
        tracing::warn!(%error, "the belief's sets stay on the learner's heap and are published inline");
    }
}

fn earlier_timings(out: &std::path::Path, records: &[StepRecord]) -> Vec<StepTiming> {
    #[derive(serde::Deserialize)]
    struct Written {
        steps: Vec<StepTiming>,
    }
    let journaled: std::collections::BTreeSet<(u32, u32)> =
        records.iter().map(|r| (r.episode, r.step)).collect();
    std::fs::read(out.join("timings.json"))
        .ok()
        .and_then(|bytes| serde_json::from_slice::<Written>(&bytes).ok())
        .map(|w| {
            let mut steps: Vec<StepTiming> = w
                .steps
                .into_iter()
                .filter(|t| journaled.contains(&(t.episode, t.step)))
                .collect();
            let excess = steps.len().saturating_sub(TIMINGS_KEPT);
            steps.drain(..excess);
            steps
        })
        .unwrap_or_default()
}

/// The journal belongs to the config keys that decide the belief
/// ([`crate::config::fingerprint`]), not to the run prefix: a later `robrl up` of the same
/// config resumes or continues it.
fn journal_fingerprint(setup: &RunSetup) -> Result<u64, ActorError> {
    Ok(crate::config::fingerprint::belief_fingerprint(
        &setup.config,
    )?)
}

impl<D: FactoredPomdp, B> ActorCore<B> for LearnerActor<D> {
    type Job = LearnerJob;

    fn actor(&self) -> Actor {
        Actor::Learner
    }

    fn run(&self) -> u64 {
        self.run
    }

    fn subscriptions(&self) -> &'static [Stream] {
        &[Stream::Action, Stream::Observation]
    }

    /// Starts the replay of the journal (in slices, see [`Self::on_tick`]), or asks for the
    /// first step of a new run.
    fn start(&mut self, _: &dyn Time, out: &mut Outbox<LearnerJob>) -> Result<Flow, ActorError> {
        if self.replay.is_empty() && self.core.complete() {
            tracing::info!("the snapshot holds the complete run");
            out.then(LearnerJob::WriteResults);
            return Ok(Flow::Done);
        }
        if self.replay.is_empty() {
            out.then(LearnerJob::Request);
            return Ok(Flow::Continue);
        }
        self.replaying = true;
        Ok(Flow::Busy)
    }

    /// Replays journal records for at most [`REPLAY_SLICE`] (the shell beats between slices),
    /// then asks for the step the journal ends at (or, when it holds the whole run, writes the
    /// results and is done) and hands over what arrived meanwhile.
    fn on_tick(
        &mut self,
        time: &dyn Time,
        out: &mut Outbox<LearnerJob>,
    ) -> Result<Flow, ActorError> {
        if !self.replaying {
            return self.ask_again(time, out);
        }
        let began = time.now();
        while let Some(record) = self.replay.pop_front() {
            let at = self.core.cursor();
            if (u64::from(record.episode), u64::from(record.step)) != (at.episode, at.step) {
                return Err(ActorError::JournalOrder {
                    found_episode: record.episode,
                    found_step: record.step,
                    episode: at.episode,
                    step: at.step,
                });
            }
            self.learn(&record)?;
            self.replayed += 1;
            let total = (self.replayed + self.replay.len()) as u64;
            let progress = self
                .replay_progress
                .get_or_insert_with(|| Throttle::new(total, began));
            if let Some(report) = progress.advance(time.now(), self.replayed as u64) {
                tracing::info!("{}", progress_line("journal replay", "steps", report));
            }
            if self.core.complete() {
                tracing::info!("the journal holds the complete run");
                self.replay.clear();
                if self.snapshots.due(true) {
                    self.snapshots.take(self.core.image());
                }
                self.replaying = false;
                out.then(LearnerJob::WriteResults);
                return Ok(Flow::Done);
            }
            // A slice that runs out with records left yields; one that ends with the last
            // record goes on to ask for the next step (yielding there would leave nothing to
            // finish the replay: the freeze of a restart whose last update is slow).
            if !self.replay.is_empty() && time.now().saturating_sub(began) >= REPLAY_SLICE {
                return Ok(Flow::Busy);
            }
        }
        self.replaying = false;
        let at = self.core.cursor();
        tracing::info!(
            steps = self.replayed,
            episode = at.episode,
            step = at.step,
            "belief rebuilt from the journal"
        );
        if self.snapshots.due(false) {
            self.snapshots.take(self.core.image());
        }
        out.then(LearnerJob::WriteResults);
        out.then(LearnerJob::Request);
        for msg in std::mem::take(&mut self.deferred) {
            ActorCore::<B>::on_input(self, Input::Message(msg), time, out)?;
        }
        ActorCore::<B>::after_inputs(self, time, out)
    }

    /// Keeps the last action and the last valid observation of the step awaited.
    fn on_input(
        &mut self,
        input: Input<'_, B>,
        time: &dyn Time,
        _: &mut Outbox<LearnerJob>,
    ) -> Result<(), ActorError> {
        if self.replaying {
            if let Input::Message(msg) = input {
                self.deferred.push(msg);
            }
            return Ok(());
        }
        let at = self.at();
        match input {
            Input::Message(Msg::ActionMsg(a)) if (a.episode, a.step) == at => {
                self.watch.action_arrived(time.now());
                self.action = Some(a);
            }
            Input::Message(Msg::Observation(obs)) if (obs.episode, obs.step) == at => {
                match self.valid(&obs) {
                    Ok(()) => self.pending_obs = Some(obs),
                    Err(why) => {
                        self.rejected += 1;
                        tracing::warn!(%why, rejected = self.rejected, "rejected an observation");
                    }
                }
            }
            _ => {}
        }
        Ok(())
    }

    fn after_inputs(
        &mut self,
        time: &dyn Time,
        out: &mut Outbox<LearnerJob>,
    ) -> Result<Flow, ActorError> {
        if self.action.is_some()
            && let Some(obs) = self.pending_obs.take()
            && let Some(action) = self.action.take()
        {
            return self.complete(action, obs, time, out);
        }
        Ok(Flow::Continue)
    }

    fn perform(
        &mut self,
        job: LearnerJob,
        loan: &mut dyn Loan,
        time: &dyn Time,
        out: &mut Outbox<LearnerJob>,
    ) -> Result<(), ActorError> {
        match job {
            LearnerJob::Request => self.request(loan, time, out),
            LearnerJob::WriteResults => self.write_results(),
        }
    }
}

#[cfg(test)]
#[path = "learner_tests.rs"]
mod tests;
