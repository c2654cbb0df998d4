//! `register-dataset`, `align-check` and `align-nudge`: registration of whole datasets, finding the
//! worst-aligned frames, and recording a verifier's per-frame correction, through the same core
//! calls as the GUI's Alignment section.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};

use crate::align::batch::{self, DATASET_CALIBRATION_FILE, DatasetRunOptions};
use crate::align::score;
use crate::align::{Calibration, Nudge};
use crate::base::jobs::Progress;
use crate::workflow::{Role, ops};

/// `register-dataset` arguments.
#[derive(Debug, clap::Args)]
pub struct RegisterDatasetArgs {
    /// PST900-layout dataset whose splits hold thermal_native/ (and optionally thermal_raw_native/).
    pub path: PathBuf,
    /// Calibration file (default: the dataset's calibration.json).
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Replace registered thermal that exists (else finished frames are skipped: a run resumes).
    #[arg(long)]
    pub overwrite: bool,
    /// Only shard I of N (0-based, `I/N`), for cluster job arrays.
    #[arg(long, value_parser = super::learn::parse_shard)]
    pub shard: Option<(usize, usize)>,
    /// Ignore the per-frame corrections saved in the review records.
    #[arg(long)]
    pub no_nudges: bool,
    /// Also hide what lies within this many thermal pixels of an occluder's edge (mixed pixels;
    /// default 0: exactly the geometric occlusion).
    #[arg(long, default_value_t = 0.0, value_parser = parse_edge_margin)]
    pub edge_margin: f32,
}

/// An edge margin in thermal pixels: 0 to 16.
pub(super) fn parse_edge_margin(s: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(v) if (0.0..=16.0).contains(&v) => Ok(v),
        _ => Err(format!("{s:?}: the edge margin is 0 to 16 thermal pixels")),
    }
}

/// `align-check` arguments.
#[derive(Debug, clap::Args)]
pub struct AlignCheckArgs {
    /// Dataset folder.
    pub path: PathBuf,
    /// Only frames of this split.
    #[arg(long)]
    pub split: Option<String>,
    /// Print only the N worst frames.
    #[arg(long)]
    pub worst: Option<usize>,
    /// Print one JSON array.
    #[arg(long)]
    pub json: bool,
}

/// `align-nudge` arguments.
#[derive(Debug, clap::Args)]
pub struct AlignNudgeArgs {
    /// Dataset folder.
    pub path: PathBuf,
    /// Frame name (file stem), or split/name.
    pub frame: String,
    /// Thermal shift in x, thermal pixels.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub dx: f64,
    /// Thermal shift in y, thermal pixels.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub dy: f64,
    /// Roll about the thermal optical axis, degrees.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub roll: f64,
    /// Remove the frame's correction.
    #[arg(long)]
    pub clear: bool,
    /// Also re-register the frame now (needs the calibration, native thermal and depth).
    #[arg(long)]
    pub apply: bool,
    /// Calibration file for --apply (default: the dataset's calibration.json).
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Your name in the workflow history (required; corrections are a verifier's).
    #[arg(long)]
    pub user: Option<String>,
}

fn calibration_for(dataset_root: &Path, given: Option<&Path>) -> Result<Calibration> {
    let path = given.map_or_else(|| dataset_root.join(DATASET_CALIBRATION_FILE), Path::to_path_buf);
    if given.is_none() && !path.exists() {
        bail!("{} has no {DATASET_CALIBRATION_FILE}: give the calibration with --calib FILE", dataset_root.display());
    }
    Ok(Calibration::read(&path)?)
}

pub(super) fn run_register_dataset(args: &RegisterDatasetArgs) -> Result<()> {
    let dataset = super::open(&args.path)?;
    let calib = calibration_for(&args.path, args.calib.as_deref())?;
    let nudges = if args.no_nudges { Vec::new() } else { ops::saved_nudges(&dataset) };
    let register = crate::align::RegisterOptions { edge_margin_px: args.edge_margin, ..Default::default() };
    let options = DatasetRunOptions { overwrite: args.overwrite, shard: args.shard, register };
    let (jobs, _) = batch::frame_jobs(&dataset);
    if jobs.is_empty() {
        bail!(
            "{} has no {}/ (or {}/) folder with frames in any split: nothing to register",
            args.path.display(),
            batch::THERMAL_NATIVE,
            batch::THERMAL_RAW_NATIVE
        );
    }
    let cancel = super::learn::cancel_on_ctrl_c();
    let progress = Progress::default();
    let started = Instant::now();
    let nudge_for = |i: usize| nudges.get(i).copied().unwrap_or_default();
    let report = super::learn::with_progress_bar(&progress, "registration", || {
        batch::register_dataset(&dataset, &calib, &options, &nudge_for, &cancel, &progress)
    })?;
    eprintln!(
        "{} frames registered ({} with a saved correction), {} already done, {} failed, {} without native thermal, in {:.1} s",
        report.registered,
        report.nudged,
        report.skipped,
        report.failed.len(),
        report.without_native,
        started.elapsed().as_secs_f64()
    );
    for f in report.failed.iter().take(20) {
        eprintln!("  {f}");
    }
    if report.failed.len() > 20 {
        eprintln!("  ... and {} more", report.failed.len() - 20);
    }
    if report.cancelled {
        bail!("cancelled after {} frames; run again to resume", report.registered);
    }
    if !report.failed.is_empty() {
        bail!("{} frames could not be registered", report.failed.len());
    }
    Ok(())
}

/// One row of `align-check --json`. Keys in alphabetical order and numbers as f64: the output the
/// command printed through `serde_json::Value`, which scripts already read.
#[derive(serde::Serialize)]
struct JsonRow<'a> {
    #[serde(skip_serializing_if = "Option::is_none")]
    error: Option<&'a str>,
    frame: &'a str,
    #[serde(skip_serializing_if = "Option::is_none")]
    misalignment_px: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    score: Option<JsonScore>,
    split: &'a str,
}

