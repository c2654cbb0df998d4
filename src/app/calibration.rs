//! The Calibration window (File ▸ Calibrate rig…, F5): a folder of capture pairs of the passive
//! board in, a calibration file out. Detection runs in the background with progress; each pair
//! shows its corners over both images coloured by reprojection error, the list shows per-view error
//! bars, unticking a pair re-solves, and the preview shows the selected thermal image undistorted
//! and the open frame registered with the new calibration. The window keeps its own state; the app
//! turns its intents into core calls ([`crate::align::calibrate`]).

use std::path::PathBuf;
use std::sync::Arc;

use egui::{Color32, ColorImage, Pos2, Rect, Stroke, TextureHandle, TextureOptions, Vec2};

use crate::align::calibrate::preview::undistort;
use crate::align::calibrate::session::{self, PairImages};
use crate::align::calibrate::{
    Board, BoardSize, CalibrateOptions, CalibrationReport, CapturePair, Detections, ModelKind, detect_all,
    scan_captures, solve_detections,
};
use crate::align::{RegisterOptions, RegistrationMap};
use crate::base::jobs::{Job, Waker};
use crate::base::raster::{self, Gray8, Rgb8};

use super::WorkbenchApp;
use super::file_dialog::PathPurpose;

/// Corners whose error is below this are drawn green, below [`ERROR_BAD_PX`] yellow, else red.
pub const ERROR_GOOD_PX: f64 = 0.3;
/// See [`ERROR_GOOD_PX`].
pub const ERROR_BAD_PX: f64 = 1.0;

type DetectResult = Result<(Vec<CapturePair>, Detections), String>;
type SolveResult = Result<CalibrationReport, String>;
type ViewResult = Result<(usize, PairImages), String>;
/// The undistorted thermal of the selected pair, and the open frame registered (RGB with the
/// registered thermal over it) or why not.
type PreviewResult = (Option<Gray8>, Result<(Vec<u8>, (u32, u32)), String>);

/// What the window asks the app to do.
#[derive(Clone, Debug, PartialEq)]
pub enum CalibrationIntent {
    /// Find the board in every pair of the folder.
    FindCorners,
    /// Ask for the capture folder.
    ChooseFolder,
    /// Ask where to save the calibration file.
    ChooseSavePath,
    /// Save it as the open dataset's calibration.json.
    SaveToDataset,
}

/// The selected pair's images on the GPU.
struct ShownPair {
    index: usize,
    rgb: TextureHandle,
    thermal: TextureHandle,
    rgb_size: (u32, u32),
    thermal_size: (u32, u32),
}

/// The window's state.
pub struct CalibrationWindow {
    /// Shown.
    pub open: bool,
    /// The capture folder.
    pub folder: String,
    /// The board, `COLSxROWS`.
    pub board: String,
    /// Square side, metres.
    pub square: f64,
    /// Camera models.
    pub rgb_model: ModelKind,
    /// See `rgb_model`.
    pub thermal_model: ModelKind,
    /// Joint refinement after the fixed-intrinsics extrinsics.
    pub joint: bool,
    /// The pairs found and their detections.
    pub detections: Option<(Vec<CapturePair>, Detections)>,
    /// Pairs the user unticked.
    pub excluded: Vec<usize>,
    /// The latest solution.
    pub report: Option<CalibrationReport>,
    /// The pair shown.
    pub selected: usize,
    /// Show only the board's part of each image.
    pub zoom_to_board: bool,
    /// What the window did last (or why not).
    pub status: String,
    detect_job: Option<Job<DetectResult>>,
    solve_job: Option<Job<SolveResult>>,
    view_job: Option<(usize, Job<ViewResult>)>,
    view: Option<ShownPair>,
    preview_job: Option<(usize, Job<PreviewResult>)>,
    preview: Option<(usize, Option<TextureHandle>, Result<TextureHandle, String>)>,
    /// The options the current report was solved with (to know when to re-solve).
    solved_with: Option<CalibrateOptions>,
}

