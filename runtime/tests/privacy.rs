//! A run is private to the service's user ([threat model](../../docs/threat-model.md)): while a
//! small `robrl up` runs as root, a process of another user (`nobody`, through `setpriv`) can
//! neither list the output directory, read or write its files, open the run's shared memory
//! nor publish on its services, and the run still ends with the returns of the undisturbed
//! in-process run. Another user's `robrl up` works on its own output directory (its own
//! iceoryx2 root, root's stale shared memory no obstacle), and an iceoryx2 root squatted by another user
//! is refused on one line naming the path and the owner.
//!
//! These tests need root (to act as other users); as any other user they say so on stderr and
//! pass without checking anything.

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

mod support;
use support::{SmallRun, as_user, assert_success, finish, is_root, returns, robrl};

use robrl_runtime::wire::services::ipc_root_of;

/// The user that attacks the run, and runs its own.
const NOBODY: u32 = 65534;
/// A user whose iceoryx2 root root squats (no passwd entry needed).
const SQUATTED: u32 = 65533;

fn skipped(test: &str) -> bool {
    if is_root() {
        return false;
    }
    eprintln!("privacy::{test} skipped: needs root to act as another user");
    true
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
        root.clone(),
    ];
    targets.extend(segments.iter().cloned());
    let files = targets.iter().filter(|p| !p.is_dir()).count();
    let attempts = targets.len() + files; // a read and a write per file, a listing per directory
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
    let stale = Removed(PathBuf::from(format!(
        "/dev/shm/rb_up-{}-0-00000000_privacy-test",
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
}

#[test]
fn an_iceoryx2_root_squatted_by_another_user_is_refused_on_one_line() {
    if skipped("an_iceoryx2_root_squatted_by_another_user_is_refused_on_one_line") {
        return;
    }
    let root = ipc_root_of(SQUATTED);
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
