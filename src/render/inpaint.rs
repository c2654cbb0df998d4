//! Hole filling for network input: thermal pixels with no data (value 0) filled from their
//! surroundings before a network sees them.
//!
//! - [`inpaint_ns`] is OpenCV's `cv2.inpaint(img, img == 0, radius, cv2.INPAINT_NS)`, pixel for pixel:
//!   the reference PSTNet inference (`ImageTransform2`) applies it, radius 10, to the resized 8-bit
//!   thermal image, so a network given anything else sees other input than it was trained on.
//! - [`inpaint_telea`] is OpenCV's `INPAINT_TELEA`, pixel for pixel, for 8-bit and 16-bit images;
//!   [`TeleaEdges::LegacyFirstRowAndColumn`] reproduces the older release that filled PST900.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::base::raster::{Gray8, Plane};

/// A min-priority queue that pops equal priorities in the order they were pushed, as OpenCV's
/// sorted-list queue does: the fill order, and so every filled value, depends on it.
struct FifoQueue {
    heap: BinaryHeap<Reverse<(u32, u64, usize)>>,
    pushed: u64,
}

impl FifoQueue {
    fn new() -> Self {
        Self { heap: BinaryHeap::new(), pushed: 0 }
    }

    /// `time` is never negative, so its bit pattern orders like the value.
    fn push(&mut self, time: f32, cell: usize) {
        self.heap.push(Reverse((time.to_bits(), self.pushed, cell)));
        self.pushed += 1;
    }

    fn pop(&mut self) -> Option<usize> {
        self.heap.pop().map(|Reverse((_, _, cell))| cell)
    }
}

/// Fills the holes (value 0) of an 8-bit image as OpenCV 5.1's Navier-Stokes inpainting
/// (`cv2.inpaint(img, (img == 0).astype(np.uint8), radius, cv2.INPAINT_NS)`) does, pixel for pixel
/// (tests/fixtures/inpaint_ns.json: a generated image and a real PST900 frame).
///
/// Holes are visited in fast-marching order from their border inwards; each takes the average of
/// the known pixels within `radius` (clamped to 1..=100, as OpenCV does), weighted by closeness
/// (`1 / (|r|^4 + 1)`) and by how well the offset `r` follows the isophote there (the image gradient
/// turned by 90 degrees). OpenCV's border quirk is kept, since the network was trained on it: the
/// gradient at a neighbour in the first or last row or column is taken one pixel further in.
/// An image with every pixel a hole, or none, comes back unchanged.
pub fn inpaint_ns(img: &Gray8, radius: u32) -> Gray8 {
    let mut out = img.clone();
    let (w, h) = (img.width() as usize, img.height() as usize);
    if w == 0 || h == 0 {
        return out;
    }
    let range = radius.clamp(1, 100) as i64;
    // OpenCV works on grids with a one-pixel frame: image pixel (x, y) is cell (x + 1, y + 1).
    let (ew, eh) = (w + 2, h + 2);
    let mut inside = vec![false; ew * eh];
    for (y, row) in img.pixels().chunks_exact(w).enumerate() {
        for (x, &v) in row.iter().enumerate() {
            inside[(y + 1) * ew + x + 1] = v == 0;
        }
    }
    let mut time = vec![1.0e6f32; ew * eh];
    let mut queue = FifoQueue::new();
    // The narrow band: known pixels 4-adjacent to a hole (never frame cells), in raster order.
    for ey in 1..eh - 1 {
        for ex in 1..ew - 1 {
            let c = ey * ew + ex;
            if !inside[c] && (inside[c - 1] || inside[c + 1] || inside[c - ew] || inside[c + ew]) {
                time[c] = 0.0;
                queue.push(0.0, c);
            }
        }
    }
    // Arrival time at a cell from two of its neighbours (OpenCV's FastMarching_solve, in f64).
    let solve = |time: &[f32], inside: &[bool], a: usize, b: usize| -> f32 {
        let (ta, tb) = (f64::from(time[a]), f64::from(time[b]));
        let sol = match (inside[a], inside[b]) {
            (false, false) if (ta - tb).abs() >= 1.0 => 1.0 + ta.min(tb),
            (false, false) => (ta + tb + (2.0 - (ta - tb) * (ta - tb)).sqrt()) * 0.5,
            (false, true) => 1.0 + ta,
            (true, false) => 1.0 + tb,
            (true, true) => 1.0 + ta.min(tb),
        };
        sol as f32
    };
    while let Some(popped) = queue.pop() {
        for c in [popped - ew, popped - 1, popped + ew, popped + 1] {
            let (i, j) = ((c / ew) as i64, (c % ew) as i64);
            if !inside[c] {
                continue;
            }
            let dist = solve(&time, &inside, c - ew, c - 1)
                .min(solve(&time, &inside, c + ew, c - 1))
                .min(solve(&time, &inside, c - ew, c + 1).min(solve(&time, &inside, c + ew, c + 1)));
            time[c] = dist;
            let value = ns_average(&out, &inside, (ew, eh), (i, j), range);
            out.pixels_mut()[(i as usize - 1) * w + j as usize - 1] = value;
            inside[c] = false;
            queue.push(dist, c);
        }
    }
    out
}

