//! The model review window: prediction sets A and B, per-class IoU under a convention, sorting and
//! error filters, the clickable confusion matrix, and the send-back button.

use egui::{Color32, Pos2, Rect, Sense, Vec2};

use super::ModelReviewState;
use crate::base::classes::ClassSet;
use crate::eval::metrics::{self, Confusion, Convention};
use crate::eval::review::{self, DiffFilter, SortKey};
use crate::predict::UncertaintyKey;

/// What the model review window asks for.
#[derive(Clone, Debug, PartialEq)]
pub enum ModelReviewIntent {
    /// Set A or B changed: evaluate again.
    SetsChanged,
    /// Ask for a folder of prediction PNGs to load as set A or B.
    ChooseFolder {
        /// As set B (else A).
        as_b: bool,
    },
    /// Look for prediction sets stored in the dataset again.
    Rescan,
    /// A confusion-matrix cell was clicked (label, prediction).
    SelectCell(u8, u8),
    /// Send the frame back with an issue at the selected errors.
    SendBack,
}

/// The model review window: sets A and B, the per-class table, sorting and filters, the clickable
/// confusion matrix. Choices (sets, sort, filter, convention) are edited in `state`; what needs the
/// app comes back as intents. `send_back_refusal` says why the send-back button is disabled (the
/// app's rule); `None` enables it.
pub fn window(
    ctx: &egui::Context,
    state: &mut ModelReviewState,
    classes: &ClassSet,
    send_back_refusal: Option<&str>,
) -> Vec<ModelReviewIntent> {
    let mut out = Vec::new();
    if !state.open {
        return out;
    }
    let mut open = true;
    let mut load_folder = None;
    crate::app::dialogs::placed_window("Model review", ctx, egui::Align2::RIGHT_TOP)
        .open(&mut open)
        .default_width(430.0)
        .show(ctx, |ui| {
            let names: Vec<String> = state.sets.iter().map(|s| format!("{} ({} frames)", s.name, s.count())).collect();
            let mut changed = false;
            ui.horizontal(|ui| {
                for (label, slot) in [("A", &mut state.a), ("B", &mut state.b)] {
                    let text = slot.and_then(|i| names.get(i).cloned()).unwrap_or_else(|| "none".into());
                    egui::ComboBox::new(("pred-set", label), label).selected_text(text).show_ui(ui, |ui| {
                        if label == "B" {
                            changed |= ui.selectable_value(slot, None, "none").changed();
                        }
                        for (i, n) in names.iter().enumerate() {
                            changed |= ui.selectable_value(slot, Some(i), n).changed();
                        }
                    });
                }
            });
            ui.horizontal(|ui| {
                if ui.button("Load folder as A…").clicked() {
                    load_folder = Some(false);
                }
                if ui.button("Load folder as B…").clicked() {
                    load_folder = Some(true);
                }
                if ui
                    .button("Rescan")
                    .on_hover_text("Find prediction sets written since (e.g. by `rgbt-label prelabel`)")
                    .clicked()
                {
                    out.push(ModelReviewIntent::Rescan);
                }
            });
            if state.sets.is_empty() {
                ui.label(
                    "No prediction sets yet. Write one with the Learn panel's Apply to split (the pixel forest or a \
                     loaded network) or `rgbt-label prelabel`, then Rescan; or load a folder of prediction PNGs.",
                );
            }
            if changed {
                out.push(ModelReviewIntent::SetsChanged);
            }
            if state.job.is_some() {
                ui.label("Evaluating…");
            }
            summary_ui(ui, state, classes, send_back_refusal, &mut out);
        });
    state.open = open;
    if let Some(as_b) = load_folder {
        out.push(ModelReviewIntent::ChooseFolder { as_b });
    }
    out
}

