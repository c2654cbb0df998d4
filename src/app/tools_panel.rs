//! The painting part of the right panel: tool, brush, paint mode, classes with their protect
//! toggles, label and thermal display, panes. These widgets edit the app's tool state and display
//! settings in place (they are that state's only view); actions go out as [`Command`]s.

use egui::{Color32, Sense, Stroke, Vec2};

use super::settings::ThermalSource;
use super::{Command, Tool, WorkbenchApp};
use crate::edit::paint::PaintMode;
use crate::render::thermal::Palette;

impl WorkbenchApp {
    pub(super) fn tools_ui(&mut self, ui: &mut egui::Ui) {
        self.review_panel_ui(ui);
        ui.separator();
        self.alignment_ui(ui);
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
                (Tool::Segment, Command::Segment),
                (Tool::Scribble, Command::Scribble),
            ] {
                let text = format!("{} ({})", command.text(), command.shortcut_text());
                if ui.selectable_label(self.tool == tool, text).on_hover_text(command.help()).clicked() {
                    fired.push(command);
                }
            }
        });
        crate::app::widgets::fitted_slider(
            ui,
            egui::Slider::new(&mut self.settings.brush_radius, 0.5..=200.0).logarithmic(true),
            "radius px  [ ]",
        );
        ui.horizontal_wrapped(|ui| {
            ui.selectable_value(&mut self.settings.paint_mode, PaintMode::Overwrite, "Overwrite")
                .on_hover_text(Command::TogglePaintMode.help());
            ui.selectable_value(&mut self.settings.paint_mode, PaintMode::Preserve, "Preserve")
                .on_hover_text("Paint only over background; erasing still works (M)");
        });
        if self.tool == Tool::Polygon && !self.polygon.is_empty() {
            ui.horizontal_wrapped(|ui| {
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
        self.segment_tools_ui(ui);
        ui.separator();
        ui.heading("Class");
        if let Some(wb) = &self.workbench {
            let classes = wb.dataset().classes().clone();
            for c in &classes.classes {
                ui.horizontal_wrapped(|ui| {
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
        crate::app::widgets::fitted_slider(
            ui,
            egui::Slider::new(&mut self.settings.label_opacity, 0.0..=1.0),
            "opacity",
        );
        ui.checkbox(&mut self.settings.outline_only, "Outline only (O)");
        ui.label("Hold H to hide labels");
        ui.separator();
        ui.heading("Thermal");
        ui.horizontal_wrapped(|ui| {
            ui.label("show");
            ui.selectable_value(&mut self.settings.thermal_source, ThermalSource::Agc8, "8-bit AGC");
            ui.selectable_value(&mut self.settings.thermal_source, ThermalSource::Raw16, "raw 16-bit");
            let has_celsius = self.current_has_celsius();
            ui.add_enabled_ui(has_celsius, |ui| {
                ui.selectable_value(&mut self.settings.thermal_source, ThermalSource::Celsius, "°C")
            })
            .response
            .on_disabled_hover_text("Temperatures need a radiometric camera file (FLIR JPEG, FFF, SEQ)");
        });
        if self.settings.thermal_source == ThermalSource::Celsius {
            let (auto_lo, auto_hi) = self.celsius_range().unwrap_or((0.0, 50.0));
            let [mut lo, mut hi] = self.settings.celsius_range.unwrap_or([auto_lo, auto_hi]);
            let mut changed = false;
            ui.horizontal(|ui| {
                ui.label("from");
                changed |= ui.add(egui::DragValue::new(&mut lo).speed(0.1).suffix(" °C").max_decimals(1)).changed();
                ui.label("to");
                changed |= ui.add(egui::DragValue::new(&mut hi).speed(0.1).suffix(" °C").max_decimals(1)).changed();
            });
            if changed {
                self.settings.celsius_range = Some([lo, hi.max(lo + 0.1)]);
            }
            ui.horizontal(|ui| {
                ui.label(if self.settings.celsius_range.is_some() { "chosen range" } else { "percentile stretch" });
                if self.settings.celsius_range.is_some() && ui.small_button("Auto").clicked() {
                    self.settings.celsius_range = None;
                }
            });
        }
        egui::ComboBox::from_label("palette").selected_text(self.settings.palette.label()).show_ui(ui, |ui| {
            for p in Palette::ALL {
                ui.selectable_value(&mut self.settings.palette, p, p.label());
            }
        });
        if self.settings.thermal_source == ThermalSource::Raw16
            || (self.settings.thermal_source == ThermalSource::Celsius && self.settings.celsius_range.is_none())
        {
            crate::app::widgets::fitted_slider(
                ui,
                egui::Slider::new(&mut self.settings.stretch_low_pct, 0.0..=20.0),
                "low %",
            );
            crate::app::widgets::fitted_slider(
                ui,
                egui::Slider::new(&mut self.settings.stretch_high_pct, 80.0..=100.0),
                "high %",
            );
            ui.horizontal_wrapped(|ui| {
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
        crate::app::widgets::fitted_slider(
            ui,
            egui::Slider::new(&mut self.settings.thermal_blend, 0.0..=1.0),
            "blend over RGB",
        );
        ui.separator();
        ui.heading("Panes");
        ui.horizontal_wrapped(|ui| {
            for l in crate::app::settings::PaneLayout::ALL {
                ui.selectable_value(&mut self.settings.layout, l, l.label())
                    .on_hover_text(format!("{} cycles layouts", Command::CycleLayout.shortcut_text()));
            }
        });
        if ui
            .button(Command::TogglePanels.text())
            .on_hover_text(format!("{} ({})", Command::TogglePanels.help(), Command::TogglePanels.shortcuts_text()))
            .clicked()
        {
            fired.push(Command::TogglePanels);
        }
        ui.separator();
        ui.checkbox(&mut self.settings.autosave, "Autosave when leaving a frame");
        ui.horizontal_wrapped(|ui| {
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
}
