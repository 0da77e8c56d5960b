//! `robrl up` as a service, end to end: systemd's notifications to a fake `NOTIFY_SOCKET`
//! (the sequence, and the watchdog's pings stopping while the supervisor is stopped), and the
//! control endpoint (`robrl status --json`, `robrl stop`, bad requests) of a real run of the
//! small test configuration.

use std::io::{Read, Write};
use std::os::unix::net::{UnixDatagram, UnixStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime};

mod support;
use support::{RUN_LIMIT, assert_success, belief_digest, finish, returns, robrl};

/// A temp dir with a prior cache, configs, output directories and a runtime directory.
struct Setup {
    dir: tempfile::TempDir,
}

impl Setup {
    fn new() -> Self {
        Self {
            dir: tempfile::tempdir().expect("a temp dir"),
        }
    }

    /// The runtime directory every command of the test gets (`$RUNTIME_DIRECTORY`).
    fn runtime_dir(&self) -> PathBuf {
        self.dir.path().join("rt")
    }

    /// A config of `episodes` episodes at 200 simulations (every episode's return differs)
    /// writing into `name`: (config, out).
    fn config(&self, name: &str, episodes: u64) -> (PathBuf, PathBuf) {
        self.config_with(name, episodes, "")
    }

    /// [`Setup::config`] with `extra` TOML tables appended.
    fn config_with(&self, name: &str, episodes: u64, extra: &str) -> (PathBuf, PathBuf) {
        support::otd_run(self.dir.path(), name, episodes, extra)
    }

    fn command(&self) -> Command {
        let mut command = robrl();
        command
            .env("RUNTIME_DIRECTORY", self.runtime_dir())
            .env_remove("NOTIFY_SOCKET")
            .env_remove("WATCHDOG_USEC")
            .env_remove("WATCHDOG_PID");
        command
    }

    fn spawn_up(&self, config: &Path, env: &[(&str, &str)]) -> Child {
        let mut command = self.command();
        command
            .args(["up", "--quiet", "--config"])
            .arg(config)
            .envs(env.iter().copied())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        command.spawn().expect("robrl up starts")
    }

    /// `robrl status --json --out out`: the status, or `None` when nothing answers.
    fn status(&self, out: &Path) -> Option<serde_json::Value> {
        let output = self
            .command()
            .args(["status", "--json", "--out"])
            .arg(out)
            .output()
            .expect("robrl status runs");
        if !output.status.success() {
            return None;
        }
        Some(serde_json::from_slice(&output.stdout).expect("status --json is JSON"))
    }

    /// Polls the status of `out` until `until` holds (or the run ends: `None`).
    fn status_until(
        &self,
        child: &mut Child,
        out: &Path,
        until: impl Fn(&serde_json::Value) -> bool,
    ) -> Option<serde_json::Value> {
        let started = Instant::now();
        while started.elapsed() < RUN_LIMIT {
            if child.try_wait().expect("waitable").is_some() {
                return None;
            }
            if let Some(status) = self.status(out)
                && until(&status)
            {
                return Some(status);
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        None
    }

    /// The one control socket in the runtime directory.
    fn socket(&self) -> PathBuf {
        let sockets: Vec<PathBuf> = std::fs::read_dir(self.runtime_dir())
            .expect("the runtime directory exists")
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "sock"))
            .collect();
        let [socket] = &sockets[..] else {
            panic!("one control socket: {sockets:?}");
        };
        socket.clone()
    }
}

/// Datagrams received on a fake `NOTIFY_SOCKET`, each with when it came.
struct FakeSystemd {
    path: PathBuf,
    received: Arc<Mutex<Vec<(Instant, SystemTime, String)>>>,
}

impl FakeSystemd {
    fn listen(dir: &Path) -> Self {
        let path = dir.join("notify");
        let socket = UnixDatagram::bind(&path).expect("the fake notify socket binds");
        let received = Arc::new(Mutex::new(Vec::new()));
        let sink = Arc::clone(&received);
        std::thread::spawn(move || {
            let mut buf = vec![0; 4096];
            while let Ok(n) = socket.recv(&mut buf) {
                let message = String::from_utf8_lossy(&buf[..n]).into_owned();
                sink.lock().expect("not poisoned").push((
                    Instant::now(),
                    SystemTime::now(),
                    message,
                ));
            }
        });
        Self { path, received }
    }

    fn messages(&self) -> Vec<(Instant, SystemTime, String)> {
        self.received.lock().expect("not poisoned").clone()
    }

    fn pings_between(&self, from: Instant, to: Instant) -> usize {
        self.messages()
            .iter()
            .filter(|(at, _, m)| *at >= from && *at < to && m == "WATCHDOG=1")
            .count()
    }

