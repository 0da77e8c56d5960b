//! The in-process twin of the iceoryx2 transport: endpoints are threads of one process.
//!
//! Guarantees (the same as [`super::iceoryx2`], checked by the conformance suite): endpoints
//! opened with the same [`RunPrefix`] share one bus, others never meet; every stream keeps its
//! last [`qos`] `history` samples and hands them to a late subscriber at once; each subscriber's queue is bounded by
//! the stream's [`qos`] buffer and drops the oldest sample on overflow; publishing never blocks
//! on a subscriber; [`Transport::wait`] blocks on a condition variable, never polls.
//!
//! Samples are shared (`Arc`), not copied, between subscribers, like shared memory. Known
//! differences from iceoryx2, none of which a conformant shell may rely on: the twin does not
//! limit how many samples a subscriber holds at once; it keeps the history per stream where
//! iceoryx2 keeps it per publisher (the same for single-publisher streams); and it keeps samples
//! of an endpoint that was dropped before they were received.

use std::any::Any;
use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Condvar, LazyLock, Mutex, MutexGuard, Weak};
use std::time::{Duration, Instant};

use super::{BeliefSample, Transport, TransportError, Wake};
use crate::wire::arena::write_arena;
use crate::wire::services::qos;
use crate::wire::{ArenaInput, BeliefHeader, Frame, PayloadKind, Rejections, RunPrefix, Stream};

/// A belief published in-process: the header and the arena floats.
#[derive(Debug)]
pub struct InprocBelief {
    header: BeliefHeader,
    payload: Vec<f32>,
}

impl BeliefSample for Arc<InprocBelief> {
    fn header(&self) -> &BeliefHeader {
        &self.header
    }

    fn payload(&self) -> &[f32] {
        &self.payload
    }
}

#[derive(Clone)]
enum Sample {
    Bytes(Arc<[u8]>),
    Frame(Arc<dyn Any + Send + Sync>),
    Belief(Arc<InprocBelief>),
}

/// One endpoint's subscriber queues, guarded by its own mutex.
#[derive(Default)]
struct Inbox {
    queues: [VecDeque<Sample>; Stream::COUNT],
    subscribed: Wake,
}

impl Inbox {
    fn pending(&self) -> Wake {
        let mut wake = Wake::default();
        for s in self.subscribed.streams() {
            if !self.queues[s.index()].is_empty() {
                wake.insert(s);
            }
        }
        wake
    }

    fn push(&mut self, stream: Stream, sample: Sample) {
        let queue = &mut self.queues[stream.index()];
        while queue.len() >= qos(stream).subscriber_buffer {
            queue.pop_front();
        }
        queue.push_back(sample);
    }
}

#[derive(Default)]
struct Endpoint {
    inbox: Mutex<Inbox>,
    arrived: Condvar,
}

#[derive(Default)]
struct StreamState {
    /// The newest samples, at most the stream's history depth.
    history: VecDeque<Sample>,
    subscribers: Vec<Weak<Endpoint>>,
}

/// The shared state of one prefix. Lock order: the bus, then an inbox.
#[derive(Default)]
struct Bus {
    streams: Mutex<[StreamState; Stream::COUNT]>,
}

static BUSES: LazyLock<Mutex<HashMap<String, Weak<Bus>>>> = LazyLock::new(Default::default);

fn lock<T>(m: &Mutex<T>) -> Result<MutexGuard<'_, T>, TransportError> {
    m.lock().map_err(|_| TransportError::Poisoned)
}

/// An in-process endpoint (`Send`, unlike the iceoryx2 one, but used the same way: one thread).
pub struct InprocTransport {
    prefix: RunPrefix,
    bus: Arc<Bus>,
    me: Arc<Endpoint>,
    rejections: Rejections,
}

impl std::fmt::Debug for InprocTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("InprocTransport")
            .field("prefix", &self.prefix)
            .finish_non_exhaustive()
    }
}

impl InprocTransport {
    /// Joins the bus of `prefix` (created with its first endpoint, gone with its last).
    pub fn open(prefix: &RunPrefix) -> Result<Self, TransportError> {
        let mut buses = lock(&BUSES)?;
        buses.retain(|_, bus| bus.strong_count() > 0);
        let bus = match buses.get(prefix.as_str()).and_then(Weak::upgrade) {
            Some(bus) => bus,
            None => {
                let bus = Arc::new(Bus::default());
                buses.insert(prefix.as_str().to_owned(), Arc::downgrade(&bus));
                bus
            }
        };
        Ok(Self {
            prefix: prefix.clone(),
            bus,
            me: Arc::new(Endpoint::default()),
            rejections: Rejections::default(),
        })
    }

