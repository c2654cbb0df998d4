//! `learn`, `prelabel` and `infer`: the pixel classifier from the terminal, through the same core
//! calls as the GUI's Learn panel.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};

use crate::base::jobs::{Cancel, Progress};
use crate::base::raster;
use crate::dataset::{Dataset, FrameData};
use crate::predict::forest::{
    self, AnnotationSource, Classifier, FeatureConfig, ForestParams, Modalities, ThermalInput, TrainingSet,
};
use crate::predict::network::runtime::BackendChoice;
use crate::predict::network::{self, Architecture, LoadOptions, Network};
use crate::predict::{self, BatchOptions};

/// Model architectures `prelabel` and `infer` can run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Arch {
    /// The RGB + thermal pixel forest trained with `learn` (or saved from the GUI).
    Forest,
    /// PSTNet, RGB + thermal (RGB stream + fusion stream, 360x640), from `pstnet_thermal/model_best.pth`.
    Pstnet,
    /// PSTNet's RGB stream alone (ResNet-18 UNet, 360x640), from `pstnet/model_best.pth`.
    PstnetRgb,
    /// MFNet (RGB + thermal, 480x640) from its PyTorch checkpoint (.pth legacy or zip, .safetensors).
    Mfnet,
    /// Any ONNX graph with input 1 x 3|4 x H x W and output 1 x classes x H x W.
    Onnx,
}

impl Arch {
    /// The network architecture, `None` for the forest.
    fn network(self) -> Option<Architecture> {
        match self {
            Arch::Forest => None,
            Arch::Pstnet => Some(Architecture::Pstnet),
            Arch::PstnetRgb => Some(Architecture::PstnetRgb),
            Arch::Mfnet => Some(Architecture::Mfnet),
            Arch::Onnx => Some(Architecture::Onnx),
        }
    }
}

/// Inference backend for networks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum BackendArg {
    /// ONNX Runtime when its library is found, else tract.
    Auto,
    /// tract (pure Rust, always available).
    Tract,
    /// ONNX Runtime (libonnxruntime.so: --ort-library, ORT_DYLIB_PATH, next to the program, or a
    /// Python onnxruntime wheel).
    Ort,
}

/// How networks run (`prelabel`, `infer`).
#[derive(Debug, clap::Args)]
pub struct NetworkArgs {
    /// Inference backend for networks.
    #[arg(long, value_enum, default_value_t = BackendArg::Auto)]
    pub backend: BackendArg,
    /// ONNX Runtime library to load (libonnxruntime.so).
    #[arg(long)]
    pub ort_library: Option<PathBuf>,
    /// Inference threads (0: all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
}

impl NetworkArgs {
    pub(super) fn options(&self) -> LoadOptions {
        let backend = match self.backend {
            BackendArg::Auto => BackendChoice::Auto,
            BackendArg::Tract => BackendChoice::Tract,
            BackendArg::Ort => BackendChoice::Ort,
        };
        LoadOptions { backend, threads: self.threads, ort_library: self.ort_library.clone() }
    }
}

/// A loaded model of any architecture.
enum Loaded {
    Forest(Box<Classifier>),
    Network(Box<Network>),
}

impl Loaded {
    fn classes(&self) -> usize {
        match self {
            Loaded::Forest(m) => m.class_names.len(),
            Loaded::Network(n) => n.classes,
        }
    }

    fn predictor(&self) -> &dyn predict::FramePredictor {
        match self {
            Loaded::Forest(m) => m.as_ref(),
            Loaded::Network(n) => n.as_ref(),
        }
    }
}

/// `export-onnx` arguments.
#[derive(Debug, clap::Args)]
pub struct ExportOnnxArgs {
    /// Network architecture.
    #[arg(long, value_enum)]
    pub arch: Arch,
    /// Checkpoint (.pth legacy or zip, .safetensors).
    #[arg(long)]
    pub weights: PathBuf,
    /// ONNX file to write.
    #[arg(long)]
    pub out: PathBuf,
}

