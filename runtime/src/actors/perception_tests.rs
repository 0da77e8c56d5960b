//! The perception adapter: over the in-process transport (restarts) and without one.

use std::time::Duration;

use super::*;
use crate::actors::harness::{Harness, Recorder, Sent, msgs};
use crate::actors::io::{ManualTime, NoBelief};
use crate::actors::shell::wake_once;
use crate::config::Config;
use crate::transport::inproc::InprocTransport;
use crate::transport::{Transport, Wake};
use crate::wire::RunPrefix;

use crate::actors::sim_camera::{SimCameras, taken_tools};
use robrl_domains::workspace::{MacroAction, WorldState};

/// One wake of `actor` over `t`, as the shell runs it.
fn wake(actor: &mut PerceptionActor, t: &mut InprocTransport) {
    wake_once(t, actor, Wake::default(), &ManualTime::new()).expect("handles");
}

/// Plays OTD (order 0, 1, 2) as the world and the controller would: films each step,
/// publishes its outcome and score.
struct Stage {
    setup: RunSetup,
    domain: robrl_domains::Otd,
    cameras: SimCameras,
    state: WorldState,
    world: InprocTransport,
}

impl Stage {
    fn new(name: &str) -> Self {
        let prefix = RunPrefix::unique(name).expect("valid");
        let setup = RunSetup::new(Config::default(), prefix.clone()).expect("valid");
        let domain = robrl_domains::Otd::with_order([0, 1, 2]);
        let state = domain.workspace().initial_state();
        let mut world = InprocTransport::open(&prefix).expect("opens");
        world.subscribe(Stream::Observation).expect("subscribes");
        world.subscribe(Stream::Status).expect("subscribes");
        Self {
            cameras: SimCameras::new(
                setup.config.run.seed,
                3,
                1,
                crate::config::CameraConditions::Noisy,
                30,
            )
            .expect("cameras"),
            setup,
            domain,
            state,
            world,
        }
    }

    fn actor(&self) -> (PerceptionActor, InprocTransport) {
        let actor = PerceptionActor::new(&self.setup, &self.domain).expect("builds");
        let mut t = InprocTransport::open(&self.setup.prefix).expect("opens");
        for stream in <PerceptionActor as ActorCore<InprocTransport>>::subscriptions(&actor) {
            t.subscribe(*stream).expect("subscribes");
        }
        (actor, t)
    }

    /// Runs `action` as step `step`; returns the score (sent last, by `send_score`).
    fn step(&mut self, step: u32, action: MacroAction) -> SimScore {
        let ws = self.domain.workspace().clone();
        let before = self.state;
        let done = ws.execute(&mut self.state, action);
        self.cameras
            .film(
                &mut self.world,
                0,
                u64::from(step),
                &self.state,
                &done.served[..1],
            )
            .expect("films");
        let burst = self.cameras.burst(0, u64::from(step));
        self.world
            .send(&StepOutcome {
                run: self.setup.run,
                episode: 0,
                step,
                duration: done.duration,
                robot_obs: vec![ws.layout.room(self.state.spot)],
                position_m: self.state.spot.position(),
            })
            .expect("sends");
        SimScore {
            run: self.setup.run,
            episode: 0,
            step,
            reward: 0.0,
            terminal: false,
            frames_from_ns: burst.from_ns,
            frames_through_ns: burst.through_ns,
            taken_tools: taken_tools(&before, &self.state, &done.served[..1]),
        }
    }

    /// A perception actor that has seen step 0 through (and published it).
    fn after_first_step(&mut self) -> (PerceptionActor, InprocTransport) {
        let (mut actor, mut t) = self.actor();
        let score = self.step(0, STEPS[0].0);
        self.world.send(&score).expect("sends");
        wake(&mut actor, &mut t);
        (actor, t)
    }

    fn observations(&mut self) -> Vec<(u32, Vec<u16>)> {
        let mut got = Vec::new();
        self.world
            .receive(|o: Observation| got.push((o.step, o.obs)))
            .expect("receives");
        got
    }
}

impl Drop for Stage {
    fn drop(&mut self) {
        let _ = crate::wire::services::remove_run_files(&self.setup.prefix);
    }
}

/// Get tool 0, deliver it, get tool 1: the observations of spec section 2's test vector.
const STEPS: [(MacroAction, [u16; 5]); 3] = [
    (MacroAction::GetTool(0), [0, 1, 0, 0, 0]),
    (MacroAction::Deliver(0), [1, 0, 0, 0, 1]),
    (MacroAction::GetTool(1), [0, 0, 1, 0, 0]),
];

