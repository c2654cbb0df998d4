//! Undo / redo of label edits, bounded by a memory budget rather than a step count, with a saved
//! marker so that "unsaved changes" is derived, never tracked by hand.

use std::collections::VecDeque;

use crate::base::raster::Labels;
use crate::base::raster::PixelRect;
use crate::edit::gesture::Edit;

/// Default memory budget for one frame's history: 256 MiB holds well over a thousand typical strokes.
pub const DEFAULT_BUDGET_BYTES: usize = 256 << 20;

/// The undo history of one frame's label map.
#[derive(Debug)]
pub struct History {
    undo: VecDeque<(u64, Edit)>,
    redo: Vec<(u64, Edit)>,
    budget_bytes: usize,
    used_bytes: usize,
    next_id: u64,
    /// Revision the label map had when the oldest kept edit was applied.
    base_id: u64,
    saved_id: Option<u64>,
}

impl Default for History {
    fn default() -> Self {
        Self::with_budget(DEFAULT_BUDGET_BYTES)
    }
}

impl History {
    /// An empty history whose edits may hold at most `budget_bytes`.
    pub fn with_budget(budget_bytes: usize) -> Self {
        Self {
            undo: VecDeque::new(),
            redo: Vec::new(),
            budget_bytes,
            used_bytes: 0,
            next_id: 1,
            base_id: 0,
            saved_id: Some(0),
        }
    }

    /// Identifies the current state of the label map.
    pub fn revision(&self) -> u64 {
        self.undo.back().map_or(self.base_id, |(id, _)| *id)
    }

    /// Records an edit that has already been applied to the labels. Discards the redo branch, then
    /// the oldest edits while over budget (the newest edit is always kept).
    pub fn push(&mut self, edit: Edit) {
        for (_, e) in self.redo.drain(..) {
            self.used_bytes -= e.bytes();
        }
        self.used_bytes += edit.bytes();
        self.undo.push_back((self.next_id, edit));
        self.next_id += 1;
        while self.used_bytes > self.budget_bytes && self.undo.len() > 1 {
            if let Some((id, e)) = self.undo.pop_front() {
                self.used_bytes -= e.bytes();
                self.base_id = id;
            }
        }
    }

    /// Undoes the newest edit; returns the area to redraw.
    pub fn undo(&mut self, labels: &mut Labels) -> Option<PixelRect> {
        let (id, edit) = self.undo.pop_back()?;
        let rect = edit.undo(labels);
        self.redo.push((id, edit));
        Some(rect)
    }

    /// Redoes the most recently undone edit; returns the area to redraw.
    pub fn redo(&mut self, labels: &mut Labels) -> Option<PixelRect> {
        let (id, edit) = self.redo.pop()?;
        let rect = edit.redo(labels);
        self.undo.push_back((id, edit));
        Some(rect)
    }

    /// Number of steps that can be undone.
    pub fn undo_len(&self) -> usize {
        self.undo.len()
    }

    /// Number of steps that can be redone.
    pub fn redo_len(&self) -> usize {
        self.redo.len()
    }

    /// Bytes held by all kept edits.
    pub fn used_bytes(&self) -> usize {
        self.used_bytes
    }

    /// The memory budget.
    pub fn budget_bytes(&self) -> usize {
        self.budget_bytes
    }

    /// Marks the current state as the one on disk.
    pub fn mark_saved(&mut self) {
        self.saved_id = Some(self.revision());
    }

    /// True when the labels differ from the last saved (or loaded) state.
    pub fn is_dirty(&self) -> bool {
        self.saved_id != Some(self.revision())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::raster::Plane;
    use crate::edit::gesture::Gesture;
    use crate::edit::paint::{PaintRule, brush_dab};
    use proptest::prelude::*;

    fn stroke(l: &mut Labels, x: f32, y: f32, class: u8) -> Edit {
        let mut g = Gesture::new(l);
        brush_dab(l, &mut g, (x, y), 12.0, class, &PaintRule::default());
        g.finish(l).unwrap()
    }

    #[test]
    fn dirty_follows_undo_redo_and_save() {
        let mut l = Plane::filled(200, 200, 0u8);
        let mut h = History::default();
        assert!(!h.is_dirty());
        let e = stroke(&mut l, 50.0, 50.0, 1);
        h.push(e);
        assert!(h.is_dirty());
        h.undo(&mut l);
        assert!(!h.is_dirty());
        h.redo(&mut l);
        h.mark_saved();
        assert!(!h.is_dirty());
        h.undo(&mut l);
        assert!(h.is_dirty());
        // A new edit on the undone branch makes the saved state unreachable.
        let e = stroke(&mut l, 100.0, 100.0, 2);
        h.push(e);
        assert!(h.is_dirty());
        assert_eq!(h.redo_len(), 0);
    }

    #[test]
    fn budget_evicts_oldest_but_keeps_at_least_200_typical_strokes() {
        let mut l = Plane::filled(1280, 720, 0u8);
        let typical = {
            // A 300 px drag with a radius-16 brush.
            let mut g = Gesture::new(&l);
            for i in 0..60 {
                brush_dab(&mut l, &mut g, (100.0 + i as f32 * 5.0, 300.0), 16.0, 1, &PaintRule::default());
            }
            g.finish(&l).unwrap()
        };
        assert!(typical.bytes() * 200 <= DEFAULT_BUDGET_BYTES, "typical stroke is {} bytes", typical.bytes());
        let budget = typical.bytes() * 10;
        let mut h = History::with_budget(budget);
        for i in 0..50 {
            let e = stroke(&mut l, (i * 20 % 1200) as f32 + 20.0, 300.0, (i % 4 + 1) as u8);
            h.push(e);
            assert!(h.used_bytes() <= budget || h.undo_len() == 1);
        }
        assert!(h.undo_len() < 50);
        assert!(h.undo_len() >= 10);
    }

    proptest! {
        #[test]
        fn random_strokes_undo_back_to_start(points in prop::collection::vec((0.0f32..300.0, 0.0f32..200.0, 1u8..5), 1..40)) {
            let mut l = Plane::filled(300, 200, 0u8);
            let start = l.clone();
            let mut h = History::default();
            for (x, y, c) in points {
                let mut g = Gesture::new(&l);
                brush_dab(&mut l, &mut g, (x, y), 9.0, c, &PaintRule::default());
                if let Some(e) = g.finish(&l) { h.push(e); }
            }
            let end = l.clone();
            while h.undo(&mut l).is_some() {}
            prop_assert_eq!(&l, &start);
            prop_assert!(!h.is_dirty());
            while h.redo(&mut l).is_some() {}
            prop_assert_eq!(&l, &end);
        }
    }
}
