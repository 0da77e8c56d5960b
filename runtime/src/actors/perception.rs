//! The perception actor: camera frames and the controller's step outcome in, the learner's
//! observation out (the default `world.observations = "perception"`).
//!
//! It runs the pure cores of [`robrl_actors::perception`] on the frames in place: the
//! [`StepCounter`] counts each human's working step on the depth frames, the [`TableDetector`]
//! reads the table, and the [`ObservationAssembler`] builds the domain's observation from both,
//! the robot's coordinates of the [`StepOutcome`] and the tracked basket. The reward and the
//! terminal flag come from the world's [`SimScore`] (in simulation the world scores the task),
//! which also gives the capture time of the step's last frame and the simulated basket sensor's
//! `taken_tools` (so an OTD basket holding several tool types is never ambiguous).
//!
//! Streams arrive in any order: frames are copied into a small queue and processed, in capture
//! order, only once the step they belong to has its outcome and its score (the outcome says
//! which human the depth camera faces). Guarantees: a step's observation is published at most
//! once, after every frame up to its last capture time was read; a perception failure (a
//! compromised count, no table reading, a physically impossible observation) publishes nothing
//! for that step, logs it and reports it on `status`: never a wrong observation.
//!
//! Recovery: after each step it saves its working state (the counts, the table reading, the
//! tracked basket, the last step done; [`PerceptionState`]) in its state file, after the
//! publication. A restarted actor continues from it; the frame streams keep a whole step's
//! burst as history ([`crate::wire::services::qos`]), so the step in progress when it died is
//! assembled from the same frames (frames of earlier steps are stale to the restored
//! detectors). A step published just before the kill and not yet saved is published again,
//! identical, and the learner takes each step once.
//!
//! Liveness: the saved state keeps the last observation published
//! ([`PerceptionState::published`]), so that observation outlives the process that published
//! it (a late subscriber gets only a live publisher's history). It is published again,
//! identical, when the learner asks for that step ([`crate::wire::StepRequest`], see
//! [`super::rerequest`]) and when the outcome or the score of that step arrives again (a
//! restarted learner's repeated request makes the controller repeat the outcome): a learner
//! that died before journaling the step gets it from a perception that died after saving it.

use std::collections::{BTreeMap, VecDeque};
use std::time::Duration;

use robrl_actors::camera::{DEPTH_HEIGHT, DEPTH_WIDTH, RGB_HEIGHT, RGB_WIDTH, TableLayout};
use robrl_actors::perception::{
    AssemblyError, FrameMeta, HumanOrder, ObservationAssembler, ObservationLayout, StepCountError,
    StepCounter, StepPerception, TableDetector, TableError,
};
use robrl_domains::SimulatedDomain;
use robrl_domains::workspace::{MAX_TOOLS, Spot};

use super::io::{Input, Loan, Msg, Outbox, Time};
use super::setup::RunSetup;
use super::shell::{ActorCore, ActorError, Flow};
use crate::domain::DomainKind;
use crate::store::StateFile;
use crate::wire::Actor;
use crate::wire::{
    DepthFrame, Frame, Observation, ObservationSource, RgbFrame, SimScore, Status, StepOutcome,
    Stream,
};

/// How long a step with its outcome and score may wait for its frames before the wait is
/// reported (logged and on `status`); the step is still published if they come later.
pub const FRAME_TIMEOUT: Duration = Duration::from_secs(2);

/// Frames kept per camera while their step is not yet known (the world films a step as a
/// burst of at most 8 frames per camera).
const MAX_QUEUED: usize = 32;

type Key = (u32, u32);

/// What perception carries from step to step: saved after every step, restored on restart.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct PerceptionState {
    counter: StepCounter,
    table: TableDetector,
    assembler: ObservationAssembler,
    /// The episode the detectors were last reset for.
    episode: Option<u32>,
    /// The last step done (published, or failed and reported).
    last: Option<Key>,
    /// The last observation published (answered again when that step is asked for; absent in
    /// a state saved before it was kept).
    #[serde(default)]
    published: Option<Observation>,
}

/// The perception actor.
#[derive(Debug)]
pub struct PerceptionActor {
    run: u64,
    humans: usize,
    n_tools: usize,
    delivery: Vec<(f64, f64)>,
    state: PerceptionState,
    saved: StateFile,
    outcomes: BTreeMap<Key, StepOutcome>,
    scores: BTreeMap<Key, SimScore>,
    depth: VecDeque<Box<DepthFrame>>,
    rgb: VecDeque<Box<RgbFrame>>,
    /// The step waiting for its frames, since when, and whether the wait was reported.
    waiting: Option<(Key, Duration, bool)>,
    /// A step done that was asked for again in this wake (answered in `after_inputs`).
    asked_again: Option<Key>,
}

