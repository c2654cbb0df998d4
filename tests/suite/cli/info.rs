//! CLI end to end: `synth` and `info` on generated datasets, on PST900 and MFNet folders assembled from
//! `../shared/realdata/`, and on bad input (truncated, hostile sizes, bombs, unopenable); what every
//! command shares (`--user`, error reports).

use super::*;

#[test]
fn synth_then_info_reports_the_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds");
    synth(&ds, 8, 200, 120, 4);
    let info = info_json(&ds, &["--decode"]);
    assert_eq!(info["format"], "pst900");
    assert_eq!(info["frames"], 8);
    assert_eq!(info["splits"]["train"], 6);
    assert_eq!(info["splits"]["test"], 2);
    assert_eq!(info["labelled"], 8);
    for m in ["rgb", "thermal", "thermal_raw", "depth", "labels"] {
        assert_eq!(info["modalities"][m], 8, "{m}");
    }
    assert_eq!(info["sizes"]["200x120"], 8);
    assert_eq!(info["warnings"].as_array().unwrap().len(), 0);
    assert_eq!(info["problems"].as_array().unwrap().len(), 0);
    // Text output names the same facts.
    let text = String::from_utf8(run(&["info", ds.to_str().unwrap()]).stdout).unwrap();
    assert!(text.contains("format    pst900") && text.contains("train 6"), "{text}");
}

#[test]
fn synth_is_deterministic_per_seed() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, c) = (dir.path().join("a"), dir.path().join("b"), dir.path().join("c"));
    synth(&a, 2, 96, 64, 9);
    synth(&b, 2, 96, 64, 9);
    synth(&c, 2, 96, 64, 10);
    let list = |d: &Path| {
        let mut files: Vec<PathBuf> = walk(d);
        files.sort();
        files
    };
    let (fa, fb) = (list(&a), list(&b));
    assert_eq!(fa.len(), 10);
    for (x, y) in fa.iter().zip(&fb) {
        assert_eq!(fs::read(x).unwrap(), fs::read(y).unwrap(), "{}", x.display());
    }
    let rgb = |d: &Path| walk(&d.join("train/rgb")).into_iter().next().unwrap();
    assert_ne!(fs::read(rgb(&a)).unwrap(), fs::read(rgb(&c)).unwrap());
}

#[test]
fn info_on_a_real_pst900_frame() {
    let Some(real) = realdata() else { return };
    let dir = tempfile::tempdir().unwrap();
    let split = dir.path().join("PST900_RGBT_Dataset/test");
    let name = "32_bag2a_rect_rgb_frame0000000140.png";
    for (folder, file) in
        [("rgb", "test140_rgb.png"), ("thermal", "test140_thermal8_holes.png"), ("labels", "test140_label_index.png")]
    {
        fs::create_dir_all(split.join(folder)).unwrap();
        fs::copy(real.join("pst900").join(file), split.join(folder).join(name)).unwrap();
    }
    let info = info_json(split.parent().unwrap(), &["--decode"]);
    assert_eq!(info["format"], "pst900");
    assert_eq!(info["frames"], 1);
    assert_eq!(info["splits"]["test"], 1);
    assert_eq!(info["labelled"], 1);
    assert_eq!(info["sizes"]["1280x720"], 1);
    assert_eq!(info["modalities"]["thermal"], 1);
    assert!(info["modalities"].get("thermal_raw").is_none());
    assert_eq!(info["problems"].as_array().unwrap().len(), 0, "{}", info["problems"]);
    // The real thermal has 22 214 holes; the frame decodes with them intact.
    let d = rgbt_label::dataset::Dataset::open(&split).unwrap();
    let frame = d.load_frame(0).unwrap();
    assert_eq!(rgbt_label::render::thermal::hole_count(frame.thermal.as_ref().unwrap()), 22_214);
    assert!(frame.labels.pixels().iter().all(|&v| v <= 3));
}

