//! Registration benchmarks (docs/PERFORMANCE.md) on the synthetic rig of `align::scene` at the
//! PST900 sizes: RGB 1280x720 (plumb_bob), thermal 640x512 (fisheye; the scene's thermal is half
//! the RGB width):
//! - `rays`: the RGB camera's ray table (once per calibration);
//! - `map`: one frame's map from its depth, rays cached (z-buffer occlusion included);
//! - `apply_u8`, `apply_u16`: the map applied to the 8-bit and the raw 16-bit thermal;
//! - `telea_1280x720`: OpenCV-exact Telea hole filling (radius 10) of the real PST900 frame's
//!   thermal (`../shared/realdata/pst900/test140_thermal8_holes.png`; where that is absent, the
//!   scene's registered thermal with its holes);
//! - `alignment_score`, `edge_masks`: the alignment check's score of one registered frame and the
//!   check pane's two edge masks.
//!
//! Baseline: benches/register_opencv.py does the same steps with OpenCV and numpy in the same
//! session, on the files this bench writes to target/bench-register/.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use rgbt_label::align::{RayTable, RegisterOptions, RegistrationMap, scene, score};
use rgbt_label::base::raster;
use rgbt_label::render::inpaint;

fn bench(c: &mut Criterion) {
    let s = scene::render((1280, 720));
    let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/bench-register");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("calib.json"), s.calib.to_json()).unwrap();
    raster::save_gray16(&out.join("depth.png"), &s.depth).unwrap();
    raster::save_gray8(&out.join("thermal8.png"), &s.thermal8).unwrap();
    raster::save_gray16(&out.join("thermal16.png"), &s.thermal16).unwrap();
    let options = RegisterOptions::default();
    let rays = RayTable::new(&s.calib.rgb);
    let map = RegistrationMap::build(&s.calib, &rays, &s.depth, "depth", &options).unwrap();
    let mut g = c.benchmark_group("register_1280x720");
    g.sample_size(20);
    g.bench_function("rays", |b| b.iter(|| black_box(RayTable::new(&s.calib.rgb))));
    g.bench_function("map", |b| {
        b.iter(|| black_box(RegistrationMap::build(&s.calib, &rays, &s.depth, "depth", &options).unwrap()))
    });
    g.bench_function("apply_u8", |b| b.iter(|| black_box(map.apply_u8(&s.thermal8, "thermal").unwrap())));
    g.bench_function("apply_u16", |b| b.iter(|| black_box(map.apply_u16(&s.thermal16, "thermal").unwrap())));
    g.finish();
    let real = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/realdata/pst900/test140_thermal8_holes.png");
    let holes = match raster::read_gray8(&real) {
        Ok(img) => img,
        Err(e) => {
            eprintln!("telea: {e}; using the scene's registered thermal");
            map.apply_u8(&s.thermal8, "thermal").unwrap()
        }
    };
    raster::save_gray8(&out.join("telea_holes.png"), &holes).unwrap();
    let mut g = c.benchmark_group("inpaint");
    g.sample_size(20);
    g.bench_function("telea_1280x720", |b| b.iter(|| black_box(inpaint::inpaint_telea(&holes, 10))));
    g.finish();
    let registered = map.apply_u8(&s.thermal8, "thermal").unwrap();
    let mut g = c.benchmark_group("alignment_1280x720");
    g.sample_size(20);
    g.bench_function("alignment_score", |b| b.iter(|| black_box(score::alignment_score(&s.rgb, &registered).unwrap())));
    g.bench_function("edge_masks", |b| {
        b.iter(|| black_box((score::edge_mask_rgb(&s.rgb), score::edge_mask_gray(&registered))))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
