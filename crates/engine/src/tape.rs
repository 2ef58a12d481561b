//! A file-backed smoother tape: the first records pushed stay in memory (up to
//! [`RESIDENT_BYTES`]); later ones are written in blocks to an anonymous temporary file
//! (deleted by the OS when dropped) and read back last-to-first, a block at a time. RAM use is
//! at most `RESIDENT_BYTES` plus one block whatever the log's length; a log whose tape fits in
//! `RESIDENT_BYTES` never touches the disk.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use dgkf_filter::smoother::{Tape, TapeError};

/// Records per block moved between memory and the file.
pub const BLOCK_RECORDS: usize = 1024;

/// Bytes of newest records kept in memory before the oldest of them go to the file.
pub const RESIDENT_BYTES: usize = 8 << 20;

/// A LIFO of fixed-length f64 records, spilled to a temporary file beyond a memory budget.
/// From the bottom: `resident`, then the file, then `buf` (the newest, at most a block).
pub struct FileTape {
    file: Option<File>,
    record_len: usize,
    /// The oldest records (up to `resident_values` values), which never leave memory.
    resident: Vec<f64>,
    resident_values: usize,
    /// The newest records above the file.
    buf: Vec<f64>,
    bytes: Vec<u8>,
    /// Records in the file.
    on_disk: u64,
    /// The largest size the file has had, bytes (shared with whoever reports it).
    peak_disk_bytes: Arc<AtomicU64>,
    /// The folder its file is made in (named when the file cannot grow).
    dir: std::path::PathBuf,
}

impl FileTape {
    /// A tape for records of `record_len` f64, its file made now in the system temporary
    /// folder (`TMPDIR`), so that a folder that cannot take it fails the run before it starts.
    pub fn new(record_len: usize) -> std::io::Result<Self> {
        let mut tape = Self::with_budget(record_len, RESIDENT_BYTES)?;
        tape.file()?;
        Ok(tape)
    }

    /// The largest size its file has had so far, bytes (a handle that outlives the tape).
    pub fn peak_disk_bytes(&self) -> Arc<AtomicU64> {
        Arc::clone(&self.peak_disk_bytes)
    }

    /// A tape that keeps about `resident_bytes` of records in memory.
    pub fn with_budget(record_len: usize, resident_bytes: usize) -> std::io::Result<Self> {
        let record_len = record_len.max(1);
        let resident_records = (resident_bytes / (record_len * 8)).max(1);
        Ok(FileTape {
            file: None,
            record_len,
            resident: Vec::new(),
            resident_values: resident_records * record_len,
            buf: Vec::new(),
            bytes: Vec::new(),
            on_disk: 0,
            peak_disk_bytes: Arc::default(),
            dir: std::env::temp_dir(),
        })
    }

    fn offset(&self, records: u64) -> u64 {
        records * self.record_len as u64 * 8
    }

    fn file(&mut self) -> std::io::Result<&mut File> {
        let file = match self.file.take() {
            Some(f) => f,
            None => tempfile::tempfile()?,
        };
        Ok(self.file.insert(file))
    }

    /// Moves the block above the file to the end of the file.
    fn spill(&mut self) -> std::io::Result<()> {
        let n = self.buf.len();
        self.bytes.resize(n * 8, 0);
        for (b, v) in self.bytes.chunks_exact_mut(8).zip(&self.buf) {
            b.copy_from_slice(&v.to_le_bytes());
        }
        self.buf.clear();
        let at = self.offset(self.on_disk);
        let bytes = std::mem::take(&mut self.bytes);
        let file = self.file()?;
        let written = file
            .seek(SeekFrom::Start(at))
            .and_then(|_| file.write_all(&bytes));
        self.bytes = bytes;
        written?;
        self.on_disk += (n / self.record_len) as u64;
        self.peak_disk_bytes
            .fetch_max(self.offset(self.on_disk), Ordering::Relaxed);
        Ok(())
    }

    /// Reads the newest block of the file back into (empty) `buf`.
    fn unspill(&mut self) -> std::io::Result<()> {
        let n = (BLOCK_RECORDS as u64).min(self.on_disk);
        self.on_disk -= n;
        let at = self.offset(self.on_disk);
        let mut bytes = std::mem::take(&mut self.bytes);
        bytes.resize(n as usize * self.record_len * 8, 0);
        let file = self.file()?;
        let read = file
            .seek(SeekFrom::Start(at))
            .and_then(|_| file.read_exact(&mut bytes));
        if let Err(e) = read {
            self.bytes = bytes;
            return Err(e);
        }
        // What was read back is not needed again: cut off, its pages are free at once for the
        // output being written, and one not yet written to the disk never will be. (A file
        // that cannot be cut only stays longer: the next block overwrites it.)
        let _ = file.set_len(at);
        self.buf.clear();
        self.buf.resize(bytes.len() / 8, 0.0);
        for (v, c) in self.buf.iter_mut().zip(bytes.chunks_exact(8)) {
            let mut b = [0u8; 8];
            b.copy_from_slice(c);
            *v = f64::from_le_bytes(b);
        }
        self.bytes = bytes;
        Ok(())
    }
}

