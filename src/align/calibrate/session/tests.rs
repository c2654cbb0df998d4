//! Unit tests of a calibration session.

use super::*;
use crate::align::calibrate::board::BoardSize;
use crate::align::calibrate::synth::CaptureSet;

fn run(
    dir: &Path,
    board: &Board,
    options: &CalibrateOptions,
) -> Result<(Detections, CalibrationReport), CalibrateError> {
    calibrate_folder(dir, board, options, &Cancel::new(), &Progress::default())
}

#[test]
fn rendered_captures_calibrate_to_the_true_rig_and_the_file_reads_back() {
    let board = Board::new(BoardSize { cols: 9, rows: 6 }, 0.05).unwrap();
    let set = CaptureSet::session(board, 18, 21);
    let dir = tempfile::tempdir().unwrap();
    set.write(dir.path()).unwrap();
    let t0 = std::time::Instant::now();
    let (detections, report) = run(dir.path(), &board, &CalibrateOptions::default()).unwrap();
    eprintln!("detect + solve: {:?}", t0.elapsed());
    let reasons: Vec<String> = detections
        .views
        .iter()
        .flat_map(|v| {
            [v.rgb.as_ref().err(), v.thermal.as_ref().err()]
                .into_iter()
                .flatten()
                .map(|e| format!("{}: {e}", v.name))
                .collect::<Vec<_>>()
        })
        .collect();
    assert_eq!((detections.rgb_detected(), detections.thermal_detected()), (18, 18), "{reasons:?}");
    assert_eq!(report.used, 18);
    let landing = solve::landing_difference(&set.rig, &report.calibration, &[0.7, 1.5, 3.0, 6.0], 16);
    eprintln!(
        "{landing:?}; rms rgb {} thermal {} stereo {} fixed {}",
        report.rms_rgb_px, report.rms_thermal_px, report.rms_stereo_px, report.rms_stereo_fixed_px
    );
    assert!(landing.count > 5000);
    // RGB pixels land within a tenth of a thermal pixel (rms) of where the truth puts them.
    assert!(landing.rms < 0.1 && landing.p99 < 0.4 && landing.max < 1.0, "{landing:?}");
    let path = dir.path().join("calib.json");
    report.write(&path).unwrap();
    // The same calibration again changes nothing on disk.
    let written = std::fs::metadata(&path).unwrap().modified().unwrap();
    std::thread::sleep(std::time::Duration::from_millis(20));
    report.write(&path).unwrap();
    assert_eq!(std::fs::metadata(&path).unwrap().modified().unwrap(), written);
    let back = Calibration::read(&path).unwrap();
    assert_eq!(back.rgb.size, (1280, 720));
    assert_eq!(back.thermal.size, (320, 256));
    let quality: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    for key in [
        "views",
        "rgb_detected",
        "thermal_detected",
        "used",
        "rms_rgb_px",
        "rms_thermal_px",
        "rms_stereo_px",
        "per_view",
    ] {
        assert!(quality["quality"].get(key).is_some(), "{key}");
    }
    assert_eq!(quality["quality"]["per_view"].as_array().unwrap().len(), 18);
}

