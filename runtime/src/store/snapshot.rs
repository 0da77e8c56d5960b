//! Belief snapshots: the learner's whole state after journal record `n`
//! ([`robrl_actors::learner::LearnerImage`]), so a restarted learner replays only the records
//! after it instead of the whole journal.
//!
//! File (all integers little-endian): a 48-byte header
//!
//! | at | what |
//! |---|---|
//! | 0 | magic `RBRLSNAP` |
//! | 8 | `u32` format version ([`SNAPSHOT_VERSION`]) |
//! | 12 | `u64` fingerprint of the belief keys (the journal's, [`crate::config::fingerprint`]) |
//! | 20 | `u64` journal records covered, `n` |
//! | 28 | `u32` CRC-32 of those records' payloads, in order ([`JournalChain`]) |
//! | 32 | `u64` body length |
//! | 40 | `u32` CRC-32 of the body |
//! | 44 | `u32` CRC-32 of the header's first 44 bytes |
//!
//! then the body: a `u32` length and the msgpack of the small part (the episode book, the two
//! network shapes, the number of network sets, each particle's set index, state and `initial`),
//! then every network set's parameters as raw `f32`, set by set (the transition net, then the
//! observation net), each shared set written once.
//!
//! Guarantees:
//! - [`decode`] reads any bytes without panicking; every single-byte change of a snapshot is
//!   detected (the header and the body each under a CRC-32; tested exhaustively on a small
//!   one), reported with the byte offset of the part that is wrong.
//! - [`write`] is atomic and durable: a temporary sibling, written, fsynced, then the current
//!   generation `belief.snap` is renamed to `belief.snap.prev` and the temporary to
//!   `belief.snap`, then the directory is fsynced. Two generations are kept; a crash at any
//!   point leaves at least one whole snapshot if one existed.
//! - The fit rule ([`Snapshot::fits`]): a snapshot applies to a journal only if it has the
//!   journal's fingerprint, covers no more records than the journal holds, and the CRC of the
//!   journal's first `n` records is the one it was taken after; so a snapshot never applies to a
//!   journal that was rewound ([`crate::resume`]), replaced or set aside.
//! - [`read_generation`] keeps a damaged snapshot aside ([`super::aside`], tag `damaged`)
//!   under a new name, never deleting it, so the next start does not meet it again.

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use robrl_actors::episode::EpisodeBook;
use robrl_actors::learner::mlp::MlpShape;
use robrl_actors::learner::{LearnerImage, ParticleImage, SetLayout, SetStore};
use robrl_domains::FeatureVec;
use serde::{Deserialize, Serialize};

use super::StepRecord;

/// `b"RBRLSNAP"`.
pub const SNAPSHOT_MAGIC: [u8; 8] = *b"RBRLSNAP";
/// Format version.
pub const SNAPSHOT_VERSION: u32 = 1;
/// Header bytes.
pub const HEADER_LEN: usize = 48;
/// The newest generation's file name.
pub const CURRENT: &str = "belief.snap";
/// The generation before it.
pub const PREVIOUS: &str = "belief.snap.prev";

/// The CRC-32 of a run of journal records: their msgpack payloads (the bytes the journal's
/// frames hold), in order.
#[derive(Clone, Debug, Default)]
pub struct JournalChain {
    hasher: crc32fast::Hasher,
    records: u64,
}

impl JournalChain {
    /// Takes in the next record.
    pub fn push(&mut self, record: &StepRecord) {
        if let Ok(payload) = rmp_serde::to_vec(record) {
            self.hasher.update(&payload);
        }
        self.records += 1;
    }

    /// Records taken in.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// The CRC-32 so far.
    pub fn crc(&self) -> u32 {
        self.hasher.clone().finalize()
    }

    /// The chain of `records`.
    pub fn of(records: &[StepRecord]) -> Self {
        let mut chain = Self::default();
        for record in records {
            chain.push(record);
        }
        chain
    }
}

/// What is wrong with a snapshot's bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SnapshotDamage {
    /// Shorter than a header.
    #[error("{0} bytes, shorter than a snapshot header")]
    Short(usize),
    /// Not a snapshot of this format.
    #[error("not a robrl snapshot of format {SNAPSHOT_VERSION}")]
    Format,
    /// The header does not match its checksum.
    #[error("a header checksum mismatch")]
    HeaderChecksum,
    /// The body is not as long as the header says.
    #[error("a body of {found} bytes, the header says {expected}")]
    Length {
        /// Bytes after the header.
        found: u64,
        /// The header's body length.
        expected: u64,
    },
    /// The body does not match its checksum.
    #[error("a body checksum mismatch")]
    BodyChecksum,
    /// The body's structure is not a snapshot's.
    #[error("a body that is not a learner image")]
    Body,
}

