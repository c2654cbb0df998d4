//! A folder of capture pairs end to end: pairing `rgb/<name>.png` with `thermal/<name>.png`,
//! reading and checking them, finding the board in both images of every pair (in parallel, with
//! progress and cancel), solving both cameras and the pair, and the report and calibration file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde_json::{Value, json};

use crate::align::calib::{Calibration, Extrinsics};
use crate::align::calibrate::board::Board;
use crate::align::calibrate::capture::{self, CaptureImage, ReadAs, Role};
use crate::align::calibrate::detect::{BoardCorners, CornerFinder, NotFound};
use crate::align::calibrate::solve::{
    self, CameraSolution, ModelKind, PairSolution, SolveError, SolveOptions, calibrate_camera, calibrate_pair,
};
use crate::align::camera::Camera;
use crate::base::jobs::{Cancel, Progress};
#[cfg(test)]
use crate::base::raster::Plane;
use crate::base::raster::{self, RasterError};

/// Most capture pairs a folder may hold.
pub const MAX_VIEWS: usize = 500;

/// Why a capture folder cannot be calibrated. Each names the files or the reason.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    /// The folder's camera folders cannot be told apart or found.
    #[error(
        "{dir}: {reason}; name the two folders with --rgb DIR --thermal DIR (the Calibration window's RGB and thermal folder fields)"
    )]
    Layout {
        /// The folder.
        dir: PathBuf,
        /// What was found instead.
        reason: String,
    },
    /// A folder cannot be listed.
    #[error("cannot list {dir}: {source}")]
    List {
        /// The folder.
        dir: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// Two files of one folder pair with the same partner.
    #[error("{first} and {second} have the same pairing key {key:?} ({rule}): rename one")]
    Ambiguous {
        /// One file.
        first: PathBuf,
        /// The other.
        second: PathBuf,
        /// The key they share.
        key: String,
        /// How files are paired.
        rule: &'static str,
    },
    /// Files without a partner.
    #[error("unpaired captures ({rule}): {}", .files.join(", "))]
    Unpaired {
        /// How files were paired.
        rule: &'static str,
        /// The unpaired files, relative to the folder.
        files: Vec<String>,
    },
    /// No pairs at all.
    #[error("{dir} holds no capture pairs ({detail})")]
    Empty {
        /// The folder.
        dir: PathBuf,
        /// What it holds instead.
        detail: String,
    },
    /// Too many pairs.
    #[error("{dir} holds {count} capture pairs; at most {MAX_VIEWS} are read")]
    TooMany {
        /// The folder.
        dir: PathBuf,
        /// How many.
        count: usize,
    },
    /// An image cannot be read or has the wrong pixel format.
    #[error(transparent)]
    Image(#[from] RasterError),
    /// Images of one camera differ in size.
    #[error("{file} is {found_w}x{found_h}, but the other {camera} captures are {w}x{h}")]
    Size {
        /// The file.
        file: PathBuf,
        /// `rgb` or `thermal`.
        camera: &'static str,
        /// Its size.
        found_w: u32,
        /// Its size.
        found_h: u32,
        /// The others' size.
        w: u32,
        /// The others' size.
        h: u32,
    },
    /// Too few pairs showed the board in one camera.
    #[error("{camera}: the whole board was found in {usable} of {views} capture(s); at least 3 are needed. {reasons}")]
    TooFewViews {
        /// `rgb`, `thermal` or `pair`.
        camera: &'static str,
        /// Views that showed the whole board.
        usable: usize,
        /// Views in the folder.
        views: usize,
        /// Why the others did not, most common first (e.g. `12 x: a complete 9x6 grid is seen, but the board is 8x6`).
        reasons: String,
    },
    /// The solve failed.
    #[error(transparent)]
    Solve(#[from] SolveError),
    /// The user cancelled.
    #[error("cancelled")]
    Cancelled,
}

mod scan;

pub use scan::{CaptureFolders, CapturePair, CaptureScan, Pairing, scan_captures, scan_folders};

/// The images of one pair as the detector reads them ([`capture::read_capture`]).
#[derive(Clone, Debug)]
pub struct PairImages {
    /// The RGB capture.
    pub rgb: CaptureImage,
    /// The thermal capture.
    pub thermal: CaptureImage,
}

/// Reads one pair: 8-bit or 16-bit grey, RGB, RGBA, or (thermal) false colour, from PNG, TIFF or
/// PGM/PPM.
pub fn read_pair(pair: &CapturePair) -> Result<PairImages, CalibrateError> {
    Ok(PairImages {
        rgb: capture::read_capture(&pair.rgb, Role::Rgb)?,
        thermal: capture::read_capture(&pair.thermal, Role::Thermal)?,
    })
}

/// What was found in one pair.
#[derive(Clone, Debug)]
pub struct ViewDetection {
    /// The pair's name.
    pub name: String,
    /// The board in the RGB image.
    pub rgb: Result<BoardCorners, NotFound>,
    /// The board in the thermal image.
    pub thermal: Result<BoardCorners, NotFound>,
}

/// Every pair's detections and the cameras' image sizes.
#[derive(Clone, Debug)]
pub struct Detections {
    /// The board looked for.
    pub board: Board,
    /// Per pair, in name order.
    pub views: Vec<ViewDetection>,
    /// RGB image size.
    pub rgb_size: (u32, u32),
    /// Thermal image size.
    pub thermal_size: (u32, u32),
    /// How the RGB captures were read (`"colour with alpha, as luminance"`).
    pub rgb_read_as: String,
    /// How the thermal captures were read (`"ironbow false colour, as temperature order"`).
    pub thermal_read_as: String,
}

impl Detections {
    /// Pairs whose RGB image showed the whole board.
    pub fn rgb_detected(&self) -> usize {
        self.views.iter().filter(|v| v.rgb.is_ok()).count()
    }

    /// Pairs whose thermal image showed the whole board.
    pub fn thermal_detected(&self) -> usize {
        self.views.iter().filter(|v| v.thermal.is_ok()).count()
    }

    /// What `calibrate --json` prints when the solve fails: `"error"`, the counts, how each camera's
    /// captures were read, and per view `"rgb"` / `"thermal"` (`"found"` or why not).
    pub fn failure_json(&self, error: &str) -> Value {
        let said =
            |r: &Result<BoardCorners, NotFound>| r.as_ref().map_or_else(|e| e.to_string(), |_| "found".to_owned());
        let per_view: Vec<Value> = self
            .views
            .iter()
            .map(|v| json!({"name": v.name, "rgb": said(&v.rgb), "thermal": said(&v.thermal), "used": false}))
            .collect();
        json!({
            "error": error,
            "views": self.views.len(),
            "rgb_detected": self.rgb_detected(),
            "thermal_detected": self.thermal_detected(),
            "used": 0,
            "rgb_read_as": self.rgb_read_as,
            "thermal_read_as": self.thermal_read_as,
            "per_view": per_view,
        })
    }
}

/// The sizes of each camera's captures, from their headers, before any image is decoded: the size
/// most captures have is the camera's, and the first capture of another size is named (not the
/// first capture, when that is the odd one).
fn check_sizes(pairs: &[CapturePair]) -> Result<(), CalibrateError> {
    for camera in ["rgb", "thermal"] {
        let sizes: Vec<(&PathBuf, (u32, u32))> = pairs
            .iter()
            .map(|p| if camera == "rgb" { &p.rgb } else { &p.thermal })
            .map(|f| capture::capture_size(f).map(|s| (f, s)))
            .collect::<Result<_, _>>()?;
        let mut counts: Vec<((u32, u32), usize)> = Vec::new();
        for (_, size) in &sizes {
            match counts.iter_mut().find(|(s, _)| s == size) {
                Some((_, n)) => *n += 1,
                None => counts.push((*size, 1)),
            }
        }
        let Some(&(common, _)) = counts.iter().max_by_key(|(_, n)| *n) else { continue };
        if let Some((file, (fw, fh))) = sizes.iter().find(|(_, s)| *s != common) {
            return Err(CalibrateError::Size {
                file: (*file).clone(),
                camera,
                found_w: *fw,
                found_h: *fh,
                w: common.0,
                h: common.1,
            });
        }
    }
    Ok(())
}

/// Finds the board in every pair of `pairs`, in parallel. `progress` counts pairs. Unreadable
/// images and images whose size differs from the others' of the same camera are errors; a
/// board that is not found is not.
pub fn detect_all(
    pairs: &[CapturePair],
    board: &Board,
    cancel: &Cancel,
    progress: &Progress,
) -> Result<Detections, CalibrateError> {
    progress.set_total(pairs.len() as u64);
    check_sizes(pairs)?;
    type Found = (ViewDetection, (u32, u32), (u32, u32), (ReadAs, ReadAs));
    let found: Vec<Result<Found, CalibrateError>> = pairs
        .par_iter()
        .map(|pair| {
            if cancel.is_cancelled() {
                return Err(CalibrateError::Cancelled);
            }
            // One capture decoded at a time: its values are dropped before the next is read.
            let detect = |path: &Path, role: Role| -> Result<_, CalibrateError> {
                let image = capture::read_capture(path, role)?;
                let found = CornerFinder::for_size(image.size()).find_in(&image.values, board);
                Ok((found, image.size(), image.read_as))
            };
            let (rgb, rgb_size, rgb_read_as) = detect(&pair.rgb, Role::Rgb)?;
            let (thermal, thermal_size, thermal_read_as) = detect(&pair.thermal, Role::Thermal)?;
            progress.add(1);
            Ok((
                ViewDetection { name: pair.name.clone(), rgb, thermal },
                rgb_size,
                thermal_size,
                (rgb_read_as, thermal_read_as),
            ))
        })
        .collect();
    let mut views = Vec::with_capacity(pairs.len());
    let (mut rgb_size, mut thermal_size) = (None, None);
    let (mut rgb_read_as, mut thermal_read_as): (Vec<ReadAs>, Vec<ReadAs>) = (Vec::new(), Vec::new());
    for (pair, result) in pairs.iter().zip(found) {
        let (view, rs, ts, (rr, tr)) = result?;
        for (list, read) in [(&mut rgb_read_as, rr), (&mut thermal_read_as, tr)] {
            if !list.contains(&read) {
                list.push(read);
            }
        }
        for (camera, size, seen, file) in
            [("rgb", &mut rgb_size, rs, &pair.rgb), ("thermal", &mut thermal_size, ts, &pair.thermal)]
        {
            match *size {
                None => *size = Some(seen),
                Some((w, h)) if (w, h) != seen => {
                    return Err(CalibrateError::Size {
                        file: file.clone(),
                        camera,
                        found_w: seen.0,
                        found_h: seen.1,
                        w,
                        h,
                    });
                }
                Some(_) => {}
            }
        }
        views.push(view);
    }
    Ok(Detections {
        board: *board,
        views,
        rgb_size: rgb_size.unwrap_or((0, 0)),
        thermal_size: thermal_size.unwrap_or((0, 0)),
        rgb_read_as: describe_reads(&rgb_read_as),
        thermal_read_as: describe_reads(&thermal_read_as),
    })
}

/// The ways a camera's captures were read, in words (one, or several joined by "; ").
fn describe_reads(reads: &[ReadAs]) -> String {
    reads.iter().map(ReadAs::describe).collect::<Vec<_>>().join("; ")
}

/// How to solve.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibrateOptions {
    /// The RGB camera's model.
    pub rgb_model: ModelKind,
    /// The thermal camera's model.
    pub thermal_model: ModelKind,
    /// After the extrinsics with fixed intrinsics, refine everything jointly (default: on; it
    /// lets the RGB camera's sharper board poses fix the thermal camera's, see the user guide).
    pub joint: bool,
    /// Pairs left out by the user (indices into the detections).
    pub excluded: Vec<usize>,
    /// Outlier and degeneracy thresholds.
    pub solve: SolveOptions,
    /// Depth units per metre written to the file.
    pub depth_scale: f64,
}

impl Default for CalibrateOptions {
    fn default() -> Self {
        Self {
            rgb_model: ModelKind::PlumbBob,
            thermal_model: ModelKind::Fisheye,
            joint: true,
            excluded: Vec::new(),
            solve: SolveOptions::default(),
            depth_scale: crate::align::scene::DEPTH_SCALE,
        }
    }
}

/// Per-corner reprojection errors of one image, pixels (board order), where it was used.
pub type CornerErrors = Option<Vec<f64>>;

/// One pair in the report.
#[derive(Clone, Debug)]
pub struct ViewReport {
    /// The pair's name.
    pub name: String,
    /// The RGB detection: `Ok` or why not.
    pub rgb: Result<(), String>,
    /// The thermal detection.
    pub thermal: Result<(), String>,
    /// Whether the pair went into the extrinsics.
    pub used: bool,
    /// Why it was not used, where it was not.
    pub not_used: Option<String>,
    /// RMS error of the RGB corners, pixels.
    pub rms_rgb_px: Option<f64>,
    /// RMS error of the thermal corners, pixels.
    pub rms_thermal_px: Option<f64>,
    /// RMS over both images in the pair solve, pixels.
    pub rms_stereo_px: Option<f64>,
    /// Per-corner errors of the RGB image (final solution).
    pub rgb_errors: CornerErrors,
    /// Per-corner errors of the thermal image (final solution).
    pub thermal_errors: CornerErrors,
}

/// Whether the thermal camera shows the board's squares the way the RGB camera does.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Polarity {
    /// The squares bright in RGB are bright in thermal (a heated aluminium board).
    AsRgb,
    /// Inverted: the squares dark in RGB are the warm, bright ones (a printed board warmed
    /// before capture). Settled for the whole set by the pairs' agreement.
    Inverted,
    /// Not seen: a board whose half turn looks the same (even `cols + rows`) has no colour
    /// convention to settle.
    NotSeen,
}

