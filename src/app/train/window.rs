//! The Train network window's layout: the recipe, the interpreter check, the live curves (egui_plot),
//! the per-class held-out IoU before and after, and the pre-label step. It reads the state and
//! returns intents; `super` carries them out.

use std::path::Path;

use egui::{Color32, RichText};
use egui_plot::{Bar, BarChart, Legend, Line, Plot, PlotPoints};

use super::{TRAINABLE, TrainWindow};
use crate::base::classes::ClassSet;
use crate::predict::network::Architecture;
use crate::train::recipe::{FramePick, Split, Stage};
use crate::workflow::FrameState;

/// What the user asked for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrainIntent {
    /// Start (or resume) training.
    Start,
    /// Stop after the current step.
    Stop,
    /// Check the interpreter again.
    CheckPython,
    /// Choose the initial weights.
    ChooseInit,
    /// Choose the run folder.
    ChooseRunFolder,
    /// Pre-label the frames not yet verified with the best weights.
    Prelabel,
}

/// What the window shows besides its own state.
pub struct Facts<'a> {
    /// Frames per workflow state.
    pub counts: &'a [(FrameState, usize)],
    /// Frames whose state is still being read.
    pub unknown: usize,
    /// What the recipe would take, once a dataset is open.
    pub preview: Option<Preview<'a>>,
    /// The dataset's classes.
    pub classes: Option<&'a ClassSet>,
}

/// The frames the recipe would use (or why none) and the run folder.
pub struct Preview<'a> {
    /// Training and held-out frames, or why there are none.
    pub split: &'a Result<Split, String>,
    /// The run folder.
    pub folder: &'a Path,
}

const LOSS_COLOR: Color32 = Color32::from_rgb(230, 140, 40);
const MIOU_COLOR: Color32 = Color32::from_rgb(60, 150, 230);

impl TrainWindow {
    /// Draws the window; returns what the user asked for.
    pub fn ui(&mut self, ctx: &egui::Context, facts: &Facts<'_>) -> Vec<TrainIntent> {
        let mut intents = Vec::new();
        let mut open = self.open;
        crate::app::dialogs::placed_window("Train network", ctx, egui::Align2::CENTER_TOP)
            .open(&mut open)
            .default_width(760.0)
            .resizable(true)
            .show(ctx, |ui| self.contents(ui, facts, &mut intents));
        self.open = open;
        intents
    }

    fn contents(&mut self, ui: &mut egui::Ui, facts: &Facts<'_>, intents: &mut Vec<TrainIntent>) {
        let busy = self.is_training() || self.prelabel_progress().is_some();
        ui.add_enabled_ui(!busy, |ui| self.recipe_ui(ui, facts, intents));
        ui.separator();
        self.python_ui(ui, intents);
        self.run_controls_ui(ui, facts, intents);
        self.curves_ui(ui);
        if let Some(classes) = facts.classes {
            self.before_after_ui(ui, classes);
        }
        self.prelabel_ui(ui, intents);
        if !self.view.log.is_empty() {
            egui::CollapsingHeader::new(format!("Log ({} lines)", self.view.log.len())).show(ui, |ui| {
                egui::ScrollArea::vertical().max_height(120.0).stick_to_bottom(true).show(ui, |ui| {
                    for line in &self.view.log {
                        ui.label(RichText::new(line).monospace());
                    }
                });
            });
        }
    }

