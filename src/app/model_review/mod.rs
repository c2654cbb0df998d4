//! Model review: prediction sets, per-frame errors computed in the background, the error and
//! disagreement overlays, worst-first sorting, the clickable confusion matrix, comparing two sets,
//! sending an error region back for relabel, and the statistics panel.

mod stats;
mod window;

pub use stats::StatsWindow;
pub use window::ModelReviewIntent;

use super::WorkbenchApp;
use crate::app::frame_list::Chip;
use crate::app::settings::PaneContent;
use crate::base::jobs::Job;
use crate::base::raster::Labels;
use crate::eval::evaluate::EvalSize;
use crate::eval::metrics::Convention;
use crate::eval::predictions::{self, PredictionSet};
use crate::eval::review::{self, DiffFilter, FrameErrorList, SortKey};
use crate::predict::Uncertainty;
use crate::predict::uncertainty;
use crate::workflow::{FrameState, IssueRegion, Role};

/// What the background evaluation of sets A (and B) gives.
struct Evaluated {
    errors: FrameErrorList,
    errors_b: Option<FrameErrorList>,
    disagreement: Option<Vec<Option<u64>>>,
    uncertainty: Vec<Option<Uncertainty>>,
}

type ErrorsJob = Job<Evaluated>;

/// Model-review state.
#[derive(Default)]
pub struct ModelReviewState {
    /// Prediction sets found in the dataset or loaded from folders.
    pub sets: Vec<PredictionSet>,
    /// Set A (compared with the labels).
    pub a: Option<usize>,
    /// Set B (compared with A).
    pub b: Option<usize>,
    /// Per-frame errors of A.
    pub errors: FrameErrorList,
    /// Per-frame errors of B (for the side-by-side IoU).
    pub errors_b: Option<FrameErrorList>,
    /// Per-frame disagreement of A and B.
    pub disagreement: Option<Vec<Option<u64>>>,
    /// Set A's stored per-frame uncertainty (`None`: not stored, or not a stored set).
    pub uncertainty: Vec<Option<Uncertainty>>,
    job: Option<ErrorsJob>,
    /// Frame ordering.
    pub sort: SortKey,
    /// Which errors the overlay shows.
    pub filter: DiffFilter,
    /// IoU convention of the summary numbers.
    pub convention: Option<Convention>,
    /// Model review window open.
    pub open: bool,
    /// The statistics window.
    pub stats: StatsWindow,
    overlay: Option<Overlay>,
    /// Prediction A of the current frame (for the inspector).
    pub current_prediction: Option<Labels>,
    current_b: Option<Labels>,
    scanned: bool,
}

struct Overlay {
    key: (usize, Option<usize>, Option<usize>, DiffFilter, u64),
    prediction: Option<egui::TextureHandle>,
    errors: Option<egui::TextureHandle>,
    disagreement: Option<egui::TextureHandle>,
}

impl ModelReviewState {
    fn take_evaluated(&mut self, done: Evaluated) {
        self.errors = done.errors;
        self.errors_b = done.errors_b;
        self.disagreement = done.disagreement;
        self.uncertainty = done.uncertainty;
    }

    /// Per-frame tag for the list in model review (" IoU 0.62").
    pub fn tag(&self, i: usize) -> String {
        match self.errors.get(i).and_then(|e| e.as_ref()) {
            Some(Ok(e)) if !e.miou.is_nan() => format!(" IoU {:.2}", e.miou),
            Some(Err(_)) => " IoU ?".into(),
            _ => String::new(),
        }
    }
}

impl WorkbenchApp {
    /// Model-review state (tests).
    pub fn model_review(&self) -> &ModelReviewState {
        &self.eval
    }

    /// Adds a prediction set and makes it A (or B when A is taken and `as_b`).
    pub fn add_prediction_set(&mut self, set: PredictionSet, as_b: bool) {
        self.eval.sets.push(set);
        let i = self.eval.sets.len() - 1;
        if as_b && self.eval.a.is_some() {
            self.eval.b = Some(i);
        } else {
            self.eval.a = Some(i);
        }
        self.start_errors_job();
    }

