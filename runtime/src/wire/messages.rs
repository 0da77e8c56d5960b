//! Control messages, one module per direction of communication.
//!
//! Every message carries `run` (the run id, so a message left over from another run is
//! recognisable), and the step messages carry `(episode, step)`, which makes every consumer
//! idempotent: a message repeated after a restart is recognised by its key, not by arrival order.
//! Field order is the wire order ([`super::codec`]); changing it bumps
//! [`super::WIRE_VERSION`].

/// Learner to planner: what to plan next. (The belief itself travels as an arena,
/// [`crate::wire::arena`].)
pub mod learner_to_planner {
    use serde::{Deserialize, Serialize};

    use crate::wire::{Message, Stream};

    /// Plan the action of `step` of `episode`.
    #[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
    pub struct PlanRequest {
        /// Run id.
        pub run: u64,
        /// Episode, from 0.
        pub episode: u32,
        /// Macro step within the episode, from 0.
        pub step: u32,
        /// Macro steps left in the episode including this one (the planning horizon).
        pub steps_left: u32,
    }

    impl Message for PlanRequest {
        const STREAM: Stream = Stream::PlanRequest;
    }
}

/// Planner to controller (the learner listens too, to journal the action).
pub mod planner_to_controller {
    use serde::{Deserialize, Serialize};

    use crate::wire::{Message, Stream};

    /// The action chosen for `(episode, step)`.
    #[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
    pub struct ActionMsg {
        /// Run id.
        pub run: u64,
        /// Episode.
        pub episode: u32,
        /// Macro step the action is for.
        pub step: u32,
        /// The domain's action index.
        pub action: u32,
    }

    impl Message for ActionMsg {
        const STREAM: Stream = Stream::Action;
    }
}

/// Controller to perception: the robot's side of a completed macro-action.
pub mod controller_to_perception {
    use serde::{Deserialize, Serialize};

    use crate::wire::{Message, Stream};

    /// The macro-action of `(episode, step)` completed.
    #[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
    pub struct StepOutcome {
        /// Run id.
        pub run: u64,
        /// Episode.
        pub episode: u32,
        /// Macro step that completed.
        pub step: u32,
        /// Primitive steps the macro-action took.
        pub duration: u16,
        /// The robot part of the observation (room, basket, ...), in the domain's feature order.
        pub robot_obs: Vec<u16>,
    }

    impl Message for StepOutcome {
        const STREAM: Stream = Stream::StepOutcome;
    }
}

/// Perception to learner: the assembled observation of a step.
pub mod perception_to_learner {
    use serde::{Deserialize, Serialize};

    use crate::wire::{Message, Stream};

    /// The observation `o` of `(episode, step)`: the robot part from the step outcome and the
    /// latest perception state, with the step's reward and whether the episode ended.
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    pub struct Observation {
        /// Run id.
        pub run: u64,
        /// Episode.
        pub episode: u32,
        /// Macro step observed.
        pub step: u32,
        /// The full observation, in the domain's feature order.
        pub obs: Vec<u16>,
        /// Reward of the step.
        pub reward: f64,
        /// The episode ended with this step.
        pub terminal: bool,
    }

    impl Message for Observation {
        const STREAM: Stream = Stream::Observation;
    }
}

/// Every actor to the supervisor.
pub mod actor_to_supervisor {
    use serde::{Deserialize, Serialize};

    use crate::wire::{Message, Stream};

    /// "I am alive": sent periodically; a gap longer than the deadline means hung.
    #[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
    pub struct Heartbeat {
        /// Actor name (`planner`, `learner`, ...).
        pub actor: String,
        /// Its process id (to tell a restarted actor from the old one).
        pub pid: u32,
        /// Counter from 0 per process.
        pub seq: u64,
    }

    impl Message for Heartbeat {
        const STREAM: Stream = Stream::Heartbeat;
    }

    /// A human-readable status line (for logs only: nothing parses `text`).
    #[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
    pub struct Status {
        /// Actor name.
        pub actor: String,
        /// What it has to say.
        pub text: String,
    }

    impl Message for Status {
        const STREAM: Stream = Stream::Status;
    }
}
