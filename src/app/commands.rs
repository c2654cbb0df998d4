//! Every user action with its name, help text and shortcut, in one table, so that menus, buttons,
//! hotkeys and the help window cannot disagree.

use egui::{Key, KeyboardShortcut, Modifiers};

/// An action the user can trigger.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Command {
    /// Open a dataset folder.
    Open,
    /// Save the current frame's labels.
    Save,
    /// Close the window (unsaved edits are saved or asked about first).
    Quit,
    /// Undo the last gesture.
    Undo,
    /// Redo.
    Redo,
    /// Previous frame.
    PrevFrame,
    /// Next frame.
    NextFrame,
    /// First frame in the list.
    FirstFrame,
    /// Last frame in the list.
    LastFrame,
    /// Brush tool.
    Brush,
    /// Eraser tool.
    Eraser,
    /// Flood-fill tool.
    Fill,
    /// Polygon tool.
    Polygon,
    /// Smaller brush.
    BrushSmaller,
    /// Larger brush.
    BrushLarger,
    /// Toggle Overwrite / Preserve.
    TogglePaintMode,
    /// Protect or unprotect the selected class.
    ToggleProtect,
    /// Fit the image to the panes.
    Fit,
    /// One image pixel per screen pixel.
    ActualSize,
    /// Toggle outline-only labels.
    ToggleOutline,
    /// Switch thermal between 8-bit AGC and raw 16-bit.
    ToggleThermalSource,
    /// Fill the polygon being drawn.
    FinishPolygon,
    /// Cancel the polygon being drawn.
    CancelPolygon,
    /// Remove the polygon's last vertex.
    RemoveVertex,
    /// Show the hotkey table.
    Help,
    /// Submit (or resubmit after a rejection) the current frame.
    Submit,
    /// Verify the current frame.
    Verify,
    /// Reject (or reopen a verified frame) with an issue.
    Reject,
    /// Go to the next frame of your queue.
    NextTask,
    /// The issue tool.
    IssueTool,
    /// Show pixels changed since the last submitted or verified version.
    ShowChanges,
    /// Progress dashboard.
    Dashboard,
    /// Model review window.
    ModelReview,
    /// Statistics window.
    Statistics,
    /// Calibration window (calibrate an RGB-thermal rig from board captures).
    Calibration,
    /// Thermal camera window (object parameters, visible-to-thermal mapping of camera files).
    ThermalCamera,
    /// Export labels in another tool's format.
    ExportLabels,
    /// Import labels from another tool's files.
    ImportLabels,
    /// Train network window (train PSTNet / MFNet on the verified frames, pre-label the rest).
    TrainNetwork,
    /// Send the frame back for relabel with an issue at the selected error region.
    SendBack,
    /// Training-scribble brush of the pixel classifier.
    Scribble,
    /// Magic wand (region grow on the chosen modality).
    Wand,
    /// Segment tool (click / box prompts through a SAM-family model).
    Segment,
    /// Only paint where thermal is inside the chosen range.
    ToggleThermalRange,
    /// Train the pixel classifier now and predict the frame.
    Train,
    /// Retrain after every scribble stroke.
    ToggleLive,
    /// Copy the prediction into the labels.
    AcceptPrediction,
    /// Next pane layout (1, 2 side by side, 2 stacked, 3, 2 × 2).
    CycleLayout,
    /// Hide or show the frame list and the tools panel.
    TogglePanels,
    /// Type another user name (a shared machine).
    SwitchUser,
    /// Blink the Alignment check pane between RGB and thermal.
    BlinkAlignment,
}

