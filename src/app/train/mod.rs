//! The Train network window (issue #32): train PSTNet or MFNet with PyTorch on the dataset's
//! verified frames as a background job, watch loss and held-out mIoU per epoch, stop and resume,
//! then pre-label the frames not yet verified with the best weights and queue them least certain
//! first. The window ([`window`]) reads this state and returns intents; the jobs report through
//! channels; the training itself is `crate::train`, as `rgbt-label train` runs it.

mod window;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::time::Instant;

pub use window::TrainIntent;

use super::WorkbenchApp;
use crate::base::jobs::{Job, Waker};
use crate::eval::review::SortKey;
use crate::predict::network::{Architecture, LoadOptions, Network};
use crate::predict::{self, BatchOptions, BatchReport, FramePredictor, UncertaintyKey};
use crate::train::prepare::prepare;
use crate::train::python::{self, PythonReport};
use crate::train::recipe::{self, FramePick, HeldOut, Recipe, Stage};
use crate::train::run::{EpochMetrics, Launcher, Outcome, TrainEvent, train};
use crate::workflow::FrameState;

/// The networks the trainer knows, in the window's order.
pub const TRAINABLE: [Architecture; 3] = [Architecture::Mfnet, Architecture::Pstnet, Architecture::PstnetRgb];

/// What the training job sends while it runs.
#[derive(Clone, Debug)]
enum Message {
    /// The run folder is ready: frames used and how the held-out ones were chosen.
    Prepared { train: usize, held_out: usize, how: String, resumed: bool },
    /// A trainer event.
    Event(TrainEvent),
}

/// The training job and the channel its events arrive on.
type RunJob = (Job<Result<Outcome, String>>, Receiver<Message>);

/// What one training run showed so far (the plot, the log, the ETA).
#[derive(Clone, Debug, Default)]
pub struct RunView {
    /// Scored epochs, epoch 0 (the initial weights) first.
    pub epochs: Vec<EpochMetrics>,
    /// `(epoch - 1 + step / steps, loss)` of every step.
    pub steps: Vec<[f64; 2]>,
    /// Log lines (the trainer's sentences and the job's own).
    pub log: Vec<String>,
    /// `(epoch, step, steps)` of the last step.
    pub position: Option<(usize, usize, usize)>,
    /// Last epoch of the run.
    pub last_epoch: usize,
    /// Frames that teach and held-out frames.
    pub frames: Option<(usize, usize)>,
    started: Option<Instant>,
    steps_done: usize,
}

impl RunView {
    fn take(&mut self, message: Message) {
        match message {
            Message::Prepared { train, held_out, how, resumed } => {
                self.frames = Some((train, held_out));
                self.log.push(format!(
                    "{} with {train} training and {held_out} held-out frames (held out: {how})",
                    if resumed { "Resuming" } else { "Training" }
                ));
            }
            Message::Event(TrainEvent::Info(text)) => self.log.push(text),
            Message::Event(TrainEvent::Start { first_epoch, epochs, device, .. }) => {
                self.last_epoch = epochs;
                self.log.push(format!("Epochs {first_epoch}..={epochs} on {device}"));
            }
            Message::Event(TrainEvent::Step { epoch, step, steps, loss }) => {
                self.started.get_or_insert_with(Instant::now);
                self.steps_done += 1;
                self.position = Some((epoch, step, steps));
                let x = epoch as f64 - 1.0 + step as f64 / steps.max(1) as f64;
                self.steps.push([x, loss]);
            }
            Message::Event(TrainEvent::Epoch(m)) => {
                self.epochs.retain(|e| e.epoch != m.epoch);
                self.epochs.push(m);
            }
            Message::Event(TrainEvent::Stopped(epoch)) => {
                self.log.push(format!("Stopped during epoch {epoch}: Train again resumes it"));
            }
        }
    }

    /// Seconds left, from the pace of the steps run so far (epoch scoring included).
    pub fn eta_seconds(&self) -> Option<f64> {
        let (epoch, step, steps) = self.position?;
        let elapsed = self.started?.elapsed().as_secs_f64();
        if self.steps_done < 2 || steps == 0 {
            return None;
        }
        let left = self.last_epoch.saturating_sub(epoch) * steps + steps.saturating_sub(step);
        Some(elapsed / self.steps_done as f64 * left as f64)
    }

    /// The initial weights' epoch and the best one.
    pub fn before_after(&self) -> Option<(&EpochMetrics, &EpochMetrics)> {
        let initial = self.epochs.iter().find(|e| e.epoch == 0)?;
        let best = self.epochs.iter().filter(|e| e.best).max_by_key(|e| e.epoch)?;
        Some((initial, best))
    }
}

