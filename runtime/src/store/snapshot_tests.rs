//! The snapshot file: round trip, generations, the fit rule, damage.

use rand::SeedableRng;
use robrl_actors::learner::ParticleNets;
use robrl_actors::learner::mlp::Mlp;

use super::*;

fn nets(seed: u64) -> ParticleNets {
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
    let shape = MlpShape {
        input: 2,
        hidden: 2,
        heads: vec![2],
        dropout: 0.1,
    };
    ParticleNets {
        transition: Mlp::new(shape.clone(), &mut rng).expect("valid"),
        observation: Mlp::new(shape, &mut rng).expect("valid"),
    }
}

/// A small image: three particles, two of them sharing one network set.
fn image() -> LearnerImage {
    let particle = |set, state: &[u16]| ParticleImage {
        set,
        state: FeatureVec::from_slice(state),
        initial: FeatureVec::from_slice(&[0, 0]),
        member: u16::try_from(set).unwrap() + 4,
    };
    LearnerImage {
        book: EpisodeBook::new(7, 10, 0.95, 3),
        sets: Arc::new(SetStore::copies_of(&[nets(1), nets(2)]).expect("same shapes")),
        particles: vec![
            particle(0, &[1, 2]),
            particle(1, &[0, 1]),
            particle(0, &[2, 2]),
        ],
    }
}

fn record(step: u32) -> StepRecord {
    StepRecord {
        episode: 0,
        step,
        action: 1,
        obs: vec![0, 1],
        reward: -1.0,
        terminal: false,
        simulations: 8,
        hit_deadline: false,
        missed_deadline: false,
        belief_digest: 0,
    }
}

fn digest(image: &LearnerImage) -> u64 {
    image.belief().expect("a whole image").digest()
}

fn snapshot_bytes(dir: &Path) -> Vec<u8> {
    let chain = JournalChain::of(&[record(0), record(1)]);
    let path = write(dir, 9, &chain, &image()).expect("writes");
    std::fs::read(path).expect("reads")
}

#[test]
fn a_snapshot_reads_back_as_the_image_it_was_written_from() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bytes = snapshot_bytes(dir.path());
    let snap = decode(&bytes).expect("whole");
    assert_eq!((snap.fingerprint, snap.records), (9, 2));
    assert_eq!(snap.image.book, image().book);
    assert_eq!(snap.image.particles, image().particles);
    assert_eq!(snap.image.sets.len(), 2, "a shared set is written once");
    assert_eq!(digest(&snap.image), digest(&image()));
    let belief = snap.image.belief().expect("whole");
    assert_eq!(belief.distinct_networks(), 2, "sharing comes back");
}

#[test]
fn every_single_byte_flip_of_a_snapshot_is_detected() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bytes = snapshot_bytes(dir.path());
    assert!(bytes.len() > HEADER_LEN + 100, "{} bytes", bytes.len());
    for at in 0..bytes.len() {
        for flip in [0x01u8, 0x02, 0x04, 0x08, 0x10, 0x20, 0x40, 0x80, 0xff] {
            let mut flipped = bytes.clone();
            flipped[at] ^= flip;
            let damage = decode(&flipped).expect_err("a flip is damage");
            let part = if at < HEADER_LEN {
                0
            } else {
                HEADER_LEN as u64
            };
            assert!(
                damage.offset() <= part,
                "byte {at} ^ {flip:#04x}: {damage} at {}",
                damage.offset()
            );
        }
    }
    for cut in 1..bytes.len() {
        assert!(decode(&bytes[..bytes.len() - cut]).is_err(), "cut {cut}");
    }
}

#[test]
fn two_generations_are_kept_and_a_damaged_one_is_set_aside() {
    let dir = tempfile::tempdir().expect("tempdir");
    let first = JournalChain::of(&[record(0)]);
    write(dir.path(), 9, &first, &image()).expect("writes");
    let second = JournalChain::of(&[record(0), record(1)]);
    write(dir.path(), 9, &second, &image()).expect("writes");
    let records = |name| match read_generation(dir.path(), name) {
        Generation::Read(snap) => snap.records,
        other => panic!("{name}: {other:?}"),
    };
    assert_eq!((records(CURRENT), records(PREVIOUS)), (2, 1));
    let current = dir.path().join(CURRENT);
    let mut bytes = std::fs::read(&current).expect("reads");
    bytes[HEADER_LEN + 7] ^= 0x10;
    std::fs::write(&current, &bytes).expect("writes");
    let Generation::Damaged { damage, kept, .. } = read_generation(dir.path(), CURRENT) else {
        panic!("damage unnoticed");
    };
    assert_eq!(damage, SnapshotDamage::BodyChecksum);
    assert_eq!(damage.offset(), HEADER_LEN as u64);
    let kept = kept.expect("kept aside");
    assert_eq!(std::fs::read(&kept).expect("the evidence"), bytes);
    assert!(matches!(
        read_generation(dir.path(), CURRENT),
        Generation::Absent
    ));
    assert_eq!(records(PREVIOUS), 1, "the older generation is intact");
}

#[test]
fn a_snapshot_fits_only_the_journal_it_was_taken_on() {
    let journal = [record(0), record(1), record(2)];
    let snap = Snapshot {
        fingerprint: 9,
        records: 2,
        journal_crc: JournalChain::of(&journal[..2]).crc(),
        image: image(),
    };
    assert_eq!(snap.fits(9, &journal), Ok(()));
    assert_eq!(snap.fits(9, &journal[..2]), Ok(()));
    assert_eq!(
        snap.fits(9, &journal[..1]),
        Err(Misfit::Beyond {
            covers: 2,
            holds: 1
        }),
        "a journal rewound behind the snapshot"
    );
    let mut replaced = journal.clone();
    replaced[1].action = 2;
    assert_eq!(
        snap.fits(9, &replaced),
        Err(Misfit::Rewritten { covers: 2 }),
        "a journal rewound and run again differently"
    );
    assert!(matches!(
        snap.fits(8, &journal),
        Err(Misfit::OtherRun { .. })
    ));
}

#[test]
fn a_snapshot_meta_written_before_members_were_kept_still_reads() {
    // The meta of a snapshot of before members were kept: the same fields, one fewer.
    #[derive(serde::Serialize)]
    struct Older {
        book: EpisodeBook,
        transition: MlpShape,
        observation: MlpShape,
        sets: u32,
        particles: Vec<(u32, Vec<u16>, Vec<u16>)>,
    }
    let img = image();
    let layout = img.sets.layout();
    let older = Older {
        book: img.book.clone(),
        transition: layout.transition().clone(),
        observation: layout.observation().clone(),
        sets: 2,
        particles: vec![(0, vec![1, 2], vec![0, 0])],
    };
    let bytes = rmp_serde::to_vec(&older).expect("encodes");
    let meta: Meta = rmp_serde::from_slice(&bytes).expect("an older meta reads");
    assert!(
        meta.members.is_empty(),
        "no members: each restores as unknown"
    );
    assert_eq!(meta.particles.len(), 1);
}
