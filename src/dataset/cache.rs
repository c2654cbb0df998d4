//! Decoded-frame cache: an LRU of recently used frames plus a named worker thread that decodes the
//! neighbours of the current frame ahead of time, so that stepping through a dataset does not wait
//! on PNG decoding.

use std::collections::HashSet;
use std::num::NonZeroUsize;
use std::sync::mpsc::{self, Sender};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;

use lru::LruCache;

use crate::base::classes::ClassSet;
use crate::dataset::{Dataset, Format};
use crate::dataset::{DatasetError, FrameData, FrameEntry};

/// A decoded frame, or why it could not be decoded (shared, so it is decoded once).
pub type Loaded = Result<Arc<FrameData>, Arc<DatasetError>>;

struct State {
    lru: LruCache<usize, Loaded>,
    in_flight: HashSet<usize>,
}

struct Shared {
    state: Mutex<State>,
    done: Condvar,
    format: Format,
    classes: ClassSet,
    camera: crate::dataset::camera::CameraSettings,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic while holding the lock cannot leave the cache inconsistent (every update is one
        // call), so a poisoned lock is still usable.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn load(&self, entry: &FrameEntry) -> Loaded {
        crate::dataset::load_entry(entry, self.format, &self.classes, &self.camera).map(Arc::new).map_err(Arc::new)
    }

    /// Decodes `index` unless it is cached or being decoded; waits for an in-flight decode.
    fn get_or_load(&self, index: usize, entry: &FrameEntry) -> Loaded {
        let mut state = self.lock();
        loop {
            if let Some(hit) = state.lru.get(&index) {
                return hit.clone();
            }
            if !state.in_flight.contains(&index) {
                break;
            }
            state = self.done.wait(state).unwrap_or_else(|p| p.into_inner());
        }
        state.in_flight.insert(index);
        drop(state);
        let loaded = self.load(entry);
        let mut state = self.lock();
        state.in_flight.remove(&index);
        state.lru.put(index, loaded.clone());
        drop(state);
        self.done.notify_all();
        loaded
    }
}

/// LRU cache of decoded frames with background prefetch.
pub struct FrameCache {
    shared: Arc<Shared>,
    prefetch: Option<Sender<(usize, FrameEntry)>>,
    worker: Option<JoinHandle<()>>,
}

impl FrameCache {
    /// A cache for `dataset` holding at most `capacity` decoded frames.
    pub fn new(dataset: &Dataset, capacity: usize) -> Self {
        let shared = Arc::new(Shared {
            state: Mutex::new(State {
                lru: LruCache::new(NonZeroUsize::new(capacity.max(1)).unwrap_or(NonZeroUsize::MIN)),
                in_flight: HashSet::new(),
            }),
            done: Condvar::new(),
            format: dataset.format(),
            classes: dataset.classes().clone(),
            camera: dataset.config().thermal_camera.clone(),
        });
        let (tx, rx) = mpsc::channel::<(usize, FrameEntry)>();
        let worker_shared = Arc::clone(&shared);
        let worker = std::thread::Builder::new()
            .name("frame-prefetch".into())
            .spawn(move || {
                while let Ok((index, entry)) = rx.recv() {
                    // The result lands in the cache; errors are reported when the frame is shown.
                    let _ = worker_shared.get_or_load(index, &entry);
                }
            })
            .ok();
        Self { shared, prefetch: worker.as_ref().map(|_| tx), worker }
    }

    /// The decoded frame `index` of `dataset`, from the cache or decoded now.
    pub fn get(&self, dataset: &Dataset, index: usize) -> Loaded {
        match dataset.frame(index) {
            Ok(entry) => self.shared.get_or_load(index, entry),
            Err(e) => Err(Arc::new(e)),
        }
    }

    /// True when the frame is decoded and cached.
    pub fn contains(&self, index: usize) -> bool {
        self.shared.lock().lru.contains(&index)
    }

    /// Queues the frames around `index` (next first, then previous) for decoding in the background.
    pub fn prefetch_around(&self, dataset: &Dataset, index: usize, radius: usize) {
        let Some(tx) = &self.prefetch else { return };
        let n = dataset.frames().len();
        let mut wanted = Vec::new();
        for d in 1..=radius {
            if index + d < n {
                wanted.push(index + d);
            }
            if index >= d {
                wanted.push(index - d);
            }
        }
        for i in wanted {
            if !self.contains(i)
                && let Ok(entry) = dataset.frame(i)
            {
                let _ = tx.send((i, entry.clone()));
            }
        }
    }

    /// Forgets a frame (after its labels were saved, so the next read sees the new file).
    pub fn invalidate(&self, index: usize) {
        self.shared.lock().lru.pop(&index);
    }
}

impl Drop for FrameCache {
    fn drop(&mut self) {
        // Closing the channel ends the worker after its current frame.
        self.prefetch.take();
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::synth::{SynthOptions, generate};

    #[test]
    fn prefetch_fills_the_cache_and_get_hits_it() {
        let dir = tempfile::tempdir().unwrap();
        generate(dir.path(), &SynthOptions { frames: 4, width: 64, height: 48, seed: 1 }).unwrap();
        let d = Dataset::open(dir.path()).unwrap();
        let cache = FrameCache::new(&d, 3);
        let first = cache.get(&d, 0).unwrap();
        cache.prefetch_around(&d, 0, 2);
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
        while !(cache.contains(1) && cache.contains(2)) {
            assert!(std::time::Instant::now() < deadline, "prefetch did not finish");
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert!(Arc::ptr_eq(&first, &cache.get(&d, 0).unwrap()));
        // Capacity 3: asking for a fourth frame evicts the least recently used one.
        cache.get(&d, 3).unwrap();
        assert!(!cache.contains(1));
        cache.invalidate(0);
        assert!(!cache.contains(0));
    }
}
