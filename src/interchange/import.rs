//! Import: another tool's labels into the dataset's frames, all or nothing per frame. A source
//! frame is matched to a dataset frame by name (and subset = split where names repeat across
//! splits), mapped to the dataset's class ids, checked (size, workflow state, edit lease) and
//! written like a save: atomically, the previous label kept in `labels_orig/` the first time, an
//! `import` entry in the frame's review history. Frames the workflow counts as submitted or
//! verified are not overwritten without `force`.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::mapping::{ClassMap, Mapping, resolve};
use super::{InterchangeError, InterchangeFormat, Skipped, SourceLabels, coco, cvat, datumaro, labelme};
use crate::base::jobs::{Cancel, Progress};
use crate::base::raster::{self, Labels, Plane};
use crate::dataset::Dataset;
use crate::workflow::{FrameState, Role, ops};

/// Reads another tool's labels.
pub fn read_source(format: InterchangeFormat, src: &Path) -> Result<SourceLabels, InterchangeError> {
    if !src.exists() {
        return Err(InterchangeError::Read {
            path: src.to_owned(),
            source: std::io::Error::from(std::io::ErrorKind::NotFound),
        });
    }
    match format {
        InterchangeFormat::CvatMask => cvat::read(src),
        InterchangeFormat::Coco => coco::read(src),
        InterchangeFormat::Labelme => labelme::read(src),
        InterchangeFormat::Datumaro => datumaro::read(src),
        InterchangeFormat::Pst900 => Err(InterchangeError::Nothing(
            "a PST900 / MFNet dataset is opened as it is (rgbt-label open DIR), not imported".into(),
        )),
    }
}

/// How an import writes.
#[derive(Clone, Debug)]
pub struct ImportOptions {
    /// Overwrite frames that are submitted or verified.
    pub force: bool,
    /// Only report what would be written.
    pub dry_run: bool,
    /// Who imports (recorded in the history).
    pub user: String,
    /// In which role.
    pub role: Role,
}

/// What an import did (or, for a dry run, would do).
#[derive(Clone, Debug, Serialize)]
pub struct ImportReport {
    /// The format read.
    pub format: InterchangeFormat,
    /// What was read.
    pub source: PathBuf,
    /// Nothing was written.
    pub dry_run: bool,
    /// Source class -> dataset class, with pixel counts.
    pub mapping: Mapping,
    /// Frames written (or that would be).
    pub written: Vec<String>,
    /// Those of `written` that were submitted, verified or relabelled (written because of `force`).
    pub forced: Vec<String>,
    /// Frames whose labels were already exactly these.
    pub unchanged: Vec<String>,
    /// Frames left as they were, with the reason.
    pub skipped: Vec<Skipped>,
    /// Things read but not used.
    pub notes: Vec<String>,
    /// Pixels claimed by objects of two classes (the later object won).
    pub overlap_pixels: u64,
}

/// Another tool's labels, read and mapped: what is shown before anything is written.
#[derive(Clone, Debug)]
pub struct Source {
    /// Its format.
    pub format: InterchangeFormat,
    /// Where it was read.
    pub path: PathBuf,
    /// What was read.
    pub labels: SourceLabels,
    /// Its classes on the dataset's.
    pub mapping: Mapping,
}

/// Reads the source and maps its classes onto `classes`.
pub fn prepare(
    format: InterchangeFormat,
    src: &Path,
    classes: &crate::base::classes::ClassSet,
    map: Option<&ClassMap>,
) -> Result<Source, InterchangeError> {
    let labels = read_source(format, src)?;
    let mapping = resolve(&labels, classes, map)?;
    Ok(Source { format, path: src.to_owned(), labels, mapping })
}

fn frame_size(dataset: &Dataset, index: usize) -> Result<(u32, u32), String> {
    let entry = &dataset.frames()[index];
    let header = |p: &Path| raster::read_png_header(p).map(|(w, h, _)| (w, h)).map_err(|e| e.to_string());
    if entry.camera.is_none() {
        if entry.labelled {
            return header(&entry.label_path);
        }
        if let Some(p) = entry.rgb.as_ref().or(entry.thermal.as_ref()).or(entry.thermal_raw.as_ref()) {
            return header(p);
        }
    }
    dataset.load_frame(index).map(|d| (d.width, d.height)).map_err(|e| e.to_string())
}

