//! Every decoder of outside bytes, fed random and mutated inputs: the control codec (each
//! message type), the belief-arena reader, the journal reader, the belief-snapshot reader, the
//! state-file reader and the config loader. Each must return a value or a typed rejection and never panic; an arena it
//! accepts must be readable everywhere it says it is (no index out of bounds).
//!
//! Cases per property: proptest's default (256) in CI; the campaign is
//! `PROPTEST_CASES=100000 cargo test --release -p robrl-runtime --test fuzz` (README).
//! Mutations start from valid inputs (an encoded message, a written arena, a journal, a
//! snapshot, a saved state file, the default config), so they reach past the first checks; a
//! snapshot's mutated body is also sealed again under fresh checksums, so its structural
//! decoder is fuzzed too.

use std::sync::OnceLock;

use proptest::prelude::*;
use robrl_runtime::config::{Config, DEFAULT_TOML, Origin, Overrides};
use robrl_runtime::store::StateFile;
use robrl_runtime::store::journal::{self, Journal, StepRecord};
use robrl_runtime::store::snapshot::{self, JournalChain};
use robrl_runtime::wire::arena::{read_arena, write_arena};
use robrl_runtime::wire::{
    ActionMsg, ArenaInput, ArenaShape, BeliefHeader, EpisodeDone, Heartbeat, Message, Observation,
    PlanRequest, Rejections, SimScore, Status, StepOutcome, WorldCommand, WorldReply, decode,
};

/// A mutation of a valid input: flip, overwrite, insert, delete or cut.
#[derive(Clone, Debug)]
enum Edit {
    Flip(usize, u8),
    Set(usize, u8),
    Insert(usize, u8),
    Delete(usize),
    Cut(usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), 1u8..).prop_map(|(at, bits)| Edit::Flip(at, bits)),
        (any::<usize>(), any::<u8>()).prop_map(|(at, b)| Edit::Set(at, b)),
        (any::<usize>(), any::<u8>()).prop_map(|(at, b)| Edit::Insert(at, b)),
        any::<usize>().prop_map(Edit::Delete),
        any::<usize>().prop_map(Edit::Cut),
    ]
}

fn mutate(mut bytes: Vec<u8>, edits: &[Edit]) -> Vec<u8> {
    for e in edits {
        let n = bytes.len();
        match *e {
            Edit::Flip(at, bits) if n > 0 => bytes[at % n] ^= bits,
            Edit::Set(at, b) if n > 0 => bytes[at % n] = b,
            Edit::Insert(at, b) => bytes.insert(at % (n + 1), b),
            Edit::Delete(at) if n > 0 => {
                bytes.remove(at % n);
            }
            Edit::Cut(at) => bytes.truncate(at % (n + 1)),
            _ => {}
        }
    }
    bytes
}

/// Valid encodings of one message of every control type.
fn valid_frames() -> &'static [Vec<u8>] {
    use robrl_runtime::wire::{Actor, ObservationSource, WirePrimitive, encode};
    static FRAMES: OnceLock<Vec<Vec<u8>>> = OnceLock::new();
    FRAMES.get_or_init(|| {
        let (run, episode, step) = (0xdead_beef, 3, 7);
        vec![
            encode(&PlanRequest {
                run,
                episode,
                step,
                steps_left: 13,
                belief_sent_ns: 1 << 60,
            }),
            encode(&ActionMsg {
                run,
                episode,
                step,
                action: 2,
                simulations: 1024,
                planning_us: 170_000,
                hit_deadline: false,
                missed_deadline: true,
                belief_digest: 0x1234_5678,
                handoff_ns: 140_000,
                root: Vec::new(),
            }),
            encode(&StepOutcome {
                run,
                episode,
                step,
                duration: 12,
                robot_obs: vec![1, 0, 1, 0],
                position_m: (6.0, 3.0),
            }),
            encode(&Observation {
                run,
                episode,
                step,
                obs: vec![1, 0, 0, 0, 2],
                reward: 92.0,
                terminal: false,
                source: ObservationSource::Perception,
            }),
            encode(&WorldCommand {
                run,
                episode,
                step,
                seq: 4,
                primitive: WirePrimitive {
                    action: 1,
                    arrive: true,
                },
            }),
            encode(&WorldReply {
                run,
                episode,
                step,
                seq: 4,
                duration: 8,
                handed_over: true,
                served: vec![false, true],
                spot: 2,
                t: 41,
                refused: Some("not this step".into()),
            }),
            encode(&SimScore {
                run,
                episode,
                step,
                reward: -12.0,
                terminal: true,
                frames_from_ns: 10,
                frames_through_ns: 20,
                taken_tools: vec![Some(1), None],
            }),
            encode(&Heartbeat {
                actor: Actor::Perception,
                pid: 4242,
                seq: 9,
            }),
            encode(&Status {
                actor: Actor::Learner,
                text: "belief rebuilt".into(),
            }),
            encode(&EpisodeDone {
                run,
                episode,
                steps: 6,
                ret: 203.145,
                simulations: 6144,
                deadline_misses: 0,
                last: true,
                belief_digest: 0x1234_5678_9abc_def0,
            }),
        ]
        .into_iter()
        .map(|frame| frame.expect("encodes"))
        .collect()
    })
}

