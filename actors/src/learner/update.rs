//! One belief update's draws, in chunks (see [`super::belief`]'s module doc): the rejection
//! loop and its fallbacks for one chunk's share of the `P` acceptances ([`Draw::chunk`]),
//! all chunks of an update on up to as many threads as chunks ([`Draw::all`]), and the join
//! of their particles in chunk order ([`merge_particles`]).
//!
//! Guarantees: one chunk draws exactly what the paper's update draws, from the caller's
//! generator; with several, chunk `c` draws from `Pcg64Mcg` seeded by the `c`-th of the
//! seeds taken in order from the caller's generator, writes only its own region of the next
//! store and reads only the current one, so the chunks are independent and their result is
//! the same on any number of threads.

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use robrl_domains::{Action, FactoredPomdp, FeatureVec};

use super::belief::{Particle, UpdateStats};
use super::mlp::{MlpMut, MlpShape};
use super::model::{BaModel, ModelScratch};
use super::store::{Region, SetStore};

/// The shares of `P` acceptances of `chunks` chunks (at least 1, at most `P`, at least one
/// chunk): `P * (c + 1) / C - P * c / C`.
pub(super) fn chunk_shares(particles: usize, chunks: u32) -> Vec<usize> {
    let c = (chunks.max(1) as usize).min(particles.max(1));
    (0..c)
        .map(|i| particles * (i + 1) / c - particles * i / c)
        .collect()
}

/// Buffers of one chunk, kept across updates so a warm update allocates nothing.
#[derive(Debug, Default)]
pub(super) struct ChunkBuffers {
    scratch: ModelScratch,
    accepted: Vec<Particle>,
    /// Proposals kept for the unmatched fallback: (particle index, s'), known part matching first.
    matched_known: Vec<(usize, FeatureVec)>,
    unmatched: Vec<(usize, FeatureVec)>,
}

/// One chunk's work: its region of the next store, its buffers and its seed.
type Job<'r, 'b> = (Region<'r>, &'b mut ChunkBuffers, u64);

/// What every chunk of one update reads: the real step, the current particles and sets.
pub(super) struct Draw<'a, D: FactoredPomdp> {
    pub(super) real: RealStep<'a, D>,
    /// The real reward, when proposals must match it.
    pub(super) reward: Option<f64>,
    pub(super) particles: &'a [Particle],
    pub(super) src: &'a SetStore,
    pub(super) attempts_per_particle: u64,
}

impl<D: FactoredPomdp> Draw<'_, D> {
    /// Every chunk, one per region (and buffer): the first from `rng` itself when there is one
    /// chunk, else each from its own seed drawn from `rng`; on up to `threads` threads.
    /// Returns the summed statistics and the sets each region holds.
    pub(super) fn all<R: Rng + ?Sized>(
        &self,
        regions: Vec<Region<'_>>,
        chunks: &mut [ChunkBuffers],
        rng: &mut R,
        threads: usize,
    ) -> (UpdateStats, Vec<usize>) {
        let mut regions = regions;
        if let ([region], [buffers]) = (&mut regions[..], &mut *chunks) {
            let stats = self.chunk(region, buffers, rng);
            return (stats, vec![region.len()]);
        }
        let seeds: Vec<u64> = chunks.iter().map(|_| rng.next_u64()).collect();
        let jobs: Vec<Job<'_, '_>> = regions
            .into_iter()
            .zip(chunks.iter_mut())
            .zip(seeds)
            .map(|((region, buffers), seed)| (region, buffers, seed))
            .collect();
        let groups = threads.clamp(1, jobs.len());
        let mut by_group: Vec<Vec<(usize, Job<'_, '_>)>> =
            (0..groups).map(|_| Vec::new()).collect();
        for (c, job) in jobs.into_iter().enumerate() {
            by_group[c % groups].push((c, job));
        }
        let run = |group: Vec<(usize, Job<'_, '_>)>| {
            group
                .into_iter()
                .map(|(c, (mut region, buffers, seed))| {
                    let mut rng = Pcg64Mcg::seed_from_u64(seed);
                    let stats = self.chunk(&mut region, buffers, &mut rng);
                    (c, stats, region.len())
                })
                .collect::<Vec<_>>()
        };
        let mut done = std::thread::scope(|scope| {
            let mut groups = by_group.into_iter();
            let own = groups.next().unwrap_or_default();
            let workers: Vec<_> = groups.map(|g| scope.spawn(move || run(g))).collect();
            let mut done = run(own);
            for worker in workers {
                match worker.join() {
                    Ok(more) => done.extend(more),
                    Err(panic) => std::panic::resume_unwind(panic),
                }
            }
            done
        });
        done.sort_by_key(|&(c, _, _)| c);
        let mut total = UpdateStats::default();
        let mut filled = Vec::with_capacity(done.len());
        for (_, stats, len) in done {
            total.attempts += stats.attempts;
            total.accepted += stats.accepted;
            total.rejected_known += stats.rejected_known;
            total.fallback_resampled |= stats.fallback_resampled;
            total.fallback_unmatched |= stats.fallback_unmatched;
            filled.push(len);
        }
        (total, filled)
    }
}

