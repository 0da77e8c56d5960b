//! One `robrl up` run the campaign started, and its ending.
//!
//! Guarantees: the child runs in its own process group with stdin closed and its output in a
//! log file; [`UpChild::stop`] ends it for sure (SIGTERM, so the supervisor stops its actors;
//! after the grace, SIGKILL of its process group and of every actor of the run found in
//! `/proc`), and dropping an `UpChild` does the same, so no process the campaign started
//! outlives it, whether it ends normally, with an error, or on its own SIGINT.

use std::fs::File;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use nix::sys::signal::Signal;

use super::procs::{Run, signal_group, signal_pid};

/// Time the supervisor gets to stop its actors after SIGTERM (5 actors of up to 3 s each).
pub const STOP_GRACE: Duration = Duration::from_secs(20);

/// A running `robrl up`.
#[derive(Debug)]
pub struct UpChild {
    child: Child,
    run: Run,
    status: Option<ExitStatus>,
}

impl UpChild {
    /// Starts `exe up --quiet --config <config> --out <out> <args>`, output to `log`.
    pub fn spawn(
        exe: &Path,
        config: &Path,
        out: &Path,
        args: &[String],
        log: &Path,
    ) -> std::io::Result<UpChild> {
        let file = File::create(log)?;
        let child = Command::new(exe)
            .args(["up", "--quiet", "--config"])
            .arg(config)
            .arg("--out")
            .arg(out)
            .args(args)
            .stdin(Stdio::null())
            .stdout(file.try_clone()?)
            .stderr(file)
            .process_group(0)
            .spawn()?;
        Ok(UpChild {
            child,
            run: Run::new(out.join("config.toml")),
            status: None,
        })
    }

    /// The run's actors.
    pub fn run(&self) -> &Run {
        &self.run
    }

    /// Its exit status, once it exited.
    pub fn exited(&mut self) -> Option<ExitStatus> {
        if self.status.is_none() {
            self.status = self.child.try_wait().ok().flatten();
        }
        self.status
    }

    /// Stops it (see the module doc); its exit status (`None` if it could not be reaped).
    pub fn stop(&mut self) -> Option<ExitStatus> {
        if self.exited().is_none() {
            signal_pid(self.child.id(), Signal::SIGTERM);
            let deadline = Instant::now() + STOP_GRACE;
            while self.exited().is_none() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        if self.exited().is_none() {
            signal_group(self.child.id(), Signal::SIGKILL);
            self.status = self.child.wait().ok();
        }
        // Actors live in their own process groups: whatever the supervisor left goes too.
        let stopped = self.run.kill_all();
        if stopped > 0 {
            tracing::warn!(actors = stopped, "killed actors left after robrl up ended");
        }
        self.status
    }
}

impl Drop for UpChild {
    fn drop(&mut self) {
        self.stop();
    }
}

/// The last `lines` lines of a log file (for error messages).
pub fn log_tail(log: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}

/// `<out>/<name>.log`.
pub fn log_path(out: &Path, name: &str) -> PathBuf {
    out.join(format!("{name}.log"))
}
