//! Service names, quality of service, and the one function per service kind that opens it.
//!
//! Every stream is three iceoryx2 services under `robrl/<run prefix>/<stream>`:
//! - the publish-subscribe service itself (pub/sub never wakes anyone);
//! - `<stream>/ready`, an event service: publishers notify it after every send, subscribers
//!   wait on it in a WaitSet;
//! - `<stream>/connected`, an event service in the other direction: a subscriber's notifier
//!   announces itself on creation (`notifier_created_event`), and the publishers, which listen
//!   on it, call `update_connections()` to hand the late subscriber its history sample (iceoryx2
//!   delivers history only on a publisher's `send` or `update_connections`).
//!
//! Guarantees: every process opens a service with the same settings from [`qos`], so opening
//! never fails on mismatched QoS; all sizes are explicit (nothing depends on iceoryx2's
//! defaults or a config file); [`iceoryx_config`] gives every run prefix its own file prefix
//! (`/dev/shm/rb_<prefix>_*`) under a short root path, so parallel runs and tests cannot see each
//! other's data.
//!
//! Privacy: the root is per user and the run's files are private to it ([`super::run_files`]).

use std::fmt;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

use iceoryx2::port::event_id::EventId;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::{EventOpenError, EventOpenOrCreateError};
use iceoryx2::service::builder::publish_subscribe::Builder as PubSubBuilder;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use super::abandoned::open_healing;
pub use super::run_files::{
    RunFilesError, ipc_root, ipc_roots, remove_run_files, remove_stale_runs, restrict_run_segments,
    run_files,
};
use super::{BeliefHeader, Frame, PayloadKind, Stream, WrongPayload};

/// Initial loan size of a control publisher in bytes; larger messages grow it (power of two).
pub const CONTROL_INITIAL_BYTES: usize = 256;

/// Event id a publisher notifies after each send on `<stream>/ready`.
pub const READY_EVENT: usize = 0;
/// Event id a new subscriber's notifier emits on `<stream>/connected`.
pub const CONNECTED_EVENT: usize = 1;

/// An iceoryx2 pub/sub service of payload `P` with user header `H`.
pub type PubSub<P, H = ()> = PubSubFactory<ipc::Service, P, H>;
/// An iceoryx2 event service.
pub type Event = EventFactory<ipc::Service>;

/// What a failed iceoryx2 call was doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IpcOp {
    /// Building the config.
    Config,
    /// Creating the node.
    CreateNode,
    /// Opening (or creating) a service.
    OpenService,
    /// Creating a publisher.
    CreatePublisher,
    /// Creating a subscriber.
    CreateSubscriber,
    /// Creating a notifier.
    CreateNotifier,
    /// Creating a listener.
    CreateListener,
    /// Creating the WaitSet or attaching to it.
    WaitSet,
    /// Loaning a sample.
    Loan,
    /// Sending a sample.
    Send,
    /// Receiving a sample.
    Receive,
    /// Notifying an event.
    Notify,
    /// Waiting or consuming a notification.
    Wait,
    /// Updating connections.
    UpdateConnections,
}

impl fmt::Display for IpcOp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self, f)
    }
}

