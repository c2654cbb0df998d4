//! A folder of capture pairs end to end: pairing `rgb/<name>.png` with `thermal/<name>.png`,
//! reading and checking them, finding the board in both images of every pair (in parallel, with
//! progress and cancel), solving both cameras and the pair, and the report and calibration file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde_json::{Value, json};

use crate::align::calib::{Calibration, Extrinsics};
use crate::align::calibrate::board::Board;
use crate::align::calibrate::detect::{BoardCorners, CornerFinder, NotFound, thermal_to_gray8};
use crate::align::calibrate::solve::{
    self, CameraSolution, ModelKind, PairSolution, SolveError, SolveOptions, calibrate_camera, calibrate_pair,
};
use crate::align::camera::Camera;
use crate::base::jobs::{Cancel, Progress};
use crate::base::raster::{self, Gray8, Plane, RasterError};

/// Most capture pairs a folder may hold.
pub const MAX_VIEWS: usize = 500;

/// Why a capture folder cannot be calibrated. Each names the files or the reason.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    /// The folder lacks `rgb/` or `thermal/`.
    #[error("{dir} must hold rgb/ and thermal/ folders of capture pairs ({missing} is missing)")]
    Layout {
        /// The folder.
        dir: PathBuf,
        /// The missing sub-folder.
        missing: &'static str,
    },
    /// A folder cannot be listed.
    #[error("cannot list {dir}: {source}")]
    List {
        /// The folder.
        dir: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// Files without a partner.
    #[error("unpaired captures (each rgb/<name>.png needs thermal/<name>.png and back): {}", .files.join(", "))]
    Unpaired {
        /// The unpaired files, relative to the folder.
        files: Vec<String>,
    },
    /// No pairs at all.
    #[error("{dir} holds no capture pairs (rgb/<name>.png with thermal/<name>.png)")]
    Empty {
        /// The folder.
        dir: PathBuf,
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

/// One capture pair on disk.
#[derive(Clone, Debug, PartialEq)]
pub struct CapturePair {
    /// The common file stem.
    pub name: String,
    /// `rgb/<name>.png`.
    pub rgb: PathBuf,
    /// `thermal/<name>.png`.
    pub thermal: PathBuf,
}

/// Lists the capture pairs of `dir`, sorted by name. Unpaired files are an error naming them all.
pub fn scan_captures(dir: &Path) -> Result<Vec<CapturePair>, CalibrateError> {
    let list = |sub: &'static str| -> Result<BTreeMap<String, PathBuf>, CalibrateError> {
        let folder = dir.join(sub);
        if !folder.is_dir() {
            return Err(CalibrateError::Layout { dir: dir.to_owned(), missing: sub });
        }
        let entries =
            std::fs::read_dir(&folder).map_err(|source| CalibrateError::List { dir: folder.clone(), source })?;
        let mut files = BTreeMap::new();
        for entry in entries {
            let entry = entry.map_err(|source| CalibrateError::List { dir: folder.clone(), source })?;
            let path = entry.path();
            let is_png = path.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("png"));
            if is_png && let Some(stem) = path.file_stem().and_then(|s| s.to_str()) {
                files.insert(stem.to_owned(), path);
            }
        }
        Ok(files)
    };
    let rgb = list("rgb")?;
    let thermal = list("thermal")?;
    let mut unpaired: Vec<String> =
        rgb.keys().filter(|k| !thermal.contains_key(*k)).map(|k| format!("rgb/{k}.png")).collect();
    unpaired.extend(thermal.keys().filter(|k| !rgb.contains_key(*k)).map(|k| format!("thermal/{k}.png")));
    if !unpaired.is_empty() {
        return Err(CalibrateError::Unpaired { files: unpaired });
    }
    if rgb.is_empty() {
        return Err(CalibrateError::Empty { dir: dir.to_owned() });
    }
    if rgb.len() > MAX_VIEWS {
        return Err(CalibrateError::TooMany { dir: dir.to_owned(), count: rgb.len() });
    }
    Ok(rgb
        .into_iter()
        .map(|(name, rgb_path)| {
            let thermal_path = thermal[&name].clone();
            CapturePair { name, rgb: rgb_path, thermal: thermal_path }
        })
        .collect())
}

/// The images of one pair as the detector reads them: RGB as grey, thermal as 8-bit (raw 16-bit
/// stretched to its own range).
#[derive(Clone, Debug)]
pub struct PairImages {
    /// RGB as 8-bit grey.
    pub rgb: Gray8,
    /// Thermal as 8-bit grey.
    pub thermal: Gray8,
}

