//! The channels between the threads (read → estimate → write): items cross bounded channels in
//! batches of items (not `dgkf batch`'s logs), bounded in count and in bytes of passed-through
//! data.

use crate::error::ProcessError;

/// Batches queued at most between two threads.
pub(crate) const BATCHES_IN_FLIGHT: usize = 16;

/// Items per batch sent from the reader and to the writer thread (small enough that the
/// writer starts early, large enough that wake-ups stay rare).
pub(crate) const BATCH: usize = 256;

/// A batch is sent early once it carries this many bytes of passed-through messages or chunks
/// (a log of camera images would otherwise queue gigabytes).
pub(crate) const BATCH_BYTES: usize = 1 << 20;

/// How many bytes of passed-through data a batched item carries (batches are bounded by both
/// items and bytes).
pub(crate) trait Weigh {
    fn bytes(&self) -> usize;
}

/// The sending end of a channel between two threads, in batches.
pub(crate) struct BatchSender<T> {
    pub(crate) tx: std::sync::mpsc::SyncSender<Vec<T>>,
    pub(crate) batch: Vec<T>,
    /// Bytes of passed-through data in the batch.
    pub(crate) bytes: usize,
}

/// The receiving thread stopped (its own error is reported instead).
pub(crate) fn writer_stopped() -> ProcessError {
    ProcessError::WriterStopped
}

impl<T: Weigh> BatchSender<T> {
    pub(crate) fn new(tx: std::sync::mpsc::SyncSender<Vec<T>>) -> Self {
        BatchSender {
            tx,
            batch: Vec::with_capacity(BATCH),
            bytes: 0,
        }
    }
    pub(crate) fn send(&mut self, item: T) -> Result<(), ProcessError> {
        self.bytes += item.bytes();
        self.batch.push(item);
        if self.batch.len() >= BATCH || self.bytes >= BATCH_BYTES {
            self.flush()?;
        }
        Ok(())
    }
    pub(crate) fn flush(&mut self) -> Result<(), ProcessError> {
        if self.batch.is_empty() {
            return Ok(());
        }
        self.bytes = 0;
        let b = std::mem::replace(&mut self.batch, Vec::with_capacity(BATCH));
        self.tx.send(b).map_err(|_| writer_stopped())
    }
}
