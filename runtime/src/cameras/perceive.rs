//! Perception on recorded frames, two ways:
//!
//! - [`perceive_steps`]: a robrl recording's steps again. The perception actor's own core
//!   ([`PerceptionActor`]) is handed, step by step, the recorded step outcome, the recorded
//!   score and the recorded frames captured up to the step's last frame, as the shell hands
//!   them live; each observation it publishes is compared with the recorded one.
//! - [`perceive_stream`]: a camera stream without steps (a ROS 2 bag of a real robot): the
//!   [`StepCounter`] watches one human (the robot faces it throughout) over every depth frame and
//!   the [`TableDetector`] reads every table frame; the approaches counted and each change of
//!   the stable table reading are reported with their capture times.
//!
//! Guarantees: both are pure functions of the frames, the recorded messages and the config (no
//! clock, nothing written: the actor's state-file saves are not performed, a re-run is not a
//! run); the frames go to the detectors in file order, so stale and repeated frames are treated
//! as live.

use std::collections::BTreeMap;

use robrl_actors::camera::table::LayoutError;
use robrl_actors::camera::{RGB_HEIGHT, RGB_WIDTH, TableLayout};
use robrl_actors::perception::{
    ConfigError, DepthVerdict, FrameMeta, StepCountError, StepCounter, StreamStats, TableDetector,
    TableVerdict,
};
use robrl_domains::SimulatedDomain;

use super::source::CameraFrames;
use crate::actors::ActorCore;
use crate::actors::ActorError;
use crate::actors::io::{Input, ManualTime, Msg, NoBelief, Out, Outbox};
use crate::actors::perception::PerceptionActor;
use crate::actors::setup::{RunSetup, SetupError};
use crate::config::Config;
use crate::domain::World;
use crate::inspect::StepKey;
use crate::record::{ReadError, Recording, Topic};
use crate::wire::{
    DepthFrame, Frame, FrameHeader, Observation, RgbFrame, RunPrefix, SimScore, StepOutcome, Stream,
};

