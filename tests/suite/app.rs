//! egui_kittest tests that drive the real app: open a generated dataset, drag to paint, undo,
//! polygon fill, fill, save, autosave on frame change, error frames.

use crate::common;
use crate::common::gui::*;

use egui::{Key, Modifiers, Pos2, Vec2};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use rgbt_label::app::WorkbenchApp;
use rgbt_label::base::raster;

#[test]
fn the_whole_frame_stays_in_view_when_the_panes_change_size_until_the_user_zooms() {
    let f = fixture();
    let mut h = harness(&f);
    let (w, hgt) = h.state().workbench().unwrap().current().unwrap().labels().size();
    let corners = [(0.0, 0.0), (w as f32 - 1.0, 0.0), (0.0, hgt as f32 - 1.0), (w as f32 - 1.0, hgt as f32 - 1.0)];
    let all_visible = |h: &Harness<'_, WorkbenchApp>| {
        let rect = h.get_by_label("RGB pane").rect().expand(1.0);
        corners.iter().all(|&(x, y)| rect.contains(screen_of(h, "RGB pane", x, y)))
    };
    h.run_steps(2);
    assert!(all_visible(&h), "fitted at start");
    let wide = h.get_by_label("RGB pane").rect().width();
    // A narrower window (or a side panel growing) shrinks the panes: the view follows.
    h.set_size(Vec2::new(1000.0, 800.0));
    h.run_steps(3);
    assert!(h.get_by_label("RGB pane").rect().width() < wide * 0.8, "the panes shrank");
    assert!(all_visible(&h), "refitted to the narrower pane");
    // Once the user zooms, their view is kept when the panes change again.
    let rect = h.get_by_label("RGB pane").rect();
    wheel_zoom_in_at(&mut h, rect.center());
    h.run_steps(5);
    let zoomed = h.state().view();
    h.set_size(Vec2::new(1600.0, 1000.0));
    h.run_steps(3);
    assert_eq!(h.state().view(), zoomed, "a view the user zoomed is not refitted");
}

