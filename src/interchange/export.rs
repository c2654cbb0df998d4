//! Export of the chosen frames in one of the [`InterchangeFormat`]s, with the RGB and thermal images
//! where the format has a place for them. Frames are converted in parallel into a staging folder
//! that is renamed into place at the end ([`crate::workflow::export::staged`]): a failed, cancelled
//! or killed export leaves no half-written destination. `rgbt-export.json` beside the files records
//! the source, the selection and each frame's label hash.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::Serialize;
use serde_json::Value;

use super::coco::{self, CocoAnnotation, CocoImage, CocoMasks};
use super::instances::components;
use super::{InterchangeError, InterchangeFormat, cvat, datumaro, labelme, write_bytes, write_json};
use crate::base::jobs::{Cancel, Progress};
use crate::base::raster;
use crate::dataset::{Dataset, Format};
use crate::workflow::export::{ExportError, Selection};
use crate::workflow::ops::FrameStatus;

/// The record an export leaves beside its files.
pub const EXPORT_RECORD: &str = "rgbt-export.json";

/// What to export and how.
#[derive(Clone, Debug)]
pub struct ExportOptions {
    /// The format.
    pub format: InterchangeFormat,
    /// Which frames.
    pub selection: Selection,
    /// COCO: polygons (iscrowd 0) or RLE (iscrowd 1).
    pub coco_masks: CocoMasks,
    /// Write the RGB / thermal images where the format has a place for them.
    pub images: bool,
}

/// What an export wrote.
#[derive(Clone, Debug, Serialize)]
pub struct ExportSummary {
    /// The format.
    pub format: InterchangeFormat,
    /// Frames written.
    pub frames: usize,
    /// Objects (connected pieces) written.
    pub instances: usize,
    /// COCO: pieces written as RLE because no exact polygon was found (expected 0).
    pub rle_fallbacks: usize,
    /// The destination.
    pub destination: PathBuf,
}

impl From<ExportError> for InterchangeError {
    fn from(e: ExportError) -> Self {
        match e {
            ExportError::Unreadable(frames) => InterchangeError::Unreadable(frames),
            ExportError::Io { path, source } => InterchangeError::Write { path, source },
        }
    }
}

struct FrameOut {
    split: String,
    name: String,
    width: u32,
    height: u32,
    instances: usize,
    coco: Vec<CocoAnnotation>,
    item: Option<Value>,
    thermal: Option<String>,
    label_sha256: Option<String>,
}

#[derive(Serialize)]
struct RecordFrame {
    split: String,
    name: String,
    label_sha256: Option<String>,
}

#[derive(Serialize)]
struct Record {
    source: String,
    format: InterchangeFormat,
    selection: String,
    exported: String,
    frames: Vec<RecordFrame>,
}

/// Exports the frames `options.selection` picks into `destination` (which must not exist or be
/// empty; the CLI and the GUI check).
pub fn export(
    dataset: &Dataset,
    statuses: &[FrameStatus],
    options: &ExportOptions,
    destination: &Path,
    progress: &Progress,
    cancel: &Cancel,
) -> Result<ExportSummary, InterchangeError> {
    let chosen: Vec<usize> = (0..dataset.frames().len())
        .filter(|&i| statuses.get(i).is_some_and(|s| options.selection.picks(&dataset.frames()[i], s)))
        .collect();
    if chosen.is_empty() {
        return Err(InterchangeError::Nothing(format!("no {} to export", options.selection.describe())));
    }
    progress.set_total(chosen.len() as u64);
    if options.format == InterchangeFormat::Pst900 {
        let report = crate::workflow::export::export(dataset, statuses, &options.selection, destination)?;
        progress.add(chosen.len() as u64);
        return Ok(ExportSummary {
            format: options.format,
            frames: report.frames,
            instances: 0,
            rle_fallbacks: 0,
            destination: destination.to_owned(),
        });
    }
    // Every format but the dataset's own puts all frames of a subset side by side by name.
    let mut seen: BTreeMap<(&str, &str), usize> = BTreeMap::new();
    let mut by_name: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
    for &i in &chosen {
        let f = &dataset.frames()[i];
        *seen.entry((f.split.as_str(), f.name.as_str())).or_default() += 1;
        by_name.entry(f.name.as_str()).or_default().push(f.split.as_str());
    }
    let clashes: Vec<String> = by_name
        .iter()
        .filter(|(_, splits)| splits.len() > 1 && options.format == InterchangeFormat::CvatMask)
        .map(|(n, splits)| format!("{n} (in {})", splits.join(", ")))
        .collect();
    if !clashes.is_empty() {
        return Err(InterchangeError::Nothing(format!(
            "CVAT mask folders hold one flat set of names, and these frames share a name across splits: {}; export one split at a time with --split",
            clashes.join("; ")
        )));
    }
    crate::workflow::export::staged(destination, |out| fill(dataset, &chosen, options, out, progress, cancel)).map(
        |mut s: ExportSummary| {
            s.destination = destination.to_owned();
            s
        },
    )
}

