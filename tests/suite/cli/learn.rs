//! CLI end to end: `learn`, `prelabel`, `infer` and `export-onnx`: the pixel forest, MFNet and PSTNet.

use super::*;

#[test]
fn learn_on_five_labelled_frames_prelabel_the_rest_resume_shard_and_infer() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds");
    synth(&ds, 20, 320, 180, 3);
    let names = frame_names(&ds);
    let (train, rest) = names.split_at(5);
    let model = dir.path().join("five.rgbtrf");
    let s = ds.to_str().unwrap();
    let m = model.to_str().unwrap();
    let msg = ok(&run(&["learn", s, "--scribbles", "labels", "--frames", &train.join(","), "--out", m]));
    assert!(msg.contains("from 5 frames"), "{msg}");
    let rest_list = rest.join(",");
    let msg = ok(&run(&["prelabel", s, "--arch", "forest", "--weights", m, "--frames", &rest_list]));
    assert!(msg.contains("15 frames predicted, 0 already done"), "{msg}");
    let d = rgbt_label::dataset::Dataset::open(&ds).unwrap();
    for f in d.frames() {
        let (pred, conf) = f.prediction_paths("five");
        assert_eq!(pred.exists(), rest.contains(&f.name), "{}", f.name);
        assert_eq!(conf.exists(), rest.contains(&f.name));
    }
    // Resuming skips finished frames.
    let msg = ok(&run(&["prelabel", s, "--arch", "forest", "--weights", m, "--frames", &rest_list]));
    assert!(msg.contains("0 frames predicted, 15 already done"), "{msg}");
    // A shard takes every N-th frame.
    let msg = ok(&run(&[
        "prelabel",
        s,
        "--arch",
        "forest",
        "--weights",
        m,
        "--frames",
        &rest_list,
        "--shard",
        "0/2",
        "--name",
        "half",
    ]));
    assert!(msg.contains("8 frames predicted"), "{msg}");
    // The stored predictions evaluate like any other set; far better than chance on unseen frames.
    let out = run(&["eval", s, "--pred-set", "five", "--convention", "rtfnet", "--classes", "5", "--json"]);
    ok(&out);
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let miou = v["miou_ignoring_nan"].as_f64().unwrap();
    println!("generated frames: trained on 5, mIoU on 15 unseen = {miou:.4}");
    assert!(miou > 0.4, "{miou}");
    // infer on one frame's files gives the stored prediction exactly.
    let f = d.frames().iter().find(|f| f.name == rest[0]).unwrap();
    let out_png = dir.path().join("one.png");
    ok(&run(&[
        "infer",
        "--arch",
        "forest",
        "--weights",
        m,
        "--rgb",
        f.rgb().as_ref().unwrap().to_str().unwrap(),
        "--thermal",
        f.thermal().as_ref().unwrap().to_str().unwrap(),
        "--out",
        out_png.to_str().unwrap(),
    ]));
    let stored = f.prediction_paths("five").0;
    assert_eq!(
        rgbt_label::base::raster::read_labels(&out_png, 4).unwrap(),
        rgbt_label::base::raster::read_labels(&stored, 4).unwrap()
    );
}

#[test]
fn learn_from_protocol_scribbles_on_the_real_pst900_frame() {
    let Some(real) = realdata() else { return };
    let dir = tempfile::tempdir().unwrap();
    let split = dir.path().join("pst/test");
    for (folder, file) in
        [("rgb", "test140_rgb.png"), ("thermal", "test140_thermal8_filled.png"), ("labels", "test140_label_index.png")]
    {
        fs::create_dir_all(split.join(folder)).unwrap();
        fs::copy(real.join("pst900").join(file), split.join(folder).join("f140.png")).unwrap();
    }
    let ds = dir.path().join("pst");
    let model = dir.path().join("m.rgbtrf");
    let (s, m) = (ds.to_str().unwrap(), model.to_str().unwrap());
    ok(&run(&["learn", s, "--scribbles", "protocol:1", "--out", m]));
    ok(&run(&["prelabel", s, "--arch", "forest", "--weights", m, "--name", "forest"]));
    let out = run(&["eval", s, "--pred-set", "forest", "--convention", "rtfnet", "--classes", "5", "--json"]);
    ok(&out);
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let miou = v["miou_ignoring_nan"].as_f64().unwrap();
    assert!(miou >= 0.70, "mIoU {miou} from 2 % protocol scribbles");
}

