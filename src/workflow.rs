//! The verify / relabel workflow: frame states, role-checked transitions bound to the label's
//! content hash, review issues pinned to regions, per-frame JSON sidecars, and queues.
//!
//! Everything is plain files next to the dataset (`<split>/review/<name>.json`), pretty-printed with
//! a stable key order so that a team can share them on a network folder or in git.

use std::fmt;
use std::path::{Path, PathBuf};
use std::time::SystemTime;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// Schema version written into every sidecar. Sidecars with a larger version are never overwritten.
pub const SCHEMA_VERSION: u32 = 1;

/// Where a frame is in the workflow.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum FrameState {
    /// Nobody has labelled it.
    #[default]
    Unlabeled,
    /// A model's output was accepted as a starting point; no person has checked it.
    Prelabeled,
    /// An annotator is working on it.
    InProgress,
    /// The annotator says it is done.
    Submitted,
    /// A verifier accepted it.
    Verified,
    /// A verifier rejected it with at least one open issue.
    NeedsRelabel,
    /// The annotator resubmitted after a rejection.
    Relabeled,
}

impl FrameState {
    /// Every state, in workflow order.
    pub const ALL: [FrameState; 7] = [
        FrameState::Unlabeled,
        FrameState::Prelabeled,
        FrameState::InProgress,
        FrameState::Submitted,
        FrameState::Verified,
        FrameState::NeedsRelabel,
        FrameState::Relabeled,
    ];

    /// The snake_case name used in sidecars, the CLI and JSON output.
    pub fn name(self) -> &'static str {
        match self {
            FrameState::Unlabeled => "unlabeled",
            FrameState::Prelabeled => "prelabeled",
            FrameState::InProgress => "in_progress",
            FrameState::Submitted => "submitted",
            FrameState::Verified => "verified",
            FrameState::NeedsRelabel => "needs_relabel",
            FrameState::Relabeled => "relabeled",
        }
    }
}

impl fmt::Display for FrameState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Who acts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Paints labels.
    #[default]
    Annotator,
    /// Checks labels.
    Verifier,
}

impl Role {
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Role::Annotator => "annotator",
            Role::Verifier => "verifier",
        }
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Role {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "annotator" => Ok(Role::Annotator),
            "verifier" => Ok(Role::Verifier),
            other => Err(format!("unknown role {other:?} (annotator or verifier)")),
        }
    }
}

/// What a person does to a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Action {
    /// Annotator starts work.
    Start,
    /// Annotator says the frame is done.
    Submit,
    /// Annotator resubmits after a rejection.
    Resubmit,
    /// Verifier accepts.
    Verify,
    /// Verifier rejects (needs at least one open issue).
    Reject,
    /// Verifier sends a verified frame back (needs at least one open issue).
    Reopen,
    /// A model's prediction was accepted as the label (recorded by pre-labelling).
    Prelabel,
    /// The label file was saved (history only; no state change).
    Save,
}

impl Action {
    /// The actions a person can take, in CLI order.
    pub const PERSON: [Action; 6] =
        [Action::Start, Action::Submit, Action::Resubmit, Action::Verify, Action::Reject, Action::Reopen];

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Action::Start => "start",
            Action::Submit => "submit",
            Action::Resubmit => "resubmit",
            Action::Verify => "verify",
            Action::Reject => "reject",
            Action::Reopen => "reopen",
            Action::Prelabel => "prelabel",
            Action::Save => "save",
        }
    }

    /// The role allowed to take it.
    pub fn role(self) -> Role {
        match self {
            Action::Start | Action::Submit | Action::Resubmit | Action::Prelabel | Action::Save => Role::Annotator,
            Action::Verify | Action::Reject | Action::Reopen => Role::Verifier,
        }
    }
}

impl fmt::Display for Action {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Action {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Action::PERSON
            .into_iter()
            .find(|a| a.name() == s)
            .ok_or_else(|| format!("unknown action {s:?} (start, submit, resubmit, verify, reject or reopen)"))
    }
}

