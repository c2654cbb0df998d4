//! Cross-modal assist tools: a magic wand that grows a region in one modality (RGB, 8-bit thermal,
//! raw 16-bit thermal, or RGB and thermal stacked) while the result lands on the label, and a brush
//! constraint "only where thermal lies inside [lo, hi]".
//!
//! The wand computes, once per seed, each pixel's minimax path cost: the smallest, over 4-connected
//! paths from the seed, of the largest difference to the seed value along the path. The region for
//! tolerance `t` is then exactly `{cost <= t}` (the seed's connected component of pixels within `t`),
//! so dragging the tolerance only re-thresholds and the preview is instant.

use crate::base::raster::{Labels, Plane};
use crate::dataset::FrameData;
use crate::edit::gesture::Gesture;
use crate::edit::paint::{self, PaintRule, PixelRect};

/// Which image the wand compares.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum WandSource {
    /// Colour: largest channel difference, 0..=255.
    #[default]
    Rgb,
    /// 8-bit thermal difference, 0..=255.
    Thermal8,
    /// Raw 16-bit thermal difference in counts.
    Thermal16,
    /// Colour and 8-bit thermal: the larger of the two differences, 0..=255.
    RgbThermal,
    /// Temperature difference in tenths of a degree (radiometric camera files), 0..=1000.
    Celsius,
}

impl WandSource {
    /// Every choice, for menus.
    pub const ALL: [WandSource; 5] =
        [WandSource::Rgb, WandSource::Thermal8, WandSource::Thermal16, WandSource::RgbThermal, WandSource::Celsius];

    /// Name for menus.
    pub fn label(self) -> &'static str {
        match self {
            WandSource::Rgb => "RGB",
            WandSource::Thermal8 => "thermal 8-bit",
            WandSource::Thermal16 => "thermal raw 16-bit",
            WandSource::RgbThermal => "RGB + thermal",
            WandSource::Celsius => "thermal °C",
        }
    }

    /// Largest meaningful tolerance.
    pub fn max_tolerance(self) -> u16 {
        match self {
            WandSource::Thermal16 => u16::MAX - 1,
            WandSource::Celsius => 1000,
            _ => 255,
        }
    }

    /// What one step of tolerance is.
    pub fn tolerance_unit(self) -> &'static str {
        match self {
            WandSource::Thermal16 => "counts",
            WandSource::Celsius => "0.1 °C",
            _ => "levels",
        }
    }
}

/// Why an assist tool cannot run on this frame.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum AssistError {
    /// The frame lacks the image the tool reads.
    #[error("this frame has no {0} image")]
    Missing(&'static str),
    /// The seed is outside the frame or on a thermal hole.
    #[error("the seed ({0}, {1}) is outside the frame or on a thermal hole")]
    BadSeed(u32, u32),
}

/// Cost value for pixels the wand can never reach (thermal holes).
pub const UNREACHABLE: u16 = u16::MAX;

/// Minimax path costs from one seed.
#[derive(Clone, Debug, PartialEq)]
pub struct WandCosts {
    /// The seed pixel.
    pub seed: (u32, u32),
    /// What was compared.
    pub source: WandSource,
    /// Cost per pixel ([`UNREACHABLE`] for holes).
    pub cost: Plane<u16>,
}

