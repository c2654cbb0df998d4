//! Learn while labelling: a random-forest pixel classifier on multi-scale RGB + thermal features,
//! trained from the annotator's scribbles (and, on request, from labels already submitted or
//! verified), used as the out-of-the-box pre-labeller.
//!
//! Scribbles are a layer apart from the label: same size as the frame, [`NOT_ANNOTATED`] (255)
//! where nothing was drawn, otherwise a class id. The GUI keeps them in
//! `<split>/scribbles/<frame>.png`, which is also what `learn --scribbles stored` reads.

pub mod features;
pub mod forest;

use std::io::Read as _;
use std::path::{Path, PathBuf};

use rand::rngs::SmallRng;
use rand::seq::SliceRandom;
use rand::{Rng as _, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::dataset::{FrameData, FrameEntry};
use crate::jobs::Cancel;
use crate::prelabel::{FramePredictor, Prediction};
use crate::raster::{self, Labels, Plane, RasterError};
pub use features::{FeatureConfig, FeatureStack, Modalities, Quantizer, ThermalInput};
pub use forest::{Forest, ForestParams};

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
    Forest(#[from] forest::ForestError),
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
                | LearnError::Forest(forest::ForestError::Cancelled)
        )
    }
}

/// Training samples: quantised feature rows and their classes.
#[derive(Clone, Debug, Default)]
pub struct Samples {
    features: usize,
    x: Vec<u8>,
    y: Vec<u8>,
}

impl Samples {
    /// An empty set for rows of `features` bytes.
    pub fn new(features: usize) -> Self {
        Self { features, x: Vec::new(), y: Vec::new() }
    }

    /// Bytes per sample row.
    pub fn features(&self) -> usize {
        self.features
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.y.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }

    /// Samples per class id (length `classes`).
    pub fn per_class(&self, classes: usize) -> Vec<usize> {
        let mut n = vec![0; classes];
        for &c in &self.y {
            if let Some(v) = n.get_mut(c as usize) {
                *v += 1;
            }
        }
        n
    }

    fn push(&mut self, stack: &FeatureStack, pixel: usize, class: u8) {
        self.x.extend_from_slice(stack.pixel(pixel));
        self.y.push(class);
    }

    /// Adds annotated pixels of `map` (ids below `classes`; [`NOT_ANNOTATED`] and other ids are
    /// skipped), at most `max_per_class` per class, chosen uniformly with `seed`. Returns the count.
    pub fn add_map(
        &mut self,
        stack: &FeatureStack,
        map: &Labels,
        classes: usize,
        max_per_class: usize,
        seed: u64,
    ) -> Result<usize, LearnError> {
        if map.size() != (stack.width(), stack.height()) {
            return Err(LearnError::Mismatch(format!(
                "annotations are {}x{}, the frame {}x{}",
                map.width(),
                map.height(),
                stack.width(),
                stack.height()
            )));
        }
        if stack.features() != self.features {
            return Err(LearnError::Mismatch("feature count changed between frames".into()));
        }
        let mut by_class: Vec<Vec<u32>> = vec![Vec::new(); classes];
        for (i, &c) in map.pixels().iter().enumerate() {
            if (c as usize) < classes {
                by_class[c as usize].push(i as u32);
            }
        }
        let mut rng = SmallRng::seed_from_u64(seed);
        let mut added = 0;
        for (class, mut pixels) in by_class.into_iter().enumerate() {
            if pixels.len() > max_per_class {
                pixels.shuffle(&mut rng);
                pixels.truncate(max_per_class);
                pixels.sort_unstable();
            }
            for p in pixels {
                self.push(stack, p as usize, class as u8);
                added += 1;
            }
        }
        Ok(added)
    }
}

/// How a model was trained (kept in the model file).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainingInfo {
    /// Samples per class.
    pub samples_per_class: Vec<usize>,
    /// Frames that contributed samples.
    pub frames: usize,
    /// Forest settings.
    pub params: ForestParams,
}

/// A trained pixel classifier: what features it reads, how they are quantised, and the forest.
#[derive(Clone, Debug, PartialEq)]
pub struct Classifier {
    /// Feature set.
    pub features: FeatureConfig,
    /// Quantisation fitted on the first training frame.
    pub quantizer: Quantizer,
    /// The forest.
    pub forest: Forest,
    /// Class names, by id.
    pub class_names: Vec<String>,
    /// Provenance.
    pub info: TrainingInfo,
}

