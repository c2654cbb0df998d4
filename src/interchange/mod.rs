//! Labels in and out of the formats other tools read and write: CVAT "Segmentation mask 1.1"
//! ([`cvat`]), COCO instances JSON with polygons or RLE ([`coco`]), labelme JSON ([`labelme`]) and
//! Datumaro JSON ([`datumaro`]). Export ([`export`]) writes the chosen frames with their images;
//! import reads another tool's files into [`SourceLabels`] (names as that tool spells them), maps
//! the names to the dataset's classes ([`mapping`]) and writes the frames through the workflow's
//! rules ([`import`]). The pixel rules of the other side are ported exactly: pycocotools' RLE and
//! polygon filler ([`crate::base::rle`], [`polygon`]), Pillow's drawing for labelme ([`pil`]).

pub mod coco;
pub mod cvat;
pub mod datumaro;
pub mod export;
pub mod import;
pub mod instances;
pub mod labelme;
pub mod mapping;
pub mod pil;
pub mod polygon;

use std::path::{Component, Path, PathBuf};
use std::sync::Arc;

use serde::Serialize;

use crate::base::raster::Plane;

/// A format labels move in or out in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum InterchangeFormat {
    /// The dataset's own layout (PST900 or MFNet class-id PNGs), export only.
    Pst900,
    /// CVAT "Segmentation mask 1.1" (Pascal VOC style folders).
    CvatMask,
    /// COCO instances JSON.
    Coco,
    /// labelme JSON, one file per image.
    Labelme,
    /// Datumaro JSON.
    Datumaro,
}

impl InterchangeFormat {
    /// Every format, in menu order.
    pub const ALL: [InterchangeFormat; 5] = [
        InterchangeFormat::Pst900,
        InterchangeFormat::CvatMask,
        InterchangeFormat::Coco,
        InterchangeFormat::Labelme,
        InterchangeFormat::Datumaro,
    ];

    /// The formats an import reads.
    pub const IMPORTS: [InterchangeFormat; 4] =
        [InterchangeFormat::CvatMask, InterchangeFormat::Coco, InterchangeFormat::Labelme, InterchangeFormat::Datumaro];

    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            InterchangeFormat::Pst900 => "pst900",
            InterchangeFormat::CvatMask => "cvat-mask",
            InterchangeFormat::Coco => "coco",
            InterchangeFormat::Labelme => "labelme",
            InterchangeFormat::Datumaro => "datumaro",
        }
    }

    /// The name people know it by.
    pub fn title(self) -> &'static str {
        match self {
            InterchangeFormat::Pst900 => "dataset layout (class-id PNGs)",
            InterchangeFormat::CvatMask => "CVAT Segmentation mask 1.1",
            InterchangeFormat::Coco => "COCO instances JSON",
            InterchangeFormat::Labelme => "labelme JSON",
            InterchangeFormat::Datumaro => "Datumaro JSON",
        }
    }

    /// What the format keeps and loses, in one line (the user guide's table in short).
    pub fn summary(self) -> &'static str {
        match self {
            InterchangeFormat::Pst900 => {
                "everything: every modality's file byte for byte, labels as class ids, a manifest of label hashes"
            }
            InterchangeFormat::CvatMask => {
                "class and instance masks in colour, labelmap.txt, RGB as JPEGImages/*.png; no thermal, no review state"
            }
            InterchangeFormat::Coco => {
                "one exact polygon (or RLE) per connected piece, background implicit; thermal named in a key COCO tools ignore"
            }
            InterchangeFormat::Labelme => {
                "one mask shape per connected piece beside each RGB image; thermal in the file's rgbt key"
            }
            InterchangeFormat::Datumaro => "RLE masks per connected piece, every class, thermal as an item attribute",
        }
    }
}

impl std::fmt::Display for InterchangeFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for InterchangeFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|f| f.name() == s)
            .ok_or_else(|| format!("unknown format {s:?} (one of {})", Self::ALL.map(|f| f.name()).join(", ")))
    }
}

