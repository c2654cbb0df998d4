//! A folder of thermal cameras' own files (FLIR radiometric JPEGs, FFF, SEQ, 16-bit TIFFs) opened
//! as a dataset: one frame per file (per SEQ frame), labels drawn in the visible image's frame
//! where the file has one, the raw thermal shown registered to it by a per-camera-model mapping.
//!
//! The mapping is a homography from visible pixels to thermal pixels. Its default comes from the
//! camera's own picture-in-picture tags (`Real2IR`, `OffsetX`, `OffsetY`: the thermal field of view
//! is the visible image divided by `Real2IR`, centred `Offset` pixels from the visible centre); a
//! user's correction (a shift, a scale) or a mapping made from a calibration file is saved per
//! camera model in the dataset's `rgbt-label.json` under `thermal_camera`, beside the object
//! parameters (emissivity, distance, ...) that override the files' own.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::frame::FrameData;
use super::layout::{DatasetError, FrameEntry};
use crate::base::classes::ClassSet;
use crate::base::raster::{self, Gray8, Gray16, Plane, RasterError};
use crate::thermal::{CameraInfo, CelsiusTable, ObjectOverrides, PipInfo, ThermalError, ThermalFile};

/// File name endings that may hold a thermal camera's file (the content decides).
pub const CAMERA_EXTENSIONS: [&str; 6] = ["jpg", "jpeg", "fff", "seq", "tif", "tiff"];

/// The largest entry a visible-to-thermal mapping may have (a pixel offset of a million frames).
pub const MAX_MAPPING_VALUE: f64 = 1e9;

/// Thermal cameras' formats a camera folder may hold that are not read, with what they are.
pub const UNREAD_CAMERA_FORMATS: [(&str, &str); 6] = [
    ("csq", "FLIR CSQ (a sequence of JPEG-LS compressed frames)"),
    ("fpf", "FLIR Public Format (FPF)"),
    ("is2", "Fluke IS2"),
    ("irb", "InfraTec IRB"),
    ("ravi", "Optris RAVI video"),
    ("ats", "FLIR ResearchIR ATS"),
];

/// What a camera folder reads, for messages about what it skipped.
pub const READ_CAMERA_FORMATS: &str = "FLIR radiometric JPEG, FFF and SEQ, DJI R-JPEG, 16-bit TIFF of raw counts";

/// Where a camera frame comes from: a file, and the frame inside it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CameraSource {
    /// The camera's file.
    pub path: PathBuf,
    /// Frame index inside it (0 except in SEQ files).
    pub frame: usize,
    /// The file holds the visible camera's image.
    pub has_visible: bool,
}

/// Visible pixel -> thermal pixel, as a row-major 3x3 homography on continuous pixel coordinates
/// (pixel `i` spans `[i, i + 1)`), and where it came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraMapping {
    /// Row-major homography: `thermal ~ H * (x, y, 1)`.
    pub visible_to_thermal: [f64; 9],
    /// How it was made: `"tags"`, `"fit"`, `"calibration ..."`, with `", adjusted"` after a nudge.
    pub source: String,
}

impl CameraMapping {
    /// The mapping the camera's picture-in-picture tags give, or (without tags) the thermal image
    /// stretched over the visible one, centred.
    pub fn default_for(pip: Option<&PipInfo>, visible: (u32, u32), thermal: (u32, u32)) -> Self {
        let (vw, vh) = (visible.0 as f64, visible.1 as f64);
        let (tw, th) = (thermal.0 as f64, thermal.1 as f64);
        let (scale_x, scale_y, cx, cy, source) = match pip.filter(|p| p.real2ir.is_finite() && p.real2ir > 0.0) {
            Some(p) => {
                // Thermal field of view in visible pixels: the visible size / Real2IR.
                let (fw, fh) = (vw / p.real2ir, vh / p.real2ir);
                (fw / tw, fh / th, vw / 2.0 + p.offset_x as f64, vh / 2.0 + p.offset_y as f64, "tags")
            }
            None => (vw / tw, vh / th, vw / 2.0, vh / 2.0, "fit"),
        };
        // thermal = (visible - c) / scale + thermal centre.
        Self::affine(1.0 / scale_x, 1.0 / scale_y, tw / 2.0 - cx / scale_x, th / 2.0 - cy / scale_y, source)
    }

