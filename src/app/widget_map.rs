//! Where the app's widgets are on screen, for scripts that drive the real window (the scripted
//! Xvfb sessions in `tests/suite/session.rs`, a lab's own automation with xdotool). With
//! `RGBT_LABEL_WIDGET_MAP=<file>` set, the app writes there, whenever the layout changes,
//!
//! ```json
//! {"Export labels/Export": {"rect": [x0, y0, x1, y1], "enabled": true, "role": "Button"}, ...}
//! ```
//!
//! in window pixels: every button, field, checkbox, dropdown and slider in sight, taken from the
//! accessibility tree egui builds (so nothing has to be listed by hand), with the part of it that
//! can be clicked (one scrolled out of sight is left out). A widget is named by its text, its
//! label or its hint; inside a tool window the name starts with the window's title and a `/`; a
//! second widget of the same name gets ` #2`, and so on. The panes and a few fields are named
//! explicitly (`RGB pane`, `user name`, `export-destination`, ...). Without the variable, nothing
//! is recorded and the accessibility tree is not built for it.

use std::cell::RefCell;
use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;

use egui::accesskit::Role;

/// One widget in the map.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
struct Entry {
    rect: [f32; 4],
    enabled: bool,
    role: String,
}

/// The widget rectangles of the current frame and the file they go to.
#[derive(Default)]
pub struct WidgetMap {
    path: Option<PathBuf>,
    rects: RefCell<BTreeMap<String, Entry>>,
    written: RefCell<String>,
}

/// Roles a script clicks, types into or reads the state of.
fn is_control(role: Role) -> bool {
    matches!(
        role,
        Role::Button
            | Role::CheckBox
            | Role::RadioButton
            | Role::TextInput
            | Role::MultilineTextInput
            | Role::SearchInput
            | Role::ComboBox
            | Role::Slider
            | Role::SpinButton
            | Role::Tab
            | Role::Link
            | Role::ListBoxOption
            | Role::MenuItem
            | Role::ProgressIndicator
    )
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

    /// Records where the area `name` (a pane) is this frame.
    pub fn note_rect(&self, name: &str, rect: egui::Rect) {
        self.insert(name, rect, true);
    }

    /// Records the widget `name` this frame (a name given here wins over the one the
    /// accessibility tree would give it).
    pub fn note(&self, name: &str, response: &egui::Response) {
        self.insert(name, response.rect, response.enabled());
    }

    fn insert(&self, name: &str, rect: egui::Rect, enabled: bool) {
        if self.active() {
            let entry = Entry { rect: [rect.min.x, rect.min.y, rect.max.x, rect.max.y], enabled, role: "Named".into() };
            self.rects.borrow_mut().insert(name.to_owned(), entry);
        }
    }

    /// Adds every control of this frame's accessibility tree; `windows` names the layers of the
    /// tool windows (their ids and titles). Call at the end of the frame's layout.
    pub fn note_controls(&self, ctx: &egui::Context, windows: &[(egui::Id, &str)]) {
        if !self.active() {
            return;
        }
        // Built from the next frame on (egui decides at the start of a frame).
        ctx.enable_accesskit();
        let controls = ctx.viewport(|v| {
            let Some(tree) = v.this_pass.accesskit_state.as_ref() else { return Vec::new() };
            let by_node: HashMap<u64, &egui::accesskit::Node> =
                tree.nodes.iter().map(|(id, node)| (id.value(), node)).collect();
            let name_of = |node: &egui::accesskit::Node| -> Option<String> {
                let own = node.label().map(str::to_owned);
                let labelled = || {
                    node.labelled_by().iter().find_map(|n| {
                        by_node.get(&n.0).and_then(|l| l.label().or_else(|| l.value())).map(str::to_owned)
                    })
                };
                own.or_else(labelled)
                    .or_else(|| node.placeholder().map(str::to_owned))
                    .map(|s| s.trim().to_owned())
                    .filter(|s| !s.is_empty())
            };
            let mut found = Vec::new();
            for (id, node) in &tree.nodes {
                if !is_control(node.role()) {
                    continue;
                }
                // Where it can be clicked: clipped by its scroll area or window; one scrolled out
                // of sight is left out.
                let (Some(widget), Some(name)) = (v.this_pass.widgets.get(*id), name_of(node)) else { continue };
                let visible = widget.interact_rect;
                if !visible.is_positive() {
                    continue;
                }
                let layer = widget.layer_id.id;
                let window = windows.iter().find(|(w, _)| *w == layer).map(|(_, t)| *t);
                let name = match window {
                    Some(title) => format!("{title}/{name}"),
                    None => name,
                };
                let rect = [visible.min.x, visible.min.y, visible.max.x, visible.max.y];
                found.push((name, Entry { rect, enabled: !node.is_disabled(), role: format!("{:?}", node.role()) }));
            }
            found
        });
        // Top to bottom, left to right, so that `#2` is the second one a person reads.
        let mut controls = controls;
        controls.sort_by(|a, b| a.1.rect[1].total_cmp(&b.1.rect[1]).then(a.1.rect[0].total_cmp(&b.1.rect[0])));
        let mut rects = self.rects.borrow_mut();
        let mut seen: HashMap<String, usize> = HashMap::new();
        for (name, entry) in controls {
            let count = seen.entry(name.clone()).or_insert(0);
            *count += 1;
            let name = if *count == 1 { name } else { format!("{name} #{count}") };
            rects.entry(name).or_insert(entry);
        }
    }

    /// Writes the frame's map (atomically) when it differs from the last one written, and starts
    /// the next frame's.
    pub fn flush(&self, pixels_per_point: f32) {
        let Some(path) = &self.path else { return };
        let rects = std::mem::take(&mut *self.rects.borrow_mut());
        let scaled: BTreeMap<&str, Entry> = rects
            .iter()
            .map(|(k, e)| (k.as_str(), Entry { rect: e.rect.map(|v| (v * pixels_per_point).round()), ..e.clone() }))
            .collect();
        let Ok(text) = serde_json::to_string_pretty(&scaled) else { return };
        if *self.written.borrow() != text && crate::base::raster::write_file_atomic(path, text.as_bytes()).is_ok() {
            *self.written.borrow_mut() = text;
        }
    }
}