/// Errors of an export or import.
#[derive(Debug, thiserror::Error)]
pub enum InterchangeError {
    /// A file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// A file could not be written.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// JSON that does not parse or has the wrong shape.
    #[error("malformed JSON in {path}: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// Parser error with line and column.
        source: serde_json::Error,
    },
    /// A file that parses but breaks the format's rules.
    #[error("{path}: {reason}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// Source classes that match no class of the dataset.
    #[error(
        "no class of the dataset ({classes}) matches {}: map them with --map FILE (lines `source name -> class name or id`)",
        names.join(", ")
    )]
    Unmapped {
        /// Every unmatched source name that labels at least one pixel.
        names: Vec<String>,
        /// The dataset's class names.
        classes: String,
    },
    /// Frames that cannot be decoded: an export does not vouch for broken files.
    #[error("not exporting: {} frame(s) cannot be read: {}", .0.len(), .0.join("; "))]
    Unreadable(Vec<String>),
    /// Nothing to do.
    #[error("{0}")]
    Nothing(String),
    /// The user stopped it.
    #[error("cancelled; nothing was written")]
    Cancelled,
    /// The dataset refused a write.
    #[error(transparent)]
    Dataset(#[from] crate::dataset::DatasetError),
}

/// Draws one source frame's labels at a size: `k` where the source class `names[k - 1]` was
/// painted, 0 where nothing was; with the pixels painted by two objects of different classes.
pub type Draw = Arc<dyn Fn((u32, u32)) -> Result<(Plane<u8>, u64), String> + Send + Sync>;

/// One frame's labels as another tool has them, not yet drawn: an import matches frames to the
/// dataset by name first and draws only those that match, one at a time, so memory follows the
/// dataset's frames and not what a source file declares.
#[derive(Clone)]
pub struct SourceFrame {
    /// Subset / split the source puts it in, if any.
    pub subset: Option<String>,
    /// Frame name (the image's file stem).
    pub name: String,
    /// The file it was read from.
    pub file: PathBuf,
    /// The image size the source gives (width, height); `None` where it gives none (the dataset
    /// frame's size is used, as Datumaro and labelme take it from the image).
    pub size: Option<(u32, u32)>,
    draw: Draw,
}

impl std::fmt::Debug for SourceFrame {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SourceFrame")
            .field("subset", &self.subset)
            .field("name", &self.name)
            .field("file", &self.file)
            .field("size", &self.size)
            .finish_non_exhaustive()
    }
}

impl SourceFrame {
    /// A frame drawn by `draw` when asked.
    pub fn new(subset: Option<String>, name: String, file: PathBuf, size: Option<(u32, u32)>, draw: Draw) -> Self {
        Self { subset, name, file, size, draw }
    }

    /// A frame already drawn (tests, and sources that are planes already).
    pub fn drawn(subset: Option<String>, name: String, file: PathBuf, labels: Plane<u8>, overlaps: u64) -> Self {
        let size = labels.size();
        let labels = Arc::new(labels);
        let draw: Draw = Arc::new(move |_| Ok(((*labels).clone(), overlaps)));
        Self { subset, name, file, size: Some(size), draw }
    }

    /// The labels at `size` (the dataset frame's), with the overlap count. Refuses an empty size,
    /// one past the pixel limit, or a plane that cannot be allocated, before drawing.
    pub fn draw(&self, size: (u32, u32)) -> Result<(Plane<u8>, u64), String> {
        let (w, h) = size;
        if w == 0 || h == 0 || w as u64 * h as u64 > crate::base::raster::max_pixels() {
            return Err(format!("{}: size {w}x{h} is empty or larger than the pixel limit", self.file.display()));
        }
        let (labels, overlaps) = (self.draw)(size).map_err(|e| {
            let file = self.file.display().to_string();
            if e.contains(&file) { e } else { format!("{file}: {e}") }
        })?;
        if labels.size() != size {
            let (lw, lh) = labels.size();
            return Err(format!("{}: the labels are {lw}x{lh} but the frame is {w}x{h}", self.file.display()));
        }
        Ok((labels, overlaps))
    }
}

