//! The egui desktop app: a thin layer over [`crate::session::Workbench`]. Widgets read state and
//! return [`Command`]s or pointer gestures; `apply` turns them into core calls.

pub mod commands;
pub mod eval_ui;
pub mod learn_ui;
pub mod review_ui;
pub mod view;

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use egui::{Color32, Key, Pos2, Rect, Sense, Stroke, Vec2};

pub use commands::Command;
pub use learn_ui::ApplyScope;
use view::{Layers, ThermalKey, ViewTransform};

use crate::dataset::DEPTH_UNITS_PER_METRE;
use crate::overlay::OverlayStyle;
use crate::paint::{PaintMode, PaintRule};
use crate::session::{BrushParams, Layer, LeaveOutcome, Workbench, WorkbenchError};
use crate::settings::{PaneContent, Settings, ThermalSource};
use crate::thermal::{Palette, Window16};

/// Frame index and the two percentiles' bits: what a cached stretch window depends on.
type StretchKey = (usize, u32, u32);

/// The active painting tool.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tool {
    /// Round brush in the selected class.
    Brush,
    /// Round brush writing background.
    Eraser,
    /// 4-connected flood fill.
    Fill,
    /// Click vertices, Enter fills.
    Polygon,
    /// Pin a review issue: click a point or drag a box.
    Issue,
    /// Training scribbles for the pixel classifier (Shift erases them).
    Scribble,
    /// Magic wand: region grow on the chosen modality.
    Wand,
}

/// A choice waiting for the user in a modal dialog.
#[derive(Clone, Debug, PartialEq)]
enum Pending {
    /// Leave the current (unsaved) frame for this one.
    Navigate(usize),
    /// Open another dataset.
    OpenDataset(PathBuf),
    /// Close the window.
    Quit,
}

/// Transient pointer state of a pane.
#[derive(Clone, Copy, Debug, Default)]
struct PointerState {
    /// Pane a brush stroke is in progress in.
    painting: Option<usize>,
    panning: bool,
    windowing: Option<(Pos2, Window16)>,
}

/// The application state.
pub struct WorkbenchApp {
    settings: Settings,
    settings_path: PathBuf,
    workbench: Option<Workbench>,
    /// Message for the status bar (last action, or an error).
    status: String,
    error: Option<String>,
    tool: Tool,
    class: u8,
    protected: [bool; 256],
    polygon: Vec<(f32, f32)>,
    view: ViewTransform,
    fit_pending: bool,
    /// The pane size the view was last fitted to, while the user has not zoomed or panned since:
    /// when that pane changes size (a side panel opens, the window is resized) the view is fitted
    /// again, so the whole frame stays in sight.
    fitted_to: Option<Vec2>,
    layers: Option<(usize, Layers)>,
    hover_in_image: Option<Vec2>,
    pointer: PointerState,
    raw_window: Option<Window16>,
    filter_split: Option<String>,
    filter_text: String,
    pending: Option<Pending>,
    show_help: bool,
    title: String,
    hide_labels: bool,
    allow_close: bool,
    stretch_cache: std::cell::RefCell<Option<(StretchKey, Option<Window16>)>>,
    review: review_ui::ReviewUi,
    eval: eval_ui::EvalUi,
    learn: learn_ui::LearnUi,
    /// The egui context, for background jobs to request a repaint when they finish.
    ctx: Option<egui::Context>,
}

impl WorkbenchApp {
    /// Creates the app, opening `dataset` (or the last one, or the bundled sample) at `frame`.
    pub fn new(settings_path: PathBuf, dataset: Option<PathBuf>, frame: Option<String>, user: Option<String>) -> Self {
        let (settings, settings_error) = match Settings::load(&settings_path) {
            Ok(s) => (s, None),
            Err(e) => (Settings::default(), Some(format!("{e:#}; using defaults"))),
        };
        let mut app = Self {
            settings,
            settings_path,
            workbench: None,
            status: String::new(),
            error: settings_error,
            tool: Tool::Brush,
            class: 1,
            protected: [false; 256],
            polygon: Vec::new(),
            view: ViewTransform::default(),
            fit_pending: true,
            fitted_to: None,
            layers: None,
            hover_in_image: None,
            pointer: PointerState::default(),
            raw_window: None,
            filter_split: None,
            filter_text: String::new(),
            pending: None,
            show_help: false,
            title: String::new(),
            hide_labels: false,
            allow_close: false,
            stretch_cache: std::cell::RefCell::new(None),
            review: review_ui::ReviewUi::default(),
            eval: eval_ui::EvalUi::default(),
            learn: learn_ui::LearnUi::default(),
            ctx: None,
        };
        if let Some(user) = user.filter(|u| !u.trim().is_empty()) {
            app.settings.user_name = Some(user);
        }
        let from_args = dataset.is_some();
        let target = dataset
            .or_else(|| app.settings.last_dataset.clone().filter(|p| p.is_dir()))
            .or_else(crate::cli::sample_dataset);
        if let Some(path) = target {
            let frame = frame.or_else(|| if from_args { None } else { app.settings.last_frame.clone() });
            app.open_dataset_now(&path, frame.as_deref());
        } else {
            app.status = "No dataset open: use File → Open dataset… or drop a folder here".into();
        }
        app
    }

    /// The open workbench (dataset and current frame).
    pub fn workbench(&self) -> Option<&Workbench> {
        self.workbench.as_ref()
    }

    /// The open workbench, mutable.
    pub fn workbench_mut(&mut self) -> Option<&mut Workbench> {
        self.workbench.as_mut()
    }

    /// Current settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// Current settings, mutable (tests and the settings panel).
    pub fn settings_mut(&mut self) -> &mut Settings {
        &mut self.settings
    }

    /// The active tool.
    pub fn tool(&self) -> Tool {
        self.tool
    }

    /// The selected class.
    pub fn class(&self) -> u8 {
        self.class
    }

    /// Status bar text.
    pub fn status(&self) -> &str {
        &self.status
    }

    /// Error shown in the banner, if any.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// The shared view transform.
    pub fn view(&self) -> ViewTransform {
        self.view
    }

    /// The window title the app wants.
    pub fn window_title(&self) -> String {
        let Some(wb) = &self.workbench else { return "rgbt-label".into() };
        let frame = wb.current_index().and_then(|i| wb.dataset().frames().get(i)).map_or("", |f| f.name.as_str());
        let mark = if wb.has_unsaved() { " ●" } else { "" };
        format!("rgbt-label — {} — {frame}{mark}", wb.dataset().name())
    }

