//! Is this frame aligned? The Alignment section of the right panel (the frame's edge-agreement
//! score, scoring every frame for a worst-first list, blink and swipe, and the verifier's
//! correction with a live preview) and what the Alignment check pane draws: RGB with the thermal's
//! edges over it, holes highlighted, a swipe divider to thermal with RGB's edges, blink on a key.
//! Scores and previews run as background jobs; a newer preview drops (cancels) the stale one.

use std::sync::Arc;

use egui::{Color32, ColorImage, Pos2, Rect, Stroke, TextureHandle, Vec2};

use super::WorkbenchApp;
use super::frame_list::Chip;
use super::settings::PaneContent;
use crate::align::score::{self, AlignmentScore};
use crate::align::{Calibration, Nudge, RegisterOptions, RegistrationMap, batch};
use crate::base::jobs::Job;
use crate::base::raster::{self, Gray8};
use crate::workflow::{Role, ops};

/// Colour of the thermal's edges drawn over RGB.
const THERMAL_EDGE: Color32 = Color32::from_rgb(255, 40, 220);
/// Colour of RGB's edges drawn over thermal.
const RGB_EDGE: Color32 = Color32::from_rgb(40, 230, 255);
/// Tint of thermal holes over RGB.
const HOLE_TINT: [u8; 4] = [255, 140, 0, 110];

type ScoreResult = Result<AlignmentScore, String>;
/// What the check pane shows: a frame, and the correction its preview was registered with.
type ShownKey = (usize, Option<Nudge>);
/// A preview: the thermal registered with the nudged calibration, and its score.
type PreviewResult = Result<(Gray8, ScoreResult), String>;

/// Textures of the Alignment check pane for one frame and thermal image.
struct AlignTextures {
    key: ShownKey,
    thermal_edges: TextureHandle,
    rgb_edges: TextureHandle,
    holes: TextureHandle,
    /// The preview thermal through the current palette (the layers' thermal otherwise).
    preview: Option<TextureHandle>,
}

/// The check pane's overlays as masks (255 / 1 = drawn), made by a background job.
struct EdgeMasks {
    thermal: Option<Gray8>,
    rgb: Option<Gray8>,
    holes: Option<Gray8>,
}

/// Alignment state of the app.
#[derive(Default)]
pub struct AlignState {
    /// Score of each frame (dataset order) once known.
    pub scores: Vec<Option<ScoreResult>>,
    all_job: Option<Job<Vec<(usize, ScoreResult)>>>,
    current_job: Option<(usize, Job<ScoreResult>)>,
    /// The frame list shows the worst-aligned frames first.
    pub worst_first: bool,
    /// The Alignment check pane shows thermal instead of RGB (blink).
    pub blink: bool,
    /// The swipe divider, as a fraction of the image width (None: no swipe).
    pub swipe: Option<f32>,
    dragging_divider: bool,
    textures: Option<AlignTextures>,
    masks_job: Option<(ShownKey, Job<EdgeMasks>)>,
    /// The correction being edited, for `nudge_frame`.
    pub nudge: Nudge,
    nudge_frame: Option<usize>,
    preview: Option<(usize, Nudge, Gray8, ScoreResult)>,
    preview_job: Option<(usize, Nudge, Job<PreviewResult>)>,
    /// The dataset's calibration.json, read once per dataset.
    calibration: Option<(std::path::PathBuf, Result<Arc<Calibration>, String>)>,
    /// What the section did last.
    pub status: String,
}

impl AlignState {
    /// Drops every score (and the jobs computing them): the files they were computed from
    /// changed, or another dataset is open. Frames are scored again as they are shown.
    pub fn forget_scores(&mut self) {
        self.scores.iter_mut().for_each(|s| *s = None);
        self.all_job = None;
        self.current_job = None;
        self.preview = None;
        self.preview_job = None;
        self.textures = None;
        self.masks_job = None;
        self.status.clear();
    }

    /// Forgets everything of the dataset that was open (its scores, calibration and shown frame).
    pub fn forget_dataset(&mut self) {
        self.forget_scores();
        self.scores.clear();
        self.calibration = None;
        self.nudge_frame = None;
    }

    /// Drops the cached calibration so that the next use reads the dataset's file again (after a
    /// new one was saved there).
    pub fn forget_calibration(&mut self) {
        self.calibration = None;
    }

