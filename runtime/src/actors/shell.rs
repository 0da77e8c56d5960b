//! The actor shell: the one loop every actor process runs around its core.
//!
//! Guarantees:
//! - The loop blocks in [`Transport::wait`] (an iceoryx2 WaitSet), never polls; it wakes for a
//!   pending sample, for the next heartbeat, or every [`ShellSettings::stop_check`] to look at
//!   the stop flag.
//! - A heartbeat goes out at start and then every [`ShellSettings::heartbeat`] while the
//!   actor waits (a core that computes for longer delays it: the supervisor's heartbeat
//!   timeout is set above the planning deadline).
//! - SIGTERM and SIGINT set the stop flag ([`stop_flag`]); the loop then returns
//!   [`Ended::Stopped`] at its next wake, within `stop_check` plus the core's current step.
//! - The core decides when the actor is done ([`Flow::Done`], e.g. the learner after the last
//!   episode); errors of the core or the transport end the loop with the error.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use crate::store::StateFileError;
use crate::transport::{Transport, TransportError, Wake};
use crate::wire::Actor;
use crate::wire::{Heartbeat, Stream};

/// What a core wants after handling a wake.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow {
    /// Keep going.
    Continue,
    /// The actor's work is done: exit with status 0.
    Done,
}

/// A failure that ends an actor.
#[derive(Debug, thiserror::Error)]
pub enum ActorError {
    /// The transport failed.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The core cannot go on.
    #[error("{0}")]
    Core(String),
    /// The actor's state file could not be read or written.
    #[error(transparent)]
    State(#[from] StateFileError),
    /// The learner's journal could not be opened or appended to.
    #[error(transparent)]
    Journal(#[from] crate::store::JournalError),
    /// A directory or file of the run could not be made or written.
    #[error("{}", path.display())]
    Io {
        /// The directory or file.
        path: std::path::PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
}

impl ActorError {
    /// A core failure described by `what`.
    pub fn core(what: impl Into<String>) -> Self {
        ActorError::Core(what.into())
    }
}

/// An actor's logic, driven by the shell.
pub trait ActorCore<T: Transport> {
    /// Which actor it is.
    fn actor(&self) -> Actor;
    /// Streams it receives.
    fn subscriptions(&self) -> &'static [Stream];
    /// Called once, after subscribing (publish what starts the work).
    fn start(&mut self, transport: &mut T) -> Result<Flow, ActorError>;
    /// Called when a subscribed stream has pending samples (`wake` says which).
    fn on_wake(&mut self, transport: &mut T, wake: Wake) -> Result<Flow, ActorError>;
    /// Called after every wait, at most [`ShellSettings::stop_check`] apart, with the time:
    /// for timeouts of the core's own (a step whose data never came).
    fn on_tick(&mut self, _transport: &mut T, _now: Instant) -> Result<Flow, ActorError> {
        Ok(Flow::Continue)
    }
}

/// How the shell paces itself.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ShellSettings {
    /// Heartbeat period.
    pub heartbeat: Duration,
    /// Longest wait before looking at the stop flag.
    pub stop_check: Duration,
}

impl Default for ShellSettings {
    fn default() -> Self {
        Self {
            heartbeat: Duration::from_millis(500),
            stop_check: Duration::from_millis(100),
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

/// Runs `core` on `transport` until it is done, `stop` is set, or an error.
pub fn run<T: Transport, C: ActorCore<T>>(
    transport: &mut T,
    core: &mut C,
    stop: &AtomicBool,
    settings: ShellSettings,
) -> Result<Ended, ActorError> {
    let actor = core.actor();
    let span = tracing::info_span!("actor", name = actor.name());
    let _entered = span.enter();
    for &stream in core.subscriptions() {
        transport.subscribe(stream)?;
    }
    let pid = std::process::id();
    let mut seq = 0u64;
    let mut beat = |t: &mut T| -> Result<Instant, ActorError> {
        t.send(&Heartbeat { actor, pid, seq })?;
        seq += 1;
        Ok(Instant::now() + settings.heartbeat)
    };
    let mut next_beat = beat(transport)?;
    tracing::info!(pid, "started");
    if core.start(transport)? == Flow::Done {
        return Ok(Ended::Done);
    }
    loop {
        if stop.load(Ordering::Relaxed) {
            tracing::info!("stopping on signal");
            return Ok(Ended::Stopped);
        }
        let timeout = next_beat
            .saturating_duration_since(Instant::now())
            .min(settings.stop_check);
        let wake = transport.wait(timeout)?;
        if Instant::now() >= next_beat {
            next_beat = beat(transport)?;
        }
        if !wake.is_timeout() && core.on_wake(transport, wake)? == Flow::Done {
            tracing::info!("done");
            return Ok(Ended::Done);
        }
        if core.on_tick(transport, Instant::now())? == Flow::Done {
            tracing::info!("done");
            return Ok(Ended::Done);
        }
    }
}
