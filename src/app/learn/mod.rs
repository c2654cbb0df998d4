//! The Learn panel and the cross-modal assist tools: training scribbles, the live pixel classifier
//! (features, training and prediction run as background jobs; a newer request drops the stale
//! job, which cancels it), prediction and uncertainty layers, accept, apply to frames, save/load
//! model; the magic wand and the thermal-range brush constraint.

use std::path::PathBuf;
use std::sync::Arc;

use egui::{Color32, Pos2};

use super::{Tool, WorkbenchApp};
use crate::app::settings::{PaneContent, ThermalSource};
use crate::base::jobs::{Job, Waker};
use crate::dataset::Dataset;
use crate::edit::accept::AcceptOptions;
use crate::edit::assist::{WandCosts, WandSource};
use crate::edit::workbench::Workbench;
use crate::predict::forest::{
    self, Classifier, FeatureConfig, FeatureStack, ForestParams, LearnError, Modalities, Quantizer, TrainingSet, recipe,
};
use crate::predict::network::runtime::BackendChoice;
use crate::predict::network::{Architecture, LoadOptions, Network};
use crate::predict::{self, ApplyScope, BatchOptions, BatchReport, FramePredictor, Prediction};
use crate::render::overlay;

/// Colour of background scribbles (the background class colour, black, would vanish on dark frames).
pub const BACKGROUND_SCRIBBLE: [u8; 4] = [255, 220, 0, 255];

/// Name of the prediction set the Learn panel writes.
pub const FOREST_SET: &str = "forest";

type PredictResult = Result<Prediction, LearnError>;
type FeaturesResult = Result<(FeatureStack, Quantizer), LearnError>;
type TrainResult = Result<(Classifier, Prediction, f32), LearnError>;
/// Frame, bounds and thermal plane a range mask was computed for.
type MaskKey = (usize, u32, u32, ThermalSource);
/// Frame, prediction generation, low-confidence threshold bits and resolution of the textures.
type TextureKey = (usize, u64, u32, bool);

/// A prediction of one frame, with where it came from.
pub struct LivePrediction {
    /// Dataset index of the frame.
    pub frame: usize,
    /// The prediction.
    pub prediction: Prediction,
    /// False for the reduced-resolution preview.
    pub full: bool,
    /// Model that made it (recorded when it is accepted).
    pub source: String,
    generation: u64,
}

/// The magic wand in progress: costs from the seed and the tolerance shown.
pub struct WandState {
    frame: usize,
    costs: WandCosts,
    /// Tolerance of the preview.
    pub tolerance: u16,
    drag_origin: Option<(Pos2, u16)>,
    texture: Option<(u16, egui::TextureHandle)>,
}

/// Which end of the thermal range the next click picks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RangePick {
    /// Lower bound.
    Lo,
    /// Upper bound.
    Hi,
}

/// "Only where thermal is inside [lo, hi]".
#[derive(Default)]
pub struct ThermalRange {
    /// Constraint on.
    pub enabled: bool,
    /// Lower bound (8-bit value or raw counts, per the thermal source).
    pub lo: u32,
    /// Upper bound.
    pub hi: u32,
    /// The next click in a pane sets a bound.
    pub picking: Option<RangePick>,
    mask: Option<(MaskKey, Arc<Vec<bool>>)>,
}

/// Learn-panel state.
#[derive(Default)]
pub struct LearnState {
    quantizer: Option<(FeatureConfig, Quantizer)>,
    features: Option<(usize, FeatureConfig, Arc<FeatureStack>)>,
    features_job: Option<(usize, FeatureConfig, Job<FeaturesResult>)>,
    train_job: Option<(usize, u64, Job<TrainResult>)>,
    predict_job: Option<(usize, u64, Job<PredictResult>)>,
    apply_job: Option<Job<BatchReport>>,
    network_job: Option<Job<Result<Network, String>>>,
    /// The loaded network, if any.
    pub network: Option<Arc<Network>>,
    predict_source: String,
    want_train: bool,
    want_predict: bool,
    generation: u64,
    /// The trained (or loaded) classifier.
    pub model: Option<Arc<Classifier>>,
    /// The latest prediction.
    pub prediction: Option<LivePrediction>,
    /// What the classifier did last.
    pub status: String,
    /// Classes "accept" copies (by id); empty means all.
    pub accept_classes: Vec<bool>,
    textures: Option<(TextureKey, egui::TextureHandle, egui::TextureHandle)>,
    scribble_texture: Option<((usize, u64), egui::TextureHandle)>,
    /// The magic wand in progress.
    pub wand: Option<WandState>,
    /// The thermal-range constraint.
    pub range: ThermalRange,
}

fn source_is_network(p: &Option<LivePrediction>) -> bool {
    p.as_ref().is_some_and(|p| p.source != FOREST_SET)
}

impl WorkbenchApp {
    /// Learn-panel state (tests).
    pub fn learn(&self) -> &LearnState {
        &self.learn
    }

    /// Learn-panel state, mutable (tests).
    pub fn learn_mut(&mut self) -> &mut LearnState {
        &mut self.learn
    }

    pub(super) fn waker(&self) -> Option<Waker> {
        self.ctx.clone().map(|ctx| Arc::new(move || ctx.request_repaint()) as Waker)
    }

    fn feature_config(&self) -> FeatureConfig {
        FeatureConfig {
            modalities: self.settings.learn.modalities,
            thermal: self.settings.learn.thermal,
            ..FeatureConfig::default()
        }
    }

