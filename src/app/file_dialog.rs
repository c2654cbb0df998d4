//! Choosing a file or folder: a path entry of the app's own (completion with Tab, recent folders,
//! checked before it is accepted), with the desktop's native dialog one button away. The native
//! dialog needs a desktop portal (or GTK) that a lab machine, a remote session or a bare X server
//! often lacks, and there it returns nothing without saying why; the app's own dialog always works,
//! so no button that asks for a path is ever dead.

use std::path::{Path, PathBuf};

use egui::{Key, Modifiers};

use crate::predict::network::Architecture;

/// What a chosen path is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PathPurpose {
    /// A dataset folder to open.
    OpenDataset,
    /// A folder of prediction PNGs for model review, as set A or B.
    PredictionFolder {
        /// As set B (else A).
        as_b: bool,
    },
    /// Network weights (a checkpoint, or an ONNX graph) of this architecture.
    NetworkWeights(Architecture),
    /// Where to save the pixel classifier.
    SaveModel,
    /// A saved pixel classifier to load.
    LoadModel,
    /// A folder of calibration capture pairs.
    CalibrationFolder,
    /// Where to save a calibration file.
    SaveCalibration,
    /// A rig calibration for a camera folder's thermal-to-visible mapping.
    CameraCalibration,
    /// DJI's Thermal SDK library (or its folder), for °C of DJI R-JPEGs.
    DjiSdk,
    /// Another tool's labels to import (a folder, or a COCO / labelme JSON file).
    ImportSource,
    /// A class map for an import.
    ImportMap,
    /// A new folder to export into.
    ExportDestination,
    /// The Segment tool's image encoder.
    SegmentEncoder,
    /// The Segment tool's prompt decoder.
    SegmentDecoder,
    /// The initial weights of a training run.
    TrainInit,
    /// The folder of a training run.
    TrainRunFolder,
}

/// What kind of path a purpose needs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PathKind {
    /// An existing folder.
    Folder,
    /// An existing regular file with one of these extensions (any, when empty).
    ExistingFile(&'static [&'static str]),
    /// A file to write, in an existing folder, with this extension.
    NewFile(&'static str),
    /// An existing file or folder.
    Existing,
    /// A folder to create (or an empty one), in an existing folder.
    NewFolder,
}

impl PathPurpose {
    /// The dialog's title.
    pub fn title(self) -> &'static str {
        match self {
            PathPurpose::OpenDataset => "Open dataset folder",
            PathPurpose::PredictionFolder { as_b: false } => "Folder of prediction PNGs (set A)",
            PathPurpose::PredictionFolder { as_b: true } => "Folder of prediction PNGs (set B)",
            PathPurpose::NetworkWeights(Architecture::Onnx) => "ONNX graph",
            PathPurpose::NetworkWeights(_) => "Network checkpoint (.pth, .pt, .safetensors)",
            PathPurpose::SaveModel => "Save the pixel classifier as",
            PathPurpose::LoadModel => "Pixel classifier to load (.rgbtrf)",
            PathPurpose::CalibrationFolder => "Folder of capture pairs (rgb/ and thermal/)",
            PathPurpose::SaveCalibration => "Save the calibration as",
            PathPurpose::CameraCalibration => "Rig calibration (its RGB camera is the visible one)",
            PathPurpose::DjiSdk => "DJI Thermal SDK: libdirp.so / libdirp.dll, or the SDK's folder",
            PathPurpose::ImportSource => "Labels to import (a folder, or a COCO / labelme .json)",
            PathPurpose::ImportMap => "Class map (.json or .txt: source name -> class)",
            PathPurpose::ExportDestination => "Export into (a new or empty folder)",
            PathPurpose::SegmentEncoder => "Segment Anything image encoder (.onnx)",
            PathPurpose::SegmentDecoder => "Segment Anything prompt decoder (.onnx)",
            PathPurpose::TrainInit => "Initial weights (.pth, .pt, .safetensors)",
            PathPurpose::TrainRunFolder => "Run folder (a new or empty folder)",
        }
    }

    /// The file name a new file of this purpose is offered as (without extension).
    pub fn suggested_stem(self) -> &'static str {
        match self {
            PathPurpose::SaveCalibration => "calibration",
            _ => "forest",
        }
    }

    /// The kind of path it needs.
    pub fn kind(self) -> PathKind {
        match self {
            PathPurpose::OpenDataset | PathPurpose::PredictionFolder { .. } | PathPurpose::CalibrationFolder => {
                PathKind::Folder
            }
            PathPurpose::NetworkWeights(Architecture::Onnx) => PathKind::ExistingFile(&["onnx"]),
            PathPurpose::NetworkWeights(_) => PathKind::ExistingFile(&["pth", "pt", "safetensors"]),
            PathPurpose::SaveModel => PathKind::NewFile("rgbtrf"),
            PathPurpose::LoadModel => PathKind::ExistingFile(&["rgbtrf"]),
            PathPurpose::SaveCalibration => PathKind::NewFile("json"),
            PathPurpose::CameraCalibration => PathKind::ExistingFile(&["json"]),
            PathPurpose::DjiSdk => PathKind::ExistingFile(&["so", "dll"]),
            PathPurpose::ImportSource => PathKind::Existing,
            PathPurpose::ImportMap => PathKind::ExistingFile(&["json", "txt"]),
            PathPurpose::ExportDestination => PathKind::NewFolder,
            PathPurpose::SegmentEncoder | PathPurpose::SegmentDecoder => PathKind::ExistingFile(&["onnx"]),
            PathPurpose::TrainInit => PathKind::ExistingFile(&["pth", "pt", "safetensors"]),
            PathPurpose::TrainRunFolder => PathKind::NewFolder,
        }
    }
}

