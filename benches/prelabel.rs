//! Issue #35: `prelabel`'s time beside the predictor's own time on the same frames. The predictor
//! alone runs on frames decoded beforehand (nothing else on the CPU); the batch run decodes on one
//! thread and stores on another while it predicts. Prints medians of `RUNS` (default 3).
//!
//! `PRELABEL_DS=/tmp/pl PRELABEL_ARCH=forest PRELABEL_WEIGHTS=/tmp/pl.forest cargo bench --bench prelabel`
//! (`PRELABEL_ARCH`: forest, mfnet, pstnet, pstnet-rgb, onnx).

use std::path::PathBuf;
use std::time::Instant;

use rgbt_label::base::jobs::{Cancel, Progress};
use rgbt_label::dataset::Dataset;
use rgbt_label::predict::forest::Classifier;
use rgbt_label::predict::network::{Architecture, LoadOptions, Network};
use rgbt_label::predict::{BatchOptions, FramePredictor, run_batch};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let var = |k: &str| std::env::var(k).ok();
    let (Some(ds), Some(arch), Some(weights)) = (var("PRELABEL_DS"), var("PRELABEL_ARCH"), var("PRELABEL_WEIGHTS"))
    else {
        eprintln!("prelabel bench skipped: set PRELABEL_DS, PRELABEL_ARCH and PRELABEL_WEIGHTS");
        return;
    };
    let runs: usize = var("RUNS").and_then(|r| r.parse().ok()).unwrap_or(3);
    let dataset = Dataset::open(&PathBuf::from(&ds)).expect("dataset opens");
    let weights = PathBuf::from(weights);
    let predictor: Box<dyn FramePredictor> = match arch.as_str() {
        "forest" => Box::new(Classifier::load(&weights).expect("forest loads")),
        name => {
            let architecture = match name {
                "mfnet" => Architecture::Mfnet,
                "pstnet" => Architecture::Pstnet,
                "pstnet-rgb" => Architecture::PstnetRgb,
                _ => Architecture::Onnx,
            };
            Box::new(Network::load(architecture, &weights, &LoadOptions::default()).expect("network loads"))
        }
    };
    let frames: Vec<usize> = (0..dataset.frames().len()).collect();
    let cancel = Cancel::new();
    let (mut alone, mut batch) = (Vec::new(), Vec::new());
    for _ in 0..runs {
        let decoded: Vec<_> = frames.iter().map(|&i| dataset.load_frame(i).expect("frame decodes")).collect();
        let started = Instant::now();
        for frame in &decoded {
            predictor.predict(frame, &cancel).expect("prediction");
        }
        alone.push(started.elapsed().as_secs_f64());
        drop(decoded);
        let options = BatchOptions { overwrite: true, shard: None };
        let started = Instant::now();
        let report = run_batch(&dataset, &frames, "bench", predictor.as_ref(), &options, &cancel, &Progress::default());
        batch.push(started.elapsed().as_secs_f64());
        assert!(report.failed.is_empty() && report.done == frames.len(), "{report:?}");
    }
    let (alone, batch) = (median(alone), median(batch));
    println!(
        "prelabel {arch} on {} frames: predictor alone {alone:.2} s, prelabel {batch:.2} s, ratio {:.3} (medians of {runs})",
        frames.len(),
        batch / alone
    );
}
