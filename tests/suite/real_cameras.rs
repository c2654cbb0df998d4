//! Camera files nobody here wrote (`../shared/realflir`, issue #34): raw counts equal ExifTool's
//! for every FLIR file (tests/fixtures/realflir_reference.json, made once with ExifTool 12.57 by
//! realflir_reference.py), the byte order of each PNG decided right (the counts are the smoother
//! order, which for the ThermaCAM EX320 is the stored one), DJI R-JPEGs read in raw counts with °C
//! marked unavailable and why, and the files no reader here takes refused with what they are.

use std::path::{Path, PathBuf};
use std::process::Command;

use rgbt_label::thermal::{ThermalFile, ThermalFormat};
use sha2::{Digest, Sha256};

fn dir() -> Option<PathBuf> {
    crate::common::shared(Path::new("realflir"))
}

fn reference() -> serde_json::Value {
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/realflir_reference.json"))
            .unwrap();
    serde_json::from_str(&text).unwrap()
}

fn sha256(counts: &[u16]) -> String {
    let bytes: Vec<u8> = counts.iter().flat_map(|c| c.to_le_bytes()).collect();
    Sha256::digest(&bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// Mean absolute difference between horizontal neighbours: low for a thermal image, high for one
/// read in the wrong byte order.
fn roughness(counts: &[u16], width: usize) -> f64 {
    let mut sum = 0.0;
    let mut n = 0usize;
    for row in counts.chunks(width) {
        for pair in row.windows(2) {
            sum += (pair[0] as f64 - pair[1] as f64).abs();
            n += 1;
        }
    }
    sum / n.max(1) as f64
}

#[test]
fn every_flir_file_reads_exiftools_counts_in_the_smoother_byte_order() {
    let Some(dir) = dir() else { return };
    let reference = reference();
    let mut checked = 0;
    for (name, want) in reference["files"].as_object().unwrap() {
        let kind = want["kind"].as_str();
        if !matches!(kind, Some("PNG") | Some("TIFF")) {
            continue;
        }
        let file = ThermalFile::open(&dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        if !want["mode"].as_str().is_some_and(|m| m.starts_with("I;16")) {
            // ExifTool's own test image: its "raw" PNG was shrunk to 8-bit colour. Refused, saying so.
            let e = file.read_frame(0).unwrap_err().to_string();
            assert!(e.contains(name.as_str()) && e.contains("the PNG is 8-bit RGB, not 16-bit grey"), "{e}");
            checked += 1;
            continue;
        }
        assert_eq!(file.format, ThermalFormat::FlirJpeg, "{name}");
        let frame = file.read_frame(0).unwrap_or_else(|e| panic!("{name}: {e}"));
        let (w, h) = frame.raw.size();
        assert_eq!((w as u64, h as u64), (want["width"].as_u64().unwrap(), want["height"].as_u64().unwrap()), "{name}");
        let ours = sha256(frame.raw.pixels());
        if kind == Some("TIFF") {
            assert_eq!(ours, want["stored_sha256"].as_str().unwrap(), "{name}: TIFF counts differ from ExifTool's");
        } else {
            let (stored, swapped) = (want["stored_sha256"].as_str().unwrap(), want["swapped_sha256"].as_str().unwrap());
            assert!(ours == stored || ours == swapped, "{name}: counts are neither byte order of ExifTool's PNG");
            // The other order, for comparison: every real thermal image is smoother the right way.
            let other: Vec<u16> = frame.raw.pixels().iter().map(|c| c.swap_bytes()).collect();
            let (mine, theirs) = (roughness(frame.raw.pixels(), w as usize), roughness(&other, w as usize));
            if w > 8 {
                assert!(mine < theirs, "{name}: read as {mine:.1} mean neighbour step, swapped {theirs:.1}");
            }
        }
        checked += 1;
    }
    assert_eq!(checked, 27, "every FLIR file of the reference");
}

#[test]
fn the_thermacam_ex320_is_smooth_and_in_range() {
    let Some(dir) = dir() else { return };
    let path = dir.join("irimage_07_BillHotFlashThermography.jpg");
    let frame = ThermalFile::open(&path).unwrap().read_frame(0).unwrap();
    let (lo, hi) = frame.raw.pixels().iter().fold((u16::MAX, 0), |(a, b), &v| (a.min(v), b.max(v)));
    assert_eq!((lo, hi), (6525, 7302), "the stored order's counts (was 26..65307 byte-swapped)");
    let model = frame.temperature_model(&Default::default()).unwrap().unwrap();
    let (a, b) = (model.celsius(lo as f64), model.celsius(hi as f64));
    assert!((19.0..21.0).contains(&a) && (36.0..38.5).contains(&b), "{a:.1} .. {b:.1} °C");
}

#[test]
fn dji_r_jpegs_open_in_raw_counts_with_celsius_marked_unavailable() {
    let Some(dir) = dir() else { return };
    let reference = reference();
    for (name, model) in [
        ("thermalparser_DJI_H20T.jpg", "ZH20T"),
        ("thermalparser_M2EA_DJI_0001_R.jpg", "MAVIC2-ENTERPRISE-ADVANCED"),
        ("thermalparser_M3T_DJI_0002_R.jpg", "M3T"),
        ("thermalparser_DJI_XTS.jpg", "XT S"),
    ] {
        let file = ThermalFile::open(&dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(file.format, ThermalFormat::DjiRjpeg, "{name}");
        let frame = file.read_frame(0).unwrap();
        assert_eq!(frame.raw.size(), (640, 512), "{name}");
        assert_eq!(frame.model.as_deref(), Some(model));
        assert!(frame.camera.is_none() && frame.temperature_model(&Default::default()).is_none());
        // Without DJI's library there is no °C and the reason says so (a GUI test in this process
        // may have chosen the stand-in library for a moment: then it measures instead).
        assert!(
            frame.dji.is_some() || frame.no_celsius.as_deref().is_some_and(|w| w.contains("Thermal SDK")),
            "{name}"
        );
        // ExifTool's ThermalData where it has one of the picture's size (not for the XT S, whose
        // counts are in APP4): the same counts.
        match reference["files"][name]["stored_sha256"].as_str() {
            Some(want) => assert_eq!(sha256(frame.raw.pixels()), want, "{name}"),
            None => assert_eq!(name, "thermalparser_DJI_XTS.jpg"),
        }
        let other: Vec<u16> = frame.raw.pixels().iter().map(|c| c.swap_bytes()).collect();
        assert!(roughness(frame.raw.pixels(), 640) * 4.0 < roughness(&other, 640), "{name}: a thermal image");
        // The picture is the camera's rendering at the counts' size.
        let picture = frame.embedded.as_ref().unwrap().decode(&dir.join(name)).unwrap();
        assert_eq!(picture.size(), (640, 512));
    }
}

fn rgbt(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rgbt-label")).args(args).output().unwrap()
}

#[test]
fn thermal_info_says_what_a_file_is_and_why_there_is_no_celsius() {
    let Some(dir) = dir() else { return };
    let info = |name: &str| {
        let out = rgbt(&["thermal-info", dir.join(name).to_str().unwrap()]);
        (
            out.status.success(),
            format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr)),
        )
    };
    let (ok, text) = info("thermalparser_DJI_H20T.jpg");
    assert!(ok && text.contains("640") && text.contains("Thermal SDK") && text.contains("counts are exact"), "{text}");
    let (ok, text) = info("exiftool_InfiRay.jpg");
    assert!(!ok && text.contains("InfiRay") && !text.contains("[FF, D8"), "{text}");
    let (ok, text) = info("exiftool_FLIR_E40.fpf");
    assert!(!ok && text.contains("FLIR Public Format"), "{text}");
    let (ok, text) = info("thermimage_SampleCSQ.csq");
    assert!(!ok && text.contains("JPEG-compressed raw data"), "{text}");
}

#[test]
fn a_camera_folder_names_the_files_it_skips_and_opens_the_dji_ones() {
    let Some(dir) = dir() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let folder = tmp.path().join("flight");
    std::fs::create_dir_all(&folder).unwrap();
    for name in [
        "thermalparser_DJI_H20T.jpg",
        "thermalparser_M3T_DJI_0002_R.jpg",
        "thermimage_SampleCSQ.csq",
        "exiftool_FLIR_E40.fpf",
    ] {
        std::fs::copy(dir.join(name), folder.join(name)).unwrap();
    }
    let out = rgbt(&["info", folder.to_str().unwrap()]);
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{text}");
    assert!(text.contains("frames    2 "), "{text}");
    for skipped in ["thermimage_SampleCSQ.csq", "exiftool_FLIR_E40.fpf"] {
        assert!(text.contains(skipped), "{skipped} named: {text}");
    }
    assert!(text.contains("FLIR CSQ") && text.contains("DJI R-JPEG"), "what is read is said: {text}");
    // A folder of only files that are not read says so, naming them.
    let only = tmp.path().join("only");
    std::fs::create_dir_all(&only).unwrap();
    std::fs::copy(dir.join("thermimage_SampleCSQ.csq"), only.join("a.csq")).unwrap();
    let out = rgbt(&["info", only.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success() && text.contains("a.csq") && text.contains("not read"), "{text}");
    // import-thermal writes the DJI frames in raw counts, without °C.
    let converted = tmp.path().join("converted");
    let out = rgbt(&["import-thermal", folder.to_str().unwrap(), converted.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let d = rgbt_label::dataset::Dataset::open(&converted).unwrap();
    assert_eq!(d.frames().len(), 2);
    let raw = rgbt_label::base::raster::read_gray16(d.frames()[0].thermal_raw().as_ref().unwrap()).unwrap();
    assert_eq!(raw.size(), (640, 512));
}
