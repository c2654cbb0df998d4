//! Network input preprocessing as the reference inference code does it: Pillow's bilinear resize
//! on 8-bit planes (a triangle filter widened by the scale when shrinking, fixed-point weights,
//! horizontal pass then vertical, each rounded to 8 bits), then scaling to [0, 1].

/// Pillow's fixed-point precision for 8-bit resampling (32 bits minus 8 for the value, 2 spare).
const PRECISION_BITS: u32 = 32 - 8 - 2;

/// Resampling weights of one output coordinate: first source index and fixed-point weights.
struct Taps {
    first: usize,
    weights: Vec<i32>,
}

/// Weights of Pillow's bilinear filter (support 1, scaled by the shrink factor) for `out` samples
/// over `input` samples.
fn taps(input: usize, out: usize) -> Vec<Taps> {
    let scale = input as f64 / out as f64;
    let filter_scale = scale.max(1.0);
    let support = filter_scale;
    (0..out)
        .map(|o| {
            let centre = (o as f64 + 0.5) * scale;
            // Pillow truncates with a C cast; the values here are >= -0.5, so this matches.
            let first = ((centre - support + 0.5) as i64).max(0) as usize;
            let end = ((centre + support + 0.5) as i64).min(input as i64).max(first as i64) as usize;
            let raw: Vec<f64> = (first..end)
                .map(|x| {
                    let d = ((x as f64 - centre + 0.5) / filter_scale).abs();
                    if d < 1.0 { 1.0 - d } else { 0.0 }
                })
                .collect();
            let total: f64 = raw.iter().sum();
            let one = f64::from(1u32 << PRECISION_BITS);
            let weights = raw
                .iter()
                .map(|&k| {
                    let k = if total != 0.0 { k / total } else { 0.0 };
                    if k < 0.0 { (-0.5 + k * one) as i32 } else { (0.5 + k * one) as i32 }
                })
                .collect();
            Taps { first, weights }
        })
        .collect()
}

fn apply(taps: &Taps, sample: impl Fn(usize) -> u8) -> u8 {
    let mut acc: i64 = 1 << (PRECISION_BITS - 1);
    for (k, &w) in taps.weights.iter().enumerate() {
        acc += i64::from(sample(taps.first + k)) * i64::from(w);
    }
    (acc >> PRECISION_BITS).clamp(0, 255) as u8
}

/// Resizes an 8-bit plane (`sw x sh`, row-major) to `dw x dh` as Pillow's
/// `Image.resize((dw, dh), Image.BILINEAR)` does.
pub fn resize_bilinear_u8(src: &[u8], sw: usize, sh: usize, dw: usize, dh: usize) -> Vec<u8> {
    if (sw, sh) == (dw, dh) {
        return src.to_vec();
    }
    let horizontal = if sw == dw {
        src.to_vec()
    } else {
        let xs = taps(sw, dw);
        let mut out = Vec::with_capacity(dw * sh);
        for row in src.chunks_exact(sw) {
            out.extend(xs.iter().map(|t| apply(t, |x| row[x])));
        }
        out
    };
    if sh == dh {
        return horizontal;
    }
    let ys = taps(sh, dh);
    let mut out = Vec::with_capacity(dw * dh);
    for t in &ys {
        out.extend((0..dw).map(|x| apply(t, |y| horizontal[y * dw + x])));
    }
    out
}

/// The size torchvision's `Resize(shorter)` gives a `w x h` image: the shorter side becomes
/// `shorter`, the longer one is scaled and truncated.
pub fn shorter_side_size(w: usize, h: usize, shorter: usize) -> (usize, usize) {
    if w <= h { (shorter, shorter * h / w) } else { (shorter * w / h, shorter) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn halving_averages_with_pillows_triangle_weights() {
        // Shrinking 8 -> 4 uses taps 1/8, 3/8, 3/8, 1/8 around each output centre.
        let src = [0u8, 0, 80, 80, 160, 160, 240, 240];
        let out = resize_bilinear_u8(&src, 8, 1, 4, 1);
        // Output 1 covers inputs 1..=4: (0 + 3*80 + 3*80 + 160) / 8 = 80 (edges renormalise).
        assert_eq!(out[1], 80);
        // Output 0 covers inputs 0..=2 with weights 3/7, 3/7, 1/7 after renormalising: 80/7 = 11.4.
        assert_eq!(out[0], 11);
        assert_eq!(out.len(), 4);
    }

    #[test]
    fn identity_and_constant_planes_are_kept() {
        let src: Vec<u8> = (0..12).map(|v| v * 20).collect();
        assert_eq!(resize_bilinear_u8(&src, 4, 3, 4, 3), src);
        let flat = vec![77u8; 64 * 36];
        assert!(resize_bilinear_u8(&flat, 64, 36, 32, 18).iter().all(|&v| v == 77));
        assert!(resize_bilinear_u8(&flat, 64, 36, 100, 50).iter().all(|&v| v == 77));
    }

    #[test]
    fn torchvision_resize_keeps_the_aspect() {
        assert_eq!(shorter_side_size(1280, 720, 360), (640, 360));
        assert_eq!(shorter_side_size(640, 480, 360), (480, 360));
    }
}
