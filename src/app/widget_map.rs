//! Where the app's main widgets are on screen, for scripts that drive the real window (the scripted
//! Xvfb session in `tests/suite/session.rs`, a lab's own automation with xdotool). With
//! `RGBT_LABEL_WIDGET_MAP=<file>` set, the app writes `{"name": [x0, y0, x1, y1], ...}` there, in
//! window pixels, whenever the layout changes; without it, noting a widget costs nothing.

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// The widget rectangles of the current frame and the file they go to.
#[derive(Default)]
pub struct WidgetMap {
    path: Option<PathBuf>,
    rects: RefCell<BTreeMap<String, [f32; 4]>>,
    written: RefCell<String>,
}

impl WidgetMap {
    /// The map asked for by `RGBT_LABEL_WIDGET_MAP`, or one that records nothing.
    pub fn from_env() -> Self {
        Self { path: std::env::var_os("RGBT_LABEL_WIDGET_MAP").map(PathBuf::from), ..Self::default() }
    }

    /// Whether widgets are being recorded.
    pub fn active(&self) -> bool {
        self.path.is_some()
    }

    /// Records where the widget `name` is this frame.
    pub fn note(&self, name: &str, rect: egui::Rect) {
        if self.active() {
            self.rects.borrow_mut().insert(name.to_owned(), [rect.min.x, rect.min.y, rect.max.x, rect.max.y]);
        }
    }

    /// Writes the frame's map (atomically) when it differs from the last one written, and starts
    /// the next frame's.
    pub fn flush(&self, pixels_per_point: f32) {
        let Some(path) = &self.path else { return };
        let rects = std::mem::take(&mut *self.rects.borrow_mut());
        let scaled: BTreeMap<&str, [f32; 4]> =
            rects.iter().map(|(k, r)| (k.as_str(), r.map(|v| (v * pixels_per_point).round()))).collect();
        let Ok(text) = serde_json::to_string_pretty(&scaled) else { return };
        if *self.written.borrow() != text && crate::base::raster::write_file_atomic(path, text.as_bytes()).is_ok() {
            *self.written.borrow_mut() = text;
        }
    }
}
