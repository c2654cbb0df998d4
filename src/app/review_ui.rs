//! The workflow in the GUI: user and role, the current frame's state, lease and issues, the
//! annotator and verifier actions, the issue tool, "show changes", next task and the dashboard.

use std::sync::mpsc::{self, Receiver};
use std::time::{Duration, Instant};

use egui::{Color32, Pos2, Rect, Stroke, Vec2};

use super::{Tool, WorkbenchApp};
use crate::lease::{self, Acquire, Lease};
use crate::raster::Labels;
use crate::review::{self, ActionRequest, FrameStatus};
use crate::workflow::{Action, FrameState, IssueKind, IssueRegion, IssueStatus, Review, Role};

/// How often a held lease is renewed while the frame is open.
const RENEW_EVERY: Duration = Duration::from_secs(60);

/// Whether this user may edit the current frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum LockState {
    /// No user name yet, or no frame.
    #[default]
    Unknown,
    /// This user holds the frame's lease.
    Mine,
    /// Someone else holds a live lease: read-only view.
    Held(Lease),
    /// Someone else's lease expired: read-only until taken over.
    Expired(Lease),
}

/// Workflow state of the app (transient; the truth is in the sidecars).
#[derive(Default)]
pub struct ReviewUi {
    /// Frame the record below belongs to.
    pub index: Option<usize>,
    /// The current frame's review record.
    pub record: Option<Review>,
    /// Why the record could not be read (damaged sidecar).
    pub record_error: Option<String>,
    /// Lease of the current frame.
    pub lock: LockState,
    last_renew: Option<Instant>,
    /// Status of every frame (filled by a background job after opening a dataset).
    pub statuses: Vec<Option<FrameStatus>>,
    statuses_job: Option<Receiver<Vec<FrameStatus>>>,
    /// Region pinned with the issue tool, waiting for its form.
    pub pending_region: Option<IssueRegion>,
    issue_drag_start: Option<(f32, f32)>,
    /// Issue form.
    pub issue_kind: Option<IssueKind>,
    /// Class for missed-artifact issues.
    pub issue_class: u8,
    /// Comment being typed.
    pub issue_comment: String,
    /// Note for the next transition.
    pub note: String,
    /// Show pixels changed since the last submitted or verified version.
    pub show_changes: bool,
    changes: Option<Changes>,
    /// Dashboard window open.
    pub dashboard_open: bool,
    /// Filter the frame list by state.
    pub filter_state: Option<FrameState>,
    /// Filter the frame list by the user who labelled.
    pub filter_user: String,
    /// Only frames with open issues.
    pub filter_open_issues: bool,
    /// Name typed into the first-run prompt.
    pub name_input: String,
}

/// The "show changes" overlay for one frame and label revision.
struct Changes {
    key: (usize, u64),
    texture: Option<egui::TextureHandle>,
    summary: String,
}

impl WorkbenchApp {
    /// The user name, when set.
    pub fn user(&self) -> Option<&str> {
        self.settings.user_name.as_deref().filter(|u| !u.trim().is_empty())
    }

    /// True when the current frame may be edited (its lease is this user's).
    pub fn can_edit(&self) -> bool {
        !matches!(self.review.lock, LockState::Held(_) | LockState::Expired(_))
    }

    /// The current frame's review record.
    pub fn review_record(&self) -> Option<&Review> {
        self.review.record.as_ref()
    }

    /// The "show changes" summary, when the overlay is on and computed.
    pub fn review_changes_summary(&self) -> Option<&str> {
        self.review.changes.as_ref().filter(|_| self.review.show_changes).map(|c| c.summary.as_str())
    }

    /// The current frame's lease state.
    pub fn lock_state(&self) -> &LockState {
        &self.review.lock
    }

    /// Starts the background job that reads every frame's status.
    pub(super) fn start_status_job(&mut self, ctx: Option<egui::Context>) {
        let Some(wb) = &self.workbench else { return };
        let dataset = wb.dataset().clone();
        self.review.statuses = vec![None; dataset.frames().len()];
        let (tx, rx) = mpsc::sync_channel(1);
        let spawned = std::thread::Builder::new().name("review-status".into()).spawn(move || {
            let _ = tx.send(review::all_status(&dataset));
            if let Some(ctx) = ctx {
                ctx.request_repaint();
            }
        });
        self.review.statuses_job = spawned.ok().map(|_| rx);
    }

