//! Prediction sets for review: discovering the ones stored in a dataset
//! (`<split>/predictions/<NAME>/<frame>.png`) or pairing a folder of PNGs with the frames, per-frame
//! error counts, and the error and disagreement overlays of review mode.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::Serialize;

use crate::base::raster::{self, Labels};
use crate::dataset::Dataset;
use crate::eval::evaluate::{EvalSize, at_comparison_size};
use crate::eval::metrics::{Confusion, Convention};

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
        let Ok(entries) = std::fs::read_dir(crate::dataset::store::predictions_dir(&f.split_dir())) else { continue };
        for e in entries.flatten() {
            let dir = e.path();
            if !dir.is_dir() {
                continue;
            }
            let name = e.file_name().to_string_lossy().into_owned();
            let (file, _) = f.prediction_paths(&name);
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
    Ok(crate::eval::metrics::resize_nearest(&pred, width, height))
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

/// Errors of every frame that has labels and a prediction, compared at `size` (the papers' and
/// `eval`'s default is the prediction's size), in parallel; `None` where either is missing, `Err`
/// where a file is bad.
pub fn evaluate_set(
    dataset: &Dataset,
    set: &PredictionSet,
    size: EvalSize,
) -> Vec<Option<Result<FrameErrors, String>>> {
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
                let labels = raster::read_labels(&frame.label_path(), max).map_err(|e| e.to_string())?;
                let pred = raster::read_labels(file, max).map_err(|e| e.to_string())?;
                let (pred, labels) = at_comparison_size(pred, labels, size, file, &frame.label_path())?;
                FrameErrors::compute(&labels, &pred, classes)
            })())
        })
        .collect()
}

/// Pixels where sets `a` and `b` disagree, per frame (`None` where either has no prediction or a
/// file is bad), at the label's size, in parallel.
pub fn disagreement_counts(dataset: &Dataset, a: &PredictionSet, b: &PredictionSet) -> Vec<Option<u64>> {
    let classes = dataset.classes().len();
    (0..dataset.frames().len())
        .into_par_iter()
        .map(|i| {
            let (fa, fb) = (a.files.get(i)?.as_ref()?, b.files.get(i)?.as_ref()?);
            let (w, h) = raster::read_png_header(&dataset.frames()[i].label_path())
                .or_else(|_| raster::read_png_header(fa))
                .map(|(w, h, _)| (w, h))
                .ok()?;
            let pa = load_prediction(fa, w, h, classes).ok()?;
            let pb = load_prediction(fb, w, h, classes).ok()?;
            Some(pa.pixels().iter().zip(pb.pixels()).filter(|(x, y)| x != y).count() as u64)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::raster::Plane;

    #[test]
    fn frame_errors_count_false_positives_and_negatives() {
        let g = Plane::from_pixels(4, 1, vec![0u8, 1, 1, 2]).unwrap();
        let p = Plane::from_pixels(4, 1, vec![1u8, 1, 0, 2]).unwrap();
        let e = FrameErrors::compute(&g, &p, 3).unwrap();
        assert_eq!((e.false_positives, e.false_negatives), (1, 1));
    }
}
