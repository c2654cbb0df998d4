//! The trained pixel classifier: training from samples, prediction at full or preview resolution,
//! and the `.rgbtrf` model file (magic, JSON header, little-endian trees; every count checked
//! against the bytes left).

use std::path::Path;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::{FeatureConfig, FeatureStack, Forest, ForestParams, LearnError, Quantizer, Samples, features, trees};
use crate::base::jobs::Cancel;
use crate::base::raster::{self, Plane};
use crate::dataset::FrameData;
use crate::predict::uncertainty::UncertaintySum;
use crate::predict::{FramePredictor, Prediction};

/// How a model was trained (kept in the model file).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainingInfo {
    /// Samples per class.
    pub samples_per_class: Vec<usize>,
    /// Frames that contributed samples.
    pub frames: usize,
    /// Forest settings.
    pub params: ForestParams,
    /// The features chosen from the scribbles (`None`: every feature of the configuration).
    #[serde(default)]
    pub selection: Option<super::select::Choice>,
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

/// A forest trained on `columns` of the samples only, whose splits name columns of the full rows
/// (so it reads the full feature stack).
fn forest_on_columns(
    samples: &Samples,
    columns: &[u16],
    classes: usize,
    params: &ForestParams,
    cancel: &Cancel,
) -> Result<Forest, LearnError> {
    let x = super::select::project(samples, 0..samples.len(), columns);
    let mut forest = Forest::train(&x, &samples.y, columns.len(), classes, params, cancel)?;
    for tree in &mut forest.trees {
        for node in tree.nodes.iter_mut().filter(|n| !n.leaf) {
            node.feature = columns[node.feature as usize];
        }
    }
    forest.features = samples.features;
    Ok(forest)
}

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
        Self::fit(features, quantizer, samples, class_names, frames, params, None, cancel)
    }

    /// Chooses the features from the scribbles ([`super::select::choose_or_reuse`]: whole strokes
    /// held out; `previous` is reused while the strokes have not grown by half) and trains on the
    /// chosen ones only. The model still reads the full feature stack (its splits name columns of
    /// it), so features, files and prediction are the same as [`Classifier::train`]'s.
    #[allow(clippy::too_many_arguments)]
    pub fn train_selected(
        features: FeatureConfig,
        quantizer: Quantizer,
        samples: &Samples,
        class_names: Vec<String>,
        frames: usize,
        params: &ForestParams,
        previous: Option<&super::select::Choice>,
        cancel: &Cancel,
    ) -> Result<Self, LearnError> {
        let classes = class_names.len();
        let choice = super::select::choose_or_reuse(&features, samples, classes, params, previous, cancel)?;
        Self::fit(features, quantizer, samples, class_names, frames, params, Some(choice), cancel)
    }

    /// Trains on every feature, or on the columns `selection` chose, and records how.
    #[allow(clippy::too_many_arguments)]
    fn fit(
        features: FeatureConfig,
        quantizer: Quantizer,
        samples: &Samples,
        class_names: Vec<String>,
        frames: usize,
        params: &ForestParams,
        selection: Option<super::select::Choice>,
        cancel: &Cancel,
    ) -> Result<Self, LearnError> {
        let classes = class_names.len();
        if samples.per_class(classes).iter().filter(|&&n| n > 0).count() < 2 {
            return Err(LearnError::Mismatch(
                "scribbles of at least two classes are needed (for example background and one object)".into(),
            ));
        }
        let forest = match selection.as_ref().filter(|c| c.columns.len() != samples.features) {
            Some(choice) => forest_on_columns(samples, &choice.columns, classes, params, cancel)?,
            None => Forest::train(&samples.x, &samples.y, samples.features, classes, params, cancel)?,
        };
        let info =
            TrainingInfo { samples_per_class: samples.per_class(classes), frames, params: params.clone(), selection };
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
        let sums = labels
            .par_chunks_mut(block)
            .zip(confidence.par_chunks_mut(block))
            .zip(margin.par_chunks_mut(block))
            .enumerate()
            .map(|(by, ((l, c), m))| {
                if cancel.is_cancelled() {
                    return Err(LearnError::Cancelled);
                }
                let y = (by * step + step / 2).min(h - 1);
                let rows = l.len() / w;
                let mut sum = vec![0f32; classes];
                let mut block_sum = UncertaintySum::default();
                for bx in (0..w).step_by(step) {
                    let x = (bx + step / 2).min(w - 1);
                    sum.iter_mut().for_each(|v| *v = 0.0);
                    self.forest.accumulate(stack.pixel(y * w + x), &mut sum);
                    sum.iter_mut().for_each(|v| *v /= trees);
                    let (k, p, g) = Forest::decide(&sum);
                    let end = (bx + step).min(w);
                    block_sum.add(&sum, g, (rows * (end - bx)) as f64);
                    let (p, g) = ((p * 255.0).round() as u8, (g * 255.0).round() as u8);
                    for r in 0..rows {
                        l[r * w + bx..r * w + end].fill(k);
                        c[r * w + bx..r * w + end].fill(p);
                        m[r * w + bx..r * w + end].fill(g);
                    }
                }
                Ok(block_sum)
            })
            .collect::<Result<Vec<_>, LearnError>>()?;
        let sum = sums.into_iter().fold(UncertaintySum::default(), UncertaintySum::merge);
        let plane = |v: Vec<u8>| Plane::from_pixels(w as u32, h as u32, v).unwrap_or_else(|| Plane::filled(1, 1, 0));
        Ok(Prediction {
            labels: plane(labels),
            confidence: plane(confidence),
            margin: plane(margin),
            uncertainty: sum.finish(classes),
        })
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
        let bytes = crate::base::files::read_bounded(path, crate::base::files::MAX_MODEL_FILE)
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
        let mut r = crate::base::bytes::ByteReader::new(bytes, 0);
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
        let q = &header.quantizer;
        if header.feature_count != header.features.feature_count()
            || q.lo.len() != header.feature_count
            || q.hi.len() != header.feature_count
        {
            return Err("feature counts in the header disagree (features, quantizer lo and hi)".into());
        }
        if q.lo.iter().chain(&q.hi).any(|v| !v.is_finite()) {
            return Err("the quantizer holds a value that is not a finite number".into());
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
                nodes.push(trees::Node { feature, threshold, leaf, index: r.u32()? });
            }
            let m = r.u32()? as usize;
            r.need(m.saturating_mul(4))?;
            let mut leaf_probabilities = Vec::with_capacity(m);
            for _ in 0..m {
                leaf_probabilities.push(r.f32()?);
            }
            trees.push(trees::Tree { nodes, leaf_probabilities });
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::raster::Labels;
    use crate::predict::forest::{Modalities, NOT_ANNOTATED};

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
            celsius: None,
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
    fn a_forest_on_some_columns_reads_the_full_rows_as_one_trained_on_those_columns() {
        let mut samples = Samples::new(4);
        for i in 0..200u32 {
            let class = (i % 2) as u8;
            let v = (i * 37 % 97) as u8;
            samples.x.extend_from_slice(&[v, 100 * class + v % 50, 255 - v, (i % 13) as u8]);
            samples.y.push(class);
            samples.groups.push(i / 10);
        }
        let params = ForestParams { trees: 6, ..ForestParams::default() };
        let cancel = Cancel::new();
        let columns = [1u16, 3];
        let wide = forest_on_columns(&samples, &columns, 2, &params, &cancel).unwrap();
        assert_eq!(wide.features, 4);
        wide.validate().unwrap();
        let x = super::super::select::project(&samples, 0..samples.len(), &columns);
        let narrow = Forest::train(&x, &samples.y, 2, 2, &params, &cancel).unwrap();
        for row in 0..samples.len() {
            let full = &samples.x[row * 4..row * 4 + 4];
            assert_eq!(wide.predict_proba(full), narrow.predict_proba(&[full[1], full[3]]));
        }
        assert!(wide.trees.iter().flat_map(|t| &t.nodes).filter(|n| !n.leaf).all(|n| n.feature == 1 || n.feature == 3));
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
        bad.forest.trees[0].nodes[0] = trees::Node { feature: 0, threshold: 0, leaf: false, index: 1_000_000 };
        assert!(Classifier::from_bytes(&bad.to_bytes()).unwrap_err().contains("outside"));
        // A huge node count in a small file is refused before allocating.
        let mut huge = model.to_bytes();
        let json_len = u32::from_le_bytes(huge[8..12].try_into().unwrap()) as usize;
        huge[12 + json_len..16 + json_len].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(Classifier::from_bytes(&huge).unwrap_err().contains("truncated"));
        // A quantizer whose `hi` is shorter than `lo` used to load and then panic in prediction.
        let mut short_hi = model.clone();
        short_hi.quantizer.hi.pop();
        assert!(Classifier::from_bytes(&short_hi.to_bytes()).unwrap_err().contains("quantizer"));
        // Not a number (written as JSON null) is refused too.
        let mut nan = model.clone();
        nan.quantizer.lo[0] = f32::NAN;
        assert!(Classifier::from_bytes(&nan.to_bytes()).is_err());
        // A forest without trees used to load and predict background everywhere.
        let mut empty = model.clone();
        empty.forest.trees.clear();
        assert!(Classifier::from_bytes(&empty.to_bytes()).unwrap_err().contains("no trees"));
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
}