    /// Saves the settings file, reporting failure in the status bar.
    pub fn save_settings(&mut self) {
        if let Some(wb) = &self.workbench {
            self.settings.last_dataset = Some(wb.dataset().root().to_owned());
            self.settings.last_frame =
                wb.current_index().and_then(|i| wb.dataset().frames().get(i)).map(|f| f.name.clone());
        }
        if let Err(e) = self.settings.save(&self.settings_path) {
            self.error = Some(format!("{e:#}"));
        }
    }

    fn open_dataset_now(&mut self, path: &Path, frame: Option<&str>) {
        match Workbench::open(path).with_context(|| format!("cannot open dataset {}", path.display())) {
            Ok(mut wb) => {
                self.release_lease();
                self.review = review_ui::ReviewUi::default();
                self.eval = eval_ui::EvalUi::default();
                self.learn = learn_ui::LearnUi::default();
                wb.autosave = self.settings.autosave;
                wb.user = self.user().map(|u| (u.to_owned(), self.settings.role));
                let index = frame.and_then(|f| wb.dataset().find(f)).unwrap_or(0);
                if !wb.dataset().frames().is_empty() {
                    let _ = wb.go_to(index);
                }
                self.status = format!(
                    "Opened {} ({}, {} frames{})",
                    wb.dataset().root().display(),
                    wb.dataset().format().name(),
                    wb.dataset().frames().len(),
                    if wb.dataset().warnings().is_empty() {
                        String::new()
                    } else {
                        format!(", {} warnings", wb.dataset().warnings().len())
                    }
                );
                if wb.dataset().is_read_only() {
                    self.error =
                        Some("This dataset is read-only: you can view and paint, but saving will fail.".to_owned());
                }
                if self.class > wb.dataset().classes().max_id() {
                    self.class = 1.min(wb.dataset().classes().max_id());
                }
                self.workbench = Some(wb);
                self.layers = None;
                self.fit_pending = true;
                self.polygon.clear();
                self.raw_window = None;
                self.save_settings();
            }
            Err(e) => self.error = Some(format!("{e:#}")),
        }
    }

    /// Opens another dataset, first saving (or asking about) unsaved edits.
    pub fn request_open(&mut self, path: PathBuf) {
        if self.workbench.as_ref().is_some_and(Workbench::has_unsaved) {
            if self.settings.autosave {
                let errors = self.workbench.as_mut().map(Workbench::save_all).unwrap_or_default();
                if !errors.is_empty() {
                    self.error = Some(format!("Not switching datasets: {}", errors.join("; ")));
                    return;
                }
            } else {
                self.pending = Some(Pending::OpenDataset(path));
                return;
            }
        }
        self.open_dataset_now(&path, None);
    }

    /// Frames shown in the list after the split and text filters, as dataset indices.
    pub fn visible_frames(&self) -> Vec<usize> {
        let Some(wb) = &self.workbench else { return Vec::new() };
        let text = self.filter_text.to_lowercase();
        let mut frames = wb
            .dataset()
            .frames()
            .iter()
            .enumerate()
            .filter(|(_, f)| self.filter_split.as_ref().is_none_or(|s| &f.split == s))
            .filter(|(_, f)| text.is_empty() || f.name.to_lowercase().contains(&text))
            .filter(|(i, _)| self.passes_review_filter(*i))
            .map(|(i, _)| i)
            .collect::<Vec<_>>();
        self.eval_order(&mut frames);
        frames
    }

    /// Moves to frame `index`, saving or asking first when the current frame has unsaved changes.
    pub fn navigate(&mut self, index: usize) {
        let Some(wb) = self.workbench.as_mut() else { return };
        wb.autosave = self.settings.autosave;
        match wb.go_to(index) {
            Ok(outcome) => self.after_leave(outcome),
            Err(WorkbenchError::Unsaved(_)) => self.pending = Some(Pending::Navigate(index)),
            Err(e) => self.error = Some(format!("{e:#}")),
        }
    }

    fn after_leave(&mut self, outcome: LeaveOutcome) {
        match outcome {
            LeaveOutcome::Clean => {}
            LeaveOutcome::Saved(path) => self.status = format!("Saved {}", path.display()),
            LeaveOutcome::KeptInMemory(why) => {
                self.error = Some(format!("Edits kept in memory, not saved: {why}"));
            }
            LeaveOutcome::SavedWithoutHistory(why) => {
                self.error = Some(format!("Labels saved, but the review history was not updated: {why}"));
            }
        }
        self.polygon.clear();
        self.raw_window = None;
        self.learn_frame_changed();
        if let Some(e) = self.workbench.as_ref().and_then(|w| w.current_error()) {
            self.error = Some(e.to_owned());
        }
        if let Some(w) = self.workbench.as_mut().and_then(Workbench::take_scribble_warning) {
            self.error = Some(w);
        }
        self.save_settings();
    }

    fn step_frame(&mut self, delta: isize) {
        let visible = self.visible_frames();
        if visible.is_empty() {
            return;
        }
        let current = self.workbench.as_ref().and_then(Workbench::current_index);
        let pos = current.and_then(|c| visible.iter().position(|&i| i == c));
        let next = match (pos, delta) {
            (Some(p), d) => (p as isize + d).clamp(0, visible.len() as isize - 1) as usize,
            (None, d) if d < 0 => visible.len() - 1,
            (None, _) => 0,
        };
        if Some(visible[next]) != current {
            self.navigate(visible[next]);
        }
    }

    fn rule(&mut self) -> PaintRule {
        PaintRule { mode: self.settings.paint_mode, protected: self.protected, mask: self.thermal_range_mask() }
    }

    fn brush(&mut self, erase_scribbles: bool) -> BrushParams {
        let (class, layer, rule) = match self.tool {
            Tool::Scribble if erase_scribbles => (crate::learn::NOT_ANNOTATED, Layer::Scribbles, PaintRule::default()),
            // Scribbles are training data, not labels: label protection and modes do not apply.
            Tool::Scribble => (self.class, Layer::Scribbles, PaintRule::default()),
            Tool::Eraser => (0, Layer::Labels, self.rule()),
            _ => (self.class, Layer::Labels, self.rule()),
        };
        BrushParams { radius: self.settings.brush_radius, class, rule, layer }
    }

    /// Saves the current frame (Ctrl+S).
    pub fn save(&mut self) {
        let Some(wb) = self.workbench.as_mut() else { return };
        match wb.save_current() {
            Ok(path) => {
                self.status = format!("Saved {}", path.display());
                if self.error.as_deref().is_some_and(|e| e.starts_with("Save failed")) {
                    self.error = None;
                }
            }
            Err(e @ WorkbenchError::History(_)) => self.error = Some(format!("{e:#}")),
            Err(e) => self.error = Some(format!("Save failed, edits kept in memory: {e:#}")),
        }
        self.reload_review();
    }

