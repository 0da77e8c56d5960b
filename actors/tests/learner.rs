//! The Bayesian learner's cores: the model's known parts, the belief update, copy on write,
//! the prior file format.

use std::sync::OnceLock;

use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use robrl_actors::learner::prior::{
    PriorEnsemble, PriorError, PriorTraining, expected_header, train_ensemble,
};
use robrl_actors::learner::{
    BaModel, Belief, BeliefSettings, NetSpec, Particle, SetMemory, SetStore, SharedSets,
    StoreError, UpdateStats, Variant,
};
use robrl_domains::{FactoredPomdp, FeatureVec, Otd, Pomdp};

fn tiny_training() -> PriorTraining {
    PriorTraining {
        samples: 300,
        epochs: 60,
        hidden: 16,
        ..PriorTraining::default()
    }
}

fn tiny_prior(variant: Variant) -> PriorEnsemble {
    let otd = Otd::with_order([0, 1, 2]);
    train_ensemble(&otd, variant, &tiny_training(), vec![], 2, &|| {}).expect("training works")
}

fn factored_prior() -> &'static PriorEnsemble {
    static PRIOR: OnceLock<PriorEnsemble> = OnceLock::new();
    PRIOR.get_or_init(|| tiny_prior(Variant::Factored))
}

fn model(prior: &PriorEnsemble) -> BaModel<Otd> {
    let otd = Otd::with_order([0, 1, 2]);
    let spec = NetSpec::new(&otd, prior.header.variant);
    BaModel::new(otd, spec, prior.particles())
}

#[test]
fn known_parts_are_exact_and_learned_parts_in_range() {
    let model = model(factored_prior());
    let otd = Otd::with_order([0, 1, 2]);
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    let mut state = model.sample_initial_state(&mut rng);
    for action in [0, 3, 1, 3, 2, 3, 3, 0] {
        let step = model.step(&state, action, &mut rng);
        let known = otd.known_transition(&state.features, action);
        for i in [0, 1, 2] {
            assert_eq!(step.state.features.get(i), known.get(i), "T_r feature {i}");
        }
        let mut known_obs = step.obs;
        otd.known_observation(&step.state.features, &mut known_obs);
        assert_eq!(known_obs, step.obs, "O_r part of the observation");
        assert!(step.state.features.get(6) <= 3, "stage in range");
        assert!(
            std::sync::Arc::ptr_eq(&step.state.nets, &state.nets),
            "networks frozen in a simulation"
        );
        state = step.state;
    }
}

#[test]
fn belief_shares_networks_until_updated_and_keeps_them_across_episodes() {
    let prior = factored_prior();
    let model = model(prior);
    let mut rng = Pcg64Mcg::seed_from_u64(2);
    let mut belief = Belief::from_prior(&model, 200, &mut rng);
    assert_eq!(belief.len(), 200);
    assert!(
        belief.distinct_networks() <= prior.members.len(),
        "copies share the members' weights"
    );
    // Each particle's member is the one whose networks it holds: one set per member.
    let mut set_of_member = std::collections::BTreeMap::new();
    for particle in belief.particles() {
        assert!((particle.member as usize) < prior.members.len());
        let set = *set_of_member.entry(particle.member).or_insert(particle.set);
        assert_eq!(
            set, particle.set,
            "member {} holds one set",
            particle.member
        );
    }
    assert_eq!(
        set_of_member.len(),
        belief.distinct_networks(),
        "distinct members hold distinct sets"
    );
    let members_before: std::collections::BTreeSet<u16> =
        belief.particles().iter().map(|p| p.member).collect();
    let shared_bytes = belief.network_bytes();
    let obs = FeatureVec::from_slice(&[0, 1, 0, 0, 0]);
    let settings = BeliefSettings {
        particles: 200,
        ..BeliefSettings::default()
    };
    let stats = belief.update(&model, 0, &obs, &settings, &mut rng);
    assert_eq!(stats.accepted, 200);
    assert!(!stats.fallback_resampled && !stats.fallback_unmatched);
    assert!(stats.attempts >= 200 && stats.acceptance_rate() > 0.0);
    assert_eq!(
        belief.distinct_networks(),
        200,
        "every accepted particle took its own SGD step"
    );
    assert!(belief.network_bytes() > shared_bytes);
    for particle in belief.particles() {
        assert_eq!(
            particle.features.get(3),
            1,
            "the observed basket holds tool 0"
        );
    }
    assert!(
        belief
            .particles()
            .iter()
            .all(|p| members_before.contains(&p.member)),
        "an updated particle keeps its parent's member"
    );
    let before: Vec<_> = belief
        .particles()
        .iter()
        .map(|p| (p.set, p.member))
        .collect();
    let store = std::sync::Arc::clone(belief.sets());
    belief.reset_states();
    assert!(
        std::sync::Arc::ptr_eq(belief.sets(), &store),
        "weights kept"
    );
    for (particle, (set, member)) in belief.particles().iter().zip(&before) {
        assert_eq!(particle.features, particle.initial, "state back to s0");
        assert_eq!(particle.set, *set, "each particle keeps its networks");
        assert_eq!(particle.member, *member, "and its member");
    }
}

