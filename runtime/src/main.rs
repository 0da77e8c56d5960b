//! The `robrl` binary.

use std::path::Path;
use std::process::ExitCode;
use std::sync::Mutex;

use clap::Parser;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use robrl_actors::learner::Variant;
use robrl_actors::learner::prior::train_ensemble;
use robrl_runtime::bench;
use robrl_runtime::cli::{
    ActorArgs, BenchArgs, CheckArgs, Cli, Command, ExperimentArgs, PriorCommandArgs, ReportArgs,
    UpArgs,
};
use robrl_runtime::config::{Config, ConfigError};
use robrl_runtime::domain::{DomainKind, World};
use robrl_runtime::experiment::output::{prepare_out_dir, write_outputs};
use robrl_runtime::experiment::{AgentKind, Progress, UsageError, run_experiment};
use robrl_runtime::logging::progress::ProgressLog;
use robrl_runtime::report::episode_table;
use robrl_runtime::store::prior::{Provenance, write_prior};

/// Exit code of a usage error (bad argument, config or file given by the user).
const USAGE: u8 = 2;

/// Progress bars on stderr (hidden with `--quiet`); when stderr is not a terminal, progress
/// log lines instead ([`ProgressLog`]).
struct Bars {
    multi: MultiProgress,
    episodes: ProgressBar,
    prior: Mutex<Option<ProgressBar>>,
    quiet: bool,
    /// Stderr is not a terminal (and not `--quiet`): progress goes to the log.
    lines: bool,
    episode_lines: Option<ProgressLog>,
    prior_lines: Mutex<Option<ProgressLog>>,
}

fn style(template: &str) -> ProgressStyle {
    ProgressStyle::with_template(template)
        .expect("a valid template")
        .progress_chars("=> ")
}

impl Bars {
    fn new(total_episodes: u64, quiet: bool) -> Self {
        let multi = MultiProgress::new();
        let episodes = if quiet {
            ProgressBar::hidden()
        } else {
            multi.add(ProgressBar::new(total_episodes))
        };
        episodes.set_style(style(
            "{elapsed_precise} [{bar:30}] {pos}/{len} episodes (eta {eta}) {msg}",
        ));
        let lines = !quiet && !std::io::IsTerminal::is_terminal(&std::io::stderr());
        Self {
            multi,
            episodes,
            prior: Mutex::new(None),
            quiet,
            lines,
            episode_lines: (lines && total_episodes > 0)
                .then(|| ProgressLog::new("experiment", "episodes", total_episodes)),
            prior_lines: Mutex::new(None),
        }
    }

    fn finish(&self) {
        self.episodes.finish_and_clear();
    }
}

impl Progress for Bars {
    fn prior_started(&self, variant: Variant, epochs: u64) {
        let bar = if self.quiet {
            ProgressBar::hidden()
        } else {
            self.multi.add(ProgressBar::new(epochs))
        };
        bar.set_style(style(
            "{elapsed_precise} [{bar:30}] {pos}/{len} prior epochs (eta {eta}) {msg}",
        ));
        bar.set_message(format!("{} prior", variant.name()));
        *self.prior.lock().expect("progress lock") = Some(bar);
        if self.lines {
            let what = format!("{} prior training", variant.name());
            *self.prior_lines.lock().expect("progress lock") =
                Some(ProgressLog::new(what, "epochs", epochs));
        }
    }

    fn prior_epoch(&self) {
        if let Some(bar) = self.prior.lock().expect("progress lock").as_ref() {
            bar.inc(1);
        }
        if let Some(lines) = self.prior_lines.lock().expect("progress lock").as_ref() {
            lines.advance(1);
        }
    }

    fn prior_ready(&self, path: &Path, provenance: Provenance) {
        if let Some(bar) = self.prior.lock().expect("progress lock").take() {
            bar.finish_and_clear();
        }
        let how = match provenance {
            Provenance::Cached => "reusing cached prior",
            Provenance::Trained => "trained prior",
        };
        self.prior_lines.lock().expect("progress lock").take();
        if self.lines {
            tracing::info!(path = %path.display(), "{how}");
        } else if !self.quiet {
            let _ = self.multi.println(format!("{how} {}", path.display()));
        }
    }

    fn episode_done(&self, agent: AgentKind, seed: u64, episode: u64, ret: f64) {
        self.episodes.set_message(format!(
            "{} seed {seed} ep {}: {ret:.2}",
            agent.name(),
            episode + 1
        ));
        self.episodes.inc(1);
        if let Some(lines) = &self.episode_lines {
            lines.advance(1);
        }
    }
}

