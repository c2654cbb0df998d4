//! A random forest on 8-bit quantised features: histogram split search (256 bins per feature, as
//! LightGBM does) with weighted Gini impurity, bootstrap per tree, `sqrt(features)` candidates per
//! split, class weights for imbalance, trees trained in parallel and deterministic per seed.
//!
//! Leaves hold class probabilities; the forest averages them (as scikit-learn does), so a
//! prediction comes with its top probability (confidence) and the gap to the second (margin).

use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::base::jobs::Cancel;

/// Training settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ForestParams {
    /// Number of trees.
    pub trees: usize,
    /// Deepest split level.
    pub max_depth: u32,
    /// Fewest (bootstrap) samples in a leaf.
    pub min_samples_leaf: u32,
    /// Candidate features per split; 0 means `sqrt(features)`.
    pub features_per_split: usize,
    /// Weight classes inversely to their sample counts.
    pub balanced: bool,
    /// Seed; the same seed and data give the same forest.
    pub seed: u64,
}

impl Default for ForestParams {
    fn default() -> Self {
        Self { trees: 48, max_depth: 24, min_samples_leaf: 1, features_per_split: 0, balanced: true, seed: 1 }
    }
}

/// A tree node: a split (`x[feature] <= threshold` goes to `index`, else `index + 1`) or a leaf
/// (`index` is the leaf's row in the probability table).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Node {
    /// Feature compared.
    pub feature: u16,
    /// Largest bin that goes left.
    pub threshold: u8,
    /// True for a leaf.
    pub leaf: bool,
    /// Left child (splits) or leaf row (leaves).
    pub index: u32,
}

/// One tree: nodes (root first) and one probability row per leaf.
#[derive(Clone, Debug, PartialEq)]
pub struct Tree {
    /// Nodes; node 0 is the root.
    pub nodes: Vec<Node>,
    /// `leaves * classes` probabilities.
    pub leaf_probabilities: Vec<f32>,
}

/// A trained forest.
#[derive(Clone, Debug, PartialEq)]
pub struct Forest {
    /// Features each sample has.
    pub features: usize,
    /// Number of classes (ids `0..classes`).
    pub classes: usize,
    /// The trees.
    pub trees: Vec<Tree>,
}

/// Why a forest could not be trained.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ForestError {
    /// No samples.
    #[error("no training samples")]
    NoSamples,
    /// Shapes do not agree.
    #[error("{0}")]
    Shape(String),
    /// The job was cancelled.
    #[error("cancelled")]
    Cancelled,
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Per-class weights `n / (k * n_c)` over the classes present (absent classes get 0).
pub fn balanced_weights(y: &[u8], classes: usize) -> Vec<f64> {
    let mut counts = vec![0usize; classes];
    for &c in y {
        counts[c as usize] += 1;
    }
    let present = counts.iter().filter(|&&c| c > 0).count().max(1);
    counts.iter().map(|&c| if c == 0 { 0.0 } else { y.len() as f64 / (present as f64 * c as f64) }).collect()
}

struct Builder<'a> {
    x: &'a [u8],
    y: &'a [u8],
    features: usize,
    classes: usize,
    weight_of_class: &'a [f64],
    params: &'a ForestParams,
    features_per_split: usize,
    nodes: Vec<Node>,
    leaves: Vec<f32>,
    histogram: Vec<f64>,
    feature_order: Vec<u16>,
}

