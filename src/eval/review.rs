//! The rules of model review: which errors a filter selects and how they are coloured, the
//! largest error region a relabel issue is pinned to and the issue it suggests, the frame order
//! (worst first), and the totals over a set.

use super::metrics::{Confusion, Convention};
use super::predictions::FrameErrors;
use crate::base::classes::ClassSet;
use crate::base::raster::{self, Labels};
use crate::workflow::IssueKind;

/// Which errors the diff overlay shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum DiffFilter {
    /// Every class.
    #[default]
    All,
    /// Errors involving one class (as label or as prediction).
    Class(u8),
    /// Pixels labelled `.0` and predicted `.1` (a confusion-matrix cell).
    Cell(u8, u8),
}

impl DiffFilter {
    /// Whether a pixel labelled `label` and predicted `prediction` is an error this filter selects
    /// (what "send back at the error region" looks for).
    pub fn selects(self, label: u8, prediction: u8) -> bool {
        match self {
            DiffFilter::Cell(a, b) => label == a && prediction == b,
            DiffFilter::Class(c) => label != prediction && (label == c || prediction == c),
            DiffFilter::All => label != prediction,
        }
    }

    /// The issue that sending a frame back at this filter's errors suggests: the model seeing a
    /// class where the label has background suggests a missed artifact, any other disagreement a
    /// wrong class, with the model's class as the suggestion (0 when the filter names none).
    pub fn suggested_issue(self) -> (IssueKind, u8) {
        match self {
            DiffFilter::Cell(0, b) if b != 0 => (IssueKind::MissedArtifact, b),
            DiffFilter::Cell(_, b) => (IssueKind::WrongClass, b),
            DiffFilter::Class(c) => (IssueKind::WrongClass, c),
            DiffFilter::All => (IssueKind::WrongClass, 0),
        }
    }
}

/// Colours of the diff overlay.
pub const TRUE_POSITIVE: [u8; 4] = [40, 200, 80, 150];
/// Predicted a class the label does not have.
pub const FALSE_POSITIVE: [u8; 4] = [255, 60, 40, 230];
/// Missed a labelled class.
pub const FALSE_NEGATIVE: [u8; 4] = [40, 140, 255, 230];
/// A selected confusion cell.
pub const SELECTED_CELL: [u8; 4] = [255, 230, 0, 255];

/// RGBA overlay (transparent where nothing is shown): true positives of foreground classes green,
/// false positives red (predicted foreground where the label says otherwise), false negatives blue
/// (labelled foreground predicted otherwise); a `Cell` filter shows only its pixels, in yellow.
pub fn diff_overlay(labels: &Labels, prediction: &Labels, filter: DiffFilter) -> Vec<u8> {
    let mut out = vec![0u8; labels.pixels().len() * 4];
    for ((px, &g), &p) in out.chunks_exact_mut(4).zip(labels.pixels()).zip(prediction.pixels()) {
        let color = match filter {
            DiffFilter::Cell(a, b) => (g == a && p == b).then_some(SELECTED_CELL),
            DiffFilter::Class(c) if g != c && p != c => None,
            _ => {
                if g == p {
                    (g != 0).then_some(TRUE_POSITIVE)
                } else if p != 0 && (matches!(filter, DiffFilter::All) || filter == DiffFilter::Class(p)) {
                    Some(FALSE_POSITIVE)
                } else if g != 0 {
                    Some(FALSE_NEGATIVE)
                } else {
                    None
                }
            }
        };
        if let Some(c) = color {
            px.copy_from_slice(&c);
        }
    }
    out
}

/// RGBA overlay of pixels where two prediction sets disagree (magenta), and their count.
pub fn disagreement_overlay(a: &Labels, b: &Labels) -> (Vec<u8>, u64) {
    let mut out = vec![0u8; a.pixels().len() * 4];
    let mut n = 0;
    for ((px, &x), &y) in out.chunks_exact_mut(4).zip(a.pixels()).zip(b.pixels()) {
        if x != y {
            px.copy_from_slice(&[255, 0, 255, 230]);
            n += 1;
        }
    }
    (out, n)
}

/// Bounding box `(x, y, w, h)` of the largest 8-connected group of pixels for which `selected`
/// holds (the error region a relabel issue is pinned to).
pub fn largest_region(
    labels: &Labels,
    prediction: &Labels,
    selected: impl Fn(u8, u8) -> bool,
) -> Option<(u32, u32, u32, u32)> {
    let w = labels.width();
    let mask: Vec<u8> = labels.pixels().iter().zip(prediction.pixels()).map(|(&g, &p)| selected(g, p) as u8).collect();
    let plane = raster::Plane::from_pixels(w, labels.height(), mask)?;
    let (mut best, mut best_area) = (None, 0u32);
    let ids = plane.pixels();
    let mut seen = vec![false; ids.len()];
    for start in 0..ids.len() {
        if ids[start] == 0 || seen[start] {
            continue;
        }
        let (mut x0, mut y0, mut x1, mut y1, mut area) = (u32::MAX, u32::MAX, 0, 0, 0u32);
        let mut stack = vec![start];
        seen[start] = true;
        while let Some(i) = stack.pop() {
            let (x, y) = ((i % w as usize) as u32, (i / w as usize) as u32);
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
            area += 1;
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if nx < 0 || ny < 0 || nx >= w as i64 || ny >= labels.height() as i64 {
                        continue;
                    }
                    let j = (ny as usize) * w as usize + nx as usize;
                    if ids[j] != 0 && !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        if area > best_area {
            best_area = area;
            best = Some((x0, y0, x1 - x0 + 1, y1 - y0 + 1));
        }
    }
    best
}

/// Which per-frame uncertainty of a prediction set orders the queue (the values are stored with
/// the predictions, `crate::predict::uncertainty`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum UncertaintyKey {
    /// Mean `1 - margin` (the gap between the two most probable classes).
    #[default]
    Margin,
    /// Mean normalised entropy.
    Entropy,
}