    fn affine(ax: f64, ay: f64, bx: f64, by: f64, source: &str) -> Self {
        Self { visible_to_thermal: [ax, 0.0, bx, 0.0, ay, by, 0.0, 0.0, 1.0], source: source.into() }
    }

    /// Where a visible point lands in the thermal image (`None` at the horizon of a homography).
    pub fn thermal_at(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let h = &self.visible_to_thermal;
        let w = h[6] * x + h[7] * y + h[8];
        if w.abs() < 1e-12 || !w.is_finite() {
            return None;
        }
        Some(((h[0] * x + h[1] * y + h[2]) / w, (h[3] * x + h[4] * y + h[5]) / w))
    }

    /// The thermal image moved by `(dx, dy)` visible pixels over the visible one.
    pub fn shifted(&self, dx: f64, dy: f64) -> Self {
        self.then_visible([1.0, 0.0, -dx, 0.0, 1.0, -dy, 0.0, 0.0, 1.0])
    }

    /// The thermal image grown by `factor` about the visible point `(cx, cy)`.
    pub fn scaled(&self, factor: f64, cx: f64, cy: f64) -> Self {
        let f = 1.0 / factor.max(1e-6);
        self.then_visible([f, 0.0, cx - f * cx, 0.0, f, cy - f * cy, 0.0, 0.0, 1.0])
    }

    /// `H * m`: first `m` on the visible point, then this mapping.
    fn then_visible(&self, m: [f64; 9]) -> Self {
        let h = &self.visible_to_thermal;
        let mut out = [0.0; 9];
        for r in 0..3 {
            for c in 0..3 {
                out[r * 3 + c] = (0..3).map(|k| h[r * 3 + k] * m[k * 3 + c]).sum();
            }
        }
        let source = if self.source.ends_with(", adjusted") {
            self.source.clone()
        } else {
            format!("{}, adjusted", self.source)
        };
        Self { visible_to_thermal: out, source }
    }

    /// Checks the numbers (finite, invertible near the image).
    pub fn check(&self) -> Result<(), String> {
        if let Some(v) = self.visible_to_thermal.iter().find(|v| !v.is_finite() || v.abs() > MAX_MAPPING_VALUE) {
            return Err(format!("the mapping has {v}, not a finite number up to {MAX_MAPPING_VALUE:e}"));
        }
        let h = &self.visible_to_thermal;
        let det = h[0] * (h[4] * h[8] - h[5] * h[7]) - h[1] * (h[3] * h[8] - h[5] * h[6])
            + h[2] * (h[3] * h[7] - h[4] * h[6]);
        // NaN (an overflow) fails too.
        if !(det.abs() >= 1e-12 && det.is_finite()) {
            return Err(format!("the mapping is singular (determinant {det:e})"));
        }
        Ok(())
    }
}

/// The `thermal_camera` part of `rgbt-label.json`: mappings per camera model and object
/// parameters for the whole dataset.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSettings {
    /// Saved mapping per camera model (`CameraInfo::model`; `""` for files that name none).
    #[serde(default)]
    pub mappings: BTreeMap<String, CameraMapping>,
    /// Object parameters that replace the files' own.
    #[serde(default)]
    pub object: ObjectOverrides,
}

/// What a camera frame decodes to beyond [`FrameData`]: the camera model and the mapping used.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraFrameInfo {
    /// `CameraInfo::model` (empty when the file names none).
    pub model: String,
    /// The raw thermal image's own size.
    pub thermal_size: (u32, u32),
    /// The mapping used (`None` without a visible image: the frame is the thermal image).
    pub mapping: Option<CameraMapping>,
    /// The file's camera and object parameters (before overrides).
    pub camera: Option<CameraInfo>,
    /// The visible image's declared size, where the file holds one.
    pub visible_size: Option<(u32, u32)>,
    /// Why the frame has no °C, where it has none (a DJI R-JPEG without DJI's library).
    pub no_celsius: Option<String>,
    /// A DJI R-JPEG's own object parameters as DJI's library reads them (where it is loaded),
    /// or why they could not be read; filled by [`camera_frame_info`] only (decoding a frame
    /// does not ask DJI's library for them again).
    pub dji_object: Option<Result<crate::thermal::ObjectParams, String>>,
}

