//! The logs of every `robrl` process: which lines are written (the level), how they look (the
//! format), and the one `tracing` subscriber that writes them on stderr.
//!
//! Guarantees:
//! - The level is decided once, by a pure rule ([`LogArgs::settings`]): `RUST_LOG`, when set and
//!   not empty, wins (any `tracing` filter directive); else `--log-level` (default `info`)
//!   moved one step per `-v` (towards `trace`) and per `-q` (towards `error`).
//! - The format is `--log-format` when given; else journald-friendly text under systemd
//!   (`$JOURNAL_STREAM` or `$INVOCATION_ID` set), plain text otherwise. Journald text has no
//!   colours and no timestamps and begins each line with the sd-daemon priority (`<3>` error,
//!   `<4>` warn, `<6>` info, `<7>` debug and trace); JSON is one object per line
//!   ([`format`]).
//! - The actors of `robrl up` log exactly as their supervisor does: [`LogSettings::child_args`]
//!   are the flags the supervisor hands them (they inherit `RUST_LOG` too).
//! - [`error_line`] is the last line a failing process prints, in the process's format, and
//!   [`error_of_line`] reads it back in any format (the supervisor keeps an actor's).

#[cfg(test)]
pub(crate) mod capture;
pub mod format;
pub mod progress;

use clap::{Args, ValueEnum};

/// The sd-daemon prefix of an error line (`<3>`, syslog's `LOG_ERR`).
const ERROR_PRIORITY: &str = "<3>";

/// How log lines look.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum LogFormat {
    /// Human-readable lines with timestamps (colours on a terminal).
    Text,
    /// One JSON object per line, with the fields of the event and of its spans at top level.
    Json,
    /// Text for the systemd journal: `<N>` priority prefixes, no colours, no timestamps
    /// (the default under systemd).
    Journald,
}

impl LogFormat {
    /// The value of `--log-format` that selects this format.
    pub fn name(self) -> &'static str {
        match self {
            LogFormat::Text => "text",
            LogFormat::Json => "json",
            LogFormat::Journald => "journald",
        }
    }
}

/// The least severe level written.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, ValueEnum)]
pub enum LogLevel {
    /// Errors only.
    Error,
    /// Warnings and errors.
    Warn,
    /// What the runtime does (the default).
    Info,
    /// Details for debugging.
    Debug,
    /// Everything.
    Trace,
}

impl LogLevel {
    /// The level in order from least to most verbose.
    const ORDER: [LogLevel; 5] = [
        LogLevel::Error,
        LogLevel::Warn,
        LogLevel::Info,
        LogLevel::Debug,
        LogLevel::Trace,
    ];

    /// Its name, as `--log-level` and `RUST_LOG` spell it.
    pub fn name(self) -> &'static str {
        match self {
            LogLevel::Error => "error",
            LogLevel::Warn => "warn",
            LogLevel::Info => "info",
            LogLevel::Debug => "debug",
            LogLevel::Trace => "trace",
        }
    }

    /// This level moved `louder` steps towards `trace` and `quieter` steps towards `error`,
    /// stopping at either end.
    pub fn shifted(self, louder: u8, quieter: u8) -> LogLevel {
        let at = Self::ORDER.iter().position(|&l| l == self).unwrap_or(2) as i32;
        let moved = (at + i32::from(louder) - i32::from(quieter)).clamp(0, 4);
        Self::ORDER[moved as usize]
    }
}

/// The logging flags, global on every subcommand.
#[derive(Clone, Debug, Default, Args)]
pub struct LogArgs {
    /// Log line format: text, json, or journald (the default under systemd; text otherwise).
    #[arg(long, value_enum, global = true, value_name = "FORMAT")]
    pub log_format: Option<LogFormat>,
    /// Least severe level logged (default info); RUST_LOG, when set, overrides it.
    #[arg(long, value_enum, global = true, value_name = "LEVEL")]
    pub log_level: Option<LogLevel>,
    /// More log lines: -v debug, -vv trace.
    #[arg(short = 'v', long = "verbose", action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    /// Fewer log lines: -q warn, -qq error.
    #[arg(short = 'q', action = clap::ArgAction::Count, global = true)]
    pub quieter: u8,
}

/// What the environment says about logging.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LogEnv {
    /// `$RUST_LOG`, if set and not blank.
    pub rust_log: Option<String>,
    /// Started by systemd (`$JOURNAL_STREAM` or `$INVOCATION_ID` set).
    pub under_systemd: bool,
}

impl LogEnv {
    /// The process's environment.
    pub fn current() -> Self {
        let set = |key: &str| std::env::var_os(key).is_some_and(|v| !v.is_empty());
        Self {
            rust_log: std::env::var("RUST_LOG")
                .ok()
                .filter(|v| !v.trim().is_empty()),
            under_systemd: set("JOURNAL_STREAM") || set("INVOCATION_ID"),
        }
    }
}

