//! The supervisor's event log: every [`Record`] as one JSON line in `<run.out>/events.jsonl`,
//! stamped with the wall clock, for operators and tools outside the process (`robrl chaos`
//! measures recovery from it: a kill to the replacement's first heartbeat, [`Record::Ready`]).
//!
//! Guarantees:
//! - One line per record, written whole with one `write` on a file opened for appending, so
//!   a reader never sees half a line from a live supervisor (a torn last line after a crash is
//!   skipped by [`read`]).
//! - The log never stops the run: a write that fails (full disk, removed directory) is
//!   reported once on the console and the log goes quiet; the records still reach the
//!   wrapped observer.
//! - Bounded: past [`ROTATE_BYTES`] the file is renamed to `events.jsonl.1` (replacing the
//!   one before) and a new one begins, so a robot's whole life keeps at most twice that.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use super::observe::{Observer, Record};

/// The event log's file name in `run.out`.
pub const EVENTS: &str = "events.jsonl";
/// Size past which the log starts a new file.
pub const ROTATE_BYTES: u64 = 8 << 20;

/// One line of the log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Wall clock, nanoseconds since the Unix epoch.
    pub wall_ns: u64,
    /// Time since the supervisor started, in milliseconds.
    pub t_ms: f64,
    /// What happened: `spawned`, `ready`, `exited`, `heartbeat_missed`, `no_progress`,
    /// `restart_scheduled`, `spawn_failed`, `before_respawn`, `hook_failed`, `stopping`,
    /// `terminating`, `killing`, `escalated`, `episode_done`, `finished`.
    pub kind: String,
    /// The actor concerned, if one is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actor: Option<String>,
    /// Its process, if known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pid: Option<u32>,
    /// The rest, in words.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub detail: String,
}

impl Event {
    /// The line of `record`, `at` the supervisor's time, `wall` the wall clock.
    pub fn of(at: Duration, wall: SystemTime, record: &Record) -> Self {
        let (kind, actor, pid, detail) = describe(record);
        Self {
            wall_ns: wall
                .duration_since(UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos() as u64),
            t_ms: at.as_secs_f64() * 1e3,
            kind: kind.to_owned(),
            actor: actor.map(|a| a.name().to_owned()),
            pid,
            detail,
        }
    }
}

/// (kind, actor, pid, detail) of a record.
fn describe(
    record: &Record,
) -> (
    &'static str,
    Option<crate::wire::Actor>,
    Option<u32>,
    String,
) {
    match record {
        Record::Spawned { actor, pid } => ("spawned", Some(*actor), *pid, String::new()),
        Record::Ready { actor, pid, after } => (
            "ready",
            Some(*actor),
            Some(*pid),
            format!("{} ms after its spawn", after.as_millis()),
        ),
        Record::SpawnFailed { actor, error } => ("spawn_failed", Some(*actor), None, error.clone()),
        Record::Exited { actor, exit, .. } => ("exited", Some(*actor), None, exit.to_string()),
        Record::HeartbeatMissed { actor, pid } => {
            ("heartbeat_missed", Some(*actor), Some(*pid), String::new())
        }
        Record::NoProgress { actor, stall } => (
            "no_progress",
            Some(*actor),
            None,
            format!("silent for {} ms", stall.silent.as_millis()),
        ),
        Record::RestartScheduled { actor, after } => (
            "restart_scheduled",
            Some(*actor),
            None,
            format!("after {} ms", after.as_millis()),
        ),
        Record::BeforeRespawn { actor } => ("before_respawn", Some(*actor), None, String::new()),
        Record::HookFailed { actor, error } => ("hook_failed", Some(*actor), None, error.clone()),
        Record::Stopping { order } => {
            let order: Vec<&str> = order.iter().map(|a| a.name()).collect();
            ("stopping", None, None, order.join(","))
        }
        Record::Terminating { actor } => ("terminating", Some(*actor), None, String::new()),
        Record::Killing { actor } => ("killing", Some(*actor), None, String::new()),
        Record::Escalated { reason } => ("escalated", None, None, reason.to_string()),
        Record::EpisodeDone { status, restarts } => (
            "episode_done",
            None,
            None,
            format!(
                "episode {} return {} steps {} restarts {restarts}",
                status.episode, status.ret, status.steps
            ),
        ),
        Record::Finished { outcome } => ("finished", None, None, format!("{outcome:?}")),
    }
}

/// An observer that logs every record to the event log, then hands it to `inner`.
pub struct EventLog<O> {
    path: PathBuf,
    /// A write failed: the log is quiet from then on.
    quiet: bool,
    file: Option<File>,
    written: u64,
    rotate_at: u64,
    inner: O,
}

impl<O: Observer> EventLog<O> {
    /// Logs to `<dir>/events.jsonl` (created on the first record), passing records on to
    /// `inner`.
    pub fn new(dir: &Path, inner: O) -> Self {
        Self {
            path: dir.join(EVENTS),
            quiet: false,
            file: None,
            written: 0,
            rotate_at: ROTATE_BYTES,
            inner,
        }
    }

