//! Config errors: one line each, naming where the value came from (a file, the embedded default,
//! or the command line), the line when known, and the key path.
//!
//! TOML's own errors carry a byte span but no public key path; [`locate_span`] maps a span back
//! to the key path through the spanned document, so an unknown key and a mistyped value are
//! reported as `file:line: planner.deadline_ms: ...` like every checked value is.

use std::fmt;
use std::path::PathBuf;

use toml::de::{DeTable, DeValue};

/// Where a config text came from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Origin {
    /// A file given by the user.
    File(PathBuf),
    /// `deploy/robrl.toml` as embedded in the binary.
    Embedded,
    /// A command-line override.
    CommandLine,
}

impl fmt::Display for Origin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Origin::File(path) => write!(f, "{}", path.display()),
            Origin::Embedded => f.write_str("<embedded default config>"),
            Origin::CommandLine => f.write_str("command line"),
        }
    }
}

/// An origin and, for a text, the 1-based line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Location {
    /// Where the text came from.
    pub origin: Origin,
    /// The line, when known.
    pub line: Option<usize>,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(line) => write!(f, "{}:{line}", self.origin),
            None => write!(f, "{}", self.origin),
        }
    }
}

/// A bad config. Its `Display` is one line, made for `robrl: error: {error}`.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read (missing, unreadable, not UTF-8).
    #[error("{}: cannot read config file: {error}", path.display())]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// Why (kept out of `source()` so the line is not printed twice by `{:#}`).
        error: std::io::Error,
    },
    /// Not TOML.
    #[error("{at}: invalid TOML: {message}")]
    Syntax {
        /// Where.
        at: Location,
        /// The parser's message.
        message: String,
    },
    /// A key no table of the config has.
    #[error("{at}: unknown key '{key}' in {table}{expected}")]
    UnknownKey {
        /// Where.
        at: Location,
        /// The key as written.
        key: String,
        /// `[planner]`, `[learner.prior]` or `the top level`.
        table: String,
        /// ` (expected one of ...)`, or empty.
        expected: String,
    },
    /// A key with a value of the wrong type (as TOML's parser says).
    #[error("{at}: {key}: {message}")]
    Mistyped {
        /// Where.
        at: Location,
        /// The key path, e.g. `planner.deadline_ms`.
        key: String,
        /// The parser's message.
        message: String,
    },
    /// A key with a value out of range.
    #[error("{at}: {key}: {reason}")]
    Invalid {
        /// Where.
        at: Location,
        /// The key path, e.g. `planner.deadline_ms`.
        key: String,
        /// The parameter (its command-line flag, when a flag set it).
        field: crate::params::Field,
        /// What is wrong and what is allowed (kept out of `source()`: the line shows it).
        reason: Box<crate::params::Problem>,
    },
    /// The config could not be written as TOML (a path that is not UTF-8).
    #[error("cannot write the config as TOML")]
    Serialize(#[source] toml::ser::Error),
}

impl ConfigError {
    /// The command-line flag (without dashes) that gave the bad value, when one did.
    pub fn flag(&self) -> Option<&'static str> {
        match self {
            ConfigError::Invalid {
                at:
                    Location {
                        origin: Origin::CommandLine,
                        ..
                    },
                field,
                ..
            } => field.flag(),
            _ => None,
        }
    }

    /// The key path the error is about, if it is about one.
    pub fn key(&self) -> Option<String> {
        match self {
            ConfigError::UnknownKey { key, table, .. } => {
                let table = table.trim_start_matches('[').trim_end_matches(']');
                if table == "the top level" {
                    Some(key.clone())
                } else {
                    Some(format!("{table}.{key}"))
                }
            }
            ConfigError::Invalid { key, .. } | ConfigError::Mistyped { key, .. } => {
                Some(key.clone())
            }
            _ => None,
        }
    }
}

