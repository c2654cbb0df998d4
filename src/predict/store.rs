//! Stored predictions inside the dataset (`<split>/predictions/<MODEL>/<frame>.png` plus
//! `confidence/<frame>.png`, paths from [`crate::dataset::store`]), which model review,
//! `eval --pred-set` and resumed batch runs read.

use crate::base::raster::{self, Gray8, Labels, Plane, RasterError};
use crate::dataset::FrameEntry;

use super::Prediction;

/// Checks that a model name can be a folder name.
pub fn check_model_name(model: &str) -> Result<(), String> {
    let ok = !model.is_empty()
        && model.len() <= 64
        && model.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        && !model.starts_with('.');
    if ok { Ok(()) } else { Err(format!("model name {model:?}: use 1-64 letters, digits, '-', '_' or '.'")) }
}

/// Writes a prediction atomically: confidence and uncertainty first, then labels, so that a label
/// file present means the frame is complete (what resuming checks).
pub fn save(entry: &FrameEntry, model: &str, prediction: &Prediction) -> Result<(), RasterError> {
    let (labels, confidence) = entry.prediction_paths(model);
    for p in [&labels, &confidence] {
        if let Some(dir) = p.parent() {
            std::fs::create_dir_all(dir).map_err(|source| RasterError::Write { path: dir.to_owned(), source })?;
        }
    }
    raster::save_gray8(&confidence, &prediction.confidence)?;
    super::uncertainty::save(entry, model, prediction.uncertainty.as_ref())
        .map_err(|source| RasterError::Write { path: entry.uncertainty_path(model), source })?;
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
    let (labels_path, confidence_path) = entry.prediction_paths(model);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saved_predictions_load_back_and_names_are_checked() {
        let dir = tempfile::tempdir().unwrap();
        let entry = FrameEntry::bare(dir.path(), "test", "f1");
        let p = Prediction::from_literal(&[0, 1, 2, 3], &[10, 20, 30, 40], 2);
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
