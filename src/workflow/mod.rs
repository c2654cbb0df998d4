//! The verify / relabel workflow: frame states and the transition table ([`state`]), review
//! records bound to the label's content hash with issues pinned to regions ([`record`]), per-frame
//! JSON sidecars ([`sidecar`]), edit leases ([`lease`]), the workflow applied to a dataset with its
//! queues ([`ops`]), every frame's status and the dashboard ([`status`]), and the export of frames in one state ([`export`]).
//!
//! Everything is plain files next to the dataset (`<split>/review/<name>.json`), pretty-printed with
//! a stable key order so that a team can share them on a network folder or in git.

pub mod export;
pub mod lease;
pub mod ops;
pub mod record;
pub mod sidecar;
pub mod state;
pub mod status;

pub use record::{
    EffectiveState, HistoryEntry, Issue, IssueKind, IssueRegion, IssueStatus, ReviewRecord, label_hash,
    parse_issue_spec, utc_now,
};
pub use sidecar::{SCHEMA_VERSION, SidecarError, read_sidecar, write_sidecar};
pub use state::{Action, FrameState, Role, TransitionError, next_state, reject_action, submit_action};
