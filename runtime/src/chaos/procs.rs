//! The actor processes of one run, found from outside through `/proc`, and the signals sent to
//! them.
//!
//! Guarantees: a process belongs to a run only if its argv is exactly the supervisor's actor
//! command, `<exe> actor <name> --config <config> ...`, with `<config>` byte-equal to the run's
//! resolved config path (`<out>/config.toml`): runs on other output directories, `robrl up`
//! itself and this campaign never match. A pid is re-checked against its command line right
//! before it is signalled, so a recycled pid is never hit.

use std::ffi::OsStr;
use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};

use nix::sys::signal::{Signal, kill, killpg};
use nix::unistd::Pid;

/// One actor process of the run.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ActorProc {
    /// Its pid.
    pub pid: i32,
    /// Its actor name (`learner`, ...).
    pub role: String,
}

/// The actor name of a process whose NUL-separated `cmdline` is an actor of the run whose
/// resolved config is `config`.
pub fn actor_role(cmdline: &[u8], config: &Path) -> Option<String> {
    let argv: Vec<&[u8]> = cmdline
        .strip_suffix(b"\0")
        .unwrap_or(cmdline)
        .split(|&b| b == 0)
        .collect();
    if argv.get(1) != Some(&b"actor".as_slice()) {
        return None;
    }
    let name = std::str::from_utf8(argv.get(2)?).ok()?;
    let config_at = argv.iter().position(|a| *a == b"--config")?;
    let given = argv.get(config_at + 1)?;
    (*given == config.as_os_str().as_bytes()).then(|| name.to_owned())
}

/// The run's actor processes, by pid.
#[derive(Clone, Debug)]
pub struct Run {
    config: PathBuf,
}

impl Run {
    /// The run whose actors read `config`.
    pub fn new(config: PathBuf) -> Self {
        Self { config }
    }

    /// Every actor process of the run now alive (zombies included until reaped).
    pub fn scan(&self) -> Vec<ActorProc> {
        let Ok(entries) = std::fs::read_dir("/proc") else {
            return Vec::new();
        };
        let mut found = Vec::new();
        for entry in entries.flatten() {
            let Some(pid) = entry
                .file_name()
                .to_str()
                .and_then(|p| p.parse::<i32>().ok())
            else {
                continue;
            };
            if let Some(role) = self.role_of(pid) {
                found.push(ActorProc { pid, role });
            }
        }
        found.sort_by_key(|p| p.pid);
        found
    }

    /// The actor name of `pid` if it is (still) an actor of this run.
    pub fn role_of(&self, pid: i32) -> Option<String> {
        let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
        actor_role(&cmdline, &self.config)
    }

    /// Sends `signal` to `pid` if it is still the run's `role`; whether it was sent.
    pub fn signal(&self, pid: i32, role: &str, signal: Signal) -> bool {
        self.role_of(pid).as_deref() == Some(role) && kill(Pid::from_raw(pid), signal).is_ok()
    }

    /// SIGKILLs every actor of the run still alive; how many.
    pub fn kill_all(&self) -> usize {
        self.scan()
            .iter()
            .filter(|p| self.signal(p.pid, &p.role, Signal::SIGKILL))
            .count()
    }

    /// The config path actors of this run are matched on.
    pub fn config(&self) -> &OsStr {
        self.config.as_os_str()
    }
}

/// Sends `signal` to the process group led by `pid` (the campaign's own child).
pub fn signal_group(pid: u32, signal: Signal) -> bool {
    i32::try_from(pid).is_ok_and(|pid| killpg(Pid::from_raw(pid), signal).is_ok())
}

/// Sends `signal` to `pid` (the campaign's own child).
pub fn signal_pid(pid: u32, signal: Signal) -> bool {
    i32::try_from(pid).is_ok_and(|pid| kill(Pid::from_raw(pid), signal).is_ok())
}

#[cfg(test)]
mod tests {
    use super::*;

    const CONFIG: &str = "/tmp/c/chaos/config.toml";

    fn argv(args: &[&str]) -> Vec<u8> {
        let mut bytes = Vec::new();
        for a in args {
            bytes.extend_from_slice(a.as_bytes());
            bytes.push(0);
        }
        bytes
    }

    #[test]
    fn the_runs_actor_commands_match_with_their_role() {
        let line = argv(&[
            "/x/robrl", "actor", "learner", "--config", CONFIG, "--prefix", "up-1-2-3",
        ]);
        assert_eq!(
            actor_role(&line, Path::new(CONFIG)),
            Some("learner".to_owned())
        );
        // No trailing NUL (a process that rewrote its argv) is read the same.
        let trimmed = &line[..line.len() - 1];
        assert_eq!(
            actor_role(trimmed, Path::new(CONFIG)),
            Some("learner".to_owned())
        );
    }

    #[test]
    fn other_runs_and_other_commands_never_match() {
        let config = Path::new(CONFIG);
        let other_run = argv(&[
            "robrl",
            "actor",
            "planner",
            "--config",
            "/tmp/d/config.toml",
        ]);
        let prefix_of_path = argv(&[
            "robrl",
            "actor",
            "planner",
            "--config",
            "/tmp/c/chaos/config.toml.bak",
        ]);
        let up = argv(&["robrl", "up", "--config", CONFIG]);
        let chaos = argv(&["robrl", "chaos", "--kills", "3", "--config", CONFIG]);
        let shell = argv(&[
            "sh",
            "-c",
            "robrl actor learner --config /tmp/c/chaos/config.toml",
        ]);
        let no_config = argv(&["robrl", "actor", "learner"]);
        for line in [
            other_run,
            prefix_of_path,
            up,
            chaos,
            shell,
            no_config,
            Vec::new(),
        ] {
            assert_eq!(actor_role(&line, config), None, "{line:?}");
        }
    }

    #[test]
    fn a_scan_finds_no_actor_of_a_run_that_does_not_exist() {
        let run = Run::new(PathBuf::from("/nonexistent/robrl-chaos-test/config.toml"));
        assert!(run.scan().is_empty());
        assert_eq!(run.role_of(std::process::id() as i32), None);
        assert!(!run.signal(std::process::id() as i32, "learner", Signal::SIGCONT));
    }
}
