//! Export of the frames in one workflow state (normally `verified`) into a clean dataset of the same
//! layout, with a manifest of what was copied and the label hash each copy had.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::dataset::{Dataset, Format, FrameEntry, Modality};
use crate::workflow::ops::FrameStatus;
use crate::workflow::{self, FrameState};

/// What an export wrote.
#[derive(Clone, Debug, Serialize)]
pub struct ExportReport {
    /// Frames copied.
    pub frames: usize,
    /// The manifest file.
    pub manifest: PathBuf,
}

#[derive(Serialize)]
struct ManifestEntry {
    split: String,
    name: String,
    state: FrameState,
    label_sha256: Option<String>,
    files: Vec<String>,
}

/// Which frames an export takes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Selection {
    /// Frames in this effective state; `None` = every labelled frame.
    pub only: Option<FrameState>,
    /// Only this split.
    pub split: Option<String>,
}

impl Selection {
    /// Frames in state `only`, every split.
    pub fn state(only: FrameState) -> Self {
        Self { only: Some(only), split: None }
    }

    /// Whether the frame is taken (damaged frames never are).
    pub fn picks(&self, frame: &FrameEntry, status: &FrameStatus) -> bool {
        status.damaged.is_none()
            && self.split.as_ref().is_none_or(|s| *s == frame.split)
            && match self.only {
                Some(state) => status.state.state == state,
                None => frame.labelled,
            }
    }

    /// `verified`, `all`, with ` of split S`.
    pub fn describe(&self) -> String {
        let what = self.only.map_or("labelled".to_owned(), |s| s.name().to_owned());
        match &self.split {
            Some(s) => format!("{what} frames of split {s}"),
            None => format!("{what} frames"),
        }
    }
}

#[derive(Serialize)]
struct Manifest {
    source: String,
    format: Format,
    only: String,
    split: Option<String>,
    exported: String,
    frames: Vec<ManifestEntry>,
}

/// Errors of an export.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// Frames in the state cannot be decoded: a clean export does not vouch for broken files.
    #[error("not exporting: {} frame(s) cannot be read: {}", .0.len(), .0.join("; "))]
    Unreadable(Vec<String>),
    /// Copy or write failed.
    #[error("cannot export {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
}

fn copy(from: &Path, to: &Path) -> Result<(), ExportError> {
    let io = |source| ExportError::Io { path: from.to_owned(), source };
    if let Some(dir) = to.parent() {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    std::fs::copy(from, to).map(|_| ()).map_err(io)
}

/// Copies every frame whose effective state is `only` into `destination`, keeping the layout
/// (PST900: `<split>/<modality>/<name>.png`; MFNet: `images/`, `labels/` and split lists), and writes
/// `manifest.json`. Everything is written into a staging folder beside it
/// (`.<name>.partial-<pid>`) that is renamed to `destination` at the end, so a killed export leaves
/// no half-filled destination; staging folders of dead processes are removed by the next export.
pub fn export(
    dataset: &Dataset,
    statuses: &[FrameStatus],
    selection: &Selection,
    destination: &Path,
) -> Result<ExportReport, ExportError> {
    staged(destination, |staging| fill(dataset, statuses, selection, staging, destination))
}

/// Runs `fill` on a fresh staging folder beside `destination` and renames it into place when
/// `fill` succeeds (an empty `destination` folder gives way); a failed or killed fill leaves no
/// half-written destination, and staging folders of dead processes are removed first.
pub fn staged<T, E: From<ExportError>>(destination: &Path, fill: impl FnOnce(&Path) -> Result<T, E>) -> Result<T, E> {
    fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ExportError + '_ {
        move |source| ExportError::Io { path: path.to_owned(), source }
    }
    let parent = destination.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = destination.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "export".into());
    std::fs::create_dir_all(parent).map_err(io(parent))?;
    remove_stale_staging(parent, &name);
    let staging = parent.join(format!(".{name}.partial-{}", std::process::id()));
    if staging.exists() {
        std::fs::remove_dir_all(&staging).map_err(io(&staging))?;
    }
    std::fs::create_dir_all(&staging).map_err(io(&staging))?;
    let report = match fill(&staging) {
        Ok(r) => r,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&staging);
            return Err(e);
        }
    };
    if destination.is_dir() {
        std::fs::remove_dir(destination).map_err(io(destination))?;
    }
    std::fs::rename(&staging, destination).map_err(io(destination))?;
    Ok(report)
}

