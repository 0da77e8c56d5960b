//! Permanent failures: an actor that cannot start because what it reads from disk is damaged
//! (its journal: [`JournalError::Damaged`], [`JournalError::Format`], [`JournalError::OtherRun`];
//! a state file: [`StateFileError::Damaged`], [`StateFileError::Format`]) would fail the same way
//! on every restart. Such an actor exits with [`PERMANENT_EXIT`] (65, `EX_DATAERR` of
//! sysexits.h) after printing its one-line reason, and the policy escalates at once instead of
//! crash-looping to the restart-intensity limit (see [`super::policy`]).
//!
//! Guarantees: [`is_permanent`] looks at the error, every source below it and the inner error of
//! every transparent wrapper ([`super::storage::links`]; the actor's error wraps the stores'
//! transparently), and says yes only for the kinds above (an I/O error or a failed append is
//! worth a restart; a full disk or an unwritable store is a [`super::storage`] failure).

use crate::store::{JournalError, StateFileError};

/// The exit status of an actor whose stored data is damaged (`EX_DATAERR`).
pub const PERMANENT_EXIT: i32 = 65;

/// Whether `error` (or one of its sources) is damaged stored data that no restart can mend.
pub fn is_permanent(error: &(dyn std::error::Error + 'static)) -> bool {
    for e in super::storage::links(error) {
        if let Some(j) = e.downcast_ref::<JournalError>() {
            if matches!(
                j,
                JournalError::Damaged { .. }
                    | JournalError::Format { .. }
                    | JournalError::OtherRun { .. }
            ) {
                return true;
            }
        }
        if let Some(s) = e.downcast_ref::<StateFileError>() {
            if matches!(
                s,
                StateFileError::Damaged { .. } | StateFileError::Format { .. }
            ) {
                return true;
            }
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::*;

    /// An error that wraps another, as the actor's errors do.
    #[derive(Debug, thiserror::Error)]
    #[error("the learner actor")]
    struct Wrapped(#[source] Box<dyn std::error::Error + Send + Sync>);

    #[test]
    fn damaged_data_is_permanent_at_any_depth_and_io_is_not() {
        let path = PathBuf::from("/o/journal.bin");
        let io = || std::io::Error::other("disk");
        type Row = (&'static str, Box<dyn std::error::Error + Send + Sync>, bool);
        let table: Vec<Row> = vec![
            (
                "format",
                Box::new(JournalError::Format { path: path.clone() }),
                true,
            ),
            (
                "other run",
                Box::new(JournalError::OtherRun {
                    path: path.clone(),
                    found: 1,
                    expected: 2,
                }),
                true,
            ),
            (
                "state damaged",
                Box::new(StateFileError::Damaged {
                    path: path.clone(),
                    found: 1,
                    expected: 2,
                }),
                true,
            ),
            (
                "state format",
                Box::new(StateFileError::Format { path: path.clone() }),
                true,
            ),
            (
                "journal io",
                Box::new(JournalError::Io {
                    path: path.clone(),
                    source: io(),
                }),
                false,
            ),
            (
                "failed append",
                Box::new(JournalError::Failed { path: path.clone() }),
                false,
            ),
            (
                "state io",
                Box::new(StateFileError::Io {
                    path: path.clone(),
                    source: io(),
                }),
                false,
            ),
            ("plain io", Box::new(io()), false),
        ];
        for (what, error, want) in table {
            assert_eq!(is_permanent(error.as_ref()), want, "{what}");
            let wrapped = Wrapped(error);
            assert_eq!(is_permanent(&wrapped), want, "{what}, wrapped");
        }
    }

    #[test]
    fn damaged_data_inside_the_actors_transparent_error_is_permanent() {
        use crate::actors::{ActorError, LaunchError};
        let path = PathBuf::from("/o/journal.bin");
        let launch = |error: ActorError| LaunchError::Actor {
            actor: crate::wire::Actor::Learner,
            source: error,
        };
        let damaged = launch(ActorError::Journal(JournalError::Format {
            path: path.clone(),
        }));
        assert!(is_permanent(&damaged));
        let state = launch(ActorError::State(StateFileError::Format {
            path: path.clone(),
        }));
        assert!(is_permanent(&state));
        let io = launch(ActorError::Journal(JournalError::Io {
            path,
            source: std::io::Error::other("disk"),
        }));
        assert!(!is_permanent(&io));
    }
}
