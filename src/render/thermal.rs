//! Thermal display: palettes as lookup tables, percentile stretch and window/level for 16-bit raw
//! counts, a hole mask (value 0 in registered thermal), and a display-only hole fill; and (in
//! [`super::inpaint`]) the hole filling a network's preprocessing applies.
//!
//! The data is never changed here: every function reads the thermal planes and writes new ones.

use serde::{Deserialize, Serialize};

use crate::base::raster::{Gray8, Gray16, Plane};

/// False-colour palettes for thermal display.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Palette {
    /// Grey, hot is white.
    #[default]
    WhiteHot,
    /// Grey, hot is black.
    BlackHot,
    /// FLIR-style black → purple → red → yellow → white.
    Ironbow,
    /// A piecewise-linear approximation of matplotlib's perceptually uniform "inferno".
    Inferno,
}

impl Palette {
    /// Every palette, in menu order.
    pub const ALL: [Palette; 4] = [Palette::WhiteHot, Palette::BlackHot, Palette::Ironbow, Palette::Inferno];

    /// Menu label.
    pub fn label(self) -> &'static str {
        match self {
            Palette::WhiteHot => "White-hot",
            Palette::BlackHot => "Black-hot",
            Palette::Ironbow => "Ironbow",
            Palette::Inferno => "Inferno",
        }
    }

    /// 256-entry RGB lookup table.
    pub fn lut(self) -> [[u8; 3]; 256] {
        let stops: &[(f32, [u8; 3])] = match self {
            Palette::WhiteHot => &[(0.0, [0, 0, 0]), (1.0, [255, 255, 255])],
            Palette::BlackHot => &[(0.0, [255, 255, 255]), (1.0, [0, 0, 0])],
            Palette::Ironbow => &[
                (0.0, [0, 0, 10]),
                (0.15, [40, 0, 110]),
                (0.35, [150, 10, 140]),
                (0.55, [225, 60, 40]),
                (0.75, [250, 150, 0]),
                (0.9, [255, 220, 70]),
                (1.0, [255, 255, 235]),
            ],
            Palette::Inferno => &[
                (0.0, [0, 0, 4]),
                (0.125, [31, 12, 72]),
                (0.25, [85, 15, 109]),
                (0.375, [136, 34, 106]),
                (0.5, [186, 54, 85]),
                (0.625, [227, 89, 51]),
                (0.75, [249, 140, 10]),
                (0.875, [249, 201, 50]),
                (1.0, [252, 255, 164]),
            ],
        };
        let mut lut = [[0u8; 3]; 256];
        for (i, entry) in lut.iter_mut().enumerate() {
            let t = i as f32 / 255.0;
            let k = stops.windows(2).position(|w| t <= w[1].0).unwrap_or(stops.len() - 2);
            let (t0, c0) = stops[k];
            let (t1, c1) = stops[k + 1];
            let f = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
            for ch in 0..3 {
                entry[ch] = (c0[ch] as f32 + (c1[ch] as f32 - c0[ch] as f32) * f).round() as u8;
            }
        }
        lut
    }
}

/// A contrast window over 16-bit counts: `lo` maps to palette index 0, `hi` to 255.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Window16 {
    /// Count shown as the coldest colour.
    pub lo: u16,
    /// Count shown as the hottest colour.
    pub hi: u16,
}

impl Window16 {
    /// Window with centre `level` and width `width`, clamped to the u16 range.
    pub fn from_level_width(level: f32, width: f32) -> Self {
        let half = (width.max(1.0)) / 2.0;
        let lo = (level - half).clamp(0.0, 65534.0) as u16;
        let hi = ((level + half).clamp(lo as f32 + 1.0, 65535.0)) as u16;
        Self { lo, hi }
    }

    /// Centre of the window.
    pub fn level(&self) -> f32 {
        (self.lo as f32 + self.hi as f32) / 2.0
    }

    /// Width of the window.
    pub fn width(&self) -> f32 {
        (self.hi as f32 - self.lo as f32).max(1.0)
    }
}

