//! What a campaign found: per-fault outcomes, their statistics, the comparison with the
//! undisturbed run, the table printed at the end and the figures of `chaos.json`.
//!
//! Guarantees: the table and `chaos.json` are rendered from one [`CampaignReport`], so they
//! always show the same figures; [`CampaignReport::passed`] is true only when the disturbed run
//! completed, was never frozen, left no orphan, its returns equal the reference's bit for bit,
//! and both runs wrote the same final belief digest (a digest missing from either run fails).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::Serialize;

use super::plan::{Fault, FaultKind};

/// Median and maximum of a set of durations.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Stats {
    /// How many were measured.
    pub count: usize,
    /// Median in ms (the mean of the two middle values for an even count).
    pub median_ms: Option<u64>,
    /// Maximum in ms.
    pub max_ms: Option<u64>,
}

impl Stats {
    /// The statistics of `values` (ms).
    pub fn of(values: &[u64]) -> Stats {
        let mut sorted = values.to_vec();
        sorted.sort_unstable();
        let n = sorted.len();
        let median = match n {
            0 => None,
            _ if n % 2 == 1 => Some(sorted[n / 2]),
            _ => Some((sorted[n / 2 - 1] + sorted[n / 2]) / 2),
        };
        Stats {
            count: n,
            median_ms: median,
            max_ms: sorted.last().copied(),
        }
    }

    fn show(&self) -> String {
        match (self.median_ms, self.max_ms) {
            (Some(median), Some(max)) => {
                format!("median {median} ms, max {max} ms ({} measured)", self.count)
            }
            _ => "none measured".to_owned(),
        }
    }
}

/// One process a fault hit.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Victim {
    /// Its actor name.
    pub role: String,
    /// Its pid.
    pub pid: i32,
}

/// What became of one planned fault.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FaultOutcome {
    /// The plan's fault.
    pub planned: Fault,
    /// Journal records when it struck (`None`: it never struck).
    pub struck_at_records: Option<u64>,
    /// Seconds since the disturbed run started.
    pub at_s: f64,
    /// The processes hit.
    pub victims: Vec<Victim>,
    /// First signal to the first new journal record after every victim's role has a new
    /// process (or a hung one was continued).
    pub flow_ms: Option<u64>,
    /// Kill to a new process of every victim's role.
    pub respawn_ms: Option<u64>,
    /// Wall clock of the first signal, nanoseconds since the Unix epoch.
    pub struck_wall_ns: u64,
    /// First signal to the first heartbeat of the replacement of every victim (the
    /// supervisor's `ready` events): the restarted actors subscribed and publishing again.
    pub back_up_ms: Option<u64>,
    /// Hangs: SIGSTOP to the stopped process gone (the supervisor killed it).
    pub detected_ms: Option<u64>,
    /// Hangs: the campaign had to SIGCONT it (the supervisor did not replace it in time).
    pub continued: bool,
}

/// Signals per actor.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct ActorCounts {
    /// Single kills.
    pub kills: u32,
    /// Kills as part of a pair.
    pub pair_kills: u32,
    /// SIGSTOPs.
    pub hangs: u32,
}

/// How the undisturbed run went.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReferenceSummary {
    /// Journaled steps.
    pub steps: u64,
    /// Wall seconds, with the start (and a prior trained on first use).
    pub wall_s: f64,
    /// Seconds from the first journal record to the last.
    pub steps_s: f64,
    /// Median interval between journal records, ms.
    pub median_step_ms: u64,
}

/// The final belief digests the runs wrote (`None`: the run wrote none).
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct DigestCheck {
    /// The reference's.
    pub reference: Option<String>,
    /// The disturbed run's.
    pub chaos: Option<String>,
}

impl DigestCheck {
    /// `matched`, `differ`, or which run has none (`missing from the reference`, `missing from
    /// the disturbed run`, `missing from both runs`): a missing digest is never a match.
    pub fn status(&self) -> &'static str {
        match (&self.reference, &self.chaos) {
            (None, None) => "missing from both runs",
            (None, Some(_)) => "missing from the reference",
            (Some(_), None) => "missing from the disturbed run",
            (Some(a), Some(b)) if a == b => "matched",
            _ => "differ",
        }
    }

    fn ok(&self) -> bool {
        self.status() == "matched"
    }
}

