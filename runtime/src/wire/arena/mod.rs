//! The belief as a flat weight arena: a [`BeliefHeader`] (the iceoryx2 user header) over an
//! `[f32]` payload, so the planner borrows the learner's weights in place without decoding.
//!
//! Payload layout (offsets in the header are in bytes from the payload start; every section
//! starts on a 64-byte boundary, padding is zero):
//!
//! | Section | Content |
//! |---|---|
//! | sets | `sets` network sets, each `set_stride_bytes` long: its `nets_per_set` networks' parameters, each net starting on a 64-byte boundary (net `n` has `net_params[n]` floats) |
//! | particle sets | per particle, the index of its set, as the `u32` bit pattern of an `f32` |
//! | states | per particle, `state_len` state features, each a `u16` as the bit pattern of an `f32` |
//! | members | per particle, the prior member its networks descend from, a `u16` as the bit pattern of an `f32` (lineage for the recorder's summary; at the canonical offset after the states, so the header needs no field for it) |
//!
//! The sets section is in the payload (`sets_slot == 0`), or not: the sets lie, in the same
//! layout, at the start of the learner's shared slot `sets_slot - 1`, completed in generation
//! `sets_generation` (see `crate::transport::shared_sets`), and the payload starts with the
//! particle sets. This is the learner's own set store (its nets padded to cache lines the same
//! way), so publishing a belief whose sets are in a slot writes only the particle table.
//!
//! Particles sharing networks (copy-on-write in the learner) share a set, so the arena holds
//! each distinct set once.
//!
//! Guarantees: [`write_arena`] writes every one of exactly [`ArenaShape::floats`] floats (so it
//! may be given memory whose earlier contents are arbitrary) and returns a header whose CRC-32
//! digest covers every header field and every payload byte; it hashes each set right after
//! copying it, while the set is in cache, rather than in a second pass over the arena. Sets in
//! a slot are not digested: the slot's generation says they are the ones completed for this
//! belief, and a CRC over 277 MiB of weights would cost more than the whole publish (no reader
//! checked it on the hot path either). [`read_arena`] accepts a header and payload only if the
//! header is self-consistent (magic, version, shape, offsets equal to the canonical layout),
//! the payload is long enough, the digest matches, and every particle refers to an existing
//! set; an [`ArenaView`] then cannot index out of bounds (a view of slot sets indexes only the
//! slot floats it was given, checked long enough by [`ArenaView::with_slot_sets`]). Both are
//! pure: no iceoryx2, no allocation.

mod error;
mod layout;
mod read;
mod write;

pub use error::ArenaError;
pub use layout::{ArenaInput, ArenaLayout, ArenaSets, ArenaShape, SlotSets};
pub use read::{ArenaView, read_arena, read_arena_structure};
pub use write::write_arena;

use super::Stream;
use iceoryx2::prelude::ZeroCopySend;

/// `b"RBLF"` little-endian.
pub const ARENA_MAGIC: u32 = u32::from_le_bytes(*b"RBLF");
/// Layout version of the arena (2: nets padded to cache lines, sets in a shared slot or inline;
/// 3: the members section).
pub const ARENA_VERSION: u16 = 3;
/// Most networks per set (the learner has two: transition and observation).
pub const MAX_NETS_PER_SET: usize = 4;
/// Section alignment in floats (64 bytes).
pub const SECTION_ALIGN: usize = 16;

/// The stream the arena travels on.
pub const STREAM: Stream = Stream::Belief;

/// Header of a belief arena (an iceoryx2 user header; 104 bytes, no padding).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("robrl.BeliefHeader.v2")]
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
    /// Generation of the shared slot's sets (0 when the sets are inline).
    pub sets_generation: u64,
    /// 0: the sets are in the payload; `s + 1`: in the learner's shared slot `s`.
    pub sets_slot: u32,
    /// CRC-32 of every other header field but `sets_generation` and `sets_slot`
    /// (little-endian, in order) then the payload bytes.
    pub digest: u32,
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
        let mut params = [0; MAX_NETS_PER_SET];
        for (dst, &p) in params.iter_mut().zip(&self.net_params) {
            *dst = p as usize;
        }
        let (sets, particles, state_len) = (
            self.sets as usize,
            self.particles as usize,
            self.state_len as usize,
        );
        match self.slot() {
            None => ArenaShape::new(&params[..k], sets, particles, state_len),
            Some(_) => ArenaShape::with_slot_sets(&params[..k], sets, particles, state_len),
        }
    }

    /// The shared slot holding the sets and their generation, if they are not inline.
    pub fn slot(&self) -> Option<SlotSets> {
        self.sets_slot.checked_sub(1).map(|slot| SlotSets {
            slot,
            generation: self.sets_generation,
        })
    }

    /// The header fields covered by the digest, little-endian, in declaration order.
    /// Where the sets lie (`sets_slot`, `sets_generation`) is not digested: the digest names
    /// the belief laid out, the same when a restarted learner republishes it from a slot of
    /// another generation; the generation is checked against the slot itself.
    fn digested_bytes(&self) -> [u8; 88] {
        let mut b = [0u8; 88];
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
        b
    }
}

/// CRC-32 of `header` (all fields but `digest` and where the sets lie) followed by `payload`'s
/// bytes, little-endian.
pub fn digest(header: &BeliefHeader, payload: &[f32]) -> u32 {
    let mut hasher = Digester::new(header);
    hasher.update(payload);
    hasher.finalize()
}

/// [`digest`] fed section by section, in payload order: the same value as one pass, so a
/// writer can hash each part right after writing it, while it is still in cache.
pub(super) struct Digester(crc32fast::Hasher);

impl Digester {
    /// Starts with the header's digested fields.
    pub(super) fn new(header: &BeliefHeader) -> Self {
        let mut hasher = crc32fast::Hasher::new();
        hasher.update(&header.digested_bytes());
        Self(hasher)
    }

    /// Hashes the next floats of the payload, as their little-endian bytes.
    pub(super) fn update(&mut self, floats: &[f32]) {
        #[cfg(target_endian = "little")]
        {
            // SAFETY: an `f32` is 4 initialised bytes with no padding and `u8` has no invalid
            // values or alignment; the byte slice covers exactly the floats' memory and lives
            // no longer than the borrow of `floats`. On a little-endian target those bytes are
            // the floats' little-endian encoding.
            #[allow(unsafe_code)]
            let bytes = unsafe {
                std::slice::from_raw_parts(
                    floats.as_ptr().cast::<u8>(),
                    std::mem::size_of_val(floats),
                )
            };
            self.0.update(bytes);
        }
        #[cfg(not(target_endian = "little"))]
        {
            let mut buf = [0u8; 4096];
            for chunk in floats.chunks(buf.len() / 4) {
                for (dst, v) in buf.chunks_exact_mut(4).zip(chunk) {
                    dst.copy_from_slice(&v.to_bits().to_le_bytes());
                }
                self.0.update(&buf[..chunk.len() * 4]);
            }
        }
    }

    /// The digest.
    pub(super) fn finalize(self) -> u32 {
        self.0.finalize()
    }
}

#[cfg(test)]
mod tests;
