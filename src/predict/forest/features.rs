//! Multi-scale filter features per pixel, from RGB and thermal, as ilastik computes them: Gaussian
//! smoothing, gradient magnitude, Laplacian of Gaussian and difference of Gaussians (optionally
//! Hessian and structure-tensor eigenvalues) at several scales. Separable filters run row-parallel;
//! scales are computed as a cascade (each blur starts from the previous scale), which keeps the
//! kernels short.
//!
//! Features are quantised to 256 levels per feature with a [`Quantizer`] fitted on the training
//! frame, and stored pixel-major ([`FeatureStack`]), which is what the histogram forest reads.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

#[cfg(test)]
use crate::base::filter::mirror;
pub use crate::base::filter::{gaussian_blur, gaussian_kernel};
use crate::base::raster::Plane;
use crate::dataset::FrameData;

/// Which images the features come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Modalities {
    /// Colour only.
    Rgb,
    /// Thermal only.
    Thermal,
    /// Colour and thermal.
    #[default]
    Both,
}

impl Modalities {
    /// Every choice, for menus.
    pub const ALL: [Modalities; 3] = [Modalities::Both, Modalities::Rgb, Modalities::Thermal];

    /// Name for menus and the CLI.
    pub fn name(self) -> &'static str {
        match self {
            Modalities::Rgb => "rgb",
            Modalities::Thermal => "thermal",
            Modalities::Both => "both",
        }
    }

    /// Parses a CLI value.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == s)
    }
}

/// Which thermal image feeds the thermal channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ThermalInput {
    /// The camera's 8-bit AGC image, divided by 255.
    #[default]
    Agc8,
    /// Raw 16-bit counts, stretched per frame between the 1st and 99th percentile.
    Raw16,
    /// Temperatures of radiometric camera files, °C / 100: one scale for every frame, so a
    /// survivor at 34 °C has the same value in each.
    Celsius,
}

/// What features to compute.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FeatureConfig {
    /// Source images.
    pub modalities: Modalities,
    /// Thermal source.
    pub thermal: ThermalInput,
    /// Gaussian scales in pixels, ascending.
    pub scales: Vec<f32>,
    /// Add the two Hessian eigenvalues per scale.
    #[serde(default)]
    pub hessian: bool,
    /// Add the two structure-tensor eigenvalues per scale (integration scale = 2 sigma).
    #[serde(default)]
    pub structure_tensor: bool,
    /// With RGB and thermal, move the thermal image onto the RGB one by the frame's registration
    /// error before the features are computed ([`thermal_shift`]). Labels and scribbles are drawn on
    /// RGB; a thermal image a few pixels off teaches the forest the thermal of the wrong place
    /// along every object's edge. Model files written before it existed read `false`.
    #[serde(default)]
    pub align_thermal: bool,
}

/// ilastik's default scale set.
pub const DEFAULT_SCALES: [f32; 6] = [0.7, 1.0, 1.6, 3.5, 5.0, 10.0];

impl Default for FeatureConfig {
    fn default() -> Self {
        Self {
            modalities: Modalities::Both,
            thermal: ThermalInput::Agc8,
            scales: DEFAULT_SCALES.to_vec(),
            hessian: false,
            structure_tensor: false,
            align_thermal: true,
        }
    }
}

/// Why features could not be computed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FeatureError {
    /// The frame lacks an image the configuration needs.
    #[error("the frame has no {0} image (choose features that do not need it)")]
    MissingModality(&'static str),
    /// A configuration that cannot work.
    #[error("invalid feature configuration: {0}")]
    Invalid(String),
    /// The quantizer was fitted for a different feature set.
    #[error("the model expects {expected} features, this configuration gives {actual}")]
    FeatureCount {
        /// Features in the quantizer.
        expected: usize,
        /// Features computed.
        actual: usize,
    },
    /// The job was cancelled.
    #[error("cancelled")]
    Cancelled,
}

