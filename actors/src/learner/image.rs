//! The image of a learner: everything a [`super::LearnerCore`] holds that decides what it does
//! next, as plain data, so it can be written to disk (the runtime's belief snapshots) and a
//! learner rebuilt from it without replaying the steps that led there.
//!
//! What it holds: the episodes' bookkeeping ([`EpisodeBook`]: cursor, returns, the running
//! episode's rewards, simulations and deadline misses), the particles in order (each its state,
//! its `initial` state and the index of its network set) and the distinct network sets, each
//! once, in first-use order (particles sharing networks in the belief share one set in the
//! image). Nothing else of the core decides anything: the model and the settings come from
//! the prior and the config, the update's randomness from `(run, episode, step)`.
//!
//! Guarantees: [`LearnerImage::of`] borrows nothing and copies no weights (the sets are the
//! belief's own store, shared: the belief's next updates write into other stores); [`LearnerImage::check`] refuses, with a typed [`ImageError`], an image
//! whose particle count, set indices, network shapes, state lengths or feature values do not
//! fit the run, so a learner restored from a checked image never indexes out of bounds.

use std::sync::Arc;

use robrl_domains::{FeatureSpec, FeatureVec};

use super::belief::{Belief, BeliefError, Particle};
use super::mlp::MlpShape;
use super::store::SetStore;
use crate::episode::{BookMismatch, EpisodeBook};

/// One particle of an image: its state, its `s0`, and which network set it holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticleImage {
    /// Index into [`LearnerImage::sets`].
    pub set: u32,
    /// The state features.
    pub state: FeatureVec,
    /// The state it resets to at an episode start.
    pub initial: FeatureVec,
    /// The prior member its networks descend from ([`Particle::member`]).
    pub member: u16,
}

/// The whole state of a learner (see the module doc).
#[derive(Clone, Debug)]
pub struct LearnerImage {
    /// The episodes' bookkeeping.
    pub book: EpisodeBook,
    /// The distinct network sets, in first-use order.
    pub sets: Arc<SetStore>,
    /// The particles, in belief order.
    pub particles: Vec<ParticleImage>,
}

/// An image that does not fit the run it is restored into.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ImageError {
    /// Another particle count than the run's.
    #[error("{found} particles, the run has {expected}")]
    Particles {
        /// The image's.
        found: usize,
        /// The run's.
        expected: usize,
    },
    /// A particle naming a network set that is not there.
    #[error("particle {particle} holds network set {set} of {sets}")]
    Set {
        /// The particle.
        particle: usize,
        /// Its set index.
        set: u32,
        /// Sets in the image.
        sets: usize,
    },
    /// A network of another shape than the prior's.
    #[error("network set {set}: a {role} network of another shape than the prior's")]
    Shape {
        /// The set.
        set: usize,
        /// `transition` or `observation`.
        role: &'static str,
    },
    /// A state of another length than the domain's.
    #[error("particle {particle}: {found} state features, the domain has {expected}")]
    StateLength {
        /// The particle.
        particle: usize,
        /// Its features.
        found: usize,
        /// The domain's.
        expected: usize,
    },
    /// A feature value out of its range.
    #[error("particle {particle}: feature {index} is {value}, must be below {limit}")]
    StateRange {
        /// The particle.
        particle: usize,
        /// The feature.
        index: usize,
        /// Its value.
        value: u16,
        /// Its cardinality.
        limit: u16,
    },
    /// Sets not in first-use order, or one no particle names.
    #[error("the network sets are not in first-use order or one is unused")]
    SetOrder,
    /// The bookkeeping is of another run or inconsistent.
    #[error(transparent)]
    Book(#[from] BookMismatch),
    /// The image is further on than the run's episodes.
    #[error("the image is at episode {episode}, the run has {episodes}")]
    BeyondRun {
        /// The episode awaited in the image.
        episode: u64,
        /// The run's episodes.
        episodes: u64,
    },
}

/// What an image is checked against: the run's particle count, the prior's network shapes and
/// the domain's state schema.
#[derive(Clone, Copy, Debug)]
pub struct ImageFit<'a> {
    /// Particles of the run.
    pub particles: usize,
    /// The transition network's shape.
    pub transition: &'a MlpShape,
    /// The observation network's shape.
    pub observation: &'a MlpShape,
    /// The domain's state features.
    pub schema: &'a [FeatureSpec],
}

impl LearnerImage {
    /// The image of `belief` and `book` (the belief's network sets shared, not copied).
    pub fn of(belief: &Belief, book: &EpisodeBook) -> Self {
        // The belief holds its sets in first-use order, so its set indices are the image's.
        let particles = belief
            .particles()
            .iter()
            .map(|p| ParticleImage {
                set: p.set,
                state: p.features,
                initial: p.initial,
                member: p.member,
            })
            .collect();
        Self {
            book: book.clone(),
            sets: Arc::clone(belief.sets()),
            particles,
        }
    }

    /// Checks that the image fits the run (see [`ImageFit`]); the book is checked by the
    /// caller, who knows the run's seed and domain.
    pub fn check(&self, fit: &ImageFit<'_>) -> Result<(), ImageError> {
        if self.particles.len() != fit.particles {
            return Err(ImageError::Particles {
                found: self.particles.len(),
                expected: fit.particles,
            });
        }
        // Every set of a store has the store's layout.
        let layout = self.sets.layout();
        if layout.transition() != fit.transition {
            return Err(ImageError::Shape {
                set: 0,
                role: "transition",
            });
        }
        if layout.observation() != fit.observation {
            return Err(ImageError::Shape {
                set: 0,
                role: "observation",
            });
        }
        for (particle, p) in self.particles.iter().enumerate() {
            if p.set as usize >= self.sets.len() {
                return Err(ImageError::Set {
                    particle,
                    set: p.set,
                    sets: self.sets.len(),
                });
            }
            for features in [&p.state, &p.initial] {
                check_features(particle, features, fit.schema)?;
            }
        }
        Ok(())
    }

    /// The belief of the image (over the image's store, shared); a particle naming a missing
    /// set, or sets out of first-use order, are refused.
    pub fn belief(&self) -> Result<Belief, ImageError> {
        let particles = self
            .particles
            .iter()
            .map(|p| Particle {
                features: p.state,
                initial: p.initial,
                set: p.set,
                member: p.member,
            })
            .collect();
        Belief::from_parts(particles, Arc::clone(&self.sets)).map_err(|e| match e {
            BeliefError::Set {
                particle,
                set,
                sets,
            } => ImageError::Set {
                particle,
                set,
                sets,
            },
            BeliefError::Order => ImageError::SetOrder,
        })
    }
}

fn check_features(
    particle: usize,
    features: &FeatureVec,
    schema: &[FeatureSpec],
) -> Result<(), ImageError> {
    if features.len() != schema.len() {
        return Err(ImageError::StateLength {
            particle,
            found: features.len(),
            expected: schema.len(),
        });
    }
    match features
        .as_slice()
        .iter()
        .zip(schema)
        .enumerate()
        .find(|(_, (value, spec))| **value >= spec.cardinality)
    {
        Some((index, (&value, spec))) => Err(ImageError::StateRange {
            particle,
            index,
            value,
            limit: spec.cardinality,
        }),
        None => Ok(()),
    }
}