#[test]
fn a_perception_actor_killed_mid_step_publishes_every_step_once_and_right() {
    let mut stage = Stage::new("perc-kill");
    let (mut first, mut t1) = stage.after_first_step();
    // Step 1: the killed actor has seen the outcome and the frames, not yet the score.
    let score = stage.step(1, STEPS[1].0);
    wake(&mut first, &mut t1);
    drop((first, t1));
    stage.world.send(&score).expect("sends");
    // The restarted actor: the saved state of step 0, the burst of step 1 from history.
    let (mut second, mut t2) = stage.actor();
    wake(&mut second, &mut t2);
    let score = stage.step(2, STEPS[2].0);
    stage.world.send(&score).expect("sends");
    wake(&mut second, &mut t2);
    let expected: Vec<(u32, Vec<u16>)> = STEPS
        .iter()
        .enumerate()
        .map(|(i, (_, obs))| (i as u32, obs.to_vec()))
        .collect();
    assert_eq!(stage.observations(), expected);
    let mut statuses = Vec::new();
    stage
        .world
        .receive(|s: Status| statuses.push(s.text))
        .expect("receives");
    assert!(statuses.is_empty(), "no failure: {statuses:?}");
}

#[test]
fn a_step_published_but_not_saved_is_published_again_identical() {
    let mut stage = Stage::new("perc-resend");
    let (mut first, mut t1) = stage.after_first_step();
    let score = stage.step(1, STEPS[1].0);
    stage.world.send(&score).expect("sends");
    // Killed after publishing step 1, before its state was saved: the file holds step 0.
    let saved = StateFile::for_run(&stage.setup.prefix, stage.setup.run, "perception");
    let after_step_0 = saved.load::<PerceptionState>().expect("loads");
    wake(&mut first, &mut t1);
    drop((first, t1));
    saved
        .save(&after_step_0.expect("saved after step 0"))
        .expect("saves");
    let (mut second, mut t2) = stage.actor();
    wake(&mut second, &mut t2);
    let got = stage.observations();
    assert_eq!(
        got,
        vec![
            (0, STEPS[0].1.to_vec()),
            (1, STEPS[1].1.to_vec()),
            (1, STEPS[1].1.to_vec())
        ],
        "step 1 again, identical (the learner takes it once)"
    );
}

#[test]
fn a_step_without_frames_is_reported_once_and_publishes_nothing() {
    let prefix = RunPrefix::unique("perc").expect("valid");
    let setup = RunSetup::new(Config::default(), prefix.clone()).expect("valid");
    let _files = crate::actors::harness::RunFiles(prefix);
    let domain = robrl_domains::Otd::with_order([0, 1, 2]);
    let mut h = Harness::new(PerceptionActor::new(&setup, &domain).expect("builds"));
    let outcome = Msg::StepOutcome(StepOutcome {
        run: setup.run,
        episode: 0,
        step: 0,
        duration: 5,
        robot_obs: vec![0],
        position_m: Spot::ToolReception.position(),
    });
    let score = Msg::SimScore(SimScore {
        run: setup.run,
        episode: 0,
        step: 0,
        reward: -5.0,
        terminal: false,
        frames_from_ns: 1_000,
        frames_through_ns: 2_000,
        taken_tools: vec![None],
    });
    let (_, sent) = h.messages::<NoBelief>([outcome, score]).expect("handles");
    assert!(sent.is_empty(), "nothing without frames");
    let (_, sent) = h.tick::<NoBelief>().expect("ticks");
    assert!(sent.is_empty(), "no report before the timeout");
    let mut statuses = Vec::new();
    for late in [FRAME_TIMEOUT, FRAME_TIMEOUT] {
        h.time.advance(late + Duration::from_millis(10));
        let (_, sent) = h.tick::<NoBelief>().expect("ticks");
        statuses.extend(msgs(&sent).into_iter().cloned());
    }
    assert_eq!(statuses.len(), 1, "reported once: {statuses:?}");
    assert!(
        matches!(&statuses[0], Msg::Status(s) if s.text.contains("no camera frames")),
        "{statuses:?}"
    );
}