/// Reads one pair: RGB must be 8-bit RGB, RGBA or grey; thermal 8-bit or 16-bit grey.
pub fn read_pair(pair: &CapturePair) -> Result<PairImages, CalibrateError> {
    let (_, _, color) = raster::read_png_header(&pair.rgb)?;
    let rgb = match color {
        image::ColorType::L8 => raster::read_gray8(&pair.rgb)?,
        _ => {
            let colour = raster::read_rgb8(&pair.rgb)?;
            let pixels = colour
                .pixels()
                .iter()
                .map(|p| ((p[0] as u32 * 77 + p[1] as u32 * 150 + p[2] as u32 * 29 + 128) >> 8) as u8)
                .collect();
            Plane::from_pixels(colour.width(), colour.height(), pixels).unwrap_or_else(|| Plane::filled(1, 1, 0))
        }
    };
    let (_, _, color) = raster::read_png_header(&pair.thermal)?;
    let thermal = match color {
        image::ColorType::L16 => thermal_to_gray8(&raster::read_gray16(&pair.thermal)?),
        image::ColorType::L8 => raster::read_gray8(&pair.thermal)?,
        other => {
            return Err(RasterError::Format {
                path: pair.thermal.clone(),
                found: raster::describe_color(other),
                expected: "8-bit or 16-bit grey (thermal)",
            }
            .into());
        }
    };
    Ok(PairImages { rgb, thermal })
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
    type Found = (ViewDetection, (u32, u32), (u32, u32));
    let found: Vec<Result<Found, CalibrateError>> = pairs
        .par_iter()
        .map(|pair| {
            if cancel.is_cancelled() {
                return Err(CalibrateError::Cancelled);
            }
            let images = read_pair(pair)?;
            let rgb = CornerFinder::for_size(images.rgb.size()).find(&images.rgb, board);
            let thermal = CornerFinder::for_size(images.thermal.size()).find(&images.thermal, board);
            progress.add(1);
            Ok((ViewDetection { name: pair.name.clone(), rgb, thermal }, images.rgb.size(), images.thermal.size()))
        })
        .collect();
    let mut views = Vec::with_capacity(pairs.len());
    let (mut rgb_size, mut thermal_size) = (None, None);
    for (pair, result) in pairs.iter().zip(found) {
        let (view, rs, ts) = result?;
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
    })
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
    /// RMS reprojection error of the RGB camera's own solve, pixels.
    pub rms_rgb_px: f64,
    /// RMS reprojection error of the thermal camera's own solve, pixels.
    pub rms_thermal_px: f64,
    /// RMS over both cameras in the final pair solve, pixels.
    pub rms_stereo_px: f64,
    /// RMS of the pair solve with both intrinsics fixed (the paper's procedure), pixels.
    pub rms_stereo_fixed_px: f64,
    /// Whether the final solve was joint.
    pub joint: bool,
    /// The options used.
    pub options: CalibrateOptions,
}

