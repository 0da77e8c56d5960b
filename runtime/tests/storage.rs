//! `robrl up` stopped and starved, the way an operator or a full robot disk would do it:
//!
//! - SIGTERM mid-run: a clean stop (exit 143, one line saying where it stopped, no actor left,
//!   no shared memory of the run, the journal whole), and the same command again resumes and
//!   ends with the returns of an undisturbed run; SIGINT of the whole foreground process group
//!   twice (Ctrl-C, Ctrl-C), SIGTERM twice quickly, and SIGTERM while a restarted learner
//!   replays its journal stop as cleanly.
//! - A full disk (a small tmpfs as the output directory, filled with a file; root only): the run
//!   stops at once with one line naming the file and the cause (exit 74), the journal whole, no
//!   crash loop; with the filler deleted the same command resumes to the undisturbed returns.
//!   A read-only store (a tmpfs remounted read-only as root, a directory of mode 0500
//!   otherwise) is refused the same way and resumes once writable. At the journal's level: an
//!   append that fails part way on a full 16 KiB tmpfs leaves only whole records, at once.
//!
//! The small OTD config of `tests/support` (ground-truth observations, 64 simulations).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

mod support;
use support::{
    RUN_LIMIT, SmallRun, actors_of, assert_success, finish, is_root, journal_shape, returns, robrl,
    send_signal,
};

/// Episodes of every run here.
const EPISODES: u64 = 3;

/// The directory shared by the tests: the prior cache and the reference run.
fn shared() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| tempfile::tempdir().expect("a temp dir"))
        .path()
}

/// Writes the config of a run into `out` (beside it, as `out.toml`) and returns its path.
fn config_for(out: &Path) -> PathBuf {
    let path = out.with_extension("toml");
    SmallRun::otd_ground_truth(EPISODES, out, &shared().join("priors")).write(&path);
    path
}

/// [`config_for`] with 600 particles: a belief update of about 10 ms, so a restarted
/// learner's replay of 40 steps lasts a few hundred ms.
fn slow_replay_config_for(out: &Path) -> PathBuf {
    let path = config_for(out);
    let text = std::fs::read_to_string(&path).expect("config read");
    assert!(text.contains("particles = 48\n"), "{text}");
    // No belief snapshots: a restarted learner replays the whole journal, which is what the
    // tests of a stop during a replay need. 2400 particles make a replayed step about 10 ms on
    // this machine's release build, so 40 steps take several of the learner's 100 ms replay
    // slices and a stop lands inside the replay (at 600, 40 steps once fit in one slice, and
    // the learner finished its replay before it saw the stop).
    let slow = text.replace("particles = 48\n", "particles = 2400\nsnapshot_every = 0\n");
    std::fs::write(&path, slow).expect("config written");
    path
}

/// The undisturbed run's returns (run once for all tests).
fn expected() -> &'static [f64] {
    static RETURNS: OnceLock<Vec<f64>> = OnceLock::new();
    RETURNS.get_or_init(|| reference("reference", config_for))
}

/// The same of the slow-replay config.
fn expected_slow() -> &'static [f64] {
    static RETURNS: OnceLock<Vec<f64>> = OnceLock::new();
    RETURNS.get_or_init(|| reference("reference-slow", slow_replay_config_for))
}

fn reference(name: &str, config: fn(&Path) -> PathBuf) -> Vec<f64> {
    let out = shared().join(name);
    assert_success(&up(&config(&out)), "the undisturbed run");
    returns(&out.join("results.json"))
}

/// `robrl up` of `config`, its own process group (as a shell's foreground job).
fn start(config: &Path) -> Child {
    use std::os::unix::process::CommandExt;
    robrl()
        .args(["up", "--quiet", "--config"])
        .arg(config)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .process_group(0)
        .spawn()
        .expect("robrl up starts")
}

fn up(config: &Path) -> Output {
    finish(start(config))
}

