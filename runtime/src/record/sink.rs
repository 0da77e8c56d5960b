//! The MCAP writer of a recording: every [`Topic`]'s schema and channel written up front, JSON
//! messages, and a chunk closed and flushed at the end of each step.
//!
//! Guarantees: channel ids are the [`Topic::all`] order from 1; [`McapSink::end_of_step`]
//! finishes the open chunk and flushes it to the file, so a recording killed mid-run reads back
//! up to its last finished chunk; [`McapSink::finish`] writes the summary (statistics, chunk and
//! message indexes) that seeking readers use. Every failure is a [`SinkError`] naming the file.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

use super::output::Output;
use super::topics::{MESSAGE_ENCODING, PROFILE, SCHEMA_ENCODING, Topic};

/// Largest chunk before the writer starts another one within a step (uncompressed bytes).
pub const CHUNK_BYTES: u64 = 8 << 20;

/// A failure to write the recording.
#[derive(Debug, thiserror::Error)]
pub enum SinkError {
    /// The file could not be created.
    #[error("creating the recording {}: {source}", path.display())]
    Create {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP writer failed (an I/O error underneath, mostly).
    #[error("writing the recording: {0}")]
    Mcap(#[from] mcap::McapError),
    /// A message could not be serialized (a bug: every recorded type serializes).
    #[error("serializing a message of {topic}: {source}")]
    Json {
        /// The channel.
        topic: String,
        /// The cause.
        #[source]
        source: serde_json::Error,
    },
}

/// An MCAP file being written.
pub struct McapSink<W: Write + Seek> {
    writer: mcap::Writer<W>,
    channels: BTreeMap<Topic, u16>,
    sequence: u32,
}

impl McapSink<BufWriter<File>> {
    /// Creates the recording at `path`. A file or symbolic link already there (an earlier
    /// run's recording, or this run's before a restart of `robrl up`) is moved aside first,
    /// tagged `earlier` ([`crate::store::move_aside`]), never truncated; anything else there (a
    /// device such as `/dev/null`, a pipe, a directory) is refused: the writer seeks.
    pub fn create(path: &Path) -> Result<Self, SinkError> {
        let failed = |source| SinkError::Create {
            path: path.to_path_buf(),
            source,
        };
        if let Ok(there) = std::fs::symlink_metadata(path) {
            let kind = there.file_type();
            if !(kind.is_file() || kind.is_symlink()) {
                return Err(failed(std::io::Error::other(
                    "not a regular file (a recording is written with seeks)",
                )));
            }
            let kept = crate::store::move_aside(path, "earlier").map_err(failed)?;
            tracing::info!(
                kept = %kept.display(),
                "an earlier recording at {} kept aside",
                path.display()
            );
        }
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(failed)?;
        Self::new(BufWriter::with_capacity(1 << 20, file))
    }
}

impl<W: Write + Seek> McapSink<W> {
    /// A recording written to `w`, its schemas and channels first.
    pub fn new(w: W) -> Result<Self, SinkError> {
        let options = mcap::WriteOptions::new()
            .compression(None)
            .profile(PROFILE)
            .chunk_size(Some(CHUNK_BYTES));
        let mut writer = options.create(w)?;
        let mut channels = BTreeMap::new();
        for topic in Topic::all() {
            let schema = serde_json::to_vec(&topic.schema()).map_err(|source| SinkError::Json {
                topic: topic.name(),
                source,
            })?;
            let schema_id = writer.add_schema(topic.schema_name(), SCHEMA_ENCODING, &schema)?;
            let id =
                writer.add_channel(schema_id, &topic.name(), MESSAGE_ENCODING, &BTreeMap::new())?;
            channels.insert(topic, id);
        }
        Ok(Self {
            writer,
            channels,
            sequence: 0,
        })
    }

    /// Writes a metadata record `name` (written at once, outside any chunk).
    pub fn metadata(
        &mut self,
        name: &str,
        entries: BTreeMap<String, String>,
    ) -> Result<(), SinkError> {
        self.writer.write_metadata(&mcap::records::Metadata {
            name: name.to_owned(),
            metadata: entries,
        })?;
        Ok(())
    }

    /// Writes the summary and the footer and flushes; the recording is complete.
    pub fn finish(mut self) -> Result<W, SinkError> {
        self.writer.finish()?;
        let mut w = self.writer.into_inner();
        w.flush().map_err(mcap::McapError::from)?;
        Ok(w)
    }
}

/// Every message goes into the file; each step's chunk is closed and flushed at its end.
impl<W: Write + Seek> Output for McapSink<W> {
    fn wants(&self, _: Topic) -> bool {
        true
    }

    fn write(
        &mut self,
        topic: Topic,
        log_ns: u64,
        publish_ns: u64,
        message: &[u8],
    ) -> Result<(), SinkError> {
        let header = mcap::records::MessageHeader {
            channel_id: self.channels[&topic],
            sequence: self.sequence,
            log_time: log_ns,
            publish_time: publish_ns,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.writer.write_to_known_channel(&header, message)?;
        Ok(())
    }

    fn end_of_step(&mut self) -> Result<(), SinkError> {
        self.writer.flush()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recording_already_at_the_path_is_kept_aside_not_truncated() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.mcap");
        std::fs::write(&path, b"the earlier recording").unwrap();
        let sink = McapSink::create(&path).expect("created");
        drop(sink.finish().expect("finished"));
        let kept: Vec<PathBuf> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p != &path)
            .collect();
        assert_eq!(kept.len(), 1, "{kept:?}");
        let name = kept[0].file_name().unwrap().to_string_lossy().into_owned();
        assert!(
            name.starts_with("run.earlier-") && name.ends_with(".mcap"),
            "{name}"
        );
        assert_eq!(std::fs::read(&kept[0]).unwrap(), b"the earlier recording");
        let new = std::fs::read(&path).unwrap();
        assert!(new.starts_with(b"\x89MCAP0\r\n"), "a new recording");
    }

    #[test]
    fn a_device_or_a_directory_is_refused_and_left_alone() {
        let dir = tempfile::tempdir().unwrap();
        for path in [Path::new("/dev/null"), dir.path()] {
            let Err(error) = McapSink::create(path) else {
                panic!("{} refused", path.display());
            };
            assert!(error.to_string().contains("not a regular file"), "{error}");
            assert!(path.exists());
        }
    }
}
