//! The Export… and Import… windows (File menu, Ctrl+E / Ctrl+I): the format, which frames, the
//! destination; for an import the source, an optional class map, and the class mapping with pixel
//! counts and the frames that would be skipped, shown before anything is written. Reading, export
//! and import run as background jobs on a dataset opened for them (progress through the job's
//! counter); after an import the dataset is opened again so that the window shows what was written.

use std::path::{Path, PathBuf};

use crate::app::WorkbenchApp;
use crate::app::file_dialog::PathPurpose;
use crate::base::jobs::Job;
use crate::dataset::Dataset;
use crate::interchange::InterchangeFormat;
use crate::interchange::coco::CocoMasks;
use crate::interchange::export::{ExportOptions, ExportSummary};
use crate::interchange::import::{ImportOptions, ImportReport, Source};
use crate::interchange::mapping::{self, MatchKind};
use crate::workflow::FrameState;
use crate::workflow::export::Selection;

/// A source read and mapped, for the inputs it was read with.
pub struct Prepared {
    /// Format, source and map path as they were when read.
    pub key: (InterchangeFormat, String, String),
    /// What was read, mapped.
    pub source: Source,
    /// What an import with "overwrite" ticked would do (a dry run on the files as they are).
    pub plan: ImportReport,
}

type ReadResult = Result<Prepared, String>;

/// State of the two windows.
pub struct InterchangeWindow {
    /// The Export window is shown.
    pub export_open: bool,
    /// The Import window is shown.
    pub import_open: bool,
    /// Export format.
    pub export_format: InterchangeFormat,
    /// Frames in this state (`None`: every labelled frame).
    pub only: Option<FrameState>,
    /// Only this split.
    pub split: Option<String>,
    /// COCO as RLE instead of polygons.
    pub coco_rle: bool,
    /// Write the images too.
    pub images: bool,
    /// Export folder.
    pub destination: String,
    /// Import format.
    pub import_format: InterchangeFormat,
    /// What to import.
    pub source: String,
    /// Class map file (may be empty).
    pub map: String,
    /// Overwrite submitted / verified frames.
    pub force: bool,
    /// The last source read (or why it could not be).
    pub prepared: Option<ReadResult>,
    read_job: Option<Job<ReadResult>>,
    import_job: Option<Job<Result<ImportReport, String>>>,
    export_job: Option<Job<Result<ExportSummary, String>>>,
    /// What the last export did (for the dataset open now).
    pub last_export: Option<String>,
    /// What the last import did (for the dataset open now).
    pub last_import: Option<String>,
}

impl Default for InterchangeWindow {
    fn default() -> Self {
        Self {
            export_open: false,
            import_open: false,
            export_format: InterchangeFormat::CvatMask,
            only: Some(FrameState::Verified),
            split: None,
            coco_rle: false,
            images: true,
            destination: String::new(),
            import_format: InterchangeFormat::CvatMask,
            source: String::new(),
            map: String::new(),
            force: false,
            prepared: None,
            read_job: None,
            import_job: None,
            export_job: None,
            last_export: None,
            last_import: None,
        }
    }
}

impl InterchangeWindow {
    fn key(&self) -> (InterchangeFormat, String, String) {
        (self.import_format, self.source.trim().to_owned(), self.map.trim().to_owned())
    }

    /// The prepared source, if it is for the current inputs and mapped.
    pub fn ready(&self) -> Option<&Prepared> {
        match &self.prepared {
            Some(Ok(p)) if p.key == self.key() => Some(p),
            _ => None,
        }
    }

    /// Forgets what was read and done for the dataset that was open: results and a prepared
    /// import belong to their dataset.
    pub fn forget_dataset(&mut self) {
        self.prepared = None;
        self.last_export = None;
        self.last_import = None;
    }

    /// A job is running.
    pub fn busy(&self) -> bool {
        self.read_job.is_some() || self.import_job.is_some() || self.export_job.is_some()
    }
}

/// What the windows ask for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum InterchangeIntent {
    /// Pick the export folder.
    ChooseDestination,
    /// Pick the source.
    ChooseSource,
    /// Pick the class map.
    ChooseMap,
    /// Start the export.
    Export,
    /// Read the source and show the mapping.
    Read,
    /// Write the read frames.
    Import,
    /// Stop the running job.
    Cancel,
}

