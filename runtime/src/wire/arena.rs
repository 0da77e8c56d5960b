//! The belief as a flat weight arena: a [`BeliefHeader`] (the iceoryx2 user header) over an
//! `[f32]` payload, so the planner borrows the learner's weights in place without decoding.
//!
//! Payload layout (offsets in the header are in bytes from the payload start; every section
//! starts on a 64-byte boundary, padding is zero):
//!
//! | Section | Content |
//! |---|---|
//! | sets | `sets` network sets, each `set_stride_bytes` long: its `nets_per_set` networks' parameters back to back (net `n` has `net_params[n]` floats) |
//! | particle sets | per particle, the index of its set, as the `u32` bit pattern of an `f32` |
//! | states | per particle, `state_len` state features, each a `u16` as the bit pattern of an `f32` |
//!
//! Particles sharing networks (copy-on-write in the learner) share a set, so the arena holds
//! each distinct set once.
//!
//! Guarantees: [`write_arena`] fills exactly [`ArenaShape::len`] floats and returns a header
//! whose CRC-32 digest covers every header field and every payload byte. [`read_arena`] accepts
//! a header and payload only if the header is self-consistent (magic, version, shape, offsets
//! equal to the canonical layout), the payload is long enough, the digest matches, and every
//! particle refers to an existing set; an [`ArenaView`] then cannot index out of bounds. Both
//! are pure: no iceoryx2, no allocation.

use super::Stream;
use iceoryx2::prelude::ZeroCopySend;

/// `b"RBLF"` little-endian.
pub const ARENA_MAGIC: u32 = u32::from_le_bytes(*b"RBLF");
/// Layout version of the arena.
pub const ARENA_VERSION: u16 = 1;
/// Most networks per set (the learner has two: transition and observation).
pub const MAX_NETS_PER_SET: usize = 4;
/// Section alignment in floats (64 bytes).
pub const SECTION_ALIGN: usize = 16;

/// The stream the arena travels on.
pub const STREAM: Stream = Stream::Belief;

/// Header of a belief arena (an iceoryx2 user header; 96 bytes, no padding).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("robrl.BeliefHeader.v1")]
pub struct BeliefHeader {
    /// [`ARENA_MAGIC`].
    pub magic: u32,
    /// [`ARENA_VERSION`].
    pub version: u16,
    /// Networks per set.
    pub nets_per_set: u16,
    /// Run id.
    pub run: u64,
    /// Episode of the belief.
    pub episode: u32,
    /// Step after whose update the belief holds (0 before the first update).
    pub step: u32,
    /// Particles.
    pub particles: u32,
    /// Distinct network sets.
    pub sets: u32,
    /// State features per particle.
    pub state_len: u32,
    /// Bytes from one set to the next.
    pub set_stride_bytes: u32,
    /// Parameters of each network of a set (0 beyond `nets_per_set`).
    pub net_params: [u32; MAX_NETS_PER_SET],
    /// Byte offset of the sets section.
    pub sets_offset: u64,
    /// Byte offset of the particle-set indices.
    pub particle_sets_offset: u64,
    /// Byte offset of the particle states.
    pub states_offset: u64,
    /// Bytes of payload covered by the digest.
    pub payload_bytes: u64,
    /// CRC-32 of every other header field (little-endian, in order) then the payload bytes.
    pub digest: u32,
    /// Zero.
    pub reserved: u32,
}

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

/// The shape of an arena: everything its layout depends on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ArenaShape {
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
    /// Offset of each network within a set.
    pub net_offsets: [usize; MAX_NETS_PER_SET],
    /// Floats of one set including its padding.
    pub set_stride: usize,
    /// Sets section (0).
    pub sets_offset: usize,
    /// Particle-set indices.
    pub particle_sets_offset: usize,
    /// Particle states.
    pub states_offset: usize,
    /// Total floats.
    pub len: usize,
}

fn align(n: usize) -> Option<usize> {
    n.checked_next_multiple_of(SECTION_ALIGN)
}