#[test]
fn drag_in_rgb_pane_paints_and_undo_restores() {
    let f = fixture();
    let mut h = harness(&f);
    clear_labels(&mut h);
    let before = h.state().workbench().unwrap().current().unwrap().labels().clone();
    h.key_press(Key::Num2);
    h.run_steps(1);
    assert_eq!(h.state().class(), 2);
    let a = screen_of(&h, "RGB pane", 60.0, 90.0);
    let b = screen_of(&h, "RGB pane", 200.0, 90.0);
    drag(&mut h, &[a, Pos2::new((a.x + b.x) / 2.0, a.y), b]);
    for x in [60, 100, 130, 170, 200] {
        assert_eq!(label_at(&h, x, 90), 2, "pixel ({x}, 90) painted");
    }
    assert_eq!(label_at(&h, 130, 10), 0, "far from the stroke stays background");
    assert_painted_only_within(&h, 2, (60 - 9, 90 - 9), (200 + 9, 90 + 9));
    assert!(h.state().window_title().ends_with('●'), "{}", h.state().window_title());
    let session = h.state().workbench().unwrap().current().unwrap();
    let undo_steps = session.history().undo_len();
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.run_steps(2);
    let session = h.state().workbench().unwrap().current().unwrap();
    assert_eq!(session.history().undo_len(), undo_steps - 1, "one drag is one undo step");
    assert_eq!(session.labels(), &before);
    h.key_press_modifiers(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
    h.run_steps(2);
    assert_eq!(label_at(&h, 130, 90), 2, "redo");
}

#[test]
fn stroke_in_thermal_pane_lands_on_the_same_label_pixels() {
    let f = fixture();
    let mut h = harness(&f);
    clear_labels(&mut h);
    h.key_press(Key::Num4);
    let a = screen_of(&h, "Thermal pane", 40.0, 40.0);
    let b = screen_of(&h, "Thermal pane", 90.0, 40.0);
    drag(&mut h, &[a, b]);
    assert_eq!(label_at(&h, 40, 40), 4);
    assert_eq!(label_at(&h, 90, 40), 4);
    assert_painted_only_within(&h, 4, (40 - 9, 40 - 9), (90 + 9, 40 + 9));
}

#[test]
fn polygon_fill_with_enter() {
    let f = fixture();
    let mut h = harness(&f);
    clear_labels(&mut h);
    h.key_press(Key::P);
    h.key_press(Key::Num3);
    h.run_steps(1);
    for (x, y) in [(100.0, 40.0), (200.0, 40.0), (200.0, 120.0), (100.0, 120.0)] {
        click_image(&mut h, "Labels over RGB pane", x, y);
    }
    assert_eq!(label_at(&h, 150, 80), 0, "nothing filled before Enter");
    h.key_press(Key::Enter);
    h.run_steps(2);
    assert_eq!(label_at(&h, 150, 80), 3);
    assert_eq!(label_at(&h, 101, 41), 3);
    assert_eq!(label_at(&h, 90, 80), 0);
    assert_eq!(label_at(&h, 210, 80), 0);
    // Esc cancels a polygon in progress.
    click_image(&mut h, "Labels over RGB pane", 10.0, 10.0);
    click_image(&mut h, "Labels over RGB pane", 60.0, 10.0);
    click_image(&mut h, "Labels over RGB pane", 60.0, 30.0);
    h.key_press(Key::Escape);
    h.key_press(Key::Enter);
    h.run_steps(2);
    assert_eq!(label_at(&h, 50, 15), 0);
}

#[test]
fn fill_tool_and_class_picker_buttons() {
    let f = fixture();
    let mut h = harness(&f);
    clear_labels(&mut h);
    h.get_by_label("Fill (G)").click();
    h.run_steps(1);
    h.get_by_label("2 backpack").click();
    h.run_steps(1);
    assert_eq!(h.state().class(), 2);
    click_image(&mut h, "RGB pane", 150.0, 90.0);
    let labels = h.state().workbench().unwrap().current().unwrap().labels().clone();
    assert!(labels.pixels().iter().all(|&v| v == 2), "fill of an all-background frame covers it");
}

#[test]
fn protected_class_is_not_painted_over() {
    let f = fixture();
    let mut h = harness(&f);
    clear_labels(&mut h);
    h.key_press(Key::Num1);
    drag_image(&mut h, "RGB pane", &[(50.0, 50.0), (120.0, 50.0)]);
    assert_eq!(label_at(&h, 80, 50), 1);
    h.key_press(Key::L); // protect class 1
    h.key_press(Key::Num3);
    h.run_steps(1);
    drag_image(&mut h, "RGB pane", &[(80.0, 30.0), (80.0, 70.0)]);
    assert_eq!(label_at(&h, 80, 50), 1, "protected pixel kept");
    assert_eq!(label_at(&h, 80, 35), 3, "background around it painted");
}

#[test]
fn ctrl_s_saves_a_png_and_clears_the_mark() {
    let f = fixture();
    let mut h = harness(&f);
    clear_labels(&mut h);
    h.key_press(Key::Num4);
    drag_image(&mut h, "RGB pane", &[(30.0, 30.0), (90.0, 30.0)]);
    h.key_press_modifiers(Modifiers::COMMAND, Key::S);
    h.run_steps(2);
    let path = frame_label_file(&f, &h, 0);
    let saved = raster::read_gray8(&path).unwrap();
    assert_eq!(saved.get(60, 30), Some(4));
    assert_eq!(&saved, h.state().workbench().unwrap().current().unwrap().labels());
    assert!(!h.state().window_title().ends_with('●'));
    assert!(h.state().status().starts_with("Saved"), "{}", h.state().status());
    // The pre-existing ground truth was kept once.
    let original = path.parent().unwrap().parent().unwrap().join("labels_orig").join(path.file_name().unwrap());
    assert!(original.exists());
}

#[test]
fn switching_frames_autosaves_and_keys_navigate() {
    let f = fixture();
    let mut h = harness(&f);
    clear_labels(&mut h);
    h.key_press(Key::Num2);
    drag_image(&mut h, "RGB pane", &[(30.0, 100.0), (90.0, 100.0)]);
    let painted = h.state().workbench().unwrap().current().unwrap().labels().clone();
    h.key_press(Key::D);
    h.run_steps(2);
    assert_eq!(h.state().workbench().unwrap().current_index(), Some(1));
    let on_disk = raster::read_gray8(&frame_label_file(&f, &h, 0)).unwrap();
    assert_eq!(on_disk, painted, "leaving the frame saved it");
    h.key_press(Key::End);
    h.run_steps(2);
    assert_eq!(h.state().workbench().unwrap().current_index(), Some(2));
    h.key_press(Key::A);
    h.run_steps(2);
    assert_eq!(h.state().workbench().unwrap().current_index(), Some(1));
    h.key_press(Key::Home);
    h.run_steps(2);
    assert_eq!(h.state().workbench().unwrap().current_index(), Some(0));
    assert_eq!(h.state().workbench().unwrap().current().unwrap().labels(), &painted, "reopened from disk");
}

#[test]
fn without_autosave_leaving_asks_and_keep_in_memory_keeps_edits() {
    let f = fixture();
    let mut h = harness(&f);
    h.state_mut().settings_mut().autosave = false;
    clear_labels(&mut h);
    let label_file = frame_label_file(&f, &h, 0);
    let on_disk_before = std::fs::read(&label_file).unwrap();
    h.key_press(Key::D);
    h.run_steps(2);
    assert_eq!(h.state().workbench().unwrap().current_index(), Some(0), "did not leave yet");
    h.get_by_label("Keep in memory").click();
    h.run_steps(2);
    assert_eq!(h.state().workbench().unwrap().current_index(), Some(1));
    assert_eq!(std::fs::read(&label_file).unwrap(), on_disk_before, "not saved");
    assert!(h.state().workbench().unwrap().is_frame_dirty(0), "kept in memory");
    assert!(h.state().window_title().ends_with('●'));
}

#[test]
fn a_broken_frame_shows_its_error_and_the_rest_keeps_working() {
    let f = fixture();
    let broken = {
        let d = rgbt_label::dataset::Dataset::open(&f.root).unwrap();
        d.frames()[1].rgb().unwrap()
    };
    let bytes = std::fs::read(&broken).unwrap();
    std::fs::write(&broken, &bytes[..bytes.len() / 3]).unwrap();
    let mut h = harness(&f);
    h.key_press(Key::D);
    h.run_steps(2);
    let err = h.state().workbench().unwrap().current_error().unwrap().to_owned();
    assert!(err.contains(&*broken.file_name().unwrap().to_string_lossy()), "{err}");
    h.key_press(Key::D);
    h.run_steps(2);
    assert_eq!(h.state().workbench().unwrap().current_index(), Some(2));
    assert!(h.state().workbench().unwrap().current().is_some());
}

#[test]
fn view_is_shared_and_wheel_zooms_around_the_cursor() {
    let f = fixture();
    let mut h = harness(&f);
    let rect = h.get_by_label("RGB pane").rect();
    let anchor = rect.center() + Vec2::new(40.0, 20.0);
    let before = h.state().view();
    let under = before.image_from_screen(rect, anchor);
    wheel_zoom_in_at(&mut h, anchor);
    h.run_steps(20);
    let after = h.state().view();
    assert!(after.zoom > before.zoom * 1.2, "zoomed in: {} -> {}", before.zoom, after.zoom);
    let still = after.image_from_screen(rect, anchor);
    assert!((still - under).length() < 1.0, "point under the cursor stays: {under:?} vs {still:?}");
    h.key_press(Key::F);
    h.run_steps(2);
    let rect = h.get_by_label("RGB pane").rect();
    let fit = (rect.width() / 320.0).min(rect.height() / 180.0);
    assert!((h.state().view().zoom - fit).abs() < 1e-3, "fit: {} vs {fit}", h.state().view().zoom);
    assert!((h.state().view().center_in_image - Vec2::new(160.0, 90.0)).length() < 1e-3);
}

#[test]
fn last_dataset_frame_and_view_settings_persist_between_runs() {
    let f = fixture();
    let mut h = harness(&f);
    h.key_press(Key::D);
    h.key_press(Key::O); // outline only
    h.key_press(Key::T); // raw 16-bit thermal
    h.run_steps(2);
    let frame = h.state().workbench().unwrap().dataset().frames()[1].name.clone();
    h.state_mut().save_settings();
    drop(h);
    // A second run with no dataset argument reopens the same dataset, frame and view settings.
    let again = WorkbenchApp::new(f.config.clone(), None, None, None);
    let wb = again.workbench().unwrap();
    assert_eq!(wb.dataset().root(), f.root.as_path());
    assert_eq!(wb.dataset().frames()[wb.current_index().unwrap()].name, frame);
    assert!(again.settings().outline_only);
    assert_eq!(again.settings().thermal_source, rgbt_label::app::settings::ThermalSource::Raw16);
}

#[test]
fn with_no_dataset_the_bundled_sample_opens() {
    let dir = tempfile::tempdir().unwrap();
    let app = WorkbenchApp::new(dir.path().join("settings.json"), None, None, None);
    let wb = app.workbench().expect("the sample opened");
    assert_eq!(wb.dataset().root(), rgbt_label::dataset::synth::sample_dataset().unwrap().as_path());
    assert_eq!(wb.dataset().frames().len(), 4);
    assert_eq!(wb.dataset().warnings().len(), 0);
    assert!(wb.current().is_some(), "first frame decoded");
    assert!(app.window_title().starts_with("rgbt-label — sample — "), "{}", app.window_title());
}

use rgbt_label::workflow::{Action, FrameState, IssueRegion, Role};

#[test]
fn typing_a_new_user_name_in_the_review_panel_switches_user_when_the_field_is_left() {
    let f = fixture();
    let mut h = harness_as(&f, "vera", Role::Annotator);
    let field = h.get_by_label("user");
    field.focus();
    h.run_steps(1);
    // The field used to be refilled from the settings every frame, so typed letters vanished.
    for letter in ["b", "o", "b"] {
        h.get_by_label("user").type_text(letter);
        h.run_steps(1);
    }
    assert_eq!(h.state().settings().user_name.as_deref(), Some("vera"), "nothing changes while typing");
    h.key_press(Key::Enter);
    h.run_steps(2);
    // The cursor starts at the end of the old name, so the typed letters follow it.
    assert_eq!(h.state().settings().user_name.as_deref(), Some("verabob"));
    assert_eq!(h.state().workbench().unwrap().user.as_ref().map(|(u, _)| u.as_str()), Some("verabob"));
}

#[test]
fn verifier_verifies_by_clicking_and_the_sidecar_records_it() {
    let f = fixture();
    let mut h = harness_as(&f, "vera", Role::Verifier);
    assert_eq!(state_of(&h), FrameState::Submitted, "ground truth waits for verification");
    h.get_by_label("Verify (V)").click();
    h.run_steps(2);
    assert_eq!(state_of(&h), FrameState::Verified);
    let entry = h.state().workbench().unwrap().dataset().frames()[0].clone();
    let sidecar: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(entry.sidecar_path()).unwrap()).unwrap();
    assert_eq!(sidecar["history"][0]["user"], "vera");
    assert_eq!(sidecar["history"][0]["action"], "verify");
    assert!(sidecar["history"][0]["label_hash"].as_str().unwrap().len() == 64);
}

