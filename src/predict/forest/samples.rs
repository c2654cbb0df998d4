//! Training samples: quantised feature rows of annotated pixels and their classes.

use rand::SeedableRng;
use rand::rngs::SmallRng;
use rand::seq::SliceRandom;

use super::{FeatureStack, LearnError};
use crate::base::raster::Labels;

/// Training samples: quantised feature rows and their classes.
#[derive(Clone, Debug, Default)]
pub struct Samples {
    pub(super) features: usize,
    pub(super) x: Vec<u8>,
    pub(super) y: Vec<u8>,
}

impl Samples {
    /// An empty set for rows of `features` bytes.
    pub fn new(features: usize) -> Self {
        Self { features, x: Vec::new(), y: Vec::new() }
    }

    /// Bytes per sample row.
    pub fn features(&self) -> usize {
        self.features
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.y.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }

    /// Samples per class id (length `classes`).
    pub fn per_class(&self, classes: usize) -> Vec<usize> {
        let mut n = vec![0; classes];
        for &c in &self.y {
            if let Some(v) = n.get_mut(c as usize) {
                *v += 1;
            }
        }
        n
    }

    fn push(&mut self, stack: &FeatureStack, pixel: usize, class: u8) {
        self.x.extend_from_slice(stack.pixel(pixel));
        self.y.push(class);
    }

    /// Adds annotated pixels of `map` (ids below `classes`; [`super::NOT_ANNOTATED`] and other ids are
    /// skipped), at most `max_per_class` per class, chosen uniformly with `seed`. Returns the count.
    pub fn add_map(
        &mut self,
        stack: &FeatureStack,
        map: &Labels,
        classes: usize,
        max_per_class: usize,
        seed: u64,
    ) -> Result<usize, LearnError> {
        if map.size() != (stack.width(), stack.height()) {
            return Err(LearnError::Mismatch(format!(
                "annotations are {}x{}, the frame {}x{}",
                map.width(),
                map.height(),
                stack.width(),
                stack.height()
            )));
        }
        if stack.features() != self.features {
            return Err(LearnError::Mismatch("feature count changed between frames".into()));
        }
        let mut by_class: Vec<Vec<u32>> = vec![Vec::new(); classes];
        for (i, &c) in map.pixels().iter().enumerate() {
            if (c as usize) < classes {
                by_class[c as usize].push(i as u32);
            }
        }
        let mut rng = SmallRng::seed_from_u64(seed);
        let mut added = 0;
        for (class, mut pixels) in by_class.into_iter().enumerate() {
            if pixels.len() > max_per_class {
                pixels.shuffle(&mut rng);
                pixels.truncate(max_per_class);
                pixels.sort_unstable();
            }
            for p in pixels {
                self.push(stack, p as usize, class as u8);
                added += 1;
            }
        }
        Ok(added)
    }
}
