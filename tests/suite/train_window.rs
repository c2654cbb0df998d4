//! egui_kittest tests of the Train network window (issue #32), driving the real app: the recipe's
//! frame counts and held-out frames, an interpreter that is not there (Train disabled, the reason
//! and the pip command shown), and, with the trainer's Python, a real MFNet run from the window with
//! its curves and per-class table, then "Pre-label the unverified frames with this model", after
//! which the frame list shows the least certain frames first.

use std::path::PathBuf;

use crate::common::gui::*;

use egui::{Key, Vec2};
use egui_kittest::Harness;
use egui_kittest::kittest::{NodeT, Queryable};
use rgbt_label::app::WorkbenchApp;
use rgbt_label::eval::review::SortKey;
use rgbt_label::predict::UncertaintyKey;
use rgbt_label::workflow::ops::{ActionRequest, act};
use rgbt_label::workflow::{Action, Role};

/// A fixture of `frames` generated 16:9 frames (MFNet's input is 4:3) of which the first `verified` are verified by "vera".
fn fixture_with_verified(frames: usize, verified: usize) -> Fixture {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    rgbt_label::dataset::synth::generate(
        &root,
        &rgbt_label::dataset::synth::SynthOptions { frames, width: 64, height: 36, seed: 21 },
    )
    .unwrap();
    let d = rgbt_label::dataset::Dataset::open(&root).unwrap();
    for i in 0..verified {
        let request = ActionRequest {
            action: Action::Verify,
            user: "vera",
            role: Role::Verifier,
            note: "",
            issues: Vec::new(),
            take_over_expired: false,
        };
        act(&d, i, request).unwrap();
    }
    let config = dir.path().join("config/settings.json");
    Fixture { root, config, _dir: dir }
}

/// The number of training frames the window says the recipe takes.
fn training_frames(h: &Harness<'_, WorkbenchApp>) -> usize {
    let node = h.get_by_label_contains("held-out frames (");
    let n = node.accesskit_node();
    let text = n.label().or_else(|| n.value()).unwrap_or_default();
    text.split(" training").next().and_then(|n| n.trim().parse().ok()).unwrap_or_else(|| panic!("{text}"))
}

fn open_train_window(h: &mut Harness<'_, WorkbenchApp>) {
    h.key_press(Key::F7);
    h.run_steps(2);
    h.state_mut().train_window().wait();
    h.run_steps(2);
}

#[test]
fn without_pytorch_train_is_disabled_and_the_window_says_what_to_install() {
    let f = fixture_with_verified(3, 2);
    let mut h = harness_sized(&f, "vera", Role::Verifier, Vec2::new(1500.0, 900.0));
    h.state_mut().train_window().python = "/nonexistent/python3".into();
    open_train_window(&mut h);
    assert!(h.state().focused_window() == Some("Train network"));
    h.get_by_label_contains("2 verified, 1 submitted, 0 other");
    let before = training_frames(&h);
    assert_eq!(before, 1, "two verified frames: one trains, one is held out");
    h.get_by_label_contains("cannot run /nonexistent/python3");
    h.get_by_label_contains("pip install");
    assert!(h.get_by_label("Train").accesskit_node().is_disabled(), "no interpreter, no training");
    // No verified frame at all: the reason is the recipe's.
    h.get_by_label("submitted + verified").click();
    h.run_steps(2);
    assert!(training_frames(&h) > before, "the submitted frame teaches too");
    h.key_press(Key::Escape);
    h.run_steps(2);
    assert!(h.query_by_label("Train network").is_none(), "Esc closes the window in use");
}

/// The trainer's Python, or `None` (with the reason printed) where it is not set up.
fn python() -> Option<PathBuf> {
    match std::env::var_os("RGBT_LABEL_PYTHON").map(PathBuf::from) {
        Some(p) => Some(p),
        None if std::env::var_os("CI").is_some() => panic!("RGBT_LABEL_PYTHON is not set under CI"),
        None => {
            println!("skipped: RGBT_LABEL_PYTHON is not set (run trainer/venv.sh and export what it prints)");
            None
        }
    }
}

#[test]
fn a_network_trained_from_the_window_pre_labels_the_rest_least_certain_first() {
    let Some(py) = python() else { return };
    let f = fixture_with_verified(6, 4);
    let mut h = harness_sized(&f, "vera", Role::Verifier, Vec2::new(1500.0, 1000.0));
    let run = f._dir.path().join("run");
    {
        let w = h.state_mut().train_window();
        w.python = py.display().to_string();
        w.epochs = 1;
        w.batch = 2;
        w.out = run.display().to_string();
    }
    open_train_window(&mut h);
    h.get_by_label_contains("ready");
    h.get_by_label("Train").click();
    h.run_steps(2);
    assert!(h.state_mut().train_window().is_training());
    h.get_by_label("Stop");
    h.state_mut().train_window().wait();
    h.run_steps(3);
    let w = h.state_mut().train_window();
    let outcome = w.outcome.clone().expect("the run ended").expect("the run succeeded");
    assert!(!outcome.stopped);
    assert!(outcome.best_weights.exists() && outcome.best_weights.starts_with(&run));
    let epochs: Vec<usize> = w.view.epochs.iter().map(|e| e.epoch).collect();
    assert_eq!(epochs, vec![0, 1], "the initial weights, then the epoch");
    assert!(!w.view.steps.is_empty(), "every step's loss is on the curve");
    h.get_by_label("Training loss");
    h.get_by_label("Held-out mIoU");
    h.get_by_label_contains("with the initial weights");

    h.get_by_label("Pre-label the unverified frames with this model").click();
    h.run_steps(2);
    h.state_mut().train_window().wait();
    h.run_steps(3);
    h.state_mut().wait_for_model_review();
    h.run_steps(2);
    let d = rgbt_label::dataset::Dataset::open(&f.root).unwrap();
    let set = "mfnet-run";
    for (i, frame) in d.frames().iter().enumerate() {
        assert_eq!(
            frame.uncertainty_path(set).exists(),
            i >= 4,
            "only unverified frames are predicted: {}",
            frame.name
        );
    }
    let app = h.state();
    assert_eq!(app.model_review().sort, SortKey::LeastCertain(UncertaintyKey::Margin));
    let scores: Vec<f64> = app.visible_frames()[..2]
        .iter()
        .map(|&i| app.model_review().uncertainty[i].expect("scored first").margin)
        .collect();
    assert!(scores[0] >= scores[1], "least certain first: {scores:?}");
    assert!(app.visible_frames()[..2].iter().all(|&i| i >= 4), "{:?}", app.visible_frames());
    h.get_by_label_contains("least certain first (margin of mfnet-run)");
}