impl Default for CalibrationWindow {
    fn default() -> Self {
        Self {
            open: false,
            folder: String::new(),
            board: "9x6".into(),
            square: 0.05,
            rgb_model: ModelKind::PlumbBob,
            thermal_model: ModelKind::Fisheye,
            joint: true,
            detections: None,
            excluded: Vec::new(),
            report: None,
            selected: 0,
            zoom_to_board: true,
            status: String::new(),
            detect_job: None,
            solve_job: None,
            view_job: None,
            view: None,
            preview_job: None,
            preview: None,
            solved_with: None,
        }
    }
}

const TEXTURE_OPTIONS: TextureOptions = TextureOptions::LINEAR;

fn gray_texture(ctx: &egui::Context, name: &str, image: &Gray8) -> TextureHandle {
    let (w, h) = (image.width() as usize, image.height() as usize);
    let pixels = image.pixels().iter().map(|&g| Color32::from_gray(g)).collect();
    ctx.load_texture(
        name,
        ColorImage { size: [w, h], source_size: Vec2::new(w as f32, h as f32), pixels },
        TEXTURE_OPTIONS,
    )
}

/// The colour of a corner with reprojection error `e` pixels.
pub fn error_colour(e: f64) -> Color32 {
    if e < ERROR_GOOD_PX {
        Color32::from_rgb(80, 220, 90)
    } else if e < ERROR_BAD_PX {
        Color32::from_rgb(240, 200, 40)
    } else {
        Color32::from_rgb(240, 70, 60)
    }
}

impl CalibrationWindow {
    /// A closed window with the remembered inputs.
    pub fn from_settings(s: &super::settings::CalibrationSettings) -> Self {
        Self {
            folder: s.folder.clone(),
            board: s.board.clone(),
            square: s.square,
            rgb_model: s.rgb_model,
            thermal_model: s.thermal_model,
            joint: s.joint,
            ..Self::default()
        }
    }

    /// The inputs to remember.
    pub fn settings(&self) -> super::settings::CalibrationSettings {
        super::settings::CalibrationSettings {
            folder: self.folder.clone(),
            board: self.board.clone(),
            square: self.square,
            rgb_model: self.rgb_model,
            thermal_model: self.thermal_model,
            joint: self.joint,
        }
    }

    /// The options the window's settings ask for.
    pub fn options(&self) -> CalibrateOptions {
        CalibrateOptions {
            rgb_model: self.rgb_model,
            thermal_model: self.thermal_model,
            joint: self.joint,
            excluded: self.excluded.clone(),
            ..CalibrateOptions::default()
        }
    }

    /// The board the window's settings describe, or why not.
    pub fn parsed_board(&self) -> Result<Board, String> {
        let size: BoardSize = self.board.parse().map_err(|e: crate::align::calibrate::BoardError| e.to_string())?;
        Board::new(size, self.square).map_err(|e| e.to_string())
    }

    /// Whether a detection or solve runs.
    pub fn busy(&self) -> bool {
        self.detect_job.is_some() || self.solve_job.is_some()
    }

    /// Whether any of the window's jobs (also the images and the preview) runs.
    pub fn busy_with_anything(&self) -> bool {
        self.busy() || self.view_job.is_some() || self.preview_job.is_some()
    }

    /// Starts finding the board in every pair of the folder.
    pub fn start_detection(&mut self, waker: Option<Waker>) {
        let board = match self.parsed_board() {
            Ok(b) => b,
            Err(e) => {
                self.status = e;
                return;
            }
        };
        let dir = PathBuf::from(self.folder.trim());
        self.detections = None;
        self.report = None;
        self.solved_with = None;
        self.excluded.clear();
        self.view = None;
        self.preview = None;
        self.selected = 0;
        match Job::spawn("calibration-detect", waker, move |cancel, progress| -> DetectResult {
            let pairs = scan_captures(&dir).map_err(|e| e.to_string())?;
            let detections = detect_all(&pairs, &board, cancel, progress).map_err(|e| e.to_string())?;
            Ok((pairs, detections))
        }) {
            Ok(job) => {
                self.detect_job = Some(job);
                self.status = "Finding the board…".into();
            }
            Err(e) => self.status = e.to_string(),
        }
    }