/// Waits until `what` holds or the run ends (then fails naming `what`).
fn wait_for(child: &mut Child, what: &str, mut done: impl FnMut() -> bool) {
    let started = Instant::now();
    while !done() {
        assert!(
            child.try_wait().expect("waitable").is_none(),
            "the run ended before {what}"
        );
        assert!(started.elapsed() < RUN_LIMIT, "not {what} in time");
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// Shared-memory files of the runs of supervisor `pid` (their prefix is `up-<pid>-...`).
fn shm_of(pid: u32) -> Vec<String> {
    let tag = format!("up-{pid}-");
    std::fs::read_dir("/dev/shm")
        .map(|entries| {
            entries
                .flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|name| name.contains(&tag))
                .collect()
        })
        .unwrap_or_default()
}

/// What every clean stop leaves: `code`, the stop line, no actor, no shared memory of the
/// run, the journal whole, no temporary file, and (once written at episode ends) results of
/// finished episodes that are a prefix of the undisturbed returns.
fn assert_clean_stop(output: &Output, pid: u32, out: &Path, code: i32, signal: &str) {
    assert_clean_stop_of(
        output,
        pid,
        out,
        (code, signal),
        expected(),
        "no SIGKILLed writer",
    );
}

/// [`assert_clean_stop`] of a run whose undisturbed returns are `expected`.
fn assert_clean_stop_of(
    output: &Output,
    pid: u32,
    out: &Path,
    (code, signal): (i32, &str),
    expected: &[f64],
    killed_writer: &str,
) {
    let (stdout, stderr) = (text(&output.stdout), text(&output.stderr));
    assert_eq!(output.status.code(), Some(code), "{stdout}\n{stderr}");
    let line = stdout
        .lines()
        .find(|l| l.starts_with("stopped by"))
        .unwrap_or_else(|| panic!("a stop line: {stdout}\n{stderr}"));
    assert!(
        line.starts_with(&format!("stopped by {signal} after "))
            && line.contains(&format!(" of {EPISODES} episode(s)"))
            && line.contains("journal.bin is kept: run the same command again to resume"),
        "{line}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        actors_of(out).is_empty(),
        "no actor left: {:?}",
        actors_of(out)
    );
    assert!(
        shm_of(pid).is_empty(),
        "shared memory left: {:?}",
        shm_of(pid)
    );
    let (records, whole) = journal_shape(out);
    assert!(records > 0 && whole, "{records} records, whole: {whole}");
    let temporaries: Vec<String> = temporaries_in(out)
        .into_iter()
        .filter(|n| !n.contains(killed_writer))
        .collect();
    assert!(temporaries.is_empty(), "{temporaries:?}");
    // The learner writes the results of the finished episodes at every episode end.
    let episodes_done: usize = line
        .strip_prefix(&format!("stopped by {signal} after "))
        .and_then(|rest| rest.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("episodes done in {line}"));
    let results = out.join("results.json");
    if episodes_done > 0 {
        assert!(
            line.contains("results of the finished episodes in "),
            "{line}"
        );
        // As many as the line says; one fewer when a learner was SIGKILLed between reporting an
        // episode's end and writing its results (its successor writes them after its replay).
        let done = returns(&results);
        assert!(
            (episodes_done.saturating_sub(1).max(1)..=episodes_done).contains(&done.len()),
            "{} results, {line}",
            done.len()
        );
        assert_eq!(
            done,
            expected[..done.len()],
            "results of the finished episodes"
        );
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&results).expect("results read"))
                .expect("results.json is JSON");
        // A stop that came after the last episode's results finds them complete.
        let complete = done.len() == EPISODES as usize;
        assert_eq!(
            json["complete"],
            serde_json::Value::Bool(complete),
            "{json}"
        );
    }
}

/// The same command again ends with the undisturbed returns, resuming the journal.
fn assert_resumes(config: &Path, out: &Path) {
    assert_resumes_to(config, out, expected());
}

/// [`assert_resumes`] of a run whose undisturbed returns are `expected`.
fn assert_resumes_to(config: &Path, out: &Path, expected: &[f64]) {
    let output = up(config);
    assert_success(&output, "the same command again");
    let stdout = text(&output.stdout);
    assert!(stdout.contains("resumed from the journal"), "{stdout}");
    assert_eq!(returns(&out.join("results.json")), expected, "{stdout}");
}

#[test]
fn sigterm_stops_cleanly_and_the_same_command_resumes_to_the_undisturbed_returns() {
    let expected = expected();
    let dir = tempfile::tempdir().expect("a temp dir");
    let out = dir.path().join("term");
    let config = config_for(&out);
    let mut child = start(&config);
    // Into episode 2 (episodes of at most 20 steps).
    wait_for(&mut child, "25 steps", || journal_shape(&out).0 >= 25);
    let pid = child.id();
    send_signal("TERM", i64::from(pid));
    let output = finish(child);
    assert_clean_stop(&output, pid, &out, 143, "SIGTERM");
    assert!(expected.len() == EPISODES as usize);
    assert_resumes(&config, &out);
}

