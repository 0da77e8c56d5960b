//! `robrl up`: the whole runtime on one machine. Checks the machine, prepares the prior and the
//! output directory, then runs the supervisor over the actor processes, fed by its monitor
//! thread ([`crate::supervisor::monitor`]). This module is only the orchestration: the policy,
//! the process plumbing and the hang rule live in [`crate::supervisor`].
//!
//! Guarantees:
//! - Every run gets its own service namespace ([`RunPrefix::unique`]); files that killed runs
//!   left in `/dev/shm` are removed first ([`remove_stale_runs`]) and never block a new run;
//!   this run's files are removed when it ends.
//! - `/dev/shm` is checked to hold the belief service's preallocated samples before anything
//!   starts (iceoryx2 would otherwise die of SIGBUS mid-run).
//! - A journal left in the output directory by an earlier run of the same config is taken up
//!   (resumed, or continued for more episodes); one of another config is refused unless
//!   `--fresh` moves it aside ([`crate::resume`]). No journal is ever deleted.
//! - Temporaries of atomic writes that killed processes left in the output directory are
//!   removed at start ([`crate::store::remove_stale_temporaries`]).
//! - One run per output directory: its lock ([`RunLock`], `OUT/robrl.lock`) is held for the
//!   whole run, and a second `robrl up` on it is refused naming the holder's pid.
//! - Before an actor is respawned, dead iceoryx2 nodes of its crashed predecessor are cleaned.
//! - Every failure is an [`UpError`] naming what was being done, with its cause as the source;
//!   the config the actors read is the checked config written back, or an error (no fallback).
//! - **A stop signal is a clean stop** (SIGTERM or SIGINT; a second one is absorbed): the
//!   supervisor stops the actors in reverse start order (SIGTERM, SIGKILL after the grace
//!   period), no stored data is removed, this run's shared memory goes and the lock is
//!   released; [`UpReport::stop_line`] says where the run stopped and [`UpReport::exit_code`]
//!   is 128 + the signal's number (143, 130). The same command again resumes. A stop signal
//!   while the run prepares (the journal, the prior's training) ends it at once with the same
//!   status and one line; nothing stored is changed, no actor has started.
//! - **A full disk or an unwritable store** (before the actors start, or in an actor:
//!   [`crate::supervisor::storage`]) stops the run at once with one line naming the file and the
//!   cause and exit status 74, the stored data as it was; the same command again, once there is
//!   space, resumes.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use robrl_actors::learner::Variant;
use robrl_domains::FactoredPomdp;
use tokio::sync::mpsc;

use crate::actors::belief_arena::{BeliefArenaError, max_arena_floats};
use crate::config::{Config, ConfigError};
use crate::domain::World;
use crate::experiment::UsageError;
use crate::record::live::LiveServer;
use crate::record::spawn_recorder;
use crate::resume::{JournalPlan, ResumeError};
use crate::store::prior::{PriorStoreError, Provenance, load_or_train};
use crate::store::{LockError, RunLock, WriteError, write_atomic};
use crate::supervisor::service::Preparing;
use crate::supervisor::wiring::ServiceSetup;
use crate::supervisor::{
    ActorCommand, Outcome, Reason, StopSignal, Supervisor, spawn_monitor, stop_signal,
};
use crate::wire::services::{qos, remove_run_files, remove_stale_runs};
use crate::wire::{Actor, RunPrefix, ServiceError, Stream};