impl PathKind {
    /// Whether `path` is acceptable: the reason when not.
    pub fn check(self, path: &Path) -> Result<(), String> {
        if path.as_os_str().is_empty() {
            return Err("type a path".into());
        }
        let shown = path.display();
        match self {
            PathKind::Folder if path.is_dir() => Ok(()),
            PathKind::Folder if path.exists() => Err(format!("{shown} is not a folder")),
            PathKind::Folder => Err(format!("{shown} does not exist")),
            PathKind::ExistingFile(extensions) => {
                if !path.is_file() {
                    return Err(if path.is_dir() {
                        format!("{shown} is a folder; pick a file in it")
                    } else {
                        format!("{shown} does not exist")
                    });
                }
                if !extensions.is_empty() && !has_extension(path, extensions) {
                    return Err(format!("{shown} is not a .{} file", extensions.join(" / .")));
                }
                Ok(())
            }
            PathKind::NewFile(_) if path.is_dir() => Err(format!("{shown} is a folder; add a file name")),
            PathKind::NewFile(_) => match path.parent().filter(|p| !p.as_os_str().is_empty()) {
                Some(parent) if !parent.is_dir() => Err(format!("folder {} does not exist", parent.display())),
                _ => Ok(()),
            },
            PathKind::Existing if path.exists() => Ok(()),
            PathKind::Existing => Err(format!("{shown} does not exist")),
            PathKind::NewFolder if path.is_file() => Err(format!("{shown} is a file")),
            PathKind::NewFolder
                if path.is_dir() && std::fs::read_dir(path).map_or(true, |mut d| d.next().is_some()) =>
            {
                Err(format!("{shown} is not empty; name a new folder"))
            }
            PathKind::NewFolder => match path.parent().filter(|p| !p.as_os_str().is_empty()) {
                Some(parent) if !parent.is_dir() => Err(format!("folder {} does not exist", parent.display())),
                _ => Ok(()),
            },
        }
    }

    /// Whether a directory entry is worth listing as a completion.
    fn lists(self, path: &Path, is_dir: bool) -> bool {
        match self {
            PathKind::Folder => is_dir,
            PathKind::ExistingFile(extensions) => is_dir || extensions.is_empty() || has_extension(path, extensions),
            PathKind::NewFile(extension) => is_dir || has_extension(path, &[extension]),
            PathKind::Existing => true,
            PathKind::NewFolder => is_dir,
        }
    }
}

fn has_extension(path: &Path, extensions: &[&str]) -> bool {
    path.extension().and_then(|e| e.to_str()).is_some_and(|e| extensions.iter().any(|x| x.eq_ignore_ascii_case(e)))
}

/// Most completions listed.
pub const MAX_COMPLETIONS: usize = 200;

