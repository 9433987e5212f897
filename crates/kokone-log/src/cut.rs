//! A slice of a recording, by time and topic, read through the file's chunk index: only the
//! summary, the chunks whose time range meets the slice, the metadata and the attachments are
//! read, so the cost follows the slice, not the file. Generic over any `Read + Seek` input and
//! `Write + Seek` output (the binary opens the files).

use std::io::{Read, Seek, SeekFrom, Write};

use mcap::records::{MessageHeader, Record};
use mcap::sans_io::indexed_reader::{IndexedReadEvent, IndexedReader, IndexedReaderOptions};
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader};
use serde::Serialize;

use crate::error::{LogError, mcap_error};
use crate::filter::TopicFilter;
use crate::reader::{MAX_RECORD_BYTES, parse};

/// What a cut read and wrote.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct CutReport {
    /// The slice, log time, ns: `[start, end)`.
    pub start_ns: u64,
    /// Its end (exclusive).
    pub end_ns: u64,
    /// Messages written.
    pub messages: u64,
    /// Channels written.
    pub channels: u64,
    /// Chunks of the input that met the slice (read) and in all.
    pub chunks_read: u64,
    /// Chunks of the input.
    pub chunks_total: u64,
    /// Bytes read from the input.
    pub bytes_read: u64,
    /// The input's size.
    pub input_bytes: u64,
}

/// Counts what is read.
struct Counting<R> {
    inner: R,
    read: u64,
}

impl<R: Read> Read for Counting<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.read += n as u64;
        Ok(n)
    }
}

impl<R: Seek> Seek for Counting<R> {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.inner.seek(pos)
    }
}

fn io_error(context: &str) -> impl FnOnce(std::io::Error) -> LogError + '_ {
    move |e| LogError::NotARecording { what: format!("cannot read its {context} ({e})") }
}

/// The smallest file with a summary: magic, a header, a data end, a footer, magic.
const SMALLEST_INDEXED_BYTES: u64 = 8 + 9 + 4 + 9 + 4 + 9 + 20 + 8;

/// The summary section of `input`, through the footer.
fn read_summary<R: Read + Seek>(input: &mut R) -> Result<mcap::Summary, LogError> {
    let unreadable = |e: mcap::McapError| LogError::NoIndex {
        what: format!("its summary cannot be read ({e}; truncated or unfinished?)"),
    };
    let mut reader = SummaryReader::new();
    while let Some(event) = reader.next_event() {
        match event.map_err(unreadable)? {
            SummaryReadEvent::ReadRequest(need) => {
                let n = input.read(reader.insert(need)).map_err(io_error("summary"))?;
                reader.notify_read(n);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let at = input.seek(to).map_err(io_error("summary"))?;
                reader.notify_seeked(at);
            }
        }
    }
    reader.finish().ok_or_else(|| LogError::NoIndex { what: "it has no summary section (unfinished?)".into() })
}

/// One whole record at `offset` of `length` bytes (header included).
fn read_record<R: Read + Seek>(input: &mut R, offset: u64, length: u64) -> Result<Vec<u8>, LogError> {
    if !(9..=MAX_RECORD_BYTES).contains(&length) {
        return Err(LogError::NoIndex { what: format!("its index names a record of {length} bytes at {offset}") });
    }
    input.seek(SeekFrom::Start(offset)).map_err(io_error("record"))?;
    let mut buf = vec![0; length as usize];
    input.read_exact(&mut buf).map_err(io_error("record"))?;
    Ok(buf)
}

