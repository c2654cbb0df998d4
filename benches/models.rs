//! Network benchmarks (docs/PERFORMANCE.md): MFNet built from its real checkpoint, run with tract on
//! 2 threads at 480x640, and the model load (read checkpoint, build graph, optimise). Skips with a
//! message when `../shared/realdata` is absent. Baseline: benches/onnxruntime_baseline.py on the
//! graph `rgbt-label export-onnx` writes.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use rgbt_label::model::network::{Architecture, Network, use_threads};

fn models(c: &mut Criterion) {
    let weights =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/realdata/mfnet/licence_unclear/MFNet_final_legacy.pth");
    if !weights.exists() {
        eprintln!("skipped: {} is absent", weights.display());
        return;
    }
    use_threads(2);
    let net = Network::load(Architecture::Mfnet, &weights).unwrap();
    let input: Vec<f32> = (0..4 * 480 * 640).map(|i| ((i * 7919) % 255) as f32 / 255.0).collect();
    let mut g = c.benchmark_group("mfnet 480x640");
    g.sample_size(10);
    g.bench_function("load: read checkpoint + build + optimise", |b| {
        b.iter(|| black_box(Network::load(Architecture::Mfnet, &weights).unwrap()))
    });
    g.bench_function("inference, tract, 2 threads", |b| b.iter(|| black_box(net.run(input.clone(), 4).unwrap())));
    g.finish();
}

criterion_group!(benches, models);
criterion_main!(benches);
