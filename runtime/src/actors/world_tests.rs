//! The world adapter without a transport: commands in, replies, frames and scores out.

use robrl_domains::workspace::{MacroAction, Primitive};
use robrl_domains::{Otd, SimulatedDomain};

use super::*;
use crate::actors::harness::{Harness, Sent, msgs, test_run};
use crate::actors::io::NoBelief;

fn command(run: u64, step: u32, seq: u32, primitive: Primitive) -> Msg {
    let (action, arrive) = match primitive {
        Primitive::Proceed(a) => (a, false),
        Primitive::Arrive(a) => (a, true),
    };
    let index = match action {
        MacroAction::GetTool(i) => u32::from(i),
        MacroAction::Deliver(j) => 3 + u32::from(j),
    };
    Msg::WorldCommand(WorldCommand {
        run,
        episode: 0,
        step,
        seq,
        primitive: crate::wire::WirePrimitive {
            action: index,
            arrive,
        },
    })
}

fn world(setup: &RunSetup) -> (Harness<WorldActor<Otd>>, Vec<Primitive>) {
    let domain = Otd::with_order([0, 1, 2]);
    let ws = domain.workspace().clone();
    let plan = ws.primitive_plan(&ws.initial_state(), MacroAction::GetTool(0));
    (
        Harness::new(WorldActor::new(setup, domain).expect("builds")),
        plan,
    )
}

fn replies(sent: &[Sent]) -> Vec<WorldReply> {
    msgs(sent)
        .into_iter()
        .filter_map(|m| match m {
            Msg::WorldReply(r) => Some(r.clone()),
            _ => None,
        })
        .collect()
}

#[test]
fn a_repeated_command_is_answered_from_the_record_and_moves_nothing() {
    let (setup, _files) = test_run("world-repeat");
    let (mut h, plan) = world(&setup);
    assert!(plan.len() > 1, "GetTool(0) takes several primitive steps");
    let cmd = command(setup.run, 0, 0, plan[0]);
    let (_, first) = h.messages::<NoBelief>([cmd.clone()]).expect("answers");
    let after = *h.core.state();
    let (_, again) = h.messages::<NoBelief>([cmd]).expect("answers");
    assert_eq!(replies(&first).len(), 1);
    assert_eq!(replies(&first), replies(&again), "the same reply");
    assert_eq!(*h.core.state(), after, "the repeat moved nothing");
    assert!(replies(&first)[0].refused.is_none());
}

#[test]
fn a_refused_command_is_answered_with_the_reason_and_moves_nothing() {
    let (setup, _files) = test_run("world-refuse");
    let (mut h, _) = world(&setup);
    let before = *h.core.state();
    let mut cmd = command(setup.run, 0, 0, Primitive::Proceed(MacroAction::GetTool(0)));
    if let Msg::WorldCommand(c) = &mut cmd {
        c.primitive.action = 99;
    }
    let (_, sent) = h.messages::<NoBelief>([cmd]).expect("answers");
    let replies = replies(&sent);
    assert_eq!(replies.len(), 1);
    assert!(
        replies[0]
            .refused
            .as_deref()
            .is_some_and(|why| why.contains("99"))
    );
    assert_eq!(*h.core.state(), before);
}

#[test]
fn a_concluded_step_is_filmed_in_place_then_scored_with_the_frames_times() {
    let (setup, _files) = test_run("world-film");
    let (mut h, plan) = world(&setup);
    let mut last = Vec::new();
    for (seq, p) in plan.iter().enumerate() {
        let (_, sent) = h
            .messages::<NoBelief>([command(setup.run, 0, seq as u32, *p)])
            .expect("answers");
        last = sent;
    }
    let kinds: Vec<&str> = last
        .iter()
        .map(|s| match s {
            Sent::Msg(Msg::WorldReply(_)) => "reply",
            Sent::Msg(Msg::SimScore(_)) => "score",
            Sent::Depth(_) => "depth",
            Sent::Rgb(_) => "rgb",
            _ => "other",
        })
        .collect();
    assert_eq!(
        kinds,
        [
            "reply", "depth", "depth", "depth", "depth", "rgb", "rgb", "rgb", "score"
        ]
    );
    let Some(Sent::Msg(Msg::SimScore(score))) = last.last() else {
        unreachable!("checked above")
    };
    let Some(Sent::Depth(first)) = last.get(1) else {
        unreachable!("checked above")
    };
    let Some(Sent::Depth(final_depth)) = last.get(4) else {
        unreachable!("checked above")
    };
    assert_eq!(score.frames_from_ns, first.header.timestamp_ns);
    assert_eq!(score.frames_through_ns, final_depth.header.timestamp_ns);
    assert_eq!(score.taken_tools, vec![None], "nobody was served");
}

#[test]
fn without_cameras_the_world_publishes_the_observation_itself() {
    let (mut setup, _files) = test_run("world-truth");
    setup.config.world.observations = crate::config::ObservationMode::GroundTruth;
    let (mut h, plan) = world(&setup);
    let mut observations = Vec::new();
    for (seq, p) in plan.iter().enumerate() {
        let (_, sent) = h
            .messages::<NoBelief>([command(setup.run, 0, seq as u32, *p)])
            .expect("answers");
        assert!(sent.iter().all(|s| matches!(s, Sent::Msg(_))), "no frames");
        observations.extend(msgs(&sent).into_iter().filter_map(|m| match m {
            Msg::Observation(o) => Some(o.clone()),
            _ => None,
        }));
    }
    assert_eq!(observations.len(), 1, "one observation, at the step's end");
    assert_eq!(observations[0].source, ObservationSource::WorldStandIn);
}
