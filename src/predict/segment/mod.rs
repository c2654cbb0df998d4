//! Promptable segmentation with Segment-Anything-family ONNX models the user supplies (SAM,
//! MobileSAM, and other exports with the same two graphs): an image encoder run once per image
//! ([`SamModel::embed`], in the background in the GUI, cached in [`cache`]) and a prompt decoder
//! run per click ([`SamModel::segment`]). Prompts are positive and negative points, a box and the
//! previous mask; the image is RGB, the thermal image rendered as the user sees it ([`source`]), or
//! both, whose two answers are fused ([`transform::fuse`]).
//!
//! Supported exports ([`flavour`]): encoders with a `1 x 3 x S x S` preprocessed input or an
//! `H x W x 3` input with in-graph preprocessing (samexporter's `--use-preprocess`), and the
//! standard decoder (`image_embeddings`, `point_coords`, `point_labels`, `mask_input`,
//! `has_mask_input`, `orig_im_size` -> `masks`, `iou_predictions`, `low_res_masks`) with one mask
//! (`return_single_mask`) or four.

pub mod cache;
pub mod engine;
pub mod flavour;
pub mod source;
pub mod transform;

use std::path::{Path, PathBuf};

use crate::base::raster::Rgb8;
use crate::predict::network::LoadOptions;
use crate::predict::network::runtime::Backend;
use engine::Engine;
use flavour::{DecoderFlavour, EncoderFlavour, Signature};

/// Why a model pair could not be loaded or run.
#[derive(Debug, thiserror::Error)]
pub enum SegmentError {
    /// A file could not be read or is not an ONNX model.
    #[error("{path}: {reason}")]
    Read {
        /// The file.
        path: String,
        /// What went wrong.
        reason: String,
    },
    /// A graph is not one of the supported flavours, or the pair does not fit together.
    #[error("{path}: {reason}")]
    Unsupported {
        /// The file whose graph does not fit.
        path: String,
        /// The mismatch.
        reason: String,
    },
    /// Only one of the two graphs was named.
    #[error("{0}")]
    Incomplete(String),
    /// The backend failed to load or run a graph.
    #[error("{path}: {reason}")]
    Backend {
        /// The graph's file.
        path: String,
        /// The backend's message.
        reason: String,
    },
    /// The prompt cannot be used (no points, a point outside the frame, a bad box).
    #[error("prompt: {0}")]
    Prompt(String),
    /// The image cannot be used (empty, too large, not the embedding's size).
    #[error("image: {0}")]
    Image(String),
}

/// The image an embedding is computed from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SegmentOn {
    /// The RGB image.
    #[default]
    Rgb,
    /// The thermal image as displayed (palette and stretch).
    Thermal,
    /// Both: two embeddings, the two answers fused.
    Both,
}

impl SegmentOn {
    /// Every choice, in menu order.
    pub const ALL: [SegmentOn; 3] = [SegmentOn::Rgb, SegmentOn::Thermal, SegmentOn::Both];

    /// Name for menus and the CLI.
    pub fn label(self) -> &'static str {
        match self {
            SegmentOn::Rgb => "RGB",
            SegmentOn::Thermal => "thermal",
            SegmentOn::Both => "RGB + thermal",
        }
    }
}

/// One image's embedding and the sizes needed to map prompts and masks.
#[derive(Clone, Debug, PartialEq)]
pub struct Embedding {
    /// `C x h x w` values.
    pub values: Vec<f32>,
    /// Frame height and width.
    pub frame: (usize, usize),
    /// The resized image's height and width (longest side = the encoder's size).
    pub resized: (usize, usize),
}

impl Embedding {
    /// Bytes held (for the cache's bound).
    pub fn bytes(&self) -> usize {
        self.values.len() * 4
    }
}

/// A prompt in frame pixels.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Prompt {
    /// Clicks: (x, y, positive).
    pub points: Vec<(f32, f32, bool)>,
    /// A box: x0, y0, x1, y1.
    pub rect: Option<[f32; 4]>,
    /// The previous answer's low-resolution logits (refinement), `mask_input`-sized.
    pub previous: Option<Vec<f32>>,
}

