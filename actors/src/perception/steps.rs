//! Each human's working step `w_step` from the Turtlebot's depth camera: the number of times a
//! human came within reach to take a tool.
//!
//! One depth camera serves every human: the robot faces human `j` only while it stands at `j`'s
//! delivery spot, and a human takes a tool only from the robot's basket, so the counter is told
//! which human the camera faces ([`StepCounter::watch`]) and attributes approaches to that human.
//! While it faces nobody (driving, at the tool table) frames are still health-checked but never
//! counted: walls and door frames come close then.
//!
//! The "minimum valid depth" of the paper is taken robustly: invalid (0) pixels are ignored, the
//! columns of [`StepCounterConfig::edge_margin_px`] at each edge (where passers-by walk) are
//! ignored, and the frame is *near* when at least [`StepCounterConfig::min_near_pixels`] valid
//! pixels are nearer than the threshold (the k-th smallest valid depth is below it), so isolated
//! flying pixels cannot trigger. Hysteresis: near when k pixels are below `enter_mm`, clear again
//! only when fewer than k are below `exit_mm`; an approach counts once, on entering.
//!
//! Guarantees: a frame that is stale, identical to the previous one, of the wrong size or garbage
//! (too many invalid or out-of-range pixels, or spatially incoherent) never changes a count. A
//! blind span longer than [`super::StreamConfig::max_blind_ns`] while facing a human (dropped,
//! frozen or garbage frames, or silence seen by [`StepCounter::poll`]), or a human already near
//! when the robot starts facing it, makes that human's count an error until the next episode
//! reset.

use serde::{Deserialize, Serialize};

use super::config::StepCounterConfig;
use super::stream::{Admission, FrameMeta, StreamFault, StreamHealth, StreamMonitor, StreamStats};
use super::{ConfigError, require};

/// Why a depth frame was rejected as garbage.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum DepthGarbage {
    /// Wrong geometry: `width x height` does not match the config or the slice.
    Geometry {
        /// Width given.
        width: usize,
        /// Height given.
        height: usize,
        /// Slice length.
        len: usize,
    },
    /// Too many invalid pixels (fraction).
    Invalid(f32),
    /// Too many pixels beyond the range (fraction).
    OutOfRange(f32),
    /// Neighbouring pixels disagree too much: noise, not a scene (mean step in mm).
    Incoherent(f32),
}

/// Why a count cannot be trusted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, thiserror::Error)]
pub enum CountFault {
    /// The camera was blind while facing the human.
    #[error("depth camera blind while facing the human: {0}")]
    Blind(StreamFault),
    /// The human was already near when the robot started facing it.
    #[error("human already near at {at_ns} ns when the robot started facing it")]
    NearWhenWatchStarted {
        /// Time of the frame.
        at_ns: u64,
    },
}

/// A count that cannot be given.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum StepCountError {
    /// The count may be wrong (see the fault).
    #[error("w_step of human {human} is unreliable: {fault}")]
    Compromised {
        /// The human.
        human: usize,
        /// Why.
        fault: CountFault,
    },
    /// No such human.
    #[error("no human {human} (the counter tracks {humans})")]
    UnknownHuman {
        /// Asked for.
        human: usize,
        /// Tracked.
        humans: usize,
    },
    /// The stream has not been seen up to the time asked for.
    #[error("depth frames trusted only up to {trusted_ns:?} ns, {needed_ns} ns needed")]
    NotCaughtUp {
        /// Last trusted frame.
        trusted_ns: Option<u64>,
        /// Time asked for.
        needed_ns: u64,
    },
}

/// An approach just counted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Approach {
    /// The human.
    pub human: usize,
    /// Its `w_step` after this approach.
    pub w_step: u32,
}

/// What a frame did (for the shell to log; every variant but `Trusted` left the counts alone).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DepthVerdict {
    /// Not later than the previous frame: ignored.
    Stale,
    /// Identical to the previous frame (frozen driver): ignored.
    Identical,
    /// Garbage: ignored.
    Garbage(DepthGarbage),
    /// Trusted.
    Trusted {
        /// Whether the counting region shows something near.
        near: bool,
        /// The approach it counted.
        approach: Option<Approach>,
        /// A fault this frame revealed (the blind span before it, a near human at watch start).
        fault: Option<CountFault>,
    },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