    /// Starts solving with the current options (after detection, and when a pair is ticked or
    /// unticked or a model changes).
    pub fn start_solve(&mut self, waker: Option<Waker>) {
        let Some((_, detections)) = &self.detections else { return };
        let detections = detections.clone();
        let options = self.options();
        self.solved_with = Some(options.clone());
        match Job::spawn("calibration-solve", waker, move |_, _| -> SolveResult {
            solve_detections(&detections, &options).map_err(|e| e.to_string())
        }) {
            Ok(job) => self.solve_job = Some(job),
            Err(e) => self.status = e.to_string(),
        }
    }

    /// Collects finished jobs; starts the follow-ups (solve after detection, the selected pair's
    /// images, the preview).
    pub fn poll(&mut self, ctx: &egui::Context, waker: Option<Waker>, frame: &dyn Fn() -> Option<FrameForPreview>) {
        if let Some(job) = &mut self.detect_job
            && let Some(result) = job.poll()
        {
            self.detect_job = None;
            match result {
                Ok((pairs, detections)) => {
                    self.status = format!(
                        "{} pairs: the board is found in {} RGB and {} thermal images",
                        pairs.len(),
                        detections.rgb_detected(),
                        detections.thermal_detected()
                    );
                    self.detections = Some((pairs, detections));
                    self.start_solve(waker.clone());
                }
                Err(e) => self.status = e,
            }
        }
        if let Some(job) = &mut self.solve_job
            && let Some(result) = job.poll()
        {
            self.solve_job = None;
            match result {
                Ok(report) => {
                    self.status = format!(
                        "Solved from {} pairs: RMS RGB {:.3} px, thermal {:.3} px, pair {:.3} px",
                        report.used, report.rms_rgb_px, report.rms_thermal_px, report.rms_stereo_px
                    );
                    self.report = Some(report);
                    self.preview = None;
                }
                Err(e) => {
                    self.status = format!("Not solved: {e}");
                    self.report = None;
                }
            }
        }
        // Re-solve when the options changed and nothing runs.
        if self.detections.is_some() && !self.busy() && self.solved_with.as_ref() != Some(&self.options()) {
            self.start_solve(waker.clone());
        }
        self.poll_view(ctx, waker.clone());
        self.poll_preview(ctx, waker, frame);
    }

    fn poll_view(&mut self, ctx: &egui::Context, waker: Option<Waker>) {
        if let Some((k, job)) = &mut self.view_job
            && let Some(result) = job.poll()
        {
            let k = *k;
            self.view_job = None;
            match result {
                Ok((_, images)) => {
                    let rgb = gray_texture(ctx, "calibration-rgb", &images.rgb);
                    let thermal = gray_texture(ctx, "calibration-thermal", &images.thermal);
                    self.view = Some(ShownPair {
                        index: k,
                        rgb,
                        thermal,
                        rgb_size: images.rgb.size(),
                        thermal_size: images.thermal.size(),
                    });
                }
                Err(e) => self.status = e,
            }
        }
        let Some((pairs, _)) = &self.detections else { return };
        let wanted = self.selected.min(pairs.len().saturating_sub(1));
        let shown = self.view.as_ref().map(|v| v.index);
        let loading = self.view_job.as_ref().map(|v| v.0);
        if pairs.is_empty() || shown == Some(wanted) || loading == Some(wanted) {
            return;
        }
        let pair = pairs[wanted].clone();
        if let Ok(job) = Job::spawn("calibration-view", waker, move |_, _| -> ViewResult {
            session::read_pair(&pair).map(|images| (wanted, images)).map_err(|e| e.to_string())
        }) {
            self.view_job = Some((wanted, job));
        }
    }

