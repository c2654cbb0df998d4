//! Where training annotations come from: scribble files (the GUI's `<split>/scribbles/`, or any
//! folder), the labels themselves, or the benchmark scribble protocol drawn from the labels.

use std::path::{Path, PathBuf};

use rand::rngs::SmallRng;
use rand::{Rng as _, SeedableRng};

use super::{LearnError, NOT_ANNOTATED};
use crate::base::raster::{self, Labels, Plane};
use crate::dataset::{FrameData, FrameEntry};

/// Where training annotations come from, per frame.
#[derive(Clone, Debug, PartialEq)]
pub enum AnnotationSource {
    /// `<folder>/<frame>.png` scribble images.
    Folder(PathBuf),
    /// The scribbles the GUI saved (`<split>/scribbles/<frame>.png`).
    Stored,
    /// The frames' labels, sampled per class.
    Labels,
    /// Scribbles drawn from the labels by [`protocol_scribbles`] (benchmarks).
    Protocol {
        /// Seed of the strokes.
        seed: u64,
        /// Pixel budget as a fraction of the frame.
        fraction: f64,
    },
}

impl AnnotationSource {
    /// Parses `stored`, `labels`, `protocol[:SEED[:FRACTION]]` or a folder path.
    pub fn parse(spec: &str) -> Result<Self, String> {
        match spec {
            "stored" => return Ok(Self::Stored),
            "labels" => return Ok(Self::Labels),
            _ => {}
        }
        if let Some(rest) = spec.strip_prefix("protocol") {
            let mut parts = rest.split(':').skip(1);
            let seed = parts.next().map_or(Ok(1), str::parse).map_err(|e| format!("protocol seed in {spec:?}: {e}"))?;
            let fraction =
                parts.next().map_or(Ok(0.02), str::parse).map_err(|e| format!("protocol fraction in {spec:?}: {e}"))?;
            if !(0.0..=1.0).contains(&fraction) {
                return Err(format!("protocol fraction must lie in 0..1, got {fraction}"));
            }
            return Ok(Self::Protocol { seed, fraction });
        }
        let dir = PathBuf::from(spec);
        if !dir.is_dir() {
            return Err(format!(
                "{spec} is not a folder (expected a folder of <frame>.png, stored, labels or protocol)"
            ));
        }
        Ok(Self::Folder(dir))
    }

    /// True when the source reads the frames' labels (so only labelled frames can contribute).
    pub fn needs_labels(&self) -> bool {
        matches!(self, Self::Labels | Self::Protocol { .. })
    }

    /// The annotation map of one frame, or `None` when this frame has none.
    pub fn annotations(
        &self,
        entry: &FrameEntry,
        data: &FrameData,
        classes: usize,
    ) -> Result<Option<Labels>, LearnError> {
        let read = |path: PathBuf| -> Result<Option<Labels>, LearnError> {
            if path.exists() { read_scribbles(&path, data.width, data.height, classes).map(Some) } else { Ok(None) }
        };
        match self {
            Self::Folder(dir) => read(dir.join(format!("{}.png", entry.name))),
            Self::Stored => read(entry.scribble_path()),
            Self::Labels => Ok(entry.labelled.then(|| data.labels.clone())),
            Self::Protocol { seed, fraction } => {
                Ok(entry.labelled.then(|| protocol_scribbles(&data.labels, classes, *fraction, *seed)))
            }
        }
    }
}

/// Reads a scribble image: 8-bit grey, the frame's size, values below `classes` or 255.
pub fn read_scribbles(path: &Path, width: u32, height: u32, classes: usize) -> Result<Labels, LearnError> {
    let map = raster::read_labels(path, u8::MAX)?;
    if map.size() != (width, height) {
        return Err(LearnError::Mismatch(format!(
            "{} is {}x{}, its frame {width}x{height}",
            path.display(),
            map.width(),
            map.height()
        )));
    }
    if let Some((i, &v)) =
        map.pixels().iter().enumerate().find(|(_, v)| **v != NOT_ANNOTATED && **v as usize >= classes)
    {
        return Err(LearnError::Mismatch(format!(
            "{} holds {v} at pixel ({}, {}): scribbles must be class ids below {classes} or 255 (not annotated)",
            path.display(),
            i as u32 % width,
            i as u32 / width
        )));
    }
    Ok(map)
}

/// Saves scribbles atomically; an empty layer removes the file instead.
pub fn save_scribbles(path: &Path, scribbles: &Labels) -> Result<(), LearnError> {
    if scribbles.pixels().iter().all(|&v| v == NOT_ANNOTATED) {
        return match std::fs::remove_file(path) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(source) => Err(LearnError::Io { path: path.to_owned(), source }),
        };
    }
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|source| LearnError::Io { path: dir.to_owned(), source })?;
    }
    Ok(raster::save_labels(path, scribbles)?)
}

