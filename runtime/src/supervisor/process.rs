//! The thin tokio plumbing around [`Policy`]: spawn actor processes, reap them, handle the
//! supervisor's own SIGTERM/SIGINT, run backoff and grace timers, feed events to the policy and
//! carry out its decisions. It decides nothing itself.
//!
//! Guarantees:
//! - every child is spawned with `kill_on_drop` (a dropped supervisor SIGKILLs what is left), stdin
//!   closed, and its own process group, so a terminal's Ctrl-C reaches only the supervisor, which
//!   then stops the actors in reverse order;
//! - a child's process is owned by one task that also signals it, and it signals only while the
//!   child is unreaped, so a signal never reaches a recycled pid;
//! - the [`BeforeRespawn`] hook runs before every restart (not before the first start), so dead
//!   iceoryx2 nodes of the crashed process are cleaned before its successor opens its ports;
//! - [`Supervisor::run`] returns only once every child it spawned has been reaped;
//! - a child's stderr is passed through to the supervisor's ([`super::stderr`]) and its last
//!   error line is kept ([`Ending::error_lines`]), so the supervisor's own last line can say why
//!   an actor stopped the run (the file a full disk failed on);
//! - the hang and no-progress rules ([`HeartbeatWatch`], [`ProgressWatch`]) are fed here, where
//!   spawns are known: a child's heartbeat watch starts at its spawn with its pid, and ends at
//!   its exit; the learner's progress bound starts at its spawn. A hung child is killed
//!   ([`Event::HeartbeatMissed`]), a stalled learner too ([`Event::NoProgress`]), and both are
//!   then restarted as crashed.
//!
//! SIGTERM is sent with the system's `kill` command: the workspace denies `unsafe` and has no
//! signal crate (`rustix` with `process` would replace it). Should `kill` fail, the grace timer's
//! SIGKILL still stops the child.

use std::collections::BTreeMap;
use std::future::Future;
use std::io;
use std::os::unix::process::ExitStatusExt;
use std::path::PathBuf;
use std::process::{ExitStatus, Stdio};
use std::time::Duration;

use tokio::process::{Child, Command};
use tokio::sync::mpsc;
use tokio::time::{Instant, sleep_until};

use super::events::EventLog;
pub use super::input::Input;
use super::monitor::{Beat, HeartbeatWatch, ProgressWatch};
use super::observe::{Console, Observer, Record};
use super::policy::{Decision, Event, Exit, Outcome, Policy};
use super::stderr::{LastError, pass_through};
use crate::actors::parent::SUPERVISOR_PID_ENV;
use crate::config::{Config, SupervisorSettings};
use crate::wire::Actor;

/// Makes the command that runs an actor.
pub trait CommandBuilder: Send {
    /// The command for `actor` (the supervisor adds stdin, process group and kill-on-drop).
    fn command(&self, actor: Actor) -> Command;
}

impl<F: Fn(Actor) -> Command + Send> CommandBuilder for F {
    fn command(&self, actor: Actor) -> Command {
        self(actor)
    }
}

/// `<exe> actor <name> --config <config> [--prefix <prefix>]`: the production command, with the
/// supervisor's pid in [`SUPERVISOR_PID_ENV`] (the actor dies with the supervisor:
/// [`crate::actors::parent`]) and, once logging is set up, the supervisor's log format and
/// level ([`crate::logging::LogSettings::child_args`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ActorCommand {
    exe: PathBuf,
    config: PathBuf,
    prefix: Option<String>,
}

impl ActorCommand {
    /// Actors run as `exe`, reading `config`.
    pub fn new(exe: impl Into<PathBuf>, config: impl Into<PathBuf>) -> Self {
        Self {
            exe: exe.into(),
            config: config.into(),
            prefix: None,
        }
    }

    /// Actors also get `--prefix prefix` (the run's service namespace).
    pub fn with_prefix(mut self, prefix: &str) -> Self {
        self.prefix = Some(prefix.to_owned());
        self
    }

    /// Actors run as this very binary, reading `config`.
    pub fn current_exe(config: impl Into<PathBuf>) -> io::Result<Self> {
        Ok(Self::new(std::env::current_exe()?, config))
    }
}