#[test]
fn ctrl_c_twice_to_the_process_group_and_sigterm_twice_stop_cleanly() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let out = dir.path().join("twice");
    let config = config_for(&out);
    // Ctrl-C, Ctrl-C: SIGINT to the whole foreground process group, twice, 30 ms apart (the
    // actors are in process groups of their own: only the supervisor gets it).
    let mut child = start(&config);
    wait_for(&mut child, "10 steps", || journal_shape(&out).0 >= 10);
    let pid = child.id();
    send_signal("INT", -i64::from(pid));
    std::thread::sleep(Duration::from_millis(30));
    send_signal("INT", -i64::from(pid));
    assert_clean_stop(&finish(child), pid, &out, 130, "SIGINT");
    // SIGTERM twice, quickly, later in the run.
    let mut child = start(&config);
    let before = journal_shape(&out).0;
    wait_for(&mut child, "2 more steps", || {
        journal_shape(&out).0 >= before + 2
    });
    let pid = child.id();
    send_signal("TERM", i64::from(pid));
    send_signal("TERM", i64::from(pid));
    assert_clean_stop(&finish(child), pid, &out, 143, "SIGTERM");
    assert_resumes(&config, &out);
}

#[test]
fn sigterm_while_a_restarted_learner_replays_its_journal_stops_cleanly() {
    let expected = expected_slow();
    let dir = tempfile::tempdir().expect("a temp dir");
    let out = dir.path().join("replay");
    let config = slow_replay_config_for(&out);
    // Logs at info: the learner's "started" (its replay begins) and "belief rebuilt from the
    // journal" (it ends), read as they come.
    let mut child = {
        use std::os::unix::process::CommandExt;
        robrl()
            .args(["up", "--quiet", "--config"])
            .arg(&config)
            .env("RUST_LOG", "info")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .process_group(0)
            .spawn()
            .expect("robrl up starts")
    };
    let (lines, log) = read_lines(child.stderr.take().expect("stderr"));
    wait_for(&mut child, "40 steps", || journal_shape(&out).0 >= 40);
    let learner = actors_of(&out)
        .into_iter()
        .find(|(_, name)| name == "learner")
        .map(|(pid, _)| pid)
        .expect("a learner");
    send_signal("KILL", i64::from(learner));
    // Its successor starts, then replays 40 steps (about 10 ms each): SIGTERM then.
    let started = Instant::now();
    let successor = loop {
        let line = lines
            .recv_timeout(RUN_LIMIT.saturating_sub(started.elapsed()))
            .expect("a restarted learner");
        if let Some(pid) = learner_started(&line).filter(|&p| p != learner) {
            break pid;
        }
    };
    let pid = child.id();
    send_signal("TERM", i64::from(pid));
    let output = finish(child);
    let stderr = log.join().expect("stderr read");
    let output = Output {
        stderr: stderr.clone().into_bytes(),
        ..output
    };
    // The SIGKILLed learner may have left the temporary of a results file it was writing.
    let killed = format!(".tmp-{learner}-");
    assert_clean_stop_of(&output, pid, &out, (143, "SIGTERM"), expected, &killed);
    // The successor was stopped in its replay: it never finished it.
    let of_successor: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains(&format!("pid={successor}")) || l.contains("learner"))
        .collect();
    assert!(
        !stderr.contains("belief rebuilt from the journal"),
        "{of_successor:#?}"
    );
    assert_resumes_to(&config, &out, expected);
    let temporaries = temporaries_in(&out);
    assert!(temporaries.is_empty(), "removed at start: {temporaries:?}");
}

/// Files in `out` that look like temporaries of atomic writes.
fn temporaries_in(out: &Path) -> Vec<String> {
    std::fs::read_dir(out)
        .expect("out lists")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp"))
        .collect()
}

/// The pid in a learner's "started" log line.
fn learner_started(line: &str) -> Option<u32> {
    if !(line.contains("actor{name=\"learner\"}") && line.contains(" started pid=")) {
        return None;
    }
    line.split("pid=")
        .nth(1)?
        .split(|c: char| !c.is_ascii_digit())
        .next()?
        .parse()
        .ok()
}

