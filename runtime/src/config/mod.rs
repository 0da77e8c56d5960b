//! The `robrl up` config: a TOML document parsed once into a checked [`Config`], then trusted.
//!
//! Guarantees:
//! - every table denies unknown keys; every key has a default, so an empty file (or no file:
//!   [`DEFAULT_TOML`], the embedded `deploy/robrl.toml`) is a complete config;
//! - a [`Config`] only exists with every value in the ranges below;
//! - a bad config is one [`ConfigError`] whose one-line message names the origin (file, embedded
//!   default or command line), the line when known, and the key path, e.g.
//!   `robrl.toml:7: planner.deadline_ms: must be >= 1` or
//!   `robrl.toml:3: unknown key 'plannr' in [actors] (expected start)`;
//! - command-line [`Overrides`] go through the same checks as the file;
//! - the ranges the config shares with `robrl experiment` (`run.*`, `planner.*`, `learner.*`)
//!   are the parameter sets' of [`crate::params`], written once; the run's true world is built
//!   once, when `[run]` is checked, and read with [`RunSettings::world`].
//!
//! | Name | Default | Meaning | Range |
//! |---|---|---|---|
//! | `run.domain` | `otd` | the problem | `otd`, `std` |
//! | `run.truth` | `[0, 1, 2]` (otd), `[10, 20]` (std) | hidden truth: tool order (otd), two speeds (std) | a permutation of `0..n`, n in 1..=8 / two speeds of {10, 20, 30} (equal ones are held-out truths) |
//! | `run.tools` | `3` (otd) | number of tools (otd only); `run.truth` must have as many, so a truth of another length needs this key too | 1..=8 |
//! | `run.episodes` | `5` | episodes of the run; `"unbounded"`: a lifelong service | 1..=10000 or `"unbounded"` |
//! | `run.seed` | `0` | run seed (every random draw derives from it) | any u64 |
//! | `run.out` | `out/run` | directory of journals, snapshots and results | non-empty path |
//! | `run.human_clocks` | `false` | experimental (not docs/spec.md sections 2 and 3): the state carries each human's clock, steps since its stage began, which the networks read (README, "STD with the humans' clocks" and "Learning beyond the prior") | `true` |
//! | `planner.sims` | unset | POMCP simulations per step; unset: until the deadline | >= 1 |
//! | `planner.deadline_ms` | `2500` | planning deadline per step | 1..=600000 |
//! | `planner.exploration` | `300` (otd), `500` (std) | UCB1 exploration constant | > 0, finite |
//! | `planner.kind` | `paper` | `paper`: uniform rollouts (the paper's planner); `guided`: the domain's rollout policy (docs/planning.md; the planner actor plans every step from a new tree, so it does not keep subtrees); written to the resolved config only when not `paper` | `paper`, `guided` |
//! | `planner.trees` | `1` | root-parallel search trees, each with its share of `planner.sims`, on up to as many threads as cores; merged in a fixed order, so the action does not depend on the threads (1: the one-tree search; written to the resolved config only when not 1, so older journals keep their fingerprint) | 1..=64 |
//! | `learner.particles` | `1024` | belief particles | >= 1 |
//! | `learner.attempts` | `32` | belief-update attempt cap, per particle | >= 1 |
//! | `learner.online_steps` | `1` | SGD steps per accepted particle and real step (1: docs/spec.md section 4; more: README, "Learning beyond the prior"; written to the resolved config only when not 1) | 1..=64 |
//! | `learner.update_chunks` | `1` | chunks the belief update is split into, each with its own random stream, run on the cores at once (1: the paper's draws; written to the resolved config only when not 1) | 1..=256 |
//! | `learner.online_lr` | `0.001` | online SGD learning rate (written only when not 0.001) | >= 0, finite |
//! | `learner.prior_cache` | `out/priors` | directory of cached prior ensembles | non-empty path |
//! | `learner.snapshot_every` | `50` | journal steps between two belief snapshots (also one at every episode end); bounds a restarted learner's replay; `0`: no snapshots (every restart replays the whole journal) | any u64 |
//! | `learner.prior.epochs` | `2000` | full-batch epochs per prior member | >= 1 |
//! | `learner.prior.samples` | `3000` (otd), `10000` (std) | random-policy transitions per prior member | >= 1 |
//! | `learner.prior.lr` | `0.1` | prior training learning rate | > 0, finite |
//! | `learner.prior.hidden` | `128` | hidden width of the networks | 1..=4096 |
//! | `learner.prior.dropout` | `0.1` | dropout rate | [0, 1) |
//! | `learner.prior.seed` | `0` | seed of the prior ensemble | any u64 |
//! | `world.mode` | `lockstep` | `lockstep`: time advances only on commands; `realtime`: with the wall clock | `lockstep`, `realtime` |
//! | `world.time_scale` | `1.0` | simulated seconds per wall second (realtime) | (0, 1000] |
//! | `world.observations` | `perception` | `perception`: the world renders camera frames and the perception actor assembles each step's observation from them; `ground-truth` (a test path): the world publishes the observation read off its own state, no cameras, no perception actor | `perception`, `ground-truth` |
//! | `world.camera_fps` | `30` | frame rate of the simulated cameras (a step is filmed as a burst of 4 depth and 3 RGB frames at this rate) | 21..=240, and 5 frame periods < `perception.depth.stream.max_blind_ns` |
//! | `supervisor.max_restarts` | `5` | restarts of one actor allowed within `window_s`; one more escalates | 0..=100 |
//! | `supervisor.window_s` | `60` | restart-intensity window | 1..=86400 |
//! | `supervisor.backoff_initial_ms` | `100` | delay before the first restart; doubles per quick crash | 1..=60000 |
//! | `supervisor.backoff_max_ms` | `5000` | cap of the restart delay | `backoff_initial_ms`..=600000 |
//! | `supervisor.stable_s` | `30` | a process that crashes after its first heartbeat (and not as hung), or after running this long, resets its backoff to `backoff_initial` | 1..=86400 |
//! | `supervisor.heartbeat_timeout_ms` | `5000` | silence after which an actor counts as hung and is killed | > `planner.deadline_ms`, <= 600000 |
//! | `supervisor.progress_timeout_s` | `60` | the learner requesting no new step for this long, while every heartbeat is fine, is a stall: the learner is restarted (a crash for the restart-intensity rule) | 1..=86400, > `heartbeat_timeout_ms` |
//! | `supervisor.grace_ms` | `3000` | SIGTERM-to-SIGKILL delay per actor at stop | 1..=5000 (the unit's `TimeoutStopSec=30` covers 5 actors) |
//! | `world.cameras` | `clean` | what the simulated cameras suffer: `clean` (the sensors' noise floor) or `noisy` (strong depth and RGB noise, invalid and flying pixels, invalid regions, a new random table lighting every step, passers-by at the image edge) | `clean`, `noisy` |
//! | `perception.depth.width` | `160` | depth image width (pixels) | > 0 |
//! | `perception.depth.height` | `120` | depth image height (pixels) | > 0 |
//! | `perception.depth.enter_mm` | `700` | a human is near when `min_near_pixels` valid pixels are nearer (mm) | > 0 |
//! | `perception.depth.exit_mm` | `1000` | a near human is gone when fewer are nearer (hysteresis, mm) | > `enter_mm` |
//! | `perception.depth.min_near_pixels` | `60` | pixels making a near frame (a robust minimum depth) | 1..=counting region |
//! | `perception.depth.edge_margin_px` | `20` | columns ignored at each edge (passers-by) | leaves >= 2 columns |
//! | `perception.depth.max_range_mm` | `8000` | farther non-zero pixels are out of range | > `exit_mm` |
//! | `perception.depth.max_invalid_fraction` | `0.5` | more invalid (0) pixels: a garbage frame | [0, 1] |
//! | `perception.depth.max_out_of_range_fraction` | `0.05` | more out-of-range pixels: a garbage frame | [0, 1] |
//! | `perception.depth.max_mean_roughness_mm` | `400` | larger mean neighbour step: a garbage frame | > 0 |
//! | `perception.depth.stream.max_blind_ns` | `250000000` | longest span without a trusted depth frame that cannot hide an approach | > 0 |
//! | `perception.depth.stream.frozen_after_frames` | `5` | identical frames after which the depth camera is reported frozen | >= 1 |
//! | `perception.table.empty_reflectance` | calibrated | mean reflectance (per channel) of an empty slot | finite |
//! | `perception.table.tool_reflectance` | calibrated, 5 tools | mean reflectance of a slot holding tool `i` | one per tool of the domain, at least |
//! | `perception.table.max_distance` | `0.07` | farthest a slot may be from its nearest reference | > 0 |
//! | `perception.table.min_margin` | `0.02` | lead of the nearest reference over the next | >= 0 |
//! | `perception.table.min_card_contrast` | `40` | white minus black level of the calibration card, per channel | > 0 |
//! | `perception.table.max_patch_sd` | `15` | level deviation allowed inside a card patch | > 0 |
//! | `perception.table.max_white_level` | `250` | above it the card's white patch saturates | [0, 255] |
//! | `perception.table.confirm_frames` | `3` | agreeing frames before the stable table reading changes | >= 1 |
//! | `perception.table.stream.max_blind_ns` | `250000000` | longest span without a trusted table frame | > 0 |
//! | `perception.table.stream.frozen_after_frames` | `5` | identical frames after which the table camera is reported frozen | >= 1 |
//! | `actors.start` | `["world", "perception", "controller", "planner", "learner"]` (without `perception` when `world.observations = "ground-truth"`) | actors to run, in start order (stopped in reverse) | non-empty, distinct, of `world`, `controller`, `learner`, `planner`, `perception`; `perception` exactly when `world.observations = "perception"` |
//! | `record.file` | unset | record every wire stream into this MCAP file, as `robrl up --record` (the flag overrides it); a file already there is kept aside as `NAME.earlier-...`, never truncated | non-empty path |
//! | `record.live` | unset | serve the recording's channels live (Foxglove WebSocket) at this address, as `robrl up --live` | `IP:PORT` |