impl FeatureConfig {
    /// Names of the input channels used.
    pub fn channel_names(&self) -> Vec<&'static str> {
        match self.modalities {
            Modalities::Rgb => vec!["R", "G", "B"],
            Modalities::Thermal => vec!["T"],
            Modalities::Both => vec!["R", "G", "B", "T"],
        }
    }

    /// Features per channel and scale.
    fn per_scale(&self) -> usize {
        4 + 2 * self.hessian as usize + 2 * self.structure_tensor as usize
    }

    /// Total number of features per pixel.
    pub fn feature_count(&self) -> usize {
        self.channel_names().len() * self.scales.len() * self.per_scale()
    }

    /// Human-readable name of every feature, in stack order.
    pub fn feature_names(&self) -> Vec<String> {
        let mut names = Vec::new();
        for c in self.channel_names() {
            for s in &self.scales {
                for kind in ["smooth", "gradient", "LoG", "DoG"] {
                    names.push(format!("{c} {kind} {s}"));
                }
                if self.hessian {
                    names.push(format!("{c} Hessian-max {s}"));
                    names.push(format!("{c} Hessian-min {s}"));
                }
                if self.structure_tensor {
                    names.push(format!("{c} structure-max {s}"));
                    names.push(format!("{c} structure-min {s}"));
                }
            }
        }
        names
    }

    /// Checks the scales.
    pub fn validate(&self) -> Result<(), FeatureError> {
        if self.scales.is_empty() {
            return Err(FeatureError::Invalid("no scales".into()));
        }
        if self.scales.iter().any(|s| !(0.3..=64.0).contains(s)) {
            return Err(FeatureError::Invalid(format!("scales must lie in 0.3..=64 px, got {:?}", self.scales)));
        }
        if self.scales.windows(2).any(|w| w[1] <= w[0]) {
            return Err(FeatureError::Invalid(format!("scales must ascend, got {:?}", self.scales)));
        }
        if self.feature_count() > u16::MAX as usize {
            return Err(FeatureError::Invalid("too many features".into()));
        }
        Ok(())
    }
}

/// Linear map of each feature's range onto 0..=255.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quantizer {
    /// Value mapped to 0, per feature.
    pub lo: Vec<f32>,
    /// Value mapped to 255, per feature.
    pub hi: Vec<f32>,
}

impl Quantizer {
    /// Number of features.
    pub fn len(&self) -> usize {
        self.lo.len()
    }

    /// True when there are no features.
    pub fn is_empty(&self) -> bool {
        self.lo.is_empty()
    }
}

/// Quantised features of one frame, pixel-major: `data[pixel * features + feature]`.
#[derive(Clone, Debug)]
pub struct FeatureStack {
    width: u32,
    height: u32,
    features: usize,
    data: Vec<u8>,
}

impl FeatureStack {
    /// Frame width.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Frame height.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Features per pixel.
    pub fn features(&self) -> usize {
        self.features
    }

    /// The features of pixel `index` (row-major pixel index).
    #[inline]
    pub fn pixel(&self, index: usize) -> &[u8] {
        &self.data[index * self.features..(index + 1) * self.features]
    }

    /// All features, pixel-major.
    pub fn data(&self) -> &[u8] {
        &self.data
    }

    /// Builds a stack from raw pixel-major data (tests, toy problems).
    pub fn from_data(width: u32, height: u32, features: usize, data: Vec<u8>) -> Option<Self> {
        (data.len() == width as usize * height as usize * features).then_some(Self { width, height, features, data })
    }
}

/// A whole-pixel move `(dx, dy)` of an image.
pub type PixelShift = (i32, i32);

/// A registration error is corrected only when moving the thermal raises the edge correlation
/// with RGB by this much (below it the peak is within the noise of the estimate).
const ALIGN_GAIN: f32 = 0.02;

/// The whole-pixel shift that moves `thermal` (a thermal channel in `[0, 1]`, the frame's size)
/// onto `rgb`: the peak of the edge correlation ([`crate::align::score::alignment_score`], up to
/// 20 px each way), `None` when there is no clear peak or it is not worth moving (less than 2 px,
/// or less than [`ALIGN_GAIN`] better than as registered).
pub fn thermal_shift(rgb: &crate::base::raster::Rgb8, thermal: &Plane<f32>) -> Option<(i32, i32)> {
    // 1..=255: the score reads 0 as a hole, and holes were filled before.
    let px = thermal.pixels().iter().map(|&v| (v * 255.0).round().clamp(1.0, 255.0) as u8).collect();
    let gray = Plane::from_pixels(thermal.width(), thermal.height(), px)?;
    let score = crate::align::score::alignment_score(rgb, &gray).ok()?;
    let shift = score.shift_rounded();
    // A pixel either way is within the estimate's noise and below what the feature scales notice.
    let worth_moving = shift.0.abs().max(shift.1.abs()) >= 2;
    (score.clear_peak && score.best >= score.at_zero + ALIGN_GAIN && worth_moving).then_some(shift)
}