fn experiment(args: &ExperimentArgs) -> anyhow::Result<()> {
    let spec = args.validate()?;
    prepare_out_dir(&spec.out)?;
    let total = spec.runs * spec.episodes * spec.agents.len() as u64;
    let bars = Bars::new(total, args.quiet);
    let all = run_experiment(&spec, &bars)?;
    bars.finish();
    // Files first: a closed stdout must never cost the results.
    let written = write_outputs(&spec.out, &all)?;
    let refs: Vec<_> = all.iter().collect();
    let mut text = format!(
        "{} truth {:?}, {} run(s) x {} episode(s), {} sims, exploration {}, {} particles\n",
        spec.domain.name(),
        spec.truth,
        spec.runs,
        spec.episodes,
        spec.planner
            .sims
            .map_or_else(|| "deadline-bound".to_owned(), |sims| sims.to_string()),
        spec.planner.exploration,
        spec.belief.particles
    );
    text.push_str(&episode_table(&refs));
    for path in written {
        text.push_str(&format!("wrote {}\n", path.display()));
    }
    say(&text);
    Ok(())
}

/// Prints to stdout; a closed pipe (`robrl ... | head`) is not an error.
fn say(text: &str) {
    use std::io::Write;
    let _ = std::io::stdout().lock().write_all(text.as_bytes());
}

fn prior(args: &PriorCommandArgs) -> anyhow::Result<()> {
    let command = args.validate()?;
    let bars = Bars::new(0, args.quiet);
    let params = command.world.prior_params();
    let started = std::time::Instant::now();
    let ensemble = match &command.world {
        World::Otd(domain) => train_with_bars(domain, &command, params, &bars)?,
        World::Std(domain) => train_with_bars(domain, &command, params, &bars)?,
    };
    write_prior(&command.out, &ensemble)?;
    bars.prior_ready(&command.out, Provenance::Trained);
    let mut text = format!(
        "{} members in {:.1} s ({:.2} s per member on {} thread(s))\n",
        ensemble.members.len(),
        started.elapsed().as_secs_f64(),
        started.elapsed().as_secs_f64() / ensemble.members.len() as f64
            * command.jobs.min(ensemble.members.len()) as f64,
        command.jobs
    );
    for member in &ensemble.members {
        text.push_str(&format!(
            "  truth {:?}: final loss transition {:.4}, observation {:.4}\n",
            member.truth, member.final_loss.0, member.final_loss.1
        ));
    }
    text.push_str(&format!("wrote {}\n", command.out.display()));
    say(&text);
    Ok(())
}

fn train_with_bars<D: robrl_domains::FactoredPomdp + Sync>(
    domain: &D,
    command: &robrl_runtime::cli::PriorCommand,
    params: Vec<(String, String)>,
    bars: &Bars,
) -> anyhow::Result<robrl_actors::learner::prior::PriorEnsemble> {
    let members = domain.prior_hypotheses().len() as u64;
    bars.prior_started(
        command.variant,
        2 * members * command.training.epochs as u64,
    );
    Ok(train_ensemble(
        domain,
        command.variant,
        &command.training,
        params,
        command.jobs,
        &|| bars.prior_epoch(),
    )?)
}