/// Turns a serde/TOML error on `text` into a [`ConfigError`] naming the key.
pub(crate) fn from_toml(text: &str, origin: &Origin, error: &toml::de::Error) -> ConfigError {
    let message = error.message().to_owned();
    let Some(span) = error.span() else {
        return ConfigError::Syntax {
            at: Location {
                origin: origin.clone(),
                line: None,
            },
            message,
        };
    };
    let at = Location {
        origin: origin.clone(),
        line: Some(line_of(text, span.start)),
    };
    let found = DeTable::parse(text)
        .ok()
        .and_then(|doc| locate_span(doc.get_ref(), &span, &mut Vec::new()));
    match found {
        Some(Found::Key(mut path)) => {
            let key = path.pop().unwrap_or_default();
            let table = if path.is_empty() {
                "the top level".to_owned()
            } else {
                format!("[{}]", path.join("."))
            };
            ConfigError::UnknownKey {
                at,
                key,
                table,
                expected: expected_tail(&message),
            }
        }
        Some(Found::Value(path)) => ConfigError::Mistyped {
            at,
            key: path.join("."),
            message,
        },
        None => ConfigError::Syntax { at, message },
    }
}

/// ` (expected one of a, b)` from serde's "unknown field `x`, expected one of `a`, `b`"; empty
/// when the message has another shape (the tail is a courtesy, not load-bearing).
fn expected_tail(message: &str) -> String {
    match message.split_once(", expected ") {
        Some((_, tail)) => format!(" (expected {})", tail.replace('`', "")),
        None => String::new(),
    }
}

/// The 1-based line of a byte offset.
pub(crate) fn line_of(text: &str, offset: usize) -> usize {
    let end = offset.min(text.len());
    text.as_bytes()[..end]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

/// What a span points at.
#[derive(Debug, PartialEq)]
enum Found {
    /// Exactly a key (serde reports unknown fields there).
    Key(Vec<String>),
    /// Inside the value of this key path (arrays count as one value).
    Value(Vec<String>),
}

/// Finds the key or leaf value a span points at. Tables are searched by content, not by their own
/// span, because a `[header]` table's span need not cover its body.
fn locate_span(
    table: &DeTable<'_>,
    span: &std::ops::Range<usize>,
    path: &mut Vec<String>,
) -> Option<Found> {
    for (key, value) in table.iter() {
        path.push(key.get_ref().to_string());
        if key.span() == *span {
            return Some(Found::Key(path.clone()));
        }
        let found = match value.get_ref() {
            DeValue::Table(inner) => locate_span(inner, span, path),
            _ => {
                let v = value.span();
                (v.start <= span.start && span.end <= v.end).then(|| Found::Value(path.clone()))
            }
        };
        if found.is_some() {
            return found;
        }
        path.pop();
    }
    None
}

/// The line of a key path in `text`, if the text sets it.
pub(crate) fn line_of_key(text: &str, key: &str) -> Option<usize> {
    let doc = DeTable::parse(text).ok()?;
    let mut table = doc.get_ref();
    let mut parts = key.split('.').peekable();
    while let Some(part) = parts.next() {
        let (k, v) = table.iter().find(|(k, _)| k.get_ref() == part)?;
        if parts.peek().is_none() {
            return Some(line_of(text, k.span().start));
        }
        table = v.get_ref().as_table()?;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_of_keys_are_found_in_headers_dotted_keys_and_inline_tables() {
        let text = "[run]\nepochs = 1\n\n[learner]\nprior = { hidden = 3 }\nplanner.sims = 2\n";
        assert_eq!(line_of_key(text, "run.epochs"), Some(2));
        assert_eq!(line_of_key(text, "learner.prior.hidden"), Some(5));
        assert_eq!(line_of_key(text, "learner.planner.sims"), Some(6));
        assert_eq!(line_of_key(text, "run.seed"), None);
        assert_eq!(line_of_key(text, "nothing.here"), None);
    }

    #[test]
    fn expected_tail_strips_backticks_and_tolerates_other_shapes() {
        assert_eq!(
            expected_tail("unknown field `x`, expected one of `a`, `b`"),
            " (expected one of a, b)"
        );
        assert_eq!(expected_tail("something else"), "");
    }
}
