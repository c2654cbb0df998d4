//! Segmentation metrics computed the way the published evaluation code does: a u64 confusion
//! matrix (rows = label, columns = prediction) accumulated over frames, and IoU under the named
//! conventions `pst900`, `rtfnet` and `mfnet` (see `docs/USER_GUIDE.md`, "Evaluation").

use serde::Serialize;

use crate::base::raster::Labels;

/// How IoU and its mean are computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Convention {
    /// PST900 `eval_iou.py`: background included, TP/(TP+FP+FN) over the split, empty class = 0.
    Pst900,
    /// RTFNet `compute_results`: unlabelled class included, empty class = NaN.
    Rtfnet,
    /// MFNet `calculate_result`: IoU[0] forced to 0, class 0 left out of the denominators, mean over all.
    Mfnet,
}

impl Convention {
    /// The first class whose pixels the convention counts in denominators: 1 for `mfnet` (pixels
    /// labelled or predicted 0 are left out), 0 for the others.
    pub fn first_counted_class(self) -> usize {
        if self == Convention::Mfnet { 1 } else { 0 }
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Convention::Pst900 => "pst900",
            Convention::Rtfnet => "rtfnet",
            Convention::Mfnet => "mfnet",
        }
    }

    /// The class count the convention's benchmark uses.
    pub fn default_classes(self) -> usize {
        match self {
            Convention::Pst900 => 5,
            Convention::Rtfnet | Convention::Mfnet => 9,
        }
    }
}

impl std::str::FromStr for Convention {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "pst900" => Ok(Convention::Pst900),
            "rtfnet" => Ok(Convention::Rtfnet),
            "mfnet" => Ok(Convention::Mfnet),
            other => Err(format!("unknown convention {other:?} (pst900, rtfnet or mfnet)")),
        }
    }
}

/// A K x K confusion matrix of pixel counts; `get(label, prediction)`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Confusion {
    classes: usize,
    counts: Vec<u64>,
}

/// A pixel whose id is outside the class range.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{which} id {id} at pixel ({x}, {y}) is outside 0..{classes}")]
pub struct OutOfRange {
    /// "label" or "prediction".
    pub which: &'static str,
    /// The id.
    pub id: u8,
    /// Column.
    pub x: u32,
    /// Row.
    pub y: u32,
    /// Class count.
    pub classes: usize,
}

impl Confusion {
    /// An empty matrix for `classes` classes.
    pub fn new(classes: usize) -> Self {
        Self { classes, counts: vec![0; classes * classes] }
    }

    /// Class count.
    pub fn classes(&self) -> usize {
        self.classes
    }

    /// A matrix from its counts in row-major order (`None` unless there are `classes` squared).
    pub fn from_counts(classes: usize, counts: Vec<u64>) -> Option<Self> {
        (classes.checked_mul(classes) == Some(counts.len())).then_some(Self { classes, counts })
    }

    /// The counts in row-major order (label by prediction).
    pub fn counts(&self) -> &[u64] {
        &self.counts
    }

    /// Pixels with this label and prediction.
    pub fn get(&self, label: usize, prediction: usize) -> u64 {
        self.counts[label * self.classes + prediction]
    }

    /// Rows as vectors (for JSON and printing).
    pub fn rows(&self) -> Vec<Vec<u64>> {
        self.counts.chunks(self.classes).map(<[u64]>::to_vec).collect()
    }

    /// Total pixels counted.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// Adds another matrix.
    pub fn add(&mut self, other: &Confusion) {
        for (a, b) in self.counts.iter_mut().zip(&other.counts) {
            *a += b;
        }
    }