fn report(args: &ReportArgs) -> anyhow::Result<()> {
    let mut all = args
        .files
        .iter()
        .map(robrl_runtime::results::ExperimentResults::read_json)
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| UsageError::new("files", e.to_string()))?;
    // Columns are labelled by agent; when an agent repeats, its truth tells the columns apart.
    let repeated = |name: &str| all.iter().filter(|r| r.agent == name).count() > 1;
    let labels: Vec<String> = all
        .iter()
        .map(|r| {
            let truth: Vec<String> = r.truth.iter().map(u32::to_string).collect();
            if repeated(&r.agent) {
                format!("{} ({})", r.agent, truth.join(","))
            } else {
                r.agent.clone()
            }
        })
        .collect();
    for (results, label) in all.iter_mut().zip(labels) {
        results.agent = label;
    }
    let refs: Vec<_> = all.iter().collect();
    let longest = refs.iter().map(|r| r.episodes()).max().unwrap_or(0);
    let mut text = if longest > robrl_runtime::plot::LOG_AXIS_FROM {
        let rows = robrl_runtime::report::log_spaced_episodes(longest);
        robrl_runtime::report::markdown_table_episodes(&refs, &rows)
    } else {
        robrl_runtime::report::markdown_table(&refs)
    };
    // Sample efficiency against the exact optimum, for the results of a domain robrl solves.
    let with_optimum: Vec<_> = refs
        .iter()
        .filter_map(|results| {
            let domain: robrl_runtime::domain::DomainKind = results.domain.parse().ok()?;
            let solved = robrl_runtime::optimum::solve(domain, &results.truth).ok()?;
            Some((*results, solved.optimum.value))
        })
        .collect();
    if !with_optimum.is_empty() {
        text.push('\n');
        text.push_str(&robrl_runtime::report::optimum_table(&with_optimum));
    }
    if let Some(png) = &args.plot {
        let upper = refs.iter().find(|r| r.agent.starts_with("pomcp-true"));
        let curves: Vec<robrl_runtime::plot::Curve> = refs
            .iter()
            .filter(|r| !r.agent.starts_with("pomcp-true"))
            .map(|r| robrl_runtime::plot::Curve::from_results(r))
            .collect();
        let upper = upper.map(|r| {
            robrl_runtime::plot::Curve::from_results(r)
                .with_label(format!("{} (upper bound)", r.agent))
        });
        let title = format!(
            "{} truth {:?}",
            refs[0].domain.to_uppercase(),
            refs[0].truth
        );
        robrl_runtime::plot::learning_curves_png(png, &title, &curves, upper.as_ref())?;
        text.push_str(&format!("wrote {}\n", png.display()));
    }
    say(&text);
    Ok(())
}

fn optimum(args: &robrl_runtime::optimum::OptimumArgs) -> anyhow::Result<()> {
    use robrl_runtime::optimum;
    use std::io::IsTerminal;
    let truths = optimum::truths(args)?;
    let progress = truths.len() > 1 && std::io::stderr().is_terminal();
    let mut rows = Vec::with_capacity(truths.len());
    for (i, truth) in truths.iter().enumerate() {
        if progress {
            eprint!("\rsolving truth {}/{}", i + 1, truths.len());
        }
        rows.push(optimum::solve(args.domain, truth)?);
    }
    if progress {
        eprint!("\r\x1b[K");
    }
    say(&optimum::render(args.domain, &rows));
    Ok(())
}

fn bench_command(args: &BenchArgs) -> anyhow::Result<()> {
    let sections = bench::Section::parse_all(&args.sections)?;
    let training = args.prior.validate(DomainKind::Otd)?;
    for (field, value) in [
        (robrl_runtime::params::Field::Particles, args.particles),
        (
            robrl_runtime::params::Field::Particles,
            args.small_particles,
        ),
    ] {
        robrl_runtime::params::count(field, value as u64).map_err(UsageError::from)?;
    }
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let trees = robrl_runtime::params::within(
        robrl_runtime::params::Field::Trees,
        args.trees.unwrap_or(threads as u64),
        1,
        robrl_runtime::params::MAX_TREES,
    )
    .map_err(UsageError::from)?;
    let settings = bench::BenchSettings {
        sections,
        particles: args.particles,
        small_particles: args.small_particles,
        sims: args.sims.max(1),
        trees: trees as usize,
        searches: args.searches.max(1),
        ba_steps: args.ba_steps.max(1),
        training,
        prior_cache: args.prior_cache.clone(),
        scratch: args.dir.clone(),
        up_episodes: args.up_episodes.max(1),
        exe: std::env::current_exe()?,
        threads,
    };
    let figures = bench::run(&settings, &|line| eprintln!("{line}"))?;
    if args.json {
        say(&format!("{}\n", bench::to_json(&settings, &figures)));
    } else {
        say(&bench::render(&figures));
    }
    Ok(())
}

/// Prior training progress of `robrl up`.
struct UpBars(Bars);

impl robrl_runtime::up::PriorProgress for UpBars {
    fn started(&self, epochs: u64) {
        self.0.prior_started(Variant::Factored, epochs);
    }
    fn epoch(&self) {
        self.0.prior_epoch();
    }
    fn ready(&self, path: &Path, provenance: Provenance) {
        self.0.prior_ready(path, provenance);
    }
}

