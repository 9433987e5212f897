//! A finished recording's messages in log-time order, read chunk by chunk through its chunk
//! index (`kokone serve`): memory follows the chunks that overlap in time, not the file. A file
//! without a usable summary is an error here; its reader is [`crate::read`].

use std::cmp::Ordering;
use std::collections::{BTreeMap, BinaryHeap};

use mcap::records::{ChunkIndex, Record};

use crate::error::LogError;
use crate::reader::{RecordedMessage, body_at, chunk_content, chunk_records, parse, record_at};

/// A loaded message; the heap's greatest is the earliest (then the first in the file).
#[derive(Debug)]
struct Queued {
    order: u64,
    message: RecordedMessage,
}

impl Queued {
    fn key(&self) -> (u64, u64) {
        (self.message.log_time_ns, self.order)
    }
}

impl PartialEq for Queued {
    fn eq(&self, other: &Self) -> bool {
        self.key() == other.key()
    }
}

impl Eq for Queued {}

impl PartialOrd for Queued {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Queued {
    fn cmp(&self, other: &Self) -> Ordering {
        other.key().cmp(&self.key())
    }
}

/// The messages of a recording, by its chunk index.
#[derive(Debug)]
pub struct IndexedMessages<'a> {
    bytes: &'a [u8],
    /// Chunk indexes by their first message's time.
    chunks: Vec<ChunkIndex>,
    /// Channel id → (topic, schema name).
    channels: BTreeMap<u16, (String, String)>,
    /// The next chunk to load.
    next_chunk: usize,
    /// Loaded messages not yet taken, earliest first (ties in file order).
    pending: BinaryHeap<Queued>,
    /// File order of the loaded messages.
    loaded: u64,
    /// Chunks that could not be read (damage), counted.
    pub unreadable_chunks: u64,
}

impl<'a> IndexedMessages<'a> {
    /// The messages of `bytes`, a finished recording with a chunk index.
    pub fn new(bytes: &'a [u8]) -> Result<Self, LogError> {
        let summary = mcap::Summary::read(bytes)
            .map_err(|e| LogError::NoIndex { what: format!("its summary cannot be read ({e})") })?
            .ok_or_else(|| LogError::NoIndex { what: "it has no summary section (unfinished?)".into() })?;
        let mut chunks = summary.chunk_indexes.clone();
        if chunks.is_empty() && summary.stats.as_ref().is_some_and(|s| s.message_count > 0) {
            return Err(LogError::NoIndex { what: "it has no chunk index".into() });
        }
        chunks.sort_by_key(|c| (c.message_start_time, c.chunk_start_offset));
        let channels = summary
            .channels
            .iter()
            .map(|(&id, c)| (id, (c.topic.clone(), c.schema.as_ref().map_or(String::new(), |s| s.name.clone()))))
            .collect();
        Ok(IndexedMessages {
            bytes,
            chunks,
            channels,
            next_chunk: 0,
            pending: BinaryHeap::new(),
            loaded: 0,
            unreadable_chunks: 0,
        })
    }

    /// Goes to the first message at or after `to_ns`.
    pub fn seek(&mut self, to_ns: u64) {
        self.pending.clear();
        // Every chunk that ends before `to_ns` holds nothing from it on; the first that does
        // not is where reading starts (chunks are sorted by their start, and may overlap).
        self.next_chunk = self.chunks.iter().position(|c| c.message_end_time >= to_ns).unwrap_or(self.chunks.len());
        while let Some(m) = self.peek() {
            if m.log_time_ns >= to_ns {
                break;
            }
            self.take();
        }
    }

    /// The next message in log-time order, not taken.
    pub fn peek(&mut self) -> Option<&RecordedMessage> {
        self.fill();
        self.pending.peek().map(|q| &q.message)
    }

    /// Takes the next message.
    pub fn take(&mut self) -> Option<RecordedMessage> {
        self.fill();
        self.pending.pop().map(|q| q.message)
    }

    /// Loads chunks while the next one may hold a message earlier than every loaded one.
    fn fill(&mut self) {
        while let Some(c) = self.chunks.get(self.next_chunk) {
            let earliest = self.pending.peek().map(|q| q.message.log_time_ns);
            if earliest.is_some_and(|t| t < c.message_start_time) {
                return;
            }
            let c = c.clone();
            self.next_chunk += 1;
            match self.chunk(&c) {
                Some(messages) => {
                    for message in messages {
                        self.pending.push(Queued { order: self.loaded, message });
                        self.loaded += 1;
                    }
                }
                None => self.unreadable_chunks += 1,
            }
        }
    }

    /// The messages of one chunk, or `None` when it cannot be read.
    fn chunk(&self, c: &ChunkIndex) -> Option<Vec<RecordedMessage>> {
        let pos = usize::try_from(c.chunk_start_offset).ok()?;
        let (opcode, len) = record_at(self.bytes, pos)?;
        let body = body_at(self.bytes, pos, len)?;
        let Ok(Record::Chunk { header, data }) = parse(opcode, body) else { return None };
        let content = chunk_content(&header, &data).ok()?;
        let records = chunk_records(&content).ok()?;
        Some(
            records
                .into_iter()
                .filter_map(|r| match r {
                    Record::Message { header, data } => {
                        let (topic, schema_name) = self.channels.get(&header.channel_id)?;
                        Some(RecordedMessage {
                            topic: topic.clone(),
                            schema_name: schema_name.clone(),
                            sequence: header.sequence,
                            log_time_ns: header.log_time,
                            data: data.into_owned(),
                        })
                    }
                    _ => None,
                })
                .collect(),
        )
    }
}
