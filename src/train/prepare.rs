//! The run folder before the trainer starts: the frames' inputs and labels at network size (by the
//! code pre-labelling uses), the trainer's spec, the recipe with every frame's label hash, the
//! initial weights as safetensors (no pickle crosses to Python), and the trainer's sources.
//!
//! Running the same command again resumes: the cache is reused when the frames and their label
//! hashes are the ones the run started with, and refused (naming the frame) when a label changed.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::TrainError;
use super::recipe::{self, Recipe, Split, Stage};
use crate::base::jobs::{Cancel, Progress};
use crate::base::raster;
use crate::dataset::Dataset;
use crate::predict::network::{Architecture, InputSpec, checkpoint};
use crate::workflow::ops;

/// The trainer's Python sources, written into every run folder (the run records the code that
/// trained it, and an installed binary needs no checkout).
const TRAINER_SOURCES: [(&str, &str); 6] = [
    ("__init__.py", include_str!("../../trainer/rgbt_trainer/__init__.py")),
    ("__main__.py", include_str!("../../trainer/rgbt_trainer/__main__.py")),
    ("checkpoint.py", include_str!("../../trainer/rgbt_trainer/checkpoint.py")),
    ("data.py", include_str!("../../trainer/rgbt_trainer/data.py")),
    ("models.py", include_str!("../../trainer/rgbt_trainer/models.py")),
    ("train.py", include_str!("../../trainer/rgbt_trainer/train.py")),
];

/// What the trainer reads (`spec.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Spec {
    /// `pstnet`, `pstnet-rgb` or `mfnet`.
    pub arch: String,
    /// Number of classes.
    pub classes: usize,
    /// Training frames (names; `cache/<name>.*.png`).
    pub train: Vec<String>,
    /// Held-out frames.
    pub val: Vec<String>,
    /// Epochs.
    pub epochs: usize,
    /// Frames per step.
    pub batch: usize,
    /// Learning rate.
    pub lr: f64,
    /// `cpu` or `cuda`.
    pub device: String,
    /// `fusion` or `both` (PSTNet).
    pub stage: String,
    /// Seed.
    pub seed: u64,
    /// Initial weights, relative to the run folder.
    pub init: Option<String>,
    /// ENet class weights from the training frames.
    pub class_weights: Vec<f64>,
    /// Network input height and width.
    pub size: [usize; 2],
}

/// One frame the run uses, for `run.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UsedFrame {
    /// Name.
    pub name: String,
    /// SHA-256 of its label file when the run started.
    pub label_sha256: String,
    /// `train` or `held-out`.
    pub role: String,
}

/// The prepared run.
#[derive(Clone, Debug)]
pub struct Prepared {
    /// The run folder.
    pub dir: PathBuf,
    /// What the trainer reads.
    pub spec: Spec,
    /// The frames, by dataset index.
    pub split: Split,
    /// Whether the folder held a run already (the trainer resumes it).
    pub resumed: bool,
}

