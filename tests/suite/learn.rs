//! The pixel forest on the real PST900 frame (scribble protocol of docs/PERFORMANCE.md) and on
//! generated frames: quality goals as assertions.

use std::path::PathBuf;

use rgbt_label::base::jobs::Cancel;
use rgbt_label::base::raster::{self, Labels};
use rgbt_label::dataset::FrameData;
use rgbt_label::eval::metrics::{Confusion, Convention};
use rgbt_label::predict::forest::strokes::{self, StrokeStyle};
use rgbt_label::predict::forest::{self, Classifier, FeatureConfig, ForestParams, Modalities, Samples, features};

use crate::common;

fn realdata() -> Option<PathBuf> {
    common::realdata("pst900")
}

/// mIoU over classes present in the label or the prediction (background included).
fn miou(labels: &Labels, prediction: &Labels, classes: usize) -> (f64, Vec<f64>) {
    let mut c = Confusion::new(classes);
    c.accumulate(labels, prediction, None).unwrap();
    let iou = c.iou(Convention::Rtfnet);
    let present: Vec<f64> = iou.iter().copied().filter(|v| !v.is_nan()).collect();
    (present.iter().sum::<f64>() / present.len() as f64, iou)
}

fn train_and_predict(frame: &FrameData, scribbles: &Labels, modalities: Modalities) -> Labels {
    let cancel = Cancel::new();
    let config = FeatureConfig { modalities, ..FeatureConfig::default() };
    let (stack, q) = features::compute(frame, &config, None, &cancel).unwrap();
    let mut samples = Samples::new(stack.features());
    samples.add_map(&stack, scribbles, 5, forest::DEFAULT_MAX_PER_CLASS, 1).unwrap();
    let names = (0..5).map(|i| i.to_string()).collect();
    let model = Classifier::train(config, q, &samples, names, 1, &ForestParams::default(), &cancel).unwrap();
    model.predict_stack(&stack, 1, &cancel).unwrap().labels
}

fn real_frame_140() -> Option<FrameData> {
    let dir = realdata()?;
    Some(FrameData::from_rgbt(
        raster::read_rgb8(&dir.join("test140_rgb.png")).unwrap(),
        raster::read_gray8(&dir.join("test140_thermal8_filled.png")).unwrap(),
        raster::read_labels(&dir.join("test140_label_index.png"), 4).unwrap(),
    ))
}

/// The scribble-style bench's goals on the real frame, two seeds per style at 1.5 % (the full bench,
/// with scikit-learn beside it, is benches/scribble_styles.rs): thermal never costs more than 0.01
/// against RGB alone, thermal is moved onto RGB by the frame's registration error, and the mean over
/// the styles reaches 0.70.
#[test]
fn real_pst900_frame_holds_up_to_every_scribble_style() {
    let Some(frame) = real_frame_140() else { return };
    let cancel = Cancel::new();
    let (_, shift) = features::input_channels_aligned(&frame, &FeatureConfig::default()).unwrap();
    let (dx, dy) = shift.expect("frame 140's thermal is off by about (+6, +13) px");
    assert!((-8..=-4).contains(&dx) && (-15..=-10).contains(&dy), "moved by ({dx}, {dy})");
    let stacks: Vec<_> = [Modalities::Both, Modalities::Rgb]
        .into_iter()
        .map(|modalities| {
            let config = FeatureConfig { modalities, ..FeatureConfig::default() };
            let (stack, q) = features::compute(&frame, &config, None, &cancel).unwrap();
            (config, stack, q)
        })
        .collect();
    let score = |(config, stack, q): &(FeatureConfig, forest::FeatureStack, forest::Quantizer), s: &Labels| {
        let mut samples = Samples::new(stack.features());
        samples.add_map(stack, s, 5, forest::DEFAULT_MAX_PER_CLASS, 1).unwrap();
        let names = (0..5).map(|i| i.to_string()).collect();
        let model = Classifier::train(config.clone(), q.clone(), &samples, names, 1, &ForestParams::default(), &cancel)
            .unwrap();
        miou(&frame.labels, &model.predict_stack(stack, 1, &cancel).unwrap().labels, 5).0
    };
    let mut both_sum = 0.0;
    for style in StrokeStyle::ALL {
        let (mut both, mut rgb) = (0.0, 0.0);
        for seed in 1..=2 {
            let s = strokes::draw(&frame.labels, 5, style, 0.015, seed);
            both += score(&stacks[0], &s.map) / 2.0;
            rgb += score(&stacks[1], &s.map) / 2.0;
        }
        println!("{}: RGB+T {both:.4}, RGB {rgb:.4}", style.name());
        assert!(both >= rgb - 0.01, "{}: thermal costs {:.4}", style.name(), rgb - both);
        both_sum += both;
    }
    let mean = both_sum / StrokeStyle::ALL.len() as f64;
    println!("mean over styles: {mean:.4}");
    assert!(mean >= 0.70, "mean over styles {mean:.4} below 0.70");
}

#[test]
fn real_pst900_frame_from_two_percent_scribbles() {
    let Some(dir) = realdata() else { return };
    let rgb = raster::read_rgb8(&dir.join("test140_rgb.png")).unwrap();
    let thermal = raster::read_gray8(&dir.join("test140_thermal8_filled.png")).unwrap();
    let labels = raster::read_labels(&dir.join("test140_label_index.png"), 4).unwrap();
    let (w, h) = labels.size();
    let frame = FrameData {
        celsius: None,
        rgb: Some(rgb),
        thermal: Some(thermal),
        thermal_raw: None,
        depth: None,
        labels: labels.clone(),
        width: w,
        height: h,
    };
    let mut results = Vec::new();
    for seed in 1..=3 {
        let scribbles = forest::protocol_scribbles(&labels, 5, 0.02, seed);
        let annotated = scribbles.pixels().iter().filter(|&&v| v != forest::NOT_ANNOTATED).count();
        assert!(annotated as f64 <= 0.02 * (w * h) as f64);
        let both = miou(&labels, &train_and_predict(&frame, &scribbles, Modalities::Both), 5);
        let rgb = miou(&labels, &train_and_predict(&frame, &scribbles, Modalities::Rgb), 5);
        println!(
            "seed {seed}: {annotated} scribbled px, RGB+T mIoU {:.4} {:?}, RGB {:.4} {:?}",
            both.0, both.1, rgb.0, rgb.1
        );
        results.push((both.0, rgb.0));
    }
    let mean_both = results.iter().map(|r| r.0).sum::<f64>() / results.len() as f64;
    let mean_rgb = results.iter().map(|r| r.1).sum::<f64>() / results.len() as f64;
    println!("mean over seeds: RGB+T {mean_both:.4}, RGB only {mean_rgb:.4}");
    assert!(mean_both >= 0.70, "RGB+T mIoU {mean_both:.4} below the 0.70 goal");
    assert!(mean_both > mean_rgb, "thermal should help: RGB+T {mean_both:.4} vs RGB {mean_rgb:.4}");
}