#[test]
fn belief_update_is_deterministic_for_a_seed() {
    let model = model(factored_prior());
    let run = || {
        let mut rng = Pcg64Mcg::seed_from_u64(9);
        let mut belief = Belief::from_prior(&model, 64, &mut rng);
        let settings = BeliefSettings {
            particles: 64,
            ..BeliefSettings::default()
        };
        let stats = belief.update(
            &model,
            1,
            &FeatureVec::from_slice(&[0, 0, 1, 0, 0]),
            &settings,
            &mut rng,
        );
        let first: Vec<f32> = belief.nets_of(0).transition.params()[..32].to_vec();
        (stats, first)
    };
    assert_eq!(run(), run());
}

#[test]
fn an_unexplainable_observation_uses_the_counted_fallback() {
    let model = model(factored_prior());
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    let mut belief = Belief::from_prior(&model, 32, &mut rng);
    // Get-Tool ends in the tool room: room 1 contradicts the known T_r and O_r.
    let impossible = FeatureVec::from_slice(&[1, 1, 0, 0, 0]);
    let settings = BeliefSettings {
        particles: 32,
        attempts_per_particle: 4,
        ..BeliefSettings::default()
    };
    let stats = belief.update(&model, 0, &impossible, &settings, &mut rng);
    assert_eq!(stats.attempts, 128, "the cap holds");
    assert_eq!(stats.accepted, 0);
    assert_eq!(stats.rejected_known, 128);
    assert!(stats.fallback_unmatched);
    assert_eq!(belief.len(), 32, "the belief keeps its size");
}

#[test]
fn prior_bytes_roundtrip_and_reject_corruption() {
    let prior = factored_prior();
    let bytes = prior.to_bytes().expect("encodes");
    assert_eq!(&PriorEnsemble::from_bytes(&bytes).expect("decodes"), prior);
    let mut flipped = bytes.clone();
    let last = flipped.len() - 10;
    flipped[last] ^= 0x40;
    assert!(matches!(
        PriorEnsemble::from_bytes(&flipped),
        Err(PriorError::Checksum)
    ));
    assert!(matches!(
        PriorEnsemble::from_bytes(&bytes[..bytes.len() - 1]),
        Err(PriorError::Length { .. })
    ));
    assert!(matches!(
        PriorEnsemble::from_bytes(b"not a prior at all, really"),
        Err(PriorError::Magic)
    ));
    let mut version = bytes.clone();
    version[8] = 99;
    assert!(matches!(
        PriorEnsemble::from_bytes(&version),
        Err(PriorError::Version { found: 99 })
    ));
}

#[test]
fn prior_header_mismatch_names_the_field() {
    let prior = factored_prior();
    let otd = Otd::with_order([0, 1, 2]);
    let same = expected_header(&otd, Variant::Factored, &tiny_training(), vec![]);
    prior.header.check_matches(&same).expect("matches itself");
    let other_variant = expected_header(&otd, Variant::Baddr, &tiny_training(), vec![]);
    let err = prior
        .header
        .check_matches(&other_variant)
        .expect_err("variant differs");
    assert!(err.to_string().contains("variant"), "{err}");
    let more_epochs = PriorTraining {
        epochs: 61,
        ..tiny_training()
    };
    let err = prior
        .header
        .check_matches(&expected_header(
            &otd,
            Variant::Factored,
            &more_epochs,
            vec![],
        ))
        .expect_err("training differs");
    assert!(err.to_string().contains("training"), "{err}");
}