impl ArenaShape {
    /// A checked shape.
    pub fn new(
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
        let mut set_len = 0usize;
        for (offset, &p) in net_offsets.iter_mut().zip(&self.net_params) {
            *offset = set_len;
            set_len = set_len.checked_add(p).ok_or(ArenaError::TooLarge)?;
        }
        let set_stride = align(set_len).ok_or(ArenaError::TooLarge)?;
        let sets_end = set_stride
            .checked_mul(self.sets)
            .ok_or(ArenaError::TooLarge)?;
        let particle_sets_offset = align(sets_end).ok_or(ArenaError::TooLarge)?;
        let indices_end = particle_sets_offset
            .checked_add(self.particles)
            .ok_or(ArenaError::TooLarge)?;
        let states_offset = align(indices_end).ok_or(ArenaError::TooLarge)?;
        let len = self
            .particles
            .checked_mul(self.state_len)
            .and_then(|n| n.checked_add(states_offset))
            .ok_or(ArenaError::TooLarge)?;
        // Every offset must fit the header's fields as bytes.
        u32::try_from(set_stride * 4).map_err(|_| ArenaError::TooLarge)?;
        len.checked_mul(4).ok_or(ArenaError::TooLarge)?;
        Ok(ArenaLayout {
            net_offsets,
            set_stride,
            sets_offset: 0,
            particle_sets_offset,
            states_offset,
            len,
        })
    }

    /// Floats the arena occupies (what to loan).
    pub fn len(&self) -> Result<usize, ArenaError> {
        Ok(self.layout()?.len)
    }
}

/// What [`write_arena`] lays out: borrowed from the learner's belief.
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
    /// Every distinct set's networks, set-major: net `n` of set `s` is `nets[s * nets_per_set + n]`.
    pub nets: &'a [&'a [f32]],
    /// Per particle, the index of its set.
    pub particle_sets: &'a [u32],
    /// State features per particle.
    pub state_len: usize,
    /// Per particle, its state features, particle-major.
    pub states: &'a [u16],
}

