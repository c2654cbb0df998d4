//! Raw counts to °C with FLIR's radiometric model, as ExifTool documents it and Thermimage's
//! `raw2temp` computes it: the count is turned into object radiance by removing what the
//! atmosphere (its transmission from distance and humidity), the IR window and the reflected
//! surroundings add, then inverted through the camera's Planck curve. All in f64; a frame is
//! converted through a table over its count range, so a pixel costs one lookup.

use rayon::prelude::*;

use crate::base::raster::{Gray16, Plane};
use crate::thermal::CameraInfo;

/// The object and its surroundings: what the radiometric model needs beyond the camera's constants.
/// Defaults come from the file; a dataset can override any of them.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ObjectParams {
    /// Emissivity, 0-1.
    pub emissivity: f64,
    /// Object distance, metres.
    pub object_distance_m: f64,
    /// Reflected apparent temperature, °C.
    pub reflected_temperature_c: f64,
    /// Atmospheric temperature, °C.
    pub atmospheric_temperature_c: f64,
    /// IR window temperature, °C.
    pub ir_window_temperature_c: f64,
    /// IR window transmission, 0-1.
    pub ir_window_transmission: f64,
    /// Relative humidity, 0-1.
    pub relative_humidity: f64,
}

/// Overrides of the object parameters (a dataset's `thermal.object`); `None` keeps the file's.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObjectOverrides {
    /// Emissivity.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub emissivity: Option<f64>,
    /// Object distance, metres.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub object_distance_m: Option<f64>,
    /// Reflected apparent temperature, °C.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reflected_temperature_c: Option<f64>,
    /// Atmospheric temperature, °C.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub atmospheric_temperature_c: Option<f64>,
    /// Relative humidity, 0-1.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub relative_humidity: Option<f64>,
}

impl ObjectOverrides {
    /// True when nothing is overridden.
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }

    /// `params` with these overrides applied.
    pub fn apply(&self, mut params: ObjectParams) -> ObjectParams {
        if let Some(v) = self.emissivity {
            params.emissivity = v;
        }
        if let Some(v) = self.object_distance_m {
            params.object_distance_m = v;
        }
        if let Some(v) = self.reflected_temperature_c {
            params.reflected_temperature_c = v;
        }
        if let Some(v) = self.atmospheric_temperature_c {
            params.atmospheric_temperature_c = v;
        }
        if let Some(v) = self.relative_humidity {
            params.relative_humidity = v;
        }
        params
    }
}

/// The farthest object distance a model takes, metres.
pub const MAX_DISTANCE_M: f64 = 10_000.0;
/// The hottest scene temperature (air, reflections, window) a model takes, °C.
pub const MAX_SCENE_C: f64 = 3000.0;

/// Why a temperature model cannot be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{field} = {value} is not usable for temperatures ({why})")]
pub struct ModelError {
    /// The parameter.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// What it must be.
    pub why: &'static str,
}

/// A camera's radiometric model with fixed object parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct TemperatureModel {
    r1: f64,
    r2: f64,
    b: f64,
    f: f64,
    o: f64,
    emissivity: f64,
    tau: f64,
    window: f64,
    /// Raw counts the atmosphere, the window and reflections add, per unit of object radiance.
    offset: f64,
}

