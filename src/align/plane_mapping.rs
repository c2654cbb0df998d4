//! A camera-file dataset's visible-to-thermal mapping made from a rig calibration: the homography
//! that a plane at one distance induces between the two cameras, fitted over the visible image
//! (distortion included, so the fit's residual says how far a single homography is from exact).

use nalgebra::{Matrix3, Vector3};

use super::calib::Calibration;
use super::camera::Criteria;
use crate::dataset::camera::CameraMapping;

/// Why no mapping was made.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlaneMappingError {
    /// The calibration's camera sizes differ from the files'.
    #[error("the calibration's {camera} camera is {calib_w}x{calib_h} but the files' {camera} image is {w}x{h}")]
    Size {
        /// "visible" or "thermal".
        camera: &'static str,
        /// Calibration width.
        calib_w: u32,
        /// Calibration height.
        calib_h: u32,
        /// The files' width.
        w: u32,
        /// The files' height.
        h: u32,
    },
    /// The distance is not a positive number of metres.
    #[error("the distance must be a positive number of metres, got {0}")]
    Distance(f64),
    /// Too few visible pixels land in the thermal image to fit.
    #[error("at {0} m too few visible pixels land in the thermal image to fit a mapping")]
    TooFew(f64),
}

/// The fitted mapping and how far it is from the calibration's exact answer.
#[derive(Clone, Debug, PartialEq)]
pub struct PlaneMapping {
    /// The homography, in the dataset's continuous pixel convention.
    pub mapping: CameraMapping,
    /// RMS of exact minus fitted thermal position over the sample grid, thermal pixels.
    pub rms_px: f64,
    /// Largest such difference.
    pub max_px: f64,
}

/// Fits the visible-to-thermal homography of a plane `distance_m` in front of the visible camera.
pub fn mapping_from_calibration(
    calib: &Calibration,
    visible: (u32, u32),
    thermal: (u32, u32),
    distance_m: f64,
) -> Result<PlaneMapping, PlaneMappingError> {
    for (camera, c, size) in [("visible", &calib.rgb, visible), ("thermal", &calib.thermal, thermal)] {
        if c.size != size {
            return Err(PlaneMappingError::Size { camera, calib_w: c.size.0, calib_h: c.size.1, w: size.0, h: size.1 });
        }
    }
    if !(distance_m.is_finite() && distance_m > 0.0) {
        return Err(PlaneMappingError::Distance(distance_m));
    }
    // A 33x33 grid over the visible image; OpenCV's pixel centres are at integers, ours at +0.5.
    let steps = 32;
    let mut from = Vec::new();
    let mut to = Vec::new();
    for j in 0..=steps {
        for i in 0..=steps {
            let x = visible.0 as f64 * i as f64 / steps as f64;
            let y = visible.1 as f64 * j as f64 / steps as f64;
            let Some(ray) = calib.rgb.unproject(x - 0.5, y - 0.5, Criteria::CONVERGED) else { continue };
            let point = Vector3::new(ray.x, ray.y, 1.0) * distance_m;
            let in_thermal = calib.thermal_from_rgb.rotation * point + calib.thermal_from_rgb.translation;
            let Some(p) = calib.thermal.project(&in_thermal) else { continue };
            let (u, v) = (p.x + 0.5, p.y + 0.5);
            if u < 0.0 || v < 0.0 || u > thermal.0 as f64 || v > thermal.1 as f64 {
                continue;
            }
            from.push(Vector3::new(x, y, 0.0));
            to.push([u, v]);
        }
    }
    if from.len() < 16 {
        return Err(PlaneMappingError::TooFew(distance_m));
    }
    let h: Matrix3<f64> =
        super::calibrate::solve::homography(&from, &to).ok_or(PlaneMappingError::TooFew(distance_m))?;
    let h = h / h[(2, 2)];
    let mapping = CameraMapping {
        visible_to_thermal: [
            h[(0, 0)],
            h[(0, 1)],
            h[(0, 2)],
            h[(1, 0)],
            h[(1, 1)],
            h[(1, 2)],
            h[(2, 0)],
            h[(2, 1)],
            1.0,
        ],
        source: format!("calibration at {distance_m} m"),
    };
    let errors: Vec<f64> = from
        .iter()
        .zip(&to)
        .map(|(f, t)| match mapping.thermal_at(f.x, f.y) {
            Some((u, v)) => ((u - t[0]).powi(2) + (v - t[1]).powi(2)).sqrt(),
            None => f64::INFINITY,
        })
        .collect();
    let rms_px = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    let max_px = errors.iter().copied().fold(0.0, f64::max);
    Ok(PlaneMapping { mapping, rms_px, max_px })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::align::{Camera, CameraModel, Extrinsics};

    fn rig(model: CameraModel) -> Calibration {
        Calibration {
            rgb: Camera::new(600.0, 600.0, 319.5, 239.5, model, (640, 480)),
            thermal: Camera::new(150.0, 150.0, 79.5, 59.5, CameraModel::None, (160, 120)),
            thermal_from_rgb: Extrinsics { rotation: Matrix3::identity(), translation: Vector3::new(-0.05, 0.0, 0.0) },
            depth_scale: 1000.0,
        }
    }

    #[test]
    fn a_pinhole_rig_gives_the_exact_plane_homography() {
        let calib = rig(CameraModel::None);
        let m = mapping_from_calibration(&calib, (640, 480), (160, 120), 2.0).unwrap();
        assert!(m.max_px < 1e-6, "{m:?}");
        // The visible centre at 2 m: x = 0, thermal sees it 0.05 m to the left: u = 79.5 - 150*0.025 + 0.5.
        let (u, v) = m.mapping.thermal_at(320.0, 240.0).unwrap();
        assert!((u - (80.0 - 3.75)).abs() < 1e-6 && (v - 60.0).abs() < 1e-6, "{u} {v}");
        assert!(m.mapping.source.contains("2 m"));
    }

    #[test]
    fn distortion_shows_in_the_residual_and_sizes_are_checked() {
        let calib = rig(CameraModel::PlumbBob([-0.3, 0.1, 0.0, 0.0, 0.0]));
        let m = mapping_from_calibration(&calib, (640, 480), (160, 120), 2.0).unwrap();
        assert!(m.max_px > 0.5, "a single homography cannot follow barrel distortion: {m:?}");
        let err = mapping_from_calibration(&calib, (320, 240), (160, 120), 2.0).unwrap_err();
        assert!(err.to_string().contains("640x480") && err.to_string().contains("320x240"), "{err}");
        assert_eq!(
            mapping_from_calibration(&calib, (640, 480), (160, 120), 0.0).unwrap_err(),
            PlaneMappingError::Distance(0.0)
        );
    }
}
