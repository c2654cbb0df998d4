//! Values computed from several files — an alignment score from RGB and thermal, a frame's
//! confusion matrix from label and prediction — kept in a file of their own beside the index
//! (`<hash>.derived`), loaded at the first lookup. A value is keyed by the (length, mtime) of every
//! file it came from, each stat'ed on every use, so it needs no record of its files in the index.

use std::collections::HashMap;
use std::fs;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::{RwLock, RwLockWriteGuard};

use serde::{Deserialize, Serialize};

use super::{INDEX_FORMAT, MAX_INDEX_FILE, SETTLE_NS, Session, Stamp, decode_checked, now_ns, write_checked};
use crate::base::files;

/// The derived-values file's extension.
pub(super) const EXTENSION: &str = ".derived";

/// Most values kept per file (a prediction scored at several comparison sizes, say); the oldest
/// goes first.
pub(super) const MAX_PER_FILE: usize = 4;

/// The derived-values file beside index file `index`.
pub(super) fn file_beside(index: &Path) -> PathBuf {
    index.with_extension(&EXTENSION[1..])
}

/// A value derived from several files, valid while every input's stamp is what `key` records.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub(super) struct Fact {
    pub(super) tag: String,
    /// The inputs' stamps, in the caller's order.
    pub(super) key: Vec<Stamp>,
    pub(super) value: Vec<u8>,
}

#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub(super) struct Data {
    format: u32,
    program: String,
    root: String,
    /// By the first input's folder (relative to the root), then its name: looked up by `&str`s
    /// without building a key.
    pub(super) facts: HashMap<String, HashMap<String, Vec<Fact>>>,
}

#[derive(Default)]
struct Loaded {
    data: Data,
    dirty: bool,
}

/// The derived values of one session: nothing is read until the first lookup.
pub(super) struct Store {
    file: PathBuf,
    root: String,
    loaded: RwLock<Option<Loaded>>,
}

impl Store {
    pub(super) fn new(file: PathBuf, root: String) -> Self {
        Self { file, root, loaded: RwLock::new(None) }
    }

    fn write(&self) -> RwLockWriteGuard<'_, Option<Loaded>> {
        self.loaded.write().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Reads the file at the first use.
    fn ensure_loaded(&self) {
        if self.loaded.read().unwrap_or_else(std::sync::PoisonError::into_inner).is_some() {
            return;
        }
        let mut guard = self.write();
        if guard.is_none() {
            *guard = Some(Loaded { data: self.read_file(), dirty: false });
        }
    }

    fn read_file(&self) -> Data {
        let empty = || Data {
            format: INDEX_FORMAT,
            program: env!("CARGO_PKG_VERSION").to_owned(),
            root: self.root.clone(),
            facts: HashMap::new(),
        };
        files::read_bounded(&self.file, MAX_INDEX_FILE)
            .ok()
            .and_then(|bytes| decode_checked::<Data>(&bytes))
            .filter(|d| d.format == INDEX_FORMAT && d.program == env!("CARGO_PKG_VERSION") && d.root == self.root)
            .unwrap_or_else(empty)
    }

    /// The value recorded under `tag` for the file `(rel, name)` with these input stamps.
    fn get(&self, rel: &str, name: &str, tag: &str, stamps: &[Stamp]) -> Option<Vec<u8>> {
        self.ensure_loaded();
        let guard = self.loaded.read().unwrap_or_else(std::sync::PoisonError::into_inner);
        let facts = guard.as_ref()?.data.facts.get(rel)?.get(name)?;
        facts.iter().find(|f| f.tag == tag && f.key == stamps).map(|f| f.value.clone())
    }

    fn put(&self, rel: &str, name: &str, fact: Fact) {
        self.ensure_loaded();
        let mut guard = self.write();
        let Some(loaded) = guard.as_mut() else { return };
        let facts = loaded.data.facts.entry(rel.to_owned()).or_default().entry(name.to_owned()).or_default();
        facts.retain(|f| f.tag != fact.tag);
        if facts.len() >= MAX_PER_FILE {
            facts.remove(0);
        }
        facts.push(fact);
        loaded.dirty = true;
    }

    /// Writes the values back if any were added, leaving out files that `gone` says no longer
    /// exist. Atomic; a failure leaves the old file.
    fn save(&self, gone: impl Fn(&str, &str) -> bool) -> io::Result<()> {
        let mut guard = self.write();
        let Some(loaded) = guard.as_mut().filter(|l| l.dirty) else { return Ok(()) };
        for (rel, names) in &mut loaded.data.facts {
            names.retain(|name, _| !gone(rel, name));
        }
        loaded.data.facts.retain(|_, names| !names.is_empty());
        write_checked(&self.file, &loaded.data)?;
        loaded.dirty = false;
        Ok(())
    }

    /// Frees the loaded values.
    pub(super) fn clear(&self) {
        *self.write() = None;
    }

    /// The values recorded for a file (tests).
    #[cfg(test)]
    pub(super) fn recorded(&self, rel: &str, name: &str) -> Vec<Fact> {
        self.ensure_loaded();
        let guard = self.loaded.read().unwrap_or_else(std::sync::PoisonError::into_inner);
        guard.as_ref().and_then(|l| l.data.facts.get(rel)?.get(name).cloned()).unwrap_or_default()
    }
}

impl Session {
    /// A value computed from the files `inputs` (an alignment score from RGB and thermal, a
    /// frame's confusion matrix from label and prediction), from the index or by `compute`.
    /// It is stored under the first input and `tag` (which should name the computation and its
    /// parameters) and reused only while every input has the (length, mtime) it had when the
    /// value was computed: each input is stat'ed on every call, so a file rewritten in place is
    /// seen. Inputs changed within [`SETTLE_NS`], missing or outside the root record nothing;
    /// errors are never recorded. A stored value that does not decode as `T` counts as a miss.
    pub fn derived<T, E>(&self, inputs: &[&Path], tag: &str, compute: impl FnOnce() -> Result<T, E>) -> Result<T, E>
    where
        T: Serialize + serde::de::DeserializeOwned,
    {
        let stamps: Option<Vec<Stamp>> =
            inputs.iter().map(|p| fs::metadata(p).ok().as_ref().and_then(Stamp::of)).collect();
        let (Some(stamps), Some(anchor)) = (stamps, inputs.first()) else { return compute() };
        let Some((rel, name)) = self.split_path(anchor) else { return compute() };
        if let Some(value) =
            self.derived.get(rel, name, tag, &stamps).and_then(|bytes| postcard::from_bytes::<T>(&bytes).ok())
        {
            self.counters.hits.fetch_add(1, Ordering::Relaxed);
            return Ok(value);
        }
        let value = compute()?;
        self.counters.misses.fetch_add(1, Ordering::Relaxed);
        let now = now_ns();
        if stamps.iter().all(|s| now.saturating_sub(s.mtime_ns) > SETTLE_NS)
            && let Ok(bytes) = postcard::to_stdvec(&value)
        {
            self.derived.put(rel, name, Fact { tag: tag.to_owned(), key: stamps, value: bytes });
        }
        Ok(value)
    }

    /// Writes the derived values back if any were added; those of files that the index's listing
    /// of their folder no longer has are dropped.
    pub(super) fn save_derived(&self) -> io::Result<()> {
        let state = self.read();
        let gone = |rel: &str, name: &str| state.data.folders.get(rel).is_some_and(|f| !f.contains(name));
        self.derived.save(gone)
    }
}