impl Builder<'_> {
    fn class_totals(&self, samples: &[u32]) -> Vec<f64> {
        let mut t = vec![0f64; self.classes];
        for &s in samples {
            let c = self.y[s as usize] as usize;
            t[c] += self.weight_of_class[c];
        }
        t
    }

    fn make_leaf(&mut self, totals: &[f64]) -> Node {
        let sum: f64 = totals.iter().sum();
        let row = (self.leaves.len() / self.classes) as u32;
        self.leaves.extend(totals.iter().map(|&t| if sum > 0.0 { (t / sum) as f32 } else { 0.0 }));
        Node { feature: 0, threshold: 0, leaf: true, index: row }
    }

    /// Best (feature, threshold) by weighted Gini over `features_per_split` non-constant candidates.
    fn best_split(&mut self, samples: &[u32], totals: &[f64], rng: &mut SmallRng) -> Option<(u16, u8)> {
        let c = self.classes;
        let total_weight: f64 = totals.iter().sum();
        // Score to maximise: sum over sides of sum_k w_k^2 / w_side (equivalent to minimising Gini).
        let parent_score = totals.iter().map(|t| t * t).sum::<f64>() / total_weight;
        let mut best: Option<(f64, u16, u8)> = None;
        let mut tried = 0usize;
        let nf = self.features;
        let min_leaf = self.params.min_samples_leaf as usize;
        for i in 0..nf {
            if tried >= self.features_per_split {
                break;
            }
            // Partial Fisher-Yates: candidates without replacement, more if some are constant.
            let j = rng.random_range(i..nf);
            self.feature_order.swap(i, j);
            let f = self.feature_order[i] as usize;
            self.histogram.iter_mut().for_each(|v| *v = 0.0);
            let mut counts = [0u32; 256];
            let (mut lo, mut hi) = (255usize, 0usize);
            for &s in samples {
                let b = self.x[s as usize * nf + f] as usize;
                let class = self.y[s as usize] as usize;
                self.histogram[b * c + class] += self.weight_of_class[class];
                counts[b] += 1;
                lo = lo.min(b);
                hi = hi.max(b);
            }
            if lo == hi {
                continue;
            }
            tried += 1;
            let mut left = vec![0f64; c];
            let mut left_n = 0usize;
            // The bin where this feature's split became the best so far, until the next occupied
            // bin is known: the threshold then goes halfway between them, as scikit-learn puts it
            // halfway between two values. Scribbles are tight clusters with wide empty gaps, and a
            // threshold at the edge of one cluster sends pixels just outside it to the other side.
            let mut pending: Option<usize> = None;
            for (b, &count) in counts.iter().enumerate().take(hi + 1).skip(lo) {
                if count == 0 {
                    continue;
                }
                if let Some(p) = pending.take()
                    && let Some(best) = best.as_mut().filter(|best| best.1 as usize == f && best.2 as usize == p)
                {
                    best.2 = ((p + b) / 2) as u8;
                }
                if b == hi {
                    break;
                }
                left_n += count as usize;
                for (l, h) in left.iter_mut().zip(&self.histogram[b * c..(b + 1) * c]) {
                    *l += h;
                }
                if left_n < min_leaf || samples.len() - left_n < min_leaf {
                    continue;
                }
                let wl: f64 = left.iter().sum();
                let wr = total_weight - wl;
                if wl <= 0.0 || wr <= 0.0 {
                    continue;
                }
                let mut sl = 0.0;
                let mut sr = 0.0;
                for (l, t) in left.iter().zip(totals) {
                    sl += l * l;
                    let r = t - l;
                    sr += r * r;
                }
                let score = sl / wl + sr / wr;
                if best.is_none_or(|(s, _, _)| score > s) {
                    best = Some((score, f as u16, b as u8));
                    pending = Some(b);
                }
            }
        }
        best.filter(|&(s, _, _)| s > parent_score + 1e-12 * total_weight).map(|(_, f, t)| (f, t))
    }

    fn build(&mut self, samples: &mut [u32], rng: &mut SmallRng) {
        // Explicit stack: (node slot, sample range, depth).
        self.nodes.push(Node { feature: 0, threshold: 0, leaf: true, index: 0 });
        let mut stack = vec![(0usize, 0usize, samples.len(), 0u32)];
        while let Some((slot, start, end, depth)) = stack.pop() {
            let part = &mut samples[start..end];
            let totals = self.class_totals(part);
            let pure = totals.iter().filter(|&&t| t > 0.0).count() <= 1;
            let small = part.len() < 2 * self.params.min_samples_leaf.max(1) as usize;
            let split = if pure || small || depth >= self.params.max_depth {
                None
            } else {
                self.best_split(part, &totals, rng)
            };
            let Some((feature, threshold)) = split else {
                self.nodes[slot] = self.make_leaf(&totals);
                continue;
            };
            // Partition in place: left samples first.
            let nf = self.features;
            let mut i = 0;
            let mut j = part.len();
            while i < j {
                if self.x[part[i] as usize * nf + feature as usize] <= threshold {
                    i += 1;
                } else {
                    j -= 1;
                    part.swap(i, j);
                }
            }
            let left = self.nodes.len();
            self.nodes.push(Node { feature: 0, threshold: 0, leaf: true, index: 0 });
            self.nodes.push(Node { feature: 0, threshold: 0, leaf: true, index: 0 });
            self.nodes[slot] = Node { feature, threshold, leaf: false, index: left as u32 };
            stack.push((left + 1, start + i, end, depth + 1));
            stack.push((left, start, start + i, depth + 1));
        }
    }
}

