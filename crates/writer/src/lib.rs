//! Writes dgkf's outputs: MCAP files with `dgkf.*` and `foxglove.*` JSON channels (each with
//! a JSON schema its messages satisfy), pass-through of input channels, metadata, and any
//! file through a temporary name that is renamed into place only on success.
#![deny(missing_docs)]

pub mod atomic;
pub mod cdr;
pub mod file;
pub mod messages;
pub mod schemas;
pub mod validate;

pub use atomic::AtomicFile;
pub use cdr::CdrWriter;
pub use file::{Attachment, ChunkedWriter};
pub use messages::Time;

use std::collections::BTreeMap;
use std::io::Write;

use serde::Serialize;

/// Errors while writing.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// File system error.
    #[error("{path}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// Writing the MCAP stream failed.
    #[error("writing MCAP")]
    Stream(#[from] std::io::Error),
    /// A channel asked for a schema this crate does not carry.
    #[error("no JSON schema named {0}")]
    UnknownSchema(String),
    /// A message could not be serialised.
    #[error("serialising a message")]
    Json(#[from] serde_json::Error),
    /// More channels or schemas than the id range set aside for them.
    #[error("more than {0} channels or schemas of one kind in one output")]
    TooManyIds(usize),
    /// An output path that must not be written.
    #[error("refusing to write {path}: it {reason}")]
    Refused {
        /// The output.
        path: std::path::PathBuf,
        /// Why.
        reason: String,
    },
    /// A chunk that cannot be copied verbatim (its ids are in the range kept for our own).
    #[error("an input chunk uses channel or schema id {0}, in the range kept for dgkf's own")]
    ReservedId(u16),
}

/// Result type of this crate.
pub type Result<T> = std::result::Result<T, WriteError>;

/// Channel and schema ids from this one up are dgkf's own in a processing output (and
/// input channels found there are renumbered); input ids below it are kept as they are.
pub const OWN_ID_FLOOR: u16 = 0xFF00;

/// Whether an input chunk whose largest channel or schema id is `max_id` can be copied into
/// a processing output verbatim (otherwise copy its messages one by one).
pub fn verbatim_ok(max_id: u16) -> bool {
    max_id < OWN_ID_FLOOR
}

/// Where a writer's own channel and schema ids come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OwnIds {
    /// 1, 2, 3, … — a file of our own (the simulator's logs); copies are renumbered too.
    Ascending,
    /// 0xFFFF, 0xFFFE, … down to [`OWN_ID_FLOOR`] — a processing output, whose input
    /// channels keep their ids so input chunks can be copied verbatim.
    Reserved,
}

/// Hands out ids of one kind (channels or schemas).
struct IdPool {
    mode: OwnIds,
    next: u32,
}

impl IdPool {
    fn new(mode: OwnIds) -> Self {
        IdPool {
            mode,
            next: match mode {
                OwnIds::Ascending => 1,
                OwnIds::Reserved => u16::MAX as u32,
            },
        }
    }
    fn take(&mut self) -> Result<u16> {
        let id = self.next;
        match self.mode {
            OwnIds::Ascending if id <= u16::MAX as u32 => self.next += 1,
            OwnIds::Reserved if id >= OWN_ID_FLOOR as u32 => self.next -= 1,
            _ => {
                return Err(WriteError::TooManyIds(match self.mode {
                    OwnIds::Ascending => u16::MAX as usize,
                    OwnIds::Reserved => (u16::MAX - OWN_ID_FLOOR) as usize + 1,
                }))
            }
        }
        Ok(id as u16)
    }
    /// The output id of an input id.
    fn for_input(&mut self, id: u16) -> Result<u16> {
        match self.mode {
            OwnIds::Reserved if id < OWN_ID_FLOOR => Ok(id),
            _ => self.take(),
        }
    }
}

/// An MCAP writer for dgkf channels plus copies of input channels (see [`file`]).
pub struct McapOut<W: Write + Send + 'static> {
    inner: ChunkedWriter<W>,
    /// Output channel id per topic of our own channels.
    own: BTreeMap<String, u16>,
    /// Output schema id per (name, encoding) of our own schemas.
    own_schemas: BTreeMap<(String, String), u16>,
    /// Output channel id per input channel id.
    copied: BTreeMap<u16, u16>,
    /// Output schema id per input schema id.
    copied_schemas: BTreeMap<u16, u16>,
    channel_ids: IdPool,
    schema_ids: IdPool,
    sequence: u32,
    scratch: Vec<u8>,
}

