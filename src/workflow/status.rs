//! Every frame's workflow status and the progress dashboard, from the sidecars — or, for
//! sidecars and labels unchanged since the last look, from the per-user index
//! ([`crate::dataset::index`]), so 100,000 frames report without reading 100,000 files.

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::dataset::index::Session;
use crate::dataset::{Dataset, FrameEntry};
use crate::workflow::ops::load;
use crate::workflow::{self, Action, EffectiveState, FrameState, ReviewRecord};

/// A frame's workflow status as shown in the list and queues.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameStatus {
    /// Effective state (a changed verified label counts as submitted).
    pub state: EffectiveState,
    /// Number of open issues.
    pub open_issues: usize,
    /// Who last submitted.
    pub labelled_by: Option<String>,
    /// Who rejected it.
    pub rejected_by: Vec<String>,
    /// When it entered its state.
    pub since: Option<String>,
    /// Why the sidecar could not be read, when it is damaged.
    pub damaged: Option<String>,
}

/// What the status and the dashboard need of a review record: small enough to keep in the index
/// for every sidecar.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct ReviewDigest {
    state: FrameState,
    /// The label hash of the last verify.
    verified_hash: Option<String>,
    open_issues: usize,
    labelled_by: Option<String>,
    rejected_by: Vec<String>,
    since: Option<String>,
    /// Per user: verify actions, reject and reopen actions.
    verifiers: Vec<(String, usize, usize)>,
}

impl ReviewDigest {
    fn of(review: &ReviewRecord) -> Self {
        let mut verifiers: BTreeMap<&str, (usize, usize)> = BTreeMap::new();
        for h in &review.history {
            match h.action {
                Action::Verify => verifiers.entry(&h.user).or_default().0 += 1,
                Action::Reject | Action::Reopen => verifiers.entry(&h.user).or_default().1 += 1,
                _ => {}
            }
        }
        Self {
            state: review.state,
            verified_hash: review
                .history
                .iter()
                .rev()
                .find(|h| h.action == Action::Verify)
                .and_then(|h| h.label_hash.clone()),
            open_issues: review.open_issues().count(),
            labelled_by: review.labelled_by().map(str::to_owned),
            rejected_by: review.rejected_by().into_iter().map(str::to_owned).collect(),
            since: review.state_since().map(str::to_owned),
            verifiers: verifiers.into_iter().map(|(u, (v, r))| (u.to_owned(), v, r)).collect(),
        }
    }

    /// The status with the label's current hash (asked for only when verified: the one state a
    /// changed label changes). Same rule as [`ReviewRecord::effective_state`].
    fn status(&self, current_hash: impl FnOnce() -> Option<String>) -> FrameStatus {
        let changed = self.state == FrameState::Verified && self.verified_hash != current_hash();
        let state = if changed {
            EffectiveState { state: FrameState::Submitted, changed_after_verification: true }
        } else {
            EffectiveState { state: self.state, changed_after_verification: false }
        };
        FrameStatus {
            state,
            open_issues: self.open_issues,
            labelled_by: self.labelled_by.clone(),
            rejected_by: self.rejected_by.clone(),
            since: self.since.clone(),
            damaged: None,
        }
    }
}

fn damaged(why: String) -> FrameStatus {
    FrameStatus {
        state: EffectiveState { state: FrameState::Unlabeled, changed_after_verification: false },
        open_issues: 0,
        labelled_by: None,
        rejected_by: Vec::new(),
        since: None,
        damaged: Some(why),
    }
}

/// Status of one frame: reads its sidecar and, when verified, hashes its label.
pub fn status(entry: &FrameEntry) -> FrameStatus {
    match load(entry) {
        Ok(review) => ReviewDigest::of(&review).status(|| workflow::label_hash(&entry.label_path()).ok().flatten()),
        Err(e) => damaged(e.to_string()),
    }
}

/// Every frame's digest (or why its sidecar cannot be read), in parallel: sidecars the review
/// folder's listing does not have are not opened, unchanged ones come from the index.
fn digests(dataset: &Dataset, index: Option<&Session>) -> Vec<Result<ReviewDigest, String>> {
    // Per split: the sidecar names present, when the index listed the review folder.
    let mut present: BTreeMap<PathBuf, Option<HashSet<String>>> = BTreeMap::new();
    if let Some(session) = index {
        for split in dataset.frames().iter().map(FrameEntry::split_dir) {
            present.entry(split).or_insert_with_key(|split| {
                match session.list(&split.join(crate::dataset::store::REVIEW_DIR)) {
                    Ok(Some(names)) => Some(names.into_iter().collect()),
                    Ok(None) => Some(HashSet::new()),
                    Err(_) => None,
                }
            });
        }
    }
    dataset
        .frames()
        .par_iter()
        .map(|entry| {
            let sidecar = entry.sidecar_path();
            let fresh = || ReviewDigest::of(&ReviewRecord::new(&entry.name, &entry.split, entry.labelled));
            let listed = present.get(&entry.split_dir()).and_then(Option::as_ref);
            let file_name = sidecar.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            if listed.is_some_and(|names| !names.contains(&file_name)) {
                return Ok(fresh());
            }
            let Some(session) = index else {
                return load(entry).map(|r| ReviewDigest::of(&r)).map_err(|e| e.to_string());
            };
            let read = |path: &Path| -> Result<Option<Vec<u8>>, workflow::SidecarError> {
                Ok(workflow::read_sidecar(path)?.and_then(|r| postcard::to_stdvec(&ReviewDigest::of(&r)).ok()))
            };
            match session.summary(&sidecar, read) {
                Ok(Some(bytes)) => match postcard::from_bytes(&bytes) {
                    Ok(digest) => Ok(digest),
                    Err(_) => load(entry).map(|r| ReviewDigest::of(&r)).map_err(|e| e.to_string()),
                },
                Ok(None) => Ok(fresh()),
                Err(e) => Err(e.to_string()),
            }
        })
        .collect()
}

