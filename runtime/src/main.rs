//! The `robrl` binary.

use std::process::ExitCode;

use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use robrl_runtime::bench;
use robrl_runtime::cli::{BenchArgs, Cli, Command, ExperimentArgs};
use robrl_runtime::experiment::output::{prepare_out_dir, write_outputs};
use robrl_runtime::experiment::{AgentKind, Progress, Silent, UsageError, run_experiment};
use robrl_runtime::report::episode_table;

/// Exit code of a usage error (bad argument, config or file given by the user).
const USAGE: u8 = 2;

struct Bar(ProgressBar);

impl Progress for Bar {
    fn episode_done(&self, agent: AgentKind, seed: u64, episode: u64, ret: f64) {
        self.0.set_message(format!(
            "{} seed {seed} ep {}: {ret:.2}",
            agent.name(),
            episode + 1
        ));
        self.0.inc(1);
    }
}

fn experiment(args: &ExperimentArgs) -> anyhow::Result<()> {
    let spec = args.validate()?;
    prepare_out_dir(&spec.out)?;
    let total = spec.runs * spec.episodes * spec.agents.len() as u64;
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(total)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} episodes (eta {eta}) {msg}",
        )
        .expect("a valid template")
        .progress_chars("=> "),
    );
    let progress = Bar(bar);
    let all = if args.quiet {
        run_experiment(&spec, &Silent)?
    } else {
        run_experiment(&spec, &progress)?
    };
    progress.0.finish_and_clear();
    let refs: Vec<_> = all.iter().collect();
    println!(
        "{} truth {:?}, {} run(s) x {} episode(s), {} sims, exploration {}",
        spec.domain.name(),
        spec.truth,
        spec.runs,
        spec.episodes,
        spec.sims,
        spec.exploration
    );
    print!("{}", episode_table(&refs));
    for path in write_outputs(&spec.out, &all)? {
        println!("wrote {}", path.display());
    }
    Ok(())
}

fn bench_command(args: &BenchArgs) -> anyhow::Result<()> {
    match args.target.as_str() {
        "planner" => {
            print!(
                "{}",
                bench::render(&bench::planner_figures(args.sims, args.searches))
            );
            Ok(())
        }
        other => Err(UsageError::new(
            "target",
            format!("unknown bench '{other}' (expected planner)"),
        )
        .into()),
    }
}

/// Parses the command line; a bad argument gets one line naming it and exit code 2.
fn parse_cli() -> Result<Cli, ExitCode> {
    Cli::try_parse().map_err(|error| {
        use clap::error::ErrorKind;
        if matches!(
            error.kind(),
            ErrorKind::DisplayHelp | ErrorKind::DisplayVersion
        ) || matches!(
            error.kind(),
            ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
        ) {
            let _ = error.print();
            return ExitCode::SUCCESS;
        }
        let rendered = error.render().to_string();
        let first = rendered.lines().next().unwrap_or("invalid arguments");
        let first = first.strip_prefix("error: ").unwrap_or(first);
        eprintln!("robrl: error: {first} (see robrl --help)");
        ExitCode::from(USAGE)
    })
}

fn main() -> ExitCode {
    let cli = match parse_cli() {
        Ok(cli) => cli,
        Err(code) => return code,
    };
    let outcome = match &cli.command {
        Command::Experiment(args) => experiment(args),
        Command::Bench(args) => bench_command(args),
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("robrl: error: {error:#}");
            if error.downcast_ref::<UsageError>().is_some() {
                ExitCode::from(USAGE)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}
