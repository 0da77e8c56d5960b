//! `deploy/install.sh` and `deploy/robrl.service` as an operator meets them: staged into a
//! `--destdir`, an install puts the binary, the unit and the config in place and says how to
//! use the staged tree (not "Start with: systemctl start robrl"); a second install changes
//! nothing; `--uninstall` leaves the tree as it was before the install, except an edited config
//! and the run's data, which only `--purge` removes; `--dry-run` changes nothing, installing or
//! uninstalling. The unit passes `systemd-analyze verify` and rates <= 4.0 in
//! `systemd-analyze security --offline=yes` (skipped, with a line on stderr, without systemd).

use std::collections::BTreeMap;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod support;
use support::assert_success;

/// The repository's `deploy/` directory.
fn deploy_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the workspace")
        .join("deploy")
}

/// `deploy/install.sh ARGS --destdir DEST --binary <the robrl under test>`, run to its end.
fn install(dest: &Path, args: &[&str]) -> Output {
    let output = Command::new("bash")
        .arg(deploy_dir().join("install.sh"))
        .args(args)
        .arg("--destdir")
        .arg(dest)
        .arg("--binary")
        .arg(env!("CARGO_BIN_EXE_robrl"))
        .output()
        .expect("install.sh runs");
    assert_success(&output, &format!("install.sh {args:?}"));
    output
}

fn stdout(output: &Output) -> String {
    String::from_utf8_lossy(&output.stdout).into_owned()
}

/// Every entry under `root` (relative path -> mode and, for files, content).
fn tree(root: &Path) -> BTreeMap<PathBuf, (u32, Option<Vec<u8>>)> {
    let mut entries = BTreeMap::new();
    let mut pending = vec![root.to_path_buf()];
    while let Some(dir) = pending.pop() {
        for entry in std::fs::read_dir(&dir).expect("lists").flatten() {
            let path = entry.path();
            let meta = std::fs::symlink_metadata(&path).expect("stat");
            let content = if meta.is_dir() {
                pending.push(path.clone());
                None
            } else {
                Some(std::fs::read(&path).expect("reads"))
            };
            let relative = path.strip_prefix(root).expect("below").to_path_buf();
            entries.insert(relative, (meta.permissions().mode() & 0o7777, content));
        }
    }
    entries
}

const BINARY: &str = "usr/local/bin/robrl";
const UNIT: &str = "etc/systemd/system/robrl.service";
const CONFIG: &str = "etc/robrl/robrl.toml";

#[test]
fn a_staged_install_puts_the_files_in_place_and_says_how_to_use_them() {
    let dest = tempfile::tempdir().expect("tempdir");
    let text = stdout(&install(dest.path(), &[]));
    let staged = tree(dest.path());
    let mode = |p: &str| staged.get(Path::new(p)).map(|(m, _)| *m);
    assert_eq!(
        (mode(BINARY), mode(UNIT), mode(CONFIG)),
        (Some(0o755), Some(0o644), Some(0o644))
    );
    let read = |p: &str| std::fs::read(dest.path().join(p)).expect("reads");
    assert_eq!(
        read(BINARY),
        std::fs::read(env!("CARGO_BIN_EXE_robrl")).expect("reads")
    );
    let default = std::fs::read_to_string(deploy_dir().join("robrl.toml")).expect("reads");
    assert!(default.contains("\nepisodes = 5\n"), "{default}");
    assert_eq!(
        String::from_utf8(read(CONFIG)).expect("text"),
        default.replace("\nepisodes = 5\n", "\nepisodes = \"unbounded\"\n"),
        "the service's config is the default one, lifelong"
    );
    let unit = String::from_utf8(read(UNIT)).expect("text");
    assert!(unit.contains("\nExecStart=/usr/local/bin/robrl up --config /etc/robrl/robrl.toml\n"));
    for file in [BINARY, UNIT, CONFIG] {
        let line = format!("installing: {}", dest.path().join(file).display());
        assert!(text.lines().any(|l| l == line), "{line} in:\n{text}");
    }
    assert!(
        !text.contains("Start with"),
        "no live-system advice when staging:\n{text}"
    );
    assert!(text.contains(&format!("done: staged under {}", dest.path().display())));
    assert!(text.contains("skipped under --destdir: systemctl daemon-reload"));
    assert!(text.contains("skipped under --destdir: system user robrl"));
}

#[test]
fn a_second_install_changes_nothing() {
    let dest = tempfile::tempdir().expect("tempdir");
    install(dest.path(), &[]);
    let before = tree(dest.path());
    let text = stdout(&install(dest.path(), &[]));
    assert_eq!(tree(dest.path()), before);
    assert!(!text.contains("installing:"), "{text}");
    for file in [BINARY, UNIT, CONFIG] {
        let line = format!("unchanged: {}", dest.path().join(file).display());
        assert!(text.lines().any(|l| l == line), "{line} in:\n{text}");
    }
}

