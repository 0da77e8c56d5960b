//! A run is private to the service's user ([threat model](../../docs/threat-model.md)): while a
//! small `robrl up` runs as root, a process of another user (`nobody`, through `setpriv`) can
//! neither list the output directory, read or write its files, open the run's shared memory
//! nor publish on its services, and the run still ends with the returns of the undisturbed
//! in-process run. Another user's `robrl up` works on its own output directory (its own
//! runtime directory and iceoryx2 root, root's stale shared memory no obstacle), after a
//! SIGKILLed run of root and the other way round; a runtime directory squatted by another user
//! is refused on one line naming the path and the owner; a systemd runtime directory
//! (`$RUNTIME_DIRECTORY`) holds the iceoryx2 root and keeps its mode.
//!
//! Every `robrl up` here runs without `$RUNTIME_DIRECTORY` and `$XDG_RUNTIME_DIR` unless a test
//! sets one, so its runtime directory is `/tmp/robrl-<uid>`.
//!
//! These tests need root (to act as other users); as any other user they say so on stderr and
//! pass without checking anything.

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

mod support;
use support::{SmallRun, assert_success, finish, is_root, returns};

use robrl_runtime::rundir::{RuntimeDir, SYSTEMD_RUNTIME_DIRECTORY, XDG_RUNTIME_DIR};

/// The user that attacks the run, and runs its own.
const NOBODY: u32 = 65534;
/// A user whose iceoryx2 root root squats (no passwd entry needed).
const SQUATTED: u32 = 65533;

/// Held by every test for its whole length: each `robrl up` sweeps its user's stale files,
/// which other tests here leave on purpose and check.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// One test at a time (a failed test's poison is no reason to fail the others).
fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

fn skipped(test: &str) -> bool {
    if is_root() {
        return false;
    }
    eprintln!("privacy::{test} skipped: needs root to act as another user");
    true
}

/// `command` without the environment that would choose another runtime directory.
fn without_runtime_dirs(mut command: Command) -> Command {
    command
        .env_remove(SYSTEMD_RUNTIME_DIRECTORY)
        .env_remove(XDG_RUNTIME_DIR);
    command
}

/// `robrl` as root (see the module's note on the environment).
fn robrl() -> Command {
    without_runtime_dirs(support::robrl())
}

/// `program` as `uid` (see the module's note on the environment).
fn as_user(uid: u32, program: impl AsRef<std::ffi::OsStr>) -> Command {
    without_runtime_dirs(support::as_user(uid, program))
}

/// The iceoryx2 root of `uid`'s runs here: in its fallback runtime directory.
fn ipc_root_of(uid: u32) -> PathBuf {
    RuntimeDir::fallback(uid).ipc_dir()
}

/// The test probe (`runtime/src/bin/robrl-probe.rs`) run as `nobody`.
fn probe() -> Command {
    as_user(NOBODY, env!("CARGO_BIN_EXE_robrl-probe"))
}

/// A temp directory every user may traverse, so that only the modes robrl sets protect a run.
fn open_tempdir() -> tempfile::TempDir {
    let dir = tempfile::tempdir().expect("a temp dir");
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755)).expect("chmod");
    dir
}

/// A small config of `episodes` into `base/out`, caching priors in `base/priors`, readable by
/// every user.
fn config(base: &Path, episodes: u64, sims: u64) -> PathBuf {
    let path = base.join("run.toml");
    SmallRun {
        domain: "otd",
        truth: "0,2,1",
        episodes,
        sims,
        seed: 3,
        out: Some(&base.join("out")),
        cache: &base.join("priors"),
        extra: "",
    }
    .write(&path);
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).expect("chmod");
    path
}

/// Files under `/dev/shm` whose name starts with `start`.
fn shm_files(start: &str) -> Vec<PathBuf> {
    std::fs::read_dir("/dev/shm")
        .expect("lists /dev/shm")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with(start))
        })
        .collect()
}

