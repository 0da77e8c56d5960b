//! The transport: how an actor shell publishes, receives and waits, independent of iceoryx2.
//!
//! [`Transport`] has two implementations with the same observable behaviour, checked by one
//! conformance suite (`runtime/tests/transport_conformance.rs`):
//! - [`iceoryx2::Iceoryx2Transport`]: shared memory between processes (the robot);
//! - [`inproc::InprocTransport`]: threads of one process (tests of actor shells).
//!
//! Guarantees of every implementation:
//! - A transport is one actor's endpoint and lives on one thread (iceoryx2 ports are `!Send`).
//! - Streams, payload types and QoS come from [`crate::wire`]; the service namespace comes from a
//!   [`RunPrefix`]: endpoints of one prefix see each other, endpoints of different prefixes never.
//! - Every stream keeps its last sample for a late subscriber. For iceoryx2 the sample reaches it
//!   once the publisher next publishes or [`Transport::wait`]s (publishers service "subscriber
//!   connected" events there); in-process it is there at once. Either way the subscriber is then
//!   woken like for any sample.
//! - Subscriber buffers are bounded ([`crate::wire::services::qos`]); on overflow the oldest
//!   sample is dropped, a publisher never blocks.
//! - Publishing wakes the subscribers' [`Transport::wait`]; waiting blocks (never polls) until
//!   a subscribed stream has a pending sample or the timeout passed, and returns at once if one
//!   is already pending, so nothing published before the call is missed. Spurious
//!   notifications are consumed and never reported.
//! - Control frames that do not decode are counted in [`Transport::rejections`] and skipped by
//!   [`Transport::receive`]; no received frame can make a transport panic.
//!
//! Measuring a hand-off (nothing here times itself; tests never assert timings): ping-pong a
//! small control message between two endpoints and read one clock around the round trip (half
//! of it is publish, notify, wake, receive), with event-driven waits only (busy-polling looks
//! faster on an idle machine and is far slower under contention). For the belief, time
//! `publish_belief` + `receive_belief` + `view` apart from the arena layout and digest.

pub mod iceoryx2;
pub mod inproc;
pub mod shared_sets;

use std::time::Duration;

use crate::wire::services::{IpcOp, ServiceError};
use crate::wire::{
    ArenaError, ArenaInput, ArenaView, BeliefHeader, Frame, Message, Rejections, RunPrefix, Stream,
    WireError, WrongPayload,
};

