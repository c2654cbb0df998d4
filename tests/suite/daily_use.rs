//! egui_kittest tests of what a new annotator meets in a day of use (issue #19): panes that never
//! move under the pen, layouts and hidden side panels that are remembered, the live prediction
//! shown where one looks, filters shown as removable chips, stale leases, a Verify button that is
//! disabled exactly when it would be refused, the app's own path dialog, and model review agreeing
//! with `rgbt-label eval`; the alignment check of the registration issue (#13); and the Segment tool
//! (#18: click, Shift-click, box, preview, Enter through the paint rule, Esc).

use crate::common;
use crate::common::gui::*;

use egui::{Key, Modifiers};
use egui_kittest::Harness;
use egui_kittest::kittest::{NodeT, Queryable};
use rgbt_label::app::WorkbenchApp;
use rgbt_label::app::settings::{PaneContent, PaneLayout};
use rgbt_label::base::raster;
use rgbt_label::workflow::Role;

fn pane_rect(h: &Harness<'_, WorkbenchApp>, pane: &str) -> egui::Rect {
    h.get_by_label(pane).rect()
}

/// Renames frame `old` to `new` in every modality folder (same stem, same extension).
fn rename_frame(root: &std::path::Path, old: &str, new: &str) {
    for split in std::fs::read_dir(root).unwrap().flatten().filter(|e| e.path().is_dir()) {
        for modality in std::fs::read_dir(split.path()).unwrap().flatten().filter(|e| e.path().is_dir()) {
            for file in std::fs::read_dir(modality.path()).unwrap().flatten() {
                let path = file.path();
                if path.file_stem().and_then(|s| s.to_str()) == Some(old) {
                    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("png").to_owned();
                    std::fs::rename(&path, path.with_file_name(format!("{new}.{ext}"))).unwrap();
                }
            }
        }
    }
}

/// Scribbles background and the largest object of the current frame's ground truth, as an
/// annotator would, in the RGB pane.
fn scribble_two_classes(h: &mut Harness<'_, WorkbenchApp>) -> (u8, (i64, i64)) {
    let truth = h.state().workbench().unwrap().current().unwrap().labels().clone();
    let object = largest_object_class(&truth);
    let (ox, oy) = deep_pixel(&truth, object, 4).expect("an object with an inside");
    let (bx, by) = deep_pixel(&truth, 0, 12).expect("background");
    h.state_mut().settings_mut().brush_radius = 2.0;
    h.key_press(Key::S);
    h.key_press(Key::Num0);
    drag_image(h, "RGB pane", &[(bx as f32, by as f32), (bx as f32 + 8.0, by as f32)]);
    h.key_press([Key::Num0, Key::Num1, Key::Num2, Key::Num3, Key::Num4][object as usize]);
    drag_image(h, "RGB pane", &[(ox as f32 - 2.0, oy as f32), (ox as f32 + 2.0, oy as f32)]);
    (object, (ox, oy))
}

#[test]
fn the_panes_stay_put_while_the_side_panels_texts_change() {
    let f = fixture();
    // A long frame name: its list row then gains "* " (unsaved) and the panel a long training line.
    let d = rgbt_label::dataset::Dataset::open(&f.root).unwrap();
    let long = "0_subterranean_tunnel_survey_rig_b_session_2026_12_16_frame_000001";
    rename_frame(&f.root, &d.frames()[0].name, long);
    let mut h = harness(&f);
    let index = h.state().workbench().unwrap().dataset().find(long).unwrap();
    h.state_mut().navigate(index);
    h.run_steps(3);
    let before = pane_rect(&h, "RGB pane");
    let labels_before = pane_rect(&h, "Labels over RGB pane");
    // A brush stroke, checking the panes at every step of it (the first dab makes the frame dirty).
    h.key_press(Key::B);
    h.key_press(Key::Num2);
    h.run_steps(2);
    let points: Vec<_> = [(40.0, 40.0), (60.0, 45.0), (80.0, 50.0), (100.0, 55.0)]
        .iter()
        .map(|&(x, y)| screen_of(&h, "Labels over RGB pane", x, y))
        .collect();
    h.hover_at(points[0]);
    h.run_steps(1);
    h.drag_at(points[0]);
    for &p in &points[1..] {
        h.hover_at(p);
        h.run_steps(1);
        assert_eq!(pane_rect(&h, "RGB pane"), before, "the panes moved mid-stroke");
    }
    h.drop_at(points[3]);
    h.run_steps(2);
    assert!(h.state().workbench().unwrap().is_frame_dirty(index), "the stroke made the frame dirty");
    assert_eq!(pane_rect(&h, "Labels over RGB pane"), labels_before, "the dirty mark moved the panes");
    // Scribbles and a live training: the Learn section gains "Trained ... trees ..." and more.
    scribble_two_classes(&mut h);
    h.state_mut().wait_for_learning();
    h.run_steps(3);
    assert!(h.state().learn().status.starts_with("Trained"), "{}", h.state().learn().status);
    assert_eq!(pane_rect(&h, "RGB pane"), before, "the training status moved the panes");
    // The issue tool's hint, a rejection's state tag: still no movement.
    h.key_press(Key::I);
    h.run_steps(3);
    assert_eq!(pane_rect(&h, "RGB pane"), before, "the issue tool's hint moved the panes");
    // And the tools panel has the width it opened with (300 px): no row of it pushed it wider.
    assert_tools_panel_at_default_width(&h);
}

/// The right panel's width is exactly its default: 300 px, plus the central panel's 8 px margin and
/// the harness's own 8 px, between it and the panes of the right column of the 2 x 2 layout (the
/// harness window is 1500 px wide). Until #31 it was 13 px wider: the Learn sliders pushed it.
fn assert_tools_panel_at_default_width(h: &Harness<'_, WorkbenchApp>) {
    let beside = 1500.0 - pane_rect(h, "Thermal pane").right();
    assert!((beside - 316.0).abs() < 1.0, "the tools panel and its margins are {beside} px wide, not 316");
}

#[test]
fn nine_classes_and_long_class_names_do_not_widen_the_tools_panel() {
    let f = fixture();
    // The dataset's own class set: MFNet's nine, with long names.
    let classes: Vec<serde_json::Value> = (0..9)
        .map(|i| serde_json::json!({"id": i, "name": format!("class number {i} with a long name"), "color": [i * 20, 100, 200 - i * 20]}))
        .collect();
    std::fs::write(f.root.join("rgbt-label.json"), serde_json::json!({"name": "long", "classes": classes}).to_string())
        .unwrap();
    let mut h = harness(&f);
    h.run_steps(3);
    assert_eq!(h.state().workbench().unwrap().dataset().classes().len(), 9);
    assert_tools_panel_at_default_width(&h);
    for key in [Key::S, Key::W, Key::I, Key::B] {
        h.key_press(key);
        h.run_steps(2);
        assert_tools_panel_at_default_width(&h);
    }
}

