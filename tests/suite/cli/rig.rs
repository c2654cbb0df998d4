//! CLI end to end: A team's own rig: `register`, `fill-holes`, `register-dataset`, `calibrate`.

use super::*;

#[test]
fn register_writes_thermal_in_the_rgb_frame_at_its_bit_depth_and_refuses_bad_input_writing_nothing() {
    use rgbt_label::base::raster::{self, Plane};
    let dir = tempfile::tempdir().unwrap();
    let calib = small_rig(dir.path());
    let p = |name: &str| dir.path().join(name);
    raster::save_rgb8(&p("rgb.png"), &Plane::filled(96, 64, [40, 50, 60])).unwrap();
    // A wall at 2 m with a hole in the depth.
    let mut depth = vec![2000u16; 96 * 64];
    depth[10 * 96 + 10] = 0;
    raster::save_gray16(&p("depth.png"), &Plane::from_pixels(96, 64, depth).unwrap()).unwrap();
    raster::save_gray8(
        &p("t8.png"),
        &Plane::from_pixels(48, 32, (0..48 * 32).map(|i| (i % 200) as u8 + 20).collect()).unwrap(),
    )
    .unwrap();
    raster::save_gray16(
        &p("t16.png"),
        &Plane::from_pixels(48, 32, (0..48 * 32).map(|i| 20000 + i as u16).collect()).unwrap(),
    )
    .unwrap();
    let s = |x: &Path| x.to_str().unwrap().to_owned();
    let args = |thermal: &str, out: &str| {
        vec![
            "register".to_owned(),
            "--calib".into(),
            s(&calib),
            "--rgb".into(),
            s(&p("rgb.png")),
            "--depth".into(),
            s(&p("depth.png")),
            "--thermal".into(),
            s(&p(thermal)),
            "--out".into(),
            s(&p(out)),
        ]
    };
    let run_args = |a: Vec<String>| run(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let mut both = args("t8.png", "out8.png");
    both.extend([
        "--holes".into(),
        s(&p("holes.png")),
        "--thermal-raw".into(),
        s(&p("t16.png")),
        "--out-raw".into(),
        s(&p("out16.png")),
    ]);
    let out = run_args(both);
    ok(&out);
    assert!(String::from_utf8_lossy(&out.stdout).contains("no depth 1 "), "{}", String::from_utf8_lossy(&out.stdout));
    let out8 = raster::read_gray8(&p("out8.png")).unwrap();
    let out16 = raster::read_gray16(&p("out16.png")).unwrap();
    let holes = raster::read_gray8(&p("holes.png")).unwrap();
    assert_eq!((out8.size(), out16.size(), holes.size()), ((96, 64), (96, 64), (96, 64)));
    assert_eq!(
        (out8.get(10, 10), out16.get(10, 10), holes.get(10, 10)),
        (Some(0), Some(0), Some(255)),
        "the depth hole"
    );
    assert_eq!(holes.get(48, 32), Some(0));
    assert!(out16.get(48, 32).unwrap() > 20000, "raw counts registered");
    // A 16-bit --thermal gives a 16-bit --out.
    ok(&run_args(args("t16.png", "only16.png")));
    assert!(raster::read_gray16(&p("only16.png")).is_ok());
    // Bad input: a clear error naming the file or field, and no output file.
    raster::save_gray16(&p("small_depth.png"), &Plane::filled(48, 64, 2000u16)).unwrap();
    let mut wrong_depth = args("t8.png", "never1.png");
    wrong_depth[6] = s(&p("small_depth.png"));
    fails_naming(&run_args(wrong_depth), "small_depth.png is 48x64");
    raster::save_gray16(&p("zero_depth.png"), &Plane::filled(96, 64, 0u16)).unwrap();
    let mut zero = args("t8.png", "never2.png");
    zero[6] = s(&p("zero_depth.png"));
    fails_naming(&run_args(zero), "zero_depth.png has no depth anywhere");
    raster::save_gray8(&p("t_wrong.png"), &Plane::filled(40, 32, 9u8)).unwrap();
    fails_naming(
        &run_args(args("t_wrong.png", "never3.png")),
        "t_wrong.png is 40x32, but the calibration's thermal.size is 48x32",
    );
    let text = fs::read_to_string(&calib).unwrap().replace("[[1,0,0],[0,1,0],[0,0,1]]", "[[1,0,0],[0,1,0],[0,0,-1]]");
    fs::write(p("mirror.json"), text).unwrap();
    let mut mirror = args("t8.png", "never4.png");
    mirror[2] = s(&p("mirror.json"));
    fails_naming(&run_args(mirror), "thermal_from_rgb.R: is not a rotation");
    for n in 1..=4 {
        assert!(!p(&format!("never{n}.png")).exists(), "a failed run wrote never{n}.png");
    }
}

#[test]
fn fill_holes_fills_8_and_16_bit_thermal_and_refuses_colour() {
    use rgbt_label::base::raster::{self, Plane};
    let dir = tempfile::tempdir().unwrap();
    // A job of hours (4 million holes at radius 100) is refused at once, saying what would fit.
    let big = dir.path().join("big.png");
    raster::save_gray8(&big, &Plane::filled(2000, 2000, 0)).unwrap();
    let started = std::time::Instant::now();
    let out =
        run(&["fill-holes", big.to_str().unwrap(), dir.path().join("o.png").to_str().unwrap(), "--radius", "100"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("big.png") && err.contains("use --radius 34 or less"), "{err}");
    assert!(started.elapsed().as_secs() < 20 && !dir.path().join("o.png").exists());
    let input = dir.path().join("holes.png");
    let hole = |i: usize| (i % 64) / 8 == 3 && (i / 64) / 8 == 2;
    let px: Vec<u8> = (0..64 * 48).map(|i| if hole(i) { 0 } else { 100 + (i % 64) as u8 }).collect();
    raster::save_gray8(&input, &Plane::from_pixels(64, 48, px).unwrap()).unwrap();
    for method in ["telea", "ns"] {
        let out = dir.path().join(format!("{method}.png"));
        let run_out =
            run(&["fill-holes", input.to_str().unwrap(), out.to_str().unwrap(), "--method", method, "--radius", "5"]);
        ok(&run_out);
        assert!(String::from_utf8_lossy(&run_out.stdout).contains("filled 64 of 64 hole pixels"), "{method}");
        let filled = raster::read_gray8(&out).unwrap();
        let centre = filled.get(28, 20).unwrap();
        assert!((120..=140).contains(&centre), "{method}: {centre} inside a ramp from 124 to 131");
    }
    // Raw 16-bit is filled from the raw counts (values no 8-bit image holds), 16-bit out.
    let raw = dir.path().join("raw.png");
    let px16: Vec<u16> = (0..64 * 48).map(|i| if hole(i) { 0 } else { 30_000 + 10 * (i % 64) as u16 }).collect();
    raster::save_gray16(&raw, &Plane::from_pixels(64, 48, px16).unwrap()).unwrap();
    let out16 = dir.path().join("raw_filled.png");
    ok(&run(&["fill-holes", raw.to_str().unwrap(), out16.to_str().unwrap(), "--radius", "5"]));
    let centre = raster::read_gray16(&out16).unwrap().get(28, 20).unwrap();
    assert!((30_240..=30_310).contains(&centre), "16-bit centre {centre} inside a ramp from 30 240 to 30 310");
    fails_naming(
        &run(&["fill-holes", raw.to_str().unwrap(), dir.path().join("x.png").to_str().unwrap(), "--method", "ns"]),
        "raw.png is 16-bit grey: Navier-Stokes fills 8-bit thermal only",
    );
    // The legacy rule leaves a hole in the first column unfilled, as old OpenCV did.
    let edge = dir.path().join("edge.png");
    let px: Vec<u8> = (0..32 * 16).map(|i| if i % 32 == 0 && i / 32 == 7 { 0 } else { 90 }).collect();
    raster::save_gray8(&edge, &Plane::from_pixels(32, 16, px).unwrap()).unwrap();
    let (modern, legacy) = (dir.path().join("modern.png"), dir.path().join("legacy.png"));
    ok(&run(&["fill-holes", edge.to_str().unwrap(), modern.to_str().unwrap()]));
    ok(&run(&["fill-holes", edge.to_str().unwrap(), legacy.to_str().unwrap(), "--legacy-edges"]));
    assert_eq!(raster::read_gray8(&modern).unwrap().get(0, 7), Some(90));
    assert_eq!(raster::read_gray8(&legacy).unwrap().get(0, 7), Some(0));
    let rgb = dir.path().join("rgb.png");
    raster::save_rgb8(&rgb, &Plane::filled(8, 8, [1u8, 2, 3])).unwrap();
    fails_naming(&run(&["fill-holes", rgb.to_str().unwrap(), "x.png"]), "rgb.png is");
    fails_naming(&run(&["fill-holes", input.to_str().unwrap(), "x.png", "--radius", "0"]), "radius");
}

#[test]
fn register_dataset_writes_every_frame_resumes_shards_and_applies_saved_corrections() {
    use rgbt_label::align::{RegisterOptions, RegistrationMap};
    use rgbt_label::base::raster;
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    let scene = native_dataset(&root, 3);
    let path = root.to_str().unwrap();
    let out = |n: usize, folder: &str| root.join("train").join(folder).join(format!("frame{n}.png"));
    let err = ok(&run(&["register-dataset", path]));
    assert!(err.contains("3 frames registered (0 with a saved correction), 0 already done, 0 failed"), "{err}");
    // What the core computes for the same inputs, 8-bit and raw.
    let map =
        RegistrationMap::for_calibration(&scene.calib, &scene.depth, "depth", &RegisterOptions::default()).unwrap();
    let want8 = map.apply_u8(&scene.thermal8, "t").unwrap();
    let want16 = map.apply_u16(&scene.thermal16, "t").unwrap();
    for n in 0..3 {
        assert_eq!(raster::read_gray8(&out(n, "thermal")).unwrap(), want8, "frame{n} thermal");
        assert_eq!(raster::read_gray16(&out(n, "thermal_raw")).unwrap(), want16, "frame{n} thermal_raw");
    }
    // The dataset now opens with registered thermal, frames and sizes as before.
    let info = info_json(&root, &[]);
    assert_eq!(info["modalities"]["thermal"], 3, "{info}");
    // Again: nothing to do, nothing touched.
    let before = fs::metadata(out(1, "thermal")).unwrap().modified().unwrap();
    let err = ok(&run(&["register-dataset", path]));
    assert!(err.contains("0 frames registered (0 with a saved correction), 3 already done"), "{err}");
    assert_eq!(fs::metadata(out(1, "thermal")).unwrap().modified().unwrap(), before);
    // A killed run left one output missing: only that frame is done, its other file untouched.
    fs::remove_file(out(2, "thermal_raw")).unwrap();
    let kept = fs::metadata(out(2, "thermal")).unwrap().modified().unwrap();
    let err = ok(&run(&["register-dataset", path]));
    assert!(err.contains("1 frames registered (0 with a saved correction), 2 already done"), "{err}");
    assert_eq!(raster::read_gray16(&out(2, "thermal_raw")).unwrap(), want16);
    assert_eq!(fs::metadata(out(2, "thermal")).unwrap().modified().unwrap(), kept);
    // Shard 1 of 2 with --overwrite: frame 1 only.
    let err = ok(&run(&["register-dataset", path, "--overwrite", "--shard", "1/2"]));
    assert!(err.contains("1 frames registered"), "{err}");
    // A verifier's correction of frame0 is recorded and register-dataset applies it.
    fails_naming(
        &run(&["align-nudge", path, "frame0", "--dx", "2", "--user", "ann", "--dy", "-50"]),
        "outside the accepted",
    );
    let said = run(&["align-nudge", path, "frame0", "--dx", "2.5", "--dy", "-1", "--roll", "0.5", "--user", "vera"]);
    ok(&said);
    assert!(
        String::from_utf8_lossy(&said.stdout).contains("frame0: correction dx +2.5 px, dy -1.0 px, roll +0.50 deg")
    );
    let record: Value =
        serde_json::from_str(&fs::read_to_string(root.join("train/review/frame0.json")).unwrap()).unwrap();
    assert_eq!(record["alignment"]["dx"], 2.5, "{record}");
    assert_eq!(record["history"].as_array().unwrap().last().unwrap()["action"], "align");
    let err = ok(&run(&["register-dataset", path, "--overwrite"]));
    assert!(err.contains("3 frames registered (1 with a saved correction)"), "{err}");
    let nudged = raster::read_gray8(&out(0, "thermal")).unwrap();
    assert_ne!(nudged, want8, "the correction changed the registration");
    assert_eq!(raster::read_gray8(&out(1, "thermal")).unwrap(), want8, "other frames as before");
    let err = ok(&run(&["register-dataset", path, "--overwrite", "--no-nudges"]));
    assert!(err.contains("3 frames registered (0 with a saved correction)"), "{err}");
    assert_eq!(raster::read_gray8(&out(0, "thermal")).unwrap(), want8);
    // align-check lists every frame with its score; JSON too.
    let table = run(&["align-check", path]);
    ok(&table);
    let text = String::from_utf8_lossy(&table.stdout);
    assert!(["train/frame0", "train/frame1", "train/frame2"].iter().all(|f| text.contains(f)), "{text}");
    let json = run(&["align-check", path, "--json", "--worst", "2"]);
    let rows: Value = serde_json::from_slice(&json.stdout).unwrap();
    assert_eq!(rows.as_array().unwrap().len(), 2, "{rows}");
    assert!(rows[0]["score"]["at_zero"].as_f64().unwrap() > 0.3, "{rows}");
    // Bad input: a native thermal of the wrong size fails that frame by name, the others go on.
    raster::save_gray8(&root.join("train/thermal_native/frame1.png"), &raster::Plane::filled(40, 32, 9u8)).unwrap();
    let failed = run(&["register-dataset", path, "--overwrite"]);
    fails_naming(&failed, "train/frame1: ");
    fails_naming(&failed, "frame1.png is 40x32, but the calibration's thermal.size is 160x128");
    assert!(String::from_utf8_lossy(&failed.stderr).contains("2 frames registered"));
    // A frame without depth is named with what it lacks.
    fs::remove_file(root.join("train/depth/frame2.png")).unwrap();
    fails_naming(&run(&["register-dataset", path, "--overwrite"]), "train/frame2: depth/ has no file for this frame");
    // No calibration: a clear error.
    fs::remove_file(root.join("calibration.json")).unwrap();
    fails_naming(&run(&["register-dataset", path]), "has no calibration.json: give the calibration with --calib");
}

/// docs/registration.png, the user guide's picture: align::scene at 640 x 360 as the rig sees it.
/// Top: the RGB image and the thermal camera's own fisheye image (native size, centred); bottom:
/// the thermal registered into the RGB frame and its holes (orange: no depth, outside the view,
/// or hidden behind a nearer surface) over a dimmed RGB. The test fails when the picture is stale;
/// `RGBT_LABEL_WRITE_DOC_PICTURES=1` rewrites it.
#[test]
fn the_user_guide_registration_picture_is_current() {
    use rgbt_label::align::{RegisterOptions, RegistrationMap, scene};
    use rgbt_label::base::raster::{self, Plane};
    let s = scene::render((640, 360));
    let map = RegistrationMap::for_calibration(&s.calib, &s.depth, "depth", &RegisterOptions::default()).unwrap();
    let registered = map.apply_u8(&s.thermal8, "thermal").unwrap();
    let (w, h, gap) = (640usize, 360usize, 8usize);
    let (cw, ch) = (2 * w + gap, 2 * h + gap);
    let mut canvas = vec![[24u8, 24, 24]; cw * ch];
    let mut put = |ox: usize, oy: usize, x: usize, y: usize, c: [u8; 3]| canvas[(oy + y) * cw + ox + x] = c;
    let grey = |v: u8| if v == 0 { [0, 150, 160] } else { [v, v, v] };
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            put(0, 0, x, y, s.rgb.pixels()[i]);
            put(0, h + gap, x, y, grey(registered.pixels()[i]));
            let [r, g, b] = s.rgb.pixels()[i];
            let dim = [r / 3, g / 3, b / 3];
            put(w + gap, h + gap, x, y, if registered.pixels()[i] == 0 { [255, 140, 0] } else { dim });
        }
    }
    let (tw, th) = (s.thermal8.width() as usize, s.thermal8.height() as usize);
    let (ox, oy) = (w + gap + (w - tw) / 2, (h - th) / 2);
    for y in 0..th {
        for x in 0..tw {
            put(ox, oy, x, y, grey(s.thermal8.pixels()[y * tw + x]));
        }
    }
    let picture = Plane::from_pixels(cw as u32, ch as u32, canvas).unwrap();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/registration.png");
    if std::env::var_os("RGBT_LABEL_WRITE_DOC_PICTURES").is_some() {
        raster::save_rgb8(&path, &picture).unwrap();
    }
    let committed =
        raster::read_rgb8(&path).expect("docs/registration.png (RGBT_LABEL_WRITE_DOC_PICTURES=1 writes it)");
    assert_eq!(committed.size(), picture.size());
    let differing = committed.pixels().iter().zip(picture.pixels()).filter(|(a, b)| a != b).count();
    assert!(differing * 1000 < picture.pixels().len(), "docs/registration.png is stale: {differing} pixels differ");
}

