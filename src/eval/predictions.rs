//! Prediction sets for review: discovering the ones stored in a dataset
//! (`<split>/predictions/<NAME>/<frame>.png`) or pairing a folder of PNGs with the frames, per-frame
//! error counts, and the error and disagreement overlays of review mode.

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::Serialize;

use crate::base::raster::{self, Labels};
use crate::dataset::Dataset;
use crate::dataset::index::Session;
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
    let mut by_split: BTreeMap<PathBuf, Vec<usize>> = BTreeMap::new();
    for (i, f) in dataset.frames().iter().enumerate() {
        by_split.entry(f.split_dir()).or_default().push(i);
    }
    // One listing per split and set: a read_dir and a stat per frame took seconds at 100,000.
    for (split_dir, frames) in by_split {
        let Ok(entries) = std::fs::read_dir(crate::dataset::store::predictions_dir(&split_dir)) else { continue };
        for e in entries.flatten() {
            // A set may be a symlink to a folder elsewhere (a shared drive's predictions).
            if !e.file_type().is_ok_and(|t| t.is_dir() || (t.is_symlink() && e.path().is_dir())) {
                continue;
            }
            let name = e.file_name().to_string_lossy().into_owned();
            let Ok(listing) = std::fs::read_dir(e.path()) else { continue };
            let stored: HashSet<String> = listing.flatten().filter_map(|f| f.file_name().into_string().ok()).collect();
            for &i in &frames {
                let (file, _) = dataset.frames()[i].prediction_paths(&name);
                if file.file_name().and_then(|f| f.to_str()).is_some_and(|f| stored.contains(f)) {
                    sets.entry(name.clone()).or_insert_with(|| vec![None; n])[i] = Some(file);
                }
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
        Ok(Self::from_confusion(cf))
    }

    /// The errors a frame's confusion matrix shows.
    pub fn from_confusion(cf: Confusion) -> Self {
        let classes = cf.classes();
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
        Self {
            miou: cf.frame_iou(),
            per_class_iou: cf.iou(Convention::Rtfnet),
            confusion: cf,
            false_positives: fp,
            false_negatives: fneg,
        }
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
    evaluate_set_indexed(dataset, set, size, dataset.index_session().as_ref())
}

/// [`evaluate_set`] with the dataset's index: a frame whose label and prediction files are
/// unchanged takes its confusion matrix from there instead of decoding both.
pub fn evaluate_set_indexed(
    dataset: &Dataset,
    set: &PredictionSet,
    size: EvalSize,
    index: Option<&Session>,
) -> Vec<Option<Result<FrameErrors, String>>> {
    let classes = dataset.classes().len();
    let max = dataset.classes().max_id();
    // Everything the matrix depends on besides the two files.
    let tag = format!("frame-confusion-v1/{size:?}/{classes}/{max}");
    dataset
        .frames()
        .par_iter()
        .zip(set.files.par_iter())
        .map(|(frame, file)| {
            let file = file.as_ref()?;
            if !frame.labelled {
                return None;
            }
            let label_path = frame.label_path();
            let compute = || {
                let labels = raster::read_labels(&label_path, max).map_err(|e| e.to_string())?;
                let pred = raster::read_labels(file, max).map_err(|e| e.to_string())?;
                let (pred, labels) = at_comparison_size(pred, labels, size, file, &label_path)?;
                FrameErrors::compute(&labels, &pred, classes)
            };
            let Some(index) = index else { return Some(compute()) };
            let counts = index.derived(&[file, &label_path], &tag, || compute().map(|e| e.confusion.counts().to_vec()));
            Some(counts.and_then(|counts| match Confusion::from_counts(classes, counts) {
                Some(cf) => Ok(FrameErrors::from_confusion(cf)),
                // A stored matrix of another shape (a damaged index): counted again.
                None => compute(),
            }))
        })
        .collect()
}

/// Pixels where sets `a` and `b` disagree, per frame (`None` where either has no prediction or a
/// file is bad), at the label's size, in parallel.
/// Counts already made are taken from the dataset's `index` while both files and the label are
/// unchanged.
pub fn disagreement_counts(
    dataset: &Dataset,
    a: &PredictionSet,
    b: &PredictionSet,
    index: Option<&Session>,
) -> Vec<Option<u64>> {
    let classes = dataset.classes().len();
    let tag = format!("disagreement-v1/{classes}");
    (0..dataset.frames().len())
        .into_par_iter()
        .map(|i| {
            let (fa, fb) = (a.files.get(i)?.as_ref()?, b.files.get(i)?.as_ref()?);
            let label_path = dataset.frames()[i].label_path();
            let count = || -> Result<u64, ()> {
                let (w, h) = raster::read_png_header(&label_path)
                    .or_else(|_| raster::read_png_header(fa))
                    .map(|(w, h, _)| (w, h))
                    .map_err(drop)?;
                let pa = load_prediction(fa, w, h, classes).map_err(drop)?;
                let pb = load_prediction(fb, w, h, classes).map_err(drop)?;
                Ok(pa.pixels().iter().zip(pb.pixels()).filter(|(x, y)| x != y).count() as u64)
            };
            match index {
                // The label only sets the size compared at; a frame without one compares at A's.
                Some(index) if label_path.is_file() => index.derived(&[fa, fb, &label_path], &tag, count).ok(),
                Some(index) => index.derived(&[fa, fb], &tag, count).ok(),
                None => count().ok(),
            }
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

    /// Sets a file's mtime ten minutes back, as files saved earlier have (the index records only
    /// settled files).
    fn age(path: &Path) {
        let t = std::time::SystemTime::now() - std::time::Duration::from_secs(600);
        std::fs::File::open(path).unwrap().set_modified(t).unwrap();
    }

    #[test]
    fn stored_sets_are_found_and_their_errors_through_the_index_are_the_errors_of_the_files() {
        let dir = tempfile::tempdir().unwrap();
        let cache = tempfile::tempdir().unwrap();
        let opts = crate::dataset::synth::SynthOptions { frames: 5, width: 24, height: 16, seed: 3 };
        crate::dataset::synth::generate(dir.path(), &opts).unwrap();
        let d = Dataset::open(dir.path()).unwrap();
        for (i, f) in d.frames().iter().enumerate() {
            let (file, _) = f.prediction_paths("net");
            std::fs::create_dir_all(file.parent().unwrap()).unwrap();
            // Frame 0 is left unpredicted; the others predict "all background" or their labels.
            if i > 0 {
                let pred = if i % 2 == 0 {
                    Plane::filled(24, 16, 0u8)
                } else {
                    raster::read_labels(&f.label_path(), 9).unwrap()
                };
                raster::save_labels(&file, &pred).unwrap();
                age(&file);
            }
            age(&f.label_path());
        }
        let sets = discover(&d);
        assert_eq!(sets.len(), 1);
        assert_eq!(sets[0].files.iter().map(Option::is_some).collect::<Vec<_>>(), [false, true, true, true, true]);
        let summary = |errors: &[Option<Result<FrameErrors, String>>]| -> Vec<Option<(u64, u64, Vec<u64>)>> {
            errors
                .iter()
                .map(|e| {
                    e.as_ref()
                        .map(|e| e.as_ref().unwrap())
                        .map(|e| (e.false_positives, e.false_negatives, e.confusion.counts().to_vec()))
                })
                .collect()
        };
        let plain = summary(&evaluate_set_indexed(&d, &sets[0], EvalSize::Prediction, None));
        let session = || Session::open(cache.path(), dir.path());
        for _ in 0..2 {
            let s = session();
            assert_eq!(summary(&evaluate_set_indexed(&d, &sets[0], EvalSize::Prediction, Some(&s))), plain);
        }
        assert_eq!(session().counts().hits, 0, "nothing looked up yet");
        let s = session();
        evaluate_set_indexed(&d, &sets[0], EvalSize::Prediction, Some(&s));
        assert_eq!((s.counts().hits, s.counts().misses), (4, 0), "every frame's matrix from the index");
        drop(s);
        // A prediction rewritten in place behind the index's back (the folder's mtime unchanged).
        let file = sets[0].files[1].clone().unwrap();
        let other = dir.path().join("ones.png");
        raster::save_labels(&other, &Plane::filled(24, 16, 1u8)).unwrap();
        std::fs::write(&file, std::fs::read(&other).unwrap()).unwrap();
        age(&file);
        let changed = summary(&evaluate_set_indexed(&d, &sets[0], EvalSize::Prediction, None));
        assert_ne!(changed, plain);
        let s = session();
        assert_eq!(summary(&evaluate_set_indexed(&d, &sets[0], EvalSize::Prediction, Some(&s))), changed);
        assert_eq!(s.counts().misses, 1);
    }

    #[cfg(unix)]
    #[test]
    fn a_set_that_is_a_symlink_to_a_folder_is_found_and_a_symlink_to_a_file_is_not() {
        let dir = tempfile::tempdir().unwrap();
        let elsewhere = tempfile::tempdir().unwrap();
        let opts = crate::dataset::synth::SynthOptions { frames: 3, width: 24, height: 16, seed: 5 };
        crate::dataset::synth::generate(dir.path(), &opts).unwrap();
        let d = Dataset::open(dir.path()).unwrap();
        let f = &d.frames()[1];
        let (file, _) = f.prediction_paths("linked");
        let predictions = file.parent().unwrap().parent().unwrap().to_owned();
        std::fs::create_dir_all(&predictions).unwrap();
        raster::save_labels(&elsewhere.path().join(file.file_name().unwrap()), &Plane::filled(24, 16, 0u8)).unwrap();
        std::os::unix::fs::symlink(elsewhere.path(), predictions.join("linked")).unwrap();
        std::os::unix::fs::symlink(elsewhere.path().join(file.file_name().unwrap()), predictions.join("a-file"))
            .unwrap();
        let sets = discover(&d);
        assert_eq!(sets.iter().map(|s| s.name.as_str()).collect::<Vec<_>>(), ["linked"]);
        assert_eq!(sets[0].files.iter().map(Option::is_some).collect::<Vec<_>>(), [false, true, false]);
    }
}
