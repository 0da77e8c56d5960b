//! The record section: what `robrl up --record` costs a step. The up section's run (the bench's
//! particles, simulations, trees and episodes), [`PAIRS`] times without and with `--record`,
//! alternated in one session so both see the same machine, and the returns compared.
//!
//! Guarantees: both runs of a pair are the same config and seed, so they do the same work but
//! for the recorder; the per-step times outside planning (as the up section's
//! `step_outside_planning_ms`: every step but a run's last) of all plain runs are pooled, and
//! those of all recorded runs, and `record_added_ms` is the difference of the two pooled
//! medians (a median over a few runs' own medians moved by several ms from one bench run to
//! the next on a 2-core machine; the pooled steps are [`PAIRS`] times as many);
//! `record_returns_equal` is 1 only if every recorded run returned exactly what its plain run
//! did. A run that fails is the up section's error, naming its output directory.

use super::up::{UpBenchError, io, published, run_up};
use super::{BenchSettings, Figures, Progress, fields};
use crate::actors::timing::StepTiming;

/// Pairs of runs (plain, recorded).
pub const PAIRS: usize = 5;

/// A run's per-step times outside planning, in us (as the up section's
/// `step_outside_planning_ms`: the steps that publish).
fn outside_planning_us(steps: &[StepTiming]) -> impl Iterator<Item = u64> + '_ {
    published(steps).iter().map(StepTiming::outside_planning_us)
}

/// The median of pooled step times, in ms.
fn median_ms(pooled: Vec<u64>) -> f64 {
    crate::actors::timing::median(pooled) as f64 / 1e3
}

/// Runs the pairs and returns the section's figures.
pub fn figures(settings: &BenchSettings, progress: Progress<'_>) -> Result<Figures, UpBenchError> {
    let dir = std::path::absolute(settings.scratch.join("record-file"))
        .map_err(io("resolving", &settings.scratch))?;
    std::fs::create_dir_all(&dir).map_err(io("creating", &dir))?;
    let file = dir.join("run.mcap");
    let (mut plain, mut recorded) = (Vec::new(), Vec::new());
    let (mut equal, mut bytes) = (true, 0u64);
    for pair in 0..PAIRS {
        progress(&format!("bench: record: pair {}/{PAIRS}", pair + 1));
        let _ = std::fs::remove_file(&file);
        let a = run_up(settings, "record-plain", &[], progress)?;
        let b = run_up(
            settings,
            "record-on",
            &["--record".as_ref(), file.as_os_str()],
            progress,
        )?;
        bytes = std::fs::metadata(&file).map_or(0, |m| m.len());
        plain.extend(outside_planning_us(&a.steps));
        recorded.extend(outside_planning_us(&b.steps));
        equal &= a.returns == b.returns && !a.returns.is_empty();
    }
    let _ = std::fs::remove_dir_all(&dir);
    let mut figures = Figures::default();
    figures.set(fields::RECORD_PAIRS, PAIRS as u64);
    let (plain, recorded) = (median_ms(plain), median_ms(recorded));
    figures.number(fields::RECORD_PLAIN_OUTSIDE_PLANNING_MS, plain);
    figures.number(fields::RECORD_OUTSIDE_PLANNING_MS, recorded);
    figures.number(fields::RECORD_ADDED_MS, recorded - plain);
    figures.number(fields::RECORD_FILE_MIB, bytes as f64 / (1024.0 * 1024.0));
    figures.set(fields::RECORD_RETURNS_EQUAL, u64::from(equal));
    Ok(figures)
}
