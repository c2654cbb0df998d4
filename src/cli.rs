//! Command-line interface. Every command calls the same core functions the GUI uses.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};

use crate::dataset::{Dataset, DatasetInfo};
use crate::synth::{self, SynthOptions};

/// Build and audit RGB-thermal segmentation datasets (PST900, MFNet).
#[derive(Debug, Parser)]
#[command(name = "rgbt-label", version, about)]
pub struct Cli {
    /// What to do; with none, the GUI opens on the last dataset or the bundled sample.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Open a dataset in the GUI.
    Open {
        /// Dataset folder (PST900 root, one PST900 split, or MFNet root).
        path: PathBuf,
        /// Frame to show first (file stem).
        #[arg(long)]
        frame: Option<String>,
    },
    /// Write a synthetic PST900-layout dataset with ground-truth labels.
    Synth {
        /// Output folder.
        out: PathBuf,
        /// Number of frames.
        #[arg(long, default_value_t = 8)]
        frames: usize,
        /// Frame width.
        #[arg(long, default_value_t = 1280)]
        width: u32,
        /// Frame height.
        #[arg(long, default_value_t = 720)]
        height: u32,
        /// Seed; the same seed writes the same files.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Describe a dataset: format, splits, modalities, sizes, labelled frames and problems.
    Info {
        /// Dataset folder.
        path: PathBuf,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
        /// Also decode every image (slower): finds corrupt pixels data and label ids outside the class set.
        #[arg(long)]
        decode: bool,
    },
}

/// What `main` should do after the CLI ran.
#[derive(Debug, PartialEq, Eq)]
pub enum Outcome {
    /// The command finished.
    Done,
    /// Open the GUI on this dataset (or the last / sample one) and frame.
    Gui {
        /// Dataset to open.
        dataset: Option<PathBuf>,
        /// Frame to select.
        frame: Option<String>,
    },
}

/// The sample dataset shipped in `assets/sample`, looked up next to the binary first, then in the
/// source tree the binary was built from.
pub fn sample_dataset() -> Option<PathBuf> {
    let beside_exe = std::env::current_exe().ok().and_then(|e| e.parent().map(|d| d.join("assets/sample")));
    let in_source = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/sample");
    [beside_exe, Some(in_source)].into_iter().flatten().find(|p| p.is_dir())
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<Outcome> {
    match cli.command {
        None => Ok(Outcome::Gui { dataset: None, frame: None }),
        Some(Command::Open { path, frame }) => {
            // Fail here, with a clear message, rather than in a window.
            let dataset = Dataset::open(&path).with_context(|| format!("cannot open dataset {}", path.display()))?;
            if let Some(name) = &frame
                && dataset.find(name).is_none()
            {
                bail!("dataset {} has no frame named {name}", path.display());
            }
            Ok(Outcome::Gui { dataset: Some(path), frame })
        }
        Some(Command::Synth { out, frames, width, height, seed }) => {
            if width < 16 || height < 16 {
                bail!("frames must be at least 16x16 pixels (got {width}x{height})");
            }
            if out.exists() && !out.is_dir() {
                bail!("{} exists and is not a folder", out.display());
            }
            let started = std::time::Instant::now();
            synth::generate(&out, &SynthOptions { frames, width, height, seed })
                .with_context(|| format!("cannot write synthetic dataset to {}", out.display()))?;
            eprintln!(
                "wrote {frames} frames of {width}x{height} to {} in {:.1} s",
                out.display(),
                started.elapsed().as_secs_f32()
            );
            Ok(Outcome::Done)
        }
        Some(Command::Info { path, json, decode }) => {
            let dataset = Dataset::open(&path).with_context(|| format!("cannot open dataset {}", path.display()))?;
            let mut info = DatasetInfo::gather(&dataset);
            if decode {
                info.add_decode_problems(&dataset);
            }
            if json {
                println!("{}", serde_json::to_string_pretty(&info)?);
            } else {
                print!("{}", info_text(&info));
            }
            Ok(Outcome::Done)
        }
    }
}

fn info_text(info: &DatasetInfo) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(s, "dataset   {}", info.root);
    let _ = writeln!(s, "format    {}", info.format.name());
    let _ = writeln!(s, "frames    {} ({} labelled)", info.frames, info.labelled);
    let splits: Vec<String> = info.splits.iter().map(|(k, v)| format!("{k} {v}")).collect();
    let _ = writeln!(s, "splits    {}", splits.join(", "));
    let mods: Vec<String> = info.modalities.iter().map(|(k, v)| format!("{k} {v}")).collect();
    let _ = writeln!(s, "modalities {}", mods.join(", "));
    let sizes: Vec<String> = info.sizes.iter().map(|(k, v)| format!("{k} ({v} frames)")).collect();
    let _ = writeln!(s, "sizes     {}", sizes.join(", "));
    let classes: Vec<String> = info.classes.classes.iter().map(|c| format!("{}={}", c.id, c.name)).collect();
    let _ = writeln!(s, "classes   {} [{}]", info.classes.name, classes.join(", "));
    if info.read_only {
        let _ = writeln!(s, "read-only: labels cannot be saved here");
    }
    let _ = writeln!(s, "warnings  {}", info.warnings.len());
    for w in &info.warnings {
        let _ = writeln!(s, "  - {w}");
    }
    let _ = writeln!(s, "problems  {}", info.problems.len());
    for p in &info.problems {
        let _ = writeln!(s, "  - {p}");
    }
    s
}
