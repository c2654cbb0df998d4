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
    /// The stroke each sample came from, unique across frames: validation holds out whole
    /// strokes, because the pixels of one stroke are near-duplicates of each other.
    pub(super) groups: Vec<u32>,
    /// Stroke ids already given out (the next frame's strokes are numbered after them).
    next_group: u32,
}

impl Samples {
    /// An empty set for rows of `features` bytes.
    pub fn new(features: usize) -> Self {
        Self { features, x: Vec::new(), y: Vec::new(), groups: Vec::new(), next_group: 0 }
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

    /// The stroke of every sample (see [`Samples::add_strokes`]).
    pub fn groups(&self) -> &[u32] {
        &self.groups
    }

    fn push(&mut self, stack: &FeatureStack, pixel: usize, class: u8, group: u32) {
        self.x.extend_from_slice(stack.pixel(pixel));
        self.y.push(class);
        self.groups.push(group);
    }

    /// Adds annotated pixels of `map` (ids below `classes`; [`super::NOT_ANNOTATED`] and other ids are
    /// skipped), at most `max_per_class` per class, chosen uniformly with `seed`. Each 8-connected
    /// piece of one class counts as a stroke. Returns the count.
    pub fn add_map(
        &mut self,
        stack: &FeatureStack,
        map: &Labels,
        classes: usize,
        max_per_class: usize,
        seed: u64,
    ) -> Result<usize, LearnError> {
        let strokes = super::strokes::with_ids(map.clone());
        self.add_strokes(stack, &strokes, classes, max_per_class, seed)
    }

    /// [`Samples::add_map`] with the strokes known (the bench's generated scribbles; pixels of id 0
    /// form one more stroke).
    pub fn add_strokes(
        &mut self,
        stack: &FeatureStack,
        strokes: &super::strokes::Strokes,
        classes: usize,
        max_per_class: usize,
        seed: u64,
    ) -> Result<usize, LearnError> {
        let map = &strokes.map;
        if strokes.ids.size() != map.size() {
            return Err(LearnError::Mismatch("stroke ids and scribbles differ in size".into()));
        }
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
        let base = self.next_group;
        self.next_group = base.saturating_add(strokes.count as u32 + 1);
        let ids = strokes.ids.pixels();
        for (class, mut pixels) in by_class.into_iter().enumerate() {
            if pixels.len() > max_per_class {
                pixels.shuffle(&mut rng);
                pixels.truncate(max_per_class);
                pixels.sort_unstable();
            }
            for p in pixels {
                self.push(stack, p as usize, class as u8, base.saturating_add(ids[p as usize] as u32));
                added += 1;
            }
        }
        Ok(added)
    }
}