    fn publish(&mut self, stream: Stream, sample: Sample) -> Result<(), TransportError> {
        let mut streams = lock(&self.bus.streams)?;
        let state = &mut streams[stream.index()];
        state.subscribers.retain(|s| s.strong_count() > 0);
        for endpoint in state.subscribers.iter().filter_map(Weak::upgrade) {
            lock(&endpoint.inbox)?.push(stream, sample.clone());
            endpoint.arrived.notify_all();
        }
        if state.history.len() == qos(stream).history {
            state.history.pop_front();
        }
        state.history.push_back(sample);
        Ok(())
    }

    fn take(&mut self, stream: Stream) -> Result<VecDeque<Sample>, TransportError> {
        let mut inbox = lock(&self.me.inbox)?;
        if !inbox.subscribed.contains(stream) {
            return Err(TransportError::NotSubscribed(stream));
        }
        Ok(std::mem::take(&mut inbox.queues[stream.index()]))
    }
}

impl Transport for InprocTransport {
    type Belief = Arc<InprocBelief>;

    fn prefix(&self) -> &RunPrefix {
        &self.prefix
    }

    fn subscribe(&mut self, stream: Stream) -> Result<(), TransportError> {
        let mut streams = lock(&self.bus.streams)?;
        let mut inbox = lock(&self.me.inbox)?;
        if inbox.subscribed.contains(stream) {
            return Ok(());
        }
        inbox.subscribed.insert(stream);
        let state = &mut streams[stream.index()];
        state.subscribers.push(Arc::downgrade(&self.me));
        for sample in &state.history {
            inbox.push(stream, sample.clone());
        }
        Ok(())
    }

    fn publish_bytes(&mut self, stream: Stream, bytes: &[u8]) -> Result<(), TransportError> {
        stream.expect_payload(PayloadKind::Bytes)?;
        self.publish(stream, Sample::Bytes(Arc::from(bytes)))
    }

    fn receive_bytes(
        &mut self,
        stream: Stream,
        mut each: impl FnMut(&[u8]),
    ) -> Result<usize, TransportError> {
        stream.expect_payload(PayloadKind::Bytes)?;
        let mut n = 0;
        for sample in self.take(stream)? {
            if let Sample::Bytes(bytes) = sample {
                each(&bytes);
                n += 1;
            }
        }
        Ok(n)
    }

    fn publish_frame<F: Frame>(&mut self, fill: impl FnOnce(&mut F)) -> Result<(), TransportError> {
        let mut frame = F::boxed_zeroed();
        fill(&mut frame);
        let frame: Arc<F> = Arc::from(frame);
        self.publish(F::STREAM, Sample::Frame(frame))
    }

    fn receive_frames<F: Frame>(
        &mut self,
        mut each: impl FnMut(&F),
    ) -> Result<usize, TransportError> {
        let mut n = 0;
        for sample in self.take(F::STREAM)? {
            if let Some(frame) = match &sample {
                Sample::Frame(frame) => frame.downcast_ref::<F>(),
                _ => None,
            } {
                each(frame);
                n += 1;
            }
        }
        Ok(n)
    }

    fn publish_belief(&mut self, input: &ArenaInput<'_>) -> Result<BeliefHeader, TransportError> {
        let mut payload = vec![0.0f32; input.shape()?.floats()?];
        let header = write_arena(input, &mut payload)?;
        self.publish(
            Stream::Belief,
            Sample::Belief(Arc::new(InprocBelief { header, payload })),
        )?;
        Ok(header)
    }

    fn receive_belief(&mut self) -> Result<Option<Self::Belief>, TransportError> {
        Ok(self
            .take(Stream::Belief)?
            .into_iter()
            .rev()
            .find_map(|s| match s {
                Sample::Belief(b) => Some(b),
                _ => None,
            }))
    }

    fn wait(&mut self, timeout: Duration) -> Result<Wake, TransportError> {
        let deadline = Instant::now().checked_add(timeout);
        let mut inbox = lock(&self.me.inbox)?;
        loop {
            let pending = inbox.pending();
            if !pending.is_timeout() {
                return Ok(pending);
            }
            inbox = match deadline {
                None => self
                    .me
                    .arrived
                    .wait(inbox)
                    .map_err(|_| TransportError::Poisoned)?,
                Some(deadline) => {
                    let left = deadline.saturating_duration_since(Instant::now());
                    if left.is_zero() {
                        return Ok(Wake::default());
                    }
                    self.me
                        .arrived
                        .wait_timeout(inbox, left)
                        .map_err(|_| TransportError::Poisoned)?
                        .0
                }
            };
        }
    }

    fn rejections(&self) -> &Rejections {
        &self.rejections
    }

    fn rejections_mut(&mut self) -> &mut Rejections {
        &mut self.rejections
    }
}
