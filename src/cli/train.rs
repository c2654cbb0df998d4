//! `rgbt-label train`: fine-tune or train PSTNet / MFNet on the dataset's verified frames with
//! PyTorch (src/train), showing progress, and `train --check` for the Python side.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};

use super::learn::{cancel_on_ctrl_c, with_progress_bar_of};
use crate::base::jobs::Progress;
use crate::predict::network::Architecture;
use crate::train::prepare::prepare;
use crate::train::python;
use crate::train::recipe::{FramePick, HeldOut, Recipe, Stage};
use crate::train::run::{EpochMetrics, Launcher, TrainEvent, train};

/// Architectures the trainer knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum TrainArch {
    /// PSTNet: RGB stream + RGB-T fusion stream (by default the fusion stream, RGB frozen).
    Pstnet,
    /// PSTNet's RGB stream alone (the authors' first stage).
    PstnetRgb,
    /// MFNet (small enough for a CPU).
    Mfnet,
}

impl TrainArch {
    fn architecture(self) -> Architecture {
        match self {
            TrainArch::Pstnet => Architecture::Pstnet,
            TrainArch::PstnetRgb => Architecture::PstnetRgb,
            TrainArch::Mfnet => Architecture::Mfnet,
        }
    }
}

/// `--frames` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum FramesArg {
    /// Verified frames only (only trusted labels teach).
    Verified,
    /// Submitted and verified frames.
    #[value(name = "submitted+verified")]
    SubmittedVerified,
}

/// `--stage` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum StageArg {
    /// PSTNet's fusion stream with the RGB stream frozen.
    Fusion,
    /// PSTNet's RGB stream (use --arch pstnet-rgb).
    Rgb,
    /// Every layer.
    Both,
}

/// `train` arguments.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// Dataset folder.
    pub path: Option<PathBuf>,
    /// The network to train.
    #[arg(long, value_enum)]
    pub arch: Option<TrainArch>,
    /// Initial weights (the authors' checkpoint, or a run's model_best.pth); none: random values.
    #[arg(long)]
    pub init: Option<PathBuf>,
    /// The run folder (running the same command again resumes it).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Which frames' labels teach.
    #[arg(long, value_enum, default_value = "verified")]
    pub frames: FramesArg,
    /// Held-out frames by name (comma-separated); default: about --val-fraction by sequence.
    #[arg(long, value_delimiter = ',')]
    pub val: Vec<String>,
    /// Share of the frames held out (whole sequences, MFNet's own list, or a contiguous block).
    #[arg(long, default_value_t = 0.2)]
    pub val_fraction: f64,
    /// Passes over the training frames.
    #[arg(long, default_value_t = 10)]
    pub epochs: usize,
    /// Frames per step.
    #[arg(long, default_value_t = 2)]
    pub batch: usize,
    /// Adam's learning rate (default 1e-3 from random values, 1e-4 from --init).
    #[arg(long)]
    pub lr: Option<f64>,
    /// `cpu` or `cuda`.
    #[arg(long, default_value = "cpu")]
    pub device: String,
    /// What PSTNet trains (default: fusion on the CPU, both on a GPU).
    #[arg(long, value_enum)]
    pub stage: Option<StageArg>,
    /// Seed of the trainer's shuffling and augmentation.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Processes on this machine (torchrun, DistributedDataParallel; gloo on the CPU).
    #[arg(long, default_value_t = 1)]
    pub nproc: usize,
    /// The Python with PyTorch (else RGBT_LABEL_PYTHON, else python3 on PATH).
    #[arg(long)]
    pub python: Option<PathBuf>,
    /// Only say whether the Python side is ready (and what to install if not).
    #[arg(long)]
    pub check: bool,
    /// Events and the result as JSON lines on stdout.
    #[arg(long)]
    pub json: bool,
}

