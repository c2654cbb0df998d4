//! Background work without any GUI: a job runs on a named thread with a cancel token and a progress
//! counter, and hands its result back over a channel. The caller injects a waker (the app passes
//! `ctx.request_repaint`) so the core never needs egui.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, TryRecvError, sync_channel};

/// Shared flag a job polls to stop early.
#[derive(Clone, Debug, Default)]
pub struct Cancel(Arc<AtomicBool>);

impl Cancel {
    /// A token that is not cancelled.
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks the job to stop.
    pub fn cancel(&self) {
        self.0.store(true, Ordering::Relaxed);
    }

    /// True once [`Cancel::cancel`] was called.
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

/// Progress of a job as `done / total` units, readable from any thread.
#[derive(Clone, Debug, Default)]
pub struct Progress {
    done: Arc<AtomicU64>,
    total: Arc<AtomicU64>,
}

impl Progress {
    /// Sets the number of units of work.
    pub fn set_total(&self, total: u64) {
        self.total.store(total, Ordering::Relaxed);
    }

    /// Counts `n` more units as done.
    pub fn add(&self, n: u64) {
        self.done.fetch_add(n, Ordering::Relaxed);
    }

    /// `(done, total)`.
    pub fn get(&self) -> (u64, u64) {
        (self.done.load(Ordering::Relaxed), self.total.load(Ordering::Relaxed))
    }

    /// Fraction done in `[0, 1]` (0 while the total is unknown).
    pub fn fraction(&self) -> f32 {
        let (done, total) = self.get();
        if total == 0 { 0.0 } else { (done as f32 / total as f32).min(1.0) }
    }
}

/// Called by a job when its result is ready (the app passes a repaint request).
pub type Waker = Arc<dyn Fn() + Send + Sync>;

/// A running job producing a `T`.
#[derive(Debug)]
pub struct Job<T> {
    result: Receiver<T>,
    cancel: Cancel,
    progress: Progress,
    finished: bool,
}

/// Why a job could not be started.
#[derive(Debug, thiserror::Error)]
#[error("cannot start background thread {name}: {source}")]
pub struct SpawnError {
    name: String,
    #[source]
    source: std::io::Error,
}

impl<T: Send + 'static> Job<T> {
    /// Runs `work` on a thread called `name`. `waker` runs after the result is sent.
    pub fn spawn<F>(name: &str, waker: Option<Waker>, work: F) -> Result<Self, SpawnError>
    where
        F: FnOnce(&Cancel, &Progress) -> T + Send + 'static,
    {
        let (tx, rx) = sync_channel(1);
        let cancel = Cancel::new();
        let progress = Progress::default();
        let (c, p) = (cancel.clone(), progress.clone());
        std::thread::Builder::new()
            .name(name.to_owned())
            .spawn(move || {
                let result = work(&c, &p);
                // The receiver may be gone (job dropped); the result is then no longer wanted.
                let _ = tx.send(result);
                if let Some(w) = waker {
                    w();
                }
            })
            .map_err(|source| SpawnError { name: name.to_owned(), source })?;
        Ok(Self { result: rx, cancel, progress, finished: false })
    }
}

impl<T> Job<T> {
    /// The result, once, when it is ready.
    pub fn poll(&mut self) -> Option<T> {
        if self.finished {
            return None;
        }
        match self.result.try_recv() {
            Ok(v) => {
                self.finished = true;
                Some(v)
            }
            Err(TryRecvError::Empty) => None,
            Err(TryRecvError::Disconnected) => {
                self.finished = true;
                None
            }
        }
    }

    /// Blocks until the result is ready (tests and the CLI).
    pub fn wait(mut self) -> Option<T> {
        if self.finished {
            return None;
        }
        self.finished = true;
        self.result.recv().ok()
    }

    /// Asks the job to stop; its result (usually a "cancelled" error) still arrives.
    pub fn cancel(&self) {
        self.cancel.cancel();
    }

    /// The job's progress counter.
    pub fn progress(&self) -> &Progress {
        &self.progress
    }

    /// True once the result was taken or the thread ended without one.
    pub fn is_finished(&self) -> bool {
        self.finished
    }
}

impl<T> Drop for Job<T> {
    fn drop(&mut self) {
        // A dropped job is stale: stop it rather than let it burn CPU for nobody.
        self.cancel.cancel();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_job_returns_its_result_and_wakes() {
        let woken = Arc::new(AtomicBool::new(false));
        let w = woken.clone();
        let job = Job::spawn("test-job", Some(Arc::new(move || w.store(true, Ordering::SeqCst))), |_, p| {
            p.set_total(2);
            p.add(2);
            41 + 1
        })
        .unwrap();
        assert_eq!(job.wait(), Some(42));
        // The waker runs right after the send; give the thread a moment to reach it.
        for _ in 0..100 {
            if woken.load(Ordering::SeqCst) {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert!(woken.load(Ordering::SeqCst));
    }

    #[test]
    fn cancel_reaches_the_worker() {
        let job = Job::spawn("test-cancel", None, |c, _| {
            let start = std::time::Instant::now();
            while !c.is_cancelled() {
                if start.elapsed().as_secs() > 10 {
                    return false;
                }
                std::thread::yield_now();
            }
            true
        })
        .unwrap();
        job.cancel();
        assert_eq!(job.wait(), Some(true));
    }
}
