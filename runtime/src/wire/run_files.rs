//! The files of a run outside its output directory, and who may touch them: the iceoryx2 root
//! in the runtime directory and the run's shared memory under `/dev/shm`
//! ([threat model](../../docs/threat-model.md)).
//!
//! Guarantees:
//! - The iceoryx2 root is the runtime directory's ([`ipc_root`]: `<runtime dir>/iox2/`, the
//!   runtime directory of [`RuntimeDir::resolve`], owned by the service's or the session's user;
//!   `/tmp/robrl-<uid>/iox2/` when that is too long for the run's sockets); the transport makes
//!   it private before its first node (`store::private`), so runs of different users never
//!   share a directory.
//! - The names of a run's files carry the uid of its user (`rb_<tag>-<pid>-u<uid>-...`, made by
//!   [`RunPrefix::unique`]), and [`remove_stale_runs`] only looks at names of this user's uid,
//!   so the stale-run sweep of one user never touches (or even stats) another user's runs.
//! - iceoryx2 creates its segments `0600` except one per-prefix node counter (`*.global_mgmt`)
//!   it makes world-writable; [`restrict_run_segments`] takes it back to `0600`.
//! - No empty directory is left behind: a node directory emptied by removing a run's files is
//!   removed with them, and [`remove_stale_runs`] also removes this user's node directories
//!   that have been empty for [`EMPTY_NODE_AGE`] (what runs before this rule leaked: each one
//!   cost every later node creation its scan, thousands of `stat`s per actor start).
//! - Files of a run are only ever removed by their owner: [`remove_stale_runs`] skips another
//!   user's files, and a file that cannot be removed or changed is reported naming its path, and
//!   its owner when that is another user ([`RunFilesError`]), never as a bare errno.

use super::services::RunPrefix;
use crate::rundir::{IpcRoot, RootTooLong, RuntimeDir};

/// How long a node directory stays empty before [`remove_stale_runs`] takes it for a leak (a
/// node being created fills its directory within milliseconds).
pub const EMPTY_NODE_AGE: std::time::Duration = std::time::Duration::from_secs(60);

/// The iceoryx2 root of the run `prefix` in this process: [`RuntimeDir::ipc_root`] of this
/// process's runtime directory and effective uid, so runs of different users never share a
/// directory (and one user cannot squat another's: the transport refuses a root, or a runtime
/// directory, another user owns).
pub fn ipc_root(prefix: &RunPrefix) -> Result<IpcRoot, RootTooLong> {
    RuntimeDir::resolve().ipc_root(nix::unistd::geteuid().as_raw(), &prefix.file_prefix())
}

/// Every iceoryx2 root a run of this user can have in this process: the runtime directory's
/// and the fallback (`/tmp/robrl-<uid>/iox2/`), once each.
pub fn ipc_roots() -> Vec<std::path::PathBuf> {
    let mut roots = vec![
        RuntimeDir::resolve().ipc_dir(),
        RuntimeDir::fallback(nix::unistd::geteuid().as_raw()).ipc_dir(),
    ];
    roots.dedup();
    roots
}

/// A file of a run that could not be listed, removed or made private.
#[derive(Debug, thiserror::Error)]
pub enum RunFilesError {
    /// The file belongs to another user: only they (or root) may remove or change it.
    #[error(
        "{}: owned by uid {owner}, not by this user (uid {me}): {source}",
        path.display()
    )]
    Foreign {
        /// The file.
        path: std::path::PathBuf,
        /// Its owner.
        owner: u32,
        /// This process's effective uid.
        me: u32,
        /// What the system said.
        #[source]
        source: std::io::Error,
    },
    /// Any other failure on `path`.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: std::path::PathBuf,
        /// What the system said.
        #[source]
        source: std::io::Error,
    },
}

impl RunFilesError {
    /// The error of `source` on `path`, naming the owner when it is another user.
    fn on(path: &std::path::Path, source: std::io::Error) -> Self {
        use std::os::unix::fs::MetadataExt;
        let me = nix::unistd::geteuid().as_raw();
        match std::fs::symlink_metadata(path) {
            Ok(meta) if meta.uid() != me => Self::Foreign {
                path: path.to_path_buf(),
                owner: meta.uid(),
                me,
                source,
            },
            _ => Self::Io {
                path: path.to_path_buf(),
                source,
            },
        }
    }
}

