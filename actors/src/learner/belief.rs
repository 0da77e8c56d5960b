//! The particle belief over `(state, networks)` and its rejection-sampling update
//! (docs/spec.md section 4).
//!
//! After a real step `(a, o)`: draw a particle uniformly, propose `s'` with its frozen networks
//! (known parts exact), compare the known part of the observation first (no observation-net
//! pass on a mismatch), then the sampled learned part; on acceptance the particle gets its own
//! copy of the networks and one SGD step on `(s, a, s', o)` (learning rate 0.001), until `P`
//! particles are accepted.
//!
//! The attempts are capped at `attempts_per_particle * P`. Fallback, counted in
//! [`UpdateStats`]: if some particles were accepted, the belief is refilled by resampling them
//! (duplicates share their networks, no extra SGD); if none was, the proposals whose known
//! observation part matched (or, failing that, all proposals) are kept as proposed, and each
//! still takes its SGD step on the real `o`, so the networks learn to explain what they could
//! not. Weights persist across episodes; [`Belief::reset_states`]
//! only resets states to each particle's `s0`.

use std::sync::Arc;

use rand::Rng;
use robrl_domains::{Action, FactoredPomdp, FeatureVec, Pomdp};
use serde::{Deserialize, Serialize};

use super::model::{BaModel, BaState, ModelScratch, ParticleNets};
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

