//! The fault plan of a campaign: which faults hit which actors at which moment of the run.
//!
//! Guarantees: [`Plan::draw`] is a pure function of its [`PlanSpec`] (the seed, the fault
//! counts, the run's actors and its number of journaled steps): the same seed gives the same
//! plan on every machine (a `Pcg64` seeded by the seed, draws in a fixed order). Moments are
//! given in the run's own progress (a journaled step, plus a fraction of a step), never in wall
//! time, so a plan means the same on a fast and on a slow machine. Kills are spread over the
//! run (one per equal stretch of steps), hangs likewise; the faults are sorted by step.

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use serde::Serialize;

/// What a plan is drawn from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PlanSpec {
    /// The seed (`--seed`).
    pub seed: u64,
    /// Kill events (`--kills`); with `pairs`, some of them kill two actors.
    pub kills: u32,
    /// SIGSTOP events (`--hangs`).
    pub hangs: u32,
    /// Some kill events are pairs (`--pairs`).
    pub pairs: bool,
    /// The run's actors, by name, in start order.
    pub actors: Vec<String>,
    /// Steps the undisturbed run journaled.
    pub steps: u64,
}

/// When, within its step, a fault strikes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case", tag = "at")]
pub enum Moment {
    /// As soon as the step's record is seen in the journal.
    AfterJournal,
    /// `permille` thousandths of a (reference) step interval after the record was seen.
    MidStep {
        /// Thousandths of the reference run's median step interval.
        permille: u32,
    },
}

/// What a fault does.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum FaultKind {
    /// SIGKILL of one actor.
    Kill {
        /// The actor.
        actor: String,
    },
    /// SIGKILL of `first`, then of `second` `gap_ms` later.
    Pair {
        /// Killed first.
        first: String,
        /// Killed `gap_ms` later.
        second: String,
        /// Milliseconds between the two kills.
        gap_ms: u64,
    },
    /// SIGSTOP of one actor, SIGCONT after the hang time if it is still there.
    Hang {
        /// The actor.
        actor: String,
    },
}

impl FaultKind {
    /// The actors the fault hits, in order.
    pub fn victims(&self) -> Vec<&str> {
        match self {
            FaultKind::Kill { actor } | FaultKind::Hang { actor } => vec![actor],
            FaultKind::Pair { first, second, .. } => vec![first, second],
        }
    }

    /// A short label: `kill learner`, `pair learner+perception (5 ms)`, `hang planner`.
    pub fn label(&self) -> String {
        match self {
            FaultKind::Kill { actor } => format!("kill {actor}"),
            FaultKind::Pair {
                first,
                second,
                gap_ms,
            } => format!("pair {first}+{second} ({gap_ms} ms)"),
            FaultKind::Hang { actor } => format!("hang {actor}"),
        }
    }
}

/// One planned fault.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Fault {
    /// The journal holds this many records when the fault becomes due.
    pub step: u64,
    /// Where in that step.
    pub moment: Moment,
    /// What happens.
    #[serde(flatten)]
    pub kind: FaultKind,
}

/// A campaign's faults, sorted by step.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Plan {
    /// The faults, in the order they strike.
    pub faults: Vec<Fault>,
}

/// The pair the issue found freezing the run: the learner, then perception a few ms later.
const NASTY_PAIR: (&str, &str) = ("learner", "perception");

impl Plan {
    /// Draws the plan of `spec`.
    pub fn draw(spec: &PlanSpec) -> Plan {
        let mut rng = Pcg64::seed_from_u64(spec.seed);
        let mut faults = Vec::new();
        if spec.actors.is_empty() {
            return Plan { faults };
        }
        for slot in 0..spec.kills {
            let step = spread(&mut rng, slot, spec.kills, spec.steps);
            let moment = moment(&mut rng);
            let kind = if spec.pairs && spec.actors.len() >= 2 && rng.random_ratio(1, 3) {
                pair(&mut rng, &spec.actors)
            } else {
                FaultKind::Kill {
                    actor: pick(&mut rng, &spec.actors).to_owned(),
                }
            };
            faults.push(Fault { step, moment, kind });
        }
        for slot in 0..spec.hangs {
            let step = spread(&mut rng, slot, spec.hangs, spec.steps);
            let moment = moment(&mut rng);
            let actor = pick(&mut rng, &spec.actors).to_owned();
            faults.push(Fault {
                step,
                moment,
                kind: FaultKind::Hang { actor },
            });
        }
        // Stable: faults of one step keep their drawing order after the earlier moments.
        faults.sort_by_key(|f| {
            (
                f.step,
                match f.moment {
                    Moment::AfterJournal => 0,
                    Moment::MidStep { permille } => permille,
                },
            )
        });
        Plan { faults }
    }
}

