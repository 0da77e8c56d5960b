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

use std::path::{Path, PathBuf};

/// The environment variable systemd sets to the unit's `RuntimeDirectory=` (colon-separated when
/// the unit names several; the first is ours).
pub const SYSTEMD_RUNTIME_DIRECTORY: &str = "RUNTIME_DIRECTORY";
/// A login session's runtime directory.
pub const XDG_RUNTIME_DIR: &str = "XDG_RUNTIME_DIR";
/// Where the runtime directories of users without one go: `/tmp/robrl-<uid>`.
pub const FALLBACK_BASE: &str = "/tmp/robrl-";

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
        Self {
            path: format!("{FALLBACK_BASE}{uid}").into(),
            origin: Origin::Fallback,
        }
    }

    /// The control socket of the run whose output directory is `out` (made absolute by the
    /// caller; see [`control_key`]).
    pub fn control_socket(&self, out: &Path) -> PathBuf {
        self.path.join(format!("control-{}.sock", control_key(out)))
    }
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
    fn control_sockets_differ_per_output_directory_and_are_stable() {
        let dir = RuntimeDir::resolve_from(env(&[]), 5);
        let a = dir.control_socket(Path::new("/var/lib/robrl/out"));
        let b = dir.control_socket(Path::new("/var/lib/robrl/out2"));
        assert_ne!(a, b);
        assert_eq!(a, dir.control_socket(Path::new("/var/lib/robrl/out")));
        assert_eq!(control_key(Path::new("")), "cbf29ce484222325");
    }
}
