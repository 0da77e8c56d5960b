//! Unit tests of the step counter (the parent module).

use super::*;
use crate::camera::{
    DEPTH_HEIGHT, DEPTH_PIXELS, DEPTH_WIDTH, DepthScene, Edge, NuisanceConfig, PasserBy,
    PersonInView, render_depth,
};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

const PERIOD: u64 = 33_333_333;

struct Rig {
    counter: StepCounter,
    rng: Pcg64Mcg,
    frame: Vec<u16>,
    seq: u64,
}

impl Rig {
    fn new() -> Self {
        let mut counter = StepCounter::new(StepCounterConfig::default(), 2).expect("valid");
        counter.watch(Some(0), 0).expect("human 0");
        Self {
            counter,
            rng: Pcg64Mcg::seed_from_u64(5),
            frame: vec![0; DEPTH_PIXELS],
            seq: 0,
        }
    }

    fn show(&mut self, depth_mm: Option<u16>) -> DepthVerdict {
        let scene = DepthScene {
            person: depth_mm.map(|d| PersonInView {
                center_x: 80.0,
                depth_mm: d,
            }),
            ..DepthScene::EMPTY
        };
        render_depth(
            &scene,
            &NuisanceConfig::harsh().depth,
            &mut self.rng,
            &mut self.frame,
        )
        .expect("size");
        self.seq += 1;
        let meta = FrameMeta {
            seq: self.seq,
            timestamp_ns: self.seq * PERIOD,
        };
        self.counter
            .process(meta, DEPTH_WIDTH, DEPTH_HEIGHT, &self.frame)
    }

    fn walk(&mut self, depths: &[u16]) {
        for &d in depths {
            self.show(Some(d));
        }
    }
}

#[test]
fn the_pause_between_episodes_is_no_blind_span() {
    let mut rig = Rig::new();
    rig.show(None);
    rig.walk(&[2000, 600, 2000]);
    rig.show(None);
    assert_eq!(rig.counter.count(0), Ok(1));
    // The next episode starts much later, and its first step delivers to the same human.
    rig.counter.reset_episode();
    rig.seq += 1000;
    let start = (rig.seq + 1) * PERIOD;
    rig.counter.watch(Some(0), start).expect("human 0");
    rig.show(None);
    rig.walk(&[2000, 600, 2000]);
    assert_eq!(
        rig.counter.count(0),
        Ok(1),
        "a count, not a blind-span error"
    );
}

#[test]
fn a_saved_counter_continues_where_the_original_would() {
    let mut rig = Rig::new();
    rig.show(None);
    // Saved in the middle of an approach, as a killed actor's last state may be.
    rig.walk(&[2000, 900, 600, 450]);
    let saved = serde_json::to_string(&rig.counter).expect("serializes");
    assert!(
        saved.len() < 4096,
        "no frame in the state: {} bytes",
        saved.len()
    );
    let mut restored: StepCounter = serde_json::from_str(&saved).expect("deserializes");
    let mut original = rig.counter.clone();
    let frames: Vec<Vec<u16>> = [Some(450), Some(900), Some(2500), None, Some(600), None]
        .iter()
        .map(|&d| {
            rig.show(d);
            rig.frame.clone()
        })
        .collect();
    for (i, frame) in frames.iter().enumerate() {
        let meta = FrameMeta {
            seq: 10 + i as u64,
            timestamp_ns: (10 + i as u64) * PERIOD,
        };
        assert_eq!(
            restored.process(meta, DEPTH_WIDTH, DEPTH_HEIGHT, frame),
            original.process(meta, DEPTH_WIDTH, DEPTH_HEIGHT, frame),
            "frame {i}"
        );
    }
    assert_eq!(
        restored.count(0),
        Ok(2),
        "the approach in progress counted once"
    );
    assert_eq!(restored.count(0), original.count(0));
    // A frame already seen before the save stays stale after it.
    let old = FrameMeta {
        seq: 3,
        timestamp_ns: 3 * PERIOD,
    };
    let mut fresh: StepCounter = serde_json::from_str(&saved).expect("deserializes");
    assert_eq!(
        fresh.process(old, DEPTH_WIDTH, DEPTH_HEIGHT, &frames[0]),
        DepthVerdict::Stale
    );
}

#[test]
fn one_approach_counts_once_even_when_hovering_between_thresholds() {
    let mut rig = Rig::new();
    rig.show(None);
    rig.walk(&[
        3000, 2000, 1200, 800, 600, 450, 450, 850, 900, 850, 500, 450, 900, 1200, 2500,
    ]);
    rig.show(None);
    assert_eq!(rig.counter.count(0), Ok(1));
    rig.walk(&[2000, 900, 750, 720, 900, 2000]);
    assert_eq!(
        rig.counter.count(0),
        Ok(1),
        "a near miss above enter_mm is no approach"
    );
    rig.walk(&[1500, 600, 450, 2000]);
    assert_eq!(rig.counter.count(0), Ok(2));
    assert_eq!(rig.counter.count(1), Ok(0));
    assert_eq!(
        rig.counter.counts_through(rig.seq * PERIOD),
        Ok(&[2, 0][..])
    );
}

