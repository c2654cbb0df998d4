//! egui_kittest, files from cameras and other tools and the labelling aids: a FLIR frame in °C,
//! labels out as labelme and back, the Learn panel's features and rings, and the Segment tool (#18:
//! click, Shift-click, box, preview, Enter through the paint rule, Esc).

use super::*;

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
