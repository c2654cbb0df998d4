//! PSTNet (Shivakumar et al., ICRA 2020) as ONNX graphs built from its state dict.
//!
//! - The RGB stream (`pstnet-rgb`) is a ResNet-18 UNet (Usuyama's) with two fixed-size upsamples so
//!   that 360x640 works: input 1 x 3 x 360 x 640 (R, G, B in [0, 1]), output 5 class logits.
//! - The full network (`pstnet`) runs the RGB stream, min-max normalises its logits per sample over
//!   C, H and W together, and feeds [normalised logits (5), thermal (1), RGB (3)] to an ERFNet-style
//!   encoder-decoder whose output is the prediction. Input 1 x 4 x 360 x 640 (R, G, B, T).
//!
//! Layer names and shapes follow `../shared/reference/pstnet-architecture.md`; batch norms use
//! eps 1e-5 in the RGB stream (torchvision) and 1e-3 in the fusion stream (ERFNet).

use super::checkpoint::StateDict;
use super::graph::{BatchNorm, ConvGeometry, GraphBuilder};
use super::params::Params;
use tract_onnx::pb;

/// Network input height (the reference resizes the shorter side to 360).
pub const HEIGHT: usize = 360;
/// Network input width.
pub const WIDTH: usize = 640;

const RGB_EPS: f32 = 1e-5;
const FUSION_EPS: f32 = 1e-3;

/// One layer's batch norm, owned (the builder borrows slices of it).
struct Bn {
    weight: Vec<f32>,
    bias: Vec<f32>,
    mean: Vec<f32>,
    var: Vec<f32>,
    eps: f32,
}

impl Bn {
    fn read(p: &mut Params, name: &str, c: usize, eps: f32) -> Self {
        Self {
            weight: p.tensor(&format!("{name}.weight"), &[c]),
            bias: p.tensor(&format!("{name}.bias"), &[c]),
            mean: p.tensor(&format!("{name}.running_mean"), &[c]),
            var: p.tensor(&format!("{name}.running_var"), &[c]),
            eps,
        }
    }

    fn view(&self) -> BatchNorm<'_> {
        BatchNorm { weight: &self.weight, bias: &self.bias, mean: &self.mean, var: &self.var, eps: self.eps }
    }
}

/// A convolution read from `name.weight` (and `name.bias` when `bias`), with an optional batch norm.
struct ConvSpec<'a> {
    name: &'a str,
    shape: [usize; 4],
    bias: bool,
    bn: Option<(&'a str, f32)>,
    geometry: ConvGeometry,
}

fn conv(g: &mut GraphBuilder, p: &mut Params, x: &str, spec: ConvSpec) -> String {
    let w = p.tensor(&format!("{}.weight", spec.name), &spec.shape);
    let b = spec.bias.then(|| p.tensor(&format!("{}.bias", spec.name), &[spec.shape[0]]));
    let bn = spec.bn.map(|(name, eps)| Bn::read(p, name, spec.shape[0], eps));
    g.conv(x, &w, spec.shape, b.as_deref(), bn.as_ref().map(Bn::view).as_ref(), spec.geometry)
}

fn geometry(stride: i64, pad: (i64, i64), dilation: (i64, i64)) -> ConvGeometry {
    ConvGeometry { stride: (stride, stride), pad, dilation }
}

/// `convrelu(i, o, k, p)`: a biased k x k convolution, then ReLU.
fn convrelu(g: &mut GraphBuilder, p: &mut Params, x: &str, name: &str, cin: usize, cout: usize, k: usize) -> String {
    let pad = (k / 2) as i64;
    let name = format!("{name}.0");
    let spec = ConvSpec {
        name: &name,
        shape: [cout, cin, k, k],
        bias: true,
        bn: None,
        geometry: geometry(1, (pad, pad), (1, 1)),
    };
    let y = conv(g, p, x, spec);
    g.relu(&y)
}