/// The mapping a frame uses: the dataset's saved one for its camera model, else the tags'.
fn mapping_for(
    settings: &CameraSettings,
    model: &str,
    pip: Option<&PipInfo>,
    visible: (u32, u32),
    thermal: (u32, u32),
) -> CameraMapping {
    match settings.mappings.get(model) {
        Some(m) => m.clone(),
        None => CameraMapping::default_for(pip, visible, thermal),
    }
}

fn stem_of(path: &Path) -> String {
    path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
}

/// A warning for each file of `dir` in a thermal format that is not read, naming what is.
fn unread_camera_files(dir: &Path) -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
    let mut found: Vec<(PathBuf, &str)> = entries
        .flatten()
        .map(|e| e.path())
        .filter_map(|p| {
            let ext = p.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase)?;
            let (_, what) = UNREAD_CAMERA_FORMATS.iter().find(|(e, _)| *e == ext)?;
            Some((p, *what))
        })
        .collect();
    found.sort();
    found
        .into_iter()
        .map(|(p, what)| format!("{}: {what} is not read, skipped (read: {READ_CAMERA_FORMATS})", p.display()))
        .collect()
}

/// Lists the camera files of `dir` as frames (labels at `dir/labels/<name>.png`). Files that are
/// not thermal (a plain photo) or that cannot be read become warnings, never a failure.
pub fn list_camera_frames(dir: &Path, split: &str) -> Result<(Vec<FrameEntry>, Vec<String>), DatasetError> {
    use rayon::prelude::*;
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|source| DatasetError::Io { path: dir.to_owned(), source })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            let ext = p.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).unwrap_or_default();
            !name.starts_with('.') && CAMERA_EXTENSIONS.contains(&ext.as_str()) && p.is_file()
        })
        .collect();
    files.sort();
    let mut warnings = unread_camera_files(dir);
    let opened: Vec<Result<ThermalFile, ThermalError>> = files.par_iter().map(|p| ThermalFile::open(p)).collect();
    let labels_dir = dir.join("labels");
    let folders = std::sync::Arc::new(super::FrameFolders::labels_only(&labels_dir));
    let mut frames = Vec::new();
    let mut names: BTreeMap<String, PathBuf> = BTreeMap::new();
    for (path, opened) in files.iter().zip(opened) {
        let file = match opened {
            Ok(f) => f,
            Err(ThermalError::NotThermal { found, .. }) => {
                warnings.push(format!("{}: not a thermal camera's file ({found}), skipped", path.display()));
                continue;
            }
            Err(e) => {
                warnings.push(format!("skipped: {e}"));
                continue;
            }
        };
        warnings.extend(file.warnings.iter().map(|w| format!("{}: {w}", path.display())));
        let stem = stem_of(path);
        let count = file.frame_count();
        for k in 0..count {
            let name = if count == 1 { stem.clone() } else { format!("{stem}_f{k:04}") };
            // Two files with one stem (a.jpg and a.fff) would share a label: the second is named apart.
            let name = if names.contains_key(&name) {
                let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
                format!("{name}_{ext}")
            } else {
                name
            };
            names.insert(name.clone(), path.clone());
            let mut entry = FrameEntry::new(name, split.to_owned(), folders.clone());
            if entry.label_path().is_file() {
                entry = entry.with_file(super::Modality::Labels, false);
            }
            entry.camera = Some(CameraSource { path: path.clone(), frame: k, has_visible: file.has_visible() });
            frames.push(entry);
        }
    }
    Ok((frames, warnings))
}

/// The 8-bit thermal of a registered raw image: counts between the 1st and 99th percentile of the
/// non-hole pixels stretched linearly to 1..=255; holes (0) stay 0.
pub fn stretch_to_8bit(raw: &Gray16) -> Gray8 {
    let Some(window) = crate::render::thermal::percentile_window(raw, 1.0, 99.0) else {
        return Plane::filled(raw.width(), raw.height(), 0);
    };
    let (lo, span) = (window.lo as f32, window.width());
    let px = raw
        .pixels()
        .iter()
        .map(|&v| if v == 0 { 0 } else { (1.0 + 254.0 * ((v as f32 - lo) / span).clamp(0.0, 1.0)).round() as u8 })
        .collect();
    Plane::from_pixels(raw.width(), raw.height(), px).unwrap_or_else(|| Plane::filled(1, 1, 0))
}

