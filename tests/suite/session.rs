//! A new annotator's first session, scripted against the real binary under Xvfb with xdotool: open
//! the bundled sample, change user, paint in the thermal pane, scribble, see the live prediction,
//! accept it, submit, switch to a verifier, verify, open model review. A screenshot is taken at
//! every step (into the test's folder, and copied to `target/session/` for a person to look at);
//! the test asserts on the files the session wrote (label, kept original, review history) and on
//! what the screenshots show.
//!
//! The app tells scripts where its widgets are through `RGBT_LABEL_WIDGET_MAP` (see
//! `src/app/widget_map.rs`). Needs Xvfb, ImageMagick's `import` and xdotool, as tests/suite/window.rs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::common::xvfb::{Xvfb, tools_present};
use rgbt_label::base::raster;

type WidgetMap = BTreeMap<String, [f32; 4]>;

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let target = to.join(e.file_name());
        if e.path().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}

/// The widget map once it has every widget in `names` (the app writes it as the layout settles).
fn widgets(map: &Path, names: &[&str]) -> WidgetMap {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if let Some(m) = std::fs::read_to_string(map).ok().and_then(|t| serde_json::from_str::<WidgetMap>(&t).ok())
            && names.iter().all(|n| m.contains_key(*n))
        {
            return m;
        }
        assert!(Instant::now() < deadline, "the widget map never listed {names:?}");
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn centre(r: [f32; 4]) -> (i32, i32) {
    (((r[0] + r[2]) / 2.0) as i32, ((r[1] + r[3]) / 2.0) as i32)
}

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

struct Session<'a> {
    x: &'a Xvfb,
    window: String,
    map: PathBuf,
    shots: PathBuf,
    taken: Vec<PathBuf>,
}

impl Session<'_> {
    /// Clicks the middle of a widget where the app says it is now.
    fn click_widget(&self, name: &str) {
        self.click(centre(widgets(&self.map, &[name])[name]));
    }

    fn click(&self, (x, y): (i32, i32)) {
        self.x.xdotool(&["mousemove", &x.to_string(), &y.to_string()]);
        std::thread::sleep(Duration::from_millis(150));
        self.x.xdotool(&["click", "1"]);
        std::thread::sleep(Duration::from_millis(300));
        // With no window manager, a click does not focus: give the window the keyboard.
        self.x.xdotool(&["windowfocus", &self.window]);
    }

    fn keys(&self, keys: &[&str]) {
        for k in keys {
            self.x.xdotool(&["key", k]);
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    fn type_text(&self, text: &str) {
        self.x.xdotool(&["type", "--delay", "60", text]);
        std::thread::sleep(Duration::from_millis(300));
    }

    /// Presses the left button at the first point, moves through the rest, releases.
    fn drag(&self, points: &[(i32, i32)]) {
        let at = |(x, y): (i32, i32)| {
            self.x.xdotool(&["mousemove", &x.to_string(), &y.to_string()]);
            std::thread::sleep(Duration::from_millis(80));
        };
        at(points[0]);
        self.x.xdotool(&["mousedown", "1"]);
        std::thread::sleep(Duration::from_millis(120));
        for &p in &points[1..] {
            at(p);
        }
        self.x.xdotool(&["mouseup", "1"]);
        std::thread::sleep(Duration::from_millis(400));
    }

    fn shot(&mut self, name: &str) -> image::RgbImage {
        // Let a frame or two draw first.
        std::thread::sleep(Duration::from_millis(700));
        let path = self.shots.join(format!("{:02}-{name}.png", self.taken.len() + 1));
        let img = self.x.screenshot(&path);
        self.taken.push(path);
        img
    }
}

/// Pixels that differ between two screenshots inside `r`.
fn changed_in(a: &image::RgbImage, b: &image::RgbImage, r: [f32; 4]) -> usize {
    let (x0, y0, x1, y1) = (r[0] as u32, r[1] as u32, (r[2] as u32).min(a.width()), (r[3] as u32).min(a.height()));
    (y0..y1)
        .flat_map(|y| (x0..x1).map(move |x| (x, y)))
        .filter(|&(x, y)| a.get_pixel(x, y) != b.get_pixel(x, y))
        .count()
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
    let truth = raster::read_gray8(&entry.label_path).unwrap();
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
    let stroke: Vec<(i32, i32)> = (0..6).map(|i| in_pane(m["Thermal pane"], size, bg.0 - 10 + 4 * i, bg.1)).collect();
    s.drag(&stroke);
    let painted = s.shot("painted-in-thermal");
    // The stroke shows in every pane, the labels pane included (one view, one label).
    let near = in_pane(m["Labels over RGB pane"], size, bg.0, bg.1);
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
        s.drag(&(0..5).map(|i| in_pane(m["RGB pane"], size, x - 10 + 5 * i, y)).collect::<Vec<_>>());
    }
    let object_key = object.to_string();
    s.keys(&[object_key.as_str()]);
    s.drag(
        &(0..3).map(|i| in_pane(m["RGB pane"], size, inside_object.0 - 2 + 2 * i, inside_object.1)).collect::<Vec<_>>(),
    );
    // The first live prediction turns the prediction layer on over the label panes.
    let deadline = Instant::now() + Duration::from_secs(60);
    let predicted = loop {
        let img = s.shot("prediction");
        if changed_in(&painted, &img, m["Labels over RGB pane"]) > 2000 || Instant::now() > deadline {
            break img;
        }
        s.taken.pop();
    };
    assert!(
        changed_in(&painted, &predicted, m["Labels over RGB pane"]) > 2000,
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
        (now["RGB pane"], now["Thermal pane"]),
        (m["RGB pane"], m["Thermal pane"]),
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
    let saved = raster::read_gray8(&entry.label_path).unwrap();
    assert_ne!(saved, truth, "the accepted prediction is in the label");
    assert_eq!(saved.get(inside_object.0, inside_object.1), Some(object), "the prediction kept the scribbled object");
    assert_eq!(saved.get(other_bg.0, other_bg.1), Some(0), "and the scribbled background");
    assert_eq!(raster::read_gray8(&entry.original_label_path()).unwrap(), truth, "the first version is kept");
    assert_eq!(s.taken.len(), 9);
    // A copy of the screenshots for a person to look at.
    let keep = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/session");
    let _ = std::fs::remove_dir_all(&keep);
    copy_dir(&s.shots, &keep);
    drop(app);
}
