//! What an actor core takes and gives (the shell's contract, see [`super::shell`]): typed
//! [`Input`]s, the injected [`Time`], and the [`Outbox`] of what to publish, which the shell
//! sends in order.
//!
//! Guarantees:
//! - A core sees no transport: control messages arrive decoded ([`Msg`]), frames and beliefs
//!   borrowed or held in place, and what it publishes goes into its [`Outbox`].
//! - Publications that fill a loaned sample in place (camera frames, the belief arena) are
//!   [`Out::Do`] jobs: the shell hands the job back to the core's
//!   [`super::shell::ActorCore::perform`] together with a [`Loan`] at the job's place in the
//!   outbox, so the core writes straight into the outgoing sample. The same mechanism orders
//!   effects after sends (perception saves its state only after the observation is out).
//! - Cores read time only through [`Time`]; tests hand them a [`ManualTime`].

use std::cell::Cell;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use robrl_actors::clock::Clock;

use crate::transport::{Transport, TransportError};
use crate::wire::{
    ActionMsg, ArenaInput, BeliefHeader, DepthFrame, EpisodeDone, Heartbeat, Observation,
    PlanRequest, RgbFrame, SimScore, Status, StepOutcome, StepRequest, Stream, WorldCommand,
    WorldReply,
};

/// The time a core is handed: monotonic time since the actor started, and the wall clock.
pub trait Time {
    /// Monotonic time since the actor's start (deadlines, durations).
    fn now(&self) -> Duration;
    /// Nanoseconds since the Unix epoch on the wall clock (only for the hand-off figures,
    /// which compare stamps of two processes).
    fn wall_ns(&self) -> u64;
}

/// The real clocks (the shell's).
#[derive(Clone, Copy, Debug)]
pub struct RealTime {
    origin: Instant,
}

impl RealTime {
    /// Clocks whose monotonic origin is now.
    pub fn start() -> Self {
        Self {
            origin: Instant::now(),
        }
    }
}

impl Time for RealTime {
    fn now(&self) -> Duration {
        self.origin.elapsed()
    }

    fn wall_ns(&self) -> u64 {
        SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64)
    }
}

/// Time set by hand (tests): it moves only when told to ([`ManualTime::advance`], or by a
/// fixed amount at every reading once [`ManualTime::tick_per_read`] is set).
#[derive(Debug, Default)]
pub struct ManualTime {
    now: Cell<Duration>,
    wall_ns: Cell<u64>,
    /// How far each reading of the clock moves it on (zero: only [`Self::advance`] does).
    per_read: Cell<Duration>,
}

impl ManualTime {
    /// Time zero, wall clock at zero.
    pub fn new() -> Self {
        Self::default()
    }

    /// Moves both clocks on by `by`.
    pub fn advance(&self, by: Duration) {
        self.now.set(self.now.get() + by);
        self.wall_ns.set(self.wall_ns.get() + by.as_nanos() as u64);
    }

    /// From now on every reading of the monotonic clock moves both clocks on by `by`: work
    /// between two readings (a belief update) takes time, as it does on a real clock.
    pub fn tick_per_read(&self, by: Duration) {
        self.per_read.set(by);
    }
}

impl Time for ManualTime {
    fn now(&self) -> Duration {
        let now = self.now.get();
        self.advance(self.per_read.get());
        now
    }

    fn wall_ns(&self) -> u64 {
        self.wall_ns.get()
    }
}

/// A [`Time`]'s monotonic clock as the [`Clock`] the pure cores (the planner's search) take.
#[derive(Clone, Copy)]
pub struct MonotonicOf<'a>(pub &'a dyn Time);

impl Clock for MonotonicOf<'_> {
    fn now(&self) -> Duration {
        self.0.now()
    }
}

macro_rules! messages {
    ($($name:ident),* $(,)?) => {
        /// A control message of any stream, decoded.
        #[derive(Clone, Debug, PartialEq)]
        #[allow(missing_docs)]
        pub enum Msg {
            $($name($name),)*
        }

        $(impl From<$name> for Msg {
            fn from(m: $name) -> Self {
                Msg::$name(m)
            }
        })*

        impl Msg {
            /// Its stream.
            pub fn stream(&self) -> Stream {
                use crate::wire::Message;
                match self {
                    $(Msg::$name(_) => $name::STREAM,)*
                }
            }

            /// Encodes and publishes it.
            pub fn send_on<T: Transport>(&self, t: &mut T) -> Result<(), TransportError> {
                match self {
                    $(Msg::$name(m) => t.send(m),)*
                }
            }

            /// Decodes every pending message of `stream` into `each` (rejections are counted by
            /// the transport); a stream that carries no control messages delivers nothing.
            pub fn receive_from<T: Transport>(
                t: &mut T,
                stream: Stream,
                mut each: impl FnMut(Msg),
            ) -> Result<usize, TransportError> {
                use crate::wire::Message;
                $(if stream == $name::STREAM {
                    return t.receive(|m: $name| each(Msg::$name(m)));
                })*
                Ok(0)
            }
        }
    };
}