impl Command {
    /// Every command, in help-table order.
    pub const ALL: [Command; 51] = [
        Command::Open,
        Command::Save,
        Command::Quit,
        Command::Undo,
        Command::Redo,
        Command::PrevFrame,
        Command::NextFrame,
        Command::FirstFrame,
        Command::LastFrame,
        Command::Brush,
        Command::Eraser,
        Command::Fill,
        Command::Polygon,
        Command::BrushSmaller,
        Command::BrushLarger,
        Command::TogglePaintMode,
        Command::ToggleProtect,
        Command::Fit,
        Command::ActualSize,
        Command::ToggleOutline,
        Command::ToggleThermalSource,
        Command::FinishPolygon,
        Command::CancelPolygon,
        Command::RemoveVertex,
        Command::Help,
        Command::Submit,
        Command::Verify,
        Command::Reject,
        Command::NextTask,
        Command::IssueTool,
        Command::ShowChanges,
        Command::Dashboard,
        Command::ModelReview,
        Command::Statistics,
        Command::Calibration,
        Command::ThermalCamera,
        Command::ExportLabels,
        Command::ImportLabels,
        Command::TrainNetwork,
        Command::SendBack,
        Command::Scribble,
        Command::Wand,
        Command::Segment,
        Command::ToggleThermalRange,
        Command::Train,
        Command::ToggleLive,
        Command::AcceptPrediction,
        Command::CycleLayout,
        Command::TogglePanels,
        Command::SwitchUser,
        Command::BlinkAlignment,
    ];

