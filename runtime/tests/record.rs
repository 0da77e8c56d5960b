//! `robrl up --record`: a real run recorded over iceoryx2, read back with the `mcap` crate's
//! reader ([`Recording`]); the returns equal the unrecorded run's; a recorder killed mid-run
//! leaves a file that reads up to its last complete chunk; a bad path is one line.

use std::time::{Duration, Instant};

use robrl_runtime::record::Recording;
use robrl_runtime::record::Topic;
use robrl_runtime::wire::{ActionMsg, EpisodeDone, Observation, Stream};

mod support;
use support::{
    RUN_LIMIT, assert_success, finish, journal_records, otd_run, returns, robrl, spawn_up_quiet,
};

#[test]
fn a_recorded_run_reads_back_whole_and_returns_what_the_unrecorded_run_does() {
    let dir = tempfile::tempdir().unwrap();
    let (plain, plain_out) = otd_run(dir.path(), "plain", 2, "");
    let output = finish(spawn_up_quiet(&plain, &[]));
    assert_success(&output, "robrl up");
    let (recorded, recorded_out) = otd_run(dir.path(), "recorded", 2, "");
    let file = dir.path().join("run.mcap");
    let output = finish(spawn_up_quiet(
        &recorded,
        &["--record", file.to_str().unwrap()],
    ));
    assert_success(&output, "robrl up --record");
    let want = returns(&plain_out.join("results.json"));
    assert_eq!(returns(&recorded_out.join("results.json")), want);

    let recording = Recording::open(&file).expect("the recording reads");
    assert_eq!(recording.damage, None, "a finished recording is whole");
    assert_eq!(recording.channels.len(), Topic::all().count());
    for channel in recording.channels.values() {
        assert!(!channel.schema.is_empty(), "{} has a schema", channel.topic);
    }
    let config = &recording.run_metadata().expect("robrl.run")["config"];
    assert!(config.contains("seed = 3"), "{config}");
    let done: Vec<(u64, EpisodeDone)> = recording
        .decode(Topic::Stream(Stream::EpisodeDone))
        .unwrap();
    let got: Vec<f64> = done.iter().map(|(_, d)| d.ret).collect();
    assert_eq!(got, want, "the recorded episode returns");
    let steps: u32 = done.iter().map(|(_, d)| d.steps).sum();
    let actions: Vec<(u64, ActionMsg)> = recording.decode(Topic::Stream(Stream::Action)).unwrap();
    let mut keys: Vec<(u32, u32)> = actions.iter().map(|(_, a)| (a.episode, a.step)).collect();
    keys.dedup();
    assert_eq!(keys.len(), steps as usize, "one action per step");
    assert!(
        actions.iter().all(|(_, a)| !a.root.is_empty()),
        "root statistics"
    );
    let observations: Vec<(u64, Observation)> = recording
        .decode(Topic::Stream(Stream::Observation))
        .unwrap();
    assert!(observations.len() >= steps as usize);
    let counts = recording.counts();
    for topic in [
        Topic::Stream(Stream::DepthFrame),
        Topic::Stream(Stream::RgbFrame),
        Topic::Stream(Stream::Belief),
        Topic::Stream(Stream::Heartbeat),
        Topic::Supervisor,
        Topic::Timing,
    ] {
        let id = recording.channel_of(&topic.name()).unwrap();
        assert!(counts[&id] > 0, "{topic:?} has messages");
    }

    // `robrl replay`: the recording replays identically; a tampered action is named.
    let stdout = succeeded("replay", &file, &[]);
    assert!(
        stdout.contains("every action equals the recording's; 2 episode digest(s) equal"),
        "{stdout}"
    );
    let bytes = std::fs::read(&file).unwrap();
    let first = actions[0].1.action;
    let needle = format!("\"action\":{first},\"simulations\"");
    let at = bytes
        .windows(needle.len())
        .position(|w| w == needle.as_bytes())
        .expect("the first action's JSON");
    let mut tampered = bytes.clone();
    tampered[at + 9] = b'0' + ((first + 1) % 4) as u8;
    let bad = dir.path().join("tampered.mcap");
    std::fs::write(&bad, tampered).unwrap();
    let stdout = diverged(&bad, &[]);
    assert!(
        stdout.contains(&format!(
            "diverged at episode 0 step 0: action {} recorded",
            (first + 1) % 4
        )),
        "{stdout}"
    );
    // `--from-step`: episode 0 and two steps of episode 1 only rebuild the belief.
    let stdout = succeeded("replay", &file, &["--from-step", "1:2"]);
    let first_steps = done[0].1.steps as usize;
    assert!(
        stdout.contains(&format!(
            "belief rebuilt from {} recorded step(s)",
            first_steps + 2
        )),
        "{stdout}"
    );
    assert!(
        stdout.contains(&format!(
            "replayed {} step(s): every action equals the recording's; 2 episode digest(s) equal",
            steps as usize - first_steps - 2
        )),
        "{stdout}"
    );
    // The tampered first action is caught while rebuilding: episode 0 ends in another belief.
    let stdout = diverged(&bad, &["--from-step", "1:0"]);
    assert!(
        stdout.contains("diverged while rebuilding the belief at episode 0 step")
            && stdout.contains("belief digest after episode 0"),
        "{stdout}"
    );
    // `--snapshot`: the learner's snapshot after episode 0 (the older generation) starts the
    // replay at episode 1; the tampered recording's journal is not the one it was taken after.
    let snap = recorded_out.join("belief.snap.prev");
    let snap = snap.to_str().unwrap();
    let stdout = succeeded("replay", &file, &["--snapshot", snap]);
    assert!(
        stdout.contains("learner restored from the snapshot at episode 1 step 0")
            && stdout.contains(&format!(
                "replayed {} step(s): every action equals the recording's; 1 episode digest(s) equal",
                steps as usize - first_steps
            )),
        "{stdout}"
    );
    assert_one_line_error(
        &robrl_on("replay", &bad, &["--snapshot", snap]),
        "not of this recording's run: the journal's first",
    );
    for (args, want) in [
        (
            vec!["--from-step", "7:0"],
            "--from-step 7:0: no such step is recorded",
        ),
        (
            vec!["--snapshot", snap, "--from-step", "0:3"],
            "--from-step 0:3 is before the snapshot's step 1:0",
        ),
        (
            vec!["--snapshot", file.to_str().unwrap()],
            "not a robrl snapshot of format",
        ),
    ] {
        assert_one_line_error(&robrl_on("replay", &file, &args), want);
    }
    // `robrl inspect --step`: the particles per prior member, each named by its hypothesis.
    let stdout = succeeded("inspect", &file, &["--step", "0:0"]);
    let line = stdout
        .lines()
        .find(|l| l.starts_with("particles per prior member: "))
        .unwrap_or_else(|| panic!("{stdout}"));
    let counted: u32 = line
        .split(", ")
        .map(|part| part.rsplit(": ").next().unwrap().parse::<u32>().unwrap())
        .sum();
    assert!(line.contains("m1 (0,2,1): "), "{line}");
    assert_eq!(counted, 48, "every particle counted once: {line}");
    // `robrl inspect` reads it and says what is in it.
    let stdout = succeeded("inspect", &file, &[]);
    assert!(stdout.contains("episodes: 2"), "{stdout}");
    assert!(
        stdout.contains("/robrl/depth_frame    foxglove.RawImage"),
        "{stdout}"
    );
}

