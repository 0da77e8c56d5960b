//! `robrl chaos`: a seeded fault-injection campaign against the real `robrl up` processes, run
//! from outside the runtime the way a tester would.
//!
//! A campaign runs the same `robrl up` command twice, with a simulation budget so that both runs
//! are deterministic: first undisturbed into `<out>/reference`, then into `<out>/chaos` while it
//! SIGKILLs actors (with `--pairs` also two a few ms apart) and SIGSTOPs some (`--hangs`, for
//! `--hang-secs`, then SIGCONT if the supervisor has not replaced them). It then compares the
//! returns (`runs[0].returns` of results.json) and, where both runs wrote one, the final belief
//! digest, prints a table and writes `<out>/chaos.json` with the same figures.
//!
//! Guarantees:
//! - The plan (which actors, at which step of the run, at which moment of the step) is a pure
//!   function of `--seed`, the fault counts, the run's actors and the reference's step count
//!   ([`plan::Plan::draw`]); moments are positions in the run's progress (the number of records
//!   in the disturbed run's own `journal.bin`, plus a fraction of the reference's median step
//!   interval), so some faults strike right after a step is journaled and some mid step.
//! - Only actors of the disturbed run are hit: processes are matched in `/proc` on the exact
//!   actor command the supervisor spawns with this run's resolved config path ([`procs`]);
//!   parallel runs on other output directories are never touched.
//! - Recovery is measured per fault from its first signal to the first new journal record
//!   seen after a new process of every victim's role is up in `/proc` ("data flowing again";
//!   records of steps already in flight when the fault struck do not count); the time until
//!   the new processes appear is reported beside it ("respawn"). The journal is polled every
//!   millisecond and `/proc` every 3 ms, so both are exact to a few ms. Both are in the table
//!   and in chaos.json.
//! - A disturbed run that goes `--frozen-after` seconds (default 120) without a new journal
//!   record is reported frozen and stopped (SIGTERM to `robrl up`, then SIGKILL of its process
//!   group and of the run's actors); the campaign never hangs on a frozen run.
//! - Every process the campaign started is stopped when it ends, on an error, and on its own
//!   SIGINT/SIGTERM ([`child::UpChild`]); actors that outlive a finished `robrl up` are killed
//!   and reported as orphans.
//! - Exit code: 0 only if the disturbed run completed, never froze, left no orphan, and its
//!   returns and final belief digest equal the reference's (a missing digest fails); 3 when
//!   it froze; 1 for any other failure or mismatch; 2 for a bad argument or config (one line
//!   naming it); 130 when interrupted.

pub mod args;
pub mod campaign;
pub mod child;
pub mod plan;
pub mod procs;
pub mod progress;
pub mod summary;

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

pub use args::{ArgError, CampaignSpec, ChaosArgs};
pub use summary::CampaignReport;

/// Why a campaign could not run to its comparison.
#[derive(Debug, thiserror::Error)]
pub enum ChaosError {
    /// A bad argument.
    #[error(transparent)]
    Arg(#[from] ArgError),
    /// A file or process could not be used.
    #[error("{path}: {source}")]
    Io {
        /// The file or program.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The config is not TOML.
    #[error("invalid value for --config: {path}: {source}")]
    ConfigParse {
        /// The config.
        path: PathBuf,
        /// The cause.
        #[source]
        source: toml::de::Error,
    },
    /// The config's `supervisor` is not a table.
    #[error("invalid value for --config: {path}: `supervisor` is not a table")]
    ConfigShape {
        /// The config.
        path: PathBuf,
    },
    /// The campaign's config could not be written as TOML.
    #[error("writing campaign.toml: {source}")]
    ConfigWrite {
        /// The cause.
        #[source]
        source: toml::ser::Error,
    },
    /// `robrl up` refused the run's arguments or config (its exit code 2).
    #[error("robrl up refused the run: {line}")]
    Refused {
        /// Its error line.
        line: String,
    },
    /// The undisturbed run failed.
    #[error("the reference run failed ({status}); the end of {log}:\n{tail}", log = log.display())]
    Reference {
        /// Its exit status.
        status: String,
        /// Its log.
        log: PathBuf,
        /// The log's last lines.
        tail: String,
    },
    /// The undisturbed run stopped making progress.
    #[error("the reference run made no progress for {secs} s (see {log})", log = log.display())]
    ReferenceFrozen {
        /// The bound.
        secs: u64,
        /// Its log.
        log: PathBuf,
    },
    /// The undisturbed run journaled nothing.
    #[error("the reference run journaled no step (see {log})", log = log.display())]
    NoSteps {
        /// Its log.
        log: PathBuf,
    },
    /// The undisturbed run's results are missing.
    #[error("the reference run wrote no readable returns in {path}", path = path.display())]
    NoResults {
        /// The results file.
        path: PathBuf,
    },
    /// chaos.json could not be rendered.
    #[error("rendering chaos.json: {source}")]
    Json {
        /// The cause.
        #[source]
        source: serde_json::Error,
    },
    /// SIGINT or SIGTERM.
    #[error("interrupted: every process the campaign started was stopped")]
    Interrupted,
}

impl ChaosError {
    /// The exit code of this error.
    pub fn exit_code(&self) -> u8 {
        match self {
            ChaosError::Arg(_)
            | ChaosError::ConfigParse { .. }
            | ChaosError::ConfigShape { .. }
            | ChaosError::Refused { .. } => 2,
            ChaosError::Interrupted => 130,
            _ => 1,
        }
    }
}

/// Exit code of a frozen disturbed run.
pub const FROZEN: u8 = 3;

/// `robrl chaos`: runs the campaign, prints its table, writes chaos.json; the exit code.
pub fn command(args: &ChaosArgs) -> ExitCode {
    match campaign(args) {
        Ok(report) => {
            let code = if report.passed() {
                0
            } else if report.frozen.is_some() {
                FROZEN
            } else {
                1
            };
            ExitCode::from(code)
        }
        Err(error) => {
            eprintln!("robrl: error: {error}");
            ExitCode::from(error.exit_code())
        }
    }
}

fn campaign(args: &ChaosArgs) -> Result<CampaignReport, ChaosError> {
    let spec = args.validate()?;
    let interrupt = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&interrupt)).map_err(|source| {
            ChaosError::Io {
                path: PathBuf::from("signal handler"),
                source,
            }
        })?;
    }
    let exe = std::env::current_exe().map_err(|source| ChaosError::Io {
        path: PathBuf::from("the robrl binary"),
        source,
    })?;
    let report = campaign::run(&spec, &exe, &interrupt)?;
    let json_path = spec.out.join("chaos.json");
    let text = report
        .to_json()
        .and_then(|json| serde_json::to_string_pretty(&json))
        .map_err(|source| ChaosError::Json { source })?;
    std::fs::write(&json_path, text + "\n").map_err(|source| ChaosError::Io {
        path: json_path.clone(),
        source,
    })?;
    use std::io::Write;
    let mut stdout = std::io::stdout().lock();
    let _ = write!(stdout, "{}", report.table());
    let _ = writeln!(
        stdout,
        "wrote {} (logs: {}, {})",
        json_path.display(),
        child::log_path(&spec.out, "reference").display(),
        child::log_path(&spec.out, "chaos").display()
    );
    Ok(report)
}
