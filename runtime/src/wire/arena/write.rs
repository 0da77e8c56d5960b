//! Laying an arena out in place.

use super::{
    ARENA_MAGIC, ARENA_VERSION, ArenaError, ArenaInput, ArenaLayout, ArenaSets, ArenaShape,
    BeliefHeader, Digester, MAX_NETS_PER_SET,
};

/// Lays `input` out into `out[..len]`, writing every float of it (whatever `out` held before),
/// and returns the header with its digest. Each inline set is hashed right after it is copied;
/// sets in a shared slot are named by the header, not copied.
pub fn write_arena(input: &ArenaInput<'_>, out: &mut [f32]) -> Result<BeliefHeader, ArenaError> {
    let shape = input.shape()?;
    let layout = shape.layout()?;
    let have = out.len();
    let out = out.get_mut(..layout.len).ok_or(ArenaError::Short {
        need: layout.len,
        have,
    })?;
    let k = shape.nets_per_set;
    let mut header = header_for(&shape, &layout)?;
    header.run = input.run;
    header.episode = input.episode;
    header.step = input.step;
    if let ArenaSets::Slot { at, .. } = input.sets {
        header.sets_slot = at.slot.checked_add(1).ok_or(ArenaError::TooLarge)?;
        header.sets_generation = at.generation;
    }
    let mut hasher = Digester::new(&header);
    let (sets, rest) = out.split_at_mut(layout.particle_sets_offset);
    if let ArenaSets::Inline(nets) = input.sets {
        let (used, padding) = sets.split_at_mut(layout.sets_len);
        for (set, chunk) in used.chunks_mut(layout.set_stride).enumerate() {
            let mut end = 0;
            for (n, net) in nets[set * k..(set + 1) * k].iter().enumerate() {
                let at = layout.net_offsets[n];
                chunk[end..at].fill(0.0);
                chunk[at..at + net.len()].copy_from_slice(net);
                end = at + net.len();
            }
            chunk[end..].fill(0.0);
            hasher.update(chunk);
        }
        padding.fill(0.0);
        hasher.update(padding);
    }
    let (indices, states) = rest.split_at_mut(layout.states_offset - layout.particle_sets_offset);
    for (slot, &set) in indices.iter_mut().zip(input.particle_sets) {
        *slot = f32::from_bits(set);
    }
    indices[shape.particles..].fill(0.0);
    let (states, members) = states.split_at_mut(layout.members_offset - layout.states_offset);
    let written = states.len().min(input.states.len());
    for (slot, &v) in states.iter_mut().zip(input.states) {
        *slot = f32::from_bits(u32::from(v));
    }
    states[written..].fill(0.0);
    for (slot, &m) in members.iter_mut().zip(input.particle_members) {
        *slot = f32::from_bits(u32::from(m));
    }
    members[shape.particles..].fill(0.0);
    hasher.update(rest);
    header.digest = hasher.finalize();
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