impl Polarity {
    /// The JSON and report word.
    pub fn name(self) -> &'static str {
        match self {
            Polarity::AsRgb => "as_rgb",
            Polarity::Inverted => "inverted",
            Polarity::NotSeen => "not_seen",
        }
    }
}

/// The result of a calibration.
#[derive(Clone, Debug)]
pub struct CalibrationReport {
    /// The calibration.
    pub calibration: Calibration,
    /// Per pair.
    pub views: Vec<ViewReport>,
    /// Pairs whose RGB image showed the whole board.
    pub rgb_detected: usize,
    /// Pairs whose thermal image showed the whole board.
    pub thermal_detected: usize,
    /// Pairs used for the extrinsics.
    pub used: usize,
    /// RMS reprojection error of the RGB corners of the pairs used, under the final solution
    /// (the per-view figures' definition: `sqrt(Σ|e|² / N)` over those corners), pixels.
    pub rms_rgb_px: f64,
    /// The same for the thermal corners of the pairs used, pixels.
    pub rms_thermal_px: f64,
    /// RMS of the RGB camera calibrated alone, over every view it used, pixels.
    pub rms_rgb_alone_px: f64,
    /// RMS of the thermal camera calibrated alone, over every view it used, pixels.
    pub rms_thermal_alone_px: f64,
    /// RMS over both cameras in the final pair solve, pixels.
    pub rms_stereo_px: f64,
    /// RMS of the pair solve with both intrinsics fixed (the paper's procedure), pixels.
    pub rms_stereo_fixed_px: f64,
    /// Whether the final solve was joint.
    pub joint: bool,
    /// Which squares the thermal camera shows bright, as the pairs settled it.
    pub thermal_polarity: Polarity,
    /// How the RGB captures were read ([`Detections::rgb_read_as`]).
    pub rgb_read_as: String,
    /// How the thermal captures were read.
    pub thermal_read_as: String,
    /// The options used.
    pub options: CalibrateOptions,
}

