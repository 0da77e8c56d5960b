//! One behaviour suite for every `Transport`: each property is a generic function, instantiated
//! for the iceoryx2 transport and for its in-process twin (`conformance!` at the bottom).
//!
//! Every test uses its own run prefix, so tests run in parallel without meeting, and checks that
//! nothing of its run is left behind. Tests assert behaviour only; `PATIENCE` is how long a test
//! waits before it fails instead of hanging, never an expected latency.

use std::path::PathBuf;
use std::process::{Child, Command};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

use robrl_runtime::transport::iceoryx2::Iceoryx2Transport;
use robrl_runtime::transport::inproc::InprocTransport;
use robrl_runtime::transport::{BeliefSample, Transport};
use robrl_runtime::wire::services::{qos, remove_run_files, run_files};
use robrl_runtime::wire::{
    ActionMsg, Actor, ArenaInput, DepthFrame, Frame, Heartbeat, Message, Observation,
    ObservationSource, PlanRequest, RejectReason, RgbFrame, RunPrefix, Status, StepOutcome, Stream,
    WIRE_VERSION, encode,
};

/// How long to wait for something that should happen before failing the test.
const PATIENCE: Duration = Duration::from_secs(30);
/// Env var that turns this test binary into the second process of `a_second_party_talks`.
const CHILD_ENV: &str = "ROBRL_CONFORMANCE_CHILD_PREFIX";

/// How a test reaches one implementation.
trait Fixture: Sync + Sized {
    type T: Transport;
    fn with_prefix(prefix: RunPrefix) -> Self;
    fn open(&self, actor: &str) -> Self::T;
    /// Starts `second_party` on this prefix: in another process where the transport spans
    /// processes, in a thread otherwise.
    fn spawn_second_party(&self) -> Party;
    /// Nothing of this prefix is left once every endpoint is dropped.
    fn assert_clean(&self);
}

fn fixture<F: Fixture>(tag: &str) -> F {
    F::with_prefix(RunPrefix::unique(tag).expect("a valid tag"))
}

enum Party {
    Thread(Option<JoinHandle<()>>),
    Process(Child),
}

impl Party {
    fn join(mut self) {
        match &mut self {
            Party::Thread(h) => h
                .take()
                .expect("joined once")
                .join()
                .expect("the second party succeeds"),
            Party::Process(child) => {
                let deadline = Instant::now() + PATIENCE;
                let status = loop {
                    if let Some(status) = child.try_wait().expect("child status") {
                        break status;
                    }
                    assert!(
                        Instant::now() < deadline,
                        "the second process did not finish"
                    );
                    thread::sleep(Duration::from_millis(20));
                };
                assert!(status.success(), "second process failed: {status}");
            }
        }
    }
}

impl Drop for Party {
    fn drop(&mut self) {
        // A failing test must not leave the second process behind.
        if let Party::Process(child) = self {
            if child.try_wait().ok().flatten().is_none() {
                let _ = child.kill();
                let _ = child.wait();
            }
        }
    }
}

/// Sets the flag when dropped, so a helper thread stops even if the test body panics.
struct SetOnDrop<'a>(&'a AtomicBool);

impl Drop for SetOnDrop<'_> {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

struct Inproc(RunPrefix);

impl Fixture for Inproc {
    type T = InprocTransport;

    fn with_prefix(prefix: RunPrefix) -> Self {
        Self(prefix)
    }

    fn open(&self, _actor: &str) -> InprocTransport {
        InprocTransport::open(&self.0).expect("opens")
    }

    fn spawn_second_party(&self) -> Party {
        let prefix = self.0.clone();
        Party::Thread(Some(thread::spawn(move || {
            second_party(&Inproc(prefix));
        })))
    }

    fn assert_clean(&self) {}
}

struct Iox(RunPrefix);

impl Fixture for Iox {
    type T = Iceoryx2Transport;

    fn with_prefix(prefix: RunPrefix) -> Self {
        Self(prefix)
    }

    fn open(&self, actor: &str) -> Iceoryx2Transport {
        Iceoryx2Transport::open(&self.0, actor).expect("opens")
    }

