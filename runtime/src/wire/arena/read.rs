//! Validating an arena and borrowing it in place.

use super::{ArenaError, ArenaLayout, ArenaShape, BeliefHeader, digest};

/// A validated arena, borrowed in place.
#[derive(Clone, Copy, Debug)]
pub struct ArenaView<'a> {
    header: BeliefHeader,
    shape: ArenaShape,
    layout: ArenaLayout,
    payload: &'a [f32],
    /// The sets: the payload's sets section, or the shared slot's floats once given
    /// ([`ArenaView::with_slot_sets`]; empty before).
    sets: &'a [f32],
}

/// Validates `header` against `payload` (see the module guarantees) and borrows the weights.
pub fn read_arena<'a>(
    header: &BeliefHeader,
    payload: &'a [f32],
) -> Result<ArenaView<'a>, ArenaError> {
    check(header, payload, true)
}

/// [`read_arena`] without the digest: every structural check that makes the view safe to
/// index (header, layout, particle sets, state and member values), in time linear in the
/// particles rather than the weights. For a sample iceoryx2 delivered, which a publisher can no longer write:
/// the planner's hot path. The digest is still in the header, to compare and to log.
pub fn read_arena_structure<'a>(
    header: &BeliefHeader,
    payload: &'a [f32],
) -> Result<ArenaView<'a>, ArenaError> {
    check(header, payload, false)
}

/// The first value of `section` (`u16`s as `f32` bit patterns) whose bits exceed a `u16`: its
/// index and bits.
fn beyond_u16(section: &[f32]) -> Option<(usize, u32)> {
    section
        .iter()
        .map(|v| v.to_bits())
        .enumerate()
        .find(|&(_, bits)| bits > u32::from(u16::MAX))
}

fn check<'a>(
    header: &BeliefHeader,
    payload: &'a [f32],
    verify_digest: bool,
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
    if header.sets_slot == 0 && header.sets_generation != 0 {
        return Err(ArenaError::Layout {
            field: "sets_generation",
            found: header.sets_generation,
            expected: 0,
        });
    }
    let payload = payload.get(..layout.len).ok_or(ArenaError::Short {
        need: layout.len,
        have: payload.len(),
    })?;
    let found = if verify_digest {
        digest(header, payload)
    } else {
        header.digest
    };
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
    if let Some((i, value)) = beyond_u16(&payload[layout.states_offset..layout.members_offset]) {
        return Err(ArenaError::StateValue {
            particle: i / shape.state_len.max(1),
            value,
        });
    }
    if let Some((particle, value)) = beyond_u16(&payload[layout.members_offset..]) {
        return Err(ArenaError::MemberValue { particle, value });
    }
    let sets = if shape.inline_sets {
        &payload[..layout.sets_len]
    } else {
        &[]
    };
    Ok(ArenaView {
        header: *header,
        shape,
        layout,
        payload,
        sets,
    })
}

impl<'a> ArenaView<'a> {
    /// The view with its sets in `slot`, the floats of the shared slot the header names (laid
    /// out from the slot's start); refused when they are fewer than the sets need. A view of
    /// inline sets is returned as it is.
    pub fn with_slot_sets<'b>(self, slot: &'b [f32]) -> Result<ArenaView<'b>, ArenaError>
    where
        'a: 'b,
    {
        if self.shape.inline_sets {
            return Ok(self);
        }
        let sets = slot
            .get(..self.layout.sets_len)
            .ok_or(ArenaError::SlotShort {
                need: self.layout.sets_len,
                have: slot.len(),
            })?;
        Ok(ArenaView { sets, ..self })
    }

    /// The shared slot holding its sets, if they are not inline.
    pub fn slot(&self) -> Option<super::SlotSets> {
        self.header.slot()
    }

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
        self.sets.get(start..start + self.shape.net_params[net])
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

    /// The prior member `particle`'s networks descend from (`u16::MAX`: unknown, a belief
    /// restored from a snapshot that did not keep members).
    pub fn particle_member(&self, particle: usize) -> Option<u16> {
        // Values were checked to fit a u16 in `read_arena`.
        (particle < self.shape.particles)
            .then(|| self.payload[self.layout.members_offset + particle].to_bits() as u16)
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
