//! Unit tests of the dataset layouts: detection, listing, merging by stem.

use super::*;
use crate::base::raster::Plane;

fn touch_png(path: &Path, w: u32, h: u32, kind: &str) {
    fs::create_dir_all(path.parent().unwrap()).unwrap();
    match kind {
        "rgb" => raster::save_rgb8(path, &Plane::filled(w, h, [1, 2, 3])).unwrap(),
        "l8" => raster::save_gray8(path, &Plane::filled(w, h, 1)).unwrap(),
        "l16" => raster::save_gray16(path, &Plane::filled(w, h, 1000)).unwrap(),
        "rgba" => raster::save_rgba8(path, w, h, &vec![9; (w * h * 4) as usize]).unwrap(),
        _ => unreachable!(),
    }
}

#[test]
fn pst_layout_pairs_by_stem_and_warns_about_missing_modalities() {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    for name in ["a", "b"] {
        touch_png(&r.join(format!("train/rgb/{name}.png")), 8, 4, "rgb");
        touch_png(&r.join(format!("train/thermal/{name}.png")), 8, 4, "l8");
    }
    touch_png(&r.join("train/labels/a.png"), 8, 4, "l8");
    touch_png(&r.join("test/rgb/c.png"), 8, 4, "rgb");
    touch_png(&r.join("train/rgb/d.png"), 8, 4, "rgb");
    let d = Dataset::open(r).unwrap();
    assert_eq!(d.format(), Format::Pst900);
    assert_eq!(d.splits(), ["train", "test"]);
    let names: Vec<_> = d.frames().iter().map(|f| format!("{}/{}", f.split, f.name)).collect();
    assert_eq!(names, ["train/a", "train/b", "train/d", "test/c"]);
    assert_eq!(d.warnings(), ["train/d: missing thermal"]);
    assert!(d.frames()[0].labelled && !d.frames()[1].labelled);
    let b = d.load_frame(1).unwrap();
    assert!(b.labels.pixels().iter().all(|&v| v == 0), "unlabelled frame starts as background");
    // A single split folder opens directly.
    let single = Dataset::open(&r.join("train")).unwrap();
    assert_eq!(single.splits(), ["train"]);
    assert_eq!(single.frames().len(), 3);
}

#[test]
fn size_mismatch_names_both_files() {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    touch_png(&r.join("train/rgb/a.png"), 8, 4, "rgb");
    touch_png(&r.join("train/thermal/a.png"), 8, 5, "l8");
    let d = Dataset::open(r).unwrap();
    let err = d.load_frame(0).unwrap_err().to_string();
    assert!(err.contains("rgb/a.png") && err.contains("thermal/a.png") && err.contains("8x5"), "{err}");
    let (problems, _) = d.check_headers();
    assert_eq!(problems.len(), 1, "{problems:?}");
}

#[test]
fn mfnet_layout_reads_splits_and_alpha_thermal() {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    touch_png(&r.join("images/00001D.png"), 6, 4, "rgba");
    touch_png(&r.join("images/00002N.png"), 6, 4, "rgba");
    touch_png(&r.join("labels/00001D.png"), 6, 4, "l8");
    fs::write(r.join("train.txt"), "00001D\n").unwrap();
    fs::write(r.join("test.txt"), "00002N\n00003D\n").unwrap();
    let d = Dataset::open(r).unwrap();
    assert_eq!(d.format(), Format::Mfnet);
    assert_eq!(d.splits(), ["train", "test"]);
    assert_eq!(d.warnings().len(), 1, "{:?}", d.warnings());
    let f = d.load_frame(0).unwrap();
    assert_eq!(f.thermal.unwrap().pixels()[0], 9);
    assert_eq!(d.classes().len(), 9);
}

#[test]
fn file_where_folder_belongs_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    touch_png(&r.join("train/thermal/a.png"), 8, 4, "l8");
    fs::write(r.join("train/rgb"), b"oops").unwrap();
    let err = Dataset::open(r).unwrap_err().to_string();
    assert!(err.contains("train/rgb") && err.contains("should be a folder"), "{err}");
    assert!(matches!(Dataset::open(&r.join("nothing")), Err(DatasetError::Io { .. })));
    let empty = tempfile::tempdir().unwrap();
    assert!(matches!(Dataset::open(empty.path()), Err(DatasetError::UnknownLayout { .. })));
}

#[test]
fn opening_sweeps_temp_files_of_dead_writers() {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    touch_png(&r.join("train/rgb/a.png"), 4, 2, "rgb");
    touch_png(&r.join("train/labels/a.png"), 4, 2, "l8");
    let leftovers =
        [r.join("train/labels/.a.png.4294967290-0badf00d.tmp"), r.join("train/review/.a.json.4294967290-1.tmp")];
    for l in &leftovers {
        fs::create_dir_all(l.parent().unwrap()).unwrap();
        fs::write(l, b"half").unwrap();
    }
    let d = Dataset::open(r).unwrap();
    assert!(leftovers.iter().all(|l| !l.exists()));
    assert_eq!(d.frames().len(), 1);
}

#[test]
fn saving_keeps_the_first_original() {
    let dir = tempfile::tempdir().unwrap();
    let r = dir.path();
    touch_png(&r.join("train/rgb/a.png"), 4, 2, "rgb");
    touch_png(&r.join("train/labels/a.png"), 4, 2, "l8");
    let mut d = Dataset::open(r).unwrap();
    let mut labels = d.load_frame(0).unwrap().labels;
    labels.pixels_mut()[0] = 3;
    d.save_labels(0, &labels).unwrap();
    labels.pixels_mut()[1] = 4;
    d.save_labels(0, &labels).unwrap();
    let orig = raster::read_gray8(&r.join("train/labels_orig/a.png")).unwrap();
    assert!(orig.pixels().iter().all(|&v| v == 1), "original kept, not the first edit");
    let now = raster::read_gray8(&r.join("train/labels/a.png")).unwrap();
    assert_eq!(&now.pixels()[..2], &[3, 4]);
    // Reopening does not list labels_orig as a split.
    assert_eq!(Dataset::open(r).unwrap().splits(), ["train"]);
}
