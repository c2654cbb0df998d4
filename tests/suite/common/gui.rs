//! egui_kittest helpers shared by the GUI tests (tests/suite/app.rs, tests/suite/daily_use.rs): a generated
//! dataset, a harness running the real app, and pointer gestures in image coordinates.

use std::path::PathBuf;

use egui::{Modifiers, Pos2, Vec2};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use rgbt_label::app::WorkbenchApp;
use rgbt_label::base::raster;
use rgbt_label::dataset::synth::{SynthOptions, generate};
use rgbt_label::workflow::FrameState;

pub struct Fixture {
    pub _dir: tempfile::TempDir,
    pub root: PathBuf,
    pub config: PathBuf,
}

pub fn fixture() -> Fixture {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    generate(&root, &SynthOptions { frames: 3, width: 320, height: 180, seed: 11 }).unwrap();
    let config = dir.path().join("config/settings.json");
    Fixture { root, config, _dir: dir }
}

/// A second, small generated dataset (64x48 frames) beside the fixture's, at `<fixture dir>/name`.
pub fn small_dataset(f: &Fixture, name: &str, frames: usize, seed: u64) -> PathBuf {
    let root = f._dir.path().join(name);
    generate(&root, &SynthOptions { frames, width: 64, height: 48, seed }).unwrap();
    root
}

pub fn harness(f: &Fixture) -> Harness<'static, WorkbenchApp> {
    harness_as(f, "tester", rgbt_label::workflow::Role::Annotator)
}

/// Screen position of image pixel `(x, y)` (its centre) in the pane with this label.
pub fn screen_of(h: &Harness<'_, WorkbenchApp>, pane: &str, x: f32, y: f32) -> Pos2 {
    let rect = h.get_by_label(pane).rect();
    h.state().view().screen_from_image(rect, Vec2::new(x + 0.5, y + 0.5))
}

pub fn label_at(h: &Harness<'_, WorkbenchApp>, x: i64, y: i64) -> u8 {
    h.state().workbench().unwrap().current().unwrap().labels().get(x, y).unwrap()
}

/// Every pixel of `class` lies inside the box (inclusive): nothing leaked to another pane's mapping.
pub fn assert_painted_only_within(h: &Harness<'_, WorkbenchApp>, class: u8, min: (u32, u32), max: (u32, u32)) {
    let labels = h.state().workbench().unwrap().current().unwrap().labels();
    let w = labels.width();
    for (i, &v) in labels.pixels().iter().enumerate() {
        if v == class {
            let (x, y) = (i as u32 % w, i as u32 / w);
            assert!(x >= min.0 && x <= max.0 && y >= min.1 && y <= max.1, "class {class} painted at ({x}, {y})");
        }
    }
}

pub fn drag(h: &mut Harness<'_, WorkbenchApp>, points: &[Pos2]) {
    h.hover_at(points[0]);
    h.run_steps(1);
    h.drag_at(points[0]);
    h.run_steps(1);
    for &p in &points[1..] {
        h.hover_at(p);
        h.run_steps(1);
    }
    h.drop_at(*points.last().unwrap());
    h.run_steps(2);
}

/// Drags through image pixels in the named pane.
pub fn drag_image(h: &mut Harness<'_, WorkbenchApp>, pane: &str, points: &[(f32, f32)]) {
    // Let the layout settle first: a key press just before (a tool that opens a side panel, a
    // panel whose width follows its content) can move the pane in the next frames, and positions
    // taken from the old rectangle would miss the pixels.
    h.run_steps(2);
    let screen: Vec<Pos2> = points.iter().map(|&(x, y)| screen_of(h, pane, x, y)).collect();
    drag(h, &screen);
}

/// One mouse-wheel step up (zoom in) with the pointer at `at`.
pub fn wheel_zoom_in_at(h: &mut Harness<'_, WorkbenchApp>, at: Pos2) {
    h.hover_at(at);
    h.event(egui::Event::MouseWheel {
        unit: egui::MouseWheelUnit::Point,
        delta: Vec2::new(0.0, 120.0),
        phase: egui::TouchPhase::Move,
        modifiers: Modifiers::NONE,
        source: egui::MouseWheelSource::Wheel,
    });
}

