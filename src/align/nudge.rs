//! A per-frame correction of the calibration that a verifier chooses in the GUI when a frame is
//! visibly misregistered (the rig flexed, a timestamp slipped): the thermal image shifted by a few
//! pixels and turned about the thermal camera's optical axis. It is saved with the frame's review
//! record and `register-dataset` applies it.

use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use super::calib::{Calibration, Extrinsics};
use super::camera::Camera;

/// The largest shift the GUI and the review record accept, in thermal pixels.
pub const MAX_SHIFT_PX: f64 = 40.0;
/// The largest roll they accept, in degrees.
pub const MAX_ROLL_DEG: f64 = 10.0;

/// A shift of the thermal image (its principal point, in thermal pixels) and a roll of the thermal
/// camera about its optical axis (degrees, clockwise in the image as x right and y down).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Nudge {
    /// Thermal principal point shift in x, pixels.
    #[serde(default)]
    pub dx: f64,
    /// Thermal principal point shift in y, pixels.
    #[serde(default)]
    pub dy: f64,
    /// Roll about the thermal optical axis, degrees.
    #[serde(default)]
    pub roll_deg: f64,
}

impl Nudge {
    /// No correction.
    pub fn is_identity(&self) -> bool {
        self.dx == 0.0 && self.dy == 0.0 && self.roll_deg == 0.0
    }

    /// Whether every component is finite and within the limits above.
    pub fn is_valid(&self) -> bool {
        [self.dx, self.dy, self.roll_deg].iter().all(|v| v.is_finite())
            && self.dx.abs() <= MAX_SHIFT_PX
            && self.dy.abs() <= MAX_SHIFT_PX
            && self.roll_deg.abs() <= MAX_ROLL_DEG
    }

    /// The calibration with this correction: the thermal camera turned by `roll_deg` about its z
    /// axis (`R' = Rz R`, `t' = Rz t`) and its principal point moved by (`dx`, `dy`).
    pub fn apply(&self, calib: &Calibration) -> Calibration {
        if self.is_identity() {
            return calib.clone();
        }
        let roll: Matrix3<f64> = *Rotation3::from_axis_angle(&Vector3::z_axis(), self.roll_deg.to_radians()).matrix();
        let t = &calib.thermal;
        Calibration {
            rgb: calib.rgb.clone(),
            thermal: Camera::new(t.fx, t.fy, t.cx + self.dx, t.cy + self.dy, t.model, t.size),
            thermal_from_rgb: Extrinsics {
                rotation: roll * calib.thermal_from_rgb.rotation,
                translation: roll * calib.thermal_from_rgb.translation,
            },
            depth_scale: calib.depth_scale,
        }
    }

    /// "dx +1.5 px, dy -2 px, roll 0.3°"-style text for lists and the review history.
    pub fn describe(&self) -> String {
        format!("dx {:+.1} px, dy {:+.1} px, roll {:+.2} deg", self.dx, self.dy, self.roll_deg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::align::camera::CameraModel;

    fn calib() -> Calibration {
        Calibration {
            rgb: Camera::new(100.0, 100.0, 63.5, 47.5, CameraModel::None, (128, 96)),
            thermal: Camera::new(50.0, 50.0, 31.5, 23.5, CameraModel::None, (64, 48)),
            thermal_from_rgb: Extrinsics { rotation: Matrix3::identity(), translation: Vector3::new(0.05, 0.0, 0.0) },
            depth_scale: 1000.0,
        }
    }

    #[test]
    fn a_shift_moves_every_projection_by_that_many_thermal_pixels() {
        let base = calib();
        let nudged = Nudge { dx: 2.0, dy: -1.5, roll_deg: 0.0 }.apply(&base);
        let p = Vector3::new(0.1, -0.2, 2.0);
        let a = base.thermal.project(&(base.thermal_from_rgb.rotation * p + base.thermal_from_rgb.translation));
        let b = nudged.thermal.project(&(nudged.thermal_from_rgb.rotation * p + nudged.thermal_from_rgb.translation));
        let (a, b) = (a.unwrap(), b.unwrap());
        assert!((b[0] - a[0] - 2.0).abs() < 1e-12 && (b[1] - a[1] + 1.5).abs() < 1e-12, "{a:?} {b:?}");
    }

    #[test]
    fn a_roll_turns_the_image_about_the_principal_point_and_keeps_a_rotation() {
        let base = calib();
        let nudged = Nudge { dx: 0.0, dy: 0.0, roll_deg: 90.0 }.apply(&base);
        let r = nudged.thermal_from_rgb.rotation;
        assert!((r.determinant() - 1.0).abs() < 1e-12 && (r * r.transpose() - Matrix3::identity()).norm() < 1e-12);
        // A point straight ahead of the thermal camera and to its right ends up below the centre
        // after a 90-degree roll (x right, y down).
        let ahead_right = Vector3::new(0.5, 0.0, 2.0) - base.thermal_from_rgb.translation;
        let q = nudged.thermal.project(&(r * ahead_right + nudged.thermal_from_rgb.translation)).unwrap();
        assert!((q[0] - 31.5).abs() < 1e-9 && (q[1] - (23.5 + 12.5)).abs() < 1e-9, "{q:?}");
        assert!(Nudge::default().is_identity() && Nudge::default().apply(&base) == base);
        assert!(!Nudge { dx: f64::NAN, ..Nudge::default() }.is_valid());
        assert!(!Nudge { roll_deg: 11.0, ..Nudge::default() }.is_valid());
        assert!(Nudge { dx: -40.0, dy: 3.0, roll_deg: 2.0 }.is_valid());
    }
}
