//! The machinery of `tests/restarts.rs`: seeded moments, the blows (SIGKILL, SIGTERM, SIGTERM
//! then SIGKILL, a reboot-like loss of the whole service and of its shared memory), one start
//! of `robrl up` interrupted at its moment, and a campaign of starts of the same command with
//! the checks that hold after every start (no process of the output directory left, the shared
//! memory of a live process kept) and at its end (the leftovers of dead runs removed).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use robrl_domains::Pomdp;
use robrl_runtime::config::{Config, Overrides};
use robrl_runtime::domain::World;

use crate::support::{
    RUN_LIMIT, SmallRun, assert_success, belief_digest, finish, gone, journal_records,
    processes_naming, returns, robrl,
};

/// How long an interrupted `robrl up` and its actors may take to be gone.
const GONE_WITHIN: Duration = Duration::from_secs(30);

/// The journal's header, then records of a 4-byte length, a 4-byte checksum and the payload.
const JOURNAL_HEADER: usize = 20;

/// The seed of a campaign whose own seed is `base`: `base`, or with `ROBRL_RESTARTS_SEED=S`
/// set, `base + 1000 * S` (a soak over many seeds: `for S in 1 2 3 ...`).
pub fn seed(base: u64) -> u64 {
    let soak = std::env::var("ROBRL_RESTARTS_SEED")
        .ok()
        .and_then(|s| s.parse::<u64>().ok())
        .unwrap_or(0);
    base.wrapping_add(soak.wrapping_mul(1000))
}

/// SplitMix64: the campaigns' seeded draws.
pub struct Draws(pub u64);

impl Draws {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (`n > 0`).
    pub fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }

    /// A moment of a run of `steps` journaled steps in all: one in four in the start-up (up to
    /// 400 ms after the spawn: orphans, lock, the journal's rewind, the prior, the replay), the
    /// others once the journal holds a uniform number of steps, plus up to 10 ms (a step takes
    /// a few), so a blow lands between steps, mid-step and mid-journal-write alike.
    pub fn moment(&mut self, steps: usize) -> Moment {
        if self.below(4) == 0 {
            return Moment {
                steps: 0,
                more: false,
                delay: Duration::from_millis(self.below(400)),
            };
        }
        self.moment_mid_run(steps)
    }

    /// A moment once the journal holds a uniform number of steps in `1..steps`, plus up to
    /// 10 ms.
    pub fn moment_mid_run(&mut self, steps: usize) -> Moment {
        Moment {
            steps: 1 + self.below(steps as u64 - 1) as usize,
            more: false,
            delay: Duration::from_millis(self.below(10)),
        }
    }
}

/// When a blow lands: once the journal holds `steps` records (`steps` more than when the start
/// began, if `more`), after `delay`.
#[derive(Clone, Copy, Debug)]
pub struct Moment {
    pub steps: usize,
    pub more: bool,
    pub delay: Duration,
}

/// How a start of `robrl up` is interrupted.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Blow {
    /// SIGKILL of `robrl up` alone (its actors must die with it); the same command again at
    /// once (`rerun_at_once`: a new supervisor while the old actors may still be dying) or once
    /// no process of the run is left.
    Kill { rerun_at_once: bool },
    /// SIGTERM of `robrl up`.
    Term,
    /// SIGTERM, then SIGKILL `after` it (an impatient operator, an init system's stop timeout).
    TermThenKill { after: Duration },
    /// SIGKILL of `robrl up`'s process group and of every actor at once, then the run's files
    /// under `/dev/shm` and the iceoryx2 root deleted; `tear`: the journal's last record is
    /// also cut short at a point drawn from it (the append a power cut interrupts).
    Reboot { tear: Option<u64> },
}

/// One start of the same command: up to `episodes`, interrupted by `blow` at its moment.
#[derive(Clone, Copy, Debug)]
pub struct Start {
    pub episodes: u64,
    pub blow: Option<(Blow, Moment)>,
}

