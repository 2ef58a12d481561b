//! Streaming access to the raw messages of an MCAP file.

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use mcap::sans_io::linear_reader::LinearReaderOptions;

use crate::{ReadError, Result};

/// Records larger than this are treated as corruption rather than allocated.
const RECORD_LENGTH_LIMIT: usize = 256 << 20;

/// One message as stored, with its channel.
#[derive(Clone, Debug)]
pub struct RawMessage {
    /// The channel (topic, schema, encoding).
    pub channel: Arc<mcap::Channel<'static>>,
    /// MCAP sequence number.
    pub sequence: u32,
    /// MCAP log time, ns.
    pub log_time_ns: u64,
    /// MCAP publish time, ns.
    pub publish_time_ns: u64,
    /// The serialised message.
    pub data: Vec<u8>,
}

/// A file that counts the bytes read from it (for progress).
struct Counted {
    file: File,
    read: Arc<AtomicU64>,
}

impl std::io::Read for Counted {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = std::io::Read::read(&mut self.file, buf)?;
        self.read.fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }
}

/// An MCAP file read front to back, one record at a time; chunk CRCs are checked before a
/// chunk's messages are used.
pub struct McapSource {
    path: PathBuf,
    reader: mcap::io::MessageReader<BufReader<Counted>>,
    failed: bool,
    read: Arc<AtomicU64>,
    len: u64,
}

impl McapSource {
    /// Opens `path`.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let file = File::open(&path).map_err(|source| ReadError::Io {
            path: path.clone(),
            source,
        })?;
        let meta = file.metadata().map_err(|source| ReadError::Io {
            path: path.clone(),
            source,
        })?;
        if meta.is_dir() {
            return Err(ReadError::Io {
                path,
                source: std::io::Error::other("is a directory"),
            });
        }
        if meta.len() == 0 {
            return Err(ReadError::Io {
                path,
                source: std::io::Error::other("file is empty"),
            });
        }
        // A clear message for files that are not MCAP at all (before the parser's own).
        let mut magic = [0u8; 8];
        let n = std::io::Read::read(&mut (&file), &mut magic).map_err(|source| ReadError::Io {
            path: path.clone(),
            source,
        })?;
        if magic[..n] != mcap::MAGIC[..n] || n < mcap::MAGIC.len() {
            return Err(ReadError::Io {
                path,
                source: std::io::Error::other(
                    "not an MCAP file (it does not start with the MCAP magic bytes)",
                ),
            });
        }
        let mut file = file;
        std::io::Seek::rewind(&mut file).map_err(|source| ReadError::Io {
            path: path.clone(),
            source,
        })?;
        let options = LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(RECORD_LENGTH_LIMIT);
        let read = Arc::new(AtomicU64::new(0));
        let counted = Counted {
            file,
            read: Arc::clone(&read),
        };
        let reader = mcap::io::MessageReader::new_with_options(
            BufReader::with_capacity(1 << 16, counted),
            options,
        );
        Ok(McapSource {
            path,
            reader,
            failed: false,
            read,
            len: meta.len(),
        })
    }

    /// Bytes read from the file so far and its length (for progress).
    pub fn progress_bytes(&self) -> (u64, u64) {
        (self.read.load(Ordering::Relaxed), self.len)
    }

    /// The file being read.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Iterator for McapSource {
    type Item = Result<RawMessage>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        match self.reader.next()? {
            Ok(m) => Some(Ok(RawMessage {
                channel: m.channel,
                sequence: m.sequence,
                log_time_ns: m.log_time,
                publish_time_ns: m.publish_time,
                data: m.data.into_owned(),
            })),
            Err(cause) => {
                self.failed = true;
                Some(Err(ReadError::Mcap {
                    path: self.path.clone(),
                    detail: crate::one_line(&cause),
                    cause,
                }))
            }
        }
    }
}
