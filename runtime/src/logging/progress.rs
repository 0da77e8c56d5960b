//! Progress of long work (prior training, a journal replay, an experiment's episodes) as log
//! lines, for a stderr that is not a terminal (a pipe, a file, the journal), where progress
//! bars do not show.
//!
//! Guarantees: [`Throttle`] is a pure rule over injected time: a line when the work is done,
//! when another 5 % of it is (but not within 1 s of the last line), or when 5 s passed since
//! the last line with something done in between; never two lines for the same count. [`ProgressLog`] applies it with the real clock
//! and writes the lines at INFO (`prior: 120/600 epochs (20%), eta 1m12s`).

use std::sync::{Mutex, PoisonError};
use std::time::{Duration, Instant};

/// Longest time between two lines while work advances.
pub const EVERY: Duration = Duration::from_secs(5);
/// Shortest time between two lines before the end (fast work reports less than every 5 %).
pub const GAP: Duration = Duration::from_secs(1);

/// What a line reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Report {
    /// Units done.
    pub done: u64,
    /// Units in all.
    pub total: u64,
    /// Time still needed at the pace so far (none before anything is done).
    pub eta: Option<Duration>,
}

/// When to write a progress line.
#[derive(Clone, Debug)]
pub struct Throttle {
    total: u64,
    /// Units per 5 % (at least one).
    step: u64,
    started: Duration,
    last: Option<(Duration, u64)>,
}

impl Throttle {
    /// Work of `total` units that began at `started`.
    pub fn new(total: u64, started: Duration) -> Self {
        Self {
            total,
            step: (total / 20).max(1),
            started,
            last: None,
        }
    }

    /// `done` units are done at `now`: the line to write, if one is due.
    pub fn advance(&mut self, now: Duration, done: u64) -> Option<Report> {
        let (last_at, last_done) = self.last.unwrap_or((self.started, 0));
        if done <= last_done && self.last.is_some() {
            return None;
        }
        let since = now.saturating_sub(last_at);
        let finished = done >= self.total;
        let stepped = done >= last_done.saturating_add(self.step) && since >= GAP;
        let waited = since >= EVERY && done > last_done;
        if !(finished || stepped || waited) {
            return None;
        }
        self.last = Some((now, done));
        Some(Report {
            done,
            total: self.total,
            eta: eta(now.saturating_sub(self.started), done, self.total),
        })
    }
}

/// The time `total - done` more units take at the pace of `done` in `elapsed`.
fn eta(elapsed: Duration, done: u64, total: u64) -> Option<Duration> {
    if done == 0 {
        return None;
    }
    let left = total.saturating_sub(done) as f64;
    Some(Duration::from_secs_f64(
        elapsed.as_secs_f64() / done as f64 * left,
    ))
}

/// A duration as `1h02m`, `1m12s` or `7s`.
pub fn human(duration: Duration) -> String {
    let secs = duration.as_secs();
    match (secs / 3600, secs % 3600 / 60, secs % 60) {
        (0, 0, s) => format!("{s}s"),
        (0, m, s) => format!("{m}m{s:02}s"),
        (h, m, _) => format!("{h}h{m:02}m"),
    }
}

/// The line of `report` about `what`, counted in `unit`s.
pub fn line(what: &str, unit: &str, report: Report) -> String {
    let percent = (report.done.min(report.total) * 100)
        .checked_div(report.total)
        .unwrap_or(100);
    let eta = match report.eta {
        Some(eta) if report.done < report.total => format!(", eta {}", human(eta)),
        _ => String::new(),
    };
    format!(
        "{what}: {}/{} {unit} ({percent}%){eta}",
        report.done, report.total
    )
}

/// Progress lines of one piece of work, safe to advance from several threads.
#[derive(Debug)]
pub struct ProgressLog {
    what: String,
    unit: &'static str,
    clock: Instant,
    state: Mutex<(u64, Throttle)>,
    /// The span current where the work began: its lines carry its fields (the process's
    /// actor, pid, run) whichever thread advances it.
    span: tracing::Span,
}

