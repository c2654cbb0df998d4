//! Thermal camera files made here, in the layout the readers expect: FFF blocks (little-endian
//! header, RawData as little-endian u16, CameraInfo at ExifTool's offsets, PiP, an embedded JPEG),
//! FLIR radiometric JPEGs (the block in APP1 `FLIR` parts) and SEQ files (blocks one after
//! another). They seed the thermal fuzz target and make camera folders for tests and benchmarks
//! without the real files, which the project does not ship.

use std::path::Path;

use super::fff::{ENTRY_LEN, HEADER_LEN, kind};
use super::{CameraInfo, PipInfo};
use crate::base::raster::{Gray16, Plane, Rgb8};

/// The Planck and atmosphere constants of a FLIR AX8 (as ExifTool reads them from a real file),
/// with the object parameters of a room: what generated files carry.
pub fn ax8_like_camera() -> CameraInfo {
    CameraInfo {
        model: "rgbt-label synthetic AX8".into(),
        lens: "FOL7".into(),
        serial: "0".into(),
        field_of_view_deg: Some(48.0),
        emissivity: 0.95,
        object_distance_m: 1.0,
        reflected_temperature_c: 20.0,
        atmospheric_temperature_c: 20.0,
        ir_window_temperature_c: 20.0,
        ir_window_transmission: 1.0,
        relative_humidity: 0.5,
        planck_r1: 13799.269,
        planck_b: 1434.6,
        planck_f: 1.0,
        planck_o: -6541.0,
        planck_r2: 0.016201086,
        atmospheric_alpha1: 0.006569,
        atmospheric_alpha2: 0.01262,
        atmospheric_beta1: -0.002276,
        atmospheric_beta2: -0.00667,
        atmospheric_x: 1.9,
        raw_value_median: None,
    }
}

fn put_u16(b: &mut [u8], at: usize, v: u16) {
    b[at..at + 2].copy_from_slice(&v.to_le_bytes());
}

fn put_u32(b: &mut [u8], at: usize, v: u32) {
    b[at..at + 4].copy_from_slice(&v.to_le_bytes());
}

fn put_f32(b: &mut [u8], at: usize, v: f64) {
    b[at..at + 4].copy_from_slice(&(v as f32).to_bits().to_le_bytes());
}

fn put_text(b: &mut [u8], at: usize, len: usize, text: &str) {
    let bytes = text.as_bytes();
    let n = bytes.len().min(len - 1);
    b[at..at + n].copy_from_slice(&bytes[..n]);
}

/// A record with the reader's little-endian marker (a small first u16), `width` x `height` at 2
/// and 4, and `payload` from byte 32.
fn image_record(width: u32, height: u32, payload: &[u8]) -> Vec<u8> {
    let mut r = vec![0u8; 32];
    put_u16(&mut r, 0, 2);
    put_u16(&mut r, 2, width as u16);
    put_u16(&mut r, 4, height as u16);
    r.extend_from_slice(payload);
    r
}

fn camera_record(c: &CameraInfo) -> Vec<u8> {
    let mut r = vec![0u8; 0x340];
    put_u16(&mut r, 0, 2);
    let kelvin = |t: f64| t + 273.15;
    put_f32(&mut r, 0x20, c.emissivity);
    put_f32(&mut r, 0x24, c.object_distance_m);
    put_f32(&mut r, 0x28, kelvin(c.reflected_temperature_c));
    put_f32(&mut r, 0x2C, kelvin(c.atmospheric_temperature_c));
    put_f32(&mut r, 0x30, kelvin(c.ir_window_temperature_c));
    put_f32(&mut r, 0x34, c.ir_window_transmission);
    put_f32(&mut r, 0x3C, c.relative_humidity);
    put_f32(&mut r, 0x58, c.planck_r1);
    put_f32(&mut r, 0x5C, c.planck_b);
    put_f32(&mut r, 0x60, c.planck_f);
    put_f32(&mut r, 0x70, c.atmospheric_alpha1);
    put_f32(&mut r, 0x74, c.atmospheric_alpha2);
    put_f32(&mut r, 0x78, c.atmospheric_beta1);
    put_f32(&mut r, 0x7C, c.atmospheric_beta2);
    put_f32(&mut r, 0x80, c.atmospheric_x);
    put_text(&mut r, 0xD4, 32, &c.model);
    put_text(&mut r, 0x104, 16, &c.serial);
    put_text(&mut r, 0x170, 32, &c.lens);
    put_f32(&mut r, 0x1B4, c.field_of_view_deg.unwrap_or(0.0));
    put_u32(&mut r, 0x308, c.planck_o as i32 as u32);
    put_f32(&mut r, 0x30C, c.planck_r2);
    r
}

