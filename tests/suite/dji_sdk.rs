//! DJI's Thermal SDK loaded at run time (`--dji-sdk`, `RGBT_LABEL_DJI_SDK`): DJI's library is
//! closed and not redistributable, so a stand-in with the same functions
//! (`tests/fixtures/fake_dirp.c`, compiled here with `cc`) converts counts by a known formula in
//! which each measurement parameter shows. R-JPEGs are made by `thermal::synth::dji_rjpeg`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use rgbt_label::thermal::synth;

/// The stand-in's °C of a count with the file's parameters.
fn fake_celsius(count: u16) -> f32 {
    (count as f64 / 100.0 - 273.15) as f32
}

/// Compiles the stand-in libdirp with `defines` into a folder kept for the test run.
fn fake_library(defines: &[&str]) -> PathBuf {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    let dir = DIR.get_or_init(|| tempfile::tempdir().unwrap());
    let name = if defines.is_empty() { "plain".to_owned() } else { defines.join("_").to_lowercase() };
    let folder = dir.path().join(name);
    let lib = folder.join("libdirp.so");
    if !lib.exists() {
        std::fs::create_dir_all(&folder).unwrap();
        let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/fake_dirp.c");
        let mut cc = Command::new("cc");
        cc.args(["-shared", "-fPIC", "-O1", "-o"]).arg(&lib).arg(&source);
        for d in defines {
            cc.arg(format!("-D{d}"));
        }
        let out = cc.output().expect("cc (the C compiler Rust links with) runs");
        assert!(out.status.success(), "cc: {}", String::from_utf8_lossy(&out.stderr));
    }
    lib
}

/// A 40x32 DJI R-JPEG with counts 29000 + 3 (x + y) (about 16.85-19.16 °C by the stand-in).
fn rjpeg(dir: &Path, name: &str) -> (PathBuf, Vec<u16>) {
    let (w, h) = (40u32, 32u32);
    let counts: Vec<u16> = (0..w * h).map(|i| 29_000 + 3 * ((i % w) + (i / w)) as u16).collect();
    let path = dir.join(name);
    std::fs::write(&path, synth::dji_rjpeg(w, h, &counts, 1000, "DJI", "ZH20T")).unwrap();
    (path, counts)
}

fn rgbt(args: &[&str], sdk_env: Option<&Path>) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_rgbt-label"));
    cmd.args(args).env_remove("RGBT_LABEL_DJI_SDK");
    if let Some(p) = sdk_env {
        cmd.env("RGBT_LABEL_DJI_SDK", p);
    }
    cmd.output().unwrap()
}

fn json_of(out: &Output) -> serde_json::Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn thermal_info_gives_djis_temperatures_with_the_library_and_says_why_not_without() {
    let dir = tempfile::tempdir().unwrap();
    let (file, counts) = rjpeg(dir.path(), "DJI_0001_R.JPG");
    let file = file.to_str().unwrap();
    let lib = fake_library(&[]);
    let lib_s = lib.to_str().unwrap();
    let (lo, hi) = (*counts.iter().min().unwrap(), *counts.iter().max().unwrap());

    // Without DJI's library: raw counts, and where to point at it.
    let v = json_of(&rgbt(&["thermal-info", "--json", file], None));
    assert!(v["celsius"].is_null());
    assert_eq!((v["raw"]["min"].as_u64(), v["raw"]["max"].as_u64()), (Some(lo as u64), Some(hi as u64)));
    let why = v["no_celsius"].as_str().unwrap();
    assert!(why.contains("--dji-sdk") && why.contains("RGBT_LABEL_DJI_SDK"), "{why}");

    // With it (the option, the SDK's folder, or the environment): the stand-in's °C.
    for (args, env) in [
        (vec!["thermal-info", "--json", "--dji-sdk", lib_s, file], None),
        (vec!["--dji-sdk", lib.parent().unwrap().to_str().unwrap(), "thermal-info", "--json", file], None),
        (vec!["thermal-info", "--json", file], Some(lib.as_path())),
    ] {
        let v = json_of(&rgbt(&args, env));
        assert!(v["no_celsius"].is_null(), "{v}");
        let (min, max) = (v["celsius"]["min"].as_f64().unwrap(), v["celsius"]["max"].as_f64().unwrap());
        assert!((min as f32 - fake_celsius(lo)).abs() < 1e-3 && (max as f32 - fake_celsius(hi)).abs() < 1e-3, "{v}");
        let params = &v["dji_sdk"]["file_params"];
        assert_eq!(params["distance_m"].as_f64(), Some(5.0), "{v}");
        assert_eq!(params["emissivity"].as_f64(), Some(1.0));
        assert!(v["dji_sdk"]["library"].as_str().unwrap().ends_with("libdirp.so"));
    }

    // Object parameters go to DJI's library: emissivity 0.9 adds 1 °C in the stand-in.
    let v = json_of(&rgbt(&["thermal-info", "--json", "--dji-sdk", lib_s, "--emissivity", "0.9", file], None));
    let min = v["celsius"]["min"].as_f64().unwrap() as f32;
    assert!((min - (fake_celsius(lo) + 1.0)).abs() < 1e-3, "{v}");
    // Outside DJI's ranges: refused with the range, not passed on.
    let out = rgbt(&["thermal-info", "--dji-sdk", lib_s, "--distance", "30", file], None);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("DJI_0001_R.JPG") && err.contains("1-25 m"), "{err}");
}

