//! Promptable segmentation against the reference predictor. The fixtures in tests/fixtures/sam
//! (tests/fixtures/sam_reference.py) are reduced-width Segment Anything and MobileSAM models with
//! deterministic random weights, exported with the official export code, and `SamPredictor`'s
//! outputs for five prompts on the real PST900 frame 140, on RGB and on thermal. Parity: logits
//! to 1e-3, masks identical except at pixels whose reference logit is within 1e-4 of 0 (another
//! runtime's rounding may flip those; how many did is printed).

use crate::common;

use std::path::{Path, PathBuf};

use rgbt_label::base::raster;
use rgbt_label::predict::network::LoadOptions;
use rgbt_label::predict::network::runtime::{self, BackendChoice};
use rgbt_label::predict::segment::source::{self, ThermalRendering};
use rgbt_label::predict::segment::{Embedding, Prompt, SamModel, SegmentError, Segmentation, load_pair};
use rgbt_label::render::thermal::Palette;
use serde_json::Value;
use sha2::Digest;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sam")
}

fn fixture(name: &str) -> PathBuf {
    fixtures().join(name)
}

/// Tract, and ONNX Runtime where its library is found (under CI it must be).
fn backends() -> Vec<LoadOptions> {
    let mut out = vec![LoadOptions { backend: BackendChoice::Tract, threads: 2, ort_library: None }];
    match runtime::ort_environment(None) {
        Ok(_) => out.push(LoadOptions { backend: BackendChoice::Ort, threads: 2, ort_library: None }),
        Err(e) if std::env::var_os("CI").is_some() => panic!("CI is set but ONNX Runtime is absent: {e}"),
        Err(e) => println!("ONNX Runtime runs skipped: {e}"),
    }
    out
}

struct Reference {
    json: Value,
    blob: Vec<f32>,
}

impl Reference {
    fn load() -> Self {
        let json: Value = serde_json::from_slice(&std::fs::read(fixture("sam_parity.json")).unwrap()).unwrap();
        let blob = std::fs::read(fixture("sam_parity.f32")).unwrap();
        let blob = blob.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
        Self { json, blob }
    }

    fn array(&self, entry: &Value) -> &[f32] {
        let offset = entry["offset"].as_u64().unwrap() as usize;
        let len = entry["len"].as_u64().unwrap() as usize;
        &self.blob[offset..offset + len]
    }

    fn prompt(&self, model: &str, source: &str, name: &str) -> &Value {
        &self.json["models"][model][source]["prompts"][name]
    }
}

const PROMPTS: [&str; 5] = ["click_backpack", "click_and_negative", "box_drill", "box_and_click", "refine_backpack"];

