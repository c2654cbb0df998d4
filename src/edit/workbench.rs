//! The editing loop without any GUI: an open dataset, the frame being edited, navigation that never
//! silently discards edits (autosave, or edits kept in memory when a save fails), and saving labels
//! and scribbles with their review record.
//!
//! The egui app and the tests drive this type; it is where "never lose work" is enforced.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::session::{CACHE_FRAMES, FrameSession, PREFETCH_RADIUS};
use crate::base::raster::Labels;
use crate::dataset::cache::FrameCache;
use crate::dataset::{Dataset, DatasetError};
use crate::workflow::{Action, Role};

/// What happened when leaving a frame with unsaved changes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LeaveOutcome {
    /// Nothing to save.
    Clean,
    /// Saved to this file.
    Saved(PathBuf),
    /// Saving failed; the edits are kept in memory (see [`Workbench::unsaved_frames`]).
    KeptInMemory(String),
    /// The labels were saved but the review history could not be updated (damaged sidecar).
    SavedWithoutHistory(String),
}

/// What a save wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SaveOutcome {
    /// No file: no label pixel and no scribble differed from what is on disk.
    Nothing,
    /// The label file (and the scribbles, if they changed too).
    Labels(PathBuf),
    /// Only the scribble file: the labels were unchanged.
    Scribbles(PathBuf),
}

impl SaveOutcome {
    /// The file written first (labels before scribbles), if any.
    pub fn path(&self) -> Option<&Path> {
        match self {
            Self::Nothing => None,
            Self::Labels(p) | Self::Scribbles(p) => Some(p),
        }
    }
}

/// Errors of the workbench.
#[derive(Debug, thiserror::Error)]
pub enum WorkbenchError {
    /// Dataset-level failure.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The current frame has unsaved changes and autosave is off: the caller must choose.
    #[error("frame {0} has unsaved changes")]
    Unsaved(String),
    /// No frame is open.
    #[error("no frame is open")]
    NoFrame,
    /// Labels were saved, but recording the save in the review sidecar failed.
    #[error("labels saved, but the review history was not updated: {0}")]
    History(String),
    /// The training scribbles could not be saved (the labels, if changed, were).
    #[error("scribbles not saved: {0}")]
    Scribbles(String),
    /// The frame's images could not be read again.
    #[error("cannot reload the frame's images: {0}")]
    Reload(String),
}

/// An open dataset with the frame being edited.
pub struct Workbench {
    dataset: Dataset,
    cache: FrameCache,
    current: Option<FrameSession>,
    current_error: Option<(usize, String)>,
    parked: BTreeMap<usize, FrameSession>,
    /// Save automatically when leaving a frame with unsaved changes.
    pub autosave: bool,
    /// Who is editing; when set, every label save is recorded in the frame's review history.
    pub user: Option<(String, Role)>,
    scribble_warning: Option<String>,
}

impl Workbench {
    /// Opens a dataset (listing only).
    pub fn open(path: &Path) -> Result<Self, DatasetError> {
        let dataset = Dataset::open(path)?;
        let cache = FrameCache::new(&dataset, CACHE_FRAMES);
        Ok(Self {
            dataset,
            cache,
            current: None,
            current_error: None,
            parked: BTreeMap::new(),
            autosave: true,
            user: None,
            scribble_warning: None,
        })
    }

    /// The dataset.
    pub fn dataset(&self) -> &Dataset {
        &self.dataset
    }

    /// Another frame's decoded images when the cache already holds them (never decodes: for
    /// background work on the next frames, such as segmentation embeddings).
    pub fn cached_frame(&self, index: usize) -> Option<std::sync::Arc<crate::dataset::FrameData>> {
        if !self.cache.contains(index) {
            return None;
        }
        self.cache.get(&self.dataset, index).ok()
    }

    /// The frame being edited, if it loaded.
    pub fn current(&self) -> Option<&FrameSession> {
        self.current.as_ref()
    }

    /// The frame being edited, mutable.
    pub fn current_mut(&mut self) -> Option<&mut FrameSession> {
        self.current.as_mut()
    }