    fn recipe_ui(&mut self, ui: &mut egui::Ui, facts: &Facts<'_>, intents: &mut Vec<TrainIntent>) {
        ui.horizontal(|ui| {
            let label = ui.label("Network:");
            egui::ComboBox::from_id_salt("train-arch")
                .selected_text(arch_text(self.arch))
                .show_ui(ui, |ui| {
                    for a in TRAINABLE {
                        ui.selectable_value(&mut self.arch, a, arch_text(a));
                    }
                })
                .response
                .labelled_by(label.id);
            ui.separator();
            let init = ui.label("Start from:");
            ui.add(
                egui::TextEdit::singleline(&mut self.init)
                    .desired_width(260.0)
                    .hint_text("random values (or a checkpoint)"),
            )
            .labelled_by(init.id);
            if ui.button("choose the checkpoint…").clicked() {
                intents.push(TrainIntent::ChooseInit);
            }
        });
        ui.horizontal_wrapped(|ui| {
            ui.label("Frames that teach:");
            ui.radio_value(&mut self.frames, FramePick::Verified, "verified");
            ui.radio_value(&mut self.frames, FramePick::SubmittedAndVerified, "submitted + verified");
            let count = |s: FrameState| facts.counts.iter().find(|(k, _)| *k == s).map_or(0, |c| c.1);
            let others: usize = facts
                .counts
                .iter()
                .filter(|(k, _)| !matches!(k, FrameState::Verified | FrameState::Submitted))
                .map(|c| c.1)
                .sum();
            let mut text = format!(
                "{} verified, {} submitted, {others} other",
                count(FrameState::Verified),
                count(FrameState::Submitted)
            );
            if facts.unknown > 0 {
                text.push_str(&format!(" ({} still being read)", facts.unknown));
            }
            ui.label(RichText::new(text).weak());
        });
        ui.horizontal_wrapped(|ui| {
            let mut percent = self.val_fraction * 100.0;
            crate::app::widgets::fitted_slider(
                ui,
                egui::Slider::new(&mut percent, 5.0..=50.0).suffix(" %").max_decimals(0),
                "held out",
            );
            self.val_fraction = percent / 100.0;
            match facts.preview.as_ref().map(|p| p.split) {
                Some(Ok(split)) => {
                    ui.label(format!(
                        "{} training, {} held-out frames ({})",
                        split.train.len(),
                        split.held_out.len(),
                        split.how
                    ));
                }
                Some(Err(reason)) => {
                    ui.add(egui::Label::new(RichText::new(reason).color(ui.visuals().error_fg_color)).wrap());
                }
                None => {
                    ui.label("Open a dataset first");
                }
            }
        });
        ui.horizontal_wrapped(|ui| {
            let epochs = ui.label("Epochs");
            ui.add(egui::DragValue::new(&mut self.epochs).range(1..=1000)).labelled_by(epochs.id);
            let batch = ui.label("Batch");
            ui.add(egui::DragValue::new(&mut self.batch).range(1..=64)).labelled_by(batch.id);
            let lr_label = ui.label("Learning rate");
            let default_lr = crate::train::recipe::Recipe::default_lr(!self.init.trim().is_empty());
            let mut lr = self.lr.unwrap_or(default_lr);
            let changed = ui
                .add(egui::DragValue::new(&mut lr).range(1e-6..=1e-1).speed(1e-5).max_decimals(6))
                .labelled_by(lr_label.id)
                .changed();
            if changed {
                self.lr = Some(lr);
            }
            if self.lr.is_some() && ui.small_button("default").clicked() {
                self.lr = None;
            }
            let device = ui.label("Device");
            egui::ComboBox::from_id_salt("train-device")
                .selected_text(self.device.as_str())
                .show_ui(ui, |ui| {
                    for d in ["cpu", "cuda"] {
                        ui.selectable_value(&mut self.device, d.to_owned(), d);
                    }
                })
                .response
                .labelled_by(device.id);
            if self.arch == Architecture::Pstnet {
                let stage = self.stage.unwrap_or(crate::train::recipe::Recipe::default_stage(&self.device));
                let mut chosen = stage;
                ui.radio_value(&mut chosen, Stage::Fusion, "fusion stream (RGB frozen)");
                ui.radio_value(&mut chosen, Stage::Both, "both streams");
                if chosen != stage {
                    self.stage = Some(chosen);
                }
            }
        });
        ui.horizontal(|ui| {
            let label = ui.label("Run folder:");
            let hint = facts.preview.as_ref().map_or(String::new(), |p| p.folder.display().to_string());
            ui.add(egui::TextEdit::singleline(&mut self.out).desired_width(380.0).hint_text(hint))
                .labelled_by(label.id);
            if ui.button("choose the run folder…").clicked() {
                intents.push(TrainIntent::ChooseRunFolder);
            }
        });
        // Said before a run starts (during one, the folder is its own).
        if let Some(p) = &facts.preview
            && !self.is_training()
            && self.outcome.is_none()
            && p.folder.join("run.json").exists()
        {
            ui.label(RichText::new("This folder holds a run: Train resumes it (its frames must be the same)").weak());
        }
    }

    fn python_ui(&mut self, ui: &mut egui::Ui, intents: &mut Vec<TrainIntent>) {
        ui.horizontal(|ui| {
            let label = ui.label("Python:");
            ui.add(
                egui::TextEdit::singleline(&mut self.python)
                    .desired_width(260.0)
                    .hint_text("RGBT_LABEL_PYTHON, else python3"),
            )
            .labelled_by(label.id);
            if ui.button("Check").clicked() {
                intents.push(TrainIntent::CheckPython);
            }
            match &self.python_report {
                None => {
                    ui.spinner();
                }
                Some(Ok(r)) => {
                    ui.label(format!(
                        "Python {}, torch {}, {} CUDA device(s): ready",
                        r.version,
                        r.torch,
                        r.cuda_devices.unwrap_or(0)
                    ));
                }
                Some(Err(_)) => {
                    ui.colored_label(ui.visuals().error_fg_color, "not ready");
                }
            }
        });
        if let Some(Err(e)) = &self.python_report {
            ui.add(egui::Label::new(RichText::new(e).color(ui.visuals().error_fg_color)).wrap());
        }
    }

