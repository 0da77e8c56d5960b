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
    use schemars::JsonSchema;
    use serde::{Deserialize, Serialize};

    use crate::wire::{Message, Stream};

    /// Plan the action of `step` of `episode`.
    #[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
    pub struct PlanRequest {
        /// Run id.
        pub run: u64,
        /// Episode, from 0.
        pub episode: u32,
        /// Macro step within the episode, from 0.
        pub step: u32,
        /// Macro steps left in the episode including this one (the planning horizon).
        pub steps_left: u32,
        /// Wall-clock nanoseconds since the Unix epoch when the belief of this step was sent
        /// (same machine, for measuring the hand-off only; nothing depends on it).
        pub belief_sent_ns: u64,
    }

    impl Message for PlanRequest {
        const STREAM: Stream = Stream::PlanRequest;
    }
}

/// Learner to the producers of a step's data (perception, the controller): "I still need step
/// `(episode, step)`" (the liveness re-request, see [`crate::actors::rerequest`]).
pub mod learner_to_producers {
    use schemars::JsonSchema;
    use serde::{Deserialize, Serialize};

    use crate::wire::{Message, Stream};

    /// The learner has waited too long for the action or the observation of `(episode, step)`:
    /// whoever saved its part of that step publishes it again (perception its observation, the
    /// controller its step outcome); a repeat is harmless, every consumer is idempotent by key.
    #[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
    pub struct StepRequest {
        /// Run id.
        pub run: u64,
        /// Episode.
        pub episode: u32,
        /// Macro step still needed.
        pub step: u32,
    }

    impl Message for StepRequest {
        const STREAM: Stream = Stream::StepRequest;
    }
}

/// Planner to controller (the learner listens too, to journal the action).
pub mod planner_to_controller {
    use schemars::JsonSchema;
    use serde::{Deserialize, Serialize};

    use crate::wire::{Message, Stream};

    /// The action chosen for `(episode, step)`.
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
    pub struct ActionMsg {
        /// Run id.
        pub run: u64,
        /// Episode.
        pub episode: u32,
        /// Macro step the action is for.
        pub step: u32,
        /// The domain's action index.
        pub action: u32,
        /// Simulations the search ran.
        pub simulations: u64,
        /// Time the search took, in microseconds.
        pub planning_us: u64,
        /// The search stopped at its deadline rather than its simulation budget (by design in
        /// deadline mode).
        pub hit_deadline: bool,
        /// The action came later than the deadline (a miss).
        pub missed_deadline: bool,
        /// Digest of the belief arena planned on.
        pub belief_digest: u32,
        /// Nanoseconds from the belief's send until the planner could plan on it.
        pub handoff_ns: u64,
        /// The search's root statistics, per action of the domain (index = action): what the
        /// choice was made from (recorded, shown by `robrl inspect`; nothing acts on it).
        pub root: Vec<RootAction>,
    }

    /// One root action of a search: its visits and mean value, summed and merged over the trees.
    #[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
    pub struct RootAction {
        /// Simulations that took the action at the root.
        pub visits: u32,
        /// Mean discounted return of those simulations.
        pub value: f64,
    }

    impl Message for ActionMsg {
        const STREAM: Stream = Stream::Action;
    }
}

/// Controller to perception: the robot's side of a completed macro-action.
pub mod controller_to_perception {
    use schemars::JsonSchema;
    use serde::{Deserialize, Serialize};

    use crate::wire::{Message, Stream};

    /// The macro-action of `(episode, step)` completed.
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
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
        /// The robot's coordinates in metres at the end of the step (odometry).
        pub position_m: (f64, f64),
    }

    impl Message for StepOutcome {
        const STREAM: Stream = Stream::StepOutcome;
    }
}

/// Perception to learner: the assembled observation of a step.
pub mod perception_to_learner {
    use schemars::JsonSchema;
    use serde::{Deserialize, Serialize};

    use crate::wire::{Message, Stream};

    /// Who assembled an observation.
    #[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
    pub enum ObservationSource {
        /// The simulated world read it off its own state, bypassing the cameras
        /// (`world.observations = "ground-truth"`, a test path).
        WorldStandIn,
        /// The perception actor, from camera frames and the robot's coordinates.
        Perception,
    }

    /// The observation `o` of `(episode, step)`: the robot part from the step outcome and the
    /// latest perception state, with the step's reward and whether the episode ended.
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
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
        /// Who assembled it.
        pub source: ObservationSource,
    }

    impl Message for Observation {
        const STREAM: Stream = Stream::Observation;
    }
}

/// Controller to world: one primitive motion command.
pub mod controller_to_world {
    use schemars::JsonSchema;
    use serde::{Deserialize, Serialize};

    use crate::wire::{Message, Stream};

