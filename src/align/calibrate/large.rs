//! Boards in very large captures (a 24-Mpx DSLR, a 100-Mpx test chart): the detector's buffers and
//! its fallbacks grow with the pixels (a 10000x10000 capture took 3-7 GB and minutes), while a
//! board's squares stay tens to hundreds of pixels wide. So a capture longer than
//! [`MAX_DETECTION_SIDE`] is box-averaged by a whole factor, the board found there, and each corner
//! refined again at full resolution (saddle-point fits, widest window first), so the positions keep
//! the capture's own precision.

use chess_corners_core::{
    CornerRefiner, ImageView, RefineContext, RefineStatus, Refiner, RefinerKind, SaddlePointConfig,
};
use rayon::prelude::*;

use crate::base::raster::{Gray8, Plane};

/// Captures whose longer side exceeds this many pixels are searched at a reduced size.
pub const MAX_DETECTION_SIDE: u32 = 4096;
/// The longer side a large capture is reduced to, at most.
const DETECTION_SIDE: u32 = 2500;

/// The whole factor a capture of `size` is reduced by for the search (1: searched as it is).
pub fn reduction(size: (u32, u32)) -> u32 {
    let longest = size.0.max(size.1);
    if longest <= MAX_DETECTION_SIDE { 1 } else { longest.div_ceil(DETECTION_SIDE) }
}

/// `values` averaged over `k`x`k` blocks (the last row and column of blocks over what is there);
/// non-finite values are left out of their block's mean.
pub fn box_reduce(values: &Plane<f32>, k: u32) -> Plane<f32> {
    let (w, h) = values.size();
    let k = k.max(1);
    let (sw, sh) = (w.div_ceil(k), h.div_ceil(k));
    let src = values.pixels();
    let mut out = vec![0f32; sw as usize * sh as usize];
    out.par_chunks_mut(sw as usize).enumerate().for_each(|(sy, row)| {
        let y0 = sy as u32 * k;
        let y1 = (y0 + k).min(h);
        let mut sums = vec![(0f64, 0u32); sw as usize];
        for y in y0..y1 {
            let line = &src[y as usize * w as usize..(y as usize + 1) * w as usize];
            for (x, &v) in line.iter().enumerate() {
                if v.is_finite() {
                    let s = &mut sums[x / k as usize];
                    s.0 += v as f64;
                    s.1 += 1;
                }
            }
        }
        for (o, (sum, n)) in row.iter_mut().zip(sums) {
            *o = if n == 0 { f32::NAN } else { (sum / n as f64) as f32 };
        }
    });
    Plane::from_pixels(sw, sh, out).unwrap_or_else(|| Plane::filled(1, 1, f32::NAN))
}

/// A reduced image's pixel position at full resolution (pixel centres at integers, OpenCV's
/// convention: reduced pixel `i` covers full pixels `i k .. i k + k - 1`).
pub fn to_full(p: [f64; 2], k: u32) -> [f64; 2] {
    let k = k as f64;
    [p[0] * k + (k - 1.0) / 2.0, p[1] * k + (k - 1.0) / 2.0]
}

/// `values` mapped to 8 bits with `lo` at 0 and `hi` at 255 (no copy of the values is sorted: the
/// range comes from the reduced image).
pub fn stretch_between(values: &Plane<f32>, lo: f32, hi: f32) -> Gray8 {
    let (w, h) = values.size();
    let scale = 255.0 / (hi - lo).max(1e-6);
    let mut pixels = vec![0u8; values.pixels().len()];
    pixels.par_chunks_mut(1 << 16).zip(values.pixels().par_chunks(1 << 16)).for_each(|(o, v)| {
        for (o, &v) in o.iter_mut().zip(v) {
            *o = if v.is_finite() { ((v - lo) * scale).round().clamp(0.0, 255.0) as u8 } else { 0 };
        }
    });
    Plane::from_pixels(w, h, pixels).unwrap_or_else(|| Plane::filled(w, h, 0))
}