/// `learn` arguments.
#[derive(Debug, clap::Args)]
pub struct LearnArgs {
    /// Dataset folder.
    pub path: PathBuf,
    /// Training annotations: a folder of `<frame>.png` scribbles (255 = not annotated, else a class
    /// id), `stored` (the GUI's scribbles), `labels` (the frames' labels, sampled per class), or
    /// `protocol[:SEED[:FRACTION]]` (benchmark scribbles drawn inside the labels).
    #[arg(long)]
    pub scribbles: String,
    /// Model file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Only frames of this split.
    #[arg(long)]
    pub split: Option<String>,
    /// Only these frames (names, comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub frames: Vec<String>,
    /// Feature sources: both, rgb or thermal.
    #[arg(long, default_value = "both", value_parser = parse_modalities)]
    pub features: Modalities,
    /// Thermal input: agc8 (the 8-bit image), raw16 (raw counts, stretched per frame) or celsius
    /// (temperatures of radiometric camera files, one scale for all frames).
    #[arg(long, default_value = "agc8", value_parser = parse_thermal)]
    pub thermal: ThermalInput,
    /// Add Hessian eigenvalue features.
    #[arg(long)]
    pub hessian: bool,
    /// Add structure-tensor eigenvalue features.
    #[arg(long)]
    pub structure_tensor: bool,
    /// Use the thermal image as the dataset has it, without moving it onto RGB by the frame's
    /// registration error (the edge-correlation peak).
    #[arg(long)]
    pub no_align_thermal: bool,
    /// Train on every feature, without choosing among the feature sets by holding out whole
    /// strokes.
    #[arg(long)]
    pub all_features: bool,
    /// Number of trees.
    #[arg(long, default_value_t = ForestParams::default().trees)]
    pub trees: usize,
    /// Deepest split level.
    #[arg(long, default_value_t = ForestParams::default().max_depth)]
    pub max_depth: u32,
    /// Most samples per class and frame.
    #[arg(long, default_value_t = forest::DEFAULT_MAX_PER_CLASS)]
    pub per_class: usize,
    /// Seed (sampling and forest).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Also write the annotation map used for each frame as `<DIR>/<frame>.png` (to inspect the
    /// protocol scribbles, or feed them to another tool).
    #[arg(long)]
    pub write_scribbles: Option<PathBuf>,
}

/// `prelabel` arguments.
#[derive(Debug, clap::Args)]
pub struct PrelabelArgs {
    /// Dataset folder.
    pub path: PathBuf,
    /// Model architecture.
    #[arg(long, value_enum)]
    pub arch: Arch,
    /// Model file.
    #[arg(long)]
    pub weights: PathBuf,
    /// Only frames of this split.
    #[arg(long)]
    pub split: Option<String>,
    /// Only these frames (names, comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub frames: Vec<String>,
    /// Only frames without a label file.
    #[arg(long)]
    pub unlabelled: bool,
    /// Only shard I of N (0-based, `I/N`), for cluster job arrays.
    #[arg(long, value_parser = parse_shard)]
    pub shard: Option<(usize, usize)>,
    /// Predict frames that already have a stored prediction again.
    #[arg(long)]
    pub overwrite: bool,
    /// Predict verified frames too (by default they are left out: their labels are trusted, and
    /// the queue is the frames still to verify; model review of verified frames needs this).
    #[arg(long)]
    pub verified_too: bool,
    /// Name of the prediction set (`<split>/predictions/<NAME>/`); default: the architecture for
    /// pstnet, pstnet-rgb and mfnet, else the weights file's stem.
    #[arg(long)]
    pub name: Option<String>,
    /// Backend, ONNX Runtime library and threads for networks.
    #[command(flatten)]
    pub network: NetworkArgs,
}

