//! Preferences that persist between runs: last dataset and frame, view and tool settings.
//! Stored as pretty JSON in the user's config folder; every field has a default so that files from
//! older versions still load.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::edit::paint::PaintMode;
use crate::render::thermal::Palette;
use crate::workflow::Role;

/// Which image a pane shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum PaneContent {
    /// Colour image.
    #[default]
    Rgb,
    /// Thermal (8-bit AGC or raw 16-bit, per the thermal source).
    Thermal,
    /// Labels over the colour image.
    LabelsOverRgb,
    /// Labels over thermal.
    LabelsOverThermal,
    /// Thermal blended over colour with the blend slider.
    ThermalOverRgb,
    /// Prediction A's classes over the colour image (model review).
    PredictionOverRgb,
    /// Prediction A against the labels: true positives, false positives, false negatives.
    Errors,
    /// Where predictions A and B disagree.
    Disagreement,
    /// The live or stored prediction's uncertainty (1 - top probability) over the colour image.
    Uncertainty,
    /// Is the frame aligned? RGB with the thermal's edges and holes, swipe, blink.
    AlignmentCheck,
}

impl PaneContent {
    /// Whether the pane shows the colour image (alone or under something).
    pub fn shows_rgb(self) -> bool {
        matches!(self, Self::Rgb | Self::LabelsOverRgb | Self::PredictionOverRgb | Self::Uncertainty)
    }

    /// Every choice, in menu order.
    pub const ALL: [PaneContent; 10] = [
        PaneContent::Rgb,
        PaneContent::Thermal,
        PaneContent::LabelsOverRgb,
        PaneContent::LabelsOverThermal,
        PaneContent::ThermalOverRgb,
        PaneContent::PredictionOverRgb,
        PaneContent::Errors,
        PaneContent::Disagreement,
        PaneContent::Uncertainty,
        PaneContent::AlignmentCheck,
    ];

    /// Menu label.
    pub fn label(self) -> &'static str {
        match self {
            PaneContent::Rgb => "RGB",
            PaneContent::Thermal => "Thermal",
            PaneContent::LabelsOverRgb => "Labels over RGB",
            PaneContent::LabelsOverThermal => "Labels over thermal",
            PaneContent::ThermalOverRgb => "Thermal over RGB",
            PaneContent::PredictionOverRgb => "Prediction over RGB",
            PaneContent::Errors => "Prediction errors",
            PaneContent::Disagreement => "Prediction A vs B",
            PaneContent::Uncertainty => "Uncertainty",
            PaneContent::AlignmentCheck => "Alignment check",
        }
    }
}

/// How the panes share the central area.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum PaneLayout {
    /// One pane, as large as the area.
    Single,
    /// Two panes side by side.
    SideBySide,
    /// Two panes, one above the other (wide frames get twice the width of side by side).
    Stacked,
    /// Three panes in a row.
    Three,
    /// Four panes, two by two.
    #[default]
    Grid,
}

impl PaneLayout {
    /// Every layout, in menu order (the layout key cycles through them in this order).
    pub const ALL: [PaneLayout; 5] =
        [PaneLayout::Single, PaneLayout::SideBySide, PaneLayout::Stacked, PaneLayout::Three, PaneLayout::Grid];

