//! Dataset layouts (PST900, MFNet), the frame index, and saving labels.
//!
//! Opening a dataset only lists folders: no image is decoded, so ten thousand frames open in a few
//! milliseconds. Frames are decoded on demand (see [`crate::dataset::cache`]).

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::frame::{FrameData, load_entry};
use super::index::{self, Session};
use super::store::DatasetConfig;
use crate::base::classes::{ClassSet, ClassSetError};
use crate::base::files;
use crate::base::raster::{self, Labels, RasterError};

/// The on-disk layout of a dataset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    /// `<split>/{rgb,thermal,thermal_raw,depth,labels}/<name>.png`.
    Pst900,
    /// `images/<name>.png` (RGBA, thermal in alpha), `labels/<name>.png`, split lists.
    Mfnet,
    /// A folder of thermal cameras' own files (FLIR R-JPEG, FFF, SEQ, 16-bit TIFF), `labels/<name>.png`.
    Camera,
}

impl Format {
    /// Lower-case name as printed by `info`.
    pub fn name(self) -> &'static str {
        match self {
            Format::Pst900 => "pst900",
            Format::Mfnet => "mfnet",
            Format::Camera => "camera",
        }
    }
}

/// An image modality a frame may have.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Modality {
    /// Colour.
    Rgb,
    /// 8-bit AGC thermal.
    Thermal,
    /// Raw 16-bit thermal counts.
    ThermalRaw,
    /// 16-bit depth, metres = value / 2560.
    Depth,
    /// Class-id label map.
    Labels,
}

impl Modality {
    /// Every modality, in display order.
    pub const ALL: [Modality; 5] =
        [Modality::Rgb, Modality::Thermal, Modality::ThermalRaw, Modality::Depth, Modality::Labels];

    /// PST900 folder name.
    pub fn folder(self) -> &'static str {
        match self {
            Modality::Rgb => "rgb",
            Modality::Thermal => "thermal",
            Modality::ThermalRaw => "thermal_raw",
            Modality::Depth => "depth",
            Modality::Labels => "labels",
        }
    }
}

/// Depth PNG value per metre (PST900 `DEPTH_SCALING`).
pub const DEPTH_UNITS_PER_METRE: f32 = 2560.0;

/// The folders a split's frames keep their files in (for MFNet: `images/` and `labels/` at the
/// root), shared by the split's frames: 100,000 frames' five full paths each were most of an open
/// dataset's memory, so a frame's paths are made when asked for.
#[derive(Debug, PartialEq, Eq, Default)]
pub struct FrameFolders {
    /// One folder per modality, in [`Modality::ALL`] order.
    dirs: [PathBuf; 5],
}

impl FrameFolders {
    /// A PST900 split's `rgb/`, `thermal/`, `thermal_raw/`, `depth/` and `labels/`.
    pub fn pst900(split_dir: &Path) -> Self {
        Self { dirs: Modality::ALL.map(|m| split_dir.join(m.folder())) }
    }

    /// An MFNet root's `images/` (the RGBA file, as the colour modality) and `labels/`.
    pub fn mfnet(root: &Path) -> Self {
        let mut dirs: [PathBuf; 5] = Default::default();
        dirs[0] = root.join("images");
        dirs[4] = root.join("labels");
        Self { dirs }
    }

    /// Only a labels folder (a folder of camera files, whose images come from the camera's file).
    pub fn labels_only(labels: &Path) -> Self {
        let mut dirs: [PathBuf; 5] = Default::default();
        dirs[4] = labels.to_owned();
        Self { dirs }
    }

    fn dir(&self, m: Modality) -> &Path {
        &self.dirs[m as usize]
    }
}

/// Where one frame's files are.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FrameEntry {
    /// File stem shared by all modalities.
    pub name: String,
    /// Split the frame belongs to ("train", "test", ...).
    pub split: String,
    folders: std::sync::Arc<FrameFolders>,
    /// A bit per modality ([`Modality`] order) that has a file.
    present: u8,
    /// A bit per modality whose file ends in `.PNG` rather than `.png`.
    upper_case: u8,
    /// Whether the label file existed when the dataset was opened.
    pub labelled: bool,
    /// For a folder of camera files: the file and frame that hold every image.
    pub camera: Option<super::camera::CameraSource>,
}