#[test]
fn reject_with_the_issue_tool_pins_the_issue_where_clicked() {
    let f = fixture();
    let mut h = harness_as(&f, "vera", Role::Verifier);
    // R with no issue switches to the issue tool instead of rejecting.
    h.key_press(Key::R);
    h.run_steps(2);
    assert_eq!(state_of(&h), FrameState::Submitted);
    assert_eq!(h.state().tool(), rgbt_label::app::Tool::Issue);
    click_image(&mut h, "RGB pane", 120.0, 60.0);
    h.get_by_label("Reject with this issue").click();
    h.run_steps(2);
    assert_eq!(state_of(&h), FrameState::NeedsRelabel);
    let issue = h.state().review_record().unwrap().issues[0].clone();
    match issue.region {
        IssueRegion::Point { x, y } => assert!((x - 120.5).abs() < 1.0 && (y - 60.5).abs() < 1.0, "{x} {y}"),
        other => panic!("{other:?}"),
    }
    assert_eq!(issue.author, "vera");
}

#[test]
fn next_task_gives_an_annotator_their_rejected_frame_first() {
    let f = fixture();
    let d = rgbt_label::dataset::Dataset::open(&f.root).unwrap();
    let req = |action, user, role, issues| rgbt_label::workflow::ops::ActionRequest {
        action,
        user,
        role,
        note: "",
        issues,
        take_over_expired: false,
    };
    // ann submitted frame 2, ver rejected it; frame 1 has no label at all.
    rgbt_label::workflow::ops::act(&d, 2, req(Action::Start, "ann", Role::Annotator, vec![])).ok();
    std::fs::remove_file(d.frames()[1].label_path()).unwrap();
    let d = rgbt_label::dataset::Dataset::open(&f.root).unwrap();
    let _ = std::fs::remove_file(d.frames()[2].lease_path());
    let issue =
        (rgbt_label::workflow::IssueKind::Boundary, IssueRegion::Point { x: 1.0, y: 1.0 }, None, "edge".to_owned());
    rgbt_label::workflow::ops::act(&d, 2, req(Action::Reject, "ver", Role::Verifier, vec![issue])).unwrap();
    let mut h = harness_as(&f, "ann", Role::Annotator);
    h.key_press(Key::N);
    h.run_steps(2);
    assert_eq!(h.state().workbench().unwrap().current_index(), Some(2), "own rejected frame first");
    h.key_press(Key::N);
    h.run_steps(2);
    assert_eq!(h.state().workbench().unwrap().current_index(), Some(1), "then unlabeled");
}

