#![allow(dead_code)] // each fuzz target uses one entry point of this shared file
//! What each fuzz target does with one input, shared by the libFuzzer targets (`fuzz/fuzz_targets/`)
//! and the corpus replay in `cargo test` (`tests/suite/hostile_inputs.rs`), so both exercise exactly the same
//! code. Every reader of an outside file is given the bytes as a file on disk, the way the program
//! meets them; it must return a value or an error that names the file. A panic, an abort, a hang or
//! an allocation past libFuzzer's limits is a finding.

use std::path::{Path, PathBuf};

/// The fuzz targets, by the name of their corpus folder (`fuzz/corpus/<name>/`).
pub const TARGETS: &[&str] = &[
    "png",
    "sidecar",
    "lease",
    "config",
    "checkpoint",
    "forest",
    "onnx",
    "issue_spec",
    "calibration",
    "thermal",
    "coco",
    "labelme",
];

/// Runs target `name` on one input. Panics on a finding; an unknown name panics too.
pub fn run(name: &str, data: &[u8]) {
    match name {
        "png" => png(data),
        "sidecar" => sidecar(data),
        "lease" => lease(data),
        "config" => config(data),
        "checkpoint" => checkpoint(data),
        "forest" => forest(data),
        "onnx" => onnx(data),
        "issue_spec" => issue_spec(data),
        "calibration" => calibration(data),
        "thermal" => thermal(data),
        "coco" => coco(data),
        "labelme" => labelme(data),
        other => panic!("no fuzz target called {other}"),
    }
}

/// A scratch folder of this process (one per process, so parallel fuzz jobs do not collide).
fn scratch() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rgbt-label-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch folder");
    dir
}

/// Writes `data` to a file called `name` and runs `read` on it; an error must name the file.
fn on_file<T, E: std::fmt::Display>(name: &str, data: &[u8], read: impl FnOnce(&Path) -> Result<T, E>) {
    let path = scratch().join(name);
    std::fs::write(&path, data).expect("write the input");
    if let Err(e) = read(&path) {
        let text = e.to_string();
        assert!(text.contains(name), "the error does not name {name}: {text}");
    }
}

/// The PNG readers: labels (with a class limit), 8-bit RGB, 16-bit thermal, the header alone.
pub fn png(data: &[u8]) {
    use rgbt_label::base::raster;
    on_file("label.png", data, |p| raster::read_labels(p, 4));
    on_file("rgb.png", data, raster::read_rgb8);
    on_file("raw.png", data, raster::read_gray16);
    on_file("header.png", data, raster::read_png_header);
}

/// A review sidecar (`<split>/review/<frame>.json`).
pub fn sidecar(data: &[u8]) {
    on_file("f.json", data, rgbt_label::workflow::read_sidecar);
}

/// A frame lease (`<split>/review/<frame>.lock`).
pub fn lease(data: &[u8]) {
    on_file("f.lock", data, rgbt_label::workflow::lease::holder);
}

/// The dataset config (`rgbt-label.json`).
pub fn config(data: &[u8]) {
    on_file("rgbt-label.json", data, rgbt_label::dataset::DatasetConfig::read);
}

/// A PyTorch checkpoint: zip (torch.save), legacy pickle, or safetensors, told apart by content.
pub fn checkpoint(data: &[u8]) {
    on_file("weights.pth", data, rgbt_label::predict::network::checkpoint::read);
}

/// A saved pixel classifier (`.rgbtrf`).
pub fn forest(data: &[u8]) {
    on_file("m.rgbtrf", data, rgbt_label::predict::forest::Classifier::load);
}

/// An ONNX graph loaded with tract (the backend that needs no native library).
pub fn onnx(data: &[u8]) {
    use rgbt_label::predict::network::runtime::BackendChoice;
    use rgbt_label::predict::network::{Architecture, LoadOptions, Network};
    let options = LoadOptions { backend: BackendChoice::Tract, threads: 1, ort_library: None };
    on_file("net.onnx", data, |p| Network::load(Architecture::Onnx, p, &options));
}

/// An issue spec as typed after `reject --issue` (text; other bytes are not a spec at all).
pub fn issue_spec(data: &[u8]) {
    if let Ok(text) = std::str::from_utf8(data)
        && let Ok(spec) = rgbt_label::workflow::parse_issue_spec(text)
    {
        // What parses must also be valid to record: the region passes its own check.
        spec.1.check().expect("a parsed issue region is valid");
    }
}

/// An RGB-thermal calibration file (`register --calib`).
pub fn calibration(data: &[u8]) {
    on_file("rig.json", data, rgbt_label::align::Calibration::read);
}

/// A thermal camera's file (FLIR JPEG, FFF, SEQ by content; `.seq` so that blocks chain): every
/// frame read, its visible image decoded.
pub fn thermal(data: &[u8]) {
    use rgbt_label::thermal::ThermalFile;
    on_file("frames.seq", data, |p| {
        let file = ThermalFile::open(p)?;
        for k in 0..file.frame_count().min(8) {
            let frame = file.read_frame(k)?;
            if let Some(e) = &frame.embedded {
                e.decode(p)?;
            }
        }
        Ok::<(), rgbt_label::thermal::ThermalError>(())
    });
}

/// Another tool's labels file read by an importer: an error, or frames skipped with a reason, must
/// name the file.
fn interchange_read(
    name: &str,
    data: &[u8],
    read: fn(&Path) -> Result<rgbt_label::interchange::SourceLabels, rgbt_label::interchange::InterchangeError>,
) {
    on_file(name, data, |p| {
        let read = read(p)?;
        for s in &read.skipped {
            assert!(s.reason.contains(&p.display().to_string()), "skipped without naming the file: {}", s.reason);
        }
        Ok::<(), rgbt_label::interchange::InterchangeError>(())
    });
}

/// A COCO instances file (polygons, both RLE forms).
pub fn coco(data: &[u8]) {
    interchange_read("instances_fuzz.json", data, rgbt_label::interchange::coco::read);
}

/// A labelme file (every shape type, base64 masks).
pub fn labelme(data: &[u8]) {
    interchange_read("frame.json", data, rgbt_label::interchange::labelme::read);
}