#[test]
fn layouts_cycle_with_y_the_side_panels_hide_with_ctrl_b_and_both_are_remembered() {
    let f = fixture();
    let mut h = harness(&f);
    h.run_steps(2);
    assert_eq!(h.state().settings().layout, PaneLayout::Grid, "2 x 2 by default");
    assert!(h.query_by_label("Labels over thermal pane").is_some(), "four panes");
    let grid_width = pane_rect(&h, "RGB pane").width();
    h.key_press(Key::Y);
    h.run_steps(3);
    assert_eq!(h.state().settings().layout, PaneLayout::Single);
    assert!(h.query_by_label("Thermal pane").is_none(), "one pane");
    let single_width = pane_rect(&h, "RGB pane").width();
    assert!(single_width > grid_width * 1.8, "{single_width} vs {grid_width}");
    h.key_press_modifiers(Modifiers::COMMAND, Key::B);
    h.run_steps(3);
    assert!(h.state().settings().side_panels_hidden);
    let full_width = pane_rect(&h, "RGB pane").width();
    assert!(full_width > single_width + 400.0, "the side panels gave their width: {full_width} vs {single_width}");
    assert!(h.query_by_label("Autosave when leaving a frame").is_none(), "the tools panel is hidden");
    // Every layout in turn, then back to where we were.
    for expected in
        [PaneLayout::SideBySide, PaneLayout::Stacked, PaneLayout::Three, PaneLayout::Grid, PaneLayout::Single]
    {
        h.key_press(Key::Y);
        h.run_steps(2);
        assert_eq!(h.state().settings().layout, expected);
        let panes = h
            .get_all_by_role(egui::accesskit::Role::Canvas)
            .filter(|n| n.accesskit_node().label().is_some_and(|l| l.ends_with(" pane")));
        assert_eq!(panes.count(), expected.pane_count(), "{expected:?}");
    }
    h.state_mut().save_settings();
    drop(h);
    let h = harness(&f);
    assert_eq!(h.state().settings().layout, PaneLayout::Single, "the layout is remembered");
    assert!(h.state().settings().side_panels_hidden, "and the hidden panels");
}

#[test]
fn the_first_live_prediction_shows_itself_and_says_where() {
    // Labels panes in view: the prediction layer goes on over them.
    let f = fixture();
    let mut h = harness(&f);
    h.state_mut().settings_mut().layout = PaneLayout::Three;
    h.state_mut().settings_mut().learn.prediction_over_labels = false;
    h.run_steps(2);
    let (object, (ox, oy)) = scribble_two_classes(&mut h);
    h.state_mut().wait_for_learning();
    h.run_steps(2);
    let status = h.state().learn().status.clone();
    assert!(h.state().settings().learn.prediction_over_labels, "{status}");
    assert!(status.contains("over the label panes"), "{status}");
    let p = &h.state().learn().prediction.as_ref().unwrap().prediction;
    assert_eq!(p.labels.get(ox, oy), Some(object));
    // No label pane in the layout: the last pane switches to the prediction.
    let f = fixture();
    let mut h = harness(&f);
    h.state_mut().settings_mut().layout = PaneLayout::SideBySide;
    h.state_mut().settings_mut().learn.prediction_over_labels = false;
    h.run_steps(2);
    scribble_two_classes(&mut h);
    h.state_mut().wait_for_learning();
    h.run_steps(2);
    assert_eq!(h.state().settings().visible_panes(), [PaneContent::Rgb, PaneContent::PredictionOverRgb]);
    assert!(h.state().learn().status.contains("in pane 2 (Prediction over RGB)"), "{}", h.state().learn().status);
    assert!(h.query_by_label("Prediction over RGB pane").is_some());
}

#[test]
fn a_confusion_cell_filter_shows_as_a_chip_that_removes_it() {
    let f = fixture();
    store_predictions(&f);
    let mut h = harness_as(&f, "vera", Role::Verifier);
    h.state_mut().wait_for_model_review();
    h.run_steps(2);
    assert_eq!(h.state().visible_frames(), vec![0, 1, 2]);
    assert!(h.query_by_label_contains("predicted as").is_none(), "no chip without a filter");
    let e = h.state().model_review().errors[2].as_ref().unwrap().as_ref().unwrap().clone();
    let class = (1..5u8).find(|&c| e.confusion.get(0, c as usize) > 0).expect("a false positive class");
    h.state_mut().select_confusion_cell(0, class);
    h.run_steps(2);
    // Frame 0 (current) has no such pixels: the list drops it and says so; the chips say why.
    assert!(!h.state().visible_frames().contains(&0));
    let name = h.state().workbench().unwrap().dataset().frames()[0].name.clone();
    assert!(h.query_by_label(&format!("{name} is hidden by the filters")).is_some());
    let chip = h.get_by_label_contains("background predicted as");
    assert!(chip.accesskit_node().label().unwrap().ends_with("by model ×"));
    assert!(h.query_by_label_contains("most false positives first").is_some(), "the ordering is a chip too");
    h.get_by_label_contains("background predicted as").click();
    h.run_steps(2);
    assert_eq!(h.state().model_review().filter, rgbt_label::eval::review::DiffFilter::All);
    h.get_by_label_contains("most false positives first").click();
    h.run_steps(2);
    assert_eq!(h.state().visible_frames(), vec![0, 1, 2], "both chips removed: the whole list, in order");
    assert!(h.query_by_label_contains("hidden by the filters").is_none());
}

/// A pid that is certainly not running: a child that has exited and been reaped.
fn dead_pid() -> u32 {
    let mut child = std::process::Command::new("true").spawn().unwrap();
    let pid = child.id();
    child.wait().unwrap();
    pid
}

