//! Sidecar files (`<split>/review/<name>.json`): reading with a schema check, atomic writing that
//! never replaces a sidecar written by a newer program.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::record::ReviewRecord;

/// Schema version written into every sidecar. Sidecars with a larger version are never overwritten.
pub const SCHEMA_VERSION: u32 = 1;

/// Errors reading or writing sidecars.
#[derive(Debug, thiserror::Error)]
pub enum SidecarError {
    /// I/O failure.
    #[error("cannot access review sidecar {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// The JSON is broken.
    #[error("damaged review sidecar {path}: {message}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// Parser message with line and column.
        message: String,
    },
    /// Written by a newer rgbt-label; never overwritten.
    #[error(
        "review sidecar {path} has schema {found}, newer than this program's {SCHEMA_VERSION}; it is left untouched"
    )]
    NewerSchema {
        /// The file.
        path: PathBuf,
        /// Its schema version.
        found: u32,
    },
}

/// Reads a sidecar; `Ok(None)` when there is none yet.
pub fn read_sidecar(path: &Path) -> Result<Option<ReviewRecord>, SidecarError> {
    let text = match crate::base::files::read_bounded_text(path, crate::base::files::MAX_SMALL_FILE) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => return Err(SidecarError::Io { path: path.to_owned(), source }),
    };
    #[derive(Deserialize)]
    struct Version {
        schema: u32,
    }
    let version: Version = serde_json::from_str(&text)
        .map_err(|e| SidecarError::Malformed { path: path.to_owned(), message: e.to_string() })?;
    if version.schema > SCHEMA_VERSION {
        return Err(SidecarError::NewerSchema { path: path.to_owned(), found: version.schema });
    }
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| SidecarError::Malformed { path: path.to_owned(), message: e.to_string() })
}

/// Writes a sidecar atomically, refusing to replace one written by a newer schema.
pub fn write_sidecar(path: &Path, review: &ReviewRecord) -> Result<(), SidecarError> {
    if let Ok(text) = crate::base::files::read_bounded_text(path, crate::base::files::MAX_SMALL_FILE)
        && let Ok(v) = serde_json::from_str::<serde_json::Value>(&text)
        && let Some(found) = v.get("schema").and_then(serde_json::Value::as_u64)
        && found > SCHEMA_VERSION as u64
    {
        return Err(SidecarError::NewerSchema { path: path.to_owned(), found: found as u32 });
    }
    let io = |source| SidecarError::Io { path: path.to_owned(), source };
    let mut text = serde_json::to_string_pretty(review).map_err(|e| io(std::io::Error::other(e)))?;
    text.push('\n');
    crate::base::raster::write_file_atomic(path, text.as_bytes()).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::workflow::{Action, Role};

    #[test]
    fn sidecar_round_trip_bad_and_newer() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("review/f.json");
        assert_eq!(read_sidecar(&path).unwrap(), None);
        let mut r = ReviewRecord::new("f", "train", false);
        r.apply(Action::Submit, "ann", Role::Annotator, "done", Some("h1".into()), vec![], false).unwrap();
        write_sidecar(&path, &r).unwrap();
        assert_eq!(read_sidecar(&path).unwrap(), Some(r.clone()));
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("{\n  \"schema\": 1,\n  \"frame\": \"f\""), "stable, pretty: {text}");
        std::fs::write(&path, "{\"schema\": 1, \"frame\": ").unwrap();
        let err = read_sidecar(&path).unwrap_err().to_string();
        assert!(err.contains("damaged") && err.contains("f.json"), "{err}");
        std::fs::write(&path, "{\"schema\": 7, \"future\": true}").unwrap();
        assert!(matches!(read_sidecar(&path), Err(SidecarError::NewerSchema { found: 7, .. })));
        assert!(matches!(write_sidecar(&path, &r), Err(SidecarError::NewerSchema { .. })));
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "{\"schema\": 7, \"future\": true}");
    }
}