/// Removes every file of the run `prefix` under `/dev/shm` and [`ipc_roots`]; returns how many.
///
/// iceoryx2 removes its services and nodes itself when the last port goes, but keeps one small
/// per-prefix segment (`*.global_mgmt`, a node counter) for the life of the machine. Call this
/// only when no process of the run is alive (the supervisor after its last child exited and its
/// own endpoint was dropped, a test at its end); it also clears files left by crashed processes.
/// A file that cannot be removed fails the call naming its path (and its owner, when another
/// user squatted a name of the run).
pub fn remove_run_files(prefix: &RunPrefix) -> Result<usize, RunFilesError> {
    let mut removed = 0;
    for path in run_files(prefix)? {
        removed += usize::from(remove_run_file(&path)?);
    }
    Ok(removed)
}

/// Removes one file of a run and the node directory it leaves empty; `false` if it was gone
/// already. A file that cannot be removed is an error naming it.
fn remove_run_file(path: &std::path::Path) -> Result<bool, RunFilesError> {
    match std::fs::remove_file(path) {
        Ok(()) => {
            remove_emptied_parent(path);
            Ok(true)
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(false),
        Err(e) => Err(RunFilesError::on(path, e)),
    }
}

/// Removes the directory of a just-removed run file if that left it empty and it is not one
/// of the roots (a node's directory under `<root>/nodes/`); anything else is left alone.
fn remove_emptied_parent(path: &std::path::Path) {
    let Some(parent) = path.parent() else {
        return;
    };
    let is_root = run_dirs()
        .iter()
        .any(|root| root.components().eq(parent.components()));
    if !is_root && parent.ancestors().any(|a| a.ends_with("nodes")) {
        // Not empty (another file of the node) or gone already: nothing to do.
        let _ = std::fs::remove_dir(parent);
    }
}

/// Removes this user's directories directly under `<dir>/nodes/` that are empty and were last
/// changed more than `age` ago; returns how many.
fn remove_empty_node_dirs(dir: &std::path::Path, age: std::time::Duration) -> usize {
    use std::os::unix::fs::MetadataExt;
    let me = nix::unistd::geteuid().as_raw();
    let Ok(entries) = std::fs::read_dir(dir.join("nodes")) else {
        return 0;
    };
    let now = std::time::SystemTime::now();
    let mut removed = 0;
    for entry in entries.flatten() {
        let old_empty_ours = entry.metadata().is_ok_and(|m| {
            m.is_dir()
                && m.uid() == me
                && m.modified()
                    .ok()
                    .and_then(|t| now.duration_since(t).ok())
                    .is_some_and(|d| d >= age)
        }) && std::fs::read_dir(entry.path())
            .is_ok_and(|mut d| d.next().is_none());
        // remove_dir refuses a directory that got a file meanwhile.
        if old_empty_ours && std::fs::remove_dir(entry.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// Removes this user's files of every run of `tag` (prefixes made by [`RunPrefix::unique`])
/// whose process is gone: what a killed `robrl up` leaves behind. Only names of this user's uid
/// are looked at, and of those only files this user owns are removed; files of live runs (their
/// pid has a `/proc` entry) are kept. Other users' files are theirs to remove: a run of another
/// user is none of this one's business. Returns how many files were removed.
pub fn remove_stale_runs(tag: &str) -> Result<usize, RunFilesError> {
    remove_stale_runs_in(&run_dirs(), tag)
}

/// The pid in the name of a file of a run of `tag` of the user `uid`
/// (`rb_<tag>-<pid>-u<uid>-...`); `None` for any other name.
fn stale_candidate_pid(name: &str, tag: &str, uid: u32) -> Option<u32> {
    let rest = name
        .strip_prefix("rb_")?
        .strip_prefix(tag)?
        .strip_prefix('-')?;
    let mut fields = rest.split('-');
    let pid = fields.next()?.parse::<u32>().ok()?;
    (fields.next()? == format!("u{uid}")).then_some(pid)
}

/// [`remove_stale_runs`] in `dirs`.
fn remove_stale_runs_in(dirs: &[std::path::PathBuf], tag: &str) -> Result<usize, RunFilesError> {
    use std::os::unix::fs::MetadataExt;
    let me = nix::unistd::geteuid().as_raw();
    let mut removed = 0;
    for dir in dirs {
        for path in files_under(dir)? {
            let Some(name) = path.file_name().map(|n| n.to_string_lossy().into_owned()) else {
                continue;
            };
            let Some(pid) = stale_candidate_pid(&name, tag, me) else {
                continue;
            };
            let alive = std::path::Path::new(&format!("/proc/{pid}")).exists();
            let ours = std::fs::symlink_metadata(&path).is_ok_and(|m| m.uid() == me);
            if !alive && ours {
                removed += usize::from(remove_run_file(&path)?);
            }
        }
        let dirs = remove_empty_node_dirs(dir, EMPTY_NODE_AGE);
        if dirs > 0 {
            tracing::info!(dirs, root = %dir.display(), "removed empty node directories of dead runs");
        }
    }
    Ok(removed)
}

/// Takes group and other permissions off this user's shared-memory files of the run `prefix`
/// (iceoryx2 makes its per-prefix node counter, `*.global_mgmt`, world-writable); returns how
/// many files changed. The processes of the run are all of this user, so nothing they open is
/// lost.
pub fn restrict_run_segments(prefix: &RunPrefix) -> Result<usize, RunFilesError> {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let me = nix::unistd::geteuid().as_raw();
    let mut changed = 0;
    for path in run_files(prefix)? {
        let meta = match std::fs::symlink_metadata(&path) {
            Ok(meta) => meta,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            Err(e) => return Err(RunFilesError::on(&path, e)),
        };
        let mode = meta.mode() & 0o7777;
        if meta.is_file() && meta.uid() == me && mode & 0o077 != 0 {
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode & !0o077))
                .map_err(|e| RunFilesError::on(&path, e))?;
            changed += 1;
        }
    }
    Ok(changed)
}

/// Files of the run `prefix` that exist now (see [`remove_run_files`]).
pub fn run_files(prefix: &RunPrefix) -> Result<Vec<std::path::PathBuf>, RunFilesError> {
    let file_prefix = prefix.file_prefix();
    let mut found = Vec::new();
    for dir in run_dirs() {
        found.extend(files_under(&dir)?.into_iter().filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with(&file_prefix))
        }));
    }
    Ok(found)
}

