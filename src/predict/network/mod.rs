//! Segmentation networks from published PyTorch checkpoints: reading the weights ([`checkpoint`]),
//! building one ONNX graph per architecture from the state dict ([`graph`], [`params`], [`mfnet`],
//! [`pstnet`]), and, here, running it on frames: preprocessing as the reference code
//! ([`preprocess`]), two backends ([`runtime`]: tract, always there, with [`rewrite`]; ONNX Runtime,
//! loaded at run time when its library is found), logits to prediction (argmax, top softmax
//! probability, margin), as a [`FramePredictor`] for `prelabel` and `infer`.

pub mod checkpoint;
pub mod graph;
pub mod mfnet;
pub mod params;
pub mod preprocess;
pub mod pstnet;
pub mod rewrite;
pub mod runtime;

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use tract_onnx::prelude::*;

use checkpoint::CheckpointError;
use runtime::{Backend, BackendChoice};

use crate::base::jobs::Cancel;
use crate::base::raster::Plane;
use crate::dataset::FrameData;
use crate::predict::uncertainty::UncertaintySum;
use crate::predict::{FramePredictor, Prediction};

/// The networks rgbt-label runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Architecture {
    /// MFNet, 4-channel RGB + thermal input at 480x640, 9 classes.
    Mfnet,
    /// PSTNet's RGB stream alone (ResNet-18 UNet), RGB at 360x640, 5 classes.
    PstnetRgb,
    /// The full PSTNet: RGB stream plus the RGB-T fusion stream, RGB + thermal at 360x640.
    Pstnet,
    /// Any ONNX graph with one `1 x C x H x W` input (C = 3 for RGB, 4 for RGB + thermal) and one
    /// `1 x classes x H x W` logits output.
    Onnx,
}

impl Architecture {
    /// Every architecture, in menu order.
    pub const ALL: [Architecture; 4] =
        [Architecture::Pstnet, Architecture::PstnetRgb, Architecture::Mfnet, Architecture::Onnx];

    /// Name for the CLI and prediction sets.
    pub fn name(self) -> &'static str {
        match self {
            Architecture::Mfnet => "mfnet",
            Architecture::PstnetRgb => "pstnet-rgb",
            Architecture::Pstnet => "pstnet",
            Architecture::Onnx => "onnx",
        }
    }

    /// One line for menus.
    pub fn describe(self) -> &'static str {
        match self {
            Architecture::Mfnet => "MFNet (RGB-T, 480x640, .pth / .safetensors)",
            Architecture::PstnetRgb => "PSTNet RGB stream (360x640, .pth / .safetensors)",
            Architecture::Pstnet => "PSTNet RGB-T (360x640, .pth / .safetensors)",
            Architecture::Onnx => "ONNX graph (.onnx; channels and classes from the graph)",
        }
    }
}

/// Why a network could not be loaded or run.
#[derive(Debug, thiserror::Error)]
pub enum NetworkError {
    /// Reading the checkpoint failed.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// The checkpoint does not fit the architecture.
    #[error("{path}: {reason}")]
    Architecture {
        /// The checkpoint.
        path: String,
        /// Missing, unexpected or mismatched tensors.
        reason: String,
    },
    /// The backend failed.
    #[error("inference backend: {0}")]
    Backend(String),
    /// The frame lacks an input the network needs.
    #[error("the frame has no {0} image, which this network needs")]
    MissingInput(&'static str),
    /// The ONNX Runtime library could not be found or loaded.
    #[error("{0}")]
    Runtime(String),
}

/// How a frame becomes the network input.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct InputSpec {
    /// 3 (R, G, B) or 4 (R, G, B, T).
    pub channels: usize,
    /// Height and width.
    pub size: (usize, usize),
    /// Fill thermal holes (value 0) before the network sees them, as PSTNet's reference does.
    pub inpaint_thermal: bool,
}

