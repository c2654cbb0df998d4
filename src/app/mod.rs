//! The egui desktop app: a thin layer over [`crate::edit::workbench::Workbench`] and the other core
//! layers. [`WorkbenchApp`] holds view and tool state only; each panel or window is a type with its
//! own state whose `ui` reads what it shows and returns intents ([`Command`]s, panel intents, dialog
//! answers), which the app turns into core calls. `logic()` runs first each frame (keys, jobs,
//! title, close requests), then `ui()` lays out the window.

pub mod align;
pub mod calibration;
pub mod camera_settings;
mod canvas;
pub mod commands;
pub mod dialogs;
mod errors;
pub mod file_dialog;
pub mod frame_list;
mod frames;
pub mod interchange;
pub mod learn;
mod menus;
pub mod model_review;
pub mod review;
pub mod segment;
pub mod settings;
mod tools_panel;
pub mod train;
pub mod view;
pub mod widget_map;
mod widgets;
mod windows;

use std::path::{Path, PathBuf};

use egui::{Key, Vec2};

use canvas::{PointerState, StretchKey};
pub use commands::Command;
pub use dialogs::UnsavedChoice;
use frame_list::FrameList;
use frames::Pending;
use settings::{Settings, ThermalSource};
use view::{Layers, ViewTransform};

use crate::edit::paint::{PaintMode, PaintRule};
use crate::edit::session::{BrushParams, Layer};
use crate::edit::workbench::Workbench;
use crate::render::thermal::Window16;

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
    /// Promptable segmentation: clicks and boxes through a SAM-family model.
    Segment,
}

/// The application state.
pub struct WorkbenchApp {
    settings: Settings,
    settings_path: PathBuf,
    workbench: Option<Workbench>,
    /// The open dataset's registration outputs as last seen ([`align::batch::outputs_stamp`]), to
    /// see what a `register-dataset` run beside the GUI wrote.
    watched_outputs: Option<std::time::SystemTime>,
    /// When the outputs were last looked at.
    watched_at: Option<std::time::Instant>,
    /// The dataset they were looked at for.
    watched_root: Option<PathBuf>,
    /// Message for the status bar (last action, or an error).
    status: String,
    error: Option<errors::ErrorLine>,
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
    /// The frame size the view was last fitted to: a frame of another size is fitted again.
    fitted_image: Option<Vec2>,
    layers: Option<(usize, Layers)>,
    hover_in_image: Option<Vec2>,
    pointer: PointerState,
    raw_window: Option<Window16>,
    frame_list: FrameList,
    pending: Option<Pending>,
    show_help: bool,
    /// The tool window that has the user's attention (Esc closes it).
    focused_window: Option<&'static str>,
    /// Whether the window has been fitted to its screen (once, when the screen's size is known);
    /// `None` when it started at a remembered size, `Some(false)` on a first start, until then.
    fitted_to_screen: Option<bool>,
    title: String,
    hide_labels: bool,
    allow_close: bool,
    stretch_cache: std::cell::RefCell<Option<(StretchKey, Option<Window16>)>>,
    review: review::ReviewState,
    user_prompt: dialogs::UserPrompt,
    /// The file or folder being asked for.
    path_dialog: Option<file_dialog::PathDialog>,
    /// Widget positions for scripts driving the window (`RGBT_LABEL_WIDGET_MAP`).
    widget_map: widget_map::WidgetMap,
    eval: model_review::ModelReviewState,
    learn: learn::LearnState,
    segment: segment::SegmentState,
    align: align::AlignState,
    /// The Calibration window.
    pub calibration: calibration::CalibrationWindow,
    /// The Thermal camera window.
    pub camera_window: camera_settings::CameraWindow,
    /// The Export and Import windows.
    pub interchange: interchange::InterchangeWindow,
    /// The Train network window.
    train: train::TrainWindow,
    /// The egui context, for background jobs to request a repaint when they finish.
    ctx: Option<egui::Context>,
    /// How long the last open took: listing the dataset, decoding the first frame.
    open_timing: Option<(std::time::Duration, std::time::Duration)>,
    /// The start-up timing line is printed (once, when the first frame is on screen).
    startup_reported: bool,
}