    /// Waits for the status job (tests and the first Next-task press).
    pub fn wait_for_statuses(&mut self) {
        if let Some(rx) = self.review.statuses_job.take()
            && let Ok(s) = rx.recv()
        {
            self.review.statuses = s.into_iter().map(Some).collect();
        }
    }

    /// Per-frame workflow logic: start or collect the status job, follow frame changes, renew the
    /// lease.
    pub(super) fn review_logic(&mut self, ctx: &egui::Context) {
        let frames = self.workbench.as_ref().map_or(0, |w| w.dataset().frames().len());
        if self.review.statuses.len() != frames && self.review.statuses_job.is_none() {
            self.start_status_job(Some(ctx.clone()));
        }
        if let Some(rx) = &self.review.statuses_job
            && let Ok(s) = rx.try_recv()
        {
            self.review.statuses = s.into_iter().map(Some).collect();
            self.review.statuses_job = None;
        }
        let current = self.workbench.as_ref().and_then(|w| w.current_index());
        if current != self.review.index {
            self.release_lease();
            self.review.index = current;
            self.review.pending_region = None;
            self.review.changes = None;
            self.reload_review();
            self.take_lease(false);
        }
        if self.review.lock == LockState::Mine
            && self.review.last_renew.is_none_or(|t| t.elapsed() > RENEW_EVERY)
            && let (Some(user), Some(entry)) = (self.user().map(str::to_owned), self.current_entry())
        {
            let _ = lease::renew(&review::lease_path(&entry), &user);
            self.review.last_renew = Some(Instant::now());
        }
    }

    fn current_entry(&self) -> Option<crate::dataset::FrameEntry> {
        let wb = self.workbench.as_ref()?;
        wb.dataset().frames().get(self.review.index?).cloned()
    }

    /// Re-reads the current frame's sidecar and status.
    pub(super) fn reload_review(&mut self) {
        self.review.record = None;
        self.review.record_error = None;
        let Some(entry) = self.current_entry() else { return };
        match review::load(&entry) {
            Ok(r) => self.review.record = Some(r),
            Err(e) => self.review.record_error = Some(e.to_string()),
        }
        if let Some(i) = self.review.index
            && let Some(slot) = self.review.statuses.get_mut(i)
        {
            *slot = Some(review::status(&entry));
        }
    }

    /// Takes (or re-takes) the current frame's lease for this user.
    pub(super) fn take_lease(&mut self, take_over: bool) {
        let (Some(user), Some(entry)) = (self.user().map(str::to_owned), self.current_entry()) else {
            self.review.lock = LockState::Unknown;
            return;
        };
        let path = review::lease_path(&entry);
        let result = if take_over { lease::take_over(&path, &user) } else { lease::acquire(&path, &user) };
        self.review.lock = match result {
            Ok(Acquire::Acquired) => LockState::Mine,
            Ok(Acquire::Held(l)) => LockState::Held(l),
            Ok(Acquire::Expired(l)) => LockState::Expired(l),
            Err(e) => {
                // A read-only dataset cannot hold leases; viewing still works.
                self.status = format!("No edit lease: {e}");
                LockState::Unknown
            }
        };
        self.review.last_renew = Some(Instant::now());
    }

    /// Gives up the current frame's lease (leaving the frame, closing the window).
    pub(super) fn release_lease(&mut self) {
        if self.review.lock == LockState::Mine
            && let (Some(user), Some(entry)) = (self.user().map(str::to_owned), self.current_entry())
        {
            let _ = lease::release(&review::lease_path(&entry), &user);
        }
        self.review.lock = LockState::Unknown;
    }

