//! The uncertainty queue end to end (issue #32): `prelabel` stores each frame's uncertainty with its
//! prediction, `rank` lists frames least certain first, and on frames of known difficulty (thermal
//! and colour noise added to some) the least certain frames are the ones the model gets wrong.

use std::path::Path;
use std::process::{Command, Output};

use rgbt_label::base::raster;
use rgbt_label::dataset::Dataset;
use serde_json::Value;

fn rgbt(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rgbt-label")).args(args).output().unwrap()
}

fn ok(o: &Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A frame name as `rank` prints it (`split/name` when the dataset has several splits), bare.
fn bare(frame: &str) -> String {
    frame.rsplit('/').next().unwrap_or(frame).to_owned()
}

/// Spearman's rank correlation (no ties expected).
fn spearman(a: &[f64], b: &[f64]) -> f64 {
    let ranks = |v: &[f64]| {
        let mut order: Vec<usize> = (0..v.len()).collect();
        order.sort_by(|&i, &j| v[i].total_cmp(&v[j]));
        let mut r = vec![0.0; v.len()];
        for (rank, &i) in order.iter().enumerate() {
            r[i] = rank as f64;
        }
        r
    };
    let (ra, rb) = (ranks(a), ranks(b));
    let n = a.len() as f64;
    let d2: f64 = ra.iter().zip(&rb).map(|(x, y)| (x - y).powi(2)).sum();
    1.0 - 6.0 * d2 / (n * (n * n - 1.0))
}

/// Adds strong noise (a fixed pseudo-random sequence) to a frame's colour and thermal images.
fn add_noise(d: &Dataset, i: usize, amount: i32) {
    let f = &d.frames()[i];
    let mut state = 0x9e37_79b9u32.wrapping_add(i as u32);
    let mut noise = move || {
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        (state % (2 * amount as u32 + 1)) as i32 - amount
    };
    let rgb_path = &f.rgb().unwrap();
    let mut rgb = raster::read_rgb8(rgb_path).unwrap();
    for px in rgb.pixels_mut() {
        for c in px.iter_mut() {
            *c = (i32::from(*c) + noise()).clamp(0, 255) as u8;
        }
    }
    raster::save_rgb8(rgb_path, &rgb).unwrap();
    let thermal_path = &f.thermal().unwrap();
    let mut thermal = raster::read_gray8(thermal_path).unwrap();
    for v in thermal.pixels_mut() {
        *v = (i32::from(*v) + noise()).clamp(0, 255) as u8;
    }
    raster::save_gray8(thermal_path, &thermal).unwrap();
}

#[test]
fn the_least_certain_frames_are_the_ones_the_model_gets_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds");
    rgbt_label::dataset::synth::generate(
        &ds,
        &rgbt_label::dataset::synth::SynthOptions { frames: 14, width: 160, height: 96, seed: 9 },
    )
    .unwrap();
    let d = Dataset::open(&ds).unwrap();
    let names: Vec<String> = d.frames().iter().map(|f| f.name.clone()).collect();
    let (teach, rest) = names.split_at(4);
    // Frames of known difficulty: half of the rest get noise, each a different amount.
    let noisy: Vec<&String> = rest.iter().step_by(2).collect();
    for (k, name) in noisy.iter().enumerate() {
        add_noise(&d, d.find(name).unwrap(), 60 + 20 * k as i32);
    }
    let s = ds.to_str().unwrap();
    let model = dir.path().join("m.rgbtrf");
    ok(&rgbt(&["learn", s, "--scribbles", "labels", "--frames", &teach.join(","), "--out", model.to_str().unwrap()]));
    let msg = ok(&rgbt(&[
        "prelabel",
        s,
        "--arch",
        "forest",
        "--weights",
        model.to_str().unwrap(),
        "--frames",
        &rest.join(","),
        "--name",
        "m",
    ]));
    assert!(msg.contains("10 frames predicted"), "{msg}");
    for name in rest {
        let u = d.frames()[d.find(name).unwrap()].uncertainty_path("m");
        assert!(u.exists(), "{} stored with its prediction", u.display());
    }
    let out = rgbt(&["rank", s, "--pred-set", "m", "--by", "margin", "--json"]);
    ok(&out);
    let ranking: Value = serde_json::from_slice(&out.stdout).unwrap();
    let ranked: Vec<(String, f64, f64)> = ranking["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| (bare(r["frame"].as_str().unwrap()), r["margin"].as_f64().unwrap(), r["entropy"].as_f64().unwrap()))
        .collect();
    assert_eq!(ranked.len(), 10, "every predicted frame ranked");
    assert!(ranked.windows(2).all(|w| w[0].1 >= w[1].1), "least certain first: {ranked:?}");
    // Per-frame IoU of the same set.
    let out =
        rgbt(&["eval", s, "--pred-set", "m", "--per-frame", "--json", "--convention", "rtfnet", "--classes", "5"]);
    ok(&out);
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    let iou_of = |name: &str| -> f64 {
        report["per_frame"]
            .as_array()
            .unwrap()
            .iter()
            .find(|f| Path::new(f["prediction"].as_str().unwrap()).file_stem().unwrap() == name)
            .map(|f| f["miou"].as_f64().unwrap())
            .unwrap()
    };
    let ious: Vec<f64> = ranked.iter().map(|r| iou_of(&r.0)).collect();
    let margins: Vec<f64> = ranked.iter().map(|r| r.1).collect();
    let entropies: Vec<f64> = ranked.iter().map(|r| r.2).collect();
    let (rho_margin, rho_entropy) = (spearman(&margins, &ious), spearman(&entropies, &ious));
    println!(
        "uncertainty vs frame mIoU, Spearman: margin {rho_margin:.3}, entropy {rho_entropy:.3}; {ranked:?} {ious:?}"
    );
    assert!(rho_margin < -0.6 && rho_entropy < -0.6, "margin {rho_margin}, entropy {rho_entropy}");
    let first: Vec<&String> = ranked[..noisy.len()].iter().map(|r| &r.0).collect();
    assert!(first.iter().all(|n| noisy.contains(n)), "the noisy frames first: {first:?} (noisy {noisy:?})");

    // Verified frames leave the queue; a set without stored uncertainties says how to get them.
    let top = &ranked[0].0;
    ok(&rgbt(&["workflow", s, top, "verify", "--user", "vera"]));
    let out = rgbt(&["rank", s, "--pred-set", "m", "--json"]);
    let after: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(after["ranked"], 9);
    assert_eq!(after["verified_left_out"], 1);
    for name in rest {
        std::fs::remove_file(d.frames()[d.find(name).unwrap()].uncertainty_path("m")).unwrap();
    }
    let out = rgbt(&["rank", s, "--pred-set", "m"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--overwrite"), "{err}");
    // prelabel leaves verified frames out by default.
    let msg = ok(&rgbt(&["prelabel", s, "--arch", "forest", "--weights", model.to_str().unwrap(), "--name", "all"]));
    assert!(msg.contains("1 verified frame(s) left out"), "{msg}");
    assert!(!d.frames()[d.find(top).unwrap()].prediction_paths("all").0.exists());
}