    /// Menu label.
    pub fn label(self) -> &'static str {
        match self {
            PaneLayout::Single => "1 pane",
            PaneLayout::SideBySide => "2 side by side",
            PaneLayout::Stacked => "2 stacked",
            PaneLayout::Three => "3 in a row",
            PaneLayout::Grid => "2 × 2",
        }
    }

    /// How many panes it shows.
    pub fn pane_count(self) -> usize {
        match self {
            PaneLayout::Single => 1,
            PaneLayout::SideBySide | PaneLayout::Stacked => 2,
            PaneLayout::Three => 3,
            PaneLayout::Grid => 4,
        }
    }

    /// The next layout in [`PaneLayout::ALL`], wrapping around.
    pub fn next(self) -> Self {
        let i = Self::ALL.iter().position(|&l| l == self).unwrap_or(0);
        Self::ALL[(i + 1) % Self::ALL.len()]
    }

    /// `(columns, rows)` of its grid.
    pub fn grid(self) -> (usize, usize) {
        match self {
            PaneLayout::Single => (1, 1),
            PaneLayout::SideBySide => (2, 1),
            PaneLayout::Stacked => (1, 2),
            PaneLayout::Three => (3, 1),
            PaneLayout::Grid => (2, 2),
        }
    }

    /// The cells of its grid over `area` (`width`, `height`), `gap` apart, row by row, as
    /// `(x, y, width, height)` relative to the area's top left.
    pub fn cells(self, width: f32, height: f32, gap: f32) -> Vec<[f32; 4]> {
        let (cols, rows) = self.grid();
        let cell_w = ((width - gap * (cols as f32 - 1.0)) / cols as f32).max(1.0);
        let cell_h = ((height - gap * (rows as f32 - 1.0)) / rows as f32).max(1.0);
        (0..rows)
            .flat_map(|r| (0..cols).map(move |c| (c, r)))
            .map(|(c, r)| [c as f32 * (cell_w + gap), r as f32 * (cell_h + gap), cell_w, cell_h])
            .collect()
    }
}

/// Most panes any layout shows.
pub const MAX_PANES: usize = 4;

/// Which thermal data the thermal panes show.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum ThermalSource {
    /// The camera's 8-bit AGC image (`thermal/`).
    #[default]
    Agc8,
    /// Raw 16-bit counts (`thermal_raw/`) through a percentile stretch or window.
    Raw16,
    /// Temperatures (radiometric camera files): a °C range through the palette, with a colour bar.
    Celsius,
}

/// Persisted preferences.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Settings {
    /// Dataset opened last.
    pub last_dataset: Option<PathBuf>,
    /// Frame name shown last.
    pub last_frame: Option<String>,
    /// How the panes are arranged.
    pub layout: PaneLayout,
    /// What each pane shows, in layout order ([`MAX_PANES`] of them; a file with fewer is padded).
    pub panes: Vec<PaneContent>,
    /// Side panels (frame list, tools) hidden to give the panes the whole window.
    pub side_panels_hidden: bool,
    /// The window's inner size when it was last closed (points); `None`: open maximised.
    pub window_size: Option<[f32; 2]>,
    /// Folders chosen last in the path dialog, newest first.
    pub recent_folders: Vec<PathBuf>,
    /// Thermal palette.
    pub palette: Palette,
    /// 8-bit or raw thermal.
    pub thermal_source: ThermalSource,
    /// Lower percentile of the 16-bit stretch.
    pub stretch_low_pct: f32,
    /// Upper percentile of the 16-bit stretch.
    pub stretch_high_pct: f32,
    /// The °C display's range; `None` follows the percentile stretch.
    pub celsius_range: Option<[f32; 2]>,
    /// Show holes filled (display only).
    pub fill_holes: bool,
    /// Label fill opacity.
    pub label_opacity: f32,
    /// Draw label outlines only.
    pub outline_only: bool,
    /// Opacity of thermal over RGB.
    pub thermal_blend: f32,
    /// Brush radius in image pixels.
    pub brush_radius: f32,
    /// Paint mode.
    pub paint_mode: PaintMode,
    /// Save automatically when leaving a frame with unsaved changes.
    pub autosave: bool,
    /// Name recorded in the workflow history (asked on first run).
    pub user_name: Option<String>,
    /// Current workflow role.
    pub role: Role,
    /// Pixel-classifier settings (Learn panel).
    pub learn: LearnSettings,
    /// Magic wand source.
    pub wand_source: crate::edit::assist::WandSource,
    /// Magic wand tolerance at the click (dragging changes it).
    pub wand_tolerance: u16,
    /// The Calibration window's last inputs.
    pub calibration: CalibrationSettings,
    /// The Segment tool's model files and choices.
    pub segment: SegmentSettings,
    /// DJI's Thermal SDK library (or its folder), for °C of DJI R-JPEGs (Thermal camera window).
    pub dji_sdk: Option<PathBuf>,
}