impl Prompt {
    /// Checks the prompt against the frame: something to segment, coordinates inside.
    pub fn check(&self, frame: (usize, usize)) -> Result<(), SegmentError> {
        let (h, w) = (frame.0 as f32, frame.1 as f32);
        if self.points.is_empty() && self.rect.is_none() {
            return Err(SegmentError::Prompt("give at least one point or a box".into()));
        }
        for &(x, y, _) in &self.points {
            if !(x.is_finite() && y.is_finite() && (0.0..=w).contains(&x) && (0.0..=h).contains(&y)) {
                return Err(SegmentError::Prompt(format!("point ({x}, {y}) is outside the {w} x {h} frame")));
            }
        }
        if let Some([x0, y0, x1, y1]) = self.rect {
            let inside =
                |x: f32, y: f32| x.is_finite() && y.is_finite() && (0.0..=w).contains(&x) && (0.0..=h).contains(&y);
            if !inside(x0, y0) || !inside(x1, y1) || x1 <= x0 || y1 <= y0 {
                return Err(SegmentError::Prompt(format!(
                    "box ({x0}, {y0}, {x1}, {y1}) must lie in the {w} x {h} frame with x0 < x1 and y0 < y1"
                )));
            }
        }
        Ok(())
    }
}

/// The answer to a prompt.
#[derive(Clone, Debug, PartialEq)]
pub struct Segmentation {
    /// Logits at frame resolution, row-major `h x w`; the mask is `logits > 0`.
    pub logits: Vec<f32>,
    /// Frame height and width.
    pub frame: (usize, usize),
    /// The model's predicted IoU of the chosen mask (for both: the fused score).
    pub score: f32,
    /// The chosen mask's low-resolution logits (the next refinement's `mask_input`).
    pub low_res: Vec<f32>,
    /// Which decoder output was chosen (0 = single-mask token; 1..3 multimask), per image used.
    pub chosen: Vec<usize>,
}

impl Segmentation {
    /// The mask: logits above 0 (SAM's `mask_threshold`).
    pub fn mask(&self) -> Vec<bool> {
        self.logits.iter().map(|&v| v > 0.0).collect()
    }

    /// Pixels in the mask.
    pub fn area(&self) -> usize {
        self.logits.iter().filter(|&&v| v > 0.0).count()
    }
}

/// An encoder and decoder pair, loaded and checked.
pub struct SamModel {
    encoder: Engine,
    decoder: Engine,
    encoder_input: String,
    /// The encoder's flavour.
    pub encoder_flavour: EncoderFlavour,
    /// The decoder's shapes and mask count.
    pub decoder_flavour: DecoderFlavour,
    /// The files, for messages.
    pub paths: (PathBuf, PathBuf),
}

impl std::fmt::Debug for SamModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SamModel")
            .field("encoder", &self.encoder_flavour)
            .field("decoder", &self.decoder_flavour)
            .field("paths", &self.paths)
            .finish()
    }
}

fn read_proto(path: &Path) -> Result<tract_onnx::pb::ModelProto, SegmentError> {
    let fail = |reason: String| SegmentError::Read { path: path.display().to_string(), reason };
    let proto = crate::predict::network::read_onnx(path).map_err(fail)?;
    let graph = proto.graph.as_ref().ok_or_else(|| fail("the file holds no graph".into()))?;
    // Weights kept in a separate file (ViT-H exports): the graph alone cannot run.
    if graph.initializer.iter().any(|t| t.data_location == Some(1)) {
        return Err(fail(
            "its weights are in a separate external-data file; export it as one .onnx file (ViT-B and smaller fit)"
                .into(),
        ));
    }
    Ok(proto)
}

