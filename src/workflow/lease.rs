//! Edit leases: a small JSON file per frame (`<split>/review/<name>.lock`) that says who is editing it
//! until when. Created with `create_new`, so of two processes racing for a frame exactly one wins.
//! Taking over an expired lease happens under a guard file (`<name>.lock.takeover`, also
//! `create_new`), so of several processes taking over at once exactly one replaces it. A lease
//! whose process is gone (same host, dead pid) or whose file is not a lease at all is stale: it is
//! replaced without asking, even by its owner.

use std::fs::{self, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

/// How long a lease lasts unless renewed.
pub const LEASE_DURATION: Duration = Duration::from_secs(10 * 60);

/// The content of a lease file.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Lease {
    /// Who holds it.
    pub user: String,
    /// On which machine.
    pub host: String,
    /// Which process.
    pub pid: u32,
    /// Expiry, seconds since the Unix epoch.
    pub expires_unix: u64,
    /// When that process started (clock ticks after boot; 0 = not recorded, as in older files),
    /// so that a pid reused by another process does not keep a dead holder's lease alive.
    #[serde(default)]
    pub started: u64,
}

impl Lease {
    /// A lease for this process, expiring `LEASE_DURATION` from now.
    pub fn mine(user: &str) -> Self {
        Self {
            user: user.to_owned(),
            host: host_name(),
            pid: std::process::id(),
            expires_unix: now_unix() + LEASE_DURATION.as_secs(),
            started: crate::base::files::process_start_time(std::process::id()).unwrap_or(0),
        }
    }

    /// True when it has expired.
    pub fn is_expired(&self) -> bool {
        self.expires_unix <= now_unix()
    }

    /// True when nobody can be holding it: the file was not a lease (empty, half-written,
    /// foreign), or its process ran on this host and is gone (killed mid-action, say).
    pub fn is_stale(&self) -> bool {
        *self == Lease::garbled()
            || (self.host == host_name()
                && self.pid != 0
                && !crate::base::files::process_alive_since(self.pid, self.started))
    }

    /// What a file that is not a lease reads as: the lease of nobody, long expired.
    fn garbled() -> Self {
        Lease { user: "?".into(), host: "?".into(), pid: 0, expires_unix: 0, started: 0 }
    }

    /// True when `user` on this machine holds it (any of their processes: a CLI `start` followed
    /// by the GUI is one person's work).
    pub fn is_held_by(&self, user: &str) -> bool {
        self.user == user && self.host == host_name()
    }

    /// Expiry as RFC 3339 UTC.
    pub fn expires_text(&self) -> String {
        expiry_text(self.expires_unix, now_unix(), &jiff::tz::TimeZone::system())
    }
}

/// `expires_unix` in the time zone `tz` with how far it is from `now_unix`: "14:32:05 CET (in 9 min)",
/// with the date when it is not today.
fn expiry_text(expires_unix: u64, now_unix: u64, tz: &jiff::tz::TimeZone) -> String {
    let Ok(when) =
        i64::try_from(expires_unix).map_err(|_| ()).and_then(|s| jiff::Timestamp::from_second(s).map_err(|_| ()))
    else {
        return "the far future (invalid expiry)".into();
    };
    let when = when.to_zoned_datetime(tz.clone());
    let today = i64::try_from(now_unix)
        .ok()
        .and_then(|s| jiff::Timestamp::from_second(s).ok())
        .map(|now| now.to_zoned_datetime(tz.clone()).date());
    let format = if today == Some(when.date()) { "%H:%M:%S %Z" } else { "%Y-%m-%d %H:%M:%S %Z" };
    let minutes = |secs: u64| secs.div_ceil(60);
    let relative = if expires_unix >= now_unix {
        format!("in {} min", minutes(expires_unix - now_unix))
    } else {
        format!("{} min ago", minutes(now_unix - expires_unix))
    };
    format!("{} ({relative})", when.strftime(format))
}

/// Outcome of trying to take a lease.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Acquire {
    /// This process holds the lease now.
    Acquired,
    /// Someone else holds a live lease.
    Held(Lease),
    /// Someone else's lease has expired; [`take_over`] may replace it after the user confirms.
    Expired(Lease),
}

/// Errors handling lease files.
#[derive(Debug, thiserror::Error)]
pub enum LeaseError {
    /// I/O failure.
    #[error("cannot access lease {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
}

/// A take-over guard older than this belongs to a process that died while taking over.
const STALE_GUARD: Duration = Duration::from_secs(30);

fn now_unix() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_secs())
}

