//! `robrl bench`: throughput of the cores, printed as a table (figures, not tests).

use std::time::Instant;

use rand::Rng;
use robrl_actors::clock::MonotonicClock;
use robrl_actors::planner::{Pomcp, PomcpConfig};
use robrl_actors::seed::{Purpose, rng_for};
use robrl_domains::{FactoredPomdp, FeatureVec, Otd, Speedy};

/// One measured line.
#[derive(Debug, Clone)]
pub struct Figure {
    /// What was measured.
    pub name: String,
    /// The value.
    pub value: f64,
    /// Its unit.
    pub unit: &'static str,
}

/// POMCP simulations per second with the true simulator, from the initial state.
pub fn planner_throughput<D: FactoredPomdp>(domain: &D, sims: u64, searches: u64) -> Figure {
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
        // Keep the optimiser from discarding the search.
        std::hint::black_box(plan.action + rng.random_range(0..1));
    }
    Figure {
        name: format!("POMCP true model, {} ({sims} sims/search)", domain.name()),
        value: total as f64 / started.elapsed().as_secs_f64(),
        unit: "sims/s",
    }
}

/// The planner figures on OTD and STD.
pub fn planner_figures(sims: u64, searches: u64) -> Vec<Figure> {
    vec![
        planner_throughput(&Otd::with_order([0, 1, 2]), sims, searches),
        planner_throughput(
            &Speedy::new(&[10, 20]).expect("valid speeds"),
            sims,
            searches,
        ),
    ]
}

/// Renders figures as an aligned table.
pub fn render(figures: &[Figure]) -> String {
    let width = figures.iter().map(|f| f.name.len()).max().unwrap_or(0);
    figures
        .iter()
        .map(|f| format!("{:<width$}  {:>14.1} {}\n", f.name, f.value, f.unit))
        .collect()
}
