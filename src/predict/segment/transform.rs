//! The arithmetic around the two graphs, exactly as Segment Anything's `SamPredictor` does it:
//! the longest side to the encoder's size (`ResizeLongestSide`: Pillow's bilinear filter), SAM's
//! pixel normalisation and bottom-right zero padding, prompts scaled into the resized frame, SAM's
//! rule for choosing among the decoder's masks, and the low-resolution logits brought back to the
//! frame (`postprocess_masks`: bilinear to the padded square, crop, bilinear to the frame, both with
//! PyTorch's half-pixel sampling).

use crate::base::raster::Rgb8;
use crate::predict::network::preprocess::resize_bilinear_u8;

/// SAM's pixel mean (R, G, B), on 0..255.
pub const PIXEL_MEAN: [f32; 3] = [123.675, 116.28, 103.53];
/// SAM's pixel standard deviation (R, G, B), on 0..255.
pub const PIXEL_STD: [f32; 3] = [58.395, 57.12, 57.375];

/// `ResizeLongestSide.get_preprocess_shape`: the (height, width) of an `h x w` image whose longest
/// side becomes `side`, each rounded half up.
pub fn resized_size(h: usize, w: usize, side: usize) -> (usize, usize) {
    let scale = side as f64 / h.max(w) as f64;
    let round = |v: f64| (v + 0.5) as usize;
    (round(h as f64 * scale), round(w as f64 * scale))
}

/// The image resized as `ResizeLongestSide.apply_image` does (torchvision on a PIL image:
/// Pillow's bilinear filter, per channel, 8-bit): interleaved RGB of `new_h x new_w`.
pub fn resize_image(image: &Rgb8, side: usize) -> (Vec<u8>, (usize, usize)) {
    let (w, h) = image.size();
    let (w, h) = (w as usize, h as usize);
    let (nh, nw) = resized_size(h, w, side);
    let planes: Vec<Vec<u8>> = (0..3)
        .map(|c| {
            let plane: Vec<u8> = image.pixels().iter().map(|p| p[c]).collect();
            resize_bilinear_u8(&plane, w, h, nw, nh)
        })
        .collect();
    let out = planes[0].iter().zip(&planes[1]).zip(&planes[2]).flat_map(|((&r, &g), &b)| [r, g, b]).collect();
    (out, (nh, nw))
}

/// The padded encoder input: `3 x side x side`, normalised, zeros outside the resized image
/// (`Sam.preprocess`: normalise, then pad).
pub fn padded_input(resized: &[u8], (nh, nw): (usize, usize), side: usize) -> Vec<f32> {
    let mut out = vec![0f32; 3 * side * side];
    for c in 0..3 {
        let plane = &mut out[c * side * side..(c + 1) * side * side];
        for y in 0..nh.min(side) {
            for x in 0..nw.min(side) {
                let v = f32::from(resized[(y * nw + x) * 3 + c]);
                plane[y * side + x] = (v - PIXEL_MEAN[c]) / PIXEL_STD[c];
            }
        }
    }
    out
}

/// The in-graph-preprocessing encoder's input: `new_h x new_w x 3` floats of 0..255.
pub fn hwc_input(resized: &[u8]) -> Vec<f32> {
    resized.iter().map(|&v| f32::from(v)).collect()
}

/// A point in frame pixels (x, y) scaled into the resized frame (`ResizeLongestSide.apply_coords`,
/// computed in double precision as NumPy does, then float32).
pub fn scale_point((x, y): (f32, f32), frame: (usize, usize), resized: (usize, usize)) -> [f32; 2] {
    let (h, w) = frame;
    let (nh, nw) = resized;
    [(f64::from(x) * (nw as f64 / w as f64)) as f32, (f64::from(y) * (nh as f64 / h as f64)) as f32]
}

/// SAM's rule among the single-mask output (index 0) and the three multimask outputs: with one
/// prompt point (a click, which SAM pads with a non-point, or a box's two corners) the best-scored
/// multimask output, else the single-mask output, as `SamOnnxModel.select_masks` does with
/// `num_points` (padding and box corners counted).
pub fn choose_mask(scores: &[f32], num_points: usize) -> usize {
    if scores.len() < 2 {
        return 0;
    }
    // select_masks adds (num_points - 2.5) * 1000 to the first score.
    let reweight = (num_points as f32 - 2.5) * 1000.0;
    let mut best = 0;
    let mut best_score = scores[0] + reweight;
    for (i, &s) in scores.iter().enumerate().skip(1) {
        if s > best_score {
            best = i;
            best_score = s;
        }
    }
    best
}

/// PyTorch's `upsample_bilinear2d` taps (`align_corners=False`, no antialiasing): the scale is
/// `input / output` in float, the source index `scale * (d + 0.5) - 0.5` clamped at 0.
fn torch_taps(input: usize, output: usize) -> Vec<(usize, usize, f32, f32)> {
    let scale = input as f32 / output as f32;
    (0..output)
        .map(|d| {
            let src = (scale * (d as f32 + 0.5) - 0.5).max(0.0);
            let i0 = (src as usize).min(input - 1);
            let i1 = if i0 + 1 < input { i0 + 1 } else { i0 };
            let l1 = src - i0 as f32;
            (i0, i1, 1.0 - l1, l1)
        })
        .collect()
}

