//! One folder's record in the index: its names as one text with offsets, and the facts of its
//! files as one encoded blob, decoded at the first fact lookup in that folder. Opening a dataset
//! needs the names only; `status` needs the facts of `labels/` and `review/` only. A record per
//! file (a `String` each, in a `Vec` grown by doubling) made each session's decode of 100,000
//! frames 103 MB over a million allocations; this is a few allocations per folder.

use std::collections::HashMap;
use std::sync::OnceLock;

use serde::{Deserialize, Serialize};

use super::{PngFacts, Stamp};

/// Ends every name in a folder's text: no file name contains it.
const END: char = '/';

/// What the index knows of one file besides its name.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(super) struct FileFacts {
    /// The (length, mtime) the facts below were computed at.
    pub(super) stamp: Option<Stamp>,
    pub(super) png: Option<PngFacts>,
    // Boxed: most files are images without either.
    pub(super) extra: Option<Box<Extra>>,
}

/// Facts only some files have.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(super) struct Extra {
    pub(super) sha256: Option<[u8; 32]>,
    pub(super) summary: Option<Vec<u8>>,
}

/// A folder as the index file stores it.
#[derive(Serialize, Deserialize)]
struct Stored<'a> {
    mtime_ns: i64,
    listed_ns: i64,
    /// The sorted names, each followed by [`END`].
    #[serde(borrow)]
    names: std::borrow::Cow<'a, str>,
    /// Each file's [`FileFacts`], in the names' order, postcard after postcard.
    #[serde(with = "serde_bytes", borrow)]
    facts: std::borrow::Cow<'a, [u8]>,
}

/// A folder's listing and what is known of its files.
#[derive(Debug, Default)]
pub(super) struct FolderRecord {
    /// The folder's mtime when it was listed.
    pub(super) mtime_ns: i64,
    /// When it was listed.
    pub(super) listed_ns: i64,
    /// The sorted names, each followed by [`END`].
    text: String,
    /// Where each name starts in `text`, and one past the end.
    starts: Vec<u32>,
    /// The facts as read from the index file, until they are decoded into `facts`.
    encoded: Vec<u8>,
    /// One per name, once decoded (or made for a new listing).
    facts: Option<Vec<FileFacts>>,
    /// Validated in this session with the listing reused: its files need no stat.
    pub(super) trusted: bool,
    /// Name hash -> position, built at the first lookup (a binary search over 100,000 names sharing
    /// long prefixes is mostly string comparisons).
    by_hash: OnceLock<HashMap<u64, u32>>,
}

impl FolderRecord {
    /// A new listing of sorted, distinct `names`, keeping the facts `old` had for the names still
    /// there (they are checked by stat before use). `None` when the names do not fit the record's
    /// 32-bit offsets (over 4 GiB of names).
    pub(super) fn from_listing(
        mtime_ns: i64,
        listed_ns: i64,
        names: &[String],
        old: Option<FolderRecord>,
    ) -> Option<Self> {
        let total: usize = names.iter().map(|n| n.len() + 1).sum();
        u32::try_from(total).ok()?;
        let mut text = String::with_capacity(total);
        let mut starts = Vec::with_capacity(names.len() + 1);
        for name in names {
            starts.push(text.len() as u32);
            text.push_str(name);
            text.push(END);
        }
        starts.push(text.len() as u32);
        let mut facts = vec![FileFacts::default(); names.len()];
        if let Some(mut old) = old {
            let old_facts = old.take_facts();
            // Both sorted: walk them together.
            let mut j = 0;
            for (i, name) in names.iter().enumerate() {
                while j < old.len() && old.name(j) < name.as_str() {
                    j += 1;
                }
                if j < old.len() && old.name(j) == name {
                    facts[i] = old_facts.get(j).cloned().unwrap_or_default();
                }
            }
        }
        Some(Self { mtime_ns, listed_ns, text, starts, encoded: Vec::new(), facts: Some(facts), ..Default::default() })
    }