    fn run_controls_ui(&mut self, ui: &mut egui::Ui, facts: &Facts<'_>, intents: &mut Vec<TrainIntent>) {
        ui.horizontal(|ui| {
            if self.is_training() {
                if ui.button("Stop").on_hover_text("Stops after the current step; Train again resumes").clicked() {
                    intents.push(TrainIntent::Stop);
                }
                ui.spinner();
                ui.label(self.progress_text());
            } else {
                let refusal = self.start_refusal(facts);
                let resumes = facts.preview.as_ref().is_some_and(|p| p.folder.join("run.json").exists());
                let text = if resumes { "Resume training" } else { "Train" };
                let button =
                    ui.add_enabled(refusal.is_none() && self.prelabel_progress().is_none(), egui::Button::new(text));
                if let Some(why) = &refusal {
                    button.clone().on_disabled_hover_text(why);
                }
                if button.clicked() {
                    intents.push(TrainIntent::Start);
                }
                match (&self.outcome, &refusal) {
                    (Some(Err(_)), _) => {
                        ui.colored_label(ui.visuals().error_fg_color, "Training failed:");
                    }
                    (Some(Ok(o)), _) if o.stopped => {
                        ui.label("Stopped: Resume training goes on from there");
                    }
                    (Some(Ok(o)), _) => {
                        ui.label(format!("Done: {}", o.best_weights.display()));
                    }
                    (None, Some(why)) => {
                        ui.label(RichText::new(why).weak());
                    }
                    (None, None) => {}
                }
            }
        });
        // Long messages (paths) wrap on their own lines rather than widen the window.
        if let (Some(Err(e)), false) = (&self.outcome, self.is_training()) {
            ui.add(egui::Label::new(RichText::new(e).color(ui.visuals().error_fg_color)).wrap());
        }
    }

    /// Why Train cannot start now, if it cannot.
    fn start_refusal(&self, facts: &Facts<'_>) -> Option<String> {
        match (&facts.preview, &self.python_report) {
            (None, _) => Some("Open a dataset first".into()),
            (Some(Preview { split: Err(reason), .. }), _) => Some(reason.clone()),
            (_, None) => Some("Checking the Python interpreter…".into()),
            (_, Some(Err(_))) => Some("The Python interpreter is not ready (see above)".into()),
            (_, Some(Ok(r))) if self.device == "cuda" && r.cuda_devices == Some(0) => {
                Some(format!("torch {} sees no CUDA GPU: choose the cpu device", r.torch))
            }
            _ => None,
        }
    }

    fn progress_text(&self) -> String {
        let Some((epoch, step, steps)) = self.view.position else {
            return if self.view.frames.is_some() {
                "scoring the initial weights…".into()
            } else {
                "preparing the frames…".into()
            };
        };
        let loss = self.view.steps.last().map_or(String::new(), |s| format!(" · loss {:.4}", s[1]));
        let eta = self.view.eta_seconds().map_or(String::new(), |s| format!(" · about {} left", duration(s)));
        format!("epoch {epoch}/{} · step {step}/{steps}{loss}{eta}", self.view.last_epoch)
    }

    fn curves_ui(&self, ui: &mut egui::Ui) {
        if self.view.steps.is_empty() && self.view.epochs.is_empty() {
            return;
        }
        let width = ((ui.available_width() - 8.0) / 2.0).max(160.0);
        ui.horizontal(|ui| {
            ui.vertical(|ui| {
                ui.label("Training loss");
                let per_epoch: Vec<[f64; 2]> =
                    self.view.epochs.iter().filter_map(|e| e.loss.map(|l| [e.epoch as f64, l])).collect();
                let steps = self.view.steps.clone();
                Plot::new("train-loss")
                    .width(width)
                    .height(150.0)
                    .allow_scroll(false)
                    .allow_zoom(false)
                    .allow_drag(false)
                    .x_axis_label("epoch")
                    .include_y(0.0)
                    .legend(Legend::default())
                    .show(ui, |p| {
                        p.line(Line::new("steps", PlotPoints::from(steps)).color(LOSS_COLOR.gamma_multiply(0.45)));
                        p.line(Line::new("epoch mean", PlotPoints::from(per_epoch)).color(LOSS_COLOR).width(2.5));
                    });
            });
            ui.vertical(|ui| {
                ui.label("Held-out mIoU");
                let miou: Vec<[f64; 2]> = self.view.epochs.iter().map(|e| [e.epoch as f64, e.val_miou]).collect();
                Plot::new("train-miou")
                    .width(width)
                    .height(150.0)
                    .allow_scroll(false)
                    .allow_zoom(false)
                    .allow_drag(false)
                    .x_axis_label("epoch (0: initial weights)")
                    .include_y(0.0)
                    .include_y(1.0)
                    .show(ui, |p| {
                        p.line(Line::new("held-out mIoU", PlotPoints::from(miou)).color(MIOU_COLOR).width(2.5));
                    });
            });
        });
        if let Some((initial, best)) = self.view.before_after() {
            ui.label(format!(
                "Held-out mIoU {:.3} with the initial weights, {:.3} at epoch {} (best)",
                initial.val_miou, best.val_miou, best.epoch
            ));
        }
    }

