//! A new annotator's first session, scripted against the real binary under Xvfb with xdotool: open
//! the bundled sample, change user, paint in the thermal pane, scribble, see the live prediction,
//! accept it, submit, switch to a verifier, verify, open model review. A screenshot is taken at
//! every step (into the test's folder, and copied to `target/session/` for a person to look at);
//! the test asserts on the files the session wrote (label, kept original, review history) and on
//! what the screenshots show.
//!
//! The app tells scripts where its widgets are through `RGBT_LABEL_WIDGET_MAP` (see
//! `src/app/widget_map.rs`). Needs Xvfb, ImageMagick's `import` and xdotool, as tests/suite/window.rs.

use std::path::Path;
use std::time::{Duration, Instant};

use crate::common::script::{Session, changed_in, copy_dir, map_when, widgets};
use crate::common::xvfb::{Xvfb, tools_present};
use rgbt_label::base::raster;

/// Screen position of image pixel `(x, y)` in a pane fitted to a `size` frame (the view after Fit).
fn in_pane(pane: [f32; 4], size: (u32, u32), x: i64, y: i64) -> (i32, i32) {
    let (w, h) = (pane[2] - pane[0], pane[3] - pane[1]);
    let zoom = (w / size.0 as f32).min(h / size.1 as f32);
    let (cx, cy) = ((pane[0] + pane[2]) / 2.0, (pane[1] + pane[3]) / 2.0);
    let sx = cx + (x as f32 + 0.5 - size.0 as f32 / 2.0) * zoom;
    let sy = cy + (y as f32 + 0.5 - size.1 as f32 / 2.0) * zoom;
    (sx.round() as i32, sy.round() as i32)
}

/// A pixel of `class` at least `margin` px inside its region.
fn inside(labels: &raster::Labels, class: u8, margin: i64) -> (i64, i64) {
    let (w, h) = (labels.width() as i64, labels.height() as i64);
    (margin..h - margin)
        .flat_map(|y| (margin..w - margin).map(move |x| (x, y)))
        .find(|&(x, y)| {
            (-margin..=margin).all(|d| labels.get(x + d, y) == Some(class) && labels.get(x, y + d) == Some(class))
        })
        .unwrap_or_else(|| panic!("no pixel {margin} px inside class {class}"))
}

