//! What kind of Segment-Anything export a pair of ONNX graphs is, read from their input and output
//! names and shapes (no graph is run), with an error that names the file and the mismatch.

use tract_onnx::pb::{ModelProto, ValueInfoProto};

/// A graph input or output: its name and dimensions (`None` where the export left a dimension
/// symbolic or unset).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Port {
    /// The tensor's name in the graph.
    pub name: String,
    /// Dimensions, `None` for a symbolic one.
    pub dims: Vec<Option<usize>>,
    /// ONNX element type (1 = float32).
    pub elem_type: i32,
}

impl Port {
    fn describe(&self) -> String {
        let dims: Vec<String> = self.dims.iter().map(|d| d.map_or("?".to_string(), |d| d.to_string())).collect();
        format!("{} [{}]", self.name, dims.join(" x "))
    }
}

/// The inputs (initialisers excluded) and outputs of a graph.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Signature {
    /// Inputs the caller feeds.
    pub inputs: Vec<Port>,
    /// Outputs.
    pub outputs: Vec<Port>,
}

impl Signature {
    /// Reads the signature of a model.
    pub fn of(proto: &ModelProto) -> Result<Self, String> {
        let graph = proto.graph.as_ref().ok_or("the file holds no graph")?;
        let initialised: std::collections::HashSet<&str> = graph.initializer.iter().map(|t| t.name.as_str()).collect();
        let port = |v: &ValueInfoProto| -> Result<Port, String> {
            use tract_onnx::pb::tensor_shape_proto::dimension::Value;
            let Some(tract_onnx::pb::type_proto::Value::TensorType(t)) =
                v.r#type.as_ref().and_then(|t| t.value.as_ref())
            else {
                return Err(format!("{} is not a tensor", v.name));
            };
            let dims = t
                .shape
                .as_ref()
                .map(|s| {
                    s.dim
                        .iter()
                        .map(|d| match d.value {
                            Some(Value::DimValue(n)) if n > 0 => usize::try_from(n).ok(),
                            _ => None,
                        })
                        .collect()
                })
                .unwrap_or_default();
            Ok(Port { name: v.name.clone(), dims, elem_type: t.elem_type })
        };
        let inputs = graph
            .input
            .iter()
            .filter(|i| !initialised.contains(i.name.as_str()))
            .map(port)
            .collect::<Result<_, _>>()?;
        let outputs = graph.output.iter().map(port).collect::<Result<_, _>>()?;
        Ok(Self { inputs, outputs })
    }

    /// The input called `name`.
    pub fn input(&self, name: &str) -> Option<&Port> {
        self.inputs.iter().find(|p| p.name == name)
    }

    /// The output called `name`.
    pub fn output(&self, name: &str) -> Option<&Port> {
        self.outputs.iter().find(|p| p.name == name)
    }

    /// One line listing the inputs and outputs, for error messages.
    pub fn describe(&self) -> String {
        let list = |ports: &[Port]| ports.iter().map(Port::describe).collect::<Vec<_>>().join(", ");
        format!("inputs {}; outputs {}", list(&self.inputs), list(&self.outputs))
    }
}

/// The input names of the standard decoder (Segment Anything's `export_onnx_model.py`,
/// samexporter's `export_decoder`, MobileSAM's copy), in the order they write them.
pub const DECODER_INPUTS: [&str; 6] =
    ["image_embeddings", "point_coords", "point_labels", "mask_input", "has_mask_input", "orig_im_size"];

/// The outputs rgbt-label reads from the standard decoder. Its `masks` output is not read: the
/// low-resolution logits are upscaled here exactly as `SamPredictor.postprocess_masks` does, which
/// also sidesteps segment-anything 1.0's export, whose `masks` are cropped for the export's dummy
/// image size.
pub const DECODER_OUTPUTS: [&str; 2] = ["iou_predictions", "low_res_masks"];