/// A blank label plane, or an error where the memory cannot be had (never an abort).
pub fn blank_plane(width: u32, height: u32) -> Result<Plane<u8>, String> {
    let n = width as usize * height as usize;
    let mut pixels = Vec::new();
    pixels.try_reserve_exact(n).map_err(|_| format!("no memory for a {width}x{height} label plane"))?;
    pixels.resize(n, 0u8);
    Plane::from_pixels(width, height, pixels).ok_or_else(|| format!("{width}x{height} is not a plane"))
}

/// A frame an import could not read, and why.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Skipped {
    /// The frame (or file) name.
    pub frame: String,
    /// The reason, naming the file.
    pub reason: String,
}

/// Everything an import read, before mapping to the dataset's classes.
#[derive(Clone, Debug, Default)]
pub struct SourceLabels {
    /// Source class names; pixel value `k` in a frame is `names[k - 1]`.
    pub names: Vec<String>,
    /// The frames read completely.
    pub frames: Vec<SourceFrame>,
    /// Frames left out, with the reason.
    pub skipped: Vec<Skipped>,
    /// Things read but not used (bounding boxes, key points), for the report.
    pub notes: Vec<String>,
}

impl SourceLabels {
    /// The pixel value of source class `name`, adding it when new (at most 255 classes).
    pub fn class_index(&mut self, name: &str) -> Result<u8, String> {
        if let Some(i) = self.names.iter().position(|n| n == name) {
            return Ok(i as u8 + 1);
        }
        if self.names.len() >= 255 {
            return Err(format!("more than 255 classes (at {name:?})"));
        }
        self.names.push(name.to_owned());
        Ok(self.names.len() as u8)
    }
}

/// Resolves an image path written inside `file` (relative to its folder, with `/` or the `\\`
/// labelme writes on Windows) and refuses it where it is absolute or ends outside `root`, the folder
/// the user named: `..\\images\\x.jpg` beside an `annotations/` folder is fine when both are under it.
pub fn resolve_inside(root: &Path, file: &Path, path: &str) -> Result<PathBuf, String> {
    let normal = path.replace('\\', "/");
    let refuse = |why: &str| format!("{}: image path {path:?} {why}; refused", file.display());
    if normal.is_empty() {
        return Err(format!("{}: empty image path", file.display()));
    }
    let drive = normal.as_bytes().get(1) == Some(&b':') && normal.as_bytes()[0].is_ascii_alphabetic();
    if normal.starts_with('/') || drive {
        return Err(refuse("is absolute"));
    }
    let base = file.parent().unwrap_or(Path::new(""));
    let resolved = lexical(&base.join(&normal));
    // The root as the user typed it may hold `..` too (`import ../labels ds`): compared alike.
    if !resolved.starts_with(lexical(root)) {
        return Err(refuse(&format!("leaves the folder imported ({})", root.display())));
    }
    Ok(resolved)
}

/// `path` with `.` dropped and each `..` taking the component before it away, without touching
/// the file system (a relative path keeps the `..` it starts with).
fn lexical(path: &Path) -> PathBuf {
    let mut out: Vec<Component> = Vec::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => match out.last() {
                Some(Component::Normal(_)) => {
                    out.pop();
                }
                // Above the root is the root.
                Some(Component::RootDir | Component::Prefix(_)) => {}
                _ => out.push(c),
            },
            other => out.push(other),
        }
    }
    out.iter().collect()
}

/// Refuses a relative path from another tool's file that is absolute or leaves its folder (`..`),
/// so that nothing outside the source is ever read because a file said so.
pub fn check_inside(path: &str, file: &Path) -> Result<PathBuf, String> {
    let p = Path::new(path);
    if path.is_empty() {
        return Err(format!("{}: empty image path", file.display()));
    }
    for c in p.components() {
        match c {
            Component::Normal(_) | Component::CurDir => {}
            _ => {
                return Err(format!(
                    "{}: image path {path:?} leaves the source folder (absolute or ..); refused",
                    file.display()
                ));
            }
        }
    }
    Ok(p.to_owned())
}

