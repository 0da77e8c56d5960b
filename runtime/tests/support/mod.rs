//! What the end-to-end tests of `robrl up` share: the binary, the small learning configuration
//! (hidden 16, a 400-sample prior of 150 epochs in a private cache, 48 particles), the matching
//! `robrl experiment` run, and a bounded wait for a run (a stalled run fails its test).
// Each test binary uses its own subset of these helpers.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::time::Duration;

/// The `robrl` binary under test.
pub fn robrl() -> Command {
    Command::new(env!("CARGO_BIN_EXE_robrl"))
}

/// Longest a test run of `robrl up` may take: a stalled run fails its test instead of hanging.
pub const RUN_LIMIT: Duration = Duration::from_secs(120);

/// One small run: what differs between the tests' configurations.
pub struct SmallRun<'a> {
    /// `run.domain`.
    pub domain: &'a str,
    /// `run.truth`, comma-separated.
    pub truth: &'a str,
    /// `run.episodes`.
    pub episodes: u64,
    /// `planner.sims`.
    pub sims: u64,
    /// `run.seed`.
    pub seed: u64,
    /// `run.out` (left to the command line when `None`).
    pub out: Option<&'a Path>,
    /// `learner.prior_cache`.
    pub cache: &'a Path,
    /// TOML tables appended.
    pub extra: &'a str,
}

impl<'a> SmallRun<'a> {
    /// The tests' usual run: OTD truth (0, 2, 1), 64 simulations, seed 3, observations from the
    /// world's ground truth, `episodes` episodes into `out`, the prior cached in `cache`.
    pub fn otd_ground_truth(episodes: u64, out: &'a Path, cache: &'a Path) -> Self {
        Self {
            domain: "otd",
            truth: "0, 2, 1",
            episodes,
            sims: 64,
            seed: 3,
            out: Some(out),
            cache,
            extra: "\n[world]\nobservations = \"ground-truth\"\n",
        }
    }

    /// Writes the configuration to `path`.
    pub fn write(&self, path: &Path) {
        let out = self
            .out
            .map(|out| format!("out = \"{}\"\n", out.display()))
            .unwrap_or_default();
        let text = format!(
            r#"
[run]
domain = "{domain}"
truth = [{truth}]
episodes = {episodes}
seed = {seed}
{out}
[planner]
sims = {sims}
deadline_ms = 4000
exploration = 300.0

[supervisor]
heartbeat_timeout_ms = 8000

[learner]
particles = 48
attempts = 32
prior_cache = "{cache}"

[learner.prior]
epochs = 150
samples = 400
lr = 0.1
hidden = 16
dropout = 0.1
seed = 0
{extra}"#,
            domain = self.domain,
            truth = self.truth,
            episodes = self.episodes,
            seed = self.seed,
            sims = self.sims,
            cache = self.cache.display(),
            extra = self.extra,
        );
        std::fs::write(path, text).expect("config written");
    }
}

/// The returns of `robrl experiment` with the small configuration (seed 3) into `out`, with
/// `extra` arguments.
pub fn experiment(
    run: (&str, &str),
    episodes: u64,
    sims: u64,
    cache: &Path,
    out: &Path,
    extra: &[&str],
) -> Vec<f64> {
    let output = robrl()
        .args(["experiment", "--domain", run.0, "--truth", run.1])
        .args(["--agent", "factored", "--runs", "1", "--seed", "3"])
        .args(["--episodes", &episodes.to_string()])
        .args(["--sims", &sims.to_string(), "--particles", "48"])
        .args(["--attempts", "32", "--exploration", "300"])
        // `robrl up`'s planner (the paper's unless the config says otherwise).
        .args(["--planner", "paper"])
        .args(["--prior-epochs", "150", "--prior-samples", "400"])
        .args([
            "--prior-lr",
            "0.1",
            "--prior-hidden",
            "16",
            "--prior-seed",
            "0",
        ])
        .arg("--prior-cache")
        .arg(cache)
        .arg("--out")
        .arg(out)
        .arg("--quiet")
        .args(extra)
        .output()
        .expect("robrl experiment runs");
    assert_success(&output, "robrl experiment");
    returns(&out.join("results.json"))
}

