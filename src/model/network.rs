//! Running a built network on frames: preprocessing, the tract backend, logits to prediction
//! (argmax, top softmax probability, margin), as a [`FramePredictor`] for `prelabel` and `infer`.

use std::path::Path;

use tract_onnx::prelude::*;

use super::checkpoint::{self, CheckpointError};
use crate::dataset::FrameData;
use crate::jobs::Cancel;
use crate::prelabel::{FramePredictor, Prediction};
use crate::raster::Plane;

/// The networks rgbt-label builds from published checkpoints.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Architecture {
    /// MFNet, 4-channel RGB + thermal input at 480x640, 9 classes.
    Mfnet,
}

impl Architecture {
    /// Name for the CLI and prediction sets.
    pub fn name(self) -> &'static str {
        match self {
            Architecture::Mfnet => "mfnet",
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
}

type Plan = TypedRunnableModel;

/// A network ready to run on the CPU with tract.
pub struct Network {
    /// Which architecture.
    pub architecture: Architecture,
    /// The ONNX graph (for `export-onnx`).
    pub proto: tract_onnx::pb::ModelProto,
    /// Number of classes.
    pub classes: usize,
    /// Input height and width.
    pub input_size: (usize, usize),
    plan: std::sync::Arc<Plan>,
}

impl std::fmt::Debug for Network {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Network")
            .field("architecture", &self.architecture)
            .field("classes", &self.classes)
            .field("input_size", &self.input_size)
            .finish()
    }
}

/// Lets tract's matrix products use `threads` threads (call once, early).
pub fn use_threads(threads: usize) {
    if threads > 1 {
        tract_linalg::multithread::set_default_executor(tract_linalg::multithread::Executor::multithread(threads));
    }
}

impl Network {
    /// Reads a checkpoint and builds the architecture from it.
    pub fn load(architecture: Architecture, weights: &Path) -> Result<Self, NetworkError> {
        let dict = checkpoint::normalise_keys(checkpoint::read(weights)?);
        let (proto, classes) = match architecture {
            Architecture::Mfnet => super::mfnet::build(&dict),
        }
        .map_err(|reason| NetworkError::Architecture { path: weights.display().to_string(), reason })?;
        let input_size = match architecture {
            Architecture::Mfnet => (super::mfnet::HEIGHT, super::mfnet::WIDTH),
        };
        Self::from_proto(architecture, proto, classes, input_size)
    }

    /// Optimises a graph for tract.
    pub fn from_proto(
        architecture: Architecture,
        proto: tract_onnx::pb::ModelProto,
        classes: usize,
        input_size: (usize, usize),
    ) -> Result<Self, NetworkError> {
        let backend = |e: TractError| NetworkError::Backend(format!("{e:#}"));
        let plan = tract_onnx::onnx()
            .model_for_proto_model(&proto)
            .map_err(backend)?
            .into_optimized()
            .map_err(backend)?
            .into_runnable()
            .map_err(backend)?;
        Ok(Self { architecture, proto, classes, input_size, plan })
    }

    /// Runs the network on an input of `channels x H x W` floats; returns `classes x H x W` logits.
    pub fn run(&self, input: Vec<f32>, channels: usize) -> Result<Vec<f32>, NetworkError> {
        let (h, w) = self.input_size;
        let backend = |e: TractError| NetworkError::Backend(format!("{e:#}"));
        let tensor = tract_ndarray::Array4::from_shape_vec((1, channels, h, w), input)
            .map_err(|e| NetworkError::Backend(e.to_string()))?;
        let out = self.plan.run(tvec!(Tensor::from(tensor).into())).map_err(backend)?;
        let view = out[0].to_plain_array_view::<f32>().map_err(backend)?;
        Ok(view.iter().copied().collect())
    }

