//! Graph rewrites that make a graph faster on tract without changing what it computes.
//!
//! tract runs ONNX `Resize` as a generic single-threaded loop: in the full PSTNet the one bilinear
//! upsample of 128 x 180 x 320 to 360 x 640 took 0.8 s of a 3.6 s run, all ten 1.0 s. A separable
//! linear resize is, along the width, a matrix product with a constant interpolation matrix (tract
//! runs it threaded and vectorised; the multiply-adds by zero cost far less than the loop) and,
//! along the height, two gathers of whole rows and a lerp (a matrix product along rows would make
//! tract transpose the activations twice). Together about a quarter of the loop's time. The
//! rewrite is for tract only: the graph `export-onnx` writes, and the one ONNX Runtime runs, keep
//! `Resize`.

use tract_onnx::pb;
use tract_onnx::pb::tensor_proto::DataType;

/// The weights of a 1-D linear resize with `align_corners=True` from `from` to `to` samples, as a
/// row-major `from x to` matrix: column `o` holds the two weights output `o` takes, computed in f32
/// the way PyTorch's `upsample_bilinear2d` does (source = o * (from - 1) / (to - 1)).
pub fn align_corners_matrix(from: usize, to: usize) -> Vec<f32> {
    let mut m = vec![0f32; from * to];
    let (first, second, lambda) = align_corners_taps(from, to);
    for o in 0..to {
        m[first[o] * to + o] += 1.0 - lambda[o];
        m[second[o] * to + o] += lambda[o];
    }
    m
}

/// The taps of a 1-D linear resize with `align_corners=True`: for each output, the two source
/// indices and the weight of the second.
fn align_corners_taps(from: usize, to: usize) -> (Vec<usize>, Vec<usize>, Vec<f32>) {
    let scale = if to > 1 { (from as f32 - 1.0) / (to as f32 - 1.0) } else { 0.0 };
    let mut taps = (Vec::with_capacity(to), Vec::with_capacity(to), Vec::with_capacity(to));
    for o in 0..to {
        let source = scale * o as f32;
        let i0 = (source as usize).min(from - 1);
        taps.0.push(i0);
        taps.1.push((i0 + 1).min(from - 1));
        taps.2.push(source - i0 as f32);
    }
    taps
}

/// A string attribute of a node.
fn string_attribute<'a>(node: &'a pb::NodeProto, name: &str) -> Option<&'a [u8]> {
    node.attribute.iter().find(|a| a.name == name).map(|a| a.s.as_slice())
}

/// The values of an int64 or float initializer named `name` (as f64).
fn constant_values(graph: &pb::GraphProto, name: &str) -> Option<Vec<f64>> {
    let t = graph.initializer.iter().find(|t| t.name == name)?;
    match t.data_type {
        x if x == DataType::Int64 as i32 => {
            if !t.int64_data.is_empty() {
                Some(t.int64_data.iter().map(|&v| v as f64).collect())
            } else {
                let chunks = t.raw_data.chunks_exact(8);
                Some(chunks.map(|c| i64::from_le_bytes(c.try_into().unwrap_or([0; 8])) as f64).collect())
            }
        }
        x if x == DataType::Float as i32 => {
            if !t.float_data.is_empty() {
                Some(t.float_data.iter().map(|&v| f64::from(v)).collect())
            } else {
                let chunks = t.raw_data.chunks_exact(4);
                Some(chunks.map(|c| f64::from(f32::from_le_bytes(c.try_into().unwrap_or([0; 4])))).collect())
            }
        }
        _ => None,
    }
}

/// The output size of a 4-D `Resize` from `input` (NCHW), if its `sizes` or `scales` are constants.
fn resize_target(graph: &pb::GraphProto, node: &pb::NodeProto, input: &[usize]) -> Option<[usize; 4]> {
    let arg = |i: usize| node.input.get(i).filter(|s| !s.is_empty());
    let dims: Vec<usize> = if let Some(sizes) = arg(3) {
        constant_values(graph, sizes)?.iter().map(|&v| v as usize).collect()
    } else {
        let scales = constant_values(graph, arg(2)?)?;
        input.iter().zip(&scales).map(|(&d, &s)| (d as f64 * s).floor() as usize).collect()
    };
    dims.try_into().ok()
}

fn matrix(name: String, dims: &[usize], data: Vec<f32>) -> pb::TensorProto {
    pb::TensorProto {
        name,
        dims: dims.iter().map(|&d| d as i64).collect(),
        data_type: DataType::Float as i32,
        float_data: data,
        ..Default::default()
    }
}

fn int64s(name: String, values: &[usize]) -> pb::TensorProto {
    pb::TensorProto {
        name,
        dims: vec![values.len() as i64],
        data_type: DataType::Int64 as i32,
        int64_data: values.iter().map(|&v| v as i64).collect(),
        ..Default::default()
    }
}

