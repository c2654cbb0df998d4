//! The one training recipe that the GUI's Learn panel and `rgbt-label learn` both follow: sample
//! each annotated frame (at most a cap of pixels per class, seeded per frame), fit the feature
//! quantizer on the first frame unless one is given, then train the forest on every sample.

use super::{Classifier, FeatureConfig, FeatureStack, ForestParams, LearnError, Quantizer, Samples, features};
use crate::base::jobs::Cancel;
use crate::base::raster::Labels;
use crate::dataset::{Dataset, FrameData};
use crate::workflow::FrameState;

/// Most reviewed frames the Learn panel adds to the scribbles of the current frame (keeps a
/// retrain near a second).
pub const MAX_REVIEWED_FRAMES: usize = 12;
/// Samples per class taken from each reviewed frame (fewer than from scribbles: the labels are
/// dense, and a dozen frames should not drown the annotator's own strokes).
pub const REVIEWED_PER_CLASS: usize = 2_000;

/// Samples gathered frame by frame, with the quantizer they were taken with.
#[derive(Clone, Debug)]
pub struct TrainingSet {
    config: FeatureConfig,
    classes: usize,
    quantizer: Option<Quantizer>,
    samples: Samples,
    frames: usize,
    select: bool,
    previous_choice: Option<super::select::Choice>,
}

impl TrainingSet {
    /// An empty set for `classes` classes with `config`'s features. With `quantizer` `None`, the
    /// first frame added fits it.
    pub fn new(config: FeatureConfig, classes: usize, quantizer: Option<Quantizer>) -> Self {
        let samples = Samples::new(config.feature_count());
        Self { config, classes, quantizer, samples, frames: 0, select: true, previous_choice: None }
    }

    /// Whether training chooses the features from the scribbles ([`super::select`], the default)
    /// or uses every feature of the configuration.
    pub fn with_selection(mut self, select: bool) -> Self {
        self.select = select;
        self
    }

    /// A feature choice made on these scribbles before (the live retrain's previous model), to be
    /// reused while the strokes have not grown by half ([`super::select::choose_or_reuse`]).
    pub fn with_previous_choice(mut self, previous: Option<super::select::Choice>) -> Self {
        self.previous_choice = previous;
        self
    }

    /// Adds a frame whose features are already computed (the GUI's cached stack).
    pub fn add_stack(
        &mut self,
        stack: &FeatureStack,
        map: &Labels,
        max_per_class: usize,
        seed: u64,
    ) -> Result<usize, LearnError> {
        if self.samples.is_empty() && self.samples.features() != stack.features() {
            self.samples = Samples::new(stack.features());
        }
        let added = self.samples.add_map(stack, map, self.classes, max_per_class, seed)?;
        self.frames += 1;
        Ok(added)
    }

    /// Computes a frame's features (fitting the quantizer on the first frame) and adds the pixels
    /// `map` annotates. Returns how many samples it added, and the shift that moved the frame's
    /// thermal onto RGB, if one did.
    pub fn add_frame(
        &mut self,
        data: &FrameData,
        map: &Labels,
        max_per_class: usize,
        seed: u64,
        cancel: &Cancel,
    ) -> Result<(usize, Option<(i32, i32)>), LearnError> {
        let (stack, fitted, shift) = features::compute_aligned(data, &self.config, self.quantizer.as_ref(), cancel)?;
        self.quantizer.get_or_insert(fitted);
        Ok((self.add_stack(&stack, map, max_per_class, seed)?, shift))
    }

    /// Frames that contributed.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The samples so far.
    pub fn samples(&self) -> &Samples {
        &self.samples
    }

    /// Trains the classifier on everything added. Fails when no frame was added or fewer than two
    /// classes have samples.
    pub fn train(
        self,
        class_names: Vec<String>,
        params: &ForestParams,
        cancel: &Cancel,
    ) -> Result<Classifier, LearnError> {
        let Some(quantizer) = self.quantizer else {
            return Err(LearnError::Mismatch("no frame with annotations was added".into()));
        };
        if self.select {
            Classifier::train_selected(
                self.config,
                quantizer,
                &self.samples,
                class_names,
                self.frames,
                params,
                self.previous_choice.as_ref(),
                cancel,
            )
        } else {
            Classifier::train(self.config, quantizer, &self.samples, class_names, self.frames, params, cancel)
        }
    }
}

