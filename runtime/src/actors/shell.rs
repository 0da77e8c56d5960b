//! The actor shell: the one loop every actor process runs around its core, and the contract
//! between the two.
//!
//! **The contract** (copper-rs style `process(ctx, input, &mut output)`, the shell deciding):
//! the shell owns the transport. It receives every subscribed stream, decodes control messages,
//! drops those of another run (logged and counted per stream in [`OtherRunDrops`], the total
//! logged again when the actor ends), and hands the core typed [`Input`]s, one at a time and
//! in [`ActorCore::subscriptions`] order, then calls [`ActorCore::after_inputs`]; at most every
//! [`ShellSettings::stop_check`] it calls [`ActorCore::on_tick`]. Every call gets the injected
//! [`Time`] (cores never read a clock) and an [`Outbox`] the core fills with what to publish;
//! after each call the shell sends the outbox in order. The core's logic is thus a function of
//! its inputs and the time, tested without a transport (the test-only `harness` module drives
//! a core exactly like this loop does).
//!
//! **Zero copy stays**: frames and beliefs arrive borrowed or held in their samples (the planner
//! keeps the received belief and plans on it in place); what must be written in place into a
//! loaned sample (the world's camera frames, the learner's belief arena) is an [`Out::Do`] job,
//! which the shell hands back to [`ActorCore::perform`] with a [`Loan`] at its place in the
//! outbox, so the core renders or lays out straight into the outgoing sample. Jobs also order
//! effects after sends (perception saves its state only once its observation is out).
//!
//! Guarantees of the loop:
//! - It blocks in [`Transport::wait`] (an iceoryx2 WaitSet), never polls; it wakes for a
//!   pending sample, for the next heartbeat, or every [`ShellSettings::stop_check`] to look at
//!   the stop flag.
//! - A heartbeat goes out at start and then every [`ShellSettings::heartbeat`] while the
//!   actor waits or between the slices of a busy core ([`Flow::Busy`]: the learner replays its
//!   journal in slices); one call that computes for longer delays it (the supervisor's
//!   heartbeat timeout is set above the planning deadline). Heartbeats are the shell's alone.
//! - SIGTERM and SIGINT set the stop flag ([`stop_flag`]); the loop then returns
//!   [`Ended::Stopped`] at its next wake, within `stop_check` plus the core's current step.
//! - The core decides when the actor is done ([`Flow::Done`], e.g. the learner after the last
//!   episode); its outbox is sent first. Errors of the core or the transport end the loop with
//!   the error (what the core queued before failing is still sent).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

pub use super::error::ActorError;
pub use super::io::{Input, Loan, Msg, NoBelief, NoJob, Out, Outbox, Outlet, RealTime, Time};
use crate::transport::{Transport, Wake};
use crate::wire::Actor;
use crate::wire::{Heartbeat, PayloadKind, Stream};

/// What a core wants after a call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow {
    /// Keep going.
    Continue,
    /// More work is ready (e.g. replaying a journal): the shell beats if a heartbeat is due,
    /// serves the transport without waiting, and calls [`ActorCore::on_tick`] again at once. A
    /// core that computes for long splits the work into such slices, so its heartbeats go on.
    Busy,
    /// The actor's work is done: exit with status 0.
    Done,
}

/// An actor's logic, driven by the shell; `B` is the transport's received belief (only the
/// planner uses it; the other cores take any).
pub trait ActorCore<B> {
    /// What the core publishes in place or defers to its place in the outbox.
    type Job;