#[test]
fn a_run_with_online_steps_and_update_chunks_replays_as_it_learned() {
    // The learner's own update settings are the recording's too: a replay that updated with
    // the paper's defaults diverges at the first step the learned networks decide.
    let dir = tempfile::tempdir().unwrap();
    let (path, _) = otd_run(dir.path(), "learned", 2, "");
    let text = std::fs::read_to_string(&path).unwrap();
    let text = text.replacen(
        "attempts = 32\n",
        "attempts = 32\nupdate_chunks = 2\nonline_steps = 2\nonline_lr = 0.01\n",
        1,
    );
    assert!(text.contains("update_chunks = 2"), "{text}");
    std::fs::write(&path, text).unwrap();
    let file = dir.path().join("learned.mcap");
    let output = finish(spawn_up_quiet(&path, &["--record", file.to_str().unwrap()]));
    assert_success(&output, "robrl up --record");
    let stdout = succeeded("replay", &file, &[]);
    assert!(
        stdout.contains("every action equals the recording's; 2 episode digest(s) equal"),
        "{stdout}"
    );
}

#[test]
fn a_continued_run_keeps_the_earlier_recording_and_its_own_is_refused_by_replay() {
    // The same out and the same recording path, one episode then two: the second `robrl up`
    // continues the run (episode 1 on) and records over the first recording's path, named by
    // the config's `record.file` this time (a `--record` flag would override it).
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("run.mcap");
    let (one, _) = otd_run(dir.path(), "run", 1, "");
    let output = finish(spawn_up_quiet(&one, &["--record", file.to_str().unwrap()]));
    assert_success(&output, "robrl up --record (1 episode)");
    let first = std::fs::read(&file).unwrap();
    let key = format!("\n[record]\nfile = {:?}\n", file.to_str().unwrap());
    let (two, _) = otd_run(dir.path(), "run", 2, &key);
    let output = finish(spawn_up_quiet(&two, &[]));
    assert_success(
        &output,
        "robrl up with record.file (continued to 2 episodes)",
    );
    let kept: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("run.earlier-"))
        })
        .collect();
    assert_eq!(kept.len(), 1, "the first recording kept aside: {kept:?}");
    assert_eq!(std::fs::read(&kept[0]).unwrap(), first, "kept whole");
    succeeded("replay", &kept[0], &[]);
    assert_one_line_error(
        &robrl_on("replay", &file, &[]),
        "the recording starts at episode 1 step 0",
    );
}