/// The Train network window's state.
pub struct TrainWindow {
    /// Window open.
    pub open: bool,
    /// The network.
    pub arch: Architecture,
    /// Initial weights (empty: random values).
    pub init: String,
    /// Which frames teach.
    pub frames: FramePick,
    /// Share of the frames held out.
    pub val_fraction: f64,
    /// Passes over the training frames.
    pub epochs: usize,
    /// Frames per step.
    pub batch: usize,
    /// Learning rate (`None`: the default for random values or fine-tuning).
    pub lr: Option<f64>,
    /// `cpu` or `cuda`.
    pub device: String,
    /// What PSTNet trains (`None`: the default for the device).
    pub stage: Option<Stage>,
    /// The run folder (empty: one beside the dataset).
    pub out: String,
    /// The Python with PyTorch (empty: RGBT_LABEL_PYTHON, else python3).
    pub python: String,
    python_job: Option<Job<Result<PythonReport, String>>>,
    /// The last interpreter check.
    pub python_report: Option<Result<PythonReport, String>>,
    run_job: Option<RunJob>,
    /// What the current or last run showed.
    pub view: RunView,
    /// How the last run ended.
    pub outcome: Option<Result<Outcome, String>>,
    prelabel_job: Option<(String, Job<Result<BatchReport, String>>)>,
    /// The last pre-labelling: the set's name and what it did, or why it failed.
    pub prelabelled: Option<Result<(String, BatchReport), String>>,
    /// A job's end that the rest of the app has yet to act on.
    finished: Option<Finished>,
}

impl Default for TrainWindow {
    fn default() -> Self {
        Self {
            open: false,
            arch: Architecture::Mfnet,
            init: String::new(),
            frames: FramePick::Verified,
            val_fraction: 0.2,
            epochs: 10,
            batch: 2,
            lr: None,
            device: "cpu".into(),
            stage: None,
            out: String::new(),
            python: String::new(),
            python_job: None,
            python_report: None,
            run_job: None,
            view: RunView::default(),
            outcome: None,
            prelabel_job: None,
            prelabelled: None,
            finished: None,
        }
    }
}

impl TrainWindow {
    /// Whether a training run is going on.
    pub fn is_training(&self) -> bool {
        self.run_job.is_some()
    }

    /// Whether pre-labelling with the trained model is going on, and its progress (0..1).
    pub fn prelabel_progress(&self) -> Option<f32> {
        self.prelabel_job.as_ref().map(|(_, job)| job.progress().fraction())
    }

    /// The recipe the window's fields describe.
    pub fn recipe(&self) -> Recipe {
        let init = (!self.init.trim().is_empty()).then(|| PathBuf::from(self.init.trim()));
        Recipe {
            arch: self.arch,
            frames: self.frames,
            held_out: HeldOut::Fraction(self.val_fraction),
            epochs: self.epochs.max(1),
            batch: self.batch.max(1),
            lr: self.lr.unwrap_or(Recipe::default_lr(init.is_some())),
            device: self.device.clone(),
            stage: self.stage.unwrap_or(Recipe::default_stage(&self.device)),
            seed: 1,
            init,
        }
    }

    /// The run folder: the one typed, else `<dataset>-runs/<arch>` beside the dataset.
    pub fn run_folder(&self, dataset_root: &Path) -> PathBuf {
        if !self.out.trim().is_empty() {
            return PathBuf::from(self.out.trim());
        }
        let name = dataset_root.file_name().map_or("dataset".into(), |n| n.to_string_lossy().into_owned());
        dataset_root.parent().unwrap_or(Path::new(".")).join(format!("{name}-runs")).join(self.arch.name())
    }

    fn python_path(&self) -> Option<PathBuf> {
        (!self.python.trim().is_empty()).then(|| PathBuf::from(self.python.trim()))
    }

    fn check_python(&mut self, waker: Option<Waker>) {
        let explicit = self.python_path();
        match Job::spawn("train-python", waker, move |_, _| {
            python::check(explicit.as_deref(), python::Probe::Importing).map_err(|e| e.to_string())
        }) {
            Ok(job) => self.python_job = Some(job),
            Err(e) => self.python_report = Some(Err(e.to_string())),
        }
    }

    /// Forgets the run of another dataset: a running job is dropped (it stops after its step), its
    /// curves and outcome are cleared; the recipe and the interpreter check stay.
    pub fn forget_dataset(&mut self) {
        self.run_job = None;
        self.prelabel_job = None;
        self.view = RunView::default();
        self.outcome = None;
        self.prelabelled = None;
        self.out.clear();
    }