fn summary_ui(
    ui: &mut egui::Ui,
    state: &mut ModelReviewState,
    classes: &ClassSet,
    send_back_refusal: Option<&str>,
    out: &mut Vec<ModelReviewIntent>,
) {
    let k = classes.len();
    let (total, frames, bad) = review::total_confusion(&state.errors, k);
    let convention = state.convention.unwrap_or_else(|| review::default_convention(classes));
    ui.horizontal(|ui| {
        ui.label(format!(
            "{frames} frames evaluated{}",
            if bad > 0 { format!(", {bad} unreadable") } else { String::new() }
        ));
        egui::ComboBox::new("convention", "convention").selected_text(convention.name()).show_ui(ui, |ui| {
            for c in [Convention::Pst900, Convention::Rtfnet, Convention::Mfnet] {
                if ui.selectable_label(convention == c, c.name()).clicked() {
                    state.convention = Some(c);
                }
            }
        });
    });
    ui.horizontal_wrapped(|ui| {
        ui.label("sort:");
        let mut sort = state.sort;
        ui.selectable_value(&mut sort, SortKey::Dataset, "dataset order");
        ui.selectable_value(&mut sort, SortKey::WorstIou, "worst IoU");
        ui.selectable_value(&mut sort, SortKey::FalsePositives, "most FP");
        ui.selectable_value(&mut sort, SortKey::FalseNegatives, "most FN");
        if state.disagreement.is_some() {
            ui.selectable_value(&mut sort, SortKey::Disagreement, "A vs B");
        }
        let scored = state.uncertainty.iter().flatten().count();
        let hint = if scored > 0 {
            format!("{scored} frame(s) of set A carry their uncertainty: least certain first (no label needed)")
        } else {
            "Set A stores no per-frame uncertainty (pre-label with a network or the forest first)".to_owned()
        };
        for (key, text) in [(UncertaintyKey::Margin, "least certain"), (UncertaintyKey::Entropy, "highest entropy")] {
            let chosen = SortKey::LeastCertain(key);
            let button = ui.add_enabled(scored > 0, egui::Button::selectable(sort == chosen, text));
            if button.on_hover_text(&hint).on_disabled_hover_text(&hint).clicked() {
                sort = chosen;
            }
        }
        egui::ComboBox::new("class-sort", "class IoU")
            .selected_text(match sort {
                SortKey::ClassIou(c) => classes.name_of(c),
                _ => "-".into(),
            })
            .show_ui(ui, |ui| {
                for c in &classes.classes {
                    ui.selectable_value(&mut sort, SortKey::ClassIou(c.id), &c.name);
                }
            });
        state.sort = sort;
    });
    ui.horizontal(|ui| {
        let text = match state.filter {
            DiffFilter::All => "all classes".to_owned(),
            DiffFilter::Class(c) => classes.name_of(c),
            DiffFilter::Cell(a, b) => format!("{} as {}", classes.name_of(a), classes.name_of(b)),
        };
        egui::ComboBox::new("error-filter", "errors shown").selected_text(text).show_ui(ui, |ui| {
            ui.selectable_value(&mut state.filter, DiffFilter::All, "all classes");
            for c in classes.classes.iter().skip(1) {
                ui.selectable_value(&mut state.filter, DiffFilter::Class(c.id), &c.name);
            }
        });
    });
    if frames == 0 {
        return;
    }
    let iou_a = total.iou(convention);
    // Per-class IoU of B against the labels, for the side-by-side comparison.
    let iou_b = state.errors_b.as_ref().map(|list| review::total_confusion(list, k).0.iou(convention));
    egui::Grid::new("per-class").striped(true).show(ui, |ui| {
        ui.label("class");
        ui.label("IoU A");
        if iou_b.is_some() {
            ui.label("IoU B");
        }
        ui.end_row();
        for c in &classes.classes {
            ui.label(&c.name);
            ui.label(fmt(iou_a[c.id as usize]));
            if let Some(b) = &iou_b {
                ui.label(fmt(b[c.id as usize]));
            }
            ui.end_row();
        }
        ui.label("mean");
        ui.label(fmt(metrics::mean(&iou_a)));
        if let Some(b) = &iou_b {
            ui.label(fmt(metrics::mean(b)));
        }
        ui.end_row();
    });
    ui.label(format!(
        "convention {}, at the prediction's size, labels resized by nearest (as `rgbt-label eval`)",
        convention.name()
    ));
    ui.separator();
    ui.label("Confusion matrix (rows = label, columns = prediction A); click a cell to list its frames and highlight its pixels");
    confusion_ui(ui, state.filter, &total, classes, out);
    ui.horizontal(|ui| {
        if state.filter != DiffFilter::All && ui.button("Show all errors").clicked() {
            state.filter = DiffFilter::All;
        }
        let mut button =
            ui.add_enabled(send_back_refusal.is_none(), egui::Button::new("Send back with issue at error region (X)"));
        if let Some(why) = send_back_refusal {
            button = button.on_disabled_hover_text(format!("Not now: {why}"));
        }
        if button.clicked() {
            out.push(ModelReviewIntent::SendBack);
        }
    });
    ui.horizontal(|ui| {
        legend(ui, review::TRUE_POSITIVE, "true positive");
        legend(ui, review::FALSE_POSITIVE, "false positive");
        legend(ui, review::FALSE_NEGATIVE, "false negative");
        legend(ui, review::SELECTED_CELL, "selected cell");
    });
}

