//! Perception throughput: depth frames counted and RGB frames read per second on one core,
//! on frames of the harsh nuisance setting (rendered once and replayed with new headers, so
//! rendering is outside the measured loop); and, separately, the cameras' rendering cost.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use robrl_actors::camera::{
    DEPTH_HEIGHT, DEPTH_PIXELS, DEPTH_WIDTH, DepthScene, Illumination, NuisanceConfig,
    PersonInView, RGB_BYTES, RGB_HEIGHT, RGB_WIDTH, TableLayout, TableRenderer, render_depth,
};
use robrl_actors::perception::{
    FrameMeta, StepCounter, StepCounterConfig, TableDetector, TableDetectorConfig,
};

const FRAMES: usize = 16;
const PERIOD_NS: u64 = 33_333_333;

fn depth_frames() -> Vec<Vec<u16>> {
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    let noise = NuisanceConfig::harsh().depth;
    (0..FRAMES)
        .map(|i| {
            let scene = DepthScene {
                person: (i % 2 == 0).then_some(PersonInView {
                    center_x: 80.0,
                    depth_mm: 450 + 100 * i as u16,
                }),
                ..DepthScene::EMPTY
            };
            let mut frame = vec![0u16; DEPTH_PIXELS];
            render_depth(&scene, &noise, &mut rng, &mut frame).expect("size");
            frame
        })
        .collect()
}

fn rgb_frames() -> Vec<Vec<u8>> {
    let mut rng = Pcg64Mcg::seed_from_u64(2);
    let layout = TableLayout::new(3, 2).expect("STD table");
    let mut renderer = TableRenderer::new(layout);
    let noise = NuisanceConfig::harsh().rgb;
    let light = Illumination {
        gain: [0.8, 0.85, 0.9],
        offset: [5.0, 4.0, 6.0],
        gradient: 0.1,
    };
    (0..FRAMES)
        .map(|_| {
            let mut frame = vec![0u8; RGB_BYTES];
            renderer
                .render(&layout.full_table(), &light, &noise, &mut rng, &mut frame)
                .expect("size");
            frame
        })
        .collect()
}

fn bench_depth(c: &mut Criterion) {
    let frames = depth_frames();
    let mut counter = StepCounter::new(StepCounterConfig::default(), 1).expect("valid");
    counter.watch(Some(0), 0).expect("human 0");
    let mut seq = 0u64;
    let mut group = c.benchmark_group("perception");
    group.throughput(Throughput::Elements(1));
    group.bench_function("depth_frame_step_counter", |b| {
        b.iter(|| {
            seq += 1;
            let frame = &frames[seq as usize % FRAMES];
            let meta = FrameMeta {
                seq,
                timestamp_ns: seq * PERIOD_NS,
            };
            black_box(counter.process(meta, DEPTH_WIDTH, DEPTH_HEIGHT, black_box(frame)))
        })
    });
    let frames = rgb_frames();
    let layout = TableLayout::new(3, 2).expect("STD table");
    let mut detector = TableDetector::new(TableDetectorConfig::default(), layout).expect("valid");
    group.bench_function("rgb_frame_table_detector", |b| {
        b.iter(|| {
            seq += 1;
            let frame = &frames[seq as usize % FRAMES];
            let meta = FrameMeta {
                seq,
                timestamp_ns: seq * PERIOD_NS,
            };
            black_box(detector.process(meta, RGB_WIDTH, RGB_HEIGHT, black_box(frame)))
        })
    });
    group.finish();
}

fn bench_rendering(c: &mut Criterion) {
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    let nuisance = NuisanceConfig::harsh();
    let mut group = c.benchmark_group("camera");
    group.throughput(Throughput::Elements(1));
    let scene = DepthScene {
        person: Some(PersonInView {
            center_x: 80.0,
            depth_mm: 600,
        }),
        ..DepthScene::EMPTY
    };
    let mut depth = vec![0u16; DEPTH_PIXELS];
    group.bench_function("render_depth_frame", |b| {
        b.iter(|| render_depth(black_box(&scene), &nuisance.depth, &mut rng, &mut depth))
    });
    let layout = TableLayout::new(3, 2).expect("STD table");
    let mut renderer = TableRenderer::new(layout);
    let table = layout.full_table();
    let mut rgb = vec![0u8; RGB_BYTES];
    group.bench_function("render_rgb_frame", |b| {
        b.iter(|| {
            renderer.render(
                black_box(&table),
                &Illumination::NOMINAL,
                &nuisance.rgb,
                &mut rng,
                &mut rgb,
            )
        })
    });
    group.finish();
}

criterion_group!(benches, bench_depth, bench_rendering);
criterion_main!(benches);