/// Fails the test with the output of a command that did not succeed.
pub fn assert_success(output: &Output, what: &str) {
    assert!(
        output.status.success(),
        "{what} failed ({:?}):\n{}\n{}",
        output.status,
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
}

/// A JSON file the run wrote (`results.json`, `timings.json`, ...).
pub fn read_json(path: &Path) -> serde_json::Value {
    let text =
        std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{} written: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{} is JSON: {e}", path.display()))
}

/// The per-episode returns of run 0 in a `results.json`.
pub fn returns(results: &Path) -> Vec<f64> {
    read_json(results)["runs"][0]["returns"]
        .as_array()
        .expect("returns")
        .iter()
        .map(|v| v.as_f64().expect("a number"))
        .collect()
}

/// Waits for `child` at most [`RUN_LIMIT`]; a run still going then is stopped (SIGTERM: the
/// supervisor stops its actors) and the test fails with its output.
pub fn finish(child: Child) -> Output {
    let pid = child.id().to_string();
    let (done, finished) = std::sync::mpsc::channel::<()>();
    let watchdog = std::thread::spawn(move || {
        let stalled = matches!(
            finished.recv_timeout(RUN_LIMIT),
            Err(std::sync::mpsc::RecvTimeoutError::Timeout)
        );
        if stalled {
            let _ = Command::new("kill").args(["-TERM", &pid]).status();
        }
        stalled
    });
    let output = child.wait_with_output().expect("robrl up ends");
    drop(done);
    let stalled = watchdog.join().expect("the watchdog ends");
    assert!(
        !stalled,
        "robrl up stalled for {RUN_LIMIT:?}:\n{}\n{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    output
}

/// The pids of the processes whose command line (arguments joined by spaces) contains every
/// one of `needles`.
pub fn pids_with(needles: &[&str]) -> Vec<u32> {
    let mut pids = Vec::new();
    for entry in std::fs::read_dir("/proc").expect("/proc").flatten() {
        let Some(pid) = entry.file_name().to_str().and_then(|p| p.parse().ok()) else {
            continue;
        };
        let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else {
            continue;
        };
        let cmdline = String::from_utf8_lossy(&cmdline).replace('\0', " ");
        if needles.iter().all(|n| cmdline.contains(n)) {
            pids.push(pid);
        }
    }
    pids
}

/// Journaled steps in `out/journal.bin` (a 20-byte header, then records of a 4-byte length, a
/// 4-byte checksum and the payload); a torn last record is not counted.
pub fn journal_records(out: &Path) -> usize {
    let Ok(bytes) = std::fs::read(out.join("journal.bin")) else {
        return 0;
    };
    let (mut at, mut n) = (20, 0);
    while let Some(len) = bytes.get(at..at + 4) {
        let len = u32::from_le_bytes(len.try_into().expect("4 bytes")) as usize;
        if bytes.len() < at + 8 + len {
            break;
        }
        at += 8 + len;
        n += 1;
    }
    n
}

/// The top-level `belief_digest` of a `results.json`, when it has one.
pub fn belief_digest(results: &Path) -> Option<serde_json::Value> {
    read_json(results).get("belief_digest").cloned()
}

/// Whether `pid` is gone or a zombie (a zombie runs nothing; whoever adopted it reaps it).
pub fn gone(pid: u32) -> bool {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return true;
    };
    // `pid (comm) state ...`: comm may hold spaces and parentheses, the last ')' ends it.
    stat.rfind(')')
        .and_then(|at| stat[at + 1..].trim_start().bytes().next())
        .is_none_or(|state| state == b'Z' || state == b'X')
}

/// Live processes (not this one, not zombies) whose command line or environment names `dir`
/// (an argument or a variable's value that is `dir` or a path below it).
pub fn processes_naming(dir: &Path) -> Vec<u32> {
    let dir = dir.display().to_string();
    let below = format!("{dir}/");
    let names = |field: &[u8]| {
        let field = String::from_utf8_lossy(field);
        let value = field.split_once('=').map_or(&*field, |(_, v)| v);
        [&*field, value]
            .iter()
            .any(|s| *s == dir || s.starts_with(&below))
    };
    let me = std::process::id();
    let mut pids = Vec::new();
    for entry in std::fs::read_dir("/proc").expect("/proc lists").flatten() {
        let Some(pid) = entry.file_name().to_str().and_then(|p| p.parse().ok()) else {
            continue;
        };
        if pid == me || gone(pid) {
            continue;
        }
        let read = |file: &str| std::fs::read(entry.path().join(file)).unwrap_or_default();
        let (cmdline, environ) = (read("cmdline"), read("environ"));
        let named = cmdline
            .split(|&b| b == 0)
            .chain(environ.split(|&b| b == 0))
            .any(names);
        if named && !gone(pid) {
            pids.push(pid);
        }
    }
    pids
}

/// Sends signal `name` (`TERM`, `KILL`, ...) to `pid` (a negative `pid`: to its process group).
pub fn send_signal(name: &str, pid: i64) {
    let _ = Command::new("kill")
        .args([&format!("-{name}"), "--", &pid.to_string()])
        .status();
}

/// The journal's bytes, split as its 20-byte header and whole records: the number of whole
/// records and whether they end exactly at the end of the file (no torn or extra bytes).
pub fn journal_shape(out: &Path) -> (usize, bool) {
    let Ok(bytes) = std::fs::read(out.join("journal.bin")) else {
        return (0, false);
    };
    let (mut at, mut n) = (20, 0);
    while let Some(len) = bytes.get(at..at + 4) {
        let len = u32::from_le_bytes(len.try_into().expect("4 bytes")) as usize;
        if bytes.len() < at + 8 + len {
            break;
        }
        at += 8 + len;
        n += 1;
    }
    (n, at == bytes.len())
}

/// The actor processes of the run whose resolved config is `out/config.toml`, with their
/// actor names.
pub fn actors_of(out: &Path) -> Vec<(u32, String)> {
    let config = out.join("config.toml").display().to_string();
    let mut found = Vec::new();
    for entry in std::fs::read_dir("/proc").expect("/proc").flatten() {
        let Some(pid) = entry.file_name().to_str().and_then(|p| p.parse().ok()) else {
            continue;
        };
        let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else {
            continue;
        };
        let args: Vec<String> = String::from_utf8_lossy(&cmdline)
            .split('\0')
            .map(str::to_owned)
            .collect();
        let actor_at = args.iter().position(|a| a == "actor");
        if let (true, Some(i)) = (args.contains(&config), actor_at) {
            found.push((pid, args.get(i + 1).cloned().unwrap_or_default()));
        }
    }
    found
}

/// Whether the tests run as root (mounting a small tmpfs, or acting as another user, needs it).
pub fn is_root() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("Uid:"))
                .map(|l| l.split_whitespace().nth(1) == Some("0"))
        })
        .unwrap_or(false)
}

