//! `rgbt-label train` end to end with the real PyTorch trainer (issue #32): MFNet trained from
//! random values on a generated dataset whose frames were verified through the workflow, the
//! held-out mIoU rising above the initial weights'; train/serve parity (the trained checkpoint's
//! logits from rgbt-label's own inference equal PyTorch's); resuming; two processes under torchrun;
//! and the refusals (no Python, no verified frame, CUDA without a GPU).
//!
//! Needs a Python with the trainer's packages (`RGBT_LABEL_PYTHON`, made by trainer/venv.sh, which
//! .ci/run runs); where it is absent the tests say so and pass, except under CI, where they fail.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use crate::common::read_npy;

fn rgbt(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rgbt-label")).args(args).output().unwrap()
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// The trainer's Python, or `None` (with the reason printed) where it is not set up.
fn python() -> Option<PathBuf> {
    match std::env::var_os("RGBT_LABEL_PYTHON").map(PathBuf::from) {
        Some(p) => Some(p),
        None if std::env::var_os("CI").is_some() => {
            panic!("RGBT_LABEL_PYTHON is not set under CI: .ci/run must make the trainer's venv (trainer/venv.sh)")
        }
        None => {
            println!("skipped: RGBT_LABEL_PYTHON is not set (run trainer/venv.sh and export what it prints)");
            None
        }
    }
}

/// A generated dataset with every frame verified by "vera" through the workflow command.
fn verified_dataset(dir: &Path, frames: usize) -> PathBuf {
    verified_dataset_sized(dir, frames, (160, 120))
}

/// [`verified_dataset`] with frames of `(width, height)`.
fn verified_dataset_sized(dir: &Path, frames: usize, (width, height): (u32, u32)) -> PathBuf {
    let ds = dir.join("ds");
    rgbt_label::dataset::synth::generate(
        &ds,
        &rgbt_label::dataset::synth::SynthOptions { frames, width, height, seed: 4 },
    )
    .unwrap();
    let d = rgbt_label::dataset::Dataset::open(&ds).unwrap();
    for f in d.frames() {
        let o = rgbt(&["workflow", ds.to_str().unwrap(), &f.name, "verify", "--user", "vera"]);
        assert!(o.status.success(), "{}", text(&o));
    }
    ds
}

fn metrics(run: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn train(ds: &Path, run: &Path, py: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "train",
        ds.to_str().unwrap(),
        "--arch",
        "mfnet",
        "--out",
        run.to_str().unwrap(),
        "--batch",
        "3",
        "--python",
        py.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    rgbt(&args)
}

#[test]
fn mfnet_trained_on_verified_frames_beats_its_initial_weights_and_serves_the_same_logits() {
    let Some(py) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let ds = verified_dataset(dir.path(), 10);
    let run = dir.path().join("run");
    // Two epochs, then the same command with three: it resumes at epoch 3.
    let o = train(&ds, &run, &py, &["--epochs", "2"]);
    assert!(o.status.success(), "{}", text(&o));
    let o = train(&ds, &run, &py, &["--epochs", "3"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("resuming"), "{}", text(&o));
    let m = metrics(&run);
    let epochs: Vec<u64> = m.iter().map(|e| e["epoch"].as_u64().unwrap()).collect();
    assert_eq!(epochs, vec![0, 1, 2, 3], "every epoch once, epoch 0 the initial weights");
    let initial = m[0]["val_miou"].as_f64().unwrap();
    let best = m.iter().map(|e| e["val_miou"].as_f64().unwrap()).fold(f64::MIN, f64::max);
    assert!(best > initial + 0.1, "held-out mIoU {initial} -> {best}");
    // The recipe names every frame with its label hash; the held-out ones never trained.
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("run.json")).unwrap()).unwrap();
    let frames = record["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 10);
    assert!(frames.iter().all(|f| f["label_sha256"].as_str().is_some_and(|h| h.len() == 64)));
    let held: Vec<&str> =
        frames.iter().filter(|f| f["role"] == "held-out").map(|f| f["name"].as_str().unwrap()).collect();
    assert_eq!(held.len(), 2);
    let spec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("spec.json")).unwrap()).unwrap();
    assert!(spec["train"].as_array().unwrap().iter().all(|n| !held.contains(&n.as_str().unwrap())));

    // Train/serve parity on a held-out frame: rgbt-label's inference (tract) of model_best.pth
    // against the trainer's own PyTorch forward on the cached input.
    let weights = run.join("model_best.pth");
    let d = rgbt_label::dataset::Dataset::open(&ds).unwrap();
    let entry = &d.frames()[d.find(held[0]).unwrap()];
    let logits = dir.path().join("logits.npy");
    let o = rgbt(&[
        "infer",
        "--arch",
        "mfnet",
        "--weights",
        weights.to_str().unwrap(),
        "--rgb",
        entry.rgb().as_ref().unwrap().to_str().unwrap(),
        "--thermal",
        entry.thermal().as_ref().unwrap().to_str().unwrap(),
        "--out",
        dir.path().join("pred.png").to_str().unwrap(),
        "--logits",
        logits.to_str().unwrap(),
        "--backend",
        "tract",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let (_, ours) = read_npy(&logits);
    let theirs_path = dir.path().join("torch.npy");
    let script = format!(
        "import numpy as np, torch\n\
         from PIL import Image\n\
         from rgbt_trainer.models import MFNet\n\
         m = MFNet(5); m.load_state_dict(torch.load({w:?}, weights_only=True)); m.eval()\n\
         x = torch.from_numpy(np.asarray(Image.open({i:?}), dtype=np.float32).copy()).permute(2, 0, 1)[None] / 255\n\
         with torch.no_grad(): y = m(x)[0].numpy().astype(np.float32)\n\
         np.save({o:?}, y)\n",
        w = weights.to_str().unwrap(),
        i = run.join(format!("cache/{}.input.png", held[0])).to_str().unwrap(),
        o = theirs_path.to_str().unwrap(),
    );
    let o = Command::new(&py).args(["-c", &script]).env("PYTHONPATH", run.join("trainer")).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let (_, theirs) = read_npy(&theirs_path);
    assert_eq!(ours.len(), theirs.len());
    let scale = theirs.iter().fold(0f32, |a, v| a.max(v.abs())).max(1e-6);
    let worst = ours.iter().zip(&theirs).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max) / scale;
    assert!(worst <= 1e-4, "max difference {worst} of the largest logit");
}

#[test]
fn two_processes_under_torchrun_write_a_checkpoint() {
    let Some(py) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let ds = verified_dataset(dir.path(), 4);
    let run = dir.path().join("run");
    let o = train(&ds, &run, &py, &["--epochs", "1", "--nproc", "2"]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(metrics(&run).len(), 2);
    assert!(run.join("model_best.pth").exists());
}

#[test]
fn what_cannot_train_is_refused_with_the_reason_and_leaves_the_dataset_alone() {
    let dir = tempfile::tempdir().unwrap();
    // No Python there: the check names it and the pip command.
    let missing = dir.path().join("no-python");
    let o = rgbt(&["train", "--check", "--python", missing.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(text(&o).contains("no-python") && text(&o).contains("pip install torch=="), "{}", text(&o));
    let Some(py) = python() else { return };
    // No verified frame (a fresh synthetic dataset's frames are submitted).
    let ds = dir.path().join("fresh");
    rgbt_label::dataset::synth::generate(
        &ds,
        &rgbt_label::dataset::synth::SynthOptions { frames: 3, width: 64, height: 48, seed: 2 },
    )
    .unwrap();
    let run = dir.path().join("run");
    let o = train(&ds, &run, &py, &["--epochs", "1"]);
    assert!(!o.status.success());
    assert!(text(&o).contains("no frame to train on"), "{}", text(&o));
    assert!(!run.join("model_best.pth").exists());
    // CUDA asked for on a machine without a GPU (skipped where PyTorch sees one).
    let check = rgbt(&["train", "--check", "--json", "--python", py.to_str().unwrap()]);
    let report: serde_json::Value = serde_json::from_slice(&check.stdout).unwrap();
    if report["cuda_devices"] == 0 {
        let o = train(&ds, &run, &py, &["--device", "cuda"]);
        assert!(!o.status.success());
        assert!(text(&o).contains("sees no CUDA GPU"), "{}", text(&o));
    }
    // A checkpoint of another architecture as the initial weights: the trainer names the mismatch
    // and no model_best.pth appears.
    let verified = verified_dataset(&dir.path().join("v"), 3);
    let mfnet = dir.path().join("mfnet.pth");
    let script = format!(
        "import torch\nfrom rgbt_trainer.models import MFNet\ntorch.save(MFNet(5).state_dict(), {:?})\n",
        mfnet.to_str().unwrap()
    );
    let trainer = Path::new(env!("CARGO_MANIFEST_DIR")).join("trainer");
    let o = Command::new(&py).args(["-c", &script]).env("PYTHONPATH", &trainer).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let run = dir.path().join("run-other");
    let args = ["train", verified.to_str().unwrap(), "--arch", "pstnet", "--out", run.to_str().unwrap()];
    let o = rgbt(&[&args[..], &["--init", mfnet.to_str().unwrap(), "--python", py.to_str().unwrap()]].concat());
    assert!(!o.status.success());
    assert!(text(&o).contains("is not a pstnet checkpoint"), "{}", text(&o));
    assert!(!run.join("model_best.pth").exists());
    // A Python without torch (the system's, where it has none): what is missing and the pip line.
    let bare = Command::new("python3").args(["-c", "import torch"]).output();
    if bare.is_ok_and(|o| !o.status.success()) {
        let o = rgbt(&[&args[..], &["--python", "python3"]].concat());
        assert!(!o.status.success());
        assert!(text(&o).contains("lacks torch") && text(&o).contains("pip install"), "{}", text(&o));
    } else {
        println!("skipped the no-torch case: python3 here has torch (or there is no python3)");
    }
}

/// `train --arch mfnet --epochs 3` in the background, its stderr kept.
fn spawn_mfnet_run(ds: &Path, run: &Path, py: &Path) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_rgbt-label"))
        .args(["train", ds.to_str().unwrap(), "--arch", "mfnet", "--out", run.to_str().unwrap(), "--batch", "3"])
        .args(["--epochs", "3", "--python", py.to_str().unwrap()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits until `metrics.jsonl` holds `lines` scored epochs (epoch 0 included) while `child` runs.
fn wait_for_scored_epochs(run: &Path, child: &mut std::process::Child, lines: usize) {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(300);
    while !std::fs::read_to_string(run.join("metrics.jsonl")).is_ok_and(|t| t.lines().count() >= lines) {
        assert!(std::time::Instant::now() < deadline, "not {lines} scored epochs within 300 s");
        assert!(child.try_wait().unwrap().is_none(), "the run ended before it was interrupted");
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
}

#[test]
fn stopped_with_ctrl_c_it_resumes_where_it_stopped_and_every_epoch_appears_once() {
    let Some(py) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let ds = verified_dataset(dir.path(), 4);
    let run = dir.path().join("run");
    let mut child = spawn_mfnet_run(&ds, &run, &py);
    // Ctrl+C once the first epoch is scored (as a terminal sends SIGINT).
    wait_for_scored_epochs(&run, &mut child, 2);
    let status = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(status.success());
    let out = child.wait_with_output().unwrap();
    let said = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success() && said.contains("run the same command again to resume"), "{said}");
    assert!(run.join("model_best.pth").exists(), "the best so far is kept");
    // Resumed, then the trainer killed outright (SIGKILL, as the OOM killer or a cluster does) while
    // epoch 3 runs: a clear error, model_best.pth whole, and the same command resumes again.
    let mut child = spawn_mfnet_run(&ds, &run, &py);
    wait_for_scored_epochs(&run, &mut child, 3);
    let trainer = Command::new("pgrep").args(["-P", &child.id().to_string()]).output().unwrap();
    let pid = String::from_utf8_lossy(&trainer.stdout).lines().next().map(str::to_owned).expect("the trainer's pid");
    assert!(Command::new("kill").args(["-KILL", &pid]).status().unwrap().success());
    let out = child.wait_with_output().unwrap();
    let said = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success() && said.contains("SIGKILL") && said.contains("resumes"), "{said}");
    let d = rgbt_label::dataset::Dataset::open(&ds).unwrap();
    let entry = &d.frames()[0];
    let o = rgbt(&[
        "infer",
        "--arch",
        "mfnet",
        "--weights",
        run.join("model_best.pth").to_str().unwrap(),
        "--rgb",
        entry.rgb().as_ref().unwrap().to_str().unwrap(),
        "--thermal",
        entry.thermal().as_ref().unwrap().to_str().unwrap(),
        "--out",
        dir.path().join("p.png").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "model_best.pth loads after the kill: {}", text(&o));
    let o = train(&ds, &run, &py, &["--epochs", "3"]);
    assert!(o.status.success(), "{}", text(&o));
    let epochs: Vec<u64> = metrics(&run).iter().map(|e| e["epoch"].as_u64().unwrap()).collect();
    assert_eq!(epochs, vec![0, 1, 2, 3]);
}

#[test]
fn pstnet_fusion_stage_at_640x360_caches_the_frozen_rgb_stream_and_prelabel_loads_its_checkpoint() {
    let Some(py) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let ds = verified_dataset_sized(dir.path(), 3, (640, 360));
    let run = dir.path().join("run");
    let args = ["train", ds.to_str().unwrap(), "--arch", "pstnet", "--out", run.to_str().unwrap()];
    let o = rgbt(&[&args[..], &["--epochs", "1", "--batch", "2", "--python", py.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", text(&o));
    let said = text(&o);
    assert!(said.contains("RGB stream is frozen") && said.contains("computed once and cached"), "{said}");
    let epochs: Vec<u64> = metrics(&run).iter().map(|e| e["epoch"].as_u64().unwrap()).collect();
    assert_eq!(epochs, vec![0, 1]);
    assert_eq!(std::fs::read_dir(run.join("cache/rgb")).unwrap().count(), 4, "3 frames and the fingerprint");
    let weights = run.join("model_best.pth");
    let o = rgbt(&["prelabel", ds.to_str().unwrap(), "--arch", "pstnet", "--weights", weights.to_str().unwrap()]);
    let o2 = rgbt(&[
        "prelabel",
        ds.to_str().unwrap(),
        "--arch",
        "pstnet",
        "--weights",
        weights.to_str().unwrap(),
        "--verified-too",
        "--name",
        "fused",
    ]);
    assert!(o.status.success() && text(&o).contains("3 verified frame(s) left out"), "{}", text(&o));
    assert!(o2.status.success() && text(&o2).contains("3 frames predicted"), "{}", text(&o2));
}

#[test]
fn a_label_id_outside_the_class_set_is_refused_naming_the_file() {
    let Some(py) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let ds = verified_dataset(dir.path(), 4);
    let d = rgbt_label::dataset::Dataset::open(&ds).unwrap();
    let victim = d.frames()[1].label_path();
    let mut labels = rgbt_label::base::raster::read_gray8(&victim).unwrap();
    let width = labels.width() as usize;
    labels.pixels_mut()[3 * width + 3] = 7;
    rgbt_label::base::raster::save_gray8(&victim, &labels).unwrap();
    let run = dir.path().join("run");
    let o = train(&ds, &run, &py, &["--epochs", "1", "--frames", "submitted+verified"]);
    assert!(!o.status.success());
    let name = victim.file_name().unwrap().to_str().unwrap();
    assert!(text(&o).contains(name) && text(&o).contains('7'), "{}", text(&o));
    assert!(!run.join("model_best.pth").exists());
}