/// The frame name of an image path: its file stem (`images/train/000140.png` -> `000140`).
pub fn stem_of(path: &str) -> String {
    let normal = path.replace('\\', "/");
    let base = normal.rsplit('/').next().unwrap_or(&normal);
    match base.rfind('.') {
        Some(i) if i > 0 => base[..i].to_owned(),
        _ => base.to_owned(),
    }
}

/// Reads a JSON file of at most `limit` bytes into `T`, naming the file in every error.
pub(crate) fn read_json<T: serde::de::DeserializeOwned>(path: &Path, limit: u64) -> Result<T, InterchangeError> {
    let text = crate::base::files::read_bounded_text(path, limit)
        .map_err(|source| InterchangeError::Read { path: path.to_owned(), source })?;
    serde_json::from_str(&text).map_err(|source| InterchangeError::Json { path: path.to_owned(), source })
}

/// Writes `value` as JSON atomically.
pub(crate) fn write_json<T: Serialize>(path: &Path, value: &T, pretty: bool) -> Result<(), InterchangeError> {
    let text = if pretty { serde_json::to_vec_pretty(value) } else { serde_json::to_vec(value) }
        .map_err(|e| InterchangeError::Write { path: path.to_owned(), source: std::io::Error::other(e) })?;
    write_bytes(path, &text)
}

/// Writes bytes atomically, creating the folder.
pub(crate) fn write_bytes(path: &Path, bytes: &[u8]) -> Result<(), InterchangeError> {
    let err = |source| InterchangeError::Write { path: path.to_owned(), source };
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(err)?;
    }
    crate::base::raster::write_file_atomic(path, bytes).map_err(err)
}

/// Largest JSON file an import reads (a COCO file for a few thousand frames is far smaller).
pub const MAX_JSON_FILE: u64 = 2 << 30;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn image_paths_resolve_inside_roots_typed_with_dots_and_leave_only_when_they_do() {
        // Roots as people type them: with `..` inside, relative from above.
        for root in ["/work/main/../shared/x", "../shared/x", "./x", "x"] {
            let root = Path::new(root);
            let json = root.join("annotations/a.json");
            let inside = resolve_inside(root, &json, "..\\images\\a.jpg").unwrap();
            assert!(inside.ends_with("images/a.jpg"), "{root:?}: {inside:?}");
            assert!(resolve_inside(root, &root.join("a.json"), "a.jpg").is_ok(), "{root:?}");
            let e = resolve_inside(root, &json, "../../elsewhere/a.jpg").unwrap_err();
            assert!(e.contains("leaves the folder imported"), "{root:?}: {e}");
        }
        assert!(
            resolve_inside(Path::new("/r"), Path::new("/r/a.json"), "/etc/passwd").unwrap_err().contains("absolute")
        );
    }

    #[test]
    fn paths_outside_the_source_are_refused_and_stems_found() {
        let f = Path::new("/s/a.json");
        assert!(check_inside("images/a.png", f).is_ok());
        for bad in ["../a.png", "/etc/passwd", "images/../../a.png", ""] {
            let e = check_inside(bad, f).unwrap_err();
            assert!(e.contains("/s/a.json"), "{e}");
        }
        assert_eq!(stem_of("images/train/000140.png"), "000140");
        assert_eq!(stem_of("C:\\x\\b.jpg"), "b");
        assert_eq!(stem_of("noext"), "noext");
        assert_eq!("cvat-mask".parse::<InterchangeFormat>().unwrap(), InterchangeFormat::CvatMask);
        assert!("voc".parse::<InterchangeFormat>().unwrap_err().contains("cvat-mask"));
    }
}
