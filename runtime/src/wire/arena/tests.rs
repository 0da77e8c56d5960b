use super::*;

/// Two sets of (transition 5 params, observation 3 params), three particles, two features each.
struct Fixture {
    nets: Vec<Vec<f32>>,
    particle_sets: Vec<u32>,
    members: Vec<u16>,
    states: Vec<u16>,
}

impl Fixture {
    fn new() -> Self {
        Self {
            nets: vec![
                vec![0.5, -1.0, 2.0, f32::MIN_POSITIVE, -0.0],
                vec![3.0, 4.0, 5.0],
                vec![10.0, 11.0, 12.0, 13.0, 14.0],
                vec![-3.0, -4.0, f32::MAX],
            ],
            particle_sets: vec![1, 0, 1],
            members: vec![4, 0, u16::MAX],
            states: vec![0, 1, 2, 3, u16::MAX, 5],
        }
    }

    /// `f` of the fixture as an arena input (run 9, episode 2, step 4).
    fn with_input<T>(&self, f: impl FnOnce(&ArenaInput<'_>) -> T) -> T {
        let refs: Vec<&[f32]> = self.nets.iter().map(Vec::as_slice).collect();
        f(&ArenaInput {
            run: 9,
            episode: 2,
            step: 4,
            nets_per_set: 2,
            sets: ArenaSets::Inline(&refs),
            particle_sets: &self.particle_sets,
            particle_members: &self.members,
            state_len: 2,
            states: &self.states,
        })
    }

    fn write(&self) -> (BeliefHeader, Vec<f32>) {
        self.with_input(|input| {
            let len = input.shape().expect("valid").floats().expect("fits");
            let mut out = vec![f32::NAN; len];
            let header = write_arena(input, &mut out).expect("written");
            (header, out)
        })
    }
}

#[test]
fn round_trip_borrows_every_net_and_particle_in_place() {
    let fx = Fixture::new();
    let (header, payload) = fx.write();
    assert_eq!(header.magic, ARENA_MAGIC);
    assert_eq!((header.run, header.episode, header.step), (9, 2, 4));
    let view = read_arena(&header, &payload).expect("valid");
    assert_eq!((view.particles(), view.sets()), (3, 2));
    for set in 0..2 {
        for net in 0..2 {
            let got = view.net(set, net).expect("present");
            assert_eq!(
                got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                fx.nets[set * 2 + net]
                    .iter()
                    .map(|v| v.to_bits())
                    .collect::<Vec<_>>()
            );
            // In place: the slice points into the payload.
            assert!(payload.as_ptr_range().contains(&got.as_ptr()));
        }
    }
    assert_eq!(view.particle_set(2), Some(1));
    assert_eq!(view.particle_net(1, 1), Some(&fx.nets[1][..]));
    let state: Vec<u16> = view.particle_state(2).expect("present").collect();
    assert_eq!(state, vec![u16::MAX, 5]);
    assert!(view.net(2, 0).is_none());
    assert!(view.net(0, 2).is_none());
    assert!(view.particle_set(3).is_none());
    assert!(view.particle_state(3).is_none());
    let members: Vec<Option<u16>> = (0..4).map(|p| view.particle_member(p)).collect();
    assert_eq!(members, vec![Some(4), Some(0), Some(u16::MAX), None]);
}

#[test]
fn a_forged_member_is_rejected_even_with_a_matching_digest() {
    let fx = Fixture::new();
    let (mut header, mut payload) = fx.write();
    let layout = header.shape().expect("valid").layout().expect("fits");
    payload[layout.members_offset] = f32::from_bits(1 << 16);
    header.digest = digest(&header, &payload);
    assert!(matches!(
        read_arena(&header, &payload),
        Err(ArenaError::MemberValue {
            particle: 0,
            value: 65536
        })
    ));
    let short = fx.with_input(|input| {
        let input = ArenaInput {
            particle_members: &[0],
            ..*input
        };
        input.shape().map(|_| ())
    });
    assert!(matches!(
        short,
        Err(ArenaError::Members {
            found: 1,
            particles: 3
        })
    ));
}

#[test]
fn sections_are_aligned_and_padding_is_zero() {
    let (header, payload) = Fixture::new().write();
    for offset in [
        header.sets_offset,
        header.particle_sets_offset,
        header.states_offset,
    ] {
        assert_eq!(offset % 64, 0);
    }
    assert_eq!(u64::from(header.set_stride_bytes) % 64, 0);
    assert_eq!(header.payload_bytes, payload.len() as u64 * 4);
    // 8 params per set, padded to 16.
    assert!(payload[8..16].iter().all(|v| v.to_bits() == 0));
    assert!(payload.iter().all(|v| !v.is_nan()));
}

#[test]
fn the_header_is_padding_free() {
    assert_eq!(std::mem::size_of::<BeliefHeader>(), 104);
}

#[test]
fn a_flipped_weight_bit_is_caught_by_the_digest() {
    let (header, mut payload) = Fixture::new().write();
    payload[1] = f32::from_bits(payload[1].to_bits() ^ 1);
    assert!(matches!(
        read_arena(&header, &payload),
        Err(ArenaError::Digest { .. })
    ));
}

#[test]
fn a_changed_header_field_is_caught() {
    let (header, payload) = Fixture::new().write();
    let mut h = header;
    h.step += 1;
    assert!(matches!(
        read_arena(&h, &payload),
        Err(ArenaError::Digest { .. })
    ));
    let mut h = header;
    h.magic ^= 1;
    assert!(matches!(
        read_arena(&h, &payload),
        Err(ArenaError::Magic { .. })
    ));
    let mut h = header;
    h.version += 1;
    assert!(matches!(
        read_arena(&h, &payload),
        Err(ArenaError::Version { .. })
    ));
    let mut h = header;
    h.states_offset += 4;
    assert!(matches!(
        read_arena(&h, &payload),
        Err(ArenaError::Layout {
            field: "states_offset",
            ..
        })
    ));
    let mut h = header;
    h.net_params[3] = 1;
    assert!(matches!(
        read_arena(&h, &payload),
        Err(ArenaError::Layout {
            field: "net_params",
            ..
        })
    ));
    let mut h = header;
    h.particles = u32::MAX;
    assert!(read_arena(&h, &payload).is_err());
    let mut h = header;
    h.nets_per_set = 0;
    assert!(matches!(
        read_arena(&h, &payload),
        Err(ArenaError::NetsPerSet { nets: 0 })
    ));
}

#[test]
fn a_short_payload_is_rejected() {
    let (header, payload) = Fixture::new().write();
    assert!(matches!(
        read_arena(&header, &payload[..payload.len() - 1]),
        Err(ArenaError::Short { .. })
    ));
}

#[test]
fn a_forged_particle_index_is_rejected_even_with_a_matching_digest() {
    let (mut header, mut payload) = Fixture::new().write();
    let at = (header.particle_sets_offset / 4) as usize;
    payload[at] = f32::from_bits(7);
    header.digest = digest(&header, &payload);
    assert!(matches!(
        read_arena(&header, &payload),
        Err(ArenaError::ParticleSet { set: 7, .. })
    ));
}

#[test]
fn a_default_header_is_rejected() {
    assert!(matches!(
        read_arena(&BeliefHeader::default(), &[]),
        Err(ArenaError::Magic { found: 0 })
    ));
}

#[test]
fn bad_inputs_are_rejected_before_writing() {
    let a = [1.0f32, 2.0];
    let b = [1.0f32];
    let mut out = vec![0.0f32; 256];
    let input = |nets: &[&[f32]], particle_sets: &[u32], states: &[u16]| {
        let nets: Vec<&[f32]> = nets.to_vec();
        let particle_sets = particle_sets.to_vec();
        let members = vec![0; particle_sets.len()];
        let states = states.to_vec();
        let input = ArenaInput {
            run: 0,
            episode: 0,
            step: 0,
            nets_per_set: 2,
            sets: ArenaSets::Inline(&nets),
            particle_sets: &particle_sets,
            particle_members: &members,
            state_len: 1,
            states: &states,
        };
        write_arena(&input, &mut out.clone()).map(|_| ())
    };
    assert!(matches!(
        input(&[&a], &[0], &[0]),
        Err(ArenaError::Ragged { .. })
    ));
    assert!(matches!(
        input(&[&a, &b, &b, &b], &[0], &[0]),
        Err(ArenaError::ShapeMismatch { set: 1, net: 0, .. })
    ));
    assert!(matches!(
        input(&[&a, &b], &[1], &[0]),
        Err(ArenaError::ParticleSet { set: 1, .. })
    ));
    assert!(matches!(
        input(&[&a, &b], &[0], &[0, 1]),
        Err(ArenaError::States { .. })
    ));
    assert!(matches!(input(&[&a, &b], &[], &[]), Err(ArenaError::Empty)));
    assert!(matches!(
        input(&[&a, &[]], &[0], &[0]),
        Err(ArenaError::EmptyNet { net: 1 })
    ));
    assert!(input(&[&a, &b], &[0, 0], &[3, 4]).is_ok());
    out.truncate(3);
    let nets: [&[f32]; 2] = [&a, &b];
    let short = ArenaInput {
        run: 0,
        episode: 0,
        step: 0,
        nets_per_set: 2,
        sets: ArenaSets::Inline(&nets),
        particle_sets: &[0],
        particle_members: &[0],
        state_len: 0,
        states: &[],
    };
    assert!(matches!(
        write_arena(&short, &mut out),
        Err(ArenaError::Short { .. })
    ));
}

#[test]
fn shapes_that_overflow_are_rejected() {
    assert!(matches!(
        ArenaShape::new(&[usize::MAX / 2], 3, 1, 0),
        Err(ArenaError::TooLarge)
    ));
    assert!(matches!(
        ArenaShape::new(&[1, 1, 1, 1, 1], 1, 1, 0),
        Err(ArenaError::NetsPerSet { nets: 5 })
    ));
}

#[test]
fn the_structural_read_skips_only_the_digest() {
    let (header, mut payload) = Fixture::new().write();
    payload[1] = f32::from_bits(payload[1].to_bits() ^ 1);
    let view = read_arena_structure(&header, &payload).expect("structure is intact");
    assert_eq!(view.particles(), 3);
    // Structure is still checked: a particle pointing past the sets is refused.
    let (header, mut payload) = Fixture::new().write();
    let at = (header.particle_sets_offset / 4) as usize;
    payload[at] = f32::from_bits(7);
    assert!(matches!(
        read_arena_structure(&header, &payload),
        Err(ArenaError::ParticleSet { .. })
    ));
}

#[test]
fn whatever_the_memory_held_the_arena_and_its_digest_are_the_same() {
    let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
    let written: Vec<_> = [0.0, f32::NAN, f32::from_bits(0xdead_beef)]
        .into_iter()
        .map(|garbage| {
            Fixture::new().with_input(|input| {
                let len = input.shape().expect("valid").floats().expect("fits");
                let mut out = vec![garbage; len];
                let header = write_arena(input, &mut out).expect("written");
                assert_eq!(header.digest, digest(&header, &out), "streamed = one pass");
                (header, bits(&out))
            })
        })
        .collect();
    assert!(written.windows(2).all(|w| w[0] == w[1]));
}

#[test]
fn every_net_of_an_inline_set_starts_on_a_cache_line_and_the_gaps_are_zero() {
    let (header, payload) = Fixture::new().write();
    let view = read_arena(&header, &payload).expect("valid");
    let stride = header.set_stride_bytes as usize / 4;
    assert_eq!(stride, 32, "5 floats then 3, each padded to 16");
    for set in 0..2 {
        for net in 0..2 {
            let at = view.net(set, net).expect("present").as_ptr() as usize;
            assert_eq!(
                (at - payload.as_ptr() as usize) % 64,
                0,
                "set {set} net {net}"
            );
        }
    }
    assert!(payload[5..16].iter().all(|v| v.to_bits() == 0));
    assert!(payload[19..32].iter().all(|v| v.to_bits() == 0));
}

/// The fixture's two sets laid out as a shared slot holds them (the arena's set layout).
fn slot_floats(fx: &Fixture) -> Vec<f32> {
    let (header, payload) = fx.write();
    let sets = 2 * header.set_stride_bytes as usize / 4;
    payload[..sets].to_vec()
}

fn slot_input<'a>(fx: &'a Fixture, net_params: &'a [usize]) -> ArenaInput<'a> {
    ArenaInput {
        run: 9,
        episode: 2,
        step: 4,
        nets_per_set: 2,
        sets: ArenaSets::Slot {
            at: SlotSets {
                slot: 1,
                generation: 6,
            },
            sets: 2,
            net_params,
        },
        particle_sets: &fx.particle_sets,
        particle_members: &fx.members,
        state_len: 2,
        states: &fx.states,
    }
}

#[test]
fn an_arena_of_slot_sets_carries_the_table_only_and_reads_the_nets_from_the_slot() {
    let fx = Fixture::new();
    let input = slot_input(&fx, &[5, 3]);
    let len = input.shape().expect("valid").floats().expect("fits");
    assert_eq!(
        len,
        16 + 16 + 3,
        "3 particle sets padded to 16, 6 state features padded to 16, then 3 members"
    );
    let mut payload = vec![f32::NAN; len];
    let header = write_arena(&input, &mut payload).expect("written");
    assert_eq!((header.sets_slot, header.sets_generation), (2, 6));
    assert_eq!(header.particle_sets_offset, 0);
    let view = read_arena(&header, &payload).expect("valid");
    assert_eq!(
        view.slot(),
        Some(SlotSets {
            slot: 1,
            generation: 6
        })
    );
    assert_eq!(view.net(0, 0), None, "no sets until the slot is given");
    let slot = slot_floats(&fx);
    assert!(matches!(
        view.with_slot_sets(&slot[..slot.len() - 1]),
        Err(ArenaError::SlotShort { .. })
    ));
    let view = view.with_slot_sets(&slot).expect("long enough");
    assert_eq!(view.particle_net(1, 1), Some(&fx.nets[1][..]));
    assert_eq!(view.net(1, 0), Some(&fx.nets[2][..]));
    assert!(
        slot.as_ptr_range()
            .contains(&view.net(1, 1).expect("in").as_ptr())
    );
    let state: Vec<u16> = view.particle_state(2).expect("present").collect();
    assert_eq!(state, vec![u16::MAX, 5]);

    let mut republished = header;
    republished.sets_generation += 2;
    let again = read_arena(&republished, &payload).expect("the same belief, another generation");
    assert_eq!(again.slot().map(|s| s.generation), Some(8));
    let mut inline_with_generation = header;
    inline_with_generation.sets_slot = 0;
    assert!(read_arena(&inline_with_generation, &payload).is_err());
    assert!(matches!(
        slot_input(&fx, &[5]).shape(),
        Err(ArenaError::Ragged { .. })
    ));
}
