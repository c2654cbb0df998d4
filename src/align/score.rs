//! How well a frame's registered thermal agrees with its RGB: the normalised cross-correlation of
//! the two images' gradient magnitudes (edges), at the registration as it is and over shifts of up
//! to [`MAX_SHIFT_PX`] pixels. A well-registered frame peaks at no shift; a misregistered one peaks
//! elsewhere, and the shift says by how much and which way. Edges are compared rather than
//! intensities because RGB and LWIR brightness are unrelated, while object outlines show in both.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::base::jobs::{Cancel, Progress};
use crate::base::raster::{self, Gray8, Rgb8};
use crate::dataset::Dataset;
use crate::dataset::index::Session;

/// The widest shift searched, in RGB pixels, each way.
pub const MAX_SHIFT_PX: u32 = 20;
/// Images are compared about this wide (box-averaged down): about 25 ms a 1280x720 frame.
const WORK_WIDTH: u32 = 320;
/// A peak must beat the search window's mean correlation by this much to count as a finding.
const CLEAR_PEAK: f32 = 0.05;

/// The agreement of one frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AlignmentScore {
    /// Edge correlation at the registration as it is (-1..1; higher is better).
    pub at_zero: f32,
    /// The best edge correlation over the shifts searched.
    pub best: f32,
    /// The shift (RGB pixels, thermal moved by it) where the correlation peaks.
    pub shift: (f32, f32),
    /// Whether the peak stands out of the search window (images with too few edges have none).
    pub clear_peak: bool,
}

impl AlignmentScore {
    /// How far off the frame looks, in RGB pixels: the peak's distance from no shift, 0 when the
    /// peak is not clear. Lists sort by it, worst first.
    pub fn misalignment_px(&self) -> f32 {
        if self.clear_peak { self.shift.0.hypot(self.shift.1) } else { 0.0 }
    }

    /// The shift to whole pixels, without a "-0".
    pub fn shift_rounded(&self) -> (i32, i32) {
        (self.shift.0.round() as i32, self.shift.1.round() as i32)
    }

    /// "edges 0.42, best at (-6, -12) px"-style text.
    pub fn describe(&self) -> String {
        if self.clear_peak {
            let (x, y) = self.shift_rounded();
            format!("edges {:.2} as registered, {:.2} at ({x:+}, {y:+}) px", self.at_zero, self.best)
        } else {
            format!("edges {:.2}; no clear peak (too few edges to judge)", self.at_zero)
        }
    }
}

/// Why a frame cannot be scored.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ScoreError {
    /// RGB and thermal differ in size.
    #[error("RGB is {rgb_w}x{rgb_h} but the registered thermal is {t_w}x{t_h}")]
    Size {
        /// RGB width.
        rgb_w: u32,
        /// RGB height.
        rgb_h: u32,
        /// Thermal width.
        t_w: u32,
        /// Thermal height.
        t_h: u32,
    },
    /// Too little of the thermal image is valid (not holes) to compare.
    #[error("the thermal image is almost all holes")]
    NoThermal,
}

/// A downsampled gradient-magnitude image with a validity mask.
struct Edges {
    w: usize,
    h: usize,
    value: Vec<f32>,
    valid: Vec<bool>,
}

/// Box-averages `values` (`w` x `h`, `None` = hole) by `factor`; a block with more than half holes
/// is invalid.
fn downsample(values: &dyn Fn(usize) -> Option<f32>, w: usize, h: usize, factor: usize) -> (Vec<f32>, Vec<bool>) {
    let (bw, bh) = (w / factor, h / factor);
    let mut out = vec![0f32; bw * bh];
    let mut valid = vec![false; bw * bh];
    for by in 0..bh {
        for bx in 0..bw {
            let (mut sum, mut n) = (0f32, 0usize);
            for y in by * factor..(by + 1) * factor {
                for x in bx * factor..(bx + 1) * factor {
                    if let Some(v) = values(y * w + x) {
                        sum += v;
                        n += 1;
                    }
                }
            }
            if 2 * n > factor * factor {
                out[by * bw + bx] = sum / n as f32;
                valid[by * bw + bx] = true;
            }
        }
    }
    (out, valid)
}