#[test]
fn a_new_annotators_first_session_in_the_real_window() {
    if !tools_present() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let sample = dir.path().join("sample");
    copy_dir(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/sample"), &sample);
    let map_file = dir.path().join("widgets.json");
    let log = dir.path().join("app.log");
    let x = Xvfb::start();
    let mut app = x.app(
        &["open", sample.to_str().unwrap(), "--user", "newcomer"],
        &dir.path().join("config"),
        &log,
        &[("RGBT_LABEL_WIDGET_MAP", map_file.as_path())],
    );
    let (window, title) = x.window_titled(&mut app, &log, "sample", Duration::from_secs(90));
    let frame = title.rsplit(" — ").next().unwrap().trim_end_matches(" ●").to_owned();
    let d = rgbt_label::dataset::Dataset::open(&sample).unwrap();
    let entry = d.frames()[d.find(&frame).unwrap_or_else(|| panic!("title {title:?} names no frame"))].clone();
    let truth = raster::read_gray8(&entry.label_path()).unwrap();
    let size = truth.size();
    let mut s = Session { x: &x, window, map: map_file.clone(), shots: dir.path().join("shots"), taken: Vec::new() };
    std::fs::create_dir_all(&s.shots).unwrap();
    let m = widgets(&map_file, &["RGB pane", "Thermal pane", "Labels over RGB pane", "user name", "Verifier"]);
    let s_opened = s.shot("opened");

    // Change user: click the name field, replace the name, Enter.
    s.click_widget("user name");
    s.keys(&["ctrl+a"]);
    s.type_text("anna");
    s.keys(&["Return"]);
    s.shot("user-changed");

    // Paint a backpack stroke in the thermal pane, on background pixels of the ground truth.
    let clear = |x: i64, y: i64| (-14..=14).all(|d| truth.get(x + d, y) == Some(0) && truth.get(x, y + d) == Some(0));
    let bg = [(0.35, 0.5), (0.3, 0.4), (0.4, 0.6), (0.25, 0.55)]
        .iter()
        .map(|&(fx, fy)| ((fx * size.0 as f64) as i64, (fy * size.1 as f64) as i64))
        .find(|&(x, y)| clear(x, y))
        .unwrap_or_else(|| inside(&truth, 0, 14));
    s.keys(&["b", "2"]);
    let stroke: Vec<(i32, i32)> =
        (0..6).map(|i| in_pane(m["Thermal pane"].rect, size, bg.0 - 10 + 4 * i, bg.1)).collect();
    s.drag(&stroke);
    let painted = s.shot("painted-in-thermal");
    // The stroke shows in every pane, the labels pane included (one view, one label).
    let near = in_pane(m["Labels over RGB pane"].rect, size, bg.0, bg.1);
    let around = [near.0 as f32 - 30.0, near.1 as f32 - 12.0, near.0 as f32 + 30.0, near.1 as f32 + 12.0];
    assert!(changed_in(&s_opened, &painted, around) > 30, "the stroke is not in the labels pane");

    // Scribble background and the largest object, in the RGB pane; live training follows.
    let object = (1..=4u8).max_by_key(|&c| truth.pixels().iter().filter(|&&v| v == c).count()).unwrap();
    let inside_object = inside(&truth, object, 5);
    // Background strokes spread over the frame, as a person would scribble the floor, walls and ceiling.
    let spots: Vec<(i64, i64)> = [(0.15, 0.25), (0.5, 0.2), (0.85, 0.3), (0.2, 0.75), (0.6, 0.8), (0.9, 0.7)]
        .iter()
        .map(|&(fx, fy)| ((fx * size.0 as f64) as i64, (fy * size.1 as f64) as i64))
        .filter(|&(x, y)| (-12..=12).all(|d| truth.get(x + d, y) == Some(0) && truth.get(x, y + d) == Some(0)))
        .collect();
    assert!(spots.len() >= 3, "the sample frame has too little background: {spots:?}");
    let other_bg = spots[0];
    s.keys(&["s", "0"]);
    for &(x, y) in &spots {
        s.drag(&(0..5).map(|i| in_pane(m["RGB pane"].rect, size, x - 10 + 5 * i, y)).collect::<Vec<_>>());
    }
    let object_key = object.to_string();
    s.keys(&[object_key.as_str()]);
    s.drag(
        &(0..3)
            .map(|i| in_pane(m["RGB pane"].rect, size, inside_object.0 - 2 + 2 * i, inside_object.1))
            .collect::<Vec<_>>(),
    );
    // The first live prediction turns the prediction layer on over the label panes.
    let deadline = Instant::now() + Duration::from_secs(60);
    let predicted = loop {
        let img = s.shot("prediction");
        if changed_in(&painted, &img, m["Labels over RGB pane"].rect) > 2000 || Instant::now() > deadline {
            break img;
        }
        s.taken.pop();
    };
    assert!(
        changed_in(&painted, &predicted, m["Labels over RGB pane"].rect) > 2000,
        "no prediction appeared over the labels pane (see {})",
        s.shots.display()
    );

    // Accept it into the label, save and submit.
    s.keys(&["q"]);
    s.shot("accepted");
    s.keys(&["ctrl+Return"]);
    let sidecar = entry.sidecar_path();
    let wait_for = |what: &str, test: &dyn Fn(&serde_json::Value) -> bool| {
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            if let Some(v) = std::fs::read_to_string(&sidecar).ok().and_then(|t| serde_json::from_str(&t).ok())
                && test(&v)
            {
                return v;
            }
            assert!(Instant::now() < deadline, "{what} never reached {}", sidecar.display());
            std::thread::sleep(Duration::from_millis(200));
        }
    };
    wait_for("the submit", &|v| v["state"] == "submitted" && v["history"].to_string().contains("anna"));
    s.shot("submitted");
    let now = widgets(&map_file, &["RGB pane", "Thermal pane"]);
    assert_eq!(
        (now["RGB pane"].rect, now["Thermal pane"].rect),
        (m["RGB pane"].rect, m["Thermal pane"].rect),
        "the panes moved during the session"
    );

    // Another person verifies: new name, Verifier role, V.
    s.click_widget("user name");
    s.keys(&["ctrl+a"]);
    s.type_text("vera");
    s.keys(&["Return"]);
    s.click_widget("Verifier");
    s.shot("verifier");
    s.keys(&["v"]);
    let record = wait_for("the verify", &|v| v["state"] == "verified");
    s.shot("verified");

    // Model review opens over the panes.
    s.keys(&["F3"]);
    let review = s.shot("model-review");
    assert!(changed_in(&predicted, &review, [0.0, 0.0, 1600.0, 900.0]) > 20_000, "F3 showed nothing new");

    // What the session wrote: the label (changed, its first version kept) and the history.
    let history = record["history"].as_array().unwrap();
    let by =
        |action: &str| history.iter().find(|h| h["action"] == action).map(|h| (h["user"].clone(), h["role"].clone()));
    assert_eq!(by("submit"), Some(("anna".into(), "annotator".into())), "{history:?}");
    assert_eq!(by("verify"), Some(("vera".into(), "verifier".into())), "{history:?}");
    let saved = raster::read_gray8(&entry.label_path()).unwrap();
    assert_ne!(saved, truth, "the accepted prediction is in the label");
    assert_eq!(saved.get(inside_object.0, inside_object.1), Some(object), "the prediction kept the scribbled object");
    assert_eq!(saved.get(other_bg.0, other_bg.1), Some(0), "and the scribbled background");
    assert_eq!(raster::read_gray8(&entry.original_label_path()).unwrap(), truth, "the first version is kept");
    assert_eq!(s.taken.len(), 9);
    s.keep_shots("session");
    drop(app);
}