    /// Carries out a workflow action on the current frame. Unsaved labels are saved first, so the
    /// recorded hash is that of what the person sees.
    pub fn do_action(&mut self, action: Action) {
        let Some(user) = self.user().map(str::to_owned) else {
            self.error = Some("Set your name first (Review panel)".into());
            return;
        };
        if !self.can_edit() {
            self.error = Some("This frame is locked by someone else".into());
            return;
        }
        let role = self.settings.role;
        let Some(index) = self.review.index else { return };
        let mut issues = Vec::new();
        if matches!(action, Action::Reject | Action::Reopen) {
            let open = self.review.record.as_ref().map_or(0, |r| r.open_issues().count());
            match self.review.pending_region.take() {
                Some(region) => issues.push(self.pending_issue(region)),
                None if open == 0 => {
                    self.tool = Tool::Issue;
                    self.status = "Pin the problem first: click (point) or drag (box) on the image, then Reject".into();
                    return;
                }
                None => {}
            }
        }
        let dirty = self.workbench.as_ref().and_then(|w| w.current()).is_some_and(|s| s.is_dirty());
        // Submitting a frame that has no label file yet submits what is shown (all background):
        // write it, so the submission has a file and a hash to bind to.
        let no_file = self.current_entry().is_some_and(|e| !e.label_path.exists());
        if dirty || (no_file && matches!(action, Action::Submit | Action::Resubmit)) {
            self.save();
        }
        let Some(wb) = &self.workbench else { return };
        let note = std::mem::take(&mut self.review.note);
        let request = ActionRequest { action, user: &user, role, note: &note, issues, take_over_expired: false };
        match review::act(wb.dataset(), index, request) {
            Ok(state) => {
                self.status = format!("{action}: frame is now {state}");
                self.review.issue_comment.clear();
                self.review.issue_kind = None;
            }
            Err(e) => self.error = Some(e.to_string()),
        }
        self.reload_review();
        // `act` releases the lease after anything but start; this window still has the frame open.
        self.take_lease(false);
    }

    fn pending_issue(&self, region: IssueRegion) -> (IssueKind, IssueRegion, Option<u8>, String) {
        let kind = self.review.issue_kind.unwrap_or(IssueKind::WrongClass);
        let class =
            (kind == IssueKind::MissedArtifact || self.review.issue_class != 0).then_some(self.review.issue_class);
        (kind, region, class, self.review.issue_comment.clone())
    }

    /// Adds the pinned issue without a transition (e.g. an annotator's own note).
    fn add_pending_issue(&mut self) {
        let (Some(user), Some(region), Some(index)) =
            (self.user().map(str::to_owned), self.review.pending_region.take(), self.review.index)
        else {
            return;
        };
        let (kind, region, class, comment) = self.pending_issue(region);
        if let Some(wb) = &self.workbench {
            let time = crate::workflow::utc_now();
            if let Err(e) = review::update(wb.dataset(), index, |r| {
                r.add_issue(kind, region, class, comment, &user, &time);
            }) {
                self.error = Some(e.to_string());
            }
        }
        self.review.issue_comment.clear();
        self.reload_review();
    }

    fn set_issue(&mut self, id: u32, status: IssueStatus) {
        let (Some(user), Some(index)) = (self.user().map(str::to_owned), self.review.index) else { return };
        if let Some(wb) = &self.workbench
            && let Err(e) = review::update(wb.dataset(), index, |r| {
                r.set_issue_status(id, status, &user);
            })
        {
            self.error = Some(e.to_string());
        }
        self.reload_review();
    }

    /// Goes to the next frame of this user's queue.
    pub fn next_task(&mut self) {
        let Some(user) = self.user().map(str::to_owned) else {
            self.error = Some("Set your name first (Review panel)".into());
            return;
        };
        self.wait_for_statuses();
        let Some(wb) = &self.workbench else { return };
        let statuses: Vec<FrameStatus> = self
            .review
            .statuses
            .iter()
            .enumerate()
            .map(|(i, s)| s.clone().unwrap_or_else(|| review::status(&wb.dataset().frames()[i])))
            .collect();
        match review::next_task(wb.dataset(), &statuses, &user, self.settings.role, self.review.index) {
            Some(i) => {
                self.navigate(i);
                self.status = format!("Next task for {user} ({})", self.settings.role);
            }
            None => self.status = format!("No more tasks for {user} as {}", self.settings.role),
        }
    }

    /// A short state tag for the frame list.
    pub(super) fn frame_tag(&self, index: usize) -> String {
        match self.review.statuses.get(index).and_then(Option::as_ref) {
            None => String::new(),
            Some(s) if s.damaged.is_some() => " [damaged review]".into(),
            Some(s) => {
                let changed = if s.state.changed_after_verification { " changed" } else { "" };
                let issues = if s.open_issues > 0 { format!(" !{}", s.open_issues) } else { String::new() };
                format!(" [{}{changed}{issues}]", s.state.state)
            }
        }
    }

