//! The iceoryx2 transport: shared memory between the actor processes of one run.
//!
//! Guarantees: one node per endpoint with an explicit config ([`services::iceoryx_config_at`]:
//! the run's own file prefix, the run's root in the runtime directory
//! ([`services::ipc_root`]), no config file lookup); a WaitSet with signal handling
//! disabled (the actor handles SIGTERM itself); waits block in the WaitSet with a deadline and
//! consume every notification in the callback, so nothing spins; publishers service "subscriber
//! connected" events whenever they wait, handing late subscribers their history sample; every
//! send is followed by a notification on the stream's `ready` event service. Before its node,
//! an endpoint makes the runtime directory and the iceoryx2 root in it fit for the run
//! (`store::private::prepare_ipc_root`: refusing one another user owns); after
//! it, the run's shared memory is `0600` ([`services::restrict_run_segments`]).
//!
//! A sample is delivered into the subscriber's queue at `send`, but the subscriber maps the
//! publisher's memory only when it next receives or waits: samples of a publisher that is gone
//! by then can be lost. Actors keep their publishers for their whole life, and every step
//! message is idempotent and re-requested on a deadline, so this only matters to tests.
//!
//! The endpoint is `!Send` (iceoryx2 `ipc::Service` ports are): create it on the thread that uses
//! it and bridge to other threads (or tokio) with channels.

use std::any::Any;
use std::fmt::Debug;
use std::time::{Duration, Instant};

use ::iceoryx2::port::ReceiveError;
use ::iceoryx2::port::listener::Listener;
use ::iceoryx2::port::notifier::Notifier;
use ::iceoryx2::port::publisher::Publisher;
use ::iceoryx2::port::subscriber::Subscriber;
use ::iceoryx2::port::update_connections::{ConnectionFailure, UpdateConnections};
use ::iceoryx2::prelude::*;
use ::iceoryx2::sample::Sample;
use ::iceoryx2::sample_mut::SampleMut;

use super::{BeliefSample, Transport, TransportError, Wake};
use crate::wire::arena::write_arena;
use crate::wire::services::{self, CONTROL_INITIAL_BYTES, IpcOp, ServiceError, qos};
use crate::wire::{
    ArenaInput, BeliefHeader, DepthFrame, Frame, PayloadKind, Rejections, RgbFrame, RunPrefix,
    Stream,
};

type Ipc = ipc::Service;

/// Settings of an endpoint that are not part of the wire.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Iceoryx2Options {
    /// Floats the belief publisher reserves per sample at first; a larger arena makes it grow to
    /// the next power of two (a new shared-memory segment). Size it to the run's arena.
    pub belief_initial_floats: usize,
}

impl Default for Iceoryx2Options {
    fn default() -> Self {
        Self {
            belief_initial_floats: 1 << 16,
        }
    }
}

/// A belief received over iceoryx2: the sample itself, read in place.
#[derive(Debug)]
pub struct IpcBelief(Sample<Ipc, [f32], BeliefHeader>);

impl BeliefSample for IpcBelief {
    fn header(&self) -> &BeliefHeader {
        self.0.user_header()
    }

    fn payload(&self) -> &[f32] {
        self.0.payload()
    }
}

/// A publisher of any payload, for the connection servicing that does not care which.
trait AnyPublisher {
    fn update(&self) -> Result<(), ConnectionFailure>;
    fn as_any(&self) -> &dyn Any;
}

impl<P, H> AnyPublisher for Publisher<Ipc, P, H>
where
    P: Debug + IceoryxSend + ?Sized + 'static,
    H: Debug + ZeroCopySend + 'static,
{
    fn update(&self) -> Result<(), ConnectionFailure> {
        self.update_connections()
    }

    fn as_any(&self) -> &dyn Any {
        self
    }
}

/// A subscriber of any payload, for the pending-sample check.
trait AnySubscriber {
    fn has_samples(&self) -> Result<bool, ConnectionFailure>;
    fn as_any(&self) -> &dyn Any;
}

impl<P, H> AnySubscriber for Subscriber<Ipc, P, H>
where
    P: Debug + IceoryxSend + ?Sized + 'static,
    H: Debug + ZeroCopySend + 'static,
{
    fn has_samples(&self) -> Result<bool, ConnectionFailure> {
        Subscriber::has_samples(self)
    }

    fn as_any(&self) -> &dyn Any {
        self
    }
}

struct Outlet {
    publisher: Box<dyn AnyPublisher>,
    ready: Notifier<Ipc>,
    connected: Listener<Ipc>,
}