/// Sobel gradient magnitude of a downsampled image; invalid where any of its 3x3 is invalid.
fn edges(img: &[f32], valid: &[bool], w: usize, h: usize) -> Edges {
    let mut value = vec![0f32; w * h];
    let mut ok = vec![false; w * h];
    for y in 1..h.saturating_sub(1) {
        for x in 1..w - 1 {
            let at = |dx: isize, dy: isize| ((y as isize + dy) as usize) * w + (x as isize + dx) as usize;
            if (-1..=1).any(|dy| (-1..=1).any(|dx| !valid[at(dx, dy)])) {
                continue;
            }
            let p = |dx, dy| img[at(dx, dy)];
            let gx = p(1, -1) + 2.0 * p(1, 0) + p(1, 1) - p(-1, -1) - 2.0 * p(-1, 0) - p(-1, 1);
            let gy = p(-1, 1) + 2.0 * p(0, 1) + p(1, 1) - p(-1, -1) - 2.0 * p(0, -1) - p(1, -1);
            value[y * w + x] = gx.hypot(gy);
            ok[y * w + x] = true;
        }
    }
    Edges { w, h, value, valid: ok }
}

/// Normalised cross-correlation of `a` and `b` moved by (`sx`, `sy`) over the pixels valid in both.
fn ncc(a: &Edges, b: &Edges, sx: isize, sy: isize) -> Option<f32> {
    let (mut n, mut sa, mut sb, mut saa, mut sbb, mut sab) = (0f64, 0f64, 0f64, 0f64, 0f64, 0f64);
    for y in 0..a.h {
        let by = y as isize + sy;
        if by < 0 || by >= b.h as isize {
            continue;
        }
        for x in 0..a.w {
            let bx = x as isize + sx;
            if bx < 0 || bx >= b.w as isize {
                continue;
            }
            let (i, j) = (y * a.w + x, by as usize * b.w + bx as usize);
            if !(a.valid[i] && b.valid[j]) {
                continue;
            }
            let (va, vb) = (f64::from(a.value[i]), f64::from(b.value[j]));
            n += 1.0;
            sa += va;
            sb += vb;
            saa += va * va;
            sbb += vb * vb;
            sab += va * vb;
        }
    }
    if n < 64.0 {
        return None;
    }
    let cov = sab / n - (sa / n) * (sb / n);
    let (var_a, var_b) = (saa / n - (sa / n).powi(2), sbb / n - (sb / n).powi(2));
    (var_a > 1e-12 && var_b > 1e-12).then(|| (cov / (var_a * var_b).sqrt()) as f32)
}

