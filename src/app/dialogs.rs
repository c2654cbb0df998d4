//! The modal dialogs and the help window. Each shows what it is given and returns the user's
//! answer as a value; the app acts on it.

use super::commands::{self, Command};
use crate::workflow::Role;

/// The user's answer to the unsaved-changes dialog.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UnsavedChoice {
    /// Save, then go on.
    Save,
    /// Keep the edits in memory without saving (the frame stays marked `*`); not offered on quit.
    KeepInMemory,
    /// Drop the edits, then go on.
    Discard,
    /// Stay where we are.
    Cancel,
}

/// Asks what to do with unsaved edits before leaving `frame` (`None`: before quitting, about every
/// frame). Returns the answer once the user gives one.
pub fn unsaved_dialog(ctx: &egui::Context, frame: Option<&str>) -> Option<UnsavedChoice> {
    let mut choice = None;
    egui::Modal::new(egui::Id::unique("unsaved")).show(ctx, |ui| {
        ui.heading("Unsaved changes");
        match frame {
            None => ui.label("Some frames have unsaved label edits."),
            Some(name) => ui.label(format!("Frame {name} has unsaved label edits.")),
        };
        ui.horizontal(|ui| {
            if ui.button("Save").clicked() {
                choice = Some(UnsavedChoice::Save);
            }
            if frame.is_some()
                && ui
                    .button("Keep in memory")
                    .on_hover_text("Keep the edits without saving; the frame stays marked *")
                    .clicked()
            {
                choice = Some(UnsavedChoice::KeepInMemory);
            }
            if ui.button("Discard").clicked() {
                choice = Some(UnsavedChoice::Discard);
            }
            if ui.button("Cancel").clicked() {
                choice = Some(UnsavedChoice::Cancel);
            }
        });
    });
    choice
}

/// The hotkey table, from the command table. Returns false when the user closed it.
pub fn hotkeys_window(ctx: &egui::Context) -> bool {
    let mut open = true;
    fitted_window("Hotkeys", ctx, egui::Align2::CENTER_TOP).open(&mut open).show(ctx, |ui| {
        egui::Grid::new("hotkeys").striped(true).show(ui, |ui| {
            for c in Command::ALL {
                ui.label(c.shortcuts_text());
                ui.label(c.help());
                ui.end_row();
            }
            ui.label("0 … 9");
            ui.label("Select class by id");
            ui.end_row();
            for (k, what) in commands::HELD_KEYS {
                ui.label(k);
                ui.label(what);
                ui.end_row();
            }
        });
    });
    open
}

/// Where a tool window first opens: `anchor` says which part of the window area (centre top, right
/// top, ...) it hangs from, below the menu bar, so it never covers the menu or the frame list when it
/// first appears; it is no taller than the window (it scrolls instead) and stays inside it.
pub fn placed_window<'a>(title: &'a str, ctx: &egui::Context, anchor: egui::Align2) -> egui::Window<'a> {
    let area = ctx.content_rect().shrink2(egui::vec2(12.0, 0.0));
    // Each window opens one title bar lower than the windows already open, so that none opens over
    // another's title and close button (the position only counts when the window first appears).
    let this = egui::Id::unique(title);
    let others = ctx.memory(|m| {
        m.areas().visible_layer_ids().iter().filter(|l| l.order == egui::Order::Middle && l.id != this).count()
    });
    let top = area.top() + 40.0 + 32.0 * others.min(8) as f32;
    let x = match anchor.x() {
        egui::Align::Min => area.left() + 270.0,
        egui::Align::Center => area.center().x,
        egui::Align::Max => area.right() - 310.0,
    };
    let height = (area.bottom() - top - 40.0).max(200.0);
    // The id named by the title alone (windows.rs finds a window's layer by it).
    egui::Window::new(title)
        .id(this)
        .pivot(egui::Align2([anchor.x(), egui::Align::Min]))
        .default_pos(egui::pos2(x, top))
        // A resizable window starts as tall as fits (it scrolls within).
        .default_height(height)
        .max_height(height)
        .constrain_to(area)
        .vscroll(true)
}

/// A [`placed_window`] that is not resizable and as tall as its content, scrolling only when that
/// is taller than fits (a non-resizable window kept the placed window's full height, mostly empty).
pub fn fitted_window<'a>(title: &'a str, ctx: &egui::Context, anchor: egui::Align2) -> egui::Window<'a> {
    let fits = (ctx.content_rect().bottom() - 80.0).max(200.0);
    // Auto-sizing alone would let full-width rows (separators) stretch the window across the
    // screen: egui's own default width, which callers may widen.
    placed_window(title, ctx, anchor).auto_sized().vscroll(true).max_height(fits).default_width(320.0)
}

/// The first-run question "who is labelling?": the name being typed.
#[derive(Default)]
pub struct UserPrompt {
    name: String,
}

impl UserPrompt {
    /// Shows the prompt; `role` is chosen in place. Returns the name once the user confirms one.
    pub fn ui(&mut self, ctx: &egui::Context, role: &mut Role) -> Option<String> {
        let mut done = false;
        egui::Modal::new(egui::Id::unique("who-are-you")).show(ctx, |ui| {
            ui.heading("Who is labelling?");
            ui.label("Your name goes into each frame's review history.");
            let edit = ui.add(egui::TextEdit::singleline(&mut self.name).hint_text("your name"));
            ui.horizontal(|ui| {
                ui.selectable_value(role, Role::Annotator, "Annotator");
                ui.selectable_value(role, Role::Verifier, "Verifier");
            });
            let enter = edit.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
            done = (ui.button("OK").clicked() || enter) && !self.name.trim().is_empty();
        });
        done.then(|| self.name.trim().to_owned())
    }
}
