//! COCO instances JSON. Export: one annotation per 8-connected piece of each class (background is
//! implicit), category id = class id. By default `iscrowd` 0 with one polygon along the pixel edges
//! that pycocotools fills back to exactly the same pixels ([`super::polygon::trace`], checked here
//! against our port of its filler before writing; should a piece ever fail the check, it is written
//! as RLE instead). Polygons with `iscrowd` 0 are what detectron2 and mmdetection train on (both
//! skip crowd annotations, and detectron2's default mask format is polygons). `--coco-rle` writes
//! compressed RLE with `iscrowd` 1, as Datumaro and COCO's own crowd regions do. `area` and `bbox`
//! are pycocotools' `area` / `toBbox` of the piece's RLE.
//!
//! Import reads polygons, uncompressed and compressed RLE and paints them in file order: where two
//! annotations overlap, the later one wins (labelme2voc's rule), and the overlap is counted.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::instances::Instances;
use super::{InterchangeError, Skipped, SourceFrame, SourceLabels, polygon, stem_of};
use crate::base::classes::ClassSet;
use crate::base::raster::{Labels, Plane};
use crate::base::rle;

/// How exported pieces are written.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CocoMasks {
    /// Exact pixel-edge polygons, `iscrowd` 0 (the default).
    #[default]
    Polygons,
    /// Compressed RLE, `iscrowd` 1.
    Rle,
}

/// One image entry.
#[derive(Clone, Debug, Serialize)]
pub struct CocoImage {
    /// 1-based within the file.
    pub id: u64,
    /// Relative to the images folder.
    pub file_name: String,
    /// Pixels.
    pub width: u32,
    /// Pixels.
    pub height: u32,
    /// The thermal image, relative to the export root (COCO readers ignore unknown keys).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rgbt_thermal: Option<String>,
}

/// One annotation as written.
#[derive(Clone, Debug, Serialize)]
pub struct CocoAnnotation {
    /// 1-based within the file.
    pub id: u64,
    /// Its image.
    pub image_id: u64,
    /// = the class id.
    pub category_id: u8,
    /// Polygons or RLE.
    pub segmentation: Value,
    /// Pixel count (pycocotools `area`).
    pub area: u64,
    /// `[x, y, w, h]` (pycocotools `toBbox`).
    pub bbox: [f64; 4],
    /// 0 for polygons, 1 for RLE.
    pub iscrowd: u8,
}

/// The annotations of one frame (ids and image id filled in by the caller).
pub fn frame_annotations(labels: &Labels, instances: &Instances, masks: CocoMasks) -> Vec<CocoAnnotation> {
    let (w, h) = labels.size();
    let ids = &instances.ids;
    instances
        .list
        .iter()
        .enumerate()
        .map(|(i, inst)| {
            let k = i as u32 + 1;
            let counts = rle::encode_box(w, h, inst.bbox, |x, y| ids.pixels()[ids.index(x, y)] == k);
            let rle_segmentation = || serde_json::json!({ "size": [h, w], "counts": rle::to_string(&counts) });
            let (segmentation, iscrowd) = match masks {
                CocoMasks::Rle => (rle_segmentation(), 1),
                CocoMasks::Polygons => {
                    let poly = polygon::trace(ids, k, inst.bbox);
                    let exact =
                        poly.len() >= 6 && rle::canonical(&polygon::rasterise(&poly, w, h)) == rle::canonical(&counts);
                    if exact {
                        (serde_json::json!([poly.iter().map(|&v| v as i64).collect::<Vec<_>>()]), 0)
                    } else {
                        (rle_segmentation(), 0)
                    }
                }
            };
            CocoAnnotation {
                id: 0,
                image_id: 0,
                category_id: inst.class,
                segmentation,
                area: rle::area(&counts),
                bbox: rle::bbox(&counts, h),
                iscrowd,
            }
        })
        .collect()
}