/// A run that stopped making progress.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Frozen {
    /// Journal records when it froze.
    pub records: u64,
    /// Seconds without a new record.
    pub silent_s: u64,
    /// The last fault that struck before, if any.
    pub last_fault: Option<String>,
}

/// Everything a campaign measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CampaignReport {
    /// The `robrl up` arguments both runs shared (domain, truth, episodes, sims).
    pub run: String,
    /// The plan's seed.
    pub seed: u64,
    /// The undisturbed run.
    pub reference: ReferenceSummary,
    /// Every planned fault and what became of it.
    pub faults: Vec<FaultOutcome>,
    /// How recovery is measured ([`RECOVERY_MEASURE`]).
    pub recovery_measure: &'static str,
    /// Kill to data flowing again, over every kill and pair.
    pub recovery: Stats,
    /// Kill to a new process of the role.
    pub respawn: Stats,
    /// Kill to the replacements' first heartbeat (see [`FaultOutcome::back_up_ms`]).
    pub back_up: Stats,
    /// Hangs: SIGSTOP to the supervisor's kill of the stopped process.
    pub hang_detection: Stats,
    /// Hangs: SIGSTOP to data flowing again through the replacement.
    pub hang_recovery: Stats,
    /// Signals per actor.
    pub per_actor: BTreeMap<String, ActorCounts>,
    /// The disturbed `robrl up` exited successfully with a results.json.
    pub completed: bool,
    /// How the disturbed `robrl up` ended (`exit status: 0`, `stopped by the campaign`).
    pub exit: String,
    /// Set when the disturbed run stopped making progress.
    pub frozen: Option<Frozen>,
    /// Actors of the run still alive after `robrl up` exited, killed by the campaign.
    pub orphans_killed: usize,
    /// The reference's returns.
    pub reference_returns: Vec<f64>,
    /// The disturbed run's returns (when it wrote results.json).
    pub chaos_returns: Option<Vec<f64>>,
    /// The final belief digests.
    pub belief_digest: DigestCheck,
}

/// The measure [`CampaignReport::recovery`] uses.
pub const RECOVERY_MEASURE: &str = "first signal of a fault to the first new journal record \
     after a new process of every victim's role is up (data flowing again through the \
     restarted actors); respawn: to the new processes alone";

impl CampaignReport {
    /// The returns of both runs are equal, bit for bit.
    pub fn returns_matched(&self) -> bool {
        self.chaos_returns.as_ref().is_some_and(|chaos| {
            chaos.len() == self.reference_returns.len()
                && chaos
                    .iter()
                    .zip(&self.reference_returns)
                    .all(|(a, b)| a.to_bits() == b.to_bits())
        })
    }

    /// Everything matched.
    pub fn passed(&self) -> bool {
        self.completed
            && self.frozen.is_none()
            && self.orphans_killed == 0
            && self.returns_matched()
            && self.belief_digest.ok()
    }

    /// The figures of `chaos.json`.
    pub fn to_json(&self) -> Result<serde_json::Value, serde_json::Error> {
        let mut json = serde_json::to_value(self)?;
        if let Some(map) = json.as_object_mut() {
            map.insert("returns_matched".into(), self.returns_matched().into());
            map.insert(
                "belief_digest_status".into(),
                self.belief_digest.status().into(),
            );
            map.insert("passed".into(), self.passed().into());
        }
        Ok(json)
    }

