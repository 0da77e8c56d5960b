//! An actor's standard error, passed through the supervisor: every line the child writes goes
//! on to the supervisor's own stderr as it comes (so the terminal or the journal sees the
//! actors' logs as before), and the child's last error line (`robrl: error: ...`, what an
//! actor prints when it fails) is kept, so the supervisor can say in its own last line why the
//! run stopped (a full disk names the file: [`super::storage`]).
//!
//! Guarantees: bytes are passed on unchanged, line by line (a line that is not UTF-8 too); the
//! reader is a plain thread per child that ends at the pipe's end-of-file (the child's exit),
//! so a slow reader never blocks the supervisor's event loop; [`LastError`] resolves once the
//! pipe is closed.

use std::io::{BufRead, BufReader, Write};

use tokio::process::ChildStderr;
use tokio::sync::oneshot;

/// How an actor's error line begins in text (`main` prints `robrl: error: {error}`, or that in
/// the process's log format: [`crate::logging::error_line`]).
pub const ERROR_PREFIX: &str = crate::logging::ERROR_PREFIX;

/// The child's last error line (without [`ERROR_PREFIX`]), once its stderr is closed.
pub type LastError = oneshot::Receiver<Option<String>>;

/// Passes `stderr` through on a thread of its own; `None` if the pipe cannot be taken over
/// (the child's stderr is then simply not read, and its error line not kept).
pub fn pass_through(stderr: ChildStderr) -> Option<LastError> {
    let file = std::fs::File::from(stderr.into_owned_fd().ok()?);
    let (tx, rx) = oneshot::channel();
    let spawned = std::thread::Builder::new()
        .name("actor-stderr".into())
        .spawn(move || {
            let _ = tx.send(copy_lines(BufReader::new(file), &mut std::io::stderr()));
        });
    spawned.ok().map(|_| rx)
}

/// Copies `from` to `to` line by line until its end; returns the last error line.
fn copy_lines(mut from: impl BufRead, to: &mut impl Write) -> Option<String> {
    let mut last = None;
    let mut line = Vec::new();
    loop {
        line.clear();
        match from.read_until(b'\n', &mut line) {
            Ok(0) | Err(_) => return last,
            Ok(_) => {}
        }
        // The supervisor's stderr may be gone (a closed terminal): the line is dropped then.
        let _ = to.write_all(&line);
        let text = String::from_utf8_lossy(&line);
        if let Some(error) = crate::logging::error_of_line(&text) {
            last = Some(error);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_pass_unchanged_and_the_last_error_line_is_kept() {
        let input: &[u8] =
            b"INFO started\nrobrl: error: first\n\xff not utf-8\nrobrl: error: disk full writing out/j\nINFO tail";
        let mut passed = Vec::new();
        let last = copy_lines(input, &mut passed);
        assert_eq!(passed, input);
        assert_eq!(last.as_deref(), Some("disk full writing out/j"));
    }

    #[test]
    fn the_error_line_is_found_in_journald_and_json_lines_too() {
        let input: &[u8] = b"<3>robrl: error: first\n{\"level\":\"ERROR\",\"message\":\"robrl: error: second\"}\n<6>done\n";
        let mut passed = Vec::new();
        assert_eq!(copy_lines(input, &mut passed).as_deref(), Some("second"));
        assert_eq!(passed, input);
    }

    #[test]
    fn no_error_line_keeps_nothing() {
        let mut passed = Vec::new();
        assert_eq!(copy_lines(&b"INFO a\nINFO b\n"[..], &mut passed), None);
        assert_eq!(passed, b"INFO a\nINFO b\n");
    }
}
