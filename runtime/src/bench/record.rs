//! The record section: what `robrl up --record` costs a step. The up section's run (the bench's
//! particles, simulations, trees and episodes), [`PAIRS`] times without and with `--record`,
//! alternated in one session so both see the same machine, and the returns compared.
//!
//! Guarantees: both runs of a pair are the same config and seed, so they do the same work but
//! for the recorder; `record_added_ms` is the median over the pairs of (recorded - plain) of the
//! runs' median per-step time outside planning (the steps' own medians, as in the up section),
//! so a noisy machine shows in the spread of the pairs, not as a bias of one side;
//! `record_returns_equal` is 1 only if every recorded run returned exactly what its plain run
//! did. A run that fails is the up section's error, naming its output directory.

use super::up::{UpBenchError, run_up};
use super::{BenchSettings, Figures, Progress, fields};
use crate::actors::timing::StepTiming;

/// Pairs of runs (plain, recorded).
pub const PAIRS: usize = 3;

/// The median per-step time outside planning of a run, in ms (every step but the last, which
/// publishes no next belief; as the up section's `step_outside_planning_ms`).
fn outside_planning_ms(steps: &[StepTiming]) -> f64 {
    let published = steps.len().saturating_sub(1);
    crate::actors::timing::median(
        steps[..published]
            .iter()
            .map(StepTiming::outside_planning_us)
            .collect(),
    ) as f64
        / 1e3
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values.get(values.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Runs the pairs and returns the section's figures.
pub fn figures(settings: &BenchSettings, progress: Progress<'_>) -> Result<Figures, UpBenchError> {
    let dir = std::path::absolute(settings.scratch.join("record-file")).map_err(|source| {
        UpBenchError::Io {
            what: "resolving",
            path: settings.scratch.clone(),
            source,
        }
    })?;
    std::fs::create_dir_all(&dir).map_err(|source| UpBenchError::Io {
        what: "creating",
        path: dir.clone(),
        source,
    })?;
    let file = dir.join("run.mcap");
    let (mut plain, mut recorded, mut added) = (Vec::new(), Vec::new(), Vec::new());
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
        let (pa, pb) = (outside_planning_ms(&a.steps), outside_planning_ms(&b.steps));
        plain.push(pa);
        recorded.push(pb);
        added.push(pb - pa);
        equal &= a.returns == b.returns && !a.returns.is_empty();
    }
    let _ = std::fs::remove_dir_all(&dir);
    let mut figures = Figures::default();
    figures.set(fields::RECORD_PAIRS, PAIRS as u64);
    figures.number(fields::RECORD_PLAIN_OUTSIDE_PLANNING_MS, median(plain));
    figures.number(fields::RECORD_OUTSIDE_PLANNING_MS, median(recorded));
    figures.number(fields::RECORD_ADDED_MS, median(added));
    figures.number(fields::RECORD_FILE_MIB, bytes as f64 / (1024.0 * 1024.0));
    figures.set(fields::RECORD_RETURNS_EQUAL, u64::from(equal));
    Ok(figures)
}