impl CommandBuilder for ActorCommand {
    fn command(&self, actor: Actor) -> Command {
        let mut command = Command::new(&self.exe);
        command
            .arg("actor")
            .arg(actor.name())
            .arg("--config")
            .arg(&self.config)
            .env(SUPERVISOR_PID_ENV, std::process::id().to_string());
        if let Some(prefix) = &self.prefix {
            command.arg("--prefix").arg(prefix);
        }
        if let Some(logging) = crate::logging::installed() {
            command.args(logging.child_args());
        }
        command
    }
}

/// An error of the before-respawn hook.
pub type HookError = Box<dyn std::error::Error + Send + Sync>;

/// Runs before an actor is respawned (the lead's iceoryx2 dead-node cleanup goes here).
pub trait BeforeRespawn: Send {
    /// Called after `actor`'s last process was reaped and before its next one is spawned. A
    /// failure is recorded and the actor is respawned anyway.
    fn before_respawn(&mut self, actor: Actor) -> Result<(), HookError>;
}

impl<F: FnMut(Actor) -> Result<(), HookError> + Send> BeforeRespawn for F {
    fn before_respawn(&mut self, actor: Actor) -> Result<(), HookError> {
        self(actor)
    }
}

/// `error` and its sources, `outer: inner: ...` (what a [`Record`] keeps of an error).
fn with_sources(error: &(dyn std::error::Error + 'static)) -> String {
    let mut text = error.to_string();
    let mut source = error.source();
    while let Some(e) = source {
        text.push_str(": ");
        text.push_str(&e.to_string());
        source = e.source();
    }
    text
}

/// A hook that does nothing.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoCleanup;

impl BeforeRespawn for NoCleanup {
    fn before_respawn(&mut self, _actor: Actor) -> Result<(), HookError> {
        Ok(())
    }
}

/// The signal that asked the supervisor to stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopSignal {
    /// SIGTERM (systemd, `kill`).
    Term,
    /// SIGINT (Ctrl-C).
    Int,
}

impl StopSignal {
    /// The signal's number (15 or 2): `robrl up` stopped by it exits with 128 + this.
    pub fn number(self) -> i32 {
        match self {
            StopSignal::Term => 15,
            StopSignal::Int => 2,
        }
    }
}

/// A future that resolves on the first SIGTERM or SIGINT, with which one it was. Later ones
/// are absorbed (the handlers stay installed): the stop sequence runs to its end, bounded by
/// the grace period per actor.
pub fn stop_signal() -> io::Result<impl Future<Output = StopSignal> + Send + 'static> {
    use tokio::signal::unix::{SignalKind, signal};
    let mut term = signal(SignalKind::terminate())?;
    let mut int = signal(SignalKind::interrupt())?;
    Ok(async move {
        tokio::select! {
            _ = term.recv() => StopSignal::Term,
            _ = int.recv() => StopSignal::Int,
        }
    })
}

/// [`stop_signal`], without saying which.
pub fn stop_signals() -> io::Result<impl Future<Output = ()> + Send + 'static> {
    let stop = stop_signal()?;
    Ok(async move {
        stop.await;
    })
}

/// The supervisor: a policy, how to make actor commands, a respawn hook and an observer.
pub struct Supervisor {
    policy: Policy,
    beats: HeartbeatWatch,
    progress: ProgressWatch,
    commands: Box<dyn CommandBuilder>,
    hook: Box<dyn BeforeRespawn>,
    observer: Box<dyn Observer>,
}

impl Supervisor {
    /// Supervises `start` (in start order) under `settings`, reporting to a [`Console`].
    pub fn new(
        settings: &SupervisorSettings,
        start: &[Actor],
        commands: impl CommandBuilder + 'static,
    ) -> Self {
        Self {
            policy: Policy::new(settings, start),
            beats: HeartbeatWatch::new(settings.heartbeat_timeout),
            progress: ProgressWatch::new(settings.progress_timeout),
            commands: Box::new(commands),
            hook: Box::new(NoCleanup),
            observer: Box::new(Console::new(crate::params::Episodes::Count(0))),
        }
    }

    /// Supervises the config's actors under its `[supervisor]` settings, reporting to the
    /// console and the run's event log ([`super::events`]).
    pub fn from_config(config: &Config, commands: impl CommandBuilder + 'static) -> Self {
        Self::new(&config.supervisor, &config.actors.start, commands)
            .with_observer(Self::console_and_log(config))
    }