/// The tool windows driven through the widget map alone, as a lab's script would, on a 1280x720
/// and a 1920x1080 screen with fresh settings: the window takes the screen, the panes keep 400
/// pixels at 1280x720, and Calibration, Verify, Export, Import, Segment and Train each do their
/// job. Screenshots go to `target/tour-1280x720/` and `target/tour-1920x1080/`.
#[test]
fn the_tool_windows_driven_through_the_widget_map_at_1280x720_and_1920x1080() {
    if !tools_present() {
        return;
    }
    for (width, height) in [(1280, 720), (1920, 1080)] {
        tour(width, height);
    }
}

fn tour(width: u32, height: u32) {
    let long = Duration::from_secs(120);
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds");
    rgbt_label::dataset::synth::generate(
        &ds,
        &rgbt_label::dataset::synth::SynthOptions { frames: 3, width: 640, height: 360, seed: 5 },
    )
    .unwrap();
    let captures = dir.path().join("captures");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rgbt-label"))
        .args(["synth-calibration", captures.to_str().unwrap(), "--views", "6", "--synth-rig", "640x360"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let map_file = dir.path().join("widgets.json");
    let log = dir.path().join("app.log");
    let x = Xvfb::start_sized(width, height);
    let mut app = x.app(
        &["open", ds.to_str().unwrap(), "--user", "vera"],
        &dir.path().join("config"),
        &log,
        &[("RGBT_LABEL_WIDGET_MAP", map_file.as_path())],
    );
    let (window, title) = x.window_titled(&mut app, &log, "ds", Duration::from_secs(90));
    let frame = title.rsplit(" — ").next().unwrap().trim_end_matches(" ●").to_owned();
    let d = rgbt_label::dataset::Dataset::open(&ds).unwrap();
    let entry = d.frames()[d.find(&frame).unwrap_or_else(|| panic!("title {title:?} names no frame"))].clone();
    let truth = raster::read_gray8(&entry.label_path()).unwrap();
    // Straight into target/ (kept also when a step fails, to see where it stood).
    let shots = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("target/tour-{width}x{height}"));
    let _ = std::fs::remove_dir_all(&shots);
    std::fs::create_dir_all(&shots).unwrap();
    let mut s = Session { x: &x, window, map: map_file.clone(), shots, taken: Vec::new() };
    let screen = width as f32;
    // The window takes the screen (no window manager here to maximise it): the tools panel ends
    // at the screen's right edge, and every pane keeps 400 pixels.
    let m = map_when(&map_file, Duration::from_secs(60), "the panes on a fitted window", |m| {
        m.get("Dashboard").is_some_and(|w| w.rect[2] > screen - 300.0)
            && m.get("Thermal pane").is_some_and(|w| w.rect[2] > screen * 0.7)
    });
    let panes: Vec<f32> = m.iter().filter(|(k, _)| k.ends_with(" pane")).map(|(_, w)| w.rect[2] - w.rect[0]).collect();
    assert!(panes.len() == 4 && panes.iter().all(|&w| w >= 400.0), "{width}x{height}: panes {panes:?}");
    let opened = s.shot("opened");

    // Verify the frame as the verifier: the button says it can be pressed before it is.
    s.click_widget("Verifier");
    s.click_when_enabled("Verify (V)", long);
    let sidecar = entry.sidecar_path();
    let state_is = |want: &str| {
        std::fs::read_to_string(&sidecar)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .is_some_and(|v| v["state"] == want)
    };
    wait_until("the verify", long, || state_is("verified"));
    s.shot("verified");

    // Calibration: captures folder, Find corners, and the solution saved as the dataset's.
    let calibration = ds.join("calibration.json");
    let calibration_before = std::fs::read(&calibration).ok();
    s.keys(&["F5"]);
    s.fill("Calibrate rig/Captures:", captures.to_str().unwrap());
    s.click_widget("Calibrate rig/Find corners");
    s.click_when_enabled("Calibrate rig/Save as the dataset's calibration.json", long);
    wait_until("calibration.json", long, || std::fs::read(&calibration).ok() != calibration_before);
    rgbt_label::align::Calibration::read(&calibration).unwrap();
    s.shot("calibrated");
    // The window has the attention since the click in it: Esc closes it.
    s.keys(&["Escape"]);
    map_when(&map_file, long, "the Calibration window closed", |m| !m.contains_key("Calibrate rig/Find corners"));

    // Export the verified frame, then import it back: nothing changes, so nothing is written.
    let exported = dir.path().join("exported");
    s.keys(&["ctrl+e"]);
    s.fill("export-destination", exported.to_str().unwrap());
    s.click_when_enabled("Export labels/Export", long);
    wait_until("the export", long, || std::fs::read_dir(&exported).is_ok_and(|mut d| d.next().is_some()));
    s.shot("exported");
    s.keys(&["Escape"]);
    let label_before = std::fs::metadata(entry.label_path()).unwrap().modified().unwrap();
    s.keys(&["ctrl+i"]);
    s.fill("import-source", exported.to_str().unwrap());
    s.click_when_enabled("Import labels/Read and show the mapping", long);
    let m = map_when(&map_file, long, "the import plan", |m| m.contains_key("Import labels/Import 0 frame(s)"));
    assert!(!m["Import labels/Import 0 frame(s)"].enabled, "an import that changes nothing is not offered");
    s.shot("import-unchanged");
    s.keys(&["Escape"]);
    assert_eq!(std::fs::metadata(entry.label_path()).unwrap().modified().unwrap(), label_before);

    // Segment: the model pair chosen in the path dialog, a click on the largest object, Enter.
    let sam = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sam");
    s.click_widget("Segment (Shift+W)");
    for (button, file) in [("choose the encoder…", "sam_encoder.onnx"), ("choose the decoder…", "sam_decoder.onnx")]
    {
        s.click_widget(button);
        widgets(&map_file, &["Path dialog/Open"]);
        s.keys(&["ctrl+a"]);
        s.type_text(sam.join(file).to_str().unwrap());
        s.keys(&["Return"]);
        map_when(&map_file, long, "the path dialog closed", |m| !m.contains_key("Path dialog/Open"));
    }
    // Choosing the pair loads it: Commit / Drop appear.
    let m = widgets(&map_file, &["Commit (Enter)", "RGB pane"]);
    let object = (1..=4u8).max_by_key(|&c| truth.pixels().iter().filter(|&&v| v == c).count()).unwrap();
    let target = inside(&truth, object, 3);
    s.click(in_pane(m["RGB pane"].rect, truth.size(), target.0, target.1));
    s.click_when_enabled("Commit (Enter)", long);
    s.shot("segment-committed");

    // Train: scribble background and the object, Train now; the prediction shows over the labels.
    let before_train = s.shot("before-train");
    s.click_widget("Scribble (S)");
    let spots = [(0.1, 0.15), (0.9, 0.15), (0.1, 0.85), (0.9, 0.85)];
    s.keys(&["0"]);
    for (fx, fy) in spots {
        let (px, py) = ((fx * truth.width() as f64) as i64, (fy * truth.height() as f64) as i64);
        if truth.get(px, py) == Some(0) {
            s.drag(&(0..4).map(|i| in_pane(m["RGB pane"].rect, truth.size(), px - 6 + 4 * i, py)).collect::<Vec<_>>());
        }
    }
    s.keys(&[object.to_string().as_str()]);
    s.drag(
        &(0..3).map(|i| in_pane(m["RGB pane"].rect, truth.size(), target.0 - 2 + 2 * i, target.1)).collect::<Vec<_>>(),
    );
    s.keys(&["u"]);
    let deadline = Instant::now() + long;
    let trained = loop {
        let img = s.shot("trained");
        if changed_in(&before_train, &img, m["Labels over RGB pane"].rect) > 1000 || Instant::now() > deadline {
            break img;
        }
        s.taken.pop();
    };
    assert!(
        changed_in(&before_train, &trained, m["Labels over RGB pane"].rect) > 1000,
        "no prediction after Train now"
    );
    assert!(changed_in(&opened, &trained, [0.0, 0.0, screen, height as f32]) > 10_000);
    drop(app);
}

fn wait_until(what: &str, within: Duration, done: impl Fn() -> bool) {
    let deadline = Instant::now() + within;
    while !done() {
        assert!(Instant::now() < deadline, "{what} did not happen within {within:?}");
        std::thread::sleep(Duration::from_millis(200));
    }
}