/// Why `robrl up` could not run; each names what it was doing, with the cause as its source.
#[derive(Debug, thiserror::Error)]
pub enum UpError {
    /// The output directory is not usable (the user's `run.out`).
    #[error(transparent)]
    OutDir(UsageError),
    /// The output directory cannot be written (a full disk, a read-only or unwritable store).
    #[error("{}: {source}", path.display())]
    Store {
        /// The file or directory.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// Another run holds the output directory.
    #[error(transparent)]
    Lock(#[from] LockError),
    /// The journal found in the output directory cannot be taken up.
    #[error(transparent)]
    Resume(#[from] ResumeError),
    /// Actors an earlier run on this output directory left behind could not be ended.
    #[error("ending orphaned actors of {}", out.display())]
    Orphans {
        /// The output directory.
        out: PathBuf,
        /// The cause.
        #[source]
        source: crate::supervisor::orphans::OrphanError,
    },
    /// Shared memory of killed runs could not be removed.
    #[error("removing stale shared memory")]
    StaleRuns(#[source] crate::wire::services::RunFilesError),
    /// The prior could not be loaded or trained.
    #[error(transparent)]
    Prior(#[from] PriorStoreError),
    /// The run's largest belief arena cannot be laid out.
    #[error(transparent)]
    Arena(#[from] BeliefArenaError),
    /// `/dev/shm` could not be inspected.
    #[error("/dev/shm: cannot stat")]
    ShmStat(#[source] nix::Error),
    /// `/dev/shm` is too small for the belief service.
    #[error(
        "/dev/shm: {free_mib} MiB free, the belief service needs {need_mib} MiB (fewer learner.particles, or a larger /dev/shm)"
    )]
    ShmFull {
        /// Free space, MiB.
        free_mib: u128,
        /// Needed, MiB.
        need_mib: u128,
    },
    /// No run prefix could be made.
    #[error(transparent)]
    Prefix(#[from] ServiceError),
    /// The checked config could not be written back as TOML.
    #[error("writing the run's config")]
    Resolve(#[source] ConfigError),
    /// The run's config file could not be written.
    #[error(transparent)]
    WriteConfig(#[from] WriteError),
    /// The robrl binary (which runs the actors) could not be found.
    #[error("locating the robrl binary")]
    Exe(#[source] std::io::Error),
    /// The supervisor's async runtime could not start.
    #[error("starting the tokio runtime")]
    Runtime(#[source] std::io::Error),
    /// SIGTERM/SIGINT handlers could not be installed.
    #[error("installing signal handlers")]
    Signals(#[source] std::io::Error),
    /// The output directory or the iceoryx2 root cannot be private to this user.
    #[error(transparent)]
    Private(#[from] crate::store::private::PrivateError),
    /// The control endpoint cannot listen (its directory, or another supervisor on it).
    #[error(transparent)]
    Control(#[from] crate::supervisor::control::ControlError),
    /// The recording (`--record`) cannot be started.
    #[error(transparent)]
    Record(#[from] crate::record::RecordError),
    /// The live view (`--live`) cannot listen.
    #[error(transparent)]
    Live(#[from] crate::record::live::LiveError),
}

/// The tag of `robrl up` run prefixes.
pub const RUN_TAG: &str = "up";

/// Called while the prior trains.
pub trait PriorProgress: Sync {
    /// Training of `epochs` epochs in all begins.
    fn started(&self, epochs: u64);
    /// One more epoch.
    fn epoch(&self);
    /// The prior is ready at `path`.
    fn ready(&self, path: &Path, provenance: Provenance);
    /// Training is of `members` members, `epochs` epochs per network (two networks each).
    fn members(&self, members: u64, epochs: u64) {
        let _ = (members, epochs);
    }
}

/// The caller's prior progress, also reported to the service ([`Preparing`]).
struct Reporting<'a> {
    progress: &'a dyn PriorProgress,
    service: Preparing,
}

impl PriorProgress for Reporting<'_> {
    fn started(&self, epochs: u64) {
        self.progress.started(epochs);
    }
    fn epoch(&self) {
        self.progress.epoch();
        self.service.epoch();
    }
    fn members(&self, members: u64, epochs: u64) {
        self.progress.members(members, epochs);
        self.service.started(members, epochs);
    }
    fn ready(&self, path: &Path, provenance: Provenance) {
        self.progress.ready(path, provenance);
        let how = match provenance {
            Provenance::Cached => "cached",
            Provenance::Trained => "trained",
        };
        self.service.ready(how);
    }
}

/// How a run of `robrl up` ended.
#[derive(Clone, Debug)]
pub struct UpReport {
    /// The supervisor's outcome.
    pub outcome: Outcome,
    /// The signal that stopped the run ([`Outcome::Stopped`]).
    pub stopped_by: Option<StopSignal>,
    /// The run's episodes.
    pub episodes: crate::params::Episodes,
    /// Episodes finished when the run ended: the most of the learner's reports, the journal
    /// taken up at start and the results it wrote during this run.
    pub episodes_done: u64,
    /// The learner wrote `results` during this run (the results of the finished episodes).
    pub results_written: bool,
    /// The journal (kept, whatever happened).
    pub journal_path: PathBuf,
    /// Per actor, the last error line it wrote (see [`crate::supervisor::Ending`]).
    pub error_lines: std::collections::BTreeMap<Actor, String>,
    /// Where the results are (when the run completed).
    pub results: PathBuf,
    /// Stale files of earlier runs removed at start.
    pub stale_removed: usize,
    /// The learner's timing summary (when the run completed).
    pub timing: Option<crate::actors::timing::TimingSummary>,
    /// What was done with the journal found in the output directory.
    pub journal: JournalPlan,
}

impl UpReport {
    /// The exit status of `robrl up`: 0 for a completed run, 128 + the signal's number when a
    /// signal stopped it (143 SIGTERM, 130 SIGINT), else the outcome's (1, 65, 74).
    pub fn exit_code(&self) -> u8 {
        match (self.outcome, self.stopped_by) {
            (Outcome::Stopped, Some(signal)) => (128 + signal.number()) as u8,
            (outcome, _) => outcome.exit_code(),
        }
    }

    /// Where a stopped run stopped and how to go on (one line).
    pub fn stop_line(&self) -> String {
        let by = match self.stopped_by {
            Some(StopSignal::Term) => "SIGTERM",
            Some(StopSignal::Int) => "SIGINT",
            None => "request",
        };
        let results = if self.results_written {
            format!(
                ", results of the finished episodes in {}",
                self.results.display()
            )
        } else {
            String::new()
        };
        let of = match self.episodes {
            crate::params::Episodes::Count(n) => format!(" of {n}"),
            crate::params::Episodes::Unbounded => String::new(),
        };
        format!(
            "stopped by {by} after {}{of} episode(s){results}; the journal {} is kept: run the same command again to resume",
            self.episodes_done,
            self.journal_path.display()
        )
    }

    /// Why a failed run failed (one line): a storage failure names the file from the failing
    /// actor's own error line.
    pub fn failure_line(&self) -> Option<String> {
        let Outcome::Failed(reason) = self.outcome else {
            return None;
        };
        let actor_line = match reason {
            Reason::Storage { actor } | Reason::Permanent { actor } => {
                self.error_lines.get(&actor).map(|line| (actor, line))
            }
            Reason::RestartIntensity { .. } => None,
        };
        Some(match actor_line {
            Some((actor, line)) => format!("the run stopped: {actor}: {line}"),
            None => format!("the run failed: {reason}"),
        })
    }
}

/// Fails with [`UpError::Store`] unless `out` can be made and a file written in it (a full
/// disk, a read-only or unwritable store); a path that is not a directory is left to
/// [`crate::experiment::output::prepare_out_dir`], which names it.
fn probe_store(out: &Path) -> Result<(), UpError> {
    if out.exists() && !out.is_dir() {
        return Ok(());
    }
    let failed = |source| UpError::Store {
        path: out.to_path_buf(),
        source,
    };
    std::fs::create_dir_all(out).map_err(failed)?;
    let probe = out.join(format!(".robrl-store-probe-{}", std::process::id()));
    std::fs::write(&probe, b"probe").map_err(|e| {
        let _ = std::fs::remove_file(&probe);
        failed(e)
    })?;
    std::fs::remove_file(&probe).map_err(failed)
}

/// Ends the actors an earlier supervisor of `out` left running, before anything of the run's
/// files is touched ([`crate::supervisor::orphans`]).
fn end_orphans_of(out: &Path) -> Result<(), UpError> {
    let config = out.join("config.toml");
    let ended =
        crate::supervisor::orphans::end_orphans(&config).map_err(|source| UpError::Orphans {
            out: out.to_path_buf(),
            source,
        })?;
    if !ended.is_empty() {
        tracing::warn!(
            pids = ?ended,
            config = %config.display(),
            "killed orphaned actors of an earlier run on this output directory"
        );
    }
    Ok(())
}

/// Runs `config` to its end (or a stop signal), taking up the journal of an earlier run of
/// the same config in its output directory; `fresh`: set that journal aside instead. The
/// output directory's lock ([`RunLock`]) is held for the whole run: a second `robrl up` on it
/// is refused.
pub fn up(config: &Config, fresh: bool, progress: &dyn PriorProgress) -> Result<UpReport, UpError> {
    up_with(config, fresh, progress, &UpExtras::default())
}

/// What `robrl up` does beside the run itself (off by default).
#[derive(Clone, Debug, Default)]
pub struct UpExtras {
    /// Record every wire stream into this MCAP file (`--record`, [`crate::record`]).
    pub record: Option<PathBuf>,
    /// Serve the recording's channels live over the Foxglove WebSocket protocol on this address
    /// (`--live`, [`crate::record::live`]).
    pub live: Option<std::net::SocketAddr>,
}

/// [`up`] with `extras`.
pub fn up_with(
    config: &Config,
    fresh: bool,
    progress: &dyn PriorProgress,
    extras: &UpExtras,
) -> Result<UpReport, UpError> {
    let out = config.run.out.clone();
    crate::store::private::restrict_umask();
    let preparing = PreparingStop::install().map_err(UpError::Signals)?;
    let started = std::time::SystemTime::now();
    probe_store(&out)?;
    crate::store::private::prepare_run(&out)?;
    crate::experiment::output::prepare_out_dir(&out).map_err(UpError::OutDir)?;
    let lock = RunLock::acquire(&out)?;
    if let Some(pid) = lock.took_over() {
        // Every start after an earlier run finds its lock file: routine, so debug.
        tracing::debug!(
            pid,
            "took the output directory's lock (its last holder has ended)"
        );
    }
    end_orphans_of(&out)?;
    // Listening before the prior is prepared: an address in use fails the run at once.
    let live = extras.live.map(LiveServer::bind).transpose()?;
    remove_stale_temporaries_of(&out);
    let journal = prepare_journal(&out, config, fresh)?;
    let (resumed, replay) = match &journal {
        JournalPlan::Resumed {
            episodes, steps, ..
        } => (*episodes, Some(*steps as u64)),
        JournalPlan::New | JournalPlan::SetAside { .. } => (0, None),
    };
    let service = ServiceSetup::start(config, resumed, std::time::Instant::now())?;
    let stale_removed = remove_stale_runs(RUN_TAG).map_err(UpError::StaleRuns)?;
    if stale_removed > 0 {
        tracing::info!(
            files = stale_removed,
            "removed shared memory of killed runs"
        );
    }
    let world = config.run.world();
    let progress = Reporting {
        progress,
        service: service.preparing(),
    };
    match world {
        World::Otd(d) => prepare_prior(config, world, d, &progress)?,
        World::Std(d) => prepare_prior(config, world, d, &progress)?,
    }
    let prefix = RunPrefix::unique(RUN_TAG)?;
    crate::wire::services::announce_ipc_root(&prefix)?;
    let resolved = out.join("config.toml");
    let toml = config.to_toml().map_err(UpError::Resolve)?;
    write_atomic(&resolved, "toml", |tmp| std::fs::write(tmp, &toml))?;
    let commands = ActorCommand::current_exe(&resolved)
        .map_err(UpError::Exe)?
        .with_prefix(prefix.as_str());
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(UpError::Runtime)?;
    // No respawn hook: a respawned actor's own node creation cleans the dead nodes of the
    // run (`cleanup_dead_nodes_on_creation` in its iceoryx2 config), so the supervisor does
    // not open a node of its own in the way of every restart (it cost 100-600 ms each).
    let recorder = if extras.record.is_some() || live.is_some() {
        let file = extras
            .record
            .as_deref()
            .map(|path| (path, run_metadata(config, &toml)));
        Some(spawn_recorder(
            prefix.clone(),
            file,
            live.as_ref().map(LiveServer::feed),
        )?)
    } else {
        None
    };
    let supervisor = Supervisor::new(&config.supervisor, &config.actors.start, commands);
    let observer = service.observer(config, replay);
    let supervisor = match &recorder {
        Some(recorder) => supervisor.with_observer(recorder.observer(observer)),
        None => supervisor.with_observer(observer),
    };
    let (inputs_tx, inputs_rx) = mpsc::unbounded_channel();
    let quit = Arc::new(AtomicBool::new(false));
    let monitor = spawn_monitor(prefix.clone(), inputs_tx, Arc::clone(&quit));
    let stopped_by = Arc::new(std::sync::Mutex::new(None));
    let requested = service.stop_requested();
    let ending = runtime.block_on(async {
        let stop = stop_signal().map_err(UpError::Signals)?;
        // From here the supervisor's own handler takes a stop signal.
        preparing.done();
        let received = Arc::clone(&stopped_by);
        let stop = async move {
            // `robrl stop` takes the signal's path; only the stop line and exit status differ.
            let signal = tokio::select! {
                signal = stop => Some(signal),
                () = requested => None,
            };
            tracing::info!(
                ?signal,
                "stopping on request: the actors stop in reverse order"
            );
            if let (Ok(mut slot), Some(signal)) = (received.lock(), signal) {
                *slot = Some(signal);
            }
        };
        Ok::<_, UpError>(supervisor.run_to_end(inputs_rx, stop).await)
    });
    // The monitor goes and the run's files are removed however the supervisor ended.
    quit.store(true, Ordering::Relaxed);
    if monitor.join().is_err() {
        tracing::warn!("the monitor thread panicked");
    }
    if let Some(recorder) = recorder {
        let path = extras.record.as_deref().unwrap_or(Path::new("(none)"));
        match recorder.stop() {
            Ok(recorded) if extras.record.is_some() => tracing::info!(
                path = %path.display(),
                messages = recorded.messages.values().sum::<u64>(),
                "recorded the run"
            ),
            Ok(_) => {}
            // The recorder logged its error where it happened; said once.
            Err(_) => tracing::warn!(
                path = %path.display(),
                "the recording is incomplete (the recorder's error is logged above)"
            ),
        }
    }
    if let Some(live) = live {
        let stats = live.stop();
        tracing::info!(
            clients = stats.clients,
            sent = stats.sent,
            dropped = stats.dropped,
            unsent = stats.queued,
            "live view closed"
        );
    }
    if let Err(e) = remove_run_files(&prefix) {
        tracing::warn!(error = %e, "could not remove this run's shared memory files");
    }
    // The socket goes before the lock: a client that saw it go may start the run again.
    drop(service);
    drop(lock);
    let ending = ending?;
    let stopped_by = *stopped_by.lock().unwrap_or_else(|e| e.into_inner());
    let written = episodes_written(&out.join("results.json"), started);
    Ok(UpReport {
        outcome: ending.outcome,
        stopped_by,
        episodes: config.run.episodes,
        episodes_done: ending
            .episodes_done
            .unwrap_or(0)
            .max(resumed)
            .max(written.unwrap_or(0)),
        results_written: written.is_some(),
        journal_path: out.join(crate::resume::JOURNAL),
        error_lines: ending.error_lines,
        results: out.join("results.json"),
        stale_removed,
        timing: read_timing(&out.join("timings.json")),
        journal,
    })
}

/// What a recording says of its run (the metadata record `robrl.run`): the checked config as
/// TOML (what `robrl replay` rebuilds the learner and the planner from) and the wire version.
fn run_metadata(config: &Config, toml: &str) -> std::collections::BTreeMap<String, String> {
    [
        ("config", toml.to_owned()),
        ("wire_version", crate::wire::WIRE_VERSION.to_string()),
        ("domain", config.run.domain.name().to_owned()),
        ("seed", config.run.seed.to_string()),
        ("robrl", env!("CARGO_PKG_VERSION").to_owned()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_owned(), v))
    .collect()
}

/// A stop signal (SIGTERM, SIGINT) that comes while `robrl up` prepares (the journal checks, the
/// prior's training, the actors' config: minutes on a first start) ends it at once with exit
/// status 128 + the signal's number and one line on stdout, as a stop of the running supervisor
/// does; nothing stored is changed by it (every write of the preparation is atomic, and no actor
/// has started). Once [`PreparingStop::done`] is called (the supervisor's handler is in place)
/// it takes no signal.
struct PreparingStop {
    preparing: Arc<AtomicBool>,
    handle: signal_hook::iterator::Handle,
}

impl PreparingStop {
    fn install() -> std::io::Result<Self> {
        use signal_hook::consts::{SIGINT, SIGTERM};
        let mut signals = signal_hook::iterator::Signals::new([SIGTERM, SIGINT])?;
        let handle = signals.handle();
        let preparing = Arc::new(AtomicBool::new(true));
        let flag = Arc::clone(&preparing);
        std::thread::Builder::new()
            .name("preparing-stop".into())
            .spawn(move || {
                for signal in signals.forever() {
                    if flag.load(Ordering::SeqCst) {
                        let name = crate::supervisor::observe::signal_name(signal).unwrap_or("a signal");
                        use std::io::Write;
                        let mut stdout = std::io::stdout().lock();
                        let _ = writeln!(
                            stdout,
                            "stopped by {name} while preparing the run (before any actor started): nothing stored was changed; run the same command again to start"
                        );
                        let _ = stdout.flush();
                        std::process::exit(128 + signal);
                    }
                }
            })?;
        Ok(Self { preparing, handle })
    }

    /// The supervisor's own handler is in place: signals are its from now on.
    fn done(&self) {
        self.preparing.store(false, Ordering::SeqCst);
    }
}

impl Drop for PreparingStop {
    fn drop(&mut self) {
        self.done();
        self.handle.close();
    }
}

/// The episodes in the results at `path` if they were written at or after `since` (by this
/// run's learner; a file of an earlier run is not this run's word).
fn episodes_written(path: &Path, since: std::time::SystemTime) -> Option<u64> {
    let modified = std::fs::metadata(path).and_then(|m| m.modified()).ok()?;
    if modified < since {
        return None;
    }
    let results = crate::results::ExperimentResults::read_json(path).ok()?;
    results.runs.first().map(|run| run.returns.len() as u64)
}

/// The learner's timing summary in `path`: `None` when the run wrote none (it did not
/// complete); a file that is there but does not read is logged and also `None` (the run's
/// results do not depend on it).
fn read_timing(path: &Path) -> Option<crate::actors::timing::TimingSummary> {
    let bytes = match std::fs::read(path) {
        Ok(bytes) => bytes,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return None,
        Err(e) => {
            tracing::warn!(path = %path.display(), error = %e, "could not read the timings");
            return None;
        }
    };
    let summary = serde_json::from_slice::<serde_json::Value>(&bytes)
        .and_then(|json| serde_json::from_value(json["summary"].clone()));
    match summary {
        Ok(summary) => Some(summary),
        Err(e) => {
            tracing::warn!(path = %path.display(), error = %e, "the timings do not decode");
            None
        }
    }
}

fn prepare_prior<D: FactoredPomdp + Sync>(
    config: &Config,
    world: &World,
    domain: &D,
    progress: &dyn PriorProgress,
) -> Result<(), UpError> {
    let members = domain.prior_hypotheses().len() as u64;
    progress.started(2 * members * config.learner.prior.epochs as u64);
    progress.members(members, config.learner.prior.epochs as u64);
    let jobs = std::thread::available_parallelism().map_or(1, |n| n.get());
    let (prior, path, provenance) = load_or_train(
        domain,
        Variant::Factored,
        &config.learner.prior,
        world.prior_params(),
        &config.learner.prior_cache,
        jobs,
        &|| progress.epoch(),
    )?;
    progress.ready(&path, provenance);
    let floats = max_arena_floats(
        &prior,
        config.learner.particles,
        domain.state_schema().len(),
    )?;
    check_shm(floats * 4 * qos(Stream::Belief).preallocated_samples())
}

/// Fails unless `/dev/shm` has `need` bytes free.
fn check_shm(need: usize) -> Result<(), UpError> {
    let stat = nix::sys::statvfs::statvfs("/dev/shm").map_err(UpError::ShmStat)?;
    let free = stat.blocks_available() as u128 * stat.fragment_size() as u128;
    if (need as u128) > free {
        return Err(UpError::ShmFull {
            free_mib: free >> 20,
            need_mib: need as u128 >> 20,
        });
    }
    Ok(())
}

/// Removes the temporaries of atomic writes that killed processes left in `out` (once no
/// earlier actor of `out` is alive: after [`end_orphans_of`]); a failure is only logged.
fn remove_stale_temporaries_of(out: &Path) {
    match crate::store::remove_stale_temporaries(out) {
        Ok(removed) if !removed.is_empty() => {
            tracing::info!(files = ?removed, "removed temporaries of killed writers");
        }
        Ok(_) => {}
        Err(e) => tracing::warn!(error = %e, "could not remove stale temporaries"),
    }
}

/// Takes up, rewinds, sets aside or refuses the journal in `out` ([`crate::resume`]).
fn prepare_journal(out: &Path, config: &Config, fresh: bool) -> Result<JournalPlan, UpError> {
    let horizon = match config.run.world() {
        World::Otd(d) => robrl_domains::Pomdp::horizon(d),
        World::Std(d) => robrl_domains::Pomdp::horizon(d),
    };
    let plan = crate::resume::prepare_journal(out, config, horizon, fresh)?;
    match &plan {
        JournalPlan::New => {}
        JournalPlan::SetAside { to } => {
            tracing::info!(to = %to.display(), "--fresh: kept the earlier journal aside");
        }
        JournalPlan::Resumed {
            episodes,
            steps,
            rewound,
        } => {
            if let Some(rewound) = rewound {
                tracing::info!(
                    dropped = rewound.dropped,
                    kept = %rewound.kept.display(),
                    "the interrupted episode runs again from its start"
                );
            }
            tracing::info!(episodes, steps, "resuming the run from its journal");
        }
    }
    Ok(plan)
}