impl FrameEntry {
    /// A frame called `name` with no files yet, in `folders`.
    pub fn new(name: String, split: String, folders: std::sync::Arc<FrameFolders>) -> Self {
        Self { name, split, folders, present: 0, upper_case: 0, labelled: false, camera: None }
    }

    /// The entry with a file of modality `m` (`upper_case`: it ends in `.PNG`).
    pub fn with_file(mut self, m: Modality, upper_case: bool) -> Self {
        self.present |= 1 << m as u8;
        if upper_case {
            self.upper_case |= 1 << m as u8;
        }
        if m == Modality::Labels {
            self.labelled = true;
        }
        self
    }

    /// Whether modality `m` has a file (for labels: whether the label file existed at opening).
    pub fn has(&self, m: Modality) -> bool {
        if m == Modality::Labels { self.labelled } else { self.present & (1 << m as u8) != 0 }
    }

    /// The path of modality `m`'s file, or `None` when the frame has none (labels: see
    /// [`FrameEntry::label_path`]).
    pub fn file(&self, m: Modality) -> Option<PathBuf> {
        self.has(m).then(|| self.path_of(m))
    }

    fn path_of(&self, m: Modality) -> PathBuf {
        let dir = self.folders.dir(m);
        let ext = if self.upper_case & (1 << m as u8) != 0 { ".PNG" } else { ".png" };
        let mut file = std::ffi::OsString::with_capacity(self.name.len() + ext.len());
        file.push(&self.name);
        file.push(ext);
        let mut path = PathBuf::with_capacity(dir.as_os_str().len() + file.len() + 1);
        path.push(dir);
        path.push(file);
        path
    }

    /// Colour image (for MFNet: the RGBA file, also the thermal source).
    pub fn rgb(&self) -> Option<PathBuf> {
        self.file(Modality::Rgb)
    }

    /// 8-bit thermal (PST900 only; MFNet thermal is the RGBA file's alpha).
    pub fn thermal(&self) -> Option<PathBuf> {
        self.file(Modality::Thermal)
    }

    /// Raw 16-bit thermal.
    pub fn thermal_raw(&self) -> Option<PathBuf> {
        self.file(Modality::ThermalRaw)
    }

    /// Depth.
    pub fn depth(&self) -> Option<PathBuf> {
        self.file(Modality::Depth)
    }

    /// Where the label file is or will be written.
    pub fn label_path(&self) -> PathBuf {
        self.path_of(Modality::Labels)
    }
}

impl FrameEntry {
    /// Modalities present on disk.
    pub fn modalities(&self, format: Format) -> Vec<Modality> {
        let mut m = Vec::new();
        if let Some(camera) = &self.camera {
            if camera.has_visible {
                m.push(Modality::Rgb);
            }
            m.extend([Modality::Thermal, Modality::ThermalRaw]);
            if self.labelled {
                m.push(Modality::Labels);
            }
            return m;
        }
        if self.has(Modality::Rgb) {
            m.push(Modality::Rgb);
        }
        if self.has(Modality::Thermal) || (format == Format::Mfnet && self.has(Modality::Rgb)) {
            m.push(Modality::Thermal);
        }
        if self.has(Modality::ThermalRaw) {
            m.push(Modality::ThermalRaw);
        }
        if self.has(Modality::Depth) {
            m.push(Modality::Depth);
        }
        if self.labelled {
            m.push(Modality::Labels);
        }
        m
    }
}