/// The Navier-Stokes estimate for frame cell (`i`, `j`) (row, column) from the known cells within
/// `range`, with OpenCV's arithmetic (f32 sums in row-major order, rounding half to even).
fn ns_average(out: &Gray8, inside: &[bool], (ew, eh): (usize, usize), (i, j): (i64, i64), range: i64) -> u8 {
    let (w, h) = (ew - 2, eh - 2);
    let px = out.pixels();
    // The clamp only matters for 1-pixel-thin images, where OpenCV reads outside the image.
    let value = |row: i64, col: i64| {
        i32::from(px[row.clamp(0, h as i64 - 1) as usize * w + col.clamp(0, w as i64 - 1) as usize])
    };
    let known = |row: i64, col: i64| !inside[row as usize * ew + col as usize];
    let (rows, cols) = (eh as i64, ew as i64);
    let (mut sum, mut weight) = (0f32, 1.0e-20f32);
    for k in i - range..=i + range {
        // Rows for the gradient at cell row k: `km` is its image row moved one further in on the
        // first row, `kp + 1` the next row moved in on the last (OpenCV's indexing).
        let km = k - 1 + i64::from(k == 1);
        let kp = k - 1 - i64::from(k == rows - 2);
        for l in j - range..=j + range {
            let lm = l - 1 + i64::from(l == 1);
            let lp = l - 1 - i64::from(l == cols - 2);
            if k <= 0 || l <= 0 || k >= rows - 1 || l >= cols - 1 {
                continue;
            }
            if !known(k, l) || (l - j) * (l - j) + (k - i) * (k - i) > range * range {
                continue;
            }
            let (rx, ry) = ((j - l) as f32, (i - k) as f32);
            let r2 = rx * rx + ry * ry;
            let dst = 1.0 / (r2 * r2 + 1.0);
            // Sums of absolute differences along the column, then along the row.
            let down = || (value(kp + 1, lm) - value(kp, lm)).abs();
            let up = || (value(kp, lm) - value(km - 1, lm)).abs();
            let g_rows = match (known(k + 1, l), known(k - 1, l)) {
                (true, true) => (down() + up()) as f32,
                (true, false) => down() as f32 * 2.0,
                (false, true) => up() as f32 * 2.0,
                (false, false) => 0.0,
            };
            let right = || (value(km, lp + 1) - value(km, lm)).abs();
            let left = || (value(km, lm) - value(km, lm - 1)).abs();
            let g_cols = match (known(k, l + 1), known(k, l - 1)) {
                (true, true) => (right() + left()) as f32,
                (true, false) => right() as f32 * 2.0,
                (false, true) => left() as f32 * 2.0,
                (false, false) => 0.0,
            };
            let (gx, gy) = (-g_rows, g_cols);
            let dot = rx * gx + ry * gy;
            let dir =
                if f64::from(dot).abs() <= 0.01 { 0.000_001 } else { (dot / (r2 * (gx * gx + gy * gy)).sqrt()).abs() };
            let wk = dst * dir;
            sum += wk * value(k - 1, l - 1) as f32;
            weight += wk;
        }
    }
    (f64::from(sum) / f64::from(weight)).round_ties_even().clamp(0.0, 255.0) as u8
}