    /// Collects finished jobs and the running job's messages.
    fn poll(&mut self) {
        if let Some(job) = &mut self.python_job
            && let Some(report) = job.poll()
        {
            self.python_report = Some(report);
            self.python_job = None;
        }
        if let Some((job, messages)) = &mut self.run_job {
            for m in messages.try_iter() {
                self.view.take(m);
            }
            if let Some(result) = job.poll() {
                for m in messages.try_iter() {
                    self.view.take(m);
                }
                if let Err(e) = &result {
                    self.view.log.push(format!("Failed: {e}"));
                }
                self.outcome = Some(result);
                self.run_job = None;
            }
        }
        if let Some((name, job)) = &mut self.prelabel_job
            && let Some(result) = job.poll()
        {
            let name = name.clone();
            self.prelabel_job = None;
            if result.is_ok() {
                self.finished = Some(Finished::Prelabelled(name.clone()));
            }
            self.prelabelled = Some(result.map(|r| (name, r)));
        }
    }

    /// Blocks until the running jobs end (tests; the app acts on their end at its next frame).
    pub fn wait(&mut self) {
        while self.python_job.is_some() || self.run_job.is_some() || self.prelabel_job.is_some() {
            self.poll();
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    }
}

/// A job that ended with something for the rest of the app to do.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Finished {
    /// The prediction set of this name was written.
    Prelabelled(String),
}

/// Name of the prediction set the trained model writes: the run folder's name, else the
/// architecture's.
pub fn prediction_set_name(run: &Path, arch: Architecture) -> String {
    let name = run.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let name = if name == arch.name() { name } else { format!("{}-{name}", arch.name()) };
    if predict::check_model_name(&name).is_ok() { name } else { arch.name().to_owned() }
}

impl WorkbenchApp {
    /// The Train network window (tests).
    pub fn train_window(&mut self) -> &mut TrainWindow {
        &mut self.train
    }

    /// Frames per workflow state among the loaded statuses, and how many are not loaded yet.
    fn frame_state_counts(&self) -> (Vec<(FrameState, usize)>, usize) {
        let mut counts: Vec<(FrameState, usize)> = FrameState::ALL.iter().map(|&s| (s, 0)).collect();
        let mut unknown = 0;
        for s in &self.review.statuses {
            match s {
                Some(s) => {
                    if let Some(c) = counts.iter_mut().find(|(k, _)| *k == s.state.state) {
                        c.1 += 1;
                    }
                }
                None => unknown += 1,
            }
        }
        (counts, unknown)
    }

    /// Starts training with the window's recipe in the background.
    pub fn start_network_training(&mut self) {
        let Some(wb) = &self.workbench else { return };
        if self.train.run_job.is_some() {
            return;
        }
        let dataset = wb.dataset().clone();
        let recipe = self.train.recipe();
        let out = self.train.run_folder(dataset.root());
        let explicit = self.train.python_path();
        let (tx, rx): (Sender<Message>, Receiver<Message>) = channel();
        let waker = self.waker();
        let wake = waker.clone();
        self.train.view = RunView::default();
        self.train.outcome = None;
        self.train.prelabelled = None;
        self.train.view.log.push(format!("Run folder {}", out.display()));
        let job = Job::spawn("train", waker, move |cancel, progress| {
            let send = |m: Message| {
                // The window may be gone (dataset closed): the run still finishes its step.
                let _ = tx.send(m);
                if let Some(w) = &wake {
                    w();
                }
            };
            let probe = if recipe.device == "cuda" { python::Probe::Importing } else { python::Probe::Quick };
            let report = python::check(explicit.as_deref(), probe).map_err(|e| e.to_string())?;
            report.check_device(&recipe.device).map_err(|e| e.to_string())?;
            let prepared = prepare(&dataset, &recipe, &out, progress, cancel).map_err(|e| e.to_string())?;
            send(Message::Prepared {
                train: prepared.split.train.len(),
                held_out: prepared.split.held_out.len(),
                how: prepared.split.how.clone(),
                resumed: prepared.resumed,
            });
            train(&prepared, &dataset, &report.python, Launcher::Single, cancel, &mut |e| {
                send(Message::Event(e.clone()))
            })
            .map_err(|e| e.to_string())
        });
        match job {
            Ok(job) => self.train.run_job = Some((job, rx)),
            Err(e) => self.set_tool_error(e.to_string()),
        }
    }

