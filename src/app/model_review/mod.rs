//! Model review: prediction sets, per-frame errors computed in the background, the error and
//! disagreement overlays, worst-first sorting, the clickable confusion matrix, comparing two sets,
//! sending an error region back for relabel, and the statistics panel.

use egui::{Color32, Pos2, Rect, Sense, Vec2};

use super::WorkbenchApp;
use crate::app::settings::PaneContent;
use crate::base::jobs::Job;
use crate::base::raster::Labels;
use crate::eval::metrics::{self, Confusion, Convention};
use crate::eval::predictions::{self, PredictionSet};
use crate::eval::review::{self, DiffFilter, FrameErrorList, SortKey};
use crate::workflow::{FrameState, IssueRegion, Role};

type ErrorsJob = Job<(FrameErrorList, Option<FrameErrorList>, Option<Vec<Option<u64>>>)>;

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
    job: Option<ErrorsJob>,
    /// Frame ordering.
    pub sort: SortKey,
    /// Which errors the overlay shows.
    pub filter: DiffFilter,
    /// IoU convention of the summary numbers.
    pub convention: Option<Convention>,
    /// Model review window open.
    pub open: bool,
    /// Statistics window open.
    pub stats_open: bool,
    stats: Option<crate::eval::stats::DatasetStats>,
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

    /// Loads a folder of prediction PNGs (paired by name, or by order with a split).
    pub fn load_prediction_folder(&mut self, dir: &std::path::Path, as_b: bool) {
        let Some(wb) = &self.workbench else { return };
        match predictions::from_folder(wb.dataset(), dir) {
            Ok(set) => {
                self.status = format!("Predictions {}: {} frames, paired {}", set.name, set.count(), set.pairing);
                self.add_prediction_set(set, as_b);
            }
            Err(e) => self.error = Some(e),
        }
    }

    /// Computes per-frame errors (and disagreement) in a background thread.
    fn start_errors_job(&mut self) {
        let Some(wb) = &self.workbench else { return };
        let Some(a) = self.eval.a.and_then(|i| self.eval.sets.get(i)).cloned() else { return };
        let b = self.eval.b.and_then(|i| self.eval.sets.get(i)).cloned();
        let dataset = wb.dataset().clone();
        let job = Job::spawn("model-review", self.waker(), move |_, _| {
            let errors = predictions::evaluate_set(&dataset, &a);
            let errors_b = b.as_ref().map(|b| predictions::evaluate_set(&dataset, b));
            let disagreement = b.map(|b| predictions::disagreement_counts(&dataset, &a, &b));
            (errors, errors_b, disagreement)
        });
        match job {
            // Replacing a running job drops it, which cancels it.
            Ok(job) => self.eval.job = Some(job),
            Err(e) => self.error = Some(e.to_string()),
        }
        self.eval.overlay = None;
    }

    /// Blocks until the background evaluation is done (tests).
    pub fn wait_for_model_review(&mut self) {
        if let Some(job) = self.eval.job.take()
            && let Some((e, eb, d)) = job.wait()
        {
            self.eval.errors = e;
            self.eval.errors_b = eb;
            self.eval.disagreement = d;
        }
    }

    /// Per-frame logic: discover stored sets once, collect the job.
    pub(super) fn eval_logic(&mut self) {
        if !self.eval.scanned
            && let Some(wb) = &self.workbench
        {
            self.eval.scanned = true;
            let found = predictions::discover(wb.dataset());
            if !found.is_empty() {
                self.eval.sets = found;
                self.eval.a = Some(0);
                self.start_errors_job();
            }
        }
        if let Some(job) = &mut self.eval.job
            && let Some((e, eb, d)) = job.poll()
        {
            self.eval.errors = e;
            self.eval.errors_b = eb;
            self.eval.disagreement = d;
            self.eval.job = None;
        }
    }

    /// Orders (and, for a selected confusion cell, filters) the visible frames.
    pub(super) fn eval_order(&self, frames: &mut Vec<usize>) {
        let e = &self.eval;
        review::order_frames(frames, &e.errors, e.disagreement.as_deref(), e.sort, e.filter);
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
        if self.settings.role != Role::Verifier {
            self.error = Some("Sending a frame back is a verifier action: switch the role to Verifier".into());
            return;
        }
        let (Some(pred), Some(labels)) = (
            self.eval.current_prediction.clone(),
            self.workbench.as_ref().and_then(|w| w.current()).map(|s| s.labels().clone()),
        ) else {
            self.error = Some("No prediction for this frame to take an error region from".into());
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
        self.do_action(crate::workflow::Action::Reject);
    }

    /// The model review window.
    pub(super) fn eval_window_ui(&mut self, ctx: &egui::Context) {
        if !self.eval.open {
            return;
        }
        let mut open = true;
        let mut load_folder = None;
        egui::Window::new("Model review").open(&mut open).default_width(430.0).show(ctx, |ui| {
            let names: Vec<String> =
                self.eval.sets.iter().map(|s| format!("{} ({} frames)", s.name, s.count())).collect();
            let mut changed = false;
            ui.horizontal(|ui| {
                for (label, slot) in [("A", &mut self.eval.a), ("B", &mut self.eval.b)] {
                    let text = slot.and_then(|i| names.get(i).cloned()).unwrap_or_else(|| "none".into());
                    egui::ComboBox::new(("pred-set", label), label).selected_text(text).show_ui(ui, |ui| {
                        if label == "B" {
                            changed |= ui.selectable_value(slot, None, "none").changed();
                        }
                        for (i, n) in names.iter().enumerate() {
                            changed |= ui.selectable_value(slot, Some(i), n).changed();
                        }
                    });
                }
            });
            ui.horizontal(|ui| {
                if ui.button("Load folder as A…").clicked() {
                    load_folder = Some(false);
                }
                if ui.button("Load folder as B…").clicked() {
                    load_folder = Some(true);
                }
            });
            if changed {
                self.start_errors_job();
            }
            if self.eval.job.is_some() {
                ui.label("Evaluating…");
            }
            self.eval_summary_ui(ui);
        });
        self.eval.open = open;
        if let Some(as_b) = load_folder
            && let Some(dir) = rfd::FileDialog::new().set_title("Folder of prediction PNGs").pick_folder()
        {
            self.load_prediction_folder(&dir, as_b);
        }
    }

    fn eval_summary_ui(&mut self, ui: &mut egui::Ui) {
        let Some(wb) = &self.workbench else { return };
        let classes = wb.dataset().classes().clone();
        let k = classes.len();
        let (total, frames, bad) = review::total_confusion(&self.eval.errors, k);
        let convention = self.eval.convention.unwrap_or_else(|| review::default_convention(&classes));
        ui.horizontal(|ui| {
            ui.label(format!(
                "{frames} frames evaluated{}",
                if bad > 0 { format!(", {bad} unreadable") } else { String::new() }
            ));
            egui::ComboBox::new("convention", "convention").selected_text(convention.name()).show_ui(ui, |ui| {
                for c in [Convention::Pst900, Convention::Rtfnet, Convention::Mfnet] {
                    if ui.selectable_label(convention == c, c.name()).clicked() {
                        self.eval.convention = Some(c);
                    }
                }
            });
        });
        ui.horizontal_wrapped(|ui| {
            ui.label("sort:");
            let mut sort = self.eval.sort;
            ui.selectable_value(&mut sort, SortKey::Dataset, "dataset order");
            ui.selectable_value(&mut sort, SortKey::WorstIou, "worst IoU");
            ui.selectable_value(&mut sort, SortKey::FalsePositives, "most FP");
            ui.selectable_value(&mut sort, SortKey::FalseNegatives, "most FN");
            if self.eval.disagreement.is_some() {
                ui.selectable_value(&mut sort, SortKey::Disagreement, "A vs B");
            }
            egui::ComboBox::new("class-sort", "class IoU")
                .selected_text(match sort {
                    SortKey::ClassIou(c) => classes.name_of(c),
                    _ => "-".into(),
                })
                .show_ui(ui, |ui| {
                    for c in &classes.classes {
                        ui.selectable_value(&mut sort, SortKey::ClassIou(c.id), &c.name);
                    }
                });
            self.eval.sort = sort;
        });
        ui.horizontal(|ui| {
            let text = match self.eval.filter {
                DiffFilter::All => "all classes".to_owned(),
                DiffFilter::Class(c) => classes.name_of(c),
                DiffFilter::Cell(a, b) => format!("{} as {}", classes.name_of(a), classes.name_of(b)),
            };
            egui::ComboBox::new("error-filter", "errors shown").selected_text(text).show_ui(ui, |ui| {
                ui.selectable_value(&mut self.eval.filter, DiffFilter::All, "all classes");
                for c in classes.classes.iter().skip(1) {
                    ui.selectable_value(&mut self.eval.filter, DiffFilter::Class(c.id), &c.name);
                }
            });
        });
        if frames == 0 {
            return;
        }
        let iou_a = total.iou(convention);
        // Per-class IoU of B against the labels, for the side-by-side comparison.
        let iou_b = self.eval.errors_b.as_ref().map(|list| review::total_confusion(list, k).0.iou(convention));
        egui::Grid::new("per-class").striped(true).show(ui, |ui| {
            ui.label("class");
            ui.label("IoU A");
            if iou_b.is_some() {
                ui.label("IoU B");
            }
            ui.end_row();
            for c in &classes.classes {
                ui.label(&c.name);
                ui.label(fmt(iou_a[c.id as usize]));
                if let Some(b) = &iou_b {
                    ui.label(fmt(b[c.id as usize]));
                }
                ui.end_row();
            }
            ui.label("mean");
            ui.label(fmt(metrics::mean(&iou_a)));
            if let Some(b) = &iou_b {
                ui.label(fmt(metrics::mean(b)));
            }
            ui.end_row();
        });
        ui.label(format!("convention {}, at the label's size, predictions resized by nearest", convention.name()));
        ui.separator();
        ui.label("Confusion matrix (rows = label, columns = prediction A); click a cell to list its frames and highlight its pixels");
        self.confusion_ui(ui, &total, &classes);
        ui.horizontal(|ui| {
            if self.eval.filter != DiffFilter::All && ui.button("Show all errors").clicked() {
                self.eval.filter = DiffFilter::All;
            }
            if ui.button("Send back with issue at error region (X)").clicked() {
                self.send_back_error_region();
            }
        });
        ui.horizontal(|ui| {
            legend(ui, review::TRUE_POSITIVE, "true positive");
            legend(ui, review::FALSE_POSITIVE, "false positive");
            legend(ui, review::FALSE_NEGATIVE, "false negative");
            legend(ui, review::SELECTED_CELL, "selected cell");
        });
    }

    fn confusion_ui(&mut self, ui: &mut egui::Ui, cf: &Confusion, classes: &crate::base::classes::ClassSet) {
        let k = cf.classes();
        let cell = 34.0;
        let (rect, response) =
            ui.allocate_exact_size(Vec2::new(cell * k as f32 + 90.0, cell * k as f32 + 4.0), Sense::click());
        response.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Table, true, "confusion matrix"));
        let painter = ui.painter_at(rect);
        let origin = rect.min + Vec2::new(90.0, 0.0);
        for g in 0..k {
            painter.text(
                Pos2::new(rect.min.x, origin.y + (g as f32 + 0.5) * cell),
                egui::Align2::LEFT_CENTER,
                classes.name_of(g as u8),
                egui::FontId::proportional(11.0),
                Color32::LIGHT_GRAY,
            );
            let row: u64 = (0..k).map(|p| cf.get(g, p)).sum();
            for p in 0..k {
                let v = cf.get(g, p);
                // Row-normalised, on a square-root scale so small confusions stay visible.
                let f = if row == 0 { 0.0 } else { (v as f32 / row as f32).sqrt() };
                let r =
                    Rect::from_min_size(origin + Vec2::new(p as f32 * cell, g as f32 * cell), Vec2::splat(cell - 2.0));
                let color = if g == p {
                    Color32::from_rgb(20, (60.0 + 180.0 * f) as u8, 60)
                } else {
                    Color32::from_rgb((50.0 + 205.0 * f) as u8, 40, 40)
                };
                painter.rect_filled(r, 2.0, color);
                if self.eval.filter == DiffFilter::Cell(g as u8, p as u8) {
                    painter.rect_stroke(r, 2.0, egui::Stroke::new(2.0, Color32::YELLOW), egui::StrokeKind::Inside);
                }
                let text = if v >= 10_000 { format!("{}k", v / 1000) } else { v.to_string() };
                painter.text(
                    r.center(),
                    egui::Align2::CENTER_CENTER,
                    text,
                    egui::FontId::proportional(10.0),
                    Color32::WHITE,
                );
            }
        }
        if response.clicked()
            && let Some(pos) = response.interact_pointer_pos()
        {
            let d = pos - origin;
            if d.x >= 0.0 && d.y >= 0.0 {
                let (p, g) = ((d.x / cell) as usize, (d.y / cell) as usize);
                if p < k && g < k {
                    self.select_confusion_cell(g as u8, p as u8);
                }
            }
        }
    }

    /// Selects a confusion cell: the list shows only frames with such pixels and the error panes
    /// highlight them.
    pub fn select_confusion_cell(&mut self, label: u8, prediction: u8) {
        self.eval.filter = DiffFilter::Cell(label, prediction);
        if !self.settings.panes[..self.settings.pane_count.clamp(1, 3)].contains(&PaneContent::Errors) {
            let last = self.settings.pane_count.clamp(1, 3) - 1;
            self.settings.panes[last] = PaneContent::Errors;
        }
        if self.eval.sort == SortKey::Dataset {
            self.eval.sort = SortKey::FalsePositives;
        }
    }

    /// The statistics window: class shares, per-class IoU and frames per state, as bars.
    pub(super) fn stats_window_ui(&mut self, ctx: &egui::Context) {
        if !self.eval.stats_open {
            return;
        }
        let Some(wb) = &self.workbench else { return };
        if self.eval.stats.is_none() {
            self.eval.stats =
                Some(crate::eval::stats::dataset_stats(wb.dataset(), crate::eval::stats::DEFAULT_MIN_AREA));
        }
        let classes = wb.dataset().classes().clone();
        let (total, _, _) = review::total_confusion(&self.eval.errors, classes.len());
        let mut states = [0usize; 7];
        for s in self.review.statuses.iter().flatten() {
            if let Some(i) = FrameState::ALL.iter().position(|x| *x == s.state.state) {
                states[i] += 1;
            }
        }
        let mut open = true;
        egui::Window::new("Statistics").open(&mut open).show(ctx, |ui| {
            if let Some(stats) = &self.eval.stats
                && let Some(all) = stats.groups.get("all")
            {
                ui.label(format!("Pixel share per class ({} labelled frames; log scale)", all.frames));
                for (i, c) in classes.classes.iter().enumerate() {
                    let share = all.pixel_share[i];
                    // Log scale from 0.01 % to 100 %: foreground classes are ~1 % of pixels.
                    let f = ((share.max(0.01)).log10() + 2.0) / 4.0;
                    bar_row(ui, &c.name, f as f32, class_color(c.color), format!("{share:.3} %"));
                }
                ui.separator();
                ui.label("Frames containing the class");
                for (i, c) in classes.classes.iter().enumerate().skip(1) {
                    bar_row(
                        ui,
                        &c.name,
                        (all.instance_share[i] / 100.0) as f32,
                        class_color(c.color),
                        format!("{:.1} %", all.instance_share[i]),
                    );
                }
            }
            if total.total() > 0 {
                ui.separator();
                ui.label("IoU per class, prediction A (pst900 convention)");
                for (i, v) in total.iou(Convention::Pst900).into_iter().enumerate() {
                    bar_row(
                        ui,
                        &classes.name_of(i as u8),
                        v as f32,
                        Color32::from_rgb(90, 160, 230),
                        format!("{v:.3}"),
                    );
                }
            }
            ui.separator();
            ui.label("Frames per workflow state");
            let max = states.iter().copied().max().unwrap_or(1).max(1);
            for (s, n) in FrameState::ALL.iter().zip(states) {
                bar_row(ui, s.name(), n as f32 / max as f32, Color32::from_rgb(230, 200, 80), n.to_string());
            }
        });
        self.eval.stats_open = open;
    }
}