#[derive(Clone, Copy, serde::Serialize)]
struct JsonScore {
    at_zero: f64,
    best: f64,
    clear_peak: bool,
    shift: (f64, f64),
}

impl From<&score::AlignmentScore> for JsonScore {
    fn from(s: &score::AlignmentScore) -> Self {
        Self {
            at_zero: f64::from(s.at_zero),
            best: f64::from(s.best),
            clear_peak: s.clear_peak,
            shift: (f64::from(s.shift.0), f64::from(s.shift.1)),
        }
    }
}

pub(super) fn run_align_check(args: &AlignCheckArgs) -> Result<()> {
    let (dataset, index) = super::open_with_index(&args.path)?;
    let frames: Vec<usize> = (0..dataset.frames().len())
        .filter(|&i| args.split.as_ref().is_none_or(|s| &dataset.frames()[i].split == s))
        .collect();
    if frames.is_empty() {
        bail!("no frames to check (split {:?})", args.split.as_deref().unwrap_or("any"));
    }
    let scores = score::score_frames_indexed(
        &dataset,
        &frames,
        &crate::base::jobs::Cancel::new(),
        &Progress::default(),
        index.as_ref(),
    );
    let order = score::worst_first(scores.iter().map(|(i, s)| (*i, s.as_ref().ok().copied())));
    let by_index: std::collections::HashMap<usize, &Result<score::AlignmentScore, String>> =
        scores.iter().map(|(i, s)| (*i, s)).collect();
    let shown = &order[..args.worst.unwrap_or(order.len()).min(order.len())];
    if args.json {
        // Streamed row by row (100,000 rows built as JSON values first took 0.9 s and 100 MB).
        let rows: Vec<JsonRow> = shown
            .iter()
            .map(|&i| {
                let f = &dataset.frames()[i];
                let (score, misalignment_px, error) = match by_index[&i] {
                    Ok(s) => (Some(JsonScore::from(s)), Some(f64::from(s.misalignment_px())), None),
                    Err(e) => (None, None, Some(e.as_str())),
                };
                JsonRow { error, frame: &f.name, misalignment_px, score, split: &f.split }
            })
            .collect();
        let mut out = std::io::BufWriter::new(std::io::stdout().lock());
        serde_json::to_writer_pretty(&mut out, &rows)?;
        writeln!(out)?;
        out.flush()?;
        return Ok(());
    }
    println!("{:<28} {:>9} {:>9} {:>16}  note", "frame (worst first)", "edges", "best", "shift px");
    for &i in shown {
        let f = &dataset.frames()[i];
        let name = format!("{}/{}", f.split, f.name);
        match by_index[&i] {
            Ok(s) => println!(
                "{name:<28} {:>9.3} {:>9.3} {:>16}  {}",
                s.at_zero,
                s.best,
                format!("({:+}, {:+})", s.shift_rounded().0, s.shift_rounded().1),
                if s.clear_peak { "" } else { "no clear peak" }
            ),
            Err(e) => println!("{name:<28} {:>9} {:>9} {:>16}  {e}", "-", "-", "-"),
        }
    }
    Ok(())
}

pub(super) fn run_align_nudge(args: &AlignNudgeArgs, user: Option<String>) -> Result<()> {
    let user = user.filter(|u| !u.trim().is_empty()).context("align-nudge needs --user NAME")?;
    let dataset = super::open(&args.path)?;
    let index = ops::find_frame(&dataset, &args.frame)
        .with_context(|| format!("dataset {} has no frame named {}", args.path.display(), args.frame))?;
    let nudge = (!args.clear).then_some(Nudge { dx: args.dx, dy: args.dy, roll_deg: args.roll });
    if let Some(n) = nudge.filter(|n| !n.is_valid()) {
        bail!(
            "{} is outside the accepted correction (at most {} px each way and {} degrees)",
            n.describe(),
            crate::align::nudge::MAX_SHIFT_PX,
            crate::align::nudge::MAX_ROLL_DEG
        );
    }
    if args.apply {
        let calib = calibration_for(&args.path, args.calib.as_deref())?;
        let report = crate::align::batch::register_one(&dataset, index, &nudge.unwrap_or_default().apply(&calib))
            .with_context(|| format!("cannot re-register {}", args.frame))?;
        println!("re-registered {report}");
    }
    ops::record_alignment(&dataset, index, &user, Role::Verifier, nudge)?;
    let frame = &dataset.frames()[index].name;
    match nudge.filter(|n| !n.is_identity()) {
        Some(n) => println!("{frame}: correction {} recorded by {user}", n.describe()),
        None => println!("{frame}: correction cleared by {user}"),
    }
    Ok(())
}