/// Refines corners seeded from a reduction by `k` on the full-resolution 8-bit `image`: saddle-point
/// fits in windows narrowing from about `k` pixels to 2, each from the last accepted position. A
/// corner no fit accepts keeps its seed (the reduced image's precision, about `k / 10` pixels).
pub fn refine_at_full(image: &Gray8, seeds: &[[f64; 2]], k: u32) -> Vec<[f64; 2]> {
    let (w, h) = image.size();
    let Some(view) = ImageView::from_u8_slice(w as usize, h as usize, image.pixels()) else {
        return seeds.to_vec();
    };
    let mut radii = vec![];
    let mut r = (k as i32 + 1).clamp(2, 12);
    while r > 2 {
        radii.push(r);
        r = (r / 2).max(2);
    }
    radii.push(2);
    let mut refiners: Vec<Refiner> = radii
        .iter()
        .map(|&radius| {
            let mut config = SaddlePointConfig::default();
            config.radius = radius;
            config.max_offset = radius as f32 + 0.5;
            Refiner::from_kind(RefinerKind::SaddlePoint(config))
        })
        .collect();
    seeds
        .iter()
        .map(|&seed| {
            let mut at = [seed[0] as f32, seed[1] as f32];
            for refiner in refiners.iter_mut() {
                let margin = refiner.radius() as f32 + 1.0;
                if at[0] < margin
                    || at[1] < margin
                    || at[0] > w as f32 - 1.0 - margin
                    || at[1] > h as f32 - 1.0 - margin
                {
                    continue;
                }
                // Two passes per window: a fit from a seed off by a pixel or more lands closer.
                for _ in 0..2 {
                    let result = refiner.refine(at, RefineContext::new(Some(view), None));
                    if result.status != RefineStatus::Accepted {
                        break;
                    }
                    let moved = (result.x - at[0]).hypot(result.y - at[1]);
                    at = [result.x, result.y];
                    if moved < 0.02 {
                        break;
                    }
                }
            }
            [at[0] as f64, at[1] as f64]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn captures_past_the_limit_are_reduced_by_a_whole_factor_and_blocks_average() {
        assert_eq!(reduction((1920, 1080)), 1);
        assert_eq!(reduction((4096, 3000)), 1);
        assert_eq!(reduction((6000, 4000)), 3);
        assert_eq!(reduction((10_000, 10_000)), 4);
        let values = Plane::from_pixels(5, 3, (0..15).map(|v| v as f32).collect()).unwrap();
        let small = box_reduce(&values, 2);
        assert_eq!(small.size(), (3, 2));
        // Block (0,0): 0 1 5 6; the last column over one pixel width; the last row over one row.
        assert_eq!(small.pixels(), &[3.0, 5.0, 6.5, 10.5, 12.5, 14.0]);
        assert_eq!(to_full([0.0, 0.0], 4), [1.5, 1.5]);
    }

    #[test]
    fn corners_seeded_pixels_off_are_refined_to_the_true_saddle() {
        // A 400x400 chessboard of 50-px squares with corners at (100.3, 100.7) + 50 (i, j),
        // anti-aliased by 4x4 supersampling.
        let (cx, cy) = (100.3f64, 100.7f64);
        let pixels: Vec<f32> = (0..400 * 400)
            .map(|i| {
                let (x, y) = ((i % 400) as f64, (i / 400) as f64);
                let mut sum = 0.0;
                for sy in 0..4 {
                    for sx in 0..4 {
                        let (px, py) = (x - 0.375 + sx as f64 * 0.25, y - 0.375 + sy as f64 * 0.25);
                        let (a, b) = (((px - cx) / 50.0).floor() as i64, ((py - cy) / 50.0).floor() as i64);
                        sum += if (a + b).rem_euclid(2) == 0 { 220.0 } else { 30.0 };
                    }
                }
                (sum / 16.0) as f32
            })
            .collect();
        let image = stretch_between(&Plane::from_pixels(400, 400, pixels).unwrap(), 0.0, 255.0);
        let truth: Vec<[f64; 2]> =
            (0..4).flat_map(|j| (0..4).map(move |i| [cx + 50.0 * i as f64, cy + 50.0 * j as f64])).collect();
        let seeds: Vec<[f64; 2]> = truth.iter().map(|p| [p[0] + 1.6, p[1] - 1.3]).collect();
        let refined = refine_at_full(&image, &seeds, 4);
        for (r, t) in refined.iter().zip(&truth) {
            let error = (r[0] - t[0]).hypot(r[1] - t[1]);
            assert!(error < 0.1, "refined {r:?}, truth {t:?}");
        }
    }

    #[test]
    fn a_board_in_a_capture_past_the_limit_is_found_reduced_and_its_corners_are_full_resolution() {
        use crate::align::calibrate::{Board, BoardSize, CornerFinder};
        // 4600x3200 (reduced by 2): a 9x6 board of 300-px squares, corners at (800.4, 600.6) +
        // 300 (i, j), square (0, 0) bright, on a white margin; each pixel the exact area mean.
        let (w, h, sq, ox, oy) = (4600u32, 3200u32, 300.0f64, 800.4f64, 600.6f64);
        assert_eq!(reduction((w, h)), 2);
        let colour = |a: i64, b: i64| {
            let on_board = (-1..=8).contains(&a) && (-1..=5).contains(&b);
            if !on_board || (a + b).rem_euclid(2) == 0 { 215.0 } else { 35.0 }
        };
        // The cells a pixel's span meets along one axis (squares are wider than a pixel) and the
        // share of the first.
        let split = |c: f64, origin: f64| {
            let first = ((c - 0.5 - origin) / sq).floor();
            let share = (origin + (first + 1.0) * sq - (c - 0.5)).clamp(0.0, 1.0);
            (first as i64, share)
        };
        let mut pixels = vec![0f32; (w * h) as usize];
        pixels.par_chunks_mut(w as usize).enumerate().for_each(|(y, row)| {
            let (b, fy) = split(y as f64, oy);
            for (x, p) in row.iter_mut().enumerate() {
                let (a, fx) = split(x as f64, ox);
                *p = (fx * fy * colour(a, b)
                    + (1.0 - fx) * fy * colour(a + 1, b)
                    + fx * (1.0 - fy) * colour(a, b + 1)
                    + (1.0 - fx) * (1.0 - fy) * colour(a + 1, b + 1)) as f32;
            }
        });
        let values = Plane::from_pixels(w, h, pixels).unwrap();
        let board = Board::new(BoardSize { cols: 9, rows: 6 }, 0.05).unwrap();
        let found = CornerFinder::for_size((w, h)).find_in(&values, &board).expect("the board");
        assert_eq!(found.points.len(), 54);
        for j in 0..6 {
            for i in 0..9 {
                let truth = [ox + sq * i as f64, oy + sq * j as f64];
                let p = found.points[board.index(i, j)];
                let error = (p[0] - truth[0]).hypot(p[1] - truth[1]);
                // Found on the reduced copy alone the corners are 0.0027 px off; refined, 0.0007.
                assert!(error < 0.0015, "corner ({i}, {j}) at {p:?}, truth {truth:?}: {error} px");
            }
        }
    }
}
