//! The Segment tool: click an object (Shift-click: not this), or drag a box, and a Segment-Anything-
//! style model outlines it; Enter paints the mask as the selected class (one undo step, through the
//! paint rule), Esc drops it. The encoder runs in the background when a frame opens and for the next
//! frame in the list, its embeddings kept in a bounded cache; each prompt runs the decoder in the
//! background too, the newest prompt winning. Jobs only send results; this module applies them.

use std::path::PathBuf;
use std::sync::Arc;

use egui::{Color32, Pos2, Stroke};

use super::settings::ThermalSource;
use super::{Tool, WorkbenchApp};
use crate::base::jobs::Job;
use crate::dataset::FrameData;
use crate::edit::workbench::Workbench;
use crate::predict::network::LoadOptions;
use crate::predict::segment::cache::{DEFAULT_BYTES, EmbeddingCache};
use crate::predict::segment::source::{self, ThermalRendering};
use crate::predict::segment::{Embedding, Prompt, SamModel, SegmentOn, Segmentation};

/// Which image of which frame an embedding is of.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EmbedKey {
    /// Dataset index of the frame.
    pub frame: usize,
    /// The image.
    pub image: ImageKind,
}

/// The image an embedding was computed from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ImageKind {
    /// RGB.
    Rgb,
    /// Thermal, rendered this way.
    Thermal(ThermalRendering),
}

type EmbedJob = Job<Result<Embedding, String>>;

/// A decoder run in flight: the prompt's generation and the job.
type DecodeJob = (u64, Job<Result<(Segmentation, f64), String>>);

/// The Segment tool's state.
pub struct SegmentState {
    /// The loaded model pair.
    pub model: Option<Arc<SamModel>>,
    load_job: Option<Job<Result<SamModel, String>>>,
    cache: EmbeddingCache<EmbedKey>,
    embed_job: Option<(EmbedKey, EmbedJob)>,
    /// Embeddings nobody waits for any more, still running (an encoder run cannot be stopped
    /// midway): no new one starts until they end, so moving through frames never runs several
    /// encoders at once; what they compute still goes into the cache.
    abandoned: Vec<(EmbedKey, EmbedJob)>,
    decode_job: Option<DecodeJob>,
    /// Prompt generation: a decoder answer for an older prompt is dropped.
    generation: u64,
    /// The prompt being built, on `frame`.
    pub prompt: Prompt,
    frame: Option<usize>,
    /// A prompt waits for its embeddings.
    pending: bool,
    drag_start: Option<(f32, f32)>,
    /// The frame after the current one in the list: (current, next).
    next_frame: Option<(usize, Option<usize>)>,
    /// Where a box drag is now (image pixels).
    pub drag_now: Option<(f32, f32)>,
    /// The newest answer for the current prompt.
    pub preview: Option<Segmentation>,
    texture: Option<(u64, egui::TextureHandle)>,
    /// What the tool is doing, for the panel.
    pub status: String,
    /// Decoder time of the last answer, milliseconds.
    pub last_decode_ms: Option<f64>,
    /// Encoder time of the last embedding, seconds.
    pub last_embed_s: Option<f64>,
}

impl Default for SegmentState {
    fn default() -> Self {
        Self {
            model: None,
            load_job: None,
            cache: EmbeddingCache::new(DEFAULT_BYTES),
            embed_job: None,
            abandoned: Vec::new(),
            decode_job: None,
            generation: 0,
            prompt: Prompt::default(),
            frame: None,
            pending: false,
            drag_start: None,
            next_frame: None,
            drag_now: None,
            preview: None,
            texture: None,
            status: String::new(),
            last_decode_ms: None,
            last_embed_s: None,
        }
    }
}

impl SegmentState {
    /// True while there is a prompt (Enter commits, Esc drops).
    pub fn has_prompt(&self) -> bool {
        !self.prompt.points.is_empty() || self.prompt.rect.is_some()
    }