/// The run prefix of the `robrl up` of `pid`, once its node counter, its state files and its
/// journal exist (the run is then well under way); `None` if it ended first.
fn live_prefix(pid: u32, out: &Path, child: &mut std::process::Child) -> Option<String> {
    let start = format!("rb_up-{pid}-");
    let deadline = Instant::now() + support::RUN_LIMIT;
    while Instant::now() < deadline {
        if child.try_wait().expect("polls").is_some() {
            return None;
        }
        let files = shm_files(&start);
        let name_of = |suffix: &str| {
            files
                .iter()
                .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
                .find(|n| n.ends_with(suffix))
        };
        let ready = name_of("_world.state").is_some() && out.join("journal.bin").exists();
        if ready && let Some(counter) = name_of(".global_mgmt") {
            let prefix = counter["rb_".len()..].split('_').next().map(str::to_owned);
            return prefix;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    None
}

/// Asserts that the probe's every attempt was refused for lack of permission.
fn assert_all_denied(output: &Output, attempts: usize) {
    let text = String::from_utf8_lossy(&output.stdout);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        lines.len(),
        attempts,
        "one line per attempt:\n{text}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    for line in &lines {
        assert!(line.contains(": denied: "), "allowed: {line}");
    }
    assert!(output.status.success(), "{:?}:\n{text}", output.status);
}

#[test]
fn another_user_can_neither_read_open_nor_publish_on_a_run() {
    if skipped("another_user_can_neither_read_open_nor_publish_on_a_run") {
        return;
    }
    let _serial = serial();
    let dir = open_tempdir();
    let (episodes, sims) = (12, 256);
    let path = config(dir.path(), episodes, sims);
    let out = dir.path().join("out");
    let mut child = robrl()
        .args(["up", "--quiet", "--config"])
        .arg(&path)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("robrl up starts");
    let Some(prefix) = live_prefix(child.id(), &out, &mut child) else {
        let output = finish(child);
        panic!(
            "the run ended before its files could be probed:\n{}",
            String::from_utf8_lossy(&output.stderr)
        );
    };
    let segments = shm_files(&format!("rb_{prefix}_"));
    let root = ipc_root_of(0);
    let mut targets = vec![
        out.clone(),
        out.join("journal.bin"),
        out.join("config.toml"),
        out.join("robrl.lock"),
        dir.path().join("priors"),
        RuntimeDir::fallback(0).path,
        root.clone(),
    ];
    targets.extend(segments.iter().cloned());
    // A read and a write per file, a listing per directory; nobody cannot search root's
    // runtime directory, so to nobody the iceoryx2 root in it is no directory either.
    let attempts: usize = targets
        .iter()
        .map(|p| if p.is_dir() && *p != root { 1 } else { 2 })
        .sum();
    let attacked = probe().args(&targets).output().expect("the probe runs");
    let published = probe()
        .arg("--publish")
        .arg(&root)
        .arg(&prefix)
        .output()
        .expect("the probe runs");
    assert!(
        child.try_wait().expect("polls").is_none(),
        "the run was still going while it was probed"
    );
    assert_all_denied(&attacked, attempts);
    assert_all_denied(&published, 1);
    // The modes themselves, as root sees them.
    for path in targets.iter().filter(|p| p.exists()) {
        let mode = std::fs::metadata(path).expect("stat").mode();
        assert_eq!(mode & 0o077, 0, "{} is {:o}", path.display(), mode & 0o777);
    }
    assert!(
        segments
            .iter()
            .any(|p| p.to_string_lossy().ends_with(".global_mgmt")),
        "the node counter was among the probed segments"
    );

    let output = finish(child);
    assert_success(&output, "robrl up");
    let at_rest: Vec<PathBuf> = ["results.json", "journal.bin", "timings.json"]
        .iter()
        .map(|f| out.join(f))
        .collect();
    let attacked = probe().args(&at_rest).output().expect("the probe runs");
    assert_all_denied(&attacked, 2 * at_rest.len());
    let undisturbed = support::experiment(
        ("otd", "0,2,1"),
        episodes,
        sims,
        &dir.path().join("priors"),
        &dir.path().join("experiment"),
        &[],
    );
    assert_eq!(returns(&out.join("results.json")), undisturbed);
}

/// Removes a path when dropped (even when the test fails).
struct Removed(PathBuf);

impl Drop for Removed {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
        let _ = std::fs::remove_file(&self.0);
    }
}