/// Default cap of scribble samples per class and frame (a 2 % scribble of 1280x720 is ~18,000 px).
pub const DEFAULT_MAX_PER_CLASS: usize = 12_000;

impl Classifier {
    /// Trains on `samples`.
    pub fn train(
        features: FeatureConfig,
        quantizer: Quantizer,
        samples: &Samples,
        class_names: Vec<String>,
        frames: usize,
        params: &ForestParams,
        cancel: &Cancel,
    ) -> Result<Self, LearnError> {
        let classes = class_names.len();
        if samples.per_class(classes).iter().filter(|&&n| n > 0).count() < 2 {
            return Err(LearnError::Mismatch(
                "scribbles of at least two classes are needed (for example background and one object)".into(),
            ));
        }
        let forest = Forest::train(&samples.x, &samples.y, samples.features, classes, params, cancel)?;
        let info = TrainingInfo { samples_per_class: samples.per_class(classes), frames, params: params.clone() };
        Ok(Self { features, quantizer, forest, class_names, info })
    }

    /// Predicts every `step`-th pixel of `stack` in x and y and fills each `step x step` block with
    /// it (step 1 = full resolution; larger steps make the live preview).
    pub fn predict_stack(&self, stack: &FeatureStack, step: u32, cancel: &Cancel) -> Result<Prediction, LearnError> {
        if stack.features() != self.forest.features {
            return Err(LearnError::Mismatch(format!(
                "the model reads {} features, the frame has {}",
                self.forest.features,
                stack.features()
            )));
        }
        let (w, h) = (stack.width() as usize, stack.height() as usize);
        let step = step.max(1) as usize;
        let classes = self.forest.classes;
        let trees = self.forest.trees.len().max(1) as f32;
        let mut labels = vec![0u8; w * h];
        let mut confidence = vec![0u8; w * h];
        let mut margin = vec![0u8; w * h];
        let block = w * step;
        labels
            .par_chunks_mut(block)
            .zip(confidence.par_chunks_mut(block))
            .zip(margin.par_chunks_mut(block))
            .enumerate()
            .try_for_each(|(by, ((l, c), m))| {
                if cancel.is_cancelled() {
                    return Err(LearnError::Cancelled);
                }
                let y = (by * step + step / 2).min(h - 1);
                let rows = l.len() / w;
                let mut sum = vec![0f32; classes];
                for bx in (0..w).step_by(step) {
                    let x = (bx + step / 2).min(w - 1);
                    sum.iter_mut().for_each(|v| *v = 0.0);
                    self.forest.accumulate(stack.pixel(y * w + x), &mut sum);
                    sum.iter_mut().for_each(|v| *v /= trees);
                    let (k, p, g) = Forest::decide(&sum);
                    let (p, g) = ((p * 255.0).round() as u8, (g * 255.0).round() as u8);
                    for r in 0..rows {
                        let end = (bx + step).min(w);
                        l[r * w + bx..r * w + end].fill(k);
                        c[r * w + bx..r * w + end].fill(p);
                        m[r * w + bx..r * w + end].fill(g);
                    }
                }
                Ok(())
            })?;
        let plane = |v: Vec<u8>| Plane::from_pixels(w as u32, h as u32, v).unwrap_or_else(|| Plane::filled(1, 1, 0));
        Ok(Prediction { labels: plane(labels), confidence: plane(confidence), margin: plane(margin) })
    }

    /// Computes the frame's features with this model's quantisation and predicts it.
    pub fn predict_frame(&self, frame: &FrameData, cancel: &Cancel) -> Result<Prediction, LearnError> {
        let (stack, _) = features::compute(frame, &self.features, Some(&self.quantizer), cancel)?;
        self.predict_stack(&stack, 1, cancel)
    }

    /// Saves the model atomically.
    pub fn save(&self, path: &Path) -> Result<(), LearnError> {
        let bytes = self.to_bytes();
        raster::write_file_atomic(path, &bytes).map_err(|source| LearnError::Io { path: path.to_owned(), source })
    }

    /// Loads a model file, checking every index so that a damaged file cannot crash prediction.
    pub fn load(path: &Path) -> Result<Self, LearnError> {
        let mut bytes = Vec::new();
        std::fs::File::open(path)
            .and_then(|mut f| f.read_to_end(&mut bytes))
            .map_err(|source| LearnError::Io { path: path.to_owned(), source })?;
        Self::from_bytes(&bytes).map_err(|reason| LearnError::BadModel { path: path.to_owned(), reason })
    }