    /// Asks for a retrain on the current scribbles (after features are ready).
    pub fn request_training(&mut self) {
        self.learn.want_train = true;
        self.learn.want_predict = false;
    }

    /// Per-frame logic: start and collect jobs.
    pub(super) fn learn_logic(&mut self) {
        let Some(wb) = &self.workbench else { return };
        let Some(session) = wb.current() else { return };
        let frame = session.index();
        let config = self.feature_config();
        // Features of the current frame: needed when training or predicting is wanted.
        let features_ready = self.learn.features.as_ref().is_some_and(|(f, c, _)| *f == frame && *c == config);
        if let Some((f, c, job)) = &mut self.learn.features_job
            && let Some(result) = job.poll()
        {
            let (f, c) = (*f, c.clone());
            self.learn.features_job = None;
            match result {
                Ok((stack, q)) => {
                    if self.learn.quantizer.as_ref().is_none_or(|(qc, _)| *qc != c) {
                        self.learn.quantizer = Some((c.clone(), q));
                    }
                    self.learn.features = Some((f, c, Arc::new(stack)));
                }
                Err(e) if e.is_cancelled() => {}
                Err(e) => {
                    self.learn.status = format!("Features failed: {e}");
                    self.learn.want_train = false;
                    self.learn.want_predict = false;
                }
            }
            return;
        }
        let live_predict = self.settings.learn.live && self.learn.model.is_some();
        let prediction_current = self.learn.prediction.as_ref().is_some_and(|p| p.frame == frame);
        if live_predict && !prediction_current && self.learn.predict_job.is_none() && self.learn.train_job.is_none() {
            self.learn.want_predict = true;
        }
        let wanted = self.learn.want_train || self.learn.want_predict;
        if wanted && !features_ready {
            let running = self.learn.features_job.as_ref().is_some_and(|(f, c, _)| *f == frame && *c == config);
            if !running {
                let data = session.data().clone();
                let quantizer = self.learn.quantizer.as_ref().filter(|(c, _)| *c == config).map(|(_, q)| q.clone());
                let c = config.clone();
                self.learn.status = "Computing features...".into();
                match Job::spawn("learn-features", self.waker(), move |cancel, _| {
                    forest::features::compute(&data, &c, quantizer.as_ref(), cancel).map_err(LearnError::from)
                }) {
                    Ok(job) => self.learn.features_job = Some((frame, config, job)),
                    Err(e) => self.learn.status = e.to_string(),
                }
            }
        } else if self.learn.want_train && features_ready {
            self.learn.want_train = false;
            self.start_training();
        } else if self.learn.want_predict && features_ready {
            self.learn.want_predict = false;
            self.start_prediction(1);
        }
        self.collect_learn_jobs();
    }

    fn start_training(&mut self) {
        let (Some(wb), Some((frame, config, stack))) = (&self.workbench, &self.learn.features) else { return };
        let Some(session) = wb.current() else { return };
        let Some((_, quantizer)) = self.learn.quantizer.clone() else { return };
        let (frame, config, stack) = (*frame, config.clone(), stack.clone());
        let scribbles = session.scribbles().clone();
        let names: Vec<String> = wb.dataset().classes().classes.iter().map(|c| c.name.clone()).collect();
        let reviewed = if self.settings.learn.include_reviewed {
            recipe::reviewed_frames(wb.dataset(), Some(frame))
        } else {
            Vec::new()
        };
        let dataset = if reviewed.is_empty() { None } else { Some(wb.dataset().clone()) };
        let params = ForestParams { trees: self.settings.learn.trees.clamp(1, 500), ..ForestParams::default() };
        self.learn.generation += 1;
        let generation = self.learn.generation;
        self.learn.status = "Training...".into();
        let job = Job::spawn("learn-train", self.waker(), move |cancel, _| {
            let started = std::time::Instant::now();
            let mut set = TrainingSet::new(config, names.len(), Some(quantizer));
            set.add_stack(&stack, &scribbles, forest::DEFAULT_MAX_PER_CLASS, generation)?;
            if let Some(dataset) = dataset {
                for i in reviewed {
                    let data = dataset.load_frame(i).map_err(|e| LearnError::Mismatch(e.to_string()))?;
                    set.add_frame(&data, &data.labels, recipe::REVIEWED_PER_CLASS, i as u64, cancel)?;
                }
            }
            let model = set.train(names, &params, cancel)?;
            let preview = model.predict_stack(&stack, 4, cancel)?;
            Ok((model, preview, started.elapsed().as_secs_f32()))
        });
        match job {
            // Replacing the old job drops it, which cancels it.
            Ok(job) => {
                self.learn.train_job = Some((frame, generation, job));
                self.learn.predict_job = None;
            }
            Err(e) => self.learn.status = e.to_string(),
        }
    }

    fn start_prediction(&mut self, step: u32) {
        self.learn.predict_source = FOREST_SET.into();
        let (Some(model), Some((frame, _, stack))) = (self.learn.model.clone(), &self.learn.features) else { return };
        let (frame, stack) = (*frame, stack.clone());
        let generation = self.learn.generation;
        match Job::spawn("learn-predict", self.waker(), move |cancel, _| model.predict_stack(&stack, step, cancel)) {
            Ok(job) => self.learn.predict_job = Some((frame, generation, job)),
            Err(e) => self.learn.status = e.to_string(),
        }
    }

