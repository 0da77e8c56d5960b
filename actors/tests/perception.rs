//! Perception on synthetic sequences with known ground truth, nuisances included: approaches
//! counted exactly once, tools on the table read right, observations equal to the simulator's,
//! and failures (no frames, garbage, a frozen camera) flagged instead of yielding a wrong count.

use std::collections::BTreeSet;

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use robrl_actors::camera::{
    DEPTH_HEIGHT, DEPTH_PIXELS, DEPTH_WIDTH, DepthDelivery, DepthScene, Illumination,
    NuisanceConfig, PersonInView, RGB_BYTES, RGB_HEIGHT, RGB_WIDTH, ScenarioConfig, Sequence,
    SequenceTick, SlotContent, TableLayout, TableRenderer, TableScene, fill_garbage, render_depth,
};
use robrl_actors::perception::steps::DepthVerdict;
use robrl_actors::perception::{
    AssemblyError, FrameMeta, ObservationAssembler, StepCountError, StepCounter, StepCounterConfig,
    StepPerception, TableDetector, TableDetectorConfig, TableError, TableVerdict,
};
use robrl_domains::workspace::{MAX_HUMANS, MacroAction, Spot, WorldState};
use robrl_domains::{FeatureVec, Otd, Pomdp, SimulatedDomain, Speedy};

const PERIOD_NS: u64 = 33_333_333;
const FRAMES: usize = 10_000;

/// What running a scenario through both detectors measured.
#[derive(Debug, Default)]
struct Tally {
    approaches_truth: u32,
    approaches_counted: u32,
    rgb_frames: u32,
    rgb_right: u32,
    rgb_wrong: u32,
    rgb_garbage_rejected: u32,
    rgb_refused_card: u32,
    rgb_refused_slot: u32,
    rgb_garbage: u32,
    stable_checks: u32,
    stable_wrong: u32,
    depth_garbage_rejected: u32,
    depth_garbage: u32,
    nuisances: NuisanceCoverage,
}

/// How often each nuisance occurred, to show the sequence exercises them.
#[derive(Debug, Default)]
struct NuisanceCoverage {
    approaches_leaning_twice: u32,
    near_miss_ticks: u32,
    passer_by_ticks: u32,
    near_object_ticks: u32,
    invalid_blob_ticks: u32,
    relit_rgb_frames: u32,
    dropped_frames: u32,
    repeated_frames: u32,
}