    /// The model file: magic, JSON header, then per tree its nodes and leaf probabilities,
    /// little-endian.
    pub fn to_bytes(&self) -> Vec<u8> {
        let header = ModelHeader {
            format: MODEL_FORMAT,
            features: self.features.clone(),
            quantizer: self.quantizer.clone(),
            class_names: self.class_names.clone(),
            feature_count: self.forest.features,
            trees: self.forest.trees.len(),
            info: self.info.clone(),
        };
        let json = serde_json::to_vec(&header).unwrap_or_default();
        let mut out = Vec::with_capacity(json.len() + 64);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&(json.len() as u32).to_le_bytes());
        out.extend_from_slice(&json);
        for tree in &self.forest.trees {
            out.extend_from_slice(&(tree.nodes.len() as u32).to_le_bytes());
            for n in &tree.nodes {
                out.extend_from_slice(&n.feature.to_le_bytes());
                out.push(n.threshold);
                out.push(n.leaf as u8);
                out.extend_from_slice(&n.index.to_le_bytes());
            }
            out.extend_from_slice(&(tree.leaf_probabilities.len() as u32).to_le_bytes());
            for p in &tree.leaf_probabilities {
                out.extend_from_slice(&p.to_le_bytes());
            }
        }
        out
    }

    /// Parses [`Classifier::to_bytes`]; every count is checked against the bytes that remain, so a
    /// hostile header cannot make it allocate more than the file holds.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, String> {
        let mut r = crate::bytes::ByteReader::new(bytes, 0);
        if r.take(MAGIC.len())? != MAGIC {
            return Err("wrong magic bytes (not a model file)".into());
        }
        let json_len = r.u32()? as usize;
        let header: ModelHeader =
            serde_json::from_slice(r.take(json_len)?).map_err(|e| format!("damaged header: {e}"))?;
        if header.format != MODEL_FORMAT {
            return Err(format!("format {} is not supported (this build reads {MODEL_FORMAT})", header.format));
        }
        header.features.validate().map_err(|e| e.to_string())?;
        let classes = header.class_names.len();
        if header.feature_count != header.features.feature_count() || header.quantizer.len() != header.feature_count {
            return Err("feature counts in the header disagree".into());
        }
        let mut trees = Vec::new();
        for _ in 0..header.trees {
            let n = r.u32()? as usize;
            r.need(n.saturating_mul(8))?;
            let mut nodes = Vec::with_capacity(n);
            for _ in 0..n {
                let feature = r.u16()?;
                let threshold = r.u8()?;
                let leaf = match r.u8()? {
                    0 => false,
                    1 => true,
                    v => return Err(format!("node kind {v}")),
                };
                nodes.push(forest::Node { feature, threshold, leaf, index: r.u32()? });
            }
            let m = r.u32()? as usize;
            r.need(m.saturating_mul(4))?;
            let mut leaf_probabilities = Vec::with_capacity(m);
            for _ in 0..m {
                leaf_probabilities.push(r.f32()?);
            }
            trees.push(forest::Tree { nodes, leaf_probabilities });
        }
        if r.remaining() != 0 {
            return Err(format!("{} unexpected bytes after the last tree", r.remaining()));
        }
        let forest = Forest { features: header.feature_count, classes, trees };
        forest.validate()?;
        Ok(Self {
            features: header.features,
            quantizer: header.quantizer,
            forest,
            class_names: header.class_names,
            info: header.info,
        })
    }
}

impl FramePredictor for Classifier {
    fn predict(&self, frame: &FrameData, cancel: &Cancel) -> Result<Prediction, String> {
        self.predict_frame(frame, cancel).map_err(|e| e.to_string())
    }
}

const MAGIC: &[u8; 8] = b"RGBTRF\x00\x01";
const MODEL_FORMAT: u32 = 1;

#[derive(Serialize, Deserialize)]
struct ModelHeader {
    format: u32,
    features: FeatureConfig,
    quantizer: Quantizer,
    class_names: Vec<String>,
    feature_count: usize,
    trees: usize,
    info: TrainingInfo,
}

