//! The statistics window: class shares (the paper's Table I), per-class IoU of prediction A and
//! frames per workflow state, as rows of name, bar and value. Kept as rows rather than egui_plot
//! charts (which the Train window's curves use): each row reads as text (screen readers, the widget
//! map, tests), the names need no rotated axis labels, and the window stays one column wide.

use egui::{Color32, Rect, Sense, Vec2};

use crate::base::classes::ClassSet;
use crate::eval::metrics::Convention;
use crate::eval::review::{self, FrameErrorList};
use crate::eval::stats::DatasetStats;
use crate::workflow::FrameState;

/// The statistics window's state.
#[derive(Default)]
pub struct StatsWindow {
    /// The window is open.
    pub open: bool,
    /// The dataset's statistics, once computed.
    pub stats: Option<DatasetStats>,
    /// The job computing them (every label of the dataset: seconds at 100,000 frames the first
    /// time), while it runs.
    pub job: Option<crate::base::jobs::Job<DatasetStats>>,
}

impl StatsWindow {
    /// Shows the window while open, over `stats` (the app computes them once, when it opens):
    /// `errors` are prediction A's per-frame errors, `states` the frames per workflow state.
    pub fn ui(&mut self, ctx: &egui::Context, classes: &ClassSet, errors: &FrameErrorList, states: [usize; 7]) {
        if !self.open {
            return;
        }
        let (total, _, _) = review::total_confusion(errors, classes.len());
        let mut open = true;
        crate::app::dialogs::fitted_window("Statistics", ctx, egui::Align2::LEFT_TOP).open(&mut open).show(ctx, |ui| {
            if self.stats.is_none() {
                ui.horizontal(|ui| {
                    ui.spinner();
                    ui.label("Counting every label's classes…");
                });
            }
            if let Some(stats) = &self.stats
                && let Some(all) = stats.groups.get("all")
            {
                ui.label(format!("Pixel share per class ({} labelled frames; log scale)", all.frames));
                for (i, c) in classes.classes.iter().enumerate() {
                    let share = all.pixel_share[i];
                    // Log scale from 0.01 % to 100 %: foreground classes are ~1 % of pixels.
                    let f = ((share.max(0.01)).log10() + 2.0) / 4.0;
                    bar_row(ui, &c.name, f as f32, class_color(c.color), format!("{share:.3} %"));
                }
                ui.separator();
                ui.label("Frames containing the class");
                for (i, c) in classes.classes.iter().enumerate().skip(1) {
                    bar_row(
                        ui,
                        &c.name,
                        (all.instance_share[i] / 100.0) as f32,
                        class_color(c.color),
                        format!("{:.1} %", all.instance_share[i]),
                    );
                }
            }
            if total.total() > 0 {
                ui.separator();
                ui.label("IoU per class, prediction A (pst900 convention)");
                for (i, v) in total.iou(Convention::Pst900).into_iter().enumerate() {
                    bar_row(
                        ui,
                        &classes.name_of(i as u8),
                        v as f32,
                        Color32::from_rgb(90, 160, 230),
                        format!("{v:.3}"),
                    );
                }
            }
            ui.separator();
            ui.label("Frames per workflow state");
            let max = states.iter().copied().max().unwrap_or(1).max(1);
            for (s, n) in FrameState::ALL.iter().zip(states) {
                bar_row(ui, s.name(), n as f32 / max as f32, Color32::from_rgb(230, 200, 80), n.to_string());
            }
        });
        self.open = open;
    }
}

fn class_color(c: [u8; 3]) -> Color32 {
    // Black (background) would vanish on the dark theme.
    if c == [0, 0, 0] { Color32::from_gray(120) } else { Color32::from_rgb(c[0], c[1], c[2]) }
}

fn bar_row(ui: &mut egui::Ui, name: &str, fraction: f32, color: Color32, value: String) {
    ui.horizontal(|ui| {
        ui.add_sized([130.0, 14.0], egui::Label::new(name));
        let (rect, _) = ui.allocate_exact_size(Vec2::new(200.0, 12.0), Sense::hover());
        ui.painter().rect_filled(rect, 2.0, Color32::from_gray(45));
        ui.painter().rect_filled(
            Rect::from_min_size(rect.min, Vec2::new(rect.width() * fraction.clamp(0.0, 1.0), rect.height())),
            2.0,
            color,
        );
        ui.label(value);
    });
}
