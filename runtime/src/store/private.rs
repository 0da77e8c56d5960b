//! Files and directories private to the service's user ([threat model](../../docs/threat-model.md)):
//! no other local user can read, list or write what a run keeps.
//!
//! Guarantees:
//! - [`restrict_umask`] sets the process umask to `077`: every file created from then on (by
//!   this process and by the actors it spawns, which inherit the umask) is at most `0600`, every
//!   directory at most `0700`, whatever mode the creating code asked for.
//! - [`private_dir`] leaves `dir` an existing directory owned by this user with no group or
//!   other permission bits: created `0700` (missing parents included) when absent; one of ours
//!   that is wider is tightened to `0700` (reported, never loosened), and so is everything below
//!   it (files lose their group and other bits; symbolic links are neither followed nor
//!   changed). A directory owned by another user (a squatter in `/tmp`) or a path that is not a
//!   directory is refused, naming the path and the owner; nothing of it is changed.
//! - [`runtime_dir`] leaves the runtime directory ([`RuntimeDir`]) an existing directory owned
//!   by this user that no one but this user may write: one systemd made
//!   (`RuntimeDirectory=`, `RuntimeDirectoryMode=0750`) keeps its group's read and search bits
//!   (the group may reach the control socket), never widened; any other is [`private_dir`]
//!   (`0700`). The `/tmp` fallback must not be a symbolic link (another user could have made
//!   it). Refusals name the path and the owner.
//! - [`prepare_ipc_root`] does that for the runtime directory of an iceoryx2 root and makes the
//!   root itself [`private_dir`], before a node is made in it.
//! - [`prepare_run`] does it all for `robrl up`: the umask, the output directory, and the
//!   runtime directory.

use std::io;
use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

use nix::sys::stat::{Mode, umask};

use crate::rundir::{IpcRoot, Origin, RuntimeDir};

/// Permission bits no one but the owner may have on what a run keeps.
const OTHERS_BITS: u32 = 0o077;

/// A path that cannot be made private to this user.
#[derive(Debug, thiserror::Error)]
pub enum PrivateError {
    /// Owned by someone else: taking it would share the run with them.
    #[error(
        "{}: owned by uid {owner}, not by this user (uid {me}); refusing to use it",
        path.display()
    )]
    Foreign {
        /// The path.
        path: PathBuf,
        /// Its owner.
        owner: u32,
        /// This process's effective uid.
        me: u32,
    },
    /// Something other than a directory where a directory must be.
    #[error("{}: not a directory", path.display())]
    NotADirectory {
        /// The path.
        path: PathBuf,
    },
    /// A symbolic link where a directory in a shared place (`/tmp`) must be.
    #[error("{}: a symbolic link (to {}), not a directory; refusing to use it", path.display(), target.display())]
    Symlink {
        /// The path.
        path: PathBuf,
        /// Where it points.
        target: PathBuf,
    },
    /// Creating, inspecting or tightening failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The path.
        path: PathBuf,
        /// The cause.
        #[source]
        source: io::Error,
    },
}

/// What [`private_dir`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Privacy {
    /// The directory was created `0700`.
    Created,
    /// It existed and was already private.
    Kept,
    /// It existed with group or other bits: this many entries (itself included) were tightened.
    Tightened(usize),
}

/// Sets the process umask to `077` (see the module's guarantees).
pub fn restrict_umask() {
    umask(Mode::from_bits_truncate(OTHERS_BITS));
}

/// This process's effective uid.
pub fn effective_uid() -> u32 {
    nix::unistd::geteuid().as_raw()
}

/// Makes `dir` a directory private to this user (see the module's guarantees).
pub fn private_dir(dir: &Path) -> Result<Privacy, PrivateError> {
    let io_error = |source| PrivateError::Io {
        path: dir.to_path_buf(),
        source,
    };
    let created = match std::fs::symlink_metadata(dir) {
        Ok(_) => false,
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            std::fs::DirBuilder::new()
                .recursive(true)
                .mode(0o700)
                .create(dir)
                .map_err(io_error)?;
            true
        }
        Err(e) => return Err(io_error(e)),
    };
    // Followed: an output directory may be a symbolic link the user made to a directory of theirs.
    let meta = std::fs::metadata(dir).map_err(io_error)?;
    if !meta.is_dir() {
        return Err(PrivateError::NotADirectory {
            path: dir.to_path_buf(),
        });
    }
    let me = effective_uid();
    if meta.uid() != me {
        return Err(PrivateError::Foreign {
            path: dir.to_path_buf(),
            owner: meta.uid(),
            me,
        });
    }
    if meta.mode() & OTHERS_BITS == 0 {
        return Ok(if created {
            Privacy::Created
        } else {
            Privacy::Kept
        });
    }
    tighten_tree(dir).map(Privacy::Tightened)
}