/// Where training annotations come from, per frame.
#[derive(Clone, Debug, PartialEq)]
pub enum AnnotationSource {
    /// `<folder>/<frame>.png` scribble images.
    Folder(PathBuf),
    /// The scribbles the GUI saved (`<split>/scribbles/<frame>.png`).
    Stored,
    /// The frames' labels, sampled per class.
    Labels,
    /// Scribbles drawn from the labels by [`protocol_scribbles`] (benchmarks).
    Protocol {
        /// Seed of the strokes.
        seed: u64,
        /// Pixel budget as a fraction of the frame.
        fraction: f64,
    },
}

impl AnnotationSource {
    /// Parses `stored`, `labels`, `protocol[:SEED[:FRACTION]]` or a folder path.
    pub fn parse(spec: &str) -> Result<Self, String> {
        match spec {
            "stored" => return Ok(Self::Stored),
            "labels" => return Ok(Self::Labels),
            _ => {}
        }
        if let Some(rest) = spec.strip_prefix("protocol") {
            let mut parts = rest.split(':').skip(1);
            let seed = parts.next().map_or(Ok(1), str::parse).map_err(|e| format!("protocol seed in {spec:?}: {e}"))?;
            let fraction =
                parts.next().map_or(Ok(0.02), str::parse).map_err(|e| format!("protocol fraction in {spec:?}: {e}"))?;
            if !(0.0..=1.0).contains(&fraction) {
                return Err(format!("protocol fraction must lie in 0..1, got {fraction}"));
            }
            return Ok(Self::Protocol { seed, fraction });
        }
        let dir = PathBuf::from(spec);
        if !dir.is_dir() {
            return Err(format!(
                "{spec} is not a folder (expected a folder of <frame>.png, stored, labels or protocol)"
            ));
        }
        Ok(Self::Folder(dir))
    }

    /// True when the source reads the frames' labels (so only labelled frames can contribute).
    pub fn needs_labels(&self) -> bool {
        matches!(self, Self::Labels | Self::Protocol { .. })
    }

    /// The annotation map of one frame, or `None` when this frame has none.
    pub fn annotations(
        &self,
        entry: &FrameEntry,
        data: &FrameData,
        classes: usize,
    ) -> Result<Option<Labels>, LearnError> {
        let read = |path: PathBuf| -> Result<Option<Labels>, LearnError> {
            if path.exists() { read_scribbles(&path, data.width, data.height, classes).map(Some) } else { Ok(None) }
        };
        match self {
            Self::Folder(dir) => read(dir.join(format!("{}.png", entry.name))),
            Self::Stored => read(scribble_path(entry)),
            Self::Labels => Ok(entry.labelled.then(|| data.labels.clone())),
            Self::Protocol { seed, fraction } => {
                Ok(entry.labelled.then(|| protocol_scribbles(&data.labels, classes, *fraction, *seed)))
            }
        }
    }
}

/// Adds the samples of one frame: computes its features (fitting the quantizer when `quantizer`
/// is `None`) and samples `map`. Returns the quantizer used.
#[allow(clippy::too_many_arguments)]
pub fn add_frame_samples(
    samples: &mut Samples,
    data: &FrameData,
    map: &Labels,
    config: &FeatureConfig,
    quantizer: Option<&Quantizer>,
    classes: usize,
    max_per_class: usize,
    seed: u64,
    cancel: &Cancel,
) -> Result<Quantizer, LearnError> {
    let (stack, q) = features::compute(data, config, quantizer, cancel)?;
    if samples.is_empty() && samples.features != stack.features() {
        *samples = Samples::new(stack.features());
    }
    samples.add_map(&stack, map, classes, max_per_class, seed)?;
    Ok(q)
}

/// Where the GUI keeps a frame's scribbles.
pub fn scribble_path(entry: &FrameEntry) -> PathBuf {
    crate::prelabel::split_dir(entry).join("scribbles").join(format!("{}.png", entry.name))
}

