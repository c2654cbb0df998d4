//! Running the trainer and keeping score: its JSON lines become [`TrainEvent`]s, each epoch's
//! held-out predictions are scored with [`crate::eval::evaluate`] in the dataset's convention (the
//! trainer never decides what "best" means), `metrics.jsonl` gets one line per epoch (epoch 0 is the
//! initial weights), and `model_best.pth` follows the best held-out mIoU, written atomically.
//! Cancelling asks the trainer to stop after its current step (SIGINT); the run resumes at the
//! epoch it was in.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde::{Deserialize, Serialize};

use super::TrainError;
use super::prepare::Prepared;
use crate::base::jobs::Cancel;
use crate::base::raster;
use crate::dataset::Dataset;
use crate::eval::evaluate::{EvalOptions, EvalSize, PairBy, evaluate};
use crate::eval::metrics::mean_ignoring_nan;
use crate::eval::review::default_convention;

/// How the trainer is started.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Launcher {
    /// One process.
    Single,
    /// `torchrun --standalone --nproc-per-node N` (DistributedDataParallel on this machine).
    Torchrun(usize),
}

/// One epoch, scored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochMetrics {
    /// 0 for the initial weights.
    pub epoch: usize,
    /// Mean training loss over the epoch (none for epoch 0).
    pub loss: Option<f64>,
    /// Learning rate.
    pub lr: f64,
    /// Held-out mIoU in the dataset's convention.
    pub val_miou: f64,
    /// Held-out IoU per class (none: absent from labels and predictions).
    pub val_per_class_iou: Vec<Option<f64>>,
    /// Seconds the trainer spent on the epoch.
    pub seconds: f64,
    /// Whether this is the best epoch so far (its weights are `model_best.pth`).
    pub best: bool,
}

/// What the trainer says, scored where it is an epoch.
#[derive(Clone, Debug, PartialEq)]
pub enum TrainEvent {
    /// A sentence for the log.
    Info(String),
    /// Training starts (or resumes) at `first_epoch`.
    Start {
        /// First epoch to run.
        first_epoch: usize,
        /// Last epoch.
        epochs: usize,
        /// Training frames.
        train: usize,
        /// Held-out frames.
        val: usize,
        /// The device, as PyTorch names it.
        device: String,
    },
    /// One optimiser step.
    Step {
        /// Epoch.
        epoch: usize,
        /// Step within the epoch (from 1).
        step: usize,
        /// Steps per epoch.
        steps: usize,
        /// The step's loss.
        loss: f64,
    },
    /// An epoch, scored.
    Epoch(EpochMetrics),
    /// Stopped on request during `epoch`; running again resumes there.
    Stopped(usize),
}

/// How a run ended.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    /// Every epoch scored so far (from `metrics.jsonl`, this run's included).
    pub epochs: Vec<EpochMetrics>,
    /// Whether it was stopped before the last epoch.
    pub stopped: bool,
    /// `model_best.pth`.
    pub best_weights: PathBuf,
}

impl Outcome {
    /// The best epoch.
    pub fn best(&self) -> Option<&EpochMetrics> {
        self.epochs.iter().rev().find(|e| e.best)
    }

    /// Epoch 0: the initial weights.
    pub fn initial(&self) -> Option<&EpochMetrics> {
        self.epochs.iter().find(|e| e.epoch == 0)
    }
}

#[derive(Deserialize)]
struct Line {
    event: String,
    #[serde(default)]
    text: Option<String>,
    #[serde(default)]
    epoch: Option<usize>,
    #[serde(default)]
    epochs: Option<usize>,
    #[serde(default)]
    first_epoch: Option<usize>,
    #[serde(default)]
    step: Option<usize>,
    #[serde(default)]
    steps: Option<usize>,
    #[serde(default)]
    loss: Option<f64>,
    #[serde(default)]
    lr: Option<f64>,
    #[serde(default)]
    seconds: Option<f64>,
    #[serde(default)]
    train: Option<usize>,
    #[serde(default)]
    val: Option<serde_json::Value>,
    #[serde(default)]
    weights: Option<String>,
    #[serde(default)]
    device: Option<String>,
}

