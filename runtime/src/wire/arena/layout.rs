//! The shape of an arena and where its sections lie; what the learner lays out.

use super::{ArenaError, MAX_NETS_PER_SET, SECTION_ALIGN};

/// The shape of an arena: everything its layout depends on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ArenaShape {
    /// The sets are in the payload (else in a shared slot: the payload has no sets section).
    pub inline_sets: bool,
    /// Networks per set.
    pub nets_per_set: usize,
    /// Parameters of each network of a set (0 beyond `nets_per_set`).
    pub net_params: [usize; MAX_NETS_PER_SET],
    /// Distinct sets.
    pub sets: usize,
    /// Particles.
    pub particles: usize,
    /// State features per particle.
    pub state_len: usize,
}

/// Where each section lies, in floats from the payload start.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ArenaLayout {
    /// Offset of each network within a set (each a multiple of 16 floats: a cache line).
    pub net_offsets: [usize; MAX_NETS_PER_SET],
    /// Floats of one set including its padding.
    pub set_stride: usize,
    /// Floats of all the sets (in the payload, or at the start of the shared slot).
    pub sets_len: usize,
    /// Sets section (0).
    pub sets_offset: usize,
    /// Particle-set indices.
    pub particle_sets_offset: usize,
    /// Particle states.
    pub states_offset: usize,
    /// Offset of the particles' prior members (per particle a `u16` as the bit pattern of an
    /// `f32`; lineage only, see [`ArenaInput::particle_members`]).
    pub members_offset: usize,
    /// Total floats.
    pub len: usize,
}

fn align(n: usize) -> Option<usize> {
    n.checked_next_multiple_of(SECTION_ALIGN)
}

/// A shared slot's sets: which slot, and the generation they were completed in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SlotSets {
    /// The slot.
    pub slot: u32,
    /// The generation (even).
    pub generation: u64,
}

/// Where an arena's sets come from.
#[derive(Clone, Copy, Debug)]
pub enum ArenaSets<'a> {
    /// Copied into the payload: every distinct set's networks, set-major (net `n` of set `s`
    /// is `nets[s * nets_per_set + n]`).
    Inline(&'a [&'a [f32]]),
    /// Already laid out in a shared slot, in the arena's set layout.
    Slot {
        /// The slot and generation.
        at: SlotSets,
        /// Distinct sets in it.
        sets: usize,
        /// Parameters of each network of a set.
        net_params: &'a [usize],
    },
}

impl ArenaShape {
    /// A checked shape with the sets in the payload.
    pub fn new(
        net_params: &[usize],
        sets: usize,
        particles: usize,
        state_len: usize,
    ) -> Result<Self, ArenaError> {
        Self::checked(true, net_params, sets, particles, state_len)
    }

    /// A checked shape with the sets in a shared slot.
    pub fn with_slot_sets(
        net_params: &[usize],
        sets: usize,
        particles: usize,
        state_len: usize,
    ) -> Result<Self, ArenaError> {
        Self::checked(false, net_params, sets, particles, state_len)
    }

    fn checked(
        inline_sets: bool,
        net_params: &[usize],
        sets: usize,
        particles: usize,
        state_len: usize,
    ) -> Result<Self, ArenaError> {
        if net_params.is_empty() || net_params.len() > MAX_NETS_PER_SET {
            return Err(ArenaError::NetsPerSet {
                nets: net_params.len(),
            });
        }
        if let Some(net) = net_params.iter().position(|&p| p == 0) {
            return Err(ArenaError::EmptyNet { net });
        }
        if sets == 0 || particles == 0 {
            return Err(ArenaError::Empty);
        }
        let mut params = [0; MAX_NETS_PER_SET];
        params[..net_params.len()].copy_from_slice(net_params);
        let shape = Self {
            inline_sets,
            nets_per_set: net_params.len(),
            net_params: params,
            sets,
            particles,
            state_len,
        };
        shape.layout()?;
        Ok(shape)
    }