/// When [`run`] started: the start-up timing line measures from here.
static STARTED: std::sync::OnceLock<std::time::Instant> = std::sync::OnceLock::new();

impl WorkbenchApp {
    /// Creates the app, opening `dataset` (or the last one, or the bundled sample) at `frame`.
    pub fn new(settings_path: PathBuf, dataset: Option<PathBuf>, frame: Option<String>, user: Option<String>) -> Self {
        let (settings, settings_error) = match Settings::load(&settings_path) {
            Ok(s) => (s, None),
            Err(e) => (Settings::default(), Some(format!("{e:#}; using defaults"))),
        };
        let first_start = settings.window_size.is_none();
        // `--dji-sdk` on the command line wins over the setting for this run.
        if crate::thermal::dirp::chosen().is_none() {
            crate::thermal::dirp::choose(settings.dji_sdk.clone());
        }
        let mut app = Self {
            fitted_to_screen: first_start.then_some(false),
            settings,
            settings_path,
            workbench: None,
            status: String::new(),
            error: settings_error.map(errors::ErrorLine::new),
            tool: Tool::Brush,
            class: 1,
            protected: [false; 256],
            polygon: Vec::new(),
            view: ViewTransform::default(),
            fit_pending: true,
            fitted_to: None,
            fitted_image: None,
            layers: None,
            hover_in_image: None,
            pointer: PointerState::default(),
            raw_window: None,
            frame_list: FrameList::default(),
            pending: None,
            show_help: false,
            focused_window: None,
            title: String::new(),
            hide_labels: false,
            allow_close: false,
            stretch_cache: std::cell::RefCell::new(None),
            review: review::ReviewState::default(),
            user_prompt: dialogs::UserPrompt::default(),
            path_dialog: None,
            watched_outputs: None,
            watched_at: None,
            watched_root: None,
            widget_map: widget_map::WidgetMap::from_env(),
            eval: model_review::ModelReviewState::default(),
            learn: learn::LearnState::default(),
            segment: segment::SegmentState::default(),
            align: align::AlignState::default(),
            calibration: calibration::CalibrationWindow::default(),
            camera_window: camera_settings::CameraWindow::default(),
            interchange: interchange::InterchangeWindow::default(),
            train: train::TrainWindow::default(),
            ctx: None,
            open_timing: None,
            startup_reported: false,
        };
        if let Some(user) = user.filter(|u| !u.trim().is_empty()) {
            app.settings.user_name = Some(user);
        }
        app.calibration = calibration::CalibrationWindow::from_settings(&app.settings.calibration);
        let from_args = dataset.is_some();
        let target = dataset
            .or_else(|| app.settings.last_dataset.clone().filter(|p| p.is_dir()))
            .or_else(crate::dataset::synth::sample_dataset);
        if let Some(path) = target {
            let frame = frame.or_else(|| if from_args { None } else { app.settings.last_frame.clone() });
            app.open_dataset_now(&path, frame.as_deref());
        } else {
            app.status = "No dataset open: use File > Open dataset… or drop a folder here".into();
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

    /// Selects a class (as its digit key does).
    pub fn select_class(&mut self, class: u8) {
        self.class = class;
    }

    /// Protects or unprotects a class (as the panel's toggle does).
    pub fn set_protected(&mut self, class: u8, protected: bool) {
        self.protected[class as usize] = protected;
    }

    /// Status bar text.
    pub fn status(&self) -> &str {
        &self.status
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
        self.settings.calibration = self.calibration.settings();
        if let Some(wb) = &self.workbench {
            self.settings.last_dataset = Some(wb.dataset().root().to_owned());
            self.settings.last_frame =
                wb.current_index().and_then(|i| wb.dataset().frames().get(i)).map(|f| f.name.clone());
        }
        if let Err(e) = self.settings.save(&self.settings_path) {
            self.set_error(format!("{e:#}"));
        }
    }

    /// Frames shown in the list after its filters, in model review's order, as dataset indices.
    pub fn visible_frames(&self) -> Vec<usize> {
        let Some(wb) = &self.workbench else { return Vec::new() };
        let status = |i: usize| self.review.statuses.get(i).and_then(Option::as_ref);
        let matcher = self.frame_list.matcher();
        let mut frames: Vec<usize> =
            (0..wb.dataset().frames().len()).filter(|&i| matcher.matches(wb.dataset(), i, status(i))).collect();
        self.eval_order(&mut frames);
        self.align_order(&mut frames);
        frames
    }

    fn rule(&mut self) -> PaintRule {
        PaintRule { mode: self.settings.paint_mode, protected: self.protected, mask: self.thermal_range_mask() }
    }

    fn brush(&mut self, erase_scribbles: bool) -> BrushParams {
        let (class, layer, rule) = match self.tool {
            Tool::Scribble if erase_scribbles => {
                (crate::predict::forest::NOT_ANNOTATED, Layer::Scribbles, PaintRule::default())
            }
            // Scribbles are training data, not labels: label protection and modes do not apply.
            Tool::Scribble => (self.class, Layer::Scribbles, PaintRule::default()),
            Tool::Eraser => (0, Layer::Labels, self.rule()),
            _ => (self.class, Layer::Labels, self.rule()),
        };
        BrushParams { radius: self.settings.brush_radius, class, rule, layer }
    }

    /// Carries out a command.
    pub fn apply(&mut self, command: Command) {
        match command {
            Command::Open => self.ask_path(file_dialog::PathPurpose::OpenDataset),
            Command::Save => self.save(),
            Command::Quit => self.quit(),
            Command::Undo => {
                if let Some(s) = self.workbench.as_mut().and_then(Workbench::current_mut) {
                    self.status = if s.undo() { "Undone".into() } else { "Nothing to undo".into() };
                }
            }
            Command::Redo => {
                if let Some(s) = self.workbench.as_mut().and_then(Workbench::current_mut) {
                    self.status = if s.redo() { "Redone".into() } else { "Nothing to redo".into() };
                }
            }
            Command::PrevFrame => self.step_frame(-1),
            Command::NextFrame => self.step_frame(1),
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
                    ThermalSource::Raw16 if self.current_has_celsius() => ThermalSource::Celsius,
                    ThermalSource::Raw16 | ThermalSource::Celsius => ThermalSource::Agc8,
                }
            }
            Command::FinishPolygon if self.learn.wand.is_some() => self.commit_wand(),
            Command::FinishPolygon if self.segment.has_prompt() => self.commit_segment(),
            Command::FinishPolygon => self.finish_polygon(),
            Command::CancelPolygon if self.close_focused_window() => {}
            Command::CancelPolygon if self.learn.wand.is_some() => self.learn.wand = None,
            Command::CancelPolygon if self.segment.has_prompt() => self.drop_segment_prompt(),
            Command::CancelPolygon => self.polygon.clear(),
            Command::RemoveVertex => {
                self.polygon.pop();
            }
            Command::Help => self.toggle_window("Hotkeys"),
            Command::Submit => self.do_action(self.with_action_context(|c| c.submit_action())),
            Command::Verify => self.do_action(crate::workflow::Action::Verify),
            Command::Reject => self.do_action(self.with_action_context(|c| c.send_back_action())),
            Command::NextTask => self.next_task(),
            Command::IssueTool => self.tool = Tool::Issue,
            Command::ShowChanges => self.review.show_changes = !self.review.show_changes,
            Command::Dashboard => self.toggle_window("Progress"),
            Command::ModelReview => {
                self.toggle_window("Model review");
                if self.eval.open {
                    // Sets written by the CLI while the window was closed show up.
                    let n = self.rescan_prediction_sets();
                    if n > 0 {
                        self.status = format!("Model review: {n} prediction set(s) new or updated on disk");
                    }
                }
            }
            Command::Statistics => self.toggle_window("Statistics"),
            Command::Calibration => self.toggle_window("Calibrate rig"),
            Command::TrainNetwork => self.toggle_window("Train network"),
            Command::ThermalCamera => self.toggle_window("Thermal camera"),
            Command::ExportLabels => self.toggle_window("Export labels"),
            Command::ImportLabels => self.toggle_window("Import labels"),
            Command::SendBack => self.send_back_error_region(),
            Command::Scribble => self.tool = Tool::Scribble,
            Command::Wand => self.tool = Tool::Wand,
            Command::Segment => self.select_segment_tool(),
            Command::ToggleThermalRange => {
                self.learn.range.enabled = !self.learn.range.enabled;
                self.status = if self.learn.range.enabled {
                    "Painting only where thermal is in range (Learn panel sets it)".into()
                } else {
                    "Thermal range constraint off".into()
                };
            }
            Command::Train => {
                let has_scribbles =
                    self.workbench.as_ref().and_then(Workbench::current).is_some_and(|s| s.has_scribbles());
                if has_scribbles || self.settings.learn.include_reviewed {
                    self.request_training();
                    self.learn.choose_features_afresh();
                } else {
                    self.status = "Paint scribbles first (S): background and each object class".into();
                }
            }
            Command::ToggleLive => self.settings.learn.live = !self.settings.learn.live,
            Command::AcceptPrediction => self.accept_prediction(),
            Command::CycleLayout => {
                self.settings.layout = self.settings.layout.next();
                self.status = format!("Layout: {} (Y cycles, View menu lists them)", self.settings.layout.label());
            }
            Command::BlinkAlignment => {
                self.align.blink = !self.align.blink;
                if !self.settings.visible_panes().contains(&settings::PaneContent::AlignmentCheck) {
                    self.status = "Blink shows in the Alignment check pane: choose it in a pane's menu".into();
                }
            }
            Command::SwitchUser => {
                self.settings.side_panels_hidden = false;
                self.review.panel.focus_name = true;
                self.status = "Type the new user name in the Review panel, then Enter".into();
            }
            Command::TogglePanels => {
                self.settings.side_panels_hidden = !self.settings.side_panels_hidden;
                if self.settings.side_panels_hidden {
                    self.status = format!("Side panels hidden: {} shows them", Command::TogglePanels.shortcuts_text());
                }
            }
        }
    }