mod error;
pub mod fingerprint;
mod raw;
mod validate;

#[cfg(test)]
mod tests;

use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::time::Duration;

use robrl_actors::learner::BeliefSettings;
use robrl_actors::learner::prior::PriorTraining;

use crate::domain::{DomainKind, World};
use crate::names::{UnknownName, parse_name};
use crate::wire::Actor;

pub use error::{ConfigError, Location, Origin};

use raw::RawConfig;

/// `deploy/robrl.toml`, the default config, as compiled into the binary.
pub const DEFAULT_TOML: &str = include_str!("../../../deploy/robrl.toml");

/// How the simulated world advances time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WorldMode {
    /// Only on controller commands: deterministic.
    Lockstep,
    /// With the wall clock, scaled by `time_scale`.
    Realtime,
}

impl WorldMode {
    /// Every mode.
    pub const ALL: [WorldMode; 2] = [WorldMode::Lockstep, WorldMode::Realtime];

    /// The name used in the config.
    pub fn name(self) -> &'static str {
        match self {
            WorldMode::Lockstep => "lockstep",
            WorldMode::Realtime => "realtime",
        }
    }
}

/// Who assembles each step's observation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ObservationMode {
    /// The perception actor, from the camera frames the world renders (the default).
    Perception,
    /// Test path: the simulated world reads it off its own state, bypassing cameras and
    /// perception (marked [`crate::wire::ObservationSource::WorldStandIn`] on the wire).
    GroundTruth,
}

