//! The serde layer of the config: the TOML document as written, before any checking.
//!
//! Every table denies unknown keys and every key has a default, so an empty document is the
//! default config. The defaults live here and only here; `deploy/robrl.toml` restates them and a
//! test keeps the two equal.

use std::path::PathBuf;

use robrl_actors::learner::prior::PriorTraining;
use serde::{Deserialize, Serialize};

/// The whole document.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default, expecting = "a robrl config table")]
pub(crate) struct RawConfig {
    pub run: RawRun,
    pub planner: RawPlanner,
    pub learner: RawLearner,
    pub world: RawWorld,
    pub supervisor: RawSupervisor,
    pub perception: RawPerception,
    pub actors: RawActors,
    pub record: RawRecord,
}

/// `[record]`: both keys unset by default (no recording, no live view).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default, expecting = "a [record] table")]
pub(crate) struct RawRecord {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub file: Option<PathBuf>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub live: Option<String>,
}

/// `[perception]`: the cores' own settings tables (validated by them, see
/// [`robrl_actors::perception::config`]).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default, expecting = "a [perception] table")]
pub(crate) struct RawPerception {
    pub depth: robrl_actors::perception::StepCounterConfig,
    pub table: robrl_actors::perception::TableDetectorConfig,
}

/// `[run]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default, expecting = "a [run] table")]
pub(crate) struct RawRun {
    pub domain: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub truth: Option<Vec<u32>>,
    /// Otd only; unset: the truth's length, which must then be 3.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tools: Option<u64>,
    pub episodes: crate::params::Episodes,
    pub seed: u64,
    pub out: PathBuf,
    pub human_clocks: bool,
}

impl Default for RawRun {
    fn default() -> Self {
        Self {
            domain: "otd".into(),
            truth: None,
            tools: None,
            episodes: crate::params::Episodes::Count(5),
            seed: 0,
            out: "out/run".into(),
            human_clocks: false,
        }
    }
}

/// `[planner]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default, expecting = "a [planner] table")]
pub(crate) struct RawPlanner {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sims: Option<u64>,
    pub deadline_ms: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub exploration: Option<f64>,
    /// Unset and written only when not 1, so one tree resolves to the config (and the journal
    /// fingerprint) it had before the key existed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trees: Option<u64>,
    /// Unset and written only when not `paper`, so a config without it resolves to the
    /// config (and the journal fingerprint) it had before the key existed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kind: Option<robrl_actors::planner::PlannerKind>,
}

impl Default for RawPlanner {
    fn default() -> Self {
        Self {
            sims: None,
            deadline_ms: 2500,
            exploration: None,
            trees: None,
            kind: None,
        }
    }
}

/// `[learner]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default, expecting = "a [learner] table")]
pub(crate) struct RawLearner {
    pub particles: u64,
    pub attempts: u64,
    /// Unset and written only when not the paper's 1 (as `online_lr` when not 0.001), so the
    /// paper's learning resolves to the config (and the journal fingerprint) it had before the
    /// keys existed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub online_steps: Option<u64>,
    /// Unset and written only when not 1 (the paper's draws), for the same reason.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub update_chunks: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub online_lr: Option<f32>,
    pub prior_cache: PathBuf,
    pub snapshot_every: u64,
    pub prior: RawPrior,
}

impl Default for RawLearner {
    fn default() -> Self {
        Self {
            particles: 1024,
            attempts: 32,
            online_steps: None,
            update_chunks: None,
            online_lr: None,
            prior_cache: "out/priors".into(),
            snapshot_every: 50,
            prior: RawPrior::default(),
        }
    }
}

/// `[learner.prior]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default, expecting = "a [learner.prior] table")]
pub(crate) struct RawPrior {
    pub epochs: u64,
    /// Unset: the domain's default (3000 for otd, 10000 for std).
    pub samples: Option<u64>,
    pub lr: f32,
    pub hidden: u64,
    pub dropout: f32,
    pub seed: u64,
}

impl Default for RawPrior {
    /// The learner's own defaults, so the two cannot drift apart; the data size depends on
    /// the domain and is left unset.
    fn default() -> Self {
        Self {
            samples: None,
            ..Self::from(&PriorTraining::default())
        }
    }
}

impl From<&PriorTraining> for RawPrior {
    fn from(t: &PriorTraining) -> Self {
        Self {
            epochs: t.epochs as u64,
            samples: Some(t.samples as u64),
            lr: t.learning_rate,
            hidden: t.hidden as u64,
            dropout: t.dropout,
            seed: t.seed,
        }
    }
}

/// `[world]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default, expecting = "a [world] table")]
pub(crate) struct RawWorld {
    pub mode: String,
    pub time_scale: f64,
    pub observations: String,
    pub cameras: String,
    pub camera_fps: u32,
}

impl Default for RawWorld {
    fn default() -> Self {
        Self {
            mode: "lockstep".into(),
            time_scale: 1.0,
            observations: "perception".into(),
            cameras: "clean".into(),
            camera_fps: 30,
        }
    }
}

/// `[supervisor]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default, expecting = "a [supervisor] table")]
pub(crate) struct RawSupervisor {
    pub max_restarts: u64,
    pub window_s: u64,
    pub backoff_initial_ms: u64,
    pub backoff_max_ms: u64,
    pub stable_s: u64,
    pub heartbeat_timeout_ms: u64,
    pub progress_timeout_s: u64,
    pub grace_ms: u64,
}

impl Default for RawSupervisor {
    fn default() -> Self {
        Self {
            max_restarts: 5,
            window_s: 60,
            backoff_initial_ms: 100,
            backoff_max_ms: 5000,
            stable_s: 30,
            heartbeat_timeout_ms: 5000,
            progress_timeout_s: 60,
            grace_ms: 3000,
        }
    }
}

/// `[actors]`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default, expecting = "an [actors] table")]
pub(crate) struct RawActors {
    /// Unset: [`crate::config::ActorSettings::default_start`] of the observation source.
    pub start: Option<Vec<String>>,
}
