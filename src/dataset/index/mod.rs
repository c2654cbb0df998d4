//! The per-user dataset index: what is slow to recompute over 100,000 frames and fast to
//! invalidate — folder listings, PNG headers, label hashes and sidecar summaries — kept in one flat
//! file per dataset under the user's cache folder (`$XDG_CACHE_HOME/rgbt-label/index/`), never in
//! the dataset folder, which other users may read at the same time.
//!
//! It is never the source of truth. Deleting it changes nothing but speed; any read or decode
//! error, another program version or another root means an empty index, rebuilt as commands run.
//!
//! Validity:
//! - a folder's listing is reused while the folder's mtime is unchanged (adding, removing or
//!   renaming a file — every atomic save renames — changes it) and the listing was taken at least
//!   [`SETTLE_NS`] after that mtime, so a change within the file system's timestamp granularity
//!   cannot hide;
//! - a file's facts are keyed by its (length, mtime). In a folder whose listing is reused the
//!   facts are trusted without a stat; elsewhere each file is stat'ed and compared. Label hashes,
//!   which the review trail rests on, are always compared with a stat. Facts are recorded only for
//!   files whose mtime is settled. A tool that rewrites a file in place, with the folder's mtime
//!   unchanged, is seen by the hash check, by `info --check` (which ignores the index) and by the
//!   next decode.
//!
//! A [`Session`] loads the file, answers lookups from many threads and writes the file back
//! atomically when it is dropped, if anything changed; nothing stays in memory between sessions.

use std::collections::HashMap;
use std::fs;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{OnceLock, RwLock, RwLockReadGuard, RwLockWriteGuard};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::base::files;

/// The file layout's version; a file of another version is ignored and rewritten.
pub const INDEX_FORMAT: u32 = 4;

/// How long after its last change a folder's or file's mtime is trusted (nanoseconds): longer than
/// the coarsest timestamp granularity of the file systems a dataset lives on (FAT's 2 s).
pub const SETTLE_NS: i64 = 2_000_000_000;

/// Largest index file read (100,000 frames take about 40 MB).
const MAX_INDEX_FILE: u64 = 1 << 30;

/// Unused index files (datasets moved or deleted) are removed after this long.
const FORGET_AFTER: Duration = Duration::from_secs(90 * 24 * 3600);

/// Where index files go: set once per process by the CLI's `--no-index`, else from the environment.
static LOCATION: OnceLock<Option<PathBuf>> = OnceLock::new();

/// Turns the index off for this process (the CLI's `--no-index`). Returns false when the location
/// was already fixed by an earlier use.
pub fn disable() -> bool {
    LOCATION.set(None).is_ok()
}

/// The folder index files go in, or `None` when the index is off: `RGBT_LABEL_INDEX=off` turns it
/// off, `RGBT_LABEL_INDEX_DIR` moves it, else `$XDG_CACHE_HOME/rgbt-label/index`,
/// `~/.cache/rgbt-label/index` or `%LOCALAPPDATA%\rgbt-label\index`. Unit tests of this crate run
/// without one unless they make their own.
pub fn location() -> Option<PathBuf> {
    LOCATION.get_or_init(default_location).clone()
}

fn default_location() -> Option<PathBuf> {
    let env = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty()).map(PathBuf::from);
    if std::env::var("RGBT_LABEL_INDEX").is_ok_and(|v| matches!(v.as_str(), "off" | "0" | "false" | "no")) {
        return None;
    }
    if let Some(dir) = env("RGBT_LABEL_INDEX_DIR") {
        return Some(dir);
    }
    if cfg!(test) {
        return None;
    }
    let cache =
        env("XDG_CACHE_HOME").or_else(|| env("LOCALAPPDATA")).or_else(|| env("HOME").map(|h| h.join(".cache")))?;
    Some(cache.join("rgbt-label").join("index"))
}

/// The index file of the dataset at `root` inside `dir`: named by the SHA-256 of the root's
/// canonical path, so two spellings of one folder share it.
pub fn file_for(dir: &Path, root: &Path) -> PathBuf {
    let canonical = root.canonicalize().unwrap_or_else(|_| root.to_owned());
    let digest = Sha256::digest(canonical.to_string_lossy().as_bytes());
    let hex: String = digest.iter().take(16).map(|b| format!("{b:02x}")).collect();
    dir.join(format!("{hex}.idx"))
}

