//! Files other tools wrote (`../shared/realformats`, issue #34), each imported and judged against the
//! real library's own decoding (the interchange venv): labelme's examples of every shape type
//! (instance, bbox, primitives with circle / line / point / mask, the tutorial with embedded image
//! data) and labelme files saved in another folder with Windows separators (`..\images\x.jpg`), as
//! labelme's `shapes_to_label` draws them; the COCO API's 734 compressed RLEs and Datumaro's COCO
//! assets as pycocotools decodes them, COCO files with absolute `file_name`s (Label Studio) and
//! Roboflow's layout; a real CVAT mask export by its labelmap colours; VOC without a labelmap by VOC's
//! colours; Datumaro items without an image size. What is not segmentation (a COCO results or
//! panoptic file, a classification-only Datumaro set, box-only images) is refused or skipped with the
//! reason.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use rgbt_label::base::raster;

fn dir() -> Option<PathBuf> {
    crate::common::shared(Path::new("realformats"))
}

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rgbt-label")).args(args).output().unwrap()
}

fn ok(args: &[&str]) -> String {
    let out = run(args);
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{args:?}: {text}");
    text
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

const NAMES: [&str; 3] = ["2011_000003", "2011_000006", "2011_000025"];

/// A dataset whose frames are the labelme examples' images (RGB only, at their sizes).
fn dataset_of_examples(examples: &Path, ds: &Path) {
    let rgb = ds.join("train/rgb");
    std::fs::create_dir_all(&rgb).unwrap();
    for name in NAMES {
        let img = image::open(examples.join(format!("{name}.jpg"))).unwrap().into_rgb8();
        img.save(rgb.join(format!("{name}.png"))).unwrap();
    }
}

/// Every class the examples use, onto the dataset's ids (labelme's `__ignore__` to background).
const MAP: &str = r#"{"__ignore__": 0, "person": 4, "bottle": 1, "chair": 2, "sofa": 3, "bus": 2, "car": 3}"#;

fn labels(ds: &Path, name: &str) -> Vec<u8> {
    raster::read_labels(&ds.join(format!("train/labels/{name}.png")), 255).unwrap().pixels().to_vec()
}

#[test]
fn labelme_files_saved_beside_their_images_in_another_folder_import_as_labelme_draws_them() {
    let Some(real) = dir() else { return };
    let examples = real.join("labelme_examples/semantic_segmentation");
    let tmp = tempfile::tempdir().unwrap();
    // As labelme saves with "Save to a different folder" on Windows: annotations/ and images/ side
    // by side, imagePath "..\images\x.jpg".
    let src = tmp.path().join("export");
    std::fs::create_dir_all(src.join("annotations")).unwrap();
    std::fs::create_dir_all(src.join("images")).unwrap();
    for name in NAMES {
        let mut json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(examples.join(format!("{name}.json"))).unwrap()).unwrap();
        json["imagePath"] = format!("..\\images\\{name}.jpg").into();
        if name == "2011_000025" {
            // No size in the file: it comes from the image's header.
            json.as_object_mut().unwrap().remove("imageWidth");
            json.as_object_mut().unwrap().remove("imageHeight");
        }
        std::fs::write(src.join(format!("annotations/{name}.json")), json.to_string()).unwrap();
        std::fs::copy(examples.join(format!("{name}.jpg")), src.join(format!("images/{name}.jpg"))).unwrap();
    }
    let ds = tmp.path().join("ds");
    dataset_of_examples(&examples, &ds);
    let map = tmp.path().join("map.json");
    std::fs::write(&map, MAP).unwrap();
    let text = ok(&["import", s(&src), s(&ds), "--format", "labelme", "--map", s(&map)]);
    assert!(text.contains("wrote 3 frame(s)") && !text.contains("leaves"), "{text}");
    // A path that leaves the folder the user named is still refused.
    let outside = tmp.path().join("outside");
    std::fs::create_dir_all(&outside).unwrap();
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(examples.join("2011_000003.json")).unwrap()).unwrap();
    json["imagePath"] = "..\\..\\images\\2011_000003.jpg".into();
    std::fs::write(outside.join("x.json"), json.to_string()).unwrap();
    let out = run(&["import", s(&outside), s(&ds), "--format", "labelme", "--map", s(&map), "--dry-run"]);
    let said = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(said.contains("leaves the folder imported"), "{said}");
    // labelme's own drawing of the same files.
    let Some(py) = std::env::var_os("RGBT_INTERCHANGE_PYTHON").map(PathBuf::from) else {
        assert!(std::env::var_os("CI").is_none(), "RGBT_INTERCHANGE_PYTHON is not set under CI");
        println!("skipped the comparison with labelme: RGBT_INTERCHANGE_PYTHON is not set");
        return;
    };
    // The judge needs the size in every file: give it back for the one without.
    let judged = tmp.path().join("judged");
    std::fs::create_dir_all(&judged).unwrap();
    for name in NAMES {
        std::fs::copy(examples.join(format!("{name}.json")), judged.join(format!("{name}.json"))).unwrap();
    }
    let expected = tmp.path().join("expected");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/interchange/judge.py");
    let out = Command::new(py).arg(script).args(["real-labelme", s(&judged), s(&expected), s(&map)]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for name in NAMES {
        let want = raster::read_gray8(&expected.join(format!("{name}.png"))).unwrap();
        assert_eq!(labels(&ds, name), want.pixels(), "{name}: pixel for pixel as labelme draws it");
    }
}