/// Solves a calibration from detections.
pub fn solve_detections(
    detections: &Detections,
    options: &CalibrateOptions,
) -> Result<CalibrationReport, CalibrateError> {
    solve_detections_with(detections, options, &Progress::default())
}

/// [`solve_detections`], counting its four solves in `progress` (the RGB camera, the thermal
/// camera, the pair with fixed intrinsics, the joint refinement).
pub fn solve_detections_with(
    detections: &Detections,
    options: &CalibrateOptions,
    progress: &Progress,
) -> Result<CalibrationReport, CalibrateError> {
    progress.set_total(4);
    let board = &detections.board;
    let pick = |f: &dyn Fn(&ViewDetection) -> &Result<BoardCorners, NotFound>| -> Vec<Option<Vec<[f64; 2]>>> {
        detections
            .views
            .iter()
            .enumerate()
            .map(
                |(k, v)| {
                    if options.excluded.contains(&k) { None } else { f(v).as_ref().ok().map(|c| c.points.clone()) }
                },
            )
            .collect()
    };
    let rgb_views = pick(&|v| &v.rgb);
    let thermal_views = pick(&|v| &v.thermal);
    let too_few = |e: SolveError| match e {
        SolveError::TooFewViews { camera, usable } => {
            let mut counts: BTreeMap<String, usize> = BTreeMap::new();
            for (k, v) in detections.views.iter().enumerate() {
                let reason = if options.excluded.contains(&k) {
                    Some("left out".to_owned())
                } else {
                    match camera {
                        "rgb" => v.rgb.as_ref().err().map(|e| format!("RGB: {e}")),
                        "thermal" => v.thermal.as_ref().err().map(|e| format!("thermal: {e}")),
                        _ => v.rgb.as_ref().err().or(v.thermal.as_ref().err()).map(|e| e.to_string()),
                    }
                };
                if let Some(r) = reason {
                    *counts.entry(r).or_default() += 1;
                }
            }
            let mut counts: Vec<(String, usize)> = counts.into_iter().collect();
            counts.sort_by_key(|c| std::cmp::Reverse(c.1));
            let reasons = counts.iter().take(4).map(|(r, n)| format!("{n} x {r}")).collect::<Vec<_>>().join("; ");
            CalibrateError::TooFewViews { camera, usable, views: detections.views.len(), reasons }
        }
        other => CalibrateError::Solve(other),
    };
    let rgb = calibrate_camera("rgb", board, &rgb_views, options.rgb_model, detections.rgb_size, &options.solve)
        .map_err(too_few)?;
    progress.add(1);
    let thermal = calibrate_camera(
        "thermal",
        board,
        &thermal_views,
        options.thermal_model,
        detections.thermal_size,
        &options.solve,
    )
    .map_err(too_few)?;
    // A view dropped from one camera is dropped from the pair too.
    let keep = |views: &[Option<Vec<[f64; 2]>>], solution: &CameraSolution| -> Vec<Option<Vec<[f64; 2]>>> {
        views.iter().enumerate().map(|(k, v)| v.clone().filter(|_| solution.poses.iter().any(|p| p.0 == k))).collect()
    };
    let (rgb_pair_views, thermal_pair_views) = (keep(&rgb_views, &rgb), keep(&thermal_views, &thermal));
    progress.add(1);
    let fixed = calibrate_pair(board, &rgb, &thermal, &rgb_pair_views, &thermal_pair_views, false).map_err(too_few)?;
    progress.add(1);
    let pair = if options.joint {
        calibrate_pair(board, &rgb, &thermal, &rgb_pair_views, &thermal_pair_views, true).map_err(too_few)?
    } else {
        fixed.clone()
    };
    progress.add(1);
    let calibration = Calibration {
        rgb: camera_of(options.rgb_model, &pair.rgb, detections.rgb_size),
        thermal: camera_of(options.thermal_model, &pair.thermal, detections.thermal_size),
        thermal_from_rgb: Extrinsics {
            rotation: *pair.thermal_from_rgb.rotation.matrix(),
            translation: pair.thermal_from_rgb.translation,
        },
        depth_scale: options.depth_scale,
    };
    // Most pairs turned: the camera's polarity, not a misjudged view.
    let thermal_polarity = if !board.half_turn_is_visible() {
        Polarity::NotSeen
    } else if pair.relabelled.len() * 2 > pair.poses.len() {
        Polarity::Inverted
    } else {
        Polarity::AsRgb
    };
    let views = view_reports(detections, options, &rgb, &thermal, &pair, &rgb_pair_views, &thermal_pair_views);
    Ok(CalibrationReport {
        calibration,
        rgb_detected: detections.rgb_detected(),
        thermal_detected: detections.thermal_detected(),
        used: pair.poses.len(),
        rms_rgb_px: pooled_rms(views.iter().filter(|v| v.used).map(|v| &v.rgb_errors)),
        rms_thermal_px: pooled_rms(views.iter().filter(|v| v.used).map(|v| &v.thermal_errors)),
        rms_rgb_alone_px: rgb.rms,
        rms_thermal_alone_px: thermal.rms,
        rms_stereo_px: pair.rms,
        rms_stereo_fixed_px: fixed.rms,
        joint: options.joint,
        thermal_polarity,
        rgb_read_as: detections.rgb_read_as.clone(),
        thermal_read_as: detections.thermal_read_as.clone(),
        views,
        options: options.clone(),
    })
}