fn image_paths(format: InterchangeFormat, split: &str, name: &str) -> (String, Option<String>) {
    match format {
        InterchangeFormat::CvatMask => (format!("{}/{name}.png", cvat::IMAGE_DIR), None),
        InterchangeFormat::Coco | InterchangeFormat::Datumaro => {
            (format!("images/{split}/{name}.png"), Some(format!("thermal/{split}/{name}.png")))
        }
        InterchangeFormat::Labelme => (format!("{split}/{name}.png"), Some(format!("{split}/thermal/{name}.png"))),
        InterchangeFormat::Pst900 => (String::new(), None),
    }
}

/// Writes the RGB and thermal images: PST900 files are copied byte for byte, other layouts (MFNet's
/// RGBA, camera files) are decoded and written as PNGs. Returns whether each was written.
fn write_images(
    dataset: &Dataset,
    index: usize,
    out: &Path,
    rgb_rel: &str,
    thermal_rel: Option<&str>,
) -> Result<(bool, bool), InterchangeError> {
    let entry = &dataset.frames()[index];
    let copy = |from: &Path, rel: &str| -> Result<(), InterchangeError> {
        let to = out.join(rel);
        if let Some(dir) = to.parent() {
            std::fs::create_dir_all(dir).map_err(|source| InterchangeError::Write { path: to.clone(), source })?;
        }
        std::fs::copy(from, &to).map(|_| ()).map_err(|source| InterchangeError::Read { path: from.to_owned(), source })
    };
    if dataset.format() == Format::Pst900 {
        if let Some(rgb) = &entry.rgb() {
            copy(rgb, rgb_rel)?;
        }
        if let (Some(t), Some(rel)) = (&entry.thermal(), thermal_rel) {
            copy(t, rel)?;
        }
        return Ok((entry.rgb().is_some(), entry.thermal().is_some() && thermal_rel.is_some()));
    }
    let data = dataset.load_frame(index)?;
    let save_err = |rel: &str| {
        let path = out.join(rel);
        move |e: raster::RasterError| InterchangeError::Write { path, source: std::io::Error::other(e) }
    };
    for rel in std::iter::once(rgb_rel).chain(thermal_rel) {
        if let Some(dir) = out.join(rel).parent() {
            std::fs::create_dir_all(dir).map_err(|source| InterchangeError::Write { path: dir.to_owned(), source })?;
        }
    }
    if let Some(rgb) = &data.rgb {
        raster::save_rgb8(&out.join(rgb_rel), rgb).map_err(save_err(rgb_rel))?;
    }
    let mut thermal = false;
    if let (Some(t), Some(rel)) = (&data.thermal, thermal_rel) {
        raster::save_gray8(&out.join(rel), t).map_err(save_err(rel))?;
        thermal = true;
    }
    Ok((data.rgb.is_some(), thermal))
}