    /// Asks for a path (the app's own dialog, with the native one a button away); the answer is
    /// carried out by [`WorkbenchApp::path_chosen`].
    pub fn ask_path(&mut self, purpose: file_dialog::PathPurpose) {
        let start = self
            .settings
            .recent_folders
            .first()
            .cloned()
            .or_else(|| self.workbench.as_ref().and_then(|w| w.dataset().root().parent().map(Path::to_owned)));
        self.path_dialog = Some(file_dialog::PathDialog::new(purpose, start.as_deref()));
    }

    /// Opens the path dialog for `purpose` in `start` (else where [`Self::ask_path`] starts).
    pub fn ask_path_in(&mut self, purpose: file_dialog::PathPurpose, start: Option<PathBuf>) {
        match start {
            Some(start) => self.path_dialog = Some(file_dialog::PathDialog::new(purpose, Some(&start))),
            None => self.ask_path(purpose),
        }
    }

    /// The open path dialog, if any (tests type into it).
    pub fn path_dialog_mut(&mut self) -> Option<&mut file_dialog::PathDialog> {
        self.path_dialog.as_mut()
    }

    /// Carries out a path chosen for `purpose` and remembers its folder.
    pub fn path_chosen(&mut self, purpose: file_dialog::PathPurpose, path: PathBuf) {
        use file_dialog::PathPurpose as P;
        let folder = if path.is_dir() { Some(path.clone()) } else { path.parent().map(Path::to_owned) };
        if let Some(folder) = folder.filter(|f| !f.as_os_str().is_empty()) {
            file_dialog::remember(&mut self.settings.recent_folders, &folder);
        }
        match purpose {
            P::OpenDataset => self.request_open(path),
            P::PredictionFolder { as_b } => self.load_prediction_folder(&path, as_b),
            P::NetworkWeights(architecture) => self.load_network_from(architecture, path),
            P::SaveModel => self.save_model_to(path),
            P::LoadModel => self.load_model_from(path),
            P::CalibrationFolder => {
                self.calibration.folder = path.display().to_string();
                self.calibration.clear_results();
            }
            P::SaveCalibration => self.save_calibration_to(path),
            P::CameraCalibration => self.camera_window.calibration_path = path.display().to_string(),
            P::DjiSdk => self.apply_camera_intent(camera_settings::CameraIntent::UseDjiSdk(Some(path))),
            P::ImportSource => self.interchange.source = path.display().to_string(),
            P::ImportMap => self.interchange.map = path.display().to_string(),
            P::ExportDestination => self.interchange.destination = path.display().to_string(),
            P::SegmentEncoder => self.segment_file_chosen(true, path),
            P::SegmentDecoder => self.segment_file_chosen(false, path),
            P::TrainInit => self.train.init = path.display().to_string(),
            P::TrainRunFolder => self.train.out = path.display().to_string(),
        }
    }

