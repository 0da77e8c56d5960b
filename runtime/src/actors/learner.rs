//! The learner actor: journals every real step, updates the belief (rejection sampling with an
//! SGD step per accepted particle), publishes it as a weight arena for the planner, asks for
//! the next step, and writes the run's results at the end.
//!
//! Guarantees:
//! - The episode loop is the one of `robrl experiment` ([`robrl_actors::agent::run_episode`]):
//!   same seeds, same update rule, same end of episode (terminal or the horizon, and no update
//!   after the last step), so both give the same returns for the same seed and budget.
//! - A step is journaled ([`crate::store::journal`], synced) before the belief changes. A restarted
//!   learner replays the journal into the same belief and asks again for the step it was at;
//!   the planner answers a repeated request with the action already chosen and the controller
//!   never executes a step twice, so no action is repeated and no step is lost (the world's
//!   last observation reaches the new learner as a history sample).
//! - An observation of the wrong shape or out of range is rejected (logged and counted),
//!   never learned from.

use std::path::PathBuf;
use std::time::Instant;

use robrl_actors::agent::StepContext;
use robrl_actors::learner::agent::BeliefTracker;
use robrl_actors::learner::prior::PriorEnsemble;
use robrl_actors::learner::{BeliefSets, BeliefSettings};
use robrl_domains::{FactoredPomdp, FeatureVec, discounted_return};

use super::setup::RunSetup;
use super::shell::{ActorCore, ActorError, Flow};
use super::timing::{StepTiming, TimingSummary, wall_ns};
use crate::results::{ExperimentResults, RunResult};
use crate::store::{Journal, StepRecord};
use crate::transport::{Transport, Wake};
use crate::wire::Actor;
use crate::wire::{ActionMsg, ArenaInput, EpisodeDone, Observation, PlanRequest, Stream};

/// What applying one step did.
#[derive(Debug)]
struct Applied {
    /// The episode it ended, if it ended one.
    done: Option<EpisodeDone>,
    /// The run is complete.
    complete: bool,
    /// Belief update time, microseconds (0 when the step ended the episode).
    update_us: u64,
}

/// Where the loop is: the step whose action and observation are awaited.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Cursor {
    episode: u64,
    step: u64,
}

/// The learner actor.
#[derive(Debug)]
pub struct LearnerActor<D: FactoredPomdp> {
    tracker: BeliefTracker<D>,
    horizon: usize,
    discount: f64,
    obs_limits: Vec<u16>,
    run: u64,
    seed: u64,
    episodes: u64,
    journal: Journal,
    replay: Vec<StepRecord>,
    at: Cursor,
    action: Option<ActionMsg>,
    pending_obs: Option<Observation>,
    rewards: Vec<f64>,
    episode_sims: u64,
    episode_misses: u32,
    returns: Vec<f64>,
    request_sent: Option<Instant>,
    timings: Vec<StepTiming>,
    rejected: u64,
    last_digest: u32,
    out: PathBuf,
    results_meta: (String, Vec<u32>, serde_json::Value),
}

impl<D: FactoredPomdp> LearnerActor<D> {
    /// The learner of `setup`'s run on `domain`'s structure (its truth is never read); opens
    /// the run's journal, whose records are replayed at start.
    pub fn new(setup: &RunSetup, domain: D, prior: &PriorEnsemble) -> Result<Self, ActorError> {
        let cfg = &setup.config;
        let settings = BeliefSettings {
            particles: cfg.learner.particles,
            attempts_per_particle: cfg.learner.attempts_per_particle,
            ..BeliefSettings::default()
        };
        std::fs::create_dir_all(setup.out()).map_err(|source| ActorError::Io {
            path: setup.out().to_path_buf(),
            source,
        })?;
        let (journal, replay, torn) =
            Journal::open(&setup.out().join("journal.bin"), journal_fingerprint(setup))?;
        if torn {
            tracing::warn!("the journal had a torn last record: cut off");
        }
        let config = serde_json::json!({
            "runtime": "robrl up",
            "prior": setup.prior_path(&domain).display().to_string(),
            "prior_training": &cfg.learner.prior,
            "attempts_per_particle": cfg.learner.attempts_per_particle,
            "learning_rate": settings.learning_rate,
            "runs": 1,
            "episodes": cfg.run.episodes,
            "sims": cfg.planner.sims,
            "exploration": cfg.planner.exploration,
            "particles": cfg.learner.particles,
            "seed": cfg.run.seed,
            "deadline_ms": cfg.planner.deadline.as_millis() as u64,
            "horizon": domain.horizon(),
            "discount": domain.discount(),
        });
        let meta = (domain.name().to_owned(), cfg.run.truth.clone(), config);
        Ok(Self {
            horizon: domain.horizon(),
            discount: domain.discount(),
            obs_limits: domain.obs_schema().iter().map(|f| f.cardinality).collect(),
            tracker: BeliefTracker::new(domain, prior, settings),
            run: setup.run,
            seed: cfg.run.seed,
            episodes: cfg.run.episodes,
            journal,
            replay,
            at: Cursor {
                episode: 0,
                step: 0,
            },
            action: None,
            pending_obs: None,
            rewards: Vec::new(),
            episode_sims: 0,
            episode_misses: 0,
            returns: Vec::new(),
            request_sent: None,
            timings: Vec::new(),
            rejected: 0,
            last_digest: 0,
            out: setup.out().to_path_buf(),
            results_meta: meta,
        })
    }

