//! Network benchmarks (docs/PERFORMANCE.md), 2 threads, on tract and (where libonnxruntime.so is
//! found) ONNX Runtime:
//! - PSTNet RGB stream and full RGB-T at 360x640, with the deterministic weights of the parity
//!   tests (speed does not depend on the values);
//! - MFNet at 480x640 from its real checkpoint (skipped with a message when `../shared/realdata`
//!   is absent), and the model load (read checkpoint, build graph, optimise).
//!
//! Baseline: benches/onnxruntime_baseline.py runs the same graphs (this bench writes them to
//! target/bench-graphs/) with Python onnxruntime in the same session. Both sides feed one input
//! buffer and read the logits where the runtime left them.

#[path = "../tests/suite/common/mod.rs"]
mod common;

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use rgbt_label::predict::network::checkpoint::normalise_keys;
use rgbt_label::predict::network::runtime::{self, BackendChoice};
use rgbt_label::predict::network::{Architecture, InputSpec, LoadOptions, Network};

fn backends() -> Vec<(BackendChoice, &'static str)> {
    let mut out = vec![(BackendChoice::Tract, "tract")];
    match runtime::ort_environment(None) {
        Ok(_) => out.push((BackendChoice::Ort, "onnxruntime")),
        Err(e) => eprintln!("ONNX Runtime benchmarks skipped: {e}"),
    }
    out
}

fn options(backend: BackendChoice) -> LoadOptions {
    LoadOptions { backend, threads: 2, ort_library: None }
}

fn input(len: usize) -> Vec<f32> {
    (0..len).map(|i| ((i * 7919) % 255) as f32 / 255.0).collect()
}

/// Writes `target/bench-graphs/NAME.onnx` for the Python onnxruntime baseline.
fn write_baseline_graph(name: &str, proto: &tract_onnx::pb::ModelProto) {
    let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/bench-graphs");
    let _ = std::fs::create_dir_all(&out);
    let _ = std::fs::write(out.join(format!("{name}.onnx")), prost::Message::encode_to_vec(proto));
}

fn pstnet(c: &mut Criterion) {
    let rgb = normalise_keys(common::pstnet_state_dict("pstnet_rgb"));
    let fusion = normalise_keys(common::pstnet_state_dict("pstnet_fusion"));
    let graphs = [
        ("pstnet-rgb", Architecture::PstnetRgb, rgbt_label::predict::network::pstnet::build_rgb(&rgb).unwrap().0, 3),
        ("pstnet", Architecture::Pstnet, rgbt_label::predict::network::pstnet::build_fusion(&fusion).unwrap().0, 4),
    ];
    for (name, _, proto, _) in &graphs {
        write_baseline_graph(name, proto);
    }
    let mut g = c.benchmark_group("pstnet 360x640");
    g.sample_size(10);
    for (name, arch, proto, channels) in graphs {
        let spec = InputSpec { channels, size: (360, 640), inpaint_thermal: channels == 4 };
        let x = input(channels * 360 * 640);
        for (backend, label) in backends() {
            let net = Network::from_proto(arch, proto.clone(), spec, &options(backend)).unwrap();
            g.bench_function(format!("{name}, {label}, 2 threads"), |b| {
                b.iter(|| net.run_with(&x, |logits| black_box(logits[0])).unwrap())
            });
        }
    }
    g.finish();
}

fn mfnet(c: &mut Criterion) {
    let weights =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/realdata/mfnet/licence_unclear/MFNet_final_legacy.pth");
    if !weights.exists() {
        eprintln!("skipped: {} is absent", weights.display());
        return;
    }
    let x = input(4 * 480 * 640);
    let mut g = c.benchmark_group("mfnet 480x640");
    g.sample_size(10);
    for (backend, label) in backends() {
        let net = Network::load(Architecture::Mfnet, &weights, &options(backend)).unwrap();
        write_baseline_graph("mfnet", &net.proto);
        g.bench_function(format!("load: read checkpoint + build + optimise, {label}"), |b| {
            b.iter(|| black_box(Network::load(Architecture::Mfnet, &weights, &options(backend)).unwrap()))
        });
        g.bench_function(format!("inference, {label}, 2 threads"), |b| {
            b.iter(|| net.run_with(&x, |logits| black_box(logits[0])).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, pstnet, mfnet);
criterion_main!(benches);
