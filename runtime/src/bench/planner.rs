//! The planner section: POMCP simulations per second on the true OTD and STD simulators, from
//! the initial state.
//!
//! Guarantees: each search is seeded by its index (`rng_for(k, 0, 0, Plan)`) and stops at its
//! simulation budget, so the work measured is the same from run to run; only the time varies.

use std::time::Instant;

use robrl_actors::clock::MonotonicClock;
use robrl_actors::planner::{Pomcp, PomcpConfig};
use robrl_actors::seed::{Purpose, rng_for};
use robrl_domains::{FactoredPomdp, FeatureVec, Otd, Speedy};

use super::{Figures, fields};

/// POMCP simulations per second on `domain`'s true simulator: `searches` searches of `sims`
/// simulations each from one initial state.
pub fn true_model_sims_per_s<D: FactoredPomdp>(domain: &D, sims: u64, searches: u64) -> f64 {
    let mut tree = Pomcp::<FeatureVec>::new();
    let config = PomcpConfig::with_simulations(sims, 112.0);
    let clock = MonotonicClock::start();
    let s0 = domain.sample_initial_state(&mut rng_for(0, 0, 0, Purpose::World));
    let started = Instant::now();
    let mut total = 0;
    for k in 0..searches {
        let mut rng = rng_for(k, 0, 0, Purpose::Plan);
        let plan = tree.search(
            domain,
            |_: &mut rand_pcg::Pcg64Mcg| s0.clone(),
            domain.horizon(),
            &config,
            &clock,
            &mut rng,
        );
        total += plan.stats.simulations;
        std::hint::black_box(plan.action);
    }
    total as f64 / started.elapsed().as_secs_f64()
}

/// The planner figures: OTD order (0, 1, 2) and STD speeds (10, 20).
pub fn figures(sims: u64, searches: u64) -> Figures {
    let mut figures = Figures::default();
    let otd = Otd::with_order([0, 1, 2]);
    figures.number(
        fields::OTD_TRUE_SIMS_PER_S,
        true_model_sims_per_s(&otd, sims, searches),
    );
    if let Ok(std) = Speedy::new(&[10, 20]) {
        figures.number(
            fields::STD_TRUE_SIMS_PER_S,
            true_model_sims_per_s(&std, sims, searches),
        );
    }
    figures
}
