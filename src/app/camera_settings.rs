//! The Thermal camera window (F6): for frames from thermal cameras' own files, the file's object
//! parameters beside the dataset's overrides, and the visible-to-thermal mapping of the frame's
//! camera model with buttons that move and scale it. Widgets send [`CameraIntent`]s; every change
//! is saved for the dataset (`rgbt-label.json`, `thermal_camera`) and the frame decoded again.

use crate::app::WorkbenchApp;
use crate::dataset::Format;
use crate::dataset::camera::{self, CameraFrameInfo, CameraSettings};
use crate::thermal::ObjectOverrides;

/// State of the Thermal camera window.
#[derive(Default)]
pub struct CameraWindow {
    /// Shown.
    pub open: bool,
    /// Object parameters being edited (`None`: not started, shows the dataset's).
    draft: Option<ObjectOverrides>,
    /// Step of the move buttons, visible pixels.
    step_px: f64,
    /// The frame the info is for, and what was read (or why not).
    info: Option<(usize, Result<CameraFrameInfo, String>)>,
    /// A rig calibration to make the mapping from.
    pub calibration_path: String,
    /// Distance of the plane the calibration's mapping is exact for, metres (0: not chosen yet).
    pub plane_distance_m: f64,
    /// DJI's library path being typed (`None`: not started, shows the setting's).
    dji_sdk_draft: Option<String>,
}

/// What the window asks for.
#[derive(Clone, Debug, PartialEq)]
pub enum CameraIntent {
    /// Save these object parameters for the dataset.
    SaveObject(ObjectOverrides),
    /// Move the thermal image by (dx, dy) visible pixels.
    Shift(f64, f64),
    /// Grow the thermal image by a factor about the visible centre.
    Scale(f64),
    /// Forget the model's saved mapping (back to the camera's own tags).
    ResetMapping,
    /// Make the mapping from a rig calibration: the plane at a distance (metres).
    FromCalibration(std::path::PathBuf, f64),
    /// Choose the calibration file.
    ChooseCalibration,
    /// Use DJI's Thermal SDK from this path for DJI R-JPEGs' °C (`None`: stop using it).
    UseDjiSdk(Option<std::path::PathBuf>),
    /// Choose DJI's library in the file dialog.
    ChooseDjiSdk,
}

impl WorkbenchApp {
    /// The current frame's camera info, read once per frame (and again after a change).
    fn camera_info(&mut self) -> Option<Result<CameraFrameInfo, String>> {
        let wb = self.workbench.as_ref()?;
        let index = wb.current_index()?;
        if let Some((i, info)) = &self.camera_window.info
            && *i == index
        {
            return Some(info.clone());
        }
        let entry = wb.dataset().frames().get(index)?;
        let source = entry.camera.as_ref()?;
        let info = camera::camera_frame_info(source, &wb.dataset().config().thermal_camera).map_err(|e| e.to_string());
        self.camera_window.info = Some((index, info.clone()));
        Some(info)
    }

    /// Uses DJI's library from `path` (or none), remembers it in the settings, and decodes the
    /// frame again so that its °C come from it.
    fn use_dji_sdk(&mut self, path: Option<std::path::PathBuf>) {
        let previous = crate::thermal::dirp::chosen();
        crate::thermal::dirp::choose(path.clone());
        match (&path, crate::thermal::dirp::active()) {
            (Some(_), Err(e)) => {
                crate::thermal::dirp::choose(previous);
                self.status = format!("DJI's Thermal SDK not used: {e}");
                return;
            }
            (Some(_), Ok(Some(sdk))) => self.status = format!("DJI R-JPEGs' °C now come from {}", sdk.path.display()),
            _ => self.status = "DJI's Thermal SDK no longer used: DJI R-JPEGs give raw counts".into(),
        }
        self.settings.dji_sdk = path;
        self.camera_window.dji_sdk_draft = None;
        if let Some(wb) = self.workbench.as_mut() {
            let settings = wb.dataset().config().thermal_camera.clone();
            if wb.dataset().format() == Format::Camera
                && let Err(e) = wb.set_camera_settings(settings)
            {
                self.status = format!("{}; the frame was not decoded again: {e}", self.status);
            }
        }
        self.forget_camera_decodes();
    }

    /// Everything derived from the frame's images, stale after its decoding changed.
    fn forget_camera_decodes(&mut self) {
        self.camera_window.info = None;
        self.camera_window.draft = None;
        self.layers = None;
        self.learn.wand = None;
        self.learn.range.forget_mask();
        *self.stretch_cache.borrow_mut() = None;
    }