    /// Index of the selected frame, even when it failed to load.
    pub fn current_index(&self) -> Option<usize> {
        self.current.as_ref().map(|s| s.index).or(self.current_error.as_ref().map(|(i, _)| *i))
    }

    /// Why the selected frame could not be loaded.
    pub fn current_error(&self) -> Option<&str> {
        self.current_error.as_ref().map(|(_, e)| e.as_str())
    }

    /// Frames other than the current one whose edits are only in memory (a save failed).
    pub fn unsaved_frames(&self) -> impl Iterator<Item = usize> + '_ {
        self.parked.keys().copied()
    }

    /// True when frame `index` has edits not on disk.
    pub fn is_frame_dirty(&self, index: usize) -> bool {
        self.parked.contains_key(&index) || self.current.as_ref().is_some_and(|s| s.index == index && s.is_dirty())
    }

    /// True when any frame has edits not on disk.
    pub fn has_unsaved(&self) -> bool {
        !self.parked.is_empty() || self.current.as_ref().is_some_and(FrameSession::is_dirty)
    }

    /// Whether the current frame must be saved before `action` is recorded, so that the recorded
    /// label hash is that of what the person sees: it has unsaved edits, or it has no label file
    /// yet and is being submitted (what is shown, all background, is what gets submitted).
    pub fn needs_save_before(&self, action: Action) -> bool {
        let Some(s) = self.current.as_ref() else { return false };
        let no_file = self.dataset.frames().get(s.index).is_some_and(|e| !e.label_path().exists());
        s.is_dirty() || (no_file && matches!(action, Action::Submit | Action::Resubmit))
    }

    /// Writes labels of frame `index`, drops its cached decode, and records the save in the review
    /// history when a user is set. A history failure does not undo the save; it is reported.
    fn write_labels(
        &mut self,
        index: usize,
        labels: &Labels,
        from_model: Option<&str>,
    ) -> Result<PathBuf, WorkbenchError> {
        let was_labelled = self.dataset.frame(index)?.labelled;
        let path = self.dataset.save_labels(index, labels)?;
        self.cache.invalidate(index);
        if let (Some((user, role)), Ok(entry)) = (&self.user, self.dataset.frame(index)) {
            crate::workflow::ops::record_save(entry, was_labelled, user, *role, from_model)
                .map_err(|e| WorkbenchError::History(e.to_string()))?;
        }
        Ok(path)
    }

    /// Whether `labels` differ from what frame `index` has on disk: its label file, or all
    /// background where it has none. A file that cannot be read counts as different, so the save
    /// replaces it.
    fn labels_differ_from_disk(&self, index: usize, labels: &Labels) -> bool {
        let Ok(entry) = self.dataset.frame(index) else { return true };
        if !entry.label_path().exists() {
            return labels.pixels().iter().any(|&id| id != 0);
        }
        match crate::base::raster::read_labels(&entry.label_path(), u8::MAX) {
            Ok(on_disk) => {
                on_disk.width() != labels.width()
                    || on_disk.height() != labels.height()
                    || on_disk.pixels() != labels.pixels()
            }
            Err(_) => true,
        }
    }

    /// Writes what changed in `s` (labels and/or scribbles) and marks it saved. Labels are written
    /// only when a pixel differs from the file (an undone stroke, a stroke painted back, or an
    /// accepted prediction equal to the labels write nothing and record nothing: scribbles are not
    /// labels). `write_missing_labels` writes them also when the frame has no label file yet (a
    /// submit of an untouched unlabelled frame: what is shown, all background, is what gets
    /// submitted). On a label write failure nothing is marked saved; on a history failure the labels
    /// count as saved.
    fn persist(&mut self, s: &mut FrameSession, write_missing_labels: bool) -> Result<SaveOutcome, WorkbenchError> {
        s.end_stroke();
        let mut outcome = SaveOutcome::Nothing;
        let mut history_error = None;
        let no_file = self.dataset.frames().get(s.index).is_some_and(|e| !e.label_path().exists());
        let write =
            (write_missing_labels && no_file) || (s.labels_dirty() && self.labels_differ_from_disk(s.index, &s.labels));
        if write {
            match self.write_labels(s.index, &s.labels, s.accepted_from.as_deref()) {
                Ok(path) => outcome = SaveOutcome::Labels(path),
                Err(WorkbenchError::History(e)) => {
                    outcome = SaveOutcome::Labels(self.dataset.frames()[s.index].label_path());
                    history_error = Some(e);
                }
                Err(e) => return Err(e),
            }
        }
        if write || s.labels_dirty() {
            s.history.mark_saved();
            s.accepted_from = None;
        }
        if s.scribbles_dirty() {
            let path = self.dataset.frame(s.index)?.scribble_path();
            if self.dataset.is_read_only() {
                return Err(WorkbenchError::Scribbles(format!("the dataset is read-only ({})", path.display())));
            }
            crate::predict::forest::save_scribbles(&path, &s.scribbles)
                .map_err(|e| WorkbenchError::Scribbles(e.to_string()))?;
            s.scribble_history.mark_saved();
            if outcome == SaveOutcome::Nothing {
                outcome = SaveOutcome::Scribbles(path);
            }
        }
        match history_error {
            Some(e) => Err(WorkbenchError::History(e)),
            None => Ok(outcome),
        }
    }

    /// Saves the current frame (Ctrl+S): what differs from the files, nothing else.
    pub fn save_current(&mut self) -> Result<SaveOutcome, WorkbenchError> {
        self.save_current_with(false)
    }

    /// Saves the current frame before `action` is recorded (see [`Workbench::needs_save_before`]):
    /// a submit of a frame with no label file writes the all-background labels it shows.
    pub fn save_before(&mut self, action: Action) -> Result<SaveOutcome, WorkbenchError> {
        self.save_current_with(matches!(action, Action::Submit | Action::Resubmit))
    }

    fn save_current_with(&mut self, write_missing_labels: bool) -> Result<SaveOutcome, WorkbenchError> {
        let mut session = self.current.take().ok_or(WorkbenchError::NoFrame)?;
        let result = self.persist(&mut session, write_missing_labels);
        self.current = Some(session);
        result
    }

    /// Saves every frame with unsaved edits; returns the errors of those that failed.
    pub fn save_all(&mut self) -> Vec<String> {
        let mut errors = Vec::new();
        if self.current.as_ref().is_some_and(FrameSession::is_dirty)
            && let Err(e) = self.save_current()
        {
            errors.push(e.to_string());
        }
        let parked: Vec<usize> = self.parked.keys().copied().collect();
        for index in parked {
            let Some(mut s) = self.parked.remove(&index) else { continue };
            match self.persist(&mut s, false) {
                Ok(_) => {}
                Err(e @ WorkbenchError::History(_)) => errors.push(e.to_string()),
                Err(e) => {
                    errors.push(e.to_string());
                    self.parked.insert(index, s);
                }
            }
        }
        errors
    }

    /// Moves to frame `index`. With unsaved changes: autosave on saves first (keeping the edits in
    /// memory if that fails); autosave off returns [`WorkbenchError::Unsaved`] and changes nothing,
    /// so the caller can ask the user and then call [`Workbench::leave_current`].
    pub fn go_to(&mut self, index: usize) -> Result<LeaveOutcome, WorkbenchError> {
        self.dataset.frame(index)?;
        if self.current_index() == Some(index) {
            return Ok(LeaveOutcome::Clean);
        }
        if let Some(s) = self.current.as_mut() {
            s.end_stroke();
        }
        let outcome = if self.current.as_ref().is_some_and(FrameSession::is_dirty) {
            if !self.autosave {
                let name =
                    self.current.as_ref().map(|s| self.dataset.frames()[s.index].name.clone()).unwrap_or_default();
                return Err(WorkbenchError::Unsaved(name));
            }
            self.leave_current(true)
        } else {
            self.current = None;
            LeaveOutcome::Clean
        };
        self.load(index);
        Ok(outcome)
    }

    /// Leaves the current frame: saves it when `save` is true, and keeps it in memory when it is
    /// false or the save fails. Nothing is ever discarded here.
    pub fn leave_current(&mut self, save: bool) -> LeaveOutcome {
        let Some(mut s) = self.current.take() else { return LeaveOutcome::Clean };
        s.end_stroke();
        if !s.is_dirty() {
            return LeaveOutcome::Clean;
        }
        if save {
            match self.persist(&mut s, false) {
                Ok(outcome) => {
                    return outcome.path().map_or(LeaveOutcome::Clean, |p| LeaveOutcome::Saved(p.to_path_buf()));
                }
                Err(WorkbenchError::History(e)) => return LeaveOutcome::SavedWithoutHistory(e),
                Err(e) => {
                    let msg = e.to_string();
                    self.parked.insert(s.index, s);
                    return LeaveOutcome::KeptInMemory(msg);
                }
            }
        }
        self.parked.insert(s.index, s);
        LeaveOutcome::KeptInMemory("kept in memory, not saved".into())
    }

    /// Throws away the current frame's unsaved edits (only on an explicit user choice).
    pub fn discard_current(&mut self) {
        if let Some(s) = self.current.take() {
            let index = s.index;
            if let Ok(data) = self.cache.get(&self.dataset, index) {
                let session = FrameSession::new(index, data);
                self.current = Some(match self.read_scribbles(index, &session) {
                    Some(scribbles) => session.with_scribbles(scribbles),
                    None => session,
                });
            }
        }
    }

    /// The frame's saved scribbles, if any; a damaged file is reported in
    /// [`Workbench::take_scribble_warning`] and the frame opens with none.
    fn read_scribbles(&mut self, index: usize, session: &FrameSession) -> Option<Labels> {
        let entry = self.dataset.frame(index).ok()?;
        let path = entry.scribble_path();
        if !path.exists() {
            return None;
        }
        let (w, h) = session.labels.size();
        match crate::predict::forest::read_scribbles(&path, w, h, self.dataset.classes().len()) {
            Ok(s) => Some(s),
            Err(e) => {
                self.scribble_warning = Some(format!("{e}; the frame opened without scribbles"));
                None
            }
        }
    }

    /// Lists the dataset's files again (another program registered thermal into it, say) and
    /// re-reads the current frame's images, keeping its labels, edits and undo history. Refused,
    /// with nothing changed, when the frames themselves changed (then the dataset is reopened).
    pub fn rescan_files(&mut self) -> Result<(), WorkbenchError> {
        let fresh = Dataset::open(self.dataset.root())?;
        let same = fresh.frames().len() == self.dataset.frames().len()
            && fresh.frames().iter().zip(self.dataset.frames()).all(|(a, b)| a.name == b.name && a.split == b.split);
        if !same {
            return Err(WorkbenchError::Reload(format!(
                "{}'s frames changed on disk ({} now, {} open): open it again",
                self.dataset.root().display(),
                fresh.frames().len(),
                self.dataset.frames().len()
            )));
        }
        self.dataset = fresh;
        self.cache = FrameCache::new(&self.dataset, CACHE_FRAMES);
        self.reload_current_images()
    }

    /// Re-reads the current frame's images from disk (its thermal was re-registered, say), keeping
    /// its labels, edits and undo history; the stale decode is dropped from the cache.
    pub fn reload_current_images(&mut self) -> Result<(), WorkbenchError> {
        let Some(index) = self.current_index() else { return Ok(()) };
        self.cache.invalidate(index);
        let data = self.cache.get(&self.dataset, index).map_err(|e| WorkbenchError::Reload(e.to_string()))?;
        if let Some(session) = self.current.as_mut()
            && !session.replace_images(data)
        {
            return Err(WorkbenchError::Reload("the frame's images changed size on disk".into()));
        }
        Ok(())
    }

    /// Saves a camera folder's settings (mapping per model, object parameters) for the dataset and
    /// decodes the current frame again with them (frames parked with unsaved edits keep the images
    /// they were opened with).
    pub fn set_camera_settings(
        &mut self,
        settings: crate::dataset::camera::CameraSettings,
    ) -> Result<PathBuf, WorkbenchError> {
        let path = self.dataset.set_camera_settings(settings)?;
        // The cache holds decodes made with the old settings, and a copy of them.
        self.cache = FrameCache::new(&self.dataset, CACHE_FRAMES);
        self.reload_current_images()?;
        Ok(path)
    }

    /// A problem with the current frame's saved scribbles, if any (taken once).
    pub fn take_scribble_warning(&mut self) -> Option<String> {
        self.scribble_warning.take()
    }

    fn load(&mut self, index: usize) {
        self.current_error = None;
        if let Some(parked) = self.parked.remove(&index) {
            self.current = Some(parked);
        } else {
            match self.cache.get(&self.dataset, index) {
                Ok(data) => {
                    let session = FrameSession::new(index, data);
                    self.current = Some(match self.read_scribbles(index, &session) {
                        Some(scribbles) => session.with_scribbles(scribbles),
                        None => session,
                    });
                }
                Err(e) => {
                    self.current = None;
                    self.current_error = Some((index, e.to_string()));
                }
            }
        }
        self.cache.prefetch_around(&self.dataset, index, PREFETCH_RADIUS);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::synth::{SynthOptions, generate};
    use crate::edit::paint::PaintRule;
    use crate::edit::session::{BrushParams, Layer};

    fn bench() -> (tempfile::TempDir, Workbench) {
        let dir = tempfile::tempdir().unwrap();
        generate(dir.path(), &SynthOptions { frames: 3, width: 96, height: 64, seed: 5 }).unwrap();
        let wb = Workbench::open(dir.path()).unwrap();
        (dir, wb)
    }

    fn brush() -> BrushParams {
        BrushParams { radius: 6.0, class: 3, rule: PaintRule::default(), layer: Layer::Labels }
    }

    #[test]
    fn leaving_a_frame_autosaves() {
        let (_dir, mut wb) = bench();
        wb.go_to(0).unwrap();
        let s = wb.current_mut().unwrap();
        s.begin_stroke((10.0, 10.0), &brush());
        s.continue_stroke((40.0, 10.0), &brush());
        s.end_stroke();
        assert!(wb.has_unsaved());
        let painted = wb.current().unwrap().labels().clone();
        match wb.go_to(1).unwrap() {
            LeaveOutcome::Saved(path) => assert_eq!(crate::base::raster::read_gray8(&path).unwrap(), painted),
            other => panic!("{other:?}"),
        }
        assert!(!wb.has_unsaved());
        wb.go_to(0).unwrap();
        assert_eq!(wb.current().unwrap().labels(), &painted, "reloaded from the saved file");
    }

    #[test]
    fn without_autosave_nothing_is_discarded() {
        let (_dir, mut wb) = bench();
        wb.autosave = false;
        wb.go_to(0).unwrap();
        wb.current_mut().unwrap().fill((0, 0), 2, &PaintRule::default());
        assert!(matches!(wb.go_to(1), Err(WorkbenchError::Unsaved(_))));
        assert_eq!(wb.current_index(), Some(0));
        wb.leave_current(false);
        wb.go_to(1).unwrap();
        assert_eq!(wb.unsaved_frames().collect::<Vec<_>>(), [0]);
        wb.go_to(0).unwrap();
        assert!(wb.current().unwrap().is_dirty());
        assert!(wb.current().unwrap().history().undo_len() == 1, "history travels with the frame");
    }

    #[test]
    fn failed_save_keeps_edits_in_memory() {
        let (dir, mut wb) = bench();
        wb.go_to(0).unwrap();
        wb.current_mut().unwrap().fill((0, 0), 2, &PaintRule::default());
        let labels_dir = dir.path().join("train/labels");
        std::fs::remove_dir_all(&labels_dir).unwrap();
        std::fs::write(&labels_dir, b"not a folder").unwrap();
        assert!(wb.save_current().is_err());
        match wb.go_to(1).unwrap() {
            LeaveOutcome::KeptInMemory(msg) => assert!(msg.contains("labels"), "{msg}"),
            other => panic!("{other:?}"),
        }
        assert!(wb.has_unsaved());
        std::fs::remove_file(&labels_dir).unwrap();
        assert!(wb.save_all().is_empty());
        assert!(!wb.has_unsaved());
    }

    #[test]
    fn a_frame_is_saved_before_an_action_when_edited_or_submitted_without_a_file() {
        let (_dir, mut wb) = bench();
        wb.go_to(0).unwrap();
        assert!(!wb.needs_save_before(Action::Submit), "labelled and clean");
        wb.current_mut().unwrap().fill((1, 1), 2, &PaintRule::default());
        assert!(wb.needs_save_before(Action::Verify), "unsaved edits");
        wb.save_current().unwrap();
        std::fs::remove_file(wb.dataset().frames()[0].label_path()).unwrap();
        assert!(wb.needs_save_before(Action::Submit) && wb.needs_save_before(Action::Resubmit));
        assert!(!wb.needs_save_before(Action::Start), "starting needs no file");
    }

    #[test]
    fn a_save_that_changes_no_label_pixel_writes_nothing_and_records_nothing() {
        let (_dir, mut wb) = bench();
        wb.user = Some(("ann".into(), Role::Annotator));
        wb.go_to(0).unwrap();
        let entry = wb.dataset().frames()[0].clone();
        let label_bytes = std::fs::read(entry.label_path()).unwrap();
        // Nothing edited.
        assert_eq!(wb.save_current().unwrap(), SaveOutcome::Nothing);
        // A scribble only: the scribble file, not the labels, no original kept, no history.
        let scribble = BrushParams { layer: Layer::Scribbles, class: 2, ..brush() };
        let s = wb.current_mut().unwrap();
        s.begin_stroke((10.0, 10.0), &scribble);
        s.end_stroke();
        assert_eq!(wb.save_current().unwrap(), SaveOutcome::Scribbles(entry.scribble_path()));
        // A stroke undone, and a stroke painted back over with what was there.
        let s = wb.current_mut().unwrap();
        s.begin_stroke((40.0, 30.0), &brush());
        s.end_stroke();
        assert!(s.undo());
        assert_eq!(wb.save_current().unwrap(), SaveOutcome::Nothing);
        let s = wb.current_mut().unwrap();
        let class_at_origin = s.labels().get(0, 0).unwrap();
        let unused = (1..=u8::MAX).find(|c| !s.labels().pixels().contains(c)).unwrap();
        s.fill((0, 0), unused, &PaintRule::default());
        s.fill((0, 0), class_at_origin, &PaintRule::default());
        assert!(s.labels_dirty(), "two edits that cancel out leave the history dirty");
        assert_eq!(wb.save_current().unwrap(), SaveOutcome::Nothing);
        assert!(!wb.has_unsaved(), "and the frame counts as saved");
        assert_eq!(std::fs::read(entry.label_path()).unwrap(), label_bytes);
        assert!(!entry.original_label_path().exists(), "no labels_orig/ copy");
        assert!(!entry.sidecar_path().exists(), "no review history");
        // A real change is written and recorded.
        wb.current_mut().unwrap().fill((0, 0), unused, &PaintRule::default());
        assert_eq!(wb.save_current().unwrap(), SaveOutcome::Labels(entry.label_path()));
        assert!(entry.original_label_path().exists() && entry.sidecar_path().exists());
    }

    #[test]
    fn an_untouched_unlabelled_frame_is_written_on_submit_only() {
        let (dir, wb) = bench();
        let entry = wb.dataset().frames()[0].clone();
        drop(wb);
        std::fs::remove_file(entry.label_path()).unwrap();
        let mut wb = Workbench::open(dir.path()).unwrap();
        wb.go_to(0).unwrap();
        assert_eq!(wb.save_current().unwrap(), SaveOutcome::Nothing, "Ctrl+S on an untouched unlabelled frame");
        assert!(!entry.label_path().exists());
        assert_eq!(wb.save_before(Action::Submit).unwrap(), SaveOutcome::Labels(entry.label_path()));
        assert!(
            crate::base::raster::read_labels(&entry.label_path(), u8::MAX).unwrap().pixels().iter().all(|&v| v == 0)
        );
    }

    #[test]
    fn undo_redo_through_the_session() {
        let (_dir, mut wb) = bench();
        wb.go_to(0).unwrap();
        let s = wb.current_mut().unwrap();
        let before = s.labels().clone();
        s.polygon(&[(5.0, 5.0), (50.0, 5.0), (30.0, 40.0)], 4, &PaintRule::default());
        let after = s.labels().clone();
        assert_ne!(before, after);
        assert!(s.undo());
        assert_eq!(s.labels(), &before);
        assert!(!s.is_dirty());
        assert!(s.redo());
        assert_eq!(s.labels(), &after);
        assert!(s.take_changed().is_some());
    }

    #[test]
    fn scribbles_are_a_separate_layer_with_shared_undo_order_and_their_own_file() {
        let (dir, mut wb) = bench();
        wb.user = Some(("ann".into(), Role::Annotator));
        wb.go_to(0).unwrap();
        let labels_before = wb.current().unwrap().labels().clone();
        let scribble = BrushParams { layer: Layer::Scribbles, class: 2, ..brush() };
        let s = wb.current_mut().unwrap();
        s.begin_stroke((10.0, 10.0), &scribble);
        s.continue_stroke((30.0, 10.0), &scribble);
        s.end_stroke();
        assert_eq!(s.labels(), &labels_before, "scribbles never touch the labels");
        assert_eq!(s.scribbles().get(20, 10), Some(2));
        assert!(s.scribbles_dirty() && !s.labels_dirty() && s.is_dirty());
        s.begin_stroke((50.0, 40.0), &brush());
        s.end_stroke();
        // Undo takes the label stroke first, then the scribble.
        assert!(s.undo());
        assert_eq!(s.labels(), &labels_before);
        assert_eq!(s.scribbles().get(20, 10), Some(2));
        assert!(s.undo());
        assert_eq!(s.scribbles().get(20, 10), Some(crate::predict::forest::NOT_ANNOTATED));
        assert!(s.redo());
        assert_eq!(s.scribbles().get(20, 10), Some(2));
        // Leaving with a scribble-only change writes the scribble file, not the labels or the review record.
        let entry = wb.dataset().frames()[0].clone();
        let label_bytes = std::fs::read(entry.label_path()).ok();
        assert_eq!(wb.go_to(1).unwrap(), LeaveOutcome::Saved(entry.scribble_path()));
        assert_eq!(std::fs::read(entry.label_path()).ok(), label_bytes);
        assert!(!entry.sidecar_path().exists());
        // Coming back loads them.
        wb.go_to(0).unwrap();
        assert_eq!(wb.current().unwrap().scribbles().get(20, 10), Some(2));
        drop(dir);
    }

    #[test]
    fn accepting_a_prediction_on_an_unlabelled_frame_makes_it_prelabeled() {
        let dir = tempfile::tempdir().unwrap();
        generate(dir.path(), &SynthOptions { frames: 3, width: 96, height: 64, seed: 5 }).unwrap();
        // Make frame 0 unlabelled.
        let ds = Dataset::open(dir.path()).unwrap();
        std::fs::remove_file(ds.frames()[0].label_path()).unwrap();
        let mut wb = Workbench::open(dir.path()).unwrap();
        wb.user = Some(("ann".into(), Role::Annotator));
        wb.go_to(0).unwrap();
        let prediction = crate::predict::Prediction {
            labels: Labels::filled(96, 64, 1),
            confidence: Labels::filled(96, 64, 200),
            margin: Labels::filled(96, 64, 100),
            uncertainty: None,
        };
        let s = wb.current_mut().unwrap();
        let options = crate::edit::accept::AcceptOptions::default();
        assert!(s.accept_prediction(&prediction, &options, &PaintRule::default(), "forest"));
        assert_eq!(s.accepted_from(), Some("forest"));
        assert!(s.labels().pixels().iter().all(|&v| v == 1));
        assert!(s.undo());
        assert!(s.labels().pixels().iter().all(|&v| v == 0));
        assert!(s.redo());
        wb.save_current().unwrap();
        let entry = wb.dataset().frames()[0].clone();
        let review = crate::workflow::read_sidecar(&entry.sidecar_path()).unwrap().unwrap();
        assert_eq!(review.state, crate::workflow::FrameState::Prelabeled);
        assert_eq!(review.history.last().unwrap().action, crate::workflow::Action::Prelabel);
    }
}
