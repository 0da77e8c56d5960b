//! `robrl status` and `robrl stop`: clients of the control endpoint of a running `robrl up`
//! ([`crate::supervisor::control`]).
//!
//! Guarantees:
//! - The run is found from its output directory the way `robrl up` names its socket (the
//!   directory made absolute, in this user's runtime directory, else in the service's,
//!   [`SERVICE_RUNTIME_DIR`]), or from `--socket`. Given neither `--out`, `--config` nor
//!   `--socket`, and with no run on the default output directory, the one run whose socket is
//!   in either runtime directory is taken (an operator's bare `robrl status` finds the
//!   service); several are refused, listing them.
//! - Nothing listening is one line naming the output directory and the socket path, and a
//!   non-zero exit; a config that does not load is the config's one line.
//! - `robrl stop` returns once the socket is gone (the supervisor has stopped every actor), or
//!   fails after `--wait-secs`.

use std::path::PathBuf;
use std::time::Duration;

use crate::cli::{ControlTarget, StatusArgs, StopArgs};
use crate::experiment::UsageError;
use crate::supervisor::control::{
    ControlError, Reply, Request, absolute_out, request, socket_in, wait_gone,
};
use crate::supervisor::status::render;

/// Why `robrl status` or `robrl stop` failed.
#[derive(Debug, thiserror::Error)]
pub enum ServiceCliError {
    /// A bad argument or config.
    #[error(transparent)]
    Usage(#[from] UsageError),
    /// The control socket.
    #[error(transparent)]
    Control(#[from] ControlError),
    /// The reply was not what the request asks for.
    #[error("control socket {}: an unexpected reply", path.display())]
    Unexpected {
        /// The socket.
        path: PathBuf,
    },
    /// The run did not stop in time.
    #[error("robrl up (pid {pid}) on {} has not stopped within {secs} s (its socket {} is still there)", out.display(), socket.display())]
    NotStopped {
        /// The supervisor.
        pid: u32,
        /// The output directory.
        out: PathBuf,
        /// The socket.
        socket: PathBuf,
        /// The wait.
        secs: u64,
    },
}

/// The runtime directory the unit gives the service (`RuntimeDirectory=robrl`): where an
/// operator's `robrl status` also looks.
pub const SERVICE_RUNTIME_DIR: &str = "/run/robrl";

/// The runtime directories a client looks in: this user's, then the service's.
fn runtime_dirs() -> Vec<crate::rundir::RuntimeDir> {
    let own = crate::rundir::RuntimeDir::resolve();
    let service = crate::rundir::RuntimeDir {
        path: SERVICE_RUNTIME_DIR.into(),
        origin: crate::rundir::Origin::Systemd,
    };
    if own.path == service.path {
        vec![own]
    } else {
        vec![own, service]
    }
}

/// The control sockets in `dirs` (`control-*.sock`), sorted; unreadable directories give none.
fn sockets_in(dirs: &[crate::rundir::RuntimeDir]) -> Vec<PathBuf> {
    let mut found: Vec<PathBuf> = dirs
        .iter()
        .filter_map(|dir| std::fs::read_dir(&dir.path).ok())
        .flatten()
        .filter_map(Result::ok)
        .map(|entry| entry.path())
        .filter(|path| {
            path.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("control-") && n.ends_with(".sock"))
        })
        .collect();
    found.sort();
    found
}

/// The output directory a socket's run reports, if it answers.
fn out_of(socket: &std::path::Path) -> Option<PathBuf> {
    match request(socket, socket, Request::Status).ok()? {
        Reply::Status { status, .. } => Some(status.run.out.clone()),
        _ => None,
    }
}

/// The output directory (absolute) and the socket of `target`.
pub fn resolve(target: &ControlTarget) -> Result<(PathBuf, PathBuf), UsageError> {
    let named = target.out.is_some() || target.config.is_some() || target.socket.is_some();
    let out = match &target.out {
        Some(out) => out.clone(),
        None => {
            crate::config::Config::load(target.config.as_deref(), &Default::default())
                .map_err(|e| UsageError::new("config", e.to_string()))?
                .run
                .out
        }
    };
    let absolute = absolute_out(&out);
    if let Some(socket) = &target.socket {
        return Ok((absolute, socket.clone()));
    }
    let dirs = runtime_dirs();
    let own = socket_in(&dirs[0], nix::unistd::geteuid().as_raw(), &absolute);
    if own.exists() {
        return Ok((absolute, own));
    }
    if let Some(service) = dirs[1..]
        .iter()
        .map(|dir| dir.control_socket(&absolute))
        .find(|socket| socket.exists())
    {
        return Ok((absolute, service));
    }
    if !named {
        let live: Vec<(PathBuf, PathBuf)> = sockets_in(&dirs)
            .into_iter()
            .filter_map(|socket| out_of(&socket).map(|out| (out, socket)))
            .collect();
        match live.as_slice() {
            [] => {}
            [(out, socket)] => return Ok((out.clone(), socket.clone())),
            several => {
                let list: Vec<String> = several
                    .iter()
                    .map(|(out, socket)| format!("{} ({})", out.display(), socket.display()))
                    .collect();
                return Err(UsageError::new(
                    "--out",
                    format!(
                        "{} robrl up are running: name one with --out or --socket: {}",
                        several.len(),
                        list.join(", ")
                    ),
                ));
            }
        }
    }
    Ok((absolute, own))
}

/// `robrl status`: the table (or the JSON) to print.
pub fn status(args: &StatusArgs) -> Result<String, ServiceCliError> {
    let (out, socket) = resolve(&args.target)?;
    match request(&out, &socket, Request::Status)? {
        Reply::Status { status, .. } if args.json => {
            let json =
                serde_json::to_string_pretty(&status).map_err(|_| ServiceCliError::Unexpected {
                    path: socket.clone(),
                })?;
            Ok(format!("{json}\n"))
        }
        Reply::Status { status, .. } => Ok(render(&status)),
        _ => Err(ServiceCliError::Unexpected { path: socket }),
    }
}

/// `robrl stop`: asks, waits, and returns the line to print.
pub fn stop(args: &StopArgs) -> Result<String, ServiceCliError> {
    let (out, socket) = resolve(&args.target)?;
    let Reply::Stopping {
        pid, episodes_done, ..
    } = request(&out, &socket, Request::Stop)?
    else {
        return Err(ServiceCliError::Unexpected { path: socket });
    };
    if !wait_gone(&socket, Duration::from_secs(args.wait_secs)) {
        return Err(ServiceCliError::NotStopped {
            pid,
            out,
            socket,
            secs: args.wait_secs,
        });
    }
    Ok(format!(
        "robrl up (pid {pid}) on {} stopped after {episodes_done} episode(s); the journal is kept: run the same robrl up again to resume\n",
        out.display()
    ))
}