#[test]
fn a_lease_left_by_a_dead_process_here_frees_the_frame_and_a_live_one_shows_local_time() {
    use rgbt_label::workflow::lease::{Lease, host_name};
    let f = fixture();
    let d = rgbt_label::dataset::Dataset::open(&f.root).unwrap();
    let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_secs();
    let write = |i: usize, lease: &Lease| {
        let path = d.frames()[i].lease_path();
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, serde_json::to_string(lease).unwrap()).unwrap();
    };
    // Frame 0: bob's session on this machine was killed 1 minute into its lease.
    write(0, &Lease { user: "bob".into(), host: host_name(), pid: dead_pid(), expires_unix: now + 540, started: 0 });
    // Frame 1: bob is working on it from another machine for 5 more minutes.
    write(1, &Lease { user: "bob".into(), host: "other-host".into(), pid: 1, expires_unix: now + 300, started: 0 });
    let mut h = harness_as(&f, "ann", Role::Annotator);
    assert!(h.state().can_edit(), "a dead process's lease on this host is stale at once: {:?}", h.state().lock_state());
    h.state_mut().navigate(1);
    h.run_steps(2);
    assert!(!h.state().can_edit());
    let locked = h.get_by_label_contains("Locked by bob until");
    let node = locked.accesskit_node();
    let text = node.label().or(node.value()).unwrap_or_default().to_string();
    assert!(text.contains("(in 5 min)"), "{text}");
    assert!(!text.contains("Z ("), "local time, not UTC's RFC 3339: {text}");
    // Painting there is refused with a status line; the line goes when the user leaves the frame.
    h.key_press(Key::B);
    drag_image(&mut h, "Labels over RGB pane", &[(20.0, 20.0), (40.0, 20.0)]);
    assert!(h.state().status().contains("locked"), "{}", h.state().status());
    h.state_mut().navigate(2);
    h.run_steps(2);
    assert!(!h.state().status().contains("locked"), "{}", h.state().status());
}

#[test]
fn verify_is_disabled_with_the_reason_for_whoever_labelled_the_frame() {
    let f = fixture();
    let mut h = harness_as(&f, "ann", Role::Annotator);
    // A stroke that changes label pixels (a save that changes none records no labeller).
    clear_labels(&mut h);
    h.key_press(Key::B);
    drag_image(&mut h, "Labels over RGB pane", &[(30.0, 30.0), (60.0, 30.0)]);
    h.key_press_modifiers(Modifiers::COMMAND, Key::Enter);
    h.run_steps(2);
    assert_eq!(state_of(&h), rgbt_label::workflow::FrameState::Submitted);
    // The same person as verifier: Verify would be refused, so it is disabled.
    h.state_mut().set_role(Role::Verifier);
    h.run_steps(2);
    assert!(h.get_by_label("Verify (V)").accesskit_node().is_disabled(), "ann cannot verify her own labels");
    assert!(!h.get_by_label("Reject (R)").accesskit_node().is_disabled(), "but she may send it back");
    // Another verifier: enabled, and it works.
    h.state_mut().set_user("vera".into());
    h.run_steps(2);
    assert!(!h.get_by_label("Verify (V)").accesskit_node().is_disabled());
    h.get_by_label("Verify (V)").click();
    h.run_steps(2);
    assert_eq!(state_of(&h), rgbt_label::workflow::FrameState::Verified, "{:?}", h.state().error());
}

#[test]
fn open_dataset_asks_with_the_apps_own_path_dialog_with_tab_completion_and_recent_folders() {
    let f = fixture();
    let second = small_dataset(&f, "second_dataset", 2, 3);
    let mut h = harness(&f);
    h.key_press_modifiers(Modifiers::COMMAND, Key::O);
    h.run_steps(2);
    assert!(h.state_mut().path_dialog_mut().is_some(), "Ctrl+O opens the dialog (never a dead button)");
    // Type the start of the folder's name; Tab completes it.
    let typed = format!("{}/seco", f._dir.path().display());
    h.state_mut().path_dialog_mut().unwrap().text = typed;
    h.run_steps(1);
    // The field has the focus from the start, so Tab goes to it.
    h.key_press(Key::Tab);
    h.run_steps(2);
    let text = h.state_mut().path_dialog_mut().unwrap().text.clone();
    assert_eq!(text, format!("{}/", second.display()), "Tab completed the folder");
    // A file where a folder is needed is refused with the reason, and the dialog stays.
    h.state_mut().path_dialog_mut().unwrap().text = format!("{}/rgbt-label.json", second.display());
    std::fs::write(second.join("rgbt-label.json"), "{}").unwrap();
    h.run_steps(1);
    h.get_by_label("Open").click();
    h.run_steps(2);
    let dialog = h.state_mut().path_dialog_mut().expect("still open");
    assert!(dialog.message().unwrap().contains("not a folder"), "{:?}", dialog.message());
    std::fs::remove_file(second.join("rgbt-label.json")).unwrap();
    dialog.text = text;
    h.run_steps(1);
    h.get_by_label("Open").click();
    h.run_steps(3);
    assert!(h.state_mut().path_dialog_mut().is_none());
    assert_eq!(h.state().workbench().unwrap().dataset().root(), second.as_path());
    assert_eq!(h.state().settings().recent_folders.first(), Some(&second));
    // Next time the folder is offered under Recent folders.
    h.key_press_modifiers(Modifiers::COMMAND, Key::O);
    h.run_steps(2);
    assert!(h.query_by_label(&second.display().to_string()).is_some());
    h.key_press(Key::Escape);
    h.run_steps(2);
    assert!(h.state_mut().path_dialog_mut().is_none(), "Esc closes it");
}