fn fmt(v: f64) -> String {
    if v.is_nan() { "NaN".into() } else { format!("{v:.4}") }
}

fn class_color(c: [u8; 3]) -> Color32 {
    // Black (background) would vanish on the dark theme.
    if c == [0, 0, 0] { Color32::from_gray(120) } else { Color32::from_rgb(c[0], c[1], c[2]) }
}

fn legend(ui: &mut egui::Ui, c: [u8; 4], text: &str) {
    let (r, _) = ui.allocate_exact_size(Vec2::splat(12.0), Sense::hover());
    ui.painter().rect_filled(r, 2.0, Color32::from_rgb(c[0], c[1], c[2]));
    ui.label(text);
}

fn bar_row(ui: &mut egui::Ui, name: &str, fraction: f32, color: Color32, value: String) {
    ui.horizontal(|ui| {
        ui.add_sized([130.0, 14.0], egui::Label::new(name));
        let (rect, _) = ui.allocate_exact_size(Vec2::new(200.0, 12.0), Sense::hover());
        ui.painter().rect_filled(rect, 2.0, Color32::from_gray(45));
        ui.painter().rect_filled(
            Rect::from_min_size(rect.min, Vec2::new(rect.width() * fraction.clamp(0.0, 1.0), rect.height())),
            2.0,
            color,
        );
        ui.label(value);
    });
}
