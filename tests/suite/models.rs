//! Networks against PyTorch, on both backends: MFNet with its real checkpoint on the real MFNet
//! frames (fixtures from tests/fixtures/mfnet_reference.py), PSTNet (RGB stream and RGB-T) with
//! the deterministic weights and formula input of tests/fixtures/pstnet_reference.py (PyTorch 2.5).
//! The ONNX Runtime runs skip, saying so, where libonnxruntime.so is not found; `.ci/run` installs it.
//! Also the preprocessing: Pillow's bilinear resize and OpenCV's Navier-Stokes hole filling, exactly
//! (tests/fixtures/inpaint_reference.py).

use crate::common;

use crate::common::{fixture_json, fixtures};
use rgbt_label::base::raster;
use rgbt_label::dataset::FrameData;
use rgbt_label::predict::network::runtime::{self, BackendChoice};
use rgbt_label::predict::network::{Architecture, InputSpec, LoadOptions, Network};
use rgbt_label::render::inpaint;
use serde_json::Value;

fn realdata() -> Option<std::path::PathBuf> {
    common::realdata("mfnet")
}

/// Tract, and ONNX Runtime where its library is found.
fn backends() -> Vec<LoadOptions> {
    let mut out = vec![LoadOptions { backend: BackendChoice::Tract, threads: 2, ort_library: None }];
    match runtime::ort_environment(None) {
        Ok(_) => out.push(LoadOptions { backend: BackendChoice::Ort, threads: 2, ort_library: None }),
        Err(e) => println!("ONNX Runtime runs skipped: {e}"),
    }
    out
}

/// Largest |logit difference| at the fixture's positions, and the argmax agreement with its PNG.
fn compare(logits: &[f32], size: (usize, usize), expected: &Value, argmax_png: &std::path::Path) -> (f32, f64) {
    let (h, w) = size;
    let worst = common::max_logit_difference(logits, size, expected);
    let classes = logits.len() / (h * w);
    let reference = raster::read_labels(argmax_png, 255).unwrap();
    let agree = (0..h * w)
        .filter(|&i| {
            let best = (0..classes).max_by(|&a, &b| logits[a * h * w + i].total_cmp(&logits[b * h * w + i])).unwrap();
            best as u8 == reference.pixels()[i]
        })
        .count();
    (worst, agree as f64 / (h * w) as f64)
}

#[test]
fn mfnet_matches_pytorch_on_the_real_frames() {
    let Some(real) = realdata() else { return };
    for options in backends() {
        let net =
            Network::load(Architecture::Mfnet, &real.join("licence_unclear/MFNet_final_legacy.pth"), &options).unwrap();
        assert_eq!(net.classes, 9);
        let fixture = fixture_json("mfnet_parity.json");
        for (name, expected) in fixture["frames"].as_object().unwrap() {
            let (rgb, thermal) = raster::read_rgbt(&real.join("images").join(name)).unwrap();
            let (w, h) = rgb.size();
            let frame = FrameData {
                celsius: None,
                rgb: Some(rgb),
                thermal: Some(thermal),
                thermal_raw: None,
                depth: None,
                labels: raster::Labels::filled(w, h, 0),
                width: w,
                height: h,
            };
            let logits = net.run(net.input_of(&frame).unwrap()).unwrap();
            let worst = common::max_logit_difference(&logits, net.input_size, expected);
            let reference = raster::read_labels(&fixtures().join(format!("mfnet_argmax_{name}")), 8).unwrap();
            let prediction = net.predict(&frame).unwrap();
            let agree = prediction.labels.pixels().iter().zip(reference.pixels()).filter(|(a, b)| a == b).count();
            let share = agree as f64 / reference.pixels().len() as f64;
            let backend = net.backend.name();
            println!("{name} ({backend}): max |logit difference| {worst:.2e}, argmax agreement {:.4} %", share * 100.0);
            assert!(worst <= 1e-3, "{name} ({backend}): logits differ by {worst}");
            assert!(share >= 0.9999, "{name} ({backend}): argmax agreement {share}");
        }
    }
}

