//! The Review section of the right panel: user and role, the frame's lease and state, the
//! annotator and verifier actions, the issue form and the issue list. It reads a [`ReviewView`]
//! and returns [`ReviewIntent`]s; the app carries them out.

use std::path::PathBuf;

use egui::Color32;

use super::LockState;
use crate::base::classes::ClassSet;
use crate::workflow::ops::FrameStatus;
use crate::workflow::{Action, IssueKind, IssueRegion, IssueStatus, ReviewRecord, Role, next_state};

/// What the Review panel asks for.
#[derive(Clone, Debug, PartialEq)]
pub enum ReviewIntent {
    /// Switch to this user name.
    SetUser(String),
    /// Switch role.
    SetRole(Role),
    /// Take over someone else's expired lease.
    TakeOver,
    /// A workflow action on the current frame.
    Act(Action),
    /// Go to the next frame of the queue.
    NextTask,
    /// Open the dashboard window.
    OpenDashboard,
    /// Add the pinned issue without a transition.
    AddIssue,
    /// Forget the pinned region.
    CancelIssue,
    /// Resolve or reopen an issue.
    SetIssueStatus(u32, IssueStatus),
    /// Centre the view on an image point.
    GoTo(f32, f32),
}

/// The issue being written in the form (the region comes from the issue tool or model review).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct IssueDraft {
    /// Where it is pinned; `None` while nothing is pinned.
    pub region: Option<IssueRegion>,
    /// Its kind (wrong class when not chosen).
    pub kind: Option<IssueKind>,
    /// Class for missed-artifact issues (0: none).
    pub class: u8,
    /// What is wrong.
    pub comment: String,
}

impl IssueDraft {
    /// The issue as the workflow takes it, when a region is pinned.
    pub fn issue(&self) -> Option<(IssueKind, IssueRegion, Option<u8>, String)> {
        let region = self.region.clone()?;
        let kind = self.kind.unwrap_or(IssueKind::WrongClass);
        let class = (kind == IssueKind::MissedArtifact || self.class != 0).then_some(self.class);
        Some((kind, region, class, self.comment.clone()))
    }
}

/// What decides whether a workflow action may be taken on the current frame now; the one rule
/// behind every place that offers an action (Review panel, issue form, model review, hotkeys).
#[derive(Clone, Copy)]
pub struct ActionContext<'a> {
    /// The user name, when set.
    pub user: Option<&'a str>,
    /// Annotator or verifier.
    pub role: Role,
    /// The current frame's record.
    pub record: Option<&'a ReviewRecord>,
    /// The current frame's status (its effective state).
    pub status: Option<&'a FrameStatus>,
    /// This user may edit the frame (no one else holds its lease).
    pub can_edit: bool,
    /// The dataset lets whoever labelled a frame verify it too.
    pub allow_self_verify: bool,
}

impl ActionContext<'_> {
    /// Why `action` would be refused now (`None`: it would be taken), as the core checks it: the
    /// transition table, the self-verify rule, the lease. `new_issues` is how many issues the
    /// action brings with it (a reject asks for its issue itself, so that is not a refusal).
    pub fn refusal(&self, action: Action, new_issues: usize) -> Option<String> {
        let Some(status) = self.status else { return Some("the frame's review state is not read yet".into()) };
        let Some(user) = self.user else { return Some("set your name first (Review panel)".into()) };
        if !self.can_edit {
            return Some("read-only: someone else holds the frame".into());
        }
        let state = status.state.state;
        match self.record {
            Some(r) => r.check(state, action, user, self.role, new_issues, self.allow_self_verify),
            None => next_state(state, action, self.role, status.open_issues + new_issues),
        }
        .err()
        .map(|e| e.to_string())
    }

    /// The send-back that fits the frame (a verified frame is reopened, any other rejected).
    pub fn send_back_action(&self) -> Action {
        self.status.map_or(Action::Reject, |s| crate::workflow::reject_action(s.state.state))
    }

    /// The submit that fits the frame (a rejected frame is resubmitted).
    pub fn submit_action(&self) -> Action {
        self.status.map_or(Action::Submit, |s| crate::workflow::submit_action(s.state.state))
    }
}