/// RMS over the corners of several views' errors.
fn pooled_rms<'a>(views: impl Iterator<Item = &'a CornerErrors>) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for errors in views.flatten() {
        sum += errors.iter().map(|e| e * e).sum::<f64>();
        n += errors.len();
    }
    (sum / n.max(1) as f64).sqrt()
}

fn camera_of(kind: ModelKind, p: &[f64], size: (u32, u32)) -> Camera {
    Camera::new(p[0], p[1], p[2], p[3], kind.model(&p[4..]), size)
}

fn view_reports(
    detections: &Detections,
    options: &CalibrateOptions,
    rgb: &CameraSolution,
    thermal: &CameraSolution,
    pair: &PairSolution,
    rgb_views: &[Option<Vec<[f64; 2]>>],
    thermal_views: &[Option<Vec<[f64; 2]>>],
) -> Vec<ViewReport> {
    let object = detections.board.object_points();
    let errors =
        |kind: ModelKind, intrinsics: &[f64], pose: &crate::align::calibrate::Pose, seen: &[[f64; 2]]| -> Vec<f64> {
            object
                .iter()
                .zip(seen)
                .map(|(p, o)| match solve::project(kind, intrinsics, &pose.apply(p)) {
                    Some(q) => (q[0] - o[0]).hypot(q[1] - o[1]),
                    None => f64::INFINITY,
                })
                .collect()
        };
    let find = |list: &[(usize, f64)], k: usize| list.iter().find(|e| e.0 == k).map(|e| e.1);
    detections
        .views
        .iter()
        .enumerate()
        .map(|(k, v)| {
            let pair_pose = pair.poses.iter().find(|p| p.0 == k).map(|p| p.1);
            let used = pair_pose.is_some();
            let turns = pair.relabelled.iter().find(|r| r.0 == k).map_or(0, |r| r.1);
            let (rgb_errors, thermal_errors) = match pair_pose {
                Some(pose) => (
                    rgb_views[k].as_deref().map(|seen| errors(rgb.kind, &pair.rgb, &pose, seen)),
                    thermal_views[k].as_deref().map(|seen| {
                        let seen = solve::relabel(seen, &detections.board, turns);
                        errors(thermal.kind, &pair.thermal, &pair.thermal_from_rgb.after(&pose), &seen)
                    }),
                ),
                None => (mono_errors(rgb, k, rgb_views, &errors), mono_errors(thermal, k, thermal_views, &errors)),
            };
            let not_used = if used {
                None
            } else if options.excluded.contains(&k) {
                Some("left out".to_owned())
            } else if let Some(e) = find(&rgb.dropped, k) {
                Some(format!("dropped: RGB error {e:.2} px is far above the other views'"))
            } else if let Some(e) = find(&thermal.dropped, k) {
                Some(format!("dropped: thermal error {e:.2} px is far above the other views'"))
            } else if let Some(a) = find(&pair.inconsistent, k) {
                Some(format!("dropped: its RGB and thermal boards disagree with the other pairs by {a:.1}°"))
            } else if v.rgb.is_err() || v.thermal.is_err() {
                Some("the board is not found in both images".to_owned())
            } else {
                Some("not used".to_owned())
            };
            let rms = |e: &CornerErrors| {
                e.as_ref().map(|e| (e.iter().map(|x| x * x).sum::<f64>() / e.len().max(1) as f64).sqrt())
            };
            ViewReport {
                name: v.name.clone(),
                rgb: v.rgb.as_ref().map(|_| ()).map_err(|e| e.to_string()),
                thermal: v.thermal.as_ref().map(|_| ()).map_err(|e| e.to_string()),
                used,
                not_used,
                rms_rgb_px: rms(&rgb_errors),
                rms_thermal_px: rms(&thermal_errors),
                rms_stereo_px: find(&pair.per_view_rms, k),
                rgb_errors,
                thermal_errors,
            }
        })
        .collect()
}

