//! Helpers shared by the integration tests: the real-data folder, fixtures, and the PSTNet
//! deterministic weights and formula input that tests/fixtures/pstnet_reference.py also makes.
#![allow(dead_code)] // the headless build (no `gui` feature) uses a subset

use std::path::{Path, PathBuf};

#[cfg(feature = "gui")]
pub mod gui;
#[cfg(feature = "gui")]
pub mod script;
#[cfg(feature = "gui")]
pub mod xvfb;

use rgbt_label::predict::network::checkpoint::{DType, StateDict, Tensor};

/// `../shared/realdata/<sub>`, or `None` (with the reason printed) where it is absent. Under CI
/// (`CI` set) absent real data is a failure, never a silent skip.
pub fn realdata(sub: &str) -> Option<PathBuf> {
    shared(&Path::new("realdata").join(sub))
}

/// `../shared/<sub>` (e.g. `realcalib/zed2i-lepton35`), or `None` as [`realdata`].
pub fn shared(sub: &Path) -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared").join(sub);
    if dir.exists() {
        Some(dir)
    } else if std::env::var_os("CI").is_some() {
        panic!("{} is absent, and CI is set: the real-data tests must run in CI", dir.display());
    } else {
        println!("skipped: {} is absent", dir.display());
        None
    }
}

/// An MFNet-layout dataset in `dest` from the real frames in `mfnet` (`images/`, and `labels/` when
/// `with_labels`), every frame listed in `test.txt`. Returns the frame names, sorted.
pub fn mfnet_dataset(mfnet: &Path, dest: &Path, with_labels: bool) -> Vec<String> {
    std::fs::create_dir_all(dest.join("images")).unwrap();
    if with_labels {
        std::fs::create_dir_all(dest.join("labels")).unwrap();
    }
    let mut names = Vec::new();
    for e in std::fs::read_dir(mfnet.join("images")).unwrap() {
        let p = e.unwrap().path();
        let file = p.file_name().unwrap().to_owned();
        std::fs::copy(&p, dest.join("images").join(&file)).unwrap();
        if with_labels {
            std::fs::copy(mfnet.join("labels").join(&file), dest.join("labels").join(&file)).unwrap();
        }
        names.push(p.file_stem().unwrap().to_string_lossy().into_owned());
    }
    names.sort();
    std::fs::write(dest.join("test.txt"), names.join("\n")).unwrap();
    names
}

/// Reads a float32 .npy file as `infer --logits` writes it: (header text, values). Checks the
/// magic, version 1.0 and the 64-byte alignment of the data.
pub fn read_npy(path: &Path) -> (String, Vec<f32>) {
    let bytes = std::fs::read(path).unwrap();
    assert!(bytes.starts_with(b"\x93NUMPY\x01\x00"), "{} is not a version 1.0 .npy file", path.display());
    let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    assert_eq!((10 + header_len) % 64, 0, "data of {} is not 64-byte aligned", path.display());
    let header = std::str::from_utf8(&bytes[10..10 + header_len]).unwrap().to_owned();
    let values =
        bytes[10 + header_len..].chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    (header, values)
}

/// Largest |logit difference| between channel-major `logits` of `h x w` and a parity fixture's
/// `positions` / `logits` (as the reference scripts write them).
pub fn max_logit_difference(logits: &[f32], (h, w): (usize, usize), expected: &serde_json::Value) -> f32 {
    let mut worst = 0f32;
    for (pos, want) in expected["positions"].as_array().unwrap().iter().zip(expected["logits"].as_array().unwrap()) {
        let (y, x) = (pos[0].as_u64().unwrap() as usize, pos[1].as_u64().unwrap() as usize);
        for (c, v) in want.as_array().unwrap().iter().enumerate() {
            worst = worst.max((logits[c * h * w + y * w + x] - v.as_f64().unwrap() as f32).abs());
        }
    }
    worst
}

/// tests/fixtures.
pub fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

/// The JSON fixture `name`.
pub fn fixture_json(name: &str) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(fixtures().join(name)).unwrap()).unwrap()
}

/// FNV-1a 64 of `bytes`, as the fixture scripts' `fnv1a`.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xCBF2_9CE4_8422_2325, |hash, &b| (hash ^ u64::from(b)).wrapping_mul(0x100_0000_01B3))
}

/// `uniform` of pstnet_reference.py: n values in [-1, 1) from an integer hash of (i, k).
pub fn uniform(n: usize, k: usize) -> Vec<f64> {
    (0..n)
        .map(|i| {
            let mut x = (i as u32).wrapping_add((k as u32).wrapping_mul(0x9E37_79B9));
            x ^= x >> 16;
            x = x.wrapping_mul(0x7FEB_352D);
            x ^= x >> 15;
            x = x.wrapping_mul(0x846C_A68B);
            x ^= x >> 16;
            f64::from(x) / 2f64.powi(31) - 1.0
        })
        .collect()
}