    /// Counts a label / prediction pair of equal size. Pixels whose label is `ignore` are skipped.
    /// An id outside the class range is an error (nothing is counted then).
    pub fn accumulate(&mut self, labels: &Labels, prediction: &Labels, ignore: Option<u8>) -> Result<(), OutOfRange> {
        debug_assert_eq!(labels.size(), prediction.size());
        let k = self.classes;
        // Fast path: ids below 16 (every benchmark's class set) count into a 16x16 table that stays
        // in L1; anything else falls back to a full 256x256 table.
        // Four interleaved tables break the store-to-load chain of a single histogram.
        let mut lanes = [[0u32; 256]; 4];
        let mut any_wide = 0u8;
        let (lp, pp) = (labels.pixels(), prediction.pixels());
        let mut chunks = lp.chunks_exact(4).zip(pp.chunks_exact(4));
        for (l4, p4) in &mut chunks {
            for j in 0..4 {
                let (l, p) = (l4[j], p4[j]);
                any_wide |= (l | p) & 0xF0;
                lanes[j][(((l & 15) as usize) << 4) | (p & 15) as usize] += 1;
            }
        }
        let tail = lp.len() - lp.len() % 4;
        for (&l, &p) in lp[tail..].iter().zip(&pp[tail..]) {
            any_wide |= (l | p) & 0xF0;
            lanes[0][(((l & 15) as usize) << 4) | (p & 15) as usize] += 1;
        }
        let wide = any_wide != 0;
        let mut small = [0u32; 256];
        for lane in &lanes {
            for (s, v) in small.iter_mut().zip(lane) {
                *s += v;
            }
        }
        // `side` x `side` table of counts indexed by (label, prediction).
        let (side, mut table): (usize, Vec<u64>) = if wide {
            let mut t = vec![0u64; 256 * 256];
            for (&l, &p) in labels.pixels().iter().zip(prediction.pixels()) {
                t[(l as usize) << 8 | p as usize] += 1;
            }
            (256, t)
        } else {
            (16, small.iter().map(|&c| c as u64).collect())
        };
        if let Some(ig) = ignore
            && (ig as usize) < side
        {
            table[ig as usize * side..(ig as usize + 1) * side].fill(0);
        }
        for l in 0..side {
            for p in 0..side {
                if table[l * side + p] != 0 && (l >= k || p >= k) {
                    let which = if l >= k { "label" } else { "prediction" };
                    let id = if l >= k { l } else { p } as u8;
                    let plane = if l >= k { labels } else { prediction };
                    let i = plane.pixels().iter().position(|&v| v == id).unwrap_or(0);
                    let w = plane.width().max(1) as usize;
                    return Err(OutOfRange { which, id, x: (i % w) as u32, y: (i / w) as u32, classes: k });
                }
            }
        }
        for l in 0..k.min(side) {
            for p in 0..k.min(side) {
                self.counts[l * k + p] += table[l * side + p];
            }
        }
        Ok(())
    }

    fn row_sum(&self, c: usize, from: usize) -> u64 {
        (from..self.classes).map(|p| self.get(c, p)).sum()
    }

    fn col_sum(&self, c: usize, from: usize) -> u64 {
        (from..self.classes).map(|g| self.get(g, c)).sum()
    }

    /// Per-class IoU under a convention (NaN where `rtfnet` finds a class absent from both).
    ///
    /// Rows are the label, columns the prediction. Class 2 below never occurs, so the conventions
    /// part ways on it: PST900 counts it as 0, RTFNet as NaN (left out of a NaN-ignoring mean),
    /// and MFNet also forces class 0 to 0.
    ///
    /// ```
    /// use rgbt_label::base::raster::Plane;
    /// use rgbt_label::eval::metrics::{Confusion, Convention};
    ///
    /// let label      = Plane::from_pixels(4, 1, vec![0u8, 0, 1, 1]).unwrap();
    /// let prediction = Plane::from_pixels(4, 1, vec![0u8, 1, 1, 1]).unwrap();
    /// let mut cf = Confusion::new(3);
    /// cf.accumulate(&label, &prediction, None).unwrap();
    /// assert_eq!(cf.rows(), vec![
    ///     vec![1, 1, 0],
    ///     vec![0, 2, 0],
    ///     vec![0, 0, 0],
    /// ]);
    /// let pst = cf.iou(Convention::Pst900);
    /// assert!((pst[0] - 0.5).abs() < 1e-9 && (pst[1] - 2.0 / 3.0).abs() < 1e-9 && pst[2] == 0.0);
    /// assert!(cf.iou(Convention::Rtfnet)[2].is_nan());
    /// assert_eq!(cf.iou(Convention::Mfnet)[0], 0.0);
    /// ```
    pub fn iou(&self, convention: Convention) -> Vec<f64> {
        (0..self.classes)
            .map(|c| {
                let tp = self.get(c, c) as f64;
                match convention {
                    Convention::Pst900 => {
                        let denom = self.row_sum(c, 0) as f64 + self.col_sum(c, 0) as f64 - tp;
                        tp / (denom + 1e-15)
                    }
                    Convention::Rtfnet => {
                        let denom = self.row_sum(c, 0) as f64 + self.col_sum(c, 0) as f64 - tp;
                        if denom == 0.0 { f64::NAN } else { tp / denom }
                    }
                    Convention::Mfnet => {
                        if c == 0 {
                            return 0.0;
                        }
                        let denom = self.row_sum(c, 1) as f64 + self.col_sum(c, 1) as f64 - tp;
                        if denom == 0.0 { 0.0 } else { tp / denom }
                    }
                }
            })
            .collect()
    }