/// The `lo_pct` and `hi_pct` percentiles (0..100) of the non-hole (non-zero) counts, as a window.
/// Holes are left out so that they never count as the coldest value. Returns `None` when every
/// pixel is a hole.
pub fn percentile_window(raw: &Gray16, lo_pct: f32, hi_pct: f32) -> Option<Window16> {
    let mut histogram = vec![0u32; 65536];
    for &v in raw.pixels() {
        histogram[v as usize] += 1;
    }
    histogram[0] = 0;
    let total: u64 = histogram.iter().map(|&c| c as u64).sum();
    if total == 0 {
        return None;
    }
    let rank = |pct: f32| ((pct.clamp(0.0, 100.0) / 100.0) * (total - 1) as f32).round() as u64;
    let (lo_rank, hi_rank) = (rank(lo_pct), rank(hi_pct));
    let (mut lo, mut hi) = (None, None);
    let mut seen = 0u64;
    for (value, &count) in histogram.iter().enumerate() {
        if count == 0 {
            continue;
        }
        seen += count as u64;
        if lo.is_none() && seen > lo_rank {
            lo = Some(value as u16);
        }
        if seen > hi_rank {
            hi = Some(value as u16);
            break;
        }
    }
    let lo = lo?;
    let hi = hi?.max(lo.saturating_add(1));
    Some(Window16 { lo, hi })
}

/// Options for turning thermal into display colours.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThermalStyle {
    /// Palette.
    pub palette: Palette,
    /// Colour for holes (value 0), RGB.
    pub hole_color: [u8; 3],
}

impl Default for ThermalStyle {
    fn default() -> Self {
        Self { palette: Palette::WhiteHot, hole_color: HOLE_COLOR }
    }
}

/// Default hole colour: a teal that none of the palettes produce.
pub const HOLE_COLOR: [u8; 3] = [0, 150, 160];

/// Renders 8-bit AGC thermal into RGBA (`out` has 4 bytes a pixel). Holes get the hole colour.
pub fn render_gray8(thermal: &Gray8, style: &ThermalStyle, out: &mut [u8]) {
    let lut = rgba_lut8(style);
    for (px, &v) in out.chunks_exact_mut(4).zip(thermal.pixels()) {
        px.copy_from_slice(&lut[v as usize]);
    }
}

fn rgba_lut8(style: &ThermalStyle) -> [[u8; 4]; 256] {
    let palette = style.palette.lut();
    let mut lut = [[0u8; 4]; 256];
    for (i, e) in lut.iter_mut().enumerate() {
        let c = palette[i];
        *e = [c[0], c[1], c[2], 255];
    }
    let h = style.hole_color;
    lut[0] = [h[0], h[1], h[2], 255];
    lut
}

/// Renders raw 16-bit counts through `window` into RGBA. Holes (0) get the hole colour.
pub fn render_gray16(raw: &Gray16, window: Window16, style: &ThermalStyle, out: &mut [u8]) {
    let palette = style.palette.lut();
    // One 64 Ki-entry table turns the per-pixel work into a single lookup.
    let span = (window.hi as f32 - window.lo as f32).max(1.0);
    let mut lut = vec![[0u8; 4]; 65536];
    for (v, e) in lut.iter_mut().enumerate() {
        let t = ((v as f32 - window.lo as f32) / span).clamp(0.0, 1.0);
        let c = palette[(t * 255.0).round() as usize];
        *e = [c[0], c[1], c[2], 255];
    }
    let h = style.hole_color;
    lut[0] = [h[0], h[1], h[2], 255];
    for (px, &v) in out.chunks_exact_mut(4).zip(raw.pixels()) {
        px.copy_from_slice(&lut[v as usize]);
    }
}

