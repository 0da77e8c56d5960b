//! Services whose creator died half way: found, removed, and opened again.
//!
//! iceoryx2 0.10 creates a service's static config file with mode `0600` (its "being created"
//! mark), writes it and then makes it `0400`. A process killed between the two (a SIGKILL a few
//! milliseconds after an actor's start, which a chaos campaign's pair kills hit) leaves a file
//! that stays `0600` for ever: every later open waits iceoryx2's `creation_timeout` (1 s) and
//! fails with `HangsInCreation`, and `open_or_create` never creates it again, so the actors of
//! that service crash-loop until the run escalates.
//!
//! Guarantees: only files of the caller's run (its file prefix) under the run's own iceoryx2
//! root are touched; a file is taken for abandoned only while it still has the creation mark and
//! was last changed more than [`ABANDONED_AFTER`] ago (twice iceoryx2's own creation timeout,
//! past which iceoryx2 itself calls the creation hung), so a creation in progress is never
//! disturbed. With the static file goes the service's dynamic config segment, which no process
//! can have opened (opening needs the finished static file). The open is retried once, after a
//! warning naming the file.

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

/// Age past which a static config file still marked "being created" is abandoned.
pub const ABANDONED_AFTER: Duration = Duration::from_secs(2);

/// The mode iceoryx2 gives a static config file while it writes it.
const BEING_CREATED: u32 = 0o600;

/// Removes this user's abandoned service creations of the run with `file_prefix` under `root`
/// (static config files under `services/`, with their dynamic config under `shm`); returns the
/// static files removed.
pub fn remove_abandoned(
    file_prefix: &str,
    root: &Path,
    shm: &Path,
    now: SystemTime,
) -> Vec<PathBuf> {
    let me = nix::unistd::geteuid().as_raw();
    let Ok(entries) = std::fs::read_dir(root.join("services")) else {
        return Vec::new();
    };
    let mut removed = Vec::new();
    for entry in entries.flatten() {
        let path = entry.path();
        let Some(name) = path.file_name().map(|n| n.to_string_lossy().into_owned()) else {
            continue;
        };
        let Some(hash) = name
            .strip_prefix(file_prefix)
            .and_then(|rest| rest.strip_suffix(".service"))
        else {
            continue;
        };
        let abandoned = std::fs::symlink_metadata(&path).is_ok_and(|m| {
            m.is_file()
                && m.uid() == me
                && m.permissions().mode() & 0o777 == BEING_CREATED
                && m.modified()
                    .ok()
                    .and_then(|t| now.duration_since(t).ok())
                    .is_some_and(|age| age > ABANDONED_AFTER)
        });
        if abandoned && std::fs::remove_file(&path).is_ok() {
            let dynamic = shm.join(format!("{file_prefix}{hash}.dynamic"));
            let _ = std::fs::remove_file(dynamic);
            tracing::warn!(file = %path.display(), "removed a service whose creator died half way");
            removed.push(path);
        }
    }
    removed
}

/// Runs `open`; if it fails because a service hangs in creation (`hangs`), removes the run's
/// abandoned creations under the iceoryx2 root `root` (waiting until a marked file is old enough
/// to tell) and runs it once more.
pub fn open_healing<T, E>(
    file_prefix: &str,
    root: &Path,
    hangs: impl Fn(&E) -> bool,
    mut open: impl FnMut() -> Result<T, E>,
) -> Result<T, E> {
    let first = open();
    match &first {
        Err(e) if hangs(e) => {
            let shm = PathBuf::from("/dev/shm");
            let mut removed = remove_abandoned(file_prefix, root, &shm, SystemTime::now());
            if removed.is_empty() {
                // iceoryx2 gave up after its creation timeout; the mark may be just younger
                // than ours. One more look once it is surely old enough.
                std::thread::sleep(ABANDONED_AFTER);
                removed = remove_abandoned(file_prefix, root, &shm, SystemTime::now());
            }
            if removed.is_empty() { first } else { open() }
        }
        _ => first,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_old_files_of_the_run_still_marked_being_created_are_removed() {
        let root = tempfile::tempdir().expect("tempdir");
        let shm = tempfile::tempdir().expect("tempdir");
        let services = root.path().join("services");
        std::fs::create_dir_all(&services).expect("creates");
        let file = |name: &str, mode: u32| {
            let path = services.join(name);
            std::fs::write(&path, b"x").expect("writes");
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode)).expect("chmod");
            path
        };
        let abandoned = file("rb_run_aaaa.service", 0o600);
        let dynamic = shm.path().join("rb_run_aaaa.dynamic");
        std::fs::write(&dynamic, b"x").expect("writes");
        let finished = file("rb_run_bbbb.service", 0o400);
        let other_run = file("rb_other_cccc.service", 0o600);
        let later = SystemTime::now() + Duration::from_secs(10);
        assert!(
            remove_abandoned("rb_run_", root.path(), shm.path(), SystemTime::now()).is_empty(),
            "a fresh mark may be a creation in progress"
        );
        let removed = remove_abandoned("rb_run_", root.path(), shm.path(), later);
        assert_eq!(removed, vec![abandoned.clone()]);
        assert!(!abandoned.exists() && !dynamic.exists());
        assert!(finished.exists() && other_run.exists());
    }

    #[test]
    fn an_open_that_does_not_hang_is_not_retried() {
        let mut calls = 0;
        let got: Result<u8, &str> = open_healing(
            "rb_none_",
            Path::new("/nonexistent"),
            |e: &&str| *e == "hangs",
            || {
                calls += 1;
                Err("other")
            },
        );
        assert_eq!((got, calls), (Err("other"), 1));
    }
}