#[test]
fn a_state_dict_with_a_wrong_shape_or_extra_key_is_refused_listing_them() {
    let Some(real) = realdata() else { return };
    use rgbt_label::predict::network::checkpoint;
    let mut dict =
        checkpoint::normalise_keys(checkpoint::read(&real.join("licence_unclear/MFNet_final_legacy.pth")).unwrap());
    let t = dict.tensors.get_mut("conv1_rgb.conv.weight").unwrap();
    t.shape = vec![16, 3, 1, 9];
    let extra = checkpoint::Tensor { shape: vec![2], data: vec![0.0, 0.0], dtype: checkpoint::DType::F32 };
    dict.order.push("extra.weight".into());
    dict.tensors.insert("extra.weight".into(), extra);
    dict.order.retain(|k| k != "conv5_inf.conv3_right.bn.bias");
    dict.tensors.remove("conv5_inf.conv3_right.bn.bias");
    let err = rgbt_label::predict::network::mfnet::build(&dict).unwrap_err();
    assert!(err.contains("missing (1): conv5_inf.conv3_right.bn.bias [18]"), "{err}");
    assert!(err.contains("conv1_rgb.conv.weight: file [16, 3, 1, 9], model [16, 3, 3, 3]"), "{err}");
    assert!(err.contains("unexpected (1): extra.weight [2]"), "{err}");
}

#[test]
fn a_checkpoint_of_another_architecture_is_refused_with_the_names() {
    // The tiny torch-written file is no MFNet: the error says which architecture tensor is missing.
    let err = Network::load(Architecture::Mfnet, &fixtures().join("tiny_zip.pth"), &LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("tiny_zip.pth") && err.contains("decode1.conv.weight"), "{err}");
}

/// The formula input as network floats: `channels` planes of 360 x 640 in [0, 1].
fn formula_input(channels: usize) -> Vec<f32> {
    let planes = common::formula_planes(360, 640);
    planes[..channels].iter().flat_map(|p| p.iter().map(|&v| f32::from(v) / 255.0)).collect()
}

fn pstnet_parity(which: &str, architecture: Architecture) {
    let dict = rgbt_label::predict::network::checkpoint::normalise_keys(common::pstnet_state_dict(which));
    let (proto, channels) = match architecture {
        Architecture::PstnetRgb => (rgbt_label::predict::network::pstnet::build_rgb(&dict).unwrap().0, 3),
        _ => (rgbt_label::predict::network::pstnet::build_fusion(&dict).unwrap().0, 4),
    };
    let expected = &fixture_json("pstnet_parity.json")[which];
    let input = InputSpec { channels, size: (360, 640), inpaint_thermal: channels == 4 };
    for options in backends() {
        let net = Network::from_proto(architecture, proto.clone(), input, &options).unwrap();
        assert_eq!(net.classes, 5);
        let started = std::time::Instant::now();
        let logits = net.run(formula_input(channels)).unwrap();
        let secs = started.elapsed().as_secs_f32();
        let (worst, share) = compare(&logits, (360, 640), expected, &fixtures().join(format!("{which}_argmax.png")));
        let backend = net.backend.name();
        println!(
            "{which} ({backend}, {secs:.2} s): max |logit difference| {worst:.2e}, argmax agreement {:.4} %",
            share * 100.0
        );
        assert!(worst <= 1e-3, "{which} ({backend}): logits differ by {worst}");
        assert!(share >= 0.9999, "{which} ({backend}): argmax agreement {share}");
    }
}

#[test]
fn pstnet_rgb_stream_matches_pytorch() {
    pstnet_parity("pstnet_rgb", Architecture::PstnetRgb);
}

#[test]
fn pstnet_rgbt_matches_pytorch() {
    pstnet_parity("pstnet_fusion", Architecture::Pstnet);
}

#[test]
fn pstnet_checkpoints_name_the_other_architecture() {
    let rgb = rgbt_label::predict::network::checkpoint::normalise_keys(common::pstnet_state_dict("pstnet_rgb"));
    let err = rgbt_label::predict::network::pstnet::build_fusion(&rgb).unwrap_err();
    assert!(err.contains("output_conv.1.weight is missing") && err.contains("pstnet-rgb"), "{err}");
    let fusion = rgbt_label::predict::network::checkpoint::normalise_keys(common::pstnet_state_dict("pstnet_fusion"));
    let err = rgbt_label::predict::network::pstnet::build_rgb(&fusion).unwrap_err();
    assert!(err.contains("conv_last.weight is missing") && err.contains("--arch pstnet"), "{err}");
    let err = rgbt_label::predict::network::mfnet::build(&fusion).unwrap_err();
    assert!(err.contains("decode1.conv.weight"), "{err}");
}

