//! What every pre-labeller shares, whatever the model: a per-pixel [`Prediction`] with confidence
//! and margin, "accept prediction" into the label (as one undo step, with a confidence threshold,
//! a class choice and a background-only variant), storage inside the dataset
//! (`<split>/predictions/<MODEL>/<frame>.png` plus `confidence/<frame>.png`, which model review and
//! `eval --pred-set` read), and the batch runner behind `prelabel` and the GUI's "apply to frames",
//! which overlaps decoding with prediction, skips finished frames and stops cleanly on cancel.

use std::path::{Path, PathBuf};
use std::sync::mpsc::sync_channel;

use crate::dataset::{Dataset, FrameData, FrameEntry};
use crate::jobs::{Cancel, Progress};
use crate::paint::{self, Gesture, PaintRule, PixelRect};
use crate::raster::{self, Gray8, Labels, Plane, RasterError};

/// A model's answer for one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Prediction {
    /// Most probable class per pixel.
    pub labels: Labels,
    /// Top-class probability per pixel, 0..=255 for 0..=1.
    pub confidence: Gray8,
    /// Gap between the top two probabilities, 0..=255 for 0..=1.
    pub margin: Gray8,
}

impl Prediction {
    /// Frame size.
    pub fn size(&self) -> (u32, u32) {
        self.labels.size()
    }

    /// RGBA heat map of uncertainty (1 - confidence): transparent where the model is sure, yellow to
    /// red where it is not. Pixels below `threshold` (0..1 confidence) are drawn opaque magenta.
    pub fn uncertainty_rgba(&self, threshold: f32) -> Vec<u8> {
        let cut = (threshold.clamp(0.0, 1.0) * 255.0).round() as u8;
        self.confidence
            .pixels()
            .iter()
            .flat_map(|&c| {
                let u = 255 - c;
                if c < cut {
                    [255, 0, 255, 230]
                } else {
                    [255, 255u8.saturating_sub(u.saturating_mul(2)), 0, u.saturating_mul(3).min(220)]
                }
            })
            .collect()
    }
}

/// Which predicted pixels "accept" copies into the label.
#[derive(Clone, Debug, PartialEq)]
pub struct AcceptOptions {
    /// Only pixels whose confidence is at least this (0..1).
    pub min_confidence: f32,
    /// Only these predicted classes (indexed by id); `None` accepts every class.
    pub classes: Option<Vec<bool>>,
    /// Only where the label is still background.
    pub only_background: bool,
}

impl Default for AcceptOptions {
    fn default() -> Self {
        Self { min_confidence: 0.0, classes: None, only_background: false }
    }
}

/// Copies the prediction into `labels` where `options` and `rule` allow; the change joins
/// `gesture`. Returns the area that changed (`None` when nothing did or the sizes differ).
pub fn accept(
    labels: &mut Labels,
    gesture: &mut Gesture,
    prediction: &Prediction,
    options: &AcceptOptions,
    rule: &PaintRule,
) -> Option<PixelRect> {
    if prediction.size() != labels.size() {
        return None;
    }
    let cut = (options.min_confidence.clamp(0.0, 1.0) * 255.0).round() as u8;
    let current = labels.clone();
    let (w, h) = labels.size();
    paint::paint_pixels(labels, gesture, PixelRect::full(w, h), rule, |i| {
        let class = prediction.labels.pixels()[i];
        let sure = prediction.confidence.pixels()[i] >= cut;
        let wanted = options.classes.as_ref().is_none_or(|c| c.get(class as usize).copied().unwrap_or(false));
        let free = !options.only_background || current.pixels()[i] == 0;
        (sure && wanted && free).then_some(class)
    })
}

/// The folder holding a split's frames' predictions by `model`.
pub fn split_dir(entry: &FrameEntry) -> PathBuf {
    entry.label_path.parent().and_then(Path::parent).unwrap_or(Path::new(".")).to_owned()
}

/// Where `model`'s prediction and confidence for `entry` are stored.
pub fn stored_paths(entry: &FrameEntry, model: &str) -> (PathBuf, PathBuf) {
    let dir = split_dir(entry).join("predictions").join(model);
    let file = format!("{}.png", entry.name);
    (dir.join(&file), dir.join("confidence").join(file))
}

/// Checks that a model name can be a folder name.
pub fn check_model_name(model: &str) -> Result<(), String> {
    let ok = !model.is_empty()
        && model.len() <= 64
        && model.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        && !model.starts_with('.');
    if ok { Ok(()) } else { Err(format!("model name {model:?}: use 1-64 letters, digits, '-', '_' or '.'")) }
}

