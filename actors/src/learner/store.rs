//! The set store: a belief's distinct network sets laid out contiguously in one buffer, so the
//! belief update reads a particle's networks in place and writes a learned set straight into
//! the next store (no per-particle allocation, no clone before the SGD step).
//!
//! Layout ([`SetLayout`]): a set is the transition net's parameters, then the observation
//! net's, each net padded to [`ALIGN_FLOATS`] floats (64 bytes); the set stride is a multiple
//! of 64 bytes and the store's base is 64-byte aligned, so every net of every set starts on a
//! cache line (the aligned path of SIMD loads). Padding floats are zero and never written.
//!
//! Guarantees: [`SetStore::with_capacity`] reserves its buffer once, zeroed lazily by the
//! allocator (pages untouched until a set is written there); pushing and clearing never
//! reallocate, so a store reused across updates allocates nothing once warm. A store's
//! contents are its sets `0..len()` only; which buffer they live in is not part of the belief
//! (the digest and the snapshot image are defined by the sets' contents).
//!
//! Memory: a store lays its sets out in its own heap buffer, or in memory another process
//! reads ([`SetMemory`], [`SetStore::in_memory`]: the runtime's shared-memory slots, so the
//! planner reads the learner's sets where the update wrote them). Such memory is told when a
//! writer starts ([`SetStore::clear`]) and when the sets are complete ([`SetStore::seal`]), so
//! a reader can tell a finished store from one being written ([`SharedSets`]).

use std::fmt;
use std::ops::Range;
use std::sync::Arc;

use super::mlp::{MlpError, MlpRef, MlpShape};
use super::model::{NetsRef, ParticleNets};

/// Floats per 64-byte cache line: every net starts at a multiple of this.
pub const ALIGN_FLOATS: usize = 16;

const ALIGN_BYTES: usize = ALIGN_FLOATS * std::mem::size_of::<f32>();

/// `floats` rounded up to whole cache lines.
const fn padded(floats: usize) -> usize {
    floats.div_ceil(ALIGN_FLOATS) * ALIGN_FLOATS
}

/// Where the two nets of a set live within the set (see the module doc).
#[derive(Clone, Debug, PartialEq)]
pub struct SetLayout {
    transition: MlpShape,
    observation: MlpShape,
    observation_offset: usize,
    stride: usize,
}

impl SetLayout {
    /// The layout of sets of a `transition` and an `observation` net (both valid shapes).
    pub fn new(transition: MlpShape, observation: MlpShape) -> Result<Self, MlpError> {
        transition.validate()?;
        observation.validate()?;
        let observation_offset = padded(transition.num_params());
        let stride = observation_offset + padded(observation.num_params());
        Ok(Self {
            transition,
            observation,
            observation_offset,
            stride,
        })
    }

    /// The layout of `nets`' shapes.
    pub fn of(nets: &ParticleNets) -> Result<Self, MlpError> {
        Self::new(
            nets.transition.shape().clone(),
            nets.observation.shape().clone(),
        )
    }

    /// The transition net's shape.
    pub fn transition(&self) -> &MlpShape {
        &self.transition
    }

    /// The observation net's shape.
    pub fn observation(&self) -> &MlpShape {
        &self.observation
    }

    /// Floats from one set to the next (a multiple of [`ALIGN_FLOATS`]).
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// The transition net's floats within a set.
    pub fn transition_range(&self) -> Range<usize> {
        0..self.transition.num_params()
    }

    /// The observation net's floats within a set (starting at a multiple of [`ALIGN_FLOATS`]).
    pub fn observation_range(&self) -> Range<usize> {
        self.observation_offset..self.observation_offset + self.observation.num_params()
    }

    /// The nets of one set's floats (`set.len() == stride()`), borrowed in place.
    pub fn nets<'a>(&'a self, set: &'a [f32]) -> NetsRef<'a> {
        // The shapes were validated when the layout was made; the ranges hold their parameters.
        NetsRef {
            transition: MlpRef::of_valid(&self.transition, &set[self.transition_range()]),
            observation: MlpRef::of_valid(&self.observation, &set[self.observation_range()]),
        }
    }