    fn spawn_second_party(&self) -> Party {
        let exe = std::env::current_exe().expect("the test binary");
        let child = Command::new(exe)
            .args(["--exact", "child_entry", "--nocapture", "--test-threads=1"])
            .env(CHILD_ENV, self.0.as_str())
            .spawn()
            .expect("spawns the second process");
        Party::Process(child)
    }

    fn assert_clean(&self) {
        // iceoryx2 keeps only its per-prefix node counter; everything else must be gone.
        let left = run_files(&self.0).expect("lists files");
        assert!(
            left.iter()
                .all(|p| p.to_string_lossy().ends_with(".global_mgmt")),
            "files of {} left behind: {left:?}",
            self.0
        );
        remove_run_files(&self.0).expect("removes the run's files");
        assert_eq!(
            run_files(&self.0).expect("lists files"),
            Vec::<PathBuf>::new()
        );
    }
}

/// Waits for and receives messages of `M` until `n` arrived.
fn collect<M: Message, T: Transport>(t: &mut T, n: usize) -> Vec<M> {
    let deadline = Instant::now() + PATIENCE;
    let mut got = Vec::new();
    while got.len() < n {
        let left = deadline.saturating_duration_since(Instant::now());
        assert!(!left.is_zero(), "only {} of {n} {}", got.len(), M::STREAM);
        t.wait(left).expect("waits");
        t.receive::<M>(|m| got.push(m)).expect("receives");
    }
    got
}

fn request(step: u32) -> PlanRequest {
    PlanRequest {
        run: 11,
        episode: 1,
        step,
        steps_left: 20 - step,
        belief_sent_ns: 0,
    }
}

/// An arena of `sets` sets of (transition, observation) nets over `particles` particles; the
/// values are a function of the position, so a reader can check every float.
struct Belief {
    nets: Vec<Vec<f32>>,
    particle_sets: Vec<u32>,
    members: Vec<u16>,
    states: Vec<u16>,
}

const STATE_LEN: usize = 5;

impl Belief {
    fn new(sets: usize, particles: usize) -> Self {
        let sizes = [1003, 307];
        let nets = (0..sets * 2)
            .map(|i| {
                (0..sizes[i % 2])
                    .map(|j| (i * 10_000 + j) as f32 * 0.5 - 7.0)
                    .collect()
            })
            .collect();
        Self {
            nets,
            particle_sets: (0..particles).map(|p| (p * 7 % sets) as u32).collect(),
            members: (0..particles).map(|p| (p % 6) as u16).collect(),
            states: (0..particles * STATE_LEN)
                .map(|i| (i % 97) as u16)
                .collect(),
        }
    }

    fn publish<T: Transport>(&self, t: &mut T, step: u32) -> u32 {
        let refs: Vec<&[f32]> = self.nets.iter().map(Vec::as_slice).collect();
        let input = ArenaInput {
            run: 11,
            episode: 1,
            step,
            nets_per_set: 2,
            sets: robrl_runtime::wire::ArenaSets::Inline(&refs),
            particle_sets: &self.particle_sets,
            particle_members: &self.members,
            state_len: STATE_LEN,
            states: &self.states,
        };
        t.publish_belief(&input).expect("publishes").digest
    }

    fn check(&self, sample: &impl BeliefSample) {
        let view = sample.view().expect("a valid arena");
        assert_eq!(view.sets() * 2, self.nets.len());
        assert_eq!(view.particles(), self.particle_sets.len());
        for (i, net) in self.nets.iter().enumerate() {
            let got = view.net(i / 2, i % 2).expect("net present");
            assert_eq!(got, &net[..], "set {} net {}", i / 2, i % 2);
            assert!(sample.payload().as_ptr_range().contains(&got.as_ptr()));
        }
        for (p, &set) in self.particle_sets.iter().enumerate() {
            assert_eq!(view.particle_set(p), Some(set as usize));
            let state: Vec<u16> = view.particle_state(p).expect("state").collect();
            assert_eq!(state, self.states[p * STATE_LEN..(p + 1) * STATE_LEN]);
        }
    }
}

