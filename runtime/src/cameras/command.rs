//! `robrl perceive FILE.mcap`: which way a file is perceived, and what is printed.
//!
//! Without topics the file must be a robrl recording: its steps are perceived again from its
//! own frame topics and checked against its observations ([`perceive_steps`]). With
//! `--depth-topic` and `--rgb-topic` the frames of those topics are one stream
//! ([`perceive_stream`]) under the settings of `--config` (else the recording's own config, else
//! the embedded default).
//!
//! Guarantees: the text is a pure function of the report; [`Perceived::agrees`] is false only
//! when a robrl recording's step was perceived otherwise than recorded (the caller exits 1);
//! every failure is one [`CommandError`] line.

use std::fmt::Write as _;

use super::perceive::{PerceiveError, StepResult, StepsReport, StreamReport};
use super::source::{CameraFrames, CameraTopics, SourceError};
use super::{perceive_steps, perceive_stream};
use crate::cli::PerceiveArgs;
use crate::config::{Config, ConfigError, Overrides};
use crate::record::{ReadError, Recording};
use robrl_actors::camera::{DEPTH_HEIGHT, DEPTH_WIDTH};

/// Why `robrl perceive` failed.
#[derive(Debug, thiserror::Error)]
pub enum CommandError {
    /// The file is not a readable MCAP file.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// Its camera frames cannot be read.
    #[error(transparent)]
    Source(#[from] SourceError),
    /// The config given does not check.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Perception cannot run.
    #[error(transparent)]
    Perceive(#[from] PerceiveError),
}

/// What `robrl perceive` found.
#[derive(Clone, Debug, PartialEq)]
pub struct Perceived {
    /// What to print.
    pub text: String,
    /// False when a recorded step was perceived otherwise than recorded.
    pub agrees: bool,
}

/// Runs `robrl perceive` on `args`.
pub fn perceive(args: &PerceiveArgs) -> Result<Perceived, CommandError> {
    let recording = Recording::open(&args.file)?;
    let mut text = String::new();
    if let Some(damage) = &recording.damage {
        let _ = writeln!(text, "warning: {}: {damage}", args.file.display());
    }
    let (Some(depth), Some(table)) = (&args.depth_topic, &args.rgb_topic) else {
        let config = recording.config()?;
        // The recorded frames are wire frames, of the wire's size whatever the config says.
        let size = (DEPTH_WIDTH, DEPTH_HEIGHT);
        let frames = CameraFrames::read(&recording, &CameraTopics::robrl(), size)?;
        let report = perceive_steps(&recording, config, &frames)?;
        text.push_str(&describe_steps(&report));
        return Ok(Perceived {
            agrees: report.difference.is_none(),
            text,
        });
    };
    let config = match &args.config {
        Some(path) => Config::load(Some(path.as_path()), &Overrides::default())?,
        None if recording.run_metadata().is_some() => recording.config()?,
        None => Config::load(None, &Overrides::default())?,
    };
    let topics = CameraTopics {
        depth: depth.clone(),
        table: table.clone(),
    };
    let size = (
        config.perception.depth.width,
        config.perception.depth.height,
    );
    let frames = CameraFrames::read(&recording, &topics, size)?;
    let report = perceive_stream(&config, &frames, args.facing)?;
    text.push_str(&describe_stream(&report, &topics));
    Ok(Perceived { text, agrees: true })
}

/// Seconds with nanoseconds.
fn seconds(ns: u64) -> String {
    format!("{}.{:09} s", ns / 1_000_000_000, ns % 1_000_000_000)
}

fn result(r: &StepResult) -> String {
    match r {
        None => "no observation (perception refused the step)".into(),
        Some((obs, reward, terminal)) => {
            format!("observation {obs:?}, reward {reward}, terminal {terminal}")
        }
    }
}

/// The text of a robrl recording perceived again.
pub fn describe_steps(report: &StepsReport) -> String {
    match &report.difference {
        Some(d) => format!(
            "differs at episode {} step {}: recorded {}, perceived {}\n",
            d.at.0,
            d.at.1,
            result(&d.recorded),
            result(&d.perceived)
        ),
        None => format!(
            "perceived {} step(s) from the recorded frames: every observation equals the recording's ({} observed, {} refused as recorded)\n",
            report.steps,
            report.observed,
            report.steps - report.observed
        ),
    }
}

/// The text of a stream perceived.
pub fn describe_stream(report: &StreamReport, topics: &CameraTopics) -> String {
    let (d, t) = (&report.depth, &report.table);
    let mut text = format!(
        "depth {}: {} frame(s), {} trusted, {} garbage, {} stale, {} identical\n",
        topics.depth, d.frames, d.trusted, d.garbage, d.stale, d.identical
    );
    for (at, w_step) in &report.approaches {
        let _ = writeln!(
            text,
            "approach of human {} at {}: w_step {w_step}",
            report.facing,
            seconds(*at)
        );
    }
    let _ = match &report.w_step {
        Ok(n) => writeln!(text, "w_step of human {}: {n}", report.facing),
        Err(e) => writeln!(text, "{e}"),
    };
    let _ = writeln!(
        text,
        "table {}: {} frame(s), {} read, {} rejected, {} stale, {} identical",
        topics.table, t.frames, t.trusted, t.garbage, t.stale, t.identical
    );
    for (at, on_table) in &report.readings {
        let _ = writeln!(text, "table at {}: on the table {on_table:?}", seconds(*at));
    }
    text
}
