//! The planners an experiment or the runtime can run, by name: the paper's POMCP and robrl's
//! guided POMCP (docs/planning.md says why and what each scores).
//!
//! Guarantees: [`PlannerKind::Paper`] is the paper's planner exactly (uniform rollouts, a new
//! tree per step), so a run with it draws what every run drew before the other planners
//! existed; a name that is not a planner is refused with a one-line error naming the planners.

use std::str::FromStr;
use std::time::Duration;

use super::pomcp::{PomcpConfig, Rollout};

/// A planner, as `--planner` and the config key `planner.kind` name it.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum PlannerKind {
    /// docs/spec.md section 4: uniformly random rollouts, the tree rebuilt every step.
    Paper,
    /// The domain's rollout policy ([`Rollout::Domain`]) and the subtree of the executed
    /// action and the real observation kept for the next step.
    #[default]
    Guided,
}

impl PlannerKind {
    /// Every planner, in the order of the help text.
    pub const ALL: [PlannerKind; 2] = [PlannerKind::Paper, PlannerKind::Guided];

    /// The name on the command line and in the config.
    pub fn name(self) -> &'static str {
        match self {
            PlannerKind::Paper => "paper",
            PlannerKind::Guided => "guided",
        }
    }

    /// The search settings of this planner with the given exploration and budget.
    pub fn config(
        self,
        exploration: f64,
        max_simulations: Option<u64>,
        deadline: Option<Duration>,
    ) -> PomcpConfig {
        let (rollout, keep_subtree) = match self {
            PlannerKind::Paper => (Rollout::Uniform, false),
            PlannerKind::Guided => (Rollout::Domain, true),
        };
        PomcpConfig {
            exploration,
            max_simulations,
            deadline,
            rollout,
            keep_subtree,
        }
    }
}

impl std::fmt::Display for PlannerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is not a planner.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown planner {0:?} (expected one of: paper, guided)")]
pub struct UnknownPlanner(pub String);

impl FromStr for PlannerKind {
    type Err = UnknownPlanner;

    fn from_str(name: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|kind| kind.name() == name)
            .ok_or_else(|| UnknownPlanner(name.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn planners_parse_by_name_and_the_paper_one_is_the_papers() {
        for kind in PlannerKind::ALL {
            assert_eq!(kind.name().parse(), Ok(kind));
        }
        assert_eq!(
            "fast".parse::<PlannerKind>().unwrap_err().to_string(),
            "unknown planner \"fast\" (expected one of: paper, guided)"
        );
        let paper = PlannerKind::Paper.config(500.0, Some(1024), None);
        assert_eq!(paper, PomcpConfig::with_simulations(1024, 500.0));
        let guided = PlannerKind::Guided.config(500.0, Some(1024), None);
        assert_eq!(
            (guided.rollout, guided.keep_subtree),
            (Rollout::Domain, true)
        );
    }
}