fn pip_record(p: &PipInfo) -> Vec<u8> {
    let mut r = vec![0u8; 16];
    put_f32(&mut r, 0, p.real2ir);
    for (at, v) in [(4, p.offset_x), (6, p.offset_y), (8, p.pip_x1), (10, p.pip_x2), (12, p.pip_y1), (14, p.pip_y2)] {
        r[at..at + 2].copy_from_slice(&v.to_le_bytes());
    }
    r
}

/// One FFF block: raw counts, camera constants, and optionally the visible image (a JPEG of
/// `width` x `height`) and picture-in-picture geometry.
pub fn fff_block(
    raw: &Gray16,
    camera: Option<&CameraInfo>,
    visible: Option<(u32, u32, &[u8])>,
    pip: Option<&PipInfo>,
) -> Vec<u8> {
    let pixels: Vec<u8> = raw.pixels().iter().flat_map(|v| v.to_le_bytes()).collect();
    // (kind, subtype, record): subtype 2 = little-endian raw counts.
    let mut records: Vec<(u16, u16, Vec<u8>)> =
        vec![(kind::RAW_DATA, 2, image_record(raw.width(), raw.height(), &pixels))];
    if let Some(c) = camera {
        records.push((kind::CAMERA_INFO, 1, camera_record(c)));
    }
    if let Some((w, h, jpeg)) = visible {
        records.push((kind::EMBEDDED_IMAGE, 1, image_record(w, h, jpeg)));
    }
    if let Some(p) = pip {
        records.push((kind::PIP, 1, pip_record(p)));
    }
    block_of(&records)
}

/// An FFF block of `(kind, subtype, record)`s: header, directory, records in order.
fn block_of(records: &[(u16, u16, Vec<u8>)]) -> Vec<u8> {
    let directory_end = HEADER_LEN + records.len() * ENTRY_LEN;
    let mut block = vec![0u8; directory_end];
    block[..4].copy_from_slice(b"FFF\0");
    put_text(&mut block, 4, 16, "rgbt-label");
    put_u32(&mut block, 0x14, 101);
    put_u32(&mut block, 0x18, HEADER_LEN as u32);
    put_u32(&mut block, 0x1C, records.len() as u32);
    for (i, (k, subtype, record)) in records.iter().enumerate() {
        let at = HEADER_LEN + i * ENTRY_LEN;
        put_u16(&mut block, at, *k);
        put_u16(&mut block, at + 2, *subtype);
        put_u32(&mut block, at + 4, 100);
        put_u32(&mut block, at + 8, i as u32 + 1);
        let offset = block.len() as u32;
        put_u32(&mut block, at + 0x0C, offset);
        put_u32(&mut block, at + 0x10, record.len() as u32);
        block.extend_from_slice(record);
    }
    block
}

