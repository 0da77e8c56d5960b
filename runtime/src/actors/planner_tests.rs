//! The planner adapter without a transport: plan requests and beliefs in, actions out.

use robrl_actors::learner::BeliefSettings;
use robrl_actors::learner::online::LearnerCore;
use robrl_domains::Otd;

use super::*;
use crate::actors::belief_arena::BeliefLayout;
use crate::actors::harness::{Harness, OwnedBelief, msgs, test_run, tiny_prior};

fn planner(setup: &mut RunSetup) -> Harness<PlannerActor<Otd, OwnedBelief>> {
    setup.config.planner.sims = Some(64);
    Harness::new(PlannerActor::new(
        setup,
        Otd::with_order([0, 1, 2]),
        tiny_prior(),
    ))
}

/// The belief of step (0, 0), laid out as the learner publishes it.
fn belief(run: u64) -> OwnedBelief {
    let settings = BeliefSettings {
        particles: 16,
        ..BeliefSettings::default()
    };
    let core = LearnerCore::new(Otd::with_order([0, 1, 2]), tiny_prior(), settings, 7, 1);
    OwnedBelief::lay_out(&BeliefLayout::of(core.belief()).input(run, 0, 0)).expect("lays out")
}

fn request(run: u64, step: u32) -> Msg {
    Msg::PlanRequest(PlanRequest {
        run,
        episode: 0,
        step,
        steps_left: 10,
        belief_sent_ns: 0,
    })
}

fn actions(sent: &[crate::actors::harness::Sent]) -> Vec<ActionMsg> {
    msgs(sent)
        .into_iter()
        .filter_map(|m| match m {
            Msg::ActionMsg(a) => Some(a.clone()),
            _ => None,
        })
        .collect()
}

#[test]
fn a_repeated_request_is_answered_with_the_same_action_without_planning_again() {
    let (mut setup, _files) = test_run("plan-repeat");
    let mut h = planner(&mut setup);
    let run = setup.run;
    let (_, sent) = h
        .wake([Input::Belief(belief(run)), Input::Message(request(run, 0))])
        .expect("plans");
    let first = actions(&sent);
    assert_eq!(first.len(), 1, "one action");
    assert_eq!(
        first[0].simulations, 64,
        "the budget, the clock standing still"
    );
    h.time.advance(Duration::from_secs(5));
    let (_, again) = h.wake([Input::Message(request(run, 0))]).expect("answers");
    assert_eq!(
        actions(&again),
        first,
        "the action already chosen, unchanged"
    );
}

#[test]
fn a_request_waits_for_its_belief() {
    let (mut setup, _files) = test_run("plan-wait");
    let mut h = planner(&mut setup);
    let run = setup.run;
    let (_, sent) = h.wake([Input::Message(request(run, 0))]).expect("waits");
    assert!(sent.is_empty(), "no belief yet");
    let (_, sent) = h.wake([Input::Belief(belief(run))]).expect("plans");
    assert_eq!(actions(&sent).len(), 1);
    // A belief of another step is not planned on.
    let (_, sent) = h.wake([Input::Message(request(run, 1))]).expect("waits");
    assert!(sent.is_empty(), "the belief is for step 0");
}

#[test]
fn the_same_belief_and_request_give_the_same_action() {
    let (mut setup, _files) = test_run("plan-same");
    let run = setup.run;
    let mut a = planner(&mut setup);
    let mut b = planner(&mut setup);
    let plan = |h: &mut Harness<PlannerActor<Otd, OwnedBelief>>| {
        let (_, sent) = h
            .wake([Input::Belief(belief(run)), Input::Message(request(run, 0))])
            .expect("plans");
        actions(&sent)
    };
    assert_eq!(plan(&mut a), plan(&mut b));
}

#[test]
fn a_belief_for_other_networks_is_refused_and_the_request_waits() {
    let (mut setup, _files) = test_run("plan-refuse");
    let mut h = planner(&mut setup);
    let run = setup.run;
    let nets: Vec<&[f32]> = vec![&[1.0], &[2.0]];
    let wrong = OwnedBelief::lay_out(&crate::wire::ArenaInput {
        run,
        episode: 0,
        step: 0,
        nets_per_set: 2,
        sets: crate::wire::ArenaSets::Inline(&nets),
        particle_sets: &[0],
        particle_members: &[0],
        state_len: 0,
        states: &[],
    })
    .expect("lays out");
    let (_, sent) = h
        .wake([Input::Belief(wrong), Input::Message(request(run, 0))])
        .expect("refuses, goes on");
    assert!(sent.is_empty(), "no action on a belief of other networks");
    let (_, sent) = h.wake([Input::Belief(belief(run))]).expect("plans");
    assert_eq!(
        actions(&sent).len(),
        1,
        "planned once a fitting belief came"
    );
}