/// The categories: every class but id 0 (background is what no annotation covers).
pub fn categories(classes: &ClassSet) -> Vec<Value> {
    classes
        .classes
        .iter()
        .filter(|c| c.id != 0)
        .map(|c| serde_json::json!({ "id": c.id, "name": c.name, "supercategory": "" }))
        .collect()
}

/// A whole instances file.
pub fn file_json(
    images: Vec<CocoImage>,
    annotations: Vec<CocoAnnotation>,
    classes: &ClassSet,
    description: &str,
) -> Value {
    serde_json::json!({
        "info": { "description": description, "version": "1.0", "contributor": "rgbt-label", "date_created": crate::workflow::utc_now() },
        "licenses": [],
        "images": images,
        "annotations": annotations,
        "categories": categories(classes),
    })
}

#[derive(Deserialize)]
struct InImage {
    id: Value,
    file_name: String,
    width: u32,
    height: u32,
}

#[derive(Deserialize)]
struct InAnnotation {
    image_id: Value,
    category_id: Value,
    #[serde(default)]
    segmentation: Option<Value>,
}

#[derive(Deserialize)]
struct InCategory {
    id: Value,
    name: String,
}

#[derive(Deserialize)]
struct InFile {
    images: Vec<InImage>,
    #[serde(default)]
    annotations: Vec<InAnnotation>,
    #[serde(default)]
    categories: Vec<InCategory>,
}