/// A pixel type [`inpaint_telea`] fills: OpenCV's `inpaint` takes 8-bit and 16-bit grey images.
pub trait InpaintSample: Copy + PartialEq + Default {
    /// The value as OpenCV reads it into its float sums.
    fn to_f32(self) -> f32;
    /// OpenCV's `saturate_cast` from double: round half to even, then clamp to the type's range.
    fn saturate_from(v: f64) -> Self;
}

impl InpaintSample for u8 {
    fn to_f32(self) -> f32 {
        f32::from(self)
    }
    fn saturate_from(v: f64) -> Self {
        v.round_ties_even().clamp(0.0, 255.0) as u8
    }
}

impl InpaintSample for u16 {
    fn to_f32(self) -> f32 {
        f32::from(self)
    }
    fn saturate_from(v: f64) -> Self {
        v.round_ties_even().clamp(0.0, 65535.0) as u16
    }
}

/// Which pixels of the first image row and column Telea's method may fill.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TeleaEdges {
    /// Every hole is filled, as OpenCV 5.1 does.
    #[default]
    FillAll,
    /// Holes in the first row and the first column stay 0, as OpenCV releases before 5 left them
    /// (their loop started one pixel in; they also read a pixel's value one further in at the image
    /// edge and added the rounding half in float). The toolkit that made PST900's filled thermal
    /// ran such a release: this reproduces its files (`test140_thermal8_filled.png`) pixel for pixel.
    LegacyFirstRowAndColumn,
}

/// Cell states of OpenCV's fast-marching grids.
const KNOWN: u8 = 0;
const BAND: u8 = 1;
const INSIDE: u8 = 2;
const CHANGE: u8 = 3;

/// Fills the holes (value 0) of a grey image as OpenCV 5.1's Telea inpainting
/// (`cv2.inpaint(img, (img == 0).astype(np.uint8), radius, cv2.INPAINT_TELEA)`) does, pixel for
/// pixel, for 8-bit and 16-bit images (tests/fixtures/inpaint_telea.json: a generated image and the
/// real PST900 frame). See [`inpaint_telea_with`].
pub fn inpaint_telea<T: InpaintSample>(img: &Plane<T>, radius: u32) -> Plane<T> {
    inpaint_telea_with(img, radius, TeleaEdges::FillAll)
}