/// Why perception cannot run on the frames.
#[derive(Debug, thiserror::Error)]
pub enum PerceiveError {
    /// The recording's messages cannot be read.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// The run's setup (its prefix) cannot be made.
    #[error("perception's setup: {0}")]
    Setup(String),
    /// The perception actor's core cannot be built or refuses an input.
    #[error("the perception actor: {0}")]
    Actor(#[from] ActorError),
    /// The perception settings do not check.
    #[error(transparent)]
    Settings(#[from] ConfigError),
    /// The table of the config's workspace cannot be laid out.
    #[error("the table: {0}")]
    Layout(#[from] LayoutError),
    /// The human to watch is not in the workspace.
    #[error("the depth camera cannot face human {facing}: the workspace has {humans}")]
    Facing {
        /// Asked for.
        facing: usize,
        /// Humans of the workspace.
        humans: usize,
    },
}

impl From<SetupError> for PerceiveError {
    fn from(e: SetupError) -> Self {
        PerceiveError::Setup(e.to_string())
    }
}

/// What a step gave: its observation, reward and terminal flag, or nothing (perception refused).
pub type StepResult = Option<(Vec<u16>, f64, bool)>;

/// The first step whose perceived result differs from the recorded one.
#[derive(Clone, Debug, PartialEq)]
pub struct StepDifference {
    /// The step.
    pub at: StepKey,
    /// What the live run published.
    pub recorded: StepResult,
    /// What perception on the recorded frames gave.
    pub perceived: StepResult,
}

/// What [`perceive_steps`] found.
#[derive(Clone, Debug, PartialEq)]
pub struct StepsReport {
    /// Steps perceived (each with its outcome and score recorded).
    pub steps: usize,
    /// Of them, steps that gave an observation.
    pub observed: usize,
    /// The first difference from the recording, if any.
    pub difference: Option<StepDifference>,
}

/// Perception on a robrl recording's frames, step by step (see the module doc), with the
/// recorded run's `config`.
pub fn perceive_steps(
    recording: &Recording,
    config: Config,
    frames: &CameraFrames,
) -> Result<StepsReport, PerceiveError> {
    let setup = RunSetup::new(
        config,
        RunPrefix::unique("perceive").map_err(|e| PerceiveError::Setup(e.to_string()))?,
    )?;
    let perceived = match setup.world.clone() {
        World::Otd(d) => rerun(&setup, &d, recording, frames)?,
        World::Std(d) => rerun(&setup, &d, recording, frames)?,
    };
    let recorded: BTreeMap<StepKey, StepResult> = recording
        .decode::<Observation>(Topic::Stream(Stream::Observation))?
        .into_iter()
        .map(|(_, o)| ((o.episode, o.step), Some((o.obs, o.reward, o.terminal))))
        .collect();
    let difference = perceived.iter().find_map(|(&at, got)| {
        let want = recorded.get(&at).cloned().flatten();
        (want != *got).then(|| StepDifference {
            at,
            recorded: want,
            perceived: got.clone(),
        })
    });
    Ok(StepsReport {
        steps: perceived.len(),
        observed: perceived.values().filter(|r| r.is_some()).count(),
        difference,
    })
}

/// Every recorded step with an outcome and a score, through the perception actor's core.
fn rerun<D: SimulatedDomain>(
    setup: &RunSetup,
    domain: &D,
    recording: &Recording,
    frames: &CameraFrames,
) -> Result<BTreeMap<StepKey, StepResult>, PerceiveError> {
    let outcomes: BTreeMap<StepKey, StepOutcome> = recording
        .decode::<StepOutcome>(Topic::Stream(Stream::StepOutcome))?
        .into_iter()
        .map(|(_, m)| ((m.episode, m.step), m))
        .collect();
    let scores: BTreeMap<StepKey, SimScore> = recording
        .decode::<SimScore>(Topic::Stream(Stream::SimScore))?
        .into_iter()
        .map(|(_, m)| ((m.episode, m.step), m))
        .collect();
    let mut actor = PerceptionActor::new(setup, domain)?;
    let (time, mut out) = (ManualTime::new(), Outbox::new());
    let (mut depth, mut table) = (
        frames.depth.iter().peekable(),
        frames.table.iter().peekable(),
    );
    let mut frame_d = DepthFrame::boxed_zeroed();
    let mut frame_t = RgbFrame::boxed_zeroed();
    let mut results = BTreeMap::new();
    let feed = |actor: &mut PerceptionActor, input: Input<'_, NoBelief>, out: &mut Outbox<_>| {
        ActorCore::<NoBelief>::on_input(actor, input, &time, out)
    };
    for (&key, score) in &scores {
        let Some(outcome) = outcomes.get(&key) else {
            continue;
        };
        let run = ActorCore::<NoBelief>::run(&actor);
        let outcome = StepOutcome {
            run,
            ..outcome.clone()
        };
        let score = SimScore {
            run,
            ..score.clone()
        };
        let through = score.frames_through_ns;
        feed(
            &mut actor,
            Input::Message(Msg::StepOutcome(outcome)),
            &mut out,
        )?;
        feed(&mut actor, Input::Message(Msg::SimScore(score)), &mut out)?;
        while let Some(shot) = depth.next_if(|s| s.meta.timestamp_ns <= through) {
            stamp(&mut frame_d.header, shot.meta);
            frame_d.depth_mm.copy_from_slice(&shot.pixels);
            feed(&mut actor, Input::Depth(&frame_d), &mut out)?;
        }
        while let Some(shot) = table.next_if(|s| s.meta.timestamp_ns <= through) {
            stamp(&mut frame_t.header, shot.meta);
            frame_t.rgb.copy_from_slice(&shot.pixels);
            feed(&mut actor, Input::Rgb(&frame_t), &mut out)?;
        }
        ActorCore::<NoBelief>::after_inputs(&mut actor, &time, &mut out)?;
        results.insert(key, None);
        for item in out.take() {
            if let Out::Send(Msg::Observation(o)) = item {
                results.insert((o.episode, o.step), Some((o.obs, o.reward, o.terminal)));
            }
        }
    }
    Ok(results)
}

/// Sets a frame's header fields from `meta`.
fn stamp(header: &mut FrameHeader, meta: FrameMeta) {
    header.seq = meta.seq;
    header.timestamp_ns = meta.timestamp_ns;
}

/// What [`perceive_stream`] found.
#[derive(Clone, Debug, PartialEq)]
pub struct StreamReport {
    /// The human the depth camera faced.
    pub facing: usize,
    /// The depth stream's counters.
    pub depth: StreamStats,
    /// Each approach counted: its frame's capture time and the human's `w_step` after it.
    pub approaches: Vec<(u64, u32)>,
    /// The human's `w_step` at the end, or why it cannot be trusted.
    pub w_step: Result<u32, StepCountError>,
    /// The table stream's counters.
    pub table: StreamStats,
    /// Each change of the stable table reading: the capture time of the frame that confirmed
    /// it and the copies on the table per tool.
    pub readings: Vec<(u64, Vec<u8>)>,
}

/// Perception on a stream without steps (see the module doc): `config`'s perception settings
/// and workspace, the depth camera facing human `facing` from the first frame on.
pub fn perceive_stream(
    config: &Config,
    frames: &CameraFrames,
    facing: usize,
) -> Result<StreamReport, PerceiveError> {
    let ws = match config.run.world() {
        World::Otd(d) => d.workspace(),
        World::Std(d) => d.workspace(),
    };
    let humans = ws.humans.len();
    let mut counter = StepCounter::new(config.perception.depth, humans)?;
    let start = frames.depth.first().map_or(0, |s| s.meta.timestamp_ns);
    counter
        .watch(Some(facing), start)
        .map_err(|_| PerceiveError::Facing { facing, humans })?;
    let (w, h) = (
        config.perception.depth.width,
        config.perception.depth.height,
    );
    let approaches = frames
        .depth
        .iter()
        .filter_map(|s| match counter.process(s.meta, w, h, &s.pixels) {
            DepthVerdict::Trusted {
                approach: Some(a), ..
            } => Some((s.meta.timestamp_ns, a.w_step)),
            _ => None,
        })
        .collect();
    let layout = TableLayout::new(ws.n_tools, usize::from(ws.copies))?;
    let mut detector = TableDetector::new(config.perception.table.clone(), layout)?;
    let (rw, rh) = (RGB_WIDTH, RGB_HEIGHT);
    let readings = frames
        .table
        .iter()
        .filter_map(|s| match detector.process(s.meta, rw, rh, &s.pixels) {
            TableVerdict::Read {
                reading,
                changed: true,
            } => {
                let mut on_table = vec![0; ws.n_tools];
                reading.counts_into(&mut on_table);
                Some((s.meta.timestamp_ns, on_table))
            }
            _ => None,
        })
        .collect();
    Ok(StreamReport {
        facing,
        depth: *counter.stats(),
        approaches,
        w_step: counter.count(facing),
        table: *detector.stats(),
        readings,
    })
}
