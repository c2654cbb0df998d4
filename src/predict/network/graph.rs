//! A small builder of ONNX graphs (the protobuf types tract-onnx exposes): the architectures in
//! this module are written once against it, and any backend (tract, ONNX Runtime) runs the result;
//! `export-onnx` writes it to a file. Batch norms are folded into the preceding convolution.

use tract_onnx::pb;
use tract_onnx::pb::attribute_proto::AttributeType;
use tract_onnx::pb::tensor_proto::DataType;

/// Opset the graphs use (Resize with `coordinate_transformation_mode`, Slice with tensor inputs).
pub const OPSET: i64 = 13;

/// Batch-norm parameters of one layer (inference mode).
pub struct BatchNorm<'a> {
    /// Scale (gamma).
    pub weight: &'a [f32],
    /// Shift (beta).
    pub bias: &'a [f32],
    /// Running mean.
    pub mean: &'a [f32],
    /// Running variance.
    pub var: &'a [f32],
    /// Epsilon.
    pub eps: f32,
}

/// Convolution geometry.
#[derive(Clone, Copy, Debug)]
pub struct ConvGeometry {
    /// Stride (y, x).
    pub stride: (i64, i64),
    /// Padding (y, x), symmetric.
    pub pad: (i64, i64),
    /// Dilation (y, x).
    pub dilation: (i64, i64),
}

impl ConvGeometry {
    /// Stride 1, the given symmetric padding and dilation.
    pub fn same(pad: i64, dilation: i64) -> Self {
        Self { stride: (1, 1), pad: (pad, pad), dilation: (dilation, dilation) }
    }
}

/// Builds one graph.
#[derive(Default)]
pub struct GraphBuilder {
    nodes: Vec<pb::NodeProto>,
    initializers: Vec<pb::TensorProto>,
    next: usize,
}