#[test]
fn model_review_and_eval_give_the_same_iou_at_the_prediction_size() {
    use rgbt_label::base::raster::{self, Plane};
    let f = fixture();
    // Predictions at half the labels' size (as PSTNet's 640x360 against 1280x720), shifted by a
    // pixel so that there are errors to count.
    let d = rgbt_label::dataset::Dataset::open(&f.root).unwrap();
    for frame in d.frames() {
        let labels = raster::read_gray8(&frame.label_path()).unwrap();
        let (w, hgt) = (labels.width() / 2, labels.height() / 2);
        let px: Vec<u8> = (0..hgt)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .map(|(x, y)| labels.get((2 * x + 3).min(labels.width() - 1) as i64, (2 * y) as i64).unwrap())
            .collect();
        let (pred, _) = frame.prediction_paths("half");
        std::fs::create_dir_all(pred.parent().unwrap()).unwrap();
        raster::save_gray8(&pred, &Plane::from_pixels(w, hgt, px).unwrap()).unwrap();
    }
    let mut h = harness_as(&f, "vera", Role::Verifier);
    h.state_mut().wait_for_model_review();
    h.run_steps(2);
    let errors = h.state().model_review().errors.clone();
    let (total, frames, bad) = rgbt_label::eval::review::total_confusion(&errors, 5);
    assert_eq!((frames, bad), (3, 0));
    let gui_iou = total.iou(rgbt_label::eval::metrics::Convention::Pst900);
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rgbt-label"))
        .args(["eval", f.root.to_str().unwrap(), "--pred-set", "half", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["convention"], "pst900");
    assert!(v["resolution"].as_str().unwrap().starts_with("prediction size (160x90)"), "{}", v["resolution"]);
    assert_eq!(v["confusion"], serde_json::json!(total.rows()), "the same pixels counted");
    for (c, gui) in gui_iou.iter().enumerate() {
        let cli = v["per_class_iou"][c].as_f64().unwrap();
        assert!((cli - gui).abs() < 1e-12, "class {c}: CLI {cli}, GUI {gui}");
    }
    // The window says which size and convention it used.
    h.key_press(Key::F3);
    h.run_steps(3);
    assert!(h.query_by_label_contains("at the prediction's size, labels resized by nearest").is_some());
}

#[test]
fn ctrl_u_switches_user_by_typing_the_new_name() {
    let f = fixture();
    let mut h = harness_as(&f, "ann", Role::Annotator);
    h.key_press_modifiers(Modifiers::COMMAND, Key::U);
    h.run_steps(2);
    // The old name is selected: typing replaces it.
    h.event(egui::Event::Text("zoe".into()));
    h.run_steps(1);
    h.key_press(Key::Enter);
    h.run_steps(2);
    assert_eq!(h.state().settings().user_name.as_deref(), Some("zoe"));
    assert_eq!(h.state().settings().role, Role::Annotator, "the role stays");
}

/// The registration demo (align::scene's rig, 320 x 180, three frames) registered by the core; the
/// native thermal of frame1 slipped 4 thermal pixels, so its registered thermal is off.
fn misregistered_fixture() -> Fixture {
    rig_fixture((320, 180))
}

/// `synth-rig`'s demo at RGB `size`, registered, with frame 1's thermal slipped.
fn rig_fixture(size: (u32, u32)) -> Fixture {
    use rgbt_label::align::{batch, scene};
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    let s = scene::write_rig_dataset(&root, 3, size, &[1]).unwrap();
    let dataset = rgbt_label::dataset::Dataset::open(&root).unwrap();
    let report = batch::register_dataset(
        &dataset,
        &s.calib,
        &batch::DatasetRunOptions::default(),
        &|_| rgbt_label::align::Nudge::default(),
        &Default::default(),
        &Default::default(),
    );
    assert_eq!(report.registered, 3, "{report:?}");
    let config = dir.path().join("config/settings.json");
    Fixture { root, config, _dir: dir }
}

#[test]
fn the_alignment_check_finds_the_slipped_frame_first_and_a_verifier_corrects_it() {
    use rgbt_label::align::score;
    use rgbt_label::base::raster;
    let f = misregistered_fixture();
    // Tall enough that the right panel's Alignment section is on screen without scrolling.
    let mut h = harness_sized(&f, "vera", Role::Verifier, egui::Vec2::new(1500.0, 2000.0));
    h.state_mut().settings_mut().set_pane(0, PaneContent::AlignmentCheck);
    h.run_steps(3);
    assert!(h.query_by_label("Alignment check pane").is_some());
    h.get_by_label("Score all frames").click();
    h.run_steps(1);
    h.state_mut().wait_for_alignment_scores();
    h.run_steps(2);
    h.get_by_label("Worst aligned first").click();
    h.run_steps(2);
    assert_eq!(h.state().visible_frames()[0], 1, "the slipped frame comes first: {:?}", h.state().alignment().scores);
    assert!(h.query_by_label_contains("worst aligned first").is_some(), "the ordering shows as a chip");
    assert!(
        h.query_by_label_contains("frame1  (train) [unlabeled] off ").is_some(),
        "the list says how far off frame1 is"
    );
    // On f1: the best shift, previewed, then saved.
    h.state_mut().navigate(1);
    h.run_steps(3);
    h.state_mut().wait_for_alignment_scores();
    h.run_steps(2);
    let before = h.state().alignment().scores[1].clone().unwrap().unwrap();
    assert!(before.misalignment_px() >= 5.0, "{before:?}");
    h.get_by_label("Use best shift").click();
    h.run_steps(2);
    let nudge = h.state().alignment().nudge;
    assert!((nudge.dx - 4.0).abs() < 1.0 && nudge.dy.abs() < 1.0, "{nudge:?}");
    h.state_mut().wait_for_alignment_scores();
    h.run_steps(2);
    assert!(h.query_by_label_contains("with the correction:").is_some(), "the preview's score is shown");
    h.get_by_label("Save correction").click();
    h.run_steps(3);
    let record = rgbt_label::workflow::ops::load(&h.state().workbench().unwrap().dataset().frames()[1]).unwrap();
    assert_eq!(record.alignment, Some(nudge));
    assert_eq!(record.history.last().unwrap().action, rgbt_label::workflow::Action::Align);
    // The frame's thermal was re-registered on disk and shown: it now agrees with RGB.
    let dataset = h.state().workbench().unwrap().dataset().clone();
    let after = score::score_frame(&dataset, 1).unwrap();
    assert!(after.misalignment_px() < 2.0 && after.at_zero > before.at_zero + 0.1, "{before:?} -> {after:?}");
    let shown = h.state().workbench().unwrap().current().unwrap().data().thermal.clone().unwrap();
    assert_eq!(shown, raster::read_gray8(&dataset.frames()[1].thermal().unwrap()).unwrap());
    // Blink on its key; swipe by dragging the divider, which paints nothing.
    h.key_press(Key::Backtick);
    h.run_steps(2);
    assert!(h.state().alignment().blink);
    h.get_by_label("Swipe").click();
    h.run_steps(2);
    assert_eq!(h.state().alignment().swipe, Some(0.5));
    let labels = h.state().workbench().unwrap().current().unwrap().labels().clone();
    drag_image(&mut h, "Alignment check pane", &[(160.0, 90.0), (200.0, 90.0), (240.0, 90.0)]);
    let swipe = h.state().alignment().swipe.unwrap();
    assert!((swipe - 0.75).abs() < 0.02, "divider at {swipe}");
    assert_eq!(
        h.state().workbench().unwrap().current().unwrap().labels(),
        &labels,
        "dragging the divider paints nothing"
    );
}

#[test]
fn an_annotator_sees_the_correction_but_cannot_save_it() {
    let f = misregistered_fixture();
    let mut h = harness_sized(&f, "ann", Role::Annotator, egui::Vec2::new(1500.0, 2000.0));
    h.state_mut().navigate(1);
    h.run_steps(3);
    // The section starts folded for annotators (their panel is for painting); they can open it.
    assert!(h.query_by_label("Save correction").is_none());
    h.get_by_label("Alignment").click();
    h.run_steps(3);
    h.state_mut().alignment_mut().nudge.dx = 3.0;
    h.run_steps(2);
    assert!(h.get_by_label("Save correction").accesskit_node().is_disabled());
}

#[test]
fn a_rig_is_calibrated_in_the_calibration_window_and_saved_as_the_datasets_calibration() {
    use rgbt_label::align::calibrate::synth::CaptureSet;
    use rgbt_label::align::calibrate::{Board, BoardSize};
    let f = rig_fixture((640, 360));
    // Captures of the fixture's own rig (640x360 RGB, 320x256 thermal), so the preview registers.
    let captures = f.root.parent().unwrap().join("captures");
    let board = Board::new(BoardSize { cols: 7, rows: 4 }, 0.08).unwrap();
    let set = CaptureSet::session_for(rgbt_label::align::scene::rig((640, 360)), board, 6, 3);
    assert_eq!(set.poses.len(), 6);
    set.write(&captures).unwrap();
    let mut h = harness_sized(&f, "vera", Role::Verifier, egui::Vec2::new(1500.0, 2000.0));
    h.key_press(Key::F5);
    h.run_steps(2);
    assert!(h.query_by_label_contains("Choose the folder of capture pairs").is_some(), "F5 opens the window");
    {
        let window = &mut h.state_mut().calibration;
        window.folder = captures.display().to_string();
        window.board = "7x4".into();
        window.square = 0.08;
    }
    h.run_steps(1);
    h.get_by_label("Find corners").click();
    h.run_steps(1);
    h.state_mut().wait_for_calibration();
    h.run_steps(3);
    h.state_mut().wait_for_calibration();
    h.run_steps(3);
    let report =
        h.state().calibration.report.clone().unwrap_or_else(|| panic!("not solved: {}", h.state().calibration.status));
    // One pair's thermal board is too far and oblique to find (5 px squares at the fisheye's edge):
    // it is listed with the reason and left out; the other five are used.
    let missing: Vec<usize> = (0..6).filter(|&k| report.views[k].thermal.is_err()).collect();
    assert!(missing.len() <= 1, "{:?}", report.views.iter().map(|v| v.thermal.clone()).collect::<Vec<_>>());
    let used = 6 - missing.len();
    assert_eq!(report.used, used);
    assert!(report.rms_stereo_px < 0.5, "{}", report.rms_stereo_px);
    assert!(h.query_by_label_contains(&format!("{used} pairs used")).is_some());
    assert_eq!(h.query_all_by_label("not found").count(), missing.len());
    assert!(h.query_by_label_contains("Corners coloured by reprojection error").is_some(), "the pair's images show");
    assert!(h.query_by_label_contains("Open frame registered with this calibration").is_some());
    // The pair list is where it was before the solution came (issue #31: it moved down by the
    // summary's height when solving ended).
    let list_top =
        |h: &Harness<'_, WorkbenchApp>| h.get_by_label_contains("pairs (click a name to see it)").rect().top();
    let solved_at = list_top(&h);
    let solution = h.state_mut().calibration.report.take();
    h.run_steps(2);
    assert!(h.get_by_label("Save calibration…").accesskit_node().is_disabled(), "nothing to save before a solution");
    assert_eq!(list_top(&h), solved_at, "the pair list does not move when the solution comes");
    h.state_mut().calibration.report = solution;
    h.run_steps(2);
    // Unticking a pair solves again without it.
    let untick = (0..6).find(|k| !missing.contains(k) && *k > 0).unwrap();
    h.get_all_by_label("use").nth(untick).unwrap().click();
    h.run_steps(2);
    h.state_mut().wait_for_calibration();
    h.run_steps(2);
    assert_eq!(h.state().calibration.excluded, vec![untick]);
    let resolved = h.state().calibration.report.clone();
    assert_eq!(resolved.unwrap_or_else(|| panic!("{}", h.state().calibration.status)).used, used - 1);
    assert!(h.query_by_label_contains(&format!("{} pairs used", used - 1)).is_some());
    // Selecting another pair shows it.
    h.get_by_label_contains("view_04").click();
    h.run_steps(2);
    assert_eq!(h.state().calibration.selected, 4);
    // "Save calibration…" offers calibration.json in the dataset's folder.
    h.get_by_label("Save calibration…").click();
    h.run_steps(2);
    let offered = h.state_mut().path_dialog_mut().map(|d| d.text.clone()).unwrap_or_default();
    assert_eq!(std::path::PathBuf::from(&offered), f.root.join("calibration.json"), "{offered}");
    h.key_press(Key::Escape);
    h.run_steps(2);
    // Saved where register-dataset and the alignment check read it; the dataset's calibration.json
    // is replaced only when the user says so, and the old one is kept.
    let path = f.root.join("calibration.json");
    let before = std::fs::read_to_string(&path).unwrap();
    h.get_by_label("Save as the dataset's calibration.json").click();
    h.run_steps(2);
    assert_eq!(std::fs::read_to_string(&path).unwrap(), before, "not replaced without asking");
    assert!(h.query_by_label_contains("Replace it?").is_some());
    h.get_by_label_contains("Replace (keep the old one").click();
    h.run_steps(2);
    let after = std::fs::read_to_string(&path).unwrap();
    assert_ne!(before, after);
    assert_eq!(std::fs::read_to_string(f.root.join("calibration.previous.json")).unwrap(), before);
    let saved = rgbt_label::align::Calibration::read(&path).unwrap();
    let truth = rgbt_label::align::scene::rig((640, 360));
    let landing = rgbt_label::align::calibrate::solve::landing_difference(&truth, &saved, &[1.0, 3.0], 8);
    assert!(landing.rms < 0.5, "{landing:?}");
    let file: serde_json::Value = serde_json::from_str(&after).unwrap();
    assert_eq!(file["quality"]["used"], used - 1);
    // Another folder clears what was found in this one; a folder that cannot be read says so in
    // the error colour.
    h.get_by_label("or RGB folder:").click();
    h.run_steps(1);
    h.get_by_label("or RGB folder:").type_text("/nonexistent/rgb");
    h.run_steps(2);
    assert!(h.state().calibration.detections.is_none() && h.state().calibration.report.is_none());
    h.state_mut().calibration.thermal_folder = "/nonexistent/thermal".into();
    h.run_steps(1);
    h.get_by_label("Find corners").click();
    h.run_steps(1);
    h.state_mut().wait_for_calibration();
    h.run_steps(2);
    let window = &h.state().calibration;
    assert!(window.status_is_error && window.status.contains("/nonexistent/rgb"), "{}", window.status);
}

#[test]
fn a_dataset_is_registered_from_the_calibration_window_and_files_written_beside_the_app_show() {
    let f = rig_fixture((320, 180));
    let thermal_of =
        |h: &Harness<'_, WorkbenchApp>, k: usize| h.state().workbench().unwrap().dataset().frames()[k].thermal();
    // Frame 2's registered thermal is missing when the dataset opens.
    let dataset = rgbt_label::dataset::Dataset::open(&f.root).unwrap();
    let missing = dataset.frames()[2].thermal().unwrap();
    std::fs::remove_file(&missing).unwrap();
    let mut h = harness_sized(&f, "vera", Role::Verifier, egui::Vec2::new(1500.0, 1200.0));
    assert_eq!(thermal_of(&h, 2), None);
    h.key_press(Key::F5);
    h.run_steps(2);
    h.get_by_label("Register the dataset").click();
    h.run_steps(1);
    h.state_mut().wait_for_dataset_registration();
    h.run_steps(2);
    let status = h.state().calibration.registration.status.clone();
    assert!(status.starts_with("1 frames registered") && status.contains("2 already done"), "{status}");
    assert!(!h.state().calibration.registration.status_is_error, "{status}");
    assert_eq!(thermal_of(&h, 2), Some(missing.clone()), "the new file shows without reopening");
    // A register-dataset run beside the app: what it wrote shows within a few seconds.
    let first = thermal_of(&h, 0).unwrap();
    std::fs::remove_file(&first).unwrap();
    std::thread::sleep(std::time::Duration::from_millis(2100));
    h.run_steps(2);
    assert_eq!(thermal_of(&h, 0), None, "a removed file is seen");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rgbt-label"))
        .args(["register-dataset", f.root.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    std::thread::sleep(std::time::Duration::from_millis(2100));
    h.run_steps(2);
    assert_eq!(thermal_of(&h, 0), Some(first));
    // Scores were dropped with the old files: none is shown for a file it was not computed from.
    let scores = &h.state().alignment().scores;
    assert!(
        scores
            .iter()
            .enumerate()
            .all(|(k, s)| s.is_none() || Some(k) == h.state().workbench().unwrap().current_index())
    );
}

/// A folder of the real FLIR files (copied), opened in the app.
fn camera_fixture() -> Option<Fixture> {
    let real = common::realdata("thermal16")?;
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("flir");
    std::fs::create_dir_all(&root).unwrap();
    for name in ["wikimedia_cc0_flir_b60_aqua_tower.jpg", "fie_flir_ax8.jpg"] {
        std::fs::copy(real.join(name), root.join(name)).unwrap();
    }
    let config = dir.path().join("config/settings.json");
    Some(Fixture { root, config, _dir: dir })
}

#[test]
fn a_flir_frame_shows_in_celsius_with_the_inspector_in_degrees_and_its_mapping_is_nudged_and_saved() {
    let Some(f) = camera_fixture() else { return };
    let mut h = harness_sized(&f, "tester", Role::Annotator, egui::Vec2::new(1500.0, 1400.0));
    assert_eq!(h.state().workbench().unwrap().dataset().format(), rgbt_label::dataset::Format::Camera);
    assert!(h.state().current_has_celsius());
    h.get_by_label("°C").click();
    h.run_steps(3);
    assert_eq!(h.state().settings().thermal_source, rgbt_label::app::settings::ThermalSource::Celsius);
    let (lo, hi) = h.state().celsius_range().expect("a °C range");
    assert!(lo < hi && lo > -80.0 && hi < 80.0, "{lo} {hi}");
    // The inspector reads °C where the pointer is over thermal.
    let at = screen_of(&h, "Thermal pane", 320.0, 240.0);
    h.hover_at(at);
    h.run_steps(2);
    let text = h.state().inspector_text();
    assert!(text.contains("°C") && text.contains("raw"), "{text}");
    // A chosen range replaces the stretch.
    h.state_mut().settings_mut().celsius_range = Some([-20.0, 10.0]);
    h.run_steps(2);
    assert_eq!(h.state().celsius_range(), Some((-20.0, 10.0)));
    // F6: move the thermal 1 px right twice; saved for the dataset and applied to the frame.
    let before = h.state().workbench().unwrap().current().unwrap().data().thermal_raw.clone().unwrap();
    h.key_press(Key::F6);
    h.run_steps(2);
    assert!(h.query_by_label_contains("mapping from tags").is_some());
    h.get_by_label("Right").click();
    h.run_steps(2);
    h.get_by_label("Right").click();
    h.run_steps(2);
    let after = h.state().workbench().unwrap().current().unwrap().data().thermal_raw.clone().unwrap();
    let row = 240;
    let seen: Vec<i64> = (0..470).filter(|&x| before.get(x, row).is_some_and(|v| v != 0)).collect();
    let agree = seen
        .iter()
        .filter(|&&x| {
            before.get(x, row).zip(after.get(x + 2, row)).is_some_and(|(p, q)| (p as i32 - q as i32).abs() <= 1)
        })
        .count();
    assert!(seen.len() > 200 && agree * 100 >= seen.len() * 97, "moved 2 px: {agree} of {}", seen.len());
    let config = std::fs::read_to_string(f.root.join("rgbt-label.json")).unwrap();
    assert!(config.contains("tags, adjusted"), "{config}");
    // Object parameters: an emissivity override applied to the dataset.
    let c0 = h.state().workbench().unwrap().current().unwrap().data().celsius.clone().unwrap();
    h.state_mut().apply_camera_intent(rgbt_label::app::camera_settings::CameraIntent::SaveObject(
        rgbt_label::thermal::ObjectOverrides { emissivity: Some(0.6), ..Default::default() },
    ));
    h.run_steps(2);
    let c1 = h.state().workbench().unwrap().current().unwrap().data().celsius.clone().unwrap();
    let count = after.get(320, 240).unwrap();
    assert!((c1.get(count) - c0.get(count)).abs() > 0.3, "{} vs {}", c1.get(count), c0.get(count));
    assert!(std::fs::read_to_string(f.root.join("rgbt-label.json")).unwrap().contains("\"emissivity\": 0.6"));
    // A rig calibration of the camera (visible 640x480, thermal 80x60) becomes the model's mapping.
    use rgbt_label::align::{Calibration, Camera, CameraModel, Extrinsics};
    let calib = Calibration {
        rgb: Camera::new(560.0, 560.0, 319.5, 239.5, CameraModel::None, (640, 480)),
        thermal: Camera::new(70.0, 70.0, 39.5, 29.5, CameraModel::None, (80, 60)),
        thermal_from_rgb: Extrinsics {
            rotation: nalgebra::Matrix3::identity(),
            translation: nalgebra::Vector3::new(-0.02, 0.0, 0.0),
        },
        depth_scale: 1000.0,
    };
    let calib_path = f.root.parent().unwrap().join("rig.json");
    std::fs::write(&calib_path, calib.to_json()).unwrap();
    h.state_mut().apply_camera_intent(rgbt_label::app::camera_settings::CameraIntent::FromCalibration(calib_path, 2.0));
    h.run_steps(2);
    assert!(h.state().status().contains("from the calibration"), "{}", h.state().status());
    let config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(f.root.join("rgbt-label.json")).unwrap()).unwrap();
    let mappings = config["thermal_camera"]["mappings"].as_object().unwrap();
    assert!(mappings.values().any(|m| m["source"].as_str().unwrap().starts_with("calibration")), "{config}");
    // Paint a label in the visible frame and save: it lands beside the camera files.
    h.key_press(Key::B);
    drag_image(&mut h, "RGB pane", &[(100.0, 100.0), (140.0, 100.0)]);
    h.key_press_modifiers(egui::Modifiers::COMMAND, Key::S);
    h.run_steps(2);
    assert!(f.root.join("labels").read_dir().unwrap().count() >= 1);
}

#[test]
fn labels_go_out_as_labelme_and_come_back_from_another_tool_through_the_file_menus_windows() {
    use rgbt_label::interchange::InterchangeFormat;
    let f = fixture();
    let mut h = harness(&f);
    // Export: Ctrl+E, labelme, every labelled frame, into a new folder.
    h.key_press_modifiers(Modifiers::COMMAND, Key::E);
    h.run_steps(2);
    assert!(h.query_by_label("Export labels").is_some(), "Ctrl+E opens the Export window");
    let out = f._dir.path().join("as-labelme");
    {
        let w = &mut h.state_mut().interchange;
        w.export_format = InterchangeFormat::Labelme;
        w.only = None;
        w.destination = out.display().to_string();
    }
    h.run_steps(1);
    assert!(h.query_by_label_contains("one mask shape per connected piece").is_some(), "what the format keeps is said");
    h.get_by_label("Export").click();
    h.run_steps(1);
    h.state_mut().wait_for_interchange();
    h.run_steps(2);
    assert!(h.query_all_by_label_contains("Exported 3 frames").count() > 0, "{:?}", h.state().interchange.last_export);
    let jsons: Vec<_> = ["train", "test"]
        .iter()
        .flat_map(|s| std::fs::read_dir(out.join(s)).into_iter().flatten().flatten())
        .filter(|e| e.path().extension().is_some_and(|x| x == "json"))
        .collect();
    assert_eq!(jsons.len(), 3);
    // Another tool's labels: every frame's labels with a block of backpack, as labelme files.
    let other = f._dir.path().join("other");
    rgbt_label::dataset::synth::generate(
        &other,
        &rgbt_label::dataset::synth::SynthOptions { frames: 3, width: 320, height: 180, seed: 11 },
    )
    .unwrap();
    let mut wanted = Vec::new();
    for i in 0..3 {
        let path =
            frame_label_file(&f, &h, i).to_string_lossy().replace(&*f.root.to_string_lossy(), &other.to_string_lossy());
        let mut l = raster::read_gray8(std::path::Path::new(&path)).unwrap();
        for y in 10..40 {
            for x in 10..60 {
                let k = l.index(x, y);
                l.pixels_mut()[k] = 2;
            }
        }
        raster::save_labels(std::path::Path::new(&path), &l).unwrap();
        wanted.push(l);
    }
    let theirs = f._dir.path().join("theirs");
    {
        let d = rgbt_label::dataset::Dataset::open(&other).unwrap();
        let statuses = rgbt_label::workflow::ops::all_status(&d);
        let options = rgbt_label::interchange::export::ExportOptions {
            format: InterchangeFormat::Labelme,
            selection: rgbt_label::workflow::export::Selection { only: None, split: None },
            coco_masks: Default::default(),
            images: false,
        };
        rgbt_label::interchange::export::export(
            &d,
            &statuses,
            &options,
            &theirs,
            &Default::default(),
            &Default::default(),
        )
        .unwrap();
    }
    // Import: Ctrl+I, read, the mapping is shown before anything is written, then import.
    h.key_press_modifiers(Modifiers::COMMAND, Key::I);
    h.run_steps(2);
    {
        let w = &mut h.state_mut().interchange;
        w.import_format = InterchangeFormat::Labelme;
        w.source = theirs.display().to_string();
        w.force = true;
    }
    h.run_steps(1);
    h.get_by_label("Read and show the mapping").click();
    h.run_steps(1);
    h.state_mut().wait_for_interchange();
    h.run_steps(2);
    assert!(h.query_all_by_label("2 backpack").count() > 0, "the mapping row shows the dataset class");
    assert!(h.query_by_label_contains("3 frame(s) read; 3 would be written, 0 unchanged, 0 left out").is_some());
    // The fixture's labelled frames count as submitted: the window says so before anything is written.
    assert!(h.query_by_label_contains("3 of them are submitted, verified or relabelled: written only").is_some());
    for (i, want) in wanted.iter().enumerate() {
        assert_ne!(&raster::read_gray8(&frame_label_file(&f, &h, i)).unwrap(), want, "nothing written before Import");
    }
    h.get_by_label("Import 3 frame(s)").click();
    h.run_steps(1);
    h.state_mut().wait_for_interchange();
    h.run_steps(3);
    for (i, want) in wanted.iter().enumerate() {
        assert_eq!(&raster::read_gray8(&frame_label_file(&f, &h, i)).unwrap(), want, "frame {i} imported");
    }
    assert!(
        h.state().interchange.last_import.as_deref().unwrap_or("").starts_with("Imported 3 frame(s)"),
        "{:?}",
        h.state().interchange.last_import
    );
    // The open frame shows the imported labels.
    assert_eq!(label_at(&h, 20, 20), 2);
}

#[test]
fn the_learn_panel_shows_the_chosen_features_and_rings_the_next_stroke() {
    let f = fixture();
    // Tall enough that the whole Learn panel is on screen.
    let mut h = harness_sized(&f, "tester", Role::Annotator, egui::Vec2::new(1500.0, 1600.0));
    scribble_two_classes(&mut h);
    h.state_mut().wait_for_learning();
    h.run_steps(3);
    let model = h.state().learn().model.clone().expect("a trained classifier");
    let choice = model.info.selection.clone().expect("the features were chosen from the strokes");
    // Two strokes (one per class) leave nothing to hold out: the panel says so, and every feature is used.
    assert!(!choice.validated());
    assert_eq!(choice.columns.len(), model.forest.features);
    h.get_by_label_contains("too few strokes to compare feature sets");
    // The generated frames' thermal is registered: nothing is moved.
    assert_eq!(h.state().learn_thermal_shift(), None);
    assert!(h.query_by_label_contains("onto RGB for learning").is_none());
    // The ring and its line; Go there centres the panes on it.
    let s = h.state().current_suggestion().expect("a suggestion after two strokes");
    let scribbles = h.state().workbench().unwrap().current().unwrap().scribbles().clone();
    assert_eq!(scribbles.get(s.x as i64, s.y as i64), Some(rgbt_label::predict::forest::NOT_ANNOTATED));
    h.get_by_label_contains(&format!("Next stroke: the ring at ({}, {})", s.x, s.y));
    h.get_by_label("Go there").click();
    h.run_steps(2);
    assert_eq!(h.state().view().center_in_image, egui::vec2(s.x as f32 + 0.5, s.y as f32 + 0.5));
    // Turning suggestions off removes ring and line.
    h.get_by_label("Suggest where to scribble next").click();
    h.run_steps(2);
    assert_eq!(h.state().current_suggestion(), None);
    assert!(h.query_by_label_contains("Next stroke").is_none());
}

fn segment_harness(f: &Fixture) -> Harness<'static, WorkbenchApp> {
    let fixtures = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sam");
    let mut h = harness(f);
    let s = &mut h.state_mut().settings_mut().segment;
    s.encoder = Some(fixtures.join("sam_encoder.onnx"));
    s.decoder = Some(fixtures.join("sam_decoder.onnx"));
    s.prefetch_next = false;
    // tract: the same answers with or without ONNX Runtime on the machine.
    h.state_mut().settings_mut().learn.network_backend = rgbt_label::predict::network::runtime::BackendChoice::Tract;
    h
}

#[test]
fn segment_click_previews_enter_commits_one_undo_step_and_esc_drops() {
    let f = fixture();
    let mut h = segment_harness(&f);
    clear_labels(&mut h);
    h.key_press_modifiers(Modifiers::SHIFT, egui::Key::W);
    h.run_steps(2);
    assert_eq!(h.state().tool(), rgbt_label::app::Tool::Segment);
    h.state_mut().wait_for_segment();
    h.run_steps(2);
    assert!(h.state().segment_state().model.is_some(), "{:?}", h.state().error());
    assert_eq!(h.state().segment_state().cached_embeddings(), 1, "the frame's embedding is computed on opening");
    assert!(h.query_by_label_contains("Encoder").is_some() && h.query_by_label("sam_decoder.onnx").is_some());

    // A click previews a mask (nothing painted yet), drawn on the panes.
    click_image(&mut h, "RGB pane", 160.0, 90.0);
    h.state_mut().wait_for_segment();
    h.run_steps(2);
    let preview = h.state().segment_state().preview.clone().unwrap_or_else(|| {
        panic!(
            "no preview: status {:?}, prompt {:?}, tool {:?}",
            h.state().status(),
            h.state().segment_state().prompt.points,
            h.state().tool()
        )
    });
    assert_eq!(preview.frame, (180, 320));
    let area = preview.area();
    assert!(area > 0 && area < 320 * 180, "area {area}");
    let labels = |h: &Harness<'_, WorkbenchApp>| h.state().workbench().unwrap().current().unwrap().labels().clone();
    assert!(labels(&h).pixels().iter().all(|&v| v == 0), "a preview paints nothing");
    assert!(h.state().status().contains("Enter commits"), "{}", h.state().status());

    // Shift-click adds a negative point, refining from the previous mask.
    let shift_click = screen_of(&h, "RGB pane", 20.0, 20.0);
    h.input_mut().events.push(egui::Event::ModifiersChanged(Modifiers::SHIFT));
    h.input_mut().events.push(egui::Event::PointerMoved(shift_click));
    h.run_steps(1);
    for pressed in [true, false] {
        h.input_mut().events.push(egui::Event::PointerButton {
            pos: shift_click,
            button: egui::PointerButton::Primary,
            pressed,
            modifiers: Modifiers::SHIFT,
        });
        h.run_steps(1);
    }
    h.input_mut().events.push(egui::Event::ModifiersChanged(Modifiers::NONE));
    h.state_mut().wait_for_segment();
    h.run_steps(2);
    let prompt = &h.state().segment_state().prompt;
    assert_eq!(prompt.points.len(), 2);
    assert!(prompt.points[0].2 && !prompt.points[1].2, "{:?}", prompt.points);
    assert!(prompt.previous.is_some(), "the first answer is fed back");
    let preview = h.state().segment_state().preview.clone().unwrap();

    // Enter paints exactly the mask as the selected class; one undo step takes it back.
    let class = h.state().class();
    h.key_press(egui::Key::Enter);
    h.run_steps(2);
    let painted = labels(&h);
    let mask = preview.mask();
    assert!(painted.pixels().iter().zip(&mask).all(|(&l, &m)| if m { l == class } else { l == 0 }));
    assert!(h.state().segment_state().preview.is_none() && !h.state().segment_state().has_prompt());
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::Z);
    h.run_steps(2);
    assert!(labels(&h).pixels().iter().all(|&v| v == 0), "one undo step");

    // A dragged box is a prompt too; Esc drops it and paints nothing.
    drag_image(&mut h, "Thermal pane", &[(100.0, 40.0), (150.0, 80.0), (220.0, 140.0)]);
    h.state_mut().wait_for_segment();
    h.run_steps(2);
    let rect = h.state().segment_state().prompt.rect.expect("a box");
    assert!((rect[0] - 100.0).abs() < 2.0 && (rect[3] - 140.0).abs() < 2.0, "{rect:?}");
    assert!(h.state().segment_state().preview.is_some());
    h.key_press(egui::Key::Escape);
    h.run_steps(2);
    assert!(!h.state().segment_state().has_prompt() && h.state().segment_state().preview.is_none());
    assert!(labels(&h).pixels().iter().all(|&v| v == 0));
}