    /// Applies one journaled step.
    fn apply(&mut self, record: &StepRecord) -> Applied {
        self.rewards.push(record.reward);
        self.episode_sims += record.simulations;
        self.episode_misses += u32::from(record.missed_deadline);
        let step = u64::from(record.step);
        if record.terminal || step as usize + 1 == self.horizon {
            let ret = discounted_return(&self.rewards, self.discount);
            self.returns.push(ret);
            let done = EpisodeDone {
                run: self.run,
                episode: record.episode,
                steps: self.rewards.len() as u32,
                ret,
                simulations: self.episode_sims,
                deadline_misses: self.episode_misses,
                last: self.at.episode + 1 >= self.episodes,
            };
            self.rewards.clear();
            self.episode_sims = 0;
            self.episode_misses = 0;
            let complete = done.last;
            if !complete {
                self.at = Cursor {
                    episode: self.at.episode + 1,
                    step: 0,
                };
                self.tracker.begin_episode(self.seed, self.at.episode);
            }
            return Applied {
                done: Some(done),
                complete,
                update_us: 0,
            };
        }
        let ctx = StepContext {
            run_seed: self.seed,
            episode: self.at.episode,
            step,
            steps_left: self.horizon - step as usize,
        };
        let obs = FeatureVec::from_slice(&record.obs);
        let started = Instant::now();
        let stats = self
            .tracker
            .observe(&ctx, record.action as usize, &obs, record.reward);
        let update_us = started.elapsed().as_micros() as u64;
        if stats.fallback_resampled || stats.fallback_unmatched {
            tracing::warn!(
                episode = record.episode,
                step = record.step,
                accepted = stats.accepted,
                attempts = stats.attempts,
                "belief update hit its attempt cap: fallback used"
            );
        }
        self.at.step += 1;
        Applied {
            done: None,
            complete: false,
            update_us,
        }
    }

    /// Publishes the belief of the current step and asks the planner for its action; returns
    /// the microseconds the arena took to lay out and publish.
    fn request<T: Transport>(&mut self, t: &mut T) -> Result<u64, ActorError> {
        let belief = self
            .tracker
            .belief()
            .ok_or_else(|| ActorError::core("no belief before the first episode"))?;
        let sets = BeliefSets::of(belief);
        let nets: Vec<&[f32]> = sets
            .sets
            .iter()
            .flat_map(|s| [s.transition.params(), s.observation.params()])
            .collect();
        let state_len = sets.states.first().map_or(0, FeatureVec::len);
        let states: Vec<u16> = sets
            .states
            .iter()
            .flat_map(|s| s.as_slice().iter().copied())
            .collect();
        let input = ArenaInput {
            run: self.run,
            episode: self.at.episode as u32,
            step: self.at.step as u32,
            nets_per_set: 2,
            nets: &nets,
            particle_sets: &sets.particle_sets,
            state_len,
            states: &states,
        };
        let started = Instant::now();
        let header = t.publish_belief(&input)?;
        let publish_us = started.elapsed().as_micros() as u64;
        self.last_digest = header.digest;
        // Stamped before the send: once it is out, the planner may take this core at once.
        self.request_sent = Some(Instant::now());
        t.send(&PlanRequest {
            run: self.run,
            episode: self.at.episode as u32,
            step: self.at.step as u32,
            steps_left: (self.horizon - self.at.step as usize) as u32,
            belief_sent_ns: wall_ns(),
        })?;
        Ok(publish_us)
    }

    fn valid(&self, obs: &Observation) -> Result<(), String> {
        if obs.obs.len() != self.obs_limits.len() {
            return Err(format!(
                "{} features, expected {}",
                obs.obs.len(),
                self.obs_limits.len()
            ));
        }
        if let Some((i, (&v, &limit))) = obs
            .obs
            .iter()
            .zip(&self.obs_limits)
            .enumerate()
            .find(|(_, (v, limit))| **v >= **limit)
        {
            return Err(format!("feature {i} is {v}, must be below {limit}"));
        }
        if !obs.reward.is_finite() {
            return Err(format!("reward {} is not finite", obs.reward));
        }
        Ok(())
    }

