//! Rejection-sampling particle filter over a known generative model.
//!
//! After a real step `(a, o)`, particles are drawn uniformly from the current belief, pushed
//! through the model, and kept iff the simulated observation equals `o`, until the target count
//! is reached. The attempts are capped. Fallback when the cap is reached (documented, counted
//! in [`FilterStats::fallback`]): with at least one accepted particle the belief is refilled by
//! resampling the accepted ones; with none, the observation is treated as unexplainable by the
//! model and the unconditioned proposals are kept, so the agent keeps acting instead of
//! stalling (the reference implementation loops forever there).

use rand::Rng;
use robrl_domains::{Action, Pomdp};
use serde::{Deserialize, Serialize};

/// What one belief update did.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FilterStats {
    /// Proposals drawn.
    pub attempts: u64,
    /// Proposals accepted (observation matched).
    pub accepted: u64,
    /// Whether the attempt cap was hit and the fallback used.
    pub fallback: bool,
}

impl FilterStats {
    /// Accepted proposals per attempt.
    pub fn acceptance_rate(&self) -> f64 {
        acceptance_rate(self.accepted, self.attempts)
    }
}

/// `accepted / attempts` of a rejection sampler, 0 before any attempt.
pub fn acceptance_rate(accepted: u64, attempts: u64) -> f64 {
    if attempts == 0 {
        0.0
    } else {
        accepted as f64 / attempts as f64
    }
}

/// Updates `particles` after `(action, obs)`; returns the new particles and statistics.
pub fn rejection_update<P, R>(
    model: &P,
    particles: &[P::State],
    action: Action,
    obs: &P::Obs,
    target: usize,
    max_attempts: u64,
    rng: &mut R,
) -> (Vec<P::State>, FilterStats)
where
    P: Pomdp,
    R: Rng + ?Sized,
{
    assert!(!particles.is_empty(), "a belief has at least one particle");
    let mut accepted = Vec::with_capacity(target);
    let mut proposals = Vec::new();
    let mut stats = FilterStats::default();
    while accepted.len() < target && stats.attempts < max_attempts {
        let particle = &particles[rng.random_range(0..particles.len())];
        let step = model.step(particle, action, rng);
        stats.attempts += 1;
        if step.obs == *obs {
            accepted.push(step.state);
        } else if proposals.len() < target {
            proposals.push(step.state);
        }
    }
    stats.accepted = accepted.len() as u64;
    if accepted.len() < target {
        stats.fallback = true;
        let pool = if accepted.is_empty() {
            proposals
        } else {
            accepted.clone()
        };
        while accepted.len() < target {
            accepted.push(pool[rng.random_range(0..pool.len())].clone());
        }
    }
    (accepted, stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_pcg::Pcg64Mcg;
    use robrl_domains::{FeatureVec, Otd};

    #[test]
    fn filter_keeps_only_consistent_orders() {
        // A belief over the world states of all six orders is not expressible with one Otd
        // model; instead check a single true model: every particle matches exactly.
        let otd = Otd::with_order([0, 2, 1]);
        let mut rng = Pcg64Mcg::seed_from_u64(5);
        let s0 = otd.sample_initial_state(&mut rng);
        let obs = FeatureVec::from_slice(&[0, 1, 0, 0, 0]);
        let (particles, stats) = rejection_update(&otd, &[s0], 0, &obs, 64, 10_000, &mut rng);
        assert_eq!(particles.len(), 64);
        assert_eq!(stats.accepted, 64);
        assert!(!stats.fallback);
        let wrong = FeatureVec::from_slice(&[1, 1, 0, 0, 0]);
        let (fallback, stats) = rejection_update(&otd, &[s0], 0, &wrong, 8, 100, &mut rng);
        assert!(stats.fallback);
        assert_eq!(stats.accepted, 0);
        assert_eq!(stats.attempts, 100);
        assert_eq!(fallback.len(), 8);
    }
}
