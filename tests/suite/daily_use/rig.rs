//! egui_kittest, a team's own rig in the app: the alignment check finds the slipped frame and a
//! verifier corrects it (#13), the calibration window calibrates a rig and registers a dataset.

use super::*;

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