fn control_messages_round_trip<F: Fixture>() {
    let fx = fixture::<F>("roundtrip");
    {
        let mut a = fx.open("a");
        let mut b = fx.open("b");
        for s in &Stream::ALL[..6] {
            b.subscribe(*s).expect("subscribes");
        }
        let action = ActionMsg {
            run: 11,
            episode: 1,
            step: 3,
            action: 2,
            simulations: 64,
            planning_us: 1500,
            hit_deadline: false,
            missed_deadline: false,
            belief_digest: 0xdead_beef,
            handoff_ns: 0,
            root: Vec::new(),
        };
        let outcome = StepOutcome {
            run: 11,
            episode: 1,
            step: 3,
            duration: 13,
            robot_obs: vec![0, 1, 0, 0],
            position_m: (6.0, 3.0),
        };
        let obs = Observation {
            run: 11,
            episode: 1,
            step: 3,
            obs: vec![1, 0, 0, 0, 2],
            reward: -13.5,
            terminal: true,
            source: ObservationSource::WorldStandIn,
        };
        let beat = Heartbeat {
            actor: Actor::Planner,
            pid: 4242,
            seq: u64::MAX,
        };
        let status = Status {
            actor: Actor::Learner,
            text: "journal replayed: 17 records, ünïcode".into(),
        };
        a.send(&request(3)).expect("sends");
        a.send(&action).expect("sends");
        a.send(&outcome).expect("sends");
        a.send(&obs).expect("sends");
        a.send(&beat).expect("sends");
        a.send(&status).expect("sends");
        assert_eq!(collect::<PlanRequest, _>(&mut b, 1), vec![request(3)]);
        assert_eq!(collect::<ActionMsg, _>(&mut b, 1), vec![action]);
        assert_eq!(collect::<StepOutcome, _>(&mut b, 1), vec![outcome]);
        assert_eq!(collect::<Observation, _>(&mut b, 1), vec![obs]);
        assert_eq!(collect::<Heartbeat, _>(&mut b, 1), vec![beat]);
        assert_eq!(collect::<Status, _>(&mut b, 1), vec![status]);
        assert_eq!(b.rejections().total(), 0);
    }
    fx.assert_clean();
}

fn bad_frames_are_rejected_and_counted<F: Fixture>() {
    let fx = fixture::<F>("reject");
    {
        let mut a = fx.open("a");
        let mut b = fx.open("b");
        b.subscribe(Stream::PlanRequest).expect("subscribes");
        let mut other_version = encode(&request(1)).expect("encodes");
        other_version[..2].copy_from_slice(&(WIRE_VERSION ^ 0x8000).to_le_bytes());
        let mut garbage = WIRE_VERSION.to_le_bytes().to_vec();
        garbage.extend_from_slice(&[Stream::PlanRequest as u8, 0xc1, 0xde, 0xad, 0xbe, 0xef]);
        a.publish_bytes(Stream::PlanRequest, &other_version)
            .expect("publishes");
        a.publish_bytes(Stream::PlanRequest, &[0x01])
            .expect("publishes");
        a.publish_bytes(Stream::PlanRequest, &garbage)
            .expect("publishes");
        a.send(&request(2)).expect("sends");
        assert_eq!(collect::<PlanRequest, _>(&mut b, 1), vec![request(2)]);
        let r = b.rejections();
        assert_eq!(r.count(Stream::PlanRequest, RejectReason::Version), 1);
        assert_eq!(r.count(Stream::PlanRequest, RejectReason::Truncated), 1);
        assert_eq!(r.count(Stream::PlanRequest, RejectReason::Decode), 1);
        assert_eq!(r.total(), 3);
    }
    fx.assert_clean();
}

fn late_subscriber_gets_the_last_sample<F: Fixture>() {
    let fx = fixture::<F>("history");
    let stop = AtomicBool::new(false);
    let (published, ready) = mpsc::channel();
    thread::scope(|scope| {
        let publisher = scope.spawn(|| {
            let mut a = fx.open("publisher");
            a.send(&request(1)).expect("sends");
            a.send(&request(2)).expect("sends");
            published.send(()).expect("main is listening");
            // A publisher serves late subscribers while it waits, as an actor shell does.
            while !stop.load(Ordering::Relaxed) {
                a.wait(Duration::from_millis(20)).expect("waits");
            }
        });
        let stopper = SetOnDrop(&stop);
        ready.recv().expect("the publisher published");
        {
            let mut late = fx.open("late");
            late.subscribe(Stream::PlanRequest).expect("subscribes");
            assert_eq!(collect::<PlanRequest, _>(&mut late, 1), vec![request(2)]);
            late.wait(Duration::from_millis(100)).expect("waits");
            assert_eq!(late.receive::<PlanRequest>(|_| ()).expect("receives"), 0);
        }
        drop(stopper);
        publisher.join().expect("the publisher thread succeeds");
    });
    fx.assert_clean();
}