impl TemperatureModel {
    /// The model of `camera` for `object`, checked.
    pub fn new(camera: &CameraInfo, object: &ObjectParams) -> Result<Self, ModelError> {
        let check = |field: &'static str, value: f64, ok: bool, why: &'static str| {
            if value.is_finite() && ok { Ok(value) } else { Err(ModelError { field, value, why }) }
        };
        let r1 = check("PlanckR1", camera.planck_r1, camera.planck_r1 > 0.0, "must be positive")?;
        let r2 = check("PlanckR2", camera.planck_r2, camera.planck_r2 > 0.0, "must be positive")?;
        let b = check("PlanckB", camera.planck_b, camera.planck_b > 0.0, "must be positive")?;
        let f = check("PlanckF", camera.planck_f, true, "must be a number")?;
        let o = check("PlanckO", camera.planck_o, true, "must be a number")?;
        let e = object.emissivity;
        let e = check("emissivity", e, e > 0.0 && e <= 1.0, "must be in (0, 1]")?;
        let od = object.object_distance_m;
        let od = check("object distance", od, (0.0..=MAX_DISTANCE_M).contains(&od), "must be 0 to 10 000 m")?;
        let irt = object.ir_window_transmission;
        let irt = check("IR window transmission", irt, irt > 0.0 && irt <= 1.0, "must be in (0, 1]")?;
        let rh = object.relative_humidity;
        let rh = check("relative humidity", rh, (0.0..=1.0).contains(&rh), "must be 0 to 1")?;
        let plausible = |t: f64| t > -273.15 && t <= MAX_SCENE_C;
        let why_t = "must be above -273.15 °C and at most 3000 °C";
        let atm = object.atmospheric_temperature_c;
        let atm = check("atmospheric temperature", atm, plausible(atm), why_t)?;
        let refl = object.reflected_temperature_c;
        let refl = check("reflected temperature", refl, plausible(refl), why_t)?;
        let win = object.ir_window_temperature_c;
        let win = check("IR window temperature", win, plausible(win), why_t)?;
        for (field, value) in [
            ("AtmosphericTransAlpha1", camera.atmospheric_alpha1),
            ("AtmosphericTransAlpha2", camera.atmospheric_alpha2),
            ("AtmosphericTransBeta1", camera.atmospheric_beta1),
            ("AtmosphericTransBeta2", camera.atmospheric_beta2),
            ("AtmosphericTransX", camera.atmospheric_x),
        ] {
            check(field, value, true, "must be a number")?;
        }
        // Water vapour from humidity and air temperature, then the atmosphere's transmission.
        let h2o = rh * (1.5587 + 0.06939 * atm - 0.00027816 * atm * atm + 0.00000068455 * atm * atm * atm).exp();
        let x = camera.atmospheric_x;
        let d = -(od / 2.0).sqrt();
        let tau = x * (d * (camera.atmospheric_alpha1 + camera.atmospheric_beta1 * h2o.sqrt())).exp()
            + (1.0 - x) * (d * (camera.atmospheric_alpha2 + camera.atmospheric_beta2 * h2o.sqrt())).exp();
        let black_body = |t_c: f64| r1 / (r2 * ((b / (t_c + 273.15)).exp() - f)) - o;
        let (l_atm, l_refl, l_win) = (black_body(atm), black_body(refl), black_body(win));
        // raw2temp's terms: atmosphere on both sides of the window, the window itself, reflections.
        let offset = (1.0 - tau) / e / tau * l_atm
            + (1.0 - tau) / e / tau / irt / tau * l_atm
            + (1.0 - irt) / e / tau / irt * l_win
            + (1.0 - e) / e * l_refl;
        // Parameters each in range can still leave nothing of the object's radiance (a long path
        // through hot, humid air): refuse rather than give NaN everywhere.
        check("atmospheric transmission", tau, tau > 1e-6, "from distance, humidity and air: no radiance left")?;
        check("radiance offset", offset, true, "from the object parameters: not a number")?;
        Ok(Self { r1, r2, b, f, o, emissivity: e, tau, window: irt, offset })
    }

    /// The object's temperature in °C for a raw count; NaN where the count is below what the
    /// model can invert (below the sensor's floor).
    pub fn celsius(&self, raw: f64) -> f64 {
        let object = raw / self.emissivity / self.tau / self.window / self.tau - self.offset;
        let inner = self.r1 / (self.r2 * (object + self.o)) + self.f;
        if object + self.o <= 0.0 || inner <= 0.0 {
            return f64::NAN;
        }
        let t = self.b / inner.ln() - 273.15;
        if t.is_finite() { t } else { f64::NAN }
    }

    /// The atmosphere's transmission the model uses.
    pub fn transmission(&self) -> f64 {
        self.tau
    }

