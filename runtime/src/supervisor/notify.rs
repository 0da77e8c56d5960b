//! systemd's notification protocol (`sd_notify`), by hand over a Unix datagram socket, and the
//! pure rules of when `robrl up` says what.
//!
//! Guarantees:
//! - [`Notifier::from_env`] is `None` unless `$NOTIFY_SOCKET` is set (an absolute path, or
//!   `@name` for an abstract socket); every message is one datagram of `KEY=VALUE` lines. A
//!   send that fails is logged once at debug level and never stops the run (systemd may be gone
//!   while the supervisor stops).
//! - [`watchdog_interval`] is half of `$WATCHDOG_USEC` (when `$WATCHDOG_PID`, if set, is this
//!   process), as `sd_watchdog_enabled(3)` advises.
//! - [`WatchdogGate`] (pure, injected time) lets a `WATCHDOG=1` through at most once per
//!   interval and only while a sign of life from the monitor (any input: a heartbeat, a plan
//!   request, an episode end) is at most `bound` old. The supervisor asks it from its main loop
//!   only, so a wedged loop, a dead monitor thread or actors that all went silent stop the pings
//!   and systemd restarts the service.
//! - [`Throttle`] (pure) lets a `STATUS=` line through at most once per period; a line held back
//!   is kept as pending and goes out with the next chance after the period (the newest wins).

use std::os::unix::net::UnixDatagram;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// The environment variable systemd sets to its notification socket.
pub const NOTIFY_SOCKET: &str = "NOTIFY_SOCKET";
/// The environment variable systemd sets to the watchdog's timeout, in microseconds.
pub const WATCHDOG_USEC: &str = "WATCHDOG_USEC";
/// The process the watchdog is meant for, when set.
pub const WATCHDOG_PID: &str = "WATCHDOG_PID";

/// Where notifications go.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum NotifyAddress {
    /// A socket file.
    Path(PathBuf),
    /// An abstract socket (`@name` in `$NOTIFY_SOCKET`), by its name without the `@`.
    Abstract(Vec<u8>),
}

impl NotifyAddress {
    /// The address in a `$NOTIFY_SOCKET` value: an absolute path or `@name`; anything else
    /// (empty, relative, `vsock:`) is `None`.
    pub fn parse(value: &str) -> Option<Self> {
        if let Some(name) = value.strip_prefix('@') {
            return (!name.is_empty()).then(|| Self::Abstract(name.as_bytes().to_vec()));
        }
        let path = PathBuf::from(value);
        path.is_absolute().then_some(Self::Path(path))
    }
}

/// Sends notifications to systemd (cheap to clone: one socket shared).
#[derive(Clone, Debug)]
pub struct Notifier {
    socket: Arc<UnixDatagram>,
    address: NotifyAddress,
    failed: Arc<AtomicBool>,
}

impl Notifier {
    /// The notifier of `$NOTIFY_SOCKET`, or `None` when it is unset or empty, not an address, or no
    /// socket can be made.
    pub fn from_env() -> Option<Self> {
        // Empty is unset (as sd_notify(3) has it: `NOTIFY_SOCKET= cmd` turns it off).
        let value = std::env::var(NOTIFY_SOCKET)
            .ok()
            .filter(|v| !v.is_empty())?;
        let Some(address) = NotifyAddress::parse(&value) else {
            tracing::warn!(
                value,
                "NOTIFY_SOCKET is not a socket address: not notifying"
            );
            return None;
        };
        Self::to(address)
    }

    /// A notifier sending to `address`.
    pub fn to(address: NotifyAddress) -> Option<Self> {
        match UnixDatagram::unbound() {
            Ok(socket) => Some(Self {
                socket: Arc::new(socket),
                address,
                failed: Arc::new(AtomicBool::new(false)),
            }),
            Err(e) => {
                tracing::warn!(error = %e, "no socket for systemd notifications");
                None
            }
        }
    }

