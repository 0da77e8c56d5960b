//! The runtime directory of this user's (or this service's) runs: where the files that live
//! only while a run lives go (the supervisor's control socket; the iceoryx2 root).
//!
//! Guarantees:
//! - One rule, in one place, resolves it ([`RuntimeDir::resolve_from`], a pure function of the
//!   environment and the uid): systemd's `$RUNTIME_DIRECTORY` (`RuntimeDirectory=robrl` in the
//!   unit: `/run/robrl`, owned by the service's user), else `$XDG_RUNTIME_DIR/robrl` (a login
//!   session's own directory), else `/tmp/robrl-<uid>`. Runs of different users, and root's runs
//!   beside the service's, never share it.
//! - The path of a run's control socket is a function of the run's output directory
//!   ([`RuntimeDir::control_socket`]), so `robrl status` finds a run from its output directory
//!   and two runs of one user on different output directories never share a socket.
//! - The iceoryx2 root of a run is `<runtime dir>/iox2/` ([`RuntimeDir::ipc_root`]) when every
//!   Unix socket iceoryx2 may create there for the run's file prefix fits a socket address
//!   ([`longest_socket_path`] <= [`SOCKET_PATH_MAX`]); else `/tmp/robrl-<uid>/iox2/`, with the
//!   reason ([`IpcRoot::fallback`]) for the caller to log; when that does not fit either, an
//!   error naming the path and the lengths. The choice is a pure function of the runtime
//!   directory, the uid and the prefix, so every process of a run makes the same one.

use std::path::{Path, PathBuf};

/// The environment variable systemd sets to the unit's `RuntimeDirectory=` (colon-separated when
/// the unit names several; the first is ours).
pub const SYSTEMD_RUNTIME_DIRECTORY: &str = "RUNTIME_DIRECTORY";
/// A login session's runtime directory.
pub const XDG_RUNTIME_DIR: &str = "XDG_RUNTIME_DIR";
/// Where the runtime directories of users without one go: `/tmp/robrl-<uid>`.
pub const FALLBACK_BASE: &str = "/tmp/robrl-";

/// The directory of the iceoryx2 root inside a runtime directory.
pub const IPC_SUBDIR: &str = "iox2";

/// Longest Unix socket path iceoryx2 can bind, in bytes (`sun_path` holds 108 with the
/// terminating NUL).
pub const SOCKET_PATH_MAX: usize = 107;

/// Longest name iceoryx2 0.10 gives an event socket after the file prefix: a listener id (a
/// `u128` in decimal, up to 39 digits) and the suffix `.trigger`.
pub const SOCKET_NAME_MAX: usize = 39 + ".trigger".len();

/// The longest path of an event socket iceoryx2 may create under `root` (with its trailing
/// `/`) for the file prefix `file_prefix`.
pub fn longest_socket_path(root: &Path, file_prefix: &str) -> usize {
    root.as_os_str().len() + file_prefix.len() + SOCKET_NAME_MAX
}

/// Where a runtime directory came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Origin {
    /// `$RUNTIME_DIRECTORY`: the systemd unit's.
    Systemd,
    /// `$XDG_RUNTIME_DIR/robrl`.
    Session,
    /// `/tmp/robrl-<uid>`.
    Fallback,
}

/// A resolved runtime directory (not created by resolving it).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RuntimeDir {
    /// The directory.
    pub path: PathBuf,
    /// Which rule gave it.
    pub origin: Origin,
}

impl RuntimeDir {
    /// The runtime directory of this process: [`Self::resolve_from`] its environment and
    /// effective uid.
    pub fn resolve() -> Self {
        Self::resolve_from(
            |name| std::env::var_os(name),
            nix::unistd::geteuid().as_raw(),
        )
    }