impl<D: FactoredPomdp> Draw<'_, D> {
    /// One chunk: draws particles uniformly and proposes until `region`'s share is accepted
    /// or `attempts_per_particle` times the share were drawn, then the fallbacks; leaves the
    /// chunk's particles in `buffers.accepted` (their sets in `region`).
    fn chunk<R: Rng + ?Sized>(
        &self,
        region: &mut Region<'_>,
        buffers: &mut ChunkBuffers,
        rng: &mut R,
    ) -> UpdateStats {
        let Self {
            real,
            reward,
            particles,
            src,
            ..
        } = self;
        let (model, action, obs) = (real.model, real.action, real.obs);
        let target = region.capacity();
        let cap = self
            .attempts_per_particle
            .saturating_mul(target as u64)
            .max(1);
        let ChunkBuffers {
            scratch,
            accepted,
            matched_known,
            unmatched,
        } = buffers;
        accepted.clear();
        matched_known.clear();
        unmatched.clear();
        let mut stats = UpdateStats::default();
        while accepted.len() < target && stats.attempts < cap {
            stats.attempts += 1;
            let index = rng.random_range(0..particles.len());
            let particle = &particles[index];
            let s = &particle.features;
            let nets = src.nets(particle.set);
            let next = model.sample_next(s, action, nets, scratch, rng);
            let mut candidate = model.known_observation(&next);
            let reward_differs =
                reward.is_some_and(|r| model.domain().reward(s, action, &next) != r);
            if reward_differs || !model.known_part_matches(&candidate, obs) {
                stats.rejected_known += 1;
                if unmatched.len() < target {
                    unmatched.push((index, next));
                }
                continue;
            }
            model.sample_observation(s, action, &next, nets, &mut candidate, scratch, rng);
            if candidate == *obs {
                accepted.push(real.learned(particle, next, src, region, scratch, rng));
            } else if matched_known.len() < target {
                matched_known.push((index, next));
            }
        }
        stats.accepted = accepted.len() as u64;
        if accepted.is_empty() {
            stats.fallback_unmatched = true;
            let pool = if matched_known.is_empty() {
                &*unmatched
            } else {
                &*matched_known
            };
            for &(index, next) in pool {
                accepted.push(real.learned(&particles[index], next, src, region, scratch, rng));
            }
        }
        if accepted.len() < target {
            stats.fallback_resampled |= !stats.fallback_unmatched;
            let distinct = accepted.len();
            while accepted.len() < target {
                let copy = accepted[rng.random_range(0..distinct)];
                accepted.push(copy);
            }
        }
        stats
    }
}

/// Joins the chunks' particles in chunk order into `particles` (their set indices moved down
/// by the region's `shifts`). One chunk: its particles are swapped in, nothing copied.
pub(super) fn merge_particles(
    particles: &mut Vec<Particle>,
    chunks: &mut [ChunkBuffers],
    shifts: &[u32],
) {
    if let [only] = chunks {
        std::mem::swap(particles, &mut only.accepted);
        return;
    }
    particles.clear();
    for (chunk, &shift) in chunks.iter().zip(shifts) {
        particles.extend(chunk.accepted.iter().map(|p| Particle {
            set: p.set - shift,
            ..*p
        }));
    }
}

/// The real step `(a, o)` of one update, which every accepted or kept proposal learns from.
pub(super) struct RealStep<'a, D: FactoredPomdp> {
    pub(super) model: &'a BaModel<D>,
    pub(super) action: Action,
    pub(super) obs: &'a FeatureVec,
    pub(super) learning_rate: f32,
    pub(super) sgd_steps: u32,
}

impl<D: FactoredPomdp> RealStep<'_, D> {
    /// `particle` moved to `next`, with a new set of its own in `dst`: its networks from `src`
    /// after one SGD step on `(s, a, s', o)` (the transition net, then the observation net),
    /// each written once; then `sgd_steps - 1` more steps in place on the same tuple (the
    /// transition net's, then the observation net's).
    fn learned<R: Rng + ?Sized>(
        &self,
        particle: &Particle,
        next: FeatureVec,
        src: &SetStore,
        dst: &mut Region<'_>,
        scratch: &mut ModelScratch,
        rng: &mut R,
    ) -> Particle {
        let state = &particle.features;
        let from = src.nets(particle.set);
        let (set, floats) = dst
            .push()
            .expect("a chunk's region holds its share and the chunk makes at most that many");
        let layout = src.layout();
        let (transition, observation) = layout.split_mut(floats);
        let (lr, spec) = (self.learning_rate, self.model.spec());
        spec.encode_transition_input(state, self.action, &mut scratch.input);
        spec.encode_transition_targets(state, &next, &mut scratch.classes);
        from.transition.sgd_step_into(
            &scratch.input,
            &scratch.classes,
            lr,
            rng,
            &mut scratch.net,
            transition,
        );
        more_steps(
            layout.transition(),
            transition,
            self.sgd_steps,
            lr,
            scratch,
            rng,
        );
        spec.encode_observation_input(state, self.action, &next, &mut scratch.input);
        spec.encode_observation_targets(self.obs, &mut scratch.classes);
        from.observation.sgd_step_into(
            &scratch.input,
            &scratch.classes,
            lr,
            rng,
            &mut scratch.net,
            observation,
        );
        more_steps(
            layout.observation(),
            observation,
            self.sgd_steps,
            lr,
            scratch,
            rng,
        );
        Particle {
            features: next,
            initial: particle.initial,
            set,
            member: particle.member,
        }
    }
}

/// Steps 2..=`sgd_steps` of one network on the sample in `scratch` (input and classes), in place.
fn more_steps<R: Rng + ?Sized>(
    shape: &MlpShape,
    params: &mut [f32],
    sgd_steps: u32,
    lr: f32,
    scratch: &mut ModelScratch,
    rng: &mut R,
) {
    if sgd_steps <= 1 {
        return;
    }
    let mut net = MlpMut::new(shape, params).expect("a set of the layout has its shapes");
    for _ in 1..sgd_steps {
        net.sgd_step(&scratch.input, &scratch.classes, lr, rng, &mut scratch.net);
    }
}