    fn poll_preview(&mut self, ctx: &egui::Context, waker: Option<Waker>, frame: &dyn Fn() -> Option<FrameForPreview>) {
        if let Some((k, job)) = &mut self.preview_job
            && let Some((flat, registered)) = job.poll()
        {
            let k = *k;
            self.preview_job = None;
            let flat = flat.map(|f| gray_texture(ctx, "calibration-undistorted", &f));
            let registered = registered.map(|(rgba, size)| {
                let image = ColorImage::from_rgba_unmultiplied([size.0 as usize, size.1 as usize], &rgba);
                ctx.load_texture("calibration-registered", image, TEXTURE_OPTIONS)
            });
            self.preview = Some((k, flat, registered));
        }
        let (Some(report), Some((pairs, _))) = (&self.report, &self.detections) else { return };
        let k = self.selected.min(pairs.len().saturating_sub(1));
        if self.preview.as_ref().is_some_and(|p| p.0 == k) || self.preview_job.as_ref().is_some_and(|p| p.0 == k) {
            return;
        }
        let calibration = Arc::new(report.calibration.clone());
        let pair = pairs.get(k).cloned();
        let frame = frame();
        if let Ok(job) = Job::spawn("calibration-preview", waker, move |_, _| -> PreviewResult {
            let flat = pair
                .and_then(|p| session::read_pair(&p).ok())
                .map(|images| undistort(&calibration.thermal, &images.thermal));
            let registered = match frame {
                None => Err("open a dataset frame with depth and thermal_native/ to see it registered".to_owned()),
                Some(f) => register_preview(&calibration, &f).map(|rgba| (rgba, f.size)),
            };
            (flat, registered)
        }) {
            self.preview_job = Some((k, job));
        }
    }

    /// Lays the window out; returns what it asks the app to do.
    pub fn ui(&mut self, ctx: &egui::Context, dataset_open: bool) -> Vec<CalibrationIntent> {
        let mut intents = Vec::new();
        let mut open = self.open;
        super::dialogs::placed_window("Calibrate rig", ctx, egui::Align2::CENTER_TOP)
            .open(&mut open)
            .default_width(1100.0)
            .resizable(true)
            .show(ctx, |ui| self.contents(ui, dataset_open, &mut intents));
        self.open = open;
        intents
    }

    fn contents(&mut self, ui: &mut egui::Ui, dataset_open: bool, intents: &mut Vec<CalibrationIntent>) {
        ui.horizontal(|ui| {
            ui.label("Captures:");
            ui.add(
                egui::TextEdit::singleline(&mut self.folder)
                    .desired_width(360.0)
                    .hint_text("folder with rgb/ and thermal/"),
            );
            if ui.button("Choose…").clicked() {
                intents.push(CalibrationIntent::ChooseFolder);
            }
        });
        ui.horizontal(|ui| {
            ui.label("Board (inner corners):");
            ui.add(egui::TextEdit::singleline(&mut self.board).desired_width(50.0));
            ui.label("square");
            ui.add(egui::DragValue::new(&mut self.square).range(0.001..=1.0).speed(0.001).suffix(" m").max_decimals(4));
            ui.separator();
            model_combo(ui, "RGB model", &mut self.rgb_model);
            model_combo(ui, "Thermal model", &mut self.thermal_model);
            ui.checkbox(&mut self.joint, "Joint refinement")
                .on_hover_text("After the extrinsics with each camera's own intrinsics, refine everything together");
        });
        ui.horizontal(|ui| {
            let can = !self.folder.trim().is_empty() && !self.busy();
            if ui.add_enabled(can, egui::Button::new("Find corners")).clicked() {
                intents.push(CalibrationIntent::FindCorners);
            }
            if let Some(job) = &self.detect_job {
                let (done, total) = job.progress().get();
                ui.add(
                    egui::ProgressBar::new(job.progress().fraction())
                        .desired_width(200.0)
                        .text(format!("{done}/{total} pairs")),
                );
                if ui.button("Cancel").clicked() {
                    job.cancel();
                }
            }
            if self.solve_job.is_some() {
                ui.spinner();
                ui.label("solving…");
            }
            ui.label(&self.status);
        });
        let Some((pairs, detections)) = &self.detections else {
            ui.label("Choose the folder of capture pairs (rgb/<name>.png and thermal/<name>.png) and the board, then Find corners.");
            return;
        };
        let (pairs, detections) = (pairs.clone(), detections.clone());
        ui.separator();
        self.summary(ui, dataset_open, intents);
        ui.separator();
        ui.horizontal_top(|ui| {
            ui.vertical(|ui| {
                ui.set_width(330.0);
                self.view_list(ui, &pairs, &detections);
            });
            ui.separator();
            ui.vertical(|ui| {
                self.view_images(ui, &detections);
                self.preview_ui(ui);
            });
        });
    }

