//! The shared view transform and the display layers (RGBA buffers plus their GPU textures).

use egui::{ColorImage, Pos2, Rect, TextureHandle, TextureOptions, Vec2};

use crate::app::settings::{PaneContent, ThermalSource};
use crate::base::classes::ClassSet;
use crate::base::raster::{Gray8, Gray16, Labels};
use crate::dataset::FrameData;
use crate::edit::paint::PixelRect;
use crate::render::overlay::{self, OverlayStyle};
use crate::render::thermal::{self, Palette, ThermalStyle, Window16};

/// Zoom and pan shared by every pane: the same image point sits at every pane's centre.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewTransform {
    /// Screen points per image pixel.
    pub zoom: f32,
    /// Image coordinate shown at each pane's centre.
    pub center_in_image: Vec2,
}

impl Default for ViewTransform {
    fn default() -> Self {
        Self { zoom: 1.0, center_in_image: Vec2::ZERO }
    }
}

impl ViewTransform {
    /// Smallest and largest zoom.
    pub const ZOOM_RANGE: (f32, f32) = (0.02, 64.0);

    /// Image position (pixels) under a screen position in a pane.
    pub fn image_from_screen(&self, pane: Rect, pos_in_screen: Pos2) -> Vec2 {
        self.center_in_image + (pos_in_screen - pane.center()) / self.zoom
    }

    /// Screen position of an image position in a pane.
    pub fn screen_from_image(&self, pane: Rect, pos_in_image: Vec2) -> Pos2 {
        pane.center() + (pos_in_image - self.center_in_image) * self.zoom
    }

    /// Fits a `size` image in a pane.
    pub fn fit(pane: Vec2, size: Vec2) -> Self {
        let zoom = (pane.x / size.x).min(pane.y / size.y).clamp(Self::ZOOM_RANGE.0, Self::ZOOM_RANGE.1);
        Self { zoom, center_in_image: size / 2.0 }
    }

    /// Zooms by `factor`, keeping the image point under `anchor` fixed.
    pub fn zoom_around(&mut self, pane: Rect, anchor: Pos2, factor: f32) {
        let fixed = self.image_from_screen(pane, anchor);
        self.zoom = (self.zoom * factor).clamp(Self::ZOOM_RANGE.0, Self::ZOOM_RANGE.1);
        self.center_in_image = fixed - (anchor - pane.center()) / self.zoom;
    }

    /// Pans by a screen-space delta.
    pub fn pan(&mut self, delta_in_screen: Vec2) {
        self.center_in_image -= delta_in_screen / self.zoom;
    }
}

/// What the thermal layer was rendered with; a change re-renders it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThermalKey {
    /// Palette.
    pub palette: Palette,
    /// 8-bit or raw.
    pub source: ThermalSource,
    /// Window used for raw data.
    pub window: Option<Window16>,
    /// Display-only hole fill.
    pub fill_holes: bool,
    /// The °C range of the temperature display.
    pub celsius: Option<(f32, f32)>,
}

/// RGBA buffers of every pane content for one frame, and their textures.
pub struct Layers {
    width: u32,
    height: u32,
    rgb: Vec<u8>,
    thermal: Vec<u8>,
    labels_over_rgb: Vec<u8>,
    labels_over_thermal: Vec<u8>,
    thermal_over_rgb: Vec<u8>,
    textures: [Option<TextureHandle>; 5],
    thermal_key: Option<ThermalKey>,
    overlay_style: Option<OverlayStyle>,
    blend: Option<f32>,
    filled_thermal8: Option<Gray8>,
    filled_thermal16: Option<Gray16>,
    /// Which thermal plane the thermal layer shows, after fallbacks (for the status line).
    pub thermal_shown: Option<ThermalSource>,
}