    /// Carries out a command.
    pub fn apply(&mut self, command: Command) {
        match command {
            Command::Open => {
                if let Some(path) = rfd::FileDialog::new().set_title("Open dataset folder").pick_folder() {
                    self.request_open(path);
                }
            }
            Command::Save => self.save(),
            Command::Undo => {
                if let Some(s) = self.workbench.as_mut().and_then(Workbench::current_mut) {
                    self.status = if s.undo() { "Undone".into() } else { "Nothing to undo".into() };
                }
            }
            Command::Redo | Command::RedoAlt => {
                if let Some(s) = self.workbench.as_mut().and_then(Workbench::current_mut) {
                    self.status = if s.redo() { "Redone".into() } else { "Nothing to redo".into() };
                }
            }
            Command::PrevFrame | Command::PrevFrameArrow => self.step_frame(-1),
            Command::NextFrame | Command::NextFrameArrow => self.step_frame(1),
            Command::FirstFrame => self.step_frame(isize::MIN / 2),
            Command::LastFrame => self.step_frame(isize::MAX / 2),
            Command::Brush => self.tool = Tool::Brush,
            Command::Eraser => self.tool = Tool::Eraser,
            Command::Fill => self.tool = Tool::Fill,
            Command::Polygon => self.tool = Tool::Polygon,
            Command::BrushSmaller => self.settings.brush_radius = (self.settings.brush_radius / 1.25).max(0.5),
            Command::BrushLarger => self.settings.brush_radius = (self.settings.brush_radius * 1.25).min(400.0),
            Command::TogglePaintMode => {
                self.settings.paint_mode = match self.settings.paint_mode {
                    PaintMode::Overwrite => PaintMode::Preserve,
                    PaintMode::Preserve => PaintMode::Overwrite,
                }
            }
            Command::ToggleProtect => {
                let c = self.class as usize;
                self.protected[c] = !self.protected[c];
            }
            Command::Fit => self.fit_pending = true,
            Command::ActualSize => {
                self.view.zoom = 1.0;
                self.fitted_to = None;
            }
            Command::ToggleOutline => self.settings.outline_only = !self.settings.outline_only,
            Command::ToggleThermalSource => {
                self.settings.thermal_source = match self.settings.thermal_source {
                    ThermalSource::Agc8 => ThermalSource::Raw16,
                    ThermalSource::Raw16 => ThermalSource::Agc8,
                }
            }
            Command::FinishPolygon if self.learn.wand.is_some() => self.commit_wand(),
            Command::FinishPolygon => self.finish_polygon(),
            Command::CancelPolygon if self.learn.wand.is_some() => self.learn.wand = None,
            Command::CancelPolygon => self.polygon.clear(),
            Command::RemoveVertex => {
                self.polygon.pop();
            }
            Command::Help => self.show_help = !self.show_help,
            Command::Submit => {
                let action = if self
                    .review
                    .record
                    .as_ref()
                    .is_some_and(|r| r.state == crate::workflow::FrameState::NeedsRelabel)
                {
                    crate::workflow::Action::Resubmit
                } else {
                    crate::workflow::Action::Submit
                };
                self.do_action(action);
            }
            Command::Verify => self.do_action(crate::workflow::Action::Verify),
            Command::Reject => {
                let action =
                    if self.review.record.as_ref().is_some_and(|r| r.state == crate::workflow::FrameState::Verified) {
                        crate::workflow::Action::Reopen
                    } else {
                        crate::workflow::Action::Reject
                    };
                self.do_action(action);
            }
            Command::NextTask => self.next_task(),
            Command::IssueTool => self.tool = Tool::Issue,
            Command::ShowChanges => self.review.show_changes = !self.review.show_changes,
            Command::Dashboard => self.review.dashboard_open = !self.review.dashboard_open,
            Command::ModelReview => self.eval.open = !self.eval.open,
            Command::Statistics => self.eval.stats_open = !self.eval.stats_open,
            Command::SendBack => self.send_back_error_region(),
            Command::Scribble => self.tool = Tool::Scribble,
            Command::Wand => self.tool = Tool::Wand,
            Command::ToggleThermalRange => {
                self.learn.range.enabled = !self.learn.range.enabled;
                self.status = if self.learn.range.enabled {
                    "Painting only where thermal is in range (Learn panel sets it)".into()
                } else {
                    "Thermal range constraint off".into()
                };
            }
            Command::Train => {
                let has_scribbles = self
                    .workbench
                    .as_ref()
                    .and_then(Workbench::current)
                    .is_some_and(|s| s.scribbles().pixels().iter().any(|&v| v != crate::learn::NOT_ANNOTATED));
                if has_scribbles || self.settings.learn.include_reviewed {
                    self.request_training();
                } else {
                    self.status = "Paint scribbles first (S): background and each object class".into();
                }
            }
            Command::ToggleLive => self.settings.learn.live = !self.settings.learn.live,
            Command::AcceptPrediction => self.accept_prediction(),
        }
    }

    fn finish_polygon(&mut self) {
        if self.polygon.len() < 3 {
            self.status = "A polygon needs at least 3 vertices".into();
            return;
        }
        let vertices = std::mem::take(&mut self.polygon);
        let (class, rule) = (self.class, self.rule());
        if let Some(s) = self.workbench.as_mut().and_then(Workbench::current_mut) {
            s.polygon(&vertices, class, &rule);
        }
    }

    /// Handles keyboard shortcuts. Letter keys are ignored while a text field has focus.
    fn handle_keys(&mut self, ctx: &egui::Context) {
        let typing = ctx.egui_wants_keyboard_input();
        let mut fired = Vec::new();
        ctx.input_mut(|i| {
            for command in Command::in_match_order() {
                let Some(shortcut) = command.shortcut() else { continue };
                if typing && !shortcut.modifiers.command {
                    continue;
                }
                // Enter, Esc and Backspace belong to the polygon only while one is being drawn.
                let polygon_key =
                    matches!(command, Command::FinishPolygon | Command::CancelPolygon | Command::RemoveVertex);
                if polygon_key
                    && self.polygon.is_empty()
                    && (self.learn.wand.is_none() || command == Command::RemoveVertex)
                {
                    continue;
                }
                if i.consume_shortcut(&shortcut) {
                    fired.push(command);
                }
            }
            if !typing {
                for (id, key) in commands::DIGIT_KEYS.iter().enumerate() {
                    if i.consume_key(egui::Modifiers::NONE, *key) {
                        self.class = id as u8;
                    }
                }
            }
            self.hide_labels = !typing && i.key_down(Key::H);
        });
        if let Some(wb) = &self.workbench {
            let max = wb.dataset().classes().max_id();
            if self.class > max {
                self.status = format!("Class {} is not in this class set (0..={max})", self.class);
                self.class = max;
            }
        }
        for command in fired {
            self.apply(command);
        }
    }