    /// The runtime directory given the environment `var` and the effective `uid` (see the
    /// module's guarantees). Empty or relative values are ignored, as systemd and the XDG
    /// specification say they must be.
    pub fn resolve_from(var: impl Fn(&str) -> Option<std::ffi::OsString>, uid: u32) -> Self {
        let absolute = |value: Option<std::ffi::OsString>| {
            value.map(PathBuf::from).filter(|p| p.is_absolute())
        };
        let systemd = var(SYSTEMD_RUNTIME_DIRECTORY).and_then(|v| {
            let first = v.to_string_lossy().split(':').next().map(str::to_owned);
            absolute(first.map(Into::into))
        });
        if let Some(path) = systemd {
            return Self {
                path,
                origin: Origin::Systemd,
            };
        }
        if let Some(path) = absolute(var(XDG_RUNTIME_DIR)) {
            return Self {
                path: path.join("robrl"),
                origin: Origin::Session,
            };
        }
        Self::fallback(uid)
    }

    /// The control socket of the run whose output directory is `out` (made absolute by the
    /// caller; see [`control_key`]).
    pub fn control_socket(&self, out: &Path) -> PathBuf {
        self.path.join(format!("control-{}.sock", control_key(out)))
    }
}

impl RuntimeDir {
    /// The fallback runtime directory of `uid`: `/tmp/robrl-<uid>` (also the last rule of
    /// [`Self::resolve_from`]).
    pub fn fallback(uid: u32) -> Self {
        Self {
            path: format!("{FALLBACK_BASE}{uid}").into(),
            origin: Origin::Fallback,
        }
    }

    /// `<this directory>/iox2/` (with the trailing `/` iceoryx2's root path wants).
    pub fn ipc_dir(&self) -> PathBuf {
        let mut root = self.path.join(IPC_SUBDIR).into_os_string();
        root.push("/");
        root.into()
    }

    /// The iceoryx2 root of a run of `uid` whose iceoryx2 file prefix is `file_prefix` (see the
    /// module's guarantees).
    pub fn ipc_root(&self, uid: u32, file_prefix: &str) -> Result<IpcRoot, RootTooLong> {
        let fits = |dir: &RuntimeDir| {
            let root = dir.ipc_dir();
            let longest = longest_socket_path(&root, file_prefix);
            (longest <= SOCKET_PATH_MAX, root, longest)
        };
        let (ok, path, longest) = fits(self);
        if ok {
            return Ok(IpcRoot {
                path,
                dir: self.clone(),
                fallback: None,
            });
        }
        let fallback = Self::fallback(uid);
        let (fallback_ok, fallback_path, fallback_longest) = fits(&fallback);
        if fallback_ok {
            return Ok(IpcRoot {
                path: fallback_path,
                dir: fallback,
                fallback: Some(RootTooLong {
                    root: path,
                    file_prefix: file_prefix.to_owned(),
                    longest,
                }),
            });
        }
        Err(RootTooLong {
            root: fallback_path,
            file_prefix: file_prefix.to_owned(),
            longest: fallback_longest,
        })
    }
}

/// The iceoryx2 root of a run ([`RuntimeDir::ipc_root`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct IpcRoot {
    /// The root, with a trailing `/`.
    pub path: PathBuf,
    /// The runtime directory it is in (whose mode rule applies to the root's parent).
    pub dir: RuntimeDir,
    /// Set when the runtime directory's own root was too long and `/tmp/robrl-<uid>/iox2/` is
    /// used instead: why.
    pub fallback: Option<RootTooLong>,
}

/// An iceoryx2 root too long for the event sockets of a run.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error(
    "iceoryx2 root {}: its event sockets for the file prefix {file_prefix:?} may need {longest} bytes, over the {SOCKET_PATH_MAX} a Unix socket path allows",
    root.display()
)]
pub struct RootTooLong {
    /// The root.
    pub root: PathBuf,
    /// The run's file prefix.
    pub file_prefix: String,
    /// The longest socket path it would need.
    pub longest: usize,
}