    /// Which actor it is.
    fn actor(&self) -> Actor;
    /// The run whose messages it takes (others are dropped by the shell).
    fn run(&self) -> u64;
    /// Streams it receives, in the order the shell hands a wake's inputs over.
    fn subscriptions(&self) -> &'static [Stream];
    /// Called once, after subscribing: what starts the work.
    fn start(&mut self, time: &dyn Time, out: &mut Outbox<Self::Job>) -> Result<Flow, ActorError>;
    /// One input of a wake.
    fn on_input(
        &mut self,
        input: Input<'_, B>,
        time: &dyn Time,
        out: &mut Outbox<Self::Job>,
    ) -> Result<(), ActorError>;
    /// After every input of a wake was handed over.
    fn after_inputs(
        &mut self,
        _time: &dyn Time,
        _out: &mut Outbox<Self::Job>,
    ) -> Result<Flow, ActorError> {
        Ok(Flow::Continue)
    }
    /// After every wait, at most [`ShellSettings::stop_check`] apart: for timeouts of the
    /// core's own (a step whose data never came).
    fn on_tick(
        &mut self,
        _time: &dyn Time,
        _out: &mut Outbox<Self::Job>,
    ) -> Result<Flow, ActorError> {
        Ok(Flow::Continue)
    }
    /// Performs `job` at its place in the outbox, writing in place into `loan`; what it
    /// queues in `out` is sent right after.
    fn perform(
        &mut self,
        job: Self::Job,
        loan: &mut dyn Loan,
        time: &dyn Time,
        out: &mut Outbox<Self::Job>,
    ) -> Result<(), ActorError>;
}

/// How the shell paces itself.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ShellSettings {
    /// Heartbeat period.
    pub heartbeat: Duration,
    /// Longest wait before looking at the stop flag.
    pub stop_check: Duration,
    /// After the core is done, how long the actor stays (beating, its publishers alive) for
    /// SIGTERM before it exits on its own; either way it ends [`Ended::Done`]. A subscriber
    /// that had not yet connected to a publisher loses the publisher's samples once the
    /// process is gone, so a supervised learner waits here until the supervisor, having read
    /// its last report, tells it to go. Zero (the default) exits at once.
    pub linger: Duration,
}

impl Default for ShellSettings {
    fn default() -> Self {
        Self {
            heartbeat: Duration::from_millis(500),
            stop_check: Duration::from_millis(100),
            linger: Duration::ZERO,
        }
    }
}

impl ShellSettings {
    /// The settings of an actor run by the supervisor: it lingers up to 5 s once done.
    pub fn supervised() -> Self {
        Self {
            linger: Duration::from_secs(5),
            ..Self::default()
        }
    }
}

/// How the loop ended (without an error).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ended {
    /// The core said it is done.
    Done,
    /// The stop flag was set.
    Stopped,
}

/// A flag set by SIGTERM and SIGINT.
pub fn stop_flag() -> std::io::Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(signal, Arc::clone(&flag))?;
    }
    Ok(flag)
}

/// Sends `out` through `outlet` in order, performing the core's jobs at their places (what a
/// job queues is sent right after it).
pub fn flush<B, C: ActorCore<B> + ?Sized, O: Outlet>(
    core: &mut C,
    out: &mut Outbox<C::Job>,
    outlet: &mut O,
    time: &dyn Time,
) -> Result<(), ActorError> {
    let mut queue: std::collections::VecDeque<Out<C::Job>> = out.take().into();
    while let Some(item) = queue.pop_front() {
        match item {
            Out::Send(msg) => outlet.send_msg(&msg)?,
            Out::Do(job) => {
                let mut follow = Outbox::new();
                core.perform(job, outlet, time, &mut follow)?;
                for item in follow.take().into_iter().rev() {
                    queue.push_front(item);
                }
            }
        }
    }
    Ok(())
}

/// Sends what a call queued, then passes its result on (a failed call's outbox is still sent;
/// the call's error wins over a send's).
pub fn settle<B, C: ActorCore<B> + ?Sized, O: Outlet, R>(
    core: &mut C,
    result: Result<R, ActorError>,
    out: &mut Outbox<C::Job>,
    outlet: &mut O,
    time: &dyn Time,
) -> Result<R, ActorError> {
    let flushed = flush(core, out, outlet, time);
    let value = result?;
    flushed?;
    Ok(value)
}

