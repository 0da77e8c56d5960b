//! The run's problem: which domain ([`DomainKind`]) and its true instance ([`World`]), shared by
//! the robot config, the command line and the experiments.
//!
//! Guarantees:
//! - a [`World`] only exists for valid parameters: it is built by [`WorldParams::check`] (or the
//!   `build`/`with_*` steps it is made of), whose [`WorldError`] says which parameter is wrong;
//! - [`DomainKind`] has one parse (`FromStr`), used by the command line and the config loader;
//! - this module imports neither the config nor the experiments (both import it).

use std::str::FromStr;

use robrl_domains::{DomainError, Otd, SimulatedDomain, Speedy};

use crate::names::{UnknownName, parse_name};

/// Which domain a run or an experiment is on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DomainKind {
    /// Ordered-Tools-Delivery.
    Otd,
    /// Speedy-Tools-Delivery.
    Std,
}

impl DomainKind {
    /// Every domain.
    pub const ALL: [DomainKind; 2] = [DomainKind::Otd, DomainKind::Std];

    /// Name as on the command line and in the config.
    pub fn name(self) -> &'static str {
        match self {
            Self::Otd => "otd",
            Self::Std => "std",
        }
    }

    /// The default truth of the domain.
    pub fn default_truth(self) -> Vec<u32> {
        match self {
            Self::Otd => vec![0, 1, 2],
            Self::Std => vec![10, 20],
        }
    }

    /// Random-policy transitions per prior member: STD's later stages are rare under a random
    /// policy, and with 3000 the nets invent deliveries there (README, "Prior data size").
    pub fn default_prior_samples(self) -> usize {
        match self {
            Self::Otd => 3000,
            Self::Std => 10_000,
        }
    }

    /// The exploration constant chosen for the domain (see the README's sweep).
    pub fn default_exploration(self) -> f64 {
        match self {
            Self::Otd => 300.0,
            Self::Std => 500.0,
        }
    }
}

impl FromStr for DomainKind {
    type Err = UnknownName;

    /// `otd` or `std`.
    fn from_str(text: &str) -> Result<Self, UnknownName> {
        parse_name("domain", &Self::ALL, Self::name, text)
    }
}

/// The prior-header parameter that marks a prior trained with the humans' clocks.
pub const HUMAN_CLOCKS_PARAM: &str = "human_clocks";

/// Why a world cannot be built; each variant is about one parameter.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum WorldError {
    /// The truth is not one of the domain (not a permutation, not two speeds of the speed set).
    #[error(transparent)]
    Truth(DomainError),
    /// The observation accuracy is not a probability.
    #[error(transparent)]
    PCorrect(DomainError),
    /// An observation accuracy below 1 on a domain without noisy observations.
    #[error("only the otd domain has an imperfect observation variant")]
    NoImperfectObservations,
    /// The OTD stage duration is out of range.
    #[error(transparent)]
    StageDuration(DomainError),
    /// A stage duration on a domain whose humans' speeds are its truth.
    #[error("only the otd domain has a stage duration (std's speeds are its truth)")]
    NoStageDuration,
}

/// The unchecked parameters of a world.
#[derive(Clone, Debug, PartialEq)]
pub struct WorldParams {
    /// The domain.
    pub domain: DomainKind,
    /// The hidden truth; `None`: the domain's default.
    pub truth: Option<Vec<u32>>,
    /// Probability that the basket is observed correctly (1: always; below 1 only for otd).
    pub p_correct: f64,
    /// Whether the state carries the humans' clocks (a deviation from docs/spec.md, both
    /// domains).
    pub human_clocks: bool,
    /// The OTD human's stage duration (otd only); `None`: docs/spec.md's 15. A world setting
    /// only: a prior's hypotheses keep 15.
    pub stage_duration: Option<u32>,
}

impl WorldParams {
    /// The default world of `domain`: its default truth, exact observations, no clocks.
    pub fn new(domain: DomainKind) -> Self {
        Self {
            domain,
            truth: None,
            p_correct: 1.0,
            human_clocks: false,
            stage_duration: None,
        }
    }

    /// The world, with the truth it was built from (the default filled in).
    pub fn check(&self) -> Result<(World, Vec<u32>), WorldError> {
        let truth = self
            .truth
            .clone()
            .unwrap_or_else(|| self.domain.default_truth());
        let world = World::build(self.domain, &truth)?
            .with_p_correct(self.p_correct)?
            .with_human_clocks(self.human_clocks)?
            .with_stage_duration(self.stage_duration)?;
        Ok((world, truth))
    }
}

/// The true domain instance of a run or an experiment.
#[derive(Clone, Debug, PartialEq)]
pub enum World {
    /// OTD with its true order.
    Otd(Otd),
    /// STD with its true speeds.
    Std(Speedy),
}

impl World {
    /// The true domain of `domain` with `truth`.
    pub fn build(domain: DomainKind, truth: &[u32]) -> Result<Self, WorldError> {
        match domain {
            DomainKind::Otd => Otd::new(truth).map(World::Otd),
            DomainKind::Std => Speedy::new(truth).map(World::Std),
        }
        .map_err(WorldError::Truth)
    }

    /// The same world with basket observations correct with probability `p_correct` (OTD
    /// only; 1 leaves any world as it is).
    pub fn with_p_correct(self, p_correct: f64) -> Result<Self, WorldError> {
        match self {
            World::Otd(otd) => otd
                .with_p_correct(p_correct)
                .map(World::Otd)
                .map_err(WorldError::PCorrect),
            World::Std(_) if p_correct == 1.0 => Ok(self),
            World::Std(_) => Err(WorldError::NoImperfectObservations),
        }
    }

