//! Driving the real window under Xvfb like a person: widgets found through the app's widget map
//! (`RGBT_LABEL_WIDGET_MAP`, src/app/widget_map.rs), clicks, keys and drags with xdotool, and
//! numbered screenshots (tests/suite/session.rs).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use super::xvfb::Xvfb;

/// One widget of the map.
#[derive(Clone, Copy, Debug, serde::Deserialize)]
pub struct Widget {
    pub rect: [f32; 4],
    pub enabled: bool,
}

pub type WidgetMap = BTreeMap<String, Widget>;

pub fn copy_dir(from: &Path, to: &Path) {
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

/// The widget map once `ready` holds for it (the app writes it as the layout settles), waiting up
/// to `within`.
pub fn map_when(map: &Path, within: Duration, what: &str, ready: impl Fn(&WidgetMap) -> bool) -> WidgetMap {
    let deadline = Instant::now() + within;
    loop {
        if let Some(m) = std::fs::read_to_string(map).ok().and_then(|t| serde_json::from_str::<WidgetMap>(&t).ok())
            && ready(&m)
        {
            return m;
        }
        if Instant::now() > deadline {
            let last: Vec<String> = std::fs::read_to_string(map)
                .ok()
                .and_then(|t| serde_json::from_str::<WidgetMap>(&t).ok())
                .map(|m| m.keys().cloned().collect())
                .unwrap_or_default();
            panic!("the widget map never showed {what}; it lists {last:?}");
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// The widget map once it lists every widget in `names`.
pub fn widgets(map: &Path, names: &[&str]) -> WidgetMap {
    map_when(map, Duration::from_secs(60), &format!("{names:?}"), |m| names.iter().all(|n| m.contains_key(*n)))
}

pub fn centre(r: [f32; 4]) -> (i32, i32) {
    (((r[0] + r[2]) / 2.0) as i32, ((r[1] + r[3]) / 2.0) as i32)
}

/// Pixels that differ between two screenshots inside `r`.
pub fn changed_in(a: &image::RgbImage, b: &image::RgbImage, r: [f32; 4]) -> usize {
    let (x0, y0, x1, y1) = (r[0] as u32, r[1] as u32, (r[2] as u32).min(a.width()), (r[3] as u32).min(a.height()));
    (y0..y1)
        .flat_map(|y| (x0..x1).map(move |x| (x, y)))
        .filter(|&(x, y)| a.get_pixel(x, y) != b.get_pixel(x, y))
        .count()
}

/// A scripted session against one app window.
pub struct Session<'a> {
    pub x: &'a Xvfb,
    pub window: String,
    pub map: PathBuf,
    pub shots: PathBuf,
    pub taken: Vec<PathBuf>,
}

impl Session<'_> {
    /// Clicks the middle of a widget where the app says it is now.
    pub fn click_widget(&self, name: &str) {
        self.click(centre(widgets(&self.map, &[name])[name].rect));
    }

    /// Waits until the widget is there and enabled, then clicks it.
    pub fn click_when_enabled(&self, name: &str, within: Duration) {
        let m = map_when(&self.map, within, &format!("{name:?} enabled"), |m| m.get(name).is_some_and(|w| w.enabled));
        self.click(centre(m[name].rect));
    }

    /// Clicks a text field, selects what it holds and types `text` over it.
    pub fn fill(&self, name: &str, text: &str) {
        self.click_widget(name);
        self.keys(&["ctrl+a"]);
        self.type_text(text);
    }

    pub fn click(&self, (x, y): (i32, i32)) {
        self.x.xdotool(&["mousemove", &x.to_string(), &y.to_string()]);
        std::thread::sleep(Duration::from_millis(150));
        self.x.xdotool(&["click", "1"]);
        std::thread::sleep(Duration::from_millis(300));
        // With no window manager, a click does not focus: give the window the keyboard.
        self.x.xdotool(&["windowfocus", &self.window]);
    }

    pub fn keys(&self, keys: &[&str]) {
        for k in keys {
            self.x.xdotool(&["key", k]);
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    pub fn type_text(&self, text: &str) {
        self.x.xdotool(&["type", "--delay", "40", text]);
        std::thread::sleep(Duration::from_millis(300));
    }

    /// Presses the left button at the first point, moves through the rest, releases.
    pub fn drag(&self, points: &[(i32, i32)]) {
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

    pub fn shot(&mut self, name: &str) -> image::RgbImage {
        // Let a frame or two draw first.
        std::thread::sleep(Duration::from_millis(700));
        let path = self.shots.join(format!("{:02}-{name}.png", self.taken.len() + 1));
        let img = self.x.screenshot(&path);
        self.taken.push(path);
        img
    }

    /// Copies the screenshots to `target/<name>/` for a person to look at.
    pub fn keep_shots(&self, name: &str) {
        let keep = Path::new(env!("CARGO_MANIFEST_DIR")).join("target").join(name);
        let _ = std::fs::remove_dir_all(&keep);
        copy_dir(&self.shots, &keep);
    }
}
