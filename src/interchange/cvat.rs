//! CVAT "Segmentation mask 1.1" (Pascal VOC folders as CVAT and Datumaro write them):
//! `labelmap.txt` (`name:r,g,b:parts:actions`), `ImageSets/Segmentation/<subset>.txt`,
//! `SegmentationClass/<id>.png` in the label colours and `SegmentationObject/<id>.png` with one VOC
//! palette colour per instance. We write the label map in the dataset's id order; we read masks by
//! colour through the label map and then by name (never by line order), and one-channel masks by
//! line index, as Datumaro does.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::instances::{Instances, voc_color};
use super::{InterchangeError, Skipped, SourceFrame, SourceLabels, check_inside, stem_of, write_bytes};
use crate::base::classes::ClassSet;
use crate::base::raster::{self, Labels, Mask8, Plane};

/// The label map's file name.
pub const LABELMAP: &str = "labelmap.txt";
/// Class masks.
pub const CLASS_DIR: &str = "SegmentationClass";
/// Instance masks.
pub const OBJECT_DIR: &str = "SegmentationObject";
/// Subset lists.
pub const SUBSET_DIR: &str = "ImageSets/Segmentation";
/// Images.
pub const IMAGE_DIR: &str = "JPEGImages";
/// Instance colours a `SegmentationObject` mask can hold apart.
pub const MAX_OBJECTS: u32 = 254;

/// One line of a label map.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LabelLine {
    /// Label name.
    pub name: String,
    /// Its colour, if the line gives one.
    pub color: Option<[u8; 3]>,
}

/// `labelmap.txt` for `classes` in id order. Refuses names with `:` and classes sharing a colour,
/// which a colour mask could not tell apart.
pub fn labelmap_text(classes: &ClassSet) -> Result<String, String> {
    let mut seen: HashMap<[u8; 3], &str> = HashMap::new();
    let mut text = String::from("# label:color_rgb:parts:actions\n");
    for c in &classes.classes {
        if c.name.contains(':') || c.name.contains('\n') {
            return Err(format!(
                "class name {:?} contains ':' or a line break, which labelmap.txt cannot hold",
                c.name
            ));
        }
        if let Some(other) = seen.insert(c.color, &c.name) {
            return Err(format!(
                "classes {other:?} and {:?} share the colour {:?}; a colour mask cannot tell them apart",
                c.name, c.color
            ));
        }
        let [r, g, b] = c.color;
        text.push_str(&format!("{}:{r},{g},{b}::\n", c.name));
    }
    Ok(text)
}

/// Parses `labelmap.txt` as Datumaro does: `#` lines and blank lines skipped, four `:` fields,
/// names unique, the colour field `r,g,b` or empty.
pub fn parse_labelmap(text: &str, path: &Path) -> Result<Vec<LabelLine>, InterchangeError> {
    let invalid = |n: usize, reason: String| InterchangeError::Invalid {
        path: path.to_owned(),
        reason: format!("line {}: {reason}", n + 1),
    };
    let mut lines: Vec<LabelLine> = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(':').collect();
        if fields.len() != 4 {
            return Err(invalid(
                n,
                format!("{line:?} has {} fields; a label is name:r,g,b:parts:actions", fields.len()),
            ));
        }
        let name = fields[0].trim().to_owned();
        if name.is_empty() {
            return Err(invalid(n, "empty label name".into()));
        }
        if lines.iter().any(|l| l.name == name) {
            return Err(invalid(n, format!("label {name:?} is declared twice")));
        }
        let color = if fields[1].trim().is_empty() {
            None
        } else {
            let parts: Vec<Result<u8, _>> = fields[1].split(',').map(|v| v.trim().parse::<u8>()).collect();
            match parts.as_slice() {
                [Ok(r), Ok(g), Ok(b)] => Some([*r, *g, *b]),
                _ => return Err(invalid(n, format!("colour {:?} is not r,g,b with values 0..255", fields[1]))),
            }
        };
        lines.push(LabelLine { name, color });
    }
    if lines.is_empty() {
        return Err(InterchangeError::Invalid { path: path.to_owned(), reason: "declares no labels".into() });
    }
    Ok(lines)
}