/// A file's identity for the index: its length and modification time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Stamp {
    /// Length in bytes.
    pub len: u64,
    /// Modification time, nanoseconds since 1970.
    pub mtime_ns: i64,
}

impl Stamp {
    /// The stamp of a file's metadata (`None` where the platform gives no mtime).
    pub fn of(meta: &fs::Metadata) -> Option<Self> {
        Some(Self { len: meta.len(), mtime_ns: mtime_ns(meta)? })
    }
}

fn mtime_ns(meta: &fs::Metadata) -> Option<i64> {
    let t = meta.modified().ok()?;
    let d = t.duration_since(UNIX_EPOCH).ok()?;
    i64::try_from(d.as_nanos()).ok()
}

fn now_ns() -> i64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
}

/// A PNG's header as `info` checks it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PngFacts {
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// Colour type, as [`color_code`] numbers it.
    pub color: u8,
}

/// `image`'s colour types as stored in the index (new variants get new numbers).
pub fn color_code(color: image::ColorType) -> Option<u8> {
    use image::ColorType as C;
    Some(match color {
        C::L8 => 0,
        C::La8 => 1,
        C::Rgb8 => 2,
        C::Rgba8 => 3,
        C::L16 => 4,
        C::La16 => 5,
        C::Rgb16 => 6,
        C::Rgba16 => 7,
        C::Rgb32F => 8,
        C::Rgba32F => 9,
        _ => return None,
    })
}

/// The inverse of [`color_code`].
pub fn color_of(code: u8) -> Option<image::ColorType> {
    use image::ColorType as C;
    Some(match code {
        0 => C::L8,
        1 => C::La8,
        2 => C::Rgb8,
        3 => C::Rgba8,
        4 => C::L16,
        5 => C::La16,
        6 => C::Rgb16,
        7 => C::Rgba16,
        8 => C::Rgb32F,
        9 => C::Rgba32F,
        _ => return None,
    })
}

#[derive(Debug, Default, Serialize, Deserialize)]
struct IndexData {
    format: u32,
    program: String,
    root: String,
    /// Folder paths relative to the root, with the platform's separators.
    folders: HashMap<String, FolderRecord>,
}

impl IndexData {
    fn empty(root: &str) -> Self {
        Self {
            format: INDEX_FORMAT,
            program: env!("CARGO_PKG_VERSION").to_owned(),
            root: root.to_owned(),
            ..Default::default()
        }
    }

    /// Whether the data can be used for `root`: same layout and program, and no name that would
    /// make a path outside its folder.
    fn usable_for(&self, root: &str) -> bool {
        let plain = |n: &str| !n.is_empty() && n != "." && n != ".." && !n.contains(['/', '\\', '\0']);
        self.format == INDEX_FORMAT
            && self.program == env!("CARGO_PKG_VERSION")
            && self.root == root
            && self
                .folders
                .iter()
                .all(|(rel, f)| (rel.is_empty() || rel.split(['/', '\\']).all(plain)) && f.names_are_plain())
    }
}

/// Which fact a lookup wants.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Want {
    Png,
    Sha256,
    Summary,
}

/// Where a fact came from (counted for tests and the bench's report).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    /// Folders whose listing was reused.
    pub listings_reused: usize,
    /// Folders read again.
    pub listings_read: usize,
    /// Facts answered from the index.
    pub hits: usize,
    /// Facts computed from the files.
    pub misses: usize,
}

#[derive(Default)]
struct State {
    data: IndexData,
    dirty: bool,
}

#[derive(Default)]
struct Counters {
    listings_reused: AtomicUsize,
    listings_read: AtomicUsize,
    hits: AtomicUsize,
    misses: AtomicUsize,
}

/// One use of a dataset's index: loaded when made, written back (atomically, only if something
/// changed) when dropped. Lookups take `&self` and may run on many threads.
pub struct Session {
    file: PathBuf,
    root: PathBuf,
    // Lookups read concurrently; listings and new facts write.
    state: RwLock<State>,
    /// Values derived from several files, in their own file, loaded at the first lookup: opening a
    /// dataset, `info` and `status` never read them.
    derived: derived::Store,
    counters: Counters,
}