/// `infer` arguments.
#[derive(Debug, clap::Args)]
pub struct InferArgs {
    /// Model architecture.
    #[arg(long, value_enum)]
    pub arch: Arch,
    /// Model file.
    #[arg(long)]
    pub weights: PathBuf,
    /// Colour image (8-bit RGB PNG).
    #[arg(long)]
    pub rgb: Option<PathBuf>,
    /// 8-bit thermal image.
    #[arg(long)]
    pub thermal: Option<PathBuf>,
    /// Raw 16-bit thermal image.
    #[arg(long)]
    pub thermal_raw: Option<PathBuf>,
    /// MFNet-style 4-channel PNG (RGB + thermal in alpha), instead of --rgb / --thermal.
    #[arg(long)]
    pub rgbt: Option<PathBuf>,
    /// Prediction PNG to write (class ids).
    #[arg(long)]
    pub out: PathBuf,
    /// Confidence PNG to write (top probability, 0..255).
    #[arg(long)]
    pub confidence: Option<PathBuf>,
    /// Networks only: float32 C x H x W logits at the network's resolution, as a NumPy .npy file.
    #[arg(long)]
    pub logits: Option<PathBuf>,
    /// Backend, ONNX Runtime library and threads for networks.
    #[command(flatten)]
    pub network: NetworkArgs,
}

fn parse_modalities(s: &str) -> Result<Modalities, String> {
    Modalities::parse(s).ok_or_else(|| format!("{s:?}: expected both, rgb or thermal"))
}

fn parse_thermal(s: &str) -> Result<ThermalInput, String> {
    match s {
        "agc8" | "8" => Ok(ThermalInput::Agc8),
        "raw16" | "16" => Ok(ThermalInput::Raw16),
        "celsius" | "c" => Ok(ThermalInput::Celsius),
        _ => Err(format!("{s:?}: expected agc8, raw16 or celsius")),
    }
}

pub(super) fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (i, n) = s.split_once('/').ok_or_else(|| format!("{s:?}: expected I/N, e.g. 0/4"))?;
    let (i, n): (usize, usize) =
        (i.parse().map_err(|e| format!("{s:?}: {e}"))?, n.parse().map_err(|e| format!("{s:?}: {e}"))?);
    if n == 0 || i >= n {
        return Err(format!("{s:?}: need 0 <= I < N"));
    }
    Ok((i, n))
}

/// Dataset indices chosen by `--split`, `--frames` and `--unlabelled`.
fn select(dataset: &Dataset, split: Option<&str>, frames: &[String], unlabelled: bool) -> Result<Vec<usize>> {
    if let Some(s) = split
        && !dataset.splits().iter().any(|x| x == s)
    {
        bail!("dataset {} has no split {s} (it has {})", dataset.root().display(), dataset.splits().join(", "));
    }
    for f in frames {
        if crate::workflow::ops::find_frame(dataset, f).is_none() {
            bail!("dataset {} has no frame named {f}", dataset.root().display());
        }
    }
    Ok((0..dataset.frames().len())
        .filter(|&i| {
            let f = &dataset.frames()[i];
            split.is_none_or(|s| f.split == s)
                && (frames.is_empty() || frames.iter().any(|n| crate::workflow::ops::find_frame(dataset, n) == Some(i)))
                && (!unlabelled || !f.labelled)
        })
        .collect())
}

/// Stops `cancel` on Ctrl+C so that a batch ends between frames, with no half-written file.
/// Runs `work` on a worker thread while a terminal progress bar follows `progress` (in frames);
/// `what` names the work if its thread panics.
pub(super) fn with_progress_bar<T: Send>(
    progress: &Progress,
    what: &str,
    work: impl FnOnce() -> T + Send,
) -> Result<T> {
    with_progress_bar_of(progress, what, "frames", work)
}

/// [`with_progress_bar`] counting `unit` (e.g. "pairs").
pub(super) fn with_progress_bar_of<T: Send>(
    progress: &Progress,
    what: &str,
    unit: &str,
    work: impl FnOnce() -> T + Send,
) -> Result<T> {
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{{bar:40}} {{pos}}/{{len}} {unit}  {{per_sec}}  ETA {{eta}}"
        ))
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let result = std::thread::scope(|scope| {
        let worker = scope.spawn(work);
        while !worker.is_finished() {
            let (done, total) = progress.get();
            bar.set_length(total);
            bar.set_position(done);
            std::thread::sleep(Duration::from_millis(100));
        }
        worker.join()
    });
    bar.finish_and_clear();
    result.map_err(|_| anyhow::anyhow!("the {what} worker panicked"))
}