    /// The table printed at the end.
    pub fn table(&self) -> String {
        let mut t = String::new();
        let struck = self.faults.iter().filter(|f| f.struck_at_records.is_some());
        let _ = writeln!(
            t,
            "chaos campaign, seed {}: {} of {} planned faults struck ({})",
            self.seed,
            struck.count(),
            self.faults.len(),
            self.run
        );
        let _ = writeln!(
            t,
            "reference: {} steps in {:.1} s from the first record to the last ({:.1} s with the start), median step {} ms",
            self.reference.steps,
            self.reference.steps_s,
            self.reference.wall_s,
            self.reference.median_step_ms
        );
        let _ = writeln!(
            t,
            "{:<12} {:>6} {:>11} {:>6}",
            "actor", "kills", "pair kills", "hangs"
        );
        let mut total = ActorCounts::default();
        for (actor, c) in &self.per_actor {
            let _ = writeln!(
                t,
                "{actor:<12} {:>6} {:>11} {:>6}",
                c.kills, c.pair_kills, c.hangs
            );
            total.kills += c.kills;
            total.pair_kills += c.pair_kills;
            total.hangs += c.hangs;
        }
        let _ = writeln!(
            t,
            "{:<12} {:>6} {:>11} {:>6}",
            "total", total.kills, total.pair_kills, total.hangs
        );
        let _ = writeln!(
            t,
            "recovery (kill to the first journal record after the respawn): {}",
            self.recovery.show()
        );
        let _ = writeln!(
            t,
            "respawn (kill to a new process of the role): {}",
            self.respawn.show()
        );
        let _ = writeln!(
            t,
            "back up (kill to the replacement's first heartbeat: subscribed and publishing): {}",
            self.back_up.show()
        );
        if self
            .faults
            .iter()
            .any(|f| matches!(f.planned.kind, FaultKind::Hang { .. }))
        {
            let continued = self.faults.iter().filter(|f| f.continued).count();
            let _ = writeln!(
                t,
                "hang detection (SIGSTOP to the supervisor's kill): {}; {continued} left stopped until SIGCONT",
                self.hang_detection.show()
            );
            let _ = writeln!(
                t,
                "hang recovery (SIGSTOP to the first journal record after the replacement): {}",
                self.hang_recovery.show()
            );
        }
        let _ = writeln!(t, "run completed: {} ({})", yes(self.completed), self.exit);
        if let Some(frozen) = &self.frozen {
            let _ = writeln!(
                t,
                "FROZEN: no journal record for {} s after {} records (last fault: {})",
                frozen.silent_s,
                frozen.records,
                frozen.last_fault.as_deref().unwrap_or("none")
            );
        }
        if self.orphans_killed > 0 {
            let _ = writeln!(
                t,
                "orphans: {} actor(s) outlived robrl up (killed by the campaign)",
                self.orphans_killed
            );
        }
        let _ = writeln!(
            t,
            "returns: {} (reference {:?}, chaos {})",
            if self.returns_matched() {
                "matched"
            } else {
                "DIFFER"
            },
            self.reference_returns,
            self.chaos_returns
                .as_ref()
                .map_or("none".to_owned(), |r| format!("{r:?}"))
        );
        let shown = |d: &Option<String>| d.as_deref().unwrap_or("none").to_owned();
        let _ = writeln!(
            t,
            "final belief digest: {} (reference {}, chaos {})",
            self.belief_digest.status(),
            shown(&self.belief_digest.reference),
            shown(&self.belief_digest.chaos)
        );
        let _ = writeln!(
            t,
            "verdict: {}",
            if self.passed() {
                "everything matched"
            } else {
                "FAILED"
            }
        );
        t
    }
}

fn yes(b: bool) -> &'static str {
    if b { "yes" } else { "no" }
}