/// A failure to name or open a service.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// A run prefix that cannot name files and services.
    #[error("invalid run prefix {prefix:?}: {reason}")]
    Prefix {
        /// The prefix.
        prefix: String,
        /// What is wrong.
        reason: &'static str,
    },
    /// A stream used with the wrong payload kind.
    #[error(transparent)]
    WrongPayload(#[from] WrongPayload),
    /// No iceoryx2 root fits the run's socket paths.
    #[error(transparent)]
    RootTooLong(#[from] crate::rundir::RootTooLong),
    /// An iceoryx2 call failed.
    #[error("iceoryx2 {op} ({what}): {source}")]
    Ipc {
        /// What was being done.
        op: IpcOp,
        /// On what (a service name, a stream).
        what: String,
        /// iceoryx2's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

impl ServiceError {
    /// A closure mapping an iceoryx2 error of `op` on `what`.
    pub fn ipc<E: std::error::Error + Send + Sync + 'static>(
        op: IpcOp,
        what: impl fmt::Display,
    ) -> impl FnOnce(E) -> ServiceError {
        move |e| ServiceError::Ipc {
            op,
            what: what.to_string(),
            source: Box::new(e),
        }
    }
}

/// A validated run prefix: 1 to 48 characters of `[A-Za-z0-9_-]`.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct RunPrefix(String);

impl RunPrefix {
    /// Longest prefix accepted.
    pub const MAX_LEN: usize = 48;

    /// Checks `prefix`.
    pub fn new(prefix: &str) -> Result<Self, ServiceError> {
        let bad = |reason| ServiceError::Prefix {
            prefix: prefix.to_owned(),
            reason,
        };
        if prefix.is_empty() || prefix.len() > Self::MAX_LEN {
            return Err(bad("needs 1 to 48 characters"));
        }
        if !prefix
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
        {
            return Err(bad("only A-Z, a-z, 0-9, '_' and '-' are allowed"));
        }
        Ok(Self(prefix.to_owned()))
    }

    /// A prefix unique to this process and call (`<tag>-<pid>-u<uid>-<counter>-<time>`, the
    /// effective uid in it so that the file names of different users' runs never meet, the
    /// counter and the time's nanoseconds in hex), for `robrl up`, tests and ad-hoc runs; `tag`
    /// is cut to 10 characters and must itself be a valid prefix.
    pub fn unique(tag: &str) -> Result<Self, ServiceError> {
        static COUNTER: AtomicU32 = AtomicU32::new(0);
        let tag = RunPrefix::new(tag)?;
        let tag: String = tag.0.chars().take(10).collect();
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let nanos = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos());
        let (pid, uid) = (std::process::id(), nix::unistd::geteuid().as_raw());
        Self::new(&format!("{tag}-{pid}-u{uid}-{n:x}-{nanos:08x}"))
    }

    /// The prefix.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// Name of the pub/sub service of `stream`.
    pub fn service_name(&self, stream: Stream) -> String {
        format!("robrl/{}/{}", self.0, stream.name())
    }

    /// Name of the "sample ready" event service of `stream`.
    pub fn ready_name(&self, stream: Stream) -> String {
        format!("{}/ready", self.service_name(stream))
    }

    /// Name of the "subscriber connected" event service of `stream`.
    pub fn connected_name(&self, stream: Stream) -> String {
        format!("{}/connected", self.service_name(stream))
    }

    /// The file prefix of this run's shared memory and node files.
    pub fn file_prefix(&self) -> String {
        format!("rb_{}_", self.0)
    }
}

impl fmt::Display for RunPrefix {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// The run's [`ipc_root`], checked before the run starts: the reason of a fallback to
/// `/tmp/robrl-<uid>/iox2/` is logged (once, here, rather than by every actor), a root that fits
/// no socket path is an error naming it.
pub fn announce_ipc_root(prefix: &RunPrefix) -> Result<std::path::PathBuf, ServiceError> {
    let root = ipc_root(prefix)?;
    if let Some(reason) = &root.fallback {
        tracing::warn!(root = %root.path.display(), %reason, "the runtime directory is too long for iceoryx2's sockets: using the fallback root");
    } else {
        tracing::debug!(root = %root.path.display(), "iceoryx2 root");
    }
    Ok(root.path)
}

/// [`iceoryx_config`] with the iceoryx2 root `root` (the test probe of `tests/privacy.rs` points
/// it at another user's root).
pub fn iceoryx_config_at(
    prefix: &RunPrefix,
    root: &std::path::Path,
) -> Result<Config, ServiceError> {
    let mut cfg = Config::default();
    cfg.global.prefix = FileName::new(prefix.file_prefix().as_bytes())
        .map_err(ServiceError::ipc(IpcOp::Config, "global.prefix"))?;
    let text = root.to_string_lossy();
    let root = Path::new(text.as_bytes()).map_err(ServiceError::ipc(IpcOp::Config, &text))?;
    cfg.global.set_root_path(&root);
    cfg.global.node.cleanup_dead_nodes_on_creation = true;
    cfg.global.node.cleanup_dead_nodes_on_destruction = true;
    Ok(cfg)
}

/// Quality of service of a stream. Shared memory a publisher preallocates, in samples:
/// [`Qos::preallocated_samples`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Qos {
    /// Samples kept for late subscribers.
    pub history: usize,
    /// Samples a subscriber buffers; on overflow the oldest is dropped (safe overflow).
    pub subscriber_buffer: usize,
    /// Samples a subscriber may hold at once.
    pub subscriber_borrowed: usize,
    /// Samples a publisher may loan at once.
    pub publisher_loans: usize,
    /// Publishers at once (including one respawned before dead-node cleanup).
    pub max_publishers: usize,
    /// Subscribers at once (including one respawned before dead-node cleanup).
    pub max_subscribers: usize,
    /// Nodes that may open the service.
    pub max_nodes: usize,
}

impl Qos {
    /// Samples each publisher preallocates: `subscribers * (buffer + borrowed) + history + loans`.
    pub const fn preallocated_samples(&self) -> usize {
        self.max_subscribers * (self.subscriber_buffer + self.subscriber_borrowed)
            + self.history
            + self.publisher_loans
    }
}

/// The QoS of every stream (one table, used by both transports).
///
/// | Stream | history | buffer | borrowed | loans | publishers | subscribers |
/// |---|---|---|---|---|---|---|
/// | control (plan_request, action, step_outcome, observation, world_command, world_reply, episode_done, sim_score) | 1 | 4 | 2 | 1 | 2 | 4 |
/// | step_request | 1 | 4 | 2 | 1 | 2 | 6 |
/// | heartbeat, status | 1 | 16 | 2 | 1 | 12 | 3 |
/// | depth_frame, rgb_frame | 8 | 32 | 2 | 1 | 2 | 3 |
/// | belief | 1 | 1 | 2 | 1 | 2 | 3 |
///
/// Frame streams keep a whole step's burst (at most 8 frames per camera) as history, so a
/// restarted perception actor reads the step in progress from the same frames, and buffer four
/// bursts, so the recorder of `robrl up --record` (which writes a megabyte per step and is no
/// actor the run waits for) can fall up to three steps behind on a loaded machine without
/// losing a frame.
///
/// The belief is the big one (megabytes per sample): one buffered sample and two borrowed (the
/// planner keeps the current belief while the next lands), three subscribers (the planner, a
/// respawned planner before cleanup, and the recorder of `robrl up --record`, which also
/// subscribes to the frames, heartbeats and status lines): 11 samples per publisher.
pub const fn qos(stream: Stream) -> Qos {
    let base = Qos {
        history: 1,
        subscriber_buffer: 4,
        subscriber_borrowed: 2,
        publisher_loans: 1,
        max_publishers: 2,
        max_subscribers: 4,
        max_nodes: 16,
    };
    match stream {
        Stream::PlanRequest
        | Stream::Action
        | Stream::StepOutcome
        | Stream::Observation
        | Stream::WorldCommand
        | Stream::WorldReply
        | Stream::EpisodeDone
        | Stream::SimScore => base,
        // Two consumers (perception, the controller), the supervisor, and respawns.
        Stream::StepRequest => Qos {
            max_subscribers: 6,
            ..base
        },
        Stream::Heartbeat | Stream::Status => Qos {
            subscriber_buffer: 16,
            max_publishers: 12,
            max_subscribers: 3,
            ..base
        },
        Stream::DepthFrame | Stream::RgbFrame => Qos {
            history: 8,
            subscriber_buffer: 32,
            max_subscribers: 3,
            ..base
        },
        Stream::Belief => Qos {
            subscriber_buffer: 1,
            max_subscribers: 3,
            ..base
        },
    }
}

fn with_qos<P, H>(
    builder: PubSubBuilder<P, H, ipc::Service>,
    q: Qos,
) -> PubSubBuilder<P, H, ipc::Service>
where
    P: fmt::Debug + IceoryxSend + ?Sized,
    H: fmt::Debug + ZeroCopySend,
{
    builder
        .history_size(q.history)
        .subscriber_max_buffer_size(q.subscriber_buffer)
        .subscriber_max_borrowed_samples(q.subscriber_borrowed)
        .max_publishers(q.max_publishers)
        .max_subscribers(q.max_subscribers)
        .max_nodes(q.max_nodes)
        .enable_safe_overflow(true)
}

/// A pub/sub service that hangs in creation (its creator died half way: [`super::abandoned`]).
fn pubsub_hangs(e: &PublishSubscribeOpenOrCreateError) -> bool {
    matches!(
        e,
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
            PublishSubscribeOpenError::HangsInCreation
        )
    )
}