/// `plane` moved by `(dx, dy)` pixels, repeating its border where it moved away from it.
pub fn shifted(plane: &Plane<f32>, (dx, dy): (i32, i32)) -> Plane<f32> {
    let (w, h) = (plane.width() as i32, plane.height() as i32);
    let src = plane.pixels();
    let mut out = vec![0f32; src.len()];
    out.par_chunks_mut(w.max(1) as usize).enumerate().for_each(|(y, row)| {
        let sy = (y as i32 - dy).clamp(0, h - 1) as usize;
        for (x, v) in row.iter_mut().enumerate() {
            let sx = (x as i32 - dx).clamp(0, w - 1) as usize;
            *v = src[sy * w as usize + sx];
        }
    });
    Plane::from_pixels(plane.width(), plane.height(), out).unwrap_or_else(|| plane.clone())
}

/// The input channels in `[0, 1]`, in [`FeatureConfig::channel_names`] order. Thermal holes (0) are
/// filled from their neighbours first so that a hole does not read as the coldest object.
pub fn input_channels(frame: &FrameData, config: &FeatureConfig) -> Result<Vec<Plane<f32>>, FeatureError> {
    Ok(input_channels_aligned(frame, config)?.0)
}

/// [`input_channels`] and the shift applied to thermal ([`FeatureConfig::align_thermal`]), if any.
pub fn input_channels_aligned(
    frame: &FrameData,
    config: &FeatureConfig,
) -> Result<(Vec<Plane<f32>>, Option<PixelShift>), FeatureError> {
    let (w, h) = (frame.width, frame.height);
    let mut out = Vec::new();
    if config.modalities != Modalities::Thermal {
        let rgb = frame.rgb.as_ref().ok_or(FeatureError::MissingModality("RGB"))?;
        for c in 0..3 {
            let px = rgb.pixels().iter().map(|p| p[c] as f32 / 255.0).collect();
            out.push(Plane::from_pixels(w, h, px).ok_or(FeatureError::Invalid("RGB size".into()))?);
        }
    }
    if config.modalities != Modalities::Rgb {
        let thermal = match config.thermal {
            ThermalInput::Agc8 => {
                let t = frame.thermal.as_ref().ok_or(FeatureError::MissingModality("8-bit thermal"))?;
                let t =
                    if t.pixels().contains(&0) { crate::render::thermal::fill_holes_for_display(t) } else { t.clone() };
                t.pixels().iter().map(|&v| v as f32 / 255.0).collect()
            }
            ThermalInput::Raw16 => {
                let t = frame.thermal_raw.as_ref().ok_or(FeatureError::MissingModality("raw 16-bit thermal"))?;
                let window = crate::render::thermal::percentile_window(t, 1.0, 99.0)
                    .ok_or(FeatureError::MissingModality("raw 16-bit thermal (every pixel is a hole)"))?;
                let t =
                    if t.pixels().contains(&0) { crate::render::thermal::fill_holes_for_display(t) } else { t.clone() };
                let (lo, span) = (window.lo as f32, window.width());
                t.pixels().iter().map(|&v| ((v as f32 - lo) / span).clamp(-0.5, 1.5)).collect()
            }
            ThermalInput::Celsius => {
                let t = frame.thermal_raw.as_ref().ok_or(FeatureError::MissingModality("raw 16-bit thermal"))?;
                let table = frame.celsius.as_ref().ok_or(FeatureError::MissingModality("radiometric (°C) thermal"))?;
                let t =
                    if t.pixels().contains(&0) { crate::render::thermal::fill_holes_for_display(t) } else { t.clone() };
                // Counts below the camera's range (no temperature) read as 0 °C.
                t.pixels()
                    .iter()
                    .map(|&v| {
                        let c = table.get(v);
                        if c.is_finite() { c / 100.0 } else { 0.0 }
                    })
                    .collect()
            }
        };
        let thermal = Plane::from_pixels(w, h, thermal).ok_or(FeatureError::Invalid("thermal size".into()))?;
        let shift = match (&frame.rgb, config.modalities, config.align_thermal) {
            (Some(rgb), Modalities::Both, true) => thermal_shift(rgb, &thermal),
            _ => None,
        };
        out.push(match shift {
            Some(s) => shifted(&thermal, s),
            None => thermal,
        });
        return Ok((out, shift));
    }
    Ok((out, None))
}