impl Forest {
    /// Trains on `y.len()` samples whose features are the rows of `x` (`x[s * features + f]`).
    pub fn train(
        x: &[u8],
        y: &[u8],
        features: usize,
        classes: usize,
        params: &ForestParams,
        cancel: &Cancel,
    ) -> Result<Self, ForestError> {
        if y.is_empty() {
            return Err(ForestError::NoSamples);
        }
        if features == 0 || features > u16::MAX as usize || x.len() != y.len() * features {
            return Err(ForestError::Shape(format!(
                "{} feature bytes for {} samples of {features} features",
                x.len(),
                y.len()
            )));
        }
        if classes == 0 || classes > 256 || y.iter().any(|&c| c as usize >= classes) {
            return Err(ForestError::Shape(format!("class ids must be below {classes}")));
        }
        let weights = if params.balanced { balanced_weights(y, classes) } else { vec![1.0; classes] };
        let per_split = match params.features_per_split {
            0 => ((features as f64).sqrt().round() as usize).max(1),
            n => n.min(features),
        };
        let trees: Result<Vec<Tree>, ForestError> = (0..params.trees.max(1))
            .into_par_iter()
            .map(|t| {
                if cancel.is_cancelled() {
                    return Err(ForestError::Cancelled);
                }
                let mut rng = SmallRng::seed_from_u64(splitmix(params.seed ^ splitmix(t as u64)));
                let n = y.len();
                let mut samples: Vec<u32> = (0..n).map(|_| rng.random_range(0..n as u32)).collect();
                let mut b = Builder {
                    x,
                    y,
                    features,
                    classes,
                    weight_of_class: &weights,
                    params,
                    features_per_split: per_split,
                    nodes: Vec::new(),
                    leaves: Vec::new(),
                    histogram: vec![0.0; 256 * classes],
                    feature_order: (0..features as u16).collect(),
                };
                b.build(&mut samples, &mut rng);
                Ok(Tree { nodes: b.nodes, leaf_probabilities: b.leaves })
            })
            .collect();
        Ok(Self { features, classes, trees: trees? })
    }

    /// Adds the forest's class probabilities for one sample into `sum` (length `classes`); divide
    /// by the tree count for the average.
    #[inline]
    pub fn accumulate(&self, sample: &[u8], sum: &mut [f32]) {
        let c = self.classes;
        for tree in &self.trees {
            let mut node = tree.nodes[0];
            while !node.leaf {
                let go_right = sample[node.feature as usize] > node.threshold;
                node = tree.nodes[node.index as usize + go_right as usize];
            }
            let row = &tree.leaf_probabilities[node.index as usize * c..(node.index as usize + 1) * c];
            for (s, p) in sum.iter_mut().zip(row) {
                *s += p;
            }
        }
    }

    /// Averaged class probabilities of one sample.
    pub fn predict_proba(&self, sample: &[u8]) -> Vec<f32> {
        let mut sum = vec![0f32; self.classes];
        self.accumulate(sample, &mut sum);
        let n = self.trees.len().max(1) as f32;
        sum.iter_mut().for_each(|v| *v /= n);
        sum
    }

    /// Most probable class, its probability and the margin to the second most probable.
    #[inline]
    pub fn decide(probabilities: &[f32]) -> (u8, f32, f32) {
        let (mut best, mut p1, mut p2) = (0usize, f32::MIN, f32::MIN);
        for (k, &p) in probabilities.iter().enumerate() {
            if p > p1 {
                p2 = p1;
                p1 = p;
                best = k;
            } else if p > p2 {
                p2 = p;
            }
        }
        (best as u8, p1.max(0.0), (p1 - p2.max(0.0)).max(0.0))
    }