fn read_source(format: InterchangeFormat, source: &Path, map: &str, dataset: &Dataset) -> Result<Source, String> {
    let map = if map.trim().is_empty() {
        None
    } else {
        Some(mapping::read_map(Path::new(map.trim())).map_err(|e| e.to_string())?)
    };
    crate::interchange::import::prepare(format, source, dataset, map.as_ref()).map_err(|e| e.to_string())
}

impl WorkbenchApp {
    /// Saves every unsaved frame first (both windows work on the files); false when that fails or
    /// autosave is off, with the reason in the status bar.
    fn saved_for_interchange(&mut self, what: &str) -> bool {
        let Some(wb) = self.workbench.as_mut() else { return false };
        if !wb.has_unsaved() {
            return true;
        }
        if !self.settings.autosave {
            self.status = format!("{what}: save your edits first (Ctrl+S); the files on disk are what is read");
            return false;
        }
        let errors = wb.save_all();
        if errors.is_empty() {
            true
        } else {
            self.status = format!("{what}: not started, saving failed: {}", errors.join("; "));
            false
        }
    }

    /// Carries out one intent of the windows.
    pub fn apply_interchange_intent(&mut self, intent: InterchangeIntent) {
        let Some(root) = self.workbench.as_ref().map(|w| w.dataset().root().to_owned()) else {
            self.status = "Open a dataset first".into();
            return;
        };
        let waker = self.waker();
        let w = &mut self.interchange;
        match intent {
            InterchangeIntent::ChooseDestination => self.ask_path(PathPurpose::ExportDestination),
            InterchangeIntent::ChooseSource => self.ask_path(PathPurpose::ImportSource),
            InterchangeIntent::ChooseMap => self.ask_path(PathPurpose::ImportMap),
            InterchangeIntent::Cancel => {
                if let Some(job) = &w.export_job {
                    job.cancel();
                }
                if let Some(job) = &w.import_job {
                    job.cancel();
                }
            }
            InterchangeIntent::Read => {
                let user = self.user().unwrap_or("annotator").to_owned();
                let role = self.settings.role;
                let w = &mut self.interchange;
                let key = w.key();
                let (format, source, map) = key.clone();
                w.prepared = None;
                match Job::spawn("interchange-read", waker, move |cancel, progress| -> ReadResult {
                    let mut dataset = Dataset::open(&root).map_err(|e| e.to_string())?;
                    let source = read_source(format, Path::new(&source), &map, &dataset)?;
                    let options = ImportOptions { force: true, dry_run: true, user, role };
                    let plan =
                        crate::interchange::import::import(&mut dataset, source.clone(), &options, progress, cancel)
                            .map_err(|e| e.to_string())?;
                    Ok(Prepared { key, source, plan })
                }) {
                    Ok(job) => w.read_job = Some(job),
                    Err(e) => self.status = e.to_string(),
                }
            }
            InterchangeIntent::Import => {
                if !self.saved_for_interchange("Import") {
                    return;
                }
                let user = self.user().unwrap_or("annotator").to_owned();
                let role = self.settings.role;
                let w = &mut self.interchange;
                let Some(Ok(prepared)) = w.prepared.take() else { return };
                let options = ImportOptions { force: w.force, dry_run: false, user, role };
                match Job::spawn("interchange-import", waker, move |cancel, progress| {
                    let mut dataset = Dataset::open(&root).map_err(|e| e.to_string())?;
                    crate::interchange::import::import(&mut dataset, prepared.source, &options, progress, cancel)
                        .map_err(|e| e.to_string())
                }) {
                    Ok(job) => w.import_job = Some(job),
                    Err(e) => self.status = e.to_string(),
                }
            }
            InterchangeIntent::Export => {
                if !self.saved_for_interchange("Export") {
                    return;
                }
                let w = &mut self.interchange;
                let destination = PathBuf::from(w.destination.trim());
                if let Err(why) = crate::app::file_dialog::PathKind::NewFolder.check(&destination) {
                    w.last_export = Some(format!("Export: {why}"));
                    return;
                }
                let options = ExportOptions {
                    format: w.export_format,
                    selection: Selection { only: w.only, split: w.split.clone() },
                    coco_masks: if w.coco_rle { CocoMasks::Rle } else { CocoMasks::Polygons },
                    images: w.images,
                };
                match Job::spawn("interchange-export", waker, move |cancel, progress| {
                    let dataset = Dataset::open(&root).map_err(|e| e.to_string())?;
                    let statuses = crate::workflow::ops::all_status(&dataset);
                    crate::interchange::export::export(&dataset, &statuses, &options, &destination, progress, cancel)
                        .map_err(|e| e.to_string())
                }) {
                    Ok(job) => w.export_job = Some(job),
                    Err(e) => self.status = e.to_string(),
                }
            }
        }
    }