/// The `SegmentationObject` index of each instance (index 0 = none). VOC readers (Datumaro's, hence
/// CVAT's) know 256 instance colours, 255 being "void", and give each instance one class: in a frame
/// with more than 254 pieces the later pieces share one index per class.
pub fn object_indices(instances: &Instances) -> Vec<u32> {
    let n = instances.list.len() as u32;
    let mut index: Vec<u32> = (0..=n).collect();
    if n > MAX_OBJECTS {
        let mut classes: Vec<u8> = instances.list.iter().map(|i| i.class).collect();
        classes.sort_unstable();
        classes.dedup();
        let unique = MAX_OBJECTS - classes.len() as u32;
        for (k, inst) in instances.list.iter().enumerate().skip(unique as usize) {
            let rank = classes.binary_search(&inst.class).unwrap_or(0) as u32;
            index[k + 1] = unique + 1 + rank;
        }
    }
    index
}

/// Writes one frame's class and instance masks under `out`; returns the files, relative to `out`.
pub fn write_frame(
    out: &Path,
    id: &str,
    labels: &Labels,
    instances: &Instances,
    classes: &ClassSet,
) -> Result<Vec<String>, InterchangeError> {
    let table = classes.color_table();
    let (w, h) = labels.size();
    let class_rgb = Plane::from_pixels(w, h, labels.pixels().iter().map(|&v| table[v as usize]).collect());
    let index = object_indices(instances);
    let object_rgb =
        Plane::from_pixels(w, h, instances.ids.pixels().iter().map(|&k| voc_color(index[k as usize])).collect());
    let mut files = Vec::new();
    for (dir, plane) in [(CLASS_DIR, class_rgb), (OBJECT_DIR, object_rgb)] {
        let rel = format!("{dir}/{id}.png");
        let path = out.join(&rel);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(|source| InterchangeError::Write { path: path.clone(), source })?;
        }
        let plane =
            plane.ok_or_else(|| InterchangeError::Invalid { path: path.clone(), reason: "size mismatch".into() })?;
        raster::save_rgb8(&path, &plane)
            .map_err(|e| InterchangeError::Write { path: path.clone(), source: std::io::Error::other(e) })?;
        files.push(rel);
    }
    Ok(files)
}

/// Writes `labelmap.txt` and the subset lists. Subset names with `_` are refused: Datumaro's VOC
/// reader silently ignores such lists.
pub fn write_meta(
    out: &Path,
    classes: &ClassSet,
    subsets: &BTreeMap<String, Vec<String>>,
) -> Result<(), InterchangeError> {
    let labelmap =
        labelmap_text(classes).map_err(|reason| InterchangeError::Invalid { path: out.join(LABELMAP), reason })?;
    write_bytes(&out.join(LABELMAP), labelmap.as_bytes())?;
    for (subset, ids) in subsets {
        let path = out.join(SUBSET_DIR).join(format!("{subset}.txt"));
        if subset.contains('_') || subset.contains('/') {
            return Err(InterchangeError::Invalid {
                path,
                reason: format!(
                    "split {subset:?} contains '_' or '/': CVAT's and Datumaro's VOC readers skip such subset lists; export one split at a time with --split or rename it"
                ),
            });
        }
        let text: String = ids.iter().map(|id| format!("{id}\n")).collect();
        write_bytes(&path, text.as_bytes())?;
    }
    Ok(())
}

/// Finds the folder with the label map: `src` itself or a folder up to three levels below it with
/// `ImageSets/Segmentation` (a CVAT zip unpacked into a folder of its own).
fn find_root(src: &Path) -> Option<PathBuf> {
    fn walk(dir: &Path, depth: usize) -> Option<PathBuf> {
        if dir.join(LABELMAP).is_file() || dir.join(SUBSET_DIR).is_dir() {
            return Some(dir.to_owned());
        }
        if depth == 0 {
            return None;
        }
        let mut subdirs: Vec<PathBuf> =
            std::fs::read_dir(dir).ok()?.flatten().map(|e| e.path()).filter(|p| p.is_dir()).collect();
        subdirs.sort();
        subdirs.iter().find_map(|d| walk(d, depth - 1))
    }
    walk(src, 3)
}

