//! The recorder loop over the in-process transport, written to memory and read back.

use std::io::Cursor;
use std::sync::atomic::AtomicBool;

use super::*;
use crate::record::read::ReadError;
use crate::record::read::Recording;
use crate::transport::inproc::InprocTransport;
use crate::wire::messages::planner_to_controller::RootAction;
use crate::wire::{ArenaInput, ObservationSource};

fn action(episode: u32, step: u32, a: u32) -> ActionMsg {
    ActionMsg {
        run: 7,
        episode,
        step,
        action: a,
        simulations: 100 + u64::from(step),
        planning_us: 2_500,
        hit_deadline: false,
        missed_deadline: step == 1,
        belief_digest: 0xABCD,
        handoff_ns: 40_000,
        root: vec![
            RootAction {
                visits: 60,
                value: 1.5,
            },
            RootAction {
                visits: 40,
                value: -0.25,
            },
        ],
    }
}

fn observation(episode: u32, step: u32) -> Observation {
    Observation {
        run: 7,
        episode,
        step,
        obs: vec![1, 2, u16::try_from(step).unwrap()],
        reward: -1.0,
        terminal: false,
        source: ObservationSource::Perception,
    }
}

/// Publishes two steps (request, belief, frames, action, observation each) on `tx`, draining
/// the recorder `rx` into `sink` after each, as its loop would between wakes.
fn two_steps<O: Output>(rx: &mut InprocTransport, sink: &mut O) -> Recorded {
    let prefix = rx.prefix().clone();
    let mut tx = InprocTransport::open(&prefix).unwrap();
    let (events_tx, events) = mpsc::channel();
    let clock = std::sync::atomic::AtomicU64::new(1_000_000);
    let now = || clock.fetch_add(1_000_000, std::sync::atomic::Ordering::Relaxed);
    let mut recorded = Recorded::default();
    for step in 0..2u32 {
        tx.send(&PlanRequest {
            run: 7,
            episode: 0,
            step,
            steps_left: 10 - step,
            belief_sent_ns: 5,
        })
        .unwrap();
        let states = [step as u16, 3, step as u16, 4];
        let net = [0.5f32; 3];
        tx.publish_belief(&ArenaInput {
            run: 7,
            episode: 0,
            step,
            nets_per_set: 1,
            sets: crate::wire::ArenaSets::Inline(&[&net]),
            particle_sets: &[0, 0],
            particle_members: &[1, 0],
            state_len: 2,
            states: &states,
        })
        .unwrap();
        tx.publish_frame(|f: &mut DepthFrame| {
            f.header.timestamp_ns = 9_000 + u64::from(step);
            f.depth_mm[0] = 1234;
        })
        .unwrap();
        tx.publish_frame(|f: &mut RgbFrame| f.rgb[1] = 77).unwrap();
        tx.send(&action(0, step, step % 2)).unwrap();
        tx.send(&observation(0, step)).unwrap();
        events_tx
            .send(SupervisorEvent::of(
                Duration::from_millis(u64::from(step)),
                &Record::RestartScheduled {
                    actor: crate::wire::Actor::Planner,
                    after: Duration::from_millis(100),
                },
            ))
            .unwrap();
        let got = record(rx, sink, &events, &AtomicBool::new(true), &now).unwrap();
        for (topic, n) in got.messages {
            *recorded.messages.entry(topic).or_insert(0) += n;
        }
    }
    recorded
}

fn recorder_endpoint(tag: &str) -> InprocTransport {
    let mut rx = InprocTransport::open(&RunPrefix::unique(tag).unwrap()).unwrap();
    for stream in Stream::ALL {
        rx.subscribe(stream).unwrap();
    }
    rx
}