    /// The network input of a frame: R, G, B, T in [0, 1], resized bilinearly to the input size.
    pub fn input_of(&self, frame: &FrameData) -> Result<Vec<f32>, NetworkError> {
        let rgb = frame.rgb.as_ref().ok_or(NetworkError::MissingInput("RGB"))?;
        let thermal = frame.thermal.as_ref().ok_or(NetworkError::MissingInput("8-bit thermal"))?;
        let (h, w) = self.input_size;
        let (fw, fh) = (frame.width as usize, frame.height as usize);
        let mut planes: Vec<Vec<f32>> =
            (0..3).map(|c| rgb.pixels().iter().map(|p| p[c] as f32 / 255.0).collect()).collect();
        planes.push(thermal.pixels().iter().map(|&v| v as f32 / 255.0).collect());
        let mut out = Vec::with_capacity(4 * h * w);
        for p in planes {
            if (fh, fw) == (h, w) {
                out.extend(p);
            } else {
                out.extend(resize_bilinear(&p, fw, fh, w, h));
            }
        }
        Ok(out)
    }

    /// Predicts a frame: logits at the network size, upsampled bilinearly to the frame, then
    /// argmax, top softmax probability and margin.
    pub fn predict(&self, frame: &FrameData) -> Result<Prediction, NetworkError> {
        let logits = self.run(self.input_of(frame)?, 4)?;
        Ok(logits_to_prediction(&logits, self.classes, self.input_size, (frame.height as usize, frame.width as usize)))
    }
}

impl FramePredictor for Network {
    fn predict(&self, frame: &FrameData, _cancel: &Cancel) -> Result<Prediction, String> {
        Network::predict(self, frame).map_err(|e| e.to_string())
    }
}

/// Bilinear resize of one plane (half-pixel centres, as PIL and `align_corners=False`).
pub fn resize_bilinear(src: &[f32], sw: usize, sh: usize, dw: usize, dh: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(dw * dh);
    let coord = |d: usize, s: usize, n: usize| -> (usize, usize, f32) {
        let x = ((d as f32 + 0.5) * s as f32 / n as f32 - 0.5).max(0.0);
        let x0 = (x.floor() as usize).min(s - 1);
        let x1 = (x0 + 1).min(s - 1);
        (x0, x1, x - x0 as f32)
    };
    let xs: Vec<(usize, usize, f32)> = (0..dw).map(|x| coord(x, sw, dw)).collect();
    for y in 0..dh {
        let (y0, y1, fy) = coord(y, sh, dh);
        for &(x0, x1, fx) in &xs {
            let top = src[y0 * sw + x0] * (1.0 - fx) + src[y0 * sw + x1] * fx;
            let bottom = src[y1 * sw + x0] * (1.0 - fx) + src[y1 * sw + x1] * fx;
            out.push(top * (1.0 - fy) + bottom * fy);
        }
    }
    out
}

/// Logits `classes x H x W` (network size) to a prediction at `frame` size.
pub fn logits_to_prediction(logits: &[f32], classes: usize, net: (usize, usize), frame: (usize, usize)) -> Prediction {
    let (nh, nw) = net;
    let (fh, fw) = frame;
    let planes: Vec<Vec<f32>> = (0..classes)
        .map(|c| {
            let p = &logits[c * nh * nw..(c + 1) * nh * nw];
            if (nh, nw) == (fh, fw) { p.to_vec() } else { resize_bilinear(p, nw, nh, fw, fh) }
        })
        .collect();
    let n = fh * fw;
    let (mut labels, mut confidence, mut margin) = (vec![0u8; n], vec![0u8; n], vec![0u8; n]);
    let mut e = vec![0f32; classes];
    for i in 0..n {
        let max = planes.iter().map(|p| p[i]).fold(f32::MIN, f32::max);
        let mut sum = 0.0;
        for (c, p) in planes.iter().enumerate() {
            e[c] = (p[i] - max).exp();
            sum += e[c];
        }
        e.iter_mut().for_each(|v| *v /= sum);
        let (k, p1, gap) = crate::learn::Forest::decide(&e);
        labels[i] = k;
        confidence[i] = (p1 * 255.0).round() as u8;
        margin[i] = (gap * 255.0).round() as u8;
    }
    let plane = |v| Plane::from_pixels(fw as u32, fh as u32, v).unwrap_or_else(|| Plane::filled(1, 1, 0));
    Prediction { labels: plane(labels), confidence: plane(confidence), margin: plane(margin) }
}