    /// Looks again for the prediction sets stored in the dataset (another process, such as
    /// `rgbt-label prelabel`, may have written some since): new sets are added, sets whose files
    /// changed are updated and evaluated again when shown as A or B; sets loaded from folders and
    /// the A / B choice stay. Returns how many sets were new or changed.
    pub fn rescan_prediction_sets(&mut self) -> usize {
        let Some(wb) = &self.workbench else { return 0 };
        let found = predictions::discover(wb.dataset());
        let mut changed = 0;
        let mut reevaluate = false;
        for set in found {
            match self.eval.sets.iter().position(|s| s.name == set.name) {
                Some(i) if self.eval.sets[i] == set => {}
                Some(i) => {
                    self.eval.sets[i] = set;
                    reevaluate |= self.eval.a == Some(i) || self.eval.b == Some(i);
                    changed += 1;
                }
                None => {
                    self.eval.sets.push(set);
                    changed += 1;
                }
            }
        }
        if self.eval.a.is_none() && !self.eval.sets.is_empty() {
            self.eval.a = Some(0);
            reevaluate = true;
        }
        if reevaluate {
            self.start_errors_job();
        }
        changed
    }

    /// Loads a folder of prediction PNGs (paired by name, or by order with a split).
    pub fn load_prediction_folder(&mut self, dir: &std::path::Path, as_b: bool) {
        let Some(wb) = &self.workbench else { return };
        match predictions::from_folder(wb.dataset(), dir) {
            Ok(set) => {
                self.status = format!("Predictions {}: {} frames, paired {}", set.name, set.count(), set.pairing);
                self.add_prediction_set(set, as_b);
            }
            Err(e) => self.set_error(e),
        }
    }

    /// Computes per-frame errors (and disagreement) in a background thread.
    pub(super) fn start_errors_job(&mut self) {
        let Some(wb) = &self.workbench else { return };
        let Some(a) = self.eval.a.and_then(|i| self.eval.sets.get(i)).cloned() else { return };
        let b = self.eval.b.and_then(|i| self.eval.sets.get(i)).cloned();
        let dataset = wb.dataset().clone();
        let job = Job::spawn("model-review", self.waker(), move |_, _| {
            // The papers' comparison size, as `rgbt-label eval` uses by default.
            let size = EvalSize::default();
            // One index session for the whole evaluation (loaded once, written back once).
            let index = dataset.index_session();
            let errors = predictions::evaluate_set_indexed(&dataset, &a, size, index.as_ref());
            let errors_b = b.as_ref().map(|b| predictions::evaluate_set_indexed(&dataset, b, size, index.as_ref()));
            let disagreement = b.map(|b| predictions::disagreement_counts(&dataset, &a, &b, index.as_ref()));
            let uncertainty = a
                .files
                .iter()
                .map(|f| f.as_deref().and_then(|f| uncertainty::load_beside(f, index.as_ref()).ok().flatten()))
                .collect();
            Evaluated { errors, errors_b, disagreement, uncertainty }
        });
        match job {
            // Replacing a running job drops it, which cancels it.
            Ok(job) => self.eval.job = Some(job),
            Err(e) => self.set_error(e.to_string()),
        }
        self.eval.overlay = None;
    }

    /// Blocks until the statistics window's counts are done (tests).
    pub fn wait_for_statistics(&mut self) {
        if let Some(job) = self.eval.stats.job.take() {
            self.eval.stats.stats = job.wait();
        }
    }

    /// The statistics window's counts, once counted.
    pub fn statistics(&self) -> Option<&crate::eval::stats::DatasetStats> {
        self.eval.stats.stats.as_ref()
    }

    /// Blocks until the background evaluation is done (tests).
    pub fn wait_for_model_review(&mut self) {
        if let Some(job) = self.eval.job.take()
            && let Some(done) = job.wait()
        {
            self.eval.take_evaluated(done);
        }
    }

    /// Per-frame logic: discover stored sets once, collect the job.
    pub(super) fn eval_logic(&mut self) {
        if !self.eval.scanned && self.workbench.is_some() {
            self.eval.scanned = true;
            self.rescan_prediction_sets();
        }
        if let Some(job) = &mut self.eval.job
            && let Some(done) = job.poll()
        {
            self.eval.take_evaluated(done);
            self.eval.job = None;
        }
    }