    /// Pixel accuracy (for `mfnet`, row and column 0 are left out as its code does).
    pub fn pixel_accuracy(&self, convention: Convention) -> f64 {
        let from = if convention == Convention::Mfnet { 1 } else { 0 };
        let correct: u64 = (from..self.classes).map(|c| self.get(c, c)).sum();
        let total: u64 = (from..self.classes).map(|c| self.row_sum(c, from)).sum();
        if total == 0 { 0.0 } else { correct as f64 / total as f64 }
    }

    /// Per-class precision TP / (TP + FP); NaN when nothing was predicted as the class. Counted
    /// the way the convention counts its IoU: under `mfnet`, pixels labelled 0 are left out of the
    /// denominators and class 0 itself has none (NaN).
    pub fn precision(&self, convention: Convention) -> Vec<f64> {
        let from = convention.first_counted_class();
        (0..self.classes)
            .map(|c| if c < from { f64::NAN } else { ratio(self.get(c, c), self.col_sum(c, from)) })
            .collect()
    }

    /// Per-class recall TP / (TP + FN); NaN when the class never occurs in the labels. Under
    /// `mfnet`, pixels predicted 0 are left out of the denominators and class 0 has none (NaN), as
    /// in its IoU.
    pub fn recall(&self, convention: Convention) -> Vec<f64> {
        let from = convention.first_counted_class();
        (0..self.classes)
            .map(|c| if c < from { f64::NAN } else { ratio(self.get(c, c), self.row_sum(c, from)) })
            .collect()
    }

    /// Mean IoU of one frame for review queues: over the classes present in its label or prediction.
    pub fn frame_iou(&self) -> f64 {
        let ious = self.iou(Convention::Rtfnet);
        mean_ignoring_nan(&ious)
    }
}

fn ratio(a: u64, b: u64) -> f64 {
    if b == 0 { f64::NAN } else { a as f64 / b as f64 }
}

/// Mean of all entries (NaN if any is NaN).
pub fn mean(values: &[f64]) -> f64 {
    if values.is_empty() { f64::NAN } else { values.iter().sum::<f64>() / values.len() as f64 }
}

/// Mean of the entries that are not NaN.
pub fn mean_ignoring_nan(values: &[f64]) -> f64 {
    let kept: Vec<f64> = values.iter().copied().filter(|v| !v.is_nan()).collect();
    mean(&kept)
}