    /// How many names the folder has.
    pub(super) fn len(&self) -> usize {
        self.starts.len().saturating_sub(1)
    }

    /// The name at position `i` (`i < len()`).
    fn name(&self, i: usize) -> &str {
        let (start, end) = (self.starts[i] as usize, self.starts[i + 1] as usize);
        &self.text[start..end - 1]
    }

    /// The names, sorted.
    pub(super) fn names(&self) -> impl Iterator<Item = &str> {
        (0..self.len()).map(|i| self.name(i))
    }

    /// Whether the folder has a file called `name`.
    pub(super) fn contains(&self, name: &str) -> bool {
        self.position(name).is_some()
    }

    /// The position of `name`.
    pub(super) fn position(&self, name: &str) -> Option<usize> {
        let by_hash =
            self.by_hash.get_or_init(|| self.names().enumerate().map(|(i, n)| (name_hash(n), i as u32)).collect());
        if let Some(&i) = by_hash.get(&name_hash(name))
            && self.name(i as usize) == name
        {
            return Some(i as usize);
        }
        // A hash shared by two names.
        self.binary_search(name)
    }

    fn binary_search(&self, name: &str) -> Option<usize> {
        let (mut lo, mut hi) = (0, self.len());
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            match self.name(mid).cmp(name) {
                std::cmp::Ordering::Less => lo = mid + 1,
                std::cmp::Ordering::Greater => hi = mid,
                std::cmp::Ordering::Equal => return Some(mid),
            }
        }
        None
    }

    /// The facts of every file, `None` until they are decoded ([`FolderRecord::facts_mut`]).
    pub(super) fn facts(&self) -> Option<&[FileFacts]> {
        self.facts.as_deref()
    }

    /// The facts of every file, decoded now if they were not. A blob that does not decode into
    /// one record per name gives no facts (the index is a cache).
    pub(super) fn facts_mut(&mut self) -> &mut Vec<FileFacts> {
        let (encoded, n) = (&mut self.encoded, self.starts.len().saturating_sub(1));
        self.facts.get_or_insert_with(|| {
            let facts = decode_facts(encoded, n).unwrap_or_else(|| vec![FileFacts::default(); n]);
            *encoded = Vec::new();
            facts
        })
    }

    fn take_facts(&mut self) -> Vec<FileFacts> {
        std::mem::take(self.facts_mut())
    }

    /// Whether every name is a plain file name (none would make a path outside the folder).
    pub(super) fn names_are_plain(&self) -> bool {
        self.names().all(|n| !n.is_empty() && n != "." && n != ".." && !n.contains(['\\', '\0']))
    }
}

fn decode_facts(mut bytes: &[u8], n: usize) -> Option<Vec<FileFacts>> {
    // Each record takes at least 3 bytes: a count larger than that allows is a damaged blob.
    if n.saturating_mul(3) > bytes.len() {
        return None;
    }
    let mut facts = Vec::with_capacity(n);
    for _ in 0..n {
        let (f, rest) = postcard::take_from_bytes::<FileFacts>(bytes).ok()?;
        facts.push(f);
        bytes = rest;
    }
    bytes.is_empty().then_some(facts)
}

