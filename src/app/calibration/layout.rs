//! The Calibration window's layout: the captures and board row, the solution's summary, the pair
//! list with its error bars, the selected pair's images with their corners, and the preview.

use egui::{Color32, Pos2, Rect, Stroke, Vec2};

use crate::align::calibrate::{CapturePair, Detections, ModelKind};

use super::{CalibrationIntent, CalibrationWindow, ERROR_BAD_PX, ERROR_GOOD_PX, ShownPair, error_colour};

impl CalibrationWindow {
    /// Lays the window out; returns what it asks the app to do.
    pub fn ui(&mut self, ctx: &egui::Context, dataset_open: bool, has_calibration: bool) -> Vec<CalibrationIntent> {
        let mut intents = Vec::new();
        let mut open = self.open;
        crate::app::dialogs::placed_window("Calibrate rig", ctx, egui::Align2::CENTER_TOP)
            .open(&mut open)
            .default_width(1100.0)
            .resizable(true)
            .show(ctx, |ui| self.contents(ui, dataset_open, has_calibration, &mut intents));
        self.open = open;
        intents
    }

    fn contents(
        &mut self,
        ui: &mut egui::Ui,
        dataset_open: bool,
        has_calibration: bool,
        intents: &mut Vec<CalibrationIntent>,
    ) {
        let mut changed = false;
        ui.horizontal(|ui| {
            let label = ui.label("Captures:");
            changed |= ui
                .add(
                    egui::TextEdit::singleline(&mut self.folder)
                        .desired_width(360.0)
                        .hint_text("rgb/ and thermal/, or two camera folders inside"),
                )
                .labelled_by(label.id)
                .changed();
            if ui.button("Choose…").clicked() {
                intents.push(CalibrationIntent::ChooseFolder);
            }
            ui.separator();
            let label = ui.label("or RGB folder:");
            changed |= ui
                .add(
                    egui::TextEdit::singleline(&mut self.rgb_folder)
                        .desired_width(180.0)
                        .hint_text("found in Captures"),
                )
                .labelled_by(label.id)
                .changed();
            let label = ui.label("thermal folder:");
            changed |= ui
                .add(
                    egui::TextEdit::singleline(&mut self.thermal_folder)
                        .desired_width(180.0)
                        .hint_text("found in Captures"),
                )
                .labelled_by(label.id)
                .changed();
        });
        if changed {
            // Another folder: nothing found in the previous one stays on screen.
            self.clear_results();
        }
        ui.horizontal(|ui| {
            let board = ui.label("Board (inner corners):");
            ui.add(egui::TextEdit::singleline(&mut self.board).desired_width(50.0)).labelled_by(board.id);
            let square = ui.label("square");
            ui.add(egui::DragValue::new(&mut self.square).range(0.001..=1.0).speed(0.001).suffix(" m").max_decimals(4))
                .labelled_by(square.id);
            ui.separator();
            model_combo(ui, "RGB model", &mut self.rgb_model);
            model_combo(ui, "Thermal model", &mut self.thermal_model);
            ui.checkbox(&mut self.joint, "Joint refinement")
                .on_hover_text("After the extrinsics with each camera's own intrinsics, refine everything together");
        });
        ui.horizontal(|ui| {
            let given = !self.folder.trim().is_empty() || !self.rgb_folder.trim().is_empty();
            let can = given && !self.busy();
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
            if let Some(job) = &self.solve_job {
                // A bar, not a spinner: a spinner repaints the window every frame, and on two cores
                // that painting took the solver's time.
                let (done, total) = job.progress().get();
                let stage = ["the RGB camera", "the thermal camera", "the pair", "the joint refinement"];
                let text = format!("solving {}…", stage.get(done as usize).unwrap_or(&"the pair"));
                ui.add(egui::ProgressBar::new(done as f32 / total.max(1) as f32).desired_width(200.0).text(text));
            }
            if self.status_is_error {
                ui.add(egui::Label::new(egui::RichText::new(&self.status).color(ui.visuals().error_fg_color)).wrap());
            } else {
                ui.label(&self.status);
            }
        });
        // The dataset's registration sits above the results, so that it is on screen however
        // long the pair list is.
        if dataset_open {
            self.registration_row(ui, has_calibration, intents);
        }
        let Some((pairs, detections)) = &self.detections else {
            ui.label(
                "Choose the folder of capture pairs (rgb/ and thermal/, or the two cameras' folders) and the board, \
                 then Find corners. PNG, TIFF and PGM/PPM are read; RGBA, 16-bit and false-colour thermal too.",
            );
            return;
        };
        if !self.captures_note.is_empty() {
            ui.add(egui::Label::new(egui::RichText::new(&self.captures_note).weak()).truncate());
        }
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
                            let s = t.resolution_vec2();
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
                            let s = t.resolution_vec2();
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

    /// The solution's two lines and its save buttons; before a solution the same rows (waiting
    /// text, buttons off), so the pair list below does not move when solving ends. Lines are
    /// truncated in a narrow window, whole on hover.
    fn summary(&mut self, ui: &mut egui::Ui, dataset_open: bool, intents: &mut Vec<CalibrationIntent>) {
        let (errors, cameras) = match &self.report {
            Some(report) => (report.errors_line(), report.cameras_line()),
            None => {
                ("Not solved yet: the solution's errors show here.".to_owned(), "Cameras and baseline: —".to_owned())
            }
        };
        ui.add(egui::Label::new(errors).truncate());
        ui.add(egui::Label::new(cameras).truncate());
        let solved = self.report.is_some();
        ui.horizontal(|ui| {
            let why_not = "Solve first: the calibration comes from the used pairs";
            if ui.add_enabled(solved, egui::Button::new("Save calibration…")).on_disabled_hover_text(why_not).clicked()
            {
                intents.push(CalibrationIntent::ChooseSavePath);
            }
            let why_not = if solved { "Open a dataset first" } else { why_not };
            if ui
                .add_enabled(dataset_open && solved, egui::Button::new("Save as the dataset's calibration.json"))
                .on_hover_text("register-dataset and the alignment check read it from the dataset's root")
                .on_disabled_hover_text(why_not)
                .clicked()
            {
                intents.push(CalibrationIntent::SaveToDataset);
            }
        });
        if self.confirm_replace {
            ui.horizontal(|ui| {
                ui.colored_label(
                    ui.visuals().warn_fg_color,
                    "The dataset has a calibration.json, and its registered thermal was made with it. Replace it?",
                );
                if ui.button("Replace (keep the old one as calibration.previous.json)").clicked() {
                    intents.push(CalibrationIntent::ConfirmReplace);
                }
                if ui.button("Cancel").clicked() {
                    intents.push(CalibrationIntent::CancelReplace);
                }
            });
        }
    }
}

impl CalibrationWindow {
    /// Registering the open dataset with its calibration.json, as `register-dataset`.
    fn registration_row(&mut self, ui: &mut egui::Ui, has_calibration: bool, intents: &mut Vec<CalibrationIntent>) {
        let run = &mut self.registration;
        ui.horizontal_wrapped(|ui| {
            let why_not =
                "The dataset has no calibration.json: save one with \"Save as the dataset's calibration.json\"";
            let button = ui
                .add_enabled(has_calibration && !run.running(), egui::Button::new("Register the dataset"))
                .on_hover_text(
                    "Register every frame's native thermal into its RGB frame with the dataset's calibration.json \
                     and saved corrections, as register-dataset does",
                )
                .on_disabled_hover_text(why_not);
            if button.clicked() {
                intents.push(CalibrationIntent::RegisterDataset);
            }
            ui.checkbox(&mut run.overwrite, "replace registered thermal that exists");
            let label = ui.label("edge margin");
            ui.add(egui::DragValue::new(&mut run.edge_margin).range(0.0..=16.0).speed(0.1).suffix(" px"))
                .labelled_by(label.id)
                .on_hover_text("Also hide what lies this close to an occluder's edge (mixed thermal pixels); 0: none");
            if let Some(((done, total), fraction)) = run.progress() {
                ui.add(egui::ProgressBar::new(fraction).desired_width(200.0).text(format!("{done}/{total} frames")));
                if ui.button("Stop").clicked() {
                    intents.push(CalibrationIntent::CancelRegistration);
                }
            }
            if run.status_is_error {
                ui.add(egui::Label::new(egui::RichText::new(&run.status).color(ui.visuals().error_fg_color)).wrap());
            } else if !run.status.is_empty() {
                ui.add(egui::Label::new(&run.status).wrap());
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