/// Per-corner errors of seen corners under a model, intrinsics and pose.
type ErrorsOf<'a> = dyn Fn(ModelKind, &[f64], &crate::align::calibrate::Pose, &[[f64; 2]]) -> Vec<f64> + 'a;

/// A view's errors under its own camera's solve, where that camera used it.
fn mono_errors(
    solution: &CameraSolution,
    k: usize,
    views: &[Option<Vec<[f64; 2]>>],
    errors: &ErrorsOf<'_>,
) -> CornerErrors {
    let pose = solution.poses.iter().find(|p| p.0 == k)?.1;
    views[k].as_deref().map(|seen| errors(solution.kind, &solution.intrinsics, &pose, seen))
}

impl CalibrationReport {
    /// The errors in one line (the CLI's summary and the Calibration window's): RMS over the pairs
    /// used, each camera alone, and an inverted thermal polarity.
    pub fn errors_line(&self) -> String {
        let polarity = match self.thermal_polarity {
            Polarity::Inverted => "; thermal polarity inverted (the squares dark in RGB are the warm ones)",
            Polarity::AsRgb | Polarity::NotSeen => "",
        };
        format!(
            "{} pairs used · RMS reprojection error over them: RGB {:.3} px, thermal {:.3} px, pair {:.3} px ({}; \
             {:.3} px with each camera's own intrinsics) · each camera alone: RGB {:.3} px, thermal {:.3} px{polarity}",
            self.used,
            self.rms_rgb_px,
            self.rms_thermal_px,
            self.rms_stereo_px,
            if self.joint { "joint refinement" } else { "intrinsics fixed" },
            self.rms_stereo_fixed_px,
            self.rms_rgb_alone_px,
            self.rms_thermal_alone_px,
        )
    }