    /// Model review's filter and ordering of the frame list, as chips for the list to show.
    pub(super) fn eval_chips(&self) -> Vec<(Chip, String)> {
        let Some(classes) = self.workbench.as_ref().map(|w| w.dataset().classes()) else { return Vec::new() };
        let set = self.eval.a.and_then(|a| self.eval.sets.get(a)).map_or("model", |s| s.name.as_str());
        let mut chips = Vec::new();
        if let DiffFilter::Cell(label, prediction) = self.eval.filter {
            let (l, p) = (classes.name_of(label), classes.name_of(prediction));
            chips.push((Chip::ReviewFilter, format!("{l} predicted as {p} by {set}")));
        }
        let order = match self.eval.sort {
            SortKey::Dataset => None,
            SortKey::WorstIou => Some("worst IoU first".to_owned()),
            SortKey::ClassIou(c) => Some(format!("worst {} IoU first", classes.name_of(c))),
            SortKey::FalsePositives => Some("most false positives first".to_owned()),
            SortKey::FalseNegatives => Some("most false negatives first".to_owned()),
            SortKey::Disagreement => Some("most A vs B disagreement first".to_owned()),
            SortKey::LeastCertain(key) => Some(format!("least certain first ({} of {set})", key.name())),
        };
        if let Some(order) = order {
            chips.push((Chip::ReviewOrder, order));
        }
        chips
    }

    /// Removes model review's filter or ordering from the frame list.
    pub(super) fn remove_eval_chip(&mut self, chip: Chip) {
        match chip {
            Chip::ReviewFilter => self.eval.filter = DiffFilter::All,
            Chip::ReviewOrder => self.eval.sort = SortKey::Dataset,
            _ => {}
        }
    }

    /// Orders (and, for a selected confusion cell, filters) the visible frames.
    pub(super) fn eval_order(&self, frames: &mut Vec<usize>) {
        let e = &self.eval;
        let uncertainty = |i: usize, key| e.uncertainty.get(i).copied().flatten().map(|u: Uncertainty| u.get(key));
        review::order_frames(frames, &e.errors, e.disagreement.as_deref(), &uncertainty, e.sort, e.filter);
    }

    /// Rebuilds the prediction overlays of the current frame when anything they show changed.
    pub(super) fn refresh_eval_overlay(&mut self, ctx: &egui::Context) {
        let Some(wb) = &self.workbench else { return };
        let Some(session) = wb.current() else { return };
        let key = (session.index(), self.eval.a, self.eval.b, self.eval.filter, session.history().revision());
        if self.eval.overlay.as_ref().is_some_and(|o| o.key == key) {
            return;
        }
        let (w, h) = session.labels().size();
        let classes = wb.dataset().classes().len();
        let load = |set: Option<usize>| -> Option<Labels> {
            let file = self.eval.sets.get(set?)?.files.get(session.index())?.clone()?;
            predictions::load_prediction(&file, w, h, classes).ok()
        };
        let (pa, pb) = (load(self.eval.a), load(self.eval.b));
        let texture = |name: &str, rgba: &[u8]| {
            ctx.load_texture(
                name,
                egui::ColorImage::from_rgba_unmultiplied([w as usize, h as usize], rgba),
                egui::TextureOptions::NEAREST,
            )
        };
        let colors = wb.dataset().classes().color_table();
        let prediction = pa.as_ref().map(|p| {
            texture(
                "prediction",
                &crate::render::overlay::class_rgba(p, &crate::render::overlay::class_rgba_table(&colors, 160)),
            )
        });
        let errors =
            pa.as_ref().map(|p| texture("errors", &review::diff_overlay(session.labels(), p, self.eval.filter)));
        let disagreement = match (&pa, &pb) {
            (Some(a), Some(b)) => Some(texture("disagreement", &review::disagreement_overlay(a, b).0)),
            _ => None,
        };
        self.eval.overlay = Some(Overlay { key, prediction, errors, disagreement });
        self.eval.current_prediction = pa;
        self.eval.current_b = pb;
    }

    /// The overlay texture a model-review pane draws over the colour image.
    pub(super) fn eval_texture(&self, content: PaneContent) -> Option<&egui::TextureHandle> {
        let o = self.eval.overlay.as_ref()?;
        match content {
            PaneContent::PredictionOverRgb => o.prediction.as_ref(),
            PaneContent::Errors => o.errors.as_ref(),
            PaneContent::Disagreement => o.disagreement.as_ref(),
            _ => None,
        }
    }