/// Bilinear resize of a `sh x sw` plane to `dh x dw`, PyTorch's way, keeping only the first
/// `keep_h x keep_w` of the output (a crop after the resize, computed without the rest).
fn resize_cropped(src: &[f32], (sh, sw): (usize, usize), (dh, dw): (usize, usize), keep: (usize, usize)) -> Vec<f32> {
    let (kh, kw) = (keep.0.min(dh), keep.1.min(dw));
    let xs = &torch_taps(sw, dw)[..kw];
    let ys = &torch_taps(sh, dh)[..kh];
    let mut out = Vec::with_capacity(kh * kw);
    for &(y0, y1, h0, h1) in ys {
        let (r0, r1) = (&src[y0 * sw..(y0 + 1) * sw], &src[y1 * sw..(y1 + 1) * sw]);
        out.extend(
            xs.iter().map(|&(x0, x1, w0, w1)| h0 * (w0 * r0[x0] + w1 * r0[x1]) + h1 * (w0 * r1[x0] + w1 * r1[x1])),
        );
    }
    out
}

/// The low-resolution logits (`mh x mw`, 256 x 256 for SAM) at frame resolution
/// (`SamPredictor.postprocess_masks`): bilinear to `side x side`, crop to the resized image,
/// bilinear to the frame. Row-major `h x w`.
pub fn upscale_logits(
    low: &[f32],
    mask_size: (usize, usize),
    side: usize,
    resized: (usize, usize),
    frame: (usize, usize),
) -> Vec<f32> {
    let square = resize_cropped(low, mask_size, (side, side), resized);
    resize_cropped(&square, resized, frame, frame)
}

/// The documented fusion of the RGB and thermal answers to one prompt: a weighted mean of the two
/// low-resolution logit maps, each weighted by its predicted IoU (negative scores count as 0, both
/// 0 gives equal weights). A modality whose mask the model trusts dominates where the other is
/// unsure, and a pixel both call background stays background. Returns the fused logits and score.
pub fn fuse(rgb: (&[f32], f32), thermal: (&[f32], f32)) -> (Vec<f32>, f32) {
    let (wr, wt) = (rgb.1.max(0.0), thermal.1.max(0.0));
    let (wr, wt) = if wr + wt > 0.0 { (wr / (wr + wt), wt / (wr + wt)) } else { (0.5, 0.5) };
    let logits = rgb.0.iter().zip(thermal.0).map(|(&a, &b)| wr * a + wt * b).collect();
    (logits, wr * rgb.1 + wt * thermal.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_and_points_follow_resize_longest_side() {
        assert_eq!(resized_size(720, 1280, 1024), (576, 1024));
        assert_eq!(resized_size(480, 640, 1024), (768, 1024));
        assert_eq!(resized_size(1500, 2250, 1024), (683, 1024));
        assert_eq!(scale_point((640.0, 360.0), (720, 1280), (576, 1024)), [512.0, 288.0]);
    }

    #[test]
    fn sams_rule_picks_the_best_multimask_output_only_for_one_point() {
        let scores = [0.9, 0.2, 0.7, 0.5];
        // A click plus SAM's padding point: the best of outputs 1..3.
        assert_eq!(choose_mask(&scores, 2), 2);
        // Two clicks plus padding, or a box and a click: the single-mask output.
        assert_eq!(choose_mask(&scores, 3), 0);
        assert_eq!(choose_mask(&[0.3], 2), 0);
    }

    #[test]
    fn upscaling_matches_pytorch_bilinear_on_a_ramp() {
        // A 4x4 ramp to 8x8 (scale 0.5): PyTorch samples at 0.5 * (d + 0.5) - 0.5, clamped at 0.
        let low: Vec<f32> = (0..16).map(|i| (i % 4) as f32).collect();
        let up = resize_cropped(&low, (4, 4), (8, 8), (8, 8));
        let row: Vec<f32> = up[..8].to_vec();
        assert_eq!(row, vec![0.0, 0.25, 0.75, 1.25, 1.75, 2.25, 2.75, 3.0]);
        // The crop keeps the top-left of the full resize.
        let cropped = resize_cropped(&low, (4, 4), (8, 8), (3, 5));
        assert_eq!(cropped.len(), 15);
        assert_eq!(&cropped[..5], &up[..5]);
        assert_eq!(&cropped[10..15], &up[16..21]);
    }

    #[test]
    fn normalisation_and_padding_as_sam_preprocess() {
        let resized = vec![255u8, 0, 128, 10, 20, 30];
        let x = padded_input(&resized, (1, 2), 4);
        assert!((x[0] - (255.0 - 123.675) / 58.395).abs() < 1e-6);
        assert!((x[1] - (10.0 - 123.675) / 58.395).abs() < 1e-6);
        assert_eq!(x[2], 0.0);
        assert_eq!(x[4], 0.0);
        assert!((x[16] - (0.0 - 116.28) / 57.12).abs() < 1e-6);
    }

    #[test]
    fn fusion_weights_by_predicted_iou() {
        let (l, s) = fuse((&[2.0, -2.0], 0.75), (&[-2.0, 6.0], 0.25));
        assert_eq!(l, vec![1.0, 0.0]);
        assert!((s - 0.625).abs() < 1e-6);
        let (l, _) = fuse((&[1.0], -0.5), (&[3.0], -0.1));
        assert_eq!(l, vec![2.0]);
    }
}
