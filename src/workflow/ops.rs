//! The workflow applied to a dataset: where sidecars, leases and kept label versions live, taking
//! actions under a lease, and the "next task" queues (statuses and the dashboard: [`super::status`]).

use std::path::PathBuf;

use rayon::prelude::*;

use crate::dataset::{Dataset, FrameEntry};
use crate::workflow::lease::{self, Acquire, Lease, LeaseError};
pub use crate::workflow::status::{
    Dashboard, FrameStatus, VerifierCounts, all_status, all_status_indexed, dashboard, dashboard_indexed, status,
};
use crate::workflow::{
    self, Action, FrameState, IssueKind, IssueRegion, ReviewRecord, Role, SidecarError, TransitionError,
};

/// Errors of workflow actions on a dataset.
#[derive(Debug, thiserror::Error)]
pub enum ReviewError {
    /// The transition is not allowed.
    #[error("{frame}: {source}")]
    Refused {
        /// Frame name.
        frame: String,
        /// Why.
        source: TransitionError,
    },
    /// The sidecar is damaged or newer.
    #[error(transparent)]
    Sidecar(#[from] SidecarError),
    /// Another person is editing the frame.
    #[error("{frame} is locked by {} on {} until {}", .lease.user, .lease.host, .lease.expires_text())]
    Locked {
        /// Frame name.
        frame: String,
        /// Their lease.
        lease: Lease,
    },
    /// Someone else's lease expired; taking it over needs a confirmation.
    #[error("{frame} was locked by {} on {}; the lease expired at {} and can be taken over", .lease.user, .lease.host, .lease.expires_text())]
    LeaseExpired {
        /// Frame name.
        frame: String,
        /// Their expired lease.
        lease: Lease,
    },
    /// Lease file trouble.
    #[error(transparent)]
    Lease(#[from] LeaseError),
    /// Reading the label or keeping its version failed.
    #[error("cannot read or keep label {path}: {source}")]
    Label {
        /// The file.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// No frame with that name.
    #[error("no frame named {0}")]
    NoSuchFrame(String),
    /// The review folder leads out of the dataset (see [`FrameEntry::check_review_dir`]).
    #[error("refusing to write review records: {0}")]
    UnsafeReviewDir(std::io::Error),
    /// Verifying vouches for the frame, which cannot even be decoded.
    #[error("{frame} cannot be verified: {reason}")]
    Unreadable {
        /// Frame name.
        frame: String,
        /// Why decoding failed (names the file).
        reason: String,
    },
}

/// The per-frame alignment corrections saved in the review records, in frame order (identity
/// where a frame has none or its record cannot be read): what `register-dataset` and the GUI's
/// dataset registration apply.
pub fn saved_nudges(dataset: &Dataset) -> Vec<crate::align::Nudge> {
    dataset
        .frames()
        .par_iter()
        .map(|f| load(f).ok().and_then(|r| r.alignment).filter(crate::align::Nudge::is_valid).unwrap_or_default())
        .collect()
}

/// Reads a frame's review record (a fresh one when it has no sidecar yet).
pub fn load(entry: &FrameEntry) -> Result<ReviewRecord, SidecarError> {
    Ok(workflow::read_sidecar(&entry.sidecar_path())?
        .unwrap_or_else(|| ReviewRecord::new(&entry.name, &entry.split, entry.labelled)))
}

/// A workflow action request.
#[derive(Clone, Debug)]
pub struct ActionRequest<'a> {
    /// What.
    pub action: Action,
    /// Who.
    pub user: &'a str,
    /// In which role.
    pub role: Role,
    /// Free text for the history.
    pub note: &'a str,
    /// Issues to add with the action (a reject brings at least one).
    pub issues: Vec<(IssueKind, IssueRegion, Option<u8>, String)>,
    /// Replace someone else's expired lease (the user confirmed).
    pub take_over_expired: bool,
}

/// Applies an action to frame `index`: takes the frame's lease (refused when someone else holds a
/// live one), reads the sidecar, checks and applies the transition bound to the label's current
/// hash, keeps a copy of the label at submits and verifies, writes the sidecar atomically. `start`
/// keeps the lease (the frame is now being worked on) for as long as this process runs; other
/// actions release it.
pub fn act(dataset: &Dataset, index: usize, request: ActionRequest<'_>) -> Result<FrameState, ReviewError> {
    let entry = dataset.frame(index).map_err(|_| ReviewError::NoSuchFrame(index.to_string()))?;
    entry.check_review_dir().map_err(ReviewError::UnsafeReviewDir)?;
    let lease_file = entry.lease_path();
    match lease::acquire(&lease_file, request.user)? {
        Acquire::Acquired => {}
        Acquire::Held(lease) => return Err(ReviewError::Locked { frame: entry.name.clone(), lease }),
        Acquire::Expired(lease) if !request.take_over_expired => {
            return Err(ReviewError::LeaseExpired { frame: entry.name.clone(), lease });
        }
        Acquire::Expired(_) => {
            if let Acquire::Held(lease) | Acquire::Expired(lease) = lease::take_over(&lease_file, request.user)? {
                return Err(ReviewError::Locked { frame: entry.name.clone(), lease });
            }
        }
    }
    let result = act_holding_lease(dataset, index, entry, &request);
    if request.action != Action::Start || result.is_err() {
        let _ = lease::release(&lease_file, request.user);
    }
    result
}

fn act_holding_lease(
    dataset: &Dataset,
    index: usize,
    entry: &FrameEntry,
    request: &ActionRequest<'_>,
) -> Result<FrameState, ReviewError> {
    let mut review = load(entry)?;
    if request.action == Action::Verify
        && let Err(e) = dataset.load_frame(index)
    {
        return Err(ReviewError::Unreadable { frame: entry.name.clone(), reason: e.to_string() });
    }
    let hash = workflow::label_hash(&entry.label_path())
        .map_err(|source| ReviewError::Label { path: entry.label_path(), source })?;
    let next = review
        .apply(
            request.action,
            request.user,
            request.role,
            request.note,
            hash.clone(),
            request.issues.clone(),
            dataset.config().allow_self_verify,
        )
        .map_err(|source| ReviewError::Refused { frame: entry.name.clone(), source })?;
    if matches!(request.action, Action::Submit | Action::Resubmit | Action::Verify)
        && let Some(hash) = &hash
    {
        keep_version(entry, hash)?;
    }
    workflow::write_sidecar(&entry.sidecar_path(), &review)?;
    Ok(next)
}

fn keep_version(entry: &FrameEntry, hash: &str) -> Result<(), ReviewError> {
    let target = entry.version_path(hash);
    if target.exists() {
        return Ok(());
    }
    let err = |source| ReviewError::Label { path: entry.label_path(), source };
    let bytes =
        crate::base::files::read_bounded(&entry.label_path(), crate::base::files::MAX_IMAGE_FILE).map_err(err)?;
    crate::base::raster::write_file_atomic(&target, &bytes).map_err(err)
}

/// Records a label save by `user` in the frame's history (and makes the sidecar if needed).
/// `was_labelled` says whether a label file existed before this save: a frame someone just started
/// labelling is `in_progress`, not "labelled elsewhere, waiting for verification".
///
/// `from_model` names the model whose prediction was accepted into these labels: an unlabelled frame
/// then becomes `prelabeled` (recorded as a `prelabel` action) rather than `in_progress`.
pub fn record_save(
    entry: &FrameEntry,
    was_labelled: bool,
    user: &str,
    role: Role,
    from_model: Option<&str>,
) -> Result<(), ReviewError> {
    entry.check_review_dir().map_err(ReviewError::UnsafeReviewDir)?;
    let mut review = match workflow::read_sidecar(&entry.sidecar_path())? {
        Some(r) => r,
        None => ReviewRecord::new(&entry.name, &entry.split, was_labelled),
    };
    let hash = workflow::label_hash(&entry.label_path())
        .map_err(|source| ReviewError::Label { path: entry.label_path(), source })?;
    if review.state == FrameState::Unlabeled
        && let Some(model) = from_model
        && role == Role::Annotator
    {
        let note = format!("accepted the prediction of {model}");
        if review.apply(workflow::Action::Prelabel, user, role, &note, hash.clone(), Vec::new(), false).is_ok() {
            workflow::write_sidecar(&entry.sidecar_path(), &review)?;
            return Ok(());
        }
    }
    if review.state == FrameState::Unlabeled {
        review.state = FrameState::InProgress;
    }
    review.record_save(user, role, hash);
    workflow::write_sidecar(&entry.sidecar_path(), &review)?;
    Ok(())
}

/// Records an import of the frame's labels from another tool by `user` (see
/// [`ReviewRecord::record_import`]); the label file must already be written.
pub fn record_import(
    entry: &FrameEntry,
    was_labelled: bool,
    user: &str,
    role: Role,
    note: &str,
) -> Result<(), ReviewError> {
    entry.check_review_dir().map_err(ReviewError::UnsafeReviewDir)?;
    let mut review = match workflow::read_sidecar(&entry.sidecar_path())? {
        Some(r) => r,
        None => ReviewRecord::new(&entry.name, &entry.split, was_labelled),
    };
    let hash = workflow::label_hash(&entry.label_path())
        .map_err(|source| ReviewError::Label { path: entry.label_path(), source })?;
    review.record_import(user, role, note, hash);
    workflow::write_sidecar(&entry.sidecar_path(), &review)?;
    Ok(())
}

/// Updates a frame's review record with `change` (issue edits by the person holding the frame).
pub fn update(dataset: &Dataset, index: usize, change: impl FnOnce(&mut ReviewRecord)) -> Result<(), ReviewError> {
    let entry = dataset.frame(index).map_err(|_| ReviewError::NoSuchFrame(index.to_string()))?;
    entry.check_review_dir().map_err(ReviewError::UnsafeReviewDir)?;
    let mut review = load(entry)?;
    change(&mut review);
    workflow::write_sidecar(&entry.sidecar_path(), &review)?;
    Ok(())
}

/// Records `user`'s registration correction for frame `index` (`None` clears it); refused unless
/// `role` is the verifier's.
pub fn record_alignment(
    dataset: &Dataset,
    index: usize,
    user: &str,
    role: Role,
    nudge: Option<crate::align::Nudge>,
) -> Result<(), ReviewError> {
    let entry = dataset.frame(index).map_err(|_| ReviewError::NoSuchFrame(index.to_string()))?;
    entry.check_review_dir().map_err(ReviewError::UnsafeReviewDir)?;
    let mut review = load(entry)?;
    review
        .record_alignment(user, role, nudge)
        .map_err(|source| ReviewError::Refused { frame: entry.name.clone(), source })?;
    workflow::write_sidecar(&entry.sidecar_path(), &review)?;
    Ok(())
}

/// Finds a frame by `name` or `split/name`.
pub fn find_frame(dataset: &Dataset, spec: &str) -> Option<usize> {
    match spec.split_once('/') {
        Some((split, name)) => dataset.frames().iter().position(|f| f.split == split && f.name == name),
        None => dataset.find(spec),
    }
}

/// The next frame for `user` in `role`, or `None` when the queue is empty.
///
/// Annotators: frames they labelled that are `needs_relabel` first, then `prelabeled` and
/// `unlabeled` frames nobody holds. Verifiers: `relabeled` frames they rejected first, then
/// `submitted` frames, oldest first. Frames leased by someone else are skipped. With `uncertainty`
/// (a model's per-frame uncertainty, 0..=1, by dataset index), each tier takes the least certain
/// frames first, unscored ones after them.
pub fn next_task(
    dataset: &Dataset,
    statuses: &[FrameStatus],
    user: &str,
    role: Role,
    after: Option<usize>,
    uncertainty: &[Option<f64>],
) -> Option<usize> {
    let free = |i: usize| {
        lease::holder(&dataset.frames()[i].lease_path())
            .ok()
            .flatten()
            .is_none_or(|l| l.user == user || l.is_expired() || l.is_stale())
    };
    let order = |i: usize| (i + after.map_or(0, |a| dataset.frames().len() - a - 1)) % dataset.frames().len().max(1);
    let priority = |i: usize| match uncertainty.get(i).copied().flatten() {
        Some(u) => -((u.clamp(0.0, 1.0) * 1e9).round() as i64),
        None if uncertainty.is_empty() => 0,
        None => 1,
    };
    let mut candidates: Vec<(u8, i64, String, usize, usize)> = statuses
        .iter()
        .enumerate()
        .filter(|(_, s)| s.damaged.is_none())
        .filter_map(|(i, s)| {
            let tier = match (role, s.state.state) {
                (Role::Annotator, FrameState::NeedsRelabel) if s.labelled_by.as_deref() == Some(user) => 0,
                (Role::Annotator, FrameState::NeedsRelabel) if s.labelled_by.is_none() => 1,
                (Role::Annotator, FrameState::Prelabeled | FrameState::Unlabeled) => 2,
                (Role::Annotator, FrameState::InProgress) if s.labelled_by.as_deref().is_none_or(|u| u == user) => 3,
                (Role::Verifier, FrameState::Relabeled) if s.rejected_by.iter().any(|u| u == user) => 0,
                (Role::Verifier, FrameState::Relabeled) => 1,
                (Role::Verifier, FrameState::Submitted) => 2,
                _ => return None,
            };
            // Verifiers take the oldest first; annotators go in list order after the current frame.
            let age = if role == Role::Verifier { s.since.clone().unwrap_or_default() } else { String::new() };
            Some((tier, priority(i), age, order(i), i))
        })
        .collect();
    candidates.sort();
    candidates.into_iter().map(|c| c.4).find(|&i| Some(i) != after && free(i))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::synth::{SynthOptions, generate};
    use crate::workflow::EffectiveState;

    fn ds() -> (tempfile::TempDir, Dataset) {
        let dir = tempfile::tempdir().unwrap();
        generate(dir.path(), &SynthOptions { frames: 4, width: 48, height: 32, seed: 2 }).unwrap();
        // Two frames without labels, so both annotator tiers exist.
        let d = Dataset::open(dir.path()).unwrap();
        std::fs::remove_file(d.frames()[2].label_path()).unwrap();
        std::fs::remove_file(d.frames()[3].label_path()).unwrap();
        let d = Dataset::open(dir.path()).unwrap();
        (dir, d)
    }

    fn req<'a>(action: Action, user: &'a str, role: Role) -> ActionRequest<'a> {
        ActionRequest { action, user, role, note: "", issues: Vec::new(), take_over_expired: false }
    }

