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

/// Which layer of a frame an edit changes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Layer {
    /// The label map (what is saved as the frame's labels).
    #[default]
    Labels,
    /// The training scribbles of the pixel classifier (255 = not annotated).
    Scribbles,
}

/// One frame being edited: decoded images, working labels and scribbles, their histories and any
/// gesture in progress.
#[derive(Debug)]
pub struct FrameSession {
    index: usize,
    data: Arc<FrameData>,
    labels: Labels,
    history: History,
    scribbles: Labels,
    scribble_history: History,
    /// Layer of each undoable step, oldest first, so that undo follows the order of the gestures
    /// whichever layer they changed.
    undo_order: Vec<Layer>,
    redo_order: Vec<Layer>,
    gesture: Option<(Layer, Gesture)>,
    last_point: Option<(f32, f32)>,
    changed: Option<PixelRect>,
    changed_scribbles: Option<PixelRect>,
    accepted_from: Option<String>,
}

/// A brush or eraser stroke's parameters.
#[derive(Clone, Debug)]
pub struct BrushParams {
    /// Radius in image pixels.
    pub radius: f32,
    /// Class written (0 erases labels; [`crate::learn::NOT_ANNOTATED`] erases scribbles).
    pub class: u8,
    /// Mode and protected classes.
    pub rule: PaintRule,
    /// Layer painted.
    pub layer: Layer,
}

impl FrameSession {
    /// Starts editing frame `index` from its decoded data.
    pub fn new(index: usize, data: Arc<FrameData>) -> Self {
        let labels = data.labels.clone();
        let scribbles = Labels::filled(data.width, data.height, crate::learn::NOT_ANNOTATED);
        Self {
            index,
            data,
            labels,
            history: History::default(),
            scribbles,
            scribble_history: History::default(),
            undo_order: Vec::new(),
            redo_order: Vec::new(),
            gesture: None,
            last_point: None,
            changed: None,
            changed_scribbles: None,
            accepted_from: None,
        }
    }

    /// Starts from saved scribbles (same size as the frame, else ignored).
    pub fn with_scribbles(mut self, scribbles: Labels) -> Self {
        if scribbles.size() == self.labels.size() {
            self.scribbles = scribbles;
        }
        self
    }

    /// The training scribbles ([`crate::learn::NOT_ANNOTATED`] where nothing was drawn).
    pub fn scribbles(&self) -> &Labels {
        &self.scribbles
    }

    /// Undo history of the scribbles.
    pub fn scribble_history(&self) -> &History {
        &self.scribble_history
    }

    /// Name of the model whose prediction was accepted into the labels since the frame opened.
    pub fn accepted_from(&self) -> Option<&str> {
        self.accepted_from.as_deref()
    }

    /// True when the labels differ from the saved ones.
    pub fn labels_dirty(&self) -> bool {
        self.history.is_dirty() || self.gesture.as_ref().is_some_and(|(l, g)| *l == Layer::Labels && !g.is_empty())
    }

    /// True when the scribbles differ from the saved ones.
    pub fn scribbles_dirty(&self) -> bool {
        self.scribble_history.is_dirty()
            || self.gesture.as_ref().is_some_and(|(l, g)| *l == Layer::Scribbles && !g.is_empty())
    }

    /// Takes the scribble area changed since the last call (for display updates).
    pub fn take_changed_scribbles(&mut self) -> Option<PixelRect> {
        self.changed_scribbles.take()
    }

    fn layer_mut(&mut self, layer: Layer) -> &mut Labels {
        match layer {
            Layer::Labels => &mut self.labels,
            Layer::Scribbles => &mut self.scribbles,
        }
    }

    fn note_layer(&mut self, layer: Layer, rect: Option<PixelRect>) {
        match layer {
            Layer::Labels => self.note(rect),
            Layer::Scribbles => self.changed_scribbles = PixelRect::union_opt(self.changed_scribbles, rect),
        }
    }

    /// Copies a prediction into the labels (see [`crate::prelabel::accept`]); one undo step.
    /// `source` names the model, recorded when the frame is next saved.
    pub fn accept_prediction(
        &mut self,
        prediction: &crate::prelabel::Prediction,
        options: &crate::prelabel::AcceptOptions,
        rule: &PaintRule,
        source: &str,
    ) -> bool {
        self.end_stroke();
        let mut g = Gesture::new(&self.labels);
        let rect = crate::prelabel::accept(&mut self.labels, &mut g, prediction, options, rule);
        self.note(rect);
        let changed = self.commit(Layer::Labels, g);
        if changed {
            self.accepted_from = Some(source.to_owned());
        }
        changed
    }