#[test]
fn learn_prelabel_and_infer_fail_clearly_on_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds");
    synth(&ds, 3, 96, 64, 2);
    let s = ds.to_str().unwrap();
    let names = frame_names(&ds);
    // A scribble folder with a wrong-size image and one with an id outside the class set.
    let scribbles = dir.path().join("scribbles");
    fs::create_dir_all(&scribbles).unwrap();
    let small = rgbt_label::base::raster::Labels::filled(10, 10, 255);
    rgbt_label::base::raster::save_labels(&scribbles.join(format!("{}.png", names[0])), &small).unwrap();
    let model = dir.path().join("m.rgbtrf");
    let m = model.to_str().unwrap();
    fails_naming(&run(&["learn", s, "--scribbles", scribbles.to_str().unwrap(), "--out", m]), "10x10");
    let mut one_class = rgbt_label::base::raster::Labels::filled(96, 64, 255);
    one_class.pixels_mut()[10] = 1;
    rgbt_label::base::raster::save_labels(&scribbles.join(format!("{}.png", names[0])), &one_class).unwrap();
    fails_naming(&run(&["learn", s, "--scribbles", scribbles.to_str().unwrap(), "--out", m]), "two classes");
    one_class.pixels_mut()[11] = 9;
    rgbt_label::base::raster::save_labels(&scribbles.join(format!("{}.png", names[0])), &one_class).unwrap();
    fails_naming(&run(&["learn", s, "--scribbles", scribbles.to_str().unwrap(), "--out", m]), "holds 9");
    fails_naming(&run(&["learn", s, "--scribbles", "nowhere", "--out", m]), "nowhere");
    assert!(!model.exists(), "no model file after failures");
    // A damaged model file.
    ok(&run(&["learn", s, "--scribbles", "labels", "--out", m]));
    let bytes = fs::read(&model).unwrap();
    let broken = dir.path().join("broken.rgbtrf");
    fs::write(&broken, &bytes[..bytes.len() / 3]).unwrap();
    fails_naming(&run(&["prelabel", s, "--arch", "forest", "--weights", broken.to_str().unwrap()]), "broken.rgbtrf");
    fs::write(&broken, b"PK\x03\x04 not a forest").unwrap();
    fails_naming(&run(&["prelabel", s, "--arch", "forest", "--weights", broken.to_str().unwrap()]), "not a model file");
    // RGB + thermal model given only RGB.
    let d = rgbt_label::dataset::Dataset::open(&ds).unwrap();
    let rgb = d.frames()[0].rgb().unwrap();
    let out_png = dir.path().join("p.png");
    fails_naming(
        &run(&[
            "infer",
            "--arch",
            "forest",
            "--weights",
            m,
            "--rgb",
            rgb.to_str().unwrap(),
            "--out",
            out_png.to_str().unwrap(),
        ]),
        "thermal",
    );
    fails_naming(&run(&["prelabel", s, "--arch", "forest", "--weights", m, "--shard", "3/2"]), "I < N");
    fails_naming(&run(&["prelabel", s, "--arch", "forest", "--weights", m, "--split", "nope"]), "no split nope");
}