#[test]
fn coco_file_names_that_are_absolute_paths_match_by_name() {
    let Some(real) = dir() else { return };
    let examples = real.join("labelme_examples/semantic_segmentation");
    let coco = real.join("labelme_examples/labelme2coco/annotations.json");
    let tmp = tempfile::tempdir().unwrap();
    let map = tmp.path().join("map.json");
    std::fs::write(&map, r#"{"_background_": 0, "person": 4, "bottle": 1, "chair": 2, "sofa": 3, "bus": 2, "car": 3}"#)
        .unwrap();
    let relative = tmp.path().join("relative");
    dataset_of_examples(&examples, &relative);
    ok(&["import", s(&coco), s(&relative), "--format", "coco", "--map", s(&map)]);
    // The same file with Label Studio's absolute file names.
    let mut json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&coco).unwrap()).unwrap();
    for image in json["images"].as_array_mut().unwrap() {
        let name = image["file_name"].as_str().unwrap().rsplit('/').next().unwrap().to_owned();
        image["file_name"] = format!("/data/upload/1/{name}").into();
    }
    let absolute_file = tmp.path().join("absolute.json");
    std::fs::write(&absolute_file, json.to_string()).unwrap();
    let absolute = tmp.path().join("absolute");
    dataset_of_examples(&examples, &absolute);
    let text = ok(&["import", s(&absolute_file), s(&absolute), "--format", "coco", "--map", s(&map)]);
    assert!(text.contains("wrote 3 frame(s)"), "{text}");
    for name in NAMES {
        assert_eq!(labels(&absolute, name), labels(&relative, name), "{name}");
    }
}

