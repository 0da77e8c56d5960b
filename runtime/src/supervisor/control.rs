//! The supervisor's control endpoint: a Unix stream socket in the runtime directory
//! ([`crate::rundir`]) that answers `robrl status` and `robrl stop`, and their client.
//!
//! Protocol: one request per connection, one JSON line (`{"cmd":"status"}` or
//! `{"cmd":"stop"}`), one JSON reply ([`Reply`]), then the server closes.
//!
//! Guarantees:
//! - The server runs on a thread of its own and serves a snapshot of the shared status
//!   ([`SharedStatus`]), so no client can wedge the supervisor's loop; a client gets at most
//!   [`IO_TIMEOUT`] per read and write and [`MAX_REQUEST`] bytes, and anything else than a known
//!   request gets an error reply naming what was wrong; the server goes on.
//! - The runtime directory is created `0700` when missing (a directory that exists keeps the
//!   mode it has, e.g. systemd's `RuntimeDirectoryMode=0750`); the socket is made `0660`, so
//!   members of the service's group can use it where the directory lets them.
//! - A socket left by a killed supervisor (nothing listens) is replaced at start; one where
//!   another supervisor listens is refused ([`ControlError::Busy`]).
//! - The socket is removed when the server is dropped (if it is still the one it bound).

use std::io::{Read, Write};
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use super::service::SharedStatus;
use super::status::ServiceStatus;

/// The longest request the server reads.
pub const MAX_REQUEST: usize = 4096;
/// The most bytes read past an oversized request before the server closes.
pub const MAX_DRAIN: usize = 64 << 10;
/// The longest reply the client reads.
pub const MAX_REPLY: u64 = 1 << 20;
/// The longest a read or a write of either side may block.
pub const IO_TIMEOUT: Duration = Duration::from_secs(2);

/// A request.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "cmd", rename_all = "lowercase")]
pub enum Request {
    /// The status.
    Status,
    /// Stop the run cleanly (as SIGTERM does).
    Stop,
}

/// A reply.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Reply {
    /// The status.
    Status {
        /// Always true.
        ok: bool,
        /// The status.
        status: Box<ServiceStatus>,
    },
    /// The stop was accepted: the run stops.
    Stopping {
        /// Always true.
        ok: bool,
        /// The supervisor's pid.
        pid: u32,
        /// Episodes finished so far.
        episodes_done: u64,
    },
    /// The request was not understood.
    Error {
        /// Always false.
        ok: bool,
        /// What was wrong.
        error: String,
    },
}