    /// One set's floats split into the transition and the observation net's parameters.
    pub fn split_mut<'a>(&self, set: &'a mut [f32]) -> (&'a mut [f32], &'a mut [f32]) {
        let (transition, observation) = set.split_at_mut(self.observation_offset);
        (
            &mut transition[self.transition_range()],
            &mut observation[..self.observation.num_params()],
        )
    }
}

/// Where a store's sets can be read by another process: which shared slot, and the generation
/// its sets were completed in (even; odd while a writer is at work).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SharedSets {
    /// The slot (the runtime's name for one of its shared buffers).
    pub slot: u32,
    /// Generation of the completed sets.
    pub generation: u64,
}

/// Memory a store lays its sets out in, other than its own heap buffer: 64-byte aligned floats
/// that another process may read (see the module doc).
pub trait SetMemory: Send + Sync + fmt::Debug {
    /// The floats (64-byte aligned at the start).
    fn floats(&self) -> &[f32];
    /// The floats, to write.
    fn floats_mut(&mut self) -> &mut [f32];
    /// A writer starts: readers must not trust the contents until [`SetMemory::end_write`].
    fn begin_write(&mut self);
    /// The contents are complete: the generation readers may check.
    fn end_write(&mut self);
    /// Where another process reads it, and the generation of its last completed contents.
    fn shared(&self) -> SharedSets;
}

/// A store's buffer: its own heap floats, or memory shared with a reader.
#[derive(Debug)]
enum Buffer {
    Heap(Vec<f32>),
    Shared(Box<dyn SetMemory>),
}

impl Buffer {
    fn floats(&self) -> &[f32] {
        match self {
            Buffer::Heap(floats) => floats,
            Buffer::Shared(memory) => memory.floats(),
        }
    }

    fn floats_mut(&mut self) -> &mut [f32] {
        match self {
            Buffer::Heap(floats) => floats,
            Buffer::Shared(memory) => memory.floats_mut(),
        }
    }
}

/// Distinct network sets in one 64-byte aligned buffer (see the module doc).
#[derive(Debug)]
pub struct SetStore {
    layout: Arc<SetLayout>,
    buffer: Buffer,
    base: usize,
    capacity: usize,
    len: usize,
}

impl SetStore {
    /// An empty store of up to `capacity` sets of `layout`.
    pub fn with_capacity(layout: Arc<SetLayout>, capacity: usize) -> Self {
        let floats = capacity * layout.stride + ALIGN_FLOATS - 1;
        // `vec![0.0; n]` allocates zeroed memory: the pages are touched only when written.
        let buffer = vec![0.0_f32; floats];
        let misaligned = (buffer.as_ptr() as usize % ALIGN_BYTES) / std::mem::size_of::<f32>();
        let base = (ALIGN_FLOATS - misaligned) % ALIGN_FLOATS;
        Self {
            layout,
            buffer: Buffer::Heap(buffer),
            base,
            capacity,
            len: 0,
        }
    }

    /// An empty store of up to `capacity` sets of `layout` in `memory`, which must be 64-byte
    /// aligned and hold `capacity` sets.
    pub fn in_memory(
        layout: Arc<SetLayout>,
        capacity: usize,
        memory: Box<dyn SetMemory>,
    ) -> Result<Self, StoreError> {
        let floats = memory.floats();
        let need = capacity * layout.stride;
        if floats.len() < need {
            return Err(StoreError::MemoryTooSmall {
                need,
                have: floats.len(),
            });
        }
        if !(floats.as_ptr() as usize).is_multiple_of(ALIGN_BYTES) {
            return Err(StoreError::Misaligned);
        }
        Ok(Self {
            layout,
            buffer: Buffer::Shared(memory),
            base: 0,
            capacity,
            len: 0,
        })
    }

    /// A store of up to `capacity` (at least `len()`) sets in `memory`, holding copies of
    /// `self`'s sets, sealed.
    pub fn copy_into(
        &self,
        capacity: usize,
        memory: Box<dyn SetMemory>,
    ) -> Result<Self, StoreError> {
        let capacity = capacity.max(self.len);
        let mut copy = Self::in_memory(Arc::clone(&self.layout), capacity, memory)?;
        copy.clear();
        let n = self.floats().len();
        copy.buffer.floats_mut()[..n].copy_from_slice(self.floats());
        copy.len = self.len;
        copy.seal();
        Ok(copy)
    }