    /// The observer of [`Self::from_config`]: the console and the run's event log.
    pub fn console_and_log(config: &Config) -> EventLog<Console> {
        EventLog::new(&config.run.out, Console::new(config.run.episodes))
    }

    /// Runs `hook` before every respawn.
    pub fn with_hook(mut self, hook: impl BeforeRespawn + 'static) -> Self {
        self.hook = Box::new(hook);
        self
    }

    /// Reports to `observer` instead.
    pub fn with_observer(mut self, observer: impl Observer + 'static) -> Self {
        self.observer = Box::new(observer);
        self
    }

    /// Starts the actors and supervises them until the policy decides to exit: all actors gone
    /// after `stop` resolved, a completed run, or an escalation. Drop the `inputs` sender when
    /// there is nothing to report; a resolved `stop` is acted on once.
    pub async fn run(
        self,
        inputs: mpsc::UnboundedReceiver<Input>,
        stop: impl Future<Output = ()> + Send,
    ) -> Outcome {
        self.run_to_end(inputs, stop).await.outcome
    }

    /// [`Supervisor::run`], also returning the actors' last error lines.
    pub async fn run_to_end(
        self,
        mut inputs: mpsc::UnboundedReceiver<Input>,
        stop: impl Future<Output = ()> + Send,
    ) -> Ending {
        let (ended_tx, mut ended_rx) = mpsc::unbounded_channel();
        let mut shell = Shell {
            sup: self,
            clock: Instant::now(),
            children: BTreeMap::new(),
            pending: Vec::new(),
            ended_tx,
            generation: 0,
            restarts: 0,
            stopping: false,
            outcome: None,
            error_lines: BTreeMap::new(),
            episodes_done: None,
        };
        for actor in shell.sup.policy.start_order() {
            if shell.stopping {
                break;
            }
            shell.spawn(actor);
        }
        tokio::pin!(stop);
        let mut stop_armed = true;
        let mut inputs_open = true;
        loop {
            if let (Some(outcome), true) = (shell.outcome, shell.children.is_empty()) {
                return Ending {
                    outcome,
                    error_lines: shell.error_lines,
                    episodes_done: shell.episodes_done,
                };
            }
            let wake = shell.next_wake();
            let far = Instant::now() + Duration::from_secs(86_400);
            tokio::select! {
                () = &mut stop, if stop_armed => {
                    stop_armed = false;
                    shell.feed(Event::StopRequested);
                }
                Some(ended) = ended_rx.recv() => shell.ended(ended),
                input = inputs.recv(), if inputs_open => match input {
                    Some(input) => shell.input(input),
                    None => inputs_open = false,
                },
                () = sleep_until(wake.unwrap_or(far)), if wake.is_some() => shell.wake(),
            }
        }
    }
}

/// How a supervised run ended ([`Supervisor::run_to_end`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Ending {
    /// The policy's outcome.
    pub outcome: Outcome,
    /// Per actor, the last error line (`robrl: error: ...`, without the prefix) one of its
    /// processes wrote before it ended, if any.
    pub error_lines: BTreeMap<Actor, String>,
    /// Episodes of the run finished so far, as the learner last reported (episode index + 1),
    /// if it reported one during this run.
    pub episodes_done: Option<u64>,
}

/// How long a child's stderr may stay open after its exit before its error line is given up
/// (only a process the child left behind can hold it open).
const STDERR_DRAIN: Duration = Duration::from_secs(2);

/// A signal for a child's task.
#[derive(Clone, Copy, Debug)]
enum Sig {
    Term,
    Kill,
}

/// A live child, as seen from the supervisor.
struct ChildHandle {
    generation: u64,
    signals: mpsc::UnboundedSender<Sig>,
}

/// A child's task reports its end.
struct Ended {
    actor: Actor,
    generation: u64,
    exit: Exit,
    error_line: Option<String>,
}

/// The running supervisor's state.
struct Shell {
    sup: Supervisor,
    clock: Instant,
    children: BTreeMap<Actor, ChildHandle>,
    /// Restarts waiting for their backoff, in due order.
    pending: Vec<(Instant, Actor)>,
    ended_tx: mpsc::UnboundedSender<Ended>,
    generation: u64,
    restarts: u32,
    stopping: bool,
    outcome: Option<Outcome>,
    error_lines: BTreeMap<Actor, String>,
    episodes_done: Option<u64>,
}