    #[test]
    fn actions_persist_and_queues_follow_the_rules() {
        let (_dir, d) = ds();
        assert_eq!(status(&d.frames()[0]).state.state, FrameState::Submitted, "existing labels wait for a verifier");
        assert_eq!(status(&d.frames()[2]).state.state, FrameState::Unlabeled);
        // Annotator submits frame 2 after painting it.
        crate::base::raster::save_labels(&d.frames()[2].label_path(), &crate::base::raster::Plane::filled(48, 32, 1))
            .unwrap();
        act(&d, 2, req(Action::Submit, "ann", Role::Annotator)).unwrap();
        let issue = (IssueKind::WrongClass, IssueRegion::Point { x: 1.0, y: 1.0 }, None, "not a drill".to_owned());
        act(&d, 2, ActionRequest { issues: vec![issue], ..req(Action::Reject, "ver", Role::Verifier) }).unwrap();
        let statuses = all_status(&d);
        assert_eq!(statuses[2].state.state, FrameState::NeedsRelabel);
        assert_eq!(next_task(&d, &statuses, "ann", Role::Annotator, None, &[]), Some(2), "own rejected frame first");
        assert_eq!(next_task(&d, &statuses, "other", Role::Annotator, None, &[]), Some(3), "unlabeled for others");
        act(&d, 2, req(Action::Resubmit, "ann", Role::Annotator)).unwrap();
        let statuses = all_status(&d);
        assert_eq!(next_task(&d, &statuses, "ver", Role::Verifier, None, &[]), Some(2), "the frame I rejected first");
        assert_eq!(next_task(&d, &statuses, "ver2", Role::Verifier, None, &[]), Some(2), "relabeled before submitted");
        act(&d, 2, req(Action::Verify, "ver", Role::Verifier)).unwrap();
        let statuses = all_status(&d);
        assert_eq!(next_task(&d, &statuses, "ver", Role::Verifier, None, &[]), Some(0), "then submitted frames");
        // Changing the label after verification makes it count as submitted again.
        crate::base::raster::save_labels(&d.frames()[2].label_path(), &crate::base::raster::Plane::filled(48, 32, 2))
            .unwrap();
        let s = status(&d.frames()[2]);
        assert_eq!(s.state, EffectiveState { state: FrameState::Submitted, changed_after_verification: true });
        let dash = dashboard(&d);
        assert_eq!(dash.states["submitted"], 3);
        assert_eq!(dash.states["unlabeled"], 1);
        assert_eq!(dash.per_annotator["ann"], 1);
        assert_eq!(dash.per_verifier["ver"], VerifierCounts { verified: 1, rejected: 1 });
        assert!((dash.rejection_rate - 0.5).abs() < 1e-9);
        assert_eq!(dash.changed_after_verification, 1);
        // The label at submit and at verify was kept.
        let versions = std::fs::read_dir(d.frames()[2].version_path("x").parent().unwrap()).unwrap().count();
        assert_eq!(versions, 1, "same hash at submit, resubmit and verify");
    }

