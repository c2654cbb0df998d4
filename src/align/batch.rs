//! `register-dataset`: registers every frame of a PST900-layout dataset whose split also holds
//! `thermal_native/` (and optionally `thermal_raw_native/`), writing `thermal/` and `thermal_raw/`.
//! Frames whose outputs exist are skipped (a run resumes where a killed one stopped: every file is
//! written atomically), nothing is overwritten unless asked, shards split a run across machines,
//! and a frame that fails is reported while the run goes on.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use rayon::prelude::*;

use super::calib::Calibration;
use super::nudge::Nudge;

use super::register::{RayTable, RegisterError, RegisterOptions, RegistrationMap, check_size};
use crate::base::jobs::{Cancel, Progress};
use crate::base::raster;
use crate::dataset::{Dataset, FrameEntry};

/// The folder of a split that holds thermal in the thermal camera's own frame.
pub const THERMAL_NATIVE: &str = "thermal_native";
/// The folder of a split that holds raw 16-bit thermal in the thermal camera's own frame.
pub const THERMAL_RAW_NATIVE: &str = "thermal_raw_native";

/// The calibration file a dataset keeps at its root: `register-dataset` uses it when no
/// `--calib` is given, and the GUI's alignment correction reads it.
pub const DATASET_CALIBRATION_FILE: &str = "calibration.json";

/// Options of a dataset registration run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DatasetRunOptions {
    /// Replace registered files that exist (else a frame with all its outputs is skipped and an
    /// existing output is never touched).
    pub overwrite: bool,
    /// `(i, n)`: only every n-th registrable frame starting at i (0-based).
    pub shard: Option<(usize, usize)>,
    /// Occlusion tolerance.
    pub register: RegisterOptions,
}

/// What a dataset registration run did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DatasetRunReport {
    /// Frames registered (at least one file written).
    pub registered: usize,
    /// Frames skipped because every output existed.
    pub skipped: usize,
    /// Frames registered with a per-frame nudge from their review record.
    pub nudged: usize,
    /// Frames with no native thermal (nothing to register).
    pub without_native: usize,
    /// `split/name: error` for each failure (the run goes on).
    pub failed: Vec<String>,
    /// The run was cancelled before the end.
    pub cancelled: bool,
}

/// One frame's native inputs and registered outputs.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameJob {
    /// `split/name`, for messages.
    pub label: String,
    /// Index of the frame in the dataset.
    pub index: usize,
    /// Colour image (its size is checked).
    pub rgb: Option<PathBuf>,
    /// Depth aligned to RGB.
    pub depth: Option<PathBuf>,
    /// Native thermal, 8-bit (or 16-bit) in the thermal camera's frame, and where it goes.
    pub thermal: Option<(PathBuf, PathBuf)>,
    /// Native raw 16-bit thermal and where it goes.
    pub thermal_raw: Option<(PathBuf, PathBuf)>,
}

impl FrameJob {
    /// The outputs that do not exist yet.
    fn missing_outputs(&self) -> usize {
        [&self.thermal, &self.thermal_raw].into_iter().flatten().filter(|(_, out)| !out.exists()).count()
    }
}

/// The native thermal files of a frame, if its split has them: `(thermal, thermal_raw)`.
pub fn native_files(dataset: &Dataset, entry: &FrameEntry) -> (Option<PathBuf>, Option<PathBuf>) {
    let split = dataset.root().join(&entry.split);
    let find = |folder: &str| {
        let p = split.join(folder).join(format!("{}.png", entry.name));
        p.is_file().then_some(p)
    };
    (find(THERMAL_NATIVE), find(THERMAL_RAW_NATIVE))
}