    /// The frame list's alignment tag of frame `i`: how far off it looks, when it does.
    pub fn tag(&self, i: usize) -> String {
        match self.scores.get(i).and_then(Option::as_ref) {
            Some(Ok(s)) if s.misalignment_px() >= 2.0 => format!(" off {:.0} px", s.misalignment_px()),
            _ => String::new(),
        }
    }

    /// The preview score of `frame`, if a preview with a score is shown.
    fn preview_score(&self, frame: usize) -> Option<&ScoreResult> {
        self.preview.as_ref().filter(|p| p.0 == frame).map(|p| &p.3)
    }
}

/// Moving the registered thermal by `shift` RGB pixels is about a thermal principal-point shift of
/// `-shift * f_thermal / f_rgb` (a projection moves with the principal point).
pub fn nudge_for_shift(calib: &Calibration, shift: (f32, f32), base: Nudge) -> Nudge {
    let (sx, sy) = (f64::from(shift.0), f64::from(shift.1));
    Nudge {
        dx: (base.dx - sx * calib.thermal.fx / calib.rgb.fx).clamp(-40.0, 40.0),
        dy: (base.dy - sy * calib.thermal.fy / calib.rgb.fy).clamp(-40.0, 40.0),
        roll_deg: base.roll_deg,
    }
}

impl WorkbenchApp {
    /// Alignment state (tests).
    pub fn alignment(&self) -> &AlignState {
        &self.align
    }

    /// Alignment state, mutable (tests).
    pub fn alignment_mut(&mut self) -> &mut AlignState {
        &mut self.align
    }

    /// The dataset's calibration (its root's calibration.json), read once.
    fn calibration(&mut self) -> Option<Result<Arc<Calibration>, String>> {
        let root = self.workbench.as_ref()?.dataset().root().to_owned();
        if self.align.calibration.as_ref().is_none_or(|(r, _)| *r != root) {
            let path = root.join(batch::DATASET_CALIBRATION_FILE);
            let read = if path.exists() {
                Calibration::read(&path).map(Arc::new).map_err(|e| e.to_string())
            } else {
                Err(format!("no {} at the dataset root", batch::DATASET_CALIBRATION_FILE))
            };
            self.align.calibration = Some((root, read));
        }
        self.align.calibration.as_ref().map(|(_, c)| c.clone())
    }

    /// Starts scoring every frame in the background.
    pub fn score_all_frames(&mut self) {
        let Some(wb) = &self.workbench else { return };
        let dataset = wb.dataset().clone();
        let frames: Vec<usize> = (0..dataset.frames().len()).collect();
        match Job::spawn("align-score", self.waker(), move |cancel, progress| {
            score::score_frames(&dataset, &frames, cancel, progress)
        }) {
            Ok(job) => {
                self.align.all_job = Some(job);
                self.align.status = "Scoring every frame…".into();
            }
            Err(e) => self.set_error(e.to_string()),
        }
    }

    /// Waits for the scoring of every frame (tests).
    pub fn wait_for_alignment_scores(&mut self) {
        if let Some(job) = self.align.all_job.take()
            && let Some(scores) = job.wait()
        {
            self.take_scores(scores);
        }
        if let Some((i, job)) = self.align.current_job.take()
            && let Some(s) = job.wait()
            && let Some(slot) = self.align.scores.get_mut(i)
        {
            *slot = Some(s);
        }
        if let Some((i, nudge, job)) = self.align.preview_job.take()
            && let Some(result) = job.wait()
        {
            self.take_preview(i, nudge, result);
        }
    }

    fn take_scores(&mut self, scores: Vec<(usize, ScoreResult)>) {
        let failed = scores.iter().filter(|(_, s)| s.is_err()).count();
        let n = scores.len();
        for (i, s) in scores {
            if let Some(slot) = self.align.scores.get_mut(i) {
                *slot = Some(s);
            }
        }
        self.align.status = format!(
            "Scored {} frames{}",
            n - failed,
            if failed > 0 { format!(", {failed} could not be") } else { String::new() }
        );
    }

    fn take_preview(&mut self, index: usize, nudge: Nudge, result: PreviewResult) {
        match result {
            Ok((thermal, score)) => self.align.preview = Some((index, nudge, thermal, score)),
            Err(e) => self.align.status = format!("Preview failed: {e}"),
        }
    }