/// A written belief arena: 3 sets of 2 networks (5 and 7 floats), 4 particles of 3 features.
fn valid_arena() -> &'static (BeliefHeader, Vec<f32>) {
    static ARENA: OnceLock<(BeliefHeader, Vec<f32>)> = OnceLock::new();
    ARENA.get_or_init(|| {
        let params: Vec<Vec<f32>> = (0..6)
            .map(|n| (0..[5, 7][n % 2]).map(|i| (n * 10 + i) as f32).collect())
            .collect();
        let nets: Vec<&[f32]> = params.iter().map(Vec::as_slice).collect();
        let input = ArenaInput {
            run: 9,
            episode: 1,
            step: 2,
            nets_per_set: 2,
            sets: robrl_runtime::wire::ArenaSets::Inline(&nets),
            particle_sets: &[0, 2, 1, 2],
            particle_members: &[0, 1, 0, 3],
            state_len: 3,
            states: &[1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12],
        };
        let shape = ArenaShape::new(&[5, 7], 3, 4, 3).expect("shape");
        let mut payload = vec![0f32; shape.floats().expect("floats")];
        let header = write_arena(&input, &mut payload).expect("writes");
        (header, payload)
    })
}

/// Reads everything an accepted arena says it holds (out of bounds would panic).
fn read_everything(header: &BeliefHeader, payload: &[f32]) -> bool {
    let Ok(view) = read_arena(header, payload) else {
        return false;
    };
    for set in 0..view.sets() {
        for net in 0..usize::from(header.nets_per_set) {
            assert!(view.net(set, net).is_some());
        }
    }
    for particle in 0..view.particles() {
        assert!(view.particle_set(particle).is_some());
        assert!(
            view.particle_state(particle)
                .is_some_and(|s| s.count() == header.state_len as usize)
        );
    }
    true
}

fn header_bytes(h: &BeliefHeader) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(&h.magic.to_le_bytes());
    b.extend_from_slice(&h.version.to_le_bytes());
    b.extend_from_slice(&h.nets_per_set.to_le_bytes());
    b.extend_from_slice(&h.run.to_le_bytes());
    for v in [
        h.episode,
        h.step,
        h.particles,
        h.sets,
        h.state_len,
        h.set_stride_bytes,
    ] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    for v in h.net_params {
        b.extend_from_slice(&v.to_le_bytes());
    }
    for v in [
        h.sets_offset,
        h.particle_sets_offset,
        h.states_offset,
        h.payload_bytes,
        h.sets_generation,
    ] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b.extend_from_slice(&h.sets_slot.to_le_bytes());
    b.extend_from_slice(&h.digest.to_le_bytes());
    b
}

fn header_from(b: &[u8]) -> BeliefHeader {
    let mut at = 0;
    let mut take = |n: usize| {
        let mut out = [0u8; 8];
        out[..n].copy_from_slice(&b[at..at + n]);
        at += n;
        u64::from_le_bytes(out)
    };
    BeliefHeader {
        magic: take(4) as u32,
        version: take(2) as u16,
        nets_per_set: take(2) as u16,
        run: take(8),
        episode: take(4) as u32,
        step: take(4) as u32,
        particles: take(4) as u32,
        sets: take(4) as u32,
        state_len: take(4) as u32,
        set_stride_bytes: take(4) as u32,
        net_params: [
            take(4) as u32,
            take(4) as u32,
            take(4) as u32,
            take(4) as u32,
        ],
        sets_offset: take(8),
        particle_sets_offset: take(8),
        states_offset: take(8),
        payload_bytes: take(8),
        sets_generation: take(8),
        sets_slot: take(4) as u32,
        digest: take(4) as u32,
    }
}