/// A directory under `base` owned by `uid`, for that user's own run.
fn owned_dir(base: &Path, uid: u32) -> PathBuf {
    let dir = base.join(format!("user-{uid}"));
    std::fs::create_dir(&dir).expect("mkdir");
    std::os::unix::fs::chown(&dir, Some(uid), Some(uid)).expect("chown");
    dir
}

/// A pid no process has now.
fn dead_pid() -> u32 {
    (1_000_000..4_194_304)
        .rev()
        .find(|pid| !Path::new(&format!("/proc/{pid}")).exists())
        .expect("a free pid")
}

#[test]
fn another_user_runs_on_its_own_out_dir_past_roots_stale_files() {
    if skipped("another_user_runs_on_its_own_out_dir_past_roots_stale_files") {
        return;
    }
    let _serial = serial();
    let stale = Removed(PathBuf::from(format!(
        "/dev/shm/rb_up-{}-u0-0-00000000_privacy-test",
        dead_pid()
    )));
    // What a killed run of root leaves: nobody may not remove it, and must not fail on it (any
    // root run on the machine may remove it meanwhile; `wire::run_files` tests the skip itself).
    std::fs::write(&stale.0, b"stale").expect("a stale file of root");
    let dir = open_tempdir();
    let own = owned_dir(dir.path(), NOBODY);
    let path = config(&own, 1, 64);
    let output = as_user(NOBODY, env!("CARGO_BIN_EXE_robrl"))
        .args(["up", "--quiet", "--config"])
        .arg(&path)
        .current_dir(&own)
        .output()
        .expect("robrl up runs");
    assert_success(&output, "robrl up as nobody");
    assert_eq!(returns(&own.join("out").join("results.json")).len(), 1);
    let meta = std::fs::metadata(own.join("out")).expect("stat");
    assert_eq!((meta.uid(), meta.mode() & 0o777), (NOBODY, 0o700));
    let meta = std::fs::metadata(ipc_root_of(NOBODY)).expect("nobody's iceoryx2 root");
    assert_eq!((meta.uid(), meta.mode() & 0o777), (NOBODY, 0o700));
    let meta = std::fs::metadata(RuntimeDir::fallback(NOBODY).path).expect("its runtime dir");
    assert_eq!((meta.uid(), meta.mode() & 0o777), (NOBODY, 0o700));
}

#[test]
fn a_runtime_directory_squatted_by_another_user_is_refused_on_one_line() {
    if skipped("a_runtime_directory_squatted_by_another_user_is_refused_on_one_line") {
        return;
    }
    let _serial = serial();
    let root = RuntimeDir::fallback(SQUATTED).path;
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir(&root).expect("root squats the directory");
    let squatted = Removed(root);
    let dir = open_tempdir();
    let own = owned_dir(dir.path(), SQUATTED);
    let path = config(&own, 1, 64);
    let output = as_user(SQUATTED, env!("CARGO_BIN_EXE_robrl"))
        .args(["up", "--quiet", "--config"])
        .arg(&path)
        .current_dir(&own)
        .output()
        .expect("robrl up runs");
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(
        stderr.trim_end(),
        format!(
            "robrl: error: {}: owned by uid 0, not by this user (uid {SQUATTED}); refusing to use it",
            squatted.0.display()
        )
    );
    assert!(
        !own.join("out").join("journal.bin").exists(),
        "nothing of the run started"
    );
}

