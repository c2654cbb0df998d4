//! The Learn panel: the pixel classifier's settings and actions (train, clear scribbles, accept,
//! apply to frames, save / load), and the network section (architecture, backend, load weights,
//! predict, apply). It edits the learn settings in place, reads a [`LearnView`] and returns
//! [`LearnIntent`]s.

use crate::app::file_dialog::PathPurpose;

use crate::app::Command;
use crate::app::settings::LearnSettings;
use crate::base::jobs::Progress;
use crate::predict::ApplyScope;
use crate::predict::forest::{self, Modalities, recipe};
use crate::predict::network::runtime::BackendChoice;
use crate::predict::network::{Architecture, Network};

/// What the Learn panel asks for.
#[derive(Clone, Debug, PartialEq)]
pub enum LearnIntent {
    /// A command of the table (train, accept).
    Command(Command),
    /// Clear the current frame's scribbles (one undo step).
    ClearScribbles,
    /// Predict frames of the current split with the classifier.
    ApplyModel {
        /// Only frames without a label file.
        only_unlabelled: bool,
    },
    /// Stop the running apply.
    CancelApply,
    /// Ask for a path (network weights, a classifier to load, where to save one).
    ChoosePath(crate::app::file_dialog::PathPurpose),
    /// Predict the current frame with the loaded network.
    PredictWithNetwork,
    /// Predict frames in this scope with the loaded network.
    ApplyNetwork(ApplyScope),
    /// Centre the views on the suggested next stroke.
    GoToSuggestion,
}

/// What the panel shows.
pub struct LearnView<'a> {
    /// A classifier or network job runs.
    pub busy: bool,
    /// What the classifier did last.
    pub status: &'a str,
    /// The current prediction is at full resolution (`Some(false)`: the preview).
    pub prediction_full: Option<bool>,
    /// Class names of the dataset, by id.
    pub class_names: &'a [String],
    /// A classifier is trained or loaded.
    pub has_model: bool,
    /// Progress of the running apply.
    pub applying: Option<&'a Progress>,
    /// Network weights are loading.
    pub network_loading: bool,
    /// The loaded network.
    pub network: Option<&'a Network>,
    /// The features the classifier chose from the scribbles, with the held-out scores.
    pub selection: Option<&'a forest::select::Choice>,
    /// The shift that moved this frame's thermal onto RGB, if one did.
    pub thermal_shift: Option<(i32, i32)>,
    /// Where to scribble next, and the class predicted there.
    pub suggestion: Option<(forest::suggest::Suggestion, String)>,
}

/// The panel's own state: which predicted classes "accept" copies.
#[derive(Default)]
pub struct LearnPanel {
    /// Classes accept copies, by id (all when empty).
    pub accept_classes: Vec<bool>,
}

impl LearnPanel {
    /// The classes accept should copy, or `None` for all of them.
    pub fn accepted_classes(&self) -> Option<Vec<bool>> {
        (!self.accept_classes.is_empty() && self.accept_classes.iter().any(|c| !c)).then(|| self.accept_classes.clone())
    }