    /// A table of °C for the counts `lo..=hi`.
    pub fn table(&self, lo: u16, hi: u16) -> CelsiusTable {
        let (lo, hi) = (lo.min(hi), lo.max(hi));
        CelsiusTable { lo, table: (lo..=hi).map(|raw| self.celsius(raw as f64) as f32).collect() }
    }
}

/// °C per raw count over a frame's range: one lookup per pixel.
#[derive(Clone, Debug, PartialEq)]
pub struct CelsiusTable {
    lo: u16,
    table: Vec<f32>,
}

impl CelsiusTable {
    /// The table covering every count of `raw`.
    pub fn for_frame(model: &TemperatureModel, raw: &Gray16) -> Self {
        let (lo, hi) = raw.pixels().iter().fold((u16::MAX, 0u16), |(a, b), &v| (a.min(v), b.max(v)));
        model.table(lo.min(hi), hi)
    }

    /// The first and last count the table covers.
    pub fn raw_range(&self) -> (u16, u16) {
        (self.lo, self.lo.saturating_add(self.table.len().saturating_sub(1) as u16))
    }

    /// °C of a count (NaN outside the table or where the model cannot invert it).
    pub fn get(&self, raw: u16) -> f32 {
        raw.checked_sub(self.lo).and_then(|i| self.table.get(i as usize)).copied().unwrap_or(f32::NAN)
    }

    /// Every pixel in °C (parallel).
    pub fn celsius_plane(&self, raw: &Gray16) -> Plane<f32> {
        let mut out = vec![0f32; raw.pixels().len()];
        out.par_chunks_mut(4096).zip(raw.pixels().par_chunks(4096)).for_each(|(o, r)| {
            for (o, &r) in o.iter_mut().zip(r) {
                *o = self.get(r);
            }
        });
        Plane::from_pixels(raw.width(), raw.height(), out).unwrap_or_else(|| Plane::filled(1, 1, f32::NAN))
    }

    /// The table of a frame measured pixel by pixel elsewhere (DJI's library): each count's
    /// median °C, counts between those present interpolated linearly (registration resamples
    /// counts), non-finite values ignored. `Err(spread)` where two pixels of one count differ by
    /// more than [`super::dirp::MAX_SPREAD_C`], so that no per-count table is true to them.
    pub fn from_measured(raw: &Gray16, celsius: &[f32]) -> Result<Self, f32> {
        let mut pairs: Vec<(u16, f32)> =
            raw.pixels().iter().zip(celsius).filter(|(_, c)| c.is_finite()).map(|(&r, &c)| (r, c)).collect();
        pairs.sort_unstable_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        let mut known: Vec<(u16, f32)> = Vec::new();
        let mut spread = 0f32;
        for group in pairs.chunk_by(|a, b| a.0 == b.0) {
            spread = spread.max(group[group.len() - 1].1 - group[0].1);
            known.push((group[0].0, group[group.len() / 2].1));
        }
        if spread > super::dirp::MAX_SPREAD_C {
            return Err(spread);
        }
        let (Some(&(lo, _)), Some(&(hi, _))) = (known.first(), known.last()) else {
            return Ok(CelsiusTable { lo: 0, table: vec![f32::NAN] });
        };
        let mut table = vec![f32::NAN; (hi - lo) as usize + 1];
        for pair in known.windows(2) {
            let ((a, ca), (b, cb)) = (pair[0], pair[1]);
            for raw in a..b {
                let t = (raw - a) as f32 / (b - a) as f32;
                table[(raw - lo) as usize] = ca + (cb - ca) * t;
            }
        }
        table[(hi - lo) as usize] = known[known.len() - 1].1;
        Ok(CelsiusTable { lo, table })
    }