/// How the encoder wants its image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EncoderFlavour {
    /// `1 x 3 x S x S` float input: resized so the longest side is `S`, normalised with SAM's pixel
    /// mean and standard deviation, zero-padded bottom-right (Segment Anything's predictor,
    /// samexporter without `--use-preprocess`).
    Padded {
        /// The square input side (1024 for the SAM family).
        size: usize,
    },
    /// `H x W x 3` float input of 0..255 RGB, already resized so the longest side is `size`; the
    /// graph normalises and pads (samexporter's `--use-preprocess`).
    InGraph {
        /// The side the graph pads to.
        size: usize,
    },
}

impl EncoderFlavour {
    /// The encoder's square working size.
    pub fn size(self) -> usize {
        match self {
            EncoderFlavour::Padded { size } | EncoderFlavour::InGraph { size } => size,
        }
    }

    /// One line for status and the CLI.
    pub fn describe(self) -> String {
        match self {
            EncoderFlavour::Padded { size } => format!("encoder 1x3x{size}x{size}, preprocessing here"),
            EncoderFlavour::InGraph { size } => format!("encoder HxWx3 with in-graph preprocessing (pads to {size})"),
        }
    }
}

/// The decoder's shapes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DecoderFlavour {
    /// Embedding channels, height and width (`image_embeddings` is `1 x C x h x w`).
    pub embedding: (usize, usize, usize),
    /// `mask_input` height and width (4 h x 4 w for the SAM family).
    pub mask_input: (usize, usize),
    /// Masks per run: 1 (exported with `return_single_mask`, SAM's rule applied in the graph) or 4
    /// (the single-mask token and three multimask outputs; SAM's rule applied here).
    pub masks: usize,
}

/// Where the encoder's output is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EncoderPorts {
    /// The image input's name.
    pub input: String,
    /// The embedding output's name.
    pub output: String,
    /// The flavour.
    pub flavour: EncoderFlavour,
}

/// Reads a decoder's flavour; the error says what a standard decoder has that this one lacks.
pub fn decoder_flavour(sig: &Signature) -> Result<DecoderFlavour, String> {
    let missing: Vec<&str> = DECODER_INPUTS.iter().copied().filter(|n| sig.input(n).is_none()).collect();
    let extra: Vec<&str> = sig.inputs.iter().map(|p| p.name.as_str()).filter(|n| !DECODER_INPUTS.contains(n)).collect();
    if !missing.is_empty() || !extra.is_empty() {
        let mut why = Vec::new();
        if !missing.is_empty() {
            why.push(format!("lacks input(s) {}", missing.join(", ")));
        }
        if !extra.is_empty() {
            why.push(format!("has other input(s) {}", extra.join(", ")));
        }
        return Err(format!(
            "not a standard SAM decoder: it {} (a standard decoder takes {}; this graph has {})",
            why.join(" and "),
            DECODER_INPUTS.join(", "),
            sig.describe()
        ));
    }
    for name in DECODER_OUTPUTS {
        if sig.output(name).is_none() {
            return Err(format!("not a standard SAM decoder: it has no {name} output ({})", sig.describe()));
        }
    }
    if let Some(p) = sig.inputs.iter().chain(sig.outputs.iter()).find(|p| p.elem_type != 1) {
        return Err(format!("{} is not float32 (ONNX type {}); rgbt-label runs float32 decoders", p.name, p.elem_type));
    }
    let embeddings = sig.input("image_embeddings").map(|p| p.dims.clone()).unwrap_or_default();
    let embedding = match embeddings.as_slice() {
        // Bounded so that a hostile header cannot make the zero mask input huge (SAM: 256 x 64 x 64).
        [Some(1), Some(c), Some(h), Some(w)] if *c <= 2048 && *h <= 256 && *w <= 256 => (*c, *h, *w),
        _ => {
            return Err(format!(
                "image_embeddings must be a fixed 1 x C x h x w tensor (C <= 2048, h and w <= 256), not {}",
                sig.input("image_embeddings").map(Port::describe).unwrap_or_default()
            ));
        }
    };
    let mask = sig.input("mask_input").map(|p| p.dims.clone()).unwrap_or_default();
    let mask_input = match mask.as_slice() {
        [Some(1), Some(1), Some(h), Some(w)] if *h == 4 * embedding.1 && *w == 4 * embedding.2 => (*h, *w),
        _ => {
            return Err(format!(
                "mask_input must be 1 x 1 x {} x {} for {} x {} embeddings, not {}",
                4 * embedding.1,
                4 * embedding.2,
                embedding.1,
                embedding.2,
                sig.input("mask_input").map(Port::describe).unwrap_or_default()
            ));
        }
    };
    let points = sig.input("point_coords").map(|p| p.dims.clone()).unwrap_or_default();
    if !matches!(points.as_slice(), [Some(1) | None, _, Some(2)]) {
        return Err(format!(
            "point_coords must be 1 x N x 2, not {}",
            sig.input("point_coords").map(Port::describe).unwrap_or_default()
        ));
    }
    let masks = match sig.output("iou_predictions").map(|p| p.dims.as_slice()) {
        Some([_, Some(k)]) if *k == 1 || *k == 4 => *k,
        Some([_, None]) | Some([]) => {
            return Err("iou_predictions has no fixed mask count (1 or 4 masks per run are supported)".into());
        }
        _ => {
            return Err(format!(
                "iou_predictions must be 1 x 1 (exported with return_single_mask) or 1 x 4, not {}",
                sig.output("iou_predictions").map(Port::describe).unwrap_or_default()
            ));
        }
    };
    Ok(DecoderFlavour { embedding, mask_input, masks })
}