    /// Commits a magic-wand region as `class`; one undo step.
    pub fn wand(&mut self, costs: &crate::assist::WandCosts, tolerance: u16, class: u8, rule: &PaintRule) -> bool {
        self.end_stroke();
        let mut g = Gesture::new(&self.labels);
        let rect = costs.commit(&mut self.labels, &mut g, tolerance, class, rule);
        self.note(rect);
        self.commit(Layer::Labels, g)
    }

    /// Removes every scribble; one undo step.
    pub fn clear_scribbles(&mut self) -> bool {
        self.end_stroke();
        let mut g = Gesture::new(&self.scribbles);
        let (w, h) = self.scribbles.size();
        let rect =
            paint::paint_pixels(&mut self.scribbles, &mut g, PixelRect::full(w, h), &PaintRule::default(), |_| {
                Some(crate::learn::NOT_ANNOTATED)
            });
        self.note_layer(Layer::Scribbles, rect);
        self.commit(Layer::Scribbles, g)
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

    /// True when the working labels or scribbles differ from the saved ones.
    pub fn is_dirty(&self) -> bool {
        self.labels_dirty() || self.scribbles_dirty()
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
        let target = self.layer_mut(brush.layer);
        let mut g = Gesture::new(target);
        let rect = paint::brush_dab(target, &mut g, pos, brush.radius, brush.class, &brush.rule);
        self.gesture = Some((brush.layer, g));
        self.last_point = Some(pos);
        self.note_layer(brush.layer, rect);
    }

    /// Extends the stroke to `pos`, painting the segment from the previous point.
    pub fn continue_stroke(&mut self, pos: (f32, f32), brush: &BrushParams) {
        let (Some((layer, g)), Some(from)) = (self.gesture.as_mut(), self.last_point) else {
            return self.begin_stroke(pos, brush);
        };
        if from == pos {
            return;
        }
        let layer = *layer;
        let target = match layer {
            Layer::Labels => &mut self.labels,
            Layer::Scribbles => &mut self.scribbles,
        };
        let rect = paint::brush_segment(target, g, from, pos, brush.radius, brush.class, &brush.rule);
        self.last_point = Some(pos);
        self.note_layer(layer, rect);
    }

    /// Ends the stroke: one gesture becomes one undo step. Returns whether anything changed.
    pub fn end_stroke(&mut self) -> bool {
        self.last_point = None;
        let Some((layer, g)) = self.gesture.take() else { return false };
        self.commit(layer, g)
    }

    /// Flood-fills (4-connected) from `seed`; one undo step.
    pub fn fill(&mut self, seed: (u32, u32), class: u8, rule: &PaintRule) -> bool {
        self.end_stroke();
        let mut g = Gesture::new(&self.labels);
        let rect = paint::flood_fill(&mut self.labels, &mut g, seed, class, rule);
        self.note(rect);
        self.commit(Layer::Labels, g)
    }

    /// Fills a polygon; one undo step.
    pub fn polygon(&mut self, vertices: &[(f32, f32)], class: u8, rule: &PaintRule) -> bool {
        self.end_stroke();
        let mut g = Gesture::new(&self.labels);
        let rect = paint::polygon_fill(&mut self.labels, &mut g, vertices, class, rule);
        self.note(rect);
        self.commit(Layer::Labels, g)
    }

    fn commit(&mut self, layer: Layer, g: Gesture) -> bool {
        let (target, history) = match layer {
            Layer::Labels => (&self.labels, &mut self.history),
            Layer::Scribbles => (&self.scribbles, &mut self.scribble_history),
        };
        match g.finish(target) {
            Some(edit) => {
                history.push(edit);
                self.undo_order.push(layer);
                self.redo_order.clear();
                true
            }
            None => false,
        }
    }

    fn step(&mut self, layer: Layer, undo: bool) -> Option<PixelRect> {
        let (target, history) = match layer {
            Layer::Labels => (&mut self.labels, &mut self.history),
            Layer::Scribbles => (&mut self.scribbles, &mut self.scribble_history),
        };
        let rect = if undo { history.undo(target) } else { history.redo(target) };
        self.note_layer(layer, rect);
        rect
    }

    /// Undoes the last step, whichever layer it changed.
    pub fn undo(&mut self) -> bool {
        self.end_stroke();
        // Steps dropped by a history's byte budget leave stale entries here: skip them.
        while let Some(layer) = self.undo_order.pop() {
            if self.step(layer, true).is_some() {
                self.redo_order.push(layer);
                return true;
            }
        }
        false
    }

    /// Redoes the last undone step.
    pub fn redo(&mut self) -> bool {
        self.end_stroke();
        while let Some(layer) = self.redo_order.pop() {
            if self.step(layer, false).is_some() {
                self.undo_order.push(layer);
                return true;
            }
        }
        false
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
    /// The training scribbles could not be saved (the labels, if changed, were).
    #[error("scribbles not saved: {0}")]
    Scribbles(String),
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
            crate::review::record_save(entry, was_labelled, user, *role, from_model)
                .map_err(|e| WorkbenchError::History(e.to_string()))?;
        }
        Ok(path)
    }