/// What a start did.
#[derive(Debug)]
pub struct Done {
    /// The supervisor's pid (its run's files are named after it).
    pub pid: u32,
    /// How it exited.
    pub status: ExitStatus,
    /// The journal's records when the blow landed (`None`: the start ended first).
    pub struck_at: Option<usize>,
    /// Whether the prior was still being trained when the blow landed.
    pub in_training: bool,
    /// Files of the run deleted after a [`Blow::Reboot`].
    pub shm_deleted: usize,
    /// Bytes cut off the journal's last record after a [`Blow::Reboot`].
    pub torn: usize,
    /// The journal's complete steps when the start began, and the steps it said it took up
    /// (`resumed from the journal: E episode(s), S step(s)`, printed by a start that ends).
    pub taken_up: (usize, Option<usize>),
    /// Whether the bystander run was still going when this start ended.
    pub bystander_running: Option<bool>,
}

/// A temp dir with the prior cache every run of it shares.
pub struct Setup {
    dir: tempfile::TempDir,
    observations: &'static str,
    run: (&'static str, &'static str),
}

impl Setup {
    /// `observations`: `"ground-truth"` (the world reads them off its state) or `"cameras"`
    /// (perception, whose detectors' working state lives in `/dev/shm`).
    pub fn new(observations: &'static str) -> Self {
        Self::of(("otd", "0, 2, 1"), observations)
    }

    /// [`Setup::new`] of `run`: its domain and truth (comma-separated).
    pub fn of(run: (&'static str, &'static str), observations: &'static str) -> Self {
        Self {
            dir: tempfile::tempdir().expect("a temp dir"),
            observations,
            run,
        }
    }

    /// The prior cache of this setup.
    pub fn cache(&self) -> PathBuf {
        self.dir.path().join("priors")
    }

    /// The config `name` (output directory `name`) of its run: seed 3, 64 simulations.
    pub fn config(&self, name: &str, episodes: u64) -> (PathBuf, PathBuf) {
        let out = self.dir.path().join(name);
        let path = self.dir.path().join(format!("{name}.toml"));
        let extra = match self.observations {
            "ground-truth" => "\n[world]\nobservations = \"ground-truth\"\n",
            _ => "",
        };
        SmallRun {
            domain: self.run.0,
            truth: self.run.1,
            episodes,
            sims: 64,
            seed: 3,
            out: Some(&out),
            cache: &self.cache(),
            extra,
        }
        .write(&path);
        (path, out)
    }

    /// The horizon (the longest episode) of the run of `config`.
    fn horizon(&self, config: &Path) -> usize {
        let config = Config::load(Some(config), &Overrides::default()).expect("the config loads");
        match config.run.world() {
            World::Otd(domain) => domain.horizon(),
            World::Std(domain) => domain.horizon(),
        }
    }

    /// The undisturbed run of `episodes` (in `undisturbed/`).
    pub fn undisturbed(&self, episodes: u64) -> Outcome {
        self.bystander("undisturbed", episodes).finish()
    }

    /// The undisturbed run `name` of `episodes`, started and left to run.
    pub fn bystander(&self, name: &str, episodes: u64) -> Bystander {
        let (config, out) = self.config(name, episodes);
        Bystander {
            child: Some(spawn_up(&config, episodes)),
            out,
        }
    }
}

/// The undisturbed run, going on beside a campaign.
pub struct Bystander {
    child: Option<Child>,
    out: PathBuf,
}

