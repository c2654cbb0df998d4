//! The per-user index (issue #35) is never the source of truth: `info` and `status` through a
//! stale index give what they give without one — after frames were added, removed and relabelled
//! behind its back (atomically, as another rgbt-label saves, and in place, as other tools write),
//! and after another user's workflow action — and deleting the index changes nothing but speed.

use std::fs;
use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, SystemTime};

fn rgbt(args: &[&str], index: Option<&Path>) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_rgbt-label"));
    cmd.args(args).env("RGBT_LABEL_INDEX_DEBUG", "1");
    match index {
        Some(dir) => cmd.env("RGBT_LABEL_INDEX_DIR", dir).env_remove("RGBT_LABEL_INDEX"),
        None => cmd.env("RGBT_LABEL_INDEX", "off"),
    };
    let out = cmd.output().expect("binary runs");
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    out
}

/// `info --json` and `status --json`, and the index's counts line of each (empty without one).
fn reports(ds: &Path, index: Option<&Path>) -> (String, String, String) {
    let ds = ds.to_str().unwrap();
    let info = rgbt(&["info", ds, "--json"], index);
    let status = rgbt(&["status", ds, "--json"], index);
    let counts = format!("{}{}", String::from_utf8_lossy(&info.stderr), String::from_utf8_lossy(&status.stderr));
    (String::from_utf8(info.stdout).unwrap(), String::from_utf8(status.stdout).unwrap(), counts)
}

/// Sets every file's and folder's mtime an hour back, as a dataset recorded earlier has.
fn age_all(dir: &Path) {
    let hour_ago = SystemTime::now() - Duration::from_secs(3600);
    for entry in fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            age_all(&path);
        }
        fs::File::open(&path).unwrap().set_modified(hour_ago).unwrap();
    }
    fs::File::open(dir).unwrap().set_modified(hour_ago).unwrap();
}

fn count(counts: &str, key: &str) -> usize {
    counts
        .split(&format!("{key}: "))
        .skip(1)
        .map(|rest| rest.split(|c: char| !c.is_ascii_digit()).next().unwrap().parse::<usize>().unwrap())
        .sum()
}

fn stems(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().trim_end_matches(".png").to_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn a_stale_or_deleted_index_gives_the_answers_of_none() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    let index = tmp.path().join("index");
    let d = ds.to_str().unwrap();
    rgbt(&["synth", d, "--frames", "12", "--width", "40", "--height", "24"], None);
    let train = stems(&ds.join("train/rgb"));
    let test = stems(&ds.join("test/rgb"));
    assert!(train.len() >= 6 && test.len() >= 2, "{train:?} {test:?}");
    for frame in [&train[0], &train[1], &test[0]] {
        rgbt(&["workflow", d, frame, "verify", "--user", "ver"], None);
    }
    rgbt(&["workflow", d, &train[2], "reject", "--user", "ver", "--issue", "other@3,4:1:edge"], None);
    age_all(&ds);

    // A fresh index, then one answered from it: the same reports as none.
    let plain = reports(&ds, None);
    let first = reports(&ds, Some(&index));
    let second = reports(&ds, Some(&index));
    assert_eq!((&first.0, &first.1), (&plain.0, &plain.1));
    assert_eq!((&second.0, &second.1), (&plain.0, &plain.1));
    assert!(count(&first.2, "misses") > 0 && count(&first.2, "hits") == 0, "{}", first.2);
    assert!(
        count(&second.2, "hits") > 12 * 5 && count(&second.2, "misses") == 0 && count(&second.2, "listings_read") == 0,
        "the second run reads nothing the first recorded: {}",
        second.2
    );

    // Behind its back: a frame added and one removed, in every modality.
    let added = format!("{}_copy", train[3]);
    for m in ["rgb", "thermal", "thermal_raw", "depth", "labels"] {
        let folder = ds.join("train").join(m);
        fs::copy(folder.join(format!("{}.png", train[3])), folder.join(format!("{added}.png"))).unwrap();
        fs::remove_file(folder.join(format!("{}.png", train[4]))).unwrap();
    }
    // Relabelled by another rgbt-label (an atomic save: a rename) with a label of another size,
    // and a verified label rewritten in place by another tool (the folder's mtime unchanged).
    let other = ds.join("train/labels").join(format!("{}.png", train[5]));
    fs::copy(ds.join("train/labels").join(format!("{}.png", train[0])), &other).unwrap();
    let small = tmp.path().join("small.png");
    image::GrayImage::from_pixel(8, 8, image::Luma([1])).save(&small).unwrap();
    let tmp_label = ds.join("train/labels").join(".relabel.tmp");
    fs::copy(&small, &tmp_label).unwrap();
    fs::rename(&tmp_label, ds.join("train/labels").join(format!("{}.png", train[1]))).unwrap();
    let in_place = ds.join("test/labels").join(format!("{}.png", test[0]));
    let mut bytes = fs::read(&in_place).unwrap();
    image::GrayImage::from_pixel(40, 24, image::Luma([2])).save(&small).unwrap();
    bytes.clear();
    bytes.extend(fs::read(&small).unwrap());
    fs::write(&in_place, &bytes).unwrap();
    // Another user's workflow action: frame 2 resubmitted.
    rgbt(&["workflow", d, &train[2], "resubmit", "--user", "ann"], None);

    let plain = reports(&ds, None);
    let stale = reports(&ds, Some(&index));
    assert_eq!(stale.0, plain.0, "info through the stale index");
    assert_eq!(stale.1, plain.1, "status through the stale index");
    let info: serde_json::Value = serde_json::from_str(&plain.0).unwrap();
    assert_eq!(info["frames"], 12, "one added, one removed: {}", plain.0);
    assert!(info["problems"].to_string().contains("8x8"), "the relabel of another size shows: {}", plain.0);
    let status: serde_json::Value = serde_json::from_str(&plain.1).unwrap();
    assert_eq!(status["changed_after_verification"], 2, "both verified labels changed: {}", plain.1);
    assert_eq!(status["states"]["relabeled"], 1, "{}", plain.1);
    // The unchanged folders still came from the index.
    assert!(count(&stale.2, "listings_reused") > 0 && count(&stale.2, "hits") > 0, "{}", stale.2);

    // Deleted: the same answers again.
    fs::remove_dir_all(&index).unwrap();
    let rebuilt = reports(&ds, Some(&index));
    assert_eq!((&rebuilt.0, &rebuilt.1), (&plain.0, &plain.1));
    assert!(fs::read_dir(&index).unwrap().count() == 1, "one index file per dataset");
}

