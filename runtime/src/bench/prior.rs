//! The prior section: training every member of the factored OTD prior ensemble (one per prior
//! hypothesis, six for three tools) with the bench's training settings on every thread, timed
//! as a whole.
//!
//! Guarantees: the ensemble is trained in memory by the same [`train_ensemble`] as `robrl
//! prior` and `robrl up`, and never written to the cache (the cache keeps what the experiments
//! trained); the figure is the wall time of the whole ensemble.

use std::time::Instant;

use robrl_actors::learner::Variant;
use robrl_actors::learner::prior::train_ensemble;
use robrl_domains::{FactoredPomdp, Otd};

use super::{BenchError, BenchSettings, Figures, Progress, fields};
use crate::domain::World;

/// The prior training figures.
pub fn figures(settings: &BenchSettings, progress: Progress<'_>) -> Result<Figures, BenchError> {
    let otd = Otd::with_order([0, 1, 2]);
    let members = otd.prior_hypotheses().len();
    progress(&format!(
        "bench: prior: training {members} OTD members ({} epochs, {} samples) on {} threads",
        settings.training.epochs, settings.training.samples, settings.threads
    ));
    let params = World::Otd(otd.clone()).prior_params();
    let started = Instant::now();
    let ensemble = train_ensemble(
        &otd,
        Variant::Factored,
        &settings.training,
        params,
        settings.threads,
        &|| {},
    )?;
    let seconds = started.elapsed().as_secs_f64();
    std::hint::black_box(&ensemble);
    let mut figures = Figures::default();
    figures.number(fields::PRIOR_OTD_6_MEMBERS_S, seconds);
    figures.set(fields::PRIOR_OTD_MEMBERS, members as u64);
    figures.set(fields::PRIOR_THREADS, settings.threads as u64);
    Ok(figures)
}