/// Pascal VOC's classes and colours (the VOC devkit's colour map; `ignored` is its boundary
/// colour), as Datumaro's VOC format defines them.
const VOC_LABELMAP: &str = "background:0,0,0::\naeroplane:128,0,0::\nbicycle:0,128,0::\nbird:128,128,0::\n\
boat:0,0,128::\nbottle:128,0,128::\nbus:0,128,128::\ncar:128,128,128::\ncat:64,0,0::\nchair:192,0,0::\n\
cow:64,128,0::\ndiningtable:192,128,0::\ndog:64,0,128::\nhorse:192,0,128::\nmotorbike:64,128,128::\n\
person:192,128,128::\npottedplant:0,64,0::\nsheep:128,64,0::\nsofa:0,192,0::\ntrain:128,192,0::\n\
tvmonitor:0,64,128::\nignored:224,224,192::\n";

/// Reads a CVAT mask folder. Frames with an undeclared colour, a value without a label line or a
/// broken PNG are skipped with the reason.
pub fn read(src: &Path) -> Result<SourceLabels, InterchangeError> {
    let root = find_root(src).ok_or_else(|| InterchangeError::Invalid {
        path: src.to_owned(),
        reason: format!("not a CVAT mask folder: no {LABELMAP} or {SUBSET_DIR} here or below"),
    })?;
    let map_path = root.join(LABELMAP);
    let mut out = SourceLabels::default();
    // A Pascal VOC folder without labelmap.txt: Datumaro and CVAT then take VOC's own label map.
    let text = if !map_path.exists() && root.join("SegmentationClass").is_dir() {
        out.notes.push(format!(
            "{}: no {LABELMAP}: the Pascal VOC label map (21 classes and `ignored`), as Datumaro and CVAT take it",
            root.display()
        ));
        VOC_LABELMAP.to_owned()
    } else {
        crate::base::files::read_bounded_text(&map_path, crate::base::files::MAX_SMALL_FILE)
            .map_err(|source| InterchangeError::Read { path: map_path.clone(), source })?
    };
    let lines = parse_labelmap(&text, &map_path)?;
    for l in &lines {
        out.class_index(&l.name).map_err(|reason| InterchangeError::Invalid { path: map_path.clone(), reason })?;
    }
    let mut by_color: HashMap<[u8; 3], u8> = HashMap::new();
    for (i, l) in lines.iter().enumerate() {
        if let Some(c) = l.color {
            by_color.entry(c).or_insert(i as u8 + 1);
        }
    }
    // Items: from the subset lists, else every class mask.
    let mut items: Vec<(Option<String>, String)> = Vec::new();
    let subset_dir = root.join(SUBSET_DIR);
    if let Ok(entries) = std::fs::read_dir(&subset_dir) {
        let mut lists: Vec<PathBuf> =
            entries.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "txt")).collect();
        lists.sort();
        for list in lists {
            let subset = list.file_stem().map(|s| s.to_string_lossy().into_owned());
            let text = crate::base::files::read_bounded_text(&list, crate::base::files::MAX_SMALL_FILE)
                .map_err(|source| InterchangeError::Read { path: list.clone(), source })?;
            for id in text.lines().map(str::trim).filter(|l| !l.is_empty()) {
                let id = id.split_whitespace().next().unwrap_or(id).to_owned();
                check_inside(&id, &list).map_err(|reason| InterchangeError::Invalid { path: list.clone(), reason })?;
                items.push((subset.clone(), id));
            }
        }
    }
    if items.is_empty() {
        let dir = root.join(CLASS_DIR);
        let mut pngs: Vec<String> = std::fs::read_dir(&dir)
            .map_err(|source| InterchangeError::Read { path: dir.clone(), source })?
            .flatten()
            .filter_map(|e| e.file_name().to_str().and_then(|n| n.strip_suffix(".png")).map(str::to_owned))
            .collect();
        pngs.sort();
        items.extend(pngs.into_iter().map(|id| (None, id)));
    }
    let lines = std::sync::Arc::new(lines);
    let by_color = std::sync::Arc::new(by_color);
    let results: Vec<Result<SourceFrame, Skipped>> = items
        .par_iter()
        .map(|(subset, id)| {
            let path = root.join(CLASS_DIR).join(format!("{id}.png"));
            let skip = |reason: String| Skipped { frame: id.clone(), reason };
            if !path.is_file() {
                return Err(skip(format!("{}: no class mask for item {id:?} of the subset list", path.display())));
            }
            // The header now (the size to match); the pixels when the import draws the frame.
            let (w, h, _) = raster::read_png_header(&path).map_err(|e| skip(e.to_string()))?;
            let (lines, by_color, at) = (lines.clone(), by_color.clone(), path.clone());
            let draw: super::Draw = std::sync::Arc::new(move |_| decode_mask(&at, &lines, &by_color).map(|l| (l, 0)));
            Ok(SourceFrame::new(subset.clone(), stem_of(id), path, Some((w, h)), draw))
        })
        .collect();
    for r in results {
        match r {
            Ok(f) => out.frames.push(f),
            Err(s) => out.skipped.push(s),
        }
    }
    Ok(out)
}

