//! Where to scribble next: the place where the forest is least sure, away from what is already
//! scribbled. Uncertainty is one minus the margin between the two most probable classes (averaged
//! over the trees, so it is also high where the trees disagree); it is averaged over blocks, and a
//! block's score is the mean of its 3 x 3 neighbourhood, so that a region wins rather than one
//! noisy pixel. Blocks holding scribbles score nothing: more strokes where strokes are teach little.

use serde::Serialize;

use super::NOT_ANNOTATED;
use crate::base::raster::Labels;
use crate::predict::Prediction;

/// Side of a scoring block, pixels.
pub const BLOCK: u32 = 16;
/// A region must be at least this uncertain on average (1 - margin, 0..1) to be suggested; below
/// it the forest is sure everywhere that is not scribbled.
pub const MIN_UNCERTAINTY: f32 = 0.15;

/// A suggested next stroke.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Suggestion {
    /// Where to scribble: the most uncertain pixel of the region, frame pixels.
    pub x: u32,
    /// See `x`.
    pub y: u32,
    /// Half the side of the region, pixels (for drawing it).
    pub radius: u32,
    /// Mean uncertainty of the region (0..1).
    pub uncertainty: f32,
    /// What the forest predicts at the point (the annotator may paint it or correct it).
    pub predicted: u8,
}

/// The next stroke to draw on a frame with this `prediction` and `scribbles` (same size), or
/// `None` when the sizes differ or the forest is sure everywhere that is not scribbled.
pub fn next_stroke(prediction: &Prediction, scribbles: &Labels) -> Option<Suggestion> {
    let (w, h) = prediction.size();
    if scribbles.size() != (w, h) || w == 0 || h == 0 {
        return None;
    }
    let (bw, bh) = (w.div_ceil(BLOCK) as usize, h.div_ceil(BLOCK) as usize);
    let mut sum = vec![0f32; bw * bh];
    let mut count = vec![0u32; bw * bh];
    let mut scribbled = vec![false; bw * bh];
    let margin = prediction.margin.pixels();
    for (i, (&m, &s)) in margin.iter().zip(scribbles.pixels()).enumerate() {
        let (x, y) = (i as u32 % w, i as u32 / w);
        let b = (y / BLOCK) as usize * bw + (x / BLOCK) as usize;
        sum[b] += 1.0 - m as f32 / 255.0;
        count[b] += 1;
        scribbled[b] |= s != NOT_ANNOTATED;
    }
    let mean: Vec<f32> =
        (0..bw * bh).map(|b| if scribbled[b] { 0.0 } else { sum[b] / count[b].max(1) as f32 }).collect();
    let mut best: Option<(f32, usize)> = None;
    for by in 0..bh {
        for bx in 0..bw {
            if scribbled[by * bw + bx] {
                continue;
            }
            let (mut s, mut n) = (0.0, 0);
            for ny in by.saturating_sub(1)..(by + 2).min(bh) {
                for nx in bx.saturating_sub(1)..(bx + 2).min(bw) {
                    s += mean[ny * bw + nx];
                    n += 1;
                }
            }
            let score = s / n as f32;
            if best.is_none_or(|(b, _)| score > b) {
                best = Some((score, by * bw + bx));
            }
        }
    }
    let (score, b) = best?;
    if score < MIN_UNCERTAINTY {
        return None;
    }
    // The most uncertain unscribbled pixel of the block (the first one on ties).
    let (x0, y0) = ((b % bw) as u32 * BLOCK, (b / bw) as u32 * BLOCK);
    let mut point = (x0, y0);
    let mut lowest = u8::MAX;
    for y in y0..(y0 + BLOCK).min(h) {
        for x in x0..(x0 + BLOCK).min(w) {
            let i = (y * w + x) as usize;
            if margin[i] < lowest && scribbles.pixels()[i] == NOT_ANNOTATED {
                lowest = margin[i];
                point = (x, y);
            }
        }
    }
    let predicted = prediction.labels.pixels()[(point.1 * w + point.0) as usize];
    Some(Suggestion { x: point.0, y: point.1, radius: BLOCK * 3 / 2, uncertainty: score, predicted })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::raster::Plane;

    fn prediction(w: u32, h: u32, margin: impl Fn(u32, u32) -> u8) -> Prediction {
        let m: Vec<u8> = (0..w * h).map(|i| margin(i % w, i / w)).collect();
        let margin = Plane::from_pixels(w, h, m).unwrap();
        Prediction { labels: Plane::filled(w, h, 1), confidence: margin.clone(), margin, uncertainty: None }
    }

    #[test]
    fn points_at_the_uncertain_region_away_from_scribbles() {
        // Sure everywhere but two uncertain patches; the one at (200, 40) is scribbled.
        let p = prediction(320, 160, |x, y| {
            let near = |cx: u32, cy: u32| x.abs_diff(cx) < 20 && y.abs_diff(cy) < 20;
            if near(60, 100) || near(200, 40) { 10 } else { 250 }
        });
        let mut scribbles = Plane::filled(320, 160, NOT_ANNOTATED);
        let s = next_stroke(&p, &scribbles).unwrap();
        assert!(s.x.abs_diff(60) < 20 && s.y.abs_diff(100) < 20 || s.x.abs_diff(200) < 20 && s.y.abs_diff(40) < 20);
        // Scribbling over the first patch's middle moves the suggestion to the other one.
        for y in 80..120 {
            for x in 40..80 {
                scribbles.pixels_mut()[(y * 320 + x) as usize] = 1;
            }
        }
        let s = next_stroke(&p, &scribbles).unwrap();
        assert!(s.x.abs_diff(200) < 20 && s.y.abs_diff(40) < 20, "{s:?}");
        assert_eq!(s.predicted, 1);
        assert!(s.uncertainty > 0.5);
    }

    #[test]
    fn a_sure_forest_suggests_nothing() {
        let p = prediction(64, 64, |_, _| 255);
        assert_eq!(next_stroke(&p, &Plane::filled(64, 64, NOT_ANNOTATED)), None);
        assert_eq!(next_stroke(&p, &Plane::filled(32, 64, NOT_ANNOTATED)), None);
    }
}