/// A FLIR radiometric JPEG: `base_jpeg` (a whole JPEG: the file's own picture) with `block` in
/// APP1 `FLIR` parts of at most `part_len` bytes each inserted after its SOI.
pub fn flir_jpeg(block: &[u8], base_jpeg: &[u8], part_len: usize) -> Vec<u8> {
    let part_len = part_len.clamp(1, 65_533 - 8);
    let chunks: Vec<&[u8]> = block.chunks(part_len).collect();
    let last = (chunks.len().max(1) - 1) as u8;
    let mut out = vec![0xFF, 0xD8];
    for (i, chunk) in chunks.iter().enumerate() {
        out.extend_from_slice(&[0xFF, 0xE1]);
        out.extend_from_slice(&((chunk.len() + 8 + 2) as u16).to_be_bytes());
        out.extend_from_slice(b"FLIR\0\x01");
        out.extend_from_slice(&[i as u8, last]);
        out.extend_from_slice(chunk);
    }
    out.extend_from_slice(base_jpeg.get(2..).unwrap_or(&[]));
    out
}

/// A DJI R-JPEG as DJI's cameras write it: EXIF `Make`/`Model` (each under 16 bytes), the raw
/// counts (`w`x`h`, little-endian) in APP3 segments of at most `chunk` bytes, and a real JPEG
/// picture of the counts in grey (the camera's palette rendering). `counts` may be short, to make
/// a file whose raw block does not fill the picture.
pub fn dji_rjpeg(w: u32, h: u32, counts: &[u16], chunk: usize, make: &str, model: &str) -> Vec<u8> {
    let mut out = vec![0xFF, 0xD8];
    let mut segment = |marker: u8, payload: &[u8]| {
        out.extend_from_slice(&[0xFF, marker]);
        out.extend_from_slice(&((payload.len() + 2) as u16).to_be_bytes());
        out.extend_from_slice(payload);
    };
    // TIFF, little-endian: IFD0 at 8 with Make and Model (ASCII, stored after the IFD).
    let mut tiff = b"II*\0\x08\0\0\0".to_vec();
    tiff.extend_from_slice(&2u16.to_le_bytes());
    let (make_at, model_at) = (8 + 2 + 24 + 4, 8 + 2 + 24 + 4 + 16);
    let field = |text: &str| text.as_bytes().iter().copied().take(15).collect::<Vec<u8>>();
    for (tag, at, text) in [(0x010Fu16, make_at, field(make)), (0x0110, model_at, field(model))] {
        tiff.extend_from_slice(&tag.to_le_bytes());
        tiff.extend_from_slice(&2u16.to_le_bytes());
        tiff.extend_from_slice(&((text.len() + 1) as u32).to_le_bytes());
        if text.len() < 4 {
            // Up to 4 bytes (NUL included) sit in the entry itself, as TIFF stores them.
            let mut inline = text.clone();
            inline.resize(4, 0);
            tiff.extend_from_slice(&inline);
        } else {
            tiff.extend_from_slice(&(at as u32).to_le_bytes());
        }
    }
    tiff.extend_from_slice(&[0; 4]);
    for text in [field(make), field(model)] {
        let mut stored = text;
        stored.resize(16, 0);
        tiff.extend_from_slice(&stored);
    }
    let mut exif = b"Exif\0\0".to_vec();
    exif.extend_from_slice(&tiff);
    segment(0xE1, &exif);
    let bytes: Vec<u8> = counts.iter().flat_map(|c| c.to_le_bytes()).collect();
    for part in bytes.chunks(chunk.clamp(1, 65_533)) {
        segment(0xE3, part);
    }
    let (lo, hi) = counts.iter().fold((u16::MAX, 0u16), |(a, b), &v| (a.min(v), b.max(v)));
    let span = hi.saturating_sub(lo).max(1) as f32;
    let grey = (0..w as usize * h as usize)
        .map(|i| {
            let v = ((counts.get(i).copied().unwrap_or(lo).saturating_sub(lo)) as f32 / span * 255.0) as u8;
            [v, v, v]
        })
        .collect();
    let picture = Plane::from_pixels(w, h, grey).map(|rgb| encode_jpeg(&rgb, 90)).unwrap_or_default();
    out.extend_from_slice(picture.get(2..).unwrap_or(&[]));
    out
}