/// Scores a frame: `thermal` is registered into the RGB frame (0 = hole), the same size as `rgb`.
pub fn alignment_score(rgb: &Rgb8, thermal: &Gray8) -> Result<AlignmentScore, ScoreError> {
    if rgb.size() != thermal.size() {
        return Err(ScoreError::Size {
            rgb_w: rgb.width(),
            rgb_h: rgb.height(),
            t_w: thermal.width(),
            t_h: thermal.height(),
        });
    }
    let (w, h) = (rgb.width() as usize, rgb.height() as usize);
    let factor = (rgb.width() / WORK_WIDTH).max(1) as usize;
    let (bw, bh) = (w / factor, h / factor);
    let rgb_px = rgb.pixels();
    let luma = |i: usize| {
        let [r, g, b] = rgb_px[i];
        Some(0.299 * f32::from(r) + 0.587 * f32::from(g) + 0.114 * f32::from(b))
    };
    let t_px = thermal.pixels();
    let heat = |i: usize| (t_px[i] != 0).then(|| f32::from(t_px[i]));
    let (a, a_valid) = downsample(&luma, w, h, factor);
    let (b, b_valid) = downsample(&heat, w, h, factor);
    if b_valid.iter().filter(|&&v| v).count() < 256.min(bw * bh / 4).max(16) {
        return Err(ScoreError::NoThermal);
    }
    let (ea, eb) = (edges(&a, &a_valid, bw, bh), edges(&b, &b_valid, bw, bh));
    // A shift past a quarter of the compared image leaves too little overlap to judge, and the
    // grid's cost grows with its square (a 64x36 frame searched ±20 px took 8 ms for nothing).
    let reach = (MAX_SHIFT_PX.div_ceil(factor as u32) as usize).min(bw / 4).min(bh / 4).max(1) as isize;
    let side = (2 * reach + 1) as usize;
    // A thermal edge at x + s lines up with the RGB edge at x when the thermal is moved by -s; the
    // reported shift is the move that aligns it.
    let grid: Vec<Option<f32>> = (0..side * side)
        .into_par_iter()
        .map(|k| ncc(&ea, &eb, (k % side) as isize - reach, (k / side) as isize - reach))
        .collect();
    let at = |sx: isize, sy: isize| at_opt(&grid, side, reach, sx, sy);
    let at_zero = at(0, 0).ok_or(ScoreError::NoThermal)?;
    let (mut best, mut best_at) = (at_zero, (0isize, 0isize));
    for sy in -reach..=reach {
        for sx in -reach..=reach {
            if let Some(v) = at(sx, sy).filter(|&v| v > best) {
                best = v;
                best_at = (sx, sy);
            }
        }
    }
    let known: Vec<f32> = grid.iter().flatten().copied().collect();
    let mean = known.iter().sum::<f32>() / known.len().max(1) as f32;
    // Sub-block peak by a parabola through the neighbours, where they exist.
    let refine = |minus: Option<f32>, plus: Option<f32>| match (minus, plus) {
        (Some(m), Some(p)) if m + p - 2.0 * best < 0.0 => (0.5 * (m - p) / (m + p - 2.0 * best)).clamp(-0.5, 0.5),
        _ => 0.0,
    };
    let (sx, sy) = best_at;
    let (fx, fy) = (refine(at(sx - 1, sy), at(sx + 1, sy)), refine(at(sx, sy - 1), at(sx, sy + 1)));
    let f = factor as f32;
    Ok(AlignmentScore {
        at_zero,
        best,
        shift: (-(sx as f32 + fx) * f, -(sy as f32 + fy) * f),
        clear_peak: best - mean > CLEAR_PEAK,
    })
}

/// The grid value at a shift, `None` outside the grid or where nothing overlapped.
fn at_opt(grid: &[Option<f32>], side: usize, reach: isize, sx: isize, sy: isize) -> Option<f32> {
    if sx.abs() > reach || sy.abs() > reach {
        return None;
    }
    grid[((sy + reach) as usize) * side + (sx + reach) as usize]
}

/// The share of valid pixels an edge mask marks (its strongest gradients).
const EDGE_SHARE: f32 = 0.05;
/// Gradients weaker than this (Sobel magnitude on 0..255 values, after the blur) are never edges,
/// so a flat image shows none.
const MIN_EDGE: f32 = 24.0;
/// Radius of the box blur before the edges are found, pixels.
const EDGE_BLUR: usize = 2;

/// Full-resolution edges of an 8-bit image for display: 255 where the Sobel gradient of the
/// slightly blurred image is among the strongest [`EDGE_SHARE`] of pixels (and at least
/// [`MIN_EDGE`]), else 0; holes (0) and their
/// neighbours are never edges, so hole borders do not pose as object outlines.
pub fn edge_mask_gray(img: &Gray8) -> Gray8 {
    let px = img.pixels();
    edge_mask(img.width() as usize, img.height() as usize, &|i| (px[i] != 0).then(|| f32::from(px[i])))
}