/// What the Segment tool remembers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SegmentSettings {
    /// Image encoder (.onnx).
    pub encoder: Option<std::path::PathBuf>,
    /// Prompt decoder (.onnx).
    pub decoder: Option<std::path::PathBuf>,
    /// Which image the model reads.
    pub on: crate::predict::segment::SegmentOn,
    /// Feed the previous answer back as the decoder's mask input when a prompt changes.
    pub refine: bool,
    /// Compute the next frame's embedding in the background.
    pub prefetch_next: bool,
    /// Give the model thermal as grey (white-hot) whatever the display palette: SAM was trained on
    /// natural images, and a false-colour palette adds hue edges at arbitrary temperatures.
    pub grey_thermal: bool,
}

impl Default for SegmentSettings {
    fn default() -> Self {
        Self {
            encoder: None,
            decoder: None,
            on: crate::predict::segment::SegmentOn::Rgb,
            refine: true,
            prefetch_next: true,
            grey_thermal: true,
        }
    }
}

/// What the Calibration window remembers: the captures folder, the board and the models.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CalibrationSettings {
    /// Folder of capture pairs.
    pub folder: String,
    /// The RGB camera's folder, when given apart.
    pub rgb_folder: String,
    /// The thermal camera's folder, when given apart.
    pub thermal_folder: String,
    /// Inner corners, `COLSxROWS`.
    pub board: String,
    /// Square side, metres.
    pub square: f64,
    /// RGB camera model.
    pub rgb_model: crate::align::calibrate::ModelKind,
    /// Thermal camera model.
    pub thermal_model: crate::align::calibrate::ModelKind,
    /// Joint refinement.
    pub joint: bool,
}

impl Default for CalibrationSettings {
    fn default() -> Self {
        Self {
            folder: String::new(),
            rgb_folder: String::new(),
            thermal_folder: String::new(),
            board: "9x6".into(),
            square: 0.05,
            rgb_model: crate::align::calibrate::ModelKind::PlumbBob,
            thermal_model: crate::align::calibrate::ModelKind::Fisheye,
            joint: true,
        }
    }
}

/// Preferences of the Learn panel.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LearnSettings {
    /// Retrain after every scribble stroke.
    pub live: bool,
    /// Feature sources.
    pub modalities: crate::predict::forest::Modalities,
    /// Thermal input of the features.
    pub thermal: crate::predict::forest::ThermalInput,
    /// Also train on labels of submitted and verified frames.
    pub include_reviewed: bool,
    /// Trees in the forest.
    pub trees: usize,
    /// Move thermal onto RGB by the frame's registration error before computing features.
    pub align_thermal: bool,
    /// Choose the feature set by holding out whole strokes (else train on every feature).
    pub choose_features: bool,
    /// Mark where to scribble next (the most uncertain region).
    pub suggest_strokes: bool,
    /// Draw the prediction over the label panes.
    pub prediction_over_labels: bool,
    /// Opacity of that prediction layer.
    pub prediction_opacity: f32,
    /// Confidence below which the uncertainty pane marks pixels.
    pub low_confidence: f32,
    /// Accept only pixels at least this confident.
    pub accept_min_confidence: f32,
    /// Accept only where the label is still background.
    pub accept_only_background: bool,
    /// Network architecture the Load weights button reads.
    pub network_architecture: crate::predict::network::Architecture,
    /// Network inference backend.
    pub network_backend: crate::predict::network::runtime::BackendChoice,
    /// ONNX Runtime library to try first (else ORT_DYLIB_PATH, next to the program, a Python wheel).
    pub ort_library: Option<std::path::PathBuf>,
}

