use std::path::PathBuf;

use nix::errno::Errno;

use super::*;
use crate::actors::LaunchError;
use crate::wire::Actor;

fn os(errno: Errno) -> std::io::Error {
    std::io::Error::from_raw_os_error(errno as i32)
}

fn journal_io(errno: Errno) -> JournalError {
    JournalError::Io {
        path: PathBuf::from("out/journal.bin"),
        source: os(errno),
    }
}

/// The learner's error as `main` sees it: the launcher wraps the actor's error.
fn from_learner(error: ActorError) -> LaunchError {
    LaunchError::Actor {
        actor: Actor::Learner,
        source: error,
    }
}

#[test]
fn full_read_only_and_denied_stores_are_storage_failures_naming_the_file() {
    type Row = (
        &'static str,
        Box<dyn Error + Send + Sync>,
        Option<(StorageCause, &'static str)>,
    );
    let table: Vec<Row> = vec![
        (
            "journal append, disk full",
            Box::new(from_learner(ActorError::Journal(journal_io(Errno::ENOSPC)))),
            Some((StorageCause::Full, "out/journal.bin")),
        ),
        (
            "journal, quota",
            Box::new(from_learner(ActorError::Journal(journal_io(Errno::EDQUOT)))),
            Some((StorageCause::Full, "out/journal.bin")),
        ),
        (
            "results, read-only",
            Box::new(from_learner(ActorError::Results(ResultsError::Io {
                path: PathBuf::from("out/results.json"),
                source: os(Errno::EROFS),
            }))),
            Some((StorageCause::ReadOnly, "out/results.json")),
        ),
        (
            "timings, denied",
            Box::new(from_learner(ActorError::Write(WriteError {
                path: PathBuf::from("out/timings.json"),
                source: os(Errno::EACCES),
            }))),
            Some((StorageCause::Denied, "out/timings.json")),
        ),
        (
            "state file, full",
            Box::new(from_learner(ActorError::State(StateFileError::Io {
                path: PathBuf::from("/dev/shm/rb_x_world"),
                source: os(Errno::ENOSPC),
            }))),
            Some((StorageCause::Full, "/dev/shm/rb_x_world")),
        ),
        (
            "robrl up: the lock file on a read-only store",
            Box::new(UpError::Lock(LockError::Io {
                path: PathBuf::from("out/robrl.lock"),
                source: os(Errno::EROFS),
            })),
            Some((StorageCause::ReadOnly, "out/robrl.lock")),
        ),
        (
            "robrl up: the config on a full disk",
            Box::new(UpError::WriteConfig(WriteError {
                path: PathBuf::from("out/config.toml"),
                source: os(Errno::ENOSPC),
            })),
            Some((StorageCause::Full, "out/config.toml")),
        ),
        (
            "robrl up: rewinding the journal on a full disk",
            Box::new(UpError::Resume(ResumeError::Journal(journal_io(
                Errno::ENOSPC,
            )))),
            Some((StorageCause::Full, "out/journal.bin")),
        ),
        (
            "robrl up: the write probe",
            Box::new(UpError::Store {
                path: PathBuf::from("out"),
                source: os(Errno::EPERM),
            }),
            Some((StorageCause::Denied, "out")),
        ),
        (
            "another I/O error",
            Box::new(from_learner(ActorError::Journal(journal_io(Errno::EIO)))),
            None,
        ),
        (
            "damaged data",
            Box::new(from_learner(ActorError::Journal(JournalError::Format {
                path: PathBuf::from("out/journal.bin"),
            }))),
            None,
        ),
        (
            "a failed append (the first failure was reported already)",
            Box::new(JournalError::Failed {
                path: PathBuf::from("out/journal.bin"),
            }),
            None,
        ),
        (
            "an error without a cause",
            Box::new(std::io::Error::other("x")),
            None,
        ),
    ];
    for (what, error, want) in table {
        let found = storage_failure(error.as_ref());
        assert_eq!(
            found.as_ref().map(|f| (f.cause, f.path.as_deref())),
            want.map(|(cause, path)| (cause, Some(std::path::Path::new(path)))),
            "{what}"
        );
    }
}

#[test]
fn the_line_names_the_file_the_cause_and_what_to_do() {
    let full = storage_failure(&from_learner(ActorError::Journal(journal_io(
        Errno::ENOSPC,
    ))))
    .expect("a storage failure");
    assert_eq!(
        full.to_string(),
        format!(
            "disk full writing out/journal.bin: {}; free space and run the same command again",
            os(Errno::ENOSPC)
        )
    );
    let read_only = StorageFailure {
        path: Some(PathBuf::from("/mnt/out/robrl.lock")),
        path_is_dir: false,
        cause: StorageCause::ReadOnly,
        detail: "Read-only file system (os error 30)".into(),
    };
    assert_eq!(
        read_only.to_string(),
        "read-only file system writing /mnt/out/robrl.lock: Read-only file system (os error 30); make /mnt/out writable and run the same command again"
    );
    let nameless = StorageFailure {
        path: None,
        path_is_dir: false,
        cause: StorageCause::Denied,
        detail: "Permission denied (os error 13)".into(),
    };
    assert_eq!(
        nameless.to_string(),
        "no permission to write the run's files: Permission denied (os error 13); make the output directory writable and run the same command again"
    );
    let probe = storage_failure(&UpError::Store {
        path: PathBuf::from("/mnt/out"),
        source: os(Errno::EROFS),
    })
    .expect("a storage failure");
    assert!(
        probe
            .to_string()
            .ends_with("; make /mnt/out writable and run the same command again"),
        "the directory itself: {probe}"
    );
}

#[test]
fn links_see_through_transparent_wrappers() {
    let error = from_learner(ActorError::Journal(JournalError::Format {
        path: PathBuf::from("j"),
    }));
    let journal_seen = links(&error)
        .iter()
        .any(|e| e.downcast_ref::<JournalError>().is_some());
    assert!(journal_seen);
}