fn key(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Paints one segmentation (polygons or RLE) as class `value`; returns the pixels it painted over
/// another class.
pub(crate) fn paint_segmentation(seg: &Value, labels: &mut Plane<u8>, value: u8) -> Result<u64, String> {
    let (w, h) = labels.size();
    let mut overlaps = 0u64;
    let mut paint_counts = |counts: &[u32], labels: &mut Plane<u8>| -> Result<(), String> {
        let mut hit = |x: u32, y: u32| {
            let i = labels.index(x, y);
            let p = &mut labels.pixels_mut()[i];
            if *p != 0 && *p != value {
                overlaps += 1;
            }
            *p = value;
        };
        rle::for_each_set(counts, w, h, &mut hit).map_err(|e| e.to_string())
    };
    match seg {
        Value::Array(items) if items.is_empty() => Ok(0),
        Value::Array(items) => {
            let polygons: Vec<&Value> = if items[0].is_array() { items.iter().collect() } else { vec![seg] };
            // Separate polygons of one annotation are united (pycocotools `merge`): their set runs,
            // as column-major intervals, merged.
            let mut intervals: Vec<(u64, u64)> = Vec::new();
            for (n, poly) in polygons.iter().enumerate() {
                let coords: Option<Vec<f64>> =
                    poly.as_array().map(|a| a.iter().map(|v| v.as_f64().unwrap_or(f64::NAN)).collect());
                let coords = coords.ok_or_else(|| format!("polygon {n} is not a list of numbers"))?;
                check_polygon(&coords, w, h).map_err(|e| format!("polygon {n}: {e}"))?;
                let counts = polygon::rasterise(&coords, w, h);
                let mut at = 0u64;
                for (i, &c) in counts.iter().enumerate() {
                    if i % 2 == 1 && c > 0 {
                        intervals.push((at, at + c as u64));
                    }
                    at += c as u64;
                }
            }
            intervals.sort_unstable();
            let mut counts: Vec<u32> = Vec::new();
            let mut end = 0u64;
            for (a, b) in intervals {
                if a <= end && !counts.is_empty() {
                    if b > end {
                        if let Some(last) = counts.last_mut() {
                            *last += (b - end) as u32;
                        }
                        end = b;
                    }
                } else {
                    counts.push((a - end) as u32);
                    counts.push((b - a) as u32);
                    end = b;
                }
            }
            counts.push((w as u64 * h as u64 - end) as u32);
            paint_counts(&counts, labels)?;
            Ok(overlaps)
        }
        Value::Object(o) => {
            let size: Option<Vec<u64>> =
                o.get("size").and_then(|s| s.as_array()).map(|a| a.iter().filter_map(|v| v.as_u64()).collect());
            match size.as_deref() {
                Some([sh, sw]) if *sh == h as u64 && *sw == w as u64 => {}
                Some([sh, sw]) => return Err(format!("RLE of size {sw}x{sh} on a {w}x{h} image")),
                _ => return Err("RLE without a size [height, width]".into()),
            }
            let counts = match o.get("counts") {
                Some(Value::String(s)) => rle::from_string(s).map_err(|e| e.to_string())?,
                Some(Value::Array(a)) => a
                    .iter()
                    .map(|v| {
                        v.as_u64()
                            .and_then(|c| u32::try_from(c).ok())
                            .ok_or_else(|| format!("RLE count {v} is not a run length"))
                    })
                    .collect::<Result<Vec<u32>, String>>()?,
                _ => return Err("RLE without counts".into()),
            };
            paint_counts(&counts, labels)?;
            Ok(overlaps)
        }
        Value::Null => Ok(0),
        other => Err(format!("segmentation {} is neither polygons nor RLE", truncate(&other.to_string()))),
    }
}

fn truncate(s: &str) -> String {
    if s.len() > 60 { format!("{}...", &s[..s.char_indices().nth(57).map_or(s.len(), |c| c.0)]) } else { s.to_owned() }
}

/// pycocotools reads a first polygon of 4 numbers as a box, and fills from a dense boundary whose
/// size grows with the coordinates: both are refused here.
pub(crate) fn check_polygon(coords: &[f64], w: u32, h: u32) -> Result<(), String> {
    if coords.len() < 6 {
        return Err(format!("{} numbers: a polygon needs at least 3 points (6 numbers)", coords.len()));
    }
    if !coords.len().is_multiple_of(2) {
        return Err(format!("{} numbers: an odd count is not a list of x, y points", coords.len()));
    }
    let limit = 4.0 * w.max(h) as f64 + 16.0;
    if let Some(v) = coords.iter().find(|v| !v.is_finite() || v.abs() > limit) {
        return Err(format!("coordinate {v} is not a number or lies far outside the {w}x{h} image"));
    }
    // A boundary far longer than any outline the image can hold (a zig-zag of thousands of
    // vertices across it) is refused before it is sampled.
    let most = 10 * w as u64 * h as u64 + 1_000_000;
    let samples = polygon::boundary_samples(coords);
    if samples > most {
        return Err(format!(
            "{} vertices whose outline is {} pixels long: longer than any outline in a {w}x{h} image",
            coords.len() / 2,
            samples / 5
        ));
    }
    Ok(())
}

/// The instances files of a COCO source: the file itself, `annotations/*.json` / `*.json` of a
/// folder, or Roboflow's layout (`<split>/_annotations.coco.json`).
fn files_of(src: &Path) -> Result<Vec<PathBuf>, InterchangeError> {
    if src.is_file() {
        return Ok(vec![src.to_owned()]);
    }
    let mut roboflow: Vec<PathBuf> = std::fs::read_dir(src)
        .map(|entries| entries.flatten().map(|e| e.path().join(ROBOFLOW_FILE)).filter(|p| p.is_file()).collect())
        .unwrap_or_default();
    if !roboflow.is_empty() {
        roboflow.sort();
        return Ok(roboflow);
    }
    for dir in [src.join("annotations"), src.to_owned()] {
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        let mut jsons: Vec<PathBuf> = entries
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "json") && p.is_file())
            .collect();
        jsons.sort();
        if !jsons.is_empty() {
            return Ok(jsons);
        }
    }
    Err(InterchangeError::Invalid {
        path: src.to_owned(),
        reason: format!(
            "no COCO JSON here (a .json file, a folder with annotations/*.json, or split folders with {ROBOFLOW_FILE})"
        ),
    })
}

