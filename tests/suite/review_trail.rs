//! egui_kittest tests of the review trail (issue #31): a save that changes no label pixel writes
//! nothing and changes no state; every action button is enabled exactly when the core would take
//! the action, with the reason on hover; errors go when what they are about changes.

use crate::common::gui::*;

use egui::{Key, Modifiers};
use egui_kittest::kittest::{NodeT, Queryable};
use rgbt_label::workflow::{FrameState, Role};

#[test]
fn scribbling_and_saving_a_submitted_frame_writes_no_label_and_keeps_it_submitted() {
    let f = fixture();
    let mut h = harness(&f);
    assert_eq!(state_of(&h), FrameState::Submitted);
    let entry = h.state().workbench().unwrap().dataset().frames()[0].clone();
    let label_bytes = std::fs::read(entry.label_path()).unwrap();
    // Scribbles only, then Ctrl+S.
    h.key_press(Key::S);
    drag_image(&mut h, "Labels over RGB pane", &[(30.0, 30.0), (60.0, 30.0)]);
    h.key_press_modifiers(Modifiers::COMMAND, Key::S);
    h.run_steps(2);
    assert!(entry.scribble_path().exists(), "the scribbles are saved");
    assert!(h.state().status().contains("No label pixel changed"), "{}", h.state().status());
    // A label stroke undone, then Ctrl+S.
    h.key_press(Key::B);
    drag_image(&mut h, "Labels over RGB pane", &[(30.0, 100.0), (90.0, 100.0)]);
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.run_steps(1);
    h.key_press_modifiers(Modifiers::COMMAND, Key::S);
    h.run_steps(2);
    assert!(h.state().status().contains("Nothing to save"), "{}", h.state().status());
    // Leaving the frame (autosave) writes nothing either.
    h.state_mut().navigate(1);
    h.run_steps(2);
    assert_eq!(std::fs::read(entry.label_path()).unwrap(), label_bytes, "the label file is untouched");
    assert!(!entry.original_label_path().exists(), "no labels_orig/ copy");
    assert!(!entry.sidecar_path().exists(), "no review history written");
    h.state_mut().navigate(0);
    h.run_steps(2);
    assert_eq!(state_of(&h), FrameState::Submitted, "still submitted");
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
}

#[test]
fn send_back_in_model_review_is_enabled_exactly_when_the_workflow_allows_it() {
    let f = fixture();
    store_predictions(&f);
    let mut h = harness_as(&f, "vera", Role::Verifier);
    h.state_mut().wait_for_model_review();
    h.state_mut().navigate(2);
    h.run_steps(3);
    h.state_mut().wait_for_model_review();
    h.get_by_label("Verify (V)").click();
    h.run_steps(2);
    assert_eq!(state_of(&h), FrameState::Verified, "{:?}", h.state().error());
    h.key_press(Key::F3);
    h.run_steps(3);
    // A verified frame is sent back by reopening it: the button is enabled and it works.
    let button = h.get_by_label("Send back with issue at error region (X)");
    assert!(!button.accesskit_node().is_disabled(), "{:?}", h.state().send_back_refusal());
    h.key_press(Key::X);
    h.run_steps(2);
    assert_eq!(state_of(&h), FrameState::NeedsRelabel, "{:?} / {}", h.state().error(), h.state().status());
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    // As an annotator the same button is disabled, and says why on hover.
    h.state_mut().set_role(Role::Annotator);
    h.run_steps(2);
    let button = h.get_by_label("Send back with issue at error region (X)");
    assert!(button.accesskit_node().is_disabled());
    let at = button.rect().center();
    h.hover_at(at);
    // Past egui's tooltip delay.
    h.run_steps(60);
    assert!(h.query_by_label_contains("Not now: sending a frame back is a verifier action").is_some());
    // The hotkey is refused the same way: a status line, no error, no change.
    h.key_press(Key::X);
    h.run_steps(2);
    assert!(h.state().status().contains("not possible now"), "{}", h.state().status());
    assert!(h.state().error().is_none());
    assert_eq!(state_of(&h), FrameState::NeedsRelabel);
}

#[test]
fn reject_with_this_issue_is_offered_only_when_the_frame_can_be_sent_back() {
    let f = fixture();
    let mut h = harness_as(&f, "vera", Role::Verifier);
    // A submitted frame: the issue form offers Reject.
    h.key_press(Key::I);
    click_image(&mut h, "Labels over RGB pane", 40.0, 40.0);
    assert!(!h.get_by_label("Reject with this issue").accesskit_node().is_disabled());
    h.get_by_label("Cancel").click();
    h.run_steps(2);
    // Verified: the same form offers Reopen instead, enabled.
    h.get_by_label("Verify (V)").click();
    h.run_steps(2);
    assert_eq!(state_of(&h), FrameState::Verified, "{:?}", h.state().error());
    h.key_press(Key::I);
    click_image(&mut h, "Labels over RGB pane", 40.0, 40.0);
    assert!(h.query_by_label("Reject with this issue").is_none());
    assert!(!h.get_by_label("Reopen with this issue").accesskit_node().is_disabled());
}