    fn before_after_ui(&self, ui: &mut egui::Ui, classes: &ClassSet) {
        let Some((initial, best)) = self.view.before_after() else { return };
        if best.epoch == 0 || self.is_training() {
            return;
        }
        ui.label("Held-out IoU per class, initial weights vs best epoch");
        let bars = |e: &crate::train::run::EpochMetrics, offset: f64| -> Vec<Bar> {
            classes
                .classes
                .iter()
                .enumerate()
                .filter_map(|(k, c)| {
                    let iou = e.val_per_class_iou.get(usize::from(c.id)).copied().flatten()?;
                    Some(Bar::new(k as f64 + offset, iou).width(0.38).name(&c.name))
                })
                .collect()
        };
        let names: Vec<String> = classes.classes.iter().map(|c| c.name.clone()).collect();
        Plot::new("train-class-iou")
            .height(140.0)
            .allow_scroll(false)
            .allow_zoom(false)
            .allow_drag(false)
            .include_y(0.0)
            .include_y(1.0)
            .legend(Legend::default())
            .x_axis_formatter(move |mark, _| {
                let k = mark.value.round();
                if (mark.value - k).abs() < 1e-6 && k >= 0.0 {
                    names.get(k as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .show(ui, |p| {
                p.bar_chart(BarChart::new("initial weights", bars(initial, -0.2)).color(Color32::GRAY));
                p.bar_chart(BarChart::new(format!("epoch {}", best.epoch), bars(best, 0.2)).color(MIOU_COLOR));
            });
        egui::Grid::new("train-class-iou-table").striped(true).show(ui, |ui| {
            ui.strong("class");
            ui.strong("initial");
            ui.strong(format!("epoch {}", best.epoch));
            ui.end_row();
            for c in &classes.classes {
                let cell = |e: &crate::train::run::EpochMetrics| {
                    e.val_per_class_iou
                        .get(usize::from(c.id))
                        .copied()
                        .flatten()
                        .map_or("-".into(), |v| format!("{v:.3}"))
                };
                ui.label(&c.name);
                ui.label(cell(initial));
                ui.label(cell(best));
                ui.end_row();
            }
        });
    }

    fn prelabel_ui(&self, ui: &mut egui::Ui, intents: &mut Vec<TrainIntent>) {
        let trained = matches!(&self.outcome, Some(Ok(o)) if o.best_weights.exists());
        if !trained {
            return;
        }
        ui.separator();
        ui.horizontal(|ui| {
            match self.prelabel_progress() {
                Some(fraction) => {
                    ui.add(egui::ProgressBar::new(fraction).desired_width(200.0).show_percentage());
                    ui.label("pre-labelling…");
                }
                None => {
                    let clicked = ui
                        .button("Pre-label the unverified frames with this model")
                        .on_hover_text("Predicts every frame not yet verified with the best weights; the frame list then shows the least certain first")
                        .clicked();
                    if clicked {
                        intents.push(TrainIntent::Prelabel);
                    }
                }
            }
            match &self.prelabelled {
                Some(Ok((name, r))) => {
                    ui.label(format!(
                        "{} frame(s) predicted into set {name}{}; ordered least certain first",
                        r.done,
                        if r.failed.is_empty() { String::new() } else { format!(", {} failed", r.failed.len()) }
                    ));
                }
                Some(Err(_)) => {
                    ui.colored_label(ui.visuals().error_fg_color, "Pre-labelling failed:");
                }
                None => {}
            }
        });
        if let Some(Err(e)) = &self.prelabelled {
            ui.add(egui::Label::new(RichText::new(e).color(ui.visuals().error_fg_color)).wrap());
        }
    }
}

fn arch_text(a: Architecture) -> &'static str {
    match a {
        Architecture::Mfnet => "MFNet (RGB + thermal, small)",
        Architecture::Pstnet => "PSTNet (RGB + thermal fusion)",
        Architecture::PstnetRgb => "PSTNet RGB stream",
        _ => a.name(),
    }
}

fn duration(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    match s {
        0..60 => format!("{s} s"),
        60..3600 => format!("{} min {} s", s / 60, s % 60),
        _ => format!("{} h {} min", s / 3600, s % 3600 / 60),
    }
}