/// A `robrl up` of `uid` (root when `None`) on `config`, SIGKILLed once its run is well under
/// way; returns the run's files it left in `/dev/shm` (asserted not to be none).
fn killed_run(uid: Option<u32>, config: &Path, out: &Path) -> Vec<PathBuf> {
    let mut command = match uid {
        Some(uid) => as_user(uid, env!("CARGO_BIN_EXE_robrl")),
        None => robrl(),
    };
    let mut child = command
        .args(["up", "--quiet", "--config"])
        .arg(config)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("robrl up starts");
    // setpriv execs robrl: the child's pid is the supervisor's, in the run's prefix.
    let Some(prefix) = live_prefix(child.id(), out, &mut child) else {
        let output = finish(child);
        panic!(
            "the run ended before it could be killed:\n{}",
            String::from_utf8_lossy(&output.stderr)
        );
    };
    child.kill().expect("SIGKILL");
    child.wait().expect("reaped");
    // The actors die with their supervisor (PR_SET_PDEATHSIG).
    let actors = format!("--prefix {prefix}");
    let deadline = Instant::now() + Duration::from_secs(10);
    while !support::pids_with(&[&actors]).is_empty() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    let left = shm_files(&format!("rb_{prefix}_"));
    assert!(!left.is_empty(), "a SIGKILLed run leaves shared memory");
    let owner = uid.unwrap_or(0);
    for file in &left {
        let name = file.to_string_lossy();
        assert!(
            name.contains(&format!("-u{owner}-")),
            "{name} names its user"
        );
    }
    left
}

/// A one-episode `robrl up` of `uid` (root when `None`) in `base`, run to its end.
fn complete_run(uid: Option<u32>, base: &Path) {
    let path = config(base, 1, 64);
    let mut command = match uid {
        Some(uid) => as_user(uid, env!("CARGO_BIN_EXE_robrl")),
        None => robrl(),
    };
    let output = command
        .args(["up", "--quiet", "--config"])
        .arg(&path)
        .current_dir(base)
        .output()
        .expect("robrl up runs");
    assert_success(&output, &format!("robrl up as uid {}", uid.unwrap_or(0)));
    assert_eq!(returns(&base.join("out").join("results.json")).len(), 1);
}

/// `base/name`, made.
fn subdir(base: &Path, name: &str) -> PathBuf {
    let dir = base.join(name);
    std::fs::create_dir(&dir).expect("mkdir");
    dir
}

/// Removes files when dropped.
struct RemovedAll(Vec<PathBuf>);

impl Drop for RemovedAll {
    fn drop(&mut self) {
        for path in &self.0 {
            let _ = std::fs::remove_file(path);
        }
    }
}

#[test]
fn a_killed_run_of_one_user_never_blocks_the_next_run_of_another() {
    if skipped("a_killed_run_of_one_user_never_blocks_the_next_run_of_another") {
        return;
    }
    let _serial = serial();
    let dir = open_tempdir();
    // Root's run is killed; nobody's next run completes and leaves root's files alone.
    let roots_base = subdir(dir.path(), "root-killed");
    let roots_out = roots_base.join("out");
    let roots_stale = RemovedAll(killed_run(None, &config(&roots_base, 12, 256), &roots_out));
    complete_run(Some(NOBODY), &owned_dir(dir.path(), NOBODY));
    assert!(
        roots_stale.0.iter().all(|p| p.exists()),
        "another user's run does not touch root's files"
    );
    // Nobody's run is killed; root's next run completes, removes root's own stale files and
    // leaves nobody's alone.
    let nobodys_base = owned_dir(&subdir(dir.path(), "n"), NOBODY);
    let nobodys_stale = RemovedAll(killed_run(
        Some(NOBODY),
        &config(&nobodys_base, 12, 256),
        &nobodys_base.join("out"),
    ));
    complete_run(None, &subdir(dir.path(), "root-next"));
    assert!(
        nobodys_stale.0.iter().all(|p| p.exists()),
        "root's run does not touch nobody's files"
    );
    assert!(
        roots_stale.0.iter().all(|p| !p.exists()),
        "root's own stale files are removed by its next run"
    );
    // And nobody's next run removes nobody's.
    complete_run(Some(NOBODY), &owned_dir(&subdir(dir.path(), "m"), NOBODY));
    assert!(nobodys_stale.0.iter().all(|p| !p.exists()));
}