/// Feeds `frames` ticks of a seeded scenario to a step counter and a table detector, checking
/// every count against the ground truth as it happens.
fn run_scenario(nuisance: NuisanceConfig, seed: u64, frames: usize) -> Tally {
    let layout = TableLayout::new(3, 2).expect("STD table");
    let mut sequence = Sequence::new(ScenarioConfig {
        n_humans: 2,
        table: layout,
        frame_period_ns: PERIOD_NS,
        nuisance,
    });
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let mut counter = StepCounter::new(StepCounterConfig::default(), 2).expect("valid");
    let mut detector = TableDetector::new(TableDetectorConfig::default(), layout).expect("valid");
    let mut renderer = TableRenderer::new(layout);
    let (mut depth, mut rgb) = (vec![0u16; DEPTH_PIXELS], vec![0u8; RGB_BYTES]);
    let (mut depth_meta, mut rgb_meta) = (None, None);
    let mut counted: BTreeSet<u32> = BTreeSet::new();
    let mut tally = Tally::default();
    let mut last = None;
    for _ in 0..frames {
        let tick = sequence.next(&mut rng);
        counter
            .watch(tick.watching, tick.timestamp_ns)
            .expect("known human");
        let meta = FrameMeta {
            seq: tick.depth_seq,
            timestamp_ns: tick.timestamp_ns,
        };
        let verdict = match tick.depth {
            DepthDelivery::Dropped => None,
            DepthDelivery::Repeated => {
                depth_meta.map(|m| counter.process(m, DEPTH_WIDTH, DEPTH_HEIGHT, &depth))
            }
            DepthDelivery::Fresh | DepthDelivery::Garbage => {
                if tick.depth == DepthDelivery::Garbage {
                    fill_garbage(&mut rng, |r: &mut Pcg64Mcg| r.random::<u16>(), &mut depth);
                    tally.depth_garbage += 1;
                } else {
                    render_depth(&tick.depth_scene, &nuisance.depth, &mut rng, &mut depth)
                        .expect("size");
                }
                depth_meta = Some(meta);
                Some(counter.process(meta, DEPTH_WIDTH, DEPTH_HEIGHT, &depth))
            }
        };
        if tick.depth == DepthDelivery::Garbage && matches!(verdict, Some(DepthVerdict::Garbage(_)))
        {
            tally.depth_garbage_rejected += 1;
        }
        note_nuisances(&tick, &mut tally.nuisances);
        if let Some(DepthVerdict::Trusted {
            approach: Some(approach),
            ..
        }) = verdict
        {
            let truth = tick
                .approach_in_view
                .unwrap_or_else(|| panic!("tick {}: count without an approach in view", tick.tick));
            assert_eq!(truth.human, approach.human, "tick {}", tick.tick);
            tally.nuisances.approaches_leaning_twice += u32::from(truth.leans_twice);
            assert!(
                counted.insert(truth.id),
                "tick {}: approach {} counted twice",
                tick.tick,
                truth.id
            );
            tally.approaches_counted += 1;
        }
        assert_eq!(
            counter.poll(tick.timestamp_ns),
            None,
            "tick {}: stream fault",
            tick.tick
        );

        check_rgb(
            &tick,
            &nuisance,
            &mut rng,
            &mut renderer,
            &mut detector,
            &mut rgb,
            &mut rgb_meta,
            &mut tally,
        );
        last = Some(tick);
    }
    let last = last.expect("at least one tick");
    for human in 0..2 {
        assert_eq!(
            counter.count(human),
            Ok(last.approaches[human]),
            "human {human}"
        );
    }
    tally.approaches_truth = last.approaches.iter().sum();
    tally
}

fn note_nuisances(tick: &SequenceTick, seen: &mut NuisanceCoverage) {
    let scene = &tick.depth_scene;
    seen.near_miss_ticks += u32::from(scene.person.is_some() && tick.approach_in_view.is_none());
    seen.passer_by_ticks += u32::from(scene.passer_by.is_some());
    seen.near_object_ticks += u32::from(scene.near_object.is_some());
    seen.invalid_blob_ticks += u32::from(scene.invalid_blob.is_some());
    seen.relit_rgb_frames +=
        u32::from(tick.rgb == DepthDelivery::Fresh && tick.light != Illumination::NOMINAL);
    for delivery in [tick.depth, tick.rgb] {
        seen.dropped_frames += u32::from(delivery == DepthDelivery::Dropped);
        seen.repeated_frames += u32::from(delivery == DepthDelivery::Repeated);
    }
}

#[allow(clippy::too_many_arguments)]
fn check_rgb(
    tick: &SequenceTick,
    nuisance: &NuisanceConfig,
    rng: &mut Pcg64Mcg,
    renderer: &mut TableRenderer,
    detector: &mut TableDetector,
    rgb: &mut [u8],
    rgb_meta: &mut Option<FrameMeta>,
    tally: &mut Tally,
) {
    let meta = FrameMeta {
        seq: tick.rgb_seq,
        timestamp_ns: tick.timestamp_ns,
    };
    match tick.rgb {
        DepthDelivery::Dropped => {}
        DepthDelivery::Repeated => {
            let m = rgb_meta.expect("a frame before a repeat");
            assert_eq!(
                detector.process(m, RGB_WIDTH, RGB_HEIGHT, rgb),
                TableVerdict::Stale
            );
        }
        DepthDelivery::Garbage => {
            fill_garbage(rng, |r: &mut Pcg64Mcg| r.random::<u8>(), rgb);
            *rgb_meta = Some(meta);
            tally.rgb_garbage += 1;
            match detector.process(meta, RGB_WIDTH, RGB_HEIGHT, rgb) {
                TableVerdict::Rejected(_) | TableVerdict::Identical => {
                    tally.rgb_garbage_rejected += 1
                }
                other => panic!("tick {}: garbage read as {other:?}", tick.tick),
            }
        }
        DepthDelivery::Fresh => {
            renderer
                .render(&tick.table, &tick.light, &nuisance.rgb, rng, rgb)
                .expect("size");
            *rgb_meta = Some(meta);
            tally.rgb_frames += 1;
            match detector.process(meta, RGB_WIDTH, RGB_HEIGHT, rgb) {
                TableVerdict::Read { reading, .. } if reading.slots == tick.table.slots => {
                    tally.rgb_right += 1
                }
                TableVerdict::Read { .. } => tally.rgb_wrong += 1,
                TableVerdict::Rejected(TableError::Card { .. }) => tally.rgb_refused_card += 1,
                TableVerdict::Rejected(TableError::Unrecognized { .. }) => {
                    tally.rgb_refused_slot += 1
                }
                _ => {}
            }
        }
    }
    if let Ok(stable) = detector.stable_through(tick.timestamp_ns) {
        tally.stable_checks += 1;
        if stable.slots != tick.table.slots {
            tally.stable_wrong += 1;
        }
    }
}

