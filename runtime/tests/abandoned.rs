//! A service whose creator was killed half way (its static config written but never finished:
//! still mode 0600, iceoryx2's "being created" mark) no longer blocks the run: the next open
//! finds it abandoned, removes it and creates the service anew. Before, every open failed with
//! `HangsInCreation` for ever and the actors of the service crash-looped (a chaos campaign's
//! world+perception pair kill at an actor's start froze a run this way).

use std::os::unix::fs::PermissionsExt;
use std::path::PathBuf;
use std::time::{Duration, SystemTime};

use robrl_runtime::transport::Transport;
use robrl_runtime::transport::iceoryx2::Iceoryx2Transport;
use robrl_runtime::wire::services::{ipc_root, remove_run_files};
use robrl_runtime::wire::{RunPrefix, Stream};

/// The run's static service files under the iceoryx2 root, with their bytes.
fn static_files(prefix: &RunPrefix) -> Vec<(PathBuf, Vec<u8>)> {
    let dir = ipc_root(prefix).expect("a root").path.join("services");
    let mut files: Vec<(PathBuf, Vec<u8>)> = std::fs::read_dir(&dir)
        .expect("the services directory")
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with(&prefix.file_prefix()))
        })
        .map(|p| {
            let bytes = std::fs::read(&p).expect("reads");
            (p, bytes)
        })
        .collect();
    files.sort();
    files
}

#[test]
fn a_service_left_half_created_by_a_killed_creator_is_created_again() {
    let prefix = RunPrefix::unique("abandoned").expect("a prefix");
    // A subscriber of the planner's requests creates the service (and its event services).
    let files = {
        let mut endpoint = Iceoryx2Transport::open(&prefix, "first").expect("opens");
        endpoint.subscribe(Stream::PlanRequest).expect("subscribes");
        static_files(&prefix)
    };
    assert!(
        !files.is_empty(),
        "the service's static config exists while it is open"
    );
    // Its last port gone, the service is removed; now put back what a creator killed between
    // writing the static config and finishing it leaves: the file, still marked, long ago.
    for (path, bytes) in &files {
        let _ = std::fs::remove_file(path);
        std::fs::write(path, bytes).expect("writes");
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600)).expect("marks");
        let old = SystemTime::now() - Duration::from_secs(30);
        let file = std::fs::File::options()
            .write(true)
            .open(path)
            .expect("opens");
        file.set_modified(old).expect("ages");
    }
    let mut endpoint = Iceoryx2Transport::open(&prefix, "second").expect("opens");
    endpoint
        .subscribe(Stream::PlanRequest)
        .expect("the abandoned service is created again, not refused as hanging in creation");
    let finished = static_files(&prefix);
    assert!(!finished.is_empty());
    for (path, _) in &finished {
        let mode = std::fs::metadata(path)
            .expect("exists")
            .permissions()
            .mode()
            & 0o777;
        assert_eq!(mode, 0o400, "{} is a finished service now", path.display());
    }
    drop(endpoint);
    remove_run_files(&prefix).expect("cleans up");
}