    /// Where another process reads these sets, if they live in shared memory.
    pub fn shared(&self) -> Option<SharedSets> {
        match &self.buffer {
            Buffer::Heap(_) => None,
            Buffer::Shared(memory) => Some(memory.shared()),
        }
    }

    /// The sets are complete (after an update or a restore): shared memory gets a new
    /// generation for its readers. A heap store has nothing to do.
    pub fn seal(&mut self) {
        if let Buffer::Shared(memory) = &mut self.buffer {
            memory.end_write();
        }
    }

    /// A store holding copies of `sets`, in order (a snapshot's or a test's networks).
    pub fn from_nets<'a>(
        layout: Arc<SetLayout>,
        sets: impl ExactSizeIterator<Item = NetsRef<'a>>,
    ) -> Result<Self, StoreError> {
        let mut store = Self::with_capacity(layout, sets.len());
        for (index, nets) in sets.enumerate() {
            store
                .push_copy(nets)
                .ok_or(StoreError::Shape { set: index })?;
        }
        Ok(store)
    }

    /// A store holding copies of `sets` in order, laid out for the first one's shapes.
    pub fn copies_of(sets: &[ParticleNets]) -> Result<Self, StoreError> {
        let first = sets.first().ok_or(StoreError::Empty)?;
        let layout = SetLayout::of(first).map_err(|_| StoreError::Shape { set: 0 })?;
        Self::from_nets(Arc::new(layout), sets.iter().map(ParticleNets::view))
    }

    /// The layout of its sets.
    pub fn layout(&self) -> &Arc<SetLayout> {
        &self.layout
    }

    /// Sets held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// `true` when no set is held.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Sets it can hold.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Forgets every set (the buffer is kept for the next ones); shared memory is marked as
    /// being written until [`SetStore::seal`].
    pub fn clear(&mut self) {
        if let Buffer::Shared(memory) = &mut self.buffer {
            memory.begin_write();
        }
        self.len = 0;
    }

    /// The floats of sets `0..len()`, from the 64-byte aligned base.
    pub fn floats(&self) -> &[f32] {
        &self.buffer.floats()[self.base..self.base + self.len * self.layout.stride]
    }

    /// The floats of set `set` (`< len()`).
    pub fn set(&self, set: u32) -> &[f32] {
        let start = self.base + set as usize * self.layout.stride;
        assert!((set as usize) < self.len, "set {set} of {}", self.len);
        &self.buffer.floats()[start..start + self.layout.stride]
    }

    /// The nets of set `set` (`< len()`), borrowed in place.
    pub fn nets(&self, set: u32) -> NetsRef<'_> {
        self.layout.nets(self.set(set))
    }

    /// A new set at the end: its index and its floats, to be written whole (they hold whatever
    /// an earlier set left there; the padding is zero). `None` when the store is full.
    pub fn push(&mut self) -> Option<(u32, &mut [f32])> {
        if self.len == self.capacity {
            return None;
        }
        let index = self.len as u32;
        let start = self.base + self.len * self.layout.stride;
        self.len += 1;
        Some((
            index,
            &mut self.buffer.floats_mut()[start..start + self.layout.stride],
        ))
    }

    /// A copy of `nets` as a new set; `None` when the store is full or `nets` is of another
    /// layout.
    pub fn push_copy(&mut self, nets: NetsRef<'_>) -> Option<u32> {
        if nets.transition.shape() != self.layout.transition()
            || nets.observation.shape() != self.layout.observation()
        {
            return None;
        }
        let layout = Arc::clone(&self.layout);
        let (index, floats) = self.push()?;
        let (transition, observation) = layout.split_mut(floats);
        transition.copy_from_slice(nets.transition.params());
        observation.copy_from_slice(nets.observation.params());
        Some(index)
    }
}