    /// Waits until a message satisfies `found`, at most `limit`.
    fn wait_for(&self, limit: Duration, found: impl Fn(&str) -> bool) -> bool {
        let started = Instant::now();
        while started.elapsed() < limit {
            if self.messages().iter().any(|(_, _, m)| found(m)) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        false
    }
}

fn signal(pid: u32, signal: &str) {
    let status = Command::new("kill")
        .args([signal, &pid.to_string()])
        .status()
        .expect("kill runs");
    assert!(status.success(), "kill {signal} {pid}");
}

fn text(output: &Output) -> String {
    format!(
        "{}\n{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    )
}

#[test]
fn systemd_hears_starting_ready_episodes_watchdog_and_stopping_last_and_pings_stop_while_stopped() {
    let setup = Setup::new();
    // Long enough to outlast the stop below (the actors go on while the supervisor is
    // stopped): the world in real time at 5x, about 0.25 s a step, mostly idle.
    let (config, out) = setup.config_with(
        "notified",
        3,
        "[world]\nmode = \"realtime\"\ntime_scale = 5.0\n",
    );
    let systemd = FakeSystemd::listen(setup.dir.path());
    let notify = systemd.path.display().to_string();
    // A 1 s watchdog: pings every 0.5 s.
    let mut child = setup.spawn_up(
        &config,
        &[("NOTIFY_SOCKET", &notify), ("WATCHDOG_USEC", "1000000")],
    );
    assert!(
        systemd.wait_for(RUN_LIMIT, |m| m.starts_with("READY=1")),
        "READY=1 came: {:#?}",
        systemd.messages()
    );
    let ready = Instant::now();
    std::thread::sleep(Duration::from_millis(1500));
    // Stopped for 2 s (below the test config's 8 s heartbeat timeout): no ping can come.
    let pid = child.id();
    let stopped = Instant::now();
    let pings_before = systemd.pings_between(ready, stopped);
    signal(pid, "-STOP");
    std::thread::sleep(Duration::from_secs(2));
    let pings_stopped = systemd.pings_between(stopped + Duration::from_millis(200), Instant::now());
    signal(pid, "-CONT");
    let resumed = Instant::now();
    std::thread::sleep(Duration::from_secs(2));
    let pings_after = systemd.pings_between(resumed, Instant::now());
    assert!(
        child.try_wait().expect("waitable").is_none(),
        "the run outlasted the stop (else the pings after it prove nothing)"
    );
    assert!(
        pings_before >= 2,
        "pinged every 0.5 s before: {pings_before}"
    );
    assert_eq!(pings_stopped, 0, "no ping while the supervisor is stopped");
    assert!(
        pings_after >= 2,
        "pings resume after SIGCONT: {pings_after}"
    );

    let output = finish(child);
    assert_success(&output, "robrl up under a fake systemd");
    let messages: Vec<(SystemTime, String)> = systemd
        .messages()
        .into_iter()
        .map(|(_, wall, m)| (wall, m))
        .collect();
    let all: Vec<&str> = messages.iter().map(|(_, m)| m.as_str()).collect();
    let first = all.first().copied().unwrap_or_default();
    assert!(
        first.starts_with("STATUS=preparing the prior: a cached one, or 6 member(s)")
            && first.contains("EXTEND_TIMEOUT_USEC="),
        "a first training is reported: {all:#?}"
    );
    let ready = all
        .iter()
        .position(|m| m.starts_with("READY=1"))
        .expect("READY=1");
    assert!(
        all[..ready]
            .iter()
            .any(|m| m.starts_with("STATUS=prior trained\n")),
        "the training's end is reported: {all:#?}"
    );
    assert_eq!(
        all.iter().filter(|m| m.starts_with("READY=1")).count(),
        1,
        "READY=1 once"
    );
    assert!(
        all[..ready]
            .iter()
            .any(|m| m.starts_with("STATUS=starting: ") && m.contains("EXTEND_TIMEOUT_USEC=")),
        "the actors' start is reported before READY=1: {all:#?}"
    );
    // Every actor had sent its first heartbeat (the event log's `ready`) before READY=1.
    let events = std::fs::read_to_string(out.join("events.jsonl")).expect("the event log");
    let ready_wall = messages[ready].0;
    let up_before: std::collections::BTreeSet<String> = events
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|e| e["kind"] == "ready")
        .filter(|e| {
            e["wall_ns"]
                .as_u64()
                .is_some_and(|ns| SystemTime::UNIX_EPOCH + Duration::from_nanos(ns) <= ready_wall)
        })
        .filter_map(|e| e["actor"].as_str().map(str::to_owned))
        .collect();
    assert_eq!(
        up_before.len(),
        5,
        "all five actors up before READY=1: {up_before:?}"
    );
    let episode_lines = all[ready..]
        .iter()
        .filter(|m| {
            m.starts_with("STATUS=episode ")
                && m.contains("/3 step ")
                && m.ends_with(", 0 restart(s), 0 deadline miss(es)")
        })
        .count();
    assert!(episode_lines >= 2, "the episodes are reported: {all:#?}");
    let pings = all.iter().filter(|m| **m == "WATCHDOG=1").count();
    assert!(pings >= 6, "pinged as the run went: {pings}");
    assert_eq!(
        all.iter().filter(|m| m.starts_with("STOPPING=1")).count(),
        1,
        "STOPPING=1 once: {all:#?}"
    );
    assert!(
        all.last().is_some_and(|m| m.starts_with("STOPPING=1")),
        "STOPPING=1 last: {all:#?}"
    );
}

#[test]
fn status_counts_a_killed_actor_stop_ends_the_run_and_the_same_command_resumes_to_the_same_belief()
{
    let setup = Setup::new();
    // The undisturbed reference.
    let (config, out) = setup.config("reference", 3);
    let reference = finish(setup.spawn_up(&config, &[]));
    assert_success(&reference, "the reference run");
    let expected = returns(&out.join("results.json"));
    let expected_digest = belief_digest(&out.join("results.json")).expect("a digest");
    assert!(setup.status(&out).is_none(), "no status once the run ended");
    let missing = setup
        .command()
        .args(["status", "--out"])
        .arg(&out)
        .output()
        .expect("robrl status runs");
    assert!(!missing.status.success());
    let line = String::from_utf8_lossy(&missing.stderr);
    assert!(
        line.contains(&format!("no robrl up running for {}", out.display()))
            && line.contains("(no socket at "),
        "{line}"
    );

    // A planner killed mid-run: status shows the five actors, then the restart.
    let (config, out) = setup.config("killed", 3);
    let mut child = setup.spawn_up(&config, &[]);
    let status = setup
        .status_until(&mut child, &out, |s| {
            s["ready"] == true && s["episode"].as_u64().is_some()
        })
        .expect("the run becomes ready");
    let actors = status["actors"].as_array().expect("actors");
    let names: Vec<&str> = actors.iter().filter_map(|a| a["name"].as_str()).collect();
    assert_eq!(
        names,
        ["world", "perception", "controller", "planner", "learner"]
    );
    for actor in actors {
        assert_eq!(actor["state"], "up", "{actor}");
        let pid = actor["pid"].as_u64().expect("a pid");
        let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
        let cmdline = String::from_utf8_lossy(&cmdline).replace('\0', " ");
        assert!(
            cmdline.contains(&format!("actor {} ", actor["name"].as_str().unwrap_or("?"))),
            "pid {pid} is the {}: {cmdline}",
            actor["name"]
        );
    }
    assert_eq!(
        status["supervisor"]["pid"].as_u64(),
        Some(u64::from(child.id()))
    );
    assert_eq!(
        status["run"]["out"].as_str(),
        Some(out.to_str().expect("utf-8"))
    );
    let planner = actors[3]["pid"].as_u64().expect("the planner's pid") as u32;
    signal(planner, "-KILL");
    let restarted = setup
        .status_until(&mut child, &out, |s| {
            s["restarts"] == 1
                && s["actors"][3]["state"] == "up"
                && s["actors"][3]["pid"].as_u64() != Some(u64::from(planner))
        })
        .expect("status shows the planner restarted");
    assert_eq!(restarted["actors"][3]["restarts"], 1);
    assert_eq!(restarted["actors"][0]["restarts"], 0);
    let output = finish(child);
    assert_success(&output, "robrl up with a killed planner");
    assert_eq!(returns(&out.join("results.json")), expected);
    assert_eq!(
        belief_digest(&out.join("results.json")),
        Some(expected_digest.clone()),
        "the belief digest of the undisturbed run"
    );

    // Bad requests, then `robrl stop`, then the same command again.
    let (config, out) = setup.config("stopped", 3);
    let mut child = setup.spawn_up(&config, &[]);
    setup
        .status_until(&mut child, &out, |s| s["episode"].as_u64().is_some())
        .expect("the run gets going");
    let socket = setup.socket();
    for bad in [&b"hello\n"[..], &[b'{'; 10_000][..]] {
        let mut stream = UnixStream::connect(&socket).expect("connects");
        stream.write_all(bad).expect("sent");
        let _ = stream.shutdown(std::net::Shutdown::Write);
        let mut reply = String::new();
        stream.read_to_string(&mut reply).expect("a reply");
        let reply: serde_json::Value = serde_json::from_str(&reply).expect("JSON");
        assert_eq!(reply["ok"], false, "{reply}");
    }
    assert!(
        setup.status(&out).is_some(),
        "the supervisor still answers after bad requests"
    );
    let stop = setup
        .command()
        .args(["stop", "--out"])
        .arg(&out)
        .output()
        .expect("robrl stop runs");
    assert_success(&stop, "robrl stop");
    assert!(
        String::from_utf8_lossy(&stop.stdout).contains("stopped after"),
        "{}",
        text(&stop)
    );
    assert!(!socket.exists(), "the socket is gone once stop returns");
    let stopped = finish(child);
    assert_eq!(
        stopped.status.code(),
        Some(0),
        "a requested stop exits 0: {}",
        text(&stopped)
    );
    assert!(
        String::from_utf8_lossy(&stopped.stdout).contains("stopped by request"),
        "{}",
        text(&stopped)
    );
    let again = finish(setup.spawn_up(&config, &[]));
    assert_success(&again, "the same robrl up again");
    assert!(
        String::from_utf8_lossy(&again.stdout).contains("resumed from the journal"),
        "{}",
        text(&again)
    );
    assert_eq!(returns(&out.join("results.json")), expected);
    assert_eq!(
        belief_digest(&out.join("results.json")),
        Some(expected_digest)
    );
}