fn prompt_of(entry: &Value, previous: Option<&Segmentation>) -> Prompt {
    let points = entry["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p[0].as_f64().unwrap() as f32, p[1].as_f64().unwrap() as f32, p[2].as_i64().unwrap() == 1))
        .collect();
    let rect = entry["box"].as_array().map(|b| {
        let v: Vec<f32> = b.iter().map(|x| x.as_f64().unwrap() as f32).collect();
        [v[0], v[1], v[2], v[3]]
    });
    let previous = entry["refine"].as_str().map(|_| previous.expect("the refined prompt's answer").low_res.clone());
    Prompt { points, rect, previous }
}

fn frame_images() -> Option<(raster::Rgb8, raster::Rgb8)> {
    let dir = common::realdata("pst900")?;
    let rgb = raster::read_rgb8(&dir.join("test140_rgb.png")).unwrap();
    let t8 = raster::read_gray8(&dir.join("test140_thermal8_holes.png")).unwrap();
    let thermal = source::render_agc8(&t8, Palette::WhiteHot).unwrap();
    Some((rgb, thermal))
}

fn max_difference(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    assert!(a.iter().chain(b).all(|v| v.is_finite()), "a value is not finite");
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

/// Every 16th row and column from row 3, column 5, as the fixture samples the logits.
fn sample_logits(s: &Segmentation) -> Vec<f32> {
    let (h, w) = s.frame;
    (3..h).step_by(16).flat_map(|y| (5..w).step_by(16).map(move |x| s.logits[y * w + x])).collect()
}

/// Checks one answer against the reference; returns the largest logit difference.
fn check(answer: &Segmentation, entry: &Value, reference: &Reference, what: &str) -> f32 {
    let score = entry["score"].as_f64().unwrap() as f32;
    assert!((answer.score - score).abs() < 1e-3, "{what}: score {} vs {score}", answer.score);
    let low: Vec<f32> = (0..256)
        .step_by(4)
        .flat_map(|y| (0..256).step_by(4).map(move |x| (y, x)))
        .map(|(y, x)| answer.low_res[y * 256 + x])
        .collect();
    let worst_low = max_difference(&low, reference.array(&entry["low_res_every_4th"]));
    let worst = max_difference(&sample_logits(answer), reference.array(&entry["logits_every_16th"])).max(worst_low);
    assert!(worst < 1e-3, "{what}: logits differ by {worst}");
    // Identical except where the reference logit is within 1e-4 of 0 (runtimes round differently).
    let mut mask: Vec<u8> = answer.logits.iter().map(|&v| u8::from(v > 0.0)).collect();
    let ambiguous: Vec<usize> =
        entry["ambiguous"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as usize).collect();
    let inside: Vec<bool> =
        entry["ambiguous_inside"].as_array().unwrap().iter().map(|v| v.as_i64() == Some(1)).collect();
    let flipped = ambiguous.iter().zip(&inside).filter(|&(&i, &r)| (mask[i] == 1) != r).count();
    for &i in &ambiguous {
        mask[i] = 0;
    }
    let hash: String = sha2::Sha256::digest(&mask).iter().map(|b| format!("{b:02x}")).collect();
    assert_eq!(hash, entry["mask_sha256_unambiguous"].as_str().unwrap(), "{what}: masks differ");
    if flipped > 0 {
        println!("{what}: {flipped} of {} pixels with |logit| < 1e-4 flipped", ambiguous.len());
    }
    worst
}

fn embeddings(model: &SamModel, rgb: &raster::Rgb8, thermal: &raster::Rgb8) -> (Embedding, Embedding) {
    (model.embed(rgb).unwrap(), model.embed(thermal).unwrap())
}

fn check_embedding(e: &Embedding, entry: &Value, reference: &Reference, what: &str) {
    let (c, h, w) = (32, 64, 64);
    assert_eq!(e.values.len(), c * h * w);
    let sampled: Vec<f32> = (0..c)
        .flat_map(|ch| (0..h).step_by(4).flat_map(move |y| (0..w).step_by(4).map(move |x| (ch * h + y) * w + x)))
        .map(|i| e.values[i])
        .collect();
    let worst = max_difference(&sampled, reference.array(&entry["embedding_every_4th"]));
    assert!(worst < 1e-3, "{what}: embedding differs by {worst}");
    assert_eq!(e.resized, (576, 1024));
}

/// Runs every prompt on both images; checks each answer and the fusion of the two.
fn run_parity(model: &SamModel, name: &str, rgb: &raster::Rgb8, thermal: &raster::Rgb8, reference: &Reference) {
    let backend = model.backend().name();
    let (er, et) = embeddings(model, rgb, thermal);
    check_embedding(&er, &reference.json["models"][name]["rgb"], reference, &format!("{name} rgb {backend}"));
    check_embedding(&et, &reference.json["models"][name]["thermal"], reference, &format!("{name} thermal {backend}"));
    let mut worst: f32 = 0.0;
    for (source, e) in [("rgb", &er), ("thermal", &et)] {
        let mut previous: Option<Segmentation> = None;
        for p in PROMPTS {
            let entry = reference.prompt(name, source, p);
            let answer = model.segment(&[e], &prompt_of(entry, previous.as_ref())).unwrap();
            worst = worst.max(check(&answer, entry, reference, &format!("{name} {source} {p} {backend}")));
            if p == "click_backpack" {
                previous = Some(answer);
            }
        }
    }
    // Both: the fused logits are the IoU-weighted mean of the two answers (the upscaling is linear).
    let entry_r = reference.prompt(name, "rgb", "click_and_negative");
    let entry_t = reference.prompt(name, "thermal", "click_and_negative");
    let both = model.segment(&[&er, &et], &prompt_of(entry_r, None)).unwrap();
    let (sr, st) = (entry_r["score"].as_f64().unwrap() as f32, entry_t["score"].as_f64().unwrap() as f32);
    let total = sr.max(0.0) + st.max(0.0);
    // Two negative predicted IoUs weigh the same.
    let (wr, wt) = if total > 0.0 { (sr.max(0.0) / total, st.max(0.0) / total) } else { (0.5, 0.5) };
    let expected: Vec<f32> = reference
        .array(&entry_r["logits_every_16th"])
        .iter()
        .zip(reference.array(&entry_t["logits_every_16th"]))
        .map(|(a, b)| wr * a + wt * b)
        .collect();
    let fused = max_difference(&sample_logits(&both), &expected);
    assert!(fused < 1e-3, "{name} both {backend}: fused logits differ by {fused}");
    assert!((both.score - (wr * sr + wt * st)).abs() < 1e-3);
    println!("{name} on {backend}: largest logit difference {worst:.2e}, fused {fused:.2e}");
}

#[test]
fn sam_and_mobilesam_reproduce_the_reference_predictor_on_frame_140() {
    let Some((rgb, thermal)) = frame_images() else { return };
    let reference = Reference::load();
    for options in backends() {
        for (name, encoder, decoder) in [
            ("sam", "sam_encoder.onnx", "sam_decoder.onnx"),
            ("mobilesam", "mobilesam_encoder.onnx", "mobilesam_decoder.onnx"),
        ] {
            let model = SamModel::load(&fixture(encoder), &fixture(decoder), &options).unwrap();
            run_parity(&model, name, &rgb, &thermal, &reference);
        }
    }
}

#[test]
fn the_in_graph_preprocessing_encoder_and_the_four_mask_decoder_agree_too() {
    let Some((rgb, thermal)) = frame_images() else { return };
    let reference = Reference::load();
    for options in backends() {
        let model =
            SamModel::load(&fixture("sam_encoder_preprocess.onnx"), &fixture("sam_decoder_multi.onnx"), &options)
                .unwrap();
        assert!(model.describe().contains("in-graph preprocessing"), "{}", model.describe());
        assert_eq!(model.decoder_flavour.masks, 4);
        run_parity(&model, "sam", &rgb, &thermal, &reference);
    }
}

/// The committed decoder has the standard export's exact signature; this runs with no real data.
#[test]
fn a_standard_signature_decoder_runs_on_a_generated_image_on_every_backend() {
    let rgb = raster::Rgb8::from_pixels(
        320,
        200,
        (0..320 * 200)
            .map(|i| {
                let (x, y) = (i % 320, i / 320);
                if (100..220).contains(&x) && (50..150).contains(&y) {
                    [220, 40, 40]
                } else {
                    [30, 30, (y % 256) as u8]
                }
            })
            .collect(),
    )
    .unwrap();
    let mut answers = Vec::new();
    for options in backends() {
        let model = SamModel::load(&fixture("sam_encoder.onnx"), &fixture("sam_decoder.onnx"), &options).unwrap();
        let e = model.embed(&rgb).unwrap();
        assert_eq!((e.frame, e.resized), ((200, 320), (640, 1024)));
        let click = Prompt { points: vec![(160.0, 100.0, true)], ..Default::default() };
        let a = model.segment(&[&e], &click).unwrap();
        assert_eq!(a.logits.len(), 320 * 200);
        assert_eq!(a.low_res.len(), 256 * 256);
        assert!(a.score.is_finite() && a.area() > 0 && a.area() < 320 * 200, "area {}", a.area());
        // Refinement feeds the previous low-res logits back and changes the answer.
        let refined = model
            .segment(
                &[&e],
                &Prompt { points: vec![(160.0, 100.0, true)], rect: None, previous: Some(a.low_res.clone()) },
            )
            .unwrap();
        assert_ne!(refined.logits, a.logits);
        answers.push(a);
    }
    if let [tract, ort] = answers.as_slice() {
        assert!(max_difference(&tract.logits, &ort.logits) < 1e-3);
    }
}

fn decoder_proto() -> tract_onnx::pb::ModelProto {
    prost::Message::decode(std::fs::read(fixture("sam_decoder.onnx")).unwrap().as_slice()).unwrap()
}

fn write_proto(dir: &Path, name: &str, proto: &tract_onnx::pb::ModelProto) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, prost::Message::encode_to_vec(proto)).unwrap();
    path
}

