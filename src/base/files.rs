//! Opening and reading outside files within bounds. A dataset folder may be shared: a FIFO where a
//! label belongs blocks a reader forever, a symlink to `/dev/zero` never ends, and a file of
//! gigabytes where a sidecar belongs exhausts memory. Every reader of an outside file goes through
//! here: only regular files are opened (after following symlinks), and whole-file reads stop at a
//! stated size.

use std::fs::File;
use std::io::{self, Read};
use std::path::Path;

/// Size bound for small structured files: sidecars, leases, the dataset config, split lists,
/// settings.
pub const MAX_SMALL_FILE: u64 = 16 << 20;
/// Size bound for an image file read whole (a label kept as a version, hashed, or copied aside).
pub const MAX_IMAGE_FILE: u64 = 1 << 30;
/// Size bound for model files: checkpoints, ONNX graphs, forest models (the PSTNet checkpoints are
/// about 100 MB).
pub const MAX_MODEL_FILE: u64 = 4 << 30;

/// Opens `path` for reading when it is a regular file (symlinks are followed); anything else
/// (folder, FIFO, device, socket) is an `InvalidInput` error saying what it is, without opening it.
pub fn open_regular(path: &Path) -> io::Result<File> {
    let kind = std::fs::metadata(path)?.file_type();
    if !kind.is_file() {
        return Err(io::Error::new(io::ErrorKind::InvalidInput, format!("not a regular file ({})", describe(kind))));
    }
    File::open(path)
}

/// Reads all of the regular file `path`, refusing one larger than `limit` bytes (checked before
/// reading, and while reading, should it grow).
pub fn read_bounded(path: &Path, limit: u64) -> io::Result<Vec<u8>> {
    let mut out = Vec::new();
    read_bounded_into(path, limit, &mut out)?;
    Ok(out)
}

/// [`read_bounded`] into a buffer the caller reuses (cleared first).
pub fn read_bounded_into(path: &Path, limit: u64, out: &mut Vec<u8>) -> io::Result<()> {
    let file = open_regular(path)?;
    let len = file.metadata()?.len();
    if len > limit {
        return Err(too_big(len, limit));
    }
    out.clear();
    out.reserve(len as usize);
    file.take(limit + 1).read_to_end(out)?;
    if out.len() as u64 > limit {
        return Err(too_big(out.len() as u64, limit));
    }
    Ok(())
}

/// [`read_bounded`] as UTF-8 text.
pub fn read_bounded_text(path: &Path, limit: u64) -> io::Result<String> {
    String::from_utf8(read_bounded(path, limit)?).map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e))
}

/// When process `pid` started, in clock ticks after boot (`/proc/<pid>/stat` field 22), if it runs.
/// With the pid, it names a process for good: pids and thread ids are reused, start times are not.
pub fn process_start_time(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) is in parentheses and may hold spaces: fields 3.. follow the last ')'.
    let rest = &stat[stat.rfind(')')? + 1..];
    rest.split_whitespace().nth(19)?.parse().ok()
}

/// Whether the process `pid` that started at `started` (see [`process_start_time`]; 0 = not
/// recorded) still runs: a dead process whose pid went to another process or thread is dead.
pub fn process_alive_since(pid: u32, started: u64) -> bool {
    if started == 0 || !Path::new("/proc/self/stat").exists() {
        return process_alive(pid);
    }
    pid == std::process::id() || process_start_time(pid) == Some(started)
}

/// Whether process `pid` runs on this machine (Linux `/proc`; without it, assume it does). Temp
/// files, staging folders and leases carry their writer's pid; one whose writer is gone is stale.
pub fn process_alive(pid: u32) -> bool {
    let proc = Path::new("/proc");
    pid == std::process::id() || !proc.is_dir() || proc.join(pid.to_string()).exists()
}

fn too_big(len: u64, limit: u64) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, format!("{len} bytes, more than the {limit} allowed for this file"))
}

fn describe(kind: std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if kind.is_dir() {
        "a folder"
    } else if kind.is_fifo() {
        "a FIFO"
    } else if kind.is_char_device() || kind.is_block_device() {
        "a device"
    } else if kind.is_socket() {
        "a socket"
    } else {
        "not a plain file"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fifos_devices_and_folders_are_refused_without_blocking() {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("label.png");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status().is_ok_and(|s| s.success());
        if made {
            // Opening a FIFO for reading would block until a writer comes: it must not be opened.
            let err = read_bounded(&fifo, 10).unwrap_err();
            assert!(err.to_string().contains("a FIFO"), "{err}");
        }
        let zero = dir.path().join("zero.png");
        std::os::unix::fs::symlink("/dev/zero", &zero).unwrap();
        assert!(read_bounded(&zero, 10).unwrap_err().to_string().contains("a device"));
        assert!(open_regular(dir.path()).unwrap_err().to_string().contains("a folder"));
    }

    #[test]
    fn reads_stop_at_the_limit() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.json");
        std::fs::write(&p, b"0123456789").unwrap();
        assert_eq!(read_bounded(&p, 10).unwrap(), b"0123456789");
        let err = read_bounded(&p, 9).unwrap_err().to_string();
        assert!(err.contains("10 bytes") && err.contains("9 allowed"), "{err}");
        assert_eq!(read_bounded_text(&p, 10).unwrap(), "0123456789");
    }
}