/// Derivatives of a smoothed image at one pixel by central differences (clamped at the borders).
struct Derivatives {
    gx: f32,
    gy: f32,
    gxx: f32,
    gyy: f32,
    gxy: f32,
}

#[inline]
fn derivatives(g: &[f32], w: usize, h: usize, x: usize, y: usize) -> Derivatives {
    let at = |x: usize, y: usize| g[y * w + x];
    let (xl, xr) = (x.saturating_sub(1), (x + 1).min(w - 1));
    let (yu, yd) = (y.saturating_sub(1), (y + 1).min(h - 1));
    let c = at(x, y);
    let (l, r, u, d) = (at(xl, y), at(xr, y), at(x, yu), at(x, yd));
    Derivatives {
        gx: (r - l) * 0.5,
        gy: (d - u) * 0.5,
        gxx: r - 2.0 * c + l,
        gyy: d - 2.0 * c + u,
        gxy: (at(xr, yd) - at(xl, yd) - at(xr, yu) + at(xl, yu)) * 0.25,
    }
}

/// Eigenvalues (larger first) of the symmetric 2x2 matrix `[[a, b], [b, c]]`.
#[inline]
pub fn eigen2(a: f32, b: f32, c: f32) -> (f32, f32) {
    let mean = 0.5 * (a + c);
    let d = (0.25 * (a - c) * (a - c) + b * b).sqrt();
    (mean + d, mean - d)
}

/// The unquantised feature planes of one channel, in stack order.
pub fn channel_features(channel: &Plane<f32>, config: &FeatureConfig) -> Vec<Plane<f32>> {
    let (w, h) = (channel.width() as usize, channel.height() as usize);
    let mut out = Vec::with_capacity(config.scales.len() * config.per_scale());
    let mut previous = channel.clone();
    let mut previous_sigma = 0f32;
    for &sigma in &config.scales {
        let step = (sigma * sigma - previous_sigma * previous_sigma).max(0.01).sqrt();
        let g = gaussian_blur(&previous, step);
        let gp = g.pixels();
        let mut grad = vec![0f32; w * h];
        let mut log = vec![0f32; w * h];
        let mut hess = if config.hessian { vec![[0f32; 2]; w * h] } else { Vec::new() };
        let mut tensor = if config.structure_tensor { vec![[0f32; 3]; w * h] } else { Vec::new() };
        grad.par_chunks_mut(w).zip(log.par_chunks_mut(w)).enumerate().for_each(|(y, (grow, lrow))| {
            for x in 0..w {
                let d = derivatives(gp, w, h, x, y);
                grow[x] = (d.gx * d.gx + d.gy * d.gy).sqrt();
                lrow[x] = d.gxx + d.gyy;
            }
        });
        if config.hessian {
            hess.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
                for (x, v) in row.iter_mut().enumerate() {
                    let d = derivatives(gp, w, h, x, y);
                    let (a, b) = eigen2(d.gxx, d.gxy, d.gyy);
                    *v = [a, b];
                }
            });
        }
        if config.structure_tensor {
            tensor.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
                for (x, v) in row.iter_mut().enumerate() {
                    let d = derivatives(gp, w, h, x, y);
                    *v = [d.gx * d.gx, d.gx * d.gy, d.gy * d.gy];
                }
            });
        }
        let dog: Vec<f32> = gp.par_iter().zip(previous.pixels().par_iter()).map(|(a, b)| a - b).collect();
        let plane = |v: Vec<f32>| Plane::from_pixels(w as u32, h as u32, v).unwrap_or_else(|| Plane::filled(1, 1, 0.0));
        out.push(g.clone());
        out.push(plane(grad));
        out.push(plane(log));
        out.push(plane(dog));
        if config.hessian {
            out.push(plane(hess.iter().map(|v| v[0]).collect()));
            out.push(plane(hess.iter().map(|v| v[1]).collect()));
        }
        if config.structure_tensor {
            let blur = |i: usize| gaussian_blur(&plane(tensor.iter().map(|v| v[i]).collect()), 2.0 * sigma);
            let (sxx, sxy, syy) = (blur(0), blur(1), blur(2));
            let eig: Vec<(f32, f32)> =
                (0..w * h).into_par_iter().map(|i| eigen2(sxx.pixels()[i], sxy.pixels()[i], syy.pixels()[i])).collect();
            out.push(plane(eig.iter().map(|e| e.0).collect()));
            out.push(plane(eig.iter().map(|e| e.1).collect()));
        }
        previous = g;
        previous_sigma = sigma;
    }
    out
}

