//! `robrl status` and `robrl stop`: clients of the control endpoint of a running `robrl up`
//! ([`crate::supervisor::control`]).
//!
//! Guarantees:
//! - The run is found from its output directory the way `robrl up` names its socket (the
//!   directory made absolute, in this user's runtime directory), or from `--socket`.
//! - Nothing listening is one line naming the output directory and the socket path, and a
//!   non-zero exit; a config that does not load is the config's one line.
//! - `robrl stop` returns once the socket is gone (the supervisor has stopped every actor), or
//!   fails after `--wait-secs`.

use std::path::PathBuf;
use std::time::Duration;

use crate::cli::{ControlTarget, StatusArgs, StopArgs};
use crate::experiment::UsageError;
use crate::supervisor::control::{
    ControlError, Reply, Request, absolute_out, request, socket_of, wait_gone,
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

/// The output directory (absolute) and the socket of `target`.
pub fn resolve(target: &ControlTarget) -> Result<(PathBuf, PathBuf), UsageError> {
    let out = match &target.out {
        Some(out) => out.clone(),
        None => {
            crate::config::Config::load(target.config.as_deref(), &Default::default())
                .map_err(|e| UsageError::new("config", e.to_string()))?
                .run
                .out
        }
    };
    let socket = target.socket.clone().unwrap_or_else(|| socket_of(&out));
    Ok((absolute_out(&out), socket))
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
