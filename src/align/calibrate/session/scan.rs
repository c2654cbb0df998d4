//! Finding the capture pairs in a folder: the RGB and thermal folders (by name, or by what their
//! images look like), and the pairing of their files by stem or by the number both names share.

use super::*;

/// One capture pair on disk.
#[derive(Clone, Debug, PartialEq)]
pub struct CapturePair {
    /// The pair's name: the common file stem, or the number both names share.
    pub name: String,
    /// The RGB capture.
    pub rgb: PathBuf,
    /// The thermal capture.
    pub thermal: PathBuf,
}

/// The two cameras' capture folders.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CaptureFolders {
    /// The RGB camera's folder.
    pub rgb: PathBuf,
    /// The thermal camera's folder.
    pub thermal: PathBuf,
}

/// How the files of the two folders were paired.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pairing {
    /// Equal file stems (`rgb/view_03.png` with `thermal/view_03.tif`).
    SameName,
    /// The numbers in the names, leading zeros ignored (`zed_20251006_103617.png` with
    /// `thermal_20251006_103617.png`, `13020556/000029.ppm` with `5003/29.pgm`).
    SameNumbers,
}

impl Pairing {
    /// The rule in words, for messages.
    pub fn rule(self) -> &'static str {
        match self {
            Pairing::SameName => "paired by equal file names",
            Pairing::SameNumbers => "paired by the numbers in their names",
        }
    }
}

/// A capture folder's pairs, how they were paired, and the files passed over.
#[derive(Clone, Debug)]
pub struct CaptureScan {
    /// The folders read.
    pub folders: CaptureFolders,
    /// The pairs, sorted by name.
    pub pairs: Vec<CapturePair>,
    /// The rule that paired them.
    pub pairing: Pairing,
    /// Image files of kinds captures are not read from, with why.
    pub skipped: Vec<(PathBuf, String)>,
}

/// Words of folder names that say which camera a folder holds.
const THERMAL_WORDS: &[&str] = &["thermal", "therm", "ir", "lwir", "nir", "infrared", "flir", "lepton", "tir"];
const RGB_WORDS: &[&str] = &["rgb", "visible", "vis", "color", "colour", "zed", "realsense", "eo", "bgr"];

impl CaptureFolders {
    /// The capture folders of `dir`: `dir/rgb` and `dir/thermal` when both are there; else the two
    /// folders at most two levels down that hold captures, told apart by their names' words
    /// (`thermal`, `ir`, `lepton` ... against `rgb`, `visible`, `zed` ...) or, failing that, by
    /// their images (grey or 16-bit is the thermal camera's).
    pub fn find(dir: &Path) -> Result<Self, CalibrateError> {
        let (rgb, thermal) = (dir.join("rgb"), dir.join("thermal"));
        if rgb.is_dir() && thermal.is_dir() {
            return Ok(Self { rgb, thermal });
        }
        if !dir.is_dir() {
            return Err(CalibrateError::Layout { dir: dir.to_owned(), reason: "not a folder".into() });
        }
        let mut candidates = Vec::new();
        collect_capture_folders(dir, 2, &mut candidates)?;
        candidates.sort();
        let names = |list: &[PathBuf]| {
            list.iter().map(|p| p.strip_prefix(dir).unwrap_or(p).display().to_string()).collect::<Vec<_>>().join(", ")
        };
        if candidates.len() != 2 {
            let reason = match candidates.len() {
                0 => "holds neither rgb/ and thermal/ folders nor any other folder of captures (.png, .tif, .tiff, .pgm, .ppm)".to_owned(),
                1 => format!("holds one folder of captures ({}), and calibration needs one per camera", names(&candidates)),
                n => format!("holds {n} folders of captures ({}), so which two are the RGB and thermal camera is not clear", names(&candidates)),
            };
            return Err(CalibrateError::Layout { dir: dir.to_owned(), reason });
        }
        let says = |path: &Path, words: &[&str]| {
            let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("").to_ascii_lowercase();
            name.split(|c: char| !c.is_ascii_alphanumeric()).any(|token| words.contains(&token))
        };
        let (a, b) = (candidates[0].clone(), candidates[1].clone());
        let by_name = |x: &Path, y: &Path| {
            says(x, THERMAL_WORDS) && !says(y, THERMAL_WORDS) || says(y, RGB_WORDS) && !says(x, RGB_WORDS)
        };
        if by_name(&a, &b) && !by_name(&b, &a) {
            return Ok(Self { rgb: b, thermal: a });
        }
        if by_name(&b, &a) && !by_name(&a, &b) {
            return Ok(Self { rgb: a, thermal: b });
        }
        match (looks_thermal(&a), looks_thermal(&b)) {
            (Some(true), Some(false)) => Ok(Self { rgb: b, thermal: a }),
            (Some(false), Some(true)) => Ok(Self { rgb: a, thermal: b }),
            _ => Err(CalibrateError::Layout {
                dir: dir.to_owned(),
                reason: format!(
                    "holds two folders of captures ({}), and neither their names nor their images say which is the thermal camera's",
                    names(&candidates)
                ),
            }),
        }
    }
}