/// Encodes an RGB image as JPEG.
pub fn encode_jpeg(rgb: &Rgb8, quality: u8) -> Vec<u8> {
    let mut out = Vec::new();
    let bytes: Vec<u8> = rgb.pixels().iter().flatten().copied().collect();
    let encoder = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality);
    // Encoding into memory fails only for sizes JPEG cannot hold; an empty result says so.
    if image::ImageEncoder::write_image(encoder, &bytes, rgb.width(), rgb.height(), image::ExtendedColorType::Rgb8)
        .is_err()
    {
        return Vec::new();
    }
    out
}

/// A scene seen by a FLIR-like camera: room-temperature background with a warm disc (a person at
/// about 34 °C) at a position set by `seed`, as raw counts of `thermal` size and as the visible
/// image of `visible` size, with PiP tags that place the thermal over its middle.
pub fn scene(seed: u64, thermal: (u32, u32), visible: (u32, u32)) -> (Gray16, Rgb8, PipInfo) {
    let camera = ax8_like_camera();
    let model = super::TemperatureModel::new(&camera, &camera.object()).ok();
    // Counts for a temperature, by bisection on the model (increasing in counts).
    let counts = |celsius: f64| -> u16 {
        let Some(m) = &model else { return 15_000 };
        let (mut lo, mut hi) = (1.0f64, 65_535.0f64);
        for _ in 0..40 {
            let mid = (lo + hi) / 2.0;
            if m.celsius(mid).is_nan() || m.celsius(mid) < celsius { lo = mid } else { hi = mid }
        }
        hi.round() as u16
    };
    let (bg, warm) = (counts(21.0), counts(34.0));
    let f = (seed % 97) as f64 / 97.0;
    let (cx, cy, r) = (0.3 + 0.4 * f, 0.4 + 0.2 * (1.0 - f), 0.18);
    let raw: Vec<u16> = (0..thermal.1)
        .flat_map(|y| (0..thermal.0).map(move |x| (x, y)))
        .map(|(x, y)| {
            let (u, v) = ((x as f64 + 0.5) / thermal.0 as f64, (y as f64 + 0.5) / thermal.1 as f64);
            let d = ((u - cx).powi(2) + (v - cy).powi(2)).sqrt();
            let gradient = (v * 40.0) as u16;
            if d < r { warm } else { bg + gradient }
        })
        .collect();
    let real2ir = 1.25;
    // The thermal covers the visible image's middle 1/1.25, so the disc is drawn there too.
    let rgb: Vec<[u8; 3]> = (0..visible.1)
        .flat_map(|y| (0..visible.0).map(move |x| (x, y)))
        .map(|(x, y)| {
            let u = ((x as f64 + 0.5) / visible.0 as f64 - 0.5) * real2ir + 0.5;
            let v = ((y as f64 + 0.5) / visible.1 as f64 - 0.5) * real2ir + 0.5;
            let d = ((u - cx).powi(2) + (v - cy).powi(2)).sqrt();
            if d < r { [200, 120, 90] } else { [90, 100 + (v * 60.0).clamp(0.0, 100.0) as u8, 110] }
        })
        .collect();
    let pip = PipInfo { real2ir, offset_x: 0, offset_y: 0, pip_x1: 0, pip_x2: 0, pip_y1: 0, pip_y2: 0 };
    let raw = Plane::from_pixels(thermal.0, thermal.1, raw).unwrap_or_else(|| Plane::filled(1, 1, bg));
    let rgb = Plane::from_pixels(visible.0, visible.1, rgb).unwrap_or_else(|| Plane::filled(1, 1, [0, 0, 0]));
    (raw, rgb, pip)
}