fn journal_bytes() -> &'static Vec<u8> {
    static JOURNAL: OnceLock<Vec<u8>> = OnceLock::new();
    JOURNAL.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("journal.bin");
        let (mut j, _, _) = Journal::open(&path, 5).expect("opens");
        for step in 0..4 {
            j.append(&StepRecord {
                episode: 0,
                step,
                action: step % 4,
                obs: vec![1, 0, 0, 0, step as u16],
                reward: -12.0,
                terminal: step == 3,
                simulations: 256,
                hit_deadline: false,
                missed_deadline: false,
                belief_digest: 77,
            })
            .expect("appends");
        }
        drop(j);
        std::fs::read(&path).expect("reads")
    })
}

/// A small valid snapshot: three particles, two sharing one of two network sets.
fn snapshot_bytes() -> &'static Vec<u8> {
    use std::sync::Arc;

    use rand::SeedableRng;
    use robrl_actors::episode::EpisodeBook;
    use robrl_actors::learner::mlp::{Mlp, MlpShape};
    use robrl_actors::learner::{LearnerImage, ParticleImage, ParticleNets, SetStore};
    use robrl_domains::FeatureVec;
    static SNAPSHOT: OnceLock<Vec<u8>> = OnceLock::new();
    SNAPSHOT.get_or_init(|| {
        let shape = MlpShape {
            input: 2,
            hidden: 2,
            heads: vec![2, 3],
            dropout: 0.1,
        };
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let mut nets = || ParticleNets {
            transition: Mlp::new(shape.clone(), &mut rng).expect("valid"),
            observation: Mlp::new(shape.clone(), &mut rng).expect("valid"),
        };
        let particle = |set, state: &[u16]| ParticleImage {
            set,
            state: FeatureVec::from_slice(state),
            initial: FeatureVec::from_slice(&[0, 0, 0]),
            member: 1,
        };
        let image = LearnerImage {
            book: EpisodeBook::new(5, 10, 0.95, 2),
            sets: Arc::new(SetStore::copies_of(&[nets(), nets()]).expect("same shapes")),
            particles: vec![
                particle(0, &[1, 2, 0]),
                particle(1, &[0, 1, 1]),
                particle(0, &[2, 2, 2]),
            ],
        };
        let dir = tempfile::tempdir().expect("tempdir");
        let path =
            snapshot::write(dir.path(), 5, &JournalChain::default(), &image).expect("writes");
        std::fs::read(path).expect("reads")
    })
}

/// `header` with the body length and both checksums made right for `body`, then `body`.
fn sealed(header: &[u8], body: &[u8]) -> Vec<u8> {
    let mut h = header.to_vec();
    h[32..40].copy_from_slice(&(body.len() as u64).to_le_bytes());
    h[40..44].copy_from_slice(&crc32fast::hash(body).to_le_bytes());
    let crc = crc32fast::hash(&h[..44]);
    h[44..48].copy_from_slice(&crc.to_le_bytes());
    h.extend_from_slice(body);
    h
}

fn rejects_or_decodes<M: Message>(bytes: &[u8], rejections: &mut Rejections) {
    if let Err(e) = decode::<M>(bytes) {
        rejections.record(M::STREAM, &e);
    }
}

fn decode_every_type(bytes: &[u8]) -> Rejections {
    let mut r = Rejections::default();
    rejects_or_decodes::<PlanRequest>(bytes, &mut r);
    rejects_or_decodes::<ActionMsg>(bytes, &mut r);
    rejects_or_decodes::<StepOutcome>(bytes, &mut r);
    rejects_or_decodes::<Observation>(bytes, &mut r);
    rejects_or_decodes::<WorldCommand>(bytes, &mut r);
    rejects_or_decodes::<WorldReply>(bytes, &mut r);
    rejects_or_decodes::<SimScore>(bytes, &mut r);
    rejects_or_decodes::<Heartbeat>(bytes, &mut r);
    rejects_or_decodes::<Status>(bytes, &mut r);
    rejects_or_decodes::<EpisodeDone>(bytes, &mut r);
    r
}