impl Default for LearnSettings {
    fn default() -> Self {
        Self {
            live: true,
            modalities: crate::predict::forest::Modalities::Both,
            thermal: crate::predict::forest::ThermalInput::Agc8,
            include_reviewed: false,
            trees: crate::predict::forest::ForestParams::default().trees,
            align_thermal: true,
            choose_features: true,
            suggest_strokes: true,
            prediction_over_labels: false,
            prediction_opacity: 0.6,
            low_confidence: 0.6,
            accept_min_confidence: 0.0,
            accept_only_background: false,
            network_architecture: crate::predict::network::Architecture::Pstnet,
            network_backend: crate::predict::network::runtime::BackendChoice::Auto,
            ort_library: None,
        }
    }
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            last_dataset: None,
            last_frame: None,
            layout: PaneLayout::Grid,
            panes: Self::DEFAULT_PANES.to_vec(),
            side_panels_hidden: false,
            window_size: None,
            recent_folders: Vec::new(),
            palette: Palette::Ironbow,
            thermal_source: ThermalSource::Agc8,
            stretch_low_pct: 1.0,
            stretch_high_pct: 99.0,
            celsius_range: None,
            fill_holes: false,
            label_opacity: 0.5,
            outline_only: false,
            thermal_blend: 0.5,
            brush_radius: 8.0,
            paint_mode: PaintMode::Overwrite,
            autosave: true,
            user_name: None,
            role: Role::Annotator,
            learn: LearnSettings::default(),
            dji_sdk: None,
            wand_source: crate::edit::assist::WandSource::Rgb,
            wand_tolerance: 12,
            calibration: CalibrationSettings::default(),
            segment: SegmentSettings::default(),
        }
    }
}

/// Errors reading or writing the settings file.
#[derive(Debug, thiserror::Error)]
pub enum SettingsError {
    /// Read or write failed.
    #[error("cannot access settings {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// The file is not valid settings JSON.
    #[error("malformed settings {path}: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// Parser error.
        source: serde_json::Error,
    },
}

impl Settings {
    /// What the panes show by default: the two modalities on top, the labels over each below.
    pub const DEFAULT_PANES: [PaneContent; MAX_PANES] =
        [PaneContent::Rgb, PaneContent::Thermal, PaneContent::LabelsOverRgb, PaneContent::LabelsOverThermal];

    /// What pane `i` shows.
    pub fn pane(&self, i: usize) -> PaneContent {
        self.panes.get(i).copied().unwrap_or(Self::DEFAULT_PANES[i % MAX_PANES])
    }

    /// Sets what pane `i` (< [`MAX_PANES`]) shows.
    pub fn set_pane(&mut self, i: usize, content: PaneContent) {
        self.normalise();
        if let Some(slot) = self.panes.get_mut(i) {
            *slot = content;
        }
    }

    /// The contents of the panes the layout shows.
    pub fn visible_panes(&self) -> Vec<PaneContent> {
        (0..self.layout.pane_count()).map(|i| self.pane(i)).collect()
    }

    /// Pads or cuts `panes` to [`MAX_PANES`] (files of older versions had three).
    fn normalise(&mut self) {
        self.panes.truncate(MAX_PANES);
        while self.panes.len() < MAX_PANES {
            self.panes.push(Self::DEFAULT_PANES[self.panes.len()]);
        }
    }

    /// The settings file: `$RGBT_LABEL_CONFIG_DIR/settings.json`, else
    /// `$XDG_CONFIG_HOME/rgbt-label/settings.json`, else `~/.config/rgbt-label/settings.json`.
    pub fn default_path() -> PathBuf {
        let dir = std::env::var_os("RGBT_LABEL_CONFIG_DIR")
            .map(PathBuf::from)
            .or_else(|| std::env::var_os("XDG_CONFIG_HOME").map(|d| PathBuf::from(d).join("rgbt-label")))
            .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config").join("rgbt-label")))
            .unwrap_or_else(|| PathBuf::from(".rgbt-label"));
        dir.join("settings.json")
    }