/// Clicks an image pixel in the named pane.
pub fn click_image(h: &mut Harness<'_, WorkbenchApp>, pane: &str, x: f32, y: f32) {
    drag_image(h, pane, &[(x, y)]);
}

pub fn frame_label_file(_f: &Fixture, h: &Harness<'_, WorkbenchApp>, index: usize) -> PathBuf {
    h.state().workbench().unwrap().dataset().frames()[index].label_path()
}

pub fn clear_labels(h: &mut Harness<'_, WorkbenchApp>) {
    // Start from an all-background frame so that painted pixels are unambiguous.
    let s = h.state_mut().workbench_mut().unwrap().current_mut().unwrap();
    let rule = rgbt_label::edit::paint::PaintRule::default();
    let (w, hgt) = s.labels().size();
    s.polygon(&[(0.0, 0.0), (w as f32, 0.0), (w as f32, hgt as f32), (0.0, hgt as f32)], 0, &rule);
    h.run_steps(2);
}

pub fn harness_as(f: &Fixture, user: &str, role: rgbt_label::workflow::Role) -> Harness<'static, WorkbenchApp> {
    harness_sized(f, user, role, Vec2::new(1500.0, 900.0))
}

/// A harness with a window of `size` (a tall one shows the whole right panel without scrolling).
pub fn harness_sized(
    f: &Fixture,
    user: &str,
    role: rgbt_label::workflow::Role,
    size: Vec2,
) -> Harness<'static, WorkbenchApp> {
    let mut app = WorkbenchApp::new(f.config.clone(), Some(f.root.clone()), None, Some(user.into()));
    app.set_role(role);
    let mut h = Harness::builder().with_size(size).build_ui_state(
        |ui, app: &mut WorkbenchApp| {
            app.logic(&ui.ctx().clone());
            app.ui(ui);
        },
        app,
    );
    h.run_steps(3);
    h.state_mut().wait_for_statuses();
    h.run_steps(1);
    h
}

/// Stores a prediction set `model` in the fixture: frame i's labels shifted right by 4*i pixels, so
/// frame 0 is perfect and later frames are worse.
pub fn store_predictions(f: &Fixture) {
    let d = rgbt_label::dataset::Dataset::open(&f.root).unwrap();
    for (i, frame) in d.frames().iter().enumerate() {
        let labels = raster::read_gray8(&frame.label_path()).unwrap();
        let (w, hgt) = labels.size();
        let shift = 4 * i as u32;
        let px: Vec<u8> = (0..hgt)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .map(|(x, y)| if x >= shift { labels.get((x - shift) as i64, y as i64).unwrap() } else { 0 })
            .collect();
        let dir = frame.label_path().parent().unwrap().parent().unwrap().join("predictions/model");
        std::fs::create_dir_all(&dir).unwrap();
        raster::save_gray8(
            &dir.join(format!("{}.png", frame.name)),
            &rgbt_label::base::raster::Plane::from_pixels(w, hgt, px).unwrap(),
        )
        .unwrap();
    }
}

/// A pixel of `class` at least `margin` px inside its region (chessboard), if any.
pub fn deep_pixel(labels: &raster::Labels, class: u8, margin: i64) -> Option<(i64, i64)> {
    let (w, h) = (labels.width() as i64, labels.height() as i64);
    (margin..h - margin).flat_map(|y| (margin..w - margin).map(move |x| (x, y))).find(|&(x, y)| {
        (-margin..=margin).all(|dy| (-margin..=margin).all(|dx| labels.get(x + dx, y + dy) == Some(class)))
    })
}

pub fn largest_object_class(labels: &raster::Labels) -> u8 {
    let mut counts = [0usize; 256];
    for &v in labels.pixels() {
        counts[v as usize] += 1;
    }
    (1..=255u8).max_by_key(|&c| counts[c as usize]).unwrap()
}

pub fn state_of(h: &Harness<'_, WorkbenchApp>) -> FrameState {
    h.state().review_record().unwrap().state
}