impl Shell {
    fn now(&self) -> Duration {
        Instant::now().saturating_duration_since(self.clock)
    }

    fn record(&mut self, record: Record) {
        let at = self.now();
        self.sup.observer.record(at, &record);
    }

    fn feed(&mut self, event: Event) {
        let now = self.now();
        for decision in self.sup.policy.decide(now, event) {
            self.execute(now, decision);
        }
    }

    fn execute(&mut self, now: Duration, decision: Decision) {
        match decision {
            Decision::Restart { actor, after } => {
                let due = self.clock + now + after;
                let at = self.pending.partition_point(|&(d, _)| d <= due);
                self.pending.insert(at, (due, actor));
                self.restarts = self.restarts.saturating_add(1);
                self.record(Record::RestartScheduled { actor, after });
            }
            Decision::Escalate { reason } => self.record(Record::Escalated { reason }),
            Decision::Ignore => {}
            Decision::StopAll { order } => {
                self.pending.clear();
                self.stopping = true;
                self.record(Record::Stopping { order });
            }
            Decision::Terminate { actor } => {
                self.signal(actor, Sig::Term);
                self.record(Record::Terminating { actor });
            }
            Decision::Kill { actor } => {
                self.signal(actor, Sig::Kill);
                self.record(Record::Killing { actor });
            }
            Decision::Exit { outcome } => {
                self.outcome = Some(outcome);
                self.record(Record::Finished { outcome });
                // The policy exits once it saw every child go; anything left is a bug: reap it.
                let left: Vec<Actor> = self.children.keys().copied().collect();
                for actor in left {
                    self.signal(actor, Sig::Kill);
                }
            }
        }
    }

    fn signal(&mut self, actor: Actor, sig: Sig) {
        if let Some(child) = self.children.get(&actor) {
            // A closed channel means the task is reporting the exit right now.
            let _ = child.signals.send(sig);
        }
    }

    fn spawn(&mut self, actor: Actor) {
        let mut command = self.sup.commands.command(actor);
        command
            .stdin(Stdio::null())
            .stderr(Stdio::piped())
            .kill_on_drop(true)
            .process_group(0);
        match command.spawn() {
            Ok(mut child) => {
                let last_error = child.stderr.take().and_then(pass_through);
                self.generation += 1;
                let generation = self.generation;
                let pid = child.id();
                let (signals, rx) = mpsc::unbounded_channel();
                self.children.insert(
                    actor,
                    ChildHandle {
                        generation,
                        signals,
                    },
                );
                let ended = self.ended_tx.clone();
                tokio::spawn(watch(child, actor, generation, rx, ended, last_error));
                let now = self.now();
                if let Some(pid) = pid {
                    self.sup.beats.spawned(actor, pid, now);
                }
                if actor == Actor::Learner {
                    self.sup.progress.spawned(now);
                }
                self.record(Record::Spawned { actor, pid });
                self.feed(Event::Started { actor });
            }
            Err(error) => {
                self.record(Record::SpawnFailed {
                    actor,
                    error: with_sources(&error),
                });
                self.feed(Event::ChildExited {
                    actor,
                    exit: Exit::SpawnFailed,
                });
            }
        }
    }

    fn ended(&mut self, ended: Ended) {
        let current = self
            .children
            .get(&ended.actor)
            .is_some_and(|c| c.generation == ended.generation);
        if !current {
            return;
        }
        self.children.remove(&ended.actor);
        if let Some(line) = &ended.error_line {
            self.error_lines.insert(ended.actor, line.clone());
        }
        self.sup.beats.exited(ended.actor);
        if ended.actor == Actor::Learner {
            self.sup.progress.exited();
        }
        self.record(Record::Exited {
            actor: ended.actor,
            exit: ended.exit,
            error: ended.error_line,
        });
        self.feed(Event::ChildExited {
            actor: ended.actor,
            exit: ended.exit,
        });
    }