/// An event service that hangs in creation.
fn event_hangs(e: &EventOpenOrCreateError) -> bool {
    matches!(
        e,
        EventOpenOrCreateError::EventOpenError(EventOpenError::HangsInCreation)
    )
}

fn service_name(name: &str) -> Result<ServiceName, ServiceError> {
    ServiceName::new(name).map_err(ServiceError::ipc(IpcOp::OpenService, name))
}

/// The iceoryx2 root `node` was made with.
fn root_of(node: &Node<ipc::Service>) -> std::path::PathBuf {
    use std::os::unix::ffi::OsStrExt;
    let root = node.config().global.root_path();
    std::ffi::OsStr::from_bytes(root.as_bytes()).into()
}

/// Opens the pub/sub service of a control `stream` (`[u8]` payload).
pub fn open_control(
    node: &Node<ipc::Service>,
    prefix: &RunPrefix,
    stream: Stream,
) -> Result<PubSub<[u8]>, ServiceError> {
    stream.expect_payload(PayloadKind::Bytes)?;
    let name = prefix.service_name(stream);
    let service = service_name(&name)?;
    open_healing(&prefix.file_prefix(), &root_of(node), pubsub_hangs, || {
        let builder = node.service_builder(&service).publish_subscribe::<[u8]>();
        with_qos(builder, qos(stream)).open_or_create()
    })
    .map_err(ServiceError::ipc(IpcOp::OpenService, name))
}

