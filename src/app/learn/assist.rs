//! The cross-modal assists in the GUI: the magic wand (seed, tolerance drag, preview, commit)
//! and the "only where thermal is in range" constraint with its pick-from-pane, plus their section
//! of the tools panel, which returns [`AssistIntent`]s.

use std::sync::Arc;

use egui::Pos2;

use crate::app::settings::ThermalSource;
use crate::app::{Command, Tool, WorkbenchApp};
use crate::edit::assist::{WandCosts, WandSource};
use crate::edit::workbench::Workbench;

/// Frame, bounds and thermal plane a range mask was computed for.
type MaskKey = (usize, u32, u32, ThermalSource);

/// The magic wand in progress: costs from the seed and the tolerance shown.
pub struct WandState {
    pub(super) frame: usize,
    pub(super) costs: WandCosts,
    /// Tolerance of the preview.
    pub tolerance: u16,
    pub(super) drag_origin: Option<(Pos2, u16)>,
    pub(super) texture: Option<(u16, egui::TextureHandle)>,
}

/// Which end of the thermal range the next click picks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RangePick {
    /// Lower bound.
    Lo,
    /// Upper bound.
    Hi,
}

/// "Only where thermal is inside [lo, hi]".
#[derive(Default)]
pub struct ThermalRange {
    /// Constraint on.
    pub enabled: bool,
    /// Lower bound (8-bit value or raw counts, per the thermal source).
    pub lo: u32,
    /// Upper bound.
    pub hi: u32,
    /// Lower bound in °C (when the range reads temperatures).
    pub lo_c: f32,
    /// Upper bound in °C.
    pub hi_c: f32,
    /// The next click in a pane sets a bound.
    pub picking: Option<RangePick>,
    mask: Option<(MaskKey, Arc<Vec<bool>>)>,
}

/// What the assist section of the tools panel asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AssistIntent {
    /// The wand reads another modality: drop the region in progress.
    ResetWand,
    /// New wand tolerance.
    SetTolerance(u16),
    /// Commit the wand region.
    CommitWand,
}

impl ThermalRange {
    /// Drops the cached mask (the frame's images changed).
    pub(in crate::app) fn forget_mask(&mut self) {
        self.mask = None;
    }
}

impl WorkbenchApp {
    /// Seeds the wand at an image pixel (click).
    pub fn wand_seed(&mut self, pos_in_image: (f32, f32)) {
        let Some(session) = self.workbench.as_ref().and_then(Workbench::current) else { return };
        if pos_in_image.0 < 0.0 || pos_in_image.1 < 0.0 {
            return;
        }
        let seed = (pos_in_image.0 as u32, pos_in_image.1 as u32);
        let source = self.settings.wand_source;
        match WandCosts::compute(session.data(), source, seed) {
            Ok(costs) => {
                let tolerance = self.settings.wand_tolerance.min(source.max_tolerance());
                self.learn.wand =
                    Some(WandState { frame: session.index(), costs, tolerance, drag_origin: None, texture: None });
                self.status =
                    format!("Wand on {}: drag to change the tolerance, Enter commits, Esc cancels", source.label());
            }
            Err(e) => self.status = format!("Wand: {e}"),
        }
    }

    /// Sets the wand's tolerance (drag or slider).
    pub fn set_wand_tolerance(&mut self, tolerance: u16) {
        if let Some(w) = &mut self.learn.wand {
            w.tolerance = tolerance.min(w.costs.source.max_tolerance());
            self.settings.wand_tolerance = w.tolerance;
        }
    }

    /// Commits the wand region as the selected class; one undo step.
    pub fn commit_wand(&mut self) {
        let Some(wand) = self.learn.wand.take() else { return };
        let (class, rule) = (self.class, self.rule());
        let Some(s) = self.workbench.as_mut().and_then(Workbench::current_mut) else { return };
        if s.index() != wand.frame {
            return;
        }
        self.status = if s.wand(&wand.costs, wand.tolerance, class, &rule) {
            format!("Wand: {} px", wand.costs.area(wand.tolerance))
        } else {
            "Wand changed nothing (same class, protected, Preserve mode or thermal range)".into()
        };
    }

    pub(in crate::app) fn wand_input(&mut self, response: &egui::Response, to_image: impl Fn(Pos2) -> (f32, f32)) {
        if response.drag_started_by(egui::PointerButton::Primary)
            && let Some(pos) = response.interact_pointer_pos()
        {
            self.wand_seed(to_image(pos));
            if let Some(w) = &mut self.learn.wand {
                w.drag_origin = Some((pos, w.tolerance));
            }
        } else if response.clicked()
            && let Some(pos) = response.interact_pointer_pos()
        {
            self.wand_seed(to_image(pos));
        }
        if response.dragged_by(egui::PointerButton::Primary)
            && let Some(pos) = response.interact_pointer_pos()
            && let Some((origin, start)) = self.learn.wand.as_ref().and_then(|w| w.drag_origin)
        {
            let max = self.learn.wand.as_ref().map_or(255, |w| w.costs.source.max_tolerance()) as f32;
            // A full pane width of drag spans the whole tolerance range.
            let per_px = max / response.rect.width().max(1.0);
            let t = (start as f32 + (pos.x - origin.x) * per_px).clamp(0.0, max);
            self.set_wand_tolerance(t.round() as u16);
        }
        if response.drag_stopped()
            && let Some(w) = &mut self.learn.wand
        {
            w.drag_origin = None;
        }
    }