/// How loading a network picks and sets up its backend.
#[derive(Clone, Debug, Default)]
pub struct LoadOptions {
    /// Backend choice.
    pub backend: BackendChoice,
    /// Threads for inference (0: all cores).
    pub threads: usize,
    /// ONNX Runtime library to try first (else `ORT_DYLIB_PATH`, next to the program, the Python wheel).
    pub ort_library: Option<PathBuf>,
}

impl LoadOptions {
    /// Threads to run with: the number asked for, or all cores.
    pub fn thread_count(&self) -> usize {
        if self.threads > 0 { self.threads } else { std::thread::available_parallelism().map_or(1, |n| n.get()) }
    }

    /// The backend this choice means here: Auto is ONNX Runtime when its library loads, else tract.
    pub fn resolve_backend(&self) -> Backend {
        match self.backend {
            BackendChoice::Tract => Backend::Tract,
            BackendChoice::Ort => Backend::Ort,
            BackendChoice::Auto => {
                if runtime::ort_environment(self.ort_library.as_deref()).is_ok() {
                    Backend::Ort
                } else {
                    Backend::Tract
                }
            }
        }
    }
}

enum Engine {
    Tract(std::sync::Arc<TypedRunnableModel>),
    Ort(Mutex<ort::session::Session>),
}

/// A network ready to run on the CPU.
pub struct Network {
    /// Which architecture.
    pub architecture: Architecture,
    /// The ONNX graph (for `export-onnx`).
    pub proto: tract_onnx::pb::ModelProto,
    /// Number of classes.
    pub classes: usize,
    /// Input height and width.
    pub input_size: (usize, usize),
    /// Input layout and preprocessing.
    pub input: InputSpec,
    /// The backend that runs it.
    pub backend: Backend,
    engine: Engine,
}

impl std::fmt::Debug for Network {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Network")
            .field("architecture", &self.architecture)
            .field("classes", &self.classes)
            .field("input", &self.input)
            .field("backend", &self.backend)
            .finish()
    }
}

/// The graph as tract runs it: linear align-corners `Resize`s rewritten (`rewrite`) into a matrix
/// product and row gathers, which needs the shapes tract infers for the original graph.
fn tract_graph(proto: &tract_onnx::pb::ModelProto) -> TractResult<std::borrow::Cow<'_, tract_onnx::pb::ModelProto>> {
    if !rewrite::has_rewritable_resizes(proto) {
        return Ok(std::borrow::Cow::Borrowed(proto));
    }
    let typed = tract_onnx::onnx().model_for_proto_model(proto)?.into_typed()?;
    let shape_of = |name: &str| {
        let fact = typed.outlet_fact(typed.find_outlet_label(name)?).ok()?;
        fact.shape.as_concrete().map(<[usize]>::to_vec)
    };
    Ok(std::borrow::Cow::Owned(rewrite::resizes_as_matmuls(proto, shape_of).0))
}

/// Lets tract's matrix products use `threads` threads (the first call wins).
pub fn use_threads(threads: usize) {
    if threads > 1 {
        tract_linalg::multithread::set_default_executor(tract_linalg::multithread::Executor::multithread(threads));
    }
}