/// What perception does in its outbox's order.
#[derive(Debug)]
pub enum PerceptionJob {
    /// Saves the working state as it was after a step, once that step's observation (or
    /// failure report) is out.
    Save(Box<PerceptionState>),
}

/// Why perception fails for a step (reported on `status`, nothing published for the step).
#[derive(Debug, thiserror::Error)]
pub enum StepFailure {
    /// The depth camera cannot watch the human faced.
    #[error(transparent)]
    Watch(StepCountError),
    /// The step count is compromised.
    #[error(transparent)]
    Count(StepCountError),
    /// The table has no stable reading.
    #[error(transparent)]
    Table(TableError),
    /// The basket sensor reports another number of humans than the domain has.
    #[error("basket sensor reports {reported} humans, the domain has {humans}")]
    Basket {
        /// Humans reported.
        reported: usize,
        /// Humans of the domain.
        humans: usize,
    },
    /// The observation is physically impossible.
    #[error(transparent)]
    Assembly(AssemblyError),
}

/// Why a step cannot be assembled yet or at all.
#[derive(Debug)]
enum Pending {
    /// Frames up to the step's end have not arrived yet.
    Waiting,
    /// Perception failed for the step.
    Failed(StepFailure),
}

impl PerceptionActor {
    /// The perception of `setup`'s run, for the structure of `domain` (its truth is not read).
    pub fn new<D: SimulatedDomain>(setup: &RunSetup, domain: &D) -> Result<Self, ActorError> {
        let ws = domain.workspace();
        let humans = ws.humans.len();
        let (kind, orders) = match setup.config.run.domain {
            DomainKind::Otd => (ObservationLayout::Otd, vec![HumanOrder::Unknown; humans]),
            DomainKind::Std => (
                ObservationLayout::Std,
                ws.humans
                    .iter()
                    .map(|h| HumanOrder::Known(h.order.clone()))
                    .collect(),
            ),
        };
        let layout = TableLayout::new(ws.n_tools, usize::from(ws.copies))?;
        let saved = StateFile::for_run(&setup.prefix, setup.run, "perception");
        let state = match saved.load::<PerceptionState>()? {
            Some(state) => {
                tracing::info!(last = ?state.last, "continuing from the saved perception state");
                state
            }
            None => PerceptionState {
                counter: StepCounter::new(setup.config.perception.depth, humans)?,
                table: TableDetector::new(setup.config.perception.table.clone(), layout)?,
                assembler: ObservationAssembler::new(kind, ws, orders)?,
                episode: None,
                last: None,
                published: None,
            },
        };
        Ok(Self {
            run: setup.run,
            humans,
            n_tools: ws.n_tools,
            delivery: (0..humans)
                .map(|j| Spot::Delivery(j as u8).position())
                .collect(),
            state,
            saved,
            outcomes: BTreeMap::new(),
            scores: BTreeMap::new(),
            depth: VecDeque::new(),
            rgb: VecDeque::new(),
            waiting: None,
            asked_again: None,
        })
    }

    /// The working state (what the state file holds after each step).
    pub fn state(&self) -> &PerceptionState {
        &self.state
    }

    fn fresh(&self, key: Key) -> bool {
        self.state.last.is_none_or(|done| key > done)
    }

    /// The saved observation of `key`, if `key` is the last step done and was published.
    pub fn saved_observation(&self, key: Key) -> Option<&Observation> {
        self.state
            .published
            .as_ref()
            .filter(|o| self.state.last == Some(key) && (o.episode, o.step) == key)
    }

    /// Publishes again the saved observation of a step asked for in this wake.
    fn answer_again(&mut self, out: &mut Outbox<PerceptionJob>) {
        let Some(key) = self.asked_again.take() else {
            return;
        };
        match self.saved_observation(key) {
            Some(obs) => {
                tracing::info!(
                    episode = key.0,
                    step = key.1,
                    "step asked for again: the saved observation published again"
                );
                out.send(obs.clone());
            }
            None => tracing::debug!(
                episode = key.0,
                step = key.1,
                "step asked for again: no saved observation of it"
            ),
        }
    }

    /// The human whose delivery spot the robot stands at.
    fn facing(&self, (x, y): (f64, f64)) -> Option<usize> {
        self.delivery
            .iter()
            .position(|&(dx, dy)| (dx - x).hypot(dy - y) <= 0.3)
    }