/// Messages of another run the shell dropped, per stream (they never reach the core).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct OtherRunDrops {
    counts: [u64; Stream::COUNT],
}

impl OtherRunDrops {
    /// Counts one dropped message of `stream`; returns the total so far.
    fn record(&mut self, stream: Stream) -> u64 {
        self.counts[stream.index()] += 1;
        self.total()
    }

    /// Dropped messages of `stream`.
    pub fn on(&self, stream: Stream) -> u64 {
        self.counts[stream.index()]
    }

    /// Dropped messages of every stream.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }
}

/// Hands `core` one input; a message of another run is dropped, logged and counted in `drops`.
pub fn deliver<B, C: ActorCore<B> + ?Sized>(
    core: &mut C,
    input: Input<'_, B>,
    time: &dyn Time,
    out: &mut Outbox<C::Job>,
    drops: &mut OtherRunDrops,
) -> Result<(), ActorError> {
    if let Input::Message(msg) = &input
        && let Some(run) = msg.run()
        && run != core.run()
    {
        let dropped = drops.record(msg.stream());
        tracing::warn!(
            stream = %msg.stream(),
            run,
            ours = core.run(),
            dropped,
            "message of another run: dropped"
        );
        return Ok(());
    }
    core.on_input(input, time, out)
}

/// Receives everything `wake` brought and hands it to `core` (see the module's contract).
fn take_inputs<T: Transport, C: ActorCore<T::Belief>>(
    transport: &mut T,
    core: &mut C,
    wake: Wake,
    time: &dyn Time,
    out: &mut Outbox<C::Job>,
    drops: &mut OtherRunDrops,
) -> Result<(), ActorError> {
    for &stream in core.subscriptions() {
        let mut result = Ok(());
        match stream.payload() {
            PayloadKind::Bytes => {
                let mut messages = Vec::new();
                Msg::receive_from(transport, stream, |m| messages.push(m))?;
                for msg in messages {
                    deliver(core, Input::Message(msg), time, out, drops)?;
                }
            }
            PayloadKind::Frame if stream == Stream::DepthFrame => {
                transport.receive_frames(|f: &crate::wire::DepthFrame| {
                    if result.is_ok() {
                        result = deliver(core, Input::Depth(f), time, out, drops);
                    }
                })?;
            }
            PayloadKind::Frame => {
                transport.receive_frames(|f: &crate::wire::RgbFrame| {
                    if result.is_ok() {
                        result = deliver(core, Input::Rgb(f), time, out, drops);
                    }
                })?;
            }
            PayloadKind::Belief => {
                if wake.contains(stream)
                    && let Some(belief) = transport.receive_belief()?
                {
                    deliver(core, Input::Belief(belief), time, out, drops)?;
                }
            }
        }
        result?;
    }
    Ok(())
}

/// One wake of `core` over `transport`, as [`run`] handles it: the inputs `wake` brought,
/// [`ActorCore::after_inputs`], then the outbox sent (messages of another run are dropped
/// uncounted: [`run`] counts them).
pub fn wake_once<T: Transport, C: ActorCore<T::Belief>>(
    transport: &mut T,
    core: &mut C,
    wake: Wake,
    time: &dyn Time,
) -> Result<Flow, ActorError> {
    wake_counting(transport, core, wake, time, &mut OtherRunDrops::default())
}

/// [`wake_once`], counting dropped messages of another run in `drops`.
fn wake_counting<T: Transport, C: ActorCore<T::Belief>>(
    transport: &mut T,
    core: &mut C,
    wake: Wake,
    time: &dyn Time,
    drops: &mut OtherRunDrops,
) -> Result<Flow, ActorError> {
    let mut out = Outbox::new();
    let taken = take_inputs(transport, core, wake, time, &mut out, drops)
        .and_then(|()| core.after_inputs(time, &mut out));
    settle(core, taken, &mut out, transport, time)
}