fn collect_capture_folders(dir: &Path, depth: u32, out: &mut Vec<PathBuf>) -> Result<(), CalibrateError> {
    let entries = std::fs::read_dir(dir).map_err(|source| CalibrateError::List { dir: dir.to_owned(), source })?;
    for entry in entries.flatten() {
        let path = entry.path();
        // Symlinked folders are followed only one level: never out of a loop.
        if !entry.file_type().is_ok_and(|t| t.is_dir()) {
            continue;
        }
        let holds = std::fs::read_dir(&path)
            .map(|list| list.flatten().any(|e| capture::is_capture_file(&e.path()) && e.path().is_file()))
            .unwrap_or(false);
        if holds {
            out.push(path);
        } else if depth > 1 {
            collect_capture_folders(&path, depth - 1, out)?;
        }
    }
    Ok(())
}

/// Whether a folder's first capture is grey (a thermal camera's), from its header only.
fn looks_thermal(dir: &Path) -> Option<bool> {
    let first =
        std::fs::read_dir(dir).ok()?.flatten().map(|e| e.path()).filter(|p| capture::is_capture_file(p)).min()?;
    let ext = first.extension()?.to_str()?.to_ascii_lowercase();
    match ext.as_str() {
        "pgm" => Some(true),
        "ppm" => Some(false),
        "png" => raster::read_png_header(&first)
            .ok()
            .map(|(_, _, c)| matches!(c, image::ColorType::L8 | image::ColorType::L16)),
        _ => None,
    }
}

/// The numbers in a stem, leading zeros dropped: `cam0_0012` -> `["0", "12"]`.
fn numbers_of(stem: &str) -> Vec<String> {
    stem.split(|c: char| !c.is_ascii_digit())
        .filter(|g| !g.is_empty())
        .map(|g| {
            let trimmed = g.trim_start_matches('0');
            if trimmed.is_empty() { "0".to_owned() } else { trimmed.to_owned() }
        })
        .collect()
}

/// Each file's pairing key under `pairing`. By numbers, a number that is the same in every file
/// of the folder (a camera id: `cam0_0012`) is not part of the key.
fn pairing_keys(stems: &[&str], pairing: Pairing) -> Vec<Option<String>> {
    match pairing {
        Pairing::SameName => stems.iter().map(|s| Some((*s).to_owned())).collect(),
        Pairing::SameNumbers => {
            let numbers: Vec<Vec<String>> = stems.iter().map(|s| numbers_of(s)).collect();
            let len = numbers.first().map_or(0, Vec::len);
            let same_shape = stems.len() > 1 && numbers.iter().all(|n| n.len() == len);
            let mut constant: Vec<bool> =
                (0..len).map(|i| same_shape && numbers.iter().all(|n| n[i] == numbers[0][i])).collect();
            // Never drop every number (one file, or a folder of equal numbers).
            if constant.iter().all(|c| *c) {
                constant.fill(false);
            }
            numbers
                .iter()
                .map(|n| {
                    let kept: Vec<&str> = n
                        .iter()
                        .enumerate()
                        .filter(|(i, _)| !constant.get(*i).copied().unwrap_or(false))
                        .map(|(_, g)| g.as_str())
                        .collect();
                    (!kept.is_empty()).then(|| kept.join("_"))
                })
                .collect()
        }
    }
}

/// Lists the capture pairs of `dir` (see [`CaptureFolders::find`]), sorted by name.
pub fn scan_captures(dir: &Path) -> Result<CaptureScan, CalibrateError> {
    scan_folders(&CaptureFolders::find(dir)?)
}

