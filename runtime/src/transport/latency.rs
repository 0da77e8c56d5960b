//! How to measure the hand-off latency of a transport later (not now: tests never assert
//! timings, and figures belong in `robrl bench`).
//!
//! Method, as measured in the shared iceoryx2 notes: two endpoints (two processes for iceoryx2,
//! two threads in-process) ping-pong a small control message, e.g. a
//! [`crate::wire::PlanRequest`] answered by an [`crate::wire::ActionMsg`] with the same `step`;
//! the initiator takes `Instant::now()` before [`super::Transport::send`] and after its
//! [`super::Transport::wait`] returns with the answer received. Only one clock is read, so no
//! cross-process clock agreement is needed; half the round trip is the one-way hand-off
//! (publish, notify, wake, receive). Event-driven waits only: busy-polling looks faster when the
//! machine is idle and is 1000x slower under contention on 2 cores. For the belief, time
//! `publish_belief` + `receive_belief` + `view` separately for the hand-off (constant) and the
//! layout and digest (linear in the arena). Report medians and tails with [`summarize`].

/// Median, 90th percentile and maximum of a set of latencies.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LatencySummary {
    /// Samples summarised.
    pub samples: usize,
    /// Median (the lower middle for an even count), nanoseconds.
    pub median_ns: u64,
    /// 90th percentile (nearest rank), nanoseconds.
    pub p90_ns: u64,
    /// Maximum, nanoseconds.
    pub max_ns: u64,
}

/// Summarises round trips, halved to one-way hand-offs; `None` for no samples. Sorts in place.
pub fn summarize(round_trips_ns: &mut [u64]) -> Option<LatencySummary> {
    round_trips_ns.sort_unstable();
    let n = round_trips_ns.len();
    let at = |rank: usize| round_trips_ns[rank.min(n - 1)] / 2;
    (n > 0).then(|| LatencySummary {
        samples: n,
        median_ns: at((n - 1) / 2),
        p90_ns: at((n * 9).div_ceil(10).saturating_sub(1)),
        max_ns: at(n - 1),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_halves_round_trips() {
        assert_eq!(summarize(&mut []), None);
        let mut v: Vec<u64> = (1..=10).rev().map(|x| x * 20).collect();
        let s = summarize(&mut v).expect("samples");
        assert_eq!(
            s,
            LatencySummary {
                samples: 10,
                median_ns: 50,
                p90_ns: 90,
                max_ns: 100
            }
        );
    }
}