/// Solves a calibration from detections.
pub fn solve_detections(
    detections: &Detections,
    options: &CalibrateOptions,
) -> Result<CalibrationReport, CalibrateError> {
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
    let fixed = calibrate_pair(board, &rgb, &thermal, &rgb_pair_views, &thermal_pair_views, false).map_err(too_few)?;
    let pair = if options.joint {
        calibrate_pair(board, &rgb, &thermal, &rgb_pair_views, &thermal_pair_views, true).map_err(too_few)?
    } else {
        fixed.clone()
    };
    let calibration = Calibration {
        rgb: camera_of(options.rgb_model, &pair.rgb, detections.rgb_size),
        thermal: camera_of(options.thermal_model, &pair.thermal, detections.thermal_size),
        thermal_from_rgb: Extrinsics {
            rotation: *pair.thermal_from_rgb.rotation.matrix(),
            translation: pair.thermal_from_rgb.translation,
        },
        depth_scale: options.depth_scale,
    };
    let views = view_reports(detections, options, &rgb, &thermal, &pair, &rgb_pair_views, &thermal_pair_views);
    Ok(CalibrationReport {
        calibration,
        rgb_detected: detections.rgb_detected(),
        thermal_detected: detections.thermal_detected(),
        used: pair.poses.len(),
        rms_rgb_px: rgb.rms,
        rms_thermal_px: thermal.rms,
        rms_stereo_px: pair.rms,
        rms_stereo_fixed_px: fixed.rms,
        joint: options.joint,
        views,
        options: options.clone(),
    })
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
            "joint": self.joint,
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

    /// Writes the calibration file atomically.
    pub fn write(&self, path: &Path) -> Result<(), RasterError> {
        raster::write_file_atomic(path, self.file_json().as_bytes())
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
    let pairs = scan_captures(dir)?;
    let detections = detect_all(&pairs, board, cancel, progress)?;
    let report = solve_detections(&detections, options)?;
    Ok((detections, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::align::calibrate::board::BoardSize;
    use crate::align::calibrate::synth::CaptureSet;

    fn run(
        dir: &Path,
        board: &Board,
        options: &CalibrateOptions,
    ) -> Result<(Detections, CalibrationReport), CalibrateError> {
        calibrate_folder(dir, board, options, &Cancel::new(), &Progress::default())
    }

    #[test]
    fn rendered_captures_calibrate_to_the_true_rig_and_the_file_reads_back() {
        let board = Board::new(BoardSize { cols: 9, rows: 6 }, 0.05).unwrap();
        let set = CaptureSet::session(board, 18, 21);
        let dir = tempfile::tempdir().unwrap();
        set.write(dir.path()).unwrap();
        let t0 = std::time::Instant::now();
        let (detections, report) = run(dir.path(), &board, &CalibrateOptions::default()).unwrap();
        eprintln!("detect + solve: {:?}", t0.elapsed());
        let reasons: Vec<String> = detections
            .views
            .iter()
            .flat_map(|v| {
                [v.rgb.as_ref().err(), v.thermal.as_ref().err()]
                    .into_iter()
                    .flatten()
                    .map(|e| format!("{}: {e}", v.name))
                    .collect::<Vec<_>>()
            })
            .collect();
        assert_eq!((detections.rgb_detected(), detections.thermal_detected()), (18, 18), "{reasons:?}");
        assert_eq!(report.used, 18);
        let landing = solve::landing_difference(&set.rig, &report.calibration, &[0.7, 1.5, 3.0, 6.0], 16);
        eprintln!(
            "{landing:?}; rms rgb {} thermal {} stereo {} fixed {}",
            report.rms_rgb_px, report.rms_thermal_px, report.rms_stereo_px, report.rms_stereo_fixed_px
        );
        assert!(landing.count > 5000);
        // RGB pixels land within a tenth of a thermal pixel (rms) of where the truth puts them.
        assert!(landing.rms < 0.1 && landing.p99 < 0.4 && landing.max < 1.0, "{landing:?}");
        let path = dir.path().join("calib.json");
        report.write(&path).unwrap();
        let back = Calibration::read(&path).unwrap();
        assert_eq!(back.rgb.size, (1280, 720));
        assert_eq!(back.thermal.size, (320, 256));
        let quality: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        for key in [
            "views",
            "rgb_detected",
            "thermal_detected",
            "used",
            "rms_rgb_px",
            "rms_thermal_px",
            "rms_stereo_px",
            "per_view",
        ] {
            assert!(quality["quality"].get(key).is_some(), "{key}");
        }
        assert_eq!(quality["quality"]["per_view"].as_array().unwrap().len(), 18);
    }

    #[test]
    fn bad_folders_are_refused_with_the_files_named() {
        let board = Board::new(BoardSize { cols: 9, rows: 6 }, 0.05).unwrap();
        let mut set = CaptureSet::session(board, 4, 8);
        let dir = tempfile::tempdir().unwrap();
        set.thermal_16bit = true;
        set.write(dir.path()).unwrap();
        // 16-bit raw thermal is read and stretched.
        let pairs = scan_captures(dir.path()).unwrap();
        assert_eq!(pairs.len(), 4);
        let found = detect_all(&pairs, &board, &Cancel::new(), &Progress::default()).unwrap();
        assert_eq!(
            found.thermal_detected(),
            4,
            "{:?}",
            found.views.iter().map(|v| v.thermal.as_ref().err()).collect::<Vec<_>>()
        );
        // The wrong board size: every view says what it saw.
        let wrong = Board::new(BoardSize { cols: 8, rows: 6 }, 0.05).unwrap();
        let err = run(dir.path(), &wrong, &CalibrateOptions::default()).unwrap_err().to_string();
        assert!(err.contains("a complete 9x6 grid is seen, but the board is 8x6"), "{err}");
        // Fewer than three usable views.
        let options = CalibrateOptions { excluded: vec![0, 1], ..CalibrateOptions::default() };
        let err = run(dir.path(), &board, &options).unwrap_err().to_string();
        assert!(err.contains("found in 2 of 4") && err.contains("left out"), "{err}");
        // Unpaired.
        std::fs::copy(dir.path().join("rgb/view_00.png"), dir.path().join("rgb/extra.png")).unwrap();
        let err = scan_captures(dir.path()).unwrap_err().to_string();
        assert!(err.contains("rgb/extra.png"), "{err}");
        std::fs::remove_file(dir.path().join("rgb/extra.png")).unwrap();
        // A truncated image and a 16-bit RGB image.
        let bytes = std::fs::read(dir.path().join("rgb/view_01.png")).unwrap();
        std::fs::write(dir.path().join("rgb/view_01.png"), &bytes[..bytes.len() / 3]).unwrap();
        let err = run(dir.path(), &board, &CalibrateOptions::default()).unwrap_err().to_string();
        assert!(err.contains("view_01.png"), "{err}");
        let rgb16: image::ImageBuffer<image::Rgb<u16>, Vec<u16>> =
            image::ImageBuffer::from_fn(4, 4, |x, _| image::Rgb([x as u16; 3]));
        rgb16.save(dir.path().join("thermal/view_01.png")).unwrap();
        std::fs::write(dir.path().join("rgb/view_01.png"), &bytes).unwrap();
        let err = run(dir.path(), &board, &CalibrateOptions::default()).unwrap_err().to_string();
        assert!(err.contains("thermal/view_01.png") && err.contains("16-bit RGB"), "{err}");
        // Sizes differ between captures of one camera.
        raster::save_gray8(&dir.path().join("thermal/view_01.png"), &Plane::filled(100, 80, 7)).unwrap();
        let err = run(dir.path(), &board, &CalibrateOptions::default()).unwrap_err().to_string();
        assert!(err.contains("view_01.png is 100x80, but the other thermal captures are 320x256"), "{err}");
    }
}
