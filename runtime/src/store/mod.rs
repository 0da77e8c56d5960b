//! Everything robrl keeps on disk between processes and runs, one submodule per kind of file,
//! each with its format, its guarantees and its own typed error:
//!
//! | Module | What | Written | Survives |
//! |---|---|---|---|
//! | [`atomic`] | [`write_atomic`]: replace a file whole (results, timings, plots, configs, priors) | temp file, rename, directory fsync | a kill at any point |
//! | [`journal`] | the learner's step journal, replayed into the belief on restart | appended, fsynced per record | a kill or a power loss (a torn tail is cut off) |
//! | [`state_file`] | an actor's small working state (world, controller, perception) | temp file, rename, no fsync | a kill (a power loss falls back on the journal) |
//! | [`prior`] | trained prior ensembles, cached by the checksum of their header | [`write_atomic`] with fsync | anything: checked against the wanted header on read |
//!
//! Nothing here knows about actors, transports or the supervisor: the store sits below them.

pub mod atomic;
pub mod journal;
pub mod prior;
pub mod state_file;

pub use atomic::{WriteError, write_atomic};
pub use journal::{Journal, JournalError, StepRecord};
pub use prior::{PriorStoreError, Provenance};
pub use state_file::{StateFile, StateFileError};
