//! Prediction sets for review: discovering the ones stored in a dataset
//! (`<split>/predictions/<NAME>/<frame>.png`) or pairing a folder of PNGs with the frames, per-frame
//! error counts, and the error and disagreement overlays of review mode.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::Serialize;

use crate::dataset::Dataset;
use crate::metrics::{Confusion, Convention};
use crate::raster::{self, Labels};

/// A set of predictions, one optional file per dataset frame.
#[derive(Clone, Debug, PartialEq)]
pub struct PredictionSet {
    /// Name shown in menus.
    pub name: String,
    /// Prediction file of each frame (by dataset index).
    pub files: Vec<Option<PathBuf>>,
    /// How the files were matched ("by name", or "by sorted order with split test").
    pub pairing: String,
}

impl PredictionSet {
    /// Frames that have a prediction.
    pub fn count(&self) -> usize {
        self.files.iter().filter(|f| f.is_some()).count()
    }
}

/// Prediction sets stored inside the dataset, by name.
pub fn discover(dataset: &Dataset) -> Vec<PredictionSet> {
    let mut sets: BTreeMap<String, Vec<Option<PathBuf>>> = BTreeMap::new();
    let n = dataset.frames().len();
    for (i, f) in dataset.frames().iter().enumerate() {
        let split_dir = f.label_path.parent().and_then(Path::parent).unwrap_or(Path::new("."));
        let Ok(entries) = std::fs::read_dir(split_dir.join("predictions")) else { continue };
        for e in entries.flatten() {
            let dir = e.path();
            if !dir.is_dir() {
                continue;
            }
            let name = e.file_name().to_string_lossy().into_owned();
            let file = dir.join(format!("{}.png", f.name));
            if file.exists() {
                sets.entry(name).or_insert_with(|| vec![None; n])[i] = Some(file);
            }
        }
    }
    sets.into_iter()
        .map(|(name, files)| PredictionSet { name, files, pairing: "stored in the dataset".into() })
        .collect()
}

/// Pairs a folder of prediction PNGs with the dataset's frames: by file stem when any name matches;
/// otherwise by sorted order with the split whose frame count equals the number of files (PSTNet
/// writes `inference_%06d.png` in sorted test-split order).
pub fn from_folder(dataset: &Dataset, dir: &Path) -> Result<PredictionSet, String> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| format!("cannot list {}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("png")))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(format!("{} holds no PNG files", dir.display()));
    }
    let name = dir.file_name().map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().into_owned());
    let n = dataset.frames().len();
    let by_name: Vec<Option<PathBuf>> =
        dataset.frames().iter().map(|f| Some(dir.join(format!("{}.png", f.name))).filter(|p| p.exists())).collect();
    if by_name.iter().any(Option::is_some) {
        return Ok(PredictionSet { name, files: by_name, pairing: "by name".into() });
    }
    for split in dataset.splits() {
        let indices: Vec<usize> = (0..n).filter(|&i| &dataset.frames()[i].split == split).collect();
        if indices.len() == files.len() {
            let mut paired = vec![None; n];
            for (i, f) in indices.into_iter().zip(files.iter()) {
                paired[i] = Some(f.clone());
            }
            return Ok(PredictionSet { name, files: paired, pairing: format!("by sorted order with split {split}") });
        }
    }
    Err(format!(
        "{}: no file is named after a frame, and its {} files match no split's frame count",
        dir.display(),
        files.len()
    ))
}

/// Reads a prediction and brings it to the label's size (nearest), checking ids against `classes`.
pub fn load_prediction(path: &Path, width: u32, height: u32, classes: usize) -> Result<Labels, String> {
    let max = u8::try_from(classes.saturating_sub(1)).unwrap_or(u8::MAX);
    let pred = raster::read_labels(path, max).map_err(|e| e.to_string())?;
    Ok(crate::metrics::resize_nearest(&pred, width, height))
}