/// The raw thermal resampled into a `size` frame through `mapping` (bilinear on counts; pixels whose
/// centre falls outside the thermal image are holes, 0).
pub fn register_raw(raw: &Gray16, mapping: &CameraMapping, size: (u32, u32)) -> Gray16 {
    use rayon::prelude::*;
    let (tw, th) = (raw.width() as usize, raw.height() as usize);
    let src = raw.pixels();
    let mut out = vec![0u16; size.0 as usize * size.1 as usize];
    out.par_chunks_mut(size.0.max(1) as usize).enumerate().for_each(|(y, row)| {
        for (x, o) in row.iter_mut().enumerate() {
            let Some((u, v)) = mapping.thermal_at(x as f64 + 0.5, y as f64 + 0.5) else { continue };
            if !(u >= 0.0 && v >= 0.0 && u < tw as f64 && v < th as f64) {
                continue;
            }
            // Sample positions of pixel centres, clamped at the image's edge.
            let (fx, fy) = ((u - 0.5).clamp(0.0, (tw - 1) as f64), (v - 0.5).clamp(0.0, (th - 1) as f64));
            let (x0, y0) = (fx.floor() as usize, fy.floor() as usize);
            let (x1, y1) = ((x0 + 1).min(tw - 1), (y0 + 1).min(th - 1));
            let (ax, ay) = (fx - x0 as f64, fy - y0 as f64);
            let at = |x: usize, y: usize| src[y * tw + x] as f64;
            let top = at(x0, y0) * (1.0 - ax) + at(x1, y0) * ax;
            let bottom = at(x0, y1) * (1.0 - ax) + at(x1, y1) * ax;
            *o = (top * (1.0 - ay) + bottom * ay).round().clamp(1.0, 65535.0) as u16;
        }
    });
    Plane::from_pixels(size.0, size.1, out).unwrap_or_else(|| Plane::filled(1, 1, 0))
}

/// A camera frame's model, sizes, mapping and parameters, without decoding its visible image
/// (the Thermal camera window's view of a frame).
pub fn camera_frame_info(source: &CameraSource, settings: &CameraSettings) -> Result<CameraFrameInfo, DatasetError> {
    let frame = ThermalFile::open(&source.path)?.read_frame(source.frame)?;
    let model = frame.camera.as_ref().map(|c| c.model.clone()).or_else(|| frame.model.clone()).unwrap_or_default();
    let thermal_size = frame.raw.size();
    let visible_size = frame.embedded.as_ref().map(|e| (e.width, e.height));
    let mapping = visible_size.map(|v| mapping_for(settings, &model, frame.pip.as_ref(), v, thermal_size));
    let no_celsius = frame.no_celsius.clone();
    let dji_object = frame.dji_params(&source.path).map(|p| p.map(|p| p.object()).map_err(|e| e.to_string()));
    Ok(CameraFrameInfo { model, thermal_size, mapping, camera: frame.camera, visible_size, no_celsius, dji_object })
}

/// Decodes a camera frame: the visible image (when the file has one) as RGB, the raw thermal
/// registered into its frame (or as the frame itself), the 8-bit stretch, the °C table and labels.
pub fn load_camera_frame(
    entry: &FrameEntry,
    source: &CameraSource,
    classes: &ClassSet,
    settings: &CameraSettings,
) -> Result<(FrameData, CameraFrameInfo), DatasetError> {
    let path = &source.path;
    let file = ThermalFile::open(path)?;
    let frame = file.read_frame(source.frame)?;
    let model = frame.camera.as_ref().map(|c| c.model.clone()).or_else(|| frame.model.clone()).unwrap_or_default();
    let celsius = frame.celsius_table(path, &settings.object)?.map(Arc::new);
    let thermal_size = frame.raw.size();
    let visible = frame.embedded.as_ref().map(|e| e.decode(path)).transpose()?;
    let (rgb, raw, mapping) = match visible {
        Some(rgb) => {
            let size = rgb.size();
            let mapping = mapping_for(settings, &model, frame.pip.as_ref(), size, thermal_size);
            let registered = register_raw(&frame.raw, &mapping, size);
            (Some(rgb), registered, Some(mapping))
        }
        None => (None, frame.raw, None),
    };
    let (width, height) = raw.size();
    let labels = if entry.labelled {
        let labels = raster::read_labels(&entry.label_path(), classes.max_id())?;
        if labels.size() != (width, height) {
            return Err(DatasetError::SizeMismatch {
                a: path.clone(),
                aw: width,
                ah: height,
                b: entry.label_path(),
                bw: labels.width(),
                bh: labels.height(),
            });
        }
        labels
    } else {
        Plane::filled(width, height, 0)
    };
    let data = FrameData {
        rgb,
        thermal: Some(stretch_to_8bit(&raw)),
        thermal_raw: Some(raw),
        depth: None,
        labels,
        width,
        height,
        celsius,
    };
    let visible_size = data.rgb.as_ref().map(|_| (width, height));
    let no_celsius = frame.no_celsius.clone();
    let info = CameraFrameInfo {
        model,
        thermal_size,
        mapping,
        camera: frame.camera,
        visible_size,
        no_celsius,
        dji_object: None,
    };
    Ok((data, info))
}