/// The entries that complete `typed`: those of its folder (the text up to its last `/`) whose
/// names start with the rest, folders first (ending in `/`), then files of the right kind, sorted,
/// hidden ones only when the rest starts with a dot; at most [`MAX_COMPLETIONS`].
pub fn completions(typed: &str, kind: PathKind) -> Vec<String> {
    let (folder, prefix) = match typed.rfind('/') {
        Some(i) => (&typed[..=i], &typed[i + 1..]),
        None => ("", typed),
    };
    let dir = if folder.is_empty() { Path::new(".") } else { Path::new(folder) };
    let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
    let mut found: Vec<(bool, String)> = entries
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            if !name.starts_with(prefix) || (name.starts_with('.') && !prefix.starts_with('.')) {
                return None;
            }
            // Follows symbolic links, so a link to a folder completes as a folder.
            let is_dir = e.path().is_dir();
            kind.lists(&e.path(), is_dir).then(|| (is_dir, format!("{folder}{name}{}", if is_dir { "/" } else { "" })))
        })
        .take(10 * MAX_COMPLETIONS)
        .collect();
    found.sort_by(|a, b| b.0.cmp(&a.0).then_with(|| a.1.cmp(&b.1)));
    found.into_iter().take(MAX_COMPLETIONS).map(|(_, p)| p).collect()
}

/// The longest text that every completion starts with (what Tab fills in).
pub fn common_prefix(completions: &[String]) -> Option<String> {
    let first = completions.first()?;
    let mut end = first.len();
    for c in &completions[1..] {
        end = end.min(first.bytes().zip(c.bytes()).take_while(|(a, b)| a == b).count());
    }
    while !first.is_char_boundary(end) {
        end -= 1;
    }
    Some(first[..end].to_owned())
}

/// Most recent folders remembered.
pub const MAX_RECENT: usize = 8;

/// Puts `folder` first in `recent` (once), keeping at most [`MAX_RECENT`].
pub fn remember(recent: &mut Vec<PathBuf>, folder: &Path) {
    recent.retain(|p| p != folder);
    recent.insert(0, folder.to_owned());
    recent.truncate(MAX_RECENT);
}

/// The user's answer.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum PathAnswer {
    /// A path that passed its kind's check.
    Chosen(PathBuf),
    /// Closed without a choice.
    Cancelled,
}

/// The open dialog.
pub struct PathDialog {
    /// What the path is for.
    pub purpose: PathPurpose,
    /// The path being typed.
    pub text: String,
    message: Option<String>,
    focus: bool,
    /// The entry clicked last, when (egui time) and where: a second click soon after on the same
    /// spot, whatever the list shows there by then, is a double-click on that entry.
    last_entry: Option<(String, f64, egui::Rect)>,
}

impl PathDialog {
    /// A dialog for `purpose`, starting in `start` (a folder; with a trailing `/` so completion lists
    /// its entries), or the home folder.
    pub fn new(purpose: PathPurpose, start: Option<&Path>) -> Self {
        let start = start
            .map(Path::to_owned)
            .or_else(|| std::env::var_os("HOME").map(PathBuf::from))
            .map(|p| {
                let mut s = p.display().to_string();
                if !s.ends_with('/') {
                    s.push('/');
                }
                s
            })
            .unwrap_or_default();
        let text = match purpose.kind() {
            PathKind::NewFile(extension) => format!("{start}{}.{extension}", purpose.suggested_stem()),
            _ => start,
        };
        Self { purpose, text, message: None, focus: true, last_entry: None }
    }

    /// Checks the typed path; the answer when it passes, else the reason is shown.
    pub fn confirm(&mut self) -> Option<PathAnswer> {
        // Normalised ("a//b/" is "a/b"), so a folder is remembered and shown one way.
        let path: PathBuf = Path::new(self.text.trim()).components().collect();
        match self.purpose.kind().check(&path) {
            Ok(()) => Some(PathAnswer::Chosen(path)),
            Err(why) => {
                self.message = Some(why);
                None
            }
        }
    }

    /// The message shown under the field (why a path was refused, what the native dialog did).
    pub fn message(&self) -> Option<&str> {
        self.message.as_deref()
    }