    /// Per-frame alignment logic: follow frame changes, score the current frame, collect jobs,
    /// start a preview when the correction changed.
    pub(super) fn align_logic(&mut self) {
        let Some(wb) = &self.workbench else { return };
        let frames = wb.dataset().frames().len();
        if self.align.scores.len() != frames {
            self.align.scores = vec![None; frames];
            self.align.all_job = None;
            self.align.current_job = None;
        }
        let current = wb.current_index();
        if current != self.align.nudge_frame {
            self.align.nudge_frame = current;
            self.align.nudge = self.review.record.as_ref().and_then(|r| r.alignment).unwrap_or_default();
            self.align.preview = None;
            self.align.preview_job = None;
            self.align.textures = None;
            self.align.masks_job = None;
        }
        if let Some(job) = &mut self.align.all_job
            && let Some(scores) = job.poll()
        {
            self.align.all_job = None;
            self.take_scores(scores);
        }
        if let Some((i, job)) = &mut self.align.current_job
            && let Some(s) = job.poll()
        {
            let i = *i;
            self.align.current_job = None;
            if let Some(slot) = self.align.scores.get_mut(i) {
                *slot = Some(s);
            }
        }
        if let Some((i, nudge, job)) = &mut self.align.preview_job
            && let Some(result) = job.poll()
        {
            let (i, nudge) = (*i, *nudge);
            self.align.preview_job = None;
            self.take_preview(i, nudge, result);
        }
        self.score_current_frame();
        self.start_preview_if_changed();
    }

    /// Scores the open frame in the background the first time it is shown.
    fn score_current_frame(&mut self) {
        let Some(session) = self.workbench.as_ref().and_then(|w| w.current()) else { return };
        let i = session.index();
        if self.align.scores.get(i).is_none_or(Option::is_some) || self.align.current_job.is_some() {
            return;
        }
        if self.align.all_job.is_some() {
            return;
        }
        let data = session.data().clone();
        let name =
            self.workbench.as_ref().and_then(|w| w.dataset().frames().get(i)).map_or(String::new(), |f| f.name.clone());
        match Job::spawn("align-score-frame", self.waker(), move |_, _| match (&data.rgb, &data.thermal) {
            (Some(rgb), Some(t)) => score::alignment_score(rgb, t).map_err(|e| format!("{name}: {e}")),
            _ => Err(format!("{name}: needs both RGB and thermal")),
        }) {
            Ok(job) => self.align.current_job = Some((i, job)),
            Err(e) => self.set_error(e.to_string()),
        }
    }

    /// What the correction editor needs and the current frame lacks, if anything.
    fn correction_blocker(&mut self) -> Option<String> {
        let calib = self.calibration();
        let wb = self.workbench.as_ref()?;
        let session = wb.current()?;
        let entry = wb.dataset().frames().get(session.index())?;
        if let Some(Err(e)) = calib {
            return Some(format!("Correction needs the rig's calibration: {e}"));
        }
        if batch::native_files(wb.dataset(), entry).0.is_none() {
            return Some(format!("Correction needs this frame's native thermal ({}/)", batch::THERMAL_NATIVE));
        }
        if session.data().depth.is_none() {
            return Some("Correction needs this frame's depth (depth/)".into());
        }
        None
    }

