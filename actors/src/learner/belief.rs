//! The particle belief over `(state, networks)` and its rejection-sampling update
//! (docs/spec.md section 4).
//!
//! After a real step `(a, o)`: draw a particle uniformly, propose `s'` with its frozen networks
//! (known parts exact), compare the known part of the observation first (no observation-net
//! pass on a mismatch), then the sampled learned part; on acceptance the particle gets its own
//! copy of the networks and one SGD step on `(s, a, s', o)` (learning rate 0.001), until `P`
//! particles are accepted. [`BeliefSettings::sgd_steps`] above 1 (not the paper's method; the
//! README's "Learning beyond the prior") gives each such copy that many SGD steps on the same
//! tuple, each with a fresh dropout mask; 1 makes exactly the paper's draws and weights.
//!
//! The attempts are capped at `attempts_per_particle * P`. Fallback, counted in
//! [`UpdateStats`]: if some particles were accepted, the belief is refilled by resampling them
//! (duplicates share their networks, no extra SGD); if none was, the proposals whose known
//! observation part matched (or, failing that, all proposals) are kept as proposed, and each
//! still takes its SGD step on the real `o`, so the networks learn to explain what they could
//! not. Weights persist across episodes; [`Belief::reset_states`]
//! only resets states to each particle's `s0`.
//!
//! Chunks ([`BeliefSettings::update_chunks`], 1 in the paper's method): with `C > 1` the `P`
//! acceptances are split into `C` shares (`P * (c + 1) / C - P * c / C`), chunk `c` draws with
//! its own stream (the `c`-th of `C` seeds taken from the update's generator) and does all of
//! the above, fallbacks included, for its share alone; the chunks run on the cores at once and
//! their particles are joined in chunk order, so the result depends on `C`, never on the
//! number of threads.
//!
//! Representation: a particle table (per particle its state, its `s0` and the index of its
//! network set) over a [`SetStore`] of the distinct sets. The update reads the drawn
//! particles' sets in place from the current store and writes each accepted particle's
//! learned set straight into the next store, the copy fused with its SGD step; the stores
//! swap afterwards (double buffering). Resampled duplicates share their set index. Sets are
//! always held in first-use order (set `i` is first named by a particle before set `i + 1`)
//! and every held set is named by some particle. Once both stores and the update's buffers
//! exist, an update allocates nothing, unless a snapshot image still shares the spare store
//! (then the update writes into a fresh one and leaves the image's alone).

use std::sync::Arc;

use rand::Rng;
use robrl_domains::{Action, FactoredPomdp, FeatureVec};
use serde::{Deserialize, Serialize};

use super::model::{BaModel, NetsRef};
use super::store::{SetLayout, SetMemory, SetStore, StoreError};
use super::update::{ChunkBuffers, Draw, RealStep, chunk_shares, merge_particles};
use crate::filter::acceptance_rate;

/// Settings of the belief.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BeliefSettings {
    /// Number of particles `P`.
    pub particles: usize,
    /// Attempt cap per update, as a multiple of `P`.
    pub attempts_per_particle: u64,
    /// Online SGD learning rate.
    pub learning_rate: f32,
    /// SGD steps per accepted particle and real step (docs/spec.md section 4: 1).
    #[serde(default = "paper_sgd_steps")]
    pub sgd_steps: u32,
    /// Independent chunks the update's `P` acceptances are split into, each with its own
    /// random stream, run on the cores in parallel (1: the paper's draws, one stream; the
    /// result depends on the chunks, never on the threads).
    #[serde(default = "one_chunk")]
    pub update_chunks: u32,
    /// Also reject proposals whose reward differs from the real one (off in the paper's
    /// method, where only observations are evidence; an experiment for STD, where the speeds
    /// show in the waiting penalties but hardly in the observations).
    pub reward_evidence: bool,
}

/// What a real step showed: its observation, and its reward when that counts as evidence.
#[derive(Clone, Copy, Debug)]
pub struct Evidence<'a> {
    /// The real observation.
    pub obs: &'a FeatureVec,
    /// The real reward, if proposals must also match it.
    pub reward: Option<f64>,
}

impl<'a> From<&'a FeatureVec> for Evidence<'a> {
    fn from(obs: &'a FeatureVec) -> Self {
        Self { obs, reward: None }
    }
}

/// The paper's SGD steps per accepted particle.
pub const PAPER_SGD_STEPS: u32 = 1;

fn paper_sgd_steps() -> u32 {
    PAPER_SGD_STEPS
}

fn one_chunk() -> u32 {
    1
}

impl Default for BeliefSettings {
    fn default() -> Self {
        Self {
            particles: 1024,
            attempts_per_particle: 32,
            learning_rate: 0.001,
            sgd_steps: PAPER_SGD_STEPS,
            update_chunks: 1,
            reward_evidence: false,
        }
    }
}