impl Outlet {
    /// Wakes the subscribers of `stream` (after every send, and after handing a late subscriber
    /// its history).
    fn notify(&self, stream: Stream) -> Result<(), TransportError> {
        self.ready
            .notify()
            .map(drop)
            .map_err(TransportError::ipc(IpcOp::Notify, stream))
    }
}

/// What a listener of a wait is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Wakeup {
    /// An inlet's `ready`: a sample arrived.
    Ready,
    /// An outlet's `connected`: a late subscriber wants its history.
    Connected,
}

struct Inlet {
    subscriber: Box<dyn AnySubscriber>,
    ready: Listener<Ipc>,
    /// Kept alive: its creation announced this subscriber on `<stream>/connected`.
    _announce: Notifier<Ipc>,
}

/// One actor's iceoryx2 endpoint (one node).
pub struct Iceoryx2Transport {
    prefix: RunPrefix,
    options: Iceoryx2Options,
    outlets: [Option<Outlet>; Stream::COUNT],
    inlets: [Option<Inlet>; Stream::COUNT],
    waitset: WaitSet<Ipc>,
    node: Node<Ipc>,
    rejections: Rejections,
}

impl Debug for Iceoryx2Transport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Iceoryx2Transport")
            .field("prefix", &self.prefix)
            .field("node", self.node.name())
            .finish_non_exhaustive()
    }
}

fn downcast<T: 'static>(any: &dyn Any, stream: Stream) -> Result<&T, TransportError> {
    any.downcast_ref::<T>()
        .ok_or(TransportError::WrongPayload(stream.wrong_payload()))
}

/// Hands every sample `next` yields to `each`, oldest first; returns how many. The one receive
/// loop of the control and frame streams (the belief keeps only the newest, see
/// [`Transport::receive_belief`]).
fn drain<S>(
    stream: Stream,
    mut next: impl FnMut() -> Result<Option<S>, ReceiveError>,
    mut each: impl FnMut(S),
) -> Result<usize, TransportError> {
    let mut n = 0;
    while let Some(sample) = next().map_err(TransportError::ipc(IpcOp::Receive, stream))? {
        each(sample);
        n += 1;
    }
    Ok(n)
}

/// Loans a frame and zeroes it in place (no stack temporary of the frame's size).
#[allow(unsafe_code)]
fn loan_zeroed<F: Frame>(
    publisher: &Publisher<Ipc, F, ()>,
) -> Result<SampleMut<Ipc, F, ()>, TransportError> {
    let mut sample = publisher
        .loan_uninit()
        .map_err(TransportError::ipc(IpcOp::Loan, F::STREAM))?;
    // SAFETY: `Frame` is sealed and implemented only by the `#[repr(C)]` frame types of
    // `wire::frames`, which consist of unsigned integers and arrays of them, so the all-zero bit
    // pattern is a valid value; `write_bytes` initialises every byte of the payload before
    // `assume_init` declares it initialised.
    unsafe {
        sample.payload_mut().as_mut_ptr().write_bytes(0, 1);
        Ok(sample.assume_init())
    }
}

impl Iceoryx2Transport {
    /// Opens an endpoint named `actor` in the run `prefix` with default options.
    pub fn open(prefix: &RunPrefix, actor: &str) -> Result<Self, TransportError> {
        Self::open_with(prefix, actor, Iceoryx2Options::default())
    }