/// The 0.1 % and 99.9 % quantiles of a sample of the plane (robust range for quantisation).
fn fit_range(plane: &Plane<f32>) -> (f32, f32) {
    let px = plane.pixels();
    let step = (px.len() / 20_000).max(1);
    let mut sample: Vec<f32> = px.iter().step_by(step).copied().filter(|v| v.is_finite()).collect();
    if sample.is_empty() {
        return (0.0, 1.0);
    }
    let n = sample.len();
    let (lo_i, hi_i) = (n / 1000, n - 1 - n / 1000);
    let lo = *sample.select_nth_unstable_by(lo_i, f32::total_cmp).1;
    let hi = *sample.select_nth_unstable_by(hi_i, f32::total_cmp).1;
    (lo, if hi - lo > 1e-6 { hi } else { lo + 1e-6 })
}

/// Computes and quantises every feature of `frame`. With `quantizer` = `None` a new one is fitted
/// on this frame (the training frame); otherwise the given one is used, so features mean the same
/// on every frame a model sees.
pub fn compute(
    frame: &FrameData,
    config: &FeatureConfig,
    quantizer: Option<&Quantizer>,
    cancel: &crate::base::jobs::Cancel,
) -> Result<(FeatureStack, Quantizer), FeatureError> {
    let (stack, quantizer, _) = compute_aligned(frame, config, quantizer, cancel)?;
    Ok((stack, quantizer))
}

/// [`compute`], also returning the shift that moved thermal onto RGB
/// ([`FeatureConfig::align_thermal`]), if one did.
pub fn compute_aligned(
    frame: &FrameData,
    config: &FeatureConfig,
    quantizer: Option<&Quantizer>,
    cancel: &crate::base::jobs::Cancel,
) -> Result<(FeatureStack, Quantizer, Option<PixelShift>), FeatureError> {
    config.validate()?;
    let (channels, shift) = input_channels_aligned(frame, config)?;
    let (stack, quantizer) = compute_from_channels(&channels, config, quantizer, cancel)?;
    Ok((stack, quantizer, shift))
}