/// Picks the frames, writes the run folder and returns what the trainer will do. Reports progress
/// per frame prepared; stops (an error) when cancelled.
pub fn prepare(
    dataset: &Dataset,
    recipe: &Recipe,
    dir: &Path,
    progress: &Progress,
    cancel: &Cancel,
) -> Result<Prepared, TrainError> {
    let input = input_spec(recipe)?;
    let classes = dataset.classes().len();
    let frames = dataset.frames();
    let picked = recipe::picked_frames(dataset, recipe.frames, |i| ops::status(&frames[i]).state.state);
    let split = recipe::split_frames(dataset, &picked, &recipe.held_out)?;
    let used: Vec<UsedFrame> = split
        .train
        .iter()
        .map(|&i| (i, "train"))
        .chain(split.held_out.iter().map(|&i| (i, "held-out")))
        .map(|(i, role)| {
            let hash = crate::workflow::label_hash(&frames[i].label_path())
                .map_err(|e| TrainError::file(&frames[i].label_path(), e))?
                .ok_or_else(|| TrainError::file(&frames[i].label_path(), "the label file is gone"))?;
            Ok(UsedFrame { name: frames[i].name.clone(), label_sha256: hash, role: role.into() })
        })
        .collect::<Result<_, TrainError>>()?;
    std::fs::create_dir_all(dir.join("cache")).map_err(|e| TrainError::file(dir, e))?;
    let run_file = dir.join("run.json");
    let resumed = run_file.exists();
    if resumed {
        check_same_frames(&run_file, &used)?;
    }
    progress.set_total(used.len() as u64);
    let mut counts = vec![0u64; classes];
    for (k, &i) in split.train.iter().chain(&split.held_out).enumerate() {
        if cancel.is_cancelled() {
            return Err(TrainError::Recipe("cancelled while preparing the frames".into()));
        }
        let entry = &frames[i];
        let (input_path, label_path) = cache_paths(dir, &entry.name);
        let labels = if resumed && input_path.exists() && label_path.exists() {
            raster::read_labels(&label_path, dataset.classes().max_id())
                .map_err(|e| TrainError::file(&label_path, e))?
        } else {
            write_frame(dataset, i, &input, &input_path, &label_path)?
        };
        if k < split.train.len() {
            for &v in labels.pixels() {
                counts[usize::from(v)] += 1;
            }
        }
        progress.add(1);
    }
    let init = match &recipe.init {
        Some(path) => {
            let dict = checkpoint::normalise_keys(
                checkpoint::read(path)
                    .map_err(|e| TrainError::file(path, format!("cannot read the checkpoint: {e}")))?,
            );
            let target = dir.join("init.safetensors");
            write_safetensors(&target, &dict)?;
            Some("init.safetensors".to_owned())
        }
        None => None,
    };
    let spec = Spec {
        arch: recipe.arch.name().to_owned(),
        classes,
        train: split.train.iter().map(|&i| frames[i].name.clone()).collect(),
        val: split.held_out.iter().map(|&i| frames[i].name.clone()).collect(),
        epochs: recipe.epochs,
        batch: recipe.batch,
        lr: recipe.lr,
        device: recipe.device.clone(),
        stage: match recipe.stage {
            Stage::Fusion => "fusion",
            Stage::Rgb | Stage::Both => "both",
        }
        .into(),
        seed: recipe.seed,
        init,
        class_weights: crate::eval::stats::enet_weights(&counts),
        size: [input.size.0, input.size.1],
    };
    write_json(&dir.join("spec.json"), &spec)?;
    if !resumed {
        let record = serde_json::json!({
            "recipe": recipe,
            "held_out": split.how,
            "dataset": dataset.root(),
            "classes": dataset.classes().classes.iter().map(|c| c.name.as_str()).collect::<Vec<_>>(),
            "rgbt_label": env!("CARGO_PKG_VERSION"),
            "frames": used,
        });
        write_json(&run_file, &record)?;
    }
    let sources = dir.join("trainer/rgbt_trainer");
    std::fs::create_dir_all(&sources).map_err(|e| TrainError::file(&sources, e))?;
    for (name, text) in TRAINER_SOURCES {
        let path = sources.join(name);
        raster::write_file_atomic(&path, text.as_bytes()).map_err(|e| TrainError::file(&path, e))?;
    }
    Ok(Prepared { dir: dir.to_owned(), spec, split, resumed })
}

/// The network input the recipe's architecture takes.
pub fn input_spec(recipe: &Recipe) -> Result<InputSpec, TrainError> {
    match (recipe.arch, recipe.stage) {
        (Architecture::Pstnet, Stage::Rgb) => Err(TrainError::Recipe(
            "--stage rgb is the authors' first stage, PSTNet's RGB stream alone: use --arch pstnet-rgb".into(),
        )),
        (a, _) => a.input_spec().ok_or_else(|| {
            TrainError::Recipe("an ONNX graph cannot be trained: choose pstnet, pstnet-rgb or mfnet".into())
        }),
    }
}