/// The scribble protocol of the benchmarks (docs/PERFORMANCE.md): for each class present in
/// `labels`, strokes of radius `radius` px along random short segments whose every pixel lies at
/// least `radius + margin` px inside the class region, until the class has its share of the pixel
/// budget `fraction * pixels` (half for background, the other half split evenly across the object
/// classes). Deterministic per `seed`.
pub fn protocol_scribbles(labels: &Labels, classes: usize, fraction: f64, seed: u64) -> Labels {
    let (w, h) = labels.size();
    let n = (w * h) as usize;
    let budget = (n as f64 * fraction) as usize;
    let present: Vec<u8> = (0..classes as u8).filter(|&c| labels.pixels().contains(&c)).collect();
    let objects = present.iter().filter(|&&c| c != 0).count().max(1);
    let radius = 2i64;
    let margin = 2i64;
    let inside = distance_inside(labels);
    let mut out = Plane::filled(w, h, NOT_ANNOTATED);
    let mut rng = SmallRng::seed_from_u64(seed);
    for &class in &present {
        let share = if class == 0 { budget / 2 } else { budget / 2 / objects };
        let candidates: Vec<u32> = (0..n as u32)
            .filter(|&i| labels.pixels()[i as usize] == class && inside[i as usize] as i64 > radius + margin)
            .collect();
        if candidates.is_empty() {
            continue;
        }
        let mut painted = 0usize;
        let mut attempts = 0;
        while painted < share && attempts < 20_000 {
            attempts += 1;
            let start = candidates[rng.random_range(0..candidates.len())];
            let (mut x, mut y) = ((start % w) as f32, (start / w) as f32);
            let angle = rng.random_range(0.0..std::f32::consts::TAU);
            let (dx, dy) = (angle.cos(), angle.sin());
            for _ in 0..rng.random_range(8..40) {
                let (xi, yi) = (x.round() as i64, y.round() as i64);
                if xi < 0 || yi < 0 || xi >= w as i64 || yi >= h as i64 {
                    break;
                }
                let i = (yi as u32 * w + xi as u32) as usize;
                if labels.pixels()[i] != class || (inside[i] as i64) <= radius + margin {
                    break;
                }
                for oy in -radius..=radius {
                    for ox in -radius..=radius {
                        if ox * ox + oy * oy > radius * radius {
                            continue;
                        }
                        let j = ((yi + oy) as u32 * w + (xi + ox) as u32) as usize;
                        if out.pixels()[j] == NOT_ANNOTATED && painted < share {
                            out.pixels_mut()[j] = class;
                            painted += 1;
                        }
                    }
                }
                x += dx;
                y += dy;
            }
        }
    }
    out
}

/// Chessboard distance of each pixel to the nearest pixel of another class or the border.
pub(crate) fn distance_inside(labels: &Labels) -> Vec<u16> {
    let (w, h) = (labels.width() as usize, labels.height() as usize);
    let px = labels.pixels();
    let mut d = vec![u16::MAX; w * h];
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let edge = x == 0 || y == 0 || x == w - 1 || y == h - 1;
            let differs =
                !edge && (px[i - 1] != px[i] || px[i + 1] != px[i] || px[i - w] != px[i] || px[i + w] != px[i]);
            if edge || differs {
                d[i] = 0;
            }
        }
    }
    // Two passes of the chamfer (chessboard) transform.
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let mut v = d[i];
            if x > 0 {
                v = v.min(d[i - 1].saturating_add(1));
            }
            if y > 0 {
                v = v.min(d[i - w].saturating_add(1));
                if x > 0 {
                    v = v.min(d[i - w - 1].saturating_add(1));
                }
                if x + 1 < w {
                    v = v.min(d[i - w + 1].saturating_add(1));
                }
            }
            d[i] = v;
        }
    }
    for y in (0..h).rev() {
        for x in (0..w).rev() {
            let i = y * w + x;
            let mut v = d[i];
            if x + 1 < w {
                v = v.min(d[i + 1].saturating_add(1));
            }
            if y + 1 < h {
                v = v.min(d[i + w].saturating_add(1));
                if x + 1 < w {
                    v = v.min(d[i + w + 1].saturating_add(1));
                }
                if x > 0 {
                    v = v.min(d[i + w - 1].saturating_add(1));
                }
            }
            d[i] = v;
        }
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn protocol_scribbles_stay_inside_their_class_and_within_budget() {
        let (w, h) = (200u32, 100u32);
        let labels = Plane::from_pixels(
            w,
            h,
            (0..w * h).map(|i| if (i % w) > 120 && (i / w) > 30 && (i / w) < 80 { 2 } else { 0 }).collect(),
        )
        .unwrap();
        let s = protocol_scribbles(&labels, 5, 0.02, 7);
        let painted: Vec<(usize, u8)> =
            s.pixels().iter().enumerate().filter(|(_, v)| **v != NOT_ANNOTATED).map(|(i, v)| (i, *v)).collect();
        assert!(painted.len() <= (w * h) as usize / 50);
        assert!(painted.len() > (w * h) as usize / 100, "{}", painted.len());
        assert!(painted.iter().all(|&(i, v)| labels.pixels()[i] == v));
        assert!(painted.iter().any(|p| p.1 == 2) && painted.iter().any(|p| p.1 == 0));
        assert_eq!(protocol_scribbles(&labels, 5, 0.02, 7), s, "deterministic");
    }

    #[test]
    fn scribble_files_are_checked_and_empty_layers_remove_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s/f.png");
        let mut s = Plane::filled(4, 3, NOT_ANNOTATED);
        s.pixels_mut()[1] = 2;
        save_scribbles(&path, &s).unwrap();
        assert_eq!(read_scribbles(&path, 4, 3, 5).unwrap(), s);
        assert!(read_scribbles(&path, 4, 3, 2).unwrap_err().to_string().contains("below 2"));
        assert!(read_scribbles(&path, 5, 3, 5).unwrap_err().to_string().contains("4x3"));
        save_scribbles(&path, &Plane::filled(4, 3, NOT_ANNOTATED)).unwrap();
        assert!(!path.exists());
    }
}