/// Removes group and other bits from `dir` and everything of this user below it (symbolic
/// links untouched); returns how many entries changed.
fn tighten_tree(dir: &Path) -> Result<usize, PrivateError> {
    let me = effective_uid();
    let mut changed = 0;
    let mut pending = vec![dir.to_path_buf()];
    while let Some(path) = pending.pop() {
        let io_error = |source| PrivateError::Io {
            path: path.clone(),
            source,
        };
        let meta = std::fs::symlink_metadata(&path).map_err(io_error)?;
        if meta.file_type().is_symlink() || meta.uid() != me {
            continue;
        }
        if meta.is_dir() {
            for entry in std::fs::read_dir(&path).map_err(io_error)? {
                pending.push(entry.map_err(io_error)?.path());
            }
        }
        let mode = meta.mode() & 0o7777;
        if mode & OTHERS_BITS != 0 {
            let private = std::fs::Permissions::from_mode(mode & !OTHERS_BITS);
            std::fs::set_permissions(&path, private).map_err(io_error)?;
            changed += 1;
        }
    }
    Ok(changed)
}

/// Bits a systemd runtime directory may keep: the owner's, and the group's read and search.
const SYSTEMD_KEPT_BITS: u32 = 0o750;

/// Makes the runtime directory `dir` fit for a run (see the module's guarantees).
pub fn runtime_dir(dir: &RuntimeDir) -> Result<Privacy, PrivateError> {
    let path = &dir.path;
    let io_error = |source| PrivateError::Io {
        path: path.clone(),
        source,
    };
    match dir.origin {
        Origin::Fallback => {
            if let Ok(meta) = std::fs::symlink_metadata(path)
                && meta.file_type().is_symlink()
            {
                return Err(PrivateError::Symlink {
                    path: path.clone(),
                    target: std::fs::read_link(path).map_err(io_error)?,
                });
            }
            private_dir(path)
        }
        Origin::Session => private_dir(path),
        Origin::Systemd => {
            let meta = match std::fs::metadata(path) {
                Ok(meta) => meta,
                // Not made by systemd after all (set by hand): made as any other.
                Err(e) if e.kind() == io::ErrorKind::NotFound => return private_dir(path),
                Err(e) => return Err(io_error(e)),
            };
            if !meta.is_dir() {
                return Err(PrivateError::NotADirectory { path: path.clone() });
            }
            let me = effective_uid();
            if meta.uid() != me {
                return Err(PrivateError::Foreign {
                    path: path.clone(),
                    owner: meta.uid(),
                    me,
                });
            }
            let mode = meta.mode() & 0o7777;
            if mode & !SYSTEMD_KEPT_BITS & 0o777 == 0 {
                return Ok(Privacy::Kept);
            }
            let kept = std::fs::Permissions::from_mode(mode & (SYSTEMD_KEPT_BITS | 0o7000));
            std::fs::set_permissions(path, kept).map_err(io_error)?;
            Ok(Privacy::Tightened(1))
        }
    }
}

/// Logs that `dir` was tightened, when it was.
fn report(dir: &Path, privacy: Privacy) {
    if let Privacy::Tightened(entries) = privacy {
        tracing::warn!(
            dir = %dir.display(),
            entries,
            "other users could read or write this directory: made it private to this user"
        );
    }
}

/// Makes the iceoryx2 root `root` and its runtime directory fit for a node (see the module's
/// guarantees).
pub fn prepare_ipc_root(root: &IpcRoot) -> Result<(), PrivateError> {
    report(&root.dir.path, runtime_dir(&root.dir)?);
    report(&root.path, private_dir(&root.path)?);
    Ok(())
}