    /// Starts registering the open frame with the edited correction when it differs from what the
    /// preview (or, with no preview, the saved correction) shows.
    fn start_preview_if_changed(&mut self) {
        let Some(i) = self.workbench.as_ref().and_then(|w| w.current_index()) else { return };
        let nudge = self.align.nudge;
        let saved = self.review.record.as_ref().and_then(|r| r.alignment).unwrap_or_default();
        let shown = match (&self.align.preview, &self.align.preview_job) {
            (_, Some((j, n, _))) if *j == i => *n,
            (Some((j, n, _, _)), _) if *j == i => *n,
            _ => saved,
        };
        if nudge == shown || !nudge.is_valid() || self.correction_blocker().is_some() {
            return;
        }
        let Some(Ok(calib)) = self.calibration() else { return };
        let Some(wb) = &self.workbench else { return };
        let Some(session) = wb.current() else { return };
        let Some(entry) = wb.dataset().frames().get(i) else { return };
        let (Some(native), _) = batch::native_files(wb.dataset(), entry) else { return };
        let data = session.data().clone();
        let job = Job::spawn("align-preview", self.waker(), move |cancel, _| -> PreviewResult {
            let depth = data.depth.as_ref().ok_or("no depth")?;
            let nudged = nudge.apply(&calib);
            let map = RegistrationMap::for_calibration(&nudged, depth, "depth", &RegisterOptions::default())
                .map_err(|e| e.to_string())?;
            if cancel.is_cancelled() {
                return Err("cancelled".into());
            }
            let thermal = raster::read_gray8(&native).map_err(|e| e.to_string())?;
            let registered = map.apply_u8(&thermal, &native.display().to_string()).map_err(|e| e.to_string())?;
            let s = data.rgb.as_ref().map_or(Err("no RGB".to_owned()), |rgb| {
                score::alignment_score(rgb, &registered).map_err(|e| e.to_string())
            });
            Ok((registered, s))
        });
        match job {
            Ok(job) => self.align.preview_job = Some((i, nudge, job)),
            Err(e) => self.set_error(e.to_string()),
        }
    }

    /// Saves the edited correction in the frame's review record and re-registers the frame's
    /// thermal with it (verifiers only).
    pub fn save_correction(&mut self) {
        let (Some(user), Some(i)) =
            (self.user().map(str::to_owned), self.workbench.as_ref().and_then(|w| w.current_index()))
        else {
            return;
        };
        if let Some(why) = self.correction_blocker() {
            self.set_error(why);
            return;
        }
        let Some(Ok(calib)) = self.calibration() else { return };
        let nudge = self.align.nudge;
        let Some(wb) = self.workbench.as_mut() else { return };
        if let Err(e) = ops::record_alignment(wb.dataset(), i, &user, self.settings.role, Some(nudge)) {
            self.set_error(format!("Correction not saved: {e}"));
            return;
        }
        let mut failure = None;
        match batch::register_one(wb.dataset(), i, &nudge.apply(&calib)) {
            Ok(written) => {
                self.status = format!("Correction {} saved; re-registered {written}", nudge.describe());
            }
            Err(e) => failure = Some(format!("Correction saved, but re-registering failed: {e}")),
        }
        if let Err(e) = wb.reload_current_images() {
            failure = Some(format!("{e}"));
        }
        if let Some(text) = failure {
            self.set_error(text);
        }
        self.layers = None;
        self.align.textures = None;
        self.align.preview = None;
        if let Some(slot) = self.align.scores.get_mut(i) {
            *slot = None;
        }
        self.reload_review();
    }

    /// The Alignment section of the right panel, collapsible; open at first for verifiers, whose
    /// check it is.
    pub(super) fn alignment_ui(&mut self, ui: &mut egui::Ui) {
        let Some(i) = self.workbench.as_ref().and_then(|w| w.current_index()) else { return };
        egui::CollapsingHeader::new(egui::RichText::new("Alignment").heading())
            .id_salt("alignment-section")
            .default_open(self.settings.role == Role::Verifier)
            .show(ui, |ui| self.alignment_body(ui, i));
    }