impl ObservationMode {
    /// Every source.
    pub const ALL: [ObservationMode; 2] =
        [ObservationMode::Perception, ObservationMode::GroundTruth];

    /// The name used in the config.
    pub fn name(self) -> &'static str {
        match self {
            ObservationMode::Perception => "perception",
            ObservationMode::GroundTruth => "ground-truth",
        }
    }
}

/// What the world's simulated cameras suffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CameraConditions {
    /// The sensors' noise floor only.
    Clean,
    /// Strong depth noise, invalid pixels and flying pixels, invalid regions, strong RGB
    /// noise, a new random lighting of the table every step, passers-by at the image edge.
    Noisy,
}

impl CameraConditions {
    /// Every condition.
    pub const ALL: [CameraConditions; 2] = [CameraConditions::Clean, CameraConditions::Noisy];

    /// The name used in the config.
    pub fn name(self) -> &'static str {
        match self {
            CameraConditions::Clean => "clean",
            CameraConditions::Noisy => "noisy",
        }
    }
}

impl FromStr for WorldMode {
    type Err = UnknownName;

    fn from_str(text: &str) -> Result<Self, UnknownName> {
        parse_name("mode", &Self::ALL, Self::name, text)
    }
}

impl FromStr for ObservationMode {
    type Err = UnknownName;

    fn from_str(text: &str) -> Result<Self, UnknownName> {
        parse_name("source", &Self::ALL, Self::name, text)
    }
}

impl FromStr for CameraConditions {
    type Err = UnknownName;

    fn from_str(text: &str) -> Result<Self, UnknownName> {
        parse_name("conditions", &Self::ALL, Self::name, text)
    }
}