/// Runs the trainer on a prepared run folder with `python`, reporting every event to `on_event`.
pub fn train(
    prepared: &Prepared,
    dataset: &Dataset,
    python: &Path,
    launcher: Launcher,
    cancel: &Cancel,
    on_event: &mut dyn FnMut(&TrainEvent),
) -> Result<Outcome, TrainError> {
    let dir = &prepared.dir;
    let metrics_path = dir.join("metrics.jsonl");
    let mut epochs = read_metrics(&metrics_path)?;
    let mut command = Command::new(python);
    match launcher {
        Launcher::Single => {
            command.args(["-m", "rgbt_trainer"]);
        }
        Launcher::Torchrun(n) => {
            command.args([
                "-m",
                "torch.distributed.run",
                "--standalone",
                "--nproc-per-node",
                &n.to_string(),
                "-m",
                "rgbt_trainer",
            ]);
        }
    }
    command
        .arg(dir)
        .env("PYTHONPATH", dir.join("trainer"))
        .env("PYTHONUNBUFFERED", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let mut child =
        command.spawn().map_err(|e| TrainError::Python(format!("cannot start {}: {e}", python.display())))?;
    let stderr_tail = Arc::new(Mutex::new(Vec::<String>::new()));
    let stderr_thread = child.stderr.take().map(|err| {
        let tail = Arc::clone(&stderr_tail);
        std::thread::spawn(move || {
            for line in BufReader::new(err).lines().map_while(Result::ok) {
                if let Ok(mut t) = tail.lock() {
                    t.push(line);
                    let excess = t.len().saturating_sub(40);
                    t.drain(..excess);
                }
            }
        })
    });
    let pid = child.id();
    let finished = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let watcher = {
        let (cancel, finished) = (cancel.clone(), Arc::clone(&finished));
        std::thread::spawn(move || {
            while !finished.load(std::sync::atomic::Ordering::Relaxed) {
                if cancel.is_cancelled() {
                    interrupt(pid);
                    return;
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        })
    };
    let mut stopped = false;
    let mut error = None;
    let mut best = epochs.iter().filter(|e| e.best).map(|e| e.val_miou).fold(f64::NEG_INFINITY, f64::max);
    let best_path = dir.join("model_best.pth");
    let result = (|| -> Result<(), TrainError> {
        let Some(out) = child.stdout.take() else { return Ok(()) };
        for line in BufReader::new(out).lines() {
            let line = line.map_err(|e| TrainError::Trainer(e.to_string()))?;
            let Ok(l) = serde_json::from_str::<Line>(&line) else {
                on_event(&TrainEvent::Info(line));
                continue;
            };
            match l.event.as_str() {
                "info" => on_event(&TrainEvent::Info(l.text.unwrap_or_default())),
                "start" => {
                    let first = l.first_epoch.unwrap_or(1);
                    // Epochs at or after the first one to run are run again: their old lines go.
                    let keep_initial = first > 1;
                    epochs.retain(|e| e.epoch < first && (keep_initial || e.epoch > 0));
                    rewrite_metrics(&metrics_path, &epochs)?;
                    on_event(&TrainEvent::Start {
                        first_epoch: first,
                        epochs: l.epochs.unwrap_or(0),
                        train: l.train.unwrap_or(0),
                        val: l.val.as_ref().and_then(serde_json::Value::as_u64).unwrap_or(0) as usize,
                        device: l.device.unwrap_or_default(),
                    });
                }
                "step" => on_event(&TrainEvent::Step {
                    epoch: l.epoch.unwrap_or(0),
                    step: l.step.unwrap_or(0),
                    steps: l.steps.unwrap_or(0),
                    loss: l.loss.unwrap_or(f64::NAN),
                }),
                "epoch" => {
                    let epoch = l.epoch.unwrap_or(0);
                    let val_dir = dir.join(l.val.as_ref().and_then(|v| v.as_str()).unwrap_or_default());
                    let (miou, per_class) = score(dataset, prepared, &val_dir)?;
                    let weights = dir.join(l.weights.unwrap_or_default());
                    let is_best = miou > best;
                    if is_best {
                        best = miou;
                        link_atomically(&weights, &best_path).map_err(|e| TrainError::file(&best_path, e))?;
                    }
                    let m = EpochMetrics {
                        epoch,
                        loss: l.loss,
                        lr: l.lr.unwrap_or(f64::NAN),
                        val_miou: miou,
                        val_per_class_iou: per_class,
                        seconds: l.seconds.unwrap_or(0.0),
                        best: is_best,
                    };
                    append_metrics(&metrics_path, &m)?;
                    // Only the best and the latest epoch's weights are kept.
                    prune_epochs(dir, &epochs, epoch);
                    epochs.push(m.clone());
                    on_event(&TrainEvent::Epoch(m));
                }
                "stopped" => {
                    stopped = true;
                    on_event(&TrainEvent::Stopped(l.epoch.unwrap_or(0)));
                }
                "error" => error = l.text,
                _ => {}
            }
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = child.kill();
    }
    let status = child.wait().map_err(|e| TrainError::Trainer(e.to_string()));
    finished.store(true, std::sync::atomic::Ordering::Relaxed);
    let _ = watcher.join();
    if let Some(t) = stderr_thread {
        let _ = t.join();
    }
    result?;
    let status = status?;
    if let Some(e) = error {
        return Err(TrainError::Trainer(e));
    }
    if !status.success() && !stopped {
        let tail = stderr_tail.lock().map(|t| t.join("\n")).unwrap_or_default();
        return Err(TrainError::Trainer(format!(
            "it exited with {status} (the finished epochs and model_best.pth are kept: the same command \
             resumes after the last finished epoch); its last words:\n{tail}"
        )));
    }
    Ok(Outcome { epochs, stopped: stopped || cancel.is_cancelled(), best_weights: best_path })
}

/// Makes `target` the file `source` is (which the trainer wrote and synced), atomically: a hard link
/// under a temporary name renamed over it, so no reader sees half a file and a large checkpoint (82 MB
/// for PSTNet) is not copied each time it becomes the best; a copy where links are refused.
fn link_atomically(source: &Path, target: &Path) -> std::io::Result<()> {
    let dir = target.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.link-{}", std::process::id()));
    let _ = std::fs::remove_file(&tmp);
    match std::fs::hard_link(source, &tmp) {
        Ok(()) => {
            if let Err(e) = std::fs::rename(&tmp, target) {
                let _ = std::fs::remove_file(&tmp);
                return Err(e);
            }
            // The rename is durable once the directory entry is on disk.
            if let Ok(d) = std::fs::File::open(dir) {
                let _ = d.sync_all();
            }
            Ok(())
        }
        Err(_) => raster::write_file_atomic(target, &std::fs::read(source)?),
    }
}

/// Asks the trainer to stop after its current step.
fn interrupt(pid: u32) {
    #[cfg(unix)]
    {
        let _ = Command::new("kill").args(["-INT", &pid.to_string()]).status();
    }
    #[cfg(not(unix))]
    {
        let _ = Command::new("taskkill").args(["/PID", &pid.to_string()]).status();
    }
}

/// The held-out mIoU of one epoch's predictions, and the per-class IoU, by the project's evaluation,
/// against the labels at the network's size as the run cached them (a frame whose shape differs
/// from the network's, a 16:9 frame for MFNet's 4:3 input, is scored as the network saw it).
fn score(dataset: &Dataset, prepared: &Prepared, val_dir: &Path) -> Result<(f64, Vec<Option<f64>>), TrainError> {
    let frames = dataset.frames();
    let pairs: Vec<(PathBuf, PathBuf)> = prepared
        .split
        .held_out
        .iter()
        .map(|&i| {
            let label = super::prepare::cache_paths(&prepared.dir, &frames[i].name).1;
            (val_dir.join(format!("{}.png", frames[i].name)), label)
        })
        .collect();
    let options = EvalOptions {
        convention: default_convention(dataset.classes()),
        classes: dataset.classes().len(),
        ignore: None,
        pair_by: PairBy::Name,
        size: EvalSize::Prediction,
        skip_bad: false,
    };
    let report = evaluate(&pairs, &options).map_err(|e| TrainError::file(val_dir, e))?;
    let miou = report.miou.unwrap_or_else(|| {
        mean_ignoring_nan(&report.per_class_iou.iter().map(|v| v.unwrap_or(f64::NAN)).collect::<Vec<_>>())
    });
    Ok((miou, report.per_class_iou))
}

/// `metrics.jsonl` as written so far (missing: none).
pub fn read_metrics(path: &Path) -> Result<Vec<EpochMetrics>, TrainError> {
    match std::fs::read_to_string(path) {
        Ok(text) => text
            .lines()
            .filter(|l| !l.trim().is_empty())
            .map(|l| serde_json::from_str(l).map_err(|e| TrainError::file(path, e)))
            .collect(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
        Err(e) => Err(TrainError::file(path, e)),
    }
}

fn rewrite_metrics(path: &Path, epochs: &[EpochMetrics]) -> Result<(), TrainError> {
    let mut text = String::new();
    for e in epochs {
        text.push_str(&serde_json::to_string(e).map_err(|e| TrainError::file(path, e))?);
        text.push('\n');
    }
    raster::write_file_atomic(path, text.as_bytes()).map_err(|e| TrainError::file(path, e))
}

fn append_metrics(path: &Path, m: &EpochMetrics) -> Result<(), TrainError> {
    let line = serde_json::to_string(m).map_err(|e| TrainError::file(path, e))?;
    let mut f =
        std::fs::OpenOptions::new().create(true).append(true).open(path).map_err(|e| TrainError::file(path, e))?;
    writeln!(f, "{line}").and_then(|()| f.sync_data()).map_err(|e| TrainError::file(path, e))
}

fn prune_epochs(dir: &Path, earlier: &[EpochMetrics], current: usize) {
    let best = earlier.iter().rev().find(|e| e.best).map(|e| e.epoch);
    for e in earlier {
        if Some(e.epoch) != best && e.epoch != current {
            let _ = std::fs::remove_file(dir.join(format!("epochs/epoch_{:03}.pth", e.epoch)));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_best_checkpoint_is_replaced_whole_and_outlives_its_epoch_file() {
        let dir = tempfile::tempdir().unwrap();
        let (epoch1, epoch2, best) =
            (dir.path().join("epoch_001.pth"), dir.path().join("epoch_002.pth"), dir.path().join("model_best.pth"));
        std::fs::write(&epoch1, b"first").unwrap();
        link_atomically(&epoch1, &best).unwrap();
        std::fs::write(&epoch2, b"second").unwrap();
        link_atomically(&epoch2, &best).unwrap();
        // Pruned epoch files leave the best one whole; no temporary name is left behind.
        std::fs::remove_file(&epoch1).unwrap();
        std::fs::remove_file(&epoch2).unwrap();
        assert_eq!(std::fs::read(&best).unwrap(), b"second");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, vec![std::ffi::OsString::from("model_best.pth")]);
        assert!(link_atomically(&epoch1, &best).is_err(), "a missing source is an error");
        assert_eq!(std::fs::read(&best).unwrap(), b"second", "and leaves the best as it was");
    }
}
