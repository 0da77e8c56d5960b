//! The controller adapter without a transport, against the world adapter: actions in,
//! commands and outcomes out.

use robrl_domains::Otd;

use super::*;
use crate::actors::harness::{Harness, Sent, msgs, test_run};
use crate::actors::io::NoBelief;
use crate::actors::world::WorldActor;

struct Pair {
    controller: Harness<ControllerActor<Otd>>,
    world: Harness<WorldActor<Otd>>,
    run: u64,
    commands: usize,
}

impl Pair {
    fn new(setup: &RunSetup) -> Self {
        let domain = Otd::with_order([0, 1, 2]);
        Self {
            controller: Harness::new(ControllerActor::new(setup, domain.clone()).expect("builds")),
            world: Harness::new(WorldActor::new(setup, domain).expect("builds")),
            run: setup.run,
            commands: 0,
        }
    }

    fn action(&self, step: u32, action: u32) -> Msg {
        Msg::ActionMsg(ActionMsg {
            run: self.run,
            episode: 0,
            step,
            action,
            simulations: 1,
            planning_us: 0,
            hit_deadline: false,
            missed_deadline: false,
            belief_digest: 0,
            handoff_ns: 0,
            root: Vec::new(),
        })
    }

    /// Hands `msgs` to the controller and plays the world until the controller sends no more
    /// commands; returns the step outcomes it published.
    fn run(&mut self, msgs_in: Vec<Msg>) -> Vec<StepOutcome> {
        let mut outcomes = Vec::new();
        let mut to_controller = msgs_in;
        while !to_controller.is_empty() {
            let (_, sent) = self
                .controller
                .messages::<NoBelief>(std::mem::take(&mut to_controller))
                .expect("handles");
            let mut to_world = Vec::new();
            for m in msgs(&sent) {
                match m {
                    Msg::WorldCommand(_) => {
                        self.commands += 1;
                        to_world.push(m.clone());
                    }
                    Msg::StepOutcome(o) => outcomes.push(o.clone()),
                    other => panic!("unexpected {other:?}"),
                }
            }
            if to_world.is_empty() {
                break;
            }
            let (_, replies) = self.world.messages::<NoBelief>(to_world).expect("answers");
            to_controller = msgs(&replies)
                .into_iter()
                .filter(|m| matches!(m, Msg::WorldReply(_)))
                .cloned()
                .collect();
        }
        outcomes
    }
}

#[test]
fn a_repeated_action_never_executes_its_step_twice() {
    let (setup, _files) = test_run("ctrl-repeat");
    let mut pair = Pair::new(&setup);
    let outcomes = pair.run(vec![pair.action(0, 0)]);
    assert_eq!(outcomes.len(), 1, "the step ran to its outcome");
    let commands = pair.commands;
    let world_after = *pair.world.core.state();
    // The same action again (a restarted planner, a history sample): the recorded outcome.
    let again = pair.run(vec![pair.action(0, 0)]);
    assert_eq!(again, outcomes, "the outcome again, identical");
    assert_eq!(pair.commands, commands, "no further command");
    assert_eq!(
        *pair.world.core.state(),
        world_after,
        "the robot did not move"
    );
}

#[test]
fn an_action_repeated_mid_step_sends_the_current_command_again_and_an_older_one_nothing() {
    let (setup, _files) = test_run("ctrl-running");
    let mut pair = Pair::new(&setup);
    let (_, first) = pair
        .controller
        .messages::<NoBelief>([pair.action(0, 0)])
        .expect("handles");
    let (_, again) = pair
        .controller
        .messages::<NoBelief>([pair.action(0, 0)])
        .expect("handles");
    assert_eq!(msgs(&first), msgs(&again), "the command in flight, again");
    assert!(matches!(
        msgs(&first)[..],
        [Msg::WorldCommand(WorldCommand { seq: 0, .. })]
    ));
    // Finish step 0, run step 1, then an action for step 0 is stale.
    pair.run(vec![pair.action(0, 0)]);
    pair.run(vec![pair.action(1, 3)]);
    let (_, stale) = pair
        .controller
        .messages::<NoBelief>([pair.action(0, 0)])
        .expect("handles");
    assert!(stale.is_empty(), "nothing for an older step: {stale:?}");
}

#[test]
fn a_refused_command_stops_the_controller_with_a_typed_error() {
    let (setup, _files) = test_run("ctrl-refused");
    let mut pair = Pair::new(&setup);
    let (_, sent) = pair
        .controller
        .messages::<NoBelief>([pair.action(0, 0)])
        .expect("handles");
    let Some(Sent::Msg(Msg::WorldCommand(cmd))) = sent.first() else {
        panic!("a command: {sent:?}")
    };
    let refusal = Msg::WorldReply(WorldReply {
        run: setup.run,
        episode: cmd.episode,
        step: cmd.step,
        seq: cmd.seq,
        duration: 0,
        handed_over: false,
        served: Vec::new(),
        spot: 0,
        t: 0,
        refused: Some("no".into()),
    });
    let err = pair
        .controller
        .messages::<NoBelief>([refusal])
        .expect_err("refused");
    assert!(
        matches!(err, ActorError::WorldRefused { seq: 0, .. }),
        "{err}"
    );
}

#[test]
fn messages_of_another_run_are_dropped() {
    let (setup, _files) = test_run("ctrl-foreign");
    let mut pair = Pair::new(&setup);
    let mut foreign = pair.action(0, 0);
    if let Msg::ActionMsg(a) = &mut foreign {
        a.run ^= 1;
    }
    let (_, sent) = pair
        .controller
        .messages::<NoBelief>([foreign])
        .expect("handles");
    assert!(sent.is_empty());
}