    fn view_list(&mut self, ui: &mut egui::Ui, pairs: &[CapturePair], detections: &Detections) {
        ui.label("pairs (click a name to see it) · RGB / thermal error bars");
        let reports = self.report.as_ref().map(|r| &r.views);
        let scale = reports
            .map(|views| views.iter().flat_map(|v| [v.rms_rgb_px, v.rms_thermal_px]).flatten().fold(0.5f64, f64::max))
            .unwrap_or(1.0);
        egui::ScrollArea::vertical().id_salt("calibration-views").max_height(520.0).show(ui, |ui| {
            for (k, pair) in pairs.iter().enumerate() {
                let view = &detections.views[k];
                let report = reports.and_then(|r| r.get(k));
                ui.horizontal(|ui| {
                    let mut used = !self.excluded.contains(&k);
                    let both = view.rgb.is_ok() && view.thermal.is_ok();
                    if ui
                        .add_enabled(both, egui::Checkbox::new(&mut used, "use"))
                        .on_hover_text("Untick to leave this pair out; the calibration is solved again")
                        .changed()
                    {
                        if used {
                            self.excluded.retain(|&e| e != k);
                        } else {
                            self.excluded.push(k);
                        }
                    }
                    let text = format!("{:<14}", pair.name);
                    if ui.selectable_label(self.selected == k, egui::RichText::new(text).monospace()).clicked() {
                        self.selected = k;
                    }
                    let (rect, bar_response) = ui.allocate_exact_size(Vec2::new(110.0, 14.0), egui::Sense::hover());
                    let painter = ui.painter();
                    painter.rect_filled(rect, 2.0, Color32::from_gray(40));
                    let bar = |row: f32, e: Option<f64>, found: bool| {
                        let y = rect.top() + 1.0 + row * 6.5;
                        match (found, e) {
                            (false, _) => {
                                painter.line_segment(
                                    [Pos2::new(rect.left() + 2.0, y + 2.5), Pos2::new(rect.left() + 12.0, y + 2.5)],
                                    Stroke::new(2.0, Color32::from_rgb(240, 70, 60)),
                                );
                            }
                            (true, Some(e)) => {
                                let w = (e / scale).min(1.0) as f32 * (rect.width() - 2.0);
                                painter.rect_filled(
                                    Rect::from_min_size(Pos2::new(rect.left() + 1.0, y), Vec2::new(w.max(1.0), 5.0)),
                                    1.0,
                                    error_colour(e),
                                );
                            }
                            (true, None) => {}
                        }
                    };
                    bar(0.0, report.and_then(|r| r.rms_rgb_px), view.rgb.is_ok());
                    bar(1.0, report.and_then(|r| r.rms_thermal_px), view.thermal.is_ok());
                    let tip = match report {
                        Some(r) => format!(
                            "RGB: {}\nthermal: {}\n{}",
                            r.rgb
                                .as_ref()
                                .map_or_else(|e| e.clone(), |_| format!("{:.3} px", r.rms_rgb_px.unwrap_or(0.0))),
                            r.thermal
                                .as_ref()
                                .map_or_else(|e| e.clone(), |_| format!("{:.3} px", r.rms_thermal_px.unwrap_or(0.0))),
                            r.not_used.clone().unwrap_or_else(|| "used".into())
                        ),
                        None => format!(
                            "RGB: {}\nthermal: {}",
                            view.rgb.as_ref().map_or_else(|e| e.to_string(), |_| "found".into()),
                            view.thermal.as_ref().map_or_else(|e| e.to_string(), |_| "found".into())
                        ),
                    };
                    ui.label(if both { "" } else { "not found" }).on_hover_text(tip.clone());
                    bar_response.on_hover_text(tip);
                });
            }
        });
        ui.label(format!("bars: full width = {scale:.2} px; green < {ERROR_GOOD_PX} px, yellow < {ERROR_BAD_PX} px"));
    }

