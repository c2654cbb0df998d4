//! The workflow in the GUI: the app's review state (user and role, the current frame's record,
//! lease and statuses, the issue draft), carrying out the Review panel's intents through
//! [`crate::workflow::ops`], the issue tool and its markers, "show changes", next task.

mod dashboard;
mod panel;

pub use dashboard::DashboardWindow;
pub use panel::{ActionContext, IssueDraft, ReviewIntent, ReviewPanel, ReviewView, new_issues_of};

use std::time::{Duration, Instant};

use egui::{Color32, Pos2, Rect, Stroke, Vec2};

use super::{Tool, WorkbenchApp};
use crate::base::jobs::Job;
use crate::base::raster::Labels;
use crate::workflow::lease::{self, Acquire, Lease};
use crate::workflow::ops::{self, ActionRequest, FrameStatus};
use crate::workflow::{Action, IssueRegion, IssueStatus, ReviewRecord, Role};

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
pub struct ReviewState {
    /// Frame the record below belongs to.
    pub index: Option<usize>,
    /// The current frame's review record.
    pub record: Option<ReviewRecord>,
    /// Why the record could not be read (damaged sidecar).
    pub record_error: Option<String>,
    /// Lease of the current frame.
    pub lock: LockState,
    last_renew: Option<Instant>,
    /// Status of every frame (filled by a background job after opening a dataset).
    pub statuses: Vec<Option<FrameStatus>>,
    statuses_job: Option<Job<Vec<FrameStatus>>>,
    /// The issue being written: region from the issue tool or model review, kind, class, comment.
    pub draft: IssueDraft,
    issue_drag_start: Option<(f32, f32)>,
    /// The Review panel.
    pub panel: ReviewPanel,
    /// Show pixels changed since the last submitted or verified version.
    pub show_changes: bool,
    changes: Option<Changes>,
    /// The progress dashboard window.
    pub dashboard: DashboardWindow,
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

