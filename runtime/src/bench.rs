//! `robrl bench`: throughput of the cores, printed as a table (figures, not tests).

use std::time::Instant;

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
        std::hint::black_box(plan.action);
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

/// Learner figures on the factored OTD model: network passes, the belief update at `P`,
/// POMCP on the Bayes-adaptive model, prior training time per parameter set, memory per
/// particle. Trains one prior member with `training` for the timing, and uses `prior` (any
/// ensemble of the factored OTD variant) for the belief and the planner.
pub fn learner_figures(
    training: &robrl_actors::learner::prior::PriorTraining,
    prior: &robrl_actors::learner::prior::PriorEnsemble,
    particles: usize,
    sims: u64,
) -> Vec<Figure> {
    use robrl_actors::learner::mlp::Scratch;
    use robrl_actors::learner::prior::train_member;
    use robrl_actors::learner::{BaModel, Belief, BeliefSettings, NetSpec, Variant};

    let otd = Otd::with_order([0, 1, 2]);
    let spec = NetSpec::new(&otd, Variant::Factored);
    let model = BaModel::new(otd.clone(), spec.clone(), prior.particles());
    let nets = &prior.members[0].nets;
    let mut rng = rng_for(0, 0, 0, Purpose::Plan);
    let mut figures = Vec::new();

    let mut scratch = Scratch::default();
    let x: Vec<f32> = (0..spec.transition_input())
        .map(|i| (i % 3) as f32)
        .collect();
    let targets = vec![0u8; spec.transition.len()];
    let passes = 20_000;
    let started = Instant::now();
    for _ in 0..passes {
        std::hint::black_box(nets.transition.forward(&x, &mut rng, &mut scratch)[0]);
    }
    figures.push(Figure {
        name: "transition net forward (128 wide)".into(),
        value: started.elapsed().as_secs_f64() * 1e6 / f64::from(passes),
        unit: "us",
    });
    let mut copy = nets.transition.clone();
    let started = Instant::now();
    for _ in 0..passes {
        std::hint::black_box(copy.sgd_step(&x, &targets, 0.001, &mut rng, &mut scratch));
    }
    figures.push(Figure {
        name: "forward + backward + SGD step".into(),
        value: started.elapsed().as_secs_f64() * 1e6 / f64::from(passes),
        unit: "us",
    });

    let settings = BeliefSettings {
        particles,
        ..BeliefSettings::default()
    };
    let belief = Belief::from_prior(&model, particles, &mut rng);
    // A real first step: Get-Tool(0) from the start, observed in the tool room with tool 0.
    let obs = FeatureVec::from_slice(&[0, 1, 0, 0, 0]);
    let mut updated = belief.clone();
    let started = Instant::now();
    let stats = updated.update(&model, 0, &obs, &settings, &mut rng);
    figures.push(Figure {
        name: format!("belief update, P = {particles} (Get0, first step)"),
        value: started.elapsed().as_secs_f64() * 1e3,
        unit: "ms",
    });
    figures.push(Figure {
        name: "belief update acceptance rate".into(),
        value: stats.acceptance_rate() * 100.0,
        unit: "%",
    });

    let mut tree = Pomcp::<FeatureVec>::new();
    let config = PomcpConfig::with_simulations(sims, 112.0);
    let clock = MonotonicClock::start();
    let started = Instant::now();
    let plan = tree.search(
        &model,
        |r: &mut rand_pcg::Pcg64Mcg| updated.sample(r),
        19,
        &config,
        &clock,
        &mut rng,
    );
    figures.push(Figure {
        name: format!("POMCP on the Bayes-adaptive model ({sims} sims, after Get0)"),
        value: plan.stats.simulations as f64 / started.elapsed().as_secs_f64(),
        unit: "sims/s",
    });

    let started = Instant::now();
    let member = train_member(&otd, Variant::Factored, training, 7, &|| {});
    figures.push(Figure {
        name: format!(
            "prior training per parameter set ({} epochs, {} samples)",
            training.epochs, training.samples
        ),
        value: started.elapsed().as_secs_f64(),
        unit: "s",
    });
    if let Ok(member) = member {
        figures.push(Figure {
            name: "memory per particle (both nets, own copy)".into(),
            value: (member.nets.num_params() * std::mem::size_of::<f32>()) as f64 / 1024.0,
            unit: "KiB",
        });
    }
    figures.push(Figure {
        name: format!("belief network memory after one update, P = {particles}"),
        value: updated.network_bytes() as f64 / (1024.0 * 1024.0),
        unit: "MiB",
    });
    figures
}