/// The lines of `stderr` as they come, and all of it once it ends.
fn read_lines(
    stderr: std::process::ChildStderr,
) -> (
    std::sync::mpsc::Receiver<String>,
    std::thread::JoinHandle<String>,
) {
    use std::io::BufRead;
    let (tx, rx) = std::sync::mpsc::channel();
    let all = std::thread::spawn(move || {
        let mut all = String::new();
        for line in std::io::BufReader::new(stderr).lines() {
            let Ok(line) = line else { break };
            all.push_str(&line);
            all.push('\n');
            let _ = tx.send(line);
        }
        all
    });
    (rx, all)
}

/// A tmpfs of `size` mounted at `at` (root only), unmounted when dropped.
struct Tmpfs {
    at: PathBuf,
}

impl Tmpfs {
    fn mount(at: &Path, size: &str) -> Self {
        std::fs::create_dir_all(at).expect("mount point");
        let status = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(at)
            .status()
            .expect("mount runs");
        assert!(status.success(), "mount -t tmpfs failed");
        Self { at: at.to_owned() }
    }

    fn remount(&self, mode: &str) {
        let status = Command::new("mount")
            .args(["-o", &format!("remount,{mode}")])
            .arg(&self.at)
            .status()
            .expect("mount runs");
        assert!(status.success(), "remount {mode} failed");
    }

    /// Fills the file system with `filler` until it is full.
    fn fill(&self) -> PathBuf {
        use std::io::Write;
        let path = self.at.join("filler");
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .expect("filler opens");
        let chunk = vec![0xA5u8; 4096];
        loop {
            match file.write(&chunk) {
                Ok(0) => break,
                Ok(_) => {}
                Err(e) if e.raw_os_error() == Some(28) => break,
                Err(e) => panic!("filling: {e}"),
            }
        }
        let _ = file.sync_all();
        path
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.at).status();
    }
}

/// The last `robrl: error:` line of `stderr`.
fn last_error(stderr: &str) -> String {
    stderr
        .lines()
        .rfind(|l| l.starts_with("robrl: error: "))
        .unwrap_or_else(|| panic!("an error line: {stderr}"))
        .to_owned()
}

#[test]
fn a_full_disk_stops_the_run_naming_the_file_and_the_run_resumes_once_space_is_back() {
    if !is_root() {
        eprintln!("skipped: mounting a small tmpfs needs root (CI runs as root)");
        return;
    }
    let expected = expected();
    let dir = tempfile::tempdir().expect("a temp dir");
    let disk = Tmpfs::mount(&dir.path().join("disk"), "2m");
    let out = disk.at.join("out");
    let config = config_for(&out);
    // Full before the start: refused in one line, nothing started.
    let filler = disk.fill();
    let output = up(&config);
    let stderr = text(&output.stderr);
    assert_eq!(output.status.code(), Some(74), "{stderr}");
    let line = last_error(&stderr);
    assert!(
        line.contains(&format!("disk full writing {}", out.display()))
            && line.contains("No space left on device")
            && line.ends_with("; free space and run the same command again"),
        "{line}"
    );
    std::fs::remove_file(&filler).expect("filler removed");
    // Full mid-run: the next write of the learner fails (the journal's next page, results).
    let mut child = start(&config);
    wait_for(&mut child, "8 steps", || journal_shape(&out).0 >= 8);
    let filler = disk.fill();
    let started = Instant::now();
    let output = finish(child);
    let stderr = text(&output.stderr);
    assert_eq!(output.status.code(), Some(74), "{stderr}");
    let line = last_error(&stderr);
    assert!(
        line.starts_with("robrl: error: the run stopped: learner: disk full writing ")
            && line.contains(&out.display().to_string())
            && line.ends_with("; free space and run the same command again"),
        "{line}"
    );
    // At once: no restart of the learner into the same full disk.
    assert!(!stderr.contains("restarting"), "{stderr}");
    assert!(started.elapsed() < RUN_LIMIT);
    let (records, whole) = journal_shape(&out);
    assert!(records >= 8 && whole, "{records} records, whole: {whole}");
    assert!(actors_of(&out).is_empty());
    std::fs::remove_file(&filler).expect("filler removed");
    assert_resumes(&config, &out);
    assert_eq!(returns(&out.join("results.json")), expected);
}

