//! Orphans of an output directory: actor processes of an earlier `robrl up` on the same `--out`
//! that outlived their supervisor (spawned before actors died with their supervisor, or in the
//! instant between a spawn and the actor's `PR_SET_PDEATHSIG`).
//!
//! A new `robrl up` ends them before it touches the run's files ([`end_orphans`]): an actor
//! process is one whose `/proc/PID/cmdline` reads `<exe> actor <name> ... --config <path> ...`,
//! and it belongs to this output directory when `<path>` (relative paths resolved against the
//! process's cwd) is `<out>/config.toml`. Guarantees:
//! - only processes of this output directory are signalled; an actor whose parent is a live
//!   `robrl up` (another supervisor on the same directory) is not an orphan and is left alone;
//! - the orphans are SIGKILLed and waited for (gone or a zombie) up to [`GONE_WITHIN`], and
//!   their pids are returned, so the caller can log them; the shared memory of other runs is not
//!   this module's business (see `wire::services::remove_stale_runs`).

use std::ffi::OsStr;
use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;

/// How long [`end_orphans`] waits for killed orphans to be gone.
pub const GONE_WITHIN: Duration = Duration::from_secs(5);

/// Why orphans could not be ended.
#[derive(Debug, thiserror::Error)]
pub enum OrphanError {
    /// `/proc` could not be listed.
    #[error("listing /proc")]
    Proc(#[source] std::io::Error),
    /// An orphan could not be killed.
    #[error("SIGKILL to orphaned actor pid {pid}")]
    Kill {
        /// Which.
        pid: i32,
        /// The cause.
        #[source]
        source: nix::Error,
    },
    /// Orphans were still there after [`GONE_WITHIN`].
    #[error("orphaned actor(s) {pids:?} still alive {} s after SIGKILL", GONE_WITHIN.as_secs())]
    Lingering {
        /// Which.
        pids: Vec<i32>,
    },
}

/// The `--config` path of an actor command line (`args` split at NULs), if it is one.
pub fn actor_config(args: &[&[u8]]) -> Option<PathBuf> {
    if args.get(1).copied() != Some(b"actor".as_slice()) {
        return None;
    }
    let at = args.iter().position(|a| *a == b"--config")?;
    args.get(at + 1)
        .map(|p| PathBuf::from(OsStr::from_bytes(p)))
}

/// Whether `args` is a `robrl up` command line (a supervisor).
pub fn is_supervisor(args: &[&[u8]]) -> bool {
    args.get(1).copied() == Some(b"up".as_slice())
}

fn cmdline(pid: i32) -> Option<Vec<u8>> {
    std::fs::read(format!("/proc/{pid}/cmdline")).ok()
}

fn split(cmdline: &[u8]) -> Vec<&[u8]> {
    cmdline
        .split(|&b| b == 0)
        .filter(|a| !a.is_empty())
        .collect()
}

/// The parent pid and the state letter of `pid` (from `/proc/PID/stat`).
fn stat(pid: i32) -> Option<(i32, u8)> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // `pid (comm) state ppid ...`: comm may hold spaces and parentheses, the last ')' ends it.
    let rest = &text[text.rfind(')')? + 1..];
    let mut fields = rest.split_whitespace();
    let state = fields.next()?.bytes().next()?;
    let ppid = fields.next()?.parse().ok()?;
    Some((ppid, state))
}

fn gone(pid: i32) -> bool {
    stat(pid).is_none_or(|(_, state)| state == b'Z' || state == b'X')
}

/// `path` as a process with working directory `cwd` means it, made comparable.
fn resolve(path: &Path, cwd: Option<&Path>) -> Option<PathBuf> {
    let full = match (path.is_absolute(), cwd) {
        (true, _) => path.to_path_buf(),
        (false, Some(cwd)) => cwd.join(path),
        (false, None) => return None,
    };
    let dir = full.parent()?.canonicalize().ok()?;
    Some(dir.join(full.file_name()?))
}

/// The orphaned actors of the run whose resolved config is `config` (`<out>/config.toml`).
pub fn find_orphans(config: &Path) -> Result<Vec<i32>, OrphanError> {
    let Some(want) = resolve(config, std::env::current_dir().ok().as_deref()) else {
        return Ok(Vec::new());
    };
    let me = i32::try_from(std::process::id()).unwrap_or(i32::MAX);
    let mut found = Vec::new();
    for entry in std::fs::read_dir("/proc").map_err(OrphanError::Proc)? {
        let Ok(entry) = entry else { continue };
        let Some(pid) = entry
            .file_name()
            .to_str()
            .and_then(|n| n.parse::<i32>().ok())
        else {
            continue;
        };
        if pid == me || gone(pid) {
            continue;
        }
        let Some(line) = cmdline(pid) else { continue };
        let Some(path) = actor_config(&split(&line)) else {
            continue;
        };
        let cwd = std::fs::read_link(format!("/proc/{pid}/cwd")).ok();
        if resolve(&path, cwd.as_deref()).as_deref() != Some(want.as_path()) {
            continue;
        }
        let supervised = stat(pid).is_some_and(|(ppid, _)| {
            ppid > 1 && !gone(ppid) && cmdline(ppid).is_some_and(|l| is_supervisor(&split(&l)))
        });
        if !supervised {
            found.push(pid);
        }
    }
    found.sort_unstable();
    Ok(found)
}