/// Issues a send-back (reject or reopen) brings: the one being pinned, counted as given.
pub fn new_issues_of(action: Action) -> usize {
    usize::from(matches!(action, Action::Reject | Action::Reopen))
}

/// What the panel shows, read from the app and the core.
pub struct ReviewView<'a> {
    /// The user name, when set.
    pub user: Option<&'a str>,
    /// Annotator or verifier.
    pub role: Role,
    /// The current frame's lease.
    pub lock: &'a LockState,
    /// Why the review record could not be read, with the sidecar's path.
    pub record_error: Option<(&'a str, PathBuf)>,
    /// The current frame's record.
    pub record: Option<&'a ReviewRecord>,
    /// The current frame's status.
    pub status: Option<&'a FrameStatus>,
    /// This user may edit the frame.
    pub can_edit: bool,
    /// The dataset's classes.
    pub classes: Option<&'a ClassSet>,
    /// The issue tool is active.
    pub issue_tool: bool,
    /// The "show changes" summary, when shown.
    pub changes_summary: Option<&'a str>,
    /// The dataset lets whoever labelled a frame verify it too.
    pub allow_self_verify: bool,
    /// Where scripts find the panel's widgets.
    pub map: &'a crate::app::widget_map::WidgetMap,
}

impl ReviewView<'_> {
    /// The rule for this view's action buttons.
    pub fn action_context(&self) -> ActionContext<'_> {
        ActionContext {
            user: self.user,
            role: self.role,
            record: self.record,
            status: self.status,
            can_edit: self.can_edit,
            allow_self_verify: self.allow_self_verify,
        }
    }
}

/// The panel's own state: the user-name field being typed and the note for the next action.
#[derive(Default)]
pub struct ReviewPanel {
    name_edit: Option<String>,
    /// Put the cursor in the name field, its text selected (Switch user).
    pub focus_name: bool,
    /// Note for the next transition.
    pub note: String,
}

