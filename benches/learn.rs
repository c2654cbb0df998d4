//! Pixel-classifier benchmarks at PST900's 1280x720 (goals and results in docs/PERFORMANCE.md):
//! features, training on 2 % protocol scribbles, full-frame prediction, the whole pipeline, and the
//! live update (retrain + quarter-resolution preview). Uses the real PST900 frame from
//! `../shared/realdata/pst900/` when present, else a generated frame.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use rgbt_label::base::jobs::Cancel;
use rgbt_label::base::raster;
use rgbt_label::dataset::FrameData;
use rgbt_label::dataset::synth::synth_frame;
use rgbt_label::predict::forest::{self, Classifier, FeatureConfig, ForestParams, Samples, features};

fn frame() -> (FrameData, &'static str) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/realdata/pst900");
    if let (Ok(rgb), Ok(t), Ok(l)) = (
        raster::read_rgb8(&dir.join("test140_rgb.png")),
        raster::read_gray8(&dir.join("test140_thermal8_filled.png")),
        raster::read_labels(&dir.join("test140_label_index.png"), 4),
    ) {
        let (w, h) = l.size();
        return (
            FrameData {
                celsius: None,
                rgb: Some(rgb),
                thermal: Some(t),
                thermal_raw: None,
                depth: None,
                labels: l,
                width: w,
                height: h,
            },
            "real PST900 test frame 140",
        );
    }
    let f = synth_frame(1280, 720, 1, 0);
    let (w, h) = f.labels.size();
    (
        FrameData {
            celsius: None,
            rgb: Some(f.rgb),
            thermal: Some(f.thermal),
            thermal_raw: None,
            depth: None,
            labels: f.labels,
            width: w,
            height: h,
        },
        "generated frame",
    )
}

fn names() -> Vec<String> {
    (0..5).map(|i| i.to_string()).collect()
}

fn learn(c: &mut Criterion) {
    let (data, what) = frame();
    eprintln!("pixel-classifier benchmarks on the {what}");
    let cancel = Cancel::new();
    let config = FeatureConfig::default();
    let scribbles = forest::protocol_scribbles(&data.labels, 5, 0.02, 1);
    let (stack, quantizer) = features::compute(&data, &config, None, &cancel).unwrap();
    let mut samples = Samples::new(stack.features());
    samples.add_map(&stack, &scribbles, 5, forest::DEFAULT_MAX_PER_CLASS, 1).unwrap();
    let params = ForestParams::default();
    let model = Classifier::train(config.clone(), quantizer.clone(), &samples, names(), 1, &params, &cancel).unwrap();

    let mut g = c.benchmark_group("learn 1280x720");
    g.sample_size(10);
    g.bench_function("features RGB+T (96)", |b| {
        b.iter(|| black_box(features::compute(&data, &config, Some(&quantizer), &cancel).unwrap()))
    });
    g.bench_function("train 48 trees on 2% scribbles", |b| {
        b.iter(|| {
            black_box(
                Classifier::train(config.clone(), quantizer.clone(), &samples, names(), 1, &params, &cancel).unwrap(),
            )
        })
    });
    g.bench_function("predict full frame", |b| b.iter(|| black_box(model.predict_stack(&stack, 1, &cancel).unwrap())));
    g.bench_function("pipeline: features + train + predict", |b| {
        b.iter(|| {
            let (stack, q) = features::compute(&data, &config, None, &cancel).unwrap();
            let mut s = Samples::new(stack.features());
            s.add_map(&stack, &scribbles, 5, forest::DEFAULT_MAX_PER_CLASS, 1).unwrap();
            let m = Classifier::train(config.clone(), q, &s, names(), 1, &params, &cancel).unwrap();
            black_box(m.predict_stack(&stack, 1, &cancel).unwrap())
        })
    });
    g.bench_function("live update: train + preview (step 4)", |b| {
        b.iter(|| {
            let mut s = Samples::new(stack.features());
            s.add_map(&stack, &scribbles, 5, forest::DEFAULT_MAX_PER_CLASS, 1).unwrap();
            let m = Classifier::train(config.clone(), quantizer.clone(), &s, names(), 1, &params, &cancel).unwrap();
            black_box(m.predict_stack(&stack, 4, &cancel).unwrap())
        })
    });
    // What the Learn panel runs after each stroke: the feature choice over whole held-out strokes,
    // training on the chosen set, the preview, and the next-stroke suggestion.
    g.bench_function("live update with feature choice: select + train + preview (step 4)", |b| {
        b.iter(|| {
            let mut s = Samples::new(stack.features());
            s.add_map(&stack, &scribbles, 5, forest::DEFAULT_MAX_PER_CLASS, 1).unwrap();
            let m =
                Classifier::train_selected(config.clone(), quantizer.clone(), &s, names(), 1, &params, None, &cancel)
                    .unwrap();
            let preview = m.predict_stack(&stack, 4, &cancel).unwrap();
            black_box(forest::suggest::next_stroke(&preview, &scribbles))
        })
    });
    // Most live retrains reuse the choice made a few strokes before (it is re-made when the strokes
    // grow by half).
    let previous = model.info.selection.clone().or_else(|| {
        let mut s = Samples::new(stack.features());
        s.add_map(&stack, &scribbles, 5, forest::DEFAULT_MAX_PER_CLASS, 1).ok()?;
        forest::select::choose(&config, &s, 5, &params, &cancel).ok()
    });
    g.bench_function("live update reusing the feature choice: train + preview (step 4)", |b| {
        b.iter(|| {
            let mut s = Samples::new(stack.features());
            s.add_map(&stack, &scribbles, 5, forest::DEFAULT_MAX_PER_CLASS, 1).unwrap();
            let m = Classifier::train_selected(
                config.clone(),
                quantizer.clone(),
                &s,
                names(),
                1,
                &params,
                previous.as_ref(),
                &cancel,
            )
            .unwrap();
            let preview = m.predict_stack(&stack, 4, &cancel).unwrap();
            black_box(forest::suggest::next_stroke(&preview, &scribbles))
        })
    });
    g.bench_function("feature choice alone (5 sets x 3 folds)", |b| {
        let mut s = Samples::new(stack.features());
        s.add_map(&stack, &scribbles, 5, forest::DEFAULT_MAX_PER_CLASS, 1).unwrap();
        b.iter(|| black_box(forest::select::choose(&config, &s, 5, &params, &cancel).unwrap()))
    });
    g.bench_function("pipeline with feature choice: features + select + train + predict", |b| {
        b.iter(|| {
            let (stack, q) = features::compute(&data, &config, None, &cancel).unwrap();
            let mut s = Samples::new(stack.features());
            s.add_map(&stack, &scribbles, 5, forest::DEFAULT_MAX_PER_CLASS, 1).unwrap();
            let m = Classifier::train_selected(config.clone(), q, &s, names(), 1, &params, None, &cancel).unwrap();
            black_box(m.predict_stack(&stack, 1, &cancel).unwrap())
        })
    });
    g.bench_function("wand costs (RGB+T)", |b| {
        b.iter(|| {
            black_box(
                rgbt_label::edit::assist::WandCosts::compute(
                    &data,
                    rgbt_label::edit::assist::WandSource::RgbThermal,
                    (640, 360),
                )
                .unwrap(),
            )
        })
    });
    g.finish();
}

criterion_group!(benches, learn);
criterion_main!(benches);