    /// Saves new camera settings for the dataset and shows the frame decoded with them.
    pub fn apply_camera_intent(&mut self, intent: CameraIntent) {
        match intent {
            CameraIntent::UseDjiSdk(path) => return self.use_dji_sdk(path),
            CameraIntent::ChooseDjiSdk => return self.ask_path(crate::app::file_dialog::PathPurpose::DjiSdk),
            _ => {}
        }
        let Some(wb) = self.workbench.as_ref() else { return };
        let mut settings: CameraSettings = wb.dataset().config().thermal_camera.clone();
        let info = match self.camera_info() {
            Some(Ok(info)) => info,
            Some(Err(e)) => {
                self.status = format!("Thermal camera: {e}");
                return;
            }
            None => return,
        };
        let what = match &intent {
            CameraIntent::ChooseCalibration => {
                self.ask_path(crate::app::file_dialog::PathPurpose::CameraCalibration);
                return;
            }
            CameraIntent::UseDjiSdk(_) | CameraIntent::ChooseDjiSdk => return,
            CameraIntent::FromCalibration(path, distance) => {
                let Some((vw, vh)) = info.visible_size else {
                    self.status = "This file has no visible image: there is nothing to map onto".into();
                    return;
                };
                let fitted = crate::align::Calibration::read(path).map_err(|e| e.to_string()).and_then(|calib| {
                    crate::align::plane_mapping::mapping_from_calibration(
                        &calib,
                        (vw, vh),
                        info.thermal_size,
                        *distance,
                    )
                    .map_err(|e| format!("{} does not fit these files: {e}", path.display()))
                });
                match fitted {
                    Ok(fitted) => {
                        let mut mapping = fitted.mapping;
                        mapping.source = format!("calibration {} at {distance} m", path.display());
                        settings.mappings.insert(info.model.clone(), mapping);
                        format!(
                            "{:?} mapping from the calibration (a homography is off it by {:.2} px rms, {:.2} px at most)",
                            info.model, fitted.rms_px, fitted.max_px
                        )
                    }
                    Err(e) => {
                        self.status = format!("Thermal camera: {e}");
                        return;
                    }
                }
            }
            CameraIntent::SaveObject(o) => {
                settings.object = *o;
                "object parameters".to_owned()
            }
            CameraIntent::ResetMapping => {
                settings.mappings.remove(&info.model);
                format!("{:?} mapping back to the camera's tags", info.model)
            }
            CameraIntent::Shift(..) | CameraIntent::Scale(_) => {
                let (Some(mapping), Some((vw, vh))) = (info.mapping.clone(), info.visible_size) else {
                    self.status = "This file has no visible image: there is nothing to map onto".into();
                    return;
                };
                let moved = match intent {
                    CameraIntent::Shift(dx, dy) => mapping.shifted(dx, dy),
                    CameraIntent::Scale(f) => mapping.scaled(f, vw as f64 / 2.0, vh as f64 / 2.0),
                    _ => mapping,
                };
                settings.mappings.insert(info.model.clone(), moved);
                format!("{:?} mapping", info.model)
            }
        };
        let Some(wb) = self.workbench.as_mut() else { return };
        match wb.set_camera_settings(settings) {
            Ok(path) => self.status = format!("Saved the {what} in {}", path.display()),
            Err(e) => self.status = format!("Thermal camera settings not applied: {e}"),
        }
        self.forget_camera_decodes();
    }

