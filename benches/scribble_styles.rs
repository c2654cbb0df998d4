//! The scribble-style bench (docs/PERFORMANCE.md, "How other people scribble"): how the pixel forest
//! holds up to annotators who scribble differently. For every frame (the real PST900 frame 140 and
//! the four real MFNet frames from `../shared/realdata/` where present, two generated frames
//! always), style (`predict::forest::strokes`), budget and seed it draws scribbles, trains on them
//! and scores the prediction of the whole frame (mIoU over the classes present in the label or the
//! prediction), with the features chosen by hand (`rgb`, `thermal`, `both` = RGB + thermal moved
//! onto RGB, `unaligned` = RGB + thermal as the dataset has it) and with the features chosen from
//! the scribbles by grouped cross-validation (`auto`, the default of `learn` and the Learn panel).
//!
//! It also writes every frame and scribble image with a manifest to `target/scribble-styles/`, so
//! that `benches/scribble_styles_sklearn.py` runs SciPy + scikit-learn on the very same scribbles
//! and prints the comparison table.
//!
//! ```text
//! cargo bench --no-default-features --bench scribble_styles -- [--frames pst900,mfnet,synth]
//!     [--styles dabs,long,...] [--budgets 0.005,0.015,0.03] [--seeds 3] [--variants rgb,thermal,unaligned,both,auto]
//! cargo bench --no-default-features --bench scribble_styles -- --suggest 10   # next-stroke suggestions vs random
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rgbt_label::base::jobs::Cancel;
use rgbt_label::base::raster::{self, Labels};
use rgbt_label::dataset::FrameData;
use rgbt_label::dataset::synth::synth_frame;
use rgbt_label::eval::metrics::{Confusion, Convention};
use rgbt_label::predict::forest::strokes::{self, StrokeStyle};
use rgbt_label::predict::forest::{
    self, Classifier, FeatureConfig, FeatureStack, ForestParams, Modalities, Quantizer, Samples, features,
};

struct BenchFrame {
    name: String,
    data: FrameData,
    classes: usize,
}

fn frames(wanted: &[String]) -> Vec<BenchFrame> {
    let real = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/realdata");
    let mut out = Vec::new();
    if wanted.iter().any(|w| w == "pst900") {
        let dir = real.join("pst900");
        match (
            raster::read_rgb8(&dir.join("test140_rgb.png")),
            raster::read_gray8(&dir.join("test140_thermal8_filled.png")),
            raster::read_labels(&dir.join("test140_label_index.png"), 4),
        ) {
            (Ok(rgb), Ok(t), Ok(l)) => {
                out.push(BenchFrame { name: "pst900-140".into(), data: FrameData::from_rgbt(rgb, t, l), classes: 5 })
            }
            _ => eprintln!("skipping PST900: {} not readable", dir.display()),
        }
    }
    if wanted.iter().any(|w| w == "mfnet") {
        for name in ["00501D", "01101N", "01200N", "01500D"] {
            let dir = real.join("mfnet");
            match (
                raster::read_rgbt(&dir.join(format!("images/{name}.png"))),
                raster::read_labels(&dir.join(format!("labels/{name}.png")), 8),
            ) {
                (Ok((rgb, t)), Ok(l)) => out.push(BenchFrame {
                    name: format!("mfnet-{name}"),
                    data: FrameData::from_rgbt(rgb, t, l),
                    classes: 9,
                }),
                _ => eprintln!("skipping MFNet {name}: not readable under {}", dir.display()),
            }
        }
    }
    if wanted.iter().any(|w| w == "synth") {
        for index in 0..2 {
            let f = synth_frame(1280, 720, 7, index);
            out.push(BenchFrame {
                name: format!("synth-{index}"),
                data: FrameData::from_rgbt(f.rgb, f.thermal, f.labels),
                classes: 5,
            });
        }
    }
    if wanted.iter().any(|w| w == "ramp") {
        // A thermal image that is only a position code (a smooth ramp across the frame): it lets
        // the trees memorise where the strokes are, and must not make the classifier worse.
        let f = synth_frame(1280, 720, 7, 0);
        let (w, h) = f.labels.size();
        let ramp = (0..w * h).map(|i| (((i % w) * 200 / w) + ((i / w) * 55 / h)) as u8).collect();
        let thermal = raster::Plane::from_pixels(w, h, ramp).expect("ramp size");
        out.push(BenchFrame {
            name: "synth-0-ramp".into(),
            data: FrameData::from_rgbt(f.rgb, thermal, f.labels),
            classes: 5,
        });
    }
    out
}

