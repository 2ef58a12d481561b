//! A file-backed smoother tape: records are written in blocks to an anonymous temporary file
//! (deleted by the OS when dropped) and read back last-to-first, one block in memory at a
//! time. RAM use is `block_records × record size` whatever the log's length.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};

use dgkf_filter::smoother::{Tape, TapeError};

/// Records per block held in memory.
pub const BLOCK_RECORDS: usize = 1024;

/// A LIFO of fixed-length f64 records spilled to a temporary file.
pub struct FileTape {
    file: File,
    record_len: usize,
    buf: Vec<f64>,
    bytes: Vec<u8>,
    on_disk: u64,
}

impl FileTape {
    /// A tape for records of `record_len` f64, in the system temporary folder.
    pub fn new(record_len: usize) -> std::io::Result<Self> {
        Ok(FileTape {
            file: tempfile::tempfile()?,
            record_len,
            buf: Vec::with_capacity(BLOCK_RECORDS * record_len),
            bytes: Vec::new(),
            on_disk: 0,
        })
    }

    fn offset(&self, records: u64) -> u64 {
        records * self.record_len as u64 * 8
    }

    fn spill(&mut self) -> std::io::Result<()> {
        self.bytes.clear();
        for v in &self.buf {
            self.bytes.extend_from_slice(&v.to_le_bytes());
        }
        let at = self.offset(self.on_disk);
        self.file.seek(SeekFrom::Start(at))?;
        self.file.write_all(&self.bytes)?;
        self.on_disk += (self.buf.len() / self.record_len) as u64;
        self.buf.clear();
        Ok(())
    }

    fn unspill(&mut self) -> std::io::Result<()> {
        let n = (BLOCK_RECORDS as u64).min(self.on_disk);
        self.on_disk -= n;
        let at = self.offset(self.on_disk);
        self.file.seek(SeekFrom::Start(at))?;
        self.bytes.resize(n as usize * self.record_len * 8, 0);
        self.file.read_exact(&mut self.bytes)?;
        self.buf.clear();
        self.buf.extend(
            self.bytes
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().expect("8-byte chunk"))),
        );
        Ok(())
    }
}

impl Tape for FileTape {
    fn push(&mut self, record: &[f64]) -> Result<(), TapeError> {
        debug_assert_eq!(record.len(), self.record_len);
        self.buf.extend_from_slice(record);
        if self.buf.len() >= BLOCK_RECORDS * self.record_len {
            self.spill()?;
        }
        Ok(())
    }

    fn pop(&mut self, record: &mut [f64]) -> Result<bool, TapeError> {
        if self.buf.is_empty() {
            if self.on_disk == 0 {
                return Ok(false);
            }
            self.unspill()?;
        }
        let start = self.buf.len() - self.record_len;
        record.copy_from_slice(&self.buf[start..]);
        self.buf.truncate(start);
        Ok(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lifo_across_blocks() {
        let mut t = FileTape::new(3).unwrap();
        let n = BLOCK_RECORDS * 2 + 17;
        for i in 0..n {
            let v = i as f64;
            t.push(&[v, v + 0.5, -v]).unwrap();
        }
        let mut r = [0.0; 3];
        for i in (0..n).rev() {
            assert!(t.pop(&mut r).unwrap());
            let v = i as f64;
            assert_eq!(r, [v, v + 0.5, -v]);
        }
        assert!(!t.pop(&mut r).unwrap());
    }
}