/// Renders raw counts through their °C: `lo_c` maps to the palette's first colour, `hi_c` to its
/// last, linearly in degrees (not in counts: the camera's response is not linear). Holes (0) and
/// counts without a temperature get the hole colour.
pub fn render_celsius(
    raw: &Gray16,
    celsius: &crate::thermal::CelsiusTable,
    lo_c: f32,
    hi_c: f32,
    style: &ThermalStyle,
    out: &mut [u8],
) {
    let palette = style.palette.lut();
    let h = style.hole_color;
    let hole = [h[0], h[1], h[2], 255];
    let span = (hi_c - lo_c).max(1e-3);
    let (first, last) = celsius.raw_range();
    // One entry per count of the frame's range: a lookup per pixel.
    let lut: Vec<[u8; 4]> = (first..=last)
        .map(|v| {
            let c = celsius.get(v);
            if !c.is_finite() {
                return hole;
            }
            let t = ((c - lo_c) / span).clamp(0.0, 1.0);
            let k = palette[(t * 255.0).round() as usize];
            [k[0], k[1], k[2], 255]
        })
        .collect();
    for (px, &v) in out.chunks_exact_mut(4).zip(raw.pixels()) {
        let colour = if v == 0 { None } else { v.checked_sub(first).and_then(|i| lut.get(i as usize)) };
        px.copy_from_slice(colour.unwrap_or(&hole));
    }
}

/// The `lo_pct` and `hi_pct` percentiles of a frame's temperatures (holes left out), °C.
pub fn percentile_celsius(
    raw: &Gray16,
    celsius: &crate::thermal::CelsiusTable,
    lo_pct: f32,
    hi_pct: f32,
) -> Option<(f32, f32)> {
    let w = percentile_window(raw, lo_pct, hi_pct)?;
    let (lo, hi) = (celsius.get(w.lo), celsius.get(w.hi));
    (lo.is_finite() && hi.is_finite()).then_some((lo, hi.max(lo + 0.1)))
}

/// Fills holes (value 0) for display only: each hole pixel takes the mean of its already-known
/// 8-neighbours, working inwards from the hole border (an onion-peel fill). Returns a new image; the
/// input is untouched. Pixels in a frame that is all holes stay 0.
pub fn fill_holes_for_display<T>(img: &Plane<T>) -> Plane<T>
where
    T: Copy + Default + PartialEq + Into<u32> + TryFrom<u32>,
{
    let (w, h) = (img.width() as i64, img.height() as i64);
    let zero = T::default();
    let mut out = img.clone();
    let mut known: Vec<bool> = img.pixels().iter().map(|&v| v != zero).collect();
    let mut frontier: Vec<usize> = Vec::new();
    let neighbours = |i: usize| {
        let (x, y) = ((i as i64) % w, (i as i64) / w);
        (-1..=1i64)
            .flat_map(move |dy| (-1..=1i64).map(move |dx| (x + dx, y + dy)))
            .filter(move |&(nx, ny)| (nx, ny) != (x, y) && nx >= 0 && ny >= 0 && nx < w && ny < h)
            .map(move |(nx, ny)| (ny * w + nx) as usize)
    };
    for i in 0..known.len() {
        if !known[i] && neighbours(i).any(|n| known[n]) {
            frontier.push(i);
        }
    }
    let mut queued = vec![false; known.len()];
    for &i in &frontier {
        queued[i] = true;
    }
    while !frontier.is_empty() {
        let mut values = Vec::with_capacity(frontier.len());
        for &i in &frontier {
            let (mut sum, mut n) = (0u32, 0u32);
            for j in neighbours(i) {
                if known[j] {
                    sum += out.pixels()[j].into();
                    n += 1;
                }
            }
            values.push((i, (sum + n / 2) / n.max(1)));
        }
        let mut next = Vec::new();
        for (i, v) in values {
            out.pixels_mut()[i] = T::try_from(v.max(1)).unwrap_or(zero);
            known[i] = true;
        }
        for &i in &frontier {
            for j in neighbours(i) {
                if !known[j] && !queued[j] {
                    queued[j] = true;
                    next.push(j);
                }
            }
        }
        frontier = next;
    }
    out
}