/// Opens the pub/sub service of frames `F`.
pub fn open_frames<F: Frame>(
    node: &Node<ipc::Service>,
    prefix: &RunPrefix,
) -> Result<PubSub<F>, ServiceError> {
    let name = prefix.service_name(F::STREAM);
    let service = service_name(&name)?;
    open_healing(&prefix.file_prefix(), &root_of(node), pubsub_hangs, || {
        let builder = node.service_builder(&service).publish_subscribe::<F>();
        with_qos(builder, qos(F::STREAM)).open_or_create()
    })
    .map_err(ServiceError::ipc(IpcOp::OpenService, name))
}

/// Opens the belief service: `[f32]` arena payload under a [`BeliefHeader`].
pub fn open_belief(
    node: &Node<ipc::Service>,
    prefix: &RunPrefix,
) -> Result<PubSub<[f32], BeliefHeader>, ServiceError> {
    let name = prefix.service_name(Stream::Belief);
    let service = service_name(&name)?;
    open_healing(&prefix.file_prefix(), &root_of(node), pubsub_hangs, || {
        let builder = node
            .service_builder(&service)
            .publish_subscribe::<[f32]>()
            .user_header::<BeliefHeader>();
        with_qos(builder, qos(Stream::Belief)).open_or_create()
    })
    .map_err(ServiceError::ipc(IpcOp::OpenService, name))
}