/// Centi-kelvin of a temperature for `thermal_celsius/` PNGs: `round((°C + 273.15) * 100)`,
/// clamped to 1..=65535 (0 is kept for holes; 65535 = 382.2 °C and above).
pub fn centikelvin(celsius: f32) -> u16 {
    if !celsius.is_finite() {
        return 0;
    }
    ((celsius as f64 + 273.15) * 100.0).round().clamp(1.0, 65535.0) as u16
}

/// The `thermal_celsius/` plane of a frame: centi-kelvin per pixel, 0 where the raw is a hole.
/// Returns the plane and how many pixels were clipped at 382.2 °C.
pub fn centikelvin_plane(raw: &Gray16, table: &CelsiusTable) -> (Gray16, usize) {
    let mut clipped = 0;
    let px = raw
        .pixels()
        .iter()
        .map(|&v| {
            if v == 0 {
                return 0;
            }
            let c = table.get(v);
            if c.is_finite() && (c as f64 + 273.15) * 100.0 > 65535.0 {
                clipped += 1;
            }
            centikelvin(c)
        })
        .collect();
    (Plane::from_pixels(raw.width(), raw.height(), px).unwrap_or_else(|| Plane::filled(1, 1, 0)), clipped)
}

/// Folder of `import-thermal`'s °C images beside `thermal_raw/`.
pub const CELSIUS_DIR: &str = "thermal_celsius";
/// How `thermal/` is made from the raw counts, as the manifest says it.
pub const STRETCH_NOTE: &str =
    "linear between the 1st and 99th percentile of the frame's non-hole raw counts, to 1..255; 0 = hole";
/// What `thermal_celsius/` holds, as the manifest says it.
pub const CELSIUS_NOTE: &str =
    "16-bit PNG of centi-kelvin: celsius = value / 100 - 273.15; 0 = hole; 65535 = 382.2 °C or hotter";

/// One frame of a converted camera folder, as its manifest records it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImportedFrame {
    /// Frame name (file stem, `_fNNNN` for SEQ frames).
    pub name: String,
    /// The camera file, as given.
    pub source: String,
    /// Frame index in the file.
    pub frame: usize,
    /// Camera model (empty when the file names none).
    pub model: String,
    /// The file's camera and object parameters (JSON, as `thermal-info` prints them).
    pub camera: Option<serde_json::Value>,
    /// The raw thermal image's own size.
    pub thermal_size: (u32, u32),
    /// The frame's size (the visible image's, where there is one).
    pub size: (u32, u32),
    /// The visible-to-thermal mapping used, where there is a visible image.
    pub mapping: Option<CameraMapping>,
    /// Pixels clipped at 382.2 °C in `thermal_celsius/`.
    pub celsius_clipped: usize,
    /// Files written, relative to the output folder.
    pub files: Vec<String>,
}

/// `import-thermal`'s `manifest.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImportManifest {
    /// The camera folder.
    pub source: String,
    /// How `thermal/` was stretched.
    pub thermal_8bit: String,
    /// What `thermal_celsius/` holds.
    pub thermal_celsius: String,
    /// Object parameters that replaced the files' own.
    pub object_overrides: ObjectOverrides,
    /// Every frame, in dataset order.
    pub frames: Vec<ImportedFrame>,
}