    /// Starts a new file past `bytes` instead of [`ROTATE_BYTES`].
    pub fn rotating_at(mut self, bytes: u64) -> Self {
        self.rotate_at = bytes;
        self
    }

    fn write(&mut self, line: &[u8]) -> std::io::Result<()> {
        if self.file.is_none() {
            let file = OpenOptions::new()
                .create(true)
                .append(true)
                .open(&self.path)?;
            self.written = file.metadata()?.len();
            self.file = Some(file);
        }
        if self.written > 0 && self.written + line.len() as u64 > self.rotate_at {
            self.file = None;
            std::fs::rename(&self.path, self.path.with_extension("jsonl.1"))?;
            return self.write(line);
        }
        if let Some(file) = &mut self.file {
            file.write_all(line)?;
            self.written += line.len() as u64;
        }
        Ok(())
    }
}

impl<O: Observer> Observer for EventLog<O> {
    fn record(&mut self, at: Duration, record: &Record) {
        if !self.quiet {
            let event = Event::of(at, SystemTime::now(), record);
            let line = serde_json::to_vec(&event).map(|mut l| {
                l.push(b'\n');
                l
            });
            let written = match line {
                Ok(line) => self.write(&line),
                Err(e) => Err(std::io::Error::other(e)),
            };
            if let Err(error) = written {
                tracing::warn!(path = %self.path.display(), %error, "event log stopped");
                self.quiet = true;
                self.file = None;
            }
        }
        self.inner.record(at, record);
    }
}

/// The events of the log at `path` (its complete lines; a torn or foreign line is skipped).
pub fn read(path: &Path) -> std::io::Result<Vec<Event>> {
    let text = std::fs::read(path)?;
    Ok(text
        .split(|&b| b == b'\n')
        .filter_map(|line| serde_json::from_slice(line).ok())
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::supervisor::policy::Exit;
    use crate::wire::Actor;

    struct Nothing;
    impl Observer for Nothing {
        fn record(&mut self, _: Duration, _: &Record) {}
    }

    #[test]
    fn every_record_is_one_line_read_back_and_a_torn_tail_is_skipped() {
        let dir = tempfile::tempdir().expect("a temp dir");
        let mut log = EventLog::new(dir.path(), Nothing);
        log.record(
            Duration::from_millis(5),
            &Record::Spawned {
                actor: Actor::Learner,
                pid: Some(42),
            },
        );
        log.record(
            Duration::from_millis(90),
            &Record::Ready {
                actor: Actor::Learner,
                pid: 42,
                after: Duration::from_millis(85),
            },
        );
        log.record(
            Duration::from_millis(99),
            &Record::Exited {
                actor: Actor::Learner,
                exit: Exit::Signal(9),
                error: None,
            },
        );
        let path = dir.path().join(EVENTS);
        let mut file = OpenOptions::new().append(true).open(&path).expect("opens");
        file.write_all(b"{\"wall_ns\":1,\"t_ms\"")
            .expect("torn line");
        let events = read(&path).expect("reads");
        let kinds: Vec<(&str, Option<u32>)> =
            events.iter().map(|e| (e.kind.as_str(), e.pid)).collect();
        assert_eq!(
            kinds,
            [("spawned", Some(42)), ("ready", Some(42)), ("exited", None)]
        );
        assert_eq!(events[1].actor.as_deref(), Some("learner"));
        assert_eq!(events[1].detail, "85 ms after its spawn");
        assert_eq!(events[2].detail, "signal 9");
        assert!(events[0].wall_ns > 0 && events[0].wall_ns <= events[2].wall_ns);
    }

    #[test]
    fn a_full_log_moves_to_its_one_older_generation_and_begins_again() {
        let dir = tempfile::tempdir().expect("a temp dir");
        let mut log = EventLog::new(dir.path(), Nothing).rotating_at(300);
        for pid in 0..10 {
            log.record(
                Duration::ZERO,
                &Record::Spawned {
                    actor: Actor::World,
                    pid: Some(pid),
                },
            );
        }
        let path = dir.path().join(EVENTS);
        let newest = read(&path).expect("reads");
        let older = read(&path.with_extension("jsonl.1")).expect("reads the older one");
        assert!(std::fs::metadata(&path).expect("exists").len() <= 300);
        let pids: Vec<u32> = older.iter().chain(&newest).filter_map(|e| e.pid).collect();
        assert_eq!(
            pids.last(),
            Some(&9),
            "the newest record is in the new file"
        );
        assert!(pids.windows(2).all(|w| w[1] == w[0] + 1), "{pids:?}");
    }

    #[test]
    fn a_log_that_cannot_be_written_goes_quiet_and_the_records_still_pass_on() {
        struct Count(u32);
        impl Observer for Count {
            fn record(&mut self, _: Duration, _: &Record) {
                self.0 += 1;
            }
        }
        let mut log = EventLog::new(Path::new("/nonexistent/robrl"), Count(0));
        for _ in 0..3 {
            log.record(
                Duration::ZERO,
                &Record::BeforeRespawn {
                    actor: Actor::World,
                },
            );
        }
        assert_eq!(log.inner.0, 3);
        assert!(log.quiet, "the log went quiet");
    }
}
