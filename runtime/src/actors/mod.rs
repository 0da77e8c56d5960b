//! The actors as processes: `robrl actor <name> --config FILE --prefix P` runs one of them.
//!
//! Each actor is a core (pure logic from `robrl_actors`) wrapped in a small adapter that speaks
//! the [`crate::wire`] messages, driven by the [`shell`] loop over a [`crate::transport`]. The
//! adapters are generic over the transport, so the whole system also runs as threads of one
//! process over the in-process twin (the tests do).
//!
//! | Actor | Receives | Publishes |
//! |---|---|---|
//! | [`world`] | `world_command` | `world_reply`, `depth_frame`, `rgb_frame`, `sim_score` (with `world.observations = "ground-truth"`, a test path: `observation` instead) |
//! | [`perception`] | `step_outcome`, `sim_score`, `depth_frame`, `rgb_frame` | `observation` |
//! | [`controller`] | `action`, `world_reply` | `world_command`, `step_outcome` |
//! | [`planner`] | `plan_request`, `belief` | `action` |
//! | [`learner`] | `action`, `observation` | `belief`, `plan_request`, `episode_done` |
//!
//! Every actor publishes `heartbeat`. Every message carries the run id; a message of another
//! run is dropped and logged.

pub mod belief_arena;
pub mod controller;
pub mod launch;
pub mod learner;
pub mod perception;
pub mod planner;
pub mod setup;
pub mod shell;
pub mod sim_camera;
pub mod timing;
pub mod world;

pub use launch::{LaunchError, run_actor};
pub use setup::RunSetup;
pub use shell::{ActorCore, ActorError, Ended, Flow, ShellSettings};
