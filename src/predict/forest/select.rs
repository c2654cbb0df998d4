//! Features chosen from the scribbles themselves. The pixels of one stroke are near-duplicates of
//! each other (same place, same light, same object), so a forest scored on held-out *pixels* looks
//! perfect with any features, including ones that only encode where the strokes are. Here whole
//! strokes are held out (grouped cross-validation, [`FOLDS`] folds, each class's strokes dealt
//! across the folds), a small forest is trained per fold and candidate feature set, and the set
//! whose held-out mIoU is best is kept. The candidates are the user's configuration and its
//! modality and scale subsets, so thermal is used where it predicts strokes it has not seen, and
//! left out where it does not.

use rand::SeedableRng;
use rand::rngs::SmallRng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use super::{FeatureConfig, Forest, ForestParams, LearnError, Modalities, Samples};
use crate::base::jobs::Cancel;

/// Folds of the grouped cross-validation.
pub const FOLDS: usize = 3;
/// Trees of each validation forest (the final forest has [`ForestParams::trees`]).
const VALIDATION_TREES: usize = 6;
/// Training samples per class and fold, at most (keeps a selection of 5 sets x 3 folds near
/// 60 ms on 2 cores, inside the live update).
const VALIDATION_PER_CLASS: usize = 600;
/// Held-out samples per class and fold, at most.
const SCORED_PER_CLASS: usize = 800;
/// Another feature set must beat the user's by this much held-out mIoU to replace it. Held-out
/// strokes lie where the annotator scribbled, and a modality's worth is mostly in the regions
/// nobody scribbled: on the scribble-style bench, switching on smaller gaps lost mIoU on average
/// (docs/PERFORMANCE.md). Larger gaps are a thermal image that does not show the scene, or one
/// that only encodes position.
pub const MARGIN: f64 = 0.15;

/// JSON has no NaN: "not validated" is written as `null` and read back as NaN (model files).
mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() { s.serialize_some(v) } else { s.serialize_none() }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// Scores are equal when both are the same number or both NaN ("not validated"), so that a model
/// read back from its file equals the one written.
fn same_score(a: f64, b: f64) -> bool {
    a == b || (a.is_nan() && b.is_nan())
}

/// A feature subset that the selection tries.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Candidate {
    /// What it holds, for people ("RGB + thermal", "RGB", "RGB + thermal up to 3.5 px").
    pub name: String,
    /// Its columns in the full feature stack.
    pub columns: Vec<u16>,
    /// Held-out mIoU (on whole held-out strokes); NaN before validation.
    #[serde(with = "nan_as_null")]
    pub held_out: f64,
}

impl PartialEq for Candidate {
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name && self.columns == other.columns && same_score(self.held_out, other.held_out)
    }
}

/// What the selection chose and why.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Choice {
    /// The chosen candidate's name.
    pub name: String,
    /// Its columns in the full feature stack.
    pub columns: Vec<u16>,
    /// Its held-out mIoU; NaN when there were too few strokes to validate.
    #[serde(with = "nan_as_null")]
    pub held_out: f64,
    /// Every candidate with its score, in the order tried (the full set first).
    pub candidates: Vec<Candidate>,
    /// Strokes the validation held out.
    pub strokes: usize,
}

impl PartialEq for Choice {
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name
            && self.columns == other.columns
            && same_score(self.held_out, other.held_out)
            && self.candidates == other.candidates
            && self.strokes == other.strokes
    }
}

impl Choice {
    /// Whether the scribbles had enough strokes to validate.
    pub fn validated(&self) -> bool {
        self.held_out.is_finite()
    }

    /// One line for the Learn panel and the CLI.
    pub fn describe(&self) -> String {
        if self.validated() {
            format!("{} (held-out mIoU {:.2} on {} strokes)", self.name, self.held_out, self.strokes)
        } else {
            format!("{} (too few strokes to validate)", self.name)
        }
    }
}

