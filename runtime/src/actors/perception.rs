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

use std::collections::{BTreeMap, VecDeque};
use std::time::{Duration, Instant};

use robrl_actors::camera::{DEPTH_HEIGHT, DEPTH_WIDTH, RGB_HEIGHT, RGB_WIDTH, TableLayout};
use robrl_actors::perception::{
    FrameMeta, HumanOrder, ObservationAssembler, ObservationLayout, StepCountError, StepCounter,
    StepPerception, TableDetector, TableError,
};
use robrl_domains::SimulatedDomain;
use robrl_domains::workspace::{MAX_TOOLS, Spot};

use super::setup::RunSetup;
use super::shell::{ActorCore, ActorError, Flow};
use crate::experiment::DomainKind;
use crate::store::StateFile;
use crate::transport::{Transport, Wake};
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
    waiting: Option<(Key, Instant, bool)>,
}

/// Why a step cannot be assembled yet or at all.
#[derive(Debug)]
enum Pending {
    /// Frames up to the step's end have not arrived yet.
    Waiting,
    /// Perception failed for the step.
    Failed(String),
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
        let core = |e: &dyn std::fmt::Display| ActorError::core(format!("perception: {e}"));
        let layout = TableLayout::new(ws.n_tools, usize::from(ws.copies)).map_err(|e| core(&e))?;
        let saved = StateFile::for_run(&setup.prefix, setup.run, "perception");
        let state = match saved.load::<PerceptionState>()? {
            Some(state) => {
                tracing::info!(last = ?state.last, "continuing from the saved perception state");
                state
            }
            None => PerceptionState {
                counter: StepCounter::new(setup.config.perception.depth, humans)
                    .map_err(|e| core(&e))?,
                table: TableDetector::new(setup.config.perception.table.clone(), layout)
                    .map_err(|e| core(&e))?,
                assembler: ObservationAssembler::new(kind, ws, orders).map_err(|e| core(&e))?,
                episode: None,
                last: None,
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
        })
    }

    fn receive<T: Transport>(&mut self, t: &mut T) -> Result<(), ActorError> {
        let run = self.run;
        let done = self.state.last;
        let fresh = |k: Key| done.is_none_or(|d| k > d);
        let (outcomes, scores) = (&mut self.outcomes, &mut self.scores);
        t.receive(|m: StepOutcome| {
            if m.run == run && fresh((m.episode, m.step)) {
                outcomes.insert((m.episode, m.step), m);
            }
        })?;
        t.receive(|m: SimScore| {
            if m.run == run && fresh((m.episode, m.step)) {
                scores.insert((m.episode, m.step), m);
            }
        })?;
        t.receive_frames(|f: &DepthFrame| enqueue(&mut self.depth, f))?;
        t.receive_frames(|f: &RgbFrame| enqueue(&mut self.rgb, f))?;
        Ok(())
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
            .map_err(|e| Pending::Failed(e.to_string()))?;
        self.read_frames(through);
        // Frames still missing may yet come, unless a later frame of that camera already did.
        let (depth_done, rgb_done) = (!self.depth.is_empty(), !self.rgb.is_empty());
        let w_step = match self.state.counter.counts_through(through) {
            Ok(c) => c.to_vec(),
            Err(StepCountError::NotCaughtUp { .. }) if !depth_done => return Err(Pending::Waiting),
            Err(e) => return Err(Pending::Failed(e.to_string())),
        };
        let mut on_table = [0u8; MAX_TOOLS];
        match self.state.table.stable_through(through) {
            Ok(reading) => reading.counts_into(&mut on_table[..self.n_tools]),
            Err(TableError::Stale { .. } | TableError::NoReading) if !rgb_done => {
                return Err(Pending::Waiting);
            }
            Err(e) => return Err(Pending::Failed(e.to_string())),
        }
        let Some(score) = self.scores.get(&key) else {
            return Err(Pending::Waiting);
        };
        if score.taken_tools.len() != self.humans {
            return Err(Pending::Failed(format!(
                "basket sensor reports {} humans, the domain has {}",
                score.taken_tools.len(),
                self.humans
            )));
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
            .map_err(|e| Pending::Failed(e.to_string()))?;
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

    fn publish_ready<T: Transport>(&mut self, t: &mut T) -> Result<(), ActorError> {
        while let Some(&key) = self.outcomes.keys().next() {
            match self.assemble(key) {
                Ok(obs) => t.send(&obs)?,
                Err(Pending::Waiting) => {
                    let complete = self.scores.contains_key(&key);
                    if complete && self.waiting.is_none_or(|(k, _, _)| k != key) {
                        self.waiting = Some((key, Instant::now(), false));
                    }
                    return Ok(());
                }
                Err(Pending::Failed(why)) => {
                    tracing::error!(episode = key.0, step = key.1, %why, "perception failed: no observation for the step");
                    t.send(&Status {
                        actor: Actor::Perception,
                        text: format!("episode {} step {}: perception failed: {why}", key.0, key.1),
                    })?;
                }
            }
            self.outcomes.remove(&key);
            self.scores.remove(&key);
            self.state.last = Some(key);
            // After the publication: a kill in between publishes the step again, never loses it.
            self.saved.save(&self.state)?;
            if self.waiting.is_some_and(|(k, _, _)| k == key) {
                self.waiting = None;
            }
        }
        Ok(())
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

impl<T: Transport> ActorCore<T> for PerceptionActor {
    fn actor(&self) -> Actor {
        Actor::Perception
    }

    fn subscriptions(&self) -> &'static [Stream] {
        &[
            Stream::StepOutcome,
            Stream::SimScore,
            Stream::DepthFrame,
            Stream::RgbFrame,
        ]
    }

    fn start(&mut self, _: &mut T) -> Result<Flow, ActorError> {
        tracing::info!("assembling observations from camera frames");
        Ok(Flow::Continue)
    }

    fn on_wake(&mut self, t: &mut T, _: Wake) -> Result<Flow, ActorError> {
        self.receive(t)?;
        self.publish_ready(t)?;
        Ok(Flow::Continue)
    }

    /// A step that has its outcome and score but not its frames after [`FRAME_TIMEOUT`] is
    /// reported once: the camera is silent, and nothing is published for the step meanwhile.
    fn on_tick(&mut self, t: &mut T, now: Instant) -> Result<Flow, ActorError> {
        if let Some((key, since, reported)) = &mut self.waiting
            && !*reported
            && now.saturating_duration_since(*since) >= FRAME_TIMEOUT
        {
            *reported = true;
            let waited = now.saturating_duration_since(*since).as_secs_f64();
            tracing::error!(
                episode = key.0,
                step = key.1,
                waited,
                "no camera frames for the step"
            );
            t.send(&Status {
                actor: Actor::Perception,
                text: format!(
                    "episode {} step {}: no camera frames for {waited:.1} s; no observation published",
                    key.0, key.1
                ),
            })?;
        }
        Ok(Flow::Continue)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::transport::inproc::InprocTransport;
    use crate::wire::RunPrefix;

    use crate::actors::sim_camera::{SimCameras, taken_tools};
    use robrl_domains::workspace::{MacroAction, WorldState};

    /// Plays OTD (order 0, 1, 2) as the world and the controller would: films each step,
    /// publishes its outcome and score.
    struct Stage {
        setup: RunSetup,
        domain: robrl_domains::Otd,
        cameras: SimCameras,
        state: WorldState,
        world: InprocTransport,
    }

    impl Stage {
        fn new(name: &str) -> Self {
            let prefix = RunPrefix::unique(name).expect("valid");
            let setup = RunSetup::new(Config::default(), prefix.clone()).expect("valid");
            let domain = robrl_domains::Otd::with_order([0, 1, 2]);
            let state = domain.workspace().initial_state();
            let mut world = InprocTransport::open(&prefix).expect("opens");
            world.subscribe(Stream::Observation).expect("subscribes");
            world.subscribe(Stream::Status).expect("subscribes");
            Self {
                cameras: SimCameras::new(
                    setup.config.run.seed,
                    3,
                    1,
                    crate::config::CameraConditions::Noisy,
                    30,
                )
                .expect("cameras"),
                setup,
                domain,
                state,
                world,
            }
        }

        fn actor(&self) -> (PerceptionActor, InprocTransport) {
            let actor = PerceptionActor::new(&self.setup, &self.domain).expect("builds");
            let mut t = InprocTransport::open(&self.setup.prefix).expect("opens");
            for stream in <PerceptionActor as ActorCore<InprocTransport>>::subscriptions(&actor) {
                t.subscribe(*stream).expect("subscribes");
            }
            (actor, t)
        }

        /// Runs `action` as step `step`; returns the score (sent last, by `send_score`).
        fn step(&mut self, step: u32, action: MacroAction) -> SimScore {
            let ws = self.domain.workspace().clone();
            let before = self.state;
            let done = ws.execute(&mut self.state, action);
            let burst = self
                .cameras
                .film(
                    &mut self.world,
                    0,
                    u64::from(step),
                    &self.state,
                    &done.served[..1],
                )
                .expect("films");
            self.world
                .send(&StepOutcome {
                    run: self.setup.run,
                    episode: 0,
                    step,
                    duration: done.duration,
                    robot_obs: vec![ws.layout.room(self.state.spot)],
                    position_m: self.state.spot.position(),
                })
                .expect("sends");
            SimScore {
                run: self.setup.run,
                episode: 0,
                step,
                reward: 0.0,
                terminal: false,
                frames_from_ns: burst.from_ns,
                frames_through_ns: burst.through_ns,
                taken_tools: taken_tools(&before, &self.state, &done.served[..1]),
            }
        }

        /// A perception actor that has seen step 0 through (and published it).
        fn after_first_step(&mut self) -> (PerceptionActor, InprocTransport) {
            let (mut actor, mut t) = self.actor();
            let score = self.step(0, STEPS[0].0);
            self.world.send(&score).expect("sends");
            actor.on_wake(&mut t, Wake::default()).expect("handles");
            (actor, t)
        }

        fn observations(&mut self) -> Vec<(u32, Vec<u16>)> {
            let mut got = Vec::new();
            self.world
                .receive(|o: Observation| got.push((o.step, o.obs)))
                .expect("receives");
            got
        }
    }

    impl Drop for Stage {
        fn drop(&mut self) {
            let _ = crate::wire::services::remove_run_files(&self.setup.prefix);
        }
    }

    /// Get tool 0, deliver it, get tool 1: the observations of SPEC 2's test vector.
    const STEPS: [(MacroAction, [u16; 5]); 3] = [
        (MacroAction::GetTool(0), [0, 1, 0, 0, 0]),
        (MacroAction::Deliver(0), [1, 0, 0, 0, 1]),
        (MacroAction::GetTool(1), [0, 0, 1, 0, 0]),
    ];

    #[test]
    fn a_perception_actor_killed_mid_step_publishes_every_step_once_and_right() {
        let mut stage = Stage::new("perc-kill");
        let (mut first, mut t1) = stage.after_first_step();
        // Step 1: the killed actor has seen the outcome and the frames, not yet the score.
        let score = stage.step(1, STEPS[1].0);
        first.on_wake(&mut t1, Wake::default()).expect("handles");
        drop((first, t1));
        stage.world.send(&score).expect("sends");
        // The restarted actor: the saved state of step 0, the burst of step 1 from history.
        let (mut second, mut t2) = stage.actor();
        second.on_wake(&mut t2, Wake::default()).expect("handles");
        let score = stage.step(2, STEPS[2].0);
        stage.world.send(&score).expect("sends");
        second.on_wake(&mut t2, Wake::default()).expect("handles");
        let expected: Vec<(u32, Vec<u16>)> = STEPS
            .iter()
            .enumerate()
            .map(|(i, (_, obs))| (i as u32, obs.to_vec()))
            .collect();
        assert_eq!(stage.observations(), expected);
        let mut statuses = Vec::new();
        stage
            .world
            .receive(|s: Status| statuses.push(s.text))
            .expect("receives");
        assert!(statuses.is_empty(), "no failure: {statuses:?}");
    }

    #[test]
    fn a_step_published_but_not_saved_is_published_again_identical() {
        let mut stage = Stage::new("perc-resend");
        let (mut first, mut t1) = stage.after_first_step();
        let score = stage.step(1, STEPS[1].0);
        stage.world.send(&score).expect("sends");
        // Killed after publishing step 1, before its state was saved: the file holds step 0.
        let saved = StateFile::for_run(&stage.setup.prefix, stage.setup.run, "perception");
        let after_step_0 = saved.load::<PerceptionState>().expect("loads");
        first.on_wake(&mut t1, Wake::default()).expect("handles");
        drop((first, t1));
        saved
            .save(&after_step_0.expect("saved after step 0"))
            .expect("saves");
        let (mut second, mut t2) = stage.actor();
        second.on_wake(&mut t2, Wake::default()).expect("handles");
        let got = stage.observations();
        assert_eq!(
            got,
            vec![
                (0, STEPS[0].1.to_vec()),
                (1, STEPS[1].1.to_vec()),
                (1, STEPS[1].1.to_vec())
            ],
            "step 1 again, identical (the learner takes it once)"
        );
    }

    #[test]
    fn a_step_without_frames_is_reported_once_and_publishes_nothing() {
        let prefix = RunPrefix::unique("perc").expect("valid");
        let setup = RunSetup::new(Config::default(), prefix.clone()).expect("valid");
        let domain = robrl_domains::Otd::with_order([0, 1, 2]);
        let mut actor = PerceptionActor::new(&setup, &domain).expect("builds");
        let mut me = InprocTransport::open(&prefix).expect("opens");
        let mut world = InprocTransport::open(&prefix).expect("opens");
        for stream in <PerceptionActor as ActorCore<InprocTransport>>::subscriptions(&actor) {
            me.subscribe(*stream).expect("subscribes");
        }
        world.subscribe(Stream::Status).expect("subscribes");
        world.subscribe(Stream::Observation).expect("subscribes");
        world
            .send(&StepOutcome {
                run: setup.run,
                episode: 0,
                step: 0,
                duration: 5,
                robot_obs: vec![0],
                position_m: Spot::ToolReception.position(),
            })
            .expect("sends");
        world
            .send(&SimScore {
                run: setup.run,
                episode: 0,
                step: 0,
                reward: -5.0,
                terminal: false,
                frames_from_ns: 1_000,
                frames_through_ns: 2_000,
                taken_tools: vec![None],
            })
            .expect("sends");
        actor.on_wake(&mut me, Wake::default()).expect("handles");
        let start = Instant::now();
        actor.on_tick(&mut me, start).expect("ticks");
        let mut statuses = Vec::new();
        world
            .receive(|s: Status| statuses.push(s))
            .expect("receives");
        assert!(statuses.is_empty(), "no report before the timeout");
        for late in [FRAME_TIMEOUT, FRAME_TIMEOUT * 2] {
            actor
                .on_tick(&mut me, start + late + Duration::from_millis(10))
                .expect("ticks");
        }
        world
            .receive(|s: Status| statuses.push(s))
            .expect("receives");
        assert_eq!(statuses.len(), 1, "reported once: {statuses:?}");
        assert!(statuses[0].text.contains("no camera frames"));
        let mut observations = 0;
        world
            .receive(|_: Observation| observations += 1)
            .expect("receives");
        assert_eq!(observations, 0, "never an observation without frames");
    }
}