/// `program` run as the user and group `uid`, without supplementary groups (util-linux
/// `setpriv`; the uid needs no entry in /etc/passwd).
pub fn as_user(uid: u32, program: impl AsRef<std::ffi::OsStr>) -> Command {
    let mut command = Command::new("setpriv");
    command
        .arg(format!("--reuid={uid}"))
        .arg(format!("--regid={uid}"))
        .arg("--clear-groups")
        .arg(program);
    command
}

/// The small OTD (0,2,1) learning run of the recording, live-view and camera tests (2 hundred
/// simulations, seed 3): writes `dir/name.toml` with `extra` appended and returns it with the
/// run's output directory `dir/name`; the prior is cached in `dir/priors`.
pub fn otd_run(dir: &Path, name: &str, episodes: u64, extra: &str) -> (PathBuf, PathBuf) {
    let out = dir.join(name);
    let path = dir.join(format!("{name}.toml"));
    SmallRun {
        domain: "otd",
        truth: "0,2,1",
        episodes,
        sims: 200,
        seed: 3,
        out: Some(&out),
        cache: &dir.join("priors"),
        extra,
    }
    .write(&path);
    (path, out)
}

/// `robrl up --quiet --config CONFIG EXTRA..`, its output piped.
pub fn spawn_up_quiet(config: &Path, extra: &[&str]) -> Child {
    robrl()
        .args(["up", "--quiet", "--config"])
        .arg(config)
        .args(extra)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("robrl up starts")
}