    /// Shows the dialog; returns the answer once the user gives one.
    pub fn ui(&mut self, ctx: &egui::Context, recent: &[PathBuf]) -> Option<PathAnswer> {
        let mut answer = None;
        let mut open = true;
        let field_id = egui::Id::unique("path-dialog-field");
        // Tab completes while the field has focus (egui would move the focus on).
        let tab = ctx.memory(|m| m.has_focus(field_id)) && ctx.input_mut(|i| i.consume_key(Modifiers::NONE, Key::Tab));
        let kind = self.purpose.kind();
        let listed = completions(&self.text, kind);
        if tab && let Some(prefix) = common_prefix(&listed) {
            self.text = prefix;
            self.focus = true;
        }
        crate::app::dialogs::placed_window(self.purpose.title(), ctx, egui::Align2::CENTER_TOP)
            .id(egui::Id::unique("path-dialog"))
            .collapsible(false)
            .resizable(false)
            .default_width(560.0)
            .open(&mut open)
            .show(ctx, |ui| {
                let field = ui.add(
                    egui::TextEdit::singleline(&mut self.text)
                        .id(field_id)
                        .desired_width(540.0)
                        .hint_text("/path/to/… (Tab completes)"),
                );
                if std::mem::take(&mut self.focus) {
                    field.request_focus();
                    if let Some(mut state) = egui::TextEdit::load_state(ctx, field_id) {
                        let end = egui::text::CCursor::new(self.text.chars().count());
                        state.cursor.set_char_range(Some(egui::text::CCursorRange::one(end)));
                        state.store(ctx, field_id);
                    }
                }
                if field.lost_focus() && ui.input(|i| i.key_pressed(Key::Enter)) {
                    answer = self.confirm();
                }
                if let Some(m) = &self.message {
                    ui.colored_label(egui::Color32::from_rgb(230, 180, 90), m);
                }
                let current = self.text.clone();
                let fresh = completions(&current, kind);
                let (double, now) =
                    ui.input(|i| (i.pointer.button_double_clicked(egui::PointerButton::Primary), i.time));
                let first_click = self.last_entry.clone();
                egui::ScrollArea::vertical().id_salt("completions").max_height(220.0).show(ui, |ui| {
                    for c in fresh.iter().filter(|c| **c != current) {
                        let name = c.trim_end_matches('/').rsplit('/').next().unwrap_or(c);
                        let shown = if c.ends_with('/') { format!("{name}/") } else { name.to_owned() };
                        let entry = ui.selectable_label(false, shown).on_hover_text(c);
                        if entry.clicked() {
                            self.text = c.clone();
                            self.message = None;
                            self.focus = true;
                            self.last_entry = Some((c.clone(), now, entry.rect));
                        }
                    }
                });
                // Double-click chooses, as in every desktop file dialog: a file, or a folder where
                // a folder is asked for (elsewhere the first click has opened it). The first click
                // already listed what is inside, so the second lands on another row: the choice is
                // the row of the first.
                let pointer = ui.input(|i| i.pointer.interact_pos());
                if double
                    && let Some((c, _, _)) = first_click
                        .filter(|(_, at, rect)| now - at < 1.0 && pointer.is_some_and(|p| rect.expand(4.0).contains(p)))
                {
                    let chooses_folder = matches!(kind, PathKind::Folder | PathKind::Existing);
                    if !c.ends_with('/') || chooses_folder {
                        self.text = c.trim_end_matches('/').to_owned();
                        self.message = None;
                        answer = self.confirm();
                    }
                    self.last_entry = None;
                }
                if !recent.is_empty() {
                    ui.separator();
                    ui.label("Recent folders");
                    for r in recent {
                        if ui.selectable_label(false, r.display().to_string()).clicked() {
                            self.text = format!("{}/", r.display().to_string().trim_end_matches('/'));
                            self.message = None;
                            self.focus = true;
                        }
                    }
                }
                ui.separator();
                ui.horizontal(|ui| {
                    let ok = match kind {
                        PathKind::NewFile(_) => "Save",
                        PathKind::NewFolder => "Choose",
                        _ => "Open",
                    };
                    if ui.button(ok).clicked() {
                        answer = self.confirm();
                    }
                    if ui.button("Cancel").clicked() {
                        answer = Some(PathAnswer::Cancelled);
                    }
                    if ui
                        .button("System dialog…")
                        .on_hover_text("The desktop's own file dialog (needs a desktop portal or GTK)")
                        .clicked()
                    {
                        match native_dialog(self.purpose, &self.text) {
                            Some(path) => {
                                self.text = path.display().to_string();
                                answer = self.confirm();
                            }
                            None => {
                                self.message = Some(
                                    "The system dialog gave no path (cancelled, or no desktop portal is running): \
                                     type the path here"
                                        .into(),
                                )
                            }
                        }
                    }
                });
            });
        if !open || ctx.input(|i| i.key_pressed(Key::Escape)) {
            answer = Some(PathAnswer::Cancelled);
        }
        answer
    }
}