#[test]
fn pillow_bilinear_resize_is_reproduced_exactly() {
    // Red plane of the formula image at 1280x720, resized as torchvision's Resize does with Pillow.
    let red = &common::formula_planes(720, 1280)[0];
    let expected = &fixture_json("pstnet_parity.json")["pillow_resize_from_1280x720_red"];
    for (size, want) in expected.as_object().unwrap() {
        let (w, h) = size.split_once('x').unwrap();
        let (w, h): (usize, usize) = (w.parse().unwrap(), h.parse().unwrap());
        let got = rgbt_label::predict::network::preprocess::resize_bilinear_u8(red, 1280, 720, w, h);
        let first: Vec<u64> = got[..16].iter().map(|&v| u64::from(v)).collect();
        let want_first: Vec<u64> = want["first_row"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
        assert_eq!(first, want_first, "{size}: first row");
        assert_eq!(format!("{:016x}", common::fnv1a(&got)), want["fnv1a"].as_str().unwrap(), "{size}: every pixel");
    }
}

#[test]
fn telea_inpainting_matches_opencv_and_the_legacy_mode_reproduces_pst900_on_the_real_frame() {
    // test140_thermal8_filled.png is what the PST900 toolkit's fill_thermal wrote:
    // cv2.inpaint(holes, holes == 0, 10, INPAINT_TELEA) with an older OpenCV than 5.1.
    let Some(dir) = common::realdata("pst900") else { return };
    let holes = raster::read_gray8(&dir.join("test140_thermal8_holes.png")).unwrap();
    let golden = raster::read_gray8(&dir.join("test140_thermal8_filled.png")).unwrap();
    let against_golden = |filled: &raster::Gray8| {
        let diffs: Vec<u32> = holes
            .pixels()
            .iter()
            .zip(filled.pixels().iter().zip(golden.pixels()))
            .filter(|(h, _)| **h == 0)
            .map(|(_, (a, b))| u32::from(a.abs_diff(*b)))
            .collect();
        let exact = diffs.iter().filter(|&&d| d == 0).count() as f64 / diffs.len() as f64;
        (exact, f64::from(diffs.iter().sum::<u32>()) / diffs.len() as f64)
    };
    let modern = inpaint::inpaint_telea(&holes, 10);
    assert_like_opencv(&modern, &fixture_json("inpaint_telea.json")["test140"], "Telea on test140");
    let legacy = inpaint::inpaint_telea_with(&holes, 10, inpaint::TeleaEdges::LegacyFirstRowAndColumn);
    let (modern_exact, modern_mae) = against_golden(&modern);
    let (legacy_exact, legacy_mae) = against_golden(&legacy);
    println!(
        "against the toolkit's file over the 22 214 hole pixels: OpenCV 5.1 rule {:.2} % exact, MAE {modern_mae:.3}; \
         legacy rule {:.2} % exact, MAE {legacy_mae:.3}",
        100.0 * modern_exact,
        100.0 * legacy_exact
    );
    // OpenCV 5.1 itself: 95.52 % exact, MAE 3.720 (it fills the first row and column, the old one did not).
    assert!((modern_exact - 0.9552).abs() < 1e-4 && (modern_mae - 3.7202).abs() < 1e-3);
    assert_eq!(legacy, golden, "the legacy rule reproduces the toolkit's file");
}

#[test]
fn telea_inpainting_matches_opencv_on_a_generated_image_in_8_and_16_bits() {
    let expected = fixture_json("inpaint_telea.json");
    let holes = synthetic_holes();
    for radius in [3u32, 10] {
        let want = &expected["synthetic"][radius.to_string()];
        let filled = inpaint::inpaint_telea(&holes, radius);
        assert_like_opencv(&filled, want, &format!("Telea radius {radius}"));
        for (a, b) in holes.pixels().iter().zip(filled.pixels()) {
            assert!(*a == 0 || a == b, "a known pixel changed");
        }
    }
    // 16-bit: the same texture times 257 plus 3, radius 5, filled from the raw values.
    let px16: Vec<u16> = holes.pixels().iter().map(|&v| if v == 0 { 0 } else { u16::from(v) * 257 + 3 }).collect();
    let holes16 = raster::Gray16::from_pixels(holes.width(), holes.height(), px16).unwrap();
    let filled16 = inpaint::inpaint_telea(&holes16, 5);
    let want = &expected["synthetic16"];
    let row = want["row"].as_u64().unwrap() as i64;
    let got_row: Vec<u64> =
        (0..i64::from(filled16.width())).map(|x| u64::from(filled16.get(x, row).unwrap())).collect();
    let want_row: Vec<u64> = want["values"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
    assert_eq!(got_row, want_row, "16-bit row {row}");
    let bytes: Vec<u8> = filled16.pixels().iter().flat_map(|v| v.to_le_bytes()).collect();
    assert_eq!(format!("{:016x}", common::fnv1a(&bytes)), want["fnv1a"].as_str().unwrap(), "16-bit: every pixel");
}

/// tests/fixtures/inpaint_reference.py's `synthetic`: a 97 x 61 texture (values 1..=254) with holes
/// inside, on all four borders and in a corner.
fn synthetic_holes() -> raster::Gray8 {
    let (w, h) = (97i64, 61i64);
    let mut px = Vec::with_capacity((w * h) as usize);
    for y in 0..h {
        for x in 0..w {
            let hole = (x - 40).pow(2) + (y - 30).pow(2) <= 81
                || (x < 5 && (10..20).contains(&y))
                || (y == 0 && (50..60).contains(&x))
                || (x == w - 1 && (20..26).contains(&y))
                || (y == h - 1 && (5..12).contains(&x))
                || (x >= 90 && y >= 55)
                || (x * 31 + y * 17) % 23 == 0;
            px.push(if hole { 0 } else { (1 + (3 * x * x + 17 * y + x * y) % 254) as u8 });
        }
    }
    raster::Gray8::from_pixels(w as u32, h as u32, px).unwrap()
}

/// The filled image against one record of tests/fixtures/inpaint_ns.json (OpenCV 5.1).
fn assert_like_opencv(filled: &raster::Gray8, want: &Value, what: &str) {
    let row = want["row"].as_u64().unwrap() as i64;
    let got_row: Vec<u64> = (0..i64::from(filled.width())).map(|x| u64::from(filled.get(x, row).unwrap())).collect();
    let want_row: Vec<u64> = want["values"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
    assert_eq!(got_row, want_row, "{what}: row {row}");
    assert_eq!(rgbt_label::render::thermal::hole_count(filled) as u64, want["holes_after"].as_u64().unwrap(), "{what}");
    assert_eq!(
        format!("{:016x}", common::fnv1a(filled.pixels())),
        want["fnv1a"].as_str().unwrap(),
        "{what}: every pixel"
    );
}

#[test]
fn navier_stokes_inpainting_matches_opencv_on_a_generated_image() {
    let expected = fixture_json("inpaint_ns.json");
    let holes = synthetic_holes();
    for radius in [3u32, 10] {
        let want = &expected["synthetic"][radius.to_string()];
        assert_eq!(rgbt_label::render::thermal::hole_count(&holes) as u64, want["holes_before"].as_u64().unwrap());
        let filled = rgbt_label::render::inpaint::inpaint_ns(&holes, radius);
        assert_like_opencv(&filled, want, &format!("radius {radius}"));
        // Known pixels are never changed.
        for (a, b) in holes.pixels().iter().zip(filled.pixels()) {
            assert!(*a == 0 || a == b);
        }
    }
}

#[test]
fn navier_stokes_inpainting_matches_opencv_on_the_real_frame_at_network_size() {
    // The reference PSTNet preprocessing: Pillow BILINEAR to 640 x 360, then cv2.inpaint NS, radius 10.
    let Some(dir) = common::realdata("pst900") else { return };
    let holes = raster::read_gray8(&dir.join("test140_thermal8_holes.png")).unwrap();
    let small = rgbt_label::predict::network::preprocess::resize_bilinear_u8(holes.pixels(), 1280, 720, 640, 360);
    let small = raster::Gray8::from_pixels(640, 360, small).unwrap();
    let want = &fixture_json("inpaint_ns.json")["test140_640x360"];
    assert_eq!(rgbt_label::render::thermal::hole_count(&small) as u64, want["holes_before"].as_u64().unwrap());
    assert_like_opencv(&rgbt_label::render::inpaint::inpaint_ns(&small, 10), want, "test140 at 640x360");
}