#[test]
fn a_frame_locked_by_someone_else_is_read_only() {
    let f = fixture();
    let d = rgbt_label::dataset::Dataset::open(&f.root).unwrap();
    let lease = rgbt_label::workflow::lease::Lease {
        user: "bob".into(),
        host: "other-host".into(),
        pid: 1,
        expires_unix: u64::MAX / 2,
        started: 0,
    };
    let path = d.frames()[0].lease_path();
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(&path, serde_json::to_string(&lease).unwrap()).unwrap();
    let mut h = harness_as(&f, "ann", Role::Annotator);
    assert!(matches!(h.state().lock_state(), rgbt_label::app::review::LockState::Held(l) if l.user == "bob"));
    assert!(!h.state().can_edit());
    let before = h.state().workbench().unwrap().current().unwrap().labels().clone();
    h.key_press(Key::Num3);
    drag_image(&mut h, "RGB pane", &[(20.0, 20.0), (200.0, 150.0)]);
    assert_eq!(h.state().workbench().unwrap().current().unwrap().labels(), &before, "nothing painted");
    assert!(h.state().status().contains("locked"), "{}", h.state().status());
}

#[test]
fn show_changes_compares_with_the_submitted_version() {
    let f = fixture();
    // Frame 0 without a label file: unlabeled.
    let d = rgbt_label::dataset::Dataset::open(&f.root).unwrap();
    std::fs::remove_file(d.frames()[0].label_path()).unwrap();
    let mut h = harness_as(&f, "ann", Role::Annotator);
    assert_eq!(state_of(&h), FrameState::Unlabeled);
    clear_labels(&mut h);
    h.key_press_modifiers(Modifiers::COMMAND, Key::Enter);
    h.run_steps(2);
    assert_eq!(state_of(&h), FrameState::Submitted, "Ctrl+Enter submits (saving first)");
    h.key_press(Key::Num2);
    drag_image(&mut h, "RGB pane", &[(40.0, 40.0), (80.0, 40.0)]);
    h.key_press(Key::C);
    h.run_steps(3);
    let summary = h.state().review_changes_summary().unwrap();
    assert!(summary.starts_with("backpack: +") || summary.contains("backpack: +"), "{summary}");
    assert!(summary.contains("background: +0 / -"), "{summary}");
}