/// `cache/<frame>.input.png` and `cache/<frame>.label.png` of a run folder.
pub(super) fn cache_paths(dir: &Path, name: &str) -> (PathBuf, PathBuf) {
    (dir.join(format!("cache/{name}.input.png")), dir.join(format!("cache/{name}.label.png")))
}

/// Writes one frame's input (RGBA: R, G, B, thermal or 0) and label at network size; returns the label.
fn write_frame(
    dataset: &Dataset,
    index: usize,
    input: &InputSpec,
    input_path: &Path,
    label_path: &Path,
) -> Result<raster::Labels, TrainError> {
    let entry = &dataset.frames()[index];
    let fail = |reason: String| TrainError::Frame { frame: entry.name.clone(), reason };
    let frame = dataset.load_frame(index).map_err(|e| fail(e.to_string()))?;
    let planes = input.planes_of(&frame).map_err(|e| fail(e.to_string()))?;
    let (h, w) = input.size;
    let mut rgba = vec![0u8; w * h * 4];
    for (c, plane) in planes.iter().enumerate() {
        for (px, &v) in rgba.chunks_exact_mut(4).zip(plane) {
            px[c] = v;
        }
    }
    raster::save_rgba8(input_path, w as u32, h as u32, &rgba).map_err(|e| TrainError::file(input_path, e))?;
    let labels = raster::read_labels(&entry.label_path(), dataset.classes().max_id())
        .map_err(|e| TrainError::file(&entry.label_path(), e))?;
    let labels = crate::eval::metrics::resize_nearest(&labels, w as u32, h as u32);
    raster::save_labels(label_path, &labels).map_err(|e| TrainError::file(label_path, e))?;
    Ok(labels)
}

fn check_same_frames(run_file: &Path, used: &[UsedFrame]) -> Result<(), TrainError> {
    let text = std::fs::read_to_string(run_file).map_err(|e| TrainError::file(run_file, e))?;
    let record: serde_json::Value = serde_json::from_str(&text).map_err(|e| TrainError::file(run_file, e))?;
    let before: Vec<UsedFrame> =
        serde_json::from_value(record["frames"].clone()).map_err(|e| TrainError::file(run_file, e))?;
    if before == used {
        return Ok(());
    }
    let changed = used
        .iter()
        .find(|u| !before.contains(u))
        .map(|u| u.name.clone())
        .or_else(|| before.iter().find(|b| !used.contains(b)).map(|b| b.name.clone()))
        .unwrap_or_default();
    Err(TrainError::Recipe(format!(
        "{} holds a run on other frames or labels (first difference: {changed}): resuming would mix them; \
         give another --out for a new run",
        run_file.parent().unwrap_or(run_file).display()
    )))
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), TrainError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| TrainError::file(path, e))?;
    raster::write_file_atomic(path, text.as_bytes()).map_err(|e| TrainError::file(path, e))
}

/// A state dict as a safetensors file (every tensor as F32, the file order kept).
pub fn write_safetensors(path: &Path, dict: &checkpoint::StateDict) -> Result<(), TrainError> {
    let mut header = serde_json::Map::new();
    let mut body = Vec::new();
    for name in &dict.order {
        let Some(t) = dict.tensors.get(name) else { continue };
        let start = body.len();
        for v in &t.data {
            body.extend_from_slice(&v.to_le_bytes());
        }
        header.insert(
            name.clone(),
            serde_json::json!({"dtype": "F32", "shape": t.shape, "data_offsets": [start, body.len()]}),
        );
    }
    let mut text = serde_json::Value::Object(header).to_string().into_bytes();
    // The data starts 8-aligned.
    while !text.len().is_multiple_of(8) {
        text.push(b' ');
    }
    let mut bytes = (text.len() as u64).to_le_bytes().to_vec();
    bytes.extend_from_slice(&text);
    bytes.extend_from_slice(&body);
    raster::write_file_atomic(path, &bytes).map_err(|e| TrainError::file(path, e))
}