    fn collect_learn_jobs(&mut self) {
        if let Some((frame, generation, job)) = &mut self.learn.train_job
            && let Some(result) = job.poll()
        {
            let (frame, generation) = (*frame, *generation);
            self.learn.train_job = None;
            match result {
                Ok((model, preview, secs)) => {
                    let per_class = &model.info.samples_per_class;
                    self.learn.status = format!(
                        "Trained {} trees on {} samples ({} frame{}) in {:.2} s",
                        model.forest.trees.len(),
                        per_class.iter().sum::<usize>(),
                        model.info.frames,
                        if model.info.frames == 1 { "" } else { "s" },
                        secs
                    );
                    self.learn.model = Some(Arc::new(model));
                    self.learn.prediction = Some(LivePrediction {
                        frame,
                        prediction: preview,
                        full: false,
                        source: FOREST_SET.into(),
                        generation,
                    });
                    self.start_prediction(1);
                }
                Err(e) if e.is_cancelled() => {}
                Err(e) => self.learn.status = format!("Training failed: {e}"),
            }
        }
        if let Some((frame, generation, job)) = &mut self.learn.predict_job
            && let Some(result) = job.poll()
        {
            let (frame, generation) = (*frame, *generation);
            self.learn.predict_job = None;
            match result {
                Ok(prediction) => {
                    let source = self.learn.predict_source.clone();
                    self.learn.prediction = Some(LivePrediction { frame, prediction, full: true, source, generation });
                    if source_is_network(&self.learn.prediction) {
                        self.learn.status = format!("{} prediction ready", self.learn.predict_source);
                    }
                }
                Err(e) if e.is_cancelled() => {}
                Err(e) => self.learn.status = format!("Prediction failed: {e}"),
            }
        }
        if let Some(job) = &mut self.learn.network_job
            && let Some(result) = job.poll()
        {
            self.learn.network_job = None;
            match result {
                Ok(net) => {
                    self.learn.status = format!(
                        "Loaded {} ({} classes, {}); Predict runs it on this frame",
                        net.architecture.name(),
                        net.classes,
                        net.backend.name()
                    );
                    self.learn.network = Some(Arc::new(net));
                }
                Err(e) => self.error = Some(format!("Network not loaded: {e}")),
            }
        }
        if let Some(job) = &mut self.learn.apply_job
            && let Some(report) = job.poll()
        {
            self.learn.apply_job = None;
            self.learn.status = format!(
                "Applied to frames: {} predicted, {} already done, {} failed{}",
                report.done,
                report.skipped,
                report.failed.len(),
                if report.cancelled { " (cancelled)" } else { "" }
            );
            if let Some(first) = report.failed.first() {
                self.error = Some(format!("{} frames failed, e.g. {first}", report.failed.len()));
            }
            // Model review picks the new set up.
            let open = self.eval.open;
            self.eval = super::model_review::ModelReviewState::default();
            self.eval.open = open;
        }
    }

    /// True while any classifier job runs.
    pub fn learning_busy(&self) -> bool {
        self.learn.features_job.is_some()
            || self.learn.train_job.is_some()
            || self.learn.predict_job.is_some()
            || self.learn.network_job.is_some()
            || self.learn.want_train
            || self.learn.want_predict
    }