/// Why the endpoint could not be made or used.
#[derive(Debug, thiserror::Error)]
pub enum ControlError {
    /// The runtime directory or the socket cannot be made.
    #[error("control socket {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// Another supervisor listens on the socket.
    #[error("control socket {}: another robrl up listens on it", path.display())]
    Busy {
        /// The socket.
        path: PathBuf,
    },
    /// Nothing listens.
    #[error("no robrl up running for {} (no socket at {})", out.display(), path.display())]
    NotRunning {
        /// The output directory asked about.
        out: PathBuf,
        /// The socket.
        path: PathBuf,
    },
    /// The reply does not decode.
    #[error("control socket {}: a reply that is not robrl's: {source}", path.display())]
    Reply {
        /// The socket.
        path: PathBuf,
        /// Why.
        #[source]
        source: serde_json::Error,
    },
    /// The server refused the request.
    #[error("control socket {}: {error}", path.display())]
    Refused {
        /// The socket.
        path: PathBuf,
        /// Its words.
        error: String,
    },
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> ControlError + '_ {
    move |source| ControlError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// `out` made absolute the one way `robrl up` and its clients agree on: resolved (symlinks
/// too) when it exists, else joined to the working directory.
pub fn absolute_out(out: &Path) -> PathBuf {
    std::fs::canonicalize(out)
        .or_else(|_| std::path::absolute(out))
        .unwrap_or_else(|_| out.to_path_buf())
}

/// The control socket of the run on `out`, in this process's runtime directory
/// ([`crate::rundir::RuntimeDir::resolve`]), or in the per-uid fallback (`/tmp/robrl-<uid>`)
/// when that path would be too long for a Unix socket (as the iceoryx2 root falls back).
pub fn socket_of(out: &Path) -> PathBuf {
    socket_in(
        &crate::rundir::RuntimeDir::resolve(),
        nix::unistd::geteuid().as_raw(),
        &absolute_out(out),
    )
}

/// [`socket_of`] the absolute `out` in `dir` for `uid` (pure).
pub fn socket_in(dir: &crate::rundir::RuntimeDir, uid: u32, out: &Path) -> PathBuf {
    use crate::rundir::{RuntimeDir, SOCKET_PATH_MAX};
    let socket = dir.control_socket(out);
    if socket.as_os_str().len() <= SOCKET_PATH_MAX {
        return socket;
    }
    RuntimeDir::fallback(uid).control_socket(out)
}

/// Makes `dir` (mode `0700`) when it is missing; an existing one is left as it is, unless it
/// is a symbolic link (in `/tmp`, another user could have made it).
fn ensure_dir(dir: &Path) -> Result<(), ControlError> {
    use std::os::unix::fs::DirBuilderExt;
    match dir.symlink_metadata() {
        Ok(meta) if meta.is_dir() => return Ok(()),
        Ok(_) => {
            return Err(ControlError::Io {
                path: dir.to_path_buf(),
                source: std::io::Error::other("not a directory (a link or a file): refused"),
            });
        }
        Err(_) => {}
    }
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(dir)
        .map_err(io_error(dir))
}

/// What the server answers with.
pub struct Handler {
    /// The status to serve.
    pub status: SharedStatus,
    /// The run's output directory (where the snapshot is).
    pub out: PathBuf,
    /// Asks the supervisor to stop.
    pub stop: Box<dyn Fn() + Send>,
}

impl Handler {
    fn answer(&self, request: &[u8]) -> Reply {
        let text = match std::str::from_utf8(request) {
            Ok(text) => text.trim(),
            Err(_) => return error_reply("a request that is not UTF-8"),
        };
        match serde_json::from_str::<Request>(text) {
            Ok(Request::Status) => Reply::Status {
                ok: true,
                status: Box::new(self.status.snapshot(snapshot_records(&self.out))),
            },
            Ok(Request::Stop) => {
                (self.stop)();
                let status = self.status.snapshot(None);
                Reply::Stopping {
                    ok: true,
                    pid: status.supervisor.pid,
                    episodes_done: status.episodes_done,
                }
            }
            Err(e) => error_reply(&format!(
                "not a request ({e}): expected {{\"cmd\":\"status\"}} or {{\"cmd\":\"stop\"}}"
            )),
        }
    }
}

fn error_reply(error: &str) -> Reply {
    Reply::Error {
        ok: false,
        error: error.to_owned(),
    }
}

/// Journal records covered by the newest belief snapshot in `out`, from its header.
fn snapshot_records(out: &Path) -> Option<u64> {
    crate::store::snapshot::covered_records(&out.join(crate::store::snapshot::CURRENT))
}

/// The running endpoint; dropping it stops the thread and removes the socket.
pub struct ControlServer {
    path: PathBuf,
    inode: u64,
    quit: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl ControlServer {
    /// Listens at `path` (see the module's guarantees for the directory, the mode and a stale
    /// socket) and serves `handler` on a thread.
    pub fn start(path: &Path, handler: Handler) -> Result<Self, ControlError> {
        if let Some(dir) = path.parent() {
            ensure_dir(dir)?;
        }
        if path.symlink_metadata().is_ok() {
            match UnixStream::connect(path) {
                Ok(_) => {
                    return Err(ControlError::Busy {
                        path: path.to_path_buf(),
                    });
                }
                Err(_) => {
                    std::fs::remove_file(path).map_err(io_error(path))?;
                    tracing::info!(path = %path.display(), "replaced a stale control socket");
                }
            }
        }
        let listener = UnixListener::bind(path).map_err(io_error(path))?;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o660))
            .map_err(io_error(path))?;
        let inode = std::fs::metadata(path).map_err(io_error(path))?.ino();
        let quit = Arc::new(AtomicBool::new(false));
        let stop = Arc::clone(&quit);
        let thread = std::thread::Builder::new()
            .name("control".into())
            .spawn(move || serve(&listener, &handler, &stop))
            .map_err(io_error(path))?;
        Ok(Self {
            path: path.to_path_buf(),
            inode,
            quit,
            thread: Some(thread),
        })
    }

    /// The socket.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for ControlServer {
    fn drop(&mut self) {
        self.quit.store(true, Ordering::Relaxed);
        // Wakes the accept; the thread sees `quit` and ends.
        let _ = UnixStream::connect(&self.path);
        if let Some(thread) = self.thread.take()
            && thread.join().is_err()
        {
            tracing::warn!("the control thread panicked");
        }
        let ours = std::fs::metadata(&self.path).is_ok_and(|m| m.ino() == self.inode);
        if ours && let Err(e) = std::fs::remove_file(&self.path) {
            tracing::warn!(path = %self.path.display(), error = %e, "control socket not removed");
        }
    }
}

