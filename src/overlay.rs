//! Display compositing: labels over a base image (filled or outline), thermal blended over RGB.
//! Works on RGBA byte buffers of the full frame and updates only a given rectangle, so a brush dab
//! costs a few hundred pixels, not a frame.

use crate::paint::PixelRect;
use crate::raster::{Labels, Rgb8};

/// How label colours are drawn over the base image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OverlayStyle {
    /// Fill opacity, 0 (invisible) to 1 (opaque).
    pub opacity: f32,
    /// Draw only class borders (at full opacity), leaving the inside clear.
    pub outline_only: bool,
    /// Hide labels entirely (the base shows through).
    pub hidden: bool,
}

impl Default for OverlayStyle {
    fn default() -> Self {
        Self { opacity: 0.5, outline_only: false, hidden: false }
    }
}

/// RGB pixels to RGBA bytes (opaque).
pub fn rgb_to_rgba(rgb: &Rgb8, out: &mut [u8]) {
    for (o, p) in out.chunks_exact_mut(4).zip(rgb.pixels()) {
        o.copy_from_slice(&[p[0], p[1], p[2], 255]);
    }
}

/// Composites labels over `base` into `out` (both RGBA, full frame) inside `rect`, grown by one
/// pixel so that outlines next to the rectangle stay correct. Background (id 0) is transparent.
pub fn composite_labels(
    base: &[u8],
    labels: &Labels,
    colors: &[[u8; 3]; 256],
    style: &OverlayStyle,
    rect: PixelRect,
    out: &mut [u8],
) {
    let (w, h) = labels.size();
    let r = PixelRect {
        x0: rect.x0.saturating_sub(1),
        y0: rect.y0.saturating_sub(1),
        x1: (rect.x1 + 1).min(w),
        y1: (rect.y1 + 1).min(h),
    };
    let stride = w as usize;
    let ids = labels.pixels();
    let alpha = if style.outline_only { 256 } else { (style.opacity.clamp(0.0, 1.0) * 256.0).round() as u32 };
    let inv = 256 - alpha;
    for y in r.y0..r.y1 {
        let row = y as usize * stride;
        let base_row = &base[row * 4 + r.x0 as usize * 4..row * 4 + r.x1 as usize * 4];
        let out_row = &mut out[row * 4 + r.x0 as usize * 4..row * 4 + r.x1 as usize * 4];
        if style.hidden || alpha == 0 {
            out_row.copy_from_slice(base_row);
            continue;
        }
        for (i, x) in (r.x0..r.x1).enumerate() {
            let id = ids[row + x as usize];
            let o = &mut out_row[i * 4..i * 4 + 4];
            let b = &base_row[i * 4..i * 4 + 4];
            let draw = id != 0
                && (!style.outline_only || {
                    let xu = x as usize;
                    (x == 0 || ids[row + xu - 1] != id)
                        || (x + 1 == w || ids[row + xu + 1] != id)
                        || (y == 0 || ids[row - stride + xu] != id)
                        || (y + 1 == h || ids[row + stride + xu] != id)
                });
            if draw {
                let c = colors[id as usize];
                o[0] = ((b[0] as u32 * inv + c[0] as u32 * alpha) >> 8) as u8;
                o[1] = ((b[1] as u32 * inv + c[1] as u32 * alpha) >> 8) as u8;
                o[2] = ((b[2] as u32 * inv + c[2] as u32 * alpha) >> 8) as u8;
                o[3] = 255;
            } else {
                o.copy_from_slice(b);
            }
        }
    }
}

/// Blends `top` over `bottom` (RGBA, same size) with opacity `alpha` (0..1) into `out`.
pub fn blend(bottom: &[u8], top: &[u8], alpha: f32, out: &mut [u8]) {
    let a = (alpha.clamp(0.0, 1.0) * 256.0).round() as u32;
    let inv = 256 - a;
    for ((o, b), t) in out.chunks_exact_mut(4).zip(bottom.chunks_exact(4)).zip(top.chunks_exact(4)) {
        o[0] = ((b[0] as u32 * inv + t[0] as u32 * a) >> 8) as u8;
        o[1] = ((b[1] as u32 * inv + t[1] as u32 * a) >> 8) as u8;
        o[2] = ((b[2] as u32 * inv + t[2] as u32 * a) >> 8) as u8;
        o[3] = 255;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::classes::ClassSet;
    use crate::raster::Plane;

    #[test]
    fn fill_blends_and_background_is_clear() {
        let labels = Plane::from_pixels(2, 1, vec![0u8, 1]).unwrap();
        let base = vec![100u8, 100, 100, 255, 100, 100, 100, 255];
        let mut out = vec![0u8; 8];
        let colors = ClassSet::pst900().color_table();
        let style = OverlayStyle { opacity: 0.5, ..Default::default() };
        composite_labels(&base, &labels, &colors, &style, PixelRect::full(2, 1), &mut out);
        assert_eq!(&out[0..4], &[100, 100, 100, 255]);
        assert_eq!(&out[4..8], &[177, 50, 50, 255]);
        let hidden = OverlayStyle { hidden: true, ..style };
        composite_labels(&base, &labels, &colors, &hidden, PixelRect::full(2, 1), &mut out);
        assert_eq!(out, base);
    }

    #[test]
    fn outline_marks_only_borders() {
        let labels = Plane::from_pixels(5, 5, {
            let mut v = vec![0u8; 25];
            for y in 1..4 {
                for x in 1..4 {
                    v[y * 5 + x] = 2;
                }
            }
            v
        })
        .unwrap();
        let base = vec![0u8; 100];
        let mut out = vec![9u8; 100];
        let style = OverlayStyle { outline_only: true, ..Default::default() };
        composite_labels(&base, &labels, &ClassSet::pst900().color_table(), &style, PixelRect::full(5, 5), &mut out);
        let green = |x: usize, y: usize| out[(y * 5 + x) * 4 + 1];
        assert_eq!(green(1, 1), 255);
        assert_eq!(green(2, 1), 255);
        assert_eq!(green(2, 2), 0, "interior stays clear");
        assert_eq!(green(0, 0), 0);
    }

    #[test]
    fn blend_mixes() {
        let mut out = vec![0u8; 4];
        blend(&[0, 0, 0, 255], &[200, 100, 0, 255], 0.5, &mut out);
        assert_eq!(out, [100, 50, 0, 255]);
    }
}