    fn view_images(&mut self, ui: &mut egui::Ui, detections: &Detections) {
        let k = self.selected;
        let Some(view) = detections.views.get(k) else { return };
        let report = self.report.as_ref().and_then(|r| r.views.get(k));
        ui.label(format!(
            "{}: RGB {} · thermal {}",
            view.name,
            view.rgb.as_ref().map_or_else(|e| e.to_string(), |_| "found".into()),
            view.thermal.as_ref().map_or_else(|e| e.to_string(), |_| "found".into())
        ));
        let Some(ShownPair { index: shown, rgb, thermal, rgb_size, thermal_size }) = &self.view else {
            ui.spinner();
            return;
        };
        if *shown != k {
            ui.spinner();
        }
        let zoom = self.zoom_to_board;
        ui.horizontal_top(|ui| {
            for (texture, size, corners, errors, max_width) in [
                (rgb, *rgb_size, view.rgb.as_ref().ok(), report.and_then(|r| r.rgb_errors.as_ref()), 420.0),
                (
                    thermal,
                    *thermal_size,
                    view.thermal.as_ref().ok(),
                    report.and_then(|r| r.thermal_errors.as_ref()),
                    320.0,
                ),
            ] {
                let full = Rect::from_min_size(Pos2::ZERO, Vec2::new(size.0 as f32, size.1 as f32));
                // The part shown: the board with a margin (so its corners can be told apart), or all.
                let crop = match corners {
                    Some(found) if zoom => board_crop(&found.points, full),
                    _ => full,
                };
                let scale = (240.0 / crop.height().max(1.0)).min(max_width / crop.width().max(1.0));
                let uv = Rect::from_min_max(
                    Pos2::new(crop.min.x / full.width(), crop.min.y / full.height()),
                    Pos2::new(crop.max.x / full.width(), crop.max.y / full.height()),
                );
                let response = ui.add(egui::Image::new((texture.id(), crop.size() * scale)).uv(uv));
                let rect = response.rect;
                if let Some(found) = corners {
                    let painter = ui.painter_at(rect);
                    let errors_match = errors.filter(|e| e.len() == found.points.len());
                    let radius = (0.18 * scale * corner_spacing(&found.points)).clamp(1.5, 5.0);
                    for (i, p) in found.points.iter().enumerate() {
                        let image_at = Vec2::new(p[0] as f32 + 0.5, p[1] as f32 + 0.5) - crop.min.to_vec2();
                        let at = rect.min + image_at * scale;
                        let colour = errors_match.map_or(Color32::from_rgb(0, 220, 255), |e| error_colour(e[i]));
                        painter.circle_stroke(at, radius, Stroke::new(1.5, colour));
                        if i == 0 {
                            // The board's origin, so that a flipped labelling shows.
                            painter.circle_stroke(at, 2.0 * radius + 2.0, Stroke::new(1.5, Color32::WHITE));
                        }
                    }
                }
            }
        });
        ui.checkbox(&mut self.zoom_to_board, "Zoom to the board");
        ui.label("Corners coloured by reprojection error; the white ring marks corner (0, 0).");
    }

    fn preview_ui(&mut self, ui: &mut egui::Ui) {
        if self.report.is_none() {
            return;
        }
        ui.horizontal_top(|ui| {
            if let Some((_, flat, registered)) = &self.preview {
                ui.vertical(|ui| {
                    ui.label("Selected thermal, undistorted");
                    match flat {
                        Some(t) => {
                            let s = t.size_vec2();
                            ui.add(egui::Image::new((t.id(), s * (200.0 / s.y.max(1.0)))));
                        }
                        None => {
                            ui.label("—");
                        }
                    }
                });
                ui.vertical(|ui| {
                    ui.label("Open frame registered with this calibration");
                    match registered {
                        Ok(t) => {
                            let s = t.size_vec2();
                            ui.add(egui::Image::new((t.id(), s * (200.0 / s.y.max(1.0)))));
                        }
                        Err(e) => {
                            ui.label(e);
                        }
                    }
                });
            } else {
                ui.spinner();
            }
        });
    }