    pub(in crate::app) fn refresh_wand_texture(&mut self, ctx: &egui::Context) {
        let Some(wb) = &self.workbench else { return };
        let colors = wb.dataset().classes().color_table();
        let current = wb.current_index();
        let class = self.class;
        let Some(w) = &mut self.learn.wand else { return };
        if Some(w.frame) != current {
            self.learn.wand = None;
            return;
        }
        if w.texture.as_ref().is_some_and(|(t, _)| *t == w.tolerance) {
            return;
        }
        let k = colors[class as usize];
        let (iw, ih) = w.costs.cost.size();
        let rgba: Vec<u8> = w
            .costs
            .region(w.tolerance)
            .into_iter()
            .flat_map(|inside| if inside { [k[0], k[1], k[2], 170] } else { [0, 0, 0, 0] })
            .collect();
        let image = egui::ColorImage::from_rgba_unmultiplied([iw as usize, ih as usize], &rgba);
        w.texture = Some((w.tolerance, ctx.load_texture("wand", image, egui::TextureOptions::NEAREST)));
    }

    /// The mask of pixels inside the thermal range for the current frame, when the constraint is on.
    pub(in crate::app) fn thermal_range_mask(&mut self) -> Option<Arc<Vec<bool>>> {
        if !self.learn.range.enabled {
            return None;
        }
        let session = self.workbench.as_ref()?.current()?;
        let source = self.range_source();
        let key = match source {
            ThermalSource::Celsius => {
                (session.index(), self.learn.range.lo_c.to_bits(), self.learn.range.hi_c.to_bits(), source)
            }
            _ => (session.index(), self.learn.range.lo, self.learn.range.hi, source),
        };
        if let Some((k, m)) = &self.learn.range.mask
            && *k == key
        {
            return Some(m.clone());
        }
        let d = session.data();
        let (lo, hi) = (self.learn.range.lo.min(self.learn.range.hi), self.learn.range.lo.max(self.learn.range.hi));
        let mask = match source {
            ThermalSource::Celsius => {
                let raw = d.thermal_raw.as_ref()?;
                let (lo_c, hi_c) = (self.learn.range.lo_c, self.learn.range.hi_c);
                match d.celsius.as_ref()?.raw_bounds(lo_c.min(hi_c), lo_c.max(hi_c)) {
                    Some((lo, hi)) => crate::edit::assist::thermal_range_mask(raw, lo as u32, hi as u32),
                    None => vec![false; raw.pixels().len()],
                }
            }
            ThermalSource::Raw16 => crate::edit::assist::thermal_range_mask(d.thermal_raw.as_ref()?, lo, hi),
            ThermalSource::Agc8 => crate::edit::assist::thermal_range_mask(d.thermal.as_ref()?, lo, hi),
        };
        let mask = Arc::new(mask);
        self.learn.range.mask = Some((key, mask.clone()));
        Some(mask)
    }

    /// Which thermal plane the range reads: °C or raw when shown and present, else 8-bit.
    pub fn range_source(&self) -> ThermalSource {
        let data = self.workbench.as_ref().and_then(Workbench::current).map(|s| s.data());
        let has_raw = data.is_some_and(|d| d.thermal_raw.is_some());
        let has_celsius = has_raw && data.is_some_and(|d| d.celsius.is_some());
        match self.settings.thermal_source {
            ThermalSource::Celsius if has_celsius => ThermalSource::Celsius,
            ThermalSource::Raw16 | ThermalSource::Celsius if has_raw => ThermalSource::Raw16,
            _ => ThermalSource::Agc8,
        }
    }

    /// Temperature at an image pixel, °C (holes and counts outside the camera's range: `None`).
    fn celsius_at(&self, pos_in_image: (f32, f32)) -> Option<f32> {
        let d = self.workbench.as_ref()?.current()?.data();
        let (x, y) = (pos_in_image.0.floor() as i64, pos_in_image.1.floor() as i64);
        let raw = d.thermal_raw.as_ref()?.get(x, y).filter(|&v| v != 0)?;
        Some(d.celsius.as_ref()?.get(raw)).filter(|c| c.is_finite())
    }

    /// Thermal value at an image pixel in the range's units.
    fn thermal_at(&self, pos_in_image: (f32, f32)) -> Option<u32> {
        let d = self.workbench.as_ref()?.current()?.data().clone();
        let (x, y) = (pos_in_image.0.floor() as i64, pos_in_image.1.floor() as i64);
        match self.range_source() {
            ThermalSource::Raw16 | ThermalSource::Celsius => d.thermal_raw.as_ref()?.get(x, y).map(u32::from),
            ThermalSource::Agc8 => d.thermal.as_ref()?.get(x, y).map(u32::from),
        }
    }