fn miou(labels: &Labels, prediction: &Labels, classes: usize) -> f64 {
    let mut c = Confusion::new(classes);
    c.accumulate(labels, prediction, None).expect("class ids in range");
    let present: Vec<f64> = c.iou(Convention::Rtfnet).into_iter().filter(|v| !v.is_nan()).collect();
    present.iter().sum::<f64>() / present.len().max(1) as f64
}

struct Args {
    frames: Vec<String>,
    styles: Vec<StrokeStyle>,
    budgets: Vec<f64>,
    seeds: u64,
    variants: Vec<String>,
    /// Strokes of the next-stroke experiment (0: run the style bench instead).
    suggest: usize,
}

fn args() -> Args {
    let mut a = Args {
        frames: vec!["pst900".into(), "mfnet".into(), "synth".into()],
        styles: StrokeStyle::ALL.to_vec(),
        budgets: vec![0.005, 0.015, 0.03],
        seeds: 3,
        variants: ["rgb", "thermal", "unaligned", "both", "auto"].map(String::from).to_vec(),
        suggest: 0,
    };
    let list = |v: Option<String>| v.unwrap_or_default().split(',').map(str::to_owned).collect::<Vec<_>>();
    let mut it = std::env::args().skip(1);
    while let Some(arg) = it.next() {
        match arg.as_str() {
            "--frames" => a.frames = list(it.next()),
            "--styles" => {
                a.styles = list(it.next()).iter().map(|s| s.parse().expect("a style name")).collect();
            }
            "--budgets" => a.budgets = list(it.next()).iter().map(|s| s.parse().expect("a fraction")).collect(),
            "--seeds" => a.seeds = it.next().and_then(|s| s.parse().ok()).expect("a number of seeds"),
            "--variants" => a.variants = list(it.next()),
            "--suggest" => a.suggest = it.next().and_then(|s| s.parse().ok()).expect("a number of strokes"),
            _ => {} // cargo bench passes --bench
        }
    }
    a
}

/// The features of one modality choice, computed once per frame.
struct Computed {
    config: FeatureConfig,
    stack: FeatureStack,
    quantizer: Quantizer,
}

fn train_predict(c: &Computed, s: &strokes::Strokes, classes: usize, auto: bool) -> (Labels, String) {
    let cancel = Cancel::new();
    let names: Vec<String> = (0..classes).map(|i| i.to_string()).collect();
    let params = ForestParams::default();
    let mut samples = Samples::new(c.stack.features());
    samples.add_strokes(&c.stack, s, classes, forest::DEFAULT_MAX_PER_CLASS, 1).expect("sizes agree");
    if auto {
        let model = Classifier::train_selected(
            c.config.clone(),
            c.quantizer.clone(),
            &samples,
            names,
            1,
            &params,
            None,
            &cancel,
        )
        .expect("training");
        let choice = model.info.selection.as_ref().expect("a selection");
        let scores: Vec<String> = choice.candidates.iter().map(|c| format!("{:.3}", c.held_out)).collect();
        let prediction = model.predict_stack(&c.stack, 1, &cancel).expect("prediction").labels;
        (prediction, format!("{} | {}", choice.describe(), scores.join(" ")))
    } else {
        let model = Classifier::train(c.config.clone(), c.quantizer.clone(), &samples, names, 1, &params, &cancel)
            .expect("training");
        (model.predict_stack(&c.stack, 1, &cancel).expect("prediction").labels, String::new())
    }
}