    fn alignment_body(&mut self, ui: &mut egui::Ui, i: usize) {
        let line = match (self.align.preview_score(i), self.align.scores.get(i).and_then(Option::as_ref)) {
            (Some(Ok(p)), Some(Ok(s))) => format!("{}\nwith the correction: {}", s.describe(), p.describe()),
            (_, Some(Ok(s))) => s.describe(),
            (_, Some(Err(e))) => format!("Not scored: {e}"),
            (_, None) => "Scoring this frame…".into(),
        };
        ui.label(line).on_hover_text(
            "Edge agreement: correlation of RGB and thermal edges (1 = the same outlines). \
             A frame that scores better shifted is misregistered by that shift.",
        );
        ui.horizontal_wrapped(|ui| {
            match &self.align.all_job {
                Some(job) => {
                    ui.add(egui::ProgressBar::new(job.progress().fraction()).desired_width(120.0).text("scoring"));
                }
                None => {
                    if ui
                        .button("Score all frames")
                        .on_hover_text("Score every frame of the dataset, for a worst-first list")
                        .clicked()
                    {
                        self.score_all_frames();
                    }
                }
            }
            ui.checkbox(&mut self.align.worst_first, "Worst aligned first");
        });
        ui.horizontal_wrapped(|ui| {
            let blink = super::Command::BlinkAlignment;
            if ui
                .selectable_label(self.align.blink, format!("Blink ({})", blink.shortcut_text()))
                .on_hover_text(blink.help())
                .clicked()
            {
                self.apply(blink);
            }
            let mut swipe = self.align.swipe.is_some();
            if ui
                .checkbox(&mut swipe, "Swipe")
                .on_hover_text("A divider in the Alignment check pane: RGB left, thermal right; drag it")
                .changed()
            {
                self.align.swipe = swipe.then_some(0.5);
            }
            if !self.settings.visible_panes().contains(&PaneContent::AlignmentCheck)
                && ui.small_button("Show check pane").clicked()
            {
                self.settings.set_pane(0, PaneContent::AlignmentCheck);
            }
        });
        ui.label("Correction (verifier)");
        if let Some(why) = self.correction_blocker() {
            ui.weak(why);
        } else {
            let before = self.align.nudge;
            ui.horizontal_wrapped(|ui| {
                ui.add(
                    egui::DragValue::new(&mut self.align.nudge.dx)
                        .speed(0.1)
                        .range(-40.0..=40.0)
                        .prefix("dx ")
                        .suffix(" px"),
                );
                ui.add(
                    egui::DragValue::new(&mut self.align.nudge.dy)
                        .speed(0.1)
                        .range(-40.0..=40.0)
                        .prefix("dy ")
                        .suffix(" px"),
                );
                ui.add(
                    egui::DragValue::new(&mut self.align.nudge.roll_deg)
                        .speed(0.02)
                        .range(-10.0..=10.0)
                        .max_decimals(2)
                        .prefix("roll ")
                        .suffix(" deg"),
                );
            });
            let saved = self.review.record.as_ref().and_then(|r| r.alignment).unwrap_or_default();
            // The shift is measured on what is shown: the preview (made with its correction) or
            // the registered file (made with the saved one).
            let (best, base) = match self.align.preview.as_ref().filter(|p| p.0 == i) {
                Some((_, n, _, score)) => (score.as_ref().ok().copied(), *n),
                None => {
                    (self.align.scores.get(i).and_then(Option::as_ref).and_then(|s| s.as_ref().ok()).copied(), saved)
                }
            };
            let best = best.filter(|s| s.clear_peak);
            let verifier = self.settings.role == Role::Verifier && self.user().is_some();
            ui.horizontal_wrapped(|ui| {
                if let Some(best) = best
                    && best.misalignment_px() >= 1.0
                    && ui
                        .button("Use best shift")
                        .on_hover_text("Set dx, dy to the shift where the edges agree best")
                        .clicked()
                    && let Some(Ok(calib)) = self.calibration()
                {
                    self.align.nudge = nudge_for_shift(&calib, best.shift, base);
                }
                if ui.button("Reset").on_hover_text("Back to the saved correction").clicked() {
                    self.align.nudge = saved;
                }
                let save = ui.add_enabled(verifier && self.align.nudge != saved, egui::Button::new("Save correction"));
                let save = if verifier {
                    save
                } else {
                    save.on_disabled_hover_text("Corrections are a verifier's: switch role")
                };
                if save.on_hover_text("Record it in the frame's review and re-register its thermal").clicked() {
                    self.save_correction();
                }
            });
            if self.align.nudge != before {
                self.align.status.clear();
            }
            if self.align.preview_job.is_some() {
                ui.weak("Re-registering the preview…");
            }
            if !saved.is_identity() {
                ui.weak(format!("Saved: {}", saved.describe()));
            }
        }
        if !self.align.status.is_empty() {
            ui.weak(&self.align.status);
        }
    }

    /// Orders the visible frames worst-aligned first, when asked and scores exist.
    pub(super) fn align_order(&self, frames: &mut Vec<usize>) {
        if !self.align.worst_first {
            return;
        }
        let scores = &self.align.scores;
        let known = |i: usize| scores.get(i).and_then(Option::as_ref).and_then(|s| s.as_ref().ok()).copied();
        let order = score::worst_first(frames.iter().map(|&i| (i, known(i))));
        *frames = order;
    }