impl ArenaInput<'_> {
    /// Its checked shape.
    pub fn shape(&self) -> Result<ArenaShape, ArenaError> {
        let k = self.nets_per_set;
        if k == 0 || k > MAX_NETS_PER_SET {
            return Err(ArenaError::NetsPerSet { nets: k });
        }
        if self.nets.len() % k != 0 {
            return Err(ArenaError::Ragged {
                nets: self.nets.len(),
                per_set: k,
            });
        }
        let sets = self.nets.len() / k;
        let first: Vec<usize> = self.nets.iter().take(k).map(|n| n.len()).collect();
        let shape = ArenaShape::new(&first, sets, self.particle_sets.len(), self.state_len)?;
        for (i, net) in self.nets.iter().enumerate() {
            if net.len() != first[i % k] {
                return Err(ArenaError::ShapeMismatch {
                    set: i / k,
                    net: i % k,
                    expected: first[i % k],
                    found: net.len(),
                });
            }
        }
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

/// Lays `input` out into `out[..len]` and returns the header with its digest.
pub fn write_arena(input: &ArenaInput<'_>, out: &mut [f32]) -> Result<BeliefHeader, ArenaError> {
    let shape = input.shape()?;
    let layout = shape.layout()?;
    let have = out.len();
    let out = out.get_mut(..layout.len).ok_or(ArenaError::Short {
        need: layout.len,
        have,
    })?;
    let k = shape.nets_per_set;
    let (sets, rest) = out.split_at_mut(layout.particle_sets_offset);
    for (set, chunk) in sets.chunks_mut(layout.set_stride).enumerate() {
        let mut at = 0;
        for net in &input.nets[set * k..(set + 1) * k] {
            chunk[at..at + net.len()].copy_from_slice(net);
            at += net.len();
        }
        chunk[at..].fill(0.0);
    }
    sets[layout.set_stride * shape.sets..].fill(0.0);
    let (indices, states) = rest.split_at_mut(layout.states_offset - layout.particle_sets_offset);
    for (slot, &set) in indices.iter_mut().zip(input.particle_sets) {
        *slot = f32::from_bits(set);
    }
    indices[shape.particles..].fill(0.0);
    for (slot, &v) in states.iter_mut().zip(input.states) {
        *slot = f32::from_bits(u32::from(v));
    }
    let mut header = header_for(&shape, &layout)?;
    header.run = input.run;
    header.episode = input.episode;
    header.step = input.step;
    header.digest = digest(&header, out);
    Ok(header)
}

fn header_for(shape: &ArenaShape, layout: &ArenaLayout) -> Result<BeliefHeader, ArenaError> {
    let u32_of = |v: usize| u32::try_from(v).map_err(|_| ArenaError::TooLarge);
    let bytes = |v: usize| (v as u64) * 4;
    let mut net_params = [0; MAX_NETS_PER_SET];
    for (dst, &p) in net_params.iter_mut().zip(&shape.net_params) {
        *dst = u32_of(p)?;
    }
    Ok(BeliefHeader {
        magic: ARENA_MAGIC,
        version: ARENA_VERSION,
        nets_per_set: shape.nets_per_set as u16,
        particles: u32_of(shape.particles)?,
        sets: u32_of(shape.sets)?,
        state_len: u32_of(shape.state_len)?,
        set_stride_bytes: u32_of(layout.set_stride * 4)?,
        net_params,
        sets_offset: bytes(layout.sets_offset),
        particle_sets_offset: bytes(layout.particle_sets_offset),
        states_offset: bytes(layout.states_offset),
        payload_bytes: bytes(layout.len),
        ..BeliefHeader::default()
    })
}

impl BeliefHeader {
    /// The shape the header declares (checked).
    pub fn shape(&self) -> Result<ArenaShape, ArenaError> {
        if self.magic != ARENA_MAGIC {
            return Err(ArenaError::Magic { found: self.magic });
        }
        if self.version != ARENA_VERSION {
            return Err(ArenaError::Version {
                found: self.version,
            });
        }
        let k = usize::from(self.nets_per_set);
        if k == 0 || k > MAX_NETS_PER_SET {
            return Err(ArenaError::NetsPerSet { nets: k });
        }
        if let Some(&extra) = self.net_params[k..].iter().find(|&&p| p != 0) {
            return Err(ArenaError::Layout {
                field: "net_params",
                found: u64::from(extra),
                expected: 0,
            });
        }
        let params: Vec<usize> = self.net_params[..k].iter().map(|&p| p as usize).collect();
        ArenaShape::new(
            &params,
            self.sets as usize,
            self.particles as usize,
            self.state_len as usize,
        )
    }

    /// The header fields covered by the digest, little-endian, in declaration order.
    fn digested_bytes(&self) -> [u8; 92] {
        let mut b = [0u8; 92];
        let mut at = 0;
        let mut put = |bytes: &[u8]| {
            b[at..at + bytes.len()].copy_from_slice(bytes);
            at += bytes.len();
        };
        put(&self.magic.to_le_bytes());
        put(&self.version.to_le_bytes());
        put(&self.nets_per_set.to_le_bytes());
        put(&self.run.to_le_bytes());
        put(&self.episode.to_le_bytes());
        put(&self.step.to_le_bytes());
        put(&self.particles.to_le_bytes());
        put(&self.sets.to_le_bytes());
        put(&self.state_len.to_le_bytes());
        put(&self.set_stride_bytes.to_le_bytes());
        for p in &self.net_params {
            put(&p.to_le_bytes());
        }
        put(&self.sets_offset.to_le_bytes());
        put(&self.particle_sets_offset.to_le_bytes());
        put(&self.states_offset.to_le_bytes());
        put(&self.payload_bytes.to_le_bytes());
        put(&self.reserved.to_le_bytes());
        b
    }
}

/// CRC-32 of `header` (all fields but `digest`) followed by `payload`'s bytes, little-endian.
pub fn digest(header: &BeliefHeader, payload: &[f32]) -> u32 {
    let mut hasher = crc32fast::Hasher::new();
    hasher.update(&header.digested_bytes());
    let mut buf = [0u8; 4096];
    for chunk in payload.chunks(buf.len() / 4) {
        for (dst, v) in buf.chunks_exact_mut(4).zip(chunk) {
            dst.copy_from_slice(&v.to_bits().to_le_bytes());
        }
        hasher.update(&buf[..chunk.len() * 4]);
    }
    hasher.finalize()
}

/// A validated arena, borrowed in place.
#[derive(Clone, Copy, Debug)]
pub struct ArenaView<'a> {
    header: BeliefHeader,
    shape: ArenaShape,
    layout: ArenaLayout,
    payload: &'a [f32],
}

