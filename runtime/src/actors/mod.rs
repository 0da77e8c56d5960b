//! The actors as processes: `robrl actor <name> --config FILE --prefix P` runs one of them.
//!
//! Each actor is a core (pure logic from `robrl_actors`) wrapped in a small adapter that speaks
//! the [`crate::wire`] messages, driven by the [`shell`] loop over a [`crate::transport`]. The
//! adapters never see the transport: the shell hands them decoded inputs and the injected time
//! and sends the [`io::Outbox`] they fill (the contract is in [`shell`]'s doc), so each adapter
//! is unit-tested without a transport, and the whole system also runs as threads of one
//! process over the in-process twin (the tests do).
//!
//! Modules: [`setup`] (the run every actor belongs to), [`launch`] (builds and runs the actor a
//! process was started as; the only module that knows every adapter), [`shell`] and [`io`]
//! (the loop and the contract), [`error`] (why an actor stops), [`belief_arena`] (the belief's
//! layout rule, encoded and decoded in one place), [`timing`] (step timings), [`sim_camera`]
//! (the world's simulated cameras), and one module per adapter:
//!
//! | Actor | Receives | Publishes |
//! |---|---|---|
//! | [`world`] | `world_command` | `world_reply`, `depth_frame`, `rgb_frame`, `sim_score` (with `world.observations = "ground-truth"`, a test path: `observation` instead) |
//! | [`perception`] | `step_outcome`, `sim_score`, `depth_frame`, `rgb_frame`, `step_request` | `observation` |
//! | [`controller`] | `action`, `world_reply`, `step_request` | `world_command`, `step_outcome` |
//! | [`planner`] | `plan_request`, `belief` | `action` |
//! | [`learner`] | `action`, `observation` | `belief`, `plan_request`, `step_request` (a step overdue, [`rerequest`]), `episode_done` |
//!
//! Every actor publishes `heartbeat`. Every message carries the run id; a message of another
//! run is dropped and logged.

pub mod belief_arena;
pub mod controller;
pub mod error;
#[cfg(test)]
pub(crate) mod harness;
pub mod io;
pub mod launch;
pub mod learner;
pub mod parent;
pub mod perception;
pub mod planner;
pub mod rerequest;
pub mod setup;
pub mod shell;
pub mod sim_camera;
pub mod snapshots;
pub mod timing;
pub mod world;

pub use launch::{LaunchError, run_actor};
pub use setup::RunSetup;
pub use shell::{ActorCore, ActorError, Ended, Flow, ShellSettings};