#[test]
fn a_passer_by_at_the_edge_never_counts() {
    let mut rig = Rig::new();
    for (edge, columns) in [(Edge::Left, 18), (Edge::Right, 20), (Edge::Left, 4)] {
        let scene = DepthScene {
            passer_by: Some(PasserBy {
                edge,
                visible_columns: columns,
                depth_mm: 400,
            }),
            ..DepthScene::EMPTY
        };
        render_depth(
            &scene,
            &NuisanceConfig::harsh().depth,
            &mut rig.rng,
            &mut rig.frame,
        )
        .expect("size");
        rig.seq += 1;
        let meta = FrameMeta {
            seq: rig.seq,
            timestamp_ns: rig.seq * PERIOD,
        };
        let verdict = rig
            .counter
            .process(meta, DEPTH_WIDTH, DEPTH_HEIGHT, &rig.frame);
        assert!(
            matches!(verdict, DepthVerdict::Trusted { near: false, .. }),
            "{verdict:?}"
        );
    }
    assert_eq!(rig.counter.count(0), Ok(0));
}

#[test]
fn frames_facing_nobody_never_count() {
    let mut rig = Rig::new();
    rig.counter.watch(None, 0).expect("nobody");
    rig.walk(&[2000, 500, 400, 2000, 500]);
    assert_eq!(rig.counter.count(0), Ok(0));
    assert_eq!(rig.counter.count(1), Ok(0));
}

#[test]
fn a_frozen_camera_during_an_approach_compromises_the_count() {
    let mut rig = Rig::new();
    rig.walk(&[3000, 2500]);
    for i in 0..20 {
        if i == 6 {
            assert_eq!(rig.counter.health(), StreamHealth::Frozen);
        }
        rig.seq += 1;
        let meta = FrameMeta {
            seq: rig.seq,
            timestamp_ns: rig.seq * PERIOD,
        };
        assert_eq!(
            rig.counter
                .process(meta, DEPTH_WIDTH, DEPTH_HEIGHT, &rig.frame.clone()),
            DepthVerdict::Identical
        );
    }
    assert!(matches!(rig.counter.health(), StreamHealth::Blind(_)));
    let verdict = rig.show(Some(2500));
    assert!(matches!(
        verdict,
        DepthVerdict::Trusted { fault: Some(CountFault::Blind(f)), .. }
            if f.cause == super::super::stream::BlindCause::Frozen
    ));
    assert!(matches!(
        rig.counter.count(0),
        Err(StepCountError::Compromised { human: 0, .. })
    ));
    rig.counter.reset_episode();
    assert_eq!(rig.counter.count(0), Ok(0));
}

#[test]
fn silence_while_watching_is_a_fault_and_garbage_never_counts() {
    let mut rig = Rig::new();
    rig.show(None);
    let now = rig.seq * PERIOD;
    assert_eq!(rig.counter.poll(now + 100_000_000), None);
    assert!(rig.counter.poll(now + 400_000_000).is_some());
    assert!(rig.counter.count(0).is_err());

    let mut rig = Rig::new();
    rig.show(None);
    let near = vec![400u16; DEPTH_PIXELS];
    let mut garbage = near.clone();
    for (i, d) in garbage.iter_mut().enumerate() {
        *d = if i % 2 == 0 { 300 } else { 60000 };
    }
    for (i, frame) in [vec![0u16; DEPTH_PIXELS], garbage].iter().enumerate() {
        let meta = FrameMeta {
            seq: 100 + i as u64,
            timestamp_ns: rig.seq * PERIOD + 1 + i as u64,
        };
        assert!(matches!(
            rig.counter.process(meta, DEPTH_WIDTH, DEPTH_HEIGHT, frame),
            DepthVerdict::Garbage(_)
        ));
    }
    let meta = FrameMeta {
        seq: 200,
        timestamp_ns: rig.seq * PERIOD + 10,
    };
    assert!(matches!(
        rig.counter.process(
            meta,
            DEPTH_WIDTH,
            DEPTH_HEIGHT - 1,
            &near[..DEPTH_PIXELS - DEPTH_WIDTH]
        ),
        DepthVerdict::Garbage(DepthGarbage::Geometry { .. })
    ));
    assert_eq!(rig.counter.count(0), Ok(0));
}

#[test]
fn a_human_already_near_when_watching_starts_is_flagged() {
    let mut rig = Rig::new();
    rig.counter.watch(None, 0).expect("nobody");
    rig.show(Some(450));
    rig.counter
        .watch(Some(1), rig.seq * PERIOD)
        .expect("human 1");
    let verdict = rig.show(Some(450));
    assert!(matches!(
        verdict,
        DepthVerdict::Trusted {
            fault: Some(CountFault::NearWhenWatchStarted { .. }),
            ..
        }
    ));
    assert!(rig.counter.count(1).is_err());
    assert_eq!(
        rig.counter.watch(Some(2), 0),
        Err(StepCountError::UnknownHuman {
            human: 2,
            humans: 2
        })
    );
}

#[test]
fn config_is_validated_and_deserializable() {
    let bad = StepCounterConfig {
        exit_mm: 600,
        ..StepCounterConfig::default()
    };
    assert_eq!(bad.validate().map_err(|e| e.field), Err("exit_mm"));
    assert!(StepCounter::new(StepCounterConfig::default(), 0).is_err());
    let json = r#"{"enter_mm": 650, "stream": {"max_blind_ns": 300000000}}"#;
    let parsed: StepCounterConfig = serde_json::from_str(json).expect("parses");
    assert_eq!(parsed.enter_mm, 650);
    assert_eq!(parsed.stream.frozen_after_frames, 5);
    assert!(serde_json::from_str::<StepCounterConfig>(r#"{"enter": 1}"#).is_err());
}