fn differences(frame: &FrameData, source: WandSource, seed: usize) -> Result<Vec<u16>, AssistError> {
    let rgb_diff = |frame: &FrameData| -> Result<Vec<u16>, AssistError> {
        let rgb = frame.rgb.as_ref().ok_or(AssistError::Missing("RGB"))?;
        let s = rgb.pixels()[seed];
        Ok(rgb
            .pixels()
            .iter()
            .map(|p| (0..3).map(|c| (p[c] as i16 - s[c] as i16).unsigned_abs()).max().unwrap_or(0))
            .collect())
    };
    let t8_diff = |frame: &FrameData| -> Result<Vec<u16>, AssistError> {
        let t = frame.thermal.as_ref().ok_or(AssistError::Missing("8-bit thermal"))?;
        let s = t.pixels()[seed];
        Ok(t.pixels()
            .iter()
            .map(|&v| if v == 0 { UNREACHABLE } else { (v as i16 - s as i16).unsigned_abs() })
            .collect())
    };
    match source {
        WandSource::Rgb => rgb_diff(frame),
        WandSource::Thermal8 => t8_diff(frame),
        WandSource::Thermal16 => {
            let t = frame.thermal_raw.as_ref().ok_or(AssistError::Missing("raw 16-bit thermal"))?;
            let s = t.pixels()[seed];
            Ok(t.pixels()
                .iter()
                .map(|&v| if v == 0 { UNREACHABLE } else { (v as i32 - s as i32).unsigned_abs().min(65534) as u16 })
                .collect())
        }
        WandSource::RgbThermal => {
            let (a, b) = (rgb_diff(frame)?, t8_diff(frame)?);
            Ok(a.into_iter().zip(b).map(|(a, b)| a.max(b)).collect())
        }
        WandSource::Celsius => {
            let t = frame.thermal_raw.as_ref().ok_or(AssistError::Missing("raw 16-bit thermal"))?;
            let table = frame.celsius.as_ref().ok_or(AssistError::Missing("radiometric (°C)"))?;
            let s = table.get(t.pixels()[seed]);
            Ok(t.pixels()
                .iter()
                .map(|&v| {
                    let c = table.get(v);
                    if v == 0 || !c.is_finite() || !s.is_finite() {
                        UNREACHABLE
                    } else {
                        ((c - s).abs() * 10.0).round().min(1000.0) as u16
                    }
                })
                .collect())
        }
    }
}

impl WandCosts {
    /// Computes the costs of every pixel from `seed` (a bucket-queue priority flood, linear time).
    pub fn compute(frame: &FrameData, source: WandSource, seed: (u32, u32)) -> Result<Self, AssistError> {
        let (w, h) = (frame.width, frame.height);
        if seed.0 >= w || seed.1 >= h {
            return Err(AssistError::BadSeed(seed.0, seed.1));
        }
        let s = (seed.1 * w + seed.0) as usize;
        let d = differences(frame, source, s)?;
        if d[s] == UNREACHABLE {
            return Err(AssistError::BadSeed(seed.0, seed.1));
        }
        let levels = source.max_tolerance() as usize + 1;
        let mut cost = vec![UNREACHABLE; d.len()];
        let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); levels];
        buckets[0].push(s as u32);
        let (wu, hu) = (w as usize, h as usize);
        for level in 0..levels {
            while let Some(p) = buckets[level].pop() {
                let p = p as usize;
                if cost[p] != UNREACHABLE {
                    continue;
                }
                cost[p] = level as u16;
                let (x, y) = (p % wu, p / wu);
                let mut visit = |q: usize| {
                    if cost[q] == UNREACHABLE && d[q] != UNREACHABLE {
                        buckets[level.max(d[q] as usize).min(levels - 1)].push(q as u32);
                    }
                };
                if x > 0 {
                    visit(p - 1);
                }
                if x + 1 < wu {
                    visit(p + 1);
                }
                if y > 0 {
                    visit(p - wu);
                }
                if y + 1 < hu {
                    visit(p + wu);
                }
            }
        }
        let cost = Plane::from_pixels(w, h, cost).ok_or(AssistError::BadSeed(seed.0, seed.1))?;
        Ok(Self { seed, source, cost })
    }

    /// Pixels in the region at `tolerance`.
    pub fn region(&self, tolerance: u16) -> Vec<bool> {
        self.cost.pixels().iter().map(|&c| c <= tolerance && c != UNREACHABLE).collect()
    }

    /// Number of pixels in the region at `tolerance`.
    pub fn area(&self, tolerance: u16) -> usize {
        self.cost.pixels().iter().filter(|&&c| c <= tolerance && c != UNREACHABLE).count()
    }

    /// Writes `class` over the region at `tolerance`, honouring `rule`. Returns the changed area.
    pub fn commit(
        &self,
        labels: &mut Labels,
        gesture: &mut Gesture,
        tolerance: u16,
        class: u8,
        rule: &PaintRule,
    ) -> Option<PixelRect> {
        if labels.size() != self.cost.size() {
            return None;
        }
        let (w, h) = labels.size();
        let cost = self.cost.pixels();
        paint::paint_pixels(labels, gesture, PixelRect::full(w, h), rule, |i| {
            (cost[i] <= tolerance && cost[i] != UNREACHABLE).then_some(class)
        })
    }
}