#[test]
fn bad_pairs_are_refused_naming_the_file_and_the_mismatch() {
    let options = LoadOptions { backend: BackendChoice::Tract, threads: 1, ort_library: None };
    let dir = tempfile::tempdir().unwrap();
    let (enc, dec) = (fixture("sam_encoder.onnx"), fixture("sam_decoder.onnx"));
    let message = |r: Result<SamModel, SegmentError>| r.map(|_| ()).unwrap_err().to_string();

    // A decoder without an encoder, and the other way round.
    let e = message(load_pair(None, Some(&dec), &options));
    assert!(e.contains("sam_decoder.onnx") && e.contains("needs its image encoder"), "{e}");
    let e = message(load_pair(Some(&enc), None, &options));
    assert!(e.contains("needs its prompt decoder"), "{e}");

    // Swapped files.
    let e = message(SamModel::load(&dec, &enc, &options));
    assert!(e.contains("sam_encoder.onnx") && e.contains("looks like an image encoder"), "{e}");

    // Mismatched embedding sizes: a decoder that takes 256-channel embeddings with a 32-channel encoder.
    let mut wide = decoder_proto();
    let graph = wide.graph.as_mut().unwrap();
    let input = graph.input.iter_mut().find(|i| i.name == "image_embeddings").unwrap();
    if let Some(tract_onnx::pb::type_proto::Value::TensorType(t)) = input.r#type.as_mut().and_then(|t| t.value.as_mut())
    {
        t.shape.as_mut().unwrap().dim[1].value =
            Some(tract_onnx::pb::tensor_shape_proto::dimension::Value::DimValue(256));
    }
    let wide = write_proto(dir.path(), "wide_decoder.onnx", &wide);
    let e = message(SamModel::load(&enc, &wide, &options));
    assert!(
        e.contains("sam_encoder.onnx") && e.contains("1 x 256 x 64 x 64") && e.contains("wide_decoder.onnx"),
        "{e}"
    );

    // A graph with other inputs (SAM 2's decoder takes high-resolution features too).
    let mut other = decoder_proto();
    let graph = other.graph.as_mut().unwrap();
    let mut extra = graph.input[0].clone();
    extra.name = "high_res_feats_0".into();
    graph.input.push(extra);
    let other = write_proto(dir.path(), "sam2_like_decoder.onnx", &other);
    let e = message(SamModel::load(&enc, &other, &options));
    assert!(e.contains("sam2_like_decoder.onnx") && e.contains("has other input(s) high_res_feats_0"), "{e}");

    // Not ONNX at all, a truncated file, a missing file.
    let junk = dir.path().join("junk.onnx");
    std::fs::write(&junk, b"\x08\x07garbage that is not protobuf \xff\xff\xff").unwrap();
    let e = message(SamModel::load(&enc, &junk, &options));
    assert!(e.contains("junk.onnx") && e.contains("not an ONNX model"), "{e}");
    let bytes = std::fs::read(&dec).unwrap();
    let cut = dir.path().join("cut.onnx");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = message(SamModel::load(&enc, &cut, &options));
    assert!(e.contains("cut.onnx"), "{e}");
    let e = message(SamModel::load(&dir.path().join("absent.onnx"), &dec, &options));
    assert!(e.contains("absent.onnx") && e.contains("cannot read"), "{e}");

    // A prompt outside the frame, an empty prompt, a previous mask of the wrong size.
    let model = SamModel::load(&enc, &dec, &options).unwrap();
    let image = raster::Rgb8::from_pixels(64, 48, vec![[90, 90, 90]; 64 * 48]).unwrap();
    let e = model.embed(&image).unwrap();
    let err = |p: Prompt| model.segment(&[&e], &p).unwrap_err().to_string();
    assert!(err(Prompt::default()).contains("at least one point or a box"));
    assert!(
        err(Prompt { points: vec![(70.0, 10.0, true)], ..Default::default() }).contains("outside the 64 x 48 frame")
    );
    assert!(err(Prompt { rect: Some([10.0, 10.0, 5.0, 20.0]), ..Default::default() }).contains("x0 < x1"));
    let wrong = Prompt { points: vec![(10.0, 10.0, true)], rect: None, previous: Some(vec![0.0; 10]) };
    assert!(err(wrong).contains("previous mask has 10 values"));
}