fn columns_where(config: &FeatureConfig, keep: impl Fn(&str, f32) -> bool) -> Vec<u16> {
    let per_scale = config.feature_count() / (config.channel_names().len() * config.scales.len()).max(1);
    let mut out = Vec::new();
    for (c, name) in config.channel_names().into_iter().enumerate() {
        for (s, &scale) in config.scales.iter().enumerate() {
            if keep(name, scale) {
                let first = (c * config.scales.len() + s) * per_scale;
                out.extend((first..first + per_scale).map(|f| f as u16));
            }
        }
    }
    out
}

/// The feature subsets tried for `config`, the full set first: with RGB + thermal also RGB only,
/// thermal only, and thermal without its two coarsest scales (smooth large-scale thermal varies
/// little inside a stroke and a lot between strokes, so it can act as a position code); with
/// more than three scales, also every channel without the coarsest scale.
pub fn candidates(config: &FeatureConfig) -> Vec<Candidate> {
    let scales = &config.scales;
    let mut out = vec![("all features".to_owned(), columns_where(config, |_, _| true))];
    if config.modalities == Modalities::Both {
        out[0].0 = "RGB + thermal".into();
        out.push(("RGB only".into(), columns_where(config, |c, _| c != "T")));
        out.push(("thermal only".into(), columns_where(config, |c, _| c == "T")));
        if scales.len() > 2 {
            let fine = scales[scales.len() - 3];
            out.push((format!("RGB + thermal up to {fine} px"), columns_where(config, |c, s| c != "T" || s <= fine)));
        }
    }
    if scales.len() > 3 {
        let below = scales[scales.len() - 2];
        let label = if config.modalities == Modalities::Both { "RGB + thermal" } else { "all channels" };
        out.push((format!("{label} up to {below} px"), columns_where(config, |_, s| s <= below)));
    }
    out.into_iter().map(|(name, columns)| Candidate { name, columns, held_out: f64::NAN }).collect()
}

/// Which fold each sample's stroke falls in: per class, the strokes are shuffled and dealt in turn,
/// starting where the previous class stopped, so every fold gets strokes of every class that has
/// enough of them. `None` when fewer than two classes have two strokes (nothing to validate).
fn folds(samples: &Samples, classes: usize, seed: u64) -> Option<(Vec<u8>, usize)> {
    let mut strokes: Vec<Vec<u32>> = vec![Vec::new(); classes];
    for (&g, &c) in samples.groups.iter().zip(&samples.y) {
        if let Some(list) = strokes.get_mut(c as usize)
            && list.last() != Some(&g)
            && !list.contains(&g)
        {
            list.push(g);
        }
    }
    if strokes.iter().filter(|s| s.len() >= 2).count() < 2 {
        return None;
    }
    let mut rng = SmallRng::seed_from_u64(seed);
    let mut fold_of = std::collections::HashMap::new();
    let mut next = 0usize;
    let mut total = 0;
    for list in &mut strokes {
        list.sort_unstable();
        list.shuffle(&mut rng);
        for &g in list.iter() {
            fold_of.insert(g, (next % FOLDS) as u8);
            next += 1;
            total += 1;
        }
    }
    Some((samples.groups.iter().map(|g| fold_of.get(g).copied().unwrap_or(0)).collect(), total))
}

/// At most `cap` indices per class out of `indices`, chosen with `rng`.
fn capped(indices: Vec<u32>, y: &[u8], classes: usize, cap: usize, rng: &mut SmallRng) -> Vec<u32> {
    let mut by_class: Vec<Vec<u32>> = vec![Vec::new(); classes];
    for i in indices {
        by_class[y[i as usize] as usize].push(i);
    }
    let mut out = Vec::new();
    for mut list in by_class {
        if list.len() > cap {
            list.shuffle(rng);
            list.truncate(cap);
        }
        out.extend(list);
    }
    out
}