    /// A primitive of a macro-action: its action index and whether it is the final step that
    /// arrives and acts (the hand-over, the delivery).
    #[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
    pub struct WirePrimitive {
        /// The domain's action index of the macro-action.
        pub action: u32,
        /// The final step (arrive and act) rather than a step of driving or waiting.
        pub arrive: bool,
    }

    /// Command `seq` (from 0) of the macro-action of `(episode, step)`.
    #[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
    pub struct WorldCommand {
        /// Run id.
        pub run: u64,
        /// Episode.
        pub episode: u32,
        /// Macro step.
        pub step: u32,
        /// Primitive command within the macro step, from 0.
        pub seq: u32,
        /// What to do.
        pub primitive: WirePrimitive,
    }

    impl Message for WorldCommand {
        const STREAM: Stream = Stream::WorldCommand;
    }
}

/// World to controller: a primitive command was carried out.
pub mod world_to_controller {
    use schemars::JsonSchema;
    use serde::{Deserialize, Serialize};

    use crate::wire::{Message, Stream};

    /// Command `seq` of `(episode, step)` is done (or was refused: `refused` names why, and the
    /// world did not move).
    #[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
    pub struct WorldReply {
        /// Run id.
        pub run: u64,
        /// Episode.
        pub episode: u32,
        /// Macro step.
        pub step: u32,
        /// The command's sequence number.
        pub seq: u32,
        /// Primitive steps taken (1, or 0 when refused).
        pub duration: u16,
        /// Fetch put a tool into the basket.
        pub handed_over: bool,
        /// Per human, whether it received its tool.
        pub served: Vec<bool>,
        /// The robot's spot afterwards (index of `Spot`).
        pub spot: u16,
        /// Primitive steps since the episode start, afterwards.
        pub t: u16,
        /// Why the world refused the command, if it did.
        pub refused: Option<String>,
    }

    impl Message for WorldReply {
        const STREAM: Stream = Stream::WorldReply;
    }
}

/// World to perception: what only a simulation knows of a step.
pub mod world_to_perception {
    use schemars::JsonSchema;
    use serde::{Deserialize, Serialize};

    use crate::wire::{Message, Stream};

    /// The simulated task's score of `(episode, step)` and where its camera frames end. A real
    /// robot's reward comes from its task score; in simulation the world supplies it, and the
    /// tool each human took (a simulated basket sensor: it resolves an ambiguous basket in OTD).
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
    pub struct SimScore {
        /// Run id.
        pub run: u64,
        /// Episode.
        pub episode: u32,
        /// Macro step.
        pub step: u32,
        /// Reward of the step.
        pub reward: f64,
        /// The episode ended with this step.
        pub terminal: bool,
        /// Capture time of the step's first camera frame.
        pub frames_from_ns: u64,
        /// Capture time of the step's last camera frame (depth and RGB).
        pub frames_through_ns: u64,
        /// Per human, the tool it took during the step (the simulated basket sensor).
        pub taken_tools: Vec<Option<u8>>,
    }

    impl Message for SimScore {
        const STREAM: Stream = Stream::SimScore;
    }
}

/// Every actor to the supervisor.
pub mod actor_to_supervisor {
    use schemars::JsonSchema;
    use serde::{Deserialize, Serialize};

    use crate::wire::{Actor, Message, Stream};

    /// "I am alive": sent periodically; a gap longer than the deadline means hung.
    #[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
    pub struct Heartbeat {
        /// Which actor.
        pub actor: Actor,
        /// Its process id (to tell a restarted actor from the old one).
        pub pid: u32,
        /// Counter from 0 per process.
        pub seq: u64,
    }

    impl Message for Heartbeat {
        const STREAM: Stream = Stream::Heartbeat;
    }

    /// A human-readable status line (for logs only: nothing parses `text`).
    #[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
    pub struct Status {
        /// Which actor.
        pub actor: Actor,
        /// What it has to say.
        pub text: String,
    }

    impl Message for Status {
        const STREAM: Stream = Stream::Status;
    }

    /// The learner finished an episode.
    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
    pub struct EpisodeDone {
        /// Run id.
        pub run: u64,
        /// Episode, from 0.
        pub episode: u32,
        /// Macro steps taken.
        pub steps: u32,
        /// Discounted return.
        pub ret: f64,
        /// Planner simulations over the episode.
        pub simulations: u64,
        /// Planning steps whose action came after the deadline.
        pub deadline_misses: u32,
        /// The run is complete with this episode.
        pub last: bool,
        /// The belief's digest after the episode (`Belief::digest`: the value results.json
        /// carries as 16 hex digits).
        pub belief_digest: u64,
    }

    impl Message for EpisodeDone {
        const STREAM: Stream = Stream::EpisodeDone;
    }
}
