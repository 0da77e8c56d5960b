//! Step timings: where each real step's time went (measured by the learner, written to
//! `timings.json`) and their summary (what `robrl up` prints at the end).
//!
//! Guarantees: the summary is a pure function of the timings (medians take the lower middle of
//! an even count; a summary of no steps is all zeros). The durations are measured on the
//! shell's injected time ([`super::io::Time`]), the hand-off on its wall clock.

use serde::Serialize;

/// Where one step's time went, as measured by the learner.
#[derive(Clone, Debug, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct StepTiming {
    /// Episode.
    pub episode: u32,
    /// Step.
    pub step: u32,
    /// Planner simulations.
    pub simulations: u64,
    /// The planner stopped at its deadline.
    pub hit_deadline: bool,
    /// The action came after the deadline.
    pub missed_deadline: bool,
    /// Planning time reported by the planner, microseconds.
    pub planning_us: u64,
    /// Belief send to "planner can plan on it", nanoseconds.
    pub handoff_ns: u64,
    /// Plan request sent to observation received, microseconds.
    pub loop_us: u64,
    /// `loop_us - planning_us`: messaging, controller and world (the per-step overhead).
    pub overhead_us: u64,
    /// Appending the step to the journal and syncing it to disk, microseconds.
    pub journal_us: u64,
    /// Belief update after the step, microseconds (0 after the last step of an episode).
    pub update_us: u64,
    /// Laying out and publishing the next belief arena, microseconds (0 after the run's last
    /// step, which publishes none).
    pub publish_us: u64,
}

impl StepTiming {
    /// The step's time outside planning, microseconds: messaging, controller and world (the
    /// overhead, which holds the belief hand-off), the journal, the belief update and the arena
    /// publish.
    pub fn outside_planning_us(&self) -> u64 {
        self.overhead_us + self.journal_us + self.update_us + self.publish_us
    }
}

/// Medians and maxima over a run's [`StepTiming`]s (what `robrl up` prints at the end).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct TimingSummary {
    /// Steps measured.
    pub steps: usize,
    /// Steps whose planning stopped at the deadline.
    pub deadline_stops: usize,
    /// Steps whose action came after the deadline.
    pub deadline_misses: usize,
    /// Longest planning, milliseconds.
    pub planning_max_ms: f64,
    /// Median per-step overhead outside planning and learning, milliseconds.
    pub overhead_median_ms: f64,
    /// Median belief hand-off, microseconds.
    pub handoff_median_us: f64,
    /// Longest belief hand-off, microseconds.
    pub handoff_max_us: f64,
    /// Median belief update, milliseconds.
    pub update_median_ms: f64,
    /// Median arena layout and publish over the steps that published a belief (the run's
    /// last step publishes none), milliseconds.
    pub publish_median_ms: f64,
    /// Median journal append with fsync, milliseconds.
    pub journal_median_ms: f64,
    /// Median per-step time outside planning ([`StepTiming::outside_planning_us`]),
    /// milliseconds (0 in a summary written before it was kept).
    #[serde(default)]
    pub outside_planning_median_ms: f64,
}

/// The median of `values` (the lower middle of an even count; 0 for none).
pub fn median(mut values: Vec<u64>) -> u64 {
    values.sort_unstable();
    values
        .get(values.len().saturating_sub(1) / 2)
        .copied()
        .unwrap_or(0)
}

impl TimingSummary {
    /// The summary of `timings` (zeros when empty).
    pub fn of(timings: &[StepTiming]) -> Self {
        let all = |f: fn(&StepTiming) -> u64| timings.iter().map(f).collect::<Vec<_>>();
        let max = |f: fn(&StepTiming) -> u64| timings.iter().map(f).max().unwrap_or(0);
        // A phase some steps skip (0: no update after an episode's last step, no publish after
        // the run's last): the median of the steps that did it.
        let median_done = |f: fn(&StepTiming) -> u64| {
            median(timings.iter().map(f).filter(|&us| us > 0).collect())
        };
        Self {
            steps: timings.len(),
            deadline_stops: timings.iter().filter(|t| t.hit_deadline).count(),
            deadline_misses: timings.iter().filter(|t| t.missed_deadline).count(),
            planning_max_ms: max(|t| t.planning_us) as f64 / 1e3,
            overhead_median_ms: median(all(|t| t.overhead_us)) as f64 / 1e3,
            handoff_median_us: median(all(|t| t.handoff_ns)) as f64 / 1e3,
            handoff_max_us: max(|t| t.handoff_ns) as f64 / 1e3,
            update_median_ms: median_done(|t| t.update_us) as f64 / 1e3,
            publish_median_ms: median_done(|t| t.publish_us) as f64 / 1e3,
            journal_median_ms: median(all(|t| t.journal_us)) as f64 / 1e3,
            outside_planning_median_ms: median(all(StepTiming::outside_planning_us)) as f64 / 1e3,
        }
    }
}

impl std::fmt::Display for TimingSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} steps: planning max {:.1} ms ({} stopped at the deadline, {} missed it), overhead outside planning median {:.2} ms, belief hand-off median {:.0} us (max {:.0} us), belief update median {:.1} ms, arena publish median {:.1} ms, journal fsync median {:.2} ms, outside planning median {:.1} ms",
            self.steps,
            self.planning_max_ms,
            self.deadline_stops,
            self.deadline_misses,
            self.overhead_median_ms,
            self.handoff_median_us,
            self.handoff_max_us,
            self.update_median_ms,
            self.publish_median_ms,
            self.journal_median_ms,
            self.outside_planning_median_ms
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_summary_takes_medians_and_maxima() {
        let step = |planning_us, overhead_us, handoff_ns, update_us| StepTiming {
            planning_us,
            overhead_us,
            handoff_ns,
            update_us,
            publish_us: 500,
            hit_deadline: planning_us > 2_000_000,
            ..StepTiming::default()
        };
        let summary = TimingSummary::of(&[
            step(1_000, 3_000, 100_000, 5_000),
            step(2_500_100, 1_000, 900_000, 0),
            step(2_000, 2_000, 200_000, 7_000),
        ]);
        assert_eq!(summary.steps, 3);
        assert_eq!(summary.deadline_stops, 1);
        assert_eq!(summary.planning_max_ms, 2500.1);
        assert_eq!(summary.overhead_median_ms, 2.0);
        assert_eq!(summary.handoff_median_us, 200.0);
        assert_eq!(summary.handoff_max_us, 900.0);
        // Steps without an update (episode ends) do not count.
        assert_eq!(summary.update_median_ms, 5.0);
        // Overhead + update + publish per step: 8.5, 1.5, 9.5 ms.
        assert_eq!(summary.outside_planning_median_ms, 8.5);
        assert_eq!(TimingSummary::of(&[]).steps, 0);
    }

    #[test]
    fn the_publish_median_leaves_out_the_last_step_which_publishes_nothing() {
        let step = |publish_us| StepTiming {
            publish_us,
            ..StepTiming::default()
        };
        // Three publishes of 300, 400 and 2,000 us, then the run's last step: the median is
        // the middle publish, not the lower middle of four with a 0 among them.
        let summary = TimingSummary::of(&[step(300), step(2_000), step(400), step(0)]);
        assert_eq!(summary.publish_median_ms, 0.4);
    }
}
