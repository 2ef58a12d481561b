//! Writes dgkf's outputs: MCAP files with `dgkf.*` and `foxglove.*` JSON channels (each with
//! a JSON schema its messages satisfy), pass-through of input channels, metadata, and any
//! file through a temporary name that is renamed into place only on success.
#![deny(missing_docs)]

pub mod atomic;
pub mod messages;
pub mod schemas;
pub mod validate;

pub use atomic::AtomicFile;
pub use messages::Time;

use std::collections::BTreeMap;
use std::io::{Seek, Write};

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
    /// The MCAP writer failed.
    #[error("writing MCAP")]
    Mcap(#[from] mcap::McapError),
    /// A channel asked for a schema this crate does not carry.
    #[error("no JSON schema named {0}")]
    UnknownSchema(String),
    /// A message could not be serialised.
    #[error("serialising a message")]
    Json(#[from] serde_json::Error),
}

/// Result type of this crate.
pub type Result<T> = std::result::Result<T, WriteError>;

/// An MCAP writer for dgkf channels plus copies of input channels.
pub struct McapOut<W: Write + Seek> {
    inner: mcap::Writer<W>,
    /// Output channel id per (schema name, topic) of our own channels.
    own: BTreeMap<String, u16>,
    /// Output channel id per input channel id.
    copied: BTreeMap<u16, u16>,
    sequence: u32,
    scratch: Vec<u8>,
}

impl<W: Write + Seek> McapOut<W> {
    /// Starts an MCAP stream (zstd-compressed chunks) on `w`.
    pub fn new(w: W) -> Result<Self> {
        let inner = mcap::WriteOptions::new()
            .profile("")
            .library(concat!("dgkf ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(1)
            .compression_threads(0)
            .create(w)?;
        Ok(McapOut {
            inner,
            own: BTreeMap::new(),
            copied: BTreeMap::new(),
            sequence: 0,
            scratch: Vec::with_capacity(1024),
        })
    }

    /// Registers (once) a JSON channel `topic` with the named schema from [`schemas`].
    pub fn channel(&mut self, topic: &str, schema_name: &str) -> Result<u16> {
        if let Some(&id) = self.own.get(topic) {
            return Ok(id);
        }
        let text = schemas::by_name(schema_name)
            .ok_or_else(|| WriteError::UnknownSchema(schema_name.to_string()))?;
        let sid = self
            .inner
            .add_schema(schema_name, "jsonschema", text.as_bytes())?;
        let id = self
            .inner
            .add_channel(sid, topic, "json", &BTreeMap::new())?;
        self.own.insert(topic.to_string(), id);
        Ok(id)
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
        let sid = self
            .inner
            .add_schema(type_name, "ros2msg", text.as_bytes())?;
        let id = self
            .inner
            .add_channel(sid, topic, "cdr", &BTreeMap::new())?;
        self.own.insert(topic.to_string(), id);
        Ok(id)
    }

    /// Writes an already encoded message (e.g. CDR) on `channel` at `time_ns`.
    pub fn encoded(&mut self, channel: u16, time_ns: u64, data: &[u8]) -> Result<()> {
        self.raw(channel, time_ns, time_ns, data)
    }

    /// Writes `msg` as JSON on `channel` at sensor time `time_ns` (log and publish time).
    pub fn json<T: Serialize>(&mut self, channel: u16, time_ns: u64, msg: &T) -> Result<()> {
        let mut data = std::mem::take(&mut self.scratch);
        data.clear();
        serde_json::to_writer(&mut data, msg)?;
        let result = self.raw(channel, time_ns, time_ns, &data);
        self.scratch = data;
        result
    }

    fn raw(&mut self, channel: u16, log_time: u64, publish_time: u64, data: &[u8]) -> Result<()> {
        self.sequence = self.sequence.wrapping_add(1);
        self.inner.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: channel,
                sequence: self.sequence,
                log_time,
                publish_time,
            },
            data,
        )?;
        Ok(())
    }

    /// Copies an input message (its channel and schema are registered on first use).
    pub fn copy(
        &mut self,
        channel: &mcap::Channel<'_>,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<()> {
        let id = match self.copied.get(&channel.id) {
            Some(&id) => id,
            None => {
                let sid = match &channel.schema {
                    Some(s) => self.inner.add_schema(&s.name, &s.encoding, &s.data)?,
                    None => 0,
                };
                let id = self.inner.add_channel(
                    sid,
                    &channel.topic,
                    &channel.message_encoding,
                    &channel.metadata,
                )?;
                self.copied.insert(channel.id, id);
                id
            }
        };
        self.raw(id, log_time, publish_time, data)
    }

    /// Writes a metadata record.
    pub fn metadata(&mut self, name: &str, entries: BTreeMap<String, String>) -> Result<()> {
        self.inner.write_metadata(&mcap::records::Metadata {
            name: name.to_string(),
            metadata: entries,
        })?;
        Ok(())
    }

    /// Writes the summary and footer and returns the stream.
    pub fn finish(mut self) -> Result<W> {
        self.inner.finish()?;
        Ok(self.inner.into_inner())
    }
}