    /// Short name for menus and buttons.
    pub fn text(self) -> &'static str {
        match self {
            Command::Open => "Open dataset…",
            Command::Save => "Save",
            Command::Quit => "Quit",
            Command::Undo => "Undo",
            Command::Redo => "Redo",
            Command::PrevFrame => "Previous frame",
            Command::NextFrame => "Next frame",
            Command::FirstFrame => "First frame",
            Command::LastFrame => "Last frame",
            Command::Brush => "Brush",
            Command::Eraser => "Eraser",
            Command::Fill => "Fill",
            Command::Polygon => "Polygon",
            Command::BrushSmaller => "Smaller brush",
            Command::BrushLarger => "Larger brush",
            Command::TogglePaintMode => "Overwrite / Preserve",
            Command::ToggleProtect => "Protect selected class",
            Command::Fit => "Fit",
            Command::ActualSize => "1:1",
            Command::ToggleOutline => "Outline only",
            Command::ToggleThermalSource => "Thermal 8-bit / raw / °C",
            Command::FinishPolygon => "Fill polygon / commit wand or segment",
            Command::CancelPolygon => "Cancel polygon / wand / segment",
            Command::RemoveVertex => "Remove last vertex",
            Command::Help => "Hotkeys",
            Command::Submit => "Submit",
            Command::Verify => "Verify",
            Command::Reject => "Reject",
            Command::NextTask => "Next task",
            Command::IssueTool => "Issue tool",
            Command::ShowChanges => "Show changes",
            Command::Dashboard => "Dashboard",
            Command::ModelReview => "Model review",
            Command::Statistics => "Statistics",
            Command::Calibration => "Calibrate rig…",
            Command::ThermalCamera => "Thermal camera…",
            Command::ExportLabels => "Export…",
            Command::ImportLabels => "Import…",
            Command::TrainNetwork => "Train network…",
            Command::SendBack => "Send back at error region",
            Command::Scribble => "Scribble",
            Command::Wand => "Wand",
            Command::Segment => "Segment",
            Command::ToggleThermalRange => "Thermal range only",
            Command::Train => "Train now",
            Command::ToggleLive => "Live training",
            Command::AcceptPrediction => "Accept prediction",
            Command::CycleLayout => "Next pane layout",
            Command::BlinkAlignment => "Blink RGB / thermal",
            Command::TogglePanels => "Hide / show side panels",
            Command::SwitchUser => "Switch user…",
        }
    }

    /// What it does, for tooltips and the help table.
    pub fn help(self) -> &'static str {
        match self {
            Command::Open => "Open a PST900 or MFNet dataset folder (or drop a folder on the window)",
            Command::Save => "Save the current frame's labels (atomic; the first original is kept in labels_orig/)",
            Command::Quit => "Close rgbt-label (unsaved edits are saved, or asked about when autosave is off)",
            Command::Undo => "Undo the last gesture (stroke, fill or polygon)",
            Command::Redo => "Redo the last undone gesture",
            Command::PrevFrame => "Go to the previous frame in the list (autosaves)",
            Command::NextFrame => "Go to the next frame in the list (autosaves)",
            Command::FirstFrame => "Go to the first frame in the list",
            Command::LastFrame => "Go to the last frame in the list",
            Command::Brush => "Paint the selected class with a round brush",
            Command::Eraser => "Paint background (id 0)",
            Command::Fill => "Flood-fill the 4-connected region under the cursor",
            Command::Polygon => "Click vertices, Enter or double-click fills, Esc cancels",
            Command::BrushSmaller => "Brush radius down",
            Command::BrushLarger => "Brush radius up",
            Command::TogglePaintMode => "Overwrite paints over anything; Preserve paints only over background",
            Command::ToggleProtect => "Protected classes are never painted over or erased",
            Command::Fit => "Fit the whole frame in the panes",
            Command::ActualSize => "Zoom to one image pixel per screen pixel",
            Command::ToggleOutline => "Draw label borders only",
            Command::ToggleThermalSource => {
                "Show the camera's 8-bit AGC image, the raw 16-bit counts, or °C (radiometric files)"
            }
            Command::FinishPolygon => "Fill the polygon being drawn, or commit the wand region or the segment mask",
            Command::CancelPolygon => "Drop the polygon being drawn, the wand region or the segment prompt",
            Command::RemoveVertex => "Remove the polygon's last vertex",
            Command::Help => "Show this table",
            Command::Submit => "Annotator: say the frame is done (resubmit after a rejection)",
            Command::Verify => "Verifier: accept the frame's labels",
            Command::Reject => "Verifier: send the frame back with the pinned issue (reopens a verified frame)",
            Command::NextTask => "Go to the next frame of your queue (rejected frames first)",
            Command::IssueTool => "Pin a review issue: click a point or drag a box",
            Command::ShowChanges => "Overlay pixels changed since the last submitted or verified version",
            Command::Dashboard => "Progress per state, annotator and verifier",
            Command::ModelReview => "Prediction sets, errors, worst-first sorting, confusion matrix, A vs B",
            Command::Statistics => "Class shares, per-class IoU and frames per state as bar charts",
            Command::Calibration => "Calibrate an RGB-thermal rig from captures of the passive board",
            Command::ExportLabels => {
                "Write labels (and images) as CVAT masks, COCO, labelme, Datumaro or a clean copy of the dataset"
            }
            Command::ImportLabels => {
                "Read labels from CVAT masks, COCO, labelme or Datumaro into this dataset's frames"
            }
            Command::TrainNetwork => {
                "Train PSTNet or MFNet with PyTorch on the verified frames, then pre-label the rest, least certain first"
            }
            Command::ThermalCamera => {
                "Camera files: emissivity, distance, reflected and air temperature, humidity; move the thermal over the visible image"
            }
            Command::SendBack => "Verifier: reject with an issue pinned to the largest selected error region",
            Command::Scribble => "Paint training scribbles for the pixel classifier (a layer apart from the label)",
            Command::Wand => {
                "Click to grow a region in the chosen modality, drag to change the tolerance, Enter commits"
            }
            Command::Segment => {
                "Click an object (Shift-click: not this), or drag a box: a Segment-Anything model outlines it; Enter commits"
            }
            Command::ToggleThermalRange => {
                "Brush, fill, polygon, wand and segment change only pixels whose thermal is in range"
            }
            Command::Train => "Train the pixel classifier on the scribbles and predict this frame",
            Command::ToggleLive => "Retrain and predict in the background after every scribble stroke",
            Command::AcceptPrediction => {
                "Copy the prediction into the label (one undo step), with the Learn panel's filters"
            }
            Command::CycleLayout => "Cycle the pane layouts: 1 pane, 2 side by side, 2 stacked, 3 in a row, 2 × 2",
            Command::BlinkAlignment => "Alignment check pane: show thermal instead of RGB and back, to see edges jump",
            Command::TogglePanels => "Hide the frame list and the tools panel so the panes get the whole window",
            Command::SwitchUser => "Type another user name in the Review panel (Enter switches; the role stays)",
        }
    }

    /// Keyboard shortcuts, the main one first (menus and buttons show that one; the help table
    /// lists all).
    pub fn shortcuts(self) -> &'static [KeyboardShortcut] {
        match self {
            Command::Open => const { &[cmd(Key::O)] },
            Command::Save => const { &[cmd(Key::S)] },
            Command::Quit => const { &[cmd(Key::Q)] },
            Command::Undo => const { &[cmd(Key::Z)] },
            Command::Redo => const { &[CMD_SHIFT_Z, cmd(Key::Y)] },
            Command::PrevFrame => const { &[plain(Key::A), plain(Key::ArrowLeft)] },
            Command::NextFrame => const { &[plain(Key::D), plain(Key::ArrowRight)] },
            Command::FirstFrame => const { &[plain(Key::Home)] },
            Command::LastFrame => const { &[plain(Key::End)] },
            Command::Brush => const { &[plain(Key::B)] },
            Command::Eraser => const { &[plain(Key::E)] },
            Command::Fill => const { &[plain(Key::G)] },
            Command::Polygon => const { &[plain(Key::P)] },
            Command::BrushSmaller => const { &[plain(Key::OpenBracket)] },
            Command::BrushLarger => const { &[plain(Key::CloseBracket)] },
            Command::TogglePaintMode => const { &[plain(Key::M)] },
            Command::ToggleProtect => const { &[plain(Key::L)] },
            Command::Fit => const { &[plain(Key::F)] },
            Command::ActualSize => const { &[plain(Key::Z)] },
            Command::ToggleOutline => const { &[plain(Key::O)] },
            Command::ToggleThermalSource => const { &[plain(Key::T)] },
            Command::FinishPolygon => const { &[plain(Key::Enter)] },
            Command::CancelPolygon => const { &[plain(Key::Escape)] },
            Command::RemoveVertex => const { &[plain(Key::Backspace)] },
            Command::Help => const { &[plain(Key::F1)] },
            Command::Submit => const { &[cmd(Key::Enter)] },
            Command::Verify => const { &[plain(Key::V)] },
            Command::Reject => const { &[plain(Key::R)] },
            Command::NextTask => const { &[plain(Key::N)] },
            Command::IssueTool => const { &[plain(Key::I)] },
            Command::ShowChanges => const { &[plain(Key::C)] },
            Command::Dashboard => const { &[plain(Key::F2)] },
            Command::ModelReview => const { &[plain(Key::F3)] },
            Command::Statistics => const { &[plain(Key::F4)] },
            Command::Calibration => const { &[plain(Key::F5)] },
            Command::ThermalCamera => const { &[plain(Key::F6)] },
            Command::ExportLabels => const { &[cmd(Key::E)] },
            Command::TrainNetwork => const { &[plain(Key::F7)] },
            Command::ImportLabels => const { &[cmd(Key::I)] },
            Command::SendBack => const { &[plain(Key::X)] },
            Command::Scribble => const { &[plain(Key::S)] },
            Command::Wand => const { &[plain(Key::W)] },
            Command::Segment => const { &[shift(Key::W)] },
            Command::ToggleThermalRange => const { &[plain(Key::K)] },
            Command::Train => const { &[plain(Key::U)] },
            Command::ToggleLive => const { &[plain(Key::J)] },
            Command::AcceptPrediction => const { &[plain(Key::Q)] },
            Command::CycleLayout => const { &[plain(Key::Y)] },
            Command::BlinkAlignment => const { &[plain(Key::Backtick)] },
            Command::TogglePanels => const { &[cmd(Key::B), plain(Key::F11)] },
            Command::SwitchUser => const { &[cmd(Key::U)] },
        }
    }

    /// The main keyboard shortcut.
    pub fn shortcut(self) -> Option<KeyboardShortcut> {
        self.shortcuts().first().copied()
    }

    /// Every shortcut as text, "Ctrl+Shift+Z or Ctrl+Y".
    pub fn shortcuts_text(self) -> String {
        self.shortcuts().iter().map(|s| shortcut_text(*s)).collect::<Vec<_>>().join(" or ")
    }

    /// The main shortcut as text, e.g. "Ctrl+Shift+Z".
    pub fn shortcut_text(self) -> String {
        self.shortcut().map_or_else(String::new, shortcut_text)
    }

    /// Every (shortcut, command) pair, those with modifiers first, so that Ctrl+Shift+Z is matched
    /// before Ctrl+Z and Z.
    pub fn in_match_order() -> impl Iterator<Item = (KeyboardShortcut, Command)> {
        let mut all: Vec<(KeyboardShortcut, Command)> =
            Self::ALL.iter().flat_map(|&c| c.shortcuts().iter().map(move |&s| (s, c))).collect();
        all.sort_by_key(|(s, _)| -(s.modifiers.command as i32 * 2 + s.modifiers.shift as i32));
        all.into_iter()
    }
}