/// The next-stroke experiment: from a few clicks (one per object piece and some background), `k`
/// strokes drawn where `suggest::next_stroke` points against `k` strokes at random unscribbled
/// places; each stroke is a 20 px line of the 5 px pen in the true class of its point (the
/// simulated annotator paints what is there), and the forest retrains after each.
fn suggestion_experiment(args: &Args) {
    use rand::{Rng as _, SeedableRng};
    let cancel = Cancel::new();
    let k = args.suggest;
    let mut curves: BTreeMap<&str, Vec<Vec<f64>>> = BTreeMap::new();
    for frame in frames(&args.frames) {
        let config = FeatureConfig::default();
        let (stack, quantizer) = features::compute(&frame.data, &config, None, &cancel).expect("features");
        let c = Computed { config, stack, quantizer };
        let labels = &frame.data.labels;
        let (w, h) = labels.size();
        for seed in 1..=args.seeds {
            for mode in ["suggested", "random"] {
                let mut s = strokes::draw(labels, frame.classes, StrokeStyle::Clicks, 0.0005, seed);
                let mut rng = rand::rngs::SmallRng::seed_from_u64(seed * 7919);
                let mut curve = Vec::new();
                for step in 0..=k {
                    let cancel = Cancel::new();
                    let names: Vec<String> = (0..frame.classes).map(|i| i.to_string()).collect();
                    let mut samples = Samples::new(c.stack.features());
                    samples.add_strokes(&c.stack, &s, frame.classes, forest::DEFAULT_MAX_PER_CLASS, 1).expect("sizes");
                    let model = Classifier::train(
                        c.config.clone(),
                        c.quantizer.clone(),
                        &samples,
                        names,
                        1,
                        &ForestParams::default(),
                        &cancel,
                    )
                    .expect("training");
                    let prediction = model.predict_stack(&c.stack, 1, &cancel).expect("prediction");
                    curve.push(miou(labels, &prediction.labels, frame.classes));
                    if step == k {
                        break;
                    }
                    let suggested = (mode == "suggested")
                        .then(|| forest::suggest::next_stroke(&prediction, &s.map))
                        .flatten()
                        .map(|p| (p.x, p.y));
                    let at = suggested.unwrap_or_else(|| {
                        loop {
                            let (x, y) = (rng.random_range(0..w), rng.random_range(0..h));
                            if s.map.pixels()[(y * w + x) as usize] == forest::NOT_ANNOTATED {
                                break (x, y);
                            }
                        }
                    });
                    strokes::add_stroke(&mut s, labels, at, seed * 1000 + step as u64);
                }
                eprintln!(
                    "{:<16} seed {seed} {mode:<9}: {}",
                    frame.name,
                    curve.iter().map(|v| format!("{v:.3}")).collect::<Vec<_>>().join(" ")
                );
                curves.entry(mode).or_default().push(curve);
            }
        }
    }
    println!("\nmean mIoU after k strokes (frames x seeds: {}):", curves.get("random").map_or(0, Vec::len));
    let steps: Vec<usize> = [0, 1, 2, 3, 5, k / 2, k]
        .into_iter()
        .filter(|&s| s <= k)
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    println!("| strokes | {} |", steps.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(" | "));
    for (mode, list) in &curves {
        let cells: Vec<String> = steps
            .iter()
            .map(|&i| format!("{:.4}", list.iter().map(|c| c[i]).sum::<f64>() / list.len() as f64))
            .collect();
        println!("| {mode} | {} |", cells.join(" | "));
    }
}