impl SnapshotDamage {
    /// The byte offset of the part that is wrong.
    pub fn offset(self) -> u64 {
        match self {
            SnapshotDamage::Short(_) | SnapshotDamage::Format | SnapshotDamage::HeaderChecksum => 0,
            SnapshotDamage::Length { .. } | SnapshotDamage::BodyChecksum | SnapshotDamage::Body => {
                HEADER_LEN as u64
            }
        }
    }
}

/// Why a snapshot could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum SnapshotError {
    /// Reading or writing failed.
    #[error("snapshot {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The small part could not be encoded.
    #[error("snapshot {path}: encoding: {source}")]
    Encode {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: rmp_serde::encode::Error,
    },
    /// The belief's networks are not all of one shape (never, for a belief of one prior).
    #[error("snapshot {path}: the belief's networks are not all of one shape")]
    Shapes {
        /// The file.
        path: PathBuf,
    },
}

/// A decoded snapshot.
#[derive(Clone, Debug)]
pub struct Snapshot {
    /// The belief keys' fingerprint it was taken under.
    pub fingerprint: u64,
    /// Journal records it covers.
    pub records: u64,
    /// CRC-32 of those records ([`JournalChain`]).
    pub journal_crc: u32,
    /// The learner's state after them.
    pub image: LearnerImage,
}

/// Why a snapshot does not apply to a journal.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Misfit {
    /// Another config's.
    #[error("taken under fingerprint {found:016x}, the journal's is {expected:016x}")]
    OtherRun {
        /// The snapshot's.
        found: u64,
        /// The journal's.
        expected: u64,
    },
    /// It covers more records than the journal holds.
    #[error("it covers {covers} records, the journal holds {holds}")]
    Beyond {
        /// Records covered.
        covers: u64,
        /// Records in the journal.
        holds: u64,
    },
    /// The journal's first records are not those it was taken after.
    #[error("the journal's first {covers} records are not those it was taken after")]
    Rewritten {
        /// Records covered.
        covers: u64,
    },
}

impl Snapshot {
    /// Whether it applies to `journal` of the run `fingerprint` (the fit rule of the module
    /// doc).
    pub fn fits(&self, fingerprint: u64, journal: &[StepRecord]) -> Result<(), Misfit> {
        if self.fingerprint != fingerprint {
            return Err(Misfit::OtherRun {
                found: self.fingerprint,
                expected: fingerprint,
            });
        }
        let holds = journal.len() as u64;
        if self.records > holds {
            return Err(Misfit::Beyond {
                covers: self.records,
                holds,
            });
        }
        let covered = &journal[..self.records as usize];
        if JournalChain::of(covered).crc() != self.journal_crc {
            return Err(Misfit::Rewritten {
                covers: self.records,
            });
        }
        Ok(())
    }
}

/// The small part of the body.
#[derive(Serialize, Deserialize)]
struct Meta {
    book: EpisodeBook,
    transition: MlpShape,
    observation: MlpShape,
    sets: u32,
    particles: Vec<(u32, Vec<u16>, Vec<u16>)>,
    /// Each particle's prior member ([`ParticleImage::member`]). Last and defaulted: a
    /// snapshot written before members were kept (an array one element shorter) reads with
    /// every member [`UNKNOWN_MEMBER`], so an older robot's snapshot still restores.
    #[serde(default)]
    members: Vec<u16>,
}

/// The member of a particle restored from a snapshot that did not keep members.
pub const UNKNOWN_MEMBER: u16 = u16::MAX;

/// Writes `image` (taken after `chain`'s records, under `fingerprint`) as the newest snapshot
/// generation in `dir`, the older one kept as [`PREVIOUS`]; returns the file written.
pub fn write(
    dir: &Path,
    fingerprint: u64,
    chain: &JournalChain,
    image: &LearnerImage,
) -> Result<PathBuf, SnapshotError> {
    let target = dir.join(CURRENT);
    // The temporaries' pattern of `write_atomic`, so a killed writer's is found and removed
    // (`super::remove_stale_temporaries`).
    let tmp = dir.join(format!(".{CURRENT}.tmp-{}-0", std::process::id()));
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| SnapshotError::Io { path, source }
    };
    let written = write_file(&tmp, fingerprint, chain, image);
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    if target.exists() {
        std::fs::rename(&target, dir.join(PREVIOUS)).map_err(io(&target))?;
    }
    std::fs::rename(&tmp, &target).map_err(io(&target))?;
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(io(dir))?;
    Ok(target)
}