    /// Sends `message` (newline-separated `KEY=VALUE` lines) as one datagram.
    pub fn send(&self, message: &str) {
        let sent = match &self.address {
            NotifyAddress::Path(path) => self.socket.send_to(message.as_bytes(), path),
            NotifyAddress::Abstract(name) => {
                use std::os::linux::net::SocketAddrExt;
                std::os::unix::net::SocketAddr::from_abstract_name(name)
                    .and_then(|addr| self.socket.send_to_addr(message.as_bytes(), &addr))
            }
        };
        if let Err(e) = sent
            && !self.failed.swap(true, Ordering::Relaxed)
        {
            tracing::debug!(error = %e, "a systemd notification was not delivered");
        }
    }
}

/// Half of the watchdog timeout systemd set for this process (`$WATCHDOG_USEC`, and
/// `$WATCHDOG_PID` when set), or `None` without a watchdog.
pub fn watchdog_interval() -> Option<Duration> {
    watchdog_interval_from(
        std::env::var(WATCHDOG_USEC).ok().as_deref(),
        std::env::var(WATCHDOG_PID).ok().as_deref(),
        std::process::id(),
    )
}

/// [`watchdog_interval`] of given variable values and pid (pure).
pub fn watchdog_interval_from(usec: Option<&str>, pid: Option<&str>, own: u32) -> Option<Duration> {
    if let Some(pid) = pid
        && pid.trim().parse::<u32>().ok() != Some(own)
    {
        return None;
    }
    let usec: u64 = usec?.trim().parse().ok().filter(|&u| u > 0)?;
    Some(Duration::from_micros(usec) / 2)
}

/// Whether to send `WATCHDOG=1` now; see the module's rule.
#[derive(Clone, Debug)]
pub struct WatchdogGate {
    interval: Duration,
    bound: Duration,
    last_ping: Option<Duration>,
    last_life: Duration,
}

impl WatchdogGate {
    /// Pings every `interval` while signs of life are at most `bound` old; the supervisor's
    /// start (`now`) counts as the first one.
    pub fn new(interval: Duration, bound: Duration, now: Duration) -> Self {
        Self {
            interval,
            bound,
            last_ping: None,
            last_life: now,
        }
    }

    /// The monitor showed life at `now`.
    pub fn life(&mut self, now: Duration) {
        self.last_life = self.last_life.max(now);
    }

    /// Whether a ping goes out at `now` (it is then counted as sent).
    pub fn ping(&mut self, now: Duration) -> bool {
        let alive = now.saturating_sub(self.last_life) <= self.bound;
        let due = self
            .last_ping
            .is_none_or(|last| now.saturating_sub(last) >= self.interval);
        if alive && due {
            self.last_ping = Some(now);
        }
        alive && due
    }
}

/// At most one message per period; see the module's rule.
#[derive(Clone, Debug)]
pub struct Throttle {
    period: Duration,
    last: Option<Duration>,
    pending: Option<String>,
}

impl Throttle {
    /// Lets one message through per `period`.
    pub fn new(period: Duration) -> Self {
        Self {
            period,
            last: None,
            pending: None,
        }
    }

    /// `message` at `now`: returned when it may go out now, else kept as the pending one.
    pub fn offer(&mut self, now: Duration, message: String) -> Option<String> {
        self.pending = Some(message);
        self.flush(now)
    }

    /// `message` at `now` whatever the period (a line that must not wait: a phase's first or
    /// last); the period starts again from `now` and anything pending is dropped.
    pub fn force(&mut self, now: Duration, message: String) -> String {
        self.pending = None;
        self.last = Some(now);
        message
    }

