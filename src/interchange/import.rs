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
use rayon::prelude::*;

use super::{InterchangeError, InterchangeFormat, Skipped, SourceFrame, SourceLabels, coco, cvat, datumaro, labelme};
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

/// Reads the source and maps its classes onto the dataset's. Only the frames that match a dataset
/// frame are drawn (one per worker at a time, each dropped once counted), so what a source declares
/// and the dataset does not hold costs nothing.
pub fn prepare(
    format: InterchangeFormat,
    src: &Path,
    dataset: &Dataset,
    map: Option<&ClassMap>,
) -> Result<Source, InterchangeError> {
    let labels = read_source(format, src)?;
    let matcher = Matcher::new(dataset);
    let classes = labels.names.len();
    let counts = labels
        .frames
        .par_iter()
        .filter_map(|frame| {
            let index = matcher.find(dataset, frame).ok()?;
            let size = frame_size(dataset, index).ok()?;
            if frame.size.is_some_and(|s| s != size) {
                return None;
            }
            let (plane, _) = frame.draw(size).ok()?;
            let mut counts = vec![0u64; classes + 1];
            for &v in plane.pixels() {
                if let Some(c) = counts.get_mut(v as usize) {
                    *c += 1;
                }
            }
            Some(counts)
        })
        .reduce(
            || vec![0u64; classes + 1],
            |mut a, b| {
                a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
                a
            },
        );
    let mapping = resolve(&labels, &counts[1..], dataset.classes(), map)?;
    Ok(Source { format, path: src.to_owned(), labels, mapping })
}

/// A dataset frame's size, from a file header where it has files (a camera frame is loaded).
fn frame_size(dataset: &Dataset, index: usize) -> Result<(u32, u32), String> {
    let entry = &dataset.frames()[index];
    let header = |p: &Path| raster::read_png_header(p).map(|(w, h, _)| (w, h)).map_err(|e| e.to_string());
    if entry.camera.is_none() {
        if entry.labelled {
            return header(&entry.label_path());
        }
        if let Some(p) = entry.rgb().as_ref().or(entry.thermal().as_ref()).or(entry.thermal_raw().as_ref()) {
            return header(p);
        }
    }
    dataset.load_frame(index).map(|d| (d.width, d.height)).map_err(|e| e.to_string())
}

/// Dataset frames by name, to match source frames before drawing any.
struct Matcher {
    by_name: HashMap<String, Vec<usize>>,
}

impl Matcher {
    fn new(dataset: &Dataset) -> Self {
        let mut by_name: HashMap<String, Vec<usize>> = HashMap::new();
        for (i, f) in dataset.frames().iter().enumerate() {
            by_name.entry(f.name.clone()).or_default().push(i);
        }
        Self { by_name }
    }

    /// The dataset frame `frame` is for (by name, and subset = split where names repeat).
    fn find(&self, dataset: &Dataset, frame: &SourceFrame) -> Result<usize, String> {
        match self.by_name.get(&frame.name).map(Vec::as_slice).unwrap_or(&[]) {
            [] => Err(format!("{}: no frame named {:?} in the dataset", frame.file.display(), frame.name)),
            [one] => Ok(*one),
            many => many
                .iter()
                .find(|&&i| frame.subset.as_deref() == Some(dataset.frames()[i].split.as_str()))
                .copied()
                .ok_or_else(|| {
                    let splits: Vec<&str> = many.iter().map(|&i| dataset.frames()[i].split.as_str()).collect();
                    format!(
                        "{:?} is in several splits ({}) and the source's subset does not say which",
                        frame.name,
                        splits.join(", ")
                    )
                }),
        }
    }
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
        overlap_pixels: 0,
    };
    let matcher = Matcher::new(dataset);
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
        let index = match matcher.find(dataset, &frame) {
            Ok(i) => i,
            Err(reason) => {
                skip(reason);
                continue;
            }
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
        // Sizes compared before anything is drawn: a declared 65535x65535 is refused for free.
        if let Some((w, h)) = frame.size.filter(|&s| s != size) {
            skip(format!("{}: the labels are {w}x{h} but the frame is {}x{}", frame.file.display(), size.0, size.1));
            continue;
        }
        let drawn = match frame.draw(size) {
            Ok((labels, overlaps)) => {
                report.overlap_pixels += overlaps;
                labels
            }
            Err(reason) => {
                skip(reason);
                continue;
            }
        };
        let (w, h) = size;
        let mut ids = drawn.into_pixels();
        ids.iter_mut().for_each(|v| *v = lut[*v as usize]);
        if let Some(&bad) = ids.iter().find(|&&v| v > max_id) {
            skip(format!("class id {bad} is not in the class set (ids 0..={max_id})"));
            continue;
        }
        let labels: Labels = Plane::from_pixels(w, h, ids).unwrap_or_else(|| Plane::filled(w, h, 0));
        // Before the state and lease checks: a file equal to the labels changes nothing, so it
        // needs no --force and no lease.
        if entry.labelled && raster::read_labels(&entry.label_path(), u8::MAX).is_ok_and(|old| old == labels) {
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