/// Writes the snapshot file at `path` (header last, once the body's checksum is known) and
/// syncs it.
fn write_file(
    path: &Path,
    fingerprint: u64,
    chain: &JournalChain,
    image: &LearnerImage,
) -> Result<(), SnapshotError> {
    let io = |source| SnapshotError::Io {
        path: path.to_path_buf(),
        source,
    };
    let shapes = |path: &Path| SnapshotError::Shapes {
        path: path.to_path_buf(),
    };
    if image.sets.is_empty() {
        return Err(shapes(path));
    }
    // Every set of a store has the store's shapes.
    let layout = image.sets.layout();
    let (transition, observation) = (layout.transition(), layout.observation());
    let meta = Meta {
        book: image.book.clone(),
        transition: transition.clone(),
        observation: observation.clone(),
        sets: image.sets.len() as u32,
        particles: image
            .particles
            .iter()
            .map(|p| {
                (
                    p.set,
                    p.state.as_slice().to_vec(),
                    p.initial.as_slice().to_vec(),
                )
            })
            .collect(),
        members: image.particles.iter().map(|p| p.member).collect(),
    };
    let meta = rmp_serde::to_vec(&meta).map_err(|source| SnapshotError::Encode {
        path: path.to_path_buf(),
        source,
    })?;
    let file = File::create(path).map_err(io)?;
    let mut out = BufWriter::with_capacity(1 << 20, file);
    out.write_all(&[0; HEADER_LEN]).map_err(io)?;
    let mut body = HashingWriter {
        out: &mut out,
        hasher: crc32fast::Hasher::new(),
        len: 0,
    };
    body.put(&(meta.len() as u32).to_le_bytes()).map_err(io)?;
    body.put(&meta).map_err(io)?;
    let mut chunk = Vec::with_capacity(1 << 16);
    for set in 0..image.sets.len() as u32 {
        let set = image.sets.nets(set);
        for params in [set.transition.params(), set.observation.params()] {
            for block in params.chunks(1 << 14) {
                chunk.clear();
                chunk.extend(block.iter().flat_map(|p| p.to_le_bytes()));
                body.put(&chunk).map_err(io)?;
            }
        }
    }
    let (body_crc, body_len) = (body.hasher.finalize(), body.len);
    let header = header(fingerprint, chain, body_len, body_crc);
    let mut file = out.into_inner().map_err(|e| io(e.into_error()))?;
    file.seek(SeekFrom::Start(0)).map_err(io)?;
    file.write_all(&header).map_err(io)?;
    file.sync_all().map_err(io)
}

/// A writer that checksums and counts what passes through it.
struct HashingWriter<'a, W: Write> {
    out: &'a mut W,
    hasher: crc32fast::Hasher,
    len: u64,
}

impl<W: Write> HashingWriter<'_, W> {
    fn put(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.hasher.update(bytes);
        self.len += bytes.len() as u64;
        self.out.write_all(bytes)
    }
}

fn header(fingerprint: u64, chain: &JournalChain, body_len: u64, body_crc: u32) -> Vec<u8> {
    let mut h = Vec::with_capacity(HEADER_LEN);
    h.extend_from_slice(&SNAPSHOT_MAGIC);
    h.extend_from_slice(&SNAPSHOT_VERSION.to_le_bytes());
    h.extend_from_slice(&fingerprint.to_le_bytes());
    h.extend_from_slice(&chain.records().to_le_bytes());
    h.extend_from_slice(&chain.crc().to_le_bytes());
    h.extend_from_slice(&body_len.to_le_bytes());
    h.extend_from_slice(&body_crc.to_le_bytes());
    let crc = crc32fast::hash(&h);
    h.extend_from_slice(&crc.to_le_bytes());
    h
}

fn u32_at(bytes: &[u8], at: usize) -> u32 {
    let mut b = [0; 4];
    b.copy_from_slice(&bytes[at..at + 4]);
    u32::from_le_bytes(b)
}

fn u64_at(bytes: &[u8], at: usize) -> u64 {
    let mut b = [0; 8];
    b.copy_from_slice(&bytes[at..at + 8]);
    u64::from_le_bytes(b)
}

/// Journal records covered by the snapshot file at `path`, from its header alone (its magic,
/// version and header checksum checked; the body is not read): `None` when there is none or
/// its header is not whole (for `robrl status`, which must not read a large file per request).
pub fn covered_records(path: &Path) -> Option<u64> {
    use std::io::Read;
    let mut header = [0; HEADER_LEN];
    std::fs::File::open(path)
        .ok()?
        .read_exact(&mut header)
        .ok()?;
    let whole = header[..8] == SNAPSHOT_MAGIC
        && u32_at(&header, 8) == SNAPSHOT_VERSION
        && crc32fast::hash(&header[..44]) == u32_at(&header, 44);
    whole.then(|| u64_at(&header, 20))
}

