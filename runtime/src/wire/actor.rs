//! The actors of the system, by name: who publishes a [`super::Heartbeat`] or a
//! [`super::Status`], which process the supervisor starts, which one a config lists.
//!
//! Guarantees: an [`Actor`] travels on the wire as its lowercase name (msgpack string, the same
//! bytes as the name itself), so a message naming an unknown actor does not decode and is a
//! rejection, never a silently ignored heartbeat; [`Actor::name`] and [`Actor::parse`] are
//! inverse over [`Actor::ALL`], the names used on the command line and in the config.

use std::fmt;

use serde::{Deserialize, Serialize};

/// One of the actors, each run as `robrl actor <name>`.
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Serialize,
    Deserialize,
    schemars::JsonSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum Actor {
    /// The simulated workspace.
    World,
    /// Executes macro-actions.
    Controller,
    /// Journals steps and updates the belief.
    Learner,
    /// POMCP under a deadline.
    Planner,
    /// Step counting and tool detection.
    Perception,
}

impl Actor {
    /// Every actor.
    pub const ALL: [Actor; 5] = [
        Actor::World,
        Actor::Controller,
        Actor::Learner,
        Actor::Planner,
        Actor::Perception,
    ];

    /// The name used on the command line, in the config and on the wire.
    pub fn name(self) -> &'static str {
        match self {
            Actor::World => "world",
            Actor::Controller => "controller",
            Actor::Learner => "learner",
            Actor::Planner => "planner",
            Actor::Perception => "perception",
        }
    }

    /// The actor of a name.
    pub fn parse(name: &str) -> Option<Actor> {
        Actor::ALL.into_iter().find(|actor| actor.name() == name)
    }
}

impl fmt::Display for Actor {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_and_travel_as_themselves() {
        for actor in Actor::ALL {
            assert_eq!(Actor::parse(actor.name()), Some(actor));
            let bytes = rmp_serde::to_vec(&actor).expect("encodes");
            assert_eq!(bytes, rmp_serde::to_vec(actor.name()).expect("encodes"));
            let back: Actor = rmp_serde::from_slice(&bytes).expect("decodes");
            assert_eq!(back, actor);
        }
        assert_eq!(Actor::parse("wrld"), None);
        let unknown = rmp_serde::to_vec("wrld").expect("encodes");
        assert!(rmp_serde::from_slice::<Actor>(&unknown).is_err());
    }
}