#[test]
fn a_read_only_store_is_refused_naming_it_and_the_run_resumes_once_writable() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let root = is_root();
    let disk = root.then(|| Tmpfs::mount(&dir.path().join("ro"), "8m"));
    let base = disk.as_ref().map_or(dir.path(), |d| d.at.as_path());
    let out = base.join("out");
    let config = config_for(&out);
    let mut child = start(&config);
    wait_for(&mut child, "10 steps", || journal_shape(&out).0 >= 10);
    let pid = child.id();
    send_signal("TERM", i64::from(pid));
    assert_clean_stop(&finish(child), pid, &out, 143, "SIGTERM");
    let journal = std::fs::read(out.join("journal.bin")).expect("journal");
    let (writable_again, want): (Box<dyn Fn() + '_>, &str) = match &disk {
        Some(disk) => {
            disk.remount("ro");
            (
                Box::new(|| disk.remount("rw")),
                "read-only file system writing ",
            )
        }
        None => {
            use std::os::unix::fs::PermissionsExt;
            let mode = |m| std::fs::set_permissions(&out, std::fs::Permissions::from_mode(m));
            mode(0o500).expect("chmod 0500");
            (
                Box::new(move || mode(0o755).expect("chmod 0755")),
                "no permission to write ",
            )
        }
    };
    let output = up(&config);
    let stderr = text(&output.stderr);
    assert_eq!(output.status.code(), Some(74), "{stderr}");
    let line = last_error(&stderr);
    assert!(
        line.contains(want)
            && line.contains(&out.display().to_string())
            && line.ends_with("writable and run the same command again"),
        "{line}"
    );
    writable_again();
    assert_eq!(
        std::fs::read(out.join("journal.bin")).expect("journal"),
        journal,
        "the journal is untouched"
    );
    assert_resumes(&config, &out);
}

/// A step record for the journal-level tests.
fn step(step: u32) -> robrl_runtime::store::StepRecord {
    robrl_runtime::store::StepRecord {
        episode: 0,
        step,
        action: step % 7,
        obs: vec![1, 2, 3],
        reward: -1.0,
        terminal: false,
        simulations: 64,
        hit_deadline: false,
        missed_deadline: false,
        belief_digest: step,
    }
}

#[test]
fn a_journal_append_on_a_full_disk_leaves_only_whole_records_and_takes_no_more() {
    use robrl_runtime::store::{Journal, JournalError};
    use robrl_runtime::supervisor::storage::{StorageCause, storage_failure};
    if !is_root() {
        eprintln!("skipped: mounting a small tmpfs needs root (CI runs as root)");
        return;
    }
    let dir = tempfile::tempdir().expect("a temp dir");
    let disk = Tmpfs::mount(&dir.path().join("disk"), "16k");
    let out = disk.at.join("out");
    std::fs::create_dir_all(&out).expect("out made");
    let path = out.join("journal.bin");
    let (mut journal, _, _) = Journal::open(&path, 7).expect("a new journal");
    let filler = disk.fill();
    // The journal's page fills up; the record that needs the next page fails part way.
    let mut appended = 0;
    let error = loop {
        match journal.append(&step(appended)) {
            Ok(()) => appended += 1,
            Err(error) => break error,
        }
        assert!(appended < 10_000, "a 16 KiB file system never filled");
    };
    assert!(appended > 0, "some records fit in the journal's first page");
    let failure = storage_failure(&error).expect("a storage failure");
    assert_eq!(failure.cause, StorageCause::Full, "{error}");
    assert_eq!(failure.path.as_deref(), Some(path.as_path()));
    assert_eq!(
        journal_shape(&out),
        (appended as usize, true),
        "only whole records in the file, at once"
    );
    assert!(matches!(
        journal.append(&step(appended)),
        Err(JournalError::Failed { .. })
    ));
    drop(journal);
    std::fs::remove_file(&filler).expect("filler removed");
    let (mut journal, records, torn) = Journal::open(&path, 7).expect("reopens");
    assert_eq!(records.len(), appended as usize);
    assert!(!torn, "nothing to cut");
    journal.append(&step(appended)).expect("space is back");
    // A journal begun on a full disk: a storage failure, and begun again once there is space.
    let filler = disk.fill();
    let begun = out.join("begun.bin");
    let error = Journal::open(&begun, 7).expect_err("no space for the header");
    assert_eq!(
        storage_failure(&error).map(|f| f.cause),
        Some(StorageCause::Full)
    );
    std::fs::remove_file(&filler).expect("filler removed");
    let (_, records, _) = Journal::open(&begun, 7).expect("begun again");
    assert!(records.is_empty());
}
