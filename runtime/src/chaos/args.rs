//! The arguments of `robrl chaos` and their check into a [`CampaignSpec`].
//!
//! Guarantees: every value the campaign uses is checked here, the first bad one is named in the
//! error ([`ArgError`], shown as one line, exit code 2); the checked spec's output directory is
//! absolute, so the actors' `--config` paths the campaign matches in `/proc` are unambiguous.

use std::path::PathBuf;
use std::time::Duration;

use clap::Args;

/// Arguments of `robrl chaos`.
#[derive(Debug, Args, Clone)]
pub struct ChaosArgs {
    /// Kill events, spread over the run (with --pairs about a third of them kill two actors).
    #[arg(long)]
    pub kills: u32,
    /// Seed of the fault plan (which actors, at which step): the plan is a function of it.
    #[arg(long)]
    pub seed: u64,
    /// SIGSTOP events: an actor stopped for --hang-secs, then SIGCONT if still there.
    #[arg(long, default_value_t = 0)]
    pub hangs: u32,
    /// Some kill events kill two actors a few ms apart (half of them the learner and perception).
    #[arg(long)]
    pub pairs: bool,
    /// Domain of both runs: otd or std.
    #[arg(long, default_value = "otd")]
    pub domain: String,
    /// The hidden truth of both runs (comma-separated; default: the config's).
    #[arg(long)]
    pub truth: Option<String>,
    /// Episodes of both runs.
    #[arg(long, default_value_t = 5)]
    pub episodes: u64,
    /// Planner simulations per step (a budget makes the runs deterministic).
    #[arg(long, default_value_t = 256)]
    pub sims: u64,
    /// The run seed of both runs (robrl up --seed; default: the config's).
    #[arg(long)]
    pub run_seed: Option<u64>,
    /// Output directory: reference/, chaos/, their logs, campaign.toml and chaos.json.
    #[arg(long, default_value = "out/chaos")]
    pub out: PathBuf,
    /// Config of both runs (default: the embedded deploy/robrl.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// supervisor.max_restarts of both runs (a campaign restarts actors far more often than
    /// production does).
    #[arg(long, default_value_t = 100)]
    pub max_restarts: u32,
    /// Seconds without a new journal record after which the disturbed run counts as frozen.
    #[arg(long, default_value_t = 120)]
    pub frozen_after: u64,
    /// Seconds each hung actor stays stopped (unless the supervisor replaces it first).
    #[arg(long, default_value_t = 10)]
    pub hang_secs: u64,
}

/// A bad argument: its name (without dashes) and what is wrong.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[error("invalid value for --{arg}: {reason}")]
pub struct ArgError {
    /// The argument.
    pub arg: &'static str,
    /// What is wrong.
    pub reason: String,
}

impl ArgError {
    fn new(arg: &'static str, reason: impl Into<String>) -> Self {
        Self {
            arg,
            reason: reason.into(),
        }
    }
}

/// A checked campaign.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CampaignSpec {
    /// Kill events.
    pub kills: u32,
    /// Plan seed.
    pub seed: u64,
    /// SIGSTOP events.
    pub hangs: u32,
    /// Pairs of kills.
    pub pairs: bool,
    /// `otd` or `std`.
    pub domain: String,
    /// The truth, as given.
    pub truth: Option<String>,
    /// Episodes.
    pub episodes: u64,
    /// Simulations per step.
    pub sims: u64,
    /// The run seed.
    pub run_seed: Option<u64>,
    /// Absolute output directory.
    pub out: PathBuf,
    /// The config of both runs.
    pub config: Option<PathBuf>,
    /// supervisor.max_restarts.
    pub max_restarts: u32,
    /// The frozen bound.
    pub frozen_after: Duration,
    /// How long a hung actor stays stopped.
    pub hang: Duration,
}

fn at_least_one(arg: &'static str, value: u64) -> Result<u64, ArgError> {
    if value == 0 {
        Err(ArgError::new(arg, "must be at least 1"))
    } else {
        Ok(value)
    }
}

