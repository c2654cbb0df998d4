//! Moving between frames and datasets without losing work: opening a dataset, leaving a frame
//! (autosave, or the unsaved-changes dialog and its answer), saving, closing the window, and the
//! frame list's wiring.

use std::path::{Path, PathBuf};

use anyhow::Context as _;

use super::dialogs::{self, UnsavedChoice};
use super::frame_list::{self, Chip, FrameListView};
use super::{WorkbenchApp, learn, model_review, review};
use crate::edit::workbench::{LeaveOutcome, SaveOutcome, Workbench, WorkbenchError};
use crate::workflow::Action;

/// A choice waiting for the user in a modal dialog.
#[derive(Clone, Debug, PartialEq)]
pub(super) enum Pending {
    /// Leave the current (unsaved) frame for this one.
    Navigate(usize),
    /// Open another dataset.
    OpenDataset(PathBuf),
    /// Close the window.
    Quit,
}

impl WorkbenchApp {
    pub(super) fn open_dataset_now(&mut self, path: &Path, frame: Option<&str>) {
        let started = std::time::Instant::now();
        match Workbench::open(path).with_context(|| format!("cannot open dataset {}", path.display())) {
            Ok(mut wb) => {
                let listed = started.elapsed();
                self.release_lease();
                self.review = review::ReviewState::default();
                self.eval = model_review::ModelReviewState::default();
                self.learn = learn::LearnState::default();
                self.train.forget_dataset();
                // Scores belong to the files they were computed from: a dataset opened again
                // (after register-dataset wrote new thermal) is scored again.
                self.align.forget_dataset();
                self.watched_root = None;
                wb.autosave = self.settings.autosave;
                wb.user = self.user().map(|u| (u.to_owned(), self.settings.role));
                let index = frame.and_then(|f| wb.dataset().find(f)).unwrap_or(0);
                if !wb.dataset().frames().is_empty() {
                    let _ = wb.go_to(index);
                }
                self.open_timing = Some((listed, started.elapsed() - listed));
                self.status = format!(
                    "Opened {} ({}, {} frames in {:.2} s{})",
                    wb.dataset().root().display(),
                    wb.dataset().format().name(),
                    wb.dataset().frames().len(),
                    listed.as_secs_f64(),
                    if wb.dataset().warnings().is_empty() {
                        String::new()
                    } else {
                        match wb.dataset().warnings().len() {
                            1 => ", 1 warning".to_owned(),
                            n => format!(", {n} warnings"),
                        }
                    }
                );
                // Errors shown before were about what was open (or about an earlier attempt to
                // open); one raised while starting up (the settings file) stays to be read.
                self.clear_shown_error();
                if wb.dataset().is_read_only() {
                    self.set_error(
                        "This dataset is read-only: you can view and paint, but saving will fail.".to_owned(),
                    );
                }
                if self.class > wb.dataset().classes().max_id() {
                    self.class = 1.min(wb.dataset().classes().max_id());
                }
                self.workbench = Some(wb);
                self.interchange.forget_dataset();
                self.layers = None;
                self.fit_pending = true;
                self.polygon.clear();
                self.raw_window = None;
                self.save_settings();
            }
            Err(e) => self.set_error(format!("{e:#}")),
        }
    }

    /// Opens another dataset, first saving (or asking about) unsaved edits.
    pub fn request_open(&mut self, path: PathBuf) {
        if self.workbench.as_ref().is_some_and(Workbench::has_unsaved) {
            if self.settings.autosave {
                let errors = self.workbench.as_mut().map(Workbench::save_all).unwrap_or_default();
                if !errors.is_empty() {
                    self.set_error(format!("Not switching datasets: {}", errors.join("; ")));
                    return;
                }
            } else {
                self.pending = Some(Pending::OpenDataset(path));
                return;
            }
        }
        self.open_dataset_now(&path, None);
    }

