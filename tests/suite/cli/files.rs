//! CLI end to end: Camera files and folders: `thermal-info`, `thermal-export`, a camera folder opened and
//! imported, `segment`.

use super::*;

#[test]
fn thermal_info_and_export_read_a_flir_jpeg_and_a_seq() {
    let Some(root) = realdata() else { return };
    let dir = root.join("thermal16");
    let ax8 = dir.join("fie_flir_ax8.jpg");
    let out = run(&["thermal-info", ax8.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let info: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(info["format"], "flir_jpeg");
    assert_eq!(info["frames"], 1);
    assert_eq!((info["raw"]["width"].as_u64(), info["raw"]["height"].as_u64()), (Some(80), Some(60)));
    assert_eq!((info["raw"]["min"].as_u64(), info["raw"]["max"].as_u64()), (Some(16711), Some(16876)));
    assert_eq!(info["camera"]["model"], "FLIR AX8");
    assert!((info["camera"]["planck_r1"].as_f64().unwrap() - 16951.796875).abs() < 1e-3);
    assert_eq!(info["embedded"]["width"], 640);
    let seq = dir.join("thermimage_SampleSEQ.seq");
    let out = run(&["thermal-info", seq.to_str().unwrap(), "--frame", "1", "--json"]);
    let info: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((info["frames"].as_u64(), info["raw"]["max"].as_u64()), (Some(2), Some(20640)));
    let out = run(&["thermal-info", seq.to_str().unwrap(), "--frame", "2"]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("there is no frame 2"));
    // Export: raw PNG, °C .npy, visible PNG.
    let tmp = tempfile::tempdir().unwrap();
    let (raw, celsius, visible) = (tmp.path().join("raw.png"), tmp.path().join("c.npy"), tmp.path().join("v.png"));
    let out = run(&[
        "thermal-export",
        ax8.to_str().unwrap(),
        "--raw",
        raw.to_str().unwrap(),
        "--celsius",
        celsius.to_str().unwrap(),
        "--visible",
        visible.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let counts = rgbt_label::base::raster::read_gray16(&raw).unwrap();
    assert_eq!(counts.get(40, 30), Some(16868));
    let bytes = std::fs::read(&celsius).unwrap();
    let header = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    assert!(std::str::from_utf8(&bytes[10..10 + header]).unwrap().contains("'shape': (60, 80)"));
    let at = 10 + header + (30 * 80 + 40) * 4;
    let c = f32::from_le_bytes(bytes[at..at + 4].try_into().unwrap());
    assert!((c - 25.4157).abs() < 0.01, "{c}");
    assert_eq!(rgbt_label::base::raster::read_rgb8(&visible).unwrap().size(), (640, 480));
    // With an emissivity override the same pixel reads warmer.
    let out =
        run(&["thermal-export", ax8.to_str().unwrap(), "--celsius", celsius.to_str().unwrap(), "--emissivity", "0.8"]);
    assert!(out.status.success());
    let bytes = std::fs::read(&celsius).unwrap();
    assert!(f32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) > c + 0.5);
    // A TIFF has no constants: no °C, and nothing is written.
    let tiff = dir.join("flirpy_duopror_radiometric_u16.tiff");
    let none = tmp.path().join("none.npy");
    let out = run(&["thermal-export", tiff.to_str().unwrap(), "--celsius", none.to_str().unwrap()]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("no camera constants"));
    assert!(!none.exists());
}

#[test]
fn a_generated_camera_folder_opens_is_adjusted_and_imports_as_pst900() {
    let dir = tempfile::tempdir().unwrap();
    let cams = dir.path().join("flir");
    rgbt_label::thermal::synth::write_camera_folder(&cams, 3).unwrap();
    std::fs::write(cams.join("notes.jpg"), b"not a picture").unwrap();
    let info = info_json(&cams, &[]);
    assert_eq!(info["format"], "camera");
    assert_eq!(info["frames"], 3);
    assert!(info["warnings"].to_string().contains("notes.jpg"), "{info}");
    // Settings: shift the model's mapping and override the emissivity; printed back as JSON.
    let out = run(&["camera-settings", cams.to_str().unwrap(), "--shift", "3,-2", "--emissivity", "0.9", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let settings: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(settings["object"]["emissivity"], 0.9);
    let mapping = &settings["mappings"]["rgbt-label synthetic AX8"];
    assert_eq!(mapping["source"], "tags, adjusted");
    // The tags put the thermal over the middle 1/1.25 of 640 px: 160 px over 512, so 0.3125
    // thermal px per visible px; moving 3 px right subtracts 3 * 0.3125 from the offset.
    let h = mapping["visible_to_thermal"].as_array().unwrap();
    assert!((h[0].as_f64().unwrap() - 0.3125).abs() < 1e-9);
    assert!((h[2].as_f64().unwrap() - (80.0 - 320.0 * 0.3125 - 3.0 * 0.3125)).abs() < 1e-9, "{h:?}");
    let bad = run(&["camera-settings", cams.to_str().unwrap(), "--emissivity", "0"]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("emissivity"), "{}", String::from_utf8_lossy(&bad.stderr));
    // Import: a PST900 dataset with °C; the second run resumes.
    let pst = dir.path().join("pst");
    let out = run(&["import-thermal", cams.to_str().unwrap(), pst.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((report["written"].as_u64(), report["skipped"].as_u64()), (Some(3), Some(0)));
    let again: Value = serde_json::from_slice(
        &run(&["import-thermal", cams.to_str().unwrap(), pst.to_str().unwrap(), "--json"]).stdout,
    )
    .unwrap();
    assert_eq!((again["written"].as_u64(), again["skipped"].as_u64()), (Some(0), Some(3)));
    let info = info_json(&pst, &["--decode"]);
    assert_eq!(info["format"], "pst900");
    assert_eq!(info["frames"], 3);
    assert!(info["problems"].as_array().unwrap().is_empty(), "{info}");
    // The warm disc is 34 °C with the file's emissivity; 0.9 reads it warmer (it is above the room).
    let ck = rgbt_label::base::raster::read_gray16(&pst.join("train/thermal_celsius/frame_0000.png")).unwrap();
    let hottest = ck.pixels().iter().copied().max().unwrap() as f64 / 100.0 - 273.15;
    assert!(hottest > 34.0 && hottest < 36.0, "{hottest}");
    assert_eq!(ck.size(), (640, 480));
    assert_eq!(ck.get(0, 0), Some(0), "outside the thermal field of view: a hole");
    // Export of the camera folder's (unlabelled) frames: the same PST900 files.
    let exported = dir.path().join("exported");
    let out = run(&["export", cams.to_str().unwrap(), exported.to_str().unwrap(), "--only", "unlabeled"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let info = info_json(&exported, &["--decode"]);
    assert_eq!((info["format"].as_str(), info["frames"].as_u64()), (Some("pst900"), Some(3)), "{info}");
    assert!(exported.join("flir/thermal_celsius/frame_0002.png").is_file());
    // Not a camera folder: a clear error.
    let other = run(&["import-thermal", pst.to_str().unwrap(), dir.path().join("x").to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&other.stderr).contains("not a folder of thermal camera files"));
}

#[test]
fn segment_writes_the_reference_mask_logits_and_low_res_and_refines_from_them() {
    let Some(dir) = common::realdata("pst900") else { return };
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sam");
    let reference: Value = serde_json::from_slice(&fs::read(fixtures.join("sam_parity.json")).unwrap()).unwrap();
    let blob: Vec<f32> = fs::read(fixtures.join("sam_parity.f32"))
        .unwrap()
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    let tmp = tempfile::tempdir().unwrap();
    let (mask, logits, low) = (tmp.path().join("m.png"), tmp.path().join("l.npy"), tmp.path().join("low.npy"));
    let (enc, dec) = (fixtures.join("sam_encoder.onnx"), fixtures.join("sam_decoder.onnx"));
    let rgb = dir.join("test140_rgb.png");
    let thermal = dir.join("test140_thermal8_holes.png");
    let mut args: Vec<String> = ["segment", "--encoder", enc.to_str().unwrap(), "--decoder", dec.to_str().unwrap()]
        .iter()
        .map(|s| s.to_string())
        .collect();
    args.extend(
        ["--rgb", rgb.to_str().unwrap(), "--thermal", thermal.to_str().unwrap(), "--on", "thermal"].map(String::from),
    );
    args.extend(
        ["--point", "383,189", "--out", mask.to_str().unwrap(), "--logits", logits.to_str().unwrap()].map(String::from),
    );
    args.extend(["--low-res", low.to_str().unwrap(), "--backend", "tract"].map(String::from));
    let out = run(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let entry = &reference["models"]["sam"]["thermal"]["prompts"]["click_backpack"];
    assert!(stdout.contains(&format!("predicted IoU {:.3}", entry["score"].as_f64().unwrap())), "{stdout}");
    // The logits file is float32 720 x 1280 and agrees with the reference predictor.
    let (header, values) = common::read_npy(&logits);
    assert!(header.contains("'shape': (720, 1280)"), "{header}");
    let sample = &entry["logits_every_16th"];
    let offset = sample["offset"].as_u64().unwrap() as usize;
    let expected = &blob[offset..offset + sample["len"].as_u64().unwrap() as usize];
    let got: Vec<f32> = (3..720)
        .step_by(16)
        .flat_map(|y| (5..1280).step_by(16).map(move |x| (y, x)))
        .map(|(y, x)| values[y * 1280 + x])
        .collect();
    let worst = got.iter().zip(expected).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
    assert!(worst < 1e-3, "logits differ by {worst}");
    // The mask PNG is logits > 0.
    let png = rgbt_label::base::raster::read_gray8(&mask).unwrap();
    assert!(png.pixels().iter().zip(&values).all(|(&m, &l)| (m == 255) == (l > 0.0) && (m == 0 || m == 255)));
    // The low-res logits refine the next prompt, as the GUI does.
    let refined = tmp.path().join("r.png");
    let mut again = args.clone();
    let at = again.iter().position(|a| a == "--out").unwrap();
    again[at + 1] = refined.to_str().unwrap().into();
    again.extend(["--point", "400,240", "--mask-input", low.to_str().unwrap()].map(String::from));
    let out = run(&again.iter().map(String::as_str).collect::<Vec<_>>());
    let entry = &reference["models"]["sam"]["thermal"]["prompts"]["refine_backpack"];
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains(&format!("predicted IoU {:.3}", entry["score"].as_f64().unwrap())), "{stdout}");

    // Errors name what is missing.
    let out = run(&[
        "segment",
        "--decoder",
        dec.to_str().unwrap(),
        "--rgb",
        rgb.to_str().unwrap(),
        "--point",
        "1,1",
        "--out",
        mask.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && stderr.contains("needs its image encoder"), "{stderr}");
    let out = run(&[
        "segment",
        "--encoder",
        enc.to_str().unwrap(),
        "--decoder",
        dec.to_str().unwrap(),
        "--on",
        "both",
        "--rgb",
        rgb.to_str().unwrap(),
        "--point",
        "1,1",
        "--out",
        mask.to_str().unwrap(),
    ]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("--on RGB + thermal needs --thermal"));
    let out = run(&[
        "segment",
        "--encoder",
        enc.to_str().unwrap(),
        "--decoder",
        dec.to_str().unwrap(),
        "--rgb",
        rgb.to_str().unwrap(),
        "--point",
        "2000,10",
        "--out",
        mask.to_str().unwrap(),
        "--backend",
        "tract",
    ]);
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("outside the 1280 x 720 frame"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