/// Captures as a real rig saves them: folders named by the cameras (`visible/`, `lwir/`),
/// names that share only their numbers, RGBA PNG and 16-bit PGM thermal with the board
/// inverted (dark squares hot) under a hot spot many times the board's contrast. Every view
/// is found (the plain stretch alone finds few), the polarity is settled as inverted for the
/// set, and the rig comes out as rendered.
#[test]
fn rgba_and_inverted_16_bit_pgm_under_a_hot_spot_calibrate_from_camera_named_folders() {
    let board = Board::new(BoardSize { cols: 9, rows: 6 }, 0.05).unwrap();
    let set = CaptureSet::session(board, 10, 5);
    let dir = tempfile::tempdir().unwrap();
    let (vis, lwir) = (dir.path().join("visible"), dir.path().join("lwir"));
    std::fs::create_dir_all(&vis).unwrap();
    std::fs::create_dir_all(&lwir).unwrap();
    let mut plain_found = 0;
    for (k, (rgb, thermal)) in set.render_all().iter().enumerate() {
        let rgb8 = crate::align::calibrate::synth::to_rgb8(rgb);
        let rgba: Vec<u8> = rgb8.pixels().iter().flat_map(|p| [p[0], p[1], p[2], 255]).collect();
        raster::save_rgba8(&vis.join(format!("cam0_{k:04}.png")), rgb8.width(), rgb8.height(), &rgba).unwrap();
        let (w, h) = thermal.size();
        let counts: Vec<u16> = thermal
            .pixels()
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                let (x, y) = ((i as u32 % w) as f64 - w as f64 / 2.0, (i as u32 / w) as f64 - h as f64 / 2.0);
                let hot = 12000.0 * (-(x * x + y * y) / (2.0 * (0.25 * w as f64).powi(2))).exp();
                (3000.0 + 25.0 * (255.0 - v as f64) + hot).round() as u16
            })
            .collect();
        let mut pgm = format!("P5\n{w} {h}\n65535\n").into_bytes();
        pgm.extend(counts.iter().flat_map(|c| c.to_be_bytes()));
        let path = lwir.join(format!("{k}.pgm"));
        std::fs::write(&path, pgm).unwrap();
        let read = capture::read_capture(&path, Role::Thermal).unwrap();
        plain_found += usize::from(CornerFinder::for_size((w, h)).find(&read.to_gray8(), &board).is_ok());
    }
    let scan = scan_captures(dir.path()).unwrap();
    assert_eq!((scan.folders.rgb.clone(), scan.folders.thermal.clone()), (vis, lwir));
    assert_eq!((scan.pairing, scan.pairs.len()), (Pairing::SameNumbers, 10));
    let detections = detect_all(&scan.pairs, &board, &Cancel::new(), &Progress::default()).unwrap();
    assert_eq!(detections.rgb_read_as, "colour with alpha, as luminance");
    assert_eq!(detections.thermal_read_as, "16-bit grey");
    let reasons: Vec<String> =
        detections.views.iter().filter_map(|v| v.thermal.as_ref().err().map(|e| e.to_string())).collect();
    assert_eq!((detections.rgb_detected(), detections.thermal_detected()), (10, 10), "{reasons:?}");
    eprintln!("plain stretch alone found {plain_found} of 10 thermal boards");
    assert!(plain_found < 10);
    let report = solve_detections(&detections, &CalibrateOptions::default()).unwrap();
    assert_eq!((report.used, report.thermal_polarity), (10, Polarity::Inverted));
    let landing = solve::landing_difference(&set.rig, &report.calibration, &[0.7, 1.5, 3.0, 6.0], 16);
    assert!(landing.rms < 0.3, "{landing:?}");
    // The summary's RMS is the per-view figures' definition, pooled.
    let per_view: Vec<f64> = report.views.iter().filter_map(|v| v.rms_thermal_px).collect();
    let pooled = (per_view.iter().map(|e| e * e).sum::<f64>() / per_view.len() as f64).sqrt();
    assert!((pooled - report.rms_thermal_px).abs() < 1e-9, "{pooled} vs {}", report.rms_thermal_px);
}

#[test]
fn folders_that_cannot_be_told_apart_or_paired_say_so() {
    let dir = tempfile::tempdir().unwrap();
    for sub in ["cam_a", "cam_b", "cam_c"] {
        std::fs::create_dir_all(dir.path().join(sub)).unwrap();
        raster::save_gray8(&dir.path().join(sub).join("1.png"), &Plane::filled(8, 8, 1)).unwrap();
    }
    let e = scan_captures(dir.path()).unwrap_err().to_string();
    assert!(e.contains("3 folders of captures (cam_a, cam_b, cam_c)") && e.contains("--rgb DIR --thermal DIR"), "{e}");
    std::fs::remove_dir_all(dir.path().join("cam_c")).unwrap();
    let e = scan_captures(dir.path()).unwrap_err().to_string();
    assert!(e.contains("neither their names nor their images say which"), "{e}");
    // Named folders: JPEGs are named, numbers pair, a file of no number is unpaired.
    let folders = CaptureFolders { rgb: dir.path().join("cam_a"), thermal: dir.path().join("cam_b") };
    std::fs::write(dir.path().join("cam_a/2.jpg"), b"\xff\xd8").unwrap();
    let scan = scan_folders(&folders).unwrap();
    assert_eq!((scan.pairs.len(), scan.pairing), (1, Pairing::SameName));
    assert!(scan.skipped[0].0.ends_with("cam_a/2.jpg"), "{:?}", scan.skipped);
    std::fs::rename(dir.path().join("cam_b/1.png"), dir.path().join("cam_b/ir_0001.png")).unwrap();
    raster::save_gray8(&dir.path().join("cam_b/ir_0002.png"), &Plane::filled(8, 8, 1)).unwrap();
    let e = scan_folders(&folders).unwrap_err().to_string();
    assert!(e.contains("paired by the numbers in their names") && e.contains("cam_b/ir_0002.png"), "{e}");
    raster::save_gray8(&dir.path().join("cam_a/01.png"), &Plane::filled(8, 8, 1)).unwrap();
    let e = scan_folders(&folders).unwrap_err().to_string();
    assert!(e.contains("same pairing key \"1\""), "{e}");
    // Only JPEGs: the folder says what it holds.
    let only = tempfile::tempdir().unwrap();
    for sub in ["rgb", "thermal"] {
        std::fs::create_dir_all(only.path().join(sub)).unwrap();
        std::fs::write(only.path().join(sub).join("a.jpg"), b"\xff\xd8").unwrap();
    }
    let e = scan_captures(only.path()).unwrap_err().to_string();
    assert!(e.contains("2 image file(s) of kinds not read") && e.contains("a.jpg"), "{e}");
}