    /// Moves to frame `index`, saving or asking first when the current frame has unsaved changes.
    pub fn navigate(&mut self, index: usize) {
        let Some(wb) = self.workbench.as_mut() else { return };
        wb.autosave = self.settings.autosave;
        match wb.go_to(index) {
            Ok(outcome) => self.after_leave(outcome),
            Err(WorkbenchError::Unsaved(_)) => self.pending = Some(Pending::Navigate(index)),
            Err(e) => self.set_error(format!("{e:#}")),
        }
    }

    pub(super) fn after_leave(&mut self, outcome: LeaveOutcome) {
        // The status line described the frame just left (a refusal, a lock, a tool hint).
        self.status.clear();
        match outcome {
            LeaveOutcome::Clean => {}
            LeaveOutcome::Saved(path) => self.status = format!("Saved {}", path.display()),
            LeaveOutcome::KeptInMemory(why) => {
                self.set_error(format!("Edits kept in memory, not saved: {why}"));
            }
            LeaveOutcome::SavedWithoutHistory(why) => {
                self.set_error(format!("Labels saved, but the review history was not updated: {why}"));
            }
        }
        self.polygon.clear();
        self.raw_window = None;
        self.learn_frame_changed();
        if let Some(e) = self.workbench.as_ref().and_then(|w| w.current_error()) {
            self.set_error(e.to_owned());
        }
        if let Some(w) = self.workbench.as_mut().and_then(Workbench::take_scribble_warning) {
            self.set_error(w);
        }
        self.save_settings();
    }

    pub(super) fn step_frame(&mut self, delta: isize) {
        let visible = self.visible_frames();
        if visible.is_empty() {
            return;
        }
        let current = self.workbench.as_ref().and_then(Workbench::current_index);
        let pos = current.and_then(|c| visible.iter().position(|&i| i == c));
        let next = match (pos, delta) {
            (Some(p), d) => (p as isize + d).clamp(0, visible.len() as isize - 1) as usize,
            (None, d) if d < 0 => visible.len() - 1,
            (None, _) => 0,
        };
        if Some(visible[next]) != current {
            self.navigate(visible[next]);
        }
    }

    /// Saves the current frame (Ctrl+S): only what differs from the files.
    pub fn save(&mut self) {
        self.save_for(None);
    }

    /// Saves the current frame, before `action` is recorded when there is one (a submit of a
    /// frame with no label file writes the all-background labels it shows).
    pub(super) fn save_for(&mut self, action: Option<Action>) {
        let Some(wb) = self.workbench.as_mut() else { return };
        let result = match action {
            Some(action) => wb.save_before(action),
            None => wb.save_current(),
        };
        match result {
            Ok(outcome) => {
                self.status = match outcome {
                    SaveOutcome::Nothing => "Nothing to save: no label pixel or scribble changed".into(),
                    SaveOutcome::Labels(path) => format!("Saved {}", path.display()),
                    SaveOutcome::Scribbles(path) => {
                        format!("No label pixel changed; scribbles saved to {}", path.display())
                    }
                };
                self.clear_error_if(|e| e.starts_with("Save failed"));
            }
            Err(e @ WorkbenchError::History(_)) => self.set_error(format!("{e:#}")),
            Err(e) => self.set_error(format!("Save failed, edits kept in memory: {e:#}")),
        }
        self.reload_review();
    }

    pub(super) fn on_close_requested(&mut self, ctx: &egui::Context) {
        self.release_lease();
        let unsaved = self.workbench.as_ref().is_some_and(Workbench::has_unsaved);
        if unsaved && self.settings.autosave {
            let errors = self.workbench.as_mut().map(Workbench::save_all).unwrap_or_default();
            if !errors.is_empty() {
                ctx.send_viewport_cmd(egui::ViewportCommand::CancelClose);
                self.set_error(format!("Not closing: saving failed: {}", errors.join("; ")));
                self.pending = Some(Pending::Quit);
                return;
            }
        } else if unsaved {
            ctx.send_viewport_cmd(egui::ViewportCommand::CancelClose);
            self.pending = Some(Pending::Quit);
            return;
        }
        self.save_settings();
    }