/// Errors opening a dataset or loading a frame.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// The path does not exist or is not readable.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// The folder matches no known layout.
    #[error(
        "{path} is not a PST900 or MFNet dataset or a folder of thermal camera files: expected train/ or test/ with rgb/ thermal/ labels/ inside, a split folder with rgb/ etc., images/ + labels/ (MFNet), or FLIR .jpg/.fff/.seq, DJI R-JPEG or 16-bit .tif files"
    )]
    UnknownLayout {
        /// The folder.
        path: PathBuf,
    },
    /// A file sits where a folder belongs.
    #[error("{path} should be a folder but is a file")]
    NotAFolder {
        /// The path.
        path: PathBuf,
    },
    /// The class-set override is bad.
    #[error(transparent)]
    Classes(#[from] ClassSetError),
    /// An image failed to decode or had the wrong format.
    #[error(transparent)]
    Raster(#[from] RasterError),
    /// Two modalities of one frame differ in size.
    #[error("size mismatch: {a} is {aw}x{ah} but {b} is {bw}x{bh}")]
    SizeMismatch {
        /// First file.
        a: PathBuf,
        /// Its width.
        aw: u32,
        /// Its height.
        ah: u32,
        /// Second file.
        b: PathBuf,
        /// Its width.
        bw: u32,
        /// Its height.
        bh: u32,
    },
    /// The frame has no image at all to show.
    #[error("frame {name} has no RGB or thermal image")]
    NoImage {
        /// Frame name.
        name: String,
    },
    /// The dataset is read-only.
    #[error("the dataset is read-only; cannot save {path}")]
    ReadOnly {
        /// File that could not be written.
        path: PathBuf,
    },
    /// Frame index out of range.
    #[error("no frame with index {0}")]
    NoSuchFrame(usize),
    /// A camera frame's thermal lands nowhere in its visible image (degenerate picture-in-picture
    /// tags, or a mapping moved off the picture).
    #[error(
        "{path}: the thermal image lands outside the visible image with mapping {mapping:?} ({origin}): every pixel would be a hole; fix the mapping with camera-settings or the Thermal camera window"
    )]
    NoOverlap {
        /// The camera file.
        path: PathBuf,
        /// The mapping's entries.
        mapping: [f64; 9],
        /// Where the mapping came from (tags, fit, a calibration).
        origin: String,
    },
    /// A folder of camera files none of which is read.
    #[error("{path}: no camera file here is read: {}", skipped.join("; "))]
    NoCameraFrame {
        /// The folder.
        path: PathBuf,
        /// Each file skipped, with why.
        skipped: Vec<String>,
    },
    /// A thermal camera's file could not be read.
    #[error(transparent)]
    Thermal(#[from] crate::thermal::ThermalError),
    /// The dataset's `rgbt-label.json` could not be written.
    #[error("cannot write {path}: {source}")]
    ConfigWrite {
        /// The config file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// An opened dataset: its layout, classes and frame index.
#[derive(Clone, Debug)]
pub struct Dataset {
    root: PathBuf,
    pub(super) format: Format,
    classes: ClassSet,
    config: DatasetConfig,
    // Shared by clones (background jobs take one): 100,000 entries are tens of megabytes.
    pub(super) frames: std::sync::Arc<Vec<FrameEntry>>,
    splits: Vec<String>,
    warnings: Vec<String>,
    read_only: bool,
}

fn read_dir_sorted(dir: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    let mut out: Vec<PathBuf> = fs::read_dir(dir)
        .map_err(|source| DatasetError::Io { path: dir.to_owned(), source })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    out.sort();
    Ok(out)
}

/// Every `.png` in `dir` as `(stem, ends in .PNG)`, sorted by stem (empty when `dir` is absent), from the
/// index's listing when the folder is unchanged.
fn list_pngs(index: Option<&Session>, dir: &Path) -> Result<Vec<(String, bool)>, DatasetError> {
    let names = match index {
        Some(session) => session.list(dir),
        None => match fs::metadata(dir) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Ok(m) if !m.is_dir() => Err(std::io::Error::new(std::io::ErrorKind::NotADirectory, "not a folder")),
            _ => fs::read_dir(dir)
                .and_then(|entries| {
                    entries.map(|e| e.map(|e| e.file_name().into_string().ok())).filter_map(Result::transpose).collect()
                })
                .map(Some),
        },
    };
    let names = match names {
        Ok(Some(names)) => names,
        Ok(None) => return Ok(Vec::new()),
        Err(e) if e.kind() == std::io::ErrorKind::NotADirectory => {
            return Err(DatasetError::NotAFolder { path: dir.to_owned() });
        }
        Err(source) => return Err(DatasetError::Io { path: dir.to_owned(), source }),
    };
    let mut pngs: Vec<(String, bool)> = names
        .into_iter()
        // Temp files of an interrupted atomic save start with a dot; they are not frames.
        .filter(|name| !name.starts_with('.'))
        .filter_map(|mut name| {
            let upper_case = name.ends_with(".PNG");
            let stem_len = name.strip_suffix(".png").or_else(|| name.strip_suffix(".PNG"))?.len();
            name.truncate(stem_len);
            name.shrink_to_fit();
            Some((name, upper_case))
        })
        .collect();
    // Stable: the listing is mostly in order already (runs are found in linear time); of `a.png`
    // and `a.PNG` the first is kept.
    pngs.sort_by(|a, b| a.0.cmp(&b.0));
    pngs.dedup_by(|b, a| a.0 == b.0);
    Ok(pngs)
}

/// Whether a sorted listing has `stem`.
fn has_stem(listing: &[(String, bool)], stem: &str) -> bool {
    listing.binary_search_by(|(s, _)| s.as_str().cmp(stem)).is_ok()
}

/// Every stem of the sorted `listings`, in order, once, with each listing's entry for it.
fn merge<const N: usize>(listings: [Vec<(String, bool)>; N]) -> Vec<(String, [Option<bool>; N])> {
    let mut cursors = listings.map(|l| l.into_iter().peekable());
    let mut out = Vec::new();
    loop {
        let Some(next) = cursors.iter_mut().filter_map(|c| c.peek().map(|(s, _)| s)).min().cloned() else {
            return out;
        };
        let paths = std::array::from_fn(|i| cursors[i].next_if(|(s, _)| *s == next).map(|(_, p)| p));
        out.push((next, paths));
    }
}

/// A PST900 split has at least one image folder (`labels/` alone also occurs in MFNet roots).
fn is_pst_split(dir: &Path) -> bool {
    [Modality::Rgb, Modality::Thermal, Modality::ThermalRaw, Modality::Depth]
        .iter()
        .any(|m| dir.join(m.folder()).exists())
}

/// Whether new files can be created in `dir` (or, if it does not exist yet, its parent). Asked of
/// the OS rather than probed with a file: a probe would change the folder's mtime, which the index
/// reads as "files added".
fn is_writable(dir: &Path) -> bool {
    let probe_dir = if dir.is_dir() { dir } else { dir.parent().unwrap_or(dir) };
    can_create_in(probe_dir)
}

#[cfg(unix)]
fn can_create_in(dir: &Path) -> bool {
    use std::os::unix::ffi::OsStrExt;
    let Ok(path) = std::ffi::CString::new(dir.as_os_str().as_bytes()) else { return false };
    // SAFETY: `path` is a valid NUL-terminated string for the duration of the call. AT_EACCESS
    // checks with the effective ids a create would use; a read-only mount answers EROFS.
    unsafe { libc::faccessat(libc::AT_FDCWD, path.as_ptr(), libc::W_OK | libc::X_OK, libc::AT_EACCESS) == 0 }
}

#[cfg(not(unix))]
fn can_create_in(dir: &Path) -> bool {
    let probe = dir.join(format!(".rgbt-label-write-probe.{}", std::process::id()));
    match fs::File::create(&probe) {
        Ok(_) => {
            let _ = fs::remove_file(&probe);
            true
        }
        Err(_) => false,
    }
}

impl Dataset {
    /// Opens the dataset at `path`, detecting its layout. Lists files only.
    pub fn open(path: &Path) -> Result<Self, DatasetError> {
        let index = index::Session::for_root(path);
        Self::open_indexed(path, index.as_ref())
    }

    /// [`Dataset::open`] with folder listings from (and into) an index session; `None` lists
    /// every folder.
    pub fn open_indexed(path: &Path, index: Option<&Session>) -> Result<Self, DatasetError> {
        let meta = fs::metadata(path).map_err(|source| DatasetError::Io { path: path.to_owned(), source })?;
        if !meta.is_dir() {
            return Err(DatasetError::NotAFolder { path: path.to_owned() });
        }
        let root = path.to_owned();
        let config = DatasetConfig::load(&root)?;
        let mut dataset = if root.join("images").exists() && !is_pst_split(&root) {
            Self::open_mfnet(index, &root)?
        } else if is_pst_split(&root) {
            // A single split folder opened directly.
            let split = root.file_name().map_or_else(|| "split".to_owned(), |n| n.to_string_lossy().into_owned());
            let mut d = Self::empty(root.clone(), Format::Pst900, ClassSet::pst900());
            d.add_pst_split(index, &root, &split)?;
            d
        } else {
            let mut d = Self::empty(root.clone(), Format::Pst900, ClassSet::pst900());
            for dir in read_dir_sorted(&root)? {
                if dir.is_dir() && is_pst_split(&dir) {
                    let split = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
                    d.add_pst_split(index, &dir, &split)?;
                }
            }
            if d.splits.is_empty() {
                d = Self::open_camera_folder(&root)?;
            } else {
                d.sort_splits();
            }
            d
        };
        if let Some(classes) = config.classes.clone() {
            dataset.classes = classes;
        }
        std::sync::Arc::make_mut(&mut dataset.frames).shrink_to_fit();
        dataset.config = config;
        let label_dir = dataset.frames.first().and_then(|f| f.label_path().parent().map(Path::to_owned));
        dataset.read_only = !is_writable(label_dir.as_deref().unwrap_or(&dataset.root));
        if !dataset.read_only {
            dataset.sweep_stale_temp_files_indexed(index);
        }
        Ok(dataset)
    }

    /// Removes what atomic writes of killed processes left in the folders rgbt-label writes to
    /// (labels, review records, scribbles, stored predictions). Returns how many files it removed.
    pub fn sweep_stale_temp_files(&self) -> usize {
        self.sweep_stale_temp_files_indexed(None)
    }

    /// [`Dataset::sweep_stale_temp_files`], reading only the folders whose listing (from the index
    /// when unchanged) shows a temp file.
    fn sweep_stale_temp_files_indexed(&self, index: Option<&Session>) -> usize {
        let splits: BTreeSet<PathBuf> = self.frames.iter().map(FrameEntry::split_dir).collect();
        let mut dirs = Vec::new();
        for split in splits {
            dirs.extend(
                ["labels", super::store::LABELS_ORIG_DIR, super::store::REVIEW_DIR, super::store::SCRIBBLES_DIR]
                    .map(|d| split.join(d)),
            );
            let predictions = super::store::predictions_dir(&split);
            for model in fs::read_dir(&predictions).into_iter().flatten().flatten() {
                dirs.push(model.path().join("confidence"));
                dirs.push(model.path());
            }
        }
        dirs.iter()
            .filter(|d| match index.map(|s| s.any_name(d, raster::is_temp_file_name)) {
                Some(Ok(Some(any))) => any,
                Some(Ok(None)) => false,
                _ => true,
            })
            .map(|d| raster::sweep_stale_temp_files(d))
            .sum()
    }

    fn empty(root: PathBuf, format: Format, classes: ClassSet) -> Self {
        Self {
            root,
            format,
            classes,
            config: DatasetConfig::default(),
            frames: std::sync::Arc::new(Vec::new()),
            splits: Vec::new(),
            warnings: Vec::new(),
            read_only: false,
        }
    }

    /// Puts train first, then test, then the rest alphabetically, and orders frames to match.
    fn sort_splits(&mut self) {
        let rank = |s: &str| match s {
            "train" => 0,
            "val" => 1,
            "test" => 2,
            _ => 3,
        };
        self.splits.sort_by(|a, b| rank(a).cmp(&rank(b)).then(a.cmp(b)));
        let order: BTreeMap<&String, usize> = self.splits.iter().enumerate().map(|(i, s)| (s, i)).collect();
        std::sync::Arc::make_mut(&mut self.frames)
            .sort_by(|a, b| order[&a.split].cmp(&order[&b.split]).then(a.name.cmp(&b.name)));
    }

    fn add_pst_split(&mut self, index: Option<&Session>, dir: &Path, split: &str) -> Result<(), DatasetError> {
        let rgb = list_pngs(index, &dir.join("rgb"))?;
        let thermal = list_pngs(index, &dir.join("thermal"))?;
        let raw = list_pngs(index, &dir.join("thermal_raw"))?;
        let depth = list_pngs(index, &dir.join("depth"))?;
        let labels = list_pngs(index, &dir.join("labels"))?;
        let has = |m: &[(String, bool)]| !m.is_empty();
        let expected = [
            (Modality::Rgb, has(&rgb)),
            (Modality::Thermal, has(&thermal)),
            (Modality::ThermalRaw, has(&raw)),
            (Modality::Depth, has(&depth)),
        ];
        let folders = std::sync::Arc::new(FrameFolders::pst900(dir));
        for (name, files) in merge([rgb, thermal, raw, depth, labels]) {
            let mut entry = FrameEntry::new(name, split.to_owned(), folders.clone());
            for (m, file) in Modality::ALL.into_iter().zip(files) {
                if let Some(upper_case) = file {
                    entry = entry.with_file(m, upper_case);
                }
            }
            // A modality is missing when the split has that folder populated but not this frame.
            let missing: Vec<&str> = expected
                .iter()
                .filter(|(m, present_in_split)| *present_in_split && !entry.modalities(Format::Pst900).contains(m))
                .map(|(m, _)| m.folder())
                .collect();
            if !missing.is_empty() {
                self.warnings.push(format!("{split}/{}: missing {}", entry.name, missing.join(", ")));
            }
            std::sync::Arc::make_mut(&mut self.frames).push(entry);
        }
        self.splits.push(split.to_owned());
        Ok(())
    }

    /// A folder of camera files; `UnknownLayout` when it holds none.
    fn open_camera_folder(root: &Path) -> Result<Self, DatasetError> {
        let split = root
            .canonicalize()
            .ok()
            .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
            .unwrap_or_else(|| "camera".to_owned());
        let (frames, warnings) = super::camera::list_camera_frames(root, &split)?;
        if frames.is_empty() && !warnings.is_empty() {
            return Err(DatasetError::NoCameraFrame { path: root.to_owned(), skipped: warnings });
        }
        if frames.is_empty() {
            return Err(DatasetError::UnknownLayout { path: root.to_owned() });
        }
        let mut d = Self::empty(root.to_owned(), Format::Camera, ClassSet::pst900());
        d.frames = std::sync::Arc::new(frames);
        d.warnings = warnings;
        d.splits.push(split);
        Ok(d)
    }

    fn open_mfnet(index: Option<&Session>, root: &Path) -> Result<Self, DatasetError> {
        let mut d = Self::empty(root.to_owned(), Format::Mfnet, ClassSet::mfnet());
        let images = list_pngs(index, &root.join("images"))?;
        let labels = list_pngs(index, &root.join("labels"))?;
        let mut split_of: BTreeMap<String, String> = BTreeMap::new();
        for split in ["train", "val", "test"] {
            let list = root.join(format!("{split}.txt"));
            if !list.exists() {
                continue;
            }
            let text = files::read_bounded_text(&list, files::MAX_SMALL_FILE)
                .map_err(|source| DatasetError::Io { path: list.clone(), source })?;
            for line in text.lines().map(str::trim).filter(|l| !l.is_empty()) {
                let name = line.strip_suffix(".png").unwrap_or(line);
                if !has_stem(&images, name) {
                    d.warnings.push(format!("{}: lists {name}, which has no image", list.display()));
                }
                split_of.entry(name.to_owned()).or_insert_with(|| split.to_owned());
            }
        }
        let folders = std::sync::Arc::new(FrameFolders::mfnet(root));
        for (name, [image, label]) in merge([images, labels]) {
            let split = split_of.get(&name).cloned().unwrap_or_else(|| "unlisted".to_owned());
            if image.is_none() {
                d.warnings.push(format!("{name}: has a label but no image"));
            }
            let mut entry = FrameEntry::new(name, split.clone(), folders.clone());
            if let Some(upper_case) = image {
                entry = entry.with_file(Modality::Rgb, upper_case);
            }
            if let Some(upper_case) = label {
                entry = entry.with_file(Modality::Labels, upper_case);
            }
            std::sync::Arc::make_mut(&mut d.frames).push(entry);
            if !d.splits.contains(&split) {
                d.splits.push(split);
            }
        }
        d.sort_splits();
        Ok(d)
    }

    /// A session of this dataset's per-user index ([`index`]), or `None` when the index is off or
    /// the dataset is a folder of camera files (listed by reading each file's tags).
    pub fn index_session(&self) -> Option<Session> {
        if self.format == Format::Camera { None } else { Session::for_root(&self.root) }
    }

    /// Root folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Display name: the root folder's name.
    pub fn name(&self) -> String {
        self.root
            .canonicalize()
            .unwrap_or_else(|_| self.root.clone())
            .file_name()
            .map_or_else(|| self.root.display().to_string(), |n| n.to_string_lossy().into_owned())
    }

    /// Layout.
    pub fn format(&self) -> Format {
        self.format
    }

    /// The root's `rgbt-label.json`, as parsed when the dataset opened.
    pub fn config(&self) -> &DatasetConfig {
        &self.config
    }

    /// Class set (the format's, or the root's `rgbt-label.json` override).
    pub fn classes(&self) -> &ClassSet {
        &self.classes
    }

    /// All frames, grouped by split, sorted by name within a split.
    pub fn frames(&self) -> &[FrameEntry] {
        &self.frames
    }

    /// One frame.
    pub fn frame(&self, index: usize) -> Result<&FrameEntry, DatasetError> {
        self.frames.get(index).ok_or(DatasetError::NoSuchFrame(index))
    }

    /// Index of the frame with this name (first split that has it).
    pub fn find(&self, name: &str) -> Option<usize> {
        self.frames.iter().position(|f| f.name == name)
    }

    /// Split names.
    pub fn splits(&self) -> &[String] {
        &self.splits
    }

    /// Problems found while listing (missing modalities, split lists naming absent files).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// True when labels cannot be written.
    pub fn is_read_only(&self) -> bool {
        self.read_only
    }

    /// Marks a frame as labelled after its label was saved.
    pub fn set_labelled(&mut self, index: usize) {
        if self.frames.get(index).is_some_and(|f| !f.labelled)
            && let Some(f) = std::sync::Arc::make_mut(&mut self.frames).get_mut(index)
        {
            f.labelled = true;
        }
    }

    /// Decodes every modality of a frame and checks that their sizes agree.
    pub fn load_frame(&self, index: usize) -> Result<FrameData, DatasetError> {
        let entry = self.frame(index)?;
        load_entry(entry, self.format, &self.classes, &self.config.thermal_camera)
    }

    /// Replaces the `thermal_camera` settings (mappings, object parameters) and saves them in the
    /// root's `rgbt-label.json`, keeping its other keys. Frames decoded before must be decoded again.
    pub fn set_camera_settings(&mut self, settings: super::camera::CameraSettings) -> Result<PathBuf, DatasetError> {
        let path = self.root.join(super::store::DATASET_CONFIG_FILE);
        if self.read_only {
            return Err(DatasetError::ReadOnly { path });
        }
        super::store::save_camera_settings(&self.root, &settings)?;
        self.config.thermal_camera = settings;
        Ok(path)
    }

    /// Saves a frame's labels atomically. The first time an existing label file is overwritten, its
    /// original is copied to `labels_orig/`. Returns the written path.
    pub fn save_labels(&mut self, index: usize, labels: &Labels) -> Result<PathBuf, DatasetError> {
        let entry = self.frame(index)?.clone();
        let path = entry.label_path();
        if self.read_only {
            return Err(DatasetError::ReadOnly { path });
        }
        let dir = path.parent().unwrap_or(Path::new("."));
        fs::create_dir_all(dir).map_err(|source| RasterError::Write { path: path.clone(), source })?;
        if path.exists() {
            let original = entry.original_label_path();
            if !original.exists() {
                let bytes = files::read_bounded(&path, files::MAX_IMAGE_FILE)
                    .map_err(|source| RasterError::Io { path: path.clone(), source })?;
                raster::write_file_atomic(&original, &bytes)
                    .map_err(|source| RasterError::Write { path: original.clone(), source })?;
            }
        }
        raster::save_labels(&path, labels)?;
        self.set_labelled(index);
        Ok(path)
    }
}

#[cfg(test)]
mod tests;