/// Writes a prediction atomically: confidence first, then labels, so that a label file present
/// means the frame is complete (what resuming checks).
pub fn save(entry: &FrameEntry, model: &str, prediction: &Prediction) -> Result<(), RasterError> {
    let (labels, confidence) = stored_paths(entry, model);
    for p in [&labels, &confidence] {
        if let Some(dir) = p.parent() {
            std::fs::create_dir_all(dir).map_err(|source| RasterError::Write { path: dir.to_owned(), source })?;
        }
    }
    raster::save_gray8(&confidence, &prediction.confidence)?;
    raster::save_labels(&labels, &prediction.labels)
}

/// A prediction as stored on disk: class ids and confidence (the margin is not stored).
#[derive(Clone, Debug, PartialEq)]
pub struct StoredPrediction {
    /// Most probable class per pixel.
    pub labels: Labels,
    /// Top-class probability per pixel, 0..=255 for 0..=1.
    pub confidence: Gray8,
}

/// Reads a stored prediction (confidence defaults to 255 where its file is absent).
pub fn load(entry: &FrameEntry, model: &str, classes: usize) -> Result<Option<StoredPrediction>, RasterError> {
    let (labels_path, confidence_path) = stored_paths(entry, model);
    if !labels_path.exists() {
        return Ok(None);
    }
    let max = u8::try_from(classes.saturating_sub(1)).unwrap_or(u8::MAX);
    let labels = raster::read_labels(&labels_path, max)?;
    let (w, h) = labels.size();
    let confidence = if confidence_path.exists() {
        let c = raster::read_gray8(&confidence_path)?;
        if c.size() != (w, h) {
            return Err(RasterError::Format {
                path: confidence_path,
                found: format!("{}x{}", c.width(), c.height()),
                expected: "the size of its prediction",
            });
        }
        c
    } else {
        Plane::filled(w, h, 255)
    };
    Ok(Some(StoredPrediction { labels, confidence }))
}

/// Anything that predicts a frame (the pixel forest here; networks plug in the same way).
pub trait FramePredictor: Sync {
    /// Predicts one decoded frame.
    fn predict(&self, frame: &FrameData, cancel: &Cancel) -> Result<Prediction, String>;
}

/// Options of a batch run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BatchOptions {
    /// Predict frames that already have a stored prediction again.
    pub overwrite: bool,
    /// `(i, n)`: only every n-th frame starting at i (0-based), for cluster job arrays.
    pub shard: Option<(usize, usize)>,
}

/// What a batch run did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BatchReport {
    /// Frames predicted and stored.
    pub done: usize,
    /// Frames skipped because a prediction was already stored.
    pub skipped: usize,
    /// `frame: error` for each failure (the run goes on).
    pub failed: Vec<String>,
    /// The run was cancelled before the end.
    pub cancelled: bool,
}