    /// Per-frame logic before layout: keys, dropped folders, title, close requests.
    pub fn logic(&mut self, ctx: &egui::Context) {
        if self.pending.is_none() && self.user().is_some() {
            self.handle_keys(ctx);
        }
        self.ctx = Some(ctx.clone());
        self.review_logic(ctx);
        self.eval_logic();
        self.learn_logic();
        let dropped: Option<PathBuf> =
            ctx.input(|i| i.raw.dropped_files.iter().map(|f| f.path().to_owned()).find(|p| !p.as_os_str().is_empty()));
        if let Some(path) = dropped {
            let dir = if path.is_dir() { path } else { path.parent().map(Path::to_owned).unwrap_or(path) };
            self.request_open(dir);
        }
        if let Some(wb) = self.workbench.as_mut() {
            wb.autosave = self.settings.autosave;
        }
        let title = self.window_title();
        if title != self.title {
            ctx.send_viewport_cmd(egui::ViewportCommand::Title(title.clone()));
            self.title = title;
        }
        if ctx.input(|i| i.viewport().close_requested()) && !self.allow_close {
            self.on_close_requested(ctx);
        }
    }

    fn on_close_requested(&mut self, ctx: &egui::Context) {
        self.release_lease();
        let unsaved = self.workbench.as_ref().is_some_and(Workbench::has_unsaved);
        if unsaved && self.settings.autosave {
            let errors = self.workbench.as_mut().map(Workbench::save_all).unwrap_or_default();
            if !errors.is_empty() {
                ctx.send_viewport_cmd(egui::ViewportCommand::CancelClose);
                self.error = Some(format!("Not closing: saving failed: {}", errors.join("; ")));
                self.pending = Some(Pending::Quit);
                return;
            }
        } else if unsaved {
            ctx.send_viewport_cmd(egui::ViewportCommand::CancelClose);
            self.pending = Some(Pending::Quit);
            return;
        }
        self.save_settings();
    }