#[test]
fn model_review_sorts_worst_first_filters_by_confusion_cell_and_sends_back() {
    let f = fixture();
    store_predictions(&f);
    let mut h = harness_as(&f, "vera", Role::Verifier);
    h.state_mut().wait_for_model_review();
    h.run_steps(2);
    let review = h.state().model_review();
    assert_eq!(review.sets.len(), 1);
    assert_eq!(review.sets[0].count(), 3);
    let ious: Vec<f64> = review.errors.iter().map(|e| e.as_ref().unwrap().as_ref().unwrap().miou).collect();
    assert!((ious[0] - 1.0).abs() < 1e-12, "{ious:?}");
    assert!(ious[2] < ious[1] && ious[1] < 1.0, "{ious:?}");
    h.key_press(Key::F3);
    h.run_steps(2);
    h.get_by_label("worst IoU").click();
    h.run_steps(2);
    assert_eq!(h.state().visible_frames(), vec![2, 1, 0], "worst first");
    // Pixels labelled background but predicted as the first object's class exist on frames 1 and 2 only.
    let e = h.state().model_review().errors[2].as_ref().unwrap().as_ref().unwrap().clone();
    let class = (1..5u8).find(|&c| e.confusion.get(0, c as usize) > 0).expect("a false positive class");
    // Click the (background, class) cell of the heat map: 90 px of row names and 30 px of column
    // names, then 34 px cells.
    let matrix = h.get_by_label("confusion matrix").rect();
    let cell = matrix.min + Vec2::new(90.0 + (class as f32 + 0.5) * 34.0, 30.0 + 0.5 * 34.0);
    h.hover_at(cell);
    h.run_steps(1);
    h.drag_at(cell);
    h.run_steps(1);
    h.drop_at(cell);
    h.run_steps(2);
    assert_eq!(h.state().model_review().filter, rgbt_label::eval::review::DiffFilter::Cell(0, class));
    let visible = h.state().visible_frames();
    assert!(!visible.contains(&0) && visible.contains(&2), "{visible:?}");
    assert!(h.state().settings().panes.contains(&rgbt_label::app::settings::PaneContent::Errors));
    // Set B: the labels themselves, loaded as a folder paired by name; A and B then agree on
    // frame 0 only.
    let perfect = f._dir.path().join("perfect");
    std::fs::create_dir_all(&perfect).unwrap();
    for frame in rgbt_label::dataset::Dataset::open(&f.root).unwrap().frames() {
        std::fs::copy(frame.label_path(), perfect.join(format!("{}.png", frame.name))).unwrap();
    }
    h.state_mut().load_prediction_folder(&perfect, true);
    h.state_mut().wait_for_model_review();
    h.run_steps(2);
    let d = h.state().model_review().disagreement.clone().unwrap();
    assert_eq!(d[0], Some(0));
    assert!(d[1].unwrap() > 0 && d[2].unwrap() > 0, "{d:?}");
    h.get_by_label("A vs B").click();
    h.run_steps(2);
    // The selected confusion cell still filters the list; within it, most disagreement first.
    let visible = h.state().visible_frames();
    let counts: Vec<u64> = visible.iter().map(|&i| d[i].unwrap()).collect();
    assert!(counts.windows(2).all(|w| w[0] >= w[1]), "most disagreement first: {visible:?} {counts:?}");
    assert!(!visible.is_empty());
    // Go to the worst frame and send it back with an issue at the error region.
    h.state_mut().navigate(2);
    h.run_steps(3);
    assert!(h.state().inspector_text() == "—" || !h.state().inspector_text().is_empty());
    h.key_press(Key::X);
    h.run_steps(2);
    let record = h.state().review_record().unwrap();
    assert_eq!(record.state, FrameState::NeedsRelabel, "{:?}", h.state().error());
    match record.issues[0].region {
        IssueRegion::Box { w, h, .. } => {
            assert!(w >= 1.0 && h >= 1.0 && w < 100.0, "a region around the shifted edge: {w}x{h}")
        }
        ref other => panic!("{other:?}"),
    }
    assert_eq!(record.issues[0].class, Some(class));
    assert_eq!(record.issues[0].kind, rgbt_label::workflow::IssueKind::MissedArtifact);
}

