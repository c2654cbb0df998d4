//! egui_kittest tests of what a new annotator meets in a day of use (issue #19): panes that never
//! move under the pen, layouts and hidden side panels that are remembered, the live prediction
//! shown where one looks, filters shown as removable chips, stale leases, a Verify button that is
//! disabled exactly when it would be refused, the app's own path dialog, and model review agreeing
//! with `rgbt-label eval`. A rig's windows are in `rig`, camera files, other tools' files and the
//! labelling aids in `tools`; the fixtures they share are here.

mod rig;
mod tools;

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