#[test]
fn segment_commits_through_the_paint_rule_and_reads_thermal_or_both() {
    let f = fixture();
    let mut h = segment_harness(&f);
    h.state_mut().settings_mut().segment.on = rgbt_label::predict::segment::SegmentOn::Both;
    h.state_mut().select_segment_tool();
    h.state_mut().wait_for_segment();
    h.run_steps(2);
    assert_eq!(h.state().segment_state().cached_embeddings(), 2, "both: an RGB and a thermal embedding");
    // Protect every class but background: Segment may paint only background pixels.
    let before = h.state().workbench().unwrap().current().unwrap().labels().clone();
    h.state_mut().select_class(4);
    for c in 1..=4u8 {
        h.state_mut().set_protected(c, true);
    }
    h.state_mut().segment_click((160.0, 90.0), true);
    h.state_mut().wait_for_segment();
    h.run_steps(2);
    let preview = h.state().segment_state().preview.clone().unwrap();
    h.key_press(egui::Key::Enter);
    h.run_steps(2);
    let after = h.state().workbench().unwrap().current().unwrap().labels().clone();
    for ((&b, &a), &m) in before.pixels().iter().zip(after.pixels()).zip(&preview.mask()) {
        let expected = if m && b == 0 { 4 } else { b };
        assert_eq!(a, expected);
    }
}
