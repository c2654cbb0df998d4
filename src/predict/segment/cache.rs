//! Embeddings kept between clicks and frames: least recently used first out, bounded in bytes
//! (a SAM embedding is 4 MiB), keyed by what the embedding was computed from.

use std::collections::VecDeque;
use std::sync::Arc;

use super::Embedding;

/// The default bound: 16 SAM embeddings.
pub const DEFAULT_BYTES: usize = 64 << 20;

/// A bounded LRU of embeddings.
#[derive(Debug)]
pub struct EmbeddingCache<K> {
    entries: VecDeque<(K, Arc<Embedding>)>,
    limit: usize,
}

impl<K: PartialEq + Clone> EmbeddingCache<K> {
    /// An empty cache holding at most `limit` bytes (at least one entry is always kept).
    pub fn new(limit: usize) -> Self {
        Self { entries: VecDeque::new(), limit }
    }

    /// The embedding for `key`, marked as just used.
    pub fn get(&mut self, key: &K) -> Option<Arc<Embedding>> {
        let i = self.entries.iter().position(|(k, _)| k == key)?;
        let entry = self.entries.remove(i)?;
        let value = entry.1.clone();
        self.entries.push_back(entry);
        Some(value)
    }

    /// True when `key` is held (without marking it used).
    pub fn contains(&self, key: &K) -> bool {
        self.entries.iter().any(|(k, _)| k == key)
    }

    /// Stores an embedding, dropping the least recently used ones beyond the bound.
    pub fn insert(&mut self, key: K, value: Arc<Embedding>) {
        self.entries.retain(|(k, _)| *k != key);
        self.entries.push_back((key, value));
        while self.entries.len() > 1 && self.bytes() > self.limit {
            self.entries.pop_front();
        }
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.entries.iter().map(|(_, e)| e.bytes()).sum()
    }

    /// Entries held.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True when nothing is held.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Drops everything (the model changed).
    pub fn clear(&mut self) {
        self.entries.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn embedding(n: usize) -> Arc<Embedding> {
        Arc::new(Embedding { values: vec![0.0; n], frame: (1, 1), resized: (1, 1) })
    }

    #[test]
    fn the_least_recently_used_goes_first_and_the_bound_holds() {
        let mut cache = EmbeddingCache::new(3 * 400);
        for k in 0..3 {
            cache.insert(k, embedding(100));
        }
        assert!(cache.get(&0).is_some());
        cache.insert(3, embedding(100));
        assert!(cache.contains(&0) && !cache.contains(&1) && cache.contains(&3));
        assert_eq!(cache.len(), 3);
        assert!(cache.bytes() <= 1200);
        // One entry larger than the bound is still kept alone.
        cache.insert(9, embedding(1000));
        assert_eq!(cache.len(), 1);
    }
}