    /// The same world with the humans' clocks in the state (a deviation from docs/spec.md
    /// sections 2 and 3); `on = false` leaves it as it is.
    pub fn with_human_clocks(self, on: bool) -> Result<Self, WorldError> {
        Ok(match self {
            _ if !on => self,
            World::Otd(otd) => World::Otd(otd.with_human_clocks()),
            World::Std(speedy) => World::Std(speedy.with_human_clocks()),
        })
    }

    /// The same world with the OTD human's stage duration `duration` (OTD only; `None` leaves
    /// any world as it is).
    pub fn with_stage_duration(self, duration: Option<u32>) -> Result<Self, WorldError> {
        match (self, duration) {
            (world, None) => Ok(world),
            (World::Otd(otd), Some(d)) => otd
                .with_stage_duration(d)
                .map(World::Otd)
                .map_err(WorldError::StageDuration),
            (World::Std(_), Some(_)) => Err(WorldError::NoStageDuration),
        }
    }

    /// The OTD human's stage duration (`None` for STD, whose speeds are its truth).
    pub fn stage_duration(&self) -> Option<u32> {
        match self {
            World::Otd(otd) => Some(otd.stage_duration()),
            World::Std(_) => None,
        }
    }

    /// The kind of this world's domain.
    pub fn kind(&self) -> DomainKind {
        match self {
            World::Otd(_) => DomainKind::Otd,
            World::Std(_) => DomainKind::Std,
        }
    }

    /// Number of tool kinds of the domain.
    pub fn n_tools(&self) -> usize {
        match self {
            World::Otd(otd) => otd.workspace().n_tools,
            World::Std(std) => std.workspace().n_tools,
        }
    }

    /// Whether the state carries the humans' clocks.
    pub fn human_clocks(&self) -> bool {
        match self {
            World::Otd(otd) => otd.has_human_clocks(),
            World::Std(speedy) => speedy.has_human_clocks(),
        }
    }

    /// Probability that the basket is observed correctly (1 for STD, which has no noise).
    pub fn p_correct(&self) -> f64 {
        match self {
            World::Otd(otd) => otd.p_correct(),
            World::Std(_) => 1.0,
        }
    }

    /// Domain parameters a prior's training data depends on (recorded in its header).
    pub fn prior_params(&self) -> Vec<(String, String)> {
        let mut params: Vec<(String, String)> = match self {
            World::Otd(otd) => vec![
                ("n_tools".into(), otd.n_tools().to_string()),
                ("p_correct".into(), self.p_correct().to_string()),
            ],
            World::Std(_) => vec![(
                "speeds".into(),
                format!("{:?}", robrl_domains::speedy::SPEEDS),
            )],
        };
        if self.human_clocks() {
            params.push((HUMAN_CLOCKS_PARAM.into(), "true".into()));
        }
        params
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn domains_parse_by_name_only() {
        for kind in DomainKind::ALL {
            assert_eq!(kind.name().parse(), Ok(kind));
        }
        let e = "xtd".parse::<DomainKind>().unwrap_err();
        assert_eq!(e.to_string(), "unknown domain 'xtd' (expected otd or std)");
    }

    #[test]
    fn each_bad_parameter_has_its_own_error() {
        let otd = WorldParams::new(DomainKind::Otd);
        let (world, truth) = otd.check().expect("the default");
        assert_eq!((world.kind(), truth), (DomainKind::Otd, vec![0, 1, 2]));
        let bad_truth = WorldParams {
            truth: Some(vec![0, 0, 1]),
            ..otd.clone()
        };
        assert!(matches!(bad_truth.check(), Err(WorldError::Truth(_))));
        let bad_p = WorldParams {
            p_correct: 1.5,
            ..otd.clone()
        };
        assert!(matches!(bad_p.check(), Err(WorldError::PCorrect(_))));
        let clocks = WorldParams {
            human_clocks: true,
            ..otd.clone()
        };
        let (clocked_otd, _) = clocks.check().expect("otd has a clock too");
        assert!(clocked_otd.human_clocks());
        assert_ne!(
            clocked_otd.prior_params(),
            otd.check().expect("the default").0.prior_params(),
            "a clocked prior is another prior"
        );
        let std = WorldParams {
            p_correct: 0.9,
            ..WorldParams::new(DomainKind::Std)
        };
        assert_eq!(std.check(), Err(WorldError::NoImperfectObservations));
        let clocked = WorldParams {
            human_clocks: true,
            ..WorldParams::new(DomainKind::Std)
        };
        assert!(clocked.check().expect("std has clocks").0.human_clocks());
    }

    #[test]
    fn a_stage_duration_is_an_otd_world_setting_only() {
        let slow = WorldParams {
            stage_duration: Some(25),
            ..WorldParams::new(DomainKind::Otd)
        };
        let (world, _) = slow.check().expect("in range");
        assert_eq!(world.stage_duration(), Some(25));
        assert_eq!(
            world.prior_params(),
            WorldParams::new(DomainKind::Otd)
                .check()
                .expect("default")
                .0
                .prior_params(),
            "the prior's cache key ignores the world's duration"
        );
        let zero = WorldParams {
            stage_duration: Some(0),
            ..slow.clone()
        };
        assert!(matches!(zero.check(), Err(WorldError::StageDuration(_))));
        let std = WorldParams {
            stage_duration: Some(25),
            ..WorldParams::new(DomainKind::Std)
        };
        assert_eq!(std.check(), Err(WorldError::NoStageDuration));
    }
}