/// Opens `<stream>/ready`: notified by publishers, listened to by subscribers.
pub fn open_ready(
    node: &Node<ipc::Service>,
    prefix: &RunPrefix,
    stream: Stream,
) -> Result<Event, ServiceError> {
    let q = qos(stream);
    let name = prefix.ready_name(stream);
    let service = service_name(&name)?;
    open_healing(&prefix.file_prefix(), &root_of(node), event_hangs, || {
        node.service_builder(&service)
            .event()
            .max_notifiers(q.max_publishers)
            .max_listeners(q.max_subscribers)
            .max_nodes(q.max_nodes)
            .event_id_max_value(CONNECTED_EVENT)
            .disable_notifier_created_event()
            .disable_notifier_dropped_event()
            .disable_notifier_dead_event()
            .open_or_create()
    })
    .map_err(ServiceError::ipc(IpcOp::OpenService, name))
}

/// Opens `<stream>/connected`: a subscriber's notifier announces itself on creation, the
/// publishers listen.
pub fn open_connected(
    node: &Node<ipc::Service>,
    prefix: &RunPrefix,
    stream: Stream,
) -> Result<Event, ServiceError> {
    let q = qos(stream);
    let name = prefix.connected_name(stream);
    let service = service_name(&name)?;
    open_healing(&prefix.file_prefix(), &root_of(node), event_hangs, || {
        node.service_builder(&service)
            .event()
            .max_notifiers(q.max_subscribers)
            .max_listeners(q.max_publishers)
            .max_nodes(q.max_nodes)
            .event_id_max_value(CONNECTED_EVENT)
            .notifier_created_event(EventId::new(CONNECTED_EVENT))
            .disable_notifier_dropped_event()
            .disable_notifier_dead_event()
            .open_or_create()
    })
    .map_err(ServiceError::ipc(IpcOp::OpenService, name))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefixes_are_validated() {
        assert!(RunPrefix::new("run-1_a").is_ok());
        assert!(RunPrefix::new("").is_err());
        assert!(RunPrefix::new("a/b").is_err());
        assert!(RunPrefix::new(&"x".repeat(48)).is_ok());
        assert!(RunPrefix::new(&"x".repeat(49)).is_err());
        let a = RunPrefix::unique("test").expect("valid");
        let b = RunPrefix::unique("test").expect("valid");
        assert_ne!(a, b);
        assert!(RunPrefix::unique(&"y".repeat(40)).is_ok());
    }

    #[test]
    fn names_are_derived_from_the_prefix() {
        let p = RunPrefix::new("r1").expect("valid");
        assert_eq!(p.service_name(Stream::Action), "robrl/r1/action");
        assert_eq!(p.ready_name(Stream::Belief), "robrl/r1/belief/ready");
        assert_eq!(
            p.connected_name(Stream::Heartbeat),
            "robrl/r1/heartbeat/connected"
        );
        assert_eq!(p.file_prefix(), "rb_r1_");
        let cfg = iceoryx_config_at(&p, std::path::Path::new("/tmp/robrl-0/iox2/")).expect("valid");
        assert_eq!(cfg.global.prefix.as_str(), "rb_r1_");
    }

    #[test]
    fn every_stream_keeps_history_and_bounded_buffers() {
        for s in Stream::ALL {
            let q = qos(s);
            let burst = matches!(s, Stream::DepthFrame | Stream::RgbFrame);
            assert_eq!(q.history, if burst { 8 } else { 1 }, "{s}");
            assert!(q.subscriber_buffer >= q.history, "{s}");
            assert!(q.max_publishers >= 2 && q.max_subscribers >= 2, "{s}");
        }
        assert_eq!(qos(Stream::Belief).preallocated_samples(), 11);
    }
}
