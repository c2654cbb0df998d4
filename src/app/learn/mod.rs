//! The Learn panel and the cross-modal assist tools: training scribbles, the live pixel classifier
//! (features, training and prediction run as background jobs; a newer request drops the stale
//! job, which cancels it), prediction and uncertainty layers, accept, apply to frames, save/load
//! model; the magic wand and the thermal-range brush constraint.

mod assist;
mod layers;
mod panel;

pub use assist::{RangePick, ThermalRange, WandState};
pub use panel::{LearnIntent, LearnPanel, LearnView};

use std::path::PathBuf;
use std::sync::Arc;

use super::WorkbenchApp;
use super::settings::PaneContent;
use crate::base::jobs::{Job, Waker};
use crate::dataset::Dataset;
use crate::edit::accept::AcceptOptions;
use crate::edit::workbench::Workbench;
use crate::predict::forest::{
    self, Classifier, FeatureConfig, FeatureStack, ForestParams, LearnError, Quantizer, TrainingSet, recipe,
};
use crate::predict::network::{Architecture, LoadOptions, Network};
use crate::predict::{self, ApplyScope, BatchOptions, BatchReport, FramePredictor, Prediction};

/// Colour of background scribbles (the background class colour, black, would vanish on dark frames).
pub const BACKGROUND_SCRIBBLE: [u8; 4] = [255, 220, 0, 255];

/// Name of the prediction set the Learn panel writes.
pub const FOREST_SET: &str = "forest";

type PredictResult = Result<Prediction, LearnError>;
type FeaturesResult = Result<(FeatureStack, Quantizer, Option<(i32, i32)>), LearnError>;
type TrainResult = Result<(Classifier, Prediction, f32), LearnError>;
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

/// The current frame's features, with how they were quantised.
struct CachedFeatures {
    frame: usize,
    config: FeatureConfig,
    stack: Arc<FeatureStack>,
    quantizer: Quantizer,
    /// The quantizer was fitted on this frame (what training wants: ranges of the frame the user
    /// scribbles, not of whichever frame was trained first); else it is the model's.
    fitted: bool,
    /// The shift that moved thermal onto RGB, if one did.
    thermal_shift: Option<(i32, i32)>,
}

/// Learn-panel state.
#[derive(Default)]
pub struct LearnState {
    features: Option<CachedFeatures>,
    /// Frame, configuration, fit (true) or model quantisation, the job.
    features_job: Option<(usize, FeatureConfig, bool, Job<FeaturesResult>)>,
    /// Frame the current classifier was trained on (`None`: loaded from a file).
    model_frame: Option<usize>,
    /// The next training chooses the features afresh (Train now).
    fresh_choice: bool,
    /// Where to scribble next on a frame, after its latest full prediction.
    pub suggestion: Option<(usize, forest::suggest::Suggestion)>,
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
    /// The Learn panel.
    pub panel: LearnPanel,
    textures: Option<(TextureKey, egui::TextureHandle, egui::TextureHandle)>,
    scribble_texture: Option<((usize, u64), egui::TextureHandle)>,
    /// The magic wand in progress.
    pub wand: Option<WandState>,
    /// The thermal-range constraint.
    pub range: ThermalRange,
    /// The app has once made a prediction visible by itself (it does so only once per run, so a
    /// user who hides it again keeps it hidden).
    prediction_placed: bool,
    /// The status line is about the current frame's jobs (features, training, prediction): it is
    /// cleared when the user leaves the frame, so it never describes another frame.
    status_is_frame: bool,
    /// The running prediction job was started for live prediction of a frame the user moved to;
    /// its result sets the status line (after training, the training's line says it all).
    announce_prediction: bool,
}

impl LearnState {
    /// The next training chooses the feature set afresh instead of reusing the last choice.
    pub fn choose_features_afresh(&mut self) {
        self.fresh_choice = true;
    }
}