    /// The step completes with `obs` (the action is known): journal, learn, go on.
    fn complete<T: Transport>(&mut self, t: &mut T, obs: Observation) -> Result<Flow, ActorError> {
        let action = self.action.take().expect("checked by the caller");
        let record = StepRecord {
            episode: obs.episode,
            step: obs.step,
            action: action.action,
            obs: obs.obs,
            reward: obs.reward,
            terminal: obs.terminal,
            simulations: action.simulations,
            hit_deadline: action.hit_deadline,
            missed_deadline: action.missed_deadline,
            belief_digest: action.belief_digest,
        };
        let loop_us = self
            .request_sent
            .map_or(0, |s| s.elapsed().as_micros() as u64);
        let journaled = Instant::now();
        self.journal
            .append(&record)
            .map_err(|e| ActorError::core(e.to_string()))?;
        let journal_us = journaled.elapsed().as_micros() as u64;
        let applied = self.apply(&record);
        let mut timing = StepTiming {
            episode: record.episode,
            step: record.step,
            simulations: action.simulations,
            hit_deadline: action.hit_deadline,
            missed_deadline: action.missed_deadline,
            planning_us: action.planning_us,
            handoff_ns: action.handoff_ns,
            loop_us,
            overhead_us: loop_us.saturating_sub(action.planning_us),
            journal_us,
            update_us: applied.update_us,
            publish_us: 0,
        };
        if let Some(done) = applied.done {
            t.send(&done)?;
        }
        if applied.complete {
            self.timings.push(timing);
            self.write_results()?;
            return Ok(Flow::Done);
        }
        timing.publish_us = self.request(t)?;
        self.timings.push(timing);
        Ok(Flow::Continue)
    }

    fn write_results(&self) -> Result<(), ActorError> {
        let (domain, truth, config) = self.results_meta.clone();
        let results = ExperimentResults::from_runs(
            domain,
            "factored",
            truth,
            config,
            vec![RunResult {
                seed: self.seed,
                returns: self.returns.clone(),
            }],
        )
        .map_err(|e| ActorError::core(e.to_string()))?;
        results
            .write_json(self.out.join("results.json"))
            .map_err(|e| ActorError::core(e.to_string()))?;
        let timings = serde_json::to_vec_pretty(&serde_json::json!({
            "summary": TimingSummary::of(&self.timings),
            "steps": &self.timings,
        }))
        .map_err(|e| ActorError::core(e.to_string()))?;
        crate::store::write_atomic(&self.out.join("timings.json"), "json", |tmp| {
            std::fs::write(tmp, &timings)
        })
        .map_err(|e| ActorError::core(e.to_string()))?;
        tracing::info!(returns = ?self.returns, "results written");
        Ok(())
    }
}

/// The journal of a run belongs to its run prefix and config.
fn journal_fingerprint(setup: &RunSetup) -> u64 {
    let config = setup.config.to_toml().unwrap_or_default();
    (setup.run << 32) ^ u64::from(crc32fast::hash(config.as_bytes()))
}

impl<D: FactoredPomdp, T: Transport> ActorCore<T> for LearnerActor<D> {
    fn actor(&self) -> Actor {
        Actor::Learner
    }

    fn subscriptions(&self) -> &'static [Stream] {
        &[Stream::Action, Stream::Observation]
    }

    fn start(&mut self, t: &mut T) -> Result<Flow, ActorError> {
        self.tracker.begin_episode(self.seed, 0);
        let replay = std::mem::take(&mut self.replay);
        for record in &replay {
            let key = (u64::from(record.episode), u64::from(record.step));
            if key != (self.at.episode, self.at.step) {
                return Err(ActorError::core(format!(
                    "journal record for episode {} step {} where episode {} step {} was expected",
                    record.episode, record.step, self.at.episode, self.at.step
                )));
            }
            if self.apply(record).complete {
                tracing::info!("the journal holds the complete run");
                self.write_results()?;
                return Ok(Flow::Done);
            }
        }
        if !replay.is_empty() {
            tracing::info!(
                steps = replay.len(),
                episode = self.at.episode,
                step = self.at.step,
                "belief rebuilt from the journal"
            );
        }
        self.request(t)?;
        Ok(Flow::Continue)
    }

    fn on_wake(&mut self, t: &mut T, _: Wake) -> Result<Flow, ActorError> {
        let at = (self.at.episode, self.at.step);
        let run = self.run;
        let mut actions = Vec::new();
        t.receive(|a: ActionMsg| actions.push(a))?;
        if let Some(a) = actions
            .into_iter()
            .rev()
            .find(|a| a.run == run && (u64::from(a.episode), u64::from(a.step)) == at)
        {
            self.action = Some(a);
        }
        let mut observations = Vec::new();
        t.receive(|o: Observation| observations.push(o))?;
        for obs in observations {
            if obs.run != run || (u64::from(obs.episode), u64::from(obs.step)) != at {
                continue;
            }
            match self.valid(&obs) {
                Ok(()) => self.pending_obs = Some(obs),
                Err(why) => {
                    self.rejected += 1;
                    tracing::warn!(%why, rejected = self.rejected, "rejected an observation");
                }
            }
        }
        if self.action.is_some()
            && let Some(obs) = self.pending_obs.take()
        {
            return self.complete(t, obs);
        }
        Ok(Flow::Continue)
    }
}