impl SamModel {
    /// Loads and checks an encoder + decoder pair.
    pub fn load(encoder: &Path, decoder: &Path, options: &LoadOptions) -> Result<Self, SegmentError> {
        let (enc_name, dec_name) = (encoder.display().to_string(), decoder.display().to_string());
        let dec_proto = read_proto(decoder)?;
        let dec_sig =
            Signature::of(&dec_proto).map_err(|reason| SegmentError::Unsupported { path: dec_name.clone(), reason })?;
        let decoder_flavour = match flavour::decoder_flavour(&dec_sig) {
            Ok(d) => d,
            Err(reason) => {
                // Swapped files are a common slip: say so.
                let reason = if dec_sig.inputs.len() == 1 && dec_sig.outputs.len() == 1 {
                    format!("this looks like an image encoder, not a decoder ({})", dec_sig.describe())
                } else {
                    reason
                };
                return Err(SegmentError::Unsupported { path: dec_name, reason });
            }
        };
        let enc_proto = read_proto(encoder)?;
        let enc_sig =
            Signature::of(&enc_proto).map_err(|reason| SegmentError::Unsupported { path: enc_name.clone(), reason })?;
        let ports = flavour::encoder_ports(&enc_sig, &decoder_flavour).map_err(|reason| SegmentError::Unsupported {
            path: enc_name.clone(),
            reason: format!("{reason} (decoder {dec_name})"),
        })?;
        let backend_error = |path: &str| {
            let path = path.to_string();
            move |reason: String| SegmentError::Backend { path: path.clone(), reason }
        };
        let encoder_engine = Engine::new(enc_proto, vec![ports.input.clone()], vec![ports.output.clone()], options)
            .map_err(backend_error(&enc_name))?;
        let dec_inputs: Vec<String> = dec_sig.inputs.iter().map(|p| p.name.clone()).collect();
        let dec_outputs = flavour::DECODER_OUTPUTS.iter().map(|s| s.to_string()).collect();
        let decoder_engine =
            Engine::new(dec_proto, dec_inputs, dec_outputs, options).map_err(backend_error(&dec_name))?;
        Ok(Self {
            encoder: encoder_engine,
            decoder: decoder_engine,
            encoder_input: ports.input,
            encoder_flavour: ports.flavour,
            decoder_flavour,
            paths: (encoder.to_path_buf(), decoder.to_path_buf()),
        })
    }

    /// The backend running the graphs.
    pub fn backend(&self) -> Backend {
        self.decoder.backend
    }

    /// One line for status bars and the CLI.
    pub fn describe(&self) -> String {
        let (c, h, w) = self.decoder_flavour.embedding;
        format!(
            "{}; decoder {} mask(s) per run, embeddings {c} x {h} x {w}; {}",
            self.encoder_flavour.describe(),
            self.decoder_flavour.masks,
            self.backend().name()
        )
    }

    /// Runs the encoder on an image (SAM's preprocessing first).
    pub fn embed(&self, image: &Rgb8) -> Result<Embedding, SegmentError> {
        let (w, h) = image.size();
        if w == 0 || h == 0 {
            return Err(SegmentError::Image("the image is empty".into()));
        }
        let side = self.encoder_flavour.size();
        let (resized_pixels, resized) = transform::resize_image(image, side);
        let (input, shape) = match self.encoder_flavour {
            EncoderFlavour::Padded { size } => {
                (transform::padded_input(&resized_pixels, resized, size), vec![1, 3, size, size])
            }
            EncoderFlavour::InGraph { .. } => (transform::hwc_input(&resized_pixels), vec![resized.0, resized.1, 3]),
        };
        let path = self.paths.0.display().to_string();
        let mut out = self
            .encoder
            .run(&[(self.encoder_input.as_str(), shape, &input)])
            .map_err(|reason| SegmentError::Backend { path: path.clone(), reason })?;
        let (shape, values) =
            out.pop().ok_or_else(|| SegmentError::Backend { path: path.clone(), reason: "no output".into() })?;
        let (c, eh, ew) = self.decoder_flavour.embedding;
        if shape != [1, c, eh, ew] {
            return Err(SegmentError::Unsupported {
                path,
                reason: format!("the encoder produced {shape:?}; the decoder takes [1, {c}, {eh}, {ew}]"),
            });
        }
        Ok(Embedding { values, frame: (h as usize, w as usize), resized })
    }

