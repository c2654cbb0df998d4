//! The editing loop without any GUI: an open dataset, the current frame's working labels with their
//! undo history, navigation that never silently discards edits, and saving.
//!
//! The egui app and the tests drive this type; it is where "never lose work" is enforced.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::cache::FrameCache;
use crate::dataset::{Dataset, DatasetError, FrameData};
use crate::history::History;
use crate::paint::{self, Gesture, PaintRule, PixelRect};
use crate::raster::Labels;
use crate::workflow::Role;

/// Number of decoded frames kept in memory.
pub const CACHE_FRAMES: usize = 12;
/// Frames decoded ahead on each side of the current one.
pub const PREFETCH_RADIUS: usize = 2;

/// One frame being edited: decoded images, working labels, history and any gesture in progress.
#[derive(Debug)]
pub struct FrameSession {
    index: usize,
    data: Arc<FrameData>,
    labels: Labels,
    history: History,
    gesture: Option<Gesture>,
    last_point: Option<(f32, f32)>,
    changed: Option<PixelRect>,
}

/// A brush or eraser stroke's parameters.
#[derive(Clone, Debug)]
pub struct BrushParams {
    /// Radius in image pixels.
    pub radius: f32,
    /// Class written (0 erases).
    pub class: u8,
    /// Mode and protected classes.
    pub rule: PaintRule,
}

impl FrameSession {
    /// Starts editing frame `index` from its decoded data.
    pub fn new(index: usize, data: Arc<FrameData>) -> Self {
        let labels = data.labels.clone();
        Self { index, data, labels, history: History::default(), gesture: None, last_point: None, changed: None }
    }

    /// Frame index in the dataset.
    pub fn index(&self) -> usize {
        self.index
    }

    /// Decoded images (as on disk).
    pub fn data(&self) -> &Arc<FrameData> {
        &self.data
    }

    /// Working labels, with every edit applied.
    pub fn labels(&self) -> &Labels {
        &self.labels
    }

    /// Undo history.
    pub fn history(&self) -> &History {
        &self.history
    }

    /// True when the working labels differ from the saved ones.
    pub fn is_dirty(&self) -> bool {
        self.history.is_dirty() || self.gesture.as_ref().is_some_and(|g| !g.is_empty())
    }

    /// True while a stroke is in progress.
    pub fn in_gesture(&self) -> bool {
        self.gesture.is_some()
    }

    /// Takes the area changed since the last call (for display updates).
    pub fn take_changed(&mut self) -> Option<PixelRect> {
        self.changed.take()
    }

    fn note(&mut self, rect: Option<PixelRect>) {
        self.changed = PixelRect::union_opt(self.changed, rect);
    }

    /// Starts a stroke with one dab at `pos` (image coordinates).
    pub fn begin_stroke(&mut self, pos: (f32, f32), brush: &BrushParams) {
        self.end_stroke();
        let mut g = Gesture::new(&self.labels);
        let rect = paint::brush_dab(&mut self.labels, &mut g, pos, brush.radius, brush.class, &brush.rule);
        self.gesture = Some(g);
        self.last_point = Some(pos);
        self.note(rect);
    }

    /// Extends the stroke to `pos`, painting the segment from the previous point.
    pub fn continue_stroke(&mut self, pos: (f32, f32), brush: &BrushParams) {
        let (Some(g), Some(from)) = (self.gesture.as_mut(), self.last_point) else {
            return self.begin_stroke(pos, brush);
        };
        if from == pos {
            return;
        }
        let rect = paint::brush_segment(&mut self.labels, g, from, pos, brush.radius, brush.class, &brush.rule);
        self.last_point = Some(pos);
        self.note(rect);
    }

    /// Ends the stroke: one gesture becomes one undo step. Returns whether anything changed.
    pub fn end_stroke(&mut self) -> bool {
        self.last_point = None;
        let Some(g) = self.gesture.take() else { return false };
        self.commit(g)
    }

