//! A recording read back: its channels (with their schemas), messages and metadata, from any
//! MCAP file (robrl's own or another writer's, e.g. a ROS 2 bag), damaged ones included.
//!
//! Guarantees: reading never panics on any input. A file that is not MCAP at all (no magic, or
//! nothing readable after it) is a [`ReadError`] naming the file and what is wrong; a file that
//! breaks off or is damaged part-way (a recorder killed mid-run) reads up to its last complete
//! record, and [`Recording::damage`] says where and why it ended. Messages are in file order;
//! the summary section is not needed (and its repeated records are not counted twice).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

use super::topics::Topic;
use crate::config::{Config, Origin, Overrides};

/// The metadata record of a robrl recording that describes the run.
pub const RUN_METADATA: &str = "robrl.run";

/// A recording that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file cannot be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The file is not an MCAP recording.
    #[error("{}: not an MCAP recording ({reason})", path.display())]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A message does not decode as its channel's type.
    #[error("{}: message {index} of {topic} does not decode: {reason}", path.display())]
    Message {
        /// The file.
        path: PathBuf,
        /// The channel.
        topic: String,
        /// Its position among the channel's messages, from 0.
        index: usize,
        /// What is wrong.
        reason: String,
    },
    /// It carries no run config (not a recording of `robrl up --record`).
    #[error("{}: no run config in the recording (not made by robrl up --record)", path.display())]
    NoConfig {
        /// The file.
        path: PathBuf,
    },
    /// Its run config does not check.
    #[error("{}: the recorded config: {reason}", path.display())]
    Config {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A channel the reader needs is not in the recording.
    #[error("{}: no channel {topic}", path.display())]
    NoChannel {
        /// The file.
        path: PathBuf,
        /// The channel.
        topic: String,
    },
}

/// A channel of a recording.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Topic name.
    pub topic: String,
    /// Its schema's name (empty without a schema).
    pub schema_name: String,
    /// Its schema's encoding (empty without a schema).
    pub schema_encoding: String,
    /// Its schema, as written.
    pub schema: Vec<u8>,
    /// Its messages' encoding.
    pub message_encoding: String,
}

/// One recorded message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecordedMessage {
    /// Its channel's id.
    pub channel: u16,
    /// When it was logged, ns.
    pub log_ns: u64,
    /// When it was published, ns.
    pub publish_ns: u64,
    /// Its bytes.
    pub data: Vec<u8>,
}

/// A recording in memory.
#[derive(Clone, Debug, Default)]
pub struct Recording {
    /// The file it was read from.
    pub path: PathBuf,
    /// Channels by id.
    pub channels: BTreeMap<u16, ChannelInfo>,
    /// Messages in file order.
    pub messages: Vec<RecordedMessage>,
    /// Metadata records by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Why the file ended before its footer, if it did (a killed recorder, a damaged file).
    pub damage: Option<String>,
}

impl Recording {
    /// Reads the recording at `path`.
    pub fn open(path: &Path) -> Result<Self, ReadError> {
        let bytes = std::fs::read(path).map_err(|source| ReadError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(path, &bytes)
    }

    /// Reads a recording from `bytes` (`path` names it in errors).
    pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<Self, ReadError> {
        let not_mcap = |reason: String| ReadError::NotMcap {
            path: path.to_path_buf(),
            reason,
        };
        if !bytes.starts_with(mcap::MAGIC) {
            return Err(not_mcap("it does not start with the MCAP magic".into()));
        }
        let mut recording = Recording {
            path: path.to_path_buf(),
            ..Recording::default()
        };
        let mut schemas: BTreeMap<u16, (String, String, Vec<u8>)> = BTreeMap::new();
        let mut records = 0usize;
        let reader = mcap::read::ChunkFlattener::new(bytes).map_err(|e| not_mcap(e.to_string()))?;
        for record in reader {
            let record = match record {
                Ok(record) => record,
                Err(e) => {
                    recording.damage = Some(format!(
                        "it ends early after {} messages: {e}",
                        recording.messages.len()
                    ));
                    break;
                }
            };
            records += 1;
            use mcap::records::Record;
            match record {
                Record::Schema { header, data } => {
                    schemas.entry(header.id).or_insert((
                        header.name,
                        header.encoding,
                        data.into_owned(),
                    ));
                }
                Record::Channel(channel) => {
                    let (schema_name, schema_encoding, schema) =
                        schemas.get(&channel.schema_id).cloned().unwrap_or_default();
                    recording.channels.entry(channel.id).or_insert(ChannelInfo {
                        topic: channel.topic,
                        schema_name,
                        schema_encoding,
                        schema,
                        message_encoding: channel.message_encoding,
                    });
                }
                Record::Message { header, data } => recording.messages.push(RecordedMessage {
                    channel: header.channel_id,
                    log_ns: header.log_time,
                    publish_ns: header.publish_time,
                    data: data.into_owned(),
                }),
                Record::Metadata(m) => {
                    recording.metadata.insert(m.name, m.metadata);
                }
                Record::DataEnd(_) => break,
                _ => {}
            }
        }
        if records == 0 {
            return Err(not_mcap(
                recording
                    .damage
                    .unwrap_or_else(|| "it holds no records".into()),
            ));
        }
        Ok(recording)
    }

    /// The id of the channel `topic`, if recorded.
    pub fn channel_of(&self, topic: &str) -> Option<u16> {
        self.channels
            .iter()
            .find(|(_, c)| c.topic == topic)
            .map(|(&id, _)| id)
    }

    /// The messages of `topic`, in file order.
    pub fn messages_of<'a>(
        &'a self,
        topic: &str,
    ) -> impl Iterator<Item = &'a RecordedMessage> + 'a {
        let id = self.channel_of(topic);
        self.messages.iter().filter(move |m| Some(m.channel) == id)
    }

    /// Messages per channel id.
    pub fn counts(&self) -> BTreeMap<u16, u64> {
        let mut counts: BTreeMap<u16, u64> = self.channels.keys().map(|&id| (id, 0)).collect();
        for m in &self.messages {
            *counts.entry(m.channel).or_insert(0) += 1;
        }
        counts
    }

    /// Every message of robrl's `topic`, decoded from JSON as `T`, with its log time.
    pub fn decode<T: DeserializeOwned>(&self, topic: Topic) -> Result<Vec<(u64, T)>, ReadError> {
        let name = topic.name();
        self.messages_of(&name)
            .enumerate()
            .map(|(index, m)| {
                serde_json::from_slice(&m.data)
                    .map(|value| (m.log_ns, value))
                    .map_err(|e| ReadError::Message {
                        path: self.path.clone(),
                        topic: name.clone(),
                        index,
                        reason: e.to_string(),
                    })
            })
            .collect()
    }

    /// The checked config of the recorded run (`robrl.run`'s `config`).
    pub fn config(&self) -> Result<Config, ReadError> {
        let text = self
            .run_metadata()
            .and_then(|m| m.get("config"))
            .ok_or_else(|| ReadError::NoConfig {
                path: self.path.clone(),
            })?;
        Config::parse(text, &Origin::Embedded, &Overrides::default()).map_err(|e| {
            ReadError::Config {
                path: self.path.clone(),
                reason: e.to_string(),
            }
        })
    }

    /// The run's metadata (`robrl.run`), if the recording is robrl's.
    pub fn run_metadata(&self) -> Option<&BTreeMap<String, String>> {
        self.metadata.get(RUN_METADATA)
    }
}
