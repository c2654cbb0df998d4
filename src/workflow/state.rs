//! Frame states, roles, actions and the transition table: pure rules, no I/O.

use std::fmt;

use serde::{Deserialize, Serialize};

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
    /// A verifier chose a per-frame registration correction (history only; no state change).
    Align,
    /// Labels were imported from another tool's files (`rgbt-label import`); the note names them.
    Import,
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
            Action::Align => "align",
            Action::Import => "import",
        }
    }

    /// The role allowed to take it.
    pub fn role(self) -> Role {
        match self {
            Action::Start | Action::Submit | Action::Resubmit | Action::Prelabel | Action::Save | Action::Import => {
                Role::Annotator
            }
            Action::Verify | Action::Reject | Action::Reopen | Action::Align => Role::Verifier,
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
    /// An issue brought with the action is not valid (coordinates not finite or out of range).
    #[error("{reason}")]
    BadIssue {
        /// What is wrong.
        reason: String,
    },
}

/// The state an action leads to from `state`, or why it cannot be taken. Pure: the table that the
/// tests enumerate exhaustively.
///
/// | action / from | unlabeled | prelabeled | in_progress | submitted | needs_relabel | relabeled | verified |
/// |---|---|---|---|---|---|---|---|
/// | start (annotator) | in_progress | in_progress | | | | | |
/// | submit (annotator) | submitted | submitted | submitted | | | | |
/// | resubmit (annotator) | | | | | relabeled | | |
/// | verify (verifier) | | | | verified | | verified | |
/// | reject (verifier, needs an open issue) | | | | needs_relabel | | needs_relabel | |
/// | reopen (verifier, needs an open issue) | | | | | | | needs_relabel |
///
/// ```
/// use rgbt_label::workflow::{Action, FrameState, Role, TransitionError, next_state};
///
/// assert_eq!(next_state(FrameState::Submitted, Action::Verify, Role::Verifier, 0), Ok(FrameState::Verified));
/// // A rejection must say what is wrong.
/// assert_eq!(
///     next_state(FrameState::Submitted, Action::Reject, Role::Verifier, 0),
///     Err(TransitionError::NeedsIssue { action: Action::Reject })
/// );
/// assert_eq!(next_state(FrameState::Submitted, Action::Reject, Role::Verifier, 1), Ok(FrameState::NeedsRelabel));
/// // Roles are checked before states.
/// assert!(matches!(
///     next_state(FrameState::Submitted, Action::Verify, Role::Annotator, 0),
///     Err(TransitionError::WrongRole { .. })
/// ));
/// ```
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
        (Action::Save | Action::Align, s) => s,
        (Action::Import, S::Unlabeled | S::Prelabeled | S::Submitted | S::Verified) => S::InProgress,
        (Action::Import, S::Relabeled) => S::NeedsRelabel,
        (Action::Import, s) => s,
        _ => return Err(TransitionError::InvalidState { state, action }),
    };
    if matches!(action, Action::Reject | Action::Reopen) && open_issues == 0 {
        return Err(TransitionError::NeedsIssue { action });
    }
    Ok(next)
}

/// The submit action that fits `state`: a frame sent back for relabelling is resubmitted, any
/// other is submitted (what the GUI's one Submit button does).
pub fn submit_action(state: FrameState) -> Action {
    if state == FrameState::NeedsRelabel { Action::Resubmit } else { Action::Submit }
}

/// The send-back action that fits `state`: a verified frame is reopened, any other is rejected
/// (what the GUI's one Reject button does).
pub fn reject_action(state: FrameState) -> Action {
    if state == FrameState::Verified { Action::Reopen } else { Action::Reject }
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

    #[test]
    fn one_button_picks_the_action_the_state_needs() {
        for state in S::ALL {
            let submit = submit_action(state);
            assert_eq!(submit == Action::Resubmit, state == S::NeedsRelabel, "{state}");
            let reject = reject_action(state);
            assert_eq!(reject == Action::Reopen, state == S::Verified, "{state}");
            // Wherever the chosen action is allowed at all, it is the only one of its pair that is.
            let other = if reject == Action::Reopen { Action::Reject } else { Action::Reopen };
            if next_state(state, reject, Role::Verifier, 1).is_ok() {
                assert!(next_state(state, other, Role::Verifier, 1).is_err(), "{state}");
            }
        }
    }
}
