//! What `rgbt-label info` reports: the layout, counts, sizes and every problem a header check (and
//! optionally a full decode) finds.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::index::{self, Session};
use super::layout::{Dataset, DatasetError, Format, FrameEntry};
use crate::base::classes::ClassSet;
use crate::base::raster;

impl Dataset {
    /// Checks every frame's PNG headers (size and pixel format) without decoding pixels, taking
    /// the headers of unchanged files from the index. Returns one message per problem and the
    /// frame sizes. Runs in parallel.
    pub fn check_headers(&self) -> (Vec<String>, BTreeMap<String, usize>) {
        self.check_headers_indexed(self.index_session().as_ref())
    }

    /// [`Dataset::check_headers`] with an index session (`None` reads every header).
    pub fn check_headers_indexed(&self, index: Option<&Session>) -> (Vec<String>, BTreeMap<String, usize>) {
        use rayon::prelude::*;
        if let Some(session) = index {
            // Validates each folder once, so files in unchanged ones need no stat.
            let splits: BTreeSet<PathBuf> = self.frames.iter().map(FrameEntry::split_dir).collect();
            for split in &splits {
                for folder in ["rgb", "thermal", "thermal_raw", "depth", "labels", "images"] {
                    let _ = session.refresh(&split.join(folder));
                }
            }
        }
        let header = |path: &Path, is_label: bool| -> Result<(u32, u32, image::ColorType), raster::RasterError> {
            let read = |p: &Path| {
                let ((w, h, color), meta) = raster::read_png_header_with_metadata(p)?;
                Ok::<_, raster::RasterError>((
                    index::PngFacts { width: w, height: h, color: index::color_code(color).unwrap_or(u8::MAX) },
                    Some(meta),
                ))
            };
            match index {
                None => raster::read_png_header(path),
                Some(session) => {
                    let facts = session.png_header(path, is_label, read)?;
                    match index::color_of(facts.color) {
                        Some(color) => Ok((facts.width, facts.height, color)),
                        None => raster::read_png_header(path),
                    }
                }
            }
        };
        let results: Vec<(Vec<String>, Option<String>)> = self
            .frames
            .par_iter()
            .map(|f| {
                let mut problems = Vec::new();
                let mut size: Option<(u32, u32, PathBuf)> = None;
                let [rgb, thermal, raw, depth, label] = super::Modality::ALL.map(|m| f.file(m));
                // The label is the one file other tools rewrite in place: its stamp is always compared.
                let checks: [(Option<&PathBuf>, &[image::ColorType], &str, bool); 5] = [
                    (
                        rgb.as_ref(),
                        if self.format == Format::Mfnet {
                            &[image::ColorType::Rgba8]
                        } else {
                            &[image::ColorType::Rgb8, image::ColorType::Rgba8]
                        },
                        if self.format == Format::Mfnet { "8-bit RGBA" } else { "8-bit RGB" },
                        false,
                    ),
                    (thermal.as_ref(), &[image::ColorType::L8], "8-bit grey", false),
                    (raw.as_ref(), &[image::ColorType::L16], "16-bit grey", false),
                    (depth.as_ref(), &[image::ColorType::L16], "16-bit grey", false),
                    (label.as_ref(), &[image::ColorType::L8], "8-bit grey", true),
                ];
                for (path, allowed, expected, is_label) in checks {
                    let Some(path) = path else { continue };
                    match header(path, is_label) {
                        Err(e) => problems.push(e.to_string()),
                        Ok((w, h, color)) => {
                            if !allowed.contains(&color) {
                                problems.push(format!(
                                    "{} is {}, expected {expected}",
                                    path.display(),
                                    raster::describe_color(color)
                                ));
                            }
                            match &size {
                                None => size = Some((w, h, path.clone())),
                                Some((sw, sh, sp)) if (*sw, *sh) != (w, h) => problems.push(
                                    DatasetError::SizeMismatch {
                                        a: sp.clone(),
                                        aw: *sw,
                                        ah: *sh,
                                        b: path.clone(),
                                        bw: w,
                                        bh: h,
                                    }
                                    .to_string(),
                                ),
                                _ => {}
                            }
                        }
                    }
                }
                (problems, size.map(|(w, h, _)| format!("{w}x{h}")))
            })
            .collect();
        let mut problems = Vec::new();
        let mut sizes = BTreeMap::new();
        for (p, s) in results {
            problems.extend(p);
            if let Some(s) = s {
                *sizes.entry(s).or_insert(0) += 1;
            }
        }
        (problems, sizes)
    }
}

/// What `rgbt-label info` reports.
#[derive(Clone, Debug, Serialize)]
pub struct DatasetInfo {
    /// Dataset root.
    pub root: String,
    /// "pst900" or "mfnet".
    pub format: Format,
    /// Number of frames.
    pub frames: usize,
    /// Frames per split.
    pub splits: BTreeMap<String, usize>,
    /// Frames that have each modality.
    pub modalities: BTreeMap<String, usize>,
    /// Frames with a label file.
    pub labelled: usize,
    /// Frame sizes and how many frames have each.
    pub sizes: BTreeMap<String, usize>,
    /// Class set name and classes.
    pub classes: ClassSet,
    /// Whether labels can be saved.
    pub read_only: bool,
    /// Frames missing a modality, split lists naming absent files.
    pub warnings: Vec<String>,
    /// Files that fail to decode or have the wrong size or pixel format.
    pub problems: Vec<String>,
}

impl DatasetInfo {
    /// Gathers the report; reads every PNG header (not the pixels) that the index does not have.
    pub fn gather(dataset: &Dataset) -> Self {
        Self::gather_indexed(dataset, dataset.index_session().as_ref())
    }

    /// [`DatasetInfo::gather`] with an index session (`None` reads every header).
    pub fn gather_indexed(dataset: &Dataset, index: Option<&Session>) -> Self {
        let mut splits = BTreeMap::new();
        let mut modalities = BTreeMap::new();
        for f in dataset.frames() {
            *splits.entry(f.split.clone()).or_insert(0) += 1;
            for m in f.modalities(dataset.format()) {
                *modalities.entry(m.folder().to_owned()).or_insert(0) += 1;
            }
        }
        let (problems, sizes) = dataset.check_headers_indexed(index);
        Self {
            root: dataset.root().display().to_string(),
            format: dataset.format(),
            frames: dataset.frames().len(),
            splits,
            modalities,
            labelled: dataset.frames().iter().filter(|f| f.labelled).count(),
            sizes,
            classes: dataset.classes().clone(),
            read_only: dataset.is_read_only(),
            warnings: dataset.warnings().to_vec(),
            problems,
        }
    }

    /// Decodes every frame (in parallel) and adds the failures that headers alone cannot show:
    /// corrupt pixel data and label ids outside the class set.
    pub fn add_decode_problems(&mut self, dataset: &Dataset) {
        use rayon::prelude::*;
        let failures: Vec<String> = (0..dataset.frames().len())
            .into_par_iter()
            .filter_map(|i| dataset.load_frame(i).err().map(|e| e.to_string()))
            .collect();
        for f in failures {
            if !self.problems.contains(&f) {
                self.problems.push(f);
            }
        }
    }
}