/// Writes the mapped frames into `dataset` (see the module doc for the rules).
pub fn import(
    dataset: &mut Dataset,
    source: Source,
    options: &ImportOptions,
    progress: &Progress,
    cancel: &Cancel,
) -> Result<ImportReport, InterchangeError> {
    let Source { format, path: src, labels: source, mapping } = source;
    let src = src.as_path();
    let lut = mapping.lookup();
    let mut report = ImportReport {
        format,
        source: src.to_owned(),
        dry_run: options.dry_run,
        mapping,
        written: Vec::new(),
        forced: Vec::new(),
        unchanged: Vec::new(),
        skipped: source.skipped.clone(),
        notes: source.notes.clone(),
        overlap_pixels: source.frames.iter().map(|f| f.overlaps).sum(),
    };
    let mut by_name: HashMap<&str, Vec<usize>> = HashMap::new();
    for (i, f) in dataset.frames().iter().enumerate() {
        by_name.entry(f.name.as_str()).or_default().push(i);
    }
    let by_name: HashMap<String, Vec<usize>> = by_name.into_iter().map(|(k, v)| (k.to_owned(), v)).collect();
    let statuses = ops::all_status(dataset);
    let mut taken: HashMap<usize, PathBuf> = HashMap::new();
    progress.set_total(source.frames.len() as u64);
    let max_id = dataset.classes().max_id();
    for frame in source.frames {
        if cancel.is_cancelled() {
            report.notes.push(format!("cancelled after {} frame(s); the rest were not written", report.written.len()));
            break;
        }
        progress.add(1);
        let label = match &frame.subset {
            Some(s) => format!("{s}/{}", frame.name),
            None => frame.name.clone(),
        };
        let mut skip = |reason: String| report.skipped.push(Skipped { frame: label.clone(), reason });
        let candidates = by_name.get(&frame.name).cloned().unwrap_or_default();
        let index = match candidates.as_slice() {
            [] => {
                skip(format!("{}: no frame named {:?} in the dataset", frame.file.display(), frame.name));
                continue;
            }
            [one] => *one,
            many => match many.iter().find(|&&i| frame.subset.as_deref() == Some(dataset.frames()[i].split.as_str())) {
                Some(&i) => i,
                None => {
                    let splits: Vec<&str> = many.iter().map(|&i| dataset.frames()[i].split.as_str()).collect();
                    skip(format!(
                        "{:?} is in several splits ({}) and the source's subset does not say which",
                        frame.name,
                        splits.join(", ")
                    ));
                    continue;
                }
            },
        };
        if let Some(first) = taken.get(&index) {
            skip(format!("{}: the frame was already imported from {}", frame.file.display(), first.display()));
            continue;
        }
        taken.insert(index, frame.file.clone());
        let entry = dataset.frames()[index].clone();
        let status = &statuses[index];
        if let Some(damage) = &status.damaged {
            skip(format!("its review record cannot be read ({damage}); fix it first"));
            continue;
        }
        let size = match frame_size(dataset, index) {
            Ok(s) => s,
            Err(e) => {
                skip(e);
                continue;
            }
        };
        if size != frame.labels.size() {
            let (w, h) = frame.labels.size();
            skip(format!("{}: the labels are {w}x{h} but the frame is {}x{}", frame.file.display(), size.0, size.1));
            continue;
        }
        let (w, h) = size;
        let ids: Vec<u8> = frame.labels.pixels().iter().map(|&v| lut[v as usize]).collect();
        if let Some(&bad) = ids.iter().find(|&&v| v > max_id) {
            skip(format!("class id {bad} is not in the class set (ids 0..={max_id})"));
            continue;
        }
        let labels: Labels = Plane::from_pixels(w, h, ids).unwrap_or_else(|| Plane::filled(w, h, 0));
        // Before the state and lease checks: a file equal to the labels changes nothing, so it
        // needs no --force and no lease.
        if entry.labelled && raster::read_labels(&entry.label_path, u8::MAX).is_ok_and(|old| old == labels) {
            report.unchanged.push(label);
            continue;
        }
        let state = status.state.state;
        let protected = matches!(state, FrameState::Submitted | FrameState::Verified | FrameState::Relabeled);
        if !options.force && protected {
            skip(format!("the frame is {state}; importing over it needs --force"));
            continue;
        }
        match crate::workflow::lease::held_by_other(&entry.lease_path(), &options.user) {
            Ok(Some(lease)) => {
                skip(format!("{} is editing it (lease until {})", lease.user, lease.expires_text()));
                continue;
            }
            Ok(None) => {}
            Err(e) => {
                skip(e.to_string());
                continue;
            }
        }
        if !options.dry_run {
            let was_labelled = entry.labelled;
            if let Err(e) = dataset.save_labels(index, &labels) {
                skip(e.to_string());
                continue;
            }
            let note = format!("imported from {format}: {}", frame.file.display());
            if let Err(e) = ops::record_import(&entry, was_labelled, &options.user, options.role, &note) {
                // The label is written (and the old one kept); say that the history is missing.
                report.notes.push(format!("{label}: labels written, but the review history could not be: {e}"));
            }
        }
        if protected {
            report.forced.push(label.clone());
        }
        report.written.push(label);
    }
    Ok(report)
}