#[test]
fn seeded_10000_frame_sequence_with_nuisances_counts_every_approach_once() {
    let tally = run_scenario(NuisanceConfig::harsh(), 2026, FRAMES);
    println!("nuisance sequence: {tally:?}");
    assert!(
        tally.approaches_truth >= 25,
        "the sequence must exercise approaches: {tally:?}"
    );
    assert_eq!(tally.approaches_counted, tally.approaches_truth);
    let rate = f64::from(tally.rgb_right) / f64::from(tally.rgb_frames);
    assert!(rate >= 0.999, "tool detection on nuisance frames: {rate}");
    assert_eq!(
        tally.rgb_wrong, 0,
        "a frame is read right or refused, never read wrong"
    );
    assert_eq!(tally.rgb_garbage_rejected, tally.rgb_garbage);
    assert_eq!(tally.depth_garbage_rejected, tally.depth_garbage);
    assert!(tally.rgb_garbage > 0 && tally.depth_garbage > 0);
    assert_eq!(tally.stable_wrong, 0);
    assert!(tally.stable_checks as usize > FRAMES / 2);
    let seen = &tally.nuisances;
    for (name, count) in [
        ("approaches leaning in twice", seen.approaches_leaning_twice),
        ("near misses", seen.near_miss_ticks),
        ("passers-by", seen.passer_by_ticks),
        ("near objects while driving", seen.near_object_ticks),
        ("invalid blobs", seen.invalid_blob_ticks),
        ("illumination changes", seen.relit_rgb_frames),
        ("dropped frames", seen.dropped_frames),
        ("repeated frames", seen.repeated_frames),
    ] {
        assert!(count > 0, "the sequence never showed {name}");
    }
}

#[test]
fn seeded_10000_frame_clean_sequence_reads_every_frame_right() {
    let tally = run_scenario(NuisanceConfig::clean(), 7, FRAMES);
    println!("clean sequence: {tally:?}");
    assert_eq!(tally.approaches_counted, tally.approaches_truth);
    assert_eq!(tally.rgb_frames as usize, FRAMES);
    assert_eq!(tally.rgb_right, tally.rgb_frames, "100 % on clean frames");
}

#[test]
fn sequences_are_deterministic() {
    let run = |seed| format!("{:?}", run_scenario(NuisanceConfig::harsh(), seed, 600));
    assert_eq!(run(3), run(3));
}

/// Renders what the cameras see while the simulated world runs, step by step, and assembles
/// each step's observation from perception only.
struct Bench {
    counter: StepCounter,
    detector: TableDetector,
    renderer: TableRenderer,
    layout: TableLayout,
    rng: Pcg64Mcg,
    depth: Vec<u16>,
    rgb: Vec<u8>,
    now_ns: u64,
    seq: u64,
    nuisance: NuisanceConfig,
    /// Injected fault: the depth camera repeats its last frame while this is set.
    frozen_depth: bool,
}

