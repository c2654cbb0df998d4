//! What a training run uses: the architecture and its schedule, which frames teach (verified only
//! by default: only trusted labels teach), which are held out (whole sequences, or a contiguous
//! block, never random frames: neighbouring video frames are near-duplicates), and the class
//! weights (ENet's formula, over the training frames only).

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::Serialize;

use super::TrainError;
use crate::dataset::{Dataset, Format};
use crate::predict::network::Architecture;
use crate::workflow::FrameState;

/// Which frames' labels teach.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FramePick {
    /// Verified frames only.
    Verified,
    /// Submitted and verified frames.
    SubmittedAndVerified,
}

impl FramePick {
    /// Whether a frame in `state` is used.
    pub fn takes(self, state: FrameState) -> bool {
        match self {
            FramePick::Verified => state == FrameState::Verified,
            FramePick::SubmittedAndVerified => matches!(state, FrameState::Verified | FrameState::Submitted),
        }
    }
}

/// Which frames are held out.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum HeldOut {
    /// These frames, by name.
    Frames(Vec<String>),
    /// About this fraction of the picked frames: whole sequences (PST900 names begin with
    /// `<seq>_<bag>`), the dataset's own validation or test list (MFNet), or, with one sequence, the
    /// last block of frames in name order.
    Fraction(f64),
}

/// Which part of PSTNet is trained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    /// PSTNet's fusion stream, the RGB stream frozen (the authors' second stage; CPU-friendly).
    Fusion,
    /// PSTNet's RGB stream (as `pstnet-rgb`).
    Rgb,
    /// Everything.
    Both,
}

/// The whole recipe.
#[derive(Clone, Debug, Serialize)]
pub struct Recipe {
    /// The network.
    #[serde(serialize_with = "architecture_name")]
    pub arch: Architecture,
    /// Initial weights (a checkpoint rgbt-label reads), or none: random values.
    pub init: Option<PathBuf>,
    /// Frames that teach.
    pub frames: FramePick,
    /// Frames held out.
    pub held_out: HeldOut,
    /// Passes over the training frames.
    pub epochs: usize,
    /// Frames per step.
    pub batch: usize,
    /// Adam's learning rate.
    pub lr: f64,
    /// `cpu` or `cuda`.
    pub device: String,
    /// What is trained (PSTNet).
    pub stage: Stage,
    /// Seed of the trainer's random choices (shuffling, augmentation).
    pub seed: u64,
}

impl Recipe {
    /// Adam's learning rate when none is given: 1e-3 from random values, 1e-4 fine-tuning.
    pub fn default_lr(fine_tuning: bool) -> f64 {
        if fine_tuning { 1e-4 } else { 1e-3 }
    }

    /// What PSTNet trains when not said: the fusion stream on the CPU (the RGB stream frozen, as
    /// the authors' second stage), everything on a GPU.
    pub fn default_stage(device: &str) -> Stage {
        if device == "cuda" { Stage::Both } else { Stage::Fusion }
    }
}

/// The frames whose state `pick` takes and that have a label file, by dataset index; `state_of`
/// gives a frame's workflow state.
pub fn picked_frames(dataset: &Dataset, pick: FramePick, state_of: impl Fn(usize) -> FrameState) -> Vec<usize> {
    (0..dataset.frames().len()).filter(|&i| dataset.frames()[i].labelled && pick.takes(state_of(i))).collect()
}

fn architecture_name<S: serde::Serializer>(a: &Architecture, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(a.name())
}

/// The frames of a run, by index into the dataset.
#[derive(Clone, Debug, PartialEq)]
pub struct Split {
    /// Training frames.
    pub train: Vec<usize>,
    /// Held-out frames.
    pub held_out: Vec<usize>,
    /// How the held-out frames were chosen, for the log.
    pub how: String,
}

/// The sequence a frame belongs to: PST900 names begin with `<seq>_<bag>`; other names are one
/// sequence per split.
pub fn sequence_of(format: Format, name: &str, split: &str) -> String {
    let mut parts = name.split('_');
    match (format, parts.next(), parts.next()) {
        (Format::Pst900, Some(seq), Some(bag)) => format!("{seq}_{bag}"),
        _ => split.to_owned(),
    }
}

/// Chooses the held-out frames among `picked` (dataset indices of the frames that teach).
pub fn split_frames(dataset: &Dataset, picked: &[usize], held_out: &HeldOut) -> Result<Split, TrainError> {
    if picked.is_empty() {
        return Err(TrainError::Recipe(
            "no frame to train on: none is in the chosen states (verify frames first, or use --frames \
             submitted+verified)"
                .into(),
        ));
    }
    let (held, how): (Vec<usize>, String) = match held_out {
        HeldOut::Frames(names) => {
            let mut held = Vec::new();
            for n in names {
                let i = dataset
                    .find(n)
                    .ok_or_else(|| TrainError::Recipe(format!("--val names {n:?}, which the dataset does not have")))?;
                if !picked.contains(&i) {
                    return Err(TrainError::Recipe(format!(
                        "--val frame {n} is not among the frames picked for training (its state is not one of them)"
                    )));
                }
                held.push(i);
            }
            (held, "the frames named by --val".to_owned())
        }
        HeldOut::Fraction(f) => {
            if !(f.is_finite() && *f > 0.0 && *f < 1.0) {
                return Err(TrainError::Recipe(format!("--val-fraction {f} must be between 0 and 1")));
            }
            by_fraction(dataset, picked, *f)
        }
    };
    let train: Vec<usize> = picked.iter().copied().filter(|i| !held.contains(i)).collect();
    if held.is_empty() {
        return Err(TrainError::Recipe("no held-out frame left: pick more frames, or name them with --val".into()));
    }
    if train.is_empty() {
        return Err(TrainError::Recipe(format!(
            "every picked frame ({}) is held out: nothing is left to train on",
            picked.len()
        )));
    }
    Ok(Split { train, held_out: held, how })
}