/// True where `thermal` lies inside `[lo, hi]` (holes, value 0, never do), for
/// [`PaintRule::mask`].
pub fn thermal_range_mask<T: Copy + Into<u32>>(thermal: &Plane<T>, lo: u32, hi: u32) -> Vec<bool> {
    thermal
        .pixels()
        .iter()
        .map(|&v| {
            let v: u32 = v.into();
            v != 0 && v >= lo && v <= hi
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame_t8(w: u32, h: u32, t: &[u8]) -> FrameData {
        FrameData {
            celsius: None,
            rgb: Some(Plane::from_pixels(w, h, t.iter().map(|&v| [v, v, 0]).collect()).unwrap()),
            thermal: Some(Plane::from_pixels(w, h, t.to_vec()).unwrap()),
            thermal_raw: Some(Plane::from_pixels(w, h, t.iter().map(|&v| v as u16 * 100).collect()).unwrap()),
            depth: None,
            labels: Plane::filled(w, h, 0),
            width: w,
            height: h,
        }
    }

    #[test]
    fn costs_are_minimax_over_paths() {
        // Seed at the left; a wall of 90 separates the right column, reachable around the bottom via 40.
        #[rustfmt::skip]
        let t = [
            50, 52, 90, 50,
            51, 55, 90, 51,
            50, 40, 40, 50,
        ];
        let f = frame_t8(4, 3, &t);
        let c = WandCosts::compute(&f, WandSource::Thermal8, (0, 0)).unwrap();
        #[rustfmt::skip]
        let want = [
            0, 2, 40, 10,
            1, 5, 40, 10,
            1, 10, 10, 10,
        ];
        assert_eq!(c.cost.pixels(), &want);
        assert_eq!(c.area(5), 5);
        assert_eq!(c.area(10), 10);
        assert_eq!(c.area(40), 12);
    }

    #[test]
    fn the_celsius_wand_compares_tenths_of_a_degree() {
        let camera = crate::thermal::synth::ax8_like_camera();
        let model = crate::thermal::TemperatureModel::new(&camera, &camera.object()).unwrap();
        let raw: Vec<u16> = vec![18000, 18010, 18200, 0];
        let mut f = frame_t8(4, 1, &[1, 1, 1, 1]);
        f.thermal_raw = Some(Plane::from_pixels(4, 1, raw.clone()).unwrap());
        let table = model.table(17000, 19000);
        let tenths = |a: u16, b: u16| ((table.get(a) - table.get(b)).abs() * 10.0).round() as u16;
        f.celsius = Some(std::sync::Arc::new(table.clone()));
        let c = WandCosts::compute(&f, WandSource::Celsius, (0, 0)).unwrap();
        assert_eq!(c.cost.pixels()[..3], [0, tenths(18010, 18000), tenths(18200, 18000).max(tenths(18010, 18000))]);
        assert_eq!(c.cost.pixels()[3], UNREACHABLE, "holes are never reached");
        f.celsius = None;
        assert_eq!(
            WandCosts::compute(&f, WandSource::Celsius, (0, 0)).unwrap_err(),
            AssistError::Missing("radiometric (°C)")
        );
    }

    #[test]
    fn the_region_follows_the_chosen_modality() {
        // Thermal has a warm 2x2 blob that RGB cannot see (RGB is flat where thermal is warm).
        let (w, h) = (6u32, 4u32);
        let t: Vec<u8> =
            (0..w * h).map(|i| if (1..3).contains(&(i % w)) && (1..3).contains(&(i / w)) { 200 } else { 30 }).collect();
        let mut f = frame_t8(w, h, &t);
        f.rgb = Some(Plane::filled(w, h, [90, 90, 90]));
        let thermal = WandCosts::compute(&f, WandSource::Thermal8, (1, 1)).unwrap();
        assert_eq!(thermal.area(20), 4);
        let rgb = WandCosts::compute(&f, WandSource::Rgb, (1, 1)).unwrap();
        assert_eq!(rgb.area(20), 24);
        let raw = WandCosts::compute(&f, WandSource::Thermal16, (1, 1)).unwrap();
        assert_eq!(raw.area(1000), 4);
        assert_eq!(raw.area(17_000), 24);
        let both = WandCosts::compute(&f, WandSource::RgbThermal, (1, 1)).unwrap();
        assert_eq!(both.area(20), 4);
    }

    #[test]
    fn commit_honours_the_rule_and_holes_block_the_wand() {
        #[rustfmt::skip]
        let t = [
            100, 100, 0, 100,
            100, 100, 0, 100,
        ];
        let f = frame_t8(4, 2, &t);
        let c = WandCosts::compute(&f, WandSource::Thermal8, (0, 0)).unwrap();
        assert_eq!(c.area(255), 4, "the hole column cuts the right column off");
        let mut labels = Plane::from_pixels(4, 2, vec![0, 3, 0, 0, 0, 0, 0, 0]).unwrap();
        let mut g = Gesture::new(&labels);
        let rule = PaintRule { mode: crate::edit::paint::PaintMode::Preserve, ..PaintRule::default() };
        c.commit(&mut labels, &mut g, 10, 2, &rule);
        assert_eq!(labels.pixels(), &[2, 3, 0, 0, 2, 2, 0, 0]);
        assert!(g.finish(&labels).is_some());
        assert_eq!(WandCosts::compute(&f, WandSource::Thermal8, (2, 0)), Err(AssistError::BadSeed(2, 0)));
        assert_eq!(WandCosts::compute(&f, WandSource::Thermal8, (9, 0)), Err(AssistError::BadSeed(9, 0)));
        let mut no_raw = f.clone();
        no_raw.thermal_raw = None;
        assert_eq!(
            WandCosts::compute(&no_raw, WandSource::Thermal16, (0, 0)),
            Err(AssistError::Missing("raw 16-bit thermal"))
        );
    }

    #[test]
    fn the_thermal_range_mask_limits_the_brush() {
        let t = Plane::from_pixels(5, 1, vec![0u16, 100, 200, 300, 400]).unwrap();
        let mask = thermal_range_mask(&t, 150, 300);
        assert_eq!(mask, vec![false, false, true, true, false]);
        let rule = PaintRule { mask: Some(std::sync::Arc::new(mask)), ..PaintRule::default() };
        let mut labels = Plane::filled(5, 1, 0u8);
        let mut g = Gesture::new(&labels);
        // A dab covering the whole row paints only where thermal is inside the range.
        crate::edit::paint::brush_dab(&mut labels, &mut g, (2.5, 0.5), 10.0, 4, &rule);
        assert_eq!(labels.pixels(), &[0, 0, 4, 4, 0]);
        // Fill and polygon obey the same mask.
        let mut labels = Plane::filled(5, 1, 0u8);
        crate::edit::paint::flood_fill(&mut labels, &mut g, (0, 0), 1, &rule);
        assert_eq!(labels.pixels(), &[0, 0, 1, 1, 0]);
        let mut labels = Plane::filled(5, 1, 0u8);
        crate::edit::paint::polygon_fill(
            &mut labels,
            &mut g,
            &[(0.0, 0.0), (5.0, 0.0), (5.0, 1.0), (0.0, 1.0)],
            3,
            &rule,
        );
        assert_eq!(labels.pixels(), &[0, 0, 3, 3, 0]);
    }
}
