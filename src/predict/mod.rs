//! What every pre-labeller shares, whatever the model: a per-pixel [`Prediction`] with confidence
//! and margin, the [`FramePredictor`] trait, storage inside the dataset ([`store`]) and the batch
//! runner ([`batch`]). The models themselves: the pixel forest ([`forest`]) and the networks
//! ([`network`]); promptable segmentation with SAM-family ONNX models ([`segment`]). Copying a prediction into the labels is an edit: see [`crate::edit::accept`].

pub mod batch;
pub mod forest;
pub mod network;
pub mod segment;
pub mod store;
pub mod uncertainty;

pub use batch::{ApplyScope, BatchOptions, BatchReport, run_batch};
pub use store::{StoredPrediction, check_model_name};
pub use uncertainty::{Uncertainty, UncertaintyKey};

use crate::base::jobs::Cancel;
use crate::base::raster::{Gray8, Labels};
use crate::dataset::FrameData;

/// A model's answer for one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Prediction {
    /// Most probable class per pixel.
    pub labels: Labels,
    /// Top-class probability per pixel, 0..=255 for 0..=1.
    pub confidence: Gray8,
    /// Gap between the top two probabilities, 0..=255 for 0..=1.
    pub margin: Gray8,
    /// The whole frame's uncertainty from the full-precision probabilities (`None` for a
    /// prediction that has no probabilities, such as a stored set accepted as it is).
    pub uncertainty: Option<Uncertainty>,
}

impl Prediction {
    /// A `w`-wide prediction from literal class ids and confidences (margin = confidence): tests.
    #[cfg(test)]
    pub(crate) fn from_literal(classes: &[u8], confidence: &[u8], w: u32) -> Self {
        let h = classes.len() as u32 / w;
        let c = crate::base::raster::Plane::from_pixels(w, h, confidence.to_vec()).unwrap();
        let labels = crate::base::raster::Plane::from_pixels(w, h, classes.to_vec()).unwrap();
        Self { labels, margin: c.clone(), confidence: c, uncertainty: None }
    }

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

/// Anything that predicts a frame (the pixel forest here; networks plug in the same way).
pub trait FramePredictor: Sync {
    /// Predicts one decoded frame.
    fn predict(&self, frame: &FrameData, cancel: &Cancel) -> Result<Prediction, String>;
}