impl Bystander {
    /// Waits until its journal holds `steps` records.
    pub fn wait_for(&mut self, steps: usize) {
        let began = Instant::now();
        while journal_records(&self.out) < steps {
            assert!(
                self.running(),
                "the undisturbed run ended before {steps} steps"
            );
            assert!(
                began.elapsed() < RUN_LIMIT,
                "no {steps} undisturbed steps in time"
            );
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    fn running(&mut self) -> bool {
        self.child
            .as_mut()
            .is_some_and(|c| c.try_wait().expect("waitable").is_none())
    }

    /// Its end: it must succeed.
    pub fn finish(mut self) -> Outcome {
        let child = self.child.take().expect("not finished yet");
        assert_success(&finish(child), "the undisturbed run");
        Outcome::of(&self.out)
    }
}

/// What a run ended with.
#[derive(Debug, PartialEq)]
pub struct Outcome {
    pub returns: Vec<f64>,
    pub digest: Option<serde_json::Value>,
    pub steps: usize,
}

impl Outcome {
    fn of(out: &Path) -> Self {
        let results = out.join("results.json");
        Self {
            returns: returns(&results),
            digest: belief_digest(&results),
            steps: journal_records(out),
        }
    }

    /// Fails unless `self` (of the campaign `name`, whose starts did `done`) is `expected`.
    pub fn assert_is(&self, expected: &Outcome, name: &str, done: &[Done]) {
        assert_eq!(
            self.returns, expected.returns,
            "{name}: returns after {done:#?}"
        );
        assert_eq!(
            self.digest, expected.digest,
            "{name}: belief digest after {done:#?}"
        );
        assert_eq!(self.steps, expected.steps, "{name}: journaled steps");
    }
}

/// `robrl up --quiet --config CONFIG --episodes EPISODES`, in its own process group.
fn spawn_up(config: &Path, episodes: u64) -> Child {
    use std::os::unix::process::CommandExt;
    robrl()
        .args(["up", "--quiet", "--config"])
        .arg(config)
        .args(["--episodes", &episodes.to_string()])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .process_group(0)
        .spawn()
        .expect("robrl up starts")
}

/// `kill -SIGNAL -- TARGET` (a target that just ended is no failure of the campaign).
fn signal(signal: &str, target: &str) {
    let _ = Command::new("kill")
        .args([&format!("-{signal}"), "--", target])
        .stderr(Stdio::null())
        .status()
        .expect("kill runs");
}

/// Waits at most [`GONE_WITHIN`] for `child` to exit; a child still there fails the test.
fn exit_of(child: &mut Child, what: &str) -> ExitStatus {
    let began = Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("waitable") {
            return status;
        }
        if began.elapsed() > GONE_WITHIN {
            let _ = child.kill();
            panic!("{what}: robrl up still running {GONE_WITHIN:?} after the blow");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Waits at most [`GONE_WITHIN`] until no process names `out`; fails naming those left.
pub fn assert_no_process_left(out: &Path, what: &str) {
    let began = Instant::now();
    let mut left = processes_naming(out);
    while !left.is_empty() && began.elapsed() < GONE_WITHIN {
        std::thread::sleep(Duration::from_millis(20));
        left = processes_naming(out);
    }
    let described: Vec<String> = left
        .iter()
        .map(|pid| {
            let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            format!(
                "{pid}: {}",
                String::from_utf8_lossy(&cmdline).replace('\0', " ")
            )
        })
        .collect();
    assert!(
        left.is_empty(),
        "{what}: processes of {} left after {GONE_WITHIN:?}: {described:#?}",
        out.display()
    );
}

/// Files under `/dev/shm` and the iceoryx2 root of the runs of the supervisor `pid`
/// (`rb_up-<pid>-*`).
pub fn run_files_of(pid: u32) -> Vec<PathBuf> {
    let start = format!("rb_up-{pid}-");
    let mut found = Vec::new();
    // This user's iceoryx2 roots (`wire::services::ipc_roots`).
    let mut dirs = vec![PathBuf::from("/dev/shm")];
    dirs.extend(robrl_runtime::wire::services::ipc_roots());
    while let Some(dir) = dirs.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            if entry.file_type().is_ok_and(|t| t.is_dir()) {
                dirs.push(path);
            } else if entry.file_name().to_string_lossy().starts_with(&start) {
                found.push(path);
            }
        }
    }
    found
}

/// Cuts the journal's last record short at a point drawn by `tear`; returns the bytes cut.
fn tear_last_record(out: &Path, tear: u64) -> usize {
    let path = out.join("journal.bin");
    let Ok(bytes) = std::fs::read(&path) else {
        return 0;
    };
    let (mut at, mut last) = (JOURNAL_HEADER, None);
    while let Some(len) = bytes.get(at..at + 4) {
        let len = u32::from_le_bytes(len.try_into().expect("4 bytes")) as usize;
        if bytes.len() < at + 8 + len {
            break;
        }
        last = Some((at, at + 8 + len));
        at += 8 + len;
    }
    let Some((begin, end)) = last else {
        return 0;
    };
    // Keep at least one byte of the record and lose at least one.
    let keep = begin + 1 + (tear % (end - begin - 1) as u64) as usize;
    let file = std::fs::OpenOptions::new()
        .write(true)
        .open(&path)
        .expect("the journal opens");
    file.set_len(keep as u64).expect("the journal is cut");
    bytes.len() - keep
}

/// A file in `/dev/shm` named like the shared memory of a run whose supervisor is this live
/// test process: no `robrl up` may remove it. Removed on drop.
pub struct Sentinel(PathBuf);

impl Sentinel {
    pub fn new(tag: &str) -> Self {
        let path = PathBuf::from(format!(
            "/dev/shm/rb_up-{}-u{}-0-5e471ae1_restarts-{tag}.data",
            std::process::id(),
            nix::unistd::geteuid().as_raw()
        ));
        std::fs::write(&path, b"a live process's shared memory").expect("/dev/shm writable");
        Self(path)
    }

    fn assert_kept(&self, what: &str) {
        assert!(
            self.0.exists(),
            "{what}: {} of a live process was removed",
            self.0.display()
        );
    }
}

impl Drop for Sentinel {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// Runs one start of `config`: to its end when it has no blow (it must succeed), else until
/// the blow has landed and the run is down.
fn run_start(setup: &Setup, config: &Path, out: &Path, start: Start, what: &str) -> Done {
    let target = match start.blow {
        Some((_, moment)) if moment.more => journal_records(out) + moment.steps,
        Some((_, moment)) => moment.steps,
        None => 0,
    };
    let before = journal_records(out);
    let mut child = spawn_up(config, start.episodes);
    let mut done = Done {
        pid: child.id(),
        status: ExitStatus::default(),
        struck_at: None,
        in_training: false,
        shm_deleted: 0,
        torn: 0,
        taken_up: (before, None),
        bystander_running: None,
    };
    let Some((blow, moment)) = start.blow else {
        let output = finish(child);
        assert_success(&output, what);
        done.status = output.status;
        done.taken_up.1 = taken_up(&output.stdout, before, setup.horizon(config), what);
        return done;
    };
    let began = Instant::now();
    let mut ended = None;
    while journal_records(out) < target {
        if let Some(status) = child.try_wait().expect("waitable") {
            ended = Some(status);
            break;
        }
        assert!(
            began.elapsed() < RUN_LIMIT,
            "{what}: no {target} steps in time"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    if ended.is_none() {
        std::thread::sleep(moment.delay);
        ended = child.try_wait().expect("waitable");
    }
    if let Some(status) = ended {
        // The start ran to its end before the blow: it must have succeeded.
        let output = child.wait_with_output().expect("output");
        assert!(
            status.success(),
            "{what}: ended before the blow: {output:?}"
        );
        done.status = status;
        return done;
    }
    done.struck_at = Some(journal_records(out));
    done.in_training = !has_prior(&setup.cache());
    let pid = done.pid.to_string();
    done.status = match blow {
        Blow::Kill { rerun_at_once } => {
            signal("KILL", &pid);
            let status = exit_of(&mut child, what);
            if !rerun_at_once {
                assert_no_process_left(out, what);
            }
            status
        }
        Blow::Term => {
            signal("TERM", &pid);
            let status = exit_of(&mut child, what);
            assert_no_process_left(out, what);
            status
        }
        Blow::TermThenKill { after } => {
            signal("TERM", &pid);
            std::thread::sleep(after);
            signal("KILL", &pid);
            let status = exit_of(&mut child, what);
            assert_no_process_left(out, what);
            status
        }
        Blow::Reboot { tear } => {
            // The actors run in process groups of their own: everything goes at once.
            let actors = processes_naming(out);
            signal("KILL", &format!("-{pid}"));
            for actor in actors {
                signal("KILL", &actor.to_string());
            }
            let status = exit_of(&mut child, what);
            assert_no_process_left(out, what);
            for file in run_files_of(done.pid) {
                match std::fs::remove_file(&file) {
                    Ok(()) => done.shm_deleted += 1,
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                    Err(e) => panic!("{what}: deleting {}: {e}", file.display()),
                }
            }
            if let Some(tear) = tear {
                done.torn = tear_last_record(out, tear);
            }
            status
        }
    };
    if std::env::var_os("ROBRL_RESTARTS_LOGS").is_some() {
        let output = child.wait_with_output().expect("output");
        eprintln!(
            "{what}: {:?}\n{}\n{}",
            done.status,
            String::from_utf8_lossy(&output.stdout),
            String::from_utf8_lossy(&output.stderr)
        );
    }
    done
}

/// The steps a start that found `before` journaled steps says it took up; fails unless it took
/// them all up but those of one interrupted episode (fewer than `horizon`): the belief was
/// rebuilt from the journal, not learned again from scratch.
fn taken_up(stdout: &[u8], before: usize, horizon: usize, what: &str) -> Option<usize> {
    let stdout = String::from_utf8_lossy(stdout);
    let steps = stdout.lines().find_map(|line| {
        let rest = line.strip_prefix("resumed from the journal: ")?;
        let steps = rest.split(", ").nth(1)?.split(' ').next()?;
        steps.parse::<usize>().ok()
    });
    if before >= horizon {
        let steps = steps.unwrap_or_else(|| panic!("{what}: no journal taken up:\n{stdout}"));
        assert!(
            steps <= before && steps + horizon > before,
            "{what}: took up {steps} of {before} journaled steps (horizon {horizon})"
        );
    }
    steps
}

/// Whether the prior cache holds a prior.
fn has_prior(cache: &Path) -> bool {
    std::fs::read_dir(cache).is_ok_and(|entries| {
        entries
            .flatten()
            .any(|e| e.path().extension().is_some_and(|x| x == "prior"))
    })
}

/// Runs `starts` of the config `name` of `setup` (the last one without a blow), `bystander`
/// going on beside it, and checks after every start that no process of the output directory
/// is left and the shared memory of a live process is kept, and at the end that the files of
/// the dead runs are gone; returns what each start did and what the run ended with.
pub fn campaign(
    setup: &Setup,
    name: &str,
    starts: &[Start],
    mut bystander: Option<&mut Bystander>,
) -> (Vec<Done>, Outcome) {
    assert!(
        starts.last().is_some_and(|s| s.blow.is_none()),
        "a campaign ends with an undisturbed start"
    );
    let episodes = starts.iter().map(|s| s.episodes).max().unwrap_or(0);
    let (config, out) = setup.config(name, episodes);
    let sentinel = Sentinel::new(name);
    let mut done = Vec::new();
    for (i, planned) in starts.iter().enumerate() {
        let what = format!("{name}: start {i} {planned:?}");
        let mut did = run_start(setup, &config, &out, *planned, &what);
        did.bystander_running = bystander.as_mut().map(|b| b.running());
        eprintln!("{what}: {did:?}");
        sentinel.assert_kept(&what);
        done.push(did);
    }
    assert_no_process_left(&out, name);
    for did in &done[..done.len() - 1] {
        // The leftovers of a dead run are removed by the next start (unless its pid lives
        // again).
        if gone(did.pid) {
            let left = run_files_of(did.pid);
            assert!(
                left.is_empty(),
                "{name}: files of a dead run kept: {left:?}"
            );
        }
    }
    (done, Outcome::of(&out))
}

/// `count` starts of `episodes` with seeded blows at seeded moments, then the undisturbed
/// start.
pub fn blows(
    seed: u64,
    count: usize,
    episodes: u64,
    moment: impl Fn(&mut Draws) -> Moment,
    blow: impl Fn(&mut Draws) -> Blow,
) -> Vec<Start> {
    let mut draws = Draws(self::seed(seed));
    let mut starts: Vec<Start> = (0..count)
        .map(|_| {
            let kind = blow(&mut draws);
            Start {
                episodes,
                blow: Some((kind, moment(&mut draws))),
            }
        })
        .collect();
    starts.push(Start {
        episodes,
        blow: None,
    });
    starts
}
