//! egui_kittest tests of the layout at small windows (issue #31): side panels that never grow
//! because of their content, panes of at least 400 points at 1280x720, frame names shortened in
//! the middle, and an error line that never changes the panes' height.

use crate::common::gui::*;

use egui::{Key, Modifiers, Vec2};
use egui_kittest::Harness;
use egui_kittest::kittest::{NodeT, Queryable};
use rgbt_label::app::WorkbenchApp;
use rgbt_label::workflow::Role;

fn pane_widths(h: &Harness<'_, WorkbenchApp>) -> Vec<f32> {
    h.get_all_by_role(egui::accesskit::Role::Canvas)
        .filter(|n| n.accesskit_node().label().is_some_and(|l| l.ends_with(" pane")))
        .map(|n| n.rect().width())
        .collect()
}

fn pane_rect(h: &Harness<'_, WorkbenchApp>) -> egui::Rect {
    h.get_by_label("RGB pane").rect()
}

#[test]
fn at_1280x720_with_the_sam_pair_loaded_every_pane_keeps_400_points() {
    let f = fixture();
    let fixtures = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sam");
    let mut h = harness_sized(&f, "tester", Role::Annotator, Vec2::new(1280.0, 720.0));
    h.run_steps(3);
    let widths = pane_widths(&h);
    assert_eq!(widths.len(), 4);
    assert!(widths.iter().all(|&w| w >= 400.0), "fresh settings at 1280x720: {widths:?}");
    // The SAM pair from a deep folder: long paths in the tools panel.
    let deep = f._dir.path().join("a folder with a rather long name/and another one below it/models");
    std::fs::create_dir_all(&deep).unwrap();
    for name in ["sam_encoder.onnx", "sam_decoder.onnx"] {
        std::fs::copy(fixtures.join(name), deep.join(name)).unwrap();
    }
    let s = &mut h.state_mut().settings_mut().segment;
    s.encoder = Some(deep.join("sam_encoder.onnx"));
    s.decoder = Some(deep.join("sam_decoder.onnx"));
    s.prefetch_next = false;
    h.state_mut().settings_mut().learn.network_backend = rgbt_label::predict::network::runtime::BackendChoice::Tract;
    h.key_press_modifiers(Modifiers::SHIFT, Key::W);
    h.run_steps(2);
    h.state_mut().wait_for_segment();
    h.run_steps(4);
    assert!(h.state().segment_state().model.is_some(), "{:?}", h.state().error());
    let after = pane_widths(&h);
    assert_eq!(after, widths, "loading the pair moved no pane");
    // Prompting moves nothing in the tools panel: Commit / Drop are there, off, before the click.
    let commit = h.get_by_label("Commit (Enter)");
    assert!(commit.accesskit_node().is_disabled());
    let before = commit.rect();
    click_image(&mut h, "RGB pane", 100.0, 60.0);
    h.state_mut().wait_for_segment();
    h.run_steps(3);
    let commit = h.get_by_label("Commit (Enter)");
    assert!(!commit.accesskit_node().is_disabled(), "a prompt is being made");
    assert_eq!(commit.rect(), before, "the buttons did not move");
    assert_eq!(pane_widths(&h), widths);
}

#[test]
fn an_error_does_not_change_the_panes_height() {
    let f = fixture();
    let mut h = harness(&f);
    h.run_steps(2);
    let before = pane_rect(&h);
    h.state_mut().request_open(f._dir.path().join("no_such_dataset_with_a_very_long_name_".repeat(8)));
    h.run_steps(3);
    assert!(h.state().error().is_some());
    assert!(h.query_by_label_contains("Error:").is_some());
    assert_eq!(pane_rect(&h), before, "the error line takes the status line's place");
    h.get_by_label("Dismiss").click();
    h.run_steps(2);
    assert!(h.state().error().is_none());
    assert_eq!(pane_rect(&h), before);
}

#[test]
fn frame_names_that_differ_at_the_end_stay_told_apart_in_a_narrow_list() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    rgbt_label::dataset::synth::generate(
        &root,
        &rgbt_label::dataset::synth::SynthOptions { frames: 3, width: 64, height: 48, seed: 2 },
    )
    .unwrap();
    let f = Fixture { root: root.clone(), config: dir.path().join("config/settings.json"), _dir: dir };
    let h = harness_sized(&f, "tester", Role::Annotator, Vec2::new(1280.0, 720.0));
    let names: Vec<String> = h.state().workbench().unwrap().dataset().frames().iter().map(|e| e.name.clone()).collect();
    let shown: Vec<String> = h
        .query_all_by_label_contains("  (train)")
        .chain(h.query_all_by_label_contains("  (test)"))
        .filter_map(|n| n.accesskit_node().label())
        .collect();
    assert_eq!(shown.len(), names.len(), "{shown:?}");
    let mut distinct = shown.clone();
    distinct.sort();
    distinct.dedup();
    assert_eq!(distinct.len(), shown.len(), "every row is told apart: {shown:?}");
    // Each row shows its name whole, or its start and its end around an ellipsis.
    let shows = |row: &str, name: &str| {
        let part = row.trim_start_matches("* ").split("  (").next().unwrap_or("");
        match part.split_once('…') {
            Some((head, tail)) => !tail.is_empty() && name.starts_with(head) && name.ends_with(tail),
            None => part == name,
        }
    };
    for name in &names {
        assert_eq!(shown.iter().filter(|row| shows(row, name)).count(), 1, "exactly one row shows {name}: {shown:?}");
    }
}

#[test]
fn side_panels_leave_the_panes_two_400_point_columns_at_1280_and_are_clamped_to_the_window() {
    let (left, right) = rgbt_label::app::side_panel_sizes(1280.0);
    assert!(1280.0 - left.default - right.default >= 2.0 * 400.0 + 30.0, "{left:?} {right:?}");
    for width in [1280.0f32, 1600.0, 1920.0, 3840.0] {
        let (left, right) = rgbt_label::app::side_panel_sizes(width);
        assert!(left.min <= left.default && left.default <= left.max, "{width}: {left:?}");
        assert!(right.min <= right.default && right.default <= right.max, "{width}: {right:?}");
        assert!(left.max + right.max <= 0.55 * width + 1.0, "{width}: the panes keep most of the window");
    }
}