/// The rows `rows` of `samples` reduced to `columns`.
pub(super) fn project(samples: &Samples, rows: impl Iterator<Item = usize>, columns: &[u16]) -> Vec<u8> {
    let f = samples.features;
    let mut out = Vec::new();
    for r in rows {
        let row = &samples.x[r * f..(r + 1) * f];
        out.extend(columns.iter().map(|&c| row[c as usize]));
    }
    out
}

/// Strokes among `samples`.
pub fn stroke_count(samples: &Samples) -> usize {
    let mut groups = samples.groups.clone();
    groups.sort_unstable();
    groups.dedup();
    groups.len()
}

/// [`choose`], or `previous` again when it was made for the same configuration and the strokes
/// have not grown by half since (a live retrain after every stroke then costs one validation per
/// few strokes, not one per stroke; a choice is re-made at 2, 3, 5, 8, 12, ... strokes).
pub fn choose_or_reuse(
    config: &FeatureConfig,
    samples: &Samples,
    classes: usize,
    params: &ForestParams,
    previous: Option<&Choice>,
    cancel: &Cancel,
) -> Result<Choice, LearnError> {
    if let Some(p) = previous
        && p.validated()
        && p.candidates.iter().map(|c| &c.columns).eq(candidates(config).iter().map(|c| &c.columns))
        && p.columns.iter().all(|&c| (c as usize) < samples.features)
        && stroke_count(samples) * 2 < p.strokes * 3
    {
        return Ok(p.clone());
    }
    choose(config, samples, classes, params, cancel)
}

/// Chooses among [`candidates`] of `config` by grouped cross-validation on `samples` (which must
/// carry their strokes, [`Samples::add_strokes`] / [`Samples::add_map`]). With too few strokes to
/// validate, the full set is chosen and its score is NaN.
pub fn choose(
    config: &FeatureConfig,
    samples: &Samples,
    classes: usize,
    params: &ForestParams,
    cancel: &Cancel,
) -> Result<Choice, LearnError> {
    let mut candidates = candidates(config);
    let full = |candidates: Vec<Candidate>, held_out: f64, strokes: usize| {
        let first = candidates[0].clone();
        Choice { name: first.name, columns: first.columns, held_out, candidates, strokes }
    };
    if candidates.iter().any(|c| c.columns.iter().any(|&f| f as usize >= samples.features)) {
        return Err(LearnError::Mismatch("the samples do not have the configuration's features".into()));
    }
    let Some((fold, strokes)) = folds(samples, classes, params.seed) else { return Ok(full(candidates, f64::NAN, 0)) };
    if candidates.len() == 1 {
        let score = score(&candidates[0].columns, samples, &fold, classes, params, cancel)?;
        candidates[0].held_out = score;
        return Ok(full(candidates, score, strokes));
    }
    for c in &mut candidates {
        c.held_out = score(&c.columns, samples, &fold, classes, params, cancel)?;
    }
    let best = pick(&candidates.iter().map(|c| c.held_out).collect::<Vec<_>>());
    let chosen = candidates[best].clone();
    Ok(Choice { name: chosen.name, columns: chosen.columns, held_out: chosen.held_out, candidates, strokes })
}

/// The candidate to use given the held-out scores (the user's set first): the best other one if it
/// beats the user's by more than [`MARGIN`], else the user's.
fn pick(scores: &[f64]) -> usize {
    (1..scores.len())
        .filter(|&i| scores[i] > scores[0] + MARGIN)
        .max_by(|&a, &b| scores[a].total_cmp(&scores[b]))
        .unwrap_or(0)
}