impl Tape for FileTape {
    fn push(&mut self, record: &[f64]) -> Result<(), TapeError> {
        debug_assert_eq!(record.len(), self.record_len);
        if self.on_disk == 0 && self.buf.is_empty() && self.resident.len() < self.resident_values {
            self.resident.extend_from_slice(record);
            return Ok(());
        }
        self.buf.extend_from_slice(record);
        if self.buf.len() >= BLOCK_RECORDS * self.record_len {
            self.spill().map_err(|e| {
                // A full disk (ENOSPC) or a quota: name the folder and what the tape needs.
                std::io::Error::new(
                    e.kind(),
                    format!(
                        "the smoother's temporary file in {} (the system temporary folder; TMPDIR sets it) cannot grow past {} bytes ({e}); set TMPDIR to a folder with room for {} bytes per epoch",
                        self.dir.display(),
                        self.offset(self.on_disk),
                        self.record_len * 8
                    ),
                )
            })?;
        }
        Ok(())
    }

    fn pop(&mut self, record: &mut [f64]) -> Result<bool, TapeError> {
        if self.buf.is_empty() && self.on_disk > 0 {
            self.unspill()?;
        }
        let from = if self.buf.is_empty() {
            &mut self.resident
        } else {
            &mut self.buf
        };
        if from.is_empty() {
            return Ok(false);
        }
        let start = from.len() - self.record_len;
        record.copy_from_slice(&from[start..]);
        from.truncate(start);
        Ok(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lifo(budget_bytes: usize) {
        let mut t = FileTape::with_budget(3, budget_bytes).unwrap();
        let n = BLOCK_RECORDS * 5 + 17;
        let mut r = [0.0; 3];
        // Pushes and pops interleaved, then everything back.
        for i in 0..n {
            let v = i as f64;
            t.push(&[v, v + 0.5, -v]).unwrap();
            if i % 1000 == 999 {
                assert!(t.pop(&mut r).unwrap());
                assert_eq!(r, [v, v + 0.5, -v]);
                t.push(&[v, v + 0.5, -v]).unwrap();
            }
        }
        for i in (0..n).rev() {
            assert!(t.pop(&mut r).unwrap());
            let v = i as f64;
            assert_eq!(r, [v, v + 0.5, -v]);
            // The file holds only what is still to be read back.
            if let Some(f) = &t.file {
                assert_eq!(f.metadata().unwrap().len(), t.offset(t.on_disk));
            }
        }
        assert!(!t.pop(&mut r).unwrap());
    }

    #[test]
    fn lifo_in_memory_and_across_spilled_blocks() {
        // Everything resident; a little resident; the smallest budget (one record).
        lifo(1 << 30);
        lifo(24 * 1500);
        lifo(0);
    }

    /// A temporary folder that fills up (here the file is /dev/full) is named with what the
    /// tape needs, not as a bare "No space left on device".
    #[test]
    fn a_full_temporary_folder_is_named() {
        let mut t = FileTape::with_budget(10, 0).unwrap();
        t.file = Some(
            std::fs::OpenOptions::new()
                .write(true)
                .read(true)
                .open("/dev/full")
                .unwrap(),
        );
        let e = (0..BLOCK_RECORDS * 2)
            .find_map(|i| t.push(&[i as f64; 10]).err())
            .expect("a write to /dev/full fails");
        let e = e.to_string();
        assert!(
            e.contains("the smoother's temporary file in ")
                && e.contains(
                    "(the system temporary folder; TMPDIR sets it) cannot grow past 0 bytes"
                )
                && e.contains("set TMPDIR to a folder with room for 80 bytes per epoch"),
            "{e}"
        );
    }

    #[test]
    fn memory_stays_within_the_budget() {
        let mut t = FileTape::with_budget(10, 80 * 100).unwrap();
        for i in 0..BLOCK_RECORDS * 20 {
            t.push(&[i as f64; 10]).unwrap();
            assert!(t.resident.len() + t.buf.len() < (100 + BLOCK_RECORDS) * 10);
        }
        assert!(t.on_disk > 0);
        // The file's largest size is what the report gives (each record 10 f64).
        let peak = t.peak_disk_bytes();
        assert_eq!(
            peak.load(Ordering::Relaxed),
            t.on_disk * 80,
            "{} records on disk",
            t.on_disk
        );
        let mut r = [0.0; 10];
        while t.pop(&mut r).unwrap() {}
        assert!(peak.load(Ordering::Relaxed) > 0);
    }
}