/// What an import did.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ImportReport {
    /// Frames converted now.
    pub written: usize,
    /// Frames already complete in the output (resumed), left as they were.
    pub skipped: usize,
    /// Frames that could not be converted, with why.
    pub failed: Vec<String>,
    /// The manifest file.
    pub manifest: PathBuf,
}

/// Options of [`import_camera_folder`].
#[derive(Clone, Debug)]
pub struct ImportOptions {
    /// The split folder written under the output (`train` by default).
    pub split: String,
    /// Convert frames again even when their outputs exist.
    pub overwrite: bool,
}

impl Default for ImportOptions {
    fn default() -> Self {
        Self { split: "train".into(), overwrite: false }
    }
}

/// The files `import-thermal` writes for a frame, relative to the output folder.
fn outputs(split: &str, name: &str, visible: bool, labelled: bool) -> Vec<String> {
    let mut dirs = vec!["thermal", "thermal_raw", CELSIUS_DIR];
    if visible {
        dirs.insert(0, "rgb");
    }
    if labelled {
        dirs.push("labels");
    }
    dirs.into_iter().map(|d| format!("{split}/{d}/{name}.png")).collect()
}

/// Converts one camera frame into PST900 files under `out` (`<split>/rgb/` etc., each atomic).
pub fn write_camera_frame(
    entry: &FrameEntry,
    classes: &ClassSet,
    settings: &CameraSettings,
    out: &Path,
    split: &str,
) -> Result<ImportedFrame, DatasetError> {
    let source = entry.camera.as_ref().ok_or_else(|| DatasetError::NoImage { name: entry.name.clone() })?;
    let (data, info) = load_camera_frame(entry, source, classes, settings)?;
    // Only the folders this frame fills are made: an empty rgb/ would read as missing images.
    let file = |dir: &str| -> Result<PathBuf, DatasetError> {
        let dir = out.join(split).join(dir);
        std::fs::create_dir_all(&dir).map_err(|source| RasterError::Write { path: dir.clone(), source })?;
        Ok(dir.join(format!("{}.png", entry.name)))
    };
    let raw = data.thermal_raw.as_ref().ok_or_else(|| DatasetError::NoImage { name: entry.name.clone() })?;
    if let Some(mapping) = info.mapping.as_ref().filter(|_| raw.pixels().iter().all(|&v| v == 0)) {
        return Err(DatasetError::NoOverlap {
            path: source.path.clone(),
            mapping: mapping.visible_to_thermal,
            origin: mapping.source.clone(),
        });
    }
    // The frame's files are written as a unit: where one write fails, those this call wrote are
    // removed again, so the output never holds a frame with rgb and thermal but no raw.
    let mut written: Vec<PathBuf> = Vec::new();
    let mut clipped = 0;
    let mut write_all = || -> Result<(), DatasetError> {
        let mut save = |dir: &str, write: &dyn Fn(&Path) -> Result<(), RasterError>| -> Result<(), DatasetError> {
            let path = file(dir)?;
            let existed = path.exists();
            write(&path)?;
            if !existed {
                written.push(path);
            }
            Ok(())
        };
        if let Some(rgb) = &data.rgb {
            save("rgb", &|p| raster::save_rgb8(p, rgb))?;
        }
        if let Some(t) = &data.thermal {
            save("thermal", &|p| raster::save_gray8(p, t))?;
        }
        save("thermal_raw", &|p| raster::save_gray16(p, raw))?;
        if let Some(table) = &data.celsius {
            let (plane, n) = centikelvin_plane(raw, table);
            clipped = n;
            save(CELSIUS_DIR, &|p| raster::save_gray16(p, &plane))?;
        }
        if entry.labelled {
            save("labels", &|p| raster::save_labels(p, &data.labels))?;
        }
        Ok(())
    };
    if let Err(e) = write_all() {
        for path in &written {
            let _ = std::fs::remove_file(path);
        }
        return Err(e);
    }
    let mut files = outputs(split, &entry.name, data.rgb.is_some(), entry.labelled);
    if data.celsius.is_none() {
        files.retain(|f| !f.contains(CELSIUS_DIR));
    }
    Ok(ImportedFrame {
        name: entry.name.clone(),
        source: source.path.display().to_string(),
        frame: source.frame,
        model: info.model,
        camera: info.camera.as_ref().and_then(|c| serde_json::to_value(c).ok()),
        thermal_size: info.thermal_size,
        size: (data.width, data.height),
        mapping: info.mapping,
        celsius_clipped: clipped,
        files,
    })
}

