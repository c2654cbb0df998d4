//! The menu bar and the status bar (pixel inspector, zoom, last message, error banner). Menu items
//! come from the command table and fire [`Command`]s.

use egui::Color32;

use super::settings::PaneLayout;
use super::{Command, WorkbenchApp};

impl WorkbenchApp {
    pub(super) fn menu_bar_ui(&mut self, ui: &mut egui::Ui) {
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
                    ui.separator();
                    item(ui, Command::ImportLabels);
                    item(ui, Command::ExportLabels);
                    ui.separator();
                    item(ui, Command::Calibration);
                    item(ui, Command::ThermalCamera);
                    ui.separator();
                    item(ui, Command::Quit);
                });
                ui.menu_button("Edit", |ui| {
                    item(ui, Command::Undo);
                    item(ui, Command::Redo);
                });
                let mut layout = self.settings.layout;
                ui.menu_button("View", |ui| {
                    item(ui, Command::Fit);
                    item(ui, Command::ActualSize);
                    item(ui, Command::ToggleOutline);
                    item(ui, Command::ToggleThermalSource);
                    ui.separator();
                    for l in PaneLayout::ALL {
                        ui.radio_value(&mut layout, l, l.label());
                    }
                    item(ui, Command::CycleLayout);
                    item(ui, Command::TogglePanels);
                });
                self.settings.layout = layout;
                ui.menu_button("Frame", |ui| {
                    item(ui, Command::PrevFrame);
                    item(ui, Command::NextFrame);
                    item(ui, Command::FirstFrame);
                    item(ui, Command::LastFrame);
                });
                ui.menu_button("Review", |ui| {
                    item(ui, Command::SwitchUser);
                    item(ui, Command::NextTask);
                    item(ui, Command::Dashboard);
                    item(ui, Command::ModelReview);
                    item(ui, Command::Statistics);
                    ui.separator();
                    item(ui, Command::TrainNetwork);
                });
                ui.menu_button("Help", |ui| item(ui, Command::Help));
                if let Some(c) = fired {
                    self.apply(c);
                }
            });
        });
    }

    pub(super) fn status_bar_ui(&mut self, ui: &mut egui::Ui) {
        // One line, always: an error takes the status text's place (truncated, whole on hover), so
        // that its coming and going never changes the panes' height.
        egui::Panel::bottom("status").show(ui, |ui| {
            ui.horizontal(|ui| {
                ui.label(self.inspector_text());
                ui.separator();
                ui.label(format!("zoom {:.0}%", self.view.zoom * 100.0));
                ui.separator();
                if let Some(err) = self.error().map(str::to_owned) {
                    if ui.small_button("Dismiss").clicked() {
                        self.error = None;
                    }
                    let text = egui::RichText::new(format!("Error: {err}")).color(Color32::from_rgb(255, 120, 100));
                    ui.add(egui::Label::new(text).truncate()).on_hover_text(err);
                } else {
                    ui.add(egui::Label::new(&self.status).truncate());
                }
            });
        });
    }
}
