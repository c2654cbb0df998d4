//! The three-channel image the encoder sees: the RGB image as it is, or the thermal image rendered
//! as the user sees it (8-bit AGC or raw 16-bit counts through a window, through a palette) with
//! holes black. White-hot 8-bit thermal is therefore grey R = G = B, the value as stored.

use crate::base::raster::{Gray8, Gray16, Rgb8};
use crate::dataset::FrameData;
use crate::render::thermal::{self, Palette, ThermalStyle, Window16};

/// Which thermal plane is rendered, and how.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ThermalRendering {
    /// The 8-bit AGC image through the palette.
    Agc8 {
        /// Palette.
        palette: Palette,
    },
    /// Raw 16-bit counts through a window (`None`: the 1st to 99th percentile of non-hole counts,
    /// the display's default) and the palette.
    Raw16 {
        /// Contrast window.
        window: Option<Window16>,
        /// Palette.
        palette: Palette,
    },
}

impl ThermalRendering {
    /// One line for status and the CLI.
    pub fn describe(self) -> String {
        match self {
            ThermalRendering::Agc8 { palette } => format!("8-bit thermal, {}", palette.label()),
            ThermalRendering::Raw16 { window: Some(w), palette } => {
                format!("raw thermal {}..{}, {}", w.lo, w.hi, palette.label())
            }
            ThermalRendering::Raw16 { window: None, palette } => {
                format!("raw thermal, 1-99 % stretch, {}", palette.label())
            }
        }
    }
}

fn rgba_to_rgb(width: u32, height: u32, rgba: &[u8]) -> Option<Rgb8> {
    let pixels = rgba.chunks_exact(4).map(|p| [p[0], p[1], p[2]]).collect();
    Rgb8::from_pixels(width, height, pixels)
}

const BLACK_HOLES: [u8; 3] = [0, 0, 0];

/// 8-bit thermal through a palette, holes black.
pub fn render_agc8(t8: &Gray8, palette: Palette) -> Option<Rgb8> {
    let (w, h) = t8.size();
    let mut rgba = vec![0u8; w as usize * h as usize * 4];
    thermal::render_gray8(t8, &ThermalStyle { palette, hole_color: BLACK_HOLES }, &mut rgba);
    rgba_to_rgb(w, h, &rgba)
}

/// Raw counts through a window (or the 1-99 % stretch) and a palette, holes black.
pub fn render_raw16(raw: &Gray16, window: Option<Window16>, palette: Palette) -> Option<Rgb8> {
    let (w, h) = raw.size();
    let window =
        window.or_else(|| thermal::percentile_window(raw, 1.0, 99.0)).unwrap_or(Window16 { lo: 0, hi: u16::MAX });
    let mut rgba = vec![0u8; w as usize * h as usize * 4];
    thermal::render_gray16(raw, window, &ThermalStyle { palette, hole_color: BLACK_HOLES }, &mut rgba);
    rgba_to_rgb(w, h, &rgba)
}

/// The frame's thermal image as the encoder gets it; `None` when the frame lacks that plane (raw
/// falls back to 8-bit, as the display does).
pub fn thermal_image(frame: &FrameData, rendering: ThermalRendering) -> Option<Rgb8> {
    match rendering {
        ThermalRendering::Raw16 { window, palette } => match &frame.thermal_raw {
            Some(raw) => render_raw16(raw, window, palette),
            None => render_agc8(frame.thermal.as_ref()?, palette),
        },
        ThermalRendering::Agc8 { palette } => match &frame.thermal {
            Some(t8) => render_agc8(t8, palette),
            None => render_raw16(frame.thermal_raw.as_ref()?, None, palette),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn white_hot_8_bit_is_the_stored_grey_with_black_holes() {
        let t8 = Gray8::from_pixels(3, 1, vec![0, 100, 255]).unwrap();
        let rgb = render_agc8(&t8, Palette::WhiteHot).unwrap();
        assert_eq!(rgb.pixels(), &[[0, 0, 0], [100, 100, 100], [255, 255, 255]]);
        let raw = Gray16::from_pixels(3, 1, vec![0, 1000, 2000]).unwrap();
        let rgb = render_raw16(&raw, Some(Window16 { lo: 1000, hi: 2000 }), Palette::WhiteHot).unwrap();
        assert_eq!(rgb.pixels(), &[[0, 0, 0], [0, 0, 0], [255, 255, 255]]);
    }
}