impl Session {
    /// The session for the dataset at `root` with its index file in `dir`. A missing, damaged or
    /// foreign file gives an empty index.
    pub fn open(dir: &Path, root: &Path) -> Self {
        let file = file_for(dir, root);
        // The canonical root: two spellings of one folder share the file without rewriting it.
        let root_text = root.canonicalize().unwrap_or_else(|_| root.to_owned()).to_string_lossy().into_owned();
        let data = files::read_bounded(&file, MAX_INDEX_FILE)
            .ok()
            .and_then(|bytes| decode_checked::<IndexData>(&bytes))
            .filter(|d| d.usable_for(&root_text))
            .unwrap_or_else(|| IndexData::empty(&root_text));
        Self {
            derived: derived::Store::new(derived::file_beside(&file), root_text),
            file,
            root: root.to_owned(),
            state: RwLock::new(State { data, dirty: false }),
            counters: Counters::default(),
        }
    }

    /// The session for `root` at the configured [`location`], or `None` when the index is off.
    pub fn for_root(root: &Path) -> Option<Self> {
        location().map(|dir| Self::open(&dir, root))
    }

    /// The index file this session reads and writes.
    pub fn file(&self) -> &Path {
        &self.file
    }

    /// Where this session's answers came from so far.
    pub fn counts(&self) -> Counts {
        let c = &self.counters;
        Counts {
            listings_reused: c.listings_reused.load(Ordering::Relaxed),
            listings_read: c.listings_read.load(Ordering::Relaxed),
            hits: c.hits.load(Ordering::Relaxed),
            misses: c.misses.load(Ordering::Relaxed),
        }
    }

