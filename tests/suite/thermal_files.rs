//! The thermal cameras' own files in ../shared/realdata/thermal16: every file opens, its raw size and
//! range match thermal-files.md, its constants match ExifTool, pixel temperatures match Thermimage's
//! raw2temp (fixtures computed once in Python, /work/notes/15-thermal-fixtures.py), and hostile
//! corruptions of them give errors naming the file, never a panic.

use std::path::{Path, PathBuf};

use rgbt_label::thermal::{ImageKind, ObjectOverrides, ThermalError, ThermalFile, ThermalFormat, jpeg};

use crate::common;

fn dir() -> Option<PathBuf> {
    common::realdata("thermal16")
}

/// (file, format, frames, width, height, min, max of frame 0).
const FILES: &[(&str, ThermalFormat, usize, u32, u32, u16, u16)] = &[
    ("fie_flir_ax8.jpg", ThermalFormat::FlirJpeg, 1, 80, 60, 16711, 16876),
    ("fie_flir_example.jpg", ThermalFormat::FlirJpeg, 1, 240, 320, 12501, 20042),
    ("fie_dji_zenmuse_xtr.jpg", ThermalFormat::FlirJpeg, 1, 640, 512, 3051, 4630),
    ("wikimedia_cc0_flir_b60_aqua_tower.jpg", ThermalFormat::FlirJpeg, 1, 180, 180, 6953, 13994),
    ("wikimedia_cc0_flir_e60_fussbodenheizung.jpg", ThermalFormat::FlirJpeg, 1, 320, 240, 17034, 20324),
    ("wikimedia_cc0_infracam_200deg_neutral.jpg", ThermalFormat::FlirJpeg, 1, 120, 120, 5723, 10486),
    ("thermimage_flir_sc660_IR_2412.jpg", ThermalFormat::FlirJpeg, 1, 640, 480, 17917, 20218),
    ("thermimage_SampleSEQ.seq", ThermalFormat::Seq, 2, 640, 480, 17220, 20817),
    ("flirpy_duopror_frame_000000.fff", ThermalFormat::Fff, 1, 640, 512, 2623, 2739),
    ("flirpy_t420_researchir_le.fff", ThermalFormat::Fff, 1, 320, 240, 17899, 19192),
    ("flirpy_duopror_radiometric_u16.tiff", ThermalFormat::Tiff16, 1, 640, 512, 6743, 7077),
];

/// (file, frame, x, y, raw, °C) with the file's own object parameters.
const TEMPERATURES: &[(&str, usize, u32, u32, u16, f64)] = &[
    ("fie_flir_ax8.jpg", 0, 0, 0, 16775, 24.7915),
    ("fie_flir_ax8.jpg", 0, 40, 30, 16868, 25.4157),
    ("fie_flir_example.jpg", 0, 120, 160, 13319, 30.5003),
    ("fie_dji_zenmuse_xtr.jpg", 0, 320, 256, 3355, 25.8037),
    ("fie_dji_zenmuse_xtr.jpg", 0, 639, 511, 3407, 27.4011),
    ("flirpy_duopror_frame_000000.fff", 0, 320, 256, 2710, 11.8352),
    ("flirpy_duopror_frame_000000.fff", 0, 0, 0, 2641, 10.0331),
    ("flirpy_t420_researchir_le.fff", 0, 160, 120, 18045, 23.7035),
    ("thermimage_SampleSEQ.seq", 0, 320, 240, 17853, 22.3638),
    ("thermimage_SampleSEQ.seq", 1, 639, 479, 18005, 23.2451),
    ("thermimage_flir_sc660_IR_2412.jpg", 0, 0, 0, 18090, 23.7344),
    ("thermimage_flir_sc660_IR_2412.jpg", 0, 320, 240, 18426, 25.6443),
    ("thermimage_flir_sc660_IR_2412.jpg", 0, 639, 479, 18999, 28.8172),
    ("wikimedia_cc0_flir_b60_aqua_tower.jpg", 0, 0, 0, 7045, -66.3950),
    ("wikimedia_cc0_flir_b60_aqua_tower.jpg", 0, 90, 90, 12898, -7.3360),
    ("wikimedia_cc0_flir_e60_fussbodenheizung.jpg", 0, 160, 120, 17698, 20.5485),
    ("wikimedia_cc0_infracam_200deg_neutral.jpg", 0, 60, 60, 7407, 53.9796),
];

