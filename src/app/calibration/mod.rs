//! The Calibration window (File ▸ Calibrate rig…, F5): a folder of capture pairs of the passive
//! board in, a calibration file out. Detection runs in the background with progress; each pair
//! shows its corners over both images coloured by reprojection error, the list shows per-view error
//! bars, unticking a pair re-solves, and the preview shows the selected thermal image undistorted
//! and the open frame registered with the new calibration. The window keeps its own state; the app
//! turns its intents into core calls ([`crate::align::calibrate`]).

use std::path::PathBuf;
use std::sync::Arc;

use egui::{Color32, ColorImage, TextureHandle, TextureOptions};

use crate::align::calibrate::preview::undistort;
use crate::align::calibrate::session::{self, PairImages};
use crate::align::calibrate::{
    Board, BoardSize, CalibrateOptions, CalibrationReport, CaptureFolders, CapturePair, CaptureScan, Detections,
    ModelKind, Polarity, detect_all, scan_folders, solve_detections_with,
};
use crate::align::{RegisterOptions, RegistrationMap};
use crate::base::jobs::{Job, Waker};
use crate::base::raster::{self, Gray8, Rgb8};

use super::WorkbenchApp;
use super::file_dialog::PathPurpose;

mod layout;
pub mod register;

/// Corners whose error is below this are drawn green, below [`ERROR_BAD_PX`] yellow, else red.
pub const ERROR_GOOD_PX: f64 = 0.3;
/// See [`ERROR_GOOD_PX`].
pub const ERROR_BAD_PX: f64 = 1.0;