    /// Opens an endpoint named `actor` in the run `prefix`.
    pub fn open_with(
        prefix: &RunPrefix,
        actor: &str,
        options: Iceoryx2Options,
    ) -> Result<Self, TransportError> {
        let root = services::ipc_root(prefix).map_err(ServiceError::from)?;
        crate::store::private::prepare_ipc_root(&root)?;
        let cfg = services::iceoryx_config_at(prefix, &root.path)?;
        let name = NodeName::new(actor).map_err(ServiceError::ipc(IpcOp::CreateNode, actor))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&cfg)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(ServiceError::ipc(IpcOp::CreateNode, actor))?;
        // The first node of a prefix creates its world-writable node counter.
        services::restrict_run_segments(prefix)?;
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(ServiceError::ipc(IpcOp::WaitSet, actor))?;
        Ok(Self {
            prefix: prefix.clone(),
            options,
            outlets: Default::default(),
            inlets: Default::default(),
            waitset,
            node,
            rejections: Rejections::default(),
        })
    }

    /// The iceoryx2 node (for dead-node cleanup and listing by a supervisor).
    pub fn node(&self) -> &Node<Ipc> {
        &self.node
    }

    fn make_publisher(&self, stream: Stream) -> Result<Box<dyn AnyPublisher>, TransportError> {
        let (node, prefix) = (&self.node, &self.prefix);
        let loans = qos(stream).publisher_loans;
        Ok(match stream {
            Stream::DepthFrame => Box::new(
                services::open_frames::<DepthFrame>(node, prefix)?
                    .publisher_builder()
                    .max_loaned_samples(loans)
                    .create()
                    .map_err(ServiceError::ipc(IpcOp::CreatePublisher, stream))?,
            ),
            Stream::RgbFrame => Box::new(
                services::open_frames::<RgbFrame>(node, prefix)?
                    .publisher_builder()
                    .max_loaned_samples(loans)
                    .create()
                    .map_err(ServiceError::ipc(IpcOp::CreatePublisher, stream))?,
            ),
            Stream::Belief => Box::new(
                services::open_belief(node, prefix)?
                    .publisher_builder()
                    .max_loaned_samples(loans)
                    .initial_max_slice_len(self.options.belief_initial_floats.max(1))
                    .allocation_strategy(AllocationStrategy::PowerOfTwo)
                    .create()
                    .map_err(ServiceError::ipc(IpcOp::CreatePublisher, stream))?,
            ),
            _ => Box::new(
                services::open_control(node, prefix, stream)?
                    .publisher_builder()
                    .max_loaned_samples(loans)
                    .initial_max_slice_len(CONTROL_INITIAL_BYTES)
                    .allocation_strategy(AllocationStrategy::PowerOfTwo)
                    .create()
                    .map_err(ServiceError::ipc(IpcOp::CreatePublisher, stream))?,
            ),
        })
    }

    fn make_subscriber(&self, stream: Stream) -> Result<Box<dyn AnySubscriber>, TransportError> {
        let (node, prefix) = (&self.node, &self.prefix);
        Ok(match stream {
            Stream::DepthFrame => Box::new(
                services::open_frames::<DepthFrame>(node, prefix)?
                    .subscriber_builder()
                    .create()
                    .map_err(ServiceError::ipc(IpcOp::CreateSubscriber, stream))?,
            ),
            Stream::RgbFrame => Box::new(
                services::open_frames::<RgbFrame>(node, prefix)?
                    .subscriber_builder()
                    .create()
                    .map_err(ServiceError::ipc(IpcOp::CreateSubscriber, stream))?,
            ),
            Stream::Belief => Box::new(
                services::open_belief(node, prefix)?
                    .subscriber_builder()
                    .create()
                    .map_err(ServiceError::ipc(IpcOp::CreateSubscriber, stream))?,
            ),
            _ => Box::new(
                services::open_control(node, prefix, stream)?
                    .subscriber_builder()
                    .create()
                    .map_err(ServiceError::ipc(IpcOp::CreateSubscriber, stream))?,
            ),
        })
    }

    /// The outlet of `stream`, created on first use: the `connected` listener first, so a
    /// subscriber appearing meanwhile is either connected at the first send or announced.
    fn outlet(&mut self, stream: Stream) -> Result<&Outlet, TransportError> {
        if self.outlets[stream.index()].is_none() {
            let connected = services::open_connected(&self.node, &self.prefix, stream)?
                .listener_builder()
                .create()
                .map_err(ServiceError::ipc(IpcOp::CreateListener, stream))?;
            let ready = services::open_ready(&self.node, &self.prefix, stream)?
                .notifier_builder()
                .create()
                .map_err(ServiceError::ipc(IpcOp::CreateNotifier, stream))?;
            let publisher = self.make_publisher(stream)?;
            self.outlets[stream.index()] = Some(Outlet {
                publisher,
                ready,
                connected,
            });
        }
        self.outlets[stream.index()]
            .as_ref()
            .ok_or(TransportError::NotSubscribed(stream))
    }

    fn inlet(&self, stream: Stream) -> Result<&Inlet, TransportError> {
        self.inlets[stream.index()]
            .as_ref()
            .ok_or(TransportError::NotSubscribed(stream))
    }

    /// The subscriber of `stream`, of payload `P` under header `H`.
    fn subscriber<P, H>(&self, stream: Stream) -> Result<&Subscriber<Ipc, P, H>, TransportError>
    where
        P: Debug + IceoryxSend + ?Sized + 'static,
        H: Debug + ZeroCopySend + 'static,
    {
        downcast(self.inlet(stream)?.subscriber.as_any(), stream)
    }

    /// The one publishing path: `send` loans a sample of the publisher of `stream` (created on
    /// first use), fills and sends it; then the stream's subscribers are notified.
    fn publish_with<P, H, R>(
        &mut self,
        stream: Stream,
        send: impl FnOnce(&Publisher<Ipc, P, H>) -> Result<R, TransportError>,
    ) -> Result<R, TransportError>
    where
        P: Debug + IceoryxSend + ?Sized + 'static,
        H: Debug + ZeroCopySend + 'static,
    {
        let outlet = self.outlet(stream)?;
        let sent = send(downcast(outlet.publisher.as_any(), stream)?)?;
        outlet.notify(stream)?;
        Ok(sent)
    }

    /// Every listener a wait attaches: each inlet's `ready`, each outlet's `connected`.
    fn listeners(&self) -> impl Iterator<Item = (Stream, Wakeup, &Listener<Ipc>)> {
        let ready = Stream::ALL
            .into_iter()
            .zip(&self.inlets)
            .filter_map(|(s, inlet)| inlet.as_ref().map(|i| (s, Wakeup::Ready, &i.ready)));
        let connected = Stream::ALL
            .into_iter()
            .zip(&self.outlets)
            .filter_map(|(s, outlet)| {
                outlet
                    .as_ref()
                    .map(|o| (s, Wakeup::Connected, &o.connected))
            });
        ready.chain(connected)
    }

    fn pending(&self) -> Result<Wake, TransportError> {
        let mut wake = Wake::default();
        for (stream, inlet) in Stream::ALL.iter().zip(&self.inlets) {
            let Some(inlet) = inlet else { continue };
            if inlet
                .subscriber
                .has_samples()
                .map_err(TransportError::ipc(IpcOp::Receive, *stream))?
            {
                wake.insert(*stream);
            }
        }
        Ok(wake)
    }

    /// One WaitSet round of at most `timeout`: consumes every notification, services connected
    /// subscribers, and returns nothing itself (the caller checks for pending samples).
    fn wait_once(&self, timeout: Duration) -> Result<(), TransportError> {
        let mut connects = Wake::default();
        let mut failure: Option<TransportError> = None;
        {
            let mut guards = Vec::new();
            for (stream, wakeup, listener) in self.listeners() {
                let guard = self
                    .waitset
                    .attach_notification(listener)
                    .map_err(TransportError::ipc(IpcOp::WaitSet, stream))?;
                guards.push((stream, wakeup, listener, guard));
            }
            if guards.is_empty() {
                // Nothing can wake us: sleeping out the timeout is what waiting means here.
                std::thread::sleep(timeout);
                return Ok(());
            }
            let on_event = |id: WaitSetAttachmentId<Ipc>| {
                for &(stream, wakeup, listener, ref guard) in &guards {
                    if !id.has_event_from(guard) {
                        continue;
                    }
                    if let Err(e) = listener.try_wait(|_| {}) {
                        failure = Some(TransportError::ipc(IpcOp::Wait, stream)(e));
                    }
                    if wakeup == Wakeup::Connected {
                        connects.insert(stream);
                    }
                }
                CallbackProgression::Continue
            };
            self.waitset
                .wait_and_process_once_with_timeout(on_event, timeout)
                .map_err(ServiceError::ipc(IpcOp::Wait, "waitset"))?;
        }
        if let Some(e) = failure {
            return Err(e);
        }
        for stream in connects.streams() {
            if let Some(outlet) = &self.outlets[stream.index()] {
                outlet
                    .publisher
                    .update()
                    .map_err(TransportError::ipc(IpcOp::UpdateConnections, stream))?;
                outlet.notify(stream)?;
            }
        }
        Ok(())
    }
}