fn fill(
    dataset: &Dataset,
    chosen: &[usize],
    options: &ExportOptions,
    out: &Path,
    progress: &Progress,
    cancel: &Cancel,
) -> Result<ExportSummary, InterchangeError> {
    let classes = dataset.classes();
    let format = options.format;
    let results: Vec<Result<FrameOut, String>> = chosen
        .par_iter()
        .map(|&i| {
            if cancel.is_cancelled() {
                return Err(String::new());
            }
            let entry = &dataset.frames()[i];
            let labels = raster::read_labels(&entry.label_path(), classes.max_id()).map_err(|e| e.to_string())?;
            let instances = components(&labels, Some(0));
            let (w, h) = labels.size();
            let (rgb_rel, thermal_rel) = image_paths(format, &entry.split, &entry.name);
            let (has_rgb, has_thermal) = if options.images {
                write_images(dataset, i, out, &rgb_rel, thermal_rel.as_deref()).map_err(|e| e.to_string())?
            } else {
                (false, false)
            };
            let thermal = thermal_rel.filter(|_| has_thermal);
            let mut frame = FrameOut {
                split: entry.split.clone(),
                name: entry.name.clone(),
                width: w,
                height: h,
                instances: instances.list.len(),
                coco: Vec::new(),
                item: None,
                thermal: thermal.clone(),
                label_sha256: crate::workflow::label_hash(&entry.label_path()).ok().flatten(),
            };
            match format {
                InterchangeFormat::CvatMask => {
                    cvat::write_frame(out, &entry.name, &labels, &instances, classes).map_err(|e| e.to_string())?;
                }
                InterchangeFormat::Coco => {
                    frame.coco = coco::frame_annotations(&labels, &instances, options.coco_masks)
                }
                InterchangeFormat::Labelme => {
                    // imagePath is relative to the JSON file, which sits beside the RGB image.
                    let image = if has_rgb { format!("{}.png", entry.name) } else { String::new() };
                    let thermal_in_folder = thermal.as_ref().map(|_| format!("thermal/{}.png", entry.name));
                    let json = labelme::frame_json(
                        &labels,
                        &instances,
                        classes,
                        &image,
                        thermal_in_folder.as_deref(),
                        &entry.name,
                        &entry.split,
                    );
                    write_json(&out.join(&entry.split).join(format!("{}.json", entry.name)), &json, true)
                        .map_err(|e| e.to_string())?;
                }
                InterchangeFormat::Datumaro => {
                    let image = format!("{}.png", entry.name);
                    frame.item =
                        Some(datumaro::item_json(&entry.name, &labels, &instances, &image, thermal.as_deref()));
                }
                InterchangeFormat::Pst900 => {}
            }
            progress.add(1);
            Ok(frame)
        })
        .collect();
    if cancel.is_cancelled() {
        return Err(InterchangeError::Cancelled);
    }
    let broken: Vec<String> = results.iter().filter_map(|r| r.as_ref().err().cloned()).collect();
    if !broken.is_empty() {
        return Err(InterchangeError::Unreadable(broken));
    }
    let frames: Vec<FrameOut> = results.into_iter().filter_map(Result::ok).collect();
    let mut by_split: BTreeMap<String, Vec<&FrameOut>> = BTreeMap::new();
    for f in &frames {
        by_split.entry(f.split.clone()).or_default().push(f);
    }
    let mut rle_fallbacks = 0;
    match format {
        InterchangeFormat::CvatMask => {
            let subsets: BTreeMap<String, Vec<String>> =
                by_split.iter().map(|(s, fs)| (s.clone(), fs.iter().map(|f| f.name.clone()).collect())).collect();
            cvat::write_meta(out, classes, &subsets)?;
        }
        InterchangeFormat::Coco => {
            for (split, fs) in &by_split {
                let mut images = Vec::new();
                let mut annotations = Vec::new();
                for (n, f) in fs.iter().enumerate() {
                    let image_id = n as u64 + 1;
                    images.push(CocoImage {
                        id: image_id,
                        file_name: format!("{}.png", f.name),
                        width: f.width,
                        height: f.height,
                        rgbt_thermal: f.thermal.clone(),
                    });
                    for a in &f.coco {
                        let mut a = a.clone();
                        a.id = annotations.len() as u64 + 1;
                        a.image_id = image_id;
                        if options.coco_masks == CocoMasks::Polygons && a.segmentation.is_object() {
                            rle_fallbacks += 1;
                        }
                        annotations.push(a);
                    }
                }
                let description = format!("{} ({split}) from rgbt-label", dataset.name());
                let json = coco::file_json(images, annotations, classes, &description);
                write_json(&out.join("annotations").join(format!("instances_{split}.json")), &json, false)?;
            }
        }
        InterchangeFormat::Datumaro => {
            for (split, fs) in &by_split {
                let items: Vec<Value> = fs.iter().filter_map(|f| f.item.clone()).collect();
                write_json(
                    &out.join("annotations").join(format!("{split}.json")),
                    &datumaro::file_json(classes, items),
                    false,
                )?;
            }
        }
        InterchangeFormat::Labelme | InterchangeFormat::Pst900 => {}
    }
    let record = Record {
        source: dataset.root().display().to_string(),
        format,
        selection: options.selection.describe(),
        exported: crate::workflow::utc_now(),
        frames: frames
            .iter()
            .map(|f| RecordFrame { split: f.split.clone(), name: f.name.clone(), label_sha256: f.label_sha256.clone() })
            .collect(),
    };
    let text = serde_json::to_vec_pretty(&record)
        .map_err(|e| InterchangeError::Write { path: out.join(EXPORT_RECORD), source: std::io::Error::other(e) })?;
    write_bytes(&out.join(EXPORT_RECORD), &text)?;
    Ok(ExportSummary {
        format,
        frames: frames.len(),
        instances: frames.iter().map(|f| f.instances).sum(),
        rle_fallbacks,
        destination: out.to_owned(),
    })
}