    /// Runs the decoder on one embedding: the chosen mask's low-resolution logits, its score and
    /// which output it was.
    fn decode(&self, embedding: &Embedding, prompt: &Prompt) -> Result<(Vec<f32>, f32, usize), SegmentError> {
        let d = self.decoder_flavour;
        let path = self.paths.1.display().to_string();
        let (c, eh, ew) = d.embedding;
        if embedding.values.len() != c * eh * ew {
            return Err(SegmentError::Image(format!(
                "the embedding has {} values; this decoder takes {c} x {eh} x {ew}",
                embedding.values.len()
            )));
        }
        let mut coords = Vec::new();
        let mut labels = Vec::new();
        for &(x, y, positive) in &prompt.points {
            coords.extend(transform::scale_point((x, y), embedding.frame, embedding.resized));
            labels.push(if positive { 1.0 } else { 0.0 });
        }
        match prompt.rect {
            Some([x0, y0, x1, y1]) => {
                coords.extend(transform::scale_point((x0, y0), embedding.frame, embedding.resized));
                coords.extend(transform::scale_point((x1, y1), embedding.frame, embedding.resized));
                labels.extend([2.0, 3.0]);
            }
            // SAM pads a prompt without a box with one non-point.
            None => {
                coords.extend([0.0, 0.0]);
                labels.push(-1.0);
            }
        }
        let n = labels.len();
        let mask_len = d.mask_input.0 * d.mask_input.1;
        let zeros;
        let (mask_input, has_mask) = match &prompt.previous {
            Some(m) if m.len() == mask_len => (m.as_slice(), 1.0f32),
            Some(m) => {
                return Err(SegmentError::Prompt(format!(
                    "the previous mask has {} values; the decoder takes {} x {}",
                    m.len(),
                    d.mask_input.0,
                    d.mask_input.1
                )));
            }
            None => {
                zeros = vec![0f32; mask_len];
                (zeros.as_slice(), 0.0)
            }
        };
        let has = [has_mask];
        let size = [embedding.frame.0 as f32, embedding.frame.1 as f32];
        let feeds = [
            ("image_embeddings", vec![1, c, eh, ew], embedding.values.as_slice()),
            ("point_coords", vec![1, n, 2], coords.as_slice()),
            ("point_labels", vec![1, n], labels.as_slice()),
            ("mask_input", vec![1, 1, d.mask_input.0, d.mask_input.1], mask_input),
            ("has_mask_input", vec![1], &has[..]),
            ("orig_im_size", vec![2], &size[..]),
        ];
        let out = self.decoder.run(&feeds).map_err(|reason| SegmentError::Backend { path: path.clone(), reason })?;
        let [(score_shape, scores), (mask_shape, masks)] = out.as_slice() else {
            return Err(SegmentError::Backend { path, reason: "the decoder returned too few outputs".into() });
        };
        let k = scores.len();
        if k == 0 || score_shape.iter().product::<usize>() != k || masks.len() != k * mask_len {
            return Err(SegmentError::Backend {
                path,
                reason: format!(
                    "the decoder returned iou_predictions {score_shape:?} and low_res_masks {mask_shape:?}; \
                     expected {k} masks of {} x {}",
                    d.mask_input.0, d.mask_input.1
                ),
            });
        }
        let best = transform::choose_mask(scores, n);
        Ok((masks[best * mask_len..(best + 1) * mask_len].to_vec(), scores[best], best))
    }

    /// Answers a prompt from one embedding, or from two (RGB and thermal) fused.
    pub fn segment(&self, embeddings: &[&Embedding], prompt: &Prompt) -> Result<Segmentation, SegmentError> {
        let first = embeddings.first().ok_or_else(|| SegmentError::Image("no embedding".into()))?;
        if embeddings.iter().any(|e| e.frame != first.frame || e.resized != first.resized) {
            return Err(SegmentError::Image("the two embeddings are of differently sized images".into()));
        }
        prompt.check(first.frame)?;
        let answers: Vec<(Vec<f32>, f32, usize)> =
            embeddings.iter().map(|e| self.decode(e, prompt)).collect::<Result<_, _>>()?;
        let chosen = answers.iter().map(|a| a.2).collect();
        let (low_res, score) = match answers.as_slice() {
            [one] => (one.0.clone(), one.1),
            [a, b] => transform::fuse((&a.0, a.1), (&b.0, b.1)),
            _ => return Err(SegmentError::Image("one or two embeddings are fused".into())),
        };
        let logits = transform::upscale_logits(
            &low_res,
            self.decoder_flavour.mask_input,
            self.encoder_flavour.size(),
            first.resized,
            first.frame,
        );
        Ok(Segmentation { logits, frame: first.frame, score, low_res, chosen })
    }
}

/// Loads a pair, or says which of the two is missing.
pub fn load_pair(
    encoder: Option<&Path>,
    decoder: Option<&Path>,
    options: &LoadOptions,
) -> Result<SamModel, SegmentError> {
    match (encoder, decoder) {
        (Some(e), Some(d)) => SamModel::load(e, d, options),
        (None, Some(d)) => Err(SegmentError::Incomplete(format!(
            "{}: a decoder needs its image encoder too (the .onnx that makes image_embeddings)",
            d.display()
        ))),
        (Some(e), None) => Err(SegmentError::Incomplete(format!(
            "{}: an image encoder needs its prompt decoder too (the .onnx that takes image_embeddings and points)",
            e.display()
        ))),
        (None, None) => Err(SegmentError::Incomplete("no encoder or decoder given".into())),
    }
}