    /// Asks the running training to stop after its current step (the run folder resumes).
    pub fn stop_network_training(&mut self) {
        if let Some((job, _)) = &self.train.run_job {
            job.cancel();
            self.train.view.log.push("Stopping after the current step…".into());
        }
    }

    /// Pre-labels the frames not yet verified with the last run's best weights, in the background,
    /// into a prediction set named after the run.
    pub fn prelabel_with_trained_model(&mut self) {
        self.wait_for_statuses();
        let Some(wb) = &self.workbench else { return };
        let Some(Ok(outcome)) = &self.train.outcome else {
            self.set_tool_error("Train a model first");
            return;
        };
        let weights = outcome.best_weights.clone();
        let arch = self.train.arch;
        let name = prediction_set_name(weights.parent().unwrap_or(Path::new(".")), arch);
        let frames: Vec<usize> = (0..wb.dataset().frames().len())
            .filter(|&i| {
                self.review.statuses.get(i).cloned().flatten().is_none_or(|s| s.state.state != FrameState::Verified)
            })
            .collect();
        let dataset = wb.dataset().clone();
        let options = LoadOptions {
            backend: self.settings.learn.network_backend,
            threads: 0,
            ort_library: self.settings.learn.ort_library.clone(),
        };
        let set = name.clone();
        let job = Job::spawn("train-prelabel", self.waker(), move |cancel, progress| {
            let net = Network::load(arch, &weights, &options).map_err(|e| format!("{}: {e}", weights.display()))?;
            dataset.classes().check_model_classes(net.classes, &weights.display().to_string())?;
            let predictor: Arc<dyn FramePredictor + Send + Sync> = Arc::new(net);
            let options = BatchOptions { overwrite: true, shard: None };
            Ok(predict::run_batch(&dataset, &frames, &set, predictor.as_ref(), &options, cancel, progress))
        });
        match job {
            Ok(job) => self.train.prelabel_job = Some((name, job)),
            Err(e) => self.set_tool_error(e.to_string()),
        }
    }

    /// Per-frame logic: the jobs' results; a finished pre-labelling becomes model review's set A
    /// and the frame list shows the least certain frames first.
    pub(super) fn train_logic(&mut self) {
        if self.train.open && self.train.python_report.is_none() && self.train.python_job.is_none() {
            let waker = self.waker();
            self.train.check_python(waker);
        }
        self.train.poll();
        if let Some(Finished::Prelabelled(name)) = self.train.finished.take() {
            self.rescan_prediction_sets();
            if let Some(i) = self.eval.sets.iter().position(|s| s.name == name) {
                self.eval.a = Some(i);
                self.eval.sort = SortKey::LeastCertain(UncertaintyKey::Margin);
                self.start_errors_job();
            }
            self.reload_review();
            self.status = format!("Pre-labelled with {name}: the frame list shows the least certain frames first");
        }
    }

    /// Draws the window and carries out what it asks.
    pub(super) fn train_window_ui(&mut self, ctx: &egui::Context) {
        if !self.train.open {
            return;
        }
        let (counts, unknown) = self.frame_state_counts();
        let preview = self.workbench.as_ref().map(|wb| {
            let dataset = wb.dataset();
            let statuses = &self.review.statuses;
            let picked = recipe::picked_frames(dataset, self.train.frames, |i| {
                statuses.get(i).cloned().flatten().map_or(FrameState::Unlabeled, |s| s.state.state)
            });
            let split = recipe::split_frames(dataset, &picked, &HeldOut::Fraction(self.train.val_fraction));
            let folder = self.train.run_folder(dataset.root());
            (split.map_err(|e| e.to_string()), folder)
        });
        let classes = self.workbench.as_ref().map(|w| w.dataset().classes().clone());
        let facts = window::Facts {
            counts: &counts,
            unknown,
            preview: preview.as_ref().map(|(split, folder)| window::Preview { split, folder }),
            classes: classes.as_ref(),
        };
        for intent in self.train.ui(ctx, &facts) {
            match intent {
                TrainIntent::Start => self.start_network_training(),
                TrainIntent::Stop => self.stop_network_training(),
                TrainIntent::CheckPython => {
                    let waker = self.waker();
                    self.train.check_python(waker);
                }
                TrainIntent::ChooseInit => self.ask_path(super::file_dialog::PathPurpose::TrainInit),
                TrainIntent::ChooseRunFolder => self.ask_path(super::file_dialog::PathPurpose::TrainRunFolder),
                TrainIntent::Prelabel => self.prelabel_with_trained_model(),
            }
        }
    }
}