#[test]
fn scribbles_train_live_predict_accept_and_undo() {
    let f = fixture();
    let mut h = harness(&f);
    let truth = h.state().workbench().unwrap().current().unwrap().labels().clone();
    clear_labels(&mut h);
    let cleared = h.state().workbench().unwrap().current().unwrap().labels().clone();
    let object = largest_object_class(&truth);
    let (ox, oy) = deep_pixel(&truth, object, 4).expect("an object with an inside");
    let (bx, by) = deep_pixel(&truth, 0, 12).expect("background");
    h.state_mut().settings_mut().brush_radius = 2.0;
    h.key_press(Key::S);
    h.run_steps(1);
    assert_eq!(h.state().tool(), rgbt_label::app::Tool::Scribble);
    h.key_press(Key::Num0);
    drag_image(&mut h, "RGB pane", &[(bx as f32, by as f32), (bx as f32 + 8.0, by as f32)]);
    h.key_press(match object {
        1 => Key::Num1,
        2 => Key::Num2,
        3 => Key::Num3,
        _ => Key::Num4,
    });
    drag_image(&mut h, "RGB pane", &[(ox as f32 - 2.0, oy as f32), (ox as f32 + 2.0, oy as f32)]);
    let session = h.state().workbench().unwrap().current().unwrap();
    assert_eq!(session.labels(), &cleared, "scribbles do not touch the label");
    assert_eq!(session.scribbles().get(ox, oy), Some(object));
    // Live mode trains after each stroke in the background; wait for it.
    h.state_mut().wait_for_learning();
    h.run_steps(2);
    let learn = h.state().learn();
    let p = learn
        .prediction
        .as_ref()
        .unwrap_or_else(|| panic!("a live prediction: {} {:?}", learn.status, h.state().error()));
    assert!(p.full, "the full-resolution prediction follows the preview");
    assert_eq!(p.prediction.labels.get(ox, oy), Some(object), "{}", learn.status);
    assert_eq!(p.prediction.labels.get(bx, by), Some(0));
    // Accept it: the label becomes the prediction, as one undo step.
    h.key_press(Key::Q);
    h.run_steps(2);
    let predicted = h.state().learn().prediction.as_ref().unwrap().prediction.labels.clone();
    let labels = h.state().workbench().unwrap().current().unwrap().labels().clone();
    let differing = labels.pixels().iter().zip(predicted.pixels()).filter(|(a, b)| a != b).count();
    assert_eq!(differing, 0, "accept copies the prediction: {}", h.state().status());
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.run_steps(2);
    assert_eq!(h.state().workbench().unwrap().current().unwrap().labels(), &cleared, "undo removes the accept");
    // Save the model, load it back, and apply it to the split: predictions land where model review reads them.
    let model_path = f.root.parent().unwrap().join("model.rgbtrf");
    h.state_mut().save_model_to(model_path.clone());
    let trained = h.state().learn().model.clone().unwrap();
    h.state_mut().load_model_from(model_path);
    assert_eq!(h.state().learn().model.as_deref(), Some(trained.as_ref()), "{:?}", h.state().error());
    h.state_mut().apply_to_frames(false);
    h.state_mut().wait_for_learning();
    h.run_steps(2);
    assert!(h.state().learn().status.contains("predicted"), "{}", h.state().learn().status);
    let d = rgbt_label::dataset::Dataset::open(&f.root).unwrap();
    let split = d.frames()[0].split.clone();
    for frame in d.frames().iter().filter(|fr| fr.split == split) {
        assert!(frame.prediction_paths("forest").0.exists(), "{}", frame.name);
    }
    // The next undo takes back the last scribble, not the label.
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.run_steps(2);
    let session = h.state().workbench().unwrap().current().unwrap();
    assert_eq!(session.scribbles().get(ox, oy), Some(rgbt_label::predict::forest::NOT_ANNOTATED));
    assert_eq!(session.labels(), &cleared);
}