/// [`edge_mask_gray`] of a colour image's luma.
pub fn edge_mask_rgb(img: &Rgb8) -> Gray8 {
    let px = img.pixels();
    edge_mask(img.width() as usize, img.height() as usize, &|i| {
        let [r, g, b] = px[i];
        Some(0.299 * f32::from(r) + 0.587 * f32::from(g) + 0.114 * f32::from(b))
    })
}

/// A separable box blur of radius [`EDGE_BLUR`] over the valid pixels (holes stay holes and do not
/// bleed in), so sensor noise, strong in LWIR, does not pose as edges.
fn blur_valid(values: &[Option<f32>], w: usize, h: usize) -> Vec<Option<f32>> {
    let r = EDGE_BLUR;
    let pass = |src: &[Option<f32>], along_rows: bool| -> Vec<Option<f32>> {
        (0..w * h)
            .into_par_iter()
            .map(|i| {
                src[i]?;
                let (x, y) = (i % w, i / w);
                let (mut sum, mut n) = (0f32, 0u32);
                let (lo, hi) = if along_rows {
                    (x.saturating_sub(r), (x + r).min(w - 1))
                } else {
                    (y.saturating_sub(r), (y + r).min(h - 1))
                };
                for k in lo..=hi {
                    let j = if along_rows { y * w + k } else { k * w + x };
                    if let Some(v) = src[j] {
                        sum += v;
                        n += 1;
                    }
                }
                Some(sum / n as f32)
            })
            .collect()
    };
    pass(&pass(values, true), false)
}

fn edge_mask(w: usize, h: usize, value: &(dyn Fn(usize) -> Option<f32> + Sync)) -> Gray8 {
    let raw: Vec<Option<f32>> = (0..w * h).map(value).collect();
    let values = blur_valid(&raw, w, h);
    let magnitude: Vec<Option<f32>> = (0..w * h)
        .into_par_iter()
        .map(|i| {
            let (x, y) = (i % w, i / w);
            if x == 0 || y == 0 || x + 1 >= w || y + 1 >= h {
                return None;
            }
            let p = |dx: isize, dy: isize| values[(y as isize + dy) as usize * w + (x as isize + dx) as usize];
            let mut n = [[0f32; 3]; 3];
            for (dy, row) in n.iter_mut().enumerate() {
                for (dx, cell) in row.iter_mut().enumerate() {
                    *cell = p(dx as isize - 1, dy as isize - 1)?;
                }
            }
            let gx = n[0][2] + 2.0 * n[1][2] + n[2][2] - n[0][0] - 2.0 * n[1][0] - n[2][0];
            let gy = n[2][0] + 2.0 * n[2][1] + n[2][2] - n[0][0] - 2.0 * n[0][1] - n[0][2];
            Some(gx.hypot(gy))
        })
        .collect();
    // The threshold from a histogram of magnitudes (Sobel on 0..255 stays below 1,443).
    let mut histogram = vec![0usize; 1444];
    let mut valid = 0usize;
    for m in magnitude.iter().flatten() {
        histogram[(*m as usize).min(1443)] += 1;
        valid += 1;
    }
    let wanted = (valid as f32 * EDGE_SHARE) as usize;
    let (mut above, mut threshold) = (0usize, histogram.len());
    while threshold > 0 && above < wanted {
        threshold -= 1;
        above += histogram[threshold];
    }
    let threshold = (threshold as f32).max(MIN_EDGE);
    let mask = magnitude.iter().map(|m| if m.is_some_and(|m| m >= threshold) { 255 } else { 0 }).collect();
    Gray8::from_pixels(w as u32, h as u32, mask).unwrap_or_else(|| Gray8::filled(w as u32, h as u32, 0))
}

/// The index tag of a stored score: names the computation, so a change to it (work width, shift
/// range, peak test) must change the tag.
const INDEX_TAG: &str = "alignment-edges-v2";