/// Telea's fast-marching inpainting ("An image inpainting technique based on the fast marching
/// method", 2004) with OpenCV's arithmetic: the distance to the hole border is first marched
/// outwards over the known pixels within `radius` (clamped to 1..=100) and stored negated, then
/// holes are filled from their border inwards in order of arrival time, each as the average of the
/// known pixels within `radius` weighted by direction, distance (`1 / |r|^3`) and level-set
/// closeness, plus OpenCV's bounded first-order correction (a unit vector sum, at most about one
/// grey level). OpenCV's quirks are kept because published datasets were filled with them: the
/// central image difference doubled rather than halved, half added before rounding, and
/// neighbours in the first or last row or column read one pixel further in. An image with every
/// pixel a hole, or none, comes back unchanged.
pub fn inpaint_telea_with<T: InpaintSample>(img: &Plane<T>, radius: u32, edges: TeleaEdges) -> Plane<T> {
    let mut out = img.clone();
    let (w, h) = (img.width() as usize, img.height() as usize);
    let zero = T::default();
    if w == 0 || h == 0 || !img.pixels().contains(&zero) || img.pixels().iter().all(|&v| v == zero) {
        return out;
    }
    let range = radius.clamp(1, 100) as i64;
    // OpenCV's grids have a one-cell frame: image pixel (x, y) is cell (x + 1, y + 1).
    let (ew, eh) = (w + 2, h + 2);
    let mut state = vec![KNOWN; ew * eh];
    for (y, row) in img.pixels().chunks_exact(w).enumerate() {
        for (x, &v) in row.iter().enumerate() {
            if v == zero {
                state[(y + 1) * ew + x + 1] = INSIDE;
            }
        }
    }
    // The narrow band: known cells 4-adjacent to a hole, never frame cells, in raster order.
    let mut band = Vec::new();
    for ey in 1..eh - 1 {
        for ex in 1..ew - 1 {
            let c = ey * ew + ex;
            if state[c] != INSIDE
                && (state[c - 1] == INSIDE
                    || state[c + 1] == INSIDE
                    || state[c - ew] == INSIDE
                    || state[c + ew] == INSIDE)
            {
                band.push(c);
            }
        }
    }
    let mut time = vec![1.0e6f32; ew * eh];
    for &c in &band {
        time[c] = 0.0;
    }
    march_outwards(&state, &band, &mut time, (ew, eh), range);

    let mut queue = FifoQueue::new();
    for &c in &band {
        queue.push(0.0, c);
    }
    let legacy = edges == TeleaEdges::LegacyFirstRowAndColumn;
    let first = if legacy { 2 } else { 1 };
    let weights = DistanceWeights::new(range);
    while let Some(popped) = queue.pop() {
        state[popped] = KNOWN;
        for c in [popped - ew, popped - 1, popped + ew, popped + 1] {
            let (i, j) = (c / ew, c % ew);
            if i < first || j < first || state[c] != INSIDE {
                continue;
            }
            let dist = arrival(&time, &state, c, ew);
            time[c] = dist;
            let sat = telea_estimate(&out, &state, &time, (ew, eh), (i as i64, j as i64), (range, legacy), &weights);
            // OpenCV 5 adds the half in double before rounding; older releases added it in float.
            let rounded = if legacy { f64::from(sat + 0.5) } else { f64::from(sat) + 0.5 };
            out.pixels_mut()[(i - 1) * w + j - 1] = T::saturate_from(rounded);
            state[c] = BAND;
            queue.push(dist, c);
        }
    }
    out
}

/// Arrival time at cell `c` of a grid `ew` wide: the least of its four two-neighbour solutions, in
/// OpenCV's order.
fn arrival(time: &[f32], state: &[u8], c: usize, ew: usize) -> f32 {
    fmm_solve(time, state, c - ew, c - 1)
        .min(fmm_solve(time, state, c + ew, c - 1))
        .min(fmm_solve(time, state, c - ew, c + 1).min(fmm_solve(time, state, c + ew, c + 1)))
}

/// Arrival time at a cell from two of its neighbours (OpenCV's `FastMarching_solve`, in f64).
fn fmm_solve(time: &[f32], state: &[u8], a: usize, b: usize) -> f32 {
    let (ta, tb) = (f64::from(time[a]), f64::from(time[b]));
    let sol = match (state[a] != INSIDE, state[b] != INSIDE) {
        (true, true) if (ta - tb).abs() >= 1.0 => 1.0 + ta.min(tb),
        (true, true) => (ta + tb + (2.0 - (ta - tb) * (ta - tb)).sqrt()) * 0.5,
        (true, false) => 1.0 + ta,
        (false, true) => 1.0 + tb,
        (false, false) => 1.0 + ta.min(tb),
    };
    sol as f32
}