    /// Sets a range bound from the pixel clicked while picking. Returns true when it consumed the click.
    pub(in crate::app) fn pick_range(&mut self, pos_in_image: (f32, f32)) -> bool {
        let Some(which) = self.learn.range.picking.take() else { return false };
        if self.range_source() == ThermalSource::Celsius {
            match self.celsius_at(pos_in_image) {
                None => self.status = "No temperature there (hole or outside)".into(),
                Some(c) => {
                    match which {
                        RangePick::Lo => self.learn.range.lo_c = c,
                        RangePick::Hi => self.learn.range.hi_c = c,
                    }
                    self.learn.range.enabled = true;
                    self.status =
                        format!("Thermal range {:.1}..={:.1} °C", self.learn.range.lo_c, self.learn.range.hi_c);
                }
            }
            return true;
        }
        match self.thermal_at(pos_in_image) {
            Some(0) | None => self.status = "No thermal value there (hole or outside)".into(),
            Some(v) => {
                match which {
                    RangePick::Lo => self.learn.range.lo = v,
                    RangePick::Hi => self.learn.range.hi = v,
                }
                self.learn.range.enabled = true;
                self.status = format!("Thermal range {}..={}", self.learn.range.lo, self.learn.range.hi);
            }
        }
        true
    }

    /// The wand and thermal-range section of the tools panel.
    pub(in crate::app) fn assist_tools_ui(&mut self, ui: &mut egui::Ui) {
        let mut out = Vec::new();
        if self.tool == Tool::Wand {
            ui.horizontal(|ui| {
                egui::ComboBox::new("wand-source", "wand reads")
                    .selected_text(self.settings.wand_source.label())
                    .show_ui(ui, |ui| {
                        for s in WandSource::ALL {
                            if ui.selectable_value(&mut self.settings.wand_source, s, s.label()).clicked() {
                                out.push(AssistIntent::ResetWand);
                            }
                        }
                    });
            });
            let max = self.settings.wand_source.max_tolerance();
            let mut t = self.learn.wand.as_ref().map_or(self.settings.wand_tolerance, |w| w.tolerance).min(max);
            let unit = self.settings.wand_source.tolerance_unit();
            if crate::app::widgets::fitted_slider(
                ui,
                egui::Slider::new(&mut t, 0..=max),
                &format!("tolerance ({unit})"),
            )
            .changed()
            {
                out.push(AssistIntent::SetTolerance(t));
            }
            if let Some(w) = &self.learn.wand {
                let area = w.costs.area(w.tolerance);
                ui.horizontal(|ui| {
                    ui.label(format!("{area} px"));
                    if ui.button("Commit (Enter)").clicked() {
                        out.push(AssistIntent::CommitWand);
                    }
                    if ui.button("Cancel (Esc)").clicked() {
                        out.push(AssistIntent::ResetWand);
                    }
                });
            } else {
                ui.weak("Click a pane to seed; drag sideways to change the tolerance.");
            }
        }
        let source = self.range_source();
        let max = if source == ThermalSource::Raw16 { u16::MAX as u32 } else { 255 };
        ui.horizontal(|ui| {
            ui.checkbox(&mut self.learn.range.enabled, "Only where thermal in range")
                .on_hover_text(Command::ToggleThermalRange.help());
            ui.weak(match source {
                ThermalSource::Raw16 => "(raw)",
                ThermalSource::Celsius => "(°C)",
                ThermalSource::Agc8 => "(8-bit)",
            });
        });
        if self.learn.range.enabled && source == ThermalSource::Celsius {
            ui.horizontal(|ui| {
                ui.label("from");
                ui.add(egui::DragValue::new(&mut self.learn.range.lo_c).speed(0.1).suffix(" °C").max_decimals(2));
                ui.label("to");
                ui.add(egui::DragValue::new(&mut self.learn.range.hi_c).speed(0.1).suffix(" °C").max_decimals(2));
            });
        }
        if self.learn.range.enabled && source != ThermalSource::Celsius {
            if self.learn.range.hi == 0 || self.learn.range.hi > max {
                self.learn.range.hi = max;
            }
            self.learn.range.lo = self.learn.range.lo.min(max);
            crate::app::widgets::fitted_slider(ui, egui::Slider::new(&mut self.learn.range.lo, 0..=max), "low");
            crate::app::widgets::fitted_slider(ui, egui::Slider::new(&mut self.learn.range.hi, 0..=max), "high");
        }
        if self.learn.range.enabled {
            ui.horizontal(|ui| {
                let picking = self.learn.range.picking;
                if ui.selectable_label(picking == Some(RangePick::Lo), "Pick low").clicked() {
                    self.learn.range.picking = Some(RangePick::Lo);
                }
                if ui.selectable_label(picking == Some(RangePick::Hi), "Pick high").clicked() {
                    self.learn.range.picking = Some(RangePick::Hi);
                }
            });
        }
        for intent in out {
            match intent {
                AssistIntent::ResetWand => self.learn.wand = None,
                AssistIntent::SetTolerance(t) => {
                    self.settings.wand_tolerance = t;
                    self.set_wand_tolerance(t);
                }
                AssistIntent::CommitWand => self.commit_wand(),
            }
        }
    }
}
