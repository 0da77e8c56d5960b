//! The Bayesian learner: dropout networks, the factored Bayes-adaptive model, the particle
//! belief and its rejection-sampling update, prior ensembles, the learning agent, and the online
//! learner of a run ([`LearnerCore`], what the runtime's learner actor runs).

pub mod agent;
pub mod belief;
pub mod digest;
pub mod image;
pub mod mlp;
pub mod model;
pub mod online;
pub mod prior;
pub mod sets;
pub mod store;
mod update;
pub mod variant;

pub use belief::{Belief, BeliefError, BeliefSettings, Evidence, Particle, UpdateStats};
pub use image::{ImageError, LearnerImage, ParticleImage};
pub use model::{BaModel, BaState, NetsRef, ParticleNets};
pub use online::{LearnerCore, StepReport};
pub use sets::{BeliefSets, BeliefView, SetModel, SetState, plan_on, plan_with_root, tree_rng};
pub use store::{SetLayout, SetMemory, SetStore, SharedSets, StoreError};
pub use variant::{NetSpec, Variant};
