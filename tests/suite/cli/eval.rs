//! CLI end to end: `eval` and `stats`: the published conventions on real predictions, bad files, stored sets,
//! MFNet's classes.

use super::*;

#[test]
fn eval_reproduces_the_published_convention_values_on_real_predictions() {
    let Some(real) = realdata() else { return };
    let rgb = real.join("pst900/pred_pstnet_rgb");
    let rgbt = real.join("pst900/pred_pstnet_rgbt");
    // Worked example C of the evaluation reference: RGB-T as rows, RGB as columns, 288 frames.
    let out =
        run(&["eval", "--pred", rgb.to_str().unwrap(), "--gt", rgbt.to_str().unwrap(), "--pair-by", "order", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["frames"], 288);
    assert_eq!(v["confusion"][0][0], 64727386);
    assert_eq!(v["confusion"][3][4], 1093);
    let iou: Vec<f64> = v["per_class_iou"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    for (got, want) in iou.iter().zip([0.9981, 0.9095, 0.9531, 0.8428, 0.8585]) {
        assert!((got - want).abs() < 5e-5, "{iou:?}");
    }
    assert!((v["miou"].as_f64().unwrap() - 0.9124).abs() < 5e-5);
    let text =
        run(&["eval", "--pred", rgb.to_str().unwrap(), "--gt", rgbt.to_str().unwrap(), "--pair-by", "order"]).stdout;
    let text = String::from_utf8(text).unwrap();
    assert!(text.contains("IoU     0.9981 0.9095 0.9531 0.8428 0.8585  0.9124"), "{text}");
    assert!(text.contains("recall  0.9989 0.9753") && text.contains("convention pst900"), "{text}");
    let out = run(&[
        "eval",
        "--pred",
        rgb.to_str().unwrap(),
        "--gt",
        rgbt.to_str().unwrap(),
        "--convention",
        "mfnet",
        "--classes",
        "5",
        "--json",
    ]);
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!((v["miou"].as_f64().unwrap() - 0.7915).abs() < 5e-5);

    // Worked example D: the real label of test frame 140 (1280x720) against PSTNet RGB-T at 640x360.
    let dir = tempfile::tempdir().unwrap();
    let (p, g) = (dir.path().join("pred"), dir.path().join("gt"));
    fs::create_dir_all(&p).unwrap();
    fs::create_dir_all(&g).unwrap();
    fs::copy(rgbt.join("inference_000140.png"), p.join("f140.png")).unwrap();
    fs::copy(real.join("pst900/test140_label_index.png"), g.join("f140.png")).unwrap();
    let out = run(&["eval", "--pred", p.to_str().unwrap(), "--gt", g.to_str().unwrap(), "--json"]);
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let iou: Vec<f64> = v["per_class_iou"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    for (got, want) in iou.iter().zip([0.9923, 0.7017, 0.8153, 0.7907, 0.0]) {
        assert!((got - want).abs() < 5e-5, "{iou:?}");
    }
    assert!((v["miou"].as_f64().unwrap() - 0.6600).abs() < 5e-5);
    assert!(v["resolution"].as_str().unwrap().contains("640x360"));
}

#[test]
fn eval_names_bad_files_and_skip_bad_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let (p, g) = (dir.path().join("pred"), dir.path().join("gt"));
    fs::create_dir_all(&p).unwrap();
    fs::create_dir_all(&g).unwrap();
    let plane = |v: u8| rgbt_label::base::raster::Plane::filled(8, 4, v);
    for (name, pred, gt) in [("a", 1, 1), ("b", 2, 1), ("c", 9, 0)] {
        rgbt_label::base::raster::save_gray8(&p.join(format!("{name}.png")), &plane(pred)).unwrap();
        rgbt_label::base::raster::save_gray8(&g.join(format!("{name}.png")), &plane(gt)).unwrap();
    }
    let out = run(&["eval", "--pred", p.to_str().unwrap(), "--gt", g.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("c.png") && err.contains("prediction id 9"), "{err}");
    // A class count of a billion used to ask for 8e18 bytes of confusion matrix; ids are 8-bit.
    let out = run(&["eval", "--pred", p.to_str().unwrap(), "--gt", g.to_str().unwrap(), "--classes", "1000000000"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--classes") && err.contains("1..=256"), "{err}");
    let out = run(&[
        "eval",
        "--pred",
        p.to_str().unwrap(),
        "--gt",
        g.to_str().unwrap(),
        "--skip-bad",
        "--json",
        "--per-frame",
    ]);
    assert!(out.status.success());
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["frames"], 2);
    assert_eq!(v["skipped"].as_array().unwrap().len(), 1);
    assert_eq!(v["per_frame"][0]["miou"], 1.0);
    assert_eq!(v["per_frame"][1]["miou"], 0.0);
    // Name pairing refuses predictions without labels.
    fs::remove_file(g.join("a.png")).unwrap();
    let out = run(&["eval", "--pred", p.to_str().unwrap(), "--gt", g.to_str().unwrap(), "--skip-bad"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("no label of the same name"));
    // Every frame skipped: nothing was evaluated, and the exit status says so (JSON still printed).
    let (p2, g2) = (dir.path().join("pred2"), dir.path().join("gt2"));
    fs::create_dir_all(&p2).unwrap();
    fs::create_dir_all(&g2).unwrap();
    rgbt_label::base::raster::save_gray8(&p2.join("c.png"), &plane(9)).unwrap();
    rgbt_label::base::raster::save_gray8(&g2.join("c.png"), &plane(0)).unwrap();
    for json in [false, true] {
        let mut args = vec!["eval", "--pred", p2.to_str().unwrap(), "--gt", g2.to_str().unwrap(), "--skip-bad"];
        if json {
            args.push("--json");
        }
        let out = run(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains("nothing was evaluated: 0 frames (1 skipped"), "{err}");
        if json {
            let v: Value = serde_json::from_slice(&out.stdout).unwrap();
            assert_eq!(v["frames"], 0);
        }
    }
}

#[test]
fn stats_prints_table_one_and_class_weights() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds");
    synth(&ds, 8, 160, 90, 12);
    let out = run(&["stats", ds.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in ["pixel_share", "instance_share", "class_weights"] {
        for group in ["train", "test", "all"] {
            assert_eq!(v[key][group].as_array().unwrap().len(), 5, "{key} {group}");
        }
    }
    let share: f64 = v["pixel_share"]["all"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).sum();
    assert!((share - 100.0).abs() < 1e-9);
    let bg = v["pixel_share"]["all"][0].as_f64().unwrap();
    assert!(bg > 90.0, "background dominates: {bg}");
    let w0 = v["class_weights"]["all"][0].as_f64().unwrap();
    assert!((w0 - 1.0 / (1.02 + bg / 100.0).ln()).abs() < 1e-9);
    let ini = String::from_utf8(run(&["stats", ds.to_str().unwrap(), "--format", "ini"]).stdout).unwrap();
    assert!(
        ini.starts_with("[ClassWeights]\nbackground = ")
            && ini.contains("rescue_randy = ")
            && ini.contains("num_images = 8"),
        "{ini}"
    );
}

#[test]
fn eval_of_a_stored_prediction_set_and_shape_mismatch() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds");
    synth(&ds, 4, 64, 48, 13);
    // A perfect set stored at half resolution, as PSTNet predicts at 640x360 for 1280x720 labels.
    let d = rgbt_label::dataset::Dataset::open(&ds).unwrap();
    for f in d.frames() {
        let labels = rgbt_label::base::raster::read_gray8(&f.label_path()).unwrap();
        let small = rgbt_label::eval::metrics::resize_nearest(&labels, 32, 24);
        let out = f.label_path().parent().unwrap().parent().unwrap().join("predictions/half");
        fs::create_dir_all(&out).unwrap();
        rgbt_label::base::raster::save_gray8(&out.join(format!("{}.png", f.name)), &small).unwrap();
    }
    let out = run(&["eval", ds.to_str().unwrap(), "--pred-set", "half", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["frames"], 4);
    assert!((v["pixel_accuracy"].as_f64().unwrap() - 1.0).abs() < 1e-12, "downscaled labels equal the prediction");
    assert!(v["resolution"].as_str().unwrap().contains("32x24"));
    // A prediction of another shape is refused with both names.
    let victim = d.frames()[0]
        .label_path()
        .parent()
        .unwrap()
        .parent()
        .unwrap()
        .join(format!("predictions/half/{}.png", d.frames()[0].name));
    rgbt_label::base::raster::save_gray8(&victim, &rgbt_label::base::raster::Plane::filled(30, 30, 0)).unwrap();
    let out = run(&["eval", ds.to_str().unwrap(), "--pred-set", "half"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("different shapes") && err.contains(&d.frames()[0].name), "{err}");
    assert!(!run(&["eval", ds.to_str().unwrap(), "--pred-set", "nope"]).status.success());
}

#[test]
fn eval_of_an_mfnet_dataset_defaults_to_its_nine_classes_and_its_convention_and_names_them() {
    use rgbt_label::base::raster;
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("mfnet");
    mfnet_like_dataset(&ds, 3);
    let d = rgbt_label::dataset::Dataset::open(&ds).unwrap();
    assert_eq!(d.classes().name, "mfnet");
    for f in d.frames() {
        // The prediction: the label with one column band moved to the next class.
        let mut labels = raster::read_gray8(&f.label_path()).unwrap();
        for (i, v) in labels.pixels_mut().iter_mut().enumerate() {
            if i % 40 < 5 {
                *v = (*v + 1) % 9;
            }
        }
        let (p, _) = f.prediction_paths("net");
        fs::create_dir_all(p.parent().unwrap()).unwrap();
        raster::save_labels(&p, &labels).unwrap();
    }
    let out = run(&["eval", ds.to_str().unwrap(), "--pred-set", "net"]);
    ok(&out);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("convention mfnet"), "{text}");
    assert!(text.contains("unlabe") && text.contains("person") && text.contains("  bump"), "class names: {text}");
    assert!(text.contains("pixels labelled or predicted 0 are left out of every denominator"), "{text}");
    let v: Value =
        serde_json::from_slice(&run(&["eval", ds.to_str().unwrap(), "--pred-set", "net", "--json"]).stdout).unwrap();
    assert_eq!(v["per_class_iou"].as_array().unwrap().len(), 9);
    assert_eq!(v["per_class_iou"][0], 0.0, "mfnet forces IoU[0] to 0");
    assert!(v["precision"][0].is_null() && v["recall"][0].is_null(), "class 0 has no precision or recall");
    assert!((1..9).any(|c| v["precision"][c].as_f64().unwrap() < 1.0), "{}", v["precision"]);
    // Asked for explicitly, another convention still applies.
    let v: Value = serde_json::from_slice(
        &run(&["eval", ds.to_str().unwrap(), "--pred-set", "net", "--json", "--convention", "rtfnet"]).stdout,
    )
    .unwrap();
    assert_eq!(v["convention"], "rtfnet");
    assert!(v["precision"][0].as_f64().is_some());
}