/// Runs `core` on `transport` until it is done, `stop` is set, or an error; the messages of
/// another run it dropped are logged when it ends, however it ends.
pub fn run<T: Transport, C: ActorCore<T::Belief>>(
    transport: &mut T,
    core: &mut C,
    stop: &AtomicBool,
    settings: ShellSettings,
) -> Result<Ended, ActorError> {
    let actor = core.actor();
    let span = tracing::info_span!("actor", name = actor.name());
    let _entered = span.enter();
    let mut drops = OtherRunDrops::default();
    let ended = run_counting(transport, core, stop, settings, &mut drops);
    if drops.total() > 0 {
        tracing::warn!(
            dropped = drops.total(),
            "ended: messages of another run were dropped"
        );
    }
    ended
}

fn run_counting<T: Transport, C: ActorCore<T::Belief>>(
    transport: &mut T,
    core: &mut C,
    stop: &AtomicBool,
    settings: ShellSettings,
    drops: &mut OtherRunDrops,
) -> Result<Ended, ActorError> {
    let actor = core.actor();
    for &stream in core.subscriptions() {
        transport.subscribe(stream)?;
    }
    let time = RealTime::start();
    let pid = std::process::id();
    let mut seq = 0u64;
    let mut beat = |t: &mut T| -> Result<Duration, ActorError> {
        t.send(&Heartbeat { actor, pid, seq })?;
        seq += 1;
        Ok(time.now() + settings.heartbeat)
    };
    let mut next_beat = beat(transport)?;
    tracing::info!(pid, "started");
    let mut out = Outbox::new();
    let started = core.start(&time, &mut out);
    let mut flow = settle(core, started, &mut out, transport, &time)?;
    if flow == Flow::Done {
        return linger(transport, stop, &settings, &time, &mut beat);
    }
    loop {
        if stop.load(Ordering::Relaxed) {
            tracing::info!("stopping on signal");
            return Ok(Ended::Stopped);
        }
        let timeout = if flow == Flow::Busy {
            Duration::ZERO
        } else {
            next_beat
                .saturating_sub(time.now())
                .min(settings.stop_check)
        };
        let wake = transport.wait(timeout)?;
        if time.now() >= next_beat {
            next_beat = beat(transport)?;
        }
        if !wake.is_timeout() && wake_counting(transport, core, wake, &time, drops)? == Flow::Done {
            return linger(transport, stop, &settings, &time, &mut beat);
        }
        let ticked = core.on_tick(&time, &mut out);
        flow = settle(core, ticked, &mut out, transport, &time)?;
        if flow == Flow::Done {
            return linger(transport, stop, &settings, &time, &mut beat);
        }
    }
}

/// A done actor stays up to `settings.linger`, beating, until `stop` is set; it ends
/// [`Ended::Done`] either way (its work is complete). Inputs are left unread.
fn linger<T: Transport>(
    transport: &mut T,
    stop: &AtomicBool,
    settings: &ShellSettings,
    time: &RealTime,
    beat: &mut impl FnMut(&mut T) -> Result<Duration, ActorError>,
) -> Result<Ended, ActorError> {
    tracing::info!(linger = ?settings.linger, "done");
    let until = time.now() + settings.linger;
    let mut next_beat = time.now();
    while !stop.load(Ordering::Relaxed) {
        let now = time.now();
        if now >= until {
            tracing::info!("not told to go within the linger: exiting");
            break;
        }
        if now >= next_beat {
            next_beat = beat(transport)?;
        }
        let timeout = until
            .min(next_beat)
            .saturating_sub(now)
            .min(settings.stop_check);
        std::thread::sleep(timeout);
    }
    Ok(Ended::Done)
}

#[cfg(test)]
#[path = "shell_tests.rs"]
mod tests;