#[test]
fn every_real_file_opens_with_the_reference_size_and_range() {
    let Some(dir) = dir() else { return };
    for &(name, format, frames, w, h, min, max) in FILES {
        let file = ThermalFile::open(&dir.join(name)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(file.format, format, "{name}");
        assert_eq!(file.frame_count(), frames, "{name}");
        let frame = file.read_frame(0).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(frame.raw.size(), (w, h), "{name}");
        let lo = *frame.raw.pixels().iter().min().unwrap();
        let hi = *frame.raw.pixels().iter().max().unwrap();
        assert_eq!((lo, hi), (min, max), "{name}");
    }
    // The second SEQ frame is its own.
    let seq = ThermalFile::open(&dir.join("thermimage_SampleSEQ.seq")).unwrap();
    let f1 = seq.read_frame(1).unwrap();
    let range = (*f1.raw.pixels().iter().min().unwrap(), *f1.raw.pixels().iter().max().unwrap());
    assert_eq!(range, (17222, 20640));
    assert!(matches!(seq.read_frame(2), Err(ThermalError::NoSuchFrame { count: 2, .. })));
    // A plain JPEG is not thermal, and says so.
    let err = ThermalFile::open(&dir.join("flirpy_duopror_agc8_baboons.jpg")).unwrap_err().to_string();
    assert!(err.contains("flirpy_duopror_agc8_baboons.jpg") && err.contains("without FLIR"), "{err}");
}

#[test]
fn camera_constants_match_exiftool() {
    let Some(dir) = dir() else { return };
    // (file, E, R1, B, F, O, R2) from `exiftool -n`.
    let constants: &[(&str, f64, f64, f64, f64, f64, f64)] = &[
        ("fie_flir_ax8.jpg", 0.949999988, 16951.796875, 1435.1, 1.0, -7142.0, 0.0142948674),
        ("fie_dji_zenmuse_xtr.jpg", 0.70, 17096.453125, 1428.0, 1.0, -370.0, 0.0480847955),
        ("thermimage_flir_sc660_IR_2412.jpg", 0.95, 21106.7695, 1501.0, 1.0, -7340.0, 0.0125452578),
        ("wikimedia_cc0_flir_b60_aqua_tower.jpg", 1.0, 13559.1221, 1368.1, 1.0, -5202.0, 0.0103647718),
        ("flirpy_t420_researchir_le.fff", 0.95, 16125.7881, 1420.1, 1.0, -5588.0, 0.0109034125),
        ("flirpy_duopror_frame_000000.fff", 0.939941, 364058.0, 1428.0, 1.0, -228.0, 1.0),
    ];
    for &(name, e, r1, b, f, o, r2) in constants {
        let frame = ThermalFile::open(&dir.join(name)).unwrap().read_frame(0).unwrap();
        let c = frame.camera.unwrap_or_else(|| panic!("{name} has CameraInfo"));
        let near = |a: f64, b: f64| (a - b).abs() <= 1e-5 * b.abs().max(1.0);
        assert!(near(c.emissivity, e) && near(c.planck_r1, r1) && near(c.planck_b, b), "{name}: {c:?}");
        assert!(near(c.planck_f, f) && c.planck_o == o && near(c.planck_r2, r2), "{name}: {c:?}");
    }
    // The Duo Pro R's .fff against the committed ExifTool dump.
    let c =
        ThermalFile::open(&dir.join("flirpy_duopror_frame_000000.fff")).unwrap().read_frame(0).unwrap().camera.unwrap();
    assert_eq!(c.model, "Duo Pro R");
    assert!((c.object_distance_m - 50.0).abs() < 1e-4);
    assert!((c.reflected_temperature_c - 20.0).abs() < 0.01 && (c.ir_window_temperature_c - 22.0).abs() < 0.01);
    assert!((c.relative_humidity - 0.3).abs() < 1e-6 && (c.ir_window_transmission - 1.0).abs() < 1e-6);
    let dump = std::fs::read_to_string(dir.join("flirpy_duopror_frame_000000.exiftool.txt")).unwrap();
    assert!(dump.contains("364058") && dump.contains("Duo Pro R"));
    // Names as stored (FLIR truncates some).
    let model = |name: &str| ThermalFile::open(&dir.join(name)).unwrap().read_frame(0).unwrap().camera.unwrap().model;
    assert_eq!(model("wikimedia_cc0_infracam_200deg_neutral.jpg"), "InfraCAM Wester");
    assert_eq!(model("flirpy_t420_researchir_le.fff"), "FLIR T420 (with SC");
    assert_eq!(model("fie_flir_ax8.jpg"), "FLIR AX8");
}

#[test]
fn pixel_temperatures_match_raw2temp_to_a_hundredth_of_a_degree() {
    let Some(dir) = dir() else { return };
    for &(name, k, x, y, raw, want) in TEMPERATURES {
        let frame = ThermalFile::open(&dir.join(name)).unwrap().read_frame(k).unwrap();
        assert_eq!(frame.raw.get(x as i64, y as i64), Some(raw), "{name} frame {k} ({x}, {y})");
        let model = frame.temperature_model(&ObjectOverrides::default()).unwrap().unwrap();
        let got = model.celsius(raw as f64);
        assert!((got - want).abs() < 0.01, "{name} ({x}, {y}): {got} °C, raw2temp {want}");
        // The frame's table gives the same.
        let table = rgbt_label::thermal::CelsiusTable::for_frame(&model, &frame.raw);
        assert!((table.celsius_plane(&frame.raw).get(x as i64, y as i64).unwrap() as f64 - want).abs() < 0.01);
    }
    // Overrides: SC660 (320, 240) with E 0.98, 5 m, reflected 25 °C, air 15 °C, 70 % -> 25.528961 °C.
    let frame = ThermalFile::open(&dir.join("thermimage_flir_sc660_IR_2412.jpg")).unwrap().read_frame(0).unwrap();
    let overrides = ObjectOverrides {
        emissivity: Some(0.98),
        object_distance_m: Some(5.0),
        reflected_temperature_c: Some(25.0),
        atmospheric_temperature_c: Some(15.0),
        relative_humidity: Some(0.7),
    };
    let model = frame.temperature_model(&overrides).unwrap().unwrap();
    assert!((model.celsius(18426.0) - 25.528961).abs() < 1e-3, "{}", model.celsius(18426.0));
    // Thermimage's own published first column of this frame, to 1e-4 °C.
    let model = frame.temperature_model(&ObjectOverrides::default()).unwrap().unwrap();
    for (raw, want) in
        [(18090, 23.734406), (18074, 23.642498), (18064, 23.585009), (18061, 23.567757), (18081, 23.682718)]
    {
        assert!((model.celsius(raw as f64) - want).abs() < 1e-4, "{raw}: {}", model.celsius(raw as f64));
    }
}

#[test]
fn the_visible_images_and_pip_are_read() {
    let Some(dir) = dir() else { return };
    let frame = ThermalFile::open(&dir.join("fie_flir_ax8.jpg")).unwrap().read_frame(0).unwrap();
    let visible = frame.embedded.as_ref().unwrap();
    assert_eq!((visible.width, visible.height, visible.kind), (640, 480, ImageKind::Jpeg));
    assert_eq!(visible.decode(Path::new("ax8")).unwrap().size(), (640, 480));
    let pip = frame.pip.unwrap();
    assert!((pip.real2ir - 1.16241).abs() < 1e-4 && pip.offset_x == 0 && pip.offset_y == 0);
    let example = ThermalFile::open(&dir.join("fie_flir_example.jpg")).unwrap().read_frame(0).unwrap();
    let pip = example.pip.unwrap();
    assert!((pip.real2ir - 1.40397).abs() < 1e-4 && pip.offset_x == 14 && pip.offset_y == -14, "{pip:?}");
    // The B60 stores its visible PNG as Y Cb Cr: decoded, its sky is blue.
    let b60 = ThermalFile::open(&dir.join("wikimedia_cc0_flir_b60_aqua_tower.jpg")).unwrap().read_frame(0).unwrap();
    let visible = b60.embedded.unwrap();
    assert_eq!((visible.width, visible.height, visible.kind), (480, 480, ImageKind::PngYCbCr));
    let rgb = visible.decode(Path::new("b60")).unwrap();
    let (mut r, mut b) = (0u64, 0u64);
    for y in 0..40 {
        for x in 0..480 {
            let p = rgb.get(x, y).unwrap();
            r += p[0] as u64;
            b += p[2] as u64;
        }
    }
    assert!(b > r, "the sky is blue: R {r} B {b}");
    assert!(ThermalFile::open(&dir.join("fie_dji_zenmuse_xtr.jpg")).unwrap().read_frame(0).unwrap().embedded.is_none());
}

/// Opens and reads every frame of `bytes` written as `name`: the error text, or None when it reads.
fn read_back(dir: &Path, name: &str, bytes: &[u8]) -> Option<String> {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    let result =
        ThermalFile::open(&path).and_then(|f| (0..f.frame_count()).try_for_each(|k| f.read_frame(k).map(|_| ())));
    result.err().map(|e| {
        let text = e.to_string();
        assert!(text.contains(name), "the error names the file: {text}");
        text
    })
}

#[test]
fn hostile_corruptions_of_the_real_files_are_errors_naming_the_file() {
    let Some(dir) = dir() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let mut cases = 0;
    // 1. The SC660 R-JPEG cut inside each of its FLIR parts, and its parts shuffled, duplicated, relabelled.
    let sc660 = std::fs::read(dir.join("thermimage_flir_sc660_IR_2412.jpg")).unwrap();
    let parts = jpeg::flir_parts(&sc660);
    assert_eq!(parts.len(), 10);
    for &(start, end) in &parts {
        let cut = &sc660[..(start + end) / 2];
        let err = read_back(tmp.path(), "cut.jpg", cut).expect("a cut file fails");
        assert!(err.contains("JPEG segment") || err.contains("part"), "{err}");
        cases += 1;
    }
    // Shuffled parts still read (parts are put in index order).
    let (first, second) = (parts[0], parts[1]);
    let mut shuffled = sc660[..first.0].to_vec();
    shuffled.extend_from_slice(&sc660[second.0..second.1]);
    shuffled.extend_from_slice(&sc660[first.0..first.1]);
    shuffled.extend_from_slice(&sc660[second.1..]);
    assert_eq!(read_back(tmp.path(), "shuffled.jpg", &shuffled), None);
    let mut duplicated = sc660[..second.1].to_vec();
    duplicated.extend_from_slice(&sc660[second.0..second.1]);
    duplicated.extend_from_slice(&sc660[second.1..]);
    assert!(read_back(tmp.path(), "dup.jpg", &duplicated).unwrap().contains("twice"));
    let mut missing = sc660[..parts[3].0].to_vec();
    missing.extend_from_slice(&sc660[parts[3].1..]);
    assert!(read_back(tmp.path(), "missing.jpg", &missing).unwrap().contains("part 3"));
    let mut relabelled = sc660.clone();
    relabelled[parts[2].0 + 4 + 7] = 3; // part 2 says the last part is 3
    assert!(read_back(tmp.path(), "last.jpg", &relabelled).unwrap().contains("last part"));
    let mut beyond = sc660.clone();
    beyond[parts[2].0 + 4 + 6] = 20;
    assert!(read_back(tmp.path(), "beyond.jpg", &beyond).is_some());
    cases += 4;
    // 2. An APP1 length of 0, 1 and past the end.
    for length in [0u16, 1, 0xFFFF] {
        let mut bad = sc660.clone();
        bad[parts[0].0 + 2..parts[0].0 + 4].copy_from_slice(&length.to_be_bytes());
        assert!(read_back(tmp.path(), "length.jpg", &bad).is_some(), "length {length}");
        cases += 1;
    }
    // 3. The T420's FFF cut at each record's start and end, header fields broken.
    let t420 = std::fs::read(dir.join("flirpy_t420_researchir_le.fff")).unwrap();
    let block = rgbt_label::thermal::fff::parse(&t420, Path::new("t420"), 0).unwrap();
    for e in block.entries.clone() {
        for cut in [e.offset as usize, (e.offset + e.length) as usize - 1] {
            let err = read_back(tmp.path(), "cut.fff", &t420[..cut.min(t420.len() - 1)]).expect("a cut frame fails");
            assert!(err.contains("frame 0"), "{err}");
            cases += 1;
        }
    }
    let little = block.little;
    let put_u32 = |bytes: &mut Vec<u8>, at: usize, v: u32| {
        bytes[at..at + 4].copy_from_slice(&if little { v.to_le_bytes() } else { v.to_be_bytes() });
    };
    for (at, value, want) in [
        (0x14, 300, "version"),
        (0x14, u32::MAX, "version"),
        (0x18, u32::MAX - 8, "directory"),
        (0x1C, u32::MAX, "directory"),
        (0x1C, 100_000, "directory"),
    ] {
        let mut bad = t420.clone();
        put_u32(&mut bad, at, value);
        let err = read_back(tmp.path(), "header.fff", &bad).expect("a broken header fails");
        assert!(err.contains(want), "{want}: {err}");
        cases += 1;
    }
    let raw = block.entry(rgbt_label::thermal::fff::kind::RAW_DATA).unwrap();
    let dir_at = |e: usize| 64 + e * 32;
    // Entries pointing far outside the block (offset + length overflows u32), and a huge length.
    for (field, value) in [(0x0C, 0xFFFF_FFF0u32), (0x10, 0x7FFF_FFFF)] {
        let mut bad = t420.clone();
        put_u32(&mut bad, dir_at(raw.index) + field, value);
        assert!(read_back(tmp.path(), "entry.fff", &bad).is_some());
        cases += 1;
    }
    // RawData declaring 0x0 and 65535x65535 pixels.
    for (w, h) in [(0u16, 240u16), (65535, 65535)] {
        let mut bad = t420.clone();
        let at = raw.offset as usize;
        bad[at + 2..at + 4].copy_from_slice(&w.to_le_bytes());
        bad[at + 4..at + 6].copy_from_slice(&h.to_le_bytes());
        let err = read_back(tmp.path(), "size.fff", &bad).expect("a bad size fails");
        assert!(err.contains("RawData"), "{err}");
        cases += 1;
    }
    // CameraInfo cut short: its record is truncated, named.
    let info = block.entry(rgbt_label::thermal::fff::kind::CAMERA_INFO).unwrap();
    let mut bad = t420.clone();
    put_u32(&mut bad, dir_at(info.index) + 0x10, 0x300);
    assert!(read_back(tmp.path(), "info.fff", &bad).unwrap().contains("CameraInfo"));
    cases += 1;
    // 4. The SEQ: its second frame's magic flipped (one frame and a warning), its second frame's
    // directory sent past the end (an error naming frame 1), and the file cut in frame 1.
    let seq = std::fs::read(dir.join("thermimage_SampleSEQ.seq")).unwrap();
    let mut flipped = seq.clone();
    flipped[617_180] = b'X';
    let path = tmp.path().join("flipped.seq");
    std::fs::write(&path, &flipped).unwrap();
    let file = ThermalFile::open(&path).unwrap();
    assert_eq!(file.frame_count(), 1);
    assert!(!file.warnings.is_empty());
    let mut far = seq.clone();
    far[617_180 + 0x18..617_180 + 0x1C].copy_from_slice(&0x7FFF_0000u32.to_le_bytes());
    assert!(read_back(tmp.path(), "far.seq", &far).unwrap().contains("frame 1"));
    assert!(read_back(tmp.path(), "short.seq", &seq[..617_180 + 1000]).unwrap().contains("frame 1"));
    cases += 3;
    // 5. TIFF cut in half.
    let tiff = std::fs::read(dir.join("flirpy_duopror_radiometric_u16.tiff")).unwrap();
    assert!(read_back(tmp.path(), "half.tiff", &tiff[..tiff.len() / 2]).is_some());
    cases += 1;
    // 6. Byte flips in the first 64 header bytes and the first three directory entries of the
    // Duo .fff never panic.
    let duo = std::fs::read(dir.join("flirpy_duopror_frame_000000.fff")).unwrap();
    for at in 0..(64 + 3 * 32) {
        let mut bad = duo.clone();
        bad[at] ^= 0xA5;
        let _ = read_back(tmp.path(), "flip.fff", &bad);
    }
    cases += 1;
    assert!(cases >= 20, "{cases} hostile cases");
}

#[test]
fn camera_palettes_match_exiftool() {
    let Some(dir) = dir() else { return };
    // (file, PaletteName, PaletteFileName) as `exiftool -PaletteName -PaletteFileName` prints them;
    // every one has 224 colours.
    let expected = [
        ("fie_flir_ax8.jpg", "Rainbow HC", "rainHC"),
        ("fie_flir_example.jpg", "Iron", "iron.pal"),
        ("thermimage_flir_sc660_IR_2412.jpg", "Iron", "iron"),
        ("wikimedia_cc0_flir_b60_aqua_tower.jpg", "Iron", "/FlashFS/system/iron.pal"),
        ("wikimedia_cc0_flir_e60_fussbodenheizung.jpg", "Iron", "\\FlashFS\\system\\iron.pal"),
        ("wikimedia_cc0_infracam_200deg_neutral.jpg", "Rainbow", "/FlashFS/system/rainbow.pal"),
    ];
    for (name, palette, file) in expected {
        let frame = ThermalFile::open(&dir.join(name)).unwrap().read_frame(0).unwrap();
        let p = frame.palette.unwrap_or_else(|| panic!("{name}: no palette"));
        assert_eq!((p.name.as_str(), p.file_name.as_str(), p.colors.len()), (palette, file, 224), "{name}");
        assert_eq!(p.method, 0, "{name}");
        if palette == "Iron" {
            // Iron runs from a dark blue-black to near white: the stored first and last Y Cr Cb are
            // (16, 101, 140) and (235, 121, 130).
            let (first, last) = (p.colors[0], p.colors[223]);
            assert!(first.iter().map(|&c| c as u32).sum::<u32>() < 120 && first[2] > first[0], "{name}: {first:?}");
            assert!(last.iter().all(|&c| c > 215), "{name}: {last:?}");
        }
    }
    // Files without the record have none.
    let fff = ThermalFile::open(&dir.join("flirpy_duopror_frame_000000.fff")).unwrap().read_frame(0).unwrap();
    assert!(fff.palette.is_none());
}