    /// Whether a frame passes the state, user and open-issue filters.
    pub(super) fn passes_review_filter(&self, index: usize) -> bool {
        let r = &self.review;
        if r.filter_state.is_none() && r.filter_user.is_empty() && !r.filter_open_issues {
            return true;
        }
        let Some(Some(s)) = r.statuses.get(index) else { return false };
        r.filter_state.is_none_or(|f| s.state.state == f)
            && (r.filter_user.is_empty()
                || s.labelled_by.as_deref().is_some_and(|u| u.contains(r.filter_user.as_str())))
            && (!r.filter_open_issues || s.open_issues > 0)
    }

    /// State, user and issue filters of the frame list.
    pub(super) fn review_filters_ui(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            let text = self.review.filter_state.map_or("all states", FrameState::name);
            egui::ComboBox::new("state-filter", "state").selected_text(text).show_ui(ui, |ui| {
                ui.selectable_value(&mut self.review.filter_state, None, "all states");
                for s in FrameState::ALL {
                    ui.selectable_value(&mut self.review.filter_state, Some(s), s.name());
                }
            });
            ui.checkbox(&mut self.review.filter_open_issues, "open issues");
        });
        ui.add(egui::TextEdit::singleline(&mut self.review.filter_user).hint_text("labelled by").desired_width(150.0));
    }

    /// The Review section of the right panel.
    pub(super) fn review_panel_ui(&mut self, ui: &mut egui::Ui) {
        ui.heading("Review");
        let mut name = self.settings.user_name.clone().unwrap_or_default();
        ui.horizontal(|ui| {
            let label = ui.label("user");
            let edit = ui.add(egui::TextEdit::singleline(&mut name).hint_text("your name").desired_width(110.0));
            if edit.labelled_by(label.id).lost_focus() && !name.trim().is_empty() {
                self.set_user(name.trim().to_owned());
            }
        });
        ui.horizontal(|ui| {
            ui.label("role");
            let mut role = self.settings.role;
            ui.selectable_value(&mut role, Role::Annotator, "Annotator");
            ui.selectable_value(&mut role, Role::Verifier, "Verifier");
            if role != self.settings.role {
                self.set_role(role);
            }
        });
        match self.review.lock.clone() {
            LockState::Held(l) => {
                ui.colored_label(
                    Color32::from_rgb(255, 170, 80),
                    format!("Locked by {} until {} (read-only)", l.user, l.expires_text()),
                );
            }
            LockState::Expired(l) => {
                ui.colored_label(
                    Color32::from_rgb(255, 170, 80),
                    format!("{}'s lease expired at {}", l.user, l.expires_text()),
                );
                if ui.button("Take over the frame").clicked() {
                    self.take_lease(true);
                }
            }
            _ => {}
        }
        if let Some(err) = &self.review.record_error {
            ui.colored_label(Color32::from_rgb(255, 120, 100), format!("Review record damaged: {err}"));
            if let Some(entry) = self.current_entry() {
                // Show the raw file so the damage can be seen and fixed by hand; it is never overwritten.
                ui.collapsing("Inspect the sidecar", |ui| {
                    let path = review::sidecar_path(&entry);
                    let mut text = std::fs::read_to_string(&path)
                        .unwrap_or_else(|e| format!("cannot read {}: {e}", path.display()));
                    ui.label(path.display().to_string());
                    egui::ScrollArea::vertical().id_salt("sidecar-text").max_height(160.0).show(ui, |ui| {
                        ui.add(
                            egui::TextEdit::multiline(&mut text).code_editor().interactive(false).desired_width(240.0),
                        );
                    });
                });
            }
        }
        let status = self.review.index.and_then(|i| self.review.statuses.get(i).cloned().flatten());
        if let Some(s) = &status {
            let mut text = format!("state: {}", s.state.state);
            if s.state.changed_after_verification {
                text.push_str(" (changed after verification)");
            }
            ui.label(text);
            if let Some(u) = &s.labelled_by {
                ui.label(format!("labelled by {u}"));
            }
        }
        // `None` stands for "next task", `Some` for a transition.
        let mut fired: Vec<Option<Action>> = Vec::new();
        ui.add(
            egui::TextEdit::singleline(&mut self.review.note).hint_text("note for the history").desired_width(220.0),
        );
        ui.horizontal_wrapped(|ui| {
            let actions: &[(Action, &str)] = match self.settings.role {
                Role::Annotator => {
                    &[(Action::Start, "Start"), (Action::Submit, "Submit (Ctrl+Enter)"), (Action::Resubmit, "Resubmit")]
                }
                Role::Verifier => {
                    &[(Action::Verify, "Verify (V)"), (Action::Reject, "Reject (R)"), (Action::Reopen, "Reopen")]
                }
            };
            let state = status.as_ref().map(|s| s.state.state);
            let open = status.as_ref().map_or(0, |s| s.open_issues);
            for &(action, text) in actions {
                // Enabled when the table allows it (a missing issue is fine: the button asks for one).
                let allowed = state.is_some_and(|st| {
                    matches!(
                        crate::workflow::next_state(st, action, self.settings.role, open),
                        Ok(_) | Err(crate::workflow::TransitionError::NeedsIssue { .. })
                    )
                });
                if ui.add_enabled(self.can_edit() && allowed, egui::Button::new(text)).clicked() {
                    fired.push(Some(action));
                }
            }
        });
        ui.horizontal(|ui| {
            if ui.button("Next task (N)").clicked() {
                fired.push(None);
            }
            ui.toggle_value(&mut self.review.show_changes, "Show changes (C)");
            if ui.button("Dashboard").clicked() {
                self.review.dashboard_open = true;
            }
        });
        for a in fired {
            match a {
                Some(action) => self.do_action(action),
                None => self.next_task(),
            }
        }
        if let Some(c) = &self.review.changes
            && self.review.show_changes
        {
            ui.label(&c.summary);
        }
        self.issue_form_ui(ui);
        self.issue_list_ui(ui);
    }

    fn issue_form_ui(&mut self, ui: &mut egui::Ui) {
        let Some(region) = self.review.pending_region.clone() else {
            if self.tool == Tool::Issue {
                ui.label("Issue tool: click a point or drag a box on the image");
            }
            return;
        };
        ui.group(|ui| {
            let (x, y) = region.center();
            ui.label(format!("New issue at ({x:.0}, {y:.0})"));
            let kind = self.review.issue_kind.get_or_insert(IssueKind::WrongClass);
            egui::ComboBox::new("issue-kind", "kind").selected_text(kind.name()).show_ui(ui, |ui| {
                for k in IssueKind::ALL {
                    ui.selectable_value(kind, k, k.name());
                }
            });
            if let Some(wb) = &self.workbench {
                let classes = wb.dataset().classes().clone();
                egui::ComboBox::new("issue-class", "class")
                    .selected_text(classes.name_of(self.review.issue_class))
                    .show_ui(ui, |ui| {
                        for c in &classes.classes {
                            ui.selectable_value(&mut self.review.issue_class, c.id, &c.name);
                        }
                    });
            }
            ui.add(
                egui::TextEdit::singleline(&mut self.review.issue_comment)
                    .hint_text("what is wrong")
                    .desired_width(220.0),
            );
            ui.horizontal(|ui| {
                if self.settings.role == Role::Verifier && ui.button("Reject with this issue").clicked() {
                    self.do_action(Action::Reject);
                }
                if ui.button("Add issue").clicked() {
                    self.add_pending_issue();
                }
                if ui.button("Cancel").clicked() {
                    self.review.pending_region = None;
                }
            });
        });
    }

    fn issue_list_ui(&mut self, ui: &mut egui::Ui) {
        let Some(record) = &self.review.record else { return };
        if record.issues.is_empty() {
            return;
        }
        let classes = self.workbench.as_ref().map(|w| w.dataset().classes().clone());
        let issues = record.issues.clone();
        let mut go_to = None;
        let mut change = None;
        ui.label(format!("Issues ({} open)", issues.iter().filter(|i| i.status == IssueStatus::Open).count()));
        for issue in &issues {
            ui.horizontal_wrapped(|ui| {
                let open = issue.status == IssueStatus::Open;
                let class = issue
                    .class
                    .and_then(|c| classes.as_ref().map(|s| format!(" ({})", s.name_of(c))))
                    .unwrap_or_default();
                let text = format!(
                    "#{} {}{class}: {} [{}]",
                    issue.id,
                    issue.kind.name(),
                    issue.comment,
                    if open { "open" } else { "resolved" }
                );
                if ui.link(text).on_hover_text(format!("by {} at {}", issue.author, issue.created)).clicked() {
                    go_to = Some(issue.region.center());
                }
                if open && ui.small_button("Resolve").clicked() {
                    change = Some((issue.id, IssueStatus::Resolved));
                }
                if !open && self.settings.role == Role::Verifier && ui.small_button("Reopen").clicked() {
                    change = Some((issue.id, IssueStatus::Open));
                }
            });
        }
        if let Some((x, y)) = go_to {
            self.view.center_in_image = Vec2::new(x, y);
            self.fitted_to = None;
        }
        if let Some((id, status)) = change {
            self.set_issue(id, status);
        }
    }

    /// Pointer handling of the issue tool: click pins a point, drag pins a box.
    pub(super) fn issue_tool_input(&mut self, response: &egui::Response, to_image: impl Fn(Pos2) -> (f32, f32)) {
        if response.drag_started()
            && let Some(p) = response.interact_pointer_pos()
        {
            self.review.issue_drag_start = Some(to_image(p));
        }
        if response.drag_stopped()
            && let (Some((x0, y0)), Some(p)) = (self.review.issue_drag_start.take(), response.interact_pointer_pos())
        {
            let (x1, y1) = to_image(p);
            let (w, h) = ((x1 - x0).abs(), (y1 - y0).abs());
            self.review.pending_region = Some(if w >= 2.0 && h >= 2.0 {
                IssueRegion::Box { x: x0.min(x1), y: y0.min(y1), w, h }
            } else {
                IssueRegion::Point { x: x1, y: y1 }
            });
        } else if response.clicked()
            && let Some(p) = response.interact_pointer_pos()
        {
            let (x, y) = to_image(p);
            self.review.pending_region = Some(IssueRegion::Point { x, y });
        }
    }

    /// Issue markers (and the pending one), in every pane.
    pub(super) fn paint_issue_markers(&self, painter: &egui::Painter, rect: Rect) {
        let to_screen = |x: f32, y: f32| self.view.screen_from_image(rect, Vec2::new(x, y));
        let draw = |region: &IssueRegion, color: Color32, label: String| match *region {
            IssueRegion::Point { x, y } => {
                let c = to_screen(x, y);
                painter.circle_stroke(c, 9.0, Stroke::new(2.5, Color32::from_black_alpha(180)));
                painter.circle_stroke(c, 9.0, Stroke::new(1.5, color));
                painter.text(
                    c + Vec2::new(11.0, -11.0),
                    egui::Align2::LEFT_BOTTOM,
                    label,
                    egui::FontId::proportional(13.0),
                    color,
                );
            }
            IssueRegion::Box { x, y, w, h } => {
                let r = Rect::from_min_max(to_screen(x, y), to_screen(x + w, y + h));
                painter.rect_stroke(r, 0.0, Stroke::new(1.5, color), egui::StrokeKind::Outside);
                painter.text(
                    r.left_top() + Vec2::new(0.0, -2.0),
                    egui::Align2::LEFT_BOTTOM,
                    label,
                    egui::FontId::proportional(13.0),
                    color,
                );
            }
        };
        if let Some(record) = &self.review.record {
            for issue in &record.issues {
                let color = if issue.status == IssueStatus::Open {
                    Color32::from_rgb(255, 150, 0)
                } else {
                    Color32::from_gray(150)
                };
                draw(&issue.region, color, format!("#{}", issue.id));
            }
        }
        if let Some(region) = &self.review.pending_region {
            draw(region, Color32::YELLOW, "new".into());
        }
        if let Some(texture) = self.review.changes.as_ref().and_then(|c| c.texture.as_ref())
            && self.review.show_changes
            && let Some((_, layers)) = &self.layers
        {
            let min = to_screen(0.0, 0.0);
            let size = layers.size();
            let max = to_screen(size.x, size.y);
            painter.image(
                texture.id(),
                Rect::from_min_max(min, max),
                Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)),
                Color32::WHITE,
            );
        }
    }

    /// Rebuilds the "show changes" overlay when the labels or the frame changed.
    pub(super) fn refresh_changes(&mut self, ctx: &egui::Context) {
        if !self.review.show_changes {
            return;
        }
        let Some(wb) = &self.workbench else { return };
        let Some(session) = wb.current() else { return };
        let key = (session.index(), session.history().revision());
        if self.review.changes.as_ref().is_some_and(|c| c.key == key) {
            return;
        }
        let Some(entry) = wb.dataset().frames().get(session.index()) else { return };
        let earlier = self.review.record.as_ref().and_then(|r| {
            r.history
                .iter()
                .rev()
                .filter(|h| matches!(h.action, Action::Submit | Action::Resubmit | Action::Verify))
                .find_map(|h| h.label_hash.clone())
        });
        let old: Option<Labels> = earlier
            .map(|h| review::version_path(entry, &h))
            .and_then(|p| crate::raster::read_labels(&p, wb.dataset().classes().max_id()).ok())
            .filter(|o| o.size() == session.labels().size());
        let classes = wb.dataset().classes().clone();
        let (texture, summary) = match old {
            None => (None, "No submitted or verified version to compare with".to_owned()),
            Some(old) => {
                let (rgba, summary) = change_overlay(&old, session.labels(), &classes);
                let (w, h) = session.labels().size();
                let image = egui::ColorImage::from_rgba_unmultiplied([w as usize, h as usize], &rgba);
                (Some(ctx.load_texture("changes", image, egui::TextureOptions::NEAREST)), summary)
            }
        };
        self.review.changes = Some(Changes { key, texture, summary });
    }

    /// The dashboard window: bars per state, per annotator and per verifier.
    pub(super) fn dashboard_ui(&mut self, ctx: &egui::Context) {
        if !self.review.dashboard_open {
            return;
        }
        let Some(wb) = &self.workbench else { return };
        let dash = review::dashboard(wb.dataset());
        let mut open = true;
        egui::Window::new("Progress").open(&mut open).resizable(false).show(ctx, |ui| {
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
        });
        self.review.dashboard_open = open;
    }

    /// Asks for the user's name on first run.
    pub(super) fn user_prompt_ui(&mut self, ctx: &egui::Context) {
        if self.user().is_some() || self.workbench.is_none() {
            return;
        }
        let mut done = false;
        egui::Modal::new(egui::Id::unique("who-are-you")).show(ctx, |ui| {
            ui.heading("Who is labelling?");
            ui.label("Your name goes into each frame's review history.");
            let edit = ui.add(egui::TextEdit::singleline(&mut self.review.name_input).hint_text("your name"));
            ui.horizontal(|ui| {
                ui.selectable_value(&mut self.settings.role, Role::Annotator, "Annotator");
                ui.selectable_value(&mut self.settings.role, Role::Verifier, "Verifier");
            });
            let enter = edit.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
            if (ui.button("OK").clicked() || enter) && !self.review.name_input.trim().is_empty() {
                done = true;
            }
        });
        if done {
            let name = self.review.name_input.trim().to_owned();
            self.set_user(name);
        }
    }

    /// Switches between annotator and verifier.
    pub fn set_role(&mut self, role: Role) {
        self.settings.role = role;
        if let Some(wb) = self.workbench.as_mut() {
            wb.user = wb.user.take().map(|(u, _)| (u, role));
        }
    }

    /// Sets the user name (settings and the workbench's save history), then takes the lease.
    pub fn set_user(&mut self, name: String) {
        self.release_lease();
        self.settings.user_name = Some(name.clone());
        if let Some(wb) = self.workbench.as_mut() {
            wb.user = Some((name, self.settings.role));
        }
        self.take_lease(false);
        self.save_settings();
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

/// RGBA overlay of changed pixels (added: the new class's colour; removed to background: a red and
/// white checker) and a per-class summary.
fn change_overlay(old: &Labels, new: &Labels, classes: &crate::classes::ClassSet) -> (Vec<u8>, String) {
    let colors = classes.color_table();
    let mut added = vec![0usize; 256];
    let mut removed = vec![0usize; 256];
    let w = new.width() as usize;
    let mut rgba = vec![0u8; new.pixels().len() * 4];
    for (i, (&a, &b)) in old.pixels().iter().zip(new.pixels()).enumerate() {
        if a == b {
            continue;
        }
        removed[a as usize] += 1;
        added[b as usize] += 1;
        let px = &mut rgba[i * 4..i * 4 + 4];
        if b != 0 {
            let c = colors[b as usize];
            px.copy_from_slice(&[c[0], c[1], c[2], 255]);
        } else {
            let checker = ((i % w) / 2 + (i / w) / 2).is_multiple_of(2);
            px.copy_from_slice(if checker { &[255, 40, 40, 255] } else { &[255, 255, 255, 255] });
        }
    }
    let mut parts = Vec::new();
    for c in &classes.classes {
        let (a, r) = (added[c.id as usize], removed[c.id as usize]);
        if a + r > 0 {
            parts.push(format!("{}: +{a} / -{r} px", c.name));
        }
    }
    let summary = if parts.is_empty() {
        "No changes since the last submitted or verified version".into()
    } else {
        parts.join(", ")
    };
    (rgba, summary)
}