    /// The cameras in one line: models, focal lengths, principal points and the baseline.
    pub fn cameras_line(&self) -> String {
        let c = &self.calibration;
        format!(
            "RGB {} f = ({:.1}, {:.1}) c = ({:.1}, {:.1}) · thermal {} f = ({:.1}, {:.1}) c = ({:.1}, {:.1}) · baseline {:.1} mm",
            c.rgb.model.name(),
            c.rgb.fx,
            c.rgb.fy,
            c.rgb.cx,
            c.rgb.cy,
            c.thermal.model.name(),
            c.thermal.fx,
            c.thermal.fy,
            c.thermal.cx,
            c.thermal.cy,
            c.thermal_from_rgb.translation.norm() * 1000.0
        )
    }

    /// The figures as JSON (`calibrate --json` and the file's `"quality"`): `views`,
    /// `rgb_detected`, `thermal_detected`, `used`, `rms_rgb_px`, `rms_thermal_px`,
    /// `rms_stereo_px`, `per_view`.
    pub fn quality_json(&self) -> Value {
        let round = |v: f64| (v * 1e4).round() / 1e4;
        let per_view: Vec<Value> = self
            .views
            .iter()
            .map(|v| {
                json!({
                    "name": v.name,
                    "rgb": v.rgb.as_ref().map_or_else(|e| e.clone(), |_| "found".to_owned()),
                    "thermal": v.thermal.as_ref().map_or_else(|e| e.clone(), |_| "found".to_owned()),
                    "used": v.used,
                    "not_used": v.not_used,
                    "rms_rgb_px": v.rms_rgb_px.map(round),
                    "rms_thermal_px": v.rms_thermal_px.map(round),
                    "rms_stereo_px": v.rms_stereo_px.map(round),
                })
            })
            .collect();
        json!({
            "views": self.views.len(),
            "rgb_detected": self.rgb_detected,
            "thermal_detected": self.thermal_detected,
            "used": self.used,
            "rms_rgb_px": round(self.rms_rgb_px),
            "rms_thermal_px": round(self.rms_thermal_px),
            "rms_stereo_px": round(self.rms_stereo_px),
            "rms_stereo_fixed_intrinsics_px": round(self.rms_stereo_fixed_px),
            "rms_rgb_alone_px": round(self.rms_rgb_alone_px),
            "rms_thermal_alone_px": round(self.rms_thermal_alone_px),
            "joint": self.joint,
            "thermal_polarity": self.thermal_polarity.name(),
            "rgb_read_as": self.rgb_read_as,
            "thermal_read_as": self.thermal_read_as,
            "rgb_model": self.options.rgb_model.name(),
            "thermal_model": self.options.thermal_model.name(),
            "per_view": per_view,
        })
    }