#[test]
fn mfnet_prelabel_infer_and_export_onnx_on_the_real_frames() {
    let Some(real) = realdata() else { return };
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("mf");
    let names = common::mfnet_dataset(&real.join("mfnet"), &ds, true);
    let weights = real.join("mfnet/licence_unclear/MFNet_final_legacy.pth");
    let (s, w) = (ds.to_str().unwrap(), weights.to_str().unwrap());
    let msg = ok(&run(&["prelabel", s, "--arch", "mfnet", "--weights", w, "--name", "mfnet"]));
    assert!(msg.contains("4 frames predicted"), "{msg}");
    let out = run(&["eval", s, "--pred-set", "mfnet", "--convention", "rtfnet", "--classes", "9", "--json"]);
    ok(&out);
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["pixel_accuracy"].as_f64().unwrap() > 0.9, "{}", v["pixel_accuracy"]);
    // infer: prediction equals the PyTorch argmax fixture; logits as .npy with the right header.
    let pred = dir.path().join("p.png");
    let npy = dir.path().join("l.npy");
    let image = ds.join("images").join(format!("{}.png", names[0]));
    ok(&run(&[
        "infer",
        "--arch",
        "mfnet",
        "--weights",
        w,
        "--rgbt",
        image.to_str().unwrap(),
        "--out",
        pred.to_str().unwrap(),
        "--logits",
        npy.to_str().unwrap(),
    ]));
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("tests/fixtures/mfnet_argmax_{}.png", names[0]));
    assert_eq!(
        rgbt_label::base::raster::read_labels(&pred, 8).unwrap(),
        rgbt_label::base::raster::read_labels(&fixture, 8).unwrap()
    );
    let (header, values) = common::read_npy(&npy);
    assert!(header.contains("'descr': '<f4'") && header.contains("'shape': (9, 480, 640)"), "{header}");
    assert_eq!(values.len(), 9 * 480 * 640);
    // export-onnx writes a graph tract can load again.
    let onnx = dir.path().join("mfnet.onnx");
    let msg = ok(&run(&["export-onnx", "--arch", "mfnet", "--weights", w, "--out", onnx.to_str().unwrap()]));
    assert!(msg.contains("9 classes") && msg.contains("1x4x480x640"), "{msg}");
    use tract_onnx::prelude::*;
    let model = tract_onnx::onnx().model_for_path(&onnx).unwrap().into_optimized().unwrap();
    let dims: Vec<usize> = model.output_fact(0).unwrap().shape.as_concrete().unwrap().to_vec();
    assert_eq!(dims, vec![1, 9, 480, 640]);
    // Bad input: wrong architecture for the file, RGB without thermal, forest given --logits.
    let forest = dir.path().join("f.rgbtrf");
    fails_naming(&run(&["prelabel", s, "--arch", "forest", "--weights", w]), "MFNet_final_legacy.pth");
    fails_naming(
        &run(&[
            "infer",
            "--arch",
            "mfnet",
            "--weights",
            forest.to_str().unwrap(),
            "--rgbt",
            image.to_str().unwrap(),
            "--out",
            pred.to_str().unwrap(),
        ]),
        "does not exist",
    );
    let rgb_only = dir.path().join("rgb.png");
    let (rgb, _) = rgbt_label::base::raster::read_rgbt(&image).unwrap();
    rgbt_label::base::raster::save_rgb8(&rgb_only, &rgb).unwrap();
    fails_naming(
        &run(&[
            "infer",
            "--arch",
            "mfnet",
            "--weights",
            w,
            "--rgb",
            rgb_only.to_str().unwrap(),
            "--out",
            pred.to_str().unwrap(),
        ]),
        "thermal",
    );
}