    /// Checks every index so that prediction on any input of `features` bytes cannot go out of
    /// bounds (used after loading a file).
    pub fn validate(&self) -> Result<(), String> {
        if self.classes == 0 || self.classes > 256 {
            return Err(format!("{} classes", self.classes));
        }
        // A forest without trees would predict background everywhere, silently.
        if self.trees.is_empty() {
            return Err("the forest has no trees".into());
        }
        for (t, tree) in self.trees.iter().enumerate() {
            let leaves = tree.leaf_probabilities.len() / self.classes;
            if tree.nodes.is_empty() || tree.leaf_probabilities.len() % self.classes != 0 {
                return Err(format!("tree {t} is empty or has a ragged probability table"));
            }
            for (i, n) in tree.nodes.iter().enumerate() {
                let ok = if n.leaf {
                    (n.index as usize) < leaves
                } else {
                    // Children come after their parent, so traversal always ends.
                    (n.feature as usize) < self.features
                        && n.index as usize > i
                        && (n.index as usize + 1) < tree.nodes.len()
                };
                if !ok {
                    return Err(format!("tree {t} node {i} points outside the tree"));
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two features; class = which quadrant, with a rare class to test weighting.
    fn toy() -> (Vec<u8>, Vec<u8>) {
        let (mut x, mut y) = (Vec::new(), Vec::new());
        for a in (0..=255u32).step_by(5) {
            for b in (0..=255u32).step_by(5) {
                x.push(a as u8);
                x.push(b as u8);
                y.push((a >= 128) as u8 + 2 * (b >= 200) as u8);
            }
        }
        (x, y)
    }

    #[test]
    fn separable_toy_data_is_learnt_exactly() {
        let (x, y) = toy();
        let params = ForestParams { trees: 8, ..ForestParams::default() };
        let forest = Forest::train(&x, &y, 2, 4, &params, &Cancel::new()).unwrap();
        forest.validate().unwrap();
        let correct =
            y.iter().enumerate().filter(|(i, c)| Forest::decide(&forest.predict_proba(&x[i * 2..i * 2 + 2])).0 == **c);
        assert_eq!(correct.count(), y.len(), "every training sample classified correctly");
        // Unseen points inside the quadrants.
        for (a, b, c) in [(10u8, 10u8, 0u8), (250, 20, 1), (30, 230, 2), (240, 240, 3)] {
            let (k, p, m) = Forest::decide(&forest.predict_proba(&[a, b]));
            assert_eq!(k, c, "({a}, {b})");
            assert!(p > 0.9 && m > 0.8, "confident far from the borders: {p} {m}");
        }
    }

    #[test]
    fn the_same_seed_gives_the_same_forest_and_another_seed_does_not() {
        let (x, y) = toy();
        let noisy: Vec<u8> = y.iter().enumerate().map(|(i, &c)| if i % 7 == 0 { (c + 1) % 4 } else { c }).collect();
        let p = ForestParams { trees: 4, ..ForestParams::default() };
        let a = Forest::train(&x, &noisy, 2, 4, &p, &Cancel::new()).unwrap();
        let b = Forest::train(&x, &noisy, 2, 4, &p, &Cancel::new()).unwrap();
        assert_eq!(a, b);
        let c = Forest::train(&x, &noisy, 2, 4, &ForestParams { seed: 2, ..p }, &Cancel::new()).unwrap();
        assert_ne!(a, c);
    }

    #[test]
    fn thresholds_fall_halfway_between_the_clusters() {
        // One feature, two tight clusters at 10-12 and 200-202: every tree splits once, halfway,
        // so values just outside a cluster go with the nearer one (a threshold at 12 would send
        // 13 to the far cluster).
        let x: Vec<u8> = (0..60).map(|i| if i < 30 { 10 + (i % 3) as u8 } else { 200 + (i % 3) as u8 }).collect();
        let y: Vec<u8> = (0..60).map(|i| (i >= 30) as u8).collect();
        let forest =
            Forest::train(&x, &y, 1, 2, &ForestParams { trees: 5, ..ForestParams::default() }, &Cancel::new()).unwrap();
        for tree in &forest.trees {
            assert_eq!(tree.nodes[0].threshold, 106, "{:?}", tree.nodes[0]);
        }
        assert_eq!(Forest::decide(&forest.predict_proba(&[100])).0, 0);
        assert_eq!(Forest::decide(&forest.predict_proba(&[110])).0, 1);
    }

    #[test]
    fn balanced_weights_equalise_classes() {
        let y = [0u8, 0, 0, 1, 2, 2];
        let w = balanced_weights(&y, 4);
        assert!((w[0] * 3.0 - 2.0).abs() < 1e-12 && (w[1] - 2.0).abs() < 1e-12 && (w[2] * 2.0 - 2.0).abs() < 1e-12);
        assert_eq!(w[3], 0.0);
    }

    #[test]
    fn bad_shapes_and_cancellation_are_errors() {
        let c = Cancel::new();
        assert_eq!(Forest::train(&[], &[], 2, 2, &ForestParams::default(), &c), Err(ForestError::NoSamples));
        assert!(matches!(
            Forest::train(&[1, 2, 3], &[0, 1], 2, 2, &ForestParams::default(), &c),
            Err(ForestError::Shape(_))
        ));
        assert!(matches!(Forest::train(&[1, 2], &[5], 2, 2, &ForestParams::default(), &c), Err(ForestError::Shape(_))));
        c.cancel();
        let (x, y) = toy();
        assert_eq!(Forest::train(&x, &y, 2, 4, &ForestParams::default(), &c), Err(ForestError::Cancelled));
    }

    #[test]
    fn decide_reports_confidence_and_margin() {
        let (k, p, m) = Forest::decide(&[0.1, 0.6, 0.3]);
        assert_eq!(k, 1);
        assert!((p - 0.6).abs() < 1e-6 && (m - 0.3).abs() < 1e-6);
        let (_, p, m) = Forest::decide(&[1.0]);
        assert_eq!((p, m), (1.0, 1.0));
    }
}
