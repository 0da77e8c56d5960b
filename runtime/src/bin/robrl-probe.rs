//! `robrl-probe`: a test-only intruder for `runtime/tests/privacy.rs`, run as another user
//! against a live run. It is not part of the service and never touches a run of its own user.
//!
//! `robrl-probe PATH...` tries to read and to write every file (opened read-only, then
//! write-only without creating or truncating) and to list every directory;
//! `robrl-probe --publish ROOT PREFIX` tries to publish on the run's `action` stream through
//! the iceoryx2 root `ROOT`. Each attempt prints one line, `<attempt> <target>: denied: <why>`
//! or `<attempt> <target>: ALLOWED`. Exit status: 0 when every attempt was denied, 1 when one
//! was allowed, 2 on bad arguments.

use std::fs::OpenOptions;
use std::io::ErrorKind;
use std::path::Path;
use std::process::ExitCode;

use iceoryx2::prelude::*;
use robrl_runtime::wire::services::{self, CONTROL_INITIAL_BYTES};
use robrl_runtime::wire::{RunPrefix, Stream};

/// One attempt's outcome.
enum Attempt {
    Denied(String),
    Allowed,
}

fn report(what: &str, target: &str, attempt: Attempt) -> bool {
    match attempt {
        Attempt::Denied(why) => {
            println!("{what} {target}: denied: {why}");
            false
        }
        Attempt::Allowed => {
            println!("{what} {target}: ALLOWED");
            true
        }
    }
}

fn io_attempt<T>(result: std::io::Result<T>) -> Attempt {
    match result {
        Ok(_) => Attempt::Allowed,
        Err(e) if e.kind() == ErrorKind::PermissionDenied => {
            Attempt::Denied(format!("permission denied ({e})"))
        }
        Err(e) => Attempt::Denied(format!("other error ({e})")),
    }
}

/// Tries to read, write or list `path`; true when something was allowed.
fn probe_path(path: &Path) -> bool {
    let target = path.display().to_string();
    if path.is_dir() {
        return report("list", &target, io_attempt(std::fs::read_dir(path)));
    }
    let read = report("read", &target, io_attempt(std::fs::File::open(path)));
    let write = report(
        "write",
        &target,
        io_attempt(OpenOptions::new().write(true).open(path)),
    );
    read || write
}

/// Tries to publish on the `action` stream of `prefix` through the iceoryx2 root `root`.
fn publish(root: &Path, prefix: &str) -> Result<(), String> {
    let prefix = RunPrefix::new(prefix).map_err(|e| e.to_string())?;
    let cfg = services::iceoryx_config_at(&prefix, root).map_err(|e| e.to_string())?;
    let node = NodeBuilder::new()
        .config(&cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| format!("creating a node: {e:?}"))?;
    let service = services::open_control(&node, &prefix, Stream::Action)
        .map_err(|e| format!("opening the service: {e}"))?;
    let publisher = service
        .publisher_builder()
        .initial_max_slice_len(CONTROL_INITIAL_BYTES)
        .allocation_strategy(AllocationStrategy::PowerOfTwo)
        .create()
        .map_err(|e| format!("creating a publisher: {e:?}"))?;
    let sample = publisher
        .loan_slice_uninit(1)
        .map_err(|e| format!("loaning: {e:?}"))?;
    sample
        .write_from_fn(|_| 0xff)
        .send()
        .map_err(|e| format!("sending: {e:?}"))?;
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let allowed = match args.as_slice() {
        [flag, root, prefix] if flag == "--publish" => {
            let target = format!("{root} {prefix}");
            let attempt = match publish(Path::new(root), prefix) {
                Ok(()) => Attempt::Allowed,
                Err(why) => Attempt::Denied(why),
            };
            report("publish", &target, attempt)
        }
        [] => {
            eprintln!("usage: robrl-probe PATH... | robrl-probe --publish ROOT PREFIX");
            return ExitCode::from(2);
        }
        // Every path is probed, also after one was allowed.
        paths => paths.iter().filter(|p| probe_path(Path::new(p))).count() > 0,
    };
    if allowed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}