#[test]
fn wand_grows_in_thermal_previews_and_commits_with_enter() {
    let f = fixture();
    let mut h = harness(&f);
    let truth = h.state().workbench().unwrap().current().unwrap().labels().clone();
    clear_labels(&mut h);
    let object = largest_object_class(&truth);
    let (ox, oy) = deep_pixel(&truth, object, 3).unwrap();
    h.state_mut().settings_mut().wand_source = rgbt_label::edit::assist::WandSource::Thermal8;
    h.state_mut().settings_mut().wand_tolerance = 10;
    h.key_press(Key::W);
    h.key_press(Key::Num3);
    h.run_steps(1);
    click_image(&mut h, "Thermal pane", ox as f32, oy as f32);
    let wand = h.state().learn().wand.as_ref().expect("wand seeded by the click");
    assert_eq!(wand.tolerance, 10);
    let before = h.state().workbench().unwrap().current().unwrap().labels().clone();
    assert_eq!(before.get(ox, oy), Some(0), "nothing lands before Enter");
    // Expected region, computed by the core on the same frame.
    let data = h.state().workbench().unwrap().current().unwrap().data().clone();
    let costs = rgbt_label::edit::assist::WandCosts::compute(
        &data,
        rgbt_label::edit::assist::WandSource::Thermal8,
        (ox as u32, oy as u32),
    )
    .unwrap();
    let region = costs.region(10);
    assert!(region.iter().filter(|&&r| r).count() > 20);
    h.key_press(Key::Enter);
    h.run_steps(2);
    let after = h.state().workbench().unwrap().current().unwrap().labels().clone();
    for (i, &inside) in region.iter().enumerate() {
        assert_eq!(after.pixels()[i] == 3, inside, "pixel {i}");
    }
    assert!(h.state().learn().wand.is_none());
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.run_steps(2);
    assert_eq!(h.state().workbench().unwrap().current().unwrap().labels(), &before, "one undo step");
}

#[test]
fn thermal_range_picked_in_a_pane_limits_the_brush() {
    let f = fixture();
    let mut h = harness(&f);
    clear_labels(&mut h);
    let data = h.state().workbench().unwrap().current().unwrap().data().clone();
    let thermal = data.thermal.clone().unwrap();
    // Pick the low bound by clicking a pixel, set the high bound by value.
    h.key_press(Key::K);
    h.run_steps(2);
    assert!(h.state().learn().range.enabled);
    h.get_by_label("Pick low").click();
    h.run_steps(1);
    let y = 90;
    let row: Vec<u8> = (0..320).map(|x| thermal.get(x, y).unwrap()).collect();
    let (px, &pv) = row.iter().enumerate().skip(40).take(240).max_by_key(|(_, v)| **v).unwrap();
    click_image(&mut h, "RGB pane", px as f32, y as f32);
    assert_eq!(h.state().learn().range.lo, pv as u32);
    assert_eq!(
        h.state().workbench().unwrap().current().unwrap().labels().get(px as i64, y),
        Some(0),
        "picking does not paint"
    );
    h.state_mut().learn_mut().range.hi = 255;
    h.state_mut().settings_mut().brush_radius = 2.0;
    h.key_press(Key::B);
    h.key_press(Key::Num2);
    drag_image(&mut h, "RGB pane", &[(40.0, y as f32), (280.0, y as f32)]);
    let labels = h.state().workbench().unwrap().current().unwrap().labels().clone();
    let mut painted = 0;
    for x in 40..=280i64 {
        let t = thermal.get(x, y).unwrap();
        let l = labels.get(x, y).unwrap();
        if t >= pv && t != 0 {
            assert_eq!(l, 2, "in range at x {x}");
            painted += 1;
        } else {
            assert_eq!(l, 0, "thermal {t} below {pv} at x {x} must stay background");
        }
    }
    assert!((1..241).contains(&painted), "{painted}");
}