    #[test]
    fn a_model_uncertainty_puts_the_least_certain_frame_of_a_tier_first() {
        let (_dir, d) = ds();
        let statuses = all_status(&d);
        assert_eq!(next_task(&d, &statuses, "ver", Role::Verifier, None, &[]), Some(0));
        let scores = [Some(0.1), Some(0.9), Some(1.0), None];
        assert_eq!(
            next_task(&d, &statuses, "ver", Role::Verifier, None, &scores),
            Some(1),
            "less certain of the submitted"
        );
        // Tiers stay first: the unlabeled frames 2 and 3 only for annotators, scored before unscored.
        assert_eq!(next_task(&d, &statuses, "ann", Role::Annotator, None, &[None, None, None, Some(0.2)]), Some(3));
    }

    #[test]
    fn a_held_lease_refuses_other_users_and_start_keeps_it() {
        let (_dir, d) = ds();
        act(&d, 3, req(Action::Start, "ann", Role::Annotator)).unwrap();
        let err = act(&d, 3, req(Action::Submit, "bob", Role::Annotator)).unwrap_err().to_string();
        assert!(err.contains("locked by ann"), "{err}");
        act(&d, 3, req(Action::Submit, "ann", Role::Annotator)).unwrap();
        assert!(!d.frames()[3].lease_path().exists(), "released after submit");
    }

