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
mod tests;