#[test]
fn mfnet_from_its_checkpoint_predicts_the_frame_and_the_split_in_the_background() {
    let Some(real) = common::realdata("mfnet") else { return };
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("mf");
    common::mfnet_dataset(&real, &root, false);
    let f = Fixture { root, config: dir.path().join("config/settings.json"), _dir: dir };
    let mut h = harness(&f);
    h.state_mut().load_network_from(
        rgbt_label::predict::network::Architecture::Mfnet,
        real.join("licence_unclear/MFNet_final_legacy.pth"),
    );
    h.state_mut().wait_for_learning();
    assert!(h.state().learn().network.is_some(), "{:?}", h.state().error());
    h.state_mut().predict_with_network();
    h.state_mut().wait_for_learning();
    h.run_steps(2);
    let p = h.state().learn().prediction.as_ref().expect("network prediction");
    assert_eq!(p.source, "mfnet");
    let frame = h.state().workbench().unwrap().current_index().unwrap();
    let name = h.state().workbench().unwrap().dataset().frames()[frame].name.clone();
    let fixture =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("tests/fixtures/mfnet_argmax_{name}.png"));
    assert_eq!(p.prediction.labels, raster::read_labels(&fixture, 8).unwrap(), "same argmax as PyTorch");
    // Accept it as one undo step, then predict the split into predictions/mfnet/.
    h.key_press(Key::Q);
    h.run_steps(2);
    assert!(h.state().status().contains("mfnet"), "{}", h.state().status());
    h.state_mut().apply_network_to_frames(rgbt_label::predict::ApplyScope::Split);
    h.state_mut().wait_for_learning();
    let d = rgbt_label::dataset::Dataset::open(&f.root).unwrap();
    for fr in d.frames() {
        assert!(fr.prediction_paths("mfnet").0.exists(), "{}", fr.name);
    }
}

#[test]
fn pstnet_rgb_stream_chosen_in_the_panel_predicts_the_frame_at_its_size() {
    let f = fixture();
    let weights = f._dir.path().join("pstnet_rgb.safetensors");
    common::write_safetensors(&weights, &common::pstnet_state_dict("pstnet_rgb"));
    let mut h = harness(&f);
    // The panel offers the architecture and backend choices.
    h.get_by_label("Architecture");
    h.get_by_label("Backend");
    {
        let learn = &mut h.state_mut().settings_mut().learn;
        learn.network_architecture = rgbt_label::predict::network::Architecture::PstnetRgb;
        learn.network_backend = rgbt_label::predict::network::runtime::BackendChoice::Tract;
    }
    // A checkpoint of another architecture is refused with its name.
    h.state_mut().load_network_from(rgbt_label::predict::network::Architecture::Pstnet, weights.clone());
    h.state_mut().wait_for_learning();
    h.run_steps(2);
    assert!(h.state().learn().network.is_none());
    let err = h.state().error().unwrap_or_default().to_owned();
    assert!(err.contains("full PSTNet"), "{err}");
    assert!(err.contains("pstnet-rgb"), "{err}");
    let architecture = h.state().settings().learn.network_architecture;
    h.state_mut().load_network_from(architecture, weights);
    h.state_mut().wait_for_learning();
    h.run_steps(2);
    assert!(h.state().learn().network.is_some(), "{:?}", h.state().error());
    h.get_by_label("pstnet-rgb: 5 classes, input 3x360x640, tract");
    h.state_mut().predict_with_network();
    h.state_mut().wait_for_learning();
    h.run_steps(2);
    let p = h.state().learn().prediction.as_ref().expect("network prediction");
    assert_eq!(p.source, "pstnet-rgb");
    assert_eq!(p.prediction.labels.size(), (320, 180), "upsampled from 640x360 to the frame");
    // "to all frames" predicts every split into predictions/pstnet-rgb/.
    h.state_mut().apply_network_to_frames(rgbt_label::predict::ApplyScope::All);
    h.state_mut().wait_for_learning();
    h.run_steps(2);
    let d = rgbt_label::dataset::Dataset::open(&f.root).unwrap();
    assert!(d.frames().len() >= 3);
    for fr in d.frames() {
        assert!(fr.prediction_paths("pstnet-rgb").0.exists(), "{}", fr.name);
    }
}