    /// Applies `f` to the rule that decides which workflow actions the current frame allows now.
    pub fn with_action_context<R>(&self, f: impl FnOnce(&ActionContext<'_>) -> R) -> R {
        let status = self.review.index.and_then(|i| self.review.statuses.get(i).cloned().flatten());
        let context = ActionContext {
            user: self.user(),
            role: self.settings.role,
            record: self.review.record.as_ref(),
            status: status.as_ref(),
            can_edit: self.can_edit(),
            allow_self_verify: self.workbench.as_ref().is_some_and(|w| w.dataset().config().allow_self_verify),
        };
        f(&context)
    }

    /// Why `action` would be refused on the current frame now (`None`: it would be taken), by the
    /// rule every button that offers it is enabled by.
    pub fn action_refusal(&self, action: Action) -> Option<String> {
        self.with_action_context(|c| c.refusal(action, new_issues_of(action)))
    }

    /// Where the issue being written is pinned, if it is.
    pub fn issue_draft_region(&self) -> Option<&IssueRegion> {
        self.review.draft.region.as_ref()
    }

    /// The current frame's review record.
    pub fn review_record(&self) -> Option<&ReviewRecord> {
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
    pub(super) fn start_status_job(&mut self) {
        let Some(wb) = &self.workbench else { return };
        let dataset = wb.dataset().clone();
        self.review.statuses = vec![None; dataset.frames().len()];
        match Job::spawn("review-status", self.waker(), move |_, _| ops::all_status(&dataset)) {
            Ok(job) => self.review.statuses_job = Some(job),
            Err(e) => self.set_error(e.to_string()),
        }
    }

    /// Waits for the status job (tests and the first Next-task press).
    pub fn wait_for_statuses(&mut self) {
        if let Some(job) = self.review.statuses_job.take()
            && let Some(s) = job.wait()
        {
            self.review.statuses = s.into_iter().map(Some).collect();
        }
    }

    /// Per-frame workflow logic: start or collect the status job, follow frame changes, renew the
    /// lease.
    pub(super) fn review_logic(&mut self) {
        let frames = self.workbench.as_ref().map_or(0, |w| w.dataset().frames().len());
        if self.review.statuses.len() != frames && self.review.statuses_job.is_none() {
            self.start_status_job();
        }
        if let Some(job) = &mut self.review.statuses_job
            && let Some(s) = job.poll()
        {
            self.review.statuses = s.into_iter().map(Some).collect();
            self.review.statuses_job = None;
        }
        let current = self.workbench.as_ref().and_then(|w| w.current_index());
        if current != self.review.index {
            self.release_lease();
            self.review.index = current;
            self.review.draft.region = None;
            self.review.changes = None;
            self.reload_review();
            self.take_lease(false);
        }
        if self.review.lock == LockState::Mine
            && self.review.last_renew.is_none_or(|t| t.elapsed() > RENEW_EVERY)
            && let (Some(user), Some(entry)) = (self.user().map(str::to_owned), self.current_entry())
        {
            let _ = lease::renew(&entry.lease_path(), &user);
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
        match ops::load(&entry) {
            Ok(r) => self.review.record = Some(r),
            Err(e) => self.review.record_error = Some(e.to_string()),
        }
        if let Some(i) = self.review.index
            && let Some(slot) = self.review.statuses.get_mut(i)
        {
            *slot = Some(ops::status(&entry));
        }
    }

    /// Takes (or re-takes) the current frame's lease for this user.
    pub(super) fn take_lease(&mut self, take_over: bool) {
        let (Some(user), Some(entry)) = (self.user().map(str::to_owned), self.current_entry()) else {
            self.review.lock = LockState::Unknown;
            return;
        };
        let path = entry.lease_path();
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
            let _ = lease::release(&entry.lease_path(), &user);
        }
        self.review.lock = LockState::Unknown;
    }

    /// Carries out a workflow action on the current frame. Unsaved labels are saved first, so the
    /// recorded hash is that of what the person sees.
    pub fn do_action(&mut self, action: Action) {
        // Unsaved edits are saved first (so the recorded hash is what the person sees, and a
        // submitted frame with changed labels is in progress again); then the rule the buttons
        // are enabled by: a refused hotkey says why and changes nothing more.
        if self.user().is_some()
            && self.can_edit()
            && self.workbench.as_ref().is_some_and(|w| w.needs_save_before(action))
        {
            self.save_for(Some(action));
        }
        if let Some(why) = self.action_refusal(action) {
            self.status = format!("{action} not possible now: {why}");
            return;
        }
        let Some(user) = self.user().map(str::to_owned) else { return };
        let role = self.settings.role;
        let Some(index) = self.review.index else { return };
        let mut issues = Vec::new();
        if matches!(action, Action::Reject | Action::Reopen) {
            let open = self.review.record.as_ref().map_or(0, |r| r.open_issues().count());
            match self.review.draft.issue() {
                Some(issue) => {
                    issues.push(issue);
                    self.review.draft.region = None;
                }
                None if open == 0 => {
                    self.tool = Tool::Issue;
                    self.status = "Pin the problem first: click (point) or drag (box) on the image, then Reject".into();
                    return;
                }
                None => {}
            }
        }
        let Some(wb) = &self.workbench else { return };
        let note = std::mem::take(&mut self.review.panel.note);
        let request = ActionRequest { action, user: &user, role, note: &note, issues, take_over_expired: false };
        match ops::act(wb.dataset(), index, request) {
            Ok(state) => {
                self.status = format!("{action}: frame is now {state}");
                // An earlier refusal of an action on this frame is answered.
                self.error = None;
                self.review.draft.comment.clear();
                self.review.draft.kind = None;
            }
            Err(e) => self.set_error(e.to_string()),
        }
        self.reload_review();
        // The dashboard's counts are stale now; it reads them again when next shown.
        self.review.dashboard.data = None;
        self.review.dashboard.job = None;
        // `act` releases the lease after anything but start; this window still has the frame open.
        self.take_lease(false);
    }

    /// Adds the pinned issue without a transition (e.g. an annotator's own note).
    fn add_pending_issue(&mut self) {
        let (Some(user), Some((kind, region, class, comment)), Some(index)) =
            (self.user().map(str::to_owned), self.review.draft.issue(), self.review.index)
        else {
            return;
        };
        self.review.draft.region = None;
        if let Some(wb) = &self.workbench {
            let time = crate::workflow::utc_now();
            if let Err(e) = ops::update(wb.dataset(), index, |r| {
                r.add_issue(kind, region, class, comment, &user, &time);
            }) {
                self.set_error(e.to_string());
            }
        }
        self.review.draft.comment.clear();
        self.reload_review();
    }

    fn set_issue(&mut self, id: u32, status: IssueStatus) {
        let (Some(user), Some(index)) = (self.user().map(str::to_owned), self.review.index) else { return };
        if let Some(wb) = &self.workbench
            && let Err(e) = ops::update(wb.dataset(), index, |r| {
                r.set_issue_status(id, status, &user);
            })
        {
            self.set_error(e.to_string());
        }
        self.reload_review();
    }

    /// Goes to the next frame of this user's queue.
    pub fn next_task(&mut self) {
        let Some(user) = self.user().map(str::to_owned) else {
            self.set_error("Set your name first (Review panel)");
            return;
        };
        self.wait_for_statuses();
        let Some(wb) = &self.workbench else { return };
        let statuses: Vec<FrameStatus> = self
            .review
            .statuses
            .iter()
            .enumerate()
            .map(|(i, s)| s.clone().unwrap_or_else(|| ops::status(&wb.dataset().frames()[i])))
            .collect();
        // Model review ordering by a model's uncertainty makes the queue take the least certain first.
        let (uncertainty, by): (Vec<Option<f64>>, _) = match self.eval.sort {
            crate::eval::review::SortKey::LeastCertain(key) => {
                (self.eval.uncertainty.iter().map(|u| u.map(|u| u.get(key))).collect(), " least certain first")
            }
            _ => (Vec::new(), ""),
        };
        match ops::next_task(wb.dataset(), &statuses, &user, self.settings.role, self.review.index, &uncertainty) {
            Some(i) => {
                self.navigate(i);
                self.status = format!("Next task for {user} ({}){by}", self.settings.role);
            }
            None => self.status = format!("No more tasks for {user} as {}", self.settings.role),
        }
    }

    /// The Review section of the right panel: the panel reads the state, the app carries out
    /// what it asks.
    pub(super) fn review_panel_ui(&mut self, ui: &mut egui::Ui) {
        let status = self.review.index.and_then(|i| self.review.statuses.get(i).cloned().flatten());
        let record_error = self.review.record_error.clone();
        let sidecar = self.current_entry().map(|e| e.sidecar_path());
        let classes = self.workbench.as_ref().map(|w| w.dataset().classes().clone());
        let changes_summary = self.review_changes_summary().map(str::to_owned);
        let view = ReviewView {
            user: self.settings.user_name.as_deref().filter(|u| !u.trim().is_empty()),
            role: self.settings.role,
            lock: &self.review.lock,
            record_error: record_error.as_deref().zip(sidecar),
            record: self.review.record.as_ref(),
            status: status.as_ref(),
            can_edit: self.can_edit(),
            classes: classes.as_ref(),
            issue_tool: self.tool == Tool::Issue,
            changes_summary: changes_summary.as_deref(),
            allow_self_verify: self.workbench.as_ref().is_some_and(|w| w.dataset().config().allow_self_verify),
            map: &self.widget_map,
        };
        let intents = self.review.panel.ui(ui, &view, &mut self.review.draft, &mut self.review.show_changes);
        for intent in intents {
            self.apply_review(intent);
        }
    }

    /// Carries out what the Review panel asked for.
    pub fn apply_review(&mut self, intent: ReviewIntent) {
        match intent {
            ReviewIntent::SetUser(name) => self.set_user(name),
            ReviewIntent::SetRole(role) => self.set_role(role),
            ReviewIntent::TakeOver => self.take_lease(true),
            ReviewIntent::Act(action) => self.do_action(action),
            ReviewIntent::NextTask => self.next_task(),
            ReviewIntent::OpenDashboard => self.review.dashboard.open = true,
            ReviewIntent::AddIssue => self.add_pending_issue(),
            ReviewIntent::CancelIssue => self.review.draft.region = None,
            ReviewIntent::SetIssueStatus(id, status) => self.set_issue(id, status),
            ReviewIntent::GoTo(x, y) => {
                self.view.center_in_image = Vec2::new(x, y);
                self.fitted_to = None;
            }
        }
    }

    /// The dashboard window; its counts are read again when it opens and on Refresh.
    pub(super) fn dashboard_ui(&mut self, ctx: &egui::Context) {
        if let Some(job) = &mut self.review.dashboard.job
            && let Some(dash) = job.poll()
        {
            self.review.dashboard.data = Some(dash);
            self.review.dashboard.job = None;
        }
        if self.review.dashboard.ui(ctx)
            && self.review.dashboard.job.is_none()
            && let Some(wb) = &self.workbench
        {
            let dataset = wb.dataset().clone();
            match Job::spawn("dashboard", self.waker(), move |_, _| ops::dashboard(&dataset)) {
                Ok(job) => self.review.dashboard.job = Some(job),
                Err(e) => self.set_error(e.to_string()),
            }
        }
    }

    /// The dashboard's counts, when counted.
    pub fn dashboard(&self) -> Option<&ops::Dashboard> {
        self.review.dashboard.data.as_ref()
    }

    /// Whether the dashboard's counting job runs.
    pub fn dashboard_counting(&self) -> bool {
        self.review.dashboard.job.is_some()
    }

    /// Waits for the dashboard's counts (tests).
    pub fn wait_for_dashboard(&mut self) {
        if let Some(job) = self.review.dashboard.job.take() {
            self.review.dashboard.data = job.wait();
        }
    }

    /// Pointer handling of the issue tool: click pins a point, drag pins a box.
    pub(super) fn issue_tool_input(&mut self, response: &egui::Response, to_image: impl Fn(Pos2) -> (f32, f32)) {
        // The box starts where the button went down, not where the drag threshold was crossed.
        if response.drag_started()
            && let Some(p) = response.ctx.input(|i| i.pointer.press_origin()).or(response.interact_pointer_pos())
        {
            self.review.issue_drag_start = Some(to_image(p));
        }
        if response.drag_stopped()
            && let (Some((x0, y0)), Some(p)) = (self.review.issue_drag_start.take(), response.interact_pointer_pos())
        {
            let (x1, y1) = to_image(p);
            let (w, h) = ((x1 - x0).abs(), (y1 - y0).abs());
            self.review.draft.region = Some(if w >= 2.0 && h >= 2.0 {
                IssueRegion::Box { x: x0.min(x1), y: y0.min(y1), w, h }
            } else {
                IssueRegion::Point { x: x1, y: y1 }
            });
        } else if response.clicked()
            && let Some(p) = response.interact_pointer_pos()
        {
            let (x, y) = to_image(p);
            self.review.draft.region = Some(IssueRegion::Point { x, y });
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
        if let Some(region) = &self.review.draft.region {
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
        let earlier = self.review.record.as_ref().and_then(ReviewRecord::last_kept_hash);
        let old: Option<Labels> = earlier
            .map(|h| entry.version_path(h))
            .and_then(|p| crate::base::raster::read_labels(&p, wb.dataset().classes().max_id()).ok())
            .filter(|o| o.size() == session.labels().size());
        let classes = wb.dataset().classes().clone();
        let (texture, summary) = match old {
            None => (None, "No submitted or verified version to compare with".to_owned()),
            Some(old) => {
                let (rgba, summary) = crate::render::overlay::change_overlay(&old, session.labels(), &classes);
                let (w, h) = session.labels().size();
                let image = egui::ColorImage::from_rgba_unmultiplied([w as usize, h as usize], &rgba);
                (Some(ctx.load_texture("changes", image, egui::TextureOptions::NEAREST)), summary)
            }
        };
        self.review.changes = Some(Changes { key, texture, summary });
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
