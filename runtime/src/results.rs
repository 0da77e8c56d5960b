//! Experiment results: the on-disk schema of a results file, per-episode
//! statistics over runs, and atomic JSON persistence.
//!
//! A results file is a JSON object with exactly these keys:
//!
//! ```json
//! {"domain": "tiger", "agent": "bapomcp", "truth": [0, 1],
//!  "config": {"...": "free-form object"},
//!  "runs": [{"seed": 1, "returns": [1.0, 2.0]}],
//!  "mean": [1.0, 2.0], "stderr": [0.0, 0.0]}
//! ```
//!
//! `mean[e]` and `stderr[e]` are the mean and standard error (sample
//! standard deviation with `n - 1` over `sqrt(n)`, `0` for a single run)
//! of `runs[*].returns[e]`. A learning agent's run also carries its final belief digest
//! (`"runs": [{"seed": 1, "returns": [..], "belief_digest": "<16 hex digits>"}]`). The results
//! of `robrl up` add top-level `"belief_digest"` and `"complete"` (false until the last
//! episode's results), which reading ignores.
//!
//! Settings that are `f32` in the program are recorded as the user wrote them
//! ([`f32_setting`]: `0.001`, not the widened `0.0010000000474974513`).

use std::fs::{self, File};
use std::io::Write as _;
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::store::{WriteError, write_atomic};

/// An `f32` setting as the `f64` whose shortest form is the `f32`'s own (`0.001f32` is
/// `0.001`, where `f64::from` gives `0.0010000000474974513`): what the user set.
pub fn f32_setting(value: f32) -> f64 {
    // The f32's shortest round-trip text always parses as an f64 (NaN and infinities too).
    value.to_string().parse().unwrap_or(f64::from(value))
}

/// A prior's training settings as a results file records them (its floats as set).
pub fn prior_training_json(
    training: &robrl_actors::learner::prior::PriorTraining,
) -> serde_json::Value {
    serde_json::json!({
        "samples": training.samples,
        "epochs": training.epochs,
        "learning_rate": f32_setting(training.learning_rate),
        "hidden": training.hidden,
        "dropout": f32_setting(training.dropout),
        "seed": training.seed,
    })
}

/// Errors building, writing or reading experiment results.
#[derive(Debug, thiserror::Error)]
pub enum ResultsError {
    /// `from_runs` was given no runs.
    #[error("no runs: cannot compute statistics over zero runs")]
    NoRuns,
    /// Runs disagree on the number of episodes.
    #[error(
        "run with seed {seed} has {found} episodes but the first run has {expected}; all runs must have the same episode count"
    )]
    MismatchedEpisodes {
        /// Seed of the offending run.
        seed: u64,
        /// Episode count of the first run.
        expected: usize,
        /// Episode count of the offending run.
        found: usize,
    },
    /// A return is NaN or infinite (JSON cannot represent it).
    #[error("run with seed {seed} has a non-finite return {value} at episode {episode} (1-based)")]
    NonFiniteReturn {
        /// Seed of the offending run.
        seed: u64,
        /// 1-based episode number.
        episode: usize,
        /// The offending value.
        value: f64,
    },
    /// `config` is not a JSON object.
    #[error("config must be a JSON object, got {0}")]
    ConfigNotObject(String),
    /// Filesystem error on `path`.
    #[error("results file {}: {source}", path.display())]
    Io {
        /// The file (or its temporary sibling) being accessed.
        path: PathBuf,
        /// Underlying error.
        #[source]
        source: std::io::Error,
    },
    /// JSON (de)serialisation error on `path`.
    #[error("results file {}: invalid JSON: {source}", path.display())]
    Json {
        /// The file being read or written.
        path: PathBuf,
        /// Underlying error.
        #[source]
        source: serde_json::Error,
    },
    /// The file parsed but its contents are inconsistent.
    #[error("results file {}: {reason}", path.display())]
    Invalid {
        /// The file being read.
        path: PathBuf,
        /// What is wrong (kept out of `source()`: the message already shows it).
        reason: Inconsistency,
    },
}