    /// True while the encoder or decoder is running.
    pub fn is_busy(&self) -> bool {
        self.embed_job.is_some() || self.decode_job.is_some() || self.load_job.is_some() || !self.abandoned.is_empty()
    }

    /// Embeddings held in the cache.
    pub fn cached_embeddings(&self) -> usize {
        self.cache.len()
    }

    fn clear_prompt(&mut self) {
        self.prompt = Prompt::default();
        self.preview = None;
        self.texture = None;
        self.pending = false;
        self.decode_job = None;
        self.drag_start = None;
        self.drag_now = None;
        self.generation += 1;
    }
}

impl WorkbenchApp {
    /// The Segment tool's state (tests and scripts read it).
    pub fn segment_state(&self) -> &SegmentState {
        &self.segment
    }

    /// Runs the Segment tool's background work to the end: the model load, the embeddings wanted
    /// now and the decoder answer (tests; the GUI polls once per frame instead).
    pub fn wait_for_segment(&mut self) {
        for _ in 0..20_000 {
            self.segment_logic();
            if !self.segment.is_busy() && !self.segment.pending {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    }

    /// Chooses the Segment tool; loads the model when its files are known.
    pub fn select_segment_tool(&mut self) {
        self.tool = Tool::Segment;
        if self.segment.model.is_none() && self.segment.load_job.is_none() {
            if self.settings.segment.encoder.is_some() && self.settings.segment.decoder.is_some() {
                self.load_segment_model();
            } else {
                self.status = "Segment: choose the model's encoder and decoder (.onnx) in the tools panel".into();
            }
        }
    }

    /// An encoder or decoder file was chosen: remember it, and load the pair once both are known.
    pub fn segment_file_chosen(&mut self, encoder: bool, path: PathBuf) {
        if encoder {
            self.settings.segment.encoder = Some(path);
        } else {
            self.settings.segment.decoder = Some(path);
        }
        self.save_settings();
        if self.settings.segment.encoder.is_some() && self.settings.segment.decoder.is_some() {
            self.load_segment_model();
        }
    }

    /// Loads the encoder + decoder pair in the background.
    pub fn load_segment_model(&mut self) {
        let (encoder, decoder) = (self.settings.segment.encoder.clone(), self.settings.segment.decoder.clone());
        let options = LoadOptions {
            backend: self.settings.learn.network_backend,
            threads: 0,
            ort_library: self.settings.learn.ort_library.clone(),
        };
        self.segment.model = None;
        self.segment.cache.clear();
        self.segment.embed_job = None;
        self.segment.abandoned.clear();
        self.segment.clear_prompt();
        self.segment.status = "Loading the model…".into();
        match Job::spawn("sam-load", self.waker(), move |_, _| {
            crate::predict::segment::load_pair(encoder.as_deref(), decoder.as_deref(), &options)
                .map_err(|e| e.to_string())
        }) {
            Ok(job) => self.segment.load_job = Some(job),
            Err(e) => self.set_tool_error(e.to_string()),
        }
    }

    /// The thermal image as the model gets it: the plane the thermal pane shows (8-bit, or raw
    /// through the current window), in grey unless the user asked for the display palette.
    fn segment_thermal_rendering(&self) -> ThermalRendering {
        let palette = if self.settings.segment.grey_thermal {
            crate::render::thermal::Palette::WhiteHot
        } else {
            self.settings.palette
        };
        match self.settings.thermal_source {
            ThermalSource::Agc8 => ThermalRendering::Agc8 { palette },
            ThermalSource::Raw16 | ThermalSource::Celsius => {
                ThermalRendering::Raw16 { window: self.raw_window, palette }
            }
        }
    }

    fn segment_images(&self) -> Vec<ImageKind> {
        let thermal = ImageKind::Thermal(self.segment_thermal_rendering());
        match self.settings.segment.on {
            SegmentOn::Rgb => vec![ImageKind::Rgb],
            SegmentOn::Thermal => vec![thermal],
            SegmentOn::Both => vec![ImageKind::Rgb, thermal],
        }
    }

    /// The embeddings wanted now, most urgent first: the current frame's, then the next frame's
    /// in the list (when its images are decoded already).
    fn wanted_embeddings(&mut self) -> Vec<EmbedKey> {
        let Some(current) = self.workbench.as_ref().and_then(Workbench::current).map(|s| s.index()) else {
            return Vec::new();
        };
        let mut frames = vec![current];
        if self.settings.segment.prefetch_next {
            // The list order changes rarely; look it up once per frame shown.
            let next = match self.segment.next_frame {
                Some((c, next)) if c == current => next,
                _ => {
                    let visible = self.visible_frames();
                    let next = visible.iter().position(|&i| i == current).and_then(|p| visible.get(p + 1)).copied();
                    self.segment.next_frame = Some((current, next));
                    next
                }
            };
            if let Some(next) = next
                && self.workbench.as_ref().and_then(|w| w.cached_frame(next)).is_some()
            {
                frames.push(next);
            }
        }
        let images = self.segment_images();
        frames.into_iter().flat_map(|frame| images.iter().map(move |&image| EmbedKey { frame, image })).collect()
    }

    /// The decoded images of a frame: the current one's, or the cache's.
    fn frame_images(&self, frame: usize) -> Option<Arc<FrameData>> {
        let wb = self.workbench.as_ref()?;
        match wb.current() {
            Some(s) if s.index() == frame => Some(s.data().clone()),
            _ => wb.cached_frame(frame),
        }
    }

    /// Per-frame work: model loading, embeddings, decoder answers.
    pub(super) fn segment_logic(&mut self) {
        if let Some(job) = &mut self.segment.load_job
            && let Some(result) = job.poll()
        {
            self.segment.load_job = None;
            match result {
                Ok(model) => {
                    self.segment.status = format!("Model: {}", model.describe());
                    self.status = "Segment: click an object, Shift-click to exclude, drag a box".into();
                    self.segment.model = Some(Arc::new(model));
                    self.clear_error_if(|e| e.starts_with("Segment model"));
                }
                Err(e) => {
                    self.segment.status = "No model".into();
                    self.set_tool_error(format!("Segment model: {e}"));
                }
            }
        }
        let current = self.workbench.as_ref().and_then(Workbench::current).map(|s| s.index());
        if self.segment.frame.is_some() && self.segment.frame != current {
            self.segment.clear_prompt();
            self.segment.frame = None;
        }
        if let Some((key, job)) = &mut self.segment.embed_job
            && let Some(result) = job.poll()
        {
            let key = *key;
            self.segment.embed_job = None;
            match result {
                Ok(e) => {
                    self.segment.cache.insert(key, Arc::new(e));
                    self.segment.status = format!("{} embedding(s) ready", self.segment.cache.len());
                }
                Err(e) => {
                    self.segment.status = format!("Embedding failed: {e}");
                    self.segment.pending = false;
                }
            }
        }
        let mut finished = Vec::new();
        self.segment.abandoned.retain_mut(|(key, job)| match job.poll() {
            Some(result) => {
                finished.push((*key, result));
                false
            }
            None => !job.is_finished(),
        });
        for (key, result) in finished {
            if let Ok(e) = result {
                self.segment.cache.insert(key, Arc::new(e));
            }
        }
        if let Some((generation, job)) = &mut self.segment.decode_job
            && let Some(result) = job.poll()
        {
            let generation = *generation;
            self.segment.decode_job = None;
            if generation == self.segment.generation {
                match result {
                    Ok((answer, ms)) => {
                        self.segment.last_decode_ms = Some(ms);
                        self.status = format!(
                            "Segment: {} px, predicted IoU {:.2} ({ms:.0} ms) — Enter commits, Esc drops",
                            answer.area(),
                            answer.score
                        );
                        self.segment.preview = Some(answer);
                        self.segment.texture = None;
                    }
                    Err(e) => self.status = format!("Segment: {e}"),
                }
            }
        }
        if self.segment.model.is_none() || self.tool != Tool::Segment {
            return;
        }
        let wanted = self.wanted_embeddings();
        // Moving on abandons work nobody waits for any more: it is cancelled if it has not started.
        if let Some((key, _)) = &self.segment.embed_job
            && !wanted.contains(key)
            && let Some((key, job)) = self.segment.embed_job.take()
        {
            job.cancel();
            self.segment.abandoned.push((key, job));
        }
        if self.segment.embed_job.is_none()
            && self.segment.abandoned.is_empty()
            && let Some(key) = wanted.into_iter().find(|k| !self.segment.cache.contains(k))
            && let Some(data) = self.frame_images(key.frame)
        {
            self.start_embedding(key, data);
        }
        if self.segment.pending {
            self.start_decode();
        }
    }

    fn start_embedding(&mut self, key: EmbedKey, data: Arc<FrameData>) {
        let Some(model) = self.segment.model.clone() else { return };
        self.segment.status = format!(
            "Computing the {} embedding of frame {}…",
            match key.image {
                ImageKind::Rgb => "RGB",
                ImageKind::Thermal(_) => "thermal",
            },
            self.workbench.as_ref().and_then(|w| w.dataset().frames().get(key.frame)).map_or("", |f| f.name.as_str())
        );
        match Job::spawn("sam-embed", self.waker(), move |cancel, _| {
            let image = match key.image {
                ImageKind::Rgb => data.rgb.clone().ok_or("this frame has no RGB image")?,
                ImageKind::Thermal(rendering) => {
                    source::thermal_image(&data, rendering).ok_or("this frame has no thermal image")?
                }
            };
            if cancel.is_cancelled() {
                return Err("cancelled".into());
            }
            model.embed(&image).map_err(|e| e.to_string())
        }) {
            Ok(job) => self.segment.embed_job = Some((key, job)),
            Err(e) => self.set_tool_error(e.to_string()),
        }
    }

    /// Runs the decoder on the current prompt when its embeddings are ready (else waits for them).
    fn start_decode(&mut self) {
        let Some(model) = self.segment.model.clone() else { return };
        let Some(frame) = self.segment.frame else { return };
        let mut embeddings = Vec::new();
        for image in self.segment_images() {
            match self.segment.cache.get(&EmbedKey { frame, image }) {
                Some(e) => embeddings.push(e),
                None => {
                    self.segment.pending = true;
                    return;
                }
            }
        }
        self.segment.pending = false;
        let prompt = self.segment.prompt.clone();
        let generation = self.segment.generation;
        match Job::spawn("sam-decode", self.waker(), move |_, _| {
            let started = std::time::Instant::now();
            let refs: Vec<&Embedding> = embeddings.iter().map(Arc::as_ref).collect();
            let answer = model.segment(&refs, &prompt).map_err(|e| e.to_string())?;
            Ok((answer, started.elapsed().as_secs_f64() * 1e3))
        }) {
            Ok(job) => self.segment.decode_job = Some((generation, job)),
            Err(e) => self.set_tool_error(e.to_string()),
        }
    }

    /// The prompt changed: the previous answer becomes the mask input (when refining), then decode.
    fn prompt_changed(&mut self) {
        self.segment.generation += 1;
        self.segment.prompt.previous =
            if self.settings.segment.refine { self.segment.preview.as_ref().map(|p| p.low_res.clone()) } else { None };
        if self.segment.model.is_none() {
            self.status = "Segment: load a model first (tools panel)".into();
            return;
        }
        self.start_decode();
        if self.segment.pending {
            self.status = "Segment: computing the embedding; the mask follows".into();
        }
    }

    /// Adds a click at an image pixel: positive, or negative ("not this").
    pub fn segment_click(&mut self, pos_in_image: (f32, f32), positive: bool) {
        let Some(session) = self.workbench.as_ref().and_then(Workbench::current) else { return };
        let (w, h) = session.labels().size();
        let (x, y) = pos_in_image;
        if !(0.0..w as f32).contains(&x) || !(0.0..h as f32).contains(&y) {
            return;
        }
        self.segment.frame = Some(session.index());
        self.segment.prompt.points.push((x, y, positive));
        self.prompt_changed();
    }

    /// Sets the box from two corners in image pixels.
    pub fn segment_box(&mut self, a: (f32, f32), b: (f32, f32)) {
        let Some(session) = self.workbench.as_ref().and_then(Workbench::current) else { return };
        let (w, h) = session.labels().size();
        let clamp = |v: f32, max: u32| v.clamp(0.0, max as f32);
        let rect = [clamp(a.0.min(b.0), w), clamp(a.1.min(b.1), h), clamp(a.0.max(b.0), w), clamp(a.1.max(b.1), h)];
        if rect[2] - rect[0] < 2.0 || rect[3] - rect[1] < 2.0 {
            return;
        }
        self.segment.frame = Some(session.index());
        self.segment.prompt.rect = Some(rect);
        self.prompt_changed();
    }

    /// Drops the prompt and its preview (Esc).
    pub fn drop_segment_prompt(&mut self) {
        self.segment.clear_prompt();
        self.segment.frame = None;
        self.status = "Segment prompt dropped".into();
    }

    /// Paints the previewed mask as the selected class; one undo step (Enter).
    pub fn commit_segment(&mut self) {
        let Some(answer) = self.segment.preview.take() else {
            self.status = if self.segment.is_busy() {
                "Segment: the mask is still being computed".into()
            } else {
                "Segment: nothing to commit".into()
            };
            return;
        };
        let (class, rule) = (self.class, self.rule());
        let frame = self.segment.frame;
        let Some(s) = self.workbench.as_mut().and_then(Workbench::current_mut) else { return };
        if Some(s.index()) != frame {
            return;
        }
        let mask = answer.mask();
        let before = s.labels().pixels().iter().zip(&mask).filter(|&(&l, &m)| m && l == class).count();
        self.status = if s.paint_mask(&mask, class, &rule) {
            let now = s.labels().pixels().iter().zip(&mask).filter(|&(&l, &m)| m && l == class).count();
            format!("Segment: {} px painted as class {class} ({} px of the mask)", now - before, answer.area())
        } else {
            "Segment changed nothing (same class, protected, Preserve mode or thermal range)".into()
        };
        self.segment.clear_prompt();
        self.segment.frame = None;
    }

    pub(in crate::app) fn segment_input(
        &mut self,
        response: &egui::Response,
        shift: bool,
        to_image: impl Fn(Pos2) -> (f32, f32),
    ) {
        // The box starts where the button went down, not where the drag was recognised.
        if response.drag_started_by(egui::PointerButton::Primary)
            && let Some(pos) = response.ctx.input(|i| i.pointer.press_origin()).or(response.interact_pointer_pos())
        {
            self.segment.drag_start = Some(to_image(pos));
            self.segment.drag_now = self.segment.drag_start;
        }
        if response.dragged_by(egui::PointerButton::Primary)
            && let Some(pos) = response.interact_pointer_pos()
            && self.segment.drag_start.is_some()
        {
            self.segment.drag_now = Some(to_image(pos));
        }
        if response.drag_stopped()
            && let (Some(a), Some(b)) = (self.segment.drag_start.take(), self.segment.drag_now.take())
        {
            // A press that hardly moved is a click, not a box.
            if (a.0 - b.0).abs() < 3.0 && (a.1 - b.1).abs() < 3.0 {
                self.segment_click(a, !shift);
            } else {
                self.segment_box(a, b);
            }
        } else if response.clicked()
            && let Some(pos) = response.interact_pointer_pos()
        {
            self.segment_click(to_image(pos), !shift);
        }
    }

    pub(in crate::app) fn refresh_segment_texture(&mut self, ctx: &egui::Context) {
        let Some(wb) = &self.workbench else { return };
        let k = wb.dataset().classes().color_table()[self.class as usize];
        let Some(p) = &self.segment.preview else { return };
        let key = self.segment.generation * 256 + u64::from(self.class);
        if self.segment.texture.as_ref().is_some_and(|(g, _)| *g == key) {
            return;
        }
        let (h, w) = p.frame;
        let rgba: Vec<u8> =
            p.logits.iter().flat_map(|&v| if v > 0.0 { [k[0], k[1], k[2], 160] } else { [0, 0, 0, 0] }).collect();
        let image = egui::ColorImage::from_rgba_unmultiplied([w, h], &rgba);
        self.segment.texture = Some((key, ctx.load_texture("segment", image, egui::TextureOptions::NEAREST)));
    }

    /// Draws the Segment preview and its prompt (clicks, box) over a pane.
    pub(in crate::app) fn paint_segment_layer(&self, painter: &egui::Painter, image_rect: egui::Rect) {
        let Some((w, h)) = self.workbench.as_ref().and_then(|wb| wb.current()).map(|s| s.labels().size()) else {
            return;
        };
        if self.segment.frame.is_some() && self.segment.frame != self.workbench.as_ref().and_then(|w| w.current_index())
        {
            return;
        }
        let uv = egui::Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
        if let Some((_, tex)) = &self.segment.texture
            && self.segment.preview.is_some()
        {
            painter.image(tex.id(), image_rect, uv, Color32::WHITE);
        }
        let (sx, sy) = (image_rect.width() / w.max(1) as f32, image_rect.height() / h.max(1) as f32);
        let at = |x: f32, y: f32| image_rect.min + egui::vec2(x * sx, y * sy);
        for &(x, y, positive) in &self.segment.prompt.points {
            let c = at(x, y);
            let colour = if positive { Color32::from_rgb(40, 220, 80) } else { Color32::from_rgb(235, 50, 50) };
            painter.circle_filled(c, 6.0, Color32::from_black_alpha(180));
            painter.circle_filled(c, 4.5, colour);
            let arm = egui::vec2(3.0, 0.0);
            painter.line_segment([c - arm, c + arm], Stroke::new(1.5, Color32::WHITE));
            if positive {
                let up = egui::vec2(0.0, 3.0);
                painter.line_segment([c - up, c + up], Stroke::new(1.5, Color32::WHITE));
            }
        }
        let rect = match (self.segment.drag_start, self.segment.drag_now) {
            (Some(a), Some(b)) => Some([a.0.min(b.0), a.1.min(b.1), a.0.max(b.0), a.1.max(b.1)]),
            _ => self.segment.prompt.rect,
        };
        if let Some([x0, y0, x1, y1]) = rect {
            let r = egui::Rect::from_min_max(at(x0, y0), at(x1, y1));
            painter.rect_stroke(r, 0.0, Stroke::new(3.0, Color32::from_black_alpha(170)), egui::StrokeKind::Middle);
            painter.rect_stroke(r, 0.0, Stroke::new(1.5, Color32::from_rgb(255, 210, 0)), egui::StrokeKind::Middle);
        }
    }

    /// The Segment section of the tools panel (shown with the tool).
    pub(in crate::app) fn segment_tools_ui(&mut self, ui: &mut egui::Ui) {
        if self.tool != Tool::Segment {
            return;
        }
        let file = |p: &Option<PathBuf>, unset: &str| {
            p.as_ref().and_then(|p| p.file_name()).map_or(unset.to_owned(), |n| n.to_string_lossy().into_owned())
        };
        let mut choose = None;
        ui.horizontal(|ui| {
            ui.label("Encoder");
            let text = file(&self.settings.segment.encoder, "choose the encoder…");
            if ui.button(text).on_hover_text("The image encoder .onnx").clicked() {
                choose = Some(super::file_dialog::PathPurpose::SegmentEncoder);
            }
        });
        ui.horizontal(|ui| {
            ui.label("Decoder");
            let text = file(&self.settings.segment.decoder, "choose the decoder…");
            if ui.button(text).on_hover_text("The prompt decoder .onnx").clicked() {
                choose = Some(super::file_dialog::PathPurpose::SegmentDecoder);
            }
        });
        if let Some(purpose) = choose {
            self.ask_path(purpose);
        }
        let before = self.settings.segment.on;
        ui.horizontal(|ui| {
            egui::ComboBox::new("segment-on", "segment reads")
                .selected_text(self.settings.segment.on.label())
                .show_ui(ui, |ui| {
                    for on in SegmentOn::ALL {
                        ui.selectable_value(&mut self.settings.segment.on, on, on.label());
                    }
                })
                .response
                .on_hover_text(
                    "RGB or thermal (as the thermal pane shows it: palette, 8-bit or raw window), or both: \
                     two embeddings, the two masks' logits averaged, each weighted by its predicted IoU",
                );
        });
        if self.settings.segment.on != before && self.segment.has_prompt() {
            self.prompt_changed();
        }
        ui.checkbox(&mut self.settings.segment.refine, "Refine from the previous mask")
            .on_hover_text("Each new click or box feeds the last answer back as the decoder's mask input");
        ui.checkbox(&mut self.settings.segment.prefetch_next, "Embed the next frame ahead");
        ui.checkbox(&mut self.settings.segment.grey_thermal, "Thermal as grey for the model").on_hover_text(
            "White-hot grey whatever the display palette (recommended: a false-colour palette adds hue edges \
             at arbitrary temperatures); off: the palette shown",
        );
        if self.segment.load_job.is_some() {
            ui.horizontal(|ui| {
                ui.spinner();
                ui.label("Loading the model…");
            });
        } else if self.segment.model.is_none() {
            if ui.button("Load model").clicked() {
                self.load_segment_model();
            }
            ui.weak("Bring your own ONNX pair (docs/USER_GUIDE.md, Segment).");
        }
        // With a model, the same one-line rows whether or not a prompt is being made or an
        // embedding computed (long texts truncated, whole on hover), so that prompting never moves
        // the sections below (Class) under the pen.
        let with_model = self.segment.model.is_some() || self.segment.has_prompt();
        if with_model || self.segment.embed_job.is_some() || !self.segment.status.is_empty() {
            ui.horizontal(|ui| {
                ui.set_min_height(ui.spacing().interact_size.y);
                if self.segment.embed_job.is_some() {
                    ui.spinner();
                }
                ui.add(egui::Label::new(egui::RichText::new(&self.segment.status).weak()).truncate());
            });
        }
        if with_model {
            let one_line = |ui: &mut egui::Ui, text: egui::RichText| ui.add(egui::Label::new(text).truncate());
            match &self.segment.preview {
                Some(p) => one_line(ui, format!("{} px, predicted IoU {:.2}", p.area(), p.score).into()),
                None => one_line(ui, egui::RichText::new("no prompt yet").weak()),
            };
            let cached = self.segment.cache.len();
            match self.segment.last_decode_ms {
                Some(ms) => one_line(
                    ui,
                    egui::RichText::new(format!("last answer {ms:.0} ms; {cached} embedding(s) cached")).weak(),
                ),
                None => one_line(ui, egui::RichText::new(format!("{cached} embedding(s) cached")).weak()),
            };
            let has_prompt = self.segment.has_prompt();
            let mut out = None;
            ui.horizontal(|ui| {
                let why = "Click an object first";
                if ui.add_enabled(has_prompt, egui::Button::new("Commit (Enter)")).on_disabled_hover_text(why).clicked()
                {
                    out = Some(true);
                }
                if ui.add_enabled(has_prompt, egui::Button::new("Drop (Esc)")).on_disabled_hover_text(why).clicked() {
                    out = Some(false);
                }
            });
            match out {
                Some(true) => self.commit_segment(),
                Some(false) => self.drop_segment_prompt(),
                None => {}
            }
            ui.weak("Click an object; Shift-click what is not it; drag a box.");
        }
    }
}