/// The job of frame `index`, `None` when it has no native thermal (or there is no such frame).
pub fn frame_job(dataset: &Dataset, index: usize) -> Option<FrameJob> {
    let entry = dataset.frames().get(index)?;
    let (thermal, raw) = native_files(dataset, entry);
    if thermal.is_none() && raw.is_none() {
        return None;
    }
    let split = dataset.root().join(&entry.split);
    let out = |folder: &str| split.join(folder).join(format!("{}.png", entry.name));
    Some(FrameJob {
        label: format!("{}/{}", entry.split, entry.name),
        index,
        rgb: entry.rgb(),
        depth: entry.depth(),
        thermal: thermal.map(|t| (t, out("thermal"))),
        thermal_raw: raw.map(|t| (t, out("thermal_raw"))),
    })
}

/// The jobs of every frame with native thermal, in dataset order, and how many frames have none.
pub fn frame_jobs(dataset: &Dataset) -> (Vec<FrameJob>, usize) {
    let jobs: Vec<FrameJob> = (0..dataset.frames().len()).filter_map(|i| frame_job(dataset, i)).collect();
    let without = dataset.frames().len() - jobs.len();
    (jobs, without)
}

/// The latest modification time of the folders registration writes into (each split's
/// `thermal/` and `thermal_raw/`): it changes when a file is added or replaced there (an atomic
/// save renames into the folder), so the GUI can see what a `register-dataset` run wrote.
pub fn outputs_stamp(dataset: &Dataset) -> Option<std::time::SystemTime> {
    dataset
        .splits()
        .iter()
        .flat_map(|split| ["thermal", "thermal_raw"].map(|sub| dataset.root().join(split).join(sub)))
        .filter_map(|dir| std::fs::metadata(dir).and_then(|m| m.modified()).ok())
        .max()
}

/// Registers every frame of `dataset` with native thermal (see the module). `nudge_for` gives the
/// per-frame nudge saved with a frame's review (identity where none). Frames run in parallel;
/// `progress` counts frames.
pub fn register_dataset(
    dataset: &Dataset,
    calib: &Calibration,
    options: &DatasetRunOptions,
    nudge_for: &(dyn Fn(usize) -> Nudge + Sync),
    cancel: &Cancel,
    progress: &Progress,
) -> DatasetRunReport {
    let (jobs, without_native) = frame_jobs(dataset);
    let chosen: Vec<FrameJob> = match options.shard {
        Some((i, n)) if n > 0 => jobs.into_iter().enumerate().filter(|(k, _)| k % n == i).map(|(_, j)| j).collect(),
        _ => jobs,
    };
    let mut report = DatasetRunReport { without_native, ..DatasetRunReport::default() };
    let (todo, done): (Vec<FrameJob>, Vec<FrameJob>) =
        chosen.into_iter().partition(|j| options.overwrite || j.missing_outputs() > 0);
    report.skipped = done.len();
    progress.set_total((todo.len() + done.len()) as u64);
    progress.add(done.len() as u64);
    // Built by the first frame whose size matches the calibration's: a size only declared (65535 x
    // 65535 in a 500-byte file) never allocates its table.
    let rays = OnceLock::new();
    let results: Vec<(bool, Result<(), String>)> = todo
        .par_iter()
        .map(|job| {
            if cancel.is_cancelled() {
                return (false, Err(String::new()));
            }
            let nudge = nudge_for(job.index);
            let result = if nudge.is_identity() {
                register_frame(calib, &rays, job, options)
            } else {
                let nudged = nudge.apply(calib);
                register_frame(&nudged, &OnceLock::new(), job, options)
            };
            progress.add(1);
            (!nudge.is_identity(), result.map_err(|e| format!("{}: {e}", job.label)))
        })
        .collect();
    for (nudged, result) in results {
        match result {
            Ok(()) => {
                report.registered += 1;
                report.nudged += usize::from(nudged);
            }
            Err(e) if e.is_empty() => report.cancelled = true,
            Err(e) => report.failed.push(e),
        }
    }
    report
}

