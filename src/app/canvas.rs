//! The canvas: the panes side by side under one shared view, their display layers, pointer input
//! per tool (strokes, fill, polygon, wand, issue pins, pan, zoom, window / level), what each pane
//! draws over the image, and the pixel inspector.

use egui::{Color32, Key, Pos2, Rect, Sense, Stroke, Vec2};

use super::settings::{PaneContent, ThermalSource};
use super::view::{Layers, ThermalKey, ViewTransform};
use super::{Tool, WorkbenchApp};
use crate::dataset::DEPTH_UNITS_PER_METRE;
use crate::edit::workbench::Workbench;
use crate::render::overlay::OverlayStyle;
use crate::render::thermal::Window16;

/// Frame index and the two percentiles' bits: what a cached stretch window depends on.
pub(super) type StretchKey = (usize, u32, u32);

/// Transient pointer state of a pane.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct PointerState {
    /// Pane a brush stroke is in progress in.
    pub(super) painting: Option<usize>,
    pub(super) panning: bool,
    pub(super) windowing: Option<(Pos2, Window16)>,
    /// Right-drag on the °C display: where it started and the range then.
    pub(super) windowing_celsius: Option<(Pos2, (f32, f32))>,
}

impl WorkbenchApp {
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
            if let Some(c) = d.celsius.as_ref().map(|table| table.get(t)).filter(|c| t != 0 && c.is_finite()) {
                parts.push(format!("{c:.2} °C"));
            }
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

    fn thermal_key(&self) -> ThermalKey {
        ThermalKey {
            palette: self.settings.palette,
            source: self.settings.thermal_source,
            window: self.raw_window.or_else(|| self.percentile_window()),
            fill_holes: self.settings.fill_holes,
            celsius: self.celsius_range(),
        }
    }

    /// True when the current frame has temperatures (a radiometric camera file).
    pub fn current_has_celsius(&self) -> bool {
        self.workbench.as_ref().and_then(Workbench::current).is_some_and(|s| s.data().celsius.is_some())
    }

    /// The °C range of the temperature display: the chosen one, else the percentile stretch's.
    pub fn celsius_range(&self) -> Option<(f32, f32)> {
        if self.settings.thermal_source != ThermalSource::Celsius {
            return None;
        }
        if let Some([lo, hi]) = self.settings.celsius_range {
            return Some((lo.min(hi), hi.max(lo + 0.1)));
        }
        let session = self.workbench.as_ref()?.current()?;
        let table = session.data().celsius.as_ref()?;
        let w = self.percentile_window()?;
        let (lo, hi) = (table.get(w.lo), table.get(w.hi));
        (lo.is_finite() && hi.is_finite()).then_some((lo, hi.max(lo + 0.1)))
    }

