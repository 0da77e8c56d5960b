//! The factored Bayes-adaptive model: a POMDP over `(state features, the particle's networks)`.
//!
//! The known parts are exact: `T_r` advances the robot and `O_r` computes the robot's part of the
//! observation (when the variant knows them). The learned parts are sampled from the particle's
//! own dropout networks, a fresh dropout mask per forward pass. A particle's networks never
//! change inside a simulated trajectory: the state carries them behind an [`Arc`], so a
//! simulation freezes them, and particles share weights until the belief update gives one its
//! own copy (copy on write).
//!
//! The model holds no mutable state, so one model is shared by every planning thread: the
//! buffers a simulated step needs ([`ModelScratch`]) are passed in by the caller (one per
//! search tree, see [`super::SetModel`]), or, for the model's own [`Pomdp`] impl, one per
//! thread.

use std::cell::RefCell;
use std::sync::Arc;

use rand::Rng;
use robrl_domains::{Action, FactoredPomdp, FeatureVec, Pomdp, Transition};
use serde::{Deserialize, Serialize};

use super::mlp::{Mlp, MlpRef, Scratch};
use super::variant::{NetSpec, TransitionTarget};

/// The learned dynamics of one particle: its transition and observation networks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParticleNets {
    /// `T_h` (or the whole transition for variants without `T_r`).
    pub transition: Mlp,
    /// `O_h` (or the whole observation for variants without `O_r`).
    pub observation: Mlp,
}

impl ParticleNets {
    /// Number of `f32` parameters of both nets.
    pub fn num_params(&self) -> usize {
        self.transition.params().len() + self.observation.params().len()
    }

    /// Both nets, borrowed.
    pub fn view(&self) -> NetsRef<'_> {
        NetsRef {
            transition: self.transition.as_ref(),
            observation: self.observation.as_ref(),
        }
    }
}

/// One particle's two networks, borrowed: from the learner's own [`ParticleNets`], or in place
/// from a shared-memory weight arena (the runtime's planner). The model samples through this
/// view only, so both give the same draws.
#[derive(Clone, Copy, Debug)]
pub struct NetsRef<'a> {
    /// `T_h` (or the whole transition).
    pub transition: MlpRef<'a>,
    /// `O_h` (or the whole observation).
    pub observation: MlpRef<'a>,
}

/// A particle: the agent's state features and the networks it believes in.
#[derive(Clone, Debug)]
pub struct BaState {
    /// State features `s`.
    pub features: FeatureVec,
    /// The particle's networks (shared until updated).
    pub nets: Arc<ParticleNets>,
}

/// Buffers reused by every proposal, so sampling the model never allocates.
#[derive(Debug, Default)]
pub struct ModelScratch {
    /// Network activations.
    pub net: Scratch,
    /// Network input.
    pub input: Vec<f32>,
    /// Sampled classes.
    pub classes: Vec<u8>,
}

/// The Bayes-adaptive model of a domain `D` under one variant.
#[derive(Debug)]
pub struct BaModel<D: FactoredPomdp> {
    domain: D,
    spec: NetSpec,
    /// The prior `p(s0, w)`: one particle per ensemble member, drawn uniformly.
    prior: Vec<BaState>,
}

thread_local! {
    /// The buffers of [`BaModel`]'s own [`Pomdp::step`], one set per thread.
    static STEP_SCRATCH: RefCell<ModelScratch> = RefCell::new(ModelScratch::default());
}

impl<D: FactoredPomdp> BaModel<D> {
    /// The model of `domain` (its known parts; its truth is never used) under `spec`, with the
    /// prior given as one particle per ensemble member (its hypothesis's `s0` and networks).
    ///
    /// # Panics
    /// If `prior` is empty.
    pub fn new(domain: D, spec: NetSpec, prior: Vec<BaState>) -> Self {
        assert!(!prior.is_empty(), "a prior has at least one member");
        Self {
            domain,
            spec,
            prior,
        }
    }

    /// The prior members.
    pub fn prior(&self) -> &[BaState] {
        &self.prior
    }

    /// The domain structure.
    pub fn domain(&self) -> &D {
        &self.domain
    }

    /// The network spec.
    pub fn spec(&self) -> &NetSpec {
        &self.spec
    }