/// Errors of one frame against its labels.
#[derive(Clone, Debug, Serialize)]
pub struct FrameErrors {
    /// Confusion matrix of the frame.
    pub confusion: Confusion,
    /// Mean IoU over classes present in label or prediction.
    pub miou: f64,
    /// Per-class IoU (NaN: absent from both).
    pub per_class_iou: Vec<f64>,
    /// Pixels predicted as a foreground class the label does not have.
    pub false_positives: u64,
    /// Pixels of a foreground label class predicted as something else.
    pub false_negatives: u64,
}

impl FrameErrors {
    /// Counts errors of `prediction` against `labels` (same size).
    pub fn compute(labels: &Labels, prediction: &Labels, classes: usize) -> Result<Self, String> {
        let mut cf = Confusion::new(classes);
        cf.accumulate(labels, prediction, None).map_err(|e| e.to_string())?;
        let (mut fp, mut fneg) = (0, 0);
        for g in 0..classes {
            for p in 0..classes {
                if g != p {
                    if p != 0 {
                        fp += cf.get(g, p);
                    }
                    if g != 0 {
                        fneg += cf.get(g, p);
                    }
                }
            }
        }
        Ok(Self {
            miou: cf.frame_iou(),
            per_class_iou: cf.iou(Convention::Rtfnet),
            confusion: cf,
            false_positives: fp,
            false_negatives: fneg,
        })
    }
}

/// Errors of every frame that has labels and a prediction, in parallel; `None` where either is
/// missing, `Err` where a file is bad.
pub fn evaluate_set(dataset: &Dataset, set: &PredictionSet) -> Vec<Option<Result<FrameErrors, String>>> {
    let classes = dataset.classes().len();
    let max = dataset.classes().max_id();
    dataset
        .frames()
        .par_iter()
        .zip(set.files.par_iter())
        .map(|(frame, file)| {
            let file = file.as_ref()?;
            if !frame.labelled {
                return None;
            }
            Some((|| {
                let labels = raster::read_labels(&frame.label_path, max).map_err(|e| e.to_string())?;
                let pred = load_prediction(file, labels.width(), labels.height(), classes)?;
                FrameErrors::compute(&labels, &pred, classes)
            })())
        })
        .collect()
}

/// Which errors the diff overlay shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum DiffFilter {
    /// Every class.
    #[default]
    All,
    /// Errors involving one class (as label or as prediction).
    Class(u8),
    /// Pixels labelled `.0` and predicted `.1` (a confusion-matrix cell).
    Cell(u8, u8),
}

/// Colours of the diff overlay.
pub const TRUE_POSITIVE: [u8; 4] = [40, 200, 80, 150];
/// Predicted a class the label does not have.
pub const FALSE_POSITIVE: [u8; 4] = [255, 60, 40, 230];
/// Missed a labelled class.
pub const FALSE_NEGATIVE: [u8; 4] = [40, 140, 255, 230];
/// A selected confusion cell.
pub const SELECTED_CELL: [u8; 4] = [255, 230, 0, 255];

/// RGBA overlay (transparent where nothing is shown): true positives of foreground classes green,
/// false positives red (predicted foreground where the label says otherwise), false negatives blue
/// (labelled foreground predicted otherwise); a `Cell` filter shows only its pixels, in yellow.
pub fn diff_overlay(labels: &Labels, prediction: &Labels, filter: DiffFilter) -> Vec<u8> {
    let mut out = vec![0u8; labels.pixels().len() * 4];
    for ((px, &g), &p) in out.chunks_exact_mut(4).zip(labels.pixels()).zip(prediction.pixels()) {
        let color = match filter {
            DiffFilter::Cell(a, b) => (g == a && p == b).then_some(SELECTED_CELL),
            DiffFilter::Class(c) if g != c && p != c => None,
            _ => {
                if g == p {
                    (g != 0).then_some(TRUE_POSITIVE)
                } else if p != 0 && (matches!(filter, DiffFilter::All) || filter == DiffFilter::Class(p)) {
                    Some(FALSE_POSITIVE)
                } else if g != 0 {
                    Some(FALSE_NEGATIVE)
                } else {
                    None
                }
            }
        };
        if let Some(c) = color {
            px.copy_from_slice(&c);
        }
    }
    out
}