/// Reads an encoder's flavour, given the embeddings its decoder takes; the error says why this
/// graph is not an encoder rgbt-label can pair with that decoder.
pub fn encoder_ports(sig: &Signature, decoder: &DecoderFlavour) -> Result<EncoderPorts, String> {
    if sig.input("point_coords").is_some() || sig.input("image_embeddings").is_some() {
        return Err(format!("this is a SAM decoder, not an image encoder ({})", sig.describe()));
    }
    let [input] = sig.inputs.as_slice() else {
        return Err(format!(
            "an image encoder has one input; this graph has {} ({})",
            sig.inputs.len(),
            sig.describe()
        ));
    };
    let [output] = sig.outputs.as_slice() else {
        return Err(format!(
            "an image encoder has one output (image_embeddings); this graph has {} ({})",
            sig.outputs.len(),
            sig.describe()
        ));
    };
    if input.elem_type != 1 || output.elem_type != 1 {
        return Err(format!("the encoder's input and output must be float32 ({})", sig.describe()));
    }
    let (c, h, w) = decoder.embedding;
    // The SAM family's encoders have 16-pixel patches: 1024 in, 64 x 64 out.
    let from_decoder = 16 * h.max(w);
    let flavour = match input.dims.as_slice() {
        [Some(1), Some(3), Some(s1), Some(s2)] if s1 == s2 => EncoderFlavour::Padded { size: *s1 },
        [_, _, Some(3)] => EncoderFlavour::InGraph { size: from_decoder },
        _ => {
            return Err(format!(
                "the encoder input {} is neither 1 x 3 x S x S (preprocessed) nor H x W x 3 (in-graph preprocessing)",
                input.describe()
            ));
        }
    };
    if flavour.size() > 2048 {
        return Err(format!("the encoder input side {} is larger than 2048", flavour.size()));
    }
    // A fixed output dimension that differs from the decoder's embedding is a mismatched pair.
    let expected = [Some(1), Some(c), Some(h), Some(w)];
    let fits =
        output.dims.len() == 4 && output.dims.iter().zip(expected).all(|(got, want)| got.is_none() || *got == want);
    if !fits {
        return Err(format!(
            "the encoder's output {} does not fit the decoder's image_embeddings 1 x {c} x {h} x {w}",
            output.describe()
        ));
    }
    Ok(EncoderPorts { input: input.name.clone(), output: output.name.clone(), flavour })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn port(name: &str, dims: &[i64]) -> Port {
        Port { name: name.into(), dims: dims.iter().map(|&d| (d > 0).then_some(d as usize)).collect(), elem_type: 1 }
    }

    fn standard_decoder(masks: i64) -> Signature {
        Signature {
            inputs: vec![
                port("image_embeddings", &[1, 256, 64, 64]),
                port("point_coords", &[1, -1, 2]),
                port("point_labels", &[1, -1]),
                port("mask_input", &[1, 1, 256, 256]),
                port("has_mask_input", &[1]),
                port("orig_im_size", &[2]),
            ],
            outputs: vec![
                port("masks", &[-1, -1, -1, -1]),
                port("iou_predictions", &[-1, masks]),
                port("low_res_masks", &[-1, masks, -1, -1]),
            ],
        }
    }

    #[test]
    fn the_standard_decoder_and_both_encoder_flavours_are_recognised() {
        let d = decoder_flavour(&standard_decoder(1)).unwrap();
        assert_eq!(d, DecoderFlavour { embedding: (256, 64, 64), mask_input: (256, 256), masks: 1 });
        assert_eq!(decoder_flavour(&standard_decoder(4)).unwrap().masks, 4);
        let padded = Signature {
            inputs: vec![port("input_image", &[1, 3, 1024, 1024])],
            outputs: vec![port("image_embeddings", &[-1, 256, -1, -1])],
        };
        assert_eq!(encoder_ports(&padded, &d).unwrap().flavour, EncoderFlavour::Padded { size: 1024 });
        let in_graph = Signature {
            inputs: vec![port("input_image", &[-1, -1, 3])],
            outputs: vec![port("image_embeddings", &[1, 256, 64, 64])],
        };
        assert_eq!(encoder_ports(&in_graph, &d).unwrap().flavour, EncoderFlavour::InGraph { size: 1024 });
    }

    #[test]
    fn other_graphs_are_refused_with_the_reason() {
        let d = decoder_flavour(&standard_decoder(1)).unwrap();
        let mut other = standard_decoder(1);
        other.inputs.push(port("high_res_feats_0", &[1, 32, 256, 256]));
        let e = decoder_flavour(&other).unwrap_err();
        assert!(e.contains("has other input(s) high_res_feats_0"), "{e}");
        let mut lacking = standard_decoder(1);
        lacking.inputs.retain(|p| p.name != "mask_input");
        assert!(decoder_flavour(&lacking).unwrap_err().contains("lacks input(s) mask_input"));
        // An encoder whose embeddings are narrower than the decoder's.
        let small = Signature {
            inputs: vec![port("input_image", &[1, 3, 1024, 1024])],
            outputs: vec![port("image_embeddings", &[1, 32, 64, 64])],
        };
        let e = encoder_ports(&small, &d).unwrap_err();
        assert!(e.contains("does not fit the decoder's image_embeddings 1 x 256 x 64 x 64"), "{e}");
        // A decoder given where the encoder belongs.
        assert!(encoder_ports(&standard_decoder(1), &d).unwrap_err().contains("is a SAM decoder"));
        let e = decoder_flavour(&small).unwrap_err();
        assert!(e.contains("lacks input(s) image_embeddings"), "{e}");
        // Hostile declared sizes are refused before anything is allocated for them.
        let mut huge = standard_decoder(1);
        huge.inputs[0] = port("image_embeddings", &[1, 256, 100_000, 100_000]);
        assert!(decoder_flavour(&huge).unwrap_err().contains("h and w <= 256"));
        let huge_encoder = Signature {
            inputs: vec![port("input_image", &[1, 3, 65_536, 65_536])],
            outputs: vec![port("image_embeddings", &[1, 256, 64, 64])],
        };
        assert!(encoder_ports(&huge_encoder, &d).unwrap_err().contains("larger than 2048"));
    }
}