    /// Writes what changed in `s` (labels and/or scribbles) and marks it saved. Returns the label
    /// file when labels were written, else the scribble file. On a label write failure nothing is
    /// marked saved; on a history failure the labels count as saved. `force_labels` writes the labels
    /// even when unchanged (an explicit save, or a submit of an untouched unlabelled frame).
    fn persist(&mut self, s: &mut FrameSession, force_labels: bool) -> Result<Option<PathBuf>, WorkbenchError> {
        s.end_stroke();
        let mut written = None;
        let mut history_error = None;
        if s.labels_dirty() || force_labels {
            match self.write_labels(s.index, &s.labels, s.accepted_from.as_deref()) {
                Ok(path) => written = Some(path),
                Err(WorkbenchError::History(e)) => {
                    written = Some(self.dataset.frames()[s.index].label_path.clone());
                    history_error = Some(e);
                }
                Err(e) => return Err(e),
            }
            s.history.mark_saved();
            s.accepted_from = None;
        }
        if s.scribbles_dirty() {
            let path = crate::learn::scribble_path(self.dataset.frame(s.index)?);
            if self.dataset.is_read_only() {
                return Err(WorkbenchError::Scribbles(format!("the dataset is read-only ({})", path.display())));
            }
            crate::learn::save_scribbles(&path, &s.scribbles).map_err(|e| WorkbenchError::Scribbles(e.to_string()))?;
            s.scribble_history.mark_saved();
            written.get_or_insert(path);
        }
        match history_error {
            Some(e) => Err(WorkbenchError::History(e)),
            None => Ok(written),
        }
    }

    /// Saves the current frame's labels.
    pub fn save_current(&mut self) -> Result<PathBuf, WorkbenchError> {
        let mut session = self.current.take().ok_or(WorkbenchError::NoFrame)?;
        let result = self.persist(&mut session, true);
        let index = session.index;
        self.current = Some(session);
        match result {
            Ok(Some(path)) => Ok(path),
            Ok(None) => Ok(self.dataset.frame(index)?.label_path.clone()),
            Err(e) => Err(e),
        }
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
                Ok(path) => return path.map_or(LeaveOutcome::Clean, LeaveOutcome::Saved),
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
        let path = crate::learn::scribble_path(entry);
        if !path.exists() {
            return None;
        }
        let (w, h) = session.labels.size();
        match crate::learn::read_scribbles(&path, w, h, self.dataset.classes().len()) {
            Ok(s) => Some(s),
            Err(e) => {
                self.scribble_warning = Some(format!("{e}; the frame opened without scribbles"));
                None
            }
        }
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
    use crate::synth::{SynthOptions, generate};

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
        assert_eq!(s.scribbles().get(20, 10), Some(crate::learn::NOT_ANNOTATED));
        assert!(s.redo());
        assert_eq!(s.scribbles().get(20, 10), Some(2));
        // Leaving with a scribble-only change writes the scribble file, not the labels or the review record.
        let entry = wb.dataset().frames()[0].clone();
        let label_bytes = std::fs::read(&entry.label_path).ok();
        assert_eq!(wb.go_to(1).unwrap(), LeaveOutcome::Saved(crate::learn::scribble_path(&entry)));
        assert_eq!(std::fs::read(&entry.label_path).ok(), label_bytes);
        assert!(!crate::review::sidecar_path(&entry).exists());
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
        std::fs::remove_file(&ds.frames()[0].label_path).unwrap();
        let mut wb = Workbench::open(dir.path()).unwrap();
        wb.user = Some(("ann".into(), Role::Annotator));
        wb.go_to(0).unwrap();
        let prediction = crate::prelabel::Prediction {
            labels: Labels::filled(96, 64, 1),
            confidence: Labels::filled(96, 64, 200),
            margin: Labels::filled(96, 64, 100),
        };
        let s = wb.current_mut().unwrap();
        let options = crate::prelabel::AcceptOptions::default();
        assert!(s.accept_prediction(&prediction, &options, &PaintRule::default(), "forest"));
        assert_eq!(s.accepted_from(), Some("forest"));
        assert!(s.labels().pixels().iter().all(|&v| v == 1));
        assert!(s.undo());
        assert!(s.labels().pixels().iter().all(|&v| v == 0));
        assert!(s.redo());
        wb.save_current().unwrap();
        let entry = wb.dataset().frames()[0].clone();
        let review = crate::workflow::read_sidecar(&crate::review::sidecar_path(&entry)).unwrap().unwrap();
        assert_eq!(review.state, crate::workflow::FrameState::Prelabeled);
        assert_eq!(review.history.last().unwrap().action, crate::workflow::Action::Prelabel);
    }
}