fn slot(content: PaneContent) -> usize {
    match content {
        PaneContent::Rgb => 0,
        PaneContent::Thermal => 1,
        PaneContent::LabelsOverRgb => 2,
        PaneContent::LabelsOverThermal => 3,
        PaneContent::ThermalOverRgb => 4,
        // Model-review panes draw the colour image with an overlay of their own on top.
        PaneContent::PredictionOverRgb
        | PaneContent::Errors
        | PaneContent::Disagreement
        | PaneContent::Uncertainty
        | PaneContent::AlignmentCheck => 0,
    }
}

const TEXTURE_OPTIONS: TextureOptions = TextureOptions {
    magnification: egui::TextureFilter::Nearest,
    minification: egui::TextureFilter::Linear,
    wrap_mode: egui::TextureWrapMode::ClampToEdge,
    mipmap_mode: None,
};

impl Layers {
    /// Builds the colour layer of a frame; the others are built by [`Layers::update`].
    pub fn new(data: &FrameData) -> Self {
        let n = (data.width * data.height * 4) as usize;
        let mut rgb = vec![0u8; n];
        match &data.rgb {
            Some(img) => overlay::rgb_to_rgba(img, &mut rgb),
            None => {
                // No colour image: show a neutral grey so overlays stay readable.
                for px in rgb.chunks_exact_mut(4) {
                    px.copy_from_slice(&[40, 40, 40, 255]);
                }
            }
        }
        Self {
            width: data.width,
            height: data.height,
            labels_over_rgb: rgb.clone(),
            thermal: vec![0; n],
            labels_over_thermal: vec![0; n],
            thermal_over_rgb: vec![0; n],
            rgb,
            textures: Default::default(),
            thermal_key: None,
            overlay_style: None,
            blend: None,
            filled_thermal8: None,
            filled_thermal16: None,
            thermal_shown: None,
        }
    }

    /// Frame size.
    pub fn size(&self) -> Vec2 {
        Vec2::new(self.width as f32, self.height as f32)
    }