impl UncertaintyKey {
    /// Lower-case name (`margin`, `entropy`).
    pub fn name(self) -> &'static str {
        match self {
            UncertaintyKey::Margin => "margin",
            UncertaintyKey::Entropy => "entropy",
        }
    }
}

/// How the frame list is ordered in model review.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum SortKey {
    /// Dataset order.
    #[default]
    Dataset,
    /// Per-frame mean IoU, worst first.
    WorstIou,
    /// One class's IoU, worst first.
    ClassIou(u8),
    /// False-positive pixels, most first.
    FalsePositives,
    /// False-negative pixels, most first.
    FalseNegatives,
    /// Pixels where prediction sets A and B disagree, most first.
    Disagreement,
    /// Set A's stored per-frame uncertainty, least certain first (needs no label: the queue of
    /// frames to verify next).
    LeastCertain(UncertaintyKey),
}

/// Errors of each frame of a set (indexed like the dataset's frames; `None`: not evaluated).
pub type FrameErrorList = Vec<Option<Result<FrameErrors, String>>>;

/// Orders `frames` (dataset indices) for review and, for a confusion-cell filter, keeps only the
/// frames that have such pixels. Frames without a value for the key go last, in dataset order.
/// `uncertainty(frame, key)`: set A's stored per-frame uncertainty.
pub fn order_frames(
    frames: &mut Vec<usize>,
    errors: &FrameErrorList,
    disagreement: Option<&[Option<u64>]>,
    uncertainty: &dyn Fn(usize, UncertaintyKey) -> Option<f64>,
    sort: SortKey,
    filter: DiffFilter,
) {
    let ok = |i: usize| errors.get(i).and_then(Option::as_ref).and_then(|e| e.as_ref().ok());
    if let DiffFilter::Cell(a, b) = filter {
        frames.retain(|&i| {
            ok(i).is_some_and(|e| {
                (a as usize) < e.confusion.classes()
                    && (b as usize) < e.confusion.classes()
                    && e.confusion.get(a as usize, b as usize) > 0
            })
        });
    }
    // Smaller first.
    let value = |i: usize| -> Option<f64> {
        match sort {
            SortKey::Dataset => Some(i as f64),
            SortKey::WorstIou => ok(i).map(|e| e.miou).filter(|v| !v.is_nan()),
            SortKey::ClassIou(c) => {
                ok(i).and_then(|e| e.per_class_iou.get(c as usize).copied()).filter(|v| !v.is_nan())
            }
            SortKey::FalsePositives => ok(i).map(|e| -(e.false_positives as f64)),
            SortKey::FalseNegatives => ok(i).map(|e| -(e.false_negatives as f64)),
            SortKey::Disagreement => disagreement.and_then(|d| d.get(i).copied().flatten()).map(|n| -(n as f64)),
            SortKey::LeastCertain(key) => uncertainty(i, key).map(|u| -u),
        }
    };
    if sort != SortKey::Dataset {
        frames.sort_by(|&x, &y| match (value(x), value(y)) {
            (Some(a), Some(b)) => a.total_cmp(&b),
            (Some(_), None) => std::cmp::Ordering::Less,
            (None, Some(_)) => std::cmp::Ordering::Greater,
            (None, None) => x.cmp(&y),
        });
    }
}

/// The summed confusion of every readable frame of a set, the number of such frames and the number
/// of frames whose files could not be read.
pub fn total_confusion(errors: &FrameErrorList, classes: usize) -> (Confusion, usize, usize) {
    let mut total = Confusion::new(classes);
    let (mut frames, mut bad) = (0, 0);
    for e in errors.iter().flatten() {
        match e {
            Ok(e) => {
                total.add(&e.confusion);
                frames += 1;
            }
            Err(_) => bad += 1,
        }
    }
    (total, frames, bad)
}