/// Re-registers frame `index` of `dataset` with `calib` (a nudged calibration, say), replacing its
/// registered thermal: the GUI's and `align-nudge --apply`'s "apply this correction". Returns the
/// files written, for messages.
pub fn register_one(dataset: &Dataset, index: usize, calib: &Calibration) -> Result<String, RegisterError> {
    let label = dataset.frames().get(index).map_or_else(String::new, |f| format!("{}/{}", f.split, f.name));
    let job = frame_job(dataset, index)
        .ok_or_else(|| RegisterError::Missing { what: format!("{label}: {THERMAL_NATIVE}/") })?;
    let options = DatasetRunOptions { overwrite: true, ..DatasetRunOptions::default() };
    register_frame(calib, &OnceLock::new(), &job, &options).map_err(|e| match e {
        RegisterError::Missing { what } => RegisterError::Missing { what: format!("{label}: {what}") },
        other => other,
    })?;
    let written: Vec<String> =
        [&job.thermal, &job.thermal_raw].into_iter().flatten().map(|(_, out)| out.display().to_string()).collect();
    Ok(written.join(", "))
}

/// Registers one frame: reads and checks everything first, then writes each missing output (or
/// every output when overwriting) atomically.
fn register_frame(
    calib: &Calibration,
    rays: &OnceLock<RayTable>,
    job: &FrameJob,
    options: &DatasetRunOptions,
) -> Result<(), RegisterError> {
    let name = |p: &Path| p.display().to_string();
    // The caller puts the frame's name before the error.
    let rgb = job.rgb.as_deref().ok_or_else(|| RegisterError::Missing { what: "rgb/".into() })?;
    let depth_path = job.depth.as_deref().ok_or_else(|| RegisterError::Missing { what: "depth/".into() })?;
    let (rw, rh, _) = raster::read_png_header(rgb)?;
    check_size(&name(rgb), (rw, rh), "the calibration's rgb.size", calib.rgb.size)?;
    // Every thermal input at the calibration's thermal size before the map's buffers are sized by it.
    for (input, _) in [&job.thermal, &job.thermal_raw].into_iter().flatten() {
        let (tw, th, _) = raster::read_png_header(input)?;
        check_size(&name(input), (tw, th), "the calibration's thermal.size", calib.thermal.size)?;
    }
    let (dw, dh, _) = raster::read_png_header(depth_path)?;
    check_size(&name(depth_path), (dw, dh), &name(rgb), (rw, rh))?;
    let depth = raster::read_gray16(depth_path)?;
    let rays = rays.get_or_init(|| RayTable::new(&calib.rgb));
    let map = RegistrationMap::build(calib, rays, &depth, &name(depth_path), &options.register)?;
    let wanted = |out: &Path| options.overwrite || !out.exists();
    let mut writes: Vec<Box<dyn FnOnce() -> Result<(), RegisterError>>> = Vec::new();
    if let Some((input, out)) = job.thermal.clone().filter(|(_, out)| wanted(out)) {
        if raster::read_png_header(&input)?.2 == image::ColorType::L16 {
            let img = map.apply_u16(&raster::read_gray16(&input)?, &name(&input))?;
            writes.push(Box::new(move || Ok(raster::save_gray16(&out, &img)?)));
        } else {
            let img = map.apply_u8(&raster::read_gray8(&input)?, &name(&input))?;
            writes.push(Box::new(move || Ok(raster::save_gray8(&out, &img)?)));
        }
    }
    if let Some((input, out)) = job.thermal_raw.clone().filter(|(_, out)| wanted(out)) {
        let img = map.apply_u16(&raster::read_gray16(&input)?, &name(&input))?;
        writes.push(Box::new(move || Ok(raster::save_gray16(&out, &img)?)));
    }
    for (_, out) in [&job.thermal, &job.thermal_raw].into_iter().flatten() {
        if let Some(dir) = out.parent() {
            std::fs::create_dir_all(dir)
                .map_err(|source| RegisterError::Raster(raster::RasterError::Io { path: dir.to_owned(), source }))?;
        }
    }
    for write in writes {
        write()?;
    }
    Ok(())
}