#[test]
fn thermal_export_writes_djis_temperatures_pixel_for_pixel() {
    let dir = tempfile::tempdir().unwrap();
    let (file, counts) = rjpeg(dir.path(), "DJI_0002_R.JPG");
    let npy = dir.path().join("c.npy");
    let lib = fake_library(&[]);
    let out = rgbt(
        &[
            "thermal-export",
            "--dji-sdk",
            lib.to_str().unwrap(),
            file.to_str().unwrap(),
            "--celsius",
            npy.to_str().unwrap(),
            "--reflected",
            "123",
        ],
        None,
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (_, celsius) = crate::common::read_npy(&npy);
    assert_eq!(celsius.len(), counts.len());
    for (c, &n) in celsius.iter().zip(&counts) {
        // Reflected 123 °C instead of 23: +1 °C in the stand-in.
        assert!((c - (fake_celsius(n) + 1.0)).abs() < 1e-3, "{c} for count {n}");
    }
}

#[test]
fn import_thermal_writes_djis_temperatures_as_centikelvin() {
    let dir = tempfile::tempdir().unwrap();
    let cams = dir.path().join("flight");
    std::fs::create_dir(&cams).unwrap();
    let (_, counts) = rjpeg(&cams, "DJI_0003_R.JPG");
    let out_dir = dir.path().join("out");
    let lib = fake_library(&[]);
    let out = rgbt(
        &["import-thermal", "--dji-sdk", lib.to_str().unwrap(), cams.to_str().unwrap(), out_dir.to_str().unwrap()],
        None,
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // The stand-in's °C of count n is n / 100 - 273.15: centi-kelvin gives the count back.
    let ck = rgbt_label::base::raster::read_gray16(&out_dir.join("train/thermal_celsius/DJI_0003_R.png")).unwrap();
    assert_eq!(ck.size(), (40, 32));
    assert_eq!(ck.pixels(), counts.as_slice());
    // Without the library the same folder imports raw counts and no temperatures.
    let plain = dir.path().join("plain");
    let out = rgbt(&["import-thermal", cams.to_str().unwrap(), plain.to_str().unwrap()], None);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(plain.join("train/thermal_raw/DJI_0003_R.png").exists());
    assert!(!plain.join("train/thermal_celsius").exists());
}

#[test]
fn a_wrong_library_fails_the_command_with_the_path_and_the_call_named() {
    let dir = tempfile::tempdir().unwrap();
    let (file, _) = rjpeg(dir.path(), "DJI_0004_R.JPG");
    let file = file.to_str().unwrap();
    let run = |lib: &Path| {
        let out = rgbt(&["thermal-info", "--dji-sdk", lib.to_str().unwrap(), file], None);
        assert!(!out.status.success());
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let e = run(Path::new("/nonexistent/dji_thermal_sdk"));
    assert!(e.contains("--dji-sdk") && e.contains("/nonexistent/dji_thermal_sdk"), "{e}");
    let e = run(&fake_library(&["NO_MEASURE"]));
    assert!(e.contains("no function dirp_measure_ex"), "{e}");
    let e = run(&fake_library(&["FAIL_CREATE"]));
    assert!(e.contains("DJI_0004_R.JPG") && e.contains("dirp_create_from_rjpeg returned -7"), "{e}");
    let e = run(&fake_library(&["NOISY"]));
    assert!(e.contains("cannot be kept per count"), "{e}");
    // The environment's library, broken, leaves the counts readable and says why there is no °C.
    let v = json_of(&rgbt(&["thermal-info", "--json", file], Some(&fake_library(&["NO_MEASURE"]))));
    let why = v["no_celsius"].as_str().unwrap();
    assert!(why.contains("does not load") && why.contains("dirp_measure_ex"), "{why}");
}

/// The Thermal camera window (F6) of a DJI flight folder: raw counts and the reason, then DJI's
/// library chosen there gives the frame °C, object parameters go to it, and it is remembered.
#[cfg(feature = "gui")]
#[test]
fn the_thermal_camera_window_chooses_djis_library_and_the_frame_gets_its_temperatures() {
    use egui::Key;
    use egui_kittest::kittest::Queryable;
    use rgbt_label::app::camera_settings::CameraIntent;
    use rgbt_label::thermal::ObjectOverrides;

    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("flight");
    std::fs::create_dir(&root).unwrap();
    let (_, counts) = rjpeg(&root, "DJI_0005_R.JPG");
    rjpeg(&root, "DJI_0006_R.JPG");
    let f = crate::common::gui::Fixture { config: dir.path().join("config/settings.json"), root, _dir: dir };
    let mut h = crate::common::gui::harness_sized(
        &f,
        "tester",
        rgbt_label::workflow::Role::Annotator,
        egui::Vec2::new(1500.0, 1400.0),
    );
    assert_eq!(h.state().workbench().unwrap().dataset().format(), rgbt_label::dataset::Format::Camera);
    assert!(!h.state().current_has_celsius(), "no DJI library yet");
    h.key_press(Key::F6);
    h.run_steps(2);
    assert!(h.query_by_label("DJI Thermal SDK").is_some());
    assert!(h.query_by_label_contains("choose its libdirp here").is_some());

    let lib = fake_library(&[]);
    h.state_mut().apply_camera_intent(CameraIntent::UseDjiSdk(Some(lib.clone())));
    h.run_steps(3);
    assert!(h.state().status().contains("now come from"), "{}", h.state().status());
    assert_eq!(h.state().settings().dji_sdk.as_deref(), Some(lib.as_path()));
    assert!(h.state().current_has_celsius());
    let table = h.state().workbench().unwrap().current().unwrap().data().celsius.clone().unwrap();
    assert!((table.get(counts[0]) - fake_celsius(counts[0])).abs() < 1e-3);
    assert!(h.query_by_label_contains("°C come from DJI's library").is_some());
    // DJI's parameters are shown (no air row: DJI takes none); an emissivity override reaches it.
    assert!(h.query_by_label("emissivity").is_some() && h.query_by_label("air").is_none());
    h.state_mut()
        .apply_camera_intent(CameraIntent::SaveObject(ObjectOverrides { emissivity: Some(0.9), ..Default::default() }));
    h.run_steps(2);
    let table = h.state().workbench().unwrap().current().unwrap().data().celsius.clone().unwrap();
    assert!((table.get(counts[0]) - (fake_celsius(counts[0]) + 1.0)).abs() < 1e-3);

    // A path that is not DJI's library is refused and the one in use kept.
    h.state_mut().apply_camera_intent(CameraIntent::UseDjiSdk(Some(lib.parent().unwrap().join("missing.so"))));
    h.run_steps(2);
    assert!(h.state().status().contains("not used"), "{}", h.state().status());
    assert!(h.state().current_has_celsius());
    // Stop using it: raw counts again (and the process-wide choice is cleared for other tests).
    h.state_mut().apply_camera_intent(CameraIntent::UseDjiSdk(None));
    h.run_steps(2);
    assert!(!h.state().current_has_celsius());
    assert_eq!(h.state().settings().dji_sdk, None);
}