#[test]
fn info_on_real_mfnet_frames() {
    let Some(real) = realdata() else { return };
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ir_seg_dataset");
    fs::create_dir_all(root.join("images")).unwrap();
    fs::create_dir_all(root.join("labels")).unwrap();
    let names = ["00501D", "01101N", "01200N", "01500D"];
    for n in names {
        fs::copy(real.join(format!("mfnet/images/{n}.png")), root.join(format!("images/{n}.png"))).unwrap();
        fs::copy(real.join(format!("mfnet/labels/{n}.png")), root.join(format!("labels/{n}.png"))).unwrap();
    }
    fs::write(root.join("train.txt"), "00501D\n01101N\n").unwrap();
    fs::write(root.join("val.txt"), "01200N\n").unwrap();
    fs::write(root.join("test.txt"), "01500D\n").unwrap();
    let info = info_json(&root, &["--decode"]);
    assert_eq!(info["format"], "mfnet");
    assert_eq!(info["frames"], 4);
    assert_eq!(info["splits"]["train"], 2);
    assert_eq!(info["splits"]["val"], 1);
    assert_eq!(info["splits"]["test"], 1);
    assert_eq!(info["labelled"], 4);
    assert_eq!(info["sizes"]["640x480"], 4);
    assert_eq!(info["classes"]["classes"].as_array().unwrap().len(), 9);
    assert_eq!(info["problems"].as_array().unwrap().len(), 0, "{}", info["problems"]);
    let d = rgbt_label::dataset::Dataset::open(&root).unwrap();
    let f = d.load_frame(d.find("00501D").unwrap()).unwrap();
    let mut ids: Vec<u8> = f.labels.pixels().to_vec();
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids, [0, 1, 2, 3, 4, 5, 7], "ids as documented for 00501D");
    let t = f.thermal.unwrap();
    let (lo, hi) = (t.pixels().iter().min().copied().unwrap(), t.pixels().iter().max().copied().unwrap());
    assert_eq!((lo, hi), (6, 247), "thermal comes from the alpha channel");
}

#[test]
fn info_names_a_truncated_png() {
    let (_d, ds) = bad_dataset();
    let victim = first_file(&ds.join("train/rgb"));
    let bytes = fs::read(&victim).unwrap();
    fs::write(&victim, &bytes[..bytes.len() / 2]).unwrap();
    let info = info_json(&ds, &["--decode"]);
    let problems = info["problems"].as_array().unwrap();
    assert_eq!(problems.len(), 1, "{problems:?}");
    assert!(problems[0].as_str().unwrap().contains(&*victim.to_string_lossy()), "{problems:?}");
}