/// Whether a frame's state means a person stands behind its label (submitted, relabelled or
/// verified), so the label may train the classifier.
pub fn is_reviewed(state: FrameState) -> bool {
    matches!(state, FrameState::Submitted | FrameState::Verified | FrameState::Relabeled)
}

/// Labelled frames whose review record says [`is_reviewed`], in dataset order, leaving out
/// `except` (the frame being scribbled), at most [`MAX_REVIEWED_FRAMES`].
pub fn reviewed_frames(dataset: &Dataset, except: Option<usize>) -> Vec<usize> {
    dataset
        .frames()
        .iter()
        .enumerate()
        .filter(|&(i, f)| {
            Some(i) != except
                && f.labelled
                && crate::workflow::ops::load(f).is_ok_and(|record| is_reviewed(record.state))
        })
        .map(|(i, _)| i)
        .take(MAX_REVIEWED_FRAMES)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::synth::{SynthOptions, generate};
    use crate::workflow::{Action, ReviewRecord, Role};

    #[test]
    fn the_first_frame_fits_the_quantizer_and_every_frame_adds_samples() {
        let dir = tempfile::tempdir().unwrap();
        generate(dir.path(), &SynthOptions { frames: 2, width: 48, height: 32, seed: 4 }).unwrap();
        let dataset = Dataset::open(dir.path()).unwrap();
        let cancel = Cancel::new();
        let config = FeatureConfig::default();
        let mut set = TrainingSet::new(config.clone(), 5, None);
        assert!(set.clone().train(vec!["a".into(); 5], &ForestParams::default(), &cancel).is_err(), "no frame");
        for i in 0..2 {
            let data = dataset.load_frame(i).unwrap();
            let (added, _) = set.add_frame(&data, &data.labels, 50, i as u64, &cancel).unwrap();
            assert!(added > 0);
        }
        assert_eq!(set.frames(), 2);
        let per_class = set.samples().per_class(5);
        assert!(per_class.iter().all(|&n| n <= 100), "at most 50 per class and frame: {per_class:?}");
        // The quantizer is the first frame's: the same as computing it on frame 0 alone.
        let (_, q0) = features::compute(&dataset.load_frame(0).unwrap(), &config, None, &cancel).unwrap();
        let names: Vec<String> = dataset.classes().classes.iter().map(|c| c.name.clone()).collect();
        let params = ForestParams { trees: 4, ..ForestParams::default() };
        let model = set.train(names, &params, &cancel).unwrap();
        assert_eq!(model.quantizer, q0);
        assert_eq!(model.info.frames, 2);
    }

    #[test]
    fn only_frames_a_person_stands_behind_are_reviewed() {
        let dir = tempfile::tempdir().unwrap();
        generate(dir.path(), &SynthOptions { frames: 3, width: 16, height: 8, seed: 4 }).unwrap();
        let dataset = Dataset::open(dir.path()).unwrap();
        // Synthetic labels without a sidecar count as submitted (labels made elsewhere).
        assert_eq!(reviewed_frames(&dataset, Some(1)), vec![0, 2]);
        // A labelled frame someone is working on again is not training data.
        let entry = &dataset.frames()[2];
        let mut record = ReviewRecord::new(&entry.name, &entry.split, false);
        record.apply(Action::Start, "ann", Role::Annotator, "", None, Vec::new(), false).unwrap();
        crate::workflow::write_sidecar(&entry.sidecar_path(), &record).unwrap();
        assert_eq!(reviewed_frames(&dataset, None), vec![0, 1]);
        for state in FrameState::ALL {
            let person_stands_behind =
                matches!(state, FrameState::Submitted | FrameState::Verified | FrameState::Relabeled);
            assert_eq!(is_reviewed(state), person_stands_behind, "{state}");
        }
    }
}