#[test]
fn the_thermal_source_renders_as_displayed() {
    let t8 = raster::Gray8::from_pixels(2, 1, vec![0, 200]).unwrap();
    let frame = rgbt_label::dataset::FrameData::from_rgbt(
        raster::Rgb8::from_pixels(2, 1, vec![[1, 2, 3]; 2]).unwrap(),
        t8,
        raster::Labels::from_pixels(2, 1, vec![0, 0]).unwrap(),
    );
    let grey = source::thermal_image(&frame, ThermalRendering::Agc8 { palette: Palette::WhiteHot }).unwrap();
    assert_eq!(grey.pixels(), &[[0, 0, 0], [200, 200, 200]]);
    let iron = source::thermal_image(&frame, ThermalRendering::Agc8 { palette: Palette::Ironbow }).unwrap();
    assert_eq!(iron.pixels()[0], [0, 0, 0], "holes stay black");
    assert_ne!(iron.pixels()[1], [200, 200, 200]);
}

fn attribute_ints(name: &str, v: &[i64]) -> tract_onnx::pb::AttributeProto {
    tract_onnx::pb::AttributeProto {
        name: name.into(),
        ints: v.to_vec(),
        r#type: tract_onnx::pb::attribute_proto::AttributeType::Ints as i32,
        ..Default::default()
    }
}