/// Why a transition was refused.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum TransitionError {
    /// The action does not apply in this state.
    #[error("cannot {action} a frame that is {state}")]
    InvalidState {
        /// Current state.
        state: FrameState,
        /// Attempted action.
        action: Action,
    },
    /// The role may not take this action.
    #[error("a {role} cannot {action} (only a {needed} can)")]
    WrongRole {
        /// Acting role.
        role: Role,
        /// Attempted action.
        action: Action,
        /// Role that may.
        needed: Role,
    },
    /// Reject and reopen need an open issue saying what is wrong.
    #[error("cannot {action} without at least one open issue saying what is wrong")]
    NeedsIssue {
        /// Attempted action.
        action: Action,
    },
    /// Verifying one's own labels is off in this dataset's settings.
    #[error("{user} labelled this frame and cannot verify it (set allow_self_verify in rgbt-label.json to permit)")]
    SelfVerify {
        /// The user.
        user: String,
    },
}

/// The state an action leads to from `state`, or why it cannot be taken. Pure: the table that the
/// tests enumerate exhaustively.
pub fn next_state(
    state: FrameState,
    action: Action,
    role: Role,
    open_issues: usize,
) -> Result<FrameState, TransitionError> {
    use FrameState as S;
    if action.role() != role {
        return Err(TransitionError::WrongRole { role, action, needed: action.role() });
    }
    let next = match (action, state) {
        (Action::Start, S::Unlabeled | S::Prelabeled) => S::InProgress,
        (Action::Submit, S::Unlabeled | S::Prelabeled | S::InProgress) => S::Submitted,
        (Action::Resubmit, S::NeedsRelabel) => S::Relabeled,
        (Action::Verify, S::Submitted | S::Relabeled) => S::Verified,
        (Action::Reject, S::Submitted | S::Relabeled) => S::NeedsRelabel,
        (Action::Reopen, S::Verified) => S::NeedsRelabel,
        (Action::Prelabel, S::Unlabeled) => S::Prelabeled,
        (Action::Save, s) => s,
        _ => return Err(TransitionError::InvalidState { state, action }),
    };
    if matches!(action, Action::Reject | Action::Reopen) && open_issues == 0 {
        return Err(TransitionError::NeedsIssue { action });
    }
    Ok(next)
}

/// SHA-256 of a label file's bytes, hex, or `None` when it does not exist.
pub fn label_hash(path: &Path) -> std::io::Result<Option<String>> {
    match std::fs::read(path) {
        Ok(bytes) => Ok(Some(hex(&Sha256::digest(&bytes)))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e),
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Current UTC time as RFC 3339 with seconds (`2026-12-14T01:02:03Z`).
pub fn utc_now() -> String {
    humantime::format_rfc3339_seconds(SystemTime::now()).to_string()
}

/// One entry of a frame's history.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct HistoryEntry {
    /// Who.
    pub user: String,
    /// In which role.
    pub role: Role,
    /// When (UTC, RFC 3339).
    pub time: String,
    /// What.
    pub action: Action,
    /// State after the action.
    pub state: FrameState,
    /// Free text.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub note: String,
    /// Hash of the label file at that moment.
    #[serde(default)]
    pub label_hash: Option<String>,
}

/// What kind of problem an issue reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IssueKind {
    /// Pixels carry the wrong class.
    WrongClass,
    /// An artifact is not labelled at all.
    MissedArtifact,
    /// A boundary is off.
    Boundary,
    /// Anything else.
    Other,
}

impl IssueKind {
    /// Every kind, in menu order.
    pub const ALL: [IssueKind; 4] =
        [IssueKind::WrongClass, IssueKind::MissedArtifact, IssueKind::Boundary, IssueKind::Other];

