//! "Accept prediction": copying a model's answer into the working labels where its confidence, its
//! class and the label allow, honouring the paint rule, as one undoable gesture.

use crate::base::raster::Labels;
use crate::edit::gesture::Gesture;
use crate::edit::paint::{self, PaintRule, PixelRect};
use crate::predict::Prediction;

/// Which predicted pixels "accept" copies into the label.
#[derive(Clone, Debug, PartialEq)]
pub struct AcceptOptions {
    /// Only pixels whose confidence is at least this (0..1).
    pub min_confidence: f32,
    /// Only these predicted classes (indexed by id); `None` accepts every class.
    pub classes: Option<Vec<bool>>,
    /// Only where the label is still background.
    pub only_background: bool,
}

impl Default for AcceptOptions {
    fn default() -> Self {
        Self { min_confidence: 0.0, classes: None, only_background: false }
    }
}

/// Copies the prediction into `labels` where `options` and `rule` allow; the change joins
/// `gesture`. Returns the area that changed (`None` when nothing did or the sizes differ).
pub fn accept(
    labels: &mut Labels,
    gesture: &mut Gesture,
    prediction: &Prediction,
    options: &AcceptOptions,
    rule: &PaintRule,
) -> Option<PixelRect> {
    if prediction.size() != labels.size() {
        return None;
    }
    let cut = (options.min_confidence.clamp(0.0, 1.0) * 255.0).round() as u8;
    let current = labels.clone();
    let (w, h) = labels.size();
    paint::paint_pixels(labels, gesture, PixelRect::full(w, h), rule, |i| {
        let class = prediction.labels.pixels()[i];
        let sure = prediction.confidence.pixels()[i] >= cut;
        let wanted = options.classes.as_ref().is_none_or(|c| c.get(class as usize).copied().unwrap_or(false));
        let free = !options.only_background || current.pixels()[i] == 0;
        (sure && wanted && free).then_some(class)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::raster::Plane;

    #[test]
    fn accept_honours_threshold_classes_background_and_protection() {
        let p = Prediction::from_literal(&[1, 2, 3, 1, 2, 3], &[255, 100, 255, 255, 255, 255], 3);
        let start = Plane::from_pixels(3, 2, vec![0, 0, 0, 4, 0, 4]).unwrap();
        let run = |options: AcceptOptions, rule: PaintRule| {
            let mut l = start.clone();
            let mut g = Gesture::new(&l);
            accept(&mut l, &mut g, &p, &options, &rule);
            l.into_pixels()
        };
        assert_eq!(run(AcceptOptions::default(), PaintRule::default()), vec![1, 2, 3, 1, 2, 3]);
        let sure = AcceptOptions { min_confidence: 0.5, ..AcceptOptions::default() };
        assert_eq!(run(sure, PaintRule::default()), vec![1, 0, 3, 1, 2, 3]);
        let only_1 = AcceptOptions { classes: Some(vec![false, true]), ..AcceptOptions::default() };
        assert_eq!(run(only_1, PaintRule::default()), vec![1, 0, 0, 1, 0, 4]);
        let bg = AcceptOptions { only_background: true, ..AcceptOptions::default() };
        assert_eq!(run(bg, PaintRule::default()), vec![1, 2, 3, 4, 2, 4]);
        let mut protect = PaintRule::default();
        protect.protected[4] = true;
        assert_eq!(run(AcceptOptions::default(), protect), vec![1, 2, 3, 4, 2, 4]);
    }

    #[test]
    fn accept_is_one_undoable_edit() {
        let p = Prediction::from_literal(&[1; 200 * 100], &[255; 200 * 100], 200);
        let mut l = Plane::filled(200, 100, 0u8);
        let mut g = Gesture::new(&l);
        assert!(accept(&mut l, &mut g, &p, &AcceptOptions::default(), &PaintRule::default()).is_some());
        let edit = g.finish(&l).unwrap();
        assert!(l.pixels().iter().all(|&v| v == 1));
        edit.undo(&mut l);
        assert!(l.pixels().iter().all(|&v| v == 0));
    }
}