impl<W: Write + Send + 'static> McapOut<W> {
    /// Starts an MCAP stream (zstd-compressed chunks) on `w`, own ids ascending from 1.
    pub fn new(w: W) -> Result<Self> {
        Self::with_ids(w, OwnIds::Ascending)
    }

    /// Starts an MCAP stream with own ids from `ids`.
    pub fn with_ids(w: W, ids: OwnIds) -> Result<Self> {
        let inner = ChunkedWriter::new(w, "", concat!("dgkf ", env!("CARGO_PKG_VERSION")))?;
        Ok(McapOut {
            inner,
            own: BTreeMap::new(),
            own_schemas: BTreeMap::new(),
            copied: BTreeMap::new(),
            copied_schemas: BTreeMap::new(),
            channel_ids: IdPool::new(ids),
            schema_ids: IdPool::new(ids),
            sequence: 0,
            scratch: Vec::with_capacity(1024),
        })
    }

    fn own_channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema_encoding: &str,
        schema_text: &str,
        message_encoding: &str,
    ) -> Result<u16> {
        let key = (schema_name.to_string(), schema_encoding.to_string());
        let sid = match self.own_schemas.get(&key) {
            Some(&sid) => sid,
            None => {
                let sid = self.schema_ids.take()?;
                self.inner
                    .add_schema(sid, schema_name, schema_encoding, schema_text.as_bytes())?;
                self.own_schemas.insert(key, sid);
                sid
            }
        };
        let id = self.channel_ids.take()?;
        self.inner
            .add_channel(id, sid, topic, message_encoding, &BTreeMap::new())?;
        self.own.insert(topic.to_string(), id);
        Ok(id)
    }

    /// Registers (once) a JSON channel `topic` with the named schema from [`schemas`].
    pub fn channel(&mut self, topic: &str, schema_name: &str) -> Result<u16> {
        if let Some(&id) = self.own.get(topic) {
            return Ok(id);
        }
        let text = schemas::by_name(schema_name)
            .ok_or_else(|| WriteError::UnknownSchema(schema_name.to_string()))?;
        self.own_channel(topic, schema_name, "jsonschema", text, "json")
    }

    /// Registers (once) a ROS 2 channel `topic` (CDR messages) with the named message type
    /// from [`schemas::ROS2`].
    pub fn ros_channel(&mut self, topic: &str, type_name: &str) -> Result<u16> {
        if let Some(&id) = self.own.get(topic) {
            return Ok(id);
        }
        let text = schemas::ROS2
            .iter()
            .find(|(n, _)| *n == type_name)
            .map(|(_, t)| *t)
            .ok_or_else(|| WriteError::UnknownSchema(type_name.to_string()))?;
        self.own_channel(topic, type_name, "ros2msg", text, "cdr")
    }

    /// Writes an already encoded message (e.g. CDR) on `channel` at `time_ns`.
    pub fn encoded(&mut self, channel: u16, time_ns: u64, data: &[u8]) -> Result<()> {
        self.sequence = self.sequence.wrapping_add(1);
        self.inner
            .message(channel, self.sequence, time_ns, time_ns, data)?;
        Ok(())
    }

    /// Writes `msg` as JSON on `channel` at sensor time `time_ns` (log and publish time).
    pub fn json<T: Serialize>(&mut self, channel: u16, time_ns: u64, msg: &T) -> Result<()> {
        let mut data = std::mem::take(&mut self.scratch);
        data.clear();
        let result = serde_json::to_writer(&mut data, msg)
            .map_err(WriteError::from)
            .and_then(|_| self.encoded(channel, time_ns, &data));
        self.scratch = data;
        result
    }

    /// The output id of input channel `channel`, declaring it (and its schema) on first use.
    fn input_channel(&mut self, channel: &mcap::Channel<'_>) -> Result<u16> {
        if let Some(&id) = self.copied.get(&channel.id) {
            return Ok(id);
        }
        let sid = match &channel.schema {
            Some(s) => self.input_schema(s)?,
            None => 0,
        };
        let id = self.channel_ids.for_input(channel.id)?;
        self.inner.add_channel(
            id,
            sid,
            &channel.topic,
            &channel.message_encoding,
            &channel.metadata,
        )?;
        self.copied.insert(channel.id, id);
        Ok(id)
    }

    fn input_schema(&mut self, s: &mcap::Schema<'_>) -> Result<u16> {
        if let Some(&sid) = self.copied_schemas.get(&s.id) {
            return Ok(sid);
        }
        let sid = self.schema_ids.for_input(s.id)?;
        self.inner.add_schema(sid, &s.name, &s.encoding, &s.data)?;
        self.copied_schemas.insert(s.id, sid);
        Ok(sid)
    }

    /// Copies an input message (its channel and schema are declared on first use).
    pub fn copy(
        &mut self,
        channel: &mcap::Channel<'_>,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<()> {
        let id = self.input_channel(channel)?;
        self.inner
            .message(id, sequence, log_time, publish_time, data)?;
        Ok(())
    }

    /// Copies an input chunk as it is (still compressed), declaring its channels and schemas
    /// with their own ids first. Only in a [`OwnIds::Reserved`] output and for a chunk
    /// [`verbatim_ok`] accepts.
    pub fn copy_chunk(&mut self, chunk: Box<dgkf_reader::InputChunk>) -> Result<()> {
        if self.channel_ids.mode != OwnIds::Reserved || !verbatim_ok(chunk.max_id) {
            return Err(WriteError::ReservedId(chunk.max_id));
        }
        for s in &chunk.schemas {
            self.input_schema(s)?;
        }
        for c in &chunk.channels {
            self.input_channel(c)?;
        }
        self.inner.raw_chunk(chunk)?;
        Ok(())
    }

    /// Writes a metadata record.
    pub fn metadata(&mut self, name: &str, entries: BTreeMap<String, String>) -> Result<()> {
        self.inner.metadata(name, &entries)?;
        Ok(())
    }

    /// Writes an attachment record (indexed in the summary).
    pub fn attachment(&mut self, a: Attachment) -> Result<()> {
        self.inner.attachment(a)?;
        Ok(())
    }

    /// Writes the summary and footer and returns the stream.
    pub fn finish(self) -> Result<W> {
        Ok(self.inner.finish()?)
    }
}