/// A restarted perception actor reads the step in progress: a late subscriber to a frame stream
/// gets the stream's last `history` frames (a step's burst), oldest first.
fn late_frame_subscriber_gets_the_last_burst<F: Fixture>() {
    let fx = fixture::<F>("burst");
    let depth = qos(Stream::DepthFrame).history as u64;
    let stop = AtomicBool::new(false);
    let (published, ready) = mpsc::channel();
    thread::scope(|scope| {
        let publisher = scope.spawn(|| {
            let mut camera = fx.open("camera");
            for seq in 1..=depth + 3 {
                camera
                    .publish_frame::<DepthFrame>(|f| f.header.seq = seq)
                    .expect("publishes");
            }
            published.send(()).expect("main is listening");
            while !stop.load(Ordering::Relaxed) {
                camera.wait(Duration::from_millis(20)).expect("waits");
            }
        });
        let stopper = SetOnDrop(&stop);
        ready.recv().expect("the camera published");
        {
            let mut late = fx.open("restarted");
            late.subscribe(Stream::DepthFrame).expect("subscribes");
            let mut seqs = Vec::new();
            let deadline = Instant::now() + PATIENCE;
            while (seqs.len() as u64) < depth {
                assert!(
                    Instant::now() < deadline,
                    "history did not arrive: {seqs:?}"
                );
                late.wait(Duration::from_millis(50)).expect("waits");
                late.receive_frames::<DepthFrame>(|f| seqs.push(f.header().seq))
                    .expect("receives");
            }
            assert_eq!(seqs, (4..=depth + 3).collect::<Vec<_>>());
        }
        drop(stopper);
        publisher.join().expect("the camera thread succeeds");
    });
    fx.assert_clean();
}

fn wait_times_out_without_a_message<F: Fixture>() {
    let fx = fixture::<F>("timeout");
    {
        let mut a = fx.open("a");
        let mut b = fx.open("b");
        b.subscribe(Stream::Action).expect("subscribes");
        a.send(&request(1)).expect("sends on another stream");
        let timeout = Duration::from_millis(150);
        let started = Instant::now();
        let wake = b.wait(timeout).expect("waits");
        assert!(wake.is_timeout(), "woken by {wake:?}");
        assert!(started.elapsed() >= timeout, "returned before the timeout");
        // No subscription at all: still a plain timeout.
        let mut idle = fx.open("idle");
        assert!(
            idle.wait(Duration::from_millis(20))
                .expect("waits")
                .is_timeout()
        );
    }
    fx.assert_clean();
}

fn wait_wakes_on_a_notification<F: Fixture>() {
    let fx = fixture::<F>("wake");
    let (subscribed, go) = mpsc::channel();
    let (received, done) = mpsc::channel();
    thread::scope(|scope| {
        let fx = &fx;
        let publisher = scope.spawn(move || {
            let mut a = fx.open("a");
            go.recv().expect("the subscriber is ready");
            thread::sleep(Duration::from_millis(100));
            a.send(&request(5)).expect("sends");
            // Publishers live as long as their actor (see the iceoryx2 transport's docs).
            done.recv().expect("the subscriber is done");
        });
        {
            let mut b = fx.open("b");
            b.subscribe(Stream::PlanRequest).expect("subscribes");
            subscribed.send(()).expect("the publisher listens");
            let wake = b.wait(PATIENCE).expect("waits");
            assert!(wake.contains(Stream::PlanRequest), "woken by {wake:?}");
            let mut got = Vec::new();
            b.receive::<PlanRequest>(|m| got.push(m)).expect("receives");
            assert_eq!(got, vec![request(5)]);
            received.send(()).expect("the publisher waits");
        }
        publisher.join().expect("the publisher thread succeeds");
    });
    fx.assert_clean();
}