/// Scores `frames` (dataset indices) in parallel from their RGB and (registered) 8-bit thermal;
/// `progress` counts frames, `cancel` stops between frames (the rest are left out). Scores of
/// frames whose files are unchanged come from the dataset's index.
pub fn score_frames(
    dataset: &Dataset,
    frames: &[usize],
    cancel: &Cancel,
    progress: &Progress,
) -> Vec<(usize, Result<AlignmentScore, String>)> {
    score_frames_indexed(dataset, frames, cancel, progress, dataset.index_session().as_ref())
}

/// [`score_frames`] with an index session the caller already holds (`None`: no index).
pub fn score_frames_indexed(
    dataset: &Dataset,
    frames: &[usize],
    cancel: &Cancel,
    progress: &Progress,
    index: Option<&Session>,
) -> Vec<(usize, Result<AlignmentScore, String>)> {
    progress.set_total(frames.len() as u64);
    frames
        .par_iter()
        .filter_map(|&i| {
            if cancel.is_cancelled() {
                return None;
            }
            let result = match (index, dataset.frames().get(i)) {
                (Some(index), Some(entry)) => {
                    // The thermal image is the 8-bit file, or MFNet's alpha channel in the RGB file.
                    let inputs: Vec<std::path::PathBuf> = entry.thermal().into_iter().chain(entry.rgb()).collect();
                    let inputs: Vec<&std::path::Path> = inputs.iter().map(|p| p.as_path()).collect();
                    index.derived(&inputs, INDEX_TAG, || score_frame(dataset, i))
                }
                _ => score_frame(dataset, i),
            };
            progress.add(1);
            Some((i, result))
        })
        .collect()
}

/// Scores one frame of a dataset (an error names the file or what is missing). Reads only the
/// colour and 8-bit thermal images.
pub fn score_frame(dataset: &Dataset, index: usize) -> Result<AlignmentScore, String> {
    let entry = dataset.frame(index).map_err(|e| e.to_string())?;
    let name = entry.name.as_str();
    if entry.camera.is_some() {
        // Camera files decode through their own reader (and have no index).
        let data = dataset.load_frame(index).map_err(|e| e.to_string())?;
        return match (&data.rgb, &data.thermal) {
            (Some(rgb), Some(thermal)) => alignment_score(rgb, thermal).map_err(|e| format!("{name}: {e}")),
            _ => Err(format!("{name}: needs both RGB and thermal")),
        };
    }
    let rgb_path = entry.rgb().ok_or_else(|| format!("{name}: needs both RGB and thermal"))?;
    let (rgb, thermal) = match (entry.thermal(), dataset.format()) {
        (Some(thermal), _) => rayon::join(|| raster::read_rgb8(&rgb_path), || raster::read_gray8(&thermal)),
        (None, crate::dataset::Format::Mfnet) => {
            let (rgb, thermal) = raster::read_rgbt(&rgb_path).map_err(|e| e.to_string())?;
            (Ok(rgb), Ok(thermal))
        }
        (None, _) => return Err(format!("{name}: needs both RGB and thermal")),
    };
    let (rgb, thermal) = (rgb.map_err(|e| e.to_string())?, thermal.map_err(|e| e.to_string())?);
    alignment_score(&rgb, &thermal).map_err(|e| format!("{name}: {e}"))
}

