//! Dataset statistics as in the PST900 paper's Table I: per-pixel class share, per-instance share
//! (frames containing the class), objects by 8-connected components, and the ENet class weights
//! w = 1 / ln(1.02 + p).

use std::collections::BTreeMap;

use rayon::prelude::*;
use serde::Serialize;

use crate::base::raster::{self, Labels};
use crate::dataset::Dataset;
use crate::dataset::index::Session;

/// Default minimum component area counted as an object (dataset-ninja's PST900 conversion).
pub const DEFAULT_MIN_AREA: u32 = 30;

/// Per-frame counts (kept in the dataset's index with the label's stamp).
#[derive(Clone, Debug, Default, Serialize, serde::Deserialize)]
struct FrameCounts {
    pixels: Vec<u64>,
    /// Areas of the objects (components at least `min_area` px) per class.
    objects: Vec<Vec<u32>>,
}

/// Areas of the 8-connected components of each class (class 0 skipped) in a label map.
pub fn component_areas(labels: &Labels, classes: usize) -> Vec<Vec<u32>> {
    let (w, h) = (labels.width() as i64, labels.height() as i64);
    let ids = labels.pixels();
    let mut seen = vec![false; ids.len()];
    let mut out = vec![Vec::new(); classes];
    let mut stack = Vec::new();
    for start in 0..ids.len() {
        let class = ids[start];
        if class == 0 || seen[start] || class as usize >= classes {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        let mut area = 0u32;
        while let Some(i) = stack.pop() {
            area += 1;
            let (x, y) = ((i as i64) % w, (i as i64) / w);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx >= w || ny >= h {
                        continue;
                    }
                    let j = (ny * w + nx) as usize;
                    if !seen[j] && ids[j] == class {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        out[class as usize].push(area);
    }
    out
}

fn count_frame(labels: &Labels, classes: usize, min_area: u32) -> FrameCounts {
    let mut pixels = vec![0u64; classes];
    for &v in labels.pixels() {
        if let Some(p) = pixels.get_mut(v as usize) {
            *p += 1;
        }
    }
    let objects = component_areas(labels, classes)
        .into_iter()
        .map(|a| a.into_iter().filter(|&s| s >= min_area).collect())
        .collect();
    FrameCounts { pixels, objects }
}

/// Sizes of one class's objects.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct SizeSummary {
    /// Objects.
    pub count: usize,
    /// Smallest, pixels.
    pub min: u32,
    /// Median, pixels.
    pub median: u32,
    /// Largest, pixels.
    pub max: u32,
}

/// Statistics of one split (or all frames).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct GroupStats {
    /// Frames with a label file.
    pub frames: usize,
    /// Percent of labelled pixels per class.
    pub pixel_share: Vec<f64>,
    /// Percent of frames containing at least one object of the class.
    pub instance_share: Vec<f64>,
    /// ENet / Paszke weights 1 / ln(1.02 + p), p the pixel share as a fraction.
    pub class_weights: Vec<f64>,
    /// Frames with no object of any foreground class.
    pub frames_without_objects: usize,
    /// Mean foreground objects per frame.
    pub objects_per_frame: f64,
    /// Object sizes per class (None where the class has no object).
    pub object_sizes: Vec<Option<SizeSummary>>,
}

/// ENet's (Paszke et al.) class weights `1 / ln(1.02 + p)`, `p` a class's share of the pixels
/// counted (an absent class gets the bound 1 / ln 1.02 = 50.50).
pub fn enet_weights(pixel_counts: &[u64]) -> Vec<f64> {
    let total: u64 = pixel_counts.iter().sum();
    pixel_counts
        .iter()
        .map(|&n| {
            let p = if total == 0 { 0.0 } else { n as f64 / total as f64 };
            1.0 / (1.02 + p).ln()
        })
        .collect()
}

fn group(frames: &[&FrameCounts], classes: usize) -> GroupStats {
    let mut pixels = vec![0u64; classes];
    let mut containing = vec![0usize; classes];
    let mut sizes: Vec<Vec<u32>> = vec![Vec::new(); classes];
    let mut without = 0;
    let mut objects = 0usize;
    for f in frames {
        for c in 0..classes {
            pixels[c] += f.pixels[c];
            if !f.objects[c].is_empty() {
                containing[c] += 1;
            }
            sizes[c].extend(&f.objects[c]);
        }
        let n: usize = f.objects.iter().skip(1).map(Vec::len).sum();
        objects += n;
        if n == 0 {
            without += 1;
        }
    }
    let total: u64 = pixels.iter().sum();
    let share: Vec<f64> = pixels.iter().map(|&p| if total == 0 { 0.0 } else { p as f64 / total as f64 }).collect();
    let n = frames.len();
    GroupStats {
        frames: n,
        pixel_share: share.iter().map(|p| p * 100.0).collect(),
        instance_share: containing.iter().map(|&c| if n == 0 { 0.0 } else { c as f64 * 100.0 / n as f64 }).collect(),
        class_weights: enet_weights(&pixels),
        frames_without_objects: without,
        objects_per_frame: if n == 0 { 0.0 } else { objects as f64 / n as f64 },
        object_sizes: sizes
            .into_iter()
            .enumerate()
            .map(|(c, mut s)| {
                if c == 0 || s.is_empty() {
                    return None;
                }
                s.sort_unstable();
                Some(SizeSummary { count: s.len(), min: s[0], median: s[s.len() / 2], max: s[s.len() - 1] })
            })
            .collect(),
    }
}

/// Table I of a dataset.
#[derive(Clone, Debug, Serialize)]
pub struct DatasetStats {
    /// Class names by id.
    pub classes: Vec<String>,
    /// Minimum object area in pixels.
    pub min_area: u32,
    /// Split name (and "all") to percent of pixels per class.
    pub pixel_share: BTreeMap<String, Vec<f64>>,
    /// Split name (and "all") to percent of frames containing the class.
    pub instance_share: BTreeMap<String, Vec<f64>>,
    /// Split name (and "all") to ENet class weights.
    pub class_weights: BTreeMap<String, Vec<f64>>,
    /// Everything per split and "all".
    pub groups: BTreeMap<String, GroupStats>,
    /// Label files that could not be read.
    pub problems: Vec<String>,
}

/// Computes the statistics over every labelled frame (labels decoded in parallel; the counts of a
/// label unchanged since the last run come from the dataset's index, checked by a stat).
pub fn dataset_stats(dataset: &Dataset, min_area: u32) -> DatasetStats {
    dataset_stats_indexed(dataset, min_area, dataset.index_session().as_ref())
}

/// [`dataset_stats`] with an index session the caller holds (`None`: every label is decoded).
pub fn dataset_stats_indexed(dataset: &Dataset, min_area: u32, index: Option<&Session>) -> DatasetStats {
    let classes = dataset.classes().len();
    let max = dataset.classes().max_id();
    let tag = format!("label-counts-v1/{classes}/{max}/{min_area}");
    let counted: Vec<(String, Result<FrameCounts, String>)> = dataset
        .frames()
        .par_iter()
        .filter(|f| f.labelled)
        .map(|f| {
            let path = f.label_path();
            let count = || {
                raster::read_labels(&path, max).map(|l| count_frame(&l, classes, min_area)).map_err(|e| e.to_string())
            };
            let r = match index {
                Some(index) => match index.derived(&[&path], &tag, count) {
                    // A stored entry of another shape (a damaged index) is counted again.
                    Ok(c) if c.pixels.len() != classes || c.objects.len() != classes => count(),
                    other => other,
                },
                None => count(),
            };
            (f.split.clone(), r)
        })
        .collect();
    let mut problems = Vec::new();
    let mut by_split: BTreeMap<String, Vec<&FrameCounts>> = BTreeMap::new();
    let mut all = Vec::new();
    for (split, r) in &counted {
        match r {
            Ok(c) => {
                by_split.entry(split.clone()).or_default().push(c);
                all.push(c);
            }
            Err(e) => problems.push(e.clone()),
        }
    }
    let mut groups: BTreeMap<String, GroupStats> =
        by_split.iter().map(|(s, f)| (s.clone(), group(f, classes))).collect();
    groups.insert("all".into(), group(&all, classes));
    let pick = |f: fn(&GroupStats) -> &Vec<f64>| groups.iter().map(|(k, g)| (k.clone(), f(g).clone())).collect();
    DatasetStats {
        classes: dataset.classes().classes.iter().map(|c| c.name.clone()).collect(),
        min_area,
        pixel_share: pick(|g| &g.pixel_share),
        instance_share: pick(|g| &g.instance_share),
        class_weights: pick(|g| &g.class_weights),
        groups,
        problems,
    }
}

/// The class weights in the PST900 toolkit's ini layout (`[ClassWeights]`, computed over all
/// frames). PST900's classes use the toolkit's keys; other sets use their names in snake_case.
pub fn weights_ini(stats: &DatasetStats, pst900_keys: bool) -> String {
    const KEYS: [&str; 5] = ["background", "fire_extinguisher", "backpack", "drill", "rescue_randy"];
    let mut s = String::from("[ClassWeights]\n");
    if let Some(all) = stats.groups.get("all") {
        for (i, w) in all.class_weights.iter().enumerate() {
            let key = if pst900_keys && i < KEYS.len() {
                KEYS[i].to_owned()
            } else {
                stats.classes.get(i).map_or(format!("class_{i}"), |n| n.replace([' ', '-'], "_").to_lowercase())
            };
            s.push_str(&format!("{key} = {w:.6}\n"));
        }
        s.push_str(&format!("num_images = {}\n", all.frames));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::raster::Plane;

    #[test]
    fn components_are_eight_connected() {
        // Two diagonal pixels form one component; a separate pixel forms another.
        let l = Plane::from_pixels(4, 3, vec![1, 0, 0, 0, 0, 1, 0, 1, 0, 0, 0, 2]).unwrap();
        let areas = component_areas(&l, 3);
        assert_eq!(areas[1], vec![2, 1]);
        assert_eq!(areas[2], vec![1]);
    }

    #[test]
    fn group_shares_and_weights() {
        let a = count_frame(&Plane::from_pixels(4, 1, vec![0, 0, 1, 1]).unwrap(), 3, 2);
        let b = count_frame(&Plane::from_pixels(4, 1, vec![0, 0, 0, 2]).unwrap(), 3, 2);
        let g = group(&[&a, &b], 3);
        assert_eq!(g.pixel_share, vec![62.5, 25.0, 12.5]);
        assert_eq!(g.instance_share, vec![0.0, 50.0, 0.0], "class 2's single pixel is below the minimum area");
        assert_eq!(g.frames_without_objects, 1);
        assert!((g.class_weights[1] - 1.0 / (1.02f64 + 0.25).ln()).abs() < 1e-12);
        // The toolkit's bounds: p = 0 gives 1/ln 1.02 = 50.50.
        assert!((1.0 / 1.02f64.ln() - 50.498).abs() < 1e-3);
    }
}