/// A value info like `like`'s, renamed, with these dimensions (negative: symbolic).
fn port(like: &tract_onnx::pb::ValueInfoProto, name: &str, dims: &[i64]) -> tract_onnx::pb::ValueInfoProto {
    use tract_onnx::pb::tensor_shape_proto::{Dimension, dimension::Value};
    let mut v = like.clone();
    v.name = name.into();
    if let Some(tract_onnx::pb::type_proto::Value::TensorType(t)) = v.r#type.as_mut().and_then(|t| t.value.as_mut()) {
        t.shape.as_mut().unwrap().dim = dims
            .iter()
            .map(|&d| Dimension {
                value: Some(if d > 0 { Value::DimValue(d) } else { Value::DimParam(format!("d{}", -d)) }),
                ..Default::default()
            })
            .collect();
    }
    v
}

/// A tiny pair built here with the standard decoder's exact inputs and outputs: the encoder
/// averages 16 x 16 blocks of a 32 x 32 input into 4 x 2 x 2 embeddings; the decoder passes
/// `mask_input` through as `low_res_masks` (8 x 8) and returns the mean of `point_coords` as its
/// score, so what the pipeline feeds the decoder can be read back.
fn tiny_pair(dir: &Path) -> (PathBuf, PathBuf) {
    use rgbt_label::predict::network::graph::GraphBuilder;
    let mut g = GraphBuilder::default();
    let pooled = g.node(
        "AveragePool",
        &["input_image"],
        vec![attribute_ints("kernel_shape", &[16, 16]), attribute_ints("strides", &[16, 16])],
    );
    let w = g.constant("w", &[4, 3, 1, 1], vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.5, 0.5, 0.0]);
    g.node("Conv", &[&pooled, &w], Vec::new());
    g.rename_last_output("image_embeddings");
    let encoder = g.finish(("input_image", &[1, 3, 32, 32]), ("image_embeddings", &[1, 4, 2, 2]), "tiny encoder");

    let mut g = GraphBuilder::default();
    g.node("Identity", &["mask_input"], Vec::new());
    g.rename_last_output("low_res_masks");
    let mean = g.node("ReduceMean", &["point_coords"], vec![attribute_ints("axes", &[1, 2])]);
    g.node("Flatten", &[&mean], Vec::new());
    g.rename_last_output("iou_predictions");
    let mut decoder = g.finish(("image_embeddings", &[1, 4, 2, 2]), ("low_res_masks", &[1, 1, 8, 8]), "tiny decoder");
    let graph = decoder.graph.as_mut().unwrap();
    let like = graph.input[0].clone();
    graph.input = vec![
        port(&like, "image_embeddings", &[1, 4, 2, 2]),
        port(&like, "point_coords", &[1, -1, 2]),
        port(&like, "point_labels", &[1, -1]),
        port(&like, "mask_input", &[1, 1, 8, 8]),
        port(&like, "has_mask_input", &[1]),
        port(&like, "orig_im_size", &[2]),
    ];
    graph.output = vec![
        port(&like, "low_res_masks", &[1, 1, 8, 8]),
        port(&like, "iou_predictions", &[1, 1]),
        port(&like, "masks", &[-1, -2, -3, -4]),
    ];
    // The `masks` output the pipeline never reads.
    graph.node.push(tract_onnx::pb::NodeProto {
        op_type: "Identity".into(),
        input: vec!["mask_input".into()],
        output: vec!["masks".into()],
        name: "masks".into(),
        ..Default::default()
    });
    (write_proto(dir, "tiny_encoder.onnx", &encoder), write_proto(dir, "tiny_decoder.onnx", &decoder))
}

