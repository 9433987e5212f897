//! Salvaging a truncated, unfinished or damaged recording into a valid, indexed file: every
//! message of every intact chunk, whatever lies between them.

use std::io::{Seek, Write};

use serde::Serialize;

use crate::error::{LogError, mcap_error};
use crate::reader::{Damage, RecordedMessage, Recording, visit_messages};
use crate::recorder::write_options;

/// What a recovery kept and lost.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecoverReport {
    /// Messages written to the new file.
    pub messages: usize,
    /// Channels declared.
    pub channels: usize,
    /// Attachments kept.
    pub attachments: usize,
    /// Metadata records kept.
    pub metadata: usize,
    /// Whether the source had its footer and no damage (nothing to recover).
    pub source_complete: bool,
    /// Every damaged stretch of the source that was skipped, with the messages lost in it
    /// where that is known.
    pub damage: Vec<Damage>,
    /// Messages known to be lost, when the sequence numbers or the summary tell.
    pub messages_lost: Option<u64>,
    /// Whether messages may have been lost: a damaged stretch before the data section's end
    /// (a file that merely stops at a record boundary lost nothing it had written).
    pub lost_some: bool,
}

impl RecoverReport {
    /// The report as text: what `broken` gave into `out`, and where the damage was.
    pub fn text(&self, broken: &str, out: &str) -> String {
        let mut text = format!(
            "{broken}: recovered {} messages on {} channels, {} metadata, {} attachments into {out}",
            self.messages, self.channels, self.metadata, self.attachments
        );
        text += &if self.source_complete {
            " (the file was complete)".to_string()
        } else if !self.lost_some {
            " (nothing lost: the file ended at a record boundary or the damage is after the data)".to_string()
        } else {
            let lost =
                self.messages_lost.map_or("an unknown number of messages".to_string(), |n| format!("{n} messages"));
            let n = self.damage.len();
            format!("; lost {lost} in {n} damaged stretch{}", if n == 1 { "" } else { "es" })
        };
        text.push('\n');
        for d in self.damage.iter().filter(|d| d.messages_lost != Some(0)) {
            text += &format!("  damaged: {d}\n");
        }
        text
    }

    /// `mcap recover`'s exit codes: 0 all recovered, 3 some lost, 1 nothing recovered.
    pub fn exit_code(&self) -> u8 {
        match (self.lost_some, self.messages) {
            (_, 0) => 1,
            (true, _) => 3,
            (false, _) => 0,
        }
    }
}

/// Writes every complete message, channel, schema, metadata and attachment of `source` into a
/// new, finished recording (summary, indexes, footer). Sequence numbers and log times are kept.
pub fn recover<W: Write + Seek>(source: &Recording, out: W) -> Result<(W, RecoverReport), LogError> {
    let mut writer = Salvage::start(source, out)?;
    for m in &source.messages {
        writer.message(m)?;
    }
    writer.finish(source, source.messages.len())
}

/// [`recover`] of a recording's bytes, one message at a time: `source` is their
/// [`crate::read_summary`] (the declarations), then each message is written as it is read, so
/// memory is bounded by the largest chunk, not the file. The same output as [`recover`] of
/// [`crate::read`] of the bytes.
pub fn recover_bytes<W: Write + Seek>(
    bytes: &[u8],
    source: &Recording,
    out: W,
) -> Result<(W, RecoverReport), LogError> {
    let mut writer = Salvage::start(source, out)?;
    let mut failed = None;
    let mut written = 0usize;
    visit_messages(bytes, &source.channels, &mut |m| {
        if failed.is_none() {
            match writer.message(&m) {
                Ok(()) => written += 1,
                Err(e) => failed = Some(e),
            }
        }
    })?;
    if let Some(e) = failed {
        return Err(e);
    }
    writer.finish(source, written)
}

/// A recovered file being written.
struct Salvage<W: Write + Seek> {
    writer: mcap::Writer<W>,
    channel_ids: std::collections::BTreeMap<String, u16>,
}

impl<W: Write + Seek> Salvage<W> {
    /// The new file with `source`'s schemas, channels, metadata and attachments.
    fn start(source: &Recording, out: W) -> Result<Self, LogError> {
        let mut writer = write_options(" (recover)").create(out).map_err(mcap_error("start"))?;
        let mut schema_ids = std::collections::BTreeMap::new();
        for (name, (encoding, data)) in &source.schemas {
            let id = writer.add_schema(name, encoding, data).map_err(mcap_error("schema"))?;
            schema_ids.insert(name.clone(), id);
        }
        let mut channel_ids = std::collections::BTreeMap::new();
        for c in source.channels.values() {
            let schema_id = schema_ids.get(&c.schema_name).copied().unwrap_or(0);
            let id = writer
                .add_channel(schema_id, &c.topic, &c.message_encoding, &std::collections::BTreeMap::new())
                .map_err(mcap_error("channel"))?;
            channel_ids.insert(c.topic.clone(), id);
        }
        for (name, metadata) in &source.metadata {
            writer
                .write_metadata(&mcap::records::Metadata { name: name.clone(), metadata: metadata.clone() })
                .map_err(mcap_error("metadata"))?;
        }
        for a in &source.attachments {
            writer
                .attach(&mcap::Attachment {
                    log_time: 0,
                    create_time: 0,
                    name: a.name.clone(),
                    media_type: a.media_type.clone(),
                    data: std::borrow::Cow::Borrowed(&a.data),
                })
                .map_err(mcap_error("attachment"))?;
        }
        Ok(Salvage { writer, channel_ids })
    }

    fn message(&mut self, m: &RecordedMessage) -> Result<(), LogError> {
        // Every message's topic is a declared channel's (the reader drops the others).
        let Some(&channel_id) = self.channel_ids.get(&m.topic) else { return Ok(()) };
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: m.sequence,
            log_time: m.log_time_ns,
            publish_time: m.log_time_ns,
        };
        self.writer.write_to_known_channel(&header, &m.data).map_err(mcap_error("write"))
    }

    fn finish(mut self, source: &Recording, messages: usize) -> Result<(W, RecoverReport), LogError> {
        self.writer.finish().map_err(mcap_error("finish"))?;
        let report = RecoverReport {
            messages,
            channels: source.channels.len(),
            attachments: source.attachments.len(),
            metadata: source.metadata.len(),
            source_complete: source.is_sound(),
            damage: source.damage.clone(),
            messages_lost: source.messages_lost(),
            lost_some: source.damage.iter().any(|d| d.messages_lost != Some(0)),
        };
        Ok((self.writer.into_inner(), report))
    }
}