/// The graph's input and output shapes: `(channels, height, width, classes)`, all fixed; an
/// error says what rgbt-label needs when the graph does not fit.
pub fn graph_shapes(proto: &tract_onnx::pb::ModelProto) -> Result<(usize, usize, usize, usize), String> {
    use tract_onnx::pb::tensor_shape_proto::dimension::Value;
    let graph = proto.graph.as_ref().ok_or("the file holds no graph")?;
    let initialised: std::collections::HashSet<&str> = graph.initializer.iter().map(|t| t.name.as_str()).collect();
    let inputs: Vec<&tract_onnx::pb::ValueInfoProto> =
        graph.input.iter().filter(|i| !initialised.contains(i.name.as_str())).collect();
    let dims = |v: &tract_onnx::pb::ValueInfoProto| -> Result<Vec<usize>, String> {
        let Some(tract_onnx::pb::type_proto::Value::TensorType(t)) = v.r#type.as_ref().and_then(|t| t.value.as_ref())
        else {
            return Err(format!("{} is not a tensor", v.name));
        };
        let shape = t.shape.as_ref().ok_or_else(|| format!("{} has no shape", v.name))?;
        shape
            .dim
            .iter()
            .map(|d| match d.value {
                Some(Value::DimValue(n)) if n > 0 => usize::try_from(n).map_err(|_| format!("{} is too large", v.name)),
                _ => Err(format!("{} has a dynamic shape; export it with a fixed 1 x C x H x W size", v.name)),
            })
            .collect()
    };
    let [input] = inputs.as_slice() else {
        return Err(format!("the graph has {} inputs; one 1 x C x H x W image input is needed", inputs.len()));
    };
    let [output] = graph.output.as_slice() else {
        return Err(format!(
            "the graph has {} outputs; one 1 x classes x H x W logits output is needed",
            graph.output.len()
        ));
    };
    let produced = graph.node.iter().flat_map(|n| n.output.iter()).any(|o| *o == output.name)
        || graph.input.iter().any(|i| i.name == output.name)
        || initialised.contains(output.name.as_str());
    if !produced {
        return Err(format!("the graph's output {:?} is produced by no node", output.name));
    }
    let (i, o) = (dims(input)?, dims(output)?);
    match (i.as_slice(), o.as_slice()) {
        (&[1, c, h, w], &[1, k, oh, ow]) if (c == 3 || c == 4) && (2..=255).contains(&k) && (oh, ow) == (h, w) => {
            // The input tensor is allocated at this size: a few bytes of graph can declare 120 GB.
            let limit = crate::base::raster::max_pixels();
            if (h as u64).saturating_mul(w as u64) > limit {
                return Err(format!(
                    "input {h} x {w} is more than the {limit} pixels rgbt-label runs (RGBT_LABEL_MAX_PIXELS)"
                ));
            }
            Ok((c, h, w, k))
        }
        _ => Err(format!(
            "input {i:?} and output {o:?}: rgbt-label runs graphs with input 1 x 3|4 x H x W and output 1 x classes x H x W"
        )),
    }
}

impl Architecture {
    /// The input layout of an architecture rgbt-label builds from a checkpoint (`None` for ONNX,
    /// whose graph says it).
    pub fn input_spec(self) -> Option<InputSpec> {
        let pstnet_size = (pstnet::HEIGHT, pstnet::WIDTH);
        Some(match self {
            Architecture::Mfnet => {
                InputSpec { channels: 4, size: (mfnet::HEIGHT, mfnet::WIDTH), inpaint_thermal: false }
            }
            Architecture::PstnetRgb => InputSpec { channels: 3, size: pstnet_size, inpaint_thermal: false },
            Architecture::Pstnet => InputSpec { channels: 4, size: pstnet_size, inpaint_thermal: true },
            Architecture::Onnx => return None,
        })
    }
}

/// Builds an architecture's graph from a (prefix-stripped) state dict, with its input layout.
fn build_from_checkpoint(
    architecture: Architecture,
    dict: &checkpoint::StateDict,
) -> Result<(tract_onnx::pb::ModelProto, InputSpec), String> {
    let graph = match architecture {
        Architecture::Mfnet => mfnet::build(dict)?.0,
        Architecture::PstnetRgb => pstnet::build_rgb(dict)?.0,
        Architecture::Pstnet => pstnet::build_fusion(dict)?.0,
        Architecture::Onnx => return Err("this is a checkpoint, not an ONNX graph: choose its architecture".into()),
    };
    let input = architecture.input_spec().ok_or("this is a checkpoint, not an ONNX graph: choose its architecture")?;
    Ok((graph, input))
}