#[test]
fn prior_training_is_independent_of_thread_count() {
    let otd = Otd::with_order([0, 1, 2]);
    let training = PriorTraining {
        samples: 50,
        epochs: 5,
        hidden: 8,
        ..PriorTraining::default()
    };
    let one = train_ensemble(&otd, Variant::Obs, &training, vec![], 1, &|| {}).expect("trains");
    let two = train_ensemble(&otd, Variant::Obs, &training, vec![], 2, &|| {}).expect("trains");
    assert_eq!(one, two);
    assert_eq!(one.members.len(), 6);
    assert_eq!(one.members[1].truth, vec![0, 2, 1]);
}

#[test]
fn every_variant_plans_and_updates() {
    for variant in Variant::ALL {
        let prior = tiny_prior(variant);
        let model = model(&prior);
        let mut rng = Pcg64Mcg::seed_from_u64(4);
        let mut belief = Belief::from_prior(&model, 16, &mut rng);
        let settings = BeliefSettings {
            particles: 16,
            ..BeliefSettings::default()
        };
        let stats = belief.update(
            &model,
            0,
            &FeatureVec::from_slice(&[0, 1, 0, 0, 0]),
            &settings,
            &mut rng,
        );
        assert_eq!(belief.len(), 16, "{variant:?}: {stats:?}");
        let particle = belief.sample(&mut rng);
        let step = model.step_features(
            &particle.features,
            3,
            belief.sets().nets(particle.set),
            &mut robrl_actors::learner::model::ModelScratch::default(),
            &mut rng,
        );
        assert!(step.reward.is_finite());
    }
}

#[test]
fn reward_evidence_rejects_proposals_with_another_reward() {
    use robrl_actors::learner::belief::Evidence;
    let model = model(factored_prior());
    let mut rng = Pcg64Mcg::seed_from_u64(6);
    let obs = FeatureVec::from_slice(&[0, 1, 0, 0, 0]);
    let settings = BeliefSettings {
        particles: 16,
        attempts_per_particle: 4,
        reward_evidence: true,
        ..BeliefSettings::default()
    };
    // Get-Tool(0) from the start always costs 12 steps: reward -12, so the right reward
    // changes nothing against an update on the observation alone.
    let start = Belief::from_prior(&model, 16, &mut rng);
    let (mut with, mut without) = (start.clone(), start);
    let evidence = Evidence {
        obs: &obs,
        reward: Some(-12.0),
    };
    let right = with.update(
        &model,
        0,
        evidence,
        &settings,
        &mut Pcg64Mcg::seed_from_u64(1),
    );
    let plain = without.update(&model, 0, &obs, &settings, &mut Pcg64Mcg::seed_from_u64(1));
    assert_eq!(right, plain);
    let mut belief = Belief::from_prior(&model, 16, &mut rng);
    let wrong = belief.update(
        &model,
        0,
        Evidence {
            obs: &obs,
            reward: Some(-5.0),
        },
        &settings,
        &mut rng,
    );
    assert_eq!(wrong.accepted, 0);
    assert_eq!(wrong.rejected_known, 64);
    assert!(wrong.fallback_unmatched);
}