#[test]
fn datumaro_items_without_an_image_size_take_the_dataset_frames() {
    let Some(real) = dir() else { return };
    let examples = real.join("labelme_examples/semantic_segmentation");
    // Datumaro 1.13's own export of the labelme examples: items without an image size (Datumaro
    // writes none for an image it did not open).
    let written = real.join("datumaro_written/labelme_semantic_datumaro");
    let tmp = tempfile::tempdir().unwrap();
    let map = tmp.path().join("map.json");
    std::fs::write(&map, MAP).unwrap();
    let unsized_ds = tmp.path().join("unsized");
    dataset_of_examples(&examples, &unsized_ds);
    let text = ok(&["import", s(&written), s(&unsized_ds), "--format", "datumaro", "--map", s(&map)]);
    assert!(text.contains("wrote 3 frame(s)") && !text.contains("no image size"), "{text}");
    // The same export with each item's size written in: the same labels.
    let sized_src = tmp.path().join("sized-src");
    std::fs::create_dir_all(sized_src.join("annotations")).unwrap();
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(written.join("annotations/default.json")).unwrap()).unwrap();
    for item in json["items"].as_array_mut().unwrap() {
        let name = item["id"].as_str().unwrap().to_owned();
        let (w, h) = image::image_dimensions(examples.join(format!("{name}.jpg"))).unwrap();
        item["image"]["size"] = serde_json::json!([h, w]);
    }
    std::fs::write(sized_src.join("annotations/default.json"), json.to_string()).unwrap();
    let sized = tmp.path().join("sized");
    dataset_of_examples(&examples, &sized);
    ok(&["import", s(&sized_src), s(&sized), "--format", "datumaro", "--map", s(&map)]);
    for name in NAMES {
        let got = labels(&unsized_ds, name);
        assert_eq!(got, labels(&sized, name), "{name}");
        assert!(got.iter().any(|&v| v != 0), "{name}: something was drawn");
    }
    // A size that is not the frame's is refused before anything is drawn.
    json["items"][0]["image"]["size"] = serde_json::json!([65535, 65535]);
    std::fs::write(sized_src.join("annotations/default.json"), json.to_string()).unwrap();
    let text = ok(&["import", s(&sized_src), s(&sized), "--format", "datumaro", "--map", s(&map), "--dry-run"]);
    assert!(text.contains("the labels are 65535x65535 but the frame is 500x338"), "{text}");
}

/// A dataset of blank RGB frames of these names and sizes.
fn dataset_of(ds: &Path, frames: &[(String, u32, u32)]) {
    let rgb = ds.join("train/rgb");
    std::fs::create_dir_all(&rgb).unwrap();
    for (name, w, h) in frames {
        raster::save_rgb8(&rgb.join(format!("{name}.png")), &raster::Plane::filled(*w, *h, [60u8, 60, 60])).unwrap();
    }
}

/// The interchange venv's python, or `None` (the comparison skipped, not under CI).
fn judge_python(what: &str) -> Option<PathBuf> {
    let py = std::env::var_os("RGBT_INTERCHANGE_PYTHON").map(PathBuf::from);
    if py.is_none() {
        assert!(std::env::var_os("CI").is_none(), "RGBT_INTERCHANGE_PYTHON is not set under CI");
        println!("skipped the comparison with {what}: RGBT_INTERCHANGE_PYTHON is not set");
    }
    py
}

/// Runs tests/interchange/judge.py `command` with `args` in the interchange venv.
fn judge(py: &Path, command: &str, args: &[&Path]) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/interchange/judge.py");
    let out = Command::new(py).arg(script).arg(command).args(args).output().unwrap();
    assert!(out.status.success(), "judge.py {command}: {}", String::from_utf8_lossy(&out.stderr));
}

/// Every expected class-id PNG in `expected` equals the import's label file of that frame; returns
/// how many frames were compared.
fn same_as_expected(ds: &Path, expected: &Path) -> usize {
    let mut compared = 0;
    for entry in std::fs::read_dir(expected).unwrap().flatten() {
        let name = entry.path().file_stem().unwrap().to_string_lossy().into_owned();
        let want = raster::read_gray8(&entry.path()).unwrap();
        assert_eq!(labels(ds, &name), want.pixels(), "{name}: pixel for pixel as the real library draws it");
        compared += 1;
    }
    compared
}