/// Writes the messages of `input` with log times in `[start_s, end_s)` seconds from its first
/// message (`end_s` infinite: to the end), on the topics `filter` takes, into `out`: the same schemas and channels (those the
/// filter takes), the metadata and the attachments, in log-time order.
pub fn cut<R: Read + Seek, W: Write + Seek>(
    input: R,
    out: W,
    start_s: f64,
    end_s: f64,
    filter: &TopicFilter,
) -> Result<(W, CutReport), LogError> {
    let mut input = Counting { inner: input, read: 0 };
    let input_bytes = input.seek(SeekFrom::End(0)).map_err(io_error("size"))?;
    let mut magic = [0u8; 8];
    input.seek(SeekFrom::Start(0)).map_err(io_error("start"))?;
    let have = input.read(&mut magic).map_err(io_error("start"))?;
    if have < 8 || magic[..] != *mcap::MAGIC {
        return Err(LogError::NotARecording {
            what: if input_bytes == 0 { "it is empty".into() } else { "it does not start with the MCAP magic".into() },
        });
    }
    if input_bytes < SMALLEST_INDEXED_BYTES {
        return Err(LogError::NoIndex {
            what: format!("it is {input_bytes} bytes, too short to hold a summary (truncated or unfinished?)"),
        });
    }
    let summary = read_summary(&mut input)?;
    let stats =
        summary.stats.clone().ok_or_else(|| LogError::NoIndex { what: "its summary has no statistics".into() })?;
    if summary.chunk_indexes.is_empty() && stats.message_count > 0 {
        return Err(LogError::NoIndex { what: "it has no chunk index".into() });
    }
    let duration_s = stats.message_end_time.saturating_sub(stats.message_start_time) as f64 / 1e9;
    if !(start_s.is_finite() && !end_s.is_nan() && start_s >= 0.0 && start_s < end_s && start_s <= duration_s) {
        return Err(LogError::CutRange { start_s, end_s, duration_s });
    }
    let ns = |s: f64| stats.message_start_time.saturating_add((s * 1e9).round().min(u64::MAX as f64) as u64);
    let (start_ns, end_ns) = (ns(start_s), ns(end_s));
    let mut topics: Vec<&str> = summary.channels.values().map(|c| c.topic.as_str()).collect();
    topics.sort_unstable();
    topics.dedup();
    filter.check(&topics)?;
    let mut writer = crate::recorder::write_options(" (kokone cut)").create(out).map_err(mcap_error("start"))?;
    // The channels the filter takes, in id order, with their schemas.
    let mut ids: Vec<u16> = summary.channels.keys().copied().collect();
    ids.sort_unstable();
    let mut schema_ids = std::collections::BTreeMap::new();
    let mut channel_ids = std::collections::BTreeMap::new();
    for id in ids {
        let c = &summary.channels[&id];
        if !filter.matches(&c.topic) {
            continue;
        }
        let schema_id = match &c.schema {
            Some(s) => match schema_ids.get(&s.id) {
                Some(&new) => new,
                None => {
                    let new = writer.add_schema(&s.name, &s.encoding, &s.data).map_err(mcap_error("schema"))?;
                    schema_ids.insert(s.id, new);
                    new
                }
            },
            None => 0,
        };
        let new =
            writer.add_channel(schema_id, &c.topic, &c.message_encoding, &c.metadata).map_err(mcap_error("channel"))?;
        channel_ids.insert(id, new);
    }
    for m in &summary.metadata_indexes {
        let record = read_record(&mut input, m.offset, m.length)?;
        if let Ok(Record::Metadata(meta)) = parse(record[0], &record[9..]) {
            writer.write_metadata(&meta).map_err(mcap_error("metadata"))?;
        }
    }
    for a in &summary.attachment_indexes {
        let record = read_record(&mut input, a.offset, a.length)?;
        if let Ok(Record::Attachment { header, data, .. }) = parse(record[0], &record[9..]) {
            let attachment = mcap::Attachment {
                log_time: header.log_time,
                create_time: header.create_time,
                name: header.name,
                media_type: header.media_type,
                data,
            };
            writer.attach(&attachment).map_err(mcap_error("attachment"))?;
        }
    }
    let taken: Vec<String> = channel_ids.keys().map(|id| summary.channels[id].topic.clone()).collect();
    let options = IndexedReaderOptions::new().starting_at(start_ns).ending_before(end_ns).include_topics(taken);
    let chunks_read = summary
        .chunk_indexes
        .iter()
        .filter(|c| c.message_start_time < end_ns && c.message_end_time >= start_ns)
        .count() as u64;
    let mut reader = IndexedReader::new_with_options(&summary, options).map_err(mcap_error("index"))?;
    let mut buffer = Vec::new();
    let mut messages = 0u64;
    while let Some(event) = reader.next_event() {
        match event.map_err(mcap_error("chunk"))? {
            IndexedReadEvent::ReadChunkRequest { offset, length } => {
                if length as u64 > MAX_RECORD_BYTES {
                    return Err(LogError::NoIndex { what: format!("its index names a chunk of {length} bytes") });
                }
                input.seek(SeekFrom::Start(offset)).map_err(io_error("chunk"))?;
                buffer.resize(length, 0);
                input.read_exact(&mut buffer).map_err(io_error("chunk"))?;
                reader.insert_chunk_record_data(offset, &buffer).map_err(mcap_error("chunk"))?;
            }
            IndexedReadEvent::Message { header, data } => {
                let Some(&channel_id) = channel_ids.get(&header.channel_id) else { continue };
                let header = MessageHeader { channel_id, ..header };
                writer.write_to_known_channel(&header, data).map_err(mcap_error("message"))?;
                messages += 1;
            }
        }
    }
    writer.finish().map_err(mcap_error("finish"))?;
    let out = writer.into_inner();
    let report = CutReport {
        start_ns,
        end_ns,
        messages,
        channels: channel_ids.len() as u64,
        chunks_read,
        chunks_total: summary.chunk_indexes.len() as u64,
        bytes_read: input.read,
        input_bytes,
    };
    Ok((out, report))
}