/// Whether `file` (a manifest entry) is one of frame `name`'s outputs in `split`: `split/<folder>/name.png`.
fn is_output_of(file: &str, split: &str, name: &str) -> bool {
    let folders = ["rgb", "thermal", "thermal_raw", CELSIUS_DIR, "labels"];
    folders.iter().any(|dir| file == format!("{split}/{dir}/{name}.png"))
        && !Path::new(file).components().any(|c| !matches!(c, std::path::Component::Normal(_)))
}

/// `import-thermal`: writes a PST900-layout dataset under `out` from a folder of camera files
/// (`rgb/` where the files hold a visible image, `thermal/` 8-bit ([`STRETCH_NOTE`]),
/// `thermal_raw/` u16, `thermal_celsius/` ([`CELSIUS_NOTE`]), `labels/` where labelled) and a
/// `manifest.json` of the source files and their camera parameters. Frames whose outputs all exist
/// are skipped (an interrupted import resumes), unless `overwrite`.
pub fn import_camera_folder(
    dataset: &super::Dataset,
    out: &Path,
    options: &ImportOptions,
    cancel: &crate::base::jobs::Cancel,
    progress: &crate::base::jobs::Progress,
) -> Result<ImportReport, DatasetError> {
    use rayon::prelude::*;
    if dataset.format() != super::Format::Camera {
        return Err(DatasetError::UnknownLayout { path: dataset.root().to_owned() });
    }
    let split = options.split.as_str();
    if split.is_empty() || split.contains(['/', '\\']) || split == "." || split == ".." {
        return Err(DatasetError::Io {
            path: out.join(split),
            source: std::io::Error::new(std::io::ErrorKind::InvalidInput, "a split is one folder name"),
        });
    }
    let manifest_path = out.join("manifest.json");
    let previous: BTreeMap<String, ImportedFrame> =
        crate::base::files::read_bounded_text(&manifest_path, crate::base::files::MAX_SMALL_FILE)
            .ok()
            .and_then(|t| serde_json::from_str::<ImportManifest>(&t).ok())
            .map(|m| m.frames.into_iter().map(|f| (f.name.clone(), f)).collect())
            .unwrap_or_default();
    let settings = &dataset.config().thermal_camera;
    let frames = dataset.frames();
    progress.set_total(frames.len() as u64);
    let results: Vec<Result<(ImportedFrame, bool), String>> = frames
        .par_iter()
        .map(|entry| {
            // Complete: the manifest lists the frame, every file it lists is there, and the frame's
            // label state has not changed since.
            // A manifest entry whose files are not this frame's outputs inside OUT (an edited or
            // hostile manifest) is not trusted: the frame is converted again.
            let done = !options.overwrite
                && previous.get(&entry.name).is_some_and(|p| {
                    let labels = format!("{split}/labels/{}.png", entry.name);
                    p.files.iter().all(|f| is_output_of(f, split, &entry.name) && out.join(f).is_file())
                        && p.files.contains(&labels) == entry.labelled
                });
            let result = if done {
                Ok((previous[&entry.name].clone(), false))
            } else if cancel.is_cancelled() {
                Err(format!("{}: cancelled", entry.name))
            } else {
                write_camera_frame(entry, dataset.classes(), settings, out, split)
                    .map(|f| (f, true))
                    .map_err(|e| format!("{}: {e}", entry.name))
            };
            progress.add(1);
            result
        })
        .collect();
    let mut report = ImportReport { manifest: manifest_path.clone(), ..ImportReport::default() };
    let mut written_frames = Vec::new();
    for r in results {
        match r {
            Ok((f, fresh)) => {
                if fresh {
                    report.written += 1;
                } else {
                    report.skipped += 1;
                }
                written_frames.push(f);
            }
            Err(e) => report.failed.push(e),
        }
    }
    let manifest = ImportManifest {
        source: dataset.root().display().to_string(),
        thermal_8bit: STRETCH_NOTE.into(),
        thermal_celsius: CELSIUS_NOTE.into(),
        object_overrides: settings.object,
        frames: written_frames,
    };
    let write_err = |source: std::io::Error| DatasetError::ConfigWrite { path: manifest_path.clone(), source };
    std::fs::create_dir_all(out).map_err(write_err)?;
    let text = serde_json::to_string_pretty(&manifest).map_err(|e| write_err(std::io::Error::other(e)))?;
    raster::write_file_atomic(&manifest_path, format!("{text}\n").as_bytes()).map_err(write_err)?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pip(real2ir: f64, ox: i16, oy: i16) -> PipInfo {
        PipInfo { real2ir, offset_x: ox, offset_y: oy, pip_x1: 0, pip_x2: 0, pip_y1: 0, pip_y2: 0 }
    }

    #[test]
    fn the_tags_put_the_thermal_field_of_view_where_flir_says() {
        // Visible 640x480, thermal 80x60, Real2IR 1.25: the thermal spans 512x384 visible pixels
        // centred 10 px right of and 5 px above the visible centre.
        let m = CameraMapping::default_for(Some(&pip(1.25, 10, -5)), (640, 480), (80, 60));
        assert_eq!(m.source, "tags");
        let (cx, cy) = (330.0, 235.0);
        let (u, v) = m.thermal_at(cx, cy).unwrap();
        assert!((u - 40.0).abs() < 1e-9 && (v - 30.0).abs() < 1e-9, "{u} {v}");
        let (u, v) = m.thermal_at(cx - 256.0, cy - 192.0).unwrap();
        assert!(u.abs() < 1e-9 && v.abs() < 1e-9, "{u} {v}");
        // Without tags the thermal covers the visible frame.
        let fit = CameraMapping::default_for(None, (640, 480), (80, 60));
        assert_eq!(fit.thermal_at(640.0, 480.0).unwrap(), (80.0, 60.0));
        assert_eq!(fit.source, "fit");
    }

    #[test]
    fn shift_and_scale_move_the_thermal_over_the_visible() {
        let m = CameraMapping::default_for(None, (100, 100), (50, 50));
        let moved = m.shifted(4.0, -2.0);
        // What was at visible (10, 10) is now at (14, 8).
        let a = m.thermal_at(10.0, 10.0).unwrap();
        let b = moved.thermal_at(14.0, 8.0).unwrap();
        assert!((a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12);
        assert_eq!(moved.source, "fit, adjusted");
        assert_eq!(moved.shifted(1.0, 0.0).source, "fit, adjusted");
        let grown = m.scaled(2.0, 50.0, 50.0);
        let c = grown.thermal_at(70.0, 50.0).unwrap();
        let d = m.thermal_at(60.0, 50.0).unwrap();
        assert!((c.0 - d.0).abs() < 1e-12);
        assert!(m.check().is_ok());
        let mut bad = m.clone();
        bad.visible_to_thermal = [0.0; 9];
        assert!(bad.check().is_err());
    }

    #[test]
    fn registration_resamples_and_leaves_holes_outside() {
        let raw = Plane::from_pixels(2, 1, vec![100u16, 300]).unwrap();
        // The thermal covers the middle half of a 8x2 visible frame.
        let m = CameraMapping::affine(0.5, 0.5, -1.0, 0.0, "test");
        let out = register_raw(&raw, &m, (8, 4));
        assert_eq!(out.row(0), &[0, 0, 100, 150, 250, 300, 0, 0]);
        assert_eq!(out.row(1), out.row(0));
        assert_eq!(out.row(2), &[0; 8], "below the thermal image");
        let t8 = stretch_to_8bit(&out);
        assert_eq!(t8.row(0)[0], 0, "holes stay holes");
        assert_eq!((t8.row(0)[2], t8.row(0)[5]), (1, 255));
    }

    #[test]
    fn centikelvin_keeps_holes_and_clips() {
        assert_eq!(centikelvin(0.0), 27315);
        assert_eq!(centikelvin(-273.15), 1, "0 is kept for holes");
        assert_eq!(centikelvin(500.0), 65535);
        assert_eq!(centikelvin(f32::NAN), 0);
    }
}