#[test]
fn every_stream_is_recorded_on_its_channel_and_reads_back() {
    let mut rx = recorder_endpoint("rec-all");
    let mut sink = McapSink::new(Cursor::new(Vec::new())).unwrap();
    let recorded = two_steps(&mut rx, &mut sink);
    let bytes = sink.finish().unwrap().into_inner();
    let recording = Recording::from_bytes(Path::new("mem.mcap"), &bytes).unwrap();
    assert_eq!(recording.damage, None);
    // Every channel is declared with a schema, even those without messages.
    assert_eq!(recording.channels.len(), Topic::all().count());
    for channel in recording.channels.values() {
        assert_eq!(channel.schema_encoding, "jsonschema", "{}", channel.topic);
        assert_eq!(channel.message_encoding, "json", "{}", channel.topic);
        assert!(!channel.schema.is_empty(), "{}", channel.topic);
    }
    let actions: Vec<ActionMsg> = recording
        .decode(Topic::Stream(Stream::Action))
        .unwrap()
        .into_iter()
        .map(|(_, a)| a)
        .collect();
    assert_eq!(actions, vec![action(0, 0, 0), action(0, 1, 1)]);
    let observations: Vec<(u64, Observation)> = recording
        .decode(Topic::Stream(Stream::Observation))
        .unwrap();
    assert_eq!(observations[1].1, observation(0, 1));
    let beliefs: Vec<(u64, BeliefSummary)> =
        recording.decode(Topic::Stream(Stream::Belief)).unwrap();
    assert_eq!(beliefs.len(), 2);
    assert_eq!(beliefs[1].1.step, 1);
    assert_eq!(beliefs[1].1.particles, 2);
    assert_eq!(
        beliefs[1].1.marginals,
        vec![vec![[1, 2]], vec![[3, 1], [4, 1]]]
    );
    assert_eq!(beliefs[1].1.concentration, vec![1.0, 0.5]);
    assert_eq!(
        beliefs[1].1.members,
        vec![[0, 1], [1, 1]],
        "a particle of member 0 and one of member 1"
    );
    let depth: Vec<(u64, RawImage)> = recording.decode(Topic::Stream(Stream::DepthFrame)).unwrap();
    assert_eq!(depth.len(), 2);
    assert_eq!(&depth[0].1.pixels().unwrap()[..2], &1234u16.to_le_bytes());
    let timings: Vec<(u64, StepTiming)> = recording.decode(Topic::Timing).unwrap();
    assert_eq!(timings.len(), 2);
    assert!(timings[1].1.missed_deadline);
    assert_eq!(timings[0].1.planning_ms, 2.5);
    assert!(timings[0].1.request_to_action_ms.unwrap() > 0.0);
    let events: Vec<(u64, SupervisorEvent)> = recording.decode(Topic::Supervisor).unwrap();
    assert_eq!(events.len(), 2);
    assert_eq!(events[0].1.kind, "RestartScheduled");
    assert_eq!(events[0].1.actor, Some(crate::wire::Actor::Planner));
    // What the loop counted is what the file holds.
    let counts = recording.counts();
    for (topic, n) in recorded.messages {
        let id = recording.channel_of(&topic.name()).unwrap();
        assert_eq!(counts[&id], n, "{topic:?}");
        // The live view advertises the same ids.
        assert_eq!(id, topic.channel_id(), "{topic:?}");
    }
}

/// An output that wants the actions only.
#[derive(Default)]
struct ActionsOnly {
    got: Vec<(Topic, ActionMsg)>,
    steps: u32,
}

impl Output for ActionsOnly {
    fn wants(&self, topic: Topic) -> bool {
        topic == Topic::Stream(Stream::Action)
    }

    fn write(&mut self, topic: Topic, _: u64, _: u64, message: &[u8]) -> Result<(), SinkError> {
        self.got
            .push((topic, serde_json::from_slice(message).unwrap()));
        Ok(())
    }

    fn end_of_step(&mut self) -> Result<(), SinkError> {
        self.steps += 1;
        Ok(())
    }
}

#[test]
fn an_output_is_handed_only_what_it_wants_and_every_step_end() {
    let mut rx = recorder_endpoint("rec-want");
    let mut out = ActionsOnly::default();
    let recorded = two_steps(&mut rx, &mut out);
    let action_topic = Topic::Stream(Stream::Action);
    assert_eq!(recorded.messages, BTreeMap::from([(action_topic, 2)]));
    assert_eq!(
        out.got,
        vec![
            (action_topic, action(0, 0, 0)),
            (action_topic, action(0, 1, 1))
        ]
    );
    assert_eq!(out.steps, 2);
}

#[test]
fn a_recording_cut_anywhere_reads_up_to_its_last_complete_chunk() {
    let mut rx = recorder_endpoint("rec-cut");
    let mut sink = McapSink::new(Cursor::new(Vec::new())).unwrap();
    two_steps(&mut rx, &mut sink);
    let bytes = sink.finish().unwrap().into_inner();
    let whole = Recording::from_bytes(Path::new("mem.mcap"), &bytes).unwrap();
    let path = Path::new("cut.mcap");
    let mut most = 0;
    for cut in (0..bytes.len()).step_by(997) {
        match Recording::from_bytes(path, &bytes[..cut]) {
            Ok(partial) => {
                // A cut in the summary section loses nothing of the data.
                assert!(
                    partial.damage.is_some() || partial.messages == whole.messages,
                    "cut at {cut}"
                );
                assert_eq!(
                    partial.messages[..],
                    whole.messages[..partial.messages.len()],
                    "cut at {cut}"
                );
                if partial.damage.is_some() && partial.messages.len() < whole.messages.len() {
                    most = most.max(partial.messages.len());
                }
            }
            Err(e) => assert!(matches!(e, ReadError::NotMcap { .. }), "cut at {cut}: {e}"),
        }
    }
    // The first step's chunk survives a cut inside the second.
    assert!(most > 0);
}

#[test]
fn garbage_is_not_mcap_and_says_so_in_one_line() {
    for bytes in [
        &b""[..],
        b"hello world",
        mcap::MAGIC,
        &[0x89, b'M', b'C', b'A', b'P', 0x30, b'\r', b'\n', 0xFF, 1, 2],
    ] {
        let e = Recording::from_bytes(Path::new("bad.mcap"), bytes).unwrap_err();
        let line = e.to_string();
        assert!(
            line.starts_with("bad.mcap: not an MCAP recording ("),
            "{line}"
        );
        assert!(!line.contains('\n'), "{line}");
    }
}