    /// Lays out the whole window.
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        self.menu_bar_ui(ui);
        self.status_bar_ui(ui);
        egui::Panel::left("frames").resizable(true).default_size(250.0).show(ui, |ui| self.frame_list_ui(ui));
        egui::Panel::right("tools").resizable(true).default_size(290.0).min_size(270.0).show(ui, |ui| {
            egui::ScrollArea::vertical().auto_shrink(false).show(ui, |ui| self.tools_ui(ui));
        });
        egui::CentralPanel::default().show(ui, |ui| self.panes_ui(ui));
        self.dialogs_ui(&ctx);
    }

    fn menu_bar_ui(&mut self, ui: &mut egui::Ui) {
        egui::Panel::top("menu").show(ui, |ui| {
            egui::MenuBar::new().ui(ui, |ui| {
                let mut fired = None;
                let mut item = |ui: &mut egui::Ui, c: Command| {
                    let button = egui::Button::new(c.text()).shortcut_text(c.shortcut_text());
                    if ui.add(button).on_hover_text(c.help()).clicked() {
                        fired = Some(c);
                    }
                };
                ui.menu_button("File", |ui| {
                    item(ui, Command::Open);
                    item(ui, Command::Save);
                });
                ui.menu_button("Edit", |ui| {
                    item(ui, Command::Undo);
                    item(ui, Command::Redo);
                });
                ui.menu_button("View", |ui| {
                    item(ui, Command::Fit);
                    item(ui, Command::ActualSize);
                    item(ui, Command::ToggleOutline);
                    item(ui, Command::ToggleThermalSource);
                });
                ui.menu_button("Frame", |ui| {
                    item(ui, Command::PrevFrame);
                    item(ui, Command::NextFrame);
                    item(ui, Command::FirstFrame);
                    item(ui, Command::LastFrame);
                });
                ui.menu_button("Review", |ui| {
                    item(ui, Command::NextTask);
                    item(ui, Command::Dashboard);
                    item(ui, Command::ModelReview);
                    item(ui, Command::Statistics);
                });
                ui.menu_button("Help", |ui| item(ui, Command::Help));
                if let Some(c) = fired {
                    self.apply(c);
                }
            });
        });
    }

    fn status_bar_ui(&mut self, ui: &mut egui::Ui) {
        egui::Panel::bottom("status").show(ui, |ui| {
            if let Some(err) = self.error.clone() {
                ui.horizontal(|ui| {
                    ui.colored_label(Color32::from_rgb(255, 120, 100), format!("Error: {err}"));
                    if ui.small_button("Dismiss").clicked() {
                        self.error = None;
                    }
                });
            }
            ui.horizontal(|ui| {
                ui.label(self.inspector_text());
                ui.separator();
                ui.label(format!("zoom {:.0}%", self.view.zoom * 100.0));
                ui.separator();
                ui.label(&self.status);
            });
        });
    }

    /// The pixel inspector line for the hovered pixel.
    pub fn inspector_text(&self) -> String {
        let (Some(wb), Some(p)) = (&self.workbench, self.hover_in_image) else { return "—".into() };
        let Some(s) = wb.current() else { return "—".into() };
        let d = s.data();
        let (x, y) = (p.x.floor() as i64, p.y.floor() as i64);
        if x < 0 || y < 0 || x >= d.width as i64 || y >= d.height as i64 {
            return "outside the frame".into();
        }
        let mut parts = vec![format!("x {x} y {y}")];
        if let Some(c) = d.rgb.as_ref().and_then(|i| i.get(x, y)) {
            parts.push(format!("RGB {} {} {}", c[0], c[1], c[2]));
        }
        if let Some(t) = d.thermal.as_ref().and_then(|i| i.get(x, y)) {
            parts.push(if t == 0 { "T8 hole".into() } else { format!("T8 {t}") });
        }
        if let Some(t) = d.thermal_raw.as_ref().and_then(|i| i.get(x, y)) {
            parts.push(if t == 0 { "raw hole".into() } else { format!("raw {t}") });
        }
        if let Some(v) = d.depth.as_ref().and_then(|i| i.get(x, y)) {
            parts.push(if v == 0 {
                "depth —".into()
            } else {
                format!("depth {:.2} m", v as f32 / DEPTH_UNITS_PER_METRE)
            });
        }
        if let Some(l) = s.labels().get(x, y) {
            parts.push(format!("label {l} {}", wb.dataset().classes().name_of(l)));
        }
        if let Some(p) = self.eval.current_prediction.as_ref().and_then(|p| p.get(x, y)) {
            parts.push(format!("prediction {p} {}", wb.dataset().classes().name_of(p)));
        }
        parts.join("  ")
    }

    fn frame_list_ui(&mut self, ui: &mut egui::Ui) {
        let Some(wb) = &self.workbench else {
            ui.label("No dataset");
            return;
        };
        ui.heading(wb.dataset().name());
        ui.label(format!("{}, {} frames", wb.dataset().format().name(), wb.dataset().frames().len()));
        let splits = wb.dataset().splits().to_vec();
        let warnings = wb.dataset().warnings().to_vec();
        ui.horizontal(|ui| {
            egui::ComboBox::new("split-filter", "split")
                .selected_text(self.filter_split.clone().unwrap_or_else(|| "all splits".into()))
                .show_ui(ui, |ui| {
                    ui.selectable_value(&mut self.filter_split, None, "all splits");
                    for s in splits {
                        ui.selectable_value(&mut self.filter_split, Some(s.clone()), s);
                    }
                });
            ui.add(egui::TextEdit::singleline(&mut self.filter_text).hint_text("filter names").desired_width(110.0));
        });
        self.review_filters_ui(ui);
        if !warnings.is_empty() {
            ui.collapsing(format!("{} warnings", warnings.len()), |ui| {
                egui::ScrollArea::vertical().id_salt("warnings").max_height(120.0).show(ui, |ui| {
                    for w in &warnings {
                        ui.label(w);
                    }
                });
            });
        }
        ui.separator();
        let visible = self.visible_frames();
        let Some(wb) = &self.workbench else { return };
        let current = wb.current_index();
        let mut clicked = None;
        let row_height = ui.text_style_height(&egui::TextStyle::Body) + 4.0;
        egui::ScrollArea::vertical().id_salt("frame-list").auto_shrink(false).show_rows(
            ui,
            row_height,
            visible.len(),
            |ui, range| {
                for &i in &visible[range] {
                    let f = &wb.dataset().frames()[i];
                    let dirty = if wb.is_frame_dirty(i) { "* " } else { "" };
                    let response = ui
                        .horizontal(|ui| {
                            // Green dot: a label file exists; grey: unlabelled (starts as background).
                            let (dot, _) = ui.allocate_exact_size(Vec2::splat(10.0), Sense::hover());
                            let color =
                                if f.labelled { Color32::from_rgb(90, 200, 90) } else { Color32::from_gray(90) };
                            ui.painter().circle_filled(dot.center(), 4.0, color);
                            ui.selectable_label(
                                current == Some(i),
                                format!("{dirty}{}  ({}){}{}", f.name, f.split, self.frame_tag(i), self.eval_tag(i)),
                            )
                        })
                        .inner;
                    if current == Some(i) && self.fit_pending {
                        response.scroll_to_me(None);
                    }
                    if response.clicked() {
                        clicked = Some(i);
                    }
                }
            },
        );
        if let Some(i) = clicked {
            self.navigate(i);
        }
    }

    fn tools_ui(&mut self, ui: &mut egui::Ui) {
        self.review_panel_ui(ui);
        ui.separator();
        let mut fired = Vec::new();
        ui.heading("Tool");
        ui.horizontal_wrapped(|ui| {
            for (tool, command) in [
                (Tool::Brush, Command::Brush),
                (Tool::Eraser, Command::Eraser),
                (Tool::Fill, Command::Fill),
                (Tool::Polygon, Command::Polygon),
                (Tool::Wand, Command::Wand),
                (Tool::Scribble, Command::Scribble),
            ] {
                let text = format!("{} ({})", command.text(), command.shortcut_text());
                if ui.selectable_label(self.tool == tool, text).on_hover_text(command.help()).clicked() {
                    fired.push(command);
                }
            }
        });
        ui.add(
            egui::Slider::new(&mut self.settings.brush_radius, 0.5..=200.0).logarithmic(true).text("radius px  [ ]"),
        );
        ui.horizontal(|ui| {
            ui.selectable_value(&mut self.settings.paint_mode, PaintMode::Overwrite, "Overwrite")
                .on_hover_text(Command::TogglePaintMode.help());
            ui.selectable_value(&mut self.settings.paint_mode, PaintMode::Preserve, "Preserve")
                .on_hover_text("Paint only over background; erasing still works (M)");
        });
        if self.tool == Tool::Polygon && !self.polygon.is_empty() {
            ui.horizontal(|ui| {
                ui.label(format!("{} vertices", self.polygon.len()));
                if ui.button("Fill (Enter)").clicked() {
                    fired.push(Command::FinishPolygon);
                }
                if ui.button("Cancel (Esc)").clicked() {
                    fired.push(Command::CancelPolygon);
                }
            });
        }
        self.assist_tools_ui(ui);
        ui.separator();
        ui.heading("Class");
        if let Some(wb) = &self.workbench {
            let classes = wb.dataset().classes().clone();
            for c in &classes.classes {
                ui.horizontal(|ui| {
                    let (rect, _) = ui.allocate_exact_size(Vec2::splat(14.0), Sense::hover());
                    ui.painter().rect_filled(rect, 2.0, Color32::from_rgb(c.color[0], c.color[1], c.color[2]));
                    ui.painter().rect_stroke(rect, 2.0, Stroke::new(1.0, Color32::GRAY), egui::StrokeKind::Inside);
                    let key = if c.id <= 9 { format!("{} ", c.id) } else { String::new() };
                    if ui.selectable_label(self.class == c.id, format!("{key}{}", c.name)).clicked() {
                        self.class = c.id;
                    }
                    let lock = &mut self.protected[c.id as usize];
                    ui.toggle_value(lock, "protect")
                        .on_hover_text(format!("Protect {}: never painted over or erased (L)", c.name));
                });
            }
        }
        ui.separator();
        self.learn_panel_ui(ui);
        ui.separator();
        ui.heading("Labels");
        ui.add(egui::Slider::new(&mut self.settings.label_opacity, 0.0..=1.0).text("opacity"));
        ui.checkbox(&mut self.settings.outline_only, "Outline only (O)");
        ui.label("Hold H to hide labels");
        ui.separator();
        ui.heading("Thermal");
        ui.horizontal(|ui| {
            ui.selectable_value(&mut self.settings.thermal_source, ThermalSource::Agc8, "8-bit AGC");
            ui.selectable_value(&mut self.settings.thermal_source, ThermalSource::Raw16, "raw 16-bit");
        });
        egui::ComboBox::from_label("palette").selected_text(self.settings.palette.label()).show_ui(ui, |ui| {
            for p in Palette::ALL {
                ui.selectable_value(&mut self.settings.palette, p, p.label());
            }
        });
        if self.settings.thermal_source == ThermalSource::Raw16 {
            ui.add(egui::Slider::new(&mut self.settings.stretch_low_pct, 0.0..=20.0).text("low %"));
            ui.add(egui::Slider::new(&mut self.settings.stretch_high_pct, 80.0..=100.0).text("high %"));
            ui.horizontal(|ui| {
                match self.raw_window {
                    Some(w) => ui.label(format!("window {}..{}", w.lo, w.hi)),
                    None => ui.label("percentile stretch"),
                };
                if self.raw_window.is_some() && ui.small_button("Reset").clicked() {
                    self.raw_window = None;
                }
            });
            ui.label("Right-drag in a thermal pane: window / level");
        }
        ui.checkbox(&mut self.settings.fill_holes, "Fill holes (display only)");
        ui.add(egui::Slider::new(&mut self.settings.thermal_blend, 0.0..=1.0).text("blend over RGB"));
        ui.separator();
        ui.heading("Panes");
        ui.horizontal(|ui| {
            for n in 1..=3 {
                ui.selectable_value(&mut self.settings.pane_count, n, format!("{n}"));
            }
        });
        ui.separator();
        ui.checkbox(&mut self.settings.autosave, "Autosave when leaving a frame");
        ui.horizontal(|ui| {
            for c in [Command::Save, Command::Undo, Command::Redo] {
                if ui.button(c.text()).on_hover_text(format!("{} ({})", c.help(), c.shortcut_text())).clicked() {
                    fired.push(c);
                }
            }
        });
        for c in fired {
            self.apply(c);
        }
    }

    fn thermal_key(&self) -> ThermalKey {
        ThermalKey {
            palette: self.settings.palette,
            source: self.settings.thermal_source,
            window: self.raw_window.or_else(|| self.percentile_window()),
            fill_holes: self.settings.fill_holes,
        }
    }

    /// The percentile window of the current frame's raw thermal, computed once per frame and
    /// percentile pair (a 64 Ki-bin histogram is too much work to repeat every repaint).
    fn percentile_window(&self) -> Option<Window16> {
        if self.settings.thermal_source != ThermalSource::Raw16 {
            return None;
        }
        let session = self.workbench.as_ref()?.current()?;
        let raw = session.data().thermal_raw.as_ref()?;
        let key = (session.index(), self.settings.stretch_low_pct.to_bits(), self.settings.stretch_high_pct.to_bits());
        let mut cache = self.stretch_cache.borrow_mut();
        if let Some((k, w)) = *cache
            && k == key
        {
            return w;
        }
        let w = crate::thermal::percentile_window(raw, self.settings.stretch_low_pct, self.settings.stretch_high_pct);
        *cache = Some((key, w));
        w
    }

    /// Brings the display layers up to date with the current frame and settings.
    fn refresh_layers(&mut self, ctx: &egui::Context) {
        let thermal_key = self.thermal_key();
        let overlay_style = OverlayStyle {
            opacity: self.settings.label_opacity,
            outline_only: self.settings.outline_only,
            hidden: self.hide_labels,
        };
        let blend = self.settings.thermal_blend;
        let Some(wb) = self.workbench.as_mut() else {
            self.layers = None;
            return;
        };
        let classes = wb.dataset().classes().clone();
        let Some(session) = wb.current_mut() else {
            self.layers = None;
            return;
        };
        let index = session.index();
        let changed = session.take_changed();
        if self.layers.as_ref().is_none_or(|(i, _)| *i != index) {
            self.layers = Some((index, Layers::new(session.data())));
        }
        if let Some((_, layers)) = self.layers.as_mut() {
            layers.update(ctx, session.data(), session.labels(), &classes, thermal_key, overlay_style, blend, changed);
        }
    }

    fn panes_ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        self.refresh_layers(&ctx);
        let Some(wb) = &self.workbench else {
            ui.centered_and_justified(|ui| {
                ui.label("Open a dataset: File → Open dataset… (Ctrl+O), or drop a folder here")
            });
            return;
        };
        if let Some(err) = wb.current_error() {
            let err = err.to_owned();
            ui.centered_and_justified(|ui| {
                ui.colored_label(Color32::from_rgb(255, 120, 100), format!("This frame cannot be shown:\n{err}"))
            });
            return;
        }
        let Some((_, layers)) = &self.layers else {
            ui.centered_and_justified(|ui| ui.label("No frame"));
            return;
        };
        let image_size = layers.size();
        let n = self.settings.pane_count.clamp(1, 3);
        let full = ui.available_rect_before_wrap();
        let gap = 6.0;
        let header = 24.0;
        let pane_w = (full.width() - gap * (n as f32 - 1.0)) / n as f32;
        let mut pane_rects = Vec::new();
        for i in 0..n {
            let x0 = full.left() + i as f32 * (pane_w + gap);
            let header_rect = Rect::from_min_size(Pos2::new(x0, full.top()), Vec2::new(pane_w, header));
            let rect = Rect::from_min_max(Pos2::new(x0, full.top() + header), Pos2::new(x0 + pane_w, full.bottom()));
            let mut content = self.settings.panes[i];
            ui.scope_builder(egui::UiBuilder::new().max_rect(header_rect), |ui| {
                egui::ComboBox::new(("pane", i), format!("pane {}", i + 1)).selected_text(content.label()).show_ui(
                    ui,
                    |ui| {
                        for c in PaneContent::ALL {
                            ui.selectable_value(&mut content, c, c.label());
                        }
                    },
                );
            });
            self.settings.panes[i] = content;
            pane_rects.push((rect, content));
        }
        if let Some((r, _)) = pane_rects.first()
            && (self.fit_pending || self.fitted_to.is_some_and(|size| size != r.size()))
        {
            self.view = ViewTransform::fit(r.size(), image_size);
            self.fit_pending = false;
            self.fitted_to = Some(r.size());
        }
        let mut hover = None;
        for (i, &(rect, content)) in pane_rects.iter().enumerate() {
            let response = ui.interact(rect, ui.scope_id().with(("pane-area", i)), Sense::click_and_drag());
            let response = response.on_hover_cursor(egui::CursorIcon::Crosshair);
            response.widget_info(|| {
                egui::WidgetInfo::labeled(egui::Role::Canvas, true, format!("{} pane", content.label()))
            });
            if let Some(pos) = response.hover_pos() {
                hover = Some(self.view.image_from_screen(rect, pos));
            }
            self.pane_input(ui, &response, i, rect, content);
        }
        if hover.is_some() || self.pointer.painting.is_none() {
            self.hover_in_image = hover;
        }
        self.refresh_changes(&ctx);
        self.refresh_eval_overlay(&ctx);
        self.refresh_learn_textures(&ctx);
        self.refresh_wand_texture(&ctx);
        for &(rect, content) in &pane_rects {
            self.paint_pane(ui, rect, content);
        }
    }

    fn pane_input(&mut self, ui: &egui::Ui, response: &egui::Response, pane: usize, rect: Rect, content: PaneContent) {
        let (pressed, down, released, latest, scroll, space, middle_down, secondary_pressed, secondary_down, double) =
            ui.input(|i| {
                (
                    i.pointer.primary_pressed(),
                    i.pointer.primary_down(),
                    i.pointer.primary_released(),
                    i.pointer.latest_pos(),
                    i.smooth_scroll_delta.y,
                    i.key_down(Key::Space),
                    i.pointer.middle_down(),
                    i.pointer.secondary_pressed(),
                    i.pointer.secondary_down(),
                    i.pointer.button_double_clicked(egui::PointerButton::Primary),
                )
            });
        let hovered = response.hovered() || response.is_pointer_button_down_on();
        // Zoom around the cursor.
        if response.hovered()
            && scroll != 0.0
            && let Some(pos) = latest
        {
            self.view.zoom_around(rect, pos, (scroll * 0.004).exp());
            self.fitted_to = None;
        }
        // Pan: middle drag, or Space + primary drag.
        if response.dragged_by(egui::PointerButton::Middle)
            || (space && response.dragged_by(egui::PointerButton::Primary))
        {
            self.view.pan(response.drag_delta());
            self.fitted_to = None;
            self.pointer.panning = true;
            return;
        }
        if !middle_down && !down {
            self.pointer.panning = false;
        }
        // Window / level on thermal panes showing raw data.
        let thermal_pane =
            matches!(content, PaneContent::Thermal | PaneContent::LabelsOverThermal | PaneContent::ThermalOverRgb);
        if thermal_pane && self.settings.thermal_source == ThermalSource::Raw16 {
            if secondary_pressed
                && response.hovered()
                && let (Some(pos), Some(w)) = (latest, self.raw_window.or_else(|| self.percentile_window()))
            {
                self.pointer.windowing = Some((pos, w));
            }
            if let (Some((origin, start)), Some(pos)) = (self.pointer.windowing, latest) {
                if secondary_down {
                    let d = pos - origin;
                    let width = (start.width() * (d.x * 0.01).exp()).max(2.0);
                    let level = start.level() - d.y * start.width() / rect.height().max(1.0);
                    self.raw_window = Some(Window16::from_level_width(level, width));
                } else {
                    self.pointer.windowing = None;
                }
            }
        }
        if space || self.pointer.panning {
            return;
        }
        let view = self.view;
        let to_image = move |p: Pos2| {
            let v = view.image_from_screen(rect, p);
            (v.x, v.y)
        };
        if self.learn.range.picking.is_some() {
            if response.clicked()
                && let Some(pos) = response.interact_pointer_pos()
            {
                self.pick_range(to_image(pos));
            }
            return;
        }
        if self.tool != Tool::Issue && !self.can_edit() {
            if pressed && hovered {
                self.status = "Read-only: this frame is locked by someone else".into();
            }
            return;
        }
        match self.tool {
            Tool::Issue => {
                let view = self.view;
                self.issue_tool_input(response, move |p| {
                    let v = view.image_from_screen(rect, p);
                    (v.x, v.y)
                });
            }
            Tool::Wand => {
                let view = self.view;
                self.wand_input(response, move |p| {
                    let v = view.image_from_screen(rect, p);
                    (v.x, v.y)
                });
            }
            Tool::Brush | Tool::Eraser | Tool::Scribble => {
                let shift = ui.input(|i| i.modifiers.shift);
                let brush = self.brush(shift);
                let live_scribble = self.tool == Tool::Scribble && self.settings.learn.live;
                let Some(session) = self.workbench.as_mut().and_then(Workbench::current_mut) else { return };
                // A stroke belongs to the pane it started in; only that pane's transform maps it.
                if pressed
                    && hovered
                    && let Some(pos) = ui.input(|i| i.pointer.press_origin())
                {
                    session.begin_stroke(to_image(pos), &brush);
                    self.pointer.painting = Some(pane);
                } else if self.pointer.painting == Some(pane) {
                    if let Some(pos) = latest {
                        session.continue_stroke(to_image(pos), &brush);
                    }
                    if released || !down {
                        let changed = session.end_stroke();
                        self.pointer.painting = None;
                        if changed && live_scribble {
                            self.request_training();
                        }
                    }
                }
            }
            Tool::Fill => {
                if response.clicked()
                    && let Some(pos) = response.interact_pointer_pos()
                {
                    let (x, y) = to_image(pos);
                    let (class, rule) = (self.class, self.rule());
                    if let Some(session) = self.workbench.as_mut().and_then(Workbench::current_mut)
                        && x >= 0.0
                        && y >= 0.0
                        && !session.fill((x as u32, y as u32), class, &rule)
                    {
                        self.status = "Fill changed nothing (same class, protected, or Preserve mode)".into();
                    }
                }
            }
            Tool::Polygon => {
                if double && response.hovered() {
                    self.finish_polygon();
                } else if response.clicked()
                    && let Some(pos) = response.interact_pointer_pos()
                {
                    self.polygon.push(to_image(pos));
                }
            }
        }
    }

    fn paint_pane(&self, ui: &egui::Ui, rect: Rect, content: PaneContent) {
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 0.0, Color32::from_gray(18));
        let Some((_, layers)) = &self.layers else { return };
        let size = layers.size();
        let min = self.view.screen_from_image(rect, Vec2::ZERO);
        let max = self.view.screen_from_image(rect, size);
        let uv = Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
        if let Some(tex) = layers.texture(content) {
            painter.image(tex.id(), Rect::from_min_max(min, max), uv, Color32::WHITE);
        }
        let drew_prediction = self.paint_learn_layers(&painter, Rect::from_min_max(min, max), content);
        if drew_prediction {
        } else if let Some(tex) = self.eval_texture(content) {
            painter.image(tex.id(), Rect::from_min_max(min, max), uv, Color32::WHITE);
        } else if matches!(
            content,
            PaneContent::PredictionOverRgb | PaneContent::Errors | PaneContent::Disagreement | PaneContent::Uncertainty
        ) {
            let why = match content {
                PaneContent::Disagreement => "Choose prediction sets A and B (Model review, F3)",
                PaneContent::Uncertainty => "No uncertainty yet: scribble (S), train (U)",
                _ => "No prediction: scribble (S), train (U), or F3",
            };
            painter.text(
                rect.center_top() + Vec2::new(0.0, 16.0),
                egui::Align2::CENTER_TOP,
                why,
                egui::FontId::proportional(14.0),
                Color32::LIGHT_GRAY,
            );
        }
        painter.rect_stroke(
            Rect::from_min_max(min, max),
            0.0,
            Stroke::new(1.0, Color32::from_gray(70)),
            egui::StrokeKind::Outside,
        );
        self.paint_issue_markers(&painter, rect);
        // Polygon in progress, in every pane.
        if !self.polygon.is_empty() {
            let pts: Vec<Pos2> =
                self.polygon.iter().map(|&(x, y)| self.view.screen_from_image(rect, Vec2::new(x, y))).collect();
            let stroke = Stroke::new(1.5, Color32::YELLOW);
            for w in pts.windows(2) {
                painter.line_segment([w[0], w[1]], stroke);
            }
            if let (Some(&last), Some(hover)) = (pts.last(), self.hover_in_image) {
                painter.line_segment(
                    [last, self.view.screen_from_image(rect, hover)],
                    Stroke::new(1.0, Color32::from_rgba_unmultiplied(255, 255, 0, 120)),
                );
            }
            for p in pts {
                painter.circle_filled(p, 3.0, Color32::YELLOW);
            }
        }
        // Linked cursor and brush outline, in every pane.
        if let Some(p) = self.hover_in_image {
            let c = self.view.screen_from_image(rect, p);
            if rect.contains(c) {
                let cross = Stroke::new(1.0, Color32::from_rgba_unmultiplied(0, 255, 255, 200));
                painter.line_segment([Pos2::new(c.x - 10.0, c.y), Pos2::new(c.x - 3.0, c.y)], cross);
                painter.line_segment([Pos2::new(c.x + 3.0, c.y), Pos2::new(c.x + 10.0, c.y)], cross);
                painter.line_segment([Pos2::new(c.x, c.y - 10.0), Pos2::new(c.x, c.y - 3.0)], cross);
                painter.line_segment([Pos2::new(c.x, c.y + 3.0), Pos2::new(c.x, c.y + 10.0)], cross);
                if matches!(self.tool, Tool::Brush | Tool::Eraser | Tool::Scribble) {
                    let r = self.settings.brush_radius * self.view.zoom;
                    painter.circle_stroke(c, r, Stroke::new(2.5, Color32::from_black_alpha(160)));
                    painter.circle_stroke(
                        c,
                        r,
                        Stroke::new(1.0, if self.tool == Tool::Eraser { Color32::LIGHT_RED } else { Color32::WHITE }),
                    );
                }
            }
        }
    }

    fn dialogs_ui(&mut self, ctx: &egui::Context) {
        self.user_prompt_ui(ctx);
        self.dashboard_ui(ctx);
        self.eval_window_ui(ctx);
        self.stats_window_ui(ctx);
        if self.show_help {
            let mut open = true;
            egui::Window::new("Hotkeys").open(&mut open).resizable(false).show(ctx, |ui| {
                egui::Grid::new("hotkeys").striped(true).show(ui, |ui| {
                    for c in Command::ALL {
                        ui.label(c.shortcut_text());
                        ui.label(c.help());
                        ui.end_row();
                    }
                    ui.label("0 … 9");
                    ui.label("Select class by id");
                    ui.end_row();
                    for (k, what) in commands::HELD_KEYS {
                        ui.label(k);
                        ui.label(what);
                        ui.end_row();
                    }
                });
            });
            self.show_help = open;
        }
        let Some(pending) = self.pending.clone() else { return };
        let frame_name = self
            .workbench
            .as_ref()
            .and_then(|w| w.current_index().and_then(|i| w.dataset().frames().get(i)).map(|f| f.name.clone()))
            .unwrap_or_default();
        let mut choice = None;
        egui::Modal::new(egui::Id::unique("unsaved")).show(ctx, |ui| {
            ui.heading("Unsaved changes");
            match &pending {
                Pending::Quit => ui.label("Some frames have unsaved label edits."),
                _ => ui.label(format!("Frame {frame_name} has unsaved label edits.")),
            };
            ui.horizontal(|ui| {
                if ui.button("Save").clicked() {
                    choice = Some("save");
                }
                if !matches!(pending, Pending::Quit)
                    && ui
                        .button("Keep in memory")
                        .on_hover_text("Keep the edits without saving; the frame stays marked *")
                        .clicked()
                {
                    choice = Some("keep");
                }
                if ui.button("Discard").clicked() {
                    choice = Some("discard");
                }
                if ui.button("Cancel").clicked() {
                    choice = Some("cancel");
                }
            });
        });
        let Some(choice) = choice else { return };
        self.pending = None;
        if choice == "cancel" {
            return;
        }
        self.resolve_pending(ctx, pending, choice);
    }

    /// Carries out the user's answer to the unsaved-changes dialog.
    fn resolve_pending(&mut self, ctx: &egui::Context, pending: Pending, choice: &str) {
        let Some(wb) = self.workbench.as_mut() else { return };
        if let Pending::Quit = pending {
            let errors = if choice == "save" { wb.save_all() } else { Vec::new() };
            if errors.is_empty() {
                self.allow_close = true;
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            } else {
                self.error = Some(format!("Saving failed: {}", errors.join("; ")));
            }
            return;
        }
        let outcome = match choice {
            "discard" => {
                wb.discard_current();
                self.layers = None;
                LeaveOutcome::Clean
            }
            c => wb.leave_current(c == "save"),
        };
        let save_failed = choice == "save" && matches!(outcome, LeaveOutcome::KeptInMemory(_));
        match pending {
            Pending::Navigate(index) => {
                if let Err(e) = wb.go_to(index) {
                    self.error = Some(format!("{e:#}"));
                }
                self.after_leave(outcome);
            }
            Pending::OpenDataset(path) => {
                if save_failed {
                    self.after_leave(outcome);
                } else {
                    self.open_dataset_now(&path, None);
                }
            }
            Pending::Quit => {}
        }
    }
}

impl eframe::App for WorkbenchApp {
    fn logic(&mut self, ctx: &egui::Context, _frame: &mut eframe::Frame) {
        WorkbenchApp::logic(self, ctx);
    }

    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        WorkbenchApp::ui(self, ui);
    }

    fn on_exit(&mut self, _gl: Option<&eframe::glow::Context>) {
        self.release_lease();
        self.save_settings();
    }
}

/// Opens the window.
pub fn run(dataset: Option<PathBuf>, frame: Option<String>, user: Option<String>) -> anyhow::Result<()> {
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([1600.0, 900.0])
            .with_title("rgbt-label")
            .with_drag_and_drop(true),
        renderer: eframe::Renderer::Glow,
        ..Default::default()
    };
    let settings_path = Settings::default_path();
    eframe::run_native(
        "rgbt-label",
        options,
        Box::new(move |_cc| Ok(Box::new(WorkbenchApp::new(settings_path, dataset, frame, user)))),
    )
    .map_err(|e| anyhow::anyhow!("cannot open the window: {e}"))
}
