//! Calibrating an RGB-thermal rig from captures of a passive chessboard (the PST900 paper's
//! §III-A): the board ([`board`]), corner detection that holds up on low-contrast LWIR
//! ([`detect`]; very large captures in [`large`]), Zhang's closed-form start and Levenberg-Marquardt refinement of each camera and of
//! the pair ([`solve`]), a folder of captures end to end ([`session`]), the undistorted view of an
//! image ([`preview`]) and captures rendered with known geometry ([`synth`]). The result is the registration's calibration file.

pub mod board;
pub mod capture;
pub mod detect;
pub mod large;
pub mod pose;
pub mod preview;
pub mod session;
pub mod solve;
pub mod synth;

pub use board::{Board, BoardError, BoardSize};
pub use detect::{BoardCorners, CornerFinder, NotFound, Orientation, find_board};
pub use pose::Pose;
pub use session::{
    CalibrateError, CalibrateOptions, CalibrationReport, CaptureFolders, CapturePair, CaptureScan, Detections, Pairing,
    Polarity, ViewDetection, calibrate_folder, detect_all, scan_captures, scan_folders, solve_detections,
    solve_detections_with,
};
pub use solve::{CameraSolution, ModelKind, PairSolution, SolveError, SolveOptions, calibrate_camera, calibrate_pair};