messages!(
    PlanRequest,
    ActionMsg,
    StepOutcome,
    Observation,
    Heartbeat,
    Status,
    WorldCommand,
    WorldReply,
    EpisodeDone,
    SimScore,
    StepRequest,
);

impl Msg {
    /// The run it belongs to (`None`: a message of no run, a heartbeat or a status line).
    pub fn run(&self) -> Option<u64> {
        match self {
            Msg::PlanRequest(m) => Some(m.run),
            Msg::ActionMsg(m) => Some(m.run),
            Msg::StepOutcome(m) => Some(m.run),
            Msg::Observation(m) => Some(m.run),
            Msg::WorldCommand(m) => Some(m.run),
            Msg::WorldReply(m) => Some(m.run),
            Msg::EpisodeDone(m) => Some(m.run),
            Msg::SimScore(m) => Some(m.run),
            Msg::StepRequest(m) => Some(m.run),
            Msg::Heartbeat(_) | Msg::Status(_) => None,
        }
    }
}

/// One input of a core, as the shell received it.
#[derive(Debug)]
pub enum Input<'a, B> {
    /// A control message of this run.
    Message(Msg),
    /// A depth frame, borrowed in place from its sample.
    Depth(&'a DepthFrame),
    /// An RGB frame, borrowed in place from its sample.
    Rgb(&'a RgbFrame),
    /// The newest belief, held in place (it pins its sample as long as the core keeps it).
    Belief(B),
}

/// For cores that receive no belief.
#[derive(Debug)]
pub enum NoBelief {}

/// For cores that publish nothing in place and defer nothing.
#[derive(Debug)]
pub enum NoJob {}

/// One item of an [`Outbox`].
#[derive(Debug)]
pub enum Out<J> {
    /// A control message to send.
    Send(Msg),
    /// A job of the core to perform here, in order: an in-place publication or a deferred
    /// effect ([`super::shell::ActorCore::perform`]).
    Do(J),
}

/// What a core wants published, in order.
#[derive(Debug)]
pub struct Outbox<J> {
    items: Vec<Out<J>>,
}

impl<J> Default for Outbox<J> {
    fn default() -> Self {
        Self { items: Vec::new() }
    }
}

impl<J> Outbox<J> {
    /// An empty outbox.
    pub fn new() -> Self {
        Self::default()
    }

    /// Queues a control message.
    pub fn send(&mut self, msg: impl Into<Msg>) {
        self.items.push(Out::Send(msg.into()));
    }

    /// Queues a job of the core.
    pub fn then(&mut self, job: J) {
        self.items.push(Out::Do(job));
    }

    /// Nothing queued.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// The queued items, in order.
    pub fn items(&self) -> &[Out<J>] {
        &self.items
    }

    /// Takes the queued items, in order.
    pub fn take(&mut self) -> Vec<Out<J>> {
        std::mem::take(&mut self.items)
    }

    /// The queued control messages, in order.
    pub fn messages(&self) -> impl Iterator<Item = &Msg> {
        self.items.iter().filter_map(|item| match item {
            Out::Send(m) => Some(m),
            Out::Do(_) => None,
        })
    }
}

/// Loaned outgoing samples: a core fills them in place in [`super::shell::ActorCore::perform`].
pub trait Loan {
    /// Publishes a depth frame filled in place by `fill` (from a zeroed frame).
    fn depth_frame(&mut self, fill: &mut dyn FnMut(&mut DepthFrame)) -> Result<(), TransportError>;
    /// Publishes an RGB frame filled in place by `fill` (from a zeroed frame).
    fn rgb_frame(&mut self, fill: &mut dyn FnMut(&mut RgbFrame)) -> Result<(), TransportError>;
    /// Lays `input` out straight into the outgoing belief sample and publishes it.
    fn belief(&mut self, input: &ArenaInput<'_>) -> Result<BeliefHeader, TransportError>;
}

/// Where the shell puts an outbox: a transport, or a test's recorder.
pub trait Outlet: Loan {
    /// Sends a control message.
    fn send_msg(&mut self, msg: &Msg) -> Result<(), TransportError>;
}

impl<T: Transport> Loan for T {
    fn depth_frame(&mut self, fill: &mut dyn FnMut(&mut DepthFrame)) -> Result<(), TransportError> {
        self.publish_frame(|f: &mut DepthFrame| fill(f))
    }

    fn rgb_frame(&mut self, fill: &mut dyn FnMut(&mut RgbFrame)) -> Result<(), TransportError> {
        self.publish_frame(|f: &mut RgbFrame| fill(f))
    }

    fn belief(&mut self, input: &ArenaInput<'_>) -> Result<BeliefHeader, TransportError> {
        self.publish_belief(input)
    }
}

impl<T: Transport> Outlet for T {
    fn send_msg(&mut self, msg: &Msg) -> Result<(), TransportError> {
        msg.send_on(self)
    }
}