fn main() {
    let args = args();
    if args.suggest > 0 {
        suggestion_experiment(&args);
        return;
    }
    let out_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/scribble-styles");
    std::fs::create_dir_all(&out_dir).expect("output folder");
    let cancel = Cancel::new();
    let mut manifest_frames = Vec::new();
    let mut runs = Vec::new();
    // (style, variant) -> per-frame means; printed at the end.
    let mut table: BTreeMap<(String, String), Vec<f64>> = BTreeMap::new();
    let started = Instant::now();
    for frame in frames(&args.frames) {
        let dir = out_dir.join(&frame.name);
        std::fs::create_dir_all(&dir).expect("frame folder");
        let (rgb, thermal, labels) = (dir.join("rgb.png"), dir.join("thermal.png"), dir.join("labels.png"));
        raster::save_rgb8(&rgb, frame.data.rgb.as_ref().expect("rgb")).expect("write rgb");
        raster::save_gray8(&thermal, frame.data.thermal.as_ref().expect("thermal")).expect("write thermal");
        raster::save_labels(&labels, &frame.data.labels).expect("write labels");
        manifest_frames.push(serde_json::json!({
            "name": frame.name, "classes": frame.classes,
            "rgb": rgb, "thermal": thermal, "labels": labels,
        }));
        let mut computed: BTreeMap<&str, Computed> = BTreeMap::new();
        for (name, modalities, align_thermal) in [
            ("rgb", Modalities::Rgb, true),
            ("thermal", Modalities::Thermal, true),
            ("both", Modalities::Both, true),
            ("unaligned", Modalities::Both, false),
        ] {
            if !args.variants.iter().any(|v| v == name || (v == "auto" && name == "both")) {
                continue;
            }
            let config = FeatureConfig { modalities, align_thermal, ..FeatureConfig::default() };
            if name == "both" {
                let (_, shift) = features::input_channels_aligned(&frame.data, &config).expect("channels");
                eprintln!("{}: thermal moved by {shift:?} onto RGB", frame.name);
            }
            let (stack, quantizer) = features::compute(&frame.data, &config, None, &cancel).expect("features");
            if std::env::var_os("RGBT_BENCH_DUMP").is_some() {
                std::fs::write(dir.join(format!("features_{name}.u8")), stack.data()).expect("dump");
            }
            computed.insert(name, Computed { config, stack, quantizer });
        }
        for &style in &args.styles {
            for &budget in &args.budgets {
                for seed in 1..=args.seeds {
                    let s = strokes::draw(&frame.data.labels, frame.classes, style, budget, seed);
                    let file: PathBuf = dir.join(format!("{}_{budget}_{seed}.png", style.name()));
                    raster::save_labels(&file, &s.map).expect("write scribbles");
                    let ids_file = dir.join(format!("{}_{budget}_{seed}_ids.png", style.name()));
                    raster::save_gray16(&ids_file, &s.ids).expect("write stroke ids");
                    let annotated = s.map.pixels().iter().filter(|&&v| v != forest::NOT_ANNOTATED).count();
                    let mut result = serde_json::json!({
                        "frame": frame.name, "style": style.name(), "budget": budget, "seed": seed,
                        "scribbles": file, "ids": ids_file, "annotated": annotated, "strokes": s.count,
                    });
                    let mut line = format!(
                        "{:<16} {:<10} {budget:<6} seed {seed}: {:>6} px {:>3} strokes",
                        frame.name,
                        style.name(),
                        annotated,
                        s.count
                    );
                    for variant in &args.variants {
                        let (c, auto) = match variant.as_str() {
                            "auto" => (&computed["both"], true),
                            v => (&computed[v], false),
                        };
                        let t0 = Instant::now();
                        let (prediction, chosen) = train_predict(c, &s, frame.classes, auto);
                        let score = miou(&frame.data.labels, &prediction, frame.classes);
                        line += &format!("  {variant} {score:.4}");
                        if auto {
                            line += &format!(" [{chosen}, {:.0} ms]", t0.elapsed().as_secs_f64() * 1000.0);
                            result["auto_choice"] = chosen.into();
                        }
                        result[variant.as_str()] = score.into();
                        table.entry((style.name().to_owned(), variant.clone())).or_default().push(score);
                    }
                    eprintln!("{line}");
                    runs.push(result);
                }
            }
        }
    }
    let manifest = serde_json::json!({ "frames": manifest_frames, "runs": runs });
    let manifest_path = out_dir.join("manifest.json");
    std::fs::write(&manifest_path, serde_json::to_vec_pretty(&manifest).expect("json")).expect("write manifest");
    println!("\nmean mIoU over frames, budgets and seeds ({:.0} s):", started.elapsed().as_secs_f64());
    print!("| style |");
    for v in &args.variants {
        print!(" {v} |");
    }
    println!();
    for style in &args.styles {
        print!("| {} |", style.name());
        for v in &args.variants {
            let s = &table[&(style.name().to_owned(), v.clone())];
            print!(" {:.4} |", s.iter().sum::<f64>() / s.len() as f64);
        }
        println!();
    }
    println!("manifest for benches/scribble_styles_sklearn.py: {}", manifest_path.display());
}