/// Nearest-neighbour resize with Pillow's sampling phase: destination pixel `x` reads source pixel
/// `floor((x + 0.5) * src / dst)`, so an exact 2:1 downscale takes the odd pixel (2x+1), as PST900's
/// evaluation at 640x360 does.
pub fn resize_nearest(src: &Labels, width: u32, height: u32) -> Labels {
    let (sw, sh) = src.size();
    if (sw, sh) == (width, height) {
        return src.clone();
    }
    let xs: Vec<usize> = (0..width)
        .map(|x| (((x as f64 + 0.5) * sw as f64 / width as f64).floor() as usize).min(sw as usize - 1))
        .collect();
    let mut out = Vec::with_capacity((width * height) as usize);
    for y in 0..height {
        let sy = (((y as f64 + 0.5) * sh as f64 / height as f64).floor() as u32).min(sh - 1);
        let row = src.row(sy);
        out.extend(xs.iter().map(|&sx| row[sx]));
    }
    crate::base::raster::Plane::from_pixels(width, height, out)
        .unwrap_or_else(|| crate::base::raster::Plane::filled(width, height, 0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::raster::Plane;
    use proptest::prelude::*;

    fn from_rows(rows: &[&[u64]]) -> Confusion {
        let k = rows.len();
        Confusion { classes: k, counts: rows.iter().flat_map(|r| r.iter().copied()).collect() }
    }

    fn close(a: &[f64], b: &[f64]) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!((x.is_nan() && y.is_nan()) || (x - y).abs() < 5e-5, "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn worked_example_a() {
        let cf = from_rows(&[&[50, 4, 2], &[3, 20, 1], &[1, 2, 10]]);
        close(&cf.iou(Convention::Pst900), &[0.8333, 0.6667, 0.6250]);
        close(&cf.iou(Convention::Rtfnet), &[0.8333, 0.6667, 0.6250]);
        close(&[mean(&cf.iou(Convention::Pst900))], &[0.7083]);
        close(&cf.iou(Convention::Mfnet), &[0.0, 20.0 / 23.0, 10.0 / 13.0]);
        close(&[mean(&cf.iou(Convention::Mfnet))], &[0.5463]);
    }

    #[test]
    fn worked_example_b_empty_class() {
        let cf = from_rows(&[&[50, 5, 0], &[3, 20, 0], &[0, 0, 0]]);
        close(&cf.iou(Convention::Pst900), &[0.8621, 0.7143, 0.0]);
        close(&[mean(&cf.iou(Convention::Pst900))], &[0.5255]);
        let r = cf.iou(Convention::Rtfnet);
        assert!(r[2].is_nan() && mean(&r).is_nan());
        close(&[mean_ignoring_nan(&r)], &[0.7882]);
    }

    #[test]
    fn worked_example_c_real_confusion() {
        let cf = from_rows(&[
            &[64727386, 13619, 26022, 11389, 19358],
            &[4076, 186845, 648, 3, 0],
            &[14970, 128, 902797, 0, 3],
            &[7968, 110, 2630, 124399, 1093],
            &[26538, 0, 0, 14, 285204],
        ]);
        close(&cf.iou(Convention::Pst900), &[0.9981, 0.9095, 0.9531, 0.8428, 0.8585]);
        close(&[mean(&cf.iou(Convention::Pst900))], &[0.9124]);
        close(&cf.iou(Convention::Mfnet), &[0.0, 0.9953, 0.9962, 0.9700, 0.9961]);
        close(&[mean(&cf.iou(Convention::Mfnet))], &[0.7915]);
        // Precision and recall count what the convention's IoU counts: under mfnet, class 0 has
        // none and pixels labelled (precision) or predicted (recall) 0 are left out.
        close(&cf.precision(Convention::Pst900)[1..2], &[186845.0 / (186845.0 + 13619.0 + 128.0 + 110.0)]);
        close(&cf.precision(Convention::Mfnet)[1..2], &[186845.0 / (186845.0 + 128.0 + 110.0)]);
        close(&cf.recall(Convention::Mfnet)[1..2], &[186845.0 / (186845.0 + 648.0 + 3.0)]);
        assert!(cf.precision(Convention::Mfnet)[0].is_nan() && cf.recall(Convention::Mfnet)[0].is_nan());
    }

    #[test]
    fn accumulate_counts_ignores_and_rejects_out_of_range() {
        let l = Plane::from_pixels(4, 1, vec![0u8, 1, 1, 255]).unwrap();
        let p = Plane::from_pixels(4, 1, vec![0u8, 1, 2, 1]).unwrap();
        let mut cf = Confusion::new(3);
        cf.accumulate(&l, &p, Some(255)).unwrap();
        assert_eq!(cf.rows(), vec![vec![1, 0, 0], vec![0, 1, 1], vec![0, 0, 0]]);
        let err = Confusion::new(3).accumulate(&l, &p, None).unwrap_err();
        assert_eq!((err.which, err.id, err.x), ("label", 255, 3));
        assert!((cf.pixel_accuracy(Convention::Pst900) - 2.0 / 3.0).abs() < 1e-12);
        close(&cf.precision(Convention::Pst900), &[1.0, 1.0, 0.0]);
        close(&cf.recall(Convention::Pst900), &[1.0, 0.5, f64::NAN]);
    }

    #[test]
    fn nearest_downscale_takes_the_odd_pixel() {
        let src = Plane::from_pixels(4, 2, vec![0u8, 1, 2, 3, 4, 5, 6, 7]).unwrap();
        assert_eq!(resize_nearest(&src, 2, 1).pixels(), &[5, 7]);
        assert_eq!(resize_nearest(&src, 4, 2), src);
    }

    proptest! {
        #[test]
        fn confusion_sums_to_pixels_and_iou_is_bounded(
            px in prop::collection::vec((0u8..4, 0u8..4), 1..400)
        ) {
            let n = px.len() as u32;
            let l = Plane::from_pixels(n, 1, px.iter().map(|p| p.0).collect()).unwrap();
            let p = Plane::from_pixels(n, 1, px.iter().map(|p| p.1).collect()).unwrap();
            let mut cf = Confusion::new(4);
            cf.accumulate(&l, &p, None).unwrap();
            prop_assert_eq!(cf.total(), n as u64);
            for conv in [Convention::Pst900, Convention::Rtfnet, Convention::Mfnet] {
                for v in cf.iou(conv) {
                    prop_assert!(v.is_nan() || (0.0..=1.0).contains(&v));
                }
            }
            // Swapping label and prediction leaves IoU unchanged (it is symmetric).
            let mut swapped = Confusion::new(4);
            swapped.accumulate(&p, &l, None).unwrap();
            let (a, b) = (cf.iou(Convention::Pst900), swapped.iou(Convention::Pst900));
            for (x, y) in a.iter().zip(&b) {
                prop_assert!((x - y).abs() < 1e-12);
            }
            // Perfect prediction gives IoU 1 for every present class.
            let mut perfect = Confusion::new(4);
            perfect.accumulate(&l, &l, None).unwrap();
            for v in perfect.iou(Convention::Rtfnet) {
                prop_assert!(v.is_nan() || (v - 1.0).abs() < 1e-12);
            }
        }
    }
}