pub(super) fn cancel_on_ctrl_c() -> Cancel {
    let cancel = Cancel::new();
    let c = cancel.clone();
    // A second handler cannot be installed in one process (tests call run() repeatedly); the first
    // one keeps working for the process, so a failure here is not an error.
    let _ = ctrlc::set_handler(move || c.cancel());
    cancel
}

pub(super) fn run_learn(args: &LearnArgs) -> Result<()> {
    let dataset = super::open(&args.path)?;
    let source = AnnotationSource::parse(&args.scribbles).map_err(anyhow::Error::msg)?;
    let frames = select(&dataset, args.split.as_deref(), &args.frames, false)?;
    let config = FeatureConfig {
        modalities: args.features,
        thermal: args.thermal,
        hessian: args.hessian,
        structure_tensor: args.structure_tensor,
        align_thermal: !args.no_align_thermal,
        ..FeatureConfig::default()
    };
    config.validate()?;
    let classes = dataset.classes().len();
    let params = ForestParams {
        trees: args.trees.max(1),
        max_depth: args.max_depth,
        seed: args.seed,
        ..ForestParams::default()
    };
    let cancel = cancel_on_ctrl_c();
    let started = Instant::now();
    let mut set = TrainingSet::new(config.clone(), classes, None).with_selection(!args.all_features);
    let mut skipped = Vec::new();
    let mut moved = Vec::new();
    for &i in &frames {
        if cancel.is_cancelled() {
            bail!("cancelled; no model written");
        }
        let entry = &dataset.frames()[i];
        if source.needs_labels() && !entry.labelled {
            continue;
        }
        let data = dataset.load_frame(i).with_context(|| format!("cannot read frame {}", entry.name))?;
        let Some(map) = source.annotations(entry, &data, classes).with_context(|| format!("frame {}", entry.name))?
        else {
            skipped.push(entry.name.clone());
            continue;
        };
        if let Some(dir) = &args.write_scribbles {
            let path = dir.join(format!("{}.png", entry.name));
            forest::save_scribbles(&path, &map).with_context(|| format!("cannot write {}", path.display()))?;
        }
        let shift = set
            .add_frame(&data, &map, args.per_class, args.seed ^ i as u64, &cancel)
            .with_context(|| format!("frame {}", entry.name))?
            .1;
        if let Some((dx, dy)) = shift {
            moved.push(format!("{} ({dx:+}, {dy:+})", entry.name));
        }
    }
    if set.frames() == 0 {
        bail!("no frame has annotations from {:?} ({} frames looked at)", args.scribbles, frames.len());
    }
    let names = dataset.classes().classes.iter().map(|c| c.name.clone()).collect::<Vec<_>>();
    let (used, per_class, sample_count) = (set.frames(), set.samples().per_class(classes), set.samples().len());
    let model = set.train(names.clone(), &params, &cancel)?;
    model.save(&args.out).with_context(|| format!("cannot write model {}", args.out.display()))?;
    let counts: Vec<String> =
        names.iter().zip(&per_class).filter(|(_, n)| **n > 0).map(|(name, n)| format!("{name} {n}")).collect();
    eprintln!(
        "trained {} trees on {} samples from {used} frames ({}) in {:.2} s; wrote {}",
        model.forest.trees.len(),
        sample_count,
        counts.join(", "),
        started.elapsed().as_secs_f32(),
        args.out.display()
    );
    if let Some(choice) = &model.info.selection {
        eprintln!("features: {}", choice.describe());
        let scores: Vec<String> = choice
            .candidates
            .iter()
            .filter(|c| c.held_out.is_finite())
            .map(|c| format!("{} {:.3}", c.name, c.held_out))
            .collect();
        if !scores.is_empty() {
            eprintln!("held-out mIoU per feature set: {}", scores.join(", "));
        }
    }
    if !moved.is_empty() {
        let shown = moved.iter().take(10).cloned().collect::<Vec<_>>().join(", ");
        let more = if moved.len() > 10 { format!(" and {} more", moved.len() - 10) } else { String::new() };
        eprintln!("thermal moved onto RGB by its registration error (dx, dy px) in {shown}{more}");
    }
    if !skipped.is_empty() && skipped.len() <= 10 {
        eprintln!("frames without annotations: {}", skipped.join(", "));
    } else if !skipped.is_empty() {
        eprintln!("{} frames had no annotations", skipped.len());
    }
    Ok(())
}