/// Signals per actor of the faults that struck.
pub fn per_actor(faults: &[FaultOutcome], actors: &[String]) -> BTreeMap<String, ActorCounts> {
    let mut counts: BTreeMap<String, ActorCounts> = actors
        .iter()
        .map(|a| (a.clone(), ActorCounts::default()))
        .collect();
    for fault in faults {
        for victim in &fault.victims {
            let c = counts.entry(victim.role.clone()).or_default();
            match fault.planned.kind {
                FaultKind::Kill { .. } => c.kills += 1,
                FaultKind::Pair { .. } => c.pair_kills += 1,
                FaultKind::Hang { .. } => c.hangs += 1,
            }
        }
    }
    counts
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chaos::plan::Moment;

    #[test]
    fn stats_give_median_and_max() {
        assert_eq!(Stats::of(&[]), Stats::default());
        let odd = Stats::of(&[30, 10, 20]);
        assert_eq!(
            (odd.count, odd.median_ms, odd.max_ms),
            (3, Some(20), Some(30))
        );
        let even = Stats::of(&[400, 100, 200, 300]);
        assert_eq!((even.median_ms, even.max_ms), (Some(250), Some(400)));
        assert_eq!(Stats::of(&[7]).median_ms, Some(7));
    }

    fn outcome(kind: FaultKind, roles: &[&str]) -> FaultOutcome {
        FaultOutcome {
            planned: Fault {
                step: 3,
                moment: Moment::AfterJournal,
                kind,
            },
            struck_at_records: Some(3),
            at_s: 1.0,
            victims: roles
                .iter()
                .map(|r| Victim {
                    role: (*r).to_owned(),
                    pid: 1,
                })
                .collect(),
            flow_ms: Some(100),
            respawn_ms: Some(50),
            struck_wall_ns: 0,
            back_up_ms: Some(60),
            detected_ms: None,
            continued: false,
        }
    }

    fn report() -> CampaignReport {
        let actors = ["learner", "planner", "perception"].map(String::from);
        let faults = vec![
            outcome(
                FaultKind::Kill {
                    actor: "learner".into(),
                },
                &["learner"],
            ),
            outcome(
                FaultKind::Pair {
                    first: "learner".into(),
                    second: "perception".into(),
                    gap_ms: 5,
                },
                &["learner", "perception"],
            ),
            outcome(
                FaultKind::Hang {
                    actor: "planner".into(),
                },
                &["planner"],
            ),
        ];
        CampaignReport {
            run: "otd".into(),
            seed: 1,
            reference: ReferenceSummary {
                steps: 40,
                wall_s: 3.0,
                steps_s: 2.5,
                median_step_ms: 70,
            },
            per_actor: per_actor(&faults, &actors),
            faults,
            recovery_measure: RECOVERY_MEASURE,
            back_up: Stats::of(&[60]),
            recovery: Stats::of(&[100, 100]),
            respawn: Stats::of(&[50, 50]),
            hang_detection: Stats::of(&[]),
            hang_recovery: Stats::of(&[]),
            completed: true,
            exit: "exit status: 0".into(),
            frozen: None,
            orphans_killed: 0,
            reference_returns: vec![1.5, -2.0],
            chaos_returns: Some(vec![1.5, -2.0]),
            belief_digest: DigestCheck {
                reference: Some("00000000000000a1".into()),
                chaos: Some("00000000000000a1".into()),
            },
        }
    }

    #[test]
    fn signals_are_counted_per_actor() {
        let r = report();
        assert_eq!(
            r.per_actor["learner"],
            ActorCounts {
                kills: 1,
                pair_kills: 1,
                hangs: 0
            }
        );
        assert_eq!(r.per_actor["perception"].pair_kills, 1);
        assert_eq!(r.per_actor["planner"].hangs, 1);
    }

    #[test]
    fn only_a_complete_matching_run_passes() {
        let ok = report();
        assert!(ok.passed());
        let json = ok.to_json().expect("JSON");
        assert_eq!(json["passed"], true);
        assert_eq!(json["belief_digest_status"], "matched");
        assert_eq!(json["recovery"]["median_ms"], 100);
        assert!(ok.table().contains("verdict: everything matched"));
        let mut differ = report();
        differ.chaos_returns = Some(vec![1.5, -2.000_000_1]);
        assert!(!differ.passed());
        assert!(differ.table().contains("returns: DIFFER"));
        let mut frozen = report();
        frozen.frozen = Some(Frozen {
            records: 12,
            silent_s: 120,
            last_fault: Some("pair learner+perception (5 ms)".into()),
        });
        assert!(!frozen.passed());
        assert!(frozen.table().contains("FROZEN"));
        let mut digest = report();
        digest.belief_digest.chaos = Some("1".into());
        assert_eq!(digest.belief_digest.status(), "differ");
        assert!(!digest.passed());
        digest.belief_digest.reference = Some("1".into());
        assert!(digest.passed());
        for (reference, chaos, status) in [
            (None, Some("1"), "missing from the reference"),
            (Some("1"), None, "missing from the disturbed run"),
            (None, None, "missing from both runs"),
        ] {
            digest.belief_digest = DigestCheck {
                reference: reference.map(Into::into),
                chaos: chaos.map(Into::into),
            };
            assert_eq!(digest.belief_digest.status(), status);
            assert!(!digest.passed(), "{status} is not a match");
        }
        let mut missing = report();
        missing.chaos_returns = None;
        assert!(!missing.returns_matched());
        let mut orphans = report();
        orphans.orphans_killed = 2;
        assert!(!orphans.passed());
    }
}