    /// snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            IssueKind::WrongClass => "wrong_class",
            IssueKind::MissedArtifact => "missed_artifact",
            IssueKind::Boundary => "boundary",
            IssueKind::Other => "other",
        }
    }
}

impl std::str::FromStr for IssueKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        IssueKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("unknown issue kind {s:?} (wrong_class, missed_artifact, boundary or other)"))
    }
}

/// Where an issue is pinned, in image pixels.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IssueRegion {
    /// A point.
    Point {
        /// Column.
        x: f32,
        /// Row.
        y: f32,
    },
    /// An axis-aligned box.
    Box {
        /// Left.
        x: f32,
        /// Top.
        y: f32,
        /// Width.
        w: f32,
        /// Height.
        h: f32,
    },
}

impl IssueRegion {
    /// Centre of the region.
    pub fn center(&self) -> (f32, f32) {
        match *self {
            IssueRegion::Point { x, y } => (x, y),
            IssueRegion::Box { x, y, w, h } => (x + w / 2.0, y + h / 2.0),
        }
    }
}

/// Whether an issue still needs work.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IssueStatus {
    /// Needs fixing.
    Open,
    /// Fixed (by the annotator) or closed (by a verifier).
    Resolved,
}

/// A review issue pinned to a region of a frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Issue {
    /// Number within the frame, from 1.
    pub id: u32,
    /// Kind of problem.
    pub kind: IssueKind,
    /// For `missed_artifact` (and optionally `wrong_class`): the class that should be there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub class: Option<u8>,
    /// Where.
    pub region: IssueRegion,
    /// What is wrong.
    #[serde(default)]
    pub comment: String,
    /// Who raised it.
    pub author: String,
    /// When (UTC).
    pub created: String,
    /// Open or resolved.
    pub status: IssueStatus,
    /// Who resolved it, and when.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resolved_by: Option<String>,
}

/// Parses `KIND@X,Y[,W,H][:CLASS][:COMMENT]` as used by `rgbt-label workflow --issue`.
pub fn parse_issue_spec(spec: &str) -> Result<(IssueKind, IssueRegion, Option<u8>, String), String> {
    let (kind, rest) =
        spec.split_once('@').ok_or_else(|| format!("issue {spec:?}: expected KIND@X,Y[,W,H][:CLASS][:COMMENT]"))?;
    let kind: IssueKind = kind.parse()?;
    let mut parts = rest.splitn(3, ':');
    let coords = parts.next().unwrap_or_default();
    let numbers: Vec<f32> = coords
        .split(',')
        .map(|v| v.trim().parse::<f32>().map_err(|_| format!("issue {spec:?}: {v:?} is not a number")))
        .collect::<Result<_, _>>()?;
    let region = match numbers[..] {
        [x, y] => IssueRegion::Point { x, y },
        [x, y, w, h] if w > 0.0 && h > 0.0 => IssueRegion::Box { x, y, w, h },
        _ => return Err(format!("issue {spec:?}: give X,Y or X,Y,W,H with positive W and H")),
    };
    let class = match parts.next() {
        Some("") | None => None,
        Some(c) => Some(c.parse::<u8>().map_err(|_| format!("issue {spec:?}: class {c:?} is not an id"))?),
    };
    let comment = parts.next().unwrap_or_default().to_owned();
    if kind == IssueKind::MissedArtifact && class.is_none() {
        return Err(format!("issue {spec:?}: a missed_artifact issue names the missing class (KIND@X,Y:CLASS)"));
    }
    Ok((kind, region, class, comment))
}

/// One frame's review record: the sidecar's content.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Review {
    /// Schema version.
    pub schema: u32,
    /// Frame name.
    pub frame: String,
    /// Split.
    pub split: String,
    /// Recorded state (see [`Review::effective_state`] for what it means now).
    pub state: FrameState,
    /// Every transition and save, oldest first.
    #[serde(default)]
    pub history: Vec<HistoryEntry>,
    /// Review issues.
    #[serde(default)]
    pub issues: Vec<Issue>,
}