/// The IoU convention a class set is published with: MFNet's for MFNet, PST900's otherwise.
pub fn default_convention(classes: &ClassSet) -> Convention {
    if classes.name == "mfnet" { Convention::Mfnet } else { Convention::Pst900 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::raster::Plane;

    #[test]
    fn frame_errors_and_overlays() {
        let g = Plane::from_pixels(4, 1, vec![0u8, 1, 1, 2]).unwrap();
        let p = Plane::from_pixels(4, 1, vec![1u8, 1, 0, 2]).unwrap();
        let o = diff_overlay(&g, &p, DiffFilter::All);
        assert_eq!(&o[0..4], &FALSE_POSITIVE);
        assert_eq!(&o[4..8], &TRUE_POSITIVE);
        assert_eq!(&o[8..12], &FALSE_NEGATIVE);
        let cell = diff_overlay(&g, &p, DiffFilter::Cell(1, 0));
        assert_eq!(&cell[8..12], &SELECTED_CELL);
        assert_eq!(&cell[0..4], &[0, 0, 0, 0]);
        let class2 = diff_overlay(&g, &p, DiffFilter::Class(2));
        assert_eq!(&class2[12..16], &TRUE_POSITIVE);
        assert_eq!(&class2[0..4], &[0, 0, 0, 0], "class-1 error hidden");
        let (_, n) = disagreement_overlay(&g, &p);
        assert_eq!(n, 2);
    }

    #[test]
    fn largest_error_region_box() {
        let g = Plane::from_pixels(5, 3, vec![0u8; 15]).unwrap();
        let p = Plane::from_pixels(5, 3, vec![1u8, 0, 0, 2, 2, 0, 0, 0, 2, 2, 0, 0, 0, 0, 0]).unwrap();
        assert_eq!(largest_region(&g, &p, |a, b| a != b), Some((3, 0, 2, 2)));
        assert_eq!(largest_region(&g, &g, |a, b| a != b), None);
    }

    #[test]
    fn filters_select_errors_and_suggest_the_issue() {
        assert!(DiffFilter::All.selects(1, 2) && !DiffFilter::All.selects(2, 2));
        assert!(DiffFilter::Class(2).selects(1, 2) && DiffFilter::Class(2).selects(2, 0));
        assert!(!DiffFilter::Class(2).selects(1, 3) && !DiffFilter::Class(2).selects(2, 2));
        assert!(DiffFilter::Cell(0, 4).selects(0, 4) && !DiffFilter::Cell(0, 4).selects(4, 0));
        assert_eq!(DiffFilter::Cell(0, 4).suggested_issue(), (IssueKind::MissedArtifact, 4));
        assert_eq!(DiffFilter::Cell(3, 1).suggested_issue(), (IssueKind::WrongClass, 1));
        assert_eq!(DiffFilter::Class(2).suggested_issue(), (IssueKind::WrongClass, 2));
        assert_eq!(DiffFilter::All.suggested_issue(), (IssueKind::WrongClass, 0));
    }

    #[test]
    fn frames_sort_worst_first_and_a_cell_keeps_only_its_frames() {
        // Frame 0: perfect; frame 1: class 1 predicted as background; frame 2: not evaluated.
        let g = Plane::from_pixels(4, 1, vec![0u8, 1, 1, 1]).unwrap();
        let miss = Plane::from_pixels(4, 1, vec![0u8, 1, 0, 0]).unwrap();
        let errors: FrameErrorList =
            vec![Some(FrameErrors::compute(&g, &g, 2)), Some(FrameErrors::compute(&g, &miss, 2)), None];
        let mut frames = vec![0, 1, 2];
        order_frames(&mut frames, &errors, None, &|_, _| None, SortKey::WorstIou, DiffFilter::All);
        assert_eq!(frames, vec![1, 0, 2], "worst IoU first, unevaluated last");
        let mut frames = vec![0, 1, 2];
        order_frames(&mut frames, &errors, None, &|_, _| None, SortKey::Dataset, DiffFilter::Cell(1, 0));
        assert_eq!(frames, vec![1], "only frames with label-1-as-0 pixels");
        let mut frames = vec![0, 1, 2];
        order_frames(
            &mut frames,
            &errors,
            Some(&[Some(1), Some(9), Some(4)]),
            &|_, _| None,
            SortKey::Disagreement,
            DiffFilter::All,
        );
        assert_eq!(frames, vec![1, 2, 0]);
        let margins = [Some(0.1), None, Some(0.3)];
        let scores = |i: usize, key| {
            let m: Option<f64> = margins[i];
            if key == UncertaintyKey::Margin { m } else { m.map(|m| 1.0 - m) }
        };
        let mut frames = vec![0, 1, 2];
        order_frames(
            &mut frames,
            &errors,
            None,
            &scores,
            SortKey::LeastCertain(UncertaintyKey::Margin),
            DiffFilter::All,
        );
        assert_eq!(frames, vec![2, 0, 1], "least certain first, unscored last");
        let mut frames = vec![0, 1, 2];
        order_frames(
            &mut frames,
            &errors,
            None,
            &scores,
            SortKey::LeastCertain(UncertaintyKey::Entropy),
            DiffFilter::All,
        );
        assert_eq!(frames, vec![0, 2, 1]);
        let (total, n, bad) = total_confusion(&errors, 2);
        assert_eq!((n, bad, total.get(1, 0), total.get(1, 1)), (2, 0, 2, 4));
        assert_eq!(default_convention(&ClassSet::mfnet()), Convention::Mfnet);
        assert_eq!(default_convention(&ClassSet::pst900()), Convention::Pst900);
    }
}