/// torchvision's BasicBlock; `stride` 2 (with a 1x1 downsample) opens layers 2 to 4.
fn basic_block(
    g: &mut GraphBuilder,
    p: &mut Params,
    x: &str,
    name: &str,
    cin: usize,
    cout: usize,
    stride: i64,
) -> String {
    let (c1, b1, c2, b2) =
        (format!("{name}.conv1"), format!("{name}.bn1"), format!("{name}.conv2"), format!("{name}.bn2"));
    let spec = ConvSpec {
        name: &c1,
        shape: [cout, cin, 3, 3],
        bias: false,
        bn: Some((&b1, RGB_EPS)),
        geometry: geometry(stride, (1, 1), (1, 1)),
    };
    let y = conv(g, p, x, spec);
    let y = g.relu(&y);
    let spec = ConvSpec {
        name: &c2,
        shape: [cout, cout, 3, 3],
        bias: false,
        bn: Some((&b2, RGB_EPS)),
        geometry: geometry(1, (1, 1), (1, 1)),
    };
    let y = conv(g, p, &y, spec);
    let identity = if stride != 1 || cin != cout {
        let (d0, d1) = (format!("{name}.downsample.0"), format!("{name}.downsample.1"));
        let spec = ConvSpec {
            name: &d0,
            shape: [cout, cin, 1, 1],
            bias: false,
            bn: Some((&d1, RGB_EPS)),
            geometry: geometry(stride, (0, 0), (1, 1)),
        };
        conv(g, p, x, spec)
    } else {
        x.to_owned()
    };
    let sum = g.add(&y, &identity);
    g.relu(&sum)
}

fn resnet_layer(g: &mut GraphBuilder, p: &mut Params, x: &str, name: &str, cin: usize, cout: usize) -> String {
    let stride = if cin == cout { 1 } else { 2 };
    let y = basic_block(g, p, x, &format!("{name}.0"), cin, cout, stride);
    basic_block(g, p, &y, &format!("{name}.1"), cout, cout, 1)
}

/// Bilinear x2 with `align_corners=True` from `h x w`.
fn up2(g: &mut GraphBuilder, x: &str, c: usize, h: usize, w: usize) -> String {
    g.resize_bilinear_aligned(x, [1, c as i64, 2 * h as i64, 2 * w as i64])
}

/// The ResNet-18 UNet on `x` (1 x 3 x 360 x 640); returns the logits' name. Keys start with `prefix`.
fn rgb_stream(g: &mut GraphBuilder, p: &mut Params, x: &str, prefix: &str, classes: usize) -> String {
    let n = |s: &str| format!("{prefix}{s}");
    let xo = convrelu(g, p, x, &n("conv_original_size0"), 3, 64, 3);
    let xo = convrelu(g, p, &xo, &n("conv_original_size1"), 64, 64, 3);
    let (c0, b0) = (n("layer0.0"), n("layer0.1"));
    let spec = ConvSpec {
        name: &c0,
        shape: [64, 3, 7, 7],
        bias: false,
        bn: Some((&b0, RGB_EPS)),
        geometry: geometry(2, (3, 3), (1, 1)),
    };
    let l0 = conv(g, p, x, spec);
    let l0 = g.relu(&l0); // 64 x 180 x 320
    let pooled = g.max_pool(&l0, 3, 2, 1);
    let l1 = resnet_layer(g, p, &pooled, &n("layer1.1"), 64, 64); // 64 x 90 x 160
    let l2 = resnet_layer(g, p, &l1, &n("layer2"), 64, 128); // 128 x 45 x 80
    let l3 = resnet_layer(g, p, &l2, &n("layer3"), 128, 256); // 256 x 23 x 40
    let l4 = resnet_layer(g, p, &l3, &n("layer4"), 256, 512); // 512 x 12 x 20

    let u = convrelu(g, p, &l4, &n("layer4_1x1"), 512, 512, 1);
    // x2 gives 24 x 40; the reference then resizes to 23 x 40. Both steps are kept: they differ.
    let u = up2(g, &u, 512, 12, 20);
    let u = g.resize_bilinear_aligned(&u, [1, 512, 23, 40]);
    let s3 = convrelu(g, p, &l3, &n("layer3_1x1"), 256, 256, 1);
    let u = g.concat(&[&u, &s3]);
    let u = convrelu(g, p, &u, &n("conv_up3"), 768, 512, 3);
    let u = up2(g, &u, 512, 23, 40);
    let u = g.resize_bilinear_aligned(&u, [1, 512, 45, 80]);
    let s2 = convrelu(g, p, &l2, &n("layer2_1x1"), 128, 128, 1);
    let u = g.concat(&[&u, &s2]);
    let u = convrelu(g, p, &u, &n("conv_up2"), 640, 256, 3);
    let u = up2(g, &u, 256, 45, 80);
    let s1 = convrelu(g, p, &l1, &n("layer1_1x1"), 64, 64, 1);
    let u = g.concat(&[&u, &s1]);
    let u = convrelu(g, p, &u, &n("conv_up1"), 320, 256, 3);
    let u = up2(g, &u, 256, 90, 160);
    let s0 = convrelu(g, p, &l0, &n("layer0_1x1"), 64, 64, 1);
    let u = g.concat(&[&u, &s0]);
    let u = convrelu(g, p, &u, &n("conv_up0"), 320, 128, 3);
    let u = up2(g, &u, 128, 180, 320);
    let u = g.concat(&[&u, &xo]);
    let u = convrelu(g, p, &u, &n("conv_original_size2"), 192, 64, 3);
    let last = n("conv_last");
    let spec = ConvSpec {
        name: &last,
        shape: [classes, 64, 1, 1],
        bias: true,
        bn: None,
        geometry: geometry(1, (0, 0), (1, 1)),
    };
    conv(g, p, &u, spec)
}

