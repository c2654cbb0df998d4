//! Edit leases: a small JSON file per frame (`<split>/review/<name>.lock`) that says who is editing it
//! until when. Created with `create_new`, so of two processes racing for a frame exactly one wins;
//! an expired lease is taken over by renaming it away first, which also only one process can do.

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
}

impl Lease {
    /// A lease for this process, expiring `LEASE_DURATION` from now.
    pub fn mine(user: &str) -> Self {
        Self {
            user: user.to_owned(),
            host: host_name(),
            pid: std::process::id(),
            expires_unix: now_unix() + LEASE_DURATION.as_secs(),
        }
    }

    /// True when it has expired.
    pub fn is_expired(&self) -> bool {
        self.expires_unix <= now_unix()
    }

    /// True when `user` on this machine holds it (any of their processes: a CLI `start` followed
    /// by the GUI is one person's work).
    pub fn is_held_by(&self, user: &str) -> bool {
        self.user == user && self.host == host_name()
    }

    /// Expiry as RFC 3339 UTC.
    pub fn expires_text(&self) -> String {
        // RFC 3339 stops at year 9999; a lease file claiming later is shown as such, not formatted.
        const YEAR_9999_END: u64 = 253_402_300_799;
        if self.expires_unix > YEAR_9999_END {
            return "the far future (invalid expiry)".into();
        }
        humantime::format_rfc3339_seconds(UNIX_EPOCH + Duration::from_secs(self.expires_unix)).to_string()
    }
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

fn read(path: &Path) -> Result<Option<Lease>, LeaseError> {
    match crate::base::files::read_bounded_text(path, crate::base::files::MAX_SMALL_FILE) {
        // A half-written or foreign file counts as an expired lease of nobody, so it can be taken over.
        Ok(text) => Ok(Some(serde_json::from_str(&text).unwrap_or(Lease {
            user: "?".into(),
            host: "?".into(),
            pid: 0,
            expires_unix: 0,
        }))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(source) => Err(LeaseError::Io { path: path.to_owned(), source }),
    }
}

fn create(path: &Path, lease: &Lease) -> Result<bool, LeaseError> {
    let io = |source| LeaseError::Io { path: path.to_owned(), source };
    if let Some(dir) = path.parent() {
        fs::create_dir_all(dir).map_err(io)?;
    }
    match OpenOptions::new().write(true).create_new(true).open(path) {
        Ok(mut f) => {
            let text = serde_json::to_string_pretty(lease).map_err(|e| io(std::io::Error::other(e)))?;
            f.write_all(text.as_bytes()).and_then(|_| f.sync_all()).map_err(io)?;
            Ok(true)
        }
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(false),
        Err(e) => Err(io(e)),
    }
}

/// Tries to take the lease at `path` for `user`. Renews it when this process already holds it.
pub fn acquire(path: &Path, user: &str) -> Result<Acquire, LeaseError> {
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

/// Replaces an expired lease (after the user confirmed). Exactly one of several racing processes
/// succeeds: each first renames the expired file to a name of its own, and only one rename can.
pub fn take_over(path: &Path, user: &str) -> Result<Acquire, LeaseError> {
    match read(path)? {
        Some(l) if !l.is_expired() && !l.is_held_by(user) => return Ok(Acquire::Held(l)),
        _ => {}
    }
    let aside = path.with_extension(format!("lock.stale.{}", std::process::id()));
    match fs::rename(path, &aside) {
        Ok(()) => {
            let _ = fs::remove_file(&aside);
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(source) => return Err(LeaseError::Io { path: path.to_owned(), source }),
    }
    acquire(path, user)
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
    fn acquire_renew_release_and_expiry() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("review/f.lock");
        assert_eq!(acquire(&p, "ann").unwrap(), Acquire::Acquired);
        assert_eq!(acquire(&p, "ann").unwrap(), Acquire::Acquired, "renewal by the holder");
        // Someone else's live lease.
        let other = Lease { user: "bob".into(), host: "elsewhere".into(), pid: 1, expires_unix: now_unix() + 60 };
        fs::write(&p, serde_json::to_string(&other).unwrap()).unwrap();
        assert_eq!(acquire(&p, "ann").unwrap(), Acquire::Held(other.clone()));
        assert_eq!(take_over(&p, "ann").unwrap(), Acquire::Held(other));
        release(&p, "ann").unwrap();
        assert!(p.exists(), "release leaves other people's leases alone");
        let expired = Lease { user: "bob".into(), host: "elsewhere".into(), pid: 1, expires_unix: now_unix() - 1 };
        fs::write(&p, serde_json::to_string(&expired).unwrap()).unwrap();
        assert_eq!(acquire(&p, "ann").unwrap(), Acquire::Expired(expired));
        assert_eq!(take_over(&p, "ann").unwrap(), Acquire::Acquired);
        assert!(holder(&p).unwrap().unwrap().is_held_by("ann"));
        release(&p, "ann").unwrap();
        assert!(!p.exists());
        let absurd = Lease { user: "x".into(), host: "y".into(), pid: 0, expires_unix: u64::MAX };
        assert_eq!(absurd.expires_text(), "the far future (invalid expiry)");
    }
}