fn load_model(arch: Arch, weights: &Path, options: &LoadOptions) -> Result<Loaded> {
    if !weights.exists() {
        bail!("weights file {} does not exist", weights.display());
    }
    match arch.network() {
        None => Ok(Loaded::Forest(Box::new(Classifier::load(weights)?))),
        Some(architecture) => {
            let started = Instant::now();
            let net = Network::load(architecture, weights, options)?;
            eprintln!(
                "{} loaded in {:.2} s: {} classes, input {}x{}x{}, backend {}",
                architecture.name(),
                started.elapsed().as_secs_f32(),
                net.classes,
                net.input.channels,
                net.input_size.0,
                net.input_size.1,
                net.backend.name()
            );
            Ok(Loaded::Network(Box::new(net)))
        }
    }
}

pub(super) fn run_export_onnx(args: &ExportOnnxArgs) -> Result<()> {
    let Some(architecture) = args.arch.network() else {
        bail!("--arch forest is a pixel forest, not a network: there is no ONNX graph to export");
    };
    if !args.weights.exists() {
        bail!("weights file {} does not exist", args.weights.display());
    }
    let (proto, input) = network::build_graph(architecture, &args.weights)?;
    let (_, _, _, classes) = network::graph_shapes(&proto).map_err(anyhow::Error::msg)?;
    let bytes = prost::Message::encode_to_vec(&proto);
    raster::write_file_atomic(&args.out, &bytes).with_context(|| format!("cannot write {}", args.out.display()))?;
    eprintln!(
        "wrote {} ({classes} classes, input 1x{}x{}x{}, {:.1} MB)",
        args.out.display(),
        input.channels,
        input.size.0,
        input.size.1,
        bytes.len() as f64 / 1e6
    );
    Ok(())
}

/// Writes a float32 array as a NumPy `.npy` file (format 1.0, little-endian, C order).
fn write_npy(path: &Path, shape: &[usize], data: &[f32]) -> Result<()> {
    let dims: Vec<String> = shape.iter().map(usize::to_string).collect();
    let tuple = if dims.len() == 1 { format!("({},)", dims[0]) } else { format!("({})", dims.join(", ")) };
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {tuple}, }}");
    // Magic (6) + version (2) + length (2) + header + newline, padded to a multiple of 64.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = Vec::with_capacity(10 + header.len() + data.len() * 4);
    bytes.extend_from_slice(b"\x93NUMPY\x01\x00");
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    for v in data {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    raster::write_file_atomic(path, &bytes).with_context(|| format!("cannot write {}", path.display()))
}

pub(super) fn run_prelabel(args: &PrelabelArgs) -> Result<()> {
    let dataset = super::open(&args.path)?;
    let model = load_model(args.arch, &args.weights, &args.network.options())?;
    dataset
        .classes()
        .check_model_classes(model.classes(), &args.weights.display().to_string())
        .map_err(anyhow::Error::msg)?;
    let name = match &args.name {
        Some(n) => n.clone(),
        // The published PSTNet files are all called model_best.pth: name those sets by architecture.
        None => match args.arch.network() {
            Some(a @ (Architecture::Pstnet | Architecture::PstnetRgb | Architecture::Mfnet)) => a.name().to_owned(),
            _ => args.weights.file_stem().map_or("forest".into(), |s| s.to_string_lossy().into_owned()),
        },
    };
    predict::check_model_name(&name).map_err(anyhow::Error::msg)?;
    let mut frames = select(&dataset, args.split.as_deref(), &args.frames, args.unlabelled)?;
    let before = frames.len();
    if !args.verified_too {
        // Every status at once: in parallel, unchanged sidecars from the index.
        let statuses = crate::workflow::ops::all_status(&dataset);
        frames.retain(|&i| statuses[i].state.state != crate::workflow::FrameState::Verified);
    }
    if frames.len() < before {
        eprintln!("{} verified frame(s) left out (--verified-too predicts them too)", before - frames.len());
    }
    let options = BatchOptions { overwrite: args.overwrite, shard: args.shard };
    let cancel = cancel_on_ctrl_c();
    let progress = Progress::default();
    let started = Instant::now();
    let report = with_progress_bar(&progress, "prelabel", || {
        predict::run_batch(&dataset, &frames, &name, model.predictor(), &options, &cancel, &progress)
    })?;
    let secs = started.elapsed().as_secs_f64();
    eprintln!(
        "{} frames predicted, {} already done, {} failed in {secs:.1} s ({:.1} frames/min; predicting alone {:.1} s); predictions in <split>/predictions/{name}/",
        report.done,
        report.skipped,
        report.failed.len(),
        report.done as f64 / secs.max(1e-9) * 60.0,
        report.predicting.as_secs_f64(),
    );
    for f in report.failed.iter().take(20) {
        eprintln!("  {f}");
    }
    if report.cancelled {
        bail!("cancelled after {} frames; run again to resume", report.done);
    }
    if !report.failed.is_empty() {
        bail!("{} of {} frames failed", report.failed.len(), frames.len());
    }
    Ok(())
}