#[test]
fn fifos_and_device_links_in_a_dataset_are_named_not_read() {
    let (_dir, ds) = bad_dataset();
    let names = frame_names(&ds);
    let label = ds.join(format!("train/labels/{}.png", names[0]));
    fs::remove_file(&label).unwrap();
    if !Command::new("mkfifo").arg(&label).status().is_ok_and(|s| s.success()) {
        println!("skipped: mkfifo is not available");
        return;
    }
    let sidecar = ds.join(format!("train/review/{}.json", names[1]));
    fs::create_dir_all(sidecar.parent().unwrap()).unwrap();
    std::os::unix::fs::symlink("/dev/zero", &sidecar).unwrap();
    // Before, `info` blocked forever on the FIFO and `status` read /dev/zero until memory ran out.
    let v = info_json(&ds, &["--decode"]);
    assert!(v["problems"].to_string().contains("not a regular file (a FIFO)"), "{}", v["problems"]);
    let out = run(&["status", ds.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let status: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(status["damaged"].to_string().contains("a device"), "{}", status["damaged"]);
}

#[test]
fn a_png_declaring_ten_billion_pixels_is_a_clear_error() {
    let (_dir, ds) = bad_dataset();
    let label = first_file(&ds.join("train/labels"));
    fs::write(&label, rgbt_label::base::raster::declared_size_png(100_000, 100_000, 0, 8)).unwrap();
    let rgb = first_file(&ds.join("train/rgb"));
    fs::write(&rgb, rgbt_label::base::raster::declared_size_png(100_000, 100_000, 2, 8)).unwrap();
    // Before the fix this allocated 9.8 GB in 17 s; now it reads two headers and stops, so it runs
    // inside a 1 GB address space.
    let out = run_in_one_gigabyte(&["info", ds.to_str().unwrap(), "--json", "--decode"]);
    assert!(out.status.success(), "info failed in 1 GB: {}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let problems = v["problems"].to_string();
    for file in [&label, &rgb] {
        let name = file.file_name().unwrap().to_str().unwrap();
        assert!(problems.contains(name), "{name} not named: {problems}");
    }
    assert!(problems.contains("declares 100000x100000"), "{problems}");
}

#[test]
fn checkpoint_and_onnx_bombs_are_clear_errors_in_bounded_memory() {
    let dir = tempfile::tempdir().unwrap();
    // 290 bytes of memo clones: 2^40 values if followed.
    let mut memo = b"\x80\x02]q\x00".to_vec();
    for _ in 0..40 {
        memo.extend(b"(h\x00h\x00tq\x00");
    }
    memo.push(b'.');
    // Tuples nested 400,000 deep: a stack overflow for a recursive reader.
    let mut deep = b"\x80\x02)".to_vec();
    deep.extend(std::iter::repeat_n(0x85u8, 400_000));
    deep.push(b'.');
    let checkpoints = [
        ("stride0.pth", stride_zero_checkpoint(), "storage"),
        ("memo.pth", zip_checkpoint(&memo), "too many values"),
        ("deep.pth", zip_checkpoint(&deep), "deep"),
    ];
    for (name, bytes, why) in checkpoints {
        let weights = dir.path().join(name);
        fs::write(&weights, bytes).unwrap();
        let out = dir.path().join("out.onnx");
        let run = run_in_one_gigabyte(&[
            "export-onnx",
            "--arch",
            "mfnet",
            "--weights",
            weights.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(1), "{name}: {stderr}");
        assert!(stderr.contains(name) && stderr.contains(why), "{name}: {stderr}");
        assert!(!out.exists(), "{name}: an ONNX file was written");
    }
    // An ONNX graph declaring a 1x3x100000x100000 input (120 GB of floats) and one of 2^31 x 2^31.
    let rgb = dir.path().join("rgb.png");
    rgbt_label::base::raster::save_rgb8(&rgb, &rgbt_label::base::raster::Plane::filled(8, 8, [1, 2, 3])).unwrap();
    for (name, side) in [("huge.onnx", 100_000i64), ("overflow.onnx", 1 << 31)] {
        let mut g = rgbt_label::predict::network::graph::GraphBuilder::default();
        g.node("Identity", &["input"], Vec::new());
        g.rename_last_output("logits");
        let proto = g.finish(("input", &[1, 3, side, side]), ("logits", &[1, 3, side, side]), "bomb");
        let weights = dir.path().join(name);
        fs::write(&weights, prost::Message::encode_to_vec(&proto)).unwrap();
        let out = dir.path().join("pred.png");
        let run = run_in_one_gigabyte(&[
            "infer",
            "--arch",
            "onnx",
            "--weights",
            weights.to_str().unwrap(),
            "--rgb",
            rgb.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(1), "{name}: {stderr}");
        assert!(stderr.contains(name) && stderr.contains("RGBT_LABEL_MAX_PIXELS"), "{name}: {stderr}");
        assert!(!out.exists(), "{name}: a prediction was written");
    }
}

#[test]
fn info_names_wrong_bit_depth_wrong_size_and_unknown_class_ids() {
    let (_d, ds) = bad_dataset();
    // 16-bit where 8-bit thermal belongs.
    let thermal = first_file(&ds.join("train/thermal"));
    rgbt_label::base::raster::save_gray16(&thermal, &rgbt_label::base::raster::Plane::filled(64, 48, 1000)).unwrap();
    // A label of the wrong size.
    let mut labels = walk(&ds.join("train/labels"));
    labels.sort();
    rgbt_label::base::raster::save_gray8(&labels[1], &rgbt_label::base::raster::Plane::filled(32, 48, 0)).unwrap();
    // A label with id 7 in a five-class dataset.
    rgbt_label::base::raster::save_gray8(&labels[2], &rgbt_label::base::raster::Plane::filled(64, 48, 7)).unwrap();
    let info = info_json(&ds, &["--decode"]);
    let problems: Vec<String> =
        info["problems"].as_array().unwrap().iter().map(|p| p.as_str().unwrap().to_owned()).collect();
    let joined = problems.join("\n");
    assert!(joined.contains(&format!("{} is 16-bit grey, expected 8-bit grey", thermal.display())), "{joined}");
    assert!(joined.contains("size mismatch") && joined.contains(&*labels[1].to_string_lossy()), "{joined}");
    assert!(joined.contains("class id 7") && joined.contains(&*labels[2].to_string_lossy()), "{joined}");
}

#[test]
fn info_fails_clearly_on_unopenable_input() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope");
    let out = run(&["info", missing.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(&*missing.to_string_lossy()) && !err.contains("panicked"), "{err}");

    let (_d, ds) = bad_dataset();
    fs::remove_dir_all(ds.join("test/depth")).unwrap();
    fs::write(ds.join("test/depth"), b"file, not folder").unwrap();
    let out = run(&["info", ds.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("test/depth should be a folder"), "{err}");

    let (_d2, ds2) = bad_dataset();
    fs::write(ds2.join("rgbt-label.json"), "{\"classes\": [").unwrap();
    let out = run(&["info", ds2.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("rgbt-label.json") && err.contains("malformed JSON"), "{err}");

    let (_d3, ds3) = bad_dataset();
    let out = run(&["open", ds3.to_str().unwrap(), "--frame", "no_such_frame"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no frame named no_such_frame"));
}

#[test]
fn class_override_file_changes_the_class_set() {
    let (_d, ds) = bad_dataset();
    fs::write(
        ds.join("rgbt-label.json"),
        r#"{"name": "mine", "classes": [{"id": 0, "name": "bg", "color": [0,0,0]}, {"id": 1, "name": "a", "color": [1,2,3]}, {"id": 2, "name": "b", "color": [4,5,6]}, {"id": 3, "name": "c", "color": [7,8,9]}, {"id": 4, "name": "d", "color": [9,9,9]}]}"#,
    )
    .unwrap();
    let info = info_json(&ds, &[]);
    assert_eq!(info["classes"]["name"], "mine");
    assert_eq!(info["classes"]["classes"][1]["name"], "a");
}

#[test]
fn missing_modality_is_listed_as_a_warning() {
    let (_d, ds) = bad_dataset();
    let victim = first_file(&ds.join("train/thermal_raw"));
    fs::remove_file(&victim).unwrap();
    let info = info_json(&ds, &[]);
    assert_eq!(info["frames"], 4, "the frame is still listed");
    let warnings = info["warnings"].as_array().unwrap();
    assert_eq!(warnings.len(), 1);
    assert!(warnings[0].as_str().unwrap().ends_with("missing thermal_raw"), "{warnings:?}");
}

#[test]
fn open_validates_the_dataset_before_any_window() {
    // `open` (in the GUI build and the headless one alike) checks the folder first: a folder that
    // is no dataset fails with the layout error, never a window or a "no GUI" message.
    let dir = tempfile::tempdir().unwrap();
    let out = run(&["open", dir.path().to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("is not a PST900 or MFNet dataset"), "{err}");
    assert!(out.stdout.is_empty(), "{}", String::from_utf8_lossy(&out.stdout));
}

#[test]
fn only_the_commands_that_record_a_user_take_user() {
    for (command, takes) in [("workflow", true), ("open", true), ("info", false), ("eval", false), ("learn", false)] {
        let help = String::from_utf8_lossy(&run(&[command, "--help"]).stdout).into_owned();
        assert_eq!(help.contains("--user"), takes, "{command} --help: {help}");
    }
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds");
    synth(&ds, 1, 32, 32, 2);
    fails_naming(&run(&["info", ds.to_str().unwrap(), "--user", "ann"]), "--user");
}

#[test]
fn an_error_names_each_cause_once() {
    let dir = tempfile::tempdir().unwrap();
    let out = run(&["info", dir.path().join("missing").to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.starts_with("error: "), "{err}");
    let lines: Vec<&str> = err.lines().collect();
    for (i, line) in lines.iter().enumerate() {
        let cause = line.trim_start().trim_start_matches("caused by: ");
        assert!(!lines[..i].iter().any(|l| l.contains(cause)), "line {i} repeats what an earlier line says: {err}");
    }
}