/// Everything `robrl up` needs private before it writes anything: the umask, the output
/// directory `out`, and this process's runtime directory (the iceoryx2 root in it is made by
/// the first endpoint, [`prepare_ipc_root`]).
pub fn prepare_run(out: &Path) -> Result<(), PrivateError> {
    restrict_umask();
    report(out, private_dir(out)?);
    let dir = RuntimeDir::resolve();
    report(&dir.path, runtime_dir(&dir)?);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mode(path: &Path) -> u32 {
        std::fs::symlink_metadata(path).expect("stat").mode() & 0o777
    }

    #[test]
    fn a_new_directory_and_its_parents_are_private() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let dir = tmp.path().join("a").join("out");
        assert_eq!(private_dir(&dir).expect("created"), Privacy::Created);
        assert_eq!(mode(&dir), 0o700);
        assert_eq!(mode(&tmp.path().join("a")), 0o700);
        assert_eq!(private_dir(&dir).expect("kept"), Privacy::Kept);
    }

    #[test]
    fn a_wide_directory_of_ours_is_tightened_with_its_contents() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let dir = tmp.path().join("out");
        std::fs::create_dir_all(dir.join("priors")).expect("mkdir");
        std::fs::write(dir.join("journal.bin"), b"x").expect("write");
        std::fs::write(dir.join("priors").join("p.prior"), b"x").expect("write");
        std::fs::write(dir.join("private"), b"x").expect("write");
        std::os::unix::fs::symlink("/etc/hostname", dir.join("link")).expect("symlink");
        for (path, m) in [
            (dir.clone(), 0o755),
            (dir.join("priors"), 0o775),
            (dir.join("journal.bin"), 0o644),
            (dir.join("priors").join("p.prior"), 0o666),
            (dir.join("private"), 0o600),
        ] {
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(m)).expect("chmod");
        }
        let before = mode(Path::new("/etc/hostname"));
        assert_eq!(private_dir(&dir).expect("tightened"), Privacy::Tightened(4));
        assert_eq!(mode(&dir), 0o700);
        assert_eq!(mode(&dir.join("priors")), 0o700);
        assert_eq!(mode(&dir.join("journal.bin")), 0o600);
        assert_eq!(mode(&dir.join("priors").join("p.prior")), 0o600);
        assert_eq!(mode(&dir.join("private")), 0o600);
        assert_eq!(
            mode(Path::new("/etc/hostname")),
            before,
            "links are not followed"
        );
    }

    fn dir_of(path: &Path, origin: Origin) -> RuntimeDir {
        RuntimeDir {
            path: path.to_path_buf(),
            origin,
        }
    }

    #[test]
    fn a_systemd_runtime_directory_keeps_its_group_bits_and_loses_any_wider() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let dir = tmp.path().join("robrl");
        std::fs::create_dir(&dir).expect("mkdir");
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o750)).expect("chmod");
        let systemd = dir_of(&dir, Origin::Systemd);
        assert_eq!(runtime_dir(&systemd).expect("kept"), Privacy::Kept);
        assert_eq!(
            mode(&dir),
            0o750,
            "never tightened below what systemd was told"
        );
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700)).expect("chmod");
        assert_eq!(runtime_dir(&systemd).expect("kept"), Privacy::Kept);
        assert_eq!(mode(&dir), 0o700, "never loosened");
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o777)).expect("chmod");
        assert_eq!(
            runtime_dir(&systemd).expect("tightened"),
            Privacy::Tightened(1)
        );
        assert_eq!(mode(&dir), 0o750);
        // Any other runtime directory is the user's alone.
        let session = dir_of(&dir, Origin::Session);
        assert_eq!(
            runtime_dir(&session).expect("tightened"),
            Privacy::Tightened(1)
        );
        assert_eq!(mode(&dir), 0o700);
    }

    #[test]
    fn a_missing_runtime_directory_is_created_private() {
        let tmp = tempfile::tempdir().expect("tempdir");
        for (name, origin) in [
            ("a", Origin::Systemd),
            ("b", Origin::Session),
            ("c", Origin::Fallback),
        ] {
            let dir = tmp.path().join(name);
            assert_eq!(
                runtime_dir(&dir_of(&dir, origin)).expect("made"),
                Privacy::Created
            );
            assert_eq!(mode(&dir), 0o700, "{origin:?}");
        }
    }

    #[test]
    fn a_fallback_runtime_directory_that_is_a_link_is_refused() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let target = tmp.path().join("elsewhere");
        std::fs::create_dir(&target).expect("mkdir");
        let link = tmp.path().join("robrl-1000");
        std::os::unix::fs::symlink(&target, &link).expect("symlink");
        let e = runtime_dir(&dir_of(&link, Origin::Fallback)).expect_err("refused");
        assert_eq!(
            e.to_string(),
            format!(
                "{}: a symbolic link (to {}), not a directory; refusing to use it",
                link.display(),
                target.display()
            )
        );
    }

    #[test]
    fn an_ipc_root_is_made_private_inside_its_runtime_directory() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let dir = tmp.path().join("run");
        std::fs::create_dir(&dir).expect("mkdir");
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o750)).expect("chmod");
        let systemd = dir_of(&dir, Origin::Systemd);
        let root = systemd.ipc_root(effective_uid(), "rb_x_").expect("fits");
        prepare_ipc_root(&root).expect("prepared");
        assert_eq!((mode(&dir), mode(&root.path)), (0o750, 0o700));
    }

    #[test]
    fn a_file_where_the_directory_should_be_is_refused() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let file = tmp.path().join("out");
        std::fs::write(&file, b"x").expect("write");
        let e = private_dir(&file).expect_err("refused");
        assert!(matches!(e, PrivateError::NotADirectory { .. }), "{e}");
        assert_eq!(
            e.to_string(),
            format!("{}: not a directory", file.display())
        );
    }

    #[test]
    fn a_directory_of_another_user_is_refused_naming_path_and_owner() {
        // Only root can give a directory away; elsewhere the path is covered by
        // tests/privacy.rs when it runs as root.
        if effective_uid() != 0 {
            eprintln!("skipped: needs root to make a directory of another user");
            return;
        }
        let tmp = tempfile::tempdir().expect("tempdir");
        let dir = tmp.path().join("squatted");
        std::fs::create_dir(&dir).expect("mkdir");
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o777)).expect("chmod");
        std::os::unix::fs::chown(&dir, Some(65534), Some(65534)).expect("chown");
        let e = private_dir(&dir).expect_err("refused");
        assert_eq!(
            e.to_string(),
            format!(
                "{}: owned by uid 65534, not by this user (uid 0); refusing to use it",
                dir.display()
            )
        );
        assert_eq!(mode(&dir), 0o777, "nothing of it is changed");
    }
}