/// A failure of the transport itself (never one of a received message: those are rejections).
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// Opening a service or a port failed, or an iceoryx2 call failed.
    #[error(transparent)]
    Service(#[from] ServiceError),
    /// A stream used with the wrong payload kind.
    #[error(transparent)]
    WrongPayload(#[from] WrongPayload),
    /// Receiving from a stream without [`Transport::subscribe`] first.
    #[error("not subscribed to {0}")]
    NotSubscribed(Stream),
    /// A belief arena that could not be laid out.
    #[error("belief arena: {0}")]
    Arena(#[from] ArenaError),
    /// A message that could not be encoded.
    #[error(transparent)]
    Encode(#[from] WireError),
    /// Another endpoint panicked while holding the in-process bus.
    #[error("the in-process bus was poisoned by a panicking endpoint")]
    Poisoned,
    /// The iceoryx2 root cannot be made private to this user (e.g. another user owns it).
    #[error("iceoryx2 root: {0}")]
    PrivateRoot(#[from] crate::store::private::PrivateError),
    /// The run's shared memory could not be made private to this user.
    #[error("making the run's shared memory private: {0}")]
    PrivateSegments(#[from] crate::wire::services::RunFilesError),
}

impl TransportError {
    pub(crate) fn ipc<E: std::error::Error + Send + Sync + 'static>(
        op: IpcOp,
        stream: Stream,
    ) -> impl FnOnce(E) -> TransportError {
        move |e| TransportError::Service(ServiceError::ipc(op, stream)(e))
    }
}

/// Which subscribed streams have pending samples after a [`Transport::wait`]; empty on timeout.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Wake(u16);

impl Wake {
    /// Nothing became pending before the timeout.
    pub fn is_timeout(&self) -> bool {
        self.0 == 0
    }

    /// `stream` has pending samples.
    pub fn contains(&self, stream: Stream) -> bool {
        self.0 & (1 << stream.index()) != 0
    }

    /// Marks `stream`.
    pub fn insert(&mut self, stream: Stream) {
        self.0 |= 1 << stream.index();
    }

    /// The streams with pending samples.
    pub fn streams(&self) -> impl Iterator<Item = Stream> + '_ {
        Stream::ALL.into_iter().filter(|s| self.contains(*s))
    }
}

/// A received belief, held as long as the receiver likes (it pins one sample of the belief
/// service's `subscriber_borrowed` budget).
pub trait BeliefSample {
    /// The header as published.
    fn header(&self) -> &BeliefHeader;

    /// The arena floats, in place.
    fn payload(&self) -> &[f32];

    /// Validates the arena (digest included) and borrows it.
    fn view(&self) -> Result<ArenaView<'_>, ArenaError> {
        crate::wire::arena::read_arena(self.header(), self.payload())
    }

    /// Validates the arena's structure (not the digest, see
    /// [`crate::wire::arena::read_arena_structure`]) and borrows it.
    fn view_structure(&self) -> Result<ArenaView<'_>, ArenaError> {
        crate::wire::arena::read_arena_structure(self.header(), self.payload())
    }
}

/// One actor's endpoint. Publishing on a stream creates its publisher on first use; receiving
/// requires [`Transport::subscribe`].
pub trait Transport {
    /// A received belief.
    type Belief: BeliefSample;

    /// The run prefix (the namespace of all services).
    fn prefix(&self) -> &RunPrefix;

    /// Starts receiving `stream` (idempotent). The stream's last sample, if any, arrives as a
    /// late-subscriber history sample.
    fn subscribe(&mut self, stream: Stream) -> Result<(), TransportError>;

    /// Publishes a control frame on `stream` and notifies its subscribers.
    fn publish_bytes(&mut self, stream: Stream, bytes: &[u8]) -> Result<(), TransportError>;

    /// Hands every pending frame of `stream` to `each`, oldest first; returns how many.
    fn receive_bytes(
        &mut self,
        stream: Stream,
        each: impl FnMut(&[u8]),
    ) -> Result<usize, TransportError>;

    /// Publishes a frame filled in place by `fill` (which starts from a zeroed frame with its
    /// width and height set).
    fn publish_frame<F: Frame>(&mut self, fill: impl FnOnce(&mut F)) -> Result<(), TransportError>;

    /// Hands every pending frame of `F` to `each`, oldest first, borrowed in place.
    fn receive_frames<F: Frame>(&mut self, each: impl FnMut(&F)) -> Result<usize, TransportError>;

    /// Lays `input` out as an arena directly in the outgoing sample and publishes it.
    fn publish_belief(&mut self, input: &ArenaInput<'_>) -> Result<BeliefHeader, TransportError>;

    /// The newest pending belief (older pending ones are released), if any.
    fn receive_belief(&mut self) -> Result<Option<Self::Belief>, TransportError>;

    /// Blocks until a subscribed stream has a pending sample or `timeout` passes; returns the
    /// streams with pending samples (empty on timeout). Publishers on this endpoint serve late
    /// subscribers meanwhile, so an actor that only publishes still calls it in its loop.
    fn wait(&mut self, timeout: Duration) -> Result<Wake, TransportError>;

    /// Control frames rejected so far.
    fn rejections(&self) -> &Rejections;

    /// For [`Transport::receive`] to count rejections.
    fn rejections_mut(&mut self) -> &mut Rejections;

    /// Encodes and publishes a control message.
    fn send<M: Message>(&mut self, msg: &M) -> Result<(), TransportError> {
        let bytes = crate::wire::encode(msg)?;
        self.publish_bytes(M::STREAM, &bytes)
    }

    /// Decodes every pending message of `M`'s stream into `each`; frames that do not decode are
    /// counted in [`Transport::rejections`] and skipped. Returns the messages delivered.
    fn receive<M: Message>(&mut self, mut each: impl FnMut(M)) -> Result<usize, TransportError> {
        let mut rejected = Vec::new();
        let mut delivered = 0;
        self.receive_bytes(M::STREAM, |bytes| match crate::wire::decode::<M>(bytes) {
            Ok(msg) => {
                delivered += 1;
                each(msg);
            }
            Err(e) => rejected.push(e),
        })?;
        for e in &rejected {
            tracing::warn!(stream = %M::STREAM, error = %e, "rejected a control frame");
            self.rejections_mut().record(M::STREAM, e);
        }
        Ok(delivered)
    }
}
