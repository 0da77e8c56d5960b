//! What `robrl up` sets up to run as a service, in one place: the shared status, the control
//! endpoint at the run's socket ([`super::control::socket_of`]), systemd's notifier and
//! watchdog interval from the environment, and the stop request of `robrl stop`.
//!
//! Guarantees:
//! - [`ServiceSetup::start`] listens before the prior is prepared, so `robrl status` answers
//!   during a first training (phase `preparing`); dropping the setup removes the socket.
//! - A `robrl stop` is remembered until the supervisor waits for it ([`tokio::sync::Notify`]
//!   keeps the permit): one sent while preparing stops the run as soon as the supervisor runs.
//! - The watchdog's bound on silence is the supervisor's `heartbeat_timeout`: with no input for
//!   that long, every actor is hung or the monitor is dead.

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::control::{ControlError, ControlServer, Handler, absolute_out, socket_of};
use super::events::EventLog;
use super::notify::{Notifier, watchdog_interval};
use super::observe::Console;
use super::service::{Preparing, ServiceObserver, SharedStatus};
use super::status::{RunInfo, StatusModel};
use crate::config::Config;

/// The service side of one `robrl up`.
pub struct ServiceSetup {
    shared: SharedStatus,
    notifier: Option<Notifier>,
    stop: Arc<tokio::sync::Notify>,
    watchdog: Option<Duration>,
    heartbeat_timeout: Duration,
    control: ControlServer,
}

impl ServiceSetup {
    /// Serves the status of `config`'s run (`episodes_done` taken up from its journal; `started`:
    /// when `robrl up` started) at its control socket.
    pub fn start(
        config: &Config,
        episodes_done: u64,
        started: Instant,
    ) -> Result<Self, ControlError> {
        let run = RunInfo {
            out: absolute_out(&config.run.out),
            domain: config.run.domain.name().to_owned(),
            seed: config.run.seed,
            episodes: config.run.episodes.count(),
        };
        let shared = SharedStatus::new(
            StatusModel::new(run, &config.actors.start, episodes_done),
            started,
        );
        let stop = Arc::new(tokio::sync::Notify::new());
        let requested = Arc::clone(&stop);
        let handler = Handler {
            status: shared.clone(),
            out: config.run.out.clone(),
            stop: Box::new(move || {
                tracing::info!("stop requested on the control socket");
                requested.notify_one();
            }),
        };
        let control = ControlServer::start(&socket_of(&config.run.out), handler)?;
        Ok(Self {
            shared,
            notifier: Notifier::from_env(),
            stop,
            watchdog: watchdog_interval(),
            heartbeat_timeout: config.supervisor.heartbeat_timeout,
            control,
        })
    }

    /// The control socket.
    pub fn socket(&self) -> &Path {
        self.control.path()
    }

    /// Reports the prior's preparation.
    pub fn preparing(&self) -> Preparing {
        Preparing::new(self.shared.clone(), self.notifier.clone())
    }

    /// The supervisor's observer: the run's event log and console, folded into the status and
    /// told to systemd; `replay`: journaled steps the learner may replay.
    pub fn observer(
        &self,
        config: &Config,
        replay: Option<u64>,
    ) -> ServiceObserver<EventLog<Console>> {
        ServiceObserver::new(
            super::process::Supervisor::console_and_log(config),
            self.shared.clone(),
            self.notifier.clone(),
            self.watchdog
                .map(|interval| (interval, self.heartbeat_timeout)),
            replay,
        )
    }

    /// Resolves once `robrl stop` asked for a stop (at once if it asked already).
    pub fn stop_requested(&self) -> impl std::future::Future<Output = ()> + Send + 'static {
        let stop = Arc::clone(&self.stop);
        async move { stop.notified().await }
    }
}