impl Serialize for FolderRecord {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let facts = match &self.facts {
            None => std::borrow::Cow::Borrowed(self.encoded.as_slice()),
            Some(facts) => {
                let mut out = Vec::with_capacity(facts.len() * 8);
                for f in facts {
                    out = postcard::to_extend(f, out).map_err(serde::ser::Error::custom)?;
                }
                std::borrow::Cow::Owned(out)
            }
        };
        let stored = Stored {
            mtime_ns: self.mtime_ns,
            listed_ns: self.listed_ns,
            names: std::borrow::Cow::Borrowed(&self.text),
            facts,
        };
        stored.serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for FolderRecord {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let stored = Stored::deserialize(deserializer)?;
        let text = stored.names.into_owned();
        if !(text.is_empty() || text.ends_with(END)) || u32::try_from(text.len()).is_err() {
            return Err(serde::de::Error::custom("a folder's names do not end in the separator"));
        }
        let mut starts = vec![0];
        starts.extend(text.match_indices(END).map(|(i, _)| i as u32 + 1));
        let record = Self {
            mtime_ns: stored.mtime_ns,
            listed_ns: stored.listed_ns,
            text,
            starts,
            encoded: stored.facts.into_owned(),
            ..Default::default()
        };
        // Sorted and distinct, as lookups by binary search need.
        if !record.names().zip(record.names().skip(1)).all(|(a, b)| a < b) {
            return Err(serde::de::Error::custom("a folder's names are not sorted"));
        }
        Ok(record)
    }
}

fn name_hash(name: &str) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    name.hash(&mut h);
    h.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(list: &[&str]) -> Vec<String> {
        list.iter().map(|s| (*s).to_owned()).collect()
    }

    #[test]
    fn a_new_listing_keeps_the_facts_of_the_names_still_there() {
        let mut old = FolderRecord::from_listing(1, 2, &names(&["a.png", "b.png", "c.png"]), None).unwrap();
        for (i, f) in old.facts_mut().iter_mut().enumerate() {
            f.png = Some(PngFacts { width: i as u32 + 1, height: 1, color: 0 });
        }
        let new = FolderRecord::from_listing(3, 4, &names(&["a.png", "bb.png", "c.png", "d.png"]), Some(old)).unwrap();
        let widths: Vec<_> = new.facts().unwrap().iter().map(|f| f.png.map(|p| p.width)).collect();
        assert_eq!(widths, [Some(1), None, Some(3), None]);
        assert_eq!(new.names().collect::<Vec<_>>(), ["a.png", "bb.png", "c.png", "d.png"]);
        assert_eq!(new.position("c.png"), Some(2));
        assert_eq!(new.position("b.png"), None);
        assert!(!new.contains("e.png"));
    }

    #[test]
    fn facts_round_trip_encoded_and_decode_only_when_asked() {
        let mut rec = FolderRecord::from_listing(5, 6, &names(&["x", "y"]), None).unwrap();
        rec.facts_mut()[1].extra = Some(Box::new(Extra { sha256: Some([7; 32]), summary: Some(vec![1, 2]) }));
        let bytes = postcard::to_stdvec(&rec).unwrap();
        let mut back: FolderRecord = postcard::from_bytes(&bytes).unwrap();
        assert!(back.facts().is_none(), "read undecoded");
        // Saved again without decoding: the same bytes.
        assert_eq!(postcard::to_stdvec(&back).unwrap(), bytes);
        assert_eq!(back.facts_mut()[1].extra.as_ref().unwrap().sha256, Some([7; 32]));
        assert_eq!(back.facts_mut()[0], FileFacts::default());
        assert_eq!((back.mtime_ns, back.listed_ns, back.len()), (5, 6, 2));
    }

    #[test]
    fn unsorted_or_unterminated_names_and_short_blobs_are_refused() {
        let bad = |names: &str, facts: &[u8]| {
            let stored = Stored { mtime_ns: 0, listed_ns: 0, names: names.into(), facts: facts.into() };
            postcard::from_bytes::<FolderRecord>(&postcard::to_stdvec(&stored).unwrap())
        };
        assert!(bad("b/a/", &[]).is_err());
        assert!(bad("a/a/", &[]).is_err());
        assert!(bad("a/b", &[]).is_err());
        // A blob with too few records decodes to no facts, not to a panic.
        let mut rec = bad("a/b/", &[0]).unwrap();
        assert_eq!(rec.facts_mut().len(), 2);
        assert!(rec.facts_mut().iter().all(|f| *f == FileFacts::default()));
        assert!(bad("", &[]).unwrap().names().next().is_none());
    }
}
