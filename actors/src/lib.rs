//! # robrl-actors
//!
//! What each actor of robrl *is*, as pure cores with no I/O: time ([`clock`]) and randomness
//! ([`seed`]) are injected. The runtime wraps these cores in processes; experiments run them in
//! one process, so the paper's curves come from exactly the code that runs on the robot.
//!
//! - [`planner`]: POMCP, anytime under a simulation budget and/or a deadline.
//! - [`filter`]: rejection-sampling particle filter over a known model.
//! - [`agent`]: agents (POMCP on the true model, random) and the episode loop.
//! - [`episode`]: the episodes' bookkeeping (end-of-episode rule, returns), shared by the
//!   episode loop and the runtime's learner.
//! - [`controller`]: macro-actions as primitive commands, idempotent by `(episode, step)`.
//! - [`learner`]: the Bayesian learner (dropout networks, Bayes-adaptive model, belief, priors).
//! - [`world`]: the simulated workspace in lockstep, driven by primitive commands.
//! - [`camera`]: synthetic depth and table-camera frames with seeded nuisances.
//! - [`perception`]: depth-threshold step counting, table tool detection, observation assembly.

pub mod agent;
pub mod camera;
pub mod clock;
pub mod controller;
pub mod episode;
pub mod filter;
pub mod learner;
pub mod perception;
pub mod planner;
pub mod seed;
pub mod world;