/// How a results file read back disagrees with itself.
#[derive(Debug, thiserror::Error)]
pub enum Inconsistency {
    /// `config` is not a JSON object.
    #[error("\"config\" must be a JSON object")]
    ConfigNotObject,
    /// The runs themselves are not a results set (none, ragged, non-finite).
    #[error(transparent)]
    Runs(Box<ResultsError>),
    /// `mean` or `stderr` has another length than the runs.
    #[error(
        "\"mean\" has {mean} and \"stderr\" has {stderr} entries but runs have {episodes} episodes"
    )]
    Lengths {
        /// Entries of `mean`.
        mean: usize,
        /// Entries of `stderr`.
        stderr: usize,
        /// Episodes of the runs.
        episodes: usize,
    },
    /// A stored statistic disagrees with the runs.
    #[error(
        "episode {episode}: stored mean/stderr {stored_mean}/{stored_stderr} disagree with the runs ({mean}/{stderr})"
    )]
    Stats {
        /// 1-based episode.
        episode: usize,
        /// The stored mean.
        stored_mean: f64,
        /// The stored standard error.
        stored_stderr: f64,
        /// The runs' mean.
        mean: f64,
        /// The runs' standard error.
        stderr: f64,
    },
}

/// The returns of one run (one seed), one discounted return per episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    /// Seed of the run.
    pub seed: u64,
    /// Discounted return of each episode, in episode order.
    pub returns: Vec<f64>,
    /// The learner's final belief digest (16 hex digits, `Belief::digest`), for a learning
    /// agent; absent from the file otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub belief_digest: Option<String>,
}

/// All runs of one agent on one domain, with per-episode statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExperimentResults {
    /// Domain name.
    pub domain: String,
    /// Agent name.
    pub agent: String,
    /// The true (hidden) model parameters of the domain.
    pub truth: Vec<u32>,
    /// Free-form configuration (a JSON object).
    pub config: serde_json::Value,
    /// One entry per seed.
    pub runs: Vec<RunResult>,
    /// Per-episode mean over runs.
    pub mean: Vec<f64>,
    /// Per-episode standard error over runs.
    pub stderr: Vec<f64>,
    /// `robrl up`: the final (or, while the run goes on, the latest) belief digest.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub belief_digest: Option<String>,
    /// `robrl up`: whether every episode of the run is in (false for the results of the
    /// episodes finished so far).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub complete: Option<bool>,
}

/// Mean and standard error of `values`.
///
/// The standard error is the sample standard deviation (divisor `n - 1`)
/// over `sqrt(n)`; it is `0` for a single value. Both are `NaN` for an empty
/// slice.
pub fn summary_stats(values: &[f64]) -> (f64, f64) {
    let n = values.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let nf = n as f64;
    let mean = values.iter().sum::<f64>() / nf;
    if n == 1 {
        return (mean, 0.0);
    }
    let ss: f64 = values.iter().map(|v| (v - mean) * (v - mean)).sum();
    let sd = (ss / (nf - 1.0)).sqrt();
    (mean, sd / nf.sqrt())
}

impl ExperimentResults {
    /// Builds results from runs, computing the per-episode mean and
    /// standard error.
    ///
    /// Errors if `runs` is empty, if runs have different episode counts, if
    /// a return is not finite, or if `config` is not a JSON object
    /// (`serde_json::Value::Null` is accepted and stored as `{}`).
    pub fn from_runs(
        domain: impl Into<String>,
        agent: impl Into<String>,
        truth: Vec<u32>,
        config: serde_json::Value,
        runs: Vec<RunResult>,
    ) -> Result<Self, ResultsError> {
        let config = match config {
            serde_json::Value::Null => serde_json::Value::Object(serde_json::Map::new()),
            v @ serde_json::Value::Object(_) => v,
            other => return Err(ResultsError::ConfigNotObject(other.to_string())),
        };
        let (mean, stderr) = episode_stats(&runs)?;
        Ok(Self {
            domain: domain.into(),
            agent: agent.into(),
            truth,
            config,
            runs,
            mean,
            stderr,
            belief_digest: None,
            complete: None,
        })
    }

    /// Number of episodes per run.
    pub fn episodes(&self) -> usize {
        self.mean.len()
    }