/// The deterministic PSTNet state dict (`pstnet_rgb` or `pstnet_fusion` of pstnet_keys.json), with
/// the key names torch gives the model (no `module.` prefixes), as pstnet_reference.py fills it.
pub fn pstnet_state_dict(which: &str) -> StateDict {
    let keys = fixture_json("pstnet_keys.json");
    let entries = keys[which].as_array().unwrap();
    let fusion = ["initial_block_enc.", "layers_enc.", "layers_dec.", "output_conv."];
    // BN parameters are recognised by their siblings, as the Python does by module type.
    let names: std::collections::HashSet<&str> = entries.iter().map(|e| e[0].as_str().unwrap()).collect();
    let mut dict = StateDict::default();
    for (k, e) in entries.iter().enumerate() {
        let name = e[0].as_str().unwrap();
        let shape: Vec<usize> = e[1].as_array().unwrap().iter().map(|d| d.as_u64().unwrap() as usize).collect();
        if name.ends_with("num_batches_tracked") {
            continue;
        }
        let n: usize = shape.iter().product();
        let u = uniform(n, k);
        let module = name.rsplit_once('.').map_or("", |(m, _)| m);
        let is_bn = names.contains(format!("{module}.running_mean").as_str());
        let values: Vec<f64> = if name.ends_with("running_var") {
            u.iter().map(|s| 1.0 + 0.2 * s.abs()).collect()
        } else if name.ends_with("running_mean") {
            u.iter().map(|s| 0.05 * s).collect()
        } else if is_bn && name.ends_with("weight") {
            u.iter().map(|s| 1.0 + 0.1 * s).collect()
        } else if shape.len() >= 2 {
            let gain = if fusion.iter().any(|p| name.starts_with(p)) { 1.0 } else { 1.2 };
            let fan_in: usize = shape[1..].iter().product();
            u.iter().map(|s| gain * s * (3.0 / fan_in as f64).sqrt()).collect()
        } else {
            u.iter().map(|s| 0.1 * s).collect()
        };
        let data = values.iter().map(|&v| v as f32).collect();
        dict.insert(name.to_owned(), Tensor { shape, data, dtype: DType::F32 });
    }
    dict
}

/// The formula input of pstnet_reference.py: R, G, B, T 8-bit planes of `h x w`.
pub fn formula_planes(h: usize, w: usize) -> [Vec<u8>; 4] {
    let plane = |f: &dyn Fn(f64, f64) -> f64| -> Vec<u8> {
        (0..h * w).map(|i| (255.0 * f((i % w) as f64, (i / w) as f64)).round() as u8).collect()
    };
    let rgb = |c: usize| {
        plane(&move |x, y| 0.5 + 0.45 * (0.031 * (c + 1) as f64 * x + 0.047 * (3 - c) as f64 * y + c as f64).sin())
    };
    [rgb(0), rgb(1), rgb(2), plane(&|x, y| 0.5 + 0.45 * (0.023 * x + 0.041 * y).cos())]
}

/// The formula frame as RGB and 8-bit thermal PNGs in `dir`; returns their paths.
pub fn write_formula_pngs(dir: &Path, h: usize, w: usize) -> (PathBuf, PathBuf) {
    let [r, g, b, t] = formula_planes(h, w);
    let rgb: Vec<u8> = (0..h * w).flat_map(|i| [r[i], g[i], b[i]]).collect();
    let (rp, tp) = (dir.join("formula_rgb.png"), dir.join("formula_thermal.png"));
    image::RgbImage::from_raw(w as u32, h as u32, rgb).unwrap().save(&rp).unwrap();
    image::GrayImage::from_raw(w as u32, h as u32, t).unwrap().save(&tp).unwrap();
    (rp, tp)
}

/// Writes `dict` as a .safetensors file, each name prefixed as a DataParallel checkpoint would be
/// (`module.`, and `rgb_net.module.` inside the fusion model).
pub fn write_safetensors(path: &Path, dict: &StateDict) {
    let mut header = serde_json::Map::new();
    let mut data: Vec<u8> = Vec::new();
    for name in &dict.order {
        let t = &dict.tensors[name];
        let start = data.len();
        data.extend(t.data.iter().flat_map(|v| v.to_le_bytes()));
        let key = format!("module.{}", name.replacen("rgb_net.", "rgb_net.module.", 1));
        header.insert(key, serde_json::json!({"dtype": "F32", "shape": t.shape, "data_offsets": [start, data.len()]}));
    }
    let mut json = serde_json::to_vec(&serde_json::Value::Object(header)).unwrap();
    while !json.len().is_multiple_of(8) {
        json.push(b' ');
    }
    let mut bytes = (json.len() as u64).to_le_bytes().to_vec();
    bytes.extend(json);
    bytes.extend(data);
    std::fs::write(path, bytes).unwrap();
}