    fn summary(&mut self, ui: &mut egui::Ui, dataset_open: bool, intents: &mut Vec<CalibrationIntent>) {
        let Some(report) = &self.report else {
            return;
        };
        let c = &report.calibration;
        ui.label(format!(
            "{} pairs used · RMS reprojection error: RGB {:.3} px, thermal {:.3} px, pair {:.3} px ({}; {:.3} px with each camera's own intrinsics)",
            report.used,
            report.rms_rgb_px,
            report.rms_thermal_px,
            report.rms_stereo_px,
            if report.joint { "joint" } else { "intrinsics fixed" },
            report.rms_stereo_fixed_px
        ));
        ui.label(format!(
            "RGB {} f = ({:.1}, {:.1}) c = ({:.1}, {:.1}) · thermal {} f = ({:.1}, {:.1}) c = ({:.1}, {:.1}) · baseline {:.1} mm",
            c.rgb.model.name(),
            c.rgb.fx,
            c.rgb.fy,
            c.rgb.cx,
            c.rgb.cy,
            c.thermal.model.name(),
            c.thermal.fx,
            c.thermal.fy,
            c.thermal.cx,
            c.thermal.cy,
            c.thermal_from_rgb.translation.norm() * 1000.0
        ));
        ui.horizontal(|ui| {
            if ui.button("Save calibration…").clicked() {
                intents.push(CalibrationIntent::ChooseSavePath);
            }
            if ui
                .add_enabled(dataset_open, egui::Button::new("Save as the dataset's calibration.json"))
                .on_hover_text("register-dataset and the alignment check read it from the dataset's root")
                .clicked()
            {
                intents.push(CalibrationIntent::SaveToDataset);
            }
        });
    }
}

/// The part of an image to show for a board: its corners' bounding box grown by a fifth of its
/// size (at least 8 px) on each side, inside the image.
fn board_crop(points: &[[f64; 2]], full: Rect) -> Rect {
    let (mut lo, mut hi) = (Pos2::new(f32::MAX, f32::MAX), Pos2::new(f32::MIN, f32::MIN));
    for p in points {
        lo = lo.min(Pos2::new(p[0] as f32, p[1] as f32));
        hi = hi.max(Pos2::new(p[0] as f32, p[1] as f32));
    }
    if lo.x > hi.x {
        return full;
    }
    let margin = ((hi - lo) * 0.2).max(Vec2::splat(8.0));
    Rect::from_min_max(lo - margin, hi + margin).intersect(full)
}

/// Mean distance between neighbouring corners (the first row's), pixels.
fn corner_spacing(points: &[[f64; 2]]) -> f32 {
    let steps: Vec<f64> = points.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).collect();
    let mut sorted = steps;
    sorted.sort_by(f64::total_cmp);
    sorted.get(sorted.len() / 2).copied().unwrap_or(10.0) as f32
}

fn model_combo(ui: &mut egui::Ui, label: &str, model: &mut ModelKind) {
    ui.label(label);
    egui::ComboBox::from_id_salt(label).selected_text(model.name()).show_ui(ui, |ui| {
        for kind in ModelKind::ALL {
            ui.selectable_value(model, kind, kind.name());
        }
    });
}

/// What the preview needs of the open frame.
#[derive(Clone)]
pub struct FrameForPreview {
    /// The frame's RGB.
    pub rgb: Rgb8,
    /// Its depth.
    pub depth: crate::base::raster::Gray16,
    /// Its native thermal image.
    pub native_thermal: PathBuf,
    /// RGB size.
    pub size: (u32, u32),
}