    /// Reads the queued frames of the step ending at `through_ns`.
    fn read_frames(&mut self, through_ns: u64) {
        let counter = &mut self.state.counter;
        drain_through(&mut self.depth, through_ns, |meta, f| {
            let verdict = counter.process(meta, DEPTH_WIDTH, DEPTH_HEIGHT, &f.depth_mm);
            tracing::trace!(?verdict, "depth frame");
        });
        let table = &mut self.state.table;
        drain_through(&mut self.rgb, through_ns, |meta, f| {
            let verdict = table.process(meta, RGB_WIDTH, RGB_HEIGHT, &f.rgb);
            tracing::trace!(?verdict, "rgb frame");
        });
    }

    /// Tries to assemble the observation of `key`.
    fn assemble(&mut self, key: Key) -> Result<Observation, Pending> {
        let (Some(outcome), Some(score)) = (self.outcomes.get(&key), self.scores.get(&key)) else {
            return Err(Pending::Waiting);
        };
        let (position, through, from) = (
            outcome.position_m,
            score.frames_through_ns,
            score.frames_from_ns,
        );
        if self.state.episode != Some(key.0) {
            self.state.counter.reset_episode();
            self.state.table.reset_episode();
            self.state.assembler.reset_episode();
            self.state.episode = Some(key.0);
        }
        let facing = self.facing(position);
        self.state
            .counter
            .watch(facing, from)
            .map_err(|e| Pending::Failed(StepFailure::Watch(e)))?;
        self.read_frames(through);
        // Frames still missing may yet come, unless a later frame of that camera already did.
        let (depth_done, rgb_done) = (!self.depth.is_empty(), !self.rgb.is_empty());
        let w_step = match self.state.counter.counts_through(through) {
            Ok(c) => c.to_vec(),
            Err(StepCountError::NotCaughtUp { .. }) if !depth_done => return Err(Pending::Waiting),
            Err(e) => return Err(Pending::Failed(StepFailure::Count(e))),
        };
        let mut on_table = [0u8; MAX_TOOLS];
        match self.state.table.stable_through(through) {
            Ok(reading) => reading.counts_into(&mut on_table[..self.n_tools]),
            Err(TableError::Stale { .. } | TableError::NoReading) if !rgb_done => {
                return Err(Pending::Waiting);
            }
            Err(e) => return Err(Pending::Failed(StepFailure::Table(e))),
        }
        let Some(score) = self.scores.get(&key) else {
            return Err(Pending::Waiting);
        };
        if score.taken_tools.len() != self.humans {
            return Err(Pending::Failed(StepFailure::Basket {
                reported: score.taken_tools.len(),
                humans: self.humans,
            }));
        }
        let obs = self
            .state
            .assembler
            .assemble(&StepPerception {
                robot_position_m: position,
                w_step: &w_step,
                on_table: &on_table[..self.n_tools],
                taken_tools: &score.taken_tools,
            })
            .map_err(|e| Pending::Failed(StepFailure::Assembly(e)))?;
        Ok(Observation {
            run: self.run,
            episode: key.0,
            step: key.1,
            obs: obs.as_slice().to_vec(),
            reward: score.reward,
            terminal: score.terminal,
            source: ObservationSource::Perception,
        })
    }

    /// Publishes every step that can be assembled, in order, each followed by saving the
    /// state after it.
    fn publish_ready(&mut self, now: Duration, out: &mut Outbox<PerceptionJob>) {
        while let Some(&key) = self.outcomes.keys().next() {
            match self.assemble(key) {
                Ok(obs) => {
                    self.state.published = Some(obs.clone());
                    out.send(obs);
                }
                Err(Pending::Waiting) => {
                    let complete = self.scores.contains_key(&key);
                    if complete && self.waiting.is_none_or(|(k, _, _)| k != key) {
                        self.waiting = Some((key, now, false));
                    }
                    return;
                }
                Err(Pending::Failed(why)) => {
                    tracing::error!(episode = key.0, step = key.1, %why, "perception failed: no observation for the step");
                    out.send(Status {
                        actor: Actor::Perception,
                        text: format!("episode {} step {}: perception failed: {why}", key.0, key.1),
                    });
                }
            }
            self.outcomes.remove(&key);
            self.scores.remove(&key);
            self.state.last = Some(key);
            // After the publication: a kill in between publishes the step again, never loses it.
            out.then(PerceptionJob::Save(Box::new(self.state.clone())));
            if self.waiting.is_some_and(|(k, _, _)| k == key) {
                self.waiting = None;
            }
        }
    }
}