enum Presence {
    Unknown,
    Clear,
    Near,
}

#[derive(Clone, Copy, Debug)]
struct FrameStats {
    below_enter: u32,
    below_exit: u32,
}

/// Counts approaches per human (see the module guarantees). Serde: its working state, for an
/// actor that must continue after a restart (the stream's last frame is not kept, see
/// [`StreamMonitor`]).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StepCounter {
    config: StepCounterConfig,
    counts: Vec<u32>,
    faults: Vec<Option<CountFault>>,
    watching: Option<usize>,
    watch_started_ns: u64,
    presence: Presence,
    stream: StreamMonitor<u16>,
}

impl StepCounter {
    /// A counter for `humans` humans, all at `w_step = 0`, facing nobody.
    pub fn new(config: StepCounterConfig, humans: usize) -> Result<Self, ConfigError> {
        config.validate()?;
        require(humans >= 1, "humans", humans, "must be >= 1")?;
        Ok(Self {
            config,
            counts: vec![0; humans],
            faults: vec![None; humans],
            watching: None,
            watch_started_ns: 0,
            presence: Presence::Unknown,
            stream: StreamMonitor::new(config.stream, config.width * config.height),
        })
    }

    /// The settings.
    pub fn config(&self) -> &StepCounterConfig {
        &self.config
    }

    /// Starts an episode: every count back to 0, faults cleared, facing nobody (the robot starts
    /// at its start spot), so the time between episodes is no blind span.
    pub fn reset_episode(&mut self) {
        self.counts.fill(0);
        self.faults.fill(None);
        self.watching = None;
        self.presence = Presence::Unknown;
    }

    /// The robot now faces `human`'s delivery spot (`None`: nobody), from `now_ns` on.
    pub fn watch(&mut self, human: Option<usize>, now_ns: u64) -> Result<(), StepCountError> {
        if let Some(h) = human {
            self.check_human(h)?;
        }
        if human != self.watching {
            self.watching = human;
            self.watch_started_ns = now_ns;
            self.presence = Presence::Unknown;
        }
        Ok(())
    }

    /// The human the robot faces.
    pub fn watching(&self) -> Option<usize> {
        self.watching
    }

    fn check_human(&self, human: usize) -> Result<(), StepCountError> {
        if human < self.counts.len() {
            Ok(())
        } else {
            Err(StepCountError::UnknownHuman {
                human,
                humans: self.counts.len(),
            })
        }
    }

    /// Processes one depth frame (`depth_mm[y * width + x]`, millimetres, 0 = invalid).
    pub fn process(
        &mut self,
        meta: FrameMeta,
        width: usize,
        height: usize,
        depth_mm: &[u16],
    ) -> DepthVerdict {
        if width != self.config.width
            || height != self.config.height
            || depth_mm.len() != width * height
        {
            self.stream.reject(meta);
            return DepthVerdict::Garbage(DepthGarbage::Geometry {
                width,
                height,
                len: depth_mm.len(),
            });
        }
        match self.stream.admit(meta, depth_mm) {
            Admission::Stale => return DepthVerdict::Stale,
            Admission::Identical => return DepthVerdict::Identical,
            Admission::New => {}
        }
        let stats = match self.analyse(depth_mm) {
            Ok(stats) => stats,
            Err(garbage) => {
                self.stream.reject(meta);
                return DepthVerdict::Garbage(garbage);
            }
        };
        let span = self.stream.trust(meta);
        let mut fault = None;
        if self.watching.is_some() {
            let since = span
                .previous_trusted_ns
                .map_or(self.watch_started_ns, |t| t.max(self.watch_started_ns));
            fault = self
                .stream
                .blind_fault(since, meta.timestamp_ns, span.cause)
                .map(CountFault::Blind);
        }
        let k = self.config.min_near_pixels;
        let near = match self.presence {
            Presence::Near => stats.below_exit >= k,
            Presence::Clear | Presence::Unknown => stats.below_enter >= k,
        };
        let mut approach = None;
        if let Some(human) = self.watching {
            match (self.presence, near) {
                (Presence::Unknown, true) => {
                    fault = fault.or(Some(CountFault::NearWhenWatchStarted {
                        at_ns: meta.timestamp_ns,
                    }));
                }
                (Presence::Clear, true) if fault.is_none() && self.faults[human].is_none() => {
                    self.counts[human] += 1;
                    approach = Some(Approach {
                        human,
                        w_step: self.counts[human],
                    });
                }
                _ => {}
            }
            if let Some(f) = fault {
                self.faults[human].get_or_insert(f);
            }
            self.presence = if near {
                Presence::Near
            } else {
                Presence::Clear
            };
        }
        DepthVerdict::Trusted {
            near,
            approach,
            fault,
        }
    }

