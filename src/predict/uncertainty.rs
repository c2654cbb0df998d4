//! How unsure a model is about a whole frame, and the queue built on it: frames whose prediction is
//! least certain first, so that the frames a model would mislabel are looked at first (the active
//! learning loop of issue #32). Stored beside each prediction as
//! `<split>/predictions/<model>/uncertainty/<frame>.json`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::dataset::index::Session;
use crate::dataset::{Dataset, FrameEntry};

/// A frame's uncertainty under one model: means over its pixels of the class probabilities'
/// margin and entropy.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Uncertainty {
    /// Mean of `1 - (p1 - p2)`, the gap between the two most probable classes taken from one:
    /// 0 where the model is sure everywhere, 1 for a tie everywhere.
    pub margin: f64,
    /// Mean entropy of the class probabilities divided by `ln(classes)`: 0..=1.
    pub entropy: f64,
}

pub use crate::eval::review::UncertaintyKey;

impl Uncertainty {
    /// Whether both values are numbers in 0..=1.
    pub fn is_valid(&self) -> bool {
        let valid = |v: f64| v.is_finite() && (0.0..=1.0).contains(&v);
        valid(self.margin) && valid(self.entropy)
    }

    /// The value `key` reads.
    pub fn get(&self, key: UncertaintyKey) -> f64 {
        match key {
            UncertaintyKey::Margin => self.margin,
            UncertaintyKey::Entropy => self.entropy,
        }
    }
}

/// Sums of per-pixel uncertainties while a prediction is computed (row by row, in parallel: sums
/// add).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UncertaintySum {
    margin: f64,
    entropy: f64,
    pixels: f64,
}

impl UncertaintySum {
    /// Adds `weight` pixels whose class probabilities are `probabilities` (summing to 1), whose
    /// top two differ by `gap`.
    #[inline]
    pub fn add(&mut self, probabilities: &[f32], gap: f32, weight: f64) {
        let entropy: f32 = probabilities.iter().filter(|&&p| p > 0.0).map(|&p| -p * p.ln()).sum();
        self.margin += f64::from(1.0 - gap.clamp(0.0, 1.0)) * weight;
        self.entropy += f64::from(entropy) * weight;
        self.pixels += weight;
    }

    /// Both sums together.
    pub fn merge(self, other: Self) -> Self {
        Self {
            margin: self.margin + other.margin,
            entropy: self.entropy + other.entropy,
            pixels: self.pixels + other.pixels,
        }
    }

    /// The means, entropy normalised by `ln(classes)` (`None` for an empty frame).
    pub fn finish(self, classes: usize) -> Option<Uncertainty> {
        if self.pixels <= 0.0 {
            return None;
        }
        let norm = if classes > 1 { (classes as f64).ln() } else { 1.0 };
        Some(Uncertainty {
            margin: (self.margin / self.pixels).clamp(0.0, 1.0),
            entropy: (self.entropy / self.pixels / norm).clamp(0.0, 1.0),
        })
    }
}

/// Writes (or, for `None`, removes) the frame's stored uncertainty under `model`, atomically.
pub fn save(entry: &FrameEntry, model: &str, uncertainty: Option<&Uncertainty>) -> std::io::Result<()> {
    let path = entry.uncertainty_path(model);
    match uncertainty {
        Some(u) => {
            if let Some(dir) = path.parent() {
                std::fs::create_dir_all(dir)?;
            }
            let json = serde_json::to_vec(u).map_err(std::io::Error::other)?;
            crate::base::raster::write_file_atomic(&path, &json)
        }
        None => match std::fs::remove_file(&path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
            _ => Ok(()),
        },
    }
}

/// Reads the frame's stored uncertainty under `model` (`Ok(None)`: none stored).
pub fn load(entry: &FrameEntry, model: &str) -> Result<Option<Uncertainty>, String> {
    read(&entry.uncertainty_path(model))
}

/// [`load`] through the dataset's index (a file unchanged since it was last read is not read).
pub fn load_indexed(entry: &FrameEntry, model: &str, index: Option<&Session>) -> Result<Option<Uncertainty>, String> {
    read_indexed(&entry.uncertainty_path(model), index)
}

/// Reads the uncertainty stored beside a prediction file (`<dir>/<frame>.png` ->
/// `<dir>/uncertainty/<frame>.json`; `Ok(None)`: none stored), through the dataset's index.
pub fn load_beside(prediction: &Path, index: Option<&Session>) -> Result<Option<Uncertainty>, String> {
    let (Some(dir), Some(stem)) = (prediction.parent(), prediction.file_stem()) else { return Ok(None) };
    let mut name = stem.to_owned();
    name.push(".json");
    read_indexed(&dir.join("uncertainty").join(name), index)
}

/// The index tag of a stored uncertainty (the file's checked values).
const INDEX_TAG: &str = "uncertainty-v1";