/// The resolved logging of a process.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LogSettings {
    /// How lines look.
    pub format: LogFormat,
    /// The level from the flags.
    pub level: LogLevel,
    /// `RUST_LOG`, which overrides `level` when set.
    pub rust_log: Option<String>,
}

impl LogArgs {
    /// The settings these flags make in `env`.
    pub fn settings(&self, env: &LogEnv) -> LogSettings {
        let default_format = if env.under_systemd {
            LogFormat::Journald
        } else {
            LogFormat::Text
        };
        LogSettings {
            format: self.log_format.unwrap_or(default_format),
            level: self
                .log_level
                .unwrap_or(LogLevel::Info)
                .shifted(self.verbose, self.quieter),
            rust_log: env.rust_log.clone(),
        }
    }
}

impl LogSettings {
    /// The `tracing` filter directive: `RUST_LOG` if set, else the level.
    pub fn directive(&self) -> &str {
        self.rust_log.as_deref().unwrap_or(self.level.name())
    }

    /// The flags that make an actor process log as this one does (`RUST_LOG` is inherited
    /// with the environment).
    pub fn child_args(&self) -> Vec<String> {
        vec![
            "--log-format".to_owned(),
            self.format.name().to_owned(),
            "--log-level".to_owned(),
            self.level.name().to_owned(),
        ]
    }
}

/// Why logging could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum LoggingError {
    /// `RUST_LOG` is not a filter.
    #[error("RUST_LOG: not a log filter ({0})")]
    Filter(#[from] tracing_subscriber::filter::ParseError),
}

/// Installs the process's subscriber: `settings`' format and filter, on stderr (colours in
/// text on a terminal only). A second call (a subscriber already installed) changes nothing.
pub fn init(settings: &LogSettings) -> Result<(), LoggingError> {
    use std::io::IsTerminal;
    use tracing_subscriber::util::SubscriberInitExt;
    let ansi = std::io::stderr().is_terminal();
    if subscriber(settings, std::io::stderr, ansi)?
        .try_init()
        .is_ok()
    {
        let _ = INSTALLED.set(settings.clone());
    }
    Ok(())
}

/// The settings [`init`] installed in this process (none before, and in tests).
pub fn installed() -> Option<&'static LogSettings> {
    INSTALLED.get()
}

static INSTALLED: std::sync::OnceLock<LogSettings> = std::sync::OnceLock::new();

/// A subscriber of `settings` that writes to `writer`; `ansi`: colours (text format only).
pub fn subscriber<W>(
    settings: &LogSettings,
    writer: W,
    ansi: bool,
) -> Result<Box<dyn tracing::Subscriber + Send + Sync>, LoggingError>
where
    W: for<'w> tracing_subscriber::fmt::MakeWriter<'w> + Send + Sync + 'static,
{
    let filter = tracing_subscriber::EnvFilter::try_new(settings.directive())?;
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(writer);
    Ok(match settings.format {
        LogFormat::Text => Box::new(builder.with_ansi(ansi).finish()),
        LogFormat::Journald => Box::new(
            builder
                .with_ansi(false)
                .event_format(format::Journald::new())
                .finish(),
        ),
        LogFormat::Json => Box::new(
            builder
                .with_ansi(false)
                .fmt_fields(format::JsonFields)
                .event_format(format::FlatJson)
                .finish(),
        ),
    })
}

/// How an error line begins in text (`robrl: error: {error}`).
pub const ERROR_PREFIX: &str = "robrl: error: ";

/// The line a failing process prints last, in `format` (without the newline): text
/// `robrl: error: {error}`, the same behind `<3>` for the journal, or a JSON object whose
/// `message` is that text.
pub fn error_line(format: LogFormat, error: &str) -> String {
    let text = format!("{ERROR_PREFIX}{error}");
    match format {
        LogFormat::Text => text,
        LogFormat::Journald => format!("{ERROR_PRIORITY}{text}"),
        LogFormat::Json => {
            let mut line = serde_json::Map::new();
            line.insert("level".into(), "ERROR".into());
            line.insert("message".into(), text.into());
            line.insert("pid".into(), std::process::id().into());
            serde_json::Value::Object(line).to_string()
        }
    }
}

/// The error of a line [`error_line`] wrote, in any format; `None` for any other line.
pub fn error_of_line(line: &str) -> Option<String> {
    let line = line.trim_end();
    if let Some(error) = line
        .strip_prefix(ERROR_PRIORITY)
        .unwrap_or(line)
        .strip_prefix(ERROR_PREFIX)
    {
        return Some(error.to_owned());
    }
    if !line.starts_with('{') {
        return None;
    }
    let object: serde_json::Value = serde_json::from_str(line).ok()?;
    let message = object.get("message")?.as_str()?;
    message.strip_prefix(ERROR_PREFIX).map(str::to_owned)
}

#[cfg(test)]
mod tests;