#[test]
fn labelme_examples_of_every_shape_type_import_as_labelme_draws_them() {
    let Some(real) = dir() else { return };
    let base = real.join("labelme_examples");
    let tmp = tempfile::tempdir().unwrap();
    let py = judge_python("labelme");
    // (folder, class map): every label each example uses.
    let cases = [
        ("instance_segmentation", MAP.to_owned()),
        ("bbox_detection", MAP.to_owned()),
        (
            "primitives",
            r#"{"circle": 1, "line": 2, "line_strip": 3, "octagon": 4, "point": 1, "polygon": 2, "rectangle": 3}"#
                .to_owned(),
        ),
        (
            "tutorial",
            r#"{"highland_6539_self_stick_notes": 1, "kong_air_dog_squeakair_tennis_ball": 2, "mead_index_cards": 3, "shelf": 4}"#
                .to_owned(),
        ),
    ];
    for (folder, map_text) in cases {
        let src = base.join(folder);
        let frames: Vec<(String, u32, u32)> = std::fs::read_dir(&src)
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "json"))
            .map(|p| {
                let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
                let size = |k: &str| v[k].as_u64().unwrap() as u32;
                (p.file_stem().unwrap().to_string_lossy().into_owned(), size("imageWidth"), size("imageHeight"))
            })
            .collect();
        let ds = tmp.path().join(folder);
        dataset_of(&ds, &frames);
        let map = tmp.path().join(format!("{folder}.json"));
        std::fs::write(&map, &map_text).unwrap();
        let text = ok(&["import", s(&src), s(&ds), "--format", "labelme", "--map", s(&map)]);
        assert!(text.contains(&format!("wrote {} frame(s)", frames.len())), "{folder}: {text}");
        for (name, _, _) in &frames {
            assert!(labels(&ds, name).iter().any(|&v| v != 0), "{folder}/{name}: something was drawn");
        }
        let Some(py) = &py else { continue };
        let expected = tmp.path().join(format!("{folder}-expected"));
        judge(py, "real-labelme", &[&src, &expected, &map]);
        assert_eq!(same_as_expected(&ds, &expected), frames.len(), "{folder}");
    }
}

#[test]
fn a_real_cvat_segmentation_mask_export_imports_every_frame_by_its_colours() {
    let Some(real) = dir() else { return };
    let src = real.join("cvat_kcl_summerschool");
    let class_dir = src.join("SegmentationClass");
    let mut frames = Vec::new();
    for entry in std::fs::read_dir(&class_dir).unwrap().flatten() {
        let (w, h) = image::image_dimensions(entry.path()).unwrap();
        frames.push((entry.path().file_stem().unwrap().to_string_lossy().into_owned(), w, h));
    }
    assert_eq!(frames.len(), 20);
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    dataset_of(&ds, &frames);
    let map = tmp.path().join("map.txt");
    std::fs::write(&map, "tool -> hand drill\n").unwrap();
    let text = ok(&["import", s(&src), s(&ds), "--format", "cvat-mask", "--map", s(&map)]);
    assert!(text.contains("wrote 20 frame(s)"), "{text}");
    // labelmap.txt: background 0,0,0 and tool 250,50,83; every pixel is one of the two.
    for (name, _, _) in &frames {
        let mask = image::open(class_dir.join(format!("{name}.png"))).unwrap().into_rgb8();
        let want: Vec<u8> = mask
            .pixels()
            .map(|p| match p.0 {
                [0, 0, 0] => 0,
                [250, 50, 83] => 3,
                other => panic!("{name}: colour {other:?} is not in labelmap.txt"),
            })
            .collect();
        assert_eq!(labels(&ds, name), want, "{name}");
    }
}

#[test]
fn the_coco_apis_compressed_rles_import_as_pycocotools_decodes_them_and_its_results_file_is_refused() {
    let Some(real) = dir() else { return };
    let derived = real.join("cocoapi_results/instances_fakesegm100_derived.json");
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&derived).unwrap()).unwrap();
    let frames: Vec<(String, u32, u32)> = json["images"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| {
            let name = i["file_name"].as_str().unwrap().trim_end_matches(".jpg").to_owned();
            (name, i["width"].as_u64().unwrap() as u32, i["height"].as_u64().unwrap() as u32)
        })
        .collect();
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    dataset_of(&ds, &frames);
    // The 80 COCO categories onto the four object classes.
    let map: serde_json::Map<String, serde_json::Value> = json["categories"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| (c["name"].as_str().unwrap().to_owned(), serde_json::json!(1 + c["id"].as_u64().unwrap() % 4)))
        .collect();
    let map_path = tmp.path().join("map.json");
    std::fs::write(&map_path, serde_json::Value::Object(map).to_string()).unwrap();
    let text = ok(&["import", s(&derived), s(&ds), "--format", "coco", "--map", s(&map_path)]);
    assert!(text.contains(&format!("wrote {} frame(s)", frames.len())), "{text}");
    // The results file itself (a bare list of detections) is refused with what it is.
    let results = real.join("cocoapi_results/instances_val2014_fakesegm100_results.json");
    let out = run(&["import", s(&results), s(&ds), "--format", "coco", "--map", s(&map_path), "--dry-run"]);
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && said.contains("a COCO results file"), "{said}");
    let Some(py) = judge_python("pycocotools") else { return };
    let expected = tmp.path().join("expected");
    judge(&py, "real-coco", &[&derived, &expected, &map_path]);
    assert_eq!(same_as_expected(&ds, &expected), frames.len());
}