impl Transport for Iceoryx2Transport {
    type Belief = IpcBelief;

    fn prefix(&self) -> &RunPrefix {
        &self.prefix
    }

    fn subscribe(&mut self, stream: Stream) -> Result<(), TransportError> {
        if self.inlets[stream.index()].is_some() {
            return Ok(());
        }
        // Order matters: the subscriber exists before it is announced, and its `ready` listener
        // exists before a publisher can answer the announcement.
        let subscriber = self.make_subscriber(stream)?;
        let ready = services::open_ready(&self.node, &self.prefix, stream)?
            .listener_builder()
            .create()
            .map_err(ServiceError::ipc(IpcOp::CreateListener, stream))?;
        let announce = services::open_connected(&self.node, &self.prefix, stream)?
            .notifier_builder()
            .create()
            .map_err(ServiceError::ipc(IpcOp::CreateNotifier, stream))?;
        self.inlets[stream.index()] = Some(Inlet {
            subscriber,
            ready,
            _announce: announce,
        });
        Ok(())
    }

    fn publish_bytes(&mut self, stream: Stream, bytes: &[u8]) -> Result<(), TransportError> {
        stream.expect_payload(PayloadKind::Bytes)?;
        self.publish_with(stream, |publisher: &Publisher<Ipc, [u8], ()>| {
            publisher
                .loan_slice_uninit(bytes.len())
                .map_err(TransportError::ipc(IpcOp::Loan, stream))?
                .write_from_slice(bytes)
                .send()
                .map_err(TransportError::ipc(IpcOp::Send, stream))
        })
        .map(drop)
    }