    fn read(&self) -> RwLockReadGuard<'_, State> {
        // A panic in another lookup leaves plain data behind; the index is a cache either way.
        self.state.read().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn write(&self) -> RwLockWriteGuard<'_, State> {
        self.state.write().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// `dir` relative to the root, as text (the paths a dataset makes are `root.join(...)`, so a
    /// prefix of the text; compared as text because `Path`'s component parsing was a fifth of a
    /// warm `info`).
    fn rel<'p>(&self, dir: &'p Path) -> Option<&'p str> {
        let rest = dir.to_str()?.strip_prefix(self.root.to_str()?)?;
        let root_ends_in_separator = self.root.to_str()?.ends_with(std::path::is_separator);
        if !rest.is_empty() && !root_ends_in_separator && !rest.starts_with(std::path::is_separator) {
            return None;
        }
        Some(rest.trim_start_matches(std::path::is_separator))
    }

    /// `(folder relative to the root, file name)` of a file under the root.
    fn split_path<'p>(&self, path: &'p Path) -> Option<(&'p str, &'p str)> {
        let text = path.to_str()?;
        let cut = text.rfind(std::path::is_separator)?;
        let name = &text[cut + 1..];
        let dir = Path::new(&text[..cut]);
        let rel = self.rel(dir)?;
        (!name.is_empty()).then_some((rel, name))
    }

    /// The names in folder `dir` (every entry, dot files included), `Ok(None)` when it does not
    /// exist; an error when it is not a folder or cannot be read. The listing is reused while the
    /// folder's mtime is unchanged; this also marks the folder's files as trusted for this session.
    pub fn list(&self, dir: &Path) -> io::Result<Option<Vec<String>>> {
        self.with_names(dir, |names| names.map(str::to_owned).collect())
    }

    /// Whether any name in folder `dir` passes `test` ([`Session::list`] without copying names).
    pub fn any_name(&self, dir: &Path, test: impl Fn(&str) -> bool) -> io::Result<Option<bool>> {
        self.with_names(dir, |names| {
            for name in names {
                if test(name) {
                    return true;
                }
            }
            false
        })
    }

    /// Brings the index's record of folder `dir` up to date (as [`Session::list`] does).
    pub fn refresh(&self, dir: &Path) -> io::Result<()> {
        self.with_names(dir, |_| ()).map(|_| ())
    }

    fn with_names<R>(
        &self,
        dir: &Path,
        use_names: impl FnOnce(&mut dyn Iterator<Item = &str>) -> R,
    ) -> io::Result<Option<R>> {
        let meta = match fs::metadata(dir) {
            Ok(m) => m,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(e),
        };
        if !meta.is_dir() {
            return Err(io::Error::new(io::ErrorKind::NotADirectory, "not a folder"));
        }
        let (Some(rel), Some(mtime)) = (self.rel(dir), mtime_ns(&meta)) else {
            let names = read_names(dir)?;
            return Ok(Some(use_names(&mut names.iter().map(String::as_str))));
        };
        let mut state = self.write();
        let reuse = state
            .data
            .folders
            .get_mut(rel)
            .filter(|r| r.mtime_ns == mtime && r.listed_ns.saturating_sub(mtime) > SETTLE_NS)
            .map(|r| r.trusted = true)
            .is_some();
        if reuse {
            self.counters.listings_reused.fetch_add(1, Ordering::Relaxed);
        } else {
            drop(state);
            let listed_ns = now_ns();
            let mut names = read_names(dir)?;
            names.sort_unstable();
            names.dedup();
            state = self.write();
            let old = state.data.folders.remove(rel);
            let Some(record) = FolderRecord::from_listing(mtime, listed_ns, &names, old) else {
                return Ok(Some(use_names(&mut names.iter().map(String::as_str))));
            };
            state.data.folders.insert(rel.to_owned(), record);
            self.counters.listings_read.fetch_add(1, Ordering::Relaxed);
            state.dirty = true;
        }
        let record = &state.data.folders[rel];
        Ok(Some(use_names(&mut record.names())))
    }

    /// A recorded fact of `path`: without a stat in a trusted folder (unless `always_stat`), else
    /// when the file's stamp matches. Returns the fact or the stamp to record a computed one under.
    fn lookup(&self, path: &Path, want: Want, always_stat: bool) -> Lookup {
        let Some((rel, name)) = self.split_path(path) else { return Lookup::Uncached };
        let (recorded, trusted) = {
            let mut state = self.read();
            if state.data.folders.get(rel).is_some_and(|f| f.facts().is_none()) {
                // The folder's facts are decoded at its first fact lookup.
                drop(state);
                if let Some(folder) = self.write().data.folders.get_mut(rel) {
                    folder.facts_mut();
                }
                state = self.read();
            }
            let folder = state.data.folders.get(rel);
            let record = folder.and_then(|f| f.facts()?.get(f.position(name)?));
            let fact = record.and_then(|r| fact_of(r, want));
            (fact.map(|f| (f, record.and_then(|r| r.stamp))), folder.is_some_and(|f| f.trusted))
        };
        if let Some((fact, _)) = &recorded
            && trusted
            && !always_stat
        {
            self.counters.hits.fetch_add(1, Ordering::Relaxed);
            return Lookup::Hit(fact.clone());
        }
        let Some((fact, recorded_stamp)) = recorded else {
            // Nothing to compare with: the caller stats (or reads) the file itself.
            return Lookup::Miss(None);
        };
        let Ok(meta) = fs::metadata(path) else { return Lookup::Uncached };
        let stamp_now = Stamp::of(&meta);
        if recorded_stamp.is_some() && recorded_stamp == stamp_now {
            self.counters.hits.fetch_add(1, Ordering::Relaxed);
            return Lookup::Hit(fact);
        }
        match stamp_now {
            Some(s) => Lookup::Miss(Some(s)),
            None => Lookup::Uncached,
        }
    }

    /// Records a fact computed from the file that had `stamp` (before it was read), if that
    /// stamp is settled.
    fn record(&self, path: &Path, stamp: Stamp, fact: Fact) {
        let Some((rel, name)) = self.split_path(path) else { return };
        self.counters.misses.fetch_add(1, Ordering::Relaxed);
        if now_ns().saturating_sub(stamp.mtime_ns) <= SETTLE_NS {
            return;
        }
        let mut state = self.write();
        let Some(folder) = state.data.folders.get_mut(rel) else { return };
        let Some(i) = folder.position(name) else { return };
        let Some(file) = folder.facts_mut().get_mut(i) else { return };
        if file.stamp != Some(stamp) {
            // Facts of another version of the file are dropped.
            *file = FileFacts { stamp: Some(stamp), ..Default::default() };
        }
        match fact {
            Fact::Png(p) => file.png = Some(p),
            Fact::Sha256(h) => file.extra.get_or_insert_default().sha256 = Some(h),
            Fact::Summary(s) => file.extra.get_or_insert_default().summary = Some(s),
        }
        state.dirty = true;
    }

    /// A PNG's header, from the index or by `read` (which also returns the file's metadata, taken
    /// from the open file before reading). `always_stat` compares the file's stamp even in an
    /// unchanged folder (labels: the files other tools rewrite in place). Errors are not recorded.
    pub fn png_header<E>(
        &self,
        path: &Path,
        always_stat: bool,
        read: impl FnOnce(&Path) -> Result<(PngFacts, Option<fs::Metadata>), E>,
    ) -> Result<PngFacts, E> {
        match self.lookup(path, Want::Png, always_stat) {
            Lookup::Hit(Fact::Png(p)) => Ok(p),
            _ => {
                let (facts, meta) = read(path)?;
                if let Some(stamp) = meta.as_ref().and_then(Stamp::of) {
                    self.record(path, stamp, Fact::Png(facts));
                }
                Ok(facts)
            }
        }
    }

    /// SHA-256 of a file's bytes, from the index (always checked by a stat) or by `compute`
    /// (`Ok(None)`: the file does not exist).
    pub fn sha256(
        &self,
        path: &Path,
        compute: impl FnOnce(&Path) -> io::Result<Option<[u8; 32]>>,
    ) -> io::Result<Option<[u8; 32]>> {
        let unwrap = |f| if let Fact::Sha256(h) = f { Some(h) } else { None };
        self.cached(path, Want::Sha256, true, compute, Fact::Sha256, unwrap)
    }

    /// A summary another module computes from a small file (a sidecar's workflow digest), from the
    /// index or by `compute`; `Ok(None)` from `compute` records nothing.
    pub fn summary<E>(
        &self,
        path: &Path,
        compute: impl FnOnce(&Path) -> Result<Option<Vec<u8>>, E>,
    ) -> Result<Option<Vec<u8>>, E> {
        let unwrap = |f| if let Fact::Summary(s) = f { Some(s) } else { None };
        self.cached(path, Want::Summary, false, compute, Fact::Summary, unwrap)
    }

    /// A fact from the index, or computed (with the file's stamp taken before) and recorded.
    fn cached<T: Clone, E>(
        &self,
        path: &Path,
        want: Want,
        always_stat: bool,
        compute: impl FnOnce(&Path) -> Result<Option<T>, E>,
        wrap: fn(T) -> Fact,
        unwrap: impl Fn(Fact) -> Option<T>,
    ) -> Result<Option<T>, E> {
        let stamp = match self.lookup(path, want, always_stat) {
            Lookup::Hit(fact) => match unwrap(fact) {
                Some(value) => return Ok(Some(value)),
                None => return compute(path),
            },
            Lookup::Miss(stamp) => stamp.or_else(|| fs::metadata(path).ok().as_ref().and_then(Stamp::of)),
            Lookup::Uncached => None,
        };
        let value = compute(path)?;
        if let (Some(stamp), Some(v)) = (stamp, &value) {
            self.record(path, stamp, wrap(v.clone()));
        }
        Ok(value)
    }

    /// Writes the index back if anything changed (atomically; a failure leaves the old file).
    pub fn save(&self) -> io::Result<()> {
        self.save_derived()?;
        let mut state = self.write();
        if !state.dirty {
            return Ok(());
        }
        if let Some(dir) = self.file.parent() {
            fs::create_dir_all(dir)?;
            forget_unused(dir);
        }
        write_checked(&self.file, &state.data)?;
        state.dirty = false;
        Ok(())
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        // A cache: a failed write costs only time next run.
        let saved = self.save();
        if std::env::var_os("RGBT_LABEL_INDEX_DEBUG").is_some() {
            eprintln!("index {}: {:?}, saved: {saved:?}", self.file.display(), self.counts());
        }
        // The session's records are freed here (tens of MB for 100,000 frames); glibc keeps freed
        // memory in its per-thread arenas, where the GUI would hold it for the whole session.
        let state = std::mem::take(&mut *self.write());
        drop(state);
        self.derived.clear();
        #[cfg(all(target_os = "linux", target_env = "gnu"))]
        // SAFETY: malloc_trim only returns free memory to the OS; it has no preconditions.
        unsafe {
            libc::malloc_trim(0);
        }
    }
}