impl Default for BeliefSettings {
    fn default() -> Self {
        Self {
            particles: 1024,
            attempts_per_particle: 32,
            learning_rate: 0.001,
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

/// A particle of the belief: its state, its networks, and the `s0` it resets to.
#[derive(Clone, Debug)]
pub struct Particle {
    /// State and networks.
    pub state: BaState,
    /// Where the state returns at an episode start (the `s0` of its prior hypothesis).
    pub initial: FeatureVec,
}

/// The belief: `P` particles with their own networks.
#[derive(Clone, Debug)]
pub struct Belief {
    particles: Vec<Particle>,
}

impl Belief {
    /// The initial belief: `P` draws from the model's prior `p(s0, w)`.
    pub fn from_prior<D: FactoredPomdp, R: Rng + ?Sized>(
        model: &BaModel<D>,
        particles: usize,
        rng: &mut R,
    ) -> Self {
        let particles = (0..particles)
            .map(|_| {
                let state = model.sample_initial_state(rng);
                Particle {
                    initial: state.features,
                    state,
                }
            })
            .collect();
        Self { particles }
    }

    /// The belief of `particles`, in that order (a belief restored from a snapshot).
    pub fn from_particles(particles: Vec<Particle>) -> Self {
        Self { particles }
    }

    /// The particles.
    pub fn particles(&self) -> &[Particle] {
        &self.particles
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.particles.len()
    }

    /// `true` for an empty belief (never after construction with `P >= 1`).
    pub fn is_empty(&self) -> bool {
        self.particles.is_empty()
    }

    /// A uniformly drawn particle's state (a root sample for the planner).
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> BaState {
        self.particles[rng.random_range(0..self.particles.len())]
            .state
            .clone()
    }

    /// Resets every state to its `s0`, keeping the networks (an episode start).
    pub fn reset_states(&mut self) {
        for particle in &mut self.particles {
            particle.state.features = particle.initial;
        }
    }

    /// Distinct network sets held (shared copies counted once).
    pub fn distinct_networks(&self) -> usize {
        let mut pointers: Vec<*const ParticleNets> = self
            .particles
            .iter()
            .map(|p| Arc::as_ptr(&p.state.nets))
            .collect();
        pointers.sort_unstable();
        pointers.dedup();
        pointers.len()
    }

    /// Bytes of network parameters held (shared copies counted once).
    pub fn network_bytes(&self) -> usize {
        let per_set = self
            .particles
            .first()
            .map_or(0, |p| p.state.nets.num_params());
        self.distinct_networks() * per_set * std::mem::size_of::<f32>()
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
        let evidence = evidence.into();
        let obs = evidence.obs;
        let real = RealStep {
            model,
            action,
            obs,
            learning_rate: settings.learning_rate,
        };
        let target = self.particles.len();
        let cap = settings
            .attempts_per_particle
            .saturating_mul(target as u64)
            .max(1);
        let mut scratch = ModelScratch::default();
        let mut stats = UpdateStats::default();
        let mut accepted: Vec<Particle> = Vec::with_capacity(target);
        // Proposals kept for the unmatched fallback: (particle index, s'), known part matching first.
        let mut matched_known: Vec<(usize, FeatureVec)> = Vec::new();
        let mut unmatched: Vec<(usize, FeatureVec)> = Vec::new();
        while accepted.len() < target && stats.attempts < cap {
            stats.attempts += 1;
            let index = rng.random_range(0..self.particles.len());
            let particle = &self.particles[index];
            let s = &particle.state.features;
            let nets = particle.state.nets.view();
            let next = model.sample_next(s, action, nets, &mut scratch, rng);
            let mut candidate = model.known_observation(&next);
            let reward_differs = evidence
                .reward
                .is_some_and(|r| model.domain().reward(s, action, &next) != r);
            if reward_differs || !model.known_part_matches(&candidate, obs) {
                stats.rejected_known += 1;
                if unmatched.len() < target {
                    unmatched.push((index, next));
                }
                continue;
            }
            model.sample_observation(s, action, &next, nets, &mut candidate, &mut scratch, rng);
            if candidate == *obs {
                accepted.push(real.learned(&self.particles[index], next, &mut scratch, rng));
            } else if matched_known.len() < target {
                matched_known.push((index, next));
            }
        }
        stats.accepted = accepted.len() as u64;
        if accepted.is_empty() {
            stats.fallback_unmatched = true;
            let pool = if matched_known.is_empty() {
                unmatched
            } else {
                matched_known
            };
            for (index, next) in pool {
                accepted.push(real.learned(&self.particles[index], next, &mut scratch, rng));
            }
        }
        if accepted.len() < target {
            stats.fallback_resampled |= !stats.fallback_unmatched;
            let distinct = accepted.len();
            while accepted.len() < target {
                let copy = accepted[rng.random_range(0..distinct)].clone();
                accepted.push(copy);
            }
        }
        self.particles = accepted;
        stats
    }
}

/// The real step `(a, o)` of one update, which every accepted or kept proposal learns from.
struct RealStep<'a, D: FactoredPomdp> {
    model: &'a BaModel<D>,
    action: Action,
    obs: &'a FeatureVec,
    learning_rate: f32,
}

impl<D: FactoredPomdp> RealStep<'_, D> {
    /// `particle` moved to `next`, with its own copy of the networks after one SGD step on
    /// `(s, a, s', o)` (the transition net, then the observation net).
    fn learned<R: Rng + ?Sized>(
        &self,
        particle: &Particle,
        next: FeatureVec,
        scratch: &mut ModelScratch,
        rng: &mut R,
    ) -> Particle {
        let state = &particle.state.features;
        let mut own = ParticleNets::clone(&particle.state.nets);
        let (lr, spec) = (self.learning_rate, self.model.spec());
        spec.encode_transition_input(state, self.action, &mut scratch.input);
        spec.encode_transition_targets(state, &next, &mut scratch.classes);
        own.transition
            .sgd_step(&scratch.input, &scratch.classes, lr, rng, &mut scratch.net);
        spec.encode_observation_input(state, self.action, &next, &mut scratch.input);
        spec.encode_observation_targets(self.obs, &mut scratch.classes);
        own.observation
            .sgd_step(&scratch.input, &scratch.classes, lr, rng, &mut scratch.net);
        Particle {
            state: BaState {
                features: next,
                nets: Arc::new(own),
            },
            initial: particle.initial,
        }
    }
}
