//! Thermal camera file benchmarks (docs/PERFORMANCE.md), on the real files of
//! `../shared/realdata/thermal16` (skipped with a message where that is absent):
//! - `dji_640x512_raw_and_celsius`: a 640x512 R-JPEG (DJI Zenmuse XT-R, raw little-endian counts)
//!   opened, its frame read (segments, parts, FFF, records) and every pixel converted to °C;
//! - `flir_example_png_raw_and_celsius`: the same for a FLIR R-JPEG whose raw data is a PNG;
//! - `open_1000_files`: opening (indexing) 1,000 R-JPEGs, as a folder of them would be listed;
//!
//! On generated files (always):
//! - `index_folder_of_1000`: `Dataset::open` on a folder of 1,000 generated R-JPEGs (160x120 raw,
//!   640x480 visible): the frame index of a camera folder;
//! - `camera_frame_640x480`: one such frame decoded as the app shows it (visible JPEG, raw,
//!   registration into the visible frame by the PiP tags, 8-bit stretch, °C table).

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use rgbt_label::thermal::{CelsiusTable, ObjectOverrides, ThermalFile};

fn decode_to_celsius(path: &std::path::Path) -> usize {
    let file = ThermalFile::open(path).unwrap();
    let frame = file.read_frame(0).unwrap();
    let model = frame.temperature_model(&ObjectOverrides::default()).unwrap().unwrap();
    let celsius = CelsiusTable::for_frame(&model, &frame.raw).celsius_plane(&frame.raw);
    celsius.pixels().len()
}

fn generated(c: &mut Criterion) {
    let mut g = c.benchmark_group("thermal");
    g.sample_size(10);
    let tmp = tempfile::tempdir().unwrap();
    rgbt_label::thermal::synth::write_camera_folder(tmp.path(), 1000).unwrap();
    g.bench_function("index_folder_of_1000", |b| {
        b.iter(|| black_box(rgbt_label::dataset::Dataset::open(tmp.path()).unwrap().frames().len()))
    });
    let dataset = rgbt_label::dataset::Dataset::open(tmp.path()).unwrap();
    g.sample_size(30);
    g.bench_function("camera_frame_640x480", |b| b.iter(|| black_box(dataset.load_frame(0).unwrap().width)));
    g.finish();
}

fn bench(c: &mut Criterion) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/realdata/thermal16");
    if !dir.is_dir() {
        eprintln!("{} is absent: no thermal file benchmarks", dir.display());
        return;
    }
    let mut g = c.benchmark_group("thermal");
    g.sample_size(30);
    let dji = dir.join("fie_dji_zenmuse_xtr.jpg");
    g.bench_function("dji_640x512_raw_and_celsius", |b| b.iter(|| black_box(decode_to_celsius(&dji))));
    let example = dir.join("fie_flir_example.jpg");
    g.bench_function("flir_example_png_raw_and_celsius", |b| b.iter(|| black_box(decode_to_celsius(&example))));
    let tmp = tempfile::tempdir().unwrap();
    let files: Vec<PathBuf> = (0..1000)
        .map(|i| {
            let p = tmp.path().join(format!("IR_{i:04}.jpg"));
            std::fs::hard_link(dir.join("fie_flir_ax8.jpg"), &p)
                .or_else(|_| std::fs::copy(dir.join("fie_flir_ax8.jpg"), &p).map(|_| ()))
                .unwrap();
            p
        })
        .collect();
    g.sample_size(10);
    g.bench_function("open_1000_files", |b| {
        b.iter(|| black_box(files.iter().filter(|p| ThermalFile::open(p).is_ok()).count()))
    });
    g.finish();
}

criterion_group!(benches, generated, bench);
criterion_main!(benches);