impl ReviewPanel {
    /// Lays the panel out. `draft` is the issue form (shared with the issue tool and model review),
    /// `show_changes` the overlay toggle.
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        view: &ReviewView<'_>,
        draft: &mut IssueDraft,
        show_changes: &mut bool,
    ) -> Vec<ReviewIntent> {
        let mut out = Vec::new();
        ui.heading("Review");
        ui.horizontal_wrapped(|ui| {
            let label = ui.label("user");
            // The field keeps what is typed until it loses focus; then the name takes effect.
            let name = self.name_edit.get_or_insert_with(|| view.user.unwrap_or_default().to_owned());
            let name_len = name.chars().count();
            let edit = ui.add(egui::TextEdit::singleline(name).hint_text("your name").desired_width(110.0));
            let edit = edit.labelled_by(label.id);
            view.map.note("user name", &edit);
            if std::mem::take(&mut self.focus_name) {
                edit.request_focus();
                if let Some(mut state) = egui::TextEdit::load_state(ui.ctx(), edit.id) {
                    let all =
                        egui::text::CCursorRange::two(egui::text::CCursor::new(0), egui::text::CCursor::new(name_len));
                    state.cursor.set_char_range(Some(all));
                    state.store(ui.ctx(), edit.id);
                }
            }
            if edit.lost_focus() {
                let typed = self.name_edit.take().unwrap_or_default();
                if !typed.trim().is_empty() && Some(typed.trim()) != view.user {
                    out.push(ReviewIntent::SetUser(typed.trim().to_owned()));
                }
            } else if !edit.has_focus() {
                self.name_edit = None;
            }
        });
        ui.horizontal_wrapped(|ui| {
            ui.label("role");
            let mut role = view.role;
            for (r, text) in [(Role::Annotator, "Annotator"), (Role::Verifier, "Verifier")] {
                let button = ui.selectable_value(&mut role, r, text);
                view.map.note(text, &button);
            }
            if role != view.role {
                out.push(ReviewIntent::SetRole(role));
            }
        });
        let warn = Color32::from_rgb(255, 170, 80);
        match view.lock {
            LockState::Held(l) => {
                ui.colored_label(warn, format!("Locked by {} until {} (read-only)", l.user, l.expires_text()));
            }
            LockState::Expired(l) => {
                ui.colored_label(warn, format!("{}'s lease expired at {}", l.user, l.expires_text()));
                if ui.button("Take over the frame").clicked() {
                    out.push(ReviewIntent::TakeOver);
                }
            }
            _ => {}
        }
        if let Some((err, path)) = &view.record_error {
            ui.colored_label(Color32::from_rgb(255, 120, 100), format!("Review record damaged: {err}"));
            // Show the raw file so the damage can be seen and fixed by hand; it is never overwritten.
            ui.collapsing("Inspect the sidecar", |ui| {
                let mut text = crate::base::files::read_bounded_text(path, crate::base::files::MAX_SMALL_FILE)
                    .unwrap_or_else(|e| format!("cannot read {}: {e}", path.display()));
                ui.label(path.display().to_string());
                egui::ScrollArea::vertical().id_salt("sidecar-text").max_height(160.0).show(ui, |ui| {
                    ui.add(egui::TextEdit::multiline(&mut text).code_editor().interactive(false).desired_width(240.0));
                });
            });
        }
        if let Some(s) = view.status {
            let mut text = format!("state: {}", s.state.state);
            if s.state.changed_after_verification {
                text.push_str(" (changed after verification)");
            }
            ui.label(text);
            if let Some(u) = &s.labelled_by {
                ui.label(format!("labelled by {u}"));
            }
        }
        ui.add(egui::TextEdit::singleline(&mut self.note).hint_text("note for the history").desired_width(220.0));
        ui.horizontal_wrapped(|ui| {
            let actions: &[(Action, &str)] = match view.role {
                Role::Annotator => {
                    &[(Action::Start, "Start"), (Action::Submit, "Submit (Ctrl+Enter)"), (Action::Resubmit, "Resubmit")]
                }
                Role::Verifier => {
                    &[(Action::Verify, "Verify (V)"), (Action::Reject, "Reject (R)"), (Action::Reopen, "Reopen")]
                }
            };
            let context = view.action_context();
            for &(action, text) in actions {
                // Enabled exactly when the action would be taken: the table, the self-verify rule
                // and the lease, as the core checks them (a missing issue is fine: the button asks
                // for one).
                let refusal = context.refusal(action, new_issues_of(action));
                let button = ui.add_enabled(refusal.is_none(), egui::Button::new(text));
                view.map.note(text, &button);
                let button = match &refusal {
                    Some(why) => button.on_disabled_hover_text(format!("Not now: {why}")),
                    None => button,
                };
                if button.clicked() {
                    out.push(ReviewIntent::Act(action));
                }
            }
        });
        ui.horizontal_wrapped(|ui| {
            if ui.button("Next task (N)").clicked() {
                out.push(ReviewIntent::NextTask);
            }
            ui.toggle_value(show_changes, "Show changes (C)");
            if ui.button("Dashboard").clicked() {
                out.push(ReviewIntent::OpenDashboard);
            }
        });
        if let Some(summary) = view.changes_summary {
            ui.label(summary);
        }
        issue_form_ui(ui, view, draft, &mut out);
        issue_list_ui(ui, view, &mut out);
        out
    }
}