impl ProgressLog {
    /// Work on `what` of `total` `unit`s, beginning now.
    pub fn new(what: impl Into<String>, unit: &'static str, total: u64) -> Self {
        Self {
            what: what.into(),
            unit,
            clock: Instant::now(),
            state: Mutex::new((0, Throttle::new(total, Duration::ZERO))),
            span: tracing::Span::current(),
        }
    }

    /// `by` more units are done.
    pub fn advance(&self, by: u64) {
        let now = self.clock.elapsed();
        let mut state = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        state.0 = state.0.saturating_add(by);
        let done = state.0;
        if let Some(report) = state.1.advance(now, done) {
            drop(state);
            let _span = self.span.enter();
            tracing::info!(
                done = report.done,
                total = report.total,
                "{}",
                line(&self.what, self.unit, report)
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn secs(s: f64) -> Duration {
        Duration::from_secs_f64(s)
    }

    #[test]
    fn a_line_every_five_percent_of_a_long_work() {
        let mut throttle = Throttle::new(600, Duration::ZERO);
        let reported: Vec<u64> = (1..=600)
            .filter(|&done| throttle.advance(secs(done as f64 * 0.1), done).is_some())
            .collect();
        assert_eq!(reported.len(), 20);
        assert_eq!(reported[0], 30);
        assert_eq!(reported.last(), Some(&600));
    }

    #[test]
    fn work_done_within_a_second_gets_one_line_a_second() {
        let mut throttle = Throttle::new(600, Duration::ZERO);
        let reported: Vec<u64> = (1..=600)
            .filter(|&done| throttle.advance(secs(done as f64 * 0.004), done).is_some())
            .collect();
        assert_eq!(reported, [250, 500, 600], "at 1 s, 2 s and the end");
    }

    #[test]
    fn a_line_after_five_seconds_when_work_is_slow() {
        let mut throttle = Throttle::new(1000, Duration::ZERO);
        assert_eq!(throttle.advance(secs(1.0), 1), None);
        assert_eq!(throttle.advance(secs(4.9), 2), None);
        let report = throttle.advance(secs(5.0), 3).expect("due after 5 s");
        assert_eq!((report.done, report.total), (3, 1000));
        assert_eq!(throttle.advance(secs(9.9), 4), None);
        assert!(throttle.advance(secs(10.0), 5).is_some());
    }

    #[test]
    fn no_line_without_progress_and_one_at_the_end() {
        let mut throttle = Throttle::new(10, Duration::ZERO);
        assert!(throttle.advance(secs(1.0), 1).is_some(), "1 of 10 is 10 %");
        assert_eq!(throttle.advance(secs(60.0), 1), None, "nothing new done");
        let last = throttle.advance(secs(61.0), 10).expect("finished");
        assert_eq!(last.eta, Some(Duration::ZERO));
        assert_eq!(throttle.advance(secs(62.0), 10), None, "reported once");
    }

    #[test]
    fn eta_follows_the_pace_so_far() {
        let mut throttle = Throttle::new(600, secs(10.0));
        let report = throttle.advance(secs(40.0), 120).expect("20 % done");
        assert_eq!(report.eta, Some(secs(120.0)));
        assert_eq!(
            line("prior", "epochs", report),
            "prior: 120/600 epochs (20%), eta 2m00s"
        );
    }

    #[test]
    fn durations_read_as_hours_minutes_seconds() {
        assert_eq!(human(secs(7.4)), "7s");
        assert_eq!(human(secs(72.0)), "1m12s");
        assert_eq!(human(secs(3720.0)), "1h02m");
    }

    #[test]
    fn the_last_line_has_no_eta_and_empty_work_is_whole() {
        let done = Report {
            done: 5,
            total: 5,
            eta: Some(Duration::ZERO),
        };
        assert_eq!(line("replay", "steps", done), "replay: 5/5 steps (100%)");
        let empty = Report {
            done: 0,
            total: 0,
            eta: None,
        };
        assert_eq!(line("replay", "steps", empty), "replay: 0/0 steps (100%)");
    }
}