    /// The alignment chip in force, if any.
    pub(super) fn align_chips(&self) -> Vec<(Chip, String)> {
        if self.align.worst_first { vec![(Chip::AlignOrder, "worst aligned first".into())] } else { Vec::new() }
    }

    /// Handles a drag of the swipe divider in an Alignment check pane; true when it took the input.
    pub(super) fn divider_input(&mut self, ui: &egui::Ui, response: &egui::Response, rect: Rect) -> bool {
        let Some(fraction) = self.align.swipe else { return false };
        let Some((_, layers)) = &self.layers else { return false };
        let size = layers.size();
        let x = self.view.screen_from_image(rect, Vec2::new(fraction * size.x, 0.0)).x;
        let near = |p: Pos2| (p.x - x).abs() <= 8.0 && rect.contains(p);
        let (pressed, down) = ui.input(|i| (i.pointer.primary_pressed(), i.pointer.primary_down()));
        if pressed && ui.input(|i| i.pointer.press_origin()).is_some_and(near) && response.hovered() {
            self.align.dragging_divider = true;
        }
        if !self.align.dragging_divider {
            if response.hover_pos().is_some_and(near) {
                ui.ctx().set_cursor_icon(egui::CursorIcon::ResizeHorizontal);
            }
            return false;
        }
        if !down {
            self.align.dragging_divider = false;
            return true;
        }
        if let Some(p) = ui.input(|i| i.pointer.latest_pos()) {
            let image_x = self.view.image_from_screen(rect, p).x;
            self.align.swipe = Some((image_x / size.x).clamp(0.0, 1.0));
        }
        true
    }

    /// Builds the Alignment check pane's textures for the shown frame and thermal when needed: the
    /// edge masks (tens of milliseconds at 1280x720) are found by a background job, the textures
    /// made from them here; until then the pane shows its image without the overlays.
    pub(super) fn refresh_align_textures(&mut self, ctx: &egui::Context) {
        if !self.settings.visible_panes().contains(&PaneContent::AlignmentCheck) {
            return;
        }
        let Some(session) = self.workbench.as_ref().and_then(|w| w.current()) else { return };
        let i = session.index();
        let preview = self.align.preview.as_ref().filter(|p| p.0 == i);
        let key = (i, preview.map(|p| p.1));
        if self.align.textures.as_ref().is_some_and(|t| t.key == key) {
            return;
        }
        let finished = match &mut self.align.masks_job {
            Some((k, job)) if *k == key => job.poll(),
            _ => {
                let data = session.data().clone();
                let preview_thermal = preview.map(|p| p.2.clone());
                let job = Job::spawn("align-edges", self.waker(), move |_, _| {
                    let thermal = preview_thermal.as_ref().or(data.thermal.as_ref());
                    let holes = thermal.map(|t| {
                        Gray8::from_pixels(
                            t.width(),
                            t.height(),
                            t.pixels().iter().map(|&v| u8::from(v == 0)).collect(),
                        )
                        .unwrap_or_else(|| Gray8::filled(t.width(), t.height(), 0))
                    });
                    EdgeMasks {
                        thermal: thermal.map(score::edge_mask_gray),
                        rgb: data.rgb.as_ref().map(score::edge_mask_rgb),
                        holes,
                    }
                });
                match job {
                    Ok(job) => self.align.masks_job = Some((key, job)),
                    Err(e) => {
                        let text = e.to_string();
                        self.set_error(text);
                        return;
                    }
                }
                None
            }
        };
        let Some(masks) = finished else { return };
        self.align.masks_job = None;
        let data = session.data();
        let (w, h) = (data.width as usize, data.height as usize);
        let mask_image = |mask: Option<&Gray8>, color: Color32| {
            let pixels = match mask {
                Some(m) if m.size() == (w as u32, h as u32) => {
                    m.pixels().iter().map(|&v| if v != 0 { color } else { Color32::TRANSPARENT }).collect()
                }
                _ => vec![Color32::TRANSPARENT; w * h],
            };
            ColorImage::new([w, h], pixels)
        };
        let [r, g, b, a] = HOLE_TINT;
        let hole_color = Color32::from_rgba_unmultiplied(r, g, b, a);
        let preview_texture = preview.map(|p| {
            let mut rgba = vec![0u8; w * h * 4];
            let style = crate::render::thermal::ThermalStyle { palette: self.settings.palette, ..Default::default() };
            crate::render::thermal::render_gray8(&p.2, &style, &mut rgba);
            ctx.load_texture("align-preview", ColorImage::from_rgba_unmultiplied([w, h], &rgba), TEXTURE_OPTIONS)
        });
        self.align.textures = Some(AlignTextures {
            key,
            thermal_edges: ctx.load_texture(
                "align-thermal-edges",
                mask_image(masks.thermal.as_ref(), THERMAL_EDGE),
                TEXTURE_OPTIONS,
            ),
            rgb_edges: ctx.load_texture("align-rgb-edges", mask_image(masks.rgb.as_ref(), RGB_EDGE), TEXTURE_OPTIONS),
            holes: ctx.load_texture("align-holes", mask_image(masks.holes.as_ref(), hole_color), TEXTURE_OPTIONS),
            preview: preview_texture,
        });
    }