impl Bench {
    fn new(humans: usize, layout: TableLayout, seed: u64) -> Self {
        Self {
            counter: StepCounter::new(StepCounterConfig::default(), humans).expect("valid"),
            detector: TableDetector::new(TableDetectorConfig::default(), layout).expect("valid"),
            renderer: TableRenderer::new(layout),
            layout,
            rng: Pcg64Mcg::seed_from_u64(seed),
            depth: vec![0; DEPTH_PIXELS],
            rgb: vec![0; RGB_BYTES],
            now_ns: 0,
            seq: 0,
            nuisance: NuisanceConfig::harsh(),
            frozen_depth: false,
        }
    }

    fn table_of(&self, domain: &impl SimulatedDomain, state: &WorldState) -> TableScene {
        let ws = domain.workspace();
        let mut scene = TableScene::EMPTY;
        for slot in 0..self.layout.n_slots() {
            let tool = self.layout.tool_of_slot(slot);
            let copy = (slot % self.layout.copies()) as u8;
            if copy >= state.handed[usize::from(tool)] && copy < ws.copies {
                scene.slots[slot] = SlotContent::Tool(tool);
            }
        }
        scene
    }

    /// One frame of each camera.
    fn frame(&mut self, depth_scene: &DepthScene, table: &TableScene) {
        self.now_ns += PERIOD_NS;
        self.seq += 1;
        let meta = FrameMeta {
            seq: self.seq,
            timestamp_ns: self.now_ns,
        };
        if !self.frozen_depth {
            render_depth(
                depth_scene,
                &self.nuisance.depth,
                &mut self.rng,
                &mut self.depth,
            )
            .expect("size");
        }
        self.counter
            .process(meta, DEPTH_WIDTH, DEPTH_HEIGHT, &self.depth);
        self.counter.poll(self.now_ns);
        let light = Illumination {
            gain: [0.8, 0.9, 0.85],
            offset: [6.0, 2.0, 4.0],
            gradient: 0.1,
        };
        self.renderer
            .render(
                table,
                &light,
                &self.nuisance.rgb,
                &mut self.rng,
                &mut self.rgb,
            )
            .expect("size");
        self.detector
            .process(meta, RGB_WIDTH, RGB_HEIGHT, &self.rgb);
    }

    /// The frames of one macro step from `before` to `after`, then the assembled observation.
    fn step(
        &mut self,
        domain: &impl SimulatedDomain,
        assembler: &mut ObservationAssembler,
        before: &WorldState,
        after: &WorldState,
        action: MacroAction,
    ) -> Result<FeatureVec, Refusal> {
        let (old_table, new_table) = (self.table_of(domain, before), self.table_of(domain, after));
        self.counter.watch(None, self.now_ns).expect("nobody");
        for _ in 0..8 {
            self.frame(
                &DepthScene {
                    wall_mm: 2000,
                    ..DepthScene::EMPTY
                },
                &old_table,
            );
        }
        let watched = match action.goal() {
            Spot::Delivery(j) => Some(usize::from(j)),
            _ => None,
        };
        self.counter
            .watch(watched, self.now_ns)
            .expect("known human");
        if let Some(j) = watched
            && after.humans[j].stage > before.humans[j].stage
        {
            for depth_mm in [
                3000u16, 2400, 1800, 1200, 800, 600, 450, 450, 450, 450, 700, 1200, 2000, 3000,
            ] {
                let scene = DepthScene {
                    person: Some(PersonInView {
                        center_x: 80.0,
                        depth_mm,
                    }),
                    ..DepthScene::EMPTY
                };
                self.frame(&scene, &old_table);
            }
        }
        for _ in 0..6 {
            self.frame(&DepthScene::EMPTY, &new_table);
        }
        let w_step = self.counter.counts_through(self.now_ns)?.to_vec();
        let stable = self.detector.stable_through(self.now_ns)?;
        let mut on_table = vec![0u8; domain.workspace().n_tools];
        stable.counts_into(&mut on_table);
        let input = StepPerception {
            robot_position_m: after.spot.position(),
            w_step: &w_step,
            on_table: &on_table,
            taken_tools: &[],
        };
        Ok(assembler.assemble(&input)?)
    }
}

