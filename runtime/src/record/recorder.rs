//! The recorder: a subscriber of every wire stream that writes what it receives into an
//! [`Output`] (the [`McapSink`] of a recording, the live view, or both), with the supervisor's
//! events and per-step timings beside them.
//!
//! [`record`] is the loop over any [`Transport`] (tested in-process, with an injected wall
//! clock); [`spawn_recorder`] runs it on a thread of the supervisor's process over iceoryx2 for
//! `robrl up --record` and `--live`. Guarantees of the loop:
//! - it subscribes to every stream and only receives: no actor waits for it, and a sample it is
//!   too slow for is dropped from its own buffer (the oldest first), never held against a
//!   publisher;
//! - every control message is written as it decoded, every frame as a `foxglove.RawImage`,
//!   every belief arena that validates as a [`BeliefSummary`] (one that does not is logged and
//!   skipped), every supervisor event as it was sent, each on its own channel, each converted
//!   and serialized once and only while its output wants it ([`Output::wants`]);
//! - an observation closes its step: the step's [`StepTiming`] is written (when its action was
//!   seen) and the output is told the step ended ([`Output::end_of_step`]: the file's chunk is
//!   flushed);
//! - after `quit` it drains what is pending once more, then finishes the file.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use serde::Serialize;

use super::encode::{BeliefSummary, RawImage, StepTiming, SupervisorEvent};
use super::live::LiveFeed;
use super::output::Output;
use super::sink::{McapSink, SinkError};
use super::topics::Topic;
use crate::supervisor::{Observer, Record};
use crate::transport::iceoryx2::Iceoryx2Transport;
use crate::transport::{BeliefSample, Transport, TransportError};
use crate::wire::messages::actor_to_supervisor::{EpisodeDone, Heartbeat, Status};
use crate::wire::{
    ActionMsg, DepthFrame, Message, Observation, PlanRequest, RgbFrame, RunPrefix, SimScore,
    StepOutcome, StepRequest, Stream, WorldCommand, WorldReply,
};

/// The longest the recorder waits before it looks at the quit flag and the events again.
pub const POLL: Duration = Duration::from_millis(50);

/// Why the recorder stopped.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// Writing the file failed.
    #[error(transparent)]
    Sink(#[from] SinkError),
    /// The transport failed.
    #[error("the recorder's transport: {0}")]
    Transport(#[from] TransportError),
    /// The recorder's thread ended before it had subscribed to the streams.
    #[error("the recorder's thread ended before it subscribed to the streams")]
    EndedBeforeSubscribing,
}

/// What a recording holds, per channel.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Recorded {
    /// Messages written per channel.
    pub messages: BTreeMap<Topic, u64>,
    /// Belief arenas that did not validate (skipped).
    pub bad_beliefs: u64,
}

/// The recorder's memory of the current steps, for their timings.
#[derive(Debug, Default)]
struct Steps {
    requested: BTreeMap<(u32, u32), u64>,
    acted: BTreeMap<(u32, u32), (u64, ActionMsg)>,
}

impl Steps {
    /// Forgets everything before `(episode, step)`.
    fn forget_before(&mut self, key: (u32, u32)) {
        self.requested = self.requested.split_off(&key);
        self.acted = self.acted.split_off(&key);
    }
}

struct Loop<'a, O: Output> {
    out: &'a mut O,
    now_ns: &'a dyn Fn() -> u64,
    recorded: Recorded,
    steps: Steps,
    error: Option<SinkError>,
    json: Vec<u8>,
}