#[test]
fn a_tiny_standard_signature_pair_shows_what_the_decoder_is_fed() {
    let dir = tempfile::tempdir().unwrap();
    let (enc, dec) = tiny_pair(dir.path());
    // A 48 x 32 image: resized to 32 x 21 (longest side 32), so x scales by 2/3 and y by 21/32.
    let image = raster::Rgb8::from_pixels(48, 32, vec![[120, 60, 30]; 48 * 32]).unwrap();
    let previous: Vec<f32> = (0..64).map(|i| (i % 8) as f32 - 3.5 + (i / 8) as f32 * 0.25).collect();
    for options in backends() {
        let model = SamModel::load(&enc, &dec, &options).unwrap();
        assert_eq!(model.encoder_flavour, rgbt_label::predict::segment::flavour::EncoderFlavour::Padded { size: 32 });
        assert_eq!(model.decoder_flavour.mask_input, (8, 8));
        let e = model.embed(&image).unwrap();
        assert_eq!((e.frame, e.resized), ((32, 48), (21, 32)));
        // A click plus SAM's padding point (0, 0): mean of (30 * 2/3, 16 * 21/32, 0, 0).
        let click = Prompt { points: vec![(30.0, 16.0, true)], rect: None, previous: Some(previous.clone()) };
        let a = model.segment(&[&e], &click).unwrap();
        let expected = (30.0 * 32.0 / 48.0 + 16.0 * 21.0 / 32.0) / 4.0;
        assert!((a.score - expected).abs() < 1e-5, "{} vs {expected}", a.score);
        // The box replaces the padding point: mean of both corners.
        let boxed = Prompt { points: vec![], rect: Some([6.0, 8.0, 42.0, 24.0]), previous: Some(previous.clone()) };
        let b = model.segment(&[&e], &boxed).unwrap();
        let expected = (6.0 * 32.0 / 48.0 + 8.0 * 21.0 / 32.0 + 42.0 * 32.0 / 48.0 + 24.0 * 21.0 / 32.0) / 4.0;
        assert!((b.score - expected).abs() < 1e-5, "{} vs {expected}", b.score);
        // mask_input comes back as low_res_masks, and the frame logits are its upscaling.
        assert_eq!(a.low_res, previous);
        let up = rgbt_label::predict::segment::transform::upscale_logits(&previous, (8, 8), 32, (21, 32), (32, 48));
        assert_eq!(a.logits, up);
        assert_eq!(a.logits.len(), 48 * 32);
        // Columns left of the ramp's middle are negative, right of it positive.
        assert!(a.logits[16 * 48] < 0.0 && a.logits[16 * 48 + 47] > 0.0);
    }
}

#[test]
fn mutated_decoder_files_are_errors_naming_the_file_never_panics() {
    let options = LoadOptions { backend: BackendChoice::Tract, threads: 1, ort_library: None };
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(fixture("sam_decoder.onnx")).unwrap();
    let path = dir.path().join("mutant_decoder.onnx");
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let mut refused = 0;
    for round in 0..48 {
        let mut m = bytes.clone();
        if round % 4 == 3 {
            m.truncate((next() as usize) % bytes.len());
        } else {
            for _ in 0..1 + round % 5 {
                // The graph's structure (names, shapes) is near the start and the end of the file.
                let at =
                    if next() % 2 == 0 { next() as usize % 4096 } else { bytes.len() - 1 - next() as usize % 4096 };
                m[at] = next() as u8;
            }
        }
        std::fs::write(&path, &m).unwrap();
        let outcome =
            std::panic::catch_unwind(|| SamModel::load(&fixture("sam_encoder.onnx"), &path, &options).map(|_| ()));
        match outcome {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                assert!(e.to_string().contains("mutant_decoder.onnx"), "{e}");
                refused += 1;
            }
            Err(_) => panic!("round {round}: loading a mutated decoder panicked"),
        }
    }
    assert!(refused > 0, "no mutation was refused: the test mutates nothing that matters");
}
