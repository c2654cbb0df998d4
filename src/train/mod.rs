//! Training a segmentation network on the dataset's own verified labels (issue #32): rgbt-label
//! prepares the data and drives, PyTorch trains. [`recipe`] picks the frames (verified only by
//! default) and the held-out frames (by sequence, never by random frames), [`prepare`] writes the run
//! folder (the network's inputs as pre-labelling computes them, the labels at network size, the
//! recipe, the initial weights as safetensors, the trainer's own Python sources), [`python`] finds
//! an interpreter with PyTorch, and [`run`] starts the trainer, scores every epoch's held-out
//! predictions with [`crate::eval`], and keeps the best checkpoint.
//!
//! The run folder:
//!
//! | path | what |
//! |---|---|
//! | `spec.json` | what the trainer reads: architecture, classes, frames, epochs, ... |
//! | `run.json` | the recipe, seed, versions, and every frame used with its label hash |
//! | `cache/<frame>.input.png`, `.label.png` | the inputs (RGBA: R, G, B, thermal) and labels at network size |
//! | `cache/rgb/<frame>.pt` | PSTNet's fusion stage: the frozen RGB stream's output, computed once by the trainer |
//! | `init.safetensors` | the initial weights, when given |
//! | `trainer/rgbt_trainer/` | the trainer's sources this run used |
//! | `val/epoch_NNN/`, `epochs/epoch_NNN.pth` | each epoch's held-out predictions and weights |
//! | `metrics.jsonl` | one line per epoch (epoch 0: the initial weights) |
//! | `model_best.pth` | the best held-out mIoU so far, the authors' key names, written atomically |
//! | `state.pt` | the trainer's resumable state |

pub mod prepare;
pub mod python;
pub mod recipe;
pub mod run;

use std::path::PathBuf;

/// What can go wrong preparing or running a training.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A choice of the recipe that cannot work (zero verified frames, no held-out frame left, ...).
    #[error("{0}")]
    Recipe(String),
    /// A frame could not be read or prepared.
    #[error("frame {frame}: {reason}")]
    Frame {
        /// The frame's name.
        frame: String,
        /// Why.
        reason: String,
    },
    /// A file of the run folder could not be written or read.
    #[error("{path}: {reason}")]
    File {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// No usable Python: what is missing and how to get it.
    #[error("{0}")]
    Python(String),
    /// The trainer reported an error or exited abnormally.
    #[error("the trainer failed: {0}")]
    Trainer(String),
}

impl TrainError {
    fn file(path: &std::path::Path, reason: impl std::fmt::Display) -> Self {
        TrainError::File { path: path.to_owned(), reason: reason.to_string() }
    }
}