/// Writes `count` generated FLIR radiometric JPEGs (`frame_0000.jpg`, ...) into `dir`: each a
/// 160x120 thermal scene with its 640x480 visible image and PiP tags.
pub fn write_camera_folder(dir: &Path, count: usize) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let camera = ax8_like_camera();
    for i in 0..count {
        let (raw, rgb, pip) = scene(i as u64, (160, 120), (640, 480));
        let visible = encode_jpeg(&rgb, 85);
        let block = fff_block(&raw, Some(&camera), Some((640, 480, &visible)), Some(&pip));
        // The file's own picture is a small thumbnail, as a camera writes its palette rendering.
        let thumb = encode_jpeg(&Plane::filled(16, 12, [128, 64, 32]), 80);
        crate::base::raster::write_file_atomic(
            &dir.join(format!("frame_{i:04}.jpg")),
            &flir_jpeg(&block, &thumb, 60_000),
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::thermal::{ObjectOverrides, ThermalFile, ThermalFormat};

    #[test]
    fn a_tiff_inside_a_raw_data_record_is_read() {
        let raw = Plane::from_pixels(3, 2, vec![1u16, 2, 3, 400, 500, 60000]).unwrap();
        let mut tiff = std::io::Cursor::new(Vec::new());
        tiff::encoder::TiffEncoder::new(&mut tiff)
            .unwrap()
            .write_image::<tiff::encoder::colortype::Gray16>(3, 2, raw.pixels())
            .unwrap();
        let block = block_of(&[(kind::RAW_DATA, 3, image_record(3, 2, tiff.get_ref()))]);
        let path = std::path::Path::new("t.fff");
        assert_eq!(crate::thermal::frame_from_block(&block, path, 0).unwrap().raw, raw);
        // A TIFF of another size than the record says is an error naming the record.
        let block = block_of(&[(kind::RAW_DATA, 3, image_record(4, 2, tiff.get_ref()))]);
        let err = crate::thermal::frame_from_block(&block, path, 0).unwrap_err().to_string();
        assert!(err.contains("RawData") && err.contains("3x2"), "{err}");
    }

    #[test]
    fn generated_files_read_back_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let (raw, rgb, pip) = scene(3, (40, 30), (160, 120));
        let camera = ax8_like_camera();
        let visible = encode_jpeg(&rgb, 90);
        let block = fff_block(&raw, Some(&camera), Some((160, 120, &visible)), Some(&pip));
        let jpeg = flir_jpeg(&block, &encode_jpeg(&Plane::filled(8, 8, [1, 2, 3]), 80), 1000);
        let path = dir.path().join("a.jpg");
        std::fs::write(&path, &jpeg).unwrap();
        let file = ThermalFile::open(&path).unwrap();
        assert_eq!(file.format, ThermalFormat::FlirJpeg);
        assert!(file.has_visible());
        let frame = file.read_frame(0).unwrap();
        assert_eq!(frame.raw, raw);
        let c = frame.camera.clone().unwrap();
        assert_eq!(c.model, camera.model);
        assert!((c.planck_r1 - camera.planck_r1).abs() < 1e-2 && (c.reflected_temperature_c - 20.0).abs() < 1e-3);
        assert_eq!(frame.pip.unwrap().real2ir, 1.25);
        assert_eq!(frame.embedded.as_ref().unwrap().decode(&path).unwrap().size(), (160, 120));
        // The warm disc reads 34 °C and the background 21 °C.
        let model = frame.temperature_model(&ObjectOverrides::default()).unwrap().unwrap();
        let hottest = *raw.pixels().iter().max().unwrap();
        assert!((model.celsius(hottest as f64) - 34.0).abs() < 0.05);
        assert!((model.celsius(raw.pixels()[0] as f64) - 21.0).abs() < 0.05);
        // Two blocks back to back are a SEQ of two frames.
        let seq = dir.path().join("b.seq");
        std::fs::write(&seq, [block.clone(), block].concat()).unwrap();
        let seq = ThermalFile::open(&seq).unwrap();
        assert_eq!((seq.format, seq.frame_count()), (ThermalFormat::Seq, 2));
        assert_eq!(seq.read_frame(1).unwrap().raw, raw);
    }
}