/// A part of a cleared store that one writer fills with up to `capacity` sets, numbered from
/// `first` ([`SetStore::regions`]: the chunks of a chunked belief update, each writing its own
/// region, on threads of their own).
#[derive(Debug)]
pub struct Region<'a> {
    floats: &'a mut [f32],
    stride: usize,
    first: u32,
    capacity: usize,
    len: usize,
}

impl Region<'_> {
    /// A new set at the region's end: its index in the store and its floats, to be written
    /// whole (as [`SetStore::push`]). `None` when the region is full.
    pub fn push(&mut self) -> Option<(u32, &mut [f32])> {
        if self.len == self.capacity {
            return None;
        }
        let index = self.first + self.len as u32;
        let start = self.len * self.stride;
        self.len += 1;
        Some((index, &mut self.floats[start..start + self.stride]))
    }

    /// Sets written.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Sets it can hold.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// `true` before the first push.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

impl SetStore {
    /// Splits a cleared store into consecutive regions of `shares[c]` sets (region `c`'s sets
    /// numbered from the sum of the shares before it). Write them, then hand their lengths to
    /// [`SetStore::close_regions`].
    ///
    /// # Panics
    /// If the store holds sets, or the shares exceed its capacity.
    pub fn regions(&mut self, shares: &[usize]) -> Vec<Region<'_>> {
        assert!(
            self.len == 0,
            "regions of a store holding {} sets",
            self.len
        );
        let total: usize = shares.iter().sum();
        assert!(
            total <= self.capacity,
            "regions of {total} sets in a store of {}",
            self.capacity
        );
        let stride = self.layout.stride;
        let base = self.base;
        let mut rest = &mut self.buffer.floats_mut()[base..base + total * stride];
        let mut first = 0u32;
        shares
            .iter()
            .map(|&share| {
                let (floats, tail) = std::mem::take(&mut rest).split_at_mut(share * stride);
                rest = tail;
                let region = Region {
                    floats,
                    stride,
                    first,
                    capacity: share,
                    len: 0,
                };
                first += share as u32;
                region
            })
            .collect()
    }

    /// Ends a write by [`SetStore::regions`] of `shares` whose regions hold `filled[c]` sets:
    /// the sets move down to be consecutive (in region order) and the store holds them all.
    /// Returns per region how far its set indices moved down (the unfilled places before it).
    ///
    /// # Panics
    /// If the lengths do not fit the shares.
    pub fn close_regions(&mut self, shares: &[usize], filled: &[usize]) -> Vec<u32> {
        assert_eq!(shares.len(), filled.len(), "one length per region");
        let stride = self.layout.stride;
        let base = self.base;
        let floats = self.buffer.floats_mut();
        let (mut from, mut to) = (0usize, 0usize);
        let mut shifts = Vec::with_capacity(shares.len());
        for (&share, &len) in shares.iter().zip(filled) {
            assert!(len <= share, "a region of {share} sets holds {len}");
            shifts.push((from - to) as u32);
            if from != to && len > 0 {
                let src = base + from * stride;
                floats.copy_within(src..src + len * stride, base + to * stride);
            }
            from += share;
            to += len;
        }
        self.len = to;
        shifts
    }
}

impl Clone for SetStore {
    /// A store of the same capacity holding copies of the same sets, in a heap buffer of its
    /// own (aligned anew: a plain copy of the `Vec` could land on another alignment).
    fn clone(&self) -> Self {
        let mut copy = Self::with_capacity(Arc::clone(&self.layout), self.capacity);
        let (base, n) = (copy.base, self.floats().len());
        copy.buffer.floats_mut()[base..base + n].copy_from_slice(self.floats());
        copy.len = self.len;
        copy
    }
}