    /// Lays the panel out.
    pub fn ui(&mut self, ui: &mut egui::Ui, view: &LearnView<'_>, settings: &mut LearnSettings) -> Vec<LearnIntent> {
        let mut out = Vec::new();
        egui::CollapsingHeader::new("Learn (pixel classifier)").default_open(true).show(ui, |ui| {
            ui.horizontal_wrapped(|ui| {
                ui.checkbox(&mut settings.live, "Live").on_hover_text(Command::ToggleLive.help());
                egui::ComboBox::new("learn-features", "features")
                    .selected_text(match settings.modalities {
                        Modalities::Both => "RGB + thermal",
                        Modalities::Rgb => "RGB only",
                        Modalities::Thermal => "thermal only",
                    })
                    .show_ui(ui, |ui| {
                        ui.selectable_value(&mut settings.modalities, Modalities::Both, "RGB + thermal");
                        ui.selectable_value(&mut settings.modalities, Modalities::Rgb, "RGB only");
                        ui.selectable_value(&mut settings.modalities, Modalities::Thermal, "thermal only");
                    });
            });
            // A dropdown, not toggle buttons: the Thermal section's display toggles look the same and
            // do something else (what is shown, not what is learnt from).
            egui::ComboBox::new("learn-thermal", "thermal features from")
                .selected_text(match settings.thermal {
                    forest::ThermalInput::Agc8 => "8-bit AGC",
                    forest::ThermalInput::Raw16 => "raw 16-bit",
                    forest::ThermalInput::Celsius => "°C",
                })
                .show_ui(ui, |ui| {
                    ui.selectable_value(&mut settings.thermal, forest::ThermalInput::Agc8, "8-bit AGC");
                    ui.selectable_value(&mut settings.thermal, forest::ThermalInput::Raw16, "raw 16-bit");
                    ui.selectable_value(&mut settings.thermal, forest::ThermalInput::Celsius, "°C")
                        .on_hover_text("Temperatures, one scale for every frame (radiometric camera files)");
                });
            ui.checkbox(&mut settings.include_reviewed, "Also learn from submitted / verified labels").on_hover_text(
                format!("Adds up to {} reviewed frames, sampled per class", recipe::MAX_REVIEWED_FRAMES),
            );
            ui.horizontal_wrapped(|ui| {
                ui.checkbox(&mut settings.align_thermal, "Move thermal onto RGB").on_hover_text(
                    "Labels and scribbles are drawn on RGB. Where the frame's thermal is a few pixels off (its edges \
                     line up best with RGB's elsewhere), move it there before learning from it.",
                );
                ui.checkbox(&mut settings.choose_features, "Choose features from strokes").on_hover_text(
                    "Hold out whole strokes, train on the others and keep the feature set (RGB + thermal, RGB, \
                     thermal, fewer scales) that predicts the held-out strokes best.",
                );
            });
            crate::app::widgets::fitted_slider(
                ui,
                egui::Slider::new(&mut settings.trees, 4..=200).logarithmic(true),
                "trees",
            );
            ui.horizontal_wrapped(|ui| {
                let text = format!("{} ({})", Command::Train.text(), Command::Train.shortcut_text());
                if ui.button(text).on_hover_text(Command::Train.help()).clicked() {
                    out.push(LearnIntent::Command(Command::Train));
                }
                if ui.button("Clear scribbles").clicked() {
                    out.push(LearnIntent::ClearScribbles);
                }
            });
            if view.busy {
                ui.horizontal_wrapped(|ui| {
                    ui.spinner();
                    ui.label(view.status);
                });
            } else if !view.status.is_empty() {
                ui.label(view.status);
            }
            if let Some(full) = view.prediction_full {
                ui.weak(if full { "prediction: full resolution" } else { "prediction: preview (1/4 resolution)" });
            }
            if let Some((dx, dy)) = view.thermal_shift {
                ui.weak(format!("thermal moved ({dx:+}, {dy:+}) px onto RGB for learning")).on_hover_text(
                    "This frame's thermal edges line up best with RGB's at that shift (registration error)",
                );
            }
            if let Some(choice) = view.selection {
                features_used(ui, choice);
            }
            ui.checkbox(&mut settings.suggest_strokes, "Suggest where to scribble next");
            if settings.suggest_strokes
                && let Some((s, class)) = &view.suggestion
            {
                ui.horizontal_wrapped(|ui| {
                    ui.label(format!("Next stroke: the ring at ({}, {}), predicted {class}", s.x, s.y)).on_hover_text(
                        format!(
                            "The least certain region not yet scribbled (mean uncertainty {:.0} %): a stroke there in \
                             its true class teaches the forest most",
                            s.uncertainty * 100.0
                        ),
                    );
                    if ui.button("Go there").clicked() {
                        out.push(LearnIntent::GoToSuggestion);
                    }
                });
            }
            ui.separator();
            ui.checkbox(&mut settings.prediction_over_labels, "Prediction over label panes");
            crate::app::widgets::fitted_slider(
                ui,
                egui::Slider::new(&mut settings.prediction_opacity, 0.0..=1.0),
                "prediction opacity",
            );
            crate::app::widgets::fitted_slider(
                ui,
                egui::Slider::new(&mut settings.low_confidence, 0.0..=1.0),
                "low-confidence mark",
            );
            ui.separator();
            ui.label("Accept prediction");
            crate::app::widgets::fitted_slider(
                ui,
                egui::Slider::new(&mut settings.accept_min_confidence, 0.0..=1.0),
                "min confidence",
            );
            ui.checkbox(&mut settings.accept_only_background, "only where label is background");
            if !view.class_names.is_empty() {
                if self.accept_classes.len() != view.class_names.len() {
                    self.accept_classes = vec![true; view.class_names.len()];
                }
                ui.horizontal_wrapped(|ui| {
                    for (keep, name) in self.accept_classes.iter_mut().zip(view.class_names) {
                        ui.checkbox(keep, name);
                    }
                });
            }
            let accept = Command::AcceptPrediction;
            if ui
                .button(format!("{} ({})", accept.text(), accept.shortcut_text()))
                .on_hover_text(accept.help())
                .clicked()
            {
                out.push(LearnIntent::Command(accept));
            }
            ui.separator();
            let has_model = view.has_model;
            if let Some(progress) = view.applying {
                ui.horizontal_wrapped(|ui| {
                    let (done, total) = progress.get();
                    ui.add(egui::ProgressBar::new(progress.fraction()).text(format!("{done}/{total} frames")));
                    if ui.button("Cancel").clicked() {
                        out.push(LearnIntent::CancelApply);
                    }
                });
            } else {
                ui.add_enabled_ui(has_model, |ui| {
                    ui.horizontal_wrapped(|ui| {
                        if ui
                            .button("Apply to split")
                            .on_hover_text("Predict every frame of this split into predictions/forest/")
                            .clicked()
                        {
                            out.push(LearnIntent::ApplyModel { only_unlabelled: false });
                        }
                        if ui.button("Apply to unlabelled").clicked() {
                            out.push(LearnIntent::ApplyModel { only_unlabelled: true });
                        }
                    });
                });
            }
            ui.separator();
            ui.label("Network (PSTNet, MFNet, ONNX)");
            let arch = &mut settings.network_architecture;
            egui::ComboBox::from_label("Architecture")
                .selected_text(arch.name())
                .show_ui(ui, |ui| {
                    for a in Architecture::ALL {
                        ui.selectable_value(arch, a, a.name()).on_hover_text(a.describe());
                    }
                })
                .response
                .on_hover_text(arch.describe());
            let backend = &mut settings.network_backend;
            egui::ComboBox::from_label("Backend")
                .selected_text(backend.label())
                .show_ui(ui, |ui| {
                    for b in BackendChoice::ALL {
                        ui.selectable_value(backend, b, b.label()).on_hover_text(b.describe());
                    }
                })
                .response
                .on_hover_text(backend.describe());
            ui.horizontal_wrapped(|ui| {
                let architecture = settings.network_architecture;
                if ui
                    .add_enabled(!view.network_loading, egui::Button::new("Load weights..."))
                    .on_hover_text(architecture.describe())
                    .clicked()
                {
                    out.push(LearnIntent::ChoosePath(PathPurpose::NetworkWeights(architecture)));
                }
                if ui.add_enabled(view.network.is_some(), egui::Button::new("Predict frame")).clicked() {
                    out.push(LearnIntent::PredictWithNetwork);
                }
            });
            if let Some(net) = view.network {
                ui.weak(format!(
                    "{}: {} classes, input {}x{}x{}, {}",
                    net.architecture.name(),
                    net.classes,
                    net.input.channels,
                    net.input_size.0,
                    net.input_size.1,
                    net.backend.name()
                ));
            }
            let has_net = view.network.is_some() && view.applying.is_none();
            ui.add_enabled_ui(has_net, |ui| {
                ui.horizontal_wrapped(|ui| {
                    ui.label("Network: apply to");
                    if ui.button("split").on_hover_text("Every frame of this split").clicked() {
                        out.push(LearnIntent::ApplyNetwork(ApplyScope::Split));
                    }
                    if ui.button("unlabelled").on_hover_text("Frames of this split without a label").clicked() {
                        out.push(LearnIntent::ApplyNetwork(ApplyScope::UnlabelledInSplit));
                    }
                    if ui.button("all").on_hover_text("Every frame of every split").clicked() {
                        out.push(LearnIntent::ApplyNetwork(ApplyScope::All));
                    }
                });
            });
            ui.horizontal_wrapped(|ui| {
                if ui.add_enabled(has_model, egui::Button::new("Save model...")).clicked() {
                    out.push(LearnIntent::ChoosePath(PathPurpose::SaveModel));
                }
                if ui.button("Load model...").clicked() {
                    out.push(LearnIntent::ChoosePath(PathPurpose::LoadModel));
                }
            });
        });
        out
    }
}