#[test]
fn datumaros_test_assets_import_as_the_real_libraries_read_them_or_are_refused_with_the_reason() {
    let Some(real) = dir() else { return };
    let assets = real.join("datumaro_assets");
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    dataset_of(&ds, &[("a".into(), 10, 5), ("b".into(), 5, 10)]);
    let map = tmp.path().join("abc.json");
    std::fs::write(&map, r#"{"a": 1, "b": 2, "c": 3}"#).unwrap();

    // COCO instances: b (a polygon, then an uncompressed crowd RLE) imports as pycocotools decodes
    // it; a's only annotation is an empty polygon list (a box) and is skipped, saying so.
    let coco = assets.join("coco_dataset/coco_instances");
    let text = ok(&["import", s(&coco), s(&ds), "--format", "coco", "--map", s(&map)]);
    assert!(text.contains("wrote 1 frame(s)") && text.contains("boxes only"), "{text}");
    if let Some(py) = judge_python("pycocotools") {
        let expected = tmp.path().join("coco-expected");
        judge(&py, "real-coco", &[&coco.join("annotations/instances_val.json"), &expected, &map]);
        assert_eq!(same_as_expected(&ds, &expected), 1);
    }
    // Roboflow's layout (split folders with _annotations.coco.json) is found.
    let text =
        ok(&["import", s(&assets.join("coco_dataset/coco_roboflow")), s(&ds), "--format", "coco", "--map", s(&map)]);
    assert!(
        text.contains("1 unchanged") && text.contains("image \"a.jpg\": its 1 annotation(s) are boxes only"),
        "{text}"
    );
    // COCO panoptic is another format: refused with what it is and how to convert it.
    let out = run(&["import", s(&assets.join("coco_dataset/coco_panoptic")), s(&ds), "--format", "coco"]);
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && said.contains("a COCO panoptic file") && said.contains("panopticapi"), "{said}");
    // Datumaro's classification-only set: nothing to import, and the command fails saying why.
    let out = run(&["import", s(&assets.join("datumaro_dataset/legacy")), s(&ds), "--format", "datumaro"]);
    let said = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(!out.status.success() && said.contains("only label annotation(s), no mask or polygon"), "{said}");

    // Pascal VOC without labelmap.txt: VOC's own colours, as Datumaro reads it.
    let voc = assets.join("voc_dataset/voc_dataset1");
    let mask = image::open(voc.join("SegmentationClass/2007_000001.png")).unwrap().into_rgb8();
    let voc_ds = tmp.path().join("voc");
    dataset_of(&voc_ds, &[("2007_000001".into(), mask.width(), mask.height()), ("2007_000002".into(), 10, 20)]);
    let voc_map = tmp.path().join("voc.json");
    std::fs::write(&voc_map, r#"{"aeroplane": 1, "bicycle": 2, "bird": 3, "boat": 4, "ignored": 0}"#).unwrap();
    let text = ok(&["import", s(&voc), s(&voc_ds), "--format", "cvat-mask", "--map", s(&voc_map)]);
    assert!(text.contains("the Pascal VOC label map"), "{text}");
    let voc_ids = |c: [u8; 3]| match c {
        [0, 0, 0] => 0,
        [128, 0, 0] => 1,
        [0, 128, 0] => 2,
        [128, 128, 0] => 3,
        [0, 0, 128] => 4,
        [224, 224, 192] => 0,
        other => panic!("colour {other:?} is not one the map names"),
    };
    let want: Vec<u8> = mask.pixels().map(|p| voc_ids(p.0)).collect();
    assert!(want.iter().any(|&v| v != 0));
    assert_eq!(labels(&voc_ds, "2007_000001"), want);
}
