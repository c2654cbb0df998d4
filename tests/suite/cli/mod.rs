//! CLI end to end, by what the commands do (one module each); the helpers they share are here.

mod eval;
mod files;
mod info;
mod learn;
mod rig;
mod workflow;

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rgbt-label"))
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("binary runs")
}

fn info_json(path: &Path, extra: &[&str]) -> Value {
    let mut args = vec!["info", path.to_str().unwrap(), "--json"];
    args.extend_from_slice(extra);
    let out = run(&args);
    assert!(out.status.success(), "info failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("info --json prints one JSON object")
}

use crate::common;

fn realdata() -> Option<PathBuf> {
    common::realdata("")
}

fn synth(dir: &Path, frames: usize, w: u32, h: u32, seed: u64) {
    let out = run(&[
        "synth",
        dir.to_str().unwrap(),
        "--frames",
        &frames.to_string(),
        "--width",
        &w.to_string(),
        "--height",
        &h.to_string(),
        "--seed",
        &seed.to_string(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

fn walk(d: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in fs::read_dir(d).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

fn bad_dataset() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds");
    synth(&ds, 4, 64, 48, 2);
    (dir, ds)
}

fn first_file(dir: &Path) -> PathBuf {
    let mut files = walk(dir);
    files.sort();
    files.remove(0)
}

/// Runs the program inside a 1 GB address space: a bomb that allocated its declared size would die.
fn run_in_one_gigabyte(args: &[&str]) -> Output {
    Command::new("sh")
        .args(["-c", "ulimit -v 1000000 && exec \"$0\" \"$@\""])
        .arg(env!("CARGO_BIN_EXE_rgbt-label"))
        .args(args)
        .output()
        .unwrap()
}

/// A pickle string (BINUNICODE).
fn pickle_text(s: &str) -> Vec<u8> {
    let mut out = vec![b'X'];
    out.extend((s.len() as u32).to_le_bytes());
    out.extend(s.as_bytes());
    out
}

/// A legacy torch.save file whose one tensor views a 4-float storage as 100000 x 100000 with
/// stride 0 (40 GB from 16 bytes, if materialised as declared).
fn stride_zero_checkpoint() -> Vec<u8> {
    let mut f = b"\x80\x02\x8a\x0a\x6c\xfc\x9c\x46\xf9\x20\x6a\xa8\x50\x19.".to_vec(); // magic number
    f.extend(b"\x80\x02K\xe9."); // protocol version
    f.extend(b"\x80\x02N."); // system info
    f.extend(b"\x80\x02}(");
    f.extend(pickle_text("w"));
    f.extend(b"ctorch._utils\n_rebuild_tensor_v2\n((");
    f.extend(pickle_text("storage"));
    f.extend(b"ctorch\nFloatStorage\n");
    f.extend(pickle_text("k"));
    f.extend(pickle_text("cpu"));
    f.extend(b"K\x04tQK\x00");
    f.extend(b"J\xa0\x86\x01\x00J\xa0\x86\x01\x00\x86"); // shape (100000, 100000)
    f.extend(b"K\x00K\x00\x86tR"); // stride (0, 0)
    f.extend(b"u.");
    f.extend(b"\x80\x02](");
    f.extend(pickle_text("k"));
    f.extend(b"e.");
    f.extend(4i64.to_le_bytes());
    f.extend([0u8; 16]);
    f
}

/// A torch.save zip whose `data.pkl` is `pickle`.
fn zip_checkpoint(pickle: &[u8]) -> Vec<u8> {
    use std::io::Write;
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let stored = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    zip.start_file("archive/data.pkl", stored).unwrap();
    zip.write_all(pickle).unwrap();
    zip.start_file("archive/version", stored).unwrap();
    zip.write_all(b"3\n").unwrap();
    zip.finish().unwrap().into_inner()
}

fn workflow(ds: &Path, frame: &str, action: &str, user: &str, extra: &[&str]) -> Output {
    let mut args = vec!["workflow", ds.to_str().unwrap(), frame, action, "--user", user];
    args.extend_from_slice(extra);
    run(&args)
}

fn frame_names(ds: &Path) -> Vec<String> {
    let d = rgbt_label::dataset::Dataset::open(ds).unwrap();
    d.frames().iter().map(|f| f.name.clone()).collect()
}

fn ok(out: &Output) -> String {
    assert!(out.status.success(), "failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn fails_naming(out: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "expected failure, got success: {err}");
    assert!(err.contains(needle), "error should mention {needle:?}: {err}");
    assert!(!err.contains("panicked"), "{err}");
}

/// A generated MFNet-layout dataset: `images/` (RGB + thermal in alpha), `labels/` with the nine
/// classes, and `test.txt`.
fn mfnet_like_dataset(root: &Path, frames: usize) {
    use rgbt_label::base::raster::{self, Plane};
    fs::create_dir_all(root.join("images")).unwrap();
    fs::create_dir_all(root.join("labels")).unwrap();
    let (w, h) = (40u32, 30u32);
    let mut names = Vec::new();
    for i in 0..frames {
        let name = format!("{:05}D", i + 1);
        let rgba: Vec<u8> =
            (0..w * h).flat_map(|p| [(p % 251) as u8, (p * 7 % 253) as u8, 90, (p % 97) as u8]).collect();
        raster::save_rgba8(&root.join(format!("images/{name}.png")), w, h, &rgba).unwrap();
        let labels: Vec<u8> = (0..w * h).map(|p| ((p % w) / 5 + i as u32) as u8 % 9).collect();
        raster::save_labels(&root.join(format!("labels/{name}.png")), &Plane::from_pixels(w, h, labels).unwrap())
            .unwrap();
        names.push(name);
    }
    fs::write(root.join("test.txt"), names.join("\n")).unwrap();
}

/// A small rig: RGB 96x64 (pinhole), thermal 48x32 fisheye 3 cm to the side; its calibration file.
fn small_rig(dir: &Path) -> PathBuf {
    let calib = serde_json::json!({
        "rgb": {"K": [[80, 0, 47.5], [0, 80, 31.5], [0, 0, 1]], "distortion_model": "none", "size": [96, 64]},
        "thermal": {"K": [[40, 0, 23.5], [0, 40, 15.5], [0, 0, 1]], "distortion_model": "fisheye",
                    "D": [0.02, -0.01, 0.0, 0.0], "size": [48, 32]},
        "thermal_from_rgb": {"R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "t": [-0.03, 0.0, 0.0]},
        "depth_scale": 1000, "pixel_convention": "opencv"
    });
    let path = dir.join("rig.json");
    fs::write(&path, calib.to_string()).unwrap();
    path
}

/// The registration demo as `synth-rig` writes it: `frames` captures of align::scene's rig
/// (320 x 180 RGB, 160 x 128 fisheye thermal), native thermal and depth, no registered thermal yet,
/// calibration.json at the root; none slipped.
fn native_dataset(dir: &Path, frames: usize) -> rgbt_label::align::scene::Scene {
    let frames = frames.to_string();
    let args =
        ["synth-rig", dir.to_str().unwrap(), "--frames", &frames, "--width", "320", "--height", "180", "--slipped"];
    let out = run(&args);
    ok(&out);
    rgbt_label::align::scene::render((320, 180))
}

/// Capture pairs of a board rendered with a known rig, as `synth-calibration` writes them.
fn synth_captures(dir: &Path, views: usize, extra: &[&str]) {
    let views = views.to_string();
    let mut args = vec!["synth-calibration", dir.to_str().unwrap(), "--views", &views];
    args.extend_from_slice(extra);
    let out = run(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}