/// Number of hole pixels (value 0).
pub fn hole_count<T: Copy + Default + PartialEq>(img: &Plane<T>) -> usize {
    let zero = T::default();
    img.pixels().iter().filter(|&&v| v == zero).count()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn palettes_run_from_cold_to_hot() {
        let white = Palette::WhiteHot.lut();
        assert_eq!(white[0], [0, 0, 0]);
        assert_eq!(white[255], [255, 255, 255]);
        assert_eq!(Palette::BlackHot.lut()[0], [255, 255, 255]);
        for p in [Palette::Ironbow, Palette::Inferno] {
            let lut = p.lut();
            let luma = |c: [u8; 3]| c[0] as u32 * 3 + c[1] as u32 * 6 + c[2] as u32;
            assert!(luma(lut[0]) < luma(lut[128]) && luma(lut[128]) < luma(lut[255]), "{p:?}");
        }
    }

    #[test]
    fn percentiles_ignore_holes() {
        // 100 values 1..=100 plus many holes.
        let mut px: Vec<u16> = (1..=100).collect();
        px.extend(std::iter::repeat_n(0, 400));
        let raw = Plane::from_pixels(50, 10, px).unwrap();
        let w = percentile_window(&raw, 1.0, 99.0).unwrap();
        assert_eq!((w.lo, w.hi), (2, 99));
        assert!(percentile_window(&Plane::filled(4, 4, 0u16), 1.0, 99.0).is_none());
    }

    #[test]
    fn render16_maps_window_and_holes() {
        let raw = Plane::from_pixels(4, 1, vec![0u16, 1000, 1500, 2000]).unwrap();
        let mut out = vec![0u8; 16];
        render_gray16(&raw, Window16 { lo: 1000, hi: 2000 }, &ThermalStyle::default(), &mut out);
        assert_eq!(&out[0..4], &[HOLE_COLOR[0], HOLE_COLOR[1], HOLE_COLOR[2], 255]);
        assert_eq!(&out[4..8], &[0, 0, 0, 255]);
        assert_eq!(out[8], 128);
        assert_eq!(&out[12..16], &[255, 255, 255, 255]);
    }

    #[test]
    fn celsius_rendering_is_linear_in_degrees() {
        let camera = crate::thermal::synth::ax8_like_camera();
        let model = crate::thermal::TemperatureModel::new(&camera, &camera.object()).unwrap();
        let raw = Plane::from_pixels(4, 1, vec![0u16, 16000, 18000, 20000]).unwrap();
        let table = crate::thermal::CelsiusTable::for_frame(
            &model,
            &Plane::from_pixels(3, 1, vec![16000, 18000, 20000]).unwrap(),
        );
        let (lo, hi) = (table.get(16000), table.get(20000));
        let mut out = vec![0u8; 16];
        render_celsius(&raw, &table, lo, hi, &ThermalStyle::default(), &mut out);
        assert_eq!(&out[0..3], &HOLE_COLOR, "hole");
        assert_eq!((out[4], out[12]), (0, 255), "range ends");
        let mid = table.get(18000);
        let expected = ((mid - lo) / (hi - lo) * 255.0).round() as u8;
        assert_eq!(out[8], expected, "white-hot grey follows degrees");
        assert!(percentile_celsius(&raw, &table, 0.0, 100.0).unwrap().0 == lo);
    }

    #[test]
    fn hole_fill_is_display_only_and_fills_from_the_border() {
        let img = Plane::from_pixels(5, 1, vec![10u8, 0, 0, 0, 50]).unwrap();
        let filled = fill_holes_for_display(&img);
        assert_eq!(img.pixels(), &[10, 0, 0, 0, 50]);
        assert_eq!(filled.pixels(), &[10, 10, 30, 50, 50]);
        assert_eq!(hole_count(&filled), 0);
    }

    #[test]
    fn window_level_round_trip() {
        let w = Window16::from_level_width(5000.0, 1000.0);
        assert_eq!((w.lo, w.hi), (4500, 5500));
        assert_eq!(w.level(), 5000.0);
    }
}