    /// The pending message, when one is held and the period has passed at `now`.
    pub fn flush(&mut self, now: Duration) -> Option<String> {
        let open = self
            .last
            .is_none_or(|last| now.saturating_sub(last) >= self.period);
        if !open {
            return None;
        }
        let message = self.pending.take()?;
        self.last = Some(now);
        Some(message)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(ms: u64) -> Duration {
        Duration::from_millis(ms)
    }

    #[test]
    fn addresses_are_absolute_paths_or_abstract_names() {
        assert_eq!(
            NotifyAddress::parse("/run/systemd/notify"),
            Some(NotifyAddress::Path("/run/systemd/notify".into()))
        );
        assert_eq!(
            NotifyAddress::parse("@sd/notify"),
            Some(NotifyAddress::Abstract(b"sd/notify".to_vec()))
        );
        for bad in ["", "@", "run/notify", "vsock:2:1"] {
            assert_eq!(NotifyAddress::parse(bad), None, "{bad:?}");
        }
    }

    #[test]
    fn the_watchdog_interval_is_half_the_timeout_of_this_process() {
        assert_eq!(
            watchdog_interval_from(Some("4000000"), None, 9),
            Some(ms(2000))
        );
        assert_eq!(
            watchdog_interval_from(Some("4000000"), Some("9"), 9),
            Some(ms(2000))
        );
        assert_eq!(watchdog_interval_from(Some("4000000"), Some("8"), 9), None);
        for bad in [None, Some("0"), Some("soon")] {
            assert_eq!(watchdog_interval_from(bad, None, 9), None, "{bad:?}");
        }
    }

    #[test]
    fn pings_go_out_once_per_interval_while_the_monitor_lives() {
        let mut gate = WatchdogGate::new(ms(1000), ms(3000), ms(0));
        assert!(gate.ping(ms(10)), "the first ping at once");
        assert!(!gate.ping(ms(500)), "not twice within the interval");
        gate.life(ms(900));
        assert!(gate.ping(ms(1010)));
        assert!(!gate.ping(ms(1500)));
        // The monitor falls silent after 900: pings go on until the bound, then stop.
        assert!(gate.ping(ms(3900)));
        assert!(!gate.ping(ms(5000)), "silent for 4.1 s > 3 s");
        assert!(!gate.ping(ms(9000)));
        gate.life(ms(9100));
        assert!(gate.ping(ms(9100)), "life again: pings resume");
    }

    #[test]
    fn status_lines_are_throttled_and_the_newest_held_one_goes_out_later() {
        let mut throttle = Throttle::new(ms(1000));
        assert_eq!(throttle.offer(ms(0), "a".into()), Some("a".into()));
        assert_eq!(throttle.offer(ms(200), "b".into()), None);
        assert_eq!(throttle.offer(ms(400), "c".into()), None);
        assert_eq!(throttle.flush(ms(900)), None);
        assert_eq!(throttle.flush(ms(1000)), Some("c".into()), "the newest");
        assert_eq!(throttle.flush(ms(5000)), None, "nothing pending");
        assert_eq!(throttle.offer(ms(5000), "d".into()), Some("d".into()));
        assert_eq!(throttle.offer(ms(5100), "e".into()), None);
        assert_eq!(
            throttle.force(ms(5200), "f".into()),
            "f",
            "a forced one goes at once"
        );
        assert_eq!(throttle.flush(ms(6100)), None, "and drops the pending one");
        assert_eq!(
            throttle.offer(ms(6100), "g".into()),
            None,
            "the period restarts at 5200"
        );
        assert_eq!(throttle.flush(ms(6200)), Some("g".into()));
    }

    #[test]
    fn a_notifier_delivers_to_a_path_and_an_abstract_socket() {
        let dir = tempfile::tempdir().expect("a temp dir");
        let path = dir.path().join("notify");
        let listener = UnixDatagram::bind(&path).expect("bound");
        Notifier::to(NotifyAddress::Path(path))
            .expect("a notifier")
            .send("READY=1");
        let mut buf = [0; 64];
        let n = listener.recv(&mut buf).expect("received");
        assert_eq!(&buf[..n], b"READY=1");

        use std::os::linux::net::SocketAddrExt;
        let name = format!("robrl-test-notify-{}", std::process::id());
        let addr = std::os::unix::net::SocketAddr::from_abstract_name(name.as_bytes())
            .expect("an abstract address");
        let listener = UnixDatagram::bind_addr(&addr).expect("bound");
        let notifier =
            Notifier::to(NotifyAddress::parse(&format!("@{name}")).expect("parsed")).expect("one");
        notifier.send("STOPPING=1");
        let n = listener.recv(&mut buf).expect("received");
        assert_eq!(&buf[..n], b"STOPPING=1");
    }
}