/// What one update did.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct UpdateStats {
    /// Proposals drawn.
    pub attempts: u64,
    /// Proposals accepted (observation matched).
    pub accepted: u64,
    /// Proposals rejected on the known observation part (or the reward) alone.
    pub rejected_known: u64,
    /// The cap was hit with some accepted: refilled by resampling them.
    pub fallback_resampled: bool,
    /// The cap was hit with none accepted: unmatched proposals kept, trained on the real `o`.
    pub fallback_unmatched: bool,
}

impl UpdateStats {
    /// Accepted proposals per attempt.
    pub fn acceptance_rate(&self) -> f64 {
        acceptance_rate(self.accepted, self.attempts)
    }
}

/// A particle of the belief: its state, the `s0` it resets to, and its network set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Particle {
    /// State features.
    pub features: FeatureVec,
    /// Where the state returns at an episode start (the `s0` of its prior hypothesis).
    pub initial: FeatureVec,
    /// Index of its network set in the belief's [`SetStore`].
    pub set: u32,
    /// The prior member its networks descend from (the index it was drawn with from the
    /// prior; every update's copy keeps its parent's). Lineage only: nothing the learner or the
    /// planner does reads it, so it is not in the belief's digest.
    pub member: u16,
}

/// A particle table that does not fit its set store.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum BeliefError {
    /// A particle naming a set the store does not hold.
    #[error("particle {particle} holds network set {set} of {sets}")]
    Set {
        /// The particle.
        particle: usize,
        /// Its set index.
        set: u32,
        /// Sets in the store.
        sets: usize,
    },
    /// A set no particle names, or sets not in first-use order.
    #[error("the network sets are not in first-use order or one is unused")]
    Order,
}

/// The belief: `P` particles over a store of their distinct network sets.
#[derive(Debug)]
pub struct Belief {
    particles: Vec<Particle>,
    sets: Arc<SetStore>,
    /// The store the next update writes into (the one before `sets`), if not given away.
    spare: Option<Arc<SetStore>>,
    /// Per chunk of the update, its buffers (kept across updates).
    chunks: Vec<ChunkBuffers>,
}

impl Clone for Belief {
    /// The same particles sharing the same store (no weights copied); the clone's first
    /// update writes into a store of its own.
    fn clone(&self) -> Self {
        Self {
            particles: self.particles.clone(),
            sets: Arc::clone(&self.sets),
            spare: None,
            chunks: Vec::new(),
        }
    }
}

impl Belief {
    /// The initial belief: `P` draws from the model's prior `p(s0, w)` (the same draws as
    /// [`robrl_domains::Pomdp::sample_initial_state`] of the model: one uniform member index each).
    ///
    /// # Panics
    /// If the prior's networks are not of valid shapes (a prior is checked when loaded).
    pub fn from_prior<D: FactoredPomdp, R: Rng + ?Sized>(
        model: &BaModel<D>,
        particles: usize,
        rng: &mut R,
    ) -> Self {
        let prior = model.prior();
        let layout = SetLayout::of(&prior[0].nets).expect("a prior's networks are valid");
        let mut store = SetStore::with_capacity(Arc::new(layout), particles.max(1));
        let mut member_sets: Vec<Option<u32>> = vec![None; prior.len()];
        let particles = (0..particles)
            .map(|_| {
                let member = rng.random_range(0..prior.len());
                let state = &prior[member];
                let set = *member_sets[member].get_or_insert_with(|| {
                    store
                        .push_copy(state.nets.view())
                        .expect("one set per member, the store holds P >= members drawn")
                });
                Particle {
                    features: state.features,
                    initial: state.features,
                    set,
                    member: u16::try_from(member).unwrap_or(u16::MAX),
                }
            })
            .collect();
        Self::new(particles, Arc::new(store))
    }

    /// The belief of `particles` over `sets` (a belief restored from a snapshot): every
    /// particle must name a held set, and the sets must be in first-use order, each named.
    pub fn from_parts(particles: Vec<Particle>, sets: Arc<SetStore>) -> Result<Self, BeliefError> {
        let mut next_new = 0u32;
        for (particle, p) in particles.iter().enumerate() {
            if p.set as usize >= sets.len() {
                return Err(BeliefError::Set {
                    particle,
                    set: p.set,
                    sets: sets.len(),
                });
            }
            if p.set > next_new {
                return Err(BeliefError::Order);
            }
            if p.set == next_new {
                next_new += 1;
            }
        }
        if next_new as usize != sets.len() {
            return Err(BeliefError::Order);
        }
        Ok(Self::new(particles, sets))
    }

    fn new(particles: Vec<Particle>, sets: Arc<SetStore>) -> Self {
        Self {
            particles,
            sets,
            spare: None,
            chunks: Vec::new(),
        }
    }

    /// The particles, in order.
    pub fn particles(&self) -> &[Particle] {
        &self.particles
    }

