//! A seeded scenario: one tick per frame period of both cameras, each tick with the scenes to
//! render, how each frame is delivered (fresh, dropped, repeated, garbage) and the ground truth.
//!
//! The choreography alternates *drive* phases (the robot moves; nobody is watched; walls and door
//! frames may come close, which must never count) and *watch* phases (the robot stands at human
//! `j`'s delivery spot): the human walks up from its bench, comes within reach, takes a tool
//! (sometimes backing off half-way and leaning in again), and walks back; or it only comes part
//! of the way (a near miss, which is no approach). Passers-by walk along the image edges at any
//! time; Fetch takes tools off the table at random ticks and the table is refilled once empty.
//!
//! Ground truth: every approach has an id; [`SequenceTick::approach_in_view`] names the approach
//! whose person is in view (from the first step toward the robot to the last step away), and
//! [`SequenceTick::approaches`] counts the approaches per human that came within reach so far.

use rand::Rng;

use super::depth::{DepthScene, Edge, NearObject, PasserBy, PersonInView};
use super::geometry::{DEPTH_HEIGHT, DEPTH_WIDTH, PixelRect};
use super::noise::{Illumination, NuisanceConfig};
use super::table::{SlotContent, TableLayout, TableScene};
use robrl_domains::workspace::MAX_HUMANS;

/// Depth at which a person is at its bench, out of view of the delivery spot.
const BENCH_MM: u16 = 3400;
/// Columns at each image edge a passer-by may cover.
const PASSER_COLUMNS: u16 = 16;

/// Settings of a scenario.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScenarioConfig {
    /// Humans, each with its own delivery spot (1 or 2).
    pub n_humans: usize,
    /// The table.
    pub table: TableLayout,
    /// Time between two frames of either camera, in nanoseconds.
    pub frame_period_ns: u64,
    /// Nuisances.
    pub nuisance: NuisanceConfig,
}

/// How a frame of one camera reaches the perception actor this tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DepthDelivery {
    /// A new frame of the current scene.
    Fresh,
    /// No frame this tick.
    Dropped,
    /// The previous frame again, header included.
    Repeated,
    /// A new header over garbage pixels (a broken driver).
    Garbage,
}

/// How the RGB frame reaches the perception actor this tick (same cases as depth).
pub type RgbDelivery = DepthDelivery;

/// One approach of the ground truth.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ApproachTruth {
    /// Its id, from 0 in the order the approaches start.
    pub id: u32,
    /// The human who approaches.
    pub human: usize,
    /// Whether it leans in twice, backing off to between the thresholds in between (one
    /// approach all the same).
    pub leans_twice: bool,
}

/// Everything about one tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SequenceTick {
    /// Tick number, from 0.
    pub tick: u64,
    /// Capture time of this tick's frames, in nanoseconds.
    pub timestamp_ns: u64,
    /// Which human's delivery spot the robot stands at, if any.
    pub watching: Option<usize>,
    /// The depth scene.
    pub depth_scene: DepthScene,
    /// How the depth frame is delivered.
    pub depth: DepthDelivery,
    /// The depth frame's sequence number (every capture gets one, dropped ones too).
    pub depth_seq: u64,
    /// The table scene.
    pub table: TableScene,
    /// The table lighting.
    pub light: Illumination,
    /// How the RGB frame is delivered.
    pub rgb: RgbDelivery,
    /// The RGB frame's sequence number.
    pub rgb_seq: u64,
    /// The approach whose person is in view.
    pub approach_in_view: Option<ApproachTruth>,
    /// Approaches per human that came within reach up to this tick.
    pub approaches: [u32; MAX_HUMANS],
}

impl SequenceTick {
    /// `true` when the RGB frame is fresh and taken under the nominal lighting.
    pub fn rgb_is_clean(&self) -> bool {
        self.rgb == DepthDelivery::Fresh && self.light == Illumination::NOMINAL
    }
}

#[derive(Clone, Copy, Debug)]
struct Walk {
    approach: Option<ApproachTruth>,
    waypoints: [u16; 4],
    holds: [u16; 4],
    n_waypoints: usize,
    next: usize,
    hold_left: u16,
    depth_mm: f32,
    speed_mm: f32,
    center_x: f32,
    reach_mm: u16,
    reached: bool,
}

#[derive(Clone, Copy, Debug)]
enum Phase {
    Drive {
        ticks_left: u32,
        wall_mm: u16,
        object: Option<NearObject>,
    },
    Watch {
        human: usize,
        before: u32,
        walk: Option<Walk>,
        after: u32,
    },
}

#[derive(Clone, Copy, Debug)]
struct Passer {
    ticks_left: u32,
    passer: PasserBy,
}

/// A seeded scenario generator; randomness comes from the generator passed to [`Sequence::next`].
#[derive(Clone, Debug)]
pub struct Sequence {
    config: ScenarioConfig,
    tick: u64,
    phase: Phase,
    passer: Option<Passer>,
    table: TableScene,
    empty_for: u32,
    light: Illumination,
    depth_seq: u64,
    rgb_seq: u64,
    next_approach: u32,
    approaches: [u32; MAX_HUMANS],
    had_depth: bool,
    had_rgb: bool,
}