/// Held-out mIoU of `columns`: per fold a small forest trained on the other folds predicts the
/// held-out strokes; the confusion of all folds is weighted so that each class counts equally
/// (scribble budgets are not class frequencies), and its IoU is averaged over the classes that
/// have held-out samples.
fn score(
    columns: &[u16],
    samples: &Samples,
    fold: &[u8],
    classes: usize,
    params: &ForestParams,
    cancel: &Cancel,
) -> Result<f64, LearnError> {
    let validation = ForestParams { trees: VALIDATION_TREES, ..params.clone() };
    let mut rng = SmallRng::seed_from_u64(params.seed ^ 0x5e1ec7);
    let mut confusion = vec![0f64; classes * classes];
    let mut held_per_class = vec![0usize; classes];
    let mut held_sets = Vec::new();
    for k in 0..FOLDS as u8 {
        let train: Vec<u32> = (0..fold.len() as u32).filter(|&i| fold[i as usize] != k).collect();
        let held: Vec<u32> = (0..fold.len() as u32).filter(|&i| fold[i as usize] == k).collect();
        let train = capped(train, &samples.y, classes, VALIDATION_PER_CLASS, &mut rng);
        let held = capped(held, &samples.y, classes, SCORED_PER_CLASS, &mut rng);
        for &i in &held {
            held_per_class[samples.y[i as usize] as usize] += 1;
        }
        held_sets.push((train, held));
    }
    for (train, held) in held_sets {
        if cancel.is_cancelled() {
            return Err(LearnError::Cancelled);
        }
        let y: Vec<u8> = train.iter().map(|&i| samples.y[i as usize]).collect();
        if held.is_empty() || y.iter().all(|&c| c == y[0]) {
            continue;
        }
        let x = project(samples, train.iter().map(|&i| i as usize), columns);
        let forest = Forest::train(&x, &y, columns.len(), classes, &validation, cancel)?;
        let mut sum = vec![0f32; classes];
        let mut row = vec![0u8; columns.len()];
        for &i in &held {
            let full = &samples.x[i as usize * samples.features..(i as usize + 1) * samples.features];
            for (r, &c) in row.iter_mut().zip(columns) {
                *r = full[c as usize];
            }
            sum.iter_mut().for_each(|v| *v = 0.0);
            forest.accumulate(&row, &mut sum);
            let (predicted, _, _) = Forest::decide(&sum);
            let truth = samples.y[i as usize] as usize;
            confusion[truth * classes + predicted as usize] += 1.0 / held_per_class[truth] as f64;
        }
    }
    let mut total = 0.0;
    let mut counted = 0;
    for c in (0..classes).filter(|&c| held_per_class[c] > 0) {
        let tp = confusion[c * classes + c];
        let row: f64 = (0..classes).map(|j| confusion[c * classes + j]).sum();
        let column: f64 = (0..classes).map(|i| confusion[i * classes + c]).sum();
        let union = row + column - tp;
        total += if union > 0.0 { tp / union } else { 0.0 };
        counted += 1;
    }
    Ok(if counted == 0 { f64::NAN } else { total / counted as f64 })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn candidates_cover_the_modalities_and_scales() {
        let config = FeatureConfig::default();
        let c = candidates(&config);
        assert_eq!(c[0].columns.len(), config.feature_count());
        assert_eq!(c[0].name, "RGB + thermal");
        let rgb = c.iter().find(|c| c.name == "RGB only").unwrap();
        assert_eq!(rgb.columns.len(), 72);
        // Thermal's columns are the last quarter of the stack.
        let t = c.iter().find(|c| c.name == "thermal only").unwrap();
        assert_eq!(t.columns, (72..96).collect::<Vec<u16>>());
        let fine = c.iter().find(|c| c.name.starts_with("RGB + thermal up to 3.5")).unwrap();
        assert_eq!(fine.columns.len(), 72 + 16);
        assert!(c.len() <= 5);
        let rgb_only = candidates(&FeatureConfig { modalities: Modalities::Rgb, ..FeatureConfig::default() });
        assert_eq!(rgb_only.len(), 2);
        assert_eq!(rgb_only[1].columns.len(), 3 * 5 * 4);
    }

    /// Samples of two features: feature 0 tells the classes apart, feature 1 is a position code
    /// (the same value along a stroke, a new one for each stroke). `strokes` strokes per class.
    fn position_coded(strokes: u32) -> Samples {
        let mut s = Samples::new(2);
        for class in 0..2u8 {
            for stroke in 0..strokes {
                let group = class as u32 * 1000 + stroke;
                for p in 0..40u32 {
                    let signal =
                        if class == 0 { 40 + (p * 7 + stroke * 13) % 60 } else { 140 + (p * 11 + stroke * 5) % 60 };
                    let position = (stroke * 37 + class as u32 * 17) % 256;
                    s.x.extend_from_slice(&[signal as u8, position as u8]);
                    s.y.push(class);
                    s.groups.push(group);
                }
            }
        }
        s
    }

    #[test]
    fn held_out_strokes_expose_a_position_code() {
        // Two-column configuration: "RGB" = feature 0, "T" = feature 1 (one channel each, one scale).
        let config = FeatureConfig { scales: vec![1.0], ..FeatureConfig::default() };
        let samples = position_coded(9);
        // Project the 2-column toy onto the configuration's layout: R, G, B carry the signal, T the
        // position, 4 features each.
        let mut wide = Samples::new(config.feature_count());
        for (i, (&y, &g)) in samples.y.iter().zip(&samples.groups).enumerate() {
            let (signal, position) = (samples.x[2 * i], samples.x[2 * i + 1]);
            for f in 0..config.feature_count() {
                wide.x.push(if f < 12 { signal.wrapping_add(f as u8) } else { position.wrapping_add(f as u8) });
            }
            wide.y.push(y);
            wide.groups.push(g);
        }
        let params = ForestParams::default();
        let choice = choose(&config, &wide, 2, &params, &Cancel::new()).unwrap();
        assert!(choice.validated());
        assert_eq!(choice.strokes, 18);
        let score = |name: &str| choice.candidates.iter().find(|c| c.name == name).unwrap().held_out;
        // The signal alone predicts unseen strokes; the position code alone cannot (held-out pixels
        // of the same strokes would score it perfect).
        assert!(score("RGB only") > 0.9, "{:?}", choice.candidates);
        assert!(score("thermal only") < 0.5, "{:?}", choice.candidates);
        // With both, the trees find the signal: no gap, so the user's set stays.
        assert!(score("RGB + thermal") > 0.9, "{:?}", choice.candidates);
        assert_eq!(choice.name, "RGB + thermal");
        assert_eq!(choice.columns.len(), config.feature_count());
    }

    #[test]
    fn another_set_replaces_the_users_only_by_a_clear_margin() {
        assert_eq!(pick(&[0.50, 0.70, 0.30]), 1);
        assert_eq!(pick(&[0.50, 0.60, 0.30]), 0, "0.10 is within the margin");
        assert_eq!(pick(&[0.40, 0.60, 0.70]), 2, "the best of those past the margin");
        assert_eq!(pick(&[0.90]), 0);
    }

    #[test]
    fn too_few_strokes_keep_every_feature() {
        let config = FeatureConfig { scales: vec![1.0], ..FeatureConfig::default() };
        let mut s = Samples::new(config.feature_count());
        for (class, group) in [(0u8, 1u32), (1, 2)] {
            for p in 0..30u8 {
                s.x.extend(std::iter::repeat_n(p + 100 * class, config.feature_count()));
                s.y.push(class);
                s.groups.push(group);
            }
        }
        let choice = choose(&config, &s, 2, &ForestParams::default(), &Cancel::new()).unwrap();
        assert!(!choice.validated());
        assert_eq!(choice.columns.len(), config.feature_count());
        assert!(choice.describe().contains("too few strokes"));
        // Model files keep it (JSON has no NaN).
        let back: Choice = serde_json::from_str(&serde_json::to_string(&choice).unwrap()).unwrap();
        assert!(!back.validated() && back.candidates.iter().all(|c| c.held_out.is_nan()));
        assert_eq!(back, choice);
    }
}