/// [`compute`] on channels already in `[0, 1]`.
pub fn compute_from_channels(
    channels: &[Plane<f32>],
    config: &FeatureConfig,
    quantizer: Option<&Quantizer>,
    cancel: &crate::base::jobs::Cancel,
) -> Result<(FeatureStack, Quantizer), FeatureError> {
    let total = config.feature_count();
    if let Some(q) = quantizer
        && q.len() != total
    {
        return Err(FeatureError::FeatureCount { expected: q.len(), actual: total });
    }
    let Some(first) = channels.first() else { return Err(FeatureError::Invalid("no input channel".into())) };
    let (w, h) = first.size();
    let n = w as usize * h as usize;
    let mut fitted = Quantizer { lo: Vec::with_capacity(total), hi: Vec::with_capacity(total) };
    // Quantise each plane feature-major first (sequential writes), then transpose once to
    // pixel-major by rows; writing pixel-major directly would stream the whole stack per feature.
    let mut columns: Vec<Vec<u8>> = Vec::with_capacity(total);
    for channel in channels {
        if cancel.is_cancelled() {
            return Err(FeatureError::Cancelled);
        }
        for plane in channel_features(channel, config) {
            let f = columns.len();
            let (lo, hi) = match quantizer {
                Some(q) => (q.lo[f], q.hi[f]),
                None => fit_range(&plane),
            };
            fitted.lo.push(lo);
            fitted.hi.push(hi);
            let scale = 255.0 / (hi - lo);
            columns
                .push(plane.pixels().par_iter().map(|&v| ((v - lo) * scale + 0.5).clamp(0.0, 255.0) as u8).collect());
        }
    }
    if columns.len() != total {
        return Err(FeatureError::FeatureCount { expected: total, actual: columns.len() });
    }
    let width = w as usize;
    let mut data = vec![0u8; n * total];
    data.par_chunks_mut(total * width).enumerate().for_each(|(y, out)| {
        for (f, column) in columns.iter().enumerate() {
            let row = &column[y * width..(y + 1) * width];
            for (x, &v) in row.iter().enumerate() {
                out[x * total + f] = v;
            }
        }
    });
    Ok((FeatureStack { width: w, height: h, features: total, data }, fitted))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane(w: u32, h: u32, v: &[f32]) -> Plane<f32> {
        Plane::from_pixels(w, h, v.to_vec()).unwrap()
    }

    #[test]
    fn misregistered_thermal_is_moved_onto_rgb() {
        // Rectangles in RGB; the thermal shows them 6 px right and 4 px down.
        let (w, h) = (320u32, 240u32);
        let inside = |x: i64, y: i64| {
            ((40..100).contains(&x) && (50..130).contains(&y))
                || ((180..260).contains(&x) && (100..200).contains(&y))
                || ((130..150).contains(&x) && (20..60).contains(&y))
        };
        let rgb: Vec<[u8; 3]> = (0..w * h)
            .map(|i| if inside((i % w) as i64, (i / w) as i64) { [220, 200, 180] } else { [30, 40, 50] })
            .collect();
        let rgb = Plane::from_pixels(w, h, rgb).unwrap();
        let thermal: Vec<f32> =
            (0..w * h).map(|i| if inside((i % w) as i64 - 6, (i / w) as i64 - 4) { 0.8 } else { 0.2 }).collect();
        let thermal = Plane::from_pixels(w, h, thermal).unwrap();
        let shift = thermal_shift(&rgb, &thermal).expect("a clear registration error");
        assert_eq!(shift, (-6, -4));
        let moved = shifted(&thermal, shift);
        assert_eq!(moved.pixels()[(60 * w + 45) as usize], 0.8, "inside the first rectangle after the move");
        assert_eq!(moved.pixels()[(50 * w + 100) as usize], 0.2, "just right of it");
        // Aligned thermal stays where it is.
        assert_eq!(thermal_shift(&rgb, &moved), None);
        // The frame-level switch: off, and with RGB only, nothing moves.
        let frame = FrameData {
            celsius: None,
            rgb: Some(rgb),
            thermal: Some(
                Plane::from_pixels(w, h, thermal.pixels().iter().map(|&v| (v * 255.0) as u8).collect()).unwrap(),
            ),
            thermal_raw: None,
            depth: None,
            labels: Plane::filled(w, h, 0),
            width: w,
            height: h,
        };
        assert_eq!(input_channels_aligned(&frame, &FeatureConfig::default()).unwrap().1, Some((-6, -4)));
        let off = FeatureConfig { align_thermal: false, ..FeatureConfig::default() };
        assert_eq!(input_channels_aligned(&frame, &off).unwrap().1, None);
    }

    #[test]
    fn kernel_is_normalised_and_symmetric() {
        let k = gaussian_kernel(1.0);
        assert_eq!(k.len(), 7);
        assert!((k.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        for i in 0..3 {
            assert!((k[i] - k[6 - i]).abs() < 1e-7);
        }
        // exp(-1/2) relative to the centre.
        assert!((k[2] / k[3] - (-0.5f32).exp()).abs() < 1e-6);
    }

    #[test]
    fn mirror_reflects_without_repeating_the_edge() {
        let n = 4;
        let got: Vec<usize> = (-3..7).map(|i| mirror(i, n)).collect();
        assert_eq!(got, vec![3, 2, 1, 0, 1, 2, 3, 2, 1, 0]);
    }

    #[test]
    fn blur_keeps_a_constant_image_and_spreads_an_impulse_by_the_kernel() {
        let c = gaussian_blur(&Plane::filled(9, 5, 0.25), 1.6);
        assert!(c.pixels().iter().all(|v| (v - 0.25).abs() < 1e-6));
        let mut px = vec![0f32; 81];
        px[40] = 1.0;
        let b = gaussian_blur(&plane(9, 9, &px), 1.0);
        let k = gaussian_kernel(1.0);
        // Centre value is the product of the two 1-D centre weights; one step right, centre x next.
        assert!((b.pixels()[40] - k[3] * k[3]).abs() < 1e-6);
        assert!((b.pixels()[41] - k[3] * k[4]).abs() < 1e-6);
        assert!((b.pixels().iter().sum::<f32>() - 1.0).abs() < 1e-5);
    }

    #[test]
    fn derivative_features_on_a_ramp() {
        // f(x, y) = x / 10: gradient 0.1 everywhere inside, Laplacian 0.
        let px: Vec<f32> = (0..100).map(|i| (i % 10) as f32 / 10.0).collect();
        let g = plane(10, 10, &px);
        let d = derivatives(g.pixels(), 10, 10, 5, 5);
        assert!((d.gx - 0.1).abs() < 1e-6 && d.gy.abs() < 1e-6);
        assert!(d.gxx.abs() < 1e-6 && d.gyy.abs() < 1e-6 && d.gxy.abs() < 1e-6);
        // f = x^2 + 3 y^2 : gxx = 2, gyy = 6 at unit spacing.
        let px: Vec<f32> = (0..100).map(|i| ((i % 10) as f32).powi(2) + 3.0 * ((i / 10) as f32).powi(2)).collect();
        let d = derivatives(&px, 10, 10, 4, 4);
        assert!((d.gxx - 2.0).abs() < 1e-4 && (d.gyy - 6.0).abs() < 1e-4);
        assert_eq!(eigen2(2.0, 0.0, 6.0), (6.0, 2.0));
        let (a, b) = eigen2(1.0, 1.0, 1.0);
        assert!((a - 2.0).abs() < 1e-6 && b.abs() < 1e-6);
    }

    #[test]
    fn feature_count_and_names_agree_with_the_stack() {
        let mut config = FeatureConfig { scales: vec![1.0, 2.0], hessian: true, ..FeatureConfig::default() };
        config.structure_tensor = true;
        let channels = vec![Plane::filled(6, 4, 0.5f32); 4];
        let (stack, q) = compute_from_channels(&channels, &config, None, &crate::base::jobs::Cancel::new()).unwrap();
        assert_eq!(config.feature_count(), 4 * 2 * 8);
        assert_eq!(config.feature_names().len(), config.feature_count());
        assert_eq!(stack.features(), config.feature_count());
        assert_eq!(q.len(), config.feature_count());
        assert_eq!(stack.pixel(23).len(), 64);
        let other = FeatureConfig { scales: vec![1.0], ..config.clone() };
        let err = compute_from_channels(&channels, &other, Some(&q), &crate::base::jobs::Cancel::new()).unwrap_err();
        assert_eq!(err, FeatureError::FeatureCount { expected: 64, actual: 32 });
    }

    #[test]
    fn a_cancelled_computation_stops_with_cancelled() {
        let cancel = crate::base::jobs::Cancel::new();
        cancel.cancel();
        let channels = vec![Plane::filled(8, 8, 0.5f32)];
        let config = FeatureConfig { modalities: Modalities::Thermal, ..FeatureConfig::default() };
        assert_eq!(compute_from_channels(&channels, &config, None, &cancel).unwrap_err(), FeatureError::Cancelled);
    }

    #[test]
    fn quantisation_uses_the_given_range() {
        let config = FeatureConfig { modalities: Modalities::Thermal, scales: vec![0.7], ..FeatureConfig::default() };
        let channels = vec![plane(2, 1, &[0.0, 1.0])];
        let q = Quantizer { lo: vec![0.0, 0.0, -1.0, -1.0], hi: vec![1.0, 1.0, 1.0, 1.0] };
        let (stack, _) =
            compute_from_channels(&channels, &config, Some(&q), &crate::base::jobs::Cancel::new()).unwrap();
        // Smoothed values of [0, 1] with mirrored borders stay symmetric around 0.5.
        let (a, b) = (stack.pixel(0)[0] as i32, stack.pixel(1)[0] as i32);
        assert_eq!(a + b, 255, "{a} {b}");
        assert!(a < b);
    }
}