impl InputSpec {
    /// A frame's input planes as the network sees them before the scaling to [0, 1]: R, G, B (and
    /// T), 8-bit, resized with Pillow's bilinear filter, thermal holes filled with OpenCV's
    /// Navier-Stokes inpainting (radius 10) where the architecture's reference does it. Training
    /// caches exactly these planes, so training and pre-labelling see the same pixels.
    pub fn planes_of(&self, frame: &FrameData) -> Result<Vec<Vec<u8>>, NetworkError> {
        let rgb = frame.rgb.as_ref().ok_or(NetworkError::MissingInput("RGB"))?;
        let (h, w) = self.size;
        let (fw, fh) = (frame.width as usize, frame.height as usize);
        let mut planes: Vec<Vec<u8>> = (0..3).map(|c| rgb.pixels().iter().map(|p| p[c]).collect()).collect();
        if self.channels == 4 {
            let thermal = frame.thermal.as_ref().ok_or(NetworkError::MissingInput("8-bit thermal"))?;
            planes.push(thermal.pixels().to_vec());
        }
        planes
            .into_iter()
            .enumerate()
            .map(|(c, p)| {
                let p = preprocess::resize_bilinear_u8(&p, fw, fh, w, h);
                if c == 3 && self.inpaint_thermal {
                    let plane =
                        Plane::from_pixels(w as u32, h as u32, p).ok_or(NetworkError::MissingInput("thermal"))?;
                    Ok(crate::render::inpaint::inpaint_ns(&plane, 10).into_pixels())
                } else {
                    Ok(p)
                }
            })
            .collect()
    }
}

/// Reads an ONNX file (bounded by `MAX_MODEL_FILE`); the error says why, the caller names the file.
pub fn read_onnx(path: &Path) -> Result<tract_onnx::pb::ModelProto, String> {
    let bytes = crate::base::files::read_bounded(path, crate::base::files::MAX_MODEL_FILE)
        .map_err(|e| format!("cannot read: {e}"))?;
    prost::Message::decode(bytes.as_slice()).map_err(|e| format!("not an ONNX model: {e}"))
}

/// The ONNX graph of a checkpoint (built for its architecture) or of an ONNX file, and the input
/// it takes.
pub fn build_graph(
    architecture: Architecture,
    weights: &Path,
) -> Result<(tract_onnx::pb::ModelProto, InputSpec), NetworkError> {
    let path = weights.display().to_string();
    let arch_error = |reason: String| NetworkError::Architecture { path: path.clone(), reason };
    if architecture == Architecture::Onnx {
        let proto = read_onnx(weights).map_err(arch_error)?;
        let (channels, h, w, _) = graph_shapes(&proto).map_err(arch_error)?;
        Ok((proto, InputSpec { channels, size: (h, w), inpaint_thermal: channels == 4 }))
    } else {
        let dict = checkpoint::normalise_keys(checkpoint::read(weights)?);
        build_from_checkpoint(architecture, &dict).map_err(arch_error)
    }
}

impl Network {
    /// Reads a checkpoint (or, for [`Architecture::Onnx`], an ONNX file) and builds the network.
    pub fn load(architecture: Architecture, weights: &Path, options: &LoadOptions) -> Result<Self, NetworkError> {
        let (proto, input) = build_graph(architecture, weights)?;
        // Backend errors (a graph tract or ONNX Runtime cannot take) name the file they came from.
        Self::from_proto(architecture, proto, input, options).map_err(|e| match e {
            NetworkError::Backend(message) => NetworkError::Backend(format!("{}: {message}", weights.display())),
            other => other,
        })
    }

