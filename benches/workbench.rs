//! Benchmarks of the annotator's hot paths at PST900's 1280x720 (targets in docs/PERFORMANCE.md).

use std::hint::black_box;
use std::path::Path;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use rgbt_label::app::frame_list::FrameList;
use rgbt_label::base::classes::ClassSet;
use rgbt_label::base::raster::{self, Plane};
use rgbt_label::dataset::Dataset;
use rgbt_label::dataset::synth::{SynthOptions, generate, synth_frame};
use rgbt_label::edit::gesture::Gesture;
use rgbt_label::edit::paint::{PaintRule, PixelRect, brush_dab, flood_fill};
use rgbt_label::edit::session::{BrushParams, FrameSession};
use rgbt_label::eval::evaluate::EvalSize;
use rgbt_label::eval::predictions;
use rgbt_label::eval::review::{self, DiffFilter, SortKey};
use rgbt_label::predict::uncertainty::{self, Uncertainty, UncertaintyKey};
use rgbt_label::render::overlay::{OverlayStyle, composite_labels, rgb_to_rgba};
use rgbt_label::render::thermal::{Palette, ThermalStyle, percentile_window, render_gray16};
use rgbt_label::workflow::ops::{self, FrameStatus};
use rgbt_label::workflow::{FrameState, Role};

const W: u32 = 1280;
const H: u32 = 720;

fn painting(c: &mut Criterion) {
    let frame = synth_frame(W, H, 1, 0);
    let mut base = vec![0u8; (W * H * 4) as usize];
    rgb_to_rgba(&frame.rgb, &mut base);
    let colors = ClassSet::pst900().color_table();
    let style = OverlayStyle::default();
    let rule = PaintRule::default();

    c.bench_function("brush dab r16 + overlay update", |b| {
        let mut labels = frame.labels.clone();
        let mut out = base.clone();
        let mut g = Gesture::new(&labels);
        let mut i = 0u32;
        b.iter(|| {
            i = (i + 7) % 1200;
            let rect =
                brush_dab(&mut labels, &mut g, (40.0 + i as f32, 360.0), 16.0, (i % 4 + 1) as u8, &rule).unwrap();
            composite_labels(&base, &labels, &colors, &style, rect, &mut out);
            black_box(&out);
        });
    });

    c.bench_function("stroke of 120 dabs + overlay updates", |b| {
        let data = std::sync::Arc::new(rgbt_label::dataset::FrameData {
            celsius: None,
            rgb: Some(frame.rgb.clone()),
            thermal: None,
            thermal_raw: None,
            depth: None,
            labels: frame.labels.clone(),
            width: W,
            height: H,
        });
        let brush =
            BrushParams { radius: 16.0, class: 2, rule: rule.clone(), layer: rgbt_label::edit::session::Layer::Labels };
        b.iter_batched(
            || (FrameSession::new(0, data.clone()), base.clone()),
            |(mut s, mut out)| {
                s.begin_stroke((100.0, 200.0), &brush);
                for k in 1..120 {
                    // 4 px apart: one dab per step, as a quick drag delivers them.
                    s.continue_stroke((100.0 + k as f32 * 4.0, 200.0 + (k as f32 * 0.1).sin() * 80.0), &brush);
                    if let Some(rect) = s.take_changed() {
                        composite_labels(&base, s.labels(), &colors, &style, rect, &mut out);
                    }
                }
                s.end_stroke();
                black_box((s, out))
            },
            BatchSize::LargeInput,
        );
    });

    // Half the frame is one background region, walled off by a column of class 1.
    let mut walled = Plane::filled(W, H, 0u8);
    for y in 0..H {
        walled.pixels_mut()[(y * W + W / 2) as usize] = 1;
    }
    c.bench_function("flood fill half frame", |b| {
        b.iter_batched(
            || walled.clone(),
            |mut l| {
                let mut g = Gesture::new(&l);
                flood_fill(&mut l, &mut g, (10, 10), 2, &rule);
                black_box(g.finish(&l))
            },
            BatchSize::LargeInput,
        );
    });
    let mut filled = walled.clone();
    let mut g = Gesture::new(&filled);
    flood_fill(&mut filled, &mut g, (10, 10), 2, &rule);
    let edit = g.finish(&filled).unwrap();
    c.bench_function("undo of half-frame fill", |b| {
        let mut l = filled.clone();
        b.iter(|| {
            edit.undo(&mut l);
            edit.redo(&mut l);
            black_box(&l);
        });
    });

    c.bench_function("full overlay composite", |b| {
        let mut out = base.clone();
        b.iter(|| composite_labels(&base, &frame.labels, &colors, &style, PixelRect::full(W, H), black_box(&mut out)));
    });
    let outline = OverlayStyle { outline_only: true, ..style };
    c.bench_function("full overlay composite, outline", |b| {
        let mut out = base.clone();
        b.iter(|| {
            composite_labels(&base, &frame.labels, &colors, &outline, PixelRect::full(W, H), black_box(&mut out))
        });
    });

    c.bench_function("16-bit percentile stretch + palette", |b| {
        let mut out = vec![0u8; (W * H * 4) as usize];
        let style = ThermalStyle { palette: Palette::Ironbow, ..Default::default() };
        b.iter(|| {
            let window = percentile_window(&frame.thermal_raw, 1.0, 99.0).unwrap();
            render_gray16(&frame.thermal_raw, window, &style, &mut out);
            black_box(&out);
        });
    });
}