    /// Flood-fills (4-connected) from `seed`; one undo step.
    pub fn fill(&mut self, seed: (u32, u32), class: u8, rule: &PaintRule) -> bool {
        self.end_stroke();
        let mut g = Gesture::new(&self.labels);
        let rect = paint::flood_fill(&mut self.labels, &mut g, seed, class, rule);
        self.note(rect);
        self.commit(g)
    }

    /// Fills a polygon; one undo step.
    pub fn polygon(&mut self, vertices: &[(f32, f32)], class: u8, rule: &PaintRule) -> bool {
        self.end_stroke();
        let mut g = Gesture::new(&self.labels);
        let rect = paint::polygon_fill(&mut self.labels, &mut g, vertices, class, rule);
        self.note(rect);
        self.commit(g)
    }

    fn commit(&mut self, g: Gesture) -> bool {
        match g.finish(&self.labels) {
            Some(edit) => {
                self.history.push(edit);
                true
            }
            None => false,
        }
    }

    /// Undoes the last step.
    pub fn undo(&mut self) -> bool {
        self.end_stroke();
        let rect = self.history.undo(&mut self.labels);
        self.note(rect);
        rect.is_some()
    }

    /// Redoes the last undone step.
    pub fn redo(&mut self) -> bool {
        self.end_stroke();
        let rect = self.history.redo(&mut self.labels);
        self.note(rect);
        rect.is_some()
    }
}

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
        })
    }

    /// The dataset.
    pub fn dataset(&self) -> &Dataset {
        &self.dataset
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

    /// Writes labels of frame `index`, drops its cached decode, and records the save in the review
    /// history when a user is set. A history failure does not undo the save; it is reported.
    fn write_labels(&mut self, index: usize, labels: &Labels) -> Result<PathBuf, WorkbenchError> {
        let was_labelled = self.dataset.frame(index)?.labelled;
        let path = self.dataset.save_labels(index, labels)?;
        self.cache.invalidate(index);
        if let (Some((user, role)), Ok(entry)) = (&self.user, self.dataset.frame(index)) {
            crate::review::record_save(entry, was_labelled, user, *role)
                .map_err(|e| WorkbenchError::History(e.to_string()))?;
        }
        Ok(path)
    }

    /// Saves the current frame's labels.
    pub fn save_current(&mut self) -> Result<PathBuf, WorkbenchError> {
        let session = self.current.as_mut().ok_or(WorkbenchError::NoFrame)?;
        session.end_stroke();
        let (index, labels) = (session.index, session.labels.clone());
        let result = self.write_labels(index, &labels);
        // A failed history update still means the labels are on disk.
        if (result.is_ok() || matches!(result, Err(WorkbenchError::History(_))))
            && let Some(s) = self.current.as_mut()
        {
            s.history.mark_saved();
        }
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
            let Some(s) = self.parked.remove(&index) else { continue };
            match self.write_labels(index, &s.labels) {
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
            match self.write_labels(s.index, &s.labels) {
                Ok(path) => return LeaveOutcome::Saved(path),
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
                self.current = Some(FrameSession::new(index, data));
            }
        }
    }

    fn load(&mut self, index: usize) {
        self.current_error = None;
        if let Some(parked) = self.parked.remove(&index) {
            self.current = Some(parked);
        } else {
            match self.cache.get(&self.dataset, index) {
                Ok(data) => self.current = Some(FrameSession::new(index, data)),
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
    use crate::synth::{SynthOptions, generate};

    fn bench() -> (tempfile::TempDir, Workbench) {
        let dir = tempfile::tempdir().unwrap();
        generate(dir.path(), &SynthOptions { frames: 3, width: 96, height: 64, seed: 5 }).unwrap();
        let wb = Workbench::open(dir.path()).unwrap();
        (dir, wb)
    }

    fn brush() -> BrushParams {
        BrushParams { radius: 6.0, class: 3, rule: PaintRule::default() }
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
            LeaveOutcome::Saved(path) => assert_eq!(crate::raster::read_gray8(&path).unwrap(), painted),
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
}