    /// The counts whose temperature lies in `lo_c..=hi_c` (the model is increasing), `None` when
    /// none does.
    pub fn raw_bounds(&self, lo_c: f32, hi_c: f32) -> Option<(u16, u16)> {
        let inside: Vec<usize> =
            (0..self.table.len()).filter(|&i| self.table[i] >= lo_c && self.table[i] <= hi_c).collect();
        Some((self.lo + *inside.first()? as u16, self.lo + *inside.last()? as u16))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SC660 constants (thermimage_flir_sc660_IR_2412.jpg).
    fn sc660() -> CameraInfo {
        CameraInfo {
            planck_r1: 21106.77,
            planck_b: 1501.0,
            planck_f: 1.0,
            planck_o: -7340.0,
            planck_r2: 0.012545258,
            atmospheric_alpha1: 0.006569,
            atmospheric_alpha2: 0.01262,
            atmospheric_beta1: -0.002276,
            atmospheric_beta2: -0.00667,
            atmospheric_x: 1.9,
            ..CameraInfo::default()
        }
    }

    #[test]
    fn thermimage_readme_examples_are_reproduced() {
        // raw2temp(17994.06, E=.95, OD=1, RTemp=20, ATemp=20, IRWTemp=20, IRT=.96, RH=50, SC660) = 23.31223
        let object = ObjectParams {
            emissivity: 0.95,
            object_distance_m: 1.0,
            reflected_temperature_c: 20.0,
            atmospheric_temperature_c: 20.0,
            ir_window_temperature_c: 20.0,
            ir_window_transmission: 0.96,
            relative_humidity: 0.5,
        };
        let model = TemperatureModel::new(&sc660(), &object).unwrap();
        assert!((model.celsius(17994.06) - 23.31223).abs() < 1e-4, "{}", model.celsius(17994.06));
        // With no atmosphere, window or reflection the black body's inverse: temp2raw(23) = 17994.06.
        let bare = ObjectParams { emissivity: 1.0, object_distance_m: 0.0, ir_window_transmission: 1.0, ..object };
        let model = TemperatureModel::new(&sc660(), &bare).unwrap();
        assert!((model.celsius(17994.0635) - 23.0).abs() < 1e-4);
        assert!(model.celsius(7000.0).is_nan(), "below the sensor floor");
        let table = model.table(17000, 19000);
        assert!(table.get(16999).is_nan() && table.get(19001).is_nan());
        let (a, b) = table.raw_bounds(20.0, 25.0).unwrap();
        assert!(table.get(a) >= 20.0 && table.get(a - 1) < 20.0 && table.get(b) <= 25.0 && table.get(b + 1) > 25.0);
    }

    #[test]
    fn unusable_parameters_are_named() {
        let object = ObjectParams {
            emissivity: 0.0,
            object_distance_m: 1.0,
            reflected_temperature_c: 20.0,
            atmospheric_temperature_c: 20.0,
            ir_window_temperature_c: 20.0,
            ir_window_transmission: 1.0,
            relative_humidity: 0.5,
        };
        let e = TemperatureModel::new(&sc660(), &object).unwrap_err();
        assert_eq!(e.field, "emissivity");
        let mut camera = sc660();
        camera.planck_r2 = f64::NAN;
        let object = ObjectParams { emissivity: 0.9, ..object };
        assert_eq!(TemperatureModel::new(&camera, &object).unwrap_err().field, "PlanckR2");
    }

    #[test]
    fn a_measured_table_takes_each_counts_median_interpolates_gaps_and_refuses_a_spread() {
        let raw = Plane::from_pixels(5, 1, vec![100u16, 100, 100, 104, 0]).unwrap();
        let table = CelsiusTable::from_measured(&raw, &[20.0, 20.02, 20.01, 24.0, f32::NAN]).unwrap();
        // The NaN pixel (count 0) is left out: the table starts at 100.
        assert_eq!(table.raw_range(), (100, 104));
        assert_eq!(table.get(100), 20.01);
        assert!((table.get(102) - 22.005).abs() < 1e-4, "{}", table.get(102));
        assert_eq!(table.get(104), 24.0);
        assert!(table.get(99).is_nan() && table.get(105).is_nan());
        let spread = CelsiusTable::from_measured(&raw, &[20.0, 20.3, 20.0, 24.0, 1.0]).unwrap_err();
        assert!((spread - 0.3).abs() < 1e-5, "{spread}");
    }
}