const fn plain(key: Key) -> KeyboardShortcut {
    KeyboardShortcut::new(Modifiers::NONE, key)
}

const fn shift(key: Key) -> KeyboardShortcut {
    KeyboardShortcut::new(Modifiers::SHIFT, key)
}

const fn cmd(key: Key) -> KeyboardShortcut {
    KeyboardShortcut::new(Modifiers::COMMAND, key)
}

const CMD_SHIFT_Z: KeyboardShortcut = KeyboardShortcut::new(Modifiers::COMMAND.plus(Modifiers::SHIFT), Key::Z);

/// A shortcut as text, e.g. "Ctrl+Shift+Z".
fn shortcut_text(s: KeyboardShortcut) -> String {
    let mut parts = Vec::new();
    if s.modifiers.command && s.modifiers.shift {
        parts.push("Ctrl+Shift".to_owned());
    } else if s.modifiers.command {
        parts.push("Ctrl".to_owned());
    } else if s.modifiers.shift {
        parts.push("Shift".to_owned());
    }
    parts.push(match s.logical_key {
        Key::Escape => "Esc".to_owned(),
        Key::OpenBracket => "[".to_owned(),
        Key::CloseBracket => "]".to_owned(),
        Key::Backtick => "`".to_owned(),
        k => k.name().to_owned(),
    });
    parts.join("+")
}

