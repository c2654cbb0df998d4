//! CLI end to end: `synth` and `info` on generated datasets, on PST900 and MFNet folders assembled
//! from `../shared/realdata/`, and on bad input.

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

fn workflow(ds: &Path, frame: &str, action: &str, user: &str, extra: &[&str]) -> Output {
    let mut args = vec!["workflow", ds.to_str().unwrap(), frame, action, "--user", user];
    args.extend_from_slice(extra);
    run(&args)
}

fn frame_names(ds: &Path) -> Vec<String> {
    let d = rgbt_label::dataset::Dataset::open(ds).unwrap();
    d.frames().iter().map(|f| f.name.clone()).collect()
}

#[test]
fn workflow_status_and_export_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds");
    synth(&ds, 4, 64, 48, 6);
    let names = frame_names(&ds);
    let status = |ds: &Path| -> Value {
        let out = run(&["status", ds.to_str().unwrap(), "--json"]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let s = status(&ds);
    assert_eq!(s["states"]["submitted"], 4, "labelled frames without review wait for verification");
    assert_eq!(s["frames"], 4);

    // A refused transition exits non-zero and says why.
    let out = workflow(&ds, &names[0], "resubmit", "ann", &[]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot resubmit a frame that is submitted"));
    let out = workflow(&ds, &names[0], "reject", "ver", &[]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("at least one open issue"));
    let out = workflow(&ds, &names[0], "verify", "ann", &["--role", "annotator"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("a annotator cannot verify"));

    assert!(workflow(&ds, &names[0], "verify", "ver", &["--note", "fine"]).status.success());
    let spec = "missed_artifact@10,12,8,6:4:randy behind the pipe";
    assert!(workflow(&ds, &format!("train/{}", names[1]), "reject", "ver", &["--issue", spec]).status.success());
    assert!(workflow(&ds, &names[1], "resubmit", "ann", &[]).status.success());
    assert!(workflow(&ds, &names[2], "verify", "ver", &[]).status.success());

    let s = status(&ds);
    assert_eq!(s["states"]["verified"], 2);
    assert_eq!(s["states"]["relabeled"], 1);
    assert_eq!(s["states"]["submitted"], 1);
    assert_eq!(s["open_issues"], 1);
    assert_eq!(s["per_verifier"]["ver"]["verified"], 2);
    assert_eq!(s["per_verifier"]["ver"]["rejected"], 1);

    // The sidecar is pretty, versioned and names the issue.
    let sidecar = fs::read_to_string(ds.join(format!("train/review/{}.json", names[1]))).unwrap();
    let v: Value = serde_json::from_str(&sidecar).unwrap();
    assert_eq!(v["schema"], 1);
    assert_eq!(v["issues"][0]["kind"], "missed_artifact");
    assert_eq!(v["issues"][0]["class"], 4);
    assert_eq!(v["issues"][0]["region"]["box"]["w"], 8.0);
    assert_eq!(v["history"].as_array().unwrap().len(), 2);

    // Changing a verified label downgrades it, never silently.
    let label = ds.join(format!("train/labels/{}.png", names[0]));
    rgbt_label::base::raster::save_gray8(&label, &rgbt_label::base::raster::Plane::filled(64, 48, 2)).unwrap();
    let s = status(&ds);
    assert_eq!(s["states"]["verified"], 1);
    assert_eq!(s["changed_after_verification"], 1);

    let out_dir = dir.path().join("clean");
    let out = run(&["export", ds.to_str().unwrap(), out_dir.to_str().unwrap(), "--only", "verified"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let manifest: Value = serde_json::from_str(&fs::read_to_string(out_dir.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["frames"].as_array().unwrap().len(), 1);
    assert_eq!(manifest["frames"][0]["name"], names[2].as_str());
    assert_eq!(manifest["frames"][0]["files"].as_array().unwrap().len(), 5);
    let exported = info_json(&out_dir, &["--decode"]);
    assert_eq!(exported["frames"], 1);
    assert_eq!(exported["problems"].as_array().unwrap().len(), 0);
    // Export refuses to write into a non-empty folder.
    assert!(!run(&["export", ds.to_str().unwrap(), out_dir.to_str().unwrap()]).status.success());
}

#[test]
fn two_processes_racing_for_one_frame_exactly_one_wins() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds");
    synth(&ds, 8, 32, 32, 7);
    // Unlabelled frames, so `start` is allowed for both racers.
    for f in walk(&ds.join("train/labels")).into_iter().chain(walk(&ds.join("test/labels"))) {
        fs::remove_file(f).unwrap();
    }
    for name in frame_names(&ds) {
        let spawn = |user: &str| {
            bin()
                .args(["workflow", ds.to_str().unwrap(), &name, "start", "--user", user])
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        };
        let (a, b) = (spawn("alice"), spawn("bob"));
        let (ra, rb) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
        let wins = [ra.status.success(), rb.status.success()].iter().filter(|w| **w).count();
        assert_eq!(
            wins,
            1,
            "{name}: {} / {}",
            String::from_utf8_lossy(&ra.stderr),
            String::from_utf8_lossy(&rb.stderr)
        );
        let sidecar = ds.join(format!(
            "{}/review/{name}.json",
            if fs::metadata(ds.join(format!("train/rgb/{name}.png"))).is_ok() { "train" } else { "test" }
        ));
        let v: Value = serde_json::from_str(&fs::read_to_string(sidecar).unwrap()).unwrap();
        assert_eq!(v["history"].as_array().unwrap().len(), 1, "one start recorded");
        assert_eq!(v["state"], "in_progress");
    }
}

/// The property the review trail rests on: any sequence of workflow actions by several users,
/// each process killed at a random moment (before, during or after its write), leaves the sidecar
/// parseable, every recorded transition one the table allows, by a named user in the action's
/// role, no lease of a killed process that blocks the next user, and no temp file once the dataset
/// is opened again. The sequence and the kill moments come from a fixed seed.
#[test]
fn random_multi_user_actions_with_kills_leave_an_attributable_trail_the_table_allows() {
    use rand::{Rng, SeedableRng};
    use rgbt_label::workflow::{FrameState, next_state};
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds");
    synth(&ds, 1, 32, 32, 8);
    let name = frame_names(&ds).remove(0);
    let review = ds.join("train/review");
    let sidecar = review.join(format!("{name}.json"));
    let actions = ["start", "submit", "resubmit", "verify", "reject", "reopen"];
    let users = ["ann", "bob", "ver", "vic"];
    let args_of = |action: &'static str, user: &'static str| {
        let mut args = vec!["workflow", ds.to_str().unwrap(), name.as_str(), action, "--user", user];
        if matches!(action, "reject" | "reopen") {
            args.extend(["--issue", "boundary@3,3::edge"]);
        }
        args
    };
    // One action run to the end measures a process's life, so the kills below span all of it.
    let started = std::time::Instant::now();
    ok(&run(&args_of("reject", "ver")));
    let life_us = started.elapsed().as_micros() as u64;
    let mut rng = rand::rngs::SmallRng::seed_from_u64(0x2026_1216);
    let (mut finished, mut killed) = (1usize, 0usize);
    for step in 0..60 {
        let (action, user) = (actions[rng.random_range(0..actions.len())], users[rng.random_range(0..users.len())]);
        let kill_after_us = if rng.random_bool(0.5) { Some(rng.random_range(0..life_us * 3 / 2 + 1)) } else { None };
        let mut child = bin()
            .args(args_of(action, user))
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        if let Some(us) = kill_after_us {
            std::thread::sleep(std::time::Duration::from_micros(us));
            let _ = child.kill();
        }
        let out = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        match (out.status.success(), out.status.code()) {
            (true, _) => finished += 1,
            (false, None) => killed += 1,
            // A refusal is fine (wrong state, self-verify), but never a lease left by a dead process.
            (false, Some(_)) => assert!(!stderr.contains("locked by"), "step {step}: {action} by {user}: {stderr}"),
        }
        let record = rgbt_label::workflow::read_sidecar(&sidecar)
            .unwrap_or_else(|e| panic!("step {step}: broken sidecar after {action} by {user}: {e}"))
            .expect("the first action wrote the sidecar");
        let mut state = FrameState::Submitted; // synth frames come labelled
        for (i, entry) in record.history.iter().enumerate() {
            assert!(users.contains(&entry.user.as_str()), "entry {i} by {:?}", entry.user);
            assert_eq!(entry.role, entry.action.role(), "entry {i}: {:?} in role {:?}", entry.action, entry.role);
            let next = next_state(state, entry.action, entry.role, 1);
            assert!(
                matches!(next, Ok(s) if s == entry.state),
                "entry {i}: {:?} from {state:?}: {next:?}",
                entry.action
            );
            state = entry.state;
        }
        assert_eq!(record.state, state, "the record's state is its history's last");
    }
    // Opening the dataset again sweeps what killed writers left behind.
    ok(&run(&["status", ds.to_str().unwrap()]));
    let leftovers: Vec<_> = fs::read_dir(&review)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temp files left: {leftovers:?}");
    assert!(killed > 5 && finished > 5, "{killed} killed, {finished} finished: the kills did not span the runs");
    println!("{finished} finished, {killed} killed of 61 actions; trail intact");
}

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

/// Capture pairs of a board rendered with a known rig, as `synth-calibration` writes them.
fn synth_captures(dir: &Path, views: usize, extra: &[&str]) {
    let views = views.to_string();
    let mut args = vec!["synth-calibration", dir.to_str().unwrap(), "--views", &views];
    args.extend_from_slice(extra);
    let out = run(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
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