fn new_node(op: &str, name: String, inputs: &[&str], output: String) -> pb::NodeProto {
    pb::NodeProto {
        op_type: op.into(),
        name,
        input: inputs.iter().map(|s| s.to_string()).collect(),
        output: vec![output],
        ..Default::default()
    }
}

/// A linear `Resize` with `align_corners` (the kind [`resizes_as_matmuls`] rewrites when shapes allow).
fn is_candidate(node: &pb::NodeProto) -> bool {
    node.op_type == "Resize"
        && node.domain.is_empty()
        && string_attribute(node, "mode") == Some(b"linear")
        && string_attribute(node, "coordinate_transformation_mode") == Some(b"align_corners")
        && node.attribute.iter().all(|a| a.name != "antialias" || a.i == 0)
        && node.output.len() == 1
}

/// Whether the graph has a `Resize` that [`resizes_as_matmuls`] may rewrite (so shapes are worth
/// inferring).
pub fn has_rewritable_resizes(proto: &pb::ModelProto) -> bool {
    proto.graph.as_ref().is_some_and(|g| g.node.iter().any(is_candidate))
}

/// Rewrites each 4-D `Resize` that is linear with `align_corners`, has constant sizes or scales,
/// keeps batch and channels, and whose input shape `shape_of` (by tensor name) knows, as a `MatMul`
/// with a constant interpolation matrix along the width (`X @ Mw`) and, along the height, two row
/// `Gather`s and a lerp (`x0 + (x1 - x0) * lambda`). Returns the graph and how
/// many were rewritten.
pub fn resizes_as_matmuls(
    proto: &pb::ModelProto,
    shape_of: impl Fn(&str) -> Option<Vec<usize>>,
) -> (pb::ModelProto, usize) {
    let mut out = proto.clone();
    let Some(graph) = proto.graph.as_ref() else { return (out, 0) };
    let mut nodes = Vec::with_capacity(graph.node.len());
    let mut matrices = Vec::new();
    let mut rewritten = 0;
    for node in &graph.node {
        let shapes = is_candidate(node)
            .then(|| node.input.first())
            .flatten()
            .and_then(|x| shape_of(x))
            .filter(|s| s.len() == 4)
            .and_then(|s| resize_target(graph, node, &s).map(|t| (s, t)))
            .filter(|(s, t)| s[0] == t[0] && s[1] == t[1] && t[2] > 0 && t[3] > 0);
        let Some((from, to)) = shapes else {
            nodes.push(node.clone());
            continue;
        };
        rewritten += 1;
        let (x, y) = (node.input[0].as_str(), node.output[0].clone());
        let (h, w, h2, w2) = (from[2], from[3], to[2], to[3]);
        let id = if node.name.is_empty() { y.clone() } else { node.name.clone() };
        // The width pass is a matrix product over rows: run it on the fewer rows.
        let height_first = h2 < h;
        let width = |input: &str, output: String, nodes: &mut Vec<pb::NodeProto>, m: &mut Vec<pb::TensorProto>| {
            let name = format!("{id}.width_matrix");
            m.push(matrix(name.clone(), &[w, w2], align_corners_matrix(w, w2)));
            nodes.push(new_node("MatMul", format!("{id}.width"), &[input, &name], output));
        };
        let height = |input: &str, output: String, nodes: &mut Vec<pb::NodeProto>, m: &mut Vec<pb::TensorProto>| {
            // Rows: out[o] = x[i0] + (x[i1] - x[i0]) * lambda, with the rows gathered by block
            // copies (a MatMul along rows makes tract transpose the activations twice).
            let (first, second, lambda) = align_corners_taps(h, h2);
            let names = ["rows0", "rows1", "lambda", "first", "second", "step", "scaled"].map(|s| format!("{id}.{s}"));
            m.push(int64s(names[0].clone(), &first));
            m.push(int64s(names[1].clone(), &second));
            m.push(matrix(names[2].clone(), &[1, 1, h2, 1], lambda));
            let gather = |indices: &str, out: &str| {
                let mut n = new_node("Gather", format!("{out}.gather"), &[input, indices], out.to_string());
                n.attribute.push(pb::AttributeProto {
                    name: "axis".into(),
                    r#type: pb::attribute_proto::AttributeType::Int as i32,
                    i: 2,
                    ..Default::default()
                });
                n
            };
            nodes.push(gather(&names[0], &names[3]));
            nodes.push(gather(&names[1], &names[4]));
            nodes.push(new_node("Sub", names[5].clone(), &[&names[4], &names[3]], names[5].clone()));
            nodes.push(new_node("Mul", names[6].clone(), &[&names[5], &names[2]], names[6].clone()));
            nodes.push(new_node("Add", format!("{id}.height"), &[&names[3], &names[6]], output));
        };
        match (w != w2, h != h2) {
            (true, true) => {
                let mid = format!("{id}.half");
                if height_first {
                    height(x, mid.clone(), &mut nodes, &mut matrices);
                    width(&mid, y, &mut nodes, &mut matrices);
                } else {
                    width(x, mid.clone(), &mut nodes, &mut matrices);
                    height(&mid, y, &mut nodes, &mut matrices);
                }
            }
            (true, false) => width(x, y, &mut nodes, &mut matrices),
            (false, true) => height(x, y, &mut nodes, &mut matrices),
            (false, false) => nodes.push(new_node("Identity", id.clone(), &[x], y)),
        }
    }
    if let Some(g) = out.graph.as_mut() {
        g.node = nodes;
        g.initializer.extend(matrices);
    }
    (out, rewritten)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::predict::network::graph::GraphBuilder;
    use tract_onnx::prelude::*;

    #[test]
    fn align_corners_weights_hit_the_corners_and_sum_to_one() {
        let m = align_corners_matrix(3, 5);
        // Outputs 0, 2, 4 sit on inputs 0, 1, 2; 1 and 3 halfway between.
        let column = |o: usize| (0..3).map(|i| m[i * 5 + o]).collect::<Vec<_>>();
        assert_eq!(column(0), [1.0, 0.0, 0.0]);
        assert_eq!(column(1), [0.5, 0.5, 0.0]);
        assert_eq!(column(2), [0.0, 1.0, 0.0]);
        assert_eq!(column(4), [0.0, 0.0, 1.0]);
        for (from, to) in [(23, 46), (46, 45), (180, 360), (1, 4), (4, 1)] {
            let m = align_corners_matrix(from, to);
            for o in 0..to {
                let sum: f32 = (0..from).map(|i| m[i * to + o]).sum();
                assert!((sum - 1.0).abs() < 1e-6, "{from}->{to} column {o} sums to {sum}");
            }
        }
    }

    fn run(proto: &pb::ModelProto, input: &[f32], shape: &[usize]) -> Vec<f32> {
        let plan =
            tract_onnx::onnx().model_for_proto_model(proto).unwrap().into_optimized().unwrap().into_runnable().unwrap();
        let out = plan.run(tvec!(Tensor::from_shape(shape, input).unwrap().into())).unwrap();
        out[0].to_plain_array_view::<f32>().unwrap().iter().copied().collect()
    }

    #[test]
    fn rewritten_resizes_compute_what_tract_resize_computes() {
        // Up x2 (both axes), a shrink of one axis (the RGB stream's 24 -> 23 rows), and a channel count
        // that is not a power of two; then a ReLU so the rewritten node is not the graph output.
        for (from, to) in [((5, 7), (10, 14)), ((24, 40), (23, 40)), ((6, 3), (6, 9)), ((4, 4), (4, 4))] {
            let mut g = GraphBuilder::default();
            let y = g.resize_bilinear_aligned("input", [1, 3, to.0 as i64, to.1 as i64]);
            g.relu(&y);
            g.rename_last_output("out");
            let proto = g.finish(
                ("input", &[1, 3, from.0 as i64, from.1 as i64]),
                ("out", &[1, 3, to.0 as i64, to.1 as i64]),
                "",
            );
            let shape = [1, 3, from.0, from.1];
            let (rewritten, count) = resizes_as_matmuls(&proto, |name| (name == "input").then(|| shape.to_vec()));
            assert_eq!(count, 1);
            assert!(rewritten.graph.as_ref().unwrap().node.iter().all(|n| n.op_type != "Resize"));
            let x: Vec<f32> =
                (0..shape.iter().product::<usize>()).map(|i| ((i * 37) % 101) as f32 / 10.0 - 3.0).collect();
            let (want, got) = (run(&proto, &x, &shape), run(&rewritten, &x, &shape));
            assert_eq!(want.len(), got.len());
            let worst = want.iter().zip(&got).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
            // Inputs up to 7 in size; tract computes the source coordinate in another precision.
            assert!(worst < 1e-4, "{from:?} -> {to:?}: differs by {worst}");
        }
    }

    #[test]
    fn other_resizes_and_unknown_shapes_are_left_alone() {
        let mut g = GraphBuilder::default();
        let y = g.upsample_nearest2("input");
        g.resize_bilinear_aligned(&y, [1, 2, 16, 16]);
        let proto = g.finish(("input", &[1, 2, 4, 4]), ("out", &[1, 2, 16, 16]), "");
        let (same, count) = resizes_as_matmuls(&proto, |_| None);
        assert_eq!((count, same), (0, proto.clone()));
        // The nearest one stays even when its shape is known.
        let (rewritten, count) = resizes_as_matmuls(&proto, |name| (name == "input").then(|| vec![1, 2, 4, 4]));
        assert_eq!(count, 0, "only the bilinear resize's input shape is unknown here");
        assert_eq!(rewritten.graph.unwrap().node.iter().filter(|n| n.op_type == "Resize").count(), 2);
    }
}