    pub(in crate::app) fn camera_window_ui(&mut self, ctx: &egui::Context) {
        if !self.camera_window.open {
            return;
        }
        let mut open = true;
        let mut intents = Vec::new();
        let is_camera = self.workbench.as_ref().is_some_and(|w| w.dataset().format() == Format::Camera);
        let info = if is_camera { self.camera_info() } else { None };
        let saved = self.workbench.as_ref().map(|w| w.dataset().config().thermal_camera.object).unwrap_or_default();
        crate::app::dialogs::fitted_window("Thermal camera", ctx, egui::Align2::CENTER_TOP)
            .open(&mut open)
            .default_width(420.0)
            .show(ctx, |ui| {
                let Some(info) = info else {
                    ui.label(
                        "Open a folder of thermal cameras' own files (FLIR .jpg, .fff, .seq, 16-bit .tif) to set the \
                     object parameters and the thermal-to-visible mapping here.",
                    );
                    return;
                };
                let info = match info {
                    Ok(info) => info,
                    Err(e) => {
                        ui.colored_label(egui::Color32::LIGHT_RED, e);
                        return;
                    }
                };
                ui.label(format!(
                    "Camera {:?}, thermal {}x{}",
                    if info.model.is_empty() { "(unnamed)" } else { info.model.as_str() },
                    info.thermal_size.0,
                    info.thermal_size.1
                ));
                let is_dji = info.dji_object.is_some() || info.no_celsius.as_deref().is_some_and(|w| w.contains("DJI"));
                if is_dji {
                    ui.separator();
                    self.dji_sdk_ui(ui, &mut intents);
                }
                ui.separator();
                ui.heading("Object parameters");
                let file_object = match (&info.camera, &info.dji_object) {
                    (Some(cam), _) => cam.object(),
                    (None, Some(Ok(object))) => *object,
                    (None, Some(Err(e))) => {
                        ui.colored_label(egui::Color32::LIGHT_RED, format!("DJI's library cannot read them: {e}"));
                        return;
                    }
                    (None, None) => {
                        let why = info.no_celsius.as_deref().unwrap_or("this file has no camera constants");
                        ui.label(format!("Raw counts only, no °C: {why}."));
                        return;
                    }
                };
                let draft = self.camera_window.draft.get_or_insert(saved);
                egui::Grid::new("object-params").num_columns(3).striped(true).show(ui, |ui| {
                    ui.strong("");
                    ui.strong("file");
                    ui.strong("dataset");
                    ui.end_row();
                    let row =
                        |ui: &mut egui::Ui, name: &str, file: f64, value: &mut Option<f64>, unit: &str, speed: f64| {
                            ui.label(name);
                            ui.label(format!("{file:.3}{unit}"));
                            ui.horizontal(|ui| {
                                let mut on = value.is_some();
                                if ui
                                    .checkbox(&mut on, "")
                                    .on_hover_text("Override the file's value for the whole dataset")
                                    .changed()
                                {
                                    *value = on.then_some(file);
                                }
                                if let Some(v) = value {
                                    ui.add(egui::DragValue::new(v).speed(speed).suffix(unit).max_decimals(3));
                                }
                            });
                            ui.end_row();
                        };
                    row(ui, "emissivity", file_object.emissivity, &mut draft.emissivity, "", 0.005);
                    row(ui, "distance", file_object.object_distance_m, &mut draft.object_distance_m, " m", 0.05);
                    row(
                        ui,
                        "reflected",
                        file_object.reflected_temperature_c,
                        &mut draft.reflected_temperature_c,
                        " °C",
                        0.1,
                    );
                    // DJI's library takes no air temperature (NaN in its parameters).
                    if file_object.atmospheric_temperature_c.is_finite() {
                        row(
                            ui,
                            "air",
                            file_object.atmospheric_temperature_c,
                            &mut draft.atmospheric_temperature_c,
                            " °C",
                            0.1,
                        );
                    }
                    row(ui, "humidity (0-1)", file_object.relative_humidity, &mut draft.relative_humidity, "", 0.01);
                });
                let draft = *draft;
                ui.horizontal(|ui| {
                    if ui.add_enabled(draft != saved, egui::Button::new("Apply to the dataset")).clicked() {
                        intents.push(CameraIntent::SaveObject(draft));
                    }
                    if ui.add_enabled(!saved.is_empty(), egui::Button::new("Use the files' values")).clicked() {
                        intents.push(CameraIntent::SaveObject(ObjectOverrides::default()));
                    }
                });
                ui.separator();
                ui.heading("Thermal over visible");
                let Some(mapping) = &info.mapping else {
                    ui.label("This file has no visible image: labels are drawn on the thermal image itself.");
                    return;
                };
                ui.label(format!("mapping from {}", mapping.source));
                if let (Some((u0, v0)), Some((u1, v1))) = (mapping.thermal_at(0.0, 0.0), mapping.thermal_at(1.0, 1.0)) {
                    let (sx, sy) = (1.0 / (u1 - u0), 1.0 / (v1 - v0));
                    ui.weak(format!("one thermal pixel = {sx:.2} x {sy:.2} visible pixels"));
                }
                if self.camera_window.step_px <= 0.0 {
                    self.camera_window.step_px = 1.0;
                }
                let step = self.camera_window.step_px;
                ui.horizontal(|ui| {
                    ui.label("move by");
                    ui.add(
                        egui::DragValue::new(&mut self.camera_window.step_px)
                            .range(0.25..=50.0)
                            .speed(0.25)
                            .suffix(" px"),
                    );
                    for (label, dx, dy) in
                        [("Left", -step, 0.0), ("Right", step, 0.0), ("Up", 0.0, -step), ("Down", 0.0, step)]
                    {
                        if ui.button(label).on_hover_text("Move the thermal image over the visible one").clicked() {
                            intents.push(CameraIntent::Shift(dx, dy));
                        }
                    }
                });
                ui.horizontal(|ui| {
                    if ui.button("Smaller").on_hover_text("Shrink the thermal image by 1 %").clicked() {
                        intents.push(CameraIntent::Scale(1.0 / 1.01));
                    }
                    if ui.button("Larger").on_hover_text("Grow the thermal image by 1 %").clicked() {
                        intents.push(CameraIntent::Scale(1.01));
                    }
                    if ui.button("Camera's own tags").on_hover_text("Forget this model's saved mapping").clicked() {
                        intents.push(CameraIntent::ResetMapping);
                    }
                });
                ui.weak("Saved per camera model for the whole dataset. Check it in a thermal-over-RGB pane.");
                ui.separator();
                ui.label("From a rig calibration (its RGB camera is the visible one):");
                if self.camera_window.plane_distance_m <= 0.0 {
                    self.camera_window.plane_distance_m = file_object.object_distance_m.max(0.5);
                }
                ui.horizontal(|ui| {
                    ui.add(
                        egui::TextEdit::singleline(&mut self.camera_window.calibration_path)
                            .hint_text("calibration.json")
                            .desired_width(220.0),
                    );
                    if ui.button("Browse…").clicked() {
                        intents.push(CameraIntent::ChooseCalibration);
                    }
                });
                ui.horizontal(|ui| {
                    ui.label("exact for a plane at");
                    ui.add(
                        egui::DragValue::new(&mut self.camera_window.plane_distance_m)
                            .range(0.1..=1000.0)
                            .speed(0.05)
                            .suffix(" m"),
                    );
                    let path = self.camera_window.calibration_path.trim();
                    if ui.add_enabled(!path.is_empty(), egui::Button::new("Use calibration")).clicked() {
                        intents.push(CameraIntent::FromCalibration(path.into(), self.camera_window.plane_distance_m));
                    }
                });
            });
        self.camera_window.open = open;
        for intent in intents {
            self.apply_camera_intent(intent);
        }
    }