/// Sets that do not fit a store.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum StoreError {
    /// No set to take the layout from.
    #[error("no network set")]
    Empty,
    /// A set of another shape than the store's.
    #[error("network set {set} is of another shape than the store's")]
    Shape {
        /// The set.
        set: usize,
    },
    /// Memory too small for the store's capacity.
    #[error("set memory of {have} floats, the store needs {need}")]
    MemoryTooSmall {
        /// Floats needed.
        need: usize,
        /// Floats given.
        have: usize,
    },
    /// Memory not 64-byte aligned.
    #[error("set memory is not 64-byte aligned")]
    Misaligned,
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_pcg::Pcg64Mcg;

    use super::super::mlp::Mlp;
    use super::*;

    fn nets(seed: u64, input: usize) -> ParticleNets {
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let shape = MlpShape {
            input,
            hidden: 5,
            heads: vec![2, 3],
            dropout: 0.1,
        };
        ParticleNets {
            transition: Mlp::new(shape.clone(), &mut rng).expect("valid shape"),
            observation: Mlp::new(
                MlpShape {
                    input: input + 1,
                    ..shape
                },
                &mut rng,
            )
            .expect("valid shape"),
        }
    }

    #[test]
    fn every_net_of_every_set_starts_on_a_cache_line_and_reads_back_in_place() {
        let sets = [nets(1, 3), nets(2, 3), nets(3, 3)];
        let layout = Arc::new(SetLayout::of(&sets[0]).expect("valid"));
        assert_eq!(layout.stride() % ALIGN_FLOATS, 0);
        assert_eq!(layout.observation_range().start % ALIGN_FLOATS, 0);
        let store = SetStore::from_nets(Arc::clone(&layout), sets.iter().map(ParticleNets::view))
            .expect("same shapes");
        assert_eq!(store.len(), 3);
        for (i, set) in sets.iter().enumerate() {
            let held = store.nets(i as u32);
            for (net, params) in [
                (held.transition, set.transition.params()),
                (held.observation, set.observation.params()),
            ] {
                assert_eq!(net.params(), params);
                assert_eq!(net.params().as_ptr() as usize % ALIGN_BYTES, 0);
            }
        }
        let padding =
            &store.set(0)[layout.transition_range().end..layout.observation_range().start];
        assert!(padding.iter().all(|&p| p.to_bits() == 0), "zero padding");
    }

    #[test]
    fn a_full_store_or_a_set_of_another_shape_is_refused_and_clear_keeps_the_buffer() {
        let layout = Arc::new(SetLayout::of(&nets(1, 3)).expect("valid"));
        let mut store = SetStore::with_capacity(layout, 1);
        assert_eq!(store.push_copy(nets(2, 4).view()), None, "another shape");
        assert_eq!(store.push_copy(nets(2, 3).view()), Some(0));
        assert_eq!(store.push_copy(nets(3, 3).view()), None, "full");
        let before = store.floats().as_ptr();
        store.clear();
        assert!(store.is_empty());
        assert_eq!(store.push_copy(nets(3, 3).view()), Some(0));
        assert_eq!(store.floats().as_ptr(), before, "the same buffer");
        assert_eq!(
            store.nets(0).transition.params(),
            nets(3, 3).transition.params()
        );
    }

    #[test]
    fn regions_are_written_apart_and_closed_into_consecutive_sets() {
        let layout = Arc::new(SetLayout::of(&nets(1, 3)).expect("valid"));
        let stride = layout.stride();
        let mut store = SetStore::with_capacity(layout, 7);
        let shares = [3, 2, 2];
        let mut regions = store.regions(&shares);
        // Region 0 fills 2 of 3, region 1 both, region 2 one: set value = its index + 1.
        for (region, n) in regions.iter_mut().zip([2, 2, 1]) {
            for _ in 0..n {
                let (index, floats) = region.push().expect("room");
                floats.fill(index as f32 + 1.0);
            }
        }
        assert_eq!(regions[1].push().map(|(i, _)| i), None, "region 1 is full");
        let filled: Vec<usize> = regions.iter().map(Region::len).collect();
        assert_eq!(filled, [2, 2, 1]);
        drop(regions);
        let shifts = store.close_regions(&shares, &filled);
        assert_eq!(shifts, [0, 1, 1], "one hole before regions 1 and 2");
        assert_eq!(store.len(), 5);
        let firsts: Vec<f32> = (0..5).map(|s| store.set(s)[0]).collect();
        assert_eq!(firsts, [1.0, 2.0, 4.0, 5.0, 6.0], "indices 0,1 | 3,4 | 5");
        assert!(store.set(2).iter().all(|&x| x == 4.0), "whole sets moved");
        assert_eq!(store.floats().len(), 5 * stride);
    }
}