fn io(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    generate(&root, &SynthOptions { frames: 1, width: W, height: H, seed: 1 }).unwrap();
    let dataset = Dataset::open(&root).unwrap();
    let entry = dataset.frames()[0].clone();
    let mut group = c.benchmark_group("open frame");
    group.sample_size(30);
    group.bench_function("rgb+thermal+raw+depth+labels, parallel decode", |b| {
        b.iter(|| black_box(dataset.load_frame(0).unwrap()))
    });
    group.bench_function("rgb+thermal+raw+labels, sequential PNG decode only", |b| {
        b.iter(|| {
            black_box(raster::read_rgb8(entry.rgb().as_ref().unwrap()).unwrap());
            black_box(raster::read_gray8(entry.thermal().as_ref().unwrap()).unwrap());
            black_box(raster::read_gray16(entry.thermal_raw().as_ref().unwrap()).unwrap());
            black_box(raster::read_labels(&entry.label_path(), 4).unwrap());
        })
    });
    group.bench_function("rgb PNG decode", |b| {
        b.iter(|| black_box(raster::read_rgb8(entry.rgb().as_ref().unwrap()).unwrap()))
    });
    group.finish();

    let big = dir.path().join("big");
    make_index_only_dataset(&big, 10_000);
    let mut group = c.benchmark_group("index");
    group.sample_size(10);
    group.bench_function("open 10,000-frame PST900 dataset", |b| b.iter(|| black_box(Dataset::open(&big).unwrap())));
    group.finish();
    // Issue #35: what walks every frame, at 10,000 frames here and at `SCALE_DS` (a dataset of
    // benches/scale.sh, 100,000 frames) when set.
    let mut sets = vec![("10,000", big.clone())];
    if let Some(ds) = std::env::var_os("SCALE_DS") {
        sets.push(("SCALE_DS", ds.into()));
    }
    let mut group = c.benchmark_group("whole dataset");
    group.sample_size(10);
    for (name, root) in sets {
        let d = Dataset::open(&root).unwrap();
        let statuses = ops::all_status(&d);
        let shown: Vec<Option<FrameStatus>> = statuses.iter().cloned().map(Some).collect();
        let list = FrameList { text: "frame00000".into(), state: Some(FrameState::Submitted), ..Default::default() };
        group.bench_function(format!("frame list filter (name + state), {name} frames"), |b| {
            b.iter(|| {
                let matcher = list.matcher();
                let n = (0..d.frames().len()).filter(|&i| matcher.matches(&d, i, shown[i].as_ref())).count();
                black_box(n)
            })
        });
        group.bench_function(format!("next task (verifier), {name} frames"), |b| {
            b.iter(|| black_box(ops::next_task(&d, &statuses, "ver", Role::Verifier, None, &[])))
        });
        group.bench_function(format!("dashboard, {name} frames"), |b| b.iter(|| black_box(ops::dashboard(&d))));
    }
    // Model review's sort orders over a stored prediction set named `net` (`SCALE_PRED_DS`): the
    // background evaluation (per-frame errors and stored uncertainties, through the index) and the
    // sort itself, which runs whenever the frame list changes.
    if let Some(root) = std::env::var_os("SCALE_PRED_DS") {
        let d = Dataset::open(Path::new(&root)).unwrap();
        let set = predictions::discover(&d).into_iter().find(|s| s.name == "net").expect("a stored set named net");
        group.bench_function("model review: discover stored sets, SCALE_PRED_DS", |b| {
            b.iter(|| black_box(predictions::discover(&d)))
        });
        let evaluate = || {
            let index = d.index_session();
            let errors = predictions::evaluate_set_indexed(&d, &set, EvalSize::default(), index.as_ref());
            let uncertainty: Vec<Option<Uncertainty>> = set
                .files
                .iter()
                .map(|f| f.as_deref().and_then(|f| uncertainty::load_beside(f, index.as_ref()).ok().flatten()))
                .collect();
            (errors, uncertainty)
        };
        // The first evaluation fills the index when it had nothing for this set: timed once here.
        let started = std::time::Instant::now();
        let (errors, uncertainty) = evaluate();
        eprintln!("model review: first evaluation of SCALE_PRED_DS took {:.2} s", started.elapsed().as_secs_f64());
        group.bench_function("model review: errors + uncertainty of a stored set, SCALE_PRED_DS", |b| {
            b.iter(|| black_box(evaluate()))
        });
        let all: Vec<usize> = (0..d.frames().len()).collect();
        let by_uncertainty = |i: usize, key: UncertaintyKey| uncertainty[i].map(|u| u.get(key));
        for (label, sort) in [
            ("worst IoU", SortKey::WorstIou),
            ("least certain (margin)", SortKey::LeastCertain(UncertaintyKey::Margin)),
        ] {
            group.bench_function(format!("model review: sort by {label}, SCALE_PRED_DS"), |b| {
                b.iter(|| {
                    let mut frames = all.clone();
                    review::order_frames(&mut frames, &errors, None, &by_uncertainty, sort, DiffFilter::All);
                    black_box(frames)
                })
            });
        }
    }
    group.finish();
}

/// 10,000 frames x 5 modalities of tiny valid PNGs: opening lists files and never decodes them.
fn make_index_only_dataset(root: &Path, frames: usize) {
    let tiny = root.join("tiny.png");
    std::fs::create_dir_all(root).unwrap();
    raster::save_gray8(&tiny, &Plane::filled(1, 1, 0)).unwrap();
    let bytes = std::fs::read(&tiny).unwrap();
    std::fs::remove_file(&tiny).unwrap();
    for (split, n) in [("train", frames * 2 / 3), ("test", frames - frames * 2 / 3)] {
        for folder in ["rgb", "thermal", "thermal_raw", "depth", "labels"] {
            let d = root.join(split).join(folder);
            std::fs::create_dir_all(&d).unwrap();
            for i in 0..n {
                std::fs::write(d.join(format!("31_bag1a_rect_rgb_frame{i:010}.png")), &bytes).unwrap();
            }
        }
    }
}

criterion_group!(benches, painting, io);
criterion_main!(benches);