    pub(super) fn frame_list_ui(&mut self, ui: &mut egui::Ui) {
        let Some(wb) = &self.workbench else {
            ui.label("No dataset");
            return;
        };
        let visible = self.visible_frames();
        let dirty = |i: usize| wb.is_frame_dirty(i);
        let tag = |i: usize| {
            let status = self.review.statuses.get(i).and_then(Option::as_ref);
            format!("{}{}{}", frame_list::state_tag(status), self.eval.tag(i), self.align.tag(i))
        };
        let mut review_chips = self.eval_chips();
        review_chips.extend(self.align_chips());
        let view = FrameListView {
            dataset: wb.dataset(),
            visible: &visible,
            current: wb.current_index(),
            scroll_to_current: self.fit_pending,
            dirty: &dirty,
            tag: &tag,
            review_chips: &review_chips,
        };
        let answer = self.frame_list.ui(ui, &view);
        match answer.removed {
            Some(Chip::AlignOrder) => self.align.worst_first = false,
            Some(chip) => self.remove_eval_chip(chip),
            None => {}
        }
        if let Some(i) = answer.clicked {
            self.navigate(i);
        }
    }

    pub(super) fn dialogs_ui(&mut self, ctx: &egui::Context) {
        if self.user().is_none()
            && self.workbench.is_some()
            && let Some(name) = self.user_prompt.ui(ctx, &mut self.settings.role)
        {
            self.set_user(name);
        }
        self.dashboard_ui(ctx);
        self.eval_window_ui(ctx);
        self.stats_window_ui(ctx);
        self.calibration_window_ui(ctx);
        self.train_window_ui(ctx);
        self.camera_window_ui(ctx);
        self.interchange_ui(ctx);
        if self.show_help {
            self.show_help = dialogs::hotkeys_window(ctx);
        }
        let Some(pending) = self.pending.clone() else { return };
        let frame_name = self
            .workbench
            .as_ref()
            .and_then(|w| w.current_index().and_then(|i| w.dataset().frames().get(i)).map(|f| f.name.clone()))
            .unwrap_or_default();
        let asking_about = (pending != Pending::Quit).then_some(frame_name.as_str());
        let Some(choice) = dialogs::unsaved_dialog(ctx, asking_about) else { return };
        self.pending = None;
        if choice == UnsavedChoice::Cancel {
            return;
        }
        self.resolve_pending(ctx, pending, choice);
    }

    /// Carries out the user's answer to the unsaved-changes dialog.
    fn resolve_pending(&mut self, ctx: &egui::Context, pending: Pending, choice: UnsavedChoice) {
        let Some(wb) = self.workbench.as_mut() else { return };
        if let Pending::Quit = pending {
            let errors = if choice == UnsavedChoice::Save { wb.save_all() } else { Vec::new() };
            if errors.is_empty() {
                self.allow_close = true;
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            } else {
                self.set_error(format!("Saving failed: {}", errors.join("; ")));
            }
            return;
        }
        let outcome = match choice {
            UnsavedChoice::Discard => {
                wb.discard_current();
                self.layers = None;
                LeaveOutcome::Clean
            }
            c => wb.leave_current(c == UnsavedChoice::Save),
        };
        let save_failed = choice == UnsavedChoice::Save && matches!(outcome, LeaveOutcome::KeptInMemory(_));
        match pending {
            Pending::Navigate(index) => {
                if let Err(e) = wb.go_to(index) {
                    self.set_error(format!("{e:#}"));
                }
                self.after_leave(outcome);
            }
            Pending::OpenDataset(path) => {
                if save_failed {
                    self.after_leave(outcome);
                } else {
                    self.open_dataset_now(&path, None);
                }
            }
            Pending::Quit => {}
        }
    }
}