    /// One pass over the counting region: validity, coherence and the near-pixel counts.
    fn analyse(&self, depth_mm: &[u16]) -> Result<FrameStats, DepthGarbage> {
        let c = &self.config;
        let (x0, x1) = (c.edge_margin_px, c.width - c.edge_margin_px);
        let (mut invalid, mut out_of_range, mut below_enter, mut below_exit) =
            (0u32, 0u32, 0u32, 0u32);
        let (mut steps_mm, mut pairs) = (0u64, 0u32);
        for row in depth_mm.chunks_exact(c.width) {
            let mut previous = 0u16;
            for &d in &row[x0..x1] {
                if d == 0 {
                    invalid += 1;
                    previous = 0;
                    continue;
                }
                if d > c.max_range_mm {
                    out_of_range += 1;
                    previous = 0;
                    continue;
                }
                below_enter += u32::from(d < c.enter_mm);
                below_exit += u32::from(d < c.exit_mm);
                if previous != 0 {
                    steps_mm += u64::from(d.abs_diff(previous));
                    pairs += 1;
                }
                previous = d;
            }
        }
        let total = ((x1 - x0) * c.height) as f32;
        let invalid_fraction = invalid as f32 / total;
        if invalid_fraction > c.max_invalid_fraction {
            return Err(DepthGarbage::Invalid(invalid_fraction));
        }
        let out_fraction = out_of_range as f32 / total;
        if out_fraction > c.max_out_of_range_fraction {
            return Err(DepthGarbage::OutOfRange(out_fraction));
        }
        let roughness = if pairs == 0 {
            f32::INFINITY
        } else {
            steps_mm as f32 / pairs as f32
        };
        if roughness > c.max_mean_roughness_mm {
            return Err(DepthGarbage::Incoherent(roughness));
        }
        Ok(FrameStats {
            below_enter,
            below_exit,
        })
    }

    /// Notes the shell's clock: silence longer than allowed while facing a human compromises
    /// that human's count. Returns the fault when it does.
    pub fn poll(&mut self, now_ns: u64) -> Option<CountFault> {
        self.stream.observe_time(now_ns);
        let human = self.watching?;
        if self.faults[human].is_some() {
            return None;
        }
        let since = self
            .stream
            .last_trusted_ns()
            .map_or(self.watch_started_ns, |t| t.max(self.watch_started_ns));
        let cause = self.stream.cause();
        let fault = CountFault::Blind(self.stream.blind_fault(since, now_ns, cause)?);
        self.faults[human].get_or_insert(fault);
        Some(fault)
    }

    /// `w_step` of `human`, or why it cannot be trusted.
    pub fn count(&self, human: usize) -> Result<u32, StepCountError> {
        self.check_human(human)?;
        match self.faults[human] {
            Some(fault) => Err(StepCountError::Compromised { human, fault }),
            None => Ok(self.counts[human]),
        }
    }

    /// Every human's `w_step` as of `through_ns`: an error when a count is compromised or when no
    /// frame at or after `through_ns` has been trusted yet (an approach may still be unseen).
    pub fn counts_through(&self, through_ns: u64) -> Result<&[u32], StepCountError> {
        for human in 0..self.counts.len() {
            self.count(human)?;
        }
        match self.stream.last_trusted_ns() {
            Some(t) if t >= through_ns => Ok(&self.counts),
            trusted_ns => Err(StepCountError::NotCaughtUp {
                trusted_ns,
                needed_ns: through_ns,
            }),
        }
    }

    /// The stream's condition.
    pub fn health(&self) -> StreamHealth {
        self.stream.health()
    }

    /// The stream's counters.
    pub fn stats(&self) -> &StreamStats {
        self.stream.stats()
    }
}

#[cfg(test)]
mod tests {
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
}