impl ChaosArgs {
    /// Checks every argument.
    pub fn validate(&self) -> Result<CampaignSpec, ArgError> {
        if !matches!(self.domain.as_str(), "otd" | "std") {
            return Err(ArgError::new(
                "domain",
                format!("unknown domain '{}' (expected otd or std)", self.domain),
            ));
        }
        let bad_truth = self
            .truth
            .as_deref()
            .and_then(|t| t.split(',').find(|t| t.trim().parse::<u32>().is_err()));
        if let Some(bad) = bad_truth {
            return Err(ArgError::new(
                "truth",
                format!("'{bad}' is not a non-negative integer"),
            ));
        }
        let episodes = at_least_one("episodes", self.episodes)?;
        if episodes > 10_000 {
            return Err(ArgError::new("episodes", "at most 10000"));
        }
        if let Some(config) = self.config.as_ref().filter(|c| !c.is_file()) {
            return Err(ArgError::new(
                "config",
                format!("{}: no such file", config.display()),
            ));
        }
        if self.out.exists() && !self.out.is_dir() {
            return Err(ArgError::new(
                "out",
                format!("{} is not a directory", self.out.display()),
            ));
        }
        let out = std::path::absolute(&self.out)
            .map_err(|e| ArgError::new("out", format!("{}: {e}", self.out.display())))?;
        Ok(CampaignSpec {
            kills: self.kills,
            seed: self.seed,
            hangs: self.hangs,
            pairs: self.pairs,
            domain: self.domain.clone(),
            truth: self.truth.clone(),
            episodes,
            sims: at_least_one("sims", self.sims)?,
            run_seed: self.run_seed,
            out,
            config: self.config.clone(),
            max_restarts: u32::try_from(at_least_one(
                "max-restarts",
                u64::from(self.max_restarts),
            )?)
            .unwrap_or(u32::MAX),
            frozen_after: Duration::from_secs(at_least_one("frozen-after", self.frozen_after)?),
            hang: Duration::from_secs(at_least_one("hang-secs", self.hang_secs)?),
        })
    }
}

impl CampaignSpec {
    /// The `robrl up` arguments both runs share, after `up --quiet --config <campaign.toml>`.
    pub fn up_args(&self) -> Vec<String> {
        let mut args = vec![
            "--domain".to_owned(),
            self.domain.clone(),
            "--episodes".to_owned(),
            self.episodes.to_string(),
            "--sims".to_owned(),
            self.sims.to_string(),
        ];
        if let Some(truth) = &self.truth {
            args.extend(["--truth".to_owned(), truth.clone()]);
        }
        if let Some(seed) = self.run_seed {
            args.extend(["--seed".to_owned(), seed.to_string()]);
        }
        args
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Wrapper {
        #[command(flatten)]
        args: ChaosArgs,
    }

    fn parse(extra: &[&str]) -> ChaosArgs {
        let mut argv = vec!["chaos", "--kills", "3", "--seed", "1"];
        argv.extend_from_slice(extra);
        Wrapper::parse_from(argv).args
    }

    #[test]
    fn defaults_make_a_deterministic_otd_campaign() {
        let spec = parse(&[]).validate().expect("valid");
        assert_eq!(
            (spec.kills, spec.seed, spec.hangs, spec.pairs),
            (3, 1, 0, false)
        );
        assert_eq!((spec.episodes, spec.sims), (5, 256));
        assert!(spec.out.is_absolute());
        assert_eq!(spec.frozen_after, Duration::from_secs(120));
        assert_eq!(
            spec.up_args(),
            ["--domain", "otd", "--episodes", "5", "--sims", "256"]
        );
        let spec = parse(&["--truth", "2,0,1", "--run-seed", "77"])
            .validate()
            .expect("valid");
        assert_eq!(spec.up_args()[6..], ["--truth", "2,0,1", "--seed", "77"]);
    }

    #[test]
    fn a_bad_argument_is_named() {
        let cases: [(&[&str], &str); 6] = [
            (&["--domain", "chess"], "domain"),
            (&["--truth", "1,x"], "truth"),
            (&["--episodes", "0"], "episodes"),
            (&["--sims", "0"], "sims"),
            (&["--frozen-after", "0"], "frozen-after"),
            (&["--config", "/nonexistent/robrl.toml"], "config"),
        ];
        for (extra, arg) in cases {
            assert_eq!(parse(extra).validate().map_err(|e| e.arg), Err(arg));
        }
    }
}