pub(super) fn run_infer(args: &InferArgs) -> Result<()> {
    let model = load_model(args.arch, &args.weights, &args.network.options())?;
    let frame = read_inputs(args)?;
    let prediction = match &model {
        Loaded::Forest(m) => {
            if args.logits.is_some() {
                bail!("--logits is for networks; the forest has no logits (its confidence is --confidence)");
            }
            m.predict_frame(&frame, &Cancel::new())?
        }
        Loaded::Network(net) => {
            if net.input.channels == 3 && args.thermal.is_some() {
                bail!(
                    "--arch {} is an RGB-only network: it takes no thermal image (drop --thermal, or use a \
                     thermal network such as --arch pstnet)",
                    net.architecture.name()
                );
            }
            let logits = net.run(net.input_of(&frame)?)?;
            if let Some(path) = &args.logits {
                write_npy(path, &[net.classes, net.input_size.0, net.input_size.1], &logits)?;
            }
            network::logits_to_prediction(
                &logits,
                net.classes,
                net.input_size,
                (frame.height as usize, frame.width as usize),
            )
        }
    };
    raster::save_labels(&args.out, &prediction.labels)?;
    if let Some(c) = &args.confidence {
        raster::save_gray8(c, &prediction.confidence)?;
    }
    eprintln!("wrote {}", args.out.display());
    Ok(())
}

fn read_inputs(args: &InferArgs) -> Result<FrameData> {
    let (rgb, thermal) = match (&args.rgbt, &args.rgb) {
        (Some(_), Some(_)) => bail!("give --rgbt or --rgb, not both"),
        (Some(p), None) => {
            let (rgb, t) = raster::read_rgbt(p)?;
            (Some(rgb), Some(t))
        }
        (None, rgb) => {
            let rgb = rgb.as_deref().map(raster::read_rgb8).transpose()?;
            let t = args.thermal.as_deref().map(raster::read_gray8).transpose()?;
            (rgb, t)
        }
    };
    let raw = args.thermal_raw.as_deref().map(raster::read_gray16).transpose()?;
    let sizes: Vec<(String, (u32, u32))> = [
        rgb.as_ref().map(|i| ("RGB", i.size())),
        thermal.as_ref().map(|i| ("thermal", i.size())),
        raw.as_ref().map(|i| ("raw thermal", i.size())),
    ]
    .into_iter()
    .flatten()
    .map(|(n, s)| (n.to_owned(), s))
    .collect();
    let Some((_, (w, h))) = sizes.first().cloned() else {
        bail!("give at least one input image (--rgb, --thermal, --rgbt)")
    };
    if let Some((name, (x, y))) = sizes.iter().find(|(_, s)| *s != (w, h)) {
        bail!("the {name} image is {x}x{y}, the {} image {w}x{h}", sizes[0].0);
    }
    Ok(FrameData {
        celsius: None,
        rgb,
        thermal,
        thermal_raw: raw,
        depth: None,
        labels: raster::Labels::filled(w, h, 0),
        width: w,
        height: h,
    })
}