/// The state to show and queue by, taking label changes after verification into account.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EffectiveState {
    /// The state the frame counts as.
    pub state: FrameState,
    /// The label changed after it was verified, so it counts as submitted again.
    pub changed_after_verification: bool,
}

impl Review {
    /// A fresh record for a frame with no sidecar: `unlabeled`, or `submitted` when a label file
    /// already exists (labels made elsewhere, e.g. a published dataset, wait for verification).
    pub fn new(frame: &str, split: &str, labelled: bool) -> Self {
        Self {
            schema: SCHEMA_VERSION,
            frame: frame.to_owned(),
            split: split.to_owned(),
            state: if labelled { FrameState::Submitted } else { FrameState::Unlabeled },
            history: Vec::new(),
            issues: Vec::new(),
        }
    }

    /// Open issues.
    pub fn open_issues(&self) -> impl Iterator<Item = &Issue> {
        self.issues.iter().filter(|i| i.status == IssueStatus::Open)
    }

    /// Hash recorded by the most recent entry.
    fn last_hash(&self) -> Option<&str> {
        self.history.iter().rev().find_map(|h| h.label_hash.as_deref())
    }

    /// The state, downgraded to `submitted` when the label's hash differs from the one recorded at
    /// verification.
    pub fn effective_state(&self, current_hash: Option<&str>) -> EffectiveState {
        if self.state == FrameState::Verified {
            let verified_hash =
                self.history.iter().rev().find(|h| h.action == Action::Verify).and_then(|h| h.label_hash.as_deref());
            if verified_hash != current_hash {
                return EffectiveState { state: FrameState::Submitted, changed_after_verification: true };
            }
        }
        EffectiveState { state: self.state, changed_after_verification: false }
    }

    /// The user who last submitted or resubmitted the labels.
    pub fn labelled_by(&self) -> Option<&str> {
        self.history
            .iter()
            .rev()
            .find(|h| matches!(h.action, Action::Submit | Action::Resubmit))
            .map(|h| h.user.as_str())
    }

    /// Users who rejected or reopened this frame.
    pub fn rejected_by(&self) -> Vec<&str> {
        self.history
            .iter()
            .filter(|h| matches!(h.action, Action::Reject | Action::Reopen))
            .map(|h| h.user.as_str())
            .collect()
    }

    /// Time of the last transition into the current state (for oldest-first queues).
    pub fn state_since(&self) -> Option<&str> {
        self.history.iter().rev().find(|h| h.action != Action::Save).map(|h| h.time.as_str())
    }

    /// Applies an action by `user` in `role`: checks the table and the self-verify rule, then
    /// appends the history entry. `new_issues` are added (as open) before the check, so a reject
    /// can bring its own issue.
    #[allow(clippy::too_many_arguments)]
    pub fn apply(
        &mut self,
        action: Action,
        user: &str,
        role: Role,
        note: &str,
        label_hash: Option<String>,
        new_issues: Vec<(IssueKind, IssueRegion, Option<u8>, String)>,
        allow_self_verify: bool,
    ) -> Result<FrameState, TransitionError> {
        let effective = self.effective_state(label_hash.as_deref()).state;
        let open = self.open_issues().count() + new_issues.len();
        let next = next_state(effective, action, role, open)?;
        if action == Action::Verify && !allow_self_verify && self.labelled_by() == Some(user) {
            return Err(TransitionError::SelfVerify { user: user.to_owned() });
        }
        let time = utc_now();
        for (kind, region, class, comment) in new_issues {
            self.add_issue(kind, region, class, comment, user, &time);
        }
        if action == Action::Verify {
            // Verifying accepts the frame as it is: whatever was still open is settled.
            for issue in self.issues.iter_mut().filter(|i| i.status == IssueStatus::Open) {
                issue.status = IssueStatus::Resolved;
                issue.resolved_by = Some(user.to_owned());
            }
        }
        self.state = next;
        self.history.push(HistoryEntry {
            user: user.to_owned(),
            role,
            time,
            action,
            state: next,
            note: note.to_owned(),
            label_hash,
        });
        Ok(next)
    }