    /// Prepares a graph on the chosen backend.
    pub fn from_proto(
        architecture: Architecture,
        proto: tract_onnx::pb::ModelProto,
        input: InputSpec,
        options: &LoadOptions,
    ) -> Result<Self, NetworkError> {
        let (_, _, _, classes) = graph_shapes(&proto).map_err(NetworkError::Backend)?;
        let threads = options.thread_count();
        let backend = options.resolve_backend();
        let engine = match backend {
            Backend::Tract => {
                use_threads(threads);
                let failed = |e: TractError| NetworkError::Backend(format!("{e:#}"));
                // tract's loader can panic on a hostile graph (an index of a name it never saw);
                // what it built is dropped, so the panic is only an error here.
                let build = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    tract_onnx::onnx()
                        .model_for_proto_model(&*tract_graph(&proto).map_err(failed)?)
                        .map_err(failed)?
                        .into_optimized()
                        .map_err(failed)?
                        .into_runnable()
                        .map_err(failed)
                }));
                let plan = build.unwrap_or_else(|panic| {
                    let what = panic
                        .downcast_ref::<&str>()
                        .map(|s| s.to_string())
                        .or_else(|| panic.downcast_ref::<String>().cloned());
                    Err(NetworkError::Backend(format!("tract cannot load this graph ({})", what.unwrap_or_default())))
                })?;
                Engine::Tract(plan)
            }
            Backend::Ort => {
                let env = runtime::ort_environment(options.ort_library.as_deref()).map_err(NetworkError::Runtime)?;
                let bytes = prost::Message::encode_to_vec(&proto);
                let session = runtime::ort_session(env, &bytes, threads).map_err(NetworkError::Backend)?;
                Engine::Ort(Mutex::new(session))
            }
        };
        Ok(Self { architecture, proto, classes, input_size: input.size, input, backend, engine })
    }

    /// Runs the network on an input of `channels x H x W` floats; returns `classes x H x W` logits.
    pub fn run(&self, input: Vec<f32>) -> Result<Vec<f32>, NetworkError> {
        self.run_with(&input, <[f32]>::to_vec)
    }

    /// Runs the network on `channels x H x W` floats and hands the `classes x H x W` logits to `f`
    /// where the backend left them (no copy).
    pub fn run_with<R>(&self, input: &[f32], f: impl FnOnce(&[f32]) -> R) -> Result<R, NetworkError> {
        let (h, w) = self.input_size;
        let channels = self.input.channels;
        if input.len() != channels * h * w {
            return Err(NetworkError::Backend(format!(
                "input has {} values, the network takes {channels} x {h} x {w}",
                input.len()
            )));
        }
        // A graph may declare one output shape and produce another; reading the logits as the
        // declared shape would then silently predict background.
        let expected = self.classes * h * w;
        let classes = self.classes;
        let checked = move |logits: &[f32]| {
            if logits.len() == expected {
                Ok(f(logits))
            } else {
                Err(NetworkError::Backend(format!(
                    "the graph produced {} values, but declares {classes} x {h} x {w} = {expected} logits",
                    logits.len()
                )))
            }
        };
        match &self.engine {
            Engine::Tract(plan) => {
                let failed = |e: TractError| NetworkError::Backend(format!("{e:#}"));
                let tensor = Tensor::from_shape(&[1, channels, h, w], input).map_err(failed)?;
                let out = plan.run(tvec!(tensor.into())).map_err(failed)?;
                let view = out[0].to_plain_array_view::<f32>().map_err(failed)?;
                match view.as_slice() {
                    Some(logits) => checked(logits),
                    None => checked(&view.iter().copied().collect::<Vec<f32>>()),
                }
            }
            Engine::Ort(session) => {
                let mut session = session.lock().map_err(|_| NetworkError::Backend("a run panicked".into()))?;
                runtime::ort_run_with(&mut session, [1, channels, h, w], input, checked)
                    .map_err(NetworkError::Backend)?
            }
        }
    }

    /// The network input of a frame: [`InputSpec::planes_of`] scaled to [0, 1].
    pub fn input_of(&self, frame: &FrameData) -> Result<Vec<f32>, NetworkError> {
        let planes = self.input.planes_of(frame)?;
        Ok(planes.iter().flat_map(|p| p.iter().map(|&v| f32::from(v) / 255.0)).collect())
    }

    /// Predicts a frame: logits at the network size, upsampled bilinearly to the frame, then
    /// argmax, top softmax probability and margin.
    pub fn predict(&self, frame: &FrameData) -> Result<Prediction, NetworkError> {
        let frame_size = (frame.height as usize, frame.width as usize);
        self.run_with(&self.input_of(frame)?, |logits| {
            logits_to_prediction(logits, self.classes, self.input_size, frame_size)
        })
    }
}

impl FramePredictor for Network {
    fn predict(&self, frame: &FrameData, _cancel: &Cancel) -> Result<Prediction, String> {
        Network::predict(self, frame).map_err(|e| e.to_string())
    }
}