/// The open frame's RGB with its native thermal registered by `calibration` laid over it in
/// orange (holes stay RGB), as RGBA.
fn register_preview(calibration: &crate::align::Calibration, frame: &FrameForPreview) -> Result<Vec<u8>, String> {
    let map = RegistrationMap::for_calibration(calibration, &frame.depth, "depth", &RegisterOptions::default())
        .map_err(|e| e.to_string())?;
    let thermal = raster::read_gray8(&frame.native_thermal).map_err(|e| e.to_string())?;
    let registered = map.apply_u8(&thermal, &frame.native_thermal.display().to_string()).map_err(|e| e.to_string())?;
    let holes = map.hole_mask();
    let mut rgba = Vec::with_capacity(registered.pixels().len() * 4);
    for ((p, &t), &hole) in frame.rgb.pixels().iter().zip(registered.pixels()).zip(holes.pixels()) {
        let grey = (p[0] as u32 * 77 + p[1] as u32 * 150 + p[2] as u32 * 29) >> 8;
        if hole != 0 {
            rgba.extend_from_slice(&[p[0], p[1], p[2], 255]);
        } else {
            let t = t as u32;
            rgba.extend_from_slice(&[((grey + t * 2) / 3) as u8, ((grey + t) / 3) as u8, (grey / 3) as u8, 255]);
        }
    }
    Ok(rgba)
}

impl WorkbenchApp {
    /// Blocks until the Calibration window's jobs are done (tests).
    pub fn wait_for_calibration(&mut self) {
        for _ in 0..3000 {
            self.calibration_logic();
            if !self.calibration.busy_with_anything() {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
    }

    /// The window's per-frame work: its jobs and the frame it previews.
    pub(super) fn calibration_logic(&mut self) {
        if !self.calibration.open {
            return;
        }
        let Some(ctx) = self.ctx.clone() else { return };
        let waker = self.waker();
        let mut window = std::mem::take(&mut self.calibration);
        window.poll(&ctx, waker, &|| self.preview_frame());
        self.calibration = window;
    }

    /// The open frame, when it has what a registration preview needs.
    fn preview_frame(&self) -> Option<FrameForPreview> {
        let wb = self.workbench.as_ref()?;
        let i = wb.current_index()?;
        let data = wb.current()?.data();
        let entry = wb.dataset().frames().get(i)?;
        let (native, _) = crate::align::batch::native_files(wb.dataset(), entry);
        let rgb = data.rgb.clone()?;
        let depth = data.depth.clone()?;
        let size = rgb.size();
        Some(FrameForPreview { rgb, depth, native_thermal: native?, size })
    }

    /// Shows the window and carries out its intents.
    pub(super) fn calibration_window_ui(&mut self, ctx: &egui::Context) {
        if !self.calibration.open {
            return;
        }
        for intent in self.calibration.ui(ctx, self.workbench.is_some()) {
            match intent {
                CalibrationIntent::FindCorners => {
                    let waker = self.waker();
                    self.calibration.start_detection(waker);
                }
                CalibrationIntent::ChooseFolder => self.ask_path(PathPurpose::CalibrationFolder),
                CalibrationIntent::ChooseSavePath => self.ask_path(PathPurpose::SaveCalibration),
                CalibrationIntent::SaveToDataset => {
                    if let Some(root) = self.workbench.as_ref().map(|w| w.dataset().root().to_owned()) {
                        self.save_calibration_to(root.join(crate::align::batch::DATASET_CALIBRATION_FILE));
                    }
                }
            }
        }
    }

    /// Writes the solved calibration to `path` (atomically).
    pub fn save_calibration_to(&mut self, path: PathBuf) {
        let Some(report) = &self.calibration.report else {
            self.error = Some("Nothing to save: the calibration is not solved".into());
            return;
        };
        match report.write(&path) {
            Ok(()) => {
                self.calibration.status = format!("Saved {}", path.display());
                self.status = self.calibration.status.clone();
                // The alignment tools read the dataset's calibration again.
                self.align.forget_calibration();
            }
            Err(e) => self.error = Some(format!("Calibration not saved: {e}")),
        }
    }
}