/// The desktop's dialog for `purpose`, starting near `typed`; `None` when it was cancelled or could
/// not open.
fn native_dialog(purpose: PathPurpose, typed: &str) -> Option<PathBuf> {
    let typed = Path::new(typed);
    let start = if typed.is_dir() { Some(typed) } else { typed.parent().filter(|p| p.is_dir()) };
    let mut dialog = rfd::FileDialog::new().set_title(purpose.title());
    if let Some(start) = start {
        dialog = dialog.set_directory(start);
    }
    match purpose.kind() {
        PathKind::Folder | PathKind::Existing => dialog.pick_folder(),
        PathKind::NewFolder => dialog.save_file(),
        PathKind::ExistingFile(extensions) => {
            if !extensions.is_empty() {
                dialog = dialog.add_filter(purpose.title(), extensions);
            }
            dialog.pick_file()
        }
        PathKind::NewFile(extension) => {
            let name = typed.file_name().map_or_else(|| format!("forest.{extension}"), |n| n.to_string_lossy().into());
            dialog.set_file_name(name).save_file()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn completion_lists_folders_first_then_files_of_the_kind_and_tab_fills_the_common_prefix() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        std::fs::create_dir_all(root.join("scenes_a")).unwrap();
        std::fs::create_dir_all(root.join("scenes_b")).unwrap();
        std::fs::create_dir_all(root.join(".hidden")).unwrap();
        std::fs::write(root.join("scenes.onnx"), b"x").unwrap();
        std::fs::write(root.join("scenes.txt"), b"x").unwrap();
        let base = format!("{}/", root.display());
        let typed = format!("{base}sce");
        let folders = completions(&typed, PathKind::Folder);
        assert_eq!(folders, [format!("{base}scenes_a/"), format!("{base}scenes_b/")]);
        let onnx = completions(&typed, PathKind::ExistingFile(&["onnx"]));
        assert_eq!(onnx, [format!("{base}scenes_a/"), format!("{base}scenes_b/"), format!("{base}scenes.onnx")]);
        assert_eq!(common_prefix(&folders), Some(format!("{base}scenes_")));
        assert_eq!(common_prefix(&onnx), Some(format!("{base}scenes")));
        assert!(completions(&base, PathKind::Folder).iter().all(|c| !c.contains(".hidden")), "hidden unless asked");
        assert_eq!(completions(&format!("{base}.h"), PathKind::Folder), [format!("{base}.hidden/")]);
        assert!(completions("/no/such/folder/x", PathKind::Folder).is_empty());
        assert_eq!(common_prefix(&["añb".into(), "añc".into()]), Some("añ".into()));
    }

    #[test]
    fn paths_are_checked_for_their_kind_before_they_are_accepted() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("m.rgbtrf");
        std::fs::write(&file, b"x").unwrap();
        assert!(PathKind::Folder.check(dir.path()).is_ok());
        assert!(PathKind::Folder.check(&file).unwrap_err().contains("not a folder"));
        assert!(PathKind::Folder.check(&dir.path().join("gone")).unwrap_err().contains("does not exist"));
        assert!(PathKind::ExistingFile(&["rgbtrf"]).check(&file).is_ok());
        assert!(PathKind::ExistingFile(&["onnx"]).check(&file).unwrap_err().contains(".onnx"));
        assert!(PathKind::ExistingFile(&["onnx"]).check(dir.path()).unwrap_err().contains("is a folder"));
        assert!(PathKind::NewFile("rgbtrf").check(&dir.path().join("new.rgbtrf")).is_ok());
        assert!(PathKind::NewFile("rgbtrf").check(&dir.path().join("no/new.rgbtrf")).unwrap_err().contains("folder"));
        assert!(PathKind::Folder.check(Path::new("")).is_err());
        let mut d = PathDialog::new(PathPurpose::OpenDataset, Some(dir.path()));
        d.text = file.display().to_string();
        assert_eq!(d.confirm(), None);
        assert!(d.message().unwrap().contains("not a folder"));
        d.text = dir.path().display().to_string();
        assert_eq!(d.confirm(), Some(PathAnswer::Chosen(dir.path().to_owned())));
    }

    #[test]
    fn recent_folders_keep_the_latest_first_once() {
        let mut recent = Vec::new();
        for i in 0..12 {
            remember(&mut recent, Path::new(&format!("/d{i}")));
        }
        remember(&mut recent, Path::new("/d5"));
        assert_eq!(recent.len(), MAX_RECENT);
        assert_eq!(recent[0], Path::new("/d5"));
        assert_eq!(recent[1], Path::new("/d11"));
        assert_eq!(recent.iter().filter(|p| *p == Path::new("/d5")).count(), 1);
    }
}