/// The file Roboflow's COCO export puts in each split folder.
const ROBOFLOW_FILE: &str = "_annotations.coco.json";

/// The subset of an instances file: its stem without `instances_`, or for Roboflow's file its
/// split folder's name.
fn subset_of(path: &Path) -> Option<String> {
    if path.file_name().is_some_and(|n| n == ROBOFLOW_FILE) {
        return path.parent().and_then(|p| p.file_name()).map(|n| n.to_string_lossy().into_owned());
    }
    path.file_stem().map(|s| s.to_string_lossy().trim_start_matches("instances_").to_owned())
}

/// What a COCO JSON that does not parse as an instances file is, where it is one of COCO's other
/// files: a results file (a list of detections, what a model writes for evaluation) or a panoptic one.
fn other_coco_file(path: &Path) -> Option<String> {
    let text = crate::base::files::read_bounded_text(path, super::MAX_JSON_FILE).ok()?;
    let start = text.trim_start();
    if start.starts_with('[') {
        let first: Value = serde_json::from_str::<Vec<Value>>(start).ok()?.into_iter().next()?;
        if first.get("image_id").is_some() && first.get("category_id").is_some() {
            return Some(
                "a COCO results file (a list of detections with scores, as a model writes them for evaluation), not an \
                 instances file: it has no `images` (names and sizes) or `categories` to import by; wrap the \
                 detections in an instances file with those, as pycocotools' loadRes does with the ground truth's"
                    .into(),
            );
        }
        return None;
    }
    let value: Value = serde_json::from_str(start).ok()?;
    let panoptic = value.get("annotations")?.as_array()?.iter().any(|a| a.get("segments_info").is_some());
    panoptic.then(|| {
        "a COCO panoptic file (segments_info per image; the masks are PNGs in a separate folder): rgbt-label \
         imports COCO instances (polygons and RLE); convert with panopticapi's converters/panoptic2detection_coco_format.py"
            .into()
    })
}

