//! Registering thermal into the RGB frame (the PST900 paper's §III-B, eq. 1-2): the calibration
//! file ([`calib`]), the cameras' models exactly as OpenCV defines them ([`camera`]), and the
//! per-pixel registration with depth and occlusion ([`register`]), a verifier's per-frame correction
//! ([`nudge`]), whole datasets ([`batch`]) and how well a frame's thermal agrees with its RGB
//! ([`score`]).
//!
//! This layer comes after `dataset` and before `workflow`; it uses only `base` (and, for the
//! per-frame tools, `render` and `dataset`).

pub mod batch;
pub mod calib;
pub mod calibrate;
pub mod camera;
pub mod nudge;
pub mod plane_mapping;
pub mod register;
pub mod scene;
pub mod score;

pub use batch::{DatasetRunOptions, DatasetRunReport, register_dataset};
pub use calib::{CalibError, Calibration, Extrinsics};
pub use camera::{Camera, CameraModel, Criteria};
pub use nudge::Nudge;
pub use register::{Fate, RayTable, RegisterError, RegisterFiles, RegisterOptions, RegistrationMap, register_files};
