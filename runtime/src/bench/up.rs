//! The up section: a short real `robrl up` run (OTD, the bench's particles, simulations and
//! prior and trees, a few episodes, the embedded default's actors and cameras) as a child process, the
//! learner's and the planner's memory sampled while it runs, and the per-step phases of the
//! run's `timings.json`.
//!
//! Guarantees: the run is the ordinary `robrl up` (the same binary, a config written next to
//! its output with only the run's size changed); memory is sampled every [`SAMPLE_EVERY`]
//! from `/proc/PID/smaps_rollup` of the supervisor's children running `actor learner` and
//! `actor planner` ([`super::procfs`]); the phase figures are medians over every step of
//! `timings.json` (the lower middle of an even count). A run that fails, or outlives
//! [`RUN_LIMIT`] (it is killed), is an error naming its output directory, which is kept; a
//! finished run's directory is removed.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use super::procfs::{Peaks, actor_memory};
use super::{BenchSettings, Figures, Progress, fields};
use crate::actors::timing::{StepTiming, median};

/// How often the actors' memory is sampled.
pub const SAMPLE_EVERY: Duration = Duration::from_millis(100);
/// Longest the run may take.
pub const RUN_LIMIT: Duration = Duration::from_secs(1800);

/// Why the up section failed.
#[derive(Debug, thiserror::Error)]
pub enum UpBenchError {
    /// A file or directory of the run could not be written or read.
    #[error("bench up: {what} {}: {source}", path.display())]
    Io {
        /// What was being done.
        what: &'static str,
        /// The path.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The run ended unsuccessfully.
    #[error("bench up: robrl up exited with {status} (its output: {})", out.display())]
    Failed {
        /// Its exit status.
        status: std::process::ExitStatus,
        /// Its output directory.
        out: PathBuf,
    },
    /// The run took longer than [`RUN_LIMIT`] and was killed.
    #[error("bench up: robrl up ran over {} s and was killed (its output: {})", RUN_LIMIT.as_secs(), out.display())]
    TooLong {
        /// Its output directory.
        out: PathBuf,
    },
    /// The run's results.json did not read.
    #[error("bench up: {}: {why}", path.display())]
    Results {
        /// The file.
        path: PathBuf,
        /// Why.
        why: String,
    },
    /// The run's timings.json did not read.
    #[error("bench up: {}: {source}", path.display())]
    Timings {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: serde_json::Error,
    },
}

/// The config of the run: OTD, `settings`' particles, simulations, prior and episodes, output
/// into `out`; everything else the embedded default's.
pub fn config_text(settings: &BenchSettings, out: &Path, prior_cache: &Path) -> String {
    let t = &settings.training;
    format!(
        "[run]\ndomain = \"otd\"\nepisodes = {episodes}\nseed = 0\nout = {out:?}\n\n\
         [planner]\nsims = {sims}\ntrees = {trees}\n\n\
         [learner]\nparticles = {particles}\nprior_cache = {cache:?}\n\n\
         [learner.prior]\nepochs = {epochs}\nsamples = {samples}\nlr = {lr:?}\nhidden = {hidden}\n\
         dropout = {dropout:?}\nseed = {seed}\n",
        episodes = settings.up_episodes,
        out = out.display().to_string(),
        sims = settings.sims,
        trees = settings.trees,
        particles = settings.particles,
        cache = prior_cache.display().to_string(),
        epochs = t.epochs,
        samples = t.samples,
        lr = f64::from(t.learning_rate),
        hidden = t.hidden,
        dropout = f64::from(t.dropout),
        seed = t.seed,
    )
}

/// Runs the child to its end, sampling its actors' memory.
fn run_sampling(mut child: Child, out: &Path) -> Result<(Peaks, Duration), UpBenchError> {
    let started = Instant::now();
    let supervisor = child.id();
    let mut peaks = Peaks::default();
    loop {
        let status = child.try_wait().map_err(|source| UpBenchError::Io {
            what: "waiting for robrl up in",
            path: out.to_path_buf(),
            source,
        })?;
        if let Some(status) = status {
            if !status.success() {
                return Err(UpBenchError::Failed {
                    status,
                    out: out.to_path_buf(),
                });
            }
            return Ok((peaks, started.elapsed()));
        }
        if started.elapsed() > RUN_LIMIT {
            let _ = child.kill();
            let _ = child.wait();
            return Err(UpBenchError::TooLong {
                out: out.to_path_buf(),
            });
        }
        peaks.record(
            actor_memory(supervisor, "learner"),
            actor_memory(supervisor, "planner"),
            actor_memory(supervisor, "learner"),
        );
        std::thread::sleep(SAMPLE_EVERY);
    }
}

/// The error of `what`ing `path` (`map_err(io("creating", &dir))`).
pub fn io(what: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> UpBenchError {
    let path = path.to_path_buf();
    move |source| UpBenchError::Io { what, path, source }
}

/// The steps of a run that publish a next belief: all but the run's last.
pub fn published(steps: &[StepTiming]) -> &[StepTiming] {
    &steps[..steps.len().saturating_sub(1)]
}

/// The figures of a run's step timings.
pub fn timing_figures(steps: &[StepTiming]) -> Figures {
    let mut figures = Figures::default();
    let ms = |f: fn(&StepTiming) -> u64, keep: fn(&StepTiming) -> bool| {
        median(steps.iter().filter(|t| keep(t)).map(f).collect()) as f64 / 1e3
    };
    let every = |_: &StepTiming| true;
    figures.set(fields::UP_STEPS, steps.len() as u64);
    figures.number(fields::UP_PLANNING_MS, ms(|t| t.planning_us, every));
    // The steps that end an episode update nothing.
    figures.number(
        fields::UP_BELIEF_UPDATE_MS,
        ms(|t| t.update_us, |t| t.update_us > 0),
    );
    // The run's last step publishes nothing: it has no next belief.
    let publish = median(published(steps).iter().map(|t| t.publish_us).collect());
    figures.number(fields::ARENA_PUBLISH_MS, publish as f64 / 1e3);
    figures.number(fields::BELIEF_HANDOFF_US, ms(|t| t.handoff_ns, every));
    figures.number(fields::JOURNAL_FSYNC_MS, ms(|t| t.journal_us, every));
    figures.number(fields::STEP_OVERHEAD_MS, ms(|t| t.overhead_us, every));
    let outside = median(
        published(steps)
            .iter()
            .map(StepTiming::outside_planning_us)
            .collect(),
    );
    figures.number(fields::STEP_OUTSIDE_PLANNING_MS, outside as f64 / 1e3);
    figures
}

/// The memory figures of a run's peaks.
pub fn memory_figures(peaks: &Peaks) -> Figures {
    let mib = |kib: u64| kib as f64 / 1024.0;
    let mut figures = Figures::default();
    figures.set(fields::UP_MEMORY_SAMPLES, peaks.samples);
    if peaks.samples > 0 {
        figures.number(
            fields::LEARNER_PLANNER_PSS_MIB,
            mib(peaks.learner_planner_pss_kib),
        );
        figures.number(fields::LEARNER_PEAK_PSS_MIB, mib(peaks.learner.pss_kib));
        figures.number(fields::LEARNER_PEAK_RSS_MIB, mib(peaks.learner.rss_kib));
        figures.number(fields::PLANNER_PEAK_PSS_MIB, mib(peaks.planner.pss_kib));
        figures.number(fields::PLANNER_PEAK_RSS_MIB, mib(peaks.planner.rss_kib));
    }
    figures
}

/// One finished `robrl up` run of the bench.
pub struct UpRun {
    /// Its per-step timings (`timings.json`).
    pub steps: Vec<StepTiming>,
    /// The actors' memory peaks.
    pub peaks: Peaks,
    /// Start to exit.
    pub wall: Duration,
    /// Its episodes' returns (`results.json`).
    pub returns: Vec<f64>,
}

/// Runs `robrl up` with the bench's config in `settings.scratch/name` (cleared first, removed
/// after), with `extra` arguments after the config (e.g. `--record FILE`).
pub fn run_up(
    settings: &BenchSettings,
    name: &str,
    extra: &[&std::ffi::OsStr],
    progress: Progress<'_>,
) -> Result<UpRun, UpBenchError> {
    let dir = std::path::absolute(settings.scratch.join(name))
        .map_err(io("resolving", &settings.scratch))?;
    let cache = std::path::absolute(&settings.prior_cache)
        .map_err(io("resolving", &settings.prior_cache))?;
    let out = dir.join("run");
    if dir.exists() {
        std::fs::remove_dir_all(&dir).map_err(io("clearing", &dir))?;
    }
    std::fs::create_dir_all(&dir).map_err(io("creating", &dir))?;
    let config = dir.join("robrl.toml");
    std::fs::write(&config, config_text(settings, &out, &cache)).map_err(io("writing", &config))?;
    progress(&format!(
        "bench: {name}: robrl up, {} episode(s) at P = {}, {} sims, into {}",
        settings.up_episodes,
        settings.particles,
        settings.sims,
        out.display()
    ));
    // Its console goes to stderr: stdout carries only the bench's own output.
    let console = || {
        std::io::stderr()
            .as_fd()
            .try_clone_to_owned()
            .map(Stdio::from)
    };
    use std::os::fd::AsFd;
    let child = Command::new(&settings.exe)
        .arg("up")
        .arg("--config")
        .arg(&config)
        .arg("--quiet")
        .arg("-q")
        .args(extra)
        .stdin(Stdio::null())
        .stdout(console().map_err(io("duplicating stderr for", &out))?)
        .stderr(console().map_err(io("duplicating stderr for", &out))?)
        .spawn()
        .map_err(io("starting robrl up for", &out))?;
    let (peaks, wall) = run_sampling(child, &out)?;
    let timings = out.join("timings.json");
    let bytes = std::fs::read(&timings).map_err(io("reading", &timings))?;
    #[derive(serde::Deserialize)]
    struct Written {
        steps: Vec<StepTiming>,
    }
    let written: Written =
        serde_json::from_slice(&bytes).map_err(|source| UpBenchError::Timings {
            path: timings.clone(),
            source,
        })?;
    let results = out.join("results.json");
    let returns = crate::results::ExperimentResults::read_json(&results)
        .map_err(|e| UpBenchError::Results {
            path: results.clone(),
            why: e.to_string(),
        })?
        .runs
        .into_iter()
        .next()
        .map(|run| run.returns)
        .unwrap_or_default();
    std::fs::remove_dir_all(&dir).map_err(io("removing", &dir))?;
    Ok(UpRun {
        steps: written.steps,
        peaks,
        wall,
        returns,
    })
}

/// Runs `robrl up` under `settings.scratch` and returns its figures.
pub fn figures(settings: &BenchSettings, progress: Progress<'_>) -> Result<Figures, UpBenchError> {
    let run = run_up(settings, "up", &[], progress)?;
    let mut figures = timing_figures(&run.steps);
    figures.extend(memory_figures(&run.peaks));
    figures.number(fields::UP_WALL_S, run.wall.as_secs_f64());
    Ok(figures)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn step(planning_us: u64, update_us: u64, publish_us: u64) -> StepTiming {
        StepTiming {
            planning_us,
            update_us,
            publish_us,
            overhead_us: 10,
            journal_us: 1,
            handoff_ns: 2_000,
            ..StepTiming::default()
        }
    }

    #[test]
    fn phases_are_medians_without_the_steps_that_do_not_have_them() {
        let steps = [
            step(100_000, 50_000, 4_000),
            step(120_000, 0, 6_000),
            step(110_000, 70_000, 5_000),
            step(130_000, 60_000, 0),
        ];
        let figures = timing_figures(&steps);
        let get = |f| figures.get(f).cloned().unwrap_or_default();
        assert_eq!(get(fields::UP_STEPS), json!(4));
        assert_eq!(get(fields::UP_PLANNING_MS), json!(110.0));
        // The episode's end (update 0) has no update.
        assert_eq!(get(fields::UP_BELIEF_UPDATE_MS), json!(60.0));
        // The last step publishes nothing.
        assert_eq!(get(fields::ARENA_PUBLISH_MS), json!(5.0));
        assert_eq!(get(fields::BELIEF_HANDOFF_US), json!(2.0));
        // 10 + 1 + update + publish, over the published steps: 54.011, 6.011, 75.011.
        assert_eq!(get(fields::STEP_OUTSIDE_PLANNING_MS), json!(54.011));
        assert_eq!(timing_figures(&[]).get(fields::UP_STEPS), Some(&json!(0)));
    }

    #[test]
    fn the_config_is_one_robrl_up_accepts() {
        let settings = BenchSettings {
            sections: vec![super::super::Section::Up],
            particles: 16,
            small_particles: 4,
            sims: 8,
            trees: 2,
            searches: 1,
            ba_steps: 1,
            training: Default::default(),
            prior_cache: "cache".into(),
            scratch: "scratch".into(),
            up_episodes: 2,
            exe: "robrl".into(),
            threads: 1,
        };
        let text = config_text(&settings, Path::new("/tmp/o ut"), Path::new("/tmp/c"));
        let path = std::env::temp_dir().join(format!("bench-up-{}.toml", std::process::id()));
        std::fs::write(&path, &text).expect("written");
        let config = crate::config::Config::load(Some(&path), &crate::config::Overrides::default());
        let _ = std::fs::remove_file(&path);
        let config = config.expect("robrl up takes the bench's config");
        assert_eq!(config.learner.particles, 16);
        assert_eq!(config.planner.sims, Some(8));
        assert_eq!(config.planner.trees, 2);
        assert_eq!(config.run.out, Path::new("/tmp/o ut"));
        assert_eq!(config.learner.prior_cache, Path::new("/tmp/c"));
        assert_eq!(config.learner.prior, settings.training);
    }
}