    /// Sends the current frame back for relabel with an issue pinned to the largest region of the
    /// selected errors (uses the workflow's reject; needs the verifier role).
    pub fn send_back_error_region(&mut self) {
        if let Some(why) = self.send_back_refusal() {
            self.status = format!("Send back not possible now: {why}");
            return;
        }
        let (Some(pred), Some(labels)) = (
            self.eval.current_prediction.clone(),
            self.workbench.as_ref().and_then(|w| w.current()).map(|s| s.labels().clone()),
        ) else {
            return;
        };
        let filter = self.eval.filter;
        let Some((x, y, w, h)) = review::largest_region(&labels, &pred, |g, p| filter.selects(g, p)) else {
            self.status = "No error pixels on this frame".into();
            return;
        };
        let (kind, class) = filter.suggested_issue();
        self.review.draft.region = Some(IssueRegion::Box { x: x as f32, y: y as f32, w: w as f32, h: h.max(1) as f32 });
        self.review.draft.kind = Some(kind);
        self.review.draft.class = class;
        if self.review.draft.comment.is_empty() {
            let set =
                self.eval.a.and_then(|i| self.eval.sets.get(i)).map_or("the model", |s| s.name.as_str()).to_owned();
            self.review.draft.comment = format!("model review: labels disagree with {set} here ({w}x{h} px)");
        }
        self.do_action(self.with_action_context(|c| c.send_back_action()));
    }

    /// Why "Send back with issue at error region" would be refused now (`None`: it would be
    /// taken): a verifier action, on a frame with a prediction, that the workflow allows (a
    /// verified frame is reopened).
    pub fn send_back_refusal(&self) -> Option<String> {
        if self.settings.role != Role::Verifier {
            return Some("sending a frame back is a verifier action: switch the role to Verifier".into());
        }
        if self.eval.current_prediction.is_none() || self.workbench.as_ref().and_then(|w| w.current()).is_none() {
            return Some("no prediction for this frame to take an error region from".into());
        }
        self.with_action_context(|c| c.refusal(c.send_back_action(), 1))
    }

    /// Selects a confusion cell: the list shows only frames with such pixels and the error panes
    /// highlight them.
    pub fn select_confusion_cell(&mut self, label: u8, prediction: u8) {
        self.eval.filter = DiffFilter::Cell(label, prediction);
        if !self.settings.visible_panes().contains(&PaneContent::Errors) {
            let last = self.settings.layout.pane_count() - 1;
            self.settings.set_pane(last, PaneContent::Errors);
        }
        if self.eval.sort == SortKey::Dataset {
            self.eval.sort = SortKey::FalsePositives;
        }
    }

    /// The model review window: it edits its choices in place, the app carries out the rest.
    pub(super) fn eval_window_ui(&mut self, ctx: &egui::Context) {
        let Some(classes) = self.workbench.as_ref().map(|w| w.dataset().classes().clone()) else { return };
        let send_back_refusal = self.send_back_refusal();
        for intent in window::window(ctx, &mut self.eval, &classes, send_back_refusal.as_deref()) {
            match intent {
                ModelReviewIntent::SetsChanged => self.start_errors_job(),
                ModelReviewIntent::ChooseFolder { as_b } => {
                    self.ask_path(crate::app::file_dialog::PathPurpose::PredictionFolder { as_b })
                }
                ModelReviewIntent::Rescan => {
                    let n = self.rescan_prediction_sets();
                    self.status = format!("Model review: {n} prediction set(s) new or updated on disk");
                }
                ModelReviewIntent::SelectCell(label, prediction) => self.select_confusion_cell(label, prediction),
                ModelReviewIntent::SendBack => self.send_back_error_region(),
            }
        }
    }

    /// The statistics window; the dataset's statistics are computed once, in the background, when
    /// it first opens.
    pub(super) fn stats_window_ui(&mut self, ctx: &egui::Context) {
        if self.workbench.is_none() || !self.eval.stats.open {
            return;
        }
        if let Some(job) = &mut self.eval.stats.job
            && let Some(stats) = job.poll()
        {
            self.eval.stats.stats = Some(stats);
            self.eval.stats.job = None;
        }
        if self.eval.stats.stats.is_none()
            && self.eval.stats.job.is_none()
            && let Some(dataset) = self.workbench.as_ref().map(|wb| wb.dataset().clone())
        {
            let job = Job::spawn("statistics", self.waker(), move |_, _| {
                crate::eval::stats::dataset_stats(&dataset, crate::eval::stats::DEFAULT_MIN_AREA)
            });
            match job {
                Ok(job) => self.eval.stats.job = Some(job),
                Err(e) => {
                    let message = e.to_string();
                    self.eval.stats.open = false;
                    self.set_error(message);
                    return;
                }
            }
        }
        let Some(wb) = &self.workbench else { return };
        let mut states = [0usize; 7];
        for s in self.review.statuses.iter().flatten() {
            if let Some(i) = FrameState::ALL.iter().position(|x| *x == s.state.state) {
                states[i] += 1;
            }
        }
        let classes = wb.dataset().classes().clone();
        self.eval.stats.ui(ctx, &classes, &self.eval.errors, states);
    }
}