/// `robrl up`; its exit status: 0 completed, 143/130 stopped by SIGTERM/SIGINT, 1 escalated,
/// 65 damaged stored data, 74 a full or unwritable store (see `UpReport::exit_code`).
/// `robrl inspect`: the summary (or one step) on stdout, the plot if asked.
fn inspect(args: &robrl_runtime::cli::InspectArgs) -> anyhow::Result<()> {
    use robrl_runtime::inspect::{RecordedRun, step, summary};
    let recording = robrl_runtime::record::Recording::open(&args.file)?;
    let run = RecordedRun::of(&recording)?;
    match args.step {
        Some(key) => match step(&run, key) {
            Some(text) => say(&text),
            None => anyhow::bail!(
                "{}: nothing of episode {} step {} is recorded",
                args.file.display(),
                key.0,
                key.1
            ),
        },
        None => say(&summary(&recording, &run)),
    }
    if let Some(path) = &args.plot {
        let title = format!("robrl run {}", args.file.display());
        robrl_runtime::record::plot::plot_run(&run, &title, path)?;
        say(&format!("plot: {}\n", path.display()));
    }
    Ok(())
}

/// `robrl replay`: `Ok(false)` when the replay diverged (named on stdout).
fn replay(args: &robrl_runtime::cli::ReplayArgs) -> anyhow::Result<bool> {
    let recording = robrl_runtime::record::Recording::open(&args.file)?;
    if let Some(damage) = &recording.damage {
        say(&format!("warning: {}: {damage}\n", args.file.display()));
    }
    let start = robrl_runtime::replay::ReplayStart {
        from_step: args.from_step,
        snapshot: args.snapshot.clone(),
    };
    let report = robrl_runtime::replay::replay_from(&recording, &start)?;
    if let Some((e, s)) = report.snapshot {
        say(&format!(
            "learner restored from the snapshot at episode {e} step {s}\n"
        ));
    }
    if report.rebuilt > 0 {
        say(&format!(
            "belief rebuilt from {} recorded step(s) (updates only, no search)\n",
            report.rebuilt
        ));
    }
    match &report.divergence {
        Some(d) => {
            let phase = if d.rebuilding {
                " while rebuilding the belief"
            } else {
                ""
            };
            say(&format!(
                "diverged{phase} at episode {} step {}: {} ({} step(s) equal before it)\n",
                d.at.0, d.at.1, d.what, report.steps
            ));
            Ok(false)
        }
        None => {
            say(&format!(
                "replayed {} step(s): every action equals the recording's; {} episode digest(s) equal{}\n",
                report.steps,
                report.episodes,
                report
                    .digest
                    .map_or(String::new(), |d| format!(", the last {d:016x}"))
            ));
            Ok(true)
        }
    }
}

fn up(args: &UpArgs) -> anyhow::Result<u8> {
    let config = args.config.load().map_err(config_error)?;
    let _process = tracing::info_span!(
        "process",
        actor = %"supervisor",
        pid = std::process::id(),
        run = %config.run.out.display()
    )
    .entered();
    let bars = UpBars(Bars::new(0, args.quiet));
    say(&format!(
        "robrl up: {} truth {:?}, {}, seed {}, actors {}\n",
        config.run.domain.name(),
        config.run.truth,
        match config.run.episodes {
            robrl_runtime::params::Episodes::Count(n) => format!("{n} episode(s)"),
            robrl_runtime::params::Episodes::Unbounded => "episodes until stopped".to_owned(),
        },
        config.run.seed,
        config
            .actors
            .start
            .iter()
            .map(|a| a.name())
            .collect::<Vec<_>>()
            .join(",")
    ));
    // The user's mistakes (the output directory, a cached prior that does not fit) keep their
    // own type, so `main` gives them the usage exit code.
    // The flags override the config's [record] keys.
    let extras = robrl_runtime::up::UpExtras {
        record: args.record.clone().or_else(|| config.record.file.clone()),
        live: args.live.or(config.record.live),
    };
    let report =
        robrl_runtime::up::up_with(&config, args.fresh, &bars, &extras).map_err(|e| match e {
            robrl_runtime::up::UpError::OutDir(usage) => anyhow::Error::from(usage),
            robrl_runtime::up::UpError::Prior(prior) => anyhow::Error::from(prior),
            other => anyhow::Error::from(other),
        })?;
    say(&journal_line(&report.journal));
    match report.outcome {
        robrl_runtime::supervisor::Outcome::Completed { .. } => {
            if let Some(timing) = &report.timing {
                say(&format!("timing: {timing}\n"));
            }
            say(&format!("results: {}\n", report.results.display()));
        }
        robrl_runtime::supervisor::Outcome::Stopped => {
            say(&format!("{}\n", report.stop_line()));
        }
        robrl_runtime::supervisor::Outcome::Failed(_) => {
            if let Some(line) = report.failure_line() {
                print_error_line(&line);
            }
        }
    }
    Ok(report.exit_code())
}