/// Why the bench's step gives no observation: the step count, the table reading or the
/// assembly refused.
#[derive(Debug, thiserror::Error)]
enum Refusal {
    #[error(transparent)]
    Steps(#[from] StepCountError),
    #[error(transparent)]
    Table(#[from] TableError),
    #[error(transparent)]
    Assembly(#[from] AssemblyError),
}

/// Random episodes of `domain` seen only through rendered frames: every observation that reaches
/// the learner equals the simulator's. Returns (assembled, refused).
fn end_to_end<D: SimulatedDomain>(
    domain: &D,
    mut assembler: ObservationAssembler,
    episodes: usize,
    seed: u64,
) -> (usize, usize) {
    let ws = domain.workspace().clone();
    let layout = TableLayout::new(ws.n_tools, usize::from(ws.copies)).expect("layout");
    let mut bench = Bench::new(ws.humans.len(), layout, seed);
    let mut policy = Pcg64Mcg::seed_from_u64(seed + 1);
    let (mut assembled, mut refused) = (0, 0);
    for _ in 0..episodes {
        bench.counter.reset_episode();
        bench.detector.reset_episode();
        assembler.reset_episode();
        let mut state = domain.sample_initial_state(&mut policy);
        // The full table is seen before the first step.
        let full = bench.table_of(domain, &state);
        for _ in 0..4 {
            bench.frame(&DepthScene::EMPTY, &full);
        }
        for _ in 0..domain.horizon() {
            let a = policy.random_range(0..domain.num_actions());
            let action = ws.macro_action(a).expect("in range");
            let t = domain.step(&state, a, &mut policy);
            match bench.step(domain, &mut assembler, &state, &t.state, action) {
                Ok(obs) => {
                    assert_eq!(
                        obs, t.obs,
                        "perceived observation differs from the simulator's"
                    );
                    assembled += 1;
                }
                Err(reason) => {
                    assert!(
                        matches!(
                            reason,
                            Refusal::Assembly(AssemblyError::AmbiguousTakenTool { .. })
                        ),
                        "unexpected refusal: {reason}"
                    );
                    refused += 1;
                    break;
                }
            }
            state = t.state;
            if t.terminal {
                break;
            }
        }
    }
    (assembled, refused)
}

#[test]
fn std_observations_from_rendered_frames_equal_the_simulator_s() {
    let std = Speedy::new(&[10, 20]).expect("valid");
    let (assembled, refused) = end_to_end(&std, ObservationAssembler::for_std(&std), 12, 11);
    assert_eq!(refused, 0);
    assert!(assembled >= 100, "{assembled}");
}

#[test]
fn otd_observations_from_rendered_frames_equal_the_simulator_s_or_are_refused() {
    let otd = Otd::with_order([2, 0, 1]);
    let (assembled, _) = end_to_end(&otd, ObservationAssembler::for_otd(&otd), 12, 12);
    assert!(assembled >= 40, "{assembled}");
}

#[test]
fn a_frozen_depth_camera_during_a_delivery_yields_no_observation() {
    let std = Speedy::new(&[10, 20]).expect("valid");
    let ws = std.workspace().clone();
    let layout = TableLayout::new(3, 2).expect("layout");
    let mut bench = Bench::new(2, layout, 5);
    let mut assembler = ObservationAssembler::for_std(&std);
    let mut rng = Pcg64Mcg::seed_from_u64(0);
    let mut state = std.sample_initial_state(&mut rng);
    let full = bench.table_of(&std, &state);
    for _ in 0..4 {
        bench.frame(&DepthScene::EMPTY, &full);
    }
    // Get0 then wait at D0 until human 0 is served; freeze the camera for the delivery.
    let get0 = std.step(&state, 0, &mut rng);
    let obs = bench
        .step(
            &std,
            &mut assembler,
            &state,
            &get0.state,
            MacroAction::GetTool(0),
        )
        .expect("clean step");
    assert_eq!(obs, get0.obs);
    state = get0.state;
    let deliver0 = ws.num_actions() - 2;
    loop {
        let t = std.step(&state, deliver0, &mut rng);
        let served = t.state.humans[0].stage > state.humans[0].stage;
        bench.frozen_depth = served;
        let result = bench.step(
            &std,
            &mut assembler,
            &state,
            &t.state,
            MacroAction::Deliver(0),
        );
        if served {
            let reason = result.expect_err("a frozen camera must not give a count");
            assert!(reason.to_string().contains("unreliable"), "{reason}");
            assert!(matches!(
                bench.counter.count(0),
                Err(StepCountError::Compromised { human: 0, .. })
            ));
            break;
        }
        assert_eq!(result.expect("unserved deliveries are seen"), t.obs);
        state = t.state;
    }
}

#[test]
fn no_frames_or_only_garbage_yield_no_observation() {
    let mut counter = StepCounter::new(StepCounterConfig::default(), 1).expect("valid");
    counter.watch(Some(0), 0).expect("human 0");
    assert!(matches!(
        counter.counts_through(1),
        Err(StepCountError::NotCaughtUp {
            trusted_ns: None,
            ..
        })
    ));
    assert!(counter.poll(1_000_000_000).is_some());
    assert!(matches!(
        counter.counts_through(0),
        Err(StepCountError::Compromised { .. })
    ));

    let layout = TableLayout::new(3, 1).expect("layout");
    let mut detector = TableDetector::new(TableDetectorConfig::default(), layout).expect("valid");
    let mut rng = Pcg64Mcg::seed_from_u64(9);
    let mut rgb = vec![0u8; RGB_BYTES];
    for seq in 0..50 {
        fill_garbage(&mut rng, |r: &mut Pcg64Mcg| r.random::<u8>(), &mut rgb);
        detector.process(
            FrameMeta {
                seq,
                timestamp_ns: seq * PERIOD_NS,
            },
            RGB_WIDTH,
            RGB_HEIGHT,
            &rgb,
        );
    }
    assert_eq!(detector.stable_through(0), Err(TableError::NoReading));
    assert_eq!(detector.stats().trusted, 0);
    let _ = MAX_HUMANS;
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    /// Where a person stands, in bands clear of both thresholds' noise margins.
    #[derive(Clone, Copy, Debug)]
    enum Band {
        /// Within reach: below `enter_mm`.
        Near,
        /// Between `enter_mm` and `exit_mm`.
        Between,
        /// Beyond `exit_mm`.
        Far,
        /// Nobody in view.
        Absent,
    }

    fn band() -> impl Strategy<Value = Band> {
        prop_oneof![
            Just(Band::Near),
            Just(Band::Between),
            Just(Band::Far),
            Just(Band::Absent)
        ]
    }

    /// Runs `profile` past a counter on rendered, noisy frames; returns (counted, expected by
    /// hysteresis on the person's true depth).
    fn count_profile(profile: &[Band], seed: u64) -> (Result<u32, StepCountError>, u32) {
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let mut counter = StepCounter::new(StepCounterConfig::default(), 1).expect("valid");
        counter.watch(Some(0), 0).expect("human 0");
        let noise = NuisanceConfig::harsh().depth;
        let mut frame = vec![0u16; DEPTH_PIXELS];
        let (mut near, mut expected) = (false, 0u32);
        for (i, band) in std::iter::once(&Band::Absent).chain(profile).enumerate() {
            let depth_mm = match band {
                Band::Near => Some(rng.random_range(400..600)),
                Band::Between => Some(rng.random_range(800..950)),
                Band::Far => Some(rng.random_range(1100..3000)),
                Band::Absent => None,
            };
            match band {
                Band::Near if !near => {
                    near = true;
                    expected += 1;
                }
                Band::Far | Band::Absent => near = false,
                _ => {}
            }
            let person = depth_mm.map(|depth_mm| PersonInView {
                center_x: rng.random_range(60.0..100.0),
                depth_mm,
            });
            let scene = DepthScene {
                person,
                ..DepthScene::EMPTY
            };
            render_depth(&scene, &noise, &mut rng, &mut frame).expect("size");
            let meta = FrameMeta {
                seq: i as u64,
                timestamp_ns: i as u64 * PERIOD_NS,
            };
            counter.process(meta, DEPTH_WIDTH, DEPTH_HEIGHT, &frame);
        }
        (counter.count(0), expected)
    }

    /// Reads one rendered frame of `contents` (3 = empty) under the given lighting.
    fn read_table(contents: &[u8], light: Illumination, seed: u64) -> (TableVerdict, TableScene) {
        let layout = TableLayout::new(3, 2).expect("layout");
        let mut scene = TableScene::EMPTY;
        for (slot, &c) in contents.iter().enumerate() {
            scene.slots[slot] = if c == 3 {
                SlotContent::Empty
            } else {
                SlotContent::Tool(c)
            };
        }
        let mut renderer = TableRenderer::new(layout);
        let mut detector =
            TableDetector::new(TableDetectorConfig::default(), layout).expect("valid");
        let mut rgb = vec![0u8; RGB_BYTES];
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let noise = NuisanceConfig::harsh().rgb;
        renderer
            .render(&scene, &light, &noise, &mut rng, &mut rgb)
            .expect("size");
        let meta = FrameMeta {
            seq: 0,
            timestamp_ns: 0,
        };
        (detector.process(meta, RGB_WIDTH, RGB_HEIGHT, &rgb), scene)
    }

    /// Feeds arbitrary perception to an STD assembler; `true` when every refusal left the basket
    /// unchanged.
    fn refusals_have_no_side_effects(steps: &[(usize, [u32; 2], [u8; 3])]) -> bool {
        let std = Speedy::new(&[10, 20]).expect("valid");
        let mut assembler = ObservationAssembler::for_std(&std);
        let spots = [
            Spot::Start,
            Spot::ToolReception,
            Spot::Delivery(0),
            Spot::Delivery(1),
        ];
        steps.iter().all(|(spot, w_step, on_table)| {
            let before = assembler.basket().to_vec();
            let input = StepPerception {
                robot_position_m: spots[*spot].position(),
                w_step,
                on_table,
                taken_tools: &[],
            };
            assembler.assemble(&input).is_ok() || assembler.basket() == before.as_slice()
        })
    }

    fn assembler_steps() -> impl Strategy<Value = Vec<(usize, [u32; 2], [u8; 3])>> {
        let step = (
            0usize..4,
            prop::array::uniform2(0u32..5),
            prop::array::uniform3(0u8..4),
        );
        prop::collection::vec(step, 1..30)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]

        /// The counter on noisy frames counts exactly what hysteresis on the true depth counts.
        #[test]
        fn counts_follow_the_hysteresis_model(
            profile in prop::collection::vec(band(), 1..40),
            seed in any::<u64>(),
        ) {
            let (counted, expected) = count_profile(&profile, seed);
            prop_assert_eq!(counted, Ok(expected));
        }

        /// Any table contents under any lighting of the harsh range read right.
        #[test]
        fn tables_read_right_under_any_harsh_lighting(
            contents in prop::collection::vec(0u8..4, 6),
            gain in 0.5f32..1.0,
            cast in prop::array::uniform3(-0.12f32..0.12),
            offset in prop::array::uniform3(0.0f32..8.0),
            gradient in -0.2f32..0.2,
            seed in any::<u64>(),
        ) {
            let light = Illumination { gain: cast.map(|k| gain * (1.0 + k)), offset, gradient };
            match read_table(&contents, light, seed) {
                (TableVerdict::Read { reading, .. }, scene) => {
                    prop_assert_eq!(reading.slots, scene.slots)
                }
                (other, _) => prop_assert!(false, "not read: {:?}", other),
            }
        }

        /// Whatever perception reports, the assembler never panics, and a refused step leaves
        /// the tracked basket unchanged.
        #[test]
        fn the_assembler_refuses_without_side_effects(steps in assembler_steps()) {
            prop_assert!(refusals_have_no_side_effects(&steps));
        }
    }
}