impl Sequence {
    /// A scenario starting with a full table, nominal lighting and the robot driving.
    ///
    /// # Panics
    /// If `config.n_humans` is not in `1..=MAX_HUMANS` (a test's programming error).
    pub fn new(config: ScenarioConfig) -> Self {
        assert!(
            (1..=MAX_HUMANS).contains(&config.n_humans),
            "1..={MAX_HUMANS} humans"
        );
        Self {
            table: config.table.full_table(),
            config,
            tick: 0,
            phase: Phase::Drive {
                ticks_left: 20,
                wall_mm: 3000,
                object: None,
            },
            passer: None,
            empty_for: 0,
            light: Illumination::NOMINAL,
            depth_seq: 0,
            rgb_seq: 0,
            next_approach: 0,
            approaches: [0; MAX_HUMANS],
            had_depth: false,
            had_rgb: false,
        }
    }

    /// The settings.
    pub fn config(&self) -> &ScenarioConfig {
        &self.config
    }

    /// Approaches started so far (ids `0..approaches_started()`).
    pub fn approaches_started(&self) -> u32 {
        self.next_approach
    }

    /// Advances one tick.
    pub fn next<R: Rng + ?Sized>(&mut self, rng: &mut R) -> SequenceTick {
        let nuisance = self.config.nuisance;
        self.advance_phase(rng);
        self.advance_passer(rng, &nuisance);
        self.advance_table(rng);
        self.advance_light(rng, &nuisance);

        let (watching, person, approach_in_view, near_object, wall_mm) = match &self.phase {
            Phase::Drive {
                wall_mm, object, ..
            } => (None, None, None, *object, *wall_mm),
            Phase::Watch { human, walk, .. } => {
                let person = walk.map(|w| PersonInView {
                    center_x: w.center_x,
                    depth_mm: w.depth_mm.round() as u16,
                });
                (
                    Some(*human),
                    person,
                    walk.and_then(|w| w.approach),
                    None,
                    DepthScene::EMPTY.wall_mm,
                )
            }
        };
        let invalid_blob = nuisance.draw_invalid_blob(rng);
        let depth_scene = DepthScene {
            wall_mm,
            person,
            passer_by: self.passer.map(|p| p.passer),
            near_object,
            invalid_blob,
            ..DepthScene::EMPTY
        };
        let depth = Self::delivery(rng, &nuisance, self.had_depth);
        let rgb = Self::delivery(rng, &nuisance, self.had_rgb);
        if depth != DepthDelivery::Repeated {
            self.depth_seq += u64::from(self.tick > 0);
        }
        if rgb != DepthDelivery::Repeated {
            self.rgb_seq += u64::from(self.tick > 0);
        }
        self.had_depth |= matches!(depth, DepthDelivery::Fresh | DepthDelivery::Garbage);
        self.had_rgb |= matches!(rgb, DepthDelivery::Fresh | DepthDelivery::Garbage);
        let tick = SequenceTick {
            tick: self.tick,
            timestamp_ns: self.tick * self.config.frame_period_ns,
            watching,
            depth_scene,
            depth,
            depth_seq: self.depth_seq,
            table: self.table,
            light: self.light,
            rgb,
            rgb_seq: self.rgb_seq,
            approach_in_view,
            approaches: self.approaches,
        };
        self.tick += 1;
        tick
    }

    fn delivery<R: Rng + ?Sized>(
        rng: &mut R,
        nuisance: &NuisanceConfig,
        had_frame: bool,
    ) -> DepthDelivery {
        let r: f32 = rng.random();
        if r < nuisance.garbage_probability {
            DepthDelivery::Garbage
        } else if r < nuisance.garbage_probability + nuisance.drop_probability {
            DepthDelivery::Dropped
        } else if had_frame
            && r < nuisance.garbage_probability
                + nuisance.drop_probability
                + nuisance.repeat_probability
        {
            DepthDelivery::Repeated
        } else {
            DepthDelivery::Fresh
        }
    }

    fn advance_phase<R: Rng + ?Sized>(&mut self, rng: &mut R) {
        let finished = match &mut self.phase {
            Phase::Drive { ticks_left, .. } => {
                *ticks_left = ticks_left.saturating_sub(1);
                *ticks_left == 0
            }
            Phase::Watch {
                before,
                walk,
                after,
                human,
            } => {
                if *before > 0 {
                    *before -= 1;
                    false
                } else if let Some(w) = walk {
                    let step = w.step(rng);
                    if step.came_within_reach {
                        self.approaches[*human] += 1;
                    }
                    if step.back_at_bench {
                        *walk = None;
                    }
                    false
                } else {
                    *after = after.saturating_sub(1);
                    *after == 0
                }
            }
        };
        if finished {
            self.phase = match self.phase {
                Phase::Watch { .. } => Phase::Drive {
                    ticks_left: rng.random_range(30..150),
                    wall_mm: rng.random_range(1500..4000),
                    object: rng.random_bool(0.5).then(|| NearObject {
                        rect: PixelRect {
                            x0: rng.random_range(0..60),
                            y0: rng.random_range(0..40),
                            x1: rng.random_range(100..DEPTH_WIDTH as u16),
                            y1: rng.random_range(80..DEPTH_HEIGHT as u16),
                        },
                        depth_mm: rng.random_range(400..900),
                    }),
                },
                Phase::Drive { .. } => {
                    let human = rng.random_range(0..self.config.n_humans);
                    let walk = self.new_walk(rng, human);
                    Phase::Watch {
                        human,
                        before: rng.random_range(5..40),
                        walk: Some(walk),
                        after: rng.random_range(5..30),
                    }
                }
            };
        }
    }