/// Finds the orphans of `config`'s run, SIGKILLs them and waits until they are gone. Returns
/// their pids (empty: there were none).
pub fn end_orphans(config: &Path) -> Result<Vec<i32>, OrphanError> {
    let orphans = find_orphans(config)?;
    for &pid in &orphans {
        match kill(Pid::from_raw(pid), Signal::SIGKILL) {
            Ok(()) | Err(nix::Error::ESRCH) => {}
            Err(source) => return Err(OrphanError::Kill { pid, source }),
        }
    }
    let until = Instant::now() + GONE_WITHIN;
    loop {
        let left: Vec<i32> = orphans.iter().copied().filter(|&p| !gone(p)).collect();
        if left.is_empty() {
            return Ok(orphans);
        }
        if Instant::now() >= until {
            return Err(OrphanError::Lingering { pids: left });
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn actor_command_lines_name_their_config() {
        type Row = (&'static [&'static str], Option<&'static str>);
        let table: &[Row] = &[
            (
                &[
                    "/usr/bin/robrl",
                    "actor",
                    "learner",
                    "--config",
                    "/o/config.toml",
                ],
                Some("/o/config.toml"),
            ),
            (
                &[
                    "robrl",
                    "actor",
                    "world",
                    "--config",
                    "out/config.toml",
                    "--prefix",
                    "p",
                ],
                Some("out/config.toml"),
            ),
            (&["robrl", "up", "--config", "/o/config.toml"], None),
            (&["robrl", "actor", "learner", "--config"], None),
            (&["robrl", "actor", "learner"], None),
            (&["sleep", "actor"], None),
            (&[], None),
        ];
        for &(args, want) in table {
            let args: Vec<&[u8]> = args.iter().map(|a| a.as_bytes()).collect();
            assert_eq!(actor_config(&args), want.map(PathBuf::from), "{args:?}");
        }
        assert!(is_supervisor(&[b"robrl".as_slice(), b"up".as_slice()]));
        assert!(!is_supervisor(&[b"robrl".as_slice(), b"actor".as_slice()]));
    }

    #[test]
    fn an_actor_of_this_directory_is_ended_and_one_of_another_is_not() {
        use std::os::unix::process::CommandExt;
        let dir = tempfile::tempdir().expect("tempdir");
        let other = tempfile::tempdir().expect("tempdir");
        // `sh actor ...` runs the script `actor` and keeps its argv: `robrl actor learner
        // --config <path>`, as /proc shows it. The script waits in the `read` builtin on a pipe
        // this test holds open: a script that ran a command (`sleep`) would fork, and between
        // that fork and its exec the child shows the same command line, a second "actor".
        std::fs::write(dir.path().join("actor"), "read line\n").expect("writes");
        let spawn = |config: &Path| {
            std::process::Command::new("/bin/sh")
                .arg0("robrl")
                .args(["actor", "learner", "--config"])
                .arg(config)
                .current_dir(dir.path())
                .stdin(std::process::Stdio::piped())
                .spawn()
                .expect("spawns")
        };
        let config = dir.path().join("config.toml");
        let mut mine = spawn(&config);
        let mut theirs = spawn(&other.path().join("config.toml"));
        let pid = |c: &std::process::Child| i32::try_from(c.id()).expect("pid");
        // Until a child has exec'd, /proc shows this test's own command line: wait for theirs.
        for child in [&mine, &theirs] {
            let cmdline = format!("/proc/{}/cmdline", child.id());
            let started = std::time::Instant::now();
            while !std::fs::read(&cmdline).is_ok_and(|c| c.starts_with(b"robrl\0actor")) {
                assert!(started.elapsed() < std::time::Duration::from_secs(10));
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
        }
        // This test, their parent, is not a `robrl up`: both are unsupervised.
        let ended = end_orphans(&config).expect("ends");
        assert_eq!(ended, [pid(&mine)]);
        assert!(gone(pid(&mine)));
        assert!(
            !gone(pid(&theirs)),
            "another directory's actor is left alone"
        );
        assert_eq!(find_orphans(&config).expect("lists"), Vec::<i32>::new());
        let _ = (theirs.kill(), theirs.wait(), mine.wait());
    }
}