#[test]
fn an_uninstall_leaves_the_tree_as_before_except_an_edited_config_and_the_data() {
    let dest = tempfile::tempdir().expect("tempdir");
    // Something of the machine's own next to robrl's files: never touched.
    std::fs::create_dir_all(dest.path().join("etc/systemd/system")).expect("mkdir");
    std::fs::write(dest.path().join("etc/systemd/system/other.service"), b"x").expect("writes");
    let before = tree(dest.path());

    install(dest.path(), &[]);
    let text = stdout(&install(dest.path(), &["--uninstall"]));
    assert_eq!(
        tree(dest.path()),
        before,
        "an unedited install goes whole:\n{text}"
    );
    assert!(text.contains(&format!(
        "done: removed robrl from the staging tree {}",
        dest.path().display()
    )));
    let again = stdout(&install(dest.path(), &["--uninstall"]));
    assert_eq!(
        tree(dest.path()),
        before,
        "uninstalling nothing removes nothing"
    );
    assert!(!again.contains("removing:"), "{again}");

    // An edited config and the run's data stay; the new default next to the config goes.
    install(dest.path(), &[]);
    let config = dest.path().join(CONFIG);
    std::fs::write(&config, b"[run]\nepisodes = 7\n").expect("edits");
    install(dest.path(), &[]);
    assert!(dest.path().join("etc/robrl/robrl.toml.default").exists());
    let data = dest.path().join("var/lib/robrl/out/run/journal.bin");
    std::fs::create_dir_all(data.parent().expect("parent")).expect("mkdir");
    std::fs::write(&data, b"what the robot learned").expect("writes");
    let text = stdout(&install(dest.path(), &["--uninstall"]));
    assert!(text.contains(&format!(
        "kept: {} (edited; --purge removes it)",
        config.display()
    )));
    assert!(text.contains("kept: ") && text.contains("var/lib/robrl/ (the run's data"));
    let mut expected = before.clone();
    for (path, entry) in tree(dest.path()) {
        if path.starts_with("etc/robrl") || path.starts_with("var") {
            expected.insert(path, entry);
        }
    }
    assert_eq!(tree(dest.path()), expected);
    assert_eq!(
        std::fs::read(&config).expect("kept"),
        b"[run]\nepisodes = 7\n"
    );
    assert!(!dest.path().join("etc/robrl/robrl.toml.default").exists());
    assert!(data.exists());

    install(dest.path(), &["--purge"]);
    assert_eq!(
        tree(dest.path()),
        before,
        "--purge removes the config and the data too"
    );
}

#[test]
fn a_dry_run_changes_nothing_installing_or_uninstalling() {
    let dest = tempfile::tempdir().expect("tempdir");
    let text = stdout(&install(dest.path(), &["--dry-run"]));
    assert!(tree(dest.path()).is_empty(), "{text}");
    assert!(text.contains("dry run: nothing was changed"));
    assert!(text.contains("+ install -D -m 0755"), "{text}");

    install(dest.path(), &[]);
    let installed = tree(dest.path());
    for args in [&["--uninstall", "--dry-run"][..], &["--purge", "--dry-run"]] {
        let text = stdout(&install(dest.path(), args));
        assert_eq!(tree(dest.path()), installed, "{args:?}:\n{text}");
        let rm = format!("+ rm -f {}", dest.path().join(BINARY).display());
        assert!(text.lines().any(|l| l == rm), "{rm} in:\n{text}");
        assert!(text.contains("dry run: nothing was changed"));
    }
}

/// `systemd-analyze`, or `None` (said on stderr) when this machine has none.
fn systemd_analyze(test: &str) -> Option<Command> {
    let found = Command::new("systemd-analyze")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !found {
        eprintln!("deploy::{test} skipped: systemd-analyze is not installed");
        return None;
    }
    Some(Command::new("systemd-analyze"))
}

/// The unit with its `ExecStart=` pointing at the binary under test (verify wants it to exist).
fn unit_for_analysis(dir: &Path) -> PathBuf {
    let unit = std::fs::read_to_string(deploy_dir().join("robrl.service")).expect("reads");
    let path = dir.join("robrl.service");
    std::fs::write(
        &path,
        unit.replace("/usr/local/bin/robrl", env!("CARGO_BIN_EXE_robrl")),
    )
    .expect("writes");
    path
}

#[test]
fn the_unit_verifies_and_its_exposure_is_at_most_4() {
    let test = "the_unit_verifies_and_its_exposure_is_at_most_4";
    let Some(mut verify) = systemd_analyze(test) else {
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let unit = unit_for_analysis(dir.path());
    let output = verify.arg("verify").arg(&unit).output().expect("runs");
    assert_success(&output, "systemd-analyze verify");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.trim().is_empty(), "verify complains:\n{stderr}");

    let Some(mut security) = systemd_analyze(test) else {
        return;
    };
    let output = security
        .args(["security", "--offline=yes"])
        .arg(&unit)
        .output()
        .expect("runs");
    let text = stdout(&output);
    let score: f64 = text
        .lines()
        .find_map(|l| l.split("Overall exposure level for robrl.service: ").nth(1))
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no exposure level in:\n{text}"));
    assert!(score <= 4.0, "exposure {score} > 4.0:\n{text}");
}