/// RGBA overlay of pixels where two prediction sets disagree (magenta), and their count.
pub fn disagreement_overlay(a: &Labels, b: &Labels) -> (Vec<u8>, u64) {
    let mut out = vec![0u8; a.pixels().len() * 4];
    let mut n = 0;
    for ((px, &x), &y) in out.chunks_exact_mut(4).zip(a.pixels()).zip(b.pixels()) {
        if x != y {
            px.copy_from_slice(&[255, 0, 255, 230]);
            n += 1;
        }
    }
    (out, n)
}

/// Bounding box `(x, y, w, h)` of the largest 8-connected group of pixels for which `selected`
/// holds (the error region a relabel issue is pinned to).
pub fn largest_region(
    labels: &Labels,
    prediction: &Labels,
    selected: impl Fn(u8, u8) -> bool,
) -> Option<(u32, u32, u32, u32)> {
    let w = labels.width();
    let mask: Vec<u8> = labels.pixels().iter().zip(prediction.pixels()).map(|(&g, &p)| selected(g, p) as u8).collect();
    let plane = raster::Plane::from_pixels(w, labels.height(), mask)?;
    let (mut best, mut best_area) = (None, 0u32);
    let ids = plane.pixels();
    let mut seen = vec![false; ids.len()];
    for start in 0..ids.len() {
        if ids[start] == 0 || seen[start] {
            continue;
        }
        let (mut x0, mut y0, mut x1, mut y1, mut area) = (u32::MAX, u32::MAX, 0, 0, 0u32);
        let mut stack = vec![start];
        seen[start] = true;
        while let Some(i) = stack.pop() {
            let (x, y) = ((i % w as usize) as u32, (i / w as usize) as u32);
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
            area += 1;
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if nx < 0 || ny < 0 || nx >= w as i64 || ny >= labels.height() as i64 {
                        continue;
                    }
                    let j = (ny as usize) * w as usize + nx as usize;
                    if ids[j] != 0 && !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        if area > best_area {
            best_area = area;
            best = Some((x0, y0, x1 - x0 + 1, y1 - y0 + 1));
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::raster::Plane;

    #[test]
    fn frame_errors_and_overlays() {
        let g = Plane::from_pixels(4, 1, vec![0u8, 1, 1, 2]).unwrap();
        let p = Plane::from_pixels(4, 1, vec![1u8, 1, 0, 2]).unwrap();
        let e = FrameErrors::compute(&g, &p, 3).unwrap();
        assert_eq!((e.false_positives, e.false_negatives), (1, 1));
        let o = diff_overlay(&g, &p, DiffFilter::All);
        assert_eq!(&o[0..4], &FALSE_POSITIVE);
        assert_eq!(&o[4..8], &TRUE_POSITIVE);
        assert_eq!(&o[8..12], &FALSE_NEGATIVE);
        let cell = diff_overlay(&g, &p, DiffFilter::Cell(1, 0));
        assert_eq!(&cell[8..12], &SELECTED_CELL);
        assert_eq!(&cell[0..4], &[0, 0, 0, 0]);
        let class2 = diff_overlay(&g, &p, DiffFilter::Class(2));
        assert_eq!(&class2[12..16], &TRUE_POSITIVE);
        assert_eq!(&class2[0..4], &[0, 0, 0, 0], "class-1 error hidden");
        let (_, n) = disagreement_overlay(&g, &p);
        assert_eq!(n, 2);
    }

    #[test]
    fn largest_error_region_box() {
        let g = Plane::from_pixels(5, 3, vec![0u8; 15]).unwrap();
        let p = Plane::from_pixels(5, 3, vec![1u8, 0, 0, 2, 2, 0, 0, 0, 2, 2, 0, 0, 0, 0, 0]).unwrap();
        assert_eq!(largest_region(&g, &p, |a, b| a != b), Some((3, 0, 2, 2)));
        assert_eq!(largest_region(&g, &g, |a, b| a != b), None);
    }
}