/// Decodes a snapshot file's bytes. Pure: never panics, whatever the bytes.
pub fn decode(bytes: &[u8]) -> Result<Snapshot, SnapshotDamage> {
    if bytes.len() < HEADER_LEN {
        return Err(SnapshotDamage::Short(bytes.len()));
    }
    let header = &bytes[..HEADER_LEN];
    if header[..8] != SNAPSHOT_MAGIC || u32_at(header, 8) != SNAPSHOT_VERSION {
        return Err(SnapshotDamage::Format);
    }
    if crc32fast::hash(&header[..44]) != u32_at(header, 44) {
        return Err(SnapshotDamage::HeaderChecksum);
    }
    let body = &bytes[HEADER_LEN..];
    let expected = u64_at(header, 32);
    if body.len() as u64 != expected {
        return Err(SnapshotDamage::Length {
            found: body.len() as u64,
            expected,
        });
    }
    if crc32fast::hash(body) != u32_at(header, 40) {
        return Err(SnapshotDamage::BodyChecksum);
    }
    Ok(Snapshot {
        fingerprint: u64_at(header, 12),
        records: u64_at(header, 20),
        journal_crc: u32_at(header, 28),
        image: image(body).ok_or(SnapshotDamage::Body)?,
    })
}

/// The image in a checksummed body, or `None` if its structure is not a snapshot's.
fn image(body: &[u8]) -> Option<LearnerImage> {
    let meta_len = body.get(..4).map(|_| u32_at(body, 0) as usize)?;
    let meta = body.get(4..4usize.checked_add(meta_len)?)?;
    let meta: Meta = rmp_serde::from_slice(meta).ok()?;
    let mut weights = &body[4 + meta_len..];
    let (t, o) = (
        checked_params(&meta.transition)?,
        checked_params(&meta.observation)?,
    );
    let per_set = t.checked_add(o)?.checked_mul(4)?;
    if (weights.len() as u64) != (per_set as u64).checked_mul(u64::from(meta.sets))? {
        return None;
    }
    let layout = SetLayout::new(meta.transition.clone(), meta.observation.clone()).ok()?;
    let mut sets = SetStore::with_capacity(Arc::new(layout), meta.sets as usize);
    let mut net = |count: usize, into: &mut [f32]| {
        let (these, rest) = weights.split_at_checked(count * 4)?;
        weights = rest;
        for (param, b) in into.iter_mut().zip(these.chunks_exact(4)) {
            *param = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        }
        Some(())
    };
    for _ in 0..meta.sets {
        let layout = Arc::clone(sets.layout());
        let (_, floats) = sets.push()?;
        let (transition, observation) = layout.split_mut(floats);
        net(t, transition)?;
        net(o, observation)?;
    }
    let sets = Arc::new(sets);
    let members = match meta.members.len() {
        0 => vec![UNKNOWN_MEMBER; meta.particles.len()],
        n if n == meta.particles.len() => meta.members,
        _ => return None,
    };
    let particles = meta
        .particles
        .into_iter()
        .zip(members)
        .map(|((set, state, initial), member)| {
            Some(ParticleImage {
                set,
                state: FeatureVec::try_from(state).ok()?,
                initial: FeatureVec::try_from(initial).ok()?,
                member,
            })
        })
        .collect::<Option<Vec<_>>>()?;
    Some(LearnerImage {
        book: meta.book,
        sets,
        particles,
    })
}

/// The parameter count of a valid shape.
fn checked_params(shape: &MlpShape) -> Option<usize> {
    shape.validate().ok()?;
    Some(shape.num_params())
}

/// The snapshot generations, newest first.
pub const GENERATIONS: [&str; 2] = [CURRENT, PREVIOUS];

/// What reading one generation found.
#[derive(Debug)]
pub enum Generation {
    /// No such file.
    Absent,
    /// A whole snapshot (not yet checked against the journal).
    Read(Box<Snapshot>),
    /// A damaged snapshot, now kept aside at `kept` (or left in place if that failed).
    Damaged {
        /// The file.
        path: PathBuf,
        /// What is wrong, and where.
        damage: SnapshotDamage,
        /// The copy kept aside.
        kept: Option<PathBuf>,
    },
    /// The file could not be read.
    Unreadable {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// Reads the generation `name` in `dir`; a damaged one is moved aside (tag `damaged`).
pub fn read_generation(dir: &Path, name: &str) -> Generation {
    let path = dir.join(name);
    let bytes = match std::fs::read(&path) {
        Ok(bytes) => bytes,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Generation::Absent,
        Err(source) => return Generation::Unreadable { path, source },
    };
    match decode(&bytes) {
        Ok(snapshot) => Generation::Read(Box::new(snapshot)),
        Err(damage) => {
            let kept = super::aside::move_aside(&path, "damaged").ok();
            Generation::Damaged { path, damage, kept }
        }
    }
}

#[cfg(test)]
#[path = "snapshot_tests.rs"]
mod tests;
