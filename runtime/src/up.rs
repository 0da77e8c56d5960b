//! `robrl up`: the whole runtime on one machine. Checks the machine, prepares the prior and the
//! output directory, then runs the supervisor over the actor processes and a monitor thread
//! that turns heartbeats and episode summaries into supervisor inputs.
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
//! - Before an actor is respawned, dead iceoryx2 nodes of its crashed predecessor are cleaned.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use robrl_actors::learner::Variant;
use robrl_domains::FactoredPomdp;
use tokio::sync::mpsc;

use crate::actors::belief_arena::max_arena_floats;
use crate::config::Config;
use crate::domain::World;
use crate::resume::JournalPlan;
use crate::store::prior::{Provenance, load_or_train};
use crate::supervisor::{
    ActorCommand, BeforeRespawn, EpisodeStatus, HookError, Input, Outcome, Supervisor, stop_signals,
};
use crate::transport::Transport;
use crate::transport::iceoryx2::Iceoryx2Transport;
use crate::wire::services::{qos, remove_run_files, remove_stale_runs};
use crate::wire::{Actor, EpisodeDone, Heartbeat, RunPrefix, Stream};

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
}

/// How a run of `robrl up` ended.
#[derive(Clone, Debug)]
pub struct UpReport {
    /// The supervisor's outcome.
    pub outcome: Outcome,
    /// Where the results are (when the run completed).
    pub results: PathBuf,
    /// Stale files of earlier runs removed at start.
    pub stale_removed: usize,
    /// The learner's timing summary (when the run completed).
    pub timing: Option<crate::actors::timing::TimingSummary>,
    /// What was done with the journal found in the output directory.
    pub journal: JournalPlan,
}

/// Runs `config` to its end (or a stop signal), taking up the journal of an earlier run of
/// the same config in its output directory; `fresh`: set that journal aside instead.
pub fn up(config: &Config, fresh: bool, progress: &dyn PriorProgress) -> Result<UpReport> {
    let out = config.run.out.clone();
    crate::experiment::output::prepare_out_dir(&out).map_err(anyhow::Error::from)?;
    let journal = prepare_journal(&out, config, fresh)?;
    let stale_removed = remove_stale_runs(RUN_TAG).context("removing stale shared memory")?;
    if stale_removed > 0 {
        tracing::info!(
            files = stale_removed,
            "removed shared memory of killed runs"
        );
    }
    let world = config.run.world();
    match world {
        World::Otd(d) => prepare_prior(config, world, d, progress)?,
        World::Std(d) => prepare_prior(config, world, d, progress)?,
    }
    let prefix = RunPrefix::unique(RUN_TAG)?;
    let resolved = out.join("config.toml");
    crate::store::write_atomic(&resolved, "toml", |tmp| {
        std::fs::write(tmp, config.to_toml().unwrap_or_default())
    })?;
    let commands = ActorCommand::current_exe(&resolved)
        .context("locating the robrl binary")?
        .with_prefix(prefix.as_str());
    let (inputs_tx, inputs_rx) = mpsc::unbounded_channel();
    let quit = Arc::new(AtomicBool::new(false));
    let monitor = spawn_monitor(
        prefix.clone(),
        config.supervisor.heartbeat_timeout,
        inputs_tx,
        Arc::clone(&quit),
    );
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the tokio runtime")?;
    let supervisor = Supervisor::from_config(config, commands).with_hook(DeadNodeCleanup {
        prefix: prefix.clone(),
    });
    let outcome = runtime.block_on(async {
        let stop = stop_signals().context("installing signal handlers")?;
        anyhow::Ok(supervisor.run(inputs_rx, stop).await)
    })?;
    quit.store(true, Ordering::Relaxed);
    if monitor.join().is_err() {
        tracing::warn!("the monitor thread panicked");
    }
    if let Err(e) = remove_run_files(&prefix) {
        tracing::warn!(error = %e, "could not remove this run's shared memory files");
    }
    let timing = std::fs::read(out.join("timings.json"))
        .ok()
        .and_then(|bytes| serde_json::from_slice::<serde_json::Value>(&bytes).ok())
        .and_then(|json| serde_json::from_value(json["summary"].clone()).ok());
    Ok(UpReport {
        outcome,
        results: out.join("results.json"),
        stale_removed,
        timing,
        journal,
    })
}

