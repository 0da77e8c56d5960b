//! The parameters by name: each [`Field`] knows its config key and its command-line flag.

use std::fmt;

/// A parameter of a run, an experiment or the robot config.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Field {
    /// `run.domain`, `--domain`.
    Domain,
    /// `run.truth`, `--truth`.
    Truth,
    /// `run.tools`, `--tools` (otd only).
    Tools,
    /// `run.human_clocks`, `--human-clocks`.
    HumanClocks,
    /// `--p-correct`.
    PCorrect,
    /// `--stage-duration` (otd only: the world's human stage duration).
    StageDuration,
    /// `--prior-p-correct`.
    PriorPCorrect,
    /// `run.episodes`, `--episodes`.
    Episodes,
    /// `run.out`, `--out`.
    Out,
    /// `planner.sims`, `--sims`.
    Sims,
    /// `planner.deadline_ms`, `--deadline-ms`.
    DeadlineMs,
    /// `planner.exploration`, `--exploration`.
    Exploration,
    /// `planner.trees`, `--trees`.
    Trees,
    /// `learner.particles`, `--particles`.
    Particles,
    /// `learner.attempts`, `--attempts`.
    Attempts,
    /// `learner.online_lr`, `--online-lr`.
    OnlineLr,
    /// `learner.online_steps`, `--online-steps`.
    OnlineSteps,
    /// `learner.update_chunks`, `--update-chunks`.
    UpdateChunks,
    /// `learner.prior_cache`, `--prior-cache`.
    PriorCache,
    /// `learner.snapshot_every`.
    SnapshotEvery,
    /// `learner.prior.epochs`, `--prior-epochs`.
    PriorEpochs,
    /// `learner.prior.samples`, `--prior-samples`.
    PriorSamples,
    /// `learner.prior.lr`, `--prior-lr`.
    PriorLr,
    /// `learner.prior.hidden`, `--prior-hidden`.
    PriorHidden,
    /// `learner.prior.dropout`.
    PriorDropout,
    /// `world.mode`.
    WorldMode,
    /// `world.time_scale`.
    TimeScale,
    /// `world.observations`.
    Observations,
    /// `world.cameras`.
    Cameras,
    /// `world.camera_fps`.
    CameraFps,
    /// `supervisor.max_restarts`.
    MaxRestarts,
    /// `supervisor.window_s`.
    WindowS,
    /// `supervisor.backoff_initial_ms`.
    BackoffInitialMs,
    /// `supervisor.backoff_max_ms`.
    BackoffMaxMs,
    /// `supervisor.stable_s`.
    StableS,
    /// `supervisor.heartbeat_timeout_ms`.
    HeartbeatTimeoutMs,
    /// `supervisor.progress_timeout_s`.
    ProgressTimeoutS,
    /// `supervisor.grace_ms`.
    GraceMs,
    /// `perception.depth`.
    Depth,
    /// `perception.table`.
    Table,
    /// `actors.start`.
    ActorsStart,
    /// `record.file`, `robrl up --record`.
    RecordFile,
    /// `record.live`, `robrl up --live`.
    RecordLive,
}

impl Field {
    /// The key path in the robot config, if the config has the parameter.
    pub fn key(self) -> Option<&'static str> {
        Some(match self {
            Field::Domain => "run.domain",
            Field::Truth => "run.truth",
            Field::Tools => "run.tools",
            Field::HumanClocks => "run.human_clocks",
            Field::PCorrect | Field::PriorPCorrect | Field::StageDuration => return None,
            Field::OnlineLr => "learner.online_lr",
            Field::OnlineSteps => "learner.online_steps",
            Field::UpdateChunks => "learner.update_chunks",
            Field::Episodes => "run.episodes",
            Field::Out => "run.out",
            Field::Sims => "planner.sims",
            Field::DeadlineMs => "planner.deadline_ms",
            Field::Exploration => "planner.exploration",
            Field::Trees => "planner.trees",
            Field::Particles => "learner.particles",
            Field::Attempts => "learner.attempts",
            Field::PriorCache => "learner.prior_cache",
            Field::SnapshotEvery => "learner.snapshot_every",
            Field::PriorEpochs => "learner.prior.epochs",
            Field::PriorSamples => "learner.prior.samples",
            Field::PriorLr => "learner.prior.lr",
            Field::PriorHidden => "learner.prior.hidden",
            Field::PriorDropout => "learner.prior.dropout",
            Field::WorldMode => "world.mode",
            Field::TimeScale => "world.time_scale",
            Field::Observations => "world.observations",
            Field::Cameras => "world.cameras",
            Field::CameraFps => "world.camera_fps",
            Field::MaxRestarts => "supervisor.max_restarts",
            Field::WindowS => "supervisor.window_s",
            Field::BackoffInitialMs => "supervisor.backoff_initial_ms",
            Field::BackoffMaxMs => "supervisor.backoff_max_ms",
            Field::StableS => "supervisor.stable_s",
            Field::HeartbeatTimeoutMs => "supervisor.heartbeat_timeout_ms",
            Field::ProgressTimeoutS => "supervisor.progress_timeout_s",
            Field::GraceMs => "supervisor.grace_ms",
            Field::Depth => "perception.depth",
            Field::Table => "perception.table",
            Field::ActorsStart => "actors.start",
            Field::RecordFile => "record.file",
            Field::RecordLive => "record.live",
        })
    }

    /// The command-line flag without its dashes, if a command has the parameter.
    pub fn flag(self) -> Option<&'static str> {
        Some(match self {
            Field::Domain => "domain",
            Field::Truth => "truth",
            Field::Tools => "tools",
            Field::HumanClocks => "human-clocks",
            Field::PCorrect => "p-correct",
            Field::StageDuration => "stage-duration",
            Field::PriorPCorrect => "prior-p-correct",
            Field::Episodes => "episodes",
            Field::Out => "out",
            Field::Sims => "sims",
            Field::DeadlineMs => "deadline-ms",
            Field::Exploration => "exploration",
            Field::Trees => "trees",
            Field::Particles => "particles",
            Field::Attempts => "attempts",
            Field::OnlineLr => "online-lr",
            Field::OnlineSteps => "online-steps",
            Field::UpdateChunks => "update-chunks",
            Field::PriorCache => "prior-cache",
            Field::PriorEpochs => "prior-epochs",
            Field::PriorSamples => "prior-samples",
            Field::PriorLr => "prior-lr",
            Field::PriorHidden => "prior-hidden",
            Field::WorldMode => "mode",
            Field::Observations => "observations",
            _ => return None,
        })
    }

    /// The config key, else the flag: every field has one or the other.
    pub fn name(self) -> &'static str {
        self.key().or(self.flag()).unwrap_or("?")
    }
}

impl fmt::Display for Field {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}