/// Reads COCO instances files into frames (one per image), painting annotations in file order when
/// an import draws a frame. `file_name` is only a name here (COCO images are never opened), so an
/// absolute path (`/data/x.jpg`, as Label Studio writes) matches by its file stem like a relative one.
pub fn read(src: &Path) -> Result<SourceLabels, InterchangeError> {
    let mut out = SourceLabels::default();
    for path in files_of(src)? {
        let file: InFile = match super::read_json(&path, super::MAX_JSON_FILE) {
            Ok(file) => file,
            Err(e @ InterchangeError::Json { .. }) => {
                return Err(match other_coco_file(&path) {
                    Some(reason) => InterchangeError::Invalid { path: path.clone(), reason },
                    None => e,
                });
            }
            Err(e) => return Err(e),
        };
        let subset = subset_of(&path);
        let mut category_index: HashMap<String, u8> = HashMap::new();
        for c in &file.categories {
            let v =
                out.class_index(&c.name).map_err(|reason| InterchangeError::Invalid { path: path.clone(), reason })?;
            category_index.insert(key(&c.id), v);
        }
        let mut by_image: BTreeMap<String, Vec<usize>> = BTreeMap::new();
        for (i, a) in file.annotations.iter().enumerate() {
            by_image.entry(key(&a.image_id)).or_default().push(i);
        }
        let known: std::collections::HashSet<String> = file.images.iter().map(|i| key(&i.id)).collect();
        let orphans: usize = by_image.iter().filter(|(k, _)| !known.contains(*k)).map(|(_, v)| v.len()).sum();
        if orphans > 0 {
            out.notes.push(format!(
                "{}: {orphans} annotation(s) name an image id that is not in `images`; ignored",
                path.display()
            ));
        }
        // Roboflow and Datumaro write a box-only annotation as an empty polygon list.
        let has_segmentation = |a: &InAnnotation| match &a.segmentation {
            None | Some(Value::Null) => false,
            Some(Value::Array(polygons)) => !polygons.is_empty(),
            Some(_) => true,
        };
        let without_segmentation = file.annotations.iter().filter(|a| !has_segmentation(a)).count();
        // Annotations, none a mask: a detection set, whose images without annotations say nothing
        // of their pixels either.
        let detection_set = !file.annotations.is_empty() && without_segmentation == file.annotations.len();
        let file = std::sync::Arc::new(file);
        for image in &file.images {
            let name = stem_of(&image.file_name);
            let skip = |reason: String| Skipped {
                frame: name.clone(),
                reason: format!("{}: image {:?}: {reason}", path.display(), image.file_name),
            };
            if name.is_empty() {
                out.skipped.push(skip("no file name".into()));
                continue;
            }
            let mut painted: Vec<(u8, usize)> = Vec::new();
            let mut failed = None;
            for (n, &a) in by_image.get(&key(&image.id)).map(Vec::as_slice).unwrap_or(&[]).iter().enumerate() {
                let ann = &file.annotations[a];
                match category_index.get(&key(&ann.category_id)) {
                    Some(&value) => painted.push((value, a)),
                    None => {
                        failed = Some(format!(
                            "annotation {n}: category_id {} is not in `categories`",
                            key(&ann.category_id)
                        ));
                        break;
                    }
                }
            }
            if let Some(reason) = failed {
                out.skipped.push(skip(reason));
                continue;
            }
            // An image with annotations but none a mask (boxes only) says nothing of its pixels;
            // one without any annotation is a frame with no objects.
            if painted.is_empty() && detection_set {
                out.skipped.push(skip("no annotation, in a file of boxes only (a detection set)".into()));
                continue;
            }
            if !painted.is_empty() && painted.iter().all(|&(_, a)| !has_segmentation(&file.annotations[a])) {
                out.skipped.push(skip(format!("its {} annotation(s) are boxes only (no segmentation)", painted.len())));
                continue;
            }
            let (w, h) = (image.width, image.height);
            let (file, label) = (file.clone(), image.file_name.clone());
            let draw: super::Draw = std::sync::Arc::new(move |(w, h)| {
                let mut labels = super::blank_plane(w, h)?;
                let mut overlaps = 0;
                for (n, &(value, a)) in painted.iter().enumerate() {
                    let Some(seg) = &file.annotations[a].segmentation else { continue };
                    overlaps += paint_segmentation(seg, &mut labels, value)
                        .map_err(|e| format!("image {label:?}: annotation {n}: {e}"))?;
                }
                Ok((labels, overlaps))
            });
            out.frames.push(SourceFrame::new(subset.clone(), name, path.clone(), Some((w, h)), draw));
        }
        if without_segmentation > 0 {
            out.notes.push(format!(
                "{}: {without_segmentation} annotation(s) without a segmentation (boxes only); ignored",
                path.display()
            ));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_zig_zag_outline_longer_than_the_image_can_hold_is_refused_before_sampling() {
        // 20,000 vertices zig-zagging across a 1280x720 image: an outline of about 25 million
        // pixels, sampled 5 times a pixel, would have been 1.25 GB of boundary.
        let coords: Vec<f64> =
            (0..20_000).flat_map(|i| [if i % 2 == 0 { 0.0 } else { 1279.0 }, (i % 720) as f64]).collect();
        let e = check_polygon(&coords, 1280, 720).unwrap_err();
        assert!(e.contains("20000 vertices") && e.contains("longer than any outline"), "{e}");
        // A real outline (a traced square) passes, and rasterises as before.
        let square = [10.0, 10.0, 50.0, 10.0, 50.0, 40.0, 10.0, 40.0];
        assert!(check_polygon(&square, 1280, 720).is_ok());
        assert!(polygon::boundary_samples(&square) < 1000);
    }
}