/// `robrl check`: the resolved config on stdout, or the first bad value.
fn check(args: &CheckArgs) -> anyhow::Result<()> {
    let config = args.config.load().map_err(config_error)?;
    say(&config.to_toml()?);
    Ok(())
}

/// A bad config: a value a flag gave is blamed on the flag (`--episodes`), one from the file
/// on its key in the file (`robrl.toml:12: run.episodes: ...`).
fn config_error(error: ConfigError) -> anyhow::Error {
    match (error.flag(), &error) {
        (Some(flag), ConfigError::Invalid { reason, .. }) => {
            UsageError::new(flag, reason.to_string()).into()
        }
        _ => error.into(),
    }
}

/// What `robrl up` did with the journal it found (empty for a new run).
fn journal_line(plan: &robrl_runtime::resume::JournalPlan) -> String {
    use robrl_runtime::resume::JournalPlan;
    match plan {
        JournalPlan::New => String::new(),
        JournalPlan::SetAside { to } => format!("earlier journal kept at {}\n", to.display()),
        JournalPlan::Resumed {
            episodes,
            steps,
            rewound,
        } => {
            let again = match rewound {
                Some(r) => format!(
                    "; the interrupted episode ran again ({} step(s), whole journal kept at {})",
                    r.dropped,
                    r.kept.display()
                ),
                None => String::new(),
            };
            format!("resumed from the journal: {episodes} episode(s), {steps} step(s){again}\n")
        }
    }
}

fn actor(args: &ActorArgs) -> anyhow::Result<robrl_runtime::actors::Ended> {
    // First of all: an actor of a supervisor dies with it (and ends now if it is gone already).
    robrl_runtime::actors::parent::die_with_supervisor()?;
    let actor = args.name;
    let config = Config::load(Some(&args.config), &Default::default())
        .map_err(|e| UsageError::new("config", e.to_string()))?;
    let prefix = robrl_runtime::wire::RunPrefix::new(&args.prefix)
        .map_err(|e| UsageError::new("prefix", e.to_string()))?;
    // Every line of the process names it (the supervisor interleaves its actors' lines).
    let _process = tracing::info_span!(
        "process",
        %actor,
        pid = std::process::id(),
        run = %config.run.out.display()
    )
    .entered();
    let setup = robrl_runtime::actors::RunSetup::new(config, prefix)?;
    Ok(robrl_runtime::actors::run_actor(actor, setup)?)
}

/// `robrl status` / `robrl stop`: their text printed; a bad argument or config keeps the usage
/// exit code, nothing listening is exit 1.
fn service_cli(
    done: Result<String, robrl_runtime::service_cli::ServiceCliError>,
) -> anyhow::Result<()> {
    use robrl_runtime::service_cli::ServiceCliError;
    match done {
        Ok(text) => {
            say(&text);
            Ok(())
        }
        Err(ServiceCliError::Usage(usage)) => Err(usage.into()),
        Err(other) => Err(other.into()),
    }
}

/// The exit status of an actor stopped by SIGTERM or SIGINT (128 + SIGTERM).
const STOPPED: u8 = 143;

/// A full disk or an unwritable store in `error`: its one line (the file, the cause, what to
/// do) printed, and exit status 74.
fn storage_exit(error: &anyhow::Error) -> Option<ExitCode> {
    use robrl_runtime::supervisor::storage::{STORAGE_EXIT, storage_failure};
    let failure = storage_failure(error.as_ref())?;
    print_error_line(&failure.to_string());
    Some(ExitCode::from(STORAGE_EXIT as u8))
}