#[test]
fn a_damaged_index_is_rebuilt_and_never_read_from_the_dataset() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    let index = tmp.path().join("index");
    let d = ds.to_str().unwrap();
    rgbt(&["synth", d, "--frames", "4", "--width", "16", "--height", "16"], None);
    age_all(&ds);
    let plain = reports(&ds, None);
    reports(&ds, Some(&index));
    let file = fs::read_dir(&index).unwrap().next().unwrap().unwrap().path();
    let len = fs::metadata(&file).unwrap().len();
    for damage in [vec![0xff; 64], fs::read(&file).unwrap()[..len as usize / 2].to_vec(), Vec::new()] {
        fs::write(&file, &damage).unwrap();
        let again = reports(&ds, Some(&index));
        assert_eq!((&again.0, &again.1), (&plain.0, &plain.1));
        assert!(fs::metadata(&file).unwrap().len() > 64, "rewritten whole");
    }
    // Nothing of the index is in the dataset folder.
    let mut found = Vec::new();
    let mut stack = vec![ds.clone()];
    while let Some(dir) = stack.pop() {
        for e in fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "idx") {
                found.push(p);
            }
        }
    }
    assert!(found.is_empty(), "{found:?}");
}

/// `align-check --json` and `rank --json` (frame scores the index keeps), and their counts lines.
fn scores(ds: &Path, index: Option<&Path>) -> (String, String, String) {
    let ds = ds.to_str().unwrap();
    let align = rgbt(&["align-check", ds, "--json"], index);
    let rank = rgbt(&["rank", ds, "--pred-set", "net", "--json", "--verified-too"], index);
    let counts = format!("{}{}", String::from_utf8_lossy(&align.stderr), String::from_utf8_lossy(&rank.stderr));
    (String::from_utf8(align.stdout).unwrap(), String::from_utf8(rank.stdout).unwrap(), counts)
}

#[test]
fn stored_scores_through_a_stale_index_are_the_scores_of_none() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    let index = tmp.path().join("index");
    let d = ds.to_str().unwrap();
    rgbt(&["synth", d, "--frames", "6", "--width", "96", "--height", "64"], None);
    let train = stems(&ds.join("train/rgb"));
    // A stored prediction set with an uncertainty per frame, as `prelabel` writes them.
    let set = ds.join("train/predictions/net");
    fs::create_dir_all(set.join("uncertainty")).unwrap();
    for (k, frame) in train.iter().enumerate() {
        fs::copy(ds.join("train/labels").join(format!("{frame}.png")), set.join(format!("{frame}.png"))).unwrap();
        let u = format!("{{\"margin\": {:.2}, \"entropy\": 0.5}}", 0.1 * k as f64);
        fs::write(set.join("uncertainty").join(format!("{frame}.json")), u).unwrap();
    }
    age_all(&ds);

    let plain = scores(&ds, None);
    let first = scores(&ds, Some(&index));
    let second = scores(&ds, Some(&index));
    assert_eq!((&first.0, &first.1), (&plain.0, &plain.1));
    assert_eq!((&second.0, &second.1), (&plain.0, &plain.1));
    assert!(
        count(&second.2, "misses") == 0 && count(&second.2, "hits") >= 2 * train.len(),
        "the second run computes no score and reads no uncertainty: {}",
        second.2
    );

    // Behind its back: one frame's thermal replaced by another's (atomically), another frame's
    // colour rewritten in place, one uncertainty rewritten in place with the same length.
    let thermal = ds.join("train/thermal");
    let moved = thermal.join(".swap.tmp");
    fs::copy(thermal.join(format!("{}.png", train[1])), &moved).unwrap();
    fs::rename(&moved, thermal.join(format!("{}.png", train[0]))).unwrap();
    let rgb = ds.join("train/rgb").join(format!("{}.png", train[2]));
    let flipped = image::imageops::flip_horizontal(&image::open(&rgb).unwrap().to_rgb8());
    let encoded = tmp.path().join("flipped.png");
    flipped.save(&encoded).unwrap();
    fs::write(&rgb, fs::read(&encoded).unwrap()).unwrap();
    fs::write(set.join("uncertainty").join(format!("{}.json", train[3])), "{\"margin\": 0.90, \"entropy\": 0.5}")
        .unwrap();
    for changed in
        [thermal.join(format!("{}.png", train[0])), rgb, set.join("uncertainty").join(format!("{}.json", train[3]))]
    {
        fs::File::open(&changed).unwrap().set_modified(SystemTime::now() - Duration::from_secs(600)).unwrap();
    }
    let changed = scores(&ds, None);
    assert_ne!(changed.0, plain.0, "the changes show without an index");
    assert_ne!(changed.1, plain.1);
    let stale = scores(&ds, Some(&index));
    assert_eq!((&stale.0, &stale.1), (&changed.0, &changed.1), "through the stale index");
    assert_eq!(count(&stale.2, "misses"), 3, "only the three changed frames computed again: {}", stale.2);
}
