//! The shell's run filter: a message of another run never reaches the core and is counted per
//! stream, through the harness and through a real wake over the in-process transport.

use super::*;
use crate::actors::harness::{Harness, Sent};
use crate::actors::io::{ManualTime, NoBelief, NoJob};
use crate::transport::inproc::InprocTransport;
use crate::wire::{RunPrefix, StepRequest};

const OURS: u64 = 0x5eed;

/// A core of run [`OURS`] that keeps the steps of the requests it is handed.
#[derive(Default)]
struct Taker {
    steps: Vec<u32>,
}

impl<B> ActorCore<B> for Taker {
    type Job = NoJob;

    fn actor(&self) -> Actor {
        Actor::Controller
    }
    fn run(&self) -> u64 {
        OURS
    }
    fn subscriptions(&self) -> &'static [Stream] {
        &[Stream::StepRequest]
    }
    fn start(&mut self, _: &dyn Time, _: &mut Outbox<NoJob>) -> Result<Flow, ActorError> {
        Ok(Flow::Continue)
    }
    fn on_input(
        &mut self,
        input: Input<'_, B>,
        _: &dyn Time,
        _: &mut Outbox<NoJob>,
    ) -> Result<(), ActorError> {
        if let Input::Message(Msg::StepRequest(r)) = input {
            self.steps.push(r.step);
        }
        Ok(())
    }
    fn perform(
        &mut self,
        job: NoJob,
        _: &mut dyn Loan,
        _: &dyn Time,
        _: &mut Outbox<NoJob>,
    ) -> Result<(), ActorError> {
        match job {}
    }
}

fn request(run: u64, step: u32) -> StepRequest {
    StepRequest {
        run,
        episode: 0,
        step,
    }
}

#[test]
fn the_harness_counts_messages_of_another_run_and_hands_over_the_others() {
    let mut h = Harness::new(Taker::default());
    let inputs = [
        request(OURS, 0),
        request(OURS ^ 1, 1),
        request(7, 2),
        request(OURS, 3),
    ]
    .map(Msg::StepRequest);
    let (_, sent): (Flow, Vec<Sent>) = h.messages::<NoBelief>(inputs).expect("handles");
    assert!(sent.is_empty());
    assert_eq!(h.core.steps, [0, 3]);
    assert_eq!(h.other_run.on(Stream::StepRequest), 2);
    assert_eq!(h.other_run.on(Stream::Action), 0);
    assert_eq!(h.other_run.total(), 2);
}

#[test]
fn a_wake_over_a_transport_counts_what_it_drops() {
    let prefix = RunPrefix::unique("shell-drops").expect("valid");
    let mut sender = InprocTransport::open(&prefix).expect("opens");
    let mut receiver = InprocTransport::open(&prefix).expect("opens");
    receiver.subscribe(Stream::StepRequest).expect("subscribes");
    for r in [request(OURS ^ 2, 5), request(OURS, 6), request(OURS ^ 2, 7)] {
        sender.send(&r).expect("sends");
    }
    let mut core = Taker::default();
    let mut drops = OtherRunDrops::default();
    let time = ManualTime::new();
    let wake = receiver.wait(Duration::ZERO).expect("waits");
    let flow = wake_counting(&mut receiver, &mut core, wake, &time, &mut drops).expect("wakes");
    assert_eq!(flow, Flow::Continue);
    assert_eq!(core.steps, [6]);
    assert_eq!(drops.on(Stream::StepRequest), 2);
    assert_eq!(drops.total(), 2);
}

/// A core that is done as soon as it starts (a learner whose run is complete).
struct DoneAtStart;

impl<B> ActorCore<B> for DoneAtStart {
    type Job = NoJob;

    fn actor(&self) -> Actor {
        Actor::Learner
    }
    fn run(&self) -> u64 {
        OURS
    }
    fn subscriptions(&self) -> &'static [Stream] {
        &[]
    }
    fn start(&mut self, _: &dyn Time, _: &mut Outbox<NoJob>) -> Result<Flow, ActorError> {
        Ok(Flow::Done)
    }
    fn on_input(
        &mut self,
        _: Input<'_, B>,
        _: &dyn Time,
        _: &mut Outbox<NoJob>,
    ) -> Result<(), ActorError> {
        Ok(())
    }
    fn perform(
        &mut self,
        job: NoJob,
        _: &mut dyn Loan,
        _: &dyn Time,
        _: &mut Outbox<NoJob>,
    ) -> Result<(), ActorError> {
        match job {}
    }
}

fn lingering(linger: Duration) -> ShellSettings {
    ShellSettings {
        heartbeat: Duration::from_millis(10),
        stop_check: Duration::from_millis(5),
        linger,
    }
}

fn heartbeats(t: &mut InprocTransport) -> usize {
    let mut n = 0;
    t.receive(|_: Heartbeat| n += 1).expect("receives");
    n
}

#[test]
fn a_done_actor_lingers_beating_and_then_exits_done_on_its_own() {
    let prefix = RunPrefix::unique("shell-linger").expect("valid");
    let mut watcher = InprocTransport::open(&prefix).expect("opens");
    watcher.subscribe(Stream::Heartbeat).expect("subscribes");
    let mut actor = InprocTransport::open(&prefix).expect("opens");
    let stop = AtomicBool::new(false);
    let ended = run(
        &mut actor,
        &mut DoneAtStart,
        &stop,
        lingering(Duration::from_millis(200)),
    );
    assert_eq!(ended.expect("runs"), Ended::Done);
    assert!(
        heartbeats(&mut watcher) >= 2,
        "the start beat and at least one while lingering"
    );
}

#[test]
fn a_lingering_actor_exits_done_when_told_to_go() {
    let prefix = RunPrefix::unique("shell-told").expect("valid");
    let mut watcher = InprocTransport::open(&prefix).expect("opens");
    watcher.subscribe(Stream::Heartbeat).expect("subscribes");
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    let actor = std::thread::spawn(move || {
        let mut t = InprocTransport::open(&prefix).expect("opens");
        run(
            &mut t,
            &mut DoneAtStart,
            &flag,
            lingering(Duration::from_secs(600)),
        )
    });
    // Told to go once it is seen lingering: its second beat.
    let mut seen = 0;
    while seen < 2 {
        seen += heartbeats(&mut watcher);
        std::thread::sleep(Duration::from_millis(1));
    }
    stop.store(true, Ordering::Relaxed);
    let ended = actor.join().expect("no panic");
    assert_eq!(
        ended.expect("runs"),
        Ended::Done,
        "SIGTERM after done is no stop: the work is complete"
    );
}

#[test]
fn the_default_settings_never_linger_and_the_supervised_ones_do() {
    assert_eq!(ShellSettings::default().linger, Duration::ZERO);
    assert!(ShellSettings::supervised().linger >= Duration::from_secs(1));
}