/// The label's hash, from the index when the file's length and mtime are unchanged.
fn label_hash(index: Option<&Session>, path: &Path) -> Option<String> {
    match index {
        None => workflow::label_hash(path).ok().flatten(),
        Some(session) => {
            let hash = session.sha256(path, workflow::record::label_digest).ok().flatten()?;
            Some(workflow::record::hex(&hash))
        }
    }
}

fn statuses(dataset: &Dataset, index: Option<&Session>, digests: &[Result<ReviewDigest, String>]) -> Vec<FrameStatus> {
    digests
        .par_iter()
        .zip(dataset.frames())
        .map(|(digest, entry)| match digest {
            Ok(d) => d.status(|| label_hash(index, &entry.label_path())),
            Err(why) => damaged(why.clone()),
        })
        .collect()
}

/// Status of every frame, in parallel, through the dataset's index.
pub fn all_status(dataset: &Dataset) -> Vec<FrameStatus> {
    all_status_indexed(dataset, dataset.index_session().as_ref())
}

/// [`all_status`] with an index session (`None` reads every sidecar and verified label).
pub fn all_status_indexed(dataset: &Dataset, index: Option<&Session>) -> Vec<FrameStatus> {
    statuses(dataset, index, &digests(dataset, index))
}

/// Progress counts for the dashboard and `rgbt-label status`.
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct Dashboard {
    /// Frames per effective state (every state listed, zero included).
    pub states: BTreeMap<String, usize>,
    /// Frames last submitted by each annotator.
    pub per_annotator: BTreeMap<String, usize>,
    /// Verify and reject actions per verifier.
    pub per_verifier: BTreeMap<String, VerifierCounts>,
    /// Rejections / (verifications + rejections), over all history.
    pub rejection_rate: f64,
    /// Open issues over all frames.
    pub open_issues: usize,
    /// Frames whose label changed after verification.
    pub changed_after_verification: usize,
    /// Frames whose sidecar is damaged, with the reason.
    pub damaged: Vec<String>,
}

/// One verifier's work.
#[derive(Clone, Debug, Default, Serialize, PartialEq, Eq)]
pub struct VerifierCounts {
    /// Verify actions.
    pub verified: usize,
    /// Reject and reopen actions.
    pub rejected: usize,
}

/// Builds the dashboard from every sidecar (in parallel, through the dataset's index).
pub fn dashboard(dataset: &Dataset) -> Dashboard {
    dashboard_indexed(dataset, dataset.index_session().as_ref())
}

/// [`dashboard`] with an index session (`None` reads every sidecar and verified label).
pub fn dashboard_indexed(dataset: &Dataset, index: Option<&Session>) -> Dashboard {
    let digests = digests(dataset, index);
    let statuses = statuses(dataset, index, &digests);
    let mut d = Dashboard::default();
    for s in FrameState::ALL {
        d.states.insert(s.name().to_owned(), 0);
    }
    let (mut verifies, mut rejects) = (0usize, 0usize);
    for (status, digest) in statuses.into_iter().zip(&digests) {
        if let Some(why) = status.damaged {
            d.damaged.push(why);
            continue;
        }
        *d.states.entry(status.state.state.name().to_owned()).or_default() += 1;
        d.open_issues += status.open_issues;
        d.changed_after_verification += status.state.changed_after_verification as usize;
        if let Some(u) = status.labelled_by {
            *d.per_annotator.entry(u).or_default() += 1;
        }
        for (user, verified, rejected) in digest.iter().flat_map(|d| &d.verifiers) {
            verifies += verified;
            rejects += rejected;
            let counts = d.per_verifier.entry(user.clone()).or_default();
            counts.verified += verified;
            counts.rejected += rejected;
        }
    }
    d.rejection_rate = if verifies + rejects == 0 { 0.0 } else { rejects as f64 / (verifies + rejects) as f64 };
    d
}
