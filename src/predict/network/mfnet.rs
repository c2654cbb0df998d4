//! MFNet (Ha et al., IROS 2017) as an ONNX graph built from its state dict: two encoders (RGB
//! [16, 48, 48, 96, 96] and thermal [16, 16, 16, 36, 36] channels) of 3x3 conv + BN + LeakyReLU(0.2)
//! blocks and mini-inception blocks, fused by concatenation, decoded with nearest x2 upsampling and
//! skip additions. Input 1 x 4 x 480 x 640 (R, G, B, T in [0, 1]); output class logits at that size.

use super::checkpoint::StateDict;
use super::graph::{BatchNorm, ConvGeometry, GraphBuilder};
use super::params::Params;
use tract_onnx::pb;

const RGB: [usize; 5] = [16, 48, 48, 96, 96];
const THERMAL: [usize; 5] = [16, 16, 16, 36, 36];
/// Network input height.
pub const HEIGHT: usize = 480;
/// Network input width.
pub const WIDTH: usize = 640;

fn cbl(g: &mut GraphBuilder, p: &mut Params, x: &str, name: &str, cin: usize, cout: usize, dilation: i64) -> String {
    let w = p.tensor(&format!("{name}.conv.weight"), &[cout, cin, 3, 3]);
    let b = p.tensor(&format!("{name}.conv.bias"), &[cout]);
    let gamma = p.tensor(&format!("{name}.bn.weight"), &[cout]);
    let beta = p.tensor(&format!("{name}.bn.bias"), &[cout]);
    let mean = p.tensor(&format!("{name}.bn.running_mean"), &[cout]);
    let var = p.tensor(&format!("{name}.bn.running_var"), &[cout]);
    let bn = BatchNorm { weight: &gamma, bias: &beta, mean: &mean, var: &var, eps: 1e-5 };
    let y = g.conv(x, &w, [cout, cin, 3, 3], Some(&b), Some(&bn), ConvGeometry::same(dilation, dilation));
    g.leaky_relu(&y, 0.2)
}

fn inception(g: &mut GraphBuilder, p: &mut Params, x: &str, name: &str, cin: usize, cout: usize) -> String {
    let half = cout / 2;
    let mut x = x.to_owned();
    for (stage, input) in [(1, cin), (2, cout), (3, cout)] {
        let left = cbl(g, p, &x, &format!("{name}.conv{stage}_left"), input, half, 1);
        let right = cbl(g, p, &x, &format!("{name}.conv{stage}_right"), input, half, 2);
        x = g.concat(&[&left, &right]);
    }
    x
}

/// One encoder: returns (deepest features, skip after conv2, after conv3, after conv4).
fn encoder(g: &mut GraphBuilder, p: &mut Params, x: &str, s: &str, cin: usize, c: [usize; 5]) -> [String; 4] {
    let x = cbl(g, p, x, &format!("conv1_{s}"), cin, c[0], 1);
    let x = g.max_pool(&x, 2, 2, 0);
    let x = cbl(g, p, &x, &format!("conv2_1_{s}"), c[0], c[1], 1);
    let p2 = cbl(g, p, &x, &format!("conv2_2_{s}"), c[1], c[1], 1);
    let x = g.max_pool(&p2, 2, 2, 0);
    let x = cbl(g, p, &x, &format!("conv3_1_{s}"), c[1], c[2], 1);
    let p3 = cbl(g, p, &x, &format!("conv3_2_{s}"), c[2], c[2], 1);
    let x = g.max_pool(&p3, 2, 2, 0);
    let p4 = inception(g, p, &x, &format!("conv4_{s}"), c[2], c[3]);
    let x = g.max_pool(&p4, 2, 2, 0);
    let x5 = inception(g, p, &x, &format!("conv5_{s}"), c[3], c[4]);
    [x5, p2, p3, p4]
}

/// Builds MFNet from a (prefix-stripped) state dict. The class count is read from `decode1`.
/// Missing or unexpected keys and shape mismatches are reported together.
pub fn build(dict: &StateDict) -> Result<(pb::ModelProto, usize), String> {
    let classes = dict.get("decode1.conv.weight").and_then(|t| t.shape.first().copied()).ok_or_else(|| {
        "not an MFNet checkpoint: decode1.conv.weight is missing (choose the architecture that matches the file)"
            .to_string()
    })?;
    let mut p = Params::new(dict);
    let mut g = GraphBuilder::default();
    let rgb = g.slice_channels("input", 0, 3);
    let thermal = g.slice_channels("input", 3, 4);
    let [a5, a2, a3, a4] = encoder(&mut g, &mut p, &rgb, "rgb", 3, RGB);
    let [b5, b2, b3, b4] = encoder(&mut g, &mut p, &thermal, "inf", 1, THERMAL);
    let mut x = g.concat(&[&a5, &b5]);
    let stages = [
        ("decode4", RGB[3] + THERMAL[3], RGB[2] + THERMAL[2], [a4, b4]),
        ("decode3", RGB[2] + THERMAL[2], RGB[1] + THERMAL[1], [a3, b3]),
        ("decode2", RGB[1] + THERMAL[1], RGB[0] + THERMAL[0], [a2, b2]),
    ];
    for (name, cin, cout, [skip_rgb, skip_thermal]) in stages {
        let up = g.upsample_nearest2(&x);
        let skip = g.concat(&[&skip_rgb, &skip_thermal]);
        let sum = g.add(&up, &skip);
        x = cbl(&mut g, &mut p, &sum, name, cin, cout, 1);
    }
    let up = g.upsample_nearest2(&x);
    cbl(&mut g, &mut p, &up, "decode1", RGB[0] + THERMAL[0], classes, 1);
    g.finish_segmentation(
        p,
        4,
        (HEIGHT, WIDTH),
        classes,
        "MFNet (Ha et al. 2017): input R, G, B, T in [0, 1] at 480x640; output class logits",
    )
}