    /// Runs the learn logic until every job is done (tests).
    pub fn wait_for_learning(&mut self) {
        for _ in 0..10_000 {
            self.learn_logic();
            if !self.learning_busy() && self.learn.apply_job.is_none() {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    }

    /// The prediction "accept" and the layers use for the current frame: the live one, else model
    /// review's set A (with full confidence).
    pub fn current_prediction(&self) -> Option<(Prediction, String)> {
        let frame = self.workbench.as_ref()?.current_index()?;
        if let Some(p) = self.learn.prediction.as_ref().filter(|p| p.frame == frame) {
            return Some((p.prediction.clone(), p.source.clone()));
        }
        let labels = self.eval.current_prediction.clone()?;
        let (w, h) = labels.size();
        let name = self.eval.a.and_then(|a| self.eval.sets.get(a)).map_or("model".into(), |s| s.name.clone());
        let full = crate::base::raster::Plane::filled(w, h, 255u8);
        Some((Prediction { labels, confidence: full.clone(), margin: full }, name))
    }

    /// Copies the prediction into the label with the panel's filters; one undo step.
    pub fn accept_prediction(&mut self) {
        if !self.can_edit() {
            self.status = "Read-only: this frame is locked by someone else".into();
            return;
        }
        let Some((prediction, source)) = self.current_prediction() else {
            self.status =
                "No prediction for this frame: paint scribbles and train (U), or pick a prediction set (F3)".into();
            return;
        };
        let classes = (!self.learn.accept_classes.is_empty() && self.learn.accept_classes.iter().any(|c| !c))
            .then(|| self.learn.accept_classes.clone());
        let options = AcceptOptions {
            min_confidence: self.settings.learn.accept_min_confidence,
            classes,
            only_background: self.settings.learn.accept_only_background,
        };
        let rule = self.rule();
        let Some(s) = self.workbench.as_mut().and_then(Workbench::current_mut) else { return };
        self.status = if s.accept_prediction(&prediction, &options, &rule, &source) {
            format!("Accepted the {source} prediction (Ctrl+Z undoes it)")
        } else {
            "Accepting changed nothing (filters, protected classes or Preserve mode)".into()
        };
    }

    /// Runs the classifier over frames of the current split in the background.
    pub fn apply_to_frames(&mut self, only_unlabelled: bool) {
        let Some(model) = self.learn.model.clone() else {
            self.status = "Train or load a model first".into();
            return;
        };
        let scope = if only_unlabelled { ApplyScope::UnlabelledInSplit } else { ApplyScope::Split };
        self.start_apply(model, FOREST_SET.to_owned(), scope);
    }

    /// Runs the loaded network over the frames of `scope` in the background, into
    /// `<split>/predictions/<architecture>/`.
    pub fn apply_network_to_frames(&mut self, scope: ApplyScope) {
        let Some(net) = self.learn.network.clone() else {
            self.status = "Load a network first (Learn panel, Network)".into();
            return;
        };
        let name = net.architecture.name().to_owned();
        self.start_apply(net, name, scope);
    }

    fn start_apply(&mut self, predictor: Arc<dyn FramePredictor + Send + Sync>, name: String, scope: ApplyScope) {
        let Some(wb) = &self.workbench else { return };
        let split = wb.current_index().map(|i| wb.dataset().frames()[i].split.clone());
        let frames = scope.frames(wb.dataset(), split.as_deref());
        let dataset: Dataset = wb.dataset().clone();
        let options = BatchOptions { overwrite: true, shard: None };
        match Job::spawn("learn-apply", self.waker(), move |cancel, progress| {
            predict::run_batch(&dataset, &frames, &name, predictor.as_ref(), &options, cancel, progress)
        }) {
            Ok(job) => self.learn.apply_job = Some(job),
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    /// Loads a network checkpoint in the background (reading, building and optimising take a while).
    pub fn load_network_from(&mut self, architecture: Architecture, path: PathBuf) {
        self.learn.status = format!("Loading {} from {}...", architecture.name(), path.display());
        let options = LoadOptions {
            backend: self.settings.learn.network_backend,
            threads: 0,
            ort_library: self.settings.learn.ort_library.clone(),
        };
        let classes = self.workbench.as_ref().map(|w| w.dataset().classes().clone());
        match Job::spawn("network-load", self.waker(), move |_, _| {
            let net = Network::load(architecture, &path, &options).map_err(|e| e.to_string())?;
            if let Some(classes) = &classes {
                classes.check_model_classes(net.classes, &path.display().to_string())?;
            }
            Ok(net)
        }) {
            Ok(job) => self.learn.network_job = Some(job),
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    /// Predicts the current frame with the loaded network in the background; the result becomes
    /// the prediction layer (accept, uncertainty) like the forest's.
    pub fn predict_with_network(&mut self) {
        let (Some(net), Some(session)) =
            (self.learn.network.clone(), self.workbench.as_ref().and_then(Workbench::current))
        else {
            self.status = "Load a network first (Learn panel, Network)".into();
            return;
        };
        let (frame, data) = (session.index(), session.data().clone());
        self.learn.generation += 1;
        let generation = self.learn.generation;
        self.learn.status = format!("Running {}...", net.architecture.name());
        self.learn.predict_source = net.architecture.name().into();
        match Job::spawn("network-predict", self.waker(), move |_, _| {
            net.predict(&data).map_err(|e| LearnError::Mismatch(e.to_string()))
        }) {
            Ok(job) => self.learn.predict_job = Some((frame, generation, job)),
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    /// Saves the classifier to a file.
    pub fn save_model_to(&mut self, path: PathBuf) {
        let Some(model) = &self.learn.model else { return };
        match model.save(&path) {
            Ok(()) => self.status = format!("Saved model {}", path.display()),
            Err(e) => self.error = Some(format!("{e}")),
        }
    }

    /// Loads a classifier file and predicts the current frame with it.
    pub fn load_model_from(&mut self, path: PathBuf) {
        let fits = |m: &Classifier| match self.workbench.as_ref() {
            Some(w) => w.dataset().classes().check_model_classes(m.class_names.len(), &path.display().to_string()),
            None => Ok(()),
        };
        match Classifier::load(&path).map_err(|e| e.to_string()).and_then(|m| fits(&m).map(|()| m)) {
            Ok(m) => {
                self.settings.learn.modalities = m.features.modalities;
                self.settings.learn.thermal = m.features.thermal;
                // The loaded model's feature set and quantisation replace the session's.
                let config = m.features.clone();
                self.learn.quantizer = Some((config, m.quantizer.clone()));
                self.learn.features = None;
                self.learn.model = Some(Arc::new(m));
                self.learn.prediction = None;
                self.learn.want_predict = true;
                self.status = format!("Loaded model {}", path.display());
            }
            Err(e) => self.error = Some(e),
        }
    }

    /// Called when the frame changes: drop per-frame state.
    pub(super) fn learn_frame_changed(&mut self) {
        self.learn.wand = None;
        self.learn.scribble_texture = None;
        self.learn.train_job = None;
        self.learn.predict_job = None;
        self.learn.features_job = None;
        self.learn.want_train = false;
    }

    // ---- display -------------------------------------------------------------------------------

    /// Rebuilds the prediction, uncertainty and scribble textures when what they show changed.
    pub(super) fn refresh_learn_textures(&mut self, ctx: &egui::Context) {
        let Some(wb) = self.workbench.as_mut() else { return };
        let Some(session) = wb.current_mut() else { return };
        let frame = session.index();
        let (w, h) = session.labels().size();
        let size = [w as usize, h as usize];
        let colors = wb.dataset().classes().color_table();
        let Some(session) = wb.current_mut() else { return };
        let scribble_key = (frame, session.scribble_history().revision());
        let changed = session.take_changed_scribbles().is_some();
        if changed || self.learn.scribble_texture.as_ref().is_none_or(|(k, _)| *k != scribble_key) {
            let mut table = overlay::class_rgba_table(&colors, 255);
            // Background is black in every class set: draw its scribbles in yellow to see them.
            table[0] = BACKGROUND_SCRIBBLE;
            table[forest::NOT_ANNOTATED as usize] = [0, 0, 0, 0];
            let rgba = overlay::class_rgba(session.scribbles(), &table);
            let image = egui::ColorImage::from_rgba_unmultiplied(size, &rgba);
            match &mut self.learn.scribble_texture {
                Some((k, tex)) if k.0 == frame => {
                    tex.set(image, egui::TextureOptions::NEAREST);
                    *k = scribble_key;
                }
                _ => {
                    let tex = ctx.load_texture("scribbles", image, egui::TextureOptions::NEAREST);
                    self.learn.scribble_texture = Some((scribble_key, tex));
                }
            }
        }
        let Some(p) = self.learn.prediction.as_ref().filter(|p| p.frame == frame && p.prediction.size() == (w, h))
        else {
            self.learn.textures = None;
            return;
        };
        let threshold_bits = self.settings.learn.low_confidence.to_bits();
        let key = (frame, p.generation, threshold_bits, p.full);
        if self.learn.textures.as_ref().is_some_and(|(k, _, _)| *k == key) {
            return;
        }
        let rgba = overlay::class_rgba(&p.prediction.labels, &overlay::class_rgba_table(&colors, 255));
        let options = egui::TextureOptions::NEAREST;
        let prediction =
            ctx.load_texture("learn-prediction", egui::ColorImage::from_rgba_unmultiplied(size, &rgba), options);
        let uncertainty = ctx.load_texture(
            "learn-uncertainty",
            egui::ColorImage::from_rgba_unmultiplied(
                size,
                &p.prediction.uncertainty_rgba(self.settings.learn.low_confidence),
            ),
            options,
        );
        self.learn.textures = Some((key, prediction, uncertainty));
    }

    /// Draws the Learn layers of a pane (prediction, uncertainty, scribbles, wand preview). Returns
    /// true when it drew the pane's prediction content itself.
    pub(super) fn paint_learn_layers(
        &self,
        painter: &egui::Painter,
        image_rect: egui::Rect,
        content: PaneContent,
    ) -> bool {
        let uv = egui::Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
        let mut drew_content = false;
        if let Some((_, prediction, uncertainty)) = &self.learn.textures {
            match content {
                PaneContent::PredictionOverRgb => {
                    painter.image(prediction.id(), image_rect, uv, Color32::from_white_alpha(170));
                    drew_content = true;
                }
                PaneContent::Uncertainty => {
                    painter.image(uncertainty.id(), image_rect, uv, Color32::WHITE);
                    drew_content = true;
                }
                PaneContent::LabelsOverRgb | PaneContent::LabelsOverThermal
                    if self.settings.learn.prediction_over_labels =>
                {
                    let a = (self.settings.learn.prediction_opacity.clamp(0.0, 1.0) * 255.0) as u8;
                    painter.image(prediction.id(), image_rect, uv, Color32::from_white_alpha(a));
                }
                _ => {}
            }
        }
        let scribble_pane = matches!(content, PaneContent::LabelsOverRgb | PaneContent::LabelsOverThermal);
        if (scribble_pane || self.tool == Tool::Scribble)
            && let Some((_, tex)) = &self.learn.scribble_texture
        {
            painter.image(tex.id(), image_rect, uv, Color32::WHITE);
        }
        if let Some((_, tex)) = self.learn.wand.as_ref().and_then(|w| w.texture.as_ref()) {
            painter.image(tex.id(), image_rect, uv, Color32::WHITE);
        }
        drew_content
    }

    // ---- wand ----------------------------------------------------------------------------------

    /// Seeds the wand at an image pixel (click).
    pub fn wand_seed(&mut self, pos_in_image: (f32, f32)) {
        let Some(session) = self.workbench.as_ref().and_then(Workbench::current) else { return };
        if pos_in_image.0 < 0.0 || pos_in_image.1 < 0.0 {
            return;
        }
        let seed = (pos_in_image.0 as u32, pos_in_image.1 as u32);
        let source = self.settings.wand_source;
        match WandCosts::compute(session.data(), source, seed) {
            Ok(costs) => {
                let tolerance = self.settings.wand_tolerance.min(source.max_tolerance());
                self.learn.wand =
                    Some(WandState { frame: session.index(), costs, tolerance, drag_origin: None, texture: None });
                self.status =
                    format!("Wand on {}: drag to change the tolerance, Enter commits, Esc cancels", source.label());
            }
            Err(e) => self.status = format!("Wand: {e}"),
        }
    }

    /// Sets the wand's tolerance (drag or slider).
    pub fn set_wand_tolerance(&mut self, tolerance: u16) {
        if let Some(w) = &mut self.learn.wand {
            w.tolerance = tolerance.min(w.costs.source.max_tolerance());
            self.settings.wand_tolerance = w.tolerance;
        }
    }

    /// Commits the wand region as the selected class; one undo step.
    pub fn commit_wand(&mut self) {
        let Some(wand) = self.learn.wand.take() else { return };
        let (class, rule) = (self.class, self.rule());
        let Some(s) = self.workbench.as_mut().and_then(Workbench::current_mut) else { return };
        if s.index() != wand.frame {
            return;
        }
        self.status = if s.wand(&wand.costs, wand.tolerance, class, &rule) {
            format!("Wand: {} px", wand.costs.area(wand.tolerance))
        } else {
            "Wand changed nothing (same class, protected, Preserve mode or thermal range)".into()
        };
    }

    pub(super) fn wand_input(&mut self, response: &egui::Response, to_image: impl Fn(Pos2) -> (f32, f32)) {
        if response.drag_started_by(egui::PointerButton::Primary)
            && let Some(pos) = response.interact_pointer_pos()
        {
            self.wand_seed(to_image(pos));
            if let Some(w) = &mut self.learn.wand {
                w.drag_origin = Some((pos, w.tolerance));
            }
        } else if response.clicked()
            && let Some(pos) = response.interact_pointer_pos()
        {
            self.wand_seed(to_image(pos));
        }
        if response.dragged_by(egui::PointerButton::Primary)
            && let Some(pos) = response.interact_pointer_pos()
            && let Some((origin, start)) = self.learn.wand.as_ref().and_then(|w| w.drag_origin)
        {
            let max = self.learn.wand.as_ref().map_or(255, |w| w.costs.source.max_tolerance()) as f32;
            // A full pane width of drag spans the whole tolerance range.
            let per_px = max / response.rect.width().max(1.0);
            let t = (start as f32 + (pos.x - origin.x) * per_px).clamp(0.0, max);
            self.set_wand_tolerance(t.round() as u16);
        }
        if response.drag_stopped()
            && let Some(w) = &mut self.learn.wand
        {
            w.drag_origin = None;
        }
    }

    pub(super) fn refresh_wand_texture(&mut self, ctx: &egui::Context) {
        let Some(wb) = &self.workbench else { return };
        let colors = wb.dataset().classes().color_table();
        let current = wb.current_index();
        let class = self.class;
        let Some(w) = &mut self.learn.wand else { return };
        if Some(w.frame) != current {
            self.learn.wand = None;
            return;
        }
        if w.texture.as_ref().is_some_and(|(t, _)| *t == w.tolerance) {
            return;
        }
        let k = colors[class as usize];
        let (iw, ih) = w.costs.cost.size();
        let rgba: Vec<u8> = w
            .costs
            .region(w.tolerance)
            .into_iter()
            .flat_map(|inside| if inside { [k[0], k[1], k[2], 170] } else { [0, 0, 0, 0] })
            .collect();
        let image = egui::ColorImage::from_rgba_unmultiplied([iw as usize, ih as usize], &rgba);
        w.texture = Some((w.tolerance, ctx.load_texture("wand", image, egui::TextureOptions::NEAREST)));
    }

    // ---- thermal range -------------------------------------------------------------------------

    /// The mask of pixels inside the thermal range for the current frame, when the constraint is on.
    pub(super) fn thermal_range_mask(&mut self) -> Option<Arc<Vec<bool>>> {
        if !self.learn.range.enabled {
            return None;
        }
        let session = self.workbench.as_ref()?.current()?;
        let source = self.range_source();
        let key = (session.index(), self.learn.range.lo, self.learn.range.hi, source);
        if let Some((k, m)) = &self.learn.range.mask
            && *k == key
        {
            return Some(m.clone());
        }
        let d = session.data();
        let (lo, hi) = (self.learn.range.lo.min(self.learn.range.hi), self.learn.range.lo.max(self.learn.range.hi));
        let mask = match source {
            ThermalSource::Raw16 => crate::edit::assist::thermal_range_mask(d.thermal_raw.as_ref()?, lo, hi),
            ThermalSource::Agc8 => crate::edit::assist::thermal_range_mask(d.thermal.as_ref()?, lo, hi),
        };
        let mask = Arc::new(mask);
        self.learn.range.mask = Some((key, mask.clone()));
        Some(mask)
    }

    /// Which thermal plane the range reads: raw when shown and present, else 8-bit.
    pub fn range_source(&self) -> ThermalSource {
        let has_raw =
            self.workbench.as_ref().and_then(Workbench::current).is_some_and(|s| s.data().thermal_raw.is_some());
        if self.settings.thermal_source == ThermalSource::Raw16 && has_raw {
            ThermalSource::Raw16
        } else {
            ThermalSource::Agc8
        }
    }

    /// Thermal value at an image pixel in the range's units.
    fn thermal_at(&self, pos_in_image: (f32, f32)) -> Option<u32> {
        let d = self.workbench.as_ref()?.current()?.data().clone();
        let (x, y) = (pos_in_image.0.floor() as i64, pos_in_image.1.floor() as i64);
        match self.range_source() {
            ThermalSource::Raw16 => d.thermal_raw.as_ref()?.get(x, y).map(u32::from),
            ThermalSource::Agc8 => d.thermal.as_ref()?.get(x, y).map(u32::from),
        }
    }

    /// Sets a range bound from the pixel clicked while picking. Returns true when it consumed the click.
    pub(super) fn pick_range(&mut self, pos_in_image: (f32, f32)) -> bool {
        let Some(which) = self.learn.range.picking.take() else { return false };
        match self.thermal_at(pos_in_image) {
            Some(0) | None => self.status = "No thermal value there (hole or outside)".into(),
            Some(v) => {
                match which {
                    RangePick::Lo => self.learn.range.lo = v,
                    RangePick::Hi => self.learn.range.hi = v,
                }
                self.learn.range.enabled = true;
                self.status = format!("Thermal range {}..={}", self.learn.range.lo, self.learn.range.hi);
            }
        }
        true
    }

    // ---- panel ---------------------------------------------------------------------------------

    pub(super) fn assist_tools_ui(&mut self, ui: &mut egui::Ui) {
        if self.tool == Tool::Wand {
            ui.horizontal(|ui| {
                egui::ComboBox::new("wand-source", "wand reads")
                    .selected_text(self.settings.wand_source.label())
                    .show_ui(ui, |ui| {
                        for s in WandSource::ALL {
                            if ui.selectable_value(&mut self.settings.wand_source, s, s.label()).clicked() {
                                self.learn.wand = None;
                            }
                        }
                    });
            });
            let max = self.settings.wand_source.max_tolerance();
            let mut t = self.learn.wand.as_ref().map_or(self.settings.wand_tolerance, |w| w.tolerance).min(max);
            if ui.add(egui::Slider::new(&mut t, 0..=max).text("tolerance")).changed() {
                self.settings.wand_tolerance = t;
                self.set_wand_tolerance(t);
            }
            if let Some(w) = &self.learn.wand {
                let area = w.costs.area(w.tolerance);
                ui.horizontal(|ui| {
                    ui.label(format!("{area} px"));
                    if ui.button("Commit (Enter)").clicked() {
                        self.commit_wand();
                    }
                    if ui.button("Cancel (Esc)").clicked() {
                        self.learn.wand = None;
                    }
                });
            } else {
                ui.weak("Click a pane to seed; drag sideways to change the tolerance.");
            }
        }
        let source = self.range_source();
        let max = if source == ThermalSource::Raw16 { u16::MAX as u32 } else { 255 };
        ui.horizontal(|ui| {
            ui.checkbox(&mut self.learn.range.enabled, "Only where thermal in range")
                .on_hover_text(super::Command::ToggleThermalRange.help());
            ui.weak(if source == ThermalSource::Raw16 { "(raw)" } else { "(8-bit)" });
        });
        if self.learn.range.enabled {
            if self.learn.range.hi == 0 || self.learn.range.hi > max {
                self.learn.range.hi = max;
            }
            self.learn.range.lo = self.learn.range.lo.min(max);
            ui.add(egui::Slider::new(&mut self.learn.range.lo, 0..=max).text("low"));
            ui.add(egui::Slider::new(&mut self.learn.range.hi, 0..=max).text("high"));
            ui.horizontal(|ui| {
                let picking = self.learn.range.picking;
                if ui.selectable_label(picking == Some(RangePick::Lo), "Pick low").clicked() {
                    self.learn.range.picking = Some(RangePick::Lo);
                }
                if ui.selectable_label(picking == Some(RangePick::Hi), "Pick high").clicked() {
                    self.learn.range.picking = Some(RangePick::Hi);
                }
            });
        }
    }

    pub(super) fn learn_panel_ui(&mut self, ui: &mut egui::Ui) {
        let mut fired = Vec::new();
        egui::CollapsingHeader::new("Learn (pixel classifier)").default_open(true).show(ui, |ui| {
            ui.horizontal(|ui| {
                ui.checkbox(&mut self.settings.learn.live, "Live").on_hover_text(super::Command::ToggleLive.help());
                egui::ComboBox::new("learn-features", "features")
                    .selected_text(match self.settings.learn.modalities {
                        Modalities::Both => "RGB + thermal",
                        Modalities::Rgb => "RGB only",
                        Modalities::Thermal => "thermal only",
                    })
                    .show_ui(ui, |ui| {
                        ui.selectable_value(&mut self.settings.learn.modalities, Modalities::Both, "RGB + thermal");
                        ui.selectable_value(&mut self.settings.learn.modalities, Modalities::Rgb, "RGB only");
                        ui.selectable_value(&mut self.settings.learn.modalities, Modalities::Thermal, "thermal only");
                    });
            });
            ui.horizontal(|ui| {
                ui.selectable_value(&mut self.settings.learn.thermal, forest::ThermalInput::Agc8, "thermal 8-bit");
                ui.selectable_value(&mut self.settings.learn.thermal, forest::ThermalInput::Raw16, "raw 16-bit");
            });
            ui.checkbox(&mut self.settings.learn.include_reviewed, "Also learn from submitted / verified labels")
                .on_hover_text(format!(
                    "Adds up to {} reviewed frames, sampled per class",
                    recipe::MAX_REVIEWED_FRAMES
                ));
            ui.add(egui::Slider::new(&mut self.settings.learn.trees, 4..=200).logarithmic(true).text("trees"));
            ui.horizontal(|ui| {
                let text = format!("{} ({})", super::Command::Train.text(), super::Command::Train.shortcut_text());
                if ui.button(text).on_hover_text(super::Command::Train.help()).clicked() {
                    fired.push(super::Command::Train);
                }
                if ui.button("Clear scribbles").clicked()
                    && let Some(s) = self.workbench.as_mut().and_then(Workbench::current_mut)
                {
                    s.clear_scribbles();
                }
            });
            if self.learning_busy() {
                ui.horizontal(|ui| {
                    ui.spinner();
                    ui.label(&self.learn.status);
                });
            } else if !self.learn.status.is_empty() {
                ui.label(&self.learn.status);
            }
            if let Some(p) = &self.learn.prediction {
                ui.weak(if p.full { "prediction: full resolution" } else { "prediction: preview (1/4 resolution)" });
            }
            ui.separator();
            ui.checkbox(&mut self.settings.learn.prediction_over_labels, "Prediction over label panes");
            ui.add(
                egui::Slider::new(&mut self.settings.learn.prediction_opacity, 0.0..=1.0).text("prediction opacity"),
            );
            ui.add(egui::Slider::new(&mut self.settings.learn.low_confidence, 0.0..=1.0).text("low-confidence mark"));
            ui.separator();
            ui.label("Accept prediction");
            ui.add(egui::Slider::new(&mut self.settings.learn.accept_min_confidence, 0.0..=1.0).text("min confidence"));
            ui.checkbox(&mut self.settings.learn.accept_only_background, "only where label is background");
            if let Some(wb) = &self.workbench {
                let classes = wb.dataset().classes().classes.clone();
                if self.learn.accept_classes.len() != classes.len() {
                    self.learn.accept_classes = vec![true; classes.len()];
                }
                ui.horizontal_wrapped(|ui| {
                    for (i, c) in classes.iter().enumerate() {
                        ui.checkbox(&mut self.learn.accept_classes[i], &c.name);
                    }
                });
            }
            let accept = super::Command::AcceptPrediction;
            if ui
                .button(format!("{} ({})", accept.text(), accept.shortcut_text()))
                .on_hover_text(accept.help())
                .clicked()
            {
                fired.push(accept);
            }
            ui.separator();
            let has_model = self.learn.model.is_some();
            if let Some(job) = &self.learn.apply_job {
                ui.horizontal(|ui| {
                    let (done, total) = job.progress().get();
                    ui.add(egui::ProgressBar::new(job.progress().fraction()).text(format!("{done}/{total} frames")));
                    if ui.button("Cancel").clicked() {
                        job.cancel();
                    }
                });
            } else {
                ui.add_enabled_ui(has_model, |ui| {
                    ui.horizontal(|ui| {
                        if ui
                            .button("Apply to split")
                            .on_hover_text("Predict every frame of this split into predictions/forest/")
                            .clicked()
                        {
                            self.apply_to_frames(false);
                        }
                        if ui.button("Apply to unlabelled").clicked() {
                            self.apply_to_frames(true);
                        }
                    });
                });
            }
            ui.separator();
            ui.label("Network (PSTNet, MFNet, ONNX)");
            let arch = &mut self.settings.learn.network_architecture;
            egui::ComboBox::from_label("Architecture")
                .selected_text(arch.name())
                .show_ui(ui, |ui| {
                    for a in Architecture::ALL {
                        ui.selectable_value(arch, a, a.name()).on_hover_text(a.describe());
                    }
                })
                .response
                .on_hover_text(arch.describe());
            let backend = &mut self.settings.learn.network_backend;
            egui::ComboBox::from_label("Backend")
                .selected_text(backend.label())
                .show_ui(ui, |ui| {
                    for b in BackendChoice::ALL {
                        ui.selectable_value(backend, b, b.label()).on_hover_text(b.describe());
                    }
                })
                .response
                .on_hover_text(backend.describe());
            ui.horizontal(|ui| {
                let architecture = self.settings.learn.network_architecture;
                let (filter, extensions): (&str, &[&str]) = if architecture == Architecture::Onnx {
                    ("ONNX graph", &["onnx"])
                } else {
                    ("checkpoint", &["pth", "pt", "safetensors"])
                };
                if ui
                    .add_enabled(self.learn.network_job.is_none(), egui::Button::new("Load weights..."))
                    .on_hover_text(architecture.describe())
                    .clicked()
                    && let Some(path) = rfd::FileDialog::new().add_filter(filter, extensions).pick_file()
                {
                    self.load_network_from(architecture, path);
                }
                let has_net = self.learn.network.is_some();
                if ui.add_enabled(has_net, egui::Button::new("Predict frame")).clicked() {
                    self.predict_with_network();
                }
            });
            if let Some(net) = &self.learn.network {
                ui.weak(format!(
                    "{}: {} classes, input {}x{}x{}, {}",
                    net.architecture.name(),
                    net.classes,
                    net.input.channels,
                    net.input_size.0,
                    net.input_size.1,
                    net.backend.name()
                ));
            }
            let has_net = self.learn.network.is_some() && self.learn.apply_job.is_none();
            ui.add_enabled_ui(has_net, |ui| {
                ui.horizontal(|ui| {
                    ui.label("Network: apply to");
                    if ui.button("split").on_hover_text("Every frame of this split").clicked() {
                        self.apply_network_to_frames(ApplyScope::Split);
                    }
                    if ui.button("unlabelled").on_hover_text("Frames of this split without a label").clicked() {
                        self.apply_network_to_frames(ApplyScope::UnlabelledInSplit);
                    }
                    if ui.button("all").on_hover_text("Every frame of every split").clicked() {
                        self.apply_network_to_frames(ApplyScope::All);
                    }
                });
            });
            ui.horizontal(|ui| {
                if ui.add_enabled(has_model, egui::Button::new("Save model...")).clicked()
                    && let Some(path) = rfd::FileDialog::new().set_file_name("forest.rgbtrf").save_file()
                {
                    self.save_model_to(path);
                }
                if ui.button("Load model...").clicked()
                    && let Some(path) = rfd::FileDialog::new().add_filter("rgbt-label forest", &["rgbtrf"]).pick_file()
                {
                    self.load_model_from(path);
                }
            });
        });
        for c in fired {
            self.apply(c);
        }
    }
}
