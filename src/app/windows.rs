//! The tool windows as one set (each opened through `dialogs::placed_window`, whose id is its
//! title's): which one has the user's attention (the last one clicked or
//! opened), Esc to close it, and quitting.

use super::WorkbenchApp;

/// The tool windows' titles (egui names a window's layer after its title).
const TOOL_WINDOWS: [&str; 9] = [
    "Hotkeys",
    "Progress",
    "Model review",
    "Statistics",
    "Calibrate rig",
    "Thermal camera",
    "Export labels",
    "Import labels",
    "Train network",
];

/// The tool windows' layer ids with their titles, and the path dialog's, for the widget map.
pub(super) fn named_layers() -> Vec<(egui::Id, &'static str)> {
    let mut layers: Vec<(egui::Id, &'static str)> = TOOL_WINDOWS.iter().map(|t| (egui::Id::unique(*t), *t)).collect();
    layers.push((egui::Id::unique("path-dialog"), "Path dialog"));
    layers
}

impl WorkbenchApp {
    fn window_flag(&mut self, title: &str) -> Option<&mut bool> {
        Some(match title {
            "Hotkeys" => &mut self.show_help,
            "Progress" => &mut self.review.dashboard.open,
            "Model review" => &mut self.eval.open,
            "Statistics" => &mut self.eval.stats.open,
            "Calibrate rig" => &mut self.calibration.open,
            "Thermal camera" => &mut self.camera_window.open,
            "Export labels" => &mut self.interchange.export_open,
            "Import labels" => &mut self.interchange.import_open,
            "Train network" => &mut self.train.open,
            _ => return None,
        })
    }

    /// Called once a frame before the keys: a press inside a tool window gives it the attention,
    /// a press anywhere else (a pane, a panel) takes it away.
    pub(super) fn track_window_focus(&mut self, ctx: &egui::Context) {
        let pressed_at = ctx.input(|i| if i.pointer.any_pressed() { i.pointer.interact_pos() } else { None });
        if let Some(pos) = pressed_at {
            self.focused_window = ctx
                .layer_id_at(pos)
                .filter(|l| l.order == egui::Order::Middle)
                .and_then(|l| TOOL_WINDOWS.into_iter().find(|t| egui::Id::unique(*t) == l.id));
        }
    }

    /// Opens or closes the tool window `title`; one that opens gets the attention.
    pub(super) fn toggle_window(&mut self, title: &'static str) {
        let Some(open) = self.window_flag(title) else { return };
        *open = !*open;
        let now_open = *open;
        if now_open {
            self.focused_window = Some(title);
        } else if self.focused_window == Some(title) {
            self.focused_window = None;
        }
    }

    /// Esc: closes the tool window that has the attention, if it is open. Returns whether one was.
    pub(super) fn close_focused_window(&mut self) -> bool {
        let Some(title) = self.focused_window.take() else { return false };
        match self.window_flag(title) {
            Some(open) if *open => {
                *open = false;
                true
            }
            _ => false,
        }
    }

    /// Whether the tool window with the attention is open (so Esc has something to close).
    pub(super) fn focused_window_is_open(&mut self) -> bool {
        let Some(title) = self.focused_window else { return false };
        self.window_flag(title).is_some_and(|open| *open)
    }

    /// The tool window that has the attention, if any.
    pub fn focused_window(&self) -> Option<&'static str> {
        self.focused_window
    }

    /// Once, on the first frame that knows the screen's size: a window larger than the screen
    /// (a size remembered from a bigger one) is made to fit it, and a first start's window that
    /// was not maximised (no window manager, or one that ignores the request) takes the screen.
    pub(super) fn fit_window_to_screen(&mut self, ctx: &egui::Context) {
        if self.fitted_to_screen == Some(true) {
            return;
        }
        let (screen, inner) = ctx.input(|i| (i.viewport().monitor_size, i.viewport().inner_rect));
        let (Some(screen), Some(inner)) = (screen, inner) else { return };
        if screen.x < 1.0 || screen.y < 1.0 {
            return;
        }
        let first_start = self.fitted_to_screen.is_some();
        self.fitted_to_screen = Some(true);
        let size = inner.size();
        let too_large = size.x > screen.x + 0.5 || size.y > screen.y + 0.5;
        let first_start_small = first_start && (size.x < 0.9 * screen.x || size.y < 0.9 * screen.y);
        if too_large || first_start_small {
            ctx.send_viewport_cmd(egui::ViewportCommand::OuterPosition(egui::Pos2::ZERO));
            ctx.send_viewport_cmd(egui::ViewportCommand::InnerSize(screen));
        }
    }

    /// File > Quit (Ctrl+Q): asks the window to close, which saves or asks about unsaved edits
    /// first, as the window's own close button does.
    pub(super) fn quit(&mut self) {
        if let Some(ctx) = &self.ctx {
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
    }
}
