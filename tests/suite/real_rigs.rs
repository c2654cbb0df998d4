//! `calibrate` on captures of real rigs nobody here made (`../shared/realcalib`, read from there,
//! never copied): a ZED 2i + Lepton 3.5 set (RGBA PNG, 120x160 ironbow false-colour thermal,
//! names that share only their timestamps) and a VIMS rig (PPM RGB, 16-bit PGM thermal with a hot
//! spot and inverted polarity). The targets are issue #33's; OpenCV's counts with the best
//! preprocessing it needs are beside them in docs/PERFORMANCE.md.

use std::path::{Path, PathBuf};
use std::process::Output;

use serde_json::Value;

use crate::common;

fn run(args: &[&str]) -> Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_rgbt-label")).args(args).output().expect("binary runs")
}

fn realcalib(set: &str) -> Option<PathBuf> {
    common::shared(&Path::new("realcalib").join(set))
}

fn per_view(report: &Value) -> Vec<Value> {
    report["per_view"].as_array().cloned().unwrap_or_default()
}

/// The summary's RMS of one camera is the per-view figures pooled (each view has every corner).
fn assert_pooled(report: &Value, key: &str) {
    let views: Vec<f64> =
        per_view(report).iter().filter(|v| v["used"] == true).filter_map(|v| v[key].as_f64()).collect();
    let pooled = (views.iter().map(|e| e * e).sum::<f64>() / views.len() as f64).sqrt();
    let summary = report[key].as_f64().unwrap();
    assert!((pooled - summary).abs() < 2e-3, "{key}: per-view pooled {pooled} vs summary {summary}");
}

#[test]
fn a_zed_and_lepton_set_calibrates_from_its_files_as_they_are() {
    let Some(set) = realcalib("zed2i-lepton35") else { return };
    let out_dir = tempfile::tempdir().unwrap();
    let calib = out_dir.path().join("zed.json");
    let out = run(&[
        "calibrate",
        set.to_str().unwrap(),
        "--board",
        "4x6",
        "--square",
        "0.035",
        "--out",
        calib.to_str().unwrap(),
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    println!(
        "zed2i-lepton35: RGB {} / 23, thermal {} / 23, used {}, RMS RGB {} thermal {} pair {}",
        report["rgb_detected"],
        report["thermal_detected"],
        report["used"],
        report["rms_rgb_px"],
        report["rms_thermal_px"],
        report["rms_stereo_px"]
    );
    assert_eq!(report["views"], 23);
    assert!(report["rgb_detected"].as_u64().unwrap() >= 21, "{report}");
    assert_eq!(report["thermal_detected"], 23, "{report}");
    assert!(report["used"].as_u64().unwrap() >= 20, "{report}");
    assert_eq!(report["rgb_read_as"], "colour with alpha, as luminance");
    assert_eq!(report["thermal_read_as"], "ironbow false colour, as temperature order");
    assert_eq!(report["thermal_polarity"], "not_seen", "a 4x6 board's half turn looks the same");
    assert_pooled(&report, "rms_rgb_px");
    assert_pooled(&report, "rms_thermal_px");
    // The thermal frames are portrait (the capture script turned them): the file says so.
    let file: Value = serde_json::from_str(&std::fs::read_to_string(&calib).unwrap()).unwrap();
    assert_eq!(file["thermal"]["size"], serde_json::json!([120, 160]), "{file}");
    // No view reports more corners than the board has.
    for v in per_view(&report) {
        for camera in ["rgb", "thermal"] {
            assert!(!v[camera].as_str().unwrap_or("").contains("of the board's 24"), "{v}");
        }
    }
}

#[test]
fn a_vims_rig_with_inverted_16_bit_thermal_calibrates_and_cut_boards_say_so() {
    let Some(set) = realcalib("vims-rgbt-rig") else { return };
    let imgs = set.join("test_imgs");
    let out_dir = tempfile::tempdir().unwrap();
    let calib = out_dir.path().join("vims.json");
    let calibrate = |board: &str| {
        run(&[
            "calibrate",
            "--rgb",
            imgs.join("13020556_resized").to_str().unwrap(),
            "--thermal",
            imgs.join("5003").to_str().unwrap(),
            "--board",
            board,
            "--square",
            "0.0231",
            "--out",
            calib.to_str().unwrap(),
            "--json",
        ])
    };
    let out = calibrate("9x6");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    println!(
        "vims 13020556_resized + 5003: RGB {} / 8, thermal {} / 8, used {}, RMS RGB {} thermal {} pair {}",
        report["rgb_detected"],
        report["thermal_detected"],
        report["used"],
        report["rms_rgb_px"],
        report["rms_thermal_px"],
        report["rms_stereo_px"]
    );
    assert_eq!(report["rgb_detected"], 6, "{report}");
    assert!(report["thermal_detected"].as_u64().unwrap() >= 7, "{report}");
    assert_eq!(report["used"], 6, "{report}");
    assert_eq!(report["thermal_polarity"], "inverted");
    assert_eq!(
        (report["rgb_read_as"].as_str(), report["thermal_read_as"].as_str()),
        (Some("colour, as luminance"), Some("16-bit grey"))
    );
    assert_pooled(&report, "rms_thermal_px");
    for v in per_view(&report) {
        if v["name"] == "000000029" || v["name"] == "000000066" {
            assert!(v["rgb"].as_str().unwrap().contains("cut by the image edge"), "{v}");
        }
    }
    // The wrong board: nothing written, and --json still says per view why.
    std::fs::remove_file(&calib).unwrap();
    let out = calibrate("8x6");
    assert!(!out.status.success());
    let failure: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(failure["error"].as_str().unwrap().contains("at least 3"), "{failure}");
    assert_eq!(per_view(&failure).len(), 8);
    assert!(per_view(&failure).iter().all(|v| v["rgb"] != "found"), "{failure}");
    assert!(!calib.exists());
    // The set's own folder holds three cameras' folders: which two is asked, naming them.
    let out = run(&[
        "calibrate",
        set.to_str().unwrap(),
        "--board",
        "9x6",
        "--square",
        "0.0231",
        "--out",
        calib.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("3 folders of captures") && err.contains("--rgb DIR --thermal DIR"),
        "{err}"
    );
}