#[test]
fn a_systemd_runtime_directory_holds_the_iceoryx2_root_and_keeps_its_mode() {
    if skipped("a_systemd_runtime_directory_holds_the_iceoryx2_root_and_keeps_its_mode") {
        return;
    }
    let _serial = serial();
    let dir = open_tempdir();
    // What `RuntimeDirectory=robrl` with `RuntimeDirectoryMode=0750` makes for `User=`.
    // Short: under a longer path the sockets would not fit and the root would fall back.
    let runtime = PathBuf::from(format!("/tmp/rsd{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&runtime);
    std::fs::create_dir(&runtime).expect("mkdir");
    let runtime = Removed(runtime);
    let runtime = &runtime.0;
    std::fs::set_permissions(runtime, std::fs::Permissions::from_mode(0o750)).expect("chmod");
    std::os::unix::fs::chown(runtime, Some(NOBODY), Some(NOBODY)).expect("chown");
    let own = owned_dir(dir.path(), NOBODY);
    let path = config(&own, 1, 64);
    let output = as_user(NOBODY, env!("CARGO_BIN_EXE_robrl"))
        .env(SYSTEMD_RUNTIME_DIRECTORY, runtime)
        .args(["up", "--quiet", "--config"])
        .arg(&path)
        .current_dir(&own)
        .output()
        .expect("robrl up runs");
    assert_success(&output, "robrl up under a systemd runtime directory");
    let mode_of = |p: &Path| {
        let meta = std::fs::metadata(p).expect("stat");
        (meta.uid(), meta.mode() & 0o777)
    };
    assert_eq!(mode_of(runtime), (NOBODY, 0o750), "kept as systemd made it");
    assert_eq!(mode_of(&runtime.join("iox2")), (NOBODY, 0o700));
    assert!(
        runtime.join("iox2").join("nodes").is_dir(),
        "iceoryx2 worked in it"
    );
    // Root's runs never take the service's directory: refused, naming the path and the owner.
    let roots = subdir(dir.path(), "root");
    let output = robrl()
        .env(SYSTEMD_RUNTIME_DIRECTORY, runtime)
        .args(["up", "--quiet", "--config"])
        .arg(config(&roots, 1, 64))
        .output()
        .expect("robrl up runs");
    assert!(!output.status.success());
    assert_eq!(
        String::from_utf8_lossy(&output.stderr).trim_end(),
        format!(
            "robrl: error: {}: owned by uid {NOBODY}, not by this user (uid 0); refusing to use it",
            runtime.display()
        )
    );
}

#[test]
fn a_session_runtime_directory_too_long_for_sockets_falls_back_and_says_why() {
    let _serial = serial();
    let dir = open_tempdir();
    // A `$XDG_RUNTIME_DIR` of 80 bytes: its iceoryx2 root's sockets would pass 107 bytes.
    let long = dir
        .path()
        .join("x".repeat(80 - dir.path().as_os_str().len() - 1));
    std::fs::create_dir(&long).expect("mkdir");
    std::fs::set_permissions(&long, std::fs::Permissions::from_mode(0o700)).expect("chmod");
    let path = config(dir.path(), 1, 64);
    let output = robrl()
        .env(XDG_RUNTIME_DIR, &long)
        .args(["up", "--quiet", "--config"])
        .arg(&path)
        .output()
        .expect("robrl up runs");
    assert_success(&output, "robrl up with a long $XDG_RUNTIME_DIR");
    let stderr = String::from_utf8_lossy(&output.stderr);
    let me = nix::unistd::geteuid().as_raw();
    let fallback = RuntimeDir::fallback(me).ipc_dir();
    assert!(
        stderr.contains("too long for iceoryx2's sockets")
            && stderr.contains(&*fallback.to_string_lossy())
            && stderr.contains(&format!("{}/robrl/iox2/", long.display())),
        "the fallback and its reason are logged:\n{stderr}"
    );
    assert!(
        long.join("robrl").is_dir() && !long.join("robrl").join("iox2").exists(),
        "the session directory is the runtime directory, but its root is not used"
    );
}