#[test]
fn calibrate_recovers_the_rig_the_captures_were_rendered_with_and_register_reads_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let captures = tmp.path().join("captures");
    synth_captures(&captures, 12, &[]);
    let calib = tmp.path().join("calib.json");
    let out = run(&[
        "calibrate",
        captures.to_str().unwrap(),
        "--board",
        "9x6",
        "--square",
        "0.05",
        "--out",
        calib.to_str().unwrap(),
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["views"], 12);
    assert_eq!(report["rgb_detected"], 12);
    assert_eq!(report["thermal_detected"], 12);
    assert_eq!(report["used"], 12);
    for key in ["rms_rgb_px", "rms_thermal_px", "rms_stereo_px"] {
        let v = report[key].as_f64().unwrap();
        assert!(v > 0.0 && v < 0.4, "{key} {v}");
    }
    assert_eq!(report["per_view"].as_array().unwrap().len(), 12);
    assert_eq!(report["per_view"][0]["name"], "view_00");
    let written = rgbt_label::align::Calibration::read(&calib).unwrap();
    let truth = rgbt_label::align::Calibration::read(&captures.join("truth.json")).unwrap();
    let landing = rgbt_label::align::calibrate::solve::landing_difference(&truth, &written, &[0.7, 1.5, 3.0, 6.0], 20);
    assert!(landing.count > 3000 && landing.rms < 0.25, "{landing:?}");
    // calib-diff says the same.
    let out = run(&["calib-diff", captures.join("truth.json").to_str().unwrap(), calib.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let diff: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(diff["rms_px"].as_f64().unwrap() < 0.25 && diff["samples"].as_u64().unwrap() > 3000, "{diff}");
    let out = run(&["calib-diff", calib.to_str().unwrap(), calib.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("0.000 px RMS apart"));
    let file: Value = serde_json::from_str(&std::fs::read_to_string(&calib).unwrap()).unwrap();
    assert_eq!(file["quality"]["used"], 12);
    assert_eq!(file["thermal"]["distortion_model"], "fisheye");
    assert_eq!(file["rgb"]["distortion_model"], "plumb_bob");
    // The text report names every pair and the models can be chosen per camera.
    let out = run(&[
        "calibrate",
        captures.to_str().unwrap(),
        "--board",
        "9x6",
        "--square",
        "0.05",
        "--thermal-model",
        "plumb_bob",
        "--rgb-model",
        "none",
        "--exclude",
        "view_03",
        "--out",
        tmp.path().join("other.json").to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("view_11") && text.contains("left out") && text.contains("pairs used"), "{text}");
    let other = rgbt_label::align::Calibration::read(&tmp.path().join("other.json")).unwrap();
    assert_eq!(other.rgb.model.name(), "none");
    assert_eq!(other.thermal.model.name(), "plumb_bob");
}

#[test]
fn calibrate_refuses_bad_captures_with_the_reason_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let captures = tmp.path().join("captures");
    synth_captures(&captures, 4, &["--thermal-16bit"]);
    let calib = tmp.path().join("calib.json");
    let calibrate = |extra: &[&str]| {
        let mut args =
            vec!["calibrate", captures.to_str().unwrap(), "--square", "0.05", "--out", calib.to_str().unwrap()];
        args.extend_from_slice(extra);
        run(&args)
    };
    let failed = |out: &Output, want: &[&str]| {
        let err = String::from_utf8_lossy(&out.stderr).to_string();
        assert!(!out.status.success(), "{err}");
        for w in want {
            assert!(err.contains(w), "want {w:?} in {err}");
        }
        assert!(!calib.exists(), "nothing is written");
    };
    failed(&calibrate(&["--board", "8x6"]), &["a complete 9x6 grid is seen, but the board is 8x6", "nothing written"]);
    failed(&calibrate(&["--board", "9x6", "--exclude", "view_00,view_01"]), &["found in 2 of 4", "at least 3"]);
    failed(&calibrate(&["--board", "9x6", "--exclude", "nope"]), &["no capture pair of that name"]);
    failed(&calibrate(&["--board", "9 by 6"]), &["COLSxROWS"]);
    failed(&calibrate(&["--board", "9x6", "--thermal-model", "kannala"]), &["unknown camera model"]);
    std::fs::copy(captures.join("thermal/view_00.png"), captures.join("thermal/lonely.png")).unwrap();
    failed(&calibrate(&["--board", "9x6"]), &["unpaired", "thermal/lonely.png"]);
    std::fs::remove_file(captures.join("thermal/lonely.png")).unwrap();
    std::fs::write(captures.join("rgb/view_02.png"), b"\x89PNG\r\n\x1a\nnot really").unwrap();
    failed(&calibrate(&["--board", "9x6"]), &["rgb/view_02.png"]);
    // All boards parallel and at one distance is degenerate (one pose, repeated).
    let same = tmp.path().join("same");
    synth_captures(&same, 1, &[]);
    for k in 1..4 {
        for camera in ["rgb", "thermal"] {
            std::fs::copy(same.join(format!("{camera}/view_00.png")), same.join(format!("{camera}/view_0{k}.png")))
                .unwrap();
        }
    }
    let out = run(&[
        "calibrate",
        same.to_str().unwrap(),
        "--board",
        "9x6",
        "--square",
        "0.05",
        "--out",
        calib.to_str().unwrap(),
    ]);
    failed(&out, &["degenerate", "parallel"]);
}