fn issue_form_ui(ui: &mut egui::Ui, view: &ReviewView<'_>, draft: &mut IssueDraft, out: &mut Vec<ReviewIntent>) {
    let Some(region) = draft.region.clone() else {
        if view.issue_tool {
            ui.label("Issue tool: click a point or drag a box on the image");
        }
        return;
    };
    ui.group(|ui| {
        let (x, y) = region.center();
        ui.label(format!("New issue at ({x:.0}, {y:.0})"));
        let kind = draft.kind.get_or_insert(IssueKind::WrongClass);
        egui::ComboBox::new("issue-kind", "kind").selected_text(kind.name()).show_ui(ui, |ui| {
            for k in IssueKind::ALL {
                ui.selectable_value(kind, k, k.name());
            }
        });
        if let Some(classes) = view.classes {
            egui::ComboBox::new("issue-class", "class").selected_text(classes.name_of(draft.class)).show_ui(ui, |ui| {
                for c in &classes.classes {
                    ui.selectable_value(&mut draft.class, c.id, &c.name);
                }
            });
        }
        ui.add(egui::TextEdit::singleline(&mut draft.comment).hint_text("what is wrong").desired_width(220.0));
        ui.horizontal_wrapped(|ui| {
            if view.role == Role::Verifier {
                let context = view.action_context();
                let action = context.send_back_action();
                let text = if action == Action::Reopen { "Reopen with this issue" } else { "Reject with this issue" };
                let refusal = context.refusal(action, 1);
                let mut button = ui.add_enabled(refusal.is_none(), egui::Button::new(text));
                view.map.note(text, &button);
                if let Some(why) = &refusal {
                    button = button.on_disabled_hover_text(format!("Not now: {why}"));
                }
                if button.clicked() {
                    out.push(ReviewIntent::Act(action));
                }
            }
            if ui.button("Add issue").clicked() {
                out.push(ReviewIntent::AddIssue);
            }
            if ui.button("Cancel").clicked() {
                out.push(ReviewIntent::CancelIssue);
            }
        });
    });
}

fn issue_list_ui(ui: &mut egui::Ui, view: &ReviewView<'_>, out: &mut Vec<ReviewIntent>) {
    let Some(record) = view.record else { return };
    if record.issues.is_empty() {
        return;
    }
    ui.label(format!("Issues ({} open)", record.open_issues().count()));
    for issue in &record.issues {
        ui.horizontal_wrapped(|ui| {
            let open = issue.status == IssueStatus::Open;
            let class =
                issue.class.and_then(|c| view.classes.map(|s| format!(" ({})", s.name_of(c)))).unwrap_or_default();
            let text = format!(
                "#{} {}{class}: {} [{}]",
                issue.id,
                issue.kind.name(),
                issue.comment,
                if open { "open" } else { "resolved" }
            );
            if ui.link(text).on_hover_text(format!("by {} at {}", issue.author, issue.created)).clicked() {
                let (x, y) = issue.region.center();
                out.push(ReviewIntent::GoTo(x, y));
            }
            if open && ui.small_button("Resolve").clicked() {
                out.push(ReviewIntent::SetIssueStatus(issue.id, IssueStatus::Resolved));
            }
            if !open && view.role == Role::Verifier && ui.small_button("Reopen").clicked() {
                out.push(ReviewIntent::SetIssueStatus(issue.id, IssueStatus::Open));
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_draft_becomes_an_issue_only_when_pinned() {
        let mut draft = IssueDraft { comment: "edge".into(), ..IssueDraft::default() };
        assert_eq!(draft.issue(), None);
        draft.region = Some(IssueRegion::Point { x: 1.0, y: 2.0 });
        assert_eq!(
            draft.issue(),
            Some((IssueKind::WrongClass, IssueRegion::Point { x: 1.0, y: 2.0 }, None, "edge".into()))
        );
        draft.kind = Some(IssueKind::MissedArtifact);
        assert_eq!(draft.issue().unwrap().2, Some(0), "a missed artifact always names its class");
    }
}