type DetectResult = Result<(CaptureScan, Detections), String>;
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
    /// Save it as the open dataset's calibration.json (asks first when one is there).
    SaveToDataset,
    /// Replace the dataset's calibration.json, keeping the old one beside it.
    ConfirmReplace,
    /// Keep the dataset's calibration.json.
    CancelReplace,
    /// Register the open dataset with its calibration.json.
    RegisterDataset,
    /// Stop the dataset registration.
    CancelRegistration,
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
    /// The RGB camera's folder, when given (else found in `folder`).
    pub rgb_folder: String,
    /// The thermal camera's folder, when given.
    pub thermal_folder: String,
    /// The folders, pairing and pixel formats the last detection read, in words.
    pub captures_note: String,
    /// Whether `status` reports a failure (shown in the error colour).
    pub status_is_error: bool,
    /// A dataset calibration.json waits for the user's word before it is replaced.
    pub confirm_replace: bool,
    /// Registering the open dataset with its calibration.json.
    pub registration: register::DatasetRegistration,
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
    /// When the detection and the solve under way started, and how long the detection took.
    started: Option<std::time::Instant>,
    detected_in: Option<f64>,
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
            rgb_folder: String::new(),
            thermal_folder: String::new(),
            captures_note: String::new(),
            status_is_error: false,
            confirm_replace: false,
            registration: register::DatasetRegistration::default(),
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
            started: None,
            detected_in: None,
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
    ctx.load_texture(name, ColorImage::new([w, h], pixels), TEXTURE_OPTIONS)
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
            rgb_folder: s.rgb_folder.clone(),
            thermal_folder: s.thermal_folder.clone(),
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
            rgb_folder: self.rgb_folder.clone(),
            thermal_folder: self.thermal_folder.clone(),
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

    /// Sets the status line; `error` shows it in the error colour.
    pub fn set_status(&mut self, text: impl Into<String>, error: bool) {
        self.status = text.into();
        self.status_is_error = error;
    }

    /// Forgets the detections and the solution (another folder, another board): nothing of a
    /// previous folder is shown against the new one.
    pub fn clear_results(&mut self) {
        if let Some(job) = self.detect_job.take() {
            job.cancel();
        }
        self.solve_job = None;
        self.detections = None;
        self.report = None;
        self.solved_with = None;
        self.excluded.clear();
        self.view = None;
        self.view_job = None;
        self.preview = None;
        self.preview_job = None;
        self.selected = 0;
        self.captures_note.clear();
        self.confirm_replace = false;
        self.set_status("", false);
    }

    /// The folders to read: the two given, or those found in the captures folder.
    pub fn capture_folders(&self) -> Result<CaptureFolders, String> {
        let (rgb, thermal) = (self.rgb_folder.trim(), self.thermal_folder.trim());
        match (rgb.is_empty(), thermal.is_empty()) {
            (false, false) => Ok(CaptureFolders { rgb: rgb.into(), thermal: thermal.into() }),
            (true, true) => CaptureFolders::find(&PathBuf::from(self.folder.trim())).map_err(|e| e.to_string()),
            _ => {
                Err("Give both the RGB and the thermal folder, or neither (they are then found in the captures folder)"
                    .into())
            }
        }
    }

    /// Starts finding the board in every pair of the folder.
    pub fn start_detection(&mut self, waker: Option<Waker>) {
        let board = match self.parsed_board() {
            Ok(b) => b,
            Err(e) => {
                self.set_status(e, true);
                return;
            }
        };
        self.clear_results();
        let folders = match self.capture_folders() {
            Ok(f) => f,
            Err(e) => {
                self.set_status(e, true);
                return;
            }
        };
        match Job::spawn("calibration-detect", waker, move |cancel, progress| -> DetectResult {
            let scan = scan_folders(&folders).map_err(|e| e.to_string())?;
            let detections = detect_all(&scan.pairs, &board, cancel, progress).map_err(|e| e.to_string())?;
            Ok((scan, detections))
        }) {
            Ok(job) => {
                self.detect_job = Some(job);
                self.started = Some(std::time::Instant::now());
                self.set_status("Finding the board…", false);
            }
            Err(e) => self.set_status(e.to_string(), true),
        }
    }

    /// Starts solving with the current options (after detection, and when a pair is ticked or
    /// unticked or a model changes).
    pub fn start_solve(&mut self, waker: Option<Waker>) {
        let Some((_, detections)) = &self.detections else { return };
        let detections = detections.clone();
        let options = self.options();
        self.solved_with = Some(options.clone());
        match Job::spawn("calibration-solve", waker, move |_, progress| -> SolveResult {
            solve_detections_with(&detections, &options, progress).map_err(|e| e.to_string())
        }) {
            Ok(job) => self.solve_job = Some(job),
            Err(e) => self.set_status(e.to_string(), true),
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
                Ok((scan, detections)) => {
                    self.detected_in = self.started.map(|t| t.elapsed().as_secs_f64());
                    let status = format!(
                        "{} pairs: the board is found in {} RGB and {} thermal images",
                        scan.pairs.len(),
                        detections.rgb_detected(),
                        detections.thermal_detected()
                    );
                    self.set_status(status, false);
                    let skipped = match scan.skipped.len() {
                        0 => String::new(),
                        n => format!(
                            " · {n} image file(s) of other kinds skipped (e.g. {})",
                            scan.skipped[0].0.display()
                        ),
                    };
                    self.captures_note = format!(
                        "RGB {} · thermal {} · {} · RGB read as {}, thermal as {}{skipped}",
                        scan.folders.rgb.display(),
                        scan.folders.thermal.display(),
                        scan.pairing.rule(),
                        detections.rgb_read_as,
                        detections.thermal_read_as
                    );
                    self.detections = Some((scan.pairs, detections));
                    self.start_solve(waker.clone());
                }
                Err(e) => self.set_status(e, true),
            }
        }
        if let Some(job) = &mut self.solve_job
            && let Some(result) = job.poll()
        {
            self.solve_job = None;
            match result {
                Ok(report) => {
                    let polarity = match report.thermal_polarity {
                        Polarity::Inverted => " · thermal polarity inverted (dark squares warm)",
                        _ => "",
                    };
                    let took = match (self.started.map(|t| t.elapsed().as_secs_f64()), self.detected_in) {
                        (Some(total), Some(detect)) => format!(" · {total:.1} s (detection {detect:.1} s)"),
                        (Some(total), None) => format!(" · solved in {total:.1} s"),
                        _ => String::new(),
                    };
                    let status = format!(
                        "Solved from {} pairs: RMS RGB {:.3} px, thermal {:.3} px, pair {:.3} px{polarity}{took}",
                        report.used, report.rms_rgb_px, report.rms_thermal_px, report.rms_stereo_px
                    );
                    self.set_status(status, false);
                    self.report = Some(report);
                    self.preview = None;
                }
                Err(e) => {
                    self.set_status(format!("Not solved: {e}"), true);
                    self.report = None;
                }
            }
        }
        // Re-solve when the options changed and nothing runs.
        if self.detections.is_some() && !self.busy() && self.solved_with.as_ref() != Some(&self.options()) {
            // A re-solve (a pair unticked, a model changed) is timed on its own.
            self.started = Some(std::time::Instant::now());
            self.detected_in = None;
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
                    let rgb = gray_texture(ctx, "calibration-rgb", &images.rgb.to_gray8());
                    let thermal = gray_texture(ctx, "calibration-thermal", &images.thermal.to_gray8());
                    self.view = Some(ShownPair {
                        index: k,
                        rgb,
                        thermal,
                        rgb_size: images.rgb.size(),
                        thermal_size: images.thermal.size(),
                    });
                }
                Err(e) => self.set_status(e, true),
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
                .map(|images| undistort(&calibration.thermal, &images.thermal.to_gray8()));
            let registered = match frame {
                None => Err("open a dataset frame with depth and thermal_native/ to see it registered".to_owned()),
                Some(f) => register_preview(&calibration, &f).map(|rgba| (rgba, f.size)),
            };
            (flat, registered)
        }) {
            self.preview_job = Some((k, job));
        }
    }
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
        if window.busy_with_anything() || window.registration.running() {
            // Progress a few times a second; painting every frame would take the workers' cores.
            ctx.request_repaint_after(std::time::Duration::from_millis(250));
        }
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
        let has_calibration = self.dataset_calibration_file().is_some();
        for intent in self.calibration.ui(ctx, self.workbench.is_some(), has_calibration) {
            match intent {
                CalibrationIntent::FindCorners => {
                    let waker = self.waker();
                    self.calibration.start_detection(waker);
                }
                CalibrationIntent::ChooseFolder => self.ask_path(PathPurpose::CalibrationFolder),
                CalibrationIntent::ChooseSavePath => {
                    // The dataset the calibration is for, else the captures it came from.
                    let start = self.workbench.as_ref().map(|w| w.dataset().root().to_owned()).or_else(|| {
                        let folder = PathBuf::from(self.calibration.folder.trim());
                        folder.is_dir().then_some(folder)
                    });
                    self.ask_path_in(PathPurpose::SaveCalibration, start);
                }
                CalibrationIntent::SaveToDataset => {
                    if let Some(path) = self.dataset_calibration_path() {
                        if path.exists() {
                            self.calibration.confirm_replace = true;
                        } else {
                            self.save_calibration_to(path);
                        }
                    }
                }
                CalibrationIntent::ConfirmReplace => {
                    self.calibration.confirm_replace = false;
                    if let Some(path) = self.dataset_calibration_path() {
                        self.replace_dataset_calibration(path);
                    }
                }
                CalibrationIntent::CancelReplace => self.calibration.confirm_replace = false,
                CalibrationIntent::RegisterDataset => self.start_dataset_registration(),
                CalibrationIntent::CancelRegistration => self.calibration.registration.cancel(),
            }
        }
    }

    fn dataset_calibration_path(&self) -> Option<PathBuf> {
        self.workbench.as_ref().map(|w| w.dataset().root().join(crate::align::batch::DATASET_CALIBRATION_FILE))
    }

    /// Replaces the dataset's calibration.json, first keeping the old one as
    /// `calibration.previous.json` (the registered thermal was made with it).
    pub fn replace_dataset_calibration(&mut self, path: PathBuf) {
        let previous = path.with_file_name(PREVIOUS_CALIBRATION_FILE);
        if let Some(report) = &self.calibration.report
            && std::fs::read(&path).is_ok_and(|old| old == report.file_json().as_bytes())
        {
            // The same calibration: nothing to replace, nothing to keep.
            self.calibration.set_status(format!("{} already holds this calibration", path.display()), false);
            return;
        }
        let kept = std::fs::read(&path).and_then(|bytes| raster::write_file_atomic(&previous, &bytes));
        if let Err(e) = kept {
            self.set_error(format!("Calibration not saved: cannot keep the old one as {}: {e}", previous.display()));
            return;
        }
        self.save_calibration_to(path);
        if !self.calibration.status_is_error {
            let status = format!("{} (the previous one is kept as {})", self.calibration.status, previous.display());
            self.calibration.set_status(status, false);
            self.status = self.calibration.status.clone();
        }
    }

    /// Writes the solved calibration to `path` (atomically).
    pub fn save_calibration_to(&mut self, path: PathBuf) {
        let Some(report) = &self.calibration.report else {
            self.set_error("Nothing to save: the calibration is not solved");
            return;
        };
        match report.write(&path) {
            Ok(()) => {
                self.calibration.set_status(format!("Saved {}", path.display()), false);
                self.status = self.calibration.status.clone();
                // The alignment tools read the dataset's calibration again.
                self.align.forget_calibration();
            }
            Err(e) => {
                self.calibration.set_status(format!("Calibration not saved: {e}"), true);
                self.set_error(format!("Calibration not saved: {e}"));
            }
        }
    }
}

/// Where "Save as the dataset's calibration.json" keeps the file it replaces.
pub const PREVIOUS_CALIBRATION_FILE: &str = "calibration.previous.json";