    /// Where each section lies.
    pub fn layout(&self) -> Result<ArenaLayout, ArenaError> {
        let mut net_offsets = [0; MAX_NETS_PER_SET];
        let mut set_stride = 0usize;
        for (offset, &p) in net_offsets.iter_mut().zip(&self.net_params) {
            *offset = set_stride;
            set_stride = set_stride
                .checked_add(p)
                .and_then(align)
                .ok_or(ArenaError::TooLarge)?;
        }
        let sets_bytes = set_stride
            .checked_mul(self.sets)
            .ok_or(ArenaError::TooLarge)?;
        let sets_end = if self.inline_sets { sets_bytes } else { 0 };
        let particle_sets_offset = align(sets_end).ok_or(ArenaError::TooLarge)?;
        let indices_end = particle_sets_offset
            .checked_add(self.particles)
            .ok_or(ArenaError::TooLarge)?;
        let states_offset = align(indices_end).ok_or(ArenaError::TooLarge)?;
        let states_end = self
            .particles
            .checked_mul(self.state_len)
            .and_then(|n| n.checked_add(states_offset))
            .ok_or(ArenaError::TooLarge)?;
        let members_offset = align(states_end).ok_or(ArenaError::TooLarge)?;
        let len = members_offset
            .checked_add(self.particles)
            .ok_or(ArenaError::TooLarge)?;
        // Every offset must fit the header's fields as bytes.
        u32::try_from(set_stride * 4).map_err(|_| ArenaError::TooLarge)?;
        len.checked_mul(4).ok_or(ArenaError::TooLarge)?;
        Ok(ArenaLayout {
            net_offsets,
            set_stride,
            sets_len: sets_bytes,
            sets_offset: 0,
            particle_sets_offset,
            states_offset,
            members_offset,
            len,
        })
    }

    /// Floats the arena occupies (what to loan).
    pub fn floats(&self) -> Result<usize, ArenaError> {
        Ok(self.layout()?.len)
    }
}

/// What [`write_arena`](super::write_arena) lays out: borrowed from the learner's belief.
#[derive(Clone, Copy, Debug)]
pub struct ArenaInput<'a> {
    /// Run id.
    pub run: u64,
    /// Episode.
    pub episode: u32,
    /// Step after whose update the belief holds.
    pub step: u32,
    /// Networks per set.
    pub nets_per_set: usize,
    /// The distinct sets: their networks, or the shared slot they lie in.
    pub sets: ArenaSets<'a>,
    /// Per particle, the index of its set.
    pub particle_sets: &'a [u32],
    /// State features per particle.
    pub state_len: usize,
    /// Per particle, its state features, particle-major.
    pub states: &'a [u16],
    /// Per particle, the prior member its networks descend from (`Particle::member` of the
    /// learner): what the recorder counts per member; nothing plans with it.
    pub particle_members: &'a [u16],
}

impl ArenaInput<'_> {
    /// Its checked shape.
    pub fn shape(&self) -> Result<ArenaShape, ArenaError> {
        let k = self.nets_per_set;
        if k == 0 || k > MAX_NETS_PER_SET {
            return Err(ArenaError::NetsPerSet { nets: k });
        }
        let (shape, sets) = match self.sets {
            ArenaSets::Inline(nets) => {
                if nets.len() % k != 0 {
                    return Err(ArenaError::Ragged {
                        nets: nets.len(),
                        per_set: k,
                    });
                }
                let sets = nets.len() / k;
                if sets == 0 {
                    return Err(ArenaError::Empty);
                }
                let mut first = [0; MAX_NETS_PER_SET];
                for (dst, net) in first.iter_mut().zip(nets) {
                    *dst = net.len();
                }
                let shape =
                    ArenaShape::new(&first[..k], sets, self.particle_sets.len(), self.state_len)?;
                for (i, net) in nets.iter().enumerate() {
                    if net.len() != first[i % k] {
                        return Err(ArenaError::ShapeMismatch {
                            set: i / k,
                            net: i % k,
                            expected: first[i % k],
                            found: net.len(),
                        });
                    }
                }
                (shape, sets)
            }
            ArenaSets::Slot {
                sets, net_params, ..
            } => {
                if net_params.len() != k {
                    return Err(ArenaError::Ragged {
                        nets: net_params.len(),
                        per_set: k,
                    });
                }
                let shape = ArenaShape::with_slot_sets(
                    net_params,
                    sets,
                    self.particle_sets.len(),
                    self.state_len,
                )?;
                (shape, sets)
            }
        };
        if let Some((particle, &set)) = self
            .particle_sets
            .iter()
            .enumerate()
            .find(|&(_, &s)| s as usize >= sets)
        {
            return Err(ArenaError::ParticleSet {
                particle,
                set: u64::from(set),
                sets,
            });
        }
        if self.particle_members.len() != self.particle_sets.len() {
            return Err(ArenaError::Members {
                found: self.particle_members.len(),
                particles: self.particle_sets.len(),
            });
        }
        if Some(self.states.len()) != self.particle_sets.len().checked_mul(self.state_len) {
            return Err(ArenaError::States {
                found: self.states.len(),
                particles: self.particle_sets.len(),
                state_len: self.state_len,
            });
        }
        Ok(shape)
    }
}