enum Lookup {
    Hit(Fact),
    /// Not recorded, or recorded for another stamp (the file's current one, when it was stat'ed).
    Miss(Option<Stamp>),
    Uncached,
}

#[derive(Clone)]
enum Fact {
    Png(PngFacts),
    Sha256([u8; 32]),
    Summary(Vec<u8>),
}

fn fact_of(record: &FileFacts, want: Want) -> Option<Fact> {
    match want {
        Want::Png => record.png.map(Fact::Png),
        Want::Sha256 => record.extra.as_ref()?.sha256.map(Fact::Sha256),
        Want::Summary => record.extra.as_ref()?.summary.clone().map(Fact::Summary),
    }
}

/// Postcard bytes followed by their CRC-32 (little-endian): a damaged file (a bit flipped on disk,
/// a cut write of another tool) must read as no index, not as other facts.
#[cfg(test)]
fn encode_checked<T: Serialize>(value: &T) -> io::Result<Vec<u8>> {
    let mut bytes = postcard::to_stdvec(value).map_err(io::Error::other)?;
    let crc = crc32fast::hash(&bytes);
    bytes.extend_from_slice(&crc.to_le_bytes());
    Ok(bytes)
}

/// Writes `value` as [`encode_checked`] lays it out, atomically, streaming: the 40 MB of a
/// 100,000-frame index are never held twice.
fn write_checked<T: Serialize>(path: &Path, value: &T) -> io::Result<()> {
    /// Passes bytes on and checksums them.
    struct Checksummed<W> {
        inner: W,
        crc: crc32fast::Hasher,
    }
    impl<W: io::Write> io::Write for Checksummed<W> {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            let n = self.inner.write(buf)?;
            self.crc.update(&buf[..n]);
            Ok(n)
        }
        fn flush(&mut self) -> io::Result<()> {
            self.inner.flush()
        }
    }
    if let Some(dir) = path.parent() {
        fs::create_dir_all(dir)?;
    }
    crate::base::raster::write_file_atomic_with(path, |out| {
        let writer = Checksummed { inner: &mut *out, crc: crc32fast::Hasher::new() };
        let writer = postcard::to_io(value, writer).map_err(io::Error::other)?;
        let crc = writer.crc.finalize();
        io::Write::write_all(out, &crc.to_le_bytes())
    })
}

