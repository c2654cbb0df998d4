//! Learn while labelling: a random-forest pixel classifier on multi-scale RGB + thermal features,
//! trained from the annotator's scribbles (and, on request, from labels already submitted or
//! verified), used as the out-of-the-box pre-labeller.
//!
//! Scribbles are a layer apart from the label: same size as the frame, [`NOT_ANNOTATED`] (255)
//! where nothing was drawn, otherwise a class id. The GUI keeps them in
//! `<split>/scribbles/<frame>.png`, which is also what `learn --scribbles stored` reads.

mod classifier;
pub mod features;
pub mod recipe;
mod samples;
pub mod select;
mod sources;
pub mod strokes;
pub mod suggest;
pub mod trees;

use std::path::PathBuf;

use crate::base::raster::RasterError;
pub use classifier::{Classifier, DEFAULT_MAX_PER_CLASS, TrainingInfo};
pub use features::{FeatureConfig, FeatureStack, Modalities, Quantizer, ThermalInput};
pub use recipe::TrainingSet;
pub use samples::Samples;
pub use sources::{AnnotationSource, protocol_scribbles, read_scribbles, save_scribbles};
pub use trees::{Forest, ForestParams};

/// Scribble value meaning "not annotated".
pub const NOT_ANNOTATED: u8 = 255;

/// Errors of training, prediction and model files.
#[derive(Debug, thiserror::Error)]
pub enum LearnError {
    /// Feature computation failed.
    #[error(transparent)]
    Features(#[from] features::FeatureError),
    /// Training failed.
    #[error(transparent)]
    Forest(#[from] trees::ForestError),
    /// The model does not fit the frame or the class set.
    #[error("{0}")]
    Mismatch(String),
    /// Reading or writing a model file failed.
    #[error("cannot access model file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A model file is damaged or not a model file.
    #[error("{path} is not a valid rgbt-label forest model: {reason}")]
    BadModel {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A scribble image could not be used.
    #[error(transparent)]
    Raster(#[from] RasterError),
    /// The job was cancelled.
    #[error("cancelled")]
    Cancelled,
}

impl LearnError {
    /// True for a cancelled job (not worth reporting as a failure).
    pub fn is_cancelled(&self) -> bool {
        matches!(
            self,
            LearnError::Cancelled
                | LearnError::Features(features::FeatureError::Cancelled)
                | LearnError::Forest(trees::ForestError::Cancelled)
        )
    }
}