/// ERFNet's DownsamplerBlock: ReLU(BN(cat[conv3x3/2(x), maxpool2x2(x)])).
fn downsampler(g: &mut GraphBuilder, p: &mut Params, x: &str, name: &str, cin: usize, cout: usize) -> String {
    let w = p.tensor(&format!("{name}.conv.weight"), &[cout - cin, cin, 3, 3]);
    let b = p.tensor(&format!("{name}.conv.bias"), &[cout - cin]);
    let bn = Bn::read(p, &format!("{name}.bn"), cout, FUSION_EPS);
    let view = bn.view();
    let head = BatchNorm {
        weight: &view.weight[..cout - cin],
        bias: &view.bias[..cout - cin],
        mean: &view.mean[..cout - cin],
        var: &view.var[..cout - cin],
        eps: FUSION_EPS,
    };
    let convolved = g.conv(x, &w, [cout - cin, cin, 3, 3], Some(&b), Some(&head), geometry(2, (1, 1), (1, 1)));
    let pooled = g.max_pool(x, 2, 2, 0);
    let pooled = g.channel_affine(&pooled, &view, cout - cin, cout);
    let y = g.concat(&[&convolved, &pooled]);
    g.relu(&y)
}

/// ERFNet's non_bottleneck_1d: factorised 3x1 / 1x3 convolutions (the second pair dilated), residual.
fn non_bottleneck(g: &mut GraphBuilder, p: &mut Params, x: &str, name: &str, c: usize, d: i64) -> String {
    let names = ["conv3x1_1", "conv1x3_1", "conv3x1_2", "conv1x3_2"].map(|s| format!("{name}.{s}"));
    let (bn1, bn2) = (format!("{name}.bn1"), format!("{name}.bn2"));
    fn vertical(name: &str, c: usize, dil: i64) -> ConvSpec<'_> {
        ConvSpec { name, shape: [c, c, 3, 1], bias: true, bn: None, geometry: geometry(1, (dil, 0), (dil, 1)) }
    }
    let y = conv(g, p, x, vertical(&names[0], c, 1));
    let y = g.relu(&y);
    let spec = ConvSpec {
        name: &names[1],
        shape: [c, c, 1, 3],
        bias: true,
        bn: Some((&bn1, FUSION_EPS)),
        geometry: geometry(1, (0, 1), (1, 1)),
    };
    let y = conv(g, p, &y, spec);
    let y = g.relu(&y);
    let y = conv(g, p, &y, vertical(&names[2], c, d));
    let y = g.relu(&y);
    let spec = ConvSpec {
        name: &names[3],
        shape: [c, c, 1, 3],
        bias: true,
        bn: Some((&bn2, FUSION_EPS)),
        geometry: geometry(1, (0, d), (1, d)),
    };
    let y = conv(g, p, &y, spec);
    let sum = g.add(&y, x);
    g.relu(&sum)
}

/// The fusion stream's UpsamplerBlock (bilinear x2 instead of ERFNet's transposed convolution).
fn upsampler(
    g: &mut GraphBuilder,
    p: &mut Params,
    x: &str,
    name: &str,
    cin: usize,
    cout: usize,
    hw: (usize, usize),
) -> String {
    let u = up2(g, x, cin, hw.0, hw.1);
    let (c, bn) = (format!("{name}.conv.1"), format!("{name}.bn"));
    let spec = ConvSpec {
        name: &c,
        shape: [cout, cin, 3, 3],
        bias: true,
        bn: Some((&bn, FUSION_EPS)),
        geometry: geometry(1, (1, 1), (1, 1)),
    };
    let y = conv(g, p, &u, spec);
    g.relu(&y)
}

