//! The Calibration window's dataset registration: the open dataset's native thermal registered
//! into its RGB frames with the dataset's calibration.json, as `register-dataset` does (saved
//! per-frame corrections applied, finished frames skipped unless replaced), in the background with
//! progress and cancel. When it ends the dataset's files are listed again, so the new thermal shows
//! without reopening, and the alignment scores of the old files are dropped.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use crate::align::batch::{self, DatasetRunOptions, DatasetRunReport};
use crate::align::{Calibration, RegisterOptions};
use crate::base::jobs::Job;
use crate::workflow::ops;

use super::super::WorkbenchApp;

/// A dataset registration run and its settings.
#[derive(Default)]
pub struct DatasetRegistration {
    /// Register frames whose registered thermal exists again (else they are skipped).
    pub overwrite: bool,
    /// Mixed-pixel margin around occluders, thermal pixels (`--edge-margin`).
    pub edge_margin: f32,
    /// What the last run did, or why it did not run.
    pub status: String,
    /// Whether `status` is a failure.
    pub status_is_error: bool,
    job: Option<(Instant, Job<Result<DatasetRunReport, String>>)>,
}

impl DatasetRegistration {
    /// Whether a run is going on.
    pub fn running(&self) -> bool {
        self.job.is_some()
    }

    /// `(done, total)` frames of the run, and its fraction.
    pub fn progress(&self) -> Option<((u64, u64), f32)> {
        self.job.as_ref().map(|(_, job)| (job.progress().get(), job.progress().fraction()))
    }

    /// Asks the run to stop after the frames under way (the rest stay as they were).
    pub fn cancel(&self) {
        if let Some((_, job)) = &self.job {
            job.cancel();
        }
    }
}

/// The report of a run in words.
pub fn describe(report: &DatasetRunReport, seconds: f64) -> String {
    let mut text = format!(
        "{} frames registered ({} with a saved correction), {} already done, {} failed, {} without native thermal, in {seconds:.1} s",
        report.registered,
        report.nudged,
        report.skipped,
        report.failed.len(),
        report.without_native
    );
    if let Some(first) = report.failed.first() {
        text.push_str(&format!(": {first}"));
    }
    if report.cancelled {
        text.push_str(" · cancelled: Register again resumes");
    }
    text
}

impl WorkbenchApp {
    /// The open dataset's calibration.json, when it has one.
    pub(crate) fn dataset_calibration_file(&self) -> Option<PathBuf> {
        let path = self.workbench.as_ref()?.dataset().root().join(batch::DATASET_CALIBRATION_FILE);
        path.is_file().then_some(path)
    }

    /// Starts registering the open dataset with its calibration.json.
    pub fn start_dataset_registration(&mut self) {
        let run = &self.calibration.registration;
        if run.running() {
            return;
        }
        let (Some(wb), Some(path)) = (&self.workbench, self.dataset_calibration_file()) else {
            let run = &mut self.calibration.registration;
            run.status = "Open a dataset with a calibration.json first (Save as the dataset's calibration.json)".into();
            run.status_is_error = true;
            return;
        };
        let calibration = match Calibration::read(&path) {
            Ok(c) => Arc::new(c),
            Err(e) => {
                let run = &mut self.calibration.registration;
                run.status = format!("Not registered: {e}");
                run.status_is_error = true;
                return;
            }
        };
        let dataset = wb.dataset().clone();
        let options = DatasetRunOptions {
            overwrite: run.overwrite,
            shard: None,
            register: RegisterOptions { edge_margin_px: run.edge_margin, ..RegisterOptions::default() },
        };
        let spawned = Job::spawn("register-dataset", self.waker(), move |cancel, progress| {
            let (jobs, _) = batch::frame_jobs(&dataset);
            if jobs.is_empty() {
                return Err(format!(
                    "{} has no {}/ (or {}/) folder with frames in any split: nothing to register",
                    dataset.root().display(),
                    batch::THERMAL_NATIVE,
                    batch::THERMAL_RAW_NATIVE
                ));
            }
            let nudges = ops::saved_nudges(&dataset);
            let nudge_for = |i: usize| nudges.get(i).copied().unwrap_or_default();
            Ok(batch::register_dataset(&dataset, &calibration, &options, &nudge_for, cancel, progress))
        });
        let run = &mut self.calibration.registration;
        match spawned {
            Ok(job) => {
                run.job = Some((Instant::now(), job));
                run.status = "Registering…".into();
                run.status_is_error = false;
            }
            Err(e) => {
                run.status = e.to_string();
                run.status_is_error = true;
            }
        }
    }

    /// Collects a finished run: lists the dataset's files again and forgets stale scores.
    pub(crate) fn poll_dataset_registration(&mut self) {
        let Some((started, job)) = &mut self.calibration.registration.job else { return };
        let Some(result) = job.poll() else { return };
        let seconds = started.elapsed().as_secs_f64();
        self.calibration.registration.job = None;
        let (status, failed, wrote) = match result {
            Ok(report) => {
                (describe(&report, seconds), report.cancelled || !report.failed.is_empty(), report.registered > 0)
            }
            Err(e) => (format!("Not registered: {e}"), true, false),
        };
        self.calibration.registration.status = status.clone();
        self.calibration.registration.status_is_error = failed;
        self.status = status;
        // Every frame already done: nothing on disk changed, so nothing is listed or dropped.
        if wrote {
            self.dataset_files_changed();
        }
    }

    /// Waits for a dataset registration to end (tests).
    pub fn wait_for_dataset_registration(&mut self) {
        for _ in 0..6000 {
            self.poll_dataset_registration();
            if !self.calibration.registration.running() {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
    }

    /// The dataset's files changed on disk (registered thermal): list them again, show the current
    /// frame's new images, and drop the alignment scores computed from the old ones.
    pub fn dataset_files_changed(&mut self) {
        let Some(wb) = self.workbench.as_mut() else { return };
        let rescanned = wb.rescan_files();
        self.watched_outputs = batch::outputs_stamp(wb.dataset());
        self.align.forget_scores();
        self.layers = None;
        if let Err(e) = rescanned {
            self.set_error(format!("{e}"));
        }
    }

    /// Every two seconds, whether registration wrote into the dataset's thermal folders (a
    /// `register-dataset` run beside the GUI); if so, [`Self::dataset_files_changed`].
    pub(crate) fn watch_dataset_files(&mut self) {
        if self.calibration.registration.running() {
            return;
        }
        let now = Instant::now();
        if self.watched_at.is_some_and(|t| now.duration_since(t).as_secs_f32() < 2.0) {
            return;
        }
        self.watched_at = Some(now);
        let Some(wb) = &self.workbench else { return };
        let root = wb.dataset().root().to_owned();
        let stamp = batch::outputs_stamp(wb.dataset());
        if self.watched_root.as_ref() != Some(&root) {
            self.watched_root = Some(root);
            self.watched_outputs = stamp;
            return;
        }
        if stamp != self.watched_outputs {
            self.dataset_files_changed();
        }
    }
}