fn prepare_prior<D: FactoredPomdp + Sync>(
    config: &Config,
    world: &World,
    domain: &D,
    progress: &dyn PriorProgress,
) -> Result<()> {
    let members = domain.prior_hypotheses().len() as u64;
    progress.started(2 * members * config.learner.prior.epochs as u64);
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
fn check_shm(need: usize) -> Result<()> {
    let stat = nix::sys::statvfs::statvfs("/dev/shm").context("/dev/shm: cannot stat")?;
    let free = stat.blocks_available() as u128 * stat.fragment_size() as u128;
    if (need as u128) > free {
        anyhow::bail!(
            "/dev/shm: {} MiB free, the belief service needs {} MiB (fewer learner.particles, or a larger /dev/shm)",
            free >> 20,
            need >> 20
        );
    }
    Ok(())
}

/// Takes up, rewinds, sets aside or refuses the journal in `out` ([`crate::resume`]).
fn prepare_journal(out: &Path, config: &Config, fresh: bool) -> Result<JournalPlan> {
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

/// Cleans dead iceoryx2 nodes: creating a node of the run does it (the run's iceoryx2 config
/// cleans dead nodes on creation).
struct DeadNodeCleanup {
    prefix: RunPrefix,
}

impl BeforeRespawn for DeadNodeCleanup {
    fn before_respawn(&mut self, actor: Actor) -> Result<(), HookError> {
        Iceoryx2Transport::open(&self.prefix, "cleanup")
            .map(drop)
            .map_err(|e| -> HookError { format!("cleaning dead nodes before {actor}: {e}").into() })
    }
}

/// The supervisor's iceoryx2 thread: pre-creates the control services (and keeps them while
/// actors come and go), forwards episode summaries, and reports actors whose heartbeat went
/// silent for `timeout`.
fn spawn_monitor(
    prefix: RunPrefix,
    timeout: Duration,
    inputs: mpsc::UnboundedSender<Input>,
    quit: Arc<AtomicBool>,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        if let Err(e) = monitor(&prefix, timeout, &inputs, &quit) {
            tracing::error!(error = %e, "the supervisor's monitor stopped");
        }
    })
}

fn monitor(
    prefix: &RunPrefix,
    timeout: Duration,
    inputs: &mpsc::UnboundedSender<Input>,
    quit: &AtomicBool,
) -> Result<()> {
    let mut t = Iceoryx2Transport::open(prefix, "supervisor")?;
    let control: Vec<Stream> = Stream::ALL
        .into_iter()
        .filter(|s| s.payload() == crate::wire::PayloadKind::Bytes)
        .collect();
    for &stream in &control {
        t.subscribe(stream)?;
    }
    let mut last_beat: BTreeMap<Actor, Instant> = BTreeMap::new();
    while !quit.load(Ordering::Relaxed) {
        let wake = t.wait(Duration::from_millis(200))?;
        let mut beats = Vec::new();
        t.receive(|h: Heartbeat| beats.push(h))?;
        for beat in beats {
            last_beat.insert(beat.actor, Instant::now());
        }
        let mut done = Vec::new();
        t.receive(|e: EpisodeDone| done.push(e))?;
        for e in done {
            let _ = inputs.send(Input::EpisodeDone(EpisodeStatus {
                episode: u64::from(e.episode),
                steps: u64::from(e.steps),
                ret: e.ret,
                simulations: e.simulations,
                deadline_misses: e.deadline_misses,
            }));
        }
        for stream in wake.streams() {
            if !matches!(stream, Stream::Heartbeat | Stream::EpisodeDone) {
                t.receive_bytes(stream, |_| {})?;
            }
        }
        let now = Instant::now();
        last_beat.retain(|&actor, &mut at| {
            let silent = now.saturating_duration_since(at) > timeout;
            if silent {
                let _ = inputs.send(Input::HeartbeatMissed(actor));
            }
            !silent
        });
    }
    Ok(())
}