    #[test]
    fn first_save_of_an_unlabelled_frame_is_in_progress() {
        let (_dir, d) = ds();
        let entry = &d.frames()[3];
        crate::base::raster::save_labels(&entry.label_path(), &crate::base::raster::Plane::filled(48, 32, 1)).unwrap();
        record_save(entry, false, "ann", Role::Annotator, None).unwrap();
        let r = load(entry).unwrap();
        assert_eq!(r.state, FrameState::InProgress);
        assert_eq!(r.history.len(), 1);
        assert_eq!(r.history[0].action, Action::Save);
        assert!(r.history[0].label_hash.is_some());
    }

    #[test]
    fn a_frame_that_cannot_be_decoded_cannot_be_verified_or_exported() {
        let (dir, d) = ds();
        let rgb = d.frames()[0].rgb().unwrap();
        let bytes = std::fs::read(&rgb).unwrap();
        std::fs::write(&rgb, &bytes[..bytes.len() / 2]).unwrap();
        let err = act(&d, 0, req(Action::Verify, "ver", Role::Verifier)).unwrap_err().to_string();
        assert!(
            err.contains("cannot be verified") && err.contains(rgb.file_name().unwrap().to_str().unwrap()),
            "{err}"
        );
        assert!(!d.frames()[0].sidecar_path().exists(), "nothing recorded");
        // Frame 1 is fine and verifies; an export of the submitted frames (frame 0) refuses.
        act(&d, 1, req(Action::Verify, "ver", Role::Verifier)).unwrap();
        let statuses = all_status(&d);
        let out = dir.path().join("export");
        let err = crate::workflow::export::export(
            &d,
            &statuses,
            &crate::workflow::export::Selection::state(FrameState::Submitted),
            &out,
        )
        .unwrap_err();
        assert!(err.to_string().contains("cannot be read"), "{err}");
        assert!(!out.exists(), "nothing copied");
        crate::workflow::export::export(
            &d,
            &statuses,
            &crate::workflow::export::Selection::state(FrameState::Verified),
            &out,
        )
        .unwrap();
    }

    #[test]
    fn damaged_sidecar_affects_only_its_frame() {
        let (_dir, d) = ds();
        let p = d.frames()[1].sidecar_path();
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, "{ broken").unwrap();
        let dash = dashboard(&d);
        assert_eq!(dash.damaged.len(), 1);
        assert!(dash.damaged[0].contains("damaged review sidecar"));
        assert_eq!(dash.states.values().sum::<usize>(), 3);
        assert!(matches!(act(&d, 1, req(Action::Verify, "v", Role::Verifier)), Err(ReviewError::Sidecar(_))));
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "{ broken", "never overwritten");
    }
}
