//! DJI R-JPEGs: the radiometric JPEGs of DJI's own thermal cameras (Zenmuse H20T / H20N / XT S,
//! Mavic 2 Enterprise Advanced, Mavic 3 Thermal, M30T). The JPEG's picture is the camera's palette
//! rendering of the thermal image; the raw 16-bit counts (little-endian, row-major, at the picture's
//! size) follow in consecutive APP3 segments (APP4 on the XT S). DJI does not publish how counts
//! become °C: that conversion lives in its closed Thermal SDK (`libdirp`). The counts are read
//! exactly and °C is marked unavailable, with that reason. The Zenmuse XT2 is a FLIR core and
//! writes FLIR's format, which [`super::jpeg`] reads.

use std::path::Path;

use super::ThermalError;
use super::jpeg::{self, Segment};
use crate::base::raster::{Gray16, Plane};

/// Why a DJI R-JPEG gives no °C without DJI's library.
pub const NO_CELSIUS: &str = "DJI R-JPEG: DJI keeps the conversion from counts to °C in its closed Thermal \
     SDK (libdirp), which rgbt-label loads only where you point at it (--dji-sdk PATH, the Thermal camera \
     window, or RGBT_LABEL_DJI_SDK); the raw counts are exact";

/// What an R-JPEG holds, read without DJI's library.
#[derive(Clone, Debug)]
pub struct DjiImage {
    /// The camera model from the EXIF `Model` tag ("ZH20T", "M3T", "XT S").
    pub model: String,
    /// Raw counts at the picture's size.
    pub raw: Gray16,
}

/// The EXIF `Make` and `Model` of a JPEG's APP1 Exif segment, where present.
pub fn exif_make_model(segments: &[Segment]) -> (Option<String>, Option<String>) {
    let Some(tiff) =
        segments.iter().find(|s| s.marker == 0xE1 && s.payload.starts_with(b"Exif\0\0")).map(|s| &s.payload[6..])
    else {
        return (None, None);
    };
    let little = tiff.starts_with(b"II");
    let u16_at = |o: usize| -> Option<u16> {
        let b = tiff.get(o..o.checked_add(2)?)?;
        Some(if little { u16::from_le_bytes([b[0], b[1]]) } else { u16::from_be_bytes([b[0], b[1]]) })
    };
    let u32_at = |o: usize| -> Option<u32> {
        let b = tiff.get(o..o.checked_add(4)?)?;
        let b = [b[0], b[1], b[2], b[3]];
        Some(if little { u32::from_le_bytes(b) } else { u32::from_be_bytes(b) })
    };
    let ascii = |entry: usize| -> Option<String> {
        let count = u32_at(entry + 4)? as usize;
        let start = if count <= 4 { entry + 8 } else { u32_at(entry + 8)? as usize };
        let raw = tiff.get(start..start.checked_add(count.min(256))?)?;
        let end = raw.iter().position(|&b| b == 0).unwrap_or(raw.len());
        Some(String::from_utf8_lossy(&raw[..end]).trim().to_owned())
    };
    let (mut make, mut model) = (None, None);
    if let Some(ifd) = u32_at(4).map(|v| v as usize) {
        let count = u16_at(ifd).unwrap_or(0) as usize;
        for i in 0..count.min(512) {
            let entry = ifd + 2 + 12 * i;
            match u16_at(entry) {
                Some(0x010F) => make = ascii(entry),
                Some(0x0110) => model = ascii(entry),
                _ => {}
            }
        }
    }
    (make, model)
}

/// Whether a JPEG's segments are a DJI camera's (EXIF Make "DJI") without FLIR parts.
pub fn is_dji(segments: &[Segment]) -> bool {
    let flir = segments.iter().any(|s| s.marker == 0xE1 && s.payload.starts_with(b"FLIR\0"));
    !flir && exif_make_model(segments).0.is_some_and(|m| m.eq_ignore_ascii_case("DJI"))
}

/// Reads the raw counts of a DJI R-JPEG (`bytes` is the whole file). `Ok(None)` where the file is
/// not a DJI camera's; an error naming the file where it is one but holds no raw block of the
/// picture's size (a DJI photo from a visible camera, or an edited file).
pub fn read(bytes: &[u8], path: &Path) -> Result<Option<DjiImage>, ThermalError> {
    let segments = jpeg::segments(bytes, path)?;
    if !is_dji(&segments) {
        return Ok(None);
    }
    let model = exif_make_model(&segments).1.unwrap_or_default();
    let not_raw = |what: String| ThermalError::NotThermal { path: path.to_owned(), found: what };
    let Some((w, h)) = jpeg::frame_size(&segments) else {
        return Err(not_raw(format!("a DJI {model} JPEG without a picture size (no SOF segment)")));
    };
    if w == 0 || h == 0 || w as u64 * h as u64 > crate::base::raster::max_pixels() {
        return Err(not_raw(format!("a DJI {model} JPEG of {w}x{h} pixels")));
    }
    let want = w as usize * h as usize * 2;
    // The raw block: the APPn segments of one marker, in file order, adding up to the picture's
    // pixels in 16 bits (APP3 on most models, APP4 on the XT S, whose APP3 holds something else).
    for marker in [0xE3u8, 0xE4] {
        let total: usize = segments.iter().filter(|s| s.marker == marker).map(|s| s.payload.len()).sum();
        if total != want {
            continue;
        }
        let mut counts = Vec::with_capacity(w as usize * h as usize);
        let mut carry: Option<u8> = None;
        for s in segments.iter().filter(|s| s.marker == marker) {
            for &b in s.payload {
                match carry.take() {
                    Some(lo) => counts.push(u16::from_le_bytes([lo, b])),
                    None => carry = Some(b),
                }
            }
        }
        let raw = Plane::from_pixels(w, h, counts)
            .ok_or_else(|| not_raw(format!("a DJI {model} R-JPEG whose raw block does not fill {w}x{h}")))?;
        return Ok(Some(DjiImage { model, raw }));
    }
    Err(not_raw(format!(
        "a DJI {} JPEG without raw thermal data of its {w}x{h} picture (a visible-camera photo, or an edited file)",
        if model.is_empty() { "camera's" } else { model.as_str() }
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_counts_come_from_the_app3_segments_in_file_order_even_split_mid_sample() {
        let counts: Vec<u16> = (0..12 * 8).map(|i| 17_000 + i as u16 * 7).collect();
        // 7-byte segments split samples across segment boundaries.
        let file = crate::thermal::synth::dji_rjpeg(12, 8, &counts, 7, "DJI", "ZH20T");
        let image = read(&file, Path::new("x.jpg")).unwrap().expect("a DJI R-JPEG");
        assert_eq!(image.model, "ZH20T");
        assert_eq!(image.raw.size(), (12, 8));
        assert_eq!(image.raw.pixels(), counts.as_slice());
    }

    #[test]
    fn other_makes_are_not_dji_and_a_short_raw_block_is_named() {
        let counts = vec![1u16; 12 * 8];
        assert!(
            read(&crate::thermal::synth::dji_rjpeg(12, 8, &counts, 64, "Canon", "ZH20T"), Path::new("x.jpg"))
                .unwrap()
                .is_none()
        );
        let short = crate::thermal::synth::dji_rjpeg(12, 8, &counts[..40], 64, "DJI", "ZH20T");
        let e = read(&short, Path::new("dji_0001.jpg")).unwrap_err().to_string();
        assert!(e.contains("dji_0001.jpg") && e.contains("ZH20T") && e.contains("12x8"), "{e}");
    }
}