    /// Mean of the per-episode means over the 1-based, inclusive episode
    /// range `episodes` (e.g. `1..=10` for the first ten episodes).
    ///
    /// # Panics
    ///
    /// If the range is empty, starts at 0, or ends past the last episode;
    /// see [`Self::try_mean_over`] for a non-panicking version.
    pub fn mean_over(&self, episodes: RangeInclusive<usize>) -> f64 {
        let n = self.episodes();
        self.try_mean_over(episodes.clone()).unwrap_or_else(|| {
            panic!(
                "mean_over({}..={}): episodes are 1-based and there are {n} episodes",
                episodes.start(),
                episodes.end()
            )
        })
    }

    /// Like [`Self::mean_over`] but returns `None` for an empty or
    /// out-of-bounds range.
    pub fn try_mean_over(&self, episodes: RangeInclusive<usize>) -> Option<f64> {
        let (start, end) = (*episodes.start(), *episodes.end());
        if start == 0 || end < start || end > self.episodes() {
            return None;
        }
        let slice = &self.mean[start - 1..end];
        Some(slice.iter().sum::<f64>() / slice.len() as f64)
    }

    /// Mean and standard error, over runs, of each run's average return
    /// across all episodes. The mean equals the mean of [`Self::mean`].
    pub fn overall(&self) -> (f64, f64) {
        let per_run: Vec<f64> = self
            .runs
            .iter()
            .map(|r| r.returns.iter().sum::<f64>() / r.returns.len() as f64)
            .collect();
        summary_stats(&per_run)
    }

    /// Writes the results as pretty JSON, atomically: a temporary file in
    /// the same directory is written, fsynced and renamed over `path`.
    /// Missing parent directories are created.
    pub fn write_json(&self, path: impl AsRef<Path>) -> Result<(), ResultsError> {
        let path = path.as_ref();
        let mut bytes = serde_json::to_vec_pretty(self).map_err(|source| ResultsError::Json {
            path: path.to_path_buf(),
            source,
        })?;
        bytes.push(b'\n');
        write_atomic(path, "json", |tmp| {
            let mut f = File::create(tmp)?;
            f.write_all(&bytes)?;
            f.sync_all()
        })
        .map_err(|WriteError { path, source }| ResultsError::Io { path, source })
    }

    /// Reads and validates a results file written by [`Self::write_json`].
    pub fn read_json(path: impl AsRef<Path>) -> Result<Self, ResultsError> {
        let path = path.as_ref();
        let bytes = fs::read(path).map_err(|source| ResultsError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let results: Self =
            serde_json::from_slice(&bytes).map_err(|source| ResultsError::Json {
                path: path.to_path_buf(),
                source,
            })?;
        results.validate().map_err(|reason| ResultsError::Invalid {
            path: path.to_path_buf(),
            reason,
        })?;
        Ok(results)
    }

    /// Checks internal consistency (config is an object, runs agree on the
    /// episode count, mean/stderr have that length and match the runs).
    fn validate(&self) -> Result<(), Inconsistency> {
        if !self.config.is_object() {
            return Err(Inconsistency::ConfigNotObject);
        }
        let (mean, stderr) =
            episode_stats(&self.runs).map_err(|e| Inconsistency::Runs(Box::new(e)))?;
        if self.mean.len() != mean.len() || self.stderr.len() != stderr.len() {
            return Err(Inconsistency::Lengths {
                mean: self.mean.len(),
                stderr: self.stderr.len(),
                episodes: mean.len(),
            });
        }
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()));
        for (e, ((m, s), (m2, s2))) in self
            .mean
            .iter()
            .zip(&self.stderr)
            .zip(mean.iter().zip(&stderr))
            .enumerate()
        {
            if !close(*m, *m2) || !close(*s, *s2) {
                return Err(Inconsistency::Stats {
                    episode: e + 1,
                    stored_mean: *m,
                    stored_stderr: *s,
                    mean: *m2,
                    stderr: *s2,
                });
            }
        }
        Ok(())
    }
}