impl<O: Output> Loop<'_, O> {
    fn put<T: Serialize>(&mut self, topic: Topic, publish_ns: Option<u64>, message: &T) {
        if self.error.is_some() || !self.out.wants(topic) {
            return;
        }
        let now = (self.now_ns)();
        self.json.clear();
        if let Err(source) = serde_json::to_writer(&mut self.json, message) {
            self.error = Some(SinkError::Json {
                topic: topic.name(),
                source,
            });
            return;
        }
        match self
            .out
            .write(topic, now, publish_ns.unwrap_or(now), &self.json)
        {
            Ok(()) => *self.recorded.messages.entry(topic).or_insert(0) += 1,
            Err(e) => self.error = Some(e),
        }
    }

    fn checked(&mut self) -> Result<(), RecordError> {
        match self.error.take() {
            Some(e) => Err(e.into()),
            None => Ok(()),
        }
    }

    /// Receives and writes every pending message of `M`'s stream; returns them.
    fn pass<M: Message + Serialize, T: Transport>(
        &mut self,
        t: &mut T,
    ) -> Result<Vec<M>, RecordError> {
        let mut got = Vec::new();
        t.receive(|m: M| got.push(m))?;
        for m in &got {
            self.put(Topic::Stream(M::STREAM), None, m);
        }
        self.checked()?;
        Ok(got)
    }

    fn drain<T: Transport>(&mut self, t: &mut T) -> Result<(), RecordError> {
        for request in self.pass::<PlanRequest, T>(t)? {
            let now = (self.now_ns)();
            self.steps
                .requested
                .insert((request.episode, request.step), now);
        }
        for action in self.pass::<ActionMsg, T>(t)? {
            let now = (self.now_ns)();
            self.steps
                .acted
                .insert((action.episode, action.step), (now, action));
        }
        self.pass::<StepOutcome, T>(t)?;
        self.pass::<WorldCommand, T>(t)?;
        self.pass::<WorldReply, T>(t)?;
        self.pass::<SimScore, T>(t)?;
        self.pass::<StepRequest, T>(t)?;
        self.pass::<Heartbeat, T>(t)?;
        self.pass::<Status, T>(t)?;
        self.pass::<EpisodeDone, T>(t)?;
        let wanted = |topic| self.out.wants(Topic::Stream(topic));
        let (want_depth, want_rgb) = (wanted(Stream::DepthFrame), wanted(Stream::RgbFrame));
        let want_belief = wanted(Stream::Belief);
        let mut depth = Vec::new();
        t.receive_frames(|f: &DepthFrame| {
            if want_depth {
                depth.push(RawImage::of_depth(f));
            }
        })?;
        for image in &depth {
            let capture = image.timestamp.ns();
            self.put(Topic::Stream(Stream::DepthFrame), Some(capture), image);
        }
        let mut rgb = Vec::new();
        t.receive_frames(|f: &RgbFrame| {
            if want_rgb {
                rgb.push(RawImage::of_rgb(f));
            }
        })?;
        for image in &rgb {
            let capture = image.timestamp.ns();
            self.put(Topic::Stream(Stream::RgbFrame), Some(capture), image);
        }
        if let Some(belief) = t.receive_belief()?.filter(|_| want_belief) {
            match belief.view() {
                Ok(view) => {
                    let summary = BeliefSummary::of(&view);
                    drop(belief);
                    self.put(Topic::Stream(Stream::Belief), None, &summary);
                }
                Err(error) => {
                    tracing::warn!(%error, "the recorder skipped a belief arena that does not validate");
                    self.recorded.bad_beliefs += 1;
                }
            }
        }
        self.checked()?;
        // Observations last: they close their steps.
        for observation in self.pass::<Observation, T>(t)? {
            self.close_step(&observation)?;
        }
        Ok(())
    }

    fn close_step(&mut self, observation: &Observation) -> Result<(), RecordError> {
        let key = (observation.episode, observation.step);
        let now = (self.now_ns)();
        if let Some((acted, action)) = self.steps.acted.get(&key) {
            let timing = StepTiming::of(
                action,
                self.steps.requested.get(&key).copied(),
                Some(*acted),
                now,
            );
            self.put(Topic::Timing, None, &timing);
            self.checked()?;
        }
        self.steps.forget_before(key);
        self.out.end_of_step()?;
        Ok(())
    }

    fn events(&mut self, events: &mpsc::Receiver<SupervisorEvent>) -> Result<(), RecordError> {
        while let Ok(event) = events.try_recv() {
            self.put(Topic::Supervisor, None, &event);
        }
        self.checked()
    }
}

/// Records from `t` into `out` until `quit` is set (then drains once more and returns what was
/// written; the caller finishes a file). `events` are the supervisor's; `now_ns` the wall
/// clock in ns since the Unix epoch.
pub fn record<T: Transport, O: Output>(
    t: &mut T,
    out: &mut O,
    events: &mpsc::Receiver<SupervisorEvent>,
    quit: &AtomicBool,
    now_ns: &dyn Fn() -> u64,
) -> Result<Recorded, RecordError> {
    subscribe_all(t)?;
    record_subscribed(t, out, events, quit, now_ns)
}

/// Subscribes `t` to every stream: from here on nothing published is missed (but what a
/// too-slow recorder's own buffer drops).
fn subscribe_all<T: Transport>(t: &mut T) -> Result<(), RecordError> {
    for stream in Stream::ALL {
        t.subscribe(stream)?;
    }
    Ok(())
}

/// [`record`] on a transport already subscribed to every stream.
fn record_subscribed<T: Transport, O: Output>(
    t: &mut T,
    out: &mut O,
    events: &mpsc::Receiver<SupervisorEvent>,
    quit: &AtomicBool,
    now_ns: &dyn Fn() -> u64,
) -> Result<Recorded, RecordError> {
    let mut recorder = Loop {
        out,
        now_ns,
        recorded: Recorded::default(),
        steps: Steps::default(),
        error: None,
        json: Vec::with_capacity(1 << 16),
    };
    loop {
        let stop = quit.load(Ordering::Relaxed);
        t.wait(if stop { Duration::ZERO } else { POLL })?;
        recorder.events(events)?;
        recorder.drain(t)?;
        if stop {
            return Ok(recorder.recorded);
        }
    }
}