    fn path_dialog_ui(&mut self, ctx: &egui::Context) {
        let Some(dialog) = &mut self.path_dialog else { return };
        let purpose = dialog.purpose;
        match dialog.ui(ctx, &self.settings.recent_folders) {
            None => {}
            Some(file_dialog::PathAnswer::Cancelled) => self.path_dialog = None,
            Some(file_dialog::PathAnswer::Chosen(path)) => {
                self.path_dialog = None;
                self.path_chosen(purpose, path);
            }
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
            for (shortcut, command) in Command::in_match_order() {
                if typing && !shortcut.modifiers.command {
                    continue;
                }
                // Enter, Esc and Backspace belong to the polygon only while one is being drawn (Esc also
                // closes the tool window that has the attention).
                let polygon_key =
                    matches!(command, Command::FinishPolygon | Command::CancelPolygon | Command::RemoveVertex);
                let closes_window = command == Command::CancelPolygon && self.focused_window_is_open();
                if polygon_key
                    && !closes_window
                    && self.polygon.is_empty()
                    && ((self.learn.wand.is_none() && !self.segment.has_prompt()) || command == Command::RemoveVertex)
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
        if self.ctx.is_none() {
            // egui 0.38 spaces rows 4 px apart (0.37: 3): the panels keep the denser spacing, so
            // that the tools panel and the tool windows show as many rows as before.
            ctx.all_styles_mut(|style| style.spacing.item_spacing.y = 3.0);
        }
        self.track_window_focus(ctx);
        self.fit_window_to_screen(ctx);
        // Remembered for the next start (a real window reports it; tests' harnesses do not).
        if let Some(r) = ctx.input(|i| i.viewport().inner_rect) {
            self.settings.window_size = Some([r.width(), r.height()]);
        }
        if self.pending.is_none() && self.path_dialog.is_none() && self.user().is_some() {
            self.handle_keys(ctx);
        }
        self.ctx = Some(ctx.clone());
        self.review_logic();
        self.eval_logic();
        self.learn_logic();
        self.segment_logic();
        self.align_logic();
        self.poll_dataset_registration();
        self.watch_dataset_files();
        self.calibration_logic();
        self.train_logic();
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

    /// Lays out the whole window.
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        self.menu_bar_ui(ui);
        self.status_bar_ui(ui);
        if !self.settings.side_panels_hidden {
            // Widths stay where the user dragged them: contents whose text changes (a dirty mark, a
            // state tag, a job status) are truncated or wrapped, never widen a panel, so nothing
            // moves the panes under the pen.
            let (left, right) = side_panel_sizes(ctx.content_rect().width());
            egui::Panel::left("frames")
                .resizable(true)
                .default_size(left.default)
                .size_range(left.min..=left.max)
                .show(ui, |ui| {
                    ui.style_mut().wrap_mode = Some(egui::TextWrapMode::Truncate);
                    self.frame_list_ui(ui)
                });
            egui::Panel::right("tools")
                .resizable(true)
                .default_size(right.default)
                .size_range(right.min..=right.max)
                .show(ui, |ui| {
                    egui::ScrollArea::vertical().auto_shrink(false).show(ui, |ui| {
                        ui.set_max_width(ui.available_width());
                        self.tools_ui(ui)
                    });
                });
        }
        egui::CentralPanel::default().show(ui, |ui| self.panes_ui(ui));
        self.dialogs_ui(&ctx);
        self.path_dialog_ui(&ctx);
        self.widget_map.note_controls(&ctx, &windows::named_layers());
        self.widget_map.flush(ctx.pixels_per_point());
        self.expire_error();
        self.report_startup();
    }

    /// Prints, once, how long the window took to show the first frame (issue #35's measure of
    /// opening a large dataset): from [`run`]'s start to the end of the first update that drew a
    /// frame, with the listing and the first decode.
    fn report_startup(&mut self) {
        let Some(started) = STARTED.get() else { return };
        if self.startup_reported {
            return;
        }
        let Some(wb) = self.workbench.as_ref().filter(|wb| wb.current().is_some() || wb.dataset().frames().is_empty())
        else {
            return;
        };
        self.startup_reported = true;
        let (listing, decode) = self.open_timing.unwrap_or_default();
        eprintln!(
            "rgbt-label: first frame on screen {:.2} s after start ({} frames listed in {:.2} s, first frame decoded in {:.2} s)",
            started.elapsed().as_secs_f64(),
            wb.dataset().frames().len(),
            listing.as_secs_f64(),
            decode.as_secs_f64()
        );
    }
}

/// A side panel's first width and the range it may be dragged (or remembered) in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PanelSize {
    /// Width with fresh settings.
    pub default: f32,
    /// Narrowest.
    pub min: f32,
    /// Widest: a share of the window, so that a width remembered on a large screen is clamped on a
    /// small one.
    pub max: f32,
}

/// The frame list's and the tools panel's sizes for a window `width` points wide: with fresh
/// settings a 1280-point window keeps 845 points for the panes (two columns of at least 400), and
/// together the panels never take more than 55 % of the window.
pub fn side_panel_sizes(width: f32) -> (PanelSize, PanelSize) {
    let left = PanelSize { default: (width * 0.135).clamp(160.0, 250.0), min: 140.0, max: (width * 0.25).max(140.0) };
    let right = PanelSize { default: (width * 0.205).clamp(250.0, 300.0), min: 240.0, max: (width * 0.30).max(240.0) };
    (left, right)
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

/// The window's first size: the size it had when last closed, else maximised (a 1920x1080 screen
/// gets all of it, not 1600x900). Where the window manager cannot maximise, or the remembered
/// size does not fit this screen, `fit_window_to_screen` corrects it on the first frame.
fn first_viewport(settings: &Settings) -> egui::ViewportBuilder {
    let builder = egui::ViewportBuilder::default().with_title("rgbt-label").with_drag_and_drop(true);
    match settings.window_size {
        Some([w, h]) if w >= 640.0 && h >= 400.0 && w.is_finite() && h.is_finite() => builder.with_inner_size([w, h]),
        _ => builder.with_inner_size([1600.0, 900.0]).with_maximized(true),
    }
}

/// Opens the window.
pub fn run(dataset: Option<PathBuf>, frame: Option<String>, user: Option<String>) -> anyhow::Result<()> {
    STARTED.get_or_init(std::time::Instant::now);
    let settings_path = Settings::default_path();
    let saved = Settings::load(&settings_path).unwrap_or_default();
    let options = eframe::NativeOptions {
        viewport: first_viewport(&saved),
        renderer: eframe::Renderer::Glow,
        ..Default::default()
    };
    eframe::run_native(
        "rgbt-label",
        options,
        Box::new(move |_cc| Ok(Box::new(WorkbenchApp::new(settings_path, dataset, frame, user)))),
    )
    .map_err(|e| anyhow::anyhow!("cannot open the window: {e}"))
}