/// Lists the capture pairs of two folders: files of equal stems, or, when no stem is shared, of
/// equal numbers in their names. Unpaired files and two files with one key are errors naming
/// them; image files of kinds not read (JPEG, BMP ...) are listed in [`CaptureScan::skipped`].
pub fn scan_folders(folders: &CaptureFolders) -> Result<CaptureScan, CalibrateError> {
    let mut skipped = Vec::new();
    let mut list = |folder: &Path| -> Result<Vec<(String, PathBuf)>, CalibrateError> {
        let entries =
            std::fs::read_dir(folder).map_err(|source| CalibrateError::List { dir: folder.to_owned(), source })?;
        let mut files = Vec::new();
        for entry in entries {
            let entry = entry.map_err(|source| CalibrateError::List { dir: folder.to_owned(), source })?;
            let path = entry.path();
            if !path.is_file() {
                continue;
            }
            if capture::is_capture_file(&path) {
                if let Some(stem) = path.file_stem().and_then(|s| s.to_str()) {
                    files.push((stem.to_owned(), path));
                }
            } else if capture::is_other_image_file(&path) {
                skipped.push((path, "not read as a capture: captures are .png, .tif, .tiff, .pgm or .ppm".to_owned()));
            }
        }
        files.sort();
        Ok(files)
    };
    let rgb = list(&folders.rgb)?;
    let thermal = list(&folders.thermal)?;
    skipped.sort();
    let mut keyless = Vec::new();
    let mut keyed =
        |files: &[(String, PathBuf)], pairing: Pairing| -> Result<BTreeMap<String, PathBuf>, CalibrateError> {
            let mut map: BTreeMap<String, PathBuf> = BTreeMap::new();
            let stems: Vec<&str> = files.iter().map(|(stem, _)| stem.as_str()).collect();
            for ((_, path), key) in files.iter().zip(pairing_keys(&stems, pairing)) {
                let Some(key) = key else {
                    keyless.push(path.clone());
                    continue;
                };
                if let Some(first) = map.insert(key.clone(), path.clone()) {
                    return Err(CalibrateError::Ambiguous { first, second: path.clone(), key, rule: pairing.rule() });
                }
            }
            Ok(map)
        };
    let thermal_stems: std::collections::HashSet<&str> = thermal.iter().map(|(stem, _)| stem.as_str()).collect();
    let shares_a_stem = rgb.iter().any(|(stem, _)| thermal_stems.contains(stem.as_str()));
    let pairing =
        if shares_a_stem || rgb.is_empty() || thermal.is_empty() { Pairing::SameName } else { Pairing::SameNumbers };
    let (rgb_keys, thermal_keys) = (keyed(&rgb, pairing)?, keyed(&thermal, pairing)?);
    let relative = |path: &Path| {
        let parent =
            path.parent().and_then(|p| p.file_name()).map(|p| p.to_string_lossy().into_owned()).unwrap_or_default();
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        format!("{parent}/{name}")
    };
    let mut unpaired: Vec<String> =
        rgb_keys.iter().filter(|(k, _)| !thermal_keys.contains_key(*k)).map(|(_, p)| relative(p)).collect();
    unpaired.extend(thermal_keys.iter().filter(|(k, _)| !rgb_keys.contains_key(*k)).map(|(_, p)| relative(p)));
    // Files without a key (no digits) cannot pair by numbers.
    unpaired.extend(keyless.iter().map(|p| relative(p)));
    if !unpaired.is_empty() {
        return Err(CalibrateError::Unpaired { rule: pairing.rule(), files: unpaired });
    }
    if rgb_keys.is_empty() {
        let detail = if skipped.is_empty() {
            format!(
                "no .png, .tif, .tiff, .pgm or .ppm files in {} and {}",
                folders.rgb.display(),
                folders.thermal.display()
            )
        } else {
            format!(
                "{} image file(s) of kinds not read, e.g. {}: captures are .png, .tif, .tiff, .pgm or .ppm",
                skipped.len(),
                skipped[0].0.display()
            )
        };
        let dir = folders.rgb.parent().unwrap_or(&folders.rgb).to_owned();
        return Err(CalibrateError::Empty { dir, detail });
    }
    if rgb_keys.len() > MAX_VIEWS {
        let dir = folders.rgb.parent().unwrap_or(&folders.rgb).to_owned();
        return Err(CalibrateError::TooMany { dir, count: rgb_keys.len() });
    }
    let pairs = rgb_keys
        .into_iter()
        .filter_map(|(key, rgb_path)| {
            let thermal_path = thermal_keys.get(&key)?.clone();
            let name = match pairing {
                Pairing::SameName => key,
                Pairing::SameNumbers => rgb_path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or(key),
            };
            Some(CapturePair { name, rgb: rgb_path, thermal: thermal_path })
        })
        .collect();
    Ok(CaptureScan { folders: folders.clone(), pairs, pairing, skipped })
}