/// Reads a scribble image: 8-bit grey, the frame's size, values below `classes` or 255.
pub fn read_scribbles(path: &Path, width: u32, height: u32, classes: usize) -> Result<Labels, LearnError> {
    let map = raster::read_labels(path, u8::MAX)?;
    if map.size() != (width, height) {
        return Err(LearnError::Mismatch(format!(
            "{} is {}x{}, its frame {width}x{height}",
            path.display(),
            map.width(),
            map.height()
        )));
    }
    if let Some((i, &v)) =
        map.pixels().iter().enumerate().find(|(_, v)| **v != NOT_ANNOTATED && **v as usize >= classes)
    {
        return Err(LearnError::Mismatch(format!(
            "{} holds {v} at pixel ({}, {}): scribbles must be class ids below {classes} or 255 (not annotated)",
            path.display(),
            i as u32 % width,
            i as u32 / width
        )));
    }
    Ok(map)
}

/// Saves scribbles atomically; an empty layer removes the file instead.
pub fn save_scribbles(path: &Path, scribbles: &Labels) -> Result<(), LearnError> {
    if scribbles.pixels().iter().all(|&v| v == NOT_ANNOTATED) {
        return match std::fs::remove_file(path) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(source) => Err(LearnError::Io { path: path.to_owned(), source }),
        };
    }
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|source| LearnError::Io { path: dir.to_owned(), source })?;
    }
    Ok(raster::save_labels(path, scribbles)?)
}

/// The scribble protocol of the benchmarks (docs/PERFORMANCE.md): for each class present in
/// `labels`, strokes of radius `radius` px along random short segments whose every pixel lies at
/// least `radius + margin` px inside the class region, until the class has its share of the pixel
/// budget `fraction * pixels` (half for background, the other half split evenly across the object
/// classes). Deterministic per `seed`.
pub fn protocol_scribbles(labels: &Labels, classes: usize, fraction: f64, seed: u64) -> Labels {
    let (w, h) = labels.size();
    let n = (w * h) as usize;
    let budget = (n as f64 * fraction) as usize;
    let present: Vec<u8> = (0..classes as u8).filter(|&c| labels.pixels().contains(&c)).collect();
    let objects = present.iter().filter(|&&c| c != 0).count().max(1);
    let radius = 2i64;
    let margin = 2i64;
    let inside = distance_inside(labels);
    let mut out = Plane::filled(w, h, NOT_ANNOTATED);
    let mut rng = SmallRng::seed_from_u64(seed);
    for &class in &present {
        let share = if class == 0 { budget / 2 } else { budget / 2 / objects };
        let candidates: Vec<u32> = (0..n as u32)
            .filter(|&i| labels.pixels()[i as usize] == class && inside[i as usize] as i64 > radius + margin)
            .collect();
        if candidates.is_empty() {
            continue;
        }
        let mut painted = 0usize;
        let mut attempts = 0;
        while painted < share && attempts < 20_000 {
            attempts += 1;
            let start = candidates[rng.random_range(0..candidates.len())];
            let (mut x, mut y) = ((start % w) as f32, (start / w) as f32);
            let angle = rng.random_range(0.0..std::f32::consts::TAU);
            let (dx, dy) = (angle.cos(), angle.sin());
            for _ in 0..rng.random_range(8..40) {
                let (xi, yi) = (x.round() as i64, y.round() as i64);
                if xi < 0 || yi < 0 || xi >= w as i64 || yi >= h as i64 {
                    break;
                }
                let i = (yi as u32 * w + xi as u32) as usize;
                if labels.pixels()[i] != class || (inside[i] as i64) <= radius + margin {
                    break;
                }
                for oy in -radius..=radius {
                    for ox in -radius..=radius {
                        if ox * ox + oy * oy > radius * radius {
                            continue;
                        }
                        let j = ((yi + oy) as u32 * w + (xi + ox) as u32) as usize;
                        if out.pixels()[j] == NOT_ANNOTATED && painted < share {
                            out.pixels_mut()[j] = class;
                            painted += 1;
                        }
                    }
                }
                x += dx;
                y += dy;
            }
        }
    }
    out
}