    /// The calibration file: the registration's schema plus `"quality"`.
    pub fn file_json(&self) -> String {
        let mut value: Value = serde_json::from_str(&self.calibration.to_json()).unwrap_or(Value::Null);
        if let Value::Object(map) = &mut value {
            map.insert("quality".to_owned(), self.quality_json());
        }
        serde_json::to_string_pretty(&value).unwrap_or_default()
    }

    /// Writes the calibration file atomically; a file that already holds exactly this is left
    /// alone (nothing changes, nothing is written).
    pub fn write(&self, path: &Path) -> Result<(), RasterError> {
        let json = self.file_json();
        if std::fs::read(path).is_ok_and(|old| old == json.as_bytes()) {
            return Ok(());
        }
        raster::write_file_atomic(path, json.as_bytes())
            .map_err(|source| RasterError::Write { path: path.to_owned(), source })
    }
}

/// Detects and solves a capture folder in one call (the CLI and tests).
pub fn calibrate_folder(
    dir: &Path,
    board: &Board,
    options: &CalibrateOptions,
    cancel: &Cancel,
    progress: &Progress,
) -> Result<(Detections, CalibrationReport), CalibrateError> {
    let pairs = scan_captures(dir)?.pairs;
    let detections = detect_all(&pairs, board, cancel, progress)?;
    let report = solve_detections(&detections, options)?;
    Ok((detections, report))
}

#[cfg(test)]
mod tests;