fn fusion_stream(g: &mut GraphBuilder, p: &mut Params, x: &str, classes: usize) -> String {
    let mut y = downsampler(g, p, x, "initial_block_enc", classes + 1 + 3, 32);
    y = downsampler(g, p, &y, "layers_enc.0", 32, 64);
    for i in 1..=5 {
        y = non_bottleneck(g, p, &y, &format!("layers_enc.{i}"), 64, 1);
    }
    y = downsampler(g, p, &y, "layers_enc.6", 64, 128);
    for (i, d) in (7..=14).zip([2, 4, 8, 16, 2, 4, 8, 16]) {
        y = non_bottleneck(g, p, &y, &format!("layers_enc.{i}"), 128, d);
    }
    let (h, w) = (HEIGHT / 8, WIDTH / 8);
    y = upsampler(g, p, &y, "layers_dec.0", 128, 64, (h, w));
    for i in 1..=2 {
        y = non_bottleneck(g, p, &y, &format!("layers_dec.{i}"), 64, 1);
    }
    y = upsampler(g, p, &y, "layers_dec.3", 64, 16, (2 * h, 2 * w));
    for i in 4..=5 {
        y = non_bottleneck(g, p, &y, &format!("layers_dec.{i}"), 16, 1);
    }
    let u = up2(g, &y, 16, 4 * h, 4 * w);
    let spec = ConvSpec {
        name: "output_conv.1",
        shape: [classes, 16, 3, 3],
        bias: true,
        bn: None,
        geometry: geometry(1, (1, 1), (1, 1)),
    };
    conv(g, p, &u, spec)
}

/// The class count from `key`'s first dimension, or an error that names the architecture the file
/// looks like when it holds `other_key` instead.
fn class_count(dict: &StateDict, key: &str, arch: &str, other_key: &str, other_arch: &str) -> Result<usize, String> {
    dict.get(key).and_then(|t| t.shape.first().copied()).ok_or_else(|| {
        let hint = if dict.get(other_key).is_some() {
            format!("; it looks like a {other_arch} checkpoint")
        } else {
            " (choose the architecture that matches the file)".to_string()
        };
        format!("not a {arch} checkpoint: {key} is missing{hint}")
    })
}

/// Builds the RGB stream alone from a (prefix-stripped) state dict of `weights/pstnet/model_best.pth`.
/// Returns the graph (input 1 x 3 x 360 x 640) and the class count read from `conv_last`.
pub fn build_rgb(dict: &StateDict) -> Result<(pb::ModelProto, usize), String> {
    let classes = class_count(
        dict,
        "conv_last.weight",
        "PSTNet RGB-stream",
        "output_conv.1.weight",
        "full PSTNet (--arch pstnet)",
    )?;
    let mut p = Params::new(dict);
    let mut g = GraphBuilder::default();
    rgb_stream(&mut g, &mut p, "input", "", classes);
    g.finish_segmentation(
        p,
        3,
        (HEIGHT, WIDTH),
        classes,
        "PSTNet RGB stream (ResNet-18 UNet): input R, G, B in [0, 1] at 360x640; output class logits",
    )
}

/// Builds the full RGB-T PSTNet from a (prefix-stripped) state dict of
/// `weights/pstnet_thermal/model_best.pth`, which holds the RGB stream under `rgb_net.`.
pub fn build_fusion(dict: &StateDict) -> Result<(pb::ModelProto, usize), String> {
    let classes = class_count(
        dict,
        "output_conv.1.weight",
        "full PSTNet (RGB-T)",
        "conv_last.weight",
        "PSTNet RGB-stream (--arch pstnet-rgb)",
    )?;
    let mut p = Params::new(dict);
    let mut g = GraphBuilder::default();
    let rgb = g.slice_channels("input", 0, 3);
    let thermal = g.slice_channels("input", 3, 4);
    let logits = rgb_stream(&mut g, &mut p, &rgb, "rgb_net.", classes);
    let normalised = g.min_max_normalise(&logits);
    let fused = g.concat(&[&normalised, &thermal, &rgb]);
    fusion_stream(&mut g, &mut p, &fused, classes);
    g.finish_segmentation(
        p,
        4,
        (HEIGHT, WIDTH),
        classes,
        "PSTNet RGB-T: input R, G, B, T in [0, 1] at 360x640; output class logits of the fusion stream",
    )
}