/// `[run]`, checked.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSettings {
    /// The problem.
    pub domain: DomainKind,
    /// The hidden truth, valid for `domain`.
    pub truth: Vec<u32>,
    /// Episodes of the run: a count, or unbounded (a lifelong service).
    pub episodes: crate::params::Episodes,
    /// Run seed.
    pub seed: u64,
    /// Output directory.
    pub out: PathBuf,
    /// Whether the STD state carries the humans' clocks (experimental, not docs/spec.md section 3).
    pub human_clocks: bool,
    /// The true world of `domain`, `truth` and `human_clocks`, built once when they were checked.
    world: World,
}

impl RunSettings {
    /// The true world of the run (built when the config was checked).
    pub fn world(&self) -> &World {
        &self.world
    }
}

/// `[planner]`, checked (through [`crate::params::PlannerParams`]; the robot always has a
/// deadline).
#[derive(Clone, Debug, PartialEq)]
pub struct PlannerSettings {
    /// Simulations per step; `None`: until the deadline.
    pub sims: Option<u64>,
    /// Planning deadline per step.
    pub deadline: Duration,
    /// UCB1 exploration constant.
    pub exploration: f64,
    /// Root-parallel search trees.
    pub trees: usize,
    /// The planner (`planner.kind`).
    pub kind: robrl_actors::planner::PlannerKind,
}

/// `[learner]`, checked (through [`crate::params::BeliefParams`] and
/// [`crate::params::PriorParams`]).
#[derive(Clone, Debug, PartialEq)]
pub struct LearnerSettings {
    /// Belief particles.
    pub particles: usize,
    /// Belief-update attempt cap per particle.
    pub attempts_per_particle: u64,
    /// Online SGD learning rate.
    pub online_lr: f32,
    /// SGD steps per accepted particle and real step.
    pub sgd_steps: u32,
    /// Chunks of the belief update, run on the cores at once (1: the paper's draws).
    pub update_chunks: u32,
    /// Directory of cached priors.
    pub prior_cache: PathBuf,
    /// Steps between two belief snapshots (one is also taken at every episode end); 0: none.
    pub snapshot_every: u64,
    /// Prior ensemble training.
    pub prior: PriorTraining,
}

impl LearnerSettings {
    /// The belief update these settings describe: the one place the learner actor and
    /// `robrl replay` take it from, so a replay updates as the recorded run did.
    pub fn belief_settings(&self) -> BeliefSettings {
        BeliefSettings {
            particles: self.particles,
            attempts_per_particle: self.attempts_per_particle,
            learning_rate: self.online_lr,
            sgd_steps: self.sgd_steps,
            update_chunks: self.update_chunks,
            ..BeliefSettings::default()
        }
    }
}

/// `[world]`, checked.
#[derive(Clone, Debug, PartialEq)]
pub struct WorldSettings {
    /// How time advances.
    pub mode: WorldMode,
    /// Simulated seconds per wall second (realtime).
    pub time_scale: f64,
    /// Who assembles the observations.
    pub observations: ObservationMode,
    /// What the simulated cameras suffer.
    pub cameras: CameraConditions,
    /// Frames per second of the simulated cameras.
    pub camera_fps: u32,
}

/// `[supervisor]`, checked.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SupervisorSettings {
    /// Restarts of one actor allowed within `window`.
    pub max_restarts: u32,
    /// Restart-intensity window.
    pub window: Duration,
    /// Delay before the first restart of a crash streak.
    pub backoff_initial: Duration,
    /// Cap of the restart delay (>= `backoff_initial`).
    pub backoff_max: Duration,
    /// Uptime after which an actor's backoff resets.
    pub stable: Duration,
    /// Heartbeat silence after which an actor counts as hung.
    pub heartbeat_timeout: Duration,
    /// Time without a new step of the learner after which the run counts as stalled.
    pub progress_timeout: Duration,
    /// SIGTERM-to-SIGKILL delay per actor.
    pub grace: Duration,
}

/// `[actors]`, checked.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ActorSettings {
    /// Actors to run, in start order; non-empty and distinct.
    pub start: Vec<Actor>,
}

impl ActorSettings {
    /// The actors a run of `observations` needs, in start order (perception right after the
    /// world, whose frames it reads).
    pub fn default_start(observations: ObservationMode) -> Vec<Actor> {
        let perception = match observations {
            ObservationMode::Perception => Some(Actor::Perception),
            ObservationMode::GroundTruth => None,
        };
        std::iter::once(Actor::World)
            .chain(perception)
            .chain([Actor::Controller, Actor::Planner, Actor::Learner])
            .collect()
    }
}