fn buffers_drop_the_oldest_on_overflow<F: Fixture>() {
    let fx = fixture::<F>("overflow");
    {
        let mut a = fx.open("a");
        let mut b = fx.open("b");
        b.subscribe(Stream::PlanRequest).expect("subscribes");
        for step in 0..10 {
            a.send(&request(step)).expect("sends without blocking");
        }
        let buffer = robrl_runtime::wire::services::qos(Stream::PlanRequest).subscriber_buffer;
        let got = collect::<PlanRequest, _>(&mut b, buffer);
        let expected: Vec<_> = (10 - buffer as u32..10).map(request).collect();
        assert_eq!(got, expected);
    }
    fx.assert_clean();
}

fn frames_arrive_intact<F: Fixture>() {
    let fx = fixture::<F>("frames");
    {
        let mut a = fx.open("camera");
        let mut b = fx.open("perception");
        b.subscribe(Stream::DepthFrame).expect("subscribes");
        b.subscribe(Stream::RgbFrame).expect("subscribes");
        a.publish_frame::<DepthFrame>(|f| {
            f.header.seq = 7;
            f.header.timestamp_ns = 123_456_789;
            for (i, d) in f.depth_mm.iter_mut().enumerate() {
                *d = (i * 31 % 5000) as u16;
            }
        })
        .expect("publishes");
        a.publish_frame::<RgbFrame>(|f| {
            f.header.seq = 8;
            for (i, c) in f.rgb.iter_mut().enumerate() {
                *c = (i * 13 % 251) as u8;
            }
        })
        .expect("publishes");
        let (mut depth, mut rgb) = (0, 0);
        let deadline = Instant::now() + PATIENCE;
        while depth == 0 || rgb == 0 {
            assert!(Instant::now() < deadline, "frames did not arrive");
            b.wait(PATIENCE).expect("waits");
            depth += b
                .receive_frames::<DepthFrame>(|f| {
                    assert_eq!(f.header().seq, 7);
                    assert_eq!(f.header().timestamp_ns, 123_456_789);
                    assert_eq!((f.header().width, f.header().height), (160, 120));
                    assert!(
                        f.depth_mm
                            .iter()
                            .enumerate()
                            .all(|(i, &d)| d == (i * 31 % 5000) as u16)
                    );
                })
                .expect("receives");
            rgb += b
                .receive_frames::<RgbFrame>(|f| {
                    assert_eq!(f.header().seq, 8);
                    assert_eq!((f.header().width, f.header().height), (320, 240));
                    assert!(
                        f.rgb
                            .iter()
                            .enumerate()
                            .all(|(i, &c)| c == (i * 13 % 251) as u8)
                    );
                })
                .expect("receives");
        }
        assert_eq!((depth, rgb), (1, 1));
    }
    fx.assert_clean();
}

fn belief_arena_is_read_in_place<F: Fixture>() {
    let fx = fixture::<F>("belief");
    {
        let mut learner = fx.open("learner");
        let mut planner = fx.open("planner");
        planner.subscribe(Stream::Belief).expect("subscribes");
        let old = Belief::new(3, 40);
        let new = Belief::new(5, 64);
        old.publish(&mut learner, 1);
        let digest = new.publish(&mut learner, 2);
        let wake = planner.wait(PATIENCE).expect("waits");
        assert!(wake.contains(Stream::Belief), "woken by {wake:?}");
        let sample = planner
            .receive_belief()
            .expect("receives")
            .expect("a belief");
        assert_eq!(sample.header().step, 2, "the newest belief");
        assert_eq!(sample.header().digest, digest);
        new.check(&sample);
        // The planner keeps its belief while the next one lands.
        let newer = Belief::new(2, 10);
        newer.publish(&mut learner, 3);
        planner.wait(PATIENCE).expect("waits");
        let next = planner
            .receive_belief()
            .expect("receives")
            .expect("a belief");
        new.check(&sample);
        newer.check(&next);
    }
    fx.assert_clean();
}