/// Source taps of bilinear resampling from `s` to `n` samples (half-pixel centres,
/// `align_corners=False`, no antialiasing): `(first, second, weight of second)` per output sample.
fn bilinear_taps(s: usize, n: usize) -> Vec<(usize, usize, f32)> {
    (0..n)
        .map(|d| {
            let x = ((d as f32 + 0.5) * s as f32 / n as f32 - 0.5).max(0.0);
            let x0 = (x.floor() as usize).min(s - 1);
            let x1 = (x0 + 1).min(s - 1);
            (x0, x1, x - x0 as f32)
        })
        .collect()
}

/// Bilinear resize of one float plane (half-pixel centres, `align_corners=False`, no antialiasing),
/// as used to bring logits from the network size to the frame size.
pub fn resize_bilinear(src: &[f32], sw: usize, sh: usize, dw: usize, dh: usize) -> Vec<f32> {
    let xs = bilinear_taps(sw, dw);
    let mut out = Vec::with_capacity(dw * dh);
    for (y0, y1, fy) in bilinear_taps(sh, dh) {
        for &(x0, x1, fx) in &xs {
            out.push(bilinear(src, sw, (y0, y1, fy), (x0, x1, fx)));
        }
    }
    out
}

#[inline]
fn bilinear(src: &[f32], sw: usize, (y0, y1, fy): (usize, usize, f32), (x0, x1, fx): (usize, usize, f32)) -> f32 {
    let top = src[y0 * sw + x0] * (1.0 - fx) + src[y0 * sw + x1] * fx;
    let bottom = src[y1 * sw + x0] * (1.0 - fx) + src[y1 * sw + x1] * fx;
    top * (1.0 - fy) + bottom * fy
}