fn read_indexed(path: &Path, index: Option<&Session>) -> Result<Option<Uncertainty>, String> {
    let Some(index) = index else { return read(path) };
    match index.derived(&[path], INDEX_TAG, || read(path))? {
        Some(u) if u.is_valid() => Ok(Some(u)),
        // Not stored, or a damaged index entry: the file decides.
        _ => read(path),
    }
}

fn read(path: &Path) -> Result<Option<Uncertainty>, String> {
    let bytes = match crate::base::files::read_bounded(path, 4096) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(format!("{}: {e}", path.display())),
    };
    let u: Uncertainty = serde_json::from_slice(&bytes).map_err(|e| format!("{}: {e}", path.display()))?;
    if !u.is_valid() {
        return Err(format!("{}: values outside 0..1", path.display()));
    }
    Ok(Some(u))
}

/// Frames ordered least certain first under one prediction set.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Ranking {
    /// Dataset index and uncertainty, least certain first (ties in dataset order).
    pub ranked: Vec<(usize, Uncertainty)>,
    /// Frames predicted before uncertainties were stored (predict them again with `--overwrite`).
    pub without_scores: Vec<usize>,
    /// Frames with no prediction in the set.
    pub unpredicted: usize,
    /// `file: reason` for each unreadable uncertainty file.
    pub unreadable: Vec<String>,
}

/// Ranks `frames` (dataset indices) by `key`, least certain first, from `model`'s stored set.
pub fn rank(dataset: &Dataset, model: &str, frames: &[usize], key: UncertaintyKey) -> Ranking {
    rank_indexed(dataset, model, frames, key, dataset.index_session().as_ref())
}

/// [`rank`] with the dataset's index session (stored uncertainties unchanged since they were last
/// read come from there).
pub fn rank_indexed(
    dataset: &Dataset,
    model: &str,
    frames: &[usize],
    key: UncertaintyKey,
    index: Option<&Session>,
) -> Ranking {
    let mut ranking = Ranking::default();
    for &i in frames {
        let Ok(entry) = dataset.frame(i) else { continue };
        match load_indexed(entry, model, index) {
            Ok(Some(u)) => ranking.ranked.push((i, u)),
            Ok(None) if entry.prediction_paths(model).0.exists() => ranking.without_scores.push(i),
            Ok(None) => ranking.unpredicted += 1,
            Err(e) => ranking.unreadable.push(e),
        }
    }
    ranking.ranked.sort_by(|(ia, a), (ib, b)| b.get(key).total_cmp(&a.get(key)).then(ia.cmp(ib)));
    ranking
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sums_give_means_normalised_by_the_class_count() {
        let mut s = UncertaintySum::default();
        // A sure pixel and a three-way tie.
        s.add(&[1.0, 0.0, 0.0], 1.0, 1.0);
        let third = 1.0 / 3.0;
        s.add(&[third, third, third], 0.0, 1.0);
        let u = s.finish(3).unwrap();
        assert!((u.margin - 0.5).abs() < 1e-6, "{u:?}");
        assert!((u.entropy - 0.5).abs() < 1e-6, "{u:?}");
        assert_eq!(UncertaintySum::default().finish(3), None);
        let halves = s.merge(s).finish(3).unwrap();
        assert!((halves.margin - u.margin).abs() < 1e-12);
    }

    #[test]
    fn stored_uncertainties_rank_least_certain_first_and_bad_files_are_named() {
        let dir = tempfile::tempdir().unwrap();
        crate::dataset::synth::generate(
            dir.path(),
            &crate::dataset::synth::SynthOptions { frames: 4, width: 16, height: 16, seed: 1 },
        )
        .unwrap();
        let d = Dataset::open(dir.path()).unwrap();
        let values = [0.2, 0.7, 0.4];
        for (i, v) in values.iter().enumerate() {
            let mut p = crate::predict::Prediction::from_literal(&[0; 256], &[255; 256], 16);
            p.uncertainty = Some(Uncertainty { margin: *v, entropy: 1.0 - v });
            crate::predict::store::save(&d.frames()[i], "net", &p).unwrap();
        }
        std::fs::write(d.frames()[2].uncertainty_path("net"), b"{\"margin\": 7}").unwrap();
        let r = rank(&d, "net", &[0, 1, 2, 3], UncertaintyKey::Margin);
        assert_eq!(r.ranked.iter().map(|x| x.0).collect::<Vec<_>>(), vec![1, 0]);
        assert_eq!(r.unpredicted, 1);
        assert_eq!(r.unreadable.len(), 1);
        assert!(r.unreadable[0].contains("uncertainty"), "{:?}", r.unreadable);
        let by_entropy = rank(&d, "net", &[0, 1], UncertaintyKey::Entropy);
        assert_eq!(by_entropy.ranked.iter().map(|x| x.0).collect::<Vec<_>>(), vec![0, 1]);
        save(&d.frames()[0], "net", None).unwrap();
        assert_eq!(rank(&d, "net", &[0], UncertaintyKey::Margin).without_scores, vec![0]);
    }
}