/// Predicts `frames` (dataset indices) with `predictor` and stores the results as `model`. A decoder
/// thread reads the next frames while the current one is predicted. `progress` counts frames.
pub fn run_batch(
    dataset: &Dataset,
    frames: &[usize],
    model: &str,
    predictor: &dyn FramePredictor,
    options: &BatchOptions,
    cancel: &Cancel,
    progress: &Progress,
) -> BatchReport {
    let mut report = BatchReport::default();
    let chosen: Vec<usize> = match options.shard {
        Some((i, n)) if n > 0 => {
            frames.iter().copied().enumerate().filter(|(k, _)| k % n == i).map(|(_, f)| f).collect()
        }
        _ => frames.to_vec(),
    };
    let mut todo = Vec::new();
    for &i in &chosen {
        let Ok(entry) = dataset.frame(i) else { continue };
        if !options.overwrite && stored_paths(entry, model).0.exists() {
            report.skipped += 1;
        } else {
            todo.push(i);
        }
    }
    progress.set_total(chosen.len() as u64);
    progress.add(report.skipped as u64);
    let (tx, rx) = sync_channel::<(usize, Result<FrameData, String>)>(2);
    std::thread::scope(|scope| {
        let decoder = std::thread::Builder::new().name("prelabel-decode".into()).spawn_scoped(scope, || {
            for &i in &todo {
                if cancel.is_cancelled() {
                    break;
                }
                let data = dataset.load_frame(i).map_err(|e| e.to_string());
                if tx.send((i, data)).is_err() {
                    break;
                }
            }
            drop(tx);
        });
        if let Err(e) = decoder {
            report.failed.push(format!("cannot start the decoder thread: {e}"));
            return;
        }
        for (i, data) in rx.iter() {
            if cancel.is_cancelled() {
                break;
            }
            let name = dataset.frames()[i].name.clone();
            let result = data.and_then(|d| predictor.predict(&d, cancel)).and_then(|p| {
                if cancel.is_cancelled() {
                    return Err("cancelled".into());
                }
                save(&dataset.frames()[i], model, &p).map_err(|e| e.to_string())
            });
            match result {
                Ok(()) => report.done += 1,
                Err(_) if cancel.is_cancelled() => break,
                Err(e) => report.failed.push(format!("{name}: {e}")),
            }
            progress.add(1);
        }
        // Dropping the receiver ends the decoder at its next send.
        drop(rx);
    });
    report.cancelled = cancel.is_cancelled() && report.done + report.skipped + report.failed.len() < chosen.len();
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prediction(classes: &[u8], confidence: &[u8], w: u32) -> Prediction {
        let h = classes.len() as u32 / w;
        let c = Plane::from_pixels(w, h, confidence.to_vec()).unwrap();
        Prediction { labels: Plane::from_pixels(w, h, classes.to_vec()).unwrap(), margin: c.clone(), confidence: c }
    }

    #[test]
    fn accept_honours_threshold_classes_background_and_protection() {
        let p = prediction(&[1, 2, 3, 1, 2, 3], &[255, 100, 255, 255, 255, 255], 3);
        let start = Plane::from_pixels(3, 2, vec![0, 0, 0, 4, 0, 4]).unwrap();
        let run = |options: AcceptOptions, rule: PaintRule| {
            let mut l = start.clone();
            let mut g = Gesture::new(&l);
            accept(&mut l, &mut g, &p, &options, &rule);
            l.into_pixels()
        };
        assert_eq!(run(AcceptOptions::default(), PaintRule::default()), vec![1, 2, 3, 1, 2, 3]);
        let sure = AcceptOptions { min_confidence: 0.5, ..AcceptOptions::default() };
        assert_eq!(run(sure, PaintRule::default()), vec![1, 0, 3, 1, 2, 3]);
        let only_1 = AcceptOptions { classes: Some(vec![false, true]), ..AcceptOptions::default() };
        assert_eq!(run(only_1, PaintRule::default()), vec![1, 0, 0, 1, 0, 4]);
        let bg = AcceptOptions { only_background: true, ..AcceptOptions::default() };
        assert_eq!(run(bg, PaintRule::default()), vec![1, 2, 3, 4, 2, 4]);
        let mut protect = PaintRule::default();
        protect.protected[4] = true;
        assert_eq!(run(AcceptOptions::default(), protect), vec![1, 2, 3, 4, 2, 4]);
    }

    #[test]
    fn accept_is_one_undoable_edit() {
        let p = prediction(&[1; 200 * 100], &[255; 200 * 100], 200);
        let mut l = Plane::filled(200, 100, 0u8);
        let mut g = Gesture::new(&l);
        assert!(accept(&mut l, &mut g, &p, &AcceptOptions::default(), &PaintRule::default()).is_some());
        let edit = g.finish(&l).unwrap();
        assert!(l.pixels().iter().all(|&v| v == 1));
        edit.undo(&mut l);
        assert!(l.pixels().iter().all(|&v| v == 0));
    }

    #[test]
    fn saved_predictions_load_back_and_names_are_checked() {
        let dir = tempfile::tempdir().unwrap();
        let entry = FrameEntry {
            name: "f1".into(),
            split: "test".into(),
            rgb: None,
            thermal: None,
            thermal_raw: None,
            depth: None,
            label_path: dir.path().join("test/labels/f1.png"),
            labelled: false,
        };
        let p = prediction(&[0, 1, 2, 3], &[10, 20, 30, 40], 2);
        save(&entry, "forest", &p).unwrap();
        let back = load(&entry, "forest", 5).unwrap().unwrap();
        assert_eq!(back.labels, p.labels);
        assert_eq!(back.confidence, p.confidence);
        assert!(dir.path().join("test/predictions/forest/confidence/f1.png").exists());
        assert!(load(&entry, "other", 5).unwrap().is_none());
        assert!(check_model_name("forest-v2.1").is_ok());
        for bad in ["", "../x", "a/b", ".hidden"] {
            assert!(check_model_name(bad).is_err(), "{bad}");
        }
    }
}