/// Decodes one class mask into source-class indices (grey: label line + 1; colour: the labelmap's).
fn decode_mask(path: &Path, lines: &[LabelLine], by_color: &HashMap<[u8; 3], u8>) -> Result<Plane<u8>, String> {
    let mask = raster::read_mask8(path).map_err(|e| e.to_string())?;
    let labels = match mask {
        Mask8::Gray(g) => {
            if let Some(&v) = g.pixels().iter().find(|&&v| v as usize >= lines.len()) {
                return Err(format!(
                    "{}: value {v} has no line in {LABELMAP} ({} labels; a one-channel mask holds label line numbers)",
                    path.display(),
                    lines.len()
                ));
            }
            let (w, h) = g.size();
            Plane::from_pixels(w, h, g.pixels().iter().map(|&v| v + 1).collect())
                .unwrap_or_else(|| Plane::filled(w, h, 0))
        }
        Mask8::Rgb(rgb) => {
            let mut undeclared: HashMap<[u8; 3], u64> = HashMap::new();
            let mut last: Option<([u8; 3], u8)> = None;
            let px: Vec<u8> = rgb
                .pixels()
                .iter()
                .map(|c| {
                    if let Some((lc, v)) = last
                        && lc == *c
                    {
                        return v;
                    }
                    match by_color.get(c) {
                        Some(&v) => {
                            last = Some((*c, v));
                            v
                        }
                        None => {
                            *undeclared.entry(*c).or_default() += 1;
                            0
                        }
                    }
                })
                .collect();
            if !undeclared.is_empty() {
                let mut list: Vec<([u8; 3], u64)> = undeclared.into_iter().collect();
                list.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
                let shown: Vec<String> =
                    list.iter().take(8).map(|(c, n)| format!("({},{},{}) x {n} px", c[0], c[1], c[2])).collect();
                return Err(format!(
                    "{}: {} colour(s) not declared in {LABELMAP}: {}{}",
                    path.display(),
                    list.len(),
                    shown.join(", "),
                    if list.len() > 8 { ", ..." } else { "" }
                ));
            }
            let (w, h) = rgb.size();
            Plane::from_pixels(w, h, px).unwrap_or_else(|| Plane::filled(w, h, 0))
        }
    };
    Ok(labels)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labelmap_round_trips_and_bad_lines_are_named() {
        let text = labelmap_text(&ClassSet::pst900()).unwrap();
        assert!(
            text.starts_with("# label:color_rgb:parts:actions\nbackground:0,0,0::\nfire extinguisher:255,0,0::\n"),
            "{text}"
        );
        let lines = parse_labelmap(&text, Path::new("l.txt")).unwrap();
        assert_eq!(lines.len(), 5);
        assert_eq!(lines[4], LabelLine { name: "survivor".into(), color: Some([255, 255, 255]) });
        // CVAT's documentation puts a comment after the fields: Datumaro reads it as an action, so
        // we write none, and read it as Datumaro does.
        assert_eq!(parse_labelmap("a:1,2,3:: # color index 0\n", Path::new("l.txt")).unwrap()[0].name, "a");
        let err = parse_labelmap("# x\na:1,2,3:::extra\n", Path::new("l.txt")).unwrap_err().to_string();
        assert!(err.contains("l.txt") && err.contains("line 2") && err.contains("5 fields"), "{err}");
        assert!(parse_labelmap("a:1,2::\n", Path::new("l.txt")).is_err());
        assert!(
            parse_labelmap("a:1,2,3::\na:4,5,6::\n", Path::new("l.txt")).unwrap_err().to_string().contains("twice")
        );
        assert_eq!(parse_labelmap("a:::\n", Path::new("l.txt")).unwrap()[0].color, None);
        let mut same = ClassSet::pst900();
        same.classes[2].color = [255, 0, 0];
        assert!(labelmap_text(&same).unwrap_err().contains("share the colour"));
    }
}