/// Logits `classes x H x W` (network size) to a prediction at `frame` size: each class plane is
/// upsampled bilinearly, then per pixel the softmax gives the argmax, its probability and the margin
/// to the second, and the frame's mean margin and entropy. Rows run in parallel; the values equal
/// upsampling each plane first.
pub fn logits_to_prediction(logits: &[f32], classes: usize, net: (usize, usize), frame: (usize, usize)) -> Prediction {
    use rayon::prelude::*;
    let (nh, nw) = net;
    let (fh, fw) = frame;
    let n = fh * fw;
    let (mut labels, mut confidence, mut margin) = (vec![0u8; n], vec![0u8; n], vec![0u8; n]);
    let mut sum = UncertaintySum::default();
    if n > 0 && nh * nw > 0 && logits.len() >= classes * nh * nw {
        let (xs, ys) = (bilinear_taps(nw, fw), bilinear_taps(nh, fh));
        let planes: Vec<&[f32]> = (0..classes).map(|c| &logits[c * nh * nw..(c + 1) * nh * nw]).collect();
        sum = labels
            .par_chunks_mut(fw)
            .zip(confidence.par_chunks_mut(fw))
            .zip(margin.par_chunks_mut(fw))
            .zip(ys.par_iter())
            .map(|(((labels, confidence), margin), &ty)| {
                let mut row = UncertaintySum::default();
                let mut e = vec![0f32; classes];
                for (x, &tx) in xs.iter().enumerate() {
                    for (v, plane) in e.iter_mut().zip(&planes) {
                        *v = bilinear(plane, nw, ty, tx);
                    }
                    let max = e.iter().copied().fold(f32::MIN, f32::max);
                    let mut sum = 0.0;
                    for v in e.iter_mut() {
                        *v = (*v - max).exp();
                        sum += *v;
                    }
                    e.iter_mut().for_each(|v| *v /= sum);
                    let (k, p1, gap) = crate::predict::forest::Forest::decide(&e);
                    labels[x] = k;
                    confidence[x] = (p1 * 255.0).round() as u8;
                    margin[x] = (gap * 255.0).round() as u8;
                    row.add(&e, gap, 1.0);
                }
                row
            })
            .reduce(UncertaintySum::default, UncertaintySum::merge);
    }
    let plane = |v| Plane::from_pixels(fw as u32, fh as u32, v).unwrap_or_else(|| Plane::filled(1, 1, 0));
    Prediction {
        labels: plane(labels),
        confidence: plane(confidence),
        margin: plane(margin),
        uncertainty: sum.finish(classes),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prediction_equals_upsampling_each_plane_first() {
        // Two classes on a 3x4 grid, upsampled to 7x9: the fused row loop must give the same argmax
        // and confidence as resizing the planes and taking the softmax per pixel.
        let (nh, nw, fh, fw) = (3, 4, 7, 9);
        let logits: Vec<f32> = (0..2 * nh * nw).map(|i| ((i * 37 % 11) as f32 - 5.0) * 0.7).collect();
        let p = logits_to_prediction(&logits, 2, (nh, nw), (fh, fw));
        let a = resize_bilinear(&logits[..nh * nw], nw, nh, fw, fh);
        let b = resize_bilinear(&logits[nh * nw..], nw, nh, fw, fh);
        for i in 0..fh * fw {
            let (pa, pb) = (1.0 / (1.0 + (b[i] - a[i]).exp()), 1.0 / (1.0 + (a[i] - b[i]).exp()));
            let (k, top) = if pb > pa { (1, pb) } else { (0, pa) };
            assert_eq!(p.labels.pixels()[i], k, "pixel {i}");
            assert!((i32::from(p.confidence.pixels()[i]) - (top * 255.0).round() as i32).abs() <= 1, "pixel {i}");
        }
        assert_eq!(p.labels.size(), (9, 7));
    }

    /// A graph that passes its 3-channel input through and declares `output` as its output shape.
    fn identity_graph(input: &[i64], output: &[i64]) -> tract_onnx::pb::ModelProto {
        let mut g = graph::GraphBuilder::default();
        g.node("Identity", &["input"], Vec::new());
        g.rename_last_output("logits");
        g.finish(("input", input), ("logits", output), "test")
    }

    #[test]
    fn a_graph_declaring_a_huge_input_is_refused_before_allocating_it() {
        let bomb = identity_graph(&[1, 3, 100_000, 100_000], &[1, 5, 100_000, 100_000]);
        let err = graph_shapes(&bomb).unwrap_err();
        assert!(err.contains("100000 x 100000") && err.contains("RGBT_LABEL_MAX_PIXELS"), "{err}");
        // 2^31 x 2^31 used to overflow a capacity computation and panic.
        let overflow = identity_graph(&[1, 3, 1 << 31, 1 << 31], &[1, 5, 1 << 31, 1 << 31]);
        assert!(graph_shapes(&overflow).is_err());
    }

    #[test]
    fn a_graph_whose_output_no_node_produces_is_refused_before_tract_sees_it() {
        // tract's loader panicked ("no entry found for key") on such a graph.
        let mut proto = identity_graph(&[1, 3, 4, 4], &[1, 5, 4, 4]);
        proto.graph.as_mut().unwrap().output[0].name = "\0ogits".into();
        assert!(graph_shapes(&proto).unwrap_err().contains("produced by no node"));
        let input = InputSpec { channels: 3, size: (4, 4), inpaint_thermal: false };
        let options = LoadOptions { backend: BackendChoice::Tract, threads: 1, ort_library: None };
        assert!(Network::from_proto(Architecture::Onnx, proto, input, &options).is_err());
    }

    #[test]
    fn a_graph_producing_fewer_channels_than_it_declares_is_an_error_not_background() {
        // Declares 5 classes, produces its 3 input channels.
        let proto = identity_graph(&[1, 3, 4, 4], &[1, 5, 4, 4]);
        let input = InputSpec { channels: 3, size: (4, 4), inpaint_thermal: false };
        let options = LoadOptions { backend: BackendChoice::Tract, threads: 1, ort_library: None };
        let net = Network::from_proto(Architecture::Onnx, proto, input, &options).unwrap();
        let err = net.run(vec![0.5; 3 * 4 * 4]).unwrap_err().to_string();
        assert!(err.contains("produced 48 values") && err.contains("5 x 4 x 4"), "{err}");
    }
}
