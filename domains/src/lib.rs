//! # robrl-domains
//!
//! The problems robrl solves, and the vocabulary to state new ones:
//!
//! - [`Pomdp`]: a generative POMDP (initial-state sampling and `step(s, a, rng)`), the trait
//!   every planner plans on. Implement it for your own problem outside robrl and plan on it
//!   with `robrl_actors::planner` (see the example there).
//! - [`FactoredPomdp`]: the paper's factored view, the known robot dynamics `T_r` and
//!   observation `O_r`, which features are learned, and the prior over hypotheses.
//! - [`SimulatedDomain`]: a factored domain on the shared [`workspace`] simulation; its
//!   [`Pomdp`] is one impl for every such domain (execute the macro-action, then conclude).
//! - [`Otd`] (Ordered-Tools-Delivery) and [`Speedy`] (Speedy-Tools-Delivery), exactly as
//!   `docs/spec.md` sections 1-3 pin them down, on the shared [`workspace`] simulation.
//! - [`optimum()`]: the exact optimal return of a deterministic truth, by dynamic programming.
//! - [`DomainError`]: why a domain cannot be built from user input.
//!
//! Nothing here does I/O, reads a clock or owns a random generator.

pub mod error;
pub mod factored;
pub mod features;
pub mod optimum;
pub mod otd;
pub mod pomdp;
pub mod simulated;
pub mod speedy;
pub mod workspace;

pub use error::DomainError;
pub use factored::FactoredPomdp;
pub use features::{FeatureSpec, FeatureVec, MAX_FEATURES, TooManyFeatures};
pub use optimum::{Optimum, OptimumError, optimum, optimum_by};
pub use otd::{Otd, permutations};
pub use pomdp::{Action, Pomdp, Transition, discounted_return};
pub use simulated::SimulatedDomain;
pub use speedy::Speedy;