/// What the feature selection chose, its held-out score, and the other candidates' scores.
fn features_used(ui: &mut egui::Ui, choice: &forest::select::Choice) {
    let explain = "Held-out mIoU: whole strokes are held out in turn (3 folds), a small forest trained on the \
                   others predicts them, and the mean IoU over classes is taken (each class weighted equally). \
                   It says how well the strokes predict each other with a feature set; it is not the mIoU of \
                   the frame, which also depends on the regions nobody scribbled.";
    if !choice.validated() {
        ui.weak(format!("features: {} (too few strokes to compare feature sets)", choice.name)).on_hover_text(explain);
        return;
    }
    ui.label(format!("features: {} — held-out mIoU {:.2} on {} strokes", choice.name, choice.held_out, choice.strokes))
        .on_hover_text(explain);
    egui::CollapsingHeader::new("held-out mIoU per feature set").id_salt("learn-held-out").show(ui, |ui| {
        egui::Grid::new("learn-held-out-grid").striped(true).show(ui, |ui| {
            for c in &choice.candidates {
                if c.name == choice.name {
                    ui.strong(&c.name);
                    ui.strong(format!("{:.3}", c.held_out));
                } else {
                    ui.label(&c.name);
                    ui.label(format!("{:.3}", c.held_out));
                }
                ui.end_row();
            }
        });
    });
}