    /// Waits (up to two minutes) for the windows' running jobs and collects them: for tests, as the
    /// app itself polls once per frame.
    pub fn wait_for_interchange(&mut self) {
        for _ in 0..12_000 {
            self.poll_interchange_jobs();
            if !self.interchange.busy() {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
    }

    /// Collects finished jobs.
    fn poll_interchange_jobs(&mut self) {
        let w = &mut self.interchange;
        if let Some(job) = &mut w.read_job
            && let Some(result) = job.poll()
        {
            w.read_job = None;
            w.prepared = Some(result);
        }
        if let Some(job) = &mut w.export_job
            && let Some(result) = job.poll()
        {
            w.export_job = None;
            let text = match result {
                Ok(s) => format!(
                    "Exported {} frames ({} objects) as {} to {}",
                    s.frames,
                    s.instances,
                    s.format.title(),
                    s.destination.display()
                ),
                Err(e) => format!("Export failed: {e}"),
            };
            self.status = text.clone();
            w.last_export = Some(text);
        }
        let mut reopen = false;
        if let Some(job) = &mut w.import_job
            && let Some(result) = job.poll()
        {
            w.import_job = None;
            let text = match result {
                Ok(r) => {
                    reopen = !r.written.is_empty();
                    let mut t = format!(
                        "Imported {} frame(s), {} unchanged, {} skipped",
                        r.written.len(),
                        r.unchanged.len(),
                        r.skipped.len()
                    );
                    for s in r.skipped.iter().take(6) {
                        t.push_str(&format!("\n  {}: {}", s.frame, s.reason));
                    }
                    t
                }
                Err(e) => format!("Import failed: {e}"),
            };
            self.status = text.lines().next().unwrap_or_default().to_owned();
            w.last_import = Some(text);
        }
        if reopen && let Some(wb) = &self.workbench {
            let root = wb.dataset().root().to_owned();
            let frame = wb.current_index().and_then(|i| wb.dataset().frames().get(i)).map(|f| f.name.clone());
            let last = self.interchange.last_import.clone();
            self.open_dataset_now(&root, frame.as_deref());
            self.interchange.last_import = last;
        }
    }

    /// How many frames the Export window's choice would write; `None` until every frame's review
    /// state is read.
    pub fn export_count(&self) -> Option<usize> {
        let wb = self.workbench.as_ref()?;
        let statuses = &self.review.statuses;
        let frames = wb.dataset().frames();
        if statuses.len() != frames.len() || statuses.iter().any(Option::is_none) {
            return None;
        }
        let selection = Selection { only: self.interchange.only, split: self.interchange.split.clone() };
        Some(frames.iter().zip(statuses).filter(|(f, s)| s.as_ref().is_some_and(|s| selection.picks(f, s))).count())
    }

    pub(in crate::app) fn interchange_ui(&mut self, ctx: &egui::Context) {
        self.poll_interchange_jobs();
        let mut intents = Vec::new();
        let splits: Vec<String> = self.workbench.as_ref().map(|w| w.dataset().splits().to_vec()).unwrap_or_default();
        let has_dataset = self.workbench.is_some();
        let export_count = self.export_count();
        let map = &self.widget_map;
        if self.interchange.export_open {
            let mut open = true;
            let w = &mut self.interchange;
            let will_write = export_count;
            crate::app::dialogs::fitted_window("Export labels", ctx, egui::Align2::CENTER_TOP)
                .open(&mut open)
                .default_width(460.0)
                .show(ctx, |ui| {
                    egui::Grid::new("export-grid").num_columns(2).show(ui, |ui| {
                        ui.label("Format");
                        egui::ComboBox::from_id_salt("export-format").selected_text(w.export_format.title()).show_ui(
                            ui,
                            |ui| {
                                for f in InterchangeFormat::ALL {
                                    ui.selectable_value(&mut w.export_format, f, f.title());
                                }
                            },
                        );
                        ui.end_row();
                        ui.label("Frames");
                        let shown = w.only.map_or("every labelled frame".to_owned(), |s| s.name().to_owned());
                        egui::ComboBox::from_id_salt("export-only").selected_text(shown).show_ui(ui, |ui| {
                            ui.selectable_value(&mut w.only, None, "every labelled frame");
                            for s in FrameState::ALL {
                                ui.selectable_value(&mut w.only, Some(s), s.name());
                            }
                        });
                        ui.end_row();
                        ui.label("Split");
                        egui::ComboBox::from_id_salt("export-split")
                            .selected_text(w.split.clone().unwrap_or_else(|| "all".into()))
                            .show_ui(ui, |ui| {
                                ui.selectable_value(&mut w.split, None, "all");
                                for s in &splits {
                                    ui.selectable_value(&mut w.split, Some(s.clone()), s);
                                }
                            });
                        ui.end_row();
                        ui.label("Into");
                        ui.horizontal(|ui| {
                            let field = ui.add(
                                egui::TextEdit::singleline(&mut w.destination)
                                    .hint_text("a new folder")
                                    .desired_width(250.0),
                            );
                            map.note("export-destination", &field);
                            if ui.button("Browse…").clicked() {
                                intents.push(InterchangeIntent::ChooseDestination);
                            }
                        });
                        ui.end_row();
                    });
                    ui.weak(w.export_format.summary());
                    if w.export_format == InterchangeFormat::Coco {
                        ui.checkbox(
                            &mut w.coco_rle,
                            "RLE with iscrowd 1 (trainers skip crowd objects; polygons are exact too)",
                        );
                    }
                    if w.export_format != InterchangeFormat::Pst900 {
                        ui.checkbox(&mut w.images, "Write the RGB and thermal images where the format has a place");
                    }
                    // How many frames the button would write, before it is pressed.
                    match will_write {
                        Some(0) => ui.colored_label(
                            egui::Color32::from_rgb(230, 180, 90),
                            "No frame matches: change Frames or Split",
                        ),
                        Some(n) => ui.label(format!("Will write {n} frame(s)")),
                        None => ui.weak("Counting the matching frames (reading the review states)…"),
                    };
                    ui.horizontal(|ui| {
                        let refusal = if !has_dataset {
                            Some("open a dataset first")
                        } else if w.busy() {
                            Some("an export or import is running")
                        } else if w.destination.trim().is_empty() {
                            Some("choose the folder to write into")
                        } else if will_write == Some(0) {
                            Some("no frame matches the choice")
                        } else {
                            None
                        };
                        let mut button = ui.add_enabled(refusal.is_none(), egui::Button::new("Export"));
                        if let Some(why) = refusal {
                            button = button.on_disabled_hover_text(format!("Not now: {why}"));
                        }
                        map.note("export-go", &button);
                        if button.clicked() {
                            intents.push(InterchangeIntent::Export);
                        }
                        if let Some(job) = &w.export_job {
                            let (done, total) = job.progress().get();
                            ui.add(
                                egui::ProgressBar::new(job.progress().fraction())
                                    .text(format!("{done}/{total} frames"))
                                    .desired_width(200.0),
                            );
                            if ui.button("Stop").clicked() {
                                intents.push(InterchangeIntent::Cancel);
                            }
                        }
                    });
                    if let Some(last) = &w.last_export {
                        ui.label(last);
                    }
                });
            self.interchange.export_open = open;
        }
        if self.interchange.import_open {
            let mut open = true;
            let w = &mut self.interchange;
            crate::app::dialogs::fitted_window("Import labels", ctx, egui::Align2::CENTER_TOP)
                .open(&mut open)
                .default_width(520.0)
                .show(ctx, |ui| {
                egui::Grid::new("import-grid").num_columns(2).show(ui, |ui| {
                    ui.label("Format");
                    egui::ComboBox::from_id_salt("import-format").selected_text(w.import_format.title()).show_ui(ui, |ui| {
                        for f in InterchangeFormat::IMPORTS {
                            ui.selectable_value(&mut w.import_format, f, f.title());
                        }
                    });
                    ui.end_row();
                    ui.label("From");
                    ui.horizontal(|ui| {
                        let field = ui.add(
                            egui::TextEdit::singleline(&mut w.source).hint_text("folder or .json").desired_width(300.0),
                        );
                        map.note("import-source", &field);
                        if ui.button("Browse…").clicked() {
                            intents.push(InterchangeIntent::ChooseSource);
                        }
                    });
                    ui.end_row();
                    ui.label("Class map");
                    ui.horizontal(|ui| {
                        ui.add(egui::TextEdit::singleline(&mut w.map).hint_text("optional: name -> class").desired_width(300.0));
                        if ui.button("Browse…").clicked() {
                            intents.push(InterchangeIntent::ChooseMap);
                        }
                    });
                    ui.end_row();
                });
                ui.checkbox(&mut w.force, "Also overwrite submitted and verified frames");
                ui.horizontal(|ui| {
                    let can = has_dataset && !w.busy() && !w.source.trim().is_empty();
                    let button = ui.add_enabled(can, egui::Button::new("Read and show the mapping"));
                    map.note("import-read", &button);
                    if button.clicked() {
                        intents.push(InterchangeIntent::Read);
                    }
                    if w.read_job.is_some() {
                        ui.spinner();
                    }
                });
                let ready = w.ready().is_some();
                match &w.prepared {
                    Some(Ok(p)) if ready => {
                        ui.separator();
                        egui::Grid::new("mapping-grid").striped(true).num_columns(4).show(ui, |ui| {
                            ui.strong("source class");
                            ui.strong("dataset class");
                            ui.strong("pixels");
                            ui.strong("matched by");
                            ui.end_row();
                            for row in &p.source.mapping.rows {
                                ui.label(&row.source);
                                ui.label(match (row.id, &row.class) {
                                    (Some(id), Some(c)) => format!("{id} {c}"),
                                    _ => "(unused)".into(),
                                });
                                ui.label(row.pixels.to_string());
                                ui.label(match row.how {
                                    MatchKind::Name => "name",
                                    MatchKind::Alias => "known alias",
                                    MatchKind::Map => "class map",
                                    MatchKind::Unmapped => "",
                                });
                                ui.end_row();
                            }
                        });
                        let plan = &p.plan;
                        ui.label(format!(
                            "{} frame(s) read; {} would be written, {} unchanged, {} left out",
                            p.source.labels.frames.len(),
                            plan.written.len(),
                            plan.unchanged.len(),
                            plan.skipped.len()
                        ));
                        if !plan.forced.is_empty() {
                            let text = format!(
                                "{} of them are submitted, verified or relabelled: {} only with the box ticked",
                                plan.forced.len(),
                                if w.force { "written" } else { "kept" }
                            );
                            ui.colored_label(egui::Color32::from_rgb(230, 180, 80), text);
                        }
                        for s in plan.skipped.iter().take(5) {
                            ui.colored_label(egui::Color32::LIGHT_RED, format!("{}: {}", s.frame, s.reason));
                        }
                        for n in plan.notes.iter().take(3) {
                            ui.weak(n);
                        }
                    }
                    Some(Err(e)) => {
                        ui.colored_label(egui::Color32::LIGHT_RED, e);
                    }
                    _ => {}
                }
                ui.horizontal(|ui| {
                    let n = w.ready().map_or(0, |p| p.plan.written.len() - if w.force { 0 } else { p.plan.forced.len() });
                    let button =
                        ui.add_enabled(ready && !w.busy() && n > 0, egui::Button::new(format!("Import {n} frame(s)")));
                    map.note("import-go", &button);
                    if button.clicked() {
                        intents.push(InterchangeIntent::Import);
                    }
                    if let Some(job) = &w.import_job {
                        let (done, total) = job.progress().get();
                        ui.add(egui::ProgressBar::new(job.progress().fraction()).text(format!("{done}/{total} frames")).desired_width(200.0));
                    }
                });
                ui.weak("Frames are matched by name; submitted and verified frames are kept unless you tick the box. Each written frame keeps its previous label in labels_orig/ and gets an import entry in its history.");
                if let Some(last) = &w.last_import {
                    ui.label(last);
                }
            });
            self.interchange.import_open = open;
        }
        for intent in intents {
            self.apply_interchange_intent(intent);
        }
    }
}