    fn input(&mut self, input: Input) {
        let at = self.now();
        self.sup.observer.input(at, &input);
        match input {
            Input::Heartbeat { actor, pid } => match self.sup.beats.beat(actor, pid, at) {
                Beat::First { after } => {
                    self.record(Record::Ready { actor, pid, after });
                    self.feed(Event::Ready { actor });
                }
                Beat::Counted => {}
                Beat::Ignored => {
                    let ignored = self.sup.beats.ignored();
                    tracing::debug!(%actor, pid, ignored, "heartbeat of a process not watched");
                }
            },
            Input::Progress { episode, step } => {
                self.sup.progress.requested((episode, step), at);
            }
            Input::EpisodeDone(status) => {
                let done = status.episode.saturating_add(1);
                self.episodes_done = Some(self.episodes_done.map_or(done, |d| d.max(done)));
                let restarts = self.restarts;
                let last = status.last;
                self.record(Record::EpisodeDone { status, restarts });
                if last {
                    self.feed(Event::RunReported {
                        actor: Actor::Learner,
                    });
                }
            }
        }
    }

    fn next_wake(&self) -> Option<Instant> {
        let restart = self.pending.first().map(|&(due, _)| due);
        let watches = [
            self.sup.policy.next_deadline(),
            self.sup.beats.next_due(),
            self.sup.progress.next_due(),
        ];
        let tick = watches.into_iter().flatten().min().map(|d| self.clock + d);
        match (restart, tick) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    /// Reports the hung children and a stalled learner to the policy.
    fn judge(&mut self) {
        let now = self.now();
        for (actor, pid) in self.sup.beats.hung(now) {
            self.record(Record::HeartbeatMissed { actor, pid });
            self.feed(Event::HeartbeatMissed { actor });
        }
        if let Some(stall) = self.sup.progress.stalled(now) {
            self.record(Record::NoProgress {
                actor: Actor::Learner,
                stall,
            });
            self.feed(Event::NoProgress {
                actor: Actor::Learner,
            });
        }
    }

    fn wake(&mut self) {
        while let Some(&(due, actor)) = self.pending.first() {
            if due > Instant::now() {
                break;
            }
            self.pending.remove(0);
            match self.sup.hook.before_respawn(actor) {
                Ok(()) => self.record(Record::BeforeRespawn { actor }),
                Err(error) => self.record(Record::HookFailed {
                    actor,
                    error: with_sources(error.as_ref()),
                }),
            }
            self.spawn(actor);
        }
        self.judge();
        if self
            .sup
            .policy
            .next_deadline()
            .is_some_and(|d| d <= self.now())
        {
            self.feed(Event::Tick);
        }
    }
}

/// Owns one child: reaps it, signals it while it is unreaped, reports its end.
async fn watch(
    mut child: Child,
    actor: Actor,
    generation: u64,
    mut signals: mpsc::UnboundedReceiver<Sig>,
    ended: mpsc::UnboundedSender<Ended>,
    last_error: Option<LastError>,
) {
    let pid = child.id();
    let exit = loop {
        tokio::select! {
            status = child.wait() => break exit_of(status),
            Some(sig) = signals.recv() => match sig {
                Sig::Kill => {
                    if let Err(error) = child.start_kill() {
                        tracing::warn!(%actor, %error, "SIGKILL failed");
                    }
                }
                Sig::Term => {
                    if let (Ok(None), Some(pid)) = (child.try_wait(), pid) {
                        terminate(actor, pid).await;
                    }
                }
            },
        }
    };
    let error_line = match last_error {
        Some(line) => tokio::time::timeout(STDERR_DRAIN, line)
            .await
            .ok()
            .and_then(Result::ok)
            .flatten(),
        None => None,
    };
    let _ = ended.send(Ended {
        actor,
        generation,
        exit,
        error_line,
    });
}

/// SIGTERM through `kill(1)`; the caller holds the unreaped child, so `pid` is still its own.
async fn terminate(actor: Actor, pid: u32) {
    let status = Command::new("kill")
        .args(["-s", "TERM", &pid.to_string()])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .await;
    match status {
        Ok(status) if status.success() => {}
        Ok(status) => tracing::warn!(%actor, pid, %status, "kill -TERM failed"),
        Err(error) => tracing::warn!(%actor, pid, %error, "cannot run kill"),
    }
}

fn exit_of(status: io::Result<ExitStatus>) -> Exit {
    match status {
        Ok(status) => match (status.code(), status.signal()) {
            (Some(code), _) => Exit::Code(code),
            (None, Some(signal)) => Exit::Signal(signal),
            (None, None) => Exit::Lost,
        },
        Err(_) => Exit::Lost,
    }
}

#[cfg(test)]
#[path = "process_tests.rs"]
mod tests;