    /// Samples `s'` from the known `T_r` (if given) and the particle's transition net, then
    /// derives the features that follow from both ([`FactoredPomdp::derive_features`]).
    pub fn sample_next<R: Rng + ?Sized>(
        &self,
        state: &FeatureVec,
        action: Action,
        nets: NetsRef<'_>,
        scratch: &mut ModelScratch,
        rng: &mut R,
    ) -> FeatureVec {
        let mut next = if self.spec.variant.knows_transition() {
            self.domain.known_transition(state, action)
        } else {
            *state
        };
        self.spec
            .encode_transition_input(state, action, &mut scratch.input);
        scratch.classes.resize(self.spec.transition.len(), 0);
        nets.transition
            .sample(&scratch.input, rng, &mut scratch.net, &mut scratch.classes);
        let t = self.domain.time_feature();
        for (&(target, _), &class) in self.spec.transition.iter().zip(&scratch.classes) {
            match target {
                TransitionTarget::Feature(i) => next.set(i, u16::from(class)),
                TransitionTarget::Duration => next.set(t, state.get(t) + u16::from(class)),
            }
        }
        self.domain.derive_features(state, &mut next);
        next
    }

    /// The known part of the observation of `s'` (zeros elsewhere).
    pub fn known_observation(&self, next: &FeatureVec) -> FeatureVec {
        let mut obs = FeatureVec::zeros(self.domain.obs_schema().len());
        if self.spec.variant.knows_observation() {
            self.domain.known_observation(next, &mut obs);
        }
        obs
    }

    /// Whether the known part of `candidate` agrees with `obs`.
    pub fn known_part_matches(&self, candidate: &FeatureVec, obs: &FeatureVec) -> bool {
        !self.spec.variant.knows_observation()
            || self
                .domain
                .known_obs_features()
                .iter()
                .all(|&i| candidate.get(i) == obs.get(i))
    }

    /// Samples the learned part of the observation into `obs`.
    #[allow(clippy::too_many_arguments)]
    pub fn sample_observation<R: Rng + ?Sized>(
        &self,
        state: &FeatureVec,
        action: Action,
        next: &FeatureVec,
        nets: NetsRef<'_>,
        obs: &mut FeatureVec,
        scratch: &mut ModelScratch,
        rng: &mut R,
    ) {
        self.spec
            .encode_observation_input(state, action, next, &mut scratch.input);
        scratch.classes.resize(self.spec.observation.len(), 0);
        nets.observation
            .sample(&scratch.input, rng, &mut scratch.net, &mut scratch.classes);
        for (&(i, _), &class) in self.spec.observation.iter().zip(&scratch.classes) {
            obs.set(i, u16::from(class));
        }
    }
}

impl<D: FactoredPomdp> BaModel<D> {
    /// One simulated step from `state` under the particle networks `nets` (frozen): the known
    /// parts exact, the learned parts sampled, with the caller's buffers `scratch`. Every
    /// planning path goes through here.
    pub fn step_features<R: Rng + ?Sized>(
        &self,
        state: &FeatureVec,
        action: Action,
        nets: NetsRef<'_>,
        scratch: &mut ModelScratch,
        rng: &mut R,
    ) -> Transition<FeatureVec, FeatureVec> {
        let next = self.sample_next(state, action, nets, scratch, rng);
        let mut obs = self.known_observation(&next);
        self.sample_observation(state, action, &next, nets, &mut obs, scratch, rng);
        Transition {
            reward: self.domain.reward(state, action, &next),
            terminal: self.domain.is_terminal(&next),
            state: next,
            obs,
        }
    }
}

impl<D: FactoredPomdp> Pomdp for BaModel<D> {
    type State = BaState;
    type Obs = FeatureVec;

    fn num_actions(&self) -> usize {
        self.domain.num_actions()
    }

    fn discount(&self) -> f64 {
        self.domain.discount()
    }

    fn horizon(&self) -> usize {
        self.domain.horizon()
    }

    /// Draws `(s0, w)` from the prior: a uniformly drawn ensemble member.
    fn sample_initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> BaState {
        self.prior[rng.random_range(0..self.prior.len())].clone()
    }

    fn step<R: Rng + ?Sized>(
        &self,
        state: &BaState,
        action: Action,
        rng: &mut R,
    ) -> Transition<BaState, FeatureVec> {
        let step = STEP_SCRATCH.with_borrow_mut(|scratch| {
            self.step_features(&state.features, action, state.nets.view(), scratch, rng)
        });
        Transition {
            state: BaState {
                features: step.state,
                nets: Arc::clone(&state.nets),
            },
            obs: step.obs,
            reward: step.reward,
            terminal: step.terminal,
        }
    }

    /// The domain's rollout policy on the particle's features.
    fn rollout_action<R: Rng + ?Sized>(&self, state: &BaState, rng: &mut R) -> Action {
        self.domain.rollout_policy(&state.features, rng)
    }

    fn action_name(&self, action: Action) -> String {
        self.domain.action_name(action)
    }
}