    /// Draws the Alignment check pane's image: RGB with thermal edges and holes (or, blinking,
    /// thermal with RGB edges), split at the swipe divider when it is on.
    pub(super) fn paint_alignment_pane(&self, painter: &egui::Painter, rect: Rect) {
        let (Some((_, layers)), Some(t)) = (&self.layers, &self.align.textures) else { return };
        let size = layers.size();
        let thermal_tex = t.preview.as_ref().or(layers.texture(PaneContent::Thermal));
        let rgb_tex = layers.texture(PaneContent::Rgb);
        let (left, right) = if self.align.blink { (thermal_tex, rgb_tex) } else { (rgb_tex, thermal_tex) };
        let split = self.align.swipe.unwrap_or(1.0);
        let image_rect = |u0: f32, u1: f32| {
            Rect::from_min_max(
                self.view.screen_from_image(rect, Vec2::new(u0 * size.x, 0.0)),
                self.view.screen_from_image(rect, Vec2::new(u1 * size.x, size.y)),
            )
        };
        let uv = |u0: f32, u1: f32| Rect::from_min_max(Pos2::new(u0, 0.0), Pos2::new(u1, 1.0));
        // Left of the divider: the base image with the other modality's edges (and holes over RGB).
        let parts = [(0.0, split, left, self.align.blink), (split, 1.0, right, !self.align.blink)];
        for (u0, u1, base, showing_thermal) in parts {
            if u1 <= u0 {
                continue;
            }
            let (r, uvr) = (image_rect(u0, u1), uv(u0, u1));
            if let Some(tex) = base {
                painter.image(tex.id(), r, uvr, Color32::WHITE);
            }
            if showing_thermal {
                painter.image(t.rgb_edges.id(), r, uvr, Color32::WHITE);
            } else {
                painter.image(t.holes.id(), r, uvr, Color32::WHITE);
                painter.image(t.thermal_edges.id(), r, uvr, Color32::WHITE);
            }
        }
        if let Some(f) = self.align.swipe {
            let top = self.view.screen_from_image(rect, Vec2::new(f * size.x, 0.0));
            let bottom = self.view.screen_from_image(rect, Vec2::new(f * size.x, size.y));
            painter.line_segment([top, bottom], Stroke::new(3.0, Color32::from_black_alpha(180)));
            painter.line_segment([top, bottom], Stroke::new(1.5, Color32::WHITE));
            let mid = Pos2::new(top.x, rect.center().y.clamp(top.y, bottom.y));
            painter.rect_filled(Rect::from_center_size(mid, Vec2::new(10.0, 28.0)), 3.0, Color32::WHITE);
        }
        let legend = if self.align.blink {
            "thermal, RGB edges in cyan"
        } else if self.align.swipe.is_some() {
            "RGB with thermal edges (magenta) and holes (orange) | thermal with RGB edges (cyan)"
        } else {
            "RGB with thermal edges (magenta), holes in orange"
        };
        painter.text(
            rect.left_bottom() + Vec2::new(6.0, -6.0),
            egui::Align2::LEFT_BOTTOM,
            legend,
            egui::FontId::proportional(12.0),
            Color32::from_gray(230),
        );
    }
}

const TEXTURE_OPTIONS: egui::TextureOptions = egui::TextureOptions {
    magnification: egui::TextureFilter::Nearest,
    minification: egui::TextureFilter::Linear,
    wrap_mode: egui::TextureWrapMode::ClampToEdge,
    mipmap_mode: None,
};