    /// Adds an open issue and returns its id.
    pub fn add_issue(
        &mut self,
        kind: IssueKind,
        region: IssueRegion,
        class: Option<u8>,
        comment: String,
        author: &str,
        time: &str,
    ) -> u32 {
        let id = self.issues.iter().map(|i| i.id).max().unwrap_or(0) + 1;
        self.issues.push(Issue {
            id,
            kind,
            class,
            region,
            comment,
            author: author.to_owned(),
            created: time.to_owned(),
            status: IssueStatus::Open,
            resolved_by: None,
        });
        id
    }

    /// Marks issue `id` resolved (annotator fixed it, or verifier closed it) or open again (verifier).
    pub fn set_issue_status(&mut self, id: u32, status: IssueStatus, user: &str) -> bool {
        let Some(issue) = self.issues.iter_mut().find(|i| i.id == id) else { return false };
        issue.status = status;
        issue.resolved_by = (status == IssueStatus::Resolved).then(|| user.to_owned());
        true
    }

    /// Records a label save in the history.
    pub fn record_save(&mut self, user: &str, role: Role, label_hash: Option<String>) {
        if self.last_hash() == label_hash.as_deref() && self.history.last().is_some_and(|h| h.action == Action::Save) {
            return;
        }
        self.history.push(HistoryEntry {
            user: user.to_owned(),
            role,
            time: utc_now(),
            action: Action::Save,
            state: self.state,
            note: String::new(),
            label_hash,
        });
    }
}

/// Errors reading or writing sidecars.
#[derive(Debug, thiserror::Error)]
pub enum SidecarError {
    /// I/O failure.
    #[error("cannot access review sidecar {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// The JSON is broken.
    #[error("damaged review sidecar {path}: {message}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// Parser message with line and column.
        message: String,
    },
    /// Written by a newer rgbt-label; never overwritten.
    #[error(
        "review sidecar {path} has schema {found}, newer than this program's {SCHEMA_VERSION}; it is left untouched"
    )]
    NewerSchema {
        /// The file.
        path: PathBuf,
        /// Its schema version.
        found: u32,
    },
}

/// Reads a sidecar; `Ok(None)` when there is none yet.
pub fn read_sidecar(path: &Path) -> Result<Option<Review>, SidecarError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => return Err(SidecarError::Io { path: path.to_owned(), source }),
    };
    #[derive(Deserialize)]
    struct Version {
        schema: u32,
    }
    let version: Version = serde_json::from_str(&text)
        .map_err(|e| SidecarError::Malformed { path: path.to_owned(), message: e.to_string() })?;
    if version.schema > SCHEMA_VERSION {
        return Err(SidecarError::NewerSchema { path: path.to_owned(), found: version.schema });
    }
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| SidecarError::Malformed { path: path.to_owned(), message: e.to_string() })
}