/// Whether `error` is the user's: a bad argument, config or file given (exit code 2).
fn is_usage(error: &anyhow::Error) -> bool {
    use robrl_runtime::experiment::ExperimentError;
    use robrl_runtime::store::PriorStoreError;
    let invalid_prior = |e: &PriorStoreError| {
        matches!(
            e,
            PriorStoreError::Invalid { .. } | PriorStoreError::Mismatch { .. }
        )
    };
    error.downcast_ref::<UsageError>().is_some()
        || error.downcast_ref::<bench::UnknownSection>().is_some()
        || error.downcast_ref::<ConfigError>().is_some()
        || error
            .downcast_ref::<PriorStoreError>()
            .is_some_and(invalid_prior)
        || error
            .downcast_ref::<ExperimentError>()
            .is_some_and(|e| matches!(e, ExperimentError::Prior(p) if invalid_prior(p)))
}

/// Parses the command line; help and version go to stdout (exit 0), a bad argument gets
/// clap's whole message (the argument, a "did you mean", the usage) and exit code 2.
fn parse_cli() -> Result<Cli, ExitCode> {
    Cli::try_parse().map_err(|error| {
        let _ = error.print();
        if error.use_stderr() {
            ExitCode::from(USAGE)
        } else {
            ExitCode::SUCCESS
        }
    })
}

/// Prints `error` as one line, each cause once, in the log format.
fn print_error(error: &anyhow::Error) {
    print_error_line(&robrl_runtime::error_line::chain_line(error.as_ref()));
}

/// Prints the last line of a failing command, in the log format (`robrl: error: {error}` in
/// text).
fn print_error_line(error: &str) {
    let format = robrl_runtime::logging::installed()
        .map_or(robrl_runtime::logging::LogFormat::Text, |s| s.format);
    eprintln!("{}", robrl_runtime::logging::error_line(format, error));
}

fn main() -> ExitCode {
    let cli = match parse_cli() {
        Ok(cli) => cli,
        Err(code) => return code,
    };
    let logging = cli.log.settings(&robrl_runtime::logging::LogEnv::current());
    if let Err(error) = robrl_runtime::logging::init(&logging) {
        eprintln!("robrl: error: {error}");
        return ExitCode::from(USAGE);
    }
    // A bad ROBRL_KERNEL is a usage error here, before any network runs.
    if let Err(error) = robrl_actors::learner::mlp::Kernel::from_env() {
        print_error_line(&error.to_string());
        return ExitCode::from(USAGE);
    }
    let outcome = match &cli.command {
        Command::Experiment(args) => experiment(args),
        Command::Prior(args) => prior(args),
        Command::Bench(args) => bench_command(args),
        Command::Report(args) => report(args),
        Command::Optimum(args) => optimum(args),
        Command::Check(args) => check(args),
        Command::Up(args) => match up(args) {
            Ok(code) => return ExitCode::from(code),
            Err(error) => match storage_exit(&error) {
                Some(code) => return code,
                None => Err(error),
            },
        },
        Command::Actor(args) => match actor(args) {
            // Damaged stored data: a distinct status, so the supervisor does not retry.
            Err(error) if robrl_runtime::supervisor::permanent::is_permanent(error.as_ref()) => {
                print_error(&error);
                return ExitCode::from(robrl_runtime::supervisor::permanent::PERMANENT_EXIT as u8);
            }
            // A full or unwritable store: no restart mends it either.
            Err(error) => match storage_exit(&error) {
                Some(code) => return code,
                None => Err(error),
            },
            // Stopped by a signal: not a finished run (the supervisor restarts an actor an
            // outsider stopped, and takes it as stopped when it stops the run itself).
            Ok(robrl_runtime::actors::Ended::Stopped) => return ExitCode::from(STOPPED),
            Ok(_) => Ok(()),
        },
        Command::Chaos(args) => return robrl_runtime::chaos::command(args),
        Command::Status(args) => service_cli(robrl_runtime::service_cli::status(args)),
        Command::Stop(args) => service_cli(robrl_runtime::service_cli::stop(args)),
        Command::Inspect(args) => inspect(args),
        Command::Replay(args) => match replay(args) {
            Ok(true) => Ok(()),
            Ok(false) => return ExitCode::from(1),
            Err(e) => Err(e),
        },
        // A recorded step perceived otherwise than recorded: named on stdout, exit 1.
        Command::Perceive(args) => match robrl_runtime::cameras::command::perceive(args) {
            Ok(perceived) => {
                say(&perceived.text);
                if !perceived.agrees {
                    return ExitCode::from(1);
                }
                Ok(())
            }
            Err(e) => Err(e.into()),
        },
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            print_error(&error);
            let is_usage = is_usage(&error);
            if is_usage {
                ExitCode::from(USAGE)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}
