//! Where an experiment's files go, checked before any work starts, and writing them.
//!
//! Guarantees: [`prepare_out_dir`] proves the directory writable before a run starts;
//! [`write_outputs`] writes every results file atomically, then the plot, and says which file
//! failed in a typed [`OutputError`].

use std::fs;
use std::path::{Path, PathBuf};

use super::spec::UsageError;
use crate::plot::{Curve, PlotError, learning_curves_png};
use crate::results::{ExperimentResults, ResultsError};

/// Why an experiment's files could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// There were no results to write.
    #[error("no results to write")]
    NoResults,
    /// A directory could not be created.
    #[error("creating {}", path.display())]
    CreateDir {
        /// The directory.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A results file could not be written.
    #[error(transparent)]
    Results(#[from] ResultsError),
    /// The plot could not be drawn or written.
    #[error(transparent)]
    Plot(#[from] PlotError),
}

/// Creates `dir` if needed and proves it writable, so a long run never fails at its end.
pub fn prepare_out_dir(dir: &Path) -> Result<(), UsageError> {
    let fail = |e: std::io::Error| UsageError::new("out", format!("{}: {e}", dir.display()));
    if dir.exists() && !dir.is_dir() {
        return Err(UsageError::new(
            "out",
            format!("{} is not a directory", dir.display()),
        ));
    }
    fs::create_dir_all(dir).map_err(fail)?;
    let probe = dir.join(format!(".robrl-write-probe-{}", std::process::id()));
    fs::write(&probe, b"probe").map_err(fail)?;
    fs::remove_file(&probe).map_err(fail)?;
    Ok(())
}

/// The results file of `agent`: `DIR/results.json` for a single agent, else
/// `DIR/<agent>/results.json`.
pub fn results_path(dir: &Path, agent: &str, several: bool) -> PathBuf {
    if several {
        dir.join(agent).join("results.json")
    } else {
        dir.join("results.json")
    }
}

/// Writes every agent's `results.json` and the learning-curve plot; returns the files written.
pub fn write_outputs(dir: &Path, all: &[ExperimentResults]) -> Result<Vec<PathBuf>, OutputError> {
    let first = all.first().ok_or(OutputError::NoResults)?;
    let several = all.len() > 1;
    let mut written = Vec::new();
    for results in all {
        let path = results_path(dir, &results.agent, several);
        if let Some(parent) = path.parent() {
            fs::create_dir_all(parent).map_err(|source| OutputError::CreateDir {
                path: parent.to_owned(),
                source,
            })?;
        }
        results.write_json(&path)?;
        written.push(path);
    }
    let upper = all.iter().find(|r| r.agent == "pomcp-true" && several);
    let curves: Vec<Curve> = all
        .iter()
        .filter(|r| !(several && r.agent == "pomcp-true"))
        .map(Curve::from_results)
        .collect();
    let title = format!(
        "{} truth {:?}: {} run(s)",
        first.domain.to_uppercase(),
        first.truth,
        first.runs.len()
    );
    let png = dir.join("learning-curve.png");
    let upper_curve = upper.map(|r| Curve::from_results(r).with_label("pomcp-true (upper bound)"));
    learning_curves_png(&png, &title, &curves, upper_curve.as_ref())?;
    written.push(png);
    Ok(written)
}