#[test]
fn a_step_is_published_once_then_its_state_saved_and_repeats_are_ignored() {
    let mut stage = Stage::new("perc-once");
    let mut h = Harness::new(PerceptionActor::new(&stage.setup, &stage.domain).expect("builds"));
    // Film step 0 into a recorder (no transport), then hand the actor everything.
    let ws = stage.domain.workspace().clone();
    let done = ws.execute(&mut stage.state, STEPS[0].0);
    let mut frames = Recorder::default();
    stage
        .cameras
        .film(&mut frames, 0, 0, &stage.state, &done.served[..1])
        .expect("films");
    let burst = stage.cameras.burst(0, 0);
    let outcome = Msg::StepOutcome(StepOutcome {
        run: stage.setup.run,
        episode: 0,
        step: 0,
        duration: done.duration,
        robot_obs: vec![ws.layout.room(stage.state.spot)],
        position_m: stage.state.spot.position(),
    });
    let score = Msg::SimScore(SimScore {
        run: stage.setup.run,
        episode: 0,
        step: 0,
        reward: -1.0,
        terminal: false,
        frames_from_ns: burst.from_ns,
        frames_through_ns: burst.through_ns,
        taken_tools: vec![None],
    });
    let frames = frames.into_sent();
    let mut inputs: Vec<Input<'_, NoBelief>> = vec![Input::Message(outcome.clone())];
    for f in &frames {
        match f {
            Sent::Depth(d) => inputs.push(Input::Depth(d)),
            Sent::Rgb(r) => inputs.push(Input::Rgb(r)),
            _ => {}
        }
    }
    inputs.push(Input::Message(score.clone()));
    let (_, sent) = h.wake(inputs).expect("assembles");
    let observations: Vec<&Observation> = msgs(&sent)
        .into_iter()
        .filter_map(|m| match m {
            Msg::Observation(o) => Some(o),
            _ => None,
        })
        .collect();
    assert_eq!(observations.len(), 1);
    assert_eq!(observations[0].obs, STEPS[0].1.to_vec());
    let saved = StateFile::for_run(&stage.setup.prefix, stage.setup.run, "perception")
        .load::<PerceptionState>()
        .expect("loads")
        .expect("saved after the publication");
    assert_eq!(saved.last, Some((0, 0)));
    assert_eq!(saved.published.as_ref(), Some(observations[0]));
    // The same outcome and score again (history samples, a repeated request): the saved
    // observation once more, identical, nothing assembled or saved again.
    let (_, sent) = h.messages::<NoBelief>([outcome, score]).expect("answers");
    assert_eq!(
        only_observations(&sent),
        vec![observations[0].clone()],
        "{sent:?}"
    );
}

/// The sent items, which must all be observations.
fn only_observations(sent: &[Sent]) -> Vec<Observation> {
    sent.iter()
        .map(|s| match s {
            Sent::Msg(Msg::Observation(o)) => o.clone(),
            other => panic!("only an observation expected, got {other:?}"),
        })
        .collect()
}

fn step_request(run: u64, step: u32) -> Msg {
    Msg::StepRequest(crate::wire::StepRequest {
        run,
        episode: 0,
        step,
    })
}

#[test]
fn a_step_request_is_answered_with_the_saved_observation_also_after_a_restart() {
    let mut stage = Stage::new("perc-ask");
    let run = stage.setup.run;
    let (first, t1) = stage.after_first_step();
    let published = stage.observations();
    assert_eq!(published, vec![(0, STEPS[0].1.to_vec())]);
    let mut h = Harness::new(first);
    // A step not done yet, or done before the last: nothing.
    let (_, sent) = h
        .messages::<NoBelief>([step_request(run, 1)])
        .expect("handles");
    assert!(sent.is_empty(), "{sent:?}");
    let (_, sent) = h
        .messages::<NoBelief>([step_request(run, 0)])
        .expect("answers");
    let again = only_observations(&sent);
    assert_eq!(again.len(), 1);
    assert_eq!((again[0].step, again[0].obs.clone()), published[0]);
    // Killed: the restarted actor answers from its state file, the identical observation.
    drop((h, t1));
    let mut restarted =
        Harness::new(PerceptionActor::new(&stage.setup, &stage.domain).expect("restores"));
    let (_, sent) = restarted
        .messages::<NoBelief>([step_request(run, 0), step_request(run, 0)])
        .expect("answers");
    assert_eq!(only_observations(&sent), again, "once per wake, identical");
    // A request of another run is dropped by the shell.
    let (_, sent) = restarted
        .messages::<NoBelief>([step_request(run ^ 1, 0)])
        .expect("drops");
    assert!(sent.is_empty());
}