#[test]
fn pstnet_infer_export_onnx_and_prelabel_from_a_dataparallel_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    // The deterministic fusion weights with the `module.` / `rgb_net.module.` names of the published file.
    let weights = dir.path().join("pstnet_thermal.safetensors");
    common::write_safetensors(&weights, &common::pstnet_state_dict("pstnet_fusion"));
    let (rgb, thermal) = common::write_formula_pngs(dir.path(), 360, 640);
    let (w, r, t) = (weights.to_str().unwrap(), rgb.to_str().unwrap(), thermal.to_str().unwrap());
    let pred = dir.path().join("pred.png");
    let npy = dir.path().join("logits.npy");
    let p = pred.to_str().unwrap();
    let args = ["infer", "--arch", "pstnet", "--weights", w, "--rgb", r, "--thermal", t, "--out", p];
    let msg = ok(&run(&[&args[..], &["--logits", npy.to_str().unwrap(), "--backend", "tract"]].concat()));
    assert!(msg.contains("backend tract") && msg.contains("input 4x360x640"), "{msg}");
    // Same logits as PyTorch at the fixture's positions, same argmax map.
    let (header, logits) = common::read_npy(&npy);
    assert!(header.contains("'shape': (5, 360, 640)"), "{header}");
    let expected = common::fixture_json("pstnet_parity.json");
    let expected = &expected["pstnet_fusion"];
    let worst = common::max_logit_difference(&logits, (360, 640), expected);
    assert!(worst <= 1e-3, "logits differ from PyTorch by {worst}");
    let reference =
        rgbt_label::base::raster::read_labels(&common::fixtures().join("pstnet_fusion_argmax.png"), 255).unwrap();
    let ours = rgbt_label::base::raster::read_labels(&pred, 255).unwrap();
    let agree = ours.pixels().iter().zip(reference.pixels()).filter(|(a, b)| a == b).count();
    assert!(agree as f64 / reference.pixels().len() as f64 >= 0.9999, "{agree} pixels agree");

    // export-onnx, then --arch onnx runs the exported graph (channels and classes read from it).
    let onnx = dir.path().join("pstnet.onnx");
    let msg = ok(&run(&["export-onnx", "--arch", "pstnet", "--weights", w, "--out", onnx.to_str().unwrap()]));
    assert!(msg.contains("5 classes") && msg.contains("1x4x360x640"), "{msg}");
    let pred2 = dir.path().join("pred2.png");
    let args2 = ["infer", "--arch", "onnx", "--weights", onnx.to_str().unwrap(), "--rgb", r, "--thermal", t];
    let msg = ok(&run(&[&args2[..], &["--out", pred2.to_str().unwrap(), "--backend", "tract"]].concat()));
    assert!(msg.contains("onnx loaded") && msg.contains("5 classes"), "{msg}");
    assert_eq!(rgbt_label::base::raster::read_labels(&pred2, 255).unwrap(), ours);

    // Wrong architecture for the file, an RGB-only network given thermal, a missing native library,
    // a corrupt ONNX file: clear errors, no panic.
    fails_naming(&run(&["infer", "--arch", "pstnet-rgb", "--weights", w, "--rgb", r, "--out", p]), "--arch pstnet");
    let rgb_weights = dir.path().join("pstnet_rgb.safetensors");
    common::write_safetensors(&rgb_weights, &common::pstnet_state_dict("pstnet_rgb"));
    let rw = rgb_weights.to_str().unwrap();
    fails_naming(
        &run(&["infer", "--arch", "pstnet-rgb", "--weights", rw, "--rgb", r, "--thermal", t, "--out", p]),
        "RGB-only",
    );
    fails_naming(
        &run(&[&args[..], &["--backend", "ort", "--ort-library", "/nonexistent/libonnxruntime.so"]].concat()),
        "/nonexistent/libonnxruntime.so",
    );
    let broken = dir.path().join("broken.onnx");
    fs::write(&broken, b"not a protobuf at all").unwrap();
    fails_naming(
        &run(&["infer", "--arch", "onnx", "--weights", broken.to_str().unwrap(), "--rgb", r, "--out", p]),
        "broken.onnx",
    );

    // prelabel with the RGB stream on a generated 1280x720 dataset: resized to 640x360 and back.
    let ds = dir.path().join("ds");
    synth(&ds, 2, 1280, 720, 3);
    let s = ds.to_str().unwrap();
    let msg =
        ok(&run(&["prelabel", s, "--arch", "pstnet-rgb", "--weights", rw, "--backend", "tract", "--name", "rgb"]));
    assert!(msg.contains("2 frames predicted"), "{msg}");
    let d = rgbt_label::dataset::Dataset::open(&ds).unwrap();
    for f in d.frames() {
        let (labels, confidence) = f.prediction_paths("rgb");
        assert_eq!(rgbt_label::base::raster::read_labels(&labels, 255).unwrap().size(), (1280, 720));
        assert!(confidence.exists(), "{}", confidence.display());
    }
}