/// A checked config.
#[derive(Clone, Debug, PartialEq)]
pub struct Config {
    /// `[run]`.
    pub run: RunSettings,
    /// `[planner]`.
    pub planner: PlannerSettings,
    /// `[learner]`.
    pub learner: LearnerSettings,
    /// `[world]`.
    pub world: WorldSettings,
    /// `[supervisor]`.
    pub supervisor: SupervisorSettings,
    /// `[perception]`.
    pub perception: PerceptionSettings,
    /// `[actors]`.
    pub actors: ActorSettings,
    /// `[record]`.
    pub record: RecordSettings,
}

/// `[record]`: what `robrl up` records and serves live without `--record` and `--live` (the
/// flags override the keys). Neither decides the belief (not in the journal's fingerprint).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RecordSettings {
    /// `record.file`: record every wire stream into this MCAP file (an earlier file there is
    /// kept aside, never truncated). Unset: no recording.
    pub file: Option<PathBuf>,
    /// `record.live`: serve the recording's channels live at this address (Foxglove WebSocket).
    /// Unset: no live view.
    pub live: Option<std::net::SocketAddr>,
}

/// `[perception]`, checked by the cores' own validation.
#[derive(Clone, Debug, PartialEq)]
pub struct PerceptionSettings {
    /// `[perception.depth]`: the step counter.
    pub depth: robrl_actors::perception::StepCounterConfig,
    /// `[perception.table]`: the table detector.
    pub table: robrl_actors::perception::TableDetectorConfig,
}

impl Default for Config {
    fn default() -> Self {
        validate::check(&RawConfig::default()).expect("the built-in defaults are valid")
    }
}

/// Values given on the command line, applied on top of the file and checked with it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overrides {
    /// `run.domain`.
    pub domain: Option<String>,
    /// `run.truth`.
    pub truth: Option<Vec<u32>>,
    /// `run.tools`.
    pub tools: Option<u64>,
    /// `run.episodes`.
    pub episodes: Option<crate::params::Episodes>,
    /// `run.seed`.
    pub seed: Option<u64>,
    /// `run.out`.
    pub out: Option<PathBuf>,
    /// `run.human_clocks`.
    pub human_clocks: Option<bool>,
    /// `planner.sims`.
    pub sims: Option<u64>,
    /// `planner.deadline_ms`.
    pub deadline_ms: Option<u64>,
    /// `planner.exploration`.
    pub exploration: Option<f64>,
    /// `planner.trees`.
    pub trees: Option<u64>,
    /// `planner.kind`.
    pub kind: Option<robrl_actors::planner::PlannerKind>,
    /// `learner.particles`.
    pub particles: Option<u64>,
    /// `learner.prior_cache`.
    pub prior_cache: Option<PathBuf>,
    /// `world.mode`.
    pub mode: Option<String>,
    /// `world.time_scale`.
    pub time_scale: Option<f64>,
    /// `world.observations`.
    pub observations: Option<String>,
    /// `actors.start`.
    pub actors: Option<Vec<String>>,
}

impl Config {
    /// Reads `path` (or the embedded default when `None`), applies `overrides`, checks everything.
    pub fn load(path: Option<&Path>, overrides: &Overrides) -> Result<Config, ConfigError> {
        match path {
            Some(path) => {
                let text =
                    std::fs::read_to_string(path).map_err(|error| ConfigError::Unreadable {
                        path: path.to_owned(),
                        error,
                    })?;
                Config::parse(&text, &Origin::File(path.to_owned()), overrides)
            }
            None => Config::parse(DEFAULT_TOML, &Origin::Embedded, overrides),
        }
    }

    /// Parses a TOML text from `origin`, applies `overrides`, checks everything.
    pub fn parse(
        text: &str,
        origin: &Origin,
        overrides: &Overrides,
    ) -> Result<Config, ConfigError> {
        let mut raw: RawConfig =
            toml::from_str(text).map_err(|e| error::from_toml(text, origin, &e))?;
        let overridden = validate::apply(overrides, &mut raw);
        validate::check(&raw).map_err(|bad| {
            let key = bad.field.name();
            let (origin, line) = if overridden.contains(&key) {
                (Origin::CommandLine, None)
            } else {
                (origin.clone(), error::line_of_key(text, key))
            };
            ConfigError::Invalid {
                at: Location { origin, line },
                key: key.to_owned(),
                field: bad.field,
                reason: Box::new(bad.problem),
            }
        })
    }

    /// The config as TOML (every value explicit); parsing it gives back an equal config. This is
    /// what the supervisor hands its actors with `--config`, so overrides reach them too.
    pub fn to_toml(&self) -> Result<String, ConfigError> {
        toml::to_string_pretty(&validate::unchecked(self)).map_err(ConfigError::Serialize)
    }
}