fn by_fraction(dataset: &Dataset, picked: &[usize], fraction: f64) -> (Vec<usize>, String) {
    let frames = dataset.frames();
    let want = ((picked.len() as f64 * fraction).round() as usize).clamp(1, picked.len().saturating_sub(1).max(1));
    // MFNet: its own lists say which frames are for validation (or testing).
    if dataset.format() == Format::Mfnet {
        for list in ["val", "test"] {
            let held: Vec<usize> = picked.iter().copied().filter(|&i| frames[i].split == list).collect();
            if !held.is_empty() && held.len() < picked.len() {
                let how = format!("MFNet's {list} list");
                return (held, how);
            }
        }
    }
    let mut sequences: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for &i in picked {
        sequences.entry(sequence_of(dataset.format(), &frames[i].name, &frames[i].split)).or_default().push(i);
    }
    if sequences.len() > 1 {
        // Whole sequences from the last in name order, until about the fraction is reached.
        let mut held = Vec::new();
        let mut names = Vec::new();
        for (seq, members) in sequences.iter().rev() {
            if held.len() >= want || held.len() + members.len() >= picked.len() {
                break;
            }
            held.extend(members);
            names.push(seq.clone());
        }
        if !held.is_empty() {
            held.sort_unstable();
            return (
                held.clone(),
                format!("{} frames of {} whole sequence(s): {}", held.len(), names.len(), names.join(", ")),
            );
        }
    }
    let mut ordered = picked.to_vec();
    ordered.sort_by(|&a, &b| frames[a].name.cmp(&frames[b].name));
    let held: Vec<usize> = ordered[ordered.len() - want..].to_vec();
    (held, format!("the last {want} frame(s) in name order, a contiguous block (one sequence)"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dataset(dir: &std::path::Path) -> Dataset {
        let root = dir.join("ds");
        crate::dataset::synth::generate(
            &root,
            &crate::dataset::synth::SynthOptions { frames: 10, width: 32, height: 24, seed: 3 },
        )
        .unwrap();
        Dataset::open(&root).unwrap()
    }

    #[test]
    fn one_sequence_holds_out_its_last_block_and_never_a_picked_frame_twice() {
        let dir = tempfile::tempdir().unwrap();
        let d = dataset(dir.path());
        let picked: Vec<usize> = (0..10).collect();
        let s = split_frames(&d, &picked, &HeldOut::Fraction(0.2)).unwrap();
        assert_eq!(s.held_out.len(), 2);
        let mut names: Vec<&str> = picked.iter().map(|&i| d.frames()[i].name.as_str()).collect();
        names.sort_unstable();
        let held: Vec<&str> = s.held_out.iter().map(|&i| d.frames()[i].name.as_str()).collect();
        assert!(held.iter().all(|n| names[8..].contains(n)), "the last two by name: {held:?}");
        assert_eq!(s.train.len() + s.held_out.len(), 10);
        assert!(s.train.iter().all(|i| !s.held_out.contains(i)));
    }

    #[test]
    fn impossible_choices_are_refused_with_the_reason() {
        let dir = tempfile::tempdir().unwrap();
        let d = dataset(dir.path());
        let all: Vec<usize> = (0..10).collect();
        let err = |picked: &[usize], h: HeldOut| split_frames(&d, picked, &h).unwrap_err().to_string();
        assert!(err(&[], HeldOut::Fraction(0.2)).contains("no frame to train on"));
        assert!(err(&all, HeldOut::Fraction(1.5)).contains("between 0 and 1"));
        assert!(err(&all, HeldOut::Frames(vec!["nope".into()])).contains("does not have"));
        let one = d.frames()[0].name.clone();
        assert!(err(&[0], HeldOut::Frames(vec![one])).contains("nothing is left to train on"));
        assert!(
            err(&[1, 2], HeldOut::Frames(vec![d.frames()[0].name.clone()])).contains("not among the frames picked")
        );
    }

    #[test]
    fn pst900_sequences_come_from_the_name() {
        assert_eq!(sequence_of(Format::Pst900, "32_bag6_rect_rgb_frame0000000123", "train"), "32_bag6");
        assert_eq!(sequence_of(Format::Mfnet, "00001D", "train"), "train");
    }
}
