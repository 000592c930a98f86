//! [`Recorder`]: a [`BagWriter`] on a thread of its own, for recording live
//! (`node --record`). Callers serialize (a few µs) and hand the message over
//! a bounded channel, never blocking: when the queue is full the message is
//! dropped and counted. The thread flushes at least once per flush interval,
//! so a killed process leaves a readable bag; on a write error (disk full,
//! permission) it stops recording, keeps the error, and the caller goes on.

use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::write::{BagSummary, BagWriter, Encoded, WriterOptions};
use super::BagError;
use crate::msgs::RosMsg;

/// What a recording did.
#[derive(Debug)]
pub struct RecorderReport {
    /// Messages written.
    pub written: u64,
    /// Messages dropped (queue full, or after recording stopped).
    pub dropped: u64,
    /// The finished bag, if it finished.
    pub summary: Option<BagSummary>,
    /// The error that stopped the recording, if any.
    pub error: Option<BagError>,
}

#[derive(Default)]
struct Shared {
    written: AtomicU64,
    dropped: AtomicU64,
    failed: AtomicBool,
    error: Mutex<Option<BagError>>,
}

/// A bag being recorded on a background thread.
pub struct Recorder {
    tx: Option<SyncSender<Encoded>>,
    handle: Option<JoinHandle<Option<BagSummary>>>,
    shared: Arc<Shared>,
}

impl Recorder {
    /// Creates the bag (errors here are the caller's: bad path, permission)
    /// and starts the writer thread with a queue of `queue` messages.
    pub fn start(path: &Path, options: &WriterOptions, queue: usize) -> Result<Recorder, BagError> {
        let mut writer = BagWriter::create(path, options)?;
        let (tx, rx) = mpsc::sync_channel::<Encoded>(queue.max(1));
        let shared = Arc::new(Shared::default());
        let sh = shared.clone();
        let tick = (options.flush_interval / 4).clamp(Duration::from_millis(10), Duration::from_millis(250));
        let handle = std::thread::Builder::new()
            .name("shatter-bag".into())
            .spawn(move || {
                let fail = |e: BagError| {
                    sh.failed.store(true, Ordering::SeqCst);
                    *sh.error.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
                };
                loop {
                    match rx.recv_timeout(tick) {
                        Ok(m) => {
                            if sh.failed.load(Ordering::SeqCst) {
                                sh.dropped.fetch_add(1, Ordering::Relaxed);
                                continue;
                            }
                            match writer.write_encoded(&m) {
                                Ok(()) => {
                                    sh.written.fetch_add(1, Ordering::Relaxed);
                                }
                                Err(e) => {
                                    sh.dropped.fetch_add(1, Ordering::Relaxed);
                                    fail(e);
                                }
                            }
                        }
                        Err(RecvTimeoutError::Timeout) => {}
                        Err(RecvTimeoutError::Disconnected) => break,
                    }
                    if !sh.failed.load(Ordering::SeqCst) {
                        if let Err(e) = writer.maybe_flush(Instant::now()) {
                            fail(e);
                        }
                    }
                }
                if sh.failed.load(Ordering::SeqCst) {
                    return None;
                }
                match writer.finish() {
                    Ok(s) => Some(s),
                    Err(e) => {
                        fail(e);
                        None
                    }
                }
            })
            .map_err(|e| BagError::Internal(format!("cannot start the bag thread: {e}")))?;
        Ok(Recorder { tx: Some(tx), handle: Some(handle), shared })
    }

    /// Queues `msg` on `topic` (serialized here). Returns false if it was
    /// dropped: queue full, or recording stopped by an error.
    pub fn record<M: RosMsg>(&self, topic: &str, log_time_ns: u64, publish_time_ns: u64, msg: &M) -> bool {
        if self.shared.failed.load(Ordering::SeqCst) {
            self.shared.dropped.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        match Encoded::new(topic, log_time_ns, publish_time_ns, msg) {
            Ok(e) => self.record_encoded(e),
            Err(_) => {
                self.shared.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// Queues a message serialized by the caller. Returns false if it was
    /// dropped: queue full, or recording stopped by an error.
    pub fn record_encoded(&self, e: Encoded) -> bool {
        if self.shared.failed.load(Ordering::SeqCst) {
            self.shared.dropped.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        match self.tx.as_ref().map(|tx| tx.try_send(e)) {
            Some(Ok(())) => true,
            Some(Err(TrySendError::Full(_) | TrySendError::Disconnected(_))) | None => {
                self.shared.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// True once a write error stopped the recording (see [`Recorder::stop`]).
    pub fn failed(&self) -> bool {
        self.shared.failed.load(Ordering::SeqCst)
    }

    /// Writes what is queued, finishes the bag and reports.
    pub fn stop(mut self) -> RecorderReport {
        drop(self.tx.take());
        let summary = self.handle.take().and_then(|h| h.join().ok()).flatten();
        let error = self.shared.error.lock().unwrap_or_else(|p| p.into_inner()).take();
        RecorderReport {
            written: self.shared.written.load(Ordering::Relaxed),
            dropped: self.shared.dropped.load(Ordering::Relaxed),
            summary,
            error,
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        drop(self.tx.take());
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
