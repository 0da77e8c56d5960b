//! Test support: the lines a piece of code logs, in a given format.

use std::io::Write;
use std::sync::{Arc, Mutex};

use super::{LogFormat, LogLevel, LogSettings, subscriber};

/// A writer that keeps what the subscriber writes.
#[derive(Clone, Default)]
struct Captured(Arc<Mutex<Vec<u8>>>);

impl Write for Captured {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.lock().expect("capture lock").extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// The lines `log` writes in `format` at level debug (colours allowed).
pub fn lines_of(format: LogFormat, log: impl FnOnce()) -> Vec<String> {
    let captured = Captured::default();
    let settings = LogSettings {
        format,
        level: LogLevel::Debug,
        rust_log: None,
    };
    let sink = captured.clone();
    let subscriber = subscriber(&settings, move || sink.clone(), true).expect("subscriber");
    tracing::subscriber::with_default(subscriber, log);
    let bytes = captured.0.lock().expect("capture lock").clone();
    String::from_utf8(bytes)
        .expect("utf-8")
        .lines()
        .map(str::to_owned)
        .collect()
}

/// The JSON objects `log` writes at level debug.
pub fn json_of(log: impl FnOnce()) -> Vec<serde_json::Value> {
    lines_of(LogFormat::Json, log)
        .iter()
        .map(|line| serde_json::from_str(line).expect("a JSON line"))
        .collect()
}