/// The value [`encode_checked`] wrote, `None` when the checksum or the decoding fails.
fn decode_checked<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Option<T> {
    let (payload, crc) = bytes.split_at_checked(bytes.len().checked_sub(4)?)?;
    let crc = u32::from_le_bytes(crc.try_into().ok()?);
    (crc32fast::hash(payload) == crc).then(|| postcard::from_bytes(payload).ok()).flatten()
}

fn read_names(dir: &Path) -> io::Result<Vec<String>> {
    let mut names = Vec::new();
    for entry in fs::read_dir(dir)? {
        // Names that are not UTF-8 are no frame's; they are left out as before.
        if let Ok(name) = entry?.file_name().into_string() {
            names.push(name);
        }
    }
    Ok(names)
}

/// Removes index files nobody has written for [`FORGET_AFTER`] (their datasets moved or went).
fn forget_unused(dir: &Path) {
    let Ok(entries) = fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let old = e.metadata().ok().and_then(|m| m.modified().ok()).and_then(|t| t.elapsed().ok());
        let name = e.file_name().to_string_lossy().into_owned();
        let ours = name.ends_with(".idx") || name.ends_with(derived::EXTENSION);
        if ours && old.is_some_and(|age| age > FORGET_AFTER) {
            let _ = fs::remove_file(e.path());
        }
    }
}

mod derived;
mod folder;

use folder::{FileFacts, FolderRecord};
#[cfg(test)]
mod tests;
