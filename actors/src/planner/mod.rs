//! The planner: POMCP, anytime under a budget, generic over any [`robrl_domains::Pomdp`].
//!
//! An outside crate plans on its own problem by implementing `Pomdp` and calling
//! [`Pomcp::search`] with a root belief sampler; nothing in robrl needs to change. Several trees
//! on several threads, merged deterministically: [`Forest`].
//!
//! ```
//! use rand::{Rng, SeedableRng};
//! use rand_pcg::Pcg64Mcg;
//! use robrl_actors::clock::MonotonicClock;
//! use robrl_actors::planner::{Pomcp, PomcpConfig};
//! use robrl_domains::{Action, Pomdp, Transition};
//!
//! /// The tiger problem: listen (0) for a noisy hint, or open the left (1) or right (2) door.
//! struct Tiger;
//!
//! impl Pomdp for Tiger {
//!     type State = bool; // tiger behind the left door?
//!     type Obs = u8; // 0: heard left, 1: heard right, 2: nothing
//!     fn num_actions(&self) -> usize { 3 }
//!     fn discount(&self) -> f64 { 0.95 }
//!     fn horizon(&self) -> usize { 10 }
//!     fn sample_initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> bool { rng.random() }
//!     fn step<R: Rng + ?Sized>(&self, s: &bool, a: Action, rng: &mut R) -> Transition<bool, u8> {
//!         match a {
//!             0 => {
//!                 let correct = rng.random_bool(0.85);
//!                 let obs = if *s == correct { 0 } else { 1 };
//!                 Transition { state: *s, obs, reward: -1.0, terminal: false }
//!             }
//!             door => {
//!                 let tiger = (door == 1) == *s;
//!                 let reward = if tiger { -100.0 } else { 10.0 };
//!                 Transition { state: *s, obs: 2, reward, terminal: true }
//!             }
//!         }
//!     }
//! }
//!
//! let mut rng = Pcg64Mcg::seed_from_u64(1);
//! // Belief: after hearing "left" twice, the tiger is left with probability ~0.97.
//! let sample = |rng: &mut Pcg64Mcg| rng.random_bool(0.97);
//! let config = PomcpConfig::with_simulations(4000, 20.0);
//! let plan = Pomcp::new().search(&Tiger, sample, 10, &config, &MonotonicClock::start(), &mut rng);
//! assert_eq!(plan.action, 2, "open the right door");
//! assert_eq!(plan.stats.simulations, 4000);
//! ```

pub mod forest;
pub mod kind;
pub mod pomcp;

pub use forest::{Forest, TreeSplit, merge};
pub use kind::{PlannerKind, UnknownPlanner};
pub use pomcp::{Plan, Pomcp, PomcpConfig, Rollout, SearchStats, domain_rollout, rollout};