/// Chessboard distance of each pixel to the nearest pixel of another class or the border.
fn distance_inside(labels: &Labels) -> Vec<u16> {
    let (w, h) = (labels.width() as usize, labels.height() as usize);
    let px = labels.pixels();
    let mut d = vec![u16::MAX; w * h];
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let edge = x == 0 || y == 0 || x == w - 1 || y == h - 1;
            let differs =
                !edge && (px[i - 1] != px[i] || px[i + 1] != px[i] || px[i - w] != px[i] || px[i + w] != px[i]);
            if edge || differs {
                d[i] = 0;
            }
        }
    }
    // Two passes of the chamfer (chessboard) transform.
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let mut v = d[i];
            if x > 0 {
                v = v.min(d[i - 1].saturating_add(1));
            }
            if y > 0 {
                v = v.min(d[i - w].saturating_add(1));
                if x > 0 {
                    v = v.min(d[i - w - 1].saturating_add(1));
                }
                if x + 1 < w {
                    v = v.min(d[i - w + 1].saturating_add(1));
                }
            }
            d[i] = v;
        }
    }
    for y in (0..h).rev() {
        for x in (0..w).rev() {
            let i = y * w + x;
            let mut v = d[i];
            if x + 1 < w {
                v = v.min(d[i + 1].saturating_add(1));
            }
            if y + 1 < h {
                v = v.min(d[i + w].saturating_add(1));
                if x + 1 < w {
                    v = v.min(d[i + w + 1].saturating_add(1));
                }
                if x > 0 {
                    v = v.min(d[i + w - 1].saturating_add(1));
                }
            }
            d[i] = v;
        }
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A frame whose left half is dark and right half bright in every channel, labelled 0 | 1.
    fn two_halves() -> (FrameData, Labels) {
        let (w, h) = (32u32, 16u32);
        let rgb = Plane::from_pixels(
            w,
            h,
            (0..w * h).map(|i| if i % w < w / 2 { [20, 30, 40] } else { [200, 180, 160] }).collect(),
        )
        .unwrap();
        let t = Plane::from_pixels(w, h, (0..w * h).map(|i| if i % w < w / 2 { 60 } else { 220 }).collect()).unwrap();
        let labels = Plane::from_pixels(w, h, (0..w * h).map(|i| (i % w >= w / 2) as u8).collect()).unwrap();
        let frame = FrameData {
            rgb: Some(rgb),
            thermal: Some(t),
            thermal_raw: None,
            depth: None,
            labels: Plane::filled(w, h, 0),
            width: w,
            height: h,
        };
        (frame, labels)
    }

    fn train_on(frame: &FrameData, scribbles: &Labels, config: FeatureConfig) -> Classifier {
        let cancel = Cancel::new();
        let (stack, q) = features::compute(frame, &config, None, &cancel).unwrap();
        let mut s = Samples::new(stack.features());
        s.add_map(&stack, scribbles, 2, 1000, 1).unwrap();
        let params = ForestParams { trees: 8, ..ForestParams::default() };
        Classifier::train(config, q, &s, vec!["bg".into(), "thing".into()], 1, &params, &cancel).unwrap()
    }

    #[test]
    fn scribbles_in_each_half_label_the_whole_frame() {
        let (frame, truth) = two_halves();
        let mut scribbles = Plane::filled(32, 16, NOT_ANNOTATED);
        for y in 4..12 {
            for x in 0..6 {
                scribbles.pixels_mut()[y * 32 + 1 + x] = 0;
                scribbles.pixels_mut()[y * 32 + 25 + x] = 1;
            }
        }
        let model = train_on(&frame, &scribbles, FeatureConfig::default());
        let p = model.predict_frame(&frame, &Cancel::new()).unwrap();
        // Right everywhere except within the blur's reach of the edge at x = 16.
        let away_from_edge = |l: &Labels| -> Vec<u8> {
            l.pixels().iter().enumerate().filter(|(i, _)| (*i as i64 % 32 - 16).abs() > 3).map(|(_, v)| *v).collect()
        };
        assert_eq!(away_from_edge(&p.labels), away_from_edge(&truth));
        // Far from the edge the forest is sure.
        assert!(p.confidence.pixels()[8 * 32 + 2] > 230);
        // Preview at step 4 agrees away from the boundary.
        let (stack, _) = features::compute(&frame, &model.features, Some(&model.quantizer), &Cancel::new()).unwrap();
        let preview = model.predict_stack(&stack, 4, &Cancel::new()).unwrap();
        assert_eq!(preview.labels.pixels()[8 * 32 + 1], 0);
        assert_eq!(preview.labels.pixels()[8 * 32 + 30], 1);
        for m in [Modalities::Rgb, Modalities::Thermal] {
            let config = FeatureConfig { modalities: m, ..FeatureConfig::default() };
            let model = train_on(&frame, &scribbles, config);
            let p = model.predict_frame(&frame, &Cancel::new()).unwrap();
            assert_eq!(away_from_edge(&p.labels), away_from_edge(&truth), "{m:?}");
        }
    }

    #[test]
    fn model_file_round_trip_predicts_identically_and_damage_is_reported() {
        let (frame, _) = two_halves();
        let mut scribbles = Plane::filled(32, 16, NOT_ANNOTATED);
        scribbles.pixels_mut()[100] = 0;
        scribbles.pixels_mut()[120] = 1;
        let model = train_on(&frame, &scribbles, FeatureConfig::default());
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.rgbtrf");
        model.save(&path).unwrap();
        let back = Classifier::load(&path).unwrap();
        assert_eq!(back, model);
        let c = Cancel::new();
        assert_eq!(back.predict_frame(&frame, &c).unwrap(), model.predict_frame(&frame, &c).unwrap());
        let bytes = std::fs::read(&path).unwrap();
        for cut in [0, 5, 12, bytes.len() / 2, bytes.len() - 1] {
            std::fs::write(&path, &bytes[..cut]).unwrap();
            let e = Classifier::load(&path).unwrap_err().to_string();
            assert!(e.contains("m.rgbtrf"), "{e}");
        }
        // A node pointing outside its tree.
        let mut bad = model.clone();
        bad.forest.trees[0].nodes[0] = forest::Node { feature: 0, threshold: 0, leaf: false, index: 1_000_000 };
        assert!(Classifier::from_bytes(&bad.to_bytes()).unwrap_err().contains("outside"));
        // A huge node count in a small file is refused before allocating.
        let mut huge = model.to_bytes();
        let json_len = u32::from_le_bytes(huge[8..12].try_into().unwrap()) as usize;
        huge[12 + json_len..16 + json_len].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(Classifier::from_bytes(&huge).unwrap_err().contains("truncated"));
    }

    #[test]
    fn one_class_of_scribbles_is_refused_with_a_reason() {
        let (frame, _) = two_halves();
        let config = FeatureConfig::default();
        let cancel = Cancel::new();
        let (stack, q) = features::compute(&frame, &config, None, &cancel).unwrap();
        let mut scribbles = Plane::filled(32, 16, NOT_ANNOTATED);
        scribbles.pixels_mut()[5] = 1;
        let mut s = Samples::new(stack.features());
        s.add_map(&stack, &scribbles, 2, 10, 1).unwrap();
        let e = Classifier::train(config, q, &s, vec!["a".into(), "b".into()], 1, &ForestParams::default(), &cancel)
            .unwrap_err();
        assert!(e.to_string().contains("two classes"), "{e}");
    }

    #[test]
    fn protocol_scribbles_stay_inside_their_class_and_within_budget() {
        let (w, h) = (200u32, 100u32);
        let labels = Plane::from_pixels(
            w,
            h,
            (0..w * h).map(|i| if (i % w) > 120 && (i / w) > 30 && (i / w) < 80 { 2 } else { 0 }).collect(),
        )
        .unwrap();
        let s = protocol_scribbles(&labels, 5, 0.02, 7);
        let painted: Vec<(usize, u8)> =
            s.pixels().iter().enumerate().filter(|(_, v)| **v != NOT_ANNOTATED).map(|(i, v)| (i, *v)).collect();
        assert!(painted.len() <= (w * h) as usize / 50);
        assert!(painted.len() > (w * h) as usize / 100, "{}", painted.len());
        assert!(painted.iter().all(|&(i, v)| labels.pixels()[i] == v));
        assert!(painted.iter().any(|p| p.1 == 2) && painted.iter().any(|p| p.1 == 0));
        assert_eq!(protocol_scribbles(&labels, 5, 0.02, 7), s, "deterministic");
    }

    #[test]
    fn scribble_files_are_checked_and_empty_layers_remove_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s/f.png");
        let mut s = Plane::filled(4, 3, NOT_ANNOTATED);
        s.pixels_mut()[1] = 2;
        save_scribbles(&path, &s).unwrap();
        assert_eq!(read_scribbles(&path, 4, 3, 5).unwrap(), s);
        assert!(read_scribbles(&path, 4, 3, 2).unwrap_err().to_string().contains("below 2"));
        assert!(read_scribbles(&path, 5, 3, 5).unwrap_err().to_string().contains("4x3"));
        save_scribbles(&path, &Plane::filled(4, 3, NOT_ANNOTATED)).unwrap();
        assert!(!path.exists());
    }
}