/// A step in the `slot`-th of `slots` equal stretches of `1..steps` (1 when the run is shorter).
fn spread(rng: &mut Pcg64, slot: u32, slots: u32, steps: u64) -> u64 {
    let span = steps.saturating_sub(1).max(1);
    let lo = 1 + span * u64::from(slot) / u64::from(slots);
    let hi = (1 + span * (u64::from(slot) + 1) / u64::from(slots)).max(lo + 1);
    rng.random_range(lo..hi)
}

fn moment(rng: &mut Pcg64) -> Moment {
    if rng.random_bool(0.5) {
        Moment::AfterJournal
    } else {
        Moment::MidStep {
            permille: rng.random_range(50..=950),
        }
    }
}

fn pick<'a>(rng: &mut Pcg64, actors: &'a [String]) -> &'a str {
    &actors[rng.random_range(0..actors.len())]
}

/// Half of the pairs are the learner and perception (when both run), the others two distinct
/// actors; the gap is 0..=10 ms.
fn pair(rng: &mut Pcg64, actors: &[String]) -> FaultKind {
    let has = |name: &str| actors.iter().any(|a| a == name);
    let nasty = has(NASTY_PAIR.0) && has(NASTY_PAIR.1) && rng.random_bool(0.5);
    let (first, second) = if nasty {
        (NASTY_PAIR.0.to_owned(), NASTY_PAIR.1.to_owned())
    } else {
        let first = rng.random_range(0..actors.len());
        let mut second = rng.random_range(0..actors.len() - 1);
        if second >= first {
            second += 1;
        }
        (actors[first].clone(), actors[second].clone())
    };
    FaultKind::Pair {
        first,
        second,
        gap_ms: rng.random_range(0..=10),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(seed: u64) -> PlanSpec {
        PlanSpec {
            seed,
            kills: 20,
            hangs: 2,
            pairs: true,
            actors: ["world", "perception", "controller", "planner", "learner"]
                .map(String::from)
                .to_vec(),
            steps: 100,
        }
    }

    #[test]
    fn the_plan_is_a_function_of_the_seed() {
        assert_eq!(Plan::draw(&spec(1)), Plan::draw(&spec(1)));
        assert_ne!(Plan::draw(&spec(1)), Plan::draw(&spec(2)));
    }

    #[test]
    fn a_plan_holds_the_asked_faults_in_step_order_within_the_run() {
        for seed in 0..50 {
            let plan = Plan::draw(&spec(seed));
            assert_eq!(plan.faults.len(), 22);
            let hangs = plan
                .faults
                .iter()
                .filter(|f| matches!(f.kind, FaultKind::Hang { .. }))
                .count();
            assert_eq!(hangs, 2);
            assert!(plan.faults.windows(2).all(|w| w[0].step <= w[1].step));
            assert!(plan.faults.iter().all(|f| (1..100).contains(&f.step)));
            for fault in &plan.faults {
                if let FaultKind::Pair {
                    first,
                    second,
                    gap_ms,
                } = &fault.kind
                {
                    assert_ne!(first, second);
                    assert!(*gap_ms <= 10);
                }
                if let Moment::MidStep { permille } = fault.moment {
                    assert!((50..=950).contains(&permille));
                }
            }
        }
    }

    #[test]
    fn kills_are_spread_over_the_run() {
        let plan = Plan::draw(&PlanSpec {
            pairs: false,
            hangs: 0,
            kills: 4,
            ..spec(7)
        });
        let steps: Vec<u64> = plan.faults.iter().map(|f| f.step).collect();
        // One kill per quarter of steps 1..100.
        for (i, step) in steps.iter().enumerate() {
            let lo = 1 + 99 * i as u64 / 4;
            assert!((lo..lo + 25).contains(step), "{steps:?}");
        }
        assert!(
            plan.faults
                .iter()
                .all(|f| matches!(f.kind, FaultKind::Kill { .. }))
        );
    }

    #[test]
    fn pairs_include_the_learner_and_perception_and_short_runs_still_plan() {
        let nasty = (0..20).any(|seed| {
            Plan::draw(&spec(seed)).faults.iter().any(|f| {
                matches!(&f.kind, FaultKind::Pair { first, second, .. }
                    if first == "learner" && second == "perception")
            })
        });
        assert!(nasty);
        let short = Plan::draw(&PlanSpec {
            steps: 1,
            ..spec(3)
        });
        assert!(short.faults.iter().all(|f| f.step == 1));
        let none = Plan::draw(&PlanSpec {
            actors: Vec::new(),
            ..spec(3)
        });
        assert!(none.faults.is_empty());
    }
}
