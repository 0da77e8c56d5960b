//! Why an actor stops: one typed error for every adapter, each variant with its source.
//!
//! It names only errors of modules below the adapters (the transport, the stores, the cores,
//! the simulated cameras, the belief arena), so no adapter module is imported back.

use std::path::PathBuf;

use robrl_actors::camera::table::LayoutError;
use robrl_actors::controller::StepKey;
use robrl_actors::episode::BookError;

use super::belief_arena::BeliefArenaError;
use super::sim_camera::SimCameraError;
use crate::config::fingerprint::FingerprintError;
use crate::results::ResultsError;
use crate::store::{JournalError, StateFileError, WriteError};
use crate::transport::TransportError;

/// A failure that ends an actor.
#[derive(Debug, thiserror::Error)]
pub enum ActorError {
    /// The transport failed.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The actor's state file could not be read or written.
    #[error(transparent)]
    State(#[from] StateFileError),
    /// A results file could not be replaced.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// The learner's journal could not be opened or appended to.
    #[error(transparent)]
    Journal(#[from] JournalError),
    /// The journal holds a step other than the one the learner is at.
    #[error(
        "journal record for episode {found_episode} step {found_step} where episode {episode} step {step} was expected"
    )]
    JournalOrder {
        /// The record's episode.
        found_episode: u32,
        /// The record's step.
        found_step: u32,
        /// The episode expected.
        episode: u64,
        /// The step expected.
        step: u64,
    },
    /// A step came after the run's last episode.
    #[error(transparent)]
    Book(#[from] BookError),
    /// The journal's fingerprint needs the config's belief keys, which could not be had.
    #[error("the journal fingerprint")]
    Fingerprint(#[from] FingerprintError),
    /// The results could not be built or written.
    #[error(transparent)]
    Results(#[from] ResultsError),
    /// The step timings could not be encoded.
    #[error("encoding the step timings")]
    Timings(#[source] serde_json::Error),
    /// A directory or file of the run could not be made or written.
    #[error("{}", path.display())]
    Io {
        /// The directory or file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The belief cannot be laid out as an arena.
    #[error(transparent)]
    BeliefArena(#[from] BeliefArenaError),
    /// The world's simulated cameras cannot be set up.
    #[error(transparent)]
    Cameras(#[from] SimCameraError),
    /// The workspace's table cannot be laid out for the table detector.
    #[error("perception")]
    TableLayout(#[from] LayoutError),
    /// A perception setting is out of range.
    #[error(transparent)]
    PerceptionConfig(#[from] robrl_actors::perception::ConfigError),
    /// The world refused a command of the controller (the controller and the world disagree).
    #[error("the world refused command {seq} of step {key:?}: {why}")]
    WorldRefused {
        /// The command's sequence number.
        seq: u32,
        /// Its step.
        key: StepKey,
        /// The world's reason.
        why: String,
    },
    /// A world reply names a spot that does not exist.
    #[error("world reply with spot {0}")]
    NoSuchSpot(u16),
}