#[test]
fn bad_folders_are_refused_with_the_files_named() {
    let board = Board::new(BoardSize { cols: 9, rows: 6 }, 0.05).unwrap();
    let mut set = CaptureSet::session(board, 4, 8);
    let dir = tempfile::tempdir().unwrap();
    set.thermal_16bit = true;
    set.write(dir.path()).unwrap();
    // 16-bit raw thermal is read and stretched.
    let pairs = scan_captures(dir.path()).unwrap().pairs;
    assert_eq!(pairs.len(), 4);
    let found = detect_all(&pairs, &board, &Cancel::new(), &Progress::default()).unwrap();
    assert_eq!(
        found.thermal_detected(),
        4,
        "{:?}",
        found.views.iter().map(|v| v.thermal.as_ref().err()).collect::<Vec<_>>()
    );
    // The wrong board size: every view says what it saw.
    let wrong = Board::new(BoardSize { cols: 8, rows: 6 }, 0.05).unwrap();
    let err = run(dir.path(), &wrong, &CalibrateOptions::default()).unwrap_err().to_string();
    assert!(err.contains("a complete 9x6 grid is seen, but the board is 8x6"), "{err}");
    // Fewer than three usable views.
    let options = CalibrateOptions { excluded: vec![0, 1], ..CalibrateOptions::default() };
    let err = run(dir.path(), &board, &options).unwrap_err().to_string();
    assert!(err.contains("found in 2 of 4") && err.contains("left out"), "{err}");
    // Unpaired.
    std::fs::copy(dir.path().join("rgb/view_00.png"), dir.path().join("rgb/extra.png")).unwrap();
    let err = scan_captures(dir.path()).unwrap_err().to_string();
    assert!(err.contains("rgb/extra.png"), "{err}");
    std::fs::remove_file(dir.path().join("rgb/extra.png")).unwrap();
    // A truncated image and a 16-bit RGB image.
    let bytes = std::fs::read(dir.path().join("rgb/view_01.png")).unwrap();
    std::fs::write(dir.path().join("rgb/view_01.png"), &bytes[..bytes.len() / 3]).unwrap();
    let err = run(dir.path(), &board, &CalibrateOptions::default()).unwrap_err().to_string();
    assert!(err.contains("view_01.png"), "{err}");
    let rgb16: image::ImageBuffer<image::Rgb<u16>, Vec<u16>> =
        image::ImageBuffer::from_fn(320, 256, |x, _| image::Rgb([x as u16; 3]));
    rgb16.save(dir.path().join("thermal/view_01.png")).unwrap();
    std::fs::write(dir.path().join("rgb/view_01.png"), &bytes).unwrap();
    let err = run(dir.path(), &board, &CalibrateOptions::default()).unwrap_err().to_string();
    assert!(err.contains("thermal/view_01.png") && err.contains("16-bit RGB"), "{err}");
    // Sizes differ between captures of one camera.
    raster::save_gray8(&dir.path().join("thermal/view_01.png"), &Plane::filled(100, 80, 7)).unwrap();
    let err = run(dir.path(), &board, &CalibrateOptions::default()).unwrap_err().to_string();
    assert!(err.contains("view_01.png is 100x80, but the other thermal captures are 320x256"), "{err}");
    // The odd one out is named also when it is the first.
    let good = dir.path().join("thermal/view_02.png");
    std::fs::copy(&good, dir.path().join("thermal/view_01.png")).unwrap();
    raster::save_gray8(&dir.path().join("thermal/view_00.png"), &Plane::filled(100, 80, 7)).unwrap();
    let err = run(dir.path(), &board, &CalibrateOptions::default()).unwrap_err().to_string();
    assert!(err.contains("thermal/view_00.png is 100x80"), "{err}");
}