    fn new_walk<R: Rng + ?Sized>(&mut self, rng: &mut R, human: usize) -> Walk {
        let mut walk = Walk {
            approach: None,
            waypoints: [BENCH_MM; 4],
            holds: [0; 4],
            n_waypoints: 2,
            next: 0,
            hold_left: 0,
            depth_mm: f32::from(BENCH_MM),
            speed_mm: rng.random_range(60.0..120.0),
            center_x: rng.random_range(60.0..100.0),
            reach_mm: 0,
            reached: false,
        };
        if rng.random_bool(0.8) {
            let reach = rng.random_range(380..520);
            let leans_twice = rng.random_bool(0.3);
            walk.approach = Some(ApproachTruth {
                id: self.next_approach,
                human,
                leans_twice,
            });
            self.next_approach += 1;
            walk.reach_mm = reach;
            if leans_twice {
                walk.waypoints = [reach, rng.random_range(800..950), reach, BENCH_MM];
                walk.holds = [
                    rng.random_range(4..15),
                    rng.random_range(3..10),
                    rng.random_range(4..15),
                    0,
                ];
                walk.n_waypoints = 4;
            } else {
                walk.waypoints[0] = reach;
                walk.holds[0] = rng.random_range(8..30);
            }
        } else {
            walk.waypoints[0] = rng.random_range(820..1600);
            walk.holds[0] = rng.random_range(5..20);
        }
        walk
    }

    fn advance_passer<R: Rng + ?Sized>(&mut self, rng: &mut R, nuisance: &NuisanceConfig) {
        if let Some(p) = &mut self.passer {
            p.ticks_left -= 1;
            if p.ticks_left == 0 {
                self.passer = None;
            }
        } else if rng.random::<f32>() < nuisance.passer_by_probability {
            self.passer = Some(Passer {
                ticks_left: rng.random_range(15..40),
                passer: PasserBy {
                    edge: if rng.random_bool(0.5) {
                        Edge::Left
                    } else {
                        Edge::Right
                    },
                    visible_columns: rng.random_range(4..=PASSER_COLUMNS),
                    depth_mm: rng.random_range(500..1500),
                },
            });
        }
    }

    fn advance_table<R: Rng + ?Sized>(&mut self, rng: &mut R) {
        let n_slots = self.config.table.n_slots();
        let present = self.table.slots[..n_slots]
            .iter()
            .filter(|s| **s != SlotContent::Empty)
            .count();
        if present == 0 {
            self.empty_for += 1;
            if self.empty_for > 60 {
                self.table = self.config.table.full_table();
                self.empty_for = 0;
            }
        } else if rng.random_bool(0.01) {
            let k = rng.random_range(0..present);
            if let Some(slot) = self.table.slots[..n_slots]
                .iter_mut()
                .filter(|s| **s != SlotContent::Empty)
                .nth(k)
            {
                *slot = SlotContent::Empty;
            }
        }
    }

    fn advance_light<R: Rng + ?Sized>(&mut self, rng: &mut R, nuisance: &NuisanceConfig) {
        if rng.random::<f32>() >= nuisance.illumination_change_probability {
            return;
        }
        self.light = nuisance.draw_illumination(rng);
    }
}

/// What one tick of a walk did.
#[derive(Clone, Copy, Debug)]
struct WalkStep {
    came_within_reach: bool,
    back_at_bench: bool,
}

impl Walk {
    /// One tick of walking toward the next waypoint or holding at it.
    fn step<R: Rng + ?Sized>(&mut self, rng: &mut R) -> WalkStep {
        self.center_x = (self.center_x + rng.random_range(-1.5..1.5)).clamp(50.0, 110.0);
        let mut step = WalkStep {
            came_within_reach: false,
            back_at_bench: false,
        };
        if self.hold_left > 0 {
            self.hold_left -= 1;
            return step;
        }
        let target = f32::from(self.waypoints[self.next]);
        let delta = target - self.depth_mm;
        if delta.abs() <= self.speed_mm {
            self.depth_mm = target;
            if self.approach.is_some()
                && !self.reached
                && self.waypoints[self.next] == self.reach_mm
            {
                self.reached = true;
                step.came_within_reach = true;
            }
            self.hold_left = self.holds[self.next];
            self.next += 1;
            step.back_at_bench = self.next >= self.n_waypoints;
        } else {
            self.depth_mm += self.speed_mm * delta.signum();
        }
        step
    }
}