fn ints(name: &str, v: &[i64]) -> pb::AttributeProto {
    pb::AttributeProto { name: name.into(), r#type: AttributeType::Ints as i32, ints: v.to_vec(), ..Default::default() }
}

fn int(name: &str, v: i64) -> pb::AttributeProto {
    pb::AttributeProto { name: name.into(), r#type: AttributeType::Int as i32, i: v, ..Default::default() }
}

fn float(name: &str, v: f32) -> pb::AttributeProto {
    pb::AttributeProto { name: name.into(), r#type: AttributeType::Float as i32, f: v, ..Default::default() }
}

fn string(name: &str, v: &str) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: AttributeType::String as i32,
        s: v.as_bytes().to_vec(),
        ..Default::default()
    }
}

fn value_info(name: &str, shape: &[i64]) -> pb::ValueInfoProto {
    use pb::tensor_shape_proto::{Dimension, dimension};
    let dims = shape.iter().map(|&d| Dimension { value: Some(dimension::Value::DimValue(d)), ..Default::default() });
    pb::ValueInfoProto {
        name: name.into(),
        r#type: Some(pb::TypeProto {
            value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                elem_type: DataType::Float as i32,
                shape: Some(pb::TensorShapeProto { dim: dims.collect() }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    }
}

impl GraphBuilder {
    fn fresh(&mut self, hint: &str) -> String {
        self.next += 1;
        format!("{hint}_{}", self.next)
    }

    /// Adds a float constant and returns its name.
    pub fn constant(&mut self, hint: &str, shape: &[usize], data: Vec<f32>) -> String {
        let name = self.fresh(hint);
        self.initializers.push(pb::TensorProto {
            name: name.clone(),
            dims: shape.iter().map(|&d| d as i64).collect(),
            data_type: DataType::Float as i32,
            float_data: data,
            ..Default::default()
        });
        name
    }

    /// Adds an int64 constant and returns its name.
    pub fn constant_i64(&mut self, hint: &str, data: Vec<i64>) -> String {
        let name = self.fresh(hint);
        self.initializers.push(pb::TensorProto {
            name: name.clone(),
            dims: vec![data.len() as i64],
            data_type: DataType::Int64 as i32,
            int64_data: data,
            ..Default::default()
        });
        name
    }

    /// Adds a node with one output; returns the output's name.
    pub fn node(&mut self, op: &str, inputs: &[&str], attributes: Vec<pb::AttributeProto>) -> String {
        let out = self.fresh(&op.to_lowercase());
        self.nodes.push(pb::NodeProto {
            op_type: op.into(),
            name: out.clone(),
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: vec![out.clone()],
            attribute: attributes,
            ..Default::default()
        });
        out
    }

    /// Convolution with weight `[O, I, kh, kw]` and optional bias, with a batch norm folded in.
    pub fn conv(
        &mut self,
        x: &str,
        weight: &[f32],
        shape: [usize; 4],
        bias: Option<&[f32]>,
        bn: Option<&BatchNorm>,
        g: ConvGeometry,
    ) -> String {
        let [o, i, kh, kw] = shape;
        let per_out = i * kh * kw;
        let mut w = weight.to_vec();
        let mut b: Vec<f32> = bias.map_or_else(|| vec![0.0; o], <[f32]>::to_vec);
        if let Some(bn) = bn {
            for c in 0..o {
                let scale = bn.weight[c] / (bn.var[c] + bn.eps).sqrt();
                w[c * per_out..(c + 1) * per_out].iter_mut().for_each(|v| *v *= scale);
                b[c] = (b[c] - bn.mean[c]) * scale + bn.bias[c];
            }
        }
        let wn = self.constant("w", &shape, w);
        let bn_name = self.constant("b", &[o], b);
        self.node(
            "Conv",
            &[x, &wn, &bn_name],
            vec![
                ints("kernel_shape", &[kh as i64, kw as i64]),
                ints("strides", &[g.stride.0, g.stride.1]),
                ints("pads", &[g.pad.0, g.pad.1, g.pad.0, g.pad.1]),
                ints("dilations", &[g.dilation.0, g.dilation.1]),
            ],
        )
    }

    /// Leaky ReLU.
    pub fn leaky_relu(&mut self, x: &str, alpha: f32) -> String {
        self.node("LeakyRelu", &[x], vec![float("alpha", alpha)])
    }

    /// ReLU.
    pub fn relu(&mut self, x: &str) -> String {
        self.node("Relu", &[x], Vec::new())
    }

    /// Max pooling, square kernel.
    pub fn max_pool(&mut self, x: &str, kernel: i64, stride: i64, pad: i64) -> String {
        self.node(
            "MaxPool",
            &[x],
            vec![ints("kernel_shape", &[kernel, kernel]), ints("strides", &[stride, stride]), ints("pads", &[pad; 4])],
        )
    }

    /// Concatenation along channels.
    pub fn concat(&mut self, xs: &[&str]) -> String {
        self.node("Concat", xs, vec![int("axis", 1)])
    }

    /// Element-wise sum.
    pub fn add(&mut self, a: &str, b: &str) -> String {
        self.node("Add", &[a, b], Vec::new())
    }

    /// Per-channel `x * scale + shift` (a batch norm that cannot be folded into a convolution).
    pub fn channel_affine(&mut self, x: &str, bn: &BatchNorm, from: usize, to: usize) -> String {
        let (mut scale, mut shift) = (Vec::with_capacity(to - from), Vec::with_capacity(to - from));
        for c in from..to {
            let s = bn.weight[c] / (bn.var[c] + bn.eps).sqrt();
            scale.push(s);
            shift.push(bn.bias[c] - bn.mean[c] * s);
        }
        let shape = [1, to - from, 1, 1];
        let s = self.constant("scale", &shape, scale);
        let b = self.constant("shift", &shape, shift);
        let y = self.node("Mul", &[x, &s], Vec::new());
        self.node("Add", &[&y, &b], Vec::new())
    }

    /// Per-sample min-max normalisation over channels, rows and columns together:
    /// `(x - min) / (max - min)`. A constant map (max == min) gives 0 instead of PyTorch's NaN.
    pub fn min_max_normalise(&mut self, x: &str) -> String {
        let reduce = || vec![ints("axes", &[1, 2, 3]), int("keepdims", 1)];
        let lo = self.node("ReduceMin", &[x], reduce());
        let hi = self.node("ReduceMax", &[x], reduce());
        let range = self.node("Sub", &[&hi, &lo], Vec::new());
        let tiny = self.constant("tiny", &[], vec![f32::MIN_POSITIVE]);
        let range = self.node("Max", &[&range, &tiny], Vec::new());
        let shifted = self.node("Sub", &[x, &lo], Vec::new());
        self.node("Div", &[&shifted, &range], Vec::new())
    }

    /// Channels `from..to` of an NCHW tensor.
    pub fn slice_channels(&mut self, x: &str, from: i64, to: i64) -> String {
        let starts = self.constant_i64("starts", vec![from]);
        let ends = self.constant_i64("ends", vec![to]);
        let axes = self.constant_i64("axes", vec![1]);
        self.node("Slice", &[x, &starts, &ends, &axes], Vec::new())
    }

    /// Nearest-neighbour upsampling by 2 as PyTorch's `interpolate(mode="nearest")` does it
    /// (source index = floor(destination / 2)).
    pub fn upsample_nearest2(&mut self, x: &str) -> String {
        let scales = self.constant("scales", &[4], vec![1.0, 1.0, 2.0, 2.0]);
        self.node(
            "Resize",
            &[x, "", &scales],
            vec![
                string("mode", "nearest"),
                string("coordinate_transformation_mode", "asymmetric"),
                string("nearest_mode", "floor"),
            ],
        )
    }

    /// Bilinear resize to an exact size with `align_corners=True`.
    pub fn resize_bilinear_aligned(&mut self, x: &str, size: [i64; 4]) -> String {
        let sizes = self.constant_i64("sizes", size.to_vec());
        self.node(
            "Resize",
            &[x, "", "", &sizes],
            vec![string("mode", "linear"), string("coordinate_transformation_mode", "align_corners")],
        )
    }

    /// The finished model with one float input and one float output.
    pub fn finish(self, input: (&str, &[i64]), output: (&str, &[i64]), doc: &str) -> pb::ModelProto {
        let graph = pb::GraphProto {
            name: "rgbt-label".into(),
            node: self.nodes,
            initializer: self.initializers,
            input: vec![value_info(input.0, input.1)],
            output: vec![value_info(output.0, output.1)],
            doc_string: doc.into(),
            ..Default::default()
        };
        pb::ModelProto {
            ir_version: 7,
            opset_import: vec![pb::OperatorSetIdProto { domain: String::new(), version: OPSET }],
            producer_name: "rgbt-label".into(),
            producer_version: env!("CARGO_PKG_VERSION").into(),
            graph: Some(graph),
            ..Default::default()
        }
    }

    /// Finishes a segmentation graph whose last node gives the logits: names that output `logits`,
    /// checks that every tensor of the state dict fitted (`params`), and declares the input
    /// `1 x channels x H x W` and the output `1 x classes x H x W`. Returns the model and `classes`.
    pub fn finish_segmentation(
        mut self,
        params: super::params::Params,
        channels: usize,
        (h, w): (usize, usize),
        classes: usize,
        doc: &str,
    ) -> Result<(pb::ModelProto, usize), String> {
        self.rename_last_output("logits");
        params.finish()?;
        let (h, w) = (h as i64, w as i64);
        let model = self.finish(("input", &[1, channels as i64, h, w]), ("logits", &[1, classes as i64, h, w]), doc);
        Ok((model, classes))
    }

    /// Renames the last node's output (so the graph output has a stable name).
    pub fn rename_last_output(&mut self, name: &str) {
        if let Some(n) = self.nodes.last_mut() {
            n.output = vec![name.into()];
        }
    }
}