fn confusion_ui(
    ui: &mut egui::Ui,
    filter: DiffFilter,
    cf: &Confusion,
    classes: &ClassSet,
    out: &mut Vec<ModelReviewIntent>,
) {
    let k = cf.classes();
    let cell = 34.0;
    // Rows are the labels, columns the predictions; both carry class names (columns abbreviated to
    // the cell's width, full names on hover).
    let (row_names, header) = (90.0, 30.0);
    let (rect, response) =
        ui.allocate_exact_size(Vec2::new(cell * k as f32 + row_names, cell * k as f32 + header + 4.0), Sense::click());
    response.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Table, true, "confusion matrix"));
    let painter = ui.painter_at(rect);
    let origin = rect.min + Vec2::new(row_names, header);
    let small = egui::FontId::proportional(10.0);
    painter.text(rect.min, egui::Align2::LEFT_TOP, "rows: label, columns: predicted", small.clone(), Color32::GRAY);
    for p in 0..k {
        let short: String = classes.name_of(p as u8).chars().take(5).collect();
        painter.text(
            Pos2::new(origin.x + (p as f32 + 0.5) * cell, origin.y - 3.0),
            egui::Align2::CENTER_BOTTOM,
            short,
            small.clone(),
            Color32::LIGHT_GRAY,
        );
    }
    for g in 0..k {
        painter.text(
            Pos2::new(rect.min.x, origin.y + (g as f32 + 0.5) * cell),
            egui::Align2::LEFT_CENTER,
            classes.name_of(g as u8),
            egui::FontId::proportional(11.0),
            Color32::LIGHT_GRAY,
        );
        let row: u64 = (0..k).map(|p| cf.get(g, p)).sum();
        for p in 0..k {
            let v = cf.get(g, p);
            // Row-normalised, on a square-root scale so small confusions stay visible.
            let f = if row == 0 { 0.0 } else { (v as f32 / row as f32).sqrt() };
            let r = Rect::from_min_size(origin + Vec2::new(p as f32 * cell, g as f32 * cell), Vec2::splat(cell - 2.0));
            let color = if g == p {
                Color32::from_rgb(20, (60.0 + 180.0 * f) as u8, 60)
            } else {
                Color32::from_rgb((50.0 + 205.0 * f) as u8, 40, 40)
            };
            painter.rect_filled(r, 2.0, color);
            if filter == DiffFilter::Cell(g as u8, p as u8) {
                painter.rect_stroke(r, 2.0, egui::Stroke::new(2.0, Color32::YELLOW), egui::StrokeKind::Inside);
            }
            let text = if v >= 10_000 { format!("{}k", v / 1000) } else { v.to_string() };
            painter.text(r.center(), egui::Align2::CENTER_CENTER, text, small.clone(), Color32::WHITE);
        }
    }
    if let Some(pos) = response.hover_pos() {
        let d = pos - origin;
        let (p, g) = ((d.x / cell).floor() as i64, (d.y / cell).floor() as i64);
        if (0..k as i64).contains(&p) && (0..k as i64).contains(&g) {
            let (g, p) = (g as usize, p as usize);
            response.clone().on_hover_text(format!(
                "label {}, predicted {}: {} px (click to list these frames)",
                classes.name_of(g as u8),
                classes.name_of(p as u8),
                cf.get(g, p)
            ));
        }
    }
    if response.clicked()
        && let Some(pos) = response.interact_pointer_pos()
    {
        let d = pos - origin;
        if d.x >= 0.0 && d.y >= 0.0 {
            let (p, g) = ((d.x / cell) as usize, (d.y / cell) as usize);
            if p < k && g < k {
                out.push(ModelReviewIntent::SelectCell(g as u8, p as u8));
            }
        }
    }
}

fn fmt(v: f64) -> String {
    if v.is_nan() { "NaN".into() } else { format!("{v:.4}") }
}

fn legend(ui: &mut egui::Ui, c: [u8; 4], text: &str) {
    let (r, _) = ui.allocate_exact_size(Vec2::splat(12.0), Sense::hover());
    ui.painter().rect_filled(r, 2.0, Color32::from_rgb(c[0], c[1], c[2]));
    ui.label(text);
}
