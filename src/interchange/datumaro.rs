//! Datumaro's own JSON format (`annotations/<subset>.json`, images under `images/<subset>/`): one
//! `mask` annotation per connected piece with its compressed RLE (pycocotools' string, `size`
//! `[height, width]`), `label_id` = class id over every class, and the thermal image named in the
//! item's `attr` (Datumaro has no second-image slot for image items). Import reads `mask` (RLE in
//! either form) and `polygon` annotations, painted in ascending `z_order`, later ones winning;
//! boxes, points and the like are counted and left out.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde_json::Value;

use super::coco::paint_segmentation;
use super::instances::Instances;
use super::{InterchangeError, Skipped, SourceFrame, SourceLabels};
use crate::base::classes::ClassSet;
use crate::base::raster::Labels;
use crate::base::rle;

/// The `categories` block for `classes`.
pub fn categories(classes: &ClassSet) -> Value {
    let labels: Vec<Value> =
        classes.classes.iter().map(|c| serde_json::json!({ "name": c.name, "parent": "", "attributes": [] })).collect();
    let colormap: Vec<Value> = classes
        .classes
        .iter()
        .map(|c| serde_json::json!({ "label_id": c.id, "r": c.color[0], "g": c.color[1], "b": c.color[2] }))
        .collect();
    serde_json::json!({
        "label": { "labels": labels, "label_groups": [], "attributes": [] },
        "mask": { "colormap": colormap },
    })
}

/// One item: a mask annotation per instance.
pub fn item_json(
    id: &str,
    labels: &Labels,
    instances: &Instances,
    image_path: &str,
    thermal_path: Option<&str>,
) -> Value {
    let (w, h) = labels.size();
    let ids = &instances.ids;
    let annotations: Vec<Value> = instances
        .list
        .iter()
        .enumerate()
        .map(|(i, inst)| {
            let k = i as u32 + 1;
            let counts = rle::encode_box(w, h, inst.bbox, |x, y| ids.pixels()[ids.index(x, y)] == k);
            serde_json::json!({
                "id": i,
                "type": "mask",
                "attributes": {},
                "group": k,
                "label_id": inst.class,
                "rle": { "counts": rle::to_string(&counts), "size": [h, w] },
                "z_order": 0,
            })
        })
        .collect();
    let mut item = serde_json::json!({
        "id": id,
        "annotations": annotations,
        "image": { "path": image_path, "size": [h, w] },
    });
    if let Some(t) = thermal_path {
        item["attr"] = serde_json::json!({ "thermal": t });
    }
    item
}

/// A whole subset file.
pub fn file_json(classes: &ClassSet, items: Vec<Value>) -> Value {
    serde_json::json!({
        "dm_format_version": "1.0",
        "media_type": 2,
        "infos": {},
        "categories": categories(classes),
        "items": items,
    })
}

#[derive(Deserialize)]
struct InLabel {
    name: String,
}

#[derive(Deserialize, Default)]
struct InLabelCategories {
    #[serde(default)]
    labels: Vec<InLabel>,
}

#[derive(Deserialize, Default)]
struct InCategories {
    #[serde(default)]
    label: InLabelCategories,
}

#[derive(Deserialize)]
struct InImage {
    #[serde(default)]
    path: Option<String>,
    #[serde(default)]
    size: Option<Vec<u32>>,
}

#[derive(Deserialize)]
struct InAnnotation {
    #[serde(rename = "type")]
    kind: String,
    #[serde(default)]
    label_id: Option<i64>,
    #[serde(default)]
    z_order: i64,
    #[serde(default)]
    rle: Option<Value>,
    #[serde(default)]
    points: Option<Vec<f64>>,
}

#[derive(Deserialize)]
struct InItem {
    id: Value,
    #[serde(default)]
    annotations: Vec<InAnnotation>,
    #[serde(default)]
    image: Option<InImage>,
}

#[derive(Deserialize)]
struct InFile {
    #[serde(default)]
    categories: InCategories,
    #[serde(default)]
    items: Vec<InItem>,
}

fn files_of(src: &Path) -> Result<Vec<PathBuf>, InterchangeError> {
    if src.is_file() {
        return Ok(vec![src.to_owned()]);
    }
    let dir = src.join("annotations");
    let mut jsons: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map_err(|source| InterchangeError::Read { path: dir.clone(), source })?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "json") && p.is_file())
        .collect();
    jsons.sort();
    if jsons.is_empty() {
        return Err(InterchangeError::Invalid { path: dir, reason: "no Datumaro annotations/*.json".into() });
    }
    Ok(jsons)
}