/// Keeps a copy of `frame` (the sample goes back to the camera), dropping the oldest beyond
/// [`MAX_QUEUED`].
fn enqueue<F: Frame + Clone>(queue: &mut VecDeque<Box<F>>, frame: &F) {
    if queue.len() == MAX_QUEUED {
        queue.pop_front();
    }
    queue.push_back(Box::new(frame.clone()));
}

/// Hands the queued frames captured up to `through_ns` to `read`, oldest first, and drops them.
fn drain_through<F: Frame>(
    queue: &mut VecDeque<Box<F>>,
    through_ns: u64,
    mut read: impl FnMut(FrameMeta, &F),
) {
    while let Some(f) = queue
        .front()
        .filter(|f| f.header().timestamp_ns <= through_ns)
    {
        let header = f.header();
        let meta = FrameMeta {
            seq: header.seq,
            timestamp_ns: header.timestamp_ns,
        };
        read(meta, f);
        queue.pop_front();
    }
}

impl<B> ActorCore<B> for PerceptionActor {
    type Job = PerceptionJob;

    fn actor(&self) -> Actor {
        Actor::Perception
    }

    fn run(&self) -> u64 {
        self.run
    }

    fn subscriptions(&self) -> &'static [Stream] {
        &[
            Stream::StepOutcome,
            Stream::SimScore,
            Stream::DepthFrame,
            Stream::RgbFrame,
            Stream::StepRequest,
        ]
    }

    fn start(&mut self, _: &dyn Time, _: &mut Outbox<PerceptionJob>) -> Result<Flow, ActorError> {
        tracing::info!("assembling observations from camera frames");
        Ok(Flow::Continue)
    }

    /// Outcomes and scores of steps not yet done are kept by step; frames are copied into
    /// their camera's queue (the sample goes back to the camera). A step request, or a repeated
    /// outcome or score, of the last step done is answered with its saved observation.
    fn on_input(
        &mut self,
        input: Input<'_, B>,
        _: &dyn Time,
        _: &mut Outbox<PerceptionJob>,
    ) -> Result<(), ActorError> {
        match input {
            Input::Message(Msg::StepOutcome(m)) if self.fresh((m.episode, m.step)) => {
                self.outcomes.insert((m.episode, m.step), m);
            }
            Input::Message(Msg::SimScore(m)) if self.fresh((m.episode, m.step)) => {
                self.scores.insert((m.episode, m.step), m);
            }
            Input::Message(Msg::StepOutcome(m)) if self.state.last == Some((m.episode, m.step)) => {
                self.asked_again = Some((m.episode, m.step));
            }
            Input::Message(Msg::SimScore(m)) if self.state.last == Some((m.episode, m.step)) => {
                self.asked_again = Some((m.episode, m.step));
            }
            Input::Message(Msg::StepRequest(m)) if self.state.last == Some((m.episode, m.step)) => {
                self.asked_again = Some((m.episode, m.step));
            }
            Input::Depth(f) => enqueue(&mut self.depth, f),
            Input::Rgb(f) => enqueue(&mut self.rgb, f),
            _ => {}
        }
        Ok(())
    }

    fn after_inputs(
        &mut self,
        time: &dyn Time,
        out: &mut Outbox<PerceptionJob>,
    ) -> Result<Flow, ActorError> {
        self.answer_again(out);
        self.publish_ready(time.now(), out);
        Ok(Flow::Continue)
    }

    /// A step that has its outcome and score but not its frames after [`FRAME_TIMEOUT`] is
    /// reported once: the camera is silent, and nothing is published for the step meanwhile.
    fn on_tick(
        &mut self,
        time: &dyn Time,
        out: &mut Outbox<PerceptionJob>,
    ) -> Result<Flow, ActorError> {
        let now = time.now();
        if let Some((key, since, reported)) = &mut self.waiting
            && !*reported
            && now.saturating_sub(*since) >= FRAME_TIMEOUT
        {
            *reported = true;
            let waited = now.saturating_sub(*since).as_secs_f64();
            tracing::error!(
                episode = key.0,
                step = key.1,
                waited,
                "no camera frames for the step"
            );
            out.send(Status {
                actor: Actor::Perception,
                text: format!(
                    "episode {} step {}: no camera frames for {waited:.1} s; no observation published",
                    key.0, key.1
                ),
            });
        }
        Ok(Flow::Continue)
    }

    fn perform(
        &mut self,
        job: PerceptionJob,
        _: &mut dyn Loan,
        _: &dyn Time,
        _: &mut Outbox<PerceptionJob>,
    ) -> Result<(), ActorError> {
        match job {
            PerceptionJob::Save(state) => self.saved.save(&*state)?,
        }
        Ok(())
    }
}

#[cfg(test)]
#[path = "perception_tests.rs"]
mod tests;