#[test]
fn a_model_with_human_clocks_derives_them_from_its_own_samples() {
    use robrl_domains::Speedy;
    let speedy = Speedy::new(&[10, 20]).expect("valid").with_human_clocks();
    let prior = train_ensemble(
        &speedy,
        Variant::Factored,
        &tiny_training(),
        vec![],
        2,
        &|| {},
    )
    .expect("training works");
    let model = BaModel::new(
        speedy.clone(),
        NetSpec::new(&speedy, Variant::Factored),
        prior.particles(),
    );
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    let mut state = model.sample_initial_state(&mut rng);
    assert_eq!(state.features.len(), 14);
    for action in [0, 0, 3, 4, 1, 1, 3, 4, 3, 3] {
        let step = model.step(&state, action, &mut rng);
        let (s, next) = (&state.features, &step.state.features);
        let elapsed = next.get(1) - s.get(1);
        for j in 0..2 {
            let stage = next.get(9 + j);
            let expected = if stage != s.get(9 + j) || stage == 3 {
                0
            } else {
                (s.get(12 + j) + elapsed).min(robrl_domains::speedy::CLOCK_CAP)
            };
            assert_eq!(next.get(12 + j), expected, "clock of human {j}");
        }
        if step.terminal {
            break;
        }
        state = step.state;
    }
    assert!(
        state.features.get(12) + state.features.get(13) > 0,
        "the clocks ran"
    );
}

#[test]
fn an_otd_model_with_the_human_clock_derives_it_from_its_own_samples() {
    let otd = Otd::with_order([0, 2, 1]).with_human_clocks();
    let prior = train_ensemble(&otd, Variant::Factored, &tiny_training(), vec![], 2, &|| {})
        .expect("training works");
    let spec = NetSpec::new(&otd, Variant::Factored);
    let model = BaModel::new(otd.clone(), spec, prior.particles());
    let (stage, clock) = (6, 7);
    let mut rng = Pcg64Mcg::seed_from_u64(5);
    let mut state = model.sample_initial_state(&mut rng);
    assert_eq!(state.features.len(), 8);
    let mut ran = 0;
    for action in [0, 3, 3, 2, 3, 1, 3, 3, 3] {
        let step = model.step(&state, action, &mut rng);
        let (s, next) = (&state.features, &step.state.features);
        let expected = if next.get(stage) != s.get(stage) || next.get(stage) == 3 {
            0
        } else {
            (s.get(clock) + next.get(1) - s.get(1)).min(robrl_domains::otd::CLOCK_CAP)
        };
        assert_eq!(next.get(clock), expected, "after action {action}");
        ran = ran.max(next.get(clock));
        if step.terminal {
            break;
        }
        state = step.state;
    }
    assert!(ran > 0, "the clock ran");
}

#[test]
fn the_online_learner_fed_an_episode_loops_steps_ends_in_the_same_belief_and_returns() {
    use robrl_actors::agent::run_episode;
    use robrl_actors::clock::MonotonicClock;
    use robrl_actors::episode::StepResult;
    use robrl_actors::learner::LearnerCore;
    use robrl_actors::learner::agent::BaAgent;
    use robrl_actors::planner::PomcpConfig;

    let prior = factored_prior();
    let otd = Otd::with_order([0, 2, 1]);
    let settings = BeliefSettings {
        particles: 32,
        ..BeliefSettings::default()
    };
    let planner = PomcpConfig::with_simulations(32, 300.0);
    let (seed, episodes) = (11, 3);
    let mut agent = BaAgent::new(otd.clone(), prior, planner, settings.clone());
    let records: Vec<_> = (0..episodes)
        .map(|e| run_episode(&otd, &mut agent, seed, e, &MonotonicClock::start()))
        .collect();
    let mut learner = LearnerCore::new(otd.clone(), prior, settings, seed, episodes);
    let mut ended = Vec::new();
    for (e, record) in records.iter().enumerate() {
        for (k, step) in record.steps.iter().enumerate() {
            assert_eq!(
                (learner.cursor().episode, learner.cursor().step),
                (e as u64, k as u64)
            );
            let result = StepResult {
                reward: step.reward,
                terminal: record.terminal && k + 1 == record.steps.len(),
                simulations: step.search.as_ref().map_or(0, |s| s.simulations),
                missed_deadline: false,
            };
            let report = learner
                .step(step.action, &FeatureVec::from_slice(&step.obs), &result)
                .expect("the run is not complete");
            // Learned from exactly the steps the episode loop learned from.
            assert_eq!(report.update.is_some(), step.filter.is_some(), "{e}/{k}");
            ended.extend(report.ended);
        }
    }
    assert!(learner.complete());
    let loop_returns: Vec<f64> = records.iter().map(|r| r.discounted_return).collect();
    assert_eq!(learner.returns(), loop_returns.as_slice());
    assert_eq!(ended.len(), episodes as usize);
    assert!(ended.last().is_some_and(|s| s.last));
    let (ours, theirs) = (learner.belief(), agent.belief().expect("began"));
    assert_eq!(ours.len(), theirs.len());
    for (i, (a, b)) in ours.particles().iter().zip(theirs.particles()).enumerate() {
        assert_eq!(a.features, b.features);
        let (ours, theirs) = (ours.nets_of(i), theirs.nets_of(i));
        assert_eq!(ours.transition.params(), theirs.transition.params());
        assert_eq!(ours.observation.params(), theirs.observation.params());
    }
}