impl WorkbenchApp {
    /// Where the live prediction shows, making it visible the first time one exists: when no
    /// visible pane shows it, the prediction layer goes on over the label panes (or, with no label
    /// pane in the layout, the last pane switches to Prediction over RGB). Returns the place, for
    /// the status line.
    fn show_prediction(&mut self) -> String {
        let panes = self.settings.visible_panes();
        let own = panes.iter().position(|c| matches!(c, PaneContent::PredictionOverRgb | PaneContent::Uncertainty));
        let label = panes.iter().position(|c| matches!(c, PaneContent::LabelsOverRgb | PaneContent::LabelsOverThermal));
        if let Some(i) = own {
            return format!("in pane {} ({})", i + 1, panes[i].label());
        }
        if label.is_some() && self.settings.learn.prediction_over_labels {
            return "over the label panes".into();
        }
        if self.learn.prediction_placed {
            return "hidden: tick Prediction over label panes, or pick Prediction over RGB in a pane".into();
        }
        self.learn.prediction_placed = true;
        if label.is_some() {
            self.settings.learn.prediction_over_labels = true;
            "over the label panes (Learn: Prediction over label panes)".into()
        } else {
            let last = panes.len().saturating_sub(1);
            self.settings.set_pane(last, PaneContent::PredictionOverRgb);
            format!("in pane {} (Prediction over RGB)", last + 1)
        }
    }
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
            align_thermal: self.settings.learn.align_thermal,
            ..FeatureConfig::default()
        }
    }

    /// The shift that moved the current frame's thermal onto RGB for the features, if one did.
    pub fn learn_thermal_shift(&self) -> Option<(i32, i32)> {
        let frame = self.workbench.as_ref()?.current()?.index();
        self.learn.features.as_ref().filter(|c| c.frame == frame).and_then(|c| c.thermal_shift)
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
        // Features of the current frame: training wants them quantised by ranges fitted on this
        // frame, prediction by the model's ranges (the same stack once the model was trained here).
        let model_quantizer = self.learn.model.as_ref().map(|m| m.quantizer.clone());
        let cached = self.learn.features.as_ref().filter(|c| c.frame == frame && c.config == config);
        let ready_to_train = cached.is_some_and(|c| c.fitted);
        let ready_to_predict = cached.is_some_and(|c| model_quantizer.as_ref() == Some(&c.quantizer));
        if let Some((f, c, fit, job)) = &mut self.learn.features_job
            && let Some(result) = job.poll()
        {
            let (f, c, fit) = (*f, c.clone(), *fit);
            self.learn.features_job = None;
            match result {
                Ok((stack, quantizer, thermal_shift)) => {
                    self.learn.features = Some(CachedFeatures {
                        frame: f,
                        config: c,
                        stack: Arc::new(stack),
                        quantizer,
                        fitted: fit,
                        thermal_shift,
                    });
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
        let need_fit = self.learn.want_train && !ready_to_train;
        let need_model =
            !self.learn.want_train && self.learn.want_predict && model_quantizer.is_some() && !ready_to_predict;
        if need_fit || need_model {
            let running = self
                .learn
                .features_job
                .as_ref()
                .is_some_and(|(f, c, fit, _)| *f == frame && *c == config && *fit == need_fit);
            if !running {
                let data = session.data().clone();
                let quantizer = if need_fit { None } else { model_quantizer };
                let c = config.clone();
                self.learn.status = "Computing features...".into();
                self.learn.status_is_frame = true;
                match Job::spawn("learn-features", self.waker(), move |cancel, _| {
                    forest::features::compute_aligned(&data, &c, quantizer.as_ref(), cancel).map_err(LearnError::from)
                }) {
                    Ok(job) => self.learn.features_job = Some((frame, config, need_fit, job)),
                    Err(e) => self.learn.status = e.to_string(),
                }
            }
        } else if self.learn.want_train {
            self.learn.want_train = false;
            self.start_training();
        } else if std::mem::take(&mut self.learn.want_predict) && self.learn.model.is_some() {
            self.learn.status = "Predicting this frame...".into();
            self.learn.status_is_frame = true;
            self.start_prediction(1);
            self.learn.announce_prediction = true;
        }
        self.collect_learn_jobs();
    }

    fn start_training(&mut self) {
        let (Some(wb), Some(cached)) = (&self.workbench, &self.learn.features) else { return };
        let Some(session) = wb.current() else { return };
        let (frame, config, stack, quantizer) =
            (cached.frame, cached.config.clone(), cached.stack.clone(), cached.quantizer.clone());
        let choose_features = self.settings.learn.choose_features;
        // The live retrain reuses the last choice on this frame while the strokes grow little; Train
        // now (U) always chooses afresh.
        let previous_choice = match (&self.learn.model, self.learn.model_frame, self.learn.fresh_choice) {
            (Some(m), Some(f), false) if f == frame && m.features == config => m.info.selection.clone(),
            _ => None,
        };
        self.learn.fresh_choice = false;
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
        self.learn.status_is_frame = true;
        self.learn.announce_prediction = false;
        let job = Job::spawn("learn-train", self.waker(), move |cancel, _| {
            let started = std::time::Instant::now();
            let mut set = TrainingSet::new(config, names.len(), Some(quantizer))
                .with_selection(choose_features)
                .with_previous_choice(previous_choice);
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
        let (Some(model), Some(cached)) = (self.learn.model.clone(), &self.learn.features) else { return };
        let (frame, stack) = (cached.frame, cached.stack.clone());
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
                        "Trained {} trees on {} samples ({} frame{}) in {:.2} s; prediction {}",
                        model.forest.trees.len(),
                        per_class.iter().sum::<usize>(),
                        model.info.frames,
                        if model.info.frames == 1 { "" } else { "s" },
                        secs,
                        self.show_prediction()
                    );
                    self.learn.model = Some(Arc::new(model));
                    self.learn.model_frame = Some(frame);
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
                    self.learn.suggestion = None;
                    if source == FOREST_SET
                        && let Some(session) = self.workbench.as_ref().and_then(Workbench::current)
                        && session.index() == frame
                    {
                        self.learn.suggestion =
                            forest::suggest::next_stroke(&prediction, session.scribbles()).map(|s| (frame, s));
                    }
                    self.learn.prediction = Some(LivePrediction { frame, prediction, full: true, source, generation });
                    if source_is_network(&self.learn.prediction) {
                        let place = self.show_prediction();
                        self.learn.status = format!("{} prediction ready: {place}", self.learn.predict_source);
                        self.learn.status_is_frame = true;
                    } else if std::mem::take(&mut self.learn.announce_prediction) {
                        let place = self.show_prediction();
                        self.learn.status = format!("Pixel-forest prediction of this frame {place}");
                        self.learn.status_is_frame = true;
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
                    self.learn.status_is_frame = false;
                    self.learn.status = format!(
                        "Loaded {} ({} classes, {}); Predict runs it on this frame",
                        net.architecture.name(),
                        net.classes,
                        net.backend.name()
                    );
                    self.learn.network = Some(Arc::new(net));
                }
                Err(e) => self.set_error(format!("Network not loaded: {e}")),
            }
        }
        if let Some(job) = &mut self.learn.apply_job
            && let Some(report) = job.poll()
        {
            self.learn.apply_job = None;
            self.learn.status_is_frame = false;
            self.learn.status = format!(
                "Applied to frames: {} predicted, {} already done, {} failed{}",
                report.done,
                report.skipped,
                report.failed.len(),
                if report.cancelled { " (cancelled)" } else { "" }
            );
            if let Some(first) = report.failed.first() {
                self.set_error(format!("{} frames failed, e.g. {first}", report.failed.len()));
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
        Some((Prediction { labels, confidence: full.clone(), margin: full, uncertainty: None }, name))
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
        let classes = self.learn.panel.accepted_classes();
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
            Err(e) => self.set_error(e.to_string()),
        }
    }

    /// Loads a network checkpoint in the background (reading, building and optimising take a while).
    pub fn load_network_from(&mut self, architecture: Architecture, path: PathBuf) {
        self.learn.status = format!("Loading {} from {}...", architecture.name(), path.display());
        self.learn.status_is_frame = false;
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
            Err(e) => self.set_error(e.to_string()),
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
        self.learn.status_is_frame = true;
        self.learn.predict_source = net.architecture.name().into();
        match Job::spawn("network-predict", self.waker(), move |_, _| {
            net.predict(&data).map_err(|e| LearnError::Mismatch(e.to_string()))
        }) {
            Ok(job) => self.learn.predict_job = Some((frame, generation, job)),
            Err(e) => self.set_error(e.to_string()),
        }
    }

    /// Saves the classifier to a file.
    pub fn save_model_to(&mut self, path: PathBuf) {
        let Some(model) = &self.learn.model else { return };
        match model.save(&path) {
            Ok(()) => self.status = format!("Saved model {}", path.display()),
            Err(e) => self.set_error(format!("{e}")),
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
                self.settings.learn.align_thermal = m.features.align_thermal;
                // The loaded model's feature set and quantisation replace the session's.
                self.learn.features = None;
                self.learn.model = Some(Arc::new(m));
                self.learn.model_frame = None;
                self.learn.prediction = None;
                self.learn.want_predict = true;
                self.status = format!("Loaded model {}", path.display());
            }
            Err(e) => self.set_error(e),
        }
    }

    /// Called when the frame changes: drop per-frame state.
    pub(super) fn learn_frame_changed(&mut self) {
        self.learn.wand = None;
        self.learn.scribble_texture = None;
        self.learn.train_job = None;
        self.learn.predict_job = None;
        self.learn.features_job = None;
        self.learn.suggestion = None;
        self.learn.want_train = false;
        self.learn.announce_prediction = false;
        if std::mem::take(&mut self.learn.status_is_frame) {
            self.learn.status.clear();
        }
    }

    /// The Learn panel: it reads the state, the app carries out what it asks.
    pub(super) fn learn_panel_ui(&mut self, ui: &mut egui::Ui) {
        let class_names: Vec<String> = self
            .workbench
            .as_ref()
            .map(|w| w.dataset().classes().classes.iter().map(|c| c.name.clone()).collect())
            .unwrap_or_default();
        let view = LearnView {
            busy: self.learning_busy(),
            status: &self.learn.status,
            prediction_full: self.learn.prediction.as_ref().map(|p| p.full),
            class_names: &class_names,
            has_model: self.learn.model.is_some(),
            applying: self.learn.apply_job.as_ref().map(Job::progress),
            network_loading: self.learn.network_job.is_some(),
            network: self.learn.network.as_deref(),
            selection: self.learn.model.as_ref().and_then(|m| m.info.selection.as_ref()),
            thermal_shift: self.learn_thermal_shift(),
            suggestion: self.current_suggestion().map(|s| {
                let name = class_names.get(s.predicted as usize).cloned().unwrap_or_else(|| s.predicted.to_string());
                (s, name)
            }),
        };
        let intents = self.learn.panel.ui(ui, &view, &mut self.settings.learn);
        for intent in intents {
            self.apply_learn(intent);
        }
    }

    /// Carries out what the Learn panel asked for.
    pub fn apply_learn(&mut self, intent: LearnIntent) {
        match intent {
            LearnIntent::Command(c) => self.apply(c),
            LearnIntent::ClearScribbles => {
                if let Some(s) = self.workbench.as_mut().and_then(Workbench::current_mut) {
                    s.clear_scribbles();
                }
            }
            LearnIntent::ApplyModel { only_unlabelled } => self.apply_to_frames(only_unlabelled),
            LearnIntent::CancelApply => {
                if let Some(job) = &self.learn.apply_job {
                    job.cancel();
                }
            }
            LearnIntent::ChoosePath(purpose) => self.ask_path(purpose),
            LearnIntent::PredictWithNetwork => self.predict_with_network(),
            LearnIntent::ApplyNetwork(scope) => self.apply_network_to_frames(scope),
            LearnIntent::GoToSuggestion => {
                if let Some(s) = self.current_suggestion() {
                    self.view.center_in_image = egui::vec2(s.x as f32 + 0.5, s.y as f32 + 0.5);
                    self.view.zoom = self.view.zoom.max(2.0);
                }
            }
        }
    }

    /// The next-stroke suggestion for the frame on screen, when suggestions are on.
    pub fn current_suggestion(&self) -> Option<forest::suggest::Suggestion> {
        let frame = self.workbench.as_ref()?.current()?.index();
        let (f, s) = self.learn.suggestion.as_ref()?;
        (*f == frame && self.settings.learn.suggest_strokes).then_some(*s)
    }
}