/// Frame indices ordered worst-aligned first: the largest clear misalignment, then the weakest
/// edge agreement as registered; frames without a score go last in dataset order.
pub fn worst_first(scores: impl IntoIterator<Item = (usize, Option<AlignmentScore>)>) -> Vec<usize> {
    let mut order: Vec<(usize, Option<AlignmentScore>)> = scores.into_iter().collect();
    order.sort_by(|(ia, a), (ib, b)| match (a, b) {
        (Some(a), Some(b)) => {
            b.misalignment_px().total_cmp(&a.misalignment_px()).then(a.at_zero.total_cmp(&b.at_zero)).then(ia.cmp(ib))
        }
        (Some(_), None) => std::cmp::Ordering::Less,
        (None, Some(_)) => std::cmp::Ordering::Greater,
        (None, None) => ia.cmp(ib),
    });
    order.into_iter().map(|(i, _)| i).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::raster::Plane;

    /// A scene of bright and dark rectangles; thermal shows the same outlines with other values,
    /// moved by (`dx`, `dy`) pixels, with a band of holes.
    fn pair(dx: i64, dy: i64) -> (Rgb8, Gray8) {
        let (w, h) = (640i64, 360i64);
        let inside = |x: i64, y: i64| {
            ((100..220).contains(&x) && (80..200).contains(&y))
                || ((300..360).contains(&x) && (150..330).contains(&y))
                || ((450..600).contains(&x) && (40..120).contains(&y))
                || (x - 480).pow(2) + (y - 250).pow(2) < 50 * 50
        };
        let rgb = Plane::from_pixels(
            w as u32,
            h as u32,
            (0..w * h).map(|i| if inside(i % w, i / w) { [200, 180, 150] } else { [40, 50, 60] }).collect(),
        )
        .unwrap();
        let thermal = Plane::from_pixels(
            w as u32,
            h as u32,
            (0..w * h)
                .map(|i| {
                    let (x, y) = (i % w, i / w);
                    if x < 12 {
                        0
                    } else if inside(x - dx, y - dy) {
                        90
                    } else {
                        160
                    }
                })
                .collect(),
        )
        .unwrap();
        (rgb, thermal)
    }

    #[test]
    fn an_aligned_pair_peaks_at_no_shift_and_a_shifted_one_at_its_shift() {
        let (rgb, thermal) = pair(0, 0);
        let s = alignment_score(&rgb, &thermal).unwrap();
        assert!(s.clear_peak && s.misalignment_px() < 1.0, "{s:?}");
        assert!(s.at_zero > 0.8, "{s:?}");
        // Thermal drawn 8 px right and 6 px up: moving it by (-8, +6) aligns it.
        let (rgb, thermal) = pair(8, -6);
        let off = alignment_score(&rgb, &thermal).unwrap();
        assert!((off.shift.0 + 8.0).abs() <= 1.5 && (off.shift.1 - 6.0).abs() <= 1.5, "{off:?}");
        assert!(off.at_zero < s.at_zero - 0.3 && off.best > 0.8, "{off:?}");
        assert!(off.misalignment_px() > 8.0, "{off:?}");
    }

    #[test]
    fn edge_masks_mark_outlines_but_not_flat_areas_or_hole_borders() {
        let (rgb, thermal) = pair(0, 0);
        let edges = edge_mask_rgb(&rgb);
        // The first rectangle's left side at x = 100, rows 80..200.
        assert_eq!(edges.get(100, 140), Some(255));
        assert_eq!(edges.get(160, 140), Some(0), "inside the rectangle");
        assert_eq!(edges.get(20, 20), Some(0), "flat background");
        let t_edges = edge_mask_gray(&thermal);
        assert_eq!(t_edges.get(100, 140), Some(255));
        assert!((0..360).all(|y| t_edges.get(12, y) == Some(0)), "the hole border at x = 12 is no edge");
        assert!(edge_mask_gray(&Plane::filled(64, 48, 90u8)).pixels().iter().all(|&v| v == 0));
    }

    #[test]
    fn featureless_or_mismatched_input_is_reported_not_guessed() {
        let (rgb, _) = pair(0, 0);
        let flat = Plane::filled(640, 360, 120u8);
        let s = alignment_score(&rgb, &flat);
        assert!(s.is_err() || !s.as_ref().unwrap().clear_peak, "{s:?}");
        assert_eq!(alignment_score(&rgb, &Plane::filled(640, 360, 0u8)), Err(ScoreError::NoThermal));
        let err = alignment_score(&rgb, &Plane::filled(320, 360, 9u8)).unwrap_err();
        assert!(err.to_string().contains("640x360") && err.to_string().contains("320x360"), "{err}");
    }
}
