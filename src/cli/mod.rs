//! Command-line interface. Every command calls the same core functions the GUI uses.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};

mod align;
mod calibrate;
mod interchange;
mod learn;
mod rank;
mod reports;
mod segment;
mod thermal;
mod train;

pub use learn::{Arch, ExportOnnxArgs, InferArgs, LearnArgs, PrelabelArgs};
pub use segment::SegmentArgs;

use crate::dataset::synth::{self, SynthOptions};
use crate::dataset::{Dataset, DatasetInfo};
use crate::workflow::{Action, Role};

/// Build and audit RGB-thermal segmentation datasets (PST900, MFNet).
#[derive(Debug, Parser)]
#[command(name = "rgbt-label", version, about)]
pub struct Cli {
    /// What to do; with none, the GUI opens on the last dataset or the bundled sample.
    #[command(subcommand)]
    pub command: Option<Command>,
    /// Your name in the workflow history, for the GUI opened with no subcommand (it remembers it).
    #[arg(long)]
    pub user: Option<String>,
    /// DJI's Thermal SDK library (libdirp.so / libdirp.dll, or the SDK's folder): DJI R-JPEGs
    /// then give °C (else RGBT_LABEL_DJI_SDK; the GUI also has a setting).
    #[arg(long, global = true, value_name = "PATH")]
    pub dji_sdk: Option<PathBuf>,
    /// Read every folder and file instead of the per-user index of listings, headers, label hashes
    /// and sidecar summaries (and write none); else RGBT_LABEL_INDEX=off.
    #[arg(long, global = true)]
    pub no_index: bool,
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
        /// Your name in the workflow history (the GUI remembers it).
        #[arg(long)]
        user: Option<String>,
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
    /// Write the registration demo: a rig's calibration.json and captures of a known scene (RGB,
    /// depth, the thermal camera's own images in thermal_native/) for register-dataset and the
    /// GUI's alignment check; the frames named by --slipped have their thermal 4 px off.
    SynthRig {
        /// Output folder.
        out: PathBuf,
        /// Number of frames.
        #[arg(long, default_value_t = 4)]
        frames: usize,
        /// RGB width (the thermal camera is half as wide, 5:4).
        #[arg(long, default_value_t = 1280)]
        width: u32,
        /// RGB height.
        #[arg(long, default_value_t = 720)]
        height: u32,
        /// Frame numbers (0-based, comma-separated) whose thermal slipped; `--slipped` alone: none.
        #[arg(long, value_delimiter = ',', num_args = 0.., default_value = "1")]
        slipped: Vec<usize>,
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
    /// Workflow progress: frames per state, per annotator and verifier, rejection rate, open issues.
    Status {
        /// Dataset folder.
        path: PathBuf,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Take a workflow action on one frame (exit status 0 when done, non-zero with the reason when refused).
    Workflow {
        /// Dataset folder.
        path: PathBuf,
        /// Frame name (file stem), or split/name.
        frame: String,
        /// start, submit, resubmit, verify, reject or reopen.
        action: Action,
        /// Role: annotator or verifier (default: the role the action belongs to).
        #[arg(long)]
        role: Option<Role>,
        /// Note for the history.
        #[arg(long, default_value = "")]
        note: String,
        /// Issue to add, KIND@X,Y[,W,H][:CLASS][:COMMENT]; KIND is wrong_class, missed_artifact, boundary or other. Repeatable.
        #[arg(long)]
        issue: Vec<String>,
        /// Take over someone else's expired lease on the frame.
        #[arg(long)]
        take_over: bool,
        /// Your name in the workflow history (required).
        #[arg(long)]
        user: Option<String>,
    },
    /// Evaluate predictions against labels (IoU by a named convention, as the papers compute it).
    Eval {
        /// Dataset whose labels are the reference (use with --pred-set), instead of --gt.
        path: Option<PathBuf>,
        /// Folder of prediction PNGs (class ids).
        #[arg(long)]
        pred: Option<PathBuf>,
        /// Folder of label PNGs.
        #[arg(long)]
        gt: Option<PathBuf>,
        /// Name of a prediction set stored in the dataset (`<split>/predictions/<NAME>/`).
        #[arg(long)]
        pred_set: Option<String>,
        /// pst900, rtfnet or mfnet (default: the dataset's paper, mfnet for an MFNet dataset; else pst900).
        #[arg(long)]
        convention: Option<crate::eval::metrics::Convention>,
        /// Number of classes, 1 to 256 (label ids are 8-bit; default: the dataset's class set, else
        /// the convention's, 5 or 9).
        #[arg(long, value_parser = clap::value_parser!(u16).range(1..=256))]
        classes: Option<u16>,
        /// Label id to leave out (e.g. 255).
        #[arg(long)]
        ignore: Option<u8>,
        /// Pair files by name or by sorted order.
        #[arg(long, value_enum, default_value = "name")]
        pair_by: PairByArg,
        /// Compare at the prediction's size (labels resized by nearest) or the label's.
        #[arg(long, value_enum, default_value = "prediction")]
        at: EvalAtArg,
        /// Also print per-frame IoU.
        #[arg(long)]
        per_frame: bool,
        /// Skip unreadable or mismatched files (listed) instead of stopping.
        #[arg(long)]
        skip_bad: bool,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Register thermal into the RGB frame with depth (the PST900 paper's eq. 1-2): holes where the
    /// thermal camera cannot see.
    Register(RegisterArgs),
    /// Register every frame of a PST900-layout dataset that holds thermal_native/ (and
    /// thermal_raw_native/): writes thermal/ and thermal_raw/, resumable, never overwriting
    /// without --overwrite, applying the corrections verifiers saved.
    RegisterDataset(align::RegisterDatasetArgs),
    /// Describe a thermal camera's own file (FLIR radiometric JPEG, FFF, SEQ, 16-bit TIFF): its
    /// frames, raw size and range, camera constants, temperature range, visible image.
    ThermalInfo(thermal::ThermalInfoArgs),
    /// Write a thermal camera file's raw counts (16-bit PNG), temperatures (°C, float32 .npy) and
    /// visible image (PNG).
    ThermalExport(thermal::ThermalExportArgs),
    /// Write a PST900-layout dataset from a folder of thermal camera files: rgb/ (the visible
    /// image), thermal/ (8-bit stretch), thermal_raw/ (u16), thermal_celsius/ (centi-kelvin u16),
    /// labels/, manifest.json; resumable.
    ImportThermal(thermal::ImportThermalArgs),
    /// Show or change a camera folder's saved settings: the visible-to-thermal mapping per camera
    /// model (shift, scale, from a calibration) and object parameters (emissivity, distance, ...).
    CameraSettings(thermal::CameraSettingsArgs),
    /// Calibrate an RGB-thermal rig from capture pairs of a passive chessboard (rgb/<name>.png,
    /// thermal/<name>.png): both cameras' intrinsics and distortion and the thermal camera's pose,
    /// written as the calibration file register and register-dataset read.
    Calibrate(calibrate::CalibrateArgs),
    /// Write capture pairs of a board rendered with a known rig (truth.json), to try calibrate.
    SynthCalibration(calibrate::SynthCalibrationArgs),
    /// How far apart two calibrations put RGB pixels in the thermal image (thermal pixels, at
    /// several depths): what a recalibration changes for registration.
    CalibDiff(calibrate::CalibDiffArgs),
    /// Score how well each frame's thermal agrees with its RGB (edge correlation and the shift
    /// where it peaks), worst-aligned first.
    AlignCheck(align::AlignCheckArgs),
    /// Record (or clear) a verifier's registration correction for one frame: a thermal shift in
    /// pixels and a roll in degrees, applied by register-dataset (or now, with --apply).
    AlignNudge(align::AlignNudgeArgs),
    /// Fill the holes (0) of a thermal image (Telea or Navier-Stokes, pixel for pixel as OpenCV 5.1's
    /// inpaint); Telea also fills raw 16-bit thermal from its raw counts.
    FillHoles {
        /// Thermal with holes (value 0): 8-bit grey, or 16-bit grey for Telea.
        input: PathBuf,
        /// Where the filled image goes.
        output: PathBuf,
        /// Telea's fast marching (OpenCV INPAINT_TELEA) or Navier-Stokes (INPAINT_NS).
        #[arg(long, value_enum, default_value = "telea")]
        method: FillMethod,
        /// Neighbourhood radius in pixels (1 to 100; the toolkit's fill_thermal uses 10).
        #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=100))]
        radius: u32,
        /// Leave the first row and column unfilled, as the OpenCV release that filled PST900 did
        /// (reproduces its *_filled.png files exactly; Telea only).
        #[arg(long)]
        legacy_edges: bool,
    },
    /// Dataset statistics (the PST900 paper's Table I) and ENet class weights.
    Stats {
        /// Dataset folder.
        path: PathBuf,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
        /// `ini` prints the class weights in the PST900 toolkit's [ClassWeights] layout.
        #[arg(long)]
        format: Option<String>,
        /// Smallest connected component (pixels) counted as an object.
        #[arg(long, default_value_t = crate::eval::stats::DEFAULT_MIN_AREA)]
        min_area: u32,
    },
    /// Copy the frames in one state (default: verified) into a clean dataset with a manifest, or
    /// write their labels as CVAT masks, COCO, labelme or Datumaro (--format).
    Export(interchange::ExportArgs),
    /// Read labels from CVAT masks, COCO, labelme or Datumaro into a dataset's frames.
    Import(interchange::ImportArgs),
    /// Train the RGB + thermal pixel forest from scribbles or labels and save it as a model file.
    Learn(LearnArgs),
    /// Predict frames of a dataset with a model and store the predictions (resumable).
    Prelabel(PrelabelArgs),
    /// List the frames a stored prediction set is least certain about first (the next frames to
    /// verify).
    Rank(rank::RankArgs),
    /// Click to segment: one prompt (points, a box, a previous mask) through a Segment-Anything-style
    /// encoder + decoder pair (ONNX files you supply) on RGB, thermal or both; writes the mask PNG.
    Segment(SegmentArgs),
    /// Train PSTNet or MFNet on the dataset's verified frames with PyTorch (resumable; --check
    /// says whether the Python side is ready).
    Train(train::TrainArgs),
    /// Predict one frame given as image files.
    Infer(InferArgs),
    /// Write a network built from a checkpoint as an ONNX file (for ONNX Runtime, a Jetson, ...).
    ExportOnnx(ExportOnnxArgs),
}

/// `--pair-by` values.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum PairByArg {
    /// Same file stem.
    Name,
    /// Sorted order.
    Order,
}

/// `--at` values.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum EvalAtArg {
    /// The prediction's size.
    Prediction,
    /// The label's size.
    Label,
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
        /// User name given with `--user`.
        user: Option<String>,
    },
}

/// An error as the CLI prints it: "error: " and the message, then each cause that says something
/// the lines above do not (core errors often include their source's text in their own message, and
/// repeating it under "caused by" only adds noise).
pub fn error_report(error: &anyhow::Error) -> String {
    let mut out = format!("error: {error}");
    for cause in error.chain().skip(1) {
        let text = cause.to_string();
        if !out.contains(&text) {
            out.push_str(&format!("\n  caused by: {text}"));
        }
    }
    out
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<Outcome> {
    if cli.no_index {
        crate::dataset::index::disable();
    }
    if let Some(path) = &cli.dji_sdk {
        // Loaded now, so that a wrong path fails the command before any file is read.
        crate::thermal::dirp::choose(Some(path.clone()));
        crate::thermal::dirp::active()
            .with_context(|| format!("--dji-sdk {}: cannot use DJI's Thermal SDK", path.display()))?;
    }
    match cli.command {
        None => Ok(Outcome::Gui { dataset: None, frame: None, user: cli.user }),
        Some(Command::Open { path, frame, user }) => {
            // Fail here, with a clear message, rather than in a window.
            let dataset = Dataset::open(&path).with_context(|| format!("cannot open dataset {}", path.display()))?;
            if let Some(name) = &frame
                && dataset.find(name).is_none()
            {
                bail!("dataset {} has no frame named {name}", path.display());
            }
            Ok(Outcome::Gui { dataset: Some(path), frame, user: user.or(cli.user) })
        }
        Some(Command::SynthRig { out, frames, width, height, slipped }) => {
            if !(64..=4096).contains(&width) || !(48..=4096).contains(&height) {
                bail!("synth-rig frames must be 64x48 to 4096x4096 pixels (got {width}x{height})");
            }
            if frames == 0 || frames > 10_000 {
                bail!("--frames must be 1 to 10000 (got {frames})");
            }
            if out.exists() && std::fs::read_dir(&out).map(|mut d| d.next().is_some()).unwrap_or(true) {
                bail!("{} exists and is not an empty folder", out.display());
            }
            crate::align::scene::write_rig_dataset(&out, frames, (width, height), &slipped)
                .with_context(|| format!("cannot write the registration demo to {}", out.display()))?;
            eprintln!(
                "wrote {frames} captures of {width}x{height} with calibration.json to {}; next: rgbt-label register-dataset {}",
                out.display(),
                out.display()
            );
            Ok(Outcome::Done)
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
        Some(Command::Status { path, json }) => reports::run_status(&path, json).map(|_| Outcome::Done),
        Some(Command::Workflow { path, frame, action, role, note, issue, take_over, user }) => {
            let user = user.or(cli.user);
            reports::run_workflow(&path, &frame, action, user, role, &note, &issue, take_over).map(|_| Outcome::Done)
        }
        Some(Command::Export(args)) => interchange::run_export(&args).map(|_| Outcome::Done),
        Some(Command::Import(args)) => {
            let user = args.user.clone().or(cli.user);
            interchange::run_import(&args, user).map(|_| Outcome::Done)
        }
        Some(Command::Learn(args)) => learn::run_learn(&args).map(|_| Outcome::Done),
        Some(Command::Prelabel(args)) => learn::run_prelabel(&args).map(|_| Outcome::Done),
        Some(Command::Train(args)) => train::run_train(&args).map(|_| Outcome::Done),
        Some(Command::Rank(args)) => rank::run_rank(&args).map(|_| Outcome::Done),
        Some(Command::Segment(args)) => segment::run_segment(&args).map(|_| Outcome::Done),
        Some(Command::Infer(args)) => learn::run_infer(&args).map(|_| Outcome::Done),
        Some(Command::ExportOnnx(args)) => learn::run_export_onnx(&args).map(|_| Outcome::Done),
        Some(Command::Eval {
            path,
            pred,
            gt,
            pred_set,
            convention,
            classes,
            ignore,
            pair_by,
            at,
            per_frame,
            skip_bad,
            json,
        }) => {
            // With a dataset, its class set and its paper's convention are the defaults.
            let dataset = path.as_deref().map(open).transpose()?;
            let class_set = dataset.as_ref().map(|d| d.classes().clone());
            let convention = convention
                .or_else(|| class_set.as_ref().map(crate::eval::review::default_convention))
                .unwrap_or(crate::eval::metrics::Convention::Pst900);
            let classes = match (classes, &class_set) {
                (Some(n), _) => usize::from(n),
                (None, Some(set)) => set.len(),
                (None, None) => convention.default_classes(),
            };
            let names = class_set.unwrap_or_else(|| match convention {
                crate::eval::metrics::Convention::Pst900 => crate::base::classes::ClassSet::pst900(),
                _ => crate::base::classes::ClassSet::mfnet(),
            });
            let options = crate::eval::evaluate::EvalOptions {
                convention,
                classes,
                ignore,
                pair_by: match pair_by {
                    PairByArg::Name => crate::eval::evaluate::PairBy::Name,
                    PairByArg::Order => crate::eval::evaluate::PairBy::Order,
                },
                size: match at {
                    EvalAtArg::Prediction => crate::eval::evaluate::EvalSize::Prediction,
                    EvalAtArg::Label => crate::eval::evaluate::EvalSize::Label,
                },
                skip_bad,
            };
            let sources = reports::EvalSources { dataset: dataset.as_ref(), pred, gt, pred_set };
            reports::run_eval(sources, &options, &names, per_frame, json).map(|_| Outcome::Done)
        }
        Some(Command::Register(args)) => run_register(&args).map(|_| Outcome::Done),
        Some(Command::RegisterDataset(args)) => align::run_register_dataset(&args).map(|_| Outcome::Done),
        Some(Command::AlignCheck(args)) => align::run_align_check(&args).map(|_| Outcome::Done),
        Some(Command::Calibrate(args)) => calibrate::run_calibrate(&args).map(|_| Outcome::Done),
        Some(Command::SynthCalibration(args)) => calibrate::run_synth_calibration(&args).map(|_| Outcome::Done),
        Some(Command::ThermalInfo(args)) => thermal::run_thermal_info(&args).map(|_| Outcome::Done),
        Some(Command::ThermalExport(args)) => thermal::run_thermal_export(&args).map(|_| Outcome::Done),
        Some(Command::ImportThermal(args)) => thermal::run_import_thermal(&args).map(|_| Outcome::Done),
        Some(Command::CameraSettings(args)) => thermal::run_camera_settings(&args).map(|_| Outcome::Done),
        Some(Command::CalibDiff(args)) => calibrate::run_calib_diff(&args).map(|_| Outcome::Done),
        Some(Command::AlignNudge(args)) => {
            let user = args.user.clone().or(cli.user);
            align::run_align_nudge(&args, user).map(|_| Outcome::Done)
        }
        Some(Command::FillHoles { input, output, method, radius, legacy_edges }) => {
            run_fill_holes(&input, &output, method, radius, legacy_edges).map(|_| Outcome::Done)
        }
        Some(Command::Stats { path, json, format, min_area }) => {
            reports::run_stats(&path, json, format.as_deref(), min_area).map(|_| Outcome::Done)
        }
        Some(Command::Info { path, json, decode }) => {
            // One index session for the listing and the headers; --decode reads every file anyway.
            let index = crate::dataset::index::Session::for_root(&path).filter(|_| !decode);
            let dataset = Dataset::open_indexed(&path, index.as_ref())
                .with_context(|| format!("cannot open dataset {}", path.display()))?;
            let mut info = DatasetInfo::gather_indexed(&dataset, index.as_ref());
            if decode {
                info.add_decode_problems(&dataset);
            }
            if json {
                println!("{}", serde_json::to_string_pretty(&info)?);
            } else {
                print!("{}", reports::info_text(&info));
            }
            Ok(Outcome::Done)
        }
    }
}

fn open(path: &Path) -> Result<Dataset> {
    Dataset::open(path).with_context(|| format!("cannot open dataset {}", path.display()))
}

/// Opens a dataset with one index session that the command goes on using (each session loads and
/// writes back the whole index file, so a command that walks every frame uses one).
fn open_with_index(path: &Path) -> Result<(Dataset, Option<crate::dataset::index::Session>)> {
    let index = crate::dataset::index::Session::for_root(path);
    let dataset = Dataset::open_indexed(path, index.as_ref())
        .with_context(|| format!("cannot open dataset {}", path.display()))?;
    Ok((dataset, index))
}

/// How `fill-holes` fills.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum FillMethod {
    /// Telea's fast marching method.
    Telea,
    /// Navier-Stokes.
    Ns,
}

/// The most neighbour visits `fill-holes` starts (a few minutes on one core).
const MAX_FILL_WORK: u64 = 20_000_000_000;

fn run_fill_holes(input: &Path, output: &Path, method: FillMethod, radius: u32, legacy_edges: bool) -> Result<()> {
    use crate::base::raster;
    use crate::render::inpaint::{self, TeleaEdges};
    let (_, _, color) = raster::read_png_header(input)?;
    let edges = if legacy_edges { TeleaEdges::LegacyFirstRowAndColumn } else { TeleaEdges::FillAll };
    if legacy_edges && matches!(method, FillMethod::Ns) {
        bail!("--legacy-edges is a Telea rule: use it with --method telea");
    }
    // Each hole pixel weighs its whole (2r+1)² neighbourhood, as OpenCV's inpaint does: refuse a
    // job that would run for hours instead of starting it.
    let work_of = |holes: u64| holes * (2 * radius as u64 + 1).pow(2);
    let refuse_long = |holes: u64| -> Result<()> {
        if work_of(holes) > MAX_FILL_WORK {
            let fits = (((MAX_FILL_WORK / holes.max(1)) as f64).sqrt() as u64).saturating_sub(1) / 2;
            bail!(
                "{}: {holes} holes at --radius {radius} is {:.1e} neighbour visits (at most {MAX_FILL_WORK:.0e} are done); use --radius {} or less",
                input.display(),
                work_of(holes) as f64,
                fits.max(1)
            );
        }
        Ok(())
    };
    let (holes, left) = match (color, method) {
        (image::ColorType::L8, _) => {
            let img = raster::read_gray8(input)?;
            refuse_long(raster_holes(img.pixels()) as u64)?;
            let filled = match method {
                FillMethod::Telea => inpaint::inpaint_telea_with(&img, radius, edges),
                FillMethod::Ns => inpaint::inpaint_ns(&img, radius),
            };
            raster::save_gray8(output, &filled).with_context(|| format!("cannot write {}", output.display()))?;
            (raster_holes(img.pixels()), raster_holes(filled.pixels()))
        }
        (image::ColorType::L16, FillMethod::Telea) => {
            let img = raster::read_gray16(input)?;
            refuse_long(raster_holes(img.pixels()) as u64)?;
            let filled = inpaint::inpaint_telea_with(&img, radius, edges);
            raster::save_gray16(output, &filled).with_context(|| format!("cannot write {}", output.display()))?;
            (raster_holes(img.pixels()), raster_holes(filled.pixels()))
        }
        (image::ColorType::L16, FillMethod::Ns) => bail!(
            "{} is 16-bit grey: Navier-Stokes fills 8-bit thermal only (use --method telea for raw 16-bit)",
            input.display()
        ),
        _ => bail!(
            "{} is {}: fill-holes fills grey thermal images (8-bit, or 16-bit with telea; holes are 0)",
            input.display(),
            raster::describe_color(color)
        ),
    };
    println!("filled {} of {holes} hole pixels of {} into {}", holes - left, input.display(), output.display());
    Ok(())
}

/// The number of hole pixels (value 0).
fn raster_holes<T: Copy + Default + PartialEq>(pixels: &[T]) -> usize {
    pixels.iter().filter(|&&v| v == T::default()).count()
}

/// Arguments of `register`.
#[derive(Debug, clap::Args)]
pub struct RegisterArgs {
    /// Calibration file (JSON; docs/CALIBRATION.md).
    #[arg(long)]
    calib: PathBuf,
    /// Colour image (its size must be the calibration's rgb.size).
    #[arg(long)]
    rgb: PathBuf,
    /// Depth aligned to the colour image: 16-bit PNG in depth_scale units per metre, 0 = none.
    #[arg(long)]
    depth: PathBuf,
    /// Thermal image in its own frame, 8-bit AGC or raw 16-bit.
    #[arg(long)]
    thermal: PathBuf,
    /// Registered thermal, with the bit depth of --thermal.
    #[arg(long)]
    out: PathBuf,
    /// Hole mask to write (255 = no thermal value, 0 = registered).
    #[arg(long)]
    holes: Option<PathBuf>,
    /// A raw 16-bit thermal to register as well (with --out-raw).
    #[arg(long, requires = "out_raw")]
    thermal_raw: Option<PathBuf>,
    /// Where the registered raw 16-bit thermal goes.
    #[arg(long, requires = "thermal_raw")]
    out_raw: Option<PathBuf>,
    /// Also hide what lies within this many thermal pixels of an occluder's edge (mixed pixels;
    /// default 0: exactly the geometric occlusion).
    #[arg(long, default_value_t = 0.0, value_parser = align::parse_edge_margin)]
    edge_margin: f32,
}

fn run_register(args: &RegisterArgs) -> Result<()> {
    let calib = crate::align::Calibration::read(&args.calib)?;
    let files = crate::align::RegisterFiles {
        rgb: args.rgb.clone(),
        depth: args.depth.clone(),
        thermal: args.thermal.clone(),
        out: args.out.clone(),
        holes: args.holes.clone(),
        raw: args.thermal_raw.clone().zip(args.out_raw.clone()),
    };
    let started = std::time::Instant::now();
    let options = crate::align::RegisterOptions { edge_margin_px: args.edge_margin, ..Default::default() };
    let map =
        crate::align::register_files(&calib, &files, &options).context("registration failed; nothing was written")?;
    let total = map.fates().len().max(1);
    let counts: Vec<String> = map
        .counts()
        .into_iter()
        .filter(|&(_, n)| n > 0)
        .map(|(fate, n)| format!("{} {n} ({:.1} %)", fate.name(), 100.0 * n as f64 / total as f64))
        .collect();
    println!("registered {} in {:.2} s: {}", args.out.display(), started.elapsed().as_secs_f32(), counts.join(", "));
    Ok(())
}

#[cfg(test)]
mod tests;