#[test]
fn updates_alternate_between_two_stores_and_never_overwrite_a_shared_one() {
    let model = model(factored_prior());
    let mut rng = Pcg64Mcg::seed_from_u64(12);
    let mut belief = Belief::from_prior(&model, 32, &mut rng);
    let settings = BeliefSettings {
        particles: 32,
        ..BeliefSettings::default()
    };
    let obs = FeatureVec::from_slice(&[0, 1, 0, 0, 0]);
    let mut update = |belief: &mut Belief| {
        belief.update(&model, 0, &obs, &settings, &mut rng);
        belief.sets().floats().as_ptr()
    };
    let (first, second, third) = (
        update(&mut belief),
        update(&mut belief),
        update(&mut belief),
    );
    assert_ne!(first, second, "each update writes the other store");
    assert_eq!(first, third, "double buffering: the first store again");
    let kept = belief.clone();
    let digest = kept.digest();
    update(&mut belief);
    let fresh = update(&mut belief);
    assert_ne!(fresh, third, "the store the clone shares is not written");
    assert_eq!(kept.digest(), digest, "the clone's belief is unchanged");
    assert_ne!(belief.digest(), digest);
}

/// Set memory for the test: 64-byte aligned heap floats with a generation, as the runtime's
/// shared slots keep one.
#[derive(Debug)]
struct CountedMemory {
    floats: Vec<f32>,
    base: usize,
    len: usize,
    slot: u32,
    generation: u64,
}

impl CountedMemory {
    fn boxed(slot: u32, len: usize) -> Box<dyn SetMemory> {
        let floats = vec![f32::NAN; len + 16];
        let base = (16 - (floats.as_ptr() as usize % 64) / 4) % 16;
        Box::new(Self {
            floats,
            base,
            len,
            slot,
            generation: 0,
        })
    }
}

impl SetMemory for CountedMemory {
    fn floats(&self) -> &[f32] {
        &self.floats[self.base..self.base + self.len]
    }
    fn floats_mut(&mut self) -> &mut [f32] {
        &mut self.floats[self.base..self.base + self.len]
    }
    fn begin_write(&mut self) {
        assert_eq!(self.generation % 2, 0, "one writer at a time");
        self.generation += 1;
    }
    fn end_write(&mut self) {
        assert_eq!(self.generation % 2, 1, "sealed after a begin");
        self.generation += 1;
    }
    fn shared(&self) -> SharedSets {
        SharedSets {
            slot: self.slot,
            generation: self.generation,
        }
    }
}