    /// The percentile window of the current frame's raw thermal, computed once per frame and
    /// percentile pair (a 64 Ki-bin histogram is too much work to repeat every repaint).
    pub(super) fn percentile_window(&self) -> Option<Window16> {
        if self.settings.thermal_source == ThermalSource::Agc8 {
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
        let w = crate::render::thermal::percentile_window(
            raw,
            self.settings.stretch_low_pct,
            self.settings.stretch_high_pct,
        );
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

    pub(super) fn panes_ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        self.refresh_layers(&ctx);
        let Some(wb) = &self.workbench else {
            ui.centered_and_justified(|ui| {
                ui.label("Open a dataset: File > Open dataset… (Ctrl+O), or drop a folder here")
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
        let full = ui.available_rect_before_wrap();
        let header = 24.0;
        let mut pane_rects = Vec::new();
        for (i, [x, y, w, h]) in self.settings.layout.cells(full.width(), full.height(), 6.0).into_iter().enumerate() {
            let cell = Rect::from_min_size(full.min + Vec2::new(x, y), Vec2::new(w, h));
            let header_rect = Rect::from_min_size(cell.min, Vec2::new(cell.width(), header));
            let rect = Rect::from_min_max(Pos2::new(cell.left(), cell.top() + header), cell.max);
            let mut content = self.settings.pane(i);
            ui.scope_builder(egui::UiBuilder::new().max_rect(header_rect), |ui| {
                egui::ComboBox::new(("pane", i), format!("pane {}", i + 1))
                    .selected_text(content.label())
                    .width(170.0)
                    .show_ui(ui, |ui| {
                        for c in PaneContent::ALL {
                            ui.selectable_value(&mut content, c, c.label());
                        }
                    });
            });
            self.settings.set_pane(i, content);
            self.widget_map.note_rect(&format!("{} pane", content.label()), rect);
            pane_rects.push((rect, content));
        }
        // A frame of another size than the last one fitted (camera folders mix sizes) is fitted
        // again, as a changed pane size is.
        let other_size = self.fitted_image.is_some_and(|s| s != image_size);
        if let Some((r, _)) = pane_rects.first()
            && (self.fit_pending || other_size || self.fitted_to.is_some_and(|size| size != r.size()))
        {
            self.view = ViewTransform::fit(r.size(), image_size);
            self.fit_pending = false;
            self.fitted_to = Some(r.size());
            self.fitted_image = Some(image_size);
            // The status bar, drawn before the panes this frame, shows the new zoom on the next.
            ctx.request_repaint();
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
        self.refresh_segment_texture(&ctx);
        self.refresh_align_textures(&ctx);
        let no_rgb = self.workbench.as_ref().and_then(|w| w.current()).is_some_and(|s| s.data().rgb.is_none());
        for &(rect, content) in &pane_rects {
            self.paint_pane(ui, rect, content);
            // A thermal-only frame (a camera file without an embedded photo): say why the RGB
            // panes are plain grey.
            if no_rgb && content.shows_rgb() {
                ui.painter().text(
                    rect.center(),
                    egui::Align2::CENTER_CENTER,
                    "no visible image in this frame",
                    egui::FontId::proportional(16.0),
                    Color32::from_gray(230),
                );
            }
        }
    }

    fn pane_input(&mut self, ui: &egui::Ui, response: &egui::Response, pane: usize, rect: Rect, content: PaneContent) {
        if content == PaneContent::AlignmentCheck && self.divider_input(ui, response, rect) {
            return;
        }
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
        // The same gesture on the °C display moves its range in degrees.
        if thermal_pane && self.settings.thermal_source == ThermalSource::Celsius {
            if secondary_pressed
                && response.hovered()
                && let (Some(pos), Some(range)) = (latest, self.celsius_range())
            {
                self.pointer.windowing_celsius = Some((pos, range));
            }
            if let (Some((origin, (lo, hi))), Some(pos)) = (self.pointer.windowing_celsius, latest) {
                if secondary_down {
                    let d = pos - origin;
                    let width = ((hi - lo) * (d.x * 0.01).exp()).max(0.2);
                    let level = (lo + hi) / 2.0 - d.y * (hi - lo) / rect.height().max(1.0);
                    self.settings.celsius_range = Some([level - width / 2.0, level + width / 2.0]);
                } else {
                    self.pointer.windowing_celsius = None;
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
            Tool::Segment => {
                let view = self.view;
                let shift = ui.input(|i| i.modifiers.shift);
                self.segment_input(response, shift, move |p| {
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

    /// The °C display's colour bar at the pane's right edge: hot at the top, with degree marks.
    fn paint_colour_bar(&self, painter: &egui::Painter, rect: Rect, lo: f32, hi: f32) {
        let lut = self.settings.palette.lut();
        let bar = Rect::from_min_size(
            Pos2::new(rect.right() - 58.0, rect.top() + rect.height() * 0.15),
            Vec2::new(14.0, rect.height() * 0.7),
        );
        painter.rect_filled(bar.expand(3.0), 2.0, Color32::from_black_alpha(150));
        let steps = 64;
        for i in 0..steps {
            let t = 1.0 - (i as f32 + 0.5) / steps as f32;
            let c = lut[(t * 255.0).round() as usize];
            let y0 = bar.top() + bar.height() * i as f32 / steps as f32;
            let y1 = bar.top() + bar.height() * (i + 1) as f32 / steps as f32 + 0.5;
            painter.rect_filled(
                Rect::from_min_max(Pos2::new(bar.left(), y0), Pos2::new(bar.right(), y1)),
                0.0,
                Color32::from_rgb(c[0], c[1], c[2]),
            );
        }
        for k in 0..=4 {
            let f = k as f32 / 4.0;
            let y = bar.bottom() - bar.height() * f;
            let value = lo + (hi - lo) * f;
            painter.line_segment(
                [Pos2::new(bar.right(), y), Pos2::new(bar.right() + 4.0, y)],
                Stroke::new(1.0, Color32::WHITE),
            );
            painter.text(
                Pos2::new(bar.right() + 6.0, y),
                egui::Align2::LEFT_CENTER,
                format!("{value:.1}°"),
                egui::FontId::proportional(11.0),
                Color32::WHITE,
            );
        }
        painter.text(
            Pos2::new(bar.center().x, bar.top() - 6.0),
            egui::Align2::CENTER_BOTTOM,
            "°C",
            egui::FontId::proportional(12.0),
            Color32::WHITE,
        );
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
        if content == PaneContent::AlignmentCheck {
            self.paint_alignment_pane(&painter, rect);
        }
        let thermal_pane =
            matches!(content, PaneContent::Thermal | PaneContent::LabelsOverThermal | PaneContent::ThermalOverRgb);
        if thermal_pane
            && layers.thermal_shown == Some(ThermalSource::Celsius)
            && let Some((lo, hi)) = self.celsius_range()
        {
            self.paint_colour_bar(&painter, rect, lo, hi);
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
        self.paint_segment_layer(&painter, Rect::from_min_max(min, max));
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
}