    /// Re-renders whatever the given settings invalidate, then uploads changed pixels. `changed`
    /// is the label area edited since the last call.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        ctx: &egui::Context,
        data: &FrameData,
        labels: &Labels,
        classes: &ClassSet,
        thermal_key: ThermalKey,
        overlay_style: OverlayStyle,
        blend: f32,
        changed: Option<PixelRect>,
    ) {
        let full = PixelRect::full(self.width, self.height);
        let mut dirty = [None::<PixelRect>; 5];
        if self.thermal_key != Some(thermal_key) {
            self.render_thermal(data, thermal_key);
            self.thermal_key = Some(thermal_key);
            self.blend = None;
            dirty[1] = Some(full);
            self.overlay_style = None;
        }
        if self.blend != Some(blend) {
            overlay::blend(&self.rgb, &self.thermal, blend, &mut self.thermal_over_rgb);
            self.blend = Some(blend);
            dirty[4] = Some(full);
        }
        let colors = classes.color_table();
        let label_rect = if self.overlay_style != Some(overlay_style) {
            self.overlay_style = Some(overlay_style);
            Some(full)
        } else {
            changed
        };
        if let Some(r) = label_rect {
            overlay::composite_labels(&self.rgb, labels, &colors, &overlay_style, r, &mut self.labels_over_rgb);
            overlay::composite_labels(&self.thermal, labels, &colors, &overlay_style, r, &mut self.labels_over_thermal);
            // The compositor touches one extra pixel around the rectangle for outlines.
            let grown = PixelRect {
                x0: r.x0.saturating_sub(1),
                y0: r.y0.saturating_sub(1),
                x1: (r.x1 + 1).min(self.width),
                y1: (r.y1 + 1).min(self.height),
            };
            dirty[2] = Some(grown);
            dirty[3] = Some(grown);
        }
        if self.textures[0].is_none() {
            dirty[0] = Some(full);
        }
        for (i, rect) in dirty.into_iter().enumerate() {
            let Some(rect) = rect else { continue };
            self.upload(ctx, i, rect);
        }
    }

    fn buffer(&self, i: usize) -> &[u8] {
        match i {
            0 => &self.rgb,
            1 => &self.thermal,
            2 => &self.labels_over_rgb,
            3 => &self.labels_over_thermal,
            _ => &self.thermal_over_rgb,
        }
    }

    /// Uploads a rectangle of layer `i`: the whole texture the first time, then only the rectangle.
    fn upload(&mut self, ctx: &egui::Context, i: usize, rect: PixelRect) {
        if rect.is_empty() {
            return;
        }
        let (w, h) = (self.width as usize, self.height as usize);
        if self.textures[i].is_none() || rect == PixelRect::full(self.width, self.height) {
            let image = ColorImage::from_rgba_unmultiplied([w, h], self.buffer(i));
            match &mut self.textures[i] {
                Some(t) => t.set(image, TEXTURE_OPTIONS),
                None => self.textures[i] = Some(ctx.load_texture(format!("layer-{i}"), image, TEXTURE_OPTIONS)),
            }
            return;
        }
        let (rw, rh) = (rect.width() as usize, rect.height() as usize);
        let mut sub = Vec::with_capacity(rw * rh * 4);
        let buffer = self.buffer(i);
        for y in rect.y0 as usize..rect.y1 as usize {
            let start = (y * w + rect.x0 as usize) * 4;
            sub.extend_from_slice(&buffer[start..start + rw * 4]);
        }
        let image = ColorImage::from_rgba_unmultiplied([rw, rh], &sub);
        if let Some(t) = &mut self.textures[i] {
            t.set_partial([rect.x0 as usize, rect.y0 as usize], image, TEXTURE_OPTIONS);
        }
    }

    fn render_thermal(&mut self, data: &FrameData, key: ThermalKey) {
        let style = ThermalStyle { palette: key.palette, ..Default::default() };
        let use_raw = match key.source {
            ThermalSource::Raw16 | ThermalSource::Celsius => data.thermal_raw.is_some() || data.thermal.is_none(),
            ThermalSource::Agc8 => data.thermal.is_none() && data.thermal_raw.is_some(),
        };
        let degrees = (key.source == ThermalSource::Celsius).then_some(()).and(data.celsius.as_ref()).zip(key.celsius);
        if let (Some((table, (lo_c, hi_c))), Some(raw)) = (degrees, &data.thermal_raw) {
            let raw = if key.fill_holes {
                self.filled_thermal16.get_or_insert_with(|| thermal::fill_holes_for_display(raw))
            } else {
                raw
            };
            thermal::render_celsius(raw, table, lo_c, hi_c, &style, &mut self.thermal);
            self.thermal_shown = Some(ThermalSource::Celsius);
        } else if use_raw && let Some(raw) = &data.thermal_raw {
            let raw = if key.fill_holes {
                self.filled_thermal16.get_or_insert_with(|| thermal::fill_holes_for_display(raw))
            } else {
                raw
            };
            let window = key
                .window
                .or_else(|| thermal::percentile_window(raw, 1.0, 99.0))
                .unwrap_or(Window16 { lo: 0, hi: 65535 });
            thermal::render_gray16(raw, window, &style, &mut self.thermal);
            self.thermal_shown = Some(ThermalSource::Raw16);
        } else if let Some(t8) = &data.thermal {
            let t8 = if key.fill_holes {
                self.filled_thermal8.get_or_insert_with(|| thermal::fill_holes_for_display(t8))
            } else {
                t8
            };
            thermal::render_gray8(t8, &style, &mut self.thermal);
            self.thermal_shown = Some(ThermalSource::Agc8);
        } else {
            for px in self.thermal.chunks_exact_mut(4) {
                px.copy_from_slice(&[25, 25, 30, 255]);
            }
            self.thermal_shown = None;
        }
    }

    /// The texture for a pane content, once uploaded.
    pub fn texture(&self, content: PaneContent) -> Option<&TextureHandle> {
        self.textures[slot(content)].as_ref()
    }
}
