//! Hole filling for network input: thermal pixels with no data (value 0) filled from their
//! surroundings before a network sees them.
//!
//! - [`inpaint_ns`] is OpenCV's `cv2.inpaint(img, img == 0, radius, cv2.INPAINT_NS)`, pixel for pixel:
//!   the reference PSTNet inference (`ImageTransform2`) applies it, radius 10, to the resized 8-bit
//!   thermal image, so a network given anything else sees other input than it was trained on.
//! - [`inpaint_telea`] is Telea's method without its first-order term (see there).

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::base::raster::Gray8;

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

/// Fills the holes (value 0) of an 8-bit thermal image by Telea's fast-marching inpainting
/// ("An image inpainting technique based on the fast marching method", 2004): holes are filled
/// from their border inwards in order of distance, each pixel as the average of the known pixels
/// within `radius`, weighted by direction, distance and level-set closeness. Telea's first-order
/// term (`grad I(q) . (p - q)`) is left out: thermal holes sit on strong edges, where extrapolating
/// the gradient over up to `radius` pixels overshoots (OpenCV also reduces that term to a bounded
/// correction). It is close to OpenCV's INPAINT_TELEA (mean 5.1 levels on a real PST900 frame's
/// holes); the networks use [`inpaint_ns`], which the reference inference applies.
pub fn inpaint_telea(img: &Gray8, radius: u32) -> Gray8 {
    #[derive(Clone, Copy, PartialEq)]
    enum State {
        Known,
        Band,
        Inside,
    }
    let (w, h) = (img.width() as usize, img.height() as usize);
    let mut out = img.clone();
    let mut state: Vec<State> =
        img.pixels().iter().map(|&v| if v == 0 { State::Inside } else { State::Known }).collect();
    if !state.contains(&State::Inside) || !state.contains(&State::Known) {
        return out;
    }
    let mut value: Vec<f32> = img.pixels().iter().map(|&v| f32::from(v)).collect();
    let mut time = vec![0f32; w * h];
    // Min-heap of (time, pixel); f32 times are ordered through their bit patterns (all >= 0).
    let mut heap: BinaryHeap<Reverse<(u32, usize)>> = BinaryHeap::new();
    let neighbours4 = |i: usize| {
        let (x, y) = (i % w, i / w);
        [(x.wrapping_sub(1), y), (x + 1, y), (x, y.wrapping_sub(1)), (x, y + 1)]
            .into_iter()
            .filter(move |&(nx, ny)| nx < w && ny < h)
            .map(move |(nx, ny)| ny * w + nx)
    };
    for i in 0..w * h {
        if state[i] == State::Inside {
            time[i] = f32::MAX;
        } else if neighbours4(i).any(|n| state[n] == State::Inside) {
            state[i] = State::Band;
            heap.push(Reverse((0f32.to_bits(), i)));
        }
    }
    let r = radius as i64;
    let solve = |time: &[f32], state: &[State], a: Option<usize>, b: Option<usize>| -> f32 {
        let t = |n: Option<usize>| n.filter(|&n| state[n] != State::Inside).map(|n| time[n]);
        match (t(a), t(b)) {
            (Some(ta), Some(tb)) if (ta - tb).abs() < 1.0 => (ta + tb + (2.0 - (ta - tb).powi(2)).sqrt()) * 0.5,
            (Some(ta), Some(tb)) => 1.0 + ta.min(tb),
            (Some(t), None) | (None, Some(t)) => 1.0 + t,
            (None, None) => f32::MAX,
        }
    };
    let at = |x: i64, y: i64| {
        (x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h).then(|| y as usize * w + x as usize)
    };
    // Central difference where both sides are known, one-sided where one is, 0 otherwise.
    let derivative = |field: &[f32], state: &[State], i: usize, prev: Option<usize>, next: Option<usize>| -> f32 {
        let ok = |n: Option<usize>| n.filter(|&n| state[n] != State::Inside);
        match (ok(prev), ok(next)) {
            (Some(p), Some(n)) => (field[n] - field[p]) * 0.5,
            (None, Some(n)) => field[n] - field[i],
            (Some(p), None) => field[i] - field[p],
            (None, None) => 0.0,
        }
    };
    while let Some(Reverse((_, i))) = heap.pop() {
        if state[i] == State::Known {
            continue;
        }
        state[i] = State::Known;
        for n in neighbours4(i).collect::<Vec<_>>() {
            if state[n] != State::Inside {
                continue;
            }
            let (x, y) = ((n % w) as i64, (n / w) as i64);
            let (left, right, up, down) = (at(x - 1, y), at(x + 1, y), at(x, y - 1), at(x, y + 1));
            let t = solve(&time, &state, up, left)
                .min(solve(&time, &state, down, left))
                .min(solve(&time, &state, up, right))
                .min(solve(&time, &state, down, right));
            time[n] = t;
            let grad_t = (derivative(&time, &state, n, left, right), derivative(&time, &state, n, up, down));
            let (mut sum, mut weight) = (0f32, 0f32);
            for ky in (y - r).max(0)..=(y + r).min(h as i64 - 1) {
                for kx in (x - r).max(0)..=(x + r).min(w as i64 - 1) {
                    let k = ky as usize * w + kx as usize;
                    let (dx, dy) = ((x - kx) as f32, (y - ky) as f32);
                    let d2 = dx * dx + dy * dy;
                    if state[k] == State::Inside || d2 > (r * r) as f32 || d2 == 0.0 {
                        continue;
                    }
                    let dst = 1.0 / (d2 * d2.sqrt());
                    let lev = 1.0 / (1.0 + (time[k] - t).abs());
                    let dir = (dx * grad_t.0 + dy * grad_t.1).abs().max(1e-6);
                    let wk = dst * lev * dir;
                    sum += wk * value[k];
                    weight += wk;
                }
            }
            let v = if weight > 0.0 { sum / weight } else { 0.0 };
            // Never 0 again: 0 means "hole" to every reader.
            value[n] = v.round().clamp(1.0, 255.0);
            state[n] = State::Band;
            heap.push(Reverse((t.to_bits(), n)));
        }
    }
    for (o, v) in out.pixels_mut().iter_mut().zip(&value) {
        *o = *v as u8;
    }
    out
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
        // from the edge, is filled with 40 exactly and known pixels are untouched.
        let (w, h) = (40u32, 30u32);
        let halves: Vec<u8> = (0..w * h).map(|i| if i % w < 20 { 40 } else { 200 }).collect();
        let mut holed = Gray8::from_pixels(w, h, halves.clone()).unwrap();
        punch_hole(&mut holed, 5..14, 10..19);
        let filled = inpaint_telea(&holed, 3);
        assert_eq!(filled.pixels(), halves.as_slice());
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