/// `/dev/shm` and this user's [`ipc_roots`].
fn run_dirs() -> Vec<std::path::PathBuf> {
    let mut dirs = vec![std::path::PathBuf::from("/dev/shm")];
    dirs.extend(ipc_roots());
    dirs
}

/// Every file below `dir` (none if `dir` does not exist).
fn files_under(dir: &std::path::Path) -> Result<Vec<std::path::PathBuf>, RunFilesError> {
    let mut files = Vec::new();
    let mut dirs = vec![dir.to_path_buf()];
    while let Some(dir) = dirs.pop() {
        let entries = match std::fs::read_dir(&dir) {
            Ok(entries) => entries,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            Err(e) => return Err(RunFilesError::on(&dir, e)),
        };
        for entry in entries {
            let entry = entry.map_err(|e| RunFilesError::on(&dir, e))?;
            let is_dir = entry
                .file_type()
                .map_err(|e| RunFilesError::on(&entry.path(), e))?
                .is_dir();
            if is_dir {
                dirs.push(entry.path());
            } else {
                files.push(entry.path());
            }
        }
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn me() -> u32 {
        nix::unistd::geteuid().as_raw()
    }

    #[test]
    fn only_names_of_this_users_runs_of_the_tag_are_candidates() {
        assert_eq!(
            stale_candidate_pid("rb_up-42-u0-0-0badf00d_x", "up", 0),
            Some(42)
        );
        assert_eq!(
            stale_candidate_pid("rb_up-42-u1000-1f-0badf00d", "up", 1000),
            Some(42)
        );
        for other in [
            "rb_up-42-u1000-0-0badf00d_x", // another user's
            "rb_up-42-0-0badf00d_x",       // no uid
            "rb_upx-42-u0-0-0badf00d_x",   // another tag
            "rb_up-x-u0-0-0badf00d_x",     // no pid
            "up-42-u0-0-0badf00d_x",
        ] {
            assert_eq!(stale_candidate_pid(other, "up", 0), None, "{other}");
        }
    }

    #[test]
    fn unique_prefixes_carry_the_uid_the_sweep_looks_for() {
        let prefix = RunPrefix::unique("up").expect("valid");
        let name = format!("{}x.dynamic", prefix.file_prefix());
        assert_eq!(
            stale_candidate_pid(&name, "up", me()),
            Some(std::process::id())
        );
        assert_eq!(stale_candidate_pid(&name, "up", me() + 1), None);
    }

    #[test]
    fn the_roots_are_under_the_runtime_directory_and_the_fallback() {
        let roots = ipc_roots();
        assert_eq!(roots[0], RuntimeDir::resolve().ipc_dir());
        assert_eq!(
            roots.last(),
            Some(&std::path::PathBuf::from(format!(
                "/tmp/robrl-{}/iox2/",
                me()
            )))
        );
    }

    #[test]
    fn node_directories_emptied_or_left_empty_go_and_live_ones_stay() {
        let root = tempfile::tempdir().expect("tempdir");
        let dead = (1_000_000..4_194_304u32)
            .rev()
            .find(|pid| !std::path::Path::new(&format!("/proc/{pid}")).exists())
            .expect("a free pid");
        let node = |id: &str| {
            let dir = root.path().join("nodes").join(id);
            std::fs::create_dir_all(&dir).expect("creates");
            dir
        };
        let stale = node("1");
        let me = me();
        std::fs::write(stale.join(format!("rb_t-{dead}-u{me}-0-0.details")), b"x").expect("writes");
        let live = node("2");
        let live_file = live.join(format!("rb_t-{}-u{me}-0-0.details", std::process::id()));
        std::fs::write(&live_file, b"x").expect("writes");
        let leaked = node("3");
        let removed = remove_stale_runs_in(&[root.path().to_path_buf()], "t").expect("removes");
        assert_eq!(removed, 1);
        assert!(
            !stale.exists(),
            "emptied by removing the run's file: removed"
        );
        assert!(live_file.exists());
        assert!(
            leaked.exists(),
            "empty for less than the age: could be a node being made"
        );
        assert_eq!(
            remove_empty_node_dirs(root.path(), std::time::Duration::ZERO),
            1
        );
        assert!(!leaked.exists() && live.exists());
    }

    #[test]
    fn stale_files_of_this_user_go_and_every_other_file_stays() {
        let dir = tempfile::tempdir().expect("tempdir");
        let dead = (1_000_000..4_194_304u32)
            .rev()
            .find(|pid| !std::path::Path::new(&format!("/proc/{pid}")).exists())
            .expect("a free pid");
        let file = |name: String| {
            let path = dir.path().join(name);
            std::fs::write(&path, b"x").expect("writes");
            path
        };
        let me = me();
        let stale = file(format!("rb_t-{dead}-u{me}-0-0_node"));
        let alive = file(format!("rb_t-{}-u{me}-0-0_node", std::process::id()));
        let other_tag = file(format!("rb_u-{dead}-u{me}-0-0_node"));
        // Named for another user, though this user made it: not this user's run.
        let other_uid = file(format!("rb_t-{dead}-u{}-0-0_node", me + 1));
        let foreign = nix::unistd::geteuid().is_root().then(|| {
            let path = file(format!("rb_t-{dead}-u{me}-1-0_node"));
            std::os::unix::fs::chown(&path, Some(65532), Some(65532)).expect("chown");
            path
        });
        let removed = remove_stale_runs_in(&[dir.path().to_path_buf()], "t").expect("removes");
        assert_eq!(removed, 1);
        assert!(!stale.exists());
        assert!(alive.exists() && other_tag.exists() && other_uid.exists());
        if let Some(foreign) = foreign {
            assert!(foreign.exists(), "another user's stale file is theirs");
        }
    }

    #[test]
    fn a_failure_names_the_path_and_another_owner() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("rb_x_segment");
        std::fs::write(&path, b"x").expect("writes");
        let denied = || std::io::Error::from(std::io::ErrorKind::PermissionDenied);
        let ours = RunFilesError::on(&path, denied());
        assert_eq!(
            ours.to_string(),
            format!("{}: {}", path.display(), denied())
        );
        if nix::unistd::geteuid().is_root() {
            std::os::unix::fs::chown(&path, Some(65532), Some(65532)).expect("chown");
            let theirs = RunFilesError::on(&path, denied());
            assert_eq!(
                theirs.to_string(),
                format!(
                    "{}: owned by uid 65532, not by this user (uid 0): {}",
                    path.display(),
                    denied()
                )
            );
        }
    }
}
