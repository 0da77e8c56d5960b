//! Why an arena was not written or not accepted.

use super::{ARENA_VERSION, MAX_NETS_PER_SET};

/// Why an arena was not written or not accepted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ArenaError {
    /// Not a belief arena.
    #[error("magic {found:#010x} is not a belief arena's")]
    Magic {
        /// Found.
        found: u32,
    },
    /// Another arena layout version.
    #[error("arena version {found}, expected {ARENA_VERSION}")]
    Version {
        /// Found.
        found: u16,
    },
    /// Networks per set out of range.
    #[error("{nets} networks per set, 1..={MAX_NETS_PER_SET} supported")]
    NetsPerSet {
        /// Found.
        nets: usize,
    },
    /// A network without parameters.
    #[error("network {net} of a set has no parameters")]
    EmptyNet {
        /// Index in the set.
        net: usize,
    },
    /// No particle or no set.
    #[error("an arena holds at least one particle and one network set")]
    Empty,
    /// The network slices do not form whole sets.
    #[error("{nets} network slices are not whole sets of {per_set}")]
    Ragged {
        /// Slices given.
        nets: usize,
        /// Networks per set.
        per_set: usize,
    },
    /// A set's network differs in size from set 0's.
    #[error("set {set} network {net} has {found} parameters, set 0 has {expected}")]
    ShapeMismatch {
        /// Set.
        set: usize,
        /// Network.
        net: usize,
        /// Set 0's count.
        expected: usize,
        /// This set's count.
        found: usize,
    },
    /// A particle refers to a missing set.
    #[error("particle {particle} refers to set {set} of {sets}")]
    ParticleSet {
        /// Particle.
        particle: usize,
        /// Its set index.
        set: u64,
        /// Sets present.
        sets: usize,
    },
    /// State features do not match `particles * state_len`.
    #[error("{found} state features for {particles} particles of {state_len}")]
    States {
        /// Given.
        found: usize,
        /// Particles.
        particles: usize,
        /// Features per particle.
        state_len: usize,
    },
    /// A stored state feature is not a `u16`.
    #[error("particle {particle} has state feature {value}, more than a u16")]
    StateValue {
        /// Particle.
        particle: usize,
        /// Stored value.
        value: u32,
    },
    /// Members given for another number of particles.
    #[error("{found} particle members for {particles} particles")]
    Members {
        /// Given.
        found: usize,
        /// Particles.
        particles: usize,
    },
    /// A stored particle member is not a `u16`.
    #[error("particle {particle}'s member {value} is not a u16")]
    MemberValue {
        /// Particle.
        particle: usize,
        /// Stored value.
        value: u32,
    },
    /// Sizes overflow the header's fields or the address space.
    #[error("arena too large for its header fields")]
    TooLarge,
    /// A header field disagrees with the layout its shape implies.
    #[error("header field {field} is {found}, the layout implies {expected}")]
    Layout {
        /// Field name.
        field: &'static str,
        /// Found.
        found: u64,
        /// Implied.
        expected: u64,
    },
    /// The payload (or output buffer) is shorter than the layout.
    /// A shared slot too small for the sets the header names.
    #[error("shared slot of {have} floats where the sets need {need}")]
    SlotShort {
        /// Floats needed.
        need: usize,
        /// Floats in the slot.
        have: usize,
    },
    #[error("{have} floats where the arena needs {need}")]
    Short {
        /// Floats needed.
        need: usize,
        /// Floats available.
        have: usize,
    },
    /// The digest does not match: corrupted or torn.
    #[error("digest {found:#010x} does not match the header's {expected:#010x}")]
    Digest {
        /// In the header.
        expected: u32,
        /// Computed.
        found: u32,
    },
}
