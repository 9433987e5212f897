//! Reading recordings, whole or truncated: a linear scan that keeps every complete message
//! before the first damaged byte.

use std::collections::BTreeMap;

use mcap::records::Record;

use crate::error::LogError;
use crate::recorder::SESSION_METADATA;
use crate::topic::Topic;

/// One message as recorded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordedMessage {
    /// The channel's topic.
    pub topic: String,
    /// The channel's schema name.
    pub schema_name: String,
    /// The writer's sequence number.
    pub sequence: u32,
    /// Log time, ns.
    pub log_time_ns: u64,
    /// The JSON bytes.
    pub data: Vec<u8>,
}

impl RecordedMessage {
    /// The message as JSON.
    pub fn json(&self) -> Result<serde_json::Value, LogError> {
        serde_json::from_slice(&self.data)
            .map_err(|e| LogError::Message { topic: self.topic.clone(), cause: e.to_string() })
    }

    /// The message as a Kokone type.
    pub fn decode<T: serde::de::DeserializeOwned>(&self) -> Result<T, LogError> {
        serde_json::from_slice(&self.data)
            .map_err(|e| LogError::Message { topic: self.topic.clone(), cause: e.to_string() })
    }

    /// The Kokone topic, if it is one.
    pub fn kokone_topic(&self) -> Option<Topic> {
        Topic::from_name(&self.topic)
    }
}

/// An attachment.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordedAttachment {
    /// Name.
    pub name: String,
    /// Media type.
    pub media_type: String,
    /// Content.
    pub data: Vec<u8>,
}

/// A recording, read.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Recording {
    /// Every complete message, in file order.
    pub messages: Vec<RecordedMessage>,
    /// Channels as declared: (topic, schema name, message encoding), by channel id.
    pub channels: BTreeMap<u16, (String, String, String)>,
    /// Schemas by name: (encoding, text).
    pub schemas: BTreeMap<String, (String, Vec<u8>)>,
    /// Metadata records by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Attachments.
    pub attachments: Vec<RecordedAttachment>,
    /// Where and why reading stopped early (a truncated or damaged file).
    pub damage: Option<String>,
    /// Whether the file ended with its footer (a complete recording).
    pub complete: bool,
    /// Whether the data section's end was reached: every message the file held was read, even
    /// if the summary after it is damaged.
    pub data_end: bool,
}

impl Recording {
    /// The session metadata.
    pub fn session(&self) -> Option<&BTreeMap<String, String>> {
        self.metadata.get(SESSION_METADATA)
    }

    /// The messages of one topic.
    pub fn on(&self, topic: Topic) -> impl Iterator<Item = &RecordedMessage> {
        self.messages.iter().filter(move |m| m.topic == topic.name())
    }
}

/// Reads every complete message of a recording. A truncated or damaged file is not an error:
/// `damage` says where reading stopped. A file that is not MCAP at all is.
pub fn read(bytes: &[u8]) -> Result<Recording, LogError> {
    if bytes.len() < mcap::MAGIC.len() || &bytes[..mcap::MAGIC.len()] != mcap::MAGIC {
        return Err(LogError::NotARecording { what: "the file does not start with the MCAP magic bytes".into() });
    }
    let reader = mcap::read::ChunkFlattener::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())
        .map_err(|e| LogError::NotARecording { what: e.to_string() })?;
    let mut rec = Recording::default();
    let mut schema_names: BTreeMap<u16, String> = BTreeMap::new();
    for record in reader {
        let record = match record {
            Ok(r) => r,
            Err(e) => {
                rec.damage = Some(e.to_string());
                break;
            }
        };
        match record {
            Record::Schema { header, data } => {
                schema_names.insert(header.id, header.name.clone());
                rec.schemas.insert(header.name, (header.encoding, data.into_owned()));
            }
            Record::Channel(c) => {
                let schema = schema_names.get(&c.schema_id).cloned().unwrap_or_default();
                rec.channels.insert(c.id, (c.topic, schema, c.message_encoding));
            }
            Record::Message { header, data } => {
                let Some((topic, schema_name, _)) = rec.channels.get(&header.channel_id) else {
                    rec.damage =
                        Some(format!("message {} on undeclared channel {}", header.sequence, header.channel_id));
                    break;
                };
                rec.messages.push(RecordedMessage {
                    topic: topic.clone(),
                    schema_name: schema_name.clone(),
                    sequence: header.sequence,
                    log_time_ns: header.log_time,
                    data: data.into_owned(),
                });
            }
            Record::Metadata(m) => {
                rec.metadata.insert(m.name, m.metadata);
            }
            Record::Attachment { header, data, .. } => rec.attachments.push(RecordedAttachment {
                name: header.name,
                media_type: header.media_type,
                data: data.into_owned(),
            }),
            Record::Footer(_) => rec.complete = true,
            Record::DataEnd(_) => rec.data_end = true,
            _ => {}
        }
    }
    if rec.complete && bytes[bytes.len().saturating_sub(mcap::MAGIC.len())..] != *mcap::MAGIC {
        rec.complete = false;
    }
    Ok(rec)
}