/// Belief snapshot figures at `P = particles` on the factored OTD model ([`crate::store::snapshot`]):
/// the learner after one real step (every accepted particle holds its own networks, the worst
/// case for the file's size), its snapshot written into `dir` (temp file, fsync, rename,
/// directory fsync) and restored (read, checked, fitted to the journal, rebuilt into a
/// `LearnerCore`), with whether the restored belief's digest is the original's.
pub fn snapshot_figures(
    prior: &robrl_actors::learner::prior::PriorEnsemble,
    particles: usize,
    dir: &std::path::Path,
) -> Result<Vec<Figure>, crate::store::snapshot::SnapshotError> {
    use robrl_actors::episode::StepResult;
    use robrl_actors::learner::{BeliefSettings, LearnerCore};

    use crate::store::snapshot::{self, CURRENT, Generation, JournalChain, read_generation};

    let io = |source| snapshot::SnapshotError::Io {
        path: dir.to_path_buf(),
        source,
    };
    std::fs::create_dir_all(dir).map_err(io)?;
    let otd = Otd::with_order([0, 1, 2]);
    let settings = BeliefSettings {
        particles,
        ..BeliefSettings::default()
    };
    let new_core = || LearnerCore::new(otd.clone(), prior, settings.clone(), 0, 5);
    let mut core = new_core();
    let step = StepResult {
        reward: -1.0,
        terminal: false,
        simulations: 0,
        missed_deadline: false,
    };
    // A real first step: Get-Tool(0) from the start, observed in the tool room with tool 0.
    let _ = core.step(0, &FeatureVec::from_slice(&[0, 1, 0, 0, 0]), &step);
    let image = core.image();
    let chain = JournalChain::default();
    let started = Instant::now();
    let path = snapshot::write(dir, 1, &chain, &image)?;
    let write_s = started.elapsed().as_secs_f64();
    let bytes = std::fs::metadata(&path).map_err(io)?.len();
    let started = Instant::now();
    let generation = read_generation(dir, CURRENT);
    let read_s = started.elapsed().as_secs_f64();
    let restored = match generation {
        Generation::Read(snap) if snap.fits(1, &[]).is_ok() => {
            LearnerCore::restore(otd.clone(), prior, settings.clone(), 0, 5, &snap.image).ok()
        }
        _ => None,
    };
    let restore_s = started.elapsed().as_secs_f64();
    let matches = restored
        .as_ref()
        .is_some_and(|r| r.belief().digest() == core.belief().digest());
    let _ = std::fs::remove_dir_all(dir);
    Ok(vec![
        Figure {
            name: format!("snapshot, P = {particles}: distinct network sets"),
            value: image.sets.len() as f64,
            unit: "sets",
        },
        Figure {
            name: "snapshot file size".into(),
            value: bytes as f64 / (1024.0 * 1024.0),
            unit: "MiB",
        },
        Figure {
            name: "snapshot write (encode, fsync, rename, dir fsync)".into(),
            value: write_s * 1e3,
            unit: "ms",
        },
        Figure {
            name: "snapshot restore (read, CRC, decode, check, rebuild)".into(),
            value: restore_s * 1e3,
            unit: "ms",
        },
        Figure {
            name: "  of which read, CRC and decode".into(),
            value: read_s * 1e3,
            unit: "ms",
        },
        Figure {
            name: "restored belief digest equals the original (1 = yes)".into(),
            value: f64::from(u8::from(matches)),
            unit: "",
        },
    ])
}
