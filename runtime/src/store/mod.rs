//! Everything robrl keeps on disk between processes and runs, one submodule per kind of file,
//! each with its format, its guarantees and its own typed error:
//!
//! | Module | What | Written | Survives |
//! |---|---|---|---|
//! | [`atomic`] | [`write_atomic`]: replace a file whole (results, timings, plots, configs, priors) | temp file, rename, directory fsync | a kill at any point |
//! | [`journal`] | the learner's step journal, replayed into the belief on restart | appended, fsynced per record | a kill or a power loss (only an incomplete final record is cut; a damaged record is refused, never cut) |
//! | [`aside`] | keeping a file aside (damaged evidence, an earlier run's journal) under a name never used before | `O_EXCL` copy or `link(2)`, directory fsync | a kill |
//! | [`lock`] | one run per output directory (`robrl.lock`, `flock(2)`) | at start | released by the kernel when the holder dies |
//! | [`state_file`] | an actor's small working state (world, controller, perception) | temp file, rename, no fsync | a kill (a power loss falls back on the journal) |
//! | [`private`] | the output directory and the iceoryx2 root private to the service's user (umask 077, `0700`, owner checked) | at the start of `robrl up` | - |
//! | [`snapshot`] | the learner's belief snapshots (`belief.snap`, `belief.snap.prev`): the state after journal record `n` | temp file, fsync, rename (two generations), directory fsync | a kill or a power loss (a damaged one is kept aside, the older one or the journal used) |
//! | [`prior`] | trained prior ensembles, cached by the checksum of their header | [`write_atomic`] with fsync | anything: checked against the wanted header on read |
//!
//! Nothing here knows about actors, transports or the supervisor: the store sits below them.

pub mod aside;
pub mod atomic;
pub mod journal;
pub mod lock;
pub mod prior;
pub mod private;
pub mod snapshot;
pub mod state_file;

pub use aside::{copy_aside, move_aside};
pub use atomic::{WriteError, remove_stale_temporaries, write_atomic};
pub use journal::{Journal, JournalError, StepRecord};
pub use lock::{LockError, RunLock};
pub use prior::{PriorStoreError, Provenance};
pub use state_file::{StateFile, StateFileError};