/// Validates `header` against `payload` (see the module guarantees) and borrows the weights.
pub fn read_arena<'a>(
    header: &BeliefHeader,
    payload: &'a [f32],
) -> Result<ArenaView<'a>, ArenaError> {
    let shape = header.shape()?;
    let layout = shape.layout()?;
    let expect = |field, found: u64, expected: usize| {
        let expected = expected as u64 * 4;
        if found == expected {
            Ok(())
        } else {
            Err(ArenaError::Layout {
                field,
                found,
                expected,
            })
        }
    };
    expect(
        "set_stride_bytes",
        u64::from(header.set_stride_bytes),
        layout.set_stride,
    )?;
    expect("sets_offset", header.sets_offset, layout.sets_offset)?;
    expect(
        "particle_sets_offset",
        header.particle_sets_offset,
        layout.particle_sets_offset,
    )?;
    expect("states_offset", header.states_offset, layout.states_offset)?;
    expect("payload_bytes", header.payload_bytes, layout.len)?;
    if header.reserved != 0 {
        return Err(ArenaError::Layout {
            field: "reserved",
            found: u64::from(header.reserved),
            expected: 0,
        });
    }
    let payload = payload.get(..layout.len).ok_or(ArenaError::Short {
        need: layout.len,
        have: payload.len(),
    })?;
    let found = digest(header, payload);
    if found != header.digest {
        return Err(ArenaError::Digest {
            expected: header.digest,
            found,
        });
    }
    let indices = &payload[layout.particle_sets_offset..][..shape.particles];
    for (particle, v) in indices.iter().enumerate() {
        let set = v.to_bits();
        if set as usize >= shape.sets {
            return Err(ArenaError::ParticleSet {
                particle,
                set: u64::from(set),
                sets: shape.sets,
            });
        }
    }
    for (i, v) in payload[layout.states_offset..].iter().enumerate() {
        let value = v.to_bits();
        if value > u32::from(u16::MAX) {
            return Err(ArenaError::StateValue {
                particle: i / shape.state_len.max(1),
                value,
            });
        }
    }
    Ok(ArenaView {
        header: *header,
        shape,
        layout,
        payload,
    })
}

impl<'a> ArenaView<'a> {
    /// The header it was read with.
    pub fn header(&self) -> &BeliefHeader {
        &self.header
    }

    /// Its shape.
    pub fn shape(&self) -> &ArenaShape {
        &self.shape
    }

    /// Particles.
    pub fn particles(&self) -> usize {
        self.shape.particles
    }

    /// Distinct network sets.
    pub fn sets(&self) -> usize {
        self.shape.sets
    }

    /// Parameters of network `net` of set `set`, in place.
    pub fn net(&self, set: usize, net: usize) -> Option<&'a [f32]> {
        if set >= self.shape.sets || net >= self.shape.nets_per_set {
            return None;
        }
        let start = set * self.layout.set_stride + self.layout.net_offsets[net];
        Some(&self.payload[start..start + self.shape.net_params[net]])
    }

    /// The set of `particle`.
    pub fn particle_set(&self, particle: usize) -> Option<usize> {
        (particle < self.shape.particles)
            .then(|| self.payload[self.layout.particle_sets_offset + particle].to_bits() as usize)
    }

    /// Network `net` of `particle`'s set, in place.
    pub fn particle_net(&self, particle: usize, net: usize) -> Option<&'a [f32]> {
        self.net(self.particle_set(particle)?, net)
    }

    /// The state features of `particle`.
    pub fn particle_state(&self, particle: usize) -> Option<impl Iterator<Item = u16> + 'a> {
        if particle >= self.shape.particles {
            return None;
        }
        let start = self.layout.states_offset + particle * self.shape.state_len;
        let slots = &self.payload[start..start + self.shape.state_len];
        // Values were checked to fit a u16 in `read_arena`.
        Some(slots.iter().map(|v| v.to_bits() as u16))
    }
}

#[cfg(test)]
#[path = "arena_tests.rs"]
mod tests;