    fn receive_bytes(
        &mut self,
        stream: Stream,
        mut each: impl FnMut(&[u8]),
    ) -> Result<usize, TransportError> {
        stream.expect_payload(PayloadKind::Bytes)?;
        let subscriber = self.subscriber::<[u8], ()>(stream)?;
        drain(
            stream,
            || subscriber.receive(),
            |sample| each(sample.payload()),
        )
    }

    fn publish_frame<F: Frame>(&mut self, fill: impl FnOnce(&mut F)) -> Result<(), TransportError> {
        self.publish_with(F::STREAM, |publisher: &Publisher<Ipc, F, ()>| {
            let mut sample = loan_zeroed(publisher)?;
            let frame = sample.payload_mut();
            frame.header_mut().width = F::WIDTH;
            frame.header_mut().height = F::HEIGHT;
            fill(frame);
            sample
                .send()
                .map_err(TransportError::ipc(IpcOp::Send, F::STREAM))
        })
        .map(drop)
    }

    fn receive_frames<F: Frame>(
        &mut self,
        mut each: impl FnMut(&F),
    ) -> Result<usize, TransportError> {
        let subscriber = self.subscriber::<F, ()>(F::STREAM)?;
        drain(
            F::STREAM,
            || subscriber.receive(),
            |sample| each(sample.payload()),
        )
    }

    fn publish_belief(&mut self, input: &ArenaInput<'_>) -> Result<BeliefHeader, TransportError> {
        let len = input.shape()?.floats()?;
        let stream = Stream::Belief;
        self.publish_with(stream, |publisher: &Publisher<Ipc, [f32], BeliefHeader>| {
            let sample = publisher
                .loan_slice_uninit(len)
                .map_err(TransportError::ipc(IpcOp::Loan, stream))?;
            // SAFETY: the payload is `len` floats of the publisher's shared-memory segment,
            // memory the kernel maps with defined bytes (zero pages when first touched, an
            // earlier sample's bytes after), and every bit pattern is a valid `f32`;
            // `write_arena` then writes every one of the `len` floats before the sample is
            // sent (on an error it is dropped unsent). Not zero-filling first saves a pass over
            // the whole arena (277 MiB at P = 1024).
            #[allow(unsafe_code)]
            let mut sample = unsafe { sample.assume_init() };
            let header = write_arena(input, sample.payload_mut())?;
            *sample.user_header_mut() = header;
            sample
                .send()
                .map_err(TransportError::ipc(IpcOp::Send, stream))?;
            Ok(header)
        })
    }

    fn receive_belief(&mut self) -> Result<Option<Self::Belief>, TransportError> {
        let stream = Stream::Belief;
        let subscriber = self.subscriber::<[f32], BeliefHeader>(stream)?;
        let mut latest = None;
        // Release the older sample before borrowing the next: the borrow budget stays at one
        // here plus whatever the caller holds.
        while subscriber
            .has_samples()
            .map_err(TransportError::ipc(IpcOp::Receive, stream))?
        {
            drop(latest.take());
            latest = subscriber
                .receive()
                .map_err(TransportError::ipc(IpcOp::Receive, stream))?
                .map(IpcBelief);
            if latest.is_none() {
                break;
            }
        }
        Ok(latest)
    }

    fn wait(&mut self, timeout: Duration) -> Result<Wake, TransportError> {
        let deadline = Instant::now().checked_add(timeout);
        loop {
            let pending = self.pending()?;
            if !pending.is_timeout() {
                return Ok(pending);
            }
            let left = match deadline {
                None => Duration::MAX,
                Some(d) => d.saturating_duration_since(Instant::now()),
            };
            if left.is_zero() {
                return Ok(Wake::default());
            }
            self.wait_once(left)?;
        }
    }

    fn rejections(&self) -> &Rejections {
        &self.rejections
    }

    fn rejections_mut(&mut self) -> &mut Rejections {
        &mut self.rejections
    }
}