proptest! {
    #[test]
    fn the_codec_rejects_random_bytes_without_panicking(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
        // The property is that no decoder panics (proptest reports a panic as a failure).
        decode_every_type(&bytes);
    }

    #[test]
    fn the_codec_rejects_mutated_frames_without_panicking(which in 0usize..10, edits in proptest::collection::vec(edit(), 1..6)) {
        let frames = valid_frames();
        let bytes = mutate(frames[which].clone(), &edits);
        let r = decode_every_type(&bytes);
        // Every type but at most the one it still is rejects it, and each rejection is counted.
        prop_assert!(r.total() >= 9);
    }

    #[test]
    fn the_arena_reader_survives_random_headers_and_payloads(
        header in proptest::collection::vec(any::<u8>(), 104),
        payload in proptest::collection::vec(any::<f32>(), 0..200),
    ) {
        read_everything(&header_from(&header), &payload);
    }

    #[test]
    fn the_arena_reader_refuses_or_reads_mutated_arenas(
        header_edits in proptest::collection::vec((0usize..104, 1u8..), 0..3),
        payload_edits in proptest::collection::vec((any::<usize>(), any::<u32>()), 0..3),
        cut in proptest::option::of(any::<usize>()),
    ) {
        let (header, payload) = valid_arena();
        let mut h = header_bytes(header);
        for &(at, bits) in &header_edits {
            h[at] ^= bits;
        }
        let mut p = payload.clone();
        for &(at, bits) in &payload_edits {
            let i = at % p.len();
            p[i] = f32::from_bits(p[i].to_bits() ^ bits.max(1));
        }
        if let Some(cut) = cut {
            p.truncate(cut % (p.len() + 1));
        }
        let accepted = read_everything(&header_from(&h), &p);
        // Edits can cancel out (the same flip twice): compare what is read with the original.
        let same_payload = p.len() == payload.len()
            && p.iter().zip(payload.iter()).all(|(a, b)| a.to_bits() == b.to_bits());
        let untouched = h == header_bytes(header) && same_payload;
        // The digest covers the header and the payload: any change is refused.
        prop_assert_eq!(accepted, untouched);
    }

    #[test]
    fn the_journal_reader_never_panics_and_never_keeps_a_damaged_record(
        edits in proptest::collection::vec(edit(), 0..5),
        random in proptest::collection::vec(any::<u8>(), 0..300),
    ) {
        journal::scan(&random, 20);
        let mutated = mutate(journal_bytes().clone(), &edits);
        let scan = journal::scan(mutated.get(20..).unwrap_or(&[]), 20);
        prop_assert!(scan.intact_len <= mutated.len().saturating_sub(20));
        // What is kept is the journal's own records, in order: a damaged one is never loaded.
        let original = journal::scan(&journal_bytes()[20..], 20);
        prop_assert!(scan.records.len() <= original.records.len());
        prop_assert_eq!(&scan.records[..], &original.records[..scan.records.len()]);
    }

    #[test]
    fn the_snapshot_reader_refuses_every_damaged_snapshot_without_panicking(
        edits in proptest::collection::vec(edit(), 1..5),
        random in proptest::collection::vec(any::<u8>(), 0..300),
    ) {
        prop_assert!(snapshot::decode(&random).is_err(), "random bytes are no snapshot");
        let valid = snapshot_bytes();
        let mutated = mutate(valid.clone(), &edits);
        prop_assert!(snapshot::decode(&mutated).is_err() || mutated == *valid);
        // Past the checksums: the body mutated, then sealed again. Whatever it decodes to is
        // a whole image or a rejection, never a panic.
        let body = mutate(valid[snapshot::HEADER_LEN..].to_vec(), &edits);
        if let Ok(snap) = snapshot::decode(&sealed(&valid[..snapshot::HEADER_LEN], &body)) {
            let _ = snap.image.belief();
        }
    }

    #[test]
    fn the_state_file_reader_rejects_damage_without_panicking(edits in proptest::collection::vec(edit(), 1..5)) {
        let dir = state_dir();
        let file = StateFile::new(dir, "fuzz", 3);
        file.save(&(vec![1u32, 2, 3], "table", Some(0.5f64))).expect("saves");
        let path = dir.join("fuzz.state");
        let bytes = std::fs::read(&path).expect("reads");
        let mutated = mutate(bytes.clone(), &edits);
        std::fs::write(&path, &mutated).expect("writes");
        let loaded = file.load::<(Vec<u32>, String, Option<f64>)>();
        prop_assert!(loaded.is_err() || mutated == bytes, "{:?}", loaded);
    }

    #[test]
    fn the_config_loader_rejects_bad_text_with_one_line(
        edits in proptest::collection::vec(edit(), 1..6),
        random in "\\PC{0,200}",
    ) {
        for text in [String::from_utf8_lossy(&mutate(DEFAULT_TOML.as_bytes().to_vec(), &edits)).into_owned(), random] {
            if let Err(e) = Config::parse(&text, &Origin::Embedded, &Overrides::default()) {
                let message = e.to_string();
                prop_assert!(!message.is_empty() && !message.contains('\n'), "{}", message);
            }
        }
    }
}

/// One directory for the state-file cases (in `/dev/shm` when it exists: no disk sync).
fn state_dir() -> &'static std::path::Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let shm = std::path::Path::new("/dev/shm");
        if shm.is_dir() {
            tempfile::tempdir_in(shm)
        } else {
            tempfile::tempdir()
        }
        .expect("tempdir")
    })
    .path()
}