#[test]
fn a_belief_moved_into_shared_memory_updates_bitwise_as_on_the_heap_alternating_two_slots() {
    let model = model(factored_prior());
    let settings = BeliefSettings {
        particles: 32,
        ..BeliefSettings::default()
    };
    let start = || Belief::from_prior(&model, 32, &mut Pcg64Mcg::seed_from_u64(4));
    let (mut heap, mut shared) = (start(), start());
    let floats = 32 * shared.sets().layout().stride();
    assert!(matches!(
        start().adopt_memory(
            CountedMemory::boxed(0, floats - 1),
            CountedMemory::boxed(1, floats)
        ),
        Err(StoreError::MemoryTooSmall { .. })
    ));
    shared
        .adopt_memory(
            CountedMemory::boxed(0, floats),
            CountedMemory::boxed(1, floats),
        )
        .expect("room for P sets");
    assert_eq!(
        shared.digest(),
        heap.digest(),
        "moving copies the sets exactly"
    );
    assert_eq!(
        shared.sets().shared(),
        Some(SharedSets {
            slot: 0,
            generation: 2
        }),
        "the copy is sealed"
    );
    let mut slots = Vec::new();
    for (step, obs) in [[0, 1, 0, 0, 0], [1, 0, 0, 0, 1], [0, 0, 1, 0, 0]]
        .iter()
        .enumerate()
    {
        let obs = FeatureVec::from_slice(obs);
        let action = [0, 3, 1][step];
        let seed = 100 + step as u64;
        let a = heap.update(
            &model,
            action,
            &obs,
            &settings,
            &mut Pcg64Mcg::seed_from_u64(seed),
        );
        let b = shared.update(
            &model,
            action,
            &obs,
            &settings,
            &mut Pcg64Mcg::seed_from_u64(seed),
        );
        assert_eq!(a, b, "step {step}");
        assert_eq!(shared.digest(), heap.digest(), "step {step}");
        slots.push(shared.sets().shared().expect("still shared"));
    }
    assert_eq!(
        slots,
        [
            SharedSets {
                slot: 1,
                generation: 2
            },
            SharedSets {
                slot: 0,
                generation: 4
            },
            SharedSets {
                slot: 1,
                generation: 4
            },
        ],
        "each update writes the other slot and seals it"
    );
}

/// A chunked update's belief after two real steps on `threads` threads: every particle's
/// state and set, every set's weights, and the summed statistics.
fn chunked(chunks: u32, threads: usize) -> (Vec<(FeatureVec, u32)>, Vec<f32>, Vec<UpdateStats>) {
    let model = model(factored_prior());
    let mut rng = Pcg64Mcg::seed_from_u64(21);
    let mut belief = Belief::from_prior(&model, 100, &mut rng);
    let settings = BeliefSettings {
        particles: 100,
        update_chunks: chunks,
        ..BeliefSettings::default()
    };
    let stats = [
        (0, FeatureVec::from_slice(&[0, 1, 0, 0, 0])),
        (3, FeatureVec::from_slice(&[1, 1, 0, 0, 0])),
    ]
    .map(|(action, obs)| {
        belief.update_with_threads(&model, action, &obs, &settings, &mut rng, threads)
    })
    .to_vec();
    let particles = belief
        .particles()
        .iter()
        .map(|p| (p.features, p.set))
        .collect();
    (particles, belief.sets().floats().to_vec(), stats)
}

#[test]
fn a_chunked_update_gives_the_same_belief_on_any_number_of_threads() {
    let one = chunked(4, 1);
    assert_eq!(one, chunked(4, 2), "2 threads");
    assert_eq!(one, chunked(4, 7), "more threads than chunks");
    let (particles, _, stats) = &one;
    assert_eq!(particles.len(), 100);
    assert!(stats.iter().all(|s| s.accepted > 0 && s.attempts >= 100));
    assert_ne!(
        one,
        chunked(1, 1),
        "chunks draw other streams than the paper's update"
    );
    assert_eq!(
        chunked(1, 1),
        chunked(1, 2),
        "one chunk never uses a thread"
    );
}

#[test]
fn a_chunked_update_keeps_the_belief_well_formed() {
    for chunks in [2, 3, 100, 1000] {
        let (particles, floats, _) = chunked(chunks, 2);
        assert_eq!(particles.len(), 100, "{chunks} chunks: P particles");
        // The sets are in first-use order and each is named (what a restored belief must be).
        let model = model(factored_prior());
        let mut rng = Pcg64Mcg::seed_from_u64(21);
        let layout = Belief::from_prior(&model, 1, &mut rng)
            .sets()
            .layout()
            .clone();
        let stride = layout.stride();
        assert_eq!(floats.len() % stride, 0);
        let sets = std::sync::Arc::new(
            SetStore::from_nets(
                std::sync::Arc::clone(&layout),
                floats.chunks(stride).map(|set| layout.nets(set)),
            )
            .expect("sets of the layout"),
        );
        let table = particles
            .iter()
            .map(|&(features, set)| Particle {
                features,
                initial: features,
                set,
                member: 0,
            })
            .collect();
        Belief::from_parts(table, sets).expect("first-use order, every set named");
    }
}