/// Keys that are held rather than pressed, listed in the help table.
pub const HELD_KEYS: [(&str, &str); 5] = [
    ("H (hold)", "Hide labels while held"),
    ("Space (hold) + drag", "Pan"),
    ("Middle drag", "Pan"),
    ("Wheel", "Zoom around the cursor"),
    ("Right drag (raw 16-bit)", "Window / level: horizontal = width, vertical = level"),
];

/// Digit keys choose classes.
pub const DIGIT_KEYS: [Key; 10] =
    [Key::Num0, Key::Num1, Key::Num2, Key::Num3, Key::Num4, Key::Num5, Key::Num6, Key::Num7, Key::Num8, Key::Num9];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shortcuts_are_unique_and_the_user_guide_lists_them() {
        let guide = include_str!("../../docs/USER_GUIDE.md");
        let mut seen = std::collections::HashSet::new();
        for c in Command::ALL {
            assert!(!c.shortcuts().is_empty(), "{c:?} has no shortcut");
            for &s in c.shortcuts() {
                assert!(
                    seen.insert((s.modifiers.command, s.modifiers.shift, s.logical_key)),
                    "{c:?} shares a shortcut"
                );
                let text = shortcut_text(s);
                assert!(guide.contains(&text), "docs/USER_GUIDE.md does not mention {text} ({c:?})");
            }
        }
        assert_eq!(Command::Redo.shortcuts_text(), "Ctrl+Shift+Z or Ctrl+Y");
        assert_eq!(Command::NextFrame.shortcuts_text(), "D or Right");
    }
}