/// A short key of an output directory for file names (16 hex digits of FNV-1a over its path:
/// stable across processes and releases, unlike `std`'s hasher).
pub fn control_key(out: &Path) -> String {
    use std::os::unix::ffi::OsStrExt;
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for byte in out.as_os_str().as_bytes() {
        hash ^= u64::from(*byte);
        hash = hash.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{hash:016x}")
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<std::ffi::OsString> {
        let map: BTreeMap<String, String> = pairs
            .iter()
            .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
            .collect();
        move |name| map.get(name).map(Into::into)
    }

    #[test]
    fn systemd_wins_then_the_session_then_a_per_uid_fallback() {
        let both = env(&[
            (SYSTEMD_RUNTIME_DIRECTORY, "/run/robrl:/run/other"),
            (XDG_RUNTIME_DIR, "/run/user/1000"),
        ]);
        let dir = RuntimeDir::resolve_from(both, 1000);
        assert_eq!(
            (dir.path, dir.origin),
            ("/run/robrl".into(), Origin::Systemd)
        );
        let session = RuntimeDir::resolve_from(env(&[(XDG_RUNTIME_DIR, "/run/user/1000")]), 7);
        assert_eq!(
            (session.path, session.origin),
            ("/run/user/1000/robrl".into(), Origin::Session)
        );
        let none = RuntimeDir::resolve_from(env(&[]), 0);
        assert_eq!(
            (none.path, none.origin),
            ("/tmp/robrl-0".into(), Origin::Fallback)
        );
    }

    #[test]
    fn empty_or_relative_values_are_ignored() {
        let bad = env(&[
            (SYSTEMD_RUNTIME_DIRECTORY, ""),
            (XDG_RUNTIME_DIR, "run/user"),
        ]);
        assert_eq!(RuntimeDir::resolve_from(bad, 42).origin, Origin::Fallback);
    }

    #[test]
    fn the_ipc_root_is_under_the_runtime_directory_when_its_sockets_fit() {
        let systemd =
            RuntimeDir::resolve_from(env(&[(SYSTEMD_RUNTIME_DIRECTORY, "/run/robrl")]), 998);
        let prefix = "rb_up-4194303-u998-0-0badf00d_";
        let root = systemd.ipc_root(998, prefix).expect("fits");
        assert_eq!(root.path, PathBuf::from("/run/robrl/iox2/"));
        assert_eq!((root.dir, root.fallback), (systemd, None));
        // "/run/robrl/iox2/", the prefix and the longest socket name.
        assert_eq!(longest_socket_path(&root.path, prefix), 16 + 30 + 47);
    }

    #[test]
    fn a_runtime_directory_too_long_for_sockets_falls_back_with_the_reason() {
        let long = format!("/run/user/1000/{}", "d".repeat(40));
        let session = RuntimeDir::resolve_from(env(&[(XDG_RUNTIME_DIR, &long)]), 1000);
        let prefix = "rb_up-12345-u1000-0-0badf00d_";
        let root = session.ipc_root(1000, prefix).expect("the fallback fits");
        assert_eq!(root.path, PathBuf::from("/tmp/robrl-1000/iox2/"));
        assert_eq!(root.dir, RuntimeDir::fallback(1000));
        let reason = root.fallback.expect("a reason");
        assert_eq!(reason.root, PathBuf::from(format!("{long}/robrl/iox2/")));
        assert_eq!(
            reason.longest,
            long.len() + "/robrl/iox2/".len() + prefix.len() + 47
        );
        assert!(reason.longest > SOCKET_PATH_MAX);
    }

    #[test]
    fn a_prefix_too_long_even_for_the_fallback_is_an_error_naming_the_root() {
        let prefix = format!("rb_{}_", "p".repeat(48));
        let e = RuntimeDir::fallback(7)
            .ipc_root(7, &prefix)
            .expect_err("too long");
        assert_eq!(
            e.to_string(),
            format!(
                "iceoryx2 root /tmp/robrl-7/iox2/: its event sockets for the file prefix {prefix:?} may need 117 bytes, over the 107 a Unix socket path allows"
            )
        );
    }

    #[test]
    fn control_sockets_differ_per_output_directory_and_are_stable() {
        let dir = RuntimeDir::resolve_from(env(&[]), 5);
        let a = dir.control_socket(Path::new("/var/lib/robrl/out"));
        let b = dir.control_socket(Path::new("/var/lib/robrl/out2"));
        assert_ne!(a, b);
        assert_eq!(a, dir.control_socket(Path::new("/var/lib/robrl/out")));
        assert_eq!(control_key(Path::new("")), "cbf29ce484222325");
    }
}