/// OpenCV's outward march (`icvCalcFMM` with `negate`): arrival times from the band over the known
/// cells within `range` (a square around each hole), stored negated so that Telea's level-set
/// weight sees how far outside the border a known pixel lies.
fn march_outwards(holes: &[u8], band: &[usize], time: &mut [f32], (ew, eh): (usize, usize), range: i64) {
    let r = range as usize;
    // Cells within Chebyshev distance `range` of a hole, separably: rows, then columns.
    let mut near_row = vec![false; ew * eh];
    let mut prefix = vec![0u32; ew.max(eh) + 1];
    for y in 0..eh {
        for x in 0..ew {
            prefix[x + 1] = prefix[x] + u32::from(holes[y * ew + x] == INSIDE);
        }
        for x in 0..ew {
            let (lo, hi) = (x.saturating_sub(r), (x + r + 1).min(ew));
            near_row[y * ew + x] = prefix[hi] > prefix[lo];
        }
    }
    let mut state = vec![KNOWN; ew * eh];
    for x in 0..ew {
        for y in 0..eh {
            prefix[y + 1] = prefix[y] + u32::from(near_row[y * ew + x]);
        }
        for y in 1..eh - 1 {
            let (lo, hi) = (y.saturating_sub(r), (y + r + 1).min(eh));
            let c = y * ew + x;
            if x > 0 && x < ew - 1 && prefix[hi] > prefix[lo] && holes[c] != INSIDE {
                state[c] = INSIDE;
            }
        }
    }
    let mut queue = FifoQueue::new();
    for &c in band {
        state[c] = KNOWN;
        queue.push(0.0, c);
    }
    while let Some(popped) = queue.pop() {
        state[popped] = CHANGE;
        for c in [popped - ew, popped - 1, popped + ew, popped + 1] {
            if state[c] != INSIDE {
                continue;
            }
            let dist = arrival(time, &state, c, ew);
            time[c] = dist;
            state[c] = BAND;
            queue.push(dist, c);
        }
    }
    for (t, &s) in time.iter_mut().zip(&state) {
        if s == CHANGE {
            *t = -*t;
        }
    }
}

/// Telea's distance weight `1 / |r|^3` for every offset within the radius, and for each row offset
/// the widest column offset inside the disc, so the sum visits exactly OpenCV's cells in its order.
struct DistanceWeights {
    range: i64,
    by_offset: Vec<f32>,
    half_width: Vec<i64>,
}

impl DistanceWeights {
    fn new(range: i64) -> Self {
        let side = (2 * range + 1) as usize;
        let mut by_offset = vec![0f32; side * side];
        for dy in -range..=range {
            for dx in -range..=range {
                let len2 = (dx * dx + dy * dy) as f32;
                by_offset[((dy + range) as usize) * side + (dx + range) as usize] =
                    (1.0 / f64::from(len2 * len2.sqrt())) as f32;
            }
        }
        let half_width = (-range..=range).map(|dy| ((range * range - dy * dy) as f64).sqrt() as i64).collect();
        Self { range, by_offset, half_width }
    }

    fn at(&self, dy: i64, dx: i64) -> f32 {
        let side = (2 * self.range + 1) as usize;
        self.by_offset[((dy + self.range) as usize) * side + (dx + self.range) as usize]
    }
}