#[test]
fn an_error_goes_when_another_dataset_opens_or_the_frame_changes() {
    let f = fixture();
    let mut h = harness(&f);
    h.state_mut().request_open(f._dir.path().join("no_such_dataset"));
    h.run_steps(2);
    assert!(h.state().error().is_some());
    assert!(h.query_by_label_contains("Error:").is_some());
    // The same dataset again: the error was about the failed open.
    h.state_mut().request_open(f.root.clone());
    h.run_steps(2);
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
    assert!(h.query_by_label_contains("Error:").is_none());
    // An error on a frame goes when the annotator moves on.
    h.state_mut().request_open(f._dir.path().join("no_such_dataset"));
    h.run_steps(2);
    assert!(h.state().error().is_some());
    h.state_mut().navigate(1);
    h.run_steps(2);
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
}

#[test]
fn the_segment_model_error_goes_when_the_right_encoder_is_loaded() {
    let f = fixture();
    let fixtures = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sam");
    let mut h = harness(&f);
    let s = &mut h.state_mut().settings_mut().segment;
    s.encoder = Some(fixtures.join("sam_decoder.onnx"));
    s.decoder = Some(fixtures.join("sam_decoder.onnx"));
    s.prefetch_next = false;
    h.state_mut().settings_mut().learn.network_backend = rgbt_label::predict::network::runtime::BackendChoice::Tract;
    h.key_press_modifiers(Modifiers::SHIFT, Key::W);
    h.run_steps(2);
    h.state_mut().wait_for_segment();
    h.run_steps(2);
    assert!(h.state().error().is_some_and(|e| e.starts_with("Segment model")), "{:?}", h.state().error());
    h.state_mut().segment_file_chosen(true, fixtures.join("sam_encoder.onnx"));
    h.run_steps(1);
    h.state_mut().wait_for_segment();
    h.run_steps(2);
    assert!(h.state().segment_state().model.is_some());
    assert!(h.state().error().is_none(), "{:?}", h.state().error());
}

#[test]
fn the_import_window_shows_nothing_of_an_export_or_another_dataset() {
    let f = fixture();
    let mut h = harness(&f);
    let out = f._dir.path().join("exported");
    h.key_press_modifiers(Modifiers::COMMAND, Key::E);
    h.run_steps(2);
    h.state_mut().interchange.destination = out.display().to_string();
    h.state_mut().interchange.only = None;
    h.run_steps(1);
    h.get_by_label("Export").click();
    h.run_steps(2);
    h.state_mut().wait_for_interchange();
    h.run_steps(2);
    assert!(h.state().interchange.last_export.as_deref().is_some_and(|t| t.starts_with("Exported")));
    // The Import window does not show the export's result: only the status line does.
    h.key_press(Key::Escape);
    h.run_steps(2);
    assert!(!h.state().interchange.export_open, "Esc closed the Export window");
    h.key_press_modifiers(Modifiers::COMMAND, Key::I);
    h.run_steps(2);
    assert!(h.state().interchange.import_open);
    assert_eq!(h.query_all_by_label_contains("Exported").count(), 1, "the status line, not the Import window");
    // Another dataset: the Export window forgets what it did for the first one.
    let second = small_dataset(&f, "second", 2, 3);
    h.state_mut().request_open(second);
    h.run_steps(3);
    assert!(h.state().interchange.last_export.is_none() && h.state().interchange.prepared.is_none());
}

#[test]
fn an_issue_box_starts_where_the_button_went_down() {
    let f = fixture();
    let mut h = harness_as(&f, "vera", Role::Verifier);
    h.key_press(Key::I);
    drag_image(&mut h, "Labels over RGB pane", &[(40.0, 40.0), (100.0, 80.0)]);
    match h.state().issue_draft_region() {
        Some(&rgbt_label::workflow::IssueRegion::Box { x, y, w, h: height }) => {
            assert!((x - 40.5).abs() <= 1.0 && (y - 40.5).abs() <= 1.0, "starts at the press: ({x}, {y})");
            assert!((w - 60.0).abs() <= 1.0 && (height - 40.0).abs() <= 1.0, "{w}x{height}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn the_dashboard_counts_in_the_background_and_counts_again_after_an_action() {
    let f = fixture();
    let mut h = harness_as(&f, "vera", Role::Verifier);
    h.state_mut().apply(rgbt_label::app::Command::Dashboard);
    h.step();
    // The first frame starts the count in the background instead of freezing the window.
    assert!(h.state().dashboard_counting() && h.state().dashboard().is_none());
    h.state_mut().wait_for_dashboard();
    h.run_steps(2);
    assert!(h.query_by_label("Counting every frame's review record…").is_none());
    assert!(h.query_by_label("Refresh").is_some(), "the counts are shown");
    let frames = h.state().workbench().unwrap().dataset().frames().len();
    assert_eq!(h.state().dashboard().unwrap().states["submitted"], frames);
    // A verify makes the counts stale: they are counted again, with one verified frame.
    h.get_by_label("Verify (V)").click();
    h.run_steps(2);
    assert!(h.state().dashboard_counting() || h.state().dashboard().is_some_and(|d| d.states["verified"] == 1));
    h.state_mut().wait_for_dashboard();
    h.run_steps(2);
    let dash = h.state().dashboard().unwrap();
    assert_eq!((dash.states["submitted"], dash.states["verified"]), (frames - 1, 1));
}