fn serve(listener: &UnixListener, handler: &Handler, quit: &AtomicBool) {
    for stream in listener.incoming() {
        if quit.load(Ordering::Relaxed) {
            return;
        }
        match stream {
            Ok(stream) => {
                if let Err(e) = serve_one(stream, handler) {
                    tracing::debug!(error = %e, "a control client went away");
                }
            }
            Err(e) => {
                tracing::warn!(error = %e, "control socket accept failed");
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    }
}

/// Reads one request (to a newline, the end of the stream, or [`MAX_REQUEST`] bytes) and
/// writes its reply.
fn serve_one(mut stream: UnixStream, handler: &Handler) -> std::io::Result<()> {
    stream.set_read_timeout(Some(IO_TIMEOUT))?;
    stream.set_write_timeout(Some(IO_TIMEOUT))?;
    let mut request = Vec::new();
    let mut chunk = [0; 512];
    let reply = loop {
        match stream.read(&mut chunk) {
            Ok(0) => break handler.answer(&request),
            Ok(n) => {
                request.extend_from_slice(&chunk[..n]);
                if let Some(end) = request.iter().position(|&b| b == b'\n') {
                    break handler.answer(&request[..end]);
                }
                if request.len() > MAX_REQUEST {
                    break error_reply(&format!("a request longer than {MAX_REQUEST} bytes"));
                }
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                break error_reply(&format!(
                    "no whole request within {} s",
                    IO_TIMEOUT.as_secs()
                ));
            }
            Err(e) => return Err(e),
        }
    };
    let mut line = serde_json::to_vec(&reply).map_err(std::io::Error::other)?;
    line.push(b'\n');
    stream.write_all(&line)?;
    stream.shutdown(std::net::Shutdown::Write)?;
    drain(&mut stream);
    Ok(())
}

/// Reads (without waiting) what a client sent beyond its request, at most [`MAX_DRAIN`]
/// bytes: closing a socket with unread bytes resets it, and the client would lose the reply.
fn drain(stream: &mut UnixStream) {
    if stream.set_nonblocking(true).is_err() {
        return;
    }
    let mut chunk = [0; 4096];
    let mut drained = 0;
    while drained < MAX_DRAIN {
        match stream.read(&mut chunk) {
            Ok(0) | Err(_) => return,
            Ok(n) => drained += n,
        }
    }
}

/// Sends `request` to the supervisor of `out` at `socket` and returns its reply; an error
/// reply is [`ControlError::Refused`].
pub fn request(out: &Path, socket: &Path, request: Request) -> Result<Reply, ControlError> {
    let mut stream = UnixStream::connect(socket).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound | std::io::ErrorKind::ConnectionRefused => {
            ControlError::NotRunning {
                out: out.to_path_buf(),
                path: socket.to_path_buf(),
            }
        }
        _ => ControlError::Io {
            path: socket.to_path_buf(),
            source: e,
        },
    })?;
    let io = io_error(socket);
    let mut line = serde_json::to_vec(&request).map_err(|e| io(std::io::Error::other(e)))?;
    line.push(b'\n');
    let exchanged = (|| {
        // The server serves one client at a time: one ahead may hold it for IO_TIMEOUT.
        stream.set_read_timeout(Some(3 * IO_TIMEOUT))?;
        stream.set_write_timeout(Some(IO_TIMEOUT))?;
        stream.write_all(&line)?;
        stream.shutdown(std::net::Shutdown::Write)?;
        let mut reply = Vec::new();
        stream.take(MAX_REPLY).read_to_end(&mut reply)?;
        Ok(reply)
    })();
    let reply = exchanged.map_err(io_error(socket))?;
    let reply: Reply = serde_json::from_slice(&reply).map_err(|source| ControlError::Reply {
        path: socket.to_path_buf(),
        source,
    })?;
    match reply {
        Reply::Error { error, .. } => Err(ControlError::Refused {
            path: socket.to_path_buf(),
            error,
        }),
        reply => Ok(reply),
    }
}

/// Waits until nothing is at `socket` any more, at most `limit`; whether it went.
pub fn wait_gone(socket: &Path, limit: Duration) -> bool {
    let started = Instant::now();
    while socket.symlink_metadata().is_ok() {
        if started.elapsed() >= limit {
            return false;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    true
}

#[cfg(test)]
#[path = "control_tests.rs"]
mod tests;