/// Per-episode mean and standard error over `runs`.
fn episode_stats(runs: &[RunResult]) -> Result<(Vec<f64>, Vec<f64>), ResultsError> {
    let first = runs.first().ok_or(ResultsError::NoRuns)?;
    let episodes = first.returns.len();
    for run in runs {
        if run.returns.len() != episodes {
            return Err(ResultsError::MismatchedEpisodes {
                seed: run.seed,
                expected: episodes,
                found: run.returns.len(),
            });
        }
        if let Some((e, &value)) = run.returns.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(ResultsError::NonFiniteReturn {
                seed: run.seed,
                episode: e + 1,
                value,
            });
        }
    }
    let mut column = Vec::with_capacity(runs.len());
    let (mut mean, mut stderr) = (Vec::with_capacity(episodes), Vec::with_capacity(episodes));
    for e in 0..episodes {
        column.clear();
        column.extend(runs.iter().map(|r| r.returns[e]));
        let (m, s) = summary_stats(&column);
        mean.push(m);
        stderr.push(s);
    }
    Ok((mean, stderr))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn f32_settings_are_recorded_as_written() {
        for (value, text) in [
            (0.001f32, "0.001"),
            (0.1, "0.1"),
            (0.85, "0.85"),
            (2.0, "2.0"),
        ] {
            assert_eq!(serde_json::json!(f32_setting(value)).to_string(), text);
        }
        assert_eq!(
            serde_json::json!(f64::from(0.001f32)).to_string(),
            "0.0010000000474974513",
            "what widening writes"
        );
        let training = robrl_actors::learner::prior::PriorTraining::default();
        let json = prior_training_json(&training).to_string();
        assert!(json.contains("\"learning_rate\":0.1,"), "{json}");
        assert!(json.contains("\"dropout\":0.1,"), "{json}");
        let back: robrl_actors::learner::prior::PriorTraining =
            serde_json::from_str(&json).expect("the same keys as the struct");
        assert_eq!(back, training);
    }

    fn run(seed: u64, returns: &[f64]) -> RunResult {
        RunResult {
            seed,
            returns: returns.to_vec(),
            belief_digest: None,
        }
    }

    fn example() -> ExperimentResults {
        ExperimentResults::from_runs(
            "tiger",
            "bapomcp",
            vec![0, 1],
            serde_json::json!({"particles": 100, "gamma": 0.95}),
            vec![
                run(1, &[1.0, 10.0, -2.0]),
                run(2, &[2.0, 20.0, -2.0]),
                run(3, &[6.0, 30.0, -2.0]),
            ],
        )
        .unwrap()
    }

    fn approx(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn summary_stats_hand_computed() {
        // mean 3, deviations -2,-1,3 -> ss 14, var 7, sd sqrt 7, se sqrt(7/3)
        let (m, s) = summary_stats(&[1.0, 2.0, 6.0]);
        assert!(approx(m, 3.0));
        assert!(approx(s, (7.0f64 / 3.0).sqrt()));
        assert_eq!(summary_stats(&[4.5]), (4.5, 0.0));
        let (m, s) = summary_stats(&[]);
        assert!(m.is_nan() && s.is_nan());
    }

    #[test]
    fn from_runs_computes_mean_and_stderr() {
        let r = example();
        assert_eq!(r.episodes(), 3);
        assert!(approx(r.mean[0], 3.0));
        assert!(approx(r.stderr[0], (7.0f64 / 3.0).sqrt()));
        // 10, 20, 30: mean 20, sd 10, se 10/sqrt 3
        assert!(approx(r.mean[1], 20.0));
        assert!(approx(r.stderr[1], 10.0 / 3.0f64.sqrt()));
        assert!(approx(r.mean[2], -2.0));
        assert!(approx(r.stderr[2], 0.0));
        assert!(approx(r.mean_over(1..=2), 11.5));
        assert!(approx(r.mean_over(1..=3), 7.0));
        assert!(approx(r.mean_over(2..=2), 20.0));
        assert_eq!(r.try_mean_over(0..=2), None);
        assert_eq!(r.try_mean_over(2..=4), None);
        // per-run averages 3, 20/3, 34/3 -> mean 7
        let (m, _) = r.overall();
        assert!(approx(m, 7.0));
    }

    #[test]
    #[should_panic(expected = "1-based")]
    fn mean_over_out_of_range_panics() {
        example().mean_over(1..=4);
    }

    #[test]
    fn single_run_has_zero_stderr() {
        let r = ExperimentResults::from_runs(
            "d",
            "a",
            vec![],
            serde_json::Value::Null,
            vec![run(7, &[1.5, 2.5])],
        )
        .unwrap();
        assert_eq!(r.mean, vec![1.5, 2.5]);
        assert_eq!(r.stderr, vec![0.0, 0.0]);
        assert_eq!(r.config, serde_json::json!({}));
    }

    #[test]
    fn errors() {
        let e = ExperimentResults::from_runs("d", "a", vec![], serde_json::json!({}), vec![])
            .unwrap_err();
        assert!(matches!(e, ResultsError::NoRuns));
        let e = ExperimentResults::from_runs(
            "d",
            "a",
            vec![],
            serde_json::json!({}),
            vec![run(1, &[1.0, 2.0]), run(9, &[1.0])],
        )
        .unwrap_err();
        assert!(matches!(
            e,
            ResultsError::MismatchedEpisodes {
                seed: 9,
                expected: 2,
                found: 1
            }
        ));
        assert!(e.to_string().contains("seed 9"));
        let e = ExperimentResults::from_runs(
            "d",
            "a",
            vec![],
            serde_json::json!({}),
            vec![run(1, &[1.0, f64::NAN])],
        )
        .unwrap_err();
        assert!(matches!(
            e,
            ResultsError::NonFiniteReturn {
                seed: 1,
                episode: 2,
                ..
            }
        ));
        let e = ExperimentResults::from_runs(
            "d",
            "a",
            vec![],
            serde_json::json!([1]),
            vec![run(1, &[1.0])],
        )
        .unwrap_err();
        assert!(matches!(e, ResultsError::ConfigNotObject(_)));
    }

    #[test]
    fn json_roundtrip_and_exact_keys() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub").join("tiger-bapomcp.json");
        let r = example();
        r.write_json(&path).unwrap();
        let back = ExperimentResults::read_json(&path).unwrap();
        assert_eq!(back, r);

        let v: serde_json::Value = serde_json::from_slice(&fs::read(&path).unwrap()).unwrap();
        let obj = v.as_object().unwrap();
        let mut keys: Vec<&str> = obj.keys().map(String::as_str).collect();
        keys.sort_unstable();
        assert_eq!(
            keys,
            [
                "agent", "config", "domain", "mean", "runs", "stderr", "truth"
            ]
        );
        assert_eq!(obj["domain"], "tiger");
        assert_eq!(obj["agent"], "bapomcp");
        assert_eq!(obj["truth"], serde_json::json!([0, 1]));
        assert_eq!(obj["config"]["particles"], 100);
        let run0 = obj["runs"][0].as_object().unwrap();
        let mut run_keys: Vec<&str> = run0.keys().map(String::as_str).collect();
        run_keys.sort_unstable();
        assert_eq!(run_keys, ["returns", "seed"]);
        assert_eq!(run0["seed"], 1);
        assert_eq!(obj["mean"].as_array().unwrap().len(), 3);
        assert_eq!(obj["stderr"].as_array().unwrap().len(), 3);

        // No temporary files are left behind.
        let names: Vec<_> = fs::read_dir(path.parent().unwrap())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("tiger-bapomcp.json")]);

        // Overwriting works.
        r.write_json(&path).unwrap();
        assert_eq!(ExperimentResults::read_json(&path).unwrap(), r);
    }

    #[test]
    fn read_errors_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("missing.json");
        let e = ExperimentResults::read_json(&missing).unwrap_err();
        assert!(matches!(e, ResultsError::Io { .. }));
        assert!(e.to_string().contains("missing.json"), "{e}");

        let bad = dir.path().join("bad.json");
        fs::write(&bad, b"{\"domain\": 3}").unwrap();
        let e = ExperimentResults::read_json(&bad).unwrap_err();
        assert!(matches!(e, ResultsError::Json { .. }));
        assert!(e.to_string().contains("bad.json"), "{e}");

        let inconsistent = dir.path().join("inconsistent.json");
        let mut r = example();
        r.mean[1] += 1.0;
        fs::write(&inconsistent, serde_json::to_vec(&r).unwrap()).unwrap();
        let e = ExperimentResults::read_json(&inconsistent).unwrap_err();
        assert!(matches!(e, ResultsError::Invalid { .. }));
        assert!(e.to_string().contains("inconsistent.json"), "{e}");
        assert!(e.to_string().contains("episode 2"), "{e}");
    }
}