    /// Loads settings; a missing file gives the defaults.
    pub fn load(path: &Path) -> Result<Self, SettingsError> {
        match crate::base::files::read_bounded_text(path, crate::base::files::MAX_SMALL_FILE) {
            Ok(text) => {
                let mut settings: Self = serde_json::from_str(&text)
                    .map_err(|source| SettingsError::Json { path: path.to_owned(), source })?;
                settings.normalise();
                Ok(settings)
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Self::default()),
            Err(source) => Err(SettingsError::Io { path: path.to_owned(), source }),
        }
    }

    /// Saves settings atomically, creating the folder.
    pub fn save(&self, path: &Path) -> Result<(), SettingsError> {
        let io = |source| SettingsError::Io { path: path.to_owned(), source };
        let text = serde_json::to_string_pretty(self)
            .map_err(|source| SettingsError::Json { path: path.to_owned(), source })?;
        crate::base::raster::write_file_atomic(path, text.as_bytes()).map_err(io)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_tile_the_area_without_overlap_and_cycle() {
        for layout in PaneLayout::ALL {
            let cells = layout.cells(1000.0, 600.0, 6.0);
            assert_eq!(cells.len(), layout.pane_count(), "{layout:?}");
            let area: f32 = cells.iter().map(|c| c[2] * c[3]).sum();
            let (cols, rows) = layout.grid();
            let gaps = 6.0 * (cols as f32 - 1.0) * 600.0 + 6.0 * (rows as f32 - 1.0) * 1000.0;
            assert!((area + gaps - 600_000.0).abs() < 40.0 * (cols * rows) as f32, "{layout:?}: {area}");
            for (i, a) in cells.iter().enumerate() {
                assert!(a[0] + a[2] <= 1000.01 && a[1] + a[3] <= 600.01, "{layout:?}: {a:?} outside");
                for b in &cells[i + 1..] {
                    let apart =
                        a[0] + a[2] <= b[0] || b[0] + b[2] <= a[0] || a[1] + a[3] <= b[1] || b[1] + b[3] <= a[1];
                    assert!(apart, "{layout:?}: {a:?} overlaps {b:?}");
                }
            }
        }
        assert_eq!(PaneLayout::Stacked.cells(1000.0, 600.0, 0.0)[1], [0.0, 300.0, 1000.0, 300.0]);
        let mut l = PaneLayout::Single;
        for _ in 0..PaneLayout::ALL.len() {
            l = l.next();
        }
        assert_eq!(l, PaneLayout::Single);
    }

    #[test]
    fn round_trip_and_old_files_load_with_defaults() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub/settings.json");
        assert_eq!(Settings::load(&path).unwrap(), Settings::default());
        let s = Settings { brush_radius: 21.0, last_frame: Some("x".into()), ..Default::default() };
        s.save(&path).unwrap();
        assert_eq!(Settings::load(&path).unwrap(), s);
        std::fs::write(&path, r#"{"brush_radius": 3.0}"#).unwrap();
        let old = Settings::load(&path).unwrap();
        assert_eq!(old.brush_radius, 3.0);
        assert_eq!(old.layout, PaneLayout::Grid);
        // A file of a version with three panes gets the fourth from the defaults.
        std::fs::write(&path, r#"{"panes": ["Thermal", "Rgb", "Errors"]}"#).unwrap();
        let three = Settings::load(&path).unwrap();
        assert_eq!(three.panes.len(), MAX_PANES);
        assert_eq!(three.pane(2), PaneContent::Errors);
        assert_eq!(three.pane(3), PaneContent::LabelsOverThermal);
        std::fs::write(&path, "{").unwrap();
        assert!(Settings::load(&path).unwrap_err().to_string().contains("settings.json"));
    }
}