/// Reads a Datumaro dataset folder (or one of its annotation files).
pub fn read(src: &Path) -> Result<SourceLabels, InterchangeError> {
    let mut out = SourceLabels::default();
    for path in files_of(src)? {
        let file: InFile = super::read_json(&path, super::MAX_JSON_FILE)?;
        let subset = path.file_stem().map(|s| s.to_string_lossy().into_owned());
        let mut values = Vec::new();
        for l in &file.categories.label.labels {
            values.push(
                out.class_index(&l.name).map_err(|reason| InterchangeError::Invalid { path: path.clone(), reason })?,
            );
        }
        let mut ignored = std::collections::BTreeMap::<String, usize>::new();
        // A file with annotations but no mask or polygon among them is a classification or
        // detection set: an item without annotations there says nothing of its pixels either (a
        // file with no annotation at all is a segmentation subset whose frames are empty).
        let mut annotations = file.items.iter().flat_map(|i| &i.annotations).peekable();
        let segmentation_set =
            annotations.peek().is_none() || annotations.any(|a| a.kind == "mask" || a.kind == "polygon");
        for item in &file.items {
            let id = match &item.id {
                Value::String(s) => s.clone(),
                other => other.to_string(),
            };
            let name = super::stem_of(&id);
            let skip = |reason: String| Skipped {
                frame: name.clone(),
                reason: format!("{}: item {id:?}: {reason}", path.display()),
            };
            // Datumaro itself writes absolute image paths when it does not copy the images, and
            // refuses relative ones that climb out of its folder; so do we (the image is never read).
            if let Some(p) = item.image.as_ref().and_then(|i| i.path.as_deref()).filter(|p| !Path::new(p).is_absolute())
                && let Err(reason) = super::check_inside(p, &path)
            {
                out.skipped.push(Skipped { frame: name.clone(), reason });
                continue;
            }
            let rle_size = item.annotations.iter().find_map(|a| {
                let s = a.rle.as_ref()?.get("size")?.as_array()?;
                Some(vec![s.first()?.as_u64()? as u32, s.get(1)?.as_u64()? as u32])
            });
            // Without a size Datumaro reads the image's; the dataset's frame of that name has it.
            let size = item.image.as_ref().and_then(|i| i.size.clone()).or(rle_size).map(|s| {
                let (h, w) = (s.first().copied().unwrap_or(0), s.get(1).copied().unwrap_or(0));
                (w, h)
            });
            let mut order: Vec<&InAnnotation> = item.annotations.iter().collect();
            order.sort_by_key(|a| a.z_order);
            let mut painted: Vec<(u8, Value)> = Vec::new();
            let mut failed = None;
            for (n, a) in order.iter().enumerate() {
                let segmentation = match (a.kind.as_str(), &a.rle, &a.points) {
                    ("mask", Some(r), _) => r.clone(),
                    ("polygon", _, Some(p)) => serde_json::json!([p]),
                    ("mask", None, _) | ("polygon", _, None) => {
                        failed = Some(format!(
                            "annotation {n}: a {} without its {}",
                            a.kind,
                            if a.kind == "mask" { "rle" } else { "points" }
                        ));
                        break;
                    }
                    (other, _, _) => {
                        *ignored.entry(other.to_owned()).or_default() += 1;
                        continue;
                    }
                };
                let Some(&value) = a.label_id.and_then(|l| usize::try_from(l).ok()).and_then(|l| values.get(l)) else {
                    failed = Some(format!(
                        "annotation {n}: label_id {:?} is not one of the {} labels",
                        a.label_id,
                        values.len()
                    ));
                    break;
                };
                painted.push((value, segmentation));
            }
            if let Some(reason) = failed {
                out.skipped.push(skip(reason));
                continue;
            }
            // Annotations, but no mask or polygon among them (a classification set's labels,
            // boxes): nothing is known of the pixels, so the frame is left as it is.
            if painted.is_empty() && (!item.annotations.is_empty() || !segmentation_set) {
                let kinds: std::collections::BTreeSet<&str> =
                    item.annotations.iter().map(|a| a.kind.as_str()).collect();
                let kinds: Vec<&str> = kinds.into_iter().collect();
                out.skipped.push(skip(if kinds.is_empty() {
                    "no annotation, in a file without masks or polygons (not a segmentation set)".to_owned()
                } else {
                    format!("only {} annotation(s), no mask or polygon", kinds.join(" / "))
                }));
                continue;
            }
            let at = id.clone();
            let draw: super::Draw = std::sync::Arc::new(move |(w, h)| {
                let mut labels = super::blank_plane(w, h)?;
                let mut overlaps = 0;
                for (n, (value, segmentation)) in painted.iter().enumerate() {
                    overlaps += paint_segmentation(segmentation, &mut labels, *value)
                        .map_err(|e| format!("item {at:?}: annotation {n}: {e}"))?;
                }
                Ok((labels, overlaps))
            });
            out.frames.push(SourceFrame::new(subset.clone(), name, path.clone(), size, draw));
        }
        for (kind, n) in ignored {
            out.notes.push(format!("{}: {n} {kind} annotation(s) are not segmentation; ignored", path.display()));
        }
    }
    Ok(out)
}