/// Removes `.<name>.partial-<pid>` folders in `parent` whose process is gone.
fn remove_stale_staging(parent: &Path, name: &str) {
    let prefix = format!(".{name}.partial-");
    let Ok(entries) = std::fs::read_dir(parent) else { return };
    for e in entries.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        let Some(pid) = file.strip_prefix(&prefix).and_then(|p| p.parse::<u32>().ok()) else { continue };
        if !crate::base::files::process_alive(pid) {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

/// The export proper, into `out` (the staging folder); paths in the report are under `destination`.
fn fill(
    dataset: &Dataset,
    statuses: &[FrameStatus],
    selection: &Selection,
    out: &Path,
    destination: &Path,
) -> Result<ExportReport, ExportError> {
    use rayon::prelude::*;
    // Decode every frame first: nothing is copied when one of them is broken.
    let chosen: Vec<usize> = (0..dataset.frames().len())
        .filter(|&i| statuses.get(i).is_some_and(|s| selection.picks(&dataset.frames()[i], s)))
        .collect();
    let broken: Vec<String> =
        chosen.par_iter().filter_map(|&i| dataset.load_frame(i).err().map(|e| e.to_string())).collect();
    if !broken.is_empty() {
        return Err(ExportError::Unreadable(broken));
    }
    let mut entries = Vec::new();
    let mut split_lists: std::collections::BTreeMap<String, Vec<String>> = Default::default();
    for (frame, status) in dataset.frames().iter().zip(statuses) {
        if !selection.picks(frame, status) {
            continue;
        }
        let mut files = Vec::new();
        let mut add = |from: &Path, rel: PathBuf| -> Result<(), ExportError> {
            copy(from, &out.join(&rel))?;
            files.push(rel.display().to_string());
            Ok(())
        };
        let file = format!("{}.png", frame.name);
        match dataset.format() {
            Format::Pst900 => {
                for m in Modality::ALL {
                    if let Some(p) = &frame.file(m) {
                        add(p, Path::new(&frame.split).join(m.folder()).join(&file))?;
                    }
                }
            }
            Format::Camera => {
                // Camera files become PST900 frames (the same conversion as `import-thermal`).
                let written = crate::dataset::camera::write_camera_frame(
                    frame,
                    dataset.classes(),
                    &dataset.config().thermal_camera,
                    out,
                    &frame.split,
                )
                .map_err(|e| ExportError::Io { path: out.join(&frame.split), source: std::io::Error::other(e) })?;
                files.extend(written.files);
            }
            Format::Mfnet => {
                if let Some(p) = &frame.rgb() {
                    add(p, Path::new("images").join(&file))?;
                }
                if frame.labelled {
                    add(&frame.label_path(), Path::new("labels").join(&file))?;
                }
                split_lists.entry(frame.split.clone()).or_default().push(frame.name.clone());
            }
        }
        entries.push(ManifestEntry {
            split: frame.split.clone(),
            name: frame.name.clone(),
            state: status.state.state,
            label_sha256: workflow::label_hash(&frame.label_path()).ok().flatten(),
            files,
        });
    }
    for (split, names) in split_lists {
        let path = out.join(format!("{split}.txt"));
        let text: String = names.iter().map(|n| format!("{n}\n")).collect();
        crate::base::raster::write_file_atomic(&path, text.as_bytes())
            .map_err(|source| ExportError::Io { path: path.clone(), source })?;
    }
    let manifest_path = out.join("manifest.json");
    let manifest = Manifest {
        source: dataset.root().display().to_string(),
        format: dataset.format(),
        only: selection.only.map_or("all".to_owned(), |s| s.name().to_owned()),
        split: selection.split.clone(),
        exported: workflow::utc_now(),
        frames: entries,
    };
    let frames = manifest.frames.len();
    std::fs::create_dir_all(out).map_err(|source| ExportError::Io { path: out.to_owned(), source })?;
    let text = serde_json::to_string_pretty(&manifest)
        .map_err(|e| ExportError::Io { path: manifest_path.clone(), source: std::io::Error::other(e) })?;
    crate::base::raster::write_file_atomic(&manifest_path, text.as_bytes())
        .map_err(|source| ExportError::Io { path: manifest_path.clone(), source })?;
    Ok(ExportReport { frames, manifest: destination.join("manifest.json") })
}