/// Telea's estimate for frame cell (`i`, `j`) (row, column) from the known cells within `range`,
/// with OpenCV's f32 arithmetic and summation order, before the rounding half is added. `legacy`
/// reads each neighbour's value where older releases did (one pixel further in at the edges).
fn telea_estimate<T: InpaintSample>(
    out: &Plane<T>,
    state: &[u8],
    time: &[f32],
    (ew, eh): (usize, usize),
    (i, j): (i64, i64),
    (range, legacy): (i64, bool),
    weights: &DistanceWeights,
) -> f32 {
    let (w, h) = (ew as i64 - 2, eh as i64 - 2);
    let px = out.pixels();
    // The clamp only matters for 1-pixel-thin images, where OpenCV reads outside the image.
    let value = |row: i64, col: i64| px[(row.clamp(0, h - 1) * w + col.clamp(0, w - 1)) as usize].to_f32();
    let cell = |row: i64, col: i64| (row * ew as i64 + col) as usize;
    let known = |row: i64, col: i64| state[cell(row, col)] != INSIDE;
    let t_here = time[cell(i, j)];
    let t_at = |row: i64, col: i64| time[cell(row, col)];
    // The gradient of the arrival time at the cell itself.
    let grad_t_x = match (known(i, j + 1), known(i, j - 1)) {
        (true, true) => (t_at(i, j + 1) - t_at(i, j - 1)) * 0.5,
        (true, false) => t_at(i, j + 1) - t_here,
        (false, true) => t_here - t_at(i, j - 1),
        (false, false) => 0.0,
    };
    let grad_t_y = match (known(i + 1, j), known(i - 1, j)) {
        (true, true) => (t_at(i + 1, j) - t_at(i - 1, j)) * 0.5,
        (true, false) => t_at(i + 1, j) - t_here,
        (false, true) => t_here - t_at(i - 1, j),
        (false, false) => 0.0,
    };
    let (rows, cols) = (eh as i64, ew as i64);
    let (mut ia, mut jx, mut jy, mut s) = (0f32, 0f32, 0f32, 1.0e-20f32);
    for k in (i - range).max(1)..=(i + range).min(rows - 2) {
        let half = weights.half_width[(k - i + range) as usize];
        // Image rows for the gradient at cell row k (OpenCV's `km`, `kp`: one further in at the edges).
        let km = k - 1 + i64::from(k == 1);
        let kp = k - 1 - i64::from(k == rows - 2);
        for l in (j - half).max(1)..=(j + half).min(cols - 2) {
            if !known(k, l) {
                continue;
            }
            let lm = l - 1 + i64::from(l == 1);
            let lp = l - 1 - i64::from(l == cols - 2);
            let (ry, rx) = ((i - k) as f32, (j - l) as f32);
            let dst = weights.at(k - i, l - j);
            // Float and double exactly where OpenCV's build has them (checked against its output).
            let lev = (1.0 / (1.0 + f64::from((t_at(k, l) - t_here).abs()))) as f32;
            let mut dir = rx * grad_t_x + ry * grad_t_y;
            if dir.abs() <= 0.01 {
                dir = 0.000_001;
            }
            let wk = (dst * lev * dir).abs();
            let grad_i_x = match (known(k, l + 1), known(k, l - 1)) {
                (true, true) => (value(km, lp + 1) - value(km, lm - 1)) * 2.0,
                (true, false) => value(km, lp + 1) - value(km, lm),
                (false, true) => value(km, lp) - value(km, lm - 1),
                (false, false) => 0.0,
            };
            let grad_i_y = match (known(k + 1, l), known(k - 1, l)) {
                (true, true) => (value(kp + 1, lm) - value(km - 1, lm)) * 2.0,
                (true, false) => value(kp + 1, lm) - value(km, lm),
                (false, true) => value(kp, lm) - value(km - 1, lm),
                (false, false) => 0.0,
            };
            ia += wk * if legacy { value(km, lm) } else { value(k - 1, l - 1) };
            jx -= wk * (grad_i_x * rx);
            jy -= wk * (grad_i_y * ry);
            s += wk;
        }
    }
    ia / s + (jx + jy) / ((jx * jx + jy * jy).sqrt() + 1.0e-20)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::thermal::hole_count;
    use proptest::prelude::*;

    /// Sets the pixels in `xs` x `ys` to 0 (a hole).
    fn punch_hole(img: &mut Gray8, xs: std::ops::Range<u32>, ys: std::ops::Range<u32>) {
        for y in ys {
            for x in xs.clone() {
                let i = img.index(x, y);
                img.pixels_mut()[i] = 0;
            }
        }
    }

    #[test]
    fn ns_fills_a_flat_region_with_its_value_and_keeps_known_pixels() {
        let mut img = Gray8::filled(30, 20, 90);
        for (x, y) in [(0, 0), (29, 19), (10, 0), (0, 7), (12, 9), (13, 9), (12, 10), (13, 10)] {
            let i = img.index(x, y);
            img.pixels_mut()[i] = 0;
        }
        assert_eq!(inpaint_ns(&img, 10), Gray8::filled(30, 20, 90));
    }

    #[test]
    fn ns_leaves_degenerate_images_alone_without_panicking() {
        let full = Gray8::filled(5, 4, 9);
        assert_eq!(inpaint_ns(&full, 10), full);
        let empty = Gray8::filled(5, 4, 0);
        assert_eq!(inpaint_ns(&empty, 10), empty);
        // One row or one column: filled from the known pixels, nothing read outside the image.
        let row = Gray8::from_pixels(5, 1, vec![10, 0, 0, 30, 30]).unwrap();
        assert_eq!(hole_count(&inpaint_ns(&row, 0)), 0);
        let column = Gray8::from_pixels(1, 4, vec![0, 10, 20, 0]).unwrap();
        assert_eq!(hole_count(&inpaint_ns(&column, 200)), 0);
    }

    proptest! {
        #[test]
        fn ns_fills_every_hole_within_the_range_of_the_known_values(
            pixels in proptest::collection::vec(prop_oneof![Just(0u8), 1u8..=255], 12 * 9),
            radius in 1u32..12,
        ) {
            let img = Gray8::from_pixels(12, 9, pixels.clone()).unwrap();
            let known: Vec<u8> = pixels.iter().copied().filter(|&v| v != 0).collect();
            prop_assume!(!known.is_empty());
            let (lo, hi) = (*known.iter().min().unwrap(), *known.iter().max().unwrap());
            let filled = inpaint_ns(&img, radius);
            for (&before, &after) in pixels.iter().zip(filled.pixels()) {
                if before == 0 {
                    prop_assert!((lo..=hi).contains(&after), "{after} outside {lo}..={hi}");
                } else {
                    prop_assert_eq!(before, after);
                }
            }
        }
    }

    #[test]
    fn telea_fills_from_the_side_the_hole_lies_in() {
        // Left half 40, right half 200; a 9x9 hole inside the left half, more than the radius away
        // from the edge, is filled close to 40 (OpenCV's first-order term adds up to about one
        // level either way) and known pixels are untouched.
        let (w, h) = (40u32, 30u32);
        let halves: Vec<u8> = (0..w * h).map(|i| if i % w < 20 { 40 } else { 200 }).collect();
        let mut holed = Gray8::from_pixels(w, h, halves.clone()).unwrap();
        punch_hole(&mut holed, 5..14, 10..19);
        let filled = inpaint_telea(&holed, 3);
        for (i, (&want, &got)) in halves.iter().zip(filled.pixels()).enumerate() {
            let (x, y) = (i as u32 % w, i as u32 / w);
            if (5..14).contains(&x) && (10..19).contains(&y) {
                assert!(got.abs_diff(want) <= 2, "({x}, {y}) = {got}");
            } else {
                assert_eq!(got, want, "known pixel ({x}, {y}) changed");
            }
        }
    }

    #[test]
    fn telea_fills_a_hole_in_a_ramp_between_its_sides() {
        let (w, h) = (40u32, 30u32);
        let ramp: Vec<u8> = (0..w * h).map(|i| (20 + 5 * (i % w)) as u8).collect();
        let mut holed = Gray8::from_pixels(w, h, ramp.clone()).unwrap();
        punch_hole(&mut holed, 15..24, 10..19);
        let filled = inpaint_telea(&holed, 10);
        assert_eq!(hole_count(&filled), 0);
        let mut total = 0i32;
        for y in 10..19 {
            for x in 15..24 {
                let (got, want) = (i32::from(filled.get(x, y).unwrap()), i32::from(ramp[(y * 40 + x) as usize]));
                // Within the ramp's values over the radius around the pixel.
                assert!((got - want).abs() <= 5 * 10, "({x}, {y}) = {got}, ramp {want}");
                total += (got - want).abs();
            }
        }
        assert!(total / 81 <= 8, "mean error {}", total / 81);
    }

    #[test]
    fn telea_leaves_images_without_holes_or_without_known_pixels_alone() {
        let full = Gray8::filled(5, 4, 9);
        assert_eq!(inpaint_telea(&full, 10), full);
        let empty = Gray8::filled(5, 4, 0);
        assert_eq!(inpaint_telea(&empty, 10), empty);
    }
}