pub(super) fn run_train(args: &TrainArgs) -> Result<()> {
    // Importing torch costs every start 1.5-3 s: only --check and CUDA need it (the GPUs are counted).
    let probe = if args.check || args.device == "cuda" { python::Probe::Importing } else { python::Probe::Quick };
    let report = python::check(args.python.as_deref(), probe);
    if args.check {
        let report = report?;
        if args.json {
            println!("{}", serde_json::to_string(&report)?);
        } else {
            println!(
                "{} (found by {}): Python {}, torch {}, {} CUDA device(s): ready to train",
                report.python.display(),
                report.found_by,
                report.version,
                report.torch,
                report.cuda_devices.unwrap_or(0)
            );
        }
        return Ok(());
    }
    let (Some(path), Some(arch), Some(out)) = (&args.path, args.arch, &args.out) else {
        bail!("give the dataset, --arch and --out (or --check alone)");
    };
    let report = report?;
    report.check_device(&args.device).context("--device")?;
    let dataset = super::open(path)?;
    let stage = match args.stage {
        Some(StageArg::Fusion) => Stage::Fusion,
        Some(StageArg::Rgb) => Stage::Rgb,
        Some(StageArg::Both) => Stage::Both,
        None => Recipe::default_stage(&args.device),
    };
    let recipe = Recipe {
        arch: arch.architecture(),
        init: args.init.clone(),
        frames: match args.frames {
            FramesArg::Verified => FramePick::Verified,
            FramesArg::SubmittedVerified => FramePick::SubmittedAndVerified,
        },
        held_out: if args.val.is_empty() {
            HeldOut::Fraction(args.val_fraction)
        } else {
            HeldOut::Frames(args.val.clone())
        },
        epochs: args.epochs,
        batch: args.batch.max(1),
        lr: args.lr.unwrap_or(Recipe::default_lr(args.init.is_some())),
        device: args.device.clone(),
        stage,
        seed: args.seed,
    };
    let cancel = cancel_on_ctrl_c();
    let progress = Progress::default();
    let prepared =
        with_progress_bar_of(&progress, "prepare", "frames", || prepare(&dataset, &recipe, out, &progress, &cancel))?
            .with_context(|| format!("preparing {}", out.display()))?;
    eprintln!(
        "{} {}: {} training and {} held-out frames; held out: {}",
        if prepared.resumed { "resuming" } else { "training" },
        arch.architecture().name(),
        prepared.split.train.len(),
        prepared.split.held_out.len(),
        prepared.split.how,
    );
    let launcher = if args.nproc > 1 { Launcher::Torchrun(args.nproc) } else { Launcher::Single };
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{prefix} {bar:30} {pos}/{len} steps  loss {msg}  ETA {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    if args.json {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let json = args.json;
    let mut on_event = |event: &TrainEvent| match event {
        TrainEvent::Info(text) => log_line(&bar, text),
        TrainEvent::Start { first_epoch, epochs, device, .. } => {
            log_line(&bar, &format!("epochs {first_epoch}..={epochs} on {device}"));
        }
        TrainEvent::Step { epoch, step, steps, loss } => {
            bar.set_prefix(format!("epoch {epoch}"));
            bar.set_length(*steps as u64);
            bar.set_position(*step as u64);
            bar.set_message(format!("{loss:.4}"));
        }
        TrainEvent::Epoch(m) => {
            if json {
                println!("{}", serde_json::to_string(m).unwrap_or_default());
            }
            log_line(&bar, &epoch_line(m));
        }
        TrainEvent::Stopped(epoch) => {
            log_line(&bar, &format!("stopped during epoch {epoch}: run the same command to resume"))
        }
    };
    let outcome = train(&prepared, &dataset, &report.python, launcher, &cancel, &mut on_event)
        .with_context(|| format!("training in {}", out.display()))?;
    bar.finish_and_clear();
    let (initial, best) = (outcome.initial(), outcome.best());
    if let (Some(i), Some(b)) = (initial, best) {
        eprintln!(
            "held-out mIoU {:.4} at epoch 0 -> {:.4} at epoch {} (best): {}",
            i.val_miou,
            b.val_miou,
            b.epoch,
            outcome.best_weights.display()
        );
    }
    if json {
        println!(
            "{}",
            serde_json::json!({
                "stopped": outcome.stopped,
                "best_weights": outcome.best_weights,
                "initial_miou": initial.map(|e| e.val_miou),
                "best_miou": best.map(|e| e.val_miou),
                "best_epoch": best.map(|e| e.epoch),
            })
        );
    }
    if outcome.stopped {
        bail!("stopped: run the same command again to resume");
    }
    Ok(())
}

/// A log line above the progress bar; where there is no terminal to draw the bar on (a pipe, a
/// cluster job's log file, `--json`), indicatif drops `println`, so the line goes to stderr as it is.
fn log_line(bar: &indicatif::ProgressBar, text: &str) {
    if bar.is_hidden() { eprintln!("{text}") } else { bar.println(text) }
}

fn epoch_line(m: &EpochMetrics) -> String {
    let loss = m.loss.map_or("initial weights".to_owned(), |l| format!("loss {l:.4}"));
    format!(
        "epoch {}: {loss}, held-out mIoU {:.4}{} ({:.1} s)",
        m.epoch,
        m.val_miou,
        if m.best { " (best)" } else { "" },
        m.seconds
    )
}
