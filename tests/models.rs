//! Networks from published checkpoints against PyTorch: MFNet with its real checkpoint on the real
//! MFNet frames (fixtures made once by tests/fixtures/mfnet_reference.py with PyTorch 2.5).

use std::path::{Path, PathBuf};

use rgbt_label::dataset::FrameData;
use rgbt_label::model::network::{Architecture, Network};
use rgbt_label::raster;
use serde_json::Value;

fn realdata() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/realdata/mfnet");
    if dir.is_dir() {
        Some(dir)
    } else {
        println!("skipped: ../shared/realdata is absent");
        None
    }
}

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

#[test]
fn mfnet_matches_pytorch_on_the_real_frames() {
    let Some(real) = realdata() else { return };
    let net = Network::load(Architecture::Mfnet, &real.join("licence_unclear/MFNet_final_legacy.pth")).unwrap();
    assert_eq!(net.classes, 9);
    let fixture: Value =
        serde_json::from_str(&std::fs::read_to_string(fixtures().join("mfnet_parity.json")).unwrap()).unwrap();
    for (name, expected) in fixture["frames"].as_object().unwrap() {
        let (rgb, thermal) = raster::read_rgbt(&real.join("images").join(name)).unwrap();
        let (w, h) = rgb.size();
        let frame = FrameData {
            rgb: Some(rgb),
            thermal: Some(thermal),
            thermal_raw: None,
            depth: None,
            labels: raster::Labels::filled(w, h, 0),
            width: w,
            height: h,
        };
        let logits = net.run(net.input_of(&frame).unwrap(), 4).unwrap();
        let (nh, nw) = net.input_size;
        let mut worst = 0f32;
        for (pos, want) in expected["positions"].as_array().unwrap().iter().zip(expected["logits"].as_array().unwrap())
        {
            let (y, x) = (pos[0].as_u64().unwrap() as usize, pos[1].as_u64().unwrap() as usize);
            for (c, v) in want.as_array().unwrap().iter().enumerate() {
                let got = logits[c * nh * nw + y * nw + x];
                worst = worst.max((got - v.as_f64().unwrap() as f32).abs());
            }
        }
        let reference = raster::read_labels(&fixtures().join(format!("mfnet_argmax_{name}")), 8).unwrap();
        let prediction = net.predict(&frame).unwrap();
        let agree = prediction.labels.pixels().iter().zip(reference.pixels()).filter(|(a, b)| a == b).count();
        let share = agree as f64 / reference.pixels().len() as f64;
        println!("{name}: max |logit difference| {worst:.2e}, argmax agreement {:.4} %", share * 100.0);
        assert!(worst <= 1e-3, "{name}: logits differ by {worst}");
        assert!(share >= 0.9999, "{name}: argmax agreement {share}");
    }
}

#[test]
fn a_state_dict_with_a_wrong_shape_or_extra_key_is_refused_listing_them() {
    let Some(real) = realdata() else { return };
    use rgbt_label::model::checkpoint;
    let mut dict =
        checkpoint::normalise_keys(checkpoint::read(&real.join("licence_unclear/MFNet_final_legacy.pth")).unwrap());
    let t = dict.tensors.get_mut("conv1_rgb.conv.weight").unwrap();
    t.shape = vec![16, 3, 1, 9];
    let extra = checkpoint::Tensor { shape: vec![2], data: vec![0.0, 0.0], dtype: checkpoint::DType::F32 };
    dict.order.push("extra.weight".into());
    dict.tensors.insert("extra.weight".into(), extra);
    dict.order.retain(|k| k != "conv5_inf.conv3_right.bn.bias");
    dict.tensors.remove("conv5_inf.conv3_right.bn.bias");
    let err = rgbt_label::model::mfnet::build(&dict).unwrap_err();
    assert!(err.contains("missing (1): conv5_inf.conv3_right.bn.bias [18]"), "{err}");
    assert!(err.contains("conv1_rgb.conv.weight: file [16, 3, 1, 9], model [16, 3, 3, 3]"), "{err}");
    assert!(err.contains("unexpected (1): extra.weight [2]"), "{err}");
}

#[test]
fn a_checkpoint_of_another_architecture_is_refused_with_the_names() {
    // The tiny torch-written file is no MFNet: the error says which architecture tensor is missing.
    let err = Network::load(Architecture::Mfnet, &fixtures().join("tiny_zip.pth")).unwrap_err().to_string();
    assert!(err.contains("tiny_zip.pth") && err.contains("decode1.conv.weight"), "{err}");
}
