//! One frame's review record (the sidecar's content): its history bound to label hashes, issues
//! pinned to regions, and the effective state "changed after verification".

use std::path::Path;
use std::time::SystemTime;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::sidecar::SCHEMA_VERSION;
use super::state::{Action, FrameState, Role, TransitionError, next_state};

/// SHA-256 of a label file's bytes, hex, or `None` when it does not exist.
pub fn label_hash(path: &Path) -> std::io::Result<Option<String>> {
    Ok(label_digest(path)?.map(|d| hex(&d)))
}

/// [`label_hash`] as bytes.
pub fn label_digest(path: &Path) -> std::io::Result<Option<[u8; 32]>> {
    match crate::base::files::read_bounded(path, crate::base::files::MAX_IMAGE_FILE) {
        Ok(bytes) => Ok(Some(Sha256::digest(&bytes).into())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e),
    }
}

/// Lower-case hex of `bytes` (hashes are shown and compared as hex).
pub fn hex(bytes: &[u8]) -> String {
    const DIGITS: &[u8; 16] = b"0123456789abcdef";
    let mut out = String::with_capacity(bytes.len() * 2);
    for b in bytes {
        out.push(DIGITS[usize::from(b >> 4)] as char);
        out.push(DIGITS[usize::from(b & 15)] as char);
    }
    out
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

/// Largest coordinate an issue may name, in pixels (images are far smaller; beyond this a value
/// is a typo or an attack, and JSON cannot hold NaN or infinity at all).
pub const MAX_COORDINATE: f32 = 1.0e6;

impl IssueRegion {
    /// Checks that every coordinate is a finite number within [`MAX_COORDINATE`] and that a box
    /// has a positive size; the error says which.
    pub fn check(&self) -> Result<(), String> {
        let values: &[f32] = match self {
            IssueRegion::Point { x, y } => &[*x, *y],
            IssueRegion::Box { x, y, w, h } => &[*x, *y, *w, *h],
        };
        if let Some(v) = values.iter().find(|v| !v.is_finite() || v.abs() > MAX_COORDINATE) {
            return Err(format!("issue coordinate {v} is not a number within ±{MAX_COORDINATE}"));
        }
        if let IssueRegion::Box { w, h, .. } = self
            && (*w <= 0.0 || *h <= 0.0)
        {
            return Err("an issue box needs a positive width and height".into());
        }
        Ok(())
    }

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
    region.check().map_err(|e| format!("issue {spec:?}: {e}"))?;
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
pub struct ReviewRecord {
    /// Schema version.
    pub schema: u32,
    /// Frame name.
    pub frame: String,
    /// Split.
    pub split: String,
    /// Recorded state (see [`ReviewRecord::effective_state`] for what it means now).
    pub state: FrameState,
    /// Every transition and save, oldest first.
    #[serde(default)]
    pub history: Vec<HistoryEntry>,
    /// Review issues.
    #[serde(default)]
    pub issues: Vec<Issue>,
    /// The registration correction a verifier chose for this frame (`register-dataset` applies it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alignment: Option<crate::align::Nudge>,
}

/// The state to show and queue by, taking label changes after verification into account.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EffectiveState {
    /// The state the frame counts as.
    pub state: FrameState,
    /// The label changed after it was verified, so it counts as submitted again.
    pub changed_after_verification: bool,
}

impl ReviewRecord {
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
            alignment: None,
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

    /// Hash of the label as last kept in `review/versions/` (at the latest submit, resubmit or
    /// verify): what "show changes" compares the working label with.
    pub fn last_kept_hash(&self) -> Option<&str> {
        self.history
            .iter()
            .rev()
            .filter(|h| matches!(h.action, Action::Submit | Action::Resubmit | Action::Verify))
            .find_map(|h| h.label_hash.as_deref())
    }

    /// Users who made the label as it is since it was last verified (or ever, when it never was):
    /// everyone who submitted, resubmitted or saved it since. None of them may verify it.
    pub fn label_authors(&self) -> Vec<&str> {
        let since = self.history.iter().rposition(|h| h.action == Action::Verify).map_or(0, |i| i + 1);
        let mut users: Vec<&str> = self.history[since..]
            .iter()
            .filter(|h| matches!(h.action, Action::Submit | Action::Resubmit | Action::Save))
            .map(|h| h.user.as_str())
            .collect();
        users.sort_unstable();
        users.dedup();
        users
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
        self.history.iter().rev().find(|h| !matches!(h.action, Action::Save | Action::Align)).map(|h| h.time.as_str())
    }

    /// Whether `user` in `role` may take `action` on the frame in (effective) state `effective`
    /// with `new_issues` issues added: the state the frame would reach, or why not (the table, or
    /// the self-verify rule: whoever submitted or changed the labels cannot verify them unless
    /// `allow_self_verify`). [`ReviewRecord::apply`] checks the same; the GUI asks first, so a
    /// button that would be refused is disabled with the reason.
    pub fn check(
        &self,
        effective: FrameState,
        action: Action,
        user: &str,
        role: Role,
        new_issues: usize,
        allow_self_verify: bool,
    ) -> Result<FrameState, TransitionError> {
        let next = next_state(effective, action, role, self.open_issues().count() + new_issues)?;
        if action == Action::Verify && !allow_self_verify && self.label_authors().contains(&user) {
            return Err(TransitionError::SelfVerify { user: user.to_owned() });
        }
        Ok(next)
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
        if let Some(e) = new_issues.iter().find_map(|(_, region, _, _)| region.check().err()) {
            return Err(TransitionError::BadIssue { reason: e });
        }
        let effective = self.effective_state(label_hash.as_deref()).state;
        let next = self.check(effective, action, user, role, new_issues.len(), allow_self_verify)?;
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
        // The next id after the largest; should that be u32::MAX (a hand-edited sidecar), the
        // smallest free one, so ids stay unique instead of wrapping to 0.
        let next = self.issues.iter().map(|i| i.id).max().unwrap_or(0).checked_add(1);
        let id = next.unwrap_or_else(|| (1..).find(|id| self.issues.iter().all(|i| i.id != *id)).unwrap_or(0));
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

    /// Records `user`'s registration correction for this frame (`None` or the identity clears
    /// it); only verifiers choose them. The label is untouched, so the state stays.
    pub fn record_alignment(
        &mut self,
        user: &str,
        role: Role,
        nudge: Option<crate::align::Nudge>,
    ) -> Result<(), TransitionError> {
        next_state(self.state, Action::Align, role, 0)?;
        let nudge = nudge.filter(|n| !n.is_identity());
        let note = nudge.map_or_else(|| "cleared the registration correction".to_owned(), |n| n.describe());
        self.alignment = nudge;
        self.history.push(HistoryEntry {
            user: user.to_owned(),
            role,
            time: utc_now(),
            action: Action::Align,
            state: self.state,
            note,
            label_hash: self.last_hash().map(str::to_owned),
        });
        Ok(())
    }

    /// Records an import of labels from another tool (`note` names the format and file). New labels
    /// on a frame that was unlabelled, pre-labelled, submitted or verified (an import over those
    /// needs `--force`) are work in progress again: someone has to submit them and a verifier has
    /// to look; a relabelled frame needs relabelling again.
    pub fn record_import(&mut self, user: &str, role: Role, note: &str, label_hash: Option<String>) {
        let changed = self.last_hash().is_none_or(|h| Some(h) != label_hash.as_deref());
        if changed {
            // Import is allowed from every state, so the table never refuses it.
            self.state = super::state::next_state(self.state, Action::Import, Role::Annotator, 0).unwrap_or(self.state);
        }
        self.history.push(HistoryEntry {
            user: user.to_owned(),
            role,
            time: utc_now(),
            action: Action::Import,
            state: self.state,
            note: note.to_owned(),
            label_hash,
        });
    }

    /// Records a label save in the history. A save that changes the label of a frame waiting for
    /// verification is an edit like any other: a submitted frame is in progress again, a
    /// relabelled one needs relabelling (and resubmitting) again.
    pub fn record_save(&mut self, user: &str, role: Role, label_hash: Option<String>) {
        if self.last_hash() == label_hash.as_deref() && self.history.last().is_some_and(|h| h.action == Action::Save) {
            return;
        }
        let changed = self.last_hash().is_none_or(|h| Some(h) != label_hash.as_deref());
        if changed {
            match self.state {
                FrameState::Submitted => self.state = FrameState::InProgress,
                FrameState::Relabeled => self.state = FrameState::NeedsRelabel,
                _ => {}
            }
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

#[cfg(test)]
mod tests {
    use super::*;
    use FrameState as S;

    fn point() -> IssueRegion {
        IssueRegion::Point { x: 3.0, y: 4.0 }
    }

    #[test]
    fn verification_binds_to_the_label_hash() {
        let mut r = ReviewRecord::new("f", "train", false);
        r.apply(Action::Submit, "ann", Role::Annotator, "", Some("aaa".into()), vec![], false).unwrap();
        assert_eq!(
            r.apply(Action::Verify, "ann", Role::Verifier, "", Some("aaa".into()), vec![], false),
            Err(TransitionError::SelfVerify { user: "ann".into() })
        );
        assert!(r.apply(Action::Verify, "ann", Role::Verifier, "", Some("aaa".into()), vec![], true).is_ok());
        let mut r2 = ReviewRecord::new("f", "train", false);
        r2.apply(Action::Submit, "ann", Role::Annotator, "", Some("aaa".into()), vec![], false).unwrap();
        r2.apply(Action::Verify, "ver", Role::Verifier, "looks right", Some("aaa".into()), vec![], false).unwrap();
        assert_eq!(r2.effective_state(Some("aaa")).state, S::Verified);
        let changed = r2.effective_state(Some("bbb"));
        assert_eq!(changed, EffectiveState { state: S::Submitted, changed_after_verification: true });
        // A changed verified frame is verified again like a submitted one, never silently.
        r2.apply(Action::Verify, "ver", Role::Verifier, "", Some("bbb".into()), vec![], false).unwrap();
        assert_eq!(r2.effective_state(Some("bbb")).state, S::Verified);
        assert_eq!(r2.history.len(), 3);
        assert_eq!(r2.last_kept_hash(), Some("bbb"), "the latest verify kept the changed label");
        assert_eq!(r2.history[1].note, "looks right");
    }

    #[test]
    fn reject_carries_its_issue_and_resubmit_follows() {
        let mut r = ReviewRecord::new("f", "train", false);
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
    fn issue_coordinates_that_json_cannot_hold_are_refused_at_the_door() {
        for bad in ["boundary@NaN,NaN", "boundary@inf,3", "boundary@1e39,2", "boundary@1,2,1e7,3"] {
            let err = parse_issue_spec(bad).unwrap_err();
            assert!(err.contains("not a number within"), "{bad}: {err}");
        }
        let mut r = ReviewRecord::new("f", "train", true);
        let nan = (IssueKind::Boundary, IssueRegion::Point { x: f32::NAN, y: 0.0 }, None, String::new());
        let refused = r.apply(Action::Reject, "ver", Role::Verifier, "", None, vec![nan], false);
        assert!(matches!(refused, Err(TransitionError::BadIssue { .. })), "{refused:?}");
        assert!(r.history.is_empty() && r.issues.is_empty(), "nothing recorded");
    }

    #[test]
    fn whoever_changed_the_label_since_the_submit_cannot_verify_it() {
        // A label made elsewhere (no record: submitted), edited and saved by ann, then ann as verifier.
        let mut r = ReviewRecord::new("f", "train", true);
        assert_eq!(r.state, S::Submitted);
        r.record_save("ann", Role::Annotator, Some("edited".into()));
        assert_eq!(r.state, S::InProgress, "a save of a submitted frame is an edit");
        r.apply(Action::Submit, "bob", Role::Annotator, "", Some("edited".into()), vec![], false).unwrap();
        let refused = r.apply(Action::Verify, "ann", Role::Verifier, "", Some("edited".into()), vec![], false);
        assert_eq!(refused, Err(TransitionError::SelfVerify { user: "ann".into() }), "ann saved it since");
        assert_eq!(r.label_authors(), ["ann", "bob"]);
        assert!(r.apply(Action::Verify, "vera", Role::Verifier, "", Some("edited".into()), vec![], false).is_ok());
        assert!(r.label_authors().is_empty(), "verified: nobody has changed it since");
        // A verifier who fixes a relabelled frame sends it back to relabelling, and cannot verify it.
        let mut r = ReviewRecord::new("g", "train", false);
        r.apply(Action::Submit, "ann", Role::Annotator, "", Some("a".into()), vec![], false).unwrap();
        let issue = (IssueKind::Boundary, point(), None, "edge".to_owned());
        r.apply(Action::Reject, "vera", Role::Verifier, "", Some("a".into()), vec![issue], false).unwrap();
        r.apply(Action::Resubmit, "ann", Role::Annotator, "", Some("b".into()), vec![], false).unwrap();
        r.record_save("vera", Role::Verifier, Some("c".into()));
        assert_eq!(r.state, S::NeedsRelabel);
        r.record_save("vera", Role::Verifier, Some("c".into()));
        assert_eq!(r.history.len(), 4, "saving the same label twice records one save");
    }

    #[test]
    fn issue_ids_never_wrap() {
        let mut r = ReviewRecord::new("f", "train", true);
        let first = r.add_issue(IssueKind::Other, point(), None, String::new(), "v", "t");
        r.issues[0].id = u32::MAX;
        let second = r.add_issue(IssueKind::Other, point(), None, String::new(), "v", "t");
        assert_eq!(first, 1);
        assert_eq!(second, 1, "the smallest free id, not u32::MAX + 1 = 0");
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

    use proptest::prelude::*;

    /// One step of a session: who does what (or saves a new label) and with how many issues.
    fn step() -> impl Strategy<Value = (usize, usize, u8, bool)> {
        (0..3usize, 0..7usize, 0..4u8, any::<bool>())
    }

    proptest! {
        /// Any sequence of actions and saves by three people leaves a record that reads back the
        /// same, whose every transition the table allows from the state before it, by a role that
        /// may take it, attributed to who took it; and nobody verified a label they authored.
        #[test]
        fn any_session_leaves_an_attributable_record_the_table_allows(steps in proptest::collection::vec(step(), 0..40)) {
            let users = ["ann", "bob", "vera"];
            let mut r = ReviewRecord::new("f", "train", true);
            let mut hash = 0u8;
            for (who, what, issues, save) in steps {
                let user = users[who];
                if save {
                    hash = hash.wrapping_add(1);
                    r.record_save(user, Role::Annotator, Some(format!("{hash:064}")));
                    continue;
                }
                let action = Action::PERSON[what % Action::PERSON.len()];
                let authors: Vec<String> = r.label_authors().into_iter().map(str::to_owned).collect();
                let new: Vec<_> = (0..issues).map(|_| (IssueKind::Other, point(), None, String::new())).collect();
                let before = r.effective_state(Some(&format!("{hash:064}"))).state;
                let result = r.apply(action, user, action.role(), "", Some(format!("{hash:064}")), new, false);
                if let Ok(next) = result {
                    prop_assert!(next_state(before, action, action.role(), usize::MAX).is_ok(), "{before} {action}");
                    prop_assert!(!(action == Action::Verify && authors.iter().any(|a| a == user)), "{user} verified own label");
                    let last = r.history.last().unwrap();
                    prop_assert_eq!(last.user.as_str(), user);
                    prop_assert_eq!(last.action, action);
                    prop_assert_eq!(last.state, next);
                }
            }
            let text = serde_json::to_string_pretty(&r).unwrap();
            let back: ReviewRecord = serde_json::from_str(&text).unwrap();
            prop_assert_eq!(back, r.clone());
            for h in &r.history {
                prop_assert!(users.contains(&h.user.as_str()));
                prop_assert_eq!(h.role, h.action.role());
            }
        }
    }
}