    /// DJI's Thermal SDK: which library gives DJI R-JPEGs' °C, and a field to choose it.
    fn dji_sdk_ui(&mut self, ui: &mut egui::Ui, intents: &mut Vec<CameraIntent>) {
        ui.heading("DJI Thermal SDK");
        match crate::thermal::dirp::active() {
            Ok(Some(sdk)) => {
                ui.label(format!("°C come from DJI's library {}", sdk.path.display()));
            }
            Ok(None) => {
                ui.label(
                    "DJI keeps the conversion to °C in its Thermal SDK. Download it from DJI (free, not \
                     redistributable) and choose its libdirp here for temperatures; without it the raw counts \
                     are exact.",
                );
            }
            Err(e) => {
                ui.colored_label(egui::Color32::LIGHT_RED, e.to_string());
            }
        }
        // The library in use (chosen here, by --dji-sdk, or RGBT_LABEL_DJI_SDK) fills the field.
        let setting = crate::thermal::dirp::configured().map(|p| p.display().to_string()).unwrap_or_default();
        let draft = self.camera_window.dji_sdk_draft.get_or_insert(setting.clone());
        ui.horizontal(|ui| {
            ui.add(egui::TextEdit::singleline(draft).hint_text("libdirp.so or the SDK's folder").desired_width(220.0));
            if ui.button("Browse…").clicked() {
                intents.push(CameraIntent::ChooseDjiSdk);
            }
            let typed = draft.trim();
            if ui.add_enabled(!typed.is_empty() && typed != setting, egui::Button::new("Use")).clicked() {
                intents.push(CameraIntent::UseDjiSdk(Some(typed.into())));
            }
            let chosen = self.settings.dji_sdk.is_some() || crate::thermal::dirp::chosen().is_some();
            if ui.add_enabled(chosen, egui::Button::new("Stop using")).clicked() {
                intents.push(CameraIntent::UseDjiSdk(None));
            }
        });
    }
}