/// Writes a sidecar atomically, refusing to replace one written by a newer schema.
pub fn write_sidecar(path: &Path, review: &Review) -> Result<(), SidecarError> {
    if let Ok(text) = std::fs::read_to_string(path)
        && let Ok(v) = serde_json::from_str::<serde_json::Value>(&text)
        && let Some(found) = v.get("schema").and_then(serde_json::Value::as_u64)
        && found > SCHEMA_VERSION as u64
    {
        return Err(SidecarError::NewerSchema { path: path.to_owned(), found: found as u32 });
    }
    let io = |source| SidecarError::Io { path: path.to_owned(), source };
    let mut text = serde_json::to_string_pretty(review).map_err(|e| io(std::io::Error::other(e)))?;
    text.push('\n');
    crate::raster::write_file_atomic(path, text.as_bytes()).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;
    use FrameState as S;

    /// The full table: every (state, action, role) with the expected outcome, with and without an
    /// open issue.
    #[test]
    fn transition_table_is_exhaustive() {
        let allowed: &[(S, Action, S)] = &[
            (S::Unlabeled, Action::Start, S::InProgress),
            (S::Prelabeled, Action::Start, S::InProgress),
            (S::Unlabeled, Action::Submit, S::Submitted),
            (S::Prelabeled, Action::Submit, S::Submitted),
            (S::InProgress, Action::Submit, S::Submitted),
            (S::NeedsRelabel, Action::Resubmit, S::Relabeled),
            (S::Submitted, Action::Verify, S::Verified),
            (S::Relabeled, Action::Verify, S::Verified),
            (S::Submitted, Action::Reject, S::NeedsRelabel),
            (S::Relabeled, Action::Reject, S::NeedsRelabel),
            (S::Verified, Action::Reopen, S::NeedsRelabel),
        ];
        let mut checked = 0;
        for state in S::ALL {
            for action in Action::PERSON {
                for role in [Role::Annotator, Role::Verifier] {
                    for issues in [0, 1] {
                        let got = next_state(state, action, role, issues);
                        let expected = allowed.iter().find(|(s, a, _)| *s == state && *a == action).map(|t| t.2);
                        match (got, expected) {
                            (Ok(next), Some(want)) => {
                                assert_eq!(role, action.role(), "{state} {action} {role}");
                                assert_eq!(next, want);
                                if matches!(action, Action::Reject | Action::Reopen) {
                                    assert_eq!(issues, 1, "{action} needs an issue");
                                }
                            }
                            (Err(TransitionError::WrongRole { .. }), _) => assert_ne!(role, action.role()),
                            (Err(TransitionError::NeedsIssue { .. }), Some(_)) => assert_eq!(issues, 0),
                            (Err(TransitionError::InvalidState { state: s, action: a }), None) => {
                                assert_eq!((s, a), (state, action));
                                assert_eq!(role, action.role());
                            }
                            (got, expected) => {
                                panic!("{state} {action} {role} issues={issues}: got {got:?}, expected {expected:?}")
                            }
                        }
                        checked += 1;
                    }
                }
            }
        }
        assert_eq!(checked, 7 * 6 * 2 * 2);
        let msg = next_state(S::Verified, Action::Submit, Role::Annotator, 0).unwrap_err().to_string();
        assert_eq!(msg, "cannot submit a frame that is verified");
    }

    fn point() -> IssueRegion {
        IssueRegion::Point { x: 3.0, y: 4.0 }
    }

    #[test]
    fn verification_binds_to_the_label_hash() {
        let mut r = Review::new("f", "train", false);
        r.apply(Action::Submit, "ann", Role::Annotator, "", Some("aaa".into()), vec![], false).unwrap();
        assert_eq!(
            r.apply(Action::Verify, "ann", Role::Verifier, "", Some("aaa".into()), vec![], false),
            Err(TransitionError::SelfVerify { user: "ann".into() })
        );
        assert!(r.apply(Action::Verify, "ann", Role::Verifier, "", Some("aaa".into()), vec![], true).is_ok());
        let mut r2 = Review::new("f", "train", false);
        r2.apply(Action::Submit, "ann", Role::Annotator, "", Some("aaa".into()), vec![], false).unwrap();
        r2.apply(Action::Verify, "ver", Role::Verifier, "looks right", Some("aaa".into()), vec![], false).unwrap();
        assert_eq!(r2.effective_state(Some("aaa")).state, S::Verified);
        let changed = r2.effective_state(Some("bbb"));
        assert_eq!(changed, EffectiveState { state: S::Submitted, changed_after_verification: true });
        // A changed verified frame is verified again like a submitted one, never silently.
        r2.apply(Action::Verify, "ver", Role::Verifier, "", Some("bbb".into()), vec![], false).unwrap();
        assert_eq!(r2.effective_state(Some("bbb")).state, S::Verified);
        assert_eq!(r2.history.len(), 3);
        assert_eq!(r2.history[1].note, "looks right");
    }

    #[test]
    fn reject_carries_its_issue_and_resubmit_follows() {
        let mut r = Review::new("f", "train", false);
        r.apply(Action::Submit, "ann", Role::Annotator, "", None, vec![], false).unwrap();
        assert!(matches!(
            r.apply(Action::Reject, "ver", Role::Verifier, "", None, vec![], false),
            Err(TransitionError::NeedsIssue { .. })
        ));
        r.apply(
            Action::Reject,
            "ver",
            Role::Verifier,
            "",
            None,
            vec![(IssueKind::MissedArtifact, point(), Some(4), "randy".into())],
            false,
        )
        .unwrap();
        assert_eq!(r.state, S::NeedsRelabel);
        assert_eq!(r.open_issues().count(), 1);
        assert_eq!(r.rejected_by(), ["ver"]);
        assert!(r.set_issue_status(1, IssueStatus::Resolved, "ann"));
        r.apply(Action::Resubmit, "ann", Role::Annotator, "added", None, vec![], false).unwrap();
        assert_eq!(r.state, S::Relabeled);
        r.apply(Action::Verify, "ver", Role::Verifier, "", None, vec![], false).unwrap();
        assert_eq!(r.state, S::Verified);
    }

    #[test]
    fn issue_specs_parse() {
        let (k, region, class, comment) =
            parse_issue_spec("missed_artifact@10,20,30,40:4:randy behind the drill").unwrap();
        assert_eq!((k, class, comment.as_str()), (IssueKind::MissedArtifact, Some(4), "randy behind the drill"));
        assert_eq!(region, IssueRegion::Box { x: 10.0, y: 20.0, w: 30.0, h: 40.0 });
        assert_eq!(parse_issue_spec("boundary@5,6").unwrap().1, IssueRegion::Point { x: 5.0, y: 6.0 });
        assert_eq!(parse_issue_spec("other@5,6::a: b").unwrap().3, "a: b");
        for bad in ["boundary", "nope@1,2", "boundary@1", "boundary@1,2,0,3", "missed_artifact@1,2", "boundary@x,2"] {
            assert!(parse_issue_spec(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn sidecar_round_trip_bad_and_newer() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("review/f.json");
        assert_eq!(read_sidecar(&path).unwrap(), None);
        let mut r = Review::new("f", "train", false);
        r.apply(Action::Submit, "ann", Role::Annotator, "done", Some("h1".into()), vec![], false).unwrap();
        write_sidecar(&path, &r).unwrap();
        assert_eq!(read_sidecar(&path).unwrap(), Some(r.clone()));
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("{\n  \"schema\": 1,\n  \"frame\": \"f\""), "stable, pretty: {text}");
        std::fs::write(&path, "{\"schema\": 1, \"frame\": ").unwrap();
        let err = read_sidecar(&path).unwrap_err().to_string();
        assert!(err.contains("damaged") && err.contains("f.json"), "{err}");
        std::fs::write(&path, "{\"schema\": 7, \"future\": true}").unwrap();
        assert!(matches!(read_sidecar(&path), Err(SidecarError::NewerSchema { found: 7, .. })));
        assert!(matches!(write_sidecar(&path, &r), Err(SidecarError::NewerSchema { .. })));
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "{\"schema\": 7, \"future\": true}");
    }

    #[test]
    fn label_hash_tracks_content() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("l.png");
        assert_eq!(label_hash(&p).unwrap(), None);
        std::fs::write(&p, b"abc").unwrap();
        assert_eq!(
            label_hash(&p).unwrap().unwrap(),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
