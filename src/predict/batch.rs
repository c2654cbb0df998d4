//! The batch runner behind `prelabel` and the GUI's "apply to frames": a decoder thread and a
//! writer thread overlap decoding and storing with prediction, finished frames are skipped
//! (resume, from one listing per split), shards split a run across machines, and cancel stops
//! cleanly between frames.

use std::collections::{BTreeMap, HashSet};
use std::path::PathBuf;
use std::sync::mpsc::sync_channel;
use std::time::{Duration, Instant};

use super::{FramePredictor, store};
use crate::base::jobs::{Cancel, Progress};
use crate::dataset::{Dataset, FrameData};

/// Which frames a batch run predicts, relative to the frame the user is on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ApplyScope {
    /// Every frame of the current frame's split.
    Split,
    /// Frames of that split without a label file.
    UnlabelledInSplit,
    /// Every frame of the dataset.
    All,
}

impl ApplyScope {
    /// The dataset indices in this scope when the user is on a frame of `split` (`None`: no frame
    /// open, so every split counts).
    pub fn frames(self, dataset: &Dataset, split: Option<&str>) -> Vec<usize> {
        dataset
            .frames()
            .iter()
            .enumerate()
            .filter(|(_, f)| {
                let in_split = split.is_none_or(|s| f.split == s);
                match self {
                    ApplyScope::Split => in_split,
                    ApplyScope::UnlabelledInSplit => in_split && !f.labelled,
                    ApplyScope::All => true,
                }
            })
            .map(|(i, _)| i)
            .collect()
    }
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
    /// Time spent in the predictor itself (the rest is decoding and storing not hidden behind it).
    pub predicting: Duration,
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
    // One listing per split's prediction folder instead of a stat per frame.
    let mut stored: BTreeMap<PathBuf, HashSet<std::ffi::OsString>> = BTreeMap::new();
    let mut todo = Vec::new();
    for &i in &chosen {
        let Ok(entry) = dataset.frame(i) else { continue };
        let path = entry.prediction_paths(model).0;
        let done = !options.overwrite
            && path.parent().is_some_and(|dir| {
                let names = stored.entry(dir.to_owned()).or_insert_with(|| {
                    std::fs::read_dir(dir).into_iter().flatten().flatten().map(|e| e.file_name()).collect()
                });
                path.file_name().is_some_and(|n| names.contains(n))
            });
        if done {
            report.skipped += 1;
        } else {
            todo.push(i);
        }
    }
    progress.set_total(chosen.len() as u64);
    progress.add(report.skipped as u64);
    let (tx, rx) = sync_channel::<(usize, Result<FrameData, String>)>(2);
    let (store_tx, store_rx) = sync_channel::<(usize, super::Prediction)>(2);
    std::thread::scope(|scope| {
        // Stores predictions while the next frame is predicted; reports what it stored.
        let writer = std::thread::Builder::new().name("prelabel-store".into()).spawn_scoped(scope, move || {
            let mut outcomes = Vec::new();
            for (i, prediction) in store_rx.iter() {
                let stored = store::save(&dataset.frames()[i], model, &prediction).map_err(|e| e.to_string());
                progress.add(1);
                outcomes.push((i, stored));
            }
            outcomes
        });
        let writer = match writer {
            Ok(w) => w,
            Err(e) => {
                report.failed.push(format!("cannot start the writer thread: {e}"));
                return;
            }
        };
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
            let result = data.and_then(|d| {
                let started = Instant::now();
                let p = predictor.predict(&d, cancel);
                report.predicting += started.elapsed();
                p
            });
            match result {
                Ok(_) if cancel.is_cancelled() => break,
                Ok(prediction) => {
                    if store_tx.send((i, prediction)).is_err() {
                        break;
                    }
                }
                Err(_) if cancel.is_cancelled() => break,
                Err(e) => {
                    report.failed.push(format!("{}: {e}", dataset.frames()[i].name));
                    progress.add(1);
                }
            }
        }
        // Dropping the receiver ends the decoder at its next send; closing the sender lets the
        // writer finish what it was given.
        drop(rx);
        drop(store_tx);
        for (i, stored) in writer.join().unwrap_or_default() {
            match stored {
                Ok(()) => report.done += 1,
                Err(e) => report.failed.push(format!("{}: {e}", dataset.frames()[i].name)),
            }
        }
    });
    report.cancelled = cancel.is_cancelled() && report.done + report.skipped + report.failed.len() < chosen.len();
    report
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::synth::{SynthOptions, generate};

    #[test]
    fn scopes_pick_the_split_its_unlabelled_frames_or_everything() {
        let dir = tempfile::tempdir().unwrap();
        generate(dir.path(), &SynthOptions { frames: 4, width: 16, height: 16, seed: 1 }).unwrap();
        let before = Dataset::open(dir.path()).unwrap();
        let test_split = before.frames().iter().position(|f| f.split == "test").unwrap();
        std::fs::remove_file(before.frames()[test_split].label_path()).unwrap();
        let d = Dataset::open(dir.path()).unwrap();
        let in_test: Vec<usize> = (0..4).filter(|&i| d.frames()[i].split == "test").collect();
        assert!(!in_test.is_empty() && in_test.len() < 4, "{in_test:?}");
        assert_eq!(ApplyScope::Split.frames(&d, Some("test")), in_test);
        assert_eq!(ApplyScope::UnlabelledInSplit.frames(&d, Some("test")), vec![test_split]);
        assert_eq!(ApplyScope::All.frames(&d, Some("test")), vec![0, 1, 2, 3]);
        assert_eq!(ApplyScope::Split.frames(&d, None), vec![0, 1, 2, 3], "no frame open: every split");
    }
}