fn prefixes_never_meet<F: Fixture>() {
    let one = fixture::<F>("isolate");
    let two = fixture::<F>("isolate");
    {
        let mut a1 = one.open("a");
        let mut b1 = one.open("b");
        let mut a2 = two.open("a");
        let mut b2 = two.open("b");
        b1.subscribe(Stream::PlanRequest).expect("subscribes");
        b2.subscribe(Stream::PlanRequest).expect("subscribes");
        a2.send(&request(2)).expect("sends");
        a1.send(&request(1)).expect("sends");
        a2.send(&request(2)).expect("sends");
        assert_eq!(collect::<PlanRequest, _>(&mut b1, 1), vec![request(1)]);
        assert_eq!(collect::<PlanRequest, _>(&mut b2, 2), vec![request(2); 2]);
        b1.wait(Duration::from_millis(100)).expect("waits");
        assert_eq!(b1.receive::<PlanRequest>(|_| ()).expect("receives"), 0);
    }
    one.assert_clean();
    two.assert_clean();
}

fn a_second_party_talks<F: Fixture>() {
    let fx = fixture::<F>("second");
    {
        let mut me = fx.open("first");
        me.subscribe(Stream::Status).expect("subscribes");
        me.subscribe(Stream::Action).expect("subscribes");
        let party = fx.spawn_second_party();
        let hello = collect::<Status, _>(&mut me, 1);
        assert_eq!(hello[0].text, "ready");
        let belief = Belief::new(4, 32);
        let digest = belief.publish(&mut me, 6);
        me.send(&request(6)).expect("sends");
        let action = collect::<ActionMsg, _>(&mut me, 1);
        assert_eq!(action[0].step, 6);
        assert_eq!(action[0].action, 4 * 1000 + 32);
        let report = collect::<Status, _>(&mut me, 1);
        assert_eq!(report[0].text, format!("verified {digest:08x}"));
        me.send(&PlanRequest {
            steps_left: 0,
            belief_sent_ns: 0,
            ..request(7)
        })
        .expect("sends");
        party.join();
    }
    fx.assert_clean();
}

/// The other side of `a_second_party_talks`.
fn second_party<F: Fixture>(fx: &F) {
    let mut me = fx.open("second");
    me.subscribe(Stream::PlanRequest).expect("subscribes");
    me.subscribe(Stream::Belief).expect("subscribes");
    me.send(&Status {
        actor: Actor::Planner,
        text: "ready".into(),
    })
    .expect("sends");
    let ask = collect::<PlanRequest, _>(&mut me, 1);
    let belief = me.receive_belief().expect("receives").expect("a belief");
    let view = belief.view().expect("a valid arena");
    Belief::new(4, 32).check(&belief);
    me.send(&ActionMsg {
        run: ask[0].run,
        episode: ask[0].episode,
        step: ask[0].step,
        action: (view.sets() * 1000 + view.particles()) as u32,
        simulations: 64,
        planning_us: 1500,
        hit_deadline: false,
        missed_deadline: false,
        belief_digest: 0xdead_beef,
        handoff_ns: 0,
        root: Vec::new(),
    })
    .expect("sends");
    me.send(&Status {
        actor: Actor::Planner,
        text: format!("verified {:08x}", view.header().digest),
    })
    .expect("sends");
    // Stay until told to go, so the first side never reads from a departed publisher.
    let bye = collect::<PlanRequest, _>(&mut me, 1);
    assert_eq!(bye[0].steps_left, 0);
}

/// The second process of `iceoryx2::a_second_party_talks`; a no-op in a normal test run.
#[test]
fn child_entry() {
    if let Ok(prefix) = std::env::var(CHILD_ENV) {
        second_party(&Iox(RunPrefix::new(&prefix).expect("a valid prefix")));
    }
}

macro_rules! conformance {
    ($($property:ident),* $(,)?) => {
        mod inproc {
            $(#[test] fn $property() { super::$property::<super::Inproc>() })*
        }
        mod iceoryx2 {
            $(#[test] fn $property() { super::$property::<super::Iox>() })*
        }
    };
}

conformance!(
    control_messages_round_trip,
    bad_frames_are_rejected_and_counted,
    late_subscriber_gets_the_last_sample,
    late_frame_subscriber_gets_the_last_burst,
    wait_times_out_without_a_message,
    wait_wakes_on_a_notification,
    buffers_drop_the_oldest_on_overflow,
    frames_arrive_intact,
    belief_arena_is_read_in_place,
    prefixes_never_meet,
    a_second_party_talks,
);