/// This machine's name (for "locked by NAME on HOST").
pub fn host_name() -> String {
    std::env::var("HOSTNAME")
        .ok()
        .or_else(|| fs::read_to_string("/proc/sys/kernel/hostname").ok())
        .or_else(|| fs::read_to_string("/etc/hostname").ok())
        .map(|h| h.trim().to_owned())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "unknown-host".into())
}

/// The live lease of a frame held by someone other than `user` (not expired, not stale), if any:
/// what a batch writer (an import) must not write over.
pub fn held_by_other(path: &Path, user: &str) -> Result<Option<Lease>, LeaseError> {
    Ok(read(path)?.filter(|l| !l.is_expired() && !l.is_stale() && !l.is_held_by(user)))
}

fn read(path: &Path) -> Result<Option<Lease>, LeaseError> {
    match crate::base::files::read_bounded_text(path, crate::base::files::MAX_SMALL_FILE) {
        // A half-written or foreign file counts as an expired lease of nobody, so it can be taken over.
        Ok(text) => Ok(Some(serde_json::from_str(&text).unwrap_or_else(|_| Lease::garbled()))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(source) => Err(LeaseError::Io { path: path.to_owned(), source }),
    }
}

/// Creates the lease file with its content in one step, or returns false when one exists. The
/// content is written to a private file first and hard-linked into place (`link` fails when the
/// name exists), so no reader ever sees a lease half-written: an empty or garbled lease file is
/// then never a live one being written, and can be treated as stale.
fn create(path: &Path, lease: &Lease) -> Result<bool, LeaseError> {
    let io = |source| LeaseError::Io { path: path.to_owned(), source };
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    fs::create_dir_all(dir).map_err(io)?;
    let text = serde_json::to_string_pretty(lease).map_err(|e| io(std::io::Error::other(e)))?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    // Named like an atomic write's temp file, so a dataset sweep removes it after a kill.
    let private = dir.join(format!(".{name}.{}-{:08x}.tmp", std::process::id(), now_nanos() as u32));
    let written = OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&private)
        .and_then(|mut f| f.write_all(text.as_bytes()).and_then(|()| f.sync_all()));
    let linked = written.and_then(|()| fs::hard_link(&private, path));
    let _ = fs::remove_file(&private);
    match linked {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(false),
        // A file system without hard links (some network shares): create and write in place.
        Err(_) => match OpenOptions::new().write(true).create_new(true).open(path) {
            Ok(mut f) => {
                f.write_all(text.as_bytes()).and_then(|()| f.sync_all()).map_err(io)?;
                Ok(true)
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(false),
            Err(e) => Err(io(e)),
        },
    }
}

fn now_nanos() -> u128 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos())
}

/// Tries to take the lease at `path` for `user`. Renews it when this user on this machine holds
/// it; replaces a stale one (see [`Lease::is_stale`]) at once.
pub fn acquire(path: &Path, user: &str) -> Result<Acquire, LeaseError> {
    match acquire_once(path, user)? {
        Acquire::Expired(l) | Acquire::Held(l) if l.is_stale() => take_over(path, user),
        other => Ok(other),
    }
}

fn acquire_once(path: &Path, user: &str) -> Result<Acquire, LeaseError> {
    let mine = Lease::mine(user);
    if create(path, &mine)? {
        return Ok(Acquire::Acquired);
    }
    match read(path)? {
        // Released between our create and read: try once more.
        None => Ok(if create(path, &mine)? { Acquire::Acquired } else { Acquire::Held(read(path)?.unwrap_or(mine)) }),
        Some(l) if l.is_held_by(user) => {
            renew(path, user)?;
            Ok(Acquire::Acquired)
        }
        Some(l) if l.is_expired() => Ok(Acquire::Expired(l)),
        Some(l) => Ok(Acquire::Held(l)),
    }
}