#[test]
fn a_truncated_recording_is_one_line_for_inspect_and_replay() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.mcap");
    std::fs::write(&junk, b"\x89MCAP0\r\n\x01garbage").unwrap();
    for command in ["inspect", "replay"] {
        let output = robrl().arg(command).arg(&junk).output().unwrap();
        assert!(!output.status.success(), "{command}");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(stderr.lines().count(), 1, "{command}: {stderr}");
        assert!(
            stderr.contains("not an MCAP recording"),
            "{command}: {stderr}"
        );
    }
}

#[test]
fn a_recorder_killed_mid_run_leaves_a_file_that_reads_to_its_last_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let (path, out) = otd_run(dir.path(), "killed", 3, "");
    let file = dir.path().join("killed.mcap");
    let mut child = spawn_up_quiet(&path, &["--record", file.to_str().unwrap()]);
    let started = Instant::now();
    while journal_records(&out) < 6 && started.elapsed() < RUN_LIMIT {
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().expect("SIGKILL robrl up");
    let _ = child.wait();
    let recording = Recording::open(&file).expect("a killed recording still reads");
    assert!(recording.damage.is_some(), "it has no footer");
    let observations: Vec<(u64, Observation)> = recording
        .decode(Topic::Stream(Stream::Observation))
        .expect("every message that reads decodes");
    assert!(
        !observations.is_empty(),
        "the steps before the kill are there"
    );
    assert!(recording.run_metadata().is_some());
}

#[test]
fn a_recording_that_cannot_be_created_is_one_line_and_no_run() {
    let dir = tempfile::tempdir().unwrap();
    let (path, out) = otd_run(dir.path(), "nowhere", 1, "");
    let output = finish(spawn_up_quiet(
        &path,
        &["--record", "/nonexistent/dir/run.mcap"],
    ));
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    let errors: Vec<&str> = stderr.lines().filter(|l| l.contains("error")).collect();
    assert!(
        errors
            .iter()
            .any(|l| l.contains("creating the recording /nonexistent/dir/run.mcap")),
        "{stderr}"
    );
    assert!(!out.join("results.json").exists());
}

/// Asserts `output` failed with exit 1 and one stderr line containing `want`.
fn assert_one_line_error(output: &std::process::Output, want: &str) {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{want}: {stderr}");
    assert_eq!(stderr.lines().count(), 1, "{want}: {stderr}");
    assert!(stderr.contains(want), "{want}: {stderr}");
}

/// `robrl COMMAND FILE ARGS..`, its output.
fn robrl_on(command: &str, file: &std::path::Path, args: &[&str]) -> std::process::Output {
    robrl().arg(command).arg(file).args(args).output().unwrap()
}

/// The stdout of `robrl COMMAND FILE ARGS..`, which must succeed.
fn succeeded(command: &str, file: &std::path::Path, args: &[&str]) -> String {
    let output = robrl_on(command, file, args);
    assert_success(
        &output,
        &format!("robrl {command} {} {args:?}", file.display()),
    );
    String::from_utf8_lossy(&output.stdout).into_owned()
}

/// The stdout of `robrl replay FILE ARGS..`, which must find a divergence (exit 1).
fn diverged(file: &std::path::Path, args: &[&str]) -> String {
    let output = robrl_on("replay", file, args);
    assert_eq!(output.status.code(), Some(1), "{args:?}");
    String::from_utf8_lossy(&output.stdout).into_owned()
}
