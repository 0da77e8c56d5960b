//! Reduced versions of the paper's experiments: they fail if learning stops improving the
//! return, or if a run stops being a pure function of its seed and budget.
//!
//! The networks are narrower (32 instead of 128 units) and the budgets smaller than the README's
//! full runs, so the suite stays within minutes on 2 cores; the algorithm is the same.

use clap::Parser;
use robrl_runtime::cli::{Cli, Command};
use robrl_runtime::experiment::{Silent, run_experiment};
use robrl_runtime::results::ExperimentResults;

fn run(args: &str, dir: &std::path::Path) -> Vec<ExperimentResults> {
    let line = format!(
        "robrl experiment --quiet --jobs 2 --prior-cache {} --out {} {args}",
        dir.join("priors").display(),
        dir.join("out").display()
    );
    let cli = Cli::try_parse_from(line.split_whitespace()).expect("valid arguments");
    let Command::Experiment(args) = cli.command else {
        unreachable!("an experiment command")
    };
    let spec = args.validate().expect("valid settings");
    run_experiment(&spec, &Silent).expect("the experiment runs")
}

const REDUCED: &str = "--domain otd --truth 0,2,1 --runs 2 --episodes 3 --sims 256 --particles 128 \
                       --prior-hidden 32 --prior-epochs 1000 --prior-samples 3000";

#[test]
fn factored_agent_learns_the_order_within_an_episode() {
    let dir = tempfile::tempdir().expect("temp dir");
    let results = run(&format!("--agent factored {REDUCED}"), dir.path());
    let factored = &results[0];
    let first = factored.mean[0];
    let later = factored.mean_over(2..=3);
    // Episode 1 acts on the prior alone (171.05: fetch all tools, then deliver); once the order
    // is learned the optimum is 203.145. The reduced networks leave a small margin.
    assert!(
        later >= 190.0,
        "episodes 2-3 average {later:.2}, expected near 203.145"
    );
    assert!(
        later > first + 15.0,
        "episode 1 ({first:.2}) starts from the prior and is lower"
    );
    // The same seeds and budget give the same returns, with the prior now read from the cache.
    let again = run(&format!("--agent factored {REDUCED}"), dir.path());
    assert_eq!(
        again[0].runs, factored.runs,
        "a run is a pure function of seed and budget"
    );
}

#[test]
fn std_learner_runs_reproducibly_from_its_prior() {
    let dir = tempfile::tempdir().expect("temp dir");
    let args = "--agent factored --domain std --truth 20,10 --runs 1 --episodes 2 --sims 128 --particles 64 \
                --prior-hidden 16 --prior-epochs 100 --prior-samples 500";
    let results = run(args, dir.path());
    let curve = &results[0].mean;
    assert_eq!(curve.len(), 2);
    assert!(curve.iter().all(|r| r.is_finite()));
    let again = run(args, dir.path());
    assert_eq!(
        again[0].runs, results[0].runs,
        "a run is a pure function of seed and budget"
    );
}

#[test]
fn std_with_human_clocks_has_its_own_prior_and_runs_reproducibly() {
    let dir = tempfile::tempdir().expect("temp dir");
    let base = "--agent factored --domain std --truth 10,20 --runs 1 --episodes 2 --sims 128 --particles 64 \
                --prior-hidden 16 --prior-epochs 100 --prior-samples 500";
    let clocked = format!("{base} --human-clocks");
    let results = run(&clocked, dir.path());
    assert_eq!(results[0].config["human_clocks"], true);
    assert!(results[0].mean.iter().all(|r| r.is_finite()));
    let blind = run(base, dir.path());
    assert_eq!(blind[0].config["human_clocks"], false);
    let cached = std::fs::read_dir(dir.path().join("priors"))
        .expect("the prior cache")
        .count();
    assert_eq!(
        cached, 2,
        "a prior with clocks never stands in for one without"
    );
    let again = run(&clocked, dir.path());
    assert_eq!(
        again[0].runs, results[0].runs,
        "same seed and budget, same run"
    );
}