/// Replaces an expired or stale lease (after the user confirmed an expired one). Of several
/// processes taking over at once exactly one succeeds: each must first create the take-over guard
/// beside the lease, which only one can; the others see the winner's fresh lease.
pub fn take_over(path: &Path, user: &str) -> Result<Acquire, LeaseError> {
    let io = |source| LeaseError::Io { path: path.to_owned(), source };
    match read(path)? {
        Some(l) if !l.is_expired() && !l.is_stale() && !l.is_held_by(user) => return Ok(Acquire::Held(l)),
        _ => {}
    }
    let guard = path.with_extension("lock.takeover");
    // The guard holds its taker's lease (written whole, like a lease), so a guard left by a process
    // killed while taking over is seen to be stale at once rather than blocking for STALE_GUARD.
    let taker = Lease::mine(user);
    let mut won = create(&guard, &taker)?;
    if !won && guard_is_stale(&guard) {
        let _ = fs::remove_file(&guard);
        won = create(&guard, &taker)?;
    }
    if !won {
        // Someone else is taking over right now: theirs is (or will be) the live lease.
        return Ok(Acquire::Held(read(path)?.unwrap_or_else(Lease::garbled)));
    }
    let result = (|| {
        // Under the guard: nobody else replaces the lease, but a plain acquire may have won it.
        match read(path)? {
            Some(l) if !l.is_expired() && !l.is_stale() && !l.is_held_by(user) => return Ok(Acquire::Held(l)),
            Some(_) => match fs::remove_file(path) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(io(e)),
            },
            None => {}
        }
        acquire_once(path, user)
    })();
    let _ = fs::remove_file(&guard);
    result
}

/// Whether a take-over guard belongs to nobody: older than [`STALE_GUARD`], or written by a process
/// on this host that is gone. (A guard of the old, empty kind only ages out.)
fn guard_is_stale(guard: &Path) -> bool {
    let old =
        fs::metadata(guard).and_then(|m| m.modified()).is_ok_and(|t| t.elapsed().is_ok_and(|age| age > STALE_GUARD));
    old || matches!(read(guard), Ok(Some(l)) if l != Lease::garbled() && l.is_stale())
}

/// Extends this process's lease (rewrites it atomically).
pub fn renew(path: &Path, user: &str) -> Result<(), LeaseError> {
    let text = serde_json::to_string_pretty(&Lease::mine(user))
        .map_err(|e| LeaseError::Io { path: path.to_owned(), source: std::io::Error::other(e) })?;
    crate::base::raster::write_file_atomic(path, text.as_bytes())
        .map_err(|source| LeaseError::Io { path: path.to_owned(), source })
}

/// Removes the lease if `user` on this machine holds it.
pub fn release(path: &Path, user: &str) -> Result<(), LeaseError> {
    if read(path)?.is_some_and(|l| l.is_held_by(user)) {
        fs::remove_file(path).map_err(|source| LeaseError::Io { path: path.to_owned(), source })?;
    }
    Ok(())
}