/// The wall clock in ns since the Unix epoch.
pub fn wall_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// A running recorder of `robrl up --record` and `--live`.
pub struct RecorderThread {
    handle: std::thread::JoinHandle<Result<Recorded, RecordError>>,
    events: mpsc::Sender<SupervisorEvent>,
    quit: Arc<AtomicBool>,
}

impl RecorderThread {
    /// An observer that passes every record to `inner` and a copy to the recorder.
    pub fn observer<O: Observer>(&self, inner: O) -> Tee<O> {
        Tee {
            inner,
            events: self.events.clone(),
        }
    }

    /// Stops the recorder, lets it drain and finish the file; returns what it wrote (to the file
    /// and the live view).
    pub fn stop(self) -> Result<Recorded, RecordError> {
        self.quit.store(true, Ordering::Relaxed);
        drop(self.events);
        match self.handle.join() {
            Ok(result) => result,
            Err(_) => {
                tracing::error!("the recorder thread panicked");
                Ok(Recorded::default())
            }
        }
    }
}

/// Records the run `prefix` on a thread of its own over an iceoryx2 endpoint named `recorder`,
/// until [`RecorderThread::stop`], into the recording `file` (its path and the metadata written
/// as the record `robrl.run`; created here, failing at once if it cannot be) and the `live`
/// view.
pub fn spawn_recorder(
    prefix: RunPrefix,
    file: Option<(&Path, BTreeMap<String, String>)>,
    live: Option<LiveFeed>,
) -> Result<RecorderThread, RecordError> {
    let sink = match file {
        Some((path, metadata)) => {
            let mut sink = McapSink::create(path)?;
            sink.metadata(super::read::RUN_METADATA, metadata)?;
            sink.end_of_step()?;
            Some(sink)
        }
        None => None,
    };
    let (events, events_rx) = mpsc::channel();
    let quit = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&quit);
    // The thread says when it has subscribed to every stream (or why it could not): the
    // actors start only after that, so the recording holds the first step's frames too.
    let (ready_tx, ready_rx) = mpsc::sync_channel::<Option<RecordError>>(1);
    let handle = std::thread::Builder::new()
        .name("recorder".into())
        .spawn(move || {
            let mut out = (sink, live);
            let opened = Iceoryx2Transport::open(&prefix, "recorder")
                .map_err(RecordError::from)
                .and_then(|mut t| subscribe_all(&mut t).map(|()| t));
            let recorded = match opened {
                Ok(mut t) => {
                    let _ = ready_tx.send(None);
                    let recorded =
                        record_subscribed(&mut t, &mut out, &events_rx, &flag, &wall_ns);
                    if let Err(error) = &recorded {
                        // Said at once, not only when the run ends: the actors go on.
                        tracing::error!(
                            error = %crate::error_line::chain_line(error),
                            "the recorder stopped; the run goes on without it (the file reads up to its last complete step)"
                        );
                    }
                    recorded
                }
                Err(error) => {
                    let _ = ready_tx.send(Some(error));
                    Ok(Recorded::default())
                }
            };
            // The file is finished whatever stopped the loop: what was written stays readable.
            let finished = out.0.map(McapSink::finish).transpose();
            // After a failed loop the finish fails too (the same write error): said once.
            if let (Ok(_), Err(error)) = (&recorded, &finished) {
                tracing::error!(
                    error = %crate::error_line::chain_line(error),
                    "the recorder could not finish the recording"
                );
            }
            let recorded = recorded?;
            finished?;
            Ok(recorded)
        })
        .map_err(|e| RecordError::Sink(SinkError::Mcap(mcap::McapError::Io(e))))?;
    match ready_rx.recv() {
        Ok(None) => {}
        Ok(Some(error)) => {
            let _ = handle.join();
            return Err(error);
        }
        // The thread panicked before it said: joining it names nothing more.
        Err(mpsc::RecvError) => {
            return Err(RecordError::EndedBeforeSubscribing);
        }
    }
    Ok(RecorderThread {
        handle,
        events,
        quit,
    })
}

/// An [`Observer`] that also sends every record to the recorder.
pub struct Tee<O> {
    inner: O,
    events: mpsc::Sender<SupervisorEvent>,
}

impl<O: Observer> Observer for Tee<O> {
    fn record(&mut self, at: Duration, record: &Record) {
        self.inner.record(at, record);
        let _ = self.events.send(SupervisorEvent::of(at, record));
    }

    fn input(&mut self, at: Duration, input: &crate::supervisor::Input) {
        self.inner.input(at, input);
    }
}

#[cfg(test)]
#[path = "recorder_tests.rs"]
mod tests;
