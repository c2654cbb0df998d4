//! One frame being edited: its working labels and training scribbles, each with an exact undo
//! history and one undo order across both, the gesture in progress, and the rectangles that
//! changed since the view last looked.

use std::sync::Arc;

use crate::base::raster::Labels;
use crate::dataset::FrameData;
use crate::edit::gesture::Gesture;
use crate::edit::history::History;
use crate::edit::paint::{self, PaintRule, PixelRect};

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
    pub(super) index: usize,
    data: Arc<FrameData>,
    pub(super) labels: Labels,
    pub(super) history: History,
    pub(super) scribbles: Labels,
    pub(super) scribble_history: History,
    /// Layer of each undoable step, oldest first, so that undo follows the order of the gestures
    /// whichever layer they changed.
    undo_order: Vec<Layer>,
    redo_order: Vec<Layer>,
    gesture: Option<(Layer, Gesture)>,
    last_point: Option<(f32, f32)>,
    changed: Option<PixelRect>,
    changed_scribbles: Option<PixelRect>,
    pub(super) accepted_from: Option<String>,
}

/// A brush or eraser stroke's parameters.
#[derive(Clone, Debug)]
pub struct BrushParams {
    /// Radius in image pixels.
    pub radius: f32,
    /// Class written (0 erases labels; [`crate::predict::forest::NOT_ANNOTATED`] erases scribbles).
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
        let scribbles = Labels::filled(data.width, data.height, crate::predict::forest::NOT_ANNOTATED);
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

    /// The training scribbles ([`crate::predict::forest::NOT_ANNOTATED`] where nothing was drawn).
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

    /// True when any pixel is scribbled (there is something to train on).
    pub fn has_scribbles(&self) -> bool {
        self.scribbles.pixels().iter().any(|&v| v != crate::predict::forest::NOT_ANNOTATED)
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

    /// Copies a prediction into the labels (see [`crate::edit::accept::accept`]); one undo step.
    /// `source` names the model, recorded when the frame is next saved.
    pub fn accept_prediction(
        &mut self,
        prediction: &crate::predict::Prediction,
        options: &crate::edit::accept::AcceptOptions,
        rule: &PaintRule,
        source: &str,
    ) -> bool {
        self.end_stroke();
        let mut g = Gesture::new(&self.labels);
        let rect = crate::edit::accept::accept(&mut self.labels, &mut g, prediction, options, rule);
        self.note(rect);
        let changed = self.commit(Layer::Labels, g);
        if changed {
            self.accepted_from = Some(source.to_owned());
        }
        changed
    }

    /// Commits a magic-wand region as `class`; one undo step.
    pub fn wand(
        &mut self,
        costs: &crate::edit::assist::WandCosts,
        tolerance: u16,
        class: u8,
        rule: &PaintRule,
    ) -> bool {
        self.end_stroke();
        let mut g = Gesture::new(&self.labels);
        let rect = costs.commit(&mut self.labels, &mut g, tolerance, class, rule);
        self.note(rect);
        self.commit(Layer::Labels, g)
    }

    /// Paints `class` where `mask` is true (a promptable-segmentation answer), honouring `rule`;
    /// one undo step. A mask of another size changes nothing.
    pub fn paint_mask(&mut self, mask: &[bool], class: u8, rule: &PaintRule) -> bool {
        self.end_stroke();
        let (w, h) = self.labels.size();
        if mask.len() != w as usize * h as usize {
            return false;
        }
        let mut g = Gesture::new(&self.labels);
        let rect =
            paint::paint_pixels(&mut self.labels, &mut g, PixelRect::full(w, h), rule, |i| mask[i].then_some(class));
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
                Some(crate::predict::forest::NOT_ANNOTATED)
            });
        self.note_layer(Layer::Scribbles, rect);
        self.commit(Layer::Scribbles, g)
    }

    /// Frame index in the dataset.
    pub fn index(&self) -> usize {
        self.index
    }

    /// Replaces the images (not the labels) after their files changed on disk, e.g. thermal
    /// re-registered with a corrected calibration. Sizes must match the frame's.
    pub fn replace_images(&mut self, data: Arc<FrameData>) -> bool {
        if (data.width, data.height) != (self.data.width, self.data.height) {
            return false;
        }
        self.data = data;
        true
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
