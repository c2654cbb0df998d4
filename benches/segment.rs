//! Promptable segmentation latency (docs/PERFORMANCE.md), 2 threads, on ONNX Runtime (where
//! libonnxruntime.so is found) and tract, for a 1280 x 720 frame:
//! - the click: `SamModel::segment` from a cached embedding (decoder + upscaling the chosen mask's
//!   logits to the frame), for one click, a click refined with the previous mask, a box, and RGB +
//!   thermal fused (two decoder runs);
//! - the embedding: `SamModel::embed` (resize, normalise, encoder), median of 3 runs (1 on tract).
//!
//! Models: with `RGBT_SAM_MODELS=DIR`, the full-size random-weight pairs that
//! `tests/fixtures/sam_reference.py DIR0 --full-models DIR` writes (SAM ViT-B and MobileSAM ViT-T,
//! the real architectures; speed does not depend on the weights); else the committed reduced-width
//! fixtures (which say little about real latency).
//!
//! Baseline: the same decoder through Python onnxruntime (benches/segment_onnxruntime_baseline.py)
//! on the same files in the same session.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use rgbt_label::base::raster::Rgb8;
use rgbt_label::predict::network::LoadOptions;
use rgbt_label::predict::network::runtime::{self, BackendChoice};
use rgbt_label::predict::segment::{Prompt, SamModel};

fn pairs() -> Vec<(String, PathBuf, PathBuf)> {
    if let Some(dir) = std::env::var_os("RGBT_SAM_MODELS").map(PathBuf::from) {
        let mut out = Vec::new();
        for name in ["sam_vit_b", "mobilesam_vit_t"] {
            let (e, d) = (dir.join(format!("{name}_encoder.onnx")), dir.join(format!("{name}_decoder.onnx")));
            if e.is_file() && d.is_file() {
                out.push((name.to_string(), e, d));
            } else {
                eprintln!("{} lacks {name}_encoder.onnx / {name}_decoder.onnx", dir.display());
            }
        }
        return out;
    }
    eprintln!("RGBT_SAM_MODELS not set: timing the reduced-width test fixtures");
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sam");
    vec![
        ("sam_reduced".into(), dir.join("sam_encoder.onnx"), dir.join("sam_decoder.onnx")),
        ("mobilesam_reduced".into(), dir.join("mobilesam_encoder.onnx"), dir.join("mobilesam_decoder.onnx")),
    ]
}

fn backends() -> Vec<(BackendChoice, &'static str)> {
    let mut out = Vec::new();
    match runtime::ort_environment(None) {
        Ok(_) => out.push((BackendChoice::Ort, "onnxruntime")),
        Err(e) => eprintln!("ONNX Runtime benchmarks skipped: {e}"),
    }
    out.push((BackendChoice::Tract, "tract"));
    out
}

fn frame() -> Rgb8 {
    let (w, h) = (1280u32, 720u32);
    let pixels = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let inside = (400..700).contains(&x) && (200..500).contains(&y);
            if inside { [200, 60, 40] } else { [(x % 97) as u8, (y % 89) as u8, 90] }
        })
        .collect();
    Rgb8::from_pixels(w, h, pixels).unwrap()
}

fn segment(c: &mut Criterion) {
    let image = frame();
    let click = Prompt { points: vec![(550.0, 350.0, true)], ..Default::default() };
    let rect = Prompt { rect: Some([380.0, 180.0, 720.0, 520.0]), ..Default::default() };
    for (name, encoder, decoder) in pairs() {
        for (backend, backend_name) in backends() {
            let options = LoadOptions { backend, threads: 2, ort_library: None };
            let started = Instant::now();
            let model = match SamModel::load(&encoder, &decoder, &options) {
                Ok(m) => m,
                Err(e) => {
                    eprintln!("{name} on {backend_name}: {e}");
                    continue;
                }
            };
            let load_s = started.elapsed().as_secs_f64();
            let mut embed_times = Vec::new();
            let mut embedding = None;
            // tract takes long on a full-size encoder: one run there.
            let runs = if backend == BackendChoice::Ort { 3 } else { 1 };
            for _ in 0..runs {
                let t = Instant::now();
                embedding = Some(model.embed(&image).unwrap());
                embed_times.push(t.elapsed().as_secs_f64());
            }
            embed_times.sort_by(f64::total_cmp);
            println!(
                "{name} on {backend_name}: load {load_s:.2} s, embedding median of {runs} {:.2} s ({})",
                embed_times[runs / 2],
                model.describe()
            );
            let e = embedding.unwrap();
            let first = model.segment(&[&e], &click).unwrap();
            let refine = Prompt {
                points: vec![(550.0, 350.0, true), (420.0, 220.0, false)],
                rect: None,
                previous: Some(first.low_res.clone()),
            };
            let mut g = c.benchmark_group(format!("segment {name} {backend_name}"));
            g.sample_size(20);
            g.bench_function("click", |b| b.iter(|| black_box(model.segment(&[&e], black_box(&click)).unwrap())));
            g.bench_function("refine (2 points + previous mask)", |b| {
                b.iter(|| black_box(model.segment(&[&e], black_box(&refine)).unwrap()))
            });
            g.bench_function("box", |b| b.iter(|| black_box(model.segment(&[&e], black_box(&rect)).unwrap())));
            g.bench_function("click on RGB + thermal (fused)", |b| {
                b.iter(|| black_box(model.segment(&[&e, &e], black_box(&click)).unwrap()))
            });
            g.finish();
        }
    }
}

criterion_group!(benches, segment);
criterion_main!(benches);