    /// The distinct network sets, in first-use order (shared, not copied: what an image holds).
    pub fn sets(&self) -> &Arc<SetStore> {
        &self.sets
    }

    /// The networks of `particle` (`< len()`), borrowed in place.
    pub fn nets_of(&self, particle: usize) -> NetsRef<'_> {
        self.sets.nets(self.particles[particle].set)
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.particles.len()
    }

    /// `true` for an empty belief (never after construction with `P >= 1`).
    pub fn is_empty(&self) -> bool {
        self.particles.is_empty()
    }

    /// A uniformly drawn particle (a root sample for the planner).
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Particle {
        self.particles[rng.random_range(0..self.particles.len())]
    }

    /// Resets every state to its `s0`, keeping the networks (an episode start).
    pub fn reset_states(&mut self) {
        for particle in &mut self.particles {
            particle.features = particle.initial;
        }
    }

    /// Distinct network sets held (shared copies counted once).
    pub fn distinct_networks(&self) -> usize {
        self.sets.len()
    }

    /// Bytes of network parameters held (shared copies counted once, padding not counted).
    pub fn network_bytes(&self) -> usize {
        let layout = self.sets.layout();
        let per_set = layout.transition().num_params() + layout.observation().num_params();
        self.distinct_networks() * per_set * std::mem::size_of::<f32>()
    }

    /// Moves the belief's sets into `current` (a copy, sealed) and makes `spare` the store the
    /// next update writes into: memory shared with a reader (the runtime's planner), so the
    /// sets are read where they were written. Both must hold `P` sets. While nobody else holds
    /// the spare store when an update starts (a snapshot image does until it is written), the
    /// updates alternate between the two; otherwise an update writes a fresh heap store, as
    /// without shared memory.
    pub fn adopt_memory(
        &mut self,
        current: Box<dyn SetMemory>,
        spare: Box<dyn SetMemory>,
    ) -> Result<(), StoreError> {
        let capacity = self.particles.len();
        let adopted = self.sets.copy_into(capacity, current)?;
        let spare = SetStore::in_memory(Arc::clone(self.sets.layout()), capacity, spare)?;
        self.sets = Arc::new(adopted);
        self.spare = Some(Arc::new(spare));
        Ok(())
    }

    /// The store the next update writes into: the spare one when nobody else holds it and it
    /// is large enough, else a fresh one.
    fn take_spare(&mut self, capacity: usize) -> Arc<SetStore> {
        match self.spare.take() {
            Some(spare) if Arc::strong_count(&spare) == 1 && spare.capacity() >= capacity => spare,
            _ => Arc::new(SetStore::with_capacity(
                Arc::clone(self.sets.layout()),
                capacity,
            )),
        }
    }

    /// The rejection-sampling update after the real step `(action, obs)`.
    pub fn update<'e, D: FactoredPomdp, R: Rng + ?Sized>(
        &mut self,
        model: &BaModel<D>,
        action: Action,
        evidence: impl Into<Evidence<'e>>,
        settings: &BeliefSettings,
        rng: &mut R,
    ) -> UpdateStats {
        self.update_with_threads(model, action, evidence, settings, rng, cores())
    }

    /// [`Belief::update`] with its chunks on up to `threads` threads instead of one per core;
    /// the result is the same for every `threads` (tested).
    pub fn update_with_threads<'e, D: FactoredPomdp, R: Rng + ?Sized>(
        &mut self,
        model: &BaModel<D>,
        action: Action,
        evidence: impl Into<Evidence<'e>>,
        settings: &BeliefSettings,
        rng: &mut R,
        threads: usize,
    ) -> UpdateStats {
        let evidence = evidence.into();
        let target = self.particles.len();
        let shares = chunk_shares(target, settings.update_chunks);
        let mut next = self.take_spare(target);
        // Unique by `take_spare`: `make_mut` never copies here.
        let dst = Arc::make_mut(&mut next);
        dst.clear();
        if self.chunks.len() < shares.len() {
            self.chunks.resize_with(shares.len(), ChunkBuffers::default);
        }
        let draw = Draw {
            real: RealStep {
                model,
                action,
                obs: evidence.obs,
                learning_rate: settings.learning_rate,
                sgd_steps: settings.sgd_steps,
            },
            reward: evidence.reward,
            particles: &self.particles,
            src: &self.sets,
            attempts_per_particle: settings.attempts_per_particle,
        };
        let chunks = &mut self.chunks[..shares.len()];
        let (stats, filled) = draw.all(dst.regions(&shares), chunks, rng, threads);
        let shifts = dst.close_regions(&shares, &filled);
        dst.seal();
        merge_particles(&mut self.particles, chunks, &shifts);
        let previous = std::mem::replace(&mut self.sets, next);
        self.spare = Some(previous);
        stats
    }
}

/// Cores to run an update's chunks on.
fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, usize::from)
}