/// The current lease on a frame, if any.
pub fn holder(path: &Path) -> Result<Option<Lease>, LeaseError> {
    read(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expiry_is_shown_in_the_local_zone_with_the_time_left() {
        let berlin =
            jiff::tz::TimeZone::get("Europe/Berlin").unwrap_or_else(|_| jiff::tz::TimeZone::fixed(jiff::tz::offset(1)));
        // 2026-12-16 13:32:05 UTC is 14:32:05 in Berlin (CET, +1).
        let expires = 1_797_427_925;
        let text = expiry_text(expires, expires - 530, &berlin);
        assert!(text.starts_with("14:32:05 ") && text.ends_with("(in 9 min)"), "{text}");
        let text = expiry_text(expires, expires + 2 * 86_400, &berlin);
        assert!(text.starts_with("2026-12-16 14:32:05 ") && text.ends_with("(2880 min ago)"), "{text}");
        assert_eq!(expiry_text(u64::MAX, 0, &berlin), "the far future (invalid expiry)");
        assert!(expiry_text(253_402_300_800 * 4, 0, &berlin).contains("invalid"));
    }

    #[test]
    fn acquire_renew_release_and_expiry() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("review/f.lock");
        assert_eq!(acquire(&p, "ann").unwrap(), Acquire::Acquired);
        assert_eq!(acquire(&p, "ann").unwrap(), Acquire::Acquired, "renewal by the holder");
        // Someone else's live lease.
        let other =
            Lease { user: "bob".into(), host: "elsewhere".into(), pid: 1, expires_unix: now_unix() + 60, started: 0 };
        fs::write(&p, serde_json::to_string(&other).unwrap()).unwrap();
        assert_eq!(acquire(&p, "ann").unwrap(), Acquire::Held(other.clone()));
        assert_eq!(take_over(&p, "ann").unwrap(), Acquire::Held(other));
        release(&p, "ann").unwrap();
        assert!(p.exists(), "release leaves other people's leases alone");
        let expired =
            Lease { user: "bob".into(), host: "elsewhere".into(), pid: 1, expires_unix: now_unix() - 1, started: 0 };
        fs::write(&p, serde_json::to_string(&expired).unwrap()).unwrap();
        assert_eq!(acquire(&p, "ann").unwrap(), Acquire::Expired(expired));
        assert_eq!(take_over(&p, "ann").unwrap(), Acquire::Acquired);
        assert!(holder(&p).unwrap().unwrap().is_held_by("ann"));
        release(&p, "ann").unwrap();
        assert!(!p.exists());
        let absurd = Lease { user: "x".into(), host: "y".into(), pid: 0, expires_unix: u64::MAX, started: 0 };
        assert_eq!(absurd.expires_text(), "the far future (invalid expiry)");
    }

    #[test]
    fn a_garbled_lock_or_one_of_a_dead_process_here_is_replaced_without_asking() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("review/f.lock");
        fs::create_dir_all(p.parent().unwrap()).unwrap();
        for garbage in ["", "{ half"] {
            fs::write(&p, garbage).unwrap();
            assert_eq!(acquire(&p, "ann").unwrap(), Acquire::Acquired, "garbage {garbage:?} blocks nobody");
            release(&p, "ann").unwrap();
        }
        // A live lease of bob's killed process on this host (pid beyond any real one).
        let dead = Lease {
            user: "bob".into(),
            host: host_name(),
            pid: u32::MAX - 1,
            expires_unix: now_unix() + 600,
            started: 0,
        };
        assert!(dead.is_stale());
        fs::write(&p, serde_json::to_string(&dead).unwrap()).unwrap();
        assert_eq!(acquire(&p, "ann").unwrap(), Acquire::Acquired);
        // A live lease of a live process is not stale.
        assert!(!Lease::mine("ann").is_stale());
    }

    #[test]
    fn a_take_over_guard_left_by_a_killed_process_does_not_block_the_next_user() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.lock");
        let dead = |user: &str| Lease {
            user: user.into(),
            host: host_name(),
            pid: u32::MAX - 1,
            expires_unix: now_unix() + 600,
            started: 0,
        };
        // ann's process was killed holding the lease, another one while taking it over.
        fs::write(&path, serde_json::to_string(&dead("ann")).unwrap()).unwrap();
        fs::write(path.with_extension("lock.takeover"), serde_json::to_string(&dead("bob")).unwrap()).unwrap();
        assert_eq!(acquire(&path, "ver").unwrap(), Acquire::Acquired);
        assert_eq!(read(&path).unwrap().unwrap().user, "ver");
        assert!(!path.with_extension("lock.takeover").exists(), "the guard is gone after the take-over");
        // A live taker's guard still makes others wait.
        fs::write(&path, serde_json::to_string(&dead("ann")).unwrap()).unwrap();
        fs::write(path.with_extension("lock.takeover"), serde_json::to_string(&Lease::mine("vic")).unwrap()).unwrap();
        assert!(matches!(acquire(&path, "ver").unwrap(), Acquire::Held(_)));
    }

    #[test]
    fn a_pid_taken_over_by_another_process_does_not_keep_a_dead_holders_lease() {
        // pid 1 runs, but not the process that started at this (impossible) time: stale.
        let Some(init_started) = crate::base::files::process_start_time(1) else { return };
        let mut lease =
            Lease { user: "bob".into(), host: host_name(), pid: 1, expires_unix: now_unix() + 600, started: 1 };
        assert!(init_started != 1 && lease.is_stale());
        lease.started = init_started;
        assert!(!lease.is_stale(), "the same process, still running");
        lease.started = 0;
        assert!(!lease.is_stale(), "no start time recorded: the pid alone decides, as before");
        let mine = Lease::mine("ann");
        assert!(mine.started > 0 && !mine.is_stale());
    }
    #[test]
    fn of_many_processes_taking_over_one_expired_lease_exactly_one_wins() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("review/f.lock");
        fs::create_dir_all(p.parent().unwrap()).unwrap();
        for round in 0..20 {
            let expired = Lease { user: "old".into(), host: "elsewhere".into(), pid: 1, expires_unix: 1, started: 0 };
            fs::write(&p, serde_json::to_string(&expired).unwrap()).unwrap();
            // Threads stand in for processes: each with its own user name.
            let winners: usize = std::thread::scope(|scope| {
                let handles: Vec<_> = (0..8)
                    .map(|i| {
                        let p = &p;
                        scope.spawn(move || take_over(p, &format!("u{round}-{i}")).unwrap() == Acquire::Acquired)
                    })
                    .collect();
                handles.into_iter().map(|h| h.join().unwrap() as usize).sum()
            });
            assert_eq!(winners, 1, "round {round}");
            let holder = holder(&p).unwrap().unwrap();
            assert!(holder.user.starts_with(&format!("u{round}-")), "{holder:?}");
            fs::remove_file(&p).unwrap();
        }
    }
}
