//! The progress dashboard window: frames per state, work per annotator and verifier. It shows a
//! [`Dashboard`] a background job computed (every sidecar of 100,000 frames takes about half a
//! second even from the index: too long for the UI thread) and asks for a fresh one with its
//! Refresh button.

use egui::{Color32, Rect, Vec2};

use crate::workflow::FrameState;
use crate::workflow::ops::Dashboard;

/// The dashboard window's state.
#[derive(Default)]
pub struct DashboardWindow {
    /// The window is open.
    pub open: bool,
    /// The counts shown (the app fills them when the window opens and after workflow actions).
    pub data: Option<Dashboard>,
    /// The job counting them, while it runs.
    pub job: Option<crate::base::jobs::Job<Dashboard>>,
}

impl DashboardWindow {
    /// Shows the window while open. Returns true when it needs fresh counts: it has none yet, or
    /// the user pressed Refresh.
    pub fn ui(&mut self, ctx: &egui::Context) -> bool {
        if !self.open {
            return false;
        }
        let counting = self.job.is_some();
        let mut refresh = self.data.is_none() && !counting;
        let mut open = true;
        crate::app::dialogs::fitted_window("Progress", ctx, egui::Align2::CENTER_TOP).open(&mut open).show(ctx, |ui| {
            let Some(dash) = &self.data else {
                ui.horizontal(|ui| {
                    ui.spinner();
                    ui.label("Counting every frame's review record…");
                });
                return;
            };
            let total: usize = dash.states.values().sum::<usize>().max(1);
            egui::Grid::new("dash").show(ui, |ui| {
                for s in FrameState::ALL {
                    let n = dash.states.get(s.name()).copied().unwrap_or(0);
                    ui.label(s.name());
                    bar(ui, n as f32 / total as f32, state_color(s));
                    ui.label(n.to_string());
                    ui.end_row();
                }
            });
            ui.separator();
            ui.label(format!("open issues {}   rejection rate {:.1} %", dash.open_issues, dash.rejection_rate * 100.0));
            let max_ann = dash.per_annotator.values().copied().max().unwrap_or(1).max(1);
            egui::Grid::new("dash-people").show(ui, |ui| {
                for (u, n) in &dash.per_annotator {
                    ui.label(format!("annotator {u}"));
                    bar(ui, *n as f32 / max_ann as f32, Color32::from_rgb(90, 160, 230));
                    ui.label(format!("{n} submitted"));
                    ui.end_row();
                }
                for (u, c) in &dash.per_verifier {
                    let all = (c.verified + c.rejected).max(1);
                    ui.label(format!("verifier {u}"));
                    bar(ui, c.verified as f32 / all as f32, Color32::from_rgb(90, 200, 90));
                    ui.label(format!("{} verified, {} rejected", c.verified, c.rejected));
                    ui.end_row();
                }
            });
            for d in &dash.damaged {
                ui.colored_label(Color32::from_rgb(255, 120, 100), d);
            }
            ui.horizontal(|ui| {
                refresh = ui.add_enabled(!counting, egui::Button::new("Refresh")).clicked();
                if counting {
                    ui.spinner();
                }
            });
        });
        self.open = open;
        refresh
    }
}

fn bar(ui: &mut egui::Ui, fraction: f32, color: Color32) {
    let (rect, _) = ui.allocate_exact_size(Vec2::new(160.0, 12.0), egui::Sense::hover());
    ui.painter().rect_filled(rect, 2.0, Color32::from_gray(45));
    let filled = Rect::from_min_size(rect.min, Vec2::new(rect.width() * fraction.clamp(0.0, 1.0), rect.height()));
    ui.painter().rect_filled(filled, 2.0, color);
}

fn state_color(s: FrameState) -> Color32 {
    match s {
        FrameState::Unlabeled => Color32::from_gray(110),
        FrameState::Prelabeled => Color32::from_rgb(150, 120, 200),
        FrameState::InProgress => Color32::from_rgb(90, 160, 230),
        FrameState::Submitted => Color32::from_rgb(230, 200, 80),
        FrameState::Verified => Color32::from_rgb(90, 200, 90),
        FrameState::NeedsRelabel => Color32::from_rgb(240, 110, 80),
        FrameState::Relabeled => Color32::from_rgb(240, 170, 60),
    }
}
